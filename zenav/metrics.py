"""Per-run metrics from a :class:`zenav.run.RunResult` and its scenario.

All come from the simulator's ground truth (``sim/truth`` rows: t, x, y, yaw, v, w, clearance, where
clearance is the distance from the robot's edge to the nearest static or moving obstacle):

- ``success``, ``collision`` (any contact; a run with a collision is never a success), ``timeout``;
- ``time`` (simulated s) and ``path_length`` (m) of the driven path;
- ``min_clearance`` (m, robot edge to obstacle);
- ``unsafe_fraction``: MRPB's safety metric, the share of travel time with clearance below
  ``safety_distance`` (0.1 m from the robot's edge by default);
- ``mean_abs_accel``: MRPB's velocity smoothness, mean |dv/dt| (m/s^2) of the true linear velocity
  over travel time;
- ``corridor_offset_mean`` / ``_max``: distance of the robot's centre from the centre line of the
  scenario's ``corridors`` while it is inside one (NaN when the scenario marks none or the robot never
  entered one);
- ``narrowed_offset_mean``: where something narrows a corridor (its free width across the corridor,
  measured through the robot's centre against the scenario's static obstacles, is ``NARROWED`` or more
  below the corridor's width), the mean distance of the robot's centre from the middle of that free
  width: the issue's "centre offset in the narrowed stretch" (7a's cabinet, dustbin, desk and chair),
  where ``corridor_offset_mean`` counts a robot that keeps to the middle of what is left as off centre;
- ``behavior_switches`` (changes of the active module);
- ``barn_score_k2`` / ``barn_score_k4`` when a T_opt is given (BARN worlds): success * T_opt /
  clip(T, k T_opt, 8 T_opt).

MRPB's own metrics, as its authors compute them (Wen et al., "MRPB 1.0: A Unified Benchmark for the
Evaluation of Mobile Robot Local Planning Approaches", ICRA 2021; their ``move_base_benchmark/doc/
metrics.cpp`` and ``obs_dist_calculator.cpp``), next to ours:

- ``mrpb_safety``: share of the travel time spent in stretches where the distance from the robot's
  *centre* to the nearest obstacle is below ``mrpb_safety_distance``; a stretch counts from its first to
  its last sample below it, and one still open when the run ends is not counted (as in their code). The
  centre distance is our edge clearance + the robot's radius (exact for a circular robot; for a polygon
  footprint we add the inscribed radius, so it is a lower bound);
- ``mrpb_motion_efficiency``: travel time, s (the same as ``time``);
- ``mrpb_velocity_smoothness``: the mean over consecutive samples of |v_{i+1} - v_i| / (t_{i+1} - t_i)
  (a per-sample mean; ours is time-weighted, the same when the samples are evenly spaced);
- their fourth, computational efficiency (mean planning time per control cycle), needs the controller's
  own timing, which the ground truth does not carry: bench/bench_cores.py measures it instead.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from .benchmarks import barn_score
from navlib.scenario import Scenario

SAFETY_DISTANCE = 0.10   # m from the robot's edge (MRPB's safety distance is a parameter; 0.1 m is ours)
# MRPB measures from the robot's centre: our 0.1 m from the edge of its 0.25 m robot (ours).
MRPB_SAFETY_DISTANCE = 0.35


@dataclass
class RunMetrics:
    scenario: str
    controller: str
    seed: int
    success: bool
    collision: bool
    timeout: bool
    reason: str
    time: float
    path_length: float
    min_clearance: float
    unsafe_fraction: float
    mean_abs_accel: float
    corridor_offset_mean: float
    corridor_offset_max: float
    behavior_switches: int
    collisions: int
    lockstep_timeouts: int
    wall_time: float
    speedup: float
    t_opt: float = math.nan
    barn_score_k2: float = math.nan
    barn_score_k4: float = math.nan
    mrpb_safety: float = math.nan
    mrpb_motion_efficiency: float = math.nan
    mrpb_velocity_smoothness: float = math.nan
    pose_source: str = ""                  # localizer | truth | ...
    loc_error_median: float = math.nan     # m, the localizer's pose against the truth (with --pose localizer)
    loc_error_p99: float = math.nan        # m
    narrowed_offset_mean: float = math.nan   # m, from the middle of the free width where a corridor narrows
    command: str = ""                      # the ``zenav up`` command that re-runs it (zenav.bench.rerun_command)

    def row(self) -> dict:
        return asdict(self)


def unsafe_fraction(t: np.ndarray, clearance: np.ndarray, safety_distance: float = SAFETY_DISTANCE) -> float:
    """Share of the time (each row weighted by the time to the next) with clearance below the distance."""
    if len(t) < 2:
        return 0.0
    dt = np.diff(t)
    total = float(dt.sum())
    if total <= 0:
        return 0.0
    return float(dt[clearance[:-1] < safety_distance].sum() / total)


def mean_abs_accel(t: np.ndarray, v: np.ndarray) -> float:
    """Mean |dv/dt| over the run, time-weighted: total variation of v divided by the duration."""
    if len(t) < 2:
        return 0.0
    duration = float(t[-1] - t[0])
    if duration <= 0:
        return 0.0
    return float(np.abs(np.diff(v)).sum() / duration)


def mrpb_safety(t: np.ndarray, centre_distance: np.ndarray, safety_distance: float = MRPB_SAFETY_DISTANCE) -> float:
    """MRPB's safety: the summed length of the stretches below the safety distance (first to last sample
    of each, closed by a sample at or above it) over the whole travel time."""
    if len(t) < 2 or t[-1] <= t[0]:
        return 0.0
    total, start, end = 0.0, None, None
    for ti, d in zip(t, centre_distance):
        if d < safety_distance:
            if start is None:
                start = ti
            else:
                end = ti
        else:
            if start is not None and end is not None:
                total += end - start
            start = end = None
    return float(total / (t[-1] - t[0]))


def mrpb_velocity_smoothness(t: np.ndarray, v: np.ndarray) -> float:
    """MRPB's velocity smoothness: mean of |dv| / dt over consecutive samples (m/s^2)."""
    dt = np.diff(t)
    keep = dt > 0
    if not keep.any():
        return 0.0
    return float(np.mean(np.abs(np.diff(v))[keep] / dt[keep]))


def _in_corridor(xy: np.ndarray, corridor) -> tuple[np.ndarray, np.ndarray, np.ndarray] | None:
    """(which positions are inside the corridor, their distance from its centre line, its unit direction):
    inside when the projection falls on the segment and within half the width of it. None for a corridor
    of no length."""
    a, b = np.asarray(corridor.start, float), np.asarray(corridor.end, float)
    ab = b - a
    length = float(np.hypot(*ab))
    if length <= 0:
        return None
    u = ab / length
    rel = xy - a
    along = rel @ u
    across = np.abs(rel[:, 0] * u[1] - rel[:, 1] * u[0])
    return (along >= 0) & (along <= length) & (across <= corridor.width / 2), across, u


def corridor_offsets(xy: np.ndarray, scenario: Scenario) -> np.ndarray:
    """Distance of each position inside one of the scenario's corridors from that corridor's centre line
    (positions in no corridor are left out)."""
    out = []
    for c in scenario.corridors:
        inside = _in_corridor(xy, c)
        if inside is not None:
            out.append(inside[1][inside[0]])
    return np.concatenate(out) if out else np.empty(0)


NARROWED = 0.05    # m of the corridor's width an obstacle must take before a stretch counts as narrowed


def narrowed_offsets(xy: np.ndarray, scenario: Scenario) -> tuple[np.ndarray, np.ndarray]:
    """For each position inside a corridor where the free width across it (two rays through the position,
    square to the corridor, against the static boxes, walls, polygons and cylinders) is at least
    ``NARROWED`` below the corridor's width: (its row in ``xy``, its distance from the middle of that free
    width)."""
    from navlib.raycast import box_edges, raycast
    segments = [box_edges(scenario.boxes())]
    segments += [np.column_stack((p, np.roll(p, -1, axis=0))) for p in scenario.polygons()]
    segments = np.vstack(segments) if segments else np.empty((0, 4))
    circles = scenario.circles()
    rows, out = [], []
    for c in scenario.corridors:
        inside = _in_corridor(xy, c)
        if inside is None:
            continue
        heading = math.atan2(inside[2][1], inside[2][0])
        for k in np.flatnonzero(inside[0]):
            left, right = raycast((xy[k, 0], xy[k, 1], heading), np.array([math.pi / 2, -math.pi / 2]), segments,
                                  circles, 2.0 * c.width)
            if math.isfinite(left) and math.isfinite(right) and left + right <= c.width - NARROWED:
                rows.append(k)
                out.append(abs(left - right) / 2.0)
    return np.asarray(rows, dtype=np.int64), np.asarray(out, dtype=np.float64)


def run_metrics(result, scenario: Scenario, *, controller: str = "kang2008", t_opt: float | None = None,
                safety_distance: float = SAFETY_DISTANCE, robot_radius: float = 0.25,
                mrpb_safety_distance: float = MRPB_SAFETY_DISTANCE) -> RunMetrics:
    """The metrics of one run (``result`` is a RunResult; an empty trajectory gives NaN figures).
    ``robot_radius`` turns edge clearance into MRPB's centre distance."""
    traj = np.asarray(result.trajectory, dtype=np.float64).reshape(-1, 7)
    collision = result.collisions > 0 or bool(result.collision_points)
    success = bool(result.success) and not collision
    if len(traj):
        t, xy, v, clear = traj[:, 0], traj[:, 1:3], traj[:, 4], traj[:, 6]
        unsafe = unsafe_fraction(t, clear, safety_distance)
        accel = mean_abs_accel(t, v)
        offs = corridor_offsets(xy, scenario)
        off_mean = float(offs.mean()) if len(offs) else math.nan
        off_max = float(offs.max()) if len(offs) else math.nan
        min_clear = float(clear.min())
        m_safety = mrpb_safety(t, clear + robot_radius, mrpb_safety_distance)
        m_smooth = mrpb_velocity_smoothness(t, v)
    else:
        unsafe = accel = off_mean = off_max = min_clear = m_safety = m_smooth = math.nan
    m = RunMetrics(
        scenario=scenario.name, controller=controller, seed=scenario.seed, success=success,
        collision=collision, timeout=bool(result.timeout) and not success, reason=result.reason,
        time=float(result.time), path_length=float(result.path_length), min_clearance=min_clear,
        unsafe_fraction=unsafe, mean_abs_accel=accel, corridor_offset_mean=off_mean, corridor_offset_max=off_max,
        behavior_switches=int(result.behavior_switches), collisions=int(result.collisions),
        lockstep_timeouts=int(result.lockstep_timeouts), wall_time=float(result.wall_time),
        speedup=float(result.time / result.wall_time) if result.wall_time > 0 else 0.0,
        mrpb_safety=m_safety, mrpb_motion_efficiency=float(result.time) if len(traj) else math.nan,
        mrpb_velocity_smoothness=m_smooth)
    if len(traj) and scenario.corridors:
        narrowed = narrowed_offsets(xy, scenario)[1]
        m.narrowed_offset_mean = float(narrowed.mean()) if len(narrowed) else math.nan
    m.pose_source = getattr(result, "pose_source", "")
    loc = getattr(result, "localization", None) or {}
    m.loc_error_median, m.loc_error_p99 = loc.get("median", math.nan), loc.get("p99", math.nan)
    if t_opt is not None:
        m.t_opt = float(t_opt)
        m.barn_score_k2 = barn_score(success, m.time, t_opt, 2.0)
        m.barn_score_k4 = barn_score(success, m.time, t_opt, 4.0)
    return m
