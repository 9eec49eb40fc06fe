"""The compose cluster for real (issue 12): skipped unless a Docker engine answers and the image exists.

CI has no engine, so there it is skipped; where one runs (docs/deployment.md §5.1), this is
``bench/compose_smoke.py`` with a small budget: up, phase train, a third actor the learner receives
from, a learner crash and a ``docker kill`` each followed by a resume from the checkpoint, the budget,
``down`` with a final checkpoint, every MCAP file finished and no volume left; ``docker-compose logs learner``
shows its progress lines."""

from __future__ import annotations

import pytest
from rich.console import Console

from bench import compose_smoke

pytestmark = pytest.mark.skipif(
    not compose_smoke.engine_answers() or not compose_smoke.image_exists("lesc:latest"),
    reason="no Docker engine answers or no image lesc:latest (deploy/build-image.sh)")


@pytest.mark.parametrize("network", ["host", "bridge"])
def test_compose_cluster_trains_scales_survives_kills_and_stops_cleanly(network: str) -> None:
    """Each shipped file as it is: docker-compose.host.yml on any engine, docker-compose.yml where the engine has
    a bridge network."""
    if network == "bridge" and not compose_smoke.engine_record()["bridge_network"]:
        pytest.skip("the engine has no bridge network (dockerd --bridge=none): docker-compose.yml cannot run")
    res = compose_smoke.smoke(steps=25000, image="lesc:latest", timeout=240, keep=False, console=Console(),
                              window=10, network=network)
    assert res["containers_up"] == 6  # router, learner, planner, 2 actors, evaluator
    assert res["logs_learner"]["progress_lines"] > 0  # `docker-compose logs learner` shows the run
    assert len(res["actor_ids"]) == 3  # the scaled actor's episodes reached the learner
    for kill in ("crash", "docker_kill"):
        k = res[kill]
        ckpt_steps = int(k["checkpoint"].rsplit("-", 1)[1])
        assert k["resumed_at_env_steps"] >= ckpt_steps > 0, k  # from its checkpoint, not from zero
        assert k["first_episode_env_steps"] >= k["resumed_at_env_steps"], k
    assert res["crash"]["restart_count"] == 1  # the restart policy brought it back
    assert res["learner_exit_code"] == 0 and res["env_steps_final"] >= 25000
    assert res["mcap"]["files"] >= 3 and res["mcap"]["finished"] == res["mcap"]["files"]
    assert res["final_checkpoint"]["env_steps"] >= 25000 and res["volumes_left"] == []
    assert res["ok"]
