# CrossQ (sb3-contrib; Bhatt et al. 2024: batch-normalised critics, no target networks) on the
# Tennis views, in rl-baselines3-zoo's schema (entries keyed by env id). A stochastic policy: it
# explores by its own entropy, so no action noise. Read by `python -m sb3_tennis.train --algo crossq`
# and by rl_zoo3 itself (--conf-file zoo_configs/crossq.yml).
# Not measured yet on this court (the levers crossq-1court and tqc-1court of docs/learning.md are
# unrun): the hand-set 8-court entries.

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
