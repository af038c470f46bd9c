"""The command line: every command listed with help; the chain simulate → info → map end to end."""

from __future__ import annotations

import json

from tests.helpers import run_cli


def test_help_lists_every_command():
    result = run_cli("--help")
    assert result.exit_code == 0
    for command in ("info", "simulate", "map", "reference", "reconstruct", "plan", "run", "report"):
        assert command in result.stdout
        sub = run_cli(command, "--help")
        assert sub.exit_code == 0 and "--" in sub.stdout


def test_chain_end_to_end(tmp_path):
    dive = tmp_path / "dive"
    assert run_cli("--quiet", "simulate", "--out", dive, "--scene", "flat", "--ping-rate", "4",
                   "--image-size", "160x120").exit_code == 0
    info = run_cli("info", dive, "--json")
    assert info.exit_code == 0 and json.loads(info.stdout)["messages"] > 1000
    table = run_cli("info", dive)
    assert table.exit_code == 0 and "navigation" in table.stdout and "sonar" in table.stdout
    result = run_cli("map", dive, "--out", tmp_path / "ws", "--resolution", "0.2")
    assert result.exit_code == 0, result.stderr
    summary = json.loads((tmp_path / "ws" / "map" / "summary.json").read_text())
    assert [d["matched_object"] for d in summary["detections"]] == ["slab_1"]
    bad = run_cli("simulate", "--out", tmp_path / "x", "--image-size", "big")
    assert bad.exit_code == 2 and "WxH" in bad.stderr
