"""Dubins paths: the shortest forward path between two headed poses with a minimum turn radius (Dubins 1957;
Shkel & Lumelsky 2001 for the closed forms). Every planner joins its poses with them, so every plan respects the
vehicle's turn radius by construction."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

TWO_PI = 2 * np.pi
EPS = 1e-9  # words on the edge of feasibility (a zero-length middle segment) are kept


def _mod(a: float) -> float:
    return a % TWO_PI


def _words(alpha: float, beta: float, d: float) -> list[tuple[str, float, float, float]]:
    """Candidate (word, t, p, q) in units of the radius; infeasible words are left out."""
    sa, ca, sb, cb = np.sin(alpha), np.cos(alpha), np.sin(beta), np.cos(beta)
    cab = np.cos(alpha - beta)
    out = []
    p2 = 2 + d * d - 2 * cab + 2 * d * (sa - sb)
    if p2 >= -EPS:
        tmp = np.arctan2(cb - ca, d + sa - sb)
        out.append(("LSL", _mod(-alpha + tmp), np.sqrt(max(p2, 0.0)), _mod(beta - tmp)))
    p2 = 2 + d * d - 2 * cab + 2 * d * (sb - sa)
    if p2 >= -EPS:
        tmp = np.arctan2(ca - cb, d - sa + sb)
        out.append(("RSR", _mod(alpha - tmp), np.sqrt(max(p2, 0.0)), _mod(-beta + tmp)))
    p2 = -2 + d * d + 2 * cab + 2 * d * (sa + sb)
    if p2 >= -EPS:
        p = np.sqrt(max(p2, 0.0))
        tmp = np.arctan2(-ca - cb, d + sa + sb) - np.arctan2(-2.0, p)
        out.append(("LSR", _mod(-alpha + tmp), p, _mod(-beta + tmp)))
    p2 = d * d - 2 + 2 * cab - 2 * d * (sa + sb)
    if p2 >= -EPS:
        p = np.sqrt(max(p2, 0.0))
        tmp = np.arctan2(ca + cb, d - sa - sb) - np.arctan2(2.0, p)
        out.append(("RSL", _mod(alpha - tmp), p, _mod(beta - tmp)))
    c = (6 - d * d + 2 * cab + 2 * d * (sa - sb)) / 8
    if abs(c) <= 1 + EPS:
        p = _mod(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        t = _mod(alpha - np.arctan2(ca - cb, d - sa + sb) + p / 2)
        out.append(("RLR", t, p, _mod(alpha - beta - t + p)))
    c = (6 - d * d + 2 * cab + 2 * d * (sb - sa)) / 8
    if abs(c) <= 1 + EPS:
        p = _mod(TWO_PI - np.arccos(np.clip(c, -1.0, 1.0)))
        t = _mod(-alpha + np.arctan2(-ca + cb, d + sa - sb) + p / 2)
        out.append(("LRL", t, p, _mod(beta - alpha - t + p)))
    return out


def _advance(x: float, y: float, h: float, kind: str, s: np.ndarray, radius: float) -> tuple[np.ndarray, ...]:
    """Poses after arc length s (array) along one segment from (x, y, heading h)."""
    if kind == "S":
        return x + s * np.cos(h), y + s * np.sin(h), np.full_like(s, h)
    sign = 1.0 if kind == "L" else -1.0
    hn = h + sign * s / radius
    return (x + sign * radius * (np.sin(hn) - np.sin(h)), y - sign * radius * (np.cos(hn) - np.cos(h)), hn)


@dataclass(frozen=True)
class DubinsPath:
    start: tuple[float, float, float]  # x, y, heading (rad, from +x towards +y)
    word: str  # e.g. "LSR"
    lengths: tuple[float, float, float]  # m per segment
    radius: float

    @property
    def length(self) -> float:
        return float(sum(self.lengths))

    def sample(self, spacing: float) -> np.ndarray:
        """(N, 3) x, y, heading every ≤ spacing metres along the path, both ends included."""
        x, y, h = self.start
        pieces = [np.array([[x, y, h]])]
        for kind, seg in zip(self.word, self.lengths):
            if seg <= 1e-12:
                continue
            s = np.linspace(0, seg, max(2, int(np.ceil(seg / spacing)) + 1))[1:]
            px, py, ph = _advance(x, y, h, kind, s, self.radius)
            pieces.append(np.stack([px, py, ph], axis=1))
            x, y, h = float(px[-1]), float(py[-1]), float(ph[-1])
        return np.concatenate(pieces)

    def end(self) -> np.ndarray:
        x, y, h = self.start
        for kind, seg in zip(self.word, self.lengths):
            px, py, ph = _advance(x, y, h, kind, np.array([seg]), self.radius)
            x, y, h = float(px[0]), float(py[0]), float(ph[0])
        return np.array([x, y, h])


def shortest(q0: tuple[float, float, float], q1: tuple[float, float, float], radius: float) -> DubinsPath:
    """The shortest Dubins path from pose q0 to pose q1; a radius of 0 (a hovering vehicle) gives turn–straight–turn
    on the spot."""
    x0, y0, h0 = (float(v) for v in q0)
    x1, y1, h1 = (float(v) for v in q1)
    dx, dy = x1 - x0, y1 - y0
    if radius <= 0:
        phi = np.arctan2(dy, dx) if np.hypot(dx, dy) > 1e-12 else h0
        return DubinsPath((x0, y0, phi), "LSL", (0.0, float(np.hypot(dx, dy)), 0.0), 1.0)
    dist = np.hypot(dx, dy) / radius
    phi = np.arctan2(dy, dx)
    alpha, beta = _mod(h0 - phi), _mod(h1 - phi)
    best = None
    for word, t, p, q in _words(alpha, beta, dist):
        path = DubinsPath((x0, y0, h0), word, (t * radius, p * radius, q * radius), radius)
        end = path.end()
        # the closed forms are checked by integration: a word is only taken if it really ends at q1
        if np.hypot(end[0] - x1, end[1] - y1) > 1e-6 * max(1.0, radius) or abs(np.angle(np.exp(1j * (end[2] - h1)))) > 1e-6:
            continue
        if best is None or path.length < best.length:
            best = path
    if best is None:  # pragma: no cover - the four CSC words cover every pair of poses
        raise ArithmeticError("no Dubins path found")
    return best


def sample_3d(path: DubinsPath, z0: float, z1: float, spacing: float) -> np.ndarray:
    """(N, 4) x, y, z, heading along path, depth changed linearly with the distance travelled."""
    pts = path.sample(spacing)
    s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(pts[:, 0]), np.diff(pts[:, 1])))])
    u = s / s[-1] if s[-1] > 0 else np.zeros_like(s)
    return np.column_stack([pts[:, 0], pts[:, 1], z0 + u * (z1 - z0), pts[:, 2]])


def route(poses: list[tuple[float, float, float, float]], radius: float, spacing: float) -> np.ndarray:
    """(N, 3) x, y, z of the Dubins paths joining the headed poses (x, y, z, heading) in order."""
    out: list[np.ndarray] = []
    for a, b in zip(poses[:-1], poses[1:]):
        seg = sample_3d(shortest((a[0], a[1], a[3]), (b[0], b[1], b[3]), radius), a[2], b[2], spacing)[:, :3]
        out.append(seg if not out else seg[1:])
    return np.concatenate(out) if out else np.asarray([p[:3] for p in poses], float)
