"""Damaged dive logs (.mcap, ROS 1 .bag, ROS 2 .db3): opening, `info` and reading every stream either work or
raise auvpost's own error (IngestError) — never anything else, never a hang on an impossible length."""

from __future__ import annotations

import shutil
import tempfile
from pathlib import Path

import pytest
from hypothesis import given
from hypothesis import strategies as st

from auvpost.errors import AuvpostError
from auvpost.io.bag import DiveLog
from auvpost.io.info import log_info
from auvpost.io.writer import LogFormat
from tests.fuzz.mutate import damaged, fuzz_settings
from tests.helpers import write_survey_log

_SEEDS: dict[LogFormat, Path] = {}


def _seed_log(fmt: LogFormat) -> Path:
    """A small valid log of the format (nav, MBES, TF), written once per session."""
    if fmt not in _SEEDS:
        folder = Path(tempfile.mkdtemp(prefix="fuzz_seed_"))
        _SEEDS[fmt] = write_survey_log(folder / fmt.log_name("seed"), fmt=fmt, pings=12, beams=16)
    return _SEEDS[fmt]


def _data_file(log: Path) -> Path:
    """The file holding the messages: the log itself, or the .db3 of a ROS 2 folder."""
    return next(log.glob("*.db3")) if log.is_dir() else log


def read_everything(log: Path) -> None:
    """What `info` and `map` read of a log."""
    with DiveLog(log) as dive:
        log_info(dive)
        dive.nav_track()
        dive.tf_tree()
        for _ in dive.sonar():
            pass


def test_the_seed_logs_read(tmp_path):
    for fmt in LogFormat:
        read_everything(_seed_log(fmt))


@pytest.mark.parametrize("fmt", list(LogFormat), ids=[f.value for f in LogFormat])
def test_damaged_log(fmt):
    seed = _seed_log(fmt)
    original = _data_file(seed).read_bytes()

    @fuzz_settings
    @given(damaged(original))
    def case(data):
        with tempfile.TemporaryDirectory() as tmp:
            log = Path(tmp) / seed.name
            if seed.is_dir():
                shutil.copytree(seed, log)
            _data_file(log).write_bytes(data)
            try:
                read_everything(log)
            except AuvpostError:
                pass

    case()


@fuzz_settings
@given(st.sampled_from(list(LogFormat)), st.binary(max_size=2048))
def test_arbitrary_bytes_as_a_log(fmt, data):
    with tempfile.TemporaryDirectory() as tmp:
        log = Path(tmp) / ("x.mcap" if fmt is LogFormat.MCAP else "x.bag")
        log.write_bytes(data)
        try:
            read_everything(log)
        except AuvpostError:
            pass
