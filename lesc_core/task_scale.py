"""Task-scale settings that follow the maze: one rule, from the env spec, for a maze that is not ours.

Our six mazes are the **references**: their task defaults (``lesc_core.config.TASK_DEFAULTS``) are the published
(HIGL: c, n_cov) or measured (R2, R9) values, and ``configs/point-maze.yaml`` / ``configs/ant-maze.yaml`` add the
measured keys of the Point and the Ant setting. Those settings are fixed before the held-out runs (issue 33), so
:func:`derive_task_scale` returns them unchanged for our ids. Any other maze (the adapted gymnasium-robotics ids, or
a new one) takes the setting of the U maze of its robot kind, mapped by the rules below. Each rule is stated in
physical units; lengths are metres, time is env steps.

- **φ-space lengths stay as they are**: r_g (``task.r_g``), r_min (``task.r_min``), δ (``value.delta``) and the
  subgoal box (``high.action_scale``). φ's unit is set by the triplet margin (docs/algorithm.md §3.5): c steps of
  the behaviour apart ≈ √2, a unit of *time*, not of length, so the same numbers ask for the same share of a
  segment on any maze. Measured at k = c = 20 steps (``lesc_lab/phi_scale.py``, bench/results/probes/phi_scale_*):
  median ‖Δφ‖ 4.41 on our Point Maze (2.19 m), 5.52 on PointMaze_UMaze-v3 (0.27 m) — 8 times fewer metres, the
  same φ-units.
- **c stays** the reference's (20): it is the same time in the same φ-units.
- **n_cov follows the number of free cells**: the reference's landmarks per free cell (Point U 20 / 7, Ant U 100 / 7),
  so FPS landmarks sit as many per corridor cell, rounded, and at most :data:`MAX_N_COV`.
- **τ follows the time to cross a cell.** −V counts the low level's steps (Eq. 3: V(k) = −(1 − γ^k)/(1 − γ)), and
  landmarks are as many per cell as on the reference, so an edge spans the same share of a cell: the reference's
  k(τ) (``planning.reach.steps_for_tau_real``) times the ratio of steps per cell, s / u, with u the robot model's pace
  (:data:`PACE_M_PER_STEP`). τ = (1 − γ^k)/(1 − γ), below the clamp 1/(1 − γ).
- **The pool holds as many transitions**: ``plan.pool_episodes`` × T_ref / T.
- **Places for the experienced edges** (``plan.reach_cell``, R22): R22's 1 m, at most half a cell, so a place
  never spans a wall cell.
- **Robot kind, not scale**: the Ant's RND input (R8, ``rnd.input = obs_norm``) goes with the Ant.

Budgets (``max_env_steps``) are the maze's: :data:`BUDGETS` (1M for a U maze, 3M for the larger ones).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

from lesc_core.envs import ENV_SPECS, ROBOTICS_SPECS, MazeEnvSpec, RoboticsMazeSpec, parse_layout
from lesc_core.planning.reach import steps_for_tau_real

PACE_M_PER_STEP: dict[tuple[str, str], float] = {
    ("lesc", "point"): 0.3453,
    ("lesc", "ant"): 0.05536,
    ("gymnasium-robotics", "point"): 0.01441,
    ("gymnasium-robotics", "ant"): 0.05536 * 0.05 / 0.2,
}
"""u: a robot model's pace, the median xy distance of one env step over a trained run's replay buffer
(``lesc_lab/phi_scale.py``, k = 1): our Point 0.345 m (Point Maze s0 at 300k, bench/results/probes/
phi_scale_PointMaze-v0.json), our Ant 0.055 m (Ant Maze U s0 at 153.5k, phi_scale_AntMaze-v0.json),
gymnasium-robotics' Point 0.0144 m (PointMaze_UMaze-v3 s0 at 200k, phi_scale_PointMaze_UMaze-v3.json).
gymnasium-robotics' Ant is not measured yet: our Ant's pace in metres per second, 0.277 m/s, at its env step of
0.05 s (5 × 0.01 s; ours 10 × 0.02 s), 0.0138 m. Checked against the physics (``lesc_lab/robot_pace.py``,
bench/results/probes/robot_pace.json): our Point's top speed is 1 m a step and gymnasium-robotics' Point's 0.052 m,
19× apart, against the 24× here, so the Point's τ rule does not rest on how far the measured run got."""

MAX_N_COV = 100
"""The most landmarks a derived setting plans with: the most any of ours uses (Ant U, R9). A decision evaluates V on
(n_cov + 2)² pairs, so the density rule's 371 and 657 on the larger Ant mazes would cost 14× and 43× Ant U's."""

REFERENCES: dict[str, str] = {"point": "lesc/PointMaze-v0", "ant": "lesc/AntMaze-v0"}
"""Robot kind → the reference maze whose setting a new maze of that kind maps from."""

BUDGETS: dict[str, int] = {"UMaze": 1_000_000, "Medium": 3_000_000, "Large": 3_000_000}
"""gymnasium-robotics map → ``max_env_steps`` (ours: FourRooms' 3M for the larger mazes)."""

ANT_KIND: dict[str, Any] = {"rnd": {"input": "obs_norm"}}
"""What goes with the Ant whatever the maze (R8)."""


@dataclass(frozen=True)
class TaskScale:
    """The task-scale settings of one maze (φ-space lengths in φ-units, τ on the −V scale, reach_cell in metres)."""

    c: int
    n_cov: int
    r_g: float
    r_min: float
    delta: float
    action_scale: float
    tau: float
    pool_episodes: int
    reach_cell: float

    def overrides(self) -> dict[str, Any]:
        """The settings as a config dict (``task``, ``value``, ``high``, ``plan``)."""
        return {"task": {"c": self.c, "n_cov": self.n_cov, "r_g": self.r_g, "r_min": self.r_min},
                "value": {"delta": self.delta}, "high": {"action_scale": self.action_scale},
                "plan": {"tau": self.tau, "pool_episodes": self.pool_episodes, "reach_cell": self.reach_cell}}


def model_family(spec: MazeEnvSpec) -> str:
    """``"gymnasium-robotics"`` for an adapted id, ``"lesc"`` for ours."""
    return "gymnasium-robotics" if isinstance(spec, RoboticsMazeSpec) else "lesc"


def free_cells(spec: MazeEnvSpec) -> int:
    """Cells of the layout that are not wall (a movable block's cell counts as free)."""
    return int((parse_layout(spec.grid) != "1").sum())


def steps_per_cell(spec: MazeEnvSpec) -> float:
    """s / u: env steps the robot takes to cross one cell at its pace."""
    return spec.cell_size / PACE_M_PER_STEP[(model_family(spec), spec.robot)]


def tau_for_steps(k: float, gamma: float) -> float:
    """−V of a goal k steps away, (1 − γ^k)/(1 − γ) (Eq. 3 with reaching terminal)."""
    return (1.0 - gamma**k) / (1.0 - gamma)


def reference_scale(env_id: str, defaults: dict[str, Any], base: dict[str, Any]) -> TaskScale:
    """A reference maze's setting: its task defaults over the config fields' defaults ``base``."""
    def pick(section: str, key: str) -> Any:
        return defaults.get(section, {}).get(key, base[section][key])

    return TaskScale(c=pick("task", "c"), n_cov=pick("task", "n_cov"), r_g=pick("task", "r_g"),
                     r_min=pick("task", "r_min"), delta=pick("value", "delta"),
                     action_scale=pick("high", "action_scale"), tau=pick("plan", "tau"),
                     pool_episodes=pick("plan", "pool_episodes"), reach_cell=pick("plan", "reach_cell"))


def map_scale(ref: TaskScale, ref_spec: MazeEnvSpec, spec: MazeEnvSpec, gamma: float) -> TaskScale:
    """The module docstring's rules: the reference's setting carried to ``spec``."""
    k_ref = steps_for_tau_real(ref.tau, gamma)
    if math.isinf(k_ref):
        raise ValueError(f"the reference's tau={ref.tau} is at or past the clamp 1/(1 - gamma) = {1 / (1 - gamma):g}")
    k = k_ref * steps_per_cell(spec) / steps_per_cell(ref_spec)
    tau = tau_for_steps(k, gamma)
    return TaskScale(
        c=ref.c, n_cov=min(MAX_N_COV, max(1, round(ref.n_cov * free_cells(spec) / free_cells(ref_spec)))), r_g=ref.r_g,
        r_min=ref.r_min, delta=ref.delta, action_scale=ref.action_scale, tau=round(tau, 1),
        pool_episodes=max(1, round(ref.pool_episodes * ref_spec.T / spec.T)),
        reach_cell=min(ref.reach_cell, spec.cell_size / 2))


def derive_task_scale(env_id: str, task_defaults: dict[str, dict[str, Any]], base: dict[str, Any],
                      gamma: float) -> dict[str, Any]:
    """Per-task defaults for ``env_id`` (a config dict): ours from ``task_defaults`` unchanged, any other maze
    mapped from the reference of its robot kind (module docstring). ``base``: the config fields' defaults by
    section; ``gamma``: the discount V uses."""
    if env_id in task_defaults:
        return task_defaults[env_id]
    spec = ROBOTICS_SPECS.get(env_id.removeprefix("lesc/"))
    if spec is None:
        raise KeyError(env_id)
    ref_id = REFERENCES[spec.robot]
    ref = reference_scale(ref_id, task_defaults[ref_id], base)
    out = map_scale(ref, ENV_SPECS[ref_id], spec, gamma).overrides()
    if spec.robot == "ant":
        out |= ANT_KIND
    map_name = spec.id.split("_")[1].split("-")[0]
    return out | {"max_env_steps": BUDGETS[map_name]}
