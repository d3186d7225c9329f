# MADDPG (sb3_tennis.MADDPG) on the joint view, in rl-baselines3-zoo's schema.
# Read by `python -m sb3_tennis.train --algo maddpg --view joint`. rl_zoo3 does not know the
# algorithm: run it through the project's entry point (see the README).
# Exploration: installed by a callback (sb3_tennis.callbacks.ActionNoiseCallback); course-ou is
# the course code's own process (uniform increments, drifting positive).
# gradient_steps: an entry with an UpdatesPerEpisodeCallback has its gradient steps set by the
# callback, at the training's start and at each step; its gradient_steps (4, the course's)
# is what a run without the callback does.

# The default's recipe made multi-agent: the networks of the course's DDPG agents (128-128,
# BatchNorm after the first hidden layer, the course's init) as decentralised actors, one shared by
# both rackets, and one centralised critic per agent that takes the joint observation first and the
# joint action at its second layer; one court, Adam 2e-4, batch 128, buffer 1e5, tau 5e-3, the
# course's noise (uniform increments) with sigma 0.1, theta 0.15, 200 gradient steps per episode.
# Measured by benchmarks/compare_setups.py (docs/benchmark.md).
# Tuned by study joint-maddpg-entry (docs/tuning.md: 6 complete trials, seeds 100-101), around
# this entry (trial 0, a value of 63,541 mean court steps to solve); its best trial, 5 (30,477), is
# the entry study-trial5 below. The study is made around this entry, so it stays as it is here.
sb3_tennis/TennisJoint-v0:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 1
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  share_actor: true
  policy_kwargs: "dict(net_arch=[128, 128], course=True, norm='batch')"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

# Study joint-maddpg-entry's best trial, 5 (TPE's first; 6 complete trials, seeds 100-101): the
# joint entry above with lr 8.7e-5, tau 2.7e-3 and the noise's sigma 0.034; a value of 30,477 mean
# court steps to solve (both seeds, at 30,093 and 30,861) against the entry's 63,541 (one seed).
# On seeds 0-3, which the study never saw, side by side with the entry above under the same cap
# (levers.py study-maddpg-trial5 and joint-entry, 40,000 court steps): each solved 2 of 4 (this one
# seeds 2 and 3, at 33,150 and 24,540 court steps; the entry seeds 0 and 3, at 27,036 and 24,318),
# indistinguishable (IQM 36.6k against 33.5k, overlapping intervals; docs/tuning.md), so not promoted.
study-trial5:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 1
  learning_rate: !!float 8.732748057450673e-05
  buffer_size: 100000
  batch_size: 128
  tau: 0.0027125136516882482
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  share_actor: true
  policy_kwargs: "dict(net_arch=[128, 128], course=True, norm='batch')"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.033610728492267664, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

# MATD3: the TD3 refinements on top (twin critics per agent, target smoothing, delayed actors).
matd3:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 1
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.005
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  share_actor: true
  twin_critics: true
  target_policy_noise: 0.2
  target_noise_clip: 0.5
  policy_delay: 2
  policy_kwargs: "dict(net_arch=[128, 128], course=True, norm='batch')"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}
    - sb3_tennis.callbacks.UpdatesPerEpisodeCallback: {updates: 200, max_per_step: 32}

# The seed report's configuration with both agents learning at every step, as its two DDPG agents
# did (the independent view alternates 2,000-step phases against a frozen opponent instead): two
# independent DDPG learners, each critic on its own racket's observation and action only
# (local_critics), actor 24-256-128-2 (tanh), critic (24+2)-256-128-1, learning rates 1e-4, batch
# 128, buffer 1e5, gamma 0.99, tau 1e-3, one update per court step, the course's noise (uniform
# increments) theta 0.2 sigma 0.15. Not reproduced: the report's critic gradient clipping at 1
# and its fan-in initialisation (course=True would also move the action to the critic's 2nd layer).
# Measured by `python benchmarks/levers.py seed-report-simultaneous --seed S` (docs/learning.md).
seed-report:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 1
  learning_rate: !!float 1e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 1
  learning_starts: 128
  policy_kwargs: "dict(net_arch=dict(pi=[256, 128], qf=[256, 128]), local_critics=True)"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.15, theta: 0.2}

# The course-style MADDPG at the course's budget (4 updates per court step), without the
# default's per-episode budget: the lever maddpg-course (docs/learning.md).
# Train it with: python -m sb3_tennis.train --view joint --algo maddpg --config zoo_configs/maddpg.yml:course
course:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 1
  learning_rate: !!float 2e-4
  buffer_size: 100000
  batch_size: 128
  tau: 0.001
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  share_actor: true
  policy_kwargs: "dict(net_arch=[128, 128], course=True, norm='batch')"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: course-ou, sigma: 0.1, theta: 0.15}

# The joint view's earlier MADDPG entry (8 envs, 4 gradient steps per step of 8 courts, SB3-style
# networks, Gaussian OU noise), which the earlier levers (maddpg, maddpg-4envs, ...) vary.
8envs:
  n_timesteps: !!float 2e6
  policy: MlpPolicy
  n_envs: 8
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  tau: 0.01
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 1000
  share_actor: true
  policy_kwargs: "dict(net_arch=[128, 128])"
  callback:
    - sb3_tennis.callbacks.ActionNoiseCallback: {noise_type: ornstein-uhlenbeck, sigma: 0.2, theta: 0.15, dt: 1.0}
