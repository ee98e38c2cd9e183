"""Matching messages by stamp (pure: no clock, no Zenoh).

Two streams reach a service by different routes (``scan`` straight from the laser, ``odom`` through
motor_bridge), so the odometry for a scan's stamp may arrive after the scan. ``StampBuffer`` keeps the
recent history of one stream so a consumer can ask "what was the value at stamp t" once it is known.
"""

from __future__ import annotations

import bisect
from collections.abc import Callable
from typing import Generic, TypeVar

T = TypeVar("T")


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
