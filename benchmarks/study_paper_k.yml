# The paper's ensemble-size analysis: UACER on QARL with K = 2..10 on Walker-Run and Hopper-Hop,
# 5 seeds, full budget: qarl_uacer.yml (the paper's settings) once per K, both agents with K critics,
# labelled qarl_uacer_k<K> and grouped as the family qarl_uacer_K for the K box plots.
# K = 5 is the main study's qarl_uacer (same settings, another label): keep k5 here for a
# self-contained figure.
#
#   python -m sb3_uacer sweep --config benchmarks/study_paper_k.yml --ray auto
#
# The robustness sweeps use the reference perturbation protocol (evaluation.protocol: reference): a mass
# is changed by writing body_mass alone, as the code the paper's experiments ran on does
# (AryamanReddi99/quantal-adversarial-rl, change_first_metric in walker_two_players.py), so that the
# heat maps can be set beside the paper's. This package's default, "physical", also recomputes MuJoCo's
# derived constants (subtree masses, which the walker, hopper and cheetah speed sensors divide by).
output: runs/study_paper_k
configs: [zoo_configs/adversarial/qarl_uacer.yml]
tasks: [WalkerRun, HopperHop]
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
         "log_formats:[csv]",
         "family:qarl_uacer_K"]
variants:
  k2: [protagonist.policy_kwargs.n_critics: 2, adversary.policy_kwargs.n_critics: 2]
  k3: [protagonist.policy_kwargs.n_critics: 3, adversary.policy_kwargs.n_critics: 3]
  k4: [protagonist.policy_kwargs.n_critics: 4, adversary.policy_kwargs.n_critics: 4]
  k5: [protagonist.policy_kwargs.n_critics: 5, adversary.policy_kwargs.n_critics: 5]
  k6: [protagonist.policy_kwargs.n_critics: 6, adversary.policy_kwargs.n_critics: 6]
  k7: [protagonist.policy_kwargs.n_critics: 7, adversary.policy_kwargs.n_critics: 7]
  k8: [protagonist.policy_kwargs.n_critics: 8, adversary.policy_kwargs.n_critics: 8]
  k9: [protagonist.policy_kwargs.n_critics: 9, adversary.policy_kwargs.n_critics: 9]
  k10: [protagonist.policy_kwargs.n_critics: 10, adversary.policy_kwargs.n_critics: 10]
