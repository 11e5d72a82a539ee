# SAC hyperparameters for the aifm environments (rl-baselines3-zoo conventions).
# Keys: env ids plus `default`; reserved keys n_envs, n_timesteps, policy, normalize, env_kwargs,
# policy_kwargs, seed, noise_type, noise_std (see python/aifm/configs.py); every other key is a
# SAC keyword. Read with `aifm train --algo sac --env ID`.
# "Held-out" below: `aifm evaluate RUN --episodes 100` (seeds 1000000..1000099, never used in
# training). One gradient step per batch step of 8 envs keeps SAC near 500-700 steps/s on two
# shared cores: the learner, not the env, is the bottleneck (env stepping < 10 % of the time).

default: &sac-defaults
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: !!float 3e-4
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  ent_coef: auto
  policy_kwargs:
    net_arch: [128, 128]

# Tuned 2026-12-13 (commit 107d7c0, seed 0, 2 shared cores): 100 % success on 100 held-out
# seeds (PID 100 %) with the best model at 600 k steps; the run was stopped (SIGTERM) at
# 608 k steps after 20.5 min (495 steps/s, 9 % of it stepping the env). Validation success:
# 85 % at 450 k, 100 % from 550 k; crashes (100 %) around 150-200 k before it recovered.
AIFM/Heading-v0:
  <<: *sac-defaults

# Tuned 2026-12-13 (commit 4438237, seed 0, 2 shared cores): 100 % success on 100 held-out
# seeds (PID 94 %) with the best model at 400 k steps (altitude RMS 0.13 m, PID 0.39 m); the
# run was stopped (SIGTERM) at 471 k steps after 19.8 min (396 steps/s, 7 % stepping the env).
# Validation success 95 % at 300 k, 100 % at 350-400 k, 90 % at 450 k. gamma 0.995 as for PPO.
AIFM/Cruise-v0:
  <<: *sac-defaults
  gamma: 0.995

# Untuned: the defaults, not yet measured (the PID baseline reaches 100 %).
AIFM/Tethered-v0:
  <<: *sac-defaults

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Heading-v1:
  <<: *sac-defaults

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Cruise-v1:
  <<: *sac-defaults
  gamma: 0.995

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Tethered-v1:
  <<: *sac-defaults

# Untuned (issue 19): the defaults with a longer horizon (60 s episodes: gamma 0.995); not yet
# trained.
AIFM/Waypoints-v1:
  <<: *sac-defaults
  gamma: 0.995
