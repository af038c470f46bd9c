"""The inspection tour: fewest transitions, then shortest — exact against brute force on small cases."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from auvpost.io.objects import ObjectModel, Target
from auvpost.planning.tour import order_visits, tour_stats, visits_of


def _objects(rng: np.random.Generator, n_objects: int) -> list[ObjectModel]:
    out = []
    for i in range(n_objects):
        sets = {s: {k: rng.uniform(-3, 3, 3) for k in range(1, 5)} for s in "ABC"[: rng.integers(1, 4)]}
        targets = [Target(f"t{i}_{j}", rng.uniform(-3, 3, 3), rng.choice(list(sets))) for j in range(rng.integers(1, 4))]
        out.append(ObjectModel(f"obj_{i}", "test", rng.uniform(-200, 200, 3), np.array([0, 0, 0, 1.0]), 0.5, 0.2, 2.0, sets, targets))
    return out


def _brute(visits, start, finish):
    best = None
    for perm in itertools.permutations(range(len(visits))):
        s = tour_stats(visits, list(perm), start, finish)
        key = (s["transitions"], s["distance_m"])
        if best is None or key < best:
            best = key
    return best


@pytest.mark.parametrize("seed", range(8))
def test_tour_is_optimal_on_small_cases(seed):
    rng = np.random.default_rng(seed)
    visits = visits_of(_objects(rng, 3))
    visits = visits[:7]
    start = rng.uniform(-200, 200, 2)
    finish = None if seed % 2 else rng.uniform(-200, 200, 2)
    order, exact = order_visits(visits, start, finish)
    assert exact and sorted(order) == list(range(len(visits)))
    s = tour_stats(visits, order, start, finish)
    assert (s["transitions"], s["distance_m"]) == pytest.approx(_brute(visits, start, finish))


def test_each_object_is_visited_in_one_go_and_targets_reference_their_set():
    rng = np.random.default_rng(42)
    objects = _objects(rng, 5)
    visits = visits_of(objects)
    order, _ = order_visits(visits, np.zeros(2))
    sequence = [visits[k].object for k in order]
    runs = [k for k, _ in itertools.groupby(sequence)]
    assert len(runs) == len(set(sequence)) == 5  # no object left and come back to
    for obj in objects:
        for t in obj.targets:
            v = next(v for v in visits if v.object == obj.id and t.id in v.targets)
            assert v.cp_set == t.cp_set
            assert set(v.fallback) == set(obj.cp_sets) - {t.cp_set}  # the other sets, kept as the fallback
