"""The run configuration: one pydantic model with every hyper-parameter (docs/algorithm.md §3.14).

Precedence, lowest first: field defaults → per-task defaults (c, n_cov, T, budget) → preset →
config file (JSON / YAML / TOML) → ``--set a.b=value`` overrides. Validation errors are turned
into one readable :class:`ConfigError` at start-up. (Past 400 lines: every section with its documented defaults and
the resolution that orders them are read together; apart, the precedence would be spread over files.)
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, ValidationError, model_validator

PresetName = Literal["lesc", "fixed-alpha-0.5", "novelty-only", "prospect-only", "no-explore", "flat-sac"]
PRESETS: dict[str, dict[str, Any]] = {
    "lesc": {},
    "fixed-alpha-0.5": {"explore": {"alpha_mode": "fixed", "fixed_alpha": 0.5}},
    "novelty-only": {"explore": {"alpha_mode": "fixed", "fixed_alpha": 1.0}},
    "prospect-only": {"explore": {"alpha_mode": "fixed", "fixed_alpha": 0.0}},
    "no-explore": {"explore": {"p_mode": "off"}},
    "flat-sac": {"algo": "flat", "explore": {"p_mode": "off"}},
}
"""Paper ablations (docs/algorithm.md §3.13) as config overrides."""

ANT_REACH = {"value": {"delta": 3.0}, "plan": {"tau": 63.0}}
"""R2 on the Ant mazes (φ spans ≈ 5.5 units/m there): δ = 3, τ = 63. Measured on Ant Maze U, seed 0, 250k steps
(bench/results/learning/learn_AntMaze_R2.json): exploratory decisions that found a landmark path 0 → 0.35–0.98, mean α
1.0 → 0.60–0.82."""

ANT_NOVELTY = {"rnd": {"input": "obs_norm"}}
"""R8 on the Ant mazes: RND sees the observation standardised per dimension with the pretraining episodes'
statistics, not the raw 29-dim observation, whose joint velocities make the error flat in position.
Offline, a fresh RND on the first Ant U run's 350k buffer (``lesc_lab/rnd_input.py``,
bench/results/probes/rnd_input_AntMaze.json; 400 pure-novelty choices, pool mean distance from the start 1.00 m):
the chosen candidates lie 1.01 m from the start on the raw observation, 2.12 m standardised, 1.54 m on xy.
Online, three branches of one 400k checkpoint over 400k–450k (bench/results/learning/learn_AntMaze_R8_ab.json): mean
max travel 3.06 m raw, 3.76 m standardised, 3.04 m on xy."""

ANT_U_LANDMARKS = {"task": {"c": 20, "n_cov": 100}, "plan": {**ANT_REACH["plan"], "pool_episodes": 2000}}
"""R9 on Ant Maze U: landmarks and candidates come from the whole buffer (2000 episodes = 10⁶ transitions at
T = 500), so the random-start pretraining episodes, spread over the maze, stay in the pool, and n_cov = 100
keeps FPS landmarks (≈ 2 m apart) within V's reach (−V ≤ τ = 63 up to ≈ 3 m at 400k steps). From the first
Ant U run's 400k checkpoint, offline (100 decisions): the recent-400-episode pool never finds a landmark path
(α ≡ 1, progress along the U −0.07 ± 0.12 m per decision); the whole buffer with n_cov 40 finds one in 9 %; with
n_cov 100 in 100 %, α 0.23, progress +0.21 ± 0.07 m. Online A/B from that checkpoint:
bench/results/learning/learn_AntMaze_R9_ab.json (``lesc_lab/branch_ab.py``)."""

TASK_DEFAULTS: dict[str, dict[str, Any]] = {
    "lesc/PointMaze-v0": {"task": {"c": 20, "n_cov": 20}, "max_env_steps": 1_000_000},
    "lesc/AntMaze-v0": {**ANT_REACH, **ANT_NOVELTY, **ANT_U_LANDMARKS, "max_env_steps": 1_000_000},
    "lesc/AntPush-v0": {"task": {"c": 20, "n_cov": 40}, **ANT_REACH, **ANT_NOVELTY, "max_env_steps": 1_000_000},
    "lesc/AntMazeImages-v0": {
        "task": {"c": 20, "n_cov": 40},
        **ANT_REACH,
        **ANT_NOVELTY,
        "max_env_steps": 1_000_000,
        "phi": {"lam_switch_episodes": 1000},
    },
    "lesc/AntMazeW-v0": {"task": {"c": 50, "n_cov": 40}, **ANT_REACH, **ANT_NOVELTY, "max_env_steps": 3_000_000},
    "lesc/AntFourRooms-v0": {"task": {"c": 50, "n_cov": 60}, **ANT_REACH, **ANT_NOVELTY, "max_env_steps": 3_000_000},
}
"""Per-task values that belong to the task config, not the env (docs/algorithm.md §2.1, §3.14)."""

ROBOTICS_IDS: tuple[str, ...] = ("PointMaze_UMaze-v3", "PointMaze_Medium-v3", "PointMaze_Large-v3",
                                  "AntMaze_UMaze-v5", "AntMaze_Medium-v5", "AntMaze_Large-v5")
"""The adapted gymnasium-robotics mazes (``lesc_core/envs/robotics.py``). Their per-task defaults are not a table:
:func:`robotics_task_defaults` derives them from the maze (``lesc_core/task_scale.py``)."""


def robotics_task_defaults(env: str) -> dict[str, Any] | None:
    """The derived per-task defaults of an adapted gymnasium-robotics id, None for any other id."""
    if env not in ROBOTICS_IDS:
        return None
    from lesc_core.task_scale import derive_task_scale

    return derive_task_scale(env, TASK_DEFAULTS, task_scale_base(), RunConfig.model_fields["gamma"].default)


def task_scale_base() -> dict[str, dict[str, Any]]:
    """The config fields' own defaults of the sections a task's scale sets (task, value, high, plan)."""
    return {"task": TaskConfig().model_dump(), "value": ValueConfig().model_dump(),
            "high": HighConfig().model_dump(), "plan": PlanConfig().model_dump()}


class _Section(BaseModel):
    model_config = ConfigDict(extra="forbid", validate_assignment=True)


class TaskConfig(_Section):
    c: int = Field(20, ge=1, description="low-level horizon = high-level period")
    n_cov: int = Field(20, ge=1, description="number of FPS landmarks")
    r_g: float = Field(20.0, gt=0, description="candidate radius in φ-space")
    r_min: float = Field(
        0.0, ge=0, description="R23: candidates keep r_min < ‖φ(s) − φ(s_t)‖ < r_g (0: the spec's 0 <); a subgoal "
                               "within δ of φ(s_t) counts as reached without moving")

    @model_validator(mode="after")
    def _r_min_below_r_g(self) -> TaskConfig:
        if self.r_min >= self.r_g:
            raise ValueError(f"task.r_min={self.r_min} must be below task.r_g={self.r_g}: no candidate could qualify")
        return self


class SACSection(_Section):
    hidden: tuple[int, ...] = (256, 256)
    lr: float = Field(3e-4, gt=0)
    batch_size: int = Field(128, ge=1)
    polyak: float = Field(0.005, gt=0, le=1)
    auto_entropy: bool = True
    alpha_init: float = Field(1.0, gt=0)
    fixed_alpha: float = Field(0.2, ge=0)


class HighConfig(SACSection):
    auto_entropy: bool = False
    action_scale: float = Field(20.0, gt=0, description="subgoal action box ±scale in φ-space")
    min_transitions: int = Field(128, ge=1)
    relabel: float = Field(
        0.0, ge=0, le=1, description="share of high-level samples whose goal is relabelled to an xy the episode "
                                     "reached later, reward and mask recomputed (R25, hindsight; HESS: 0)")


class LowConfig(SACSection):
    relative_goal: bool = Field(
        False, description="feed the low level obs ⊕ φ(obs) ⊕ (g − φ(obs)) instead of the absolute g "
                           "(docs/algorithm.md §3.4)")
    egocentric: bool = Field(
        False, description="with relative_goal: the low level's input also has the robot's xy and φ(obs) set to "
                           "zero, so the same offset from the same pose asks for the same walk anywhere (R21)")
    relabel: float = Field(
        0.0, ge=0, le=1, description="share of low-level samples whose subgoal is relabelled to a φ(s_k) reached "
                                     "later in the same segment (R18; HESS: 0)")
    pretrain_share: float = Field(
        0.0, ge=0, le=1, description="share of low-level samples drawn from the random-start pretraining episodes, "
                                     "relabelled the same way (R19; docs/algorithm.md: 0, they are not SAC data)")

    @model_validator(mode="after")
    def _egocentric_needs_relative(self) -> LowConfig:
        if self.egocentric and not self.relative_goal:
            raise ValueError("low.egocentric=true needs low.relative_goal=true: without xy and φ(obs) an absolute "
                             "subgoal says nothing about where to go")
        return self


class PhiConfig(_Section):
    lr: float = Field(1e-4, gt=0)
    hidden: tuple[int, ...] = (100, 100)
    form: Literal["hess", "paper"] = "hess"
    round0_steps: int = Field(50_000, ge=0)
    steps_per_round: int = Field(50_000, ge=0)
    round_interval: int = Field(100, ge=1, description="I: training episodes between φ rounds")
    slice_steps: int = Field(500, ge=1)
    lam_early: float = Field(0.1, ge=0, description="λ before lam_switch_episodes (R3: 0.1; HESS: 0.001)")
    lam_late: float = Field(0.1, ge=0)
    lam_switch_episodes: int = 500
    reg_pool: Literal["lowest", "hess_code"] = "lowest"
    align_on_commit: bool = Field(
        True, description="rigidly align each new φ to the previous one (orthogonal Procrustes) at a commit (R3)")
    batch_size: int = 100
    spread: float = Field(0.0, ge=0, description=(
        "weight of Eq. 9's push on pairs of any two stored states (PhiLearner): keeps arms of the maze that no "
        "episode joins from landing on one another in φ (R30; 0 = the paper's loss)"))
    xy_floor: float = Field(0.0, ge=0, description=(
        "weight of the xy floor on pairs of any two stored states (PhiLearner): a pair closer in φ than "
        "xy_floor_ratio times the typical φ-units per metre of xy distance pays, so no arm of the maze is laid "
        "on another (R31; 0 = the paper's loss)"))
    xy_floor_ratio: float = Field(0.5, gt=0, le=1, description=(
        "ρ of the xy floor: a pair pays when its φ-distance per metre of xy distance is below ρ times the median"))


class NoveltyConfig(_Section):
    form: Literal["mean", "sum"] = Field(
        "mean", description="Eq. 6 as the discounted mean N̄ (R1) or the paper's plain discounted sum")


class RNDConfig(_Section):
    input: Literal["obs", "obs_norm", "xy"] = Field(
        "obs", description="what f̄ and f̂ see: the raw observation, the observation standardised with the "
                           "pretraining buffer's statistics, or the achieved goal xy (R8)")
    hidden: tuple[int, ...] = (128, 128, 128)
    lr: float = Field(1e-3, gt=0)
    batch_size: int = 128
    utd: float = Field(1.0, ge=0)


class ValueConfig(_Section):
    hidden: tuple[int, ...] = (256, 256)
    lr: float = Field(3e-4, gt=0)
    batch_size: int = 256
    polyak: float = 0.005
    delta: float = Field(1.0, gt=0)
    pretrain_steps: int = Field(20_000, ge=0)
    utd: float = Field(0.5, ge=0)
    catchup_steps: int = Field(5_000, ge=0)


class PlanConfig(_Section):
    tau: float = Field(38.0, gt=0)
    n_draw: int = Field(1000, ge=2)
    n_candidates: int = Field(1000, ge=1)
    pool_episodes: int = Field(400, ge=1)
    min_pool_episodes: int = Field(10, ge=1)
    l_sel: Literal["nearest", "farthest_reachable"] = Field(
        "nearest", description="l_sel on the path: Algorithm 1's node nearest s_t by V, or the last one within τ")
    edges: Literal["value", "experienced"] = Field(
        "value", description="R22: 'value' keeps an edge when -V ≤ τ (Algorithm 1); 'experienced' also needs a pool "
                             "episode that went from the one place to the other within reach_steps (no wall "
                             "crossings; lesc_core/planning/reach.py)")
    reach_cell: float = Field(
        1.0, gt=0, description="R22: side of a place (xy cell), metres; keep it well under the thinnest wall")
    reach_candidates: bool = Field(
        False, description="R22 with edges=experienced: candidates too must be places the pool reached from s_t's")
    reach_steps: int | None = Field(
        None, ge=1, description="R22: most steps between an edge's two places; default k(τ), the steps τ stands for")

    @model_validator(mode="after")
    def _reach_candidates_need_experienced_edges(self) -> PlanConfig:
        if self.reach_candidates and self.edges != "experienced":
            raise ValueError("plan.reach_candidates=true needs plan.edges=experienced (the reach index is R22's)")
        return self


class ExploreConfig(_Section):
    p_mode: Literal["adaptive", "fixed", "off"] = "adaptive"
    p_fixed: float = Field(0.7, ge=0, le=1)
    p_window: int = Field(50, ge=1)
    alpha_mode: Literal["state", "fixed"] = "state"
    fixed_alpha: float = Field(0.5, ge=0, le=1)
    hl_warmup_episodes: int = Field(300, ge=0)


class PretrainConfig(_Section):
    episodes: int = Field(200, ge=0)
    keep_episodes: bool = Field(
        True, description="R20: the pretraining episodes stay in the replay and the planner pool for the whole "
                          "run (a full buffer replaces its oldest training episode); false: plain FIFO, which "
                          "evicts them once the buffer turns over (1M steps), and with them every landmark near "
                          "the goal: path_found fell from 0.92 to 0.0 over 1.0–1.1M on the Ant (R20)")


UTD_PROFILES: dict[str, float] = {"paper": 1.0, "default": 0.4}
"""utd.profile → the low level's updates per env step unless ``utd.low`` is given (R5: paper is the default)."""


class UTDConfig(_Section):
    profile: Literal["default", "paper"] = "paper"
    low: float = Field(1.0, ge=0)
    rate_limit: bool = True
    rate_slack: int = Field(5000, ge=0)


class EvalConfig(_Section):
    """The reported evaluation (docs/algorithm.md §3.12): ``episodes`` deterministic episodes every ``every`` env steps,
    episode j reset with seed ``seed + seed_offset + j``. Its results are logged and plotted, and nothing in
    training reads them (the freeze decides on its own validation episodes, :class:`FreezeConfig`)."""

    every: int = Field(25_000, ge=1)
    episodes: int = Field(10, ge=1)
    seed_offset: int = Field(100_000, ge=0, description="episode j of a reported evaluation resets with "
                                                        "seed + seed_offset + j")


class FreezeConfig(_Section):
    """HESS's early stop (its ``--early_stop``, on by default there), off unless ``success`` is set: once the
    mean of the last ``window`` *validation* evaluations reaches ``success``, φ gets no more rounds and π_l no
    more updates, and the actors' π_l acts on its mean in training too. π_h, V and RND go on learning, now on
    a low level that no longer moves under them.

    The validation evaluation runs at the reported evaluation's points (every ``eval.every`` env steps, while
    the run is not frozen), with its own ``episodes`` on seeds ``seed + seed_offset + j``, disjoint from the
    reported ones, so the reported curve never decides anything. The defaults are HESS's rule as it stands:
    the mean of its last 5 evaluations of 10 episodes each reaches 0.9."""

    success: float | None = Field(None, gt=0, le=1, description="validation success that freezes φ and π_l "
                                                                "(HESS 0.9)")
    window: int = Field(5, ge=1, description="validation evaluations averaged (HESS: 5)")
    episodes: int = Field(10, ge=1, description="episodes per validation evaluation (HESS: 10)")
    seed_offset: int = Field(200_000, ge=0, description="episode j of a validation evaluation resets with "
                                                        "seed + seed_offset + j")


class SystemConfig(_Section):
    batch_steps: int = Field(100, ge=1, le=100)
    planner_timeout_s: float = Field(0.25, gt=0)
    actor_weights_every_s: float = 2.0
    planner_weights_every_s: float = 10.0
    serial_planner_sync_steps: int = Field(2000, ge=1, description="serial mode: planner refresh period")
    checkpoint_every_s: float = Field(600.0, gt=0, description="seconds between periodic checkpoints")
    learner_split: bool = Field(
        False, description="distributed: run the low-level SAC in its own process (lesc low-learner, issue 9)")


class RunConfig(_Section):
    """Everything a run needs. ``config_hash`` identifies the resolved configuration."""

    env: str = "lesc/PointMaze-v0"
    preset: PresetName = "lesc"
    algo: Literal["lesc", "flat"] = "lesc"
    seed: int = 0
    run: str = Field("run", min_length=1, max_length=64, pattern=r"^[A-Za-z0-9_-]+$", description=(
        "run id: the key prefix lesc/<run>/ (letters, digits, _ and -; lesc train makes it of the run "
        "directory's name)"))
    max_env_steps: int = Field(1_000_000, ge=1)
    buffer_transitions: int = Field(1_000_000, ge=1000)
    gamma: float = Field(0.99, gt=0, lt=1)
    device: str = Field("cpu", pattern=r"^(cpu|cuda(:\d+)?)$",
                        description="the learner's networks and batches: cpu, cuda or cuda:N")
    torch_threads: int = Field(1, ge=1)
    env_kwargs: dict[str, Any] = Field(default_factory=dict)
    task: TaskConfig = Field(default_factory=TaskConfig)
    high: HighConfig = Field(default_factory=HighConfig)
    low: LowConfig = Field(default_factory=LowConfig)
    flat: SACSection = Field(default_factory=lambda: SACSection(batch_size=256))
    phi: PhiConfig = Field(default_factory=PhiConfig)
    rnd: RNDConfig = Field(default_factory=RNDConfig)
    novelty: NoveltyConfig = Field(default_factory=NoveltyConfig)
    value: ValueConfig = Field(default_factory=ValueConfig)
    plan: PlanConfig = Field(default_factory=PlanConfig)
    explore: ExploreConfig = Field(default_factory=ExploreConfig)
    pretrain: PretrainConfig = Field(default_factory=PretrainConfig)
    utd: UTDConfig = Field(default_factory=UTDConfig)
    eval: EvalConfig = Field(default_factory=EvalConfig)
    freeze: FreezeConfig = Field(default_factory=FreezeConfig)
    system: SystemConfig = Field(default_factory=SystemConfig)

    @model_validator(mode="after")
    def _check(self) -> RunConfig:
        if self.run and not all(ch.isalnum() or ch in "_-" for ch in self.run):
            raise ValueError(f"run id {self.run!r} must match [A-Za-z0-9_-]+")
        rep = range(self.eval.seed_offset, self.eval.seed_offset + self.eval.episodes)
        val = range(self.freeze.seed_offset, self.freeze.seed_offset + self.freeze.episodes)
        if self.freeze.success is not None and rep.start < val.stop and val.start < rep.stop:
            raise ValueError(f"the validation episodes' seeds (freeze.seed_offset {val.start} + 0..{len(val) - 1}) "
                             f"overlap the reported evaluation's (eval.seed_offset {rep.start} + 0..{len(rep) - 1}); "
                             "the freeze must decide on episodes the report never shows")
        return self

    def horizon(self) -> int:
        """T: the env's episode length, or ``env_kwargs.max_episode_steps`` when overridden."""
        from lesc_core.envs import env_spec

        return int(self.env_kwargs.get("max_episode_steps", env_spec(self.env).T))

    def config_hash(self) -> str:
        """First 12 hex digits of sha256 over the canonical resolved JSON (docs/algorithm.md §5.15)."""
        canon = json.dumps(self.model_dump(mode="json"), sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canon.encode()).hexdigest()[:12]

    def setting_hash(self) -> str:
        """:meth:`config_hash` without the seed, the run id and the budget: runs that share it are seeds of one
        setting, and a report pools only those."""
        data = self.model_dump(mode="json", exclude={"seed", "run", "max_env_steps"})
        canon = json.dumps(data, sort_keys=True, separators=(",", ":"))
        return hashlib.sha256(canon.encode()).hexdigest()[:12]


class ConfigError(ValueError):
    """A configuration that cannot run, with a message meant for a person."""


def _merge(base: dict[str, Any], over: dict[str, Any]) -> dict[str, Any]:
    out = dict(base)
    for k, v in over.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


def parse_override(item: str) -> dict[str, Any]:
    """``"a.b=3"`` → ``{"a": {"b": 3}}``; the value is parsed as JSON/YAML when possible."""
    import yaml

    if "=" not in item:
        raise ConfigError(f"--set expects key=value, got {item!r}")
    key, raw = item.split("=", 1)
    try:
        value = yaml.safe_load(raw) if raw != "" else ""
    except yaml.YAMLError:
        value = raw
    if isinstance(value, bool) and raw.strip().lower() not in ("true", "false"):
        value = raw  # YAML 1.1 reads off/on/yes/no as booleans; `p_mode=off` means the string
    out: dict[str, Any] = {}
    cur = out
    parts = key.strip().split(".")
    for p in parts[:-1]:
        cur = cur.setdefault(p, {})
    cur[parts[-1]] = value
    return out


def resolve_config(
    base: dict[str, Any] | None = None, overrides: list[str] | None = None,
    warn: Callable[[str], None] | None = None, **top: Any
) -> RunConfig:
    """Build a :class:`RunConfig` from a file's dict, ``--set`` items and top-level keywords.

    ``top`` keys that are ``None`` are ignored, so CLI options can be passed straight through.
    ``warn`` receives the changes :func:`fit_budget` makes (default: ``warnings.warn``).
    """
    user: dict[str, Any] = dict(base or {})
    for k, v in top.items():
        if v is not None:
            user[k] = v
    for item in overrides or []:
        user = _merge(user, parse_override(item))
    env = user.get("env", RunConfig.model_fields["env"].default)
    preset = user.get("preset", "lesc")
    if preset not in PRESETS:
        raise ConfigError(f"unknown preset {preset!r}; choose one of {', '.join(PRESETS)}")
    if env not in TASK_DEFAULTS and env not in ROBOTICS_IDS:
        raise ConfigError(f"unknown env {env!r}; choose one of {', '.join(TASK_DEFAULTS)}, or a gymnasium-robotics "
                          f"maze: {', '.join(ROBOTICS_IDS)}")
    if env in ROBOTICS_IDS:
        from lesc_core.envs.robotics import missing_message, robotics_installed

        if not robotics_installed():
            raise ConfigError(missing_message(env))
    task_defaults = TASK_DEFAULTS.get(env) or robotics_task_defaults(env) or {}
    merged = _merge(_merge(task_defaults, PRESETS[preset]), user)
    profile = merged.get("utd", {}).get("profile", "paper")
    if profile in UTD_PROFILES and "low" not in user.get("utd", {}):
        merged = _merge(merged, {"utd": {"low": UTD_PROFILES[profile]}})
    try:
        cfg = RunConfig.model_validate(merged)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            loc = ".".join(str(p) for p in err["loc"]) or "<config>"
            lines.append(f"  {loc}: {err['msg']} (got {err.get('input')!r})")
        raise ConfigError("invalid configuration:\n" + "\n".join(lines)) from None
    if cfg.device.startswith("cuda"):
        import torch

        index = int(cfg.device.split(":")[1]) if ":" in cfg.device else 0
        if not torch.cuda.is_available() or index >= torch.cuda.device_count():
            raise ConfigError(f"device={cfg.device}: no such CUDA device here "
                              f"({torch.cuda.device_count()} visible); use device=cpu")
    return fit_budget(cfg, warn)


def settings_advice(cfg: RunConfig) -> str | None:
    """A warning for a run on a gymnasium-robotics maze whose high level has no hindsight goals (``high.relabel``
    0, the default preset's): on PointMaze_UMaze-v3 that learned nothing in 200k steps, the settings file's 0.5
    reached 1.0 on three seeds (docs/experiments.md R34). None when there is nothing to say."""
    if cfg.env not in ROBOTICS_IDS or cfg.algo == "flat" or cfg.high.relabel > 0:
        return None
    robot = "ant" if cfg.env.startswith("Ant") else "point"
    return (f"{cfg.env} with high.relabel=0: the high level gets no hindsight goals, and without them lesc did not "
            f"learn PointMaze_UMaze-v3 (docs/experiments.md R34); give the settings file, "
            f"--config configs/{robot}-maze.yaml")


def fit_budget(cfg: RunConfig, warn: Callable[[str], None] | None = None) -> RunConfig:
    """R7: ``max_env_steps`` is a hard budget. Pretraining may take at most half of it: more pretrain
    episodes are cut to fit, with a warning; a budget of less than two episodes is refused."""
    T = cfg.horizon()
    if cfg.algo == "flat" or cfg.pretrain.episodes == 0 or cfg.pretrain.episodes * T * 2 <= cfg.max_env_steps:
        return cfg
    fit = cfg.max_env_steps // (2 * T)
    if fit < 1:
        raise ConfigError(f"max_env_steps={cfg.max_env_steps} is less than two episodes of T={T} steps "
                          f"(one to pretrain on, one to train on); raise it or set pretrain.episodes=0")
    (warn or _warn)(f"max_env_steps={cfg.max_env_steps:,} leaves no room for pretrain.episodes="
                    f"{cfg.pretrain.episodes} ({cfg.pretrain.episodes * T:,} steps): pretraining is cut to "
                    f"{fit} episodes ({fit * T:,} steps, half the budget)")
    return cfg.model_copy(update={"pretrain": cfg.pretrain.model_copy(update={"episodes": fit})})


def _warn(message: str) -> None:
    import warnings

    warnings.warn(message, stacklevel=3)
