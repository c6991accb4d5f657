# An example study: QARL with and without UACER against plain SAC on the cheap adversarial Pendulum,
# 2 seeds each, at the Pendulum entries' budget (20 iterations); measured 3.7 minutes on 2 cores (CPU
# model, load and date not recorded; each run is the size of the README's quick start).
#
#   python -m sb3_uacer sweep --config zoo_configs/adversarial/study.yml
#
# Then runs/study/report/report.md holds the robustness curves, heat maps and tables. The paper's
# study (every method with and without UACER, 4 tasks, 5 seeds, 200 iterations, the ablations) is
# benchmarks/study_paper.yml; the small measured one is benchmarks/study_small.yml.
output: runs/study
configs:
  - zoo_configs/adversarial/sac.yml
  - zoo_configs/adversarial/qarl.yml
  - zoo_configs/adversarial/qarl_uacer.yml
tasks: [Pendulum]
seeds: [0, 1]
