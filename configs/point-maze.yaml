# The Point setting: `lesc train --serial --env lesc/PointMaze-v0 --preset lesc --config configs/point-maze.yaml
#   --seed S --max-env-steps 300000 --save-buffer`. Every key names its revision; docs/experiments.md gives the
#   measurement behind each.
eval:
  every: 25000      # R6: 50-episode reported evaluations every 25k env steps
  episodes: 50
high:
  relabel: 0.5      # R27: hindsight goals for π_h
freeze:             # R33: HESS's early stop on validation episodes the report never shows: the mean of the last 5
  success: 0.9      #   validation evaluations of 10 episodes (HESS's values, the defaults) reaches 0.9
explore:
  hl_warmup_episodes: 100   # R29: π_h acts from 150k, HESS's 300 random-subgoal episodes in all
