"""The workspace: atomic steps, markers that skip finished work, --force, the saved config."""

from __future__ import annotations

import pytest
import yaml

from auvpost.io.workspace import Workspace, atomic_path


def test_step_runs_once_then_skips_until_inputs_or_config_change(tmp_path):
    src = tmp_path / "input.bin"
    src.write_bytes(b"abc" * 1000)
    ws = Workspace(tmp_path / "ws")
    calls = []

    def build(out):
        calls.append(out)
        (out / "result.txt").write_text("ok")

    first = ws.run_step("step", inputs={"in": src}, config={"a": 1}, build=build)
    assert not first.skipped and (first.directory / "result.txt").read_text() == "ok"
    assert yaml.safe_load((first.directory / "config.yaml").read_text()) == {"a": 1}
    assert ws.run_step("step", inputs={"in": src}, config={"a": 1}, build=build).skipped
    assert not ws.run_step("step", inputs={"in": src}, config={"a": 2}, build=build).skipped
    src.write_bytes(b"abd" * 1000)
    assert not ws.run_step("step", inputs={"in": src}, config={"a": 2}, build=build).skipped
    assert not ws.run_step("step", inputs={"in": src}, config={"a": 2}, build=build, force=True).skipped
    assert len(calls) == 4


def test_a_failing_step_leaves_the_previous_result_and_no_partial(tmp_path):
    src = tmp_path / "input.bin"
    src.write_bytes(b"x")
    ws = Workspace(tmp_path / "ws")
    ws.run_step("step", inputs={"in": src}, config={}, build=lambda out: (out / "r.txt").write_text("v1"))

    def crash(out):
        (out / "r.txt").write_text("half")
        raise RuntimeError("killed")

    with pytest.raises(RuntimeError):
        ws.run_step("step", inputs={"in": src}, config={"v": 2}, build=crash)
    assert (tmp_path / "ws" / "step" / "r.txt").read_text() == "v1"
    assert sorted(p.name for p in (tmp_path / "ws").iterdir()) == ["step"]


def test_atomic_path_removes_the_temporary_on_failure(tmp_path):
    target = tmp_path / "out.json"
    with pytest.raises(ValueError):
        with atomic_path(target) as tmp:
            tmp.write_text("partial")
            raise ValueError
    assert list(tmp_path.iterdir()) == []
