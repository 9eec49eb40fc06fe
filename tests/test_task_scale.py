"""Task-scale settings that follow the maze (issue 34, item 1; lesc_core/task_scale.py)."""

from __future__ import annotations

from pathlib import Path

import pytest

from lesc_core.config import (
    ROBOTICS_IDS,
    TASK_DEFAULTS,
    resolve_config,
    robotics_task_defaults,
    task_scale_base,
)
from lesc_core.envs import ENV_SPECS, ROBOTICS_SPECS
from lesc_core.envs.robotics import robotics_installed
from lesc_core.planning.reach import steps_for_tau_real
from lesc_core.task_scale import (
    MAX_N_COV,
    PACE_M_PER_STEP,
    free_cells,
    map_scale,
    reference_scale,
    tau_for_steps,
)
from services.run.runio import load_config_file

ROOT = Path(__file__).resolve().parents[1]
BASE = task_scale_base()


def scale_of(cfg) -> dict:  # noqa: ANN001 - a RunConfig
    return {"c": cfg.task.c, "n_cov": cfg.task.n_cov, "r_g": cfg.task.r_g, "r_min": cfg.task.r_min,
            "delta": cfg.value.delta, "action_scale": cfg.high.action_scale, "tau": cfg.plan.tau,
            "pool_episodes": cfg.plan.pool_episodes, "reach_cell": cfg.plan.reach_cell, "edges": cfg.plan.edges}


@pytest.mark.parametrize(("env", "config", "want"), [
    ("lesc/PointMaze-v0", "point-maze.yaml", {"c": 20, "n_cov": 20, "r_g": 20.0, "r_min": 0.0, "delta": 1.0,
                                              "action_scale": 20.0, "tau": 38.0, "pool_episodes": 400,
                                              "reach_cell": 1.0, "edges": "value"}),
    ("lesc/AntMaze-v0", "ant-maze.yaml", {"c": 20, "n_cov": 100, "r_g": 20.0, "r_min": 6.0, "delta": 3.0,
                                          "action_scale": 20.0, "tau": 63.0, "pool_episodes": 2000,
                                          "reach_cell": 1.0, "edges": "experienced"}),
])
def test_our_settings_come_through_unchanged(env: str, config: str, want: dict) -> None:
    """The Point and the Ant setting (configs/*.yaml) keep exactly the values their runs were measured with."""
    cfg = resolve_config(load_config_file(ROOT / "configs" / config), env=env)
    assert scale_of(cfg) == want


def test_the_rules_are_the_identity_on_the_reference_and_on_its_geometry() -> None:
    for ref_id in ("lesc/PointMaze-v0", "lesc/AntMaze-v0"):
        ref = reference_scale(ref_id, TASK_DEFAULTS[ref_id], BASE)
        assert map_scale(ref, ENV_SPECS[ref_id], ENV_SPECS[ref_id], 0.99) == ref
    # Images: the Ant U maze with a view, the same cells, robot and T; only its published n_cov differs
    ref = reference_scale("lesc/AntMaze-v0", TASK_DEFAULTS["lesc/AntMaze-v0"], BASE)
    images = map_scale(ref, ENV_SPECS["lesc/AntMaze-v0"], ENV_SPECS["lesc/AntMazeImages-v0"], 0.99)
    assert images == ref


def test_a_maze_that_is_not_ours_follows_its_cells_and_its_robots_pace() -> None:
    gamma = 0.99
    point = ROBOTICS_SPECS["PointMaze_UMaze-v3"]
    got = robotics_task_defaults("PointMaze_UMaze-v3")
    assert got is not None
    # τ: the reference's 47.6 steps times the ratio of steps per cell, (1 m / 0.0144 m) / (4 m / 0.345 m) = 5.99
    k = steps_for_tau_real(38.0, gamma) * (1.0 / PACE_M_PER_STEP[("gymnasium-robotics", "point")]) / (
        4.0 / PACE_M_PER_STEP[("lesc", "point")])
    assert 280 < k < 290 and got["plan"]["tau"] == pytest.approx(tau_for_steps(k, gamma), abs=0.05)
    assert got["plan"]["tau"] < 1.0 / (1.0 - gamma)
    # φ-space lengths and c stay; landmarks per free cell stay (the same 7 cells as our U); the pool keeps its
    # transitions (400 episodes of 500 steps = 667 of 300); a place is at most half a 1 m cell
    assert got["task"] == {"c": 20, "n_cov": 20, "r_g": 20.0, "r_min": 0.0}
    assert got["value"] == {"delta": 1.0} and got["high"] == {"action_scale": 20.0}
    assert got["plan"]["pool_episodes"] == round(400 * 500 / point.T) == 667 and got["plan"]["reach_cell"] == 0.5
    medium = robotics_task_defaults("PointMaze_Medium-v3")
    cells = free_cells(ROBOTICS_SPECS["PointMaze_Medium-v3"])
    assert medium is not None and medium["task"]["n_cov"] == round(20 * cells / 7)
    for env in ROBOTICS_IDS:  # the Ant keeps its RND input; no derived setting plans with more than 100 landmarks
        d = robotics_task_defaults(env)
        assert d is not None and d["task"]["n_cov"] <= MAX_N_COV
        assert (d.get("rnd") == {"input": "obs_norm"}) == env.startswith("Ant")
    assert robotics_task_defaults("lesc/PointMaze-v0") is None


@pytest.mark.skipif(not robotics_installed(), reason="gymnasium-robotics not installed")
def test_a_run_on_an_adapted_maze_gets_the_derived_setting_under_the_config_file() -> None:
    """configs/ant-maze.yaml is the Ant setting on any Ant maze: its φ-unit keys (r_min 6) apply as written, the
    derived ones fill the rest."""
    cfg = resolve_config(load_config_file(ROOT / "configs" / "ant-maze.yaml"), env="AntMaze_UMaze-v5")
    derived = robotics_task_defaults("AntMaze_UMaze-v5")
    assert derived is not None
    assert cfg.plan.tau == derived["plan"]["tau"] and cfg.task.r_min == 6.0 and cfg.plan.edges == "experienced"
    assert cfg.plan.pool_episodes == derived["plan"]["pool_episodes"] and cfg.rnd.input == "obs_norm"
