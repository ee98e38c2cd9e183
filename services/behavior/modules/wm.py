"""WM, the Waiting Module: no detour exists, so stop and wait until the obstacle moves.

The robot stands still. Every cycle the selector keeps checking the local map: when the global path is
clear again (-> GTM, E5) or a gap opens in front (-> FSTM, E1) it resumes after the usual hysteresis.
Every ``wait_retry`` seconds (by stamps) it also asks the planner again, since the registered obstacles
may have moved or faded: a path found -> PRM (E3).
"""

from __future__ import annotations

from dataclasses import dataclass

from services.runtime.config import BehaviorConfig


@dataclass
class WaitState:
    since: float                    # stamp WM started
    last_try: float                 # stamp of the last planner request

    def retry_due(self, stamp: float, cfg: BehaviorConfig) -> bool:
        return stamp - self.last_try >= cfg.wait_retry

    def waited(self, stamp: float) -> float:
        return stamp - self.since
