"""The runtime every zenav service runs on: one Zenoh session, typed pub/sub, liveliness, clean shutdown.

Threading model: Zenoh delivers samples on its own threads, and a slow callback there stalls the session's
other subscribers. So the Zenoh callback only decodes and enqueues; the service's handlers all run on the
main thread, one at a time, in arrival order (``Node.spin``). Service cores therefore need no locks, and
a query (``Node.query``) may block the main thread without stalling delivery.

Back-pressure: each subscription keeps at most ``depth`` undelivered messages and drops the oldest
beyond that (counted in ``Node.overflow``), so a flood on one key can neither grow memory nor make the
handlers work through stale data; the other keys keep their turn (a subscription has one place in the
main loop's queue however many messages wait behind it).

Bad messages are counted per key and dropped; a warning is logged at most once per key per interval.
SIGINT/SIGTERM set a flag (not an Event, see DESIGN 8); ``spin`` returns within 0.1 s and the session is
closed in ``finally``.
"""

from __future__ import annotations

import argparse
import faulthandler
import gc
import heapq
import itertools
import logging
import queue
import signal
import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar

import zenoh

from schemas import Keys, Message, MessageError, robot_namespace

from .config import ConfigError, NavConfig, load_config
from .zconfig import ZenohOptions, add_zenoh_args, zenoh_options

M = TypeVar("M", bound=Message)
log = logging.getLogger("zenav.runtime")

BAD_MESSAGE_LOG_INTERVAL = 5.0  # s between warnings about bad messages on one key
DEFAULT_DEPTH = 16              # undelivered messages kept per subscription (oldest dropped beyond)
SPIN_TICK = 0.1                 # s: longest the main loop sleeps before checking the stop flag
SHUTDOWN_GRACE = 3.0            # s after SIGTERM/SIGINT: a shutdown still running then dumps every thread's
                                #   stack to the log and exits (a stop must be certain; ours takes ~0.1 s)
MSGPACK = zenoh.Encoding("application/msgpack")
PARENT_ENV = "ZENAV_PARENT_PID"  # set by the launcher: the service ends when that process is gone
PR_SET_PDEATHSIG = 1            # linux/prctl.h


def in_arrival_order(callback: Callable[[Any], None]) -> zenoh.handlers.Callback:
    """A Zenoh handler that runs ``callback`` on the session's receive thread, so the samples of all the
    subscriptions (and queries) of a session are seen in the order they arrived. zenoh-python's default
    (``indirect=True``) runs each subscriber's callback on a thread of its own, which reorders them across
    keys (a command overtaking the scan it answers). The callback must be short: decode and enqueue."""
    return zenoh.handlers.Callback(callback, indirect=False)


def set_parent_death_signal(sig: int = signal.SIGTERM) -> None:
    """Have the kernel send ``sig`` to this process when its parent dies (prctl PR_SET_PDEATHSIG; Linux
    only, a no-op elsewhere)."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(PR_SET_PDEATHSIG, sig, 0, 0, 0)
        except (OSError, AttributeError):  # no prctl: callers keep their own parent checks
            pass


def die_with_parent() -> int | None:
    """If started by a launcher (``ZENAV_PARENT_PID``), have the kernel send SIGTERM when it dies
    (prctl PR_SET_PDEATHSIG, Linux) and return its pid for ``Node.spin``'s own parent check (any OS, and
    the window before prctl). None when not started by a launcher."""
    import os

    raw = os.environ.get(PARENT_ENV, "")
    if not raw.isdigit():
        return None
    parent = int(raw)
    set_parent_death_signal()          # without prctl, the parent check in spin still ends us
    if os.getppid() != parent:       # the launcher died before prctl took effect
        raise SystemExit(f"launcher {parent} is gone; not starting")
    return parent


def setup_logging(level: str = "INFO") -> None:
    logging.basicConfig(
        stream=sys.stderr,
        level=getattr(logging, level.upper(), logging.INFO),
        format="%(asctime)s %(levelname)-5s %(name)s: %(message)s",
        datefmt="%H:%M:%S",
        force=True,
    )


def add_common_args(parser: argparse.ArgumentParser) -> None:
    """Flags every service takes: zenoh session, robot namespace, config file, log level."""
    add_zenoh_args(parser)
    g = parser.add_argument_group("zenav")
    g.add_argument("--robot", help="robot key namespace (env ZENAV_ROBOT; default robot/r1)")
    g.add_argument("--config", help="config file merged over the defaults (env ZENAV_CONFIG)")
    g.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="override one config value, repeatable (e.g. --set behavior.k1=2)")
    g.add_argument("--log-level", default=None, help="DEBUG, INFO, WARNING (env ZENAV_LOG_LEVEL; default INFO)")


class StopFlag:
    """Set by SIGINT/SIGTERM: a plain flag that loops poll (not an Event, DESIGN 8). For processes that
    are not services (the router, the launcher, the CLI's tools). ``wake``, if given, runs in the
    handler: a loop that waits on a ``queue.SimpleQueue`` must be woken by a put (see ``Node``'s
    handler). ``restore()`` puts the old handlers back."""

    def __init__(self, wake: Callable[[], None] | None = None) -> None:
        self.set = False
        self._wake = wake
        self._old = {sig: signal.signal(sig, self._on_signal) for sig in (signal.SIGINT, signal.SIGTERM)}

    def _on_signal(self, signum: int, frame: Any) -> None:
        self.set = True
        if self._wake is not None:
            self._wake()

    def __bool__(self) -> bool:
        return self.set

    def restore(self) -> None:
        for sig, handler in self._old.items():
            signal.signal(sig, handler)


@dataclass
class TypedPublisher:
    """Publishes one message type on one key; ``put`` encodes."""

    key: str
    msg_type: type[Message]
    _pub: Any

    def put(self, msg: Message) -> None:
        if not isinstance(msg, self.msg_type):
            raise TypeError(f"{self.key} carries {self.msg_type.__name__}, not {type(msg).__name__}")
        self._pub.put(msg.encode(), encoding=MSGPACK)


class QueryError(RuntimeError):
    """No valid reply to a query within its timeout."""


class Node:
    """One service's connection to the Zenoh network. Use as a context manager."""

    def __init__(self, name: str, *, zenoh_opts: ZenohOptions | None = None, robot: str | None = None,
                 config: NavConfig | None = None, install_signal_handlers: bool = True):
        self.name = name
        self.keys = Keys(robot_namespace(robot))
        self.config = config or load_config()
        self.zenoh_opts = zenoh_opts or ZenohOptions()
        if self.zenoh_opts.identity is None and self.zenoh_opts.mode != "router":
            # A service speaks as itself: its row of the router's ACL (services/runtime/security.py).
            from dataclasses import replace

            self.zenoh_opts = replace(self.zenoh_opts, identity=name)
        self.log = logging.getLogger(f"zenav.{name}")
        self.bad_messages: Counter[str] = Counter()
        self.overflow: Counter[str] = Counter()   # messages dropped (oldest first) by a full subscription
        self._bad_logged_at: dict[str, float] = {}
        self._inbox: queue.SimpleQueue = queue.SimpleQueue()
        self._timers: list[tuple[float, int, float, Callable[[], None]]] = []
        self._timer_ids = itertools.count()
        self._stop = False
        self._grace_armed = False         # a forced exit is scheduled (a signal asked us to stop)
        self._install_signals = install_signal_handlers
        self._session: zenoh.Session | None = None
        self._entities: list[Any] = []
        self._old_handlers: dict[int, Any] = {}
        self._token: Any = None
        self.parent_pid: int | None = None   # end spin when this process is no longer our parent

    # -- lifecycle ----------------------------------------------------------------------------------------
    def __enter__(self) -> Node:
        if self._install_signals and threading.current_thread() is threading.main_thread():
            for sig in (signal.SIGINT, signal.SIGTERM):
                self._old_handlers[sig] = signal.signal(sig, self._on_signal)
        self._session = self._open_session()
        self.log.info("session open: %s, robot %s", self.zenoh_opts.describe(), self.keys.robot)
        return self

    def announce(self) -> None:
        """Declare the liveliness token ``alive/<name>``: called when the service's wiring is complete,
        so "alive" means subscribed and ready, not merely connected."""
        if self._token is None:
            self._token = self.session.liveliness().declare_token(self.keys.alive(self.name))
            self._entities.append(self._token)
            self.log.info("alive: wiring complete")

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _open_session(self) -> zenoh.Session:
        # A service may start before its router (compose, a supervisor): retry until it is there.
        delay = 0.2
        while True:
            try:
                return zenoh.open(self.zenoh_opts.to_config())
            except zenoh.ZError as exc:
                if self._stop:
                    raise SystemExit(1) from None
                self.log.warning("cannot open zenoh session (%s); retrying in %.1fs", exc, delay)
                time.sleep(delay)
                delay = min(delay * 2, 2.0)

    def close(self) -> None:
        try:
            for ent in reversed(self._entities):
                try:
                    ent.undeclare()
                except Exception:  # already gone with the session; nothing to do
                    pass
            self._entities.clear()
        finally:
            if self._session is not None:
                self._session.close()
                self._session = None
            for sig, handler in self._old_handlers.items():
                signal.signal(sig, handler)
            self._old_handlers.clear()
            if self._grace_armed:             # closed in time: no forced exit (in-process nodes)
                faulthandler.cancel_dump_traceback_later()
                self._grace_armed = False
            if self.bad_messages:
                self.log.info("dropped bad messages: %s", dict(self.bad_messages))
            if self.overflow:
                self.log.info("dropped old messages (full queue): %s", dict(self.overflow))

    def _on_signal(self, signum: int, frame: Any) -> None:
        if not self._stop:
            # Whatever the shutdown waits on (a native call that never returns), it must not outlive the
            # signal: after SHUTDOWN_GRACE the stacks go to the log (stderr) and the process exits (code 1).
            faulthandler.dump_traceback_later(SHUTDOWN_GRACE, exit=True)
            self._grace_armed = True
        self.stop()
        # The put in stop() wakes spin; the stop flag alone is not enough. CPython 3.11's
        # SimpleQueue.get(timeout) that a signal interrupts can go on waiting past its timeout until the
        # next put (measured: 2 s waits for a 0.01 s timeout under a stream of signals; a motor_bridge
        # with no traffic sat the 3 s grace out in spin's get, 3 of 40 SIGTERMs under load).
        # SimpleQueue.put is reentrant: safe in a signal handler.

    def stop(self) -> None:
        self._stop = True
        self._inbox.put(None)  # wake spin

    @property
    def stopping(self) -> bool:
        return self._stop

    @property
    def session(self) -> zenoh.Session:
        assert self._session is not None, "Node used outside its with-block"
        return self._session

    # -- publish / subscribe ------------------------------------------------------------------------------
    def publisher(self, suffix: str, msg_type: type[M], *, express: bool = True,
                  priority: zenoh.Priority | None = None) -> TypedPublisher:
        key = self.keys.key(suffix)
        # BLOCK, not DROP: a lost scan stalls lockstep and a lost plan or command is a wrong robot.
        pub = self.session.declare_publisher(
            key, encoding=MSGPACK, congestion_control=zenoh.CongestionControl.BLOCK, express=express,
            **({"priority": priority} if priority is not None else {}))
        self._entities.append(pub)
        return TypedPublisher(key, msg_type, pub)

    def subscribe(self, suffix: str, msg_type: type[M], handler: Callable[[M], None], *,
                  absolute: bool = False, depth: int = DEFAULT_DEPTH) -> None:
        """Call ``handler(msg)`` on the main thread for each valid ``msg_type`` on the key; at most ``depth``
        wait (the oldest are dropped and counted beyond that)."""
        key = suffix if absolute else self.keys.key(suffix)
        box = _Mailbox(handler, depth)

        def on_sample(sample: zenoh.Sample) -> None:
            skey = str(sample.key_expr)
            try:
                msg = msg_type.decode(sample.payload.to_bytes())
            except MessageError as exc:
                self._bad_message(skey, str(exc))
                return
            dropped, _ = box.push(msg)
            if dropped:
                self.overflow[skey] += 1
            # One turn per message, in arrival order across keys (lockstep runs stay deterministic, as
            # with one queue); a turn whose message the bound dropped finds an older box and delivers the
            # newest kept, and the turns left over find it empty (a no-op).
            self._inbox.put((self._deliver, box))

        self._entities.append(self.session.declare_subscriber(key, in_arrival_order(on_sample)))

    def _deliver(self, box: _Mailbox) -> None:
        msg, _ = box.pop()
        if msg is not _EMPTY:
            box.handler(msg)

    def reject(self, suffix: str, why: str) -> None:
        """Count and (rate-limited) log a message a service refused on content (a stamp out of range)."""
        self._bad_message(self.keys.key(suffix), why)

    def _bad_message(self, key: str, why: str) -> None:
        self.bad_messages[key] += 1
        now = time.monotonic()
        if now - self._bad_logged_at.get(key, -1e9) >= BAD_MESSAGE_LOG_INTERVAL:
            self._bad_logged_at[key] = now
            self.log.warning("dropped bad message on %s (%d so far): %s", key, self.bad_messages[key], why)

    # -- queries ------------------------------------------------------------------------------------------
    def queryable(self, suffix: str, request_type: type[Message] | None,
                  handler: Callable[[Message | None], Message]) -> None:
        """Serve ``suffix``: ``handler(request) -> reply`` runs on the main thread, requests in order.
        With ``request_type`` None the query carries no payload and the handler gets None."""
        key = self.keys.key(suffix)

        def on_query(query: zenoh.Query) -> None:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            try:
                request = request_type.decode(payload) if request_type is not None else None
            except MessageError as exc:
                self._bad_message(key, str(exc))
                query.reply_err(str(exc).encode())
                return
            self._inbox.put((self._answer, (query, handler, request)))

        self._entities.append(self.session.declare_queryable(key, in_arrival_order(on_query)))

    def _answer(self, item: tuple) -> None:
        query, handler, request = item
        try:
            reply = handler(request)
            query.reply(query.key_expr, reply.encode(), encoding=MSGPACK)
        except Exception as exc:  # a bug in one request must not take the service down
            self.log.exception("query on %s failed", query.key_expr)
            query.reply_err(f"{type(exc).__name__}: {exc}".encode())
        finally:
            query.drop()

    def query(self, suffix: str, request: Message, reply_type: type[M], timeout: float) -> M:
        """Ask a queryable and return its first valid reply; raise ``QueryError`` otherwise."""
        key = self.keys.key(suffix)
        errors = []
        for reply in self.session.get(key, payload=request.encode(), encoding=MSGPACK, timeout=timeout):
            if reply.ok is not None:
                try:
                    return reply_type.decode(reply.ok.payload.to_bytes())
                except MessageError as exc:
                    errors.append(str(exc))
            else:
                errors.append(reply.err.payload.to_bytes().decode(errors="replace"))
        raise QueryError(f"{key}: " + ("; ".join(errors) if errors else f"no reply within {timeout:.2f}s"))

    # -- main loop ----------------------------------------------------------------------------------------
    def every(self, period: float, fn: Callable[[], None]) -> None:
        """Run ``fn`` on the main thread every ``period`` wall seconds (pacing only, never logic time)."""
        heapq.heappush(self._timers, (time.monotonic() + period, next(self._timer_ids), period, fn))

    def call_soon(self, fn: Callable[[], None]) -> None:
        self._inbox.put((lambda _: fn(), None))

    def spin(self, until: Callable[[], bool] | None = None) -> None:
        """Dispatch messages and timers until stopped (signal, ``stop()``) or ``until()`` is true."""
        self.announce()
        import os

        # Everything built during setup (maps, configs, compiled kernels) lives for the whole run: move it
        # out of the collector's generations, so a full collection mid-run does not walk it (a GC pause
        # on the scan-to-command path).
        gc.freeze()
        while not self._stop and not (until and until()):
            if self.parent_pid is not None and os.getppid() != self.parent_pid:
                self.log.error("launcher %d is gone: stopping", self.parent_pid)
                self._stop = True
                break
            timeout = SPIN_TICK
            if self._timers:
                timeout = max(0.0, min(timeout, self._timers[0][0] - time.monotonic()))
            try:
                item = self._inbox.get(timeout=timeout)
            except queue.Empty:
                item = None
            if item is not None:
                handler, arg = item
                self._dispatch(handler, arg)
            now = time.monotonic()
            while self._timers and self._timers[0][0] <= now and not self._stop:
                due, tid, period, fn = heapq.heappop(self._timers)
                # Next due time from the schedule, not from now, so a timer keeps its rate; skip missed ticks.
                nxt = due + period
                if nxt < now:
                    nxt = now + period
                heapq.heappush(self._timers, (nxt, tid, period, fn))
                self._dispatch(lambda _: fn(), None)

    def _dispatch(self, handler: Callable[[Any], None], arg: Any) -> None:
        try:
            handler(arg)
        except Exception:
            # A handler bug is logged with its traceback; the service keeps serving the next message.
            self.log.exception("handler %s failed", getattr(handler, "__qualname__", handler))


_EMPTY = object()


class _Mailbox:
    """A subscription's undelivered messages: bounded, oldest dropped; ``push`` says whether the main loop
    must be woken (the box went from empty to not empty)."""

    def __init__(self, handler: Callable[[Any], None], depth: int):
        from collections import deque

        self.handler = handler
        self._q: Any = deque()
        self._depth = max(1, depth)
        self._lock = threading.Lock()
        self._queued = False

    def push(self, msg: Any) -> tuple[bool, bool]:
        with self._lock:
            dropped = len(self._q) >= self._depth
            if dropped:
                self._q.popleft()
            self._q.append(msg)
            wake = not self._queued
            self._queued = True
            return dropped, wake

    def pop(self) -> tuple[Any, bool]:
        with self._lock:
            msg = self._q.popleft() if self._q else _EMPTY
            more = bool(self._q)
            self._queued = more
            return msg, more


ServiceSetup = Callable[[Node, argparse.Namespace], Any]


def service_parser(name: str, description: str) -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog=f"zenav run {name}", description=description)
    add_common_args(parser)
    return parser


def run_service(name: str, parser: argparse.ArgumentParser, setup: ServiceSetup,
                argv: list[str] | None = None) -> int:
    """Parse flags, open the node, let ``setup`` declare the service's wiring, spin until signalled."""
    import os

    args = parser.parse_args(argv)
    setup_logging(args.log_level or os.environ.get("ZENAV_LOG_LEVEL", "INFO"))
    try:
        parent = die_with_parent()
        config = load_config(args.config, args.set)
        opts = zenoh_options(args)
        node = Node(name, zenoh_opts=opts, robot=args.robot, config=config)
        node.parent_pid = parent
    except (ConfigError, ValueError) as exc:
        logging.getLogger(f"zenav.{name}").error("%s", exc)
        return 2
    except SystemExit as exc:
        logging.getLogger(f"zenav.{name}").error("%s", exc.code)
        return 1
    try:
        with node:
            service = setup(node, args)
            node.spin()
            closer = getattr(service, "close", None)
            if closer:
                closer()
    except SystemExit as exc:
        return int(exc.code or 0)
    except Exception as exc:
        node.log.exception("service failed: %s", exc)
        return 1
    node.log.info("stopped")
    return 0
