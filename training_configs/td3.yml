# TD3 hyperparameters for the aifm environments (rl-baselines3-zoo conventions).
# Keys: env ids plus `default`; reserved keys n_envs, n_timesteps, policy, normalize, env_kwargs,
# policy_kwargs, seed, noise_type, noise_std (see python/aifm/configs.py); every other key is a
# TD3 keyword. Read with `aifm train --algo td3 --env ID`.

default: &td3-defaults
  n_envs: 8
  n_timesteps: !!float 1e6
  policy: MlpPolicy
  normalize:
    norm_obs: true
    norm_reward: false
  learning_rate: !!float 1e-3
  buffer_size: 300000
  learning_starts: 10000
  batch_size: 256
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  noise_type: normal
  noise_std: 0.1
  policy_kwargs:
    net_arch: [128, 128]

# Untuned: the SAC settings with Gaussian exploration noise; not yet measured.
AIFM/Heading-v0:
  <<: *td3-defaults

# Untuned: not yet measured.
AIFM/Cruise-v0:
  <<: *td3-defaults

# Untuned: not yet measured.
AIFM/Tethered-v0:
  <<: *td3-defaults

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Heading-v1:
  <<: *td3-defaults

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Cruise-v1:
  <<: *td3-defaults

# Untuned (issue 17): the v0 settings carried over, not yet measured on v1.
AIFM/Tethered-v1:
  <<: *td3-defaults
