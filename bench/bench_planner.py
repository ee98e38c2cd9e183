"""Planner figures: plan time on every MRPB start/goal test, replan cost, and the replan round trip over Zenoh.

    .venv/bin/python bench/bench_planner.py [--repeats 20] [--queries 100] [--skip-zenoh]

Plan time is PlannerCore.plan() (cost update, search, smoothing) on the 380 x 380 cell, 0.1 m MRPB maps,
for today's planner and, side by side in the same run, the one before it (bench/planner_baseline.py).
Length is the smoothed path's, clearance the smallest static-map clearance along it (m).
The round trip is a real ``python -m services.planner --map maze`` process behind an in-process router,
asked by a client session; "beyond plan" is the round trip minus the plan_time the reply reports.
"""

from __future__ import annotations

import argparse
import statistics
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from schemas import Keys, Pose, ReplanReply, ReplanRequest, keys  # noqa: E402
from services.planner.core import PlannerCore  # noqa: E402
from bench.planner_baseline import BaselinePlannerCore  # noqa: E402
from services.runtime import load_config  # noqa: E402
from navlib.mapio import load_map_yaml, load_mrpb_tests  # noqa: E402
from zenav.testing import MRPB_DATA  # noqa: E402

MRPB = MRPB_DATA


def ms(values) -> str:
    a = np.asarray(values) * 1e3
    return f"median {np.median(a):6.2f}  p99 {np.percentile(a, 99):6.2f}  max {a.max():6.2f} ms"


def wall_across(poses: np.ndarray, ahead: float, width: float = 1.2) -> np.ndarray:
    """Points of a wall ``width`` wide across the path, ``ahead`` metres along it (what PRM sends)."""
    xy = poses[:, :2]
    seg = np.hypot(*np.diff(xy, axis=0).T)
    along = np.concatenate([[0.0], np.cumsum(seg)])
    k = int(np.clip(np.searchsorted(along, ahead), 1, len(xy) - 1))
    d = (xy[k] - xy[k - 1]) / max(seg[k - 1], 1e-9)
    at = xy[k - 1] + d * (ahead - along[k - 1])
    normal = np.array([-d[1], d[0]])
    return at + np.outer(np.linspace(-width / 2, width / 2, 25), normal)


def path_clearance(core, poses: np.ndarray) -> float:
    """Smallest static-map clearance (m, cell centre to obstacle edge) at points every half cell along."""
    xy = poses[:, :2]
    pts = [xy[:1]]
    for a, b in zip(xy[:-1], xy[1:]):
        n = max(int(np.ceil(np.hypot(*(b - a)) / (core.res / 2))), 1)
        pts.append(a + np.outer(np.linspace(0, 1, n + 1)[1:], b - a))
    cells = core.grid.world_to_cell(np.vstack(pts))
    return float(core.clearance(-np.inf)[cells[:, 0], cells[:, 1]].min())


def pct(values, q) -> float:
    return float(np.percentile(np.asarray(values) * 1e3, q))


def bench_plans(repeats: int) -> None:
    """Old (bench/planner_baseline.py, the planner at 03157e7) and new planner on the same tests, one run;
    and the new one with its path centring off (``planner.centre_margin: 0``), which shows what centring
    costs in time and changes in length and clearance."""
    cfg = load_config()
    print(f"== plan time on MRPB maps, old (MCP Dijkstra) vs new (numba A*), {repeats} repeats per test; "
          f"robot radius {cfg.robot.radius} m")
    print(f"{'map':32s}{'test':>5s}{'len old':>9s}{'len new':>9s}{'clr old':>9s}{'clr new':>9s}"
          f"{'p50 old':>9s}{'p50 new':>9s}{'max old':>9s}{'max new':>9s}")
    labels = ("old", "new", "new, centring off")
    times = {label: [] for label in labels}
    replans = {label: [] for label in labels}
    builds = {label: [] for label in labels}
    worst_ratio = 0.0
    centring = []          # (centred / uncentred length, centred clearance - uncentred clearance)
    flat = cfg.planner.model_copy(update={"centre_margin": 0.0})
    for yaml_path in sorted(MRPB.glob("*/map.yaml")):
        name = yaml_path.parent.name
        grid = load_map_yaml(yaml_path)
        cores = {}
        for label, cls, planner_cfg in (("old", BaselinePlannerCore, cfg.planner), ("new", PlannerCore, cfg.planner),
                                        ("new, centring off", PlannerCore, flat)):
            t0 = time.perf_counter()
            cores[label] = cls(grid, planner_cfg, cfg.robot)
            builds[label].append(time.perf_counter() - t0)
        for k, ((sx, sy, _), (gx, gy, gyaw)) in enumerate(load_mrpb_tests(yaml_path.parent), 1):
            row = {}
            for label, core in cores.items():
                first = core.plan((sx, sy), (gx, gy), 0.0, gyaw)
                ts = [core.plan((sx, sy), (gx, gy), 0.0, gyaw).plan_time for _ in range(repeats)]
                times[label] += ts
                clr = path_clearance(cores["new"], first.poses) if first.ok else float("nan")
                row[label] = (first, ts, clr)
                if first.ok:
                    # PRM: a wall 2 m ahead; the plan updates the cost grid once, then reuses it.
                    t = 10.0 * k
                    core.register_obstacles(wall_across(first.poses, 2.0), t)
                    replans[label].append(core.plan((sx, sy), (gx, gy), t, gyaw).plan_time)
                    core.clear_replan_layer()
            (fo, to, co), (fn, tn, cn), (ff, _, cf) = row["old"], row["new"], row["new, centring off"]
            if fo.ok and fn.ok:
                worst_ratio = max(worst_ratio, fn.length / fo.length)
            if fn.ok and ff.ok:
                centring.append((fn.length / ff.length, cn - cf))
            print(f"{name:32s}{k:5d}{fo.length:9.2f}{fn.length:9.2f}{co:9.3f}{cn:9.3f}"
                  f"{statistics.median(to) * 1e3:9.2f}{statistics.median(tn) * 1e3:9.2f}"
                  f"{max(to) * 1e3:9.2f}{max(tn) * 1e3:9.2f}")
    print(f"{'ms':46s}{'p50':>8s}{'p95':>8s}{'max':>8s}")
    for what, d in (("plan", times), ("plan with a new PRM wall", replans), ("core build per map", builds)):
        for label in labels:
            v = d[label]
            print(f"{what + ' ' + label:46s}{pct(v, 50):8.2f}{pct(v, 95):8.2f}{max(v) * 1e3:8.2f}   (n={len(v)})")
    print(f"worst new/old path length: {worst_ratio:.4f}")
    ratio, gain = np.array(centring).T
    print(f"centring: length x{ratio.mean():.4f} mean, x{ratio.max():.4f} worst; clearance change "
          f"{gain.min():+.3f} .. {gain.max():+.3f} m (cell-centre clearance along the path, {len(ratio)} tests)")


def bench_round_trip(queries: int) -> None:
    from zenav.testing import Probe, Router, ServiceProcess

    maze = MRPB / "maze" / "map.yaml"
    (sx, sy, _), (gx, gy, _) = load_mrpb_tests(MRPB / "maze")[1]
    print(f"\n== planner/replan round trip over a local router ({queries} queries per case, maze test 2)")
    with Router() as router, tempfile.TemporaryDirectory() as logs, \
            ServiceProcess("planner", router.endpoint, "--map", str(maze), log_dir=logs) as svc, \
            Probe(router.endpoint) as probe:
        probe.wait_alive("planner")
        key = Keys("robot/r1").key(keys.PLANNER_REPLAN)

        def ask(req: ReplanRequest) -> tuple[float, ReplanReply]:
            t0 = time.perf_counter()
            for r in probe.session.get(key, payload=req.encode(), timeout=5.0):
                if r.ok is not None:
                    reply = ReplanReply.decode(r.ok.payload.to_bytes())
                    return time.perf_counter() - t0, reply
            raise RuntimeError(f"no reply; planner log:\n{svc.log()}")

        start, goal = Pose(x=sx, y=sy), Pose(x=gx, y=gy)
        first = ask(ReplanRequest(stamp=0.0, start=start, goal=goal, obstacles=np.zeros((0, 2), np.float32)))[1]
        wall = wall_across(np.array(first.path.poses), 2.0).astype(np.float32)
        memory = load_config().planner.replan_memory
        shifted = wall + np.float32(0.3)
        # (obstacles for query i, stamp step): stamps a memory apart make each query's wall the only one.
        cases = {
            "no obstacles": (lambda i: np.zeros((0, 2), np.float32), 0.1),
            "same wall again (layer unchanged)": (lambda i: wall, 0.1),
            "a new wall each time (layer rebuilt)": (lambda i: wall if i % 2 else shifted, memory + 1.0),
        }
        stamp = 1.0
        for label, (obstacles, stamp_step) in cases.items():
            rtt, plan, beyond = [], [], []
            for i in range(-5, queries):  # 5 warm-up queries
                stamp += stamp_step
                dt, reply = ask(ReplanRequest(stamp=stamp, start=start, goal=goal, obstacles=obstacles(i)))
                if i < 0:
                    continue
                rtt.append(dt)
                plan.append(reply.plan_time)
                beyond.append(dt - reply.plan_time)
            print(f"{label}:")
            print(f"   round trip   {ms(rtt)}")
            print(f"   plan_time    {ms(plan)}")
            print(f"   beyond plan  {ms(beyond)}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--queries", type=int, default=100)
    parser.add_argument("--skip-zenoh", action="store_true", help="only the in-process plan times")
    args = parser.parse_args()
    bench_plans(args.repeats)
    if not args.skip_zenoh:
        bench_round_trip(args.queries)


if __name__ == "__main__":
    main()
