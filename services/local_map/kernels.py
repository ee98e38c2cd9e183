"""The local map's cycle as one numba kernel (``cycle``; ``cycle.py_func`` is the same code uncompiled).

The cycle runs on every scan, on the scan-to-command path: as numpy it was some sixty array operations
on a few hundred points (0.23 ms warm, about 0.9 ms in realtime where caches are cold between scans).
Here it is one pass per step over the points. The arithmetic is written to give numpy's answers to the
bit (``np.mod``'s float remainder, ``np.rint``'s halves to even, the stable sort ``np.unique`` uses for
``return_index``), so maps and trajectories are those of the numpy version this replaced. The steps
and their meaning are documented in ``core.py``; the tests hold the kernel to ``py_func`` and the core to
the paper's behaviour.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from navlib.beams import seen_through

KEY_OFFSET = 1 << 31          # cell indices are shifted by this so both halves of the key are positive


@njit(cache=True)
def cycle(odom_xy, keys, seen, stamp, x, y, yaw, lx, ly, lyaw, ranges, angles, range_min, range_max,
          memory, clear_margin, clear_on_max_range, resolution, half):
    """One cycle of the map (core.py steps 1-5) on the stored points ``odom_xy`` (odom frame), their cell
    ``keys`` and ``seen`` stamps, at odom pose (x, y, yaw) with the laser at (lx, ly, lyaw) in the base
    frame. Returns the new (odom_xy, keys, seen), the points in the base frame and their ages (float32),
    and the counts cleared and faded."""
    n_old = odom_xy.shape[0]
    n = ranges.shape[0]
    cy, sy = math.cos(yaw), math.sin(yaw)
    gyaw = yaw + lyaw                                   # laser frame -> odom frame
    gx, gy = x + cy * lx - sy * ly, y + sy * lx + cy * ly
    cg, sg = math.cos(gyaw), math.sin(gyaw)

    # 1-3: fade what was not seen within memory, clear what this scan sees through
    keep = np.empty(n_old, np.bool_)
    faded = 0
    for i in range(n_old):
        keep[i] = (stamp - seen[i]) <= memory
        if not keep[i]:
            faded += 1
    cleared = 0
    if n_old > 0 and n > 0:
        qx = np.empty(n_old)
        qy = np.empty(n_old)
        for i in range(n_old):                          # the stored points in the laser frame
            dx, dy = odom_xy[i, 0] - gx, odom_xy[i, 1] - gy
            qx[i], qy[i] = cg * dx + sg * dy, -sg * dx + cg * dy
        through = seen_through(qx, qy, ranges, angles, range_min, range_max, clear_margin, clear_on_max_range)
        for i in range(n_old):
            if through[i]:
                if keep[i]:
                    cleared += 1
                keep[i] = False

    # 4: renew with the valid returns, new points first so they win their cell
    valid = np.empty(n, np.bool_)
    n_new = 0
    for j in range(n):
        valid[j] = math.isfinite(ranges[j]) and range_min <= ranges[j] < range_max
        if valid[j]:
            n_new += 1
    n_kept = 0
    for i in range(n_old):
        if keep[i]:
            n_kept += 1
    total = n_new + n_kept
    xy = np.empty((total, 2))
    new_seen = np.empty(total)
    new_keys = np.empty(total, np.int64)
    k = 0
    for j in range(n):
        if valid[j]:
            r = ranges[j]
            a = angles[j] + gyaw
            px, py = gx + r * math.cos(a), gy + r * math.sin(a)
            xy[k, 0], xy[k, 1] = px, py
            new_seen[k] = stamp
            new_keys[k] = ((np.int64(math.floor(px / resolution)) + KEY_OFFSET) << 32) | \
                (np.int64(math.floor(py / resolution)) + KEY_OFFSET)
            k += 1
    for i in range(n_old):
        if keep[i]:
            xy[k, 0], xy[k, 1] = odom_xy[i, 0], odom_xy[i, 1]
            new_seen[k] = seen[i]
            new_keys[k] = keys[i]
            k += 1
    order = np.arange(total)
    if n_new > 0:                                       # one point per cell, in key order (np.unique's)
        perm = np.argsort(new_keys, kind="mergesort")
        m = 0
        for t in range(total):
            if t == 0 or new_keys[perm[t]] != new_keys[perm[t - 1]]:
                order[m] = perm[t]
                m += 1
        order = order[:m]

    # 5: the window around the robot, in the base frame
    m = order.shape[0]
    inside = np.empty(m, np.bool_)
    bx = np.empty(m)
    by = np.empty(m)
    count = 0
    for t in range(m):
        i = order[t]
        dx, dy = xy[i, 0] - x, xy[i, 1] - y
        bx[t], by[t] = cy * dx + sy * dy, -sy * dx + cy * dy
        inside[t] = abs(bx[t]) <= half and abs(by[t]) <= half
        if inside[t]:
            count += 1
    out_xy = np.empty((count, 2))
    out_keys = np.empty(count, np.int64)
    out_seen = np.empty(count)
    base = np.empty((count, 2), np.float32)
    ages = np.empty(count, np.float32)
    c = 0
    for t in range(m):
        if inside[t]:
            i = order[t]
            out_xy[c, 0], out_xy[c, 1] = xy[i, 0], xy[i, 1]
            out_keys[c] = new_keys[i]
            out_seen[c] = new_seen[i]
            base[c, 0], base[c, 1] = np.float32(bx[t]), np.float32(by[t])
            ages[c] = np.float32(stamp - new_seen[i])
            c += 1
    return out_xy, out_keys, out_seen, base, ages, cleared, faded


def warm_up() -> None:
    """Compile the kernel (numba caches it on disk); called when a core is built, never on a scan."""
    angles = np.linspace(-1.0, 1.0, 5)
    ranges = np.array([1.0, np.inf, 2.0, np.nan, 0.5])
    xy = np.zeros((1, 2))
    cycle(xy, np.zeros(1, np.int64), np.zeros(1), 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, ranges, angles, 0.02, 5.6,
          3.0, 0.1, True, 0.05, 3.0)
