"""A fresh `auvpost reference` process pays no JIT compile: every numba kernel of the identification is cached on
disk (cache=True), so the second fresh process loads them all and compiles none, and its first identification
takes a small part of the first process's, which compiled them."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import REPO

PROBE = """
import json
import time
import numba
from auvpost.referencing import clique, identify
from tests.referencing.test_identify import scene
model, cloud, _ = scene(7, 10, 24)
t0 = time.perf_counter()
identify.identify_clique(model, cloud, sigma=0.01)
first = time.perf_counter() - t0
kernels = {f"{m.__name__}.{n}": f for m in (clique, identify) for n, f in vars(m).items()
           if isinstance(f, numba.core.registry.CPUDispatcher)}
print(json.dumps({"compiled": {k: sum(f.stats.cache_misses.values()) for k, f in kernels.items()},
                  "loaded": {k: sum(f.stats.cache_hits.values()) for k, f in kernels.items()}, "first_s": first}))
"""


def _fresh_process(cache) -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO), "NUMBA_CACHE_DIR": str(cache)})
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_fresh_process_loads_the_identification_kernels_and_compiles_none(tmp_path):
    compiling = _fresh_process(tmp_path)  # the first process with an empty cache compiles and writes it
    assert compiling["compiled"]["auvpost.referencing.clique._max_cliques"] >= 1
    probe = _fresh_process(tmp_path)
    assert not any(probe["compiled"].values()), probe["compiled"]
    # loading is a small part of compiling (about 0.2 s against 10 s here): no compile hides in the first call
    assert probe["first_s"] < compiling["first_s"] / 5, (probe["first_s"], compiling["first_s"])
    # the entry points were loaded from the cache (their callees are compiled into them)
    assert probe["loaded"]["auvpost.referencing.clique._max_cliques"] >= 1
    assert probe["loaded"]["auvpost.referencing.identify.consistency_graph"] >= 1
