"""Trajectory pictures in the style of the paper's Fig. 7: obstacles, the path coloured by the active
behavior, the global plan, start, goal and collisions."""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # no display needed; a run writes a PNG
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

from navlib.geometry import box_corners  # noqa: E402

MODULE_COLOURS = {
    "IDLE": "#999999", "GTM": "#1f77b4", "FSTM": "#ff7f0e", "CFM": "#2ca02c", "PRM": "#9467bd",
    "WM": "#d62728", "DWA": "#17becf",
    "VFF": "#8c564b", "VFH": "#e377c2", "EBAND": "#bcbd22",
}


def plot_scenario_run(path: str | Path, scen, result, title: str) -> Path:
    """``plot_run`` for a run of scenario ``scen`` (navlib.scenario.Scenario) with its ``RunResult``:
    the world, the plan, the moving obstacles, the path by module and the localizer's estimate."""
    return plot_run(path, boxes=scen.boxes(), circles=scen.circles(),
                    trajectory=np.asarray(result.trajectory)[:, 1:3], modules=result.modules,
                    plan=np.asarray(result.plan) if result.plan else None, start=scen.robot.start,
                    goal=scen.goal.pose, goal_tolerance=scen.goal.radius,
                    collisions=np.asarray(result.collision_points) if result.collision_points else None,
                    grid=scen.world_map(), title=title, moving=list(scen.moving), estimate=result.estimate)


def plot_run(path: str | Path, *, boxes: np.ndarray, circles: np.ndarray, trajectory: np.ndarray,
             modules: list[str] | None = None, plan: np.ndarray | None = None,
             start: tuple[float, float, float] | None = None, goal: tuple[float, float, float] | None = None,
             goal_tolerance: float = 0.3, collisions: np.ndarray | None = None, robot_radius: float = 0.25,
             grid=None, title: str = "", moving: list | None = None, estimate: list | np.ndarray | None = None) -> Path:
    """Write the picture; ``trajectory`` is N x 2+ (x, y, ...), ``modules`` the active module per row,
    ``estimate`` where the robot believed it was, over the true path: rows (t, x, y, yaw) as
    ``RunResult.estimate`` holds the localizer's poses (empty or None: not drawn)."""
    fig, ax = plt.subplots(figsize=(8, 6), dpi=110)
    if grid is not None:
        xmin, xmax, ymin, ymax = grid.extent
        occ = np.where(grid.data == 100, 1.0, np.where(grid.data < 0, 0.5, 0.0))
        ax.imshow(occ, origin="lower", extent=(xmin, xmax, ymin, ymax), cmap="Greys", vmin=0, vmax=1.6,
                  interpolation="nearest")
    for b in np.asarray(boxes).reshape(-1, 5):
        ax.add_patch(Polygon(box_corners(*b), closed=True, fc="#555555", ec="#333333", lw=0.5))
    for x, y, r in np.asarray(circles).reshape(-1, 3):
        ax.add_patch(Circle((x, y), r, fc="#555555", ec="#333333", lw=0.5))
    for i, m in enumerate(moving or []):
        # A moving obstacle: its walking path, and its circle where it starts.
        wp = np.asarray(m.waypoints, dtype=float)
        closed = np.vstack((wp, wp[:1])) if m.loop else wp
        ax.plot(closed[:, 0], closed[:, 1], ls=":", lw=1.0, color="#aa5500", label="person's path" if i == 0 else None)
        ax.add_patch(Circle(tuple(wp[0]), m.radius, fc="#f4c28f", ec="#aa5500", lw=0.8, alpha=0.7))
    if plan is not None and len(plan):
        ax.plot(plan[:, 0], plan[:, 1], ls="--", lw=1.0, color="#444444", label="global plan")
    traj = np.asarray(trajectory)
    if len(traj):
        if modules and len(modules) == len(traj):
            seen = set()
            # One segment per run of the same module, so the legend shows each module once.
            start_i = 0
            for i in range(1, len(traj) + 1):
                if i == len(traj) or modules[i] != modules[start_i]:
                    m = modules[start_i]
                    seg = traj[start_i:min(i + 1, len(traj)), :2]
                    colour = MODULE_COLOURS.get(m, "k")
                    ax.plot(seg[:, 0], seg[:, 1], lw=2.2, color=colour,
                            label=m if m not in seen else None, solid_capstyle="round")
                    if m not in ("IDLE",) and np.ptp(seg, axis=0).max() < 0.05 and i - start_i > 1:
                        # A module that held the robot in place (WM waiting, PRM asking) has no length
                        # to show: mark the spot instead.
                        ax.plot(seg[0, 0], seg[0, 1], marker="o", ms=9, mfc=colour, mec="k", ls="none")
                    seen.add(m)
                    start_i = i
        else:
            ax.plot(traj[:, 0], traj[:, 1], lw=2.2, color=MODULE_COLOURS["GTM"], label="trajectory")
        ax.add_patch(Circle(tuple(traj[-1, :2]), robot_radius, fc="none", ec="k", lw=1.0))
    if estimate is not None and len(estimate):
        est = np.asarray(estimate)
        ax.plot(est[:, 1], est[:, 2], ls=":", lw=1.0, color="k", label="localizer's estimate")
    if start is not None:
        ax.plot(start[0], start[1], marker="o", ms=8, color="#2ca02c", mec="k", ls="none", label="start")
    if goal is not None:
        ax.plot(goal[0], goal[1], marker="*", ms=14, color="#ffd700", mec="k", ls="none", label="goal")
        ax.add_patch(Circle(goal[:2], goal_tolerance, fc="none", ec="#b8860b", ls=":", lw=1.0))
    if collisions is not None and len(collisions):
        c = np.asarray(collisions).reshape(-1, 2)
        ax.plot(c[:, 0], c[:, 1], marker="x", ms=10, mew=2.5, color="red", ls="none", label="collision")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    if title:
        ax.set_title(title, fontsize=10)
    ax.legend(loc="best", fontsize=7, framealpha=0.8)
    ax.grid(True, lw=0.3, alpha=0.5)
    fig.tight_layout()
    out = Path(path)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out)
    plt.close(fig)
    return out
