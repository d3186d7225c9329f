# tune.py trial 6. Train: python -m sb3_tennis.train --view shared --algo ddpg --obs local --config docs/tuning/shared-ddpg-entry/trials/6.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm=None)
  learning_rate: 0.0011390074675706073
  buffer_size: 100000
  batch_size: 64
  tau: 0.014502276176498585
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.28044969288327326
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 400
      max_per_step: 32
