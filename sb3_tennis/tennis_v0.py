"""PettingZoo-style versioned module: ``tennis_v0.parallel_env(...)`` and ``tennis_v0.env(...)``."""

from sb3_tennis.tennis import TennisParallelEnv, env, parallel_env, raw_env

__all__ = ["TennisParallelEnv", "env", "parallel_env", "raw_env"]
