"""The localizer's accuracy and speed on offline drives: MRPB maps and the paper suite.

Each case is a drive from the scenario's start to its goal (the planner's path on the true world,
followed at 0.5 m/s, one URG-04LX scan of 682 beams every 0.1 s from the simulator's ray caster with
its range noise), with odometry drifting by the motion model at ``zenav.locsim.REALISTIC_DRIFT``
(seeded). The filter starts from the true start with its default spread (0.5 m, 20 deg); errors are
counted from 3 s on. People of the paper's crowd scenarios walk their tracks; obstacles marked
``unknown`` (and MRPB's partially-unknown maps) are in the world but not in the localizer's map.

Printed: position and heading error against the truth (median, p99, max) per case and per suite;
time per filter update (682 beams in, ``max_beams`` used; and all 682 used); the first global update
(``global_particles``); global localization's success in the three-room map of the tests
(``zenav.locsim.THREE_ROOMS``); and the recovery time after a kidnap (the robot carried to another room
with its wheels still) with a global re-initialization (``zenav pose --global``) and with Augmented MCL's
injection (``localizer.recovery: true``), in the three rooms and on MRPB room02.

    .venv/bin/python bench/bench_localizer.py [--suite mrpb paper] [--seeds 1] [--limit N] [--set S.K=V]
        [--versus localizer.learn_unknown=false] [--skip timing global kidnap global-mrpb search-timing]

``--versus`` runs the accuracy drives a second time with its overrides and prints the two side by side.
"""

from __future__ import annotations

import argparse
import math
import os
import time
from pathlib import Path

import numpy as np

from navlib import scenario as scenario_mod
from navlib.geometry import compose, relative
from services.localizer import kernels
from services.localizer.core import GLOBAL, TRACKING, Localizer, select_beams
from services.runtime.config import load_config
from services.sensor_sim.core import MoverTrack
from zenav.locsim import REALISTIC_DRIFT, THREE_ROOMS, Scanner, drift_odometry, make_drive, pose_error, spin

PAPER = ("default", "paper_a_corridor", "paper_b_utrap", "paper_c_crowd", "paper_d_dynamic")
SETTLE = 30                       # scans (3 s) before errors are counted
TARGET_MEDIAN, TARGET_P99, TARGET_HEADING = 0.05, 0.15, 1.0


def data_dir() -> Path:
    return Path(os.environ.get("ZENAV_DATA") or Path(__file__).resolve().parents[2] / "shared" / "data")


def cases(suites: list[str]) -> list[tuple[str, scenario_mod.Scenario]]:
    out = []
    if "mrpb" in suites:
        from zenav.benchmarks import mrpb_scenarios

        for sc in mrpb_scenarios(data_dir(), include_dynamic=False):
            out.append(("mrpb-unknown" if "partially_unknown" in sc.name else "mrpb", sc))
    if "paper" in suites:
        for name in PAPER:
            sc = scenario_mod.load(name)
            out.append(("paper", sc.model_copy(update={"laser": sc.laser.model_copy(
                update={"profile": "urg04lx", "noise": max(sc.laser.noise, 0.01)})})))
    return out


def drive_case(sc, cfg, seed: int):
    """(errors K x 2 from SETTLE on, update times s, statuses, unknown cells learned)."""
    drive = make_drive(sc, cfg, drift=REALISTIC_DRIFT, seed=seed)
    scanner = Scanner(sc, cfg, seed=seed)
    movers = [MoverTrack(m) for m in sc.moving]
    try:
        loc = Localizer(sc.planner_grid(cfg.localizer.map_resolution), cfg.localizer, seed=seed)
        loc.set_pose(tuple(drive.truth[0]))
        lp = scanner.laser
        errs, times, states = [], [], []
        for k, (tp, op) in enumerate(zip(drive.truth, drive.odom)):
            people = None
            if movers:
                for m in movers:
                    m.step(0.1, tuple(tp[:2]), cfg.robot.radius)
                people = np.array([(*m.position(m.clock), m.radius) for m in movers])
                # the drive does not wait for people: one the robot would stand in is taken out of the
                # scene for that scan (scans from inside a cylinder are not a laser's)
                inside = np.hypot(people[:, 0] - tp[0], people[:, 1] - tp[1]) < people[:, 2] + cfg.robot.radius + 0.05
                people[inside, :2] = (-100.0, -100.0)
            ranges = scanner.scan(tp, people)
            t0 = time.perf_counter()
            est = loc.update(0.1 * k, tuple(op), ranges, scanner.angles, lp.range_min, lp.range_max)
            if est.updated:
                times.append(time.perf_counter() - t0)
            if k >= SETTLE:
                errs.append(pose_error(est.pose, tp))
                states.append(est.status)
    finally:
        scanner.close()
    return np.asarray(errs).reshape(-1, 2), times, states, loc.field.learned


def stats(err: np.ndarray) -> str:
    return (f"median {np.median(err[:, 0]) * 100:5.1f} cm  p99 {np.percentile(err[:, 0], 99) * 100:5.1f} cm  "
            f"max {err[:, 0].max() * 100:6.1f} cm  heading median {math.degrees(np.median(err[:, 1])):4.2f} deg  "
            f"p99 {math.degrees(np.percentile(err[:, 1], 99)):5.2f} deg")


def accuracy(suites, cfg, seeds: int, limit: int | None) -> dict[str, np.ndarray]:
    print("## accuracy on drives (REALISTIC_DRIFT odometry, URG-04LX 682 beams, errors from 3 s on)")
    by_suite: dict[str, list] = {}
    all_times: list[float] = []
    chosen = cases(suites)[:limit] if limit else cases(suites)
    for suite, sc in chosen:
        for seed in range(seeds):
            err, times, states, learned = drive_case(sc, cfg, seed)
            all_times += times
            by_suite.setdefault(suite, []).append(err)
            lost = sum(s != TRACKING for s in states) / max(1, len(states))
            print(f"{suite:13s} {sc.name:40s} s{seed} {len(err):4d} scans  {stats(err)}  not tracking {lost:4.0%}  "
                  f"learned {learned:4d} cells", flush=True)
    print()
    for suite, errs in by_suite.items():
        e = np.vstack(errs)
        ok = (np.median(e[:, 0]) <= TARGET_MEDIAN and np.percentile(e[:, 0], 99) <= TARGET_P99
              and math.degrees(np.median(e[:, 1])) <= TARGET_HEADING)
        print(f"SUITE {suite:13s} {len(errs):3d} drives {len(e):6d} scans  {stats(e)}  "
              f"targets (<= 5 cm, <= 1 deg, p99 <= 15 cm): {'met' if ok else 'NOT met'}")
    t = np.asarray(all_times) * 1e3
    print(f"\nupdate time over all drives ({len(t)} updates, max_beams {cfg.localizer.max_beams} of 682, "
          f"KLD-sized sets): median {np.median(t):.2f} ms  p99 {np.percentile(t, 99):.2f} ms")
    return {k: np.vstack(v) for k, v in by_suite.items()}


def timing(cfg) -> None:
    """One scan of 682 beams against a tracking set and against a global set; the kernel compiled and not."""
    from zenav.benchmarks import mrpb_scenarios

    print("\n## time per update, 682-beam scans, MRPB office02 (380 x 380 cells)")
    sc = next(s for s in mrpb_scenarios(data_dir(), include_dynamic=False) if s.name == "mrpb_office02_1")
    scanner = Scanner(sc, cfg, seed=0)
    try:
        grid = sc.planner_grid(cfg.planner.resolution)
        start = tuple(sc.robot.start)
        ranges = scanner.scan(start)
        lp = scanner.laser
        for label, overrides, n in (("max_beams 60", [], 300),
                                    ("all 682 beams", ["localizer.max_beams=682"], 300),
                                    ("max_beams 60", [], 4000),
                                    ("all 682 beams", ["localizer.max_beams=682"], 4000)):
            c = load_config(overrides=overrides).localizer
            times = []
            rng = np.random.default_rng(0)
            for rep in range(60):
                loc = Localizer(grid, c, seed=rep)
                loc.set_pose(start, 0.05, 0.02)
                loc.update(0.0, (0.0, 0.0, 0.0), ranges, scanner.angles, lp.range_min, lp.range_max)
                # a set of n around the start (KLD would have shrunk it after the first update)
                loc.s.particles = np.asarray(start) + rng.normal(0.0, [0.05, 0.05, 0.02], (n, 3))
                loc.s.log_w = np.zeros(n)
                t0 = time.perf_counter()
                loc.update(0.1, (0.1, 0.0, 0.0), ranges, scanner.angles, lp.range_min, lp.range_max)
                times.append(time.perf_counter() - t0)
            t = np.asarray(times) * 1e3
            print(f"{label:36s} {n:5d} particles: median {np.median(t):6.2f} ms  p99 {np.percentile(t, 99):6.2f} ms")
        loc = Localizer(grid, cfg.localizer, seed=0)
        beams = select_beams(ranges, scanner.angles, lp.range_min, lp.range_max, (0, 0, 0), 60)
        particles = np.tile(np.asarray(start), (300, 1))
        out = np.empty((300, len(beams.bx)))
        f = loc.field
        args = (particles, beams.bx, beams.by, f.field, f.unknown, grid.origin[0], grid.origin[1], grid.resolution,
                f.max_dist, out)
        for fn, label in ((kernels.endpoint_distances, "compiled"), (kernels.endpoint_distances.py_func, "python")):
            reps = 200 if label == "compiled" else 3
            t0 = time.perf_counter()
            for _ in range(reps):
                fn(*args)
            print(f"endpoint lookup kernel, 300 x 60, {label:8s}: {(time.perf_counter() - t0) / reps * 1e3:8.3f} ms")
    finally:
        scanner.close()


def global_rooms(cfg) -> None:
    print("\n## global localization, three-room map (zenav.locsim.THREE_ROOMS), spinning on the spot")
    sc = scenario_mod.Scenario.model_validate(THREE_ROOMS)
    grid = sc.planner_grid(cfg.localizer.map_resolution)
    starts = [(9.5, 2.8, 0.5), (1.8, 2.4, -2.0), (6.5, 3.5, 3.0), (2.5, 1.2, 1.0), (10.5, 2.0, -1.0), (5.0, 1.2, 0.0)]
    found, times = 0, []
    runs = 0
    for start in starts:
        for seed in range(3):
            runs += 1
            truth = spin(start, 80)
            odom = drift_odometry(truth, REALISTIC_DRIFT, seed)
            scanner = Scanner(sc, cfg, seed=seed)
            try:
                loc = Localizer(grid, cfg.localizer, seed=seed)
                loc.set_global()
                lp = scanner.laser
                conv = None
                for k, (tp, op) in enumerate(zip(truth, odom)):
                    est = loc.update(0.1 * k, tuple(op), scanner.scan(tp), scanner.angles, lp.range_min, lp.range_max)
                    if conv is None and est.status == TRACKING:
                        conv = k
                e = pose_error(est.pose, truth[-1])
            finally:
                scanner.close()
            if conv is not None and e[0] < 0.15:
                found += 1
                times.append(conv * 0.1)
    print(f"found the robot in {found} of {runs} runs (6 starts x 3 seeds); time to converge median "
          f"{np.median(times):.1f} s, max {max(times):.1f} s (4000 particles, 0.8 rad/s spin)")


def _kidnap_run(sc, grid, truth, odom, k0: int, mode: str, seed: int, overrides: tuple[str, ...] = ()):
    """(seconds after the kidnap at scan k0 until the estimate is back within 0.2 m for good, or None;
    seconds until the state is not ``tracking``, or None)."""
    c = load_config(overrides=[*overrides, *(["localizer.recovery=true"] if mode == "recovery" else [])]).localizer
    scanner = Scanner(sc, load_config(), seed=seed)
    try:
        loc = Localizer(grid, c, seed=seed)
        loc.set_pose(tuple(truth[0]), 0.05, 0.02)
        lp = scanner.laser
        recovered, lost_at = None, None
        for k, (tp, op) in enumerate(zip(truth, odom)):
            if mode == "global" and k == k0:
                loc.set_global()          # what `zenav pose --global` does
            est = loc.update(0.1 * k, tuple(op), scanner.scan(tp), scanner.angles, lp.range_min, lp.range_max)
            if k < k0:
                continue
            if lost_at is None and est.status != TRACKING:
                lost_at = (k - k0) * 0.1
            ok = pose_error(est.pose, tp)[0] < 0.2 and est.status != GLOBAL
            if ok and recovered is None:
                recovered = (k - k0) * 0.1
            elif not ok:
                recovered = None
    finally:
        scanner.close()
    return recovered, lost_at


def _carried(first: np.ndarray, second: np.ndarray, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Truth and odometry of a robot carried from the end of ``first`` to the start of ``second``: the
    wheels do not turn while it is carried, so odometry goes on from where it was."""
    truth = np.vstack((first, second))
    odom = drift_odometry(truth, REALISTIC_DRIFT, seed)
    k0 = len(first)
    tail = [compose(tuple(odom[k0 - 1]), relative(tuple(second[0]), tuple(t))) for t in second]
    return truth, np.vstack((odom[:k0], tail))


def kidnap(cfg) -> None:
    print("\n## kidnap recovery: the robot carried to another room with its wheels still; "
          "`global` = re-initialized over the free space at the kidnap (zenav pose --global), "
          "`recovery` = Augmented MCL's injection (localizer.recovery: true)")
    sc = scenario_mod.Scenario.model_validate(THREE_ROOMS)
    grid = sc.planner_grid(cfg.localizer.map_resolution)
    pairs = [((9.5, 2.8, 0.5), (1.8, 2.4, 0.0)), ((1.8, 2.4, -2.0), (6.5, 3.5, 3.0)),
             ((6.5, 3.5, 1.0), (10.5, 2.0, -1.0))]
    for mode in ("global", "recovery"):
        rec, lost = [], []
        for i, (a, b) in enumerate(pairs):
            for seed in range(2):
                truth, odom = _carried(spin(a, 30), spin(b, 150), seed)
                r, l_ = _kidnap_run(sc, grid, truth, odom, 31, mode, seed)
                rec.append(r)
                lost.append(l_)
        ok = [r for r in rec if r is not None]
        seen = [x for x in lost if x is not None]
        print(f"three rooms, {mode:8s}: recovered in {len(ok)} of {len(rec)} kidnaps"
              + (f", median {np.median(ok):.1f} s, max {max(ok):.1f} s" if ok else "")
              + (f"; reported not tracking after median {np.median(seen):.1f} s" if seen else ""), flush=True)
    from zenav.benchmarks import mrpb_scenarios

    scs = {s.name: s for s in mrpb_scenarios(data_dir(), include_dynamic=False)}
    first = make_drive(scs["mrpb_room02_1"], cfg, seed=1).truth[:150]
    second = make_drive(scs["mrpb_room02_2"], cfg, seed=2).truth
    truth, odom = _carried(first, second, 3)
    grid = scs["mrpb_room02_1"].planner_grid(cfg.planner.resolution)
    free = int((grid.data == 0).sum()) * grid.resolution ** 2
    for mode in ("global", "recovery"):
        r, l_ = _kidnap_run(scs["mrpb_room02_1"], grid, truth, odom, 150, mode, 4)
        print(f"MRPB room02 ({free:.0f} m^2 free), {mode:8s}: "
              + (f"recovered after {r:.1f} s" if r is not None else
                 f"not recovered within {(len(truth) - 150) * 0.1:.0f} s")
              + (f"; reported not tracking after {l_:.1f} s" if l_ is not None else ""), flush=True)


def mrpb_first_tests() -> list[scenario_mod.Scenario]:
    """Each MRPB map's first test (static worlds)."""
    from zenav.benchmarks import mrpb_scenarios

    return [s for s in mrpb_scenarios(data_dir(), include_dynamic=False) if s.name.endswith("_1")]


def global_mrpb(cfg) -> None:
    """Global localization on every MRPB map (its first test's drive), started at the drive's start and
    half-way along it, with the correlative search (the default) and without (particles spread blind),
    side by side."""
    print("\n## global localization on the MRPB maps: `zenav pose --global` at the start and half-way along "
          "each map's first drive; found = within 0.2 m and tracking from then on (15 s allowed)")
    scs = mrpb_first_tests()
    for label, overrides in (("search", ()), ("blind", ("localizer.global_search=false",))):
        found, times, n = 0, [], 0
        missed = []
        for i, sc in enumerate(scs):
            drive = make_drive(sc, cfg, seed=i)
            grid = sc.planner_grid(cfg.planner.resolution)
            for k0 in (0, len(drive.truth) // 2):
                truth, odom = drive.truth[k0:k0 + 150], drive.odom[k0:k0 + 150]
                n += 1
                t0 = time.perf_counter()
                r, _ = _kidnap_run(sc, grid, truth, odom, 0, "global", i, overrides)
                if r is not None:
                    found += 1
                    times.append(r)
                else:
                    missed.append(f"{sc.name}@{k0}")
                if label == "search" and k0 == 0:
                    print(f"  {sc.name:40s} 150 scans in {time.perf_counter() - t0:5.1f} s wall", flush=True)
        print(f"{label:6s}: found the robot in {found} of {n}"
              + (f", after median {np.median(times):.1f} s, max {max(times):.1f} s" if times else "")
              + (f"; missed {', '.join(missed)}" if missed else ""), flush=True)


def search_timing(cfg) -> None:
    """Wall time of the correlative search alone on each MRPB map, one scan of 60 beams."""
    from services.localizer.core import correlative_search

    print("\n## the correlative search alone (one 60-beam scan, 4000 poses drawn), per MRPB map")
    for sc in mrpb_first_tests():
        grid = sc.planner_grid(cfg.planner.resolution)
        loc = Localizer(grid, cfg.localizer)
        scanner = Scanner(sc, cfg, seed=0)
        try:
            truth = make_drive(sc, cfg, seed=0).truth[0]
            lp = scanner.laser
            beams = select_beams(scanner.scan(truth), scanner.angles, lp.range_min, lp.range_max, (0.0, 0.0, 0.0),
                                 cfg.localizer.max_beams)
            t = []
            for _ in range(3):
                t0 = time.perf_counter()
                correlative_search(loc.field, beams, cfg.localizer, lp.range_max, cfg.localizer.global_particles,
                                   loc.rng)
                t.append(time.perf_counter() - t0)
        finally:
            scanner.close()
        free = int((grid.data == 0).sum()) * grid.resolution ** 2
        print(f"  {sc.name:40s} {free:6.0f} m^2 free: {np.median(t) * 1e3:6.0f} ms median of 3", flush=True)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    p.add_argument("--suite", nargs="+", default=["mrpb", "paper"], choices=("mrpb", "paper"))
    p.add_argument("--seeds", type=int, default=1)
    p.add_argument("--limit", type=int)
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="config override for every part (e.g. localizer.alpha3=0.01)")
    p.add_argument("--versus", action="append", default=[], metavar="SECTION.KEY=VALUE",
                   help="run the accuracy part again with these overrides on top, side by side (e.g. "
                        "localizer.learn_unknown=false)")
    p.add_argument("--skip", nargs="*", default=[],
                   choices=("accuracy", "timing", "global", "kidnap", "global-mrpb", "search-timing"))
    args = p.parse_args(argv)
    cfg = load_config(overrides=args.set)
    if "accuracy" not in args.skip:
        got = {"as configured": accuracy(args.suite, cfg, args.seeds, args.limit)}
        if args.versus:
            label = " ".join(args.versus)
            print(f"\n## the same with {label}")
            got[label] = accuracy(args.suite, load_config(overrides=[*args.set, *args.versus]), args.seeds, args.limit)
            print("\n## side by side")
            for suite in got["as configured"]:
                for name, by_suite in got.items():
                    print(f"SUITE {suite:13s} {name:40s} {stats(by_suite[suite])}")
    if "timing" not in args.skip:
        timing(cfg)
    if "global" not in args.skip:
        global_rooms(cfg)
    if "kidnap" not in args.skip:
        kidnap(cfg)
    if "search-timing" not in args.skip:
        search_timing(cfg)
    if "global-mrpb" not in args.skip:
        global_mrpb(cfg)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
