"""DWA baseline core: the dynamic window, admissibility, and heading to the goal (no Zenoh, no clock)."""

import math

import numpy as np
import pytest

from schemas import Module, NavState
from services.behavior.dwa import DWACore
from navlib.geometry import to_frame
from services.runtime.config import ConfigError, load_config

CFG = load_config()
R = CFG.robot
CELL = CFG.local_map.resolution


def wall_points(x: float, y0: float = -1.5, y1: float = 1.5, step: float = 0.04) -> np.ndarray:
    """A wall across the robot's way at base-frame x."""
    ys = np.arange(y0, y1 + 1e-9, step)
    return np.column_stack((np.full(len(ys), x), ys))


def core_with_goal(goal=(5.0, 0.0, 0.0), tolerance=0.3, **params) -> DWACore:
    cfg = CFG.model_copy(update={"dwa": CFG.dwa.model_copy(update=params)}) if params else CFG
    core = DWACore(cfg)
    core.set_goal(goal, tolerance, "g")
    return core


def simulate(core: DWACore, obstacles_map: np.ndarray, start, steps: int, dt: float = 0.1):
    """Kinematic unicycle driven by the core's commands; yields (pose, decision) per cycle."""
    x, y, th = start
    for k in range(steps):
        pts = to_frame(obstacles_map, (x, y, th)) if len(obstacles_map) else np.empty((0, 2))
        d = core.step(k * dt, (x, y, th), pts, CELL)
        yield (x, y, th), d
        for _ in range(5):
            h = dt / 5
            x += d.linear * math.cos(th) * h
            y += d.linear * math.sin(th) * h
            th += d.angular * h


def test_commands_stay_inside_the_dynamic_window():
    core = core_with_goal(goal=(0.0, 5.0, 0.0))       # goal to the left: it wants to turn hard
    prev = (0.0, 0.0)
    for (_, d) in simulate(core, np.empty((0, 2)), (0.0, 0.0, 0.0), 40):
        dt = 0.1
        assert abs(d.linear - prev[0]) <= R.max_linear_accel * dt + 1e-9
        assert abs(d.angular - prev[1]) <= R.max_angular_accel * dt + 1e-9
        assert R.min_linear - 1e-9 <= d.linear <= R.max_linear + 1e-9
        assert abs(d.angular) <= R.max_angular + 1e-9
        prev = (d.linear, d.angular)


def test_window_is_centred_on_the_last_command_and_clipped_to_the_limits():
    core = core_with_goal()
    core.command = (0.45, 1.4)
    v, w = core.window(0.1)
    assert v.max() == pytest.approx(R.max_linear)
    assert v.min() == pytest.approx(0.45 - R.max_linear_accel * 0.1)
    assert w.max() == pytest.approx(R.max_angular)
    assert w.min() == pytest.approx(1.4 - R.max_angular_accel * 0.1)


def test_heads_to_the_goal_in_free_space_and_stops_there():
    core = core_with_goal(goal=(4.0, 2.0, 0.0))
    poses = []
    last = None
    for pose, d in simulate(core, np.empty((0, 2)), (0.0, 0.0, 0.0), 200):
        poses.append(pose)
        last = d
        if d.nav_state == NavState.SUCCEEDED:
            break
    assert last.nav_state == NavState.SUCCEEDED, last.reason
    end = poses[-1]
    assert math.hypot(end[0] - 4.0, end[1] - 2.0) <= 0.3 + 0.06
    # it drove there rather than wandering: the path is not much longer than the straight line
    p = np.array(poses)[:, :2]
    assert np.hypot(*np.diff(p, axis=0).T).sum() < 1.3 * math.hypot(4.0, 2.0)
    assert last.linear == 0.0 and last.angular == 0.0


def test_first_command_from_rest_turns_toward_a_goal_on_the_left():
    core = core_with_goal(goal=(1.0, 3.0, 0.0))
    d = core.step(0.0, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.module == Module.DWA
    assert d.angular > 0.0


def test_picks_a_collision_free_velocity_in_front_of_a_wall():
    """Driving at full speed toward a wall 0.4 m ahead (edge 0.15 m): the chosen velocity must let the
    robot brake before the wall, and the robot never touches it."""
    core = core_with_goal(goal=(5.0, 0.0, 0.0))
    core.command = (R.max_linear, 0.0)
    wall = wall_points(0.4)
    d = core.step(0.0, (0.0, 0.0, 0.0), wall, CELL)
    win = core.last_window
    k = int(np.argmax(win.score))
    assert win.admissible[k]
    braking = d.linear ** 2 / (2 * R.max_linear_accel)
    assert braking <= 0.4 - R.radius      # it can stop before touching the wall
    # and some velocities of that window were rejected: the check is doing something
    assert not win.admissible.all()
    # in closed loop the robot never touches the wall (it cannot get past it: the goal is behind it)
    wall_map = np.column_stack((np.full(80, 1.2), np.linspace(-1.6, 1.6, 80)))
    core2 = core_with_goal(goal=(5.0, 0.0, 0.0))
    closest = min(np.hypot(wall_map[:, 0] - p[0], wall_map[:, 1] - p[1]).min() - R.radius
                  for p, _ in simulate(core2, wall_map, (0.0, 0.0, 0.0), 60))
    assert closest > 0.0


def test_turns_away_from_a_pole_straight_ahead():
    """A pole 1 m dead ahead on the way to the goal: DWA bends around it (dist term) and passes."""
    a = np.linspace(0, 2 * math.pi, 16, endpoint=False)
    pole = np.column_stack((1.5 + 0.1 * np.cos(a), 0.1 * np.sin(a)))
    core = core_with_goal(goal=(3.5, 0.0, 0.0))
    poses, last = [], None
    for pose, d in simulate(core, pole, (0.0, 0.0, 0.0), 150):
        poses.append(pose)
        last = d
        if d.nav_state == NavState.SUCCEEDED:
            break
    assert last.nav_state == NavState.SUCCEEDED, last.reason
    p = np.array(poses)[:, :2]
    clear = np.hypot(p[:, 0, None] - pole[None, :, 0], p[:, 1, None] - pole[None, :, 1]).min() - R.radius
    assert clear > 0.0


def test_asks_the_planner_when_the_plan_runs_into_an_obstacle():
    calls = []

    def replanner(pose, obstacles):
        calls.append((pose, obstacles))
        return np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 0.0], [4.0, 2.0, 0.0], [5.0, 0.0, 0.0]])

    core = DWACore(CFG, replanner)
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    core.set_plan(np.array([[0.0, 0.0, 0.0], [5.0, 0.0, 0.0]]), "g")
    d = core.step(0.0, (0.0, 0.0, 0.0), wall_points(1.0, -0.5, 0.5), CELL)
    assert len(calls) == 1
    pose, obstacles = calls[0]
    assert obstacles.shape[1] == 2 and len(obstacles) > 5          # the wall, sent in the map frame
    assert np.allclose(obstacles[:, 0], 1.0, atol=1e-6)
    assert d.reason.startswith("replanned")
    # not again within replan_period
    core.step(0.1, (0.0, 0.0, 0.0), wall_points(1.0, -0.5, 0.5), CELL)
    assert len(calls) == 1


def test_stale_plans_are_ignored_and_clear_goal_idles():
    core = core_with_goal()
    assert not core.set_plan(np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]), "other")
    core.clear_goal()
    d = core.step(0.0, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.module == Module.IDLE and d.nav_state == NavState.IDLE and d.linear == 0.0


def test_unknown_parameters_are_an_error_naming_them():
    with pytest.raises(ConfigError, match="headng_weight"):
        load_config(overrides=["dwa.headng_weight=1.0"])
