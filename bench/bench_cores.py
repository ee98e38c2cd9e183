"""Per-cycle time of the two pure cores on a cluttered scene: the local map (update + renew) and the
behavior decision (selector + FSTM with clustering and path adjustment).

The robot drives through the paper's crowded field (``paper_c_crowd``, Fig. 7c; no global planner, so
FSTM and CFM do the work) in closed loop: a numpy ray caster gives the scan, a unicycle integrates the
command. Episodes repeat until ``--cycles`` cycles are timed, for the paper's 181-beam 180 deg laser
and the URG-04LX's 682 beams over 240 deg. Prints median, p99 and max per core, and the decision time
on the cycles where FSTM/CFM ran (the paper reports 0.015 ms for computing its collision-free path).

    .venv/bin/python bench/bench_cores.py [--cycles 1000] [--scenario paper_c_crowd]
"""

from __future__ import annotations

import argparse
import math
import time

import numpy as np

from schemas import Module, NavState
from services.behavior import BehaviorCore
from services.local_map import LocalMapCore
from services.runtime import load_config
from zenav import scenario
from zenav.geometry import box_corners

PAPER_PATH_MS = 0.015
TARGET_MS = 0.5
LASERS = {
    "paper 181 beams / 180 deg": np.linspace(-math.pi / 2, math.pi / 2, 181),
    "URG-04LX 682 beams / 240 deg": (np.arange(44, 726) - 384) * 2 * math.pi / 1024,
}


def raycast(pose, angles, segments, circles, range_max):
    x, y, yaw = pose
    dx, dy = np.cos(angles + yaw), np.sin(angles + yaw)
    sx, sy = segments[:, 0], segments[:, 1]
    ex, ey = segments[:, 2] - sx, segments[:, 3] - sy
    den = dx[:, None] * ey[None] - dy[:, None] * ex[None]
    qx, qy = sx[None] - x, sy[None] - y
    with np.errstate(divide="ignore", invalid="ignore"):
        t = (qx * ey[None] - qy * ex[None]) / den
        u = (qx * dy[:, None] - qy * dx[:, None]) / den
    hit = (np.abs(den) > 1e-12) & (t > 0) & (u >= 0) & (u <= 1)
    r = np.where(hit, t, np.inf).min(axis=1)
    for cx, cy, cr in circles:
        b = (x - cx) * dx + (y - cy) * dy
        disc = b * b - ((x - cx) ** 2 + (y - cy) ** 2 - cr * cr)
        with np.errstate(invalid="ignore"):
            hit_t = -b - np.sqrt(disc)
        r = np.minimum(r, np.where((disc >= 0) & (hit_t > 0), hit_t, np.inf))
    r[r >= range_max] = np.inf
    return r


def measure(sc, angles, cycles, noise, seed):
    cfg = load_config()
    boxes, circles = sc.boxes(), sc.circles()
    segments = np.array([np.concatenate((c[i], c[(i + 1) % 4]))
                         for c in (box_corners(*b) for b in boxes) for i in range(4)])
    rng = np.random.default_rng(seed)
    t_map, t_dec, t_fstm, points, episodes, reached = [], [], [], [], 0, 0
    while len(t_map) < cycles:
        episodes += 1
        local_map, core = LocalMapCore(cfg.local_map, cfg.robot), BehaviorCore(cfg)
        core.set_goal(sc.goal.pose, sc.goal.tolerance, "bench")
        pose = np.array(sc.robot.start, dtype=float)
        dt = 0.1
        for k in range(int(sc.time_limit / dt)):
            ranges = raycast(pose, angles, segments, circles, 5.6)
            ranges = ranges + rng.normal(0.0, noise, len(ranges))
            t0 = time.perf_counter()
            local_map.process(k * dt, tuple(pose), ranges, angles, 0.02, 5.6)
            t1 = time.perf_counter()
            d = core.step(k * dt, tuple(pose), local_map.points())
            t2 = time.perf_counter()
            t_map.append(t1 - t0)
            t_dec.append(t2 - t1)
            points.append(len(local_map))
            if d.module in (Module.FSTM, Module.CFM):
                t_fstm.append(t2 - t1)
            if d.nav_state == NavState.SUCCEEDED:
                reached += 1
                break
            for _ in range(5):
                pose += (d.linear * math.cos(pose[2]) * dt / 5, d.linear * math.sin(pose[2]) * dt / 5,
                         d.angular * dt / 5)
            if len(t_map) >= cycles and episodes > 1:
                break
    return (np.array(t_map) * 1e3, np.array(t_dec) * 1e3, np.array(t_fstm) * 1e3, np.array(points),
            episodes, reached)


def row(name, ms):
    if len(ms) == 0:
        return f"  {name:<44s} (no cycles)"
    flag = "ok" if np.median(ms) <= TARGET_MS else f"ABOVE the {TARGET_MS} ms target"
    return (f"  {name:<44s} median {np.median(ms):7.3f} ms   p99 {np.percentile(ms, 99):7.3f} ms   "
            f"max {ms.max():7.3f} ms   n={len(ms):5d}   {flag}")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cycles", type=int, default=1000, help="timed cycles per laser (at least)")
    ap.add_argument("--scenario", default="paper_c_crowd")
    ap.add_argument("--noise", type=float, default=0.01, help="range noise sigma, m")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    sc = scenario.load(args.scenario)
    print(f"scenario {sc.name}: {len(sc.boxes())} boxes, {len(sc.circles())} cylinders; no global plan "
          f"(FSTM/CFM do the avoiding); noise {args.noise} m")
    for name, angles in LASERS.items():
        t_map, t_dec, t_fstm, pts, episodes, reached = measure(sc, angles, args.cycles, args.noise, args.seed)
        print(f"{name}: {len(t_map)} cycles in {episodes} episodes ({reached} reached the goal), "
              f"local map {int(np.median(pts))} points median, {pts.max()} max")
        print(row("local map (update + clear + renew)", t_map))
        print(row("behavior decision (all cycles)", t_dec))
        print(row("behavior decision (FSTM/CFM cycles)", t_fstm))
    print(f"paper (Kang et al. 2008, Pentium IV 1.86 GHz): {PAPER_PATH_MS} ms to compute the collision-free path")


if __name__ == "__main__":
    main()
