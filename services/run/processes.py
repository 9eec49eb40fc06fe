"""The process loops of ``lesc learner``, ``lesc planner`` and ``lesc actor``: each wires one
``lesc_core`` role to a Zenoh session, the run directory and the signals, and nothing more."""

from __future__ import annotations

import logging
import os
import signal
import sys
import threading
import time
import traceback
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import torch

from lesc_core.config import RunConfig
from lesc_core.roles.actor import Actor
from lesc_core.roles.learner import Learner
from lesc_core.roles.low_learner import LowLearner
from lesc_core.roles.planner import Planner
from lesc_core.wire import messages as wire
from services.recording.observer import McapObserver
from services.run.checkpoints import (
    CheckpointError,
    CheckpointSchedule,
    load_checkpoint,
    resume_checkpoint,
    save_checkpoint,
)
from services.run.cluster import LEARNER_BOOT_ENV, LOW_DRAIN_S
from services.run.lifetime import die_with_supervisor
from services.run.runio import MetricsWriter, write_config
from services.transport.zenoh_transport import ZenohTransport

STOP_GRACE_S = 10.0


def exit_on_error(role: str, fn: Callable[..., int], *args: Any, **kwargs: Any) -> int:
    """Run a role's loop. An uncaught exception is logged and ends the process at once with ``os._exit``
    (2 for a checkpoint problem, with its message; 1 otherwise, with the traceback): an open zenoh
    session's threads would otherwise keep the process, and its liveliness token, alive (issue 10)."""
    die_with_supervisor()
    try:
        return fn(*args, **kwargs)
    except KeyboardInterrupt:
        os._exit(130)
    except CheckpointError as exc:
        try:
            logging.getLogger(f"lesc.{role}").error("%s", exc)
            print(f"error: {exc}", file=sys.stderr, flush=True)
        finally:  # even when the report itself fails (a full disk under the log): exit
            os._exit(2)
    except BaseException:  # noqa: BLE001 - whatever it is, the process must not linger
        try:
            logging.getLogger(f"lesc.{role}").exception("fatal error; exiting")
            traceback.print_exc()
            sys.stderr.flush()
        finally:  # issue 35: on ENOSPC writing this report raised, and the learner stayed up, silent
            os._exit(1)


def install_stop_handlers() -> threading.Event:
    """SIGTERM / SIGINT set the returned event; loops poll it and shut down cleanly."""
    stop = threading.Event()

    def on_signal(_signum: int, _frame: Any) -> None:
        stop.set()

    signal.signal(signal.SIGTERM, on_signal)
    signal.signal(signal.SIGINT, on_signal)
    return stop


def setup_logging(run_dir: Path, role: str, ident: str) -> logging.Logger:
    """``logs/<role>-<id>.log`` with the pid, role id and level on every line (algorithm.md §5.15), and the same
    lines on stderr, where ``docker-compose logs`` and a terminal look (``LESC_LOG_STDERR=0`` turns that off:
    ``lesc train`` does, as it keeps each role's output in ``logs/<role>.out`` already)."""
    (run_dir / "logs").mkdir(parents=True, exist_ok=True)
    handlers: list[logging.Handler] = [logging.FileHandler(run_dir / "logs" / f"{role}-{ident}.log")]
    if os.environ.get("LESC_LOG_STDERR", "1") != "0":
        handlers.append(logging.StreamHandler(sys.stderr))
    logging.basicConfig(
        level=logging.INFO, handlers=handlers,
        format=f"%(asctime)s pid={os.getpid()} {role}-{ident} %(levelname)s %(name)s: %(message)s",
    )
    return logging.getLogger(f"lesc.{role}")


class _Control:
    """Watches ``control`` for a stop command of this run and configuration (others are counted)."""

    def __init__(self, tx: ZenohTransport, cfg: RunConfig) -> None:
        self.sub = tx.subscribe("control", maxsize=16)
        self.run, self.config_hash = cfg.run, cfg.config_hash()
        self.counters: Any = {}  # set to the role's counters: malformed messages show in its status

    def _count(self, name: str) -> None:
        self.counters[name] = self.counters.get(name, 0) + 1

    def stop_requested(self) -> bool:
        for msg in self.sub.poll():
            try:
                ctl = wire.decode_json(msg.payload, wire.Control)
            except wire.WireError:
                self._count("malformed_control")
                continue
            if (ctl.run, ctl.config_hash) != (self.run, self.config_hash):
                self._count("foreign_control")
                continue
            if ctl.cmd == "stop":
                return True
        return False


def start_role(cfg: RunConfig, connect: str, run_dir: Path, role: str, ident: str, threads: int,
               stop: threading.Event | None) -> tuple[threading.Event, logging.Logger, ZenohTransport, _Control]:
    """What every role does first: stop handlers, its log, torch threads, its Zenoh session with a liveliness
    token, and the ``control`` watch."""
    stop = stop or install_stop_handlers()
    log = setup_logging(run_dir, role, ident)
    torch.set_num_threads(threads)
    tx = ZenohTransport(cfg.run, connect)
    tx.declare_alive(role, ident)
    return stop, log, tx, _Control(tx, cfg)


# ---------------------------------------------------------------------------------------- learner
def run_learner(cfg: RunConfig, connect: str, run_dir: Path, resume: str | None = None,
                stop: threading.Event | None = None, force: bool = False, save_buffer: bool = False) -> int:
    stop, log, tx, control = start_role(cfg, connect, run_dir, "learner", "0", cfg.torch_threads, stop)
    if not (run_dir / "config.yaml").exists():  # e.g. compose: plots and measures read it from the run dir
        write_config(run_dir, cfg)
    metrics = MetricsWriter(run_dir / "metrics.jsonl", log=log)

    low_alive = threading.Event()  # the low learner's liveliness token is up: at the budget, wait for it to drain

    def on_alive(kind: str, key: str) -> None:  # liveliness: a SIGKILLed process shows up as a DELETE
        log.info("liveliness %s %s", kind, key)
        process = key.split("/", 1)[-1]
        metrics({"event": f"alive_{kind}", "process": process})
        if process == "lowlearner/0":
            (low_alive.set if kind == "put" else low_alive.clear)()

    tx.watch_alive("alive/**", on_alive)
    learner = Learner(cfg, tx, metrics=metrics, serial=False, boot=os.environ.get(LEARNER_BOOT_ENV) or None)
    learner.core.should_stop = stop.is_set  # the debt at the budget is paid in chunks that a SIGTERM ends
    if resume:
        try:
            ckpt = resume_checkpoint(run_dir, resume, cfg.model_dump(mode="json"), force, note=log.warning)
        except FileNotFoundError as exc:
            log.warning("no checkpoint to resume (%s); starting fresh", exc)
        else:
            tensors, state = load_checkpoint(ckpt, verify=False)
            with_buffer = (ckpt / "buffer.npz").exists()
            if with_buffer:
                learner.replay.load_npz(str(ckpt / "buffer.npz"))
            learner.load_state_dict(tensors, state, with_buffer=with_buffer)
            log.info("resumed from %s at %d env steps (%s buffer)", ckpt, learner.env_steps,
                     "with its" if with_buffer else "without a")
            # as the serial runner: readers drop the lost timeline's records past this step (runio.read_metrics)
            metrics({"event": "resume", "checkpoint": str(ckpt), "env_steps": learner.env_steps,
                     "updates": sum(learner.updates.values())})
    control.counters = learner.counters

    def write() -> None:
        if not learner.core.weights_finite():  # never checkpoint poisoned weights: the last good one stays
            log.error("non-finite weights at %d env steps; checkpoint skipped", learner.env_steps)
            learner.counters["nonfinite_checkpoint"] += 1
            return
        extra = {"buffer.npz": lambda p: learner.replay.save_npz(str(p))} if save_buffer else None
        save_checkpoint(run_dir, *learner.state_dict(), extra=extra, config=cfg.model_dump(mode="json"))

    schedule = CheckpointSchedule(cfg.system.checkpoint_every_s)

    def checkpoint() -> bool:
        ok = schedule.attempt(write, log.error)
        if not ok:
            learner.counters["checkpoint_failed"] += 1  # in every LearnerStatus (counters)
        return ok

    phase = learner.phase
    log.info("learner up, phase %s", phase)
    while not stop.is_set() and not control.stop_requested():
        t0 = time.perf_counter()
        learner.pump(max_slices=1)
        if learner.phase != phase:
            phase = learner.phase
            log.info("phase %s at %d env steps, %d updates", phase, learner.env_steps, sum(learner.updates.values()))
        if learner.done:
            learner.publish_status()  # first: a low learner that sees the stop then counts its debt at the budget
            tx.publish("control", wire.encode_json(wire.Control(cmd="stop", reason="max_env_steps", run=cfg.run,
                                                                config_hash=cfg.config_hash())))
            if learner.core.split:
                await_low_learner(learner, low_alive, stop, log)
                learner.core.emit_done()
                learner.publish_status()
            break
        if schedule.due():
            checkpoint()
        if time.perf_counter() - t0 < 0.002:
            time.sleep(0.005)  # idle: nothing arrived and nothing owed
    final_ok = checkpoint()
    log.info("final checkpoint at %d env steps%s; counters %s", learner.env_steps,
             "" if final_ok else " FAILED (the newest one on disk stays)", dict(learner.counters))
    metrics.close()
    tx.close(timeout=3.0)
    return 0 if final_ok else 2


def await_low_learner(learner: Learner, low_alive: threading.Event, stop: threading.Event, log: logging.Logger,
                      timeout_s: float = LOW_DRAIN_S + 20.0) -> None:
    """At the budget of a split learner: publish the status (phase ``done``, ``stop``) at 10 Hz and take the low
    learner's count until it has paid its owed updates and exited (its liveliness token goes; it publishes its
    final π_l and count before), a signal arrives or ``timeout_s`` passes. Episodes still in flight are not
    taken: ``env_steps`` stays at the budget the low learner's debt is counted against."""
    deadline = time.monotonic() + timeout_s
    while low_alive.is_set() and not stop.is_set() and time.monotonic() < deadline:
        learner.drain_low()
        learner.publish_status()
        time.sleep(0.1)
    learner.drain_low()
    if low_alive.is_set():
        log.warning("the low learner is still up after %.0f s at the budget; final count %d", timeout_s,
                    learner.updates["low"])


# ---------------------------------------------------------------------------------------- low learner
def run_low_learner(cfg: RunConfig, connect: str, run_dir: Path, resume: str | None = None,
                    stop: threading.Event | None = None) -> int:
    """``lesc low-learner``: the low-level SAC of a split learner (issue 9), checkpointed in ``low/``."""
    stop, log, tx, control = start_role(cfg, connect, run_dir, "lowlearner", "0", cfg.torch_threads, stop)
    metrics = MetricsWriter(run_dir / "metrics.jsonl", role="lowlearner")
    low = LowLearner(cfg, tx, metrics=metrics)
    ckpt_dir = run_dir / "low"
    if resume:
        try:
            ckpt = resume_checkpoint(ckpt_dir, resume, cfg.model_dump(mode="json"), note=log.warning)
        except FileNotFoundError as exc:
            log.warning("no low-learner checkpoint to resume (%s); starting fresh", exc)
        else:
            low.load_state_dict(*load_checkpoint(ckpt, verify=False))
            log.info("resumed from %s at %d updates", ckpt, low.updates_low)
    control.counters = low.counters
    schedule = CheckpointSchedule(cfg.system.checkpoint_every_s)

    def checkpoint() -> bool:
        ok = schedule.attempt(lambda: save_checkpoint(ckpt_dir, *low.state_dict(), config=cfg.model_dump(mode="json")),
                              log.error)
        if not ok:
            low.counters["checkpoint_failed"] += 1
        return ok

    while not stop.is_set() and not control.stop_requested():
        if low.told_to_stop():
            break
        if low.pump() == 0:
            time.sleep(0.005)
        if schedule.due():
            checkpoint()
    # a stop without a signal (the budget, `lesc stop`): pay the updates still owed (at most the rate slack),
    # so the low SAC ends on its configured ratio; `lesc train` waits for this before it stops the children
    deadline = time.monotonic() + LOW_DRAIN_S
    while not stop.is_set() and time.monotonic() < deadline and low.pump() > 0:
        pass
    low.publish_final()  # before its liveliness token goes: the main learner waits for that
    final_ok = checkpoint()
    log.info("low learner stopping at %d updates; counters %s", low.updates_low, dict(low.counters))
    metrics.close()
    tx.close(timeout=3.0)
    return 0 if final_ok else 2


# ---------------------------------------------------------------------------------------- planner
def run_planner(cfg: RunConfig, connect: str, run_dir: Path, stop: threading.Event | None = None) -> int:
    stop, log, tx, control = start_role(cfg, connect, run_dir, "planner", "0", cfg.torch_threads, stop)
    planner = Planner(cfg, tx)
    planner.refresh_on_query = False
    planner.serve()
    control.counters = planner.counters
    last_status, caught_up = 0.0, False
    while not stop.is_set() and not control.stop_requested():
        if not caught_up or not planner.ready:
            planner.catch_up()
            caught_up = True
        planner.refresh()
        now = time.monotonic()
        if now - last_status >= 1.0:
            lat = np.array(planner.latencies_ms[-1000:]) if planner.latencies_ms else np.zeros(1)
            tx.publish("status/planner/0", wire.json.dumps({
                "schema": "PlannerStatus/1", "run": cfg.run, "ready": planner.ready,
                "pool_episodes": len(planner.pool), "versions": planner.versions,
                "latency_ms_p50": float(np.percentile(lat, 50)), "latency_ms_p99": float(np.percentile(lat, 99)),
                "counters": dict(planner.counters)}).encode())
            last_status = now
        time.sleep(0.05)
    log.info("planner stopping; counters %s", dict(planner.counters))
    tx.close(timeout=3.0)
    return 0


# ---------------------------------------------------------------------------------------- actors
def _actor_status(actor: Actor, t_start: float, steps_start: int, eval_success: float | None) -> bytes:
    st = actor.status
    latest = st.versions.get("actor", 0) if st else 0
    pm = np.array(actor.planner_ms) if actor.planner_ms else None
    return wire.encode_json(wire.ActorStatus(
        run=actor.cfg.run, actor=actor.id, boot=actor.boot, env_steps=actor.env_steps, episodes=actor.episodes_run,
        env_steps_per_s=(actor.env_steps - steps_start) / max(time.monotonic() - t_start, 1e-9),
        weights_version=actor.weights_version, version_lag=max(0, latest - actor.weights_version),
        planner_ms_p50=float(np.percentile(pm, 50)) if pm is not None else None,
        planner_ms_p99=float(np.percentile(pm, 99)) if pm is not None else None,
        fallbacks=dict(actor.fallbacks_total), rate_limited_s=actor.counters["rate_limited_ms"] / 1000.0,
        counters=dict(actor.counters), last_eval_success=eval_success,
    ))


def run_actor(cfg: RunConfig, connect: str, run_dir: Path, actor_index: int, eval_mode: bool = False,
              record: bool = True, stop: threading.Event | None = None, foxglove_port: int | None = None,
              foxglove_host: str = "127.0.0.1") -> int:
    """An actor process (or, with ``eval_mode``, the evaluator); ``foxglove_port`` also streams the Foxglove
    scene channels live on a Foxglove SDK WebSocket server (actors only)."""
    role, ident = ("evaluator", str(actor_index)) if eval_mode else ("actor", str(actor_index))
    stop, log, tx, control = start_role(cfg, connect, run_dir, role, ident, 1, stop)
    boot = uuid.uuid4().hex[:8]
    observer = McapObserver(run_dir, cfg, role, ident, boot) if record else None
    live = None
    if foxglove_port is not None and not eval_mode:
        from services.recording.foxglove_live import FoxgloveLive, TeeObserver

        live = FoxgloveLive(cfg, foxglove_port, foxglove_host, os.environ.get("LESC_RECORD_CANDIDATES", "") == "1")
        log.info("foxglove websocket server on ws://%s:%d", foxglove_host, live.port)
    t_start, last_status, next_eval, eval_success = time.monotonic(), 0.0, 0, None
    last_log = -1e9

    def publish_status() -> None:
        nonlocal last_status
        if time.monotonic() - last_status >= 1.0:
            tx.publish(f"status/{role}/{ident}", _actor_status(actor, t_start, 0, eval_success))
            last_status = time.monotonic()

    def rate_limit_sleep(seconds: float) -> None:  # the 1 Hz status goes on while the rate limit waits
        time.sleep(seconds)
        publish_status()

    actor = Actor(cfg, tx, f"{role}-{ident}", actor_index + (99 if eval_mode else 0), boot=boot,
                  observer=TeeObserver(observer, live) if live else observer,
                  rate_limit=cfg.utd.rate_limit and not eval_mode,
                  should_stop=lambda: stop.is_set(), sleep=rate_limit_sleep)
    control.counters = actor.counters
    log.info("%s-%s up (boot %s)", role, ident, boot)
    try:
        while not stop.is_set() and not control.stop_requested():
            if eval_mode:
                actor.refresh()
                st = actor.status
                if st is not None and st.phase in ("train", "done") and st.env_steps >= next_eval:
                    validate = (cfg.freeze.success is not None and st.phase == "train" and not st.low_frozen
                                and cfg.algo != "flat")
                    results = [actor.evaluate(cfg.freeze.episodes, st.env_steps, purpose="validation")] \
                        if validate else []  # the freeze's own episodes; the reported ones decide nothing
                    results.append(actor.evaluate(cfg.eval.episodes, st.env_steps))
                    if observer:
                        for result in results:
                            observer.rec.write("/lesc/eval", result.model_dump(by_alias=True))
                        observer.rec.end_episode()
                    eval_success = results[-1].success_rate
                    for result in results:
                        log.info("eval %s: success %.2f over %d episodes at %d env steps", result.purpose,
                                 result.success_rate, result.episodes, st.env_steps)
                    next_eval = (st.env_steps // cfg.eval.every + 1) * cfg.eval.every
                else:
                    time.sleep(0.2)
            elif actor.run_episode() is None:
                time.sleep(0.2)
            elif time.monotonic() - last_log >= 10.0:
                last_log = time.monotonic()
                log.info("%d env steps", actor.env_steps)
            publish_status()
            if actor.told_to_stop():
                break
    finally:
        if observer:
            observer.close()
        if live:
            live.close()
        log.info("%s-%s stopping after %d env steps; counters %s", role, ident, actor.env_steps,
                 dict(actor.counters))
        actor.close()
        tx.close(timeout=3.0)
    return 0


def run_router(listen: str) -> int:
    from services.transport.router import main

    return main(listen)
