"""Hokuyo SCIP 2.0 codec: pure functions over bytes, no I/O, no clock.

The protocol, as the SCIP 2.0 specification and the URG-04LX communication guide describe it:

- A command is ASCII ending in LF (``MD0044072501000\\n``). Every reply starts with the echo of the
  command, then a status line, then data lines, and ends with an empty line (two LFs in a row).
- Every line after the echo carries a one-character checksum: ``(sum of the line's bytes & 0x3F) + 0x30``.
  Status ``00`` is sent as ``00P``. In ``KEY:VALUE;S`` lines (VV, PP, II) the sum covers ``KEY:VALUE``
  without the ``;``: ``DMIN:20;4``.
- A SCIP 1.1 device answers ``SCIP2.0`` with the 1.1-style status ``0`` (it switches now); a 2.0 device
  answers ``0Ee`` (already in 2.0). Both mean "speak 2.0 from here on".
- Values are sent as 2, 3 or 4 characters of 6 bits each, every character being ``value + 0x30``
  (``CB`` = 1234, ``1Dh`` = 5432, ``m2@0`` = 16000000). Measurement data is cut into lines of 64
  characters plus the checksum, so one 3-character range can straddle two lines: the lines are joined
  before decoding.
- A scan streamed after ``MD`` is: echo (with the remaining-scan count), status ``99b``, the 24-bit
  millisecond timestamp (4 characters), the data lines, an empty line.
- Ranges below 20 mm are error codes (0 = no echo within range, others: too strong reflection, ...);
  any value outside [DMIN, DMAX] is not a measurement.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

LF = b"\n"
BLOCK = 64                          # data characters per line before the checksum
ERROR_CODE_LIMIT = 20               # range values below this are error codes, not distances
TIMESTAMP_BITS = 24
TIMESTAMP_WRAP = 1 << TIMESTAMP_BITS  # ms; the sensor's clock wraps every 4.66 hours

STATUS_OK = "00"
STATUS_DATA = "99"                  # a scan streamed by MD/MS
STATUS_SCIP2_SWITCHED = "0"         # SCIP 1.1-style reply to SCIP2.0: the device switched now
STATUS_SCIP2_ALREADY = "0E"         # the device was in SCIP 2.0 already

# MD/MS status codes (SCIP 2.0 spec): 01-07 malformed command, 21-49 processing stopped to check an
# error, 50-97 hardware trouble (laser, motor), 98 resuming after the laser is confirmed normal.
MD_STATUS_TEXT = {
    "00": "command received", "01": "start step not numeric", "02": "end step not numeric",
    "03": "cluster count not numeric", "04": "end step out of range", "05": "end step below start step",
    "06": "scan interval not numeric", "07": "number of scans not numeric",
    "98": "resuming after the laser was confirmed normal", "99": "scan data",
}


class SCIPError(ValueError):
    """A line or reply that is not valid SCIP 2.0 (bad checksum, wrong length, bad character)."""


# -- characters and checksums -------------------------------------------------------------------------
def checksum(data: bytes) -> int:
    """The SCIP checksum character of ``data``: (sum of bytes & 0x3F) + 0x30."""
    return (sum(data) & 0x3F) + 0x30


def with_checksum(data: bytes) -> bytes:
    return data + bytes((checksum(data),))


def check_line(line: bytes) -> bytes:
    """The payload of a checksummed line (``00P`` -> ``00``); SCIPError if the checksum is wrong."""
    if len(line) < 2:
        raise SCIPError(f"line {line!r} too short for a checksum")
    body, got = line[:-1], line[-1]
    want = checksum(body)
    if got != want:
        raise SCIPError(f"checksum of {body[:20]!r}{'...' if len(body) > 20 else ''}: "
                        f"got {chr(got)!r}, want {chr(want)!r}")
    return body


def decode(chars: bytes) -> int:
    """One value from its 6-bit characters (``b"CB"`` -> 1234)."""
    value = 0
    for c in chars:
        if not 0x30 <= c <= 0x6F:
            raise SCIPError(f"character {c:#04x} outside the SCIP encoding range 0x30..0x6F")
        value = (value << 6) | (c - 0x30)
    return value


def encode(value: int, width: int) -> bytes:
    """``value`` as ``width`` 6-bit characters (1234, 2 -> ``b"CB"``)."""
    if not 0 <= value < 1 << (6 * width):
        raise ValueError(f"{value} does not fit in {width} SCIP characters")
    return bytes(((value >> (6 * (width - 1 - i))) & 0x3F) + 0x30 for i in range(width))


def decode_array(chars: bytes, width: int) -> np.ndarray:
    """All values of a joined data string (vectorised ``decode``); its length must be a multiple of width."""
    if len(chars) % width:
        raise SCIPError(f"{len(chars)} data characters is not a whole number of {width}-character values")
    a = np.frombuffer(chars, dtype=np.uint8)
    if a.size and (a.min() < 0x30 or a.max() > 0x6F):
        raise SCIPError("data character outside the SCIP encoding range 0x30..0x6F")
    six = (a.astype(np.int64) - 0x30).reshape(-1, width)
    shifts = 6 * np.arange(width - 1, -1, -1)
    return (six << shifts).sum(axis=1)


def encode_blocks(values: np.ndarray | list[int], width: int) -> bytes:
    """Measurement data as sent: values encoded, cut into 64-character lines, each with checksum and LF."""
    data = b"".join(encode(int(v), width) for v in values)
    return b"".join(with_checksum(data[i:i + BLOCK]) + LF for i in range(0, len(data), BLOCK))


# -- replies ------------------------------------------------------------------------------------------
def status_of(line: bytes) -> str:
    """Status text of a status line: ``00P`` -> ``"00"``; SCIP 1.1-style ``0`` -> ``"0"``, ``E`` -> ``"E"``."""
    if len(line) == 1:        # SCIP 1.1 statuses are one character without a checksum ("0", "E")
        return line.decode("ascii", "replace")
    return check_line(line).decode("ascii", "replace")


def parse_key_value(line: bytes) -> tuple[str, str]:
    """``DMIN:20;4`` -> ("DMIN", "20"), checking the checksum over ``KEY:VALUE`` (without the ``;``)."""
    if len(line) < 3 or line[-2:-1] != b";":
        raise SCIPError(f"{line!r} is not a KEY:VALUE;S line")
    body = line[:-2]
    if checksum(body) != line[-1]:
        raise SCIPError(f"checksum of {body!r}: got {chr(line[-1])!r}, want {chr(checksum(body))!r}")
    text = body.decode("ascii", "replace")
    key, sep, value = text.partition(":")
    if not sep:
        raise SCIPError(f"{line!r} has no ':'")
    return key, value


@dataclass(frozen=True)
class Reply:
    """One complete reply: the echo, the status, the data lines (still with their checksums)."""

    echo: bytes
    status: str
    lines: tuple[bytes, ...] = ()

    def key_values(self) -> dict[str, str]:
        return dict(parse_key_value(line) for line in self.lines)


def split_reply(lines: list[bytes]) -> Reply:
    """Lines of one reply (without LFs, without the closing empty line) -> Reply."""
    if len(lines) < 2:
        raise SCIPError(f"a reply needs an echo and a status line, got {lines!r}")
    return Reply(lines[0], status_of(lines[1]), tuple(lines[2:]))


# -- sensor parameters --------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorParams:
    """What PP reports (the URG-04LX: DMIN 20, DMAX 5600, ARES 1024, AMIN 44, AMAX 725, AFRT 384, SCAN 600)."""

    model: str
    dmin: int           # mm
    dmax: int           # mm
    ares: int           # steps per full turn
    amin: int           # first measurable step
    amax: int           # last measurable step
    afrt: int           # step straight ahead
    scan_rpm: int

    @classmethod
    def from_pp(cls, kv: dict[str, str]) -> SensorParams:
        try:
            return cls(model=kv.get("MODL", ""), dmin=int(kv["DMIN"]), dmax=int(kv["DMAX"]),
                       ares=int(kv["ARES"]), amin=int(kv["AMIN"]), amax=int(kv["AMAX"]),
                       afrt=int(kv["AFRT"]), scan_rpm=int(kv["SCAN"]))
        except KeyError as exc:
            raise SCIPError(f"PP reply lacks {exc.args[0]}") from None
        except ValueError as exc:
            raise SCIPError(f"PP reply has a non-numeric value ({exc})") from None

    @property
    def step_angle(self) -> float:
        return 2 * math.pi / self.ares

    def angle(self, step: int) -> float:
        """Angle of ``step`` in the laser frame: (step - AFRT) * 2 pi / ARES, counter-clockwise."""
        return (step - self.afrt) * self.step_angle

    @property
    def scan_period(self) -> float:
        return 60.0 / self.scan_rpm


# -- measurement commands and scans -------------------------------------------------------------------
@dataclass(frozen=True)
class ScanRequest:
    """An ``MD`` (3-character ranges) or ``MS`` (2-character, ranges up to 4095 mm) request."""

    start: int
    end: int
    cluster: int = 1
    interval: int = 0       # scans skipped between the ones sent
    count: int = 0          # 0 = stream until QT
    command: str = "MD"

    @property
    def width(self) -> int:
        return 3 if self.command == "MD" else 2

    @property
    def readings(self) -> int:
        return -(-(self.end - self.start + 1) // self.cluster)

    @property
    def prefix(self) -> bytes:
        """The echo without the remaining-scan count (which counts down in streamed scans)."""
        return f"{self.command}{self.start:04d}{self.end:04d}{self.cluster:02d}{self.interval:1d}".encode()

    def encode(self) -> bytes:
        return self.prefix + f"{self.count:02d}".encode() + LF

    def is_echo(self, line: bytes) -> bool:
        p = self.prefix
        return len(line) == len(p) + 2 and line.startswith(p) and line[-2:].isdigit()

    def ends_with_echo(self, line: bytes) -> bool:
        """A line that ends with the echo: the first bytes of a scan glued to the end of a cut one."""
        n = len(self.prefix) + 2
        return len(line) > n and self.is_echo(line[-n:])


@dataclass(frozen=True)
class RawScan:
    """One decoded scan: the sensor's 24-bit timestamp (ms) and the raw range values (mm or error codes)."""

    timestamp: int
    values: np.ndarray          # int64, one per reading
    status: str = STATUS_DATA


def decode_scan(request: ScanRequest, lines: list[bytes]) -> RawScan:
    """The lines of one streamed scan after the echo (status, timestamp, data; no empty line) -> RawScan.

    Raises SCIPError on a bad checksum, a wrong number of values, or a non-data status (the caller
    counts those as device errors)."""
    if len(lines) < 1:
        raise SCIPError("scan without a status line")
    status = status_of(lines[0])
    if status != STATUS_DATA:
        raise DeviceStatus(status)
    if len(lines) < 2:
        raise SCIPError("scan without a timestamp")
    ts_body = check_line(lines[1])
    if len(ts_body) != 4:
        raise SCIPError(f"timestamp line {lines[1]!r} is not 4 characters")
    timestamp = decode(ts_body)
    data = b"".join(check_line(line) for line in lines[2:])
    values = decode_array(data, request.width)
    if len(values) != request.readings:
        raise SCIPError(f"scan has {len(values)} readings, the request asked for {request.readings}")
    return RawScan(timestamp, values, status)


class DeviceStatus(SCIPError):
    """A streamed frame whose status is not ``99`` (scan data): the device reports an error state."""

    def __init__(self, status: str):
        self.status = status
        super().__init__(f"device status {status}: {describe_status(status)}")


def describe_status(status: str) -> str:
    if status in MD_STATUS_TEXT:
        return MD_STATUS_TEXT[status]
    if status.isdigit():
        n = int(status)
        if 21 <= n <= 49:
            return "processing stopped to verify an error"
        if 50 <= n <= 97:
            return "hardware trouble (laser or motor malfunction)"
    return "unknown status"


def ranges_m(values: np.ndarray, params: SensorParams) -> np.ndarray:
    """Raw values (mm) -> float32 metres; error codes (< 20) and values outside [DMIN, DMAX] -> NaN."""
    v = np.asarray(values)
    out = v.astype(np.float32) / np.float32(1000.0)
    bad = (v < max(ERROR_CODE_LIMIT, params.dmin)) | (v > params.dmax)
    out[bad] = np.nan
    return out


# -- time ---------------------------------------------------------------------------------------------
@dataclass
class TimestampUnwrapper:
    """Turns the 24-bit wrapping millisecond counter into a monotonic count of milliseconds."""

    _last: int | None = None
    _wraps: int = 0

    def __call__(self, raw: int) -> int:
        if not 0 <= raw < TIMESTAMP_WRAP:
            raise ValueError(f"timestamp {raw} is not a 24-bit value")
        if self._last is not None and raw < self._last and self._last - raw > TIMESTAMP_WRAP // 2:
            self._wraps += 1
        self._last = raw
        return raw + self._wraps * TIMESTAMP_WRAP

    def reset(self) -> None:
        self._last = None
        self._wraps = 0


@dataclass
class ClockMap:
    """Maps the sensor's (unwrapped) millisecond clock to host seconds.

    The offset comes from TM round trips (``observe_roundtrip``: the reply's sensor time is taken as the
    midpoint of the host's send and receive times, and the round trip with the smallest delay wins).
    While streaming, a scan can never reach the host before the sensor stamped it: when one does
    (``observe_arrival``), the sensor clock has drifted slow against the host and the offset is moved
    so that the scan is stamped at its arrival. Without any round trip, the first arrival sets the offset.
    """

    offset: float | None = None         # host seconds = sensor ms / 1000 + offset
    best_rtt: float = math.inf
    corrections: int = 0
    _history: list[float] = field(default_factory=list)

    def observe_roundtrip(self, host_sent: float, host_received: float, sensor_ms: int) -> None:
        rtt = host_received - host_sent
        if rtt < 0:
            raise ValueError("round trip ends before it starts")
        if rtt <= self.best_rtt:
            self.best_rtt = rtt
            self.offset = (host_sent + host_received) / 2 - sensor_ms / 1000.0

    def observe_arrival(self, host_received: float, sensor_ms: int) -> None:
        stamp = sensor_ms / 1000.0
        if self.offset is None or stamp + self.offset > host_received:
            if self.offset is not None:
                self.corrections += 1
            self.offset = host_received - stamp

    def host_time(self, sensor_ms: int) -> float:
        if self.offset is None:
            raise ValueError("clock map has no offset yet")
        return sensor_ms / 1000.0 + self.offset

    def reset(self) -> None:
        self.offset = None
        self.best_rtt = math.inf


# -- line framing -------------------------------------------------------------------------------------
class LineSplitter:
    """Cuts a byte stream (read in arbitrary pieces) into LF-terminated lines."""

    def __init__(self, max_line: int = 4096):
        self._buf = bytearray()
        self.max_line = max_line
        self.overlong = 0

    def feed(self, data: bytes) -> list[bytes]:
        self._buf += data
        *lines, rest = self._buf.split(LF)
        self._buf = bytearray(rest)
        if len(self._buf) > self.max_line:
            # Garbage without any LF: keep only the tail, which may be the start of a real line.
            self.overlong += 1
            del self._buf[:-self.max_line]
        return [bytes(x) for x in lines]

    def clear(self) -> None:
        self._buf.clear()

    @property
    def pending(self) -> int:
        return len(self._buf)


class ScanAssembler:
    """Groups streamed lines into scans for one ScanRequest, recovering from any damage.

    ``feed(line)`` returns a finished RawScan, raises SCIPError/DeviceStatus for a damaged or error frame
    (the frame is dropped; assembly goes on with the next one), or returns None. Lines outside a frame
    that are not this request's echo are counted as ``skipped`` (garbage, replies to other commands).
    A line that ends with the echo (the start of a scan glued to the cut tail of the previous one)
    starts a new frame, so a truncated scan costs only itself.
    """

    def __init__(self, request: ScanRequest):
        self.request = request
        self._frame: list[bytes] | None = None
        self.skipped = 0

    def feed(self, line: bytes) -> RawScan | None:
        req = self.request
        if self._frame is None:
            if req.is_echo(line) or req.ends_with_echo(line):
                self._frame = []
            elif line:
                self.skipped += 1
            return None
        if line == b"":
            frame, self._frame = self._frame, None
            return decode_scan(req, frame)
        if req.is_echo(line) or req.ends_with_echo(line):
            # A new scan began before this one ended: this one was cut short.
            n = len(self._frame)
            self._frame = []
            raise SCIPError(f"scan cut short after {n} lines")
        self._frame.append(line)
        if len(self._frame) > 2 + -(-(req.readings * req.width) // BLOCK):
            self._frame = None
            raise SCIPError("scan longer than the request allows (lost its end)")
        return None

    def reset(self) -> None:
        self._frame = None
