"""The planner's compiled kernels: A* over the cost grid, the line-of-sight shortcut test, and the
sub-cell centring of the smoothed path (``centre_path``, ``simplify``).

Each kernel is one plain Python function compiled by numba (``cache=True``: compiled once per machine,
loaded from ``__pycache__`` after that). ``fn.py_func`` is the same function uncompiled; the tests run
both on small grids.

A* (8-connected). A step from cell a to a neighbour b costs ``length * (costs[a] + costs[b]) / 2`` with
``length`` 1 or sqrt 2 cells: the edge cost of ``skimage.graph.MCP_Geometric``, which the planner used
before, so both find paths of the same cost. Every cell costs at least 1 (``PlannerCore`` builds costs as
``1 + weight * ramp``), so the octile distance (the length of the shortest 8-connected path on an empty
grid) never exceeds the cost still to go: the heuristic is admissible and consistent, and the first time
the goal leaves the open list its cost is optimal. Ties on f go to the smaller g: of equally cheap
paths this finds ones that smooth well (on MRPB within 0.5 % of the old planner's smoothed length; deeper-
first ties gave up to 1.3 % longer). Infinite cost = blocked.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

SQRT2 = math.sqrt(2.0)


@njit(cache=True, nogil=True)
def _octile(r0, c0, r1, c1):
    dr, dc = abs(r0 - r1), abs(c0 - c1)
    return max(dr, dc) + (SQRT2 - 1.0) * min(dr, dc)


@njit(cache=True, nogil=True)
def _heuristic(v, cols, goal, goal_r, goal_c, min_cost, lm, lm_goal):
    """max(octile distance x min_cost, the landmark bounds |d(L, goal) - d(L, v)|): each is a lower bound
    on the cost from v to the goal, so their maximum is too."""
    h = _octile(v // cols, v % cols, goal_r, goal_c) * min_cost
    for k in range(lm.shape[1]):
        a, b = lm_goal[k], lm[v, k]
        if np.isfinite(a) and np.isfinite(b):
            d = abs(a - b)
            if d > h:
                h = d
    return h


@njit(cache=True, nogil=True)
def best_first(costs, start, goal, min_cost, lm, lm_goal):
    """The one search both public kernels run: A* from flat cell ``start`` to ``goal`` (``goal = -1``:
    no goal and no heuristic, i.e. Dijkstra over every reachable cell). Returns (g, parent) per flat cell."""
    rows, cols = costs.shape
    n = rows * cols
    flat = costs.ravel()
    g = np.full(n, np.inf)
    parent = np.full(n, -1, dtype=np.int64)
    closed = np.zeros(n, dtype=np.bool_)
    hcache = np.full(n, -1.0)             # each cell's heuristic, computed the first time it is reached
    if not np.isfinite(flat[start]) or (goal >= 0 and not np.isfinite(flat[goal])):
        return g, parent
    goal_r, goal_c = (goal // cols, goal % cols) if goal >= 0 else (0, 0)
    cap = 1024
    hf = np.empty(cap)                    # binary heap: f, h (ties on f: larger h = smaller g first), cell
    hh = np.empty(cap)
    hn = np.empty(cap, dtype=np.int64)
    dr8 = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    dc8 = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
    g[start] = 0.0
    h0 = _heuristic(start, cols, goal, goal_r, goal_c, min_cost, lm, lm_goal) if goal >= 0 else 0.0
    hf[0], hh[0], hn[0] = h0, h0, start
    size = 1
    while size > 0:
        u = hn[0]                         # pop the root
        size -= 1
        if size > 0:
            lf, lh, ln = hf[size], hh[size], hn[size]
            i = 0
            while True:
                a = 2 * i + 1
                if a >= size:
                    break
                b = a + 1
                if b < size and (hf[b] < hf[a] or (hf[b] == hf[a] and hh[b] > hh[a])):
                    a = b
                if hf[a] < lf or (hf[a] == lf and hh[a] > lh):
                    hf[i], hh[i], hn[i] = hf[a], hh[a], hn[a]
                    i = a
                else:
                    break
            hf[i], hh[i], hn[i] = lf, lh, ln
        if closed[u]:
            continue
        closed[u] = True
        if u == goal:
            break
        ur, uc = u // cols, u % cols
        cu = flat[u]
        gu = g[u]
        for k in range(8):
            vr, vc = ur + dr8[k], uc + dc8[k]
            if vr < 0 or vr >= rows or vc < 0 or vc >= cols:
                continue
            v = vr * cols + vc
            cv = flat[v]
            if closed[v] or not np.isfinite(cv):
                continue
            step = SQRT2 if (dr8[k] != 0 and dc8[k] != 0) else 1.0
            gv = gu + step * 0.5 * (cu + cv)
            if gv < g[v]:
                g[v] = gv
                parent[v] = u
                hv = hcache[v]
                if hv < 0.0:
                    hv = _heuristic(v, cols, goal, goal_r, goal_c, min_cost, lm, lm_goal) if goal >= 0 else 0.0
                    hcache[v] = hv
                fv = gv + hv
                if size == cap:           # grow the heap
                    cap *= 2
                    nf, nh, nn = np.empty(cap), np.empty(cap), np.empty(cap, dtype=np.int64)
                    nf[:size], nh[:size], nn[:size] = hf[:size], hh[:size], hn[:size]
                    hf, hh, hn = nf, nh, nn
                i = size                  # sift up
                size += 1
                while i > 0:
                    p = (i - 1) // 2
                    if fv < hf[p] or (fv == hf[p] and hv > hh[p]):
                        hf[i], hh[i], hn[i] = hf[p], hh[p], hn[p]
                        i = p
                    else:
                        break
                hf[i], hh[i], hn[i] = fv, hv, v
    return g, parent


@njit(cache=True, nogil=True)
def astar(costs, start_r, start_c, goal_r, goal_c, min_cost, lm, lm_goal):
    """Cells (K x 2, int64, start first) of a cheapest 8-connected path, and its cost; (0 x 2, inf) if
    none. ``min_cost`` is a lower bound on every cell's cost; ``lm`` (cells x L) holds each landmark's
    cost to every cell on a map no cheaper than ``costs`` and ``lm_goal`` its row for the goal
    (``landmarks``); L may be 0."""
    cols = costs.shape[1]
    s, t = start_r * cols + start_c, goal_r * cols + goal_c
    g, parent = best_first(costs, s, t, min_cost, lm, lm_goal)
    if not np.isfinite(g[t]):
        return np.zeros((0, 2), dtype=np.int64), np.inf
    count = 1
    v = t
    while v != s:
        v = parent[v]
        count += 1
    out = np.empty((count, 2), dtype=np.int64)
    v = t
    for j in range(count - 1, -1, -1):
        out[j, 0], out[j, 1] = v // cols, v % cols
        if j > 0:
            v = parent[v]
    return out, g[t]


@njit(cache=True, nogil=True)
def landmarks(costs, first, count):
    """ALT landmarks (Goldberg & Harrelson 2005): ``count`` cells picked farthest-first from flat cell
    ``first`` (each the reachable cell whose cost to the nearest landmark so far is largest) and their
    costs to every cell (cells x count; inf where unreachable). On any map whose costs are no lower,
    |d(L, goal) - d(L, v)| <= d(v, goal) (triangle inequality; steps cost the same both ways)."""
    n = costs.size
    out = np.full((n, count), np.inf)
    empty_lm, empty_goal = np.zeros((0, 0)), np.zeros(0)
    nearest = best_first(costs, first, -1, 1.0, empty_lm, empty_goal)[0]
    for k in range(count):
        pick, best = -1, -1.0
        for v in range(n):
            if np.isfinite(nearest[v]) and nearest[v] > best:
                pick, best = v, nearest[v]
        if pick < 0:
            break
        d = best_first(costs, pick, -1, 1.0, empty_lm, empty_goal)[0]
        out[:, k] = d
        if k == 0:
            nearest[:] = d
        else:
            for v in range(n):
                if d[v] < nearest[v]:
                    nearest[v] = d[v]
    return out


@njit(cache=True, nogil=True)
def line_cells(r0, c0, r1, c1):
    """The cells of the Bresenham line from (r0, c0) to (r1, c1), both ends included (K x 2): the same
    cells as ``skimage.draw.line``."""
    dr, dc = abs(r1 - r0), abs(c1 - c0)
    n = max(dr, dc) + 1
    out = np.empty((n, 2), dtype=np.int64)
    sr = 1 if r1 >= r0 else -1
    sc = 1 if c1 >= c0 else -1
    r, c = r0, c0
    if dc >= dr:
        err = 2 * dr - dc
        for i in range(n):
            out[i, 0], out[i, 1] = r, c
            if err >= 0:
                r += sr
                err -= 2 * dc
            err += 2 * dr
            c += sc
    else:
        err = 2 * dc - dr
        for i in range(n):
            out[i, 0], out[i, 1] = r, c
            if err >= 0:
                c += sc
                err -= 2 * dr
            err += 2 * dc
            r += sr
    return out


@njit(cache=True, nogil=True)
def shortcut_ok(clearance, costs, r0, c0, r1, c1, min_clearance, budget):
    """Whether the straight line between two path cells may replace the searched path between them:
    every cell on it has ``clearance >= min_clearance`` and the line's cost (its length times the mean
    cell cost along it) is at most ``budget``."""
    cells = line_cells(r0, c0, r1, c1)
    total = 0.0
    for i in range(cells.shape[0]):
        r, c = cells[i, 0], cells[i, 1]
        if clearance[r, c] < min_clearance:
            return False
        total += costs[r, c]
    length = math.hypot(float(r1 - r0), float(c1 - c0))
    return length * (total / cells.shape[0]) <= budget


@njit(cache=True, nogil=True)
def smooth(cells, clearance, costs, min_clearance, slack):
    """Indices of the vertices greedy string pulling keeps (see ``services.planner.core``): from each kept
    vertex the farthest later one a shortcut reaches (doubling, then bisection) is kept next."""
    n = cells.shape[0]
    if n <= 2:
        return np.arange(n)
    prefix = np.zeros(n)       # cost of the raw path up to each vertex, in the search's own measure
    for k in range(1, n):
        a, b = cells[k - 1], cells[k]
        step = math.hypot(float(b[0] - a[0]), float(b[1] - a[1]))
        prefix[k] = prefix[k - 1] + step * 0.5 * (costs[a[0], a[1]] + costs[b[0], b[1]])
    kept = np.empty(n, dtype=np.int64)
    kept[0] = 0
    m = 1
    i = 0
    while i < n - 1:
        good, step = i + 1, 1
        bad = -1
        while True:
            j = min(i + 2 * step, n - 1)
            if _allowed(cells, clearance, costs, prefix, i, j, min_clearance, slack):
                good = j
                if j == n - 1:
                    break
                step *= 2
            else:
                bad = j
                break
        if bad >= 0:
            while bad - good > 1:
                mid = (good + bad) // 2
                if _allowed(cells, clearance, costs, prefix, i, mid, min_clearance, slack):
                    good = mid
                else:
                    bad = mid
        kept[m] = good
        m += 1
        i = good
    return kept[:m]


@njit(cache=True, nogil=True)
def _allowed(cells, clearance, costs, prefix, i, j, min_clearance, slack):
    if j == i + 1:
        return True
    return shortcut_ok(clearance, costs, cells[i, 0], cells[i, 1], cells[j, 0], cells[j, 1], min_clearance,
                       slack * (prefix[j] - prefix[i]))


@njit(cache=True, nogil=True)
def _lethal_near(x, y, lethal, ox, oy, res, reach, centres):
    """The centres of the lethal cells within ``reach`` cells of the point (x, y)'s own cell, written into
    ``centres`` (at least (2 reach + 1)^2 x 2); returns how many."""
    n_rows, n_cols = lethal.shape
    c0 = int(math.floor((x - ox) / res))
    r0 = int(math.floor((y - oy) / res))
    k = 0
    for r in range(max(r0 - reach, 0), min(r0 + reach + 1, n_rows)):
        for c in range(max(c0 - reach, 0), min(c0 + reach + 1, n_cols)):
            if lethal[r, c]:
                centres[k, 0], centres[k, 1] = ox + (c + 0.5) * res, oy + (r + 0.5) * res
                k += 1
    return k


@njit(cache=True, nogil=True)
def _squares_clearance(x, y, centres, count, res, cap):
    """Distance (m) from (x, y) to the nearest of the first ``count`` cell squares (side ``res``) centred
    at ``centres``, capped at ``cap``."""
    best = cap * cap
    half = 0.5 * res
    for i in range(count):
        dx = max(abs(x - centres[i, 0]) - half, 0.0)
        dy = max(abs(y - centres[i, 1]) - half, 0.0)
        d2 = dx * dx + dy * dy
        if d2 < best:
            best = d2
    return math.sqrt(best)


@njit(cache=True, nogil=True)
def _box_clearance(x, y, lethal, ox, oy, res, reach, cap):
    """Distance (m) from the point (x, y) to the nearest lethal cell's square, looked for within ``reach``
    cells of the point's own cell, capped at ``cap`` (also what no lethal cell within reach gives)."""
    centres = np.empty(((2 * reach + 1) ** 2, 2))
    return _squares_clearance(x, y, centres, _lethal_near(x, y, lethal, ox, oy, res, reach, centres), res, cap)


@njit(cache=True, nogil=True)
def centre_path(xy, lethal, clearance, ox, oy, res, target, shift, steps):
    """The polyline ``xy`` (map frame, m) sampled every cell, each inner sample moved across the path by
    up to ``shift`` m (``steps`` offsets each side) to where it is farthest from the lethal cells' squares,
    counted up to ``target``: samples already ``target`` clear stay where they are, and of equally clear
    offsets the smallest wins. The ends stay. A grid path runs through cell centres, and in a passage an
    even number of cells wide no centre is the middle: a 0.6 m door at 0.1 m cells leaves 0.25 m on one
    side; moved half a cell, 0.30 m on both. ``clearance`` (the cost grid's: cell centre to the nearest
    lethal cell's edge) only skips samples that are clear: a point of a cell is within half its diagonal
    of the centre, so its own clearance is no less than the centre's less that. The lethal cells a sample
    and its offsets can be within ``target`` of are gathered once per sample."""
    n = xy.shape[0]
    n_rows, n_cols = lethal.shape
    half_diagonal = res * math.sqrt(0.5)
    total = 0
    for k in range(n - 1):
        total += max(int(math.ceil(math.hypot(xy[k + 1, 0] - xy[k, 0], xy[k + 1, 1] - xy[k, 1]) / res)), 1)
    out = np.empty((total + 1, 2))
    # every square within target of an offset point (at most shift from the sample) lies this many cells
    # from the sample's own cell, rounding included
    reach = int(math.ceil((target + shift) / res)) + 2
    centres = np.empty(((2 * reach + 1) ** 2, 2))
    m = 0
    for k in range(n - 1):
        ax, ay = xy[k, 0], xy[k, 1]
        dx, dy = xy[k + 1, 0] - ax, xy[k + 1, 1] - ay
        length = math.hypot(dx, dy)
        parts = max(int(math.ceil(length / res)), 1)
        nx, ny = (-dy / length, dx / length) if length > 0.0 else (0.0, 0.0)
        for i in range(parts):
            t = i / parts
            px, py = ax + t * dx, ay + t * dy
            out[m, 0], out[m, 1] = px, py
            row, col = int(math.floor((py - oy) / res)), int(math.floor((px - ox) / res))
            inside = 0 <= row < n_rows and 0 <= col < n_cols
            if m > 0 and length > 0.0 and not (inside and clearance[row, col] - half_diagonal >= target):
                count = _lethal_near(px, py, lethal, ox, oy, res, reach, centres)
                here = _squares_clearance(px, py, centres, count, res, target)
                if here < target:
                    best, best_o = here, 0.0
                    for j in range(1, steps + 1):
                        o = shift * j / steps
                        for sgn in (1.0, -1.0):
                            cl = _squares_clearance(px + sgn * o * nx, py + sgn * o * ny, centres, count, res,
                                                    target)
                            if cl > best + 1e-9:
                                best, best_o = cl, sgn * o
                    out[m, 0], out[m, 1] = px + best_o * nx, py + best_o * ny
            m += 1
    out[m, 0], out[m, 1] = xy[n - 1, 0], xy[n - 1, 1]
    return out[:m + 1]


@njit(cache=True, nogil=True)
def simplify(xy, tolerance):
    """Indices of the vertices of ``xy`` the Ramer-Douglas-Peucker simplification keeps: every vertex left
    out lies within ``tolerance`` of the kept polyline (the ends are kept)."""
    n = xy.shape[0]
    keep = np.zeros(n, dtype=np.bool_)
    keep[0] = True
    keep[n - 1] = True
    stack = np.empty((n, 2), dtype=np.int64)
    top = 0
    stack[0, 0], stack[0, 1] = 0, n - 1
    top = 1
    while top > 0:
        top -= 1
        a, b = stack[top, 0], stack[top, 1]
        if b - a < 2:
            continue
        ax, ay = xy[a, 0], xy[a, 1]
        dx, dy = xy[b, 0] - ax, xy[b, 1] - ay
        l2 = dx * dx + dy * dy
        worst, at = -1.0, -1
        for i in range(a + 1, b):
            px, py = xy[i, 0] - ax, xy[i, 1] - ay
            if l2 > 0.0:
                t = min(max((px * dx + py * dy) / l2, 0.0), 1.0)
                ex, ey = px - t * dx, py - t * dy
            else:
                ex, ey = px, py
            d = math.hypot(ex, ey)
            if d > worst:
                worst, at = d, i
        if worst > tolerance:
            keep[at] = True
            stack[top, 0], stack[top, 1] = a, at
            stack[top + 1, 0], stack[top + 1, 1] = at, b
            top += 2
    return np.nonzero(keep)[0]


def warm_up() -> None:
    """Compile (or load from the cache) every kernel on a tiny grid, so the first plan is not slow."""
    costs = np.ones((4, 4))
    lm = landmarks(costs, 0, 2)
    cells, _ = astar(costs, 0, 0, 3, 3, 1.0, lm, lm[15])
    smooth(cells, np.full((4, 4), 1.0), costs, 0.0, 1.02)
    lethal = np.zeros((4, 4), dtype=np.bool_)
    lethal[0, 3] = True
    path = centre_path(np.array([[0.5, 0.5], [3.5, 0.5], [3.5, 3.5]]), lethal, np.zeros((4, 4)), 0.0, 0.0, 1.0,
                       1.0, 0.5, 2)
    simplify(path, 0.01)
