# UACERSAC hyperparameters in the RL Baselines3 Zoo's format (one entry per Gymnasium id):
#
#   python -m sb3_uacer.zoo train --algo uacer_sac --env ENV -conf zoo_configs/uacer_sac.yml
#
# Where each value comes from:
#   [paper] the UACER paper's table "Algorithm hyperparameters" (QARL's shared settings);
#   [qarl]  the public QARL code the paper's experiments were built on (docs/reference.rst section 2);
#   [zoo]   rl_zoo3's own hyperparams/sac.yml;
#   [sb3]   the value is Stable-Baselines3's default, written out so that it is visible;
#   [choice] decided here: no source fixes it.
#
# Evaluated strings: the zoo reads this file with yaml.safe_load, then evals the value of
# policy_kwargs when it is a string (it would do the same for replay_buffer_class,
# replay_buffer_kwargs, monitor_kwargs and normalize; this file uses none of them). policy_kwargs
# is therefore the only string in this file that is evaluated; sb3_uacer's own code evals nothing.
# The zoo also evals every value given with -params or --env-kwargs on the command line.

# === Classic control ===

# rl-zoo's SAC settings for Pendulum [zoo] (20k steps, one learning rate 1e-3 for actor, critics and
# temperature); everything else is UACERSAC's default, which is the paper's UACER part.
Pendulum-v1:
  n_timesteps: 20000
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  aggregation: tdu  # with UACERSAC's default aggregation_kwargs, the paper's (see below)
  policy_kwargs: "dict(n_critics=5, diversity=True, net_arch=[256, 256, 256])"

# === Gymnasium MuJoCo (v5) ===
# Not tasks of the paper: its shared settings applied to the usual single-agent benchmarks, with
# Gymnasium's own 1000-step horizon and SB3's one gradient step per environment step.

HalfCheetah-v5: &paper
  n_timesteps: !!float 1e6  # [zoo] (its MuJoCo defaults)
  policy: MlpPolicy
  learning_rate: !!float 1e-4  # actor [paper]
  qf_learning_rate: !!float 3e-4  # critics [paper]
  ent_coef_learning_rate: !!float 3e-4  # temperature [paper]
  ent_coef: auto_0.005  # learned, initial temperature 5e-3 [paper]
  target_entropy: auto  # -dim(A) [paper] = [sb3]
  batch_size: 256  # [paper]
  buffer_size: 1000000  # [paper]
  learning_starts: 3000  # critic updates start: QARL's "initial replay memory size" [paper]
  actor_learning_starts: 5000  # actor and temperature updates start: "warmup transitions" [paper]
  uniform_warmup: false  # act with the policy from the first step [qarl], not uniformly (SB3)
  gamma: 0.99  # [paper]
  tau: 0.005  # target smoothing coefficient [paper]
  target_update_interval: 1  # [paper]
  train_freq: 1  # [sb3]
  gradient_steps: 1  # [sb3]
  aggregation: tdu  # beta(n) = beta0 exp(-decay n / N) + beta_min [paper]
  # aggregation_kwargs are UACERSAC's defaults, the paper's beta0 0.85, beta_min 0.15 (beta0 + beta_min
  # = 1), decay (lambda) 3.0; not written out, so that -params aggregation:'mean' (or any other
  # aggregation) does not get TDU's arguments.
  # K = 5 critics [paper], diverse initialisation and activations [paper], 3 x 256 ReLU hidden
  # layers for actor and critics [paper]; SB3's log-std bounds are the paper's [-20, 2].
  policy_kwargs: "dict(n_critics=5, diversity=True, net_arch=[256, 256, 256])"

Hopper-v5:
  <<: *paper

Walker2d-v5:
  <<: *paper

InvertedPendulum-v5:
  <<: *paper
  n_timesteps: !!float 1e5  # [choice] SAC balances the pole long before this

# === DeepMind Control Suite through shimmy: the paper's four tasks ===
# Observations are a dict of float64 arrays, flattened and cast to float32 (the zoo applies
# env_wrapper to training and evaluation envs alike). Gymnasium's Dict space sorts the keys, so
# walker and hopper come out in another order than dm_control's own (which sb3_uacer/... envs and
# QARL use): a policy trained here does not take those envs' observations. MultiInputPolicy is no
# alternative: walker's scalar "height" entry breaks SB3's CombinedExtractor.
# The 500-step horizon [paper] is Gymnasium's TimeLimit, set through env_kwargs so that it sits
# inside the zoo's Monitor (an env_wrapper TimeLimit would sit outside it, and the Monitor would
# never see an episode end). This zoo version passes a config's env_kwargs to the training envs
# and to enjoy, but not to the evaluation env (nor -optimize's): `python -m sb3_uacer.zoo train`
# passes them as --eval-env-kwargs unless --env-kwargs or --eval-env-kwargs is given, or evaluation
# episodes would run dm_control's own 1000 steps.

dm_control/cartpole-swingup_sparse-v0: &dm-control
  <<: *paper
  # 200 iterations x 5 episodes x 500 steps [paper]: the protagonist's steps in the paper's runs
  n_timesteps: !!float 5e5
  # One gradient step per 3 environment steps [qarl]
  train_freq: 3
  gradient_steps: 1
  env_kwargs:
    max_episode_steps: 500  # horizon [paper]
  env_wrapper:
    - gymnasium.wrappers.FlattenObservation
    - gymnasium.wrappers.DtypeObservation:
        dtype: float32

dm_control/walker-run-v0:
  <<: *dm-control

dm_control/hopper-hop-v0:
  <<: *dm-control

dm_control/cheetah-run-v0:
  <<: *dm-control
