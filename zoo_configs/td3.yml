# TD3 on the Tennis views, in rl-baselines3-zoo's schema (entries keyed by env id).
# Read by `python -m sb3_tennis.train` and by rl_zoo3 itself (--conf-file zoo_configs/td3.yml).
# Exploration: SB3's Gaussian Ornstein-Uhlenbeck process at dt = 1, installed by a callback
# (rl_zoo3's noise_type: ornstein-uhlenbeck has SB3's dt = 0.01, which barely explores here).
# The course code's own process (uniform increments, drifting positive) is noise_type: course-ou.

# The course's agent (zoo_configs/ddpg.yml's `course` entry) trained by TD3: its twin critics, target
# smoothing and delayed actor on top. Measured by `python benchmarks/levers.py course-td3 --seed S`
# (docs/benchmark.md).
sb3_tennis/TennisShared-v0:
  n_timesteps: !!float 2e6
  env_kwargs: {n_courts: 1}
  policy: CoursePolicy
  policy_kwargs: "dict(net_arch=[128, 128], norm='batch')"
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}

# Hand-set, not re-measured: the self-play, independent and joint entries below (8 courts or envs,
# 4 gradient steps per step, SB3's networks) are those docs/benchmark.md's comparison measured.
sb3_tennis/TennisSelfPlay-v0:
  n_timesteps: !!float 2e6
  n_envs: 8
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: ornstein-uhlenbeck, sigma: 0.2, theta: 0.15, dt: 1.0}
    - sb3_tennis.wrappers.selfplay.SelfPlayCallback: {every: 10000}

sb3_tennis/TennisIndependent-v0:
  n_timesteps: !!float 2e6
  n_envs: 4
  gradient_steps: 2
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: ornstein-uhlenbeck, sigma: 0.2, theta: 0.15, dt: 1.0}

sb3_tennis/TennisJoint-v0:
  n_timesteps: !!float 2e6
  n_envs: 8
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: ornstein-uhlenbeck, sigma: 0.2, theta: 0.15, dt: 1.0}

# The shared view's earlier entry, which docs/benchmark.md's comparison measured as shared-td3 and
# full-obs-td3.
shared-8courts:
  n_timesteps: !!float 2e6
  env_kwargs: {n_courts: 8}
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: ornstein-uhlenbeck, sigma: 0.2, theta: 0.15, dt: 1.0}
