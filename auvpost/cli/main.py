"""The auvpost command line: parses options and calls library actions; no logic lives here."""

from __future__ import annotations

import functools
import gc
import json
import logging
import sys
from dataclasses import replace
from pathlib import Path
from typing import Annotated, Optional

import typer
import yaml
from rich.console import Console
from rich.table import Table

from auvpost import progress
from auvpost.errors import AuvpostError, report_bug

app = typer.Typer(add_completion=False, no_args_is_help=True, pretty_exceptions_enable=False,
                  help="Offline post-processing of AUV inspection dives.")
_state = {"debug": False}
err_console = Console(stderr=True)
log = logging.getLogger("auvpost")


@app.callback()
def _root(
    debug: Annotated[bool, typer.Option("--debug", help="Show tracebacks of errors.")] = False,
    quiet: Annotated[bool, typer.Option("--quiet", "-q", help="No progress bars or warnings.")] = False,
) -> None:
    _state["debug"] = debug
    progress.set_quiet(quiet)
    logging.basicConfig(level=logging.ERROR if quiet else logging.WARNING, format="warning: %(message)s",
                        stream=sys.stderr)


EXIT_INPUT = 2  # the user's input or environment: one line says what and what to do
EXIT_BUG = 70  # EX_SOFTWARE: anything else is a bug of auvpost's; its traceback is saved, not shown


def guarded(fn):
    """The one error boundary of every command: auvpost's own errors → one line on stderr, exit 2; anything
    unexpected → one line naming the saved traceback, exit 70; --debug shows the traceback instead."""
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        try:
            return fn(*args, **kwargs)
        except (typer.Exit, typer.Abort, typer.TyperException):  # typer's own exits and usage errors
            raise
        except AuvpostError as err:
            if _state["debug"]:
                raise
            typer.echo(f"error: {err.one_line()}", err=True)
            raise typer.Exit(EXIT_INPUT) from None
        except Exception as err:  # noqa: BLE001 — the boundary: nothing unexpected leaves as a bare traceback
            if _state["debug"]:
                raise
            typer.echo(report_bug(err, kwargs.get("out") or kwargs.get("ws")), err=True)
            raise typer.Exit(EXIT_BUG) from None
    return wrapper


TopicOpt = Annotated[Optional[str], typer.Option(help="Override the topic found by message type.")]
ConfigOpt = Annotated[Optional[Path], typer.Option("--config", help="YAML config overlaid on the defaults.")]
ForceOpt = Annotated[bool, typer.Option("--force", help="Redo the step even if it is up to date.")]
StartOpt = Annotated[Optional[float], typer.Option(help="First stereo pair / image used (s, header stamp).")]
StopOpt = Annotated[Optional[float], typer.Option(help="Last stereo pair / image used (s, header stamp).")]
TruthOpt = Annotated[Optional[Path], typer.Option(help="The dive's truth/ folder (default: found beside the log).")]


def _outcome(result) -> str:
    """How a step went, for its one line: skipped, or its seconds."""
    return "up to date, skipped" if result.skipped else f"{result.seconds:.1f} s"


def _run_dive_step(run, dive: Path, out: Path, *, objects, config, overrides: dict, force: bool) -> None:
    """A step on one dive: its input resolved, the config of its folder overlaid, the action run, one line out."""
    from auvpost.config import load_config
    from auvpost.io.dive import DiveInput
    from auvpost.io.workspace import Workspace

    source = DiveInput.resolve(dive, objects=objects)
    cfg = load_config(dive_dir=source.folder, config_file=config, overrides=overrides)
    result = run(source, Workspace(out), cfg, force=force)
    typer.echo(f"{result.directory} ({_outcome(result)})")


def _read_overrides(nav_topic, sonar_topic, left_topic, right_topic) -> dict:
    topics = {k: v for k, v in {"nav": nav_topic, "sonar": sonar_topic, "left": left_topic, "right": right_topic}.items() if v}
    return {"ingest": {"topics": topics}} if topics else {}


@app.command()
@guarded
def info(
    log_path: Annotated[Path, typer.Argument(metavar="LOG", help="A .bag, .mcap, .db3, ROS 2 bag folder, dive folder, .xtf side-scan line, or an echosounder's .kmall, .all or .gsf (or a folder of them).")],
    as_json: Annotated[bool, typer.Option("--json", help="Print JSON for machines.")] = False,
    nav_topic: TopicOpt = None, sonar_topic: TopicOpt = None, left_topic: TopicOpt = None, right_topic: TopicOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Duration, topics (type, count, rate, role) and per-role timing health of a dive log."""
    from auvpost.config import load_config
    from auvpost.io.dive import open_log
    from auvpost.io.info import log_info
    from auvpost.io.xtf import XTF_SUFFIX, xtf_info

    if log_path.suffix.lower() == XTF_SUFFIX:
        summary = xtf_info(log_path)
        if as_json:
            typer.echo(json.dumps(summary, indent=2))
            return
        console = Console()
        console.print(f"[bold]{summary['path']}[/]  {summary['sonar']} side-scan, {summary['pings']} pings over "
                      f"{summary['duration_s']:.1f} s ({summary['ping_rate_hz']:.2f} Hz), {summary['fixes']} with a fix")
        table = Table("channel", "side", "frequency kHz", "bytes / sample")
        for c in summary["channels"]:
            table.add_row(c["name"], c["side"], f"{c['frequency_khz']:g}", str(c["bytes_per_sample"]))
        console.print(table)
        console.print(f"samples per ping {', '.join(map(str, summary['samples_per_ping']))}; slant range "
                      f"{', '.join(f'{r:g}' for r in summary['slant_ranges_m'])} m; positions {summary['coordinates']}"
                      + (f" from {summary['extent']['min']} to {summary['extent']['max']}" if summary["extent"] else ""),
                      highlight=False)
        return
    cfg = load_config(dive_dir=log_path if log_path.is_dir() else None, config_file=config,
                      overrides=_read_overrides(nav_topic, sonar_topic, left_topic, right_topic))
    with open_log(log_path, cfg.ingest) as dive:
        summary = log_info(dive)
    if as_json:
        typer.echo(json.dumps(summary, indent=2))
        return
    console = Console()
    console.print(f"[bold]{summary['path']}[/]  duration {summary['duration_s']:.1f} s, {summary['messages']} messages")
    for f in summary.get("files", []):
        extent = f["extent"]
        console.print(f"  {Path(f['path']).name}: {f['format']}, {f['sonar']}, {f['pings']} pings "
                      f"({f['ping_rate_hz']:.2f} Hz), {'/'.join(map(str, f['beams_per_ping']))} beams per ping"
                      + (f", lon {extent['lon'][0]:.6f}…{extent['lon'][1]:.6f}, lat {extent['lat'][0]:.6f}…"
                         f"{extent['lat'][1]:.6f}" if extent else ""), highlight=False)
    if "georef" in summary:
        g = summary["georef"]
        console.print(f"  placed in {g['crs']}, local origin E {g['origin_easting']:.0f} N {g['origin_northing']:.0f}",
                      highlight=False)
    table = Table("topic", "type", "count", "rate Hz", "role")
    for t in summary["topics"]:
        table.add_row(t["topic"], t["type"], str(t["count"]), f"{t['rate_hz']:.2f}", t["role"])
    console.print(table)
    for t in summary["topics"]:
        if "sidescan" in t:
            sss = t["sidescan"]
            freq = ", ".join(f"{f:g}" for f in sss["frequencies_khz"]) or "unknown"
            console.print(f"side-scan {t['topic']}: {t['count']} pings, {freq} kHz", highlight=False)
            for c in sss["channels"]:
                console.print(f"  {c['side']}: {'/'.join(map(str, c['samples_per_ping']))} samples per ping, slant "
                              f"range {'/'.join(f'{r:g}' for r in c['slant_ranges_m'])} m", highlight=False)
    if not summary["roles"]:
        return
    roles = Table("role", "stamp − record offset (mean ± std, s)", "largest gap s", "non-monotonic")
    for name, r in sorted(summary["roles"].items()):
        o = r["stamp_offset_s"]
        roles.add_row(name, f"{o['mean']:+.4f} ± {o['std']:.4f}", f"{r['largest_gap_s']:.3f}", str(r["non_monotonic"]))
    console.print(roles)
    for t in summary["topics"]:
        if "fields" not in t:
            continue
        console.print(f"\n[bold]{t['topic']}[/] has a type auvpost does not know, {t['type']}; its fields:")
        console.print("  " + ", ".join(f"{f['path']} ({f['type']})" for f in t["fields"]), highlight=False)
        if "suggested" in t:
            text = yaml.safe_dump({"ingest": {"custom": [t["suggested"]]}}, sort_keys=False)
            console.print("to read it, declare it in auvpost.yaml (check the units):", highlight=False)
            console.print(text.rstrip(), highlight=False, markup=False)


@app.command()
@guarded
def simulate(
    out: Annotated[Path, typer.Option("--out", help="New folder for the dive (log, objects.yaml, truth/).")],
    scene: Annotated[str, typer.Option(help="manifold, flat, breakwater or tank (a scanning sonar in a test tank).")] = "manifold",
    seed: Annotated[int, typer.Option(help="Random seed: the same seed gives the same dive.")] = 0,
    fmt: Annotated[str, typer.Option("--format", help="mcap, db3 (ROS 2 folder) or bag (ROS 1).")] = "mcap",
    duration: Annotated[Optional[float], typer.Option(help="Seconds of dive; default the whole mission.")] = None,
    image_size: Annotated[Optional[str], typer.Option(help="Camera resolution WxH, e.g. 640x480.")] = None,
    camera: Annotated[Optional[str], typer.Option(help="stereo (a calibrated pair) or mono (one camera, /camera/image_raw).")] = None,
    sonar_message: Annotated[Optional[str], typer.Option(help="detections, laserscan or pointcloud2.")] = None,
    scan_message: Annotated[Optional[str], typer.Option(help="Tank scan lines as pointcloud2, pointcloud or custom.")] = None,
    beams: Annotated[Optional[int], typer.Option(help="MBES beams per ping.")] = None,
    ping_rate: Annotated[Optional[float], typer.Option(help="MBES pings per second.")] = None,
    no_photo: Annotated[bool, typer.Option("--no-photo", help="Survey only, no stereo photo passes.")] = False,
    no_survey: Annotated[bool, typer.Option("--no-survey", help="No lawnmower survey (e.g. only the scan mission).")] = False,
    mission: Annotated[Optional[Path], typer.Option(help="A scan mission (plan scan's mission.yaml) flown last with a 3D laser scanner on /scanner/points.")] = None,
    imaging_sonar: Annotated[bool, typer.Option("--imaging-sonar", help="Log a forward-looking imaging sonar too.")] = False,
    sidescan: Annotated[bool, typer.Option("--sidescan", help="Log a side-scan sonar on the survey legs (sidescan.xtf).")] = False,
    gsf: Annotated[bool, typer.Option("--gsf", help="Also write the MBES soundings as GSF (dive.gsf), placed on the Earth.")] = False,
    extra_mesh: Annotated[Optional[Path], typer.Option(help="PLY/OBJ mesh placed as an extra object.")] = None,
    config: ConfigOpt = None,
) -> None:
    """Simulate an inspection dive with ground truth: MBES survey, stereo photo passes, real-world navigation."""
    from auvpost.config import load_config
    from auvpost.sim.dive import simulate as run_simulation

    sim: dict = {"scene": scene, "seed": seed, "format": fmt, "duration": duration, "photo_passes": not no_photo,
                 "survey": not no_survey}
    if mission is not None:
        sim["mission"] = str(mission)
    if extra_mesh is not None:
        sim["extra_mesh"] = str(extra_mesh)
    if image_size:
        try:
            width, height = (int(v) for v in image_size.lower().split("x"))
        except ValueError:
            raise typer.BadParameter("expected WxH, e.g. 640x480", param_hint="--image-size") from None
        sim["camera"] = {"width": width, "height": height}
    if camera is not None:
        sim.setdefault("camera", {})["rig"] = camera
    mbes = {k: v for k, v in {"message": sonar_message, "beams": beams, "rate": ping_rate}.items() if v is not None}
    if mbes:
        sim["mbes"] = mbes
    if scan_message is not None:
        sim["scanning_sonar"] = {"message": scan_message}
    if imaging_sonar:
        sim["imaging_sonar"] = {"enabled": True}
    if sidescan:
        sim["sidescan"] = {"enabled": True}
    if gsf:
        sim["gsf"] = True
    cfg = load_config(config_file=config, overrides={"sim": sim})
    path = run_simulation(cfg.sim, out)
    typer.echo(str(path))


@app.command("map")
@guarded
def map_(
    dive: Annotated[Path, typer.Argument(metavar="INPUT", help="A dive folder or a log.")],
    out: Annotated[Path, typer.Option("--out", help="The workspace folder.")],
    resolution: Annotated[Optional[float], typer.Option(help="Voxel edge, m (default 0.1).")] = None,
    objects: Annotated[Optional[Path], typer.Option(help="objects.yaml to match detections against.")] = None,
    static_pose: Annotated[Optional[str], typer.Option(help="Fixed sonar pose 'x y z qx qy qz qw' (tank, tripod).")] = None,
    nav_sigma: Annotated[Optional[float], typer.Option(help="σ (m) of the information map; default from the nav.")] = None,
    crs: Annotated[Optional[str], typer.Option(help="Projected CRS of geographic positions, e.g. EPSG:32631; default their UTM zone.")] = None,
    force: ForceOpt = False,
    nav_topic: TopicOpt = None, sonar_topic: TopicOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Occupancy voxel map from the MBES (a ROS log, or an echosounder's .kmall, .all or .gsf), elevation and
    information maps, and the objects found in them."""
    from auvpost.mapping.action import run

    overrides = _read_overrides(nav_topic, sonar_topic, None, None)
    mapping: dict = {k: v for k, v in {"resolution": resolution, "nav_sigma": nav_sigma}.items() if v is not None}
    if static_pose:
        try:
            mapping["static_pose"] = [float(v) for v in static_pose.replace(",", " ").split()]
        except ValueError:
            raise typer.BadParameter("expected 7 numbers", param_hint="--static-pose") from None
        if len(mapping["static_pose"]) != 7:
            raise typer.BadParameter("expected 7 numbers: x y z qx qy qz qw", param_hint="--static-pose")
    if mapping:
        overrides["map"] = mapping
    if crs:
        overrides.setdefault("ingest", {})["crs"] = crs
    _run_dive_step(run, dive, out, objects=objects, config=config, overrides=overrides, force=force)


@app.command()
@guarded
def model(
    dive: Annotated[Path, typer.Argument(metavar="INPUT", help="A dive folder, a log, or an echosounder's .kmall / .all / .gsf.")],
    out: Annotated[Path, typer.Option("--out", help="The workspace folder.")],
    object_id: Annotated[Optional[str], typer.Option("--object", help="Model this object (objects.yaml id or map detection) and crop to it.")] = None,
    objects: Annotated[Optional[Path], typer.Option(help="objects.yaml with the object (default: the dive's).")] = None,
    resolution: Annotated[Optional[float], typer.Option(help="The map's voxel edge, m: the returns are thinned to half of it.")] = None,
    force: ForceOpt = False,
    nav_topic: TopicOpt = None, sonar_topic: TopicOpt = None,
    config: ConfigOpt = None,
) -> None:
    """A 3D model of what the range sensor saw: returns placed at their own times, filtered, meshed (screened
    Poisson, trimmed to the returns), coloured by height; scored against the truth of a simulated dive."""
    from auvpost.surface.action import run

    overrides = _read_overrides(nav_topic, sonar_topic, None, None)
    if resolution is not None:
        overrides["map"] = {"resolution": resolution}
    if object_id:
        overrides["model"] = {"object": object_id}
    _run_dive_step(run, dive, out, objects=objects, config=config, overrides=overrides, force=force)


@app.command()
@guarded
def sidescan(
    source: Annotated[Path, typer.Argument(metavar="INPUT", help="A side-scan line (.xtf) or a folder of lines.")],
    out: Annotated[Path, typer.Option("--out", help="The workspace folder.")],
    resolution: Annotated[Optional[float], typer.Option(help="Mosaic cell, m (default 0.1).")] = None,
    crs: Annotated[Optional[str], typer.Option(help="The mosaic's projected CRS, e.g. EPSG:32619; default UTM.")] = None,
    objects: Annotated[Optional[Path], typer.Option(help="objects.yaml to match the contacts to (default: the lines' folder's, if any).")] = None,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """Side-scan waterfalls (slant-range corrected, normalised), a georeferenced mosaic and the contacts (matched
    to the a-priori objects)."""
    from auvpost.config import load_config
    from auvpost.io.workspace import Workspace
    from auvpost.sidescan.action import run

    options = {k: v for k, v in {"mosaic_resolution": resolution, "crs": crs}.items() if v is not None}
    folder = source if source.is_dir() else source.parent  # the dive's folder: its auvpost.yaml and objects.yaml
    cfg = load_config(dive_dir=folder, config_file=config, overrides={"sidescan": options} if options else None)
    if objects is None and (folder / "objects.yaml").exists():
        objects = folder / "objects.yaml"
    result = run(source, Workspace(out), cfg, objects=objects, force=force)
    typer.echo(f"{result.directory} ({_outcome(result)})")


@app.command()
@guarded
def reference(
    dive: Annotated[Path, typer.Argument(metavar="INPUT", help="A dive folder or a log.")],
    out: Annotated[Path, typer.Option("--out", help="The workspace folder.")],
    objects: Annotated[Optional[Path], typer.Option(help="objects.yaml with the CP models (default: the dive folder's).")] = None,
    truth: TruthOpt = None,
    method: Annotated[Optional[str], typer.Option(help="clique (default) or exhaustive (the paper's search).")] = None,
    refine_model: Annotated[Optional[Path], typer.Option("--refine-model", help="Write objects.yaml keeping only the reliably identified CPs.")] = None,
    start: StartOpt = None,
    stop: StopOpt = None,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """Stereo referencing to the objects' CP models, and the audit of the navigation against it."""
    from auvpost.config import load_config
    from auvpost.io.dive import DiveInput
    from auvpost.io.workspace import Workspace
    from auvpost.referencing.action import run as run_reference

    options = {k: v for k, v in {"method": method, "start": start, "stop": stop}.items() if v is not None}
    source = DiveInput.resolve(dive, objects=objects, truth=truth)
    cfg = load_config(dive_dir=source.folder, config_file=config, overrides={"reference": options} if options else None)
    result = run_reference(source, Workspace(out), cfg, refine_model=refine_model, force=force)
    a = json.loads((result.directory / "audit.json").read_text())
    state = _outcome(result)
    nav = a["nav_error_m"]["median"] if a["nav_error_m"] else None
    typer.echo(f"{result.directory} ({state}): {a['frames_referenced']}/{a['frames_with_model_in_view']} frames with a CP "
               f"model in view referenced, navigation error median {nav} m"
               + (f", wrong identifications {a['wrong_identifications']}" if "wrong_identifications" in a else ""))
    if refine_model is not None:
        typer.echo(f"refined model: {refine_model}")


@app.command()
@guarded
def run(
    pipeline: Annotated[Path, typer.Argument(help="A pipeline file, e.g. pipelines/survey.yaml.")],
    dives: Annotated[Optional[list[Path]], typer.Argument(metavar="DIVE...", help="Dive folders or bare logs.")] = None,
    out: Annotated[Optional[Path], typer.Option("--out", help="Folder of the workspaces, one per dive.")] = None,
    sets: Annotated[Optional[list[str]], typer.Option("--set", help="Override an option: tag.option=value.")] = None,
    validate: Annotated[bool, typer.Option("--validate", help="Check the pipeline and stop.")] = False,
    force: Annotated[bool, typer.Option("--force", help="Redo every stage.")] = False,
    from_stage: Annotated[Optional[str], typer.Option("--from", help="Redo this stage and those after it.")] = None,
    engine: Annotated[str, typer.Option(help="serial, process or dask.")] = "serial",
    workers: Annotated[Optional[int], typer.Option(help="Parallel workers (process / dask).")] = None,
    scheduler: Annotated[Optional[str], typer.Option(help="Dask scheduler address, tcp://host:8786 "
                                                          "(default: DASK_SCHEDULER_ADDRESS, else a local cluster).")] = None,
    memory_limit: Annotated[str, typer.Option(help="Memory limit per Dask worker.")] = "4GiB",
) -> None:
    """Run a declared pipeline over dives; finished stages are skipped, a failing dive does not stop the others."""
    from auvpost.pipeline.errors import PipelineError
    from auvpost.pipeline.runner import Engine, run_pipeline
    from auvpost.pipeline.spec import load_pipeline

    try:
        spec = load_pipeline(pipeline, sets=sets or [])
        if validate:
            typer.echo(f"{pipeline}: valid ({', '.join(s.tag for s in spec.stages)})")
            return
        if not dives or out is None:
            raise PipelineError("give at least one DIVE and --out", hint="auvpost run PIPELINE DIVE... --out DIR")
        try:
            mode = Engine(engine)
        except ValueError:
            raise PipelineError(f"unknown engine '{engine}'", hint="serial, process or dask") from None
        outcomes = run_pipeline(spec, dives, out, engine=mode, force=force, from_stage=from_stage, workers=workers,
                                scheduler=scheduler, memory_limit=memory_limit, quiet=not progress.enabled())
    except PipelineError as err:
        if _state["debug"]:
            raise
        for problem in err.problems:
            typer.echo(f"error: {problem}" + (f" — {err.hint}" if err.hint and len(err.problems) == 1 else ""), err=True)
        raise typer.Exit(2) from None
    table = Table("dive", *[s.tag for s in spec.stages], title=f"pipeline {spec.name}")
    for o in outcomes:
        table.add_row(o.dive, *[f"{s.status} {s.seconds:.1f} s" if s.status in ("done", "skipped") else s.status
                                for s in o.stages])
    Console().print(table)
    for o in outcomes:
        for s in o.stages:
            if s.error:
                typer.echo(f"error: {o.dive}: {s.stage}: {s.error}", err=True)
    typer.echo(str(out / "run_summary.json"))
    for o in outcomes:  # the reports last: what a user opens next
        report = Path(o.workspace) / "report" / "report.html"
        if report.exists() and any(s.status in ("done", "skipped") and s.stage == "report" for s in o.stages):
            typer.echo(f"report: {report}")
    if any(o.failed for o in outcomes):
        raise typer.Exit(1)


@app.command()
@guarded
def report(
    workspaces: Annotated[list[Path], typer.Argument(metavar="WS...", help="Workspaces of one or more dives.")],
    out: Annotated[Path, typer.Option("--out", help="Folder of the report (its report/ step).")],
    pdf: Annotated[bool, typer.Option("--pdf", help="Also print it to report.pdf (headless Chromium).")] = False,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """One self-contained HTML report (and report.json) of one dive, or of a campaign of several; --pdf adds
    report.pdf."""
    from auvpost.config import load_config
    from auvpost.io.workspace import Workspace
    from auvpost.report.action import run as run_report
    from auvpost.report.errors import ReportError

    missing = [str(w) for w in workspaces if not w.is_dir()]
    if missing:
        raise ReportError(f"workspace {missing[0]} does not exist", hint="give folders written by auvpost run / map")
    cfg = load_config(config_file=config).report
    if pdf:
        cfg = replace(cfg, pdf=True)
    result = run_report([Workspace(w) for w in workspaces], Workspace(out), cfg, force=force)
    typer.echo(str(result.directory / "report.html"))


@app.command()
@guarded
def reconstruct(
    source: Annotated[Path, typer.Argument(metavar="INPUT", help="A dive folder / log, or a folder of images.")],
    out: Annotated[Path, typer.Option("--out", help="The workspace folder.")],
    object_id: Annotated[Optional[str], typer.Option("--object", help="Only the images that see this object.")] = None,
    start: StartOpt = None,
    stop: StopOpt = None,
    objects: Annotated[Optional[Path], typer.Option(help="objects.yaml (default: the dive folder's).")] = None,
    truth: TruthOpt = None,
    no_correction: Annotated[bool, typer.Option("--no-correction", help="No grey-world + CLAHE correction.")] = False,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """A photogrammetric, textured 3D model: SfM (pycolmap), SGBM + TSDF, texture; accuracy when the truth is known."""
    from auvpost.config import load_config
    from auvpost.io.workspace import Workspace
    from auvpost.photogrammetry.action import run as run_reconstruct

    options = {k: v for k, v in {"object": object_id, "start": start, "stop": stop}.items() if v is not None}
    if no_correction:
        options["correct"] = False
    folder = source if source.is_dir() else source.parent
    cfg = load_config(dive_dir=folder, config_file=config, overrides={"reconstruct": options} if options else None)
    result = run_reconstruct(source, Workspace(out), cfg, objects=objects, truth=truth, force=force)
    m = json.loads((result.directory / "metrics.json").read_text())
    state = _outcome(result)
    typer.echo(f"{result.directory} ({state}): {m['images_registered']}/{m['images_selected']} images registered, "
               f"scale error {m['scale_error']}, F@2cm {m.get('fscore', {}).get('0.02')}")


plan_app = typer.Typer(no_args_is_help=True, help="Plan the follow-up dive, and audit the coverage of this one.")
app.add_typer(plan_app, name="plan")
ObjectOpt = Annotated[str, typer.Option("--object", help="The object (objects.yaml id or detection id).")]
GapOpt = Annotated[Optional[str], typer.Option(help="Only this gap of `plan coverage` (e.g. gap_1).")]
PointOpt = Annotated[Optional[str], typer.Option(help="'x,y' or 'x,y,z' in the map frame, m.")]
ForbiddenOpt = Annotated[Optional[list[str]], typer.Option("--forbidden", help="A forbidden zone polygon (repeatable).")]


def _point(text: str | None, what: str, default: list[float] | None = None):
    import numpy as np

    if text is None:
        if default is None:
            raise typer.BadParameter("required", param_hint=what)
        return np.asarray(default, float)
    try:
        values = [float(v) for v in text.replace(",", " ").split()]
    except ValueError:
        raise typer.BadParameter("expected 'x,y' or 'x,y,z'", param_hint=what) from None
    if len(values) not in (2, 3):
        raise typer.BadParameter("expected 'x,y' or 'x,y,z'", param_hint=what)
    return np.asarray(values, float)


def _plan_config(config: Path | None, overrides: dict | None = None):
    from auvpost.config import load_config

    return load_config(config_file=config, overrides=overrides)


def _print_plan(result, summary_name: str = "summary.json") -> None:
    summary = json.loads((result.directory / summary_name).read_text())
    check = summary.get("check", {})
    state = _outcome(result)
    typer.echo(f"{result.directory} ({state}): {summary.get('length_m', 0):.1f} m, "
               f"check {'ok' if check.get('ok') else 'FAILED ' + json.dumps(check.get('violations'))}")


@plan_app.command("survey")
@guarded
def plan_survey(
    ws: Annotated[Path, typer.Argument(metavar="WS", help="Workspace (its map, when there is one, gives depth and check).")],
    polygon: Annotated[str, typer.Option(help="Survey polygon 'x1,y1 x2,y2 …' (map frame, m) or a file with the list.")],
    start: PointOpt = None, finish: PointOpt = None, forbidden: ForbiddenOpt = None,
    altitude: Annotated[Optional[float], typer.Option(help="m above the seabed (sets the swath).")] = None,
    depth: Annotated[Optional[float], typer.Option(help="Constant survey depth, m (default: from the map).")] = None,
    overlap: Annotated[Optional[float], typer.Option(help="Share of the swath shared by neighbouring tracks.")] = None,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """Meander survey tracks over a polygon with the fewest turns, around forbidden zones."""
    from auvpost.io.workspace import Workspace
    from auvpost.planning.action import run_survey
    from auvpost.planning.environment import load_polygon

    survey = {k: v for k, v in {"altitude": altitude, "depth": depth, "overlap": overlap}.items() if v is not None}
    cfg = _plan_config(config, {"plan": {"survey": survey}} if survey else None)
    area = load_polygon(polygon, "--polygon")
    zones = [load_polygon(z, "--forbidden") for z in forbidden or []]
    corner = list(area.exterior.coords)[0]
    result = run_survey(Workspace(ws), cfg, polygon=area, forbidden=zones, start=_point(start, "--start", list(corner))[:2],
                        finish=_point(finish, "--finish", list(corner))[:2], force=force)
    _print_plan(result)


def _object_plan(name: str, action: str, summary: str) -> None:
    """Register `plan NAME WS --object ID [--gap GAP]`, which runs auvpost.planning.action.<action>."""
    def command(
        ws: Annotated[Path, typer.Argument(metavar="WS", help="Workspace with a map.")],
        object_id: ObjectOpt,
        gap: GapOpt = None,
        force: ForceOpt = False,
        config: ConfigOpt = None,
    ) -> None:
        from auvpost.io.workspace import Workspace
        from auvpost.planning import action as planning

        run_plan = getattr(planning, action)
        _print_plan(run_plan(Workspace(ws), _plan_config(config), object_id=object_id, gap=gap, force=force))

    command.__doc__ = summary
    command.__name__ = f"plan_{name}"
    plan_app.command(name)(guarded(command))


_object_plan("photo", "run_photo", "Information-biased RRT photo passes over an object, compared with a lawnmower.")
_object_plan("scan", "run_scan", "Next-best-view scanning of a tall object (or of one coverage gap) on the voxel map.")


@plan_app.command("tour")
@guarded
def plan_tour(
    ws: Annotated[Path, typer.Argument(metavar="WS", help="Workspace (its map, when there is one, checks the tour).")],
    objects: Annotated[Path, typer.Option(help="objects.yaml with the CP sets and targets.")],
    start: PointOpt = None, finish: PointOpt = None,
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """The order of CP sets and targets over several objects: fewest transitions, then shortest."""
    from auvpost.io.workspace import Workspace
    from auvpost.planning.action import run_tour

    result = run_tour(Workspace(ws), _plan_config(config), objects=objects, start=_point(start, "--start", [0.0, 0.0]),
                      finish=None if finish is None else _point(finish, "--finish"), force=force)
    _print_plan(result)


@plan_app.command("coverage")
@guarded
def plan_coverage(
    dive: Annotated[Path, typer.Argument(metavar="INPUT", help="The dive folder or log.")],
    ws: Annotated[Path, typer.Argument(metavar="WS", help="Its workspace, with the map.")],
    force: ForceOpt = False,
    config: ConfigOpt = None,
) -> None:
    """Coverage audit of the logged dive: camera and sonar coverage of each object, and the gaps."""
    from auvpost.config import load_config
    from auvpost.io.dive import DiveInput
    from auvpost.io.workspace import Workspace
    from auvpost.planning.action import run_coverage

    source = DiveInput.resolve(dive)
    result = run_coverage(source, Workspace(ws), load_config(dive_dir=source.folder, config_file=config), force=force)
    data = json.loads((result.directory / "coverage.json").read_text())
    for oid, s in data["objects"].items():
        typer.echo(f"{oid}: camera {s['camera_seen']:.1%} (≥{s['min_views']} views {s['camera_seen_min_views']:.1%}), "
                   f"sonar confirmed {s['sonar_confirmed']:.1%}, {len(s['gaps'])} gaps")
    typer.echo(str(result.directory / "coverage.json"))


@plan_app.command("check")
@guarded
def plan_check(
    mission: Annotated[Path, typer.Argument(metavar="MISSION", help="A mission.yaml.")],
    ws: Annotated[Path, typer.Argument(metavar="WS", help="Workspace with the map to check against.")],
    forbidden: ForbiddenOpt = None,
    config: ConfigOpt = None,
) -> None:
    """Check a mission against the map and the vehicle limits; exit code 1 when it breaks one."""
    from auvpost.io.workspace import Workspace
    from auvpost.planning.action import check
    from auvpost.planning.environment import load_polygon

    zones = [load_polygon(z, "--forbidden") for z in forbidden or []]
    report = check(mission, Workspace(ws), _plan_config(config), forbidden=zones)
    typer.echo(json.dumps(report.as_dict(), indent=2))
    if not report.ok:
        raise typer.Exit(1)


def main() -> None:
    try:
        app()
    finally:
        # the process ends here: what it holds is left to the operating system instead of being collected object by
        # object at shutdown (numba's dispatchers and LLVM's modules: 0.5-1 s of a fresh `auvpost map`)
        gc.freeze()


if __name__ == "__main__":
    main()
