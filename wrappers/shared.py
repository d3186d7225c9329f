"""One model for both rackets: a VecEnv with one row per racket, in its own mirrored frame."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import gymnasium as gym
import numpy as np
from gymnasium import spaces
from stable_baselines3.common.vec_env.base_vec_env import VecEnv, VecEnvIndices, VecEnvStepReturn

from sb3_tennis.core import (
    MAX_CYCLES,
    N_COURTS,
    OBSERVE_BALL_VELOCITY,
    RENDER_FPS,
    TennisCourts,
    warn_no_render_mode,
)
from sb3_tennis.wrappers.common import agent_observations, check_obs_mode, episode_info, obs_size


class TennisSharedVecEnv(VecEnv):
    """Shared parameters over mirrored observations, as an SB3 ``VecEnv``.

    Every court contributes two rows: row ``2 i`` is racket B (``player_0``) of court ``i`` and row
    ``2 i + 1`` racket A (``player_1``). Each row sees and acts in its own racket's mirrored frame,
    so one SB3 model acts for both rackets and both rackets' transitions fill one replay buffer.
    Finished courts are re-served at once (SB3's auto-reset): the true last observation is in
    ``info["terminal_observation"]``, a time-out sets ``info["TimeLimit.truncated"]`` (so SB3
    bootstraps from it instead of storing a terminal state), and the first row of a court carries
    the episode's Tennis score in ``info["episode_score"]`` (see :func:`episode_info`).

    It steps the batched physics core directly; it does the same as SuperSuit's
    ``pettingzoo_env_to_vec_env_v1`` + ``concat_vec_envs_v1`` on the PettingZoo env, minus its loss
    of truncation, and faster (``benchmarks/views.py``).

    :param n_courts: courts stepped together (2 rows each).
    :param obs: ``"local"`` (24 floats) or ``"full"`` (48: own, then the other racket's in this
        racket's mirrored frame; the report's "centralised learning, decentralised acting").
    :param max_cycles: truncation step. :param observe_ball_velocity: see the env.

    ``seed(s)`` seeds court ``i`` with ``s + i``.
    """

    metadata = {"render_modes": ["rgb_array"]}

    def __init__(
        self,
        n_courts: int = N_COURTS,
        obs: str = "local",
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
        render_mode: str | None = None,
    ) -> None:
        self.obs_mode = check_obs_mode(obs)
        self.courts = TennisCourts(n_courts, max_cycles, observe_ball_velocity, autoreset=True)
        self.n_courts = self.courts.n_courts
        observation_space = spaces.Box(-np.inf, np.inf, (obs_size(obs),), np.float32)
        action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode={render_mode!r}; expected None or 'rgb_array'")
        self.render_mode = render_mode
        super().__init__(2 * self.n_courts, observation_space, action_space)
        self.metadata = {**self.metadata, "render_fps": RENDER_FPS}  # SB3's __init__ sets render_modes only
        self._actions: np.ndarray | None = None
        self._renderer = None

    def _rows(self, per_agent: np.ndarray) -> np.ndarray:
        return agent_observations(per_agent, self.obs_mode).reshape(self.num_envs, -1)

    def reset(self) -> np.ndarray:
        seed = self._seeds[0]
        obs = self.courts.reset(seed=seed)
        self._reset_seeds()
        self.reset_infos = [{} for _ in range(self.num_envs)]
        return self._rows(obs)

    def step_async(self, actions: np.ndarray) -> None:
        actions = np.asarray(actions, dtype=np.float64)  # the core clamps, then casts
        if actions.shape != (self.num_envs, 2):
            raise ValueError(f"actions have shape {actions.shape}, expected ({self.num_envs}, 2)")
        self._actions = actions.reshape(self.n_courts, 2, 2)

    def step_wait(self) -> VecEnvStepReturn:
        if self._actions is None:
            raise RuntimeError("step_wait() called without step_async()")
        actions, self._actions = self._actions, None  # used once, also when the courts refuse them
        obs, rewards, terminated, truncated = self.courts.step(actions)
        done = terminated | truncated
        infos: list[dict[str, Any]] = [{} for _ in range(self.num_envs)]
        if done.any():
            final = self._rows(self.courts.final_obs)
            for court in np.flatnonzero(done):
                for row in (2 * court, 2 * court + 1):
                    infos[row]["terminal_observation"] = final[row]
                    infos[row]["TimeLimit.truncated"] = bool(truncated[court] and not terminated[court])
                infos[2 * court].update(
                    episode_info(self.courts.final_returns[court], self.courts.final_steps[court])
                )
        return self._rows(obs), rewards.reshape(-1).astype(np.float32), np.repeat(done, 2), infos

    def close(self) -> None:
        pass

    def get_images(self) -> Sequence[np.ndarray | None]:
        from sb3_tennis.render import CourtRenderer

        self._renderer = self._renderer or CourtRenderer()
        frames = [self._renderer.draw(self.courts, i) for i in range(self.n_courts)]
        return [frames[row // 2] for row in range(self.num_envs)]  # one per row: its court's

    def render(self, mode: str | None = None) -> np.ndarray | None:
        """The first court, as an RGB frame; None without a render mode (as Gymnasium's envs)."""
        from sb3_tennis.render import CourtRenderer

        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        self._renderer = self._renderer or CourtRenderer()
        return self._renderer.draw(self.courts, 0)

    # The VecEnv plumbing: there are no sub-envs, the attributes and methods are this object's, so
    # a method runs once and its result stands for every row asked for.
    def get_attr(self, attr_name: str, indices: VecEnvIndices = None) -> list[Any]:
        return [getattr(self, attr_name) for _ in self._get_indices(indices)]

    def set_attr(self, attr_name: str, value: Any, indices: VecEnvIndices = None) -> None:
        setattr(self, attr_name, value)

    def env_method(self, method_name: str, *method_args, indices: VecEnvIndices = None, **method_kwargs):
        result = getattr(self, method_name)(*method_args, **method_kwargs)
        return [result for _ in self._get_indices(indices)]

    def env_is_wrapped(self, wrapper_class: type[gym.Wrapper], indices: VecEnvIndices = None) -> list[bool]:
        return [False for _ in self._get_indices(indices)]
