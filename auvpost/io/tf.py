"""The TF tree from /tf and /tf_static: mounting transforms of the sensors on the vehicle."""

from __future__ import annotations

from collections import defaultdict

import numpy as np

from auvpost.geometry import transform_matrix
from auvpost.io.errors import IngestError
from auvpost.io.records import Transform


class TfTree:
    """Transforms child → parent; static ones hold always, dynamic ones hold from their stamp on."""

    def __init__(self) -> None:
        self._edges: dict[str, list[Transform]] = defaultdict(list)

    def add(self, tf: Transform) -> None:
        edges = self._edges[tf.child.lstrip("/")]
        if tf.static:
            edges[:] = [e for e in edges if not e.static]
        edges.append(tf)

    def transforms(self) -> list[Transform]:
        return [e for edges in self._edges.values() for e in edges]

    def _edge(self, child: str, t: float) -> Transform | None:
        edges = self._edges.get(child)
        if not edges:
            return None
        usable = [e for e in edges if e.static or e.t <= t] or edges
        return max(usable, key=lambda e: e.t)

    def _to_root(self, frame: str, t: float) -> tuple[str, np.ndarray]:
        """The root of the frame's tree and T_root←frame."""
        acc = np.eye(4)
        seen = {frame}
        while (edge := self._edge(frame, t)) is not None:
            acc = transform_matrix(edge.translation, edge.rotation) @ acc
            frame = edge.parent.lstrip("/")
            if frame in seen:
                raise IngestError(f"the TF tree has a loop through frame '{frame}'", hint="check /tf and /tf_static")
            seen.add(frame)
        return frame, acc

    def place(self, frame: str, t: float = float("inf")) -> tuple[str, np.ndarray]:
        """(root frame, T_root←frame): where the tree puts a frame, e.g. a fixed sonar head in the world frame."""
        return self._to_root(frame.lstrip("/"), t)

    def lookup(self, target: str, source: str, t: float = float("inf")) -> np.ndarray:
        """4 × 4 transform taking points in ``source`` into ``target`` at time t."""
        target_root, root_from_target = self._to_root(target.lstrip("/"), t)
        source_root, root_from_source = self._to_root(source.lstrip("/"), t)
        if target_root != source_root:
            raise IngestError(
                f"no TF path from frame '{source}' to '{target}'",
                hint="log the mounting transform on /tf_static",
            )
        return np.linalg.inv(root_from_target) @ root_from_source
