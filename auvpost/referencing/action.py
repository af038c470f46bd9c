"""`auvpost reference`: stereo referencing of the vehicle to the objects' CP models over a dive, and the audit of the
navigation against it (ALGORITHMS.md §4, docs/reference.md). Frames are streamed; only a row per frame is kept."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np

from auvpost.config import Config, as_dict
from auvpost.io.bag import DiveLog
from auvpost.io.dive import DiveInput
from auvpost.io.nav import camera_poses
from auvpost.io.objects import load_objects
from auvpost.io.records import Role
from auvpost.io.workspace import StepResult, Workspace, write_json
from auvpost.progress import progress
from auvpost.referencing.audit import Truth, audit_summary, frame_row
from auvpost.referencing.config import ReferenceConfig
from auvpost.referencing.errors import ReferencingError
from auvpost.referencing.frame import FrameResult, reference_frame
from auvpost.referencing.outputs import write_frames, write_refined_model
from auvpost.referencing.priors import database_prior
from auvpost.referencing.sets import CpSet, cp_sets_of
from auvpost.referencing.tracking import reject_inconsistent, tracking_priors
from auvpost.vision.stereo import Rectifier, stereo_cloud

STEP = "reference"
TRACKING_PASSES = 3  # retries under the tracking prior, while they add referenced frames


def run(dive: DiveInput, ws: Workspace, config: Config, *, refine_model: Path | None = None, force: bool = False
        ) -> StepResult:
    """Reference every stereo pair of the dive to the CP models of its objects.yaml; WS/reference/
    (docs/reference.md). With refine_model, also write the object file keeping only the reliable CPs."""
    rc = config.reference
    if dive.objects is None:
        raise ReferencingError(f"no object file for {dive.log}", hint="give --objects objects.yaml (the CP models)")
    sets = cp_sets_of(load_objects(dive.objects))
    if not sets:
        raise ReferencingError(f"{dive.objects} has no CP sets", hint="add cp_sets to the objects (docs/objects.md)")
    inputs = {"log": dive.log, "objects": dive.objects}
    if dive.truth is not None:
        inputs.update({"truth_trajectory": dive.truth / "trajectory.csv", "truth_objects": dive.truth / "objects.json"})

    def build(out: Path) -> None:
        t0 = time.perf_counter()
        truth_data = Truth.load(dive.truth) if dive.truth is not None else None
        with DiveLog(dive.log, options=config.ingest) as log:
            rows, tally = _reference_dive(log, sets, rc, truth_data)
        audit = audit_summary(rows, tally, sets, rc, truth_data is not None)
        audit["seconds"] = round(time.perf_counter() - t0, 2)
        write_frames(out / "frames.csv", rows)
        write_json(out / "audit.json", audit)

    result = ws.run_step(STEP, inputs=inputs, config=as_dict(rc), build=build, force=force)
    if refine_model is not None:
        audit = json.loads((result.directory / "audit.json").read_text())
        write_refined_model(dive.objects, Path(refine_model), audit["per_cp_detection_rate"], rc.refine_min_rate)
    return result


def _reference_dive(log: DiveLog, sets: list[CpSet], rc: ReferenceConfig, truth: Truth | None):
    """Both passes over the stereo pairs (streamed; a row per frame is kept): every frame under the database
    prior, then the frames left unreferenced near a referenced one under the tracking prior."""
    left, right, body_from_left, body_from_right = log.stereo_rig()
    if right is None:
        raise ReferencingError(f"{log.path} has one camera; referencing triangulates the CPs with a stereo pair",
                               hint="give a log with a stereo pair (name its topics with --left-topic/--right-topic)")
    rect = Rectifier.from_calibrations(left, right, np.linalg.inv(body_from_right) @ body_from_left)
    left_from_rect = rect.left_from_rect
    rect_from_body = np.linalg.inv(body_from_left @ left_from_rect)
    track = log.nav_track()
    nav_sigma = rc.nav_sigma if rc.nav_sigma is not None else track.position_sigma()
    if not np.isfinite(nav_sigma):
        raise ReferencingError("the navigation has no covariance to size the a-priori gate",
                               hint="set reference.nav_sigma (m)")
    objects = {s.object.id: s for s in sets}
    database = {oid: database_prior(s.object, s.world_from_object, nav_sigma, rc) for oid, s in objects.items()}
    size = (left.width, left.height)

    def frames(description: str, wanted=None):
        total = sum(t.count for t in log.topics() if t.name == log.topic_for(Role.STEREO_LEFT))
        with progress(description, total=total) as advance:
            for frame in log.stereo(start=rc.start, stop=rc.stop):
                advance(1)
                if wanted is not None and frame.t not in wanted:
                    continue
                if not track.covered(np.array([frame.t]))[0]:
                    yield frame, None
                    continue
                cams = camera_poses(track, body_from_left, np.array([frame.t]), left)
                yield frame, cams.world_from_camera(0) @ left_from_rect

    def cloud_of(frame):
        return lambda: stereo_cloud(frame.left, frame.right, rect, rc.stereo)

    results: dict[float, FrameResult] = {}
    outside = 0
    for frame, world_from_rect in frames("referencing stereo pairs"):
        if world_from_rect is None:
            outside += 1
            continue
        results[frame.t] = reference_frame(frame.t, cloud_of(frame), sets, database, rect, world_from_rect,
                                           rect_from_body, size, rc)
    reject_inconsistent(results, rc)
    for _ in range(TRACKING_PASSES):  # frames referenced by tracking are anchors for the next pass
        retry = tracking_priors(results, objects, rc)
        added = 0
        for frame, world_from_rect in frames("referencing by tracking", set(retry)) if retry else ():
            res = reference_frame(frame.t, cloud_of(frame), sets, retry[frame.t], rect, world_from_rect,
                                  rect_from_body, size, rc)
            if res.pose is not None:
                results[frame.t] = res
                added += 1
        if not added:
            break
    reject_inconsistent(results, rc)  # the frames referenced by tracking, against all their neighbours
    rows = [frame_row(results[t], truth, sets, rect, rect_from_body, left, rc) for t in sorted(results)]
    return rows, _tally(results, sets, outside)


def _tally(results: dict[float, FrameResult], sets: list[CpSet], outside: int) -> dict:
    """Per set and CP: the frames that had it in view, and those that identified it (a union's point counts for
    every set that names it). A CP identified where the prior did not predict it in view was in view too: the
    rate never exceeds 1."""
    own = [s for s in sets if not s.is_union]
    tally = {"in_view": {s.key: {n: 0 for (_, n), in s.members} for s in own},
             "identified": {s.key: {n: 0 for (_, n), in s.members} for s in own}, "outside_navigation": outside}
    by_key = {s.key: s for s in sets}
    for r in results.values():
        s = by_key.get(r.set_key)
        for what, points in (("in_view", set(r.in_view) | set(r.identified)), ("identified", r.identified)):
            for i in points:
                for sid, n in s.members[i]:
                    tally[what][f"{s.object.id}/{sid}"][n] += 1
    return tally
