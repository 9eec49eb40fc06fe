"""Configuration (docs/algorithm.md §3.13, §3.14, §5.15): task defaults, presets, ``--set`` parsing, config
files, readable errors, ``config_hash`` and the CLI's exit status on a bad config."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import yaml
from typer.testing import CliRunner

from lesc_core.config import PRESETS, TASK_DEFAULTS, ConfigError, RunConfig, parse_override, resolve_config
from services.cli import app
from services.run.runio import build_config, load_config_file, read_run_config, write_config


# --------------------------------------------------------------------------- defaults and presets
@pytest.mark.parametrize(
    ("env", "c", "n_cov", "T", "budget"),
    [
        ("lesc/PointMaze-v0", 20, 20, 500, 1_000_000),
        ("lesc/AntMaze-v0", 20, 100, 500, 1_000_000),  # R9: n_cov 100 on Ant Maze U (R2: 40 on the others)
        ("lesc/AntPush-v0", 20, 40, 500, 1_000_000),
        ("lesc/AntMazeImages-v0", 20, 40, 500, 1_000_000),
        ("lesc/AntMazeW-v0", 50, 40, 500, 3_000_000),
        ("lesc/AntFourRooms-v0", 50, 60, 1000, 3_000_000),
    ],
)
def test_task_defaults(env: str, c: int, n_cov: int, T: int, budget: int) -> None:
    cfg = resolve_config({}, [], env=env)
    assert (cfg.task.c, cfg.task.n_cov, cfg.task.r_g) == (c, n_cov, 20.0)
    assert cfg.horizon() == T
    assert cfg.max_env_steps == budget
    assert cfg.phi.lam_switch_episodes == (1000 if env == "lesc/AntMazeImages-v0" else 500)
    ant = env != "lesc/PointMaze-v0"  # R2: δ and τ fit φ's scale on the Ant
    assert (cfg.value.delta, cfg.plan.tau) == ((3.0, 63.0) if ant else (1.0, 38.0))
    # a task default still yields to the user
    over = resolve_config({}, ["task.c=10", "env_kwargs.max_episode_steps=77"], env=env, max_env_steps=50_000)
    assert (over.task.c, over.task.n_cov, over.horizon(), over.max_env_steps) == (10, n_cov, 77, 50_000)
    assert len(TASK_DEFAULTS) == 6  # every registered id is covered by this table


def test_revised_defaults_and_their_old_options() -> None:
    """docs/algorithm.md revisions R1, R3, R5: the new defaults, and the old behaviour one --set away."""
    cfg = resolve_config({}, [])
    assert cfg.novelty.form == "mean" and cfg.phi.lam_early == cfg.phi.lam_late == 0.1 and cfg.phi.align_on_commit
    assert cfg.utd.profile == "paper" and cfg.utd.low == 1.0
    old = resolve_config({}, ["novelty.form=sum", "phi.lam_early=0.001", "phi.align_on_commit=false",
                              "utd.profile=default"])
    assert (old.novelty.form, old.phi.lam_early, old.phi.align_on_commit, old.utd.low) == ("sum", 0.001, False, 0.4)
    assert resolve_config({}, ["utd.profile=default", "utd.low=0.7"]).utd.low == 0.7


def test_budget_is_hard_pretraining_is_cut_or_refused() -> None:
    """R7: pretraining may take at most half of max_env_steps; less than two episodes is refused."""
    notes: list[str] = []
    cfg = resolve_config({}, [], warn=notes.append, max_env_steps=3000)
    assert cfg.pretrain.episodes == 3 and len(notes) == 1 and "cut to 3 episodes" in notes[0]
    notes.clear()
    assert resolve_config({}, [], warn=notes.append).pretrain.episodes == 200 and not notes
    with pytest.raises(ConfigError, match="less than two episodes"):
        resolve_config({}, [], warn=notes.append, max_env_steps=900)
    assert resolve_config({}, ["pretrain.episodes=0"], max_env_steps=900).pretrain.episodes == 0


def test_paper_defaults() -> None:
    cfg = resolve_config({}, [])
    assert cfg.env == "lesc/PointMaze-v0" and cfg.preset == "lesc" and cfg.algo == "lesc"
    assert cfg.high.hidden == (256, 256) and cfg.high.lr == 3e-4 and cfg.high.batch_size == 128
    assert cfg.high.auto_entropy is False and cfg.high.fixed_alpha == 0.2 and cfg.high.action_scale == 20.0
    assert cfg.low.auto_entropy is True and cfg.gamma == 0.99 and cfg.buffer_transitions == 1_000_000
    assert cfg.phi.hidden == (100, 100) and cfg.phi.lr == 1e-4 and cfg.phi.round_interval == 100
    assert cfg.phi.steps_per_round == 50_000 and cfg.phi.round0_steps == 50_000
    assert cfg.plan.tau == 38.0 and cfg.plan.pool_episodes == 400 and cfg.plan.min_pool_episodes == 10
    assert cfg.explore.p_mode == "adaptive" and cfg.explore.p_window == 50 and cfg.explore.p_fixed == 0.7
    assert cfg.explore.hl_warmup_episodes == 300 and cfg.pretrain.episodes == 200
    assert cfg.value.pretrain_steps == 20_000 and cfg.value.catchup_steps == 5_000 and cfg.value.utd == 0.5
    assert cfg.utd.low == 1.0 and cfg.utd.rate_slack == 5000  # R5: the paper profile
    assert cfg.eval.every == 25_000 and cfg.eval.episodes == 10
    assert cfg.system.batch_steps == 100 and cfg.system.planner_timeout_s == 0.25


def test_paper_utd_profile() -> None:
    assert resolve_config({}, ["utd.profile=paper"]).utd.low == 1.0
    assert resolve_config({}, ["utd.profile=paper", "utd.low=0.7"]).utd.low == 0.7
    assert resolve_config({"utd": {"profile": "paper"}}, []).utd.low == 1.0


@pytest.mark.parametrize(
    ("preset", "algo", "p_mode", "alpha_mode", "fixed_alpha"),
    [
        ("lesc", "lesc", "adaptive", "state", None),
        ("fixed-alpha-0.5", "lesc", "adaptive", "fixed", 0.5),
        ("novelty-only", "lesc", "adaptive", "fixed", 1.0),
        ("prospect-only", "lesc", "adaptive", "fixed", 0.0),
        ("no-explore", "lesc", "off", "state", None),
        ("flat-sac", "flat", "off", "state", None),
    ],
)
def test_presets(preset: str, algo: str, p_mode: str, alpha_mode: str, fixed_alpha: float | None) -> None:
    cfg = resolve_config({}, [], preset=preset, env="lesc/AntFourRooms-v0")
    assert cfg.preset == preset and cfg.algo == algo
    assert cfg.explore.p_mode == p_mode and cfg.explore.alpha_mode == alpha_mode
    if fixed_alpha is not None:
        assert cfg.explore.fixed_alpha == fixed_alpha
    assert (cfg.task.c, cfg.task.n_cov) == (50, 60)  # presets leave the task alone
    # a preset yields to --set and to the config file
    assert resolve_config({}, ["explore.fixed_alpha=0.25"], preset=preset).explore.fixed_alpha == 0.25
    assert resolve_config({"explore": {"p_mode": "fixed"}}, [], preset=preset).explore.p_mode == "fixed"
    assert resolve_config({"preset": preset}, []).algo == algo  # the preset can come from a file
    assert set(PRESETS) == {"lesc", "fixed-alpha-0.5", "novelty-only", "prospect-only", "no-explore", "flat-sac"}


# --------------------------------------------------------------------------- --set parsing
@pytest.mark.parametrize(
    ("item", "expected"),
    [
        ("low.lr=0.001", {"low": {"lr": 0.001}}),
        ("seed=7", {"seed": 7}),
        ("gamma=0.95", {"gamma": 0.95}),
        ("utd.rate_limit=false", {"utd": {"rate_limit": False}}),
        ("utd.rate_limit=true", {"utd": {"rate_limit": True}}),
        ("low.hidden=[64, 32]", {"low": {"hidden": [64, 32]}}),
        ("env_kwargs.max_episode_steps=50", {"env_kwargs": {"max_episode_steps": 50}}),
        ("run=my-run", {"run": "my-run"}),
        ("a.b.c=x=y", {"a": {"b": {"c": "x=y"}}}),
        ("run=", {"run": ""}),
    ],
)
def test_parse_override(item: str, expected: dict) -> None:
    assert parse_override(item) == expected


def test_set_values_reach_the_model() -> None:
    cfg = resolve_config({}, ["low.lr=1e-3", "utd.rate_limit=false", "low.hidden=[64,32]", "seed=3",
                              "task.r_g=15", "explore.p_mode=fixed", "explore.p_fixed=1", "torch_threads=2",
                              "env_kwargs.max_episode_steps=50", "value.hidden=[8]"])
    assert cfg.low.lr == pytest.approx(1e-3) and isinstance(cfg.low.lr, float)
    assert cfg.utd.rate_limit is False
    assert cfg.low.hidden == (64, 32) and cfg.value.hidden == (8,)
    assert cfg.seed == 3 and cfg.task.r_g == 15.0 and cfg.torch_threads == 2
    assert cfg.explore.p_mode == "fixed" and cfg.explore.p_fixed == 1.0
    assert cfg.horizon() == 50
    # later items win; top-level keywords are overridden by --set, and None keywords are ignored
    cfg = resolve_config({}, ["seed=1", "seed=2"], seed=9, env=None, preset=None)
    assert cfg.seed == 2 and cfg.env == "lesc/PointMaze-v0" and cfg.preset == "lesc"


# --------------------------------------------------------------------------- config files
def _write(path: Path, fmt: str, data: dict) -> Path:
    if fmt == "json":
        path.write_text(json.dumps(data))
    elif fmt == "yaml":
        path.write_text(yaml.safe_dump(data))
    else:
        path.write_text(
            'env = "lesc/AntMazeW-v0"\npreset = "novelty-only"\nseed = 11\n\n'
            "[low]\nlr = 0.0005\nhidden = [32, 32]\n\n[utd]\nrate_limit = false\n\n"
            "[env_kwargs]\nmax_episode_steps = 60\n"
        )
    return path


@pytest.mark.parametrize("fmt", ["json", "yaml", "toml"])
def test_config_files(tmp_path: Path, fmt: str) -> None:
    data = {"env": "lesc/AntMazeW-v0", "preset": "novelty-only", "seed": 11,
            "low": {"lr": 0.0005, "hidden": [32, 32]}, "utd": {"rate_limit": False},
            "env_kwargs": {"max_episode_steps": 60}}
    path = _write(tmp_path / f"cfg.{fmt}", fmt, data)
    cfg = build_config(path, None)
    assert cfg.env == "lesc/AntMazeW-v0" and cfg.preset == "novelty-only" and cfg.seed == 11
    assert cfg.low.lr == 0.0005 and cfg.low.hidden == (32, 32) and cfg.utd.rate_limit is False
    assert cfg.horizon() == 60
    assert (cfg.task.c, cfg.task.n_cov) == (50, 40)  # W defaults under the file
    assert cfg.explore.fixed_alpha == 1.0  # the preset applied
    # precedence: --set over the file over the preset; top-level keywords over the file
    cfg = build_config(path, ["low.lr=0.002", "explore.fixed_alpha=0.3"], seed=5)
    assert cfg.low.lr == 0.002 and cfg.explore.fixed_alpha == 0.3 and cfg.seed == 5
    assert cfg.low.hidden == (32, 32)
    # the three formats resolve to the same configuration
    assert build_config(path, None).config_hash() == resolve_config(data, []).config_hash()


def test_written_config_reads_back(tmp_path: Path) -> None:
    cfg = resolve_config({}, ["low.hidden=[16,16]", "env_kwargs.max_episode_steps=40"], env="lesc/AntPush-v0")
    write_config(tmp_path, cfg)
    written = yaml.safe_load((tmp_path / "config.yaml").read_text())
    assert written["config_hash"] == cfg.config_hash()
    assert read_run_config(tmp_path) == cfg
    # config.yaml is a valid --config input (its derived config_hash is dropped)
    assert build_config(tmp_path / "config.yaml", None) == cfg
    assert "config_hash" not in load_config_file(tmp_path / "config.yaml")


@pytest.mark.parametrize(
    ("name", "text", "needle"),
    [("bad.json", "{not json", "cannot read"), ("bad.yaml", "a: [1, 2", "cannot read"),
     ("bad.toml", "x = = 1", "cannot read"), ("list.yaml", "- 1\n- 2\n", "mapping"),
     ("missing.yaml", None, "cannot read")],
)
def test_bad_config_files(tmp_path: Path, name: str, text: str | None, needle: str) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(ConfigError, match=needle) as info:
        build_config(path, None)
    assert name in str(info.value)


def test_unknown_key_in_file(tmp_path: Path) -> None:
    path = _write(tmp_path / "cfg.json", "json", {"low": {"learning_rate": 1e-3}})
    with pytest.raises(ConfigError, match=r"low\.learning_rate"):
        build_config(path, None)


# --------------------------------------------------------------------------- errors
@pytest.mark.parametrize(
    ("items", "key", "why"),
    [
        (["low.lrr=1"], "low.lrr", "Extra inputs"),
        (["bogus=1"], "bogus", "Extra inputs"),
        (["low.lr=-1"], "low.lr", "greater than 0"),
        (["low.lr=abc"], "low.lr", "number"),
        (["low.hidden=abc"], "low.hidden", "tuple"),
        (["utd.rate_limit=maybe"], "utd.rate_limit", "boolean"),
        (["explore.p_mode=sometimes"], "explore.p_mode", "adaptive"),
        (["explore.p_fixed=1.5"], "explore.p_fixed", "less than or equal"),
        (["gamma=1"], "gamma", "less than 1"),
        (["system.batch_steps=101"], "system.batch_steps", "less than or equal to 100"),
        (["buffer_transitions=10"], "buffer_transitions", "greater than or equal"),
        (["task=3"], "task", "dictionary"),
        (["run=a/b"], "run", "A-Za-z0-9"),
    ],
)
def test_bad_values_name_the_key(items: list[str], key: str, why: str) -> None:
    with pytest.raises(ConfigError) as info:
        resolve_config({}, items)
    msg = str(info.value)
    assert msg.startswith("invalid configuration")
    assert key in msg and why in msg


def test_several_errors_are_all_reported() -> None:
    with pytest.raises(ConfigError) as info:
        resolve_config({}, ["low.lr=-1", "high.batch_size=0"])
    assert "low.lr" in str(info.value) and "high.batch_size" in str(info.value)


@pytest.mark.parametrize(
    ("kw", "needle"),
    [({"preset": "nope"}, "unknown preset 'nope'"), ({"env": "lesc/Nope-v0"}, "unknown env 'lesc/Nope-v0'"),
     ({"env": "PointMaze-v0"}, "unknown env")],
)
def test_unknown_preset_or_env(kw: dict, needle: str) -> None:
    with pytest.raises(ConfigError, match=needle) as info:
        resolve_config({}, [], **kw)
    assert "lesc/PointMaze-v0" in str(info.value) or "flat-sac" in str(info.value)  # lists the choices


def test_set_without_equals() -> None:
    with pytest.raises(ConfigError, match="key=value"):
        resolve_config({}, ["low.lr"])


# --------------------------------------------------------------------------- config_hash
def test_config_hash() -> None:
    a = resolve_config({}, ["low.lr=0.001"], env="lesc/AntMaze-v0", seed=1)
    b = resolve_config({"low": {"lr": 0.001}, "seed": 1, "env": "lesc/AntMaze-v0"}, [])
    h = a.config_hash()
    assert len(h) == 12 and int(h, 16) >= 0
    assert h == b.config_hash() == a.config_hash()  # stable, and independent of how it was spelled
    assert RunConfig.model_validate(a.model_dump()).config_hash() == h
    assert resolve_config({}, ["low.lr=0.002"], env="lesc/AntMaze-v0", seed=1).config_hash() != h
    assert resolve_config({}, ["low.lr=0.001"], env="lesc/AntMaze-v0", seed=2).config_hash() != h
    assert resolve_config({}, ["low.lr=0.001"], env="lesc/AntMaze-v0", seed=1,
                          preset="no-explore").config_hash() != h
    assert resolve_config({}, [], env="lesc/AntMaze-v0").config_hash() != resolve_config(
        {}, [], env="lesc/AntPush-v0").config_hash()


# --------------------------------------------------------------------------- CLI
@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["--set", "low.lr=-1"], "low.lr"),
        (["--set", "nosuch.key=1"], "nosuch"),
        (["--preset", "nope"], "unknown preset"),
        (["--env", "lesc/Nope-v0"], "unknown env"),
    ],
)
def test_cli_bad_config_exits_2(tmp_path: Path, args: list[str], needle: str) -> None:
    run_dir = tmp_path / "run"
    result = CliRunner().invoke(app, ["train", "--serial", "--run-dir", str(run_dir), "--no-progress", *args])
    assert result.exit_code == 2, result.output
    out = " ".join(result.output.split())  # rich may wrap
    assert "error" in out and needle in out
    assert "Traceback" not in result.output
    assert not run_dir.exists()  # it failed before doing anything


def test_cli_bad_config_file_exits_2(tmp_path: Path) -> None:
    path = tmp_path / "cfg.yaml"
    path.write_text("- not a mapping\n")
    result = CliRunner().invoke(app, ["train", "--serial", "--config", str(path), "--run-dir", str(tmp_path / "r")])
    assert result.exit_code == 2, result.output
    assert "mapping" in " ".join(result.output.split())
