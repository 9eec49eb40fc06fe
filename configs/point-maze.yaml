# The Point Maze setting that learns (R32, issue 8): `lesc train --serial --env lesc/PointMaze-v0 --preset lesc
#   --config configs/point-maze.yaml --seed S --max-env-steps 300000 --save-buffer`.
# The same run as bench/campaign.yaml's `ab/r32/PointMaze-v0-s*` entries (tests/test_configs.py holds them equal).
# Every key names the revision and the measurement behind it (docs/design.md, bench/results/).
eval:
  every: 25000      # R6: 50-episode evaluations every 25k env steps for reported curves
  episodes: 50
high:
  relabel: 0.5      # R27: hindsight goals for π_h (learn_PointMaze_R27.*)
freeze:             # R28: HESS's early stop, φ and π_l stop once the window of evaluations averages 0.9 (learn_PointMaze_R28.*)
  success: 0.9
  window: 1         # R32: one evaluation of 50 episodes, HESS's sample size; a window of 2 missed R29 s2's 1.0 at 150k
                    #   before its dip to 0.24 (learn_PointMaze_R29.*, learn_PointMaze_R32*.*)
explore:
  hl_warmup_episodes: 100   # R29: π_h acts from 150k, HESS's 300 random-subgoal episodes in all (learn_PointMaze_R29.*)
