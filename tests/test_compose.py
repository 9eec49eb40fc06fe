"""docker-compose.yml, docker-compose.host.yml, deploy/Dockerfile and the Zenoh config files, checked without a
Docker engine.

Both compose files (the bridge network and the host network, issue 35) are read as compose reads them (``${VAR:-
default}`` filled in from a given environment). Each service's command is turned into the argv its container
would exec (shell commands are run through ``/bin/sh`` with a stand-in ``lesc`` that prints its arguments),
parsed by the real typer CLI, and compared with ``services.run.cluster.role_argv`` — the command ``lesc train``
starts.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path
from typing import Any

import pytest
import typer.main
import yaml

from services import cli
from services.run.cluster import role_argv

ROOT = Path(__file__).resolve().parents[1]
COMPOSE = ROOT / "docker-compose.yml"
HOST_COMPOSE = ROOT / "docker-compose.host.yml"
DOCKERFILE = ROOT / "deploy" / "Dockerfile"
ROUTER = "tcp/router:7447"  # the bridge file's clients; the host file's connect to the host's loopback
ROUTERS = {COMPOSE.name: ROUTER, HOST_COMPOSE.name: "tcp/127.0.0.1:7447"}
ROLES = {"router": "router", "learner": "learner", "planner": "planner", "actor": "actor", "evaluator": "actor"}


def interpolate(text: str, env: dict[str, str] | None = None) -> str:
    """Compose's interpolation: ``${NAME:-default}``, ``${NAME}`` from ``env``; ``$$`` is a literal ``$``."""
    env = env or {}

    def fill(m: re.Match[str]) -> str:
        name, default = m.group(1), m.group(3)
        return env.get(name) or (default if default is not None else "")

    out = re.sub(r"(?<!\$)\$\{([A-Z_][A-Z0-9_]*)(:-([^}]*))?\}", fill, text)
    assert "$" not in out.replace("$$", ""), "a lone $ compose would fill in from the host"
    return out.replace("$$", "$")


def load_compose(path: Path, env: dict[str, str] | None = None) -> dict[str, Any]:
    return yaml.safe_load(interpolate(path.read_text(), env))


@pytest.fixture(scope="module", params=[COMPOSE, HOST_COMPOSE], ids=["bridge", "host"])
def compose_file(request: pytest.FixtureRequest) -> Path:
    return request.param


@pytest.fixture(scope="module")
def compose(compose_file: Path) -> dict[str, Any]:
    return load_compose(compose_file)


@pytest.fixture(scope="module")
def services(compose: dict[str, Any]) -> dict[str, dict[str, Any]]:
    return compose["services"]


@pytest.fixture(scope="module")
def router_endpoint(compose_file: Path) -> str:
    return ROUTERS[compose_file.name]


def _dockerfile_instr(name: str) -> list[str]:
    """Arguments of every ``name`` instruction of the Dockerfile (continuation lines joined)."""
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    return [line.split(None, 1)[1].strip() for line in text.splitlines()
            if line.strip() and not line.lstrip().startswith("#") and line.split(None, 1)[0].upper() == name]


def _image_entrypoint() -> list[str]:
    (ep,) = _dockerfile_instr("ENTRYPOINT")
    return json.loads(ep)


def _workdir() -> str:
    return _dockerfile_instr("WORKDIR")[-1]


def _fake_bin(tmp: Path) -> Path:
    """A directory with a ``lesc`` that prints its argv as JSON and a ``hostname`` that reads $FAKE_HOSTNAME."""
    bindir = tmp / "bin"
    bindir.mkdir(exist_ok=True)
    lesc = bindir / "lesc"
    lesc.write_text(f"#!/bin/sh\nexec {shlex.quote(sys.executable)} -c "
                    "'import json, sys; print(json.dumps(sys.argv[1:]))' \"$@\"\n")
    host = bindir / "hostname"
    host.write_text('#!/bin/sh\necho "$FAKE_HOSTNAME"\n')
    for f in (lesc, host):
        f.chmod(0o755)
    return bindir


def container_argv(svc: dict[str, Any], tmp: Path, hostname: str = "3f2a9c1d0b7e",
                   env: dict[str, str] | None = None) -> list[str]:
    """The argv (after ``lesc``) the service's container runs."""
    entrypoint = svc.get("entrypoint", _image_entrypoint())
    if isinstance(entrypoint, str):
        entrypoint = shlex.split(entrypoint)
    command = svc.get("command", [])
    if isinstance(command, str):
        command = shlex.split(command)
    if entrypoint == ["lesc"]:
        return command
    assert entrypoint[:2] == ["/bin/sh", "-c"], f"unexpected entrypoint {entrypoint}"
    bindir = _fake_bin(tmp)
    run_env = {"PATH": f"{bindir}:{os.environ['PATH']}", "FAKE_HOSTNAME": hostname, **(env or {})}
    script, *args = command
    out = subprocess.run(["/bin/sh", "-c", script, "sh", *args], env=run_env, capture_output=True, text=True,
                         timeout=30, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def parse_cli(argv: list[str]) -> tuple[str, dict[str, Any]]:
    """Parse ``lesc <argv>`` with the real CLI (no execution); UsageError on unknown roles or options."""
    group = typer.main.get_command(cli.app)
    ctx = group.make_context("lesc", list(argv), resilient_parsing=False)
    name = argv[0]
    cmd = group.get_command(ctx, name)
    assert cmd is not None, f"no such command: lesc {name}"
    sub = cmd.make_context(name, list(argv[1:]), parent=ctx, resilient_parsing=False)
    return name, dict(sub.params)


def _value(argv: list[str], flag: str) -> str:
    return argv[argv.index(flag) + 1]


def _normalise(argv: list[str]) -> list[str]:
    """Blank the --config value (compose: the config baked into the image; lesc train: run_dir/config.yaml)."""
    out = list(argv)
    if "--config" in out:
        out[out.index("--config") + 1] = "<config>"
    return out


# ---------------------------------------------------------------------------------------------- compose
def test_services_and_image(services: dict[str, dict[str, Any]]) -> None:
    """Every role runs the one image deploy/build-image.sh makes (compose builds nothing itself)."""
    assert set(ROLES) <= set(services)
    script = (ROOT / "deploy" / "build-image.sh").read_text()
    default_tag = re.search(r'TAG="([^"]+)"', script).group(1)
    for name in ROLES:
        assert services[name]["image"] == default_tag, name
        assert "build" not in services[name], name


def test_every_command_parses_against_the_cli(services: dict[str, dict[str, Any]], router_endpoint: str,
                                              tmp_path: Path) -> None:
    for name, role in ROLES.items():
        argv = container_argv(services[name], tmp_path)
        got, params = parse_cli(argv)
        assert got == role, f"{name} runs lesc {got}, expected lesc {role}"
        if role != "router":
            assert params["connect"] == router_endpoint, name
            assert params["run_dir"] is not None and params["config"] is not None, name
    _, params = parse_cli(container_argv(services["evaluator"], tmp_path))
    assert params["eval_"] is True
    _, params = parse_cli(container_argv(services["actor"], tmp_path))
    assert params["eval_"] is False


def test_a_bad_flag_is_rejected_by_the_parser() -> None:
    with pytest.raises(Exception, match="No such option"):
        parse_cli(["actor", "--connect", ROUTER, "--actor", "1"])
    with pytest.raises(Exception, match="(?i)no such command"):
        parse_cli(["evaluator", "--connect", ROUTER])


def test_commands_match_role_argv(services: dict[str, dict[str, Any]], router_endpoint: str, tmp_path: Path) -> None:
    """Same argv as ``lesc train`` gives its subprocesses, modulo endpoint, run dir and config path."""
    ROUTER = router_endpoint  # noqa: N806 - the endpoint this file's clients use
    argvs = {name: container_argv(services[name], tmp_path) for name in ROLES}
    run_dir = Path(_value(argvs["learner"], "--run-dir"))
    strip = 3  # [sys.executable, "-m", "services.cli"]
    actor_id = _value(argvs["actor"], "--actor-id")
    expected = {
        "router": role_argv("router", _value(argvs["router"], "--listen"), run_dir)[strip:],
        "learner": role_argv("learner", ROUTER, run_dir, ["--resume", "latest", "--save-buffer"])[strip:],
        "planner": role_argv("planner", ROUTER, run_dir)[strip:],
        "actor": role_argv("actor", ROUTER, run_dir, ["--actor-id", actor_id])[strip:],
        "evaluator": role_argv("actor", ROUTER, run_dir, ["--actor-id", "0", "--eval"])[strip:],
    }
    for name in ROLES:
        assert _normalise(argvs[name]) == _normalise(expected[name]), name
    # lesc train's own evaluator line, so a change there shows up here
    assert role_argv("actor", ROUTER, run_dir, ["--actor-id", "0", "--eval"])[:3] == [sys.executable, "-m",
                                                                                    "services.cli"]


def test_router_listens_where_clients_connect(tmp_path: Path) -> None:
    """issue 35: the bridge file publishes the router on the host's loopback only unless told otherwise; the host
    file publishes nothing (an engine refuses ports beside network_mode: host) and listens on the loopback."""
    bridge = load_compose(COMPOSE)["services"]
    listen = _value(container_argv(bridge["router"], tmp_path), "--listen")
    assert listen == "tcp/0.0.0.0:7447"  # all interfaces inside the container's own network
    assert ROUTER.rsplit(":", 1)[1] == listen.rsplit(":", 1)[1]
    assert bridge["router"]["ports"] == ["127.0.0.1:7447:7447"]
    exposed = load_compose(COMPOSE, {"LESC_ROUTER_BIND": "0.0.0.0"})["services"]["router"]
    assert exposed["ports"] == ["0.0.0.0:7447:7447"]
    moved = load_compose(COMPOSE, {"LESC_PORT": "7500"})["services"]  # another host port; inside, still 7447
    assert moved["router"]["ports"] == ["127.0.0.1:7500:7447"]
    assert _value(container_argv(moved["learner"], tmp_path), "--connect") == ROUTER
    assert all("network_mode" not in svc for svc in bridge.values())
    for env, endpoint in (({}, "tcp/127.0.0.1:7447"), ({"LESC_PORT": "7500"}, "tcp/127.0.0.1:7500")):
        host = load_compose(HOST_COMPOSE, env)["services"]
        assert all(svc["network_mode"] == "host" and "ports" not in svc for svc in host.values())
        assert _value(container_argv(host["router"], tmp_path), "--listen") == endpoint
        for name in ROLES:
            if name != "router":
                assert _value(container_argv(host[name], tmp_path), "--connect") == endpoint, name
    for path in (COMPOSE, HOST_COMPOSE):  # mTLS (lesc auth init --tls): every endpoint on tls/
        tls = load_compose(path, {"LESC_SCHEME": "tls"})["services"]
        assert _value(container_argv(tls["router"], tmp_path), "--listen").startswith("tls/")
        assert _value(container_argv(tls["learner"], tmp_path), "--connect").startswith("tls/")
    host_exposed = load_compose(HOST_COMPOSE, {"LESC_LISTEN_HOST": "0.0.0.0"})["services"]["router"]
    assert _value(container_argv(host_exposed, tmp_path), "--listen") == "tcp/0.0.0.0:7447"


def test_the_two_files_run_the_same_cluster(tmp_path: Path) -> None:
    """The host file is the bridge file on another network: the same services, commands (but the endpoints),
    volumes, environment and restart policies."""
    bridge, host = load_compose(COMPOSE), load_compose(HOST_COMPOSE)
    assert set(bridge["services"]) == set(host["services"]) and bridge["volumes"] == host["volumes"]
    for name in bridge["services"]:
        a, b = bridge["services"][name], host["services"][name]
        argv_a, argv_b = container_argv(a, tmp_path), container_argv(b, tmp_path)
        for flag in ("--connect", "--listen"):
            if flag in argv_a:
                argv_a[argv_a.index(flag) + 1] = argv_b[argv_b.index(flag) + 1] = "<endpoint>"
        assert argv_a == argv_b, name
        for key in ("volumes", "environment", "restart", "image", "deploy"):
            assert a.get(key) == b.get(key), (name, key)


def test_run_dir_and_config(compose: dict[str, Any], services: dict[str, dict[str, Any]], tmp_path: Path) -> None:
    from services.run.runio import build_config

    assert "runs" in compose["volumes"]
    configs_mount = "./deploy/configs:/app/deploy/configs:ro"  # the repository's configs, over the image's copy
    run_dirs, configs = set(), set()
    for name, role in ROLES.items():
        if role == "router":
            continue
        svc = services[name]
        mounts = {str(v).split(":")[1]: str(v).split(":")[0] for v in svc["volumes"]}
        assert mounts.get("/runs") == "runs", f"{name} does not mount the named volume runs on /runs"
        assert configs_mount in svc["volumes"], name
        argv = container_argv(svc, tmp_path)
        run_dirs.add(_value(argv, "--run-dir"))
        configs.add(_value(argv, "--config"))
    assert len(run_dirs) == 1 and len(configs) == 1, "every role must share one run dir and one config"
    (run_dir,) = run_dirs
    (config,) = configs
    assert run_dir.startswith("/runs/")
    # The image copies deploy/ to WORKDIR/deploy: map the container path back into the repository.
    workdir = _workdir().rstrip("/") + "/"
    assert config.startswith(workdir)
    assert "project/ /app/" in _dockerfile_instr("COPY") and _workdir() == "/app"  # project/ holds deploy/
    cfg = build_config(ROOT / config[len(workdir):], None)
    assert cfg.run == Path(run_dir).name, "run id (key prefix lesc/<run>/) should name the run dir, as lesc train"
    assert cfg.algo != "flat", "a flat-sac config runs no planner (lesc train skips it)"


def test_restart_policies(services: dict[str, dict[str, Any]]) -> None:
    for name in ("actor", "evaluator", "planner", "learner"):
        assert str(services[name].get("restart", "")).startswith("on-failure"), name
    assert services["router"].get("restart") in ("always", "unless-stopped", "on-failure")


def test_actor_ids_are_unique_per_container_and_stable(services: dict[str, dict[str, Any]], tmp_path: Path) -> None:
    """issue 35: the product picks a replica's id (``--actor-id auto``: the CRC-32 of the container id, which the
    engine's mounts name under either network), not a shell line in the compose file."""
    from services.run.actor_id import resolve_actor_id

    actor = services["actor"]
    assert _value(container_argv(actor, tmp_path), "--actor-id") == "auto"

    def in_container(cid: str) -> Path:
        f = tmp_path / f"mountinfo-{cid[:4]}"
        f.write_text(f"612 598 0:52 / / rw,relatime - overlay overlay rw\n"
                     f"640 612 254:1 /var/lib/docker/containers/{cid}/hostname /etc/hostname rw - ext4 /dev/vda1\n")
        return f

    cids = [f"{i:x}" * 64 for i in (3, 9, 13)]
    ids = [resolve_actor_id("auto", in_container(c[:64])) for c in cids]
    assert len(set(ids)) == len(ids), "scaled replicas would share an actor id"
    assert resolve_actor_id("auto", in_container(cids[0][:64])) == ids[0], "a restarted container keeps its id"
    assert resolve_actor_id("7") == 7
    bare = tmp_path / "mountinfo-host"
    bare.write_text("22 1 254:1 / / rw,relatime - ext4 /dev/vda1 rw\n")
    for bad, match in (("auto", "no container id"), ("-1", ">= 0"), ("two", "integer")):
        with pytest.raises(ValueError, match=match):
            resolve_actor_id(bad, bare)
    # scalable: no fixed container_name (it would forbid --scale), no host port
    assert "container_name" not in actor and "ports" not in actor


def test_actor_id_auto_outside_a_container_is_a_clear_error() -> None:
    r = subprocess.run([sys.executable, "-m", "services.cli", "actor", "--actor-id", "auto"], cwd=ROOT,
                       capture_output=True, text=True, timeout=60, env={**os.environ, "COLUMNS": "200"})
    if "/containers/" in Path("/proc/self/mountinfo").read_text():
        pytest.skip("this test runs in a container")
    assert r.returncode == 2 and "--actor-id K" in " ".join(r.stdout.split()), r.stdout + r.stderr


def compose_command() -> list[str] | None:
    """``docker compose`` (the v2 plugin) or ``docker-compose`` (v1, Debian's package), whichever answers."""
    for cmd in (["docker", "compose"], ["docker-compose"]):
        if shutil.which(cmd[0]) and subprocess.run([*cmd, "version"], capture_output=True).returncode == 0:
            return cmd
    return None


def test_docker_compose_config_parses(compose_file: Path) -> None:
    cmd = compose_command()
    if cmd is None:
        pytest.skip("neither docker compose nor docker-compose installed")
    out = subprocess.run([*cmd, "-f", str(compose_file), "config", "--quiet"], capture_output=True, text=True,
                         cwd=ROOT)
    assert out.returncode == 0, out.stderr


# ---------------------------------------------------------------------------------------------- image
def test_dockerfile() -> None:
    froms = _dockerfile_instr("FROM")
    assert froms == ["${BASE} AS deps", "${BASE}"], "a deps stage and a final stage, both on the chosen base"
    assert _image_entrypoint() == ["lesc"]
    runs = _dockerfile_instr("RUN")
    torch_i = next(i for i, r in enumerate(runs) if "torch==2.13.0" in r)
    # the given wheels only (never PyPI's CUDA build), else the official CPU index
    assert "--no-index" in runs[torch_i] and "--index-url https://download.pytorch.org/whl/cpu" in runs[torch_i]
    deps_i = next(i for i, r in enumerate(runs) if "-r /tmp/requirements.txt" in r)
    install_i = next(i for i, r in enumerate(runs) if re.search(r"pip install [^&]*--no-deps[^&]* \.(\s|$)", r))
    assert torch_i < deps_i < install_i, "torch, then the dependencies, then the project (its own layer)"
    # only the finished venv leaves the deps stage: no wheels or build CA in the image
    assert "--from=deps /opt/lesc /opt/lesc" in _dockerfile_instr("COPY")
    scripts = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["scripts"]
    assert scripts["lesc"] == "services.cli:app"
    deps = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]["dependencies"]
    assert "torch==2.13.0" in deps
    copied = {c.split()[0] for c in _dockerfile_instr("COPY")}
    assert {"wheels/", "project/"} <= copied
    # build-image.sh stages what project/ holds: the package, its readme, deploy/ and configs/
    script = (ROOT / "deploy" / "build-image.sh").read_text()
    staged = re.search(r"cp -r ([^\n]*) \"\$ctx/project/\"", script).group(1).split()
    assert {"pyproject.toml", "README.md", "lesc_core", "services", "deploy", "configs"} <= set(staged)


# ---------------------------------------------------------------------------------------------- zenoh
def _strip_comments(text: str) -> str:
    return "\n".join(line for line in text.splitlines() if not line.lstrip().startswith("//"))


ZENOH_KEYS = ["mode", "connect/endpoints", "connect/timeout_ms", "listen/endpoints", "scouting/multicast/enabled",
              "transport/shared_memory/enabled"]


@pytest.mark.parametrize(("name", "mode"), [("zenoh-router.json5", "router"), ("zenoh-client.json5", "client")])
def test_zenoh_config_files_match_zenoh_config(name: str, mode: str) -> None:
    import zenoh

    from services.transport.zenoh_transport import zenoh_config

    path = ROOT / "deploy" / name
    data = json.loads(_strip_comments(path.read_text()))  # strict JSON once the // lines go
    assert data["mode"] == mode
    assert data["scouting"]["multicast"]["enabled"] is False
    assert data["transport"]["shared_memory"]["enabled"] is False
    if mode == "client":
        built = zenoh_config("client", connect=data["connect"]["endpoints"])
        assert data["connect"] == {"endpoints": [ROUTER], "timeout_ms": -1}
    else:
        built = zenoh_config("router", listen=data["listen"]["endpoints"])
    from_file = zenoh.Config.from_file(str(path))
    for key in ZENOH_KEYS:
        assert json.loads(from_file.get_json(key)) == json.loads(built.get_json(key)), key


def test_every_role_authenticates_as_its_own_user(services: dict[str, dict[str, Any]]) -> None:
    """issue 10: compose uses the files of `lesc auth init deploy/secrets --mount /secrets` by default."""
    from services.transport.zenoh_auth import ROLES

    want = {"router": "router", "learner": "learner", "planner": "planner", "actor": "actor",
            "evaluator": "evaluator"}
    for name, user in want.items():
        svc = services[name]
        assert svc["environment"]["LESC_ZENOH_CONFIG"] == f"/secrets/{user}.json5", name
        assert "./deploy/secrets:/secrets:ro" in svc["volumes"], name
        assert user == "router" or user in ROLES


def test_every_data_file_the_code_loads_is_in_the_package() -> None:
    """The image installs the project with ``pip install .``: a data file outside ``package-data`` is missing there
    (the Foxglove schemas were, under a package name that is no directory, and every actor container crashed)."""
    data = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]["package-data"]
    for package, patterns in data.items():
        where = ROOT.joinpath(*package.split("."))
        assert (where / "__init__.py").exists(), f"package-data names {package!r}, which is no package"
        for pattern in patterns:
            assert list(where.glob(pattern)), f"{package}: {pattern!r} matches nothing"
    from services.recording.foxglove_scene import SCHEMA_DIR, TOPIC_SCHEMAS

    recording = ROOT / "services" / "recording"
    packaged = {f.resolve() for pattern in data["services.recording"] for f in recording.glob(pattern)}
    for name in TOPIC_SCHEMAS.values():
        assert (SCHEMA_DIR / f"{name}.json").resolve() in packaged, name
