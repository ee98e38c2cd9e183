"""The planner as a real process on a local router: goal -> plan, the PRM replan round trip, in-order
answers, expiry by stamps, errors, and robot namespace isolation."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import yaml

from schemas import Goal, Keys, Path as PathMsg, PathReason, Pose, Pose2D, ReplanReply, ReplanRequest, keys
from services.runtime import load_config
from zenav.testing import MRPB_DATA, Probe, ServiceProcess

MRPB = MRPB_DATA
needs_mrpb = pytest.mark.skipif(not MRPB.is_dir(), reason=f"MRPB data not at {MRPB} (set ZENAV_DATA)")
MEMORY = load_config().planner.replan_memory
TIMEOUT = 10.0

START, GOAL = (1.0, 0.75), (11.0, 0.75)


def _wall(x: float, y0: float, y1: float) -> np.ndarray:
    ys = np.arange(y0, y1 + 1e-9, 0.05)
    return np.column_stack([np.full_like(ys, x), ys]).astype(np.float32)


LOWER_WALL, UPPER_WALL = _wall(6.0, 0.0, 1.5), _wall(6.0, 5.0, 6.0)


@pytest.fixture
def two_routes(tmp_path) -> Path:
    """A 12 x 6 m room, a block in the middle: the short way below it, the long way round above it."""
    path = tmp_path / "two_routes.yaml"
    path.write_text(yaml.safe_dump({
        "name": "two_routes",
        "world": {"bounds": [0, 0, 12, 6], "boxes": [{"at": [6.0, 3.25], "size": [6.0, 3.5]}]},
        "robot": {"start": [*START, 0.0]}, "goal": {"pose": [*GOAL, 0.0]}}))
    return path


def request(stamp: float, obstacles=np.zeros((0, 2), np.float32), goal: Pose | None = None) -> ReplanRequest:
    return ReplanRequest(stamp=stamp, start=Pose(x=START[0], y=START[1]), goal=goal, obstacles=obstacles)


def ask(probe: Probe, req: ReplanRequest, robot: str = "robot/r1", timeout: float = TIMEOUT):
    """Send a replan query now; returns a function that waits for and decodes its reply."""
    replies = probe.session.get(Keys(robot).key(keys.PLANNER_REPLAN), payload=req.encode(), timeout=timeout)

    def reply() -> ReplanReply:
        for r in replies:
            if r.ok is not None:
                return ReplanReply.decode(r.ok.payload.to_bytes())
            raise AssertionError(f"planner replied with an error: {r.err.payload.to_bytes()!r}")
        raise AssertionError("no reply from the planner")

    return reply


def takes_upper_corridor(path: PathMsg) -> bool:
    return path.ok and float(np.max(path.poses[:, 1])) > 5.0


def is_direct(path: PathMsg) -> bool:
    return path.ok and float(np.max(path.poses[:, 1])) < 1.5


def test_goal_plan_and_replan_round_trip(router, probe, two_routes, tmp_path):
    probe.record(keys.PLAN)
    with ServiceProcess("planner", router.endpoint, "--scenario", str(two_routes), log_dir=tmp_path) as svc:
        probe.wait_alive("planner")

        # A goal before any pose: the planner waits for the first pose, then plans from it.
        probe.put(keys.GOAL, Goal(stamp=5.0, pose=Pose(x=GOAL[0], y=GOAL[1]), id="g1"))
        probe.put(keys.POSE, Pose2D(stamp=5.0, pose=Pose(x=1.2, y=0.8)))
        plan = probe.wait_for(keys.PLAN, lambda m: m.goal_id == "g1", TIMEOUT)
        assert plan.reason == PathReason.GOAL and is_direct(plan), svc.log()
        np.testing.assert_allclose(plan.poses[0, :2], (1.2, 0.8), atol=1e-9)
        np.testing.assert_allclose(plan.poses[-1, :2], GOAL, atol=1e-9)
        assert plan.stamp == 5.0

        # PRM: a wall across the short corridor -> the reply and the published plan take the long way.
        reply = ask(probe, request(6.0, LOWER_WALL))()
        assert reply.registered > 0 and reply.plan_time > 0
        assert reply.path.reason == PathReason.REPLAN and reply.path.goal_id == "g1"
        assert takes_upper_corridor(reply.path)
        published = probe.wait_for(keys.PLAN, lambda m: m.reason == PathReason.REPLAN, TIMEOUT)
        np.testing.assert_array_equal(published.poses, reply.path.poses)

        # Two requests at once are answered in order: the second (no obstacles of its own) already
        # sees the upper corridor registered by the first, so both say "no path".
        first = ask(probe, request(7.0, UPPER_WALL))
        second = ask(probe, request(7.0))
        r1, r2 = first(), second()
        assert r1.path.reason == PathReason.NO_PATH and len(r1.path.poses) == 0
        assert r2.path.reason == PathReason.NO_PATH, "answered out of order"
        assert r1.path.seq < r2.path.seq

        # Registered walls expire by the requests' stamps, not the wall clock.
        later = ask(probe, request(7.0 + MEMORY + 1.0))()
        assert later.path.reason == PathReason.REPLAN and is_direct(later.path)

        # A goal inside an obstacle is an error reply, not a crash; the service keeps serving.
        bad = ask(probe, request(40.0, goal=Pose(x=6.0, y=3.0)))()
        assert bad.path.reason == PathReason.ERROR and "obstacle" in bad.path.message
        assert ask(probe, request(40.0))().path.ok
        assert svc.alive


def test_a_request_for_another_robot_never_touches_this_robots_map(router, probe, two_routes, tmp_path):
    for robot in ("r1", "r2"):
        (tmp_path / robot).mkdir()
    with ServiceProcess("planner", router.endpoint, "--scenario", str(two_routes), "--robot", "robot/r1",
                        log_dir=tmp_path / "r1"), \
         ServiceProcess("planner", router.endpoint, "--scenario", str(two_routes), "--robot", "robot/r2",
                        log_dir=tmp_path / "r2"):
        probe.wait_alive("planner")
        with Probe(router.endpoint, robot="robot/r2") as probe2:
            probe2.wait_alive("planner")
        goal = Pose(x=GOAL[0], y=GOAL[1])
        r2 = ask(probe, request(1.0, LOWER_WALL, goal), robot="robot/r2")()
        assert takes_upper_corridor(r2.path)
        r1 = ask(probe, request(1.0, goal=goal), robot="robot/r1")()
        assert r1.registered == 0 and is_direct(r1.path)
        # And r2 keeps its own wall.
        assert takes_upper_corridor(ask(probe, request(2.0, goal=goal), robot="robot/r2")().path)


@needs_mrpb
def test_map_server_map_plans_and_a_bad_map_exits_naming_file_and_field(router, probe, tmp_path):
    probe.record(keys.PLAN)
    maze = MRPB / "maze" / "map.yaml"
    with ServiceProcess("planner", router.endpoint, "--map", str(maze), log_dir=tmp_path) as svc:
        probe.wait_alive("planner")
        probe.put(keys.POSE, Pose2D(stamp=1.0, pose=Pose(x=8.671, y=-12.264)))
        probe.put(keys.GOAL, Goal(stamp=1.0, pose=Pose(x=-30.0, y=0.0), id="off"))
        off = probe.wait_for(keys.PLAN, lambda m: m.goal_id == "off", TIMEOUT)
        assert off.reason == PathReason.ERROR and "off the map" in off.message and len(off.poses) == 0
        probe.put(keys.GOAL, Goal(stamp=2.0, pose=Pose(x=2.881, y=10.824), id="maze1"))
        plan = probe.wait_for(keys.PLAN, lambda m: m.goal_id == "maze1", TIMEOUT)
        assert plan.reason == PathReason.GOAL and plan.ok, svc.log()

    broken = tmp_path / "broken.yaml"
    broken.write_text("image: map.pgm\nresolution: 0\norigin: [0, 0, 0]\n")
    (tmp_path / "bad").mkdir()
    with ServiceProcess("planner", router.endpoint, "--map", str(broken), log_dir=tmp_path / "bad") as bad:
        code = bad.proc.wait(TIMEOUT)
        assert code == 2
        assert str(broken) in bad.log() and "resolution" in bad.log()
