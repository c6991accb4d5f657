# Ablation of UACER on QARL: pessimism-dec: mean - beta std, beta 1 -> 0.
#
#   python -m sb3_uacer train --config zoo_configs/adversarial/ablations/pessimism_dec.yml --env HopperHop --seed 0
#
# Everything else as zoo_configs/adversarial/qarl_uacer.yml (the paper's hyperparameters).
# On the cheap Pendulum, as there: 2 x 64 critics, K = 3.

agent: &agent
  learning_rate: !!float 1e-4
  qf_learning_rate: !!float 3e-4
  ent_coef_learning_rate: !!float 3e-4
  ent_coef: auto_0.005
  batch_size: 256
  buffer_size: 1000000
  tau: 0.005
  gamma: 0.99
  learning_starts: 3000
  actor_learning_starts: 5000
  uniform_warmup: false
  train_freq: 3
  policy_kwargs: {net_arch: [256, 256, 256], n_critics: 5, diversity: true}
  aggregation: pessimism-dec

pendulum_agent: &pendulum_agent
  learning_rate: !!float 1e-3
  learning_starts: 200
  policy_kwargs: {net_arch: [64, 64], n_critics: 3, diversity: true}
  aggregation: pessimism-dec

CartpoleSwingupSparse:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary:
    <<: *agent
    ent_coef: observation

# [choice] the dense swing-up (a task of this package) for small budgets: as cartpole
CartpoleSwingup:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary:
    <<: *agent
    ent_coef: observation

WalkerRun:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary:
    <<: *agent
    ent_coef: observation

HopperHop:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary:
    <<: *agent
    ent_coef: observation

CheetahRun:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary:
    <<: *agent
    ent_coef: observation

Pendulum:
  method: qarl
  label: qarl_uacer_pessimism_dec
  family: qarl_uacer_pessimism_dec
  algo: uacer_sac
  n_iterations: 20
  # [choice] the cheap task has no paper bound: a discounted return of -400 is a protagonist that
  # keeps the pendulum mostly up
  method_kwargs: {performance_lower_bound: -400.0}
  episodes_per_agent: 1
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *pendulum_agent
  adversary:
    <<: *pendulum_agent
    ent_coef: observation
