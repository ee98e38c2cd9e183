"""The five-behavior selector and its modules on synthetic local maps (the paper's situations)."""

import math

import numpy as np
import pytest

from schemas import Module, NavState
from services.behavior import BehaviorCore
from services.behavior.modules.cfm import contour_following, wall_length
from services.behavior.modules.common import clearances, cluster_distance, nearest_clearance, polyline_distance
from services.behavior.modules import common, fstm, gtm, kernels
from services.behavior.modules.fstm import SLACK, free_space_tracking
from services.local_map import LocalMapCore
from services.runtime import load_config
from navlib import scenario
from navlib.distance import distance_to_boxes, distance_to_circles
from navlib.raycast import box_edges, raycast

CFG = load_config()
B, ROBOT = CFG.behavior, CFG.robot
PREFERRED, MINIMUM = clearances(B, ROBOT)
CELL = CFG.local_map.resolution


def wall(x0, y0, x1, y1, step=CELL):
    n = max(2, int(math.hypot(x1 - x0, y1 - y0) / step) + 1)
    return np.column_stack((np.linspace(x0, x1, n), np.linspace(y0, y1, n)))


def box(x0, y0, x1, y1):
    """Outline of an axis-aligned box, as a local map would hold it."""
    return np.vstack((wall(x0, y0, x1, y0), wall(x1, y0, x1, y1), wall(x1, y1, x0, y1), wall(x0, y1, x0, y0)))


def ring(cx, cy, r, n=48):
    """Outline of a pole, ``n`` points round it."""
    a = np.linspace(0.0, 2 * math.pi, n, endpoint=False)
    return np.column_stack((cx + r * np.cos(a), cy + r * np.sin(a)))


def dead_end(slot: float | None = None, depth=1.5, half_width=1.5):
    """A wall across the front at x=depth with side walls down to beside the robot; optionally a slot
    of width ``slot`` centred on the x axis."""
    parts = [wall(-0.5, half_width, depth, half_width), wall(-0.5, -half_width, depth, -half_width)]
    if slot is None:
        parts.append(wall(depth, -half_width, depth, half_width))
    else:
        parts += [wall(depth, slot / 2, depth, half_width), wall(depth, -half_width, depth, -slot / 2)]
    return np.vstack(parts)


def clearance_of(path, points):
    d, _ = polyline_distance(points, path)
    return d.min()


def steps(core, pose, points, n, t0=0.0, dt=0.1):
    return [core.step(t0 + dt * k, pose, points, CELL) for k in range(n)]


# --- FSTM ---------------------------------------------------------------------------------------------
def fig4_scene():
    """Fig. 4: C1 left, C2 in front, C3 right; gaps G1 (C1-C2), G2 (C2-C3) of 0.6 m, and open space
    beyond C3. The goal is ahead-left, so G1 is the way; the straight line to G1 grazes C2's corner."""
    c1 = box(1.2, 0.9, 1.6, 1.6)
    c2 = box(1.0, -0.5, 1.4, 0.3)
    c3 = box(1.1, -1.7, 1.5, -1.1)
    return np.vstack((c1, c2, c3))


def test_fig4_selects_g1_and_bends_the_path_around_c2():
    pts = fig4_scene()
    theta_goal = math.atan2(0.8, 5.0)
    res = free_space_tracking(pts, theta_goal, None, B, ROBOT, CELL)
    assert res.feasible
    gx, gy, gtheta = res.gaps[res.chosen]
    assert 0.3 < gy < 0.9 and 1.0 < gx < 1.6                     # G1: between C1 (y>=.9) and C2 (y<=.3)
    assert res.theta == pytest.approx(math.atan2(gy, gx))
    # the gaps between the clusters are all there: G1, G2 (between C2 and C3) and the open side
    assert any(-1.1 < g[1] < -0.5 for g in res.gaps)
    assert len(res.gaps) >= 3 and res.clusters >= 3
    # dotted line of Fig. 4e would hit C2; the adjusted path (Fig. 4f) clears every point
    straight = np.array([[0.0, 0.0], [gx, gy]])
    assert clearance_of(straight, pts) < MINIMUM
    assert res.bends >= 1
    assert clearance_of(res.path, pts) >= MINIMUM - SLACK
    assert np.allclose(res.path[0], 0.0) and np.allclose(res.path[-1], (gx, gy))


def test_cost_weights_decide_the_gap():
    """Eq. 2: with the goal to the right, the right gap wins; a strong k3 keeps last cycle's choice."""
    pts = fig4_scene()
    right = free_space_tracking(pts, math.radians(-30), None, B, ROBOT, CELL)
    assert right.gaps[right.chosen][1] < -0.3
    sticky = B.model_copy(update={"k1": 0.1, "k3": 5.0})
    kept = free_space_tracking(pts, math.radians(-30), math.radians(25), sticky, ROBOT, CELL)
    assert kept.gaps[kept.chosen][1] > 0.3


@pytest.mark.parametrize("slot, accepted", [(0.6, True), (0.45, False)])
def test_gap_of_0_6_m_accepted_and_0_45_m_rejected_for_the_0_5_m_robot(slot, accepted):
    pts = dead_end(slot)
    res = free_space_tracking(pts, 0.0, None, B, ROBOT, CELL)
    through = [i for i, g in enumerate(res.gaps) if abs(g[1]) < 0.1 and abs(g[0] - 1.5) < 0.2]
    if accepted:
        assert through and res.chosen in through
        assert clearance_of(res.path, pts) >= MINIMUM - SLACK
    else:
        assert not through and not res.feasible


def test_adjusted_paths_clear_every_point_in_random_clutter():
    rng = np.random.default_rng(7)
    checked = 0
    for _ in range(40):
        parts = []
        for _ in range(rng.integers(3, 9)):
            cx, cy = rng.uniform(0.7, 3.0), rng.uniform(-2.5, 2.5)
            sx, sy = rng.uniform(0.1, 0.6, 2)
            parts.append(box(cx - sx, cy - sy, cx + sx, cy + sy))
        pts = np.vstack(parts)
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > 0.45]          # the robot is not inside an obstacle
        res = free_space_tracking(pts, rng.uniform(-1.0, 1.0), None, B, ROBOT, CELL)
        if res.feasible:
            checked += 1
            assert clearance_of(res.path, pts) >= MINIMUM - SLACK
            assert abs(res.theta) <= math.pi / 2 + 1e-9            # a gap in front
    assert checked >= 20


def random_clutter(rng):
    parts = []
    for _ in range(rng.integers(3, 9)):
        cx, cy = rng.uniform(0.4, 3.0), rng.uniform(-2.5, 2.5)
        sx, sy = rng.uniform(0.05, 0.6, 2)
        parts.append(box(cx - sx, cy - sy, cx + sx, cy + sy))
    pts = np.vstack(parts) + rng.normal(0.0, 0.01, (1, 2))
    return pts[np.hypot(pts[:, 0], pts[:, 1]) > rng.uniform(0.2, 0.45)]    # sometimes in a passage


def eq2(theta, theta_goal, theta_prev, cfg=B):
    """Eq. 2 in the base frame, written out here independently of the code."""
    wrap = lambda a: math.atan2(math.sin(a), math.cos(a))
    prev = 0.0 if theta_prev is None else theta_prev
    return cfg.k1 * abs(wrap(theta_goal - theta)) + cfg.k2 * abs(theta) + cfg.k3 * abs(wrap(theta - prev))


def test_the_chosen_gap_is_the_cheapest_feasible_one_by_eq_2_and_its_path_clears_every_point():
    """Eq. 3 on random clutter: the costs are Eq. 2, every cheaper candidate has no clear path, and the
    chosen path keeps every local-map point farther than the robot's radius + min_margin."""
    rng = np.random.default_rng(11)
    chosen = bent = 0
    for _ in range(50):
        pts = random_clutter(rng)
        theta_goal, theta_prev = rng.uniform(-1.0, 1.0), rng.choice([None, rng.uniform(-1.0, 1.0)])
        res = free_space_tracking(pts, theta_goal, theta_prev, B, ROBOT, CELL)
        for g, c in zip(res.gaps, res.costs):
            assert c == pytest.approx(eq2(g[2], theta_goal, theta_prev), abs=1e-12)
        if not res.feasible:
            continue
        chosen += 1
        bent += res.bends > 0
        for i in np.flatnonzero(res.costs < res.costs[res.chosen]):
            assert fstm.adjust_path(res.gaps[i, :2], pts, ROBOT, B)[0] is None
        assert clearance_of(res.path, pts) >= ROBOT.radius + B.min_margin - SLACK
    assert chosen >= 20 and bent >= 10                       # both outcomes were exercised


def test_last_cycles_path_is_kept_when_the_bends_run_out_on_its_gap():
    """Three poles staggered across the way: the straight-ahead gap's path needs 14 bends, more than
    adjust_iterations (12), so on its own FSTM takes a dearer gap. Given last cycle's path to that gap (the
    robot has since moved 5 cm on), FSTM keeps it while it still clears every point; a path that now hits a
    pole, or ends at another gap, is not kept."""
    pts = np.vstack([ring(0.7 * (k + 1), 0.5 * (-1) ** k, 0.25, n=33) for k in range(3)])   # 4.8 cm apart
    alone = free_space_tracking(pts, 0.0, None, B, ROBOT, CELL)
    cheapest = int(np.argmin(alone.costs))
    assert alone.chosen != cheapest and f"after {B.adjust_iterations} bends" in alone.rejected[0]
    goal = alone.gaps[cheapest, :2]
    bent, bends, _ = fstm.adjust_path(goal, pts, ROBOT, B.model_copy(update={"adjust_iterations": 40}))
    assert bent is not None and bends > B.adjust_iterations
    previous = np.vstack(([-0.05, 0.0], bent[1:]))              # where the robot was last cycle, then on
    here = (0.0, 0.0, 0.0)                                     # last cycle's frame in this one: the same
    kept = free_space_tracking(pts, 0.0, None, B, ROBOT, CELL, previous=(previous, here))
    assert kept.chosen == cheapest
    assert np.allclose(kept.path[0], 0.0) and np.allclose(kept.path[-1], goal)
    assert clearance_of(kept.path, pts) >= MINIMUM - SLACK
    blocked = np.array([[-0.05, 0.0], goal])                    # the straight line runs through the poles
    assert free_space_tracking(pts, 0.0, None, B, ROBOT, CELL, previous=(blocked, here)).chosen == alone.chosen
    elsewhere = previous + (0.0, 2.0 * ROBOT.radius)            # ends at no candidate of this cycle
    assert free_space_tracking(pts, 0.0, None, B, ROBOT, CELL, previous=(elsewhere, here)).chosen == alone.chosen


def chord_clearance(q, points):
    return clearance_of(np.array([[0.0, 0.0], q]), points)


def on_path(q, path):
    d, _ = polyline_distance(np.asarray(q, dtype=float).reshape(1, 2), path)
    return d[0] < 1e-9


def test_fstm_steers_at_the_farthest_point_of_its_path_whose_chord_keeps_the_paths_clearance():
    """Steering at a vertex past a bend cuts the bend, and FSTM's bends go round what the path keeps
    clear (Fig. 7c: the path 6.4 cm from a box, the chord to the vertex the robot steered at 3.0 cm). On
    random clutter the subgoal lies on the path, its chord keeps every point as far as the path does up
    to it (or PREFERRED), and a chord to the next vertex would not (it is the farthest such vertex)."""
    rng = np.random.default_rng(5)
    cut = 0
    for _ in range(60):
        pts = random_clutter(rng)
        res = free_space_tracking(pts, rng.uniform(-1.0, 1.0), None, B, ROBOT, CELL)
        if not res.feasible:
            continue
        q, path = res.subgoal, res.path
        assert on_path(q, path)
        k = next(i for i in range(1, len(path)) if on_path(q, path[:i + 1]))   # q on the segment into path[k]
        upto = np.vstack((path[:k], q))
        assert chord_clearance(q, pts) >= min(PREFERRED, clearance_of(upto, pts)) - 2 * SLACK
        if not np.allclose(q, path[k]):
            cut += 1                 # stopped short on a segment: the chord to its end cuts in
            assert chord_clearance(path[k], pts) < min(PREFERRED, clearance_of(path[:k + 1], pts)) - SLACK
        elif k + 1 < len(path):
            nxt = path[k + 1]
            assert chord_clearance(nxt, pts) < min(PREFERRED, clearance_of(path[:k + 2], pts)) - SLACK
    assert cut >= 5


def test_pursuit_point_stops_short_of_a_corner_that_its_chord_would_cut():
    """A path bent round a box's corner: the vertex past the bend is 0.25 m+ away (what FSTM steered at
    before), and the chord to it passes the corner closer than the path does; the pursuit point lies
    before it, on the segment into it, and keeps the path's clearance."""
    corner = box(0.0, -0.7, 0.3, -0.3)         # ahead right; its corner (0.3, -0.3) inside the bend
    path = np.array([[0.0, 0.0], [0.35, 0.0], [0.8, -0.5], [1.4, -0.5]])
    along = clearance_of(path[:3], corner)
    assert chord_clearance(path[2], corner) < along - 0.1      # the old subgoal cuts the corner
    q = common.pursuit_point(path, corner, PREFERRED)
    assert on_path(q, path[1:3]) and not np.allclose(q, path[2])
    assert chord_clearance(q, corner) >= min(PREFERRED, along) - SLACK
    clear = common.pursuit_point(path, corner + (0.0, -1.0), PREFERRED)   # the box a metre off: no cut
    assert np.allclose(clear, path[-1])


def test_k2_prefers_straight_ahead():
    """Two doors, the goal (and last cycle's direction) between them nearer the left one: k1 and k3 alone
    take the left (+60 deg) door; the default k2 (0.5) pays |theta_i| for it and takes the straight one
    (0 deg). k2 = 0 fails this test."""
    gaps = [math.radians(60), 0.0]
    goal = math.radians(35)
    costs = [eq2(t, goal, goal) for t in gaps]
    assert costs[1] < costs[0]
    # an arc of wall 2 m away from -90 to +120 deg with two 0.8 m doors, at 0 and +60 deg
    bearing = np.arange(math.radians(-90), math.radians(120), CELL / 2.0)
    door = 0.4 / 2.0
    pts = np.column_stack((2.0 * np.cos(bearing), 2.0 * np.sin(bearing)))[
        (np.abs(bearing) > door) & (np.abs(bearing - gaps[0]) > door)]
    res = free_space_tracking(pts, goal, goal, B, ROBOT, CELL)
    assert res.feasible
    assert abs(res.theta) < math.radians(15), math.degrees(res.theta)


def u_trap(mouth=0.23, depth=2.0, half_width=1.7):
    """Fig. 7b as the robot meets it: a U open toward the robot, its mouth ``mouth`` ahead, nothing else."""
    back = mouth + depth
    return np.vstack((wall(mouth, half_width, back, half_width), wall(back, half_width, back, -half_width),
                      wall(back, -half_width, mouth, -half_width)))


def test_fstm_places_the_subgoal_outside_a_u_trap_beside_the_robot():
    """Fig. 7b ("FSTM places subgoals outside of these obstacles"): the trap is one cluster spanning the
    robot's front; the open region round it starts just behind the lateral axis, so FSTM offers its
    sides on the axis, abeam the arms' ends and a clearance from them, and the robot turns out of the
    trap instead of a PRM detour. Without the side on the axis there is no candidate at all."""
    pts = u_trap()
    res = free_space_tracking(pts, 0.0, None, B, ROBOT, CELL)
    assert res.clusters == 1 and res.feasible
    side = PREFERRED + B.min_margin
    for g in res.gaps:                                             # both sides, on the lateral axis
        assert abs(abs(g[2]) - math.pi / 2) < 1e-9
        assert math.hypot(0.23 - g[0], 1.7 - abs(g[1])) == pytest.approx(side)
    assert len(res.gaps) == 2
    assert res.subgoal[0] < 0.23                                   # the robot's target is outside the mouth
    assert clearance_of(res.path, pts) >= MINIMUM - SLACK
    # the arms' ends beside or behind the axis: no such side (a dead end, PRM's case, stays one)
    assert not free_space_tracking(u_trap(mouth=-0.1), 0.0, None, B, ROBOT, CELL).feasible
    assert not free_space_tracking(pts, 0.0, None, B, ROBOT, CELL, on_axis=False).feasible


def test_a_waiting_robot_takes_no_side_on_the_lateral_axis():
    """WM waits until the obstacle moves: standing, the local map forgets what the laser does not see
    (local_map.memory), so a wall across the front ends where the field of view does, not where the
    wall does. The side on the axis that FSTM offers at 7b's trap is not taken to leave WM."""
    core = BehaviorCore(CFG, replanner=FakePlanner(None))
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    assert run_into_dead_end(core, pose)[-1].module == Module.WM
    ds = steps(core, pose, u_trap(), 3 * B.hysteresis_cycles, t0=5.0)
    assert all(d.module == Module.WM for d in ds)


def test_fstm_stepping_aside_hands_back_to_gtm_only_when_the_path_is_clear_fstm_release_beyond():
    """7b: FSTM steps out of the trap onto the lateral axis; the trap's wall is then 2.4 m from the robot's
    edge along the path: beyond the trigger but within fstm_release of it, so FSTM keeps driving (with
    fstm_release 0 GTM takes over and turns back into it); farther than front_trigger + fstm_release, GTM
    resumes. A detour through an ordinary gap hands back at the trigger's distance, as before."""
    across = lambda edge: wall(edge + ROBOT.radius, -2.5, edge + ROBOT.radius, 0.5)

    def run(release, first):
        cfg = CFG.model_copy(update={"behavior": B.model_copy(update={"fstm_release": release})})
        core = BehaviorCore(cfg)
        core.set_goal((8.0, 0.0, 0.0), 0.3, "g")
        ds = steps(core, (0.0, 0.0, 0.0), first, B.hysteresis_cycles)
        assert ds[-1].module == Module.FSTM
        later = steps(core, (0.0, 0.0, 0.0), across(2.4), 2 * B.hysteresis_cycles, t0=1.0)
        gone = steps(core, (0.0, 0.0, 0.0), across(B.front_trigger + B.fstm_release + 0.2),
                     2 * B.hysteresis_cycles, t0=2.0)
        return later[-1].module, gone[-1].module
    assert B.fstm_release >= 0.6
    assert run(B.fstm_release, u_trap()) == (Module.FSTM, Module.GTM)
    assert run(0.0, u_trap())[0] == Module.GTM
    assert run(B.fstm_release, across(1.9))[0] == Module.GTM


def test_kernels_run_interpreted_decide_as_compiled(monkeypatch):
    """Each compiled kernel's reference is its own source run by Python (``py_func``); FSTM and GTM with
    every kernel interpreted choose the same gaps, paths and subgoals as compiled, on random clutter."""
    import numba
    dispatchers = {n for n, v in vars(kernels).items()
                   if isinstance(v, numba.core.registry.CPUDispatcher) and not n.startswith("_")}
    assert dispatchers == {k.__name__ for k in kernels.KERNELS}     # no kernel without its reference
    rng = np.random.default_rng(5)
    scenes = [(random_clutter(rng), rng.uniform(-1.0, 1.0)) for _ in range(12)]
    compiled = [free_space_tracking(p, g, None, B, ROBOT, CELL) for p, g in scenes]
    # CFM's wall length from every point of each scene, along a random direction
    walls = [(p, p[k], (math.cos(a), math.sin(a))) for p, _ in scenes
             for k, a in zip(rng.integers(0, len(p), 5), rng.uniform(-math.pi, math.pi, 5))]
    lengths = [wall_length(p, q, u, B.cfm_wall, cluster_distance(B, ROBOT)) for p, q, u in walls]
    assert 0.0 < np.median(lengths) and max(lengths) > B.cfm_wall > min(lengths)    # both answers occur
    def corridor():                       # a random corridor round the robot, broken walls, clutter
        a, w, c = rng.uniform(-0.4, 0.4), rng.uniform(0.55, 2.0), rng.uniform(-0.2, 0.2)
        u, n = np.array([math.cos(a), math.sin(a)]), np.array([-math.sin(a), math.cos(a)])
        sides = [wall(*(n * (c + s * w / 2) - 2 * u), *(n * (c + s * w / 2) + rng.uniform(0.3, 3.0) * u))
                 for s in (1, -1)]
        pts = np.vstack(sides + [random_clutter(rng)[::3]])
        return pts[rng.uniform(size=len(pts)) > 0.1], rng.uniform(-0.5, 0.5)
    lanes = [corridor() for _ in range(24)]
    passages = [contour_following(p, (math.cos(g), math.sin(g)), B, ROBOT) for p, g in lanes]
    assert 3 < sum(c is not None for c in passages) < len(lanes)           # both answers occur
    clear = [nearest_clearance(p, ROBOT.radius) for p, _ in scenes + lanes] + [nearest_clearance(-p, 0.25)
                                                                             for p, _ in scenes[:1]]
    for k in kernels.KERNELS:
        monkeypatch.setattr(kernels, k.__name__, k.py_func)
    assert [nearest_clearance(p, ROBOT.radius) for p, _ in scenes + lanes] + [nearest_clearance(-p, 0.25)
                                                                            for p, _ in scenes[:1]] == clear
    for (p, g), c in zip(scenes, compiled):
        i = free_space_tracking(p, g, None, B, ROBOT, CELL)
        assert i.chosen == c.chosen and i.bends == c.bends and np.allclose(i.gaps, c.gaps)
        assert (i.path is None) == (c.path is None) and (i.path is None or np.allclose(i.path, c.path))
        assert (i.subgoal is None) == (c.subgoal is None) and (i.subgoal is None or np.allclose(i.subgoal, c.subgoal))
    for (p, q, u), c in zip(walls, lengths):
        assert wall_length(p, q, u, B.cfm_wall, cluster_distance(B, ROBOT)) == pytest.approx(c, abs=1e-12)
    for (p, g), c in zip(lanes, passages):
        i = contour_following(p, (math.cos(g), math.sin(g)), B, ROBOT)
        assert (i is None) == (c is None) and (i is None or np.allclose(i.target, c.target))


# --- CFM ----------------------------------------------------------------------------------------------
def test_cfm_targets_the_corridor_centre():
    pts = np.vstack((wall(-2.0, 0.42, 3.0, 0.42), wall(-2.0, -0.28, 3.0, -0.28)))    # 0.7 m corridor
    res = contour_following(pts, (1.0, 0.0), B, ROBOT)
    assert res is not None
    centre_y = (0.42 - 0.28) / 2
    assert res.centre[1] == pytest.approx(centre_y, abs=0.01)
    assert res.target[1] == pytest.approx(centre_y, abs=0.01) and res.target[0] > 0.3
    assert res.width == pytest.approx(0.7, abs=0.01)


def desk_in_corridor(x0, x1):
    """A 1.6 m corridor (walls at y = +-0.8) whose lower 0.6 m a desk fills from x0 to x1: 1.0 m left, its
    middle at y = 0.3."""
    desk = np.vstack([wall(x0, y, x1, y) for y in np.arange(-0.8, -0.19, CELL)] + [wall(x0, -0.8, x0, -0.2)])
    return np.vstack((wall(-3.0, 0.8, 4.0, 0.8), wall(-3.0, -0.8, 4.0, -0.8), desk))


def test_cfm_reads_the_passage_cfm_lookahead_ahead_and_is_centred_when_it_enters():
    """The desk begins 0.6 m ahead: at the robot the corridor is wide (no CFM, as the paper's), but at the
    station 0.5 m ahead (cfm_lookahead) the desk is beside it, so CFM engages and its target is the middle
    of what the desk leaves, y = 0.3. Looking 0.3 m ahead sees only the desk's front: no CFM yet.
    Beside the desk's end, the station ahead is past it: the robot's own P_c keeps it centred to the end.
    Without ``ahead`` (the core's reading while the global path is blocked) only the robot's station."""
    ahead = contour_following(desk_in_corridor(0.6, 1.5), (1.0, 0.0), B, ROBOT)
    assert ahead is not None
    assert ahead.target[1] == pytest.approx(0.3, abs=CELL) and ahead.target[0] == pytest.approx(B.cfm_lookahead, abs=0.1)
    assert contour_following(desk_in_corridor(0.6, 1.5), (1.0, 0.0), B.model_copy(update={"cfm_lookahead": 0.3}),
                             ROBOT) is None
    leaving = contour_following(desk_in_corridor(-1.0, 0.2), (1.0, 0.0), B, ROBOT)
    assert leaving is not None and leaving.target[1] == pytest.approx(0.3, abs=CELL)
    assert contour_following(desk_in_corridor(-3.0, -0.5), (1.0, 0.0), B, ROBOT) is None   # behind: wide
    # Round an obstacle (the global path blocked) the core reads the robot's station only, as the paper
    assert contour_following(desk_in_corridor(0.6, 1.5), (1.0, 0.0), B, ROBOT, ahead=False) is None


def test_on_a_clear_path_cfm_lets_the_plan_turn_out_of_the_corridor():
    """A 0.88 m corridor along x (MRPB office01add's): with the plan's way along it, CFM centres; with the
    way turned out of it (a door off the corridor, GTM's target 0.8 m away at 90 deg) it does not, and
    GTM takes the turn. The cut is cfm_path_turn (45 deg): at 40 deg CFM still centres, at 50 not."""
    pts = np.vstack((wall(-2.0, 0.44, 3.0, 0.44), wall(-2.0, -0.44, 3.0, -0.44)))
    turn = math.radians(B.cfm_path_turn)
    def towards(deg):
        return (0.8 * math.cos(math.radians(deg)), 0.8 * math.sin(math.radians(deg)))
    assert contour_following(pts, towards(0), B, ROBOT, max_turn=turn) is not None
    assert contour_following(pts, towards(-90), B, ROBOT, max_turn=turn) is None
    assert contour_following(pts, towards(-90), B, ROBOT) is not None      # FSTM's CFM: no such rule
    assert contour_following(pts, towards(-40), B, ROBOT, max_turn=turn) is not None
    assert contour_following(pts, towards(-50), B, ROBOT, max_turn=turn) is None


def test_at_a_door_off_a_corridor_the_robot_turns_in_with_the_plan():
    """A 0.88 m corridor along x with a 0.7 m door in its lower wall; the plan turns down through the
    door 0.3 m ahead of the robot. CFM must not carry the robot on along the corridor (MRPB office01add_2
    drove past its door so, round the building and out of it): every cycle aims into the door."""
    pts = np.vstack((wall(-3.0, 0.44, 3.0, 0.44), wall(-3.0, -0.44, 0.05, -0.44), wall(0.75, -0.44, 3.0, -0.44),
                     wall(0.05, -0.44, 0.05, -2.0), wall(0.75, -0.44, 0.75, -2.0)))
    core = BehaviorCore(CFG)
    core.set_goal((0.4, -3.0, -math.pi / 2), 0.3, "door")
    assert core.set_plan(np.array([[-2.0, 0.0, 0.0], [0.4, 0.0, -math.pi / 2], [0.4, -3.0, -math.pi / 2]]), "door")
    pose = (0.1, 0.0, 0.0)
    decisions = steps(core, pose, pts - np.array(pose[:2]), 2 * B.hysteresis_cycles + 2)
    assert {d.module for d in decisions} <= {Module.GTM, Module.CFM}
    for d in decisions:
        assert math.degrees(math.atan2(d.subgoal[1], d.subgoal[0])) < -40.0, d


def test_cfm_aims_at_the_middle_of_the_narrower_of_its_two_readings():
    """A 0.88 m corridor (y = +-0.44) whose last 0.3 m before a room is 0.68 m, the left jamb standing in
    to y = 0.24 from x = 0.4 (office01add's door: 0.7 m, then 0.6 m): at the robot the middle is y = 0,
    at the station 0.5 m ahead y = -0.10. CFM aims at the narrower reading's, where the margin is least;
    the mean of the two (-0.05) would carry the robot in 5 cm off the narrow part's middle."""
    pts = np.vstack((wall(-2.0, 0.44, 0.4, 0.44), wall(0.4, 0.24, 0.7, 0.24), wall(0.4, 0.24, 0.4, 0.44),
                     wall(-2.0, -0.44, 0.7, -0.44)))
    res = contour_following(pts, (1.0, 0.0), B, ROBOT)
    assert res is not None and res.width == pytest.approx(0.68, abs=0.02)
    assert res.target[1] == pytest.approx(-0.10, abs=0.015)
    assert res.target[0] == pytest.approx(B.cfm_lookahead, abs=0.1)


def test_a_path_a_few_centimetres_off_a_door_it_fits_is_shifted_not_blocked():
    """A 0.6 m door 1 m ahead, the plan through a point 4 cm beside its middle (a pose 4 cm off): the
    plan clips a jamb by the 0.27 m minimum clearance (robot radius + min_margin); moved across it by the
    least step that clears (1 cm: then 3 cm beside the middle, 0.27 m from the jamb) it is clear, and GTM
    aims at the moved target. 9 cm off is beyond path_shift (0.05 m) plus the 3 cm spare: blocked. With
    path_shift 0 the 4 cm case is blocked."""
    door = np.vstack((wall(1.0, 0.3, 1.0, 2.0), wall(1.0, -0.3, 1.0, -2.0), wall(1.0, 0.3, 1.2, 0.3),
                      wall(1.0, -0.3, 1.2, -0.3), wall(1.2, 0.3, 1.2, 2.0), wall(1.2, -0.3, 1.2, -2.0)))
    def gtm_through(offset, cfg=B):
        plan = gtm.PlanTracker(np.array([[0.0, offset], [4.0, offset]]))
        return gtm.goal_tracking(plan, (0.0, 0.0, 0.0), door, cfg, ROBOT)
    near = gtm_through(0.04)
    assert not near.blocked and near.shift == pytest.approx(-0.01, abs=1e-9)
    assert near.target[1] == pytest.approx(0.04 + near.shift, abs=1e-9)
    assert not gtm_through(0.075).blocked and gtm_through(0.09).blocked
    assert gtm_through(0.04, B.model_copy(update={"path_shift": 0.0})).blocked
    centred = gtm_through(0.0)
    assert not centred.blocked and centred.shift == 0.0


def test_cfm_stays_out_of_wide_halls_and_one_sided_walls():
    assert contour_following(wall(-2.0, 0.4, 3.0, 0.4), (1.0, 0.0), B, ROBOT) is None
    hall = np.vstack((wall(-2.0, 0.4, 3.0, 0.4), wall(-2.0, -1.2, 3.0, -1.2)))
    assert contour_following(hall, (1.0, 0.0), B, ROBOT) is None


def test_cfm_leaves_the_gap_between_two_poles_to_fstm():
    """Two 0.6 m poles 0.6 m apart beside the robot (Fig. 7c's crowd) are a gap, not a corridor: CFM
    stays out (FSTM's gap centre steers); the same lateral points count once CFM asks for no wall."""
    poles = np.vstack((ring(0.0, 0.6, 0.3), ring(0.0, -0.6, 0.3)))
    assert contour_following(poles, (1.0, 0.0), B, ROBOT) is None
    anywhere = B.model_copy(update={"cfm_wall": 0.0})
    assert contour_following(poles, (1.0, 0.0), anywhere, ROBOT).width == pytest.approx(0.6, abs=0.02)


def test_cfm_needs_one_wall_of_cfm_wall_along_the_passage():
    """A 0.7 m passage between obstacles 0.9 m long is not a corridor; 1.1 m on one side is, whatever
    the other side is (the dustbin of Fig. 7a against the corridor's wall). Pins cfm_wall in (0.9, 1.1)."""
    def side(y, length):
        return wall(-length / 2, y, length / 2, y)
    assert contour_following(np.vstack((side(0.35, 0.9), side(-0.35, 0.9))), (1.0, 0.0), B, ROBOT) is None
    one_long = np.vstack((side(0.35, 1.1), ring(0.0, -0.55, 0.2)))
    res = contour_following(one_long, (1.0, 0.0), B, ROBOT)
    assert res is not None and res.width == pytest.approx(0.7, abs=0.02)


def test_a_wall_ends_at_a_break_the_robot_could_pass():
    """Two 0.6 m wall pieces: 0.3 m apart they are one 1.5 m wall, 0.7 m apart (wider than
    cluster_distance) two walls of 0.6 m. Lengths run along the passage: a pole is its diameter, the
    wall a door is set in is its thickness, a corridor wall at an angle still its length."""
    link = cluster_distance(B, ROBOT)
    assert 0.3 < link < 0.7
    along = np.array([1.0, 0.0])
    for gap, length in ((0.3, 1.5), (0.7, 0.6)):
        pts = np.vstack((wall(-0.6, 0.4, 0.0, 0.4), wall(gap, 0.4, gap + 0.6, 0.4)))
        assert wall_length(pts, pts[0], along, 3.0, link) == pytest.approx(length, abs=0.01)
        assert wall_length(pts, pts[-1], along, 3.0, link) == pytest.approx(length, abs=0.01)
    assert wall_length(ring(0.0, 0.6, 0.3), np.array([0.0, 0.3]), along, 3.0, link) == pytest.approx(0.6, abs=0.01)
    across = wall(0.0, 0.3, 0.0, 3.0)                  # the wall a door is set in, across the way
    assert wall_length(across, across[0], along, 3.0, link) == pytest.approx(0.0, abs=0.01)
    tilted = wall(-1.0, 0.2, 1.0, 0.6)                 # a corridor wall 11 deg off the passage
    assert wall_length(tilted, tilted[20], along, 1.0, link) > 1.5
    long = wall(-1.5, 0.4, 1.5, 0.4)                   # only what lies within the horizon counts
    assert wall_length(long, np.array([0.0, 0.4]), along, 1.0, link) == pytest.approx(2.0, abs=0.03)
    assert wall_length(long, np.array([0.0, 0.4]), along, 0.01, link) == 0.0       # one point: no wall


def test_selector_enters_cfm_from_fstm_in_a_narrow_passage():
    """A plan that hugs the left wall of a 0.7 m corridor is blocked; FSTM takes over, then CFM (E2)
    centres the robot."""
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.3, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.3), np.zeros(61))), "g")
    pts = np.vstack((wall(-2.0, 0.42, 4.0, 0.42), wall(-2.0, -0.28, 4.0, -0.28)))
    ds = steps(core, (0.0, 0.0, 0.0), pts, 10)
    modules = [d.module for d in ds]
    assert Module.FSTM in modules and modules[-1] == Module.CFM
    first_cfm = modules.index(Module.CFM)
    assert ds[first_cfm].event == "E2" and ds[first_cfm].previous == Module.FSTM
    assert ds[-1].subgoal[1] == pytest.approx(0.07, abs=0.02)


# --- the selector: GTM, FSTM, PRM, WM -----------------------------------------------------------------
@pytest.mark.parametrize("name", ["kang2008", "dwa", "vff", "vfh", "eband"])
def test_no_arrival_is_declared_while_localization_is_lost(name):
    """At the goal by the pose, with the localizer lost: a stop and WAITING, not SUCCEEDED; the goal is kept
    and declared reached once the localizer is back, or driven to if the recovered pose is elsewhere. An
    arrival declared before the loss stands. The same for every controller (the rule is the goal's)."""
    from services.behavior.controller import CONTROLLERS

    core = CONTROLLERS[name](CFG)
    core.set_goal((0.2, 0.1, 0.0), 0.3, "near")
    core.localization_lost = True
    d = core.step(0.1, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert (d.nav_state, d.linear, d.angular) == (NavState.WAITING, 0.0, 0.0) and "not confirmed" in d.reason
    assert d.distance_left == pytest.approx(math.hypot(0.2, 0.1))
    core.localization_lost = False
    d = core.step(0.2, (-3.0, 0.0, 0.0), np.empty((0, 2)), CELL)          # back: the pose was 3 m off
    assert d.nav_state == NavState.ACTIVE and d.module != Module.IDLE
    d = core.step(0.3, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.nav_state == NavState.SUCCEEDED
    core.localization_lost = True
    assert core.step(0.4, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL).nav_state == NavState.SUCCEEDED


def test_no_goal_is_idle_and_goal_reached_is_succeeded_until_a_new_goal():
    core = BehaviorCore(CFG)
    d = core.step(0.0, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert (d.module, d.nav_state, d.linear, d.angular) == (Module.IDLE, NavState.IDLE, 0.0, 0.0)
    core.set_goal((0.2, 0.1, 0.0), 0.3, "near")
    d = core.step(0.1, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.nav_state == NavState.SUCCEEDED and (d.linear, d.angular) == (0.0, 0.0)
    d = core.step(0.2, (-3.0, 0.0, 0.0), np.empty((0, 2)), CELL)        # pushed away: still succeeded
    assert d.nav_state == NavState.SUCCEEDED
    core.set_goal((3.0, 0.0, 0.0), 0.3, "far")
    d = core.step(0.3, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.module == Module.GTM and d.nav_state == NavState.ACTIVE and d.linear > 0
    assert d.distance_left == pytest.approx(3.0)


def test_gtm_tracks_the_plan_and_ignores_stale_plans():
    core = BehaviorCore(CFG)
    core.set_goal((4.0, 2.0, 0.0), 0.3, "g2")
    plan = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 0.0], [4.0, 2.0, 0.0]])
    assert not core.set_plan(plan[::-1], "old-goal")
    assert core.set_plan(plan, "g2")
    d = core.step(0.0, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.module == Module.GTM
    assert d.subgoal == pytest.approx((0.0, B.lookahead))          # along the plan: up first
    assert d.angular > 0 and d.distance_left == pytest.approx(6.0)


def test_gtm_steers_short_of_a_lookahead_point_whose_chord_cuts_the_corner_the_plan_rounds():
    """The plan turns left round a box's corner 0.4 m off it; the chord to the lookahead point (0.8 m on)
    passes it at 0.32 m: not blocked (the minimum is 0.27 m) but closer than the plan keeps, and GTM
    steers at a point before it on the plan whose chord keeps the preferred clearance. The box a metre
    away, it steers at the lookahead point."""
    assert B.lookahead == pytest.approx(0.8)
    plan = gtm.PlanTracker(np.array([[0.0, 0.0], [0.6, 0.0], [0.6, 1.5]]))
    corner = box(-0.6, 0.4, 0.2, 1.2)                             # its corner (0.2, 0.4) inside the turn
    res = gtm.goal_tracking(plan, (0.0, 0.0, 0.0), corner, B, ROBOT)
    assert not res.blocked
    assert chord_clearance([0.6, 0.2], corner) < PREFERRED - 0.02  # the lookahead point's chord cuts in
    assert on_path(res.target, plan.xy) and res.target[1] < 0.2 - 0.05
    assert chord_clearance(res.target, corner) >= PREFERRED - SLACK
    far = gtm.goal_tracking(gtm.PlanTracker(plan.xy), (0.0, 0.0, 0.0), corner + (-1.0, 1.0), B, ROBOT)
    assert far.target == pytest.approx((0.6, 0.2))


def test_commands_stay_within_the_robot_limits():
    core = BehaviorCore(CFG)
    core.set_goal((-5.0, 0.1, 0.0), 0.3, "behind")
    rng = np.random.default_rng(1)
    for k in range(50):
        pts = rng.uniform(-3, 3, (rng.integers(0, 200), 2))
        d = core.step(0.1 * k, (0.0, 0.0, rng.uniform(-3, 3)), pts, CELL)
        assert ROBOT.min_linear <= d.linear <= ROBOT.max_linear
        assert abs(d.angular) <= ROBOT.max_angular


def test_front_obstacle_closer_than_2_m_starts_fstm_at_once_and_leaves_with_hysteresis():
    """GTM -> FSTM on the first cycle that sees the trigger (row 8, not debounced); the way back is."""
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    far = box(2.6, -0.3, 3.0, 0.3)                                  # on the path, beyond 2 m
    assert all(d.module == Module.GTM for d in steps(core, (0.0, 0.0, 0.0), far, 5))
    near = box(1.5, -0.3, 1.9, 0.3)
    ds = steps(core, (0.0, 0.0, 0.0), near, 1, t0=1.0)
    assert ds[-1].module == Module.FSTM and ds[-1].event == "E1" and ds[-1].previous == Module.GTM
    assert len(ds[-1].gaps) >= 2 and ds[-1].subgoal is not None and abs(ds[-1].subgoal[1]) > 0.3
    # the obstacle flickers in and out each cycle: no chattering
    flicker = [core.step(2.0 + 0.1 * k, (0.0, 0.0, 0.0), near if k % 2 else np.empty((0, 2)), CELL)
               for k in range(10)]
    assert all(d.module == Module.FSTM for d in flicker)
    # gone for good: back to GTM (E5) after the hysteresis
    ds = steps(core, (0.0, 0.0, 0.0), np.empty((0, 2)), B.hysteresis_cycles, t0=3.0)
    assert ds[-1].module == Module.GTM and ds[-1].event == "E5"


class FakePlanner:
    """Stands in for planner/replan: records the requests, answers with a fixed path or None."""

    def __init__(self, answer):
        self.answer = answer
        self.requests = []

    def __call__(self, pose, obstacles):
        self.requests.append((pose, np.array(obstacles)))
        return self.answer


def run_into_dead_end(core, pose=(2.0, 1.0, math.pi / 2), n=None):
    """The dead end in front of a robot at ``pose`` (map frame); the local map is in the base frame."""
    n = n or B.hysteresis_cycles + 3
    return steps(core, pose, dead_end(), n)


def test_wall_across_the_front_yields_prm_with_the_front_obstacles_in_the_map_frame():
    detour = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 5.0, 0.0], [2.0, 5.0, 0.0]])
    planner = FakePlanner(detour)
    core = BehaviorCore(CFG, replanner=planner)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    ds = run_into_dead_end(core)
    prm = [d for d in ds if d.module == Module.PRM]
    assert prm and prm[0].event == "E3"
    assert "no feasible gap" in prm[0].reason
    assert len(planner.requests) == 1
    pose, obstacles = planner.requests[0]
    assert pose == pytest.approx((2.0, 1.0, math.pi / 2))
    # the wall across the front is at base x=1.5 -> map y = 1.0 + 1.5 = 2.5, spanning map x 0.5..3.5
    front_wall = obstacles[np.abs(obstacles[:, 1] - 2.5) < 0.01]
    assert len(front_wall) > 20 and front_wall[:, 0].min() < 1.0 and front_wall[:, 0].max() > 3.0
    assert np.all(to_base_x(obstacles, pose) > 0)                   # only what is in front
    # PRM follows the detour: first leg goes to map (0, 1), i.e. base +y... the robot faces +y, so left
    # of it is map -x: the subgoal is on the robot's left
    assert prm[-1].subgoal[1] > 0.3 and prm[-1].nav_state == NavState.ACTIVE


def to_base_x(xy, pose):
    return math.cos(pose[2]) * (xy[:, 0] - pose[0]) + math.sin(pose[2]) * (xy[:, 1] - pose[1])


def test_prm_with_a_planner_that_finds_nothing_yields_wm_and_wm_resumes_when_the_way_opens():
    planner = FakePlanner(None)
    core = BehaviorCore(CFG, replanner=planner)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    ds = run_into_dead_end(core, pose)
    modules = [d.module for d in ds]
    assert Module.PRM in modules and modules[-1] == Module.WM
    i = modules.index(Module.PRM)
    assert ds[i + 1].module == Module.WM and ds[i + 1].event == "E4" and ds[i + 1].previous == Module.PRM
    assert all((d.linear, d.angular) == (0.0, 0.0) for d in ds[i:])
    assert ds[-1].nav_state == NavState.WAITING
    # WM keeps asking the planner, once per wait_retry (by stamps), not every cycle
    t = ds[-1]
    asked = len(planner.requests)
    waiting = steps(core, pose, dead_end(), 25, t0=10.0, dt=0.1)     # 2.5 s
    assert all(d.module == Module.WM for d in waiting)
    assert len(planner.requests) - asked == pytest.approx(2.5 / B.wait_retry, abs=1)
    # the obstacle moves away: the path is clear, GTM resumes (E5) after the hysteresis
    ds = steps(core, pose, dead_end()[:40], B.hysteresis_cycles, t0=20.0)   # only a side wall left
    assert [d.module for d in ds][-1] == Module.GTM and ds[-1].event == "E5" and ds[-1].previous == Module.WM
    assert ds[-1].linear > 0 and t.module == Module.WM


def test_wm_takes_a_detour_as_soon_as_the_planner_finds_one():
    planner = FakePlanner(None)
    core = BehaviorCore(CFG, replanner=planner)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    assert run_into_dead_end(core, pose)[-1].module == Module.WM
    planner.answer = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 5.0, 0.0], [2.0, 5.0, 0.0]])
    ds = steps(core, pose, dead_end(), int(B.wait_retry / 0.1) + 2, t0=30.0)
    entered = [d for d in ds if d.event == "E3"]
    assert entered and entered[0].module == Module.PRM and entered[0].previous == Module.WM


def test_without_a_replanner_a_dead_end_waits():
    core = BehaviorCore(CFG)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    ds = run_into_dead_end(core)
    assert ds[-1].module == Module.WM and "no planner" in " ".join(d.reason for d in ds)


# --- closed loop through both cores --------------------------------------------------------------------
@pytest.mark.parametrize("beams", [181, 682])
def test_default_scenario_reaches_the_goal_through_both_cores_without_touching_anything(beams):
    """Laser -> local map -> selector -> unicycle, with no global planner at all (straight line to the
    goal): FSTM alone must take the robot around the crate, the pillar and the cabinet."""
    sc = scenario.load("default")
    boxes, circles = sc.boxes(), sc.circles()
    segments = box_edges(boxes)
    angles = (np.linspace(-math.pi / 2, math.pi / 2, 181) if beams == 181
              else (np.arange(44, 726) - 384) * 2 * math.pi / 1024)
    local_map = LocalMapCore(CFG.local_map, ROBOT)
    core = BehaviorCore(CFG)
    core.set_goal(sc.goal.pose, sc.goal.tolerance, "default")
    pose = np.array(sc.robot.start, dtype=float)
    dt, closest, seen = 0.1, math.inf, set()
    for k in range(int(sc.time_limit / dt)):
        ranges = raycast(pose, angles, segments, circles, 5.6)
        local_map.process(k * dt, tuple(pose), ranges, angles, 0.02, 5.6)
        d = core.step(k * dt, tuple(pose), local_map.points(), CELL)
        seen.add(d.module)
        if d.nav_state == NavState.SUCCEEDED:
            break
        for _ in range(5):                                          # integrate the unicycle finely
            pose += (d.linear * math.cos(pose[2]) * dt / 5, d.linear * math.sin(pose[2]) * dt / 5,
                     d.angular * dt / 5)
        gap = min(distance_to_boxes(pose[None, :2], boxes)[0], distance_to_circles(pose[None, :2], circles)[0])
        closest = min(closest, gap - ROBOT.radius)
    assert d.nav_state == NavState.SUCCEEDED, f"stopped at {pose} in {d.module}: {d.reason}"
    assert closest > 0.0
    assert Module.FSTM in seen and k * dt < 40.0


# --- purity ----------------------------------------------------------------------------------------------
def test_behavior_cores_have_no_side_effects():
    """No print, logging or plotting in the behavior core and its modules: diagnostics go back in the
    Decision (reason) and the shell logs them."""
    import ast
    from pathlib import Path
    root = Path(__file__).resolve().parents[1] / "services" / "behavior"
    files = [root / "core.py", root / "dwa.py", root / "controller.py", *sorted((root / "modules").glob("*.py"))]
    for path in files:
        tree = ast.parse(path.read_text())
        for node in ast.walk(tree):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Name):
                assert node.func.id not in ("print", "input", "open"), f"{path.name}: {node.func.id}()"
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                names = [a.name for a in node.names] + ([node.module] if isinstance(node, ast.ImportFrom) else [])
                assert not any(n and n.split(".")[0] in ("logging", "matplotlib", "zenoh", "time") for n in names), \
                    f"{path.name} imports {names}"


# --- other shapes --------------------------------------------------------------------------------------
JACKAL = [(0.254, 0.215), (-0.254, 0.215), (-0.254, -0.215), (0.254, -0.215)]     # 0.508 x 0.430 m


@pytest.mark.parametrize("slot, heading, accepted", [(0.56, 15.0, False), (0.62, 15.0, True), (0.62, 0.0, True),
                                                     (0.62, 90.0, False), (0.74, 90.0, True)])
def test_a_rectangular_footprint_passes_doors_its_width_fits_at_the_passage_heading(slot, heading, accepted):
    """Jackal-sized box, 0.430 m wide, circumscribed radius 0.333 m: held to the width it sweeps with its
    heading within ``passage_heading`` of the path (15 deg: 0.273 m each side, so doors from 0.59 m pass)
    and not to its turning circle (0.71 m); at 90 deg the circle is back. Every point of the chosen path
    stays farther than lateral_radius + min_margin."""
    robot = ROBOT.model_copy(update={"footprint": JACKAL, "passage_heading": heading})
    assert robot.radius == pytest.approx(math.hypot(0.254, 0.215))
    assert robot.lateral_radius == pytest.approx(
        robot.radius if heading == 90.0 else 0.215 * math.cos(math.radians(heading)) + 0.254 * math.sin(math.radians(heading)))
    pts = dead_end(slot)
    res = free_space_tracking(pts, 0.0, None, B, robot, CELL)
    through = res.feasible and abs(res.gaps[res.chosen][1]) < 0.1 and abs(res.gaps[res.chosen][0] - 1.5) < 0.2
    assert through == accepted
    if accepted:
        assert clearance_of(res.path, pts) >= robot.lateral_radius + B.min_margin - SLACK


def test_a_circle_is_held_to_its_radius_whatever_the_passage_heading():
    robot = ROBOT.model_copy(update={"passage_heading": 45.0})
    assert robot.lateral_radius == robot.radius == ROBOT.radius


def test_the_front_strip_is_the_footprints_width():
    from services.behavior.modules.common import front_distance, strip_width
    robot = ROBOT.model_copy(update={"footprint": JACKAL})
    assert strip_width(B, robot) == pytest.approx(0.43) and strip_width(B, ROBOT) == B.front_width
    post = np.array([[1.0, 0.23]])                 # inside the 0.5 m strip, outside the 0.43 m one
    assert front_distance(post, strip_width(B, ROBOT), ROBOT.radius, 3.0) < 1.0
    assert front_distance(post, strip_width(B, robot), robot.radius, 3.0) == 3.0



def test_the_clearance_law_slows_the_robot_where_it_is_tight():
    """From max_linear at clearance_full down to clearance_speed (m/s) at clearance_stop, linear between;
    a robot no faster than clearance_speed is not slowed (the paper robot at the defaults), a 2 m/s one
    is slowed to it."""
    from services.behavior.modules.common import drive_to
    law = B.model_copy(update={"clearance_speed": 0.2})
    free = drive_to((1.0, 0.0), 5.0, 1.0, law, ROBOT).linear
    assert free == pytest.approx(ROBOT.max_linear)
    assert drive_to((1.0, 0.0), 5.0, law.clearance_stop, law, ROBOT).linear == pytest.approx(0.2)
    half = (law.clearance_stop + law.clearance_full) / 2
    assert drive_to((1.0, 0.0), 5.0, half, law, ROBOT).linear == pytest.approx((0.2 + free) / 2)
    assert B.clearance_speed >= ROBOT.max_linear
    assert drive_to((1.0, 0.0), 5.0, 0.0, B, ROBOT).linear == pytest.approx(free)
    fast = ROBOT.model_copy(update={"max_linear": 2.0})
    assert drive_to((1.0, 0.0), 5.0, 0.0, B, fast).linear == pytest.approx(B.clearance_speed)
    assert drive_to((1.0, 0.0), 5.0, B.clearance_full, B, fast).linear == pytest.approx(2.0)

def test_the_speed_lets_a_slow_braking_base_stop_within_the_front_distance():
    """A base that brakes at 0.3 m/s^2 (the Pioneer 3-DX's ARCOS default) 1 m from a wall is held to the
    speed from which it stops there after reaction_time; the paper robot and the Jackal, which brake hard
    enough for the motion law's own slowing, are never held by it (the same commands with the cap off)."""
    from services.behavior.modules.common import braking_speed, drive_to
    cfg = load_config(overrides=["robot.profile=pioneer3dx"])
    b, robot = cfg.behavior, cfg.robot
    front = 1.0 + b.stop_distance
    v = drive_to((1.0, 0.0), front, 1.0, b, robot).linear
    assert v == pytest.approx(braking_speed(1.0, b.reaction_time, robot.max_linear_accel)) and v < 0.75
    # from v: reaction_time at v, then braking at max_linear_accel, ends at the stop distance
    assert v * b.reaction_time + v * v / (2 * robot.max_linear_accel) == pytest.approx(1.0)
    assert drive_to((1.0, 0.0), front, 1.0, b.model_copy(update={"reaction_time": 0.0}), robot).linear > v
    for profile in ("paper", "jackal"):
        c = load_config(overrides=[f"robot.profile={profile}"])
        off = c.behavior.model_copy(update={"reaction_time": 0.0})
        for f in np.linspace(0.0, 3.0, 301):
            for clearance in (0.0, 0.1, 1.0):
                on_ = drive_to((1.0, 0.2), f, clearance, c.behavior, c.robot).linear
                # with no reaction time and no braking limit at all the law is the same
                free = drive_to((1.0, 0.2), f, clearance, off, c.robot.model_copy(update={"max_linear_accel": 1e9}))
                assert on_ == free.linear, (profile, f, clearance)


def test_a_footprint_turns_on_the_spot_the_way_its_corners_have_room_for():
    """Jackal-sized box (corners 0.333 m out): a post at (-0.30, -0.10), inside the turning circle behind
    its right rear corner, blocks turning clockwise (that corner swings into it) but not anticlockwise,
    for a base that stops its turn at once; posts on both sides, or beside every corner, block both ways;
    a circle, or a post beyond the corners, changes nothing. At 3 rad/s^2 the base needs 0.67 s to stop a 2 rad/s turn: the
    check covers it (0.97 s, 111 deg, and the rear-left corner swings into the post the other way round),
    so the box, which cannot stop 2 rad/s within turn_check, turns at half the rate (1 rad/s, 0.63 s,
    36 deg), the asked way where that is clear."""
    from services.behavior.modules.common import safe_turn
    robot = ROBOT.model_copy(update={"footprint": JACKAL})
    instant = robot.model_copy(update={"max_angular_accel": 1e6})
    post = np.array([[-0.30, -0.10]])
    assert safe_turn(post, -2.0, B, instant) == 2.0
    assert safe_turn(post, 2.0, B, instant) == 2.0
    assert safe_turn(post, -2.0, B, robot) == 1.0
    assert safe_turn(post, 2.0, B, robot) == 1.0
    assert safe_turn(np.array([[-0.30, 0.10]]), -2.0, B, robot) == -1.0
    # a base that stops a 2 rad/s turn within turn_check (7 rad/s^2: 0.29 s) turns at 2 rad/s or not at
    # all: 0.59 s of it, 67 deg, meets the post either way
    assert safe_turn(post, -2.0, B, robot.model_copy(update={"max_angular_accel": 7.0})) == 0.0
    both = np.array([[-0.30, -0.10], [0.30, -0.10]])
    assert safe_turn(both, 2.0, B, instant) == 0.0 and safe_turn(both, -2.0, B, instant) == 0.0
    assert safe_turn(both, 2.0, B, robot) == 0.0
    corners = np.array([[0.32 * math.cos(math.radians(a)), 0.32 * math.sin(math.radians(a))]
                        for c in (40, 140, 220, 320) for a in (c - 5, c + 5)])     # 5 deg beside each corner
    assert safe_turn(corners, 2.0, B, instant) == 0.0 and safe_turn(corners, -2.0, B, instant) == 0.0
    assert safe_turn(post, -2.0, B, ROBOT) == -2.0
    assert safe_turn(np.array([[-0.36, -0.10]]), -2.0, B, robot) == -2.0
    assert safe_turn(post, -2.0, B.model_copy(update={"turn_check": 0.05}), instant) == -2.0
    # still spinning anticlockwise at 1.5 rad/s, the rear-left corner swings on 22 deg while the turn
    # reverses, into a post 10 deg ahead of it: no turn is clear, though standing the clockwise one is
    ahead = np.array([[0.32 * math.cos(math.radians(150)), 0.32 * math.sin(math.radians(150))]])
    assert safe_turn(ahead, -1.0, B, robot, (0.0, 0.0)) == -1.0 and safe_turn(ahead, -1.0, B, robot, (0.0, 1.5)) == 0.0


def test_the_core_says_which_turn_on_the_spot_it_took_instead():
    """The goal to the right of the Jackal-sized box at the paper robot's 1.5 rad/s and 3 rad/s^2: with a
    post behind its right rear corner it turns the other way, with one behind its left rear corner the
    asked way at half the rate (each at the rate whose stop it can afford), and the reason says which."""
    robot = ROBOT.model_copy(update={"footprint": JACKAL})
    for post, w, said in (((-0.30, -0.10), 0.75, "turning the other way round"),
                          ((-0.30, 0.10), -0.75, "turning at -0.75 rad/s (room to stop the turn)")):
        core = BehaviorCore(CFG.model_copy(update={"robot": robot}))
        core.set_goal((0.0, -3.0, 0.0), 0.3, "right")
        d = core.step(0.0, (0.0, 0.0, 0.0), np.array([post]), CELL)
        assert (d.linear, d.angular) == (0.0, w) and d.reason.startswith(said), d.reason


def test_a_rolling_base_checks_the_turn_it_will_really_make():
    """The Pioneer at 0.5 m/s, told to turn on the spot, brakes at 0.3 m/s^2 while it turns: it rolls
    0.42 m first. A wall across its way 0.3 m beyond its front edge is out of reach of its corners turning
    on the spot (nothing within 0.33 m: it turns as asked) but not of the base that is still rolling (no
    turn either way); standing, or with the wall beyond the rolling distance, it turns."""
    from services.behavior.modules.common import safe_turn
    cfg = load_config(overrides=["robot.profile=pioneer3dx"])
    b, robot = cfg.behavior, cfg.robot
    front = max(x for x, _ in robot.footprint)
    wall = lambda gap: np.column_stack([np.full(25, front + gap), np.linspace(-0.6, 0.6, 25)])   # noqa: E731
    rolled = 0.5 ** 2 / (2 * robot.max_linear_accel)
    assert safe_turn(wall(0.3), 2.0, b, robot) == 2.0
    assert safe_turn(wall(0.3), 2.0, b, robot, start=(0.5, 0.0)) == 0.0
    assert safe_turn(wall(0.3), 2.0, b, robot, start=(0.0, 0.0)) == 2.0
    assert safe_turn(wall(rolled - 0.03), 2.0, b, robot, start=(0.5, 0.0)) == 0.0
    assert safe_turn(wall(rolled + b.min_margin + 0.03), 2.0, b, robot, start=(0.5, 0.0)) == 2.0


def test_a_rolling_base_does_not_swing_into_a_door_it_cannot_brake_for():
    """The Pioneer at 1 m/s in a 1.2 m corridor passes a 0.9 m door on its left, the target through it.
    Taken as obeying at once, the turn toward the door is clear; rolled out from 1 m/s at its 0.3 m/s^2
    and 1.75 rad/s^2 it swings into the far jamb. With the measured start it drives on straight (and can
    stop after the horizon: the rollout braking to a stop stays clear); a base that brakes at 20 m/s^2
    from the same start turns toward the door."""
    from navlib.footprint import rollout
    from services.behavior.modules.common import check_polygon, front_distance, nearest_clearance, steer, \
        strip_width
    cfg = load_config(overrides=["robot.profile=pioneer3dx"])
    b, robot = cfg.behavior, cfg.robot

    def wall(x0, x1, y0, y1, n):
        return np.column_stack([np.linspace(x0, x1, n), np.linspace(y0, y1, n)])
    pts = np.vstack([wall(-1, 1.3, 0.6, 0.6, 40), wall(2.2, 4, 0.6, 0.6, 40), wall(1.3, 1.3, 0.6, 2.0, 20),
                     wall(2.2, 2.2, 0.6, 2.0, 20), wall(-1, 4, -0.6, -0.6, 80)])
    front = front_distance(pts, strip_width(b, robot), robot.radius, 3.0)
    clearance = nearest_clearance(pts, robot.radius)
    start, accel = (1.0, 0.0), (robot.max_linear_accel, robot.max_angular_accel)
    poly = check_polygon(pts, b, robot)
    instant = steer((1.5, 1.2), front, clearance, pts, b, robot)
    assert instant.angular > 0.0
    assert rollout(poly, pts, instant.linear, instant.angular, 3.0, 1, start, accel)[0] is not None
    rolling = steer((1.5, 1.2), front, clearance, pts, b, robot, start=start)
    assert rolling.linear > 0.0 and rolling.angular == 0.0
    assert rollout(poly, pts, rolling.linear, rolling.angular, 10.0, 1, start, accel, brake_after=1.0)[0] is None
    hard = robot.model_copy(update={"max_linear_accel": 20.0})
    assert steer((1.5, 1.2), front, clearance, pts, b, hard, start=start).angular > 0.0


def test_a_footprint_that_cannot_turn_on_the_spot_stops_instead():
    """The goal to the right, posts 0.31 m out to the left at 25 and 155 deg (off the path): turning
    right would swing the Jackal-sized box's front-left corner (40 deg, 0.333 m) into one, turning left its
    rear-left corner (140 deg) into the other. It does not spin: it stops and says why; the 0.5 m circle
    turns as before."""
    robot = ROBOT.model_copy(update={"footprint": JACKAL})
    posts = np.array([[0.31 * math.cos(math.radians(a)), 0.31 * math.sin(math.radians(a))] for a in (25, 155)])
    core = BehaviorCore(CFG.model_copy(update={"robot": robot}))
    core.set_goal((0.0, -3.0, 0.0), 0.3, "right")
    d = core.step(0.0, (0.0, 0.0, 0.0), posts, CELL)
    assert d.module == Module.GTM, d.reason
    assert (d.linear, d.angular) == (0.0, 0.0) and "no room to turn on the spot" in d.reason
    core = BehaviorCore(CFG)
    core.set_goal((0.0, -3.0, 0.0), 0.3, "right")
    d = core.step(0.0, (0.0, 0.0, 0.0), posts * (0.26 / 0.31), CELL)
    assert d.module == Module.GTM and d.linear == 0.0 and d.angular < 0.0


def test_a_point_at_the_side_ahead_of_the_axle_is_escaped_by_the_least_turn_away_from_it():
    """The 0.5 m robot touching a door jamb at its left, just ahead of its axle (MRPB office01add_2's
    wedge): straight ahead presses into it, so v = 0 whatever the target. The least turn that frees the
    way is 15 deg to the right (the jamb point goes behind the axle at atan(0.06 / 0.24) = 14 deg), in 5
    deg steps; with a wall across 0.28 m ahead of every such heading there is none (escape_front 0.3 m),
    and with escape_front 0.25 m there is again."""
    from services.behavior.modules.common import escape_turn, front_distance, strip_width
    jamb = np.array([[0.06, 0.24], [0.0, 0.25], [-0.1, 0.25], [-0.2, 0.25]])
    assert front_distance(jamb, strip_width(B, ROBOT), ROBOT.radius, 3.0) <= B.stop_distance
    assert escape_turn(jamb, (1.0, 0.0), B, ROBOT) == pytest.approx(math.radians(-15))
    assert escape_turn(jamb, (1.0, 0.3), B, ROBOT) == pytest.approx(math.radians(-15))    # target left: still
    mirror = jamb * [1, -1]
    assert escape_turn(mirror, (1.0, 0.0), B, ROBOT) == pytest.approx(math.radians(15))
    bearings = np.radians(np.linspace(-80, 80, 161))
    across = np.column_stack((np.cos(bearings), np.sin(bearings))) * (ROBOT.radius + 0.28)
    assert escape_turn(np.vstack((jamb, across)), (1.0, 0.0), B, ROBOT) is None
    assert escape_turn(np.vstack((jamb, across)), (1.0, 0.0), B.model_copy(update={"escape_front": 0.25}),
                       ROBOT) is not None


def test_blocked_at_the_side_the_core_turns_away_instead_of_standing_still():
    """The same jamb in a whole decision: the robot stands (v = 0) and turns clockwise, saying why."""
    core = BehaviorCore(CFG)
    pose = (0.0, 0.0, 0.0)
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    jamb = np.array([[0.06, 0.24], [0.0, 0.25], [-0.1, 0.25], [-0.2, 0.25]])
    d = steps(core, pose, jamb, 3)[-1]
    assert d.linear == 0.0 and d.angular < 0.0 and "blocked at the side" in d.reason
    # A polygon does not escape so, though a turn would free its strip: stopped at stop_distance it has a
    # point at its front edge, and turning away advances that half of the edge into it.
    from services.behavior.modules.common import escape_turn, front_distance, safe_turn, strip_width
    jackal = load_config(overrides=["robot.profile=jackal"])
    edge = np.array([[0.27, 0.12]])
    assert front_distance(edge, strip_width(jackal.behavior, jackal.robot), jackal.robot.radius, 3.0) \
        <= jackal.behavior.stop_distance
    turn = escape_turn(edge, (1.0, 0.0), jackal.behavior, jackal.robot)
    assert turn is not None and turn < 0.0
    assert safe_turn(edge, -1.0, jackal.behavior, jackal.robot) == 1.0      # right is blocked, left is not
    box = BehaviorCore(jackal)
    box.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    assert all("blocked at the side" not in d.reason for d in steps(box, pose, edge, 3))


@pytest.mark.parametrize("pole, target, changed", [((0.6, 0.30), (1.0, 0.5), True), ((0.6, 0.30), (1.0, -0.5), False),
                                                   ((0.6, -0.30), (1.0, -0.5), True), ((0.6, 0.30), (1.0, 0.0), False),
                                                   ((0.5, 0.225), (1.0, 0.5), True)])
def test_a_box_turns_less_or_slows_for_a_pole_its_corner_would_swing_into(pole, target, changed):
    """A pole ahead and to the side is outside the Jackal's 0.43 m strip, so the straight front distance is
    clear; turning toward that side, the arc swings the box's front corner into it: the robot turns less
    (half the law's w clears the pole 0.6 m ahead, 0.30 m aside), or, where no lesser turn clears it
    either (0.5 m ahead, 0.225 m aside: within the footprint grown by min_margin, so straight on meets it
    too), keeps w and slows to the arc's free length. Turning away, or straight on, changes
    nothing; nor does it for the 0.5 m circle (its strip is what it sweeps)."""
    from services.behavior.modules.common import arc_front, drive_to, front_distance, steer, strip_width
    jackal = load_config(overrides=["robot.profile=jackal"])
    b, r = jackal.behavior, jackal.robot
    pts = np.array([pole])
    front = front_distance(pts, strip_width(b, r), r.radius, 3.0)
    assert front == 3.0
    law, arc = drive_to(target, front, 1.0, b, r), steer(target, front, 1.0, pts, b, r)
    if not changed:
        assert arc == law
    elif pole[0] > 0.5:
        assert arc.linear == law.linear and arc.angular == pytest.approx(0.5 * law.angular)
        assert arc_front(pts, law.linear, law.angular, b.slow_distance, b, r) < b.slow_distance
    else:
        assert arc.angular == law.angular and 0.0 <= arc.linear < 0.5 * law.linear
    circle = CFG.robot
    assert steer(target, front, 1.0, pts, B, circle) == drive_to(target, front, 1.0, B, circle)


def test_a_box_beside_a_wall_drives_on_before_it_turns_away_from_it():
    """BARN train world 73's stop: the Jackal's box 2.5 cm from a wall at its right, its target 36 deg to
    the left. Turning left on the spot or on the law's arc swings its rear right corner into the wall; it
    drives straight on (w 0) at the law's v instead of standing."""
    from services.behavior.modules.common import (arc_front, drive_to, front_distance, nearest_clearance, safe_turn,
                                                  steer, strip_width)
    jackal = load_config(overrides=["robot.profile=jackal"])
    b, r = jackal.behavior, jackal.robot
    pts = wall(-1.0, -0.26, 1.5, -0.26)
    target = (0.48, 0.35)
    front = front_distance(pts, strip_width(b, r), r.radius, 3.0)
    clearance = nearest_clearance(pts, r.radius)
    law = drive_to(target, front, clearance, b, r)
    assert law.linear > 0.0 and law.angular > 0.0
    assert safe_turn(pts, law.angular, b, r) != law.angular
    assert arc_front(pts, law.linear, law.angular, b.slow_distance, b, r) < 0.1
    c = steer(target, front, clearance, pts, b, r)
    assert c.linear == law.linear and 0.0 <= c.angular < law.angular


def test_a_point_already_inside_the_margin_does_not_freeze_the_box():
    """BARN's stand: the Jackal's box with a wall 0.222 m to its right (outside its body, 0.215 m, inside
    its footprint grown by min_margin), its target ahead and 16 deg to the right. Rolled out with the
    grown polygon every arc touches at once, and it would stand for ever; with a point inside the margin
    the checks roll the bare footprint: it drives on along the wall, and it may back up along it. Clear of
    the margin, the grown polygon is kept."""
    from services.behavior.modules.common import backoff_room, check_polygon, front_distance, steer, strip_width
    from navlib.footprint import grown
    jackal = load_config(overrides=["robot.profile=jackal"])
    b, r = jackal.behavior, jackal.robot
    beside = wall(-0.6, -0.222, 0.8, -0.222)
    assert np.array_equal(check_polygon(beside, b, r), np.asarray(r.footprint_polygon()))
    off = wall(-0.6, -0.25, 0.8, -0.25)
    assert np.allclose(check_polygon(off, b, r), grown(np.asarray(r.footprint_polygon()), b.min_margin))
    front = front_distance(beside, strip_width(b, r), r.radius, 3.0)
    c = steer((0.41, -0.12), front, 0.0, beside, b, r)
    assert c.linear > 0.0 and c.angular >= -1e-9                   # on along the wall, not into it
    assert backoff_room(beside, b.backoff_distance, b, r) == b.backoff_distance


def test_the_arc_a_box_is_given_leaves_it_room_to_brake():
    """Random poles and targets: whenever steer lets the Jackal's box move on an arc, its footprint grown by
    min_margin stays clear along that arc for the reaction and braking distance beyond stop_distance (what
    the law keeps on the straight line)."""
    from services.behavior.modules.common import arc_front, front_distance, steer, strip_width
    jackal = load_config(overrides=["robot.profile=jackal"])
    b, r = jackal.behavior, jackal.robot
    rng = np.random.default_rng(7)
    moved = 0
    for _ in range(300):
        pts = rng.uniform([-1.0, -1.5], [2.5, 1.5], size=(rng.integers(1, 12), 2))
        pts = pts[np.hypot(pts[:, 0], pts[:, 1]) > r.radius + b.min_margin + 0.01]
        if len(pts) == 0:
            continue
        target = (1.0, float(rng.uniform(-1.0, 1.0)))
        front = front_distance(pts, strip_width(b, r), r.radius, 3.0)
        c = steer(target, front, 10.0, pts, b, r)
        if c.linear <= 0.0 or c.angular == 0.0:
            continue
        moved += 1
        need = b.stop_distance + c.linear * b.reaction_time + c.linear ** 2 / (2.0 * r.max_linear_accel)
        assert arc_front(pts, c.linear, c.angular, need, b, r) >= need - 1e-9, (pts, target, c)
    assert moved > 50


def test_a_box_too_fast_to_stop_short_of_a_pole_brakes_round_it():
    """The Pioneer rolling at 0.5 m/s needs 0.42 m to brake (0.3 m/s^2): a pole 0.38 m ahead of its nose,
    left of its centre line, is hit braking straight, so it brakes turning right (a pole on the right:
    left) at a rate whose rollout clears it; braking straight short of a pole 1 m on, a base standing, a
    circle robot and a wall across the whole way are left to the command."""
    from navlib.footprint import collision_time
    from services.behavior.modules.common import STOP, check_polygon, evade
    cfg = load_config(overrides=["robot.profile=pioneer3dx"])
    b, r = cfg.behavior, cfg.robot
    nose = max(x for x, _ in r.footprint_polygon())
    start, accel = (0.5, 0.0), (r.max_linear_accel, r.max_angular_accel)
    for side in (1.0, -1.0):
        pole = wall(nose + 0.38, side * 0.15, nose + 0.38, side * 0.21, 0.01)
        c = evade(pole, STOP, b, r, start)
        assert c is not None and c.linear == 0.0 and c.angular * side < 0.0, (side, c)
        poly = check_polygon(pole, b, r)
        assert collision_time(poly, pole, 0.0, 0.0, 2.0, 1, start, accel) is not None    # straight: a hit
        assert collision_time(poly, pole, 0.0, c.angular, 2.0, 1, start, accel) is None  # the turn: clear
    pole = wall(nose + 0.38, 0.15, nose + 0.38, 0.21, 0.01)
    assert evade(pole + [0.7, 0.0], STOP, b, r, start) is None      # braking straight stops short
    assert evade(pole, STOP, b, r, (0.0, 0.0)) is None              # standing: nothing to evade
    assert evade(pole, STOP, CFG.behavior, CFG.robot, start) is None     # a circle: the law's braking
    across = wall(nose + 0.38, -3.0, nose + 0.38, 3.0, 0.02)
    assert evade(across, STOP, b, r, start) is None                 # no turn clears: brake as hard as it can
