"""Benchmark worlds as scenarios: BARN (300 cluttered fields) and MRPB (nine indoor maps).

The data is not part of the project; every loader takes the data folder (``docs/benchmarks.md`` says
where to get it; the tests use ``../shared/data/``). A loader returns an in-memory
:class:`navlib.scenario.Scenario`; the services read scenarios from files, so ``write_scenario`` puts one
on disk (maps by absolute path) for a run.

**BARN** (Perille et al. 2020; The BARN Challenge), as its README describes it: every obstacle is a
cylinder of radius 0.075 m centred on a cell of a 30 x 30 grid of 0.15 m cells, cell (r, c) at
x = -4.425 + 0.15 r, y = 5.175 + 0.15 c (Gazebo frame); the start box is three walls of the same
cylinders (x = -0.075 and x = -4.425 for y in [0.075, 5.025], y = 0.075 across); start
(-2.25, 3.0, +pi/2), goal (-2.25, 13.0), success within 1 m of the goal, 100 s time limit, any contact a
collision. Test worlds are the indices divisible by 6 (50), train the other 250. The reference path of
a world (for the score) is its ``path_i`` mapped by x = 0.15 r - 4.575, y = 0.15 c + 5.075, with the
start prepended and the goal appended, as the challenge's ``run.py`` computes it; T_opt = length / 2 m/s.

Our robot is the paper's 0.5 m circle (radius 0.25 m), not BARN's Jackal (0.508 x 0.430 m, whose
inscribed circle is 0.43 m but whose corners sweep a 0.67 m circle when it turns on the spot): the
guaranteed 0.75 m corridor leaves our robot 0.125 m a side.

**MRPB** (Wen et al. 2020): each map folder has a map_server map and ``config.txt`` of start/goal tests.
One scenario per test; the world is the folder's map (occupied cells are walls), the planner gets the
same map, except:

- ``*_partially_unknown``: the world is the *full* static map of the base folder (``office02``,
  ``shopping_mall``) and the planner is given the partially-unknown map of the folder (in which some
  obstacles are missing: 1084 occupied cells of office02 are unknown there, 1794 of shopping_mall), as
  in MRPB, where those obstacles exist in Gazebo but not in the map given to move_base;
- ``*_dynamic``: MRPB's pedestrians are Gazebo actors whose scripts are not in the data, so these run
  their start/goal tests on the base folder's static map with no pedestrians (named ``..._dynamic-static``)
  unless ``include_dynamic=False`` leaves them out;
- ``six_people``: its world (six actors and whatever else) is not in the data and no map is given for
  it, so it is left out (and listed by ``mrpb_skipped``).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import numpy as np
import yaml

from navlib.mapio import load_map_yaml, load_mrpb_tests
from navlib.scenario import Scenario, load

# --- BARN ------------------------------------------------------------------------------------------------
BARN_WORLDS = 300
BARN_CELL = 0.15
BARN_RADIUS = 0.075
BARN_ORIGIN = (-4.425, 5.175)          # centre of cell (0, 0), Gazebo frame
BARN_PATH_ORIGIN = (-4.575, 5.075)     # the reference paths' (row, col) -> Gazebo offset
BARN_START = (-2.25, 3.0, math.pi / 2)
BARN_GOAL = (-2.25, 13.0, math.pi / 2)
BARN_SUCCESS_RADIUS = 1.0             # the judge's, on the true centre (run.py ends the run there)
BARN_STACK_TOLERANCE = 0.3            # m; ours: the project default the stack gets with the goal
BARN_TIME_LIMIT = 100.0
BARN_REFERENCE_SPEED = 2.0             # m/s: T_opt = reference length / 2 m/s
BARN_TEST_EVERY = 6


class BenchmarkDataError(FileNotFoundError):
    """The benchmark data folder lacks a file a loader needs (the message says where to get it)."""


def _need(path: Path, what: str) -> Path:
    if not path.exists():
        raise BenchmarkDataError(f"{what}: {path} not found (see docs/benchmarks.md for where to get the "
                                 "BARN and MRPB data)")
    return path


def _barn_dir(data_dir: str | os.PathLike) -> Path:
    """``data_dir`` itself if it holds the BARN files, else its ``barn`` subfolder."""
    d = Path(data_dir)
    return d if (d / "barn_grids_30x30.npy").exists() else d / "barn"


@lru_cache(maxsize=4)
def _barn_grids(barn_dir: Path) -> np.ndarray:
    grids = np.load(_need(barn_dir / "barn_grids_30x30.npy", "BARN grids"))
    if grids.shape != (BARN_WORLDS, 30, 30):
        raise ValueError(f"{barn_dir / 'barn_grids_30x30.npy'}: shape {grids.shape}, expected (300, 30, 30)")
    return grids


@lru_cache(maxsize=4)
def _barn_paths(barn_dir: Path) -> dict[int, np.ndarray]:
    with np.load(_need(barn_dir / "barn_paths.npz", "BARN reference paths")) as z:
        return {int(k.split("_")[1]): np.asarray(z[k]) for k in z.files}


def _check_index(index: int) -> int:
    if not 0 <= int(index) < BARN_WORLDS:
        raise ValueError(f"BARN world index {index} is outside 0..{BARN_WORLDS - 1}")
    return int(index)


def barn_cylinders(data_dir: str | os.PathLike, index: int) -> np.ndarray:
    """(x, y, r) of every cylinder of BARN world ``index``: the grid's and the start box's."""
    grid = _barn_grids(_barn_dir(data_dir))[_check_index(index)]
    r, c = np.nonzero(grid)
    field = np.column_stack((BARN_ORIGIN[0] + BARN_CELL * r, BARN_ORIGIN[1] + BARN_CELL * c))
    ys = 0.075 + BARN_CELL * np.arange(34)               # 0.075 .. 5.025
    xs = -4.425 + BARN_CELL * np.arange(30)              # -4.425 .. -0.075
    box = np.vstack((np.column_stack((np.full(34, -0.075), ys)), np.column_stack((np.full(34, -4.425), ys)),
                     np.column_stack((xs, np.full(30, 0.075)))))
    pts = np.vstack((field, box))
    # the back wall shares its corner cylinders with the side walls: keep each centre once
    pts = np.unique(np.round(pts, 6), axis=0)
    return np.column_stack((pts, np.full(len(pts), BARN_RADIUS)))


def barn_scenario(data_dir: str | os.PathLike, index: int, *, laser: str = "urg04lx", seed: int = 0,
                  noise: float = 0.01, dropout: float = 0.0) -> Scenario:
    """BARN world ``index`` as a scenario (geometry, start, goal, 100 s limit). As in the challenge's
    run.py the run ends, a success, when the robot's true centre comes within 1 m of the goal; the stack
    itself is sent the goal point with the project's 0.3 m tolerance, as an entrant's stack would be."""
    cyl = barn_cylinders(data_dir, index)
    split = "test" if index % BARN_TEST_EVERY == 0 else "train"
    return Scenario.model_validate({
        "name": f"barn_{index:03d}",
        "description": f"BARN world {index} ({split} split), {len(cyl)} cylinders of r {BARN_RADIUS} m",
        "world": {"cylinders": [{"at": [float(x), float(y)], "radius": float(r)} for x, y, r in cyl]},
        "robot": {"start": list(BARN_START)},
        "goal": {"pose": list(BARN_GOAL), "tolerance": BARN_STACK_TOLERANCE, "success_radius": BARN_SUCCESS_RADIUS},
        "laser": {"profile": laser, "noise": noise, "dropout": dropout},
        "seed": seed,
        "time_limit": BARN_TIME_LIMIT,
    })


# The challenge's own conditions (The BARN Challenge rules; Daffan/the-barn-challenge run.py): a Jackal
# with its UST-10 laser, no map (the planner starts empty and learns what the laser sees), the pose from
# odometry (the robot is told the goal relative to its start), 1 m success radius, 100 s.
BARN_CHALLENGE_PROFILE = "jackal"
BARN_CHALLENGE_LASER = "ust10"
BARN_CHALLENGE_CONFIG = ("planner.learn_from_laser=true", "sim.pose_source=odom")


def barn_challenge_scenario(data_dir: str | os.PathLike, index: int, *, seed: int = 0) -> Scenario:
    """BARN world ``index`` as the challenge runs it: the Jackal, its UST-10, and no map for the planner
    (``planner: {map: none}``). Run it with the config items of ``BARN_CHALLENGE_CONFIG``."""
    s = barn_scenario(data_dir, index, laser=BARN_CHALLENGE_LASER, seed=seed, noise=0.0)
    return s.model_copy(update={
        "name": f"barn_challenge_{index:03d}",
        "description": s.description + "; challenge conditions: Jackal, UST-10, no map",
        "robot": s.robot.model_copy(update={"profile": BARN_CHALLENGE_PROFILE}),
        "planner": s.planner.model_copy(update={"map": "none"}),
    })


def barn_split(data_dir: str | os.PathLike, split: str) -> list[int]:
    """World indices of the ``train`` (250) or ``test`` (50: index % 6 == 0) split."""
    n = len(_barn_grids(_barn_dir(data_dir)))
    if split == "test":
        return [i for i in range(n) if i % BARN_TEST_EVERY == 0]
    if split == "train":
        return [i for i in range(n) if i % BARN_TEST_EVERY != 0]
    if split == "all":
        return list(range(n))
    raise ValueError(f"BARN split {split!r}: expected train, test or all")


@dataclass(frozen=True)
class BarnReference:
    index: int
    path: np.ndarray             # (n, 2) Gazebo frame, start and goal included
    length: float                # m
    t_opt: float                 # s = length / 2 m/s


def barn_reference(data_dir: str | os.PathLike, index: int) -> BarnReference:
    """The official reference path of world ``index``, its length and T_opt (as the challenge computes)."""
    cells = _barn_paths(_barn_dir(data_dir))[_check_index(index)].astype(np.float64)
    xy = np.column_stack((BARN_PATH_ORIGIN[0] + BARN_CELL * cells[:, 0],
                          BARN_PATH_ORIGIN[1] + BARN_CELL * cells[:, 1]))
    xy = np.vstack((BARN_START[:2], xy, BARN_GOAL[:2]))
    length = float(np.hypot(*np.diff(xy, axis=0).T).sum())
    return BarnReference(index=index, path=xy, length=length, t_opt=length / BARN_REFERENCE_SPEED)


def barn_stats(data_dir: str | os.PathLike) -> dict[int, dict[str, float]]:
    """``barn_world_stats.csv`` by world index (fill, path_len_m, optimal_time_s, clearances...)."""
    path = _need(_barn_dir(data_dir) / "barn_world_stats.csv", "BARN world stats")
    with open(path, newline="") as f:
        return {int(row["world"]): {k: float(v) for k, v in row.items() if k != "world"} for row in csv.DictReader(f)}


def barn_score(success: bool, time: float, t_opt: float, k: float = 2.0) -> float:
    """The BARN Challenge score: success * T_opt / clip(T, k T_opt, 8 T_opt) (k = 4 in 2022-23, 2 since)."""
    if t_opt <= 0:
        raise ValueError(f"T_opt must be > 0, got {t_opt}")
    if not success:
        return 0.0
    return float(t_opt / min(max(time, k * t_opt), 8.0 * t_opt))


# --- MRPB ------------------------------------------------------------------------------------------------
MRPB_STATIC = ("maze", "narrow_graph", "office01add", "office02", "room02", "shopping_mall", "track")
MRPB_TOLERANCE = 0.3            # m; MRPB's move_base goal tolerance is not in the data: the project default
MRPB_TIME_MARGIN = 60.0         # s added to the time limit
MRPB_TIME_FACTOR = 3.0          # x the shortest path at full speed


def _mrpb_dir(data_dir: str | os.PathLike) -> Path:
    d = Path(data_dir)
    return d if (d / "maze").is_dir() else d / "mrpb"


def mrpb_skipped(data_dir: str | os.PathLike) -> dict[str, str]:
    """Folders with tests that ``mrpb_scenarios`` leaves out, and why."""
    d = _mrpb_dir(data_dir)
    out = {}
    if (d / "six_people").is_dir():
        out["six_people"] = "its world (six Gazebo actors) is not in the data and no map is given for it"
    return out


def _shortest_length(grid, start: tuple[float, float], goal: tuple[float, float], radius: float) -> float:
    """Length (m) of the shortest 8-connected path between start and goal over cells at least
    ``radius`` from occupied cells (unknown counts as free); the straight line if there is none."""
    from scipy import ndimage
    from skimage.graph import MCP_Geometric

    occupied = grid.data == 100
    far = ndimage.distance_transform_edt(~occupied) * grid.resolution >= radius
    cost = np.where(far, 1.0, np.inf)
    (r0, c0), (r1, c1) = grid.world_to_cell([start, goal]).tolist()
    straight = math.hypot(goal[0] - start[0], goal[1] - start[1])
    rows, cols = cost.shape
    if not (0 <= r0 < rows and 0 <= c0 < cols and 0 <= r1 < rows and 0 <= c1 < cols):
        return straight
    cost[r0, c0] = cost[r1, c1] = 1.0
    mcp = MCP_Geometric(cost, fully_connected=True)
    cum, _ = mcp.find_costs([(r0, c0)], [(r1, c1)])
    length = float(cum[r1, c1]) * grid.resolution
    return length if math.isfinite(length) else straight


def mrpb_scenarios(data_dir: str | os.PathLike, *, laser: str = "urg04lx", seed: int = 0, noise: float = 0.01,
                   include_dynamic: bool = True, max_speed: float = 0.5, robot_radius: float = 0.25
                   ) -> list[Scenario]:
    """One scenario per MRPB start/goal test (see the module docstring for the special folders).
    The time limit is 60 s + 3 x the shortest path (robot radius from walls) at ``max_speed``."""
    d = _mrpb_dir(data_dir)
    folders: list[tuple[str, Path, Path, Path]] = []      # (name, tests folder, world map, planner map)
    for name in sorted(p.name for p in d.iterdir() if p.is_dir()) if d.is_dir() else []:
        base = name.removesuffix("_partially_unknown").removesuffix("_dynamic")
        if name in MRPB_STATIC:
            folders.append((name, d / name, d / name / "map.yaml", d / name / "map.yaml"))
        elif name.endswith("_partially_unknown") and base in MRPB_STATIC:
            folders.append((name, d / name, d / base / "map.yaml", d / name / "map.yaml"))
        elif name.endswith("_dynamic") and base in MRPB_STATIC and include_dynamic:
            folders.append((f"{name}-static", d / name, d / base / "map.yaml", d / base / "map.yaml"))
    if not folders:
        raise BenchmarkDataError(f"MRPB: no map folders under {d} (see docs/benchmarks.md)")
    out = []
    for name, tests_dir, world_map, planner_map in folders:
        world_map = _need(world_map, f"MRPB {name} world map").resolve()
        planner_map = _need(planner_map, f"MRPB {name} planner map").resolve()
        world_grid = _cached_map(str(world_map))
        for k, (start, goal) in enumerate(load_mrpb_tests(tests_dir), start=1):
            length = _shortest_length(world_grid, start[:2], goal[:2], robot_radius)
            desc = f"MRPB {name} test {k}"
            if planner_map != world_map:
                desc += f"; the planner is given {planner_map.parent.name}/map.yaml (obstacles missing)"
            if name.endswith("-static"):
                desc += "; MRPB's pedestrians (Gazebo actors) are not simulated"
            out.append(Scenario.model_validate({
                "name": f"mrpb_{name}_{k}",
                "description": desc,
                "world": {"map": str(world_map)},
                "planner": {"map": "same" if planner_map == world_map else str(planner_map)},
                "robot": {"start": list(start)},
                "goal": {"pose": list(goal), "tolerance": MRPB_TOLERANCE},
                "laser": {"profile": laser, "noise": noise},
                "seed": seed,
                "time_limit": round(MRPB_TIME_MARGIN + MRPB_TIME_FACTOR * length / max_speed, 1),
            }))
    return out


@lru_cache(maxsize=16)
def _cached_map(path: str):
    return load_map_yaml(path)


# --- scenarios on disk -----------------------------------------------------------------------------------
def write_scenario(scenario: Scenario, folder: str | os.PathLike) -> Scenario:
    """Write ``scenario`` as ``folder/<name>.yaml`` (map paths made absolute) and load it back, so the
    services can be given the file."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    data = scenario.model_dump(by_alias=True, exclude={"path"}, mode="json")
    for section, key in (("world", "map"), ("planner", "map")):
        value = data.get(section, {}).get(key)
        if value and value not in ("same", "none"):
            data[section][key] = str(scenario.resolve_path(value).resolve())
    path = folder / f"{scenario.name}.yaml"
    path.write_text(yaml.safe_dump(data, sort_keys=False))
    return load(str(path))
