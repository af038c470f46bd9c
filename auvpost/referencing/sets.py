"""The CP sets of the object database as the frame loop uses them: points, labels, targets, a-priori pose; and
per object with several sets, their union (one model of every CP of the object)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.objects import ObjectModel

SAME_CP = 1e-3  # m: CPs of two sets closer than this are one point of the object (a corner both sets name)


@dataclass(frozen=True)
class CpSet:
    """A model the frame loop identifies: a CP set of an object, or the union of all the object's sets. Each
    point has its members, the (set id, CP number) pairs that name it (one, or several where sets share a CP)."""

    object: ObjectModel
    set_id: str  # "A"; a union joins its sets' ids: "A+B"
    members: tuple[tuple[tuple[str, int], ...], ...]  # per point
    points: np.ndarray  # (N, 3) object frame
    targets: np.ndarray  # (T, 3) object frame, the targets that link to this model's sets
    world_from_object: np.ndarray  # a-priori

    @property
    def key(self) -> str:
        return f"{self.object.id}/{self.set_id}"

    @property
    def is_union(self) -> bool:
        """Whether the model joins several sets (its points' members name more than one set id)."""
        return len({sid for point in self.members for sid, _ in point}) > 1

    def point_key(self, i: int) -> tuple:
        """Point i's identity across the object's sets and their union: the object and its position (to SAME_CP)."""
        return (self.object.id, *np.round(self.points[i] / SAME_CP).astype(int).tolist())

    def label(self, i: int) -> str:
        """Point i as frames.csv names it: its CP number in a set; set and number (the first naming it) in a union."""
        sid, n = self.members[i][0]
        return f"{sid}{n}" if self.is_union else str(n)


def cp_sets_of(objects: list[ObjectModel]) -> list[CpSet]:
    """Every CP set, and after an object's sets (when it has several) their union."""
    out = []
    for obj in objects:
        w = transform_matrix(obj.position, obj.orientation)
        own = []
        for sid, pts in obj.cp_sets.items():
            ids = sorted(pts)
            targets = np.array([t.position for t in obj.targets if t.cp_set == sid]).reshape(-1, 3)
            own.append(CpSet(obj, sid, tuple(((sid, n),) for n in ids), np.array([pts[n] for n in ids]), targets, w))
        out += own
        if len(own) > 1:
            out.append(_union(own))
    return out


def _union(sets: list[CpSet]) -> CpSet:
    points: list[np.ndarray] = []
    members: list[list[tuple[str, int]]] = []
    for s in sets:
        for p, m in zip(s.points, s.members):
            same = next((k for k, q in enumerate(points) if np.linalg.norm(q - p) < SAME_CP), None)
            if same is None:
                points.append(p)
                members.append(list(m))
            else:
                members[same] += m
    return CpSet(sets[0].object, "+".join(s.set_id for s in sets), tuple(tuple(m) for m in members), np.array(points),
                 np.vstack([s.targets for s in sets]), sets[0].world_from_object)
