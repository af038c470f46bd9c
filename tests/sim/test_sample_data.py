"""The committed sample dive is what its documented command regenerates, within stated tolerances.

Bytes are not compared: another CPU's vector code paths (or another build of numpy, OpenCV, Open3D, libjpeg) round
the same computation differently in the last bits, and a JPEG encoder spreads a one-level pixel change over its
block. What must hold everywhere: the same files, topics, message types, counts and header stamps (exact), every
integer and string field exact, every float field within the tolerance stated for it below, and every image equal
after decoding within a stated PSNR. A real change to the simulator moves some field far past these.
"""

from __future__ import annotations

import csv
import itertools
import re
import shlex
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import open3d as o3d
import pytest
import yaml
from rosbags.highlevel import AnyReader

from auvpost.io.msgs import typestore
from tests.conftest import REPO, SAMPLE
from tests.helpers import run_cli, write_survey_log


@dataclass(frozen=True)
class Tolerance:
    """|a − b| ≤ atol + rtol · |b| for a float field; unit is what atol is in."""

    atol: float
    rtol: float
    unit: str


# Every float field of the sample's messages, by the last part(s) of its path; a field not listed fails the test, so
# a new message field comes with a stated tolerance. float64 fields come from double-precision arithmetic (last-bit
# differences of 1e-13 seen between CPUs); float32 fields (travel times, intensities) differ by a few float32 ulps.
FIELD_TOLERANCES: dict[str, Tolerance] = {
    r"position\.[xyz]|translation\.[xyz]": Tolerance(1e-9, 0.0, "m"),
    r"orientation\.[xyzw]|rotation\.[xyzw]": Tolerance(1e-9, 0.0, "quaternion component"),
    r"angular_velocity\.[xyz]|twist\.angular\.[xyz]": Tolerance(1e-9, 0.0, "rad/s"),
    r"linear_acceleration\.[xyz]": Tolerance(1e-9, 0.0, "m/s²"),
    r"twist\.linear\.[xyz]": Tolerance(1e-9, 0.0, "m/s"),
    r"\w*covariance|variance": Tolerance(1e-12, 1e-9, "the field's unit squared"),
    r"fluid_pressure": Tolerance(1e-6, 0.0, "Pa (1e-10 m of water)"),
    # float32 seconds: 1e-8 s is 5 ulps below 0.1 s, 7.5 µm of range or 10 nm of the vehicle's motion
    r"two_way_travel_times|tx_delays": Tolerance(1e-8, 1e-6, "s (float32)"),
    r"intensities": Tolerance(1e-6, 1e-6, "the echo level (float32)"),
    r"rx_angles|tx_angles|rx_beamwidths|tx_beamwidths": Tolerance(1e-9, 1e-6, "rad (float32)"),
    r"frequency|sound_speed": Tolerance(1e-9, 1e-9, "Hz, m/s"),
    r"camera_info\.(?:k|d|r|p)": Tolerance(1e-9, 1e-12, "px (camera intrinsics) or dimensionless"),
}
# Decoded images: the peak signal-to-noise ratio of the regenerated against the committed, and the mean absolute
# difference; an anti-aliased edge pixel rounded the other way and re-encoded gives about 60 dB, a changed scene < 30.
IMAGE_MIN_PSNR_DB = 45.0
IMAGE_MAX_MEAN_ABS = 0.1  # grey levels of 255
# Truth files: numbers in m (positions), quaternion components, s (times); PLY vertices are float64 in m.
TRUTH_ATOL = 1e-9


def _tolerance(path: str) -> Tolerance:
    for pattern, tol in FIELD_TOLERANCES.items():
        if re.search(rf"(^|[./])(?:{pattern})$", path):
            return tol
    raise AssertionError(f"float field {path} has no stated tolerance: add one to FIELD_TOLERANCES")


def _fields(msg, prefix: str):
    """(path, value) of every leaf field of a deserialised message; arrays stay whole."""
    if hasattr(msg, "__dataclass_fields__"):
        for name in msg.__dataclass_fields__:
            if name != "__msgtype__":
                yield from _fields(getattr(msg, name), f"{prefix}.{name}")
    elif isinstance(msg, (list, tuple)):
        for i, item in enumerate(msg):
            yield from _fields(item, f"{prefix}[{i}]")
    else:
        yield re.sub(r"\[\d+\]", "", prefix), msg


def _messages(log: Path):
    with AnyReader([log], default_typestore=typestore()) as reader:
        for conn, t, raw in reader.messages():
            yield conn.topic, conn.msgtype, t, reader.deserialize(raw, conn.msgtype)


def _image_difference(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """(PSNR dB, mean absolute difference) of two encoded images after decoding."""
    ia, ib = (cv2.imdecode(np.asarray(x, np.uint8), cv2.IMREAD_UNCHANGED).astype(float) for x in (a, b))
    assert ia.shape == ib.shape
    mse = float(np.mean((ia - ib) ** 2))
    return (np.inf if mse == 0 else 10 * np.log10(255.0**2 / mse)), float(np.mean(np.abs(ia - ib)))


def log_differences(want: Path, got: Path) -> list[str]:
    """Every difference of `got` from `want` beyond the stated tolerances (empty when they agree)."""
    problems: list[str] = []
    n = 0
    for n, (a, b) in enumerate(itertools.zip_longest(_messages(want), _messages(got)), 1):
        if a is None or b is None:
            return problems + [f"message {n}: {'only the regenerated log' if a is None else 'only the committed log'} has it"]
        (topic, msgtype, t, ma), (topic_b, msgtype_b, t_b, mb) = a, b
        if (topic, msgtype, t) != (topic_b, msgtype_b, t_b):
            return problems + [f"message {n}: {topic} {msgtype} at {t} ns, regenerated {topic_b} {msgtype_b} at {t_b} ns"]
        for (path, va), (path_b, vb) in zip(_fields(ma, topic), _fields(mb, topic), strict=True):
            if path.endswith("compressed.data") or path.endswith("image_raw.data"):
                psnr, mean_abs = _image_difference(va, vb)
                if psnr < IMAGE_MIN_PSNR_DB or mean_abs > IMAGE_MAX_MEAN_ABS:
                    problems.append(f"{path} at {t} ns: PSNR {psnr:.1f} dB, mean |Δ| {mean_abs:.3f}")
                continue
            va_arr, vb_arr = np.asarray(va), np.asarray(vb)
            if va_arr.shape != vb_arr.shape:
                problems.append(f"{path} at {t} ns: shape {va_arr.shape} → {vb_arr.shape}")
            elif va_arr.dtype.kind == "f":
                tol = _tolerance(path)
                if not np.allclose(vb_arr, va_arr, rtol=tol.rtol, atol=tol.atol, equal_nan=True):
                    worst = float(np.nanmax(np.abs(vb_arr.astype(float) - va_arr.astype(float))))
                    problems.append(f"{path} at {t} ns: differs by up to {worst:.3g} {tol.unit}")
            elif not np.array_equal(va_arr, vb_arr):
                problems.append(f"{path} at {t} ns: {va!r:.60} → {vb!r:.60}")
    return problems if n else ["no messages"]


def _numbers_close(a, b, where: str) -> list[str]:
    """Differences between two parsed documents (YAML / JSON / CSV rows): numbers within TRUTH_ATOL, rest exact."""
    if isinstance(a, dict) and isinstance(b, dict):
        if a.keys() != b.keys():
            return [f"{where}: keys {sorted(a)} → {sorted(b)}"]
        return [p for k in a for p in _numbers_close(a[k], b[k], f"{where}.{k}")]
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{where}: {len(a)} items → {len(b)}"]
        return [p for i, (x, y) in enumerate(zip(a, b)) for p in _numbers_close(x, y, f"{where}[{i}]")]
    if isinstance(a, (int, float)) and isinstance(b, (int, float)) and not isinstance(a, bool):
        return [] if abs(a - b) <= TRUTH_ATOL else [f"{where}: {a} → {b}"]
    return [] if a == b else [f"{where}: {a!r} → {b!r}"]


def _csv_rows(path: Path) -> list[list]:
    def value(text: str):
        try:
            return float(text)
        except ValueError:
            return text
    return [[value(v) for v in row] for row in csv.reader(path.open())]


def file_differences(want: Path, got: Path) -> list[str]:
    """Differences of one regenerated file from the committed one, by its kind."""
    if want.suffix in (".mcap", ".bag", ".db3"):
        return log_differences(want, got)
    if want.suffix in (".yaml", ".json"):
        return _numbers_close(yaml.safe_load(want.read_text()), yaml.safe_load(got.read_text()), want.name)
    if want.suffix == ".csv":
        return _numbers_close(_csv_rows(want), _csv_rows(got), want.name)
    if want.suffix == ".ply":
        a, b = (o3d.io.read_triangle_mesh(str(p)) for p in (want, got))
        problems = _numbers_close(np.asarray(a.vertices).tolist(), np.asarray(b.vertices).tolist(), f"{want.name} vertices")
        if not np.array_equal(np.asarray(a.triangles), np.asarray(b.triangles)):
            problems.append(f"{want.name}: triangles differ")
        return problems
    return [] if want.read_bytes() == got.read_bytes() else [f"{want.name}: bytes differ"]


def _documented_command() -> list[str]:
    lines = [line.strip() for line in (REPO / "sample_data" / "README.md").read_text().splitlines()]
    (cmd,) = [line for line in lines if line.startswith(".venv/bin/auvpost simulate")]
    return shlex.split(cmd)[1:]


def test_sample_regenerates_within_tolerance(tmp_path):
    args = _documented_command()
    out = tmp_path / "manifold"
    args[args.index("--out") + 1] = str(out)
    result = run_cli(*args)
    assert result.exit_code == 0, result.stderr
    files = sorted(p.relative_to(SAMPLE) for p in SAMPLE.rglob("*") if p.is_file())
    assert files == sorted(p.relative_to(out) for p in out.rglob("*") if p.is_file())
    problems = [p for rel in files for p in file_differences(SAMPLE / rel, out / rel)]
    assert not problems, "\n".join(problems[:20]) + f"\n({len(problems)} differences)"


@pytest.mark.parametrize("change", ["seabed 1 mm lower", "one message more"])
def test_the_comparison_sees_a_real_change(tmp_path, change):
    """What the regeneration test would see of a real change to the simulator: a depth moved by 1 mm, or a
    message more."""
    want = write_survey_log(tmp_path / "want.mcap")
    assert log_differences(want, write_survey_log(tmp_path / "same.mcap")) == []
    if change == "seabed 1 mm lower":
        got = write_survey_log(tmp_path / "got.mcap", seabed_z=-10.001)
        assert any("two_way_travel_times" in p for p in log_differences(want, got))
    else:
        got = write_survey_log(tmp_path / "got.mcap", pings=51)
        assert log_differences(want, got)[0].startswith("message ")


def test_images_compare_after_decoding():
    """A one-level change of one pixel passes; a shifted image does not (PSNR, mean |Δ|)."""
    rng = np.random.default_rng(0)
    img = cv2.GaussianBlur(rng.integers(0, 255, (120, 160), dtype=np.uint8), (5, 5), 0)
    nudged = img.copy()
    nudged[60, 80] += 1
    shifted = np.roll(img, 1, axis=1)
    encode = lambda x: cv2.imencode(".png", x)[1]  # noqa: E731
    psnr, mean_abs = _image_difference(encode(img), encode(nudged))
    assert psnr >= IMAGE_MIN_PSNR_DB and mean_abs <= IMAGE_MAX_MEAN_ABS
    psnr, mean_abs = _image_difference(encode(img), encode(shifted))
    assert psnr < IMAGE_MIN_PSNR_DB


def test_sample_data_is_small():
    total = sum(p.stat().st_size for p in (REPO / "sample_data").rglob("*") if p.is_file())
    assert total <= 25 * 2**20
