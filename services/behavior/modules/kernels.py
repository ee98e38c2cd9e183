"""The loops of a behavior cycle, compiled with numba: FSTM's distance histogram (step 1 of
``fstm.py``), gap positions (step 3) and path adjustment (step 5) with its final check, GTM's projection
on the path and blocking check, the pursuit point of FSTM's and GTM's paths, the front distance, the
filter of non-finite points, the nearest point ahead, and CFM's lateral points and wall length.

The math is stated once, in the docstrings of ``fstm.py``, ``gtm.py``, ``cfm.py`` and ``common.py``,
whose wrappers are the only callers; these are plain loops over the points (no numpy call per step: a
bend written in numpy is some 50 calls of a microsecond each). Their reference is the same function run by the
Python interpreter: ``kernel.py_func`` (``KERNELS`` lists them; the tests run both on random inputs).
Each is compiled with ``cache=True`` (machine code kept in ``__pycache__``); :func:`warm_up` runs each
once on small inputs of the types the cycle uses, so a core pays the compile (or cache load) when it is
constructed, never in a cycle.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navlib import footprint

EPS = 1e-6
SLACK = 0.002          # m of clearance shortfall taken as rounding, not as a collision

#: adjust_path outcomes (``status`` of :func:`adjust_path`)
OK, GOAL_INSIDE, PASSAGE, CANNOT_CLEAR, NO_PATH, LEFT_REGION = 0, 1, 2, 3, 4, 5


@njit(cache=True)
def nearest_per_bin(x, y, r, reach, point_radius, n):
    """``fstm.distance_histogram``: of the points within ``reach`` (and not at the centre; ``r``: their
    ranges), the nearest (lowest range, ties: the earlier point) in each of ``n`` bearing bins, each point
    covering the bins of its bearing +- asin(point_radius / range). Returns (occupied bins increasing, the
    index of each one's point, its bearing)."""
    width = 2.0 * math.pi / n
    best = np.full(n, -1, np.int64)
    bearing = np.empty(len(x))
    for i in range(len(x)):
        if not (r[i] <= reach and r[i] > EPS):
            continue
        b = math.atan2(y[i], x[i])
        bearing[i] = b
        half = math.asin(min(1.0, point_radius / max(r[i], point_radius)))
        lo = int(math.floor((b - half + math.pi) / width))
        count = min(int(math.floor((b + half + math.pi) / width)) - lo + 1, n)
        for c in range(count):
            k = (lo + c) % n
            j = best[k]
            if j < 0 or r[i] < r[j]:
                best[k] = i
    m = 0
    for k in range(n):
        if best[k] >= 0:
            m += 1
    bins = np.empty(m, np.int64)
    keep = np.empty(m, np.int64)
    m = 0
    for k in range(n):
        if best[k] >= 0:
            bins[m], keep[m] = k, best[k]
            m += 1
    return bins, keep, bearing[keep]


@njit(cache=True)
def nearest_ahead(points):
    """``common.nearest_clearance`` before the radius: the distance to the nearest of ``points`` (N x 2)
    with x > 0 (inf if none)."""
    best = math.inf
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if x > 0.0:
            d2 = x * x + y * y
            if d2 < best:
                best = d2
    return math.sqrt(best)


@njit(cache=True, inline="always")
def _side(out, k, ex, ey, r, b, side, turn, on_axis):
    """One side of an open region: the point at range ``r`` and bearing ``b``, a clearance ``side``
    inside the region's edge point (ex, ey). Where that lies behind the robot's lateral axis but the edge
    is in front (``turn`` +1: the region opens counter-clockwise from the edge, to the left; -1: to the
    right), the side is offered on the axis instead, abeam the edge and ``side`` from it (the paper's
    candidates lie in 0..180 deg) if ``on_axis``. Returns the next free row of ``out``."""
    x, y = r * math.cos(b), r * math.sin(b)
    if x >= 0.0 or ex <= 0.0 or not on_axis:
        out[k, 0], out[k, 1] = x, y
        return k + 1
    along = turn * ey - math.sqrt(max(0.0, side * side - ex * ex))
    if along <= EPS:
        return k
    out[k, 0], out[k, 1] = 0.0, turn * along
    return k + 1


@njit(cache=True)
def gap_positions(px, py, bearing, rng, bins, n_bins, theta_goal, cluster_distance, wide_gap, side, on_axis):
    """``fstm.find_gaps`` up to the bearings of the gap positions: walking the histogram's points CCW,
    a break (gap) where neighbours are ``cluster_distance`` apart or half a turn of free bearings lies
    between them; a gap up to ``wide_gap`` offers its middle, a wider or open one its two sides (``side``
    inside each edge; with ``on_axis``, a side just behind the lateral axis on it: ``_side``) and the
    goal direction if it lies within. Returns (the positions in front,
    |bearing| <= 90 deg, as K x 3 (x, y, bearing), breaks)."""
    m = len(px)
    two_pi = 2.0 * math.pi
    out = np.empty((3 * m, 2))
    k = 0
    breaks = 0
    for i in range(m):
        j = i + 1 if i + 1 < m else 0
        chord = math.hypot(px[j] - px[i], py[j] - py[i])
        free = (bins[j] - bins[i]) % n_bins
        if free == 0:
            free = n_bins                                  # a single occupied bin: all around
        open_side = float(free) * (two_pi / n_bins) >= math.pi
        if not (chord >= cluster_distance or open_side):
            continue
        breaks += 1
        if not open_side and chord <= wide_gap:
            out[k, 0], out[k, 1] = (px[i] + px[j]) / 2.0, (py[i] + py[j]) / 2.0
            k += 1
            continue
        span = (bearing[j] - bearing[i]) % two_pi
        if open_side and span < math.pi / 2:
            span = span + two_pi
        rp, rq = rng[i], rng[j]
        lo = math.asin(min(1.0, side / rp))
        hi = span - math.asin(min(1.0, side / rq))
        if hi <= lo:                                       # too little room inside the edges
            if not open_side:
                out[k, 0], out[k, 1] = (px[i] + px[j]) / 2.0, (py[i] + py[j]) / 2.0
                k += 1
            continue
        b0 = bearing[i]
        k = _side(out, k, px[i], py[i], rp, b0 + lo, side, 1.0, on_axis)
        k = _side(out, k, px[j], py[j], rq, b0 + hi, side, -1.0, on_axis)
        g = np.fmod(theta_goal - b0 + two_pi * 2, two_pi)
        if lo < g < hi:
            r = min(rp, rq)
            out[k, 0], out[k, 1] = r * math.cos(theta_goal), r * math.sin(theta_goal)
            k += 1
    front = np.empty((k, 3))
    f = 0
    for i in range(k):
        t = math.atan2(out[i, 1], out[i, 0])
        if abs(t) <= math.pi / 2 + EPS:
            front[f, 0], front[f, 1], front[f, 2] = out[i, 0], out[i, 1], t
            f += 1
    return front[:f], breaks


@njit(cache=True, inline="always")
def _seg_dist(px, py, ax, ay, abx, aby, l2):
    """Distance from (px, py) to the segment a + t ab (l2 = |ab|^2 > 0)."""
    rx, ry = px - ax, py - ay
    t = (rx * abx + ry * aby) / l2
    if t < 0.0:
        t = 0.0
    elif t > 1.0:
        t = 1.0
    return math.hypot(rx - t * abx, ry - t * aby)


@njit(cache=True, inline="always")
def _seg_d2(rx, ry, abx, aby, l2):
    """Squared distance to the segment 0 + t ab (l2 = max(|ab|^2, EPS^2)) of the point r relative to its start."""
    t = (rx * abx + ry * aby) / l2
    t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
    ex, ey = rx - t * abx, ry - t * aby
    return ex * ex + ey * ey


@njit(cache=True, inline="always")
def _min_d2_to_polyline(x, y, path, m):
    """Least squared distance from (x, y) to the polyline ``path[:m]``."""
    best = np.inf
    for v in range(m - 1):
        ax, ay = path[v, 0], path[v, 1]
        abx, aby = path[v + 1, 0] - ax, path[v + 1, 1] - ay
        d2 = _seg_d2(x - ax, y - ay, abx, aby, max(abx * abx + aby * aby, EPS * EPS))
        if d2 < best:
            best = d2
    return best


@njit(cache=True, inline="always")
def _least_to_segment(points, ax, ay, bx, by, cap):
    """Least distance from the rows of ``points`` (N x 2) to the segment a-b, or ``cap`` if that is less
    (the points outside the segment's box grown by ``cap`` are skipped)."""
    abx, aby = bx - ax, by - ay
    l2 = max(abx * abx + aby * aby, EPS * EPS)
    lox, hix = min(ax, bx) - cap, max(ax, bx) + cap
    loy, hiy = min(ay, by) - cap, max(ay, by) + cap
    best = cap * cap
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if x < lox or x > hix or y < loy or y > hiy:
            continue
        d2 = _seg_d2(x - ax, y - ay, abx, aby, l2)
        if d2 < best:
            best = d2
    return math.sqrt(best)


@njit(cache=True)
def pursuit_point(all_points, path, clearance, bisections):
    """``common.pursuit_point`` (``path``: M >= 2 rows); returns (x, y). Only the points within the
    clearance of the path's box can count: those are copied out first."""
    m = path.shape[0]
    ox, oy = path[0, 0], path[0, 1]
    lox, loy, hix, hiy = ox, oy, ox, oy
    for v in range(1, m):
        lox, hix = min(lox, path[v, 0]), max(hix, path[v, 0])
        loy, hiy = min(loy, path[v, 1]), max(hiy, path[v, 1])
    lox, loy, hix, hiy = lox - clearance, loy - clearance, hix + clearance, hiy + clearance
    points = np.empty_like(all_points)
    n = 0
    for i in range(all_points.shape[0]):
        x, y = all_points[i, 0], all_points[i, 1]
        if x > lox and x < hix and y > loy and y < hiy:
            points[n, 0], points[n, 1] = x, y
            n += 1
    points = points[:n]
    kept = clearance                 # min(clearance, the least distance of a point to the path so far)
    for k in range(1, m):
        ax, ay, bx, by = path[k - 1, 0], path[k - 1, 1], path[k, 0], path[k, 1]
        along = _least_to_segment(points, ax, ay, bx, by, kept)
        need = along - SLACK
        if _least_to_segment(points, ox, oy, bx, by, need) >= need:
            kept = along
            continue
        lo, hi = 0.0, 1.0            # the chord to a clears (k = 1: a is the robot), to b does not
        for _ in range(bisections):
            mid = 0.5 * (lo + hi)
            qx, qy = ax + mid * (bx - ax), ay + mid * (by - ay)
            need = _least_to_segment(points, ax, ay, qx, qy, kept) - SLACK
            if _least_to_segment(points, ox, oy, qx, qy, need) >= need:
                lo = mid
            else:
                hi = mid
        return ax + lo * (bx - ax), ay + lo * (by - ay)
    return path[m - 1, 0], path[m - 1, 1]


@njit(cache=True)
def _hold_around(need, floor, dist, preferred):
    for i in range(len(need)):
        if dist[i] < preferred:
            v = dist[i] - SLACK
            if floor[i] > v:
                v = floor[i]
            if v < need[i]:
                need[i] = v


@njit(cache=True)
def polyline_blocks(px, py, pr, path, clearance):
    """True if a point comes closer to the polyline than min(clearance, its range - 1e-3) - SLACK: the
    final check of the adjusted path against every point ; only points within the clearance of the path's bounding
    box can fail it, the others are skipped."""
    m = path.shape[0]
    lox, loy = path[0, 0], path[0, 1]
    hix, hiy = lox, loy
    for v in range(1, m):
        lox, hix = min(lox, path[v, 0]), max(hix, path[v, 0])
        loy, hiy = min(loy, path[v, 1]), max(hiy, path[v, 1])
    lox, loy, hix, hiy = lox - clearance, loy - clearance, hix + clearance, hiy + clearance
    for i in range(len(px)):
        x, y = px[i], py[i]
        if not (x > lox and x < hix and y > loy and y < hiy):
            continue
        best = _min_d2_to_polyline(x, y, path, m)
        if math.sqrt(best) < min(clearance, pr[i] - 1e-3) - SLACK:
            return True
    return False


@njit(cache=True)
def adjust_path(gx, gy, px, py, pr, preferred, minimum, radius, diameter, own_obstacle, iterations):
    """``fstm.adjust_path`` on the points (px, py) with ranges pr. Returns (status, bends, path M x 2,
    info: the numbers the failure message names)."""
    info = np.zeros(3)
    corridor = 2.0 * preferred + diameter
    l2 = gx * gx + gy * gy
    n_all = len(px)
    line = np.empty(n_all)
    inside = 0
    for i in range(n_all):
        if l2 <= EPS * EPS:
            line[i] = math.hypot(px[i], py[i])
        else:
            line[i] = _seg_dist(px[i], py[i], 0.0, 0.0, gx, gy, l2)
        inside += line[i] <= corridor
    straight = np.empty((2, 2))
    straight[0, 0], straight[0, 1], straight[1, 0], straight[1, 1] = 0.0, 0.0, gx, gy
    if inside == 0:
        return OK, 0, straight, info
    x, y, d, r = np.empty(inside), np.empty(inside), np.empty(inside), np.empty(inside)
    m = 0
    for i in range(n_all):
        if line[i] <= corridor:
            x[m], y[m], d[m], r[m] = px[i], py[i], line[i], pr[i]
            m += 1
    n = inside
    need, floor = np.empty(n), np.empty(n)
    now = r[0]
    for i in range(1, n):
        if r[i] < now:
            now = r[i]
    for i in range(n):
        need[i] = min(preferred, r[i] - 1e-3)
        if now < preferred:
            ramp = now - 1e-3 + (r[i] - now) * (preferred - now) / diameter
            need[i] = min(need[i], max(ramp, min(minimum, now - 1e-3)))
        floor[i] = min(minimum, need[i])
    dist = np.empty(n)
    for i in range(n):
        dist[i] = math.hypot(x[i] - gx, y[i] - gy)
        if dist[i] < floor[i] - 1e-9:
            return GOAL_INSIDE, 0, straight, info
    _hold_around(need, floor, dist, preferred)

    # vertices (append-only) and, per vertex, the next one along the path (-1 at G)
    cap = iterations + 2
    vx, vy, following = np.empty(cap), np.empty(cap), np.full(cap, -1, np.int64)
    vx[0], vy[0], vx[1], vy[1], following[0] = 0.0, 0.0, gx, gy, 1
    nv = 2
    seg = np.zeros(n, np.int64)
    own2 = own_obstacle * own_obstacle
    band_far = 2.0 * preferred
    on_seg = np.empty(n, np.int64)
    offset = np.empty(n)
    for bends in range(iterations + 1):
        k, worst = 0, need[0] - d[0]
        for i in range(1, n):
            if need[i] - d[i] > worst:
                k, worst = i, need[i] - d[i]
        if worst <= SLACK:
            path = np.empty((nv, 2))
            v, row = 0, 0
            while v >= 0:
                path[row, 0], path[row, 1] = vx[v], vy[v]
                row += 1
                v = following[v]
            if polyline_blocks(px, py, pr, path, minimum):
                return LEFT_REGION, bends, path, info
            return OK, bends, path, info
        if bends == iterations:
            break
        s = seg[k]
        ax, ay, bx, by = vx[s], vy[s], vx[following[s]], vy[following[s]]
        ux, uy = bx - ax, by - ay
        length = math.hypot(ux, uy)
        if length > EPS:
            ux, uy = ux / length, uy / length
        else:
            ux, uy = 1.0, 0.0
        nx, ny = -uy, ux
        # P_col and the side to bend to; "through" an obstacle: round it on the cheaper side
        no = 0
        for i in range(n):
            if need[i] - d[i] > 0.0 and seg[i] == s:
                on_seg[no] = i
                offset[no] = (x[i] - ax) * nx + (y[i] - ay) * ny
                no += 1
        mine = (x[k] - ax) * nx + (y[k] - ay) * ny
        if mine >= 0.0:
            cx, cy, sign = -nx, -ny, -1.0
        else:
            cx, cy, sign = nx, ny, 1.0
        through = False
        for q in range(no):
            if offset[q] * sign > 0.0:
                i = on_seg[q]
                ex, ey = x[i] - x[k], y[i] - y[k]
                if ex * ex + ey * ey < own2:
                    through = True
                    break
        if through:
            ql, lmax = 0, offset[0] + need[on_seg[0]]
            qr, rmax = 0, -offset[0] + need[on_seg[0]]
            for q in range(1, no):
                lv = offset[q] + need[on_seg[q]]
                rv = -offset[q] + need[on_seg[q]]
                if lv > lmax:
                    ql, lmax = q, lv
                if rv > rmax:
                    qr, rmax = q, rv
            if lmax <= rmax:
                cx, cy, k = nx, ny, on_seg[ql]
            else:
                cx, cy, k = -nx, -ny, on_seg[qr]
        colx, coly = x[k], y[k]
        # P_count: nearest across the path on the perpendicular through P_col, not of its obstacle
        j, jover = -1, 0.0
        for i in range(n):
            rx, ry = x[i] - colx, y[i] - coly
            over = rx * cx + ry * cy
            if (over > 0.0 and abs(rx * ux + ry * uy) <= radius and over <= band_far
                    and rx * rx + ry * ry >= own2):
                if j < 0 or over < jover:
                    j, jover = i, over
        if j >= 0:
            half = 0.5 * math.hypot(x[j] - colx, y[j] - coly)
            if half < floor[k] - 1e-9 or half < floor[j] - 1e-9:
                info[0], info[1], info[2] = 2 * half, colx, coly
                return PASSAGE, bends, straight, info
            wx, wy = (colx + x[j]) / 2.0, (coly + y[j]) / 2.0
            if half < preferred + SLACK:
                for i in range(n):
                    dist[i] = math.hypot(x[i] - wx, y[i] - wy)
                _hold_around(need, floor, dist, preferred)
        else:
            shift = -np.inf
            for q in range(no):
                i = on_seg[q]
                if abs((x[i] - colx) * ux + (y[i] - coly) * uy) <= diameter:
                    v = (x[i] - ax) * cx + (y[i] - ay) * cy + need[i]
                    if v > shift:
                        shift = v
            shift = shift + SLACK
            along = (colx - ax) * ux + (coly - ay) * uy
            alt = (colx - ax) * cx + (coly - ay) * cy + preferred
            out = alt if alt > shift else shift
            wx, wy = ax + ux * along + cx * out, ay + uy * along + cy * out
        if min(math.hypot(ax - wx, ay - wy), math.hypot(bx - wx, by - wy)) < 1e-3:
            if d[k] < floor[k] - SLACK:
                info[1], info[2] = colx, coly
                return CANNOT_CLEAR, bends, straight, info
            need[k] = min(need[k], d[k])
            continue
        w = nv
        vx[w], vy[w] = wx, wy
        following[w] = following[s]
        following[s] = w
        nv += 1
        abx, aby, cbx, cby = wx - ax, wy - ay, bx - wx, by - wy
        l2a, l2b = abx * abx + aby * aby, cbx * cbx + cby * cby
        for i in range(n):
            h0 = _seg_dist(x[i], y[i], ax, ay, abx, aby, l2a)
            h1 = _seg_dist(x[i], y[i], wx, wy, cbx, cby, l2b)
            best = h1 if h1 < h0 else h0
            if seg[i] == s or best < d[i]:
                d[i] = best
                seg[i] = s if h0 <= h1 else w
    return NO_PATH, iterations, straight, info


@njit(cache=True)
def blocked_at(points, check, clearance, horizon):
    """GTM's check: the range of the nearest point closer than min(clearance, its distance to the
    robot - 1e-3) to the polyline ``check`` (which starts at the robot), within ``horizon`` + clearance
    of the robot and the clearance of the polyline's bounding box; inf if none."""
    m = check.shape[0]
    lox, loy = check[0, 0], check[0, 1]
    hix, hiy = lox, loy
    for v in range(1, m):
        lox, hix = min(lox, check[v, 0]), max(hix, check[v, 0])
        loy, hiy = min(loy, check[v, 1]), max(hiy, check[v, 1])
    lox, loy, hix, hiy = lox - clearance, loy - clearance, hix + clearance, hiy + clearance
    nearest = np.inf
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if not (x > lox and x < hix and y > loy and y < hiy):
            continue
        rng = math.hypot(x, y)
        if not rng <= horizon + clearance:
            continue
        best = _min_d2_to_polyline(x, y, check, m)
        to_robot = math.hypot(x - check[0, 0], y - check[0, 1])
        if math.sqrt(best) < min(clearance, to_robot - 1e-3) and rng < nearest:
            nearest = rng
    return nearest


@njit(cache=True)
def finite_rows(points):
    """The rows of an N x 2 array whose two coordinates are finite, in order (a new array)."""
    n = 0
    for i in range(points.shape[0]):
        n += math.isfinite(points[i, 0]) and math.isfinite(points[i, 1])
    out = np.empty((n, 2))
    n = 0
    for i in range(points.shape[0]):
        if math.isfinite(points[i, 0]) and math.isfinite(points[i, 1]):
            out[n, 0], out[n, 1] = points[i, 0], points[i, 1]
            n += 1
    return out


@njit(cache=True)
def front_distance(points, half, body, horizon):
    """``common.front_distance`` on an N x 2 array: how far the robot drives straight before touching
    a point of the strip ``2 half`` wide ahead (``body`` = max(0, radius - half)); ``horizon`` if none."""
    found, nearest = False, 0.0
    for i in range(points.shape[0]):
        x, y = points[i, 0], points[i, 1]
        if x > 0.0 and abs(y) < half:
            along = x - math.sqrt(max(half * half - y * y, 0.0))
            if not found or along < nearest:
                found, nearest = True, along
    if not found:
        return horizon
    return max(0.0, min(horizon, nearest - body))


@njit(cache=True)
def project_on(xy, lo, hi, px, py):
    """``gtm.PlanTracker.project``'s search: the segment of ``xy[lo:hi + 1]`` nearest to (px, py)
    (the first of equals), as (its index from lo, t along it, its squared length, the distance)."""
    best, bt, bl2, bd = 0, 0.0, 0.0, np.inf
    for k in range(hi - lo):
        ax, ay = xy[lo + k, 0], xy[lo + k, 1]
        abx, aby = xy[lo + k + 1, 0] - ax, xy[lo + k + 1, 1] - ay
        l2 = max(abx * abx + aby * aby, EPS * EPS)
        t = ((px - ax) * abx + (py - ay) * aby) / l2
        t = 0.0 if t < 0.0 else (1.0 if t > 1.0 else t)
        d = math.hypot(ax + t * abx - px, ay + t * aby - py)
        if k == 0 or d < bd:
            best, bt, bl2, bd = k, t, l2, d
    return best, bt, bl2, bd


@njit(cache=True)
def linked_extent(points, ax, ay, ux, uy, horizon, link):
    """``cfm.wall_length``: the extent along the unit (ux, uy) of the points within ``horizon`` of the
    anchor (ax, ay) linked to the nearest of them (the first of equals) by steps shorter than ``link``; 0
    with fewer than two such points. Coordinates are taken relative to the anchor first, as the
    definition reads."""
    n = len(points)
    rx, ry = np.empty(n), np.empty(n)
    m, seed, best = 0, 0, np.inf
    h2 = horizon * horizon
    for i in range(n):
        x, y = points[i, 0] - ax, points[i, 1] - ay
        d2 = x * x + y * y
        if d2 <= h2:
            if d2 < best:
                seed, best = m, d2
            rx[m], ry[m] = x, y
            m += 1
    if m < 2:
        return 0.0
    l2 = link * link
    part = np.zeros(m, np.bool_)
    stack = np.empty(m, np.int64)
    part[seed], stack[0], top = True, seed, 1
    lo, hi = np.inf, -np.inf
    while top > 0:                       # flood fill from the seed over links shorter than ``link``
        top -= 1
        i = stack[top]
        s = rx[i] * ux + ry[i] * uy
        lo, hi = min(lo, s), max(hi, s)
        for j in range(m):
            if not part[j]:
                dx, dy = rx[i] - rx[j], ry[i] - ry[j]
                if dx * dx + dy * dy < l2:
                    part[j] = True
                    stack[top] = j
                    top += 1
    return hi - lo


@njit(cache=True)
def lateral_nearest(points, lat_min, lat_max, horizon):
    """``cfm._passage``'s P_i and P_j: of the points at a bearing whose magnitude is in [lat_min, lat_max]
    and within ``horizon`` of the origin, the nearest on the left (y > 0) and on the right (y < 0) (the
    first of equals). Returns (i, j, r_i, r_j); -1 where a side has none."""
    i, j, ri, rj = -1, -1, np.inf, np.inf
    for k in range(len(points)):
        x, y = points[k, 0], points[k, 1]
        r = math.hypot(x, y)
        if r > horizon or y == 0.0:
            continue
        b = abs(math.atan2(y, x))
        if b < lat_min or b > lat_max:
            continue
        if y > 0.0:
            if r < ri:
                i, ri = k, r
        elif r < rj:
            j, rj = k, r
    return i, j, ri, rj


#: every compiled kernel; ``k.py_func`` is its reference (the same source, interpreted)
KERNELS = (nearest_per_bin, nearest_ahead, gap_positions, polyline_blocks, adjust_path, blocked_at, finite_rows, front_distance,
           project_on, linked_extent, lateral_nearest, pursuit_point)

_warm = False


def warm_up() -> None:
    """Compile (or load from the cache) every kernel with the argument types the cycle passes; once per
    process (about 0.5 s from the cache, several seconds the first time on a machine)."""
    global _warm
    if _warm:
        return
    footprint.warm_up()            # the footprint's inside test and rollout, which the cycle's checks call
    xy = np.array([[1.0, 0.1], [1.2, -0.3], [0.8, 0.5], [1.5, 0.0]])
    x, y = np.ascontiguousarray(xy[:, 0]), np.ascontiguousarray(xy[:, 1])
    r = np.hypot(x, y)
    bins, keep, b = nearest_per_bin(x, y, r, 3.0, 0.05, 360)
    nearest_ahead(finite_rows(xy))
    gap_positions(x[keep], y[keep], b, r[keep], bins, 360, 0.0, 0.55, 1.2, 0.37, True)
    adjust_path(2.0, 0.0, x, y, r, 0.35, 0.27, 0.25, 0.5, 0.55, 12)
    polyline_blocks(x, y, r, np.array([[0.0, 0.0], [2.0, 0.0]]), 0.27)
    blocked_at(finite_rows(xy), np.array([[0.0, 0.0], [2.0, 0.0]]), 0.27, 2.0)
    front_distance(finite_rows(xy), 0.25, 0.0, 3.0)
    project_on(finite_rows(xy), 0, 3, 0.5, 0.1)
    linked_extent(finite_rows(xy), 1.0, 0.1, 0.0, 1.0, 1.0, 0.55)
    lateral_nearest(finite_rows(xy), 0.78, 2.36, 1.2)
    pursuit_point(finite_rows(xy), np.array([[0.0, 0.0], [1.0, 0.3], [2.0, 0.0]]), 0.35, 8)
    _warm = True
