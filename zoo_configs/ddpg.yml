# DDPG on the Tennis views, in rl-baselines3-zoo's schema (entries keyed by env id).
# Read by `python -m sb3_tennis.train`, by rl_zoo3 itself for the joint and self-play entries
# (--conf-file zoo_configs/ddpg.yml) and through `python -m sb3_tennis.zoo` for all of them.
# Exploration: installed by a callback (sb3_tennis.callbacks.ActionNoiseCallback). noise_type:
# course-ou is the course code's own process (uniform increments, drifting positive);
# ornstein-uhlenbeck is SB3's Gaussian one at dt = 1 (rl_zoo3's own noise_type: ornstein-uhlenbeck
# has SB3's dt = 0.01, which barely explores here).
# gradient_steps: an entry with an UpdatesPerEpisodeCallback has its gradient steps set by the
# callback, at the training's start and at each step; its gradient_steps (4, the course's)
# is what a run without the callback does.

# The default of `make train` and of `python -m sb3_tennis.train`: the course's agent (the entry
# `course` below) with a budget of 200 gradient steps per episode in place of 4 per court step,
# and target networks that follow 5 times faster (tau 5e-3 in place of 1e-3).
# Measured by `python benchmarks/levers.py course-episode200-tau005 --seed S` (docs/learning.md).
# Tuned by study shared-ddpg-entry (docs/tuning.md: 7 complete trials, seeds 100-101): its best
# trial is this entry itself (trial 0, a value of 23,520 mean court steps to solve); the runner-up,
# trial 8 (72,532), is levers.py's study-trial8.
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

# The seed report's own configuration (two DDPG agents, Udacity's ddpg-bipedal code):
# actor 24-256-128-2 (tanh), critic (24+2)-256-128-1, learning rates 1e-4 / 1e-4, batch 128,
# buffer 1e5, gamma 0.99, tau 1e-3, the course's OU noise (uniform increments) theta 0.2 sigma 0.15,
# one update per step.
# Not reproduced exactly by SB3: the report clips the critic's gradient norm at 1 (SB3's DDPG does
# not clip), initialises layers with the course's fan-in uniform scheme, and concatenates the action
# at the critic's first layer as SB3 does (24+2 in), so that part matches.
seed-report:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  learning_rate: !!float 1e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 128
  policy_kwargs: "dict(net_arch=dict(pi=[256, 128], qf=[256, 128]))"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.15, theta: 0.2}

# The course's DDPG agent, as a Tennis solution built on udacity/deep-reinforcement-learning's
# ddpg-bipedal code sets it: one actor and one critic for both rackets (the shared view, one court),
# course-style networks 128-128 with BatchNorm after the first hidden layer and the action entering
# the critic at its second layer, Adam 2e-4, batch 128, buffer 1e5, tau 1e-3, 4 updates per court
# step (2 per racket), the course's noise (uniform increments) with sigma 0.1, theta 0.15.
# Train it with: python -m sb3_tennis.train --view shared --config zoo_configs/ddpg.yml:course
course:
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

# The self-play view's earlier entry (8 courts, 4 gradient steps per step of 8 courts, SB3's
# networks, Gaussian OU noise), which solved at a median of 2,567 episodes over seeds 0-4
# (docs/benchmark.md, "Self-play DDPG until solved") and trained the shipped selfplay-ddpg policy.
# Train it with: python -m sb3_tennis.train --view selfplay --config zoo_configs/ddpg.yml:selfplay-8envs
selfplay-8envs:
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

# The shared view's earlier entry (8 courts, 4 gradient steps per step of 8 courts, SB3's networks),
# which docs/benchmark.md's comparison measured as shared-ddpg and full-obs-ddpg; the levers of that
# table vary it.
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
