"""The ``zenav`` command: run the stack, run one service, inspect topics, send goals, export schemas."""

from __future__ import annotations

import argparse
import importlib
import json
import sys
import time
from pathlib import Path

import numpy as np

SERVICE_NAMES = ("sensor_sim", "motor_bridge", "local_map", "behavior", "planner", "hokuyo", "localizer", "ros2_bridge")


# --- zenav up ------------------------------------------------------------------------------------------
def up_options(args: argparse.Namespace, log_dir: Path, ros2_args: list[str] | None = None):
    """``zenav up``'s flags as the launcher's options."""
    from zenav.run import StackOptions

    return StackOptions(mode="realtime" if args.realtime else "lockstep", connect=args.connect, port=args.port,
                        robot=args.robot, config=args.config, overrides=args.set, controller=args.controller,
                        log_dir=log_dir, conditions=args.conditions,
                        robot_profile=args.robot_profile, record=Path(args.record) if args.record else None,
                        record_exclude=tuple(args.record_exclude), ros2_args=ros2_args, pose=args.pose)


def cmd_up(args: argparse.Namespace) -> int:
    from navlib import scenario as scenario_mod
    from zenav.plot import plot_scenario_run
    from zenav.run import StackError, run_scenario

    try:
        scen = scenario_mod.load(args.scenario)
    except scenario_mod.ScenarioError as exc:
        print(f"zenav up: {exc}", file=sys.stderr)
        return 2
    if args.record:
        from zenav.bag import check_bag_path
        try:
            check_bag_path(Path(args.record))
        except (FileExistsError, ValueError) as exc:
            print(f"zenav up: --record {exc}", file=sys.stderr)
            return 2
    out = Path(args.out)
    ros2_args = None
    if args.ros2:
        ros2_args, why = _ros2_bridge_args(args)
        if why:
            print(f"zenav up: {why}", file=sys.stderr)
            return 2
    opts = up_options(args, out / "logs" / scen.name, ros2_args)
    from services.runtime import StopFlag

    stop = StopFlag()
    tty = sys.stdout.isatty()
    shown = {"at": 0.0, "module": None, "notes": 0}

    def progress(truth, state, status, sup):
        for note in sup.events[shown["notes"]:]:
            print(f"\n! {note}" if tty else f"! {note}", flush=True)
        shown["notes"] = len(sup.events)
        now = time.monotonic()
        module = state.module.value if state else "-"
        if not (tty and now - shown["at"] > 0.2) and not (now - shown["at"] > 2.0) and module == shown["module"]:
            return
        shown["at"], shown["module"] = now, module
        t = truth.stamp if truth else 0.0
        v = truth.linear if truth else 0.0
        left = status.distance_left if status else float("nan")
        line = f"t={t:6.1f}s  {module:<4}  distance left {left:5.2f} m  speed {v:4.2f} m/s"
        if truth and truth.collisions:
            line += f"  COLLISIONS {truth.collisions}"
        if state and state.reason:
            line += f"  | {state.reason[:60]}"
        print(("\r" + line.ljust(110)) if tty else line, end="" if tty else "\n", flush=True)

    robot = opts.robot_profile or scen.robot.profile
    print(f"zenav up: scenario {scen.name} ({opts.mode}, conditions {opts.conditions}"
          f"{', robot ' + robot if robot else ''}), "
          f"{'router ' + args.connect if args.connect else f'embedded router on tcp/127.0.0.1:{args.port}'}",
          flush=True)
    try:
        result = run_scenario(scen, opts, progress=progress, should_stop=lambda: bool(stop))
    except StackError as exc:
        print(f"zenav up: {exc}", file=sys.stderr)
        return 2
    finally:
        stop.restore()
    if tty:
        print()
    out.mkdir(parents=True, exist_ok=True)
    png = out / f"{scen.name}-trajectory.png"
    if result.trajectory:
        plot_scenario_run(png, scen, result, f"{scen.name}: {'success' if result.success else result.reason} "
                                             f"({result.time:.1f} s, {result.path_length:.1f} m)")
    result.write_json(out / f"{scen.name}-run.json")
    verdict = "SUCCEEDED" if result.success else "FAILED"
    print(f"{verdict}: {result.reason}")
    print(f"  time {result.time:.1f} s simulated in {result.wall_time:.1f} s wall ({result.speedup:.1f}x), "
          f"path {result.path_length:.2f} m, min clearance {result.min_clearance:.3f} m, "
          f"collisions {result.collisions}, behavior switches {result.behavior_switches}"
          + (f", lockstep timeouts {result.lockstep_timeouts}" if result.lockstep_timeouts else ""))
    if result.localization:
        loc = result.localization
        print(f"  localizer error: median {loc['median']:.3f} m, p99 {loc['p99']:.3f} m, max {loc['max']:.3f} m, "
              f"heading median {loc['heading_median']:.2f} deg")
    if result.module_time:
        print("  time per module: " + ", ".join(f"{m} {t:.1f}s" for m, t in sorted(result.module_time.items())))
    for note in result.restarts:
        print(f"  ! {note.splitlines()[0]}")
    if result.trajectory:
        print(f"  trajectory: {png}")
    print(f"  logs: {opts.log_dir}")
    if result.reason == "interrupted":
        return 130
    return 0 if result.success else 1


def _ros2_bridge_args(args: argparse.Namespace) -> tuple[list[str], str]:
    """The bridge's flags for ``zenav up --ros2``, or a reason why not. rmw_zenohd listens on port 7447,
    which is also our embedded router's default: both cannot run on one host, and the bridge must not be
    pointed at our own router by accident."""
    if not args.ros2_connect:
        return [], ("--ros2 needs --ros2-connect ENDPOINT: the ROS machine's rmw_zenohd (tcp/<host>:7447 by "
                    "default). On the same host rmw_zenohd holds port 7447, so run zenav's router elsewhere: "
                    "zenav up --port 7448 --ros2 --ros2-connect tcp/127.0.0.1:7447")
    ours = args.connect or f"tcp/127.0.0.1:{args.port}"
    for ep in args.ros2_connect:
        if ep.split("#")[0].replace("localhost", "127.0.0.1") == ours.replace("localhost", "127.0.0.1"):
            return [], (f"--ros2-connect {ep} is zenav's own router; rmw_zenohd's default port 7447 is zenav's "
                        f"default too: give zenav another one with --port")
    out = [a for ep in args.ros2_connect for a in ("--ros2-connect", ep)]
    if args.ros2_domain is not None:
        out += ["--ros2-domain", str(args.ros2_domain)]
    if args.ros2_namespace is not None:
        out += ["--ros2-namespace", args.ros2_namespace]
    return out, ""


# --- record / play / view ------------------------------------------------------------------------------
def _wait_stop(stop, duration: float | None) -> None:
    deadline = time.monotonic() + duration if duration else None
    while not stop and (deadline is None or time.monotonic() < deadline):
        time.sleep(0.05)


def cmd_record(args: argparse.Namespace) -> int:
    from schemas import Keys, robot_namespace
    from services.runtime import StopFlag
    from services.runtime.config import ConfigError, load_config
    from zenav.bag import BagWriter, Recorder

    try:
        writer = BagWriter(args.bag, load_config(args.config, args.set), tuple(args.exclude))
    except (FileExistsError, ValueError, ConfigError) as exc:
        print(f"zenav record: {exc}", file=sys.stderr)
        return 2
    session = _session(args)
    stop = StopFlag()
    rec = Recorder(session, Keys(robot_namespace(args.robot)), writer)
    print(f"zenav record: writing {args.bag} (Ctrl-C to stop)", flush=True)
    try:
        _wait_stop(stop, args.duration)
    finally:
        rec.close()
        session.close()
        stop.restore()
    total = sum(writer.counts.values())
    print(f"{total} messages on {len(writer.counts)} topics" + (f", {writer.bad} bad dropped" if writer.bad else ""))
    return 0


def cmd_play(args: argparse.Namespace) -> int:
    from schemas import Goal, Keys, Pose, robot_namespace
    from services.runtime.config import load_config
    from zenav import bag

    cfg = load_config(args.config, args.set)
    try:
        contents = bag.read_bag(args.bag, cfg)
    except Exception as exc:  # rosbags raises its own errors for a missing or foreign folder
        print(f"zenav play: cannot read {args.bag}: {exc}", file=sys.stderr)
        return 2
    print(f"zenav play: {len(contents.messages)} messages; " +
          ", ".join(f"{k} from {v}" for k, v in sorted(contents.source.items()) if k in ("scan", "odom", "goal")))
    if args.live:
        from services.runtime import StopFlag

        session = _session(args, identity="player")      # the ACL's log-replay row: scan, odom, goal
        stop = StopFlag()
        try:
            n = bag.feed(contents, session, Keys(robot_namespace(args.robot)), rate=args.rate,
                         should_stop=lambda: bool(stop))
        finally:
            session.close()
            stop.restore()
        print(f"sent {n} scan and odom messages")
        return 0
    goal = Goal(pose=Pose(x=args.goal[0], y=args.goal[1]), id="play-goal") if args.goal else None
    replayed = bag.replay(contents, cfg, args.controller, goal)
    recorded = bag.recorded_decisions(contents)
    counts: dict[str, int] = {}
    for d in replayed:
        counts[d.module] = counts.get(d.module, 0) + 1
    print(f"{len(replayed)} decisions: " + ", ".join(f"{m} {c}" for m, c in sorted(counts.items())))
    if args.json:
        Path(args.json).write_text(json.dumps([d.__dict__ for d in replayed], indent=0))
    if not recorded:
        return 0
    n, diffs = bag.compare(recorded, replayed)
    for d in diffs[:10]:
        print("  " + d)
    print(f"{'SAME' if not diffs else 'DIFFERENT'}: {n - len(diffs)} of {n} recorded decisions reproduced")
    return 0 if not diffs else 1


def cmd_view(args: argparse.Namespace) -> int:
    from schemas import Keys, robot_namespace
    from services.runtime import StopFlag
    from services.runtime.config import load_config
    from zenav.view import LiveView, attach

    session = _session(args)
    try:
        view = LiveView(load_config(args.config, args.set), host=args.host, port=args.ws_port)
    except BaseException:
        session.close()
        raise
    stop = StopFlag()
    sub = attach(session, Keys(robot_namespace(args.robot)), view)
    print(f"zenav view: Foxglove WebSocket on ws://{args.host}:{view.port} (Open connection in Foxglove; "
          f"layout docs/ros2/foxglove-layout.json). Ctrl-C to stop.", flush=True)
    try:
        _wait_stop(stop, args.duration)
    finally:
        sub.undeclare()
        session.close()
        view.close()
        stop.restore()
    print(f"{view.sent} messages sent")
    return 0


# --- zenav run SERVICE ---------------------------------------------------------------------------------
def cmd_run(args: argparse.Namespace, rest: list[str]) -> int:
    mod = importlib.import_module(f"services.{args.service}.service")
    return mod.main(rest)


# --- safety --------------------------------------------------------------------------------------------
def _journal_estop(robot, args: argparse.Namespace) -> None:
    """The e-stop state in this machine's journal, which the next motor_bridge starts from."""
    from services.runtime.state_store import StateStore

    StateStore(robot.robot).put("estop", {"engaged": not args.release, "reason": args.reason, "at": time.time()})


def cmd_estop(args: argparse.Namespace) -> int:
    import zenoh

    from schemas import EStop, Keys, keys, robot_namespace

    robot = Keys(robot_namespace(args.robot))
    key = robot.key(keys.ESTOP_RELEASE if args.release else keys.ESTOP)
    try:
        session = _session(args, identity="operator")
    except NoRouter as exc:
        # No router (the stack is down): the e-stop still takes effect, in the journal the next motor_bridge
        # starts from.
        _journal_estop(robot, args)
        print(f"{'released' if args.release else 'ENGAGED'} in this machine's e-stop journal (no router: {exc})")
        return 0
    try:
        pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 3.0
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.05)
        pub.put(EStop(engaged=not args.release, reason=args.reason).encode())
        listening = pub.matching_status.matching
        note = ""
        if not listening:
            # No motor_bridge running: its journal on this machine is the state; write it directly (the
            # next motor_bridge starts from it).
            _journal_estop(robot, args)
            note = " (no motor_bridge listening: written to this machine's e-stop journal)"
        print(f"{'released' if args.release else 'ENGAGED'} on {key}{note}")
        pub.undeclare()
    finally:
        session.close()
    return 0


def cmd_credentials(args: argparse.Namespace) -> int:
    from services.runtime.security import load_credentials

    creds = load_credentials(rotate=args.rotate)
    print(f"{creds.path}: {len(creds.users)} identities ({', '.join(sorted(creds.users))})"
          + ("; rotated: restart the router and every service" if args.rotate else ""))
    return 0


# --- inspection ----------------------------------------------------------------------------------------
class NoRouter(RuntimeError):
    """A tool's Zenoh session could not reach any router it was told to connect to."""


def _session(args, identity: str = "observer"):
    import zenoh

    from services.runtime.zconfig import DEFAULT_ENDPOINT, zenoh_options

    opts = zenoh_options(args, identity=identity)
    try:
        return zenoh.open(opts.to_config())
    except zenoh.ZError as exc:
        where = ", ".join(opts.connect or ([DEFAULT_ENDPOINT] if opts.mode == "client" else [])) or "its endpoints"
        raise NoRouter(f"cannot reach a Zenoh router at {where} (is the stack up? `zenav up` listens on "
                       f"tcp/127.0.0.1:7447 unless --port; give --connect ENDPOINT): {exc}") from None


def cmd_echo(args: argparse.Namespace) -> int:
    from schemas import robot_namespace
    from zenav.zenoh_cli_codec import decode_payload

    robot = robot_namespace(args.robot)
    # A key under the namespace (robot/r1/scan) or a wildcard is taken as it is; anything else is a suffix.
    absolute = args.key.startswith(robot + "/") or args.key.startswith("*")
    key = args.key if absolute else f"{robot}/{args.key}"
    count = {"n": 0}
    session = _session(args)
    from services.runtime import StopFlag

    import queue

    q: queue.SimpleQueue = queue.SimpleQueue()
    stop = StopFlag(wake=lambda: q.put(None))    # a signal wakes the get (services.runtime.node.Node)
    sub = session.declare_subscriber(key, lambda s: q.put((str(s.key_expr), s.payload.to_bytes())))
    try:
        while not stop and (args.count is None or count["n"] < args.count):
            try:
                item = q.get(timeout=0.1)
            except queue.Empty:
                continue
            if item is None:
                continue
            k, payload = item
            print(json.dumps(decode_payload(k, payload, full=args.full), default=str), flush=True)
            count["n"] += 1
    finally:
        sub.undeclare()
        session.close()
    return 0


def cmd_topics(args: argparse.Namespace) -> int:
    from schemas import robot_namespace
    from zenav.health import alive_services

    robot = robot_namespace(args.robot)
    import threading

    lock = threading.Lock()
    stats: dict[str, list[float]] = {}

    def on_sample(s):
        with lock:
            stats.setdefault(str(s.key_expr), []).append(time.monotonic())
            stats[str(s.key_expr)].append(len(s.payload.to_bytes()))

    session = _session(args)
    sub = session.declare_subscriber(f"{robot}/**", on_sample)
    try:
        t0 = time.monotonic()
        deadline = t0 + args.duration
        while time.monotonic() < deadline:
            time.sleep(0.05)
        alive = sorted(alive_services(session, robot, timeout=1.0))
    finally:
        sub.undeclare()
        session.close()
    print(f"{'key':<34} {'msgs':>6} {'rate Hz':>8} {'bytes':>8}   (over {args.duration:.1f}s)")
    with lock:
        for key in sorted(stats):
            vals = stats[key]
            times, sizes = vals[0::2], vals[1::2]
            rate = (len(times) - 1) / (times[-1] - times[0]) if len(times) > 1 and times[-1] > times[0] else 0.0
            print(f"{key:<34} {len(times):>6} {rate:>8.1f} {int(np.mean(sizes)):>8}")
    print(f"alive: {', '.join(alive) if alive else '(none)'}")
    return 0


def _put_once_matched(session, key: str, payload: bytes, timeout: float = 3.0) -> bool:
    """Put one message (an event: a goal, a pose estimate) once a subscriber matches, or after ``timeout``
    s, so it is not sent into the void; True if one matched."""
    import zenoh

    pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
    try:
        deadline = time.monotonic() + timeout
        while not pub.matching_status.matching and time.monotonic() < deadline:
            time.sleep(0.05)
        pub.put(payload)
        return bool(pub.matching_status.matching)
    finally:
        pub.undeclare()


def cmd_goal(args: argparse.Namespace) -> int:
    from schemas import Goal, Keys, Pose, robot_namespace

    robot = Keys(robot_namespace(args.robot))
    goal = Goal(pose=Pose(x=args.x, y=args.y, yaw=args.yaw), tolerance=args.tolerance,
                id=args.id or f"goal-{int(time.time())}", use_yaw=args.use_yaw)
    session = _session(args, identity="operator")
    try:
        matched = _put_once_matched(session, robot.goal, goal.encode())
        print(json.dumps({"key": robot.goal, "id": goal.id, "x": args.x, "y": args.y, "yaw": args.yaw,
                          "matched": matched}))
    finally:
        session.close()
    return 0


def cmd_pose(args: argparse.Namespace) -> int:
    """Publish an initial pose (or global localization) on ``initialpose``, like RViz's 2D Pose Estimate."""
    from schemas import InitialPose, Keys, Pose, robot_namespace

    if not args.global_localization and (args.x is None or args.y is None):
        print("zenav pose: give X Y [YAW], or --global", file=sys.stderr)
        return 2
    robot = Keys(robot_namespace(args.robot))
    msg = (InitialPose(global_localization=True) if args.global_localization else
           InitialPose(pose=Pose(x=args.x, y=args.y, yaw=args.yaw or 0.0), std_xy=args.std_xy, std_yaw=args.std_yaw))
    session = _session(args, identity="operator")
    try:
        matched = _put_once_matched(session, robot.initial_pose, msg.encode())
        print(json.dumps({"key": robot.initial_pose, "global": args.global_localization, "x": args.x, "y": args.y,
                          "yaw": args.yaw, "matched": matched}))
    finally:
        session.close()
    return 0


def cmd_schemas(args: argparse.Namespace) -> int:
    from schemas.export import write_json_schemas

    paths = write_json_schemas(Path(args.out))
    for p in paths:
        print(p)
    return 0


def cmd_config(args: argparse.Namespace) -> int:
    import yaml

    from services.runtime.config import ConfigError, load_config

    try:
        cfg = load_config(args.config, args.set)
    except ConfigError as exc:
        print(f"zenav config: {exc}", file=sys.stderr)
        return 2
    print(yaml.safe_dump(cfg.model_dump(), sort_keys=False), end="")
    return 0


def cmd_scenarios(args: argparse.Namespace) -> int:
    from navlib import scenario as scenario_mod

    for name in scenario_mod.builtin_names():
        s = scenario_mod.load(name)
        print(f"{name:<24} {s.description}")
    return 0


def add_reality_args(p: argparse.ArgumentParser) -> None:
    """``--conditions`` and ``--robot-profile`` (names from services/runtime/profiles.yaml)."""
    from services.runtime.config import overlays

    table = overlays()
    p.add_argument("--conditions", choices=list(table["conditions"]), default="realistic",
                   help="named set of simulated conditions: realistic (wheel odometry drift, base and laser "
                        "latency, URG noise, a noisy pose) or ideal (none of it); docs/conditions.md "
                        "(default realistic)")
    p.add_argument("--robot-profile", choices=list(table["robot_profiles"]),
                   help="robot footprint, limits and wheels (default: the scenario's robot.profile, else paper)")


def build_parser() -> argparse.ArgumentParser:
    from services.runtime.zconfig import add_zenoh_args

    p = argparse.ArgumentParser(prog="zenav", description="Reactive navigation (Kang et al. 2008) on Zenoh.")
    sub = p.add_subparsers(dest="command", required=True)

    up = sub.add_parser("up", help="run the whole stack on a scenario and report (the embedded default)")
    up.add_argument("--scenario", default="default", help="built-in name or YAML file (default: default)")
    mode = up.add_mutually_exclusive_group()
    mode.add_argument("--lockstep", action="store_true", help="deterministic, as fast as the pipeline goes (default)")
    mode.add_argument("--realtime", action="store_true", help="simulate at wall-clock rate")
    up.add_argument("--connect", metavar="ENDPOINT", help="use this router instead of the embedded one")
    up.add_argument("--port", type=int, default=7447, help="embedded router port on 127.0.0.1 (default 7447)")
    up.add_argument("--robot", default="robot/r1", help="robot namespace (default robot/r1)")
    up.add_argument("--config", help="config file merged over the defaults")
    up.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE", help="config override")
    up.add_argument("--controller", choices=("kang2008", "dwa", "vff", "vfh", "eband"),
                    help="behavior controller (default kang2008; dwa, vff, vfh, eband: the baselines)")
    add_reality_args(up)
    up.add_argument("--out", default="out", help="folder for the trajectory PNG, run JSON and logs (default out)")
    up.add_argument("--record", metavar="BAG", help="also record the run to this rosbag2/MCAP folder")
    up.add_argument("--record-exclude", action="append", default=[], metavar="KEY",
                    help="key suffix to leave out of the recording (repeatable, e.g. local_map)")
    up.add_argument("--ros2", action="store_true", help="also run ros2_bridge (needs --ros2-connect; docs/ros2.md)")
    up.add_argument("--ros2-connect", action="append", metavar="ENDPOINT",
                    help="the ROS machine's rmw_zenohd (its default port 7447 is also ours: use --port)")
    up.add_argument("--ros2-domain", type=int, help="ROS_DOMAIN_ID (default 0)")
    up.add_argument("--ros2-namespace", help="ROS namespace (default none)")
    up.add_argument("--pose", choices=("localizer", "truth", "noisy", "odom"),
                    help="where `pose` comes from: the localizer (default when the scenario has a map_server map), "
                         "the simulator's truth (default otherwise), or noisy/odom (sim.pose_source)")
    up.set_defaults(func=cmd_up)

    rec = sub.add_parser("record", help="record the stack to a rosbag2 folder with MCAP storage")
    rec.add_argument("bag", help="folder to create (never overwritten)")
    rec.add_argument("--duration", type=float, help="seconds to record (default until Ctrl-C)")
    rec.add_argument("--exclude", action="append", default=[], metavar="KEY",
                     help="key suffix to leave out (repeatable, e.g. local_map)")
    rec.add_argument("--robot", help="robot namespace")
    rec.add_argument("--config", help="config file merged over the defaults")
    rec.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    add_zenoh_args(rec)
    rec.set_defaults(func=cmd_record)

    play = sub.add_parser("play", help="replay a recording (ours or any ROS 2 bag with LaserScan and Odometry)")
    play.add_argument("bag", help="rosbag2 folder")
    play.add_argument("--live", action="store_true",
                      help="publish its scan and odom into a running stack instead of replaying offline")
    play.add_argument("--rate", type=float, default=1.0, help="--live speed factor, 0 = as fast as possible")
    play.add_argument("--goal", type=float, nargs=2, metavar=("X", "Y"),
                      help="offline: the goal, for a bag that has none")
    play.add_argument("--controller", choices=("kang2008", "dwa"), help="offline: behavior controller")
    play.add_argument("--json", metavar="FILE", help="offline: write the replayed decisions here")
    play.add_argument("--robot", help="robot namespace")
    play.add_argument("--config", help="config file merged over the defaults")
    play.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    add_zenoh_args(play)
    play.set_defaults(func=cmd_play)

    view = sub.add_parser("view", help="live Foxglove WebSocket server for the running stack")
    view.add_argument("--host", default="127.0.0.1", help="address to serve on (default 127.0.0.1)")
    view.add_argument("--ws-port", type=int, default=8765, help="WebSocket port (default 8765, Foxglove's)")
    view.add_argument("--duration", type=float, help="seconds to serve (default until Ctrl-C)")
    view.add_argument("--robot", help="robot namespace")
    view.add_argument("--config", help="config file merged over the defaults")
    view.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    add_zenoh_args(view)
    view.set_defaults(func=cmd_view)

    run = sub.add_parser("run", help="run one service in the foreground (flags after the name go to it)",
                         add_help=False)
    run.add_argument("service", choices=SERVICE_NAMES)
    run.set_defaults(func=None)

    echo = sub.add_parser("echo", help="print decoded messages on a key as JSON lines")
    echo.add_argument("key", help="key below the robot namespace (scan, behavior/state) or a full key expression")
    echo.add_argument("--full", action="store_true", help="print arrays in full instead of summaries")
    echo.add_argument("-n", "--count", type=int, help="stop after N messages")
    echo.add_argument("--robot", help="robot namespace (env ZENAV_ROBOT; default robot/r1)")
    add_zenoh_args(echo)
    echo.set_defaults(func=cmd_echo)

    topics = sub.add_parser("topics", help="list the keys seen under the robot namespace with their rates")
    topics.add_argument("--duration", type=float, default=2.0, help="seconds to listen (default 2)")
    topics.add_argument("--robot", help="robot namespace")
    add_zenoh_args(topics)
    topics.set_defaults(func=cmd_topics)

    goal = sub.add_parser("goal", help="send a navigation goal (map frame)")
    goal.add_argument("x", type=float)
    goal.add_argument("y", type=float)
    goal.add_argument("yaw", type=float, nargs="?", default=0.0)
    goal.add_argument("--tolerance", type=float, default=0.3, help="m (default 0.3)")
    goal.add_argument("--id", help="goal id (default goal-<unix time>)")
    goal.add_argument("--use-yaw", action="store_true", help="the goal's yaw must be reached too")
    goal.add_argument("--robot", help="robot namespace")
    add_zenoh_args(goal)
    goal.set_defaults(func=cmd_goal)

    est = sub.add_parser("estop", help="engage the e-stop (latched), or --release it (operator identity)")
    est.add_argument("--release", action="store_true", help="release it (only the operator may, by the ACL)")
    est.add_argument("--reason", default="", help="why (kept in motor_bridge's journal and status)")
    est.add_argument("--robot", help="robot namespace")
    add_zenoh_args(est)
    est.set_defaults(func=cmd_estop)

    cred = sub.add_parser("credentials", help="create (first run) or --rotate the Zenoh credentials; print "
                                              "where they are (docs/security.md)")
    cred.add_argument("--rotate", action="store_true", help="new passwords for every identity")
    cred.set_defaults(func=cmd_credentials)
    pose = sub.add_parser("pose", help="set the localizer's pose (like RViz's 2D Pose Estimate) or --global")
    pose.add_argument("x", type=float, nargs="?")
    pose.add_argument("y", type=float, nargs="?")
    pose.add_argument("yaw", type=float, nargs="?", default=0.0, help="rad (default 0)")
    pose.add_argument("--global", dest="global_localization", action="store_true",
                      help="global localization: the next scan matched against the whole map")
    pose.add_argument("--std-xy", type=float, default=0.0,
                      help="m; spread of the particles (default: localizer.init_std_xy)")
    pose.add_argument("--std-yaw", type=float, default=0.0, help="rad (default: localizer.init_std_yaw)")
    pose.add_argument("--robot", help="robot namespace")
    add_zenoh_args(pose)
    pose.set_defaults(func=cmd_pose)

    sch = sub.add_parser("schemas", help="write the JSON Schema of every message")
    sch.add_argument("--out", default="schemas-json", help="folder (default schemas-json)")
    sch.set_defaults(func=cmd_schemas)

    cfg = sub.add_parser("config", help="print the merged configuration")
    cfg.add_argument("--config", help="config file merged over the defaults")
    cfg.add_argument("--set", action="append", default=[], metavar="SECTION.KEY=VALUE")
    cfg.set_defaults(func=cmd_config)

    sub.add_parser("bench", help="run a benchmark suite: paper, barn-train, barn-test, mrpb or scenario files "
                                 "(zenav bench --help)", add_help=False)

    scen = sub.add_parser("scenarios", help="list the built-in scenarios")
    scen.set_defaults(func=cmd_scenarios)
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    parser = build_parser()
    if argv and argv[0] == "bench":
        # The suite runner has its own parser (suites, controllers, seeds, data folder).
        from zenav.bench import main as bench_main

        return bench_main(argv[1:])
    if argv and argv[0] == "run":
        # Everything after the service name belongs to the service's own parser.
        if len(argv) < 2 or argv[1] not in SERVICE_NAMES:
            parser.parse_args(argv[:2])  # prints the usage error
        return cmd_run(argparse.Namespace(service=argv[1]), argv[2:])
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except NoRouter as exc:
        print(f"zenav {argv[0]}: {exc}", file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
