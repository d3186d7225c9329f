"""Single-agent views of Tennis for Stable-Baselines3 (installed as ``sb3_tennis.wrappers``).

- shared: :class:`TennisSharedVecEnv`, a VecEnv with one row per racket; one model for both rackets
  (the report's future work).
- self-play: :class:`TennisSelfPlayEnv` (``sb3_tennis/TennisSelfPlay-v0``); one learner against
  frozen past selves (:class:`OpponentPool`, :class:`FrozenPolicy`, :class:`SelfPlayCallback`).
- independent: two learners, each in a :class:`TennisSelfPlayEnv` with a fixed side against a frozen
  copy of the other, in alternating phases (``python -m sb3_tennis.train --view independent``); the
  report's setup 3.
- joint: :class:`TennisJointEnv` (``sb3_tennis/TennisJoint-v0``), 48-d observation, 4-d action; the
  report's setup 1.
- ``obs="full"`` on shared, self-play and independent: 48-d observations; the report's setup 2.

The Gymnasium views import neither torch nor SB3. What needs them is imported on first use:
:class:`TennisSharedVecEnv` (an SB3 ``VecEnv``, :mod:`sb3_tennis.wrappers.shared`),
:class:`FrozenPolicy` and :class:`SelfPlayCallback` (:mod:`sb3_tennis.wrappers.snapshots`).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

from sb3_tennis.wrappers.common import full_observations
from sb3_tennis.wrappers.joint import TennisJointEnv
from sb3_tennis.wrappers.selfplay import OpponentPool, TennisSelfPlayEnv

if TYPE_CHECKING:
    from sb3_tennis.wrappers.shared import TennisSharedVecEnv
    from sb3_tennis.wrappers.snapshots import FrozenPolicy, SelfPlayCallback

# name -> the module that defines it; these import torch and SB3, so they load on first access
_LAZY = {
    "FrozenPolicy": "sb3_tennis.wrappers.snapshots",
    "SelfPlayCallback": "sb3_tennis.wrappers.snapshots",
    "TennisSharedVecEnv": "sb3_tennis.wrappers.shared",
}

__all__ = [
    "FrozenPolicy",
    "OpponentPool",
    "SelfPlayCallback",
    "TennisJointEnv",
    "TennisSelfPlayEnv",
    "TennisSharedVecEnv",
    "full_observations",
]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
        globals()[name] = value  # later lookups skip this function
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
