"""lesc_core — the pure LESC algorithm: environments, networks, learners, planner and schemas.

No sockets and no files live here; ``services`` wires these roles to Zenoh, MCAP and the CLI.
The paper's pure functions are re-exported at the top level.
"""

from lesc_core.agent.representation import triplet_loss
from lesc_core.planning.landmarks import LandmarkChoice, farthest_point_sampling, select_landmark
from lesc_core.planning.measures import (
    balance_coefficient,
    discounted_novelty,
    normalize_unit,
    prospect,
    select_subgoal,
)

__all__ = [
    "LandmarkChoice",
    "balance_coefficient",
    "discounted_novelty",
    "farthest_point_sampling",
    "normalize_unit",
    "prospect",
    "select_landmark",
    "select_subgoal",
    "triplet_loss",
]
