# Issue 33: the Ant and Point settings (configs/*.yaml, the freeze decided on validation episodes) on seeds they
# were not chosen on, the four mazes not yet run, Ant Maze U seeds 0-2 again under the same setting, and the
# paper's ablations (ii) and (iv). In order, two at a time:
#   lesc campaign run lesc_lab/heldout.yaml --root ~/lesc-runs --jobs 2
runs:
  - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s3, env: lesc/AntMaze-v0, preset: lesc, seed: 3,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s4, env: lesc/AntMaze-v0, preset: lesc, seed: 4,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_PointMaze, dir: heldout/PointMaze-v0-s3, env: lesc/PointMaze-v0, preset: lesc, seed: 3,
     steps: 300000, config: configs/point-maze.yaml}
  - {group: heldout_PointMaze, dir: heldout/PointMaze-v0-s4, env: lesc/PointMaze-v0, preset: lesc, seed: 4,
     steps: 300000, config: configs/point-maze.yaml}
  - {group: heldout_AntPush, dir: heldout/AntPush-v0-s0, env: lesc/AntPush-v0, preset: lesc, seed: 0,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMazeW, dir: heldout/AntMazeW-v0-s0, env: lesc/AntMazeW-v0, preset: lesc, seed: 0,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntFourRooms, dir: heldout/AntFourRooms-v0-s0, env: lesc/AntFourRooms-v0, preset: lesc, seed: 0,
     steps: 2000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMazeImages, dir: heldout/AntMazeImages-v0-s0, env: lesc/AntMazeImages-v0, preset: lesc,
     seed: 0, steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s1, env: lesc/AntMaze-v0, preset: lesc, seed: 1,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze, dir: heldout/AntMaze-v0-s2, env: lesc/AntMaze-v0, preset: lesc, seed: 2,
     steps: 1000000, config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze_ablations, dir: heldout/AntMaze-v0-fixed-alpha-0.5-s0, env: lesc/AntMaze-v0,
     preset: fixed-alpha-0.5, seed: 0, steps: 1000000, compare: [heldout/AntMaze-v0-s0], config: configs/ant-maze.yaml}
  - {group: heldout_AntMaze_ablations, dir: heldout/AntMaze-v0-prospect-only-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, compare: [heldout/AntMaze-v0-s0], config: configs/ant-maze.yaml}
