"""The committed settings files (``configs/*.yaml``) are the campaign's runs: each resolves to exactly the
configuration of its ``bench/campaign.yaml`` entries, so the command in the README repeats a reported run."""

from __future__ import annotations

from pathlib import Path

import pytest

from bench.campaign import DEFAULT_PLAN, load_plan
from lesc_core.config import resolve_config
from services.runio import build_config

ROOT = Path(__file__).resolve().parents[1]


def _set_items(args: list[str]) -> list[str]:
    """The ``a.b=value`` items of an entry's ``--set a.b=value …`` arguments (no other option is used)."""
    assert args[::2] == ["--set"] * (len(args) // 2), args
    return args[1::2]


@pytest.mark.parametrize(("config", "group"), [("point-maze.yaml", "learn_PointMaze_R32"),
                                               ("ant-maze.yaml", "learn_AntMaze_R31")])
def test_a_settings_file_is_its_campaign_entries(config: str, group: str) -> None:
    # retired entries count: they ran to their budget and their results are the group's report
    entries = [r for r in load_plan(DEFAULT_PLAN) if r["group"] == group and not r.get("parked")]
    assert len(entries) == 3 and sorted(r["seed"] for r in entries) == [0, 1, 2]
    for r in entries:
        top = {"env": r["env"], "preset": r["preset"], "seed": r["seed"], "max_env_steps": r["steps"]}
        campaign = resolve_config({}, [*_set_items(r["args"]), f"eval.episodes={r.get('eval_episodes', 50)}"],
                                  **top)
        from_file = build_config(ROOT / "configs" / config, [], **top)
        assert from_file.model_dump() == campaign.model_dump(), r["dir"]
        assert from_file.config_hash() == campaign.config_hash()
