"""Record a match as a GIF, for any policy.

python -m sb3_tennis.video --out match.gif                      # two random rackets
python -m sb3_tennis.video --out match.gif --policy mymod:act   # act(obs_dict) -> action_dict
python -m sb3_tennis.video --out match.gif --policy pretrained:selfplay-ddpg   # a shipped policy
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Callable
from pathlib import Path

import numpy as np
from PIL import Image

from sb3_tennis import pretrained
from sb3_tennis.core import CourtSettings
from sb3_tennis.run import check_output
from sb3_tennis.score import episode_score
from sb3_tennis.tennis import AGENTS, TennisParallelEnv

Policy = Callable[[dict[str, np.ndarray]], dict[str, np.ndarray]]


def random_policy(seed: int | None = None) -> Policy:
    """A policy that moves both rackets uniformly at random in [-1, 1]."""
    if seed is not None and seed < 0:
        raise ValueError(f"seed {seed}: expected an integer >= 0")
    rng = np.random.default_rng(seed)
    return lambda obs: {a: rng.uniform(-1, 1, 2).astype(np.float32) for a in obs}


def load_policy(spec: str, seed: int | None = None) -> Policy:
    """``"random"``, ``"pretrained:NAME"`` (:mod:`sb3_tennis.pretrained`) or
    ``"package.module:callable"`` (called with the observation dict)."""
    if spec == "random":
        return random_policy(seed)
    if spec.startswith(pretrained.PREFIX):
        from sb3_tennis.evaluate import dict_policy, load_court_policy

        return dict_policy(load_court_policy(spec))
    module, sep, attr = spec.partition(":")
    if not sep or not module or not attr:
        raise ValueError(
            f"policy {spec!r} is neither 'random', 'pretrained:NAME' nor of the form 'module:callable'"
        )
    try:
        policy = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError) as e:
        raise ValueError(f"policy {spec!r}: {e}") from e
    if not callable(policy):
        raise ValueError(f"policy {spec!r} is not callable")
    return policy


def check_video_path(path: str | Path, flag: str | None = None, overwrite: bool = True) -> Path:
    """A GIF path, refused before any play if it is not one; a command's (``flag``) also if it cannot
    be written, or if it exists and ``overwrite`` is False."""
    path = Path(path)
    if path.suffix.lower() != ".gif":
        raise ValueError(f"{flag or 'video path'} {str(path)!r} must end in .gif")
    return path if flag is None else check_output(path, flag, overwrite)


def check_match(flags: str = "", **values: int | None) -> None:
    """The counts of :func:`record_match` (``seed``, ``episodes``, ``fps``, ``max_steps``), named as
    the keyword or, with ``flags="--"``, as the command's flag."""
    low = {"seed": 0}
    for name, value in values.items():
        least = low.get(name, 1)
        if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < least):
            shown = f"--{name.replace('_', '-')}" if flags else name
            raise ValueError(f"{shown} {value!r}: expected an integer >= {least}")


def record_match(
    path: str | Path,
    policy: Policy | None = None,
    seed: int = 0,
    episodes: int = 1,
    fps: int = 20,
    env: TennisParallelEnv | None = None,
    max_steps: int | None = None,
) -> list[float]:
    """Play ``episodes`` episodes with ``policy`` (random if None), write them to the GIF at
    ``path`` and return their scores. ``max_steps`` cuts each episode short (for small GIFs); the
    score is then that of the part played. Without ``env``, the court is the one the policy was
    trained on (its ``court`` attribute, see :func:`sb3_tennis.evaluate.load_court_policy`)."""
    path = check_video_path(path)
    check_match(seed=seed, episodes=episodes, fps=fps, max_steps=max_steps)
    court = getattr(policy, "court", None) or CourtSettings()
    env = env or TennisParallelEnv(render_mode="rgb_array", **court.kwargs())
    if env.render_mode != "rgb_array":
        raise ValueError(f"the env must have render_mode='rgb_array', got {env.render_mode!r}")
    policy = policy or random_policy(seed)
    frames, scores = [], []
    for episode in range(episodes):
        obs, _ = env.reset(seed=seed if episode == 0 else None)
        frames.append(Image.fromarray(env.render()))
        returns = np.zeros(2)
        steps = 0
        while env.agents and (max_steps is None or steps < max_steps):
            steps += 1
            obs, rewards, _, _, _ = env.step(policy(obs))
            returns += [rewards[a] for a in AGENTS]
            frames.append(Image.fromarray(env.render()))
        scores.append(episode_score(returns))
    path.parent.mkdir(parents=True, exist_ok=True)
    frames[0].save(path, save_all=True, append_images=frames[1:], duration=round(1000 / fps), loop=0)
    return scores


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    parser.add_argument("--out", default="match.gif", help="GIF to write (default: match.gif)")
    parser.add_argument("--policy", default="random", help="'random', 'pretrained:NAME' or 'module:callable'")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--episodes", type=int, default=1)
    parser.add_argument("--fps", type=int, default=20)
    parser.add_argument("--max-steps", type=int, default=None, help="cut each episode after this many steps")
    parser.add_argument("--overwrite", action="store_true", help="replace the GIF at --out if there is one")
    args = parser.parse_args(argv)
    try:
        check_video_path(args.out, "--out", args.overwrite)
        check_match("--", seed=args.seed, episodes=args.episodes, fps=args.fps, max_steps=args.max_steps)
        policy = load_policy(args.policy, args.seed)
        scores = record_match(args.out, policy, args.seed, args.episodes, args.fps, max_steps=args.max_steps)
    except (ValueError, OSError) as e:
        sys.exit(f"error: {e}")
    print(f"wrote {args.out}: {len(scores)} episode(s), scores {[round(s, 2) for s in scores]}")


if __name__ == "__main__":
    main()
