# The lesc cluster in containers (docs/algorithm.md §5.16; docs/deployment.md).
#
#   deploy/build-image.sh                         # the image lesc:latest (no Docker Hub needed)
#   docker-compose up -d                          # router, learner, planner, 2 actors, evaluator
#   docker-compose up -d --scale actor=6          # more actors
#   docker-compose logs -f learner                # role logs also land in /runs/pointmaze/logs/
#   docker-compose down                           # SIGTERM every role: final checkpoint, MCAP closed
# This file is for an engine with its default bridge network. For an engine without bridges (dockerd
# --bridge=none --iptables=false, as in docs/deployment.md §5.1) use docker-compose.host.yml, the same
# cluster on the host's network: `docker-compose -f docker-compose.host.yml up -d`.
# (`docker compose` of the v2 plugin reads the same file.) The image is made by deploy/build-image.sh, not
# by compose: its build context is a staging directory (wheels, pinned requirements; see deploy/Dockerfile).
#
# Every role runs the command line `lesc train` gives its subprocess
# (services.run.cluster.role_argv), with the router at tcp/router:7447, the run directory on the named
# volume `runs` and the config deploy/configs/pointmaze.yaml (mounted over the image's copy, LESC_CONFIGS);
# tests/test_compose.py checks that.
# Clients wait for the router forever (connect/timeout_ms -1), so start order does not matter;
# shared memory is off (deploy/zenoh-client.json5), so no shm_size is needed.
#
# Authenticated by default (issue 10): every role logs in to the router as its own user and the router
# enforces the ACL of services/transport/zenoh_auth.py. Make the credentials once, before the first `up`:
#   lesc auth init deploy/secrets --mount /secrets          (as root: the files go to the containers' uid)
# or, for mTLS, `lesc auth init deploy/secrets --mount /secrets --tls` and LESC_SCHEME=tls.
# (deploy/secrets/ is git-ignored; each service reads /secrets/<role>.json5 through LESC_ZENOH_CONFIG).

x-image: &image
  image: ${LESC_IMAGE:-lesc:latest}   # deploy/build-image.sh [--tag lesc:latest]
  init: true               # tini as PID 1: forwards SIGTERM, reaps children
  stop_grace_period: 15s   # roles exit within 10 s of SIGTERM (docs/algorithm.md §5.9); docker then SIGKILLs

x-client: &client
  <<: *image
  depends_on: [router]     # only ordering; clients would wait for the router anyway
  volumes:
    - runs:/runs
    - ${LESC_SECRETS:-./deploy/secrets}:/secrets:ro
    - ${LESC_CONFIGS:-./deploy/configs}:/app/deploy/configs:ro   # edit the run's config without a rebuild

services:
  router:
    <<: *image
    command: ["router", "--listen", "${LESC_SCHEME:-tcp}/0.0.0.0:7447"]
    environment: {LESC_ZENOH_CONFIG: /secrets/router.json5}
    volumes:
      - ${LESC_SECRETS:-./deploy/secrets}:/secrets:ro
    ports:
      # the host's loopback only by default; to take roles from other hosts (lesc actor --connect
      # tcp/THIS_HOST:7447), publish it on every interface: LESC_ROUTER_BIND=0.0.0.0 docker-compose up -d;
      # LESC_PORT: another host port (the containers reach the router at router:7447 whatever it is)
      - "${LESC_ROUTER_BIND:-127.0.0.1}:${LESC_PORT:-7447}:7447"
    restart: unless-stopped

  learner:
    <<: *client
    # --resume latest: a restarted learner continues from its newest checkpoint (a first start,
    # with none yet, logs a warning and starts fresh); --save-buffer: with its replay buffer.
    # A crash (non-zero exit, OOM kill) restarts it; `docker kill`/`docker stop` count as a manual stop,
    # which no restart policy undoes: `docker-compose up -d learner` brings it back, from its checkpoint.
    command: ["learner", "--connect", "${LESC_SCHEME:-tcp}/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml", "--resume", "latest", "--save-buffer"]
    environment: {LESC_ZENOH_CONFIG: /secrets/learner.json5}
    restart: on-failure:3  # exit 0 at the step budget is final; a crash restarts it

  planner:
    <<: *client
    command: ["planner", "--connect", "${LESC_SCHEME:-tcp}/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml"]
    environment: {LESC_ZENOH_CONFIG: /secrets/planner.json5}
    restart: on-failure

  actor:
    <<: *client
    # Scalable: every replica needs its own actor id K (key transitions/actor-K, seed, MCAP directory).
    # Compose exposes no replica index, so `--actor-id auto` takes the CRC-32 of the container id
    # (services/run/actor_id.py): unique per replica, and unchanged when `restart: on-failure` restarts
    # the same container, so a restarted actor rejoins under its id.
    command: ["actor", "--connect", "${LESC_SCHEME:-tcp}/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml", "--actor-id", "auto"]
    environment: {LESC_ZENOH_CONFIG: /secrets/actor.json5}
    deploy:
      replicas: 2          # `lesc train --actors 2`; override with --scale actor=N
    restart: on-failure

  evaluator:
    <<: *client
    command: ["actor", "--connect", "${LESC_SCHEME:-tcp}/router:7447", "--run-dir", "/runs/pointmaze",
              "--config", "/app/deploy/configs/pointmaze.yaml", "--actor-id", "0", "--eval"]
    environment: {LESC_ZENOH_CONFIG: /secrets/evaluator.json5}
    restart: on-failure

volumes:
  runs: {}
