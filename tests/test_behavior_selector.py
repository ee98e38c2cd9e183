"""The selector's transition table, its debounce and damper, the progress monitor, and every transition
of the table driven through BehaviorCore on synthetic local maps."""

import itertools
import math
import typing
from pathlib import Path

import numpy as np
import pytest

from schemas import Module, NavState
from services.behavior import BehaviorCore
from services.behavior.controller import CONTROLLERS
from services.behavior.modules import selector
from services.behavior.modules.progress import LoopDetector, ProgressMonitor
from services.behavior.modules.selector import (TRANSITIONS, Debounce, IllegalTransition, Observation,
                                                OscillationDamper, check_transition, select)
from services.runtime import load_config
from services.runtime.config import BehaviorConfig

from test_behavior_core import FakePlanner, box, dead_end, steps, wall

CFG = load_config()
B, ROBOT = CFG.behavior, CFG.robot
CELL = CFG.local_map.resolution
DOC = Path(__file__).resolve().parents[1] / "docs" / "behavior.md"
H = B.hysteresis_cycles


def all_observations():
    for bits in itertools.product((False, True), repeat=6):
        yield Observation(*bits)


# --- the table as data -------------------------------------------------------------------------------
def test_every_row_is_the_first_match_for_some_observation_from_each_of_its_sources():
    for row in TRANSITIONS:
        for source in row.sources:
            assert any(select(source, o) is row for o in all_observations()), (row, source)


def test_illegal_transitions_raise_and_staying_is_legal():
    check_transition(Module.FSTM, Module.CFM)
    check_transition(Module.CFM, Module.CFM)
    for source, dest in [(Module.PRM, Module.CFM), (Module.GTM, Module.WM), (Module.IDLE, Module.CFM),
                         (Module.FSTM, Module.WM), (Module.WM, Module.CFM)]:
        with pytest.raises(IllegalTransition):
            check_transition(source, dest)


def test_the_docs_render_the_same_table():
    assert selector.render_table() in DOC.read_text()


def test_the_controller_names_come_from_one_registry():
    assert tuple(CONTROLLERS) == typing.get_args(BehaviorConfig.model_fields["controller"].annotation)
    from services.behavior import service
    src = Path(service.__file__).read_text()
    assert "choices=tuple(CONTROLLERS)" in src and "kang2008" not in src.split("def main")[1]


def test_debounce_counts_consecutive_wants():
    d = Debounce(3)
    assert [d.want(Module.FSTM) for _ in range(3)] == [False, False, True]
    d.reset()
    assert not d.want(Module.FSTM) and not d.want(Module.PRM) and not d.want(Module.FSTM)


def test_oscillation_damper_multiplies_the_debounce_after_too_many_switches():
    d = OscillationDamper(switches=3, window=10.0, factor=3)
    assert [d.record(t) for t in (0.0, 1.0, 2.0)] == [False, False, False]
    assert d.cycles(2.5, 2) == 2
    assert d.record(3.0) and d.cycles(3.5, 2) == 6 and d.cycles(13.1, 2) == 2
    spaced = OscillationDamper(switches=3, window=10.0, factor=3)
    assert not any(spaced.record(t) for t in (0.0, 11.0, 22.0, 33.0, 44.0))


def test_progress_monitor_fires_after_progress_time_without_progress_distance():
    m = ProgressMonitor(time=5.0, distance=0.3)
    m.update(0.0, (10.0,))
    assert not m.update(4.9, (9.8,)) and not m.stalled(4.9)
    assert m.stalled(5.0)
    assert m.update(5.1, (9.69,)) and not m.stalled(10.0) and m.stalled(10.1)


# --- every transition through the core --------------------------------------------------------------
def corridor_core():
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.3, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.3), np.zeros(61))), "g")
    return core


CORRIDOR = np.vstack((wall(-2.0, 0.42, 4.0, 0.42), wall(-2.0, -0.28, 4.0, -0.28)))     # 0.7 m


def test_cfm_back_to_fstm_when_the_passage_ends():
    core = corridor_core()
    assert steps(core, (0.0, 0.0, 0.0), CORRIDOR, 10)[-1].module == Module.CFM
    # the corridor's walls end beside the robot; an obstacle ahead still blocks the plan: FSTM (E1)
    open_ahead = box(1.6, 0.1, 2.0, 0.6)
    ds = steps(core, (0.0, 0.0, 0.0), open_ahead, H, t0=2.0)
    assert [d.module for d in ds] == [Module.CFM] * (H - 1) + [Module.FSTM]
    assert ds[-1].event == "E1" and ds[-1].previous == Module.CFM


def test_prm_back_to_gtm_when_the_detour_is_clear():
    detour = np.array([[2.0, 1.0, 0.0], [0.0, 1.0, 0.0], [0.0, 5.0, 0.0], [2.0, 5.0, 0.0]])
    core = BehaviorCore(CFG, replanner=FakePlanner(detour))
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    ds = steps(core, pose, dead_end(), H + 1)
    assert ds[-1].module == Module.PRM
    facing_detour = (2.0, 1.0, math.pi)          # turned toward the detour's first leg: nothing in front
    ds = steps(core, facing_detour, np.empty((0, 2)), H, t0=1.0)
    assert ds[-1].module == Module.GTM and ds[-1].event == "E5" and ds[-1].previous == Module.PRM
    assert ds[-1].distance_left == pytest.approx(2.0 + 4.0 + 2.0, abs=0.05)     # along the detour


def test_wm_to_fstm_when_a_gap_opens():
    core = BehaviorCore(CFG, replanner=FakePlanner(None))
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    assert steps(core, pose, dead_end(), H + 3)[-1].module == Module.WM
    door = np.vstack((dead_end()[:2 * len(wall(-0.5, 1.5, 1.5, 1.5))], wall(1.5, -1.5, 1.5, 0.35),
                      wall(1.5, 1.25, 1.5, 1.5)))                # a 0.9 m door opens left of the path
    ds = steps(core, pose, door, H, t0=5.0)
    assert [d.module for d in ds] == [Module.WM] * (H - 1) + [Module.FSTM]
    assert ds[-1].event == "E1" and ds[-1].previous == Module.WM and ds[-1].linear >= 0.0


def test_prm_replans_at_most_once_per_wait_retry():
    planner = FakePlanner(np.array([[2.0, 1.0, 0.0], [2.0, 5.0, 0.0]]))      # a "detour" through the wall
    core = BehaviorCore(CFG, replanner=planner)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    pose = (2.0, 1.0, math.pi / 2)
    ds = steps(core, pose, dead_end(), 40)                                     # 4 s in PRM, path blocked
    assert all(d.module == Module.PRM for d in ds[H:])
    assert len(planner.requests) == pytest.approx(1 + (40 - H) * 0.1 / B.wait_retry, abs=1)
    assert sum("replanned" in d.reason for d in ds) == len(planner.requests) - 1


def test_a_gap_from_idle_enters_fstm_and_no_gap_enters_prm_at_once():
    core = BehaviorCore(CFG, replanner=FakePlanner(None))
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    d = core.step(0.0, (0.0, 0.0, 0.0), box(1.0, -0.3, 1.4, 0.3), CELL)
    assert (d.module, d.event, d.previous) == (Module.FSTM, "E1", Module.IDLE)
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g2")
    d = core.step(1.0, (2.0, 1.0, math.pi / 2), dead_end(), CELL)
    assert (d.module, d.event, d.previous) == (Module.PRM, "E3", Module.IDLE)


@pytest.mark.parametrize("distance, enters", [(1.95 + ROBOT.radius, True), (2.05 + ROBOT.radius, False)])
def test_fstm_starts_on_an_obstacle_on_the_path_closer_than_front_trigger(distance, enters):
    """The paper's 2 m (from the robot's edge): an obstacle on the path 1.95 m away starts FSTM, one 2.05 m
    away does not."""
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    steps(core, (0.0, 0.0, 0.0), np.empty((0, 2)), 1)
    ds = steps(core, (0.0, 0.0, 0.0), box(distance, -0.3, distance + 0.4, 0.3), H + 1, t0=1.0)
    assert (ds[-1].module == Module.FSTM) == enters, ds[-1].reason


def test_fstm_starts_on_a_front_obstacle_even_when_the_path_turns_away():
    """"If a front obstacle is closer than 2 m": the plan turns left before the box ahead, so the path is
    clear, but the box is 1.5 m in front: FSTM (with trigger_on_front) takes over; without, GTM keeps it."""
    on = CFG.model_copy(update={"behavior": B.model_copy(update={"trigger_on_front": True})})
    core = BehaviorCore(on)
    core.set_goal((0.0, 4.0, 0.0), 0.3, "g")
    core.set_plan(np.array([[0.0, 0.0, 0.0], [0.0, 4.0, 0.0]]), "g")
    ds = steps(core, (0.0, 0.0, 0.0), box(1.5, -0.3, 1.9, 0.3), H + 1)
    assert ds[-1].module == Module.FSTM and "in front" in ds[-1].reason
    off = CFG.model_copy(update={"behavior": B.model_copy(update={"trigger_on_front": False})})
    core = BehaviorCore(off)
    core.set_goal((0.0, 4.0, 0.0), 0.3, "g")
    core.set_plan(np.array([[0.0, 0.0, 0.0], [0.0, 4.0, 0.0]]), "g")
    assert steps(core, (0.0, 0.0, 0.0), box(1.5, -0.3, 1.9, 0.3), H + 1)[-1].module == Module.GTM


def test_a_stall_runs_the_recovery_steps_then_fails_the_goal_before_the_time_limit():
    """A robot that does not move (wheels stuck: its pose never changes) on a clear path: after
    progress_time it turns on the spot, after 2 x it registers the front and replans (PRM; the planner
    finds nothing: WM), after 4 x the goal is FAILED with the reason and the robot stops."""
    planner = FakePlanner(None)
    core = BehaviorCore(CFG, replanner=planner)
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    dt, n = 0.5, int(4 * B.progress_time / 0.5) + 4
    ds = steps(core, (0.0, 0.0, 0.0), np.empty((0, 2)), n, dt=dt)
    turning = [k for k, d in enumerate(ds) if "recovery: turning" in d.reason]
    assert turning and ds[turning[0]].angular != 0.0 and ds[turning[0]].linear == 0.0
    assert turning[0] * dt == pytest.approx(B.progress_time, abs=dt)
    prm = [k for k, d in enumerate(ds) if d.module == Module.PRM]
    assert prm and prm[0] * dt == pytest.approx(2 * B.progress_time, abs=dt) and ds[prm[0]].event == "E3"
    assert "no progress" in ds[prm[0]].reason and len(planner.requests) >= 1
    assert ds[prm[0] + 1].module == Module.WM
    failed = [k for k, d in enumerate(ds) if d.nav_state == NavState.FAILED]
    assert failed and failed[0] * dt == pytest.approx(4 * B.progress_time, abs=dt)
    assert "no progress toward the goal" in ds[failed[0]].reason
    assert "recovery tried: rotate, replan, replan or wait" in ds[failed[0]].reason
    assert ds[-1].nav_state == NavState.FAILED and (ds[-1].linear, ds[-1].angular) == (0.0, 0.0)
    assert all(d.linear >= 0.0 for d in ds)          # robot.min_linear 0: it never backs up


JACKAL_BOX = [(0.254, 0.215), (-0.254, 0.215), (-0.254, -0.215), (0.254, -0.215)]


@pytest.mark.parametrize("reach, turns", [(0.31, False), (0.40, True)])
def test_a_footprint_robot_turns_on_the_spot_only_with_room_for_its_corners(reach, turns):
    """Stuck on a clear path between two posts at ``reach`` from its centre, 50 and 130 deg to its left:
    the Jackal-sized box (corners 0.333 m out, at +-40 and +-140 deg) would swing its front-left corner into
    one turning left and its rear-left corner into the other turning right, so at 0.31 m it skips the
    recovery turn and replans at once (PRM at progress_time, not at twice it); at 0.40 m it turns. The
    skipped step shortens the sequence by one progress_time, and the reason says how long it was."""
    robot = CFG.robot.model_copy(update={"footprint": JACKAL_BOX})
    core = BehaviorCore(CFG.model_copy(update={"robot": robot}), replanner=FakePlanner(None))
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    posts = np.array([[reach * math.cos(math.radians(a)), reach * math.sin(math.radians(a))] for a in (50, 130)])
    dt = 0.5
    ds = steps(core, (0.0, 0.0, 0.0), posts, int(4 * B.progress_time / dt) + 4, dt=dt)
    turning = [k for k, d in enumerate(ds) if "recovery: turning" in d.reason]
    prm = [k for k, d in enumerate(ds) if d.module == Module.PRM]
    assert bool(turning) == turns
    assert prm[0] * dt == pytest.approx((2 if turns else 1) * B.progress_time, abs=dt)
    failed = [k for k, d in enumerate(ds) if d.nav_state == NavState.FAILED]
    windows = 4 if turns else 3
    assert failed and failed[0] * dt == pytest.approx(windows * B.progress_time, abs=dt)
    assert f"for {windows * B.progress_time:.0f} s" in ds[failed[0]].reason


@pytest.mark.parametrize("behind, backs", [(None, True), (0.30, False)])
def test_a_robot_that_can_reverse_first_backs_straight_up_where_the_rear_is_clear(behind, backs):
    """The Jackal-sized box, able to reverse (robot.min_linear -2 m/s, as the jackal profile), stuck between the posts that leave it no room to turn:
    at the first stall it backs straight up at backoff_speed for backoff_distance / backoff_speed (the
    pose never changes here, so the whole distance is clear all along), then replans at the next stall
    (the turn has no room). Two points 0.30 m behind its centre (0.046 m behind its rear, less than the
    0.05 m it needs with min_margin) leaves no room: it replans at once, as a robot that cannot reverse."""
    robot = CFG.robot.model_copy(update={"footprint": JACKAL_BOX, "min_linear": -2.0})
    cfg = CFG.model_copy(update={"robot": robot})
    core = BehaviorCore(cfg, replanner=FakePlanner(None))
    core.set_goal((5.0, 0.0, 0.0), 0.3, "g")
    posts = np.array([[0.31 * math.cos(math.radians(a)), 0.31 * math.sin(math.radians(a))] for a in (50, 130)])
    if behind is not None:
        posts = np.vstack((posts, [[-behind, -0.1], [-behind, 0.1]]))
    dt = 0.25
    b = cfg.behavior
    ds = steps(core, (0.0, 0.0, 0.0), posts, int(4 * b.progress_time / dt) + 4, dt=dt)
    back = [k for k, d in enumerate(ds) if d.linear < 0.0]
    prm = [k for k, d in enumerate(ds) if d.module == Module.PRM]
    assert bool(back) == backs
    if backs:
        assert back[0] * dt == pytest.approx(b.progress_time, abs=dt)
        assert all(ds[k].linear == -b.backoff_speed and ds[k].angular == 0.0 for k in back)
        assert "recovery: backing up" in ds[back[0]].reason
        assert len(back) * dt == pytest.approx(b.backoff_distance / b.backoff_speed, abs=dt)
        assert back == list(range(back[0], back[-1] + 1))
    assert prm[0] * dt == pytest.approx((2 if backs else 1) * b.progress_time, abs=dt)
    failed = [k for k, d in enumerate(ds) if d.nav_state == NavState.FAILED]
    assert failed and ("back off, replan" if backs else "recovery tried: replan") in ds[failed[0]].reason


def test_the_rear_check_never_claims_more_room_than_there_is():
    """backoff_room: a wall behind the Jackal's box at distance ``gap`` from its rear edge gives at most
    gap - min_margin of room, and no more than 2.5 cm (one rollout pose) less; nothing behind gives the
    whole distance asked for; a circle backs up by its radius."""
    from services.behavior.modules.common import backoff_room
    cfg = load_config(overrides=["robot.profile=jackal"])
    b, r = cfg.behavior, cfg.robot
    rear = -min(x for x, _ in r.footprint)
    for gap in (0.03, 0.1, 0.17, 0.3):
        room = backoff_room(wall(-rear - gap, -0.5, -rear - gap, 0.5, step=0.01), 1.0, b, r)
        assert gap - b.min_margin - 0.026 <= room <= gap - b.min_margin + 1e-9, (gap, room)
    assert backoff_room(np.empty((0, 2)), 0.25, b, r) == 0.25
    assert backoff_room(np.array([[1.0, 0.0]]), 0.25, b, r) == 0.25
    room = backoff_room(wall(-ROBOT.radius - 0.2, -0.5, -ROBOT.radius - 0.2, 0.5, step=0.01), 1.0, B, ROBOT)
    assert 0.2 - B.min_margin - 0.026 <= room <= 0.2 - B.min_margin + 1e-9


def test_waiting_neither_backs_up_nor_waits_longer_for_a_robot_that_could():
    """In WM (a dead end, no detour) the recovery's physical steps are skipped: a robot that could reverse
    never does, and its goal fails at the same stall as one that cannot, the fourth (the back-off step
    costs a waiting robot no stall)."""
    def failed_at(min_linear):
        cfg = CFG.model_copy(update={"robot": ROBOT.model_copy(update={"min_linear": min_linear})})
        core = BehaviorCore(cfg, replanner=FakePlanner(None))
        core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
        ds = steps(core, (2.0, 1.0, math.pi / 2), dead_end(), int(6 * B.progress_time / 0.5), dt=0.5)
        assert all(d.linear >= 0.0 for d in ds) and any(d.module == Module.WM for d in ds)
        return next(k for k, d in enumerate(ds) if d.nav_state == NavState.FAILED)
    assert failed_at(-0.5) == failed_at(0.0)
    assert failed_at(0.0) * 0.5 == pytest.approx(4 * B.progress_time, abs=0.5)


def test_waiting_does_not_turn_on_the_spot():
    core = BehaviorCore(CFG, replanner=FakePlanner(None))
    core.set_goal((2.0, 5.0, 0.0), 0.3, "g")
    ds = steps(core, (2.0, 1.0, math.pi / 2), dead_end(), int(3 * B.progress_time / 0.5), dt=0.5)
    assert ds[-1].module == Module.WM and all(d.angular == 0.0 for d in ds)


def test_progress_resets_the_recovery():
    core = BehaviorCore(CFG)
    core.set_goal((50.0, 0.0, 0.0), 0.3, "far")
    for k in range(int(3 * B.progress_time / 0.5)):
        d = core.step(0.5 * k, (0.2 * k, 0.0, 0.0), np.empty((0, 2)), CELL)      # 0.4 m/s of progress
        assert d.nav_state == NavState.ACTIVE and "recovery" not in d.reason


def test_a_plan_failure_before_any_plan_fails_the_goal_and_after_one_is_ignored():
    core = BehaviorCore(CFG)
    core.set_goal((3.0, 0.0, 0.0), 0.3, "g")
    assert not core.plan_failed("other", "no path")
    assert core.plan_failed("g", "no_path: goal in an obstacle")
    d = core.step(0.0, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL)
    assert d.nav_state == NavState.FAILED and "goal in an obstacle" in d.reason and d.linear == 0.0
    core.set_goal((3.0, 0.0, 0.0), 0.3, "g2")
    assert core.set_plan(np.array([[0.0, 0.0, 0.0], [3.0, 0.0, 0.0]]), "g2")
    assert not core.plan_failed("g2", "no_path")
    assert core.step(0.1, (0.0, 0.0, 0.0), np.empty((0, 2)), CELL).nav_state == NavState.ACTIVE


def test_oscillating_obstacle_is_damped():
    """An obstacle on the path that appears for H cycles and vanishes for H cycles would switch FSTM <->
    GTM every H cycles; after oscillation_switches switches the debounce triples and the switching stops:
    GTM -> FSTM is not debounced (row 8), so FSTM takes over once more and then holds, the way back to
    GTM now wanting 3 H clear cycles in a row."""
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.0, 0.0), 0.3, "g")
    near = box(1.5, -0.3, 1.9, 0.3)
    ds = [core.step(0.1 * k, (0.0, 0.0, 0.0), near if (k // H) % 2 else np.empty((0, 2)), CELL)
          for k in range(12 * H)]
    switches = [k for k, d in enumerate(ds) if d.event]
    assert len(switches) == B.oscillation_switches + 2               # IDLE -> GTM counts; then damped
    assert "oscillating" in ds[switches[-2]].reason and ds[switches[-2]].module == Module.GTM
    assert ds[switches[-1]].event == "E1" and all(d.module == Module.FSTM for d in ds[switches[-1]:])


def test_gtm_centres_in_a_narrow_passage_through_cfm_and_returns_when_it_ends():
    """cfm_on_path: a clear plan along a 0.7 m corridor 0.05 m off its centre line; the lateral points are
    within cfm_threshold, so CFM (E2) takes over from GTM and steers to the centre line; past the corridor,
    GTM (E5) again. Without cfm_on_path GTM keeps it."""
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.02, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.02), np.zeros(61))), "g")
    ds = steps(core, (0.0, 0.0, 0.0), CORRIDOR, H + 1)                          # IDLE -> GTM first
    assert [d.module for d in ds] == [Module.GTM] * H + [Module.CFM] and ds[-1].event == "E2"
    assert "narrow passage 0.70 m" in ds[-1].reason
    assert ds[-1].subgoal[1] == pytest.approx(0.07, abs=0.02)                  # the centre line
    ds = steps(core, (0.0, 0.0, 0.0), np.empty((0, 2)), H, t0=1.0)
    assert ds[-1].module == Module.GTM and ds[-1].event == "E5" and ds[-1].previous == Module.CFM
    off = CFG.model_copy(update={"behavior": B.model_copy(update={"cfm_on_path": False})})
    core = BehaviorCore(off)
    core.set_goal((6.0, 0.02, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.02), np.zeros(61))), "g")
    assert all(d.module == Module.GTM for d in steps(core, (0.0, 0.0, 0.0), CORRIDOR, 2 * H))


def test_cfm_holds_on_a_clear_path_with_its_release_margin():
    """Once in CFM on a clear path, lateral points up to cfm_threshold + cfm_release keep it there; a robot
    just as far from the walls that is not yet in CFM stays in GTM."""
    wide = np.vstack((wall(-2.0, 0.5, 4.0, 0.5), wall(-2.0, -0.48, 4.0, -0.48)))    # 0.98 m, 0.48 m right
    assert B.cfm_threshold < 0.48 < B.cfm_threshold + B.cfm_release
    core = BehaviorCore(CFG)
    core.set_goal((6.0, 0.01, 0.0), 0.3, "g")
    core.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.01), np.zeros(61))), "g")
    assert steps(core, (0.0, 0.0, 0.0), CORRIDOR, H + 1)[-1].module == Module.CFM
    assert all(d.module == Module.CFM for d in steps(core, (0.0, 0.0, 0.0), wide, 2 * H, t0=1.0))
    fresh = BehaviorCore(CFG)
    fresh.set_goal((6.0, 0.01, 0.0), 0.3, "g")
    fresh.set_plan(np.column_stack((np.linspace(0, 6, 61), np.full(61, 0.01), np.zeros(61))), "g")
    assert all(d.module == Module.GTM for d in steps(fresh, (0.0, 0.0, 0.0), wide, 2 * H))


def test_a_path_that_leads_away_from_the_goal_first_is_progress():
    """A corridor that turns back (a maze, a loop track): the robot follows the plan 20 m away from a
    goal 1 m behind the wall beside it, for longer than the whole recovery sequence. The straight line to
    the goal grows all the while; along the path the robot gains every step: no recovery, no failure
    (measured in straight line, the monitor would turn, replan and fail the goal on the way)."""
    core = BehaviorCore(CFG)
    core.set_goal((0.0, 1.0, 0.0), 0.3, "g")
    path = np.array([[0.0, 0.0], [25.0, 0.0], [25.0, 1.0], [0.0, 1.0]])
    core.set_plan(np.column_stack([path, np.zeros(len(path))]), "g")
    dt = 0.5
    n = int(4 * B.progress_time / dt) + 4                      # longer than rotate, replan, wait and fail
    for k in range(n):
        x = 0.2 * k                                            # 0.4 m/s along the first leg
        d = core.step(dt * k, (x, 0.0, 0.0), np.empty((0, 2)), CELL)
        assert d.nav_state == NavState.ACTIVE and "recovery" not in d.reason, (k, d.reason)


def test_a_new_path_is_measured_from_where_the_robot_stands_on_it():
    m = ProgressMonitor(time=5.0, distance=0.3)
    m.update(0.0, (10.0, 8.0))
    assert m.update(1.0, (9.0, 8.0))                           # progress along the first path
    m.rebase(0, 14.0)                                          # a detour: 14 m left along it
    assert not m.update(2.0, (13.8, 8.0)) and m.update(3.0, (13.6, 8.0))   # measured from 14, not from 9
    assert not m.stalled(7.9) and m.stalled(8.0)               # the clock ran on from the last progress


def _lap(cx: float, cy: float, r: float, step: float = 0.1):
    n = int(2 * math.pi * r / step)
    return [(cx + r * math.cos(2 * math.pi * k / n), cy + r * math.sin(2 * math.pi * k / n)) for k in range(n)]


def test_a_loop_is_a_return_to_a_place_after_loop_travel_no_closer_to_the_goal():
    """Round a circle of 1 m radius (6.3 m a lap) with the goal 10 m off: every lap after the one where
    the straight line got its best closes a loop; one lap and then on to the goal closes one; standing
    still none; a circle shorter than loop_travel closes one only after loop_travel of driving."""
    goal = (10.0, 0.0)

    def drive(places, det):
        """The distances driven (from the start) at which loops closed."""
        best, closed, driven = math.inf, [], 0.0
        for k, (x, y) in enumerate(places):
            best = min(best, math.hypot(goal[0] - x, goal[1] - y))
            driven += math.dist(places[k - 1], (x, y)) if k else 0.0
            if det.update(x, y, best) is not None:
                closed.append(driven)
        return closed
    travel = 5.0                                                  # what docs/behavior.md gives to turn it on
    det = LoopDetector(B.loop_radius, travel, B.progress_distance)
    closed = drive(_lap(0, 0, 1.0) * 4, det)
    assert det.loops == len(closed) >= 2
    on = _lap(0, 0, 1.0) + [(1.0 + 0.1 * k, 0.0) for k in range(85)]    # one lap, then on to the goal
    assert len(drive(on, LoopDetector(B.loop_radius, travel, B.progress_distance))) == 1
    assert drive([(0.0, 0.0)] * 500, LoopDetector(B.loop_radius, travel, B.progress_distance)) == []
    small = LoopDetector(B.loop_radius, travel, B.progress_distance)
    first = drive(_lap(0, 0, 0.5) * 6, small)[0]                 # 3.1 m a lap
    assert travel <= first <= travel + 2 * math.pi * 0.5 + 0.2


def test_circling_a_block_takes_the_recovery_steps_and_fails_the_goal_though_the_path_gains():
    """A plan that goes round a 3 m block eight times before it leaves for the goal (as a robot circling
    a block it does not get into drives, each new plan leading back round): the path's measure gains every
    step, so the stall test never fires (the default). With ``loop_travel`` 5 m each loop (a lap, 12 m)
    takes the next recovery step, and the loop after the last ends the goal FAILED, naming it."""
    from services.behavior.core import RECOVERY_STEPS
    square = [(-1.5, -1.5), (1.5, -1.5), (1.5, 1.5), (-1.5, 1.5)]
    corners = square * 8 + [(-1.5, -1.5), (10.0, -1.5)]
    path = np.vstack([np.linspace(a, b, 31)[:-1] for a, b in zip(corners[:-1], corners[1:])] + [corners[-1:]])

    def circle(cfg):
        core = BehaviorCore(cfg)
        core.set_goal((10.0, -1.5), 0.3, "g")
        core.set_plan(np.column_stack([path, np.zeros(len(path))]), "g")
        steps = []
        for k, (x, y) in enumerate(path[:-1]):
            heading = math.atan2(path[k + 1][1] - y, path[k + 1][0] - x)
            d = core.step(0.25 * k, (x, y, heading), np.empty((0, 2)), CELL)
            if d.reason.startswith("recovery") and (not steps or steps[-1][0] < k - 20):
                steps.append((k, d.reason))
            if d.nav_state == NavState.FAILED:
                break
        return d, k, steps
    assert B.loop_travel == 0.0                     # off by default: the laps are path progress, no recovery
    d, k, steps = circle(CFG)
    assert d.nav_state == NavState.ACTIVE and not steps, d.reason
    on = CFG.model_copy(update={"behavior": B.model_copy(update={"loop_travel": 5.0})})
    d, k, steps = circle(on)
    loops = len(RECOVERY_STEPS)                     # the paper robot skips backing up: that loop turns
    assert d.nav_state == NavState.FAILED and d.reason.startswith(f"circling: {loops} loops"), d.reason
    assert "recovery tried: rotate, replan, replan or wait" in d.reason
    driven = 0.1 * k
    assert 12.0 * (loops - 1) < driven <= 12.0 * (loops + 1)
    assert steps and "turning on the spot" in steps[0][1]


def test_a_gain_in_straight_line_off_the_path_is_progress_too():
    m = ProgressMonitor(time=5.0, distance=0.3)
    m.update(0.0, (10.0, 8.0))
    assert not m.update(1.0, (10.2, 7.8))                      # round an obstacle: off the path, 0.2 m nearer
    assert m.update(2.0, (10.4, 7.6))                          # 0.4 m nearer the goal: progress
    assert not m.update(3.0, (10.4, 7.5)) and m.update(4.0, (9.6, 7.5))    # and along the path again