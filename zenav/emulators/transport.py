"""Wires for the emulated devices: a pseudo-terminal (a USB or RS-232 port) or a TCP socket on
127.0.0.1, both paced at the wire's rate, all served by one single-threaded loop.

Pacing: a link carries ``baudrate / 10`` bytes per second (8N1: a start bit, 8 data bits, a stop bit),
released in small slices, so the host's reads see the bytes as a real port delivers them: a frame arrives
spread over many reads, and a slow link really is slow. ``Burst`` actions wait for their wire time and
are then written at once (what a USB host controller does with a buffered packet).

A pty link keeps a stable path (a symlink, like a udev ``/dev/serial/by-id`` name): unplugging it closes
the pty, so the host's open port fails; after ``replug_delay`` a new pty appears behind the same path.
A TCP link accepts one host at a time; a disconnect closes that connection, the listener stays.
"""

from __future__ import annotations

import errno
import logging
import os
import select
import socket
import threading
import time
import tty
from collections import deque
from pathlib import Path

from .faults import Action, Burst, Disconnect, Gap

log = logging.getLogger("zenav.emulators")

SLICE_TIME = 0.01       # s: most wire time one write may catch up on after the loop was late
WAKE_MIN = 0.0005       # s: shortest pause between paced writes


class Device:
    """Base of an emulated device. Subclasses parse ``receive``d bytes, advance in ``tick`` and queue
    what they send with ``send`` (through their fault injector) into ``outbox``."""

    name = "device"

    def __init__(self) -> None:
        self.outbox: deque[Action] = deque()
        self.link: Link | None = None

    def send(self, actions: list[Action]) -> None:
        self.outbox.extend(actions)

    @property
    def backlog(self) -> bool:
        """Bytes still waiting for the wire (a real device would skip a scan rather than queue it)."""
        return bool(self.outbox) or (self.link is not None and self.link.sending)

    def receive(self, data: bytes, now: float) -> None:
        raise NotImplementedError

    def tick(self, now: float) -> float:
        """Advance to ``now``; return when to be ticked next."""
        raise NotImplementedError

    def link_up(self, now: float) -> None:
        """A host connected (TCP) or the cable was plugged in (pty)."""

    def link_down(self, now: float, unplugged: bool) -> None:
        """The host went away (TCP) or the cable was pulled (pty: ``unplugged``)."""


class Link:
    """One wire between a device and a host, paced at ``baudrate``."""

    def __init__(self, device: Device, baudrate: int | None):
        self.device = device
        device.link = self
        self.rate = baudrate / 10.0 if baudrate else None   # bytes per second
        self._current: bytearray = bytearray()
        self._burst = False
        self._quiet_until = 0.0
        self._credit = 0.0
        self._credit_at = time.monotonic()
        self._idle = True
        self.bytes_out = 0
        self.bytes_dropped = 0
        self.disconnects = 0

    # -- to override --------------------------------------------------------------------------------------
    def read_fds(self) -> list[int]:
        raise NotImplementedError

    def on_readable(self, fd: int, now: float) -> None:
        raise NotImplementedError

    def _write(self, data: bytes) -> int:
        """Write to the host; returns bytes taken (the rest is lost, like a device's full buffer)."""
        raise NotImplementedError

    @property
    def host_present(self) -> bool:
        raise NotImplementedError

    def disconnect(self, now: float) -> None:
        raise NotImplementedError

    def close(self) -> None:
        raise NotImplementedError

    def poll_state(self, now: float) -> float:
        """Link housekeeping (replug); returns when it wants to be polled again."""
        return now + 1.0

    # -- pacing -------------------------------------------------------------------------------------------
    @property
    def sending(self) -> bool:
        return bool(self._current)

    def _drop_output(self) -> None:
        self._current.clear()
        self.device.outbox.clear()

    def pump(self, now: float) -> float:
        """Move queued output onto the wire; returns when to pump again.

        Bytes are handed to the host only once their wire time has passed (a token bucket that fills at
        the byte rate, holds at most ``SLICE_TIME`` of it, and is empty after the line was idle), so a
        37-byte SIP at 9600 baud takes 38 ms from its first byte to its last, as on a real port."""
        busy = bool(self._current or self.device.outbox)
        if self.rate:
            if not busy or self._idle:
                self._credit = 0.0      # the first byte after a quiet line needs its own wire time
            else:
                cap = max(1.0, self.rate * SLICE_TIME, len(self._current) if self._burst else 0.0)
                self._credit = min(self._credit + (now - self._credit_at) * self.rate, cap)
        self._idle = not busy
        self._credit_at = now
        while True:
            if now < self._quiet_until:
                return self._quiet_until
            if not self._current:
                if not self.device.outbox:
                    return now + 1.0
                action = self.device.outbox.popleft()
                if isinstance(action, Gap):
                    self._quiet_until = now + action.seconds
                    continue
                if isinstance(action, Disconnect):
                    self.disconnects += 1
                    self.disconnect(now)
                    continue
                self._current = bytearray(action.data)
                self._burst = isinstance(action, Burst)
                if not self._current:
                    continue
            if self.rate is None:
                n = len(self._current)
            elif self._burst:
                if self._credit < len(self._current):
                    return now + max(WAKE_MIN, (len(self._current) - self._credit) / self.rate)
                n = len(self._current)
            else:
                n = min(len(self._current), int(self._credit))
                if n <= 0:
                    return now + max(WAKE_MIN, (1.0 - self._credit) / self.rate)
            chunk = bytes(self._current[:n])
            del self._current[:n]
            if self.rate is not None:
                self._credit -= n
            if self.host_present:
                taken = self._write(chunk)
                self.bytes_out += taken
                self.bytes_dropped += len(chunk) - taken
            else:
                self.bytes_dropped += len(chunk)


class PtyLink(Link):
    """A pseudo-terminal: the device holds the master, the host opens ``path`` (a symlink to the slave)."""

    def __init__(self, device: Device, path: str | os.PathLike | None, baudrate: int | None,
                 replug_delay: float = 0.3):
        super().__init__(device, baudrate)
        self.link_path = Path(path) if path else None
        self.replug_delay = replug_delay
        self.master = -1
        self.slave = -1
        self.slave_name = ""
        self._replug_at: float | None = None
        self._open_pty(time.monotonic())

    def _open_pty(self, now: float) -> None:
        self.master, self.slave = os.openpty()
        # Raw on the slave: no echo, no CR/LF translation, no line editing; the bytes pass untouched.
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.slave_name = os.ttyname(self.slave)
        if self.link_path is not None:
            tmp = self.link_path.with_name(self.link_path.name + ".new")
            if tmp.is_symlink() or tmp.exists():
                tmp.unlink()
            os.symlink(self.slave_name, tmp)
            os.replace(tmp, self.link_path)
        self.device.link_up(now)

    @property
    def path(self) -> str:
        """What the host opens (``serial_for_url(path)``)."""
        return str(self.link_path) if self.link_path is not None else self.slave_name

    def read_fds(self) -> list[int]:
        return [self.master] if self.master >= 0 else []

    def on_readable(self, fd: int, now: float) -> None:
        try:
            data = os.read(self.master, 65536)
        except BlockingIOError:
            return
        except OSError as exc:
            if exc.errno == errno.EIO:   # no slave open anywhere: nothing to read
                return
            raise
        if data:
            self.device.receive(data, now)

    def _write(self, data: bytes) -> int:
        try:
            return os.write(self.master, data)
        except BlockingIOError:
            return 0    # nobody reads the port and its buffer is full: the device's bytes are lost
        except OSError as exc:
            if exc.errno == errno.EIO:
                return 0
            raise

    @property
    def host_present(self) -> bool:
        return self.master >= 0

    def disconnect(self, now: float) -> None:
        """Pull the cable: the pty goes away; it comes back after ``replug_delay``."""
        self._close_pty()
        self._drop_output()
        self.device.link_down(now, unplugged=True)
        self._replug_at = now + self.replug_delay

    def _close_pty(self) -> None:
        if self.link_path is not None and self.link_path.is_symlink():
            self.link_path.unlink()
        for fd in (self.master, self.slave):
            if fd >= 0:
                os.close(fd)
        self.master = self.slave = -1

    def poll_state(self, now: float) -> float:
        if self._replug_at is not None:
            if now >= self._replug_at:
                self._replug_at = None
                self._open_pty(now)
            else:
                return self._replug_at
        return now + 1.0

    def close(self) -> None:
        self._close_pty()


class TcpLink(Link):
    """A TCP listener on ``host:port``; one host at a time (a second one is turned away)."""

    def __init__(self, device: Device, port: int, baudrate: int | None, host: str = "127.0.0.1"):
        super().__init__(device, baudrate)
        self.listener = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.listener.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        self.listener.bind((host, port))
        self.listener.listen(2)
        self.listener.setblocking(False)
        self.host, self.port = self.listener.getsockname()[:2]
        self.client: socket.socket | None = None

    @property
    def url(self) -> str:
        return f"socket://{self.host}:{self.port}"

    def read_fds(self) -> list[int]:
        fds = [self.listener.fileno()]
        if self.client is not None:
            fds.append(self.client.fileno())
        return fds

    def on_readable(self, fd: int, now: float) -> None:
        if fd == self.listener.fileno():
            try:
                conn, _ = self.listener.accept()
            except BlockingIOError:
                return
            if self.client is not None:
                conn.close()      # the sensor serves one host
                return
            conn.setblocking(False)
            conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
            self.client = conn
            self.device.link_up(now)
            return
        if self.client is None:
            return
        try:
            data = self.client.recv(65536)
        except BlockingIOError:
            return
        except OSError:
            data = b""
        if data:
            self.device.receive(data, now)
        else:
            self._drop_client(now)

    def _drop_client(self, now: float) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
            self._drop_output()
            self.device.link_down(now, unplugged=False)

    def _write(self, data: bytes) -> int:
        try:
            return self.client.send(data)
        except BlockingIOError:
            return 0
        except OSError:
            self._drop_client(time.monotonic())
            return 0

    @property
    def host_present(self) -> bool:
        return self.client is not None

    def disconnect(self, now: float) -> None:
        if self.client is not None:
            try:
                self.client.shutdown(socket.SHUT_RDWR)
            except OSError:
                pass
        self._drop_client(now)

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.client = None
        self.listener.close()


class EmulatorLoop:
    """Serves links (and their devices) from one thread: reads, device ticks, paced writes.

    ``extra`` callables run each pass with the time (the rig steps its world and publishes from there)
    and return when they want the next pass."""

    def __init__(self, links: list[Link], extra: list | None = None):
        self.links = links
        self.extra = extra or []
        self._stop = False
        self._thread: threading.Thread | None = None
        self.lock = threading.Lock()       # held while devices run: tests inspect device state under it
        self.error: BaseException | None = None

    def step(self, max_wait: float = 0.01) -> None:
        now = time.monotonic()
        wake = now + max_wait
        with self.lock:
            for link in self.links:
                wake = min(wake, link.poll_state(now), link.device.tick(now), link.pump(now))
            for fn in self.extra:
                wake = min(wake, fn(now))
        fds = [fd for link in self.links for fd in link.read_fds()]
        timeout = max(0.0, wake - time.monotonic())
        ready = select.select(fds, [], [], timeout)[0] if fds else (time.sleep(timeout) or [])
        if ready:
            now = time.monotonic()
            with self.lock:
                for link in self.links:
                    for fd in link.read_fds():
                        if fd in ready:
                            link.on_readable(fd, now)

    def run(self, should_stop=lambda: False) -> None:
        try:
            while not self._stop and not should_stop():
                self.step()
        finally:
            for link in self.links:
                link.close()

    def start(self) -> EmulatorLoop:
        def target() -> None:
            try:
                self.run()
            except BaseException as exc:   # surface in the test that started the loop
                self.error = exc
                log.exception("emulator loop failed")

        self._thread = threading.Thread(target=target, name="emulators", daemon=True)
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop = True
        if self._thread is not None:
            self._thread.join(5.0)
            self._thread = None
        if self.error is not None:
            raise RuntimeError("emulator loop failed") from self.error

    def __enter__(self) -> EmulatorLoop:
        return self.start()

    def __exit__(self, *exc) -> None:
        self.stop()
