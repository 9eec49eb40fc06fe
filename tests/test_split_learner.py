"""The split learner (issue 9): the low SAC in a LowLearner, everything else in the main Learner.

In memory: the two cores see the same stream, the low learner follows φ commits (its φ cache equals the
main learner's), the main learner runs no low update itself, counts the low learner's updates in its
rate limit and ships its π_l in the actor bundle. Across processes: ``lesc train`` with
``system.learner_split`` trains to its budget with the low-level ratio kept, and its summary counts the low
updates paid after the budget (issue 36)."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import torch
import yaml

from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.low_learner import LowLearner
from lesc_core.wire import messages as wire
from lesc_core.wire.bundles import unpack
from lesc_core.wire.transport import InMemoryTransport
from services.run.cluster import free_port
from services.run.runio import find_checkpoint, read_metrics
from tests.test_roles import make_cfg

ROOT = Path(__file__).resolve().parents[1]


def settle(learner: Learner, low: LowLearner) -> None:
    """Let the low learner see the main learner's newest count and pay all it owes.

    The main learner throttles its status to 10 Hz of wall time, so on a busy machine the last status the
    low learner saw can be an episode old; the debt is only defined once the newest count is published."""
    learner.publish_status()
    for _ in range(1000):
        low.pump()
        if low.owed() == 0:
            return
    raise AssertionError("the low learner still owes updates after 1000 pumps")


def test_split_learner_in_memory() -> None:
    cfg = make_cfg("system.learner_split=true", "utd.profile=paper", "system.actor_weights_every_s=0",
                   "system.planner_weights_every_s=0")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False)
    low = LowLearner(cfg, tx)
    actor = Actor(cfg, tx, "actor-0", 0)
    weights = tx.subscribe("weights/actor", newest_only=True)
    for _ in range(400):
        actor.run_episode()
        learner.pump(max_slices=1000)
        for _ in range(20):
            low.pump()
        learner.pump(max_slices=1000)
        if learner.core.episodes_train >= 6 and learner.core.versions["phi"] >= 2:
            break
    settle(learner, low)
    low.publish_status()  # pump throttles its status to one per 0.1 s: send the final count now
    learner.pump(max_slices=0)
    assert learner.phase == "train" and learner.core.episodes_train >= 6
    assert low.updates_low > 0 and learner.core.low.updates == 0  # every low update ran in the low learner
    assert learner.updates["low"] == low.updates_low
    assert low.updates_low == int(cfg.utd.low * (low.env_steps - learner.core.train_start))  # owed, all paid
    st = learner.status()
    assert st.env_steps_allowed == low.env_steps_covered() + cfg.utd.rate_slack
    # φ: the low learner follows every commit and its cache matches the main learner's
    assert low.phi_version == learner.core.versions["phi"] >= 2
    slots = learner.replay.all_slots()
    np.testing.assert_allclose(low.replay.phi[slots], learner.replay.phi[slots], atol=1e-5)
    # the actor bundle carries the low learner's π_l
    low.publish_weights()
    learner.pump(max_slices=1000)
    _h, tensors = wire.decode_weights(weights.latest().payload)
    got = unpack(tensors, "lo_actor")
    for k, v in low.low.actor.state_dict().items():
        torch.testing.assert_close(got[k], v)


def test_split_learner_across_processes(tmp_path: Path) -> None:
    sets = ["system.learner_split=true", "utd.profile=paper", "pretrain.episodes=4", "phi.round0_steps=300",
            "phi.steps_per_round=200", "phi.round_interval=4", "value.pretrain_steps=100", "value.catchup_steps=50",
            "plan.min_pool_episodes=2", "eval.every=100000", "explore.hl_warmup_episodes=2",
            "env_kwargs.max_episode_steps=100", "utd.rate_slack=200"]
    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "2",
            "--max-env-steps", "3000", "--router", f"tcp/127.0.0.1:{free_port()}", "--run-dir", str(run_dir),
            "--no-progress", "--stall-timeout", "120", *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(proc.stdout[proc.stdout.index("{"):])
    lrn = out["learner"]
    assert out["reason"] == "budget" and lrn["env_steps"] >= 3000
    trained = lrn["env_steps"] - lrn["train_start"]
    # the rate limit lets actors run at most rate_slack plus one episode per actor ahead of the low learner
    assert 0 <= trained - lrn["updates"]["low"] <= 200 + 2 * 100 + 25, (lrn["updates"], trained)
    assert (run_dir / "low" / "checkpoints" / "latest").exists()
    rows = [json.loads(line) for line in (run_dir / "metrics.jsonl").read_text().splitlines() if line.strip()]
    follows = [r for r in rows if r.get("event") == "phi_follow"]
    assert follows and follows[-1]["phi_version"] >= 2


def test_a_low_learner_that_joined_late_still_pays_its_updates() -> None:
    """It missed the pretrain episodes (pub/sub keeps no history), so its own step count lags the main
    learner's by their length; the ratio must follow the main learner's count or nothing ever moves."""
    cfg = make_cfg("system.learner_split=true", "utd.profile=paper", "system.actor_weights_every_s=0",
                   "system.planner_weights_every_s=0")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=False)
    actor = Actor(cfg, tx, "actor-0", 0)
    while learner.phase != "train":
        actor.run_episode()
        learner.pump(max_slices=1000)
    low = LowLearner(cfg, tx)  # joins now
    for _ in range(40):
        actor.run_episode()
        learner.pump(max_slices=1000)
        for _ in range(20):
            low.pump()
        if learner.core.episodes_train >= 4:
            break
    settle(learner, low)
    assert low.env_steps < learner.env_steps  # it lacks the pretrain episodes
    assert low.updates_low == int(cfg.utd.low * (learner.env_steps - learner.core.train_start)) > 0


def test_lesc_train_places_the_learner_by_task(tmp_path: Path) -> None:
    """issue 9: `lesc train` splits the learner on the Ant tasks by default, keeps one process elsewhere and
    for flat-sac, and never overrides a placement that the config file or a --set names."""
    from services.run.cluster import default_learner_split
    from services.run.runio import build_config

    def split(env: str, overrides: list[str] | None = None, preset: str = "lesc", file: Path | None = None) -> bool:
        cfg = build_config(file, overrides or [], env=env, preset=preset)
        return default_learner_split(cfg, file, overrides or [])

    assert split("lesc/AntMaze-v0") and split("lesc/AntFourRooms-v0") and split("AntMaze_UMaze-v5")
    assert not split("lesc/PointMaze-v0") and not split("lesc/AntMaze-v0", preset="flat-sac")
    assert not split("lesc/AntMaze-v0", ["system.learner_split=false"])
    assert split("lesc/PointMaze-v0", ["system.learner_split=true"])
    named = tmp_path / "c.yaml"
    named.write_text("system:\n  learner_split: false\n")
    assert not split("lesc/AntMaze-v0", file=named)


def test_the_summary_counts_the_low_updates_paid_after_the_budget(tmp_path: Path) -> None:
    """issue 36: at the budget the low learner still owes up to ``utd.rate_slack`` updates and pays them before
    it exits; the summary, the ``done`` event and the learner's final status carry its final count (they held the
    count from before its drain), and the summary adds the achieved ratios and the train phase's honoured rate."""
    sets = ["utd.profile=paper", "pretrain.episodes=4", "phi.round0_steps=500", "phi.steps_per_round=500",
            "value.pretrain_steps=200", "value.catchup_steps=50", "plan.min_pool_episodes=2", "eval.every=100000",
            "utd.rate_slack=1000"]  # up to 1,000 updates owed at the budget: a shorter drain, the shape
    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/AntMaze-v0", "--preset", "lesc",
            "--actors", "1", "--max-env-steps", "4000", "--seed", "0", "--router", f"tcp/127.0.0.1:{free_port()}",
            "--run-dir", str(run_dir), "--no-progress", "--stall-timeout", "120", "--learner-split",
            *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=500)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(proc.stdout[proc.stdout.index("{"):])
    lrn = out["learner"]
    assert out["reason"] == "budget" and lrn["phase"] == "done" and lrn["idle_reason"] == "done"
    assert lrn["env_steps"] >= 4000 and lrn["episodes_train"] >= 2  # issue 13's command, split: to its budget
    assert yaml.safe_load((run_dir / "config.yaml").read_text())["system"]["learner_split"] is True
    stopped = re.findall(r"low learner stopping at (\d+) updates", (run_dir / "logs" / "lowlearner-0.log").read_text())
    assert stopped, "the low learner logged no stop"
    final = int(stopped[-1])
    low_state = json.loads((find_checkpoint(run_dir / "low") / "state.json").read_text())
    assert final == low_state["updates_low"] == int(lrn["updates"]["low"])
    assert final == lrn["env_steps"] - lrn["train_start"] > 0  # utd.low = 1: every owed update paid
    done = [r for r in read_metrics(run_dir / "metrics.jsonl") if r.get("event") == "done"]
    assert len(done) == 1 and done[0]["updates_low"] == final
    assert done[0]["updates"] == sum(lrn["updates"].values())
    assert set(out["ratios"]) == {"low", "v", "rnd", "high"} and out["ratios"]["low"] == pytest.approx(1.0)
    for key in ("v", "rnd"):  # issue 9: every component ends within 2 % of its configured ratio
        assert out["ratios"][key] == pytest.approx(1.0, abs=0.02), (key, out["ratios"])
    assert out["train_wall_s"] > 0
    assert out["train_env_steps_per_s"] == pytest.approx((lrn["env_steps"] - lrn["train_start"]) / out["train_wall_s"])
