"""Play a trained run (or model) for 100 episodes, print the mean score, optionally record a GIF.

    python -m sb3_tennis.evaluate runs/selfplay-ddpg-local-seed0
    python -m sb3_tennis.evaluate runs/selfplay-ddpg-local-seed0/model.zip --video match.gif
    python -m sb3_tennis.evaluate pretrained:maddpg            # a policy shipped in the package

The policies act deterministically. The episodes are played on a batch of courts at once (court i
seeded with ``seed + i``), so 100 full-length episodes take seconds, on the court the policy was
trained on (its run's ``max_cycles`` and ``observe_ball_velocity``). Printed as JSON: the mean,
lowest and highest score, whether the 100-episode mean solves, the court, and ``actions_at_bound``,
the share of the policy's moves and jumps at -1 or +1 (``ActionsAtBounds``).
"""

from __future__ import annotations

import argparse
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from sb3_tennis import pretrained
from sb3_tennis.core import CourtSettings
from sb3_tennis.run import Run
from sb3_tennis.score import SOLVED_WINDOW, episode_score, reaches
from sb3_tennis.tennis import AGENTS
from sb3_tennis.video import check_video_path
from sb3_tennis.wrappers.common import agent_observations

# Observations (N, 2, 24) of N courts -> actions (N, 2, 2).
CourtPolicy = Callable[[np.ndarray], np.ndarray]
EPISODES, SEED = 100, 12345  # the command's defaults: the solve rule's 100 episodes, a seed no run trains on
AT_BOUND = 0.99  # an action of at least this size counts as at its bound


def racket_policy(policies: list, obs_mode: str) -> CourtPolicy:
    """One policy per racket (the same one twice for a shared model), each in its own frame."""

    def act(obs: np.ndarray) -> np.ndarray:
        per_agent = agent_observations(obs, obs_mode)
        if policies[0] is policies[1]:  # one batched call for both rackets
            flat = policies[0](per_agent.reshape(-1, per_agent.shape[-1]))
            return np.asarray(flat, np.float32).reshape(obs.shape[0], 2, 2)
        return np.stack([np.asarray(p(per_agent[:, k]), np.float32) for k, p in enumerate(policies)], axis=1)

    return act


def joint_policy(policy) -> CourtPolicy:
    """A joint-view policy: both rackets' 24 floats in, both rackets' actions out."""
    return lambda obs: np.asarray(policy(obs.reshape(obs.shape[0], -1)), np.float32).reshape(-1, 2, 2)


def run_court(run: Run) -> CourtSettings:
    """The court a run was trained on: run.yml's ``court``, or its entry's env_kwargs."""
    doc = run.read()
    if isinstance(doc.get("court"), dict):
        return CourtSettings(**doc["court"])
    return CourtSettings.of((doc.get("hyperparams") or {}).get("env_kwargs"))


def model_court(path: Path) -> CourtSettings:
    """The court a model file was trained on: its record if it is a shipped policy, the run.yml of
    the run folder it lies in (``RUN/model.zip``, ``RUN/checkpoint/<generation>/model.zip``), else
    the default."""
    try:
        meta = pretrained.read_info(path)
    except ValueError:
        parent = path.resolve().parent
        for folder in (parent, parent.parent.parent) if parent.parent.name == "checkpoint" else (parent,):
            if Run(folder).run_yml.is_file():
                return run_court(Run(folder))
        return CourtSettings()
    if isinstance(meta.get("court"), dict):
        return CourtSettings(**meta["court"])
    return CourtSettings.of((meta.get("hyperparams") or {}).get("env_kwargs"))


def load_court_policy(path: str | Path) -> CourtPolicy:
    """A run folder (its run.yml says the view), a single model .zip (the view is read from its
    spaces: a 4-d action is the joint view, a 2-d one a model shared by both rackets) or
    ``pretrained:NAME`` (:mod:`sb3_tennis.pretrained`). The policy's ``court`` attribute is the
    :class:`~sb3_tennis.core.CourtSettings` it was trained on, which :func:`evaluate` plays on."""
    path = Path(pretrained.resolve(path))
    if path.is_dir():
        run = Run(path)
        policy = _run_policy(run)
        policy.court = run_court(run)  # type: ignore[attr-defined]
        return policy
    policy = _model_policy(path)
    policy.court = model_court(path)  # type: ignore[attr-defined]
    return policy


def _run_policy(run: Run) -> CourtPolicy:
    from sb3_tennis.wrappers import FrozenPolicy

    names = run.models()
    for name in names:
        if not name.is_file():
            raise ValueError(f"run {str(run.dir)!r} has no {name.name}: has it finished training?")
    policies = [FrozenPolicy.load(n) for n in names]
    if run.view().n_actions == 4:
        return joint_policy(policies[0])
    return racket_policy(policies if len(policies) == 2 else policies * 2, run.setup()["obs"])


def _model_policy(path: Path) -> CourtPolicy:
    from sb3_tennis.wrappers import FrozenPolicy

    policy = FrozenPolicy.load(path)
    act_dim, obs_dim = policy.action_space.shape[0], policy.observation_space.shape[0]
    if act_dim == 4 and obs_dim == 48:
        return joint_policy(policy)
    if act_dim == 2 and obs_dim in (24, 48):
        return racket_policy([policy, policy], "local" if obs_dim == 24 else "full")
    raise ValueError(f"{str(path)!r}: a model with obs {obs_dim} / action {act_dim} is no Tennis policy")


def court_of(policy: Callable[..., Any]) -> CourtSettings | None:
    """The court a policy of :func:`load_court_policy` was trained on (None: not known)."""
    return getattr(policy, "court", None)


def check_courts(episodes: int, seed: int, flags: str = "") -> None:
    """``episodes`` courts seeded ``seed``, ``seed + 1``, ...: refused unless NumPy takes every seed
    (``flags="--"``: the messages name the command's flags)."""
    if isinstance(episodes, bool) or int(episodes) != episodes or episodes < 1:
        raise ValueError(f"{flags}episodes {episodes!r}: expected an integer >= 1 (one court per episode)")
    high = 2**32 - int(episodes)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or not 0 <= seed <= high:
        raise ValueError(f"{flags}seed {seed!r}: expected an integer from 0 to {high} (court i: seed + i)")


def evaluate(
    policy: CourtPolicy, episodes: int = EPISODES, seed: int = SEED, court: CourtSettings | None = None
) -> list[float]:
    """Scores of ``episodes`` episodes, one per court, played side by side on ``court`` (default: the
    one the policy was trained on, see :func:`load_court_policy`, else the default court)."""
    check_courts(episodes, seed)
    court = court or court_of(policy) or CourtSettings()
    courts = court.courts(episodes, autoreset=True)
    obs = courts.reset(seed=seed)
    scores: list[float | None] = [None] * episodes
    while any(s is None for s in scores):
        obs, _, terminated, truncated = courts.step(policy(obs))
        for i in np.flatnonzero(terminated | truncated):
            if scores[i] is None:
                scores[i] = episode_score(courts.final_returns[i])
    return [float(s) for s in scores]


class ActionsAtBounds:
    """A court policy that counts its actions at a bound of [-1, 1] (``|a| >= AT_BOUND``), the move
    and the jump apart. An actor whose tanh output saturated plays only these, and its gradient
    through them is about 0: a run that stopped learning this way shows 1.0 for both."""

    def __init__(self, policy: CourtPolicy) -> None:
        self.policy, self.court = policy, court_of(policy)
        self.at_bound, self.played = np.zeros(2), 0

    def __call__(self, obs: np.ndarray) -> np.ndarray:
        actions = self.policy(obs)
        self.at_bound += (np.abs(actions) >= AT_BOUND).sum(axis=(0, 1))
        self.played += actions.shape[0] * actions.shape[1]
        return actions

    def shares(self) -> dict[str, float]:
        """The share of the actions played so far at a bound: ``{"move": ..., "jump": ...}``."""
        return {k: round(float(n) / max(self.played, 1), 4) for k, n in zip(("move", "jump"), self.at_bound)}


def dict_policy(policy: CourtPolicy) -> Callable[[dict], dict]:
    """The same policy for the PettingZoo env's observation dicts (for videos)."""

    def act(obs: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
        actions = policy(np.stack([obs[a] for a in AGENTS])[None])[0]
        return {a: actions[k] for k, a in enumerate(AGENTS)}

    act.court = court_of(policy)  # type: ignore[attr-defined]
    return act


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("path", help="a run folder, a model .zip or pretrained:NAME")
    parser.add_argument("--episodes", type=int, default=EPISODES)
    parser.add_argument("--seed", type=int, default=SEED, help=f"first court's seed (default {SEED})")
    parser.add_argument("--video", default=None, help="also write a GIF of a match (one episode)")
    parser.add_argument("--video-steps", type=int, default=None, help="cut the video after this many steps")
    parser.add_argument("--overwrite", action="store_true", help="replace the GIF at --video if there is one")
    args = parser.parse_args(argv)
    try:
        if args.video:
            check_video_path(args.video, "--video", args.overwrite)
        elif args.video_steps is not None or args.overwrite:
            raise ValueError(
                f"{'--video-steps' if args.video_steps is not None else '--overwrite'} needs --video"
            )
        if args.video_steps is not None and args.video_steps < 1:
            raise ValueError(f"--video-steps {args.video_steps}: expected an integer >= 1")
        check_courts(args.episodes, args.seed, flags="--")
        policy = ActionsAtBounds(load_court_policy(args.path))
        scores = evaluate(policy, args.episodes, args.seed)
    except ValueError as e:
        sys.exit(f"error: {e}")
    result = {
        "episodes": len(scores),
        "mean_score": round(float(np.mean(scores)), 4),
        "min": round(min(scores), 4),
        "max": round(max(scores), 4),
        "solved": len(scores) >= SOLVED_WINDOW and reaches(float(np.mean(scores))),  # over 100 episodes
        "court": (court_of(policy) or CourtSettings()).kwargs(),
        "actions_at_bound": policy.shares(),  # of every action played until each court ended an episode
    }
    if args.video:
        from sb3_tennis.video import record_match

        try:
            result["video_score"] = record_match(
                args.video, dict_policy(policy), seed=args.seed, max_steps=args.video_steps
            )[0]
        except OSError as e:
            print(json.dumps(result))  # the evaluation stands
            sys.exit(f"error: --video {args.video}: {e}")
        result["video"] = args.video
    print(json.dumps(result))


if __name__ == "__main__":
    main()
