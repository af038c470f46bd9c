"""Config overlay: YAML beside the dive, then --config, then options; unknown keys and wrong types are errors."""

from __future__ import annotations

import pytest

from auvpost.config import Config, as_dict, load_config, overlay
from auvpost.errors import ConfigError
from auvpost.io.decode import SonarConvention


def test_overlay_order_and_types(tmp_path):
    (tmp_path / "auvpost.yaml").write_text("map: {resolution: 0.25, max_range: 40}\ningest: {sonar_convention: x_boresight}\n")
    extra = tmp_path / "extra.yaml"
    extra.write_text("map: {resolution: 0.2}\n")
    cfg = load_config(dive_dir=tmp_path, config_file=extra, overrides={"map": {"max_range": 30}})
    assert cfg.map.resolution == 0.2 and cfg.map.max_range == 30.0
    assert cfg.ingest.sonar_convention is SonarConvention.X_BORESIGHT
    assert as_dict(cfg.ingest)["sonar_convention"] == "x_boresight"


@pytest.mark.parametrize("values, message", [
    ({"map": {"resolutoin": 0.1}}, "unknown option 'resolutoin'"),
    ({"map": {"resolution": "fine"}}, "expected float"),
    ({"ingest": {"sonar_convention": "sideways"}}, "not one of"),
    ({"nope": {}}, "unknown option 'nope'"),
])
def test_bad_config_is_rejected(values, message):
    with pytest.raises(ConfigError, match=message):
        overlay(Config(), values)


def test_invalid_yaml(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("map: [unclosed\n")
    with pytest.raises(ConfigError, match="not valid YAML"):
        load_config(config_file=bad)
