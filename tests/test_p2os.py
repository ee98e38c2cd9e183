"""P2OS packet codec pinned to the Pioneer manual, and the motor_bridge backend against the emulated robot."""

from __future__ import annotations

import math
import time

import pytest
from hypothesis import given
from hypothesis import strategies as st

from services.motor_bridge import p2os
from zenav.emulators import EmulatorLoop, FaultPlan, PioneerEmulator, PtyLink, TcpLink
from zenav.emulators import pioneer as emu_mod
from zenav.testing import wait_until


# -- codec --------------------------------------------------------------------------------------------
@pytest.mark.parametrize("packet, manual", [
    (p2os.command(p2os.SYNC0), "FA FB 03 00 00 00"),
    (p2os.command(p2os.SYNC1), "FA FB 03 01 00 01"),
    (p2os.command(p2os.SYNC2), "FA FB 03 02 00 02"),
    (p2os.command(p2os.ENABLE, 1), "FA FB 06 04 3B 01 00 05 3B"),
])
def test_packets_match_the_manual(packet, manual):
    assert packet == bytes.fromhex(manual)


def test_checksum_sums_big_endian_words_and_xors_an_odd_last_byte():
    assert p2os.checksum(bytes([0x12, 0x34, 0x56, 0x78])) == 0x12 * 256 + 0x34 + 0x56 * 256 + 0x78
    assert p2os.checksum(bytes([0x12, 0x34, 0x56])) == (0x1234 ^ 0x56)
    assert p2os.checksum(bytes([0xFF, 0xFF, 0x00, 0x02])) == 0x0001      # kept to 16 bits


def test_negative_arguments_use_the_negative_integer_type():
    assert p2os.command(p2os.VEL, -300)[3:7] == bytes([p2os.VEL, p2os.ARGNINT, 300 & 0xFF, 300 >> 8])
    assert p2os.command(p2os.RVEL, 45)[3:7] == bytes([p2os.RVEL, p2os.ARGINT, 45, 0])


@given(st.binary(min_size=1, max_size=200))
def test_codec_and_emulator_checksums_agree(payload):
    """Two independent implementations of the manual's checksum."""
    assert p2os.checksum(payload) == emu_mod.checksum(payload)
    assert p2os.build(payload) == emu_mod.packet(payload)


@given(st.lists(st.integers(1, 40), min_size=1, max_size=30))
def test_reader_reassembles_packets_cut_anywhere(cuts):
    packets = [p2os.command(p2os.VEL, v) for v in (100, -200, 300)] + [PioneerEmulator().sip()]
    data = b"".join(packets)
    reader = p2os.PacketReader()
    out, i = [], 0
    for n in cuts * 10:
        out += reader.feed(data[i:i + n])
        i += n
        if i >= len(data):
            break
    out += reader.feed(data[i:])
    assert out == [pk[3:-2] for pk in packets]


def test_reader_resyncs_after_garbage_corruption_and_truncation():
    sips = [PioneerEmulator(counters_mm=(100.0 * k, 0.0)).sip() for k in range(4)]
    corrupted = bytearray(sips[1])
    corrupted[6] ^= 0x10
    truncated = sips[2][:15]
    stream = b"\x00\xfa\x13garbage\xfb" + sips[0] + bytes(corrupted) + truncated + sips[3]
    reader = p2os.PacketReader()
    got = [p2os.parse_sip(pl) for pl in reader.feed(stream)]
    assert [s.xpos for s in got] == [0, 300]
    assert reader.bad_checksums >= 1


def test_sip_fields_and_odometry():
    emu = PioneerEmulator(counters_mm=(1234.0, -50.0))
    emu.th = math.radians(90)
    emu.v, emu.w = 250.0, 20.0
    emu.motors_enabled = True
    sip = p2os.parse_sip(emu.sip()[3:-2])
    assert sip.moving and sip.motors_enabled and not sip.stalled
    assert sip.xpos == 1234 and sip.ypos == (-50) & 0x7FFF
    assert sip.thpos == 1024 and sip.rotvel == 20
    pose, v, w = p2os.Odometer().update(sip)
    assert pose == pytest.approx((1.234, -0.050, math.pi / 2), abs=1e-3)
    assert v == pytest.approx(0.25, abs=1e-3) and w == pytest.approx(math.radians(20), abs=0.01)


def test_position_counters_unwrap_both_ways():
    u = p2os.CounterUnwrapper()
    forward = [u(r) for r in (32700, 32767, 10, 100)]
    assert forward == [32700 - 32768, -1, 10, 100]     # first value 32700 reads as -68 (15-bit signed)
    u = p2os.CounterUnwrapper()
    backward = [u(r) for r in (20, 0, 32760, 32000)]
    assert backward == [20, 0, -8, -768]
    u = p2os.CounterUnwrapper()
    long_way = [u(r % 32768) for r in range(0, 70000, 3000)]
    assert long_way == list(range(0, 70000, 3000))


# -- backend against the emulator ---------------------------------------------------------------------
@pytest.fixture(params=["pty", "tcp"])
def robot(request, tmp_path):
    made = []

    def make(**kw):
        emu = PioneerEmulator(**kw)
        if request.param == "pty":
            link = PtyLink(emu, tmp_path / "ttyUSB0", 9600)
            url = link.path
        else:
            link = TcpLink(emu, 0, None)
            url = link.url
        loop = EmulatorLoop([link]).start()
        made.append(loop)
        return emu, loop, url

    yield make
    for loop in made:
        loop.stop()


def drive(backend: p2os.P2OSBackend, seconds: float):
    out = []
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        out += backend.poll(time.monotonic())
        time.sleep(0.02)
    return out


def emulator_odometry(emu: PioneerEmulator):
    return (emu.x / 1000.0, emu.y / 1000.0, emu.th)


def test_handshake_drive_and_close(robot):
    emu, loop, url = robot()
    b = p2os.P2OSBackend(url)
    b.start()
    assert b.robot == ("zenav-DX2", "Pioneer", "p2dx")
    b.command(0.3, 0.5)
    samples = drive(b, 1.2)
    with loop.lock:
        cmds = [c for c, _ in emu.packets]
        vel = [emu_mod.PioneerEmulator._int_arg(emu, a) for c, a in emu.packets if c == p2os.VEL]
        rvel = [emu_mod.PioneerEmulator._int_arg(emu, a) for c, a in emu.packets if c == p2os.RVEL]
    assert cmds[:7] == [p2os.SYNC0, p2os.SYNC1, p2os.SYNC2, p2os.OPEN, p2os.ENABLE, p2os.SETO, p2os.PULSE]
    assert vel[-1] == 300 and rvel[-1] == round(math.degrees(0.5))
    assert len(samples) >= 10                               # SIPs every 100 ms
    b.command(0.0, 0.0)
    samples = drive(b, 1.3)                                 # stops at the robot's 0.3 m/s^2 deceleration
    stamp, pose, v, w = samples[-1]
    with loop.lock:
        truth = emulator_odometry(emu)
    assert pose == pytest.approx(truth, abs=2e-3)
    assert math.hypot(pose[0], pose[1]) > 0.2 and v == 0.0 and w == 0.0
    b.close()
    wait_until(lambda: emu.state == "idle", 2.0, "the robot to be closed")
    with loop.lock:
        tail = [c for c, _ in emu.packets[-3:]]
    assert tail == [p2os.VEL, p2os.RVEL, p2os.CLOSE]


def test_a_robot_left_connected_is_closed_first(robot):
    emu, loop, url = robot(faults=FaultPlan(stale_stream=True))
    b = p2os.P2OSBackend(url)
    b.start()
    assert b.stats["closes_sent"] == 1 and b.state == "open"
    b.close()


@pytest.mark.parametrize("robot", ["pty"], indirect=True)
def test_pulse_keeps_the_robot_going_and_silence_stops_it(robot):
    # The robot's watchdog shortened from ARCOS's 2 s to 1 s (and the pulse with it) to keep the test short.
    emu, loop, url = robot(model=emu_mod.PioneerModel(watchdog=1.0))
    b = p2os.P2OSBackend(url, pulse_period=0.3)
    b.start()
    b.command(0.2, 0.0)
    drive(b, 1.8)                                          # well past the robot's watchdog
    with loop.lock:
        assert emu.watchdog_stops == 0 and emu.v == pytest.approx(200.0)
        pulses = sum(1 for c, _ in emu.packets if c == p2os.PULSE)
    assert pulses >= 4
    # A client that died without CLOSE: the robot's watchdog stops it.
    wait_until(lambda: emu.watchdog_stops == 1, 2.0, "the robot's watchdog")
    b.close()


@pytest.mark.parametrize("robot", ["tcp"], indirect=True)
def test_odometry_stays_continuous_backwards_through_the_counter_wrap(robot):
    emu, loop, url = robot()
    b = p2os.P2OSBackend(url)
    b.start()
    b.command(-0.3, 0.0)
    drive(b, 1.0)
    b.command(0.0, 0.0)
    samples = drive(b, 1.2)
    xs = [pose[0] for _, pose, _, _ in samples]
    with loop.lock:
        raw_x = int(round(emu.x)) & 0x7FFF
    assert raw_x > 32000                                   # the counter itself wrapped below zero
    assert -0.5 < xs[-1] < -0.2 and all(-0.6 < x < 0.01 for x in xs)
    b.close()
