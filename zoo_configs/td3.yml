# TD3 on the Tennis views, in rl-baselines3-zoo's schema (entries keyed by env id).
# Read by `python -m sb3_tennis.train`, by rl_zoo3 itself for the joint and self-play entries
# (--conf-file zoo_configs/td3.yml) and through `python -m sb3_tennis.zoo` for all of them.
# Exploration: installed by a callback (sb3_tennis.callbacks.ActionNoiseCallback). noise_type:
# course-ou is the course code's own process (uniform increments, drifting positive);
# ornstein-uhlenbeck is SB3's Gaussian one at dt = 1 (rl_zoo3's own noise_type: ornstein-uhlenbeck
# has SB3's dt = 0.01, which barely explores here).
# gradient_steps: an entry with an UpdatesPerEpisodeCallback has its gradient steps set by the
# callback, at the training's start and at each step; its gradient_steps (4, the course's)
# is what a run without the callback does.

# The default's recipe (zoo_configs/ddpg.yml's shared entry: the course's agent with 200 gradient
# steps per episode and tau 5e-3) trained by TD3: twin critics, target smoothing and a delayed actor on top. The
# course's agent under TD3 (4 per court step) is the lever course-td3 (docs/learning.md); this
# entry is measured by benchmarks/compare_setups.py (docs/benchmark.md).
# Tuned by study shared-td3-entry (docs/tuning.md: 6 complete trials and 1 pruned, seeds
# 100-101): its best trial is this entry itself (trial 0, a value of 29,488 mean court steps to
# solve).
sb3_tennis/TennisShared-v0:
  n_timesteps: !!float 2e6
  env_kwargs: {n_courts: 1}
  policy: CoursePolicy
  policy_kwargs: "dict(net_arch=[128, 128], norm='batch')"
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

# The other views with the default's recipe (the course's networks, noise and hyperparameters,
# one court, 200 gradient steps per episode, tau 5e-3). Measured by benchmarks/compare_setups.py
# (docs/benchmark.md).
sb3_tennis/TennisSelfPlay-v0:
  n_timesteps: !!float 2e6
  n_envs: 1
  policy: CoursePolicy
  policy_kwargs: "dict(net_arch=[128, 128], norm='batch')"
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}
    - sb3_tennis.wrappers.selfplay.SelfPlayCallback: {every: 10000}

sb3_tennis/TennisIndependent-v0:
  n_timesteps: !!float 2e6
  n_envs: 1
  policy: CoursePolicy
  policy_kwargs: "dict(net_arch=[128, 128], norm='batch')"
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

sb3_tennis/TennisJoint-v0:
  n_timesteps: !!float 2e6
  n_envs: 1
  policy: CoursePolicy
  policy_kwargs: "dict(net_arch=[128, 128], norm='batch')"
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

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
