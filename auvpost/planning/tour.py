"""`plan tour`: the order of CP sets and targets over several objects that first minimises the number of
transitions between objects (hydro-acoustic navigation legs), then the distance; exact by dynamic programming
(Held–Karp) on small cases, nearest neighbour + 2-opt beyond."""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from auvpost.io.objects import ObjectModel
from auvpost.planning.errors import PlanningError

EXACT_LIMIT = 11  # visits; Held–Karp is O(n² 2ⁿ)
TRANSITION = 1e7  # cost of one transition in metres: larger than any tour, so transitions come first


@dataclass(frozen=True)
class Visit:
    object: str
    cp_set: str
    position: np.ndarray  # world centroid of the CP set, m
    targets: tuple[str, ...]
    fallback: tuple[str, ...]  # the object's other CP sets, nearest to the targets first


def visits_of(objects: list[ObjectModel]) -> list[Visit]:
    """One visit per CP set that references at least one target (each target at the set its database names);
    an object without targets is visited at its set nearest to its origin."""
    out = []
    for obj in objects:
        by_set: dict[str, list] = {}
        for t in obj.targets:
            by_set.setdefault(t.cp_set, []).append(t)
        if not by_set:
            if not obj.cp_sets:
                raise PlanningError(f"object '{obj.id}' has neither CP sets nor targets: the tour has nothing to visit there",
                                    hint="give it a cp_sets entry in objects.yaml, or leave it out (docs/objects.md)")
            nearest = min(obj.cp_sets, key=lambda k: float(np.linalg.norm(np.mean(list(obj.cp_sets[k].values()), axis=0))))
            by_set[nearest] = []
        for set_id, targets in sorted(by_set.items()):
            centre = np.mean(list(obj.cp_sets[set_id].values()), axis=0)
            focus = np.mean([t.position for t in targets], axis=0) if targets else centre
            others = sorted((k for k in obj.cp_sets if k != set_id),
                            key=lambda k: float(np.linalg.norm(np.mean(list(obj.cp_sets[k].values()), axis=0) - focus)))
            out.append(Visit(obj.id, set_id, obj.to_world(centre[None])[0], tuple(t.id for t in targets), tuple(others)))
    return out


def _costs(visits: list[Visit], start: np.ndarray, finish: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Leg costs between visits, from the start and to the finish (transitions weigh TRANSITION each)."""
    pos = np.array([v.position[:2] for v in visits])
    objs = np.array([v.object for v in visits])
    between = np.linalg.norm(pos[:, None] - pos[None], axis=2) + TRANSITION * (objs[:, None] != objs[None])
    from_start = np.linalg.norm(pos - start[:2], axis=1) + TRANSITION
    to_finish = np.zeros(len(visits)) if finish is None else np.linalg.norm(pos - finish[:2], axis=1) + TRANSITION
    return between, from_start, to_finish


def tour_cost(order: list[int], between: np.ndarray, from_start: np.ndarray, to_finish: np.ndarray) -> float:
    return float(from_start[order[0]] + sum(between[a, b] for a, b in zip(order[:-1], order[1:])) + to_finish[order[-1]])


def _held_karp(between: np.ndarray, from_start: np.ndarray, to_finish: np.ndarray) -> list[int]:
    n = len(from_start)
    full = 1 << n
    cost = np.full((full, n), np.inf)
    parent = np.full((full, n), -1, np.int64)
    for j in range(n):
        cost[1 << j, j] = from_start[j]
    for mask in range(1, full):
        for j in range(n):
            c = cost[mask, j]
            if not np.isfinite(c):
                continue
            rest = ~mask & (full - 1)
            k = rest
            while k:
                low = k & -k
                i = low.bit_length() - 1
                alt = c + between[j, i]
                if alt < cost[mask | low, i]:
                    cost[mask | low, i] = alt
                    parent[mask | low, i] = j
                k ^= low
    last = int(np.argmin(cost[full - 1] + to_finish))
    order, mask = [], full - 1
    while last != -1:
        order.append(last)
        prev = int(parent[mask, last])
        mask ^= 1 << last
        last = prev
    return order[::-1]


def _two_opt(order: list[int], between, from_start, to_finish) -> list[int]:
    best, improved = order, True
    while improved:
        improved = False
        for i, j in itertools.combinations(range(len(best)), 2):
            cand = best[:i] + best[i:j + 1][::-1] + best[j + 1:]
            if tour_cost(cand, between, from_start, to_finish) < tour_cost(best, between, from_start, to_finish) - 1e-9:
                best, improved = cand, True
    return best


def order_visits(visits: list[Visit], start: np.ndarray, finish: np.ndarray | None = None) -> tuple[list[int], bool]:
    """(order of the visits, exact?) minimising transitions first, then distance."""
    between, from_start, to_finish = _costs(visits, np.asarray(start, float), None if finish is None else np.asarray(finish, float))
    n = len(visits)
    if n <= 1:
        return list(range(n)), True
    if n <= EXACT_LIMIT:
        return _held_karp(between, from_start, to_finish), True
    order, left = [], set(range(n))
    here = from_start.copy()
    while left:
        nxt = min(left, key=lambda k: here[k])
        order.append(nxt)
        left.remove(nxt)
        here = between[nxt]
    return _two_opt(order, between, from_start, to_finish), False


def tour_stats(visits: list[Visit], order: list[int], start: np.ndarray, finish: np.ndarray | None) -> dict:
    """Transitions (legs between different objects, from the start and to the finish) and horizontal distance."""
    between, from_start, to_finish = _costs(visits, np.asarray(start, float), None if finish is None else np.asarray(finish, float))
    total = tour_cost(order, between, from_start, to_finish)
    transitions = int(round(total // TRANSITION))
    return {"transitions": transitions, "distance_m": round(total - transitions * TRANSITION, 3)}
