# tune.py trial 5. Train: python -m sb3_tennis.train --view joint --algo maddpg --obs local --config docs/tuning/joint-maddpg-entry/trials/5.yml
sb3_tennis/TennisJoint-v0:
  n_timesteps: 2000000
  policy: MlpPolicy
  n_envs: 1
  learning_rate: 8.732748057450673e-05
  buffer_size: 100000
  batch_size: 128
  tau: 0.0027125136516882482
  gamma: 0.99
  train_freq: 1
  gradient_steps: 4
  learning_starts: 64
  share_actor: true
  policy_kwargs: dict(net_arch=[128, 128], course=True, norm='batch')
  callback:
  - sb3_tennis.callbacks.ActionNoiseCallback:
      noise_type: course-ou
      sigma: 0.033610728492267664
      theta: 0.15
  - sb3_tennis.callbacks.UpdatesPerEpisodeCallback:
      updates: 200
      max_per_step: 32
