"""Scan-to-command latency in realtime: a scan through the router and local_map, behavior and motor_bridge
to the ``base/cmd`` that answers it, beside the floor of three bare Zenoh hops of the same payload sizes.

    .venv/bin/python bench/bench_latency.py [--duration 20] [--rate 10] [--scenario default] [--conditions realistic]

This script plays the simulator: at ``--rate`` Hz it publishes ``base/state`` and ``pose`` (the robot
standing at the scenario's start) and then a ``scan`` (ranges from the simulator core, seq k), and times, on one
clock, the ``base/cmd`` whose ``scan_seq`` is k. Under ``--conditions realistic`` (the default) each scan is
stamped the laser's latency (100 ms) before it goes out and the base reports at 50 Hz, as the simulator
does under ``realistic``; ``ideal`` stamps a scan when it is sent. The three real service processes run against an
in-process router (127.0.0.1, scouting off), with a goal and a straight plan so behavior decides as in a
run. local_map waits for the odometry at the scan's stamp, which takes the extra way base/state ->
motor_bridge -> odom, so the critical path has five hops, not three. It also records when the ``local_map`` and ``cmd_vel`` answering scan k pass the router (this client
subscribes to them), which splits the delay per stage.

The floor: three relay processes (``--relay``) that republish, from inside the Zenoh callback, a payload
of the size the stage emits (local_map, cmd_vel, base/cmd as measured in the run); the same client
publishes scan-sized payloads into the chain. Figures: p50, p99, max in ms.
"""

from __future__ import annotations

import argparse
import os
import platform
import struct
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

HOPS = ("lat/0", "lat/1", "lat/2", "lat/3")


def relay(endpoint: str, key_in: str, key_out: str, size: int) -> None:
    """One bare hop: republish each sample's 8-byte seq padded to ``size`` bytes, from the callback."""
    import zenoh

    from services.runtime.node import in_arrival_order
    from services.runtime.zconfig import ZenohOptions

    from zenav.testing import TEST_IDENTITY

    # The harness identity: the router runs with credentials and the ACL on, as the stack's does.
    session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint], identity=TEST_IDENTITY).to_config())
    pad = bytes(max(size - 8, 0))
    pub = session.declare_publisher(key_out, congestion_control=zenoh.CongestionControl.BLOCK, express=True)
    # On the receive thread, as the services' subscriptions are (services/runtime/node.py).
    sub = session.declare_subscriber(key_in, in_arrival_order(lambda s: pub.put(s.payload.to_bytes()[:8] + pad)))
    token = session.liveliness().declare_token(f"alive/relay/{key_in}")
    try:
        sys.stdin.read()                    # until the parent closes our stdin
    finally:
        token.undeclare()
        sub.undeclare()
        pub.undeclare()
        session.close()


def stats(values_s) -> str:
    a = np.asarray(values_s, dtype=np.float64) * 1e3
    if len(a) == 0:
        return "no samples"
    return f"p50 {np.percentile(a, 50):6.2f}  p99 {np.percentile(a, 99):6.2f}  max {a.max():6.2f} ms  (n={len(a)})"


def run_stack(endpoint: str, scen_name: str, duration: float, rate: float, logs: str, laser_latency: float = 0.0,
              state_rate: float | None = None) -> tuple[dict, dict, dict]:
    from navlib import scenario as scenario_mod
    from schemas import (BaseCommand, BaseState, Goal, LaserScan, LocalGrid, Odometry, Path as PathMsg,
                         PathReason, Pose, Pose2D, VelocityCommand, keys)
    from services.runtime import load_config
    from services.sensor_sim.core import Simulation
    from services.runtime.node import in_arrival_order
    from zenav.testing import Probe, ServiceProcess

    cfg = load_config()
    scen = scenario_mod.load(scen_name)
    sim = Simulation(scen, cfg)
    laser = scen.laser.model
    ranges = sim.scan().ranges
    sim.close()
    x, y, yaw = (float(v) for v in scen.robot.start)
    gx, gy, _ = (float(v) for v in scen.goal.pose)
    plan = np.column_stack([np.linspace(x, gx, 50), np.linspace(y, gy, 50), np.full(50, np.arctan2(gy - y, gx - x))])

    sent: dict[int, float] = {}
    got = {"odom": {}, "local_map": {}, "cmd_vel": {}, "base/cmd": {}}
    seq_at_stamp: dict[float, int] = {}
    sizes = {"scan": [], "local_map": [], "cmd_vel": [], "base/cmd": []}
    lock = threading.Lock()

    def recorder(name, msg_type):
        def on_sample(sample):
            t = time.perf_counter()
            payload = sample.payload.to_bytes()
            msg = msg_type.decode(payload)
            if name == "odom":
                with lock:
                    if msg.stamp in seq_at_stamp:
                        got[name].setdefault(seq_at_stamp[msg.stamp], t)
                return
            # Any base/cmd carrying a scan seq answers that scan: "cmd" as commanded, "limit" or a collision
            # monitor's action when motor_bridge changed it on the way (watchdog and e-stop carry none).
            if msg.scan_seq >= 0:
                with lock:
                    got[name].setdefault(msg.scan_seq, t)
                    sizes[name].append(len(payload))
        return on_sample

    procs = [ServiceProcess(name, endpoint, log_dir=logs) for name in ("local_map", "behavior", "motor_bridge")]
    try:
        with Probe(endpoint) as probe:
            subs = [probe.session.declare_subscriber(probe.keys.key(k), in_arrival_order(recorder(k, t)))
                    for k, t in ((keys.ODOM, Odometry), (keys.LOCAL_MAP, LocalGrid), (keys.CMD_VEL, VelocityCommand),
                                 (keys.BASE_CMD, BaseCommand))]
            for name in ("local_map", "behavior", "motor_bridge"):
                probe.wait_alive(name, timeout=30.0)
            t0 = time.monotonic()
            probe.put(keys.GOAL, Goal(stamp=t0, pose=Pose(x=gx, y=gy), id="lat"))
            probe.put(keys.PLAN, PathMsg(stamp=t0, poses=plan, goal_id="lat", reason=PathReason.GOAL))
            # The base reports at state_rate (the scan rate when None); every scan is stamped laser_latency
            # before it goes out (its capture time), as a real laser's are: odometry at that stamp has then
            # already arrived, and local_map need not wait for it.
            per_scan = max(1, round((state_rate or rate) / rate))
            period, seq, tick = 1.0 / (rate * per_scan), 0, 0
            nxt = time.perf_counter()
            end = nxt + duration
            while nxt < end:
                stamp = time.monotonic()
                probe.put(keys.BASE_STATE, BaseState(stamp=stamp, pose=Pose(x=x, y=y, yaw=yaw)))
                probe.put(keys.POSE, Pose2D(stamp=stamp, pose=Pose(x=x, y=y, yaw=yaw)))
                if tick % per_scan == 0:
                    with lock:
                        seq_at_stamp[stamp] = seq
                    scan = LaserScan(stamp=max(0.0, stamp - laser_latency), seq=seq, angle_min=laser.angle_min,
                                     angle_increment=laser.angle_increment, range_min=laser.range_min,
                                     range_max=laser.range_max, ranges=ranges, scan_time=1.0 / rate).encode()
                    sizes["scan"].append(len(scan))
                    sent[seq] = time.perf_counter()
                    probe.put(keys.SCAN, scan)
                    seq += 1
                tick += 1
                nxt += period
                time.sleep(max(0.0, nxt - time.perf_counter()))
            deadline = time.monotonic() + 2.0
            while time.monotonic() < deadline and len(got["base/cmd"]) < len(sent) - 1:
                time.sleep(0.01)
            for s in subs:
                s.undeclare()
    finally:
        for p in procs:
            p.stop()
    with lock:
        return sent, {k: dict(v) for k, v in got.items()}, {k: int(np.median(v)) if v else 0 for k, v in sizes.items()}


def run_floor(endpoint: str, sizes: dict, count: int, rate: float) -> list[float]:
    import zenoh

    from services.runtime.node import in_arrival_order
    from services.runtime.zconfig import ZenohOptions

    out_sizes = (sizes["local_map"], sizes["cmd_vel"], sizes["base/cmd"])
    relays = [subprocess.Popen([sys.executable, __file__, "--relay", endpoint, HOPS[i], HOPS[i + 1], str(out_sizes[i])],
                               stdin=subprocess.PIPE) for i in range(3)]
    from zenav.testing import TEST_IDENTITY

    session = zenoh.open(ZenohOptions(mode="client", connect=[endpoint], identity=TEST_IDENTITY).to_config())
    got: dict[int, float] = {}
    try:
        deadline = time.monotonic() + 30.0
        while len(list(session.liveliness().get("alive/relay/**", timeout=1.0))) < 3:
            if time.monotonic() > deadline:
                raise RuntimeError("relays did not come up")
            time.sleep(0.05)

        def on_sample(sample):
            t = time.perf_counter()
            got[struct.unpack("<q", sample.payload.to_bytes()[:8])[0]] = t

        sub = session.declare_subscriber(HOPS[3], in_arrival_order(on_sample))
        pub = session.declare_publisher(HOPS[0], congestion_control=zenoh.CongestionControl.BLOCK, express=True)
        pad = bytes(max(sizes["scan"] - 8, 0))
        sent = {}
        period = 1.0 / rate
        for k in range(count + 10):        # 10 warm-up samples
            sent[k] = time.perf_counter()
            pub.put(struct.pack("<q", k) + pad)
            time.sleep(period)
        deadline = time.monotonic() + 2.0
        while len(got) < len(sent) and time.monotonic() < deadline:
            time.sleep(0.01)
        sub.undeclare()
        pub.undeclare()
        return [got[k] - sent[k] for k in sent if k >= 10 and k in got]
    finally:
        session.close()
        for r in relays:
            r.stdin.close()
            r.wait(timeout=10)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--duration", type=float, default=20.0, help="seconds of scans (default 20; 120 for a "
                                                                 "couple of minutes)")
    ap.add_argument("--rate", type=float, default=10.0, help="scans per second (default 10, the paper's laser)")
    ap.add_argument("--scenario", default="default")
    ap.add_argument("--conditions", choices=("ideal", "realistic"), default="realistic",
                    help="realistic (default): scans stamped the laser's latency before they go out and the base "
                         "reporting at 50 Hz, as sim.laser and the base under `realistic`; ideal: a scan stamped "
                         "when sent, with the base's state of that instant (local_map waits for its odometry)")
    ap.add_argument("--relay", nargs=4, metavar=("ENDPOINT", "IN", "OUT", "SIZE"), help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.relay:
        endpoint, key_in, key_out, size = args.relay
        relay(endpoint, key_in, key_out, int(size))
        return
    from zenav.testing import Router

    commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True,
                            cwd=ROOT).stdout.strip()
    print(f"machine: {platform.machine()} cpus={len(os.sched_getaffinity(0))} python {platform.python_version()}"
          f"  commit {commit}  date {time.strftime('%Y-%m-%d %H:%M')}  load {os.getloadavg()[0]:.2f}")
    with Router() as router, tempfile.TemporaryDirectory() as logs:
        from services.runtime import load_config

        real = load_config(overrides=["sim.conditions=realistic"]).sim if args.conditions == "realistic" else None
        latency = real.laser.latency if real else 0.0
        state_rate = 50.0 if real else None
        sent, got, sizes = run_stack(router.endpoint, args.scenario, args.duration, args.rate, logs, latency, state_rate)
        warm = sorted(sent)[10:]                       # the first second warms caches and JITs
        lat = [got["base/cmd"][k] - sent[k] for k in warm if k in got["base/cmd"]]
        missing = sum(k not in got["base/cmd"] for k in warm)
        print(f"== scan -> base/cmd through local_map, behavior, motor_bridge ({args.scenario}, {args.rate:g} Hz, "
              f"{args.duration:g} s, {args.conditions}: scans stamped {latency * 1e3:.0f} ms before they go out, "
              f"base state at {state_rate or args.rate:g} Hz; payload bytes {sizes})")
        print(f"scan to base/cmd        {stats(lat)}   unanswered {missing}")
        od = [got["odom"][k] - sent[k] for k in warm if k in got["odom"]]
        if not latency:
            print(f"  (odom at the scan's stamp, via motor_bridge, passes the router {stats(od)} after the scan:"
                  " local_map waits for it)")
        lm = [got["local_map"][k] - sent[k] for k in warm if k in got["local_map"]]
        cv = [got["cmd_vel"][k] - got["local_map"][k] for k in warm if k in got["cmd_vel"] and k in got["local_map"]]
        bc = [got["base/cmd"][k] - got["cmd_vel"][k] for k in warm if k in got["base/cmd"] and k in got["cmd_vel"]]
        print(f"  scan -> local_map      {stats(lm)}")
        print(f"  local_map -> cmd_vel   {stats(cv)}")
        print(f"  cmd_vel -> base/cmd    {stats(bc)}")
        floor = run_floor(router.endpoint, sizes, max(len(warm), 50), args.rate)
        print(f"floor: three bare hops  {stats(floor)}")


if __name__ == "__main__":
    main()
