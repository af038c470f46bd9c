"""The stage types a pipeline may use: each names the config section its options overlay and its action."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from auvpost.config import Config, as_dict
from auvpost.io.bag import DiveLog
from auvpost.io.dive import DiveInput
from auvpost.io.info import log_info
from auvpost.io.workspace import StepResult, Workspace, write_json


def run_ingest(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """The `ingest` stage: read the whole log once, check it, and keep its summary (WS/ingest/info.json)."""
    def build(out: Path) -> None:
        with DiveLog(dive.log, options=config.ingest) as log:
            write_json(out / "info.json", log_info(log))

    return workspace.run_step("ingest", inputs={"log": dive.log}, config={"ingest": as_dict(config.ingest)},
                              build=build, force=force)


def run_map(dive: DiveInput, workspace: Workspace, config: Config, *, force: bool = False) -> StepResult:
    from auvpost.mapping.action import run
    return run(dive, workspace, config, force=force)


@dataclass(frozen=True)
class StageType:
    section: str  # the Config section the stage's options overlay
    action: Callable[..., StepResult]
    help: str


STAGES: dict[str, StageType] = {
    "ingest": StageType("ingest", run_ingest, "read and check the log; options: the ingest section"),
    "map": StageType("map", run_map, "voxel, elevation and information maps, detections; options: the map section"),
}
