"""MJCF fragments of the two robots (docs/algorithm.md §2.4).

Each robot is a :class:`RobotModel`: the ``<option>``, ``<default>``, worldbody and ``<actuator>`` pieces
that :func:`lesc_core.envs.maze.build_mjcf` splices into one model, plus the numbers the env needs
(frame skip, action bounds, qpos/qvel sizes, random-start margin). Angles are in degrees.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .layouts import Robot

TORSO_Z = 0.75
"""Ant torso height at qpos0."""
ANT_HEALTHY_Z = (0.3, 1.0)
"""Fall penalty applies while the torso z is outside this interval."""


@dataclass(frozen=True)
class RobotModel:
    """One robot's MJCF pieces and constants.

    Attributes:
        name: ``"ant"`` or ``"point"``.
        option: the ``<option .../>`` element.
        default: children of the top-level ``<default>`` (joint and geom defaults).
        body: the robot's ``<body>`` tree (goes into ``<worldbody>``).
        actuator: children of ``<actuator>``.
        frame_skip: physics steps per env step.
        nq: robot qpos size (first nq entries of the model's qpos).
        nv: robot qvel size.
        qpos0: initial robot qpos, shape (nq,).
        act_low: action lower bounds, shape (act_dim,).
        act_high: action upper bounds, shape (act_dim,).
        obs_dim: length of the robot observation.
        start_margin: random-start clearance from wall/block cells (docs/algorithm.md §2.7).
        torso: name of the body whose xy is the goal space.
    """

    name: Robot
    option: str
    default: str
    body: str
    actuator: str
    frame_skip: int
    nq: int
    nv: int
    qpos0: np.ndarray
    act_low: np.ndarray
    act_high: np.ndarray
    obs_dim: int
    start_margin: float
    torso: str = "torso"


# (body name, xy sign, hip, ankle, ankle axis, ankle range in degrees), body order (docs/algorithm.md §2.4 table).
_ANT_LEGS: tuple[tuple[str, tuple[int, int], str, str, str, tuple[int, int]], ...] = (
    ("front_left_leg", (1, 1), "hip_1", "ankle_1", "-1 1 0", (30, 70)),
    ("front_right_leg", (-1, 1), "hip_2", "ankle_2", "1 1 0", (-70, -30)),
    ("back_leg", (-1, -1), "hip_3", "ankle_3", "-1 1 0", (-70, -30)),
    ("right_back_leg", (1, -1), "hip_4", "ankle_4", "1 1 0", (30, 70)),
)
_ANT_MOTOR_ORDER: tuple[str, ...] = (
    "hip_4",
    "ankle_4",
    "hip_1",
    "ankle_1",
    "hip_2",
    "ankle_2",
    "hip_3",
    "ankle_3",
)
ANT_CTRL = 16.0


def _ant_leg(name: str, sign: tuple[int, int], hip: str, ankle: str, axis: str, rng: tuple[int, int]) -> str:
    """One leg: aux segment, hip hinge + thigh along (±0.2, ±0.2, 0), ankle hinge + shin twice as long."""
    dx, dy = 0.2 * sign[0], 0.2 * sign[1]
    return f"""
      <body name="{name}" pos="0 0 0">
        <geom name="{name}_aux_geom" type="capsule" size="0.08" fromto="0 0 0 {dx} {dy} 0"/>
        <body name="{name}_thigh" pos="{dx} {dy} 0">
          <joint name="{hip}" type="hinge" pos="0 0 0" axis="0 0 1" range="-30 30"/>
          <geom name="{name}_thigh_geom" type="capsule" size="0.08" fromto="0 0 0 {dx} {dy} 0"/>
          <body name="{name}_shin" pos="{dx} {dy} 0">
            <joint name="{ankle}" type="hinge" pos="0 0 0" axis="{axis}" range="{rng[0]} {rng[1]}"/>
            <geom name="{name}_shin_geom" type="capsule" size="0.08" fromto="0 0 0 {2 * dx} {2 * dy} 0"/>
          </body>
        </body>
      </body>"""


def ant_model(solimp: tuple[float, float, float] = (0.8, 0.8, 0.01)) -> RobotModel:
    """The HESS Ant: 29-D obs, 8 motors (gear 1, ctrl ±16), timestep 0.02 RK4, frame_skip 10.

    Args:
        solimp: default geom solimp; a maze with a movable block passes (0.995, 0.995, 0.01).
    """
    si = " ".join(f"{v:g}" for v in solimp)
    default = (
        '<joint limited="true" armature="1" damping="1"/>\n'
        f'    <geom condim="3" conaffinity="0" margin="0.01" friction="1 0.5 0.5" solref="0.02 1" '
        f'solimp="{si}" density="5" rgba="0.8 0.6 0.4 1"/>'
    )
    legs = "".join(_ant_leg(*leg) for leg in _ANT_LEGS)
    body = f"""
    <body name="torso" pos="0 0 {TORSO_Z}">
      <joint name="root" type="free" limited="false" armature="0" damping="0"/>
      <geom name="torso_geom" type="sphere" size="0.25" pos="0 0 0"/>{legs}
    </body>"""
    actuator = "\n".join(
        f'    <motor name="m_{j}" joint="{j}" gear="1" ctrllimited="true" ctrlrange="-{ANT_CTRL:g} {ANT_CTRL:g}"/>'
        for j in _ANT_MOTOR_ORDER
    )
    qpos0 = np.zeros(15)
    qpos0[2] = TORSO_Z
    qpos0[3] = 1.0
    return RobotModel(
        name="ant",
        option='<option timestep="0.02" integrator="RK4"/>',
        default=default,
        body=body,
        actuator=actuator,
        frame_skip=10,
        nq=15,
        nv=14,
        qpos0=qpos0,
        act_low=np.full(8, -ANT_CTRL),
        act_high=np.full(8, ANT_CTRL),
        obs_dim=29,
        start_margin=1.0,
    )


def point_model() -> RobotModel:
    """The HESS Point: slide x/y + z hinge, kinematic step, actions [−1,1]×[−0.25,0.25], 6-D obs.

    The two motors (forward on ``ballx``, turn on ``rot``) exist only so that the compiled model has
    ``nu = 2``; the env writes qpos directly and never calls ``mj_step``.
    """
    default = (
        '<joint limited="false" armature="0" damping="0"/>\n'
        '    <geom condim="3" conaffinity="0" margin="0" friction="1 0.5 0.5" density="100" '
        'rgba="0.8 0.6 0.4 1"/>'
    )
    body = """
    <body name="torso" pos="0 0 0">
      <joint name="ballx" type="slide" pos="0 0 0" axis="1 0 0"/>
      <joint name="bally" type="slide" pos="0 0 0" axis="0 1 0"/>
      <joint name="rot" type="hinge" pos="0 0 0" axis="0 0 1"/>
      <geom name="pointbody" type="sphere" size="0.5" pos="0 0 0.5"/>
      <geom name="pointarrow" type="box" size="0.5 0.1 0.1" pos="0.6 0 0.5"/>
    </body>"""
    actuator = (
        '    <motor name="m_forward" joint="ballx" ctrllimited="true" ctrlrange="-1 1"/>\n'
        '    <motor name="m_turn" joint="rot" ctrllimited="true" ctrlrange="-0.25 0.25"/>'
    )
    return RobotModel(
        name="point",
        option='<option timestep="0.02" integrator="RK4"/>',
        default=default,
        body=body,
        actuator=actuator,
        frame_skip=1,
        nq=3,
        nv=3,
        qpos0=np.zeros(3),
        act_low=np.array([-1.0, -0.25]),
        act_high=np.array([1.0, 0.25]),
        obs_dim=6,
        start_margin=0.5,
    )


def robot_model(robot: Robot, has_block: bool = False) -> RobotModel:
    """Factory: the Ant (block mazes switch its default solimp to (0.995, 0.995, 0.01)) or the Point."""
    if robot == "ant":
        return ant_model((0.995, 0.995, 0.01) if has_block else (0.8, 0.8, 0.01))
    if robot == "point":
        return point_model()
    raise ValueError(f"unknown robot {robot!r}; expected 'ant' or 'point'")
