"""The localizer's hot loops, compiled with numba: every beam endpoint of every particle looked up in
the likelihood field (the distance map of ``core.LikelihoodField``), and one scan counted into the map's
unknown cells (``count_scan``, for ``LikelihoodField.learn``).

Why compiled: one update is particles x beams lookups (3000 x 60 = 180 000 at the start of a global
search), each a rotation, a bilinear interpolation and four reads. As numpy that is some 15 temporary
N x B arrays; the loop touches each value once. ``bench/bench_localizer.py`` measures both.

The same Python functions are the reference: ``endpoint_distances.py_func`` and ``count_scan.py_func``
are the uncompiled bodies, and ``tests/test_localizer.py`` checks that both give the same numbers.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit


@njit(cache=True)
def endpoint_distances(particles, bx, by, field, unknown, ox, oy, res, max_dist, out):  # pragma: no cover
    """``out[i, j]``: the likelihood field (distance to the nearest map obstacle, m, capped at
    ``max_dist``) at the end of beam j seen from particle i.

    particles: N x 3 (x, y, yaw) in the map frame; bx, by: B beam endpoints in the base frame;
    field: rows x cols distances sampled at cell centres (row 0 at ``oy``, column 0 at ``ox``);
    unknown: rows x cols, nonzero for the map's unknown cells; an endpoint whose nearest cell is unknown
    reads -1 (the caller decides: the map says nothing there). res: cell size. Endpoints off the map read
    ``max_dist`` (AMCL does the same)."""
    rows, cols = field.shape
    for i in range(particles.shape[0]):
        px, py, yaw = particles[i, 0], particles[i, 1], particles[i, 2]
        c, s = math.cos(yaw), math.sin(yaw)
        for j in range(bx.shape[0]):
            wx = px + c * bx[j] - s * by[j]
            wy = py + s * bx[j] + c * by[j]
            # continuous cell coordinates with cell centres at integers
            u = (wx - ox) / res - 0.5
            v = (wy - oy) / res - 0.5
            if not (u >= 0.0 and v >= 0.0 and u < cols - 1 and v < rows - 1):
                out[i, j] = max_dist
                continue
            c0 = int(u)
            r0 = int(v)
            fu = u - c0
            fv = v - r0
            if unknown[r0 + (1 if fv >= 0.5 else 0), c0 + (1 if fu >= 0.5 else 0)]:
                out[i, j] = -1.0
                continue
            d = ((1.0 - fu) * (1.0 - fv) * field[r0, c0] + fu * (1.0 - fv) * field[r0, c0 + 1]
                 + (1.0 - fu) * fv * field[r0 + 1, c0] + fu * fv * field[r0 + 1, c0 + 1])
            out[i, j] = d


@njit(cache=True)
def count_scan(lx, ly, ex, ey, ox, oy, res, unknown, occupied, scan_id, seen_hit, seen_miss, hits, misses,
               touched):  # pragma: no cover
    """One scan, seen from the laser at (lx, ly) with returns at (ex[i], ey[i]) (map frame), counted
    into the open cells (``unknown`` and not ``occupied``, both boolean grids): the cell of each return carried a quarter cell on along
    its beam gets a hit, every cell the beam crosses (sampled every half cell, up to three quarters of a
    cell before its end) a miss; a cell at most one of each per scan (``seen_hit`` / ``seen_miss`` hold
    the last ``scan_id`` that counted it). A beam that crosses a cell where ``occupied`` is nonzero
    counts nothing from there on: its return is that obstacle's, seen from a pose a little off, not
    something behind it. ``touched`` receives the flat indices of the cells hit; returns their number."""
    rows, cols = unknown.shape
    step = 0.5 * res
    n = 0
    for i in range(ex.shape[0]):
        dx, dy = ex[i] - lx, ey[i] - ly
        length = math.sqrt(dx * dx + dy * dy)
        if length <= 0.0:
            continue
        ux, uy = dx / length, dy / length
        blocked = False
        k = 1
        while k * step < length:
            c = int(math.floor((lx + k * step * ux - ox) / res))
            r = int(math.floor((ly + k * step * uy - oy) / res))
            crossed = k * step < length - 0.75 * res
            k += 1
            if not (0 <= r < rows and 0 <= c < cols):
                continue
            if occupied[r, c]:
                blocked = True
                break
            if crossed and unknown[r, c] and seen_miss[r, c] != scan_id:
                seen_miss[r, c] = scan_id
                misses[r, c] += 1
        if blocked:
            continue
        c = int(math.floor((ex[i] + 0.25 * res * ux - ox) / res))
        r = int(math.floor((ey[i] + 0.25 * res * uy - oy) / res))
        if 0 <= r < rows and 0 <= c < cols and unknown[r, c] and not occupied[r, c] and seen_hit[r, c] != scan_id:
            seen_hit[r, c] = scan_id
            hits[r, c] += 1
            touched[n] = r * cols + c
            n += 1
    return n


def warm_up() -> None:
    """Compile (or load from the cache) on tiny inputs of the types the filter uses."""
    field = np.zeros((3, 3), np.float64)
    out = np.empty((1, 1), np.float64)
    endpoint_distances(np.zeros((1, 3)), np.zeros(1), np.zeros(1), field, np.zeros((3, 3), np.uint8), 0.0, 0.0,
                       0.1, 2.0, out)
    counts = np.zeros((3, 3), np.int32)
    count_scan(0.05, 0.05, np.array([0.25]), np.array([0.05]), 0.0, 0.0, 0.1, np.ones((3, 3), bool),
               np.zeros((3, 3), bool), 1,
               counts.copy(), counts.copy(), counts.copy(), counts.copy(), np.zeros(1, np.int64))
