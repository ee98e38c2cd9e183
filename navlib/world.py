"""The simulated world: static geometry in pybullet (DIRECT mode), laser ray casting, robot contact.

Static obstacles are merged into ONE concave triangle mesh (boxes as 12 triangles, cylinders as
prisms) for Bullet's contact queries. The laser does not ask Bullet: rays are horizontal and the mesh
is only side walls, so a ray's first hit is its first crossing of a prism outline in the plane, which
``navlib.raycast.SegmentCaster`` finds compiled, walking a bucket grid (Bullet's rayTestBatch took
2.3 ms for 683 rays against 200 cylinders and about 5 ms on an MRPB map; tests/test_world_laser.py
checks both give the same ranges). Moving obstacles are true cylinders in both. The robot is a
cylinder body used only for contact queries; a robot with a footprint polygon (a robot profile) is
that polygon's prism (Bullet takes its convex hull), and its clearance is measured to the polygon
itself.
"""

from __future__ import annotations

import math

import numpy as np
import pybullet as pb

from navlib.distance import distance_to_boxes, distance_to_circles, distance_to_polygon, nearest_gaps
from navlib.geometry import box_corners
from navlib.raycast import SegmentCaster
from navlib.scenario import LaserProfile, Scenario

WORLD_GROUP, ROBOT_GROUP = 1, 2
OBSTACLE_HEIGHT = 1.0
CIRCLE_TOLERANCE = 0.002  # m: a cylinder's prism lies at most this far outside the true circle
CONTACT_RANGE = 0.01      # m: how far Bullet's contact query looks (it is only asked "touching or not")
# m: with the exact clearance above this, Bullet cannot report a contact (its mesh lies at most
# CIRCLE_TOLERANCE outside the true shapes and it looks CONTACT_RANGE far), so it need not be asked.
# Ours: 5x that sum, checked against Bullet in tests/test_world_laser.py.
CONTACT_SKIP = 5 * (CONTACT_RANGE + CIRCLE_TOLERANCE)
ROBOT_HEIGHT = 0.5


def _ccw(outline: np.ndarray) -> np.ndarray:
    x, y = outline[:, 0], outline[:, 1]
    area2 = np.dot(x, np.roll(y, -1)) - np.dot(y, np.roll(x, -1))
    return outline if area2 > 0 else outline[::-1]


def _outlines(boxes: np.ndarray, circles: np.ndarray, polygons: list[np.ndarray] = ()) -> list[np.ndarray]:
    """The counter-clockwise outline of every static obstacle as the world builds it: boxes, polygons,
    and circles as circumscribed polygons."""
    out = [_ccw(box_corners(*b)) for b in boxes]
    out += [_ccw(np.asarray(poly, dtype=np.float64)) for poly in polygons]
    for x, y, r in circles:
        # Circumscribed polygon (never inside the true circle, so no ray passes through it), with as
        # few sides as keep its corners within CIRCLE_TOLERANCE: 14 for a 7.5 cm BARN pole.
        sides = max(8, math.ceil(math.pi / math.acos(r / (r + CIRCLE_TOLERANCE))))
        a = np.linspace(0.0, 2 * math.pi, sides, endpoint=False)
        rc = r / math.cos(math.pi / sides)
        out.append(np.column_stack((x + rc * np.cos(a), y + rc * np.sin(a))))
    return out


def _segments(outlines: list[np.ndarray]) -> np.ndarray:
    """The edges (x0, y0, x1, y1) of the outlines: the walls of the mesh, seen from above."""
    if not outlines:
        return np.zeros((0, 4))
    return np.vstack([np.column_stack((o, np.roll(o, -1, axis=0))) for o in outlines])


def _mesh(outlines: list[np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Triangle mesh (vertices, indices) of the outlines extruded to OBSTACLE_HEIGHT.
    Only the side walls: the robot never climbs an obstacle, so caps would only double the triangles
    every contact query has to visit."""
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    base = 0

    def prism(outline: np.ndarray) -> None:
        nonlocal base
        n = len(outline)
        lo = np.column_stack((outline, np.zeros(n)))
        hi = np.column_stack((outline, np.full(n, OBSTACLE_HEIGHT)))
        verts.append(np.vstack((lo, hi)))
        k = np.arange(n)
        k2 = (k + 1) % n
        side = np.column_stack((k, k2, n + k2, k, n + k2, n + k)).reshape(-1, 3)
        tris.append(side + base)
        base += 2 * n

    for outline in outlines:
        prism(outline)
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), int)
    return np.vstack(verts), np.vstack(tris)


class World:
    """A pybullet DIRECT world built from a scenario's primitives."""

    def __init__(self, scenario: Scenario, robot_radius: float,
                 footprint: list[tuple[float, float]] | None = None):
        self.scenario = scenario
        self.robot_radius = robot_radius
        self.footprint = np.asarray(footprint, dtype=np.float64).reshape(-1, 2) if footprint else None
        grid = scenario.world_map()
        map_boxes = grid.occupied_boxes() if grid is not None else np.zeros((0, 5))
        self.boxes = np.vstack((scenario.boxes(), map_boxes))
        self.circles = scenario.circles()
        self.polygons = scenario.polygons()
        self._box_reach = np.hypot(self.boxes[:, 2], self.boxes[:, 3]) / 2   # centre to farthest corner
        self.client = pb.connect(pb.DIRECT)
        self.static_body = -1
        outlines = _outlines(self.boxes, self.circles, self.polygons)
        self.caster = SegmentCaster(_segments(outlines))
        vertices, indices = _mesh(outlines)
        if len(indices):
            shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices.tolist(),
                                            indices=indices.ravel().tolist(),
                                            flags=pb.GEOM_FORCE_CONCAVE_TRIMESH, physicsClientId=self.client)
            self.static_body = pb.createMultiBody(0, shape, physicsClientId=self.client)
            pb.setCollisionFilterGroupMask(self.static_body, -1, WORLD_GROUP, 0xFFFF,
                                           physicsClientId=self.client)
        if self.footprint is not None:
            fp = self.footprint
            prism = np.vstack((np.column_stack((fp, np.full(len(fp), -ROBOT_HEIGHT / 2))),
                               np.column_stack((fp, np.full(len(fp), ROBOT_HEIGHT / 2)))))
            robot_shape = pb.createCollisionShape(pb.GEOM_MESH, vertices=prism.tolist(),
                                                  physicsClientId=self.client)
            self.robot_radius = float(np.hypot(fp[:, 0], fp[:, 1]).max())
        else:
            robot_shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=robot_radius, height=ROBOT_HEIGHT,
                                                  physicsClientId=self.client)
        self.robot_body = pb.createMultiBody(0, robot_shape, basePosition=[0, 0, ROBOT_HEIGHT / 2],
                                             physicsClientId=self.client)
        pb.setCollisionFilterGroupMask(self.robot_body, -1, ROBOT_GROUP, WORLD_GROUP,
                                       physicsClientId=self.client)
        self._ray_cache: tuple[LaserProfile, np.ndarray, np.ndarray] | None = None
        # Moving obstacles: one cylinder body each, repositioned by set_moving().
        self.moving_bodies = []
        self.moving_circles = np.array([(0.0, 0.0, m.radius) for m in scenario.moving]).reshape(-1, 3)
        self.moving_circles[:, :2] = np.nan        # placed by set_moving(); no rays hit them until then
        for spec in scenario.moving:
            shape = pb.createCollisionShape(pb.GEOM_CYLINDER, radius=spec.radius, height=OBSTACLE_HEIGHT,
                                            physicsClientId=self.client)
            body = pb.createMultiBody(0, shape, basePosition=[0, 0, -10.0], physicsClientId=self.client)
            pb.setCollisionFilterGroupMask(body, -1, WORLD_GROUP, 0xFFFF, physicsClientId=self.client)
            self.moving_bodies.append(body)

    def set_moving(self, positions: np.ndarray) -> None:
        """Place the moving obstacles at ``positions`` (M x 2)."""
        self.moving_circles[:, :2] = np.asarray(positions, dtype=np.float64).reshape(-1, 2)
        for body, (x, y) in zip(self.moving_bodies, positions):
            pb.resetBasePositionAndOrientation(body, [x, y, OBSTACLE_HEIGHT / 2], [0, 0, 0, 1],
                                               physicsClientId=self.client)

    def close(self) -> None:
        if self.client is not None and pb.isConnected(self.client):
            pb.disconnect(self.client)
        self.client = None

    # -- robot --------------------------------------------------------------------------------------------
    def set_robot_pose(self, pose: tuple[float, float, float]) -> None:
        x, y, yaw = pose
        pb.resetBasePositionAndOrientation(self.robot_body, [x, y, ROBOT_HEIGHT / 2],
                                           pb.getQuaternionFromEuler([0, 0, yaw]), physicsClientId=self.client)

    def contact(self, pose: tuple[float, float, float]) -> float:
        """Bullet's verdict on contact: the least distance from the robot to an obstacle body if it is
        under CONTACT_RANGE (negative: penetration depth), else CONTACT_RANGE."""
        self.set_robot_pose(pose)
        best = CONTACT_RANGE
        for body in ([self.static_body] if self.static_body >= 0 else []) + self.moving_bodies:
            pts = pb.getClosestPoints(self.robot_body, body, CONTACT_RANGE, physicsClientId=self.client)
            best = min(best, min((p[8] for p in pts), default=CONTACT_RANGE))
        return best

    def clearance(self, pose: tuple[float, float, float], cap: float = 1.0,
                  moving: np.ndarray | None = None) -> float:
        """Distance from the robot's edge to the nearest obstacle's true shape (static, and the moving
        circles given), capped at ``cap``; negative when they overlap.

        Measured from the shapes rather than by Bullet: a Bullet query out to 1 m returns every triangle in
        reach (1500 in a BARN world, 3 ms); for a circular robot the exact distance is one compiled pass
        over the shapes (``navlib.distance``, about 20 us on an MRPB map's 3000 boxes)."""
        xy = np.array([pose[:2]], dtype=np.float64)
        reach = cap + self.robot_radius
        if self.footprint is not None:
            near = np.hypot(self.boxes[:, 0] - xy[0, 0], self.boxes[:, 1] - xy[0, 1]) - self._box_reach < reach
            return min(cap, self._polygon_clearance(pose, self.boxes[near], moving))
        # Shapes beyond ``reach`` are skipped: their distance less the radius is above the cap anyway.
        d = float(nearest_gaps(xy, self.boxes, self.circles, reach)[0])
        for poly in self.polygons:
            d = min(d, float(distance_to_polygon(xy, poly)[0]))
        if moving is not None and len(moving):
            d = min(d, float(distance_to_circles(xy, moving)[0]))
        return min(cap, d - self.robot_radius)

    def robot_outline(self, pose: tuple[float, float, float]) -> np.ndarray:
        """The footprint polygon at ``pose`` in world coordinates (None for a circular robot)."""
        x, y, yaw = pose
        c, s = math.cos(yaw), math.sin(yaw)
        fp = self.footprint
        return np.column_stack((x + c * fp[:, 0] - s * fp[:, 1], y + s * fp[:, 0] + c * fp[:, 1]))

    def _polygon_clearance(self, pose, boxes: np.ndarray, moving: np.ndarray | None) -> float:
        """Least distance between the footprint polygon and the obstacles (0 when they touch): for two
        disjoint polygons it lies between a vertex of one and an edge of the other, for a circle it is
        its centre's distance to the polygon less its radius."""
        outline = self.robot_outline(pose)
        d = float(distance_to_boxes(outline, boxes).min()) if len(boxes) else math.inf
        if len(boxes):
            corners = np.vstack([box_corners(*b) for b in boxes])
            d = min(d, float(distance_to_polygon(corners, outline).min()))
        for poly in self.polygons:
            d = min(d, float(distance_to_polygon(outline, poly).min()),
                    float(distance_to_polygon(poly, outline).min()))
        circles = self.circles if moving is None or not len(moving) else np.vstack((self.circles, moving))
        if len(circles):
            near = np.hypot(circles[:, 0] - pose[0], circles[:, 1] - pose[1]) - circles[:, 2] < self.robot_radius + 1.0
            if near.any():
                c = circles[near]
                d = min(d, float((distance_to_polygon(c[:, :2], outline) - c[:, 2]).min()))
        return d

    def in_collision(self, pose: tuple[float, float, float]) -> bool:
        return self.contact(pose) <= 0.0

    # -- laser --------------------------------------------------------------------------------------------
    def _unit_rays(self, profile: LaserProfile) -> np.ndarray:
        if self._ray_cache is None or self._ray_cache[0] is not profile:
            angles = profile.angle_min + profile.angle_increment * np.arange(profile.beams)
            self._ray_cache = (profile, angles, np.column_stack((np.cos(angles), np.sin(angles))))
        return self._ray_cache[2]

    def cast(self, pose: tuple[float, float, float], profile: LaserProfile,
             sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0), beams: slice | None = None) -> np.ndarray:
        """Noise-free ranges (float32, metres) of ``profile`` from the laser on a robot at ``pose``;
        inf where nothing lies within range_max. Ranges below range_min are returned as they are.
        ``beams``: only these beams of the sweep."""
        return self.cast_sweep([pose], [slice(None) if beams is None else beams], profile, sensor_pose)

    def cast_sweep(self, poses: list[tuple[float, float, float]], parts: list[slice], profile: LaserProfile,
                   sensor_pose: tuple[float, float, float] = (0.0, 0.0, 0.0),
                   moving: list[np.ndarray | None] | None = None) -> np.ndarray:
        """One sweep cast in parts, in one call of the compiled caster (motion skew): the beams
        ``parts[j]`` from a robot at ``poses[j]``, with the moving obstacles at ``moving[j]`` (M x 2;
        None: where ``set_moving`` put them). Returns the parts' ranges one after the other (float32)."""
        rays = self._unit_rays(profile)
        frames = np.empty((len(parts), 4))
        circles = np.repeat(self.moving_circles[None], len(parts), axis=0)
        dirs, part = [], []
        for j, ((x, y, yaw), beams) in enumerate(zip(poses, parts)):
            c, s = math.cos(yaw), math.sin(yaw)
            frames[j] = (x + c * sensor_pose[0] - s * sensor_pose[1], y + s * sensor_pose[0] + c * sensor_pose[1],
                         math.cos(yaw + sensor_pose[2]), math.sin(yaw + sensor_pose[2]))
            d = rays[beams]
            dirs.append(d)
            part.append(np.full(len(d), j, np.int64))
            if moving is not None and moving[j] is not None:
                circles[j, :, :2] = moving[j]
        return self.caster.cast_parts(frames, np.concatenate(dirs), np.concatenate(part), profile.range_max,
                                      circles).astype(np.float32)
