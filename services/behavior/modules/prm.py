"""PRM, the Path Replanning Module: no gap in front, so the front obstacles become walls of the plan.

"If no gap between clusters exists in front of the robot on the local grid map, the robot regards every
obstacle in front of it as walls and registers them in the map. Then, the robot recomputes the path."
We send the local-map points in front (base x > 0) within ``register_range``, in the map frame, with the
robot's pose to the planner (``planner/replan``; the ``Replanner`` callable) and follow the path it
returns as the new global path. Replanning is not repeated more often than ``wait_retry`` (by stamps).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from navlib.geometry import from_frame
from services.runtime.config import BehaviorConfig


#: (robot map pose, obstacle points in the MAP frame N x 2) -> new path N x 3 (map frame) or None
Replanner = Callable[[tuple[float, float, float], np.ndarray], "np.ndarray | None"]


def front_obstacles(points: np.ndarray, pose: tuple[float, float, float], cfg: BehaviorConfig) -> np.ndarray:
    """The points PRM registers as walls: in front of the robot, within ``register_range``; map frame."""
    r = np.hypot(points[:, 0], points[:, 1])
    sel = (points[:, 0] > 0.0) & (r <= cfg.register_range)
    return from_frame(points[sel].astype(np.float64), pose).astype(np.float32)


def request_detour(replanner: Replanner | None, pose: tuple[float, float, float], points: np.ndarray,
                   cfg: BehaviorConfig) -> tuple[np.ndarray | None, str]:
    """Ask the planner for a detour. Returns (path N x 3 or None, why)."""
    obstacles = front_obstacles(points, pose, cfg)
    if replanner is None:
        return None, "no planner to ask for a detour"
    try:
        path = replanner(pose, obstacles)
    except Exception as exc:        # a timeout or a broken planner is "no detour now"; WM retries
        return None, f"planner failed ({exc.__class__.__name__}: {exc})"
    if path is None:
        return None, f"planner found no detour around {len(obstacles)} registered points"
    path = np.asarray(path, dtype=np.float64)
    if path.ndim != 2 or path.shape[1] < 2 or len(path) == 0 or not np.isfinite(path).all():
        return None, f"planner returned an unusable path of shape {path.shape}"
    if path.shape[1] == 2:
        path = np.column_stack((path, np.zeros(len(path))))
    return path, f"detour of {len(path)} poses around {len(obstacles)} registered points"
