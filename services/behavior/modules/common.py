"""Geometry and the velocity law shared by the five modules (pure numpy).

Angles: the base frame is x forward, y left, counter-clockwise positive, so a bearing ``theta_base`` is 0
straight ahead. The paper measures directions in its laser's 0..180 deg frame, where 90 deg is straight
ahead: ``theta_paper = theta_base + 90 deg``. Differences of directions (all the paper's cost terms) are
the same in both frames except the ``|theta_i - 90|`` term, which is ``|theta_base_i|`` here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.runtime.config import BehaviorConfig, RobotConfig

EPS = 1e-6


def wrap(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def to_base(xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Map-frame points (N x 2) -> the base frame of ``pose``."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    dx, dy = xy[:, 0] - pose[0], xy[:, 1] - pose[1]
    return np.column_stack((c * dx + s * dy, -s * dx + c * dy))


def to_map(xy: np.ndarray, pose: tuple[float, float, float]) -> np.ndarray:
    """Base-frame points (N x 2) of ``pose`` -> the map frame."""
    c, s = math.cos(pose[2]), math.sin(pose[2])
    return np.column_stack((pose[0] + c * xy[:, 0] - s * xy[:, 1], pose[1] + s * xy[:, 0] + c * xy[:, 1]))


def polyline_distance(points: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point (N x 2) to the polyline ``path`` (M x 2, M >= 1) and the index of the
    nearest segment (segment k joins path[k] and path[k+1])."""
    if len(points) == 0:
        return np.empty(0), np.empty(0, np.int64)
    if len(path) == 1:
        return np.hypot(points[:, 0] - path[0, 0], points[:, 1] - path[0, 1]), np.zeros(len(points), np.int64)
    a = path[:-1]
    ab = path[1:] - a
    len2 = np.maximum((ab * ab).sum(axis=1), EPS * EPS)
    ax = points[:, 0, None] - a[None, :, 0]
    ay = points[:, 1, None] - a[None, :, 1]
    t = np.clip((ax * ab[None, :, 0] + ay * ab[None, :, 1]) / len2[None, :], 0.0, 1.0)
    ex = ax - t * ab[None, :, 0]
    ey = ay - t * ab[None, :, 1]
    d2 = ex * ex + ey * ey
    seg = d2.argmin(axis=1)
    return np.sqrt(d2[np.arange(len(points)), seg]), seg


def front_distance(points: np.ndarray, robot: RobotConfig, width: float, horizon: float = math.inf) -> float:
    """The paper's "front distance": how far the robot can drive straight ahead before its edge touches
    a point of the strip ``width`` wide ahead of it (exact for a circle of diameter ``width``).
    ``horizon`` (a cap) when nothing is there."""
    half = width / 2.0
    sel = (points[:, 0] > 0.0) & (np.abs(points[:, 1]) < half)
    if not sel.any():
        return float(horizon)
    p = points[sel]
    along = p[:, 0] - np.sqrt(np.maximum(half * half - p[:, 1] ** 2, 0.0))
    # a point inside the footprint already gives 0; width may exceed the diameter, never count the body
    return float(max(0.0, min(horizon, along.min() - max(0.0, robot.radius - half))))


@dataclass(frozen=True)
class Command:
    linear: float
    angular: float


STOP = Command(0.0, 0.0)


def drive_to(target: tuple[float, float] | np.ndarray, front: float, cfg: BehaviorConfig,
             robot: RobotConfig) -> Command:
    """The paper's motion law: v from the front distance (zero at ``stop_distance``, full beyond
    ``slow_distance``, linear between), w toward the (sub)goal. Large heading errors turn on the spot;
    v also falls with cos(heading error) so the robot does not sweep wide arcs."""
    err = math.atan2(float(target[1]), float(target[0]))
    w = max(-robot.max_angular, min(robot.max_angular, cfg.heading_gain * err))
    if abs(err) > cfg.turn_in_place:
        return Command(0.0, w)
    scale = (front - cfg.stop_distance) / (cfg.slow_distance - cfg.stop_distance)
    v = robot.max_linear * max(0.0, min(1.0, scale)) * max(0.0, math.cos(err))
    return Command(max(robot.min_linear, min(robot.max_linear, v)), w)


def clearances(cfg: BehaviorConfig, robot: RobotConfig) -> tuple[float, float]:
    """(preferred, minimum) distance from the robot's centre to any point along a path."""
    return robot.radius + cfg.safety_margin, robot.radius + cfg.min_margin
