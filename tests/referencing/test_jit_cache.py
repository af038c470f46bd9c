"""A fresh `auvpost reference` process pays no JIT compile: every numba kernel of the identification is cached on
disk (cache=True), so the second fresh process loads them all and compiles none."""

from __future__ import annotations

import json
import os
import subprocess
import sys

from tests.conftest import REPO

PROBE = """
import json
import numba
from auvpost.referencing import clique, identify
from tests.referencing.test_identify import scene
model, cloud, _ = scene(7, 10, 24)
identify.identify_clique(model, cloud, sigma=0.01)
kernels = {f"{m.__name__}.{n}": f for m in (clique, identify) for n, f in vars(m).items()
           if isinstance(f, numba.core.registry.CPUDispatcher)}
print(json.dumps({"compiled": {k: sum(f.stats.cache_misses.values()) for k, f in kernels.items()},
                  "loaded": {k: sum(f.stats.cache_hits.values()) for k, f in kernels.items()}}))
"""


def _fresh_process() -> dict:
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True, cwd=REPO,
                          env={**os.environ, "PYTHONPATH": str(REPO)})
    assert done.returncode == 0, done.stderr
    return json.loads(done.stdout.strip().splitlines()[-1])


def test_a_fresh_process_loads_the_identification_kernels_and_compiles_none():
    _fresh_process()  # the first process of a new checkout compiles and writes the cache
    probe = _fresh_process()
    assert not any(probe["compiled"].values()), probe["compiled"]
    # the entry points were loaded from the cache (their callees are compiled into them)
    assert probe["loaded"]["auvpost.referencing.clique._max_cliques"] >= 1
    assert probe["loaded"]["auvpost.referencing.identify.consistency_graph"] >= 1
