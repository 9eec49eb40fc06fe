"""The ``lesc`` command line (typer). Each command is a thin wrapper over ``services`` functions. (Past 400
lines: one short command per role and tool, with their options; splitting them would scatter the CLI.)"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Iterable
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer
from rich.console import Console

from lesc_core.config import ConfigError, RunConfig, settings_advice

app = typer.Typer(add_completion=False, no_args_is_help=True, help="LESC: landmark-guided active exploration for HRL.")
console = Console()

ConfigOpt = Annotated[Path | None, typer.Option("--config", "-c", help="JSON / YAML / TOML config file.")]
SetOpt = Annotated[list[str] | None, typer.Option("--set", help="Override a config key: a.b=value (repeatable).")]
EnvOpt = Annotated[str | None, typer.Option("--env", help="Environment id, e.g. lesc/PointMaze-v0.")]
PresetOpt = Annotated[str | None, typer.Option("--preset", help="lesc | fixed-alpha-0.5 | novelty-only | "
                                                               "prospect-only | no-explore | flat-sac")]
StepsOpt = Annotated[int | None, typer.Option("--max-env-steps", help="Env-step budget.")]
SeedOpt = Annotated[int | None, typer.Option("--seed", help="Random seed.")]
RunDirOpt = Annotated[Path | None, typer.Option("--run-dir", help="Run directory (default runs/<run>).")]


def _config(config: Path | None, overrides: list[str] | None, **top: object) -> RunConfig:
    from services.run.runio import build_config

    try:
        return build_config(config, overrides, warn=lambda m: console.print(f"[yellow]warning:[/yellow] {m}"),
                            **top)
    except ConfigError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None


@app.command()
def train(
    env: EnvOpt = None,
    preset: PresetOpt = None,
    max_env_steps: StepsOpt = None,
    seed: SeedOpt = None,
    run_dir: RunDirOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None,
    serial: Annotated[bool, typer.Option("--serial", help="Run every role in this one process.")] = False,
    actors: Annotated[int, typer.Option("--actors", min=1, help="Number of actor processes.")] = 2,
    router: Annotated[str | None, typer.Option("--router", help="Router endpoint tcp/127.0.0.1:PORT "
                                                                "(default: a free port).")] = None,
    resume: Annotated[str | None, typer.Option("--resume", help="latest or a checkpoint directory.")] = None,
    save_buffer: Annotated[bool | None, typer.Option(
        "--save-buffer/--no-save-buffer", help="Also checkpoint the replay (.npz), so that --resume goes on with it. "
                                               "Default: on for a cluster, off with --serial.")] = None,
    eval_episodes: Annotated[int | None, typer.Option("--eval-episodes", min=1)] = None,
    progress: Annotated[bool, typer.Option("--progress/--no-progress")] = True,
    fresh: Annotated[bool, typer.Option("--fresh", help="Start over in a run dir that holds checkpoints "
                                                        "(they move to previous-N/).")] = False,
    force: Annotated[bool, typer.Option("--force", help="Resume even if the configuration changed.")] = False,
    zenoh_config_dir: Annotated[Path | None, typer.Option(
        "--zenoh-config-dir", help="Cluster: authenticate every role with the files of `lesc auth init DIR` "
                                   "(default: the run's own, written to RUN_DIR/auth/).",
        exists=True, file_okay=False)] = None,
    insecure: Annotated[bool, typer.Option(
        "--insecure", help="Cluster: no credentials and no ACL; any local process may read, feed or stop "
                           "the run.")] = False,
    stall_timeout: Annotated[float, typer.Option(
        "--stall-timeout", min=0, help="Cluster: stop (exit 3) when the learner makes no progress for this "
                                       "many seconds; 0 disables.")] = 900.0,
    learner_split: Annotated[bool | None, typer.Option(
        "--learner-split/--no-learner-split",
        help="Cluster: the low-level SAC in its own process (system.learner_split). Default: on for the Ant "
             "tasks, where it is measured faster, unless the config or --set names it.")] = None,
) -> None:
    """Train an agent: a local cluster on loopback, or every role in one process with --serial."""
    overrides = list(set_ or [])
    if eval_episodes is not None:
        overrides.append(f"eval.episodes={eval_episodes}")
    run = run_dir.name if run_dir is not None else None
    top = {"env": env, "preset": preset, "max_env_steps": max_env_steps, "seed": seed, "run": _run_id(run)}
    cfg = _config(config, overrides, **top)
    if not serial:
        from services.run.cluster import default_learner_split

        split = learner_split if learner_split is not None else default_learner_split(cfg, config, overrides)
        if split != cfg.system.learner_split:
            cfg = _config(config, [*overrides, f"system.learner_split={str(split).lower()}"], **top)
    if (advice := settings_advice(cfg)) is not None:
        console.print(f"[yellow]warning:[/yellow] {advice}")
    run_dir = run_dir or Path("runs") / cfg.run
    if save_buffer is None:  # a cluster's learner may be restarted at any time: it keeps its buffer by default
        save_buffer = not serial
    from services.run.checkpoints import CheckpointError
    from services.run.runio import run_dir_lock

    try:
        with run_dir_lock(run_dir):  # one trainer per run directory
            if serial:
                from services.run.serial import run_serial

                out = run_serial(cfg, run_dir, resume=resume, save_buffer=save_buffer, progress=progress,
                                 fresh=fresh, force=force)
            else:
                from services.run.cluster import run_cluster, run_credentials

                if insecure and zenoh_config_dir is not None:
                    console.print("[red]error:[/red] --insecure and --zenoh-config-dir contradict each other")
                    raise typer.Exit(2)
                auth_dir = zenoh_config_dir or (None if insecure else run_credentials(run_dir, actors))
                out = run_cluster(cfg, run_dir, n_actors=actors, router=router, resume=resume, progress=progress,
                                  stall_timeout_s=stall_timeout or None, fresh=fresh, force=force,
                                  save_buffer=save_buffer, auth_dir=auth_dir)
    except (CheckpointError, OSError) as exc:  # a bad checkpoint, an unwritable or missing path, a run dir in use
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    from services.run.runio import run_outputs

    out.update(run_outputs(run_dir))
    _print_outputs(out)  # first, so the JSON stays the last thing a script reads
    console.print_json(json.dumps(out, default=str))
    if str(out.get("reason", "")).startswith("learner exited"):
        raise typer.Exit(1)
    if str(out.get("reason", "")).startswith("stalled"):
        raise typer.Exit(3)


def _print_outputs(out: dict[str, Any]) -> None:
    """After the JSON: the evaluation curve and where the files are, for a person reading the terminal."""
    curve = out.get("eval_curve") or []
    if curve:
        console.print("evaluation (env steps → success): " + ", ".join(f"{s:,} → {v:.2f}" for s, v in curve))
    else:
        console.print("evaluation: none reported (raise --max-env-steps past eval.every)")
    for name, path in out.get("files", {}).items():
        console.print(f"{name:>12}: {path}")
    if "tensorboard" in out.get("files", {}):
        console.print(f"      browse: .venv/bin/tensorboard --logdir {out['files']['tensorboard']}")


def _run_id(name: str | None) -> str | None:
    from services.run.runio import run_id_of

    return None if name is None else run_id_of(name)


@app.command()
def envs(
    plot: Annotated[Path | None, typer.Option("--plot", help="Write one PNG per layout into DIR.")] = None,
    fmt: Annotated[str, typer.Option("--format", help="table, csv or json (the last two for scripts).")] = "table",
) -> None:
    """List the registered maze environments and their key numbers, ours and the adapted gymnasium-robotics ones."""
    import csv
    import sys

    from services.envtools import ENV_COLUMNS, env_rows, env_table, plot_layouts

    if fmt == "table":
        console.print(env_table(robotics=True))
    elif fmt == "csv":
        writer = csv.DictWriter(sys.stdout, fieldnames=ENV_COLUMNS)
        writer.writeheader()
        writer.writerows(env_rows(robotics=True))
    elif fmt == "json":
        print(json.dumps(env_rows(robotics=True), ensure_ascii=False, indent=1))
    else:
        console.print(f"[red]error:[/red] --format {fmt!r}: choose table, csv or json")
        raise typer.Exit(2)
    if plot is not None:
        for path in plot_layouts(plot, robotics=True):
            console.print(f"wrote {path}")


@app.command()
def plot(
    run_dirs: Annotated[list[Path], typer.Argument(help="Run directories.")],
    output: Annotated[Path, typer.Option("-o", "--output")] = Path("curves.png"),
    csv: Annotated[Path | None, typer.Option("--csv", help="Also write the curve table as CSV.")] = None,
    diagnostics: Annotated[Path | None, typer.Option(
        "--diagnostics", help="Also write the training diagnostics figure (travel, subgoal reach).")] = None,
) -> None:
    """Eval success vs env steps: mean and 95 % interval over runs of the same preset."""
    from services.analysis.plots import plot_curves

    plot_curves(run_dirs, output, csv)
    console.print(f"wrote {output}")
    if diagnostics is not None:
        from services.analysis.diagnostics import plot_training_diagnostics

        plot_training_diagnostics(run_dirs, diagnostics)
        console.print(f"wrote {diagnostics}")


@app.command()
def measures(
    run_dir: Annotated[Path, typer.Argument(help="A run directory with a checkpoint.")],
    output: Annotated[Path, typer.Option("-o", "--output")] = Path("measures.png"),
    checkpoint: Annotated[str, typer.Option("--checkpoint")] = "latest",
    seed: Annotated[int, typer.Option("--seed")] = 0,
    state_xy: Annotated[tuple[float, float] | None, typer.Option("--state-xy", help="Place s_t at X Y.")] = None,
) -> None:
    """The paper's measure figure: prospect, novelty and combined score over the maze."""
    from services.analysis.plots import plot_measures

    plot_measures(run_dir, output, checkpoint=checkpoint, seed=seed, state_xy=state_xy)
    console.print(f"wrote {output}")


@app.command("eval")
def eval_(
    checkpoint: Annotated[Path, typer.Argument(help="A run directory (its newest valid checkpoint), a checkpoint "
                                                    "directory (RUN/checkpoints/ckpt-…) or RUN/checkpoints/latest.",
                                                    exists=True)],
    episodes: Annotated[int, typer.Option("--episodes", min=1, help="Evaluation episodes.")] = 50,
    trace: Annotated[int, typer.Option("--trace", min=0, metavar="K",
                                       help="Also print every high-level decision of the first K episodes.")] = 0,
    as_json: Annotated[bool, typer.Option("--json", help="One JSON object instead of the table.")] = False,
) -> None:
    """Evaluate a trained agent as the run's evaluator does: the same start, goal and episode seeds, deterministic
    π_h and π_l, episodes that end at success. Prints the success rate, steps and final distance to the goal."""
    from rich.table import Table

    from services.run.checkpoints import CheckpointError, find_checkpoint
    from services.run.restore import evaluate_checkpoint

    try:
        if checkpoint.is_file() and checkpoint.name == "latest":  # RUN/checkpoints/latest names the newest one
            checkpoint = checkpoint.parent / checkpoint.read_text().strip()
        ckpt = checkpoint if (checkpoint / "state.json").is_file() else find_checkpoint(checkpoint, "latest")
    except (CheckpointError, FileNotFoundError) as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    cfg, learner, result, decisions = evaluate_checkpoint(ckpt, episodes, trace=trace)
    out = {"checkpoint": str(ckpt), "env": cfg.env, "preset": cfg.preset, "env_steps": learner.env_steps,
           "episodes": episodes, "success_rate": result.success_rate,
           "steps_mean": float(np.mean(result.steps)), "final_dist_mean": float(np.mean(result.final_dist)),
           "steps": result.steps, "final_dist": [round(d, 3) for d in result.final_dist]}
    if as_json:
        console.print_json(json.dumps({**out, "decisions": decisions} if trace else out))
        return
    table = Table(title=f"{cfg.env} {cfg.preset} at {learner.env_steps:,} env steps ({ckpt.name})")
    for col in ("episodes", "success rate", "steps (mean)", "final distance (mean, m)"):
        table.add_column(col, justify="right")
    table.add_row(str(episodes), f"{result.success_rate:.2f}", f"{out['steps_mean']:.1f}",
                  f"{out['final_dist_mean']:.2f}")
    console.print(table)
    for j in range(trace):
        steps = [d for d in decisions if d[0] == j]
        console.print(f"episode {j}: " + " ".join(f"t{t} ({x:.1f},{y:.1f}) a_h({a:.1f},{b:.1f})"
                                                  for _, t, (x, y), (a, b) in steps))


ConnectOpt = Annotated[str, typer.Option("--connect", help="Router endpoint, e.g. tcp/127.0.0.1:7447.")]
ZenohOpt = Annotated[Path | None, typer.Option(
    "--zenoh-config", help="JSON5 Zenoh config merged over lesc's defaults: credentials, TLS (deploy/auth/).",
    envvar="LESC_ZENOH_CONFIG", exists=True, dir_okay=False)]


def _use_zenoh(path: Path | None) -> None:
    """Every Zenoh session this process opens reads ``path`` (services.transport.zenoh_transport.CONFIG_ENV)."""
    if path is not None:
        from services.transport.zenoh_transport import CONFIG_ENV

        os.environ[CONFIG_ENV] = str(path.resolve())


def _role_config(config: Path | None, set_: list[str] | None, env: str | None, preset: str | None,
                 max_env_steps: int | None, seed: int | None, run_dir: Path | None) -> RunConfig:
    """A role's config: the run dir's config.yaml when --config is not given, plus overrides."""
    if config is None and run_dir is not None and (run_dir / "config.yaml").exists():
        config = run_dir / "config.yaml"
    base_set = list(set_ or [])
    cfg = _config(config, base_set, env=env, preset=preset, max_env_steps=max_env_steps, seed=seed)
    return cfg, run_dir or Path("runs") / cfg.run


@app.command()
def router(
    listen: Annotated[str, typer.Option("--listen", help="Endpoint to listen on.")] = "tcp/127.0.0.1:7447",
    zenoh_config: ZenohOpt = None,
) -> None:
    """A Zenoh session in router mode: the rendezvous of every other process. With --zenoh-config, e.g.
    deploy/auth/router.json5: user/password or mTLS authentication and the ACL of every role."""
    from services.run.lifetime import die_with_supervisor
    from services.transport.router import main as router_main

    die_with_supervisor()
    code = router_main(listen, str(zenoh_config) if zenoh_config else None)
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(code)  # at once: a Zenoh runtime thread left by an abandoned close must not keep the router alive


@app.command()
def learner(
    connect: ConnectOpt = "tcp/127.0.0.1:7447", zenoh_config: ZenohOpt = None, run_dir: RunDirOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None, env: EnvOpt = None, preset: PresetOpt = None, max_env_steps: StepsOpt = None,
    seed: SeedOpt = None,
    resume: Annotated[str | None, typer.Option("--resume", help="latest or a checkpoint directory.")] = None,
    force: Annotated[bool, typer.Option("--force", help="Resume even if the configuration changed.")] = False,
    save_buffer: Annotated[bool, typer.Option("--save-buffer", help="Checkpoint the replay buffer too.")] = False,
) -> None:
    """The learner process: replay, all networks, phases, UTD, checkpoints."""
    from services.run.processes import exit_on_error, run_learner

    _use_zenoh(zenoh_config)
    cfg, rd = _role_config(config, set_, env, preset, max_env_steps, seed, run_dir)
    raise typer.Exit(exit_on_error("learner", run_learner, cfg, connect, rd, resume=resume, force=force,
                                   save_buffer=save_buffer))


@app.command("low-learner")
def low_learner(
    connect: ConnectOpt = "tcp/127.0.0.1:7447", zenoh_config: ZenohOpt = None, run_dir: RunDirOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None, env: EnvOpt = None, preset: PresetOpt = None, max_env_steps: StepsOpt = None,
    seed: SeedOpt = None,
    resume: Annotated[str | None, typer.Option("--resume", help="latest or a checkpoint directory.")] = None,
) -> None:
    """The low-level SAC of a split learner (system.learner_split): its own replay, π_l, the φ cache."""
    from services.run.processes import exit_on_error, run_low_learner

    _use_zenoh(zenoh_config)
    cfg, rd = _role_config(config, set_, env, preset, max_env_steps, seed, run_dir)
    raise typer.Exit(exit_on_error("lowlearner", run_low_learner, cfg, connect, rd, resume=resume))


@app.command()
def planner(
    connect: ConnectOpt = "tcp/127.0.0.1:7447", zenoh_config: ZenohOpt = None, run_dir: RunDirOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None, env: EnvOpt = None, preset: PresetOpt = None, max_env_steps: StepsOpt = None,
    seed: SeedOpt = None,
) -> None:
    """The landmark-planner process: answers planner/select."""
    from services.run.processes import exit_on_error, run_planner

    _use_zenoh(zenoh_config)
    cfg, rd = _role_config(config, set_, env, preset, max_env_steps, seed, run_dir)
    raise typer.Exit(exit_on_error("planner", run_planner, cfg, connect, rd))


@app.command()
def actor(
    connect: ConnectOpt = "tcp/127.0.0.1:7447", zenoh_config: ZenohOpt = None, run_dir: RunDirOpt = None,
    config: ConfigOpt = None,
    set_: SetOpt = None, env: EnvOpt = None, preset: PresetOpt = None, max_env_steps: StepsOpt = None,
    seed: SeedOpt = None,
    actor_id: Annotated[str, typer.Option(
        "--actor-id", help="Actor index K (seeds, keys), or 'auto': one per container, kept across its restarts "
                           "(the compose files).")] = "0",
    eval_: Annotated[bool, typer.Option("--eval", help="Run as the evaluator.")] = False,
    record: Annotated[bool, typer.Option("--record/--no-record", help="Write MCAP recordings.")] = True,
    foxglove_port: Annotated[int | None, typer.Option(
        "--foxglove-port", min=0, max=65535, help="Stream the Foxglove scene live on this WebSocket port.")] = None,
    foxglove_host: Annotated[str, typer.Option("--foxglove-host", help="Address the WebSocket binds.")] = "127.0.0.1",
) -> None:
    """An environment actor (or, with --eval, the evaluator)."""
    from services.run.actor_id import resolve_actor_id
    from services.run.processes import exit_on_error, run_actor

    try:
        index = resolve_actor_id(actor_id)
    except ValueError as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    _use_zenoh(zenoh_config)
    cfg, rd = _role_config(config, set_, env, preset, max_env_steps, seed, run_dir)
    raise typer.Exit(exit_on_error("evaluator" if eval_ else "actor", run_actor, cfg, connect, rd, index,
                                   eval_mode=eval_, record=record, foxglove_port=foxglove_port,
                                   foxglove_host=foxglove_host))


@app.command()
def replay(
    files: Annotated[list[Path], typer.Argument(help="MCAP files or directories.")],
    plot_: Annotated[Path | None, typer.Option("--plot", help="Draw the trajectories into PNG.")] = None,
    publish: Annotated[bool, typer.Option("--publish", help="Stream transitions into a running learner.")] = False,
    connect: Annotated[str | None, typer.Option("--connect")] = None,
    run: Annotated[str | None, typer.Option("--run", help="Run id of the receiving learner.")] = None,
    zenoh_config: ZenohOpt = None,
) -> None:
    """Summarise MCAP recordings, plot them, or publish them into a learner's buffer."""
    missing = [str(f) for f in files if not f.exists()]
    if missing:
        console.print(f"[red]error:[/red] no such file or directory: {', '.join(missing)}")
        raise typer.Exit(2)
    _use_zenoh(zenoh_config)
    from services.recording.recorder import summarise

    console.print_json(json.dumps(summarise(files), default=str))
    if plot_ is not None:
        from services.recording.replaytools import plot_recordings

        plot_recordings(files, plot_)
        console.print(f"wrote {plot_}")
    if publish:
        if not connect:
            console.print("[red]error:[/red] --publish needs --connect ENDPOINT")
            raise typer.Exit(2)
        from services.recording.replaytools import publish_recordings

        n = publish_recordings(files, connect, run)
        console.print(f"published {n} batches")


export_app = typer.Typer(help="Export recordings to other tools' formats.")
app.add_typer(export_app, name="export")


@export_app.command("minari")
def export_minari_cmd(
    recordings: Annotated[list[Path], typer.Argument(help="MCAP files or directories (complete or recovered).")],
    dataset_id: Annotated[str, typer.Option("--dataset-id", help="e.g. lesc/antmaze-u-lesc-v0")],
    data_path: Annotated[Path | None, typer.Option(
        "--data-path", help="Minari's local store (default $MINARI_DATASETS_PATH or ~/.minari/datasets).")] = None,
    author: Annotated[str | None, typer.Option("--author")] = None,
) -> None:
    """Turn MCAP recordings into a local Minari dataset (minari.load_dataset(ID) reads it back)."""
    if data_path is not None:
        os.environ["MINARI_DATASETS_PATH"] = str(data_path.resolve())
    from services.recording.minari_export import export_minari

    try:
        out = export_minari(recordings, dataset_id, author=author)
    except (ValueError, OSError) as exc:
        console.print(f"[red]error:[/red] {exc}")
        raise typer.Exit(2) from None
    console.print_json(json.dumps(out))


DEFAULT_ROOT = Path.home() / "lesc-runs"
campaign_app = typer.Typer(help="Experiment plans on one machine: run, watch and report many `lesc train` runs.")
app.add_typer(campaign_app, name="campaign")
PlanArg = Annotated[Path, typer.Argument(help="A plan file (lesc_lab/plan.py), e.g. lesc_lab/heldout.yaml.",
                                         exists=True, dir_okay=False)]
RootOpt = Annotated[Path, typer.Option("--root", help="Where the run directories live (outside the work tree).")]
OnlyOpt = Annotated[list[str] | None, typer.Option("--only", help="Entries whose dir starts with, or group "
                                                                  "contains, this (repeatable).")]


@campaign_app.command("run")
def campaign_run(plan: PlanArg, root: RootOpt = DEFAULT_ROOT,
                 jobs: Annotated[int, typer.Option("--jobs", min=1, help="Trainers at a time.")] = 2,
                 only: OnlyOpt = None,
                 nice: Annotated[int, typer.Option("--nice", min=0, max=19, help="Lower CPU priority.")] = 0) -> None:
    """Start or resume every live unfinished entry (each with its buffer in every checkpoint), `--jobs` at a
    time, then write each group's report. SIGTERM stops every trainer with a checkpoint; the same command resumes."""
    from lesc_lab.campaign import run_plan

    run_plan(plan, root, jobs, only, nice)


@campaign_app.command("status")
def campaign_status(plan: PlanArg, root: RootOpt = DEFAULT_ROOT, only: OnlyOpt = None,
                    show_all: Annotated[bool, typer.Option("--all", help="Retired entries too.")] = False) -> None:
    """Each entry's steps, last evaluation, env steps/s over the last half hour and time to its budget."""
    from lesc_lab.campaign import show_status

    show_status(plan, root, only, show_all)


@campaign_app.command("report")
def campaign_report(plan: PlanArg, root: RootOpt = DEFAULT_ROOT, only: OnlyOpt = None,
                    allow_mixed: Annotated[bool, typer.Option("--allow-mixed", help="Pool runs whose settings "
                                                                                    "differ.")] = False) -> None:
    """Write bench/results/learning/<group>.{png,csv,json} (+ diagnostics) for the plan's groups from the runs
    under --root.
    Runs drawn as one mean must share their setting hash (run.json), unless --allow-mixed."""
    from lesc_lab.campaign import report_plan

    report_plan(plan, root, only, allow_mixed=allow_mixed)


auth_app = typer.Typer(help="Credentials and the access-control list of an authenticated cluster.")
app.add_typer(auth_app, name="auth")


@auth_app.command("init")
def auth_init(
    out_dir: Annotated[Path, typer.Argument(help="Directory for router.json5, <role>.json5 and the secrets.")],
    mount: Annotated[str | None, typer.Option(
        "--mount", help="Where containers see DIR (docker-compose: /secrets); default DIR itself.")] = None,
    tls: Annotated[bool, typer.Option("--tls", help="mTLS instead of passwords: a CA, a cert per role.")] = False,
    host: Annotated[list[str] | None, typer.Option("--host", help="--tls: another router name or IP.")] = None,
    days: Annotated[int, typer.Option("--days", min=1, help="--tls: validity of the certificates.")] = 365,
    owner: Annotated[int, typer.Option(
        "--owner", help="--mount: the uid the containers run as (the image's user `lesc`); the files, 0600, "
                        "are given to it.")] = 1000,
) -> None:
    """Write credentials (or --tls certificates), the router's config with its ACL, one config per role.

    Every file with a secret (passwords, private keys) is 0600. With --mount the files are for containers:
    they are given to the containers' uid (--owner), so that the services, and nobody else, read them."""
    if tls:
        from services.transport.zenoh_mtls import write_tls_configs

        try:
            paths = write_tls_configs(out_dir, mount_dir=mount, router_hosts=host or (), days=days)
        except (RuntimeError, OSError) as exc:  # no openssl, an unwritable DIR
            console.print(f"[red]error:[/red] {exc}")
            raise typer.Exit(2) from None
    else:
        from services.transport.zenoh_auth import write_auth_configs

        paths = write_auth_configs(out_dir, mount_dir=mount)
    scheme = "tls" if tls else "tcp"
    console.print(f"wrote {', '.join(p.name for p in paths.values())} in {out_dir}")
    if mount:  # the configs name paths under the mount: they work inside the containers only
        _give_to(paths.values(), owner)
        console.print(f"for containers that see {out_dir} at {mount} (uid {owner}): docker-compose up -d; the "
                      f"services read {mount}/<role>.json5 through LESC_ZENOH_CONFIG")
        console.print(f"for processes on this host, run `lesc auth init` again without --mount (its files name "
                      f"{mount}/…, which exists only in the containers)")
        return
    console.print(f"router: lesc router --listen {scheme}/127.0.0.1:7447 --zenoh-config {paths['router']}"
                  f"  (0.0.0.0 to take roles on other hosts)")
    console.print(f"roles:  lesc <role> --connect {scheme}/ROUTER_HOST:7447 --zenoh-config {out_dir}/<role>.json5 "
                  f"...  or  lesc train --zenoh-config-dir {out_dir}")


def _give_to(paths: Iterable[Path], uid: int) -> None:
    """chown the files to ``uid`` (keeping their group); exits with a hint where this user may not."""
    for p in paths:
        if p.stat().st_uid == uid:
            continue
        try:
            os.chown(p, uid, -1)
        except PermissionError:
            console.print(f"[red]error:[/red] cannot give {p} to uid {uid} (only root may); rerun as root, or "
                          f"with --owner $(id -u) and the services run as that uid (docker-compose `user:`)")
            raise typer.Exit(2) from None


@app.command()
def recover(
    files: Annotated[list[Path], typer.Argument(help="Crashed .mcap.part files.")],
) -> None:
    """Rewrite crashed .mcap.part recordings (or cut .mcap files) as complete .mcap files; inputs are kept."""
    from services.recording.recorder import recover as recover_file

    failed = 0
    for f in files:
        try:
            rep = recover_file(f)
        except (OSError, RuntimeError) as exc:
            console.print(f"[red]error:[/red] {f}: {exc}")
            failed += 1
            continue
        console.print(f"{f}: kept {rep.kept} messages -> {rep.out_path}")
    if failed:
        raise typer.Exit(1)


@app.command()
def status(
    connect: Annotated[str | None, typer.Option(
        "--connect", help="Router endpoint (default: the --run-dir's, else tcp/127.0.0.1:7447).")] = None,
    run: Annotated[str | None, typer.Option("--run", help="Run id (default: the --run-dir's, else 'run').")] = None,
    run_dir: Annotated[Path | None, typer.Option(
        "--run-dir", help="A `lesc train` cluster's run directory: its router, run id and credentials "
                          "(cluster.json).", exists=True, file_okay=False)] = None,
    seconds: Annotated[float, typer.Option("--seconds", help="How long to listen.")] = 2.0,
    zenoh_config: ZenohOpt = None,
    connect_timeout: Annotated[float, typer.Option("--connect-timeout", min=0.1,
                                                   help="Give up on the router after this many seconds.")] = 5.0,
) -> None:
    """Print the live processes (liveliness tokens) and their latest status messages."""
    if run_dir is not None:
        try:
            info = json.loads((run_dir / "cluster.json").read_text())
        except (OSError, ValueError) as exc:
            console.print(f"[red]error:[/red] {run_dir} holds no readable cluster.json ({exc}): is it a cluster's "
                          "run directory, started by `lesc train` without --serial?")
            raise typer.Exit(2) from None
        connect, run = connect or info.get("router"), run or info.get("run")
        if zenoh_config is None and info.get("monitor_config") and Path(info["monitor_config"]).is_file():
            zenoh_config = Path(info["monitor_config"])
    connect, run = connect or "tcp/127.0.0.1:7447", run or "run"
    _use_zenoh(zenoh_config)
    import time

    from rich.table import Table

    from services.transport.zenoh_transport import ZenohTransport

    try:
        tx = ZenohTransport(run, connect, connect_timeout_s=connect_timeout)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own ZError for every way a connection fails
        hint = ("this client has credentials (--zenoh-config): check that they are this router's"
                if zenoh_config or os.environ.get("LESC_ZENOH_CONFIG") else
                "an authenticated router (lesc auth init) refuses a client without credentials: pass "
                "--zenoh-config DIR/monitor.json5")
        console.print(f"[red]error:[/red] no router answered at {connect} within {connect_timeout:g} s. Is it "
                      f"running and reachable there? If so, {hint}. ({exc})")
        raise typer.Exit(2) from None
    alive: dict[str, str] = {}
    tx.watch_alive("alive/**", lambda kind, key: alive.__setitem__(key.split("/", 1)[-1], kind))
    sub = tx.subscribe("status/**", maxsize=4096)
    time.sleep(seconds)
    latest: dict[str, dict] = {}
    for msg in sub.poll():
        try:
            latest[msg.key.split("/", 1)[1]] = json.loads(msg.payload)
        except (ValueError, IndexError):
            continue
    tx.close()
    table = Table(title=f"run {run} via {connect}")
    for col in ("process", "alive", "status"):
        table.add_column(col)
    for name in sorted(set(alive) | set(latest)):
        st = latest.get(name, {})
        brief = {k: st[k] for k in ("phase", "env_steps", "env_steps_per_s", "weights_version", "p") if k in st}
        table.add_row(name, "yes" if alive.get(name) == "put" else "no", json.dumps(brief, default=str))
    console.print(table)


def main() -> None:  # pragma: no cover
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
