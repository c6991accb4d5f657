# The small reproduction study (issue 8): what this 2-core machine can run in under 3 hours.
#
#   python -m sb3_uacer sweep --config benchmarks/study_small.yml
#   ls -d runs/study_small/*/*/seed_* | xargs -P 2 -I RUN python -m sb3_uacer worst-case RUN -M 10 \
#       --episodes-per-iteration 5 --eval-episodes 20 --threads 1
#   python -m sb3_uacer report runs/study_small -o benchmarks/results/study_small
#
# Results, wall-clock and what they show: benchmarks/results/study_small.md
#
# Methods: SAC, RARL, QARL (SAC agents: K = 2, min target, no diversity), QARL + UACER (K = 5 diverse
# critics, TDU; K = 3 on Pendulum) and its ablations w/o ensemble (K = 2) and w/o TDU (min over the
# same K as UACER's: 5, and 3 on Pendulum); 3 seeds.
# Tasks: the cheap adversarial Pendulum at its configs' budget (20 iterations of 1 episode per agent),
# and dm_control cartpole *swingup* (dense): at this budget (15 iterations x 2 episodes x 500 steps =
# 15k protagonist steps) the sparse swing-up gives SAC no reward to learn from (see the results).
# Cartpole agents are shrunk the same way for every method: 2 x 64 networks, batch 128, one gradient
# step per 2 env steps, learning rates 1e-3, updates from 1000 transitions; robustness sweeps after
# iterations 5, 10 and 15. The full paper budget is benchmarks/study_paper.yml.
output: runs/study_small
report: benchmarks/results/study_small
configs:
  - zoo_configs/adversarial/sac.yml
  - zoo_configs/adversarial/rarl.yml
  - zoo_configs/adversarial/qarl.yml
  - zoo_configs/adversarial/qarl_uacer.yml
  - zoo_configs/adversarial/ablations/wo_ensemble.yml
  - zoo_configs/adversarial/ablations/wo_tdu.yml
tasks: [Pendulum, CartpoleSwingup]
seeds: [0, 1, 2]
workers: 2
threads_per_run: 1
task_params:
  CartpoleSwingup:
    - "n_iterations:15"
    - "episodes_per_agent:2"
    - "evaluation:{every_iterations: 5, n_eval_episodes: 1, deterministic: false}"
    - "protagonist.policy_kwargs.net_arch:[64, 64]"
    - "adversary.policy_kwargs.net_arch:[64, 64]"
    - "protagonist.batch_size:128"
    - "adversary.batch_size:128"
    - "protagonist.train_freq:2"
    - "adversary.train_freq:2"
    - "protagonist.learning_starts:1000"
    - "adversary.learning_starts:1000"
    - "protagonist.actor_learning_starts:1000"
    - "adversary.actor_learning_starts:1000"
    - "protagonist.learning_rate:0.001"
    - "adversary.learning_rate:0.001"
    - "protagonist.qf_learning_rate:0.001"
    - "adversary.qf_learning_rate:0.001"
    - "protagonist.ent_coef_learning_rate:0.001"
    - "adversary.ent_coef_learning_rate:0.001"
    - "protagonist.buffer_size:100000"
    - "adversary.buffer_size:100000"
