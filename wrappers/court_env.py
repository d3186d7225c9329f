"""The base of the single-court Gymnasium views."""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np

from sb3_tennis.core import (
    DONE,
    MAX_CYCLES,
    OBSERVE_BALL_VELOCITY,
    RENDER_FPS,
    TennisCourts,
    warn_no_render_mode,
)
from sb3_tennis.wrappers.common import check_obs_mode, episode_info


class CourtEnv(gym.Env):
    """A Gymnasium env over one court of the physics core. Subclasses define the spaces and how
    the two rackets' actions and rewards are read from a single agent's."""

    metadata = {"render_modes": ["rgb_array"], "render_fps": RENDER_FPS}

    def __init__(
        self,
        obs: str = "local",
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
        render_mode: str | None = None,
    ) -> None:
        if render_mode not in (None, *self.metadata["render_modes"]):
            raise ValueError(
                f"render_mode={render_mode!r}; expected None or one of {self.metadata['render_modes']}"
            )
        self.obs_mode = check_obs_mode(obs)
        self.render_mode = render_mode
        self.courts = TennisCourts(1, max_cycles, observe_ball_velocity)
        self._actions = np.zeros((1, 2, 2), np.float64)  # the core clamps them
        self._renderer = None

    def _serve(self, seed: int | None) -> np.ndarray:
        """Serve a new ball. A seed seeds both the court's stream (the serves, as in
        ``tennis_v0`` with the same seed) and ``np_random`` (what the view itself draws)."""
        super().reset(seed=seed)
        if seed is not None:
            self.courts.seed(seed)
        return self.courts.reset()[0]

    def _step_court(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, bool, bool, dict[str, Any]]:
        """Step with ``(2, 2)`` actions; returns per-agent (obs, rewards, terminated, truncated, info)."""
        if self.courts.flags[0, DONE]:
            raise ValueError("step() called before reset() or after the episode ended: call reset() first")
        if not np.isfinite(actions).all():
            raise ValueError(f"actions must be finite, got {actions.tolist()}")
        self._actions[0] = actions
        obs, rewards, terminated, truncated = self.courts.step(self._actions)
        te, tr = bool(terminated[0]), bool(truncated[0])
        info = episode_info(self.courts.final_returns[0], self.courts.final_steps[0]) if te or tr else {}
        return obs[0], rewards[0], te, tr, info

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        from sb3_tennis.render import CourtRenderer

        self._renderer = self._renderer or CourtRenderer()
        return self._renderer.draw(self.courts, 0)
