# QARL (the paper's main instantiation) with UACER agents (K = 5 diverse critics, TDU)
#
#   python -m sb3_uacer train --config zoo_configs/adversarial/qarl_uacer.yml --env WalkerRun --seed 0
#
# One entry per task (sb3_uacer.envs.TASKS). Values: the paper's table "Algorithm hyperparameters"
# (QARL's shared settings) and QARL's code (docs/reference.rst section 2): 200 iterations x 5 episodes per
# agent, 3 x 256, actor lr 1e-4, critic and temperature lr 3e-4, initial temperature 5e-3, batch
# 256, tau 5e-3, buffer 1e6, gamma 0.99, updates from 3000 transitions, actor updates from 5000,
# one gradient step per 3 env steps, acting with the policy from the first step.
# Agents: UACERSAC with K = 5, diversity and TDU (beta0 0.85, beta_min 0.15, lambda 3).
# QARL: the adversary's temperature is drawn per episode from Gamma(k, 1000), k from 50 towards 1
# (teacher: KL step 0.5, every 30 records, the task's performance lower bound of Table II); it is
# appended to both observations and is the adversary's entropy coefficient (ent_coef: observation).
# The teacher's records come from both phases of an iteration (5 + 5 episodes, the protagonist's
# discounted return from the task reward), as the reference qarl_experiment.py of
# AryamanReddi99/quantal-adversarial-rl does: k can move after iterations 3, 6, 9, ...
# Pendulum is the cheap task (tiny budget, for smoke runs and the tests), not the paper's protocol:
# its agents have SB3's SAC defaults but lr 1e-3, updates from 200 transitions, 2 x 64, K = 3.
# Robustness evaluation (evaluation:): every 5 iterations, one stochastic episode per grid point, with
# this package's defaults (the physical perturbation protocol, the same episode seeds every sweep);
# the paper studies (benchmarks/study_paper.yml) switch to the reference protocol and per-sweep seeds.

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
  aggregation: tdu
  aggregation_kwargs: {beta0: 0.85, beta_min: 0.15, decay: 3.0}

pendulum_agent: &pendulum_agent
  learning_rate: !!float 1e-3
  learning_starts: 200
  policy_kwargs: {net_arch: [64, 64], n_critics: 3, diversity: true}
  aggregation: tdu
  aggregation_kwargs: {beta0: 0.85, beta_min: 0.15, decay: 3.0}

CartpoleSwingupSparse:
  method: qarl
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
