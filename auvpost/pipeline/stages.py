"""The stage types a pipeline may use: each names the config section its options overlay and its action."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from auvpost.config import Config, as_dict
from auvpost.geometry import yaw_of
from auvpost.io.dive import DiveInput, open_log
from auvpost.io.info import log_info
from auvpost.io.nav import GapPolicy
from auvpost.io.workspace import StepResult, Workspace, write_json, write_text
from auvpost.io.truth import load_trajectory


def _write_track(path: Path, times: np.ndarray, positions: np.ndarray, quats: np.ndarray) -> None:
    yaw = np.degrees(yaw_of(quats))
    rows = ["t,x,y,z,yaw_deg"] + [f"{t:.3f},{p[0]:.4f},{p[1]:.4f},{p[2]:.4f},{y:.3f}" for t, p, y in zip(times, positions, yaw)]
    write_text(path, "\n".join(rows) + "\n")


def run_ingest(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """The `ingest` stage: read the whole log once, check it, keep its summary (info.json), the navigation track
    (navigation.csv) and, for a simulated dive, the true track at the same times (truth.csv)."""
    inputs = {"log": dive.log}
    if dive.truth is not None:
        inputs["truth"] = dive.truth / "trajectory.csv"

    def build(out: Path) -> None:
        with open_log(dive.log, config.ingest) as log:
            write_json(out / "info.json", log_info(log))
            track = log.nav_track()
        _write_track(out / "navigation.csv", track.times, track.positions, track.orientations)
        if dive.truth is not None:
            truth = load_trajectory(dive.truth / "trajectory.csv")
            pos, quat, ok = truth.interpolate(track.times, policy=GapPolicy.SKIP)
            _write_track(out / "truth.csv", track.times[ok], pos[ok], quat[ok])

    return workspace.run_step("ingest", inputs=inputs, config={"ingest": as_dict(config.ingest)}, build=build, force=force)


def run_map(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.mapping.action import run
    return run(dive, workspace, config, force=force)


def run_coverage(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.planning.action import run_coverage
    return run_coverage(dive, workspace, config, force=force)


def run_photo_plans(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.planning.action import run_photo_plans
    return run_photo_plans(workspace, config, force=force)


def run_reference(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.referencing.action import run
    return run(dive, workspace, config, force=force)


def run_reconstruct(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.photogrammetry.action import run
    return run(dive.log, workspace, config, objects=dive.objects, truth=dive.truth, force=force)


def run_model(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.surface.action import run
    return run(dive, workspace, config, force=force)


def run_report(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.report.action import run
    return run([workspace], workspace, config.report, force=force)


@dataclass(frozen=True)
class StageType:
    section: str  # the Config section the stage's options overlay
    action: Callable[..., StepResult]
    help: str


STAGES: dict[str, StageType] = {
    "ingest": StageType("ingest", run_ingest, "read and check the log; options: the ingest section"),
    "map": StageType("map", run_map, "voxel, elevation and information maps, detections; options: the map section"),
    "coverage": StageType("plan", run_coverage, "coverage audit of the dive (camera, sonar, gaps); options: the plan section"),
    "plan_photo": StageType("plan", run_photo_plans, "RRT photo passes over every detected object for the next dive, "
                                                     "checked; options: the plan section"),
    "reference": StageType("reference", run_reference, "stereo referencing to the CP models and the navigation audit "
                                                       "(auvpost reference); options: the reference section"),
    "reconstruct": StageType("reconstruct", run_reconstruct, "the textured 3D model (auvpost reconstruct); options: "
                                                             "the reconstruct section"),
    "model": StageType("model", run_model, "the 3D model from the range returns, checked against the photogrammetric "
                                           "one where it exists (auvpost model); options: the model section"),
    "report": StageType("report", run_report, "the dive's self-contained HTML report; options: the report section"),
}
