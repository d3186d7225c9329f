"""Optuna studies over a Tennis setup's hyperparameters (``python tune.py``).

    python tune.py --view shared --algo td3                      # 10 trials, 5 seeds of 100k timesteps
    python tune.py --view shared --algo td3 --n-trials 20        # again: 20 more trials, same study
    python tune.py --view joint --algo ddpg --n-timesteps 50000 --export joint-ddpg.yml
    python tune.py --storage postgresql://user:pw@db-host/optuna --study-name tennis-td3   # every worker
    python tune.py --study-name shared-td3-local-100000 --n-trials 0 --export shared-td3.yml  # export only
    python tune.py --view shared --algo ddpg --space entry      # around the zoo entry, which runs first

Every trial is a run of the training command (``sb3_tennis.train.train``) on a zoo entry: the
project's own entry for the view (``zoo_configs/<algo>.yml``) with the sampled hyperparameters
put in, written to ``<study folder>/trials/<number>.yml`` (its runs' scores to
``<number>-seed<S>.csv``). Every trial trains ``--seeds-per-trial`` runs (5 for a new study; a
study keeps its own), seeds ``--seed``, ``--seed`` + 1, ...: trials differ by their
hyperparameters only, and one lucky seed does not win.
Each run (seed) trains for ``--n-timesteps`` model timesteps (SB3's ``num_timesteps``, as
``--total-timesteps`` of the training command; on the independent view, both learners' together,
so give it a budget well above 2 x its 2,000-step phases), or ``--max-minutes`` of training,
and stops early once solved.

Objective (minimised): the court steps to solve (the trailing 100-episode mean reaching 0.5), the
mean over the trial's seeds. A seed that does not solve within the budget costs more than any that
does: ``B * (2 - best / 0.5)``, ``B`` the budget in court steps (``--n-timesteps`` over the rows
of a court step: 2 on the shared view, else 1) and ``best`` its best trailing mean (clipped to
[0, 0.5]); so among unsolved trials, the one that got closer ranks higher. The trial reports to
the pruner ``--reports-per-seed`` times a seed (default 4 for a new study; a study keeps its own),
at each fraction of a seed's budget (or of its ``--max-minutes``, whichever comes first): the mean
over all its seeds, a finished seed at its cost, the seed in progress at what it would cost if it
stopped there unsolved and a seed not yet started at the most a seed can cost (``2 B``). These
values only fall, and the last is the objective. A seed that stops early (solved, or at its
wall-clock cap) makes its remaining reports at its end. With one report a seed (a study made before
the option) the trial reports the mean of its finished seeds after each. The pruner may stop the
trial at a report; a run whose actions, scores or weights become NaN is pruned too.

Storage: by default the Optuna journal file ``studies/journal.log`` (no server; several local
processes may share it; it has no heartbeats, so a worker starting on it fails and queues again the
RUNNING trials of this machine's worker processes that are gone, and those no worker named within
``UNMARKED_AFTER`` seconds of their start; Ctrl-C and SIGTERM requeue the trial they cut
short). ``sqlite:///FILE``, ``postgresql://...`` or ``mysql://...`` use Optuna's RDB storage
with heartbeats: a worker killed mid-trial has its trial marked FAIL once its heartbeat is older
than ``--grace-period`` and a copy of the trial (same parameters) is queued for the next worker.
Running the same command on many machines against one database makes them one study; each worker
runs ``--n-trials`` trials.
"""

from __future__ import annotations

import argparse
import inspect
import json
import math
import os
import shutil
import signal
import sys
import tempfile
import time
import warnings
from collections.abc import Callable
from dataclasses import asdict, dataclass, fields, replace
from pathlib import Path
from typing import Any

import numpy as np
import optuna
import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import views
from sb3_tennis.callbacks import UPDATE_CALLBACKS, ActionNoiseCallback, callback_items, callback_name
from sb3_tennis.run import Run, check_output
from sb3_tennis.score import SOLVED_MEAN, ScoreTracker
from sb3_tennis.storages import (
    MAX_RETRY,
    fail_dead_workers,
    heartbeat_enabled,
    mark_worker,
    open_storage,
    requeued,
    retry_trial,
    shown_storage,
    storage_file,
    wait_for_user_attr,
    worker_name,
)
from sb3_tennis.train import (
    ENV_IDS,
    MAX_SEED,
    OBS,
    VIEWS,
    Interrupted,
    Setup,
    algorithms,
    stop_signals,
    zoo_config_path,
)

OBJECTIVE = "court-steps-to-solve-v1"  # stored with the study: the objective's definition, versioned
SEEDS_PER_TRIAL = 5  # a new study's runs per trial (a study keeps its own)
SETUP_WAIT = 5.0  # seconds a worker joining a study without a setup waits for its creator's
REPORTS_PER_SEED = 4  # a new study's reports to the pruner per seed of a trial (an older study's: 1)
DEFAULT_STORAGE = "studies/journal.log"
NOISE_CALLBACK = "sb3_tennis.callbacks.ActionNoiseCallback"

# --- search spaces -----------------------------------------------------------------------------
# One function per algorithm: trial -> the entry keys to put into the view's zoo entry. The keys
# are rl_zoo3's and the algorithm's constructor arguments, so the entry of the best trial is a zoo
# entry as it is. Noise goes through ActionNoiseCallback (Gaussian OU at dt = 1, the course's
# process or Gaussian noise), as in zoo_configs.

NET_ARCHS = {"small": [64, 64], "medium": [128, 128], "big": [256, 256], "funnel": [256, 128]}


def _parallel_params(trial: optuna.Trial, view: str) -> tuple[dict[str, Any], int]:
    """Courts per VecEnv (shared view) or envs per VecEnv (the gym views), and the VecEnv's rows."""
    if views.get(view).vec_env:
        n_courts = trial.suggest_categorical("n_courts", [1, 2, 4, 8])
        return {"env_kwargs": {"n_courts": n_courts}}, 2 * n_courts
    n_envs = trial.suggest_categorical("n_envs", [1, 2, 4, 8])
    return {"n_envs": n_envs}, n_envs


NOISE_TYPES = ["ornstein-uhlenbeck", "course-ou", "normal"]
NETWORKS = ["mlp", "course-batch", "course-layer", "course-none"]  # MlpPolicy, or CoursePolicy's norm


def _network_params(trial: optuna.Trial, net_arch: list[int]) -> dict[str, Any]:
    """SB3's MlpPolicy or the course-style CoursePolicy with BatchNorm, LayerNorm or no norm."""
    network = trial.suggest_categorical("network", NETWORKS)
    if network == "mlp":
        return {"policy": "MlpPolicy", "policy_kwargs": f"dict(net_arch={net_arch})"}
    norm = {"course-batch": "'batch'", "course-layer": "'layer'", "course-none": "None"}[network]
    return {"policy": "CoursePolicy", "policy_kwargs": f"dict(net_arch={net_arch}, norm={norm})"}


def _off_policy_params(trial: optuna.Trial, view: str) -> dict[str, Any]:
    """What DDPG, TD3 and their relatives share: rl_zoo3's DDPG/TD3 space, plus the VecEnv width."""
    params, rows = _parallel_params(trial, view)
    train_freq = trial.suggest_categorical("train_freq", [1, 2, 4, 8, 16])
    # gradient steps per transition collected (rl_zoo3 ties gradient_steps to train_freq: 1 per
    # env step); here per row, so that it means the same for every VecEnv width
    updates = trial.suggest_categorical("updates_per_transition", [0.125, 0.25, 0.5, 1.0, 2.0, 4.0])
    # or a budget per episode (the default's UpdatesPerEpisodeCallback), which overrides the above
    per_episode = trial.suggest_categorical("updates_per_episode", [0, 100, 200, 400])
    noise_type = trial.suggest_categorical("noise_type", NOISE_TYPES)
    noise_std = trial.suggest_float("noise_std", 0.05, 0.5)
    net_arch = trial.suggest_categorical("net_arch", list(NET_ARCHS))
    params.update(
        learning_rate=trial.suggest_float("learning_rate", 1e-5, 3e-3, log=True),
        tau=trial.suggest_float("tau", 1e-3, 0.08, log=True),
        gamma=1.0 - trial.suggest_float("one_minus_gamma", 1e-4, 0.03, log=True),
        batch_size=trial.suggest_categorical("batch_size", [64, 128, 256, 512]),
        buffer_size=trial.suggest_categorical("buffer_size", [10_000, 100_000, 1_000_000]),
        train_freq=train_freq,
        gradient_steps=max(1, round(updates * train_freq * rows)),
        policy_kwargs=f"dict(net_arch={NET_ARCHS[net_arch]})",
        callback=[{NOISE_CALLBACK: {"noise_type": noise_type, "sigma": noise_std, "theta": 0.15, "dt": 1.0}}],
    )
    if per_episode:
        params["callback"].append(per_episode_callback(per_episode))
    return params


def per_episode_callback(updates: int) -> dict[str, Any]:
    """The ``callback:`` item of a budget of ``updates`` gradient steps per episode."""
    return {UPDATE_CALLBACKS[0]: {"updates": updates, "max_per_step": 32}}


def _td3_refinements(trial: optuna.Trial) -> dict[str, Any]:
    """TD3's delayed actor updates and target policy smoothing."""
    return {
        "policy_delay": trial.suggest_int("policy_delay", 1, 3),
        "target_policy_noise": trial.suggest_float("target_policy_noise", 0.05, 0.5),
    }


def _sb3_params(trial: optuna.Trial, view: str) -> dict[str, Any]:
    """SB3's DDPG and TD3: the shared space, the network kind and n-step returns."""
    params = _off_policy_params(trial, view)
    params.update(_network_params(trial, NET_ARCHS[trial.params["net_arch"]]))
    params["n_steps"] = trial.suggest_categorical("n_steps", [1, 3])
    return params


def sample_ddpg_params(trial: optuna.Trial, view: str) -> dict[str, Any]:
    return _sb3_params(trial, view)


def sample_td3_params(trial: optuna.Trial, view: str) -> dict[str, Any]:
    return {**_sb3_params(trial, view), **_td3_refinements(trial)}


def sample_maddpg_params(trial: optuna.Trial, view: str) -> dict[str, Any]:
    """MADDPG (joint view only) with its MATD3 flags: twin critics, target smoothing (0: none),
    delayed actors; one actor for both rackets or one each; n-step returns."""
    return {
        **_off_policy_params(trial, view),
        "n_steps": trial.suggest_categorical("n_steps", [1, 3]),
        "share_actor": trial.suggest_categorical("share_actor", [True, False]),
        "twin_critics": trial.suggest_categorical("twin_critics", [True, False]),
        "target_policy_noise": trial.suggest_float("target_policy_noise", 0.0, 0.5),
        "policy_delay": trial.suggest_int("policy_delay", 1, 3),
    }


SAMPLE_PARAMS: dict[str, Callable[[optuna.Trial, str], dict[str, Any]]] = {
    "ddpg": sample_ddpg_params,
    "td3": sample_td3_params,
    "maddpg": sample_maddpg_params,
}

# ``--space entry``: the levers of the view's own zoo entry, around its values; everything else as
# the entry has it. A narrow space for a small study, whose first trial is the entry as it is.
ENTRY_SPACE: dict[str, tuple[float, float] | list[Any]] = {
    "learning_rate": (5e-5, 2e-3),  # log scale
    "tau": (1e-3, 3e-2),  # log scale
    "noise_sigma": (0.03, 0.3),  # the sigma of the entry's ActionNoiseCallback
    "batch_size": [64, 128, 256],
    "updates_per_episode": [0, 50, 100, 200, 400],  # UpdatesPerEpisodeCallback; 0: none
    "norm": ["batch", "layer", None],  # course-style networks only (policy_kwargs norm)
    "n_steps": [1, 3],
}
SPACES = ("wide", "entry")


def _entry_policy_kwargs(entry: dict[str, Any]) -> dict[str, Any]:
    from sb3_tennis.config import parse_expression

    kwargs = entry.get("policy_kwargs") or {}
    return dict(parse_expression(kwargs) if isinstance(kwargs, str) else kwargs)


def expression(value: Any) -> str:
    """``value`` as an rl-zoo expression that ``parse_expression`` reads back: a class (a torch
    activation, as ``activation_fn=nn.Tanh`` gives) as ``nn.<Name>``."""
    return f"nn.{value.__name__}" if isinstance(value, type) else repr(value)


def _entry_callback(entry: dict[str, Any], name: str) -> tuple[str, dict[str, Any]] | None:
    """The first item of the entry's ``callback:`` list that names ``name``: (as written, kwargs)."""
    for item in callback_items(entry.get("callback")):
        if callback_name(item) == name:
            if isinstance(item, str):  # a class name alone: its defaults
                return item, {}
            ((written, kwargs),) = item.items()
            return written, dict(kwargs or {})
    return None


def noise_default(name: str) -> Any:
    """The default of an ``ActionNoiseCallback`` argument (an entry that leaves it out has it)."""
    return inspect.signature(ActionNoiseCallback).parameters[name].default


def entry_values(entry: dict[str, Any], algo: str) -> dict[str, Any]:
    """The entry's own values of the ``--space entry`` parameters (its baseline trial's params).
    Raises TuneError naming a value outside the space, or a lever the entry lacks."""
    import inspect

    def default(key: str) -> Any:  # the algorithm's own default, for a key the entry leaves out
        return entry.get(key, inspect.signature(algorithms()[algo]).parameters[key].default)

    noise = _entry_callback(entry, NOISE_CALLBACK)
    if noise is None:
        raise TuneError(f"--space entry: the entry has no {NOISE_CALLBACK} (its sigma is searched)")
    for other in UPDATE_CALLBACKS[1:]:
        if _entry_callback(entry, other) is not None:
            raise TuneError(
                f"--space entry: the entry's {other} is not in the space, which searches the "
                f"updates of {UPDATE_CALLBACKS[0]} (0: none)"
            )
    updates = _entry_callback(entry, UPDATE_CALLBACKS[0])
    values: dict[str, Any] = {
        "learning_rate": default("learning_rate"),
        "tau": default("tau"),
        "noise_sigma": noise[1].get("sigma", noise_default("sigma")),
        "batch_size": default("batch_size"),
        "updates_per_episode": updates[1].get("updates") if updates else 0,
    }
    if "norm" in (policy_kwargs := _entry_policy_kwargs(entry)):
        values["norm"] = policy_kwargs["norm"]
    values["n_steps"] = entry.get("n_steps", 1)
    for key, value in values.items():
        space = ENTRY_SPACE[key]
        if isinstance(space, tuple):  # a range: a number (YAML may give "1e-3" as a string)
            try:
                values[key] = value = float(value)
            except (TypeError, ValueError):
                raise TuneError(
                    f"--space entry: the entry's {key} {value!r} is not a number; the space searches "
                    f"numbers in {space!r}"
                ) from None
        inside = value in space if isinstance(space, list) else space[0] <= value <= space[1]
        if not inside:
            raise TuneError(f"--space entry: the entry's {key} {value!r} is outside the space {space!r}")
    return values


def sample_entry_params(trial: optuna.Trial, entry: dict[str, Any], algo: str) -> dict[str, Any]:
    """``--space entry``: the entry's learning rate, tau, noise sigma, batch size, updates per
    episode, normalisation and n-step returns, sampled around it (``ENTRY_SPACE``)."""
    own = entry_values(entry, algo)
    space = ENTRY_SPACE
    params: dict[str, Any] = {
        "learning_rate": trial.suggest_float("learning_rate", *space["learning_rate"], log=True),
        "tau": trial.suggest_float("tau", *space["tau"], log=True),
        "batch_size": trial.suggest_categorical("batch_size", space["batch_size"]),
    }
    sigma = trial.suggest_float("noise_sigma", *space["noise_sigma"])
    updates = trial.suggest_categorical("updates_per_episode", space["updates_per_episode"])
    name, kwargs = _entry_callback(entry, NOISE_CALLBACK) or (NOISE_CALLBACK, {})  # entry_values checked it
    params["callback"] = [{name: {**kwargs, "sigma": sigma}}]
    if updates:  # the entry's own UpdatesPerEpisodeCallback (its max_per_step...), else a new one
        mine = _entry_callback(entry, UPDATE_CALLBACKS[0])
        params["callback"].append(
            {mine[0]: {**mine[1], "updates": updates}} if mine else per_episode_callback(updates)
        )
    if "norm" in own:
        policy_kwargs = {
            **_entry_policy_kwargs(entry),
            "norm": trial.suggest_categorical("norm", space["norm"]),
        }
        params["policy_kwargs"] = (
            "dict(" + ", ".join(f"{k}={expression(v)}" for k, v in policy_kwargs.items()) + ")"
        )
    n_steps = trial.suggest_categorical("n_steps", space["n_steps"])
    if n_steps != 1 or "n_steps" in entry:  # 1 is the algorithms' default: the entry as it is stays so
        params["n_steps"] = n_steps
    return params


def project_entry(view: str, algo: str) -> dict[str, Any] | None:
    """The view's entry in ``zoo_configs/<algo>.yml`` (None: the view has none)."""
    from sb3_tennis.config import read_entry

    try:
        _, entry = read_entry(zoo_config_path(algo), ENV_IDS[view])
    except (ValueError, FileNotFoundError):
        return None
    return json.loads(json.dumps(entry))  # a deep copy with YAML-safe types


def sample_params(trial: optuna.Trial, setup: StudySetup) -> dict[str, Any]:
    """The trial's entry keys in the study's search space."""
    if setup.space == "entry":
        return sample_entry_params(trial, setup.entry or {}, setup.algo)
    return SAMPLE_PARAMS[setup.algo](trial, setup.view)


def build_entry(
    view: str, algo: str, params: dict[str, Any], base: dict[str, Any] | None = None
) -> dict[str, Any]:
    """``base`` (default: the view's zoo entry of the project, if it has one) with ``params`` put in:
    sampled env kwargs are merged, the noise callback is replaced, the update schedules are dropped
    (the trial samples ``gradient_steps``), other callbacks (self-play) are kept."""
    base = base if base is not None else project_entry(view, algo)
    entry = json.loads(json.dumps(base)) if base else {"n_timesteps": 2_000_000, "policy": "MlpPolicy"}
    params = json.loads(json.dumps(params))
    if "env_kwargs" in params:
        entry["env_kwargs"] = {**(entry.get("env_kwargs") or {}), **params.pop("env_kwargs")}
    if "callback" in params:
        dropped = (NOISE_CALLBACK, *UPDATE_CALLBACKS)
        kept = [c for c in callback_items(entry.get("callback")) if callback_name(c) not in dropped]
        entry["callback"] = params.pop("callback") + kept
    entry.update(params)
    if isinstance(entry.get("n_timesteps"), float) and entry["n_timesteps"].is_integer():
        entry["n_timesteps"] = int(entry["n_timesteps"])  # YAML's !!float 2e6
    return entry


# --- the objective, measured while training -----------------------------------------------------


class Diverged(optuna.TrialPruned):
    """A run whose actions, scores or weights became NaN or infinite: a pruned trial."""


class TrialProgress:
    """One run of a trial as its training goes: the episodes' scores, the timesteps, the model
    (for the check of its weights). ``on_checkpoint(j, tracker)`` is called when the run, unsolved,
    reaches the timesteps or the training seconds of the ``j``-th of ``checkpoints`` (``passed`` of
    them so far)."""

    def __init__(
        self,
        checkpoints: tuple[tuple[int, float], ...] = (),
        on_checkpoint: Callable[[int, ScoreTracker], None] | None = None,
    ) -> None:
        self.tracker = ScoreTracker()
        self.timesteps = 0
        self.model: Any = None
        self.checkpoints, self.on_checkpoint, self.passed = checkpoints, on_checkpoint, 0

    def reached(self, seconds: float) -> bool:
        """Whether the next checkpoint is reached, ``seconds`` into training (never once solved:
        the seed's end reports it)."""
        if self.tracker.solved or self.passed == len(self.checkpoints):
            return False
        timesteps, at = self.checkpoints[self.passed]
        return self.timesteps >= timesteps or seconds >= at

    def check_weights(self) -> None:
        if self.model is None:
            return
        for name, param in self.model.policy.named_parameters():
            if not bool(param.detach().isfinite().all()):
                raise Diverged(f"diverged: non-finite weights in {name}")


class TrialReportCallback(BaseCallback):
    """tune.py's own callback, given to the training command with ``train(callbacks=...)``: feeds
    the trial's :class:`TrialProgress` from the episodes' Tennis scores (``info["episode_score"]``,
    as :class:`~sb3_tennis.callbacks.TennisScoreCallback` reads them), which reports to Optuna."""

    def __init__(self, progress: TrialProgress, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.progress = progress
        self.start = time.perf_counter()

    def _on_training_start(self) -> None:
        self.start = time.perf_counter()

    def update_locals(self, locals_: dict[str, Any]) -> None:
        """The step's actions and episode scores, checked before any callback's step: the training
        command's score callback, first, would refuse a non-finite score with an error."""
        super().update_locals(locals_)
        actions = locals_.get("actions")
        if actions is not None and not np.isfinite(actions).all():
            raise Diverged("diverged: non-finite actions")
        for info in locals_.get("infos", ()):
            if "episode_score" in info and not math.isfinite(score := float(info["episode_score"])):
                raise Diverged(f"diverged: episode score {score}")

    def _on_step(self) -> bool:
        p = self.progress
        p.model = self.model
        p.timesteps += self.training_env.num_envs
        for info in self.locals.get("infos", ()):
            if "episode_score" in info:
                p.tracker.add(float(info["episode_score"]))
        while p.reached(time.perf_counter() - self.start):
            p.passed += 1
            if p.on_checkpoint is not None:
                p.on_checkpoint(p.passed, p.tracker)  # may raise optuna.TrialPruned
        return True


@dataclass(frozen=True)
class StudySetup:
    """What a study compares trials on; stored with the study and checked when it is joined."""

    view: str
    algo: str
    obs: str
    n_timesteps: int
    seeds: int | None = SEEDS_PER_TRIAL  # None: the study's own (SEEDS_PER_TRIAL for a new one)
    max_seconds: float | None = None  # of training per seed
    objective: str = OBJECTIVE
    space: str = "wide"  # SPACES: the algorithm's wide space, or the levers of the view's entry
    entry: dict[str, Any] | None = None  # the view's zoo entry as it was: searched around, or the base
    # reports to the pruner per seed (1: at its end only, as older studies; None: the study's own)
    reports_per_seed: int | None = 1
    seed: int | None = None  # every trial trains seeds seed, seed + 1, ... (None: not yet known)

    @classmethod
    def stored(cls, record: dict[str, Any]) -> StudySetup:
        """The setup a study recorded; a key it lacks (an older tune.py's study) has its default."""
        names = {f.name for f in fields(cls)}
        return cls(**{k: v for k, v in record.items() if k in names})

    def budget_court_steps(self) -> float:
        """``n_timesteps`` in court steps: the shared view steps a court with 2 rows."""
        return self.n_timesteps / (2 if views.get(self.view).vec_env else 1)

    def cost(self, solved_at_steps: int | None, best_mean: float | None) -> float:
        """One seed's part of the objective (see the module docstring)."""
        if solved_at_steps is not None:
            return float(solved_at_steps)
        best = min(max(best_mean or 0.0, 0.0), SOLVED_MEAN)
        return self.budget_court_steps() * (2.0 - best / SOLVED_MEAN)

    def checkpoints(self) -> tuple[tuple[int, float], ...]:
        """A seed's reports before its end, at ``j / reports_per_seed`` of its budget: (timesteps,
        training seconds), whichever comes first."""
        r, cap = self.reports_per_seed, self.max_seconds or math.inf
        return tuple((math.ceil(j * self.n_timesteps / r), j * cap / r) for j in range(1, r))

    def reported(self, costs: list[float]) -> float:
        """The value reported with the costs of a trial's first seeds (the last: an estimate, if the
        seed is in progress): the mean over all seeds, one not started costing the most a seed can;
        with one report a seed, the mean over ``costs``."""
        if self.reports_per_seed == 1:
            return float(np.mean(costs))
        return float(np.mean([*costs, *[self.cost(None, None)] * (self.seeds - len(costs))]))


def run_trial(trial: optuna.Trial, setup: StudySetup, seed: int, folder: Path) -> float:
    """Train the trial's entry through the training command; the objective's value."""
    mark_worker(trial)  # first: a worker killed from here on is found dead
    entry = build_entry(setup.view, setup.algo, sample_params(trial, setup), setup.entry)
    trial.set_user_attr("entry", entry)
    trials = folder / "trials"
    trials.mkdir(parents=True, exist_ok=True)
    config = trials / f"{trial.number}.yml"
    train_it = f"python -m sb3_tennis.train --view {setup.view} --algo {setup.algo} --obs {setup.obs}"
    header = f"# tune.py trial {trial.number}. Train: {train_it} --config {config}\n"
    config.write_text(header + yaml.safe_dump({ENV_IDS[setup.view]: entry}, sort_keys=False))

    def prune(why: str) -> None:
        trial.set_user_attr("pruned", why)
        raise optuna.TrialPruned(why)

    runs: list[dict[str, Any]] = []
    r = setup.reports_per_seed  # seed k's reports are steps k * r + 1 ... (k + 1) * r
    for k in range(setup.seeds):

        def within(j: int, tracker: ScoreTracker, k: int = k) -> None:
            """At j / r of seed k's budget: the seed costed as if it ended here, unsolved."""
            best = tracker.best_mean if tracker.episodes else None
            value = setup.reported([*(x["cost"] for x in runs), setup.cost(None, best)])
            trial.report(value, k * r + j)
            if trial.should_prune():
                prune(f"pruned at {j}/{r} of seed {k + 1}/{setup.seeds} (mean so far {value:,.0f})")

        progress = TrialProgress(setup.checkpoints(), within)
        scores = trials / f"{trial.number}-seed{seed + k}.csv"
        runs.append(train_seed(trial, setup, seed + k, config, scores, progress))
        trial.set_user_attr("runs", runs)
        for step in range(k * r + progress.passed + 1, (k + 1) * r + 1):  # the seed's end, and the
            trial.report(setup.reported([x["cost"] for x in runs]), step)  # reports it stopped before
        value = float(np.mean([x["cost"] for x in runs]))
        if k + 1 < setup.seeds and trial.should_prune():
            prune(f"pruned after seed {k + 1}/{setup.seeds} (mean so far {value:,.0f})")
    trial.set_user_attr("solved", sum(r["solved_at"] is not None for r in runs))
    return value


def train_seed(
    trial: optuna.Trial, setup: StudySetup, seed: int, config: Path, scores: Path, progress: TrialProgress
) -> dict[str, Any]:
    """One seed of a trial: train the entry through the training command, its ``progress`` fed as
    it goes; what the objective needs."""
    from sb3_tennis.plot import read_scores
    from sb3_tennis.train import train

    run_dir = Path(tempfile.mkdtemp(prefix=f"{trial.number}-run-", dir=scores.parent))
    try:
        summary = train(
            Setup(
                setup.view,
                setup.algo,
                setup.obs,
                seed=seed,
                config=str(config),
                total_timesteps=setup.n_timesteps,
                stop_on_solved=True,
                max_seconds=setup.max_seconds,
            ),
            out=run_dir,
            progress_bar=False,
            verbose=0,
            callbacks=[TrialReportCallback(progress)],
        )
        progress.check_weights()  # a Diverged is a TrialPruned: recorded below
    except optuna.TrialPruned as e:
        trial.set_user_attr("pruned", str(e))
        raise
    except Exception as e:
        try:
            progress.check_weights()
        except Diverged as d:  # an error of a run whose weights went NaN: pruned
            trial.set_user_attr("pruned", f"{d} ({type(e).__name__}: {e})")
            raise d from e
        trial.set_user_attr("error", f"{type(e).__name__}: {e}")
        raise
    finally:
        if (csv := Run(run_dir).scores_csv).exists():
            shutil.copy(csv, scores)
        shutil.rmtree(run_dir, ignore_errors=True)
    solved_at = summary["solved_at"]
    steps = read_scores(scores).get("steps", []) if scores.exists() else []
    at_solve = int(steps[solved_at - 1]) if solved_at and len(steps) >= solved_at else None
    return {
        "seed": seed,
        "solved_at": solved_at,
        "court_steps_to_solve": at_solve,
        "best_mean": summary["best_mean"],
        "episodes": summary["episodes"],
        "env_steps": summary["env_steps"],
        "timesteps": progress.timesteps,
        "wall_clock": summary["wall_clock"],
        "cost": setup.cost(at_solve if solved_at else None, summary["best_mean"]),
        "machine": summary["machine"],
    }


# --- samplers, pruners, the study ----------------------------------------------------------------


class TuneError(ValueError):
    """Bad input, refused before any training."""


SAMPLER_NEEDS = {"cmaes": "cmaes", "gp": "scipy", "qmc": "scipy"}  # sampler -> the package it needs
SAMPLERS = ("tpe", "random", "cmaes", "gp", "qmc")
PRUNERS = ("median", "hyperband", "none")


def make_sampler(name: str, seed: int | None, n_startup_trials: int) -> optuna.samplers.BaseSampler:
    if name not in SAMPLERS:
        raise TuneError(f"unknown sampler {name!r}; expected one of {list(SAMPLERS)}")
    if name in SAMPLER_NEEDS:
        try:
            __import__(SAMPLER_NEEDS[name])
        except ImportError as e:
            raise TuneError(
                f"sampler {name!r} needs the {SAMPLER_NEEDS[name]!r} package: pip install {e.name}"
            ) from e
    s = optuna.samplers
    return {
        "tpe": lambda: s.TPESampler(n_startup_trials=n_startup_trials, seed=seed, constant_liar=True),
        "random": lambda: s.RandomSampler(seed=seed),
        "cmaes": lambda: s.CmaEsSampler(n_startup_trials=n_startup_trials, seed=seed),
        "gp": lambda: s.GPSampler(n_startup_trials=n_startup_trials, seed=seed),
        "qmc": lambda: s.QMCSampler(seed=seed),
    }[name]()


def make_pruner(
    name: str, n_startup_trials: int, seeds: int = SEEDS_PER_TRIAL, reports_per_seed: int = 1
) -> optuna.pruners.BasePruner:
    """The pruner, on a trial's ``seeds`` x ``reports_per_seed`` reports; none before half of the
    first seed (a quarter of a seed in, most runs have scored nothing yet)."""
    check_pruner(name)
    first = max(1, math.ceil(reports_per_seed / 2))  # the first report that may prune: at half or later
    if name == "median":
        return optuna.pruners.MedianPruner(
            n_startup_trials, n_warmup_steps=first if reports_per_seed > 1 else 0
        )
    if name == "hyperband":
        steps = max(seeds * reports_per_seed, first + 1)
        return optuna.pruners.HyperbandPruner(min_resource=first, max_resource=steps, reduction_factor=2)
    return optuna.pruners.NopPruner()


def check_pruner(name: str) -> None:
    if name not in PRUNERS:
        raise TuneError(f"unknown pruner {name!r}; expected one of {list(PRUNERS)}")


def sampler_seed(seed: int) -> int:
    """The sampler's seed: ``seed`` mixed with the process id, so that workers started together
    (same --seed) do not propose the same parameters."""
    return int(np.random.SeedSequence([seed, os.getpid()]).generate_state(1)[0])


def check_last_seed(seed: int, seeds: int) -> None:
    """Refuse trials of ``seeds`` seeds from ``seed`` whose last seed would pass ``MAX_SEED``."""
    if seed + seeds - 1 > MAX_SEED:
        raise TuneError(
            f"--seed {seed} with {seeds} seeds per trial: a trial's last seed must be <= {MAX_SEED}"
        )


def open_study(
    storage: optuna.storages.BaseStorage,
    name: str,
    setup: StudySetup | None,
    sampler: optuna.samplers.BaseSampler | None = None,
) -> tuple[optuna.Study, StudySetup]:
    """Create the study, or join it; refuse one made for another setup. Returns the study and its
    setup as recorded: what ``setup`` leaves to the study (``seeds`` or ``reports_per_seed`` None:
    the study's own, ``SEEDS_PER_TRIAL`` or ``REPORTS_PER_SEED`` for a new one) and what an older
    tune.py's study did not record (its first seed: its trials'; a wide study's base entry) come
    from the setup read. ``setup`` None: a report, on the study's own setup, which writes nothing.
    An entry study (``--space entry``) whose trials include no baseline gets it queued: the entry
    as it is.

    Only the process that creates the study records its setup. One that joins a study without a
    setup and without trials waits ``SETUP_WAIT`` seconds for its creator's (a worker started at the
    same moment), and then records its own: an empty study that another program made."""
    created = False
    if setup is not None:  # a report makes no study
        try:
            study = optuna.create_study(
                storage=storage, study_name=name, direction="minimize", sampler=sampler
            )
            created = True
        except optuna.exceptions.DuplicatedStudyError:
            pass
    if not created:
        study = optuna.load_study(study_name=name, storage=storage, sampler=sampler)
    if study.direction != optuna.study.StudyDirection.MINIMIZE:
        raise TuneError(
            f"study {name!r} exists and maximises; tune.py's studies minimise: pick another --study-name"
        )
    stored = None if created else wait_for_user_attr(study, "setup", SETUP_WAIT)
    if stored is None:
        if setup is None:
            raise TuneError(
                f"--n-trials 0 reports on a study of tune.py; study {name!r} records no setup: it was not "
                "made by tune.py (or is being created now)"
            )
        if not created and study.get_trials(deepcopy=False):
            raise TuneError(
                f"study {name!r} exists, with trials, but was not made by tune.py: pick another --study-name"
            )
        own = replace(
            setup,
            seeds=setup.seeds or SEEDS_PER_TRIAL,
            reports_per_seed=setup.reports_per_seed or REPORTS_PER_SEED,
        )
        if own.seed is not None:
            try:
                check_last_seed(own.seed, own.seeds)
            except TuneError:
                if created:  # refused: nothing of it is kept
                    optuna.delete_study(study_name=name, storage=storage)
                raise
        study.set_user_attr("setup", asdict(own))
    else:
        filled = dict(stored)  # an older tune.py's study: what it did not record
        if filled.get("seed") is None:  # its trials' first seed
            filled["seed"] = trials_first_seed(study, None if setup is None else setup.seed)
        if setup is not None and filled.get("space", "wide") == "wide" and filled.get("entry") is None:
            filled["entry"] = setup.entry  # the base of its trials from now on
        own = StudySetup.stored(filled)
        if setup is not None:
            wanted = replace(
                setup,
                seeds=setup.seeds or own.seeds,
                reports_per_seed=setup.reports_per_seed or own.reports_per_seed,
            )
            if asdict(own) != asdict(wanted):
                raise TuneError(
                    f"study {name!r} exists with a different setup: "
                    f"{setup_changes(asdict(own), asdict(wanted))}; pick another --study-name"
                )
            if filled != stored:  # recorded once it is this worker's setup too
                study.set_user_attr("setup", filled)
    if setup is not None and own.space == "entry":  # its creator may have died before it queued it
        if not any(t.user_attrs.get("baseline") for t in study.get_trials(deepcopy=False)):
            baseline = entry_values(own.entry or {}, own.algo)
            study.enqueue_trial(baseline, user_attrs={"baseline": True}, skip_if_exists=True)
    return study, own


def trials_first_seed(study: optuna.Study, default: int | None) -> int | None:
    """The first seed the study's trials trained (``runs[0]["seed"]`` of its first trial with a
    run), or ``default`` if none has trained yet."""
    for trial in study.get_trials(deepcopy=False):
        if runs := trial.user_attrs.get("runs"):
            return int(runs[0]["seed"])
    return default


def setup_changes(old: dict[str, Any], new: dict[str, Any]) -> str:
    """What differs between two recorded setups; of the entries, the keys that differ."""
    shown = []
    for k, v in new.items():
        if old.get(k) == v:
            continue
        if k == "entry" and isinstance(old.get(k), dict) and isinstance(v, dict):
            keys = sorted(key for key in {*old[k], *v} if old[k].get(key) != v.get(key))
            shown.append("entry (the study's zoo entry) changed: " + ", ".join(
                f"{key} {old[k].get(key)!r} -> {v.get(key)!r}" for key in keys
            ))  # fmt: skip
        else:
            shown.append(f"{k}={old.get(k)!r} (not {v!r})")
    return ", ".join(shown)


# --- output -------------------------------------------------------------------------------------


def trial_line(trial: optuna.trial.FrozenTrial, reports_per_seed: int = 1) -> str:
    state = trial.state.name
    if trial.state == optuna.trial.TrialState.COMPLETE:
        value = f"value {trial.value:,.0f}"
    elif trial.intermediate_values:
        step = max(trial.intermediate_values)
        seeds = step / reports_per_seed
        at = f"seed {step}" if reports_per_seed == 1 else f"{seeds:g} seed{'s' * (seeds != 1)}"
        value = f"after {at}: {trial.intermediate_values[step]:,.0f}"
    else:
        value = "no value"
    seconds = trial.duration.total_seconds() if trial.duration else float("nan")
    retry = trial.system_attrs.get("failed_trial")
    note = f" (retry of trial {retry})" if retry is not None else ""
    if trial.user_attrs.get("baseline"):
        note += " (the zoo entry as it is)"
    reason = {"PRUNED": "pruned", "FAIL": "error"}.get(state)
    why = f" [{trial.user_attrs[reason]}]" if reason in trial.user_attrs else ""
    params = format_params(trial.params)
    return f"trial {trial.number} {state}{note} {value} in {seconds:.1f} s{why}; params {params}"


def format_params(params: dict[str, Any]) -> str:
    return ", ".join(f"{k}={v:.3g}" if isinstance(v, float) else f"{k}={v}" for k, v in params.items())


def best_trial(
    study: optuna.Study, trials: list[optuna.trial.FrozenTrial] | None = None
) -> optuna.trial.FrozenTrial | None:
    """The complete trial of lowest value, among ``trials`` (default: the study's now)."""
    if trials is None:
        trials = study.get_trials(deepcopy=False)
    complete = [t for t in trials if t.state == optuna.trial.TrialState.COMPLETE]
    return min(complete, key=lambda t: t.value) if complete else None


def write_plots(study: optuna.Study, folder: Path) -> list[str]:
    """Optimisation history and parameter importances as PNGs; what was written."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from optuna.visualization.matplotlib import plot_optimization_history, plot_param_importances

    folder.mkdir(parents=True, exist_ok=True)
    written = []
    n_complete = len(study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.COMPLETE,)))
    for name, plot, needs in (
        ("optimization_history.png", plot_optimization_history, 1),
        ("param_importances.png", plot_param_importances, 2),
    ):
        if n_complete < needs:
            print(f"{name}: needs {needs} complete trial(s), the study has {n_complete}")
            continue
        try:
            ax = plot(study)
            ax.figure.set_size_inches(9, 5.5)
            ax.figure.tight_layout()
            ax.figure.savefig(folder / name, dpi=100)
            plt.close(ax.figure)
            written.append(str(folder / name))
        except (ValueError, RuntimeError) as e:
            print(f"{name}: not written ({e})")
    return written


def write_summary(study: optuna.Study, setup: StudySetup, folder: Path) -> Path:
    """``trials.md``: the study's trials as a table, best first (value, solved seeds, court steps
    and wall-clock of each seed, parameters)."""
    every = study.get_trials(deepcopy=False)
    trials = [t for t in every if t.state != optuna.trial.TrialState.WAITING]
    # a trial retried (storages.retry_trial) -> the number of its copy: the last of the copy's history
    copies = {
        t.system_attrs["retry_history"][-1]: t.number for t in every if t.system_attrs.get("retry_history")
    }
    done = sorted((t for t in trials if t.state == optuna.trial.TrialState.COMPLETE), key=lambda t: t.value)
    rest = [t for t in trials if t.state != optuna.trial.TrialState.COMPLETE]
    lines = [
        f"# Study `{study.study_name}`\n\n",
        f"{setup.algo.upper()} on the {setup.view} view ({setup.obs} observations), {setup.space} space; "
        f"{setup.seeds} seeds per trial of at most {setup.n_timesteps:,} timesteps"
        + (f" and {setup.max_seconds / 60:g} training minutes" if setup.max_seconds else "")
        + f". Objective ({setup.objective}): the mean court steps to solve, an unsolved seed costing "
        f"{setup.budget_court_steps():,.0f} x (2 - best mean / 0.5). {len(done)} complete of "
        f"{len(trials)} trials.\n\n",
        "| trial | state | value | solved | court steps to solve (per seed) | wall-clock | parameters |\n",
        "|---:|---|---:|---:|---|---:|---|\n",
    ]
    for t in done + rest:
        runs = t.user_attrs.get("runs", [])
        steps = ", ".join(
            f"{r['court_steps_to_solve']:,}"
            if r["court_steps_to_solve"] is not None
            else f"- (best {r['best_mean'] or 0:.2f})"
            for r in runs
        )
        minutes = sum(r["wall_clock"] for r in runs) / 60
        value = f"{t.value:,.0f}" if t.value is not None else "-"
        name = f"{t.number} (the zoo entry)" if t.user_attrs.get("baseline") else str(t.number)
        solved = f"{sum(bool(r['solved_at']) for r in runs)}/{len(runs)}" if runs else "-"
        state = t.state.name + (f", retried as trial {copies[t.number]}" if t.number in copies else "")
        cells = [
            name,
            state,
            value,
            solved,
            steps or "-",
            f"{minutes:.1f} min" if runs else "-",
            format_params(t.params),
        ]
        lines.append("| " + " | ".join(cells) + " |\n")
    folder.mkdir(parents=True, exist_ok=True)
    path = folder / "trials.md"
    path.write_text("".join(lines))
    return path


def export_entry(study: optuna.Study, trial: optuna.trial.FrozenTrial, setup: StudySetup, path: Path) -> None:
    """The trial's hyperparameters as a zoo_configs-style file: one entry, keyed by the view's env id."""
    entry = trial.user_attrs.get("entry")
    if entry is None:  # a trial added by hand: rebuild its entry from its parameters
        entry = build_entry(
            setup.view, setup.algo, sample_params(optuna.trial.FixedTrial(trial.params), setup), setup.entry
        )
    header = (
        f"# {setup.algo.upper()} on the {setup.view} view ({setup.obs} observations), tuned by tune.py:\n"
        f"# study {study.study_name!r}, trial {trial.number} of {len(study.trials)}, "
        f"objective {trial.value:,.0f}\n"
        f"# ({setup.objective}: court steps to solve, the mean over {setup.seeds} seeds of "
        f"{setup.n_timesteps} timesteps each).\n"
        f"# Train: python -m sb3_tennis.train --view {setup.view} --algo {setup.algo} --obs {setup.obs} "
        f"--config {path}\n"
    )
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(header + yaml.safe_dump({ENV_IDS[setup.view]: entry}, sort_keys=False))


# --- command line -------------------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="tune.py", description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    p.add_argument("--view", default="shared", help=f"one of {list(VIEWS)} (default shared)")
    p.add_argument(
        "--algo",
        default="td3",
        help=f"one of {[a for a in algorithms() if a in SAMPLE_PARAMS]} (default td3)",
    )
    p.add_argument("--obs", default="local", help=f"one of {list(OBS)} (default local)")
    p.add_argument(
        "--n-trials", type=int, default=10, help="trials this process runs (default 10; 0: report only)"
    )
    p.add_argument(
        "--n-timesteps",
        type=int,
        default=100_000,
        help="budget per run (seed) of a trial, in model timesteps (default 100000)",
    )
    p.add_argument(
        "--seed",
        type=int,
        default=0,
        help="the first seed of every trial's runs; with the process id, the sampler's seed (unless "
        "--sampler-seed)",
    )
    p.add_argument(
        "--sampler-seed",
        type=int,
        default=None,
        help="the sampler's seed as it is: one worker then proposes the same trials on every run "
        "(default: --seed mixed with the process id, so that workers started together differ)",
    )
    p.add_argument(
        "--seeds-per-trial",
        type=int,
        default=None,
        help=f"runs per trial, seeds --seed, --seed+1, ... (default: the study's own; {SEEDS_PER_TRIAL} for "
        "a new study)",
    )
    p.add_argument(
        "--max-minutes", type=float, default=None, help="training minutes per run of a trial (default: none)"
    )
    p.add_argument(
        "--reports-per-seed",
        type=int,
        default=None,
        help=f"reports to the pruner per seed of a trial, at equal fractions of its budget (default: the "
        f"study's own; {REPORTS_PER_SEED} for a new study)",
    )
    p.add_argument(
        "--storage",
        default=DEFAULT_STORAGE,
        help=f"journal file path or database URL (default {DEFAULT_STORAGE})",
    )
    p.add_argument("--study-name", default=None, help="default: <view>-<algo>-<obs>-<n-timesteps> (+ -entry)")
    p.add_argument(
        "--space",
        default="wide",
        help="wide: the algorithm's search space (default); entry: the levers of the view's zoo entry "
        "around its values, the entry itself as the first trial",
    )
    p.add_argument("--sampler", default="tpe", help=f"one of {list(SAMPLERS)} (default tpe)")
    p.add_argument("--pruner", default="median", help=f"one of {list(PRUNERS)} (default median)")
    p.add_argument(
        "--n-startup-trials",
        type=int,
        default=5,
        help="trials before the sampler and the median pruner act (default 5)",
    )
    p.add_argument(
        "--export", default=None, metavar="PATH", help="write the best trial's hyperparameters as a zoo entry"
    )
    p.add_argument(
        "--out", default=None, help="the study's folder: plots, trials/ (default studies/<study-name>)"
    )
    p.add_argument(
        "--heartbeat-interval",
        type=int,
        default=30,
        help="database storages: seconds between heartbeats (default 30)",
    )
    p.add_argument(
        "--grace-period",
        type=int,
        default=None,
        help="database storages: seconds without a heartbeat before a trial is FAIL and retried "
        "(default 2 x interval; more than the interval)",
    )
    p.add_argument(
        "--max-retry",
        type=int,
        default=MAX_RETRY,
        help="retries of a trial whose worker died (a stale heartbeat on a database; a gone process of "
        "this machine on a journal) or that Ctrl-C/SIGTERM cut short (default %(default)s)",
    )
    p.add_argument("--no-progress-bar", action="store_true")
    return p  # fmt: skip


def check_args(args: argparse.Namespace) -> StudySetup:
    """Refuse bad values before touching the storage."""
    accepted = algorithms()
    if args.algo not in accepted:
        raise TuneError(f"unknown algo {args.algo!r}; expected one of {list(accepted)}")
    if args.algo not in SAMPLE_PARAMS:
        raise TuneError(
            f"algo {args.algo!r} has no search space yet "
            f"(sb3_tennis.tuning.SAMPLE_PARAMS has {list(SAMPLE_PARAMS)})"
        )
    Setup(args.view, args.algo, args.obs, args.seed).check()
    check_pruner(args.pruner)  # made once the study's reports per seed are known
    for flag in ("n_trials", "n_startup_trials", "max_retry"):
        if getattr(args, flag) < 0:
            raise TuneError(f"--{flag.replace('_', '-')} {getattr(args, flag)}: must be >= 0")
    for flag in ("n_timesteps", "heartbeat_interval", "seeds_per_trial"):
        if getattr(args, flag) is not None and getattr(args, flag) <= 0:
            raise TuneError(f"--{flag.replace('_', '-')} {getattr(args, flag)}: must be > 0")
    for flag in ("grace_period", "max_minutes", "reports_per_seed"):
        value = getattr(args, flag)
        if value is not None and not (value > 0 and math.isfinite(value)):  # NaN included
            raise TuneError(f"--{flag.replace('_', '-')} {value}: must be a finite number > 0 (or left out)")
    if args.sampler_seed is not None and not 0 <= args.sampler_seed < 2**32:
        raise TuneError(f"--sampler-seed {args.sampler_seed}: expected an integer from 0 to {2**32 - 1}")
    for flag, path in (("--out", args.out), ("--export", args.export)):
        if path is None:
            continue
        try:  # the study's own files are checked once the study is known (check_outputs)
            check_output(path, flag, files=("study.json",) if flag == "--out" else ())
        except ValueError as e:
            raise TuneError(str(e)) from None
    if args.seeds_per_trial:  # without the flag, the study's own: a new study's are checked as it is made
        check_last_seed(args.seed, args.seeds_per_trial)
    name = args.study_name
    if name is not None and (not name or Path(name).name != name or name in (".", "..") or "\\" in name):
        raise TuneError(
            f"--study-name {name!r}: a study name is also its folder's name under studies/, so one plain "
            "name (no '/', '\\' or '..')"
        )
    if args.space not in SPACES:
        raise TuneError(f"unknown --space {args.space!r}; expected one of {list(SPACES)}")
    if args.space == "entry":
        entry = project_entry(args.view, args.algo)
        if entry is None:
            raise TuneError(
                f"--space entry: {zoo_config_path(args.algo)} has no entry {ENV_IDS[args.view]!r} "
                "to search around"
            )
        entry_values(entry, args.algo)
    else:
        entry = project_entry(args.view, args.algo)  # the base of every trial's entry
    max_seconds = None if args.max_minutes is None else 60.0 * args.max_minutes
    return StudySetup(
        args.view, args.algo, args.obs, args.n_timesteps, args.seeds_per_trial, max_seconds,
        space=args.space, entry=entry, reports_per_seed=args.reports_per_seed, seed=args.seed,
    )  # fmt: skip


FOLDER_MARKER = "study.json"  # in a study's folder: the study it holds


def storage_identity(spec: str, folder: Path) -> str:
    """One storage however it is spelled, as a study folder records it: a journal or SQLite file by
    its path relative to the folder (so that a moved project still matches), a database server's
    URL as backend, user, host, port and database (no driver, password or query)."""
    file = storage_file(spec)
    if file is not None:
        return Path(os.path.relpath(file.resolve(), folder.resolve())).as_posix()
    import sqlalchemy

    try:
        url = sqlalchemy.engine.make_url(spec)
    except (sqlalchemy.exc.ArgumentError, ValueError):
        return shown_storage(spec)  # refused with its reason when the storage is opened
    backend = url.get_backend_name()
    port = url.port or {"postgresql": 5432, "mysql": 3306}.get(backend)
    return f"{backend}://{url.username or ''}@{url.host or ''}:{port}/{url.database or ''}"


def check_outputs(folder: Path, export: Path | None, name: str, storage: str) -> Callable[[], None]:
    """Refuse a study folder that holds another study's trials (another name, or the same name in
    another storage), and an ``--export`` file that is not this study's: they would be overwritten.
    Returns what marks the folder as this study's (``study.json``), called once the study is open,
    which refuses the folder if another study started beside this one marked it first."""
    mine = {"study": name, "storage": storage_identity(storage, folder)}
    marker = folder / FOLDER_MARKER

    def check_marker() -> None:
        if not marker.is_file():
            return
        try:
            theirs = json.loads(marker.read_bytes())
            theirs = {key: str(theirs[key]) for key in mine}
        except (ValueError, KeyError, TypeError):
            raise TuneError(
                f"--out {str(folder)!r}: {marker} is not a study folder's marker (JSON naming its study and "
                "storage): move it away, or give another --out"
            ) from None
        if theirs != mine:
            raise TuneError(
                f"--out {str(folder)!r} holds the trials of study {theirs['study']!r} in "
                f"{theirs['storage']!r} ({marker}; storage files relative to the folder); this is study "
                f"{name!r} in {mine['storage']!r}: give another --out"
            )

    check_marker()
    if export is not None and export.is_file():
        second = export.read_bytes().decode(errors="replace").splitlines()[1:2]  # the study's name
        if not (second and second[0].startswith(f"# study {name!r},")):
            raise TuneError(
                f"--export {str(export)!r} exists and is not an export of study {name!r}: "
                "give a new file (an export replaces the whole file)"
            )

    def claim() -> None:
        """Mark the folder, unless a study started beside this one marked it first: then its own."""
        folder.mkdir(parents=True, exist_ok=True)
        if not marker.is_file():  # whole or not at all: a worker starting beside this one reads it
            partial = marker.with_name(f".{FOLDER_MARKER}.{os.getpid()}")
            partial.write_text(json.dumps(mine, indent=1) + "\n")
            try:
                os.link(partial, marker)  # unlike a rename, never over a marker made in between
            except FileExistsError:
                pass
            finally:
                partial.unlink()
        check_marker()

    return claim


def tune(argv: list[str] | None = None) -> dict[str, Any]:
    """The command, without the exit: returns the summary it prints last. Raises TuneError."""
    args = parser().parse_args(argv)
    setup = check_args(args)
    seed = sampler_seed(args.seed) if args.sampler_seed is None else args.sampler_seed
    sampler = make_sampler(args.sampler, seed, args.n_startup_trials)
    suffix = "-entry" if setup.space == "entry" else ""
    name = args.study_name or f"{setup.view}-{setup.algo}-{setup.obs}-{setup.n_timesteps}{suffix}"
    folder = Path(args.out or f"studies/{name}")
    claim = check_outputs(folder, Path(args.export) if args.export else None, name, args.storage)
    if args.n_trials == 0 and (file := storage_file(args.storage)) is not None and not file.is_file():
        raise TuneError(f"--n-trials 0 reports on an existing study; storage {args.storage!r} does not exist")
    storage = open_storage(args.storage, args.heartbeat_interval, args.grace_period, args.max_retry)
    if args.n_trials == 0 and name not in (names := optuna.get_all_study_names(storage)):
        raise TuneError(
            f"--n-trials 0 reports on an existing study; {shown_storage(args.storage)} has no study "
            f"{name!r}; it has {sorted(names)}"
        )
    # a report: on the study's own setup, whatever the flags say
    study, setup = open_study(storage, name, None if args.n_trials == 0 else setup, sampler)
    study.pruner = make_pruner(args.pruner, args.n_startup_trials, setup.seeds, setup.reports_per_seed)
    if not heartbeat_enabled(storage) and args.n_trials:
        for number, queued in fail_dead_workers(study, storage, args.max_retry).items():
            print(f"trial {number}: its worker process is gone: FAIL, {requeued(queued, args.max_retry)}")
    claim()
    print(
        f"study {name!r} in {shown_storage(args.storage)}: {len(study.trials)} trials so far; "
        f"{args.n_trials} more of {setup.seeds} seeds x {setup.n_timesteps} timesteps "
        f"({setup.view} view, {setup.algo}, {setup.obs} observations)",
        flush=True,
    )

    ran: list[int] = []

    def after_trial(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        ran.append(trial.number)
        from tqdm.auto import tqdm

        tqdm.write(trial_line(trial, setup.reports_per_seed), file=sys.stdout)
        sys.stdout.flush()

    interrupted: str | None = None  # the signal that stopped the study
    started: list[int] = []  # the trials this process started
    if args.n_trials:
        with stop_signals() as stop:  # the first Ctrl-C or SIGTERM stops the trial in progress (FAIL)

            def stop_if_asked(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
                if stop.signum is not None:
                    study.stop()

            def objective(trial: optuna.Trial) -> float:
                started.append(trial.number)
                if stop.signum is not None:  # the signal came between two trials: train nothing
                    raise Interrupted(stop.signum)
                return run_trial(trial, setup, setup.seed, folder)

            try:
                study.optimize(
                    objective,
                    n_trials=args.n_trials,
                    callbacks=[after_trial, stop_if_asked],
                    catch=(Exception,),  # a trial that errors is FAIL; the study goes on
                    gc_after_trial=True,
                    show_progress_bar=not args.no_progress_bar,
                )
            except KeyboardInterrupt as e:  # the training of a trial stopped by the signal
                stop.signum = getattr(e, "signum", signal.SIGINT)
                cut = study.get_trials(deepcopy=False)[started[-1]] if started else None
                # requeued if it had parameters (a trial cut before it sampled holds nothing)
                sampled = cut is not None and (cut.params or "fixed_params" in cut.system_attrs)
                if sampled and cut.state == optuna.trial.TrialState.FAIL:
                    queued = retry_trial(study, cut, args.max_retry)
                    print(
                        f"trial {cut.number} was cut short (FAIL)"
                        + (
                            ": queued again for the next run"
                            if queued
                            else f", {args.max_retry} retries already: not queued again"
                        )
                    )
            if stop.signum is not None:
                interrupted = signal.Signals(stop.signum).name
                print(f"interrupted ({interrupted}): the finished trials are kept")

    # one snapshot for both: another worker may finish a trial in between two reads
    snapshot = study.get_trials(deepcopy=False)
    finished = [
        t for t in snapshot if t.state in (optuna.trial.TrialState.COMPLETE, optuna.trial.TrialState.PRUNED)
    ]
    best = best_trial(study, snapshot)
    summary: dict[str, Any] = {
        "study": name,
        "storage": shown_storage(args.storage),
        "setup": asdict(setup),
        "worker": worker_name(),
        "ran": ran,
        "trials": len(snapshot),
        "finished": sorted(t.number for t in finished),
        "best": None,
        "plots": [],
        "table": None,
        "export": None,
        "interrupted": interrupted,
    }
    if best is None:
        print("no complete trial yet: no best trial")
    else:
        summary["best"] = {"number": best.number, "value": best.value, "params": best.params}
        print(
            f"best: trial {best.number} of {len(finished)} finished, value {best.value:,.0f}; "
            f"params {format_params(best.params)}"
        )
    summary["plots"] = write_plots(study, folder)
    summary["table"] = str(write_summary(study, setup, folder))
    if args.export:
        if best is None:
            raise TuneError(f"--export {args.export}: study {name!r} has no complete trial to export")
        export_entry(study, best, setup, Path(args.export))
        summary["export"] = args.export
        print(
            f"exported trial {best.number} to {args.export}: python -m sb3_tennis.train --view {setup.view} "
            f"--algo {setup.algo} --obs {setup.obs} --config {args.export}"
        )
    return summary


def main(argv: list[str] | None = None) -> dict[str, Any]:
    warnings.filterwarnings("ignore", category=optuna.exceptions.ExperimentalWarning)
    optuna.logging.set_verbosity(optuna.logging.WARNING)  # tune.py prints its own line per trial
    try:
        summary = tune(argv)
    except TuneError as e:
        sys.exit(f"error: {e}")
    except ValueError as e:  # the training command's own refusals (Setup.check, ...)
        sys.exit(f"error: {e}")
    print(json.dumps(summary), flush=True)
    if summary["interrupted"]:
        sys.exit(128 + signal.Signals[summary["interrupted"]])
    return summary


if __name__ == "__main__":
    main()
