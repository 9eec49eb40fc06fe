"""Episode assembly: TransitionBatches in, complete :class:`~lesc_core.agent.replay.Episode` s out (algorithm.md §5.5).

Batches of one actor process (``actor``, ``boot``: a *stream*) carry consecutive ``seq`` numbers, and an
episode belongs to the stream that began it: one stream's batches can neither confirm a gap in another's nor
touch another's episodes, even under the same episode id (issue 35). A gap (confirmed by
the next batch, see :meth:`EpisodeAssembler.feed`) drops the episode in progress (``episodes_dropped_gap``)
and counts the batches that never came (``batches_lost``); a replayed or out-of-line batch is dropped
alone; an episode silent for ``stale_s`` is dropped
(``episodes_dropped_stale``); only complete episodes of exactly T steps come out.
"""

from __future__ import annotations

from collections import Counter
from dataclasses import dataclass, field

import numpy as np

from lesc_core.agent.replay import Episode
from lesc_core.wire import messages as wire


@dataclass
class _Partial:
    """An episode being assembled from its batches."""

    actor: str
    boot: str
    kind: str
    next_t: int = 0
    parts: list[dict[str, np.ndarray]] = field(default_factory=list)
    last_seen: float = 0.0
    weights_version: int = 0


class EpisodeAssembler:
    """Joins each actor's batches into episodes of ``horizon`` steps, counting what it must drop."""

    def __init__(self, horizon: int, counters: Counter[str], stale_s: float = 120.0, hold_s: float = 1.0) -> None:
        self.T, self.counters, self.stale_s, self.hold_s = horizon, counters, stale_s, hold_s
        self._partials: dict[tuple[str, str, str], _Partial] = {}  # (actor, boot, episode id)
        self._last_seq: dict[tuple[str, str], int] = {}
        # a batch that jumped ahead of its stream, held until the next batch says whether the jump was a
        # real loss (the next one follows it) or an out-of-line batch (the next one follows the stream)
        self._pending: dict[tuple[str, str], tuple[wire.BatchHeader, dict[str, np.ndarray], float]] = {}

    def _drop_stream(self, stream: tuple[str, str]) -> None:
        for key in [k for k in self._partials if k[:2] == stream]:
            del self._partials[key]
            self.counters["episodes_dropped_gap"] += 1

    def is_replay(self, h: wire.BatchHeader) -> bool:
        """Whether :meth:`feed` would drop this batch as a replay: its ``seq`` is at or behind its stream's last."""
        last = self._last_seq.get((h.actor, h.boot))
        return last is not None and h.seq <= last

    def feed(self, h: wire.BatchHeader, arrays: dict[str, np.ndarray], now: float) -> list[tuple[str, Episode]]:
        """Add one decoded batch; returns the (episode id, episode) pairs it completes (usually none or one).

        A batch at or behind its stream's last ``seq`` is a replay and is dropped alone
        (``batches_replayed``). A batch ahead of ``last + 1`` is held: if the stream's next batch follows
        it, the jump was a real loss (``seq_gaps``, ``batches_lost``, the episode in progress is dropped);
        if the next batch follows the stream instead, the held one was out of line (a forgery or a stray)
        and only it is dropped (``batches_out_of_line``), so one forged ``seq`` cannot destroy real data."""
        stream = (h.actor, h.boot)
        last = self._last_seq.get(stream)
        held = self._pending.pop(stream, None)
        if last is None or h.seq == last + 1:
            if held is not None:
                self.counters["batches_out_of_line"] += 1
            self._last_seq[stream] = h.seq
            ep = self._add(h, arrays, now, after_gap=False)
            return [(h.episode, ep)] if ep is not None else []
        if self.is_replay(h):
            self.counters["batches_replayed"] += 1
            if held is not None:
                self._pending[stream] = held
            return []
        if held is not None and h.seq == held[0].seq + 1:  # the jump is confirmed: batches were lost
            out = self._confirm_gap(stream, held[0], held[1], now)
            self._last_seq[stream] = h.seq
            ep = self._add(h, arrays, now, after_gap=False)
            return out + ([(h.episode, ep)] if ep is not None else [])
        if held is not None:
            self.counters["batches_out_of_line"] += 1
        self._pending[stream] = (h, arrays, now)
        return []

    def _confirm_gap(self, stream: tuple[str, str], h: wire.BatchHeader, arrays: dict[str, np.ndarray],
                     now: float) -> list[tuple[str, Episode]]:
        self.counters["seq_gaps"] += 1
        self.counters["batches_lost"] += h.seq - self._last_seq[stream] - 1
        self._drop_stream(stream)
        self._last_seq[stream] = h.seq
        ep = self._add(h, arrays, now, after_gap=True)
        return [(h.episode, ep)] if ep is not None else []

    def _add(self, h: wire.BatchHeader, arrays: dict[str, np.ndarray], now: float,
             after_gap: bool) -> Episode | None:
        key = (h.actor, h.boot, h.episode)
        part = self._partials.get(key)
        if after_gap and h.t0 != 0:  # the batch after a gap belongs to the dropped episode
            return None
        if part is None:
            if h.t0 != 0:
                self.counters["batches_orphaned"] += 1
                return None
            part = _Partial(h.actor, h.boot, h.kind, weights_version=h.weights_version)
            self._partials[key] = part
        if h.t0 != part.next_t:
            self.counters["batches_out_of_order"] += 1
            del self._partials[key]
            return None
        part.parts.append(arrays)
        part.next_t += h.n
        part.last_seen = now
        if not h.final:
            return None
        del self._partials[key]
        if part.next_t != self.T:
            self.counters["episodes_wrong_length"] += 1
            return None
        cat = {k: np.concatenate([p[k] for p in part.parts]) for k in wire.TRANSITION_FIELDS if k != "goal"}
        return Episode(
            obs=np.concatenate([cat["obs"], arrays["final_obs"]]), xy=np.concatenate([cat["xy"], arrays["final_xy"]]),
            action=cat["action"], reward=cat["reward"], success=cat["success"].astype(bool),
            hl_action=cat["hl_action"], hl_t0=cat["hl_t0"], hl_source=cat["hl_source"], kind=part.kind,
            goal=arrays["goal"], actor=part.actor, weights_version=part.weights_version,
        )

    def drop_stale(self, now: float) -> list[tuple[str, Episode]]:
        """Drop episodes silent for ``stale_s``; a held batch older than ``hold_s`` is taken as a real gap
        (its stream went quiet, e.g. rate-limited, so no next batch will confirm it). Returns the episodes
        that such a batch completes."""
        for key in [k for k, p in self._partials.items() if now - p.last_seen > self.stale_s]:
            del self._partials[key]
            self.counters["episodes_dropped_stale"] += 1
        out: list[tuple[str, Episode]] = []
        for stream in [s for s, (_h, _a, t) in self._pending.items() if now - t > self.hold_s]:
            h, arrays, _t = self._pending.pop(stream)
            out += self._confirm_gap(stream, h, arrays, now)
        return out
