"""Small log builders and a CLI runner for the tests."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import open3d as o3d
from typer.testing import CliRunner

from auvpost.cli.main import app
from auvpost.geometry import matrix_to_quat, quat_to_matrix
from auvpost.io.bag import DiveLog
from auvpost.io.nav import GapPolicy, NavTrack
from auvpost.io import encode
from auvpost.io.records import NavSample, SonarPing, Transform
from auvpost.io.writer import LogFormat, LogWriter
from auvpost.io.truth import load_trajectory


# the project's real instrument files sit beside the checkout (../shared/realdata); a clone elsewhere on this
# machine finds them at the workplace's own path
_SHARED = [Path(__file__).resolve().parents[1].parent / "shared", Path("/work/shared")]
REALDATA = next((c for c in _SHARED if c.exists()), _SHARED[0]) / "realdata"


def run_cli(*args: str):
    """Invoke auvpost in-process; returns the click Result (exit_code, stdout, stderr)."""
    return CliRunner().invoke(app, [str(a) for a in args])


TIMING_KEYS = {"seconds", "seconds_integration", "rays_per_second", "peak_memory_mb"}


def workspace_outputs(ws: Path) -> dict[str, object]:
    """Every output file of a workspace, timing fields, markers and the error log left out (they differ from run
    to run): what two runs on the same inputs must agree on."""
    out = {}
    for p in sorted(ws.rglob("*")):
        if not p.is_file() or p.name in (".done.json", "error.log"):
            continue
        rel = str(p.relative_to(ws))
        if p.name in ("summary.json",):
            out[rel] = {k: v for k, v in json.loads(p.read_text()).items() if k not in TIMING_KEYS}
        else:
            out[rel] = p.read_bytes()
    return out


def assert_clean_error(result, needle: str) -> None:
    """Exit 2, one line on stderr that names the problem, no traceback."""
    assert result.exit_code == 2, (result.exit_code, result.stdout, result.stderr)
    lines = [line for line in result.stderr.splitlines() if line.strip() and not line.startswith("warning:")]
    assert len(lines) == 1, result.stderr
    assert needle.lower() in lines[0].lower(), lines[0]
    assert "Traceback" not in result.stderr + result.stdout


def write_survey_log(path: Path, *, fmt: LogFormat = LogFormat.MCAP, pings: int = 50, beams: int = 32,
                     nav_times: np.ndarray | None = None, ranges: np.ndarray | None = None, with_sonar: bool = True,
                     seabed_z: float = -10.0, fixes=None) -> Path:
    """A vehicle flying east at 1 m/s, 10 m above a flat seabed (z = seabed_z), pinging straight down; with fixes
    (a LocalGrid), a GNSS fix of its true place at every other navigation sample, the first one without a fix."""
    nav_times = np.arange(0.0, pings / 5.0 + 1.0, 0.1) if nav_times is None else nav_times
    with LogWriter(path, fmt) as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, encode.tf_message(
            w, [Transform("base_link", "mbes", np.zeros(3), np.array([1.0, 0, 0, 0]))], 0.0))
        # record times are in order even where the header stamps (nav_times) are not
        events = [(t_rec, "nav", i) for i, t_rec in enumerate(np.sort(nav_times))]
        if with_sonar:
            events += [(0.5 + i / 5.0, "ping", i) for i in range(pings)]
        for t, kind, i in sorted(events):
            if kind == "nav":
                stamp = float(nav_times[i])
                s = NavSample(stamp, np.array([stamp, 0.0, 0.0]), matrix_to_quat(np.eye(3)), np.eye(6) * 0.04, "map")
                w.write("/nav/odometry", "nav_msgs/msg/Odometry", t, encode.navigation(w, s, "nav_msgs/msg/Odometry"))
                if fixes is not None and i % 2 == 0:
                    lon, lat = fixes.to_geographic(fixes.origin[0] + stamp, fixes.origin[1])
                    w.write("/gps/fix", "sensor_msgs/msg/NavSatFix", t, encode.nav_sat_fix(w, stamp, "gps", float(lon), float(lat), 0.0, fix=i > 0))
            else:
                ang = np.linspace(-0.8, 0.8, beams)
                r = -seabed_z / np.cos(ang) if ranges is None else ranges[i]
                valid = np.isfinite(r)
                ping = SonarPing(float(t), "mbes", np.stack([np.zeros(beams), np.sin(ang), np.cos(ang)], 1), r,
                                 np.full(beams, 100.0), valid, ang, np.zeros(beams), 100.0)
                w.write("/mbes/detections", "marine_acoustic_msgs/msg/SonarDetections", t,
                        encode.sonar_detections(w, ping, tx_angles=np.zeros(beams)))
    return path


def truth_track(dive: Path) -> NavTrack:
    """The simulator's true trajectory (truth/trajectory.csv) as an interpolable track."""
    return load_trajectory(dive / "truth" / "trajectory.csv")


def scene_distance(dive: Path):
    """Distance (m) of points to the dive's true scene mesh."""
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.t.geometry.TriangleMesh.from_legacy(o3d.io.read_triangle_mesh(str(dive / "truth" / "scene.ply"))))
    return lambda pts: scene.compute_distance(o3d.core.Tensor(np.asarray(pts, np.float32))).numpy()


def mbes_world_points(dive: Path, *, every: int = 1) -> tuple[np.ndarray, np.ndarray]:
    """World points (N, 3) and ranges (N,) of the valid MBES returns of every `every`-th ping, placed with the
    TRUE trajectory at each beam's time and the logged mount: what the returns would be without nav error."""
    truth = truth_track(dive)
    pts, ranges = [], []
    with DiveLog(dive) as log:
        for i, ping in enumerate(log.sonar()):
            if i == 0:
                mount = log.tf_tree().lookup("base_link", ping.frame_id)
            if i % every:
                continue
            t = ping.t + ping.time_offsets[ping.valid]
            pos, quat, ok = truth.interpolate(t, policy=GapPolicy.SKIP)
            r_wb = quat_to_matrix(quat[ok])
            d = ping.directions[ping.valid][ok] @ mount[:3, :3].T
            org = pos[ok] + r_wb @ mount[:3, 3]
            pts.append(org + np.einsum("nij,nj->ni", r_wb, d) * ping.ranges[ping.valid][ok, None])
            ranges.append(ping.ranges[ping.valid][ok])
    return np.concatenate(pts), np.concatenate(ranges)


def write_sonar_image_log(path: Path, *, bins: np.ndarray, pixels: np.ndarray | None = None, dtype: int = 0,
                          beams: int = 8) -> Path:
    """A forward-looking imaging sonar ("fls", looking along +z) on a vehicle moving east at 1 m/s: one
    ProjectedSonarImage at t = 1 s whose image is pixels (bins × beams, of SonarImageData dtype) or the encoder's
    echo at 5 m; bins are its range bins (m)."""
    with LogWriter(path, LogFormat.MCAP) as w:
        w.write("/tf_static", "tf2_msgs/msg/TFMessage", 0.0, encode.tf_message(
            w, [Transform("base_link", "fls", np.zeros(3), np.array([0.0, 0, 0, 1]))], 0.0))
        for i in range(20):
            t = i * 0.1
            s = NavSample(t, np.array([t, 0.0, 0.0]), matrix_to_quat(np.eye(3)), np.eye(6) * 0.04, "map")
            w.write("/nav/odometry", "nav_msgs/msg/Odometry", t, encode.navigation(w, s, "nav_msgs/msg/Odometry"))
        beams = pixels.shape[1] if pixels is not None else beams
        ping = SonarPing(1.0, "fls", np.tile([0.0, 0.0, 1.0], (beams, 1)), np.full(beams, 5.0), np.ones(beams),
                         np.ones(beams, bool), np.zeros(beams), np.zeros(beams), 100.0)
        msg = encode.projected_sonar_image(w, ping)
        msg.ranges = np.asarray(bins, np.float32)
        if pixels is not None:
            msg.image.dtype, msg.image.data = dtype, np.frombuffer(pixels.tobytes(), np.uint8)
        w.write("/fls/image", "marine_acoustic_msgs/msg/ProjectedSonarImage", 1.0, msg)
    return path
