"""Trained policies shipped with the package, loaded by name.

    python -m sb3_tennis.pretrained list
    python -m sb3_tennis.pretrained export runs/default selfplay-ddpg   # a trained run -> a shipped file

Each policy is one SB3 ``.zip`` in ``sb3_tennis/pretrained_models/`` (or the folder named by
``$SB3_TENNIS_PRETRAINED_DIR``): the model without its training state (no replay buffer, no
optimizer moments), so that SB3's own ``load`` reads it, plus a member ``sb3_tennis.json`` that
records how it was trained (view, algo, obs, seed, the zoo entry and its hyperparameters, the
episode it solved at) and how it scored when exported.

``pretrained:NAME`` stands for one of them wherever a policy or an opponent is taken:
``python -m sb3_tennis.evaluate pretrained:NAME``, ``python -m sb3_tennis.video --policy
pretrained:NAME``, ``python -m sb3_tennis.crossplay pretrained:NAME ...`` and
``TennisSelfPlayEnv(opponent="pretrained:NAME")``.

A ``.zip`` is SB3's format, and SB3's ``load`` unpickles part of it (the spaces, the policy class,
the schedules), which can run code: load only files you trust, as with any SB3 model, whether a
shipped policy, a file of ``$SB3_TENNIS_PRETRAINED_DIR``, a run folder's model or an opponent's path.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import zipfile
from importlib import resources
from pathlib import Path
from typing import Any

PREFIX = "pretrained:"
DIR_ENV = "SB3_TENNIS_PRETRAINED_DIR"
META = "sb3_tennis.json"  # the zip member that records how the policy was trained
NAME_PATTERN = r"[A-Za-z0-9][A-Za-z0-9._-]*"
# The run's training state in SB3's saved data: its envs' last observations, its episode logs, its
# exploration noise and its TensorBoard folder. Acting needs none of them; a later learn() starts
# these afresh.
TRAINING_STATE = (
    "_last_obs", "_last_original_obs", "_last_episode_starts", "ep_info_buffer", "ep_success_buffer",
    "action_noise", "tensorboard_log", "episode_lengths",
)  # fmt: skip


def folder() -> Path:
    """Where the policies lie: ``$SB3_TENNIS_PRETRAINED_DIR`` if set, else the package's
    ``pretrained_models/``."""
    return Path(os.environ.get(DIR_ENV) or str(resources.files("sb3_tennis.pretrained_models")))


def names() -> list[str]:
    """The names of the policies in :func:`folder`, sorted."""
    return sorted(p.stem for p in folder().glob("*.zip"))


def path(name: str) -> Path:
    """The file of the policy ``name``."""
    known = names()
    if name not in known:
        raise ValueError(f"unknown pretrained policy {name!r}; known: {known} (in {str(folder())!r})")
    return folder() / f"{name}.zip"


def info(name: str) -> dict[str, Any]:
    """How the policy ``name`` was trained and how it scored when exported (see :func:`export`)."""
    return read_info(path(name))


def read_info(file: str | Path) -> dict[str, Any]:
    """The record of a pretrained policy's file."""
    try:
        with zipfile.ZipFile(file) as z:
            return json.loads(z.read(META))
    except (zipfile.BadZipFile, KeyError, json.JSONDecodeError) as e:
        raise ValueError(f"{str(file)!r} is no pretrained policy (no readable {META}): {e}") from e


def load(name: str, env: Any = None, device: str = "cpu") -> Any:
    """The SB3 model of the policy ``name`` (DDPG, TD3 or MADDPG, as it was trained); with ``env``
    (a view with the policy's spaces) it can train on, as SB3's ``load(path, env)`` gives it."""
    from sb3_tennis.safeload import load_model
    from sb3_tennis.train import algorithms

    algo, known = info(name).get("algo"), algorithms()
    if algo not in known:
        raise ValueError(f"pretrained policy {name!r} records algo {algo!r}; expected one of {list(known)}")
    return load_model(known[algo], path(name), env=env, device=device)


def resolve(spec: Any) -> Any:
    """``"pretrained:NAME"`` -> the file of the policy NAME; any other value is returned unchanged."""
    if isinstance(spec, str) and spec.startswith(PREFIX):
        return path(spec[len(PREFIX) :])
    return spec


def export(run: str | Path, name: str, to: str | Path | None = None, force: bool = False) -> Path:
    """Write the trained run folder ``run`` as the policy ``name`` into ``to`` (default :func:`folder`)
    and return the file. Runs of the shared, self-play and joint views (one model each) can be
    exported; the independent view's two models cannot."""
    import numpy as np
    import yaml

    from sb3_tennis import views
    from sb3_tennis.evaluate import EPISODES, SEED, evaluate, load_court_policy, run_court
    from sb3_tennis.plot import read_scores
    from sb3_tennis.run import Run
    from sb3_tennis.safeload import load_model
    from sb3_tennis.score import ScoreTracker
    from sb3_tennis.train import algorithms

    if not re.fullmatch(NAME_PATTERN, name):
        raise ValueError(
            f"bad name {name!r}: expected letters, digits, '.', '_' or '-' (e.g. 'selfplay-ddpg')"
        )
    run = Path(run)
    if not (run / "run.yml").is_file():
        raise ValueError(f"{str(run)!r} holds no run (no run.yml)")
    doc = yaml.safe_load((run / "run.yml").read_text())
    setup = doc["setup"]
    if views.get(setup["view"]).models != 1:
        raise ValueError(
            f"run {str(run)!r} is of the {setup['view']} view (two models); a pretrained policy is one model"
        )
    court = run_court(Run(run))
    model_file = run / "model.zip"
    if not model_file.is_file():
        raise ValueError(f"run {str(run)!r} has no model.zip: has it finished training?")
    target = Path(to or folder()) / f"{name}.zip"
    if target.exists() and not force:
        raise ValueError(f"{str(target)!r} exists; pass force=True (--force) to replace it")

    model = load_model(algorithms()[setup["algo"]], model_file, device="cpu")
    clear_optimizers(model)
    tracker = ScoreTracker()
    if (run / "scores.csv").is_file():
        for score in read_scores(run / "scores.csv").get("score", []):
            tracker.add(score)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.tmp")  # not *.zip: never listed by names()
    try:
        model.save(tmp, exclude=TRAINING_STATE)
        scores = evaluate(load_court_policy(tmp), EPISODES, SEED, court)  # the file as it will be shipped
        meta = {
            **setup,
            "entry": doc.get("entry"),
            "hyperparams": doc.get("hyperparams"),
            "court": court.kwargs(),
            "solved_at": tracker.solved_at,
            "training_episodes": tracker.episodes,
            "training_timesteps": int(model.num_timesteps),
            "evaluation": {
                "episodes": EPISODES,
                "seed": SEED,
                "mean_score": round(float(np.mean(scores)), 4),
            },
        }
        with zipfile.ZipFile(tmp, "a") as z:
            z.writestr(META, json.dumps(meta, indent=2))
        os.replace(tmp, target)
    finally:
        tmp.unlink(missing_ok=True)
    return target


def clear_optimizers(model: Any) -> None:
    """Empty the state (Adam's moments) of every optimizer SB3 saves with ``model``: half the file,
    and only training reads it. SB3's ``load`` still finds each optimizer (its settings stay)."""
    import torch as th
    from stable_baselines3.common.save_util import recursive_getattr

    for name in model._get_torch_save_params()[0]:
        optimizer = recursive_getattr(model, name)
        if isinstance(optimizer, th.optim.Optimizer):
            optimizer.state.clear()


def describe(name: str, m: dict[str, Any]) -> str:
    """One line on the policy ``name`` from its record ``m``."""
    solved = f"solved at episode {m['solved_at']:,}" if m.get("solved_at") else "not solved in training"
    ev = m.get("evaluation") or {}
    return (
        f"{name}: {m['view']} view, {m['algo']}, {m.get('obs', 'local')} obs, seed {m['seed']}, {solved}; "
        f"mean score {ev.get('mean_score')} over {ev.get('episodes')} episodes (seed {ev.get('seed')})"
    )


def listing(name: str) -> str:
    """The line of ``list`` for the file ``name``: its description, or why it is no policy (a stray
    ``.zip`` in the folder does not hide the others)."""
    try:
        return describe(name, info(name))
    except ValueError as e:
        return f"{name}: {e}"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    commands = parser.add_subparsers(dest="command", required=True)
    commands.add_parser("list", help="the shipped policies, one line each")
    exporter = commands.add_parser("export", help="write a trained run folder as a shipped policy")
    exporter.add_argument("run", metavar="RUN_DIR", help="a run folder of python -m sb3_tennis.train")
    exporter.add_argument("name", metavar="NAME", help="the policy's name (pretrained:NAME)")
    exporter.add_argument("--dir", default=None, help=f"where to write it (default: {folder()})")
    exporter.add_argument("--force", action="store_true", help="replace a policy of that name")
    args = parser.parse_args(argv)
    try:
        if args.command == "list":
            print("\n".join(listing(n) for n in names()) or f"no pretrained policies in {folder()}")
        else:
            target = export(args.run, args.name, args.dir, args.force)
            print(f"wrote {target} ({target.stat().st_size / 1024:.0f} KiB)")
            print(describe(args.name, read_info(target)))
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
