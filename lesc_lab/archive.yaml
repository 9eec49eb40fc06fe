# The archive of the experiment plan: its finished, retired and parked entries. Their records stay in
# bench/results/ (one report per group); read them back for reports and status with
#   python -m lesc_lab.campaign --plan lesc_lab/archive.yaml --report-only
#   python -m lesc_lab.campaign --plan lesc_lab/archive.yaml --status --all
# `retired` / `parked` says what became of an entry and why; `resume_force` why a run resumed with --force.
# `group` runs are reported together as bench/results/learning/<group>.{png,csv,json} and <group>_diag.png.
# `args` are extra `lesc train` arguments. The A/B rows keep every other setting at its old value, so each
# row changes one revision against the committed baseline named in `baseline`.

runs:
  # --- A/B of the spec revisions (same seed as their baselines, 10-episode evals as the baselines had)
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R1, dir: ab/r1/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 250000, eval_episodes: 10, baseline: learn_AntMaze_paperutd,
     args: [--set, eval.every=20000, --set, phi.lam_early=0.001, --set, phi.align_on_commit=false,
            --set, novelty.form=mean]}
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R2, dir: ab/r2/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 250000, eval_episodes: 10, baseline: learn_AntMaze_paperutd,
     args: [--set, eval.every=20000, --set, phi.lam_early=0.001, --set, phi.align_on_commit=false,
            --set, novelty.form=sum, --set, value.delta=3, --set, plan.tau=63, --set, task.n_cov=40]}
  - {retired: "results committed, run directory removed",
     group: learn_PointMaze_s2_R34, dir: ab/r34/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, eval_episodes: 10, baseline: learn_PointMaze_s2,
     args: [--set, eval.every=10000, --set, utd.profile=default, --set, novelty.form=sum,
            --set, high.action_scale=8, --set, task.r_g=8]}
  # R3 and R4 apart on Point seed 2 (the R3 + R4 row above: no success by 200k where the baseline had 1.0)
  - {retired: "results committed, run directory removed",
     group: learn_PointMaze_s2_R3, dir: ab/r3/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, eval_episodes: 10, baseline: learn_PointMaze_s2,
     args: [--set, eval.every=10000, --set, utd.profile=default, --set, novelty.form=sum]}
  - {retired: "results committed, run directory removed",
     group: learn_PointMaze_s2_R4, dir: ab/r4/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, eval_episodes: 10, baseline: learn_PointMaze_s2,
     args: [--set, eval.every=10000, --set, utd.profile=default, --set, novelty.form=sum,
            --set, phi.lam_early=0.001, --set, phi.align_on_commit=false, --set, high.action_scale=8,
            --set, task.r_g=8]}

  # R8 (RND on xy on the Ant tasks): both rows branch from one checkpoint of the first long Ant run (400k steps,
  # RND on the observation, kept in archive/), the same seed and state; only rnd.input differs. 10-episode evals.
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R8, dir: ab/r8-obs/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 475000, eval_episodes: 10, fork: archive/AntMaze-v0-lesc-s0-rndobs/checkpoints/ckpt-000400000,
     args: [--set, eval.every=25000, --set, rnd.input=obs]}
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R8, dir: ab/r8-xy/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 475000, eval_episodes: 10, fork: archive/AntMaze-v0-lesc-s0-rndobs/checkpoints/ckpt-000400000,
     args: [--set, eval.every=25000, --set, rnd.input=xy]}
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R8, dir: ab/r8-obsnorm/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 475000, eval_episodes: 10, fork: archive/AntMaze-v0-lesc-s0-rndobs/checkpoints/ckpt-000400000,
     args: [--set, eval.every=25000, --set, rnd.input=obs_norm]}
  # R9 (landmarks from the whole buffer, so the pretraining episodes stay in the pool, and n_cov 100), from the
  # same 400k checkpoint with RND on the observation as in the r8-obs row
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R9, dir: ab/r9-pool/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 450000, eval_episodes: 10, fork: archive/AntMaze-v0-lesc-s0-rndobs/checkpoints/ckpt-000400000,
     args: [--set, eval.every=25000, --set, rnd.input=obs, --set, plan.pool_episodes=2000, --set, task.n_cov=100]}
  # R8 + R9 together (which became the Ant Maze U defaults), from the same checkpoint
  - {retired: "results committed, run directory removed",
     group: learn_AntMaze_R9, dir: ab/r89/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 450000, eval_episodes: 10, fork: archive/AntMaze-v0-lesc-s0-rndobs/checkpoints/ckpt-000400000,
     args: [--set, eval.every=25000]}

  # R10: π_h takes over after 100 random-subgoal training episodes instead of HESS's 300. With the
  # 200 pretraining episodes first, 300 left π_h only 50k on-policy steps before the 300k evaluation on Point
  # Maze; training success jumped from 0.3-0.5 to 0.75-1.0 at the takeover on all three seeds.
  - {retired: "stopped at 187k, R10 alone not adopted",
     group: learn_PointMaze_R10, dir: ab/r10/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100]}
  - {retired: "stopped at 132k, R10 alone not adopted",
     group: learn_PointMaze_R10, dir: ab/r10/PointMaze-v0-lesc-s0, env: lesc/PointMaze-v0, preset: lesc,
     seed: 0, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100]}
  - {retired: "stopped at 132k, R10 alone not adopted",
     group: learn_PointMaze_R10, dir: ab/r10/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc,
     seed: 1, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100]}

  # R10 + R4: the same warm-up with the ±8 box and r_g = 8. The evaluator's failures at 300k
  # (`lesc_lab/eval_checkpoint.py --trace`) end with π_h pinned at a box corner (a_h = (−20, −20)) next to the
  # goal; R3 + R4 together had reached 0.9 at 260k on this seed.
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R10_R4, dir: ab/r10-r4/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100, --set, high.action_scale=8,
            --set, task.r_g=8]}
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R10_R4, dir: ab/r10-r4/PointMaze-v0-lesc-s0, env: lesc/PointMaze-v0, preset: lesc,
     seed: 0, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100, --set, high.action_scale=8,
            --set, task.r_g=8]}
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R10_R4, dir: ab/r10-r4/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc,
     seed: 1, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100, --set, high.action_scale=8,
            --set, task.r_g=8]}

  # R11: π_h with automatic entropy (target −2 in the squashed space) instead of HESS's fixed
  # α_h = 0.2. With R10 + R4, seed 1 oscillates along the bottom corridor with π_h flipping between the box
  # corners (−8, 8) and (8, −8) (`lesc_lab/eval_checkpoint.py --trace 2` at 249k); a saturated tanh collapses
  # log π, so a tuned α pulls the mean off the corners, which a fixed 0.2 against −20-per-segment rewards does not.
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R11, dir: ab/r11/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc,
     seed: 1, steps: 300000, baseline: learn_PointMaze_R10_R4,
     args: [--set, eval.every=25000, --set, explore.hl_warmup_episodes=100, --set, high.action_scale=8,
            --set, task.r_g=8, --set, high.auto_entropy=true]}

  # R12: the low level sees g − φ(s) (`low.relative_goal=true`) instead of the absolute g, with the
  # chosen defaults otherwise. Swapping levels between s2's 282k (eval 1.0) and 300k (0.36) checkpoints
  # (`lesc_lab/eval_checkpoint.py --swap-from ... --swap low|high`, `eval_swap_PointMaze_s2.jsonl`): the 300k π_l
  # drops the 282k agent to 0.58, the 300k π_h only to 0.88, so the low level moved most; a translation-
  # invariant goal input should keep π_l's behaviour when φ and the visited region shift.
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R12, dir: ab/r12/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc,
     seed: 2, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, low.relative_goal=true]}
  - {retired: "results committed; run directory lost",
     group: learn_PointMaze_R12, dir: ab/r12/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc,
     seed: 1, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, low.relative_goal=true]}
  - {retired: "not run: R12 not adopted on s1 and s2",
     group: learn_PointMaze_R12, dir: ab/r12/PointMaze-v0-lesc-s0, env: lesc/PointMaze-v0, preset: lesc,
     seed: 0, steps: 300000, baseline: learn_PointMaze_final,
     args: [--set, eval.every=25000, --set, low.relative_goal=true]}

  # R14: prospect only (α = 0, the paper's `prospect-only` ablation, its best variant on Ant Maze U),
  # alone and with n_cov 40, branched from Ant Maze U s0's 818k checkpoint (kept in archive/); the control is
  # long/AntMaze-v0-lesc-s0 itself over 818k–868k (same state and seed). Offline on that checkpoint
  # (`lesc_lab/plan_probe.py --variant`, plan_probe_AntMaze_818k.json, 300 decisions on the same draws) the chosen
  # candidate is +0.26 m along the maze under the defaults (α 0.31), +0.89 m with α = 0 and +2.72 m with
  # α = 0 and n_cov 40 (no path in 68 % of decisions, so l_sel = g and prospect pulls toward φ(g)).
  # The A/B window is 818k–868k (bench/results/learning/learn_AntMaze_R14_ab.json: mean max travel 8.08 m against the
  # control's 6.82 m); the prospect-only branch then goes on to 1M as the paper's ablation on this seed.
  - {retired: "results committed; run directory lost",
     group: learn_AntMaze_R14, dir: ab/r14-prospect/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000, args: [--set, eval.every=25000]}
  - {retired: "results committed; run directory lost",
     group: learn_AntMaze_R14, dir: ab/r14-prospect-ncov40/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 868000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, task.n_cov=40]}
  # R15: prospect only and the planner at every decision (explore.p_fixed = 1), same fork and window.
  # In the R14 prospect branch π_h's segments (25 % of them at p = 0.73, no success yet) moved the Ant −0.25 m
  # along the maze each (`plan_probe.py --decisions 0 --episodes 100` on its 868k checkpoint), its exploratory
  # ones +0.37 m.
  - {retired: "results committed; run directory lost",
     group: learn_AntMaze_R14, dir: ab/r15-prospect-p1/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 868000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0]}
  # R16: R15 with l_sel the last path node within τ (`plan.l_sel=farthest_reachable`), which the state α had
  # undone (plan_probe_AntMaze_514k.json); with α = 0 it only moves the prospect target. Offline on R15's 868k
  # checkpoint (200 decisions, same draws): candidate +2.15 m along the maze (84 % gain) against +1.54 m (67 %).
  # Result (learn_AntMaze_R14_ab.json, plan_probe --decisions 0 --episodes 100 at 868k): episode progress along
  # the maze 7.11 m (R15 6.89, R14 6.38, s0 before the fork 5.36), subgoals reached 0.33; no success.
  - {retired: "results committed; run directory lost",
     group: learn_AntMaze_R14, dir: ab/r16-prospect-p1-far/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 868000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable]}

  # --- long runs with the chosen defaults (R1 mean novelty, R3 λ = 0.1 + alignment, R5 paper UTD, R2 and R8 on
  # the Ant tasks, R9 on Ant Maze U; the first Ant s0 run, RND on the observation, was stopped at 438k and kept
  # in archive/, a second one, started with R8 alone, at 43k (pretraining) when R9 was adopted),
  # R17: RND on the achieved goal xy (rnd.input=xy) instead of the standardised observation (R8).
  # Offline on s0's 1.115M buffer (lesc_lab/rnd_input.py, bench/results/probes/rnd_input_AntMaze_1115k.json; fresh RNDs,
  # 20k updates): Spearman(e, visitation density) −0.06 obs_norm, −0.75 xy; e on the pool's farthest 0.1 % along
  # the maze ×1.07 obs_norm, ×2.70 xy; a pure-novelty choice moves the candidate −0.19 m (obs_norm) or +0.75 m (xy)
  # along the maze. R8 had chosen obs_norm by Euclidean max travel, which cannot tell the U's arms apart.
  # Same fork and window as R14–R16; the control is s0 (lesc, obs_norm) over 818k–868k.
  # Result (bench/results/learning/learn_AntMaze_R17_ab.json): episode progress along the maze 4.26 m (lesc + xy) and
  # 2.87 m (novelty only + xy) over 818k–868k, 4.14 / 3.50 m over 868k–892.5k, against R16's 7.11 m; mean max
  # travel 4.95 / 3.34 m against s0's 6.82 m. The branch's own xy RND at 892.5k (rnd_input.py --own,
  # rnd_input_AntMaze_R17_892k_own.json) scores the U's dead end behind the start 1.19× its pool mean and the
  # first 4 m ahead 0.78×, so from the start local choices step back. Not adopted; both stopped at 892.5k.
  - {retired: "stopped at 892.5k: R17 not adopted",
     group: learn_AntMaze_R17, dir: ab/r17-xy/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 918000, baseline: learn_AntMaze_final, fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, rnd.input=xy]}
  - {retired: "stopped at 892.5k: R17 not adopted",
     group: learn_AntMaze_R17, dir: ab/r17-xy-novelty/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: novelty-only, seed: 0, steps: 918000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, rnd.input=xy]}
  # R18: low-level hindsight relabel (low.relabel = 0.5: half of each low-level batch takes a
  # subgoal reached later in its segment) on top of R16. lesc_lab/route_walk.py on s0's 818k checkpoint: an oracle
  # route leads the low level only to 11.6 m from the goal (deterministic, lead 2 m), from (8, 4), (8, 8) or
  # (4, 8) it makes 0.0–0.1 m; 30k more low-level updates on the same buffer: 11.2 m plain, 10.7 m relabelled.
  # Result over 818k–868k (learn_AntMaze_R18_ab.json): episode progress along the maze 7.69 m (R16 7.11 m), best
  # episode 9.93 m (8.62 m); the stored training frontier moved from 8.79 m to 7.97 m from the goal (R16: not at
  # all); the oracle from (8, 2) / (8, 4) now walks 2.98 / 1.41 m (R16's 868k low level 0.99 / 0.32 m;
  # route_walk_AntMaze_868k_*.json). Run on to 977k (stopped there): progress 8.09 m (868k–918k),
  # 7.35 m (918k–977k), best episode 11.39 m, frontier 6.62 m from the goal; eval 0.0 throughout.
  # R18b, the same on `lesc` itself (state α, adaptive p), to 931.5k: progress 5.37 / 5.48 m, frontier unmoved.
  - {retired: "stopped at 1,131,500: the R20 A/B's control arm, its planner found no path from 1.1M",
     group: learn_AntMaze_R14, dir: ab/r18-relabel/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 2000000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5, --set, pretrain.keep_episodes=false]}
  # R21: the low level on relative goals, and without its position. An oracle high level showed that π_l walks
  # only where training episodes have been (route_walk on s0's 818k checkpoint: 0.0–0.3 m from (8, 4) with
  # subgoals 2 m ahead), and that the turn is where the episodes stall (R20's arm at 1.2M,
  # route_walk_AntMaze_1200k_r20-keep-pretrain.json). φ is close to linear in xy on the Ant
  # (bench/results/probes/phi_jacobian_AntMaze_r20_1344k.json: a linear fit in xy has R² 0.95, and the local Jacobian
  # turns by at most 29° between cells), so the offset g − φ(s) names about the same xy direction anywhere in
  # the maze. Two arms from zero on R18_zero's setting, same seed; R18_zero below is the control at equal steps.
  - {retired: "stopped at 249k: relative goals with xy in the input walk no further than R18_zero",
     group: learn_AntMaze_R21, dir: ab/r21-relative/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R18_zero,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5, --set, low.relative_goal=true]}
  - {retired: "stopped at 456k, results committed; run directory lost",
     group: learn_AntMaze_R21, dir: ab/r21-egocentric/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R18_zero,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5, --set, low.relative_goal=true,
            --set, low.egocentric=true]}
  # R21 + Algorithm 1's own l_sel (nearest), forked from the egocentric arm at 245k: there the oracle walks the Ant
  # 7.4–7.6 m with subgoals 2 m ahead but 3.0–3.8 m with subgoals 4 m ahead (route_walk_AntMaze_245k_
  # r21-egocentric_leads.json), and farthest_reachable's candidates lie 4.0 m out (nearest: 2.0 m).
  - {retired: "stopped at 280k: subgoals reached 0.69 but progress 4.30 m against the fork's 4.91 m",
     group: learn_AntMaze_R21, dir: ab/r21-ego-nearest/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R18_zero,
     fork: archive/r21-ego/checkpoints/ckpt-000245000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=nearest, --set, low.relabel=0.5, --set, low.relative_goal=true,
            --set, low.egocentric=true]}
  # The same fork with farthest_reachable kept and the candidate radius halved (r_g 20 → 10 φ-units ≈ 2 m).
  - {retired: "stopped at 380k: 5.04 m over 245k–380k against the fork's 4.96 m",
     group: learn_AntMaze_R21, dir: ab/r21-ego-rg10/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R18_zero,
     fork: archive/r21-ego/checkpoints/ckpt-000245000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5, --set, low.relative_goal=true,
            --set, low.egocentric=true, --set, task.r_g=10]}
  # R23 on R22: candidates at least 2δ = 6 φ-units from φ(s_t) (task.r_min). Under Algorithm 1's nearest
  # l_sel 69 % of the R22 arm's exploratory subgoals lay within δ of φ(s_t), so they counted as reached while the
  # Ant moved a median 0.22 m per segment (383k); on the same 200 decisions r_min 6 raises the chosen candidate's
  # progress along the maze from +0.48 to +0.92 m (plan_probe_AntMaze_r22_383k_rmin.json). Forked at 250k like R22-far (below).
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R22, dir: ab/r23-rmin6/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r22/checkpoints/ckpt-000250000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6]}
  # R24 on R23: every decision exploratory (p = 1). Over R23's newest 60 training episodes at 450k
  # (~/notes/src_stats.py), the planner's segments gained +0.61 m along the maze each (0.82 gain ground) and π_h's
  # lost 0.25 m each (0.36 gain ground; its subgoals lie near the ±20 box edge, median ‖a‖ 18.6, and Q_h sits at
  # the −T clamp), while HESS's σ(1 − 20f) lowers p as successes come (0.65 at 450k). π_h still trains off-policy
  # on the planner's actions and runs every evaluation. Forked from the R23 arm at 450k.
  - {retired: "stopped at 507.5k: training success 0.38 over 450-505k, evaluations 0.0 at 475k and 500k",
     group: learn_AntMaze_R22, dir: ab/r24-p1/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r23-450k/checkpoints/ckpt-000450000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, explore.p_mode=fixed,
            --set, explore.p_fixed=1.0]}
  # R25 on R24: hindsight goals for π_h (high.relabel=0.5, EpisodeReplay.sample_high). With the eval
  # goal reached in 4 of 437 training episodes, Q_h sits at the −T clamp and its subgoals lose ground; relabelled to
  # an xy the episode did reach, half of each batch has a goal it attained. Forked with R24, from the R23 arm at 450k.
  - {retired: "stopped at 505k: training success 0.43 over 450-505k, evaluations 0.0 at 475k and 500k",
     group: learn_AntMaze_R22, dir: ab/r25-p1-her/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r23-450k/checkpoints/ckpt-000450000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, explore.p_mode=fixed,
            --set, explore.p_fixed=1.0, --set, high.relabel=0.5]}
  # R4 on the Ant, on R23: π_h's box ±8 and r_g 8 φ-units (≈ 1.45 m, what one 20-step segment can reach;
  # R4 was measured on the Point only). On the R23 arm at 508.5k π_h's subgoals sit at the ±20 box's corners (median
  # ‖a‖ 27.2, 0.2 % reached, plan_probe) and its evaluations swing 0.42 → 0.0 (500k → 525k); the planner's candidates
  # (median ‖a‖ 6.3) already fit the smaller box. Forked from the R23 arm at 450k.
  - {retired: "stopped at 489.5k: ran with r_g 8 but the checkpoint's ±20 box (the fork bug mended in SAC.load_state_dict)",
     group: learn_AntMaze_R22, dir: ab/r26a-rg8/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r23-450k/checkpoints/ckpt-000450000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.action_scale=8, --set, task.r_g=8]}
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R22, dir: ab/r26-box8/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r23-450k/checkpoints/ckpt-000450000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.action_scale=8, --set, task.r_g=8]}
  # R25 without p = 1: hindsight goals for π_h on R23 itself (adaptive p). The p = 1 arms (R24, R25)
  # never evaluate above 0.0 (475k, 500k: π_h never acts in training), so HER is measured where π_h does act.
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R22, dir: ab/r27-her/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r23-450k/checkpoints/ckpt-000450000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5]}
  # R22 + R23 + R25's hindsight goals from zero on seed 1: the candidate Ant setting, should R27's
  # evaluations (0.74 / 0.96 at 500k / 525k, against R23's 0.42 / 0.0) hold.
  # With R28, HESS's early stop (freeze) joined every Ant run of this setting; the runs already under way resumed
  # with --force (resume_force). On s2 it cannot have fired before (every evaluation 0.0), so s2 stays step for step
  # the run the setting with freeze gives from zero; s1 had evaluated 0.92-0.94 and freezes later than that run would.
  - {retired: "finished at its budget, results committed; a superseded setting, so a fresh root does not rerun it",
     group: learn_AntMaze_R27, dir: ab/r27/AntMaze-v0-s1, env: lesc/AntMaze-v0,
     preset: lesc, seed: 1, steps: 1000000, baseline: learn_AntMaze_R22,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2],
     resume_force: "freeze added at 700k, after evaluations of 0.94 / 0.92 / 0.94 at 625k-675k (from
       zero with freeze it would have frozen at 650k); it freezes at the first two evaluations from 700k that average
       0.9"}
  # R27's hindsight goals for pi_h on the Point, the chosen Point defaults otherwise: the baseline's
  # evaluations swing after they first reach 0.8 (s2: 1.0 at 275k, 0.36 at 300k). s2 first, the seed that dipped.
  - {retired: "finished at its budget, results committed; a superseded setting, so a fresh root does not rerun it",
     group: learn_PointMaze_R27, dir: ab/r27/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_final, args: [--set, eval.every=25000, --set, high.relabel=0.5]}
  # the R27 setting from zero on seeds 2 and 0, so that its three seeds run the same setting from step 0
  - {parked: "R31 (the xy floor) replaces R27 from zero; s2 folded, 0.0 to 750k",
     group: learn_AntMaze_R27, dir: ab/r27/AntMaze-v0-s2, env: lesc/AntMaze-v0,
     preset: lesc, seed: 2, steps: 1000000, baseline: learn_AntMaze_R22,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2],
     resume_force: "freeze added at 396.5k, every evaluation 0.0 before it"}
  - {parked: "R31 (the xy floor) replaces R27 from zero; kept as R31 s0's control",
     group: learn_AntMaze_R27, dir: ab/r27/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R22,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2]}
  # the paper's two ablations on the R27 setting, seed 0 from zero (issue 8: `lesc` above both at equal steps).
  # With hindsight goals π_h may learn without the explorer: no-explore measures how much exploration adds.
  - {retired: "never run; the ablations moved to the R31 setting (ab/r31abl/)",
     group: learn_AntMaze_R27_ablations, dir: ab/r27/AntMaze-v0-novelty-only-s0, env: lesc/AntMaze-v0,
     preset: novelty-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R27,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2]}
  - {retired: "never run; the ablations moved to the R31 setting (ab/r31abl/)",
     group: learn_AntMaze_R27_ablations, dir: ab/r27/AntMaze-v0-no-explore-s0, env: lesc/AntMaze-v0,
     preset: no-explore, seed: 0, steps: 1000000, baseline: learn_AntMaze_R27,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2]}
  # R28: R27 on the Point plus HESS's early stop (freeze.success=0.9 over the last 2 evaluations of 50 episodes;
  # HESS: 5 of 10): once the pair works, phi and pi_l stop moving under pi_h. The swap probe
  # (eval_swap_PointMaze_s*.jsonl) found both levels move between evaluations. s2 repeats
  # ab/r27/PointMaze-v0-lesc-s2 exactly until the freeze.
  - {retired: "finished at its budget, results committed; a superseded setting, so a fresh root does not rerun it",
     group: learn_PointMaze_R28, dir: ab/r28/PointMaze-v0-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_R27, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2]}
  - {retired: "finished at its budget, results committed; a superseded setting, so a fresh root does not rerun it",
     group: learn_PointMaze_R28, dir: ab/r28/PointMaze-v0-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, baseline: learn_PointMaze_R27, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2]}
  - {retired: "finished at its budget, results committed; a superseded setting, so a fresh root does not rerun it",
     group: learn_PointMaze_R28, dir: ab/r28/PointMaze-v0-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, baseline: learn_PointMaze_R27, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2]}
  # R29: R28 with HESS's amount of random high-level data. HESS acts with random subgoals for its first
  # 300 episodes (--start_epoch 300) and has no pretraining; here the 200 pretraining episodes came first, so pi_h
  # first acted at 250k of the Point's 300k. hl_warmup_episodes=100 makes the total 300 episodes (150k steps) again.
  # Every run is the R28 run of its seed, draw for draw, until training episode 100 (150k steps).
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R29, dir: ab/r29/PointMaze-v0-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, explore.hl_warmup_episodes=100]}
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R29, dir: ab/r29/PointMaze-v0-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, explore.hl_warmup_episodes=100]}
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R29, dir: ab/r29/PointMaze-v0-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, explore.hl_warmup_episodes=100]}
  # R32: R29 with freeze.window=1, HESS's sample size (5 evaluations of 10 episodes; ours are 50 each).
  # R29 s2 evaluated 0.64 / 1.0 / 0.62 / 0.24 at 125k ... 200k: the window of 2 (mean 0.82 at 150k) missed the 1.0.
  # The fork resumes R29 s2's 150k checkpoint (taken after that evaluation) and freezes at the resume. R29 s0 never
  # evaluated 0.9 before 300k, so R32 s0 is R29 s0 step for step; R32 s1 would freeze at 225k (0.92), not 250k.
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R32_fork, dir: ab/r32-fork/PointMaze-v0-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_R29, fork: forks/r29-PointMaze-v0-s2/ckpt-000150000,
     compare: [ab/r29/PointMaze-v0-s2],
     args: [--set, eval.every=25000, --set, high.relabel=0.5, --set, freeze.success=0.9, --set, freeze.window=1,
            --set, explore.hl_warmup_episodes=100]}
  # R32 s1 from zero: R29 s1 step for step until its 0.92 at 225k, where the window of 1 freezes it (R29 s1 froze at
  # 250k). With R29 s0 (no evaluation reached 0.9 before 300k) and the s2 fork, the three Point seeds of R32.
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R32, dir: ab/r32/PointMaze-v0-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, baseline: learn_PointMaze_R29, compare: [ab/r29/PointMaze-v0-s1],
     args: [--set, eval.every=25000, --set, high.relabel=0.5, --set, freeze.success=0.9, --set, freeze.window=1,
            --set, explore.hl_warmup_episodes=100]}
  # R30: R28 plus phi.spread=10, Eq. 9's push on pairs of any two stored states. The seeds that never
  # learn keep a phi that folds the goal's arm of the U onto the start's (lesc_lab/phi_scale.py --fold). Round 0 on seed
  # 0's pretraining episodes folds without it (16.4 m) and much less with it (6.9 m; lesc_lab/phi_fold.py).
  - {parked: "R29 reached 0.98 on s0 and s1 without phi.spread; resume if R29 s2 fails",
     group: learn_PointMaze_R30, dir: ab/r30/PointMaze-v0-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, phi.spread=10]}
  - {parked: "R29 reached 0.98 on s0 and s1 without phi.spread; resume if R29 s2 fails",
     group: learn_PointMaze_R30, dir: ab/r30/PointMaze-v0-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, phi.spread=10]}
  - {parked: "R29 reached 0.98 on s0 and s1 without phi.spread; resume if R29 s2 fails",
     group: learn_PointMaze_R30, dir: ab/r30/PointMaze-v0-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_R28, args: [--set, eval.every=25000, --set, high.relabel=0.5,
                                                          --set, freeze.success=0.9, --set, freeze.window=2,
                                                          --set, phi.spread=10]}
  # R31: R27 plus phi.xy_floor=1 (PhiLearner; lesc_core.agent.representation.xy_floor_loss): a pair of stored
  # states closer in phi than half the typical phi-units per metre of their xy distance pays. Round 0 on Ant seed 2's
  # pretraining episodes lays the goal's arm on the start's without it (13.1 m along the maze from the goal, for the
  # 50 states phi puts nearest it) and not with it (1.2 m; lesc_lab/phi_fold.py). Seed 2 first: under R27 it never
  # left the fold (0.0 to 722.5k).
  - {retired: "finished, results committed; run directory lost",
     group: learn_AntMaze_R31, dir: ab/r31/AntMaze-v0-s2, env: lesc/AntMaze-v0,
     preset: lesc, seed: 2, steps: 1000000, baseline: learn_AntMaze_R27,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  - {retired: "finished, results committed; run directory lost",
     group: learn_AntMaze_R31, dir: ab/r31/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R27,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  - {retired: "finished at 1M (evaluation 1.0), results committed",
     group: learn_AntMaze_R31, dir: ab/r31/AntMaze-v0-s1, env: lesc/AntMaze-v0,
     preset: lesc, seed: 1, steps: 1000000, baseline: learn_AntMaze_R27,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  # R32 s2 and s0 from zero: the fork above resumed R29 s2's 150k checkpoint, and s0 should repeat R29 s0
  # step for step (no evaluation of it reached 0.9 before 300k). These make R32 three runs from zero, and s0 checks
  # that a seeded serial run repeats across resumes. They wait behind the three Ant seeds, which the Ant target needs.
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R32, dir: ab/r32/PointMaze-v0-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, baseline: learn_PointMaze_R29, compare: [ab/r29/PointMaze-v0-s2],
     args: [--set, eval.every=25000, --set, high.relabel=0.5, --set, freeze.success=0.9, --set, freeze.window=1,
            --set, explore.hl_warmup_episodes=100]}
  - {retired: "finished, results committed; run directory lost",
     group: learn_PointMaze_R32, dir: ab/r32/PointMaze-v0-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, baseline: learn_PointMaze_R29, compare: [ab/r29/PointMaze-v0-s0],
     args: [--set, eval.every=25000, --set, high.relabel=0.5, --set, freeze.success=0.9, --set, freeze.window=1,
            --set, explore.hl_warmup_episodes=100]}
  # the paper's two ablations on the R31 setting, seed 0 from zero (issue 8: `lesc` above both at equal steps);
  # they replace the R27 ablations above, which never ran. Their own prefix keeps them out of `--only ab/r31/`.
  - {group: learn_AntMaze_R31_ablations, dir: ab/r31abl/AntMaze-v0-novelty-only-s0, env: lesc/AntMaze-v0,
     compare: [ab/r31/AntMaze-v0-s0],
     preset: novelty-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_R31,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  - {group: learn_AntMaze_R31_ablations, dir: ab/r31abl/AntMaze-v0-no-explore-s0, env: lesc/AntMaze-v0,
     compare: [ab/r31/AntMaze-v0-s0],
     preset: no-explore, seed: 0, steps: 1000000, baseline: learn_AntMaze_R31,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  # issue 8, after the Ant Maze U runs: Ant Push and Ant FourRooms with `lesc` on the R31 setting, seed 0, as far as the
  # budget goes (the task's own c, n_cov, T; FourRooms' T = 1000 doubles an evaluation, so every 50k).
  - {group: learn_AntPush_R31, dir: ab/r31tasks/AntPush-v0-s0, env: lesc/AntPush-v0, preset: lesc, seed: 0,
     steps: 1000000, args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
                            --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
                            --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  - {group: learn_AntFourRooms_R31, dir: ab/r31tasks/AntFourRooms-v0-s0, env: lesc/AntFourRooms-v0, preset: lesc,
     seed: 0, steps: 3000000, args: [--set, eval.every=50000, --set, low.relative_goal=true, --set, low.egocentric=true,
                                     --set, plan.edges=experienced, --set, task.r_min=6, --set, high.relabel=0.5,
                                     --set, freeze.success=0.9, --set, freeze.window=2, --set, phi.xy_floor=1]}
  # Point seeds 0 and 1 of R27 after the Ant runs (R27 s2 reached 1.0 again at 300k but dipped to 0.08 at 250k)
  - {retired: "ab/r28/PointMaze-v0-s0 never froze, so it is this run step for step",
     group: learn_PointMaze_R27, dir: ab/r27/PointMaze-v0-lesc-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, baseline: learn_PointMaze_final, args: [--set, eval.every=25000, --set, high.relabel=0.5]}
  - {retired: "superseded on the Point by R28 and R29",
     group: learn_PointMaze_R27, dir: ab/r27/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, baseline: learn_PointMaze_final, args: [--set, eval.every=25000, --set, high.relabel=0.5]}
  # R23 from zero on another seed: is the fork's gain a property of the setting or of one run?
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R23, dir: ab/r23/AntMaze-v0-s1, env: lesc/AntMaze-v0,
     preset: lesc, seed: 1, steps: 1000000, baseline: learn_AntMaze_R22,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, task.r_min=6]}
  # R22: Algorithm 1's edges also need a pool episode that travelled them (plan.edges=experienced,
  # lesc_core/planning/reach.py); on every Ant checkpoint probed before R22 (plan_probe_AntMaze_walls_*.json),
  # 97-100 % of the planner's paths ran through the U's inner wall. On R21's
  # `lesc` + egocentric setting, from zero, the same seed: ab/r21-lesc-egocentric (below) is the control at equal steps.
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R22, dir: ab/r22-lesc-ego-reach/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced]}
  # R22 + the farthest path node within τ as l_sel (R16's rule), forked from the R22 arm at 250k: with R22 the path
  # follows the corridor, so Algorithm 1's nearest node lies 0.7 m ahead and candidates gain 0.60 m per decision,
  # the farthest one 1.7 m ahead and 1.20 m (plan_probe on the fork checkpoint, same draws).
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R22, dir: ab/r22-far/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_R21_lesc,
     fork: archive/r22/checkpoints/ckpt-000250000,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true,
            --set, plan.edges=experienced, --set, plan.l_sel=farthest_reachable]}
  # R21 on `lesc` itself, from zero: the control at equal steps is s0 (long/AntMaze-v0-lesc-s0), the same seed.
  # Also R22's control; it runs after the two R22 arms (rerun from zero once ~/lesc-runs was lost, stopped at 314k).
  - {retired: "an A/B arm whose question is answered (docs/design.md); its directory stays for its report",
     group: learn_AntMaze_R21_lesc, dir: ab/r21-lesc-egocentric/AntMaze-v0-s0, env: lesc/AntMaze-v0,
     preset: lesc, seed: 0, steps: 1000000, baseline: learn_AntMaze_final,
     args: [--set, eval.every=25000, --set, low.relative_goal=true, --set, low.egocentric=true]}
  # R20: keep the pretraining episodes (pretrain.keep_episodes, now the default). With plain FIFO
  # they leave the 2000-episode buffer over 1.0–1.1M, and with them every landmark near the goal: s0's
  # path_found fell from 0.92 (950k–1M) to 0.17 (1.05M–1.1M) and 0.0 after. A/B on R18's setting, both arms
  # from R18's 977k checkpoint (archive/r18-relabel-977k): R18 above goes on with FIFO, R20 keeps them.
  - {retired: "run directory and its fork (archive/r18-relabel-977k) lost",
     group: learn_AntMaze_R20, dir: ab/r20-keep-pretrain/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 2000000, baseline: learn_AntMaze_final,
     fork: archive/r18-relabel-977k/checkpoints/ckpt-000977000,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5, --set, pretrain.keep_episodes=true]}
  # R18's setting with R20 from zero: does it move the frontier without s0's first 818k of `lesc`?
  # The control at equal steps is s0 (`lesc`, long/AntMaze-v0-lesc-s0), the same seed.
  - {retired: "stopped at 328.5k, results committed; run directory lost",
     group: learn_AntMaze_R18_zero, dir: long/AntMaze-v0-prospect-relabel-s0, env: lesc/AntMaze-v0,
     preset: prospect-only, seed: 0, steps: 1000000, baseline: learn_AntMaze_final,
     args: [--set, eval.every=25000, --set, explore.p_mode=fixed, --set, explore.p_fixed=1.0,
            --set, plan.l_sel=farthest_reachable, --set, low.relabel=0.5]}
  - {retired: "stopped at 931.5k: relabelling on lesc itself gained nothing measurable",
     group: learn_AntMaze_R14, dir: ab/r18b-lesc-relabel/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc,
     seed: 0, steps: 1000000, baseline: learn_AntMaze_final,
     fork: archive/AntMaze-v0-lesc-s0-818k/checkpoints/ckpt-000818000,
     args: [--set, eval.every=25000, --set, low.relabel=0.5]}
  # 50-episode evaluations every 25k (R6)
  # interleaved Point / Ant so that with --jobs 2 an Ant run starts as soon as the A/B runs end
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_PointMaze_final, dir: long/PointMaze-v0-lesc-s0, env: lesc/PointMaze-v0, preset: lesc, seed: 0,
     steps: 300000, args: [--set, eval.every=25000]}
  # s0 had no eval success by 1M, so it goes on to 2M as issue 8 asks
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntMaze_final, dir: long/AntMaze-v0-lesc-s0, env: lesc/AntMaze-v0, preset: lesc, seed: 0,
     steps: 2000000, args: [--set, eval.every=25000]}
  # issue 11: gymnasium-robotics' PointMaze_UMaze-v3 (see the note at the end)
  - {retired: "results committed, run directory removed",
     group: learn_PointMazeUMazeV3, dir: long/PointMaze_UMaze-v3-lesc-s0, env: PointMaze_UMaze-v3, preset: lesc,
     seed: 0, steps: 300000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_PointMaze_final, dir: long/PointMaze-v0-lesc-s1, env: lesc/PointMaze-v0, preset: lesc, seed: 1,
     steps: 300000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntMaze_final, dir: long/AntMaze-v0-lesc-s1, env: lesc/AntMaze-v0, preset: lesc, seed: 1,
     steps: 1000000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_PointMaze_final, dir: long/PointMaze-v0-lesc-s2, env: lesc/PointMaze-v0, preset: lesc, seed: 2,
     steps: 300000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntMaze_final, dir: long/AntMaze-v0-lesc-s2, env: lesc/AntMaze-v0, preset: lesc, seed: 2,
     steps: 1000000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntMaze_ablations, dir: long/AntMaze-v0-novelty-only-s0, env: lesc/AntMaze-v0,
     preset: novelty-only, seed: 0, steps: 1000000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntMaze_ablations, dir: long/AntMaze-v0-no-explore-s0, env: lesc/AntMaze-v0, preset: no-explore,
     seed: 0, steps: 1000000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntPush_final, dir: long/AntPush-v0-lesc-s0, env: lesc/AntPush-v0, preset: lesc, seed: 0,
     steps: 1000000, args: [--set, eval.every=25000]}
  - {retired: "the defaults before R21-R31 (results committed as learn_*_final); superseded by configs/*.yaml",
     group: learn_AntFourRooms_final, dir: long/AntFourRooms-v0-lesc-s0, env: lesc/AntFourRooms-v0, preset: lesc,
     seed: 0, steps: 3000000, args: [--set, eval.every=50000]}

  # --- note on learn_PointMazeUMazeV3 (listed above, after the first Ant run): lesc_core/envs/robotics.py,
  # the budget and evaluations of learn_PointMaze_final (its T is gymnasium-robotics' 300, r_succ its 0.45)
