"""What the supervisor of a local cluster reads and shows: :class:`StatusBoard` (the roles' newest ``status/**``
messages, the learner's checked against the boot it started), :class:`ProgressWatch` (a learner that makes no
progress) and :func:`status_table` (the live view of ``lesc train``)."""

from __future__ import annotations

import time
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

from rich.table import Table

from lesc_core.config import RunConfig
from lesc_core.wire import messages as wire

if TYPE_CHECKING:
    from services.run.cluster import Child

__all__ = ["ProgressWatch", "StatusBoard", "status_table"]


@dataclass
class StatusBoard:
    """The roles' newest ``status/**`` messages as the supervisor reads them, and two moments of the run's train
    phase: when the supervisor first saw it, with the env steps it starts from (``train_start``, or where a
    resumed learner first reported), and when an update count last moved (the low learner's own count in a
    split run, not the copy the learner relays). With ``learner_boot``, a learner status of any other boot
    (a forgery, or a learner this supervisor did not start) is dropped and counted in ``refused``."""

    sub: Any
    split: bool = False
    clock: Callable[[], float] = time.monotonic
    learner_boot: Callable[[], str | None] = lambda: None  # the boot of the learner started last
    refused: Counter[str] = field(default_factory=Counter)
    statuses: dict[str, dict[str, Any]] = field(default_factory=dict)
    train_seen: tuple[float, int] | None = None
    first_steps: int | None = None  # the env steps of the first learner status seen
    updates_moved: float | None = None
    _updates: tuple[Any, ...] | None = None

    def poll(self) -> dict[str, Any]:
        """Take the messages that arrived; returns the learner's newest status (empty before the first)."""
        for msg in self.sub.poll():
            try:
                name = msg.key.split("/", 1)[1]
                if name == "learner/0":  # it decides the stop: only a valid LearnerStatus counts
                    st = wire.decode_json(msg.payload, wire.LearnerStatus).model_dump(by_alias=True)
                    if self.learner_boot() not in (None, st["boot"]):
                        self.refused["learner_status_other_boot"] += 1
                        continue
                else:
                    st = wire.loads_bounded(msg.payload, "status")
                if isinstance(st, dict):
                    self.statuses[name] = st
            except Exception:  # noqa: BLE001, S112 - no status message may stop the supervisor (issue 10)
                continue
        lrn = self.statuses.get("learner/0", {})
        now = self.clock()
        if self.first_steps is None and lrn:
            self.first_steps = int(lrn.get("env_steps", 0))
        if self.train_seen is None and lrn.get("phase") == "train":
            self.train_seen = (now, max(int(lrn.get("train_start", 0)), self.first_steps or 0))
        ups = lrn.get("updates", {})
        mark = (sum(v for k, v in ups.items() if not (self.split and k == "low")),
                self.statuses.get("lowlearner/0", {}).get("updates_low"))
        if mark != self._updates:
            self._updates, self.updates_moved = mark, now
        return lrn

    def train_rate(self) -> dict[str, float | None]:
        """``train_wall_s``: from the train phase's first status to the last update count that moved (at the
        budget, the last owed update); ``train_env_steps_per_s``: the env steps of that span over it (None, None
        when the train phase was never seen)."""
        if self.train_seen is None or self.updates_moved is None:
            return {"train_wall_s": None, "train_env_steps_per_s": None}
        t0, steps0 = self.train_seen
        wall = max(self.updates_moved - t0, 1e-9)
        steps = int(self.statuses.get("learner/0", {}).get("env_steps", 0)) - steps0
        return {"train_wall_s": wall, "train_env_steps_per_s": steps / wall}



def status_table(statuses: dict[str, dict[str, Any]], children: dict[str, Child], cfg: RunConfig,
                 t_start: float) -> Table:
    """The live view: one title line for the learner and one row per process (state, restarts, rates, notes)."""
    lrn = statuses.get("learner/0", {})
    elapsed = max(time.monotonic() - t_start, 1e-9)
    env_steps = lrn.get("env_steps", 0)
    ups = sum(lrn.get("updates", {}).values())
    title = (f"{cfg.env} · {cfg.preset} · phase {lrn.get('phase', '?')} · {env_steps:,}/{cfg.max_env_steps:,} steps"
             f" · {env_steps / elapsed:.0f} steps/s · {ups / elapsed:.0f} updates/s"
             f" · replay {lrn.get('buffer_transitions', 0):,} · p {lrn.get('p', 0):.2f}")
    table = Table(title=title, expand=True)
    for col in ("process", "state", "restarts", "env steps/s", "lag", "planner p50/p99 ms", "fallbacks", "notes"):
        table.add_column(col)
    counters = lrn.get("counters", {})
    drops = sum(v for k, v in counters.items() if "drop" in k or "malformed" in k or "gap" in k)
    for name, child in children.items():
        key = {"evaluator": "evaluator/0", "lowlearner": "lowlearner/0"}.get(name, name.replace("-", "/", 1))
        st = statuses.get(key, {})
        state = "up" if child.alive() else f"exit {child.exit_codes[-1] if child.exit_codes else '?'}"
        note = ""
        if name == "learner":
            v = lrn.get("versions", {})
            note = f"drops {drops} · w{v.get('actor', 0)}/{v.get('planner', 0)} φ{v.get('phi', 0)}"
        elif name == "planner":
            pst = statuses.get("planner/0", {})
            note = f"pool {pst.get('pool_episodes', 0)} eps" + ("" if pst.get("ready") else " · warming")
        elif name == "lowlearner":
            note = f"low updates {st.get('updates_low', 0):,} · φ{st.get('phi_version', '?')}"
        elif name == "evaluator":
            last = st.get("last_eval_success")
            note = f"eval {last:.2f}" if last is not None else "no eval yet"
        sps = f"{st['env_steps_per_s']:.0f}" if "env_steps_per_s" in st else ""
        lag = str(st.get("version_lag", "")) if st else ""
        pl = ""
        if st.get("planner_ms_p50") is not None:
            pl = f"{st['planner_ms_p50']:.1f}/{st['planner_ms_p99']:.1f}"
        fb = str(sum(st.get("fallbacks", {}).values())) if st else ""
        table.add_row(name, state, str(child.restarts), sps, lag, pl, fb, note)
    return table


class ProgressWatch:
    """Flags a run whose learner has made no progress (phase, env steps, updates) for ``stall_s``."""

    def __init__(self, stall_s: float | None, clock: Any = time.monotonic) -> None:
        self.stall_s, self.clock = stall_s, clock
        self._mark: tuple[Any, ...] | None = None
        self._since = clock()

    def stalled(self, lrn: dict[str, Any]) -> bool:
        mark = (lrn.get("phase"), lrn.get("env_steps"), sum(lrn.get("updates", {}).values()),
                lrn.get("env_steps_received"))
        now = self.clock()
        if mark != self._mark:
            self._mark, self._since = mark, now
        return bool(self.stall_s) and now - self._since > float(self.stall_s or 0)

    def describe(self, lrn: dict[str, Any]) -> str:
        return (f"stalled: no progress for {self.clock() - self._since:.0f} s (phase {lrn.get('phase', '?')}, "
                f"env_steps {lrn.get('env_steps', 0):,}, allowed {lrn.get('env_steps_allowed', 0):,}, "
                f"received {lrn.get('env_steps_received', 0):,}, learner: {lrn.get('idle_reason') or 'working'})")
