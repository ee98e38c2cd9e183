"""The controller contract and the one registry of controllers the behavior service can run.

The service, the ``behavior.controller`` Literal of the config (a test checks it) and the
``--controller`` choices of the service and of ``zenav bench`` all take their names from
:data:`CONTROLLERS`.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from services.runtime.config import NavConfig

from .core import BehaviorCore, Decision, Replanner
from .dwa import DWACore
from .eband import EBandCore
from .vfh import VFHCore
from .vff import VFFCore


class Controller(Protocol):
    """Turns the local map into (v, w) toward a goal along a global plan. Pure: no Zenoh, no clock."""

    def __init__(self, cfg: NavConfig, replanner: Replanner | None = None) -> None: ...

    def set_goal(self, goal_xy_yaw: tuple[float, float, float], tolerance: float, goal_id: str) -> None:
        """Start navigating to a new goal (forgets the plan and any failure)."""

    def set_plan(self, poses: np.ndarray, goal_id: str) -> bool:
        """Install the planner's path (N x 3, map frame); False for a stale goal id."""

    @property
    def planned(self) -> bool:
        """A path for the current goal has been installed (a resumed goal without one asks for it)."""

    def plan_failed(self, goal_id: str, message: str) -> bool:
        """The planner cannot plan to the goal; True if that ends the goal (FAILED, with ``message``)."""

    def clear_goal(self) -> None:
        """Stop navigating (IDLE)."""

    def step(self, stamp: float, pose: tuple[float, float, float], points: np.ndarray,
             resolution: float, velocity: tuple[float, float] | None = None) -> Decision:
        """One decision on the local map ``points`` (base frame, N x 2, cell size ``resolution`` m) at the
        robot's map ``pose`` at ``stamp`` (s); ``velocity``: the base's measured (v, w) then, if known."""


CONTROLLERS: dict[str, type[Controller]] = {"kang2008": BehaviorCore, "dwa": DWACore,
                                             "vff": VFFCore, "vfh": VFHCore, "eband": EBandCore}
