"""lesc_lab/eval_checkpoint.py replays the run's own evaluation from a checkpoint, and swaps φ on request."""

from __future__ import annotations

from pathlib import Path

import pytest

from lesc_lab.eval_checkpoint import evaluate_checkpoint
from services.run.runio import find_checkpoint, read_metrics
from tests.test_trainer import make_cfg, train


def test_final_checkpoint_reproduces_the_final_evaluation(tmp_path: Path) -> None:
    cfg = make_cfg(steps=400, extra=["eval.episodes=3"])
    train(tmp_path, cfg)
    last = [r for r in read_metrics(tmp_path / "metrics.jsonl") if r["role"] == "evaluator"][-1]
    ckpt = find_checkpoint(tmp_path, "latest")
    row = evaluate_checkpoint(ckpt, episodes=3)
    assert row["env_steps"] == last["env_steps"] == 400
    assert row["success_rate"] == last["eval_success_rate"]
    assert row["steps_mean"] == pytest.approx(last["eval_steps_mean"])
    assert row["final_dist_mean"] == pytest.approx(last["eval_final_dist"])
    # φ taken from the same checkpoint changes nothing; the row names where it came from
    same = evaluate_checkpoint(ckpt, episodes=3, phi_from=ckpt)
    assert same["phi_from"] == str(ckpt)
    assert same["final_dist_mean"] == pytest.approx(row["final_dist_mean"])


def test_trace_records_every_high_level_decision(tmp_path: Path) -> None:
    cfg = make_cfg(steps=400, extra=["eval.episodes=2"])
    train(tmp_path, cfg)
    row = evaluate_checkpoint(find_checkpoint(tmp_path, "latest"), episodes=2, trace=1)
    decisions = row["decisions"]
    assert decisions and {d[0] for d in decisions} == {0}  # the first episode only
    assert [d[1] for d in decisions] == list(range(0, len(decisions) * cfg.task.c, cfg.task.c))
    assert all(max(abs(v) for v in a_h) <= cfg.high.action_scale for *_, a_h in decisions)
    assert decisions[0][2] != decisions[-1][2] or len(decisions) == 1  # xy is where the robot is, not a constant



def test_swap_takes_each_level_from_the_other_checkpoint(tmp_path: Path) -> None:
    """``--swap high`` / ``low``: the evaluation uses the other run's π_h / π_l, and only those."""
    cks = []
    for seed in (0, 1):
        cfg = make_cfg(steps=400, seed=seed, extra=["eval.episodes=2"])
        train(tmp_path / f"s{seed}", cfg)
        cks.append(find_checkpoint(tmp_path / f"s{seed}", "latest"))
    base = evaluate_checkpoint(cks[0], episodes=2, trace=1)
    same = evaluate_checkpoint(cks[0], episodes=2, phi_from=cks[0], swap=("high", "low"), trace=1)
    assert same["decisions"] == base["decisions"] and same["swapped"] == ["high", "low"]
    high = evaluate_checkpoint(cks[0], episodes=2, phi_from=cks[1], swap=("high",), trace=1)
    low = evaluate_checkpoint(cks[0], episodes=2, phi_from=cks[1], swap=("low",), trace=1)
    # the first decision sees the same start state, goal and φ: only a swapped π_h changes its action,
    # and a swapped π_l changes where the robot is at the next decision
    assert high["decisions"][0][3] != base["decisions"][0][3]
    assert low["decisions"][0][3] == base["decisions"][0][3]
    assert low["decisions"][1][2] != base["decisions"][1][2]
    with pytest.raises(SystemExit, match="--swap takes"):
        evaluate_checkpoint(cks[0], episodes=1, phi_from=cks[1], swap=("critic",))


def test_sample_draws_the_named_levels_from_their_policies(tmp_path: Path) -> None:
    """``--sample high``: π_h's actions are drawn as in training (a new first action, repeatably); π_l's stay
    the mean, so with ``--sample low`` the first decision is the deterministic one."""
    train(tmp_path, make_cfg(steps=400, extra=["eval.episodes=2"]))
    ckpt = find_checkpoint(tmp_path, "latest")
    base = evaluate_checkpoint(ckpt, episodes=2, trace=1)
    high = evaluate_checkpoint(ckpt, episodes=2, trace=1, sample=("high",))
    again = evaluate_checkpoint(ckpt, episodes=2, trace=1, sample=("high",))
    low = evaluate_checkpoint(ckpt, episodes=2, trace=1, sample=("low",))
    assert high["sampled"] == ["high"] and high["decisions"] == again["decisions"]
    assert high["decisions"][0][3] != base["decisions"][0][3]
    assert low["decisions"][0][3] == base["decisions"][0][3] and low["decisions"][1][2] != base["decisions"][1][2]
    with pytest.raises(ValueError, match="sample takes"):
        evaluate_checkpoint(ckpt, episodes=1, sample=("critic",))


def test_lesc_eval_repeats_the_runs_final_evaluation(tmp_path: Path) -> None:
    """`lesc eval RUN` (the command a user looks for after training) on the final checkpoint: the run's own last
    reported evaluation, episode for episode; a missing checkpoint is a clear error, not a traceback."""
    import json
    import subprocess
    import sys

    train(tmp_path / "run", make_cfg(steps=400, extra=["eval.episodes=3"]))
    last = [r for r in read_metrics(tmp_path / "run" / "metrics.jsonl") if r.get("eval") == "report"][-1]
    out = subprocess.run([sys.executable, "-m", "services.cli", "eval", str(tmp_path / "run"), "--episodes", "3",
                          "--json", "--trace", "1"], capture_output=True, text=True, timeout=300, check=True)
    row = json.loads(out.stdout)
    assert row["env_steps"] == 400 and row["episodes"] == 3 and row["decisions"]
    assert row["success_rate"] == last["eval_success_rate"]
    assert row["final_dist_mean"] == pytest.approx(last["eval_final_dist"], abs=1e-3)
    table = subprocess.run([sys.executable, "-m", "services.cli", "eval", str(tmp_path / "run"), "--episodes", "3"],
                           capture_output=True, text=True, timeout=300, check=True).stdout
    assert "success rate" in table and f"{last['eval_success_rate']:.2f}" in table
    (tmp_path / "empty").mkdir()
    bad = subprocess.run([sys.executable, "-m", "services.cli", "eval", str(tmp_path / "empty")],
                         capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and "Traceback" not in bad.stderr + bad.stdout
