"""Fault scenarios of issue 10, as figures (the bounded versions are tests):

    python bench/faults.py quickstart --repeats 20      # the two-actor quick start, each run to its budget
    python bench/faults.py checkpoint-kills --kills 50  # kill -9 while checkpoints are written back to back
    python bench/faults.py learner-kills --kills 3      # kill -9 of a training learner with live actors

* ``quickstart``: ``lesc train`` with ``configs/quickstart.yaml`` and two actors, ``--max-env-steps``
  (default 6,000) per run, ``--stall-timeout 120``; counts runs that reach the budget, that stall (exit
  3) and that fail otherwise, with each run's wall time. Before issue 13's fix 1 start in 2 stalled.
* ``checkpoint-kills``: a process writes checkpoints (a 3 MB buffer each) in a loop and is SIGKILLed
  at a random moment, ``--kills`` times; after each kill the newest valid checkpoint must load and be at
  least as new as the last one the writer reported complete.
* ``learner-kills``: one ``lesc train`` (quick-start config, two actors, ``--save-buffer``, a checkpoint
  every 5 s) whose learner is SIGKILLed ``--kills`` times in phase train, 20–40 s apart (at most 3: more
  within 10 minutes is what ``lesc train`` takes for a crash loop, and it gives up); per kill, the
  seconds until ``lesc train`` has restarted it and it has resumed from its checkpoint with its buffer,
  and until it logs training episodes again; the run must then reach its budget.

Writes bench/results/faults/faults_<scenario>.json.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from services.run.checkpoints import find_checkpoint, load_checkpoint, verify_checkpoint
from services.run.cluster import free_port
from services.run.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]

WRITER = """
import sys, numpy as np, torch
from services.run.checkpoints import find_checkpoint, load_checkpoint, save_checkpoint
run_dir, big = sys.argv[1], np.random.default_rng(0).random(400_000)
try:
    start = load_checkpoint(find_checkpoint(run_dir))[1]["env_steps"] + 1
except FileNotFoundError:
    start = 1
for i in range(start, start + 10_000):
    save_checkpoint(run_dir, {"w": torch.full((256, 256), float(i))}, {"env_steps": i},
                    extra={"buffer.npz": lambda p: np.savez(p, x=big + i)})
    print(i, flush=True)
"""


def quickstart(repeats: int, steps: int) -> dict[str, object]:
    runs = []
    for k in range(repeats):
        with tempfile.TemporaryDirectory() as td:
            argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--preset", "lesc",
                    "--actors", "2", "--max-env-steps", str(steps), "--seed", str(k), "--run-dir", f"{td}/qs",
                    "--config", str(ROOT / "configs" / "quickstart.yaml"), "--router",
                    f"tcp/127.0.0.1:{free_port()}", "--no-progress", "--stall-timeout", "120"]
            t0 = time.monotonic()
            proc = subprocess.run(argv, cwd=ROOT, capture_output=True, text=True, timeout=1800)
            wall = time.monotonic() - t0
            outcome = {0: "budget", 3: "stalled"}.get(proc.returncode, f"exit {proc.returncode}")
            runs.append({"seed": k, "outcome": outcome, "wall_s": wall})
            print(f"run {k}: {outcome} in {wall:.0f} s", flush=True)
    return {"repeats": repeats, "steps": steps, "runs": runs,
            "reached_budget": sum(r["outcome"] == "budget" for r in runs),
            "stalled": sum(r["outcome"] == "stalled" for r in runs)}


def checkpoint_kills(kills: int, seed: int) -> dict[str, object]:
    rng = np.random.default_rng(seed)
    results = []
    with tempfile.TemporaryDirectory() as td:
        for k in range(kills):
            proc = subprocess.Popen([sys.executable, "-c", WRITER, td], cwd=ROOT, stdout=subprocess.PIPE, text=True)
            time.sleep(float(rng.uniform(1.5, 3.5)))
            os.kill(proc.pid, signal.SIGKILL)
            out, _ = proc.communicate(timeout=10)
            done = [int(x) for x in out.split()]
            if not done:
                results.append({"kill": k, "completed": 0, "resumed_at": None, "ok": True})
                continue
            ckpt = find_checkpoint(Path(td))
            state = load_checkpoint(ckpt)[1]
            ok = verify_checkpoint(ckpt) is None and state["env_steps"] >= done[-1]
            results.append({"kill": k, "completed": done[-1], "resumed_at": state["env_steps"], "ok": ok})
            print(f"kill {k}: last complete {done[-1]}, newest valid {state['env_steps']}, ok={ok}", flush=True)
    return {"kills": kills, "ok": sum(r["ok"] for r in results), "results": results}


def learner_kills(kills: int, seed: int, steps: int) -> dict[str, object]:
    from services.run.runio import read_metrics

    rng = np.random.default_rng(seed)
    results: list[dict[str, object]] = []
    with tempfile.TemporaryDirectory() as td:
        run_dir = Path(td) / "lk"
        argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--preset", "lesc",
                "--actors", "2", "--max-env-steps", str(steps), "--seed", str(seed), "--run-dir", str(run_dir),
                "--config", str(ROOT / "configs" / "quickstart.yaml"), "--router", f"tcp/127.0.0.1:{free_port()}",
                "--no-progress", "--save-buffer", "--stall-timeout", "120", "--set", "system.checkpoint_every_s=5"]
        proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
        log = run_dir / "logs" / "learner-0.log"
        train_eps = lambda since: [r for r in read_metrics(run_dir / "metrics.jsonl")  # noqa: E731
                                   if r.get("kind") == "train" and r["time"] > since]
        try:
            t_end = time.monotonic() + 900
            while time.monotonic() < t_end and not ((run_dir / "metrics.jsonl").exists() and train_eps(0)):
                time.sleep(1)
            for k in range(kills):
                time.sleep(float(rng.uniform(20, 40)))
                resumes = log.read_text().count("resumed from")
                pid = json.loads((run_dir / "cluster.json").read_text())["pids"]["learner"]
                t_kill = time.time()
                os.kill(pid, signal.SIGKILL)
                res: dict[str, object] = {"kill": k, "resumed_s": None, "training_again_s": None}
                while time.time() - t_kill < 120:
                    text = log.read_text()
                    if res["resumed_s"] is None and text.count("resumed from") > resumes:
                        res["resumed_s"] = round(time.time() - t_kill, 2)
                        res["with_buffer"] = text.rsplit("resumed from", 1)[1].split("\n", 1)[0].endswith(
                            "(with its buffer)")
                    again = train_eps(t_kill)
                    if res["resumed_s"] is not None and again:
                        res["training_again_s"] = round(again[0]["time"] - t_kill, 2)
                        break
                    time.sleep(0.2)
                results.append(res)
                print(f"kill {k}: {res}", flush=True)
            out_s, _ = proc.communicate(timeout=1800)
        finally:
            if proc.poll() is None:
                proc.kill()
        summary = json.loads(out_s[out_s.index("{"):]) if "{" in out_s else {}
    back = [float(r["training_again_s"]) for r in results if r["training_again_s"] is not None]
    return {"kills": kills, "steps": steps, "exit_code": proc.returncode, "reason": summary.get("reason"),
            "restarts": summary.get("restarts", {}), "env_steps": summary.get("learner", {}).get("env_steps"),
            "all_with_buffer": all(r.get("with_buffer") for r in results),
            "training_again_s_max": max(back) if back else None,
            "training_again_s_median": float(np.median(back)) if back else None, "results": results}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("scenario", choices=["quickstart", "checkpoint-kills", "learner-kills"])
    ap.add_argument("--repeats", type=int, default=20)
    ap.add_argument("--steps", type=int, default=6000, help="quickstart: per run; learner-kills: 60,000 unless set")
    ap.add_argument("--kills", type=int, default=None, help="checkpoint-kills: 50, learner-kills: 3")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    if args.scenario == "quickstart":
        out = quickstart(args.repeats, args.steps)
    elif args.scenario == "checkpoint-kills":
        out = checkpoint_kills(args.kills or 50, args.seed)
    else:
        out = learner_kills(args.kills or 3, args.seed, args.steps if args.steps != 6000 else 60000)
    out["machine"] = machine_info()
    dest = ROOT / "bench" / "results" / "faults" / f"faults_{args.scenario.replace('-', '_')}.json"
    dest.write_text(json.dumps(out, indent=2))
    print(json.dumps({k: v for k, v in out.items() if k not in ("runs", "results", "machine")}))
    print(f"wrote {dest}")


if __name__ == "__main__":
    main()
