"""lesc_lab/robot_pace.py: a robot's pace from its physics (the check on R34's pace table)."""

from __future__ import annotations

import pytest

from lesc_core.envs.robotics import robotics_installed
from lesc_lab.robot_pace import robot_pace


def test_our_point_moves_at_most_one_metre_a_step() -> None:
    pace = robot_pace("lesc/PointMaze-v0", steps=40)
    assert pace["top_m_per_step"] == pytest.approx(1.0, abs=1e-3)  # the action box is ±1 m per step
    assert 0.0 < pace["random_median_m_per_step"] < pace["top_m_per_step"]


@pytest.mark.skipif(not robotics_installed(), reason="gymnasium-robotics is not installed")
def test_the_robotics_point_is_twenty_times_slower() -> None:
    """Its top speed (about 5 m/s at 0.01 s a step) against our Point's 1 m a step: the order of the 24× that R34's
    pace table (from replay buffers) puts between them."""
    ours, theirs = robot_pace("lesc/PointMaze-v0", steps=40), robot_pace("PointMaze_UMaze-v3", steps=100)
    ratio = ours["top_m_per_step"] / theirs["top_m_per_step"]
    assert 15 < ratio < 25, ratio
