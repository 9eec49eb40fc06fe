"""lesc_lab/phi_scale.py: the least-squares fit of φ against xy, globally and per maze cell."""

from __future__ import annotations

import numpy as np

from lesc_core.envs import geometry_of
from lesc_lab.phi_scale import linear_fits


def test_linear_fits_recover_a_rotated_scaled_map_per_cell() -> None:
    """φ = 5·R(−60°)·xy + b over the U's free cells: R² 1 everywhere, rotation −60°, singular values 5;
    a map that turns by 90° in one cell shows that cell's own rotation and a global R² below 1."""
    env = "lesc/AntMaze-v0"
    geom = geometry_of(env)
    rng = np.random.default_rng(0)
    centres = geom.centers(geom.free_cells())
    xy = np.concatenate([c + rng.uniform(-1.5, 1.5, (800, 2)) for c in centres])
    th = np.radians(-60.0)
    rot = np.array([[np.cos(th), -np.sin(th)], [np.sin(th), np.cos(th)]])
    phi = 5.0 * xy @ rot.T + np.array([3.0, -1.0])
    fits = linear_fits(xy, phi, env)
    assert fits["all"]["r2"] > 0.999
    cells = [k for k in fits if k.startswith("cell")]
    assert len(cells) == len(centres)
    for k in cells:
        assert abs(fits[k]["rotation_deg"] + 60.0) < 1e-6 and np.allclose(fits[k]["singular_values"], 5.0)
    turned = np.linalg.norm(xy - centres[0], axis=1) < 2.2
    phi[turned] = (phi[turned] - phi[turned].mean(0)) @ np.array([[0.0, -1.0], [1.0, 0.0]]).T + phi[turned].mean(0)
    fits = linear_fits(xy, phi, env)
    assert fits["all"]["r2"] < 0.999
    first = f"cell ({centres[0][0]:g}, {centres[0][1]:g})"
    assert abs(fits[first]["rotation_deg"] - 30.0) < 1e-6


def test_fold_measures_tell_a_faithful_phi_from_one_that_folds_the_goal_arm_onto_the_start() -> None:
    """φ = 3·xy keeps the U's order; φ that mirrors the goal's arm onto the start's does not."""
    from lesc_lab.phi_scale import fold_measures

    env = "lesc/AntMaze-v0"
    geom = geometry_of(env)
    rng = np.random.default_rng(0)
    xy = np.concatenate([c + rng.uniform(-1.9, 1.9, (600, 2)) for c in geom.centers(geom.free_cells())])
    faithful = fold_measures(xy, 3.0 * xy, env, delta=0.5)  # the goal cell's centre, (0, 8)
    assert faithful["median_along_m_of_50_phi_nearest_goal"] < 2.0
    assert faithful["spearman_phi_to_goal_vs_along"] > 0.5
    assert faithful["close_pairs_two_cells_apart"] == 0.0
    mirrored = xy.copy()
    top = xy[:, 1] > 4.0
    mirrored[top, 1] = 8.0 - xy[top, 1]  # the goal's arm lies on the start's
    folded = fold_measures(xy, 3.0 * mirrored, env, delta=0.5)
    assert folded["median_along_m_of_50_phi_nearest_goal"] > 10.0
    assert folded["close_pairs_two_cells_apart"] > 0.1 and folded["spearman_phi_to_goal_vs_along"] < 0.3
