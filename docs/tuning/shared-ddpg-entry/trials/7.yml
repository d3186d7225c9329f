# tune.py trial 7. Train: python -m sb3_tennis.train --view shared --algo ddpg --obs local --config docs/tuning/shared-ddpg-entry/trials/7.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='batch')
  learning_rate: 0.0004168376106016015
  buffer_size: 100000
  batch_size: 128
  tau: 0.0061028180143943185
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.18129234348813458
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 200
      max_per_step: 32
