# The learning campaign of issue 8: one resumable command runs (or continues) every entry in order,
#   python bench/campaign.py --root ~/lesc-runs --jobs 2
# Finished runs are skipped, unfinished ones resume from their newest valid checkpoint (with the buffer).
# `group` runs are reported together as bench/results/<group>.{png,csv,json} and <group>_diag.png.
# `args` are extra `lesc train` arguments. The A/B rows keep every other setting at its old value, so each
# row changes one revision against the committed baseline named in `baseline`.

runs:
  # --- A/B of the spec revisions (same seed as their baselines, 10-episode evals as the baselines had)
  - {group: learn_AntMaze_R1, dir: ab/r1/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 250000, eval_episodes: 10, baseline: learn_AntMaze_paperutd,
     args: [--set, eval.every=20000, --set, phi.lam_early=0.001, --set, phi.align_on_commit=false,
            --set, novelty.form=mean]}
  - {group: learn_AntMaze_R2, dir: ab/r2/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 250000, eval_episodes: 10, baseline: learn_AntMaze_paperutd,
     args: [--set, eval.every=20000, --set, phi.lam_early=0.001, --set, phi.align_on_commit=false,
            --set, novelty.form=sum, --set, value.delta=3, --set, plan.tau=63, --set, task.n_cov=40]}
  - {group: learn_PointMaze_s2_R34, dir: ab/r34/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, eval_episodes: 10, baseline: learn_PointMaze_s2,
     args: [--set, eval.every=10000, --set, utd.profile=default, --set, novelty.form=sum,
            --set, high.action_scale=8, --set, task.r_g=8]}
