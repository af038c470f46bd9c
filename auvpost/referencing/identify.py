"""Identification of a model's characteristic points (CPs) in a stereo cloud by structural coherence.

Two methods give the same answer wherever the exhaustive one finishes:
- `identify_exhaustive`: the paper's search as written — n-subsets of the cloud from n = min(N, M) down to 3
  whose sorted pairwise distances equal (within tolerance) those of an n-subset of the model, first match wins,
  then each point identified from the pairs of equal distances it takes part in; with a budget of checks.
- `identify_clique`: candidate correspondences (cloud point, CP) as graph vertices, joined where the two
  distances agree within their tolerance; the maximum clique is the largest coherent assignment. Then a
  re-inclusion pass adds CPs whose predicted position (from the fitted pose) has one cloud point within 4 σ, and
  resolves equally large assignments that differ in one or two CPs by the pose of the pairs they share.
Symmetric models have several equally large assignments with little in common: all are returned and the result
is flagged ambiguous.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass, field

import numba
import numpy as np

from auvpost.referencing.clique import maximum_cliques
from auvpost.referencing.errors import ReferencingError
from auvpost.referencing.pose import fit_rigid

K_SIGMA = 3.0  # distances agree within K_SIGMA standard deviations
REINCLUDE_GATE = 4.03  # Mahalanobis radius of re-inclusion: 99.9 % of a 3-D Gaussian lies within
MAX_CONTESTED = 2  # equally large assignments differing in at most this many pairs are resolved by their pose


@dataclass
class Identification:
    """CP assignments: each is a dict cloud index → model index. `finished` is False when the check budget ran out."""

    assignments: list[dict[int, int]] = field(default_factory=list)
    finished: bool = True
    seconds: float = 0.0

    @property
    def best(self) -> dict[int, int] | None:
        return self.assignments[0] if self.assignments else None

    @property
    def ambiguous(self) -> bool:
        return len(self.assignments) > 1


def _distances(p: np.ndarray) -> np.ndarray:
    return np.linalg.norm(p[:, None, :] - p[None, :, :], axis=2)


@numba.njit(cache=True)
def consistency_graph(cloud: np.ndarray, cov: np.ndarray, dm: np.ndarray, allowed: np.ndarray) -> np.ndarray:
    """Adjacency of the correspondences as bit rows (clique's layout): vertex j·N + i is cloud point j ↔ CP i (if
    allowed[j, i]); two vertices are joined when they differ in both points and |d(c_j, c_k) − d(p_i, p_l)| is
    within K_SIGMA σ of the cloud distance (its σ from the points' covariances projected on the line joining them:
    stereo points are uncertain mostly along the viewing ray). Each CP's distances are sorted once, so a cloud pair
    visits only the CP pairs within its tolerance."""
    m, n = cloud.shape[0], dm.shape[0]
    nv = m * n
    rows = np.zeros((nv, max(1, (nv + 63) // 64)), np.uint64)
    by_distance = np.empty((n, n), np.int64)
    sorted_dm = np.empty((n, n))
    for i in range(n):
        by_distance[i] = np.argsort(dm[i])
        sorted_dm[i] = dm[i][by_distance[i]]
    u = np.empty(3)
    for j in range(m):
        for k in range(j + 1, m):
            for x in range(3):
                u[x] = cloud[j, x] - cloud[k, x]
            d = np.sqrt(u[0] * u[0] + u[1] * u[1] + u[2] * u[2])
            u /= max(d, 1e-12)
            var = 0.0
            for x in range(3):
                for y in range(3):
                    var += u[x] * (cov[j, x, y] + cov[k, x, y]) * u[y]
            t = K_SIGMA * np.sqrt(max(var, 1e-12))
            for i in range(n):
                if not allowed[j, i]:
                    continue
                a = j * n + i
                q = np.searchsorted(sorted_dm[i], d - t)
                while q < n and sorted_dm[i, q] <= d + t:
                    l = by_distance[i, q]
                    q += 1
                    if l != i and allowed[k, l]:
                        b = k * n + l
                        rows[a, b >> 6] |= np.uint64(1) << np.uint64(b & 63)
                        rows[b, a >> 6] |= np.uint64(1) << np.uint64(a & 63)
    return rows


@numba.njit(cache=True)
def orient_graph(rows: np.ndarray, cloud: np.ndarray, cov: np.ndarray, rotation: np.ndarray, rotation_sigma: float,
                 model: np.ndarray, gate2: float) -> None:
    """Keep only the edges whose cloud vector c_k − c_j, rotated into the model frame, equals the model vector
    p_l − p_i within the Mahalanobis gate: the points' covariances plus the prior rotation's uncertainty
    (σ_rot · length, isotropic). The edges are visited through the set bits of the rows, and a cloud pair's
    information matrix is computed once, when its first edge is met."""
    n = model.shape[0]
    m = cloud.shape[0]
    words = rows.shape[1]
    diff = np.empty((m, 3))
    info = np.empty((m, 3, 3))
    seen = np.full(m, -1, np.int64)  # the j for which diff[k] and info[k] hold the pair (j, k), else −1
    for j in range(m):
        for i in range(n):
            a = j * n + i
            for w in range((a + 1) >> 6, words):
                bits = rows[a, w]
                while bits != 0:
                    low = bits & (~bits + np.uint64(1))
                    bits ^= low
                    b = w * 64 + int(np.log2(float(low)) + 0.5)
                    if b <= a:
                        continue
                    k, l = b // n, b % n
                    if seen[k] != j:
                        seen[k] = j
                        diff[k] = rotation @ (cloud[k] - cloud[j])
                        pair = rotation @ (cov[j] + cov[k]) @ rotation.T
                        extra = rotation_sigma * rotation_sigma * np.sum(diff[k] ** 2) + 1e-12
                        for x in range(3):
                            pair[x, x] += extra
                        info[k] = np.linalg.inv(pair)
                    r0 = diff[k, 0] - (model[l, 0] - model[i, 0])
                    r1 = diff[k, 1] - (model[l, 1] - model[i, 1])
                    r2 = diff[k, 2] - (model[l, 2] - model[i, 2])
                    f = info[k]
                    q = (r0 * (f[0, 0] * r0 + f[0, 1] * r1 + f[0, 2] * r2)
                         + r1 * (f[1, 0] * r0 + f[1, 1] * r1 + f[1, 2] * r2)
                         + r2 * (f[2, 0] * r0 + f[2, 1] * r1 + f[2, 2] * r2))
                    if q > gate2:
                        rows[a, w] &= ~low
                        rows[b, a >> 6] &= ~(np.uint64(1) << np.uint64(a & 63))


ORIENT_GATE2 = 14.16  # χ²(3) at 99.7 %: the 3-σ gate of a 3-D vector


def correspondence_graph(model: np.ndarray, cloud: np.ndarray, *, cov: np.ndarray | None = None, sigma: float = 0.01,
                         allowed: np.ndarray | None = None, rotation: np.ndarray | None = None,
                         rotation_sigma: float = 0.0) -> np.ndarray:
    """The graph identify_clique searches (bit rows; the arguments as there)."""
    n, m = len(model), len(cloud)
    allowed = np.ones((m, n), np.bool_) if allowed is None else np.ascontiguousarray(allowed, np.bool_)
    cloud = np.ascontiguousarray(cloud, np.float64)
    covs = np.ascontiguousarray(cov if cov is not None else np.broadcast_to(np.eye(3) * sigma ** 2, (m, 3, 3)), np.float64)
    adj = consistency_graph(cloud, covs, _distances(model), allowed)
    if rotation is not None:
        orient_graph(adj, cloud, covs, np.ascontiguousarray(rotation, np.float64), float(rotation_sigma),
                     np.ascontiguousarray(model, np.float64), ORIENT_GATE2)
    return adj


def identify_clique(model: np.ndarray, cloud: np.ndarray, *, cov: np.ndarray | None = None, sigma: float = 0.01,
                    reinclude: bool = True, max_assignments: int = 16, allowed: np.ndarray | None = None,
                    rotation: np.ndarray | None = None, rotation_sigma: float = 0.0) -> Identification:
    """Maximum-clique identification of model (N, 3) CPs in cloud (M, 3); cov (M, 3, 3) or isotropic sigma;
    allowed (M, N): which correspondences may be considered (a navigation prior), all by default; rotation
    (model ← cloud, 3 × 3, known to rotation_sigma rad) makes the pairs agree as vectors, not only in length."""
    t0 = time.perf_counter()
    n, m = len(model), len(cloud)
    if n < 3 or m < 3:
        return Identification(seconds=time.perf_counter() - t0)
    adj = correspondence_graph(model, cloud, cov=cov, sigma=sigma, allowed=allowed, rotation=rotation,
                               rotation_sigma=rotation_sigma)
    cliques = maximum_cliques(adj, min_size=3, max_found=max_assignments)
    assignments = []
    for c in cliques:
        pairs = {int(v // n): int(v % n) for v in c}
        if reinclude:
            pairs = _reinclude(model, cloud, pairs, cov, sigma)
        if pairs not in assignments:
            assignments.append(pairs)
    assignments.sort(key=lambda a: (-len(a), sorted(a.items())))
    top = [a for a in assignments if len(a) == len(assignments[0])] if assignments else []
    if reinclude and len(top) > 1:
        # equally large assignments that differ in a CP or two (a stray point as close to a CP's place as its
        # own): the pairs they share fix the pose, which then picks the nearer point for each contested CP
        common = dict(set.intersection(*(set(a.items()) for a in top)))
        if len(common) >= max(3, len(top[0]) - MAX_CONTESTED):
            top = [_reinclude(model, cloud, common, cov, sigma)]
    return Identification(top, True, time.perf_counter() - t0)


def _reinclude(model, cloud, pairs, cov, sigma):
    """Fit on the clique, then add each unassigned CP whose predicted position has exactly one unassigned cloud
    point within the re-inclusion gate, which no other unassigned CP's gate holds (two candidates, or a point two
    CPs could claim, are left out: a guess there is how a wrong pair gets in); repeated while it adds points."""
    while True:
        j_idx = np.array(list(pairs))
        i_idx = np.array([pairs[j] for j in j_idx])
        try:
            pose = fit_rigid(model[i_idx], cloud[j_idx], cov[j_idx] if cov is not None else None, sigma=sigma)
        except ReferencingError:  # a degenerate clique fixes no pose to predict from
            return pairs
        predicted = (model - pose.t) @ pose.R  # model points in the cloud's frame
        free_j = np.array([j for j in range(len(cloud)) if j not in pairs], dtype=int)
        free_i = np.array([i for i in range(len(model)) if i not in pairs.values()], dtype=int)
        if free_j.size == 0 or free_i.size == 0:
            return pairs
        d = cloud[free_j][None, :, :] - predicted[free_i][:, None, :]  # (free CPs, free points, 3)
        if cov is not None:
            md = np.sqrt(np.einsum("ina,nab,inb->in", d, np.linalg.inv(cov[free_j]), d))
        else:
            md = np.linalg.norm(d, axis=2) / sigma
        inside = md <= REINCLUDE_GATE
        added = {int(free_j[k]): int(free_i[r]) for r, k in zip(*np.nonzero(inside))
                 if inside[r].sum() == 1 and inside[:, k].sum() == 1}
        if not added:
            return pairs
        pairs = {**pairs, **added}


def identify_exhaustive(model: np.ndarray, cloud: np.ndarray, *, sigma: float = 0.01, max_checks: int = 200_000
                        ) -> Identification:
    """The paper's structural-coherence search (ALGORITHMS.md §4 step 2), exactly as written, stopped after
    max_checks subsets sorted or compared (a count, not a time, so that where it stops does not depend on the machine)."""
    t0 = time.perf_counter()
    n_model, m = len(model), len(cloud)
    dm, dc = _distances(model), _distances(cloud)
    tol = K_SIGMA * np.sqrt(2.0) * sigma
    checks = 0
    for n in range(min(n_model, m), 2, -1):
        iu = np.triu_indices(n, 1)
        found: list[dict[int, int]] = []
        model_sets: list[tuple[tuple[int, ...], np.ndarray]] = []  # filled lazily: there can be astronomically many
        model_iter = itertools.combinations(range(n_model), n)
        for cs in itertools.combinations(range(m), n):
            dists = np.sort(dc[np.ix_(cs, cs)][iu])
            k = 0
            while True:
                checks += 1
                if checks > max_checks:
                    return Identification([], False, time.perf_counter() - t0)
                if k == len(model_sets):
                    ms = next(model_iter, None)
                    if ms is None:
                        break
                    model_sets.append((ms, np.sort(dm[np.ix_(ms, ms)][iu])))
                ms, mdists = model_sets[k]
                k += 1
                if np.all(np.abs(dists - mdists) <= tol):
                    for a in _point_identities(cs, ms, dc, dm, tol):
                        if a not in found:
                            found.append(a)
        if found:  # the first (largest) n with a match wins; every equally good assignment is reported
            found.sort(key=lambda a: sorted(a.items()))
            return Identification(found, True, time.perf_counter() - t0)
    return Identification([], True, time.perf_counter() - t0)


def _point_identities(cs, ms, dc, dm, tol):
    """Bijections cloud subset → model subset under which every pair of distances is equal (within tol):
    each cloud point's candidates are the CPs whose distances to the others match its own, then a
    backtracking check over the pairs."""
    cs, ms = list(cs), list(ms)
    cand = {}
    for c in cs:
        sig_c = np.sort([dc[c, o] for o in cs if o != c])
        cand[c] = [p for p in ms if np.all(np.abs(sig_c - np.sort([dm[p, o] for o in ms if o != p])) <= tol)]
    out = []

    def extend(k, used, partial):
        if k == len(cs):
            out.append(dict(partial))
            return
        c = cs[k]
        for p in cand[c]:
            if p in used:
                continue
            if all(abs(dc[c, c2] - dm[p, p2]) <= tol for c2, p2 in partial.items()):
                partial[c] = p
                used.add(p)
                extend(k + 1, used, partial)
                used.discard(p)
                del partial[c]

    extend(0, set(), {})
    return out
