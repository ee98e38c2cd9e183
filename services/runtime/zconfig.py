"""Zenoh session configuration from flags and environment, the same for every service and tool.

Precedence: command-line flag, then environment (``ZENOH_CONNECT``, ``ZENOH_LISTEN``, ``ZENOH_MODE``,
``ZENOH_CONFIG``, ``ZENAV_ROBOT``, ``ZENAV_SCOUTING``, ``ZENAV_SHM``), then defaults: client mode connecting
to ``tcp/127.0.0.1:7447`` (where ``zenav up`` and compose put the router), multicast scouting off
(so tests and neighbours on the same LAN never find each other by accident), shared memory off.
"""

from __future__ import annotations

import argparse
import json
import os
from dataclasses import dataclass, field

import zenoh

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
MODES = ("client", "peer", "router")

# With congestion control BLOCK (our publishers), a put waits while the link's queue is full; zenoh's
# defaults let that last 5 s and notice a dead peer only after a 10 s lease. A service must stop within
# 2 s and a robot must notice a lost router quickly, so: close a link stuck for 1 s (it reconnects),
# and a 5 s lease (keep-alives every 1.25 s).
BLOCK_WAIT_BEFORE_CLOSE_US = 1_000_000
LEASE_MS = 5_000


def _split(value: str | None) -> list[str]:
    return [v.strip() for v in (value or "").split(",") if v.strip()]


def _truthy(value: str | None) -> bool:
    return (value or "").strip().lower() in ("1", "true", "yes", "on")


@dataclass
class ZenohOptions:
    mode: str = "client"
    connect: list[str] = field(default_factory=list)
    listen: list[str] = field(default_factory=list)
    scouting: bool = False           # multicast scouting
    shm: bool = False                # shared-memory transport
    config_file: str | None = None   # a full zenoh JSON5 config to start from

    def to_config(self) -> zenoh.Config:
        if self.mode not in MODES:
            raise ValueError(f"zenoh mode must be one of {', '.join(MODES)}, got {self.mode!r}")
        cfg = zenoh.Config.from_file(self.config_file) if self.config_file else zenoh.Config()
        cfg.insert_json5("mode", json.dumps(self.mode))
        connect = self.connect
        if not connect and self.mode == "client":
            connect = [DEFAULT_ENDPOINT]
        if connect:
            cfg.insert_json5("connect/endpoints", json.dumps(connect))
        if self.listen:
            cfg.insert_json5("listen/endpoints", json.dumps(self.listen))
        cfg.insert_json5("scouting/multicast/enabled", json.dumps(self.scouting))
        cfg.insert_json5("transport/shared_memory/enabled", json.dumps(self.shm))
        if not self.config_file:  # a user's own zenoh config file keeps its own transport settings
            cfg.insert_json5("transport/link/tx/queue/congestion_control/block/wait_before_close",
                             json.dumps(BLOCK_WAIT_BEFORE_CLOSE_US))
            cfg.insert_json5("transport/link/tx/lease", json.dumps(LEASE_MS))
        return cfg

    def describe(self) -> str:
        where = ",".join(self.connect or ([DEFAULT_ENDPOINT] if self.mode == "client" else [])) or "-"
        return f"mode={self.mode} connect={where} listen={','.join(self.listen) or '-'}"


def add_zenoh_args(parser: argparse.ArgumentParser) -> None:
    g = parser.add_argument_group("zenoh")
    g.add_argument("--connect", action="append", metavar="ENDPOINT",
                   help=f"router or peer to connect to, repeatable (env ZENOH_CONNECT, comma-separated; "
                        f"default {DEFAULT_ENDPOINT} in client mode)")
    g.add_argument("--listen", action="append", metavar="ENDPOINT",
                   help="endpoint to listen on, repeatable (env ZENOH_LISTEN)")
    g.add_argument("--mode", choices=MODES, help="zenoh session mode (env ZENOH_MODE; default client)")
    g.add_argument("--zenoh-config", metavar="FILE", help="zenoh JSON5 config file to start from (env ZENOH_CONFIG)")
    g.add_argument("--scouting", action="store_true", default=None,
                   help="enable multicast scouting (off by default; env ZENAV_SCOUTING=1)")
    g.add_argument("--shm", action="store_true", default=None,
                   help="enable the shared-memory transport (off by default; env ZENAV_SHM=1)")


def zenoh_options(args: argparse.Namespace | None = None) -> ZenohOptions:
    a = args or argparse.Namespace()
    env = os.environ
    connect = getattr(a, "connect", None) or _split(env.get("ZENOH_CONNECT"))
    listen = getattr(a, "listen", None) or _split(env.get("ZENOH_LISTEN"))
    mode = getattr(a, "mode", None) or env.get("ZENOH_MODE") or "client"
    scouting = getattr(a, "scouting", None)
    shm = getattr(a, "shm", None)
    return ZenohOptions(
        mode=mode,
        connect=[c for part in connect for c in _split(part)],
        listen=[c for part in listen for c in _split(part)],
        scouting=_truthy(env.get("ZENAV_SCOUTING")) if scouting is None else scouting,
        shm=_truthy(env.get("ZENAV_SHM")) if shm is None else shm,
        config_file=getattr(a, "zenoh_config", None) or env.get("ZENOH_CONFIG") or None,
    )


def router_options(listen: list[str]) -> ZenohOptions:
    """Options for an in-process router (``zenav up``, tests, the compose CI override)."""
    return ZenohOptions(mode="router", listen=listen, scouting=False, shm=False)
