"""sb3-tennis: the Unity ML-Agents 0.4 Tennis task in pure Python, for Stable-Baselines3."""

from sb3_tennis import tennis_v0
from sb3_tennis.core import TennisCourts
from sb3_tennis.score import ScoreTracker, episode_score

__version__ = "0.1.0"
__all__ = ["ScoreTracker", "TennisCourts", "episode_score", "tennis_v0"]
