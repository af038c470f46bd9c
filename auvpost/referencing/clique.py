"""Maximum cliques of a graph held as packed bit rows (n, ⌈n/64⌉) uint64, bit b of word w of row v the edge
v–(64 w + b): branch and bound with greedy colouring bounds computed on bit
sets (San Segundo's BBMC, after Tomita's MCQ), one sub-problem per vertex over its neighbours taken before it,
compiled with numba. Bit rows make a colour class one AND-NOT per word instead of a test per vertex pair."""

from __future__ import annotations

import numba
import numpy as np
from llvmlite import ir
from numba import types
from numba.extending import intrinsic


@intrinsic
def _popcount(typingctx, x):
    """Set bits of a uint64 (LLVM's ctpop: one instruction)."""
    def codegen(context, builder, signature, args):
        return builder.ctpop(args[0])
    return types.uint64(types.uint64), codegen


@intrinsic
def _lowest_bit(typingctx, x):
    """Index of the lowest set bit of a non-zero uint64 (LLVM's cttz)."""
    def codegen(context, builder, signature, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))
    return types.uint64(types.uint64), codegen


@numba.njit(cache=True)
def _count(row, lo, hi):
    c = np.uint64(0)
    for w in range(np.uint64(lo), np.uint64(hi)):
        c += _popcount(row[w])
    return np.int64(c)


@numba.njit(cache=True)
def _colour_sort(rows, cand, lo, hi, kmin, order, colours, at, scratch):
    """Greedy colouring of the bit set cand[lo:hi] in vertex order; writes the vertices of colour ≥ kmin and their
    colours (1-based) to order[at:], colours[at:] (those below kmin cannot reach the bound and are never branched
    on); returns how many were written. Stops as soon as no vertex left can reach colour kmin."""
    u = scratch[0]
    q = scratch[1]
    u[lo:hi] = cand[lo:hi]
    k = at
    colour = 0
    first = lo
    left = _count(u, lo, hi)
    while True:
        while first < hi and u[first] == 0:
            first += 1
        if first == hi or colour + left < kmin:  # even a colour each for the rest would not reach kmin
            return k - at
        colour += 1
        q[first:hi] = u[first:hi]
        w = first
        while True:
            while w < hi and q[w] == 0:
                w += 1
            if w == hi:
                break
            b = _lowest_bit(q[w])
            v = w * 64 + np.int64(b)
            bit = np.uint64(1) << b
            u[w] &= ~bit
            left -= 1
            row = rows[v]
            for x in range(np.uint64(w), np.uint64(hi)):  # unsigned: no wraparound test, so LLVM vectorises it
                q[x] &= ~row[x]
            q[w] &= ~bit
            if colour >= kmin:
                order[k] = v
                colours[k] = colour
                k += 1


@numba.njit(cache=True)
def _record(clique, s, best_size, found, n_found, max_found):
    if s > best_size[0]:
        best_size[0] = s
        n_found[0] = 0
    if s == best_size[0] and n_found[0] < max_found:
        found[n_found[0], :s] = clique[:s]
        n_found[0] += 1


@numba.njit(cache=True)
def _expand(rows, clique, hi, best_size, found, n_found, max_found, sets, order, colours, scratch, start, pos):
    """Grow clique[0] (one vertex) from the bit set sets[0] (within words [0, hi)). Depth first with an explicit
    stack of levels (each: its candidate set, its vertices in colour order and the next one to try) rather than
    recursion, which numba cannot cache on disk. A branch is cut when its size plus the candidate's colour cannot
    reach the best size (cliques as large as the best are all kept)."""
    n = _colour_sort(rows, sets[0], 0, hi, best_size[0] - 1, order, colours, 0, scratch)
    top = 0
    start[0], pos[0] = 0, n - 1
    used = n
    while top >= 0:
        idx = pos[top]
        s = top + 1  # clique[:s] is the clique of this level
        if idx < 0 or s + colours[start[top] + idx] < best_size[0]:
            used = start[top]
            top -= 1
            continue
        pos[top] = idx - 1
        v = order[start[top] + idx]
        clique[s] = v
        cur = sets[top]
        nxt = sets[top + 1]
        row = rows[v]
        any_left = np.uint64(0)
        for w in range(np.uint64(hi)):
            x = cur[w] & row[w]
            nxt[w] = x
            any_left |= x
        empty = any_left == 0
        cur[v >> 6] &= ~(np.uint64(1) << np.uint64(v & 63))
        if empty:
            if s + 1 >= best_size[0]:
                _record(clique, s + 1, best_size, found, n_found, max_found)
            continue
        m = _colour_sort(rows, nxt, 0, hi, best_size[0] - s - 1, order, colours, used, scratch)
        top += 1
        start[top], pos[top] = used, m - 1
        used += m


@numba.njit(cache=True)
def _by_degree(rows, n):
    """The graph renumbered by falling degree (rank 0: the highest), rank → original vertex, and the degrees."""
    words = rows.shape[1]
    degree = np.zeros(n, np.int64)
    for v in range(n):
        degree[v] = _count(rows[v], 0, words)
    order = np.argsort(-degree, kind="mergesort")
    rank = np.empty(n, np.int64)
    for r in range(n):
        rank[order[r]] = r
    ranked = np.zeros_like(rows)
    for r in range(n):
        row = rows[order[r]]
        for w in range(words):
            x = row[w]
            while x != 0:
                b = _lowest_bit(x)
                x &= x - np.uint64(1)
                u = rank[w * 64 + np.int64(b)]
                ranked[r, u >> 6] |= np.uint64(1) << np.uint64(u & 63)
    return ranked, order, degree[order]


@numba.njit(cache=True)
def _max_cliques(rows, n, min_size, max_found):
    """Vertices are taken by falling degree, each with its neighbours taken before it: renumbered so, those are a
    prefix of the bit row, and every set of its sub-problem lies in the row's first words."""
    ranked, order_v, degree = _by_degree(rows, n)
    max_degree = max(1, degree[0]) if n else 1
    best_size = np.array([min_size - 1], np.int64)
    found = np.zeros((max_found, max_degree + 2), np.int64)
    n_found = np.zeros(1, np.int64)
    clique = np.zeros(max_degree + 2, np.int64)
    sets = np.zeros((max_degree + 2, rows.shape[1]), np.uint64)
    # a vertex appears at most once per level and the levels are nested subsets: (depth · degree) bounds the stack
    order = np.empty((max_degree + 2) * (max_degree + 1), np.int64)
    colours = np.empty_like(order)
    scratch = np.zeros((2, rows.shape[1]), np.uint64)
    start = np.empty(max_degree + 3, np.int64)  # per level: where its vertices begin in order / colours
    pos = np.empty(max_degree + 3, np.int64)  # per level: the next of its vertices to try (from the last)
    for r in range(n):
        if degree[r] + 1 < best_size[0]:
            break  # degrees only fall from here
        hi = (r >> 6) + 1
        cand = sets[0]
        cand[:hi] = ranked[r, :hi]
        cand[hi - 1] &= (np.uint64(1) << np.uint64(r & 63)) - np.uint64(1)  # the vertices before r only
        m = _count(cand, 0, hi)
        clique[0] = r
        if m == 0:
            if 1 >= best_size[0]:
                _record(clique, 1, best_size, found, n_found, max_found)
        elif m + 1 >= best_size[0]:
            _expand(ranked, clique, hi, best_size, found, n_found, max_found, sets, order, colours, scratch, start, pos)
    out = found[: n_found[0]].copy()
    for f in range(n_found[0]):
        for c in range(best_size[0]):
            out[f, c] = order_v[found[f, c]]
    return out, best_size[0]


def maximum_cliques(rows: np.ndarray, *, min_size: int = 1, max_found: int = 16) -> list[np.ndarray]:
    """All maximum cliques (sorted vertex index arrays) of the symmetric graph in bit rows (the module's layout), up to
    max_found; an empty list when none reaches min_size."""
    rows = np.ascontiguousarray(rows, np.uint64)
    if rows.shape[0] == 0:
        return []
    found, size = _max_cliques(rows, rows.shape[0], min_size, max_found)
    if size < min_size:
        return []
    unique = {tuple(np.sort(row[:size])) for row in found}
    return [np.array(c) for c in sorted(unique)]
