"""The planner role: answers ``planner/select`` with Algorithm 1 + Eqs. 4–8 over a pool mirror.

It keeps copies of φ, V and the RND pair (``weights/planner`` bundles) and the most recent
``pool_episodes`` episodes (``pool/new``; with ``pretrain.keep_episodes`` the pretraining episodes are never
evicted, R20), with φ of every pool state (per φ version) and the
discounted novelty N (Eq. 6, per RND version), and under ``plan.edges = experienced`` (R22) the
:class:`~lesc_core.planning.reach.ReachIndex` of the pool's paths. A request is answered ``warming`` until it holds a
bundle and ``min_pool_episodes`` episodes. The computation itself is
:func:`lesc_core.planning.planner_core.plan_subgoal`.
"""

from __future__ import annotations

import threading
import time
import traceback
from collections import Counter, OrderedDict
from typing import Any

import numpy as np

from lesc_core.agent.factory import planner_nets
from lesc_core.agent.nets import PhiNet, RNDNets, ValueNet
from lesc_core.config import RunConfig
from lesc_core.envs import env_spec
from lesc_core.planning.decision import PlanPool, PlanQuery, PlanSettings, SubgoalDecision
from lesc_core.planning.measures import discounted_novelty
from lesc_core.planning.planner_core import plan_subgoal
from lesc_core.planning.reach import ReachIndex, steps_for_tau
from lesc_core.wire import bundles as B
from lesc_core.wire import messages as wire
from lesc_core.wire.bundles import load_into
from lesc_core.wire.transport import Transport

Models = tuple[PhiNet, RNDNets, ValueNet]


class Planner:
    """Landmark planner over a pool mirror; ``serve()`` installs the query handler."""

    def __init__(self, config: RunConfig, transport: Transport, seed_offset: int = 7) -> None:
        self.cfg, self.tx = config, transport
        self._config_hash = config.config_hash()
        self._bundle_boot: str | None = None  # the learner process the bundle versions come from
        spec = env_spec(config.env)
        self.D, self.T, self.c = spec.obs_dim, config.horizon(), config.task.c
        self.xy_goal_space = not spec.top_down_view  # Images zeroes obs[0:2]: use the nearest pool state
        self.rng = np.random.default_rng(config.seed + seed_offset)
        self.phi, self.rnd, self.value = self._new_models()
        self.value_fn = self.value.value_fn_for(self.phi.phi_numpy)
        self._back: Models | None = None  # staging set for refresh()
        self.versions = {"phi": -1, "v": -1, "rnd": -1, "bundle": -1, "pool_episodes": 0}
        # episode id -> {"obs", "xy", and per bundle version "phi", "nov", "ver"}
        self.pool: OrderedDict[str, dict[str, Any]] = OrderedDict()
        self.counters: Counter[str] = Counter()
        self._dirty = True
        self._pool_obs = np.zeros((0, self.D), np.float32)
        self._pool_xy = np.zeros((0, 2), np.float32)
        self._pool_phi = np.zeros((0, 2), np.float32)
        self._pool_nov = np.zeros(0, np.float32)
        self._weights_sub = transport.subscribe("weights/planner", newest_only=True)
        self._pool_sub = transport.subscribe("pool/new", maxsize=4096)
        self.latencies_ms: list[float] = []
        self.refresh_on_query = True  # serial mode; a planner process refreshes from its own loop
        self._lock = threading.Lock()  # held by a query, or by the swap at the end of a refresh
        self._reach: ReachIndex | None = None  # R22, kept up to date with the pool
        self.reach_index()  # built now, before any pool episode, so none can be missed between two threads

    def serve(self) -> None:
        self.tx.serve("planner/select", self.handle)

    def _new_models(self) -> Models:
        """The planner holds networks, not learners: no optimiser, no target, no training state."""
        return planner_nets(self.cfg, self.D)

    # ------------------------------------------------------------------ inputs
    def _decode_into(self, payload: bytes, models: Models
                     ) -> dict[str, int] | None:
        """Load a newer planner bundle into ``models``; its versions, or None (old, or malformed: counted)."""
        phi, rnd, value = models
        try:
            header, tensors = wire.decode_weights(payload)
            if not wire.of_this_run(header, B.PLANNER, self.D, self.cfg.run, self._config_hash):
                self.counters["foreign_weights"] += 1  # another run or configuration: never loaded
                return None
            if header.version <= self.versions["bundle"] and header.boot == self._bundle_boot:
                return None  # old; a restarted learner (new boot) restarts its versions lower
            self._bundle_boot = header.boot
            load_into(phi.net, tensors, B.PHI)
            load_into(value.net, tensors, B.VALUE)
            load_into(rnd.predictor, tensors, B.RND_PREDICTOR)
            load_into(rnd.target, tensors, B.RND_TARGET)
        except Exception:  # noqa: BLE001 - counted as malformed; the old bundle stays in use
            self.counters["malformed_weights"] += 1
            return None
        return {"bundle": header.version, "phi": header.phi_version, "v": header.v_version, "rnd": header.rnd_version}

    def load_weights(self, payload: bytes) -> bool:
        """Load a bundle into the networks queries use (synchronous; :meth:`refresh` stages instead)."""
        with self._lock:
            versions = self._decode_into(payload, (self.phi, self.rnd, self.value))
            if versions is None:
                return False
            self.versions.update(versions)
            self._dirty = True
            return True

    def resume_state(self) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        """The networks queries use (a bundle's tensors) and the versions and random stream, for a serial run's
        checkpoint; the pool is not in it (a resumed planner fetches it from the learner, algorithm.md §5.8)."""
        versions = {k: int(v) for k, v in self.versions.items() if k != "pool_episodes"}
        tensors = B.pack({B.PHI: self.phi.net, B.VALUE: self.value.net, B.RND_PREDICTOR: self.rnd.predictor,
                          B.RND_TARGET: self.rnd.target})
        return tensors, {"rng": self.rng.bit_generator.state, "versions": versions}

    def load_resume_state(self, tensors: dict[str, np.ndarray], state: dict[str, Any]) -> None:
        """Continue from :meth:`resume_state`: the same networks and versions, so the bundle a resumed run plans
        with is the one the uninterrupted run had, not the learner's newest."""
        with self._lock:
            load_into(self.phi.net, tensors, B.PHI)
            load_into(self.value.net, tensors, B.VALUE)
            load_into(self.rnd.predictor, tensors, B.RND_PREDICTOR)
            load_into(self.rnd.target, tensors, B.RND_TARGET)
            self.versions.update({k: int(v) for k, v in state["versions"].items()})
            self.rng.bit_generator.state = state["rng"]
            self._dirty = True

    def add_pool_episode(self, payload: bytes) -> bool:
        try:
            header, arrays = wire.decode_pool(payload, self.D)
        except Exception:  # noqa: BLE001 - a bad pool message is counted, never fatal (issue 10)
            self.counters["malformed_pool"] += 1
            return False
        pinned = self.cfg.pretrain.keep_episodes and header.kind == "pretrain"  # R20: never evicted
        self.pool[header.episode] = {"obs": arrays["obs"].astype(np.float32), "xy": arrays["xy"], "ver": -1,
                                     "pinned": pinned}
        if self._reach is not None:
            self._reach.add(header.episode, arrays["xy"])
        while len(self.pool) > self.cfg.plan.pool_episodes:
            oldest = next((k for k, v in self.pool.items() if not v.get("pinned")), None)
            if oldest is None:
                oldest = next(iter(self.pool))
            del self.pool[oldest]
            if self._reach is not None:
                self._reach.remove(oldest)
        self._dirty = True
        return True

    def catch_up(self) -> None:
        """A (re)started planner: fetch the newest bundle and every pool episode (algorithm.md §5.8)."""
        if self.versions["bundle"] < 0:
            blob = self.tx.query("weights/planner/latest", b"", timeout=1.0)
            if blob:
                self.load_weights(blob)
        raw = self.tx.query("pool/manifest", b"", timeout=1.0)
        if not raw:
            return
        try:
            ids = [str(i) for i in wire.loads_bounded(raw, "pool manifest")]
        except (wire.WireError, TypeError):
            self.counters["malformed_manifest"] += 1
            return
        for eid in ids[-self.cfg.plan.pool_episodes:]:
            if eid not in self.pool:
                blob = self.tx.query(f"pool/get/{eid}", eid.encode(), timeout=1.0)
                if blob:
                    self.add_pool_episode(blob)

    def refresh(self) -> None:
        """Take new weights and pool episodes and rebuild the caches, off the query lock.

        A new bundle is loaded into a staging set of networks and every cache is computed with it
        while queries keep being answered from the current (φ, V, RND, pool) — consistent with each
        other; the lock is held only to swap the finished set in (double buffering). Only the thread
        that calls ``refresh`` mutates the pool."""
        msg = self._weights_sub.latest()
        pool = self._pool_sub.poll()
        if msg is None and not pool and not self._dirty:
            return
        staged, versions = None, None
        if msg is not None:
            staged = self._back or self._new_models()
            versions = self._decode_into(msg.payload, staged)
            if versions is None:
                staged = None
        for m in pool:
            self.add_pool_episode(m.payload)
        models = staged or (self.phi, self.rnd, self.value)
        ver = versions["bundle"] if versions else self.versions["bundle"]
        arrays = self._build_arrays(models, ver) if (staged or self._dirty) else None
        reach = self.reach_index()
        if reach is not None:
            reach.table()  # the union, rebuilt here off the query lock
        with self._lock:
            if staged is not None and versions is not None:
                self._back = (self.phi, self.rnd, self.value)
                self.phi, self.rnd, self.value = staged
                self.value_fn = self.value.value_fn_for(self.phi.phi_numpy)
                self.versions.update(versions)
            if arrays is not None:
                self._install(arrays)

    def _build_arrays(self, models: Models, ver: int
                      ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray] | None:
        """φ and N (Eq. 6) of every pool state under bundle ``ver``; episodes already computed for
        ``ver`` are reused. None while there is no bundle or no pool."""
        if ver < 0 or not self.pool:
            return None
        phi, rnd, _ = models
        for ep in list(self.pool.values()):
            if ep["ver"] != ver:
                ep["phi"] = phi.phi_numpy(ep["obs"])
                # Eq. 6 along the state's own episode, never past s_T; N̄ (R1) unless novelty.form = "sum"
                ep["nov"] = discounted_novelty(rnd.errors(rnd.features(ep["obs"], ep["xy"])), self.c, self.cfg.gamma,
                                               normalized=self.cfg.novelty.form == "mean")
                ep["ver"] = ver
        eps = list(self.pool.values())
        return (np.concatenate([e["obs"] for e in eps]), np.concatenate([e["xy"] for e in eps]).astype(np.float32),
                np.concatenate([e["phi"] for e in eps]).astype(np.float32),
                np.concatenate([e["nov"] for e in eps]).astype(np.float32))

    def rebuild_caches(self) -> None:
        """Rebuild φ and N of every pool state now, with the current networks: for tools and tests that
        fill ``pool`` directly (the running planner rebuilds off the query lock in :meth:`refresh`)."""
        self._dirty = True
        self._rebuild_caches()

    @property
    def pool_xy(self) -> np.ndarray:
        """xy of every cached pool state, (P, 2), in the order of the decision's indices."""
        return self._pool_xy

    @property
    def pool_phi(self) -> np.ndarray:
        """φ of every cached pool state, (P, 2)."""
        return self._pool_phi

    @property
    def pool_novelty(self) -> np.ndarray:
        """N (Eq. 6; N̄ under R1) of every cached pool state, (P,)."""
        return self._pool_nov

    @property
    def pool_obs(self) -> np.ndarray:
        """Observation of every cached pool state, (P, D)."""
        return self._pool_obs

    @property
    def pool_size(self) -> int:
        """Number of cached pool states."""
        return int(len(self._pool_obs))

    def _rebuild_caches(self) -> None:
        """Synchronous cache rebuild with the current networks (tools and tests that fill the pool directly)."""
        if not self._dirty:
            return
        arrays = self._build_arrays((self.phi, self.rnd, self.value), self.versions["bundle"])
        if arrays is None:
            return
        with self._lock:
            self._install(arrays)

    def _install(self, arrays: tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]) -> None:
        """Make built caches the ones queries use (caller holds the lock)."""
        self._pool_obs, self._pool_xy, self._pool_phi, self._pool_nov = arrays
        self.versions["pool_episodes"] = len(self.pool)
        self._dirty = False

    @property
    def ready(self) -> bool:
        """A bundle and ≥ ``min_pool_episodes`` episodes whose caches queries can use."""
        return self.versions["bundle"] >= 0 and self.versions["pool_episodes"] >= self.cfg.plan.min_pool_episodes

    def reach_index(self) -> ReachIndex | None:
        """R22's index of the pool's paths under the current ``plan`` settings, or None with ``edges = value``.

        Built with the planner (or from the whole pool when a tool changes ``plan`` settings), then kept up to date
        episode by episode."""
        plan = self.cfg.plan
        if plan.edges != "experienced":
            return None
        steps = plan.reach_steps or steps_for_tau(plan.tau, self.cfg.gamma)
        if self._reach is None or (self._reach.cell, self._reach.steps) != (plan.reach_cell, steps):
            index = ReachIndex(plan.reach_cell, steps)
            for eid, ep in list(self.pool.items()):
                index.add(eid, ep["xy"])
            self._reach = index
        return self._reach

    def state_xy(self, obs: np.ndarray) -> np.ndarray:
        """s_t's place for R22: obs[0:2], or (Images) the xy of the pool state nearest in φ."""
        if self.xy_goal_space:
            return np.asarray(obs[0:2], np.float64)
        phi = self.phi.phi_numpy(obs[None])[0]
        return self._pool_xy[int(np.argmin(np.linalg.norm(self._pool_phi - phi, axis=1)))].astype(np.float64)

    # ------------------------------------------------------------------ the query
    def goal_phi(self, obs: np.ndarray, goal_xy: np.ndarray) -> np.ndarray:
        """φ(g) (algorithm.md §3.8 step 3): s_t with obs[0:2] = g, or (Images) the pool state nearest g."""
        if self.xy_goal_space:
            x = obs.copy()
            x[0:2] = goal_xy
            return self.phi.phi_numpy(x[None])[0]
        j = int(np.argmin(np.linalg.norm(self._pool_xy - goal_xy, axis=1)))
        return self._pool_phi[j]

    def decide(self, obs: np.ndarray, goal_xy: np.ndarray, want_candidates: bool = False,
               count_reach_cut: bool = False) -> SubgoalDecision:
        """One active choice from ``obs`` toward ``goal_xy`` under ``self.cfg`` (its ``plan.l_sel`` rule too);
        ``count_reach_cut`` (tools) also counts the edges R22 cut, at the cost of V on every pair."""
        reach = self.reach_index()
        query = PlanQuery(
            obs=obs, goal_phi=self.goal_phi(obs, goal_xy), phi=self.phi.phi_numpy(obs[None])[0],
            xy=self.state_xy(obs) if reach is not None else None, goal_xy=goal_xy if reach is not None else None,
            want_candidates=want_candidates, count_reach_cut=count_reach_cut,
        )
        pool = PlanPool(obs=self._pool_obs, phi=self._pool_phi, novelty=self._pool_nov,
                        xy=self._pool_xy if reach is not None else None, reach=reach)
        # from self.cfg at every decision: tools (lesc_lab/plan_probe.py) swap the planner's settings between calls
        return plan_subgoal(self.rng, query, pool, PlanSettings.from_config(self.cfg), self.value_fn)

    def handle(self, payload: bytes) -> bytes:
        """SelectRequest bytes → SelectReply bytes; never raises."""
        t0 = time.perf_counter()
        try:
            req = wire.decode_json(payload, wire.SelectRequest)
        except wire.WireError as exc:
            self.counters["malformed_select"] += 1
            return wire.encode_json(wire.SelectReply(request_id="", status="error", message=str(exc)))
        try:
            if self.refresh_on_query:
                self.refresh()
                if not self.ready:
                    self.catch_up()  # e.g. a resumed serial run: fetch the bundle and the pool
                    self.refresh()
            with self._lock:
                reply = self._answer(req)
        except Exception as exc:  # a bug must not take the planner down; count and report it
            self.counters["errors"] += 1
            reply = wire.SelectReply(request_id=req.request_id, status="error",
                                     message=f"{type(exc).__name__}: {exc}\n{traceback.format_exc(limit=3)}")
        self.latencies_ms.append((time.perf_counter() - t0) * 1e3)
        if len(self.latencies_ms) > 10_000:
            del self.latencies_ms[:5000]
        return wire.encode_json(reply)

    def _answer(self, req: wire.SelectRequest) -> wire.SelectReply:
        versions = {k: int(v) for k, v in self.versions.items()}
        if not self.ready:
            self.counters["warming"] += 1
            return wire.SelectReply(request_id=req.request_id, status="warming", versions=versions)
        obs = np.asarray(req.obs, np.float32)
        if obs.shape != (self.D,):
            raise ValueError(f"obs has {obs.shape}, expected ({self.D},)")
        d = self.decide(obs, np.asarray(req.goal, np.float32), req.want_candidates)
        self.counters[d.status] += 1
        path = [{"kind": n.kind, "phi": np.asarray(n.phi).tolist(),
                 "xy": (self._pool_xy[n.index].tolist() if n.index >= 0 else list(req.goal)),
                 "v_from_s": float(n.v_from_s)} for n in d.path]
        chosen: dict[str, float] = {}
        if d.chosen is not None:
            ch = d.chosen
            chosen = {"P": ch.P, "N": ch.N, "P_norm": ch.P_norm, "N_norm": ch.N_norm, "score": ch.score,
                      "x": float(self._pool_xy[ch.index][0]), "y": float(self._pool_xy[ch.index][1])}
        candidates: dict[str, list[Any]] | None = None
        if d.candidates is not None:
            cs = d.candidates
            candidates = {"phi": np.asarray(cs.phi).tolist(), "xy": self._pool_xy[cs.index].tolist(),
                          "P": np.asarray(cs.P).tolist(), "N": np.asarray(cs.N).tolist()}
        return wire.SelectReply(
            request_id=req.request_id, status=d.status, path_found=d.path_found, l_sel=d.l_sel.tolist(),
            alpha=d.alpha, v_sel=d.v_sel, path=path,
            subgoal=None if d.subgoal is None else d.subgoal.tolist(),
            action=None if d.action is None else d.action.tolist(), chosen=chosen,
            n_candidates=d.n_candidates, n_landmarks=d.n_landmarks, versions=versions,
            timings_ms=d.timings_ms, candidates=candidates,
        )
