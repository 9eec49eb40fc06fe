# The lesc cluster in containers (docs/algorithm.md §5.16; docs/deployment.md).
#
#   deploy/build-image.sh                         # the image lesc:latest (no Docker Hub needed)
#   docker-compose up -d                          # router, learner, planner, 2 actors, evaluator
#   docker-compose up -d --scale actor=6          # more actors
#   docker-compose logs -f learner                # role logs also land in /runs/pointmaze/logs/
#   docker-compose down                           # SIGTERM every role: final checkpoint, MCAP closed
# (`docker compose` of the v2 plugin reads the same file.) The image is made by deploy/build-image.sh, not
# by compose: its build context is a staging directory (wheels, pinned requirements; see deploy/Dockerfile).
#
# Every role runs the command line `lesc train` gives its subprocess
# (services.run.cluster.role_argv), with the router at tcp/router:7447, the run directory on the named
# volume `runs` and the config baked into the image; tests/test_compose.py checks that.
# Clients wait for the router forever (connect/timeout_ms -1), so start order does not matter;
# shared memory is off (deploy/zenoh-client.json5), so no shm_size is needed.
# `$$` below is compose's escape for a literal `$` that the container's shell expands.
#
# Authenticated by default (issue 10): every role logs in to the router as its own user and the router
# enforces the ACL of services/transport/zenoh_auth.py. Make the credentials once, before the first `up`:
#   lesc auth init deploy/secrets --mount /secrets
# (deploy/secrets/ is git-ignored; each service reads /secrets/<role>.json5 through LESC_ZENOH_CONFIG).

x-image: &image
  image: lesc:latest       # deploy/build-image.sh [--tag lesc:latest]
  init: true               # tini as PID 1: forwards SIGTERM, reaps children
  stop_grace_period: 15s   # roles exit within 10 s of SIGTERM (docs/algorithm.md §5.9); docker then SIGKILLs

x-client: &client
  <<: *image
  depends_on: [router]     # only ordering; clients would wait for the router anyway
  volumes:
    - runs:/runs
    - ./deploy/secrets:/secrets:ro

services:
  router:
    <<: *image
    command: ["router", "--listen", "tcp/0.0.0.0:7447"]
    environment: {LESC_ZENOH_CONFIG: /secrets/router.json5}
    volumes:
      - ./deploy/secrets:/secrets:ro
    ports:
      - "7447:7447"        # for roles on other hosts: lesc actor --connect tcp/THIS_HOST:7447
    restart: unless-stopped

  learner:
    <<: *client
    # --resume latest: a restarted learner continues from its newest checkpoint (a first start,
    # with none yet, logs a warning and starts fresh); --save-buffer: with its replay buffer.
    # A crash (non-zero exit, OOM kill) restarts it; `docker kill`/`docker stop` count as a manual stop,
    # which no restart policy undoes: `docker-compose up -d learner` brings it back, from its checkpoint.
    command: ["learner", "--connect", "tcp/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml", "--resume", "latest", "--save-buffer"]
    environment: {LESC_ZENOH_CONFIG: /secrets/learner.json5}
    restart: on-failure:3  # exit 0 at the step budget is final; a crash restarts it

  planner:
    <<: *client
    command: ["planner", "--connect", "tcp/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml"]
    environment: {LESC_ZENOH_CONFIG: /secrets/planner.json5}
    restart: on-failure

  actor:
    <<: *client
    # Scalable: every replica needs its own --actor-id K (key transitions/actor-K, seed, MCAP
    # directory). Compose exposes no replica index, so K defaults to the CRC-32 of the container
    # hostname (the container id): unique per replica, and unchanged when `restart: on-failure`
    # restarts the same container, so a restarted actor rejoins under its id. Set ACTOR_ID only on a
    # single-replica service (e.g. a pinned actor on another host).
    entrypoint: ["/bin/sh", "-c"]
    command:
      - >-
        ACTOR_ID="$${ACTOR_ID:-$$(hostname | cksum | cut -d ' ' -f 1)}";
        exec lesc actor --connect tcp/router:7447 --run-dir /runs/pointmaze
        --config /app/deploy/configs/pointmaze.yaml --actor-id "$$ACTOR_ID"
    environment: {LESC_ZENOH_CONFIG: /secrets/actor.json5}
    deploy:
      replicas: 2          # `lesc train --actors 2`; override with --scale actor=N
    restart: on-failure

  evaluator:
    <<: *client
    command: ["actor", "--connect", "tcp/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml", "--actor-id", "0", "--eval"]
    environment: {LESC_ZENOH_CONFIG: /secrets/evaluator.json5}
    restart: on-failure

volumes:
  runs: {}
