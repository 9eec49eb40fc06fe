"""The rate limit never deadlocks (docs/algorithm.md §5.5, issues 13 and 10).

* in-memory: a pretrain episode that completes after the fit leaves the learner with low updates owed
  but no training episode to run them on; the allowance must stay open, and the status says why;
* in-memory: steps of a dropped (stale) episode do not hold the pretrain allowance shut;
* in-memory: an actor's steps in flight restart from zero when the learner's boot id changes;
* across processes: the issue 13 reproduction (Ant Maze, 1 actor, paper UTD, slack 500) trains to its
  budget instead of stalling at 2,500 steps.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import yaml

from lesc_core.config import RunConfig
from lesc_core.roles.learner import Learner
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import InMemoryTransport
from services.run.board import ProgressWatch
from services.run.cluster import free_port
from services.run.runio import achieved_ratios, load_config_file
from tests.test_roles import Forwarder, T, make_cfg

ROOT = Path(__file__).resolve().parents[1]


def test_pretrain_episode_after_the_fit_keeps_the_allowance_open() -> None:
    cfg = make_cfg("utd.profile=paper", f"utd.rate_slack={T}")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    fwd = Forwarder(cfg, tx)  # its actor never hears the learner: it runs pretrain episodes only
    for _ in range(cfg.pretrain.episodes):
        fwd.episode()
    learner.pump()  # ingest, then the whole fit job (serial)
    assert learner.phase == "train" and learner.core.train_start == 2 * T
    fwd.episode()  # a pretrain episode begun before the phase change arrives late
    learner.pump()
    assert learner.env_steps == 3 * T and learner.replay.n_train_episodes == 0
    st = learner.status()
    # the old limit, train_start + updates/utd + slack = 3T, equalled env_steps: no actor could go on
    assert st.env_steps_allowed > st.env_steps
    assert st.idle_reason == "waiting for the first training episode"


def test_dropped_episode_steps_do_not_count_against_the_pretrain_allowance() -> None:
    cfg = make_cfg("pretrain.episodes=2", "system.batch_steps=10")
    tx = InMemoryTransport()
    now = [0.0]
    learner = Learner(cfg, tx, serial=True, clock=lambda: now[0])
    fwd = Forwarder(cfg, tx)
    fwd.episode()
    fwd.episode(drop_seqs=frozenset({7, 8, 9}))  # the second episode's actor stalls after two batches
    learner.pump()
    now[0] += 200.0
    learner.pump()  # dropped as stale
    st = learner.status()
    assert learner.counters["episodes_dropped_stale"] == 1
    assert st.env_steps_received == 70 and st.env_steps == T
    # what an actor compares with the allowance: stored steps + its own steps in flight
    assert st.env_steps + fwd.actor.steps_in_flight(st) < st.env_steps_allowed
    assert st.idle_reason == "waiting for pretrain episodes (1/2)"


def test_in_flight_steps_restart_with_a_new_learner_boot() -> None:
    cfg = make_cfg("pretrain.episodes=4")
    tx = InMemoryTransport()
    learner = Learner(cfg, tx, serial=True)
    fwd = Forwarder(cfg, tx)
    fwd.episode()
    learner.pump()
    assert fwd.actor.steps_in_flight(learner.status()) == 0  # the first status of this learner: baseline
    fwd.actor.steps_sent += 30  # 30 more steps sent that have not arrived yet
    assert fwd.actor.steps_in_flight(learner.status()) == 30
    restarted = Learner(cfg, InMemoryTransport(), serial=True)  # counted nothing of the old stream
    st = restarted.status()
    assert st.boot != learner.status().boot
    assert fwd.actor.steps_in_flight(st) == 0
    fwd.actor.steps_sent += 20
    assert fwd.actor.steps_in_flight(st) == 20


def test_progress_watch_flags_only_a_run_without_progress() -> None:
    now = [0.0]
    watch = ProgressWatch(60.0, clock=lambda: now[0])
    st = {"phase": "train", "env_steps": 2500, "updates": {"low": 5}, "env_steps_received": 2500,
          "env_steps_allowed": 2500, "idle_reason": None}
    assert not watch.stalled(st)
    now[0] = 59.0
    assert not watch.stalled(st)
    now[0] = 61.0
    assert watch.stalled(st)
    assert "no progress for 61 s" in watch.describe(st) and "allowed 2,500" in watch.describe(st)
    assert not watch.stalled({**st, "updates": {"low": 6}})  # progress resets the clock
    assert not ProgressWatch(None, clock=lambda: 1e9).stalled(st)


def test_issue13_distributed_ant_run_trains_to_its_budget(tmp_path: Path) -> None:
    """The issue's command with a 4,000-step budget: it stalled at 2,500 steps before the fix (one learner
    process, the placement of the time). The Ant now splits its learner by default; that placement runs the same
    command in tests/test_split_learner.py (test_the_summary_counts_the_low_updates_paid_after_the_budget)."""
    placement = "--no-learner-split"
    sets = ["utd.profile=paper", "pretrain.episodes=4", "phi.round0_steps=500", "phi.steps_per_round=500",
            "value.pretrain_steps=200", "value.catchup_steps=50", "plan.min_pool_episodes=2",
            "eval.every=100000", "utd.rate_slack=500"]
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/AntMaze-v0", "--preset", "lesc",
            "--actors", "1", "--max-env-steps", "4000", "--seed", "0", "--router", f"tcp/127.0.0.1:{free_port()}",
            "--run-dir", str(tmp_path / "run"), "--no-progress", "--stall-timeout", "120", placement,
            *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=400)
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    out = json.loads(proc.stdout[proc.stdout.index("{"):])
    assert out["reason"] == "budget"
    split = yaml.safe_load((tmp_path / "run" / "config.yaml").read_text())["system"]["learner_split"]
    assert split is (placement == "--learner-split")
    assert out["learner"]["phase"] == "done" and out["learner"]["env_steps"] >= 4000
    assert out["learner"]["episodes_train"] >= 2
    assert wire.LearnerStatus.model_validate(out["learner"]).idle_reason == "done"
    # issue 9: at the budget the learner (and a split low learner) pay what they owe, so each component
    # ends within 2 % of its configured update ratio
    cfg = RunConfig.model_validate(load_config_file(tmp_path / "run" / "config.yaml"))
    ratios = achieved_ratios(tmp_path / "run", cfg)
    for key in ("low", "v", "rnd"):
        assert ratios[key] == pytest.approx(1.0, abs=0.02), (key, ratios)



def test_a_killed_learner_is_restarted_and_the_run_goes_on(tmp_path: Path) -> None:
    """issue 10: kill -9 of the learner mid-run; lesc train restarts it from its checkpoint (with the
    buffer), the actors take the new learner's (lower-numbered) bundles, and the run reaches its budget."""
    import os
    import signal
    import time

    from services.run.runio import read_metrics

    sets = ["pretrain.episodes=2", "phi.round0_steps=200", "value.pretrain_steps=100", "phi.round_interval=4",
            "phi.steps_per_round=100", "value.catchup_steps=50", "explore.hl_warmup_episodes=2",
            "plan.min_pool_episodes=2", "utd.rate_slack=300", "env_kwargs.max_episode_steps=100",
            "eval.every=100000", "system.checkpoint_every_s=2"]
    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "1",
            "--max-env-steps", "4000", "--router", f"tcp/127.0.0.1:{free_port()}", "--run-dir", str(run_dir),
            "--no-progress", "--save-buffer", "--stall-timeout", "120", *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 200
        while time.monotonic() < deadline:
            m = run_dir / "metrics.jsonl"
            if m.exists() and sum(r.get("kind") == "train" for r in read_metrics(m)) >= 6 and any(
                    (run_dir / "checkpoints").glob("ckpt-*")):
                break
            time.sleep(0.5)
        else:
            raise AssertionError("the run did not reach 6 training episodes")
        pid = json.loads((run_dir / "cluster.json").read_text())["pids"]["learner"]
        os.kill(pid, signal.SIGKILL)
        out_s, err_s = proc.communicate(timeout=400)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out_s[-2000:] + err_s[-2000:]
    out = json.loads(out_s[out_s.index("{"):])
    assert out["reason"] == "budget" and out["restarts"].get("learner") == 1
    assert out["learner"]["env_steps"] >= 4000
    log = (run_dir / "logs" / "learner-0.log").read_text()
    assert "with its buffer" in log
    # the restarted learner marks where its timeline begins, as a resumed serial run does
    resumed = [r for r in read_metrics(run_dir / "metrics.jsonl", replayed=True) if r.get("event") == "resume"]
    assert len(resumed) == 1 and "ckpt-" in resumed[0]["checkpoint"]
    assert f"resumed from {resumed[0]['checkpoint']} at {resumed[0]['env_steps']} env steps" in log
