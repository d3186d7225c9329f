# tune.py trial 3. Train: python -m sb3_tennis.train --view shared --algo td3 --obs local --config docs/tuning/shared-td3-entry/trials/3.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='batch')
  learning_rate: 0.0004997004985720093
  buffer_size: 100000
  batch_size: 256
  tau: 0.001470642902608215
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.15173679228293285
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 50
      max_per_step: 32
