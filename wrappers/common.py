"""What the views share: observation layouts and the end-of-episode info they all report."""

from __future__ import annotations

from typing import Any

import numpy as np

from sb3_tennis.core import OBS_SIZE
from sb3_tennis.score import episode_score

OBS_MODES = ("local", "full")
# Multiplying another racket's observation by this expresses it in this racket's mirrored frame:
# the two rackets' frames differ by the sign of every x quantity (slots 0, 2, 4, 6 of each frame).
MIRROR_SIGNS = np.tile(np.array([-1, 1] * 4, np.float32), 3)


def check_obs_mode(obs: str) -> str:
    if obs not in OBS_MODES:
        raise ValueError(f"unknown obs={obs!r}; expected one of {list(OBS_MODES)}")
    return obs


def obs_size(obs: str) -> int:
    """24 for local observations, 48 for full ones (own 24, then the other racket's 24)."""
    return OBS_SIZE * (2 if check_obs_mode(obs) == "full" else 1)


def full_observations(obs: np.ndarray) -> np.ndarray:
    """``(..., 2, 24)`` per-agent observations to ``(..., 2, 48)``: each agent's own 24, then the
    other agent's 24 expressed in this agent's mirrored frame."""
    other = obs[..., ::-1, :] * MIRROR_SIGNS
    return np.concatenate([obs, other], axis=-1)


def agent_observations(obs: np.ndarray, mode: str) -> np.ndarray:
    """Per-agent observations of the batched core in the layout of ``mode``."""
    return full_observations(obs) if mode == "full" else obs


def episode_info(returns: np.ndarray, length: int) -> dict[str, Any]:
    """The keys every view adds to ``info`` on the step an episode ends.

    ``episode_score`` is the Tennis score (max over agents); ``episode_returns`` holds
    (player_0, player_1)'s summed rewards; ``episode_length`` the env steps.
    """
    return {
        "episode_score": episode_score(returns),
        "episode_returns": np.array(returns, dtype=np.float64),
        "episode_length": int(length),
    }
