# The paper's study at its full budget, for a cluster (see benchmarks/study_paper.md for the cost):
# every method with and without UACER, the ablations of its figures, the 4 dm_control tasks, 5 seeds,
# 200 iterations x 5 episodes per agent (the configs' paper values; nothing is overridden here).
#
#   python -m sb3_uacer sweep --config benchmarks/study_paper.yml --ray auto
#   python -m sb3_uacer sweep --config benchmarks/study_paper_k.yml --ray auto     # the K analysis
#
# output and the configs must be on a filesystem every Ray node sees at the same path. Then, for
# the worst-case table, `python -m sb3_uacer worst-case RUN` per run, and `python -m sb3_uacer report`.
#
# The robustness sweeps use the reference perturbation protocol (evaluation.protocol: reference): a mass
# is changed by writing body_mass alone, as the code the paper's experiments ran on does
# (AryamanReddi99/quantal-adversarial-rl, change_first_metric in walker_two_players.py), so that the
# heat maps can be set beside the paper's. This package's default, "physical", also recomputes MuJoCo's
# derived constants (subtree masses, which the walker, hopper and cheetah speed sensors divide by).
output: runs/study_paper
configs:
  # Table I / II baselines and UACER on QARL (the paper's method)
  - zoo_configs/adversarial/sac.yml
  - zoo_configs/adversarial/rarl.yml
  - zoo_configs/adversarial/mixedne_ld.yml
  - zoo_configs/adversarial/cat.yml
  - zoo_configs/adversarial/qarl.yml
  - zoo_configs/adversarial/qarl_uacer.yml
  # scalability figure (UACER on RARL and SAC MixedNE-LD) and the remaining "with UACER" pairs
  - zoo_configs/adversarial/rarl_uacer.yml
  - zoo_configs/adversarial/mixedne_ld_uacer.yml
  - zoo_configs/adversarial/sac_uacer.yml
  - zoo_configs/adversarial/cat_uacer.yml
  # ablation figure (w/o ensemble, TDU, diversity), coefficient figure (beta schedules), pessimism figure
  - zoo_configs/adversarial/ablations/wo_ensemble.yml
  - zoo_configs/adversarial/ablations/wo_tdu.yml
  - zoo_configs/adversarial/ablations/wo_diversity.yml
  - zoo_configs/adversarial/ablations/beta_zero.yml
  - zoo_configs/adversarial/ablations/beta_one.yml
  - zoo_configs/adversarial/ablations/beta_linear.yml
  - zoo_configs/adversarial/ablations/pessimism_dec.yml
  - zoo_configs/adversarial/ablations/pessimism_inc.yml
  - zoo_configs/adversarial/ablations/pessimism_min.yml
tasks: [CartpoleSwingupSparse, WalkerRun, HopperHop, CheetahRun]
seeds: [0, 1, 2, 3, 4]
threads_per_run: 1
# bf16 matmuls for every agent (benchmarks/throughput.md: K = 5 at 1.9x SB3's SAC on one thread of a
# CPU with AMX, against 1.15x in fp32). On a CPU or GPU without native bf16 the runs refuse to start
# with the reason: drop the two precision entries to run in fp32 (benchmarks/study_paper.md: ~1.5x the compute,
# 1,295 against 851 core-hours for the two study files, estimated from 1-thread steps on a Xeon with AMX).
# The robustness sweeps use the reference perturbation protocol (see the header), seed each sweep's
# episodes apart (evaluation.episode_seeds: per_sweep, from the run's seed and the iteration: the QARL
# code's evaluations draw fresh episodes, and Table III's stability metric counts their noise) and run
# a grid row (11 episodes) in lockstep, ~3x faster for ~120 MB (benchmarks/sweep_throughput.md).
# A checkpoint every 5 iterations, after each robustness evaluation: the two models (~13 MB each,
# written whole) are most of a checkpoint, ~5 GB per run if written every iteration, ~1 GB so;
# a crashed run redoes at most 4 iterations (benchmarks/checkpoint_cost.md).
# Logs in csv only: TensorBoard's writer (without TensorFlow) reopens its event file for each
# scalar, ~7,000 opens per run for numbers progress.csv already has.
params: ["protagonist.precision:bf16", "adversary.precision:bf16", "evaluation.protocol:reference",
         "evaluation.episode_seeds:per_sweep", "evaluation.n_envs:11", "checkpoint_every:5",
         "log_formats:[csv]"]
