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


ENV_COLUMNS = ("id", "robot", "grid", "cell", "T", "start", "goal", "r_succ", "obs", "act")


def env_rows(robotics: bool = False) -> list[dict[str, str]]:
    """One row per registered id (docs/algorithm.md §2.1): ours, then, with ``robotics``, the adapted
    gymnasium-robotics mazes in their own frame (``lesc_core/envs/robotics.py``)."""
    out = []
    for spec in _specs(robotics):
        rows, cols = spec.grid_shape
        out.append({
            "id": spec.id, "robot": spec.robot + (" + view" if spec.top_down_view else ""),
            "grid": f"{spec.layout if spec.layout != 'Images' else 'U'} {rows}×{cols}", "cell": f"{spec.cell_size:g}",
            "T": str(spec.max_episode_steps), "start": f"({spec.start[0]:g}, {spec.start[1]:g})",
            "goal": f"({spec.goal[0]:g}, {spec.goal[1]:g})", "r_succ": f"{spec.success_radius:g}",
            "obs": str(spec.obs_dim), "act": str(spec.act_dim),
        })
    return out


def env_table(robotics: bool = False) -> Table:
    """:func:`env_rows` as a rich table whose id column is never cut: in a narrow terminal or a pipe the other
    columns fold instead."""
    rows = env_rows(robotics)
    t = Table(title="lesc maze environments")
    for col in ENV_COLUMNS:
        if col == "id":
            t.add_column(col, no_wrap=True, min_width=max(len(r["id"]) for r in rows))
        else:
            t.add_column(col, justify="left" if col == "robot" else "right", overflow="fold")
    for k, row in enumerate(rows):
        if k == len(ENV_SPECS):
            t.add_section()
        t.add_row(*(row[c] for c in ENV_COLUMNS))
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
