"""lesc_lab/route_walk.py: an oracle high level on a real checkpoint with its buffer."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from lesc_lab.route_walk import Oracle, PhiAtPoint
from services.run.runio import find_checkpoint
from tests.test_trainer import make_cfg, train


def test_phi_at_point_is_the_median_of_the_nearest_states() -> None:
    xy = np.array([[0.0, 0.0], [0.1, 0.0], [0.0, 0.1], [5.0, 5.0]])
    phi = np.array([[1.0, 1.0], [2.0, 2.0], [3.0, 3.0], [100.0, 100.0]])
    at = PhiAtPoint(xy, phi, k=3)
    assert np.allclose(at(np.array([0.02, 0.02])), [2.0, 2.0])
    assert at(np.array([0.0, 0.0])).dtype == np.float32


def test_oracle_walks_a_checkpoint(tmp_path: Path) -> None:
    cfg = make_cfg(steps=1000, extra=["eval.episodes=1", "plan.min_pool_episodes=1"])
    train(tmp_path, cfg, save_buffer=True)
    oracle = Oracle(find_checkpoint(tmp_path, "latest"), clearance=0.5, finetune_low=3, relabel=0.5)
    frontier = oracle.frontier()
    assert "train" in frontier and all(v >= 0.0 for v in frontier.values())
    row = oracle.walk(lead=1.0, episodes=1)
    assert 0.0 <= row["success_rate"] <= 1.0 and 1 <= row["steps_mean"] <= oracle.cfg.horizon()
    assert 0 <= row["best_step_median"] <= row["steps_mean"] and row["route_m"] > 0.0
    assert row["left_m"] == pytest.approx(row["route_m"] - row["progress_m"])
    assert 0.0 <= row["clipped_share"] <= 1.0
    assert row["offset_phi_mean"] <= np.sqrt(2) * oracle.cfg.high.action_scale
    tight = oracle.walk(lead=1.0, episodes=1, scale=1e-3)  # a box that tiny holds the subgoal at φ(s_t)
    assert tight["offset_phi_mean"] <= np.sqrt(2) * 1e-3 + 1e-6
    oracle.actor.close()
