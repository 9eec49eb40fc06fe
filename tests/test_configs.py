"""The committed settings files (``configs/*.yaml``) are the reported runs' settings: every entry of the held-out
plan (``lesc_lab/heldout.yaml``) runs its robot's file unchanged, so the README's command repeats a reported run and
no entry tunes on its own seed."""

from __future__ import annotations

from pathlib import Path

from lesc_core.config import resolve_config
from lesc_lab.campaign import load_plan
from services.run.runio import build_config

ROOT = Path(__file__).resolve().parents[1]
PLAN = ROOT / "lesc_lab" / "heldout.yaml"


def test_every_held_out_entry_runs_its_settings_file_unchanged() -> None:
    entries = load_plan(PLAN)
    assert entries
    for r in entries:
        robot = "point-maze" if "Point" in r["env"] else "ant-maze"
        assert r["args"] == ["--config", f"configs/{robot}.yaml"], r["dir"]


def test_the_settings_files_resolve_and_decide_the_freeze_on_validation_episodes() -> None:
    for name, env in (("ant-maze.yaml", "lesc/AntMaze-v0"), ("point-maze.yaml", "lesc/PointMaze-v0")):
        cfg = build_config(ROOT / "configs" / name, [], env=env, seed=3)
        assert cfg.freeze.success == 0.9 and (cfg.freeze.window, cfg.freeze.episodes) == (5, 10)  # HESS's rule
        assert cfg.eval.episodes == 50 and cfg.eval.every == 25_000
        reported = set(range(cfg.eval.seed_offset, cfg.eval.seed_offset + cfg.eval.episodes))
        assert reported.isdisjoint(range(cfg.freeze.seed_offset, cfg.freeze.seed_offset + cfg.freeze.episodes))
        assert cfg.setting_hash() == build_config(ROOT / "configs" / name, [], env=env, seed=4).setting_hash()
        assert cfg.config_hash() != resolve_config({}, [], env=env, seed=3).config_hash()


def test_a_gymnasium_robotics_run_without_the_settings_file_is_warned() -> None:
    """R34: the default preset's high level has no hindsight goals, which did not learn PointMaze_UMaze-v3; `lesc
    train` says so and names the file that did. Our own mazes and the settings files get no warning."""
    from lesc_core.config import settings_advice

    advice = settings_advice(resolve_config(env="PointMaze_UMaze-v3"))
    assert advice is not None and "--config configs/point-maze.yaml" in advice
    assert "configs/ant-maze.yaml" in (settings_advice(resolve_config(env="AntMaze_UMaze-v5")) or "")
    assert settings_advice(build_config(ROOT / "configs" / "point-maze.yaml", None, env="PointMaze_UMaze-v3")) is None
    assert settings_advice(resolve_config(env="lesc/PointMaze-v0")) is None
    assert settings_advice(resolve_config(env="PointMaze_UMaze-v3", preset="flat-sac")) is None
