"""The learning-curve plot of a run, like the seed report's Figure 2."""

from __future__ import annotations

import csv
import itertools
from pathlib import Path

from sb3_tennis.score import SOLVED_MEAN, ScoreTracker


def read_scores(csv_path: str | Path, episodes: int | None = None) -> dict[str, list[float]]:
    """The columns of a run's ``scores.csv`` as lists of floats; with ``episodes``, of its first
    ``episodes`` rows only (a checkpoint's: a row cut short by a kill after it is not read)."""
    with open(csv_path, newline="") as f:
        rows = list(itertools.islice(csv.DictReader(f), episodes))
    return {key: [float(r[key]) for r in rows] for key in (rows[0].keys() if rows else ())}


def plot_scores(csv_path: str | Path, png_path: str | Path, title: str = "") -> None:
    """Score per episode, its trailing 100-episode mean and the 0.5 line."""
    from matplotlib.figure import Figure  # no pyplot: the user's backend and figures stay as they are

    cols = read_scores(csv_path)
    fig = Figure(figsize=(8, 4.5))
    ax = fig.subplots()
    if cols:
        ax.plot(cols["episode"], cols["score"], color="tab:blue", alpha=0.35, lw=0.8, label="score")
        ax.plot(cols["episode"], cols["mean_100"], color="tab:red", lw=2, label="mean of last 100 episodes")
        tracker = ScoreTracker()
        for score in cols["score"]:
            tracker.add(score)
        solved = tracker.solved_at
        if solved is not None:
            ax.axvline(solved, color="tab:green", ls=":", label=f"solved at episode {solved}")
    ax.axhline(SOLVED_MEAN, color="black", ls="--", lw=1, label="0.5 (solved)")
    ax.set_xlabel("episode")
    ax.set_ylabel("score (max over the two agents)")
    ax.set_title(title or "Tennis")
    ax.legend(loc="upper left")
    ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(png_path, dpi=100)
