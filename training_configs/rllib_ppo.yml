# RLlib PPO (new API stack) for the aifm environments. Run with
#   aifm rllib --env AIFM/Heading-v0                 # this file, local Ray on all cores
#   aifm rllib --env AIFM/Heading-v0 --ray auto      # on a running cluster
# Keys: env ids plus `default`; per entry the sections env_runners, training, rl_module,
# learners, resources go as keyword arguments to the AlgorithmConfig method of that name;
# env_config holds aifm env kwargs; stop has timesteps or iterations; seed seeds RLlib.
# aifm sets env_runners.gym_env_vectorize_mode = vector_entry_point: each env runner steps
# its envs as one native Rust batch (aifm.vector.AifmVectorEnv).
# normalize: RLlib's MeanStdFilter on the observations (its statistics are saved with the run
# and used by the final evaluation). See docs/training.md for what the entries reached.

default: &rllib-ppo
  algo: PPO
  seed: 0
  normalize: true
  stop:
    timesteps: 1000000
  env_config: {}
  env_runners:
    num_env_runners: 1
    num_envs_per_env_runner: 16
    rollout_fragment_length: 256
  training:
    lr: [[0, 0.0003], [1000000, 0.00001]]
    gamma: 0.99
    lambda_: 0.95
    train_batch_size_per_learner: 4096
    minibatch_size: 512
    num_epochs: 10
    clip_param: 0.2
    vf_clip_param: 100.0
    entropy_coeff: 0.0
    vf_loss_coeff: 0.5
    grad_clip: 0.5
  rl_module:
    model_config:
      fcnet_hiddens: [64, 64]
      fcnet_activation: tanh
  learners:
    num_learners: 0

# Untuned (the SB3 PPO entry's values). Measured 2026-12-13 (Ray 2.61, seed 0, 2 shared cores,
# load 2-5): 91 % success on the 100 held-out seeds (PID 100 %, 9 % crashes) after 1.0 M steps
# in 911 s (1.1 k steps/s); without `normalize` 0 % (return 730 vs 870 at 1 M steps).
# Tried 2026-12-13 (same seed, 1.0 M steps, 1041 s): SB3's network structure, i.e.
# rl_module.model_config vf_share_layers: false and free_log_std: true, and training
# use_kl_loss: false: 0 % success (return 744 +- 22 vs PID 910): the policy turns well
# (|final heading error| 0.11 deg) but saves throttle and sinks 8.8 m, out of the altitude
# band; so RLlib's defaults for these three stay.
AIFM/Heading-v0:
  <<: *rllib-ppo

# Untuned: gamma 0.995 as in the SB3 cruise entry. Measured 2026-12-13 (seed 0, load 2-5):
# 18 % success on the 100 held-out seeds (PID 94 %, no crashes; RMS altitude error 0.90 m
# vs 0.39 m) after 1.0 M steps in 1317 s: needs tuning (SB3 PPO reached 93 %).
AIFM/Cruise-v0:
  <<: *rllib-ppo
  training:
    lr: [[0, 0.0003], [1000000, 0.00001]]
    gamma: 0.995
    lambda_: 0.95
    train_batch_size_per_learner: 4096
    minibatch_size: 512
    num_epochs: 10
    clip_param: 0.2
    vf_clip_param: 100.0
    entropy_coeff: 0.0
    vf_loss_coeff: 0.5
    grad_clip: 0.5
