"""PettingZoo-style versioned module: ``tennis_v0.parallel_env(...)`` (the parallel env),
``tennis_v0.env(...)`` (the AEC env, wrapped) and ``tennis_v0.raw_env(...)`` (the AEC env, unwrapped)."""

from sb3_tennis.tennis import TennisParallelEnv, env, parallel_env, raw_env

__all__ = ["TennisParallelEnv", "env", "parallel_env", "raw_env"]
