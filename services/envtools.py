"""Environment listing and maze plots (``lesc envs [--plot DIR]``).

:func:`draw_maze` is the reusable piece: later figures (trajectories, landmarks) draw on top of it.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

from matplotlib.figure import Figure
from matplotlib.patches import Circle, Rectangle
from rich.table import Table

from lesc_core.envs import ENV_SPECS, ROBOTICS_SPECS, MazeEnvSpec, MazeGeometry, env_spec, geometry_of

if TYPE_CHECKING:
    from matplotlib.axes import Axes


def _specs(robotics: bool) -> list[MazeEnvSpec]:
    return [*ENV_SPECS.values(), *(ROBOTICS_SPECS.values() if robotics else ())]


def env_table(robotics: bool = False) -> Table:
    """A rich table of the registered ids and their key numbers (docs/algorithm.md §2.1); ``robotics`` adds the adapted
    gymnasium-robotics mazes below ours, in their own frame (``lesc_core/envs/robotics.py``)."""
    t = Table(title="lesc maze environments")
    for col in ("id", "robot", "grid", "cell", "T", "start", "goal", "r_succ", "obs", "act"):
        t.add_column(col, justify="left" if col in ("id", "robot") else "right")
    for k, spec in enumerate(_specs(robotics)):
        if k == len(ENV_SPECS):
            t.add_section()
        rows, cols = spec.grid_shape
        t.add_row(
            spec.id,
            spec.robot + (" + view" if spec.top_down_view else ""),
            f"{spec.layout if spec.layout != 'Images' else 'U'} {rows}×{cols}",
            f"{spec.cell_size:g}",
            str(spec.max_episode_steps),
            f"({spec.start[0]:g}, {spec.start[1]:g})",
            f"({spec.goal[0]:g}, {spec.goal[1]:g})",
            f"{spec.success_radius:g}",
            str(spec.obs_dim),
            str(spec.act_dim),
        )
    return t


def draw_maze(
    ax: Axes,
    env_id_or_geometry: str | MazeGeometry,
    goal: tuple[float, float] | None = None,
    success_radius: float | None = None,
    show_start: bool = True,
    show_block: bool = True,
    title: str | None = None,
) -> MazeGeometry:
    """Draw walls, blocks (initial cells), start, goal and the success circle on ``ax`` in world units.

    Args:
        ax: matplotlib axes.
        env_id_or_geometry: a registered id (goal and radius from its spec) or a geometry
            (goal defaults to its ``g`` cell, radius to 1.5).
        goal: override of the goal xy.
        success_radius: override of r_succ.
        show_start: mark the fixed start ((0, 0) on our mazes).
        show_block: draw the movable blocks at their initial cells.
        title: axes title (default: the id).
    Returns:
        The geometry used (handy for further overlays).
    """
    if isinstance(env_id_or_geometry, str):
        spec = env_spec(env_id_or_geometry)
        geom = geometry_of(spec.id)
        goal = spec.goal if goal is None else goal
        success_radius = spec.success_radius if success_radius is None else success_radius
        title = spec.id if title is None else title
    else:
        geom = env_id_or_geometry
        goal = geom.goal_xy if goal is None else goal
        success_radius = 1.5 if success_radius is None else success_radius
    s = geom.cell_size
    for x, y, w, h in geom.wall_rects():
        ax.add_patch(Rectangle((x, y), w, h, facecolor="0.35", edgecolor="0.25", linewidth=0.5, zorder=1))
    if show_block:
        for k, (x, y) in enumerate(geom.centers(geom.block_cells())):
            ax.add_patch(
                Rectangle(
                    (x - s / 2, y - s / 2),
                    s,
                    s,
                    facecolor="tab:red",
                    alpha=0.6,
                    zorder=2,
                    label="block" if k == 0 else None,
                )
            )
    if show_start:
        ax.plot(*geom.start_xy, marker="o", color="tab:blue", markersize=8, zorder=4, label="start")
    if goal is not None:
        ax.plot(goal[0], goal[1], marker="*", color="tab:green", markersize=12, zorder=4, label="goal")
        ax.add_patch(
            Circle(goal, success_radius, fill=False, linestyle="--", edgecolor="tab:green", linewidth=1.2, zorder=3)
        )
    x0, x1, y0, y1 = geom.extent
    ax.set_xlim(x0, x1)
    ax.set_ylim(y0, y1)
    ax.set_aspect("equal")
    ax.set_xlabel("x")
    ax.set_ylabel("y")
    if title:
        ax.set_title(title)
    return geom


def plot_layouts(out_dir: Path, robotics: bool = False) -> list[Path]:
    """Write one PNG per registered id to ``out_dir`` (``lesc_<Name>-v0.png``; ``robotics`` adds the adapted
    gymnasium-robotics mazes, ``<id>.png``); returns the paths."""
    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    paths: list[Path] = []
    for spec in _specs(robotics):
        fig = Figure(figsize=(5, 5))  # pyplot-free: Agg canvas, no global backend switch
        ax = fig.subplots()
        draw_maze(
            ax,
            spec.id,
            title=f"{spec.id}  (s={spec.cell_size:g}, T={spec.max_episode_steps}, r={spec.success_radius:g})",
        )
        ax.title.set_fontsize(9)
        ax.legend(loc="upper right", fontsize=7, framealpha=0.8)
        ax.grid(True, linewidth=0.3, alpha=0.5)
        path = out_dir / f"{spec.id.replace('/', '_')}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=100)
        paths.append(path)
    return paths
