"""Pipeline files (pipelines/*.yaml): an ordered list of stages, each a `type`, an optional `tag` and options.

```yaml
name: survey
stages:
  - type: ingest
  - type: map
    tag: map          # optional; names the stage for --set and --from (default: its type)
    options: {resolution: 0.1}
```
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import yaml

from auvpost.config import Config, overlay
from auvpost.errors import ConfigError, read_yaml
from auvpost.pipeline.errors import PipelineError
from auvpost.pipeline.stages import STAGES


@dataclass
class Stage:
    type: str
    tag: str
    options: dict = field(default_factory=dict)


@dataclass
class Pipeline:
    name: str
    stages: list[Stage]
    source: str

    def resolved(self) -> dict:
        """The pipeline as it runs (after --set), saved beside every run."""
        return {"name": self.name, "source": self.source,
                "stages": [{"type": s.type, "tag": s.tag, "options": s.options} for s in self.stages]}

    def config_for(self, base: Config, stage: Stage) -> Config:
        """The dive's config with the ingest stage's options (how the log is read, for every stage) and this
        stage's own options overlaid on their sections."""
        cfg = base
        for s in self.stages:
            if s.type == "ingest" and s.options:
                cfg = overlay(cfg, {"ingest": s.options}, f"stage {s.tag}")
        if stage.type != "ingest" and stage.options:
            cfg = overlay(cfg, {STAGES[stage.type].section: stage.options}, f"stage {stage.tag}")
        return cfg

    def index_of(self, tag: str) -> int:
        for k, s in enumerate(self.stages):
            if s.tag == tag:
                return k
        raise PipelineError(f"no stage '{tag}' in pipeline {self.name}", hint=f"stages: {', '.join(s.tag for s in self.stages)}")


def _parse_value(text: str) -> object:
    try:
        return yaml.safe_load(text)
    except yaml.YAMLError:
        return text


def load_pipeline(path: Path, *, sets: list[str] = ()) -> Pipeline:
    """Read and validate a pipeline, apply `tag.option=value` overrides; every problem found is reported."""
    path = Path(path)
    data = read_yaml(path, what="pipeline", error=PipelineError)
    if not isinstance(data, dict) or not isinstance(data.get("stages"), list) or not data["stages"]:
        raise PipelineError(f"pipeline {path} needs a non-empty 'stages' list", hint="see pipelines/survey.yaml")
    problems, stages = [], []
    for k, item in enumerate(data["stages"], start=1):
        where = f"{path.name}: stage {k}"
        if not isinstance(item, dict) or "type" not in item:
            problems.append(f"{where}: needs a 'type'")
            continue
        unknown_keys = set(item) - {"type", "tag", "options", "inputs"}
        if unknown_keys:
            problems.append(f"{where}: unknown key(s) {', '.join(sorted(unknown_keys))} (allowed: type, tag, options, inputs)")
        if not isinstance(item["type"], str) or item["type"] not in STAGES:
            problems.append(f"{where}: unknown type '{item['type']}' (known: {', '.join(STAGES)})")
            continue
        options = item.get("options") or {}
        if not isinstance(options, dict):
            problems.append(f"{where}: options must be a mapping")
            continue
        stages.append(Stage(str(item["type"]), str(item.get("tag", item["type"])), dict(options)))
    tags = [s.tag for s in stages]
    problems += [f"{path.name}: tag '{t}' is used twice" for t in sorted({t for t in tags if tags.count(t) > 1})]
    for assignment in sets:
        key, sep, value = assignment.partition("=")
        tag, dot, option = key.partition(".")
        target = next((s for s in stages if s.tag == tag), None)
        if not sep or not dot or target is None:
            problems.append(f"--set {assignment}: expected tag.option=value with a stage tag of {', '.join(tags)}")
            continue
        target.options = {**target.options, option: _parse_value(value)}
    pipeline = Pipeline(str(data.get("name", path.stem)), stages, str(path))
    for stage in stages:  # options are checked against the config sections, type by type
        try:
            overlay(Config(), {STAGES[stage.type].section: stage.options}, f"{path.name}: stage {stage.tag}")
        except ConfigError as err:
            problems.append(err.one_line())
    if problems:
        raise PipelineError(problems[0], problems=problems)
    return pipeline
