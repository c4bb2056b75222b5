"""Jump point search: optimal 8-connected paths on uniform-cost grids, far fewer heap operations.

Harabor & Grastien, "Online Graph Pruning for Pathfinding on Grid Maps" (AAAI 2011), in the
variant where diagonal steps may not cut corners (both side cells free), as in PathFinding.js's
``JPFMoveDiagonallyIfNoObstacles``. Straight and diagonal runs are scanned cell by cell and only
their turning points ("jump points") enter the open list. It needs uniform step costs (1 and
sqrt(2)), so `server.planning.astar.plan` uses it only when the keep-away cost is off; the path
is then as optimal as A*'s (the tests compare both with an independent Dijkstra).

The grid padding and the open list (int64 keys packing f and the cell in a binary heap) are
shared with the A* in `server.planning.astar`.
"""

from __future__ import annotations

import math

import numba
import numpy as np
import numpy.typing as npt

from server.planning.cspace import BoolArray

_SQRT2 = 1.4142135623730951


@numba.njit(cache=True)
def key_scale(n_cells: int, idx_bits: int, max_penalty: float) -> float:
    """Fixed-point scale of f in the packed heap keys: 2^-20 cells, coarser only if a path cost
    bound (every cell, diagonal steps at the largest penalty) would overflow the int64 key."""
    bound = 2.0 * n_cells * (1.0 + max_penalty) + 2.0
    f_bits = 1
    while float(1 << f_bits) < bound and f_bits < 62:
        f_bits += 1
    frac_bits = min(20, 62 - idx_bits - f_bits)
    if frac_bits < 0:
        raise ValueError("grid too large or keep-away penalty too high for the heap keys")
    return float(1 << frac_bits)


@numba.njit(cache=True)
def index_bits(n: int) -> int:
    """Bits that hold any index below n (at least 1): the low part of a packed heap key."""
    bits = 1
    while (1 << bits) < n:
        bits += 1
    return bits


@numba.njit(cache=True)
def padded_info(blocked: BoolArray) -> tuple[np.ndarray, int]:
    """Status bytes of the grid padded by one blocked cell (bit 0 blocked) and the padded width.

    Cell (r, c) is at flat index ``(r + 1) * w2 + c + 1``, so a search needs no bounds checks.
    """
    h, w = blocked.shape
    w2 = w + 2
    info = np.ones((h + 2) * w2, dtype=np.uint8)
    for r in range(h):
        base = (r + 1) * w2 + 1
        for c in range(w):
            info[base + c] = 1 if blocked[r, c] else 0
    return info, w2


@numba.njit(cache=True)
def pad_index(cell: int, w: int, w2: int) -> int:
    """Flat index row * w + col of the grid to the padded grid's (width w2 = w + 2)."""
    return (cell // w + 1) * w2 + cell % w + 1


@numba.njit(cache=True)
def unpad_index(x: int, w: int, w2: int) -> int:
    """Flat index of the padded grid (width w2) back to the grid's (width w)."""
    return (x // w2 - 1) * w + (x % w2 - 1)


@numba.njit(cache=True)
def heap_pop(heap: npt.NDArray[np.int64], size: int) -> int:
    """Remove and return the smallest key of the binary min-heap ``heap[:size]`` (size > 0).

    The heap is then ``heap[:size - 1]``.
    """
    top: int = heap[0]
    size -= 1
    if size > 0:
        last = heap[size]
        i = 0
        while True:
            child = 2 * i + 1
            if child >= size:
                break
            cv = heap[child]
            if child + 1 < size:
                c2 = heap[child + 1]
                if c2 < cv:
                    child += 1
                    cv = c2
            if cv < last:
                heap[i] = cv
                i = child
            else:
                break
        heap[i] = last
    return top


@numba.njit(cache=True)
def doubled(keys: npt.NDArray[np.int64]) -> npt.NDArray[np.int64]:
    """A copy of a full key array (heap or stack) with twice the room."""
    grown = np.empty(2 * keys.shape[0], dtype=np.int64)
    grown[: keys.shape[0]] = keys
    return grown


@numba.njit(cache=True)
def heap_push(heap: npt.NDArray[np.int64], size: int, key: int) -> None:
    """Add key to the binary min-heap ``heap[:size]``, which must have room (see `doubled`).

    The heap is then ``heap[:size + 1]``. (Growing is left to the caller: a function that
    returns the array costs reference counting on every push, about 40 % of plain A*.)
    """
    i = size
    while i > 0:
        parent = (i - 1) >> 1
        hp = heap[parent]
        if hp > key:
            heap[i] = hp
            i = parent
        else:
            break
    heap[i] = key


@numba.njit(cache=True)
def _jump_straight(info: np.ndarray, x: int, d: int, side: int, goal: int) -> int:
    """Scan from x along d (a straight step); the first jump point, or -1 at a wall."""
    while True:
        if info[x] & 1:
            return -1
        if x == goal:
            return x
        # forced neighbour: a side cell is free but the cell behind it is not
        if (info[x + side] & 1) == 0 and (info[x + side - d] & 1) != 0:
            return x
        if (info[x - side] & 1) == 0 and (info[x - side - d] & 1) != 0:
            return x
        x += d


@numba.njit(cache=True)
def _jump_diagonal(info: np.ndarray, x: int, dv: int, dh: int, goal: int) -> int:
    """Scan from x along dv + dh (vertical and horizontal parts); a jump point or -1."""
    while True:
        if info[x] & 1:
            return -1
        if x == goal:
            return x
        if _jump_straight(info, x + dh, dh, dv, goal) != -1:
            return x
        if _jump_straight(info, x + dv, dv, dh, goal) != -1:
            return x
        if (info[x + dh] & 1) or (info[x + dv] & 1):
            return -1
        x += dv + dh


@numba.njit(cache=True)
def _octile(a: int, b: int, w2: int) -> float:
    dr = abs(a // w2 - b // w2)
    dc = abs(a % w2 - b % w2)
    return dr + dc + (_SQRT2 - 2.0) * min(dr, dc)


def search(
    blocked: BoolArray, start: int, goal: int, tie: float
) -> tuple[npt.NDArray[np.int64], float, int]:
    """Jump point search between flat cell indices (row * W + col).

    Args:
        blocked: (H, W) bool C-space obstacles.
        start: Start cell, flat index (must be free).
        goal: Goal cell, flat index (must be free).
        tie: Relative weight added to h to break ties towards the goal (e.g. 1e-9).

    Returns:
        (full 8-connected cell path as flat indices, empty if none; its cost in cells; number
        of jump points expanded).
    """
    path, cost, expansions = _jps(np.ascontiguousarray(blocked), start, goal, tie)
    return path, float(cost), int(expansions)


@numba.njit(cache=True)
def _jps(blocked: BoolArray, start: int, goal: int, tie: float) -> tuple[np.ndarray, float, int]:
    """JPS over flat cell indices; returns (full cell path of flat indices, cost, expansions)."""
    w = blocked.shape[1]
    info, w2 = padded_info(blocked)
    n2 = info.shape[0]
    g = np.empty(n2, dtype=np.float64)
    parent = np.empty(n2, dtype=np.int32)
    s = pad_index(start, w, w2)
    t = pad_index(goal, w, w2)
    idx_bits = index_bits(n2)
    scale = key_scale(n2, idx_bits, 0.0)
    mask = (1 << idx_bits) - 1
    hw = 1.0 + tie
    heap = np.empty(1 << 12, dtype=np.int64)
    succ = np.empty(8, dtype=np.int64)
    g[s] = 0.0
    parent[s] = s
    info[s] |= 4
    heap[0] = (np.int64(_octile(s, t, w2) * hw * scale) << idx_bits) | s
    size = 1
    expansions = 0
    found = False
    while size > 0:
        u = heap_pop(heap, size) & mask
        size -= 1
        if info[u] & 2:
            continue
        info[u] |= 2
        expansions += 1
        if u == t:
            found = True
            break
        # direction of travel into u (0, 0 at the start)
        p = parent[u]
        dv = 0
        dh = 0
        if p != u:
            rr = u // w2 - p // w2
            cc = u % w2 - p % w2
            dv = (w2 if rr > 0 else -w2) if rr != 0 else 0
            dh = (1 if cc > 0 else -1) if cc != 0 else 0
        n = 0
        if dv == 0 and dh == 0:
            for sv in (-w2, w2):
                if (info[u + sv] & 1) == 0:
                    succ[n] = _jump_straight(info, u + sv, sv, 1, t)
                    n += 1
            for sh in (-1, 1):
                if (info[u + sh] & 1) == 0:
                    succ[n] = _jump_straight(info, u + sh, sh, w2, t)
                    n += 1
            for sv in (-w2, w2):
                for sh in (-1, 1):
                    if (info[u + sv] & 1) == 0 and (info[u + sh] & 1) == 0:
                        succ[n] = _jump_diagonal(info, u + sv + sh, sv, sh, t)
                        n += 1
        elif dv != 0 and dh != 0:
            free_v = (info[u + dv] & 1) == 0
            free_h = (info[u + dh] & 1) == 0
            if free_v:
                succ[n] = _jump_straight(info, u + dv, dv, 1, t)
                n += 1
            if free_h:
                succ[n] = _jump_straight(info, u + dh, dh, w2, t)
                n += 1
            if free_v and free_h:
                succ[n] = _jump_diagonal(info, u + dv + dh, dv, dh, t)
                n += 1
        else:
            d = dv + dh
            side = 1 if dv != 0 else w2
            free_next = (info[u + d] & 1) == 0
            for sd in (side, -side):
                free_side = (info[u + sd] & 1) == 0
                if free_next and free_side:
                    if dv != 0:
                        succ[n] = _jump_diagonal(info, u + d + sd, d, sd, t)
                    else:
                        succ[n] = _jump_diagonal(info, u + d + sd, sd, d, t)
                    n += 1
                if free_side:
                    succ[n] = _jump_straight(info, u + sd, sd, d, t)
                    n += 1
            if free_next:
                succ[n] = _jump_straight(info, u + d, d, side, t)
                n += 1
        gu = g[u]
        for k in range(n):
            v = succ[k]
            if v < 0 or (info[v] & 2):
                continue
            gv = gu + _octile(u, v, w2)
            if (info[v] & 4) and gv >= g[v]:
                continue
            g[v] = gv
            parent[v] = u
            info[v] |= 4
            key = (np.int64((gv + _octile(v, t, w2) * hw) * scale) << idx_bits) | v
            if size == heap.shape[0]:
                heap = doubled(heap)
            heap_push(heap, size, key)
            size += 1
    if not found:
        return np.empty(0, dtype=np.int64), math.inf, expansions
    # expand the jump points into the full cell path
    count = 1
    x = t
    while x != s:
        p = parent[x]
        count += max(abs(x // w2 - p // w2), abs(x % w2 - p % w2))
        x = p
    path = np.empty(count, dtype=np.int64)
    i = count - 1
    x = t
    while True:
        path[i] = unpad_index(x, w, w2)
        if x == s:
            break
        p = parent[x]
        rr = x // w2 - p // w2
        cc = x % w2 - p % w2
        step = (0 if rr == 0 else (w2 if rr > 0 else -w2)) + (
            0 if cc == 0 else (1 if cc > 0 else -1)
        )
        y = x - step
        while y != p:
            i -= 1
            path[i] = unpad_index(y, w, w2)
            y -= step
        i -= 1
        x = p
    return path, g[t], expansions
