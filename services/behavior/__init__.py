"""behavior service: the paper's five-behavior selector (GTM, FSTM, CFM, PRM, WM) driving cmd_vel."""

from .core import BehaviorCore, Decision, Replanner

__all__ = ["BehaviorCore", "Decision", "Replanner"]
