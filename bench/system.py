"""System benchmark (issue 4, docs/algorithm.md §6): distributed vs serial throughput, planner latency, actor overhead.

1. ``lesc train`` with 1 and 2 actors, and 2 actors with the split learner (issue 9), next to
   ``--serial``: env steps/s and learner updates/s in the train phase, same env, preset and UTD, and
   each component's achieved update ratio over its configured one.
2. Planner select latency p50 / p99 at n_cov 20 / 40 / 60: in-process compute, and end to end
   from a client through a router to a planner session.
3. Actor overhead: per-step time of the actor loop with Zenoh publishing + MCAP recording vs the
   in-memory transport without recording (p = 0, no planner).

    python bench/system.py --steps 20000
    python bench/system.py --env lesc/AntMaze-v0 --steps 30000 --modes serial actors=2 actors=2,split \\
        --skip-latency --out system_ant.json
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from rich.console import Console
from rich.table import Table

from lesc_core.config import RunConfig, resolve_config
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.wire import messages as wire
from lesc_core.wire.transport import InMemoryTransport
from services.run.cluster import free_port, run_cluster
from services.run.provenance import machine_info
from services.run.runio import achieved_ratios, read_metrics
from services.run.serial import run_serial

ROOT = Path(__file__).resolve().parents[1]

SCHEDULE = ["pretrain.episodes=4", "phi.round0_steps=1000", "value.pretrain_steps=500", "phi.round_interval=20",
            "phi.steps_per_round=2000", "value.catchup_steps=200", "explore.hl_warmup_episodes=5",
            "plan.min_pool_episodes=4", "eval.every=1000000", "eval.episodes=1", "utd.rate_slack=2000"]


def train_rates(run_dir: Path) -> dict[str, float]:
    """Train-phase env steps/s and learner updates/s from ``metrics.jsonl``."""
    rows = read_metrics(run_dir / "metrics.jsonl")
    start = next(r for r in rows if r.get("event") == "fit_done")
    end = [r for r in rows if "env_steps" in r and "updates" in r][-1]  # not a liveliness event
    dt = max(end["time"] - start["time"], 1e-9)
    return {"env_steps_per_s": (end["env_steps"] - start["env_steps"]) / dt,
            "updates_per_s": (end["updates"] - start["updates"]) / dt, "train_s": dt}


def bench_throughput(cfg: RunConfig, tmp: Path, console: Console, modes: list[str]) -> list[dict[str, object]]:
    """``serial``, ``actors=N`` or ``actors=N,split`` (the low SAC in its own process)."""
    rows = []
    for mode in modes:
        rd = tmp / mode.replace("=", "").replace(",", "-")
        t0 = time.monotonic()
        if mode == "serial":
            run_serial(cfg, rd, progress=False, checkpoint_every_s=-1)
        else:
            n, *flags = mode.split("=")[1].split(",")
            mcfg = cfg.model_copy(update={"system": cfg.system.model_copy(update={"learner_split": "split" in flags})})
            run_cluster(mcfg, rd, n_actors=int(n), progress=False, timeout_s=3600, stall_timeout_s=120)
        rates = train_rates(rd)
        ratios = {f"ratio_{k}": v for k, v in achieved_ratios(rd, cfg).items()}
        rows.append({"mode": mode, **rates, **ratios, "wall_s": time.monotonic() - t0})
        console.print(rows[-1])
    serial = next((r for r in rows if r["mode"] == "serial"), None)
    for r in rows:
        if serial is not None:
            r["vs_serial"] = float(r["env_steps_per_s"]) / float(serial["env_steps_per_s"])  # type: ignore[arg-type]
    return rows


def bench_planner_latency(cfg: RunConfig, n_cov: list[int], queries: int) -> list[dict[str, object]]:
    """In-process decide() and end-to-end select through a router, on a pool of random episodes."""
    from services.transport.zenoh_transport import ZenohTransport

    rows = []
    tx = InMemoryTransport()
    pool_cfg = cfg.model_copy(update={"pretrain": cfg.pretrain.model_copy(update={"episodes": 20})})
    learner = Learner(pool_cfg, tx)
    actor = Actor(pool_cfg, tx, "bench-0", 0)
    while learner.phase == "collect":  # 20 random-start episodes, then φ / V / RND fit
        actor.run_episode()
        learner.pump()
    port = free_port()
    router = subprocess.Popen([sys.executable, "-m", "services.transport.router", "--listen", f"tcp/127.0.0.1:{port}"],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    try:
        from lesc_core.roles.planner import Planner

        server = ZenohTransport(cfg.run, f"tcp/127.0.0.1:{port}")
        client = ZenohTransport(cfg.run, f"tcp/127.0.0.1:{port}")
        for k in n_cov:
            c = cfg.model_copy(update={"task": cfg.task.model_copy(update={"n_cov": k})})
            planner = Planner(c, server)
            planner.load_weights(learner.latest("planner") or b"")
            for eid in learner.core.pool_ids:
                planner.add_pool_episode(learner.pool_blob(eid.encode()) or b"")
            planner.refresh_on_query = False
            planner.rebuild_caches()
            key = f"planner/select/n{k}"
            server.serve(key, planner.handle)
            time.sleep(0.3)
            obs = learner.replay.obs[0, 0]
            req = wire.SelectRequest(request_id="b", actor="bench", episode="e", t=0, obs=obs.tolist(),
                                     xy=[0.0, 0.0], goal=list(actor.spec.goal), phi_version=0)
            payload = wire.encode_json(req)
            local, remote = [], []
            for _ in range(queries):
                t0 = time.perf_counter()
                planner.decide(obs, np.asarray(actor.spec.goal, np.float32))
                local.append((time.perf_counter() - t0) * 1e3)
            for _ in range(queries):
                t0 = time.perf_counter()
                reply = client.query(key, payload, timeout=2.0)
                remote.append((time.perf_counter() - t0) * 1e3)
                assert reply is not None
            rows.append({"n_cov": k, "pool_states": planner.pool_size,
                         "compute_p50_ms": float(np.percentile(local, 50)),
                         "compute_p99_ms": float(np.percentile(local, 99)),
                         "e2e_p50_ms": float(np.percentile(remote, 50)), "e2e_p99_ms": float(np.percentile(remote, 99)),
                         "e2e_max_ms": float(np.max(remote))})
        client.close()
        server.close()
    finally:
        router.terminate()
        router.wait(10)
    return rows


class _Timed:
    """Delegates to ``inner`` and accumulates the seconds spent in the named methods."""

    def __init__(self, inner: object, methods: tuple[str, ...]) -> None:
        self._inner, self.seconds = inner, 0.0
        for name in methods:
            setattr(self, name, self._wrap(getattr(inner, name)))

    def _wrap(self, fn):  # noqa: ANN001, ANN202
        def timed(*a, **k):  # noqa: ANN002, ANN003, ANN202
            t0 = time.perf_counter()
            try:
                return fn(*a, **k)
            finally:
                self.seconds += time.perf_counter() - t0
        return timed

    def __getattr__(self, name: str):  # noqa: ANN204
        return getattr(self._inner, name)


def bench_actor_overhead(cfg: RunConfig, episodes: int, tmp: Path) -> dict[str, float]:
    """Share of an actor's loop time spent in Zenoh publishing and MCAP recording (p = 0, learner
    in its own process). Both costs are timed inside the same run, so CPU contention from the
    learner affects numerator and denominator alike."""
    from services.recording.observer import McapObserver
    from services.transport.zenoh_transport import ZenohTransport

    c = cfg.model_copy(update={"explore": cfg.explore.model_copy(update={"p_mode": "off"}),
                               "pretrain": cfg.pretrain.model_copy(update={"episodes": 0}),
                               "utd": cfg.utd.model_copy(update={"rate_limit": False})})
    port = free_port()
    endpoint = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen([sys.executable, "-m", "services.transport.router", "--listen", endpoint],
                              stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    time.sleep(1.0)
    rd = tmp / "overhead"
    rd.mkdir(parents=True, exist_ok=True)
    (rd / "config.yaml").write_text(json.dumps(c.model_dump(mode="json")))
    lrn = subprocess.Popen([sys.executable, "-m", "services.cli", "learner", "--connect", endpoint, "--run-dir",
                            str(rd), "--config", str(rd / "config.yaml")], stdout=subprocess.DEVNULL,
                           stderr=subprocess.DEVNULL)
    try:
        ztx = _Timed(ZenohTransport(c.run, endpoint), ("publish",))
        obs = _Timed(McapObserver(rd, c, "actor", "0", "bench"), ("on_step", "on_decision", "on_episode"))
        actor = Actor(c, ztx, "actor-0", 0, observer=obs, rate_limit=False)
        deadline = time.monotonic() + 60
        while actor.weights_version < 0 and time.monotonic() < deadline:
            actor.refresh()
            time.sleep(0.2)
        ztx.seconds = obs.seconds = 0.0
        t0 = time.perf_counter()
        steps = 0
        for _ in range(episodes):
            if actor.run_episode() is not None:
                steps += actor.T
        total = time.perf_counter() - t0
        obs.close()
        ztx.close()
    finally:
        lrn.terminate()
        lrn.wait(15)
        router.terminate()
        router.wait(10)
    return {"actor_s_per_step": total / max(steps, 1), "publish_share": ztx.seconds / total,
            "recording_share": obs.seconds / total, "overhead_fraction": (ztx.seconds + obs.seconds) / total,
            "steps": steps}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--env", default="lesc/PointMaze-v0")
    ap.add_argument("--steps", type=int, default=20_000)
    ap.add_argument("--queries", type=int, default=200)
    ap.add_argument("--episodes", type=int, default=6)
    ap.add_argument("--skip-throughput", action="store_true")
    ap.add_argument("--skip-latency", action="store_true", help="only the throughput part")
    ap.add_argument("--modes", nargs="+", default=["serial", "actors=1", "actors=2", "actors=2,split"])
    ap.add_argument("--out", default="system.json", help="bench/results/speed/<name>")
    args = ap.parse_args()
    console = Console()
    cfg = resolve_config({}, SCHEDULE, env=args.env, preset="lesc", max_env_steps=args.steps, seed=0, run="bench")
    out: dict[str, object] = {"machine": machine_info(), "env": args.env, "preset": "lesc", "utd_low": cfg.utd.low}
    with tempfile.TemporaryDirectory() as td:
        tmp = Path(td)
        if not args.skip_latency:
            out["actor_overhead"] = bench_actor_overhead(cfg, args.episodes, tmp)
            console.print(out["actor_overhead"])
            out["planner_latency"] = bench_planner_latency(cfg, [20, 40, 60], args.queries)
        if not args.skip_throughput:
            out["throughput"] = bench_throughput(cfg, tmp, console, args.modes)
    for name in ("planner_latency", "throughput"):
        rows = out.get(name) or []
        if rows:
            t = Table(title=name)
            for col in rows[0]:
                t.add_column(col)
            for r in rows:
                t.add_row(*[f"{v:.3g}" if isinstance(v, float) else str(v) for v in r.values()])
            console.print(t)
    dest = ROOT / "bench" / "results" / "speed" / args.out
    dest.write_text(json.dumps(out, indent=2))
    console.print(f"wrote {dest}")


if __name__ == "__main__":
    main()
