"""The runner: every dive through every stage, skipping finished stages (the workspace markers), a failing dive
never stopping the others; engines: serial, a local process pool, or Dask distributed."""

from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass, field
from enum import StrEnum
from pathlib import Path

import yaml

from auvpost.config import load_config
from auvpost.errors import AuvpostError, report_bug
from auvpost.io.dive import DiveInput
from auvpost.io.workspace import Workspace, write_json, write_text
from auvpost.pipeline.errors import PipelineError
from auvpost.pipeline.spec import Pipeline
from auvpost.pipeline.stages import STAGES
from auvpost.progress import progress, set_quiet


class Engine(StrEnum):
    SERIAL = "serial"
    PROCESS = "process"
    DASK = "dask"


@dataclass
class StageOutcome:
    stage: str
    status: str  # done, skipped or failed
    seconds: float = 0.0
    error: str = ""


@dataclass
class DiveOutcome:
    dive: str
    workspace: str
    stages: list[StageOutcome] = field(default_factory=list)

    @property
    def failed(self) -> bool:
        return any(s.status == "failed" for s in self.stages)


def dive_name(path: Path) -> str:
    path = Path(path)
    return path.name if path.is_dir() else path.stem


def run_dive(pipeline: Pipeline, dive_path: str, out_dir: str, force: bool = False, from_stage: str | None = None,
             quiet: bool = True) -> DiveOutcome:
    """Run one dive through the pipeline (a module-level function, so that process and Dask workers can run it;
    workers stay quiet, as they have no terminal)."""
    set_quiet(quiet)
    name = dive_name(Path(dive_path))
    root = Path(out_dir) / name
    start = pipeline.index_of(from_stage) if from_stage else len(pipeline.stages)
    try:
        ws = Workspace(root)
        dive = DiveInput.resolve(Path(dive_path))
        base = load_config(dive_dir=dive.folder)
    except Exception as err:  # noqa: BLE001 — one bad dive is recorded, the campaign goes on
        return failed_dive(pipeline, dive_path, out_dir, _describe(err, root))
    outcome = DiveOutcome(name, str(ws.root))
    with progress(f"{name}: stages", total=len(pipeline.stages)) as advance:
        for k, stage in enumerate(pipeline.stages):
            t0 = time.perf_counter()
            try:
                cfg = pipeline.config_for(base, stage)
                result = STAGES[stage.type].action(dive, ws, cfg, force=force or k >= start)
                outcome.stages.append(StageOutcome(stage.tag, "skipped" if result.skipped else "done",
                                                   round(time.perf_counter() - t0, 3)))
            except Exception as err:  # noqa: BLE001 — as above
                outcome.stages.append(StageOutcome(stage.tag, "failed", round(time.perf_counter() - t0, 3),
                                                   _describe(err, root)))
                outcome.stages += [StageOutcome(s.tag, "not run") for s in pipeline.stages[k + 1:]]
                break
            advance(1)
    return outcome


def _describe(err: Exception, workspace: Path) -> str:
    """A failed stage's one line: auvpost's own error as it is; anything else as a bug, its traceback saved."""
    if isinstance(err, AuvpostError):
        return err.one_line()
    return report_bug(err, workspace)


def failed_dive(pipeline: Pipeline, dive_path: str, out_dir: str, error: str) -> DiveOutcome:
    """The outcome of a dive that could not run at all (its input, or its worker, failed): every stage failed."""
    name = dive_name(Path(dive_path))
    return DiveOutcome(name, str(Path(out_dir) / name), [StageOutcome(s.tag, "failed", 0.0, error) for s in pipeline.stages])


def _dask_client(scheduler: str | None, workers: int | None, memory_limit: str):
    from distributed import Client, LocalCluster
    address = scheduler or os.environ.get("DASK_SCHEDULER_ADDRESS")
    if address:
        try:
            return Client(address, timeout="5s"), None
        except (OSError, TimeoutError) as err:
            raise PipelineError(f"cannot reach the Dask scheduler at {address}: {err}".splitlines()[0],
                                hint="check the address (tcp://host:8786) and that the scheduler runs") from None
    cluster = LocalCluster(n_workers=workers or 2, threads_per_worker=1, processes=True, memory_limit=memory_limit,
                           dashboard_address=None)
    return Client(cluster), cluster


def _collect(pipeline: Pipeline, args: list[tuple], futures: list) -> list[DiveOutcome]:
    """Each dive's outcome from its future; a worker that died (killed, out of memory) fails its dive only."""
    outcomes = []
    for a, future in zip(args, futures):
        try:
            outcomes.append(future.result())
        except Exception as err:  # noqa: BLE001 — the worker's failure, not the dive's: reported, never lost
            outcomes.append(failed_dive(pipeline, a[1], a[2], f"its worker failed: {type(err).__name__}: {err}"))
    return outcomes


def run_pipeline(pipeline: Pipeline, dives: list[Path], out: Path, *, engine: Engine = Engine.SERIAL, force: bool = False,
                 from_stage: str | None = None, workers: int | None = None, scheduler: str | None = None,
                 memory_limit: str = "4GiB", quiet: bool = True) -> list[DiveOutcome]:
    """Run every dive; saves the resolved pipeline and the summary (run_summary.json) in `out`."""
    missing = [str(d) for d in dives if not Path(d).exists()]
    if missing:
        raise PipelineError(f"dive {missing[0]} does not exist", problems=[f"dive {m} does not exist" for m in missing])
    names = [dive_name(d) for d in dives]
    if len(set(names)) != len(names):
        raise PipelineError("two dives have the same name; their workspaces would collide", hint="rename one")
    if from_stage:
        pipeline.index_of(from_stage)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    write_text(out / "pipeline.resolved.yaml", yaml.safe_dump(pipeline.resolved(), sort_keys=False))
    args = [(pipeline, str(d), str(out), force, from_stage) for d in dives]
    if engine is Engine.SERIAL:
        outcomes = []
        with progress("dives", total=len(args)) as advance:  # stage and step bars nest below it
            for a in args:
                outcomes.append(run_dive(*a, quiet=quiet))
                advance(1)
    elif engine is Engine.PROCESS:
        with ProcessPoolExecutor(max_workers=workers or os.cpu_count()) as pool:
            outcomes = _collect(pipeline, args, [pool.submit(run_dive, *a) for a in args])
    else:
        client, cluster = _dask_client(scheduler, workers, memory_limit)
        try:  # a dive whose worker dies is retried once on another, then reported
            outcomes = _collect(pipeline, args, [client.submit(run_dive, *a, pure=False, retries=1) for a in args])
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    write_json(out / "run_summary.json", {"pipeline": pipeline.name, "engine": engine.value,
                                         "dives": [asdict(o) for o in outcomes]})
    return outcomes
