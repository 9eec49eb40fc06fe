"""Minari export (issue 11): a real actor's MCAP recording becomes a local Minari dataset that
``minari.load_dataset`` reads back with the same episodes, steps and arrays, and whose env spec rebuilds
the maze."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

minari = pytest.importorskip("minari")

from lesc_core.actor import Actor  # noqa: E402
from lesc_core.transport import InMemoryTransport  # noqa: E402
from services.minari_export import export_minari  # noqa: E402
from services.processes import McapObserver  # noqa: E402
from services.replaytools import load_episodes  # noqa: E402
from tests.test_roles import make_cfg  # noqa: E402


def test_export_round_trip(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("MINARI_DATASETS_PATH", str(tmp_path / "minari"))
    cfg = make_cfg()
    observer = McapObserver(tmp_path / "run", cfg, "actor", "0", "b00t")
    actor = Actor(cfg, InMemoryTransport(), "actor-0", 0, boot="b00t", observer=observer)
    for _ in range(3):
        actor.run_episode()
    observer.close()
    files = sorted((tmp_path / "run" / "recordings").rglob("*.mcap"))
    assert files
    out = export_minari(files, "lesc/pointmaze-test-v0")
    episodes, _meta = load_episodes(files)
    assert out["episodes"] == len(episodes) == 3 and out["steps"] == sum(ep.length for ep in episodes)
    ds = minari.load_dataset("lesc/pointmaze-test-v0")
    assert ds.total_episodes == 3 and ds.total_steps == out["steps"]
    for ep, got in zip(episodes, ds.iterate_episodes(), strict=True):
        steps = [ep.steps[t] for t in range(ep.length)]
        np.testing.assert_array_equal(got.observations["observation"][:-1], np.asarray([s["obs"] for s in steps]))
        np.testing.assert_array_equal(got.observations["observation"][-1], np.asarray(ep.final["obs"]))
        np.testing.assert_array_equal(got.observations["achieved_goal"][:-1], np.asarray([s["xy"] for s in steps]))
        np.testing.assert_array_equal(got.actions, np.asarray([s["action"] for s in steps], np.float32))
        np.testing.assert_array_equal(got.rewards, np.asarray([s["reward"] for s in steps]))
        assert not got.terminations.any() and got.truncations[-1] and not got.truncations[:-1].any()
        np.testing.assert_array_equal(got.infos["xy"][:-1], np.asarray([s["xy"] for s in steps]))
        assert got.infos["subgoal"].shape == (ep.length + 1, 2)
    env = ds.recover_environment()
    obs, _ = env.reset(seed=0)
    assert obs["observation"].shape == (6,)
    env.close()
