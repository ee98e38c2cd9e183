"""The behavior selector of Fig. 2 as data: a transition table, a debounce and an oscillation damper.

Each cycle the core measures an :class:`Observation` (what the local map and the planner say) and asks
:func:`select` for the first row of :data:`TRANSITIONS` whose source is the current module and whose
guard holds (first match wins). A row whose destination is the current module means "stay". A row
marked ``immediate`` switches at once (a planner result, leaving IDLE, or GTM meeting FSTM's trigger: the
2 m are the paper's, and a debounce spends two cycles of them, 0.1 m at 0.5 m/s); any other switch must be
wanted ``hysteresis_cycles`` cycles in a row (:class:`Debounce`). :func:`check_transition` raises on a
(source, destination) pair that is not in the table, so a wrong move fails loudly.

The events are our numbering of Fig. 2 (the paper draws E1..E5 without defining them); an event is named
after the module it enters. ``docs/behavior.md`` renders this table (a test checks that they agree).
"""

from __future__ import annotations

from collections import deque
from collections.abc import Callable
from dataclasses import dataclass

from schemas import Module

G, F, C, P, W, I = Module.GTM, Module.FSTM, Module.CFM, Module.PRM, Module.WM, Module.IDLE


@dataclass(frozen=True)
class Observation:
    """What one cycle measured, the inputs of the guards."""

    triggered: bool         # an obstacle closer than front_trigger in front, or on the path (FSTM's trigger)
    gap: bool               # FSTM found a gap in front whose adjusted path clears every point
    narrow: bool            # CFM: lateral points on both sides within cfm_threshold, a narrow passage
                            #   (on a clear path only with behavior.cfm_on_path)
    replan_failed: bool     # the last planner request (PRM) found no detour
    detour: bool            # a planner retry from WM found a detour this cycle
    stalled: bool = False   # the progress monitor's recovery asks for a replan (PRM) or a wait (WM)


@dataclass(frozen=True)
class Transition:
    sources: tuple[Module, ...]
    guard: str                      # the name of a guard in GUARDS (rendered in the docs)
    dest: Module
    event: str                      # "E1".."E5"
    immediate: bool = False         # switch at once, without the debounce


GUARDS: dict[str, Callable[[Observation], bool]] = {
    "clear": lambda o: not o.triggered,
    "replan failed": lambda o: o.replan_failed,
    "retry found a detour": lambda o: o.detour,
    "triggered, no gap, no detour": lambda o: o.triggered and not o.gap and not o.detour,
    "stalled": lambda o: o.stalled,
    "triggered, gap, narrow passage": lambda o: o.triggered and o.gap and o.narrow,
    "clear, narrow passage": lambda o: not o.triggered and o.narrow,
    "triggered, gap": lambda o: o.triggered and o.gap,
    "triggered, no gap": lambda o: o.triggered and not o.gap,
}

#: (sources, guard, destination, event, immediate); tried in order, first match wins
TRANSITIONS: tuple[Transition, ...] = (
    Transition((I,), "clear", G, "E5", True),
    Transition((I,), "triggered, gap", F, "E1", True),
    Transition((I,), "triggered, no gap", P, "E3", True),
    Transition((G, F, C), "stalled", P, "E3", True),
    Transition((P,), "stalled", W, "E4", True),
    Transition((P,), "replan failed", W, "E4", True),
    Transition((W,), "retry found a detour", P, "E3", True),
    Transition((G,), "triggered, gap", F, "E1", True),
    Transition((G, F, C), "clear, narrow passage", C, "E2"),
    Transition((G, F, C, P, W), "clear", G, "E5"),
    Transition((W,), "triggered, no gap, no detour", W, ""),
    Transition((F, C), "triggered, gap, narrow passage", C, "E2"),
    Transition((F, C, P, W), "triggered, gap", F, "E1"),
    Transition((G, F, C, P), "triggered, no gap", P, "E3"),
)

#: the event that enters each module (from the table)
EVENT_FOR_MODULE: dict[Module, str] = {t.dest: t.event for t in TRANSITIONS if t.event}

_LEGAL = {(s, t.dest) for t in TRANSITIONS for s in t.sources}


class IllegalTransition(RuntimeError):
    pass


def select(module: Module, obs: Observation) -> Transition | None:
    """The first row for ``module`` whose guard holds (None: no row matches, stay)."""
    for t in TRANSITIONS:
        if module in t.sources and GUARDS[t.guard](obs):
            return t
    return None


def check_transition(source: Module, dest: Module) -> None:
    """Raise unless the table has a row from ``source`` to ``dest`` (staying is always legal)."""
    if source != dest and (source, dest) not in _LEGAL:
        raise IllegalTransition(f"no transition {source.value} -> {dest.value} in the selector's table")


class Debounce:
    """A module must be wanted ``cycles`` cycles in a row before the selector switches to it."""

    def __init__(self, cycles: int):
        self.cycles = cycles
        self.reset()

    def reset(self) -> None:
        self.pending: Module | None = None
        self.count = 0

    def want(self, module: Module) -> bool:
        """Count one cycle wanting ``module``; True when it has been wanted ``cycles`` in a row."""
        if module == self.pending:
            self.count += 1
        else:
            self.pending, self.count = module, 1
        return self.count >= self.cycles


class OscillationDamper:
    """Counts switches by stamps; more than ``switches`` within ``window`` seconds is an oscillation,
    answered by multiplying the debounce by ``factor`` until ``window`` seconds pass without one."""

    def __init__(self, switches: int, window: float, factor: int):
        self.switches, self.window, self.factor = switches, window, factor
        self._stamps: deque[float] = deque()
        self.damped_until = -float("inf")

    def record(self, stamp: float) -> bool:
        """Record a switch at ``stamp``; True if this switch makes it an oscillation."""
        self._stamps.append(stamp)
        while self._stamps and stamp - self._stamps[0] > self.window:
            self._stamps.popleft()
        if len(self._stamps) > self.switches:
            self.damped_until = stamp + self.window
            return True
        return False

    def cycles(self, stamp: float, base: int) -> int:
        return base * self.factor if stamp < self.damped_until else base


def render_table() -> str:
    """The transition table as the markdown table of ``docs/behavior.md`` (a test compares them)."""
    lines = ["| # | from | guard | to | event | debounced |", "|---|---|---|---|---|---|"]
    for k, t in enumerate(TRANSITIONS, 1):
        lines.append(f"| {k} | {', '.join(s.value for s in t.sources)} | {t.guard} | {t.dest.value} | "
                     f"{t.event or '(stay)'} | {'-' if not t.event else 'no' if t.immediate else 'yes'} |")
    return "\n".join(lines)
