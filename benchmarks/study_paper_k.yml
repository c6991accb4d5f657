# The paper's ensemble-size analysis: UACER on QARL with K = 2..10 on Walker-Run and Hopper-Hop,
# 5 seeds, full budget. K = 5 is the main study's qarl_uacer (same settings): run both studies into
# the same output folder to share it, or keep k5 here for a self-contained figure.
#
#   python -m sb3_uacer sweep --config benchmarks/study_paper_k.yml --ray auto
#
# The robustness sweeps use the reference perturbation protocol (evaluation.protocol: reference): a mass
# is changed by writing body_mass alone, as the code the paper's experiments ran on does
# (AryamanReddi99/quantal-adversarial-rl, change_first_metric in walker_two_players.py), so that the
# heat maps can be set beside the paper's. This package's default, "physical", also recomputes MuJoCo's
# derived constants (subtree masses, which the walker, hopper and cheetah speed sensors divide by).
output: runs/study_paper_k
configs:
  - zoo_configs/adversarial/ablations/k2.yml
  - zoo_configs/adversarial/ablations/k3.yml
  - zoo_configs/adversarial/ablations/k4.yml
  - zoo_configs/adversarial/ablations/k5.yml
  - zoo_configs/adversarial/ablations/k6.yml
  - zoo_configs/adversarial/ablations/k7.yml
  - zoo_configs/adversarial/ablations/k8.yml
  - zoo_configs/adversarial/ablations/k9.yml
  - zoo_configs/adversarial/ablations/k10.yml
tasks: [WalkerRun, HopperHop]
seeds: [0, 1, 2, 3, 4]
threads_per_run: 1
# bf16 matmuls for every agent (benchmarks/throughput.md: K = 5 at 1.9x SB3's SAC on one thread of a
# CPU with AMX, against 1.15x in fp32). On a CPU or GPU without native bf16 the runs refuse to start
# with the reason: drop the two precision entries to run in fp32 (benchmarks/study_paper.md: ~1.4x the compute).
# The robustness sweeps use the reference perturbation protocol (see the header).
params: ["protagonist.precision:bf16", "adversary.precision:bf16", "evaluation.protocol:reference"]
