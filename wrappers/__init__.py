"""Single-agent views of Tennis for Stable-Baselines3 (installed as ``sb3_tennis.wrappers``).

- shared: :class:`TennisSharedVecEnv`, a VecEnv with one row per racket; one model for both rackets
  (the report's future work).
- self-play: :class:`TennisSelfPlayEnv` (``sb3_tennis/TennisSelfPlay-v0``); one learner against
  frozen past selves (:class:`OpponentPool`, :class:`SelfPlayCallback`).
- independent: two learners, each in a :class:`TennisSelfPlayEnv` with a fixed side against a frozen
  copy of the other, in alternating phases (``python -m sb3_tennis.train --view independent``); the
  report's setup 3.
- joint: :class:`TennisJointEnv` (``sb3_tennis/TennisJoint-v0``), 48-d observation, 4-d action; the
  report's setup 1.
- ``obs="full"`` on shared, self-play and independent: 48-d observations; the report's setup 2.
"""

from sb3_tennis.wrappers.common import full_observations
from sb3_tennis.wrappers.joint import TennisJointEnv
from sb3_tennis.wrappers.selfplay import FrozenPolicy, OpponentPool, SelfPlayCallback, TennisSelfPlayEnv
from sb3_tennis.wrappers.shared import TennisSharedVecEnv

__all__ = [
    "FrozenPolicy",
    "OpponentPool",
    "SelfPlayCallback",
    "TennisJointEnv",
    "TennisSelfPlayEnv",
    "TennisSharedVecEnv",
    "full_observations",
]
