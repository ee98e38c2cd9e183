"""A seedable fault injector for the byte-level device emulators.

Devices emit frames (one SCIP reply, one P2OS packet). The frames a device *streams* (scans, SIPs) are
numbered; a ``FaultPlan`` says which of them are hit, by a fixed schedule (tests: "frame 5 arrives with a
bad checksum") and/or by per-frame probabilities drawn from a seeded generator (soak runs), so a failing
run can be replayed. The injector turns a frame into what the wire carries:

- ``bad_checksum``: one byte of the frame altered so its checksum fails but its framing survives;
- ``garbage``:      random bytes before the frame (line noise, a half-read buffer);
- ``truncate``:     the frame's tail is lost; the next frame follows at once;
- ``split``:        the frame leaves in several pieces with pauses, so reads cut it at odd places;
- ``merge``:        the frame is held back and delivered in one write together with the next one;
- ``disconnect``:   the link drops in the middle of the frame (an unplugged cable, a TCP reset);
- ``error_status``: the device itself reports an error for that frame (a URG ``50`` status, a Pioneer
  stall): the device, not the injector, shapes that frame.

A stream left running by an earlier session is a device state, given by ``stale_stream``.
"""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

FAULTS = ("bad_checksum", "garbage", "truncate", "split", "merge", "disconnect", "error_status")


@dataclass(frozen=True)
class Write:
    data: bytes          # sent at the wire's rate


@dataclass(frozen=True)
class Burst:
    data: bytes          # takes its wire time, then is handed over in one write (one read on the host)


@dataclass(frozen=True)
class Gap:
    seconds: float       # the line stays quiet


@dataclass(frozen=True)
class Disconnect:
    pass


Action = Write | Burst | Gap | Disconnect


@dataclass
class FaultPlan:
    seed: int = 0
    rates: dict[str, float] = field(default_factory=dict)          # fault -> probability per frame
    schedule: dict[int, tuple[str, ...]] = field(default_factory=dict)  # frame index -> faults
    stale_stream: bool = False

    def __post_init__(self) -> None:
        for name in list(self.rates) + [f for fs in self.schedule.values() for f in fs]:
            if name not in FAULTS:
                raise ValueError(f"unknown fault {name!r}; known: {', '.join(FAULTS)}")
        for name, p in self.rates.items():
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"fault rate {name}={p} is not a probability")

    @classmethod
    def parse(cls, text: str) -> FaultPlan:
        """``"seed=3,split=0.1,bad_checksum=0.05,at12=truncate+garbage,stale"`` -> FaultPlan."""
        plan: dict = {"rates": {}, "schedule": {}}
        for item in filter(None, (p.strip() for p in text.split(","))):
            key, _, value = item.partition("=")
            if key == "seed":
                plan["seed"] = int(value)
            elif key == "stale":
                plan["stale_stream"] = True
            elif key.startswith("at") and key[2:].isdigit():
                plan["schedule"][int(key[2:])] = tuple(value.split("+"))
            elif value:
                plan["rates"][key] = float(value)
            else:
                raise ValueError(f"fault plan item {item!r}: expected NAME=RATE, atN=NAME[+NAME], seed=N or stale")
        return cls(**plan)


FrameHook = Callable[[bytes, random.Random], bytes]


class FaultInjector:
    """Applies a FaultPlan to a device's streamed frames. ``corrupt`` and ``truncate`` are the device's
    own hooks (they know where a frame's checksum and framing bytes are)."""

    def __init__(self, plan: FaultPlan | None, corrupt: FrameHook, truncate: FrameHook,
                 garbage_alphabet: bytes | None = None):
        self.plan = plan or FaultPlan()
        self.rng = random.Random(self.plan.seed)
        self._corrupt = corrupt
        self._truncate = truncate
        self._alphabet = garbage_alphabet
        self._held: bytes | None = None
        self.index = 0                  # next streamed frame's number
        self.applied: dict[str, int] = {f: 0 for f in FAULTS}
        self.log: list[tuple[int, str]] = []

    def next_faults(self) -> set[str]:
        """Faults for the next streamed frame (advances the frame counter)."""
        i = self.index
        self.index += 1
        hit = set(self.plan.schedule.get(i, ()))
        for name in FAULTS:             # fixed order: the same seed draws the same faults
            p = self.plan.rates.get(name, 0.0)
            if p and self.rng.random() < p:
                hit.add(name)
        for name in sorted(hit):
            self.applied[name] += 1
            self.log.append((i, name))
        return hit

    def garbage(self, n: int | None = None) -> bytes:
        n = n or self.rng.randint(3, 40)
        if self._alphabet:
            return bytes(self.rng.choice(self._alphabet) for _ in range(n))
        return bytes(self.rng.randrange(256) for _ in range(n))

    def shape(self, frame: bytes, faults: set[str] | frozenset[str] = frozenset()) -> list[Action]:
        """What the wire carries for one frame under ``faults`` (a non-streamed frame: no faults)."""
        out: list[Action] = []
        if self._held is not None and "merge" not in faults:
            held, self._held = self._held, None
            frame_actions = self._shape_one(frame, faults)
            if frame_actions and isinstance(frame_actions[0], Write) and len(frame_actions) == 1:
                return [Burst(held + frame_actions[0].data)]
            return [Burst(held), *frame_actions]
        if "merge" in faults:
            self._held = (self._held or b"") + frame
            return out
        return self._shape_one(frame, faults)

    def _shape_one(self, frame: bytes, faults: set[str] | frozenset[str]) -> list[Action]:
        out: list[Action] = []
        if "garbage" in faults:
            out.append(Write(self.garbage()))
        if "bad_checksum" in faults:
            frame = self._corrupt(frame, self.rng)
        if "truncate" in faults:
            frame = self._truncate(frame, self.rng)
        if "disconnect" in faults:
            cut = self.rng.randint(1, max(1, len(frame) - 1))
            out += [Write(frame[:cut]), Disconnect()]
            self._held = None
            return out
        if "split" in faults and len(frame) > 2:
            cuts = sorted(self.rng.sample(range(1, len(frame)), min(len(frame) - 1, self.rng.randint(3, 8))))
            for a, b in zip([0, *cuts], [*cuts, len(frame)]):
                out += [Write(frame[a:b]), Gap(self.rng.uniform(0.001, 0.004))]
            return out[:-1]
        out.append(Write(frame))
        return out

    def flush_held(self) -> list[Action]:
        """A held (merge) frame with no successor yet: release it."""
        if self._held is None:
            return []
        held, self._held = self._held, None
        return [Burst(held)]

    def reset_link(self) -> None:
        self._held = None
