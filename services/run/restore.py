"""Checkpoint → live object: the learner, the planner, φ, or a policy to evaluate, rebuilt in this process.

Every reader of a checkpoint outside training goes through here (``lesc eval``, ``lesc measures``, the research
probes of ``lesc_lab``), and the checkpoint's tensor names are spelled only here (:data:`PREFIX`). Everything runs
serially on an in-memory transport, as the run's own roles would: the learner restores from its own state, the
planner and the evaluator take the learner's bundles, so what they compute is what the run would compute.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lesc_core.agent.networks import mlp
from lesc_core.agent.replay import EpisodeReplay
from lesc_core.config import RunConfig
from lesc_core.envs import make_env
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner, encode_pool_episode
from lesc_core.roles.planner import Planner
from lesc_core.wire.messages import EvalResult
from lesc_core.wire.transport import InMemoryTransport
from services.run.checkpoints import find_checkpoint, load_checkpoint, saved_config
from services.run.runio import read_run_config

PREFIX = {
    "phi": "phi/phi.", "phi_committed": "phi/phi_committed.", "value": "value/v.",
    "rnd_predictor": "rnd/rnd_predictor.", "rnd_target": "rnd/rnd_target.",
    "high_actor": "high/actor.", "low_actor": "low/actor.",
}
"""The learner checkpoint's tensor-name prefixes (``<component>/<module>.``) of the networks read back here."""


def tensors_under(tensors: dict[str, torch.Tensor], prefix: str) -> dict[str, torch.Tensor]:
    """The tensors named ``prefix…``, with the prefix removed; ``KeyError`` naming it when there are none."""
    out = {k[len(prefix):]: v for k, v in tensors.items() if k.startswith(prefix)}
    if not out:
        raise KeyError(f"checkpoint has no tensors {prefix}* (a flat-sac run has no planner networks)")
    return out


def learner_from_checkpoint(ckpt: Path, with_buffer: bool = False, swapped: dict[str, torch.Tensor] | None = None,
                            tx: InMemoryTransport | None = None) -> tuple[RunConfig, Learner, dict[str, Any]]:
    """The run's learner restored from ``ckpt`` (its config, the learner, the checkpoint's state). ``swapped``
    tensors replace the checkpoint's before loading; ``with_buffer`` also loads ``buffer.npz`` (replay and pool)."""
    saved = saved_config(ckpt)
    if saved is None:
        raise SystemExit(f"{ckpt} has no config.json (written before configs were saved)")
    if with_buffer and not (ckpt / "buffer.npz").exists():
        raise SystemExit(f"{ckpt} has no buffer.npz (run with --save-buffer)")
    cfg = RunConfig.model_validate(saved)
    tensors, state = load_checkpoint(ckpt)
    tensors.update(swapped or {})
    learner = Learner(cfg, tx or InMemoryTransport(), serial=True)
    if with_buffer:
        learner.replay.load_npz(str(ckpt / "buffer.npz"))
    learner.load_state_dict(tensors, state, with_buffer=with_buffer)
    return cfg, learner, state


def load_planner(ckpt: Path) -> tuple[RunConfig, Learner, Planner]:
    """The checkpoint's learner (with its buffer) and a planner holding its planner bundle and its pool."""
    cfg, learner, _state = learner_from_checkpoint(ckpt, with_buffer=True)
    planner = Planner(cfg, InMemoryTransport())
    blob = learner.pack_bundle("planner")
    if blob is None or not planner.load_weights(blob):
        raise SystemExit(f"{ckpt}: no planner bundle (phase {learner.phase})")
    for entry in learner.core.outbox:
        planner.add_pool_episode(encode_pool_episode(entry))
    planner.rebuild_caches()
    return cfg, learner, planner


def planner_from_run(run_dir: Path, checkpoint: str = "latest", seed: int = 0, random_episodes: int = 20
                     ) -> tuple[Planner, dict[str, Any], str]:
    """A planner with φ, V and RND from a run's checkpoint and its pool filled; (planner, state, pool source).

    The pool is the most recent ``plan.pool_episodes`` episodes of ``buffer.npz`` when the checkpoint has one,
    else ``random_episodes`` fresh random-start episodes with uniform random actions (for ``lesc measures`` on a
    run checkpointed without its buffer)."""
    cfg = read_run_config(run_dir)
    ckpt = find_checkpoint(run_dir, checkpoint)
    tensors, state = load_checkpoint(ckpt)
    planner = Planner(cfg, InMemoryTransport())
    planner.rng = np.random.default_rng(seed)
    with torch.no_grad():
        for mod, name in ((planner.phi.net, "phi"), (planner.value.net, "value"),
                          (planner.rnd.predictor, "rnd_predictor"), (planner.rnd.target, "rnd_target")):
            mod.load_state_dict(tensors_under(tensors, PREFIX[name]), strict=True)
            mod.eval()
    planner.versions["bundle"] = 0
    buf = ckpt / "buffer.npz"
    if buf.exists():
        with np.load(buf, allow_pickle=False) as f:
            cap, T, D, A, _ = (int(x) for x in f["meta"])
        replay = EpisodeReplay(cap, T, D, A)
        replay.load_npz(str(buf))
        slots = replay.pool_slots(cfg.plan.pool_episodes)
        if slots.size == 0:
            raise ValueError(f"{buf} holds no episodes")
        episodes = [(replay.obs[s], replay.xy[s]) for s in slots]
        source = f"buffer.npz ({len(episodes)} episodes)"
    else:
        episodes = _random_episodes(cfg, random_episodes, seed)
        source = f"{len(episodes)} random-start random-action episodes"
    for k, (obs, xy) in enumerate(episodes):
        planner.pool[str(k)] = {"obs": np.asarray(obs, np.float32), "xy": np.asarray(xy, np.float32), "ver": -1}
    planner.rebuild_caches()
    return planner, state, source


def _random_episodes(cfg: RunConfig, n_episodes: int, seed: int) -> list[tuple[np.ndarray, np.ndarray]]:
    """(obs (T+1, D), xy (T+1, 2)) of ``n_episodes`` random-start, uniform-random-action episodes."""
    env = make_env(cfg.env, **cfg.env_kwargs)
    rng = np.random.default_rng(seed)
    env.action_space.seed(seed)
    out = []
    for j in range(n_episodes):
        o, _ = env.reset(seed=seed + 1000 + j, options={"random_start": True})
        obs, xy = [o["observation"]], [o["achieved_goal"]]
        done = False
        while not done:
            a = rng.uniform(env.action_space.low, env.action_space.high).astype(np.float32)
            o, _r, term, trunc, _i = env.step(a)
            obs.append(o["observation"])
            xy.append(o["achieved_goal"])
            done = term or trunc
        out.append((np.asarray(obs, np.float32), np.asarray(xy, np.float32)))
    env.close()
    return out


def phi_from_checkpoint(tensors: dict[str, torch.Tensor], obs_dim: int, cfg: RunConfig) -> torch.nn.Module:
    """The learner's φ network (obs_dim → hidden → 2) of a checkpoint's tensors."""
    sd = {k: v for k, v in tensors_under(tensors, PREFIX["phi"]).items() if k.rsplit(".", 1)[-1] in ("weight", "bias")}
    hidden = [sd[f"{i}.weight"].shape[0] for i in range(0, 2 * len(cfg.phi.hidden), 2)]
    net = mlp([obs_dim, *hidden, 2])
    net.load_state_dict(sd)
    return net


Decision = tuple[int, int, list[float], list[float]]
"""(episode, t, xy, a_h) of one high-level decision of an evaluation."""


def evaluate_checkpoint(ckpt: Path, episodes: int, trace: int = 0, sample: tuple[str, ...] = (),
                        swapped: dict[str, torch.Tensor] | None = None
                        ) -> tuple[RunConfig, Learner, EvalResult, list[Decision]]:
    """``episodes`` reported-evaluation episodes of ``ckpt``'s policies, as the run's evaluator runs them (same
    start, goal and seeds, deterministic π_h and π_l unless ``sample`` names a level). ``trace`` > 0 also
    returns the decisions of the first ``trace`` episodes; ``swapped`` tensors replace the checkpoint's."""
    tx = InMemoryTransport()
    cfg, learner, _state = learner_from_checkpoint(ckpt, swapped=swapped, tx=tx)
    torch.set_num_threads(cfg.torch_threads)
    blob = learner.pack_bundle("actor")
    if blob is None:
        raise SystemExit(f"{ckpt}: the learner has no actor bundle to evaluate (phase {learner.phase})")
    tx.publish("weights/actor", blob)
    evaluator = Actor(cfg, tx, "evaluator-0", 99)
    decisions: list[Decision] = []

    def record(j: int, t: int, xy: object, a_h: object) -> None:
        if j < trace:
            decisions.append((j, t, [round(float(v), 2) for v in xy], [round(float(v), 2) for v in a_h]))

    on_decision: Callable[[int, int, Any, Any], None] | None = record if trace else None
    try:
        result = evaluator.evaluate(episodes, learner.env_steps, on_decision=on_decision, sample=sample)
    finally:
        evaluator.close()
    return cfg, learner, result, decisions
