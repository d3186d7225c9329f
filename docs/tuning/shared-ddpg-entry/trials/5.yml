# tune.py trial 5. Train: python -m sb3_tennis.train --view shared --algo ddpg --obs local --config docs/tuning/shared-ddpg-entry/trials/5.yml
sb3_tennis/TennisShared-v0:
  n_timesteps: 2000000
  env_kwargs:
    n_courts: 1
  policy: CoursePolicy
  policy_kwargs: dict(net_arch=[128, 128], norm='layer')
  learning_rate: 0.00015692880343292506
  buffer_size: 100000
  batch_size: 256
  tau: 0.024451635862521758
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.2360596080106922
      theta: 0.15
