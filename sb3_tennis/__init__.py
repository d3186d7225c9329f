"""sb3-tennis: the Unity ML-Agents 0.4 Tennis task in pure Python, for Stable-Baselines3."""

import functools
import sys

import gymnasium

from sb3_tennis import tennis_v0, views
from sb3_tennis.core import TennisCourts
from sb3_tennis.score import ScoreTracker, episode_score

__version__ = "0.1.0"
__all__ = ["MADDPG", "ScoreTracker", "TennisCourts", "episode_score", "tennis_v0"]


def __getattr__(name: str):
    # MADDPG imports torch and SB3: only when asked for, so that the env stays light to import.
    if name == "MADDPG":
        from sb3_tennis.maddpg import MADDPG

        return MADDPG
    raise AttributeError(f"module 'sb3_tennis' has no attribute {name!r}")


# rl_zoo3 imports SB3, then its --gym-packages: register the policy aliases (policy: CoursePolicy)
# for its configs then. Without SB3 loaded, importing sb3_tennis stays light.
if "stable_baselines3" in sys.modules:
    import sb3_tennis.policies  # noqa: F401

# The Gymnasium views, for gym.make and rl_zoo3's --gym-packages sb3_tennis. Their options are
# gym.make kwargs. Truncation (max_cycles, 1001 steps by default) is the env's own: no TimeLimit.
# The views that are not Gymnasium envs (a VecEnv, two learners) are registered to say what to use.
for _view in views.REGISTRY.values():
    if _view.env_id not in gymnasium.registry:
        _entry = _view.env_class if _view.gym_make else functools.partial(views.refuse_gym_make, _view.env_id)
        gymnasium.register(_view.env_id, entry_point=_entry)
