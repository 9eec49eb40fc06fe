"""Foxglove 3-D scenes for actor recordings (issue 11): the maze, the robot's pose, the current subgoal and
the planner's exploratory decisions, as Foxglove's well-known schemas (JSON encoding, the official JSON
schemas vendored unchanged in ``services/recording/foxglove_schemas/``).

Channels (all in frame ``world``; the robot is frame ``robot``):

* ``/foxglove/maze`` (``foxglove.SceneUpdate``, once per file): floor, wall cubes (one per ``1`` cell,
  s × s × the geometry's ``wall_height`` like the MuJoCo boxes: s/2 for our mazes, gymnasium-robotics'
  maze_height·s for the adapted ones), movable blocks at their start, the goal and its success disc, and
  the robot's body, locked to frame ``robot``.
* ``/foxglove/tf`` (``foxglove.FrameTransform``, per step and for s_T): ``world`` → ``robot`` from the
  recorded xy, the Ant's torso z and quaternion or the Point's heading (identity for other robots).
* ``/foxglove/subgoal`` (``foxglove.SceneUpdate``, per decision): at exploratory decisions a sphere at the
  chosen candidate's xy; other subgoals live only in φ-space, so a label over the robot names their source.
* ``/foxglove/planner`` (``foxglove.SceneUpdate``, per decision): l_sel's landmark, the planned path to
  the goal and (when the actor asked for them) the scored candidates; cleared at non-exploratory decisions.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

SCHEMA_DIR = Path(__file__).with_name("foxglove_schemas")
MAZE_TOPIC, TF_TOPIC = "/foxglove/maze", "/foxglove/tf"
SUBGOAL_TOPIC, PLANNER_TOPIC = "/foxglove/subgoal", "/foxglove/planner"
TOPIC_SCHEMAS: dict[str, str] = {
    MAZE_TOPIC: "SceneUpdate", TF_TOPIC: "FrameTransform", SUBGOAL_TOPIC: "SceneUpdate", PLANNER_TOPIC: "SceneUpdate",
}
"""Topic -> vendored schema file (``foxglove.<name>``)."""
WORLD, ROBOT = "world", "robot"
PLANNER_IDS = ("landmark", "path", "candidates")
Message = dict[str, Any]
Color = tuple[float, float, float, float]
WALL: Color = (0.45, 0.45, 0.5, 1.0)
FLOOR: Color = (0.85, 0.9, 0.85, 1.0)
GOAL: Color = (0.1, 0.75, 0.2, 1.0)
ROBOT_C: Color = (0.2, 0.4, 0.9, 1.0)
SUBGOAL: Color = (1.0, 0.55, 0.0, 1.0)
LANDMARK: Color = (0.85, 0.1, 0.6, 1.0)


@functools.cache
def load_schema(name: str) -> dict[str, Any]:
    """The official JSON schema ``foxglove.<name>`` (e.g. ``"SceneUpdate"``) from ``foxglove_schemas/``."""
    return json.loads((SCHEMA_DIR / f"{name}.json").read_text())


def topic_schemas() -> dict[str, dict[str, Any]]:
    """Topic -> JSON schema of every Foxglove channel."""
    return {topic: load_schema(name) for topic, name in TOPIC_SCHEMAS.items()}


# ---- primitives ----------------------------------------------------------------------------------
def stamp(ns: int) -> dict[str, int]:
    """A ``time`` {sec, nsec} from nanoseconds."""
    return {"sec": int(ns) // 1_000_000_000, "nsec": int(ns) % 1_000_000_000}


def _vec(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def _pose(x: float, y: float, z: float, q: Sequence[float] = (0.0, 0.0, 0.0, 1.0)) -> dict[str, Any]:
    return {"position": _vec(x, y, z), "orientation": {"x": float(q[0]), "y": float(q[1]), "z": float(q[2]),
                                                       "w": float(q[3])}}


def _rgba(c: Color) -> dict[str, float]:
    return {"r": c[0], "g": c[1], "b": c[2], "a": c[3]}


def _box(x: float, y: float, z: float, sx: float, sy: float, sz: float, c: Color) -> dict[str, Any]:
    """A cube or sphere primitive: centre and full size."""
    return {"pose": _pose(x, y, z), "size": _vec(sx, sy, sz), "color": _rgba(c)}


def _text(x: float, y: float, z: float, text: str, c: Color = (0.1, 0.1, 0.1, 1.0)) -> dict[str, Any]:
    return {"pose": _pose(x, y, z), "billboard": True, "font_size": 14.0, "scale_invariant": True,
            "color": _rgba(c), "text": text}


def _line(points: Sequence[Sequence[float]], c: Color, thickness: float = 0.1) -> dict[str, Any]:
    return {"type": 0, "pose": _pose(0, 0, 0), "thickness": thickness, "scale_invariant": False,
            "points": [_vec(*p) for p in points], "color": _rgba(c), "colors": [], "indices": []}


def entity(ns: int, ident: str, frame_id: str = WORLD, frame_locked: bool = False,
           metadata: Mapping[str, Any] | None = None, **primitives: list[dict[str, Any]]) -> Message:
    """A ``foxglove.SceneEntity`` with every primitive list present (the schema requires them all)."""
    kinds = ("arrows", "cubes", "spheres", "cylinders", "lines", "triangles", "texts", "models")
    unknown = set(primitives) - set(kinds)
    if unknown:
        raise ValueError(f"unknown primitive kinds {sorted(unknown)}")
    return {"timestamp": stamp(ns), "frame_id": frame_id, "id": ident, "lifetime": {"sec": 0, "nsec": 0},
            "frame_locked": frame_locked, "metadata": [{"key": str(k), "value": str(v)} for k, v in
                                                       (metadata or {}).items()],
            **{k: list(primitives.get(k, [])) for k in kinds}}


def scene_update(ns: int, entities: Sequence[Message] = (), delete_ids: Sequence[str] = ()) -> Message:
    """A ``foxglove.SceneUpdate``: add or replace ``entities``, delete ``delete_ids`` (MATCHING_ID)."""
    return {"deletions": [{"timestamp": stamp(ns), "type": 0, "id": i} for i in delete_ids],
            "entities": list(entities)}


# ---- the maze ------------------------------------------------------------------------------------
def maze_update(geometry: Any, goal: Sequence[float], success_radius: float, robot: str | None, ns: int) -> Message:
    """The static scene of a :class:`~lesc_core.envs.maze.MazeGeometry`: floor, walls, blocks, goal, robot."""
    s = geometry.cell_size
    h = float(geometry.wall_height)
    x0, x1, y0, y1 = geometry.extent
    walls = [_box(x, y, h / 2, s, s, h, WALL) for x, y in geometry.centers(geometry.wall_cells())]
    blocks = [_box(x, y, h / 2, s, s, h, (0.9, 0.1, 0.1, 0.6)) for x, y in geometry.centers(geometry.block_cells())]
    gx, gy = float(goal[0]), float(goal[1])
    r = float(success_radius)
    disc = {**_box(gx, gy, 0.01, 2 * r, 2 * r, 0.02, (GOAL[0], GOAL[1], GOAL[2], 0.35)),
            "bottom_scale": 1.0, "top_scale": 1.0}
    body = 0.5 if robot == "point" else 0.25
    z_body = 0.5 if robot == "point" else 0.0
    arrow = {"pose": _pose(0, 0, z_body), "shaft_length": 2 * body, "shaft_diameter": body / 4,
             "head_length": body / 2, "head_diameter": body / 2, "color": _rgba((0.95, 0.95, 0.1, 1.0))}
    entities = [
        entity(ns, "floor", cubes=[_box((x0 + x1) / 2, (y0 + y1) / 2, -0.01, x1 - x0, y1 - y0, 0.02, FLOOR)]),
        entity(ns, "walls", metadata={"cells": len(walls), "cell_size": s}, cubes=walls),
        entity(ns, "goal", metadata={"success_radius": r}, cylinders=[disc],
               spheres=[_box(gx, gy, 0.3, 0.6, 0.6, 0.6, GOAL)], texts=[_text(gx, gy, 1.2, f"goal (r={r:g})")]),
        entity(ns, "robot", frame_id=ROBOT, frame_locked=True, metadata={"robot": robot or "?"},
               spheres=[_box(0, 0, z_body, 2 * body, 2 * body, 2 * body, ROBOT_C)], arrows=[arrow]),
    ]
    if blocks:
        entities.insert(2, entity(ns, "blocks", metadata={"note": "initial position"}, cubes=blocks))
    return scene_update(ns, entities)


# ---- the robot -----------------------------------------------------------------------------------
def robot_pose(obs: Sequence[float], robot: str | None) -> tuple[float, tuple[float, float, float, float]]:
    """(z, quaternion x, y, z, w) of the robot from its observation (qpos first): the Ant's torso z and
    quaternion (qpos[2], qpos[3:7] = w, x, y, z), the Point's heading θ = qpos[2]; else (0, identity)."""
    if robot == "ant" and len(obs) >= 7:
        w, qx, qy, qz = (float(v) for v in obs[3:7])
        n = math.sqrt(w * w + qx * qx + qy * qy + qz * qz) or 1.0
        return float(obs[2]), (qx / n, qy / n, qz / n, w / n)
    if robot == "point" and len(obs) >= 3:
        th = float(obs[2])
        return 0.0, (0.0, 0.0, math.sin(th / 2), math.cos(th / 2))
    return 0.0, (0.0, 0.0, 0.0, 1.0)


def frame_transform(xy: Sequence[float], obs: Sequence[float], robot: str | None, ns: int) -> Message:
    """A ``foxglove.FrameTransform`` world → robot."""
    z, q = robot_pose(obs, robot)
    return {"timestamp": stamp(ns), "parent_frame_id": WORLD, "child_frame_id": ROBOT,
            "translation": _vec(xy[0], xy[1], z), "rotation": {"x": q[0], "y": q[1], "z": q[2], "w": q[3]}}


def _score_color(u: float) -> Color:
    """Low score blue → high score yellow."""
    u = min(max(u, 0.0), 1.0)
    return (0.15 + 0.85 * u, 0.25 + 0.65 * u, 0.9 - 0.8 * u, 0.8)


# ---- decisions -----------------------------------------------------------------------------------
def landmark_xy(request: Mapping[str, Any], reply: Mapping[str, Any]) -> list[float]:
    """World xy of l_sel: the path node whose φ it is, or the goal when no path was found (l_sel = φ(g))."""
    l_sel = reply.get("l_sel")
    path = reply.get("path") or []
    if l_sel is None or not path:
        return [float(v) for v in request["goal"]]
    best = min(path, key=lambda n: sum((float(a) - float(b)) ** 2 for a, b in zip(n["phi"], l_sel, strict=True)))
    return [float(v) for v in best["xy"]]


class SceneBuilder:
    """Turns an actor's step records and planner decisions into Foxglove messages.

    Args:
        robot: ``"ant"``, ``"point"`` or None (the body drawn at frame ``robot``).
        c: decision period (the actor decides at every ``t % c == 0`` of a training episode).
        maze: (geometry, goal, success_radius) or None when the env has no known layout.
        oriented: obs starts with the robot's qpos (our Point: x, y, θ; the Ant: x, y, z, quaternion);
            otherwise the transform's rotation is the identity.
    """

    def __init__(self, robot: str | None, c: int, maze: tuple[Any, Sequence[float], float] | None = None,
                 oriented: bool = True) -> None:
        self.robot, self.c, self.maze = robot, int(c), maze
        self._pose_kind = robot if oriented else None
        self._pending: tuple[str, int, Mapping[str, Any], Mapping[str, Any] | None] | None = None

    @classmethod
    def for_config(cls, cfg: Any) -> SceneBuilder:
        """From a :class:`~lesc_core.config.RunConfig`: the env's spec and geometry, with the layout, cell
        size, goal and success radius of ``env_kwargs`` when it overrides them."""
        import lesc_core.envs as envs

        lookup = getattr(envs, "env_spec", None)  # also the adapted gymnasium-robotics ids, where present
        try:
            spec = lookup(cfg.env) if lookup is not None else envs.ENV_SPECS[cfg.env]
            geometry = envs.geometry_of(cfg.env)
        except KeyError:
            return cls(None, cfg.task.c)
        kw = dict(cfg.env_kwargs)
        if "layout" in kw or "cell_size" in kw:
            geometry = envs.MazeGeometry(kw.get("layout", spec.grid), float(kw.get("cell_size", spec.cell_size)))
        goal = tuple(kw.get("goal") or spec.goal)
        oriented = (spec.robot, spec.obs_dim) in {("point", 6), ("ant", 29), ("ant", 104)}
        return cls(spec.robot, cfg.task.c, (geometry, goal, float(kw.get("success_radius", spec.success_radius))),
                   oriented)

    def static(self, ns: int) -> list[tuple[str, Message]]:
        """The once-per-file messages (the maze scene; none without a known layout)."""
        if self.maze is None:
            return []
        return [(MAZE_TOPIC, maze_update(*self.maze, self.robot, ns))]

    def on_decision(self, request: Mapping[str, Any], reply: Mapping[str, Any] | None) -> None:
        """Keep a planner decision (it precedes the step record of the same t)."""
        self._pending = (str(request.get("episode")), int(request.get("t", -1)), request, reply)

    def on_step(self, record: Mapping[str, Any], ns: int) -> list[tuple[str, Message]]:
        """The robot's transform, and at a decision step the subgoal and planner scenes."""
        out = [(TF_TOPIC, frame_transform(record["xy"], record["obs"], self._pose_kind, ns))]
        t, source = int(record["t"]), str(record.get("hl_source", "none"))
        decision = record.get("kind") == "train" and source != "none" and t % self.c == 0
        pending, self._pending = self._pending, None
        if decision:
            reply = None
            if pending and pending[:2] == (str(record["episode"]), t) and source == "explore":
                reply = pending[3]
            out += self._decision(record, source, pending[2] if reply else None, reply, ns)
        elif t == 0:  # an episode without decisions (pretrain, flat): clear the previous episode's
            out += [(SUBGOAL_TOPIC, scene_update(ns, delete_ids=["subgoal"])),
                    (PLANNER_TOPIC, scene_update(ns, delete_ids=PLANNER_IDS))]
        return out

    def on_final(self, xy: Sequence[float], obs: Sequence[float], ns: int) -> list[tuple[str, Message]]:
        """The transform of s_T."""
        return [(TF_TOPIC, frame_transform(xy, obs, self._pose_kind, ns))]

    def _decision(self, record: Mapping[str, Any], source: str, request: Mapping[str, Any] | None,
                  reply: Mapping[str, Any] | None, ns: int) -> list[tuple[str, Message]]:
        meta = {"episode": record["episode"], "t": record["t"], "source": source,
                "subgoal_phi": json.dumps([round(float(v), 4) for v in record["subgoal"]])}
        chosen = (reply or {}).get("chosen") or {}
        if request is None or reply is None or "x" not in chosen:
            g = record["subgoal"]
            sub = entity(ns, "subgoal", frame_id=ROBOT, frame_locked=True, metadata=meta,
                         texts=[_text(0, 0, 1.6, f"{source} subgoal (φ-space {g[0]:.1f}, {g[1]:.1f})")])
            return [(SUBGOAL_TOPIC, scene_update(ns, [sub])), (PLANNER_TOPIC, scene_update(ns, delete_ids=PLANNER_IDS))]
        cx, cy = float(chosen["x"]), float(chosen["y"])
        alpha = float(reply.get("alpha") or 0.0)
        meta |= {"alpha": f"{alpha:.3f}", "score": f"{float(chosen.get('score', 0.0)):.3f}"}
        sub = entity(ns, "subgoal", metadata=meta, spheres=[_box(cx, cy, 0.4, 0.8, 0.8, 0.8, SUBGOAL)],
                     texts=[_text(cx, cy, 1.3, f"explore subgoal α={alpha:.2f}")])
        lx, ly = landmark_xy(request, reply)
        x, y = record["xy"]
        path = [[float(x), float(y), 0.15]] + [[float(n["xy"][0]), float(n["xy"][1]), 0.15]
                                              for n in reply.get("path") or []]
        planner = [
            entity(ns, "landmark", metadata={"path_found": reply.get("path_found"), "v_sel": reply.get("v_sel")},
                   spheres=[_box(lx, ly, 0.5, 1.0, 1.0, 1.0, LANDMARK)], texts=[_text(lx, ly, 1.5, "l_sel")]),
            entity(ns, "path", metadata={"nodes": len(path) - 1},
                   lines=[_line(path, (LANDMARK[0], LANDMARK[1], LANDMARK[2], 0.7))] if len(path) > 1 else []),
        ]
        cands = reply.get("candidates") or {}
        deletions: list[str] = []
        if cands.get("xy"):
            scores = [float(v) for v in cands.get("score") or [0.0] * len(cands["xy"])]
            lo, hi = min(scores), max(scores)
            spheres = [_box(p[0], p[1], 0.1, 0.25, 0.25, 0.25, _score_color((sc - lo) / (hi - lo) if hi > lo else 1.0))
                       for p, sc in zip(cands["xy"], scores, strict=True)]
            planner.append(entity(ns, "candidates", metadata={"n": len(spheres)}, spheres=spheres))
        else:
            deletions.append("candidates")
        return [(SUBGOAL_TOPIC, scene_update(ns, [sub])), (PLANNER_TOPIC, scene_update(ns, planner, deletions))]
