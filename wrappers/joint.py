"""One model drives both rackets: the joint-action centralised view (the report's setup 1)."""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces

from sb3_tennis.core import MAX_CYCLES, OBSERVE_BALL_VELOCITY
from sb3_tennis.wrappers.common import agent_observations, obs_size
from sb3_tennis.wrappers.court_env import CourtEnv


class TennisJointEnv(CourtEnv):
    """Centralised learning and acting: a Gymnasium env in which one agent drives both rackets.

    ## Description
    The court of :class:`sb3_tennis.tennis.TennisParallelEnv`, seen by one agent that observes both
    rackets and acts for both (the cooperative reading of Tennis: the longer the rally, the more
    both rackets earn). Any single-agent algorithm trains on it unchanged; MADDPG
    (:class:`sb3_tennis.MADDPG`) reads ``agent_split``, the agents' slices of the observation and
    the action, to give each racket its own actor and critic.

    ## Action Space
    ``Box(-1, 1, (4,), float32)``: ``player_0``'s 2, then ``player_1``'s 2, each in its own mirrored
    frame, as in the PettingZoo env (index 0: move, +1 = towards the net; index 1: jump if above
    0.5). Finite values outside [-1, 1] are clamped; a non-finite action raises ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (48,), float32)``; with ``obs="full"``, ``Box(-inf, inf, (96,), float32)``.

    | slots (``"local"``) | slots (``"full"``) | value |
    |---|---|---|
    | 0-23 | 0-23 | ``player_0``'s 24 (racket B, in its mirrored frame) |
    | - | 24-47 | ``player_1``'s 24, in ``player_0``'s frame |
    | 24-47 | 48-71 | ``player_1``'s 24 (racket A, in its mirrored frame) |
    | - | 72-95 | ``player_0``'s 24, in ``player_1``'s frame |

    Each agent's 24 are the PettingZoo env's: 3 stacked frames of (racket x, y, vx, vy, ball x, y,
    then the racket's velocity again, or the ball's with ``observe_ball_velocity=True``).

    ## Rewards
    The sum of the two agents' rewards under the PettingZoo env's rules (+0.1 for playing the ball
    over the net, -0.01 for dropping it or hitting it out). ``info["rewards"]`` holds the per-agent
    rewards (player_0, player_1), on every step.

    ## Starting State
    A new serve, as in the PettingZoo env.

    ## Episode End
    - Termination: the ball touches a floor, a wall or the net.
    - Truncation: on the ``max_cycles``-th step (the env's own limit; no ``TimeLimit`` wrapper).

    On the last step ``info`` holds the episode's Tennis score (``episode_score``, the maximum over
    both rackets' returns), ``episode_returns`` (player_0, player_1) and ``episode_length``.

    ## Arguments
    ``gym.make("sb3_tennis/TennisJoint-v0", obs="local", max_cycles=1001,
    observe_ball_velocity=False, render_mode=None)``

    - ``obs``: ``"local"`` or ``"full"`` (see Observation Space).
    - ``max_cycles``: the step on which an episode still going is truncated.
    - ``observe_ball_velocity``: observe the ball's velocity (off in the Unity build).
    - ``render_mode``: None or ``"rgb_array"`` (a frame of the court).

    Seeding: ``reset(seed=s)`` seeds the court's stream (the same serves as ``tennis_v0`` with the
    same seed).

    ## Version History
    - v0: first release.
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
        action = np.asarray(action, dtype=np.float64)  # the court clamps it
        if action.shape != (4,):
            raise ValueError(f"action has shape {action.shape}, expected (4,): {action.tolist()}")
        obs, rewards, terminated, truncated, info = self._step_court(action.reshape(2, 2))
        info["rewards"] = rewards.copy()
        return self._observe(obs), float(rewards.sum()), terminated, truncated, info
