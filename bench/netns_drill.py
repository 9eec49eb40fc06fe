"""A multi-host drill on one machine (issue 35): the router, the learner + planner + evaluator, and two actors each
in their own network namespace, joined by veth pairs, under real link faults.

    sudo .venv/bin/python bench/netns_drill.py                     # every scenario; JSON to $TMPDIR
    sudo .venv/bin/python bench/netns_drill.py --out bench/results/faults/netns_drill.json

Topology (only addresses the drill creates, 10.77.<k>.0/30, one veth pair per link; nothing is routed out)::

    lescd-a0 (actor 0) ──10.77.1.0/30──┐
    lescd-a1 (actor 1) ──10.77.2.0/30──┤ lescd-r (router, listens on 0.0.0.0 inside its namespace)
    lescd-l (learner, planner, eval) ──10.77.3.0/30──┘

Scenarios, each a fresh distributed Point Maze run of ``--steps`` env steps (the quick start's schedule):

* ``loopback``: every role in this namespace on 127.0.0.1 (what ``lesc train`` does), the baseline;
* ``netns``: the namespaces, clean links;
* ``delay_loss``: each actor's link 20 ms ± 5 ms each way and 1 % packet loss each way. The kernel here has no
  ``sch_netem``, so loss is ``iptables -m statistic --mode random --probability 0.01 -j DROP`` on both ends, and
  delay a userspace relay in the actor's namespace (``DelayRelay``, ``bench/delay_relay.py``: every chunk
  forwarded after its own 20 ± 5 ms, in order, as a path with that latency delivers a TCP stream);
* ``cut``: clean links, actor 0's link down for 10 s once the train phase has begun (``ip link set … down``).

Per scenario: train-phase env steps/s (learner-side, from the episodes stored), the learner's transport
counters (sequence gaps, replayed and out-of-line batches, batches lost, episodes dropped: with the actors'
sequence numbers, what was lost or duplicated), whether the budget was reached, and for ``cut`` the seconds
from the link coming back to actor 0's next stored episode. Needs root, ``ip`` and ``iptables``.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from rich.console import Console
from rich.table import Table

from services.run.cluster import free_port, role_argv
from services.run.provenance import machine_info

ROOT = Path(__file__).resolve().parents[1]
NS = {"router": "lescd-r", "learner": "lescd-l", "actor-0": "lescd-a0", "actor-1": "lescd-a1"}
LINKS = {"actor-0": 1, "actor-1": 2, "learner": 3}  # 10.77.<k>.1 router side, .2 the other end
ROUTER_IP = {name: f"10.77.{k}.1" for name, k in LINKS.items()}
TRANSPORT_COUNTERS = ("seq_gaps", "batches_replayed", "batches_out_of_line", "batches_out_of_order", "batches_lost",
                      "batches_orphaned", "episodes_dropped_gap", "episodes_dropped_stale", "episodes_wrong_length",
                      "tx_dropped")
SCHEDULE = ROOT / "configs" / "quickstart.yaml"


def sh(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    return subprocess.run(list(args), capture_output=True, text=True, check=check)


def in_ns(name: str | None, argv: list[str]) -> list[str]:
    return argv if name is None else ["ip", "netns", "exec", name, *argv]


# ------------------------------------------------------------------------------------------- topology
def build_topology() -> None:
    teardown()
    for ns in NS.values():
        sh("ip", "netns", "add", ns)
        sh("ip", "netns", "exec", ns, "ip", "link", "set", "lo", "up")
    for name, k in LINKS.items():
        r, o = f"lescd-r{k}", f"lescd-o{k}"
        sh("ip", "link", "add", r, "type", "veth", "peer", "name", o)
        sh("ip", "link", "set", r, "netns", NS["router"])
        sh("ip", "link", "set", o, "netns", NS[name])
        sh("ip", "netns", "exec", NS["router"], "ip", "addr", "add", f"10.77.{k}.1/30", "dev", r)
        sh("ip", "netns", "exec", NS[name], "ip", "addr", "add", f"10.77.{k}.2/30", "dev", o)
        sh("ip", "netns", "exec", NS["router"], "ip", "link", "set", r, "up")
        sh("ip", "netns", "exec", NS[name], "ip", "link", "set", o, "up")


def teardown() -> None:
    for ns in NS.values():
        sh("ip", "netns", "del", ns, check=False)  # deleting a namespace deletes its veth ends


def set_loss(name: str, probability: float) -> None:
    """Drop ``probability`` of the packets each way on ``name``'s link (both ends, so both directions)."""
    k = LINKS[name]
    for ns, dev in ((NS[name], f"lescd-o{k}"), (NS["router"], f"lescd-r{k}")):
        sh("ip", "netns", "exec", ns, "iptables", "-A", "OUTPUT", "-o", dev, "-m", "statistic", "--mode", "random",
           "--probability", str(probability), "-j", "DROP")


def cut(name: str, down: bool) -> None:
    k = LINKS[name]
    sh("ip", "netns", "exec", NS[name], "ip", "link", "set", f"lescd-o{k}", "down" if down else "up")


class DelayRelay:
    """A TCP relay in an actor's namespace: 127.0.0.1:``port`` → ``target``, each chunk delivered ``delay_s`` ±
    ``jitter_s`` after it arrived, in order, in both directions (a path with that one-way latency)."""

    def __init__(self, ns: str, port: int, target: tuple[str, int], delay_s: float, jitter_s: float) -> None:
        argv = [sys.executable, "-m", "bench.delay_relay", str(port), target[0], str(target[1]), str(delay_s),
                str(jitter_s)]
        self.proc = subprocess.Popen(in_ns(ns, argv), cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)

    def close(self) -> None:
        self.proc.terminate()
        self.proc.wait(timeout=10)


# ------------------------------------------------------------------------------------------- one scenario
def episodes(run_dir: Path) -> list[dict[str, Any]]:
    path = run_dir / "metrics.jsonl"
    out = []
    for line in path.read_text().splitlines() if path.exists() else []:
        try:
            r = json.loads(line)
        except json.JSONDecodeError:
            continue
        if r.get("role") == "actor" and "kind" in r:
            out.append(r)
    return out


def final_counters(run_dir: Path) -> dict[str, int]:
    log = (run_dir / "logs" / "learner-0.log").read_text() if (run_dir / "logs" / "learner-0.log").exists() else ""
    found = re.findall(r"final checkpoint at \d+ env steps; counters (\{.*\})", log)
    if not found:
        return {}
    import ast

    counters = ast.literal_eval(found[-1])
    return {k: int(counters.get(k, 0)) for k in TRANSPORT_COUNTERS}


def scenario(name: str, steps: int, work: Path, console: Console, timeout_s: float) -> dict[str, Any]:
    run_dir = work / name
    run_dir.mkdir(parents=True)
    cfg = yaml.safe_load(SCHEDULE.read_text())
    cfg.update({"env": "lesc/PointMaze-v0", "preset": "lesc", "max_env_steps": steps, "seed": 0, "run": name})
    cfg.setdefault("eval", {})["every"] = 10 * steps  # no evaluation mid-run: the drill times the actors
    (run_dir / "config.yaml").write_text(yaml.safe_dump(cfg))
    port = free_port()
    netns = name != "loopback"
    listen = f"tcp/0.0.0.0:{port}" if netns else f"tcp/127.0.0.1:{port}"
    relays: list[DelayRelay] = []
    procs: dict[str, subprocess.Popen[bytes]] = {}

    def start(role_name: str, role: str, ns: str | None, endpoint: str, extra: list[str] | None = None) -> None:
        log = (run_dir / "logs").joinpath(f"{role_name}.out")
        log.parent.mkdir(exist_ok=True)
        with log.open("ab") as out:
            procs[role_name] = subprocess.Popen(in_ns(ns, role_argv(role, endpoint, run_dir, extra)), cwd=ROOT,
                                                stdout=out, stderr=subprocess.STDOUT,
                                                env={**os.environ, "LESC_LOG_STDERR": "0"})

    res: dict[str, Any] = {"scenario": name, "steps": steps}
    try:
        start("router", "router", NS["router"] if netns else None, listen)
        time.sleep(2.0)
        learner_ep = f"tcp/{ROUTER_IP['learner']}:{port}" if netns else f"tcp/127.0.0.1:{port}"
        for role_name, role, extra in (("learner", "learner", ["--save-buffer"]), ("planner", "planner", []),
                                       ("evaluator", "actor", ["--actor-id", "0", "--eval"])):
            start(role_name, role, NS["learner"] if netns else None, learner_ep, extra)
        for k in (0, 1):
            actor = f"actor-{k}"
            endpoint = f"tcp/{ROUTER_IP[actor]}:{port}" if netns else f"tcp/127.0.0.1:{port}"
            if name == "delay_loss":
                set_loss(actor, 0.01)
                relay_port = 17000 + k
                relays.append(DelayRelay(NS[actor], relay_port, (ROUTER_IP[actor], port), 0.020, 0.005))
                endpoint = f"tcp/127.0.0.1:{relay_port}"
            start(actor, "actor", NS[actor] if netns else None, endpoint, ["--actor-id", str(k)])
        t0 = time.monotonic()
        cut_at = cut_up = None
        while procs["learner"].poll() is None:
            if time.monotonic() - t0 > timeout_s:
                res["error"] = f"timed out after {timeout_s:.0f} s"
                break
            eps = episodes(run_dir)
            if name == "cut" and cut_at is None and any(e["kind"] == "train" for e in eps):
                time.sleep(5.0)
                cut("actor-0", True)
                cut_at = time.time()
                console.print(f"{name}: actor-0's link down")
            if cut_at is not None and cut_up is None and time.time() - cut_at >= 10.0:
                cut("actor-0", False)
                cut_up = time.time()
                console.print(f"{name}: actor-0's link up again")
            time.sleep(0.5)
        res["learner_exit"] = procs["learner"].wait(timeout=60) if "error" not in res else None
        eps = episodes(run_dir)
        train = [e for e in eps if e["kind"] == "train"]
        log = run_dir / "logs" / "learner-0.log"
        final = re.findall(r"final checkpoint at (\d+) env steps", log.read_text() if log.exists() else "")
        res["env_steps"] = int(final[-1]) if final else (eps[-1]["env_steps"] if eps else 0)
        res["budget_reached"] = res["env_steps"] >= steps
        if len(train) >= 2:
            res["train_env_steps_per_s"] = round((train[-1]["env_steps"] - train[0]["env_steps"])
                                                 / max(train[-1]["time"] - train[0]["time"], 1e-9), 1)
        res["episodes_by_actor"] = {a: sum(e["id"] == a for e in eps) for a in sorted({e["id"] for e in eps})}
        res["counters"] = final_counters(run_dir)
        if cut_up is not None:
            back = [e for e in eps if e["id"] == "actor-0" and e["time"] > cut_up]
            res["cut_s"] = round(cut_up - cut_at, 1) if cut_at else None
            res["recovered_s"] = round(back[0]["time"] - cut_up, 1) if back else None
            during = [e for e in eps if e["id"] == "actor-0" and cut_at < e["time"] <= cut_up]
            res["actor0_episodes_stored_during_cut"] = len(during)
    finally:
        for p in procs.values():
            if p.poll() is None:
                p.terminate()
        for p in procs.values():
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                p.kill()
        for r in relays:
            r.close()
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=12000, help="env-step budget of each scenario")
    ap.add_argument("--scenarios", nargs="+", default=["loopback", "netns", "delay_loss", "cut"])
    ap.add_argument("--timeout", type=float, default=900, help="seconds per scenario")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "lesc-netns-drill.json")
    args = ap.parse_args(argv)
    console = Console()
    if os.geteuid() != 0 or not shutil.which("ip") or not shutil.which("iptables"):
        console.print("[red]the drill needs root, ip (iproute2) and iptables[/red]")
        return 2
    out: dict[str, Any] = {"machine": machine_info(), "steps": args.steps, "scenarios": {}}
    work = Path(tempfile.mkdtemp(prefix="lesc-drill-"))
    try:
        build_topology()
        for name in args.scenarios:
            console.print(f"[bold]{name}[/bold] …")
            res = scenario(name, args.steps, work, console, args.timeout)
            out["scenarios"][name] = res
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(out, indent=2) + "\n")
            console.print(res)
    finally:
        teardown()
        shutil.rmtree(work, ignore_errors=True)
    base = out["scenarios"].get("loopback", {}).get("train_env_steps_per_s")
    t = Table(title=f"netns drill, {args.steps:,} env steps per scenario")
    for col in ("scenario", "env steps/s", "vs loopback", "budget", "lost / duplicated (counters)", "recovered s"):
        t.add_column(col)
    for name, r in out["scenarios"].items():
        sps = r.get("train_env_steps_per_s")
        bad = {k: v for k, v in r.get("counters", {}).items() if v}
        t.add_row(name, str(sps), f"{sps / base:.2f}" if sps and base else "-", str(r.get("budget_reached")),
                  json.dumps(bad) if bad else "none", str(r.get("recovered_s", "-")))
    console.print(t)
    console.print(f"figures: {args.out}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
