"""Issue 10: the simulator meets reality. Pure cores (services/sensor_sim/reality.py and the Simulation that
wires them), robot profiles and conditions (config), the footprint in the world, the benchmarks' own
conditions and metrics. The router-level check is tests/test_reality_stack.py."""

import math

import numpy as np
import pytest

from navlib.scenario import Scenario, load
from services.runtime.config import ConfigError, load_config, overlays
from services.sensor_sim.core import Simulation
from services.sensor_sim.reality import BaseDynamics, NoisyPose, range_noise
from zenav import benchmarks as bm
from zenav.bench import suite_cases
from zenav.metrics import mrpb_safety, mrpb_velocity_smoothness
from zenav.testing import SHARED_DATA

OPEN = Scenario.model_validate({"name": "open", "world": {"bounds": [-1, -10, 20, 10]},
                                "robot": {"start": [0, 0, 0]}, "goal": {"pose": [15, 0, 0]}})


def cfg(*items: str):
    return load_config(overrides=list(items))


def drive_10m(config, seed: int = 0) -> tuple[float, Simulation]:
    """Drive straight at 0.5 m/s until the truth has gone 10 m, stop; odometry's position error / 10 m."""
    sim = Simulation(OPEN.model_copy(update={"seed": seed}), config)
    sim.command(0.5, 0.0)
    while sim.pose[0] < 10.0:
        sim.advance(0.1)
    sim.command(0.0, 0.0)
    sim.advance(1.0)
    odom, truth = sim.odom_pose(), sim.pose
    err = math.hypot(odom[0] - truth[0], odom[1] - truth[1]) / truth[0]
    sim.close()
    return err, sim


# --- odometry --------------------------------------------------------------------------------------------
def test_odometry_is_exact_under_ideal():
    err, _ = drive_10m(cfg("sim.conditions=ideal"))
    assert err == 0.0


def test_systematic_odometry_error_matches_the_wheel_geometry():
    """Radii off by +-e bend odometry's straight line into an arc of curvature
    kappa = (1/(1+e_r) - 1/(1+e_l)) / track: after D metres it is kappa D^2 / 2 to the side."""
    c = cfg("sim.conditions=realistic", "sim.odometry.alpha=[0,0,0,0]")
    o = c.sim.odometry
    err, sim = drive_10m(c)
    d = sim.pose[0]
    kappa = (1 / (1 + o.right_radius_error) - 1 / (1 + o.left_radius_error)) / c.robot.track
    assert err * d == pytest.approx(abs(kappa) * d * d / 2, rel=0.05)


def test_odometry_drifts_a_few_percent_over_10m_under_realistic():
    errs = [drive_10m(cfg("sim.conditions=realistic"), seed)[0] for seed in range(6)]
    assert 0.005 < np.mean(errs) < 0.04, errs        # a Pioneer's "few per cent" (docs/conditions.md)
    assert max(errs) < 0.08, errs
    assert len(set(errs)) == len(errs)               # the slip is random: every seed drifts differently


def weave(config, seed: int) -> tuple[float, float]:
    """Slalom 20 s at 1.5 m/s, turning +-2.5 rad/s (a BARN run's kind of motion); odometry's final
    (heading error in rad, position error in m)."""
    sim = Simulation(OPEN.model_copy(update={"seed": seed}), config)
    for k in range(200):
        sim.command(1.5, 2.5 * math.sin(2 * math.pi * k / 20))
        sim.advance(0.1)
    odom, truth = sim.odom_pose(), sim.pose
    sim.close()
    yaw_err = abs(math.remainder(odom[2] - truth[2], 2 * math.pi))
    return yaw_err, math.hypot(odom[0] - truth[0], odom[1] - truth[1])


def test_an_imu_fused_heading_holds_where_the_wheels_heading_drifts():
    """The Jackal's EKF takes its heading from the IMU: the heading error stays at the IMU's bias and
    noise (0.005 rad each) however much the robot turns, where the wheels' own heading drifts with every
    turn; the position error shrinks with it."""
    c = cfg("robot.profile=jackal", "sim.conditions=realistic", "sim.odometry.imu_heading_bias=0.005",
            "sim.odometry.imu_heading_noise=0.005")
    assert c.sim.odometry.heading == "imu"                     # the Jackal profile's own
    wheels = c.model_copy(update={"sim": c.sim.model_copy(update={
        "odometry": c.sim.odometry.model_copy(update={"heading": "wheels"})})})
    imu = [weave(c, seed) for seed in range(6)]
    whl = [weave(wheels, seed) for seed in range(6)]
    assert max(e for e, _ in imu) < 6 * math.hypot(0.005, 0.005), imu
    assert np.mean([e for e, _ in whl]) > 3 * np.mean([e for e, _ in imu]), (whl, imu)
    assert np.mean([d for _, d in whl]) > 2 * np.mean([d for _, d in imu]), (whl, imu)


# --- the base --------------------------------------------------------------------------------------------
def base(*items: str) -> BaseDynamics:
    c = cfg("sim.conditions=realistic", *items)
    return BaseDynamics(c.sim.base, c.robot)


def step_response(b: BaseDynamics, v: float, duration: float, h: float = 0.001) -> list[tuple[float, float]]:
    b.command(0.0, v, 0.0)
    out, t = [], 0.0
    while t < duration - 1e-12:
        t += h
        out.append((t, b.step(t, h)[0]))
    return out


def test_a_step_reaches_63_percent_after_latency_plus_time_constant():
    b = base("robot.max_linear_accel=100", "sim.base.latency=0.05", "sim.base.time_constant=0.1")
    trace = dict((round(t, 3), v) for t, v in step_response(b, 0.4, 0.5))
    assert trace[0.05] == 0.0                                   # nothing before the latency
    assert trace[0.15] == pytest.approx(0.632 * 0.4, abs=0.004)  # 1 - 1/e at latency + tau
    assert trace[0.5] == pytest.approx(0.4, abs=0.01)


def test_the_base_obeys_the_profile_acceleration_limit():
    b = base("sim.base.latency=0", "sim.base.time_constant=0.1")   # paper profile: 1.0 m/s^2
    trace = dict((round(t, 3), v) for t, v in step_response(b, 0.5, 0.3))
    assert trace[0.1] == pytest.approx(0.1, abs=0.002)


def test_wheels_below_the_deadband_do_not_turn():
    b = base("sim.base.latency=0", "sim.base.deadband=0.02")
    assert step_response(b, 0.015, 0.5)[-1][1] == 0.0
    b = base("sim.base.latency=0", "sim.base.deadband=0.02")
    assert step_response(b, 0.03, 0.5)[-1][1] == pytest.approx(0.03, abs=1e-3)


# --- the laser -------------------------------------------------------------------------------------------
def test_scans_are_stamped_when_measured_and_delivered_latency_later():
    c = cfg("sim.conditions=realistic", "sim.laser.latency=0.2", "sim.laser.skew=false", "sim.laser.noise_floor=0",
            "sim.laser.noise_fraction=0", "sim.laser.dropout=0", "sim.odometry.enabled=false",
            "sim.base.enabled=false")
    scen = Scenario.model_validate({"name": "wall", "world": {"bounds": [0, -3, 6, 3]}, "robot": {"start": [1, 0, 0]},
                                    "goal": {"pose": [5, 0, 0]}})
    sim = Simulation(scen, c)
    assert sim.time == pytest.approx(0.2)       # the clock starts at the latency: scan 0 is a real one
    sim.command(0.5, 0.0)
    for _ in range(10):
        sim.advance(0.1)
    scan = sim.scan()
    assert scan.stamp == pytest.approx(sim.time - 0.2)
    # The wall at x = 6 as seen from where the robot was at the stamp, not from where it is now.
    x_then = 1.0 + 0.5 * (scan.stamp - 0.2)
    assert scan.ranges[90] == pytest.approx(6.0 - x_then, abs=1e-3)
    assert abs(scan.ranges[90] - (6.0 - sim.pose[0])) > 0.09
    sim.close()


def test_urg_noise_grows_with_range_beyond_one_metre():
    c = cfg("sim.conditions=realistic", "sim.laser.dropout=0").sim.laser
    rng = np.random.default_rng(0)
    near = range_noise(np.full(20000, 0.5), c, rng) - 0.5
    far = range_noise(np.full(20000, 4.0), c, rng) - 4.0
    assert np.std(near) == pytest.approx(0.010, rel=0.05)
    assert np.std(far) == pytest.approx(0.040, rel=0.05)


def test_dropouts_and_no_echo_returns():
    c = cfg("sim.conditions=realistic", "sim.laser.dropout=0.1", "sim.laser.max_range_returns=0.05").sim.laser
    r = range_noise(np.full(20000, 2.0), c, np.random.default_rng(1))
    assert np.isnan(r).mean() == pytest.approx(0.1, abs=0.01)
    assert np.isinf(r).mean() == pytest.approx(0.05, abs=0.01)


def test_motion_skew_casts_each_part_of_the_sweep_from_its_own_pose():
    common = ("sim.conditions=realistic", "sim.laser.noise_floor=0", "sim.laser.noise_fraction=0",
              "sim.laser.dropout=0", "sim.base.enabled=false", "sim.laser.sweep_time=0.1")
    scen = Scenario.model_validate({"name": "wall", "world": {"bounds": [0, -3, 6, 3]}, "robot": {"start": [1, 0, 0]},
                                    "goal": {"pose": [5, 0, 0]}, "laser": {"profile": "urg04lx"}})
    runs = {}
    for skew in ("false", "true"):
        sim = Simulation(scen, cfg(*common, f"sim.laser.skew={skew}"))
        sim.command(0.0, 1.5)               # turning fast: skew matters most
        for _ in range(5):
            sim.advance(0.1)
        runs[skew] = sim.scan().ranges
        sim.close()
    first = slice(0, 80)
    np.testing.assert_allclose(runs["true"][first], runs["false"][first], atol=1e-4)   # the first part: the stamp
    assert np.nanmax(np.abs(runs["true"][-80:] - runs["false"][-80:])) > 0.05        # the last: later poses


# --- the pose source -------------------------------------------------------------------------------------
def test_noisy_pose_is_biased_noisy_and_late():
    c = cfg("sim.conditions=realistic").sim.pose
    src = NoisyPose(c, np.random.default_rng(3))
    t = 0.0
    got = []
    while t < 20.0:
        t = round(t + 0.02, 6)
        src.sample(t, (t, 0.0, 0.0))
        for stamp, pose in src.due(t):
            assert t - stamp == pytest.approx(c.latency, abs=1e-9)    # delivered latency after its stamp
            got.append((stamp, pose))
    err = np.array([[p[0] - s, p[1]] for s, p in got])
    assert len(got) == pytest.approx(20.0 * c.rate, abs=3)
    np.testing.assert_allclose(err.mean(axis=0), src.bias[:2], atol=0.002)
    assert np.std(err[:, 0]) == pytest.approx(c.noise_xy, rel=0.1)


def test_pose_sources():
    for source, count in (("truth", 1), ("odom", 1), ("none", 0)):
        sim = Simulation(OPEN, cfg("sim.conditions=realistic", f"sim.pose_source={source}"))
        sim.command(0.5, 0.2)
        sim.advance(2.0)
        msgs = sim.pose_messages()
        assert len(msgs) == count
        if source == "truth":
            assert msgs[0][1] == sim.pose
        if source == "odom":         # start pose + odometry: drifts away from the truth
            assert msgs[0][1] != sim.pose
            assert math.hypot(msgs[0][1][0] - sim.pose[0], msgs[0][1][1] - sim.pose[1]) < 0.1
        sim.close()


def test_a_noisy_pose_that_would_arrive_after_its_scan_is_refused():
    with pytest.raises(ConfigError, match="pose at a scan's stamp"):
        cfg("sim.conditions=realistic", "sim.pose.latency=0.2")


# --- determinism -----------------------------------------------------------------------------------------
def test_every_error_model_on_is_still_deterministic():
    def run():
        scen = load("paper_d_dynamic").model_copy(update={"seed": 7})
        sim = Simulation(scen, cfg("sim.conditions=realistic"))
        rows = []
        for k in range(40):
            sim.command(0.4, 0.3 * math.sin(k / 5))
            sim.advance(0.1)
            scan = sim.scan()
            rows.append((sim.pose, sim.odom_pose(), sim.pose_messages(), scan.stamp, scan.ranges.tobytes()))
        sim.close()
        return rows

    assert run() == run()


# --- profiles, conditions, footprints --------------------------------------------------------------------
def test_profiles_and_conditions_overlay_in_order():
    c = cfg("robot.profile=jackal", "sim.conditions=realistic", "robot.max_linear=1.5")
    assert c.robot.footprint_polygon()[0] == (0.254, -0.215)
    assert c.robot.max_linear == 1.5                  # the user's key wins over the profile
    assert c.robot.max_angular == 4.0                 # the profile's over the defaults
    assert c.sim.base.enabled and c.sim.base.time_constant == 0.05    # the robot's figure, switched on
    assert not cfg("robot.profile=jackal").sim.base.enabled            # ideal: off whatever the robot
    assert set(overlays()["robot_profiles"]) >= {"paper", "pioneer3dx", "jackal", "turtlebot3", "custom"}
    with pytest.raises(ConfigError, match="unknown robot profile"):
        cfg("robot.profile=roomba")


def test_a_jackal_touching_a_wall_by_its_corner_collides_where_its_inscribed_circle_would_not():
    c = cfg("robot.profile=jackal")
    r_in = c.robot.inscribed_radius
    assert r_in == pytest.approx(0.215)
    scen = Scenario.model_validate({"name": "wall", "world": {"bounds": [-3, -3, 3, 3],
                                                              "walls": [{"from": [1.0, -2], "to": [1.0, 2]}]},
                                    "robot": {"start": [0, 0, 0]}, "goal": {"pose": [-2, 0, 0]}})
    sim = Simulation(scen, c)
    world = sim.world
    # Yawed 45 deg, the front-left corner points at the wall (face at x = 0.95): put it 5 mm into it.
    yaw = math.pi / 4
    corner = math.hypot(0.254, 0.215) * math.cos(yaw - math.atan2(0.215, 0.254))
    pose = (0.95 - corner + 0.005, 0.0, yaw)
    assert world.in_collision(pose)
    assert world.clearance(pose) == 0.0
    assert 0.95 - pose[0] > r_in + 0.1                # the inscribed circle is > 10 cm from the wall
    backed = (pose[0] - 0.05, 0.0, yaw)
    assert not world.in_collision(backed)
    assert world.clearance(backed) == pytest.approx(0.045, abs=1e-6)   # exact to the polygon
    sim.close()


# --- benchmarks as their authors run them ----------------------------------------------------------------
@pytest.mark.skipif(not (SHARED_DATA / "barn").is_dir(), reason=f"BARN data not at {SHARED_DATA}")
def test_barn_under_challenge_conditions_gives_the_planner_no_obstacle_at_t0():
    case = suite_cases(["barn-challenge"], data_dir=str(SHARED_DATA), worlds=[0])[0]
    scen = case.scenario
    assert len(scen.circles()) > 100                               # the world has its cylinders...
    grid = scen.planner_grid(0.05)
    assert not (grid.data == 100).any()                            # ...the planner is handed none
    x0, y0, x1, y1 = scen.extent()
    assert grid.extent_bounds[0] <= x0 + 0.05 and grid.extent_bounds[2] >= x1 - 0.05   # over the world
    assert "planner.learn_from_laser=true" in case.overrides
    assert "sim.pose_source=odom" in case.overrides
    assert scen.robot.profile == "jackal" and scen.laser.profile == "ust10"
    assert scen.goal.success_radius == 1.0 and scen.time_limit == 100.0
    known = suite_cases(["barn-test"], data_dir=str(SHARED_DATA), worlds=[0])[0].scenario
    assert (known.planner_grid(0.05).data == 100).any()            # the known-map variant keeps its map


def test_the_paper_suite_hides_what_the_paper_calls_unpredictable():
    for name in ("paper_a_corridor", "paper_b_utrap", "paper_c_crowd"):
        s = load(name)
        known = len(s.boxes(known_only=True)) + len(s.circles(known_only=True))
        assert known == 4, name          # the four outer walls only (walls of the building)
    d = load("paper_d_dynamic")
    assert len(d.boxes(known_only=True)) == 6 and d.moving         # partitions known; people never on a map


def test_mrpb_metrics_as_their_code_computes_them():
    t = np.arange(0.0, 1.1, 0.1)
    d = np.array([1, 0.3, 0.3, 0.3, 1, 0.2, 1, 0.3, 0.3, 1, 0.3])
    # stretches below 0.35: 0.1..0.3 (0.2 s), 0.5 alone (0 s), 0.7..0.8 (0.1 s); the open one at 1.0 is not
    assert mrpb_safety(t, d, 0.35) == pytest.approx(0.3 / 1.0)
    v = np.array([0, 0.1, 0.3, 0.3, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2, 0.2])
    assert mrpb_velocity_smoothness(t, v) == pytest.approx((1 + 2 + 0 + 1) / 10)


def test_jackal_profile_reaches_the_benchmark_speed():
    assert cfg("robot.profile=jackal").robot.max_linear == bm.BARN_REFERENCE_SPEED


def test_the_run_hands_every_service_the_conditions_and_the_scenarios_robot():
    from zenav.run import StackOptions, stack_overrides

    scen = OPEN.model_copy(update={"robot": OPEN.robot.model_copy(update={"profile": "jackal"})})
    items = stack_overrides(scen, StackOptions(conditions="realistic", overrides=["robot.max_linear=1.0"]))
    # the pose source first (OPEN has no map_server map: truth), the caller's own overrides last (they win)
    assert items == ["sim.pose_source=truth", "sim.conditions=realistic", "robot.profile=jackal", "robot.max_linear=1.0"]
    assert "robot.profile=turtlebot3" in stack_overrides(scen, StackOptions(robot_profile="turtlebot3"))
    assert stack_overrides(OPEN, StackOptions()) == ["sim.pose_source=truth"]
    assert stack_overrides(OPEN, StackOptions(pose="localizer"))[0] == "sim.pose_source=none"


def test_a_custom_profile_is_the_users_polygon():
    box = "[[0.3, -0.2], [0.3, 0.2], [-0.3, 0.2], [-0.3, -0.2]]"
    c = cfg("robot.profile=custom", f"robot.footprint={box}", "robot.max_linear=0.8")
    assert c.robot.inscribed_radius == pytest.approx(0.2) and c.robot.radius == pytest.approx(math.hypot(0.3, 0.2))
    assert c.robot.max_linear == 0.8
