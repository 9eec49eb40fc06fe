"""``lesc train``: a local cluster on loopback — router, learner, planner, N actors, evaluator.

Each role is a subprocess running the same ``lesc <role>`` command docker-compose runs. The
launcher writes ``cluster.json``, shows one live status view fed by the roles' ``status/**``
messages, restarts actors, the planner and a learner that die (bounded retries; the learner from its newest valid
checkpoint), stops the run if the learner keeps dying or makes no progress for
``--stall-timeout`` seconds, and shuts everything down at the step budget or on Ctrl-C (SIGTERM, then
SIGKILL after 10 s).
"""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys
import time
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rich.console import Console
from rich.live import Live

from lesc_core.config import RunConfig
from lesc_core.envs import env_spec
from services.run.board import ProgressWatch, StatusBoard, status_table
from services.run.checkpoints import CheckpointError, guard_fresh_start, resume_checkpoint
from services.run.provenance import record_start
from services.run.runio import achieved_ratios, atomic_write_text, held_lock_fds, load_config_file, write_config
from services.transport.zenoh_mtls import uses_tls
from services.transport.zenoh_transport import CONFIG_ENV, ZenohTransport

LOW_DRAIN_S = 120.0  # the longest a stopping low learner spends on its owed updates before it exits

MAX_ACTOR_RESTARTS = 5
MAX_LEARNER_RESTARTS = 3
LEARNER_BOOT_ENV = "LESC_LEARNER_BOOT"  # hands each learner start the boot id the supervisor then accepts
RESTART_WINDOW_S = 600.0  # the budgets above count restarts in this window: a crash loop ends, a rare crash not


def free_port() -> int:
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def wait_for_listener(endpoint: str, timeout: float, poll_s: float = 0.02) -> bool:
    """Wait until something accepts TCP connections at a ``tcp/`` or ``tls/`` ``HOST:PORT`` endpoint;
    False after ``timeout`` seconds. A Zenoh client that finds no router retries only after 1, 2, 4 s
    (its backoff), so a launcher that starts its roles once the router listens saves those seconds,
    and a test's observer that subscribes then sees every message from the roles' first one on."""
    host, _, port = endpoint.split("/", 1)[-1].rpartition(":")
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((host.strip("[]"), int(port)), timeout=0.5):
                return True
        except OSError:
            if time.monotonic() > deadline:
                return False
            time.sleep(poll_s)


@dataclass
class Child:
    name: str
    argv: list[str]
    log: Path
    proc: subprocess.Popen[bytes] | None = None
    restarts: int = 0
    exit_codes: list[int] = field(default_factory=list)
    restart_times: list[float] = field(default_factory=list)
    boot_env: str | None = None  # the variable that hands each start a fresh boot id (the learner's)
    boot: str | None = None  # the boot id of the current start

    def start(self) -> None:
        self.log.parent.mkdir(parents=True, exist_ok=True)
        with self.log.open("ab") as out:
            # LESC_LOG_STDERR=0: logs/<role>-<id>.log has the lines already. LESC_SUPERVISOR_PID: the role dies
            # with this process (processes.die_with_supervisor). pass_fds: the run-dir lock lives in every role.
            env = {**os.environ, "LESC_LOG_STDERR": "0", "LESC_SUPERVISOR_PID": str(os.getpid())}
            if self.boot_env is not None:
                self.boot = env[self.boot_env] = uuid.uuid4().hex[:8]
            self.proc = subprocess.Popen(self.argv, stdout=out, stderr=subprocess.STDOUT, start_new_session=True,
                                         env=env, pass_fds=held_lock_fds())

    def alive(self) -> bool:
        return self.proc is not None and self.proc.poll() is None

    def may_restart(self, limit: int, window_s: float = RESTART_WINDOW_S) -> bool:
        """Within its restart budget: fewer than ``limit`` restarts in the last ``window_s`` seconds (a
        days-long run survives a crash now and then; a process that dies at every start is given up)."""
        now = time.monotonic()
        return sum(now - t < window_s for t in self.restart_times) < limit

    def restart(self) -> None:
        self.restarts += 1
        self.restart_times.append(time.monotonic())
        self.start()


def default_learner_split(cfg: RunConfig, config_file: Path | None, overrides: list[str]) -> bool:
    """``lesc train``'s placement when neither ``--learner-split`` nor ``--no-learner-split`` is given: the
    config's own value where the config file or a ``--set`` names ``system.learner_split``, else the split
    learner for the Ant tasks (measured 1.44× the one-process learner's env steps/s with 2 actors on this
    2-core machine, ``bench/system.py``; issue 9) and one learner process elsewhere. It depends on nothing
    but the configuration, so a resumed run gets the placement it started with."""
    if any(o.split("=", 1)[0].strip() == "system.learner_split" for o in overrides):
        return cfg.system.learner_split
    if config_file is not None:
        data = load_config_file(Path(config_file))  # JSON, YAML or TOML, as the config itself
        if isinstance(data.get("system"), dict) and "learner_split" in data["system"]:
            return cfg.system.learner_split
    return cfg.algo != "flat" and env_spec(cfg.env).robot == "ant"


def run_credentials(run_dir: Path, n_actors: int) -> Path:
    """The run's own credentials: ``lesc auth init`` into ``<run_dir>/auth/`` (the folder 0700, every file 0600),
    one user per role and per actor, written at the first start and kept for every resume (written again if the
    run now has an actor without one). A default cluster authenticates every role with them and applies the ACL
    (services/transport/zenoh_auth.py), so a local user without the run's files can neither read, stop, stall nor
    feed it, and one actor cannot feed another's streams; ``lesc status --run-dir`` finds them."""
    from services.transport.zenoh_auth import actor_users, write_auth_configs

    auth = Path(run_dir) / "auth"
    wanted = ["router", *actor_users(n_actors)]
    if not all((auth / f"{u}.json5").exists() for u in wanted):
        auth.mkdir(parents=True, exist_ok=True)
        auth.chmod(0o700)
        write_auth_configs(auth, actors=n_actors)
    return auth


def write_cluster_file(run_dir: Path, cluster: dict[str, Any]) -> None:
    """``cluster.json`` (router endpoint, run name, pid of each role) written whole: a reader polling it while a
    role restarts sees the old file or the new one, never a truncated one."""
    atomic_write_text(run_dir / "cluster.json", json.dumps(cluster, indent=2))


def role_argv(role: str, endpoint: str, run_dir: Path, extra: list[str] | None = None,
              auth_dir: Path | None = None, user: str | None = None) -> list[str]:
    """The command line of one role (the same one docker-compose runs); with ``auth_dir`` (from
    ``lesc auth init``) the role authenticates as ``user`` (default: the role's own user, ``evaluator`` for an
    actor with ``--eval``)."""
    argv = [sys.executable, "-m", "services.cli", role]
    if user is None:
        user = "evaluator" if role == "actor" and "--eval" in (extra or []) else {"low-learner": "lowlearner"}.get(
            role, role)
    auth = ["--zenoh-config", str(Path(auth_dir) / f"{user}.json5")] if auth_dir else []
    if role == "router":
        return argv + ["--listen", endpoint, *auth]
    return argv + ["--connect", endpoint, "--run-dir", str(run_dir), "--config", str(run_dir / "config.yaml"),
                   *auth, *(extra or [])]


def cluster_children(cfg: RunConfig, run_dir: Path, endpoint: str, n_actors: int, resume: str | None = None,
                     force: bool = False, save_buffer: bool = False,
                     auth_dir: Path | None = None) -> dict[str, Child]:
    """The roles of one cluster, router first: each with its command line and log file, none started yet."""
    logs = run_dir / "logs"

    def argv(role: str, extra: list[str] | None = None, user: str | None = None) -> list[str]:
        return role_argv(role, endpoint, run_dir, extra, auth_dir, user)

    def actor_user(k: int) -> str | None:  # an actor's own user where the run's credentials have one
        own = f"actor-{k}"
        return own if auth_dir is not None and (Path(auth_dir) / f"{own}.json5").exists() else None

    children: dict[str, Child] = {"router": Child("router", argv("router"), logs / "router.out")}
    learner_extra = (["--resume", resume] if resume else []) + (["--force"] if force else []) + (
        ["--save-buffer"] if save_buffer else [])
    children["learner"] = Child("learner", argv("learner", learner_extra), logs / "learner.out",
                                boot_env=LEARNER_BOOT_ENV)
    if cfg.algo != "flat":
        children["planner"] = Child("planner", argv("planner"), logs / "planner.out")
    if cfg.system.learner_split and cfg.algo != "flat":
        low_extra = ["--resume", resume] if resume else []
        children["lowlearner"] = Child("lowlearner", argv("low-learner", low_extra), logs / "lowlearner.out")
    for k in range(n_actors):
        children[f"actor-{k}"] = Child(f"actor-{k}", argv("actor", ["--actor-id", str(k)], actor_user(k)),
                                       logs / f"actor-{k}.out")
    children["evaluator"] = Child("evaluator", argv("actor", ["--actor-id", "0", "--eval"]), logs / "evaluator.out")
    return children


def start_children(children: dict[str, Child], endpoint: str, run_dir: Path, run: str) -> dict[str, Any]:
    """Start the router, wait until it listens, then every other role; writes ``cluster.json`` and returns its
    content (the supervisor updates its pids on each restart)."""
    children["router"].start()
    if not wait_for_listener(endpoint, 30.0):  # the roles would still connect later, by Zenoh's backoff
        print(f"[lesc] the router at {endpoint} does not listen after 30 s; see {children['router'].log}",
              file=sys.stderr)
    for name, child in children.items():
        if name != "router":
            child.start()
    cluster = {"router": endpoint, "run": run, "pids": {n: c.proc.pid for n, c in children.items() if c.proc},
               "monitor_config": _monitor_config(children)}
    write_cluster_file(run_dir, cluster)
    return cluster


def _monitor_config(children: dict[str, Child]) -> str | None:
    """The monitor's Zenoh config of an authenticated cluster (read off the router's command line), else None."""
    argv = children["router"].argv
    if "--zenoh-config" not in argv:
        return None
    return str((Path(argv[argv.index("--zenoh-config") + 1]).parent / "monitor.json5").resolve())


class Supervisor:
    """Watches one started cluster: the live status view, restarts within their budgets, the stop (budget,
    timeout, stall, a learner given up), the drain at the budget and the summary."""

    def __init__(self, cfg: RunConfig, run_dir: Path, children: dict[str, Child], cluster: dict[str, Any],
                 board: StatusBoard, live: Live | None = None) -> None:
        self.cfg, self.run_dir, self.children, self.cluster = cfg, run_dir, children, cluster
        self.board, self.live = board, live
        self.t_start = time.monotonic()

    def tick(self) -> dict[str, Any]:
        """Read the new status messages and redraw the view (``live``); returns the learner's newest status."""
        lrn = self.board.poll()
        if self.live is not None:
            try:
                self.live.update(status_table(self.board.statuses, self.children, self.cfg, self.t_start))
            except Exception:  # noqa: BLE001 - odd values in a status never stop the supervisor
                self.board.statuses = {k: v for k, v in self.board.statuses.items() if k == "learner/0"}
        return lrn

    def supervise(self, timeout_s: float | None, stall_timeout_s: float | None) -> str:
        """Every 0.25 s until the run stops; returns why: ``budget``, ``timeout``, ``stalled: …`` or a learner or
        router given up."""
        watch = ProgressWatch(stall_timeout_s)
        while True:
            lrn = self.tick()
            if lrn.get("phase") == "done" or lrn.get("stop"):
                return "budget"
            reason = self.restart_dead()
            if reason is not None:
                return reason
            if timeout_s is not None and time.monotonic() - self.t_start > timeout_s:
                return "timeout"
            if watch.stalled(lrn):
                return watch.describe(lrn)
            time.sleep(0.25)

    def restart_dead(self) -> str | None:
        """Restart the roles that died, within their budgets: the learner from its newest valid checkpoint (issue
        10: the actors see its new boot id and restart their in-flight count), the router on the same endpoint
        (clients reconnect by themselves), the planner, low learner, actors and evaluator. Returns the stop
        reason when the learner or the router is given up, else None."""
        learner = self.children["learner"]
        if not learner.alive():
            code = learner.proc.returncode if learner.proc else None
            if not learner.may_restart(MAX_LEARNER_RESTARTS) or code == 2:  # 2: a checkpoint it cannot use
                return f"learner exited with code {code}; see {learner.log} and logs/learner-0.log"
            learner.exit_codes.append(code if code is not None else -1)
            if any((self.run_dir / "checkpoints").glob("ckpt-*")) and "--resume" not in learner.argv:
                learner.argv += ["--resume", "latest"]
            self._restart(learner)
        router = self.children["router"]
        if not router.alive() and router.proc is not None:  # issue 10: supervise it too
            router.exit_codes.append(router.proc.returncode)
            if not router.may_restart(MAX_ACTOR_RESTARTS):
                return f"router exited {MAX_ACTOR_RESTARTS + 1} times in {RESTART_WINDOW_S:.0f} s; see {router.log}"
            self._restart(router)
        for name, child in self.children.items():
            if name.startswith("actor-") or name in ("evaluator", "planner", "lowlearner"):
                if not child.alive() and child.proc is not None:
                    child.exit_codes.append(child.proc.returncode)
                    if child.may_restart(MAX_ACTOR_RESTARTS):
                        self._restart(child)
        return None

    def _restart(self, child: Child) -> None:
        child.restart()
        self.cluster["pids"][child.name] = child.proc.pid if child.proc else None
        write_cluster_file(self.run_dir, self.cluster)

    def drain(self, learner_grace_s: float = 60.0) -> None:
        """At the budget: the low learner pays its owed updates and exits, then the learner, which waits for it,
        publishes its final status and checkpoint and exits; statuses are read meanwhile. What is still up at
        the deadlines is signalled by :func:`stop_children`."""
        if "lowlearner" in self.children:
            self._wait_exit(self.children["lowlearner"], time.monotonic() + LOW_DRAIN_S + 30.0)
        self._wait_exit(self.children["learner"], time.monotonic() + learner_grace_s)
        self.tick()

    def _wait_exit(self, child: Child, deadline: float) -> None:
        while child.alive() and time.monotonic() < deadline:
            self.tick()
            time.sleep(0.1)

    def summary(self, reason: str, interrupted: bool) -> dict[str, Any]:
        """The run's outcome: why it stopped, the learner's last status (at the budget its final one, sent once
        every role had drained), the train phase's wall time until the last owed update and its env steps/s,
        each component's achieved update ratio (:func:`~services.run.runio.achieved_ratios`, over its
        configured one, from the final checkpoints; None without a checkpoint, and for flat-sac, which it does
        not cover) and the restarts."""
        ratios = None
        if self.cfg.algo != "flat":
            try:
                ratios = achieved_ratios(self.run_dir, self.cfg)
            except (OSError, CheckpointError, KeyError, ValueError):
                ratios = None
        return {"reason": reason, "interrupted": interrupted, "wall_s": time.monotonic() - self.t_start,
                **self.board.train_rate(), "ratios": ratios, "learner": self.board.statuses.get("learner/0", {}),
                "restarts": {n: c.restarts for n, c in self.children.items() if c.restarts},
                "refused": dict(self.board.refused)}


def run_cluster(cfg: RunConfig, run_dir: Path, n_actors: int = 2, router: str | None = None,
                resume: str | None = None, progress: bool = True, timeout_s: float | None = None,
                stall_timeout_s: float | None = 900.0, fresh: bool = False, force: bool = False,
                save_buffer: bool = False, auth_dir: Path | None = None) -> dict[str, Any]:
    """Launch and supervise the cluster; returns :meth:`Supervisor.summary` (the learner's last status, the
    achieved update ratios, the train phase's rate).

    ``stall_timeout_s``: stop with reason ``stalled: …`` when the learner's phase, env steps, updates
    and received steps have not changed for that long (None or 0: never). At the budget the learner and a
    split run's low learner finish their owed updates and exit on their own before the rest is stopped."""
    run_dir = Path(run_dir)
    if not resume:
        guard_fresh_start(run_dir, fresh)
    else:  # as the serial runner: a resume with nothing to resume from, or another configuration, is refused here
        resume_checkpoint(run_dir, resume, cfg.model_dump(mode="json"), force)
    write_config(run_dir, cfg)
    record_start(run_dir, cfg, resume)
    endpoint = router or f"{'tls' if uses_tls(auth_dir) else 'tcp'}/127.0.0.1:{free_port()}"  # --tls: mTLS
    children = cluster_children(cfg, run_dir, endpoint, n_actors, resume, force, save_buffer, auth_dir)
    cluster = start_children(children, endpoint, run_dir, cfg.run)
    if auth_dir is not None:
        os.environ[CONFIG_ENV] = str((Path(auth_dir) / "monitor.json5").resolve())  # the supervisor only reads
    tx = ZenohTransport(cfg.run, endpoint)
    board = StatusBoard(tx.subscribe("status/**", maxsize=4096), split="lowlearner" in children,
                        learner_boot=lambda: children["learner"].boot)
    interrupted = False

    def on_sigterm(_s: int, _f: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, on_sigterm)
    console = Console(stderr=True)
    sup = Supervisor(cfg, run_dir, children, cluster, board)
    try:
        with Live(console=console, refresh_per_second=2, transient=False) as live:
            sup.live = live if progress else None
            reason = sup.supervise(timeout_s, stall_timeout_s)
            if reason == "budget":
                sup.drain()
    except KeyboardInterrupt:
        interrupted, reason = True, "interrupted"
    finally:
        signal.signal(signal.SIGTERM, previous)
        stop_children(children)
        tx.close(timeout=3.0)
    if not reason.startswith(("learner exited", "stalled")):
        console.print(f"[green]cluster stopped ({reason})[/green]")
    else:
        console.print(f"[red]run stopped: {reason}[/red]")
    return sup.summary(reason, interrupted)


def stop_children(children: dict[str, Child], grace_s: float = 10.0) -> None:
    """SIGTERM every child (router last), wait up to ``grace_s``, then SIGKILL what is left."""
    order = [n for n in children if n != "router"] + ["router"]
    for name in order[:-1]:
        _signal(children[name], signal.SIGTERM)
    deadline = time.monotonic() + grace_s
    for name in order[:-1]:
        _wait(children[name], deadline)
    _signal(children["router"], signal.SIGTERM)
    _wait(children["router"], time.monotonic() + 3.0)


def _signal(child: Child, sig: int) -> None:
    if child.alive() and child.proc is not None:
        try:
            os.kill(child.proc.pid, sig)
        except ProcessLookupError:
            pass


def _wait(child: Child, deadline: float) -> None:
    if child.proc is None:
        return
    try:
        child.proc.wait(timeout=max(0.1, deadline - time.monotonic()))
    except subprocess.TimeoutExpired:
        child.proc.kill()
        child.proc.wait(timeout=5)
