"""CP identification per frame: auvpost's maximum-clique search against maintained maximum-clique solvers on the
same correspondence graphs, and against a RANSAC baseline on the same frames.

    .venv/bin/python benchmarks/bench_reference.py

Frames: random models of N CPs, σ = 1 cm, a quarter of the CPs hidden, the rest of the M cloud points outliers —
uniform ones, or (family "twin") a second identical object 3–4 m away with 40 % of its CPs in view, whose points
agree with the model in every distance. FRAMES frames per cell.
- auvpost: `maximum_cliques` on the graph (the search alone), and the whole `identify_clique` (graph building and
  re-inclusion included), whose answer is scored against the truth: correct (one assignment, of at least three
  CPs, every one true), ambiguous (several equally large ones: flagged, so referencing leaves the frame out) or
  wrong (one assignment with a false pair: the failure that matters).
- igraph 1.0 (C): `Graph.largest_cliques()`, all maximum cliques — what auvpost's search returns (it keeps the
  first MAX_FOUND it finds: more only say the frame is ambiguous); its graph is built from the same edges
  outside the timing, as its users build a graph once. Scored as agreeing with auvpost's cliques.
- networkx: `max_weight_clique(G, weight=None)`, its exact maximum clique (branch and bound); on the first
  PEER_FRAMES frames of a cell only (seconds per frame at M = 200).
- RANSAC: minimal samples of three mutually consistent correspondences (an edge of the same graph and a common
  neighbour, which is how RANSAC is run where putative matches are this ambiguous), a Kabsch fit each, inliers
  the CPs whose predicted position has a cloud point within 4 σ; adaptive stop at 99.9 % confidence with the
  inlier-edge share of the best hypothesis; on the first PEER_FRAMES frames of a cell. Scored as correct or wrong
  (it has no notion of ambiguity).
Every numba kernel is cached on disk (cache=True): the first call below loads them, it compiles nothing when the
cache is warm. Prints median and p95 ms per cell; the last lines are clique_speedup_vs_igraph_N20_M200=X (the
search alone, medians; goal ≥ 10 at 100 % correct identifications) and identification_ms_N20_M200=Y (goal ≤ 20).
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import igraph
import networkx as nx
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))
from auvpost.referencing.clique import maximum_cliques  # noqa: E402
from auvpost.referencing.identify import REINCLUDE_GATE, correspondence_graph, identify_clique  # noqa: E402
from tests.referencing.test_identify import scene  # noqa: E402

FRAMES = 50
PEER_FRAMES = 5
SIGMA = 0.01
CONFIDENCE = 0.999
MAX_ITERATIONS = 50_000
MAX_FOUND = 16  # maximum_cliques' default, which identify_clique uses


def edges_of(rows: np.ndarray, nv: int) -> np.ndarray:
    adj = np.unpackbits(rows.view(np.uint8), axis=1, bitorder="little")[:, :nv].astype(bool)
    return np.argwhere(np.triu(adj, 1)), adj


def _kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """R, t with dst ≈ R src + t."""
    cs, cd = src.mean(axis=0), dst.mean(axis=0)
    u, _, vt = np.linalg.svd((src - cs).T @ (dst - cd))
    d = np.sign(np.linalg.det(vt.T @ u.T))
    r = vt.T @ np.diag([1.0, 1.0, d]) @ u.T
    return r, cd - r @ cs


def ransac(model, cloud, edges, adj, rng) -> dict[int, int]:
    """Graph-guided RANSAC (see the module docstring); returns cloud index → CP index of the best hypothesis."""
    n = len(model)
    best: dict[int, int] = {}
    if len(edges) == 0:
        return best
    needed, it = MAX_ITERATIONS, 0
    while it < needed:
        it += 1
        a, b = edges[rng.integers(len(edges))]
        common = np.flatnonzero(adj[a] & adj[b])
        if common.size == 0:
            continue
        sample = np.array([a, b, rng.choice(common)])
        r, t = _kabsch(model[sample % n], cloud[sample // n])
        predicted = model @ r.T + t
        dist = np.linalg.norm(predicted[:, None, :] - cloud[None, :, :], axis=2)
        nearest = dist.argmin(axis=1)
        ok = dist[np.arange(n), nearest] <= REINCLUDE_GATE * SIGMA
        pairs = {int(nearest[i]): int(i) for i in np.flatnonzero(ok)}
        if len(pairs) > len(best):
            best = pairs
            s = len(best)
            share = min(1.0, s * (s - 1) / 2 / len(edges))
            needed = min(MAX_ITERATIONS, int(np.ceil(np.log(1 - CONFIDENCE) / np.log1p(-share)))) if share < 1 else 1
    return best


def _correct(pairs: dict[int, int] | None, truth: dict[int, int]) -> bool:
    return pairs is not None and len(pairs) >= 3 and set(pairs.items()) <= set(truth.items())


def _stats(ms: list[float]) -> str:
    return f"{np.median(ms):8.1f} {np.percentile(ms, 95):7.1f}" if ms else f"{'–':>8} {'–':>7}"


def main() -> None:
    t0 = time.perf_counter()
    identify_clique(*scene(0, 5, 6)[:2])
    print(f"first call (kernels loaded from the numba cache, or compiled): {time.perf_counter() - t0:.2f} s")
    print(f"{'family':>7} {'N':>3} {'M':>4} | {'search ms':>8} {'p95':>7} {'ident ms':>8} {'p95':>7} "
          f"{'correct':>7} {'ambig':>5} {'wrong':>5} | {'igraph ms':>8} {'p95':>7} {'same':>5} | {'networkx':>8} | "
          f"{'RANSAC ms':>8} {'p95':>7} {'correct':>7} {'wrong':>5}")
    speedup = ident_ms = None
    for family, twin in (("uniform", 0.0), ("twin", 0.4)):
        for n in (10, 20, 40):
            for m in (12, 24, 60, 200):
                search, ident, ig, nxs, rs = [], [], [], [], []
                correct = ambiguous = wrong = same = r_correct = r_wrong = 0
                rng = np.random.default_rng(n * 1000 + m)
                for f in range(FRAMES):
                    model, cloud, truth = scene(100_000 * (twin > 0) + 1000 * n + 10 * m + f, n, m, twin=twin)
                    t = time.perf_counter()
                    got = identify_clique(model, cloud, sigma=SIGMA)
                    ident.append(1000 * (time.perf_counter() - t))
                    ambiguous += got.ambiguous
                    correct += not got.ambiguous and _correct(got.best, truth)
                    wrong += not got.ambiguous and got.best is not None and not _correct(got.best, truth)
                    rows = correspondence_graph(model, cloud, sigma=SIGMA)
                    t = time.perf_counter()
                    ours = maximum_cliques(rows, min_size=3)
                    search.append(1000 * (time.perf_counter() - t))
                    edges, adj = edges_of(rows, n * m)
                    g = igraph.Graph(n=n * m, edges=edges.tolist())
                    t = time.perf_counter()
                    theirs = g.largest_cliques()
                    ig.append(1000 * (time.perf_counter() - t))
                    theirs = {tuple(sorted(c)) for c in theirs}
                    same += {tuple(c) for c in ours} <= theirs and len(ours) == min(len(theirs), MAX_FOUND)
                    if f < PEER_FRAMES:
                        gx = nx.Graph()
                        gx.add_nodes_from(range(n * m))
                        gx.add_edges_from(edges.tolist())
                        t = time.perf_counter()
                        nx.max_weight_clique(gx, weight=None)
                        nxs.append(1000 * (time.perf_counter() - t))
                        t = time.perf_counter()
                        pairs = ransac(model, cloud, edges, adj, rng)
                        rs.append(1000 * (time.perf_counter() - t))
                        r_correct += _correct(pairs, truth)
                        r_wrong += bool(pairs) and not _correct(pairs, truth)
                print(f"{family:>7} {n:>3} {m:>4} | {_stats(search)} {_stats(ident)} {correct / FRAMES:7.0%} "
                      f"{ambiguous / FRAMES:5.0%} {wrong / FRAMES:5.0%} | {_stats(ig)} {same / FRAMES:5.0%} | "
                      f"{np.median(nxs):8.1f} | {_stats(rs)} {r_correct / PEER_FRAMES:7.0%} "
                      f"{r_wrong / PEER_FRAMES:5.0%}", flush=True)
                if (family, n, m) == ("uniform", 20, 200):
                    speedup = float(np.median(ig) / np.median(search))
                    ident_ms = float(np.median(ident))
    print(f"clique_speedup_vs_igraph_N20_M200={speedup:.1f}")
    print(f"identification_ms_N20_M200={ident_ms:.1f}")


if __name__ == "__main__":
    main()
