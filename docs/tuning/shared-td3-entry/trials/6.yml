# tune.py trial 6. Train: python -m sb3_tennis.train --view shared --algo td3 --obs local --config docs/tuning/shared-td3-entry/trials/6.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='batch')
  learning_rate: 0.0003863770548300808
  buffer_size: 100000
  batch_size: 256
  tau: 0.020491878613433538
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.19831810421434048
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 200
      max_per_step: 32
