# The Ant Maze (U) setting (R31, issue 8): `lesc train --serial --env lesc/AntMaze-v0 --preset lesc
#   --config configs/ant-maze.yaml --seed S --max-env-steps 1000000 --save-buffer`.
# The same run as bench/campaign.yaml's `ab/r31/AntMaze-v0-s*` entries (tests/test_configs.py holds them equal).
# Every key names the revision and the measurement behind it (docs/design.md, bench/results/).
eval:
  every: 25000         # R6: 50-episode evaluations every 25k env steps for reported curves
  episodes: 50
low:
  relative_goal: true  # R21: π_l sees g − φ(s) ...
  egocentric: true     # ... and not its own xy (route_walk_AntMaze_*_r21-*.json)
plan:
  edges: experienced   # R22: only graph edges a pool episode travelled (plan_probe_AntMaze_r22_114k.json)
task:
  r_min: 6             # R23: exploratory candidates outside 2δ of φ(s) (plan_probe_AntMaze_r22_383k_rmin.json)
high:
  relabel: 0.5         # R27: hindsight goals for π_h (learn_AntMaze_R27.*: seed 1 0.92 at 1M)
freeze:                # R28: HESS's early stop (frozen, seed 1 ran 261 env steps/s against 47)
  success: 0.9
  window: 2
phi:
  xy_floor: 1          # R31: a φ that folds the U pays (phi_fold_AntMaze-v0_s2_*.json: 13.1 m → 1.2 m)
