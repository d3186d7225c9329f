"""rl-zoo style hyperparameter files (installed as ``sb3_tennis.zoo_configs``)."""
