"""``zenav bench SUITE``: run benchmark cases through the real distributed stack and report on them.

Suites: ``paper`` (the built-in ``paper_*`` scenarios), ``barn-train`` / ``barn-test`` (BARN worlds of
that split; ``--worlds`` picks some), ``mrpb`` (every MRPB start/goal test), or scenario files / built-in
names. Each case runs once per controller, seed (``--seeds N``: seeds 0..N-1, which drive the laser
noise) and repetition (``--runs``), in lockstep, through the five service processes (``zenav.run``).

Written to ``--out`` (default ``out/bench/<suite>``):

- ``results.csv`` and ``results.json``: one row per run (the metrics of ``zenav.metrics``), rewritten
  after every run, so an interrupted suite keeps what it did;
- ``summary.md``: a Markdown table per controller and a table per case, with the machine, the date and
  the commit;
- ``runs/<case>-<controller>-s<seed>[-r<k>].png``: the trajectory in the style of the paper's Fig. 7
  (obstacles, the path coloured by the active behavior, the plan, start, goal, collisions as red x);
- ``scenarios/``: the scenario files the services were given; ``logs/``: each service's log per run;
- ``campaign.json``: which runs of the suite this folder holds (for ``zenav bench merge``).

``--match GLOB`` keeps the cases whose name matches (``--match '*partially_unknown*'``), ``--jobs N`` runs N
cases at a time, ``--shard K/N`` one slice of the suite, and ``zenav bench merge
DIR... --out DIR`` joins slices into one table (``zenav.campaign``; docs/benchmarks.md).

A failed run (a crash, a service that would not start, a timeout) is a row with its reason; it never
stops the suite. By default a run ends at its first collision (BARN's rule; it is a failure anyway):
``--keep-going-after-collision`` lets it run on.
"""

from __future__ import annotations

import argparse
import csv
import datetime as _dt
import fnmatch
import json
import math
import os
import platform
import shlex
import subprocess
import sys
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import benchmarks, campaign
from .metrics import MRPB_SAFETY_DISTANCE, SAFETY_DISTANCE, RunMetrics, run_metrics
from navlib.scenario import Scenario, ScenarioError, builtin_names, load

SUITES = ("paper", "barn-challenge", "barn-challenge-train", "barn-train", "barn-test", "mrpb")
CONTROLLERS = ("kang2008", "dwa", "vff", "vfh", "eband")   # = services.behavior.controller.CONTROLLERS (a test checks)
CONTROLLER_GROUPS = {"both": ("kang2008", "dwa"), "all": CONTROLLERS}
DEFAULT_DATA = os.environ.get("ZENAV_DATA", "../shared/data")


@dataclass
class Case:
    """One scenario to run (before seeds, runs and controllers are applied)."""

    scenario: Scenario
    t_opt: float | None = None          # BARN worlds: the reference time for the score
    group: str = ""                     # the table a case is summarised in (paper, barn-test, mrpb, ...)
    overrides: tuple[str, ...] = ()     # config items this case runs with (before the suite's --set)


@dataclass
class SuiteOptions:
    controllers: tuple[str, ...] = ("kang2008",)
    seeds: int = 1
    runs: int = 1
    out: Path = Path("out/bench")
    pictures: bool = True
    stop_on_collision: bool = True
    safety_distance: float = SAFETY_DISTANCE
    config: str | None = None
    overrides: list[str] = field(default_factory=list)
    wall_limit: float | None = None
    conditions: str = "realistic"       # sim.conditions of every run (docs/conditions.md)
    robot_profile: str | None = None    # robot.profile of every run (None: each scenario's own)
    pose: str | None = None          # localizer | truth | noisy | odom; None: the run's default


# --- building the cases ----------------------------------------------------------------------------------
def parse_worlds(text: str) -> list[int]:
    """``"0,6,12"`` or ``"1-5,9"`` -> indices."""
    out: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            a, b = part.split("-", 1)
            out.extend(range(int(a), int(b) + 1))
        else:
            out.append(int(part))
    return out


def suite_cases(suite: list[str], *, data_dir: str = DEFAULT_DATA, worlds: list[int] | None = None,
                laser: str | None = None, noise: float | None = None) -> list[Case]:
    """The cases of a suite name or of a list of scenario files / built-in names.

    ``barn-challenge`` (test split) and ``barn-challenge-train`` run BARN as the challenge does (Jackal,
    UST-10, no map, pose from odometry); ``barn-test`` / ``barn-train`` are our known-map variant with the
    paper's robot (the planner is handed every cylinder)."""
    if len(suite) == 1 and suite[0] in ("barn-challenge", "barn-challenge-train"):
        split = "train" if suite[0].endswith("-train") else "test"
        indices = benchmarks.barn_split(data_dir, split)
        if worlds is not None:
            wrong = sorted(set(worlds) - set(indices))
            if wrong:
                raise ValueError(f"--worlds {wrong} are not in the BARN {split} split")
            indices = [i for i in indices if i in set(worlds)]
        return [Case(benchmarks.barn_challenge_scenario(data_dir, i), benchmarks.barn_reference(data_dir, i).t_opt,
                     suite[0], benchmarks.BARN_CHALLENGE_CONFIG) for i in indices]
    if len(suite) == 1 and suite[0] in ("barn-train", "barn-test"):
        split = suite[0].split("-")[1]
        indices = benchmarks.barn_split(data_dir, split)
        if worlds is not None:
            wrong = sorted(set(worlds) - set(indices))
            if wrong:
                raise ValueError(f"--worlds {wrong} are not in the BARN {split} split")
            indices = [i for i in indices if i in set(worlds)]
        kw = {k: v for k, v in (("laser", laser), ("noise", noise)) if v is not None}
        return [Case(benchmarks.barn_scenario(data_dir, i, **kw), benchmarks.barn_reference(data_dir, i).t_opt,
                     suite[0]) for i in indices]
    if len(suite) == 1 and suite[0] == "mrpb":
        kw = {k: v for k, v in (("laser", laser), ("noise", noise)) if v is not None}
        return [Case(s, None, "mrpb") for s in benchmarks.mrpb_scenarios(data_dir, **kw)]
    if len(suite) == 1 and suite[0] == "paper":
        names = [n for n in builtin_names() if n.startswith("paper_")]
        if not names:
            raise ValueError("no built-in paper_* scenarios found")
        return [Case(load(n), None, "paper") for n in names]
    cases = []
    for item in suite:
        cases.append(Case(load(item), None, "scenarios"))
    return cases


def _with_laser(s: Scenario, laser: str | None, noise: float | None) -> Scenario:
    if laser is None and noise is None:
        return s
    upd = {}
    if laser is not None:
        upd["profile"] = laser
    if noise is not None:
        upd["noise"] = noise
    return s.model_copy(update={"laser": s.laser.model_copy(update=upd)})


# --- one run ---------------------------------------------------------------------------------------------
@dataclass
class RunSpec:
    case: Case
    controller: str
    seed: int
    repeat: int

    @property
    def label(self) -> str:
        base = f"{self.case.scenario.name}-{self.controller}-s{self.seed}"
        return base + (f"-r{self.repeat}" if self.repeat else "")


def _failed_row(spec: RunSpec, reason: str) -> RunMetrics:
    nan = math.nan
    m = RunMetrics(scenario=spec.case.scenario.name, controller=spec.controller, seed=spec.seed, success=False,
                   collision=False, timeout=False, reason=reason, time=nan, path_length=nan, min_clearance=nan,
                   unsafe_fraction=nan, mean_abs_accel=nan, corridor_offset_mean=nan, corridor_offset_max=nan,
                   behavior_switches=0, collisions=0, lockstep_timeouts=0, wall_time=0.0, speedup=0.0)
    if spec.case.t_opt is not None:
        m.t_opt, m.barn_score_k2, m.barn_score_k4 = spec.case.t_opt, 0.0, 0.0
    return m


def run_one(spec: RunSpec, opts: SuiteOptions, progress=None) -> tuple[RunMetrics, object | None, Scenario]:
    """Run one case; never raises (a crash becomes a failed row)."""
    from .run import run_scenario
    from .testing import free_port

    scen = spec.case.scenario.model_copy(update={"seed": spec.seed, "name": spec.case.scenario.name})
    try:
        scen = benchmarks.write_scenario(scen, opts.out / "scenarios" / f"s{spec.seed}")
    except Exception as exc:        # noqa: BLE001 - a broken case is a failed row, not a broken suite
        return _failed_row(spec, f"scenario: {exc}"), None, scen
    collided = {"flag": False}

    def on_progress(truth, state, status, sup):
        if truth is not None and truth.collisions > 0 and opts.stop_on_collision:
            collided["flag"] = True
        if progress is not None:
            progress(truth, state, status)

    stack = stack_options(spec, opts, free_port())
    command = rerun_command(scen, stack)
    try:
        result = run_scenario(scen, stack, progress=on_progress,
                              should_stop=lambda: "the run ended at the first contact" if collided["flag"] else "")
    except Exception as exc:        # noqa: BLE001
        detail = traceback.format_exception_only(type(exc), exc)[-1].strip()
        failed = _failed_row(spec, f"crashed: {detail}")
        failed.command = command
        return failed, None, scen
    metrics = run_metrics(result, scen, controller=spec.controller, t_opt=spec.case.t_opt,
                          safety_distance=opts.safety_distance, robot_radius=_robot_radius(stack, scen))
    metrics.command = command
    return metrics, result, scen


def stack_options(spec: RunSpec, opts: SuiteOptions, port: int):
    """The launcher's options for one run: lockstep on its own router ``port``, its own logs and journals."""
    from .run import StackOptions

    # the controller goes in as config (behavior.controller), which every service reads the same way
    return StackOptions(mode="lockstep", port=port, config=opts.config,
                        overrides=[*spec.case.overrides, *opts.overrides, f"behavior.controller={spec.controller}"],
                        log_dir=opts.out / "logs" / spec.label,
                        wall_limit=opts.wall_limit, conditions=opts.conditions, robot_profile=opts.robot_profile,
                        pose=opts.pose,
                        # each run its own journals: runs (and parallel suites) never share an e-stop or goal
                        state_dir=opts.out / "state" / spec.label)


def rerun_command(scen: Scenario, stack) -> str:
    """The ``zenav up`` command that runs this case as the bench ran it: the scenario file it wrote (with
    the seed), the conditions, robot profile and pose source, and every config item in the bench's order
    (the case's own, such as the BARN challenge's, then ``--set``, then the controller). Lockstep runs
    are deterministic, so it reproduces the run (up to its first contact, where the bench stops)."""
    args = ["zenav", "up", "--scenario", str(Path(scen.path).resolve())]
    if stack.config:
        args += ["--config", str(stack.config)]
    for flag, value in (("--conditions", stack.conditions), ("--robot-profile", stack.robot_profile),
                        ("--pose", stack.pose)):
        if value:
            args += [flag, value]
    for item in stack.overrides:
        args += ["--set", item]
    return shlex.join(args)


def _robot_radius(stack, scen: Scenario) -> float:
    """The radius MRPB's centre distance adds to our edge clearance: the circle's, or a polygon's
    inscribed one (a lower bound of the centre distance)."""
    from services.runtime.config import load_config

    from .run import stack_overrides

    try:
        return load_config(stack.config, stack_overrides(scen, stack)).robot.inscribed_radius
    except Exception:        # noqa: BLE001 - a bad config already failed the run; keep the row
        return math.nan


def picture(path: Path, scen: Scenario, result, metrics: RunMetrics) -> Path | None:
    """The Fig. 7-style picture of a run (None when the run has no trajectory)."""
    from .plot import plot_scenario_run

    if result is None or not result.trajectory:
        return None
    verdict = "success" if metrics.success else ("COLLISION" if metrics.collision else
                                                 ("timeout" if metrics.timeout else "failed"))
    title = (f"{scen.name} [{metrics.controller}, seed {metrics.seed}]: {verdict}, {metrics.time:.1f} s, "
             f"{metrics.path_length:.1f} m, min clearance {metrics.min_clearance:.2f} m")
    return plot_scenario_run(path, scen, result, title)


# --- the suite -------------------------------------------------------------------------------------------
class Progress:
    """A progress bar on stderr (a line per run when stderr is not a terminal)."""

    def __init__(self, total: int, stream=sys.stderr):
        self.total, self.done, self.ok = total, 0, 0
        self.stream = stream
        self.tty = stream.isatty()
        self.t0 = time.monotonic()
        self._last = 0.0
        self.label = ""

    def _bar(self) -> str:
        width = 24
        filled = int(width * self.done / max(self.total, 1))
        return f"[{'#' * filled}{'.' * (width - filled)}] {self.done}/{self.total} ok {self.ok}"

    def live(self, truth, state, status) -> None:
        if not self.tty:
            return
        now = time.monotonic()
        if now - self._last < 0.2:
            return
        self._last = now
        t = truth.stamp if truth is not None else 0.0
        module = state.module.value if state is not None else "-"
        self.stream.write(f"\r{self._bar()}  {self.label}: t={t:5.1f}s {module:<4}".ljust(100))
        self.stream.flush()

    def start(self, label: str) -> None:
        self.label = label
        if self.tty:
            self.live(None, None, None)

    def finish(self, m: RunMetrics, label: str | None = None) -> None:
        self.label = label or self.label
        self.done += 1
        self.ok += int(m.success)
        verdict = "ok" if m.success else ("COLLISION" if m.collision else ("timeout" if m.timeout else "FAILED"))
        elapsed = time.monotonic() - self.t0
        eta = elapsed / self.done * (self.total - self.done)
        line = (f"{self._bar()}  {self.label}: {verdict} {m.time:.1f}s sim in {m.wall_time:.1f}s wall"
                f"{'' if m.success else ' (' + m.reason[:60] + ')'}  eta {eta / 60:.0f} min")
        self.stream.write(("\r" + line.ljust(100) + "\n") if self.tty else line + "\n")
        self.stream.flush()


#: modules whose ``warm_up`` compiles the numba kernels a service calls first, slowest first
KERNEL_MODULES = ("services.planner.search", "services.behavior.modules.kernels", "services.localizer.kernels",
                  "services.local_map.kernels", "navlib.raycast", "navlib.distance", "navlib.footprint")


def _warm_module(name: str) -> None:
    import importlib

    importlib.import_module(name).warm_up()


def warm_kernels() -> None:
    """Compile every numba kernel the services use into numba's disk cache, once, before any run: on a new
    machine (or a new venv) the first processes would otherwise each compile them, in parallel with
    ``--jobs``, and a loaded machine can then miss the launcher's start-up deadline (all services alive
    within ``run.READY_TIMEOUT``). On more than one core this process compiles the slowest module (the
    planner's, 10-20 s on a 2-core VM) while a child interpreter compiles the others; from the cache it
    all takes about a second."""
    first, rest = KERNEL_MODULES[0], KERNEL_MODULES[1:]
    if (os.cpu_count() or 1) < 2:
        for name in KERNEL_MODULES:
            _warm_module(name)
        return
    code = "".join(f"import {name}; {name}.warm_up()\n" for name in rest)
    child = subprocess.Popen([sys.executable, "-c", code], stderr=subprocess.PIPE, text=True)
    try:
        _warm_module(first)
    finally:
        _, err = child.communicate()
    if child.returncode != 0:
        raise RuntimeError(f"compiling the kernels of {', '.join(rest)} failed:\n{err[-2000:]}")


def run_suite(cases: list[Case], opts: SuiteOptions, *, suite_name: str = "bench",
              quiet: bool = False, jobs: int = 1, shard: tuple[int, int] | None = None) -> list[RunMetrics]:
    """Run every case x controller x seed x repetition (``shard``: one slice of them, ``jobs`` at a
    time); write results, summary, pictures and the campaign manifest."""
    opts.out.mkdir(parents=True, exist_ok=True)
    specs = [RunSpec(c, ctrl, seed, k) for c in cases for ctrl in opts.controllers
             for seed in range(opts.seeds) for k in range(opts.runs)]
    indices = campaign.shard_indices(len(specs), shard)
    bar = Progress(len(indices), stream=sys.stderr if not quiet else open(os.devnull, "w"))
    groups = {spec.case.scenario.name: spec.case.group for spec in specs}
    t_suite = time.monotonic()

    def save(done: list[int], rows: list[RunMetrics]) -> None:
        write_results(rows, opts.out)
        campaign.write_manifest(opts.out, suite_name, len(specs), shard, done, opts, groups)

    warm_kernels()
    rows = campaign.run_specs(specs, indices, opts, bar, jobs=jobs, on_rows=save)
    wall = time.monotonic() - t_suite
    (opts.out / "summary.md").write_text(summary_markdown(rows, suite_name, opts, wall, groups))
    return rows


def write_results(rows: list[RunMetrics], out: Path) -> None:
    dicts = [r.row() for r in rows]
    if not dicts:
        return
    with open(out / "results.csv", "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(dicts[0]))
        w.writeheader()
        w.writerows(dicts)
    (out / "results.json").write_text(json.dumps(
        [{k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()} for d in dicts],
        indent=1))


# --- the summary -----------------------------------------------------------------------------------------
def _mean(values) -> float:
    a = np.asarray([v for v in values if v is not None and np.isfinite(v)], dtype=np.float64)
    return float(a.mean()) if len(a) else math.nan


def _fmt(x: float, digits: int = 2, pct: bool = False) -> str:
    if x is None or not np.isfinite(x):
        return "-"
    return f"{100 * x:.0f} %" if pct else f"{x:.{digits}f}"


def aggregate(rows: list[RunMetrics]) -> dict:
    """Figures over a set of runs: rates over all runs; time, length and smoothness over the successes."""
    n = len(rows)
    ok = [r for r in rows if r.success]
    sim = sum(r.time for r in rows if np.isfinite(r.time) and r.wall_time > 0)
    wall = sum(r.wall_time for r in rows if np.isfinite(r.time) and r.wall_time > 0)
    clear = [r.min_clearance for r in rows if np.isfinite(r.min_clearance)]
    return {
        "runs": n, "success": len(ok) / n if n else math.nan,
        "collision": sum(r.collision for r in rows) / n if n else math.nan,
        "timeout": sum(r.timeout for r in rows) / n if n else math.nan,
        "time": _mean(r.time for r in ok), "path_length": _mean(r.path_length for r in ok),
        "min_clearance": min(clear) if clear else math.nan,
        "unsafe": _mean(r.unsafe_fraction for r in ok), "accel": _mean(r.mean_abs_accel for r in ok),
        "offset": _mean(r.corridor_offset_mean for r in ok),
        "narrowed": _mean(r.narrowed_offset_mean for r in ok), "switches": _mean(r.behavior_switches for r in ok),
        "score_k2": _mean(r.barn_score_k2 for r in rows), "score_k4": _mean(r.barn_score_k4 for r in rows),
        "speedup": sim / wall if wall > 0 else math.nan,
        "mrpb_safety": _mean(r.mrpb_safety for r in ok), "mrpb_time": _mean(r.mrpb_motion_efficiency for r in ok),
        "mrpb_smooth": _mean(r.mrpb_velocity_smoothness for r in ok),
    }


HEAD = ("| controller | runs | success | collision | timeout | time [s] | path [m] | min clear [m] | "
        "< safety [% time] | mean abs dv/dt [m/s^2] | centre offset [m] | narrowed offset [m] | switches | BARN k=2 | BARN k=4 | "
        "sim/wall |")
SEP = "|" + "---|" * (HEAD.count("|") - 1)


def _table_row(label: str, a: dict) -> str:
    return (f"| {label} | {a['runs']} | {_fmt(a['success'], pct=True)} | {_fmt(a['collision'], pct=True)} | "
            f"{_fmt(a['timeout'], pct=True)} | {_fmt(a['time'], 1)} | {_fmt(a['path_length'], 1)} | "
            f"{_fmt(a['min_clearance'], 3)} | {_fmt(a['unsafe'], pct=True)} | {_fmt(a['accel'], 3)} | "
            f"{_fmt(a['offset'], 3)} | {_fmt(a['narrowed'], 3)} | {_fmt(a['switches'], 1)} | {_fmt(a['score_k2'], 3)} | "
            f"{_fmt(a['score_k4'], 3)} | {_fmt(a['speedup'], 1)}x |")


def machine() -> str:
    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    return f"{cpu}, {os.cpu_count()} CPUs, {platform.system()} {platform.release()}, Python {platform.python_version()}"


def commit() -> str:
    try:
        out = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True, text=True, timeout=5,
                             cwd=Path(__file__).resolve().parent)
        dirty = subprocess.run(["git", "status", "--porcelain", "--untracked-files=no"], capture_output=True,
                               text=True, timeout=5, cwd=Path(__file__).resolve().parent)
        return out.stdout.strip() + (" (with uncommitted changes)" if dirty.stdout.strip() else "")
    except (OSError, subprocess.SubprocessError):
        return "unknown"


def summary_markdown(rows: list[RunMetrics], suite_name: str, opts: SuiteOptions, wall: float,
                     groups: dict[str, str] | None = None) -> str:
    groups = groups or {}
    lines = [f"# zenav bench: {suite_name}", "",
             f"- date: {_dt.datetime.now().astimezone().isoformat(timespec='seconds')}",
             f"- commit: {commit()}", f"- machine: {machine()}",
             f"- runs: {len(rows)} ({len({r.scenario for r in rows})} cases x {', '.join(opts.controllers)} x "
             f"{opts.seeds} seed(s) x {opts.runs} run(s)), lockstep, suite wall time {wall / 60:.1f} min",
             f"- conditions: {opts.conditions}; robot: {opts.robot_profile or 'each scenario' + chr(39) + 's profile'}",
             f"- safety distance {opts.safety_distance:.2f} m from the robot's edge; time, path, < safety, dv/dt, "
             "offset and switches are means over the successful runs; scores over all runs; min clear is the "
             "least over all runs; sim/wall = simulated s per wall s while running (start-up excluded)", ""]
    by_group: dict[str, list[RunMetrics]] = {}
    for r in rows:
        by_group.setdefault(groups.get(r.scenario, suite_name) or suite_name, []).append(r)
    for g, grows in by_group.items():
        lines += [f"## {g}", "", HEAD, SEP]
        for ctrl in opts.controllers:
            sel = [r for r in grows if r.controller == ctrl]
            if sel:
                lines.append(_table_row(ctrl, aggregate(sel)))
        lines.append("")
        if g.startswith("mrpb"):
            lines += [f"MRPB's own metrics (zenav.metrics; safety from the robot's centre, "
                      f"{MRPB_SAFETY_DISTANCE:.2f} m), over the successful runs:", "",
                      "| controller | safety [% time] | motion efficiency [s] | velocity smoothness [m/s^2] |",
                      "|---|---|---|---|"]
            for ctrl in opts.controllers:
                sel = [r for r in grows if r.controller == ctrl]
                if sel:
                    a = aggregate(sel)
                    lines.append(f"| {ctrl} | {_fmt(a['mrpb_safety'], pct=True)} | {_fmt(a['mrpb_time'], 1)} | "
                                 f"{_fmt(a['mrpb_smooth'], 3)} |")
            lines.append("")
    lines += ["## Per case", "", HEAD.replace("| controller |", "| case | controller |", 1),
              "|---" + SEP]
    for name in dict.fromkeys(r.scenario for r in rows):
        for ctrl in opts.controllers:
            sel = [r for r in rows if r.scenario == name and r.controller == ctrl]
            if sel:
                lines.append(_table_row(f"{name} | {ctrl}", aggregate(sel)))
    failures = [r for r in rows if not r.success]
    if failures:
        lines += ["", "## Failed runs", ""]
        for r in failures:
            lines.append(f"- {r.scenario} [{r.controller}, seed {r.seed}]: {r.reason}")
            if r.command:
                lines.append(f"  re-run: `{r.command}`")
    return "\n".join(lines) + "\n"


# --- the command -----------------------------------------------------------------------------------------
def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="zenav bench", description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter,
                                epilog="Suites: " + ", ".join(SUITES) + ", or scenario files / built-in names.")
    p.add_argument("suite", nargs="+", help="paper | barn-challenge | barn-challenge-train | barn-train | "
                                            "barn-test | mrpb | scenario files or names")
    p.add_argument("--controller", nargs="+", choices=CONTROLLERS + tuple(CONTROLLER_GROUPS),
                   default=["kang2008"], help="controller(s) to run each case with (both = kang2008 and dwa; "
                                              "all = the five, with the baselines vff, vfh, eband)")
    p.add_argument("--seeds", type=int, default=1, help="seeds 0..N-1 per case (they drive the sensor noise)")
    p.add_argument("--runs", type=int, default=1, help="repetitions per case, controller and seed")
    p.add_argument("--data", default=DEFAULT_DATA, help="folder holding barn/ and mrpb/ (env ZENAV_DATA)")
    p.add_argument("--worlds", type=parse_worlds, help="BARN world indices of the split, e.g. 1-5,9")
    p.add_argument("--limit", type=int, help="only the first N cases")
    p.add_argument("--match", action="append", default=[], metavar="GLOB",
                   help="only the cases whose name matches (fnmatch; repeatable, any may match), e.g. "
                        "'*partially_unknown*'; applied before --limit")
    p.add_argument("--laser", choices=("paper", "urg04lx", "ust10"), help="override the cases' laser profile")
    p.add_argument("--noise", type=float, help="override the cases' range noise (m)")
    p.add_argument("--out", type=Path, help="output folder (default out/bench/<suite>)")
    p.add_argument("--config", help="config file for the services")
    p.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="config override")
    p.add_argument("--safety-distance", type=float, default=SAFETY_DISTANCE,
                   help="m from the robot's edge for the safety metric")
    p.add_argument("--no-pictures", action="store_true", help="skip the per-run PNGs")
    p.add_argument("--keep-going-after-collision", action="store_true",
                   help="do not end a run at its first collision")
    p.add_argument("--pose", choices=("localizer", "truth", "noisy", "odom"),
                   help="pose source (default: localizer for map_server maps such as MRPB, else truth)")
    p.add_argument("--wall-limit", type=float, help="wall-clock seconds per run (default from the time limit)")
    from .cli import add_reality_args

    add_reality_args(p)
    p.add_argument("--jobs", type=int, default=1, help="runs at a time, each with its own stack and router port")
    p.add_argument("--shard", type=campaign.parse_shard, metavar="K/N",
                   help="only runs i with i mod N = K (K = 0..N-1); join slices with zenav bench merge")
    return p


def _terminated(signum, frame):
    # SIGTERM (a `timeout`, a cancelled CI job) unwinds like Ctrl-C: the running case's ``finally`` stops
    # its services. (They would die with us anyway: ZENAV_PARENT_PID, see services/runtime/node.py.)
    raise SystemExit(128 + signum)


def main(argv: list[str] | None = None) -> int:
    import signal

    signal.signal(signal.SIGTERM, _terminated)
    if argv and argv[0] == "merge":
        return campaign.merge_main(argv[1:])
    if argv and argv[0] == "compare":
        return campaign.compare_main(argv[1:])
    args = build_parser().parse_args(argv)
    controllers = tuple(dict.fromkeys(c for x in args.controller for c in CONTROLLER_GROUPS.get(x, (x,))))
    suite_name = args.suite[0] if len(args.suite) == 1 else "scenarios"
    try:
        cases = suite_cases(args.suite, data_dir=args.data, worlds=args.worlds, laser=args.laser, noise=args.noise)
    except (ScenarioError, ValueError, FileNotFoundError) as exc:
        print(f"zenav bench: {exc}", file=sys.stderr)
        return 2
    if suite_name not in ("barn-train", "barn-test", "mrpb"):     # those apply laser and noise themselves
        cases = [Case(_with_laser(c.scenario, args.laser, args.noise), c.t_opt, c.group, c.overrides)
                 for c in cases]
    if args.match:
        cases = [c for c in cases if any(fnmatch.fnmatchcase(c.scenario.name, g) for g in args.match)]
        if not cases:
            print(f"zenav bench: no case of {' '.join(args.suite)} matches {' or '.join(args.match)}", file=sys.stderr)
            return 2
    if args.limit:
        cases = cases[:args.limit]
    opts = SuiteOptions(controllers=controllers, seeds=max(1, args.seeds), runs=max(1, args.runs),
                        out=args.out or Path("out/bench") / suite_name, pictures=not args.no_pictures,
                        stop_on_collision=not args.keep_going_after_collision,
                        safety_distance=args.safety_distance, config=args.config, overrides=args.set,
                        wall_limit=args.wall_limit, conditions=args.conditions, robot_profile=args.robot_profile,
                        pose=args.pose)
    print(f"zenav bench {suite_name} ({args.conditions}): {len(cases)} cases x {len(controllers)} controller(s) x "
          f"{opts.seeds} "
          f"seed(s) x {opts.runs} run(s) -> {opts.out}", file=sys.stderr)
    rows = run_suite(cases, opts, suite_name=suite_name, jobs=max(1, args.jobs), shard=args.shard)
    for g in dict.fromkeys(c.group for c in cases):
        names = {c.scenario.name for c in cases if c.group == g}
        for ctrl in controllers:
            a = aggregate([r for r in rows if r.scenario in names and r.controller == ctrl])
            print(f"{g} {ctrl}: success {_fmt(a['success'], pct=True)}, collisions {_fmt(a['collision'], pct=True)}, "
                  f"time {_fmt(a['time'], 1)} s, BARN k=2 {_fmt(a['score_k2'], 3)}, sim/wall "
                  f"{_fmt(a['speedup'], 1)}x")
    print(f"results: {opts.out / 'results.csv'}, summary: {opts.out / 'summary.md'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
