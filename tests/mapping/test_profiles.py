"""Point clouds as intensity profiles (one point per range bin along the beam): how ingest.clouds overrides the
automatic reading, and bad profiles. The simulated tank's maps are scored in test_tank.py."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from auvpost.io import encode
from auvpost.io.records import SonarPing
from auvpost.io.writer import LogFormat, LogWriter
from tests.helpers import assert_clean_error, run_cli

HALF = np.array([5.0, 4.0])  # a 10 × 8 m tank, the head at its centre, 1 m below the surface
BIN = 0.05
BINS = np.arange(BIN, 14.0, BIN)  # past the multipath of the far corners (2 × 6.4 m)
STEPS = 400  # head steps per turn (0.9°)


def _wall_range(yaw: float) -> float:
    d = np.array([np.cos(yaw), np.sin(yaw)])
    with np.errstate(divide="ignore"):
        return float(np.min(np.where(np.abs(d) > 1e-12, HALF / np.abs(d), np.inf)))


def _profile(wall: float, rng: np.random.Generator) -> np.ndarray:
    """Ring-down near the head, Rayleigh speckle, the wall's echo from its leading edge, a weaker multipath echo
    at twice its range."""
    p = rng.rayleigh(3.0, len(BINS)) + 200.0 * np.exp(-BINS / 0.12)
    k = int(np.searchsorted(BINS, wall))
    p[k:k + 4] += [110.0, 80.0, 50.0, 25.0]
    p[2 * k:2 * k + 3] += [40.0, 25.0, 10.0]
    return p


def _tank_log(path, kind: str, *, nan_at: int | None = None):
    rng = np.random.default_rng(11)
    with LogWriter(path, LogFormat.MCAP) as w:
        for i in range(STEPS):
            yaw = 2 * np.pi * i / STEPS
            d = np.array([np.cos(yaw), np.sin(yaw), 0.0])
            inten = _profile(_wall_range(yaw), rng)
            if nan_at == i:
                inten[30] = np.nan
            n = len(BINS)
            ping = SonarPing(i * 0.1, "sonar", np.tile(d, (n, 1)), BINS.copy(), inten, np.ones(n, bool),
                             np.full(n, yaw), np.zeros(n), 14.0)
            msg = encode.point_cloud2(w, ping) if kind == "PointCloud2" else encode.point_cloud(w, ping)
            w.write("/sonar/scan_line", f"sensor_msgs/msg/{kind}", i * 0.1, msg)
    return path


def test_nan_intensity_in_a_profile_is_one_clear_line(tmp_path):
    log = _tank_log(tmp_path / "nan.mcap", "PointCloud2", nan_at=17)
    assert_clean_error(run_cli("map", log, "--out", tmp_path / "ws", "--static-pose", "0 0 -1 0 0 0 1"),
                       "topic /sonar/scan_line")
    assert not (tmp_path / "ws" / "map").exists()


def test_declared_as_returns_every_bin_is_a_hit_and_a_cloud_of_returns_is_no_profile(tmp_path):
    log = _tank_log(tmp_path / "tank.mcap", "PointCloud2")
    config = tmp_path / "returns.yaml"
    config.write_text("ingest:\n  clouds:\n    /sonar/scan_line: returns\n")
    result = run_cli("map", log, "--out", tmp_path / "ws", "--static-pose", "0 0 -1 0 0 0 1", "--resolution", "0.05",
                     "--config", config)
    assert result.exit_code == 0, result.stderr
    pts = np.asarray(o3d.io.read_point_cloud(str(tmp_path / "ws" / "map" / "occupied.ply")).points)
    # the disc (out to the last bin) that the profile detection prevents: a quarter of it in the free water
    assert np.mean(np.all(np.abs(pts[:, :2]) < HALF - 0.1, axis=1)) > 0.2
    with LogWriter(tmp_path / "fan.mcap", LogFormat.MCAP) as w:  # an MBES fan: one return per direction
        ang = np.linspace(-1.0, 1.0, 64)
        dirs = np.stack([np.zeros(64), np.sin(ang), -np.cos(ang)], axis=1)
        ping = SonarPing(0.0, "sonar", dirs, np.full(64, 3.0), np.full(64, 50.0), np.ones(64, bool), ang,
                         np.zeros(64), 20.0)
        w.write("/sonar/scan_line", "sensor_msgs/msg/PointCloud2", 0.0, encode.point_cloud2(w, ping))
    profiles = tmp_path / "profiles.yaml"
    profiles.write_text("ingest:\n  clouds:\n    /sonar/scan_line: profiles\n")
    assert_clean_error(run_cli("map", tmp_path / "fan.mcap", "--out", tmp_path / "ws2", "--static-pose",
                               "0 0 -1 0 0 0 1", "--config", profiles), "topic /sonar/scan_line")
    bad = tmp_path / "bad.yaml"
    bad.write_text("ingest:\n  clouds:\n    /sonar/scan_line: bins\n")
    assert_clean_error(run_cli("map", log, "--out", tmp_path / "ws3", "--config", bad), "not one of")
