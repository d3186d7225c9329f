# CrossQ (sb3-contrib; Bhatt et al. 2024: batch-normalised critics, no target networks) on the
# Tennis views, in rl-baselines3-zoo's schema (entries keyed by env id). A stochastic policy: it
# explores by its own entropy, so no action noise. Read by `python -m sb3_tennis.train --algo crossq`
# and by rl_zoo3 itself (--conf-file zoo_configs/crossq.yml).
# The hand-set 8-court entries. On one court with 4 updates per court step (the levers crossq-1court
# and tqc-1court of docs/learning.md, seed 0, AMD EPYC) neither solved within a 20-minute cap: CrossQ
# at 55 ms a gradient step reached a best 100-episode mean of 0.08 by episode 231, TQC at 26 ms 0.15
# by episode 295.

sb3_tennis/TennisShared-v0:
  n_timesteps: !!float 2e6
  env_kwargs: {n_courts: 8}
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], qf=[512, 512]))"

sb3_tennis/TennisSelfPlay-v0:
  n_timesteps: !!float 2e6
  n_envs: 8
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], qf=[512, 512]))"
  callback:
    - sb3_tennis.wrappers.selfplay.SelfPlayCallback: {every: 10000}

sb3_tennis/TennisIndependent-v0:
  n_timesteps: !!float 2e6
  n_envs: 4
  gradient_steps: 2
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], qf=[512, 512]))"

sb3_tennis/TennisJoint-v0:
  n_timesteps: !!float 2e6
  n_envs: 8
  gradient_steps: 4
  policy: MlpPolicy
  learning_rate: !!float 1e-3
  buffer_size: 200000
  batch_size: 256
  gamma: 0.99
  train_freq: 1
  learning_starts: 1000
  policy_kwargs: "dict(net_arch=dict(pi=[256, 256], qf=[512, 512]))"
