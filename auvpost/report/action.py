"""`auvpost report WS...`: one self-contained HTML page — figures embedded as data URIs, interactive 3D views drawn
by plotly.js inlined once, nothing fetched — and report.json with the same content (JSON first, HTML from it);
with several workspaces, a campaign table compares the dives first; with `pdf`, report.pdf printed from the page
by headless Chromium."""

from __future__ import annotations

import base64
import csv
import html
import json
import shutil
import subprocess
import tempfile
from pathlib import Path

import numpy as np
import tifffile
import yaml
from PIL import Image

from auvpost.config import as_dict
from auvpost.io.exports import hillshade
from auvpost.io.workspace import MARKER, StepResult, Workspace, write_json, write_text
from auvpost.report import figures, views
from auvpost.report.config import ReportConfig
from auvpost.report.errors import ReportError

STEP = "report"
STEPS = ("ingest", "map", "sidescan", "reference", "reconstruct", "plan/coverage")
CONTACT_KEYS = ("id", "file", "ping", "channel", "sample", "x", "y", "lat", "lon", "height", "score", "looks", "matched_object")
SNIPPET = (48, 3.0)  # a contact's snippet: pings either side, m of ground range either side
AUDIT_KEYS = ("frames_total", "frames_with_model_in_view", "frames_referenced", "frames_referenced_by_tracking",
              "frames_ambiguous", "wrong_identifications", "frames_with_4_cps_visible", "referenced_share_of_those")
AUDIT_ERRORS = ("nav_error_m", "nav_depth_error_m", "nav_heading_error_deg", "predicted_position_sigma_m",
                "position_error_vs_truth_m", "nav_error_vs_truth_m", "heading_error_vs_truth_deg",
                "nav_heading_error_vs_truth_deg")


def _load_json(path: Path) -> dict | None:
    return json.loads(path.read_text()) if path.exists() else None


def _grid(path: Path) -> np.ndarray:
    return tifffile.imread(path)[::-1]  # files are north-up; figures want row 0 south


def _slices(map_dir: Path, summary: dict, count: int):
    """Occupancy states on horizontal planes from the seabed up through the tallest detection."""
    from auvpost.mapping.store import load_map
    from auvpost.mapping.voxels import logodds
    vm, _ = load_map(map_dir / "voxels.npz")
    g = summary["elevation_grid"]
    res = vm.resolution
    rows, cols = g["shape"]
    i0, j0 = int(round(g["x0"] / res)), int(round(g["y0"] / res))
    elevation = _grid(map_dir / "elevation.tif")
    ground = float(np.nanmedian(elevation))
    top = max([d["bbox_max"][2] for d in summary["detections"]] + [ground + 1.0])
    extent = (g["x0"], g["x0"] + cols * res, g["y0"], g["y0"] + rows * res)
    jj, ii = np.mgrid[j0:j0 + rows, i0:i0 + cols]
    out = []
    for z in np.linspace(ground + 0.3, top - 0.2, count):
        k = int(np.floor(z / res))
        lo = vm.lookup(np.stack([ii.ravel(), jj.ravel(), np.full(ii.size, k)], axis=1)).reshape(rows, cols)
        state = np.where(np.isnan(lo), 0, np.where(lo > logodds(0.5), 2, 1))
        out.append((float(z), state, extent))
    return out


MODEL_KEYS = ("images_selected", "images_registered", "scale_error", "scale_reference", "camera_position_rmse_m",
              "placement_error_m", "placement_error_deg", "accuracy_median_m", "completeness_median_m", "triangles", "seconds")
PLAN_KEYS = ("kind", "length_m", "duration_s", "min_clearance_m")


def plan_steps(ws: Workspace) -> list[str]:
    """The finished plans of a workspace (plan/<name>, the coverage audit aside)."""
    root = ws.step_dir("plan")
    if not root.is_dir():
        return []
    return sorted(f"plan/{d.name}" for d in root.iterdir() if d.is_dir() and d.name != "coverage" and (d / MARKER).exists())


def _plans(ws: Workspace) -> dict[str, dict]:
    out = {}
    for step in plan_steps(ws):
        folder = ws.step_dir(step)
        mission = yaml.safe_load((folder / "mission.yaml").read_text())
        path = np.concatenate([np.asarray(e["path"], float).reshape(-1, 3) for e in mission["elements"]])
        out[step.split("/", 1)[1]] = {"summary": _load_json(folder / "summary.json"), "path": path}
    return out


def dive_section(ws: Workspace, cfg: ReportConfig) -> dict:
    """Everything the report shows of one workspace: numbers and figures (PNG bytes)."""
    info = _load_json(ws.step_dir("ingest") / "info.json")
    summary = _load_json(ws.step_dir("map") / "summary.json")
    if info is None and summary is None and not (ws.step_dir("sidescan") / MARKER).exists():
        raise ReportError(f"workspace {ws.root} has no finished step to report",
                          hint="run `auvpost run`, `auvpost map` or `auvpost sidescan` first")
    section: dict = {"name": ws.root.name, "workspace": str(ws.root), "figures": {}, "timings": {}}
    for step in (*STEPS, *plan_steps(ws)):
        marker = ws.marker(step)
        if marker:
            section["timings"][step] = marker.get("seconds", 0.0)
    detections = summary["detections"] if summary else []
    nav = truth = None  # (t, x, y, z, yaw) rows of the ingest's tracks
    if info:
        section["dive"] = {k: info[k] for k in ("path", "duration_s", "messages")}
        section["topics"] = info["topics"]
        nav_path = ws.step_dir("ingest") / "navigation.csv"
        if nav_path.exists():
            nav = np.loadtxt(nav_path, delimiter=",", skiprows=1, ndmin=2)
            truth_path = ws.step_dir("ingest") / "truth.csv"
            truth = np.loadtxt(truth_path, delimiter=",", skiprows=1, ndmin=2) if truth_path.exists() else None
            section["figures"]["trajectory"] = figures.trajectory(nav, truth, detections, cfg.dpi)
            if truth is not None and len(truth) == len(nav):
                err = np.hypot(nav[:, 1] - truth[:, 1], nav[:, 2] - truth[:, 2])
                section["nav_error_vs_truth_m"] = {"median": float(np.median(err)), "p95": float(np.percentile(err, 95)),
                                                   "max": float(err.max())}
                section["figures"]["navigation error"] = figures.nav_error(nav, truth, cfg.dpi)
    if summary:
        keys = ("resolution", "rays_integrated", "voxels_occupied", "voxels_free", "nav_sigma_m", "seconds", "peak_memory_mb")
        section["map"] = {k: summary[k] for k in keys}
        georef = summary.get("georef")
        if georef:  # the frame's place on the Earth: projected and geographic
            section["map"] |= {"crs": georef["crs"],
                               "origin (easting, northing m)": f"{georef['origin_easting']:.2f}, {georef['origin_northing']:.2f}",
                               "origin (lon, lat °, WGS 84)": f"{georef['origin_lon']:.7f}, {georef['origin_lat']:.7f}"}
        section["detections"] = detections
        g = summary["elevation_grid"]
        rows, cols = g["shape"]
        extent = (g["x0"], g["x0"] + cols * g["resolution"], g["y0"], g["y0"] + rows * g["resolution"])
        map_dir = ws.step_dir("map")
        elevation = _grid(map_dir / "elevation.tif")
        section["figures"]["elevation"] = figures.grid(elevation, extent, "elevation (gridded from the soundings, hillshade)",
                                                       "z (m)", detections, cfg.dpi, hillshade(elevation, g["resolution"]))
        section["figures"]["information"] = figures.grid(_grid(map_dir / "information.tif"), extent, "information I = B * G",
                                                         "I", detections, cfg.dpi)
        section["figures"]["occupancy slices"] = figures.occupancy_slices(_slices(map_dir, summary, cfg.occupancy_slices), cfg.dpi)
    audit = _load_json(ws.step_dir("reference") / "audit.json")
    if audit:
        section["audit"] = {k: audit.get(k) for k in AUDIT_KEYS}
        section["audit_errors"] = {k: audit[k] for k in AUDIT_ERRORS if audit.get(k)}
        frames = [r for r in csv.DictReader((ws.step_dir("reference") / "frames.csv").open()) if r["referenced"] == "1"]
        if frames:
            col = lambda k: np.array([float(r[k]) if r.get(k) else np.nan for r in frames])  # noqa: E731
            truth_err = col("position_error_vs_truth_m")
            section["figures"]["navigation audit (stereo referencing)"] = figures.referencing(
                col("t"), col("nav_error_m"), col("position_sigma_m"),
                truth_err if np.isfinite(truth_err).any() else None, cfg.dpi)
    model = _load_json(ws.step_dir("reconstruct") / "metrics.json")
    if model:
        section["model"] = {k: model.get(k) for k in MODEL_KEYS} | {f"F@{k} m": v for k, v in model.get("fscore", {}).items()}
    ranged = _load_json(ws.step_dir("model") / "metrics.json")
    if ranged:
        section["range_model"] = ({k: ranged.get(k) for k in ("returns_in_region", "points_kept", "triangles", "placement_error_m")}
                                  | {f"F@{k} m": v for k, v in ranged.get("fscore", {}).items()}
                                  | {f"vs photogrammetry: {k}": v for k, v in (ranged.get("photogrammetry") or {}).items()})
    coverage = _load_json(ws.step_dir("plan/coverage") / "coverage.json")
    if coverage:
        section["coverage"] = {oid: {k: v for k, v in c.items() if k != "gaps"} | {"gaps": len(c["gaps"]),
                               "largest_gap_m2": c["gaps"][0]["area_m2"] if c["gaps"] else 0.0}
                               for oid, c in coverage["objects"].items()}
    plans = _plans(ws)
    if plans:
        section["plans"] = {name: {k: p["summary"].get(k) for k in PLAN_KEYS} | {"check_ok": p["summary"]["check"]["ok"]}
                            for name, p in plans.items()}
        if summary:
            section["figures"]["plans"] = figures.plans(elevation, extent,
                                                        {n: p["path"] for n, p in plans.items()}, detections, cfg.dpi)
    _sidescan(ws, section, cfg)
    if section["timings"]:
        section["figures"]["timings"] = figures.timings(section["timings"], cfg.dpi)
    section["views"] = _views(ws, cfg, detections, plans, nav, truth) if cfg.views else {}
    return section


def _sidescan(ws: Workspace, section: dict, cfg: ReportConfig) -> None:
    """The side-scan step's products: its lines, the mosaic with the contacts, each line's waterfall, and a
    snippet of the waterfall around each contact."""
    folder = ws.step_dir("sidescan")
    summary = _load_json(folder / "summary.json")
    if not summary:
        return
    contacts = json.loads((folder / "contacts.json").read_text())
    section["sidescan"] = {"crs": summary["crs"], "lines": len(summary["lines"]),
                           "pings": sum(line["pings"] for line in summary["lines"]), "contacts": len(contacts)}
    section["contacts"] = [{k: c.get(k) for k in CONTACT_KEYS} for c in contacts]
    section["figures"]["side-scan mosaic"] = figures.mosaic(folder / "mosaic.tif", contacts, cfg.dpi)
    cells = {line["file"]: line["ground_cell_m"] for line in summary["lines"]}
    for line in summary["lines"]:
        stem = Path(line["file"]).stem
        waterfall = np.asarray(Image.open(folder / f"waterfall_{stem}.png"))
        section["figures"][f"side-scan waterfall {line['file']}"] = figures.picture(waterfall, 1000)
        half = waterfall.shape[1] // 2
        for c in (c for c in contacts if c["file"] == line["file"]):
            b = int(round(c["ground_range"] / cells[c["file"]]))
            col = half - 1 - b if c["channel"] == "port" else half + b
            reach = int(round(SNIPPET[1] / cells[c["file"]]))
            rows = slice(max(0, c["ping"] - SNIPPET[0]), c["ping"] + SNIPPET[0])
            crop = waterfall[rows, max(0, col - reach): col + reach]
            if crop.size:
                section["figures"][f"side-scan {c['id']}: {c['channel']}, ping {c['ping']}, {c['height']:.1f} m high"] = \
                    figures.picture(crop, 240)


def _views(ws: Workspace, cfg: ReportConfig, detections: list[dict], plans: dict[str, dict], nav: np.ndarray | None,
           truth: np.ndarray | None) -> dict[str, dict]:
    """The 3D views of a dive: the model (reconstruct/model.ply) and the scene (occupied voxels, the navigation
    and true tracks — rows t, x, y, z, … — the plans, the detections' boxes); each as a plotly figure and a still."""
    track = lambda rows: None if rows is None else views.decimate(rows[:, 1:4], cfg.view_track_points)  # noqa: E731
    out = {}
    model_path = ws.step_dir("reconstruct") / "model.ply"
    if ws.marker("reconstruct") and model_path.exists():
        mesh = views.load_mesh(model_path, cfg.view_triangles)
        out["3D model"] = {"figure": views.model_figure(mesh, "3D model (reconstruct/model.glb)"),
                           "still": views.model_still(mesh, cfg.dpi)}
    data = views.SceneData(nav=track(nav), truth=track(truth),
                           plans={n: views.decimate(p["path"], cfg.view_track_points) for n, p in plans.items()},
                           boxes=[(d.get("matched_object") or d["id"], np.array(d["bbox_min"]), np.array(d["bbox_max"]))
                                  for d in detections])
    occupied = ws.step_dir("map") / "occupied.ply"
    if ws.marker("map") and occupied.exists():
        import open3d as o3d
        data.voxels = views.decimate(np.asarray(o3d.io.read_point_cloud(str(occupied)).points), cfg.view_voxels)
    if data.voxels is not None or data.nav is not None:
        out["3D scene"] = {"figure": views.scene_figure(data, "the map's occupied voxels, tracks, plans and objects"),
                           "still": views.scene_still(data, cfg.dpi)}
    return out


def _img(png: bytes, alt: str, css: str = "") -> str:
    cls = f' class="{css}"' if css else ""
    return (f'<figure{cls}><img alt="{html.escape(alt)}" src="data:image/png;base64,{base64.b64encode(png).decode()}">'
            f'<figcaption>{html.escape(alt)}</figcaption></figure>')


def _table(header: list[str], rows: list[list[object]]) -> str:
    """A table in a box that scrolls sideways when it is wider than the page (the page itself never does)."""
    head = "".join(f"<th>{html.escape(str(h))}</th>" for h in header)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(_fmt(v))}</td>" for v in r) + "</tr>" for r in rows)
    return f'<div class="wide"><table><thead><tr>{head}</tr></thead><tbody>{body}</tbody></table></div>'


def _fields(values: dict) -> str:
    """A record as a two-column table (one row per field): long field names stay readable at any width."""
    return _table(["", "value"], [[k, v] for k, v in values.items()])


def _fmt(v: object) -> str:
    if isinstance(v, float):
        return f"{v:.3f}"
    if isinstance(v, list):
        return ", ".join(_fmt(x) for x in v)
    return "—" if v is None else str(v)


# On screen the 3D views are interactive and their stills hidden; in print (and the PDF) the reverse, and every
# part of a dive starts a page.
CSS = """body{font-family:sans-serif;margin:2em auto;max-width:1100px;padding:0 1em;color:#222}h1{border-bottom:2px solid #246}
.wide{max-width:100%;overflow-x:auto}table{border-collapse:collapse;margin:1em 0}
td,th{border:1px solid #bbb;padding:3px 8px;font-size:90%}th{background:#eef}
figure{display:inline-block;margin:0.5em;max-width:100%}figure img{max-width:100%;height:auto}
figcaption{font-size:85%;color:#555}.view{width:100%;max-width:100%}.still{display:none}
@media print{body{max-width:none;margin:0}.view{display:none}.still{display:block}section.part{break-before:page}
h1+section.part{break-before:auto}
.wide{overflow:visible}table{font-size:80%}}"""

FIGURE_PARTS = {"trajectory": "Navigation", "navigation error": "Navigation", "elevation": "Map", "information": "Map",
                "occupancy slices": "Map", "navigation audit (stereo referencing)": "Navigation audit",
                "plans": "Plans for the next dive", "timings": "Timings"}
SIDESCAN_FIGURES = "side-scan"  # the prefix of the side-scan part's figures


def _dive_parts(s: dict, index: int) -> dict[str, list[str]]:
    """The parts of a dive's section, in reading order, each a list of HTML pieces."""
    parts: dict[str, list[str]] = {k: [] for k in ("Dive", "Navigation", "Map", "Side-scan", "3D scene", "Navigation audit",
                                                   "3D model", "Coverage audit", "Plans for the next dive", "Timings")}
    if "dive" in s:
        parts["Dive"].append(_table(["log", "duration s", "messages"], [[s["dive"]["path"], s["dive"]["duration_s"], s["dive"]["messages"]]]))
        parts["Dive"].append(_table(["topic", "type", "count", "rate Hz", "role"],
                                    [[t["topic"], t["type"], t["count"], t["rate_hz"], t["role"]] for t in s["topics"]]))
    if "nav_error_vs_truth_m" in s:
        e = s["nav_error_vs_truth_m"]
        parts["Navigation"].append(_table(["navigation error vs truth", "median m", "p95 m", "max m"],
                                          [["horizontal", e["median"], e["p95"], e["max"]]]))
    if "map" in s:
        parts["Map"].append(_fields(s["map"]))
        parts["Map"].append(_table(["detection", "centroid", "height m", "area m²", "score", "matched object"],
                                   [[d["id"], d["centroid"], d["height"], d["area"], d["score"], d["matched_object"]]
                                    for d in s["detections"]]))
    if "sidescan" in s:
        parts["Side-scan"].append(_fields(s["sidescan"]))
        parts["Side-scan"].append(_table(list(CONTACT_KEYS), [[c[k] for k in CONTACT_KEYS] for c in s["contacts"]]))
    for name, png in s["figures"].items():
        part = "Side-scan" if name.startswith(SIDESCAN_FIGURES) else FIGURE_PARTS.get(name, "Map")
        parts[part].append(_img(png, name))
    for k, (name, view) in enumerate(s["views"].items()):  # each view in the part of its name
        parts[name].append(f'<div class="view">{views.figure_html(view["figure"], f"view-{index}-{k}")}</div>'
                                 + _img(view["still"], name, "still"))
    if "audit" in s:
        parts["Navigation audit"].insert(0, _fields(s["audit"]) + _table(["error", "median", "p95", "max"],
                                                  [[k, e["median"], e["p95"], e["max"]] for k, e in s["audit_errors"].items()]))
    if "model" in s:
        parts["3D model"].insert(0, "<p>reconstruct/model.glb (glTF, textured), model.obj, model.ply</p>"
                                 + _fields(s["model"]))
    if "range_model" in s:
        parts["3D model"].append("<p>model/model.glb: the model from the sonar's returns alone (coloured by height), "
                                 "and its distance to the photogrammetric one where both saw the surface</p>"
                                 + _fields(s["range_model"]))
    if "coverage" in s:
        parts["Coverage audit"].append(_table(
            ["object", "surface m²", "images", "camera seen", "≥ min views", "sonar confirmed", "gaps", "largest gap m²"],
            [[oid, c["surface_area_m2"], c["images"], c["camera_seen"], c["camera_seen_min_views"], c["sonar_confirmed"],
              c["gaps"], c["largest_gap_m2"]] for oid, c in s["coverage"].items()]))
    if "plans" in s:
        parts["Plans for the next dive"].insert(0, _table(
            ["plan", *PLAN_KEYS, "check"],
            [[name, *[p[k] for k in PLAN_KEYS], "ok" if p["check_ok"] else "FAILED"] for name, p in s["plans"].items()]))
    if s["timings"]:
        parts["Timings"].insert(0, _table(["step", "seconds"], [[k, v] for k, v in s["timings"].items()]))
    return {k: v for k, v in parts.items() if v}


def render_html(sections: list[dict]) -> str:
    head = (f"<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'><meta name='viewport' "
            f"content='width=device-width, initial-scale=1'><title>auvpost report</title><style>{CSS}</style>")
    if any(s["views"] for s in sections):
        head += views.plotly_script()
    parts = [head + "</head><body>", "<h1>auvpost report</h1>"]
    if len(sections) > 1:
        parts.append("<section class='campaign'><h2>Campaign</h2>")
        parts.append(_table(["dive", "duration s", "rays", "detections", "matched", "nav σ m"], [
            [s["name"], s.get("dive", {}).get("duration_s"), s.get("map", {}).get("rays_integrated"),
             len(s.get("detections", [])), [d["matched_object"] for d in s.get("detections", [])],
             s.get("map", {}).get("nav_sigma_m")] for s in sections]))
        parts.append("</section>")
    for index, s in enumerate(sections):
        for k, (title, body) in enumerate(_dive_parts(s, index).items()):
            heading = f"<h2>Dive {html.escape(s['name'])}</h2>" if k == 0 else ""
            parts.append(f"<section class='part'>{heading}<h3>{html.escape(title)}</h3>{''.join(body)}</section>")
    parts.append("</body></html>")
    return "\n".join(parts)


CHROMIUM = ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable")
PDF_TIMEOUT_S = 300


def print_pdf(page: Path, pdf: Path) -> None:
    """Print an HTML page to PDF with headless Chromium (A4, the print styles: stills, a page per part)."""
    binary = next((b for b in map(shutil.which, CHROMIUM) if b), None)
    if binary is None:
        raise ReportError("--pdf needs Chromium, which is not installed", hint="install it (apt-get install chromium) or leave out --pdf")
    with tempfile.TemporaryDirectory(prefix="auvpost-chromium-") as profile:
        cmd = [binary, "--headless", "--no-sandbox", "--disable-gpu", "--no-first-run", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-pdf-header-footer", f"--user-data-dir={profile}",
               f"--print-to-pdf={pdf}", page.resolve().as_uri()]
        try:
            proc = subprocess.run(cmd, capture_output=True, text=True, timeout=PDF_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            raise ReportError(f"Chromium did not print {page} within {PDF_TIMEOUT_S} s", hint="leave out --pdf") from None
    if proc.returncode != 0 or not pdf.exists() or pdf.stat().st_size == 0:
        last = (proc.stderr.strip().splitlines() or ["no output"])[-1]
        raise ReportError(f"Chromium could not print {page} to PDF: {last}", hint="leave out --pdf")


def run(workspaces: list[Workspace], target: Workspace, cfg: ReportConfig, *, force: bool = False) -> StepResult:
    """Write target/report/report.html and report.json for the workspaces."""
    inputs = {f"{ws.root.name}/{step}": ws.step_dir(step) / MARKER for ws in workspaces
              for step in (*STEPS, *plan_steps(ws)) if (ws.step_dir(step) / MARKER).exists()}
    if not inputs:
        raise ReportError("nothing to report: no finished step in " + ", ".join(str(w.root) for w in workspaces),
                          hint="run `auvpost run` or `auvpost map` first")

    def build(out: Path) -> None:
        sections = [dive_section(ws, cfg) for ws in workspaces]
        write_text(out / "report.html", render_html(sections))
        if cfg.pdf:
            print_pdf(out / "report.html", out / "report.pdf")
        for s in sections:
            s["figures"] = {k: base64.b64encode(v).decode() for k, v in s["figures"].items()}
            s["views"] = {k: {"still": base64.b64encode(v["still"]).decode()} for k, v in s["views"].items()}
        write_json(out / "report.json", {"dives": sections})

    return target.run_step(STEP, inputs=inputs, config={"report": as_dict(cfg)},
                           build=build, force=force)
