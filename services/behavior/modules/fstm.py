"""FSTM, the Free Space Tracking Module (Fig. 4, Eqs. 1-3): a local planner through gaps between clusters.

Our reading, step by step (all in the base frame: x forward, y left; ``theta_paper = theta_base + 90
deg``, so the paper's ``|theta_i - 90|`` is ``|theta_base_i|`` here):

1. **Distance histogram** (Fig. 3): the local-map points within ``gap_range`` are binned by bearing
   (``histogram_bins`` bins over 360 deg, the whole local map, not only the laser's view) and the
   nearest point of each bin is kept.
2. **Clustering by distance** (Fig. 4c): walking the bins counter-clockwise, consecutive points closer
   than ``cluster_distance`` belong to one cluster. A new cluster starts where they are farther apart,
   or where the free bearings between them span half a turn or more (open space around the robot).
   ``cluster_distance`` is the robot's diameter plus twice ``min_margin`` (for a footprint robot, twice
   its minimum clearance if that is more: ``common.cluster_distance``): the robot could not pass between
   points closer than that, so no gap narrower than the robot can appear.
3. **Gaps** (Fig. 4d): between the end ``p`` of cluster i and the start ``q`` of cluster i+1 lies gap i.
   Its robot-centred position G_i = (x_i, y_i, theta_i) (Eq. 1) is the middle of ``p``-``q``. A gap wider
   than ``wide_gap`` (or spanning half a turn) is an open region rather than a passage: it offers its
   two sides (a preferred clearance inside ``p`` and inside ``q``) and, if the goal direction lies within
   it, the goal direction. Only gaps in front (``|theta_i| <= 90 deg``, the paper's 0..180) are candidates;
   a side that falls just behind the lateral axis while its edge is in front is offered on the axis,
   abeam the edge (ours: a U-trap spanning the robot's front, Fig. 7b, leaves no other way out), except
   while the robot waits (WM): there the edge is often where the points out of the laser's view
   faded from the local map, not an obstacle's end.
4. **Cost and choice** (Eqs. 2, 3): ``f = k1 |theta_g - theta_i| + k2 |theta_i| + k3 |theta_i - theta_prev|``
   in radians (all three terms share the unit, so the argmin is the paper's); ``theta_g`` is the bearing
   of the global path point ``front_trigger`` ahead and ``theta_prev`` the direction chosen last cycle
   (straight ahead on the first). Candidates are tried cheapest first.
5. **Path adjustment** (Fig. 4e, f): start with the straight line robot -> G_i. While some point is
   closer to the path than the preferred clearance (radius + ``safety_margin``), take the worst one,
   P_col; find P_count, the nearest point across the path on the perpendicular through P_col (within
   two preferred clearances; if there is none, a virtual one at that distance); bend the path through
   the middle of P_col and P_count. Where P_count is so close that the middle keeps less than the
   preferred clearance, that pair is accepted at the minimum clearance (radius + ``min_margin``): it is
   a narrow passage, and its centre is the best there is. Below the minimum the candidate is rejected,
   as it is after ``adjust_iterations`` bends, unless last cycle's path ended at this candidate's position
   and, from where the robot is now, still clears every point (ours: the bends of a slalom between poles
   run out in one cycle and not the next, and FSTM swapped sides each cycle; docs/behavior.md, "Keeping
   the path"). The first candidate whose path clears every point wins.
6. **Following the path** ("the robot traces" it): the robot steers at the farthest point along the path
   whose chord from the robot keeps every point as far as the path up to there does, or the preferred
   clearance if that is less (ours, ``common.pursuit_point``): the bends go round the points the path
   keeps clear, and steering at a vertex past a bend cuts it toward them (Fig. 7c: a path 6.4 cm from
   a box, the chord to the vertex then steered at, the first 0.25 m or more away, 3.0 cm).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from navlib.geometry import from_frame
from services.runtime.config import BehaviorConfig, RobotConfig

from . import kernels
from .common import clearances, cluster_distance, pursuit_point

_TWO_PI = 2.0 * math.pi
SLACK = kernels.SLACK  # m of clearance shortfall taken as rounding, not as a collision (the kernels' own)


@dataclass
class Histogram:
    x: np.ndarray           # nearest point of each occupied bin, CCW from -pi: x (M)
    y: np.ndarray           # and y (M)
    bearing: np.ndarray     # their bearings (M)
    rng: np.ndarray         # their distances (M)
    bins: np.ndarray        # their bin indices, increasing (M)


@dataclass
class FstmResult:
    gaps: np.ndarray                    # front candidates (x, y, theta), base frame, K x 3
    costs: np.ndarray                   # Eq. 2 for each candidate (K)
    clusters: int                       # clusters found in the histogram
    chosen: int = -1                    # index into gaps of the selected candidate, -1 if none is feasible
    path: np.ndarray | None = None      # adjusted path robot -> G (base frame), starts at (0, 0)
    subgoal: np.ndarray | None = None   # the point of ``path`` the robot steers at (step 6)
    theta: float | None = None          # theta_t of Eq. 3 (base frame), kept as next cycle's theta_prev
    bends: int = 0                      # P_col/P_count bends the chosen path needed
    rejected: list[str] = field(default_factory=list)   # why the cheaper candidates failed

    @property
    def feasible(self) -> bool:
        return self.chosen >= 0

    @property
    def aside(self) -> bool:
        """The chosen candidate is an open region's side put on the lateral axis (step 3; ``kernels._side``
        writes it at x = 0 exactly, which no other candidate in front has)."""
        return self.feasible and float(self.gaps[self.chosen, 0]) == 0.0


def distance_histogram(pset: PointSet, cfg: BehaviorConfig, point_radius: float) -> Histogram:
    """Nearest point per bearing bin among the points within ``gap_range``. Each point covers the bins of
    a disk of ``point_radius`` (the local map's cell size, from the LocalGrid message) around it, so the
    surface facing the robot hides what lies behind it even where its points are sparser than the bins
    (else a far face would show through and split one obstacle). Compiled: ``kernels.nearest_per_bin``."""
    occupied, keep, bearing = kernels.nearest_per_bin(pset.x, pset.y, pset.r, float(cfg.gap_range),
                                                      float(point_radius), int(cfg.histogram_bins))
    return Histogram(x=pset.x[keep], y=pset.y[keep], bearing=bearing, rng=pset.r[keep], bins=occupied)


def find_gaps(hist: Histogram, theta_goal: float, cfg: BehaviorConfig, robot: RobotConfig, on_axis: bool = True
              ) -> tuple[np.ndarray, int]:
    """Candidate gap positions (x, y, theta) in front of the robot, and the number of clusters;
    ``on_axis``: offer an open region's side that lies just behind the lateral axis on it (step 3)."""
    if len(hist.x) == 0:
        return np.empty((0, 3)), 0
    preferred, _ = clearances(cfg, robot)
    gaps, breaks = kernels.gap_positions(
        hist.x, hist.y, hist.bearing, hist.rng, hist.bins, int(cfg.histogram_bins), float(theta_goal),
        float(cluster_distance(cfg, robot)), float(cfg.wide_gap), float(preferred + cfg.min_margin), bool(on_axis))
    return gaps, max(1, breaks)


def gap_costs(theta: np.ndarray, theta_goal: float, theta_prev: float | None, cfg: BehaviorConfig) -> np.ndarray:
    """Eq. 2 in the base frame (radians): k1|theta_g - theta_i| + k2|theta_i - 0| + k3|theta_i - theta_prev|."""
    prev = 0.0 if theta_prev is None else theta_prev
    return (cfg.k1 * np.abs(wrap_arr(theta_goal - theta)) + cfg.k2 * np.abs(theta)
            + cfg.k3 * np.abs(wrap_arr(theta - prev)))


def wrap_arr(a: np.ndarray) -> np.ndarray:
    return np.arctan2(np.sin(a), np.cos(a))


class PointSet:
    """The local-map points of one cycle, in the layout the compiled kernels take: x and y as contiguous
    float64 arrays and the range of each point, computed once and shared by every candidate."""

    def __init__(self, points: np.ndarray):
        self.xy = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        self.x = np.ascontiguousarray(self.xy[:, 0])
        self.y = np.ascontiguousarray(self.xy[:, 1])
        self.r = np.hypot(self.x, self.y)

    def __len__(self) -> int:
        return len(self.x)


_FAILURES = {
    kernels.GOAL_INSIDE: lambda info, n: "gap position inside the clearance of a point",
    kernels.PASSAGE: lambda info, n: f"passage {info[0]:.2f} m wide at ({info[1]:.2f}, {info[2]:.2f})",
    kernels.CANNOT_CLEAR: lambda info, n: f"cannot clear ({info[1]:.2f}, {info[2]:.2f})",
    kernels.NO_PATH: lambda info, n: f"no clear path after {n} bends",
    kernels.LEFT_REGION: lambda info, n: "the bent path leaves the region checked",
}


def adjust_path(goal: np.ndarray, points: np.ndarray | PointSet, robot: RobotConfig, cfg: BehaviorConfig
                ) -> tuple[np.ndarray | None, int, str]:
    """Fig. 4e-f: bend the line robot -> ``goal`` around P_col / P_count until every point is clear.
    Returns (path or None, bends, why it failed).

    Up to ``adjust_iterations`` bends for every candidate tried, compiled (``kernels.adjust_path``)."""
    _, path, bends, why = _adjust(goal, points if isinstance(points, PointSet) else PointSet(points), robot, cfg)
    return path, bends, why


def _adjust(goal: np.ndarray, pset: PointSet, robot: RobotConfig, cfg: BehaviorConfig
            ) -> tuple[int, np.ndarray | None, int, str]:
    """:func:`adjust_path` with the kernel's status first (``kernels.OK``, ``NO_PATH``: the bends ran out, ...)."""
    preferred, minimum = clearances(cfg, robot)
    status, bends, path, info = kernels.adjust_path(
        float(goal[0]), float(goal[1]), pset.x, pset.y, pset.r, float(preferred), float(minimum),
        float(robot.lateral_radius), 2.0 * float(robot.lateral_radius), float(cluster_distance(cfg, robot)),
        int(cfg.adjust_iterations))
    if status == kernels.OK:
        return status, path, bends, ""
    return status, None, bends, _FAILURES[status](info, cfg.adjust_iterations)


def _kept(previous: np.ndarray, goal: np.ndarray, pset: PointSet, robot: RobotConfig, cfg: BehaviorConfig
          ) -> np.ndarray | None:
    """Last cycle's path (this cycle's base frame; its first vertex where the robot was), for a candidate
    whose bends ran out this cycle: if it ends at this candidate's position (within the robot's radius)
    and, from the robot, still clears every point by the minimum clearance (its vertices behind the robot
    dropped)."""
    if len(previous) < 2 or math.hypot(*(previous[-1] - goal)) > robot.radius:
        return None
    ahead = previous[1:-1]
    path = np.vstack(([0.0, 0.0], ahead[ahead[:, 0] > 0.0], previous[-1:]))
    _, minimum = clearances(cfg, robot)
    if kernels.polyline_blocks(pset.x, pset.y, pset.r, path, float(minimum)):
        return None
    return path


def free_space_tracking(points: np.ndarray, theta_goal: float, theta_prev: float | None,
                        cfg: BehaviorConfig, robot: RobotConfig, point_radius: float, on_axis: bool = True,
                        previous: tuple[np.ndarray, tuple[float, float, float]] | None = None) -> FstmResult:
    """Steps 1-6 above: the cheapest gap (Eq. 2-3) whose adjusted path clears every point; ``point_radius``
    is the local map's cell size (m); ``on_axis``: see :func:`find_gaps`; ``previous``: last cycle's chosen
    path, in its own base frame, and that frame's pose in this one (step 5: kept for its gap when the bends
    run out), None for none."""
    pset = PointSet(points)
    hist = distance_histogram(pset, cfg, point_radius)
    gaps, clusters = find_gaps(hist, theta_goal, cfg, robot, on_axis)
    costs = gap_costs(gaps[:, 2], theta_goal, theta_prev, cfg) if len(gaps) else np.empty(0)
    result = FstmResult(gaps=gaps, costs=costs, clusters=clusters)
    moved = None                  # last cycle's path in this frame, moved once, when a candidate needs it
    for i in np.argsort(costs, kind="stable"):
        status, path, bends, why = _adjust(gaps[i, :2], pset, robot, cfg)
        if status == kernels.NO_PATH and previous is not None:
            moved = from_frame(*previous) if moved is None else moved
            path = _kept(moved, gaps[i, :2], pset, robot, cfg)
            bends = bends if path is None else len(path) - 2
        if path is None:
            result.rejected.append(f"gap {math.degrees(gaps[i, 2]):+.0f} deg: {why}")
            continue
        result.chosen, result.path, result.bends = int(i), path, bends
        result.theta = float(gaps[i, 2])
        result.subgoal = pursuit_point(path, pset.xy, clearances(cfg, robot)[0])
        break
    return result
