"""The docker-compose cluster run for real (issue 12): up, train, scale, survive a learner crash and a
``docker kill``, down; every figure measured.

    deploy/build-image.sh                         # once: the image lesc:latest
    python bench/compose_smoke.py                 # figures to $TMPDIR/lesc-compose-smoke.json
    python bench/compose_smoke.py --out bench/results/faults/compose_smoke.json   # the committed record

Runs a shipped compose file unedited (issue 35): ``--network host`` (the default), ``docker-compose.host.yml``,
every service on the host's network and the router on ``tcp/127.0.0.1:PORT``, which runs on any engine and is the
one for an engine started as ``dockerd --bridge=none --iptables=false``; ``--network bridge``,
``docker-compose.yml``, for an engine with its bridge network (the router published on the host's loopback).
Only its documented variables change: ``LESC_PORT`` (a free port), ``LESC_SECRETS`` (a fresh ``lesc auth init
--mount /secrets``), ``LESC_CONFIGS`` (deploy/configs/pointmaze.yaml with a short schedule) and, for ``--tls``,
``LESC_SCHEME``. The run directory is the project's named volume, read back here through its mount point with the
real ``mcap`` reader, and removed with the project at the end (also on SIGTERM); the volumes left are counted.
The JSON is rewritten after every stage, so a failure still reports what it measured.

Steps, each timed: ``up -d`` (2 actors + evaluator) → learner in phase ``train`` → ``docker-compose logs
learner`` shows its progress lines → ``--scale actor=3``, until
the learner logs episodes from a third actor → a checkpoint → learner crash (SIGKILL of its process from
the host: the restart policy brings it back, ``--resume latest``) → ``docker kill`` of the learner (a
manual stop, which Docker never restarts: ``up -d learner`` brings it back) → the step budget and a final
checkpoint there → ``down``
→ every MCAP file finished. Prints a table, writes JSON. Exit 1 on the first step that fails.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import yaml
from rich.console import Console
from rich.table import Table

from services.run.cluster import free_port

ROOT = Path(__file__).resolve().parents[1]

RUN = "pointmaze"
SMOKE_SCHEDULE = {  # configs/quickstart.yaml's phases, so that every phase shows within minutes
    "pretrain": {"episodes": 6}, "phi": {"round0_steps": 2000, "steps_per_round": 1000, "round_interval": 10},
    "value": {"pretrain_steps": 1000, "catchup_steps": 200}, "explore": {"hl_warmup_episodes": 10},
    "plan": {"min_pool_episodes": 4}, "eval": {"every": 5000, "episodes": 3}, "utd": {"profile": "default"},
}


class SmokeError(RuntimeError):
    pass


def compose_command() -> list[str]:
    """``docker compose`` (v2 plugin) or ``docker-compose`` (v1, Debian's package)."""
    for cmd in (["docker", "compose"], ["docker-compose"]):
        if shutil.which(cmd[0]) and subprocess.run([*cmd, "version"], capture_output=True).returncode == 0:
            return cmd
    raise SmokeError("neither `docker compose` nor `docker-compose` is installed")


def engine_answers() -> bool:
    return shutil.which("docker") is not None and subprocess.run(
        ["docker", "info"], capture_output=True, timeout=20).returncode == 0


def engine_record() -> dict[str, Any]:
    """The engine the smoke ran on: its version and whether it has a bridge network (dockerd --bridge=none has not)."""
    version = subprocess.run(["docker", "version", "-f", "{{.Server.Version}}"], capture_output=True, text=True)
    networks = subprocess.run(["docker", "network", "ls", "-f", "driver=bridge", "-q"], capture_output=True, text=True)
    return {"version": version.stdout.strip(), "bridge_network": bool(networks.stdout.split())}


def docker_volumes() -> list[str]:
    return subprocess.run(["docker", "volume", "ls", "-q"], capture_output=True, text=True).stdout.split()


def image_exists(image: str) -> bool:
    return subprocess.run(["docker", "image", "inspect", image], capture_output=True).returncode == 0


FILES = {"host": ROOT / "docker-compose.host.yml", "bridge": ROOT / "docker-compose.yml"}


class Cluster:
    """One compose project of a shipped file (``FILES``: the host-network one or the bridge one) on loopback;
    ``run_dir`` is the learner's run directory, inside the project's ``runs`` volume (known once it is up)."""

    def __init__(self, work: Path, port: int, image: str, steps: int, tls: bool = False,
                 network: str = "host") -> None:
        self.work, self.port, self.project, self.file = work, port, f"lescsmoke{port}", FILES[network]
        for d in ("secrets", "configs"):
            (work / d).mkdir(parents=True, exist_ok=True)
        subprocess.run([sys.executable, "-m", "services.cli", "auth", "init", str(work / "secrets"), "--mount",
                        "/secrets", *(["--tls"] if tls else [])], check=True, capture_output=True, cwd=ROOT)
        cfg = yaml.safe_load((ROOT / "deploy" / "configs" / "pointmaze.yaml").read_text())
        for k, v in SMOKE_SCHEDULE.items():
            cfg.setdefault(k, {}).update(v)
        cfg["max_env_steps"] = steps
        cfg.setdefault("system", {})["checkpoint_every_s"] = 10
        (work / "configs" / "pointmaze.yaml").write_text(yaml.safe_dump(cfg))
        self.env = {**os.environ, "LESC_IMAGE": image, "LESC_PORT": str(port), "LESC_SECRETS": str(work / "secrets"),
                    "LESC_CONFIGS": str(work / "configs"), "LESC_SCHEME": "tls" if tls else "tcp"}
        self.cmd = [*compose_command(), "-p", self.project, "-f", str(self.file)]
        self._run_dir: Path | None = None

    @property
    def run_dir(self) -> Path:
        """``/runs/<RUN>`` of the containers, on the host: the ``runs`` volume's mount point."""
        if self._run_dir is None:
            out = subprocess.run(["docker", "volume", "inspect", "-f", "{{.Mountpoint}}", f"{self.project}_runs"],
                                 capture_output=True, text=True)
            if out.returncode != 0:
                return self.work / "no-volume-yet"
            self._run_dir = Path(out.stdout.strip()) / RUN
        return self._run_dir

    def compose(self, *args: str, timeout: float = 180) -> str:
        out = subprocess.run([*self.cmd, *args], capture_output=True, text=True, timeout=timeout, cwd=ROOT,
                             env=self.env)
        if out.returncode != 0:
            raise SmokeError(f"compose {' '.join(args)}: {out.stderr.strip()[-800:]}")
        return out.stdout

    def container(self, service: str) -> str:
        ids = self.compose("ps", "-q", service).split()
        if not ids:
            raise SmokeError(f"no container for {service}")
        return ids[0]

    def inspect(self, cid: str, fmt: str) -> str:
        return subprocess.run(["docker", "inspect", "-f", fmt, cid], capture_output=True, text=True).stdout.strip()

    def metrics(self) -> list[dict[str, Any]]:
        path = self.run_dir / "metrics.jsonl"
        if not path.exists():
            return []
        recs = []
        for line in path.read_text().splitlines():
            try:
                recs.append(json.loads(line))
            except json.JSONDecodeError:
                pass  # a line being written
        return recs

    def learner_episodes(self, since: float = 0.0) -> list[dict[str, Any]]:
        return [r for r in self.metrics() if r.get("role") == "actor" and "kind" in r and r["time"] > since]

    def service_logs(self, service: str) -> list[str]:
        """What ``docker-compose logs SERVICE`` shows a user (the roles' stderr), without compose's prefix."""
        return [ln.split("| ", 1)[-1] for ln in self.compose("logs", "--no-color", service).splitlines()]

    def learner_log(self) -> str:
        return "\n".join(p.read_text(errors="replace") for p in sorted((self.run_dir / "logs").glob("learner-*.log")))


def wait(what: str, cond: Any, timeout: float, poll: float = 1.0) -> float:
    t0 = time.monotonic()
    while time.monotonic() - t0 < timeout:
        if cond():
            return time.monotonic() - t0
        time.sleep(poll)
    raise SmokeError(f"timed out after {timeout:.0f} s waiting for {what}")


def steps_per_s(eps: list[dict[str, Any]]) -> float:
    if len(eps) < 2:
        return float("nan")
    return (eps[-1]["env_steps"] - eps[0]["env_steps"]) / max(eps[-1]["time"] - eps[0]["time"], 1e-9)


def crash_and_come_back(c: Cluster, how: str, timeout: float) -> dict[str, Any]:
    """Kill the learner (``crash``: SIGKILL of its process, ``docker-kill``: ``docker kill``), bring it
    back as an operator would, and time until it logs training episodes again from its checkpoint."""
    cid = c.container("learner")
    restarts0 = int(c.inspect(cid, "{{.RestartCount}}"))
    resumes0 = c.learner_log().count("resumed from")
    ckpt = (c.run_dir / "checkpoints" / "latest").read_text().strip()
    t_kill = time.time()
    if how == "crash":
        subprocess.run(["kill", "-9", c.inspect(cid, "{{.State.Pid}}")], check=True)
    else:
        subprocess.run(["docker", "kill", cid], check=True, capture_output=True)
        time.sleep(5)
        if c.inspect(cid, "{{.State.Status}}") != "exited" or int(c.inspect(cid, "{{.RestartCount}}")) != restarts0:
            raise SmokeError("docker kill: expected a manual stop that no restart policy undoes")
        c.compose("up", "-d", "--no-recreate", "learner")
    wait("the learner to resume", lambda: c.learner_log().count("resumed from") > resumes0, timeout)
    t_resumed = time.time()
    wait("training episodes after the restart", lambda: any(
        r.get("kind") == "train" for r in c.learner_episodes(since=t_resumed)), timeout)
    back = [r for r in c.learner_episodes(since=t_resumed) if r.get("kind") == "train"][0]
    line = [ln for ln in c.learner_log().splitlines() if "resumed from" in ln][-1]
    at = int(re.search(r"at (\d+) env steps", line).group(1))
    return {"how": how, "checkpoint": ckpt, "restart_count": int(c.inspect(cid, "{{.RestartCount}}")),
            "resumed_at_env_steps": at, "resumed_s": round(t_resumed - t_kill, 1),
            "training_again_s": round(back["time"] - t_kill, 1), "first_episode_env_steps": back["env_steps"]}


def finished_mcap(run_dir: Path) -> dict[str, int]:
    """Every recording read back with the ``mcap`` reader: finished (summary + footer) or not."""
    from mcap.reader import make_reader

    counts = {"files": 0, "finished": 0, "messages": 0}
    for path in sorted((run_dir / "recordings").rglob("*.mcap")):
        counts["files"] += 1
        with open(path, "rb") as f:
            try:
                summary = make_reader(f).get_summary()
            except Exception:  # noqa: BLE001 - a cut file has no summary section
                summary = None
        if summary is not None and summary.statistics is not None:
            counts["finished"] += 1
            counts["messages"] += summary.statistics.message_count
    return counts


def progress_lines(lines: list[str]) -> dict[str, Any]:
    """The learner's progress as ``docker-compose logs learner`` shows it: lines with a level naming env steps."""
    levels = ("DEBUG", "INFO", "WARNING", "ERROR", "CRITICAL")
    steps = [ln for ln in lines if "env steps" in ln and any(f" {lv} " in f" {ln} " for lv in levels)]
    return {"lines": len(lines), "progress_lines": len(steps), "last_progress_line": steps[-1] if steps else None}


def final_checkpoint(run_dir: Path) -> dict[str, Any]:
    """The checkpoint ``latest`` names after ``down``, and the env steps in its name (``ckpt-<env_steps>``)."""
    pointer = run_dir / "checkpoints" / "latest"
    name = pointer.read_text().strip() if pointer.exists() else ""
    match = re.fullmatch(r"ckpt-(\d+)", name)
    return {"name": name or None, "env_steps": int(match.group(1)) if match else None}


def smoke(steps: int, image: str, timeout: float, keep: bool, console: Console, window: float = 40,
          tls: bool = False, out: Path | None = None, network: str = "host") -> dict[str, Any]:
    """Every stage of the smoke; ``out`` gets the figures so far after each stage (``stage`` names the last one
    begun, ``ok`` is written at the end), so a failure keeps what was measured."""
    if not engine_answers():
        raise SmokeError("no Docker engine answers (docs/deployment.md: start dockerd)")
    if not image_exists(image):
        raise SmokeError(f"no image {image}: build it with deploy/build-image.sh")
    volumes_before = set(docker_volumes())
    work = Path(tempfile.mkdtemp(prefix="lesc-compose-"))
    c = Cluster(work, free_port(), image, steps, tls, network)
    if keep:
        console.print(f"work directory (kept): {work}; project {c.project}")
    res: dict[str, Any] = {"image": image, "image_mb": round(int(subprocess.run(
        ["docker", "image", "inspect", "-f", "{{.Size}}", image], capture_output=True, text=True).stdout) / 1e6),
        "steps": steps, "window_s": window, "wire": "mTLS" if tls else "tcp + passwords", "port": c.port,
        "file": c.file.name, "engine": engine_record(), "ok": False}

    def stage(name: str) -> None:
        res["stage"] = name
        if out is not None:
            out.parent.mkdir(parents=True, exist_ok=True)
            out.write_text(json.dumps(res, indent=2) + "\n")

    t0 = time.time()
    try:
        stage("up")
        c.compose("up", "-d")
        n_up = len(c.compose("ps", "-q").split())
        res["containers_up"] = n_up
        res["train_phase_s"] = round(wait("phase train", lambda: any(
            r.get("kind") == "train" for r in c.learner_episodes()), timeout), 1)
        console.print(f"up: {n_up} containers, training after {res['train_phase_s']} s")
        stage("train")
        train = lambda since: [r for r in c.learner_episodes(since) if r.get("kind") == "train"]  # noqa: E731
        time.sleep(window)
        res["rate_2_actors"] = round(steps_per_s(train(time.time() - window)), 1)
        stage("logs")
        res["logs_learner"] = progress_lines(c.service_logs("learner"))
        if not res["logs_learner"]["progress_lines"]:
            raise SmokeError("`docker-compose logs learner` shows no progress line")
        console.print(f"logs learner: {res['logs_learner']['last_progress_line']}")
        stage("scale")
        c.compose("up", "-d", "--no-recreate", "--scale", "actor=3")
        ids = lambda: {r["id"] for r in c.learner_episodes() if r.get("kind") != "eval"}  # noqa: E731
        res["scale_s"] = round(wait("episodes from a third actor", lambda: len(ids()) >= 3, timeout), 1)
        res["actor_ids"] = sorted(ids())
        console.print(f"scaled: the learner received from {len(ids())} actors after {res['scale_s']} s")
        time.sleep(window)
        res["rate_3_actors"] = round(steps_per_s(train(time.time() - window)), 1)
        console.print(f"env steps/s in phase train: {res['rate_2_actors']} (2 actors), {res['rate_3_actors']} (3)")
        stage("checkpoint")
        wait("a checkpoint", lambda: (c.run_dir / "checkpoints" / "latest").exists(), timeout)
        stage("crash")
        res["crash"] = crash_and_come_back(c, "crash", timeout)
        console.print(f"crash: {res['crash']}")
        stage("docker_kill")
        res["docker_kill"] = crash_and_come_back(c, "docker-kill", timeout)
        console.print(f"docker kill: {res['docker_kill']}")
        stage("budget")
        cid = c.container("learner")
        wait("the step budget", lambda: c.inspect(cid, "{{.State.Status}}") == "exited", timeout * 3, poll=2)
        res["learner_exit_code"] = int(c.inspect(cid, "{{.State.ExitCode}}"))
        eps = c.learner_episodes()
        res["env_steps_final"] = eps[-1]["env_steps"] if eps else 0
        res["wall_s"] = round(time.time() - t0, 1)
        stage("down")
        t_down = time.time()
        c.compose("down", timeout=120)
        res["down_s"] = round(time.time() - t_down, 1)
        res["mcap"] = finished_mcap(c.run_dir)
        res["final_checkpoint"] = final_checkpoint(c.run_dir)
        res["ok"] = (res["learner_exit_code"] == 0 and res["env_steps_final"] >= steps and res["mcap"]["files"] > 0
                     and res["mcap"]["finished"] == res["mcap"]["files"]
                     and (res["final_checkpoint"]["env_steps"] or 0) >= steps)
        stage("done")
    except (SmokeError, subprocess.TimeoutExpired) as exc:
        res["error"] = str(exc)
        stage(res.get("stage", "up"))
        raise
    finally:
        if not keep:  # the project's containers and volumes (-v: the runs volume), dangling images, the work dir
            subprocess.run([*c.cmd, "down", "-v", "-t", "5"], capture_output=True, cwd=ROOT, env=c.env)
            subprocess.run(["docker", "image", "prune", "-f"], capture_output=True)
            shutil.rmtree(work, ignore_errors=True)
            res["volumes_left"] = sorted(set(docker_volumes()) - volumes_before)
            res["ok"] = res["ok"] and not res["volumes_left"]
            stage(res["stage"])
    return res


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--steps", type=int, default=30000, help="the learner's env-step budget")
    ap.add_argument("--window", type=float, default=40, help="seconds over which each env steps/s is measured")
    ap.add_argument("--image", default="lesc:latest")
    ap.add_argument("--timeout", type=float, default=600, help="seconds per stage (a loaded 2-core machine: 600)")
    ap.add_argument("--network", choices=sorted(FILES), default="host",
                    help="host: docker-compose.host.yml (any engine, the one for dockerd --bridge=none); "
                         "bridge: docker-compose.yml (an engine with its default bridge network)")
    ap.add_argument("--tls", action="store_true", help="mTLS certificates (lesc auth init --tls) and tls/ endpoints")
    ap.add_argument("--keep", action="store_true", help="keep the project, its volume and the work directory")
    ap.add_argument("--out", type=Path, default=Path(tempfile.gettempdir()) / "lesc-compose-smoke.json",
                    help="the figures as JSON, rewritten after every stage (default: %(default)s; the committed "
                         "record is bench/results/faults/compose_smoke.json, written only when named)")
    args = ap.parse_args(argv)
    console = Console()

    def on_sigterm(_s: int, _f: Any) -> None:  # a stopped smoke still removes its project and volume
        raise SmokeError("stopped by SIGTERM")

    signal.signal(signal.SIGTERM, on_sigterm)
    try:
        res = smoke(args.steps, args.image, args.timeout, args.keep, console, args.window, args.tls, args.out,
                    args.network)
    except (SmokeError, subprocess.TimeoutExpired) as exc:
        console.print(f"[red]compose smoke failed:[/red] {exc} (figures so far: {args.out})")
        return 1
    table = Table(title="docker-compose cluster on loopback")
    table.add_column("figure")
    table.add_column("value")
    for k, v in res.items():
        table.add_row(k, json.dumps(v) if isinstance(v, dict | list) else str(v))
    console.print(table)
    console.print(f"figures: {args.out}")
    return 0 if res.get("ok") else 1


if __name__ == "__main__":
    raise SystemExit(main())
