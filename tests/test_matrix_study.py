"""The matrix as an Optuna study (benchmarks/matrix_study.py): workers on one storage, a killed one."""

import json
import os
import re
import signal
import socket
import subprocess
import sys
import time
import uuid
from pathlib import Path

import optuna
import pytest

from benchmarks import compare_setups as cs
from benchmarks import matrix_study as ms
from benchmarks.matrix import BY_NAME, CSV_COLUMNS, BenchSetup, Caps, collect
from sb3_tennis import storages
from tests.conftest import service_missing

ROOT = Path(__file__).resolve().parents[1]
PG_URL = os.environ.get("TUNE_TEST_POSTGRES", "postgresql://postgres@127.0.0.1:5432/test")
SETUPS = ["shared-ddpg", "selfplay-ddpg"]
TrialState = optuna.trial.TrialState


def journal_matrix(tmp_path, seeds=(0, 1), caps=None):
    caps = caps or Caps(400)
    setups = [BY_NAME[n] for n in SETUPS]
    return ms.open_matrix(
        storages.open_storage(str(tmp_path / "journal.log")), "m", setups, seeds, caps, 0, True
    )


def test_the_grid_runs_seed_by_seed_in_the_matrix_order(tmp_path):
    study = journal_matrix(tmp_path)
    assert ms.points(study) == [
        ("shared-ddpg", 0),
        ("selfplay-ddpg", 0),
        ("shared-ddpg", 1),
        ("selfplay-ddpg", 1),
    ]
    sampled = []

    def objective(trial):  # what the sampler hands out, without training
        sampled.append(
            (trial.suggest_categorical("setup", SETUPS), trial.suggest_categorical("seed", [0, 1]))
        )
        return 1.0

    study.optimize(objective, n_trials=4)
    assert sampled == ms.points(study)
    assert ms.progress(study)["done"] == set(sampled) and not ms.progress(study)["todo"]


def test_trials_started_at_once_get_different_points_and_an_empty_failed_one_holds_none(tmp_path):
    """Workers that start trials at the same moment (both asked before either samples) get
    different points; a trial that failed before sampling holds none; an exhausted grid runs none."""
    study = journal_matrix(tmp_path)
    first, second = study.ask(), study.ask()  # two workers, at once
    lost = study.ask()
    study.tell(lost, state=TrialState.FAIL)  # killed before it sampled: its point goes to the next
    third = study.ask()

    def sample(trial):
        return (trial.suggest_categorical("setup", SETUPS), trial.suggest_categorical("seed", [0, 1]))

    assert [sample(t) for t in (second, first, third)] == [ms.points(study)[i] for i in (1, 0, 2)]
    assert ms.progress(study)["running"] == set(ms.points(study)[:3])
    fourth, extra = study.ask(), study.ask()
    assert sample(fourth) == ms.points(study)[3]
    with pytest.raises(ms.GridExhausted):
        sample(extra)


def test_a_worker_with_other_settings_is_refused_naming_them(tmp_path):
    journal_matrix(tmp_path)
    with pytest.raises(ValueError, match=r"cap_episodes: the study has None, this worker 100"):
        journal_matrix(tmp_path, caps=Caps(400, episodes=100))
    with pytest.raises(
        ValueError, match=r"grid: the study has .*'seed': \[0, 1\].*this worker .*'seed': \[0\]"
    ):
        journal_matrix(tmp_path, seeds=(0,))
    journal_matrix(tmp_path)  # the same settings: the same study


def test_a_worker_is_refused_once_a_setups_zoo_entry_changed(tmp_path, monkeypatch):
    journal_matrix(tmp_path)
    entry = BenchSetup.entry
    tau = entry(BY_NAME["shared-ddpg"])["tau"]

    def edited(setup):  # zoo_configs/ddpg.yml's shared entry, edited after the study began
        return {**entry(setup), "tau": 2 * tau} if setup.name == "shared-ddpg" else entry(setup)

    monkeypatch.setattr(BenchSetup, "entry", edited)
    changed = re.escape(f"entries changed since the study began (shared-ddpg: tau {tau!r} -> {2 * tau!r})")
    with pytest.raises(ValueError, match=changed):
        journal_matrix(tmp_path)
    monkeypatch.undo()
    journal_matrix(tmp_path)  # the entries as they were: the same study


def test_a_dead_local_workers_run_is_failed_and_queued_again_on_a_journal(tmp_path):
    study = journal_matrix(tmp_path)
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    live = subprocess.Popen([sys.executable, "-c", "import time; time.sleep(60)"])
    host = socket.gethostname()
    started = storages.process_started(live.pid)
    assert started is not None
    trials = []
    # a gone process; a live one; a gone one whose pid the live one got (another start)
    for pid, start in ((dead.pid, None), (live.pid, started), (live.pid, started - 1)):
        trial = study.ask()
        trial.suggest_categorical("setup", SETUPS), trial.suggest_categorical("seed", [0, 1])
        trial.set_user_attr("worker", f"{host}:{pid}")
        trial.set_user_attr("worker_started", start)
        trials.append(trial)
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    try:
        assert storages.fail_dead_workers(study, storage) == {trials[0].number: True, trials[2].number: True}
    finally:
        live.kill()
    states = {t.number: t.state for t in study.get_trials()}
    assert states[trials[0].number] == TrialState.FAIL and states[trials[1].number] == TrialState.RUNNING
    assert states[trials[2].number] == TrialState.FAIL
    retries = [t for t in study.get_trials() if t.state == TrialState.WAITING]
    assert [r.params for r in retries] == [study.trials[t.number].params for t in (trials[0], trials[2])]
    assert all("worker_started" not in r.user_attrs for r in retries)  # the copies are no one's yet
    assert ms.progress(study)["waiting"] == {ms._point(r) for r in retries}
    assert storages.fail_dead_workers(study, storage) == {}  # once
    reused = study.ask()  # a dead process's trial that names this one's pid, given again (a restart)
    reused.set_user_attr("worker", f"{host}:{os.getpid()}")
    assert storages.fail_dead_workers(study, storage) == {reused.number: True}
    with_one = study.ask()  # another dead worker's trial, failed by a second worker at the same moment
    with_one.set_user_attr("worker", f"{host}:{dead.pid}")

    def failed_first(*args):
        raise optuna.exceptions.UpdateFinishedTrialError("finished by another worker")

    storage.set_trial_state_values = failed_first
    before = study.get_trials()
    assert storages.fail_dead_workers(study, storage) == {}  # that worker queues the copy, not this one
    assert study.get_trials() == before


def test_a_trial_whose_worker_died_before_naming_itself_is_failed_once_it_is_old(tmp_path, monkeypatch):
    study = journal_matrix(tmp_path)
    unnamed = study.ask()  # RUNNING, and no worker named: killed between ask() and mark_worker, or not yet
    unnamed.suggest_categorical("setup", SETUPS), unnamed.suggest_categorical("seed", [0, 1])
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    assert storages.fail_dead_workers(study, storage) == {}  # a live worker names itself within moments
    monkeypatch.setattr(storages, "UNMARKED_AFTER", 0)
    assert storages.fail_dead_workers(study, storage) == {unnamed.number: True}
    retry = study.get_trials(states=(TrialState.WAITING,))
    assert [r.params for r in retry] == [study.trials[unnamed.number].params]


@pytest.mark.slow
def test_a_run_queued_again_keeps_the_grid_order_and_an_interrupt_anywhere_queues_it(tmp_path, monkeypatch):
    """A Ctrl-C outside training (here: as a run starts) queues the run again; its copy runs first,
    then the grid goes on in its order: the copy takes a trial number, and the point of that number
    is not pushed to the end."""
    study = journal_matrix(tmp_path, seeds=(0, 1, 2))
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    launched = []

    def launch(bench, seed, *args, **kwargs):
        launched.append((bench.name, seed))
        if len(launched) == 1:
            raise KeyboardInterrupt  # not training's Interrupted: before the run's training began

    monkeypatch.setattr(ms, "launch", launch)  # no training: the test is about the order
    monkeypatch.setattr(ms, "read_run", lambda folder: dict.fromkeys(ms.CSV_COLUMNS, 1))
    monkeypatch.setattr(ms, "read_scores", lambda path, episodes=None: {"score": []})
    with pytest.raises(KeyboardInterrupt):
        ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=lambda s: None)
    assert ms.progress(study)["waiting"] == {("shared-ddpg", 0)}
    assert ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=lambda s: None) == 6
    assert launched == [ms.points(study)[0], *ms.points(study)]
    assert ms.progress(study)["done"] == set(ms.points(study))


def test_a_worker_with_max_runs_stops_between_runs_and_the_next_worker_goes_on(tmp_path, monkeypatch):
    study = journal_matrix(tmp_path)
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    launched = []
    monkeypatch.setattr(ms, "launch", lambda bench, seed, *a, **k: launched.append((bench.name, seed)))
    monkeypatch.setattr(ms, "read_run", lambda folder: dict.fromkeys(ms.CSV_COLUMNS, 1))
    monkeypatch.setattr(ms, "read_scores", lambda path, episodes=None: {"score": []})
    logged = []
    assert ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=logged.append, max_runs=2) == 2
    assert launched == ms.points(study)[:2] and "--max-runs 2 reached" in logged[-1]
    state = ms.progress(study)
    assert state["done"] == set(ms.points(study)[:2]) and not state["running"] and not state["waiting"]
    assert ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=logged.append) == 2
    assert launched == ms.points(study) and ms.progress(study)["done"] == set(ms.points(study))


def test_a_run_that_raised_is_logged_and_queued_again_up_to_its_retries(tmp_path, monkeypatch):
    """An error in a run (a full disk, a bad checkpoint) fails its trial only: the worker logs it and
    queues a copy (MAX_RETRY in all); a worker whose runs fail twice in a row stops, so that one broken
    worker does not use up the grid's retries; --retry-failed queues a failed point anew."""
    study = journal_matrix(tmp_path, seeds=(0,))
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    launched, broken = [], {"shared-ddpg"}

    def launch(bench, seed, *args, **kwargs):
        launched.append((bench.name, seed))
        if bench.name in broken:
            raise OSError("no space left on device")

    monkeypatch.setattr(ms, "launch", launch)
    monkeypatch.setattr(ms, "read_run", lambda folder: dict.fromkeys(ms.CSV_COLUMNS, 1))
    monkeypatch.setattr(ms, "read_scores", lambda path, episodes=None: {"score": []})
    logged = []

    def work():
        return ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=logged.append)

    assert work() == ms.FAILED_IN_A_ROW == 2 and "last 2 runs failed: it stops" in logged[-1]
    assert launched == [("shared-ddpg", 0)] * 2  # its copy first, then it stopped
    assert work() == 2 and work() == 1  # the point's last two tries, then the rest of the grid
    assert launched.count(("shared-ddpg", 0)) == 1 + ms.MAX_RETRY and launched[-1] == ("selfplay-ddpg", 0)
    failures = [line for line in logged if "failed (OSError: no space left on device)" in line]
    assert len(failures) == 1 + ms.MAX_RETRY
    assert all("queued again" in line for line in failures[:-1]) and "not queued again" in failures[-1]
    state = ms.progress(study)
    assert state["failed"] == {("shared-ddpg", 0)} and state["done"] == {("selfplay-ddpg", 0)}
    assert "1 failed: [('shared-ddpg', 0)]" in logged[-1]
    broken.clear()  # fixed: the failed point is queued again, and runs
    assert ms.retry_failed(study, log=logged.append) == [("shared-ddpg", 0)]
    assert work() == 1 and ms.progress(study)["done"] == {("shared-ddpg", 0), ("selfplay-ddpg", 0)}
    assert ms.retry_failed(study, log=logged.append) == []


def test_a_second_copy_of_a_finished_run_runs_nothing_and_counts_as_no_run(tmp_path, monkeypatch):
    study = journal_matrix(tmp_path, seeds=(0,))
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    launched = []
    monkeypatch.setattr(ms, "launch", lambda bench, seed, *a, **k: launched.append((bench.name, seed)))
    monkeypatch.setattr(ms, "read_run", lambda folder: dict.fromkeys(ms.CSV_COLUMNS, 1))
    monkeypatch.setattr(ms, "read_scores", lambda path, episodes=None: {"score": []})
    assert ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=lambda s: None, max_runs=1) == 1
    study.enqueue_trial({"setup": "shared-ddpg", "seed": 0})  # queued twice (a kill between two writes)
    assert ms.work(study, storage, tmp_path / "out", Caps(400), 0, True, log=lambda s: None, max_runs=1) == 1
    assert launched == [("shared-ddpg", 0), ("selfplay-ddpg", 0)]  # the copy ran nothing, the grid went on
    assert [t.state for t in study.get_trials()] == [
        TrialState.COMPLETE,
        TrialState.PRUNED,
        TrialState.COMPLETE,
    ]


def test_a_study_of_another_kind_is_refused_and_a_folder_of_other_caps_is_not_counted(tmp_path, monkeypatch):
    monkeypatch.setattr(ms, "SETTINGS_WAIT", 0.3)  # the empty study below: after the wait, ours
    storage = storages.open_storage(str(tmp_path / "journal.log"))
    other = optuna.create_study(study_name="m", storage=storage)
    other.optimize(lambda t: t.suggest_float("x", 0, 1), n_trials=1)  # a tune.py-like study
    with pytest.raises(ValueError, match="study 'm' holds trials but no matrix settings"):
        journal_matrix(tmp_path)
    with pytest.raises(SystemExit, match="study 'm' in .* is not a matrix study"):
        cs.main(["--storage", str(tmp_path / "journal.log"), "--study-name", "m", "--report"])
    optuna.create_study(study_name="empty", storage=storage)  # its creator died before the settings
    setups = [BY_NAME[n] for n in SETUPS]
    study = ms.open_matrix(storage, "empty", setups, (0,), Caps(400), 0, True)
    assert study.user_attrs["matrix"]["grid"] == ms.grid(setups, (0,))

    out = tmp_path / "out"
    ms.launch(BY_NAME["shared-ddpg"], 0, out, Caps(400), 0, True, verbose=0, log=lambda s: None)
    before = (out / "shared-ddpg" / "seed0" / "bench.json").read_text()
    with pytest.raises(ValueError, match=r"holds a run made with the caps \{'cap': 400.*not \{'cap': 800"):
        ms.launch(BY_NAME["shared-ddpg"], 0, out, Caps(800), 0, True, log=lambda s: None, exact=True)
    assert (out / "shared-ddpg" / "seed0" / "bench.json").read_text() == before


def test_the_report_from_a_journal_study_is_the_report_from_its_run_folders(tmp_path):
    out = tmp_path / "out"
    args = ["--smoke", "--only", *SETUPS, "--storage", str(tmp_path / "j.log"), "--out", str(out)]
    cs.main(args)
    study = optuna.load_study(
        study_name=ms.DEFAULT_STUDY, storage=storages.open_storage(str(tmp_path / "j.log"))
    )
    stored, local = ms.rows(study), collect(out)
    assert [(r["setup"], r["seed"]) for r in stored] == [(n, 0) for n in SETUPS]
    for s, row in zip(stored, local):
        assert len(s.pop("scores")) == row["episodes"] > 0
        assert s == {k: row[k] for k in s}
    trials = study.get_trials()
    assert [t.value for t in trials] == [float(r["env_steps"]) for r in local]  # unsolved: steps played
    cs.main([*args[:-2], "--out", str(tmp_path / "report"), "--report"])  # from the storage, no run folders
    assert cs.read_csv(tmp_path / "report" / "runs.csv") == cs.read_csv(out / "runs.csv")
    assert (tmp_path / "report" / "learning_curves.png").stat().st_size > 0


def test_bad_matrix_study_flags_are_refused(tmp_path):
    for argv, message in [
        (["--study-name", "x"], "--study-name needs --storage"),
        (["--storage", str(tmp_path / "j"), "--run", "maddpg", "--seed", "0"], "--run is one run"),
        (["--storage", str(tmp_path / "j"), "--heartbeat-interval", "0"], "expected seconds >= 1"),
        (["--storage", str(tmp_path / "j"), "--max-runs", "0"], "expected a number of runs >= 1"),
        (["--max-runs", "1"], "--max-runs is a flag of a worker of the matrix study: it needs --storage"),
        (["--grace-period", "5"], "--grace-period is a flag of a worker"),
        (["--retry-failed"], "--retry-failed is a flag of a worker"),
        (
            ["--storage", str(tmp_path / "j"), "--report", "--heartbeat-interval", "2"],
            "--heartbeat-interval is a",
        ),
        (
            ["--storage", str(tmp_path / "j"), "--report", "--cap-episodes", "5"],
            "--cap-episodes is a training flag",
        ),
        (["--publish", "--after-solve", "0"], "--after-solve is a training flag: --publish trains nothing"),
        (["--storage", str(tmp_path / "j"), "--publish", "--seeds", "1"], "--publish publishes every run"),
        (["--storage", str(tmp_path / "j"), "--report"], "--report reads an existing matrix study; storage"),
        (
            ["--storage", str(tmp_path / "j"), "--publish"],
            "--publish reads an existing matrix study; storage",
        ),
    ]:
        with pytest.raises(SystemExit, match=re.escape(message)):
            cs.main(argv)
    assert not (tmp_path / "j").exists()  # no journal made by a refused command
    storages.open_storage(str(tmp_path / "j"))  # an existing storage without the study
    with pytest.raises(SystemExit, match="no study 'nope'"):
        cs.main(["--storage", str(tmp_path / "j"), "--report", "--study-name", "nope"])
    assert optuna.get_all_study_names(storages.open_storage(str(tmp_path / "j"))) == []


# --- two workers on the CI's PostgreSQL, one killed ----------------------------------------------
@pytest.fixture
def pg_matrix():
    try:
        storage = storages.open_storage(PG_URL)
    except storages.StorageError as e:
        service_missing(f"no PostgreSQL server reachable at {PG_URL}: {e}")
    name = f"test-matrix-{uuid.uuid4().hex[:10]}"
    yield name, storage
    try:
        optuna.delete_study(study_name=name, storage=storage)
    except KeyError:
        pass


def worker(name, out):
    cmd = [sys.executable, str(ROOT / "benchmarks" / "compare_setups.py"), "--smoke", "--only", *SETUPS]
    cmd += ["--seeds", "0", "1", "2", "--storage", PG_URL, "--study-name", name, "--out", str(out)]
    cmd += ["--heartbeat-interval", "1", "--grace-period", "3"]
    return subprocess.Popen(cmd, cwd=out.parent, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_a_killed_worker_loses_only_its_run_which_the_other_redoes(pg_matrix, tmp_path):
    name, storage = pg_matrix
    (tmp_path / "a").mkdir(), (tmp_path / "b").mkdir()  # two machines: a run folder each
    victim, survivor = worker(name, tmp_path / "a"), worker(name, tmp_path / "b")

    def trials():
        try:
            return optuna.load_study(study_name=name, storage=storage).get_trials()
        except KeyError:
            return []

    deadline = time.monotonic() + 150
    while True:  # the moment: the victim mid-run, after some run has finished
        assert time.monotonic() < deadline and victim.poll() is None, "no moment to kill the worker"
        now = trials()
        mine = [t for t in now if t.user_attrs.get("worker", "").endswith(f":{victim.pid}")]
        running = [t for t in mine if t.state == TrialState.RUNNING and ms._point(t)]  # sampled: point known
        done_before = {t.number: (t.params, t.value) for t in now if t.state == TrialState.COMPLETE}
        if running and done_before:
            break
        time.sleep(0.2)
    victim.send_signal(signal.SIGKILL)
    victim.wait()
    (killed,) = running
    out, err = survivor.communicate(timeout=240)
    assert survivor.returncode == 0, err[-3000:]
    assert "6 of 6 runs done" in out
    after = trials()
    assert after[killed.number].state == TrialState.FAIL
    (retry,) = [t for t in after if t.system_attrs.get("failed_trial") == killed.number]
    assert retry.state == TrialState.COMPLETE and retry.params == killed.params
    assert retry.user_attrs["worker"].endswith(f":{survivor.pid}")
    for number, (params, value) in done_before.items():  # nothing finished is lost or run again
        assert after[number].state == TrialState.COMPLETE and after[number].value == value
        assert sum(t.params == params and t.state == TrialState.COMPLETE for t in after) == 1
    complete = [t for t in after if t.state == TrialState.COMPLETE]
    assert sorted((t.params["setup"], t.params["seed"]) for t in complete) == sorted(
        (s, seed) for s in SETUPS for seed in (0, 1, 2)
    )
    study = optuna.load_study(study_name=name, storage=storage)
    assert len(ms.rows(study)) == 6 and json.dumps(ms.rows(study))  # the table, from the storage alone


@pytest.mark.slow
def test_a_stopped_worker_queues_its_run_again_and_the_next_one_finishes_it(tmp_path):
    journal, out = tmp_path / "j.log", tmp_path / "out"
    cmd = [sys.executable, str(ROOT / "benchmarks" / "compare_setups.py"), "--smoke", "--only", *SETUPS]
    cmd += ["--seeds", "0", "1", "--storage", str(journal), "--study-name", "m", "--out", str(out)]
    first = subprocess.Popen(cmd, cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while not list(out.glob("*/seed*/scores.csv")):  # a run has begun training
        assert time.monotonic() < deadline and first.poll() is None, "no run to stop"
        time.sleep(0.05)
    first.send_signal(signal.SIGTERM)
    _, err = first.communicate(timeout=120)
    assert first.returncode == 143 and "checkpointed and queued again in study 'm'" in err
    study = optuna.load_study(study_name="m", storage=storages.open_storage(str(journal)))
    (stopped,) = [t for t in study.get_trials() if t.state == TrialState.FAIL]
    (queued,) = [t for t in study.get_trials() if t.state == TrialState.WAITING]
    assert queued.user_attrs["interrupted_trial"] == stopped.number
    assert ms._point(queued) == (stopped.params["setup"], stopped.params["seed"])
    second = subprocess.run(cmd, cwd=tmp_path, capture_output=True, text=True, timeout=300)
    assert second.returncode == 0, second.stderr[-3000:]
    assert "4 of 4 runs done" in second.stdout
    study = optuna.load_study(study_name="m", storage=storages.open_storage(str(journal)))
    done = [t for t in study.get_trials() if t.state == TrialState.COMPLETE]
    assert sorted(ms._point(t) for t in done) == sorted((n, s) for s in (0, 1) for n in SETUPS)
    assert [t for t in done if t.user_attrs.get("interrupted_trial") == stopped.number]


def test_a_report_of_several_studies_is_one_table_and_studies_that_differ_are_refused(tmp_path):
    storage = storages.open_storage(str(tmp_path / "j.log"))
    setups = [BY_NAME[n] for n in SETUPS]

    def study(name, names, seeds, cap=400):
        s = ms.open_matrix(storage, name, [BY_NAME[n] for n in names], seeds, Caps(cap), 0, True)
        for setup, seed in ms.points(s):  # a finished run per point, as a worker records it
            dists = {"seed": optuna.distributions.CategoricalDistribution(seeds),
                     "setup": optuna.distributions.CategoricalDistribution(names)}  # fmt: skip
            row = {**dict.fromkeys(CSV_COLUMNS), "setup": setup, "seed": seed, "view": BY_NAME[setup].view,
                   "algo": BY_NAME[setup].algo, "obs": "local", "status": "capped",
                   "solved": False, "best_mean_100": 0.1, "final_mean_100": 0.1, "episodes": 1,
                   "env_steps": 100 + seed, "gradient_steps": 10, "timesteps": 200, "wall_clock_s": 1.0,
                   "cap": 400, "resumes": 0, "machine": "m"}  # fmt: skip
            trial = optuna.trial.create_trial(
                params={"setup": setup, "seed": seed}, distributions=dists, value=100 + seed,
                user_attrs={"row": row, "scores": [0.1]},
            )  # fmt: skip
            s.add_trial(trial)
        return s

    first, more = study("m", SETUPS, [0, 1]), study("more", SETUPS[:1], [2, 3])
    got = [(r["setup"], r["seed"]) for r in ms.combined_rows([first, more])]
    assert got == [*ms.points(first), ("shared-ddpg", 2), ("shared-ddpg", 3)]
    with pytest.raises(ValueError, match=r"shared-ddpg seed 1 is in the grids of studies 'm' and 'again'"):
        ms.combined_rows([first, study("again", SETUPS[:1], [1])])
    with pytest.raises(ValueError, match=r"study 'capped' has cap 500, study 'm' 400: one report takes"):
        ms.combined_rows([first, study("capped", SETUPS[:1], [4], 500)])
    other = ms.open_matrix(storage, "entry", setups[:1], [5], Caps(400), 0, True)
    other.set_user_attr("matrix", {**other.user_attrs["matrix"], "entries": {"shared-ddpg": {"tau": 1}}})
    with pytest.raises(
        ValueError, match=r"setup 'shared-ddpg' has another zoo_configs/ entry in study 'entry'"
    ):
        ms.combined_rows([first, other])
    out = tmp_path / "report"  # the command: several --study-name for a report, one for a worker
    cs.main(
        ["--storage", str(tmp_path / "j.log"), "--study-name", "m", "more", "--report", "--out", str(out)]
    )
    assert [(r["setup"], int(r["seed"])) for r in cs.read_csv(out / "runs.csv")] == got
    cs.main(["--storage", str(tmp_path / "j.log"), "--study-name", "m", "more", "--report", "--out", str(out),
             "--only", "shared-ddpg", "--seeds", "1", "2"])  # fmt: skip
    assert [(r["setup"], int(r["seed"])) for r in cs.read_csv(out / "runs.csv")] == [
        (SETUPS[0], 1),
        (SETUPS[0], 2),
    ]
    with pytest.raises(SystemExit, match="--study-name m more: a worker works on one study"):
        cs.main(["--smoke", "--storage", str(tmp_path / "j.log"), "--study-name", "m", "more"])
