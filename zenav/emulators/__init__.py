"""Byte-level emulators of the paper's hardware (a Hokuyo URG-04LX, a Pioneer DX2) for testing the real
drivers: exact protocol bytes, paced at the wire's rate, with a seedable fault injector."""

from .faults import FAULTS, FaultInjector, FaultPlan
from .pioneer import PioneerEmulator, PioneerModel
from .transport import Device, EmulatorLoop, Link, PtyLink, TcpLink
from .urg import UrgEmulator, UrgModel, world_ranges

__all__ = ["FAULTS", "FaultInjector", "FaultPlan", "PioneerEmulator", "PioneerModel", "Device", "EmulatorLoop",
           "Link", "PtyLink", "TcpLink", "UrgEmulator", "UrgModel", "world_ranges"]
