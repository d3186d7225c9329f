"""The Tennis score: max over the two agents of their episode returns, solved at a mean of 0.5."""

from __future__ import annotations

from collections import deque
from collections.abc import Iterable

import numpy as np

SOLVED_MEAN = 0.5
SOLVED_WINDOW = 100


def episode_score(returns: Iterable[float]) -> float:
    """The episode score: the maximum over the agents of their summed rewards."""
    return float(max(returns))


def reaches(mean: float, target: float = SOLVED_MEAN) -> bool:
    """Whether a mean score reaches ``target``: 0.1 + 0.1 + ... is not exactly 0.5 in floats."""
    return mean >= target - 1e-9


class ScoreTracker:
    """Running Tennis scores: the trailing mean over ``window`` episodes and when it first
    reached ``target``.

    ``solved_at`` is the episode number (1-based, counted from the first episode) on which the
    trailing mean over the last ``window`` episodes first reached ``target``; None before. The mean
    only counts once ``window`` episodes have been played, as in the course's rule.

    >>> t = ScoreTracker(window=2, target=0.5)
    >>> [t.add(s) for s in (0.0, 1.0, 0.2, 0.9)]
    [False, True, False, True]
    >>> t.solved_at
    2
    """

    def __init__(self, window: int = SOLVED_WINDOW, target: float = SOLVED_MEAN) -> None:
        if int(window) != window or window < 1:
            raise ValueError(f"window must be a positive integer, got {window!r}")
        self.window = int(window)
        self.target = float(target)
        self.scores: list[float] = []
        self._recent: deque[float] = deque(maxlen=self.window)
        self.best_mean = -np.inf
        self.solved_at: int | None = None

    @property
    def episodes(self) -> int:
        return len(self.scores)

    @property
    def mean(self) -> float:
        """Mean score of the last ``window`` episodes (of all of them, while fewer were played)."""
        return float(np.mean(self._recent)) if self._recent else float("nan")

    @property
    def full(self) -> bool:
        return len(self._recent) == self.window

    def add(self, score: float) -> bool:
        """Record one episode's score; returns True if the trailing mean is at the target now."""
        score = float(score)
        if not np.isfinite(score):
            raise ValueError(f"score must be finite, got {score!r}")
        self.scores.append(score)
        self._recent.append(score)
        if not self.full:
            return False
        mean = self.mean
        self.best_mean = max(self.best_mean, mean)
        at_target = reaches(mean, self.target)
        if at_target and self.solved_at is None:
            self.solved_at = self.episodes
        return at_target

    def add_returns(self, returns: Iterable[float]) -> bool:
        """Record one episode from the agents' returns (its score is their maximum)."""
        return self.add(episode_score(returns))

    @property
    def solved(self) -> bool:
        return self.solved_at is not None
