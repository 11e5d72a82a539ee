# PPO hyperparameters for the aifm environments (rl-baselines3-zoo conventions).
# Keys: env ids plus `default`; reserved keys n_envs, n_timesteps, policy, normalize, env_kwargs,
# policy_kwargs, seed, smoothness (see python/aifm/training/hyperparams.py); every other key is a
# PPO keyword.
# Schedules: lin_<v> decays linearly from v to 0. Read with `aifm train --algo ppo --env ID`.
# "Held-out" below: `aifm evaluate RUN --episodes 100` (seeds 1000000..1000099, never used in
# training); validation seeds 2000000.. pick the best model during training.

default: &ppo-defaults
  n_envs: 16
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize: true
  n_steps: 256
  batch_size: 512
  n_epochs: 10
  gamma: 0.99
  gae_lambda: 0.95
  learning_rate: lin_3e-4
  clip_range: 0.2
  ent_coef: 0.0
  vf_coef: 0.5
  max_grad_norm: 0.5
  policy_kwargs:
    log_std_init: -1.0
    net_arch: [64, 64]
    activation_fn: tanh

# Tuned 2026-12-13 (commit c78d116, seed 0, 2 shared cores): 100 % success on 100 held-out
# seeds (PID 100 %) after 1.0 M steps; validation success first 100 % at 650 k steps;
# 200 s wall time (5.0 k steps/s), 25 % of it stepping the env; re-measured 2026-12-13 on a
# quiet machine with the env on one thread (the default for 16 envs since 8a5a496): 156 s
# (6.4 k steps/s), 10 % stepping, the same model bit for bit (100 %, return 827 +- 68).
AIFM/Heading-v0:
  <<: *ppo-defaults

# Tuned 2026-12-13 (commit 4438237, seed 0, 2 shared cores): 93 % success on 100 held-out
# seeds (PID 94 %) after 1.0 M steps, 232 s wall time (4.3 k steps/s), 22 % stepping the env.
# gamma 0.995 matters: with the default 0.99 the same run reached 76 % (altitude hold needs
# the longer horizon); validation success was still rising at 1 M steps.
AIFM/Cruise-v0:
  <<: *ppo-defaults
  gamma: 0.995

# Untuned: the defaults, not yet measured (the PID baseline reaches 100 %).
AIFM/Tethered-v0:
  <<: *ppo-defaults

# Tuned 2026-12-18 (issue 17, aifm-core of 232c4dd, `aifm train --seed 0|1|2`, 100 held-out
# seeds each, best model): 91 / 88 / 93 % success (median 91 %; PID 93 %), mean_abs_action_change
# 0.016 / 0.019 / 0.018 (PID 0.011), energy 6.60-6.79 J (0.98-1.01x the PID's 6.72 J), motor
# current >= 0 (the unidirectional ESC); robust setting: see docs/training.md, "v1". 1.0 M steps:
# 240 s on the idle 2-core machine (`make train`, seed 0, the same model bit for bit), 1292 s
# shared with four other trainings.
# gSDE (state-dependent exploration, Raffin et al. 2021, as rl-baselines3-zoo's PyBullet
# entries) makes v1 learnable: the v0 settings reach 0 % here (the policy under-throttles and
# sinks). Without the CAPS smoothness terms the same entry reaches 93 / 77 / 91 % with actions
# that chatter (action change 0.41-0.54); spatial 10 + temporal 10 give 82 / 85 / 84 % at
# 0.006-0.008 (too smooth to turn in time); spatial 5 + temporal 2 meet both targets.
AIFM/Heading-v1:
  <<: *ppo-defaults
  gamma: 0.995
  use_sde: true
  sde_sample_freq: 4
  ent_coef: 1.0e-4
  smoothness:
    coef: 5.0
    sigma: 0.2
    temporal: 2.0
  policy_kwargs:
    log_std_init: -2.0
    net_arch: [64, 64]
    activation_fn: tanh

# Tuned 2026-12-18 (issue 17, seed 0, 100 held-out seeds): the v0 settings (gamma 0.995)
# reach 38 % success (PID 88 %), mean_abs_action_change 0.17; Heading-v1's gSDE entry reaches
# 10 % validation success. Both hold the airspeed far better than the PID (RMS 0.09 m/s vs
# 0.39) and the altitude worse (0.68-0.93 m vs 0.41; success needs < 0.5); re-weighting the
# reward toward altitude gives 41 % (docs/training.md, "Measured results, v1").
AIFM/Cruise-v1:
  <<: *ppo-defaults
  gamma: 0.995

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Tethered-v1:
  <<: *ppo-defaults

# Untuned (issue 19): the defaults with the horizon of the altitude-holding tasks (gamma 0.995,
# as Cruise); not yet trained. The PID baseline's figures are in docs/tasks.md.
AIFM/Altitude-v1:
  <<: *ppo-defaults
  gamma: 0.995

# Untuned (issue 19): as AIFM/Altitude-v1; not yet trained.
AIFM/Gust-v1:
  <<: *ppo-defaults
  gamma: 0.995

# Untuned (issue 19): the defaults (6 s episodes: the default gamma 0.99 spans them); not yet
# trained.
AIFM/Recovery-v1:
  <<: *ppo-defaults

# Untuned (issue 19): the defaults with a longer horizon (60 s episodes, gates 3-8 s apart:
# gamma 0.995); not yet trained. The PID baseline's figures are in docs/tasks.md.
AIFM/Waypoints-v1:
  <<: *ppo-defaults
  gamma: 0.995
