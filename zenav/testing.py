"""Harness for integration tests and benchmarks: an in-process router, real service processes, a probe.

Everything here waits on conditions with deadlines; nothing sleeps and hopes.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import tempfile
import threading
import time
from collections import defaultdict
from collections.abc import Callable
from pathlib import Path
from typing import Any

import zenoh

from schemas import MESSAGE_FOR_KEY, Keys, Message, MessageError

from services.runtime.node import in_arrival_order
from services.runtime.security import GRANTS, Grant, register_identity
from services.runtime.zconfig import ZenohOptions, router_options


#: The benchmark data (BARN, MRPB) the tests and benchmarks read: ``$ZENAV_DATA``, else ``../shared/data``
#: beside the project's folder (where CI puts it). It is never committed to the project.
SHARED_DATA = Path(os.environ.get("ZENAV_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")
MRPB_DATA = SHARED_DATA / "mrpb"
BARN_DATA = SHARED_DATA / "barn"


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


#: The harness router's ACL: the deployed rows plus ``test``, the probe's identity, which may do anything
#: (tests fake scans, commands and base states). Services started by the harness speak as themselves.
TEST_IDENTITY = "test"
HARNESS_GRANTS = {**GRANTS, TEST_IDENTITY: Grant(everything=True)}
register_identity(TEST_IDENTITY)       # the harness's routers grant it: no "no row in GRANTS" warning


class Router:
    """A Zenoh router in this process on 127.0.0.1 and a free port, multicast scouting off; credentials
    and the ACL on, as in a deployment (the credentials are the state directory's, which the services the
    harness starts read too)."""

    def __init__(self, port: int | None = None, grants: dict | None = None, secure: bool = True):
        self.port = port or free_port()
        self.endpoint = f"tcp/127.0.0.1:{self.port}"
        self.session: zenoh.Session | None = None
        self.grants = HARNESS_GRANTS if grants is None else grants
        self.secure = secure          # False: a plain router, as a ROS machine's rmw_zenohd is by default

    def __enter__(self) -> Router:
        opts = (router_options([self.endpoint], self.grants) if self.secure else
                ZenohOptions(mode="router", listen=[self.endpoint], scouting=False, shm=False))
        self.session = zenoh.open(opts.to_config())
        return self

    def __exit__(self, *exc: Any) -> None:
        if self.session is not None:
            self.session.close()
            self.session = None


def wait_until(predicate: Callable[[], Any], timeout: float, what: str = "condition",
               poll: float = 0.01) -> Any:
    """Return predicate's first truthy value, or raise TimeoutError naming ``what`` after ``timeout``."""
    deadline = time.monotonic() + timeout
    while True:
        value = predicate()
        if value:
            return value
        if time.monotonic() >= deadline:
            raise TimeoutError(f"timed out after {timeout:.1f}s waiting for {what}")
        time.sleep(poll)


class Probe:
    """A test client session: publishes raw or typed messages, records every decoded message on keys."""

    def __init__(self, endpoint: str, robot: str = "robot/r1", identity: str | None = TEST_IDENTITY):
        self.keys = Keys(robot)
        self.session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint], identity=identity).to_config())
        self._lock = threading.Lock()
        self._cond = threading.Condition(self._lock)
        self.messages: dict[str, list[Message]] = defaultdict(list)
        self.raw_counts: dict[str, int] = defaultdict(int)
        self._subs: list[Any] = []
        self._pubs: dict[str, Any] = {}

    def close(self) -> None:
        try:
            for s in self._subs:
                s.undeclare()
            for p in self._pubs.values():
                p.undeclare()
        finally:
            self.session.close()

    def __enter__(self) -> Probe:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def record(self, suffix: str, msg_type: type[Message] | None = None) -> None:
        msg_type = msg_type or MESSAGE_FOR_KEY[suffix]

        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = msg_type.decode(sample.payload.to_bytes())
            except MessageError:
                with self._cond:
                    self.raw_counts[suffix] += 1
                return
            with self._cond:
                self.messages[suffix].append(msg)
                self._cond.notify_all()

        # On the receive thread, as the services' own subscriptions: what is recorded on several keys is
        # in the order it arrived.
        self._subs.append(self.session.declare_subscriber(self.keys.key(suffix),
                                                          in_arrival_order(on_sample)))

    def got(self, suffix: str) -> list[Message]:
        with self._lock:
            return list(self.messages[suffix])

    def wait_for(self, suffix: str, predicate: Callable[[Message], bool] = lambda m: True,
                 timeout: float = 10.0) -> Message:
        """The first recorded message on ``suffix`` matching ``predicate`` (past or future)."""
        deadline = time.monotonic() + timeout
        with self._cond:
            seen = 0
            while True:
                msgs = self.messages[suffix]
                for m in msgs[seen:]:
                    if predicate(m):
                        return m
                seen = len(msgs)
                left = deadline - time.monotonic()
                if left <= 0:
                    raise TimeoutError(f"no matching message on {suffix} within {timeout:.1f}s "
                                       f"({seen} seen)")
                self._cond.wait(left)

    def put(self, suffix: str, msg: Message | bytes) -> None:
        key = self.keys.key(suffix)
        if key not in self._pubs:
            self._pubs[key] = self.session.declare_publisher(
                key, congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        self._pubs[key].put(msg if isinstance(msg, bytes) else msg.encode())

    def alive(self) -> set[str]:
        """Services whose liveliness token is up right now."""
        from zenav.health import alive_services

        return alive_services(self.session, self.keys.robot, timeout=2.0)

    def wait_alive(self, *services: str, timeout: float = 20.0) -> None:
        wait_until(lambda: set(services) <= self.alive(), timeout, f"liveliness of {', '.join(services)}",
                   poll=0.05)


class ServiceProcess:
    """One real service process (``python -m services.<name>``) connected to a router.

    Every one started is remembered in ``started`` (in order), so a failing test's report can show the
    logs of the processes it ran (tests/conftest.py)."""

    started: list[ServiceProcess] = []

    def __init__(self, name: str, endpoint: str, *args: str, env: dict[str, str] | None = None,
                 log_dir: str | os.PathLike | None = None):
        self.name = name
        self.log_path = Path(log_dir or tempfile.mkdtemp(prefix="zenav-")) / f"{name}.log"
        self.log_path.parent.mkdir(parents=True, exist_ok=True)
        self._log = open(self.log_path, "wb")
        cmd = [sys.executable, "-m", f"services.{name}", "--connect", endpoint, *args]
        full_env = {**os.environ, "PYTHONUNBUFFERED": "1", "ZENAV_PARENT_PID": str(os.getpid()), **(env or {})}
        self.proc = subprocess.Popen(cmd, stdout=self._log, stderr=subprocess.STDOUT, env=full_env)
        ServiceProcess.started.append(self)

    def log_tail(self, lines: int = 40) -> str:
        """The last ``lines`` lines of the log (what a failure report shows)."""
        try:
            return "\n".join(self.log().splitlines()[-lines:])
        except OSError as exc:
            return f"(log unreadable: {exc})"

    @property
    def alive(self) -> bool:
        return self.proc.poll() is None

    def log(self) -> str:
        if not self._log.closed:
            self._log.flush()
        return self.log_path.read_text(errors="replace")

    def stop(self, timeout: float = 5.0) -> tuple[int | None, float]:
        """SIGTERM, then wait; returns (exit code, seconds it took). Kills after ``timeout``."""
        t0 = time.monotonic()
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self._log.close()
        return self.proc.returncode, time.monotonic() - t0

    def __enter__(self) -> ServiceProcess:
        return self

    def __exit__(self, *exc: Any) -> None:
        self.stop()
