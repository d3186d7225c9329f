"""One model drives both rackets: the joint-action centralised view (the report's setup 1)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_tennis.core import MAX_CYCLES, OBSERVE_BALL_VELOCITY
from sb3_tennis.wrappers.common import agent_observations, obs_size
from sb3_tennis.wrappers.court_env import CourtEnv


class TennisJointEnv(CourtEnv):
    """Centralised learning and acting: one observation of both rackets, one action for both.

    - Observation ``Box(-inf, inf, (48,), float32)``: ``player_0``'s 24 (racket B, in its mirrored
      frame), then ``player_1``'s 24 (racket A). With ``obs="full"`` each agent's block is its full
      48 (own, then the other's in its frame): 96 in all.
    - Action ``Box(-1, 1, (4,), float32)``: ``player_0``'s 2, then ``player_1``'s 2, each in its own
      mirrored frame (+1 on the first component = towards the net).
    - Reward: the sum of the two agents' rewards (the cooperative reading). ``info["rewards"]``
      holds the per-agent rewards (player_0, player_1); on the last step, ``info`` holds the
      episode's Tennis score (``episode_score``, ``episode_returns``, ``episode_length``).

    ``agent_split`` describes the agents' slices (for MADDPG's decentralised actors).
    Registered as ``sb3_tennis/TennisJoint-v0``.
    """

    def __init__(
        self,
        obs: str = "local",
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(obs, max_cycles, observe_ball_velocity, render_mode)
        per_agent = obs_size(obs)
        self.observation_space = spaces.Box(-np.inf, np.inf, (2 * per_agent,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (4,), np.float32)
        self.agent_split = {
            "observations": [slice(0, per_agent), slice(per_agent, 2 * per_agent)],
            "actions": [slice(0, 2), slice(2, 4)],
        }

    def _observe(self, per_agent: np.ndarray) -> np.ndarray:
        return agent_observations(per_agent, self.obs_mode).reshape(-1)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        return self._observe(self._serve(seed)), {}

    def step(self, action: np.ndarray):
        action = np.asarray(action, dtype=np.float32)
        if action.shape != (4,):
            raise ValueError(f"action has shape {action.shape}, expected (4,): {action.tolist()}")
        obs, rewards, terminated, truncated, info = self._step_court(action.reshape(2, 2))
        info["rewards"] = rewards.copy()
        return self._observe(obs), float(rewards.sum()), terminated, truncated, info
