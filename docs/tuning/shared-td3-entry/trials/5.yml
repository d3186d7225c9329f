# tune.py trial 5. Train: python -m sb3_tennis.train --view shared --algo td3 --obs local --config docs/tuning/shared-td3-entry/trials/5.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='batch')
  learning_rate: 0.000888960282433684
  buffer_size: 100000
  batch_size: 128
  tau: 0.002388079292193021
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.06305034576842869
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 200
      max_per_step: 32
