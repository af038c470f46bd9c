"""A sparse, chunked log-odds voxel map with exact 3D ray traversal (Amanatides–Woo), compiled with numba.

Space is cut into blocks of 16³ voxels on the global grid floor(p / resolution) (the grid OctoMap uses).
Blocks live in a pool indexed by an open-addressing hash table, so memory follows the observed volume; voxel
coordinates are packed in 21-bit fields, so the map reaches ±REACH voxels from the frame's origin (±104 km at 0.1 m).
Each voxel is one 32-bit word: its log-odds in fixed point (int16, steps of 1/2048 — finer than any sensor model
needs, inside the clamping bounds) and the 16-bit id of the last scan that updated it (0 = never observed). Updates
follow OctoMap's insertPointCloud: per scan, every voxel holding a return is updated once as a hit, and every other
voxel any beam of the scan crossed is updated once as a miss. Re-running a partly applied scan changes nothing, which
lets the kernel stop when the pool is full and resume after it has grown.
"""

from __future__ import annotations

import mmap
from dataclasses import dataclass

import numba
import numpy as np
from llvmlite import ir
from numba.core import cgutils
from numba.extending import intrinsic

from auvpost.io.exports import octomap_leaf_code, octomap_state
from auvpost.mapping.errors import MappingError

BLOCK_BITS = 4
BLOCK = 1 << BLOCK_BITS  # voxels per block edge
BLOCK_VOXELS = BLOCK ** 3
_OFF = 1 << 20  # voxel coordinates are packed as 21-bit unsigned fields


def logodds(p: float) -> float:
    return float(np.log(p / (1.0 - p)))


@dataclass(frozen=True)
class SensorModel:
    """Log-odds increments and clamping bounds of the Bayesian update."""

    hit: float
    miss: float
    lo: float
    hi: float

    @classmethod
    def from_probabilities(cls, p_hit: float, p_miss: float, clamp_min: float, clamp_max: float) -> SensorModel:
        return cls(logodds(p_hit), logodds(p_miss), logodds(clamp_min), logodds(clamp_max))


# A voxel is named by one int64: its coordinates + _OFF packed as 21-bit fields, x in bits 42–62, y in 21–41, z in
# 0–20. A step of the traversal is one addition (±2⁴², ±2²¹, ±1), and a voxel's block is its key with the low 4 bits
# of each field cleared: the key of the block's first voxel, which is what the hash table holds.
_FIELD = (1 << 21) - 1
_IN_BLOCK = (BLOCK - 1) * ((1 << 42) | (1 << 21) | 1)  # the in-block bits of each field
RECENT = 1024  # blocks the kernel remembers (see _recent_slot)
REACH = _OFF - BLOCK  # voxels from the origin the map can hold, either way along each axis


@numba.njit(cache=True, inline="always")
def _voxel_key(vx: int, vy: int, vz: int) -> int:
    return ((vx + _OFF) << 42) | ((vy + _OFF) << 21) | (vz + _OFF)


@numba.njit(cache=True, inline="always")
def _local(key: int) -> int:
    """Index of the voxel inside its block: [x, y, z] order, (x·BLOCK + y)·BLOCK + z."""
    m, b = BLOCK - 1, BLOCK_BITS
    return ((key >> (42 - 2 * b)) & (m << (2 * b))) | ((key >> (21 - b)) & (m << b)) | (key & m)


@numba.njit(cache=True, inline="always")
def _slot(key: int, mask: int) -> int:
    # fold the x field (bits 42–62) down before the multiplicative hash, and take the product's middle bits,
    # which depend on every field: slots from the low bits alone ignore x and make probe chains ~15 long
    return (((key ^ (key >> 31)) * 0x9E3779B97F4A7C15) >> 32) & mask


@numba.njit(cache=True, inline="always")
def _find(keys: np.ndarray, vals: np.ndarray, key: int) -> int:
    mask = keys.shape[0] - 1
    s = _slot(key, mask)
    while True:
        k = keys[s]
        if k == key:
            return vals[s]
        if k == -1:
            return -1
        s = (s + 1) & mask


@numba.njit(cache=True)
def _insert(keys: np.ndarray, vals: np.ndarray, key: int, val: int) -> None:
    mask = keys.shape[0] - 1
    s = _slot(key, mask)
    while keys[s] != -1:
        s = (s + 1) & mask
    keys[s] = key
    vals[s] = val


@numba.njit(cache=True, inline="always")
def _recent_slot(block: int) -> int:
    """Slot of a block in the kernel's direct-mapped table of recent blocks: low bits of its coordinates, xor'ed."""
    b = BLOCK_BITS  # z block coordinate in bits 0…, y's from bit 3, x's from bit 6
    return ((block >> b) ^ (block >> (21 + b - 3)) ^ (block >> (42 + b - 6))) & (RECENT - 1)


@numba.njit(cache=True)
def _remember(block: int, slot: int, recent_key, recent_base, keys, vals, block_keys, state) -> bool:
    """Put a block (from the hash table, allocated if new) into the recent table; False when the pool is full.
    (A call: it is the rare path, and inlined into the kernel's loops it costs more than the call.)"""
    b = _find(keys, vals, block)
    if b < 0:
        b = _allocate(block, keys, vals, block_keys, state)
        if b < 0:
            return False
    recent_key[slot], recent_base[slot] = block, b * BLOCK_VOXELS
    return True


@numba.njit(cache=True)
def _allocate(block: int, keys, vals, block_keys, state) -> int:
    """Pool index of a new block; −1 when the pool or table is full."""
    n = state[0]
    if n >= block_keys.shape[0] or 2 * (n + 1) > keys.shape[0]:
        return -1
    _insert(keys, vals, block, n)
    block_keys[n, 0] = (((block >> 42) & _FIELD) - _OFF) >> BLOCK_BITS
    block_keys[n, 1] = (((block >> 21) & _FIELD) - _OFF) >> BLOCK_BITS
    block_keys[n, 2] = ((block & _FIELD) - _OFF) >> BLOCK_BITS
    state[0] = n + 1
    return n


# Voxels are stored in [x, y, z] order inside a block (see _local), so a block's words reshape straight to
# (BLOCK, BLOCK, BLOCK).
_LOCAL_XYZ = np.stack(np.unravel_index(np.arange(BLOCK_VOXELS), (BLOCK,) * 3), axis=1).astype(np.int64)  # index → x, y, z


LO_SCALE = 2048.0  # fixed-point steps per unit of log-odds


def _fixed_floor(threshold: float) -> int:
    """The largest fixed-point log-odds not above threshold: q / LO_SCALE > threshold ⇔ q > this."""
    return int(np.floor(threshold * LO_SCALE))
SCAN_IDS = 65535  # scan ids run 1 … SCAN_IDS, then every stamp is aged to 1 and ids restart at 2


@numba.njit(cache=True, inline="always")
def _q(word) -> int:
    """The signed fixed-point log-odds of a cell word."""
    q = np.int64(word & 0xFFFF)
    return q - 65536 if q >= 32768 else q


@intrinsic
def _prefetch(typingctx, array, index):
    """Ask the CPU to bring array[index] into its caches for writing (LLVM's prefetch); no effect on results."""
    def codegen(context, builder, signature, args):
        arraytype = signature.args[0]
        ary = context.make_array(arraytype)(context, builder, args[0])
        ptr = cgutils.get_item_pointer(context, builder, arraytype, ary, [args[1]], wraparound=False)
        i8p, i32 = ir.IntType(8).as_pointer(), ir.IntType(32)
        fn = cgutils.get_or_insert_function(builder.module, ir.FunctionType(ir.VoidType(), [i8p, i32, i32, i32]),
                                            "llvm.prefetch.p0i8")
        builder.call(fn, [builder.bitcast(ptr, i8p), i32(1), i32(3), i32(1)])  # write, keep in all levels, data
        return context.get_dummy_value()
    return numba.types.void(array, index), codegen


@numba.njit(cache=True, inline="always")
def _update(flat, i: int, scan: int, dq: int, qlo: int, qhi: int) -> None:
    """Add dq to cell i (of the flattened pool) unless this scan already updated it; clamp to [qlo, qhi]."""
    # branch-free: a voxel already updated in this scan gets +0 (a data-dependent branch here costs 3×)
    w = flat[i]
    fresh = (w >> 16) != scan
    q = _q(w) + (dq if fresh else 0)
    q = min(max(q, qlo), qhi)
    flat[i] = np.uint32((scan << 16) | (q & 0xFFFF))


@numba.njit(cache=True, inline="always")
def _axis_start(o: float, e: float):
    """Amanatides–Woo start along one axis (voxel units): first voxel, step sign, parameter of the first boundary
    crossing and spacing of crossings (in units of the segment), and the voxels crossed along it."""
    d = e - o
    first = int(np.floor(o))
    if d == 0:
        return first, 1, 1e30, 1e30, 0
    t_delta = abs(1.0 / d)
    t_max = ((first + 1 - o) if d > 0 else (o - first)) * t_delta
    return first, (1 if d > 0 else -1), t_max, t_delta, abs(int(np.floor(e)) - first)


@numba.njit(cache=True, inline="always")
def _start_beams(origins, ends, hits, r0: int, n: int, inv_res: float, voxel, gx, gy, gz, tx, ty, tz, dx, dy, dz,
                 left) -> None:
    """Traversal state of the scan's beams r0 … r0 + n − 1: voxel key and its step along each axis, next boundary
    crossings and their spacing; and the number of voxels each clears."""
    for j in range(n):
        r = r0 + j
        vx, sx, tx[j], dx[j], cx = _axis_start(origins[r, 0] * inv_res, ends[r, 0] * inv_res)
        vy, sy, ty[j], dy[j], cy = _axis_start(origins[r, 1] * inv_res, ends[r, 1] * inv_res)
        vz, sz, tz[j], dz[j], cz = _axis_start(origins[r, 2] * inv_res, ends[r, 2] * inv_res)
        voxel[j] = _voxel_key(vx, vy, vz)
        gx[j], gy[j], gz[j] = sx << 42, sy << 21, sz
        # the voxels from the origin's up to the one before the end's; a clearing beam (no return) clears its end too
        left[j] = cx + cy + cz + (0 if hits[r] else 1)


@numba.njit(cache=True, inline="always")
def _advance(a: int, b: int, k: int, left, voxel, gx, gy, gz, tx, ty, tz, dx, dy, dz) -> None:
    """Round k: move beams a … b − 1 that have voxels left to clear one voxel along the axis whose boundary comes
    first; the others stay on their last cleared voxel. Branch-free, so it vectorizes."""
    for j in range(np.uint64(a), np.uint64(b)):  # unsigned: no negative-index wraparound to keep LLVM from vectorizing
        go = k < left[j]
        x_first = (tx[j] < ty[j]) & (tx[j] < tz[j])
        y_first = ~x_first & (ty[j] < tz[j])
        on_x, on_y, on_z = go & x_first, go & y_first, go & ~(x_first | y_first)
        tx[j] = tx[j] + dx[j] if on_x else tx[j]
        ty[j] = ty[j] + dy[j] if on_y else ty[j]
        tz[j] = tz[j] + dz[j] if on_z else tz[j]
        voxel[j] = voxel[j] + (gx[j] if on_x else 0) + (gy[j] if on_y else 0) + (gz[j] if on_z else 0)  # (vectorizes)


@numba.njit(cache=True, nogil=True)
def _integrate(origins, ends, hits, scan_starts, first_scan, scan_id0, inv_res, l_hit, l_miss, lo, hi,
               keys, vals, block_keys, cells, state) -> int:
    """Apply scans first_scan.. (rays scan_starts[s]:scan_starts[s+1]); returns the scan it stopped at.

    A scan's beams advance together, one voxel per round. A beam in the same voxel as its neighbour in the same
    round skips it: the neighbour updates it (in a fan, two thirds of the traversed voxels are shared so, near
    the sonar). Blocks are found through a small direct-mapped table of recent ones (the fan is in a few blocks at
    a time) before the hash table."""
    flat = cells.reshape(-1)
    n_scans = scan_starts.shape[0] - 1
    w = 1
    for s in range(first_scan, n_scans):
        w = max(w, scan_starts[s + 1] - scan_starts[s])
    # per-beam traversal state of one scan, one array per quantity (so the rounds vectorize)
    voxel, gx, gy, gz = np.empty(w, np.int64), np.empty(w, np.int64), np.empty(w, np.int64), np.empty(w, np.int64)
    tx, ty, tz, dx, dy, dz = np.empty(w), np.empty(w), np.empty(w), np.empty(w), np.empty(w), np.empty(w)
    left, todo, found = np.empty(w, np.int64), np.empty(w, np.uint64), np.empty(w, np.uint64)
    recent_key, recent_base = np.full(RECENT, -1, np.int64), np.empty(RECENT, np.int64)
    for s in range(first_scan, n_scans):
        scan = scan_id0 + s
        r0, r1 = scan_starts[s], scan_starts[s + 1]
        # hits first, so a voxel holding a return in this scan is never also cleared by it
        for r in range(r0, r1):
            if not hits[r]:
                continue
            key = _voxel_key(int(np.floor(ends[r, 0] * inv_res)), int(np.floor(ends[r, 1] * inv_res)),
                             int(np.floor(ends[r, 2] * inv_res)))
            block = key & ~_IN_BLOCK
            slot = _recent_slot(block)
            if recent_key[slot] != block and not _remember(block, slot, recent_key, recent_base, keys, vals, block_keys,
                                                           state):
                return s
            _update(flat, recent_base[slot] + _local(key), scan, l_hit, lo, hi)
        n = r1 - r0
        _start_beams(origins, ends, hits, r0, n, inv_res, voxel, gx, gy, gz, tx, ty, tz, dx, dy, dz, left)
        # a fan's beams are longest at its edges: each side of the shortest beam is swept on its own, so that the
        # range of beams still going shrinks from one end
        mid = np.argmin(left[:n]) + 1 if n > 0 else 0
        pending = np.uint64(0)
        for a, b in ((0, mid), (mid, n)):
            lo_j, hi_j = a, b
            k = 0
            while True:
                while lo_j < hi_j and left[lo_j] <= k:  # a beam is done for good once k reaches its count
                    lo_j += 1
                while hi_j > lo_j and left[hi_j - 1] <= k:
                    hi_j -= 1
                if lo_j == hi_j:
                    break
                if k > 0:
                    _advance(lo_j, hi_j, k, left, voxel, gx, gy, gz, tx, ty, tz, dx, dy, dz)
                # the beams that update their voxel this round: those not where their neighbour is
                todo[0] = lo_j  # the first beam of the range has no neighbour in it
                c = np.uint64(1)
                before = voxel[lo_j]
                for j in range(np.uint64(lo_j + 1), np.uint64(hi_j)):
                    # A beam that is done stays on its last cleared voxel (or, with none, on its return's): one this
                    # scan has updated, so a beam there skips it rightly, and the done beam's own write adds 0.
                    here = voxel[j]
                    todo[c] = j
                    c += np.uint64(here != before)
                    before = here
                for i in range(c):
                    # the block from the small table of blocks the fan is in; the hash table only when it is new there
                    key = voxel[todo[i]]
                    block = key & ~_IN_BLOCK
                    slot = _recent_slot(block)
                    if recent_key[slot] != block and not _remember(block, slot, recent_key, recent_base, keys, vals,
                                                                   block_keys, state):
                        return s
                    cell = recent_base[slot] + _local(key)
                    _prefetch(flat, cell)
                    todo[i] = cell
                # the cells are written one round after they were found and prefetched, so that their cache misses
                # overlap with a round of work instead of stalling it
                for i in range(pending):
                    _update(flat, found[i], scan, l_miss, lo, hi)
                todo, found, pending = found, todo, c
                k += 1
        for i in range(pending):
            _update(flat, found[i], scan, l_miss, lo, hi)
    return n_scans


@numba.njit(cache=True)
def _rehash(block_keys, n, capacity):
    keys = np.full(capacity, -1, np.int64)
    vals = np.empty(capacity, np.int64)
    for i in range(n):
        _insert(keys, vals, _voxel_key(block_keys[i, 0] << BLOCK_BITS, block_keys[i, 1] << BLOCK_BITS,
                                       block_keys[i, 2] << BLOCK_BITS), i)
    return keys, vals


def traverse(origin: np.ndarray, end: np.ndarray, resolution: float) -> np.ndarray:
    """The voxels (K, 3) a segment crosses, as the map's traversal marks them (one ray, one scan)."""
    vm = VoxelMap(resolution, SensorModel(0.0, -1.0, -10.0, 10.0), initial_blocks=8)
    vm.integrate(np.asarray(origin, float)[None], np.asarray(end, float)[None], np.array([False]), np.array([0, 1]))
    ijk, _ = vm.known_voxels()
    return ijk


def _reserve_cells(blocks: int) -> np.ndarray:
    """Zeroed (blocks, 4096) uint32 pool in an anonymous mapping that takes memory only where touched.

    The pool is reserved far larger than most dives need, so it never has to be copied to grow; MAP_NORESERVE
    keeps the reservation from counting against memory, and transparent huge pages cut the page faults of
    first touches by 512×, which on virtual machines cost more than the traversal itself.
    """
    size = blocks * BLOCK_VOXELS * 4
    flags = mmap.MAP_PRIVATE | mmap.MAP_ANONYMOUS | getattr(mmap, "MAP_NORESERVE", 0)
    mem = mmap.mmap(-1, size, flags=flags)
    if hasattr(mmap, "MADV_HUGEPAGE"):
        mem.madvise(mmap.MADV_HUGEPAGE)
    return np.frombuffer(mem, dtype=np.uint32).reshape(blocks, BLOCK_VOXELS)


def _table_size(blocks: int) -> int:
    """Hash table slots for a pool of `blocks`: a power of two (slots are masked) at most half full."""
    return 1 << max(3, int(np.ceil(np.log2(4 * blocks))))


class VoxelMap:
    """The sparse log-odds map. ``integrate`` takes world-frame rays grouped in scans (pings).

    ``cells[b, i]`` holds voxel i ([x, y, z] order) of pool block b as one word: scan id << 16 | int16 log-odds.
    """

    def __init__(self, resolution: float, model: SensorModel, *, initial_blocks: int = 1 << 16) -> None:
        self.resolution = float(resolution)
        self.model = model
        self._n = np.zeros(1, np.int64)
        self.block_keys = np.zeros((initial_blocks, 3), np.int64)
        self.cells = _reserve_cells(initial_blocks)  # 1 GiB of address space by default, touched as used
        self._scan_id = 0  # id of the last integrated scan
        self._keys = np.full(_table_size(initial_blocks), -1, np.int64)
        self._vals = np.empty(_table_size(initial_blocks), np.int64)
        self.scans = 0
        self.rays = 0

    @property
    def block_count(self) -> int:
        return int(self._n[0])

    @property
    def known_count(self) -> int:
        """Voxels any beam observed (a cell word with a scan id)."""
        return int(np.count_nonzero(self.cells[:self.block_count] >= (1 << 16)))

    @property
    def nbytes(self) -> int:
        """Memory in use: the blocks allocated so far (the pool's untouched reserve takes none) and the tables."""
        n = self.block_count
        return n * (BLOCK_VOXELS * 4 + 3 * 8) + self._keys.nbytes + self._vals.nbytes

    def _grow(self) -> None:
        n = self.block_count
        cap = 2 * self.block_keys.shape[0]
        keys = np.zeros((cap, 3), np.int64)
        keys[:n] = self.block_keys[:n]
        cells = _reserve_cells(cap)
        cells[:n] = self.cells[:n]
        self.block_keys, self.cells = keys, cells
        self._keys, self._vals = _rehash(self.block_keys, n, _table_size(cap))

    def load_kernels(self) -> None:
        """Load the integration kernel from numba's cache (a fresh process's first call pays it, about 0.3 s), by
        calling it on no scans: ahead of the data, on a thread that would otherwise wait."""
        self._apply(np.zeros((0, 3)), np.zeros((0, 3)), np.zeros(0, np.bool_), np.zeros(1, np.int64), 0)

    def _apply(self, origins, ends, hits, starts, done: int) -> int:
        """The integration kernel on scans done.. of starts (ids from the next scan id); returns where it stopped."""
        m = self.model
        # the miss step is rounded down, so that one miss (P = p_miss exactly) stays strictly below a threshold of
        # p_miss, as in floating point
        q = (round(m.hit * LO_SCALE), int(np.floor(m.miss * LO_SCALE)), round(m.lo * LO_SCALE), round(m.hi * LO_SCALE))
        return _integrate(origins, ends, hits, starts, done, self._scan_id + 1, 1.0 / self.resolution, *q,
                          self._keys, self._vals, self.block_keys, self.cells, self._n)

    def integrate(self, origins: np.ndarray, ends: np.ndarray, hits: np.ndarray, scan_starts: np.ndarray) -> None:
        """Rays origins[i] → ends[i] (world, m); hits[i]: the end holds a return (else the whole ray clears).
        scan_starts: (S + 1,) offsets of each scan's rays."""
        origins = np.ascontiguousarray(origins, np.float64)
        ends = np.ascontiguousarray(ends, np.float64)
        hits = np.ascontiguousarray(hits, np.bool_)
        scan_starts = np.ascontiguousarray(scan_starts, np.int64)
        if len(ends) and max(np.abs(origins).max(), np.abs(ends).max()) >= REACH * self.resolution:
            raise MappingError(f"a beam reaches farther than {REACH * self.resolution:.0f} m from the map frame's "
                               "origin, beyond what the map can hold at this resolution: map in a local frame "
                               "(or at a coarser --resolution)")
        s = 0
        n_scans = len(scan_starts) - 1
        while s < n_scans:
            if self._scan_id == SCAN_IDS:  # ids exhausted: age every stamp to 1, so that new ids (≥ 2) differ
                _age(self.cells, self.block_count)
                self._scan_id = 1
            chunk = min(n_scans - s, SCAN_IDS - self._scan_id)
            starts = scan_starts[s:s + chunk + 1]
            done = 0
            while done < chunk:
                done = self._apply(origins, ends, hits, starts, done)
                if done < chunk:
                    self._grow()
            self._scan_id += chunk
            s += chunk
        self.scans += n_scans
        self.rays += int(scan_starts[-1] - scan_starts[0])

    def blocks(self) -> tuple[np.ndarray, np.ndarray]:
        """(block coordinates (B, 3), log-odds (B, 16, 16, 16) float32 indexed [x, y, z], NaN where unobserved)."""
        n = self.block_count
        return self.block_keys[:n].copy(), _block_logodds(self.cells, n).reshape(n, BLOCK, BLOCK, BLOCK)

    def known_voxels(self) -> tuple[np.ndarray, np.ndarray]:
        """(ijk (N, 3) int64 voxel indices, log-odds (N,) float32) of every voxel any beam observed."""
        return _known(self.block_keys, self.cells, self.block_count, _LOCAL_XYZ, -(1 << 16))

    def occupied_voxels(self, threshold: float) -> tuple[np.ndarray, np.ndarray]:
        """known_voxels restricted to those with log-odds above threshold (without listing every known voxel)."""
        return _known(self.block_keys, self.cells, self.block_count, _LOCAL_XYZ, _fixed_floor(threshold))

    def octree_leaves(self, threshold: float) -> np.ndarray:
        """Every known voxel as a sorted OctoMap leaf code (io.exports.octomap_leaf_code), occupied where its
        log-odds exceed threshold: what write_octomap_bt takes."""
        return _octree_leaves(self.block_keys, self.cells, self.block_count, _LOCAL_XYZ, _fixed_floor(threshold))

    def centers(self, ijk: np.ndarray) -> np.ndarray:
        return (np.asarray(ijk) + 0.5) * self.resolution

    def lookup(self, ijk: np.ndarray) -> np.ndarray:
        """Log-odds at voxels (N, 3); NaN where unknown."""
        ijk = np.ascontiguousarray(np.asarray(ijk, np.int64).reshape(-1, 3))
        return _lookup(ijk, self._keys, self._vals, self.cells)

    @classmethod
    def from_blocks(cls, resolution: float, model: SensorModel, block_keys: np.ndarray, logodds: np.ndarray) -> VoxelMap:
        """Rebuild a map from saved blocks (the inverse of ``blocks``: NaN log-odds = unobserved)."""
        n = len(block_keys)
        vm = cls(resolution, model, initial_blocks=max(8, n))
        vm.block_keys[:n] = block_keys
        lo = np.asarray(logodds, np.float64).reshape(n, -1)
        known = np.isfinite(lo)
        q = np.round(np.where(known, lo, 0.0) * LO_SCALE).astype(np.int64) & 0xFFFF
        vm.cells[:n] = np.where(known, (1 << 16) | q, 0).astype(np.uint32)
        vm._n[0] = n
        vm._keys, vm._vals = _rehash(vm.block_keys, n, vm._keys.shape[0])
        vm.scans = 1
        vm._scan_id = 1
        return vm

    @classmethod
    def from_voxels(cls, resolution: float, model: SensorModel, ijk: np.ndarray, lo: np.ndarray) -> VoxelMap:
        """A map holding exactly the given voxels (indices at `resolution`) with their log-odds."""
        ijk = np.asarray(ijk, np.int64).reshape(-1, 3)
        keys, inv = np.unique(ijk >> BLOCK_BITS, axis=0, return_inverse=True)
        inv = inv.ravel()
        local = ijk - keys[inv] * BLOCK
        blocks = np.full((len(keys), BLOCK, BLOCK, BLOCK), np.nan, np.float32)
        blocks[inv, local[:, 0], local[:, 1], local[:, 2]] = lo
        return cls.from_blocks(resolution, model, keys, blocks)

    def coarsened(self, resolution: float) -> VoxelMap:
        """The map at a coarser resolution: a coarse voxel takes the highest log-odds of the fine voxels in it (one
        occupied fine voxel makes it occupied, as an obstacle map must)."""
        ijk, lo = self.known_voxels()
        coarse = np.floor(self.centers(ijk) / resolution).astype(np.int64)
        lo_idx = coarse.min(axis=0)
        span = coarse.max(axis=0) - lo_idx + 1
        key = ((coarse[:, 0] - lo_idx[0]) * span[1] + coarse[:, 1] - lo_idx[1]) * span[2] + coarse[:, 2] - lo_idx[2]
        order = np.argsort(key, kind="stable")
        key, lo = key[order], lo[order]
        first = np.concatenate([[True], key[1:] != key[:-1]])
        best = np.maximum.reduceat(lo, np.flatnonzero(first))
        k = key[first]
        ijk_c = np.stack([k // (span[1] * span[2]), (k // span[2]) % span[1], k % span[2]], axis=1) + lo_idx
        return VoxelMap.from_voxels(resolution, self.model, ijk_c, best)


@numba.njit(cache=True)
def _lookup(ijk, keys, vals, cells):
    out = np.full(ijk.shape[0], np.nan, np.float32)
    for i in range(ijk.shape[0]):
        vx, vy, vz = ijk[i, 0], ijk[i, 1], ijk[i, 2]
        if max(abs(vx), abs(vy), abs(vz)) >= REACH:
            continue
        key = _voxel_key(vx, vy, vz)
        b = _find(keys, vals, key & ~_IN_BLOCK)
        if b >= 0:
            w = cells[b, _local(key)]
            if (w >> 16) != 0:
                out[i] = _q(w) / LO_SCALE
    return out


@numba.njit(cache=True, nogil=True)
def _known(block_keys, cells, n, local_xyz, above):
    """The observed voxels whose fixed-point log-odds exceed `above`: (ijk, log-odds)."""
    count = 0
    for b in range(n):
        for i in range(BLOCK_VOXELS):
            w = cells[b, i]
            if (w >> 16) != 0 and _q(w) > above:
                count += 1
    ijk = np.empty((count, 3), np.int64)
    lo = np.empty(count, np.float32)
    c = 0
    for b in range(n):
        for i in range(BLOCK_VOXELS):
            w = cells[b, i]
            if (w >> 16) != 0 and _q(w) > above:
                for a in range(3):
                    ijk[c, a] = block_keys[b, a] * BLOCK + local_xyz[i, a]
                lo[c] = _q(w) / LO_SCALE
                c += 1
    return ijk, lo


@numba.njit(cache=True, nogil=True)
def _block_logodds(cells, n):
    """(n, BLOCK_VOXELS) float32 log-odds of the first n blocks, NaN where unobserved."""
    out = np.empty((n, BLOCK_VOXELS), np.float32)
    for b in range(n):
        for i in range(BLOCK_VOXELS):
            w = cells[b, i]
            out[b, i] = _q(w) / LO_SCALE if (w >> 16) != 0 else np.nan
    return out


@numba.njit(cache=True, nogil=True)
def _octree_leaves(block_keys, cells, n, local_xyz, occupied_above):
    """octree_leaves' kernel: blocks in the order of their Morton codes, each block's voxels in local Morton order,
    so that the leaves come out sorted without a sort (a block is the subtree of 4 levels under its code)."""
    block_codes = np.empty(n, np.uint64)
    for b in range(n):
        block_codes[b] = octomap_leaf_code(block_keys[b, 0] * BLOCK, block_keys[b, 1] * BLOCK,
                                           block_keys[b, 2] * BLOCK, False) >> np.uint64(2)
    local_codes = np.empty(BLOCK_VOXELS, np.uint64)
    for i in range(BLOCK_VOXELS):
        local_codes[i] = octomap_leaf_code(local_xyz[i, 0], local_xyz[i, 1], local_xyz[i, 2], False) >> np.uint64(2)
        local_codes[i] -= octomap_leaf_code(0, 0, 0, False) >> np.uint64(2)
    local_order = np.argsort(local_codes)
    count = 0
    for b in range(n):
        for i in range(BLOCK_VOXELS):
            if (cells[b, i] >> 16) != 0:
                count += 1
    out = np.empty(count, np.uint64)
    c = 0
    for b in np.argsort(block_codes):
        for i in local_order:
            w = cells[b, i]
            if (w >> 16) != 0:
                out[c] = ((block_codes[b] | local_codes[i]) << np.uint64(2)) | octomap_state(_q(w) > occupied_above)
                c += 1
    return out


@numba.njit(cache=True)
def _age(cells, n):
    """Set every observed voxel's scan id to 1 (ids are about to restart at 2)."""
    for b in range(n):
        for i in range(BLOCK_VOXELS):
            w = cells[b, i]
            if (w >> 16) != 0:
                cells[b, i] = np.uint32((1 << 16) | (w & 0xFFFF))
