"""tune.py: Optuna studies on the embedded journal and on the CI's PostgreSQL, bad input, the export.

The PostgreSQL tests need a server on 127.0.0.1:5432 (``.ci/run`` starts CI's); without one they
skip, except in CI (``CI`` set), where they fail. ``TUNE_TEST_POSTGRES`` overrides the URL.
"""

import csv
import dataclasses
import json
import math
import os
import shutil
import signal
import socket
import subprocess
import sys
import threading
import time
import uuid
from pathlib import Path
from types import SimpleNamespace

import numpy as np
import optuna
import pytest
import torch
import yaml
from optuna.trial import TrialState
from rl_zoo3.exp_manager import ExperimentManager
from stable_baselines3 import TD3
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import config, storages, tuning, zoo
from sb3_tennis.callbacks import ActionNoiseCallback, UpdatesPerEpisodeCallback, callback_name
from sb3_tennis.config import accepted_keys, read_entry, resolve
from sb3_tennis.run import machine
from sb3_tennis.score import ScoreTracker
from sb3_tennis.train import ENV_IDS, VIEWS, Interrupted, algorithms, make_env
from sb3_tennis.train import main as train_main
from tests import zoo_reading

from .conftest import service_missing

ROOT = Path(__file__).resolve().parents[1]
PG_URL = os.environ.get("TUNE_TEST_POSTGRES", "postgresql://postgres@127.0.0.1:5432/test")
BUDGET = 300  # timesteps per trial
FAST = ["--n-timesteps", str(BUDGET), "--no-progress-bar", "--seeds-per-trial", "2"]  # 2: quick, yet a mean
ONE_SEED = ["--seeds-per-trial", "1"]  # where the test is not about the mean over a trial's seeds


def cost_from_scores(csv_path, budget_court_steps):
    """One seed's part of the objective, recomputed from its run's own scores.csv
    (TennisScoreCallback's rows): the court steps at the solve, else the budget times
    (2 - best trailing mean / 0.5)."""
    with open(csv_path, newline="") as f:
        rows = list(csv.DictReader(f))
    tracker = ScoreTracker()
    for r in rows:
        tracker.add(float(r["score"]))
    if tracker.solved_at is not None:
        return float(rows[tracker.solved_at - 1]["steps"])
    best = 0.0 if tracker.best_mean == -math.inf else min(max(tracker.best_mean, 0.0), 0.5)
    return budget_court_steps * (2 - best / 0.5)


@pytest.fixture(scope="module")
def tiny_study(tmp_path_factory):
    """Two trials on the default storage (a journal file under ./studies), with --export."""
    folder = tmp_path_factory.mktemp("tune")
    cwd = os.getcwd()
    os.chdir(folder)
    try:
        summary = tuning.main(
            ["--view", "shared", "--algo", "td3", "--n-trials", "2", "--export", "tuned.yml", *FAST]
        )
    finally:
        os.chdir(cwd)
    return folder, summary


def load(folder, summary):
    storage = storages.open_storage(str(folder / tuning.DEFAULT_STORAGE))
    return optuna.load_study(study_name=summary["study"], storage=storage)


@pytest.mark.slow
def test_tiny_study_reports_its_objective_writes_plots_and_export(tiny_study):
    folder, summary = tiny_study
    assert summary["study"] == f"shared-td3-local-{BUDGET}" and summary["ran"] == [0, 1]
    study = load(folder, summary)
    assert study.user_attrs["setup"] == {
        "view": "shared",
        "algo": "td3",
        "obs": "local",
        "n_timesteps": BUDGET,
        "seeds": 2,
        "max_seconds": None,
        "objective": tuning.OBJECTIVE,
        "space": "wide",
        "entry": tuning.project_entry("shared", "td3"),  # the base of its trials' entries
        "reports_per_seed": 4,
        "seed": 0,
    }
    trials = study.get_trials()
    assert [t.state for t in trials] == [TrialState.COMPLETE] * 2
    for t in trials:
        # 4 reports a seed; the value is the last report, the mean of the seeds' costs
        assert sorted(t.intermediate_values) == list(range(1, 9))
        assert t.value == pytest.approx(t.intermediate_values[8])
        runs = t.user_attrs["runs"]
        assert [r["seed"] for r in runs] == [0, 1]
        rows = 2 * t.params["n_courts"]
        costs = []
        for run in runs:
            scores = folder / "studies" / summary["study"] / "trials" / f"{t.number}-seed{run['seed']}.csv"
            costs.append(cost_from_scores(scores, BUDGET / 2))
            assert run["cost"] == pytest.approx(costs[-1])
            assert run["episodes"] == len(scores.read_text().splitlines()) - 1 > 0
            assert run["machine"] == machine()  # a run's court steps are those of its CPU
            # the budget, to SB3's rollout of train_freq VecEnv steps
            assert BUDGET <= run["timesteps"] < BUDGET + rows * t.params["train_freq"]
        assert t.value == pytest.approx(np.mean(costs)) and t.value > BUDGET / 2  # unsolved: above the budget
        assert t.user_attrs["worker"].endswith(f":{os.getpid()}")
        entry = folder / "studies" / summary["study"] / "trials" / f"{t.number}.yml"  # as train reads it
        assert yaml.safe_load(entry.read_text()) == {ENV_IDS["shared"]: t.user_attrs["entry"]}
    best = min(trials, key=lambda t: t.value)
    assert summary["best"]["number"] == best.number and summary["best"]["value"] == best.value
    for name in ("optimization_history.png", "param_importances.png"):
        png = folder / "studies" / summary["study"] / name
        assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and png.stat().st_size > 10_000
    assert (folder / "tuned.yml").is_file()
    table = (folder / summary["table"]).read_text().splitlines()  # trials.md: best first, one row a trial
    expected = []
    for t in sorted(trials, key=lambda t: t.value):
        runs = t.user_attrs["runs"]
        unsolved = ", ".join(f"- (best {r['best_mean'] or 0:.2f})" for r in runs)
        minutes = sum(r["wall_clock"] for r in runs) / 60
        params = tuning.format_params(t.params)
        expected.append(
            f"| {t.number} | COMPLETE | {t.value:,.0f} | 0/2 | {unsolved} | {minutes:.1f} min | {params} |"
        )
    assert table[-2:] == expected


@pytest.mark.slow
def test_running_again_adds_trials_to_the_same_study(tiny_study, capsys, monkeypatch):
    folder, first = tiny_study
    monkeypatch.chdir(folder)
    summary = tuning.main(["--view", "shared", "--algo", "td3", "--n-trials", "1", *FAST])
    assert "2 trials so far" in capsys.readouterr().out
    assert summary["study"] == first["study"] and summary["ran"] == [2] and summary["trials"] == 3
    study = load(folder, summary)
    assert [t.number for t in study.get_trials(states=(TrialState.COMPLETE,))] == [0, 1, 2]
    # the first two trials are untouched
    assert study.trials[first["best"]["number"]].value == first["best"]["value"]


@pytest.mark.slow
def test_exported_entry_loads_in_the_config_loader_and_trains(tiny_study, tmp_path, capsys, monkeypatch):
    folder, summary = tiny_study
    export = folder / "tuned.yml"
    name, entry = read_entry(export, ENV_IDS["shared"])
    hp = resolve(entry, TD3)  # refuses any key that is neither rl_zoo3's nor TD3's
    assert set(entry) <= set(accepted_keys(TD3))
    best = load(folder, summary).best_trial
    p = best.params
    assert entry["learning_rate"] == p["learning_rate"] and entry["tau"] == p["tau"]
    assert entry["gamma"] == pytest.approx(1 - p["one_minus_gamma"])
    assert (
        entry["env_kwargs"] == {"n_courts": p["n_courts"]} and hp.algo_kwargs["batch_size"] == p["batch_size"]
    )
    norm = {"mlp": {}, "course-batch": {"norm": "batch"}, "course-layer": {"norm": "layer"}}
    norm["course-none"] = {"norm": None}
    assert hp.algo_kwargs["policy_kwargs"] == {
        "net_arch": tuning.NET_ARCHS[p["net_arch"]],
        **norm[p["network"]],
    }
    assert hp.policy == ("MlpPolicy" if p["network"] == "mlp" else "CoursePolicy")
    assert entry["n_steps"] == p["n_steps"]
    assert entry["policy_delay"] == p["policy_delay"] and isinstance(entry["n_timesteps"], int)
    (cls, kwargs), *updates = hp.callbacks  # the noise callback, then the sampled update budget if any
    assert cls is ActionNoiseCallback and kwargs["sigma"] == p["noise_std"]
    assert kwargs["noise_type"] == p["noise_type"] and kwargs["dt"] == 1.0
    if p["updates_per_episode"]:
        ((cls, kwargs),) = updates
        assert cls is UpdatesPerEpisodeCallback and kwargs == {
            "updates": p["updates_per_episode"],
            "max_per_step": 32,
        }
    else:
        assert updates == []
    assert "TrialReportCallback" not in export.read_text()
    # rl_zoo3 reads it as the project does (the shared view through the project's zoo entry point)
    rl_zoo3 = zoo_reading.rl_zoo3_reading(
        "td3", ENV_IDS["shared"], export, manager_class=zoo.TennisExperimentManager
    )
    assert rl_zoo3 == zoo_reading.project_reading("td3", ENV_IDS["shared"], export)

    # the training command, as the export's header says, for a tiny budget
    command = next(line for line in export.read_text().splitlines() if line.startswith("# Train: "))
    assert command.endswith("--view shared --algo td3 --obs local --config tuned.yml")
    monkeypatch.chdir(folder)
    argv = command.split("python -m sb3_tennis.train ")[1].split()
    train_main([*argv, "--total-timesteps", "200", "--out", str(tmp_path / "run"), "--no-progress-bar"])
    out = json.loads(capsys.readouterr().out.strip().splitlines()[-1])
    assert out["timesteps"] >= 200 and out["algo"] == "td3" and (tmp_path / "run" / "model.zip").is_file()
    assert read_entry(tmp_path / "run" / "run.yml", "hyperparams")[1] == entry  # trained on the entry as is


@pytest.mark.parametrize(
    "algo, view",
    [(a, v) for a in ("ddpg", "td3") for v in VIEWS] + [("maddpg", "joint")],
)
def test_every_search_space_gives_entries_that_build_a_model(algo, view, tmp_path):
    """Two random samples per algorithm and view: the entry resolves and the model is built."""
    assert set(tuning.SAMPLE_PARAMS) <= set(algorithms())
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=1), direction="maximize")
    algo_class = algorithms()[algo]
    for _ in range(2):
        trial = study.ask()
        entry = tuning.build_entry(view, algo, tuning.SAMPLE_PARAMS[algo](trial, view))
        assert entry["learning_rate"] == trial.params["learning_rate"]
        hp = resolve(entry, algo_class)
        rows = 2 * hp.env_kwargs["n_courts"] if view == "shared" else hp.n_envs
        assert rows == (2 * trial.params["n_courts"] if view == "shared" else trial.params["n_envs"])
        assert entry["gradient_steps"] == max(
            1, round(trial.params["updates_per_transition"] * entry["train_freq"] * rows)
        )
        env = make_env(view, "local", hp, 0, "player_0" if view == "independent" else None)
        model = algo_class(hp.policy, env, device="cpu", **hp.algo_kwargs)
        assert model.gamma == pytest.approx(1 - trial.params["one_minus_gamma"])
        assert model.n_steps == trial.params["n_steps"]  # n-step returns, MADDPG's too
        if view == "selfplay":  # the project's self-play callback stays in the entry
            assert any("SelfPlayCallback" in callback_name(c) for c in entry["callback"])
        if view in ("joint", "selfplay") and algo != "maddpg":  # gym views: plain rl_zoo3 reads it alike
            conf = tmp_path / f"{trial.number}.yml"
            conf.write_text(yaml.safe_dump({ENV_IDS[view]: entry}))
            reading = zoo_reading.rl_zoo3_reading(algo, ENV_IDS[view], conf, manager_class=ExperimentManager)
            assert reading == zoo_reading.project_reading(algo, ENV_IDS[view], conf)
        env.close()
        study.tell(trial, 0.0)


ENTRY_SPACE_KEYS = {"learning_rate", "tau", "batch_size", "callback", "policy_kwargs", "n_steps"}


@pytest.mark.parametrize(
    "algo, view",
    [(a, v) for a in ("ddpg", "td3") for v in VIEWS] + [("maddpg", "joint")],
)
def test_the_entry_space_moves_only_its_levers_of_the_views_entry(algo, view):
    """--space entry: its own values give back the entry; samples change only the space's keys,
    within their ranges, and build a model."""
    entry = tuning.project_entry(view, algo)
    own = tuning.entry_values(entry, algo)
    baseline = tuning.build_entry(
        view, algo, tuning.sample_entry_params(optuna.trial.FixedTrial(own), entry, algo)
    )
    assert baseline == entry
    study = optuna.create_study(sampler=optuna.samplers.RandomSampler(seed=3))
    algo_class = algorithms()[algo]
    for _ in range(3):
        trial = study.ask()
        sampled = tuning.build_entry(view, algo, tuning.sample_entry_params(trial, entry, algo))
        assert {k for k in sampled if sampled[k] != entry.get(k)} <= ENTRY_SPACE_KEYS
        values = tuning.entry_values(sampled, algo)  # inside the space, else this raises
        assert values == {k: trial.params[k] for k in values}
        hp = resolve(sampled, algo_class)
        kwargs = {cls: kw for cls, kw in hp.callbacks}
        assert kwargs[ActionNoiseCallback]["sigma"] == trial.params["noise_sigma"]
        updates = trial.params["updates_per_episode"]
        assert kwargs.get(UpdatesPerEpisodeCallback, {}).get("updates", 0) == updates
        env = make_env(view, "local", hp, 0, "player_0" if view == "independent" else None)
        model = algo_class(hp.policy, env, device="cpu", **hp.algo_kwargs)
        assert model.learning_rate == trial.params["learning_rate"] and model.tau == trial.params["tau"]
        assert model.n_steps == trial.params["n_steps"]
        env.close()
        study.tell(trial, 0.0)


def test_the_entry_space_refuses_an_entry_outside_it(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    entry = {**tuning.project_entry("shared", "ddpg"), "tau": 0.5}
    monkeypatch.setattr(tuning, "project_entry", lambda view, algo: entry)
    with pytest.raises(SystemExit) as e:
        tuning.main(["--algo", "ddpg", "--space", "entry", "--n-trials", "1", *FAST])
    assert "--space entry: the entry's tau 0.5 is outside the space (0.001, 0.03)" in str(e.value.code)
    entry.update(tau=0.005, learning_rate="lin_2e-4")  # a schedule: not a number to search around
    with pytest.raises(SystemExit) as e:
        tuning.main(["--algo", "ddpg", "--space", "entry", "--n-trials", "1", *FAST])
    assert "the entry's learning_rate 'lin_2e-4' is not a number; the space searches numbers" in str(
        e.value.code
    )
    entry.update(learning_rate="2e-4")  # a YAML float without !!float is a string: read as the number
    assert tuning.entry_values(entry, "ddpg")["learning_rate"] == 2e-4
    schedule = {"sb3_tennis.callbacks.GradientStepsCallback": {"schedule": {0: 8, 1000: 2}}}
    entry["callback"] = [*entry["callback"], schedule]  # a schedule the space would drop: refused
    with pytest.raises(SystemExit) as e:
        tuning.main(["--algo", "ddpg", "--space", "entry", "--n-trials", "1", *FAST])
    assert "the entry's sb3_tennis.callbacks.GradientStepsCallback is not in the space" in str(e.value.code)
    entry.pop("callback")
    with pytest.raises(SystemExit) as e:
        tuning.main(["--algo", "ddpg", "--space", "entry", "--n-trials", "1", *FAST])
    assert "the entry has no sb3_tennis.callbacks.ActionNoiseCallback" in str(e.value.code)
    assert not (tmp_path / "studies").exists()


def test_the_entry_space_keeps_the_entrys_own_callback_settings():
    """The baseline is the entry as it is, whatever its update callback's other settings; a
    callback named without settings is read with its defaults."""
    entry = tuning.project_entry("shared", "ddpg")
    updates = {
        "sb3_tennis.callbacks.UpdatesPerEpisodeCallback": {"updates": 100, "max_per_step": 8, "window": 5}
    }
    entry["callback"] = [entry["callback"][0], updates]
    own = tuning.entry_values(entry, "ddpg")
    assert own["updates_per_episode"] == 100
    params = tuning.sample_entry_params(
        optuna.trial.FixedTrial({**own, "updates_per_episode": 400}), entry, "ddpg"
    )
    assert params["callback"][1] == {
        "sb3_tennis.callbacks.UpdatesPerEpisodeCallback": {"updates": 400, "max_per_step": 8, "window": 5}
    }
    entry["callback"] = [entry["callback"][0], "sb3_tennis.callbacks.UpdatesPerEpisodeCallback"]
    with pytest.raises(tuning.TuneError, match="the entry's updates_per_episode None is outside the space"):
        tuning.entry_values(entry, "ddpg")  # no updates: the callback itself would refuse it


def test_the_entry_space_writes_an_entrys_activation_back_as_nn_name():
    """An activation class in the entry's policy_kwargs is written back as ``nn.Tanh``, which the
    config loader reads, not as its repr."""
    entry = tuning.project_entry("shared", "ddpg")
    entry["policy_kwargs"] = "dict(net_arch=[128, 128], norm='batch', activation_fn=nn.Tanh)"
    own = tuning.entry_values(entry, "ddpg")
    params = tuning.sample_entry_params(optuna.trial.FixedTrial({**own, "norm": "layer"}), entry, "ddpg")
    assert params["policy_kwargs"] == "dict(net_arch=[128, 128], norm='layer', activation_fn=nn.Tanh)"
    hp = resolve(tuning.build_entry("shared", "ddpg", params, entry), algorithms()["ddpg"])
    assert hp.algo_kwargs["policy_kwargs"]["activation_fn"] is torch.nn.Tanh


@pytest.mark.slow
def test_an_entry_study_starts_with_the_entry_as_it_is_once(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    argv = ["--algo", "ddpg", "--space", "entry", "--n-timesteps", "100", "--no-progress-bar", *ONE_SEED]
    summary = tuning.main([*argv, "--n-trials", "2"])
    assert summary["study"] == "shared-ddpg-local-100-entry" and summary["setup"]["space"] == "entry"
    assert "trial 0 COMPLETE (the zoo entry as it is)" in capsys.readouterr().out
    tuning.main([*argv, "--n-trials", "1"])  # resumed: the baseline is not queued again
    trials = load(tmp_path, summary).trials
    assert [t.user_attrs.get("baseline", False) for t in trials] == [True, False, False]
    entry = tuning.project_entry("shared", "ddpg")
    assert trials[0].user_attrs["entry"] == entry
    assert trials[0].params == tuning.entry_values(entry, "ddpg")
    assert all(t.params != trials[0].params for t in trials[1:])
    first = yaml.safe_load((tmp_path / "studies" / summary["study"] / "trials" / "0.yml").read_text())
    assert first == {ENV_IDS["shared"]: trials[0].user_attrs["entry"]}


@pytest.mark.parametrize(
    "argv, message",
    [
        (["--space", "narrow"], "unknown --space 'narrow'; expected one of ['wide', 'entry']"),
        (["--view", "court"], "unknown view 'court'"),
        (["--algo", "ppo"], "unknown algo 'ppo'; expected one of ['ddpg', 'td3'"),
        (["--obs", "all"], "unknown obs 'all'"),
        (["--sampler", "grid"], "unknown sampler 'grid'; expected one of ['tpe', 'random'"),
        (
            ["--pruner", "sometimes"],
            "unknown pruner 'sometimes'; expected one of ['median', 'hyperband', 'none']",
        ),
        (["--n-timesteps", "0"], "--n-timesteps 0: must be > 0"),
        (["--reports-per-seed", "0"], "--reports-per-seed 0: must be a finite number > 0"),
        (["--max-minutes", "nan"], "--max-minutes nan: must be a finite number > 0 (or left out)"),
        (["--sampler-seed", "-1"], "--sampler-seed -1: expected an integer from 0 to 4294967295"),
        (["--out", "pyproject.toml"], "--out 'pyproject.toml': expected a folder"),
        (["--export", "."], "--export '.': expected a file"),
        (["--export", "pyproject.toml"], "--export 'pyproject.toml' exists and is not an export of study"),
        (["--out", "pyproject.toml/o"], "--out 'pyproject.toml/o': 'pyproject.toml' is not a folder this"),
        (["--export", "pyproject.toml/x.yml"], "--export 'pyproject.toml/x.yml': 'pyproject.toml' is not a"),
        (["--seed", "-1"], "seed -1: expected an integer from 0 to 2147483647"),
        (["--seed", str(2**32)], "seed 4294967296: expected an integer from 0 to 2147483647"),
        (["--seed", str(2**31 - 1), "--seeds-per-trial", "2"], "a trial's last seed must be <= 2147483647"),
        (["--storage", "foo://host/db"], "storage URL 'foo://host/db': unsupported scheme 'foo'"),
        (["--storage", "postgresql://u@host:port/db"], "malformed storage URL 'postgresql://u@host:port/db'"),
        (
            ["--storage", "postgresql://u:secret@host:5x/db"],  # the password hidden, in a bad URL too
            "malformed storage URL 'postgresql://u:***@host:5x/db'",
        ),
        (["--storage", "sqlite:///pyproject.toml/x.db"], "'pyproject.toml' is not a folder"),
        (
            ["--storage", "sqlite:///x.db", "--heartbeat-interval", "10", "--grace-period", "10"],
            "--grace-period 10: expected more seconds than --heartbeat-interval (10)",
        ),
        (
            ["--storage", "postgresql://postgres:secret@127.0.0.1:1/test"],
            "cannot connect to storage 'postgresql://postgres:***@127.0.0.1:1/test'",
        ),
    ],
)
def test_bad_input_fails_fast_naming_the_value(argv, message, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pyproject.toml").write_text("")  # a file where a folder is expected
    start = time.perf_counter()
    with pytest.raises(SystemExit) as e:
        tuning.main([*FAST, "--n-trials", "1", *argv])
    assert message in str(e.value.code) and str(e.value.code).startswith("error: ")
    assert "secret" not in str(e.value.code)
    assert time.perf_counter() - start < 10
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "pyproject.toml"
    ]  # no storage made, nothing trained


def test_a_study_of_another_setup_is_refused_before_training(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    entry = tuning.project_entry("shared", "td3")
    made = tuning.StudySetup("shared", "td3", "local", BUDGET, entry=entry, reports_per_seed=4, seed=0)
    tuning.open_study(storages.open_storage(tuning.DEFAULT_STORAGE), "s", made)  # as a first run makes it
    with pytest.raises(SystemExit) as e:
        tuning.main(["--study-name", "s", "--view", "joint", "--algo", "ddpg", "--n-trials", "1", *FAST])
    assert (
        "study 's' exists with a different setup: view='shared' (not 'joint'), algo='td3' (not 'ddpg')"
        in str(e.value.code)
    )
    with pytest.raises(SystemExit) as e:  # another budget: another objective
        tuning.main(["--study-name", "s", "--n-trials", "1", "--n-timesteps", "999", "--no-progress-bar"])
    assert f"n_timesteps={BUDGET} (not 999)" in str(e.value.code)
    with pytest.raises(SystemExit) as e:  # another search space
        tuning.main(["--study-name", "s", "--space", "entry", "--n-trials", "1", *FAST])
    assert "space='wide' (not 'entry')" in str(e.value.code)
    with pytest.raises(SystemExit) as e:  # other seeds: trials not comparable with the study's
        tuning.main(["--study-name", "s", "--algo", "td3", "--seed", "5", "--n-trials", "1", *FAST])
    assert "seed=0 (not 5)" in str(e.value.code)
    study = optuna.load_study(study_name="s", storage=storages.open_storage(tuning.DEFAULT_STORAGE))
    assert study.trials == [] and not (tmp_path / "studies" / "s" / "trials").exists()


def test_an_older_study_without_a_seed_takes_its_trials_first_seed(tmp_path):
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    older = dataclasses.asdict(tuning.StudySetup("shared", "td3", "local", BUDGET))
    del older["seed"]  # as an older tune.py recorded it
    study = optuna.create_study(storage=storage, study_name="s", direction="minimize")
    study.set_user_attr("setup", older)
    study.add_trial(optuna.trial.create_trial(value=1.0, user_attrs={"runs": [{"seed": 100}, {"seed": 101}]}))
    with pytest.raises(tuning.TuneError, match=r"seed=100 \(not 0\)"):
        tuning.open_study(storage, "s", tuning.StudySetup("shared", "td3", "local", BUDGET, seed=0))
    joined, _ = tuning.open_study(storage, "s", tuning.StudySetup("shared", "td3", "local", BUDGET, seed=100))
    assert joined.user_attrs["setup"]["seed"] == 100


def test_a_worker_joining_a_study_being_created_takes_its_creators_setup(tmp_path, monkeypatch):
    """Two workers started at once with different settings: the one that did not create the study
    waits for the creator's setup and is refused, rather than recording its own over it."""
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    creators = tuning.StudySetup("shared", "td3", "local", BUDGET)
    study = optuna.create_study(storage=storage, study_name="s", direction="minimize")  # no setup yet
    later = threading.Timer(0.5, lambda: study.set_user_attr("setup", dataclasses.asdict(creators)))
    later.start()
    try:
        with pytest.raises(tuning.TuneError, match=r"different setup: view='shared' \(not 'joint'\)"):
            tuning.open_study(storage, "s", tuning.StudySetup("joint", "td3", "local", BUDGET))
    finally:
        later.cancel()
    assert study.user_attrs["setup"] == dataclasses.asdict(creators)
    assert tuning.open_study(storage, "s", creators)[0].user_attrs["setup"] == dataclasses.asdict(creators)
    monkeypatch.setattr(tuning, "SETUP_WAIT", 0.3)  # an empty study of another program: after the wait, ours
    optuna.create_study(storage=storage, study_name="foreign", direction="minimize")
    joined, _ = tuning.open_study(storage, "foreign", creators)
    assert joined.user_attrs["setup"] == dataclasses.asdict(creators)


def test_a_refused_worker_fills_in_nothing_of_an_older_study(tmp_path):
    """An older study that recorded no seed and no entry, no trial trained yet: a worker with other
    flags is refused and records nothing, so that the right command joins it, with its seed."""
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    older = dataclasses.asdict(tuning.StudySetup("shared", "td3", "local", BUDGET))
    del older["seed"], older["entry"]
    study = optuna.create_study(storage=storage, study_name="s", direction="minimize")
    study.set_user_attr("setup", older)
    wrong = tuning.StudySetup("joint", "td3", "local", BUDGET, entry={"policy": "MlpPolicy"}, seed=5)
    with pytest.raises(tuning.TuneError, match=r"view='shared' \(not 'joint'\)"):
        tuning.open_study(storage, "s", wrong)
    assert study.user_attrs["setup"] == older  # neither its seed nor its entry
    entry = tuning.project_entry("shared", "td3")
    right = tuning.StudySetup("shared", "td3", "local", BUDGET, entry=entry, seed=0)
    _, setup = tuning.open_study(storage, "s", right)
    assert setup == right and study.user_attrs["setup"] == {**older, "seed": 0, "entry": entry}


def test_a_worker_that_looked_before_the_study_was_made_takes_its_reports_per_seed(tmp_path, monkeypatch):
    """Worker A makes the study (2 reports a seed) just before worker B, started beside it without
    --reports-per-seed, would have: B takes the study's own, and its pruner is made for it."""
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    entry = tuning.project_entry("shared", "td3")
    a = tuning.StudySetup("shared", "td3", "local", BUDGET, 1, entry=entry, reports_per_seed=2, seed=0)
    create = optuna.create_study

    def a_first(*args, **kwargs):
        if not optuna.get_all_study_names(storage):
            create(storage=storage, study_name="s", direction="minimize").set_user_attr(
                "setup", dataclasses.asdict(a)
            )
        return create(*args, **kwargs)

    monkeypatch.setattr(optuna, "create_study", a_first)
    pruner, pruners, seen = optuna.pruners.NopPruner(), [], []
    monkeypatch.setattr(tuning, "make_pruner", lambda *args: pruners.append(args) or pruner)
    monkeypatch.setattr(
        tuning,
        "run_trial",
        lambda trial, s, seed, f: seen.append(trial.study.pruner) or trial.suggest_float("x", 0.0, 1.0),
    )
    summary = tuning.main(["--study-name", "s", "--n-trials", "1", *FAST, *ONE_SEED])
    assert summary["setup"]["reports_per_seed"] == 2
    assert pruners == [("median", 5, 1, 2)] and seen == [pruner]


def test_a_worker_joining_an_entry_study_without_its_baseline_queues_it_once(tmp_path):
    """The study's creator recorded its setup and died before it queued the entry as it is, and a
    worker beside it asked for a trial in between: the next worker to join queues the baseline."""
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    setup = tuning.check_args(tuning.parser().parse_args(["--algo", "ddpg", "--space", "entry", *FAST]))
    study = optuna.create_study(storage=storage, study_name="e", direction="minimize")
    study.set_user_attr("setup", dataclasses.asdict(dataclasses.replace(setup, reports_per_seed=4)))
    study.ask().suggest_float("learning_rate", 5e-5, 2e-3, log=True)  # a joiner's, RUNNING
    tuning.open_study(storage, "e", setup)
    tuning.open_study(storage, "e", setup)  # a third worker: it has its baseline
    sampled, baseline = study.get_trials()
    assert "baseline" not in sampled.user_attrs and baseline.state == TrialState.WAITING
    assert baseline.user_attrs == {"baseline": True}
    assert baseline.system_attrs["fixed_params"] == tuning.entry_values(setup.entry, "ddpg")


@pytest.mark.slow
def test_a_diverging_run_is_a_pruned_trial_and_the_study_goes_on(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    sample = tuning.SAMPLE_PARAMS["td3"]

    def sample_or_explode(trial, view):
        params = sample(trial, view)
        if trial.number == 0:  # an absurd learning rate: the weights overflow to inf, then NaN
            params.update(learning_rate=1e30, learning_starts=20, train_freq=1, gradient_steps=2)
        return params

    monkeypatch.setitem(tuning.SAMPLE_PARAMS, "td3", sample_or_explode)
    summary = tuning.main(["--n-trials", "2", "--pruner", "none", *FAST, *ONE_SEED])
    study = load(tmp_path, summary)
    assert [t.state for t in study.trials] == [TrialState.PRUNED, TrialState.COMPLETE]
    assert study.trials[0].user_attrs["pruned"].startswith("diverged: non-finite")


def test_weights_gone_nan_at_the_end_of_a_seed_record_why_the_trial_was_pruned(tmp_path, monkeypatch):
    import sb3_tennis.train

    nan = torch.nn.Linear(1, 1)
    nan.weight.data.fill_(float("nan"))
    progress = tuning.TrialProgress()

    def trained(setup, out, **kwargs):  # training ends as it should, its weights NaN
        progress.model = SimpleNamespace(policy=nan)
        return {}

    monkeypatch.setattr(sb3_tennis.train, "train", trained)
    trial = optuna.create_study().ask()
    setup = tuning.StudySetup("shared", "td3", "local", BUDGET)
    with pytest.raises(tuning.Diverged):
        tuning.train_seed(trial, setup, 0, tmp_path / "0.yml", tmp_path / "0-seed0.csv", progress)
    assert trial.user_attrs["pruned"] == "diverged: non-finite weights in weight"


class NanEpisodeScores(BaseCallback):
    """An entry's callback that makes every episode's score NaN as the step's callbacks are given
    it, before any of them steps. A config names it ``tests.test_tune.NanEpisodeScores``."""

    def update_locals(self, locals_):
        for info in locals_.get("infos", ()):
            if "episode_score" in info:
                info["episode_score"] = float("nan")
        super().update_locals(locals_)

    def _on_step(self):
        return True


def sample_with_callback(monkeypatch, callback: str) -> None:
    """TD3's sampled trials with one more callback of the entry, ``callback`` (a test's, trusted)."""
    sample = tuning.SAMPLE_PARAMS["td3"]

    def sample_and_add(trial, view):
        params = sample(trial, view)
        params["callback"].append(callback)
        return params

    monkeypatch.setitem(tuning.SAMPLE_PARAMS, "td3", sample_and_add)
    monkeypatch.setattr(config, "TRUSTED_PACKAGES", (*config.TRUSTED_PACKAGES, "tests"))


def test_a_run_whose_episode_score_is_nan_is_a_pruned_trial(tmp_path, monkeypatch, capsys):
    """Pruned, as a diverged run, before the training command's score callback refuses the score."""
    monkeypatch.chdir(tmp_path)
    sample_with_callback(monkeypatch, "tests.test_tune.NanEpisodeScores")
    argv = ["--n-trials", "1", "--pruner", "none", "--n-timesteps", "2000", "--no-progress-bar", *ONE_SEED]
    (trial,) = load(tmp_path, tuning.main(argv)).trials
    assert trial.state == TrialState.PRUNED and "error" not in trial.user_attrs
    assert trial.user_attrs["pruned"] == "diverged: episode score nan"
    assert "PRUNED" in capsys.readouterr().out.split("[diverged: episode score nan]")[0]


def test_the_pruner_stops_a_trial_after_its_first_seed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tuning, "make_pruner", lambda *args: optuna.pruners.ThresholdPruner(upper=1.0))
    summary = tuning.main(["--n-trials", "1", "--reports-per-seed", "1", "--no-progress-bar", *FAST])
    (trial,) = load(tmp_path, summary).trials
    assert trial.state == TrialState.PRUNED and list(trial.intermediate_values) == [1]
    assert [r["seed"] for r in trial.user_attrs["runs"]] == [0]  # the second seed never trained
    assert trial.user_attrs["pruned"].startswith("pruned after seed 1/2")


def test_the_pruner_stops_a_trial_within_its_first_seed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tuning, "make_pruner", lambda *args: optuna.pruners.ThresholdPruner(upper=1.0))
    budget = 2000  # timesteps: 1,000 court steps, episodes of every court by the first report
    summary = tuning.main(["--n-trials", "1", "--n-timesteps", str(budget), "--no-progress-bar"])
    assert summary["setup"]["reports_per_seed"] == tuning.REPORTS_PER_SEED == 4  # a new study's
    assert summary["setup"]["seeds"] == tuning.SEEDS_PER_TRIAL == 5  # a new study's
    (trial,) = load(tmp_path, summary).trials
    assert trial.state == TrialState.PRUNED and list(trial.intermediate_values) == [1]
    assert trial.user_attrs["pruned"].startswith("pruned at 1/4 of seed 1/5")
    assert "runs" not in trial.user_attrs  # no seed finished
    with open(tmp_path / "studies" / summary["study"] / "trials" / "0-seed0.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    # the seed, as it stood at the report, costed as if it ended there; the four others at the most
    setup = tuning.StudySetup("shared", "td3", "local", budget, reports_per_seed=4)
    tracker = ScoreTracker()
    for row in rows:
        tracker.add(float(row["score"]))
    b = setup.budget_court_steps()
    assert trial.intermediate_values[1] == pytest.approx(
        (setup.cost(None, tracker.best_mean) + 4 * 2 * b) / 5
    )
    # stopped at a quarter: the first VecEnv step at or past 500 timesteps, 2 rows a court step
    width = 2 * trial.params["n_courts"]
    assert rows and int(rows[-1]["steps"]) <= math.ceil(budget / 4 / width) * width / 2


def test_reports_within_a_seed_and_those_a_seed_stopped_before(tmp_path, monkeypatch):
    """Reports k * 4 + j: at j / 4 of seed k's budget the mean over the seeds, this one costed as if
    it ended unsolved here and those not started at the most; at its end the same with its cost,
    also for the reports a seed solved before. The values only fall; the last is the objective."""
    monkeypatch.chdir(tmp_path)
    setup = tuning.StudySetup("shared", "td3", "local", 1000, seeds=2, reports_per_seed=4)
    assert setup.checkpoints() == ((250, math.inf), (500, math.inf), (750, math.inf))

    def fake_seed(trial, setup, seed, config, scores, progress):
        bests = {0: [0.0, 0.1, 0.2], 1: [0.3]}[seed]  # seed 1 solves before its second report
        for best in bests:
            progress.tracker = ScoreTracker()
            for _ in range(100):
                progress.tracker.add(best)
            progress.timesteps = setup.checkpoints()[progress.passed][0]
            progress.passed += 1
            progress.on_checkpoint(progress.passed, progress.tracker)
        cost = setup.cost(None, 0.25) if seed == 0 else 300.0
        return {"seed": seed, "solved_at": None if seed == 0 else 150, "cost": cost, "wall_clock": 1.0}

    monkeypatch.setattr(tuning, "train_seed", fake_seed)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    study, _ = tuning.open_study(storage, "reports", setup)
    study.optimize(lambda t: tuning.run_trial(t, setup, 0, tmp_path), n_trials=1)
    (trial,) = study.trials
    b = setup.budget_court_steps()
    first = b * 1.5
    assert trial.intermediate_values == pytest.approx({
        1: 2 * b, 2: (b * 1.8 + 2 * b) / 2, 3: (b * 1.6 + 2 * b) / 2, 4: (first + 2 * b) / 2,  # seed 0
        5: (first + b * 1.4) / 2, 6: (first + 300) / 2, 7: (first + 300) / 2, 8: (first + 300) / 2,
    })  # fmt: skip
    values = [trial.intermediate_values[step] for step in range(1, 9)]
    assert values == sorted(values, reverse=True) and trial.value == pytest.approx(values[-1])


@pytest.mark.parametrize("reports", [2, 3, 4, 5])
@pytest.mark.parametrize("name", ["median", "hyperband"])
def test_no_pruning_before_half_of_the_first_seed(name, reports):
    study = optuna.create_study(pruner=tuning.make_pruner(name, 0, 2, reports))
    steps = range(1, 2 * reports + 1)
    for _ in range(4):  # trials that did far better at every report
        study.add_trial(optuna.create_trial(value=1.0, intermediate_values=dict.fromkeys(steps, 1.0)))
    verdicts = {}
    for step in range(1, reports + 1):  # report ``step`` of the first seed: at step / reports of it
        trial = study.ask()
        for s in range(1, step + 1):
            trial.report(100.0, s)
        verdicts[step] = trial.should_prune()
        study.tell(trial, state=TrialState.PRUNED)
    assert not any(v for step, v in verdicts.items() if step / reports < 0.5)  # before half: never
    half = math.ceil(reports / 2)
    assert verdicts[half] or name == "hyperband"  # at half or just past it the median prunes


def test_the_trial_callback_reports_each_checkpoint_once_and_none_once_solved():

    setup = tuning.StudySetup("shared", "td3", "local", 1000, max_seconds=40.0, reports_per_seed=4)
    assert setup.checkpoints() == ((250, 10.0), (500, 20.0), (750, 30.0))
    calls = []
    progress = tuning.TrialProgress(setup.checkpoints(), lambda j, t: calls.append((j, progress.timesteps)))
    callback = tuning.TrialReportCallback(progress)
    callback.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=300), num_timesteps=0)
    callback.locals = {"infos": []}
    callback.on_step()
    assert calls == [(1, 300)]
    callback.on_step()  # 600 timesteps: the second checkpoint; the third at 750 not yet
    assert calls == [(1, 300), (2, 600)]
    callback.start -= 35.0  # 35 training seconds: the third checkpoint's time, before its timesteps
    callback.on_step()
    assert calls == [(1, 300), (2, 600), (3, 900)] and progress.passed == 3
    solved = tuning.TrialProgress(setup.checkpoints(), lambda j, t: calls.append(("solved", j)))
    callback = tuning.TrialReportCallback(solved)
    callback.model = SimpleNamespace(get_env=lambda: SimpleNamespace(num_envs=1000), num_timesteps=0)
    callback.locals = {"infos": [{"episode_score": 1.0}] * 100}  # solved on the step of 3 checkpoints
    callback.on_step()
    assert solved.tracker.solved and solved.passed == 0 and calls[-1] == (3, 900)  # the seed's end reports


def test_the_objective_ranks_solved_seeds_by_court_steps_and_unsolved_ones_by_their_best_mean():
    setup = tuning.StudySetup("shared", "ddpg", "local", 100_000)
    assert setup.budget_court_steps() == 50_000
    assert tuning.StudySetup("joint", "ddpg", "local", 100_000).budget_court_steps() == 100_000
    assert setup.cost(26_000, 0.6) == 26_000 < setup.cost(49_000, 0.5) < setup.cost(None, 0.49)
    assert setup.cost(None, 0.49) < setup.cost(None, 0.1) < setup.cost(None, None) == 100_000
    assert setup.cost(None, -1.0) == 100_000 and setup.cost(None, 0.25) == 75_000


def test_the_help_gives_the_budget_per_run():
    assert "budget per run (seed) of a trial" in " ".join(tuning.parser().format_help().split())


# --- many workers on the CI's PostgreSQL ---------------------------------------------------------


@pytest.fixture
def pg_study():
    """A fresh study name on the real PostgreSQL; deleted afterwards. Skips if it is unreachable
    (fails in CI)."""
    try:
        storages.open_storage(PG_URL)  # creates Optuna's tables, before workers race to
    except storages.StorageError as e:
        service_missing(f"no PostgreSQL server reachable at {PG_URL}: {e}")
    name = f"test-tune-{uuid.uuid4().hex[:10]}"
    storage = storages.open_storage(PG_URL)
    yield name, storage
    try:
        optuna.delete_study(study_name=name, storage=storage)
    except KeyError:
        pass


def worker(name, tmp_path, n_trials, *extra):
    cmd = [sys.executable, str(ROOT / "tune.py"), "--storage", PG_URL, "--study-name", name]
    cmd += ["--n-trials", str(n_trials), "--pruner", "none", "--out", str(tmp_path / "study")]
    cmd += [*FAST, *ONE_SEED, *extra]
    return subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def finish(proc, timeout=400):  # generous: a loaded 2-core machine runs these workers 5x slower
    out, err = proc.communicate(timeout=timeout)
    assert proc.returncode == 0, err[-3000:]
    return json.loads(out.strip().splitlines()[-1]), out


def pg_trials(name, storage):
    try:
        return optuna.load_study(study_name=name, storage=storage).get_trials()
    except KeyError:  # not created yet
        return []


@pytest.mark.slow
def test_two_workers_share_one_postgres_study(pg_study, tmp_path):
    pg_study, storage = pg_study
    procs = [worker(pg_study, tmp_path, 2), worker(pg_study, tmp_path, 2)]
    (a, _), (b, _) = [finish(p) for p in procs]
    trials = pg_trials(pg_study, storage)
    assert len(trials) == 4 and all(t.state == TrialState.COMPLETE for t in trials)
    # every trial was run by one worker: the one that says so, and no other
    assert sorted(a["ran"] + b["ran"]) == [0, 1, 2, 3] and not set(a["ran"]) & set(b["ran"])
    for summary in (a, b):
        for number in summary["ran"]:
            assert trials[number].user_attrs["worker"] == summary["worker"]
    assert len({json.dumps(t.params, sort_keys=True) for t in trials}) == 4  # the workers sample apart
    # each sees the best over every trial finished when it ended, the other worker's included
    for summary in (a, b):
        seen = [trials[n] for n in summary["finished"]]
        assert set(summary["ran"]) <= set(summary["finished"])
        assert summary["best"]["value"] == min(t.value for t in seen)  # the study minimises
    last = max((a, b), key=lambda s: len(s["finished"]))
    assert last["finished"] == [0, 1, 2, 3]
    study = optuna.load_study(study_name=pg_study, storage=storage)
    assert last["best"]["number"] == tuning.best_trial(study, trials).number


@pytest.mark.slow
def test_a_killed_workers_trial_fails_and_is_retried_by_the_survivor(pg_study, tmp_path):
    pg_study, storage = pg_study
    heartbeat = ["--heartbeat-interval", "1", "--grace-period", "2"]
    n_survivor = 4
    victim = worker(pg_study, tmp_path, 10, *heartbeat)
    survivor = worker(pg_study, tmp_path, n_survivor, *heartbeat)

    def of(proc, trials, state):
        return [
            t for t in trials if t.state == state and t.user_attrs.get("worker", "").endswith(f":{proc.pid}")
        ]

    deadline = time.monotonic() + 120
    while True:  # the moment: both in a trial, some trial finished, the survivor has trials to go
        if victim.poll() is not None:  # it ended by itself: say why
            err = victim.communicate()[1][-3000:]
            pytest.fail(f"the worker to kill exited with {victim.returncode}: {err}")
        assert time.monotonic() < deadline, "no moment to kill the worker"
        trials = pg_trials(pg_study, storage)
        (
            running,
            survivor_done,
        ) = (  # the victim's trial once sampled (its entry is set right after)
            [t for t in of(victim, trials, TrialState.RUNNING) if "entry" in t.user_attrs],
            of(survivor, trials, TrialState.COMPLETE),
        )
        done_before = {t.number: t.value for t in trials if t.state == TrialState.COMPLETE}
        if running and done_before and of(survivor, trials, TrialState.RUNNING):
            if len(survivor_done) > n_survivor - 2:
                pytest.fail("the survivor got too far ahead to test a retry")
            # Freeze both, then make sure the victim's trial did not finish since the poll.
            survivor.send_signal(signal.SIGSTOP)
            victim.send_signal(signal.SIGSTOP)
            now = {t.number: t.state for t in pg_trials(pg_study, storage)}
            if all(now[t.number] == TrialState.RUNNING for t in running):
                break
            victim.send_signal(signal.SIGCONT)
            survivor.send_signal(signal.SIGCONT)
        time.sleep(0.2)
    # Kill the victim mid-trial. The survivor stays paused past the grace period (a slow trial, as
    # it were), so that the victim's heartbeat is stale when the survivor asks for its next trial.
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    time.sleep(3.5)
    survivor.send_signal(signal.SIGCONT)
    (killed,) = running
    summary, out = finish(survivor)
    trials = pg_trials(pg_study, storage)
    assert trials[killed.number].state == TrialState.FAIL
    (retry,) = [t for t in trials if t.system_attrs.get("failed_trial") == killed.number]
    assert retry.state == TrialState.COMPLETE and retry.params == killed.params
    assert retry.user_attrs["worker"] == summary["worker"] != killed.user_attrs["worker"]
    assert retry.number in summary["ran"] and len(summary["ran"]) == n_survivor
    assert f"trial {retry.number} COMPLETE (retry of trial {killed.number})" in out
    for number, value in done_before.items():  # no finished trial lost
        assert trials[number].state == TrialState.COMPLETE and trials[number].value == value
    assert not [t for t in trials if t.state in (TrialState.RUNNING, TrialState.WAITING)]


@pytest.mark.parametrize("name", ["../../x", "a/b", "..", "."])
def test_a_study_name_is_one_folder_name(name, tmp_path, monkeypatch):
    (tmp_path / "cwd").mkdir()
    monkeypatch.chdir(tmp_path / "cwd")
    with pytest.raises(
        SystemExit, match=r"--study-name .*: a study name is also its folder's name under studies/"
    ):
        tuning.main(["--study-name", name, "--n-trials", "1", *FAST])
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["cwd"]  # nothing written, in studies/ or above


def test_report_only_needs_an_existing_study(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    with pytest.raises(
        SystemExit, match=r"--n-trials 0 reports on an existing study; storage 'studies/journal.log'"
    ):
        tuning.main(["--study-name", "s", "--n-trials", "0", *FAST])
    assert not (tmp_path / "studies").exists()
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    tuning.open_study(storage, "shared-td3-local-300", tuning.StudySetup("shared", "td3", "local", BUDGET))
    with pytest.raises(
        SystemExit, match=r"has no study 'shared-td3-local-30'; it has \['shared-td3-local-300'\]"
    ):
        tuning.main(["--study-name", "shared-td3-local-30", "--n-trials", "0", *FAST])  # a typo
    assert optuna.get_all_study_names(storage) == ["shared-td3-local-300"]  # none made by the typo
    optuna.create_study(storage=storage, study_name="other")  # empty, made by another program
    with pytest.raises(SystemExit, match=r"study 'other' records no setup: it was not made by tune.py"):
        tuning.main(["--study-name", "other", "--n-trials", "0", *FAST])
    assert optuna.load_study(study_name="other", storage=storage).user_attrs == {}  # a report writes nothing
    assert tuning.main(["--n-trials", "0", *FAST])["trials"] == 0  # the study itself: reported
    entry = tuning.project_entry("joint", "maddpg")
    made = tuning.StudySetup("joint", "maddpg", "local", 5000, 3, 60.0, space="entry", entry=entry)
    tuning.open_study(storage, "m", made)
    summary = tuning.main(["--study-name", "m", "--n-trials", "0", "--no-progress-bar"])  # no setup flags
    assert summary["setup"] == dataclasses.asdict(made)
    (baseline,) = optuna.load_study(study_name="m", storage=storage).trials  # queued by the study's maker
    assert baseline.state == TrialState.WAITING and baseline.user_attrs == {"baseline": True}


def test_a_study_of_an_older_tune_py_is_joined_and_a_changed_entry_refused(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    old = optuna.create_study(storage=storage, study_name="old", direction="minimize")
    setup = dataclasses.asdict(tuning.StudySetup("shared", "td3", "local", BUDGET))
    old.set_user_attr("setup", {k: v for k, v in setup.items() if k not in ("space", "entry")})
    assert tuning.open_study(storage, "old", tuning.StudySetup("shared", "td3", "local", BUDGET))
    entry = tuning.project_entry("shared", "ddpg")
    argv = ["--study-name", "e", "--algo", "ddpg", "--space", "entry", "--n-trials", "1", *FAST]
    tuning.open_study(storage, "e", tuning.check_args(tuning.parser().parse_args(argv)))
    wide = ["--study-name", "w", "--algo", "ddpg", "--n-trials", "1", *FAST]  # the entry is its base
    tuning.open_study(storage, "w", tuning.check_args(tuning.parser().parse_args(wide)))
    monkeypatch.setattr(tuning, "project_entry", lambda view, algo: {**entry, "tau": 0.01})
    for args in (argv, wide):
        with pytest.raises(SystemExit) as e:
            tuning.main(args)
        assert "entry (the study's zoo entry) changed: tau 0.005 -> 0.01" in str(e.value.code)
    assert [t.state for t in optuna.load_study(study_name="e", storage=storage).trials] == [
        TrialState.WAITING
    ]


def test_a_study_keeps_its_reports_per_seed_and_an_older_one_reports_once_a_seed(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    old = optuna.create_study(storage=storage, study_name="old", direction="minimize")
    setup = dataclasses.asdict(tuning.StudySetup("shared", "td3", "local", BUDGET, seeds=1))
    old.set_user_attr("setup", {k: v for k, v in setup.items() if k != "reports_per_seed"})
    argv = ["--study-name", "old", "--n-trials", "1", "--pruner", "none", *FAST, *ONE_SEED]
    summary = tuning.main(argv)  # no flag: the study's own, 1 for a study older than the option
    assert summary["setup"]["reports_per_seed"] == 1
    (trial,) = optuna.load_study(study_name="old", storage=storage).trials
    assert list(trial.intermediate_values) == [1]
    with pytest.raises(SystemExit) as e:
        tuning.main([*argv, "--reports-per-seed", "4"])
    assert "reports_per_seed=1 (not 4)" in str(e.value.code)
    two = tuning.StudySetup("shared", "td3", "local", BUDGET, seeds=1, reports_per_seed=2)
    tuning.open_study(storage, "two", two)
    summary = tuning.main([*argv[:1], "two", *argv[2:]])  # no flag: the study's 2
    assert summary["setup"]["reports_per_seed"] == 2
    (trial,) = optuna.load_study(study_name="two", storage=storage).trials
    assert list(trial.intermediate_values) == [1, 2]


def test_a_study_keeps_its_seeds_per_trial(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    entry = tuning.project_entry("shared", "td3")
    tuning.open_study(
        storage, "two", tuning.StudySetup("shared", "td3", "local", BUDGET, 2, entry=entry, seed=0)
    )
    argv = ["--study-name", "two", "--n-trials", "1", "--pruner", "none", "--n-timesteps", str(BUDGET)]
    argv += ["--no-progress-bar"]
    summary = tuning.main(argv)  # no flag: the study's own 2 seeds, not a new study's 5
    assert summary["setup"]["seeds"] == 2
    (trial,) = load(tmp_path, summary).trials
    assert [r["seed"] for r in trial.user_attrs["runs"]] == [0, 1]
    with pytest.raises(SystemExit) as e:
        tuning.main([*argv, "--seeds-per-trial", "5"])
    assert "seeds=2 (not 5)" in str(e.value.code)
    with pytest.raises(SystemExit) as e:
        tuning.main([*argv, "--seeds-per-trial", "0"])
    assert "--seeds-per-trial 0: must be > 0" in str(e.value.code)


def test_the_last_seed_is_checked_against_the_studys_own_seeds_per_trial(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    last = 2**31 - 1
    argv = ["--n-trials", "1", "--n-timesteps", str(BUDGET), "--no-progress-bar"]
    with pytest.raises(SystemExit) as e:  # a new study: 5 seeds, the last past MAX_SEED
        tuning.main([*argv, "--study-name", "new", "--seed", str(last - 3)])
    assert f"--seed {last - 3} with 5 seeds per trial: a trial's last seed must be <= {last}" in str(
        e.value.code
    )
    assert "new" not in optuna.get_all_study_names(storage)  # the refused study is not kept
    entry = tuning.project_entry("shared", "td3")
    two = tuning.StudySetup("shared", "td3", "local", BUDGET, 2, entry=entry, seed=last - 1)
    tuning.open_study(storage, "two", two)  # its 2 seeds end at MAX_SEED
    summary = tuning.main(["--study-name", "two", "--n-trials", "0", "--seed", str(last - 1)])
    assert summary["setup"]["seeds"] == 2 and summary["setup"]["seed"] == last - 1


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_study_exits_with_the_signals_code(signum, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)

    def signalled_trial(trial, setup, seed, folder):
        os.kill(os.getpid(), signum)  # as if during training: asked to stop, the trial ends
        return 0.0

    monkeypatch.setattr(tuning, "run_trial", signalled_trial)
    with pytest.raises(SystemExit) as e:
        tuning.main(["--n-trials", "5", *FAST])
    assert e.value.code == 128 + signum
    out = capsys.readouterr().out
    summary = json.loads(out.strip().splitlines()[-1])
    assert summary["interrupted"] == signal.Signals(signum).name and summary["ran"] == [0]  # no more trials
    assert f"interrupted ({signal.Signals(signum).name})" in out


def test_a_signal_between_two_trials_trains_nothing_more(tmp_path, monkeypatch, capsys):
    """A signal after one trial's end-of-trial check (here: while the next one is sampled) stops the
    study before the next trial trains; that trial, with nothing in it, is not queued again."""
    monkeypatch.chdir(tmp_path)
    trained = []

    class SignalWhileSampling(optuna.samplers.RandomSampler):
        def before_trial(self, study, trial):
            if trial.number == 1:
                os.kill(os.getpid(), signal.SIGTERM)
            super().before_trial(study, trial)

    monkeypatch.setattr(tuning, "make_sampler", lambda *args: SignalWhileSampling(seed=0))
    monkeypatch.setattr(
        tuning,
        "run_trial",
        lambda trial, s, seed, f: (
            trained.append(trial.number) or trial.suggest_float("learning_rate", 1e-5, 1e-3)
        ),
    )
    with pytest.raises(SystemExit) as e:
        tuning.main(["--n-trials", "5", *FAST])
    assert e.value.code == 128 + signal.SIGTERM and trained == [0]
    out = capsys.readouterr().out
    assert "interrupted (SIGTERM)" in out and "queued again" not in out
    states = [t.state for t in load(tmp_path, json.loads(out.strip().splitlines()[-1])).trials]
    assert states == [TrialState.COMPLETE, TrialState.FAIL]


def test_a_trial_cut_short_by_an_interrupt_is_queued_again_and_runs_first(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)

    def cut_trial(trial, setup, seed, folder):  # sampled, then what training raises on a stop request
        trial.suggest_float("learning_rate", 1e-5, 1e-3)
        raise Interrupted(signal.SIGTERM)

    monkeypatch.setattr(tuning, "run_trial", cut_trial)
    with pytest.raises(SystemExit) as e:
        tuning.main(["--n-trials", "5", *FAST])
    assert e.value.code == 128 + signal.SIGTERM
    assert "trial 0 was cut short (FAIL): queued again" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # its copy cut short too: past --max-retry, not queued again
        tuning.main(["--n-trials", "5", "--max-retry", "1", *FAST])
    assert "trial 1 was cut short (FAIL), 1 retries already: not queued again" in capsys.readouterr().out
    with pytest.raises(SystemExit):  # with retries left, it is
        tuning.main(["--n-trials", "5", *FAST])
    assert "trial 2 was cut short (FAIL): queued again" in capsys.readouterr().out
    monkeypatch.setattr(
        tuning, "run_trial", lambda trial, s, seed, f: trial.suggest_float("learning_rate", 1e-5, 1e-3)
    )
    summary = tuning.main(["--n-trials", "1", *FAST])
    *cut, retry = load(tmp_path, summary).trials
    assert [t.state for t in cut] == [TrialState.FAIL] * 3 and retry.state == TrialState.COMPLETE
    assert cut[1].system_attrs["retry_history"] == [0]  # trial 1 was trial 0's copy; trial 2 a new one
    assert summary["ran"] == [3] and retry.system_attrs["retry_history"] == [2]
    assert retry.params == cut[2].params != {} and retry.value == cut[2].params["learning_rate"]
    assert retry.system_attrs["failed_trial"] == 2 and cut[1].params == cut[0].params
    assert "trial 3 COMPLETE (retry of trial 2)" in capsys.readouterr().out
    table = (tmp_path / summary["table"]).read_text()  # trials.md names each cut trial's copy
    assert "| 0 | FAIL, retried as trial 1 | - | - | - | - |" in table
    assert "| 1 | FAIL | - | - | - | - |" in table  # past --max-retry: no copy
    assert "| 2 | FAIL, retried as trial 3 | - | - | - | - |" in table


def test_a_journal_trial_whose_worker_was_killed_is_failed_and_redone(tmp_path, monkeypatch, capsys):
    """No heartbeats in a journal file: a RUNNING trial of a gone process of this machine (SIGKILL)
    becomes FAIL when the next worker starts, which runs its copy first."""
    monkeypatch.chdir(tmp_path)
    storage = storages.open_storage(tuning.DEFAULT_STORAGE)
    study, _ = tuning.open_study(storage, "s", tuning.StudySetup("shared", "td3", "local", BUDGET, seeds=2))
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    killed = study.ask()
    killed.suggest_float("learning_rate", 1e-5, 1e-3)
    killed.set_user_attr("worker", f"{socket.gethostname()}:{dead.pid}")
    storage.set_trial_system_attr(killed._trial_id, "completed_rung_0", 1.0)  # Hyperband's record
    monkeypatch.setattr(
        tuning, "run_trial", lambda trial, s, seed, f: trial.suggest_float("learning_rate", 1e-5, 1e-3)
    )
    summary = tuning.main(["--study-name", "s", "--n-trials", "1", *FAST])
    first, redo = load(tmp_path, summary).trials
    assert first.state == TrialState.FAIL and redo.state == TrialState.COMPLETE
    assert redo.params == first.params and redo.system_attrs["failed_trial"] == first.number
    assert "worker" not in redo.user_attrs  # the copy is not the dead worker's: no one fails it again
    assert "completed_rung_0" not in redo.system_attrs  # the copy passes the pruner's rungs itself
    out = capsys.readouterr().out
    assert "trial 0: its worker process is gone: FAIL, queued again" in out
    assert "trial 1 COMPLETE (retry of trial 0)" in out


def test_a_trial_that_fails_before_its_first_episode_shows_the_real_error(tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    sample_with_callback(monkeypatch, "tests.conftest.FailBeforeTraining")
    summary = tuning.main(["--n-trials", "1", "--pruner", "none", *FAST])
    (trial,) = load(tmp_path, summary).trials
    assert trial.state == TrialState.FAIL
    assert trial.user_attrs["error"] == "RuntimeError: the callback failed before the first episode"
    line = next(line for line in capsys.readouterr().out.splitlines() if line.startswith("trial 0 FAIL"))
    assert "[RuntimeError: the callback failed before the first episode]" in line


def test_a_study_folder_and_an_export_are_never_another_studys(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    setup = tuning.StudySetup("shared", "td3", "local", BUDGET)
    tuning.open_study(storages.open_storage(tuning.DEFAULT_STORAGE), "s", setup)
    tuning.main(["--study-name", "s", "--n-trials", "0", "--no-progress-bar"])  # its folder: studies/s
    marker = json.loads((tmp_path / "studies" / "s" / "study.json").read_text())
    assert marker == {"study": "s", "storage": "../journal.log"}  # relative: the project may move
    tuning.open_study(storages.open_storage("other.log"), "s", setup)  # the same name, another storage
    report = ["--study-name", "s", "--storage", "other.log", "--n-trials", "0", "--no-progress-bar"]
    with pytest.raises(
        SystemExit, match=r"--out 'studies/s' holds the trials of study 's' in '../journal.log'"
    ):
        tuning.main(report)  # its trial files would overwrite the first study's
    tuning.main([*report, "--out", "o"])
    assert json.loads((tmp_path / "o" / "study.json").read_text())["storage"] == "../other.log"
    shutil.copytree(tmp_path, tmp_path.parent / "moved")  # the project, elsewhere: the same study
    monkeypatch.chdir(tmp_path.parent / "moved")
    tuning.main(["--study-name", "s", "--n-trials", "0", "--no-progress-bar"])
    (tmp_path / "o" / "study.json").write_text("")  # damaged: refused, naming it
    monkeypatch.chdir(tmp_path)
    with pytest.raises(SystemExit, match=r"--out 'o': o/study.json is not a study folder's marker"):
        tuning.main([*report, "--out", "o"])
    same = ["postgresql+psycopg2://u:pw@h/db?connect_timeout=3", "postgresql://u@h:5432/db"]
    assert len({tuning.storage_identity(spec, tmp_path) for spec in same}) == 1
    mine = tmp_path / "mine.yml"  # an earlier export of this study: replaced by the next
    mine.write_text(
        "# TD3 on the shared view (local observations), tuned by tune.py:\n# study 's', trial 0 of 1\n"
    )
    tuning.check_outputs(tmp_path / "o3", mine, "s", "other.log")
    with pytest.raises(
        tuning.TuneError, match="--export '.*mine.yml' exists and is not an export of study 't'"
    ):
        tuning.check_outputs(tmp_path / "o2", mine, "t", "other.log")


def test_of_two_studies_started_into_one_folder_at_once_the_second_is_refused(tmp_path):
    folder = tmp_path / "o"
    claims = [tuning.check_outputs(folder, None, name, "j.log") for name in ("a", "b")]  # no marker yet
    claims[0]()
    with pytest.raises(tuning.TuneError, match=r"--out '.*o' holds the trials of study 'a'"):
        claims[1]()
    claims[0]()  # its own: accepted
    assert json.loads((folder / "study.json").read_text())["study"] == "a"
    assert [p.name for p in folder.iterdir()] == ["study.json"]  # no partial marker left


def test_the_entry_space_reads_a_noise_callback_without_sigma_at_its_default():
    entry = tuning.project_entry("shared", "ddpg")
    entry["callback"] = ["sb3_tennis.callbacks.ActionNoiseCallback", *entry["callback"][1:]]
    assert tuning.entry_values(entry, "ddpg")["noise_sigma"] == 0.2


def test_a_sqlite_url_with_a_query_is_its_file():
    assert storages.storage_file("sqlite:///sub/x.db?timeout=30") == Path("sub/x.db")
    assert storages.storage_file("postgresql://u@h/db") is None
    assert storages.storage_file("j.log") == Path("j.log")


def test_a_storage_folder_is_made_or_refused_by_name_and_a_journal_ignores_heartbeats(tmp_path):
    storages.open_storage(str(tmp_path / "new" / "j.log"), 30, 20)  # no heartbeats: any grace period
    assert (tmp_path / "new").is_dir()
    storages.open_storage(f"sqlite:///{tmp_path}/sub/x.db")
    assert (tmp_path / "sub" / "x.db").is_file()
    with pytest.raises(storages.StorageError, match=r"storage '/proc/nope/j.log': cannot make its folder"):
        storages.open_storage("/proc/nope/j.log")


def test_a_stale_heartbeats_trial_says_whether_it_is_queued_again(tmp_path, capsys):
    storage = storages.open_storage(f"sqlite:///{tmp_path}/h.db", 1, 2, max_retry=1)
    study = optuna.create_study(storage=storage, study_name="h")
    x = optuna.distributions.FloatDistribution(0.0, 1.0)
    study.add_trial(optuna.create_trial(state=TrialState.FAIL, params={"x": 0.5}, distributions={"x": x}))
    callback = storage.get_heartbeat_stale_trial_callback()  # as Optuna calls it on a stale trial
    callback(study, study.trials[0])
    callback(study, study.trials[1])  # the copy's: past --max-retry 1
    out = capsys.readouterr().out
    assert "trial 0: its heartbeat is stale: FAIL, queued again" in out
    assert "trial 1: its heartbeat is stale: FAIL, 1 retries already: not queued again" in out
    assert len(study.trials) == 2


@pytest.mark.slow
def test_a_sampler_seed_repeats_the_study(tmp_path, monkeypatch):
    pids = iter([101, 202])  # two processes: without --sampler-seed, two samplers apart
    monkeypatch.setattr(tuning, "sampler_seed", lambda seed: seed + next(pids))
    params = []
    for folder in ("a", "b"):
        (tmp_path / folder).mkdir()
        monkeypatch.chdir(tmp_path / folder)
        seeded = ["--sampler", "random", "--sampler-seed", "7", "--pruner", "none"]
        summary = tuning.main(["--n-trials", "2", *seeded, *FAST, *ONE_SEED])
        params.append([t.params for t in load(tmp_path / folder, summary).trials])
    assert params[0] == params[1] and params[0][0] != params[0][1]
