"""The local grid map of Kang et al. (2008), Tables 1 and 2, as a pure core (numpy; no Zenoh, no clock).

The map is a set of occupied points around the robot, one per cell of ``cfg.resolution``, inside a square
window of side ``cfg.size`` centred on the robot. Each cycle (:meth:`LocalMapCore.process`):

1. **Update step (Table 1).** Every stored point is moved from the robot frame at pose mu_{t-1} to the
   robot frame at mu_t *through the global (odom) frame*. We keep the points in the odom frame itself and
   express them in the current base frame on output: the same transform as Table 1, but done once per
   output instead of composed cycle after cycle, so cell rounding never accumulates and a slowly moving
   robot does not drag its remembered obstacles along with it.
2. **Clearing.** A stored point the new scan sees *through* (its beam returned farther than the point by
   more than ``cfg.clear_margin``, or returned nothing within ``range_max``) is gone: a person who walked
   away stops being a wall. Points outside the laser's field of view are not touched by this, which is
   the point of the map: obstacles beside or behind the robot stay known over the whole 360 deg (Fig. 1).
3. **Fading.** A point not re-seen for ``cfg.memory`` seconds (by message stamps) is dropped, so memory
   outside the view does not last for ever.
4. **Renew step (Table 2).** The valid returns of the new scan are added (finite, ``range_min <= r <
   range_max``; NaN, inf, short and max-range readings are not obstacles), each replacing the older point
   of its cell and marked as seen now.
5. **Window.** Points farther than ``size / 2`` from the robot along either base axis are dropped.

Frames: odom poses are (x, y, yaw) in the odom frame; the laser's pose in the base frame is
``sensor_pose``; output points are in the base frame of the last odom pose (x forward, y left).
"""

from __future__ import annotations

import math

import numpy as np

from services.runtime.config import LocalMapConfig, RobotConfig

from .kernels import cycle, warm_up


class LocalMapCore:
    """Egocentric occupied-point map. Not thread-safe (the runtime calls it from one thread)."""

    def __init__(self, cfg: LocalMapConfig, robot: RobotConfig):
        self.cfg = cfg
        self.robot = robot
        warm_up()                  # compiled (or loaded from numba's cache) now, not on the first scan
        self.reset()

    def reset(self) -> None:
        """Forget everything (also done when stamps go backwards: a restarted or replayed source)."""
        self._odom_xy = np.empty((0, 2), np.float64)   # stored points, odom frame (exact, not rounded)
        self._keys = np.empty(0, np.int64)             # their cell keys in the odom frame
        self._seen = np.empty(0, np.float64)           # stamp each point was last seen by the laser
        self._stamp: float | None = None
        self._pose: tuple[float, float, float] | None = None
        self._base = np.empty((0, 2), np.float32)
        self._ages = np.empty(0, np.float32)
        self.cleared_last = 0                          # points seen through in the last cycle
        self.faded_last = 0                            # points dropped by memory in the last cycle

    # --- the cycle -------------------------------------------------------------------------------------
    def process(self, stamp: float, odom_pose: tuple[float, float, float], ranges: np.ndarray,
                angles: np.ndarray, range_min: float, range_max: float,
                sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)) -> None:
        """Update (move stored points to ``odom_pose``), clear seen-through points, fade points older than
        ``cfg.memory``, renew with the valid scan points, crop to the window.

        ``ranges[i]`` is the return at bearing ``angles[i]`` (radians, laser frame, increasing)."""
        ranges = np.ascontiguousarray(ranges, dtype=np.float64)
        angles = np.ascontiguousarray(angles, dtype=np.float64)
        if ranges.shape != angles.shape or ranges.ndim != 1:
            raise ValueError(f"local map: ranges {ranges.shape} and angles {angles.shape} must be equal 1-D")
        if not (math.isfinite(stamp) and all(math.isfinite(v) for v in odom_pose)):
            raise ValueError(f"local map: stamp {stamp} and odom pose {odom_pose} must be finite")
        if self._stamp is not None and stamp < self._stamp:
            self.reset()
        self._stamp = float(stamp)
        self._pose = (float(odom_pose[0]), float(odom_pose[1]), float(odom_pose[2]))

        x, y, yaw = self._pose
        lx, ly, lyaw = (float(v) for v in sensor_pose)
        c = self.cfg
        (self._odom_xy, self._keys, self._seen, self._base, self._ages, self.cleared_last,
         self.faded_last) = cycle(self._odom_xy, self._keys, self._seen, self._stamp, x, y, yaw, lx, ly, lyaw,
                                  ranges, angles, float(range_min), float(range_max), float(c.memory),
                                  float(c.clear_margin), bool(c.clear_on_max_range), float(c.resolution),
                                  c.size / 2.0)

    # --- outputs ---------------------------------------------------------------------------------------
    def points(self) -> np.ndarray:
        """Occupied points, float32 N x 2, in the base frame of the last odom pose, within ``size/2``."""
        return self._base

    def ages(self) -> np.ndarray:
        """Seconds (by stamps) since each point of :meth:`points` was last seen by the laser."""
        return self._ages

    @property
    def stamp(self) -> float | None:
        return self._stamp

    @property
    def pose(self) -> tuple[float, float, float] | None:
        """The odom pose the current points are expressed at."""
        return self._pose

    def __len__(self) -> int:
        return len(self._base)
