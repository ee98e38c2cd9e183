"""SCIP 2.0 codec pinned to the protocol documents, and the Hokuyo driver against the byte-level URG."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.hokuyo import scip
from services.hokuyo.driver import HokuyoDriver
from zenav.emulators import EmulatorLoop, FaultPlan, PtyLink, TcpLink, UrgEmulator, UrgModel
from zenav.testing import wait_until

# The URG-04LX's PP reply as the SCIP 2.0 / URG-04LX documents print it.
PP_DOC = [b"DMIN:20;4", b"DMAX:5600;_", b"ARES:1024;\\",
          b"AMIN:44;7", b"AMAX:725;o", b"AFRT:384;6", b"SCAN:600;e"]


def doc_checksum(data: bytes) -> bytes:
    return bytes(((sum(data) & 0x3F) + 0x30,))


# -- codec --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("chars, value", [(b"CB", 1234), (b"1Dh", 5432), (b"m2@0", 16000000)])
def test_encoding_examples_from_the_spec(chars, value):
    assert scip.decode(chars) == value
    assert scip.encode(value, len(chars)) == chars


@given(st.integers(2, 4).flatmap(lambda w: st.tuples(st.just(w), st.integers(0, (1 << (6 * w)) - 1))))
def test_encode_decode_round_trip(wv):
    width, value = wv
    chars = scip.encode(value, width)
    assert len(chars) == width and all(0x30 <= c <= 0x6F for c in chars)
    assert scip.decode(chars) == value


def test_decode_rejects_characters_outside_the_encoding():
    with pytest.raises(scip.SCIPError):
        scip.decode(b"C\x20")


@pytest.mark.parametrize("line, status", [(b"00P", "00"), (b"99b", "99"), (b"0Ee", "0E"), (b"0", "0"), (b"E", "E")])
def test_status_lines(line, status):
    assert scip.status_of(line) == status


def test_status_line_with_a_wrong_checksum_is_rejected():
    with pytest.raises(scip.SCIPError):
        scip.status_of(b"00Q")


def test_pp_lines_from_the_document_parse_with_the_checksum_excluding_the_semicolon():
    kv = dict(scip.parse_key_value(line) for line in PP_DOC)
    assert kv["DMIN"] == "20" and kv["DMAX"] == "5600" and kv["AFRT"] == "384"
    p = scip.SensorParams.from_pp(kv)
    assert (p.dmin, p.dmax, p.ares, p.amin, p.amax, p.afrt, p.scan_rpm) == (20, 5600, 1024, 44, 725, 384, 600)
    assert p.angle(384) == 0.0
    assert p.angle(44) == pytest.approx(math.radians(-119.53125))
    assert p.angle(725) == pytest.approx(math.radians(119.8828125))
    assert p.scan_period == pytest.approx(0.1)
    assert scip.parse_key_value(b"PROT:SCIP 2.0;N") == ("PROT", "SCIP 2.0")


def test_kv_line_with_a_bad_checksum_is_rejected():
    with pytest.raises(scip.SCIPError):
        scip.parse_key_value(b"DMIN:20;5")
    with pytest.raises(scip.SCIPError):
        scip.parse_key_value(b"DMIN:21;4")


def _frame(values: list[int], timestamp: int, echo: bytes = b"MD0044072501000") -> list[bytes]:
    """A streamed MD scan built by hand from the spec (not with the codec under test)."""
    data = b"".join(bytes(((v >> 12) + 0x30, ((v >> 6) & 0x3F) + 0x30, (v & 0x3F) + 0x30)) for v in values)
    ts = bytes(((timestamp >> (6 * i)) & 0x3F) + 0x30 for i in (3, 2, 1, 0))
    lines = [echo, b"99b", ts + doc_checksum(ts)]
    lines += [data[i:i + 64] + doc_checksum(data[i:i + 64]) for i in range(0, len(data), 64)]
    return lines + [b""]


def test_scan_values_straddling_64_character_blocks_decode():
    rng = np.random.default_rng(0)
    values = [int(v) for v in rng.integers(0, 5601, 682)]
    lines = _frame(values, 123456)
    # Value 21 uses characters 63..65: its first character ends line 1 of the data, the rest starts line 2.
    assert len(lines[3]) == 65 and (21 * 3) // 64 == 0 and (21 * 3 + 2) // 64 == 1
    req = scip.ScanRequest(44, 725)
    asm = scip.ScanAssembler(req)
    out = [asm.feed(line) for line in lines]
    raw = out[-1]
    assert raw.timestamp == 123456
    assert raw.values.tolist() == values


def test_assembler_recovers_after_bad_checksum_truncation_and_garbage():
    req = scip.ScanRequest(44, 725)
    asm = scip.ScanAssembler(req)
    good = [_frame([1000 + i] * 682, 10 + i) for i in range(4)]
    bad_sum = list(good[0])
    bad_sum[5] = bytes([bad_sum[5][0] + 1]) + bad_sum[5][1:]
    cut = good[1][:10]
    cut_tail = cut[-1][:30]        # the cut line's tail glued to the next echo: no LF in between
    stream = (bad_sum + [b"garbage;;", b"123"] + cut[:-1] + [cut_tail + good[2][0]] + good[2][1:] + good[3])
    scans, errors = [], 0
    for line in stream:
        try:
            r = asm.feed(line)
        except scip.SCIPError:
            errors += 1
            continue
        if r is not None:
            scans.append(r)
    assert [s.timestamp for s in scans] == [12, 13]
    assert scans[0].values.tolist() == [1002] * 682
    assert errors == 2
    assert asm.skipped == 2


def test_device_error_status_is_reported_as_such():
    asm = scip.ScanAssembler(scip.ScanRequest(44, 725))
    asm.feed(b"MD0044072501000")
    asm.feed(b"50" + doc_checksum(b"50"))
    with pytest.raises(scip.DeviceStatus) as err:
        asm.feed(b"")
    assert err.value.status == "50" and "hardware" in str(err.value)


def test_error_codes_and_out_of_range_values_become_nan():
    p = scip.SensorParams.from_pp(dict(scip.parse_key_value(line) for line in PP_DOC))
    r = scip.ranges_m(np.array([0, 1, 19, 20, 1234, 5600, 5601]), p)
    assert np.isnan(r[:3]).all() and np.isnan(r[6])
    assert r[3:6].tolist() == pytest.approx([0.02, 1.234, 5.6])


def test_timestamp_unwraps_across_24_bits():
    u = scip.TimestampUnwrapper()
    raw = [(scip.TIMESTAMP_WRAP - 150 + 100 * k) % scip.TIMESTAMP_WRAP for k in range(5)]
    out = [u(r) for r in raw]
    assert np.diff(out).tolist() == [100] * 4
    assert out[-1] > scip.TIMESTAMP_WRAP


def test_clock_map_takes_the_fastest_round_trip_and_never_stamps_in_the_future():
    cm = scip.ClockMap()
    cm.observe_roundtrip(10.000, 10.010, 5000)      # offset 5.005
    cm.observe_roundtrip(10.100, 10.102, 5100)      # faster: offset 5.001
    cm.observe_roundtrip(10.200, 10.230, 5200)      # slower: ignored
    assert cm.offset == pytest.approx(5.001)
    assert cm.host_time(6000) == pytest.approx(11.001)
    cm.observe_arrival(11.050, 6000)                # arrived after it was taken: fine
    assert cm.offset == pytest.approx(5.001) and cm.corrections == 0
    cm.observe_arrival(11.000, 6000)                # would be stamped after its arrival: clamp
    assert cm.host_time(6000) == pytest.approx(11.000) and cm.corrections == 1


def test_line_splitter_reassembles_any_chunking():
    data = b"".join(line + b"\n" for line in _frame([777] * 682, 5))
    rng = np.random.default_rng(1)
    cuts = sorted(rng.choice(np.arange(1, len(data)), 40, replace=False))
    ls = scip.LineSplitter()
    lines = []
    for a, b in zip([0, *cuts], [*cuts, len(data)]):
        lines += ls.feed(data[a:b])
    assert lines == data.split(b"\n")[:-1]


# -- driver against the emulator ----------------------------------------------------------------------
def flat_room(now: float) -> np.ndarray:
    """2 m everywhere, no echo on steps 100..109, something 1 cm away on step 5 (an error code)."""
    r = np.full(UrgModel().steps, 2.0)
    r[100:110] = np.inf
    r[5] = 0.01
    return r


@pytest.fixture(params=["pty", "tcp"])
def urg_link(request, tmp_path):
    def make(**kw):
        emu = UrgEmulator(kw.pop("ranges_at", flat_room), **kw)
        if request.param == "pty":
            link = PtyLink(emu, tmp_path / "ttyACM0", 1_000_000)
            url = link.path
        else:
            link = TcpLink(emu, 0, None)
            url = link.url
        return emu, link, url
    return make


def collect(driver: HokuyoDriver, n: int, timeout: float = 5.0):
    scans = []
    driver.run(lambda s, info: scans.append(s), lambda: len(scans) >= n)
    return scans


@pytest.mark.parametrize("boot_scip2", [False, True], ids=["scip1.1", "scip2.0"])
def test_handshake_from_either_protocol_then_streams(urg_link, boot_scip2):
    emu, link, url = urg_link(boot_scip2=boot_scip2)
    with EmulatorLoop([link]) as loop:
        drv = HokuyoDriver(url)
        info = drv.connect()
        doc = scip.SensorParams.from_pp(dict(scip.parse_key_value(x) for x in PP_DOC))
        assert info.params == doc.__class__(**{**doc.__dict__, "model": "URG-04LX(Hokuyo Automatic Co.,Ltd.)"})
        assert info.version["PROD"] == "SOKUIKI Sensor URG-04LX"
        assert info.request.readings == 682
        assert info.angle_min == pytest.approx(math.radians(-119.53125))
        scans = [s for s in (drv.read_scan(1.0) for _ in range(3)) if s is not None]
        drv.close()
        wait_until(lambda: emu.commands[-1] == "QT", 2.0, "QT at the sensor after close")
        with loop.lock:
            commands = list(emu.commands)
            streaming = emu.stream is not None
    assert commands[:5] == ["QT", "SCIP2.0", "VV", "PP", "II"]
    assert "TM1" in commands and not streaming
    assert len(scans) == 3
    s = scans[0]
    assert s.raw[0] == 2000 and np.isnan(s.ranges[100:110]).all() and np.isnan(s.ranges[5])
    assert s.raw[5] < 20 and s.raw[100] == 0
    assert np.diff([x.stamp for x in scans]) == pytest.approx([0.1, 0.1], abs=0.01)


def test_a_stream_left_running_is_stopped_before_the_handshake(urg_link):
    emu, link, url = urg_link(faults=FaultPlan(stale_stream=True))
    with EmulatorLoop([link]):
        drv = HokuyoDriver(url)
        scans = collect(drv, 3)
    assert len(scans) == 3
    assert drv.stats["reconnects"] == 0


def test_stamps_are_host_time_of_the_measurement(urg_link):
    """The scan is stamped when the sensor measured it (TM-synced), not when it arrived ~70 ms later."""
    emu, link, url = urg_link(clock_start_ms=scip.TIMESTAMP_WRAP - 250)   # the 24-bit clock wraps in 0.25 s
    with EmulatorLoop([link]) as loop:
        drv = HokuyoDriver(url)
        scans = collect(drv, 8)
        with loop.lock:
            measured = dict(emu.sent_stamps)
    errors = [s.stamp - measured[s.sensor_ms % scip.TIMESTAMP_WRAP] for s in scans]
    assert max(abs(e) for e in errors) < 0.010         # typically under 1 ms (TM round trips ~0.3 ms)
    assert scans[-1].sensor_ms > scip.TIMESTAMP_WRAP          # unwrapped
    assert np.all(np.diff([s.stamp for s in scans]) > 0.05)


def test_rs232_rate_skips_scans_like_the_real_sensor(tmp_path):
    """At 115200 baud an MD scan of 682 readings (~2.1 kB) needs ~185 ms: every other scan is skipped."""
    emu = UrgEmulator(flat_room)
    link = PtyLink(emu, tmp_path / "ttyUSB0", 115200)
    with EmulatorLoop([link]) as loop:
        drv = HokuyoDriver(link.path, baudrate=115200)
        scans = collect(drv, 4)
        with loop.lock:
            skipped = emu.scans_skipped
    gaps = np.diff([s.stamp for s in scans])
    assert np.all(gaps > 0.15) and np.all(gaps < 0.35)
    assert skipped >= 3
