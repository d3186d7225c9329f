"""Cross-play: every trained policy as racket A against every one as racket B.

    python -m sb3_tennis.crossplay runs/selfplay-ddpg-local-seed0 runs/joint-maddpg-local-seed1 --out xplay
    python -m sb3_tennis.crossplay benchmarks/results/*/seed0 pretrained:maddpg --out xplay

Each pair plays 100 episodes (``--episodes``) on batched courts, court i seeded with ``seed + i``
(``--seed``, default that of ``python -m sb3_tennis.evaluate``): every pair meets the same serves,
and the diagonal (a policy with itself) is exactly that policy's evaluation. Writes
``crossplay.csv`` (one row per pair) and ``crossplay.png`` (the heatmap of mean scores; rows: racket
A, columns: racket B) into ``--out`` and prints the matrix as a Markdown table.

Each policy plays one racket's part of itself (docs/crossplay.md): a shared or self-play model plays
either racket in its mirrored frame, an independent run the model trained on that racket, a MADDPG
run that racket's own actor, and a joint-view network the half of its action that drives that
racket, fed with both rackets' observations as in training.
"""

from __future__ import annotations

import argparse
import csv
import sys
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tennis import pretrained
from sb3_tennis.core import AGENT_A, AGENT_B, CourtSettings
from sb3_tennis.evaluate import (
    EPISODES,
    SEED,
    CourtPolicy,
    check_courts,
    court_of,
    evaluate,
    load_court_policy,
)
from sb3_tennis.run import check_output

Player = CourtPolicy | str | Path  # a court policy, or what load_court_policy takes
AXES = ("racket A (player_1, left)", "racket B (player_0, right)")  # rows, columns
CSV_COLUMNS = (
    "racket_a", "racket_b", "episodes", "seed", "mean_score", "std_score", "min_score", "max_score",
)  # fmt: skip


def paired(a: CourtPolicy, b: CourtPolicy) -> CourtPolicy:
    """``a`` plays racket A (``player_1``), ``b`` racket B (``player_0``): each court policy
    computes both rackets' actions, and only its own racket's are played."""
    if a is b:
        return a

    def act(obs: np.ndarray) -> np.ndarray:
        actions = np.empty((obs.shape[0], 2, 2), np.float32)
        actions[:, AGENT_A] = a(obs)[:, AGENT_A]
        actions[:, AGENT_B] = b(obs)[:, AGENT_B]
        return actions

    return act


@dataclass(frozen=True)
class CrossPlay:
    """The scores of every pairing: ``scores[i, j]`` holds the ``episodes`` scores of policy
    ``names[i]`` as racket A with policy ``names[j]`` as racket B, courts seeded from ``seed``."""

    names: tuple[str, ...]
    scores: np.ndarray  # (n, n, episodes)
    seed: int

    @property
    def mean(self) -> np.ndarray:
        """``(n, n)`` mean scores; the diagonal is each policy's self-play evaluation."""
        return self.scores.mean(axis=-1)

    def write_csv(self, path: str | Path) -> None:
        """One row per pair (:data:`CSV_COLUMNS`)."""
        with open(path, "w", newline="") as f:
            out = csv.writer(f)
            out.writerow(CSV_COLUMNS)
            for i, a in enumerate(self.names):
                for j, b in enumerate(self.names):
                    s = self.scores[i, j]
                    stats = (round(float(v), 4) for v in (s.mean(), s.std(), s.min(), s.max()))
                    out.writerow([a, b, s.size, self.seed, *stats])

    def plot(self, path: str | Path) -> None:
        """The heatmap of mean scores, each cell labelled, the diagonal (self-play) outlined."""
        from matplotlib.figure import Figure
        from matplotlib.patches import Rectangle

        n, mean = len(self.names), self.mean
        fig = Figure(figsize=(2.5 + 1.1 * n, 2.0 + 0.9 * n), layout="constrained")
        ax = fig.subplots()
        image = ax.imshow(mean, cmap="viridis", vmin=0.0, vmax=max(float(mean.max()), 0.5))
        for i in range(n):
            ax.add_patch(Rectangle((i - 0.5, i - 0.5), 1, 1, fill=False, edgecolor="tab:red", lw=2))
            for j in range(n):
                dark = image.norm(mean[i, j]) < 0.6  # viridis is dark at the low end
                ax.text(
                    j, i, f"{mean[i, j]:.2f}", ha="center", va="center", color="white" if dark else "black"
                )
        ax.set_xticks(range(n), self.names, rotation=30, ha="right")
        ax.set_yticks(range(n), self.names)
        ax.set_ylabel(AXES[0])
        ax.set_xlabel(AXES[1])
        episodes = self.scores.shape[-1]
        ax.set_title(
            f"cross-play: mean score of {episodes} episodes per pair (seed {self.seed})\n"
            "outlined: each policy with itself"
        )
        fig.colorbar(image, ax=ax, label="mean score (solved: 0.5)")
        fig.savefig(path, dpi=100)

    def markdown(self) -> str:
        """The mean scores as a Markdown table, racket A in rows, racket B in columns."""
        lines = [
            f"| {AXES[0]} \\ {AXES[1]} | " + " | ".join(self.names) + " |",
            "|---|" + "---:|" * len(self.names),
        ]
        lines += [
            f"| {a} | " + " | ".join(f"{m:.2f}" for m in row) + " |" for a, row in zip(self.names, self.mean)
        ]
        return "\n".join(lines)


def player_key(player: Any) -> Any:
    """What makes two players one: a run folder and its model.zip are one, however spelled."""
    if callable(player) or str(player).startswith(pretrained.PREFIX):
        return player if callable(player) else str(player)
    path = Path(player).resolve()
    return path / "model.zip" if path.is_dir() else path


def crossplay(
    players: Mapping[str, Player] | Sequence[Player],
    episodes: int = EPISODES,
    seed: int = SEED,
    court: CourtSettings | None = None,
) -> CrossPlay:
    """Play every policy of ``players`` as racket A with every one as racket B.

    ``players``: run folders, model ``.zip`` files, ``"pretrained:NAME"`` or court policies
    (:data:`sb3_tennis.evaluate.CourtPolicy`), named by a mapping's keys or, in a sequence, by the
    paths without the folders they all share (``policy 1``, ... for court policies). Every player
    is loaded, and refused if it cannot be, before any episode is played.

    The pairs play on ``court``, by default the court the runs were trained on; runs trained on
    different courts (``max_cycles``, ``observe_ball_velocity``) are refused in one matrix, unless
    ``court`` says which one to play on.
    """
    check_courts(episodes, seed)
    if isinstance(players, Mapping):
        names, items = [str(k) for k in players], list(players.values())
    else:
        items = list(players)
        names = short_names(items)
    if not items:
        raise ValueError("no players: give at least one policy or run")
    for p in items:
        if not (callable(p) or isinstance(p, (str, Path))):
            raise ValueError(
                f"player {p!r} is neither a court policy nor a run, a model .zip or pretrained:NAME"
            )
    keys = [player_key(p) for p in items]  # one run, however it is spelled
    repeated = sorted({n for n, k in zip(names, keys) if names.count(n) > 1 or keys.count(k) > 1})
    if repeated:
        raise ValueError(f"players given more than once: {repeated}")
    policies = [p if callable(p) else load_court_policy(p) for p in items]
    if court is None:
        courts = {n: c for n, p in zip(names, policies) if (c := court_of(p)) is not None}
        if len(set(courts.values())) > 1:
            listed = "; ".join(f"{n}: {c.kwargs()}" for n, c in courts.items())
            raise ValueError(
                f"the players were trained on different courts ({listed}): cross-play plays every pair "
                "on one court; compare runs of one court setting (in Python, crossplay(..., court=...) "
                "names the court to play on)"
            )
        court = next(iter(courts.values()), CourtSettings())
    scores = [[evaluate(paired(a, b), int(episodes), seed, court) for b in policies] for a in policies]
    return CrossPlay(tuple(names), np.array(scores), seed)


def short_names(players: Sequence[Player]) -> list[str]:
    """Paths without the leading folders they all share (``results/{maddpg,joint-ddpg}/seed0`` ->
    ``maddpg/seed0``, ``joint-ddpg/seed0``); ``pretrained:NAME`` as it is; ``policy k`` for the
    k-th player if it is a court policy."""
    paths = {
        k: Path(p).parts
        for k, p in enumerate(players)
        if isinstance(p, (str, Path)) and not str(p).startswith(pretrained.PREFIX)
    }
    shared = 0
    if len(paths) > 1:
        first = next(iter(paths.values()))
        while all(len(q) > shared + 1 and q[shared] == first[shared] for q in paths.values()):
            shared += 1
    return [
        str(Path(*paths[k][shared:])) if k in paths else f"policy {k + 1}" if callable(p) else str(p)
        for k, p in enumerate(players)
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument(
        "runs", nargs="+", metavar="RUN", help="a run folder, a model .zip or pretrained:NAME"
    )
    parser.add_argument(
        "--out", required=True, metavar="DIR", help="folder for crossplay.csv and crossplay.png"
    )
    parser.add_argument("--episodes", type=int, default=EPISODES, help=f"per pair (default {EPISODES})")
    parser.add_argument("--seed", type=int, default=SEED, help=f"first court's seed (default {SEED})")
    parser.add_argument("--overwrite", action="store_true", help="replace the table and plot --out holds")
    args = parser.parse_args(argv)
    out = Path(args.out)
    try:
        check_output(out, "--out", args.overwrite, files=("crossplay.csv", "crossplay.png"))
        check_courts(args.episodes, args.seed, flags="--")
        result = crossplay(args.runs, args.episodes, args.seed)
    except ValueError as e:
        sys.exit(f"error: {e}")
    print(result.markdown())
    try:
        out.mkdir(parents=True, exist_ok=True)
        result.write_csv(out / "crossplay.csv")
        result.plot(out / "crossplay.png")
    except OSError as e:
        sys.exit(f"error: --out {out}: {e}")
    print(f"wrote {out / 'crossplay.csv'} and {out / 'crossplay.png'}")


if __name__ == "__main__":
    main()
