"""Matching messages by stamp (pure: no clock, no Zenoh).

Two streams reach a service by different routes (``scan`` straight from the laser, ``odom`` through
motor_bridge), so the odometry for a scan's stamp may arrive after the scan. ``StampBuffer`` keeps the
recent history of one stream so a consumer can ask "what was the value at stamp t" once it is known.
"""

from __future__ import annotations

import bisect
import math
from collections import deque
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")
M = TypeVar("M")


class StampBuffer(Generic[T]):
    def __init__(self, horizon: float = 5.0):
        self.horizon = horizon
        self._stamps: list[float] = []
        self._items: list[T] = []

    def add(self, stamp: float, item: T) -> None:
        if self._stamps and stamp < self._stamps[-1]:
            # Out of order (a restarted producer, a replayed log): start over rather than mix histories.
            if stamp < self._stamps[-1] - self.horizon:
                self.clear()
            i = bisect.bisect_right(self._stamps, stamp)
            self._stamps.insert(i, stamp)
            self._items.insert(i, item)
        else:
            self._stamps.append(stamp)
            self._items.append(item)
        cutoff = self._stamps[-1] - self.horizon
        drop = bisect.bisect_left(self._stamps, cutoff)
        if drop:
            del self._stamps[:drop]
            del self._items[:drop]

    def clear(self) -> None:
        self._stamps.clear()
        self._items.clear()

    def __len__(self) -> int:
        return len(self._stamps)

    @property
    def latest(self) -> tuple[float, T] | None:
        return (self._stamps[-1], self._items[-1]) if self._stamps else None

    def covers(self, stamp: float) -> bool:
        """True once an item at or after ``stamp`` has arrived (the value at ``stamp`` is then final)."""
        return bool(self._stamps) and self._stamps[-1] >= stamp

    def at(self, stamp: float, interpolate: Callable[[T, T, float], T] | None = None) -> T | None:
        """The item at ``stamp``: exact, interpolated between neighbours, or the nearest one."""
        if not self._stamps:
            return None
        i = bisect.bisect_left(self._stamps, stamp)
        if i < len(self._stamps) and self._stamps[i] == stamp:
            return self._items[i]
        if i == 0:
            return self._items[0]
        if i == len(self._stamps):
            return self._items[-1]
        t0, t1 = self._stamps[i - 1], self._stamps[i]
        if interpolate is None:
            return self._items[i] if (t1 - stamp) < (stamp - t0) else self._items[i - 1]
        return interpolate(self._items[i - 1], self._items[i], (stamp - t0) / (t1 - t0))


def interpolate_pose(a: tuple[float, float, float], b: tuple[float, float, float],
                     f: float) -> tuple[float, float, float]:
    """Linear interpolation of (x, y, yaw) poses, yaw the short way round."""
    dyaw = math.atan2(math.sin(b[2] - a[2]), math.cos(b[2] - a[2]))
    return (a[0] + f * (b[0] - a[0]), a[1] + f * (b[1] - a[1]), a[2] + f * dyaw)


def interpolate_odom(a: tuple, b: tuple, f: float) -> tuple:
    """(x, y, yaw, linear, angular) odometry states: the pose as :func:`interpolate_pose`, the speeds
    linearly."""
    return (*interpolate_pose(a, b, f), a[3] + f * (b[3] - a[3]), a[4] + f * (b[4] - a[4]))


class StampMatcher(Generic[M, T]):
    """Pairs each message of a primary stream with the value of a secondary stream at its stamp.

    Messages wait (in order) until the secondary stream reaches their stamp; one that has waited
    ``max_wait`` seconds of primary-stream time (newer primaries have arrived that much later) is paired
    with the latest secondary value instead, or with ``fallback`` if there is none. At most
    ``max_pending`` wait; older ones are dropped and counted.
    """

    def __init__(self, max_wait: float, max_pending: int, horizon: float = 5.0,
                 interpolate: Callable[[T, T, float], T] | None = None, fallback: T | None = None):
        self.secondary: StampBuffer[T] = StampBuffer(horizon)
        self.max_wait = max_wait
        self.max_pending = max_pending
        self.interpolate = interpolate
        self.fallback = fallback
        self.dropped = 0
        self._pending: deque[tuple[float, M]] = deque()

    def add_secondary(self, stamp: float, value: T) -> list[tuple[M, T]]:
        self.secondary.add(stamp, value)
        return self._release()

    def add_primary(self, stamp: float, msg: M) -> list[tuple[M, T]]:
        self._pending.append((stamp, msg))
        while len(self._pending) > self.max_pending:
            self._pending.popleft()
            self.dropped += 1
        return self._release()

    def _release(self) -> list[tuple[M, T]]:
        out = []
        while self._pending:
            stamp, msg = self._pending[0]
            if self.secondary.covers(stamp):
                value = self.secondary.at(stamp, self.interpolate)
            elif self._pending[-1][0] - stamp >= self.max_wait:
                latest = self.secondary.latest
                if latest is None and self.fallback is None:
                    self._pending.popleft()
                    self.dropped += 1
                    continue
                value = latest[1] if latest is not None else self.fallback
            else:
                break
            self._pending.popleft()
            out.append((msg, value))
        return out


class StampGate:
    """Rejects stamps far from a stream's clock, so one bad stamp can neither reset nor stall a core.

    The clock is the latest stamp of a reference stream (``reference``; e.g. odometry for scans) or, with
    none yet, the latest accepted stamp itself. ``check`` returns "" for a stamp within ``max_lag`` behind
    and ``max_lead`` ahead of it, else why not ("behind", "ahead"), counted in ``rejected``. A reference
    that goes backwards (a restarted source) resets the clock to it.
    """

    def __init__(self, max_lag: float, max_lead: float):
        self.max_lag = max_lag
        self.max_lead = max_lead
        self.clock: float | None = None
        self._from_reference = False
        self.rejected = 0

    def reference(self, stamp: float) -> None:
        self.clock = stamp
        self._from_reference = True

    def check(self, stamp: float) -> str:
        if not math.isfinite(stamp):
            why = "not finite"
        elif self.clock is None:
            self.clock = stamp
            return ""
        elif stamp < self.clock - self.max_lag:
            why = "behind"
        elif stamp > self.clock + self.max_lead:
            why = "ahead"
        else:
            if not self._from_reference:
                self.clock = max(self.clock, stamp)
            return ""
        self.rejected += 1
        return why
