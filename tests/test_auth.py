"""An authenticated wire (issue 10, part 5): `lesc auth init` credentials and ACL on a real router.

A cluster started with ``lesc train --zenoh-config-dir`` trains to its budget while (a) a client without
credentials cannot open a session, and (b) a client holding the *actor* credentials keeps forging what
only the learner may publish — a weights bundle of version 10⁹ with a zeroed π_l, ``control`` stop and a
LearnerStatus saying stop at 10⁹ steps — and none of it reaches a role."""

from __future__ import annotations

import contextlib
import json
import os
import subprocess
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import zenoh

from lesc_core.wire import messages as wire
from services.recording.recorder import read_messages
from services.run.cluster import free_port
from services.transport.zenoh_auth import ROLES, access_control, users_of, write_auth_configs
from services.transport.zenoh_transport import ZenohTransport, zenoh_config

ROOT = Path(__file__).resolve().parents[1]


@contextlib.contextmanager
def authenticated_router(router_config: Path) -> Iterator[tuple[str, dict[str, str]]]:
    """A real `lesc router` with ``router_config`` on a free port; yields its endpoint and an environment without
    LESC_ZENOH_CONFIG (a client of it then has exactly the credentials it is given)."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    env = {k: v for k, v in os.environ.items() if k != "LESC_ZENOH_CONFIG"}
    router = subprocess.Popen([sys.executable, "-m", "services.cli", "router", "--listen", endpoint, "--zenoh-config",
                               str(router_config)], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                              stderr=subprocess.STDOUT, text=True)
    try:
        line = router.stdout.readline() if router.stdout else ""
        assert line.startswith("router ready"), line
        yield endpoint, env
    finally:
        router.terminate()
        router.wait(timeout=10)


def test_generated_acl_denies_by_default_and_names_every_role(tmp_path: Path) -> None:
    acl = access_control()
    assert acl["enabled"] and acl["default_permission"] == "deny"
    assert {s["id"] for s in acl["subjects"]} == set(ROLES)
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["learner-publish"]["key_exprs"] == ["lesc/*/weights/actor", "lesc/*/weights/planner",
                                                      "lesc/*/status/learner/**", "lesc/*/control", "lesc/*/pool/new"]
    assert all(set(p["subjects"]) <= set(ROLES) and set(p["rules"]) <= set(rules) for p in acl["policies"])
    paths = write_auth_configs(tmp_path)
    assert oct(paths["credentials"].stat().st_mode & 0o777) == "0o600"
    mounted = write_auth_configs(tmp_path / "mounted", mount_dir="/secrets")  # the compose path (issue 35)
    assert {oct(p.stat().st_mode & 0o777) for p in mounted.values()} == {"0o600"}
    users = dict(line.split(":", 1) for line in paths["credentials"].read_text().splitlines())
    assert set(users) == set(ROLES) and len(set(users.values())) == len(ROLES)
    zenoh_config("router", listen=["tcp/127.0.0.1:0"], config_file=paths["router"])  # zenoh accepts the files
    for role in ROLES:
        zenoh_config("client", connect=["tcp/127.0.0.1:1"], config_file=paths[role])


def _forge_loop(run: str, endpoint: str, actor_cfg: Path, stop: threading.Event, sent: list[str]) -> None:
    tx = ZenohTransport(run, endpoint, config_file=actor_cfg)
    header = wire.WeightsHeader(run=run, bundle="actor", version=10**9, phi_version=10**6, env_steps=0, updates=0,
                                created_ns=0, config_hash="000000000000", obs_dim=6, act_dim=2)
    bundle = wire.encode_weights(header, {"lo_actor.net.0.weight": np.zeros((2, 2), np.float32)})
    status = wire.LearnerStatus(run=run, phase="done", env_steps=10**9, env_steps_allowed=0, episodes_train=0,
                                p=0.0, p_mode="off", stop=True)
    while not stop.wait(0.2):
        tx.publish("weights/actor", bundle)
        tx.publish("control", wire.encode_json(wire.Control(cmd="stop", reason="forged", run=run)))
        tx.publish("status/learner/0", wire.encode_json(status))
        sent.append("x")
    tx.close(timeout=3.0)


def test_a_default_cluster_authenticates_and_trains_on_through_forgeries(tmp_path: Path) -> None:
    """issue 35: `lesc train` writes the run's own credentials (RUN_DIR/auth, 0700 / 0600) and authenticates every
    role with them: a client without them cannot open a session, one with the actor's cannot reach the actors'
    weights, and `lesc status --run-dir` reads the live cluster with the monitor's."""
    endpoint = f"tcp/127.0.0.1:{free_port()}"
    run_dir = tmp_path / "secure"
    sets = ["pretrain.episodes=2", "phi.round0_steps=200", "value.pretrain_steps=100", "phi.round_interval=4",
            "phi.steps_per_round=100", "value.catchup_steps=50", "explore.hl_warmup_episodes=2",
            "plan.min_pool_episodes=2", "utd.rate_slack=300", "env_kwargs.max_episode_steps=100", "eval.every=100000"]
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "1",
            "--max-env-steps", "2000", "--router", endpoint, "--run-dir", str(run_dir), "--no-progress",
            "--stall-timeout", "120", *[a for s in sets for a in ("--set", s)]]
    proc = subprocess.Popen(argv, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    stop, sent = threading.Event(), []
    auth = run_dir / "auth"
    try:
        deadline = time.monotonic() + 120
        while not (run_dir / "cluster.json").exists() and time.monotonic() < deadline:  # the roles are started
            time.sleep(0.2)
        assert oct(auth.stat().st_mode & 0o777) == "0o700"
        assert {oct(p.stat().st_mode & 0o777) for p in auth.iterdir()} == {"0o600"}
        conf = zenoh_config("client", [endpoint], config_file=None)  # no credentials
        conf.insert_json5("connect/timeout_ms", "3000")
        with pytest.raises(zenoh.ZError):
            zenoh.open(conf)
        forger = threading.Thread(target=_forge_loop, args=(run_dir.name, endpoint, auth / "actor-0.json5", stop,
                                                            sent), daemon=True)
        forger.start()
        env = {k: v for k, v in os.environ.items() if k != "LESC_ZENOH_CONFIG"} | {"COLUMNS": "200"}
        seen = subprocess.run([sys.executable, "-m", "services.cli", "status", "--run-dir", str(run_dir)], cwd=ROOT,
                              env=env, capture_output=True, text=True, timeout=60)
        assert seen.returncode == 0 and "learner" in seen.stdout, seen.stdout + seen.stderr
        out_s, err_s = proc.communicate(timeout=500)
    finally:
        stop.set()
        if proc.poll() is None:
            proc.kill()
    assert proc.returncode == 0, out_s[-2000:] + err_s[-2000:]
    out = json.loads(out_s[out_s.index("{"):])
    assert out["reason"] == "budget" and 2000 <= out["learner"]["env_steps"] < 10**6
    assert len(sent) > 10
    versions = [m["weights_version"] for f in sorted((run_dir / "recordings" / "actor-0").glob("*.mcap"))
                for topic, m, _t in read_messages(f) if topic == "/lesc/episode"]
    assert versions and max(versions) < 10**6  # the forged bundle never reached the actor
    assert os.environ.get("LESC_ZENOH_CONFIG") in (None, "")  # the test process itself stayed unauthenticated


def test_status_without_credentials_fails_fast_against_an_authenticated_router(tmp_path: Path) -> None:
    """issue 35: `lesc status` without credentials used to hang silently; it exits 2 within seconds, with the
    endpoint and the likely cause, while the same command with the monitor's credentials gets an answer."""
    paths = write_auth_configs(tmp_path / "auth")
    with authenticated_router(paths["router"]) as (endpoint, env):
        t0 = time.monotonic()
        bare = subprocess.run([sys.executable, "-m", "services.cli", "status", "--connect", endpoint, "--run", "r"],
                              cwd=ROOT, env={**env, "COLUMNS": "200"}, capture_output=True, text=True, timeout=60)
        took = time.monotonic() - t0
        assert bare.returncode == 2 and took <= 10.0 + 5.0, (took, bare.stdout, bare.stderr)  # + interpreter start
        out = " ".join(bare.stdout.split())
        assert f"no router answered at {endpoint}" in out and "credentials" in out
        ok = subprocess.run([sys.executable, "-m", "services.cli", "status", "--connect", endpoint, "--run", "r",
                             "--zenoh-config", str(paths["monitor"])], cwd=ROOT, env=env, capture_output=True,
                            text=True, timeout=60)
        assert ok.returncode == 0, ok.stdout + ok.stderr


def test_auth_init_for_containers_gives_the_files_to_their_uid(tmp_path: Path) -> None:
    """issue 35: `lesc auth init --mount` writes every file 0600 (it used to write 0644, passwords readable by
    everyone) and gives them to the containers' uid; its hint no longer points a host router at /secrets."""
    out_dir = tmp_path / "secrets"
    r = subprocess.run([sys.executable, "-m", "services.cli", "auth", "init", str(out_dir), "--mount", "/secrets",
                        "--owner", str(os.getuid())], cwd=ROOT, capture_output=True, text=True, timeout=60,
                       env={**os.environ, "COLUMNS": "200"})
    assert r.returncode == 0, r.stdout + r.stderr
    files = sorted(out_dir.iterdir())
    assert files and {oct(p.stat().st_mode & 0o777) for p in files} == {"0o600"}
    assert {p.stat().st_uid for p in files} == {os.getuid()}
    assert "docker-compose up" in r.stdout and "--zenoh-config" not in r.stdout


def test_one_user_per_actor_feeds_only_its_own_streams(tmp_path: Path) -> None:
    """issue 35: with the shared actor credential, eight forged batches on another actor's stream silenced it. A
    `lesc train` cluster gives each actor its own user, allowed only transitions/episode/status of its own id."""
    acl = access_control(actors=2)
    assert {s["id"] for s in acl["subjects"]} == set(users_of(2)) and "actor" not in users_of(2)
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["actor-1-publish"]["key_exprs"] == ["lesc/*/transitions/actor-1", "lesc/*/episode/actor-1",
                                                     "lesc/*/status/actor/1"]
    paths = write_auth_configs(tmp_path / "auth", actors=2)
    assert {"actor-0", "actor-1", "evaluator"} <= set(paths) and "actor" not in paths
    with authenticated_router(paths["router"]) as (endpoint, _env):
        learner = ZenohTransport("r", endpoint, config_file=paths["learner"])
        actor0 = ZenohTransport("r", endpoint, config_file=paths["actor-0"])
        sub = learner.subscribe("transitions/*", maxsize=1024)
        deadline, got = time.monotonic() + 20, set()
        while time.monotonic() < deadline and "transitions/actor-0" not in got:
            actor0.publish("transitions/actor-1", b"forged")  # another actor's stream: denied at the router
            actor0.publish("transitions/actor-0", b"own")
            time.sleep(0.2)
            got |= {m.key for m in sub.poll()}
        time.sleep(1.0)
        got |= {m.key for m in sub.poll()}
        assert got == {"transitions/actor-0"}, got
        actor0.close(timeout=3.0)
        learner.close(timeout=3.0)


def test_each_role_of_a_cluster_logs_in_as_its_own_user(tmp_path: Path) -> None:
    """``lesc train``'s roles: actor k as ``actor-k`` where the run's credentials have that user (else the shared
    ``actor``), the evaluator as ``evaluator``, every other role as itself."""
    from lesc_core.config import resolve_config
    from services.run.cluster import cluster_children

    cfg = resolve_config({}, [], env="lesc/PointMaze-v0", seed=0)
    auth = tmp_path / "auth"
    write_auth_configs(auth, actors=1)  # actor-0 only

    def user(argv: list[str]) -> str:
        return Path(argv[argv.index("--zenoh-config") + 1]).stem

    children = cluster_children(cfg, tmp_path / "run", "tcp/127.0.0.1:7447", n_actors=2, auth_dir=auth)
    users = {name: user(child.argv) for name, child in children.items()}
    assert users == {"router": "router", "learner": "learner", "planner": "planner", "actor-0": "actor-0",
                     "actor-1": "actor", "evaluator": "evaluator"}
    plain = cluster_children(cfg, tmp_path / "run", "tcp/127.0.0.1:7447", n_actors=1)
    assert all("--zenoh-config" not in child.argv for child in plain.values())
