"""The `plan` actions: each makes one plan into WS/plan/<name>/ (mission.yaml, tracks.geojson, summary.json with
the validator's report) or the coverage audit into WS/plan/coverage/; see docs/mission.md."""

from __future__ import annotations

import json
import time
from pathlib import Path

import numpy as np
from shapely.geometry import Polygon

from auvpost.config import Config, as_dict
from auvpost.io.bag import DiveLog
from auvpost.io.dive import DiveInput
from auvpost.io.objects import load_objects
from auvpost.io.workspace import StepResult, Workspace, write_json
from auvpost.planning.check import CheckReport, check_mission
from auvpost.planning.config import PlanConfig
from auvpost.planning.coverage import OccupiedVoxels, audit_object, dive_cameras
from auvpost.planning.dubins import route
from auvpost.planning.environment import Environment, workspace_georef, workspace_information, workspace_map
from auvpost.planning.errors import PlanningError
from auvpost.planning.mission import Action, Mission, MissionElement, Motion, load_mission, write_mission
from auvpost.planning.photo import plan_photo
from auvpost.planning.scan import predicted_observer, scan_mission, scan_setup
from auvpost.planning.survey import plan_survey, survey_coverage, swath_width
from auvpost.planning.tour import order_visits, tour_stats, visits_of
from auvpost.progress import progress

SURVEY_MARGIN = 0.5  # m above the safety distance over the highest structure (the validator is conservative by a voxel)


def _map_inputs(ws: Workspace) -> dict[str, Path]:
    path = ws.step_dir("map") / "voxels.npz"
    if not path.exists():
        raise PlanningError(f"{ws.root} has no map ({path} is missing)", hint="run `auvpost map DIVE --out WS` first")
    return {"map": path, "detections": ws.step_dir("map") / "detections.json"}


def object_region(ws: Workspace, object_id: str) -> dict:
    """The map's detection of an object (by its objects.yaml id, or the detection's own id)."""
    dets = json.loads((ws.step_dir("map") / "detections.json").read_text())["detections"]
    for d in dets:
        if object_id in (d["matched_object"], d["id"]):
            return d
    known = ", ".join(str(d["matched_object"] or d["id"]) for d in dets) or "none"
    raise PlanningError(f"object '{object_id}' is not among the map's detections (known: {known})",
                        hint="give one of them to --object, or map with --objects objects.yaml")


def _publish(ws: Workspace, out: Path, mission: Mission, env: Environment, config: PlanConfig, stats: dict) -> CheckReport:
    report = check_mission(mission, env, config)
    mission.georef = workspace_georef(ws)
    write_mission(out, mission)
    write_json(out / "summary.json", {**stats, "kind": mission.kind, "length_m": round(mission.length, 2),
                                      "duration_s": round(mission.length / mission.speed, 1),
                                      "elements": len(mission.elements), "min_clearance_m": round(report.min_clearance_m, 3),
                                      "check": report.as_dict()})
    return report


def _cfg(config: Config, **extra) -> dict:
    return {"plan": as_dict(config.plan), **extra}


def run_survey(ws: Workspace, config: Config, *, polygon: Polygon, forbidden: list[Polygon], start: np.ndarray,
               finish: np.ndarray, force: bool = False) -> StepResult:
    """Meander tracks over the polygon; the map of the workspace (when there is one) gives the depth and the check."""
    pc = config.plan
    has_map = (ws.step_dir("map") / "voxels.npz").exists()
    inputs = _map_inputs(ws) if has_map else {}

    def build(out: Path) -> None:
        env = Environment.from_workspace(ws, forbidden) if has_map else Environment.empty(forbidden)
        if pc.survey.depth is not None:
            z = -pc.survey.depth
        else:
            ground, top = env.ground_level(polygon), env.ground_top(polygon)
            if not np.isfinite(ground):
                raise PlanningError("no seabed depth for the survey polygon (no map over it)",
                                    hint="set plan.survey.depth (--depth) or plan over a mapped workspace")
            # the altitude over the seabed, but never closer than the safety distance to the highest structure
            z = max(ground + pc.survey.altitude, top + pc.vehicle.safety_distance + SURVEY_MARGIN)
        mission = plan_survey(polygon, config=pc, z=z, start=start, finish=finish, forbidden=forbidden, frame=env.frame)
        tracks = [e for e in mission.elements if e.motion is Motion.TRACK]
        width = swath_width(pc)
        _publish(ws, out, mission, env, pc, {
            "tracks": len(tracks), "turns": max(len(tracks) - 1, 0), "swath_m": round(width, 3),
            "track_spacing_m": round(width * (1 - pc.survey.overlap), 3), "depth_m": round(-z, 3),
            "expected_coverage": round(survey_coverage(mission, polygon, forbidden, width), 4),
            "polygon": [list(c) for c in polygon.exterior.coords],
            "forbidden": [[list(c) for c in z.exterior.coords] for z in forbidden]})

    cfg = _cfg(config, polygon=list(polygon.exterior.coords), forbidden=[list(z.exterior.coords) for z in forbidden],
               start=list(map(float, start)), finish=list(map(float, finish)))
    return ws.run_step("plan/survey", inputs=inputs, config=cfg, build=build, force=force)


def run_photo(ws: Workspace, config: Config, *, object_id: str, gap: str | None = None, force: bool = False) -> StepResult:
    """RRT photo passes over an object (or over one gap of the coverage audit), against a lawnmower."""
    inputs = _map_inputs(ws)
    if gap is not None:
        inputs["gaps"] = ws.step_dir("plan/coverage") / "coverage.json"

    def build(out: Path) -> None:
        env = Environment.from_workspace(ws)
        region = object_region(ws, object_id)
        bbox_min, bbox_max = np.array(region["bbox_min"]), np.array(region["bbox_max"])
        if gap is not None:
            g = _gap(ws, object_id, gap)
            bbox_min[:2], bbox_max[:2] = g["bbox_min"][:2], g["bbox_max"][:2]
        info = workspace_information(ws)
        mission, stats = plan_photo(env, info, bbox_min=bbox_min, bbox_max=bbox_max, config=config.plan,
                                    object_id=object_id, frame=env.frame)
        _publish(ws, out, mission, env, config.plan, {**stats, "object": object_id, "gap": gap})

    name = f"plan/photo_{object_id}" + (f"_{gap}" if gap else "")
    return ws.run_step(name, inputs=inputs, config=_cfg(config, object=object_id, gap=gap), build=build, force=force)


def run_photo_plans(ws: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """Photo passes over every detected object (the follow-up dive), each its own plan; returns the last result
    with the total time (a workspace whose map found nothing plans nothing)."""
    dets = json.loads((ws.step_dir("map") / "detections.json").read_text())["detections"]
    results = [run_photo(ws, config, object_id=d["matched_object"] or d["id"], force=force) for d in dets]
    seconds = sum(r.seconds for r in results)
    return StepResult("plan/photo", ws.step_dir("plan"), skipped=all(r.skipped for r in results), seconds=seconds)


def _gap(ws: Workspace, object_id: str, gap: str) -> dict:
    path = ws.step_dir("plan/coverage") / "coverage.json"
    if not path.exists():
        raise PlanningError(f"no coverage audit in {ws.root}", hint="run `auvpost plan coverage DIVE WS` first")
    objects = json.loads(path.read_text())["objects"]
    for g in objects.get(object_id, {}).get("gaps", []):
        if g["id"] == gap:
            return g
    raise PlanningError(f"no gap '{gap}' of object '{object_id}' in {path}", hint="see its gaps list")


def run_scan(ws: Workspace, config: Config, *, object_id: str, gap: str | None = None, force: bool = False) -> StepResult:
    """Next-best views of an object (or of one gap of the coverage audit), planned on the map (each view's scan
    predicted from the map)."""
    pc = config.plan
    inputs = _map_inputs(ws)
    if gap is not None:
        inputs["gaps"] = ws.step_dir("plan/coverage") / "coverage.json"

    def build(out: Path) -> None:
        env = Environment.from_workspace(ws)
        region = _gap(ws, object_id, gap) if gap is not None else object_region(ws, object_id)
        vm = env.voxels.coarsened(pc.scan.resolution)
        nbv, start = scan_setup(vm, [region], pc)
        views, legs, history = nbv.run(start, 0.0, predicted_observer(nbv))
        mission = scan_mission(views, legs, object_id, pc, env.frame)
        _publish(ws, out, mission, env, pc, {"object": object_id, "gap": gap, "views": len(views),
                                         "frontier_per_view": [h.frontier for h in history[1:]],
                                         "path_length_per_view_m": [round(h.path_length_m, 2) for h in history[1:]]})

    name = f"plan/scan_{object_id}" + (f"_{gap}" if gap else "")
    return ws.run_step(name, inputs=inputs, config=_cfg(config, object=object_id, gap=gap), build=build, force=force)


def run_tour(ws: Workspace, config: Config, *, objects: Path, start: np.ndarray, finish: np.ndarray | None,
             force: bool = False) -> StepResult:
    """The inspection tour over the objects' CP sets and targets."""
    pc = config.plan
    has_map = (ws.step_dir("map") / "voxels.npz").exists()
    inputs = {"objects": objects, **(_map_inputs(ws) if has_map else {})}

    def build(out: Path) -> None:
        models = load_objects(objects)
        visits = visits_of(models)
        if not visits:
            raise PlanningError(f"{objects} has no object with a CP set", hint="see docs/objects.md")
        order, exact = order_visits(visits, start, finish)
        env = Environment.from_workspace(ws) if has_map else Environment.empty()
        tops = {m.id: float(np.max(m.to_world(np.array([p for s in m.cp_sets.values() for p in s.values()]))[:, 2]))
                for m in models}
        elements, here = [], (np.array([start[0], start[1], start[2] if len(start) > 2 else -pc.vehicle.min_depth]), 0.0)
        for k in order:
            v = visits[k]
            z = tops[v.object] + pc.photo.altitude
            goal = np.array([v.position[0], v.position[1], z])
            heading = float(np.arctan2(goal[1] - here[0][1], goal[0] - here[0][0]))
            path = route([(*here[0], here[1]), (*goal, heading)], pc.vehicle.turn_radius, pc.sample_spacing)
            elements.append(MissionElement(Motion.TRANSIT, path, Action.TARGET_PHOTOGRAPHY, object=v.object,
                                           cp_set=v.cp_set, fallback_cp_sets=list(v.fallback), targets=list(v.targets)))
            here = (goal, heading)
        mission = Mission("tour", env.frame, elements, pc.vehicle.speed)
        _publish(ws, out, mission, env, pc, {**tour_stats(visits, order, start, finish), "exact": exact,
                                         "order": [f"{visits[k].object}/{visits[k].cp_set}" for k in order]})

    cfg = _cfg(config, start=list(map(float, start)), finish=None if finish is None else list(map(float, finish)))
    return ws.run_step("plan/tour", inputs=inputs, config=cfg, build=build, force=force)


def run_coverage(dive: DiveInput, ws: Workspace, config: Config, *, force: bool = False) -> StepResult:
    """Coverage audit of the logged dive for every detected object."""
    inputs = {"log": dive.log, **_map_inputs(ws)}

    def build(out: Path) -> None:
        t0 = time.perf_counter()
        vm, frame = workspace_map(ws)
        occupied = OccupiedVoxels.of(vm)
        with DiveLog(dive.log, options=config.ingest) as log:
            cams = dive_cameras(log)
        dets = json.loads((ws.step_dir("map") / "detections.json").read_text())["detections"]
        result = {}
        with progress("coverage audit", total=len(dets)) as advance:
            for d in dets:
                stats, _, _ = audit_object(occupied, cams, np.array(d["bbox_min"]), np.array(d["bbox_max"]), config.plan)
                result[d["matched_object"] or d["id"]] = stats
                advance(1)
        write_json(out / "coverage.json", {"frame": frame, "objects": result, "seconds": round(time.perf_counter() - t0, 3)})

    return ws.run_step("plan/coverage", inputs=inputs, config=_cfg(config, ingest=as_dict(config.ingest)), build=build,
                       force=force)


def check(mission_path: Path, ws: Workspace, config: Config, *, forbidden: list[Polygon] = ()) -> CheckReport:
    """The independent validator on a mission file."""
    mission = load_mission(mission_path)
    return check_mission(mission, Environment.from_workspace(ws, list(forbidden)), config.plan)
