"""bench/vs_sac_her.py: SB3 SAC + HER on lesc's fixed gymnasium-robotics task, lesc's evaluation, a resume from a
pickle-free checkpoint, and the lesc-vs-SAC+HER report. Real MuJoCo, tiny runs (T = 300, so HER's first update
waits for step 301: 350 steps and 50 updates, resumed to 400)."""

from __future__ import annotations

import argparse
import json
import shutil
from pathlib import Path

import numpy as np
import pytest

from bench.vs_sac_her import FixedTask, build_model, latest_checkpoint, load_checkpoint, main, make_task_env
from lesc_core.envs import ROBOTICS_SPECS, make_env
from services.run.runio import read_metrics
from tests.test_trainer import make_cfg, train

ENV = "PointMaze_UMaze-v3"
FAST = ["--env", ENV, "--seed", "0", "--eval-every", "200", "--eval-episodes", "2", "--learning-starts", "300",
        "--buffer-size", "2000", "--no-progress"]


@pytest.fixture(scope="module")
def sac_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run_dir = tmp_path_factory.mktemp("sac") / "s0"
    main(["train", *FAST, "--steps", "350", "--run-dir", str(run_dir)])
    return run_dir


def test_task_is_lescs_fixed_task() -> None:
    env, lesc = make_task_env(ENV), make_env(ENV)
    assert isinstance(env, FixedTask) and env.spec is not None and env.spec.max_episode_steps == 300
    spec = ROBOTICS_SPECS[ENV]
    goal = np.array(env.unwrapped.maze.cell_rowcol_to_xy(np.array([3, 1])))  # type: ignore[attr-defined]
    start = np.array(env.unwrapped.maze.cell_rowcol_to_xy(np.array([1, 1])))  # type: ignore[attr-defined]
    for seed in (0, 100_000, 7):
        obs, info = env.reset(seed=seed)
        o_lesc, _ = lesc.reset(seed=seed)
        np.testing.assert_array_equal(obs["desired_goal"], goal)  # the exact cell centre, no goal noise
        np.testing.assert_array_equal(obs["desired_goal"], o_lesc["desired_goal"])
        np.testing.assert_array_equal(env.unwrapped.goal, goal)  # type: ignore[attr-defined]
        assert np.all(np.abs(obs["achieved_goal"] - start) <= 0.25 * spec.cell_size + 1e-9) and not info["success"]
        np.testing.assert_allclose(obs["achieved_goal"], o_lesc["achieved_goal"])  # same seed, same start
    assert not env.unwrapped.continuing_task  # type: ignore[attr-defined]
    env.unwrapped.point_env.data.qpos[:2] = goal + [0.3, 0.3]  # type: ignore[attr-defined]
    _obs, reward, terminated, _trunc, info = env.step(np.zeros(2))
    assert reward == 1.0 and terminated and info["success"]  # ‖Δ‖ ≈ 0.42 ≤ 0.45: gymnasium-robotics' success
    env.close()
    lesc.close()


def test_train_writes_eval_and_done_lines(sac_run: Path) -> None:
    rows = read_metrics(sac_run / "metrics.jsonl")
    evals = [r for r in rows if r.get("role") == "evaluator"]
    assert [r["env_steps"] for r in evals] == [200, 350]  # every 200 and at the budget
    for r in evals:
        assert r["eval"] == "report" and 0.0 <= r["eval_success_rate"] <= 1.0
        assert 1 <= r["eval_steps_mean"] <= 300 and r["eval_final_dist"] >= 0.0
        assert r["wall_s"] > 0 and r["cpu_s"] > 0 and r["time"] > 0
    assert rows[-1]["event"] == "done" and rows[-1]["env_steps"] == 350
    cfg = json.loads((sac_run / "config.json").read_text())
    assert cfg["args"]["env"] == ENV and cfg["learning_starts"] == 300 and cfg["eval_seed_offset"] == 100_000
    assert cfg["stable_baselines3"] and cfg["gymnasium_robotics"] == "1.4.2" and cfg["machine"]["cpu"]


def test_checkpoint_holds_no_pickle(sac_run: Path) -> None:
    ckpt = latest_checkpoint(sac_run)
    assert ckpt is not None
    files = [p for p in (sac_run / "checkpoints").rglob("*") if p.is_file()]
    assert files and {p.suffix for p in files} <= {".safetensors", ".npz", ".json"}
    with np.load(ckpt / "buffer.npz", allow_pickle=False) as f:
        arrays = {k: f[k] for k in f.files}
    assert {"obs.observation", "next_obs.desired_goal", "actions", "ep_start", "ep_length", "_current_ep_start"} \
        <= set(arrays)
    assert all(a.dtype != object for a in arrays.values()) and len(arrays["actions"]) == 350
    state = json.loads((ckpt / "state.json").read_text())
    assert state["num_timesteps"] == 350 and state["_n_updates"] == 50 and state["buffer"]["pos"] == 350
    assert state["next_eval"] == 400


def test_checkpoint_restores_weights_buffer_and_counters(sac_run: Path) -> None:
    ckpt = latest_checkpoint(sac_run)
    assert ckpt is not None
    args = argparse.Namespace(env=ENV, contact_forces=False, learning_starts=300, buffer_size=2000, seed=0,
                              device="cpu")
    model = build_model(args)
    load_checkpoint(ckpt, model)
    rb = model.replay_buffer
    assert model.num_timesteps == 350 and model._n_updates == 50 and rb.pos == 350 and not rb.full  # type: ignore
    with np.load(ckpt / "buffer.npz", allow_pickle=False) as f:
        np.testing.assert_array_equal(rb.observations["achieved_goal"][:350], f["obs.achieved_goal"])  # type: ignore
        np.testing.assert_array_equal(rb.actions[:350], f["actions"])  # type: ignore[union-attr]
    assert rb.dones[349, 0] == 1.0 and rb.ep_length[349, 0] > 0  # type: ignore[union-attr]  # the cut episode
    fresh = build_model(args)
    assert model.log_ent_coef.item() != fresh.log_ent_coef.item()  # trained, then restored
    assert model.actor.optimizer.state_dict()["state"]  # Adam moments came back


def test_resume_continues(sac_run: Path, tmp_path: Path) -> None:
    run_dir = tmp_path / "s0"
    shutil.copytree(sac_run, run_dir)
    main(["train", *FAST, "--steps", "400", "--run-dir", str(run_dir)])
    rows = read_metrics(run_dir / "metrics.jsonl")
    assert [(r.get("event"), r["env_steps"]) for r in rows] == [
        (None, 200), (None, 350), ("done", 350), ("resume", 350), (None, 400), ("done", 400)]
    assert rows[4]["cpu_s"] > rows[1]["cpu_s"] and rows[4]["wall_s"] > rows[1]["wall_s"]  # clocks add up
    ckpt = latest_checkpoint(run_dir)
    assert ckpt is not None and len(list((run_dir / "checkpoints").glob("ckpt-*"))) == 1
    state = json.loads((ckpt / "state.json").read_text())
    assert state["num_timesteps"] == 400 and state["_n_updates"] == 100 and state["buffer"]["pos"] == 400
    main(["train", *FAST, "--steps", "400", "--run-dir", str(run_dir)])  # done at this budget: nothing to do
    assert len(read_metrics(run_dir / "metrics.jsonl")) == len(rows)
    with pytest.raises(SystemExit, match="other settings"):
        main(["train", *FAST[:2], "--seed", "1", *FAST[4:], "--steps", "600", "--run-dir", str(run_dir)])


def test_report(sac_run: Path, tmp_path: Path) -> None:
    lesc_dir, sac_b = tmp_path / "lesc0", tmp_path / "s1"
    train(lesc_dir, make_cfg(env=ENV, steps=300))  # a tiny real lesc run: T = 50, evaluations at 200 and 300
    shutil.copytree(sac_run, sac_b)  # a second SAC+HER run directory (the same curve: a zero-width interval)
    out = tmp_path / "results" / f"vs_sac_her_{ENV}"
    main(["report", "--env", ENV, "--lesc", str(lesc_dir), "--sac-her", str(sac_run), str(sac_b), "--out", str(out)])
    assert Path(f"{out}.png").stat().st_size > 10_000
    lines = Path(f"{out}.csv").read_text().splitlines()
    assert lines[0] == "env,system,env_steps,mean,ci_low,ci_high,n_runs"
    body = [ln.split(",") for ln in lines[1:]]
    assert [(r[1], int(r[2]), int(r[6])) for r in body] == [("lesc", 200, 1), ("lesc", 300, 1),
                                                           ("sac-her", 200, 2), ("sac-her", 350, 2)]
    summary = json.loads(Path(f"{out}.json").read_text())
    assert summary["env"] == ENV and summary["machine"]["cpu"]
    sac = summary["systems"]["sac-her"]
    assert sac["n_runs"] == 2 and [s for s, _ in sac["runs"][0]["evals"]] == [200, 350]
    assert sac["runs"][0]["env_steps"] == 350 and sac["runs"][0]["cpu_s_per_step"] > 0
    lesc = summary["systems"]["lesc"]
    assert lesc["n_runs"] == 1 and [s for s, _ in lesc["runs"][0]["evals"]] == [200, 300]
    assert lesc["runs"][0]["wall_s_per_step"] > 0 and lesc["runs"][0]["cpu_s_per_step"] > 0  # its runner records
    assert {"first_step_mean_ge_0.8"} <= set(sac) and {"first_step_mean_ge_0.8"} <= set(lesc)
    run = lesc["runs"][0]  # where lesc's steps went before training, and its diagnostics beside the curve
    assert 0 < run["pretrain_env_steps"] < 300 and run["diagnostics"]["episodes_in_window"] > 0
    assert Path(f"{out}_diag.png").stat().st_size > 10_000
    with pytest.raises(SystemExit, match="not AntMaze"):
        main(["report", "--env", "AntMaze_UMaze-v5", "--lesc", str(lesc_dir), "--sac-her", str(sac_run),
              "--out", str(out)])
