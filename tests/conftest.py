"""Shared fixtures: simulated dives built once per session in a temporary folder."""

from __future__ import annotations

from pathlib import Path

import pytest

from auvpost.config import Config, overlay
from auvpost.sim.config import SimConfig
from auvpost.sim.dive import simulate

REPO = Path(__file__).resolve().parent.parent
SAMPLE = REPO / "sample_data" / "manifold"


def sim_config(**values) -> SimConfig:
    return overlay(SimConfig(), values)


@pytest.fixture(scope="session")
def survey_dives(tmp_path_factory) -> dict[str, Path]:
    """One dive per scene: MBES at 5 Hz, a few small stereo pairs in the photo passes."""
    root = tmp_path_factory.mktemp("dives")
    dives = {}
    for scene in ("manifold", "flat", "breakwater"):
        cfg = sim_config(scene=scene, seed=3, mbes={"rate": 5.0}, camera={"rate": 0.5, "width": 320, "height": 240})
        dives[scene] = simulate(cfg, root / scene)
    return dives


@pytest.fixture(scope="session")
def mapped(survey_dives, tmp_path_factory) -> dict[str, tuple[Path, Path]]:
    """(dive, its map folder WS/map) per scene, mapped once by `auvpost map`."""
    from tests.helpers import run_cli

    out = {}
    for scene, dive in survey_dives.items():
        ws = tmp_path_factory.mktemp(f"ws_{scene}")
        result = run_cli("map", dive, "--out", ws)
        assert result.exit_code == 0, result.stderr
        out[scene] = (dive, ws / "map")
    return out


@pytest.fixture(scope="session")
def photo_dive(tmp_path_factory) -> Path:
    """A short dive with stereo photo passes and a small camera, for sensor checks."""
    cfg = sim_config(scene="manifold", seed=5, mbes={"rate": 2.0}, camera={"rate": 1.0})
    return simulate(cfg, tmp_path_factory.mktemp("photo") / "dive")


def default_config(**sections) -> Config:
    return overlay(Config(), sections)
