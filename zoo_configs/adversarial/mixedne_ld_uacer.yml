# SAC MixedNE-LD with UACER agents (K = 5 diverse critics, TDU)
#
#   python -m sb3_uacer train --config zoo_configs/adversarial/mixedne_ld_uacer.yml --env WalkerRun --seed 0
#
# SAC MixedNE-LD (Kamalaruban et al. 2020): one agent with a protagonist and an adversary actor sharing
# the critics; executed action (1 - delta) a_protagonist + delta a_adversary, delta 0.1 (0 at evaluation);
# both actors trained with preconditioned SGLD (RMSProp 0.999, eps 1e-8; the method adds the actor class
# and optimiser to the agent's policy), critics with Adam. Everything follows the reference code the
# paper was built on (AryamanReddi99/quantal-adversarial-rl: sac_ld.py, setup_sgld_sac_agent.py), where
# it differs from the paper's table:
# - SGLD as that code runs it (sb3_uacer.adversarial.mixedne_ld.REFERENCE_SGLD_KWARGS): actor lr 3e-4
#   decaying as (1 - 1e-5)^t, thermal noise 1e-3 (1 - 5e-5)^(1.5 t + 333) at the actors' step t (the
#   paper writes 1e-3 (1 - 5e-5)^t and actor lr 1e-4). The paper's values:
#   learning_rate: 1e-4 and policy_kwargs.actor_optimizer_kwargs: {beta: 0.999, eps: 1.0e-8,
#   noise: 1.0e-3, noise_decay: 5.0e-5} (sb3_uacer.adversarial.mixedne_ld.PAPER_SGLD_KWARGS);
# - the adversary actor: actions bounded by the task's adversary force limit and mixed in the env's
#   units, its own learned entropy temperature (initial 0.005, own Adam), loss alpha_adv log pi_adv + Q,
#   updated after the protagonist on fresh action samples;
# - the TD target's next action mixes two samples of the protagonist's policy, as sac_ld.py's _next_q
#   (method_kwargs.target_mix: reference, the default; adversary mixes in the adversary's sample).
#
# One entry per task (sb3_uacer.envs.TASKS). Values: the paper's table "Algorithm hyperparameters"
# (QARL's shared settings) and QARL's code (docs/reference.rst section 2): 200 iterations x 5 episodes per
# agent, 3 x 256, actor (SGLD) lr 3e-4, critic and temperature lr 3e-4, initial temperature 5e-3, batch
# 256, tau 5e-3, buffer 1e6, gamma 0.99, updates from 3000 transitions, actor updates from 5000,
# one gradient step per 3 env steps, acting with the policy from the first step.
# Agent: UACERSAC with K = 5, diversity and TDU, on the zero-force view.
# Pendulum is the cheap task (tiny budget, for smoke runs and the tests), not the paper's protocol:
# its agents have SB3's SAC defaults but lr 1e-3, updates from 200 transitions, 2 x 64, K = 3.
# Robustness evaluation (evaluation:): every 5 iterations, one stochastic episode per grid point, with
# this package's defaults (the physical perturbation protocol, the same episode seeds every sweep);
# the paper studies (benchmarks/study_paper.yml) switch to the reference protocol and per-sweep seeds.

agent: &agent
  learning_rate: !!float 3e-4  # the SGLD actors' (reference); the paper's table: 1e-4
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
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

# [choice] the dense swing-up (a task of this package) for small budgets: as cartpole
CartpoleSwingup:
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

WalkerRun:
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

HopperHop:
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

CheetahRun:
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 200
  episodes_per_agent: 5
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *agent
  adversary: *agent

Pendulum:
  method: mixedne-ld
  method_kwargs: {delta: 0.1}
  algo: uacer_sac
  n_iterations: 20
  episodes_per_agent: 1
  evaluation: {every_iterations: 5, n_eval_episodes: 1, deterministic: false}
  protagonist: *pendulum_agent
  adversary: *pendulum_agent
