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

_TWO_PI = 2.0 * math.pi
_KEY_OFFSET = 1 << 31          # cell indices are shifted by this so both halves of the key are positive


class LocalMapCore:
    """Egocentric occupied-point map. Not thread-safe (the runtime calls it from one thread)."""

    def __init__(self, cfg: LocalMapConfig, robot: RobotConfig):
        self.cfg = cfg
        self.robot = robot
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
        ranges = np.asarray(ranges, dtype=np.float64)
        angles = np.asarray(angles, dtype=np.float64)
        if ranges.shape != angles.shape or ranges.ndim != 1:
            raise ValueError(f"local map: ranges {ranges.shape} and angles {angles.shape} must be equal 1-D")
        if not (math.isfinite(stamp) and all(math.isfinite(v) for v in odom_pose)):
            raise ValueError(f"local map: stamp {stamp} and odom pose {odom_pose} must be finite")
        if self._stamp is not None and stamp < self._stamp:
            self.reset()
        self._stamp = float(stamp)
        self._pose = (float(odom_pose[0]), float(odom_pose[1]), float(odom_pose[2]))

        x, y, yaw = self._pose
        cy, sy = math.cos(yaw), math.sin(yaw)
        lx, ly, lyaw = (float(v) for v in sensor_pose)
        # laser frame -> odom frame: base = sensor_pose o laser, odom = odom_pose o base
        gyaw = yaw + lyaw
        gx, gy = x + cy * lx - sy * ly, y + sy * lx + cy * ly
        cg, sg = math.cos(gyaw), math.sin(gyaw)

        # 1-3: stored points, seen from the laser at its new pose; clear the seen-through, fade the old.
        old = self._odom_xy
        keep = (self._stamp - self._seen) <= self.cfg.memory
        self.faded_last = int(len(keep) - np.count_nonzero(keep))
        if len(old) and len(ranges):
            dx, dy = old[:, 0] - gx, old[:, 1] - gy
            px, py = cg * dx + sg * dy, -sg * dx + cg * dy          # laser frame
            r = np.hypot(px, py)
            beam = self._beam_index(np.arctan2(py, px), angles)
            in_view = beam >= 0
            free = self._free_distance(ranges, range_min, range_max)
            through = np.zeros(len(old), bool)
            through[in_view] = (r[in_view] >= range_min) & \
                (r[in_view] + self.cfg.clear_margin < free[beam[in_view]])
            self.cleared_last = int(np.count_nonzero(through & keep))
            keep &= ~through
        else:
            self.cleared_last = 0

        # 4: renew with the valid returns of this scan (new points first, so they win their cell)
        valid = np.isfinite(ranges) & (ranges >= range_min) & (ranges < range_max)
        rv, av = ranges[valid], angles[valid]
        new = np.column_stack((gx + rv * np.cos(av + gyaw), gy + rv * np.sin(av + gyaw)))
        xy = np.concatenate((new, old[keep]))
        seen = np.concatenate((np.full(len(new), self._stamp), self._seen[keep]))
        keys = np.concatenate((self._cell_keys(new), self._keys[keep]))
        if len(new):
            _, first = np.unique(keys, return_index=True)
            xy, seen, keys = xy[first], seen[first], keys[first]

        # 5: window around the robot, in the base frame
        dx, dy = xy[:, 0] - x, xy[:, 1] - y
        bx, by = cy * dx + sy * dy, -sy * dx + cy * dy
        half = self.cfg.size / 2.0
        inside = (np.abs(bx) <= half) & (np.abs(by) <= half)
        self._odom_xy, self._seen, self._keys = xy[inside], seen[inside], keys[inside]
        self._base = np.column_stack((bx[inside], by[inside])).astype(np.float32)
        self._ages = (self._stamp - self._seen).astype(np.float32)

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

    # --- helpers ---------------------------------------------------------------------------------------
    def _cell_keys(self, xy: np.ndarray) -> np.ndarray:
        cells = np.floor(xy / self.cfg.resolution).astype(np.int64) + _KEY_OFFSET
        return (cells[:, 0] << 32) | cells[:, 1]

    @staticmethod
    def _beam_index(bearing: np.ndarray, angles: np.ndarray) -> np.ndarray:
        """Index of the beam nearest to each bearing, or -1 outside the scan's field of view (half a
        beam spacing of slack at both ends)."""
        n = len(angles)
        if n == 1:
            return np.where(np.abs(np.arctan2(np.sin(bearing - angles[0]), np.cos(bearing - angles[0])))
                            < 1e-3, 0, -1)
        a0 = angles[0]
        step = (angles[-1] - a0) / (n - 1)
        uniform = step > 0 and np.abs(np.diff(angles) - step).max() <= 1e-6 * max(1.0, abs(step)) + 1e-9
        if uniform:
            rel = np.mod(bearing - a0 + step / 2.0, _TWO_PI) - step / 2.0
            idx = np.rint(rel / step).astype(np.int64)
            full_circle = step * n >= _TWO_PI - 1e-9
            if full_circle:
                return np.mod(idx, n)
            return np.where((idx >= 0) & (idx < n), idx, -1)
        # irregular beams: nearest by search, with half the end spacing of slack at both ends
        lo = a0 - (angles[1] - a0) / 2.0
        hi = angles[-1] + (angles[-1] - angles[-2]) / 2.0
        rel = np.mod(bearing - lo, _TWO_PI) + lo                 # bearing in [lo, lo + 2 pi)
        j = np.clip(np.searchsorted(angles, rel), 1, n - 1)
        nearest = np.where(rel - angles[j - 1] < angles[j] - rel, j - 1, j)
        return np.where(rel <= hi, nearest, -1)

    def _free_distance(self, ranges: np.ndarray, range_min: float, range_max: float) -> np.ndarray:
        """How far each beam proves the space free: its return; ``range_max`` for a beam that returned
        nothing in range (inf or >= range_max); 0 (proves nothing) for NaN, -inf or short readings,
        which are dropouts, not free space."""
        free = np.where(np.isfinite(ranges) & (ranges >= range_min), np.minimum(ranges, range_max), 0.0)
        if self.cfg.clear_on_max_range:
            free = np.where(np.isposinf(ranges), range_max, free)
        else:
            free = np.where(ranges >= range_max, 0.0, free)
        return free
