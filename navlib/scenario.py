"""Scenario files: the world the simulator builds, what the planner is given, the robot's task.

A scenario is YAML (see ``docs/scenarios.md``)::

    name: default
    world:
      bounds: [0, 0, 10, 6]          # outer walls around xmin, ymin, xmax, ymax
      walls:     [{from: [3, 0], to: [3, 2]}]
      boxes:     [{at: [4, 3], size: [0.6, 0.8], yaw: 0.0}]
      cylinders: [{at: [6.5, 2.6], radius: 0.3}]
    robot: {start: [1, 3, 0]}
    goal: {pose: [9, 3, 0], tolerance: 0.3}
    laser: {profile: paper, noise: 0.0, dropout: 0.0}
    seed: 0
    time_limit: 120

Errors name the file and the field. Built-in scenarios are referred to by name (``default``).
"""

from __future__ import annotations

import math
from importlib import resources
from pathlib import Path
from typing import Annotated, Literal

import numpy as np
import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

from .geometry import box_corners, segment_box
from .maps import OccupancyGrid, rasterize

Finite = Annotated[float, Field(allow_inf_nan=False)]
Positive = Annotated[float, Field(gt=0, allow_inf_nan=False)]
XY = tuple[Finite, Finite]
XYYaw = tuple[Finite, Finite, Finite]


class ScenarioError(ValueError):
    pass


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid", frozen=True, populate_by_name=True)


class _Obstacle(_Model):
    unknown: bool = False      # true: in the world, but not on the planner's map (a U-trap it cannot see)
    label: str = ""            # what it stands for (cabinet, dustbin); shown in docs and plots only


class Wall(_Obstacle):
    start: XY = Field(alias="from")
    end: XY = Field(alias="to")
    thickness: Positive = 0.1


class Box(_Obstacle):
    at: XY
    size: tuple[Positive, Positive]
    yaw: Finite = 0.0


class Cylinder(_Obstacle):
    at: XY
    radius: Positive


class PolygonShape(_Obstacle):
    points: Annotated[list[XY], Field(min_length=3)]


class World(_Model):
    map: str | None = None     # a map_server YAML: its occupied cells are walls (path relative to the scenario)
    bounds: tuple[Finite, Finite, Finite, Finite] | None = None
    wall_thickness: Positive = 0.1
    walls: list[Wall] = []
    boxes: list[Box] = []
    cylinders: list[Cylinder] = []
    polygons: list[PolygonShape] = []

    @model_validator(mode="after")
    def _bounds_ordered(self):
        if self.bounds is not None:
            xmin, ymin, xmax, ymax = self.bounds
            if xmax <= xmin or ymax <= ymin:
                raise ValueError("bounds must be [xmin, ymin, xmax, ymax] with xmax > xmin and ymax > ymin")
        return self


class LaserProfile(_Model):
    """A planar laser. Beam i is at angle_min + i * (angle_max - angle_min) / (beams - 1)."""

    angle_min: Finite
    angle_max: Finite
    beams: Annotated[int, Field(ge=2)]
    range_min: Annotated[float, Field(ge=0)]
    range_max: Positive
    period: Positive = 0.1
    height: Positive = 0.3         # m above the floor (rays are cast at this height)

    @property
    def angle_increment(self) -> float:
        return (self.angle_max - self.angle_min) / (self.beams - 1)


LASER_PROFILES: dict[str, LaserProfile] = {
    # The paper's setup: the front half-plane 0..180 deg, read at 1 deg.
    "paper": LaserProfile(angle_min=-math.pi / 2, angle_max=math.pi / 2, beams=181,
                          range_min=0.02, range_max=5.6),
    # Hokuyo URG-04LX as its PP reply gives it: steps 44..725 of 1024 per turn, front at step 384.
    "urg04lx": LaserProfile(angle_min=(44 - 384) * 2 * math.pi / 1024, angle_max=(725 - 384) * 2 * math.pi / 1024,
                            beams=682, range_min=0.02, range_max=5.6),
    # The Hokuyo UST-10LX the BARN challenge's Jackal carries, as its Gazebo model (jackal_description
    # hokuyo_ust10.urdf.xacro): 720 samples over -2.35619..2.35619 rad (270 deg), 0.1..30 m. The model
    # updates at 50 Hz; we read it at 10 Hz, the rate our controllers decide at (ours).
    "ust10": LaserProfile(angle_min=-2.35619, angle_max=2.35619, beams=720, range_min=0.1, range_max=30.0),
}


class Laser(_Model):
    profile: Literal["paper", "urg04lx", "ust10", "custom"] = "paper"
    custom: LaserProfile | None = None
    noise: Annotated[float, Field(ge=0)] = 0.0      # range noise standard deviation, m
    dropout: Annotated[float, Field(ge=0, lt=1)] = 0.0  # probability that a beam returns nothing

    @model_validator(mode="after")
    def _custom_given(self):
        if (self.profile == "custom") != (self.custom is not None):
            raise ValueError("give `custom:` exactly when profile is custom")
        return self

    @property
    def model(self) -> LaserProfile:
        return self.custom if self.custom is not None else LASER_PROFILES[self.profile]


class Robot(_Model):
    start: XYYaw
    # A robot profile (services/runtime/profiles.yaml: paper, pioneer3dx, jackal, turtlebot3, custom);
    # the launcher hands it to every service as robot.profile. None: the config's (paper by default).
    profile: str | None = None


class Pause(_Model):
    at: Annotated[int, Field(ge=0)]          # index of the waypoint where the obstacle stops
    duration: Positive                       # s


class MovingObstacle(_Model):
    """A circle (a person) walking a waypoint path at ``speed``, looping or back and forth."""

    radius: Positive = 0.25
    speed: Positive = 0.8
    waypoints: Annotated[list[XY], Field(min_length=2)]
    loop: bool = True                        # true: last -> first; false: back and forth
    pauses: list[Pause] = []
    start_delay: Annotated[float, Field(ge=0)] = 0.0   # s standing at the first waypoint at t = 0
    # People step aside for nobody but do not walk into a robot: with a yield distance > 0 the person
    # stands still while its next step would bring it closer than this (edge to edge) to the robot ahead
    # of it. 0 = walks on regardless (a blind obstacle).
    yield_distance: Annotated[float, Field(ge=0)] = 0.0
    label: str = ""


class PlannerSpec(_Model):
    """What the planner is given. ``map: same`` is the world's own map with every obstacle not marked
    ``unknown``; ``map: none`` is an empty map over the world's extent (nothing known: every cell free
    until the laser shows otherwise, with ``planner.learn_from_laser``; BARN's conditions); a path
    gives it another map_server map (MRPB's partially-unknown office)."""

    map: str = "same"


class Corridor(_Model):
    """A stretch where the robot should keep to the centre line (for the centre-offset metric)."""

    start: XY = Field(alias="from")
    end: XY = Field(alias="to")
    width: Positive


class GoalSpec(_Model):
    """Where the robot is sent. ``tolerance`` goes to the stack with the goal: it stops within it of the
    goal by its own pose estimate, and the run counts if the truth agrees (within tolerance + 0.15 m).
    ``success_radius`` is a benchmark's judge instead (BARN's run.py): the run ends, a success, the first
    moment the robot's true centre is within it, whatever the stack believes or is still doing."""

    pose: XYYaw
    tolerance: Positive = 0.3
    success_radius: Positive | None = None

    @property
    def radius(self) -> float:
        """The circle a run must reach: the success radius where a benchmark judges by one, else the
        tolerance (what a plot draws)."""
        return self.success_radius if self.success_radius is not None else self.tolerance

    def within_success_radius(self, xy) -> np.ndarray:
        """Per row of ``xy`` (N x 2, true centres): inside the success radius (all False without one)."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self.success_radius is None:
            return np.zeros(len(xy), dtype=bool)
        return np.hypot(xy[:, 0] - self.pose[0], xy[:, 1] - self.pose[1]) <= self.success_radius


class Scenario(_Model):
    name: str
    description: str = ""
    world: World
    robot: Robot
    goal: GoalSpec
    laser: Laser = Laser()
    planner: PlannerSpec = PlannerSpec()
    moving: list[MovingObstacle] = []
    corridors: list[Corridor] = []
    seed: int = 0
    time_limit: Positive = 120.0
    path: str = ""       # file it was loaded from (set by load)

    def resolve_path(self, p: str) -> Path:
        """A path from the scenario file, relative to the file's folder; ``$ZENAV_DATA`` expands."""
        import os

        q = Path(os.path.expandvars(p)).expanduser()
        if not q.is_absolute() and self.path:
            q = Path(self.path).parent / q
        return q

    # -- derived geometry -----------------------------------------------------------------------------
    def boxes(self, known_only: bool = False) -> np.ndarray:
        """Static boxes including walls and bounds, as (cx, cy, sx, sy, yaw) rows (not the map's cells).
        ``known_only``: leave out obstacles marked ``unknown`` (the planner's view)."""
        w = self.world
        rows = [(b.at[0], b.at[1], b.size[0], b.size[1], b.yaw) for b in w.boxes if not (known_only and b.unknown)]
        rows += [segment_box(*wl.start, *wl.end, wl.thickness) for wl in w.walls if not (known_only and wl.unknown)]
        if w.bounds is not None:
            xmin, ymin, xmax, ymax = w.bounds
            t = w.wall_thickness
            for x0, y0, x1, y1 in ((xmin, ymin, xmax, ymin), (xmax, ymin, xmax, ymax),
                                   (xmax, ymax, xmin, ymax), (xmin, ymax, xmin, ymin)):
                # Centre the wall outside the bounds so the free area is exactly the bounds.
                nx, ny = (y1 - y0), -(x1 - x0)
                n = math.hypot(nx, ny)
                off = (nx / n * t / 2, ny / n * t / 2)
                rows.append(segment_box(x0 + off[0], y0 + off[1], x1 + off[0], y1 + off[1], t))
        return np.array(rows, dtype=np.float64).reshape(-1, 5)

    def circles(self, known_only: bool = False) -> np.ndarray:
        return np.array([(c.at[0], c.at[1], c.radius) for c in self.world.cylinders
                         if not (known_only and c.unknown)], dtype=np.float64).reshape(-1, 3)

    def polygons(self, known_only: bool = False) -> list[np.ndarray]:
        return [np.array(p.points, dtype=np.float64) for p in self.world.polygons if not (known_only and p.unknown)]

    def world_map(self) -> OccupancyGrid | None:
        """The world's map_server map, if it has one."""
        if self.world.map is None:
            return None
        from .mapio import load_map_yaml

        return load_map_yaml(self.resolve_path(self.world.map))

    def extent(self, margin: float = 0.5) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax) covering the world, start and goal, plus a margin."""
        pts = [self.robot.start[:2], self.goal.pose[:2]]
        if self.world.bounds is not None:
            b = self.world.bounds
            pts += [(b[0], b[1]), (b[2], b[3])]
        for bx in self.boxes():
            pts += list(map(tuple, box_corners(*bx)))
        for c in self.circles():
            pts += [(c[0] - c[2], c[1] - c[2]), (c[0] + c[2], c[1] + c[2])]
        for poly in self.polygons():
            pts += list(map(tuple, poly))
        a = np.array(pts, dtype=np.float64)
        return (a[:, 0].min() - margin, a[:, 1].min() - margin, a[:, 0].max() + margin, a[:, 1].max() + margin)

    def planner_grid(self, resolution: float) -> OccupancyGrid:
        """The map the planner is given: ``planner.map`` if it names a file; else the world's map (if any)
        with the known primitives drawn in, or the known primitives rasterized at ``resolution``."""
        from .mapio import load_map_yaml

        if self.planner.map == "none":
            base = self.world_map()
            if base is not None:
                return OccupancyGrid(np.zeros(base.shape, np.int8), base.resolution, base.origin,
                                     f"{self.name}: map none")
            xmin, ymin, xmax, ymax = self.extent()
            shape = (max(1, math.ceil((ymax - ymin) / resolution)), max(1, math.ceil((xmax - xmin) / resolution)))
            return OccupancyGrid(np.zeros(shape, np.int8), resolution, (xmin, ymin, 0.0), f"{self.name}: map none")
        if self.planner.map != "same":
            return load_map_yaml(self.resolve_path(self.planner.map))
        base = self.world_map()
        boxes, circles, polys = self.boxes(known_only=True), self.circles(known_only=True), self.polygons(True)
        if base is None:
            return rasterize(boxes, circles, self.extent(), resolution, source=self.path or self.name,
                             polygons=polys)
        if len(boxes) or len(circles) or polys:
            drawn = rasterize(boxes, circles, base.extent_bounds, base.resolution, polygons=polys)
            base.data[drawn.data == 100] = 100
        return base


BUILTIN = resources.files("navlib") / "scenarios"


def builtin_names() -> list[str]:
    return sorted(p.name[:-5] for p in BUILTIN.iterdir() if p.name.endswith(".yaml"))


def resolve(name_or_path: str) -> Path:
    """A built-in scenario name (``default``) or a path to a YAML file."""
    p = Path(name_or_path)
    if p.suffix in (".yaml", ".yml") or p.exists():
        return p
    candidate = BUILTIN / f"{name_or_path}.yaml"
    if candidate.is_file():
        return Path(str(candidate))
    raise ScenarioError(f"scenario {name_or_path!r}: no such file, and not a built-in "
                        f"({', '.join(builtin_names())})")


def service_map(map_yaml: str | None, scenario: str | None, resolution: float) -> OccupancyGrid:
    """The map a map-using service (planner, localizer) works on: a ROS map_server YAML if given, else the
    named scenario's planner map rasterized at ``resolution``."""
    if map_yaml:
        from .mapio import load_map_yaml

        return load_map_yaml(map_yaml)
    if not scenario:
        raise ScenarioError("give a map_server map (--map) or a scenario (--scenario)")
    return load(scenario).planner_grid(resolution)


def load(name_or_path: str) -> Scenario:
    path = resolve(name_or_path)
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise ScenarioError(f"scenario {path}: cannot read ({exc.strerror})") from None
    except yaml.YAMLError as exc:
        raise ScenarioError(f"scenario {path}: not valid YAML ({exc})") from None
    if not isinstance(data, dict):
        raise ScenarioError(f"scenario {path}: top level must be a mapping")
    data.setdefault("name", Path(path).stem)
    try:
        return Scenario.model_validate({**data, "path": str(path)})
    except ValidationError as exc:
        first = exc.errors()[0]
        where = ".".join(str(p) for p in first["loc"])
        raise ScenarioError(f"scenario {path}: {where}: {first['msg']}") from None
