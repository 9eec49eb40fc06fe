"""lesc against Stable-Baselines3 SAC + HER on the gymnasium-robotics mazes lesc adapts.
(Past 400 lines: the run, its pickle-free checkpoint and the report share one record format, kept in one script.)

    .venv/bin/python bench/vs_sac_her.py train --env PointMaze_UMaze-v3 --seed 0 --steps 200000 --run-dir DIR \\
        [--eval-every N] [--eval-episodes 50] [--checkpoint-every-s 600] [--no-progress]
    .venv/bin/python bench/vs_sac_her.py report --env PointMaze_UMaze-v3 --lesc DIR [DIR ...] \\
        [--lesc-group LABEL DIR [DIR ...]] --sac-her DIR [DIR ...] [--sac-her-group LABEL DIR [DIR ...]] \\
        --out bench/results/learning/vs_sac_her_PointMaze_UMaze-v3

``train``: SB3 ``SAC("MultiInputPolicy")`` + ``HerReplayBuffer`` (``n_sampled_goal=4``, ``"future"``; all else
SB3's defaults but ``learning_starts`` = the id's T, since HER cannot sample before an episode has ended) on
gymnasium-robotics' env itself, ``gymnasium.make(<id>, continuing_task=False)``: its observation, its sparse 0/1
reward, episodes terminated on success and truncated at the registered T (``--continuing-task``: gymnasium-robotics'
default, running on at the goal; the evaluation is unchanged). ``report``: both systems on one figure, and
lesc's training diagnostics (travel, path found, α, subgoal reach; ``<out>_diag.png``, summaries and the
pretraining steps in the JSON).

Fairness rules: the same task, the same evaluation, comparison by env steps.

- Task = lesc's (``lesc_core/envs/robotics.py``): start cell (1, 1) with gymnasium-robotics' ±0.25·cell noise, the
  goal at the exact D4RL goal-cell centre (its goal noise overridden), success within 0.45 (gymnasium-robotics'
  own), T = the registered ``max_episode_steps``. A reset with seed s starts where lesc's adapter starts with seed s.
  The Ant's contact forces stay out of its observation (qpos ⊕ qvel, as lesc's Ant) unless ``--contact-forces``.
- Evaluation = lesc's (``Actor.evaluate``): every ``--eval-every`` env steps (10k Point, 25k Ant) and at the budget,
  ``--eval-episodes`` deterministic episodes on a separate env that ends at success, episode j reset with seed
  ``seed + eval.seed_offset + j`` (lesc's default offset); success = the goal reached within T.
- Curves are compared by env steps; wall-clock and CPU-seconds per env step (process time of all threads,
  evaluations included; ``--threads`` torch threads, 1 as lesc's default) are reported beside them.

``DIR/metrics.jsonl`` gets one line per evaluation (``role: evaluator``, ``eval: report``, ``env_steps``,
``eval_success_rate``, ``eval_steps_mean``, ``eval_final_dist``, ``time``, ``wall_s``, ``cpu_s``) and ``{"event":
"done"}`` at the budget; a line per evaluation is printed, the progress bar unless ``--no-progress``. Checkpoints
(``DIR/checkpoints/ckpt-*``, named by ``latest.json``; every ``--checkpoint-every-s``, at SIGTERM/SIGINT after the
current step, at the end) hold no pickle: tensors in safetensors, optimiser state as named tensors plus JSON, the
buffer's filled rows in ``numpy.savez``, counters and random-stream states in JSON. ``train`` on a DIR with a
checkpoint resumes it (a larger ``--steps`` continues a finished run). Not exactly as the uninterrupted run: weights,
optimisers, buffer, counters and the torch / numpy / python / action-space / env streams continue, but the episode
in progress is cut (a timeout, as SB3's ``truncate_last_trajectory`` marks it) and a new one starts.
"""

from __future__ import annotations

import argparse
import json
import os
import random
import shutil
import signal
import sys
import time
import warnings
from pathlib import Path
from typing import Any

import gymnasium as gym
import numpy as np
import torch
from rich.console import Console
from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
from safetensors.torch import load_file, save_file
from stable_baselines3 import SAC, HerReplayBuffer

from lesc_core.config import EvalConfig
from lesc_core.envs.robotics import GR_SUCCESS_RADIUS, ROBOTICS_SPECS, import_gymnasium_robotics
from services.analysis.diagnostics import plot_training_diagnostics, summarize_diagnostics
from services.analysis.plots import EvalCurve, curve_rows, plot_curves
from services.run.provenance import machine_info, read_starts
from services.run.runio import atomic_write_text, read_metrics, read_run_config

EVAL_SEED_OFFSET = EvalConfig().seed_offset  # 100000: lesc's reported evaluation seeds
SYSTEM = "sac-her"
FORMAT = 1
_BUFFER_ARRAYS = ("actions", "rewards", "dones", "timeouts", "ep_start", "ep_length")
console = Console(stderr=True)


# ------------------------------------------------------------------------------------------------ the task
class FixedTask(gym.Wrapper):
    """gymnasium-robotics' maze with lesc's fixed task: reset at the start cell (with its noise), the goal at the
    exact goal-cell centre. Reward, termination and ``info["success"]`` are gymnasium-robotics' own."""

    def __init__(self, env: gym.Env, env_id: str) -> None:
        super().__init__(env)
        self.maze_spec = ROBOTICS_SPECS[env_id]
        self.goal = np.array(self.maze_spec.goal, dtype=np.float64)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None) -> tuple[Any, dict]:
        cells = {"reset_cell": np.array(self.maze_spec.reset_cell), "goal_cell": np.array(self.maze_spec.goal_cell)}
        obs, info = self.env.reset(seed=seed, options=cells)
        raw: Any = self.env.unwrapped
        raw.goal = self.goal.copy()  # the exact centre, not the noisy goal its reset drew
        raw.update_target_site_pos()
        obs["desired_goal"] = self.goal.copy()
        info["success"] = bool(np.linalg.norm(obs["achieved_goal"] - self.goal) <= GR_SUCCESS_RADIUS)
        return obs, info


def make_task_env(env_id: str, contact_forces: bool = False, continuing: bool = False) -> FixedTask:
    """``gymnasium.make(env_id, continuing_task=continuing)`` wrapped in :class:`FixedTask` (T: the registered
    one). ``continuing`` (gymnasium-robotics' own default) runs on at the goal, reward 1 while there."""
    if env_id not in ROBOTICS_SPECS:
        raise SystemExit(f"unknown env {env_id!r}; choose one of {', '.join(ROBOTICS_SPECS)}")
    import_gymnasium_robotics(env_id)
    kw: dict[str, Any] = {"continuing_task": continuing}
    if ROBOTICS_SPECS[env_id].robot == "ant" and not contact_forces:
        kw["include_cfrc_ext_in_observation"] = False
    return FixedTask(gym.make(env_id, **kw), env_id)


def evaluate(model: SAC, env: FixedTask, seed: int, episodes: int, stop: Any = None) -> dict[str, float] | None:
    """lesc's reported evaluation (module docstring); None when ``stop()`` turned true on the way."""
    successes, steps, dists = 0, [], []
    for j in range(episodes):
        obs, info = env.reset(seed=seed + EVAL_SEED_OFFSET + j)
        done, t, success = False, 0, False
        while not done:
            action, _ = model.predict(obs, deterministic=True)
            obs, _r, term, trunc, info = env.step(action)
            t += 1
            success = success or bool(info["success"])
            done = term or trunc
        successes += int(success)
        steps.append(t)
        dists.append(float(np.linalg.norm(obs["achieved_goal"] - env.goal)))
        if stop is not None and stop():
            return None
    return {"eval_success_rate": successes / episodes, "eval_steps_mean": float(np.mean(steps)),
            "eval_final_dist": float(np.mean(dists))}


def build_model(a: argparse.Namespace) -> SAC:
    """SB3 SAC + HER with SB3's defaults but for ``learning_starts`` (and ``buffer_size`` if given)."""
    T = ROBOTICS_SPECS[a.env].max_episode_steps
    train_env = make_task_env(a.env, a.contact_forces, continuing=getattr(a, "continuing_task", False))
    return SAC("MultiInputPolicy", train_env, replay_buffer_class=HerReplayBuffer,
               replay_buffer_kwargs={"n_sampled_goal": 4, "goal_selection_strategy": "future"},
               learning_starts=T if a.learning_starts is None else a.learning_starts, buffer_size=a.buffer_size,
               seed=a.seed, device=a.device, verbose=0)


# ------------------------------------------------------------------------------------------- checkpoints
def _optimizers(model: SAC) -> dict[str, torch.optim.Optimizer]:
    opts = {"actor": model.actor.optimizer, "critic": model.critic.optimizer, "ent_coef": model.ent_coef_optimizer}
    return {k: v for k, v in opts.items() if v is not None}  # no ent_coef optimiser with a fixed ent_coef


def _flatten_optimizer(name: str, sd: dict[str, Any], tensors: dict[str, torch.Tensor]) -> dict[str, Any]:
    """Tensors of an optimiser state dict into ``tensors`` (``optim/<name>/<param>/<key>``); the rest, returned."""
    rest: dict[str, dict[str, Any]] = {}
    for pid, entry in sd["state"].items():
        for k, v in entry.items():
            if torch.is_tensor(v):
                tensors[f"optim/{name}/{pid}/{k}"] = v.detach().cpu().clone().contiguous()
            else:
                rest.setdefault(str(pid), {})[k] = v
    return {"param_groups": sd["param_groups"], "state": rest}


def _unflatten_optimizer(name: str, meta: dict[str, Any], tensors: dict[str, torch.Tensor]) -> dict[str, Any]:
    state: dict[int, dict[str, Any]] = {int(p): dict(v) for p, v in meta["state"].items()}
    prefix = f"optim/{name}/"
    for key, v in tensors.items():
        if key.startswith(prefix):
            pid, k = key[len(prefix):].split("/", 1)
            state.setdefault(int(pid), {})[k] = v
    groups = [{k: tuple(v) if isinstance(v, list) and k != "params" else v for k, v in g.items()}
              for g in meta["param_groups"]]  # betas come back as a tuple
    return {"state": state, "param_groups": groups}


def _env_streams(model: SAC) -> tuple[Any, Any]:
    raw: Any = model.get_env().envs[0].unwrapped  # type: ignore[union-attr]
    return raw, raw.ant_env if hasattr(raw, "ant_env") else raw.point_env


def save_checkpoint(run_dir: Path, model: SAC, extra: dict[str, Any]) -> Path:
    """Write ``checkpoints/ckpt-<steps>-<ns>`` through a temporary directory, point ``latest.json`` at it, drop
    the older ones."""
    root = run_dir / "checkpoints"
    tmp = root / f".tmp-{os.getpid()}-{time.time_ns()}"
    tmp.mkdir(parents=True)
    tensors = {f"policy/{k}": v.detach().cpu().clone().contiguous() for k, v in model.policy.state_dict().items()}
    optim = {n: _flatten_optimizer(n, o.state_dict(), tensors) for n, o in _optimizers(model).items()}
    if model.ent_coef_optimizer is not None:
        tensors["log_ent_coef"] = model.log_ent_coef.detach().cpu().clone()
    tensors["rng/torch"] = torch.get_rng_state()
    save_file(tensors, str(tmp / "model.safetensors"))
    rb: Any = model.replay_buffer
    n = rb.buffer_size if rb.full else rb.pos
    arrays = {f"obs.{k}": v[:n] for k, v in rb.observations.items()}
    arrays |= {f"next_obs.{k}": v[:n] for k, v in rb.next_observations.items()}
    arrays |= {k: getattr(rb, k)[:n] for k in _BUFFER_ARRAYS} | {"_current_ep_start": rb._current_ep_start}
    np.savez(tmp / "buffer.npz", **arrays)
    np_state = np.random.get_state()
    maze, robot = _env_streams(model)
    state = {"format": FORMAT, "num_timesteps": int(model.num_timesteps), "_n_updates": int(model._n_updates),
             "_episode_num": int(model._episode_num), **extra, "optim": optim,
             "buffer": {"pos": int(rb.pos), "full": bool(rb.full), "buffer_size": int(rb.buffer_size), "rows": n},
             "rng": {"numpy": [np_state[0], np_state[1].tolist(), *(float(x) for x in np_state[2:])],
                     "python": random.getstate(), "action_space": model.action_space.np_random.bit_generator.state,
                     "env_maze": maze.np_random.bit_generator.state, "env_robot": robot.np_random.bit_generator.state}}
    (tmp / "state.json").write_text(json.dumps(state))
    final = root / f"ckpt-{model.num_timesteps:09d}-{time.time_ns()}"
    os.replace(tmp, final)
    atomic_write_text(root / "latest.json", json.dumps({"dir": final.name}))
    for old in root.glob("ckpt-*"):
        if old != final:
            shutil.rmtree(old, ignore_errors=True)
    return final


def latest_checkpoint(run_dir: Path) -> Path | None:
    """The checkpoint ``latest.json`` names, else the newest complete one, else None."""
    root = run_dir / "checkpoints"
    try:
        named = root / json.loads((root / "latest.json").read_text())["dir"]
        if (named / "state.json").is_file():
            return named
    except (OSError, ValueError, KeyError):
        pass
    done = sorted(p for p in root.glob("ckpt-*") if (p / "state.json").is_file())
    return done[-1] if done else None


def load_checkpoint(ckpt: Path, model: SAC) -> dict[str, Any]:
    """Restore :func:`save_checkpoint`'s entries into ``model`` (built as the run was); returns the state."""
    state = json.loads((ckpt / "state.json").read_text())
    tensors = load_file(str(ckpt / "model.safetensors"))
    model.policy.load_state_dict({k[7:]: v for k, v in tensors.items() if k.startswith("policy/")}, strict=True)
    if model.ent_coef_optimizer is not None:
        with torch.no_grad():
            model.log_ent_coef.copy_(tensors["log_ent_coef"])
    for name, opt in _optimizers(model).items():
        opt.load_state_dict(_unflatten_optimizer(name, state["optim"][name], tensors))
    rb: Any = model.replay_buffer
    meta = state["buffer"]
    if meta["buffer_size"] != rb.buffer_size:
        raise SystemExit(f"{ckpt}: buffer_size {meta['buffer_size']} there, {rb.buffer_size} here")
    n = meta["rows"]
    with np.load(ckpt / "buffer.npz", allow_pickle=False) as f:
        for k in rb.observations:
            rb.observations[k][:n], rb.next_observations[k][:n] = f[f"obs.{k}"], f[f"next_obs.{k}"]
        for k in _BUFFER_ARRAYS:
            getattr(rb, k)[:n] = f[k]
        rb._current_ep_start[:] = f["_current_ep_start"]
    rb.pos, rb.full = meta["pos"], meta["full"]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        rb.truncate_last_trajectory()  # the episode in progress ends here; a new one starts below
    model.num_timesteps, model._n_updates, model._episode_num = (
        state["num_timesteps"], state["_n_updates"], state["_episode_num"])
    rng = state["rng"]
    maze, robot = _env_streams(model)
    maze.np_random.bit_generator.state, robot.np_random.bit_generator.state = rng["env_maze"], rng["env_robot"]
    venv: Any = model.get_env()
    venv._reset_seeds()  # continue the env's streams: no reseed at this reset
    model._last_obs = venv.reset()
    model._last_episode_starts = np.ones((venv.num_envs,), dtype=bool)
    model.action_space.np_random.bit_generator.state = rng["action_space"]
    kind, keys, pos, has_gauss, cached = rng["numpy"]
    np.random.set_state((kind, np.array(keys, dtype=np.uint32), int(pos), int(has_gauss), float(cached)))
    random.setstate((rng["python"][0], tuple(rng["python"][1]), rng["python"][2]))
    torch.set_rng_state(tensors["rng/torch"])
    return state


# ------------------------------------------------------------------------------------------------- train
def train(a: argparse.Namespace) -> None:
    run_dir = Path(a.run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    metrics_path = run_dir / "metrics.jsonl"
    if a.eval_every is None:
        a.eval_every = 25_000 if ROBOTICS_SPECS[a.env].robot == "ant" else 10_000
    torch.set_num_threads(a.threads)
    model = build_model(a)
    eval_env = make_task_env(a.env, a.contact_forces)
    ckpt = latest_checkpoint(run_dir)
    next_eval, last_eval, wall0, cpu0 = a.eval_every, -1, 0.0, 0.0
    if ckpt is not None:
        saved = json.loads((ckpt / "state.json").read_text())["args"]
        keys = ("env", "seed", "contact_forces", "device", "buffer_size")
        differ = {k: (saved.get(k), vars(a)[k]) for k in keys if saved.get(k) != vars(a)[k]}
        if differ:
            raise SystemExit(f"{run_dir} holds a run with other settings (there, here): {differ}")
        rows = read_metrics(metrics_path) if metrics_path.exists() else []
        if any(r.get("event") == "done" and r["env_steps"] >= a.steps for r in rows):
            console.print(f"{run_dir}: already done at a budget of {a.steps:,} steps")
            return
        state = load_checkpoint(ckpt, model)
        next_eval, last_eval, wall0, cpu0 = state["next_eval"], state["last_eval"], state["wall_s"], state["cpu_s"]
    elif metrics_path.exists():  # lines of a start that wrote no checkpoint: set aside, this run starts afresh
        metrics_path.rename(run_dir / f"metrics.jsonl.stale-{int(time.time())}")
    import gymnasium_robotics
    import stable_baselines3

    atomic_write_text(run_dir / "config.json", json.dumps(
        {"system": SYSTEM, "args": vars(a), "learning_starts": model.learning_starts, "T": ROBOTICS_SPECS[a.env].T,
         "eval_seed_offset": EVAL_SEED_OFFSET, "stable_baselines3": stable_baselines3.__version__,
         "gymnasium_robotics": gymnasium_robotics.__version__, "machine": machine_info()}, indent=1))
    metrics = metrics_path.open("a", buffering=1)
    t0, c0 = time.monotonic(), time.process_time()

    def log(rec: dict[str, Any]) -> None:
        metrics.write(json.dumps({"time": time.time(), **rec}) + "\n")

    def clocks() -> dict[str, float]:
        return {"wall_s": wall0 + time.monotonic() - t0, "cpu_s": cpu0 + time.process_time() - c0}

    def checkpoint() -> None:
        save_checkpoint(run_dir, model, {"args": vars(a), "next_eval": next_eval, "last_eval": last_eval, **clocks()})

    if ckpt is not None:
        log({"event": "resume", "env_steps": model.num_timesteps, "checkpoint": ckpt.name})
    _total, callback = model._setup_learn(a.steps - model.num_timesteps, None, reset_num_timesteps=ckpt is None)
    callback.on_training_start(locals(), globals())
    stop: list[str] = []
    previous = {s: signal.signal(s, lambda n, _f: stop.append(signal.Signals(n).name))
                for s in (signal.SIGTERM, signal.SIGINT)}
    last_ckpt = time.monotonic()
    bar = Progress(TextColumn(f"[bold]{a.env} s{a.seed}"), BarColumn(), TextColumn("{task.completed:,.0f}/"
                   "{task.total:,.0f} steps · {task.fields[sps]:.0f} steps/s · eval {task.fields[ev]}"),
                   TimeElapsedColumn(), console=console, disable=a.no_progress)
    try:
        with bar:
            task = bar.add_task("train", total=a.steps, completed=model.num_timesteps, sps=0.0, ev="-")
            start_steps = model.num_timesteps
            while not stop:  # SB3's learn() loop (one step, one update), with lesc's evaluation and checkpoints
                if model.num_timesteps < a.steps:
                    model.collect_rollouts(model.get_env(), train_freq=model.train_freq, callback=callback,
                                           action_noise=model.action_noise, learning_starts=model.learning_starts,
                                           replay_buffer=model.replay_buffer, log_interval=None)
                    if model.num_timesteps > model.learning_starts:
                        model.train(batch_size=model.batch_size, gradient_steps=model.gradient_steps)
                steps = model.num_timesteps
                if steps >= next_eval or (steps >= a.steps and last_eval < steps):
                    res = evaluate(model, eval_env, a.seed, a.eval_episodes, stop=lambda: bool(stop))
                    if res is None:
                        break  # stopped mid-evaluation: it runs again after the resume
                    log({"role": "evaluator", "eval": "report", "env_steps": steps, **res, "updates":
                         model._n_updates, "episodes": a.eval_episodes, **clocks()})
                    next_eval, last_eval = (steps // a.eval_every + 1) * a.eval_every, steps
                    bar.update(task, ev=f"{res['eval_success_rate']:.2f}")
                    console.print(f"{a.env} seed {a.seed}: {steps:,} steps, eval success {res['eval_success_rate']:.2f}"
                                  f", final dist {res['eval_final_dist']:.2f} m, {clocks()['wall_s']:.0f} s")
                if steps >= a.steps:
                    break
                if 0 <= a.checkpoint_every_s <= time.monotonic() - last_ckpt:
                    checkpoint()
                    last_ckpt = time.monotonic()
                if steps % 100 == 0:
                    bar.update(task, completed=steps, sps=(steps - start_steps) / max(time.monotonic() - t0, 1e-9))
    finally:
        for s in previous:
            signal.signal(s, signal.SIG_IGN)  # a second signal must not cut the final checkpoint
        checkpoint()
        if model.num_timesteps >= a.steps and last_eval == model.num_timesteps:  # the budget's evaluation ran
            log({"event": "done", "env_steps": model.num_timesteps, **clocks()})
        metrics.close()
        for s, h in previous.items():
            signal.signal(s, h)
    if stop:
        console.print(f"{stop[0]}: checkpoint written at {model.num_timesteps:,} steps")


# ------------------------------------------------------------------------------------------------ report
def _clock_of(rows: list[dict[str, Any]]) -> dict[str, float | None]:
    """A run's env steps, wall-clock seconds and CPU seconds (per env step too): SAC+HER logs them, and so does a
    serial lesc run at each evaluation (``role: runner``, counted from ``clock_from_env_steps``, where a run
    resumed from a checkpoint older than that record began counting); for a lesc run without them, the wall
    clock is the sum of its metrics' time spans between resumes and CPU time is unknown."""
    steps = max((int(r["env_steps"]) for r in rows if "env_steps" in r), default=0)
    clocked = [r for r in rows if "wall_s" in r and "cpu_s" in r and "env_steps" in r]
    if clocked:
        last = max(clocked, key=lambda r: (r["env_steps"], r.get("time", 0.0)))
        wall, cpu = float(last["wall_s"]), float(last["cpu_s"])
        steps = int(last["env_steps"])
        counted = steps - int(last.get("clock_from_env_steps", 0))
        return {"env_steps": steps, "wall_s": wall, "cpu_s": cpu,
                "wall_s_per_step": wall / counted if counted > 0 else None,
                "cpu_s_per_step": cpu / counted if counted > 0 else None}
    wall, span = 0.0, []
    for r in rows:
        if r.get("event") == "resume" and span:
            wall, span = wall + span[-1] - span[0], []
        if "time" in r:
            span.append(float(r["time"]))
    wall += span[-1] - span[0] if span else 0.0
    return {"env_steps": steps, "wall_s": wall, "cpu_s": None, "wall_s_per_step": wall / steps if steps else None,
            "cpu_s_per_step": None}


def _run_name(run_dir: Path) -> str:
    """A run directory as its parent and own name (``sac_her/PointMaze_UMaze-v3-s0``), no machine's path."""
    return "/".join(Path(run_dir).resolve().parts[-2:])


def sac_her_curve(run_dir: Path, env: str) -> tuple[EvalCurve, dict[str, Any]]:
    """One SAC+HER run directory's curve and record."""
    cfg = json.loads((run_dir / "config.json").read_text())
    if cfg["args"]["env"] != env:
        raise SystemExit(f"{run_dir} is a run on {cfg['args']['env']}, not {env}")
    rows = read_metrics(run_dir / "metrics.jsonl")
    evals = [(int(r["env_steps"]), float(r["eval_success_rate"])) for r in rows if r.get("eval") == "report"]
    curve = EvalCurve.from_evals(env, SYSTEM, int(cfg["args"]["eval_episodes"]), evals, T=cfg["T"])
    return curve, {"dir": _run_name(run_dir), "seed": cfg["args"]["seed"], "machine": cfg["machine"], **_clock_of(rows)}


def lesc_curve(run_dir: Path, env: str) -> tuple[EvalCurve, dict[str, Any]]:
    """One lesc run directory's curve and record."""
    curve, cfg = EvalCurve.from_run(run_dir), read_run_config(run_dir)
    if curve.env != env:
        raise SystemExit(f"{run_dir} is a run on {curve.env}, not {env}")
    starts, rows = read_starts(run_dir), read_metrics(run_dir / "metrics.jsonl")
    machine = starts[-1]["machine"] if starts else None
    pretrain = [int(r["env_steps"]) for r in rows if r.get("role") == "actor" and r.get("kind") == "pretrain"]
    return curve, {"dir": _run_name(run_dir), "seed": cfg.seed, "preset": cfg.preset, "machine": machine,
                   "setting_hash": cfg.setting_hash(), **_clock_of(rows),
                   # the random-start episodes before any policy learns, counted in its env steps
                   "pretrain_env_steps": max(pretrain, default=0),
                   "diagnostics": summarize_diagnostics(run_dir)}  # travel, path found, α, subgoal reach


def report(a: argparse.Namespace) -> dict[str, Any]:
    out = Path(a.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    systems = {"lesc": [lesc_curve(Path(d), a.env) for d in a.lesc]}
    for label, *dirs in a.lesc_group or []:
        systems[label] = [lesc_curve(Path(d), a.env) for d in dirs]
    systems[SYSTEM] = [sac_her_curve(Path(d), a.env) for d in a.sac_her]
    for label, *dirs in a.sac_her_group or []:
        systems[label] = [sac_her_curve(Path(d), a.env) for d in dirs]
    curves = [c for runs in systems.values() for c, _ in runs]
    labels = [name for name, runs in systems.items() for _ in runs]
    plot_curves(curves, Path(f"{out}.png"), labels=labels)
    rows, _info = curve_rows(curves, labels)
    with Path(f"{out}.csv").open("w") as f:
        f.write("env,system,env_steps,mean,ci_low,ci_high,n_runs\n")
        f.writelines(f"{r['env']},{r['preset']},{r['env_steps']},{r['mean']:.6g},{r['ci_low']:.6g},"
                     f"{r['ci_high']:.6g},{r['n_runs']}\n" for r in rows)
    summary: dict[str, Any] = {"env": a.env, "T": ROBOTICS_SPECS[a.env].max_episode_steps,
                               "success_radius": GR_SUCCESS_RADIUS, "machine": machine_info(), "systems": {}}
    for name, runs in systems.items():
        mine = [r for r in rows if r["preset"] == name]
        hit = [r["env_steps"] for r in mine if r["mean"] >= 0.8]
        after = [r["mean"] for r in mine if hit and r["env_steps"] >= hit[0]]
        summary["systems"][name] = {  # the target's two figures: when the mean first reaches 0.8, and whether it stays
            "n_runs": len(runs), "first_step_mean_ge_0.8": hit[0] if hit else None,
            "min_mean_after_first_0.8": min(after) if after else None,
            "runs": [{**rec, "evals": [[int(s), float(v)] for s, v in zip(c.steps, c.success, strict=True)]}
                     for c, rec in runs]}
    Path(f"{out}.json").write_text(json.dumps(summary, indent=1))
    lesc_dirs = [("lesc", Path(d)) for d in a.lesc] + [(label, Path(d)) for label, *dirs in a.lesc_group or []
                                                       for d in dirs]
    plot_training_diagnostics([d for _, d in lesc_dirs], Path(f"{out}_diag.png"),
                              labels=[f"{name} {_run_name(d)}" for name, d in lesc_dirs])
    console.print(f"wrote {out}.png, .csv, .json and _diag.png (lesc's training diagnostics)")
    return summary


def main(argv: list[str] | None = None) -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0] if __doc__ else None)
    sub = p.add_subparsers(dest="cmd", required=True)
    t = sub.add_parser("train", help="train SB3 SAC + HER, resuming from DIR's checkpoint if it has one")
    t.add_argument("--env", required=True, choices=list(ROBOTICS_SPECS))
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, required=True, help="env-step budget")
    t.add_argument("--run-dir", required=True)
    t.add_argument("--eval-every", type=int, default=None, help="env steps (default 10000 Point, 25000 Ant)")
    t.add_argument("--eval-episodes", type=int, default=50)
    t.add_argument("--checkpoint-every-s", type=float, default=600.0, help="seconds; < 0: only at the end")
    t.add_argument("--learning-starts", type=int, default=None, help="default: the id's T")
    t.add_argument("--buffer-size", type=int, default=1_000_000, help="SB3's default")
    t.add_argument("--threads", type=int, default=1, help="torch threads")
    t.add_argument("--device", default="cpu")
    t.add_argument("--contact-forces", action="store_true", help="Ant: keep contact forces in the observation")
    t.add_argument("--continuing-task", action="store_true",
                   help="train on gymnasium-robotics' default task, which runs on at the goal (reward 1 while "
                        "there); the evaluation still ends at success. SB3's HER keeps a transition's own done "
                        "flag for its relabelled goals, so with episodes that end at success a real success is "
                        "terminal and a hindsight one is not")
    t.add_argument("--no-progress", action="store_true")
    r = sub.add_parser("report", help="figure, CSV and JSON of lesc vs SAC + HER run directories")
    r.add_argument("--env", required=True, choices=list(ROBOTICS_SPECS))
    r.add_argument("--lesc", nargs="+", required=True)
    r.add_argument("--lesc-group", nargs="+", action="append", metavar=("LABEL", "DIR"),
                   help="more lesc runs under their own label (e.g. another setting); may be repeated")
    r.add_argument("--sac-her", nargs="+", required=True)
    r.add_argument("--sac-her-group", nargs="+", action="append", metavar=("LABEL", "DIR"),
                   help="more SAC+HER runs under their own label (e.g. --continuing-task); may be repeated")
    r.add_argument("--out", required=True, help="path without suffix")
    a = p.parse_args(argv)
    train(a) if a.cmd == "train" else report(a)


if __name__ == "__main__":
    main(sys.argv[1:])
