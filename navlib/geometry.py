"""Planar geometry shared by the simulator, the planner and the plots (pure numpy)."""

from __future__ import annotations

import math

import numpy as np


def wrap(a):
    """Angle(s) wrapped to (-pi, pi]."""
    return np.arctan2(np.sin(a), np.cos(a))


def rot(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def to_frame(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """World points -> the frame of ``pose`` (x forward, y left)."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    d = np.asarray(points, dtype=np.float64) - (x, y)
    return np.column_stack((c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1]))


def from_frame(points: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Points in the frame of ``pose`` -> world."""
    x, y, yaw = pose
    c, s = math.cos(yaw), math.sin(yaw)
    p = np.asarray(points, dtype=np.float64)
    return np.column_stack((c * p[:, 0] - s * p[:, 1] + x, s * p[:, 0] + c * p[:, 1] + y))


def compose(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose ``b`` given in the frame of ``a`` -> world."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return (a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], float(wrap(a[2] + b[2])))


def relative(a: tuple[float, float, float], b: tuple[float, float, float]) -> tuple[float, float, float]:
    """Pose ``b`` expressed in the frame of pose ``a`` (both in the same world frame)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return (c * dx + s * dy, -s * dx + c * dy, float(wrap(b[2] - a[2])))


def arc_step(pose: tuple[float, float, float], v: float, w: float, dt: float) -> tuple[float, float, float]:
    """Exact unicycle motion over dt at constant (v, w): an arc, or a straight line when w is 0."""
    x, y, yaw = pose
    if abs(w) < 1e-9:
        return (x + v * dt * math.cos(yaw), y + v * dt * math.sin(yaw), yaw)
    yaw2 = yaw + w * dt
    r = v / w
    return (x + r * (math.sin(yaw2) - math.sin(yaw)), y - r * (math.cos(yaw2) - math.cos(yaw)),
            math.atan2(math.sin(yaw2), math.cos(yaw2)))


def box_corners(cx: float, cy: float, sx: float, sy: float, yaw: float) -> np.ndarray:
    half = np.array([[sx, sy], [-sx, sy], [-sx, -sy], [sx, -sy]]) / 2.0
    return half @ rot(yaw).T + (cx, cy)


def segment_box(x0: float, y0: float, x1: float, y1: float, thickness: float) -> tuple[float, ...]:
    """A wall from (x0, y0) to (x1, y1) as a box (cx, cy, sx, sy, yaw); thickness centred on the line."""
    length = math.hypot(x1 - x0, y1 - y0)
    return ((x0 + x1) / 2, (y0 + y1) / 2, length + thickness, thickness, math.atan2(y1 - y0, x1 - x0))


def path_length(xy: np.ndarray) -> float:
    xy = np.asarray(xy, dtype=np.float64)
    return float(np.hypot(*np.diff(xy, axis=0).T).sum()) if len(xy) > 1 else 0.0
