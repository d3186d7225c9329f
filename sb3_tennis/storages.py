"""Optuna storages, shared by ``tune.py`` and the benchmark matrix: a journal file (a path) or a
database URL (SQLite, PostgreSQL, MySQL) checked to be reachable; heartbeats on databases; and, on a
journal file, which has none, the retry of trials whose local worker process is gone."""

from __future__ import annotations

import datetime
import importlib.util
import os
import re
import socket
import time
import warnings
from pathlib import Path
from typing import Any

import optuna

CONNECT_TIMEOUT = 5  # seconds, for the reachability check of a database
UNMARKED_AFTER = 600  # seconds: a RUNNING trial that names no worker by then has lost it
DRIVERS = {  # a database URL without a driver: the first of these that is installed
    "postgresql": [("psycopg2", "psycopg2"), ("psycopg", "psycopg")],
    "mysql": [("pymysql", "pymysql"), ("mysqldb", "MySQLdb")],
}
DRIVER_PACKAGES = {"postgresql": "psycopg2-binary (or psycopg[binary])", "mysql": "pymysql"}


class StorageError(ValueError):
    """A storage that cannot be opened: refused before any work."""


def worker_name() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def process_started(pid: int) -> int | None:
    """When process ``pid`` started (clock ticks since boot, from /proc), None where unknown: a pid
    given again to a new process has another start."""
    try:
        with open(f"/proc/{pid}/stat") as f:
            return int(f.read().rpartition(")")[2].split()[19])
    except (OSError, ValueError, IndexError):
        return None


def mark_worker(trial: optuna.Trial) -> None:
    """Name this process as the worker of ``trial`` (``user_attrs["worker"]``, ``host:pid``, and its
    start, ``"worker_started"``), so that :func:`fail_dead_workers` knows when it is gone."""
    trial.set_user_attr("worker", worker_name())
    trial.set_user_attr("worker_started", process_started(os.getpid()))


MAX_RETRY = 3  # copies queued of a trial whose worker died, or whose run failed


def wait_for_user_attr(study: optuna.Study, key: str, seconds: float) -> Any:
    """The study's user attribute ``key``; for a study without it and without trials, the one its
    creator records within ``seconds`` (a worker that joined as the study was being created), if any.
    A study's creator records it before any trial."""
    deadline = time.monotonic() + seconds
    while True:
        has_trials = bool(study.get_trials(deepcopy=False))  # before the attrs: they come first
        value = study.user_attrs.get(key)
        if value is not None or has_trials or time.monotonic() >= deadline:
            return value
        time.sleep(0.2)


def open_storage(
    spec: str,
    heartbeat_interval: int = 30,
    grace_period: int | None = None,
    max_retry: int | None = MAX_RETRY,
) -> optuna.storages.BaseStorage:
    """A journal file (a path), or a database URL checked to be reachable first. A trial of a
    database is stale once it has sent no heartbeat for ``grace_period`` seconds (default
    ``2 * heartbeat_interval``), which must be longer than the interval: else live trials look dead.
    A journal has no heartbeats (both values are then unused)."""
    if "://" in spec:  # the messages name the flags of tune.py and compare_setups.py
        if heartbeat_interval < 1:
            raise StorageError(f"--heartbeat-interval {heartbeat_interval}: expected seconds >= 1")
        if grace_period is not None and grace_period <= heartbeat_interval:
            raise StorageError(
                f"--grace-period {grace_period}: expected more seconds than --heartbeat-interval "
                f"({heartbeat_interval}), or a live worker's trial would be failed between two heartbeats"
            )
    if "://" not in spec:
        path = Path(spec)
        if path.is_dir():
            raise StorageError(f"storage {spec!r} is a directory; give a journal file path or a database URL")
        from optuna.storages.journal import JournalFileBackend, JournalStorage

        make_folder(path.parent, spec)
        return JournalStorage(JournalFileBackend(str(path)))

    import sqlalchemy
    from sqlalchemy.exc import ArgumentError, NoSuchModuleError, SQLAlchemyError

    try:
        url = sqlalchemy.engine.make_url(spec)
        backend = url.get_backend_name()
    except (ArgumentError, ValueError) as e:
        shown = shown_storage(spec)
        raise StorageError(f"malformed storage URL {shown!r}: {str(e).replace(spec, shown)}") from None
    shown = url.render_as_string(hide_password=True)
    if backend not in ("sqlite", "postgresql", "mysql"):
        raise StorageError(
            f"storage URL {shown!r}: unsupported scheme {url.drivername!r}; expected a journal file path, "
            "sqlite:///FILE, postgresql://USER@HOST/DB or mysql://USER@HOST/DB"
        )
    if url.drivername in DRIVERS:  # no driver named: the one installed (SQLAlchemy 2.1 wants psycopg 3)
        for driver, module in DRIVERS[url.drivername]:
            if importlib.util.find_spec(module) is not None:
                url = url.set(drivername=f"{backend}+{driver}")
                break
        else:
            raise StorageError(
                f"storage URL {shown!r}: no {backend} driver; pip install {DRIVER_PACKAGES[backend]}"
            )
    engine_kwargs: dict[str, Any] = {}
    if backend == "sqlite":
        db = url.database or ""
        if db and db != ":memory:":  # its folder made, as a journal file's is
            make_folder(Path(db).parent, shown)
    else:
        engine_kwargs = {"connect_args": {"connect_timeout": CONNECT_TIMEOUT}, "pool_pre_ping": True}
    try:
        engine = sqlalchemy.create_engine(url, **engine_kwargs)
        with engine.connect() as connection:
            connection.execute(sqlalchemy.text("SELECT 1"))
        engine.dispose()
    except (ImportError, NoSuchModuleError) as e:
        raise StorageError(f"storage URL {shown!r}: no database driver ({e})") from e
    except SQLAlchemyError as e:
        reason = str(getattr(e, "orig", None) or e).strip().splitlines()[0]
        raise StorageError(f"cannot connect to storage {shown!r}: {reason}") from e

    def callback(study: optuna.Study, trial: optuna.trial.FrozenTrial) -> None:  # a stale heartbeat
        again = requeued(retry_trial(study, trial, max_retry), max_retry)
        print(f"trial {trial.number}: its heartbeat is stale: FAIL, {again}", flush=True)

    for attempt in range(3):  # workers starting together may race to create the tables
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", optuna.exceptions.ExperimentalWarning)
                return optuna.storages.RDBStorage(
                    url.render_as_string(hide_password=False),
                    engine_kwargs=engine_kwargs,
                    heartbeat_interval=heartbeat_interval,
                    grace_period=grace_period,
                    heartbeat_stale_trial_callback=callback,
                )
        except SQLAlchemyError as e:
            if attempt == 2:
                raise StorageError(f"storage {shown!r}: {str(e).splitlines()[0]}") from e
            time.sleep(1.0 + attempt)
    raise AssertionError("unreachable")


def make_folder(folder: Path, shown: str) -> None:
    """The folder of a storage file, made if missing; refused, naming the storage, if it cannot be."""
    if folder.exists() and not folder.is_dir():
        raise StorageError(f"storage {shown!r}: {str(folder)!r} is not a folder")
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise StorageError(
            f"storage {shown!r}: cannot make its folder {str(folder)!r} ({e.strerror})"
        ) from None


def heartbeat_enabled(storage: optuna.storages.BaseStorage) -> bool:
    """A database storage with heartbeats (a journal file has none)."""
    return isinstance(storage, optuna.storages.RDBStorage) and storage.get_heartbeat_interval() is not None


# a run's own user attrs
RUN_ATTRS = ("worker", "worker_started", "runs", "solved", "error", "pruned", "row", "scores")


def retry_trial(
    study: optuna.Study, trial: optuna.trial.FrozenTrial, max_retry: int | None = MAX_RETRY
) -> bool:
    """Queue a copy of a FAIL trial (its parameters, its user attributes but what its run recorded,
    ``RUN_ATTRS``), as Optuna's ``RetryHeartbeatStaleTrialCallback`` does: the copy's
    ``system_attrs["failed_trial"]`` is the first trial of the series, ``"retry_history"`` the
    series. False (nothing queued) once the series has ``max_retry`` retries. The Hyperband
    pruner's records of the rungs the failed trial passed are not copied: the copy passes its own."""
    kept = {k: v for k, v in trial.system_attrs.items() if not k.startswith("completed_rung_")}
    system_attrs: dict[str, Any] = {"failed_trial": trial.number, "retry_history": [], **kept}
    system_attrs["retry_history"] = [*system_attrs["retry_history"], trial.number]
    if max_retry is not None and len(system_attrs["retry_history"]) > max_retry:
        return False
    study.add_trial(
        optuna.create_trial(
            state=optuna.trial.TrialState.WAITING,
            params=trial.params,
            distributions=trial.distributions,
            user_attrs={k: v for k, v in trial.user_attrs.items() if k not in RUN_ATTRS},
            system_attrs=system_attrs,
        )
    )
    return True


def requeued(queued: bool, max_retry: int | None) -> str:
    """What became of a FAIL trial that :func:`retry_trial` was asked to queue again."""
    return "queued again" if queued else f"{max_retry} retries already: not queued again"


def fail_dead_workers(
    study: optuna.Study, storage: optuna.storages.BaseStorage, max_retry: int | None = MAX_RETRY
) -> dict[int, bool]:
    """A storage without heartbeats (a journal file): the RUNNING trials of worker processes of this
    machine that are gone (``user_attrs["worker"]``, ``host:pid``) become FAIL and are queued again
    with :func:`retry_trial`. The trials failed, by number: whether each was queued again. A process
    with the trial's pid but another start (``"worker_started"``) is a new one that got the dead
    worker's pid. Called while this process runs no trial: a RUNNING trial that names this process's
    own pid is then a dead process's, whose pid was given again (a restarted container). A RUNNING
    trial that names no worker ``UNMARKED_AFTER`` seconds after it started was left by a worker
    killed between Optuna's ``ask()`` and :func:`mark_worker` (a live one names itself at once)."""

    def alive(pid: int, started: int | None) -> bool:
        if pid == os.getpid():
            return False
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            pass
        return started is None or process_started(pid) in (None, started)

    study_id = storage.get_study_id_from_name(study.study_name)
    failed = {}

    def dead(trial: optuna.trial.FrozenTrial) -> bool:
        if "worker" not in trial.user_attrs:
            since = trial.datetime_start
            return since is not None and (datetime.datetime.now() - since).total_seconds() > UNMARKED_AFTER
        host, _, pid = str(trial.user_attrs["worker"]).rpartition(":")
        started = trial.user_attrs.get("worker_started")
        return host == socket.gethostname() and pid.isdigit() and not alive(int(pid), started)

    for trial in study.get_trials(deepcopy=False, states=(optuna.trial.TrialState.RUNNING,)):
        if dead(trial):
            trial_id = storage.get_trial_id_from_study_id_trial_number(study_id, trial.number)
            try:
                storage.set_trial_state_values(trial_id, optuna.trial.TrialState.FAIL)
            except optuna.exceptions.UpdateFinishedTrialError:
                continue  # another worker failed it first, and queued its copy
            failed[trial.number] = retry_trial(study, storage.get_trial(trial_id), max_retry)
    return failed


def storage_file(spec: str) -> Path | None:
    """The file of a journal or SQLite storage (None for a database server)."""
    if "://" not in spec:
        return Path(spec)
    if not spec.startswith("sqlite:///"):
        return None
    import sqlalchemy

    return Path(sqlalchemy.engine.make_url(spec).database or "")  # without a ?query


def shown_storage(spec: str) -> str:
    """``spec`` as messages show it: a URL's password as ``***``, in a URL that does not parse too."""
    if "://" not in spec:
        return spec
    import sqlalchemy

    try:
        return sqlalchemy.engine.make_url(spec).render_as_string(hide_password=True)
    except (sqlalchemy.exc.ArgumentError, ValueError):
        return re.sub(r"(://[^:/@]*):[^@]*@", r"\1:***@", spec)
