# The quick start (`make run`): a small schedule on a short task, so that every phase and role runs and the agent
# visibly learns within minutes on 2 cores. The task is Point Maze with the goal at the end of the first corridor,
# (8, 0), 8 m from the start; the paper's goal, (0, 8) around the U, takes about 250k steps (the Point results).
# The paper-scale defaults (200 pretrain episodes, 50k-step φ rounds, ...) are in lesc_core/config.py.
utd:
  profile: default   # low UTD 0.4 (the paper's 1.0 is the default since R5): a quick start, not a result
pretrain:
  episodes: 6
phi:
  round0_steps: 2000
  steps_per_round: 1000
  round_interval: 10
value:
  pretrain_steps: 1000
  catchup_steps: 200
explore:
  hl_warmup_episodes: 10
plan:
  min_pool_episodes: 4
eval:
  every: 5000
  episodes: 10
env_kwargs:
  goal: [8.0, 0.0]   # the end of the first corridor
