"""What the `realistic` conditions do to a robot, measured on the simulator core (no Zenoh).

- odometry drift: drive 10 m straight at 0.5 m/s (and a 10 m square-ish loop of 2.5 m sides), stop, and
  report odometry's position error as % of the distance, over ``--seeds`` seeds, for the systematic
  error alone, the random slip alone, and both, with the heading from the wheels or from an IMU;
- base step response: time to 63 % of a 0.4 m/s step with the profile's limits;
- laser: the scan's age when published.

    .venv/bin/python bench/bench_reality.py [--seeds 20] [--profile paper]
"""

from __future__ import annotations

import argparse
import math

import numpy as np

from navlib.scenario import Scenario
from services.runtime import load_config
from services.sensor_sim.core import Simulation
from services.sensor_sim.reality import BaseDynamics

OPEN = Scenario.model_validate({"name": "open", "world": {"bounds": [-5, -10, 20, 10]},
                                "robot": {"start": [0, 0, 0]}, "goal": {"pose": [15, 0, 0]}})


def drive(cfg, seed: int, square: bool) -> float:
    sim = Simulation(OPEN.model_copy(update={"seed": seed}), cfg)
    legs = 4 if square else 1
    side = 2.5 if square else 10.0
    dist = 0.0
    for _ in range(legs):
        x0, y0 = sim.pose[:2]
        sim.command(0.5, 0.0)
        while math.hypot(sim.pose[0] - x0, sim.pose[1] - y0) < side:
            sim.advance(0.1)
        dist += math.hypot(sim.pose[0] - x0, sim.pose[1] - y0)
        if square:                              # turn left about 90 deg on the spot
            yaw0 = sim.pose[2]
            sim.command(0.0, 0.8)
            while abs(math.atan2(math.sin(sim.pose[2] - yaw0), math.cos(sim.pose[2] - yaw0))) < math.pi / 2 - 0.04:
                sim.advance(0.1)
    sim.command(0.0, 0.0)
    sim.advance(1.0)
    o, t = sim.odom_pose(), sim.pose
    rel = (t[0] - OPEN.robot.start[0], t[1] - OPEN.robot.start[1])
    err = math.hypot(o[0] - rel[0], o[1] - rel[1])
    sim.close()
    return 100.0 * err / dist


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seeds", type=int, default=20)
    ap.add_argument("--profile", default="paper")
    args = ap.parse_args()
    base = ["sim.conditions=realistic", f"robot.profile={args.profile}"]
    variants = {"systematic only": ["sim.odometry.alpha=[0,0,0,0]"],
                "slip only": ["sim.odometry.left_radius_error=0", "sim.odometry.right_radius_error=0",
                              "sim.odometry.track_error=0"],
                "both (realistic)": [],
                "both, heading wheels": ["sim.odometry.heading=wheels"],
                "both, heading imu": ["sim.odometry.heading=imu", "sim.odometry.imu_heading_bias=0.005",
                                      "sim.odometry.imu_heading_noise=0.005"]}
    print(f"odometry error after the drive, % of the distance ({args.seeds} seeds, profile {args.profile})")
    print(f"{'':<20} {'10 m straight: mean':>20} {'p90':>6} {'max':>6}   "
          f"{'4 x 2.5 m square: mean':>23} {'p90':>6} {'max':>6}")
    for name, extra in variants.items():
        cfg = load_config(overrides=base + extra)
        row = []
        for square in (False, True):
            e = np.array([drive(cfg, s, square) for s in range(args.seeds)])
            row += [e.mean(), np.percentile(e, 90), e.max()]
        print(f"{name:<20} {row[0]:>20.2f} {row[1]:>6.2f} {row[2]:>6.2f}   "
              f"{row[3]:>23.2f} {row[4]:>6.2f} {row[5]:>6.2f}")
    cfg = load_config(overrides=base)
    b = BaseDynamics(cfg.sim.base, cfg.robot)
    b.command(0.0, 0.4, 0.0)
    t, h = 0.0, 0.001
    while b.step(t + h, h)[0] < 0.632 * 0.4:
        t += h
    print(f"base: a 0.4 m/s step reaches 63 % after {t:.3f} s (latency {cfg.sim.base.latency} s, time constant "
          f"{cfg.sim.base.time_constant} s, {cfg.robot.max_linear_accel} m/s^2)")
    print(f"laser: each scan is {cfg.sim.laser.latency * 1e3:.0f} ms old when published; sweep "
          f"{cfg.sim.laser.sweep_time * 1e3:.0f} ms, skew {'on' if cfg.sim.laser.skew else 'off'}")


if __name__ == "__main__":
    main()
