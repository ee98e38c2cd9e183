"""The progress monitor: no progress toward the goal for ``progress_time`` seconds (by stamps) is a stall.

Progress is the least distance left seen so far falling by ``progress_distance``, by any of the measures
the core gives: the distance left along the global path (so a path that first leads away from the goal is
progress; rebased when the path changes) and the straight line to the goal (so going round an obstacle off
the path, as FSTM does in a crowd, is progress too). The core answers a stall with its recovery steps and, when
they are used up, ends the goal FAILED with the reason.

The loop detector (off by default) catches what that test cannot: a robot that keeps moving round the
same loop, replanning on the way (MRPB's partially unknown offices: round the block beside the goal).
Each new path restarts the path's measure, so progress is always "made"; the places it passes are the
same, and the straight line to the goal gets no shorter.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


class ProgressMonitor:
    """Distances left by several measures (the core: along the global path, and in straight line); a fall
    of ``distance`` below the best seen in any one of them is progress."""

    def __init__(self, time: float, distance: float):
        self.time, self.distance = time, distance
        self.best: list[float] = []      # least distance left seen, per measure
        self.since: float | None = None  # stamp of the last progress (or restart)

    def update(self, stamp: float, left: Sequence[float]) -> bool:
        """Record the distances left at ``stamp``; True if that is progress (the timer restarts)."""
        if self.since is None:
            self.best, self.since = list(left), stamp
            return False
        gained = [v <= b - self.distance for v, b in zip(left, self.best)]
        if any(gained):
            self.best = [min(v, b) for v, b in zip(left, self.best)]
            self.since = stamp
            return True
        return False

    def stalled(self, stamp: float) -> bool:
        return self.since is not None and stamp - self.since >= self.time

    def rebase(self, measure: int, left: float) -> None:
        """A new path: measure ``measure`` counts from ``left`` from now on; the clock runs on."""
        if self.since is not None:
            self.best[measure] = left

    def restart(self, stamp: float, left: Sequence[float]) -> None:
        """Start a new ``time`` window (after a recovery step), keeping the best distances seen."""
        self.since = stamp
        self.best = [min(v, b) for v, b in zip(left, self.best)] if self.best else list(left)


class LoopDetector:
    """Places the robot passed (a sample every ``radius / 2`` of travel), with the distance driven and the
    best straight-line distance to the goal when it was there. Back within ``radius`` of a place it left
    ``travel`` metres of driving ago, with that best no better by ``gain`` since, the robot has gone round
    a loop; standing still never is one, driving back and forth over the same ground is (dithering)."""

    def __init__(self, radius: float, travel: float, gain: float):
        self.radius, self.travel, self.gain = radius, travel, gain
        self.loops = 0                   # loops since the straight-line best last improved by ``gain``
        self._loop_best = math.inf       # that best when the last loop closed
        self.clear()

    def clear(self) -> None:
        """Forget the places (a new goal, or after a loop: the next must be driven round again)."""
        self._places = np.empty((64, 4))      # x, y, distance driven, best straight line; grows by doubling
        self._n = 0
        self.driven = 0.0
        self._last: tuple[float, float] | None = None

    def update(self, x: float, y: float, best: float) -> tuple[float, float] | None:
        """Record the robot at (x, y) with ``best`` the least straight-line distance to the goal so far;
        the place (x, y) of the loop closed now, or None."""
        if self._last is not None:
            self.driven += math.hypot(x - self._last[0], y - self._last[1])
        self._last = (x, y)
        if self.loops and best <= self._loop_best - self.gain:
            self.loops = 0                 # nearer the goal since the last loop: the count starts again
        p = self._places[:self._n]
        if self._n and np.any((self.driven - p[:, 2] >= self.travel) & (p[:, 3] - best < self.gain)
                              & (np.hypot(p[:, 0] - x, p[:, 1] - y) <= self.radius)):
            self.loops += 1
            self._loop_best = best
            self.clear()
            return (x, y)
        if not self._n or self.driven - p[-1, 2] >= self.radius / 2:
            if self._n == len(self._places):
                self._places = np.concatenate((self._places, np.empty_like(self._places)))
            self._places[self._n] = (x, y, self.driven, best)
            self._n += 1
        return None
