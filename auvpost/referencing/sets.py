"""The CP sets of the object database as the frame loop uses them: points, numbers, targets, a-priori pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.objects import ObjectModel

@dataclass(frozen=True)
class CpSet:
    """One CP set of an object with what the frame loop needs: the points, ids and the set's targets."""

    object: ObjectModel
    set_id: str
    ids: np.ndarray  # CP numbers
    points: np.ndarray  # (N, 3) object frame
    targets: np.ndarray  # (T, 3) object frame, the targets that link to this set
    world_from_object: np.ndarray  # a-priori

    @property
    def key(self) -> str:
        return f"{self.object.id}/{self.set_id}"


def cp_sets_of(objects: list[ObjectModel]) -> list[CpSet]:
    out = []
    for obj in objects:
        w = transform_matrix(obj.position, obj.orientation)
        for sid, pts in obj.cp_sets.items():
            ids = np.array(sorted(pts))
            targets = np.array([t.position for t in obj.targets if t.cp_set == sid]).reshape(-1, 3)
            out.append(CpSet(obj, sid, ids, np.array([pts[i] for i in ids]), targets, w))
    return out
