"""The planner's pure core: inflated cost grid, compiled 8-connected A*, line-of-sight smoothing, the
replan layer that PRM's registered obstacles live in for a while, and the learned layer of what the laser
has seen (no Zenoh, no clock).

Costs (an inflation layer, as Nav2 users know it). ``clearance`` is the distance from a cell's centre to
the nearest obstacle cell's edge (centre distance minus half a cell). A cell is *blocked* when its
clearance is below ``robot.lateral_radius + inflation_margin`` (the radius of a circular robot; for a
footprint, half the width it sweeps along a path); otherwise a step into it costs its length times
``1 + cost_weight * ramp``, where ``ramp`` falls linearly from 1 at the blocked edge to 0 at
``cost_distance`` from the obstacle. So paths keep off walls where there is room and still pass doors.
Unknown cells are walls unless ``allow_unknown``; then they cost as much as a cell at the blocked edge,
so known free space is preferred.

Search: A* compiled by numba (``services.planner.search``) with the step cost of the Dijkstra
(``skimage.graph.MCP_Geometric``) the planner used before, so paths cost the same, and an admissible
heuristic, so they are still cheapest: the larger of the octile distance and the ALT landmark bounds
(``planner.landmarks`` landmarks, costs to every cell computed once per map on the static grid). Where the time went before (MRPB, 380 x 380 cells):
about 80 % in the Dijkstra, 15 % in the Python smoothing, and a whole cost-grid rebuild per PRM wall.

Corners: a diagonal step that would pass the corner of a blocked cell is made two straight steps.

Smoothing: greedy string pulling. From each kept vertex, the farthest later vertex that can be reached
by a shortcut is kept next (found by doubling then bisection). A shortcut is allowed when every cell of
its Bresenham line has at least the blocked distance plus one cell of clearance (the extra cell covers
the points between Bresenham cells: clearance is 1-Lipschitz) and it costs no more than the stretch of
searched path it replaces. The first rule keeps the smoothed path off obstacles; the second keeps what
the distance cost bought: a shortcut that would hug a wall the search stayed away from is refused.

Centring (``planner.centre_margin``): the smoothed path still runs through cell centres, and in a passage
an even number of cells wide no centre is its middle (a 0.6 m door at 0.1 m cells leaves the best centre
0.25 m from one side and 0.35 m from the other, under the robot's 0.27 m minimum clearance). So the path
is sampled every cell, and each sample closer than ``inflation + centre_margin`` to an obstacle cell's
square is moved across the path, by up to one cell, to where it is farthest from them (counted up to that
distance; of equal offsets the smallest): the door's samples move half a cell to its middle, 0.30 m from
both sides. Samples already that clear, and the ends, stay. The samples that do not bend the path by more
than a tenth of a cell are dropped again (Ramer-Douglas-Peucker), so straight stretches are two vertices.

Start and goal: a start in blocked cells (a robot close to a wall) is led to the nearest unblocked cell
within one robot diameter that a straight line reaches without crossing an obstacle cell; the path then
begins at the robot's own position. A goal that only the inflation covers is moved at most a robot
radius. Off the map, a goal in an obstacle (or unknown, when not allowed), or a start deep in one is
``error``; a goal or start shut in only by registered obstacles, or no connection, is ``no_path``
(PRM's cue for WM: the way may open when the people go).

Replan layer: cells registered by ``register_obstacles`` are walls (inflated like the static map) until
``now`` passes their registration stamp plus ``replan_memory``. Stamps are message stamps; a stamp
more than ``replan_memory`` older than the newest one seen means time restarted (a new run), and the
layer is cleared rather than left to hold walls for ever.

Learned layer (``learn_scan``, fed with every scan by the service when ``planner.learn_from_laser``), an
obstacle layer as Nav2's costmaps have: each scan first clears the learned cells it sees through (the local
map's rule, ``navlib.beams``: the beam at a cell's bearing returns farther than the cell by
``learned_clear_margin``, or has no return), then marks the cells under its returns as walls until
``learned_memory`` s after they were last seen. Returns within ``learned_map_tolerance`` of the static map's
obstacles are not marked: the map has them, and a pose a few centimetres off would draw them again beside
the wall and narrow a door. Clearing is what lets walls found while searching a block stay for minutes
without closing passages with stale cells; the timer bounds what is never seen again.

Cost grid reuse: the cost grid (clearance, blocked, costs) for the static map is built once. When the set
of active replan/learned cells changes, only a window around the cells that changed (plus the distance
the costs reach) is recomputed, in place; an unchanged set reuses the grid as it is.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np
from scipy.ndimage import distance_transform_edt, label
from skimage.draw import line as bresenham

from navlib import beams
from navlib.maps import OccupancyGrid

from . import search

OK, NO_PATH, ERROR = "ok", "no_path", "error"
# A shortcut may cost this much more than the stretch of searched path it replaces: the two measures
# differ slightly (mean cell cost along a line vs. the search's per-step average), not the intent.
SHORTCUT_COST_SLACK = 1.02
# Centring tries this many offsets each side of a sample (a tenth of a cell apart), and the centred path's
# vertices are thinned to those that bend it by more than this fraction of a cell (ours: 1 cm at 0.1 m).
CENTRE_STEPS, CENTRE_TOLERANCE = 10, 0.1


@dataclass
class PlanResult:
    status: str                       # "ok", "no_path" or "error"
    poses: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))  # N x 3 (x, y, yaw), map frame
    message: str = ""
    plan_time: float = 0.0            # s spent in plan() (cost update + search + smoothing); report only
    length: float = 0.0               # m along the poses
    search_cells: int = 0             # cells on the raw 8-connected path, before smoothing

    @property
    def ok(self) -> bool:
        return self.status == OK


@dataclass
class _CostGrid:
    """Everything derived from (static map + active replan and learned cells): updated where those change."""

    lethal: np.ndarray       # bool: obstacle cells (static occupied, unknown if not allowed, replan cells)
    clearance: np.ndarray    # float64 m from the cell centre to the nearest lethal cell's edge
    blocked: np.ndarray      # bool: lethal or closer than the inflation radius
    costs: np.ndarray        # float64 per-cell step cost, inf where blocked
    min_cost: float          # the cheapest cell's cost (>= 1): the A* heuristic's scale
    components: np.ndarray | None = None   # 8-connected components of the unblocked cells (lazy)

    def copy(self) -> "_CostGrid":
        return _CostGrid(self.lethal.copy(), self.clearance.copy(), self.blocked.copy(), self.costs.copy(),
                         self.min_cost)

    def connected(self, a: tuple[int, int], b: tuple[int, int]) -> bool:
        """Whether the search can get from cell a to cell b: the same component of the graph it walks
        (8-connected unblocked cells). A wall across the only way then costs one labelling, not a search
        of every reachable cell."""
        if self.components is None:
            self.components = label(~self.blocked, structure=np.ones((3, 3), bool))[0]
        return self.components[a] == self.components[b]


def cell_costs(lethal: np.ndarray, clearance: np.ndarray, unknown: np.ndarray, cfg,
               inflation: float) -> tuple[np.ndarray, np.ndarray]:
    """(blocked, per-cell step cost) from the lethal cells and their clearance (see the module docstring)."""
    blocked = lethal | (clearance < inflation)
    band = max(cfg.cost_distance - inflation, 1e-9)
    costs = 1.0 + cfg.cost_weight * np.clip((cfg.cost_distance - clearance) / band, 0.0, 1.0)
    if cfg.allow_unknown:
        costs[unknown] = np.maximum(costs[unknown], 1.0 + cfg.cost_weight)
    costs[blocked] = np.inf
    return blocked, costs


class GridPlanner:
    """What a planner on this cost grid does around its search: the replan layer, the checks and escapes
    of start and goal, corner cuts, and the path as poses. A subclass gives ``_cost_grid(now)`` (an object
    with ``lethal``, ``blocked``, ``clearance`` and ``costs``), ``_search(cg, s, g)`` (the cells from s to g,
    or None) and ``_smooth(cg, cells)`` (the cells kept)."""

    def __init__(self, grid: OccupancyGrid, planner_cfg, robot_cfg):
        self.grid = grid
        self.cfg = planner_cfg
        self.res = float(grid.resolution)
        self.robot_radius = float(robot_cfg.radius)
        # blocked: closer than half the width the robot sweeps along its path (robot.lateral_radius; the
        # radius of a circle), as Nav2's planners block the inscribed radius and leave the circumscribed
        # band to the costs: a footprint robot gets the passages it fits through aligned
        self.inflation = float(robot_cfg.lateral_radius) + float(planner_cfg.inflation_margin)
        # A start up to one robot diameter inside blocked cells is moved out (localization noise, a robot
        # pressed against a wall); deeper than that the pose or the map is wrong.
        self.start_escape = 2.0 * float(robot_cfg.radius)
        # A goal that only the inflation covers is moved at most a robot radius to the nearest free cell.
        self.goal_escape = self.robot_radius
        data = grid.data
        self.unknown = data < 0
        self.static_lethal = data >= 50  # 100 in trinary maps; 50..99 from scale-mode maps count too
        if not planner_cfg.allow_unknown:
            self.static_lethal = self.static_lethal | self.unknown
        self._replan_expiry = np.full(data.shape, -np.inf)   # stamp until which a cell is a wall
        self._latest_stamp = -np.inf
        self._static = None          # the static map's cost grid: the subclass builds it

    # -- to be given by the subclass ------------------------------------------------------------------------
    def _cost_grid(self, now: float):
        raise NotImplementedError

    def _search(self, cg, s: tuple[int, int], g: tuple[int, int]) -> np.ndarray | None:
        raise NotImplementedError

    def _smooth(self, cg, cells: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def _refine(self, cg, xy: np.ndarray) -> np.ndarray:
        """The smoothed path (map frame, start and goal included) as it is published; unchanged here."""
        return xy

    def _clearance(self, lethal: np.ndarray) -> np.ndarray:
        if not lethal.any():
            return np.full(lethal.shape, np.inf)
        return distance_transform_edt(~lethal) * self.res - self.res / 2.0

    # -- replan layer -----------------------------------------------------------------------------------
    def _observe_stamp(self, now: float) -> None:
        if now < self._latest_stamp - self.cfg.replan_memory:
            self._time_restarted()             # old registrations mean nothing now
            self._latest_stamp = now
        self._latest_stamp = max(self._latest_stamp, now)

    def _time_restarted(self) -> None:
        self.clear_replan_layer()

    def register_obstacles(self, points_map: np.ndarray, now: float) -> int:
        """Mark the cells under ``points_map`` (N x 2, map frame) as walls until ``now + replan_memory``.

        Returns how many distinct cells on the map this call registered (new ones and refreshed ones);
        points off the map are ignored."""
        return self._mark(self._replan_expiry, points_map, now, self.cfg.replan_memory)

    def _mark(self, expiry: np.ndarray, points_map: np.ndarray, now: float, memory: float) -> int:
        self._observe_stamp(now)
        pts = np.asarray(points_map, dtype=np.float64).reshape(-1, 2)
        pts = pts[np.isfinite(pts).all(axis=1)]
        if len(pts) == 0:
            return 0
        cells = self.grid.world_to_cell(pts)
        cells = np.unique(cells[self.grid.inside(cells)], axis=0)
        if len(cells):
            until = now + memory
            current = expiry[cells[:, 0], cells[:, 1]]
            expiry[cells[:, 0], cells[:, 1]] = np.maximum(current, until)
        return int(len(cells))

    def replan_cells(self, now: float) -> int:
        """How many cells of the replan layer are walls at ``now``."""
        return int(np.count_nonzero(self._replan_expiry > now))

    def clear_replan_layer(self) -> None:
        self._replan_expiry.fill(-np.inf)

    # -- planning ---------------------------------------------------------------------------------------
    def plan(self, start_xy, goal_xy, now: float, goal_yaw: float | None = None) -> PlanResult:
        """A path from ``start_xy`` to ``goal_xy`` (map frame) on the map plus the replan layer at ``now``.

        Errors (off the map, goal in an obstacle, start deep inside one) are ``status="error"``; no
        connection, or a goal or start shut in only by registered obstacles, is ``"no_path"``."""
        t0 = time.perf_counter()
        result = self._plan(start_xy, goal_xy, now, goal_yaw)
        result.plan_time = time.perf_counter() - t0
        return result

    def _plan(self, start_xy, goal_xy, now: float, goal_yaw: float | None) -> PlanResult:
        self._observe_stamp(now)
        start = np.asarray(start_xy, dtype=np.float64).reshape(2)
        goal = np.asarray(goal_xy, dtype=np.float64).reshape(2)
        if not (np.isfinite(start).all() and np.isfinite(goal).all()):
            return PlanResult(ERROR, message="start or goal is not finite")
        sc, gc = self.grid.world_to_cell(start)[0], self.grid.world_to_cell(goal)[0]
        (xmin, xmax, ymin, ymax) = self.grid.extent
        where = f"the map spans x {xmin:.2f}..{xmax:.2f}, y {ymin:.2f}..{ymax:.2f}"
        if not self.grid.inside(sc)[0]:
            return PlanResult(ERROR, message=f"start ({start[0]:.2f}, {start[1]:.2f}) is off the map: {where}")
        if not self.grid.inside(gc)[0]:
            return PlanResult(ERROR, message=f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is off the map: {where}")
        if self.static_lethal[gc[0], gc[1]]:
            kind = "unknown space" if self.unknown[gc[0], gc[1]] else "an obstacle"
            return PlanResult(ERROR, message=f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is inside {kind}")

        cg = self._cost_grid(now)
        if cg.lethal[gc[0], gc[1]]:
            return PlanResult(NO_PATH, message=f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is covered by "
                                               "obstacles registered for replanning")
        start_cell = self._free_cell_near(cg, sc, self.start_escape)
        if start_cell is None:
            static_ok = self._free_cell_near(self._static, sc, self.start_escape) is not None
            return PlanResult(NO_PATH if static_ok else ERROR,
                              message=f"start ({start[0]:.2f}, {start[1]:.2f}) has no free cell within "
                                      f"{self.start_escape:.2f} m" +
                                      (" outside registered obstacles" if static_ok else " (inside an obstacle?)"))
        goal_cell = self._free_cell_near(cg, gc, self.goal_escape)
        if goal_cell is None:
            static_ok = self._free_cell_near(self._static, gc, self.goal_escape) is not None
            return PlanResult(NO_PATH if static_ok else ERROR,
                              message=f"goal ({goal[0]:.2f}, {goal[1]:.2f}) is closer than the robot radius "
                                      f"to {'registered ' if static_ok else ''}obstacles, with no free cell "
                                      f"within {self.goal_escape:.2f} m")

        s, g = (int(start_cell[0]), int(start_cell[1])), (int(goal_cell[0]), int(goal_cell[1]))
        raw = self._search(cg, s, g)
        if raw is None:
            return PlanResult(NO_PATH, message=f"no path from ({start[0]:.2f}, {start[1]:.2f}) to "
                                               f"({goal[0]:.2f}, {goal[1]:.2f})")
        cells = _no_corner_cuts(cg.blocked, raw)
        kept = self._smooth(cg, cells)
        xy = self.grid.cell_to_world(kept)
        # The path starts where the robot is and ends at the goal itself, unless either had to be moved
        # out of blocked cells: then the robot's position leads into the escape cell, and the path ends
        # at the nearest reachable cell.
        notes = []
        if s == (sc[0], sc[1]):
            xy[0] = start
        else:
            xy = np.vstack([start, xy])
            notes.append(f"start moved {np.hypot(*(xy[1] - start)):.2f} m out of the inflated area")
        if g == (gc[0], gc[1]):
            xy[-1] = goal
        else:
            notes.append(f"goal moved {np.hypot(*(xy[-1] - goal)):.2f} m out of the inflated area")
        xy = self._refine(cg, xy)
        if len(xy) == 1:
            xy = np.vstack([xy, xy])
        poses = _poses_along(xy, goal_yaw)
        length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
        return PlanResult(OK, poses, "; ".join(notes), length=length, search_cells=len(cells))

    def _free_cell_near(self, cg: _CostGrid, cell: np.ndarray, radius: float) -> np.ndarray | None:
        """``cell`` if it is not blocked, else the nearest unblocked cell within ``radius`` that is reached
        by a straight line crossing no obstacle cell (so a robot at a wall does not escape through it)."""
        r, c = int(cell[0]), int(cell[1])
        if not cg.blocked[r, c]:
            return cell
        k = int(math.ceil(radius / self.res))
        r0, r1 = max(r - k, 0), min(r + k + 1, cg.blocked.shape[0])
        c0, c1 = max(c - k, 0), min(c + k + 1, cg.blocked.shape[1])
        rr, cc = np.nonzero(~cg.blocked[r0:r1, c0:c1])
        if len(rr) == 0:
            return None
        rr, cc = rr + r0, cc + c0
        dist = np.hypot(rr - r, cc - c) * self.res
        for i in np.argsort(dist, kind="stable"):
            if dist[i] > radius:
                break
            lr, lc = bresenham(r, c, int(rr[i]), int(cc[i]))
            # The robot's own cell may be lethal (a pose inside a wall's cell); the rest of the way not.
            if not cg.lethal[lr[1:], lc[1:]].any():
                return np.array([rr[i], cc[i]])
        return None

    # -- inspection (tests, plots) ----------------------------------------------------------------------
    def blocked(self, now: float) -> np.ndarray:
        """The blocked cells (lethal or inflated) at ``now``, row 0 at the map origin."""
        return self._cost_grid(now).blocked.copy()

    def clearance(self, now: float) -> np.ndarray:
        return self._cost_grid(now).clearance.copy()




class PlannerCore(GridPlanner):
    def __init__(self, grid: OccupancyGrid, planner_cfg, robot_cfg, clear_on_max_range: bool = True):
        """``clear_on_max_range``: whether the laser's beams without a return clear learned cells up to its
        range (the service passes ``local_map.clear_on_max_range``, the one setting for what the laser's
        no-return means)."""
        super().__init__(grid, planner_cfg, robot_cfg)
        self._learned_expiry = np.full(grid.data.shape, -np.inf)  # the same for cells the laser saw occupied
        self.learned_memory = float(planner_cfg.learned_memory)
        self.learned_clear_margin = max(float(planner_cfg.learned_clear_margin), self.res)
        self.learned_map_tolerance = float(planner_cfg.learned_map_tolerance)
        self.clear_on_max_range = bool(clear_on_max_range)
        # Beyond this many cells from a changed cell, its change moves no clearance that matters.
        self._reach = int(math.ceil(max(self.cfg.cost_distance, self.inflation) / self.res)) + 2
        self._static = self._build(self.static_lethal, None)
        self._landmarks = self._pick_landmarks(int(planner_cfg.landmarks))
        self._cached: _CostGrid | None = None            # static + the active cells below, updated in place
        self._cached_active: np.ndarray | None = None
        search.warm_up()
        beams.warm_up()

    # -- cost grid --------------------------------------------------------------------------------------
    def _build(self, lethal: np.ndarray, clearance: np.ndarray | None) -> _CostGrid:
        if clearance is None:
            clearance = self._clearance(lethal)
        blocked, costs = cell_costs(lethal, clearance, self.unknown, self.cfg, self.inflation)
        finite = costs[np.isfinite(costs)]
        return _CostGrid(lethal, clearance, blocked, costs, float(finite.min()) if len(finite) else 1.0)

    def _pick_landmarks(self, count: int) -> np.ndarray:
        """ALT landmark costs (cells x count) on the static cost grid, farthest-first from the cell with
        the most clearance. Walls added later only raise costs, so the bounds stay admissible."""
        free = np.isfinite(self._static.costs)
        if count <= 0 or not free.any():
            return np.zeros((0, 0))
        first = int(np.argmax(np.where(free, self._static.clearance, -np.inf)))
        return search.landmarks(self._static.costs, first, count)

    def _active(self, now: float) -> np.ndarray:
        return (self._replan_expiry > now) | (self._learned_expiry > now)

    def _cost_grid(self, now: float) -> _CostGrid:
        active = self._active(now)
        if not active.any():
            return self._static
        if self._cached is None:
            self._cached, self._cached_active = self._static.copy(), np.zeros_like(active)
        changed = active != self._cached_active
        if not changed.any():
            return self._cached
        self._update(self._cached, active, changed)
        self._cached_active = active
        return self._cached

    def _update(self, cg: _CostGrid, active: np.ndarray, changed: np.ndarray) -> None:
        """Recompute ``cg`` in the window of cells whose clearance the ``changed`` cells can move: the
        changed cells' bounding box grown by the reach. The distance transform runs on that window grown by
        the reach once more, on the active cells there; the static clearance covers the static map."""
        reach, (n_rows, n_cols) = self._reach, active.shape
        rows, cols = np.nonzero(changed)
        r0, r1 = max(rows.min() - reach, 0), min(rows.max() + reach + 1, n_rows)
        c0, c1 = max(cols.min() - reach, 0), min(cols.max() + reach + 1, n_cols)
        e0, e1 = max(r0 - reach, 0), min(r1 + reach, n_rows)
        f0, f1 = max(c0 - reach, 0), min(c1 + reach, n_cols)
        win = (slice(r0, r1), slice(c0, c1))
        local = self._clearance(active[e0:e1, f0:f1])[r0 - e0:r1 - e0, c0 - f0:c1 - f0]
        clearance = np.minimum(self._static.clearance[win], local)
        lethal = self.static_lethal[win] | active[win]
        blocked, costs = cell_costs(lethal, clearance, self.unknown[win], self.cfg, self.inflation)
        cg.clearance[win], cg.lethal[win], cg.blocked[win], cg.costs[win] = clearance, lethal, blocked, costs
        cg.components = None
        # cg.min_cost stays the static map's: walls only raise costs, so it is still a lower bound.

    # -- replan and learned layers ----------------------------------------------------------------------
    def _time_restarted(self) -> None:
        self.clear_replan_layer()
        self._learned_expiry.fill(-np.inf)

    def learn_scan(self, laser_pose: tuple[float, float, float], ranges: np.ndarray, angles: np.ndarray,
                   range_min: float, range_max: float, now: float) -> tuple[int, int]:
        """One scan into the learned layer, the laser at ``laser_pose`` (map frame) at stamp ``now``: first
        the learned cells it sees through are cleared (``navlib.beams.seen_through`` on the cell centres,
        ``learned_clear_margin``), then the cells under its returns become walls until ``now +
        learned_memory``, except returns within ``learned_map_tolerance`` of the static map's obstacles
        (the map has those; a pose a few cm off would draw them again beside it and narrow a door).
        Returns (cells marked, cells cleared)."""
        self._observe_stamp(now)
        ranges = np.ascontiguousarray(ranges, dtype=np.float64).reshape(-1)
        angles = np.ascontiguousarray(angles, dtype=np.float64).reshape(-1)
        if ranges.shape != angles.shape:
            raise ValueError(f"learn_scan: {len(ranges)} ranges and {len(angles)} angles")
        lx, ly, lyaw = (float(v) for v in laser_pose)
        if not (math.isfinite(lx) and math.isfinite(ly) and math.isfinite(lyaw)) or len(ranges) == 0:
            return 0, 0
        # clear: the learned cells within range_max of the laser that this scan sees through
        reach = int(math.ceil(range_max / self.res)) + 1
        (r_l, c_l), (n_rows, n_cols) = self.grid.world_to_cell((lx, ly))[0], self.grid.shape
        r0, r1 = max(r_l - reach, 0), min(r_l + reach + 1, n_rows)
        c0, c1 = max(c_l - reach, 0), min(c_l + reach + 1, n_cols)
        cleared = 0
        if r0 < r1 and c0 < c1:
            rr, cc = np.nonzero(self._learned_expiry[r0:r1, c0:c1] > now)
            if len(rr):
                rr, cc = rr + r0, cc + c0
                xy = self.grid.cell_to_world(np.column_stack((rr, cc)))
                dx, dy = xy[:, 0] - lx, xy[:, 1] - ly
                cos, sin = math.cos(lyaw), math.sin(lyaw)
                through = beams.seen_through(cos * dx + sin * dy, -sin * dx + cos * dy, ranges, angles,
                                             float(range_min), float(range_max), self.learned_clear_margin,
                                             self.clear_on_max_range)
                self._learned_expiry[rr[through], cc[through]] = -np.inf
                cleared = int(np.count_nonzero(through))
        # mark: the returns that are not the static map's own obstacles
        pts = beams.scan_points(angles, ranges, range_min, range_max, (lx, ly, lyaw))
        cells = self.grid.world_to_cell(pts)
        inside = self.grid.inside(cells)
        new = np.zeros(len(pts), bool)
        new[inside] = self._static.clearance[cells[inside, 0], cells[inside, 1]] >= self.learned_map_tolerance
        marked = self._mark(self._learned_expiry, pts[new], now, self.learned_memory)
        return marked, cleared

    def learned_cells(self, now: float) -> int:
        """How many cells of the learned layer are walls at ``now``."""
        return int(np.count_nonzero(self._learned_expiry > now))

    # -- search -----------------------------------------------------------------------------------------
    def _search(self, cg: _CostGrid, s: tuple[int, int], g: tuple[int, int]) -> np.ndarray | None:
        if not cg.connected(s, g):
            return None
        lm = self._landmarks
        lm_goal = lm[g[0] * self.grid.shape[1] + g[1]] if lm.shape[1] else np.zeros(0)
        raw, cost = search.astar(cg.costs, s[0], s[1], g[0], g[1], cg.min_cost, lm, lm_goal)
        return raw if np.isfinite(cost) else None

    def _smooth(self, cg: _CostGrid, cells: np.ndarray) -> np.ndarray:
        return cells[search.smooth(cells, cg.clearance, cg.costs, self.inflation + self.res, SHORTCUT_COST_SLACK)]

    def _refine(self, cg: _CostGrid, xy: np.ndarray) -> np.ndarray:
        """Centring (see the module docstring): the path sampled every cell, each sample less than
        ``inflation + centre_margin`` from the lethal cells moved across the path by up to one cell to
        where it is clearest, then the collinear samples dropped again."""
        if self.cfg.centre_margin <= 0.0 or len(xy) < 2:
            return xy
        ox, oy = float(self.grid.origin[0]), float(self.grid.origin[1])
        dense = search.centre_path(np.ascontiguousarray(xy, dtype=np.float64), cg.lethal, cg.clearance, ox, oy,
                                   self.res, self.inflation + self.cfg.centre_margin, self.res, CENTRE_STEPS)
        return dense[search.simplify(dense, CENTRE_TOLERANCE * self.res)]


def _no_corner_cuts(blocked: np.ndarray, cells: np.ndarray) -> np.ndarray:
    """Replace each diagonal step that passes the corner of a blocked cell by two straight steps through
    the free side cell. (Dijkstra's diagonal step runs through the point shared by four cells; when one
    of the two side cells is blocked, that point is closer to the obstacle than either end of the step.)"""
    if len(cells) < 2:
        return cells
    step = np.diff(cells, axis=0)
    diagonal = np.nonzero((step[:, 0] != 0) & (step[:, 1] != 0))[0]
    side_a = blocked[cells[diagonal + 1, 0], cells[diagonal, 1]]     # (row of next, col of this)
    side_b = blocked[cells[diagonal, 0], cells[diagonal + 1, 1]]     # (row of this, col of next)
    cut = diagonal[side_a | side_b]
    if len(cut) == 0:
        return cells
    out, prev = [], 0
    for k in cut:
        out.append(cells[prev:k + 1])
        a = (cells[k + 1, 0], cells[k, 1])
        b = (cells[k, 0], cells[k + 1, 1])
        if not blocked[a]:
            out.append(np.array([a]))
        elif not blocked[b]:
            out.append(np.array([b]))
        # Both sides blocked: a one-cell diagonal slot; nothing straighter exists, keep the step.
        prev = k + 1
    out.append(cells[prev:])
    return np.vstack(out)


def _poses_along(xy: np.ndarray, goal_yaw: float | None) -> np.ndarray:
    """(x, y) vertices -> (x, y, yaw): each vertex faces the next one; the last faces ``goal_yaw`` if
    given, else keeps the last segment's heading."""
    d = np.diff(xy, axis=0)
    yaw = np.arctan2(d[:, 1], d[:, 0])
    last = yaw[-1] if goal_yaw is None else math.atan2(math.sin(goal_yaw), math.cos(goal_yaw))
    return np.column_stack([xy, np.append(yaw, last)]).astype(np.float64)
