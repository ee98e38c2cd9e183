"""The simulator's laser (compiled segment caster) against Bullet's ray test on the same mesh, and the
caster against the numpy reference caster."""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb
import pytest

from navlib import scenario as scenario_mod
from navlib.raycast import SegmentCaster, box_edges, raycast
from navlib.world import WORLD_GROUP, World
from zenav import benchmarks as bm
from zenav.testing import SHARED_DATA


def bullet_ranges(world: World, x: float, y: float, dirs: np.ndarray, range_max: float, z: float) -> np.ndarray:
    n = len(dirs)
    start = np.column_stack((np.full(n, x), np.full(n, y), np.full(n, z)))
    end = start + np.column_stack((dirs * range_max, np.zeros(n)))
    hits = pb.rayTestBatch(start.tolist(), end.tolist(), collisionFilterMask=WORLD_GROUP,
                           physicsClientId=world.client)
    return np.array([h[2] * range_max if h[0] >= 0 else np.inf for h in hits])


def scenarios():
    out = [("paper_d_dynamic", lambda: scenario_mod.load("paper_d_dynamic")),
           ("paper_c_crowd", lambda: scenario_mod.load("paper_c_crowd"))]
    if (SHARED_DATA / "barn").is_dir():
        out.append(("barn_245", lambda: bm.barn_scenario(SHARED_DATA, 245)))
    if (SHARED_DATA / "mrpb").is_dir():
        out.append(("mrpb_office01add", lambda: next(s for s in bm.mrpb_scenarios(SHARED_DATA)
                                                     if "office01add" in s.name)))
    return out


@pytest.mark.parametrize("name,make", scenarios(), ids=[n for n, _ in scenarios()])
def test_the_laser_sees_what_bullet_sees(name, make):
    scen = make()
    world = World(scen, 0.25)
    try:
        rng = np.random.default_rng(1)
        profile = scen.laser.model
        if scen.moving:
            world.set_moving(np.asarray(scen.robot.start[:2]) + rng.uniform(1, 2, (len(scen.moving), 2)))
        (xmin, ymin, xmax, ymax) = scen.extent(margin=0.0)
        compared = 0
        for _ in range(20):
            x, y = rng.uniform(xmin, xmax), rng.uniform(ymin, ymax)
            if world.clearance((x, y, 0.0), moving=world.moving_circles if scen.moving else None) <= 0.05:
                continue
            yaw = rng.uniform(-math.pi, math.pi)
            ours = world.cast((x, y, yaw), profile).astype(np.float64)
            angles = profile.angle_min + profile.angle_increment * np.arange(profile.beams) + yaw
            theirs = bullet_ranges(world, x, y, np.column_stack((np.cos(angles), np.sin(angles))),
                                   profile.range_max, profile.height)
            same_hit = np.isfinite(ours) == np.isfinite(theirs)
            # A beam grazing a corner may go either way; Bullet's float32 arithmetic and its convex ray
            # test on the moving cylinders (it stops up to 1 mm short of the true circle) differ slightly.
            assert same_hit.mean() >= 0.995, (name, x, y)
            both = np.isfinite(ours) & np.isfinite(theirs)
            diff = np.abs(ours[both] - theirs[both])
            assert np.quantile(diff, 0.99) < 1.5e-3 and np.median(diff) < 1e-5, (name, x, y, diff.max())
            compared += int(both.sum())
        assert compared > 500
    finally:
        world.close()


def test_segment_caster_matches_the_numpy_caster_with_circles():
    rng = np.random.default_rng(4)
    boxes = np.column_stack((rng.uniform(-5, 5, (30, 2)), rng.uniform(0.1, 1.0, (30, 2)), rng.uniform(-1, 1, 30)))
    circles = np.column_stack((rng.uniform(-5, 5, (10, 2)), rng.uniform(0.05, 0.4, 10)))
    segments = box_edges(boxes)
    caster = SegmentCaster(segments)
    for _ in range(10):
        x, y, yaw = rng.uniform(-6, 6), rng.uniform(-6, 6), rng.uniform(-3, 3)
        angles = np.linspace(-2.0, 2.0, 300)
        expected = raycast((x, y, yaw), angles, segments, circles, 5.6)
        a = angles + yaw
        got = caster.cast(x, y, np.column_stack((np.cos(a), np.sin(a))), 5.6, circles)
        got[got >= 5.6] = np.inf
        np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)


def test_a_sweep_cast_in_parts_is_each_part_cast_from_its_own_frame_and_world():
    """Motion skew casts one sweep in parts, each from its pose and with the circles where they were then,
    in one call: every part must read as that part cast alone."""
    rng = np.random.default_rng(5)
    boxes = np.column_stack((rng.uniform(-5, 5, (30, 2)), rng.uniform(0.1, 1.0, (30, 2)), rng.uniform(-1, 1, 30)))
    caster = SegmentCaster(box_edges(boxes))
    rays = np.column_stack((np.cos(np.linspace(-2.0, 2.0, 90)), np.sin(np.linspace(-2.0, 2.0, 90))))
    poses = rng.uniform(-4, 4, (3, 3))
    circles = np.stack([np.column_stack((rng.uniform(-5, 5, (6, 2)), np.full(6, 0.3))) for _ in range(3)])
    part = np.repeat(np.arange(3), 30)
    frames = np.column_stack((poses[:, :2], np.cos(poses[:, 2]), np.sin(poses[:, 2])))
    got = caster.cast_parts(frames, rays, part, 5.6, circles)
    for j, (x, y, yaw) in enumerate(poses):
        d = rays[part == j]
        world = np.column_stack((math.cos(yaw) * d[:, 0] - math.sin(yaw) * d[:, 1],
                                 math.sin(yaw) * d[:, 0] + math.cos(yaw) * d[:, 1]))
        np.testing.assert_array_equal(got[part == j], caster.cast(x, y, world, 5.6, circles[j]))


@pytest.mark.parametrize("name,make", scenarios(), ids=[n for n, _ in scenarios()])
def test_bullet_finds_no_contact_where_the_exact_clearance_exceeds_contact_skip(name, make):
    """What lets the simulator skip Bullet's contact query: beyond CONTACT_SKIP it always says "free"."""
    from navlib.world import CONTACT_RANGE, CONTACT_SKIP

    scen = make()
    world = World(scen, 0.25)
    try:
        rng = np.random.default_rng(2)
        moving = None
        if scen.moving:
            world.set_moving(np.asarray(scen.robot.start[:2]) + rng.uniform(1, 2, (len(scen.moving), 2)))
            moving = world.moving_circles
        (xmin, ymin, xmax, ymax) = scen.extent(margin=0.0)
        near = 0
        for _ in range(400):
            pose = (rng.uniform(xmin, xmax), rng.uniform(ymin, ymax), rng.uniform(-3, 3))
            clearance = world.clearance(pose, moving=moving)
            if clearance > CONTACT_SKIP:
                assert world.contact(pose) == CONTACT_RANGE, (name, pose, clearance)
                near += clearance < 2 * CONTACT_SKIP
            elif clearance < -0.01:
                assert world.contact(pose) <= 0.0, (name, pose, clearance)
        assert near > 0            # some poses were just beyond the skip distance
    finally:
        world.close()
