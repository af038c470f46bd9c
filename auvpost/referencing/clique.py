"""Maximum cliques of a dense boolean graph: branch and bound with greedy colouring bounds (Tomita's MCQ),
one sub-problem per vertex over its later neighbours, compiled with numba."""

from __future__ import annotations

import numba
import numpy as np


@numba.njit(cache=True)
def _colour_sort(adj, cand, n):
    """Greedy colouring of cand[:n]: returns the vertices ordered by colour and each one's colour (1-based)."""
    order = np.empty(n, np.int64)
    colours = np.empty(n, np.int64)
    uncoloured = cand[:n].copy()
    left = n
    k = 0
    colour = 0
    while left > 0:
        colour += 1
        cls = np.empty(left, np.int64)
        ncls = 0
        rest = np.empty(left, np.int64)
        nrest = 0
        for a in range(left):
            v = uncoloured[a]
            ok = True
            for b in range(ncls):
                if adj[v, cls[b]]:
                    ok = False
                    break
            if ok:
                cls[ncls] = v
                ncls += 1
            else:
                rest[nrest] = v
                nrest += 1
        for b in range(ncls):
            order[k] = cls[b]
            colours[k] = colour
            k += 1
        uncoloured[:nrest] = rest[:nrest]
        left = nrest
    return order, colours


@numba.njit(cache=True)
def _push(buf_order, buf_colours, used, order, colours, n):
    """Append a level's ordered candidates and colours to the stack buffers (grown as needed); returns them."""
    if used + n > len(buf_order):
        grown = max(2 * len(buf_order), used + n)
        o, c = np.empty(grown, np.int64), np.empty(grown, np.int64)
        o[:used], c[:used] = buf_order[:used], buf_colours[:used]
        buf_order, buf_colours = o, c
    buf_order[used:used + n] = order[:n]
    buf_colours[used:used + n] = colours[:n]
    return buf_order, buf_colours


@numba.njit(cache=True)
def _expand(adj, clique, size0, cand, n0, best, best_size, found, n_found, max_found, equal):
    """Grow `clique[:size0]` from `cand[:n0]`; records cliques larger than best_size (or equal, with `equal`).
    Depth-first with an explicit stack of levels (each: its candidates in colour order, and the next one to try)
    rather than recursion, which numba cannot cache on disk."""
    nv = adj.shape[0]
    start = np.empty(nv + 2, np.int64)  # per level: offset of its candidates in the buffers
    pos = np.empty(nv + 2, np.int64)  # per level: the index of the next candidate to try (from the last)
    order, colours = _colour_sort(adj, cand, n0)
    buf_order, buf_colours = _push(np.empty(4 * n0 + 16, np.int64), np.empty(4 * n0 + 16, np.int64), 0, order, colours, n0)
    top, used = 0, n0
    start[0], pos[0] = 0, n0 - 1
    while top >= 0:
        idx = pos[top]
        size = size0 + top
        if idx < 0 or size + buf_colours[start[top] + idx] < best_size[0] or (
                size + buf_colours[start[top] + idx] == best_size[0] and not equal):
            used = start[top]  # this level is done (or bounded): back to the one above
            top -= 1
            continue
        pos[top] = idx - 1
        v = buf_order[start[top] + idx]
        clique[size] = v
        new = np.empty(idx, np.int64)
        m = 0
        for a in range(idx):
            u = buf_order[start[top] + a]
            if adj[v, u]:
                new[m] = u
                m += 1
        if m == 0:
            s = size + 1
            if s > best_size[0]:
                best_size[0] = s
                best[:s] = clique[:s]
                n_found[0] = 0
            if s == best_size[0] and equal and n_found[0] < max_found:
                found[n_found[0], :s] = clique[:s]
                n_found[0] += 1
        else:
            order, colours = _colour_sort(adj, new, m)
            buf_order, buf_colours = _push(buf_order, buf_colours, used, order, colours, m)
            top += 1
            start[top], pos[top] = used, m - 1
            used += m


@numba.njit(cache=True)
def _max_cliques(adj, min_size, max_found, equal):
    nv = adj.shape[0]
    degree = np.zeros(nv, np.int64)
    for v in range(nv):
        for u in range(nv):
            if adj[v, u]:
                degree[v] += 1
    order = np.argsort(degree)  # low degree first: each vertex's later neighbours form a small sub-problem
    rank = np.empty(nv, np.int64)
    for k in range(nv):
        rank[order[k]] = k
    best = np.zeros(nv + 1, np.int64)
    best_size = np.array([min_size - 1], np.int64)
    found = np.zeros((max_found, nv + 1), np.int64)
    n_found = np.zeros(1, np.int64)
    clique = np.zeros(nv + 1, np.int64)
    for k in range(nv - 1, -1, -1):
        v = order[k]
        if degree[v] + 1 < best_size[0]:
            continue
        cand = np.empty(degree[v], np.int64)
        m = 0
        for u in range(nv):
            if adj[v, u] and rank[u] > k:
                cand[m] = u
                m += 1
        if m + 1 < best_size[0] or (m + 1 == best_size[0] and not equal):
            continue
        clique[0] = v
        if m == 0:
            if 1 > best_size[0]:
                best_size[0] = 1
                best[0] = v
            if equal and best_size[0] == 1 and n_found[0] < max_found:
                found[n_found[0], 0] = v
                n_found[0] += 1
            continue
        _expand(adj, clique, 1, cand, m, best, best_size, found, n_found, max_found, equal)
    return best[: best_size[0]], found[: n_found[0]], best_size[0]


def maximum_cliques(adj: np.ndarray, *, min_size: int = 1, max_found: int = 16) -> list[np.ndarray]:
    """All maximum cliques (vertex index arrays) of the symmetric boolean adjacency matrix, up to max_found;
    an empty list when none reaches min_size."""
    adj = np.ascontiguousarray(adj, np.bool_)
    if adj.shape[0] == 0:
        return []
    # one pass that keeps every clique of the largest size found so far (a larger one starts the list again)
    best, found, size = _max_cliques(adj, min_size, max_found, True)
    if size < min_size or len(best) == 0:
        return []
    cliques = [np.sort(row[:size]) for row in found] or [np.sort(best)]
    unique = {tuple(c) for c in cliques}
    return [np.array(c) for c in sorted(unique)]
