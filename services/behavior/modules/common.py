"""Geometry and the velocity law shared by the five modules (pure numpy).

Angles: the base frame is x forward, y left, counter-clockwise positive, so a bearing ``theta_base`` is 0
straight ahead. The paper measures directions in its laser's 0..180 deg frame, where 90 deg is straight
ahead: ``theta_paper = theta_base + 90 deg``. Differences of directions (all the paper's cost terms) are
the same in both frames except the ``|theta_i - 90|`` term, which is ``|theta_base_i|`` here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from navlib.footprint import ROLLOUT_STEP, collision_time, grown, points_inside, rollout
from services.runtime.config import BehaviorConfig, RobotConfig

from . import kernels

EPS = 1e-6
warm_up = kernels.warm_up          # compile (or load) the kernels once per process, never in a cycle


def wrap(a: float) -> float:
    """Angle in (-pi, pi]."""
    return math.atan2(math.sin(a), math.cos(a))


def polyline_distance(points: np.ndarray, path: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Distance from each point (N x 2) to the polyline ``path`` (M x 2, M >= 1) and the index of the
    nearest segment (segment k joins path[k] and path[k+1])."""
    if len(points) == 0:
        return np.empty(0), np.empty(0, np.int64)
    if len(path) == 1:
        return np.hypot(points[:, 0] - path[0, 0], points[:, 1] - path[0, 1]), np.zeros(len(points), np.int64)
    a = path[:-1]
    ab = path[1:] - a
    len2 = np.maximum((ab * ab).sum(axis=1), EPS * EPS)
    ax = points[:, 0, None] - a[None, :, 0]
    ay = points[:, 1, None] - a[None, :, 1]
    t = np.clip((ax * ab[None, :, 0] + ay * ab[None, :, 1]) / len2[None, :], 0.0, 1.0)
    ex = ax - t * ab[None, :, 0]
    ey = ay - t * ab[None, :, 1]
    d2 = ex * ex + ey * ey
    seg = d2.argmin(axis=1)
    return np.sqrt(d2[np.arange(len(points)), seg]), seg


PURSUIT_BISECTIONS = 8      # halvings of the segment where the chord first cuts in (ours: < 1 cm on 2 m)


def pursuit_point(path: np.ndarray, points: np.ndarray, clearance: float) -> np.ndarray:
    """The farthest point along ``path`` (M x 2, base frame, ``path[0]`` the robot) the robot may steer
    straight at without cutting a corner toward a point (ours): the chord from the robot to it keeps
    every point at least as far as the path up to there does, or ``clearance`` if that is less. Vertex
    by vertex while the chord to it does; on the segment where it first does not, the farthest point
    that does, found by halving (``PURSUIT_BISECTIONS``). Steering at a vertex past a bend cuts the
    bend, and a path's bends go round the points it keeps clear (Fig. 7c: a path 6.4 cm from a box, the
    chord to the vertex the robot steered at 3.0 cm). ``points``: finite N x 2, base frame, C-contiguous
    float64 (:func:`finite_points`). Compiled: ``kernels.pursuit_point``."""
    if len(path) < 2:
        return np.array(path[-1], dtype=np.float64)
    return np.array(kernels.pursuit_point(points, np.ascontiguousarray(path, dtype=np.float64), float(clearance),
                                          PURSUIT_BISECTIONS))


def finite_points(points: np.ndarray) -> np.ndarray:
    """The finite rows of an N x 2 array as a new C-contiguous float64 array (what the kernels take)."""
    pts = np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2)
    return kernels.finite_rows(pts if pts.flags.writeable else pts.copy())


def front_distance(points: np.ndarray, width: float, radius: float, horizon: float = math.inf) -> float:
    """The paper's "front distance": how far the robot can drive straight ahead before its edge touches
    a point of the strip ``width`` wide ahead of it (exact for a circle of diameter ``width``; a point
    inside the footprint gives 0; a strip wider than the robot never counts the body). ``horizon`` (a
    cap) when nothing is there. ``points``: finite N x 2 (:func:`finite_points`)."""
    half = width / 2.0
    return float(kernels.front_distance(points, half, max(0.0, radius - half), float(horizon)))



def nearest_clearance(points: np.ndarray, radius: float) -> float:
    """Edge clearance (m) of a circle of ``radius`` to the nearest point ahead of its centre (x > 0).
    ``points``: finite N x 2 (:func:`finite_points`). Compiled: ``kernels.nearest_ahead``."""
    return float(kernels.nearest_ahead(np.ascontiguousarray(points, dtype=np.float64).reshape(-1, 2))) - radius


@dataclass(frozen=True)
class Command:
    linear: float
    angular: float


STOP = Command(0.0, 0.0)


def drive_to(target: tuple[float, float] | np.ndarray, front: float, clearance: float, cfg: BehaviorConfig,
             robot: RobotConfig, in_place: bool = True) -> Command:
    """The paper's motion law: v from the front distance (zero at ``stop_distance``, full beyond
    ``slow_distance``, linear between: the time to collision straight ahead stays about
    ``slow_distance / max_linear``), w toward the (sub)goal. Large heading errors turn on the spot;
    v also falls with cos(heading error) so the robot does not sweep wide arcs, and with the edge
    ``clearance`` to the nearest point ahead (ours): from ``max_linear`` at ``clearance_full`` to
    ``clearance_speed`` at ``clearance_stop``, so a fast robot slows where it is tight (a robot no faster
    than ``clearance_speed`` is not slowed). ``in_place=False`` never turns on the spot (no room for a
    footprint's corners): the arc's v still falls with cos(heading error), to 0 beyond 90 deg.
    Whatever the law gives, v never exceeds ``braking_speed``: a base that brakes at
    ``robot.max_linear_accel`` stops before the front distance's ``stop_distance``."""
    err = math.atan2(float(target[1]), float(target[0]))
    w = max(-robot.max_angular, min(robot.max_angular, cfg.heading_gain * err))
    if in_place and abs(err) > cfg.turn_in_place:
        return Command(0.0, w)
    scale = (front - cfg.stop_distance) / (cfg.slow_distance - cfg.stop_distance)
    tight = (clearance - cfg.clearance_stop) / (cfg.clearance_full - cfg.clearance_stop)
    floor = min(1.0, cfg.clearance_speed / robot.max_linear)
    tight = floor + (1.0 - floor) * max(0.0, min(1.0, tight))
    v = robot.max_linear * max(0.0, min(1.0, scale)) * max(0.0, math.cos(err)) * tight
    v = min(v, braking_speed(front - cfg.stop_distance, cfg.reaction_time, robot.max_linear_accel))
    return Command(max(robot.min_linear, min(robot.max_linear, v)), w)


ARC_ITERATIONS = 4      # re-checks of the arc as v falls and it tightens (ours: it settles within 2-3)
ARC_TURNS = (1.0, 0.5, 0.25, 0.0)   # fractions of the law's w tried, widest turn first (ours)


def arc_front(points: np.ndarray, linear: float, angular: float, horizon: float, cfg: BehaviorConfig,
              robot: RobotConfig, poly: np.ndarray | None = None,
              start: tuple[float, float] | None = None) -> float:
    """How far (m, up to ``horizon``) the footprint polygon (:func:`check_polygon`: grown by ``min_margin``)
    drives along the arc of (linear > 0, angular) before it would touch a point: the last clear pose of the
    shared rollout (``navlib.footprint.rollout``, a pose every 0.05 s), so never more than is clear.
    A box's corners swing outside the straight strip on an arc: this is what they sweep. ``poly``: that
    polygon when the caller has it already (:func:`steer` checks several arcs on the same points).

    ``start``: the base's measured (v, w). The rollout then goes from it to the command at
    ``robot.max_linear_accel`` / ``max_angular_accel``, drives ``horizon`` and brakes to a stop: a
    command is clear only if the base can still stop after it (a Pioneer at 1 m/s braking at 0.3 m/s^2
    needs 1.7 m). Blocked, the free length is the contact's distance less that braking distance."""
    stop = 0.0 if start is None else braking_distance(max(abs(start[0]), linear), robot.max_linear_accel)
    near = within(points, horizon + stop + robot.radius + cfg.min_margin)
    if len(near) == 0:
        return horizon
    poly = check_polygon(near, cfg, robot) if poly is None else poly
    if start is None:
        t_c = collision_time(poly, near, linear, angular, horizon / linear, 1)
        return horizon if t_c is None else min(horizon, max(0.0, (t_c - ROLLOUT_STEP) * linear))
    # the rollout ends once the base has stopped after the horizon; MAX_ROLLOUT only bounds a slow creep
    t_c, clear = rollout(poly, near, linear, angular, MAX_ROLLOUT, 1, start,
                         (robot.max_linear_accel, robot.max_angular_accel), horizon)
    return horizon if t_c is None else max(0.0, min(horizon - 2.0 * EPS, clear - stop))


MAX_ROLLOUT = 10.0      # s; the longest rollout of a measured start (ours: a Pioneer stops from 1.2 m/s in 4 s)


def braking_distance(speed: float, decel: float) -> float:
    """m a base at ``speed`` covers braking at ``decel`` to a stop."""
    return speed * speed / (2.0 * decel) if decel > 0.0 else math.inf


def steer(target: tuple[float, float] | np.ndarray, front: float, clearance: float, points: np.ndarray,
          cfg: BehaviorConfig, robot: RobotConfig, in_place: bool = True,
          start: tuple[float, float] | None = None) -> Command:
    """:func:`drive_to` for a footprint polygon, whose corners swing outside the straight strip on an arc
    (ours: issue 11, items 3 and 5). The law's arc is rolled out up to ``min(front, slow_distance)``;
    if a corner would touch a point on it, the robot turns less (``ARC_TURNS`` of w, the widest clear
    one: a box beside a wall drives on until its rear corner has room to swing); if every such arc is
    blocked, v comes from the longest one's free length, checked again as the arc tightens (up to
    ``ARC_ITERATIONS`` times; unsettled, the robot only turns, through ``safe_turn``, or stops if it may
    not turn on the spot). A circle sweeps on an arc what its strip covers, near enough: it keeps
    :func:`drive_to` (and every circle run of the suites). ``points``: finite N x 2, base frame.
    ``start``: the base's measured (v, w) (odometry), when known: each arc is then rolled out from it to
    the command at the robot's acceleration limits (:func:`arc_front`), not as if the base obeyed at once."""
    command = drive_to(target, front, clearance, cfg, robot, in_place)
    if not robot.footprint or command.linear <= 0.0 or command.angular == 0.0:
        return command
    horizon = min(front, cfg.slow_distance)
    # every arc below stays within horizon, and the braking after it (a measured start)
    reach = horizon + (0.0 if start is None else
                       braking_distance(max(abs(start[0]), command.linear), robot.max_linear_accel))
    near = within(points, reach + robot.radius + cfg.min_margin)
    poly = check_polygon(near, cfg, robot)
    longest, w = -1.0, command.angular
    for fraction in ARC_TURNS:
        arc = arc_front(near, command.linear, command.angular * fraction, horizon, cfg, robot, poly, start)
        if arc >= horizon - EPS:
            return Command(command.linear, command.angular * fraction)
        if arc > longest + EPS:
            longest, w = arc, command.angular * fraction
    used = longest
    for _ in range(ARC_ITERATIONS):
        v = drive_to(target, used, clearance, cfg, robot, in_place).linear
        if v <= 0.0:
            break
        arc = arc_front(near, v, w, used, cfg, robot, poly, start)
        if arc >= used - EPS:
            return Command(v, w)
        used = arc
    return Command(0.0, command.angular) if in_place else STOP


ESCAPE_STEP = math.radians(5.0)      # the escape turn's search step (ours)


def escape_turn(points: np.ndarray, target: tuple[float, float] | np.ndarray, cfg: BehaviorConfig,
                robot: RobotConfig) -> float | None:
    """Stopped with its front distance at ``stop_distance`` while the target is ahead (a point at the
    robot's side, ahead of its axle: driving straight would press into it, and v is 0 for ever), the
    least turn on the spot (rad, + left), in steps of 5 deg up to ``turn_in_place``, after which the
    front distance is at least ``escape_front`` and the target is still within 90 deg; the target's side
    first at equal angles. None if no such turn exists, or if the target is beyond ``turn_in_place`` (the
    law turns toward it on the spot anyway). ``points``: finite N x 2, base frame."""
    bearing = math.atan2(float(target[1]), float(target[0]))
    if abs(bearing) > cfg.turn_in_place:
        return None
    width, radius = strip_width(cfg, robot), robot.radius
    first = 1.0 if bearing >= 0.0 else -1.0
    for k in range(1, int(cfg.turn_in_place / ESCAPE_STEP) + 1):
        for turn in (first * k * ESCAPE_STEP, -first * k * ESCAPE_STEP):
            if abs(wrap(bearing - turn)) >= math.pi / 2:
                continue
            c, s = math.cos(turn), math.sin(turn)
            # The points in the frame of the robot turned by ``turn``.
            turned = np.ascontiguousarray(points @ np.array([[c, -s], [s, c]]))
            if front_distance(turned, width, radius, cfg.escape_front) >= cfg.escape_front:
                return turn
    return None


def braking_speed(distance: float, reaction: float, decel: float) -> float:
    """The highest speed from which a base that reacts after ``reaction`` seconds and then brakes at
    ``decel`` stops within ``distance``: the root of ``v reaction + v^2 / (2 decel) = distance``."""
    if distance <= 0.0:
        return 0.0
    if decel <= 0.0:
        return math.inf
    return decel * (math.sqrt(reaction * reaction + 2.0 * distance / decel) - reaction)


def strip_width(cfg: BehaviorConfig, robot: RobotConfig) -> float:
    """Width of the strip ahead whose nearest point is the front distance: ``front_width``, or the
    footprint polygon's width (its extent across the base y axis) when one is given."""
    if not robot.footprint:
        return cfg.front_width
    ys = [y for _, y in robot.footprint]
    return max(ys) - min(ys)


def clearances(cfg: BehaviorConfig, robot: RobotConfig) -> tuple[float, float]:
    """(preferred, minimum) distance from the robot's centre to any point along a path: the robot's
    ``lateral_radius`` (half the width it sweeps along a line, its heading within ``passage_heading`` of
    it; the radius of a circle) plus ``safety_margin`` / ``min_margin``. A polygon robot is thus held to
    its width, not to its circumscribed circle (issue 11, item 5: a Jackal passes 0.59 m, not 0.71 m)."""
    return robot.lateral_radius + cfg.safety_margin, robot.lateral_radius + cfg.min_margin


def check_polygon(points: np.ndarray, cfg: BehaviorConfig, robot: RobotConfig) -> np.ndarray:
    """The polygon the turn, arc and rear checks roll out: the footprint grown by ``min_margin``, or the
    bare footprint where a point is already inside the grown one. The margin is kept where it can be;
    once a point is within it (the robot drifted there under the laser's lag), rolling the grown polygon
    out would find it touching at once in every direction and the robot could never move off it (BARN
    test world 258: it stood 36 s with a point 0.5 cm inside its margin). A circle is its 16-gon."""
    fp = np.asarray(robot.footprint_polygon(), dtype=np.float64)
    poly = grown(fp, cfg.min_margin)
    near = within(points, robot.radius + cfg.min_margin)
    return fp if len(near) and points_inside(poly, near).any() else poly


def within(points: np.ndarray, reach: float) -> np.ndarray:
    """The points (N x 2, base frame) no farther than ``reach`` from the robot's centre."""
    return points[(points[:, 0] * points[:, 0] + points[:, 1] * points[:, 1]) <= reach * reach]


def turn_clear(poly: np.ndarray, points: np.ndarray, w: float, horizon: float, robot: RobotConfig,
               start: tuple[float, float] | None) -> bool:
    """Whether ``poly`` stays clear of ``points`` for ``horizon`` s turning at ``w`` with v going to 0: from
    ``start`` (measured v, w) at the robot's acceleration limits, or on the spot (None). The rollout of the
    turn check and of the brake-and-turn."""
    return collision_time(poly, points, 0.0, w, horizon, 1, start,
                          (robot.max_linear_accel, robot.max_angular_accel)) is None


TURN_FRACTIONS = (1.0, 0.5, 0.25)   # of a rate a turn tries: on the spot fastest first, evading least first (ours)


def safe_turn(points: np.ndarray, w: float, cfg: BehaviorConfig, robot: RobotConfig,
              start: tuple[float, float] | None = None) -> float:
    """The angular speed to turn on the spot with: ``w`` if the footprint (:func:`check_polygon`: grown by
    ``min_margin``) stays clear of every point turning that way for ``turn_check`` seconds plus the time
    the base takes to stop that turn (|w| / ``robot.max_angular_accel``: the Pioneer needs 3 s to stop a
    5.24 rad/s spin, and a check that ended before would leave it turning into what it found), else
    ``-w`` if that is clear; a base that cannot stop ``w`` within ``turn_check`` then tries 1/2 and 1/4
    of it (``TURN_FRACTIONS``, each way), whose stops it may afford; 0 when none is clear. A
    circle, or a robot standing with nothing inside its turning circle, turns as asked. ``start``: the
    base's measured (v, w); a base still moving is rolled out from it at its acceleration limits (and for
    its time to stop rolling too): what it sweeps is an arc, not the spot. The rollout turns at the
    candidate all along, which sweeps at least what turning and then stopping does."""
    moving = start is not None and (abs(start[0]) > EPS or abs(start[1]) > EPS)
    if w == 0.0 or not robot.footprint or (not moving and room_to_turn(points, cfg, robot)):
        return w
    poly = check_polygon(points, cfg, robot)
    roll_stop = abs(start[0]) / robot.max_linear_accel if moving else 0.0     # s to stop rolling
    fractions = TURN_FRACTIONS if abs(w) / robot.max_angular_accel > cfg.turn_check else TURN_FRACTIONS[:1]
    for fraction in fractions:
        for cand in (w * fraction, -w * fraction):
            horizon = cfg.turn_check + abs(cand) / robot.max_angular_accel + roll_stop
            if turn_clear(poly, points, cand, horizon, robot, start if moving else None):
                return cand
    return 0.0


def evade(points: np.ndarray, command: Command, cfg: BehaviorConfig, robot: RobotConfig,
          start: tuple[float, float] | None) -> Command | None:
    """A footprint base still rolling forward at ``start`` (measured v, w) that would touch a point even
    braking at once with ``command``'s turn (the Pioneer brakes at 0.3 m/s^2: 0.42 m from 0.5 m/s, so a
    turn taken at speed can leave it facing a point it cannot stop short of): brake and turn, at the
    least rate of ``TURN_FRACTIONS`` x ``robot.max_angular`` either way (the command's side first) whose
    rollout from ``start`` to a stop stays clear of the footprint grown by ``min_margin``
    (:func:`check_polygon`). None when braking with the command's turn is clear, or when no turn is
    (the command stands), for a circle, and for a base standing or backing up. ``points``: base frame."""
    if not robot.footprint or start is None or start[0] <= EPS:
        return None
    near = within(points, braking_distance(start[0], robot.max_linear_accel) + robot.radius + cfg.min_margin)
    if len(near) == 0:
        return None
    poly = check_polygon(near, cfg, robot)
    horizon = start[0] / robot.max_linear_accel + ROLLOUT_STEP      # until the base has stopped
    if turn_clear(poly, near, command.angular, horizon, robot, start):
        return None
    first = 1.0 if (command.angular or start[1]) >= 0.0 else -1.0
    for fraction in reversed(TURN_FRACTIONS):
        for w in (first * fraction * robot.max_angular, -first * fraction * robot.max_angular):
            if turn_clear(poly, near, w, horizon, robot, start):
                return Command(0.0, w)
    return None


BACKOFF_CHECK_SPEED = 0.5     # m/s of the rear rollout: poses every 2.5 cm (ROLLOUT_STEP at this speed)


def backoff_room(points: np.ndarray, distance: float, cfg: BehaviorConfig, robot: RobotConfig) -> float:
    """How far (m, up to ``distance``) the footprint (:func:`check_polygon`: grown by ``min_margin``) can
    back straight up before it would touch a point (the local map's, base frame): the last clear pose of a rollout every 2.5 cm,
    so never more than is clear. A circle backs up as its 16-gon."""
    if distance <= 0.0:
        return 0.0
    t_c = collision_time(check_polygon(points, cfg, robot), points, -BACKOFF_CHECK_SPEED, 0.0,
                         distance / BACKOFF_CHECK_SPEED, 1)
    if t_c is None:
        return distance
    return max(0.0, (t_c - ROLLOUT_STEP) * BACKOFF_CHECK_SPEED)


def room_to_turn(points: np.ndarray, cfg: BehaviorConfig, robot: RobotConfig) -> bool:
    """Whether the robot can turn on the spot: no point closer than its circumscribed radius +
    ``min_margin`` (a polygon's corners sweep that circle). A circle always can: turning sweeps nothing
    it does not already cover."""
    if not robot.footprint or len(points) == 0:
        return True
    return float(np.hypot(points[:, 0], points[:, 1]).min()) >= robot.radius + cfg.min_margin


def cluster_distance(cfg: BehaviorConfig, robot: RobotConfig) -> float:
    """Points closer than this share an FSTM cluster: ``cluster_distance``, or twice the minimum
    clearance when that is larger (a robot wider than the configured figure), so no gap too narrow for
    the robot is offered."""
    return max(cfg.cluster_distance, 2.0 * clearances(cfg, robot)[1])
