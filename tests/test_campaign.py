"""bench/campaign.py: the committed plan loads, and --only picks entries by dir prefix or group."""

from __future__ import annotations

import pytest

from bench.campaign import DEFAULT_PLAN, load_plan, select_entries


def test_committed_plan_loads_with_unique_dirs() -> None:
    plan = load_plan(DEFAULT_PLAN)
    dirs = [r["dir"] for r in plan]
    assert len(dirs) == len(set(dirs))
    assert all(d.startswith(("long/", "ab/")) for d in dirs)


def test_only_matches_dirs_by_prefix_and_groups_by_substring() -> None:
    plan = load_plan(DEFAULT_PLAN)
    assert [r["dir"] for r in select_entries(plan, ["long/AntMaze-v0-lesc-s0"])] == ["long/AntMaze-v0-lesc-s0"]
    point = select_entries(plan, ["long/PointMaze-v0-lesc-s"])
    assert sorted(r["seed"] for r in point) == [0, 1, 2]
    assert {r["group"] for r in select_entries(plan, ["learn_PointMaze_R10_R4"])} == {"learn_PointMaze_R10_R4"}
    with pytest.raises(SystemExit, match="no entry"):
        select_entries(plan, ["AntMaze-v0-lesc-s0"])  # a bare run name is neither a dir prefix nor a group
