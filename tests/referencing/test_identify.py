"""CP identification: the clique search agrees with the paper's exhaustive search; symmetric models are flagged."""

from __future__ import annotations

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from auvpost.referencing.identify import identify_clique, identify_exhaustive


def scene(seed: int, n: int, m: int, *, hidden: float = 0.25, sigma: float = 0.01, twin: float = 0.0):
    """A model of n CPs, seen from a random pose with noise σ, some CPs hidden, the rest of m points outliers;
    with twin > 0 a second, identical object stands 3–4 m beside the first with that share of its CPs in view (a
    structured outlier: every distance among them matches the model). Returns (model, cloud, truth: cloud index →
    CP index of the first object)."""
    rng = np.random.default_rng(seed)
    model = rng.uniform(-1.0, 1.0, (n, 3))
    rot, t = Rotation.random(random_state=rng).as_matrix(), rng.uniform(-2, 2, 3)
    visible = np.flatnonzero(rng.random(n) > hidden)[:m]
    pts = (model[visible] - t) @ rot + rng.normal(0, sigma, (len(visible), 3))
    twins = np.empty((0, 3))
    if twin > 0:
        twin_cps = rng.permutation(n)[: min(int(round(twin * n)), m - len(visible))]
        shift = rng.normal(size=3)
        shift *= rng.uniform(3.0, 4.0) / np.linalg.norm(shift)
        twin_rot = Rotation.random(random_state=rng).as_matrix()
        twins = (model[twin_cps] @ twin_rot.T + shift - t) @ rot + rng.normal(0, sigma, (len(twin_cps), 3))
    outliers = rng.uniform(-1.5, 1.5, (m - len(visible) - len(twins), 3)) @ rot
    cloud = np.vstack([pts, twins, outliers])
    perm = rng.permutation(m)
    cloud = cloud[perm]
    inverse = np.argsort(perm)
    return model, cloud, {int(inverse[k]): int(visible[k]) for k in range(len(visible))}


@settings(max_examples=60, deadline=None)
@given(st.integers(0, 10_000), st.integers(4, 8), st.integers(0, 4))
def test_clique_gives_the_exhaustive_assignment(seed, n, extra):
    model, cloud, _ = scene(seed, n, max(3, n - 1 + extra))
    exhaustive = identify_exhaustive(model, cloud, sigma=0.01, max_checks=10**6)  # ≤ 8 CPs, ≤ 11 points: < 10⁵
    assert exhaustive.finished
    clique = identify_clique(model, cloud, sigma=0.01, reinclude=False)
    assert clique.assignments == exhaustive.assignments


def test_clique_finds_the_truth_with_outliers():
    wrong = 0
    for seed in range(40):
        model, cloud, truth = scene(seed, 20, 60)
        got = identify_clique(model, cloud, sigma=0.01)
        assert not got.ambiguous
        wrong += got.best != truth
    assert wrong == 0


def test_reinclusion_recovers_inliers_the_clique_left_out():
    recovered = found = inliers = 0
    for seed in range(60):
        model, cloud, truth = scene(seed, 12, 20)
        clique_only = identify_clique(model, cloud, sigma=0.01, reinclude=False)
        full = identify_clique(model, cloud, sigma=0.01, reinclude=True)
        assert set(full.best.items()) <= set(truth.items())  # never a wrong identification
        recovered += len(full.best) - len(clique_only.best)
        found += len(full.best)
        inliers += len(truth)
    assert recovered > 0  # 3-σ distance checks drop a few inliers; the pose-based pass brings them back
    assert found / inliers >= 0.99


def test_symmetric_model_is_ambiguous():
    square = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], float)
    rng = np.random.default_rng(0)
    cloud = square[[2, 0, 3, 1]] + rng.normal(0, 0.001, (4, 3))
    got = identify_clique(square, cloud, sigma=0.002)
    assert got.ambiguous and len(got.assignments) == 8  # the square's eight symmetries
    assert {0: 2, 1: 0, 2: 3, 3: 1} in got.assignments
    assert identify_exhaustive(square, cloud, sigma=0.002).assignments == got.assignments


def test_prior_mask_limits_the_correspondences():
    model, cloud, truth = scene(7, 12, 40)
    allowed = np.zeros((len(cloud), len(model)), bool)
    for j, i in truth.items():
        allowed[j, i] = True
    allowed[:, 0] = True  # CP 0 may be anything
    got = identify_clique(model, cloud, sigma=0.01, allowed=allowed, reinclude=False)
    assert set(got.best.items()) <= set(truth.items())
    forbidden = allowed.copy()
    j0 = next(iter(truth))
    forbidden[j0, truth[j0]] = False
    without = identify_clique(model, cloud, sigma=0.01, allowed=forbidden, reinclude=False)
    assert (j0, truth[j0]) not in without.best.items()


def test_assignments_that_differ_in_one_cp_are_resolved_by_their_pose():
    # a frame of bench_reference's N = 20, M = 200 cell where stray points are as coherent with the others as two
    # CPs' own points: maximum cliques that share all but those pairs
    model, cloud, truth = scene(22_006, 20, 200)
    cliques = identify_clique(model, cloud, sigma=0.01, reinclude=False)
    assert cliques.ambiguous
    shared = set.intersection(*(set(a.items()) for a in cliques.assignments))
    assert len(shared) == len(cliques.assignments[0]) - 2
    got = identify_clique(model, cloud, sigma=0.01)
    assert not got.ambiguous and got.best == truth


def test_a_second_identical_object_in_view_is_not_taken_for_the_first():
    wrong = 0
    for seed in range(20):
        model, cloud, truth = scene(seed, 20, 60, twin=0.4)
        got = identify_clique(model, cloud, sigma=0.01)
        wrong += got.ambiguous or got.best != truth
    assert wrong == 0
