# Run config of the docker-compose cluster (docker-compose.yml; docs/deployment.md).
#
# Every role is started with `--config /app/deploy/configs/pointmaze.yaml` and
# `--run-dir /runs/pointmaze`. `run` sets the Zenoh key prefix lesc/<run>/ and must be the same for
# every role of one cluster; keep it equal to the run directory's name (as `lesc train` does).
# Schedule: smaller than the paper's (200 pretrain episodes, 50k-step φ rounds; lesc_core/config.py)
# so that a laptop shows every phase within the first hour, larger than configs/quickstart.yaml.
run: pointmaze
env: lesc/PointMaze-v0
preset: lesc
seed: 0
max_env_steps: 300000
pretrain:
  episodes: 40
phi:
  round0_steps: 10000
  steps_per_round: 5000
  round_interval: 50
value:
  pretrain_steps: 5000
  catchup_steps: 1000
explore:
  hl_warmup_episodes: 50
plan:
  min_pool_episodes: 10
eval:
  every: 10000
  episodes: 10
system:
  checkpoint_every_s: 300
