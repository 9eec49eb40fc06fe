# The Ant setting: `lesc train --serial --env lesc/AntMaze-v0 --preset lesc --config configs/ant-maze.yaml
#   --seed S --max-env-steps 1000000 --save-buffer`. Every key names its revision; docs/experiments.md gives the
#   measurement behind each.
eval:
  every: 25000         # R6: 50-episode reported evaluations every 25k env steps
  episodes: 50
low:
  relative_goal: true  # R21: π_l sees g − φ(s) ...
  egocentric: true     # ... and not its own xy
plan:
  edges: experienced   # R22: only graph edges a pool episode travelled
task:
  r_min: 6             # R23: exploratory candidates outside 2δ of φ(s)
high:
  relabel: 0.5         # R27: hindsight goals for π_h
freeze:                # R33: HESS's early stop on validation episodes the report never shows: the mean of the
  success: 0.9         #   last 5 validation evaluations of 10 episodes (freeze.window, freeze.episodes: HESS's
                       #   values, the defaults) reaches 0.9
phi:
  xy_floor: 1          # R31: a φ that folds the U pays
