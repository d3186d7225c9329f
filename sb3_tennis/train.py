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

from sb3_tennis import views
from sb3_tennis.config import Hyperparams, read_entry, resolve
from sb3_tennis.core import CourtSettings
from sb3_tennis.run import Run, machine
from sb3_tennis.score import ScoreTracker

VIEWS = tuple(views.REGISTRY)
OBS = views.OBS
ENV_IDS = {name: view.env_id for name, view in views.REGISTRY.items()}
DEFAULT_VIEW, DEFAULT_ALGO = views.DEFAULT, "ddpg"  # make train: the measured best (docs/benchmark.md)
CHECKPOINT_EVERY = 20_000  # model timesteps between checkpoints
LEARNER_SEEDS = 1000  # learner i's model and courts: seed + 1000 i (court j of it + j)
MAX_SEED = 2**31 - 1  # so a run's seeds stay under SB3's 2**32


def check_seed(seed: int, label: str = "seed") -> None:
    """A run's seed, refused outside 0..MAX_SEED with ``label`` (the flag or key) named."""
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f"{label} {seed}: expected an integer from 0 to {MAX_SEED}")


RESUME_FIELDS = ("total_timesteps", "stop_on_solved", "max_episodes", "max_seconds")  # a resume takes these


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
    max_episodes: int | None = None  # stop after this many episodes (in all, over resumes)
    max_seconds: float | None = None  # stop after this much wall-clock training (in all, over resumes)

    def check(self) -> None:
        view = views.get(self.view)
        choices = {"algo": (self.algo, tuple(algorithms())), "obs": (self.obs, OBS)}
        for name, (value, accepted) in choices.items():
            if value not in accepted:
                raise ValueError(f"unknown {name} {value!r}; expected one of {list(accepted)}")
        numbers = {"seed": (self.seed, 0, MAX_SEED), "total_timesteps": (self.total_timesteps, 1, None)}
        numbers["phase_steps"] = (self.phase_steps, 1, None)
        numbers["max_episodes"] = (self.max_episodes, 1, None)
        for name, (value, low, high) in numbers.items():
            whole = not isinstance(value, bool) and isinstance(value, int)
            if value is not None and not (whole and low <= value and (high is None or value <= high)):
                expected = f">= {low}" if high is None else f"from {low} to {high}"
                raise ValueError(f"{name} {value!r}: expected an integer {expected}")
        seconds = self.max_seconds
        number = isinstance(seconds, (int, float)) and not isinstance(seconds, bool)
        if seconds is not None and not (number and seconds >= 0):
            raise ValueError(f"max_seconds {seconds!r}: expected a number >= 0")
        view.check(self.obs)
        if self.phase_steps != Setup.phase_steps and self.view != "independent":
            raise ValueError(
                f"phase_steps {self.phase_steps}: the independent view's phases; "
                f"the {self.view} view has none"
            )
        if self.algo == "maddpg" and view.n_actions != 4:
            raise ValueError(f"maddpg trains on the joint view (it needs its agent split), not {self.view!r}")

    def entry(self) -> tuple[str, dict[str, Any]]:
        spec = self.config or str(zoo_config_path(self.algo))
        return read_entry(spec, views.get(self.view).env_id)


def make_env(view: str, obs: str, hp: Hyperparams, seed: int, side: str | None = None):
    """The SB3 VecEnv of a view, seeded (``side``: which learner of a two-model view, by racket)."""
    v = views.get(view)
    model = views.PLAYERS.index(side) if side is not None and v.models > 1 else 0
    kwargs = dict(hp.env_kwargs)
    if side is not None and v.models == 1:
        kwargs["side"] = side
    return v.build(obs, kwargs, seed, hp.n_envs, hp.env_wrappers, model)


def court_settings(hp: Hyperparams) -> CourtSettings:
    """The court a run trains on (and is evaluated, filmed and resumed on): its entry's env_kwargs."""
    return CourtSettings.of(hp.env_kwargs)


class CheckpointEvery(BaseCallback):
    """A callback that calls ``save()`` every ``every`` timesteps of its model, at the end of a
    rollout: SB3 has then stored the rollout's transitions and every callback has seen its steps (in
    ``on_step`` the step's transition is not in the buffer yet), so buffer, counters and scores agree."""

    def __init__(self, save: Callable[[], None], every: int) -> None:
        super().__init__()
        self.save, self.every = save, every
        self._last: int | None = None

    def _on_step(self) -> bool:
        if self._last is None:
            self._last = self.num_timesteps
        return True

    def _on_rollout_end(self) -> None:
        if self._last is not None and self.num_timesteps - self._last >= self.every:
            self._last = self.num_timesteps
            self.save()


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
    for name in ("total_timesteps", "max_episodes", "max_seconds"):
        if getattr(setup, name) is not None:
            setattr(recorded, name, getattr(setup, name))
    recorded.stop_on_solved = recorded.stop_on_solved and setup.stop_on_solved
    return recorded, doc["hyperparams"]


class StopAtCaps(BaseCallback):
    """Ends training once ``max_episodes`` episodes are played or ``max_seconds`` of wall-clock are
    spent (in all, over resumes), as the score callback counts them."""

    def __init__(self, score_cb: Any, max_episodes: int | None, max_seconds: float | None) -> None:
        super().__init__()
        self.score_cb, self.max_episodes, self.max_seconds = score_cb, max_episodes, max_seconds
        self.reached: str | None = None

    def _on_step(self) -> bool:
        if self.max_episodes is not None and self.score_cb.tracker.episodes >= self.max_episodes:
            self.reached = "max_episodes"
        elif self.max_seconds is not None and self.score_cb.wall_clock() >= self.max_seconds:
            self.reached = "max_seconds"
        return self.reached is None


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
    They see the whole training, also on the independent view: one ``learn()``, ``num_timesteps``
    summed over its two learners.

    A new run refuses a folder that holds a run, unless ``overwrite`` (which replaces it). A resumed
    run trains its own setup (run.yml) from its checkpoint, with ``setup.total_timesteps``,
    ``max_episodes`` and ``max_seconds`` as the new budget and caps if given, and on past the solve if
    ``setup.stop_on_solved`` is False; the other fields of ``setup`` must be left at their defaults.

    Every bad name, key, value or folder is refused before any training starts. On Ctrl-C or SIGTERM,
    training stops at its next step, the checkpoint and the models are saved there, and
    :class:`Interrupted` is raised. Returns the run's summary (also written to its summary.json):
    solved_at (episode), episodes, env_steps, timesteps, gradient_steps, wall_clock, best_mean,
    stopped_by, run folder, machine (:func:`sb3_tennis.run.machine`).
    """
    import torch as th
    from stable_baselines3.common.callbacks import CallbackList

    from sb3_tennis.callbacks import TennisScoreCallback, UpdatesPerEpisodeCallback
    from sb3_tennis.learners import IndependentLearners, check_phase_steps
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
    view = views.get(setup.view)
    algo_class = algorithms()[setup.algo]
    hp = resolve(entry, algo_class, n_actions=view.n_actions)
    court_settings(hp)  # a bad max_cycles or observe_ball_velocity, before anything is written
    if resume is None:
        run.refuse_if_taken(overwrite)
    total = int(setup.total_timesteps if setup.total_timesteps is not None else hp.n_timesteps or 1_000_000)
    th.set_num_threads(1)  # small networks: one thread is fastest on a 2-core machine

    freq = hp.algo_kwargs.get("train_freq", 1)
    model_callbacks = []  # per model: the entry's callbacks (they act on their model)
    for _ in range(view.models):
        own = build_callbacks(hp)
        selfplay = any(isinstance(c, SelfPlayCallback) for c in own)
        if selfplay and setup.view != "selfplay":
            raise ValueError(
                f"SelfPlayCallback plays the self-play view's opponents; the {setup.view} view has none"
            )
        if setup.view == "selfplay" and not selfplay:
            own.append(SelfPlayCallback(every=10_000))
        if any(isinstance(c, UpdatesPerEpisodeCallback) for c in own) and not isinstance(freq, int):
            if freq[1] != "step":  # SB3's (n, "episode") form
                raise ValueError(f"UpdatesPerEpisodeCallback needs train_freq in steps; the entry has {freq}")
        model_callbacks.append(own)
    seeds = [setup.seed + LEARNER_SEEDS * i for i in range(view.models)]  # a learner's model and court
    envs = [
        view.build(setup.obs, hp.env_kwargs, seeds[i], hp.n_envs, hp.env_wrappers, model=i)
        for i in range(view.models)
    ]
    check_train_freq(freq, envs[0].num_envs, setup.view)
    if view.models > 1:
        check_phase_steps(setup.phase_steps, freq, envs[0].num_envs)
    models = []
    for i, env in enumerate(envs if resume is None else []):  # a resumed run's come from its checkpoint
        kwargs = copy.deepcopy(hp.algo_kwargs)
        try:
            models.append(
                algo_class(
                    hp.policy,
                    env,
                    seed=seeds[i],  # SB3 seeds the env with it again: the same seeds as above
                    tensorboard_log=str(run.tb),
                    device="cpu",
                    verbose=0,
                    **kwargs,
                )
            )
        except (TypeError, ValueError) as e:
            raise ValueError(f"bad hyperparameters for {setup.algo}: {e}") from e

    with run.claimed():  # from its first write on, no other process trains this folder
        if resume is not None:
            models, state = run.load_checkpoint(algo_class, envs)
            tracker = ScoreTracker()
            for score in run.restore_scores(state):
                tracker.add(score)
            run.write_setup({**run.read(), "setup": vars(setup)})  # the new budget, caps and stop rule
            score_cb = TennisScoreCallback(
                setup.stop_on_solved,
                csv_path=run.scores_csv,
                tracker=tracker,
                time_offset=state["wall_clock"],
                env_steps=state["env_steps"],
            )
        else:
            run.refuse_if_taken(overwrite)  # again: another process may have taken it meanwhile
            if overwrite:
                run.clear()
            court = court_settings(hp).kwargs()
            run.write_setup({"setup": vars(setup), "entry": entry_name, "hyperparams": entry, "court": court})
            score_cb = TennisScoreCallback(setup.stop_on_solved, csv_path=run.scores_csv)
        score_cb.verbose = verbose
        caps = StopAtCaps(score_cb, setup.max_episodes, setup.max_seconds)
        if len(models) == 1:
            learner: Any = models[0]
            own_callbacks = model_callbacks[0]
        else:
            learner = IndependentLearners(models, setup.phase_steps, model_callbacks)
            own_callbacks = []
        gradient_steps = lambda: sum(int(m._n_updates) for m in models)  # noqa: E731

        def counters() -> dict[str, Any]:
            return {
                "env_steps": score_cb.env_steps,
                "episodes": score_cb.tracker.episodes,
                "wall_clock": score_cb.wall_clock(),
                "gradient_steps": gradient_steps(),
            }

        def checkpoint() -> None:
            score_cb.flush()
            run.save_checkpoint(models, counters())

        def finish() -> None:
            """The checkpoint and the models where training stopped, and the learning curve."""
            score_cb.close()  # scores.csv, also when learn() raised (SB3 then skips on_training_end)
            checkpoint()
            run.save_models(models)
            if run.scores_csv.exists():
                from sb3_tennis.plot import plot_scores

                title = f"{setup.view} view, {setup.algo.upper()}, seed {setup.seed}"
                plot_scores(run.scores_csv, run.scores_png, title)

        if resume is None:
            checkpoint()
        elif learner.num_timesteps >= total and verbose:
            print(
                f"{run.dir} is at {learner.num_timesteps} timesteps, its budget {total} in all: nothing to "
                "train (give a larger --total-timesteps to go on)",
                file=sys.stderr,
            )
        start = time.perf_counter()
        run_callbacks = [score_cb, StopOnSignal(), caps, CheckpointEvery(checkpoint, CHECKPOINT_EVERY)]
        with stop_signals() as stop:
            try:
                learner.learn(
                    max(total - learner.num_timesteps, 0),
                    callback=CallbackList([*run_callbacks, *own_callbacks, *(callbacks or [])]),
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
            stopped = stop.signum  # a signal during finish() comes after the training it would stop
            finish()
            if stopped is not None:
                if verbose:
                    print(
                        f"{signal.Signals(stopped).name}: stopped at {learner.num_timesteps} "
                        f"timesteps; checkpoint and models saved in {run.dir}. Continue: python -m "
                        f"sb3_tennis.train --resume {run.dir}",
                        file=sys.stderr,
                    )
                raise Interrupted(stopped)
        t = score_cb.tracker
        stopped_by = "solved" if setup.stop_on_solved and t.solved else caps.reached
        summary = {
            "run": str(run.dir),
            "view": setup.view,
            "algo": setup.algo,
            "obs": setup.obs,
            "seed": setup.seed,
            "solved_at": t.solved_at,
            "episodes": t.episodes,
            "env_steps": score_cb.env_steps,
            "timesteps": int(learner.num_timesteps),
            "gradient_steps": gradient_steps(),
            "wall_clock": round(score_cb.wall_clock(), 1),
            "this_session_s": round(time.perf_counter() - start, 1),
            "best_mean": None if t.best_mean == float("-inf") else round(t.best_mean, 4),
            "stopped_by": stopped_by or ("budget" if learner.num_timesteps >= total else "callback"),
            "machine": machine(),
        }
        run.write_summary(summary)
        return summary


def check_train_freq(freq: Any, rows: int, view: str) -> None:
    """Refuse SB3's per-episode ``train_freq`` (``[n, "episode"]``) on a VecEnv of several rows,
    which SB3 would refuse with an assertion once training starts."""
    if not isinstance(freq, int) and freq[1] == "episode" and rows > 1:
        raise ValueError(
            f"train_freq {list(freq)}: SB3 trains per episode on one env only, and the {view} view "
            f"runs {rows} rows here; give train_freq in steps"
        )


RESUME_FLAGS = ("view", "algo", "obs", "seed", "config", "out", "phase_steps")  # refused with --resume
RESUME_TAKES = (
    "--total-timesteps (a new budget), --max-episodes, --max-seconds, --no-stop and --no-progress-bar"
)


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
        help=f"continue a run from its checkpoint, with its own setup; takes {RESUME_TAKES}",
    )
    parser.add_argument("--no-stop", action="store_true", help="keep training after solving")
    parser.add_argument("--phase-steps", type=int, help="independent view: steps per phase (default 2000)")
    parser.add_argument("--max-episodes", type=int, default=None, help="stop after this many episodes")
    parser.add_argument(
        "--max-seconds", type=float, default=None, help="stop after this many seconds of training"
    )
    parser.add_argument("--no-progress-bar", action="store_true")
    args = parser.parse_args(argv)
    if args.resume is not None:
        given = [f"--{k.replace('_', '-')}" for k in RESUME_FLAGS if getattr(args, k) is not None]
        given += ["--overwrite"] if args.overwrite else []
        if given:
            parser.error(
                f"--resume continues {args.resume} with its own setup (run.yml): {', '.join(given)} "
                f"cannot be given; it takes {RESUME_TAKES}"
            )
        setup = Setup(
            total_timesteps=args.total_timesteps,
            stop_on_solved=not args.no_stop,
            max_episodes=args.max_episodes,
            max_seconds=args.max_seconds,
        )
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
            args.max_episodes,
            args.max_seconds,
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
