"""Train a Tennis setup with SB3 until solved (or out of budget).

    python -m sb3_tennis.train                                   # self-play view, DDPG: make train's setup
    python -m sb3_tennis.train --view joint --algo td3 --seed 1
    python -m sb3_tennis.train --config zoo_configs/ddpg.yml:seed-report --view independent
    python -m sb3_tennis.train --resume runs/selfplay-ddpg-local-seed0

The run folder gets the model(s) as SB3 .zip, scores.csv (one row per episode), scores.png (like
the seed report's Figure 2), TensorBoard logs in tb/, run.yml (the setup) and checkpoint/ (model,
replay buffer and counters, written atomically, so a crash or Ctrl-C leaves it readable).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys
import time
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis.config import Hyperparams, read_entry, resolve
from sb3_tennis.score import ScoreTracker

VIEWS = ("shared", "selfplay", "independent", "joint")
OBS = ("local", "full")
ENV_IDS = {
    "shared": "sb3_tennis/TennisShared-v0",
    "selfplay": "sb3_tennis/TennisSelfPlay-v0",
    "independent": "sb3_tennis/TennisIndependent-v0",
    "joint": "sb3_tennis/TennisJoint-v0",
}
DEFAULT_VIEW, DEFAULT_ALGO = "selfplay", "ddpg"  # make train: the measured best (README)
CHECKPOINT_EVERY = 20_000  # model timesteps between checkpoints


def algorithms() -> dict[str, type]:
    """``--algo`` names: SB3's DDPG and TD3, the project's MADDPG, sb3-contrib's CrossQ and TQC."""
    from sb3_contrib import TQC, CrossQ
    from stable_baselines3 import DDPG, TD3

    import sb3_tennis.policies  # noqa: F401  (registers the CoursePolicy alias)
    from sb3_tennis.maddpg import MADDPG

    return {"ddpg": DDPG, "td3": TD3, "maddpg": MADDPG, "crossq": CrossQ, "tqc": TQC}


def zoo_config_path(algo: str) -> Path:
    """The project's own ``zoo_configs/<algo>.yml``."""
    return Path(str(resources.files("sb3_tennis.zoo_configs").joinpath(f"{algo}.yml")))


@dataclass
class Setup:
    """What a run trains: the view, the algorithm, the observations, the seed, the entry."""

    view: str = DEFAULT_VIEW
    algo: str = DEFAULT_ALGO
    obs: str = "local"
    seed: int = 0
    config: str | None = None  # file[:entry]; None = zoo_configs/<algo>.yml, the view's entry
    total_timesteps: int | None = None
    stop_on_solved: bool = True
    phase_steps: int = 2_000  # independent view: timesteps per learner per phase

    def check(self) -> None:
        choices = {
            "view": (self.view, VIEWS),
            "algo": (self.algo, tuple(algorithms())),
            "obs": (self.obs, OBS),
        }
        for name, (value, accepted) in choices.items():
            if value not in accepted:
                raise ValueError(f"unknown {name} {value!r}; expected one of {list(accepted)}")
        if self.view == "joint" and self.obs == "full":
            raise ValueError("obs='full' applies to the shared, selfplay and independent views, not 'joint'")
        if self.algo == "maddpg" and self.view != "joint":
            raise ValueError(f"maddpg trains on the joint view (it needs its agent split), not {self.view!r}")

    def entry(self) -> tuple[str, dict[str, Any]]:
        spec = self.config or str(zoo_config_path(self.algo))
        return read_entry(spec, ENV_IDS[self.view])


def make_env(view: str, obs: str, hp: Hyperparams, seed: int, side: str | None = None):
    """The SB3 VecEnv of a view, seeded."""
    from stable_baselines3.common.env_util import make_vec_env

    from sb3_tennis.wrappers import TennisJointEnv, TennisSelfPlayEnv, TennisSharedVecEnv

    kwargs = dict(hp.env_kwargs)
    if view == "shared":
        unknown = set(kwargs) - {"n_courts", "max_cycles", "observe_ball_velocity"}
        if unknown or hp.env_wrappers or hp.n_envs != 1:
            raise ValueError(
                f"the shared view takes env_kwargs n_courts, max_cycles, observe_ball_velocity "
                f"(not {sorted(unknown)}), no env_wrapper and no n_envs (use n_courts)"
            )
        env = TennisSharedVecEnv(obs=obs, **kwargs)
        env.seed(seed)
        return env
    env_class = TennisJointEnv if view == "joint" else TennisSelfPlayEnv
    if view != "joint":
        kwargs["obs"] = obs
    if side is not None:
        kwargs["side"] = side
    elif view == "joint":
        kwargs.setdefault("obs", "local")

    def wrap(env):
        for wrapper, wrapper_kwargs in hp.env_wrappers:
            env = wrapper(env, **wrapper_kwargs)
        return env

    try:
        return make_vec_env(env_class, n_envs=hp.n_envs, seed=seed, env_kwargs=kwargs, wrapper_class=wrap)
    except TypeError as e:
        raise ValueError(f"bad env_kwargs {kwargs} for {env_class.__name__}: {e}") from e


class Run:
    """A run folder: setup, models, checkpoint, scores."""

    def __init__(self, out: str | Path, setup: Setup) -> None:
        self.dir = Path(out)
        self.setup = setup
        self.checkpoint = self.dir / "checkpoint"
        self.scores_csv = self.dir / "scores.csv"
        self.tb = self.dir / "tb"

    def names(self) -> list[str]:
        return ["player_0", "player_1"] if self.setup.view == "independent" else [""]

    @staticmethod
    def model_file(folder: Path, name: str) -> Path:
        return folder / (f"model_{name}.zip" if name else "model.zip")

    # --- setup ----------------------------------------------------------------------------
    def write_setup(self, entry_name: str, entry: dict[str, Any]) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        doc = {"setup": vars(self.setup), "entry": entry_name, "hyperparams": entry}
        atomic_write(self.dir / "run.yml", yaml.safe_dump(doc, sort_keys=False).encode())

    @classmethod
    def open(cls, folder: str | Path) -> tuple[Run, dict[str, Any]]:
        """An existing run folder, for resuming."""
        folder = Path(folder)
        if not (folder / "run.yml").is_file():
            raise ValueError(f"{str(folder)!r} holds no run (no run.yml); start one with --out")
        doc = yaml.safe_load((folder / "run.yml").read_text())
        run = cls(folder, Setup(**doc["setup"]))
        if not (run.checkpoint / "state.json").is_file():
            raise ValueError(f"run {str(folder)!r} has no checkpoint yet (checkpoint/state.json)")
        return run, doc["hyperparams"]

    # --- checkpoints -----------------------------------------------------------------------
    def save_checkpoint(self, models: list[Any], callback: Any) -> None:
        """Models, replay buffers and counters; each file is replaced atomically, the state last."""
        self.checkpoint.mkdir(parents=True, exist_ok=True)
        for name, model in zip(self.names(), models):
            target = self.model_file(self.checkpoint, name)
            model.save(tmp := target.with_suffix(".tmp.zip"))
            os.replace(tmp, target)
            buffer = self.checkpoint / f"replay_buffer{'_' + name if name else ''}.pkl"
            model.save_replay_buffer(tmp := buffer.with_suffix(".tmp.pkl"))
            os.replace(tmp, buffer)
        state = {
            "timesteps": [int(m.num_timesteps) for m in models],
            "env_steps": callback.env_steps,
            "episodes": callback.tracker.episodes,
            "wall_clock": callback.wall_clock(),
        }
        atomic_write(self.checkpoint / "state.json", json.dumps(state).encode())

    def load_checkpoint(self, algo_class: type, envs: list[Any]) -> tuple[list[Any], dict[str, Any]]:
        state = json.loads((self.checkpoint / "state.json").read_text())
        models = []
        for name, env in zip(self.names(), envs):
            model = algo_class.load(self.model_file(self.checkpoint, name), env=env, device="cpu")
            model.load_replay_buffer(self.checkpoint / f"replay_buffer{'_' + name if name else ''}.pkl")
            models.append(model)
        return models, state

    def tracker_until(self, episodes: int) -> ScoreTracker:
        """The score tracker as it was at the checkpoint; later rows of scores.csv are dropped."""
        from sb3_tennis.plot import read_scores

        tracker = ScoreTracker()
        if not self.scores_csv.exists():
            return tracker
        lines = self.scores_csv.read_text().splitlines()[: episodes + 1]
        atomic_write(self.scores_csv, ("\n".join(lines) + "\n").encode())
        for score in read_scores(self.scores_csv).get("score", []):
            tracker.add(score)
        return tracker


def atomic_write(path: Path, data: bytes) -> None:
    tmp = path.with_name(path.name + ".tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


class CheckpointEvery(BaseCallback):
    """A callback that checkpoints the run every ``every`` timesteps of its model."""

    def __init__(self, run: Run, models: list[Any], score_cb: Any, every: int) -> None:
        super().__init__()
        self.run, self.models, self.score_cb, self.every = run, models, score_cb, every
        self._last: int | None = None

    def _on_step(self) -> bool:
        if self._last is None:
            self._last = self.num_timesteps
        if self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            self.run.save_checkpoint(self.models, self.score_cb)
        return True


def build_callbacks(hp: Hyperparams) -> list[Any]:
    out = []
    for cls, kwargs in hp.callbacks:
        try:
            out.append(cls(**kwargs))
        except TypeError as e:
            raise ValueError(f"bad callback arguments {kwargs} for {cls.__name__}: {e}") from e
    return out


def train(
    setup: Setup,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    progress_bar: bool = True,
    verbose: int = 1,
    callbacks: list[Any] | None = None,
) -> dict[str, Any]:
    """Train ``setup`` into the run folder ``out``, or continue the run ``resume`` (its own setup,
    with ``setup.total_timesteps`` as the new budget if given). ``callbacks``: more SB3 callbacks,
    after the entry's own (not part of run.yml; tune.py reports its trials with one).

    Every bad name or key is refused before any training starts. Returns a summary: solved_at
    (episode), episodes, env_steps, timesteps, wall_clock, best_mean, run folder.
    """
    import torch as th

    from sb3_tennis.callbacks import TennisScoreCallback
    from sb3_tennis.plot import plot_scores
    from sb3_tennis.wrappers import SelfPlayCallback

    if resume is not None:
        run, entry = Run.open(resume)
        if setup.total_timesteps is not None:  # a new budget for the resumed run
            run.setup.total_timesteps = setup.total_timesteps
        setup = run.setup
        entry_name = "(resumed)"
    else:
        setup.check()
        entry_name, entry = setup.entry()
        run = Run(out or f"runs/{setup.view}-{setup.algo}-{setup.obs}-seed{setup.seed}", setup)
    setup.check()
    algo_class = algorithms()[setup.algo]
    hp = resolve(entry, algo_class, n_actions=4 if setup.view == "joint" else 2)
    total = int(setup.total_timesteps or hp.n_timesteps or 1_000_000)
    th.set_num_threads(1)  # small networks: one thread is fastest on a 2-core machine

    sides = ["player_0", "player_1"] if setup.view == "independent" else [None]
    envs = [make_env(setup.view, setup.obs, hp, setup.seed + 1000 * i, side) for i, side in enumerate(sides)]
    extra_callbacks = build_callbacks(hp) + list(callbacks or [])
    if setup.view == "selfplay" and not any(isinstance(c, SelfPlayCallback) for c in extra_callbacks):
        extra_callbacks.append(SelfPlayCallback(every=10_000))

    if resume is not None:
        models, state = run.load_checkpoint(algo_class, envs)
        tracker = run.tracker_until(state["episodes"])
        score_cb = TennisScoreCallback(
            setup.stop_on_solved,
            csv_path=run.scores_csv,
            tracker=tracker,
            time_offset=state["wall_clock"],
            env_steps=state["env_steps"],
        )
    else:
        run.write_setup(entry_name, entry)
        if run.scores_csv.exists():
            run.scores_csv.unlink()
        models = []
        for i, env in enumerate(envs):
            kwargs = copy.deepcopy(hp.algo_kwargs)
            try:
                models.append(
                    algo_class(
                        hp.policy,
                        env,
                        seed=setup.seed + i,
                        tensorboard_log=str(run.tb),
                        device="cpu",
                        verbose=0,
                        **kwargs,
                    )
                )
            except (TypeError, ValueError) as e:
                raise ValueError(f"bad hyperparameters for {setup.algo}: {e}") from e
        score_cb = TennisScoreCallback(setup.stop_on_solved, csv_path=run.scores_csv)
        run.save_checkpoint(models, score_cb)
    score_cb.verbose = verbose
    start = time.perf_counter()
    try:
        if setup.view == "independent":
            _learn_independent(
                models, envs, total, setup.phase_steps, score_cb, run, extra_callbacks, progress_bar
            )
        else:
            from stable_baselines3.common.callbacks import CallbackList

            model = models[0]
            callbacks = [score_cb, CheckpointEvery(run, models, score_cb, CHECKPOINT_EVERY), *extra_callbacks]
            model.learn(
                max(total - model.num_timesteps, 0),
                callback=CallbackList(callbacks),
                progress_bar=progress_bar,
                tb_log_name="run",
                reset_num_timesteps=resume is None,
            )
    finally:
        score_cb._on_training_end()  # closes scores.csv also when learn() raised (SB3 then skips it)
        run.save_checkpoint(models, score_cb)
        for name, model in zip(run.names(), models):
            model.save(run.model_file(run.dir, name))
        plot_scores(
            run.scores_csv,
            run.dir / "scores.png",
            f"{setup.view} view, {setup.algo.upper()}, seed {setup.seed}",
        )
    t = score_cb.tracker
    summary = {
        "run": str(run.dir),
        "view": setup.view,
        "algo": setup.algo,
        "obs": setup.obs,
        "seed": setup.seed,
        "solved_at": t.solved_at,
        "episodes": t.episodes,
        "env_steps": score_cb.env_steps,
        "timesteps": sum(int(m.num_timesteps) for m in models),
        "gradient_steps": sum(int(m._n_updates) for m in models),
        "wall_clock": round(score_cb.wall_clock(), 1),
        "this_session_s": round(time.perf_counter() - start, 1),
        "best_mean": None if t.best_mean == float("-inf") else round(t.best_mean, 4),
    }
    return summary


def _learn_independent(
    models, envs, total, phase_steps, score_cb, run, extra_callbacks, progress_bar
) -> None:
    """Two learners, each against a frozen copy of the other, in alternating phases of
    ``phase_steps`` timesteps each (learner 0 first)."""
    from stable_baselines3.common.callbacks import CallbackList
    from tqdm.auto import tqdm

    from sb3_tennis.wrappers import FrozenPolicy

    bar = tqdm(total=total, disable=not progress_bar, desc="independent learners")
    bar.update(sum(m.num_timesteps for m in models))
    checkpoint = CheckpointEvery(run, models, score_cb, CHECKPOINT_EVERY)
    while sum(m.num_timesteps for m in models) < total and not (
        score_cb.stop_on_solved and score_cb.tracker.solved
    ):
        for i in (0, 1):
            envs[i].env_method("set_opponent", FrozenPolicy.from_model(models[1 - i]))
            before = models[i].num_timesteps
            remaining = total - sum(m.num_timesteps for m in models)
            if remaining <= 0:
                break
            models[i].learn(
                min(phase_steps, remaining),
                callback=CallbackList([score_cb, checkpoint, *extra_callbacks]),
                reset_num_timesteps=False,
                tb_log_name=f"run_player_{i}",
            )
            bar.update(models[i].num_timesteps - before)
            stopped = models[i].num_timesteps - before < min(phase_steps, remaining)  # by a callback
            if stopped or (score_cb.stop_on_solved and score_cb.tracker.solved):
                bar.close()
                return
    bar.close()


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--view", default=DEFAULT_VIEW, help=f"one of {list(VIEWS)} (default {DEFAULT_VIEW})")
    parser.add_argument(
        "--algo", default=DEFAULT_ALGO, help=f"ddpg, td3, maddpg, crossq or tqc (default {DEFAULT_ALGO})"
    )
    parser.add_argument("--obs", default="local", help="local (24 floats per racket) or full (48)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--total-timesteps", type=int, default=None, help="budget (default: the entry's n_timesteps)"
    )
    parser.add_argument("--config", default=None, help="YAML file[:entry] (default: zoo_configs/<algo>.yml)")
    parser.add_argument(
        "--out", default=None, help="run folder (default: runs/<view>-<algo>-<obs>-seed<seed>)"
    )
    parser.add_argument(
        "--resume", default=None, metavar="RUN_DIR", help="continue a run from its checkpoint"
    )
    parser.add_argument("--no-stop", action="store_true", help="keep training after solving")
    parser.add_argument("--phase-steps", type=int, default=2_000, help="independent view: steps per phase")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    setup = Setup(
        args.view,
        args.algo,
        args.obs,
        args.seed,
        args.config,
        args.total_timesteps,
        not args.no_stop,
        args.phase_steps,
    )
    try:
        summary = train(setup, args.out, args.resume, progress_bar=not args.no_progress_bar)
    except ValueError as e:
        sys.exit(f"error: {e}")
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
