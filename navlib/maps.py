"""Occupancy grids: the planner's map, and worlds made of primitives rasterized into one.

Conventions follow ROS ``nav_msgs/OccupancyGrid``: ``data[row, col]`` with row 0 at the bottom
(``origin`` y), column 0 at ``origin`` x; values 0 = free, 100 = occupied, -1 = unknown.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .distance import nearest_gaps

FREE, OCCUPIED, UNKNOWN = 0, 100, -1


@dataclass
class OccupancyGrid:
    data: np.ndarray            # int8 (rows, cols)
    resolution: float           # m per cell
    origin: tuple[float, float, float] = (0.0, 0.0, 0.0)  # pose of cell (0, 0)'s lower-left corner
    source: str = ""            # where it came from, for error messages

    def __post_init__(self):
        if self.resolution <= 0:
            raise ValueError(f"{self.source or 'map'}: resolution must be > 0, got {self.resolution}")
        if self.origin[2] != 0.0:
            raise ValueError(f"{self.source or 'map'}: rotated map origins (yaw {self.origin[2]}) "
                             "are not supported")
        self.data = np.ascontiguousarray(self.data, dtype=np.int8)

    @property
    def shape(self) -> tuple[int, int]:
        return self.data.shape  # type: ignore[return-value]

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(xmin, xmax, ymin, ymax) in metres, for plotting."""
        x0, y0 = self.origin[0], self.origin[1]
        rows, cols = self.shape
        return (x0, x0 + cols * self.resolution, y0, y0 + rows * self.resolution)

    @property
    def extent_bounds(self) -> tuple[float, float, float, float]:
        """(xmin, ymin, xmax, ymax), the order ``rasterize`` takes."""
        xmin, xmax, ymin, ymax = self.extent
        return (xmin, ymin, xmax, ymax)

    def occupied_boxes(self) -> np.ndarray:
        """Occupied cells merged into boxes (cx, cy, sx, sy, 0), one per horizontal run of cells in a row,
        for building the simulator's walls from a map (thousands of boxes, not one per cell)."""
        occ = self.data == OCCUPIED
        rows = []
        for r in np.flatnonzero(occ.any(axis=1)):
            line = np.concatenate(([False], occ[r], [False])).astype(np.int8)
            edges = np.flatnonzero(np.diff(line))
            starts, ends = edges[0::2], edges[1::2]
            rows.append(np.column_stack((np.full(len(starts), r), starts, ends)))
        if not rows:
            return np.zeros((0, 5))
        runs = np.vstack(rows).astype(np.float64)
        res = self.resolution
        cx = self.origin[0] + (runs[:, 1] + runs[:, 2]) / 2 * res
        cy = self.origin[1] + (runs[:, 0] + 0.5) * res
        return np.column_stack((cx, cy, (runs[:, 2] - runs[:, 1]) * res, np.full(len(runs), res), np.zeros(len(runs))))

    def world_to_cell(self, xy) -> np.ndarray:
        """World (x, y) points -> integer (row, col) cells (may lie outside the grid)."""
        p = np.atleast_2d(np.asarray(xy, dtype=np.float64))
        col = np.floor((p[:, 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((p[:, 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.column_stack((row, col))

    def cell_to_world(self, rc) -> np.ndarray:
        """(row, col) cells -> world (x, y) of their centres."""
        c = np.atleast_2d(np.asarray(rc, dtype=np.float64))
        return np.column_stack((self.origin[0] + (c[:, 1] + 0.5) * self.resolution,
                                self.origin[1] + (c[:, 0] + 0.5) * self.resolution))

    def inside(self, rc) -> np.ndarray:
        c = np.atleast_2d(rc)
        return (c[:, 0] >= 0) & (c[:, 0] < self.shape[0]) & (c[:, 1] >= 0) & (c[:, 1] < self.shape[1])

    def cell_centres(self) -> np.ndarray:
        rows, cols = self.shape
        r, c = np.mgrid[0:rows, 0:cols]
        return self.cell_to_world(np.column_stack((r.ravel(), c.ravel())))


def rasterize(boxes: np.ndarray, circles: np.ndarray, bounds: tuple[float, float, float, float],
              resolution: float, source: str = "", polygons: list[np.ndarray] = ()) -> OccupancyGrid:
    """Cells whose centre lies within half a cell of any box or circle are occupied; the rest free.

    ``bounds`` = (xmin, ymin, xmax, ymax) of the grid. Half a cell of slack means a thin wall is never
    lost between cell centres; the planner's inflation adds the robot on top.
    """
    xmin, ymin, xmax, ymax = bounds
    cols = max(1, int(math.ceil((xmax - xmin) / resolution)))
    rows = max(1, int(math.ceil((ymax - ymin) / resolution)))
    grid = OccupancyGrid(np.zeros((rows, cols), np.int8), resolution, (xmin, ymin, 0.0), source)
    centres = grid.cell_centres()
    slack = resolution / 2.0
    occupied = nearest_gaps(centres, boxes, circles, slack) <= slack
    if polygons:
        from matplotlib.path import Path as MplPath

        for poly in polygons:
            # Inside, or within half a cell of the outline (radius > 0 grows a counter-clockwise path).
            path = MplPath(np.vstack((poly, poly[:1])), closed=True)
            inside = path.contains_points(centres, radius=slack) | path.contains_points(centres, radius=-slack)
            occupied |= inside
    grid.data[occupied.reshape(rows, cols)] = OCCUPIED
    return grid
