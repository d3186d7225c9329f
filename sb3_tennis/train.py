"""Train a Tennis setup with SB3 until solved (or out of budget).

    python -m sb3_tennis.train                                   # shared view, course-style DDPG: make train
    python -m sb3_tennis.train --view joint --algo td3 --seed 1
    python -m sb3_tennis.train --config zoo_configs/ddpg.yml:seed-report --view independent
    python -m sb3_tennis.train --resume runs/shared-ddpg-local-seed0

The run folder (:mod:`sb3_tennis.run`) gets the model(s) as SB3 .zip, scores.csv (one row per
episode), scores.png (like the seed report's Figure 2), TensorBoard logs in tb/, run.yml (the setup)
and checkpoint/ (models, replay buffers and counters, saved as a whole). A folder that already holds a
run is refused (--overwrite replaces it). Ctrl-C or SIGTERM stops the training at its next step,
saves a checkpoint and the models there, and exits with 128 + the signal's number (130, 143).
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import json
import signal
import sys
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from importlib import resources
from pathlib import Path
from typing import Any

from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis.config import Hyperparams, read_entry, resolve
from sb3_tennis.run import Run
from sb3_tennis.score import ScoreTracker

VIEWS = ("shared", "selfplay", "independent", "joint")
OBS = ("local", "full")
ENV_IDS = {
    "shared": "sb3_tennis/TennisShared-v0",
    "selfplay": "sb3_tennis/TennisSelfPlay-v0",
    "independent": "sb3_tennis/TennisIndependent-v0",
    "joint": "sb3_tennis/TennisJoint-v0",
}
DEFAULT_VIEW, DEFAULT_ALGO = "shared", "ddpg"  # make train: the measured best (docs/benchmark.md)
CHECKPOINT_EVERY = 20_000  # model timesteps between checkpoints
RESUME_FIELDS = ("total_timesteps", "stop_on_solved")  # what a resumed run takes from the caller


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
        numbers = {"seed": (self.seed, 0), "total_timesteps": (self.total_timesteps, 1)}
        numbers["phase_steps"] = (self.phase_steps, 1)
        for name, (value, low) in numbers.items():
            if value is not None and (isinstance(value, bool) or not isinstance(value, int) or value < low):
                raise ValueError(f"{name} {value!r}: expected an integer >= {low}")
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


class CheckpointEvery(BaseCallback):
    """A callback that calls ``save()`` every ``every`` timesteps of its model."""

    def __init__(self, save: Callable[[], None], every: int) -> None:
        super().__init__()
        self.save, self.every = save, every
        self._last: int | None = None

    def _on_step(self) -> bool:
        if self._last is None:
            self._last = self.num_timesteps
        if self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            self.save()
        return True


# --- stopping on a signal ------------------------------------------------------------------------
STOP_SIGNALS = (signal.SIGINT, signal.SIGTERM)


class Interrupted(KeyboardInterrupt):
    """Training stopped by SIGINT (Ctrl-C) or SIGTERM (``timeout``, ``docker stop``, a SLURM job's end)."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@dataclass
class StopRequest:
    """The first SIGINT or SIGTERM received inside :func:`stop_signals` (None: none yet)."""

    signum: int | None = None
    depth: int = 0


STOP = StopRequest()


@contextlib.contextmanager
def stop_signals() -> Iterator[StopRequest]:
    """Inside: the first SIGINT or SIGTERM is a request to stop, recorded in :data:`STOP` (training
    reads it at its next step, through :class:`StopOnSignal`); a second one raises
    :class:`Interrupted` at once. Nested blocks share the outermost one's; outside the main thread
    it changes nothing."""
    if STOP.depth or threading.current_thread() is not threading.main_thread():
        STOP.depth += 1
        try:
            yield STOP
        finally:
            STOP.depth -= 1
        return

    def handler(signum: int, frame: Any) -> None:
        if STOP.signum is not None:
            raise Interrupted(signum)
        STOP.signum = signum

    previous = {s: signal.signal(s, handler) for s in STOP_SIGNALS}
    STOP.depth = 1
    try:
        yield STOP
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
        STOP.signum, STOP.depth = None, 0


class StopOnSignal(BaseCallback):
    """Ends ``learn()`` at the step after a stop request of :func:`stop_signals`."""

    def _on_step(self) -> bool:
        return STOP.signum is None


def build_callbacks(hp: Hyperparams) -> list[Any]:
    out = []
    for cls, kwargs in hp.callbacks:
        try:
            out.append(cls(**kwargs))
        except TypeError as e:
            raise ValueError(f"bad callback arguments {kwargs} for {cls.__name__}: {e}") from e
    return out


def _resumed_setup(setup: Setup, run: Run) -> tuple[Setup, dict[str, Any]]:
    """The setup a resumed run trains on: its own (run.yml), with ``setup``'s new budget and, if
    ``setup.stop_on_solved`` is False, training on past the solve. Other fields must be left at their
    defaults. Returns it and the run's hyperparameters."""
    given = [
        f"{f.name}={getattr(setup, f.name)!r}"
        for f in dataclasses.fields(Setup)
        if f.name not in RESUME_FIELDS and getattr(setup, f.name) != f.default
    ]
    if given:
        raise ValueError(
            f"a resumed run trains its own setup ({run.run_yml}); {', '.join(given)} cannot be given: "
            f"only {' and '.join(RESUME_FIELDS)}"
        )
    doc = run.read()
    if not isinstance(doc.get("hyperparams"), dict):
        raise ValueError(f"{run.run_yml} has no 'hyperparams' mapping: it was not written by the training")
    try:
        recorded = Setup(**doc["setup"])
    except TypeError as e:
        raise ValueError(f"{run.run_yml}: its setup {doc['setup']} is not one of this version ({e})") from e
    if setup.total_timesteps is not None:
        recorded.total_timesteps = setup.total_timesteps
    recorded.stop_on_solved = recorded.stop_on_solved and setup.stop_on_solved
    return recorded, doc["hyperparams"]


def train(
    setup: Setup,
    out: str | Path | None = None,
    resume: str | Path | None = None,
    progress_bar: bool = True,
    verbose: int = 1,
    callbacks: list[Any] | None = None,
    overwrite: bool = False,
) -> dict[str, Any]:
    """Train ``setup`` into the run folder ``out``, or continue the run ``resume``. ``callbacks``:
    more SB3 callbacks, after the entry's own (not part of run.yml; tune.py reports its trials with one).

    A new run refuses a folder that holds a run, unless ``overwrite`` (which replaces it). A resumed
    run trains its own setup (run.yml) from its checkpoint, with ``setup.total_timesteps`` as the new
    budget if given, and on past the solve if ``setup.stop_on_solved`` is False; the other fields of
    ``setup`` must be left at their defaults.

    Every bad name, key, value or folder is refused before any training starts. On Ctrl-C or SIGTERM,
    training stops at its next step, the checkpoint and the models are saved there, and
    :class:`Interrupted` is raised. Returns a summary: solved_at (episode), episodes, env_steps,
    timesteps, wall_clock, best_mean, run folder.
    """
    import torch as th

    from sb3_tennis.callbacks import TennisScoreCallback
    from sb3_tennis.wrappers import SelfPlayCallback

    if resume is not None:
        if out is not None or overwrite:
            raise ValueError(f"a resumed run stays in its own folder {str(resume)!r}: no out or overwrite")
        run = Run(resume)
        setup, entry = _resumed_setup(setup, run)
    else:
        setup.check()
        entry_name, entry = setup.entry()
        run = Run(out or f"runs/{setup.view}-{setup.algo}-{setup.obs}-seed{setup.seed}")
    setup.check()
    algo_class = algorithms()[setup.algo]
    hp = resolve(entry, algo_class, n_actions=4 if setup.view == "joint" else 2)
    if resume is None:
        run.refuse_if_taken(overwrite)
    total = int(setup.total_timesteps if setup.total_timesteps is not None else hp.n_timesteps or 1_000_000)
    th.set_num_threads(1)  # small networks: one thread is fastest on a 2-core machine

    sides = ["player_0", "player_1"] if setup.view == "independent" else [None]
    envs = [make_env(setup.view, setup.obs, hp, setup.seed + 1000 * i, side) for i, side in enumerate(sides)]
    extra_callbacks = build_callbacks(hp) + list(callbacks or [])
    if setup.view == "selfplay" and not any(isinstance(c, SelfPlayCallback) for c in extra_callbacks):
        extra_callbacks.append(SelfPlayCallback(every=10_000))

    if resume is not None:
        models, state = run.load_checkpoint(algo_class, envs)
        tracker = ScoreTracker()
        for score in run.restore_scores(state):
            tracker.add(score)
        run.write_setup({**run.read(), "setup": vars(setup)})  # the new budget and stop rule
        score_cb = TennisScoreCallback(
            setup.stop_on_solved,
            csv_path=run.scores_csv,
            tracker=tracker,
            time_offset=state["wall_clock"],
            env_steps=state["env_steps"],
        )
    else:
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
        if overwrite:
            run.clear()
        run.write_setup({"setup": vars(setup), "entry": entry_name, "hyperparams": entry})
        score_cb = TennisScoreCallback(setup.stop_on_solved, csv_path=run.scores_csv)
    score_cb.verbose = verbose

    def checkpoint() -> None:
        score_cb.flush()
        counters = {"env_steps": score_cb.env_steps, "episodes": score_cb.tracker.episodes}
        run.save_checkpoint(models, {**counters, "wall_clock": score_cb.wall_clock()})

    def finish() -> None:
        """The checkpoint and the models where training stopped, and the learning curve."""
        score_cb._on_training_end()  # closes scores.csv also when learn() raised (SB3 then skips it)
        checkpoint()
        run.save_models(models)
        if run.scores_csv.exists():
            from sb3_tennis.plot import plot_scores

            title = f"{setup.view} view, {setup.algo.upper()}, seed {setup.seed}"
            plot_scores(run.scores_csv, run.scores_png, title)

    if resume is None:
        checkpoint()
    start = time.perf_counter()
    per_step = [score_cb, StopOnSignal(), CheckpointEvery(checkpoint, CHECKPOINT_EVERY), *extra_callbacks]
    with stop_signals() as stop:
        try:
            if setup.view == "independent":
                _learn_independent(models, envs, total, setup.phase_steps, score_cb, per_step, progress_bar)
            else:
                from stable_baselines3.common.callbacks import CallbackList

                models[0].learn(
                    max(total - models[0].num_timesteps, 0),
                    callback=CallbackList(per_step),
                    progress_bar=progress_bar,
                    tb_log_name="run",
                    reset_num_timesteps=resume is None,
                )
        except Interrupted:
            raise  # a second Ctrl-C or SIGTERM: out at once, the last complete checkpoint stays
        except BaseException as error:
            try:
                finish()  # the run as it was at the error
            except Exception as e:  # ... but the error that stopped training is the one shown
                print(f"warning: the run could not be saved after {error!r}: {e!r}", file=sys.stderr)
            raise
        finish()
        if stop.signum is not None:
            if verbose:
                print(
                    f"{signal.Signals(stop.signum).name}: stopped at {sum(m.num_timesteps for m in models)} "
                    f"timesteps; checkpoint and models saved in {run.dir}. Continue: python -m "
                    f"sb3_tennis.train --resume {run.dir}",
                    file=sys.stderr,
                )
            raise Interrupted(stop.signum)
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


def _learn_independent(models, envs, total, phase_steps, score_cb, callbacks, progress_bar) -> None:
    """Two learners, each against a frozen copy of the other, in alternating phases of
    ``phase_steps`` timesteps each (learner 0 first)."""
    from stable_baselines3.common.callbacks import CallbackList
    from tqdm.auto import tqdm

    from sb3_tennis.wrappers import FrozenPolicy

    bar = tqdm(total=total, disable=not progress_bar, desc="independent learners")
    bar.update(sum(m.num_timesteps for m in models))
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
                callback=CallbackList(callbacks),
                reset_num_timesteps=False,
                tb_log_name=f"run_player_{i}",
            )
            bar.update(models[i].num_timesteps - before)
            stopped = models[i].num_timesteps - before < min(phase_steps, remaining)  # by a callback
            if stopped or (score_cb.stop_on_solved and score_cb.tracker.solved):
                bar.close()
                return
    bar.close()


RESUME_FLAGS = ("view", "algo", "obs", "seed", "config", "out", "phase_steps")  # refused with --resume


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--view", help=f"one of {list(VIEWS)} (default {DEFAULT_VIEW})")
    parser.add_argument("--algo", help=f"ddpg, td3, maddpg, crossq or tqc (default {DEFAULT_ALGO})")
    parser.add_argument("--obs", help="local (24 floats per racket, the default) or full (48)")
    parser.add_argument("--seed", type=int, help="default 0")
    parser.add_argument(
        "--total-timesteps", type=int, default=None, help="budget (default: the entry's n_timesteps)"
    )
    parser.add_argument("--config", default=None, help="YAML file[:entry] (default: zoo_configs/<algo>.yml)")
    parser.add_argument(
        "--out", default=None, help="run folder (default: runs/<view>-<algo>-<obs>-seed<seed>)"
    )
    parser.add_argument("--overwrite", action="store_true", help="replace the run that --out holds")
    parser.add_argument(
        "--resume",
        default=None,
        metavar="RUN_DIR",
        help="continue a run from its checkpoint, with its own setup; takes --total-timesteps (a new "
        "budget), --no-stop and --no-progress-bar",
    )
    parser.add_argument("--no-stop", action="store_true", help="keep training after solving")
    parser.add_argument("--phase-steps", type=int, help="independent view: steps per phase (default 2000)")
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    if args.resume is not None:
        given = [f"--{k.replace('_', '-')}" for k in RESUME_FLAGS if getattr(args, k) is not None]
        given += ["--overwrite"] if args.overwrite else []
        if given:
            parser.error(
                f"--resume continues {args.resume} with its own setup (run.yml): {', '.join(given)} "
                "cannot be given; it takes --total-timesteps (a new budget), --no-stop and --no-progress-bar"
            )
        setup = Setup(total_timesteps=args.total_timesteps, stop_on_solved=not args.no_stop)
    else:
        defaults = Setup()
        setup = Setup(
            args.view or defaults.view,
            args.algo or defaults.algo,
            args.obs or defaults.obs,
            defaults.seed if args.seed is None else args.seed,
            args.config,
            args.total_timesteps,
            not args.no_stop,
            defaults.phase_steps if args.phase_steps is None else args.phase_steps,
        )
    try:
        summary = train(
            setup, args.out, args.resume, progress_bar=not args.no_progress_bar, overwrite=args.overwrite
        )
    except ValueError as e:
        sys.exit(f"error: {e}")
    except KeyboardInterrupt as e:  # stopped and saved (a second signal: stopped at once)
        sys.exit(128 + getattr(e, "signum", signal.SIGINT))
    print(json.dumps(summary))


if __name__ == "__main__":
    main()
