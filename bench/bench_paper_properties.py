"""The paper's Fig. 7 results as measured properties (issue 11, item 2), through the real stack in lockstep.

For each seed and controller, one run of each paper scenario (``zenav.bench.run_one``), then from its
trajectory and active modules:

* 7a (narrow corridor): time share of CFM where the furniture narrows the corridor, and the mean
  |offset| of the robot's centre from the middle of the free width there ("the robot follows the
  center of the path"; ``zenav.metrics.narrowed_offsets``, the campaigns' "narrowed offset");
* 7b (U-trap): does the centre ever enter the trap (the box its walls span)? the first module to leave
  GTM, and whether the subgoal came from FSTM (the paper: "FSTM places subgoals outside");
* 7c (crowd): path length against the planner's path with full knowledge of the world (the shortest
  collision-free path for the robot's circle, at the planner's resolution), behavior switches, time;
* dynamic (ours): WM entered, and the goal reached afterwards.

    .venv/bin/python bench/bench_paper_properties.py [--seeds 3] [--controller both] [--set KEY=VALUE]
"""

from __future__ import annotations

import argparse
import math
import tempfile
from pathlib import Path

import numpy as np

from navlib import scenario as scenarios
from navlib.geometry import path_length
from services.planner.core import PlannerCore
from services.runtime import load_config
from zenav.bench import Case, RunSpec, SuiteOptions, run_one
from zenav.metrics import narrowed_offsets


def corridor(sc, result) -> str:
    """CFM's share of the narrowed stretch, and the mean |offset| there from the middle of what the
    furniture leaves (the campaigns' "narrowed offset", ``zenav.metrics.narrowed_offsets``)."""
    rows, offs = narrowed_offsets(np.asarray(result.trajectory)[:, 1:3], sc)
    if not len(offs):
        return "never in a narrowed stretch"
    cfm = [result.modules[k] == "CFM" for k in rows]
    return f"narrowed stretch: CFM {100 * np.mean(cfm):.0f} % of it, mean |centre offset| {np.mean(offs):.3f} m"


def trap(sc, result) -> str:
    walls = [w for w in sc.world.walls if "trap" in w.label]
    xs = [p[0] for w in walls for p in (w.start, w.end)]
    ys = [p[1] for w in walls for p in (w.start, w.end)]
    traj = np.asarray(result.trajectory)
    inside = (traj[:, 1] > min(xs)) & (traj[:, 1] < max(xs)) & (traj[:, 2] > min(ys)) & (traj[:, 2] < max(ys))
    # how far the centre came past the mouth (the arms' open ends, x = min(xs)) between the arms
    between = (traj[:, 1] < max(xs)) & (traj[:, 2] > min(ys)) & (traj[:, 2] < max(ys))
    past = float(traj[between, 1].max() - min(xs)) if between.any() else -math.inf
    first = next((m for m in result.modules if m not in ("GTM", "IDLE")), "none")
    return (f"entered the trap: {'YES' if inside.any() else 'no'} (centre {past:+.3f} m past the mouth); "
            f"first module after GTM: {first}")


def shortest(sc, cfg) -> float:
    """The planner's path with every obstacle known (the unknown ones too)."""
    known = {k: [o.model_copy(update={"unknown": False}) for o in getattr(sc.world, k)]
             for k in ("boxes", "walls", "cylinders")}
    full = sc.model_copy(update={"world": sc.world.model_copy(update=known)})
    core = PlannerCore(full.planner_grid(cfg.planner.resolution), cfg.planner, cfg.robot)
    res = core.plan(sc.robot.start[:2], sc.goal.pose[:2], 0.0)
    return res.length if res.ok else math.nan


def crowd(sc, result, cfg) -> str:
    best = shortest(sc, cfg)
    length = path_length(np.asarray(result.trajectory)[:, 1:3])
    return (f"path {length:.2f} m = {length / best:.2f} x the full-knowledge plan ({best:.2f} m); "
            f"{result.behavior_switches} switches; {result.time:.1f} s")


def dynamic(sc, result) -> str:
    mods = result.modules
    waited = "WM" in mods
    resumed = waited and any(m in ("GTM", "FSTM", "CFM") for m in mods[len(mods) - mods[::-1].index("WM"):])
    return f"WM entered: {'yes' if waited else 'no'}; resumed by itself: {'yes' if resumed else 'no'}"


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--controller", default="both", choices=("kang2008", "dwa", "both"))
    ap.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    ap.add_argument("--only", nargs="+", help="scenario names (default: every paper_* scenario)")
    args = ap.parse_args()
    cfg = load_config()
    controllers = ("kang2008", "dwa") if args.controller == "both" else (args.controller,)
    names = args.only or [n for n in scenarios.builtin_names() if n.startswith("paper_")]
    with tempfile.TemporaryDirectory(prefix="paper-properties-") as tmp:
        opts = SuiteOptions(out=Path(tmp), pictures=False, overrides=args.set)
        for name in names:
            base = scenarios.load(name)
            for controller in controllers:
                for seed in range(args.seeds):
                    m, result, sc = run_one(RunSpec(Case(base, None, "paper"), controller, seed, 0), opts)
                    head = (f"{name:16s} {controller:8s} s{seed}: {'ok' if m.success else 'FAIL'} "
                            f"{m.time:5.1f} s, least clearance {m.min_clearance:.3f} m, "
                            f"{m.behavior_switches} switches")
                    if result is None or not result.trajectory:
                        print(head, "-", m.reason, flush=True)
                        continue
                    if "corridor" in name:
                        extra = corridor(sc, result)
                    elif "utrap" in name:
                        extra = trap(sc, result)
                    elif "crowd" in name:
                        extra = crowd(sc, result, cfg)
                    else:
                        extra = dynamic(sc, result)
                    print(head, "|", extra, flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
