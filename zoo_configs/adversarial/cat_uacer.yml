# CAT with UACER agents (K = 5 diverse critics, TDU)
#
#   python -m sb3_uacer train --config zoo_configs/adversarial/cat_uacer.yml --env WalkerRun --seed 0
#
# CAT (Sheng et al. 2022) with the MAS action adversary, as the reference code the paper was built on
# (AryamanReddi99/quantal-adversarial-rl: mas.py, mas_experiment.py): every executed action of the
# protagonist is moved by gradient descent on its own per-component policy density (lr 3, two steps
# and up to 25 more while some component moves by more than 1e-3), and the total change is projected
# once onto the L2 ball of radius B; B follows the reference's table: 0 for the first 20% of the
# iterations, linspace(0, B*) over the next 60%, then B*, where B* is the task's adversary force limit
# (the reference's new_adv_max_force: cartpole 0.005, walker, hopper and cheetah 1.0; override with
# method_kwargs.radius). As the reference, the replay buffer stores the perturbed action unclipped
# (clip_stored_actions: false; it may leave [-1, 1] by up to B), and the env executes it clipped.
# The density is the reference's (density: reference): the Gaussian of the pre-squash action,
# N(mu, sigma), evaluated at the executed action in [-1, 1]; density: squashed descends the policy's
# own tanh-squashed sampling density instead.
#
# One entry per task (sb3_uacer.envs.TASKS). Values: the paper's table "Algorithm hyperparameters"
# (QARL's shared settings) and QARL's code (docs/reference.rst section 2): 200 iterations x 5 episodes per
# agent, 3 x 256, actor lr 1e-4, critic and temperature lr 3e-4, initial temperature 5e-3, batch
# 256, tau 5e-3, buffer 1e6, gamma 0.99, updates from 3000 transitions, actor updates from 5000,
# one gradient step per 3 env steps, acting with the policy from the first step.
# Agent: UACERSAC with K = 5, diversity and TDU, on the zero-force view.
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
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

# [choice] the dense swing-up (a task of this package) for small budgets: as cartpole
CartpoleSwingup:
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

WalkerRun:
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

HopperHop:
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

CheetahRun:
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

Pendulum:
  method: cat
  method_kwargs: {curriculum: [0.2, 0.8], learning_rate: 3.0, max_steps: 25, tolerance: 0.001, density: reference, clip_stored_actions: false}
  algo: uacer_sac
  n_iterations: 20
  episodes_per_agent: 1
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *pendulum_agent
  adversary: *pendulum_agent
