"""sb3-tennis: the Unity ML-Agents 0.4 Tennis task in pure Python, for Stable-Baselines3."""

import functools
import importlib
import importlib.util
import sys
from typing import Any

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


class _AliasesAfterSB3:
    """Registers the policy aliases (``policy: CoursePolicy``) as soon as SB3 is imported, before or
    after sb3_tennis: importing sb3_tennis itself stays light (no torch, no SB3)."""

    def find_spec(self, name: str, path: Any = None, target: Any = None) -> Any:
        if name != "stable_baselines3":
            return None
        sys.meta_path.remove(self)
        spec = importlib.util.find_spec(name)
        if spec is not None and spec.loader is not None:
            exec_module = spec.loader.exec_module

            def exec_and_register(module: Any) -> None:
                exec_module(module)
                importlib.import_module("sb3_tennis.policies")

            spec.loader.exec_module = exec_and_register  # type: ignore[method-assign]
        return spec


if "stable_baselines3" in sys.modules:  # rl_zoo3 imports SB3, then its --gym-packages
    import sb3_tennis.policies  # noqa: F401
else:
    sys.meta_path.insert(0, _AliasesAfterSB3())

# The Gymnasium views, for gym.make and rl_zoo3's --gym-packages sb3_tennis. Their options are
# gym.make kwargs. Truncation (max_cycles, 1001 steps by default) is the env's own: no TimeLimit.
# The views that are not Gymnasium envs (a VecEnv, two learners) are registered to say what to use.
for _view in views.REGISTRY.values():
    if _view.env_id not in gymnasium.registry:
        _entry = _view.env_class if _view.gym_make else functools.partial(views.refuse_gym_make, _view.env_id)
        gymnasium.register(_view.env_id, entry_point=_entry)
