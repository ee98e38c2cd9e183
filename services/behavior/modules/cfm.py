"""CFM, the Contour Following Module (Fig. 5): keep to the centre line of a narrow passage.

While the robot follows FSTM's path, an obstacle may come within ``cfm_threshold`` of it from the side
(the lateral part: bearings between 45 and 135 deg either way; what is ahead is FSTM's). CFM then takes
the closest lateral point on each side, P_i (left) and P_j (right), and, if they are closer together
than ``cfm_passage`` (a narrow passage, not one wall of a hall) yet far enough apart for the robot to
pass, traces P_c, their midpoint: the target is P_c moved ``cfm_lookahead`` along the passage (the
direction perpendicular to P_i - P_j, on the side of travel), so the robot steers onto the centre line
instead of turning toward a point beside it. Ours also reads the passage ``cfm_lookahead`` ahead, as if
the robot stood there, so it is centred when it enters a narrowing (``contour_following``).

The paper's CFM is for a corridor ("When the robot moves in a narrow corridor ... CFM makes the robot
navigate along the centerline of the corridor"). Ours asks for a wall: at least one side's obstacle (the
points linked to P_i, or to P_j, with no break the robot could pass: ``cluster_distance``, FSTM's own
rule for a cluster) must run ``cfm_wall`` along the passage within ``cfm_wall`` of it. Between two
compact obstacles (the poles of Fig. 7c, a door's jambs) FSTM already aims at the gap's middle, G_i;
CFM taking over there for the half second the robot spends between them only handed the robot back and
forth (docs/behavior.md, section 3).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.runtime.config import BehaviorConfig, RobotConfig

from . import kernels
from .common import clearances, cluster_distance

LATERAL_MIN, LATERAL_MAX = math.pi / 4, 3 * math.pi / 4
#: m; two readings of the passage (here and ahead) this close in width are one passage: CFM aims between
#: their targets; otherwise at the narrower one's, where the margin is least (ours: a 5 cm cell's rounding)
NARROWER = 0.05


@dataclass
class CfmResult:
    left: np.ndarray            # P_i, base frame
    right: np.ndarray           # P_j
    centre: np.ndarray          # P_c
    target: np.ndarray          # P_c + cfm_lookahead along the passage: what the robot steers to
    width: float                # |P_i - P_j|


def contour_following(points: np.ndarray, forward: tuple[float, float] | np.ndarray,
                      cfg: BehaviorConfig, robot: RobotConfig, release: float = 0.0,
                      ahead: bool = True, max_turn: float | None = None) -> CfmResult | None:
    """The CFM target, or None when the robot is neither in a narrow passage nor ``cfm_lookahead`` short
    of one. ``forward`` is the direction of travel (FSTM's subgoal, or GTM's target), which orients the
    passage. ``release`` (m) widens the threshold while CFM is already active (``cfm_release``), so a
    robot that drifts toward the centre of the passage does not hand itself back and forth between CFM
    and FSTM.

    The passage is read twice (ours): at the robot, as the paper's CFM does, and, with ``ahead`` (the
    core asks for it while the global path is clear, so ``forward`` is where the plan goes), at the
    station ``cfm_lookahead`` ahead along ``forward``, as if the robot stood there. Either being narrow
    engages CFM. Only ahead (a narrowing coming up): the target is the centre there, so the robot is on the
    centre line when it enters, instead of converging over the first half metre inside. Only here (the
    narrowing ends ahead): the robot's own P_c, so it stays centred to the end. Both: the narrower
    reading's target, where the margin is least, or the mean of the two when their widths are within
    ``NARROWER``. In Fig. 7a reading ahead took the mean offset from the middle of what the furniture
    leaves from 0.072 to 0.039 m (10 seeds, `realistic`), aiming at the narrower to 0.032 m
    (docs/behavior.md, section 3).

    ``max_turn`` (rad; the core gives ``cfm_path_turn`` on a clear path): a passage whose direction is
    farther than this from ``forward`` is not the way: the plan turns out of it (a door off a corridor),
    and centring along it would carry the robot past the turn."""
    pts = np.ascontiguousarray(points, dtype=np.float64)
    here = _passage(pts, forward, cfg, robot, release, max_turn)
    f = np.asarray(forward, dtype=np.float64)
    n = float(math.hypot(f[0], f[1]))
    if not ahead or n < 1e-9:
        return here
    q = cfg.cfm_lookahead * f / n
    there = _passage(pts - q, forward, cfg, robot, release, max_turn)
    if there is None:
        return here
    there = CfmResult(left=there.left + q, right=there.right + q, centre=there.centre + q,
                      target=there.centre + q, width=there.width)
    if here is None:
        return there
    if abs(here.width - there.width) <= NARROWER:
        target = (here.target + there.target) / 2.0
    else:
        target = there.target if there.width < here.width else here.target
    return CfmResult(left=here.left, right=here.right, centre=here.centre, target=target,
                     width=min(here.width, there.width))


def _passage(points: np.ndarray, forward: tuple[float, float] | np.ndarray,
             cfg: BehaviorConfig, robot: RobotConfig, release: float,
             max_turn: float | None = None) -> CfmResult | None:
    """The narrow passage at the origin of ``points`` (float64; P_i, P_j, P_c and P_c moved
    ``cfm_lookahead`` along it), or None. The lateral points are those at a bearing of 45 to 135 deg
    either way and within ``cfm_passage`` (``kernels.lateral_nearest``)."""
    if len(points) == 0:
        return None
    i, j, ri, rj = kernels.lateral_nearest(points, LATERAL_MIN, LATERAL_MAX, cfg.cfm_passage)
    if i < 0 or j < 0 or min(ri, rj) >= cfg.cfm_threshold + release:
        return None
    pi, pj = points[i].copy(), points[j].copy()
    d = pi - pj
    width = float(math.hypot(d[0], d[1]))
    _, minimum = clearances(cfg, robot)
    if width >= cfg.cfm_passage or width < 2.0 * minimum:
        return None
    tangent = np.array([d[1], -d[0]]) / width
    along = float(np.dot(tangent, forward))
    if along < 0.0:
        tangent, along = -tangent, -along
    if max_turn is not None:
        norm = float(math.hypot(forward[0], forward[1]))
        if norm < 1e-9 or along < math.cos(max_turn) * norm:
            return None                              # the way turns out of this passage
    link = cluster_distance(cfg, robot)
    if wall_length(points, pi, tangent, cfg.cfm_wall, link) < cfg.cfm_wall \
            and wall_length(points, pj, tangent, cfg.cfm_wall, link) < cfg.cfm_wall:
        return None                                  # two compact obstacles: a gap, FSTM's
    centre = (pi + pj) / 2.0
    target = centre + cfg.cfm_lookahead * tangent
    return CfmResult(left=pi, right=pj, centre=centre, target=target, width=width)


def wall_length(points: np.ndarray, anchor: np.ndarray, along: np.ndarray, horizon: float, link: float) -> float:
    """How far the obstacle through ``anchor`` runs along the unit direction ``along`` within ``horizon``
    of it: the points linked to it by steps shorter than ``link`` (a break the robot could pass ends it).
    Measured along the passage, so the wall a door is set in (across the way) is as short as its jamb.
    The points within ``horizon`` of the anchor are flooded from the nearest of them (the first of equals)
    by ``kernels.linked_extent``; fewer than two of them give 0."""
    return float(kernels.linked_extent(np.ascontiguousarray(points, dtype=np.float64), float(anchor[0]),
                                       float(anchor[1]), float(along[0]), float(along[1]), float(horizon),
                                       float(link)))
