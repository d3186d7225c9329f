"""Compare every multi-agent setup of the seed report on Tennis: train each over several seeds, until
solved or a cap, and report episodes, environment steps, gradient steps and wall-clock to solve.

    python benchmarks/compare_setups.py                         # the whole matrix, seeds 0-4 (resumes)
    python benchmarks/compare_setups.py --cap-minutes 10        # and at most 10 training minutes a run
    python benchmarks/compare_setups.py --only joint-td3 maddpg --seeds 0 1
    python benchmarks/compare_setups.py --run joint-td3 --seed 3   # exactly one run
    python benchmarks/compare_setups.py --report                # no training: CSV, plots, table
    python benchmarks/compare_setups.py --publish               # and the table into docs/benchmark.md
    python benchmarks/compare_setups.py --list                  # the matrix, with each row's command
    python benchmarks/compare_setups.py --list --only maddpg --seeds 0 1   # those rows and seeds only
    python benchmarks/compare_setups.py --smoke                 # CI: 1 seed, 400 timesteps, tiny nets
    python benchmarks/compare_setups.py --storage postgresql://user@host/db   # a worker (any machine)
    python benchmarks/compare_setups.py --storage postgresql://user@host/db --report   # from the storage

The matrix (``SETUPS``; "setup N" is the seed report's numbering):

    name              view         algo    obs    config (zoo_configs/)    what
    joint-ddpg        joint        ddpg    local  ddpg.yml, view's entry  setup 1: joint action, centralised
    joint-td3         joint        td3     local  td3.yml                 setup 1
    full-obs-ddpg     shared       ddpg    full   ddpg.yml                setup 2: full obs, own action
    full-obs-td3      shared       td3     full   td3.yml                 setup 2
    independent-ddpg  independent  ddpg    local  ddpg.yml                setup 3: independent learners
    independent-td3   independent  td3     local  td3.yml                 setup 3
    maddpg            joint        maddpg  local  maddpg.yml              setup 4: MADDPG
    matd3             joint        maddpg  local  maddpg.yml:matd3        setup 4, the TD3 refinements
    shared-ddpg       shared       ddpg    local  ddpg.yml                one model for both rackets
    shared-td3        shared       td3     local  td3.yml                 one model for both rackets
    selfplay-ddpg     selfplay     ddpg    local  ddpg.yml                one learner vs its snapshots
    selfplay-td3      selfplay     td3     local  td3.yml                 one learner vs its snapshots
    seed-report       independent  ddpg    local  ddpg.yml:seed-report    the report's configuration

Setup 2 (full observation, decentralised acting) runs on the **shared** view with ``--obs full``: each
racket acts from its own row (its own 24 floats, then the other racket's 24 in its frame), one model
for both. Of the views that take ``--obs full`` it is the one that differs from another row of the
matrix (``shared-*``) in the observation only, so the pair isolates what observing the other racket
is worth; on the independent or self-play view the comparison would also mix in a learner change.

Each run is ``sb3_tennis.train.train`` on its own folder ``<out>/<name>/seed<S>/`` (the same folder
``python -m sb3_tennis.train --out`` writes: models, scores.csv, run.yml, checkpoint/ ...) plus
``bench.json`` (the caps it was launched with). An unsolved run stops at the first of three caps:
``--cap-timesteps`` (SB3 timesteps, default 2,000,000), ``--cap-episodes`` (default 2,450, the seed
report's episodes to solve: a run that has not solved by then has missed that bar anyway) and
``--cap-minutes`` of training (default none): the training's own ``max_episodes`` and ``max_seconds``.
The benchmark resumes where it stopped: a finished run (solved, or at one of its caps) is skipped,
an unfinished one continues from its checkpoint (replay buffer and counters included) with
``train(..., resume=folder)``, a folder without a checkpoint (a run killed before its first) is
started again, and raising a cap continues the unsolved ones. A lock file keeps two
processes off the same run, so several copies can share one ``--out``; on several machines, launch
``--run NAME --seed S`` there and copy the run folders into one ``--out`` for ``--report``. The
hyperparameters are the zoo entries as they are when a run starts (run.yml keeps them; a resumed run
goes on with its own, with a warning when the entry has changed since). The independent view trains
in phases of 2,000 timesteps per learner, each cut to what is left of the budget.

Recorded per run (``<out>/runs.csv``, rewritten from the run folders after every run):

- ``episodes_to_solve``: the episode at which the trailing 100-episode mean first reaches 0.5,
  counted from the first episode (``ScoreTracker.solved_at``; never fewer than 100).
- ``env_steps_to_solve`` (court steps) and ``wall_clock_to_solve_s``: scores.csv at that episode
  (the wall-clock of the training loop, summed over resumes; model creation excluded).
- ``gradient_steps_to_solve`` and ``timesteps_to_solve``: SB3's ``_n_updates`` and
  ``num_timesteps`` of the model(s) when training stopped on the solve (summed over the two models
  of the independent view). ``timesteps`` are SB3's: one per VecEnv row (2 per court on the shared
  view).
- ``best_mean_100``: the best trailing 100-episode mean (over full windows only).
- ``collapsed``: whether the trailing 100-episode mean, after the solve, fell below 0.25 (half the
  target) within the episodes recorded after the solve (``episodes_after_solve``); empty when the
  run did not solve or nothing was recorded after the solve. ``--after-solve N`` (default 100)
  keeps a solved run training until it has played N more episodes, so that the last trailing
  window holds post-solve episodes only: that phase flips the score callback's ``stop_on_solved``
  (``StopAtEpisode``), is bounded by episodes rather than by the cap, and leaves the numbers "to
  solve" as they were at the solve. The models saved in the run folder are then those of the end
  of this phase.
- ``status``: ``solved``, ``capped`` (not solved within the cap) or ``unfinished``.
- ``resumes``: how often the run was continued towards its caps from its checkpoint (the
  after-solve phase not counted). A resumed run starts new episodes and fresh noise at the
  checkpoint, so its numbers differ from those of an uninterrupted run of the same seed.

Outputs in ``--out``: ``runs.csv``, ``learning_curves.png`` (per setup, the median and min-max over
seeds of the trailing 100-episode mean against episodes, a run that stopped held at its last value),
``episodes_to_solve.png`` (per setup, a box over the solved seeds and every seed as a point; a run
not solved within its cap is drawn, marked x, on a "not solved" line above all the others) and
``summary.md`` (the Markdown table, also printed); ``--report`` and ``--publish`` add rliable's
ranking (``benchmarks/stats.py``: ``ranking.md``, ``iqm.png``, ``performance_profile.png``,
``improvement.png``; an unfinished run is left out of it, and named). ``--publish`` also puts them
where the docs show them, since the run folders stay on the machine that trained them
(gitignored): the table, after a line of totals, and the ranking between docs/benchmark.md's
``PUBLISH_BEGIN`` and ``PUBLISH_END`` lines, the plots, runs.csv, summary.md and ranking.md in
``docs/benchmark/``. Medians in the table count an unsolved seed as
never solving: a setup that solved on fewer than half its seeds has no median ("unsolved").

With ``--storage`` (a journal file or a database URL, as tune.py takes), the command is a worker of
the matrix as an Optuna study (``benchmarks/matrix_study.py``): the same command on every machine,
each run recorded in the storage, ``--report``/``--publish`` built from the storage alone, a killed
worker's run retried by another. ``--report``/``--publish`` take several ``--study-name``: one table
of studies of the same caps, such as a second study of more seeds for the leading setups. They
train nothing, so they refuse the caps' flags (each run is reported with the caps it ran with);
``--report --only NAME ... --seeds S ...`` reports those runs only, where ``--publish`` publishes them
all.

The smoke mode (``--smoke``, into ``benchmarks/results-smoke/`` by default) runs every row of the
matrix with its own view and algorithm for one seed and 400 timesteps, the entry overridden with tiny
networks and batches (``SMOKE_OVERRIDES``, written to ``smoke_config.yml`` in the run folder): it
checks the benchmark end to end (``tests/test_compare_setups.py`` runs it, so CI does), and its
numbers mean nothing.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script: benchmarks/ is then not importable by itself
    sys.path.insert(0, str(ROOT))

from benchmarks.matrix import (  # noqa: E402  (the matrix and its runs; its names are this module's too)
    BY_NAME,
    DEFAULT_AFTER_SOLVE,
    DEFAULT_CAP,
    DEFAULT_OUT,
    DEFAULT_SEEDS,
    SEED_REPORT_EPISODES,
    SETUPS,
    SMOKE_CAP,
    SMOKE_OUT,
    STOP_CALLBACK,
    BenchSetup,
    Caps,
    StopAtEpisode,
    _write,
    analyse_scores,
    collect,
    launch,
    read_run,
    run_dir,
)
from benchmarks.report import (  # noqa: E402  (the tables, plots and page)
    CSV_COLUMNS,
    PUBLISH_BEGIN,
    PUBLISH_END,
    TABLE_COLUMNS,
    _median_with_unsolved,
    _num,
    markdown_table,
    parse_markdown_table,
    plot_episodes_to_solve,
    plot_learning_curves,
    publish,
    read_csv,
    report,
    report_rows,
    write_csv,
)

__all__ = [
    "BY_NAME", "CSV_COLUMNS", "PUBLISH_BEGIN", "PUBLISH_END", "SEED_REPORT_EPISODES", "SETUPS", "SMOKE_CAP",
    "STOP_CALLBACK", "TABLE_COLUMNS", "BenchSetup", "Caps", "StopAtEpisode", "analyse_scores", "launch",
    "main", "markdown_table", "parse_markdown_table", "plot_episodes_to_solve", "plot_learning_curves",
    "publish", "read_csv", "read_run", "run_benchmark", "run_dir", "select", "_median_with_unsolved", "_num",
]  # fmt: skip


# --- the command -----------------------------------------------------------------------------------
def select(only: Sequence[str] | None) -> list[BenchSetup]:
    unknown = sorted(set(only or ()) - set(BY_NAME))
    if unknown:
        raise ValueError(f"unknown setup(s) {unknown}; the matrix has {list(BY_NAME)}")
    return [s for s in SETUPS if not only or s.name in only]


def run_benchmark(
    setups: Sequence[BenchSetup],
    seeds: Sequence[int],
    out: Path,
    caps: Caps | None = None,
    after_solve: int = DEFAULT_AFTER_SOLVE,
    smoke: bool = False,
    progress_bar: bool = False,
    verbose: int = 1,
    log=print,
) -> dict[tuple[str, int], str]:
    """Launch (or skip) every (setup, seed), rewriting runs.csv after each; then the full report."""
    caps = caps or Caps()
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    kind, marker = "smoke" if smoke else "full", out / "benchmark.json"
    if marker.is_file() and (recorded := json.loads(marker.read_text())["kind"]) != kind:
        raise ValueError(
            f"{out} holds the results of a {recorded} benchmark, not of a {kind} one: use another --out"
        )
    if not marker.is_file():
        _write(marker, json.dumps({"kind": kind}))
    done = {}
    for bench_setup in setups:
        for seed in seeds:
            done[bench_setup.name, seed] = launch(
                bench_setup, seed, out, caps, after_solve, smoke, progress_bar, verbose, log
            )
            write_csv(collect(out), Path(out) / "runs.csv")
    report(out, log)
    return done


def selected(rows: list[dict[str, Any]], args: argparse.Namespace) -> list[dict[str, Any]]:
    """The rows of ``--only``'s setups and ``--seeds``' seeds (all where not given), for --report."""
    names = {s.name for s in select(args.only)}
    return [r for r in rows if r["setup"] in names and (not args.seeds or int(r["seed"]) in args.seeds)]


def _seeds(args: argparse.Namespace) -> list[int]:
    from sb3_tennis.train import check_seed

    seeds = [args.seed] if args.run else args.seeds or ([0] if args.smoke else list(DEFAULT_SEEDS))
    for seed in seeds:
        check_seed(seed)
    return seeds


def _caps(args: argparse.Namespace) -> tuple[Caps, int]:
    """The caps of the flags, checked before anything is written."""
    flags = {
        "--cap-timesteps": args.cap_timesteps,
        "--cap-episodes": args.cap_episodes,
        "--cap-minutes": args.cap_minutes,
        "--after-solve": args.after_solve,
    }
    if args.smoke:
        given = [flag for flag, value in flags.items() if value is not None]
        if given:
            raise ValueError(f"--smoke runs {SMOKE_CAP} timesteps and stops: leave out {', '.join(given)}")
        return Caps(SMOKE_CAP), 0
    timesteps = DEFAULT_CAP if args.cap_timesteps is None else args.cap_timesteps
    episodes = SEED_REPORT_EPISODES if args.cap_episodes is None else args.cap_episodes
    after_solve = DEFAULT_AFTER_SOLVE if args.after_solve is None else args.after_solve
    for flag, value, low in (
        ("--cap-timesteps", timesteps, 1),
        ("--cap-episodes", episodes, 0),
        ("--after-solve", after_solve, 0),
    ):
        if not (math.isfinite(value) and float(value).is_integer() and value >= low):
            raise ValueError(f"{flag} {value:g}: expected a whole number >= {low}")
    minutes = args.cap_minutes
    if minutes is not None and not minutes > 0:
        raise ValueError(f"--cap-minutes {minutes:g}: expected minutes > 0")
    return Caps(int(timesteps), episodes or None, None if minutes is None else 60 * minutes), after_solve


HEARTBEAT_INTERVAL = 30  # seconds, a database storage's default
TRAINING_FLAGS = ("--cap-timesteps", "--cap-episodes", "--cap-minutes", "--after-solve")
WORKER_FLAGS = ("--max-runs", "--heartbeat-interval", "--grace-period", "--retry-failed")  # a worker's only


def _given(args: argparse.Namespace, flags: Sequence[str]) -> list[str]:
    """The ``flags`` set on the command line (their value is not None)."""
    return [f for f in flags if getattr(args, f.strip("-").replace("-", "_")) is not None]


def run_study(args: argparse.Namespace, out: Path) -> None:
    """--storage: work on the matrix study, or report it."""
    from benchmarks import matrix_study

    if args.run is not None:
        raise ValueError("--run is one run on this machine: without --storage")
    if args.max_runs is not None and args.max_runs < 1:
        raise ValueError(f"--max-runs {args.max_runs}: expected a number of runs >= 1")
    heartbeat_interval = HEARTBEAT_INTERVAL if args.heartbeat_interval is None else args.heartbeat_interval
    if heartbeat_interval < 1 or (args.grace_period is not None and args.grace_period < 1):
        raise ValueError("--heartbeat-interval and --grace-period: expected seconds >= 1")
    names = args.study_name or [matrix_study.DEFAULT_STUDY]
    from sb3_tennis.storages import open_storage, shown_storage, storage_file

    if args.report or args.publish:
        import optuna

        if (file := storage_file(args.storage)) is not None and not file.is_file():
            raise ValueError(
                f"{'--publish' if args.publish else '--report'} reads an existing matrix study; storage "
                f"{args.storage!r} does not exist"
            )
        storage, studies = open_storage(args.storage), []
        for name in dict.fromkeys(names):
            try:
                studies.append(optuna.load_study(study_name=name, storage=storage))
            except KeyError:
                raise ValueError(f"no study {name!r} in {shown_storage(args.storage)}") from None
            if "matrix" not in studies[-1].user_attrs:
                raise ValueError(f"study {name!r} in {shown_storage(args.storage)} is not a matrix study")
            if args.publish and studies[-1].user_attrs["matrix"]["smoke"]:
                raise ValueError(f"study {name!r} is a smoke benchmark: nothing to publish")
        rows = selected(matrix_study.combined_rows(studies), args)
        report_rows(rows, out, ranking=True)
        if args.publish:
            publish(rows, ROOT / "docs", ROOT / "docs" / "benchmark.md")
        return
    if len(names) > 1:
        raise ValueError(f"--study-name {' '.join(names)}: a worker works on one study; several are "
                         "for --report/--publish")  # fmt: skip
    name = names[0]
    caps, after_solve = _caps(args)
    storage = open_storage(args.storage, heartbeat_interval, args.grace_period)
    study = matrix_study.open_matrix(
        storage, name, select(args.only), _seeds(args), caps, after_solve, args.smoke
    )
    Path(out).mkdir(parents=True, exist_ok=True)
    from sb3_tennis.train import Interrupted

    if args.retry_failed:
        matrix_study.retry_failed(study)
    try:
        matrix_study.work(study, storage, Path(out), caps, after_solve, args.smoke, max_runs=args.max_runs)
    except Interrupted as e:
        print(f"{e}: the run in progress is checkpointed and queued again in study {name!r}", file=sys.stderr)
        sys.exit(128 + e.signum)
    report_rows(matrix_study.rows(study), out)


def main(argv: list[str] | None = None) -> None:
    if str(ROOT) not in sys.path:  # the after-solve callback is imported by name: benchmarks.compare_setups
        sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=None, help=f"results folder (default {DEFAULT_OUT})")
    parser.add_argument("--seeds", type=int, nargs="+", default=None, help="default 0-4 (--smoke: 0)")
    parser.add_argument("--only", nargs="+", metavar="NAME", help="these setups of the matrix only")
    parser.add_argument("--run", metavar="NAME", help="exactly one run: this setup, with --seed")
    parser.add_argument("--seed", type=int, help="the seed of --run")
    parser.add_argument(
        "--cap-timesteps", type=float, default=None, help=f"SB3 timesteps per run (default {DEFAULT_CAP:,})"
    )
    parser.add_argument(
        "--cap-episodes",
        type=int,
        default=None,
        help=f"episodes per unsolved run (default {SEED_REPORT_EPISODES}, the seed report's; 0: none)",
    )
    parser.add_argument(
        "--cap-minutes", type=float, default=None, help="training minutes per run (default: none)"
    )
    parser.add_argument(
        "--after-solve",
        type=int,
        default=None,
        metavar="EPISODES",
        help=f"episodes a solved run trains on, to see a collapse (default {DEFAULT_AFTER_SOLVE}; 0: stop)",
    )
    parser.add_argument("--report", action="store_true", help="no training: CSV, plots, table, ranking")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="--report, then the table into docs/benchmark.md, the plots and runs.csv into docs/",
    )
    parser.add_argument(
        "--list",
        action="store_true",
        help="print the matrix's rows (--only, --run) and their commands (--seeds)",
    )
    parser.add_argument("--smoke", action="store_true", help=f"CI: seed 0, {SMOKE_CAP} timesteps, tiny nets")
    parser.add_argument("--progress-bar", action="store_true")
    distributed = parser.add_argument_group(
        "the matrix as an Optuna study (benchmarks/matrix_study.py): the same command on every worker"
    )
    distributed.add_argument(
        "--storage",
        metavar="SPEC",
        help="a journal file or a database URL (postgresql://..., mysql://..., sqlite:///FILE), as tune.py "
        "takes: run the matrix's points from it, or with --report/--publish report its finished runs",
    )
    distributed.add_argument(
        "--study-name",
        nargs="+",
        default=None,
        metavar="NAME",
        help="the matrix's study (default tennis-matrix); --report/--publish take several: one table of "
        "their runs, e.g. a second study of more seeds for some setups",
    )
    distributed.add_argument(
        "--max-runs",
        type=int,
        default=None,
        metavar="N",
        help="this worker stops after N runs, between two runs (default: when the grid is done)",
    )
    distributed.add_argument(
        "--heartbeat-interval",
        type=int,
        default=None,
        help=f"database storages: seconds between heartbeats (default {HEARTBEAT_INTERVAL})",
    )
    distributed.add_argument(
        "--grace-period",
        type=int,
        default=None,
        help="database storages: seconds without a heartbeat before a run is retried (default 2 intervals)",
    )
    distributed.add_argument(
        "--retry-failed",
        action="store_const",
        const=True,
        default=None,
        help="first queue again each point whose run failed through all its retries",
    )
    args = parser.parse_args(argv)
    try:
        if (args.run is None) != (args.seed is None):
            raise ValueError("--run NAME and --seed S go together")
        if args.run is not None and (args.only or args.seeds):
            flag = "--only" if args.only else "--seeds"
            raise ValueError(f"--run NAME --seed S is exactly one run: leave out {flag}")
        if args.list:  # each selected row's command with the seeds, caps and folder given
            if args.smoke:
                raise ValueError("--list prints training commands; --smoke's tiny nets have none: drop one")
            setups, caps = select([args.run] if args.run else args.only), _caps(args)[0]
            seeds = _seeds(args) if args.run or args.seeds else ["S"]
            out = args.out or DEFAULT_OUT.relative_to(ROOT)
            for s in setups:
                print(f"{s.name:17} {s.what}")
                for seed in seeds:
                    print(f"    {s.command(seed, caps=caps, out=out)}")
            return
        out = args.out or (SMOKE_OUT if args.smoke else DEFAULT_OUT)
        if args.report or args.publish:  # they train nothing: a training flag would be ignored
            flag = "--publish" if args.publish else "--report"
            if given := _given(args, TRAINING_FLAGS):
                raise ValueError(f"{given[0]} is a training flag: {flag} trains nothing and reports each "
                                 "run with the caps it ran with")  # fmt: skip
            if args.publish and (args.only or args.seeds):
                raise ValueError("--publish publishes every run of the matrix: --only and --seeds are for "
                                 "--report")  # fmt: skip
            if args.storage is None and not Path(out).is_dir():
                raise ValueError(f"{flag} reads the run folders under {out}: no such folder")
        else:  # training: its flags checked before anything is written
            _seeds(args), _caps(args)
        worker_flags = _given(args, WORKER_FLAGS)
        if worker_flags and (args.storage is None or args.report or args.publish):
            raise ValueError(f"{worker_flags[0]} is a flag of a worker of the matrix study: it needs "
                             "--storage, and --report/--publish train nothing")  # fmt: skip
        if args.storage is not None:
            return run_study(args, out)
        if args.study_name is not None:
            raise ValueError("--study-name needs --storage")
        if args.report or args.publish:
            marker = Path(out) / "benchmark.json"
            kind = json.loads(marker.read_text())["kind"] if marker.is_file() else None
            if args.publish and kind != "full":
                raise ValueError(f"{out} holds no full benchmark ({marker}: {kind}): nothing to publish")
            rows = report_rows(selected(collect(Path(out)), args), out, ranking=True)
            if args.publish:
                publish(rows, ROOT / "docs", ROOT / "docs" / "benchmark.md")
            return
        setups = select([args.run] if args.run else args.only)
        seeds = _seeds(args)
        caps, after_solve = _caps(args)
        if args.smoke:
            run_benchmark(setups, seeds, out, caps, after_solve, True, verbose=0)
        else:
            run_benchmark(setups, seeds, out, caps, after_solve, False, args.progress_bar)
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
