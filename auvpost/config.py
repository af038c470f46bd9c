"""auvpost's configuration: one dataclass of sections with commented defaults, overlaid by a YAML file.

The YAML file travels with the data: ``auvpost.yaml`` in the dive folder is read by itself, ``--config FILE``
adds another on top, and command-line options go last. Unknown keys and wrong types are errors, never ignored.
"""

from __future__ import annotations

import dataclasses
import enum
import types
import typing
from dataclasses import dataclass, field
from pathlib import Path

from auvpost.errors import ConfigError, read_yaml
from auvpost.io.bag import ReadOptions
from auvpost.mapping.config import MapConfig
from auvpost.photogrammetry.config import ReconstructConfig
from auvpost.planning.config import PlanConfig
from auvpost.referencing.config import ReferenceConfig
from auvpost.report.config import ReportConfig
from auvpost.sidescan.config import SidescanConfig
from auvpost.surface.config import ModelConfig
from auvpost.sim.config import SimConfig

DIVE_CONFIG_NAME = "auvpost.yaml"


@dataclass
class Config:
    """Every section auvpost's steps read."""

    ingest: ReadOptions = field(default_factory=ReadOptions)  # how the log is read
    map: MapConfig = field(default_factory=MapConfig)  # occupancy, elevation, information maps, detection
    plan: PlanConfig = field(default_factory=PlanConfig)  # vehicle and sensor limits, the planners
    reference: ReferenceConfig = field(default_factory=ReferenceConfig)  # stereo referencing, navigation audit
    reconstruct: ReconstructConfig = field(default_factory=ReconstructConfig)  # photogrammetry
    report: ReportConfig = field(default_factory=ReportConfig)  # the HTML report
    sidescan: SidescanConfig = field(default_factory=SidescanConfig)  # waterfalls, mosaic, contacts
    model: ModelConfig = field(default_factory=ModelConfig)  # meshes from range returns
    sim: SimConfig = field(default_factory=SimConfig)  # the dive simulator


def _coerce(value: object, hint: object, where: str) -> object:
    origin = typing.get_origin(hint)
    if origin in (typing.Union, types.UnionType):
        options = typing.get_args(hint)
        if value is None and type(None) in options:
            return None
        errors = []
        for opt in options:
            if opt is type(None):
                continue
            try:
                return _coerce(value, opt, where)
            except ConfigError as err:
                errors.append(str(err))
        raise ConfigError(errors[0] if errors else f"{where}: invalid value {value!r}")
    if isinstance(hint, type) and issubclass(hint, enum.Enum):
        try:
            return hint(value)
        except ValueError:
            raise ConfigError(f"{where}: {value!r} is not one of {', '.join(str(m.value) for m in hint)}") from None
    if hint is float and isinstance(value, (int, float)) and not isinstance(value, bool):
        return float(value)
    if hint is int and isinstance(value, int) and not isinstance(value, bool):
        return value
    if hint in (str, bool) and isinstance(value, hint):
        return value
    if origin is dict and isinstance(value, dict):
        key_hint, value_hint = typing.get_args(hint)
        return {_coerce(k, key_hint, where): _coerce(v, value_hint, f"{where}.{k}") for k, v in value.items()}
    if origin in (list, tuple) and isinstance(value, (list, tuple)):
        (item,) = typing.get_args(hint)[:1] or (object,)
        return [_coerce(v, item, f"{where}[{i}]") for i, v in enumerate(value)] if item is not object else list(value)
    if dataclasses.is_dataclass(hint) and isinstance(value, dict):
        return overlay(hint(), value, where)
    if hint is object:
        return value
    raise ConfigError(f"{where}: expected {getattr(hint, '__name__', hint)}, got {value!r}")


def overlay(obj: object, values: dict, where: str = "config") -> object:
    """Return a copy of dataclass obj with values (nested dicts) applied, type-checked key by key."""
    if not isinstance(values, dict):
        raise ConfigError(f"{where}: expected a mapping, got {values!r}")
    hints = typing.get_type_hints(type(obj))
    known = {f.name for f in dataclasses.fields(obj)}
    changes = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(f"{where}: unknown option '{key}'", hint=f"known: {', '.join(sorted(known))}")
        current = getattr(obj, key)
        if dataclasses.is_dataclass(current) and isinstance(value, dict):
            changes[key] = overlay(current, value, f"{where}.{key}")
        else:
            changes[key] = _coerce(value, hints[key], f"{where}.{key}")
    try:
        return dataclasses.replace(obj, **changes)
    except ConfigError as err:  # a section's own range check (check_options) names the option; say where it came from
        raise ConfigError(f"{where}.{err}", hint=err.hint) from None


def load_yaml(path: Path) -> dict:
    data = read_yaml(Path(path), what="config", error=ConfigError) or {}
    if not isinstance(data, dict):
        raise ConfigError(f"config {path} must be a mapping of sections")
    return data


def load_config(*, dive_dir: Path | None = None, config_file: Path | None = None, overrides: dict | None = None) -> Config:
    """Defaults ← dive folder's auvpost.yaml ← --config file ← command-line overrides."""
    config = Config()
    if dive_dir is not None and (Path(dive_dir) / DIVE_CONFIG_NAME).exists():
        config = overlay(config, load_yaml(Path(dive_dir) / DIVE_CONFIG_NAME), DIVE_CONFIG_NAME)
    if config_file is not None:
        config = overlay(config, load_yaml(config_file), str(config_file))
    if overrides:
        config = overlay(config, overrides, "option")
    return config


def as_dict(section: object) -> dict:
    """A config section as plain data (enums as their values), as saved beside a step's outputs."""
    def plain(v: object) -> object:
        if isinstance(v, enum.Enum):
            return v.value
        if isinstance(v, dict):
            return {k: plain(x) for k, x in v.items()}
        if isinstance(v, (list, tuple)):
            return [plain(x) for x in v]
        return v
    return plain(dataclasses.asdict(section))
