# The main job's config (QARL + UACER on the cheap adversarial Pendulum, 20 iterations) with fp32 agents,
# 3 seeds, one thread per run: the learning-parity check of precision="bf16" (benchmarks/precision.md).
#
#   python -m sb3_uacer sweep --config benchmarks/study_precision_fp32.yml
output: runs/precision_fp32
configs: [zoo_configs/adversarial/qarl_uacer.yml]
tasks: [Pendulum]
seeds: [0, 1, 2]
workers: 1
threads_per_run: 1
