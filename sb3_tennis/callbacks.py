"""SB3 callbacks: the Tennis score in the logger, stopping when solved, a per-episode CSV."""

from __future__ import annotations

import csv
import os
import time
from collections import deque
from pathlib import Path
from typing import Any

import numpy as np
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import ActionNoise, VectorizedActionNoise
from stable_baselines3.common.type_aliases import TrainFrequencyUnit

from sb3_tennis.config import is_int, is_number
from sb3_tennis.score import SOLVED_MEAN, SOLVED_WINDOW, ScoreTracker

CSV_FIELDS = ("episode", "steps", "score", "mean_100", "wall_clock")  # steps: env (court) steps
# The callbacks that set the model's gradient_steps themselves (a tuning trial samples gradient_steps)
UPDATE_CALLBACKS = (
    "sb3_tennis.callbacks.UpdatesPerEpisodeCallback",
    "sb3_tennis.callbacks.GradientStepsCallback",
)


def callback_name(spec: str | dict) -> str:
    """The class name of a zoo entry's ``callback:`` item (a name, or a one-key mapping to kwargs)."""
    return spec if isinstance(spec, str) else next(iter(spec))


def callback_items(spec: Any) -> list[Any]:
    """A zoo entry's ``callback:`` (None, one item or a list of them) as a new list of items."""
    return [] if spec is None else list(spec) if isinstance(spec, list) else [spec]


# (what an argument must be, the check) for check_arguments
NUMBER = ("a finite number", is_number)
NONNEGATIVE = ("a number >= 0", lambda v: is_number(v) and v >= 0)
POSITIVE = ("a number > 0", lambda v: is_number(v) and v > 0)
COUNT = ("a whole number >= 1", lambda v: is_number(v) and float(v).is_integer() and v >= 1)


def check_arguments(owner: str, **args: tuple[Any, tuple[str, Any]]) -> None:
    """Refuse a callback's argument as it is built, before any training: ``name=(value, rule)``."""
    for name, (value, (expected, ok)) in args.items():
        if not ok(value):
            raise ValueError(f"{owner}: {name}={value!r}; expected {expected}")


def courts_of(env: Any) -> int:
    """Courts a VecEnv steps at once: the shared view's ``n_courts`` (two rows each), else one per env."""
    return int(getattr(env, "n_courts", env.num_envs))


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
        check_arguments(type(self).__name__, window=(window, COUNT), target=(target, NUMBER))
        self.tracker = tracker or ScoreTracker(window, target)
        self.stop_on_solved = stop_on_solved
        self.csv_path = Path(csv_path) if csv_path else None
        self.time_offset = time_offset
        self.env_steps = env_steps
        self._start = time.perf_counter()
        self._running = False  # between training start and end: wall-clock runs
        self._csv = None

    @property
    def solved_at(self) -> int | None:
        return self.tracker.solved_at

    def wall_clock(self) -> float:
        """Seconds spent training, summed over resumes."""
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
        self.env_steps += courts_of(self.training_env)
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
        self.close()

    def close(self) -> None:
        """Stop the clock and close scores.csv (on disk). SB3 calls it at the end of ``learn()``; call
        it yourself where ``learn()`` raised, which skips that."""
        if self._running:
            self.time_offset += time.perf_counter() - self._start
            self._running = False
        if self._csv is not None:
            self.flush()
            self._csv.close()
            self._csv = None


class CourseOUActionNoise(ActionNoise):
    """The Udacity course code's Ornstein-Uhlenbeck process (``ddpg-bipedal/ddpg_agent.py``,
    ``OUNoise``), exactly: ``x += theta * (0 - x) + sigma * U[0, 1)`` per component, from 0 at
    every reset (the course resets it at the start of each episode).

    Its increments are uniform on [0, 1), not Gaussian, so the process drifts to
    ``+sigma / (2 theta)`` per component and stays positive (+0.375 for sigma 0.15, theta 0.2;
    +0.33 for sigma 0.1, theta 0.15): it pushes both rackets towards the net and upwards. It draws
    from NumPy's global generator, as SB3's own noises do, so the model's seed fixes it.
    """

    def __init__(self, n_actions: int, sigma: float = 0.2, theta: float = 0.15) -> None:
        super().__init__()
        self._sigma = sigma * np.ones(n_actions)
        self._theta = theta
        self.reset()

    def reset(self) -> None:
        self.state = np.zeros_like(self._sigma)

    def __call__(self) -> np.ndarray:
        self.state = self.state - self._theta * self.state + self._sigma * np.random.random(len(self.state))  # noqa: NPY002
        return self.state.copy()

    def __repr__(self) -> str:
        return f"CourseOUActionNoise(sigma={self._sigma}, theta={self._theta})"


class ActionNoiseCallback(BaseCallback):
    """Install exploration noise that rl_zoo3's ``noise_type``/``noise_std`` cannot express, and
    optionally decay it: put it in a zoo config's ``callback:`` list.

    - ``course-ou``: the course code's process, :class:`CourseOUActionNoise` (uniform increments,
      a positive drift; ``dt`` does not apply).
    - ``ornstein-uhlenbeck``: SB3's Gaussian Ornstein-Uhlenbeck process at ``dt`` (1 by default:
      SB3's default ``dt=0.01`` drifts so slowly that the rackets barely explore).
    - ``normal``: Gaussian noise, independent at each step.

    Each row of a vectorised env has its own process, reset when its episode ends. The processes
    go on over the model's later ``learn()`` calls with this callback (the phases of the independent
    view, whose learners train in phases of ``learn()`` calls), as SB3 keeps a model's own
    ``action_noise``; a resumed run's start afresh, at 0. ``sigma`` decays linearly to
    ``final_sigma`` over ``decay_steps`` of the model's timesteps (no decay if None).
    """

    NOISE_TYPES = ("course-ou", "ornstein-uhlenbeck", "normal")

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
        if noise_type not in self.NOISE_TYPES:
            raise ValueError(f"unknown noise_type {noise_type!r}; expected one of {list(self.NOISE_TYPES)}")
        if (final_sigma is None) != (decay_steps is None):
            raise ValueError("final_sigma and decay_steps go together")
        name = type(self).__name__
        check_arguments(name, sigma=(sigma, NONNEGATIVE), theta=(theta, NONNEGATIVE), dt=(dt, POSITIVE))
        pull, step = ("theta", theta) if noise_type == "course-ou" else ("theta * dt", theta * dt)
        if noise_type != "normal" and not 0 < step < 2:  # course-ou has no dt
            why = (
                f"multiplies the noise by 1 - {pull}, so it would diverge"
                if step
                else "adds to the noise and never pulls it back, so its spread would grow without bound"
            )
            raise ValueError(f"{name}: {pull} = {step:g}: expected > 0 and < 2 (each step {why})")
        if decay_steps is not None:
            check_arguments(name, final_sigma=(final_sigma, NONNEGATIVE), decay_steps=(decay_steps, COUNT))
        self.noise_type, self.sigma, self.theta, self.dt = noise_type, sigma, theta, dt
        self.final_sigma, self.decay_steps = final_sigma, None if decay_steps is None else int(decay_steps)
        self._installed: ActionNoise | None = None  # the processes it gave its model

    def make_noise(self, n_actions: int) -> ActionNoise:
        from sb3_tennis.config import make_action_noise

        if self.noise_type == "course-ou":
            return CourseOUActionNoise(n_actions, self.sigma, self.theta)
        ou = {"theta": self.theta, "dt": self.dt} if self.noise_type == "ornstein-uhlenbeck" else {}
        return make_action_noise(self.noise_type, self.sigma, n_actions, **ou)

    def _on_training_start(self) -> None:
        if self._installed is None or self.model.action_noise is not self._installed:
            noise, n_envs = self.make_noise(self.model.action_space.shape[0]), self.training_env.num_envs
            self._installed = VectorizedActionNoise(noise, n_envs) if n_envs > 1 else noise
            self.model.action_noise = self._installed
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


class GradientStepsCallback(BaseCallback):
    """A schedule for the model's ``gradient_steps`` (SB3's: the updates after each rollout of
    ``train_freq`` env steps, so per env step at ``train_freq: 1``): many updates while episodes
    are short and data scarce, fewer once the rackets rally. Put it in a zoo config's ``callback:``
    list, e.g. ``{schedule: {0: 16, 20000: 2}}``: 16 gradient steps per env step from the start, 2
    from the model's 20,000th timestep on.

    :param schedule: model timestep -> ``gradient_steps`` from that timestep on; needs 0.
    """

    def __init__(self, schedule: dict[int, int], verbose: int = 0) -> None:
        super().__init__(verbose)
        items = list(schedule.items()) if isinstance(schedule, dict) else []
        whole = all((is_int(t) or isinstance(t, str) and t.isdigit()) and is_int(g) for t, g in items)
        points = sorted((int(t), int(g)) for t, g in items) if whole else []  # str keys: from JSON
        if not points or points[0][0] != 0 or any(t < 0 or g < 1 for t, g in points):
            raise ValueError(
                f"schedule={schedule!r}: expected {{timestep: gradient_steps}} from timestep 0 on, "
                "with timesteps >= 0 and gradient_steps >= 1"
            )
        self.schedule = points

    def gradient_steps_at(self, timestep: int) -> int:
        return [g for t, g in self.schedule if t <= timestep][-1]

    def _on_training_start(self) -> None:
        self.model.gradient_steps = self.gradient_steps_at(self.num_timesteps)

    def _on_step(self) -> bool:
        self.model.gradient_steps = self.gradient_steps_at(self.num_timesteps)
        return True


class UpdatesPerEpisodeCallback(BaseCallback):
    """A budget of gradient steps per episode rather than per env step. Over the last ``window``
    episodes of mean length ``L`` (court steps), a VecEnv of ``C`` courts ends ``C / L`` episodes
    an env step, so the model's ``gradient_steps`` (after each rollout of ``train_freq`` env steps)
    follows ``updates * C * train_freq / L``, between 1 and ``max_per_step * train_freq``. Short
    early episodes get many updates per step, long rallies few, which SB3's own ``train_freq: [1,
    episode]`` cannot do on a VecEnv of several rows. The lengths are kept with the model
    (``model.episode_lengths``, saved by ``save``), so a resumed run goes on with its budget.

    :param updates: gradient steps per episode.
    :param max_per_step: the most gradient steps per env step (also used before any episode ends).
    :param window: episodes in the mean length.
    """

    def __init__(self, updates: int, max_per_step: int = 32, window: int = 10, verbose: int = 0) -> None:
        super().__init__(verbose)
        check_arguments(
            type(self).__name__,
            updates=(updates, COUNT),
            max_per_step=(max_per_step, COUNT),
            window=(window, COUNT),
        )
        self.updates, self.max_per_step = int(updates), int(max_per_step)
        self.lengths: deque[int] = deque(maxlen=int(window))
        self.courts, self.train_freq = 1, 1  # the model's, from the training start on

    def gradient_steps(self) -> int:
        most = self.max_per_step * self.train_freq
        if not self.lengths:
            return most
        per_rollout = self.updates * self.courts * self.train_freq * len(self.lengths) / sum(self.lengths)
        return int(min(most, max(1, round(per_rollout))))

    def _on_training_start(self) -> None:
        freq = self.model.train_freq
        if freq.unit != TrainFrequencyUnit.STEP:
            raise ValueError(
                f"{type(self).__name__} needs train_freq in steps; "
                f"the model has {freq.frequency} {freq.unit.value}"
            )
        self.courts, self.train_freq = courts_of(self.training_env), freq.frequency
        if not self.lengths:  # those of a resumed model (or of an earlier learn)
            self.lengths.extend(getattr(self.model, "episode_lengths", ()))
        self.model.episode_lengths = self.lengths
        self.model.gradient_steps = self.gradient_steps()

    def _on_step(self) -> bool:
        for info in self.locals.get("infos", ()):
            if "episode_length" in info:
                self.lengths.append(info["episode_length"])
        self.model.gradient_steps = self.gradient_steps()
        return True
