"""A session with a Hokuyo laser over SCIP 2.0: handshake, time sync, streaming, reconnection. No Zenoh.

The port is any pyserial URL: ``/dev/ttyACM0`` (URG-04LX, USB CDC-ACM), ``socket://192.168.0.10:10940``
(UST-10LX, UTM-30LX), or a pty path (the emulator). The session:

1. opens the port and drops whatever is buffered;
2. sends ``QT`` so a stream left running by an earlier session stops (its scans are skipped until the
   ``QT`` echo; a SCIP 1.1 device answers ``E``, which is fine);
3. sends ``SCIP2.0`` and accepts ``0`` (switched from 1.1 now) or ``0E`` (in 2.0 already);
4. reads ``VV`` (version), ``PP`` (angles and range limits), ``II`` (state; optional, old firmware lacks it);
5. syncs clocks with ``TM`` round trips (the sensor stamps scans with a 24-bit ms counter);
6. starts ``MD`` over the configured steps and turns each streamed scan into metres with a host stamp.

A damaged scan (checksum, truncation, device error status) is dropped and counted; the next one is
delivered. A link that fails (unplug, TCP reset) or goes silent is closed and reopened with backoff.
"""

from __future__ import annotations

import logging
import math
import select
import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import serial

from . import scip
from .scip import ClockMap, DeviceStatus, LineSplitter, ScanAssembler, ScanRequest, SCIPError, SensorParams

COMMAND_TIMEOUT = 1.0      # s for a reply to a handshake command
QT_TIMEOUT = 0.6           # s to wait for QT's echo behind a stale stream (a URG-04LX scan is 100 ms)
TM_ROUNDS = 5              # TM1 round trips per sync; the fastest one sets the clock offset
STALL_SCANS = 10           # scan periods without a byte while streaming before the link is declared dead
READ_CHUNK = 65536


class LinkLost(ConnectionError):
    """The port failed or went silent; the session must be reopened."""


class Port:
    """A pyserial port read without blocking longer than asked, whatever the URL scheme."""

    def __init__(self, url: str, baudrate: int):
        try:
            self.ser = serial.serial_for_url(url, baudrate=baudrate, timeout=0, write_timeout=1.0)
        except (serial.SerialException, OSError, ValueError) as exc:
            raise LinkLost(f"cannot open {url}: {exc}") from None
        try:
            self._fd: int | None = self.ser.fileno()
        except (AttributeError, NotImplementedError, serial.SerialException):
            self._fd = None   # e.g. rfc2217://: fall back to pyserial's own timeout

    def read_some(self, timeout: float) -> bytes:
        """Bytes available within ``timeout`` (possibly none); LinkLost if the link failed."""
        try:
            if self._fd is not None:
                ready, _, _ = select.select([self._fd], [], [], max(0.0, timeout))
                if not ready:
                    return b""
                return self.ser.read(READ_CHUNK)
            self.ser.timeout = timeout
            first = self.ser.read(1)
            return first + (self.ser.read(self.ser.in_waiting) if first and self.ser.in_waiting else b"")
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"read failed: {exc}") from None

    def write(self, data: bytes) -> None:
        try:
            self.ser.write(data)
            self.ser.flush()
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"write failed: {exc}") from None

    def discard_input(self) -> None:
        try:
            self.ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise LinkLost(f"flush failed: {exc}") from None

    def close(self) -> None:
        try:
            self.ser.close()
        except (serial.SerialException, OSError):
            pass   # the device is gone already; nothing left to release


@dataclass(frozen=True)
class DeviceInfo:
    version: dict[str, str]
    params: SensorParams
    state: dict[str, str]
    request: ScanRequest

    @property
    def angle_min(self) -> float:
        return self.params.angle(self.request.start)

    @property
    def angle_increment(self) -> float:
        return self.params.step_angle * self.request.cluster


@dataclass(frozen=True)
class Scan:
    seq: int
    stamp: float               # host seconds (the driver's clock) when the sensor stamped the scan
    sensor_ms: int             # the sensor's clock, unwrapped
    ranges: np.ndarray         # float32 metres, NaN where the sensor reported an error
    raw: np.ndarray            # the values as sent (mm or error codes)


class HokuyoDriver:
    def __init__(self, url: str, *, baudrate: int = 115200, first_step: int | None = None,
                 last_step: int | None = None, cluster: int = 1, clock: Callable[[], float] = time.monotonic,
                 log: logging.Logger | None = None, reconnect_delay: tuple[float, float] = (0.2, 2.0)):
        self.url = url
        self.baudrate = baudrate
        self.first_step = first_step
        self.last_step = last_step
        self.cluster = cluster
        self.clock = clock
        self.log = log or logging.getLogger("zenav.hokuyo.driver")
        self.reconnect_delay = reconnect_delay
        self.stats: Counter[str] = Counter()
        self.info: DeviceInfo | None = None
        self.clock_map = ClockMap()
        self._port: Port | None = None
        self._lines = LineSplitter()
        self._pending: list[bytes] = []
        self._assembler: ScanAssembler | None = None
        self._unwrap = scip.TimestampUnwrapper()
        self._last_byte_at = 0.0
        self._seq = 0

    # -- low level ----------------------------------------------------------------------------------------
    @property
    def connected(self) -> bool:
        return self._port is not None and self._assembler is not None

    def _next_line(self, deadline: float) -> bytes | None:
        while not self._pending:
            left = deadline - self.clock()
            if left <= 0:
                return None
            data = self._port.read_some(min(left, 0.05))
            if data:
                self._last_byte_at = self.clock()
                self._pending.extend(self._lines.feed(data))
        return self._pending.pop(0)

    def _command(self, command: bytes, timeout: float = COMMAND_TIMEOUT) -> scip.Reply:
        """Send a command and return its reply; lines before its echo (a stale stream, garbage) are skipped.

        An echo counts only when a well-formed status line follows it, so a scan line that happens to end
        in the same characters is not taken for it."""
        echo = command.rstrip(b"\n")
        self._port.write(command)
        deadline = self.clock() + timeout
        line = self._next_line(deadline)
        while True:
            if line is None:
                raise LinkLost(f"no reply to {echo.decode()} within {timeout:.1f}s")
            if line == echo or line.endswith(echo):
                status_line = self._next_line(deadline)
                if status_line is None:
                    raise LinkLost(f"no status after {echo.decode()} within {timeout:.1f}s")
                try:
                    status = scip.status_of(status_line)
                except SCIPError:
                    status = ""
                if 1 <= len(status) <= 2:
                    break
                self.stats["skipped_lines"] += 1
                line = status_line
                continue
            self.stats["skipped_lines"] += 1
            line = self._next_line(deadline)
        lines = [echo, status_line]
        while True:
            line = self._next_line(deadline)
            if line is None:
                raise LinkLost(f"reply to {echo.decode()} did not end within {timeout:.1f}s")
            if line == b"":
                return scip.split_reply(lines)
            lines.append(line)

    # -- session ------------------------------------------------------------------------------------------
    def connect(self) -> DeviceInfo:
        """Open the port, bring the device to a known state and start streaming. LinkLost/SCIPError on failure."""
        self._drop()
        self._port = Port(self.url, self.baudrate)
        try:
            return self._handshake()
        except BaseException:
            self._drop()
            raise

    def _handshake(self) -> DeviceInfo:
        self._port.discard_input()
        self._lines.clear()
        self._pending.clear()
        try:
            qt = self._command(b"QT\n", QT_TIMEOUT)
            if qt.status not in (scip.STATUS_OK, "E"):
                self.log.info("QT answered %s", qt.status)
        except LinkLost:
            self.log.info("no answer to QT; trying SCIP2.0 anyway")
        sc = self._command(b"SCIP2.0\n")
        if sc.status == scip.STATUS_SCIP2_SWITCHED:
            self.log.info("device was in SCIP 1.1; switched to 2.0")
        elif sc.status != scip.STATUS_SCIP2_ALREADY:
            raise SCIPError(f"SCIP2.0 answered status {sc.status!r}")
        vv = self._checked(self._command(b"VV\n"), "VV").key_values()
        params = SensorParams.from_pp(self._checked(self._command(b"PP\n"), "PP").key_values())
        try:
            ii = self._command(b"II\n")
            state = ii.key_values() if ii.status == scip.STATUS_OK else {}
        except (LinkLost, SCIPError):
            state = {}     # II is missing on old URG-04LX firmware; it is only informative
        self._sync_clock()
        start = params.amin if self.first_step is None else self.first_step
        end = params.amax if self.last_step is None else self.last_step
        if not params.amin <= start <= end <= params.amax:
            raise SCIPError(f"steps {start}..{end} outside the sensor's {params.amin}..{params.amax}")
        request = ScanRequest(start, end, self.cluster)
        md = self._command(request.encode())
        if md.status != scip.STATUS_OK:
            raise SCIPError(f"MD refused: status {md.status} ({scip.describe_status(md.status)})")
        self._assembler = ScanAssembler(request)
        self._last_byte_at = self.clock()
        self.info = DeviceInfo(vv, params, state, request)
        self.log.info("%s %s (%s): %d readings from %.1f deg every %.3f deg, %d..%d mm, %.0f ms per scan",
                      vv.get("PROD", params.model), vv.get("SERI", ""), vv.get("FIRM", ""), request.readings,
                      math.degrees(self.info.angle_min), math.degrees(self.info.angle_increment),
                      params.dmin, params.dmax, params.scan_period * 1e3)
        return self.info

    @staticmethod
    def _checked(reply: scip.Reply, what: str) -> scip.Reply:
        if reply.status != scip.STATUS_OK:
            raise SCIPError(f"{what} answered status {reply.status}")
        return reply

    def _sync_clock(self) -> None:
        self.clock_map.reset()
        self._unwrap.reset()
        if self._command(b"TM0\n").status != scip.STATUS_OK:
            self.log.warning("TM0 refused: scans are stamped by their arrival")
            return
        for _ in range(TM_ROUNDS):
            sent = self.clock()
            reply = self._command(b"TM1\n")
            received = self.clock()
            if reply.status == scip.STATUS_OK and reply.lines:
                body = scip.check_line(reply.lines[0])
                self.clock_map.observe_roundtrip(sent, received, self._unwrap(scip.decode(body)))
        self._command(b"TM2\n")
        self.log.debug("clock offset %.6f s (round trip %.2f ms)", self.clock_map.offset or 0.0,
                       self.clock_map.best_rtt * 1e3)

    def read_scan(self, timeout: float) -> Scan | None:
        """The next good scan within ``timeout``, or None. Damaged frames are counted and skipped."""
        assert self.connected, "read_scan before connect"
        deadline = self.clock() + timeout
        while True:
            line = self._next_line(deadline)
            if line is None:
                period = self.info.params.scan_period if self.info else 0.1
                if self.clock() - self._last_byte_at > STALL_SCANS * period:
                    raise LinkLost(f"no data for {STALL_SCANS} scan periods")
                return None
            try:
                raw = self._assembler.feed(line)
            except DeviceStatus as exc:
                self.stats["device_errors"] += 1
                self.log.warning("%s", exc)
                continue
            except SCIPError as exc:
                self.stats["bad_frames"] += 1
                self.log.debug("dropped a scan: %s", exc)
                continue
            if raw is not None:
                return self._to_scan(raw)

    def _to_scan(self, raw: scip.RawScan) -> Scan:
        sensor_ms = self._unwrap(raw.timestamp)
        arrived = self._last_byte_at
        before = self.clock_map.corrections
        self.clock_map.observe_arrival(arrived, sensor_ms)
        if self.clock_map.corrections != before:
            self.stats["clock_corrections"] += 1
        scan = Scan(self._seq, self.clock_map.host_time(sensor_ms), sensor_ms,
                    scip.ranges_m(raw.values, self.info.params), raw.values)
        self._seq += 1
        self.stats["scans"] += 1
        return scan

    def close(self) -> None:
        """Stop the stream (QT) and close the port; quiet if the device is already gone."""
        if self._port is not None and self._assembler is not None:
            try:
                self._port.write(b"QT\n")
            except LinkLost:
                pass
        self._drop()

    def _drop(self) -> None:
        if self._port is not None:
            self._port.close()
        self._port = None
        self._assembler = None
        self._lines.clear()
        self._pending.clear()

    # -- the loop a service runs --------------------------------------------------------------------------
    def run(self, on_scan: Callable[[Scan, DeviceInfo], None], should_stop: Callable[[], bool]) -> None:
        """Connect, stream and reconnect until ``should_stop()``; QT and close at the end."""
        delay = self.reconnect_delay[0]
        try:
            while not should_stop():
                try:
                    if not self.connected:
                        self.connect()
                        delay = self.reconnect_delay[0]
                    scan = self.read_scan(0.1)
                    if scan is not None:
                        on_scan(scan, self.info)
                except (LinkLost, SCIPError) as exc:
                    if self.connected:
                        self.stats["reconnects"] += 1
                        self.log.warning("link lost (%s); reconnecting", exc)
                    else:
                        self.log.warning("cannot start the laser (%s); retrying in %.1fs", exc, delay)
                    self._drop()
                    until = self.clock() + delay
                    while not should_stop() and self.clock() < until:
                        time.sleep(0.05)
                    delay = min(delay * 2, self.reconnect_delay[1])
        finally:
            self.close()
