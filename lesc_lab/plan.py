"""The experiment plan as typed models: one :class:`PlanEntry` per ``lesc train --serial`` run.

A plan file is YAML with a list ``runs``; each entry names a run directory under the campaign root and what runs
there::

    runs:
      - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s3, env: lesc/AntMaze-v0, preset: lesc, seed: 3,
         steps: 1000000, config: configs/ant-maze.yaml}
      - {group: ab_example, dir: ab/x-s0, env: lesc/PointMaze-v0, seed: 0, steps: 300000,
         config: configs/point-maze.yaml, overrides: [freeze.window=1], priority: 1}

``config`` (a settings file, relative to the repository) and ``overrides`` (``a.b=value`` items) resolve through
the same :func:`services.run.runio.build_config` as ``lesc train --config … --set …``, so an entry that loads is an
entry that starts: every entry's run configuration is resolved when the plan loads, and a bad key or value stops
the load with the entry and the reason. ``args`` is the older spelling of the same thing (``--config FILE`` and
``--set a.b=value`` pairs, as archived entries hold them). Entries run in plan order within a ``priority`` (higher
first). ``retired: <reason>`` entries never run again, ``parked: <reason>`` ones only when named; the live plan
holds live entries, the archive (``lesc_lab/archive.yaml``) the finished, retired and parked ones.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import yaml
from pydantic import BaseModel, ConfigDict, Field, ValidationError, field_validator, model_validator

from lesc_core.config import ConfigError, RunConfig
from services.run.runio import build_config, run_id_of

ROOT = Path(__file__).resolve().parents[1]


class PlanError(SystemExit):
    """A plan that cannot run, with a message meant for a person (exits the command with it)."""


class PlanEntry(BaseModel):
    """One run of the plan. ``steps`` is its budget in env steps; ``eval_episodes`` its reported evaluation's size."""

    model_config = ConfigDict(extra="forbid", frozen=True)

    group: str = Field(description="runs reported together as bench/results/learning/<group>.{png,csv,json}")
    dir: str = Field(description="the run directory, relative to the campaign root")
    env: str
    preset: str = "lesc"
    seed: int = Field(ge=0)
    steps: int = Field(gt=0)
    config: str | None = Field(None, description="a settings file, relative to the repository")
    overrides: tuple[str, ...] = Field((), description="a.b=value items, as lesc train --set")
    eval_episodes: int = Field(50, ge=1)
    priority: int = Field(0, description="higher runs first; plan order within a priority")
    nice: int = Field(0, ge=0, le=19, description="the trainer's lower CPU priority")
    retired: str | None = None
    parked: str | None = None
    resume_force: str | None = Field(None, description="why the entry resumes although its settings changed")
    fork: str | None = Field(None, description="a checkpoint dir (under the root) a new run starts from")
    compare: tuple[str, ...] = ()
    baseline: str | None = None
    note: str | None = None
    args: tuple[str, ...] = Field((), description="older spelling: --config FILE and --set a.b=value pairs")

    @field_validator("nice", mode="before")
    @classmethod
    def _nice_is_an_integer(cls, v: Any) -> Any:
        if type(v) is not int:  # a bool is no priority
            raise ValueError(f"nice={v!r}; it must be an integer from 0 to 19")
        return v

    @model_validator(mode="after")
    def _args_are_config_and_overrides(self) -> PlanEntry:
        config, overrides = _split_args(self.args)
        if config is not None and self.config is not None and config != self.config:
            raise ValueError(f"two settings files: config {self.config!r} and args --config {config!r}")
        return self

    @property
    def settings_file(self) -> str | None:
        return self.config if self.config is not None else _split_args(self.args)[0]

    @property
    def all_overrides(self) -> list[str]:
        return [*_split_args(self.args)[1], *self.overrides]

    def train_args(self) -> list[str]:
        """The ``lesc train`` arguments beyond env, preset, seed, budget and eval episodes."""
        out = ["--config", self.settings_file] if self.settings_file else []
        for item in self.all_overrides:
            out += ["--set", item]
        return out

    def run_config(self, root: Path = ROOT) -> RunConfig:
        """The entry's resolved configuration, exactly as ``lesc train`` resolves it (``ConfigError`` if bad)."""
        path = None if self.settings_file is None else root / self.settings_file
        if path is not None and not path.is_file():
            raise ConfigError(f"settings file {self.settings_file} does not exist")
        return build_config(path, [*self.all_overrides, f"eval.episodes={self.eval_episodes}"], env=self.env,
                            preset=self.preset, seed=self.seed, max_env_steps=self.steps,
                            run=run_id_of(Path(self.dir).name))

    def as_dict(self) -> dict[str, Any]:
        """The entry as the campaign's runner and reports read it: ``args`` are the full ``lesc train`` arguments."""
        d = self.model_dump(exclude_none=True, exclude_defaults=True, exclude={"args", "config", "overrides"})
        d.update(group=self.group, dir=self.dir, env=self.env, preset=self.preset, seed=self.seed, steps=self.steps)
        if args := self.train_args():
            d["args"] = args
        return d


def _split_args(args: tuple[str, ...]) -> tuple[str | None, list[str]]:
    """(settings file, overrides) of ``--config FILE`` / ``--set a.b=value`` pairs; anything else is an error."""
    if len(args) % 2:
        raise ValueError(f"args {list(args)} are not --config/--set pairs")
    config, overrides = None, []
    for flag, value in zip(args[::2], args[1::2], strict=True):
        if flag == "--set":
            overrides.append(value)
        elif flag == "--config":
            config = value
        else:
            raise ValueError(f"args may hold --config and --set only, not {flag!r}")
    return config, overrides


class Plan(BaseModel):
    """A plan file: its entries, with unique run directories and comparisons that name entries of the plan."""

    model_config = ConfigDict(extra="forbid")

    runs: list[PlanEntry]

    @model_validator(mode="after")
    def _dirs_unique_and_compared(self) -> Plan:
        seen: set[str] = set()
        for r in self.runs:
            if r.dir in seen:
                raise ValueError(f"entry {r.dir} appears twice")
            seen.add(r.dir)
        for r in self.runs:
            unknown = [d for d in r.compare if d not in seen]
            if unknown:
                raise ValueError(f"entry {r.dir} compares with {unknown}, which no entry runs")
        return self

    def ordered(self) -> list[PlanEntry]:
        """Higher priority first, plan order within a priority."""
        return sorted(self.runs, key=lambda r: -r.priority)


def read_plan(path: Path, resolve: bool = True) -> Plan:
    """Load and validate a plan file. With ``resolve``, every entry's run configuration is resolved too, so a plan
    that loads starts. Raises :class:`PlanError` with the file, the entry and the reason."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except (OSError, yaml.YAMLError) as exc:
        raise PlanError(f"{path}: {exc}") from None
    if not isinstance(data, dict) or not isinstance(data.get("runs"), list):
        raise PlanError(f"{path}: a plan is a mapping with a list `runs`")
    try:
        plan = Plan.model_validate(data)
    except ValidationError as exc:
        lines = []
        for err in exc.errors():
            loc = err["loc"]
            where = f"entry {data['runs'][loc[1]].get('dir', loc[1])}" if len(loc) > 1 and loc[0] == "runs" \
                and isinstance(loc[1], int) and isinstance(data["runs"][loc[1]], dict) else "plan"
            field = ".".join(str(x) for x in loc[2:]) or "-"
            lines.append(f"{where}: {field}: {err['msg']}")
        raise PlanError(f"{path}:\n  " + "\n  ".join(lines)) from None
    if resolve:
        for r in plan.runs:
            try:
                r.run_config()
            except ConfigError as exc:
                raise PlanError(f"{path}: entry {r.dir}: {exc}") from None
    return plan


def load_plan(path: Path) -> list[dict[str, Any]]:
    """The validated plan's entries in run order, as dicts (:meth:`PlanEntry.as_dict`)."""
    return [r.as_dict() for r in read_plan(path).ordered()]
