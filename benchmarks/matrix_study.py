"""The matrix as an Optuna study, for many workers on many machines: one grid point per
(seed, setup), handed out by Optuna's ``GridSampler`` from one storage, each run recorded there.

    python benchmarks/compare_setups.py --storage postgresql://user@db-host/optuna   # on every machine
    python benchmarks/compare_setups.py --storage postgresql://user@db-host/optuna --report

Every worker runs the same command. A trial is one run (``benchmarks.matrix.launch``) in the
worker's own ``--out`` folder; its row of runs.csv and its per-episode scores are stored with the
trial (user attributes ``row`` and ``scores``), so ``--report`` builds the tables and plots from the
storage alone, wherever the run folders are. The trial's value is the court steps to solve (the
court steps played, for a run that did not solve within its caps; ``row["solved"]`` tells which).

The grid is ordered seed by seed. A worker runs the study's oldest queued trial (a stopped or
failed run's copy); a new trial takes the grid's first point that no earlier trial holds
(``OrderedGridSampler``), so a matrix cut short holds whole seeds. A worker stops when every point
has a finished trial. While only runs of other workers are left it waits for them: on a database
storage (RDB: PostgreSQL, MySQL, SQLite) a worker that stops sending heartbeats for
``grace_period`` seconds has its trial marked FAIL, and a copy of it is queued
(``sb3_tennis.storages.retry_trial``) for the next free worker; that worker resumes the run from
its checkpoint where the run folder is on its machine (a shared ``--out``), and starts it again
elsewhere. A journal file has no heartbeats: there, a RUNNING trial of a dead worker process on the
same machine is failed and queued again the same way. A worker stopped by SIGINT or SIGTERM
checkpoints its run, queues it again and exits (130 or 143), at any moment: while it trains, loads
a checkpoint or waits.

The study records the grid, caps and after-solve episodes it was created with, and each setup's
``zoo_configs/`` entry; a worker started with other ones, or after an entry changed, is refused,
naming what differs.
"""

from __future__ import annotations

import time
import warnings
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import optuna

from benchmarks.matrix import BY_NAME, CSV_COLUMNS, BenchSetup, Caps, launch, read_run, run_dir
from sb3_tennis.plot import read_scores
from sb3_tennis.storages import (
    MAX_RETRY,
    fail_dead_workers,
    heartbeat_enabled,
    mark_worker,
    requeued,
    retry_trial,
    wait_for_user_attr,
)
from sb3_tennis.train import Interrupted, stop_signals

DEFAULT_STUDY = "tennis-matrix"
POLL_SECONDS = 5.0  # how often a worker with nothing to do looks for a dead worker's run
FAILED_IN_A_ROW = 2  # runs of one worker failed one after another: the worker stops
SETTINGS_WAIT = 10.0  # seconds a worker waits for a study's creator to record the settings
TrialState = optuna.trial.TrialState


class GridExhausted(optuna.TrialPruned):
    """A new trial found every grid point held by an earlier trial (two workers started the last
    point's trial at once): it runs nothing."""


class OrderedGridSampler(optuna.samplers.GridSampler):
    """Optuna's ``GridSampler`` with its points in the grid's own order (the parameters by sorted
    name: seed, then setup) rather than shuffled, each handed out once: a new trial takes the first
    point that no trial of a lower number holds (:func:`assignments`). That depends only on the
    trials before it, so workers that start trials at the same moment get different points; and a
    queued copy of a stopped run, which takes a trial number, pushes no point to the end, as the
    number-based ``GridSampler`` does."""

    def __init__(self, search_space: dict[str, list[Any]]) -> None:
        super().__init__(search_space, seed=0)
        self._chosen: dict[int, tuple[str, int]] = {}  # this worker's trials: their points

    def before_trial(self, study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:
        pass  # the point is chosen when the trial samples it (GridSampler: by number, here)

    def after_trial(
        self, study: optuna.Study, trial: optuna.trial.FrozenTrial, state: Any, values: Any
    ) -> None:
        pass  # workers stop on the grid's progress (work), not on the sampler's count

    def sample_independent(
        self, study: optuna.Study, trial: optuna.trial.FrozenTrial, param_name: str, distribution: Any
    ) -> Any:
        if trial.number not in self._chosen:
            point = assignments(study).get(trial.number)
            if point is None:
                raise GridExhausted(f"trial {trial.number}: every grid point is held by an earlier trial")
            self._chosen[trial.number] = point
        return dict(zip(("setup", "seed"), self._chosen[trial.number]))[param_name]


def grid(setups: Sequence[BenchSetup], seeds: Sequence[int]) -> dict[str, list[Any]]:
    """The search space of the ``GridSampler``: it orders its points by sorted name, seed first."""
    return {"seed": [int(s) for s in seeds], "setup": [s.name for s in setups]}


def open_matrix(
    storage: optuna.storages.BaseStorage,
    study_name: str,
    setups: Sequence[BenchSetup],
    seeds: Sequence[int],
    caps: Caps,
    after_solve: int,
    smoke: bool,
) -> optuna.Study:
    """Create or load the matrix study on ``storage`` (``sb3_tennis.storages.open_storage``); refuse
    one created with another grid, caps or mode."""
    space = grid(setups, seeds)
    settings = {"grid": space, **caps.record(), "after_solve": after_solve, "smoke": smoke}
    settings["entries"] = {s.name: s.entry() for s in setups}  # what zoo_configs/ gives each setup
    sampler = OrderedGridSampler(space)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
        try:
            study = optuna.create_study(
                storage=storage, study_name=study_name, sampler=sampler, direction="minimize"
            )
            study.set_user_attr("matrix", settings)  # the creator records the settings
        except optuna.exceptions.DuplicatedStudyError:
            study = optuna.load_study(storage=storage, study_name=study_name, sampler=sampler)
    recorded = wait_for_user_attr(study, "matrix", SETTINGS_WAIT)
    if recorded is None and study.get_trials(deepcopy=False):
        raise ValueError(f"study {study_name!r} holds trials but no matrix settings: it is not a matrix "
                         "study (tune.py's?); use another --study-name")  # fmt: skip
    if recorded is None:  # its creator stopped before it recorded them: this worker's are the study's
        study.set_user_attr("matrix", settings)
    elif recorded != settings:
        shown = "; ".join(
            entry_changes(recorded.get(k) or {}, v) if k == "entries"
            else f"{k}: the study has {recorded.get(k)!r}, this worker {v!r}"
            for k, v in settings.items() if recorded.get(k) != v
        )  # fmt: skip
        raise ValueError(f"study {study_name!r} was created with other settings ({shown}): "
                         "start this worker with the study's, or use another --study-name")  # fmt: skip
    return study


def entry_changes(recorded: dict[str, dict[str, Any]], current: dict[str, dict[str, Any]]) -> str:
    """The setups whose zoo_configs/ entry differs from the study's, with the keys that differ."""
    changes = []
    for name, entry in current.items():
        old = recorded.get(name)
        if old is None:
            changes.append(f"{name}: no entry in the study")
        elif old != entry:
            keys = sorted(k for k in {*old, *entry} if old.get(k) != entry.get(k))
            changes.append(f"{name}: {', '.join(f'{k} {old.get(k)!r} -> {entry.get(k)!r}' for k in keys)}")
    return "zoo_configs/ entries changed since the study began (" + "; ".join(changes) + ")"


def points(study: optuna.Study) -> list[tuple[str, int]]:
    """The grid's (setup, seed) points in the order the sampler hands them out."""
    space = study.user_attrs["matrix"]["grid"]
    return [(name, seed) for seed in space["seed"] for name in space["setup"]]


def _point(trial: optuna.trial.FrozenTrial) -> tuple[str, int] | None:
    params = {**trial.params, **trial.system_attrs.get("fixed_params", {})}
    return (params["setup"], int(params["seed"])) if {"setup", "seed"} <= set(params) else None


def assignments(
    study: optuna.Study, trials: Sequence[optuna.trial.FrozenTrial] | None = None
) -> dict[int, tuple[str, int] | None]:
    """Every trial's grid point, by number: the one it ran or is queued with (its parameters, an
    older ``GridSampler``'s ``grid_id``); for an unfinished trial that has not sampled yet, the first
    point in the grid's order that no trial of a lower number holds. A finished trial that never
    sampled holds none. ``trials``: the study's trials, read once by the caller (default: read here)."""
    order = points(study)
    held: set[tuple[str, int]] = set()
    out: dict[int, tuple[str, int] | None] = {}
    for trial in study.get_trials(deepcopy=False) if trials is None else trials:
        point = _point(trial)
        if point is None and "grid_id" in trial.system_attrs:
            point = order[trial.system_attrs["grid_id"]]  # the GridSampler's order is this order
        elif point is None and not trial.state.is_finished():
            point = next((p for p in order if p not in held), None)
        out[trial.number] = point
        if point is not None:
            held.add(point)
    return out


def progress(study: optuna.Study) -> dict[str, set[tuple[str, int]]]:
    """The grid's points by state: ``done`` (a COMPLETE trial), ``failed`` (only FAIL trials, and
    no copy queued), ``running``, ``waiting`` (a queued copy) and ``todo`` (no trial yet)."""
    by_state: dict[TrialState, set[tuple[str, int]]] = {}
    trials = study.get_trials(deepcopy=False)  # one snapshot for the points and the states
    assigned = assignments(study, trials)
    for trial in trials:
        if (point := assigned[trial.number]) is not None:
            by_state.setdefault(trial.state, set()).add(point)
    done = by_state.get(TrialState.COMPLETE, set())
    running = by_state.get(TrialState.RUNNING, set()) - done
    waiting = by_state.get(TrialState.WAITING, set()) - done
    failed = by_state.get(TrialState.FAIL, set()) - done - running - waiting
    todo = set(points(study)) - done - running - waiting - failed
    return {"done": done, "failed": failed, "running": running, "waiting": waiting, "todo": todo}


def run_point(
    trial: optuna.Trial, out: Path, caps: Caps, after_solve: int, smoke: bool, log: Callable[[str], Any]
) -> float:
    """The objective: train (or resume) the trial's run; record its row and scores with the trial."""
    mark_worker(trial)  # first: a worker killed from here on is found dead
    space = trial.study.user_attrs["matrix"]["grid"]
    name = trial.suggest_categorical("setup", space["setup"])
    seed = int(trial.suggest_categorical("seed", space["seed"]))
    if (name, seed) in progress(trial.study)["done"]:  # a second copy (queued twice): runs nothing
        raise optuna.TrialPruned(f"({name}, {seed}) already has a finished run")
    try:
        launch(BY_NAME[name], seed, out, caps, after_solve, smoke, verbose=0, log=log, wait=True, exact=True)
    except KeyboardInterrupt:  # SIGINT/SIGTERM: the run stays at its last checkpoint; queue it again
        trial.study.enqueue_trial(
            {"setup": name, "seed": seed}, user_attrs={"interrupted_trial": trial.number}
        )
        raise
    folder = run_dir(out, name, seed)
    row = read_run(folder)
    if row is None:
        raise RuntimeError(f"{folder}: the run left no checkpoint")
    scores = read_scores(folder / "scores.csv", row["episodes"]).get("score", [])
    trial.set_user_attr("row", {k: row[k] for k in CSV_COLUMNS})
    trial.set_user_attr("scores", [round(float(s), 3) for s in scores])
    return float(row["env_steps_to_solve"] if row["solved"] else row["env_steps"])


def run_one(
    study: optuna.Study, out: Path, caps: Caps, after_solve: int, smoke: bool, log: Callable[[str], Any]
) -> TrialState | None:
    """One trial, and the state it ended in (None or PRUNED: it ran nothing). A run that raised is
    logged, its trial FAIL, and a copy is queued (``retry_trial``, up to its retries), as for a dead
    worker."""
    ids: list[int] = []
    errors: list[str] = []

    def objective(trial: optuna.Trial) -> float:
        ids.append(trial._trial_id)
        try:
            return run_point(trial, out, caps, after_solve, smoke, log)
        except optuna.TrialPruned:
            raise
        except Exception as e:
            errors.append(f"{type(e).__name__}: {e}")
            raise

    study.optimize(objective, n_trials=1, catch=(Exception,))
    trial = study._storage.get_trial(ids[0]) if ids else None
    if trial is not None and trial.state == TrialState.FAIL:
        again = requeued(retry_trial(study, trial, MAX_RETRY), MAX_RETRY)
        error = errors[-1] if errors else "no value"
        log(f"matrix {study.study_name!r}: the run {_point(trial)} failed ({error}): {again}")
    return None if trial is None else trial.state


def retry_failed(study: optuna.Study, log: Callable[[str], Any] = print) -> list[tuple[str, int]]:
    """Queue each failed point (its retries used up) once more, with retries of its own: after what
    failed is fixed (a worker's broken install, a full disk). Returns the points."""
    failed = sorted(progress(study)["failed"])
    for name, seed in failed:
        study.enqueue_trial({"setup": name, "seed": seed}, user_attrs={"requeued_failed": True})
    if failed:
        log(f"matrix {study.study_name!r}: failed points queued again: {failed}")
    return failed


def work(
    study: optuna.Study,
    storage: optuna.storages.BaseStorage,
    out: Path,
    caps: Caps,
    after_solve: int,
    smoke: bool,
    log: Callable[[str], Any] = print,
    poll: float = POLL_SECONDS,
    max_runs: int | None = None,
) -> int:
    """Run the grid's points until every one has a finished trial, or until this worker has run
    ``max_runs`` of them (a timed session's worker stops between runs); the number this worker ran.
    Raises :class:`~sb3_tennis.train.Interrupted` on SIGINT or SIGTERM, its run queued again."""
    heartbeat = heartbeat_enabled(storage)
    if heartbeat:  # look for a stale heartbeat as often as one is due
        poll = min(poll, float(storage.get_heartbeat_interval() or poll))
    ran, failed_in_a_row, waiting_for = 0, 0, None
    optuna.logging.set_verbosity(optuna.logging.WARNING)
    with stop_signals() as stop:  # a signal outside training too (loading, waiting) stops the worker
        while stop.signum is None:
            if max_runs is not None and ran >= max_runs:
                log(f"matrix {study.study_name!r}: --max-runs {max_runs} reached: this worker stops")
                return ran
            if heartbeat:
                optuna.storages.fail_stale_trials(study)
            else:
                fail_dead_workers(study, storage)
            state = progress(study)
            if state["todo"] or state["waiting"]:
                ended = run_one(study, out, caps, after_solve, smoke, log)
                waiting_for = None
                if ended in (None, TrialState.PRUNED):
                    continue
                ran += 1
                failed_in_a_row = failed_in_a_row + 1 if ended == TrialState.FAIL else 0
                if failed_in_a_row >= FAILED_IN_A_ROW:  # something of this worker's, not of one run
                    log(f"matrix {study.study_name!r}: this worker's last {failed_in_a_row} runs failed: it "
                        "stops, not to use up the grid's retries (fix what failed and start it again; "
                        "--retry-failed queues points that used up theirs)")  # fmt: skip
                    return ran
            elif state["running"]:
                if waiting_for != state["running"]:
                    waiting_for = state["running"]
                    log(f"matrix {study.study_name!r}: waiting for other workers' runs {sorted(waiting_for)}")
                time.sleep(poll)  # other workers' runs: wait, to take over one whose worker dies
            else:
                left = (
                    f"; {len(state['failed'])} failed: {sorted(state['failed'])}" if state["failed"] else ""
                )
                done = f"{len(state['done'])} of {len(points(study))} runs done"
                log(f"matrix {study.study_name!r}: {done}{left}")
                return ran
        raise Interrupted(stop.signum)


def combined_rows(studies: Sequence[optuna.Study]) -> list[dict[str, Any]]:
    """The finished runs of several matrix studies as one table (:func:`rows`, study by study): one
    matrix grown by later studies, such as more seeds of the leading setups. Refused when the
    studies differ in caps, after-solve episodes or mode, when one setup has different entries in
    two of them, or when a point is in two of them: their runs would not be runs of one matrix."""
    first = studies[0].user_attrs["matrix"]
    entries: dict[str, tuple[str, dict[str, Any]]] = {}
    held: dict[tuple[str, int], str] = {}
    for study in studies:
        settings = study.user_attrs["matrix"]
        differ = [k for k in {*first, *settings} - {"grid", "entries"} if first.get(k) != settings.get(k)]
        if differ:
            k = sorted(differ)[0]
            raise ValueError(f"study {study.study_name!r} has {k} {settings.get(k)!r}, study "
                             f"{studies[0].study_name!r} {first.get(k)!r}: one report takes studies of "
                             "the same caps")  # fmt: skip
        for name, entry in settings["entries"].items():
            other, old = entries.setdefault(name, (study.study_name, entry))
            if old != entry:
                raise ValueError(f"setup {name!r} has another zoo_configs/ entry in study "
                                 f"{study.study_name!r} than in {other!r}: " + entry_changes(
                                     {name: old}, {name: entry}))  # fmt: skip
        for point in points(study):
            if (other := held.setdefault(point, study.study_name)) != study.study_name:
                raise ValueError(f"{point[0]} seed {point[1]} is in the grids of studies {other!r} and "
                                 f"{study.study_name!r}: one report takes each run once")  # fmt: skip
    return [row for study in studies for row in rows(study)]


def rows(study: optuna.Study) -> list[dict[str, Any]]:
    """The runs.csv rows of the study's finished runs (the last COMPLETE trial of each point), in
    the grid's order, each with its ``scores``."""
    latest: dict[tuple[str, int], optuna.trial.FrozenTrial] = {}
    for trial in study.get_trials(deepcopy=False, states=(TrialState.COMPLETE,)):
        if (point := _point(trial)) is not None and "row" in trial.user_attrs:
            latest[point] = trial
    order = {p: i for i, p in enumerate(points(study))}
    return [
        {**latest[p].user_attrs["row"], "scores": latest[p].user_attrs.get("scores", [])}
        for p in sorted(latest, key=lambda p: order.get(p, len(order)))
    ]
