"""What one laser scan proves free: the beam nearest a bearing, and whether a point is seen through.

A point (in the laser's frame) is *seen through* by a scan when the beam nearest its bearing proves the
space free beyond it by ``clear_margin``: the beam's return is farther than the point's range plus the
margin, or (``clear_on_max_range``) the beam had no return (inf) and the point lies within ``range_max``.
NaN and returns below ``range_min`` prove nothing. A point outside the field of view is not seen through.

The local map clears its stored points with this rule, and the planner's learned layer its cells: one
rule, so what the robot's local map forgets, the planner forgets too. ``scan_points`` is the other half:
what a scan hits, as points (the collision monitor's and the learned layer's). Compiled by numba (``cache=True``);
``fn.py_func`` is the same code uncompiled, which the tests run too.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

_TWO_PI = 2.0 * math.pi


@njit(cache=True)
def _fmod_pos(a: float, b: float) -> float:
    """``np.mod(a, b)`` for b > 0: the remainder with the sign of b (+0.0 for an exact multiple)."""
    m = np.fmod(a, b)
    if m < 0.0:
        m += b
    elif m == 0.0:
        m = 0.0
    return m


@njit(cache=True)
def beam_geometry(angles):
    """(kind, a0, step, lo, hi): kind 0 one beam, 1 uniform spacing, 2 irregular, 3 uniform full circle."""
    n = angles.shape[0]
    a0 = angles[0]
    if n == 1:
        return 0, a0, 0.0, 0.0, 0.0
    step = (angles[n - 1] - a0) / (n - 1)
    uniform = step > 0.0
    if uniform:
        worst = 0.0
        for i in range(n - 1):
            d = abs((angles[i + 1] - angles[i]) - step)
            if d > worst:
                worst = d
        uniform = worst <= 1e-6 * max(1.0, abs(step)) + 1e-9
    if uniform:
        return (3 if step * n >= _TWO_PI - 1e-9 else 1), a0, step, 0.0, 0.0
    lo = a0 - (angles[1] - a0) / 2.0
    hi = angles[n - 1] + (angles[n - 1] - angles[n - 2]) / 2.0
    return 2, a0, step, lo, hi


@njit(cache=True)
def beam_index(bearing, angles, kind, a0, step, lo, hi):
    """Index of the beam nearest to ``bearing``, or -1 outside the scan's field of view (half a beam
    spacing of slack at both ends)."""
    n = angles.shape[0]
    if kind == 0:
        d = bearing - a0
        return 0 if abs(math.atan2(math.sin(d), math.cos(d))) < 1e-3 else -1
    if kind == 1 or kind == 3:
        rel = _fmod_pos(bearing - a0 + step / 2.0, _TWO_PI) - step / 2.0
        idx = np.int64(np.rint(rel / step))
        if kind == 3:
            return idx % n
        return idx if 0 <= idx < n else -1
    rel = _fmod_pos(bearing - lo, _TWO_PI) + lo                   # bearing in [lo, lo + 2 pi)
    if rel > hi:
        return -1
    j = min(max(np.searchsorted(angles, rel), 1), n - 1)
    return j - 1 if rel - angles[j - 1] < angles[j] - rel else j


@njit(cache=True)
def free_ranges(ranges, range_min, range_max, clear_on_max_range):
    """How far each beam proves the space free: its return (capped at ``range_max``), ``range_max`` for
    a beam with no return (inf) when ``clear_on_max_range``, else 0 (NaN, below ``range_min``, or a max-
    range reading that may be a dropout)."""
    n = ranges.shape[0]
    free = np.empty(n)
    for j in range(n):
        r = ranges[j]
        f = min(r, range_max) if (math.isfinite(r) and r >= range_min) else 0.0
        if clear_on_max_range:
            if r == np.inf:
                f = range_max
        elif r >= range_max:
            f = 0.0
        free[j] = f
    return free


@njit(cache=True)
def seen_through(px, py, ranges, angles, range_min, range_max, clear_margin, clear_on_max_range):
    """Per point (``px``, ``py`` in the laser frame): whether this scan sees through it (module docstring)."""
    m = px.shape[0]
    out = np.zeros(m, np.bool_)
    if m == 0 or ranges.shape[0] == 0:
        return out
    free = free_ranges(ranges, range_min, range_max, clear_on_max_range)
    kind, a0, step, lo, hi = beam_geometry(angles)
    for i in range(m):
        b = beam_index(math.atan2(py[i], px[i]), angles, kind, a0, step, lo, hi)
        if b >= 0:
            r = math.hypot(px[i], py[i])
            out[i] = r >= range_min and r + clear_margin < free[b]
    return out


def scan_points(angles: np.ndarray, ranges: np.ndarray, range_min: float, range_max: float,
                sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> np.ndarray:
    """The returns of a scan (``ranges[i]`` at bearing ``angles[i]`` in the laser frame) as N x 2 points in
    the frame the laser's ``sensor_pose`` (x, y, yaw) is given in; no-returns (NaN, inf, below
    ``range_min``, at or above ``range_max``) dropped."""
    r = np.asarray(ranges, dtype=np.float64)
    a = np.asarray(angles, dtype=np.float64)
    ok = np.isfinite(r) & (r >= range_min) & (r < range_max)
    lx, ly, lyaw = sensor_pose
    return np.column_stack([lx + r[ok] * np.cos(a[ok] + lyaw), ly + r[ok] * np.sin(a[ok] + lyaw)])


def warm_up() -> None:
    """Compile the kernels (numba caches them on disk)."""
    angles = np.linspace(-1.0, 1.0, 5)
    ranges = np.array([1.0, np.inf, 2.0, np.nan, 0.5])
    seen_through(np.array([0.5]), np.array([0.0]), ranges, angles, 0.02, 5.6, 0.1, True)
