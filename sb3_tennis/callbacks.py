"""SB3 callbacks: the Tennis score in the logger, stopping when solved, a per-episode CSV."""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis.score import SOLVED_MEAN, SOLVED_WINDOW, ScoreTracker

CSV_FIELDS = ("episode", "steps", "score", "mean_100", "wall_clock")  # steps: env (court) steps


class TennisScoreCallback(BaseCallback):
    """Logs the true Tennis score, which SB3's per-row ``ep_rew_mean`` is not.

    It reads ``info["episode_score"]`` that every view of :mod:`sb3_tennis.wrappers` puts on the
    step an episode ends, and records to SB3's logger (so it shows in TensorBoard):
    ``tennis/score`` (the last episode's max-over-agents score), ``tennis/mean_score_100`` (its
    trailing mean over ``window`` episodes), ``tennis/episodes`` and, once solved,
    ``tennis/solved_at_episode``.

    :param stop_on_solved: stop training on the episode the trailing mean first reaches ``target``.
    :param csv_path: append one row per episode: episode, env steps so far, score, trailing mean,
        wall-clock seconds since training started.
    :param tracker: continue an existing :class:`ScoreTracker` (when resuming a run).
    :param time_offset: wall-clock seconds already spent (when resuming a run).
    :param env_steps: environment steps already taken (when resuming a run).

    ``env_steps`` counts court steps: a shared VecEnv row pair is one court, one step.
    """

    def __init__(
        self,
        stop_on_solved: bool = True,
        window: int = SOLVED_WINDOW,
        target: float = SOLVED_MEAN,
        csv_path: str | Path | None = None,
        tracker: ScoreTracker | None = None,
        time_offset: float = 0.0,
        env_steps: int = 0,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        self.tracker = tracker or ScoreTracker(window, target)
        self.stop_on_solved = stop_on_solved
        self.csv_path = Path(csv_path) if csv_path else None
        self.time_offset = time_offset
        self.env_steps = env_steps
        self._start = time.perf_counter()
        self._running = False  # inside a learn() call: wall-clock runs
        self._csv = None

    @property
    def solved_at(self) -> int | None:
        return self.tracker.solved_at

    def wall_clock(self) -> float:
        """Seconds spent inside ``learn()``, summed over its calls (and over resumes)."""
        return self.time_offset + (time.perf_counter() - self._start if self._running else 0.0)

    def _on_training_start(self) -> None:
        self._start = time.perf_counter()
        self._running = True
        if self.csv_path is not None:
            new = not self.csv_path.exists() or self.csv_path.stat().st_size == 0
            self._csv = self.csv_path.open("a", newline="")
            self._writer = csv.writer(self._csv)
            if new:
                self._writer.writerow(CSV_FIELDS)

    def _on_step(self) -> bool:
        self.env_steps += getattr(self.training_env, "n_courts", self.training_env.num_envs)
        for info in self.locals.get("infos", ()):
            if "episode_score" in info:
                self.add_episode(info["episode_score"])
        return not (self.stop_on_solved and self.tracker.solved)

    def add_episode(self, score: float) -> None:
        t = self.tracker
        was_solved = t.solved
        t.add(score)
        self.logger.record("tennis/score", score)
        self.logger.record("tennis/mean_score_100", t.mean)
        self.logger.record("tennis/episodes", t.episodes)
        if t.solved:
            self.logger.record("tennis/solved_at_episode", t.solved_at)
            if not was_solved and self.verbose:
                print(f"Solved at episode {t.solved_at} (mean {t.mean:.3f}, {self.num_timesteps} steps)")
        if self._csv is not None:
            self._writer.writerow(
                [t.episodes, self.env_steps, f"{score:.4f}", f"{t.mean:.4f}", f"{self.wall_clock():.2f}"]
            )

    def _on_rollout_end(self) -> None:
        if self._csv is not None:
            self._csv.flush()

    def flush(self) -> None:
        """Write the rows so far to disk (fsync): a checkpoint counts on them."""
        if self._csv is not None:
            self._csv.flush()
            os.fsync(self._csv.fileno())

    def _on_training_end(self) -> None:
        if self._running:  # several learn() calls (the independent view's phases) add up
            self.time_offset += time.perf_counter() - self._start
            self._running = False
        if self._csv is not None:
            self.flush()
            self._csv.close()
            self._csv = None


class ActionNoiseCallback(BaseCallback):
    """Install exploration noise that rl_zoo3's ``noise_type``/``noise_std`` cannot express, and
    optionally decay it: put it in a zoo config's ``callback:`` list.

    ``ornstein-uhlenbeck`` with ``dt=1`` is the course code's noise (theta 0.15, sigma 0.2 there):
    SB3's default ``dt=0.01`` drifts so slowly that the rackets barely explore. ``sigma`` decays
    linearly to ``final_sigma`` over ``decay_steps`` of the model's timesteps (no decay if None).
    """

    def __init__(
        self,
        noise_type: str = "ornstein-uhlenbeck",
        sigma: float = 0.2,
        theta: float = 0.15,
        dt: float = 1.0,
        final_sigma: float | None = None,
        decay_steps: int | None = None,
        verbose: int = 0,
    ) -> None:
        super().__init__(verbose)
        if noise_type not in ("ornstein-uhlenbeck", "normal"):
            raise ValueError(f"unknown noise_type {noise_type!r}; expected 'ornstein-uhlenbeck' or 'normal'")
        if (final_sigma is None) != (decay_steps is None):
            raise ValueError("final_sigma and decay_steps go together")
        self.noise_type, self.sigma, self.theta, self.dt = noise_type, sigma, theta, dt
        self.final_sigma, self.decay_steps = final_sigma, decay_steps

    def _on_training_start(self) -> None:
        from stable_baselines3.common.noise import VectorizedActionNoise

        from sb3_tennis.config import make_action_noise

        n_actions = self.model.action_space.shape[0]
        ou = {"theta": self.theta, "dt": self.dt} if self.noise_type == "ornstein-uhlenbeck" else {}
        noise = make_action_noise(self.noise_type, self.sigma, n_actions, **ou)
        n_envs = self.training_env.num_envs
        self.model.action_noise = VectorizedActionNoise(noise, n_envs) if n_envs > 1 else noise
        self._set_sigma(self.current_sigma())

    def current_sigma(self) -> float:
        if self.decay_steps is None:
            return self.sigma
        frac = min(1.0, self.num_timesteps / self.decay_steps)
        return self.sigma + frac * (self.final_sigma - self.sigma)

    def _set_sigma(self, sigma: float) -> None:
        noise = self.model.action_noise
        for n in getattr(noise, "noises", [noise]):
            n._sigma = sigma * np.ones_like(n._sigma)

    def _on_step(self) -> bool:
        if self.decay_steps is not None:
            self._set_sigma(self.current_sigma())
        return True
