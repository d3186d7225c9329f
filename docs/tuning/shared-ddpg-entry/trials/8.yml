# tune.py trial 8. Train: python -m sb3_tennis.train --view shared --algo ddpg --obs local --config docs/tuning/shared-ddpg-entry/trials/8.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='batch')
  learning_rate: 9.196549768176405e-05
  buffer_size: 100000
  batch_size: 128
  tau: 0.010358079977006635
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.060318681409517266
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 400
      max_per_step: 32
