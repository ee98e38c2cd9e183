"""One navigation run through the real distributed stack: router, five processes, goal, record, verdict.

``zenav up`` shows it live; ``zenav bench`` and the integration tests call ``run_scenario`` directly.
"""

from __future__ import annotations

import json
import logging
import math
import threading
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np
import zenoh

from schemas import (BehaviorState, Goal, Keys, Message, MessageError, NavState, NavStatus, Path as PathMsg,
                     Pose, Pose2D, SimControl, SimTruth, keys)
from services.runtime.config import ConfigError, load_config
from services.runtime.zconfig import ZenohOptions
from navlib.geometry import path_length
from zenav.health import alive_services
from navlib.scenario import GoalSpec, Scenario
from zenav.supervisor import LOCALIZER, Supervisor

log = logging.getLogger("zenav.run")

READY_TIMEOUT = 60.0       # wall s for all services to come up
PLAN_TIMEOUT = 30.0        # wall s from the goal to its plan
ARRIVAL_SLACK = 0.15       # m past the goal's tolerance a reported arrival may end, in truth (ours: the
                           #   0.15 m p99 bound of the localizer issue)


@dataclass
class RunResult:
    scenario: str
    mode: str
    pose_source: str = ""
    success: bool = False
    collisions: int = 0
    timeout: bool = False
    failed: bool = False
    reason: str = ""
    time: float = 0.0               # simulated s from start to the end of the run
    wall_time: float = 0.0          # wall s from start to the end of the run
    path_length: float = 0.0
    min_clearance: float = math.inf
    lockstep_timeouts: int = 0
    behavior_switches: int = 0
    module_time: dict[str, float] = field(default_factory=dict)
    restarts: list[str] = field(default_factory=list)
    trajectory: list[list[float]] = field(default_factory=list)   # t, x, y, yaw, v, w, clearance
    modules: list[str] = field(default_factory=list)             # active module at each trajectory row
    collision_points: list[list[float]] = field(default_factory=list)
    plan: list[list[float]] = field(default_factory=list)
    # with --pose localizer: its error against the truth at the same stamps (m, m, deg), and its poses
    localization: dict[str, float] = field(default_factory=dict)
    estimate: list[list[float]] = field(default_factory=list)     # t, x, y, yaw of the localizer's pose

    @property
    def speedup(self) -> float:
        return self.time / self.wall_time if self.wall_time > 0 else 0.0

    def summary(self) -> dict:
        d = asdict(self)
        for k in ("trajectory", "modules", "collision_points", "plan", "estimate"):
            d.pop(k)
        d["speedup"] = round(self.speedup, 2)
        return d

    def write_json(self, path: Path) -> None:
        path.write_text(json.dumps(asdict(self) | {"speedup": self.speedup}, indent=1, default=float))


class Recorder:
    """Collects the run's ground truth, behavior and status (Zenoh threads in, main thread reads)."""

    def __init__(self, session: zenoh.Session, robot_keys: Keys, poses: bool = True):
        self.lock = threading.Lock()
        self.truth: list[SimTruth] = []
        self.states: list[BehaviorState] = []
        self.status: NavStatus | None = None
        self.terminal: NavStatus | None = None    # the first succeeded/failed status
        self.plans: list[PathMsg] = []
        self.poses: list[Pose2D] = []
        self.bad: int = 0
        self.max_step = -1
        self.world_resets: list[str] = []          # the simulator went back in time: it restarted
        self._subs = []
        # ``poses``: the published pose, for the localizer's error against the truth; a run whose pose is the
        # simulator's own does not subscribe (one delivery per cycle less on a 2-core machine)
        for suffix, typ, sink in ((keys.SIM_TRUTH, SimTruth, self.truth), (keys.BEHAVIOR_STATE, BehaviorState, self.states),
                                  (keys.PLAN, PathMsg, self.plans), (keys.NAV_STATUS, NavStatus, None),
                                  *(((keys.POSE, Pose2D, self.poses),) if poses else ())):
            self._subs.append(session.declare_subscriber(robot_keys.key(suffix), self._sink(typ, sink)))

    def _sink(self, typ: type[Message], sink: list | None):
        def on_sample(sample: zenoh.Sample) -> None:
            try:
                msg = typ.decode(sample.payload.to_bytes())
            except MessageError:
                self.bad += 1
                return
            with self.lock:
                if isinstance(msg, SimTruth):
                    if msg.step < self.max_step:
                        self.world_resets.append(f"the simulator restarted (step {self.max_step} -> {msg.step}, "
                                                 f"t={msg.stamp:.1f} s): the world was reset")
                        self.max_step = msg.step
                    self.max_step = max(self.max_step, msg.step)
                if sink is None:
                    self.status = msg  # type: ignore[assignment]
                    if self.terminal is None and msg.state in (NavState.SUCCEEDED, NavState.FAILED):
                        self.terminal = msg  # type: ignore[assignment]
                else:
                    sink.append(msg)
        return on_sample

    def close(self) -> None:
        for s in self._subs:
            s.undeclare()

    def has_decision_for(self, end_stamp: float) -> bool:
        """A behavior state answers the newest scan taken at or before ``end_stamp`` (per the truth)."""
        with self.lock:
            seqs = [t.scan_seq for t in self.truth if t.stamp <= end_stamp + 1e-9]
            last = max(seqs, default=-1)
            return last < 0 or any(s.scan_seq >= last for s in self.states)

    def latest(self) -> tuple[SimTruth | None, BehaviorState | None, NavStatus | None]:
        with self.lock:
            return (self.truth[-1] if self.truth else None, self.states[-1] if self.states else None, self.status)


@dataclass
class StackOptions:
    mode: str = "lockstep"                 # or "realtime"
    connect: str | None = None             # use this router instead of an embedded one
    port: int = 7447                       # embedded router port (127.0.0.1)
    robot: str = "robot/r1"
    config: str | None = None
    overrides: list[str] = field(default_factory=list)
    controller: str | None = None
    log_dir: Path = Path("out/logs")
    wall_limit: float | None = None        # wall s; default from the scenario's time limit
    conditions: str | None = None          # sim.conditions for every service (None: the config's)
    robot_profile: str | None = None       # robot.profile (None: the scenario's, else the config's)
    record: Path | None = None             # write a rosbag2/MCAP recording of the run here (zenav.bag)
    record_exclude: tuple[str, ...] = ()   # key suffixes left out of the recording
    ros2_args: list[str] | None = None     # start ros2_bridge too, with these flags (--ros2-connect ...)
    pose: str | None = None                # localizer | truth | noisy | odom; None: default_pose_source
    state_dir: Path | None = None          # the services' journals (e-stop, goal, walls); None = the user's


def stack_overrides(scenario: Scenario, opts: StackOptions) -> list[str]:
    """The ``--set`` items every service gets: the pose source, the conditions and robot profile of the run
    (the scenario's profile unless one is given), then the caller's own overrides (which win)."""
    out = pose_overrides(opts.pose or default_pose_source(scenario))
    if opts.conditions:
        out.append(f"sim.conditions={opts.conditions}")
    profile = opts.robot_profile or scenario.robot.profile
    if profile:
        out.append(f"robot.profile={profile}")
    return out + list(opts.overrides)


POSE_SOURCES = ("localizer", "truth", "noisy", "odom")


def default_pose_source(scenario: Scenario) -> str:
    """``localizer`` wherever the scenario has a map_server map (the stack a robot runs), else ``truth``."""
    return "localizer" if scenario.world.map is not None else "truth"


def pose_overrides(pose: str) -> list[str]:
    """Config overrides that make sensor_sim publish (or not) ``pose`` for this pose source."""
    if pose not in POSE_SOURCES:
        raise StackError(f"--pose {pose!r}: choose one of {', '.join(POSE_SOURCES)}")
    return ["sim.pose_source=none" if pose == LOCALIZER else f"sim.pose_source={pose}"]


ProgressFn = Callable[[SimTruth | None, BehaviorState | None, NavStatus | None, Supervisor], None]


class Interrupted(Exception):
    pass


class StackError(RuntimeError):
    """The stack could not be started at all (the router's port is taken, the router is unreachable)."""


ROUTER_TIMEOUT = 20.0   # s for the router (ours started, or --connect's) to take the launcher's session


def _open_client(endpoint: str, sup: Supervisor) -> zenoh.Session:
    """The launcher's own session, a client of the router (as the operator); clear errors when the
    router we started exits (its port taken) or the one given with --connect cannot be reached."""
    deadline = time.monotonic() + ROUTER_TIMEOUT
    opts = ZenohOptions(mode="client", connect=[endpoint], identity="operator").to_config()
    while True:
        router = sup.router
        if router is not None and router.proc.poll() is not None:
            sup.stop_all()
            tail = " / ".join(sup.tail("router", 3))
            raise StackError(f"cannot start the embedded router on {endpoint} (is another router or zenav up "
                             f"running there? use --port or --connect): {tail}")
        try:
            return zenoh.open(opts)
        except zenoh.ZError as exc:
            if time.monotonic() > deadline:
                sup.stop_all()
                raise StackError(f"cannot reach the router at {endpoint}: {str(exc).split(' at /')[0]}") from None
            time.sleep(0.1)


def run_scenario(scenario: Scenario, opts: StackOptions, progress: ProgressFn | None = None,
                 should_stop: Callable[[], bool | str] = lambda: False) -> RunResult:
    """Run ``scenario`` end to end and return what happened; never raises for a failed run.
    ``should_stop`` ends the run when it returns something true; a string is the run's reason (else
    "interrupted")."""
    result = RunResult(scenario=scenario.name, mode=opts.mode)
    robot_keys = Keys(opts.robot)
    pose = opts.pose or default_pose_source(scenario)
    result.pose_source = pose
    overrides = stack_overrides(scenario, opts)
    try:
        load_config(opts.config, overrides)
    except ConfigError as exc:
        raise StackError(f"--pose {pose}: {exc}") from None
    from services.runtime.security import credentials_dir

    env = {"ZENAV_CREDENTIALS_DIR": str(credentials_dir())}     # the embedded router's passwords
    if opts.state_dir:
        env["ZENAV_STATE_DIR"] = str(opts.state_dir)
    endpoint = opts.connect or f"tcp/127.0.0.1:{opts.port}"
    sup = Supervisor(endpoint, [], opts.log_dir, env=env)
    if not opts.connect:
        # The router is a process of its own, restarted by the supervisor if it dies (the services and
        # this session reconnect to it by themselves).
        sup.start_router(endpoint)
    session = _open_client(endpoint, sup)
    # A run is a new mission: a goal or PRM walls a previous run left in the journal must not be resumed (the e-stop's
    # journal stays: an engaged e-stop holds across runs until the operator releases it).
    from services.runtime.state_store import StateStore

    store = StateStore(opts.robot, opts.state_dir)
    estop = store.get("estop") if not opts.connect else None
    if estop and estop.get("engaged"):
        log.warning("the e-stop is ENGAGED (%s): the robot will not move until `zenav estop --release`",
                    estop.get("reason") or "no reason given")
    store.delete("goal")
    store.delete("walls")
    common = ["--robot", opts.robot, *(["--config", opts.config] if opts.config else [])]
    for o in overrides:
        common += ["--set", o]
    sup.common_args = common
    recorder = Recorder(session, robot_keys, poses=pose == LOCALIZER)
    bag = None
    if opts.record:
        from zenav.bag import BagWriter, Recorder as BagRecorder

        bag = BagRecorder(session, robot_keys, BagWriter(opts.record, load_config(opts.config, overrides),
                                                              opts.record_exclude))
    publishers = {}

    def put(suffix: str, msg: Message) -> None:
        if suffix not in publishers:
            publishers[suffix] = session.declare_publisher(robot_keys.key(suffix),
                                                           congestion_control=zenoh.CongestionControl.BLOCK)
        publishers[suffix].put(msg.encode())

    def alive() -> set[str]:
        return alive_services(session, opts.robot, timeout=1.0)

    def wait(pred: Callable[[], bool], timeout: float, what: str) -> None:
        deadline = time.monotonic() + timeout
        while not pred():
            stop = should_stop()
            if stop:
                raise Interrupted(stop if isinstance(stop, str) else "interrupted")
            for note in sup.check():
                result.restarts.append(note)
            if sup.gave_up():
                raise RuntimeError(f"{', '.join(sup.gave_up())} keeps crashing")
            if time.monotonic() > deadline:
                raise TimeoutError(f"timed out after {timeout:.0f}s waiting for {what}")
            time.sleep(0.02)

    goal_id = f"{scenario.name}-goal"
    t_wall0 = time.monotonic()
    end_stamp: list[float | None] = [None]   # stamp of the status that ended the run
    try:
        sim_mode = "--lockstep" if opts.mode == "lockstep" else "--realtime"
        scen_arg = ["--scenario", scenario.path or scenario.name]
        sup.start("planner", *scen_arg)
        sup.start("sensor_sim", *scen_arg, sim_mode)
        # Lockstep: the watchdog runs on the base's time (wall time means nothing there); realtime: on
        # motor_bridge's own receive clock.
        sup.start("motor_bridge", "--watchdog-clock", "base" if opts.mode == "lockstep" else "receive")
        sup.start("local_map")
        sup.start("behavior", *(["--controller", opts.controller] if opts.controller else []))
        if pose == LOCALIZER:
            sup.start(LOCALIZER, *scen_arg)
        if opts.ros2_args is not None:
            sup.start("ros2_bridge", *opts.ros2_args)
        wait(lambda: set(sup.children) <= alive(), READY_TIMEOUT, f"all {len(sup.children)} services to come up")

        gx, gy, gyaw = scenario.goal.pose
        goal = Goal(pose=Pose(x=gx, y=gy, yaw=gyaw), tolerance=scenario.goal.tolerance, id=goal_id)
        last_goal_put = [0.0]

        def planned() -> bool:
            # Re-send the goal until the behavior has it and a plan for it exists (a goal is an event;
            # a late subscriber must not miss it).
            st = recorder.latest()[2]
            have_plan = any(p.goal_id == goal_id for p in recorder.plans)
            if st is not None and st.goal_id == goal_id and st.state == NavState.FAILED:
                return True
            if st is not None and st.goal_id == goal_id and have_plan:
                return True
            if time.monotonic() - last_goal_put[0] > 1.0:
                put(keys.GOAL, goal)
                last_goal_put[0] = time.monotonic()
            return False

        wait(planned, PLAN_TIMEOUT, "the goal to be planned")
        with recorder.lock:
            ok_plans = [p for p in recorder.plans if p.goal_id == goal_id and p.ok]
        if ok_plans:
            result.plan = np.asarray(ok_plans[0].poses)[:, :2].tolist()
        if opts.mode == "lockstep":
            put(keys.SIM_CONTROL, SimControl(command="start"))
        t_wall0 = time.monotonic()
        t_sim0 = recorder.latest()[0].stamp if recorder.latest()[0] else 0.0
        wall_limit = opts.wall_limit or (scenario.time_limit * (3.0 if opts.mode == "realtime" else 2.0) + 30.0)

        def finished() -> bool:
            truth, state, status = recorder.latest()
            if progress:
                progress(truth, state, status, sup)
            if recorder.world_resets:
                # Whatever the behavior reports now, the run did not happen in one world: not a success.
                result.failed = True
                result.reason = recorder.world_resets[0]
                return True
            if truth is not None and scenario.goal.within_success_radius([truth.pose.x, truth.pose.y])[0]:
                end_stamp[0] = truth.stamp       # the judge's verdict; _finish finds the first such step
                return True
            with recorder.lock:
                terminal = recorder.terminal
            if terminal is not None and terminal.goal_id == goal_id:
                status = terminal
            if status is not None and status.goal_id == goal_id and status.state in (NavState.SUCCEEDED, NavState.FAILED):
                result.reason = status.message or status.state.value
                result.success = status.state == NavState.SUCCEEDED
                result.failed = not result.success
                end_stamp[0] = status.stamp
                return True
            if truth is not None and truth.stamp - t_sim0 > scenario.time_limit:
                result.timeout = True
                result.reason = f"time limit of {scenario.time_limit:.0f}s reached"
                # The run ends at the limit, not at whichever step was polled after it (lockstep runs
                # then compare row for row).
                end_stamp[0] = t_sim0 + scenario.time_limit
                return True
            if opts.mode == "lockstep" and truth is not None and truth.step == 0 and \
                    time.monotonic() - last_goal_put[0] > 1.0:
                put(keys.SIM_CONTROL, SimControl(command="start"))  # in case the first one was missed
                last_goal_put[0] = time.monotonic()
            return False

        try:
            wait(finished, wall_limit, "the robot to finish")
            if end_stamp[0] is not None:
                # The ground truth of the final step is in flight on another key: let it land.
                wait(lambda: recorder.latest()[0] is not None and recorder.latest()[0].stamp >= end_stamp[0],
                     5.0, "the last ground-truth message")
                # A run ended at a step (the time limit, the judge): the decision on that step's scan races
                # the next step's truth here. Let it land too, so the run's decisions (switches) and poses
                # are the same from run to run (a run a decision ended has it already; realtime may have
                # none to wait for).
                try:
                    wait(lambda: recorder.has_decision_for(end_stamp[0]), 2.0, "the last decision")
                except TimeoutError:
                    pass
        except TimeoutError as exc:
            result.timeout = True
            result.reason = f"wall-clock limit: {exc}"
    except Interrupted as why:
        result.reason = str(why)
    except (TimeoutError, RuntimeError) as exc:
        result.failed = True
        result.reason = str(exc)
    finally:
        result.wall_time = time.monotonic() - t_wall0
        if opts.mode == "lockstep":
            try:
                put(keys.SIM_CONTROL, SimControl(command="pause"))
            except Exception:
                pass
        sup.stop_all()
        recorder.close()
        if bag is not None:
            bag.close()
        for p in publishers.values():
            p.undeclare()
        session.close()
    _finish(result, recorder, end_stamp[0], scenario.goal, scenario.time_limit)
    return result


def judge_arrival(result: RunResult, goal: GoalSpec, arrived: bool = False) -> None:
    """A success is the behavior's SUCCEEDED, judged from its own pose estimate; the run counts it only if
    the simulator's truth ends within ``tolerance`` + ``ARRIVAL_SLACK`` of the goal. Where the goal has a
    success radius the judge's verdict (``arrived``: the truth came within it) stands instead."""
    if not (result.success and result.trajectory):
        return
    x, y = result.trajectory[-1][1:3]
    miss = math.hypot(x - goal.pose[0], y - goal.pose[1])
    if goal.success_radius is not None:
        if arrived:
            return
        why = f"the success radius: {goal.success_radius:.2f} m"
    elif miss <= goal.tolerance + ARRIVAL_SLACK:
        return
    else:
        why = f"tolerance {goal.tolerance:.2f} m + {ARRIVAL_SLACK:.2f} m"
    result.success, result.failed = False, True
    result.reason = (f"the behavior reported the goal reached, but the robot stopped {miss:.2f} m from it "
                     f"({why}): its pose estimate was off")


def _finish(result: RunResult, rec: Recorder, end_stamp: float | None, goal: GoalSpec,
            time_limit: float = math.inf) -> None:
    # One row per simulator step: while held at t = 0 the simulator repeats its state for late joiners.
    seen_steps: set[int] = set()
    truth = []
    for t in rec.truth:
        # The run ends at the decision that declared it over; steps the simulator made while the
        # launcher was stopping it are not part of it (so two lockstep runs compare row for row).
        if end_stamp is not None and t.stamp > end_stamp + 1e-9:
            break
        if t.step not in seen_steps:
            seen_steps.add(t.step)
            truth.append(t)
    if not truth:
        return
    inside = np.flatnonzero(goal.within_success_radius([[t.pose.x, t.pose.y] for t in truth]))
    arrived = int(inside[0]) if len(inside) else None
    if arrived is not None and (rec.world_resets or truth[arrived].stamp - truth[0].stamp > time_limit):
        arrived = None                   # not one world, or after the time limit: no arrival to judge
    if arrived is not None:
        # The judge ends the run at the first step the true centre is within its radius (BARN's run.py
        # polls Gazebo's model state); what the stack did or believed after that is not part of it.
        truth = truth[:arrived + 1]
        result.success, result.failed, result.timeout = True, False, False
        result.reason = (f"the robot's true centre came within the success radius "
                         f"({goal.success_radius:.2f} m) of the goal")
    ended_at_step = arrived is not None or result.timeout
    states = run_decisions(rec.states, truth[-1].scan_seq if ended_at_step else None, end_stamp)
    # each step's module: the decision on the newest scan taken by then (its stamp, a laser latency
    # earlier under ``realistic``, would give the decision on the next step's scan)
    seqs = np.array([s.scan_seq for s in states])
    rows, modules = [], []
    prev_collisions = 0
    for t in truth:
        rows.append([t.stamp, t.pose.x, t.pose.y, t.pose.yaw, t.linear, t.angular, t.clearance])
        i = int(np.searchsorted(seqs, t.scan_seq, side="right")) - 1 if t.scan_seq >= 0 else -1
        modules.append(states[i].module.value if i >= 0 else "IDLE")
        if t.collisions > prev_collisions:
            result.collision_points.append([t.pose.x, t.pose.y])
        prev_collisions = t.collisions
    result.trajectory = rows
    result.modules = modules
    traj = np.array(rows)
    result.time = float(traj[-1, 0] - traj[0, 0])
    result.path_length = path_length(traj[:, 1:3])
    result.min_clearance = float(traj[:, 6].min())
    result.collisions = int(truth[-1].collisions)
    result.lockstep_timeouts = int(truth[-1].lockstep_timeouts)
    if result.collisions:
        result.success = False
        result.reason = (f"{result.collisions} collision(s)" +
                         (f" ({result.reason})" if result.reason else ""))
    judge_arrival(result, goal, arrived is not None)
    if result.pose_source == LOCALIZER:
        result.localization = localization_error(truth, rec.poses)
        result.estimate = [[p.stamp, p.pose.x, p.pose.y, p.pose.yaw] for p in rec.poses if p.stamp > 0.0]
    result.behavior_switches = sum(a.module != b.module for a, b in zip(states, states[1:]))
    dt = np.diff(traj[:, 0], append=traj[-1, 0])
    for m in set(modules):
        result.module_time[m] = float(dt[np.array(modules) == m].sum())


def run_decisions(states: list[BehaviorState], last_scan: int | None = None,
                  end_stamp: float | None = None) -> list[BehaviorState]:
    """The decisions that are part of the run, in scan order (one per scan: each answers the scan of its
    ``scan_seq``). Where the judge or the time limit ended the run at a step (``last_scan``: the newest scan
    taken by then), the decisions on the scans up to it: under ``realistic`` a decision carries its scan's
    stamp, a laser latency before the step that took it, so the decision on the next step's scan would pass
    a test by stamp. Where a decision ended the run (``end_stamp``: its stamp), the decisions up to that one.
    Switches, and the module of each trajectory row, are counted over these."""
    order = sorted((s for s in states if s.scan_seq >= 0), key=lambda s: s.scan_seq)
    if (last_scan is None or last_scan < 0) and end_stamp is not None:
        last_scan = max((s.scan_seq for s in order if s.stamp <= end_stamp + 1e-9), default=-1)
    if last_scan is None:
        return order
    return [s for s in order if s.scan_seq <= last_scan]


def localization_error(truth: list[SimTruth], poses: list[Pose2D]) -> dict[str, float]:
    """The published pose against the truth of the same stamp: median / p99 / max position error (m) and
    median / p99 heading error (deg), over the poses that have a truth row at their stamp; and how many
    poses came without a covariance (ground truth published on ``pose``)."""
    at = {round(t.stamp, 6): t.pose for t in truth}
    pos, head = [], []
    bare = sum(1 for p in poses if p.covariance is None)
    for p in poses:
        t = at.get(round(p.stamp, 6))
        if t is None or p.stamp == 0.0:      # stamp 0: the initial pose, republished before the first scan
            continue
        pos.append(math.hypot(p.pose.x - t.x, p.pose.y - t.y))
        head.append(abs(math.degrees(math.atan2(math.sin(p.pose.yaw - t.yaw), math.cos(p.pose.yaw - t.yaw)))))
    if not pos:
        return {}
    return {"samples": float(len(pos)), "without_covariance": float(bare), "median": float(np.median(pos)),
            "p99": float(np.percentile(pos, 99)),
            "max": float(np.max(pos)), "heading_median": float(np.median(head)),
            "heading_p99": float(np.percentile(head, 99))}
