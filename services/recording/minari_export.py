"""MCAP recordings → a local Minari dataset (issue 11), for offline-RL users.

Every complete episode of the recordings (finished ``.mcap`` files or ones ``lesc recover`` rebuilt) becomes
one Minari episode with:

* observations: the env's Dict observation, T + 1 entries (``observation``, ``achieved_goal`` = xy,
  ``desired_goal`` = the goal), the last one s_T from ``/lesc/final``;
* actions, rewards (the sparse −1 per step of docs/algorithm.md §2), terminations (none: training episodes run to T)
  and truncations (True at the last step);
* infos: ``xy`` and ``success`` (T + 1 entries), ``subgoal`` (the φ-space subgoal in force at each step,
  repeated for s_T) and ``hl_source`` (the codes of ``lesc_core.wire.messages.SOURCE_CODES``).

The dataset's env spec is the gymnasium registration that built the recorded env (:func:`gym_id_of`), so
``dataset.recover_environment()`` rebuilds it (``import lesc_core.envs`` registers the ids): our own ids as
they are, an adapted gymnasium-robotics id (``PointMaze_UMaze-v3`` ...) as the adapter's ``lesc/<id>``
(entry point ``lesc_core.envs.robotics:RoboticsMazeEnv``), not gymnasium-robotics' raw env of the bare id.
"""

from __future__ import annotations

from collections.abc import Iterable
from pathlib import Path
from typing import Any

import numpy as np

from lesc_core.wire.messages import SOURCE_CODES
from services.recording.replaytools import RecordedEpisode, env_id_of, load_episodes


def episode_buffer(ep: RecordedEpisode, index: int) -> Any:
    """One recorded episode as a ``minari.data_collector.EpisodeBuffer``."""
    from minari.data_collector import EpisodeBuffer

    steps = [ep.steps[t] for t in range(ep.length)]
    assert ep.final is not None
    obs = np.asarray([s["obs"] for s in steps] + [ep.final["obs"]], np.float64)
    xy = np.asarray([s["xy"] for s in steps] + [ep.final["xy"]], np.float64)
    goal = np.repeat(np.asarray(steps[0]["goal"], np.float64)[None], len(steps) + 1, axis=0)
    success = np.asarray([bool(s["success"]) for s in steps] + [bool(steps[-1]["success"])])
    subgoal = np.asarray([s.get("subgoal", [0.0, 0.0]) for s in steps] + [steps[-1].get("subgoal", [0.0, 0.0])],
                         np.float64)
    n = len(steps)
    return EpisodeBuffer(
        id=index,
        observations={"observation": obs, "achieved_goal": xy, "desired_goal": goal},
        actions=np.asarray([s["action"] for s in steps], np.float32),
        rewards=np.asarray([s["reward"] for s in steps], np.float64),
        terminations=np.zeros(n, bool),
        truncations=np.arange(n) == n - 1,
        infos={"xy": xy, "success": success, "subgoal": subgoal,
               "hl_source": np.asarray([SOURCE_CODES.get(str(s.get("hl_source", "none")), 4) for s in steps] + [4],
                                       np.uint8)},
    )


def gym_id_of(env_id: str) -> str:
    """The gymnasium id whose env the actor ran for the recorded ``env_id``: :func:`lesc_core.envs.env_spec`'s
    ``gym_id`` (the id itself for ours, ``lesc/<id>`` for an adapted gymnasium-robotics id); an id lesc does
    not know is kept as it is."""
    from lesc_core.envs import env_spec

    try:
        return env_spec(env_id).gym_id
    except KeyError:
        return env_id


def export_minari(files: Iterable[Path], dataset_id: str, author: str | None = None,
                  description: str | None = None) -> dict[str, Any]:
    """Write ``dataset_id`` into Minari's local store (``$MINARI_DATASETS_PATH`` or ``~/.minari``) and return
    what it holds: episodes, steps, skipped episodes, the env id and the dataset path."""
    import gymnasium as gym
    import minari

    import lesc_core.envs  # noqa: F401 - registers the lesc/* gymnasium ids

    episodes, meta = load_episodes(files)
    good = [ep for ep in episodes if not ep.missing()]
    if not good:
        raise ValueError("no complete episode in the recordings (run `lesc recover` on crashed .part files)")
    env_id = env_id_of(good, meta)
    if env_id is None:
        raise ValueError("the recordings name no env id")
    env = gym.make(gym_id_of(env_id))  # the adapter for adapted ids: its spec is what recover_environment makes
    buffers = [episode_buffer(ep, k) for k, ep in enumerate(good)]
    ds = minari.create_dataset_from_buffers(
        dataset_id=dataset_id, buffer=buffers, env=env, algorithm_name=f"lesc ({meta.get('preset', '?')})",
        author=author or "lesc", code_permalink="https://github.com/", description=description
        or f"lesc recordings of {env_id}, run {meta.get('run', '?')}: {len(good)} episodes")
    env.close()
    return {"dataset_id": dataset_id, "env_id": env_id, "episodes": len(good), "steps": sum(ep.length for ep in good),
            "skipped": len(episodes) - len(good), "path": str(ds.spec.data_path)}
