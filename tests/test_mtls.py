"""mTLS on the Zenoh wire (issue 10, part 5): `lesc auth init DIR --tls` on a real `lesc router` process.

The router runs as its own process (``lesc router --listen tls/… --zenoh-config DIR/router.json5``) on a
free loopback port; clients are real zenoh sessions in this process, each with the config of one role.
(a) an actor with its certificate publishes transitions and the learner's subscriber gets them; (b) no
certificate, a certificate of another CA (even with CN=learner) and plain TCP cannot open a session;
(c) a valid certificate of another CN (the actor's) cannot publish ``weights/*``, ``control`` or
``status/learner/*`` while the learner's own publications arrive. Last, ``lesc train --zenoh-config-dir``
runs a small cluster over mTLS to its budget."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from collections.abc import Callable, Iterator
from pathlib import Path

import json5
import pytest
import zenoh

from lesc_core.wire.transport import Subscription
from services.run.cluster import free_port
from services.transport.zenoh_auth import ROLES, access_control, write_auth_configs
from services.transport.zenoh_mtls import make_certificates, uses_tls, write_tls_configs
from services.transport.zenoh_transport import ZenohTransport, zenoh_config

ROOT = Path(__file__).resolve().parents[1]
RUN = "mtls"


def _cn(cert: Path) -> str:
    out = subprocess.run(["openssl", "x509", "-in", str(cert), "-noout", "-subject", "-nameopt", "multiline"],
                         capture_output=True, text=True, check=True, timeout=10).stdout
    return out.split("commonName", 1)[1].split("=", 1)[1].strip()


@pytest.fixture(scope="module")
def tls_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("tls")
    r = subprocess.run([sys.executable, "-m", "services.cli", "auth", "init", str(out), "--tls", "--host", "gpu-box"],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stdout + r.stderr
    return out


@pytest.fixture(scope="module")
def router(tls_dir: Path) -> Iterator[str]:
    """A real ``lesc router`` over mTLS with the ACL; yields its endpoint."""
    endpoint = f"tls/127.0.0.1:{free_port()}"
    env = {k: v for k, v in os.environ.items() if k != "LESC_ZENOH_CONFIG"}
    proc = subprocess.Popen([sys.executable, "-m", "services.cli", "router", "--listen", endpoint, "--zenoh-config",
                             str(tls_dir / "router.json5")], cwd=ROOT, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT, text=True)
    try:
        line = proc.stdout.readline() if proc.stdout else ""
        assert line.startswith("router ready"), line + (proc.stdout.read() if proc.poll() is not None else "")
        yield endpoint
    finally:
        proc.terminate()
        try:
            proc.wait(timeout=10)
        except subprocess.TimeoutExpired:
            proc.kill()


def _session(endpoint: str, config: Path | None, timeout_ms: int = 3000) -> zenoh.Session:
    conf = zenoh_config("client", [endpoint], config_file=config)
    conf.insert_json5("connect/timeout_ms", str(timeout_ms))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _wait(sub: Subscription, got: list[bytes], until: Callable[[], bool], timeout_s: float) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline and not until():
        got.extend(m.payload for m in sub.poll())
        time.sleep(0.05)
    got.extend(m.payload for m in sub.poll())


def test_tls_init_writes_a_ca_a_certificate_per_role_and_the_same_acl_by_cn(tls_dir: Path) -> None:
    for name in ("router", *ROLES):
        assert _cn(tls_dir / f"{name}.pem") == name
        assert oct((tls_dir / f"{name}.key").stat().st_mode & 0o777) == "0o600"
        r = subprocess.run(["openssl", "verify", "-CAfile", str(tls_dir / "ca.pem"), str(tls_dir / f"{name}.pem")],
                           capture_output=True, text=True, timeout=10)
        assert r.returncode == 0, r.stderr
    assert not list(tls_dir.glob("ca*.key"))  # the CA key is not left next to the configs
    san = subprocess.run(["openssl", "x509", "-in", str(tls_dir / "router.pem"), "-noout", "-ext", "subjectAltName"],
                         capture_output=True, text=True, check=True, timeout=10).stdout
    assert all(n in san for n in ("DNS:localhost", "DNS:router", "DNS:gpu-box", "IP Address:127.0.0.1"))
    router = json5.loads((tls_dir / "router.json5").read_text())
    tls = router["transport"]["link"]["tls"]
    assert router["transport"]["link"]["protocols"] == ["tls"] and tls["enable_mtls"] is True
    assert Path(tls["listen_certificate"]) == (tls_dir / "router.pem").resolve()
    acl = router["access_control"]
    assert acl["subjects"] == [{"id": r, "cert_common_names": [r]} for r in ROLES]
    assert acl["rules"] == access_control()["rules"] and acl["policies"] == access_control()["policies"]
    for role in ROLES:
        client = json5.loads((tls_dir / f"{role}.json5").read_text())["transport"]["link"]["tls"]
        assert client["enable_mtls"] and client["verify_name_on_connect"]
        assert Path(client["connect_certificate"]).name == f"{role}.pem"
        zenoh_config("client", connect=["tls/127.0.0.1:1"], config_file=tls_dir / f"{role}.json5")
    assert uses_tls(tls_dir) and not uses_tls(None)


def test_tls_init_with_mount_points_every_path_there(tmp_path: Path) -> None:
    paths = write_tls_configs(tmp_path, mount_dir="/secrets")
    assert json5.loads(paths["router"].read_text())["transport"]["link"]["tls"]["listen_private_key"] == \
        "/secrets/router.key"
    assert json5.loads(paths["actor"].read_text())["transport"]["link"]["tls"]["root_ca_certificate"] == \
        "/secrets/ca.pem"
    assert oct(paths["actor.key"].stat().st_mode & 0o777) == "0o600"  # owner only, mounted or not (issue 35)
    assert oct(paths["ca"].stat().st_mode & 0o777) == "0o644"  # certificates are public
    assert not uses_tls(write_auth_configs(tmp_path / "pw")["monitor"].parent)  # the password mode is not TLS


def test_the_tls_router_refuses_to_listen_on_plain_tcp(tls_dir: Path) -> None:
    with pytest.raises(zenoh.ZError, match="(?i)unsupported protocol"):
        zenoh.open(zenoh_config("router", listen=[f"tcp/127.0.0.1:{free_port()}"],
                                config_file=tls_dir / "router.json5"))


def test_an_actor_with_its_certificate_reaches_the_learner(tls_dir: Path, router: str) -> None:
    learner = ZenohTransport(RUN, router, config_file=tls_dir / "learner.json5")
    actor = ZenohTransport(RUN, router, config_file=tls_dir / "actor.json5")
    try:
        sub = learner.subscribe("transitions/**")
        got: list[bytes] = []
        sent = [f"batch-{i}".encode() for i in range(20)]
        deadline = time.monotonic() + 10.0
        while not actor.has_subscribers("transitions/0") and time.monotonic() < deadline:
            time.sleep(0.05)  # the subscription reached the actor through the router
        for payload in sent:
            actor.publish("transitions/0", payload)
        _wait(sub, got, lambda: len(got) >= len(sent), 10.0)
        assert got == sent
    finally:
        actor.close(timeout=3.0)
        learner.close(timeout=3.0)


@pytest.mark.parametrize("who", ["ca-only", "no-tls-config", "other-ca-as-learner", "plain-tcp"])
def test_a_client_without_a_valid_certificate_cannot_open_a_session(tls_dir: Path, router: str, tmp_path: Path,
                                                                    who: str) -> None:
    endpoint, config = router, tmp_path / "client.json5"
    link: dict[str, object] = {"root_ca_certificate": str(tls_dir / "ca.pem")}
    if who == "other-ca-as-learner":  # a certificate with the learner's CN from a CA the router does not trust
        rogue = make_certificates(tmp_path / "rogue", ["learner"])
        link |= {"connect_certificate": str(rogue["learner.pem"]), "connect_private_key": str(rogue["learner.key"]),
                 "enable_mtls": True}
    config.write_text(json.dumps({"transport": {"link": {"tls": link}}}))
    if who == "no-tls-config":
        config.write_text("{}")
    if who == "plain-tcp":
        endpoint = router.replace("tls/", "tcp/", 1)
    t0 = time.monotonic()
    with pytest.raises(zenoh.ZError):
        _session(endpoint, config)
    assert time.monotonic() - t0 < 15.0


def test_the_actor_certificate_cannot_publish_what_only_the_learner_may(tls_dir: Path, router: str) -> None:
    receiver = ZenohTransport(RUN, router, config_file=tls_dir / "actor.json5")  # what actors listen to
    learner = ZenohTransport(RUN, router, config_file=tls_dir / "learner.json5")
    forger = ZenohTransport(RUN, router, config_file=tls_dir / "actor.json5")  # a valid cert, CN=actor
    try:
        subs = {k: receiver.subscribe(k) for k in ("weights/**", "control", "status/learner/**")}
        got: dict[str, list[bytes]] = {k: [] for k in subs}
        deadline = time.monotonic() + 10.0
        while not learner.has_subscribers("weights/actor") and time.monotonic() < deadline:
            time.sleep(0.05)
        for i in range(10):
            for key in ("weights/actor", "weights/planner", "control", "status/learner/0"):
                forger.publish(key, b"forged")
                learner.publish(key, f"real-{i}".encode())
        for k, sub in subs.items():
            _wait(sub, got[k], lambda k=k: sum(p.startswith(b"real") for p in got[k]) >= (20 if "weights" in k
                                                                                           else 10), 10.0)
        time.sleep(0.5)
        for k, sub in subs.items():
            got[k].extend(m.payload for m in sub.poll())
            assert b"forged" not in got[k], k
            assert sum(p.startswith(b"real") for p in got[k]) == (20 if "weights" in k else 10), k
    finally:
        for tx in (forger, learner, receiver):
            tx.close(timeout=3.0)


def test_a_cluster_trains_to_its_budget_over_mtls(tls_dir: Path, tmp_path: Path) -> None:
    run_dir = tmp_path / "tlsrun"
    sets = ["pretrain.episodes=2", "phi.round0_steps=100", "value.pretrain_steps=50", "phi.round_interval=4",
            "phi.steps_per_round=50", "value.catchup_steps=20", "explore.hl_warmup_episodes=2",
            "plan.min_pool_episodes=2", "utd.rate_slack=300", "env_kwargs.max_episode_steps=100",
            "eval.every=100000"]
    argv = [sys.executable, "-m", "services.cli", "train", "--env", "lesc/PointMaze-v0", "--actors", "1",
            "--max-env-steps", "600", "--run-dir", str(run_dir), "--no-progress", "--zenoh-config-dir",
            str(tls_dir), "--stall-timeout", "60", *[a for s in sets for a in ("--set", s)]]
    env = {k: v for k, v in os.environ.items() if k != "LESC_ZENOH_CONFIG"}
    r = subprocess.run(argv, cwd=ROOT, env=env, capture_output=True, text=True, timeout=240)
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    out = json.loads(r.stdout[r.stdout.index("{"):])
    assert out["reason"] == "budget" and out["learner"]["env_steps"] >= 600
    assert json.loads((run_dir / "cluster.json").read_text())["router"].startswith("tls/127.0.0.1:")
