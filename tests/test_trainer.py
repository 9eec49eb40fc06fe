"""The serial trainer end to end (algorithm.md §3.1, §3.13, §5.15): every preset on every env, the run
directory it writes, same seed → same run, and resume from a checkpoint.

Runs are tiny (T = 50 through ``env_kwargs``, two pre-train episodes, a few φ/V steps, small
nets) so the whole 36-run matrix takes well under a minute.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
import torch
import yaml

from lesc_core.config import PRESETS, TASK_DEFAULTS, RunConfig, resolve_config
from services.run.runio import find_checkpoint, load_checkpoint, read_metrics, read_run_config
from services.run.serial import run_serial

T = 50
FAST = [
    f"env_kwargs.max_episode_steps={T}", "pretrain.episodes=2", "phi.round0_steps=20", "value.pretrain_steps=20",
    "eval.every=200", "eval.episodes=1", "phi.round_interval=2", "phi.steps_per_round=20",
    "value.catchup_steps=10", "explore.hl_warmup_episodes=2", "plan.min_pool_episodes=2",
    "buffer_transitions=10000", "high.min_transitions=4",
    "low.hidden=[64,64]", "high.hidden=[64,64]", "value.hidden=[64,64]", "flat.hidden=[64,64]",
    "rnd.hidden=[64,64]", "plan.n_draw=200", "plan.n_candidates=200",
    "low.batch_size=32", "high.batch_size=32", "flat.batch_size=32", "value.batch_size=32", "rnd.batch_size=32",
]
ENVS = list(TASK_DEFAULTS)
ALPHA_OF_PRESET = {"fixed-alpha-0.5": 0.5, "novelty-only": 1.0, "prospect-only": 0.0}


def make_cfg(env: str = "lesc/PointMaze-v0", preset: str = "lesc", steps: int = 300, seed: int = 0,
             extra: list[str] | None = None) -> RunConfig:
    return resolve_config({}, FAST + list(extra or []), env=env, preset=preset, max_env_steps=steps, seed=seed)


def train(run_dir: Path, cfg: RunConfig, **kw: Any) -> dict[str, Any]:
    kw.setdefault("progress", False)
    kw.setdefault("checkpoint_every_s", -1)  # only the final checkpoint
    return run_serial(cfg, run_dir, **kw)


def actor_lines(records: list[dict[str, Any]], kind: str | None = None) -> list[dict[str, Any]]:
    return [r for r in records if r["role"] == "actor" and (kind is None or r["kind"] == kind)]


def fingerprint(records: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """What must repeat with the same seed: no time fields, no throughput."""
    out: list[tuple[Any, ...]] = []
    for r in records:
        if r["role"] == "actor":
            out.append(("actor", r["env_steps"], r["kind"], r["return"], r["success"], r["updates"],
                        r["explore"], r["fallbacks"], r.get("alpha")))
        elif r["role"] == "evaluator" and r.get("eval") == "validation":
            out.append(("validation", r["env_steps"], r["validation_success_rate"], r["updates"]))
        elif r["role"] == "evaluator":
            out.append(("eval", r["env_steps"], r["eval_success_rate"], r["eval_final_dist"], r["updates"]))
        elif "event" in r:
            out.append(("learner", r["event"], r["env_steps"], r["updates"]))
    return out


# --------------------------------------------------------------------------- the matrix
@pytest.mark.parametrize("preset", list(PRESETS))
@pytest.mark.parametrize("env", ENVS)
def test_every_preset_runs_on_every_env(tmp_path: Path, env: str, preset: str) -> None:
    cfg = make_cfg(env, preset, steps=300)
    out = train(tmp_path, cfg)
    assert out["phase"] == "done"
    assert out["env_steps"] == 300
    assert 0.0 <= out["eval_success_rate"] <= 1.0

    # run directory: resolved config, metrics, checkpoint
    written = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert written["config_hash"] == cfg.config_hash()
    assert read_run_config(tmp_path) == cfg
    ckpt = find_checkpoint(tmp_path, "latest")
    assert ckpt.name == "ckpt-000000300"
    assert (ckpt / "model.safetensors").is_file() and (ckpt / "state.json").is_file()
    state = json.loads((ckpt / "state.json").read_text())
    assert state["env_steps"] == 300 and state["updates"] == dict(out["updates"])

    records = read_metrics(tmp_path / "metrics.jsonl")
    for r in records:
        assert {"time", "role", "id", "env_steps", "updates"} <= r.keys(), r
        assert isinstance(r["time"], float)
    evals = [r for r in records if r["role"] == "evaluator"]
    assert [r["env_steps"] for r in evals] == [200, 300]
    assert all(0.0 <= r["eval_success_rate"] <= 1.0 for r in evals)
    assert [r["event"] for r in records if r.get("event") == "done"] == ["done"]

    flat = preset == "flat-sac"
    pre, trn = actor_lines(records, "pretrain"), actor_lines(records, "train")
    assert len(pre) == (0 if flat else 2)
    assert len(trn) == 300 // T - len(pre)
    assert [r["env_steps"] for r in pre + trn] == list(range(T, 301, T))  # every episode counted once
    assert [r["episodes_train"] for r in trn] == list(range(1, len(trn) + 1))
    assert all(0.0 <= r["p"] <= 1.0 for r in trn)
    ups = [r["updates"] for r in pre + trn]
    assert ups == sorted(ups) and ups[-1] > 0  # logged before the episode's own updates run

    if flat:  # one SAC, nothing else: no φ, V, RND, planner, exploration
        assert set(out["updates"]) == {"flat"}
        assert not [r for r in records if r.get("event") in ("phi_commit", "fit_done")]
        assert all(r["explore"] == 0 and r["p"] == 0.0 and "alpha" not in r for r in trn)
        assert state["versions"]["planner"] == 0 and state["versions"]["phi"] == 0
        return

    assert {"phi", "v_offline", "rnd", "low", "v", "high"} <= set(out["updates"])
    assert out["updates"]["phi"] == 20 + 20 * (len(trn) // 2)  # round 0 + one round every 2 train episodes
    assert [r["phi_version"] for r in records if r.get("event") == "phi_commit"] == list(
        range(1, len(trn) // 2 + 2))
    assert state["versions"]["planner"] >= 1

    if preset == "no-explore":
        assert all(r["p"] == 0.0 and r["explore"] == 0 and r["fallbacks"] == 0 for r in trn)
        assert all("alpha" not in r for r in trn)
        return

    # exploring presets: p is adaptive (σ(1) with no success yet), the planner answers after fit
    for r in trn:
        assert r["fallbacks"] == 0, r  # pool and bundle are ready from the first training episode
        assert ("alpha" in r) == (r["explore"] > 0), r
        if r["explore"]:
            assert 0.0 <= r["alpha"] <= 1.0 and 0.0 <= r["landmark_reachable"] <= 1.0
            if preset in ALPHA_OF_PRESET:
                assert r["alpha"] == pytest.approx(ALPHA_OF_PRESET[preset])
    if cfg.task.c == 20:  # 3 decisions per episode at p ≈ 0.73: exploration certainly happened
        assert sum(r["explore"] for r in trn) > 0


# --------------------------------------------------------------------------- determinism
@pytest.mark.parametrize(("env", "preset"), [("lesc/PointMaze-v0", "lesc"), ("lesc/AntMaze-v0", "flat-sac")])
def test_same_seed_same_run(tmp_path: Path, env: str, preset: str) -> None:
    runs = []
    for name, seed in (("a", 3), ("b", 3), ("c", 4)):
        out = train(tmp_path / name, make_cfg(env, preset, steps=400, seed=seed))
        runs.append((out, fingerprint(read_metrics(tmp_path / name / "metrics.jsonl"))))
    (out_a, fp_a), (out_b, fp_b), (_out_c, fp_c) = runs
    assert len(fp_a) > 8
    assert fp_a == fp_b
    assert dict(out_a["updates"]) == dict(out_b["updates"])
    assert out_a["eval_success_rate"] == out_b["eval_success_rate"]
    # the seed matters: returns or eval distances differ
    assert fp_a != fp_c
    if preset == "lesc":
        assert any(r[-1] is not None for r in fp_a if r[0] == "actor")  # the planner took part


def training_fingerprint(records: list[dict[str, Any]]) -> list[tuple[Any, ...]]:
    """Everything training did, without the reported evaluation's own lines."""
    return [f for f in fingerprint([r for r in records if r.get("eval") != "report"]) if f[0] != "eval"]


@pytest.mark.parametrize("success_radius", [None, 100.0])
def test_the_reported_evaluation_changes_nothing_in_training(tmp_path: Path, success_radius: float | None) -> None:
    """Other reported-evaluation seeds (and episodes): the same episodes, updates, validation results, freeze and
    final weights. With a success radius that every episode meets, the validation freezes the run."""
    extra = ["freeze.success=0.5", "freeze.window=1", "freeze.episodes=2"]
    if success_radius is not None:
        extra.append(f"env_kwargs.success_radius={success_radius}")
    outs, fps, weights = [], [], []
    for name, report in (("a", ["eval.seed_offset=100000"]), ("b", ["eval.seed_offset=300000", "eval.episodes=2"])):
        out = train(tmp_path / name, make_cfg(steps=400, seed=3, extra=extra + report))
        records = read_metrics(tmp_path / name / "metrics.jsonl")
        assert [r["eval"] for r in records if r["role"] == "evaluator"].count("report") == 2
        outs.append(out)
        fps.append(training_fingerprint(records))
        weights.append(load_checkpoint(find_checkpoint(tmp_path / name, "latest"))[0])
    assert fps[0] == fps[1] and dict(outs[0]["updates"]) == dict(outs[1]["updates"])
    assert weights[0].keys() == weights[1].keys()
    assert all(torch.equal(weights[0][k], weights[1][k]) for k in weights[0])
    validations = [f for f in fps[0] if f[0] == "learner" and f[1] == "freeze"]
    assert len(validations) == (1 if success_radius else 0)


# --------------------------------------------------------------------------- resume
@pytest.mark.parametrize("save_buffer", [False, True])
def test_resume_continues_counters(tmp_path: Path, save_buffer: bool) -> None:
    out1 = train(tmp_path, make_cfg(steps=300), save_buffer=save_buffer)
    ckpt1 = find_checkpoint(tmp_path, "latest")
    tensors, state1 = load_checkpoint(ckpt1)
    assert state1["env_steps"] == 300 and state1["phase"] == "done"
    assert state1["episodes_train"] == 4 and state1["env_steps_pretrain"] == 2 * T
    assert state1["updates"] == dict(out1["updates"])
    assert state1["buffer_episodes"] == 6
    assert (ckpt1 / "buffer.npz").is_file() == save_buffer
    assert "torch_rng" in tensors and any(k.startswith("phi/") for k in tensors)
    n_before = len(read_metrics(tmp_path / "metrics.jsonl"))

    out2 = train(tmp_path, make_cfg(steps=500), resume="latest", save_buffer=save_buffer)
    assert out2["phase"] == "done" and out2["env_steps"] == 500
    new = read_metrics(tmp_path / "metrics.jsonl")[n_before:]
    resume = [r for r in new if r.get("event") == "resume"]
    assert len(resume) == 1 and resume[0]["env_steps"] == 300
    assert resume[0]["checkpoint"].endswith("ckpt-000000300")
    assert resume[0]["updates"] == sum(state1["updates"].values())
    acts = actor_lines(new)
    assert [r["kind"] for r in acts] == ["train"] * 4  # no second collect phase
    assert [r["env_steps"] for r in acts] == [350, 400, 450, 500]  # continues from 300, not 0
    assert [r["episodes_train"] for r in acts] == [5, 6, 7, 8]
    assert not [r for r in new if r.get("event") == "fit_done"]  # no second fit
    assert [r["env_steps"] for r in new if r["role"] == "evaluator"] == [400, 500]
    for key, n in state1["updates"].items():  # restored counters only grow
        assert out2["updates"][key] >= n, key
    assert out2["updates"]["phi"] == state1["updates"]["phi"] + 2 * 20
    # low level: utd.low (1.0, the paper profile) per env step received after resume (the ratio base
    # moves without the buffer; with the buffer the owed count is the same: the ratio was met at 300)
    assert out2["updates"]["low"] == state1["updates"]["low"] + int(make_cfg().utd.low * 200)

    _t2, state2 = load_checkpoint(find_checkpoint(tmp_path, "latest"))
    assert find_checkpoint(tmp_path, "latest").name == "ckpt-000000500"
    assert state2["episodes_train"] == 8 and state2["env_steps_pretrain"] == 2 * T
    assert state2["versions"]["phi"] > state1["versions"]["phi"]
    assert state2["buffer_episodes"] == (10 if save_buffer else 4)  # the buffer came back, or not
    ckpts = sorted(p.name for p in (tmp_path / "checkpoints").glob("ckpt-*"))
    assert ckpts == ["ckpt-000000300", "ckpt-000000500"]


def test_resume_without_checkpoint_fails(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError):
        train(tmp_path, make_cfg(steps=100), resume="latest")


def test_a_run_dir_in_use_is_refused(tmp_path: Path) -> None:
    """Two trainers never write one run directory: a second `lesc train` into a locked run dir exits 2 and
    names the holder, in another process as in this one; the lock goes with the process that held it."""
    import os
    import subprocess
    import sys

    from services.run.runio import RunDirInUse, run_dir_lock

    run_dir = tmp_path / "run"
    argv = [sys.executable, "-m", "services.cli", "train", "--serial", "--env", "lesc/PointMaze-v0",
            "--max-env-steps", "100", "--run-dir", str(run_dir), "--no-progress", *[a for f in FAST for a in
                                                                                    ("--set", f)]]
    with run_dir_lock(run_dir):
        with pytest.raises(RunDirInUse, match="in use"), run_dir_lock(run_dir):
            pass
        proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1])
        said = " ".join((proc.stdout + proc.stderr).split())  # rich wraps long lines
        assert proc.returncode == 2 and f"in use by another trainer (pid {os.getpid()})" in said
        assert not (run_dir / "metrics.jsonl").exists()  # nothing written
    proc = subprocess.run(argv, capture_output=True, text=True, timeout=120, cwd=Path(__file__).parents[1])
    assert proc.returncode == 0, proc.stdout[-2000:] + proc.stderr[-2000:]


# --------------------------------------------------------------------------- CLI
def test_cli_train_serial(tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from services.cli import app

    run_dir = tmp_path / "cli run"
    args = ["train", "--serial", "--env", "lesc/AntMaze-v0", "--preset", "no-explore", "--max-env-steps", "200",
            "--seed", "1", "--run-dir", str(run_dir), "--no-progress"]
    for item in FAST:
        args += ["--set", item]
    result = CliRunner().invoke(app, args)
    assert result.exit_code == 0, result.output
    cfg = read_run_config(run_dir)
    assert (cfg.env, cfg.preset, cfg.max_env_steps, cfg.seed, cfg.run) == ("lesc/AntMaze-v0", "no-explore", 200, 1,
                                                                          "cli-run")
    assert cfg.explore.p_mode == "off" and cfg.horizon() == T
    assert '"env_steps": 200' in result.output
    assert find_checkpoint(run_dir).name == "ckpt-000000200"
    assert [r["env_steps"] for r in read_metrics(run_dir / "metrics.jsonl") if r["role"] == "actor"] == [
        50, 100, 150, 200]


def test_phi_align_on_commit(tmp_path: Path) -> None:
    """phi.align_on_commit: every commit after round 0 is rigidly aligned to the previous φ, which only
    lowers the distance between the two; round 0 is never aligned."""
    cfg = make_cfg(steps=400, extra=["phi.align_on_commit=true", "phi.steps_per_round=200"])
    train(tmp_path / "run", cfg)
    commits = [r for r in read_metrics(tmp_path / "run" / "metrics.jsonl") if r.get("event") == "phi_commit"]
    assert len(commits) >= 3 and "phi_align_rms_before" not in commits[0]
    for r in commits[1:]:
        assert 0.0 <= r["phi_align_rms_after"] <= r["phi_align_rms_before"] + 1e-6


def test_a_forced_resume_takes_the_new_high_level_box(tmp_path: Path) -> None:
    """π_h's box is configuration: resumed with ``--force`` and another ``high.action_scale``, the learner's π_h,
    the bundles it ships and so the actor's decisions use the new box, not the checkpoint's (R26's
    first fork kept ±20 that way)."""
    train(tmp_path, make_cfg(steps=300), save_buffer=True)
    out = train(tmp_path, make_cfg(steps=600, extra=["high.action_scale=2"]), save_buffer=True, resume="latest",
                force=True)
    assert out["env_steps"] == 600
    new = read_metrics(tmp_path / "metrics.jsonl")
    changed = [r for r in new if r.get("event") == "high_box_changed"]
    assert len(changed) == 1 and changed[0]["from"] == [20.0, 20.0] and changed[0]["to"] == [2.0, 2.0]
    norms = [r["hl_action_norm"] for r in actor_lines(new, "train") if r["env_steps"] > 300 and r.get("hl_action_norm")]
    assert norms and max(norms) <= 2.0 * 2**0.5 + 1e-5  # before: up to 20·√2
    tensors, _ = load_checkpoint(find_checkpoint(tmp_path, "latest"))
    assert tensors["high/actor.high"].tolist() == [2.0, 2.0]


@pytest.mark.parametrize(("key", "metric"), [("phi.spread=10", "phi_spread"), ("phi.xy_floor=1", "phi_xy_floor"),
                                           (None, None)])
def test_phi_options_train_and_log_at_every_commit(tmp_path: Path, key: str | None, metric: str | None) -> None:
    """The two φ terms not in the paper (R30, R31) run in a real serial run and log their mean at each commit;
    the paper's loss (no option) logs neither."""
    out = train(tmp_path, make_cfg(steps=400, extra=[key] if key else []))
    assert out["phase"] == "done"
    commits = [r for r in read_metrics(tmp_path / "metrics.jsonl") if r.get("event") == "phi_commit"]
    assert len(commits) >= 2  # round 0 and at least one round in the train phase
    for name in ("phi_spread", "phi_xy_floor"):
        if name == metric:
            assert all(r[name] >= 0.0 and r[name] == r[name] for r in commits)
        else:
            assert not any(name in r for r in commits)


def test_a_serial_run_records_its_wall_and_cpu_time_across_a_resume(tmp_path: Path) -> None:
    """At each evaluation a ``runner`` record carries the run's wall and CPU seconds so far, summed over its starts
    (the checkpoint keeps them), so a benchmark can put CPU-s per env step beside the learning curve."""
    train(tmp_path, make_cfg(steps=400))
    train(tmp_path, make_cfg(steps=800), resume="latest")
    clock = [r for r in read_metrics(tmp_path / "metrics.jsonl") if r["role"] == "runner"]
    assert [r["env_steps"] for r in clock] == [200, 400, 600, 800]
    assert all(r["clock_from_env_steps"] == 0 and r["cpu_s"] > 0 for r in clock)
    assert all(b["wall_s"] > a["wall_s"] and b["cpu_s"] > a["cpu_s"] for a, b in zip(clock, clock[1:], strict=False))
