"""Compare every multi-agent setup of the seed report on Tennis: train each over several seeds, until
solved or a cap, and report episodes, environment steps, gradient steps and wall-clock to solve.

    python benchmarks/compare_setups.py                         # the whole matrix, seeds 0-4 (resumes)
    python benchmarks/compare_setups.py --cap-minutes 10        # and at most 10 training minutes a run
    python benchmarks/compare_setups.py --only joint-td3 maddpg --seeds 0 1
    python benchmarks/compare_setups.py --run joint-td3 --seed 3   # exactly one run
    python benchmarks/compare_setups.py --report                # no training: CSV, plots, table
    python benchmarks/compare_setups.py --publish               # and the table into docs/benchmark.md
    python benchmarks/compare_setups.py --list                  # the matrix, with each row's command
    python benchmarks/compare_setups.py --smoke                 # CI: 1 seed, 400 timesteps, tiny nets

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
in phases of 2,000 timesteps per learner and checks the cap between phases, so its runs end up to
4,000 timesteps past it.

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
``summary.md`` (the Markdown table, also printed). ``--publish`` also puts them where the docs
show them, since the run folders stay on the machine that trained them (gitignored): the table,
after a line of totals, between docs/benchmark.md's ``PUBLISH_BEGIN`` and ``PUBLISH_END`` lines, the plots
in ``docs/``, and runs.csv and summary.md in ``docs/benchmark/``. Medians in the table count an
unsolved seed as never solving: a setup that solved on fewer than half its seeds has no median ("unsolved").

The smoke mode (``--smoke``, into ``benchmarks/results-smoke/`` by default) runs every row of the
matrix with its own view and algorithm for one seed and 400 timesteps, the entry overridden with tiny
networks and batches (``SMOKE_OVERRIDES``, written to ``smoke_config.yml`` in the run folder): it
checks the benchmark end to end (``tests/test_compare_setups.py`` runs it, so CI does), and its
numbers mean nothing.
"""

from __future__ import annotations

import argparse
import csv
import fcntl
import io
import json
import math
import statistics
import sys
import zipfile
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import views
from sb3_tennis.core import N_COURTS, CourtSettings
from sb3_tennis.plot import read_scores
from sb3_tennis.run import Run, atomic_write
from sb3_tennis.score import SOLVED_MEAN, SOLVED_WINDOW, ScoreTracker
from sb3_tennis.train import Setup, train, zoo_config_path

ROOT = Path(__file__).resolve().parents[1]
DEFAULT_OUT = ROOT / "benchmarks" / "results"
SMOKE_OUT = ROOT / "benchmarks" / "results-smoke"
DEFAULT_SEEDS = (0, 1, 2, 3, 4)
DEFAULT_CAP = 2_000_000  # SB3 timesteps per run (the zoo entries' n_timesteps)
DEFAULT_AFTER_SOLVE = 100  # episodes a solved run keeps training, to see whether it collapses
COLLAPSE_MEAN = 0.25  # a solved run collapsed if its trailing 100-episode mean later fell below this
SEED_REPORT_EPISODES = 2450  # the seed report's episodes to solve
TARGET_EPISODES = 200  # the target for the best setup

SMOKE_CAP = 400
SMOKE_PHASE_STEPS = 100  # the independent view's phases (2,000 timesteps each by default)
SMOKE_OVERRIDES: dict[str, Any] = {
    "learning_starts": 50,
    "batch_size": 32,
    "buffer_size": 2000,
    "gradient_steps": 1,
    "policy_kwargs": "dict(net_arch=[16])",
}
STOP_CALLBACK = "benchmarks.compare_setups.StopAtEpisode"
PUBLISH_BEGIN = "<!-- the table of benchmarks/compare_setups.py --publish: begin -->"
PUBLISH_END = "<!-- the table of benchmarks/compare_setups.py --publish: end -->"

CSV_COLUMNS = (
    "setup", "seed", "view", "algo", "obs", "config", "status", "solved", "episodes_to_solve",
    "env_steps_to_solve", "gradient_steps_to_solve", "timesteps_to_solve", "wall_clock_to_solve_s",
    "best_mean_100", "collapsed", "collapsed_at", "min_mean_after_solve", "episodes_after_solve",
    "final_mean_100", "episodes", "env_steps", "gradient_steps", "timesteps", "wall_clock_s", "cap",
    "cap_episodes", "cap_seconds", "resumes", "run_dir",
)  # fmt: skip
TABLE_COLUMNS = (
    "setup", "view", "algo", "obs", "solved", "episodes to solve, median (range)",
    "env steps to solve, median", "gradient steps to solve, median", "wall-clock to solve, median",
    "best 100-episode mean, median", "collapsed after solving",
)  # fmt: skip


@dataclass(frozen=True)
class BenchSetup:
    """One row of the matrix: what ``python -m sb3_tennis.train`` gets, and a name for the results."""

    name: str
    view: str
    algo: str
    obs: str = "local"
    config: str | None = None  # "zoo_configs/<file>.yml[:entry]"; None: zoo_configs/<algo>.yml, view entry
    what: str = ""

    def config_spec(self) -> str | None:
        """``config`` with the project's zoo_configs/ folder resolved (where the package installed it)."""
        if self.config is None:
            return None
        file, _, entry = self.config.partition(":")
        path = zoo_config_path(Path(file).stem) if file.startswith("zoo_configs/") else Path(file)
        return f"{path}:{entry}" if entry else str(path)

    def setup(self, seed: int, cap: int | None = None) -> Setup:
        return Setup(self.view, self.algo, self.obs, seed, self.config_spec(), cap)

    def entry(self) -> dict[str, Any]:
        return self.setup(0).entry()[1]

    def command(self, seed: int | str = "S", cap: int = DEFAULT_CAP, out: str = "benchmarks/results") -> str:
        """The plain training command of this row (what the benchmark runs, less --after-solve)."""
        parts = ["python -m sb3_tennis.train", f"--view {self.view}", f"--algo {self.algo}"]
        if self.obs != "local":
            parts.append(f"--obs {self.obs}")
        if self.config:
            parts.append(f"--config {self.config}")
        parts += [f"--seed {seed}", f"--total-timesteps {cap}", f"--out {out}/{self.name}/seed{seed}"]
        return " ".join(parts)


SETUPS: tuple[BenchSetup, ...] = (
    BenchSetup("joint-ddpg", "joint", "ddpg", what="setup 1: joint action, centralised"),
    BenchSetup("joint-td3", "joint", "td3", what="setup 1: joint action, centralised"),
    BenchSetup("full-obs-ddpg", "shared", "ddpg", "full", what="setup 2: full observation, own action"),
    BenchSetup("full-obs-td3", "shared", "td3", "full", what="setup 2: full observation, own action"),
    BenchSetup("independent-ddpg", "independent", "ddpg", what="setup 3: independent learners"),
    BenchSetup("independent-td3", "independent", "td3", what="setup 3: independent learners"),
    BenchSetup("maddpg", "joint", "maddpg", what="setup 4: MADDPG"),
    BenchSetup("matd3", "joint", "maddpg", config="zoo_configs/maddpg.yml:matd3", what="setup 4: MATD3"),
    BenchSetup("shared-ddpg", "shared", "ddpg", what="shared parameters, mirrored observations"),
    BenchSetup("shared-td3", "shared", "td3", what="shared parameters, mirrored observations"),
    BenchSetup("selfplay-ddpg", "selfplay", "ddpg", what="one learner against its frozen snapshots"),
    BenchSetup("selfplay-td3", "selfplay", "td3", what="one learner against its frozen snapshots"),
    BenchSetup(
        "seed-report",
        "independent",
        "ddpg",
        config="zoo_configs/ddpg.yml:seed-report",
        what="the seed report's configuration",
    ),
)
BY_NAME = {s.name: s for s in SETUPS}


# --- the after-solve phase ----------------------------------------------------------------------
class _ScoreWatcher(BaseCallback):
    """A callback that reads the run's ``TennisScoreCallback``, found among ``learn()``'s callbacks."""

    score_callback: Any = None

    def _on_training_start(self) -> None:
        self.score_callback = find_score_callback(self.locals.get("callback"))
        if self.score_callback is None:
            raise RuntimeError(f"{type(self).__name__} needs a TennisScoreCallback in the same learn() call")


class StopAtEpisode(_ScoreWatcher):
    """Stop a solved run once it has played ``episode`` episodes. The after-solve phase now gives
    the training a ``max_episodes`` cap instead; this stays for run.yml files that name it.

    For a run trained with ``stop_on_solved=False``: at that episode it sets the run's
    ``TennisScoreCallback.stop_on_solved``, which stops ``learn()`` and the independent view's loop
    of phases alike. It finds that callback among the ones ``learn()`` was given.
    """

    def __init__(self, episode: int, verbose: int = 0) -> None:
        super().__init__(verbose)
        self.episode = int(episode)

    def _on_step(self) -> bool:
        score = self.score_callback
        if score.tracker.solved and score.tracker.episodes >= self.episode:
            score.stop_on_solved = True
            return False
        return True


@dataclass(frozen=True)
class Caps:
    """Where an unsolved run stops: at the first of SB3 ``timesteps``, ``episodes`` and ``seconds`` of
    training (summed over resumes); None: no such cap."""

    timesteps: int = DEFAULT_CAP
    episodes: int | None = None
    seconds: float | None = None

    def reached(self, row: dict[str, Any]) -> bool:
        """Whether the run of ``row`` (``read_run``) has reached one of the caps."""
        return (
            row["timesteps"] >= self.timesteps
            or (self.episodes is not None and row["episodes"] >= self.episodes)
            or (self.seconds is not None and row["wall_clock_s"] >= self.seconds)
        )

    def record(self) -> dict[str, Any]:
        """The caps as bench.json and runs.csv record them."""
        return {"cap": self.timesteps, "cap_episodes": self.episodes, "cap_seconds": self.seconds}


def find_score_callback(callback: Any) -> Any:
    from sb3_tennis.callbacks import TennisScoreCallback

    if isinstance(callback, TennisScoreCallback):
        return callback
    for child in [*getattr(callback, "callbacks", []), getattr(callback, "callback", None)]:
        if child is not None and (found := find_score_callback(child)) is not None:
            return found
    return None


def callback_list(spec: Any) -> list[Any]:
    """A zoo entry's ``callback:`` as a list, without the after-solve stop."""
    items = [] if spec is None else spec if isinstance(spec, list) else [spec]
    return [c for c in items if not (c == STOP_CALLBACK or (isinstance(c, dict) and STOP_CALLBACK in c))]


# --- reading a run folder -------------------------------------------------------------------------
def analyse_scores(scores: Sequence[float], steps: Sequence[float] = (), wall_clock: Sequence[float] = ()):
    """Episodes, steps and wall-clock to solve, best mean and collapse of one run's score sequence.

    ``steps`` and ``wall_clock`` are scores.csv's columns of the same episodes (optional).
    """
    tracker = ScoreTracker(SOLVED_WINDOW, SOLVED_MEAN)
    means = []
    for score in scores:
        tracker.add(score)
        means.append(tracker.mean)
    solved = tracker.solved_at
    out: dict[str, Any] = {
        "solved": solved is not None,
        "episodes_to_solve": solved,
        "env_steps_to_solve": int(steps[solved - 1]) if solved and steps else None,
        "wall_clock_to_solve_s": round(float(wall_clock[solved - 1]), 2) if solved and wall_clock else None,
        "best_mean_100": None if tracker.best_mean == -math.inf else round(float(tracker.best_mean), 4),
        "final_mean_100": round(means[-1], 4) if means else None,
        "episodes": len(means),
        "collapsed": None,
        "collapsed_at": None,
        "min_mean_after_solve": None,
        "episodes_after_solve": len(means) - solved if solved else None,
    }
    after = means[solved:] if solved else []
    if after:
        out["min_mean_after_solve"] = round(min(after), 4)
        below = [solved + 1 + i for i, m in enumerate(after) if m < COLLAPSE_MEAN]
        out["collapsed"] = bool(below)
        out["collapsed_at"] = below[0] if below else None
    return out


def read_state(folder: Path) -> dict[str, Any] | None:
    """The run's checkpoint manifest (None if the folder holds no checkpointed run)."""
    run = Run(folder)
    return run.checkpoint_state() if run.run_yml.is_file() else None


def model_counters(path: Path) -> tuple[int, int]:
    """(``_n_updates``, ``num_timesteps``) of a saved SB3 model, from the zip's JSON ``data`` alone
    (no torch load: both are plain ints there)."""
    with zipfile.ZipFile(path) as z:
        data = json.loads(z.read("data"))
    return int(data["_n_updates"]), int(data["num_timesteps"])


def checkpoint_counters(folder: Path) -> tuple[int, int]:
    """Gradient steps and timesteps of the checkpoint, summed over a view's models, as its state.json
    records them (a checkpoint written before state.json counted gradient steps: from its models)."""
    run = Run(folder)
    state = run.checkpoint_state()
    if "gradient_steps" in state:
        return int(state["gradient_steps"]), sum(int(t) for t in state["timesteps"])
    counts = [model_counters(path) for path in run.checkpoint_models(state)]
    return sum(c[0] for c in counts), sum(c[1] for c in counts)


def read_run(folder: Path) -> dict[str, Any] | None:
    """One row of runs.csv from a run folder (None if it holds no checkpointed run)."""
    state = read_state(folder)
    if state is None:
        return None
    doc = Run(folder).read()
    setup = doc["setup"]
    bench = json.loads((folder / "bench.json").read_text()) if (folder / "bench.json").is_file() else {}
    cols = read_scores(folder / "scores.csv") if (folder / "scores.csv").is_file() else {}
    n = int(state["episodes"])  # rows past the checkpoint are dropped on resume: ignore them here too
    row: dict[str, Any] = analyse_scores(
        cols.get("score", [])[:n], cols.get("steps", [])[:n], cols.get("wall_clock", [])[:n]
    )
    gradient_steps, timesteps = checkpoint_counters(folder)
    caps = Caps(bench["cap"], bench.get("cap_episodes"), bench.get("cap_seconds")) if "cap" in bench else None
    solve = json.loads((folder / "solve.json").read_text()) if (folder / "solve.json").is_file() else None
    if row["solved"] and solve is None and setup.get("stop_on_solved", True):
        solve = {"gradient_steps": gradient_steps, "timesteps": timesteps}  # it stopped on the solve
    row.update(
        setup=bench.get("setup", folder.parent.name),
        seed=setup["seed"],
        view=setup["view"],
        algo=setup["algo"],
        obs=setup["obs"],
        config=BY_NAME[folder.parent.name].config if folder.parent.name in BY_NAME else setup["config"],
        gradient_steps_to_solve=solve["gradient_steps"] if row["solved"] and solve else None,
        timesteps_to_solve=solve["timesteps"] if row["solved"] and solve else None,
        env_steps=int(state["env_steps"]),
        gradient_steps=gradient_steps,
        timesteps=timesteps,
        wall_clock_s=round(float(state["wall_clock"]), 1),
        **(caps.record() if caps else dict.fromkeys(("cap", "cap_episodes", "cap_seconds"))),
        resumes=int(bench.get("resumes", 0)),
        run_dir=str(folder),
    )
    if row["solved"]:
        row["status"] = "solved"
    elif caps is not None and caps.reached(row):
        row["status"] = "capped"
    else:
        row["status"] = "unfinished"
    return row


def run_dir(out: Path, name: str, seed: int) -> Path:
    return Path(out) / name / f"seed{seed}"


def collect(out: Path) -> list[dict[str, Any]]:
    """Every checkpointed run under ``out`` of a setup of the matrix, in the matrix's order."""
    rows = []
    for bench_setup in SETUPS:
        folders = sorted((Path(out) / bench_setup.name).glob("seed*"), key=lambda p: p.name)
        for folder in folders:
            if folder.name[4:].isdigit() and (row := read_run(folder)) is not None:
                rows.append(row)
    rows.sort(key=lambda r: (list(BY_NAME).index(r["setup"]), r["seed"]))
    return rows


# --- launching one run ----------------------------------------------------------------------------
def _write(path: Path, data: str) -> None:
    atomic_write(path, data.encode())


def smoke_entry(bench_setup: BenchSetup) -> dict[str, Any]:
    """The row's entry with ``SMOKE_OVERRIDES`` (its view, algorithm, noise and callbacks kept)."""
    entry = {**bench_setup.entry(), **SMOKE_OVERRIDES}
    entry.pop("n_timesteps", None)
    return entry


def smoke_config(bench_setup: BenchSetup, folder: Path) -> str:
    """``smoke_entry`` written into the run folder; returns its spec for ``--config``."""
    path = folder / "smoke_config.yml"
    _write(path, yaml.safe_dump({"smoke": smoke_entry(bench_setup)}, sort_keys=False))
    return f"{path}:smoke"


def _warn_if_stale(folder: Path, bench_setup: BenchSetup, seed: int, entry: dict[str, Any]) -> None:
    doc = Run(folder).read()
    recorded = {k: doc["setup"][k] for k in ("view", "algo", "obs", "seed")}
    wanted = {"view": bench_setup.view, "algo": bench_setup.algo, "obs": bench_setup.obs, "seed": seed}
    if recorded != wanted:
        raise ValueError(f"{folder} holds a run of {recorded}, not of {wanted}: move it away")
    recorded_hp = {**doc["hyperparams"], "callback": callback_list(doc["hyperparams"].get("callback"))}
    wanted_hp = {**entry, "callback": callback_list(entry.get("callback"))}
    if recorded_hp != wanted_hp:
        print(
            f"warning: {folder} was trained with other hyperparameters than its entry has now; "
            "it goes on with its own (run.yml). Delete the folder to retrain it with the new ones.",
            file=sys.stderr,
        )


def launch(
    bench_setup: BenchSetup,
    seed: int,
    out: Path,
    caps: Caps = Caps(),
    after_solve: int = DEFAULT_AFTER_SOLVE,
    smoke: bool = False,
    progress_bar: bool = False,
    verbose: int = 1,
    log=print,
) -> str:
    """Train, continue or skip the run (``bench_setup``, ``seed``) in ``out``. Returns what it did:
    ``started``, ``resumed``, ``after-solve``, ``skipped`` (finished) or ``locked`` (another process
    is training it)."""
    folder = run_dir(out, bench_setup.name, seed)
    folder.mkdir(parents=True, exist_ok=True)
    tag = f"[{bench_setup.name} seed {seed}]"
    with open(folder / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            log(f"{tag} locked: another process is training it")
            return "locked"
        bench = json.loads((folder / "bench.json").read_text()) if (folder / "bench.json").is_file() else {}
        if bench and bool(bench.get("smoke")) != smoke:
            kind = "a smoke run" if bench.get("smoke") else "a full run"
            raise ValueError(f"{folder} holds {kind}: use another --out")
        actions = []
        for _ in range(3):  # at most: start or resume, then the after-solve phase, then nothing to do
            if read_state(folder) is None:
                setup = bench_setup.setup(seed, caps.timesteps)
                setup.max_episodes, setup.max_seconds = caps.episodes, caps.seconds
                if smoke:
                    setup.config = smoke_config(bench_setup, folder)
                    setup.phase_steps = SMOKE_PHASE_STEPS
                # without a checkpoint nothing is recorded: a run killed before its first starts again
                action, kwargs = "started", {"out": folder, "overwrite": not Run(folder).state_json.exists()}
            else:
                entry = smoke_entry(bench_setup) if smoke else bench_setup.entry()
                _warn_if_stale(folder, bench_setup, seed, entry)
                row = read_run(folder)
                assert row is not None
                action, kwargs = _next_step(folder, row, caps, after_solve)
                if action == "skipped" or action in actions:  # done, or no progress since the last try
                    if not actions:
                        log(f"{tag} finished ({row['status']}): skipped")
                    break
                setup = Setup(
                    total_timesteps=kwargs.pop("total_timesteps", caps.timesteps),
                    stop_on_solved=kwargs.pop("stop_on_solved", True),
                    max_episodes=kwargs.pop("max_episodes", caps.episodes),
                    max_seconds=float("inf") if action == "after-solve" else caps.seconds,  # no time cap
                )
            resumes = int(bench.get("resumes", 0)) + actions.count("resumed") + (action == "resumed")
            record = {"setup": bench_setup.name, **caps.record(), "smoke": smoke, "resumes": resumes}
            _write(folder / "bench.json", json.dumps(record))
            log(f"{tag} {action}" + (f": {after_solve} more episodes" if action == "after-solve" else ""))
            summary = train(setup, progress_bar=progress_bar, verbose=verbose, **kwargs)
            actions.append(action)
            if summary["solved_at"] is not None and not (folder / "solve.json").exists():
                _record_solve(folder)
            solved = f"solved at episode {summary['solved_at']}" if summary["solved_at"] else "not solved"
            log(f"{tag} {solved}; {summary['episodes']} episodes, {summary['timesteps']} timesteps, "
                f"{summary['wall_clock']} s")  # fmt: skip
        return actions[0] if actions else "skipped"


def _record_solve(folder: Path) -> None:
    """The counters at the solve, before an after-solve phase moves them on."""
    gradient_steps, timesteps = checkpoint_counters(folder)
    _write(folder / "solve.json", json.dumps({"gradient_steps": gradient_steps, "timesteps": timesteps}))


def _next_step(folder: Path, row: dict[str, Any], caps: Caps, after_solve: int) -> tuple[str, dict[str, Any]]:
    """What a checkpointed run needs next: ``skipped`` (nothing), ``resumed`` (towards the caps:
    timesteps, episodes, seconds) or ``after-solve`` (on past the solve, up to an episode: the
    resumed training's ``stop_on_solved=False`` and ``max_episodes``)."""
    if not row["solved"]:
        return ("skipped", {}) if caps.reached(row) else ("resumed", {"resume": folder})
    if not (folder / "solve.json").exists():
        _record_solve(folder)
    target = row["episodes_to_solve"] + after_solve
    if after_solve <= 0 or row["episodes"] >= target:
        return "skipped", {}
    doc = Run(folder).read()
    # Bounded by episodes, not by the cap: with n courts in parallel, after_solve more episodes take
    # at most (after_solve + n) * MAX_CYCLES court steps, and a court step is at most 2 timesteps
    # (the shared view's two rows).
    hp = doc["hyperparams"]
    court = CourtSettings.of(hp.get("env_kwargs"))
    courts = int(hp.get("n_envs", 1)) * int((hp.get("env_kwargs") or {}).get("n_courts", N_COURTS))
    courts *= views.get(row["view"]).models
    budget = row["timesteps"] + 2 * court.max_cycles * (after_solve + courts)
    after = {"total_timesteps": budget, "stop_on_solved": False, "max_episodes": target}
    return "after-solve", {"resume": folder, **after}


# --- the report ------------------------------------------------------------------------------------
def _cell(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "true" if value else "false"
    return str(value)


def write_csv(rows: Iterable[dict[str, Any]], path: Path) -> None:
    text = io.StringIO()
    writer = csv.writer(text, lineterminator="\n")
    writer.writerow(CSV_COLUMNS)
    writer.writerows([_cell(row[c]) for c in CSV_COLUMNS] for row in rows)
    _write(Path(path), text.getvalue())


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _median_with_unsolved(values: list[float | None]) -> float | None:
    """The median counting None (unsolved) as infinite; None if that median is infinite."""
    if not values:
        return None
    median = statistics.median([math.inf if v is None else v for v in values])
    return None if math.isinf(median) else median


def _num(value: float | None, unit: str = "") -> str:
    return "unsolved" if value is None else f"{value:,.0f}{unit}"


def markdown_table(rows: list[dict[str, Any]]) -> str:
    """The summary per setup: solved seeds, medians (an unsolved seed counts as never solving)."""
    lines = ["| " + " | ".join(TABLE_COLUMNS) + " |", "|" + "---|" * 4 + "---:|" * (len(TABLE_COLUMNS) - 4)]
    for bench_setup in SETUPS:
        runs = [r for r in rows if r["setup"] == bench_setup.name]
        if not runs:
            continue
        solved = [r for r in runs if r["solved"]]
        unfinished = sum(r["status"] == "unfinished" for r in runs)
        solved_cell = f"{len(solved)}/{len(runs)}" + (f" ({unfinished} unfinished)" if unfinished else "")
        episodes = [r["episodes_to_solve"] for r in runs]
        if solved:
            low = min(r["episodes_to_solve"] for r in solved)
            high = "unsolved" if len(solved) < len(runs) else f"{max(episodes):,}"
            episodes_cell = f"{_num(_median_with_unsolved(episodes))} ({low:,}-{high})"
        else:
            best = max(r["episodes"] for r in runs)
            episodes_cell = f"unsolved (up to {best:,} episodes played)"
        wall = _median_with_unsolved([r["wall_clock_to_solve_s"] for r in runs])
        means = [r["best_mean_100"] for r in runs if r["best_mean_100"] is not None]
        observed = [r for r in runs if r["collapsed"] is not None]
        collapsed = f"{sum(r['collapsed'] for r in observed)}/{len(observed)}" if observed else "-"
        cells = [
            bench_setup.name,
            bench_setup.view,
            bench_setup.algo if not bench_setup.config else f"{bench_setup.algo} ({bench_setup.config})",
            bench_setup.obs,
            solved_cell,
            episodes_cell,
            _num(_median_with_unsolved([r["env_steps_to_solve"] for r in runs])),
            _num(_median_with_unsolved([r["gradient_steps_to_solve"] for r in runs])),
            "unsolved" if wall is None else f"{wall / 60:.1f} min",
            f"{statistics.median(means):.2f}" if means else "-",
            collapsed,
        ]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def parse_markdown_table(text: str) -> list[dict[str, str]]:
    """A Markdown table back into rows (header names as keys)."""
    lines = [line.strip() for line in text.strip().splitlines() if line.strip().startswith("|")]
    split = [[c.strip() for c in line.strip("|").split("|")] for line in lines]
    header, separator, *body = split
    if not all(set(c) <= set("-:") and c for c in separator) or any(len(r) != len(header) for r in body):
        raise ValueError("not a Markdown table")
    return [dict(zip(header, r)) for r in body]


def _curves(rows: list[dict[str, Any]]) -> dict[str, list[list[float]]]:
    """Per setup, each seed's trailing 100-episode mean per episode."""
    out: dict[str, list[list[float]]] = {}
    for row in rows:
        cols = read_scores(Path(row["run_dir"]) / "scores.csv")
        scores = cols.get("score", [])[: row["episodes"]]
        tracker, means = ScoreTracker(), []
        for s in scores:
            tracker.add(s)
            means.append(tracker.mean)
        out.setdefault(row["setup"], []).append(means)
    return out


def plot_learning_curves(rows: list[dict[str, Any]], path: Path) -> None:
    """Per setup: the median and min-max over seeds of the trailing mean, against episodes."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    curves = _curves(rows)
    names = [s.name for s in SETUPS if s.name in curves]
    ncols = min(4, max(1, len(names)))
    nrows = max(1, math.ceil(len(names) / ncols))
    fig, axes = plt.subplots(nrows, ncols, figsize=(4 * ncols, 2.8 * nrows), sharey=True, squeeze=False)
    for ax in axes.flat[len(names) :]:
        ax.set_visible(False)
    for ax, name in zip(axes.flat, names):
        runs = [c for c in curves[name] if c]
        solved = sum(r["solved"] for r in rows if r["setup"] == name)
        ax.set_title(f"{name} ({solved}/{len(curves[name])} solved)", fontsize=10)
        ax.axhline(SOLVED_MEAN, color="black", ls="--", lw=1)
        ax.grid(alpha=0.3)
        if not runs:
            ax.text(0.5, 0.5, "no episodes yet", ha="center", transform=ax.transAxes)
            continue
        length = max(len(c) for c in runs)
        held = np.array([np.concatenate([c, np.full(length - len(c), c[-1])]) for c in runs])
        episodes = np.arange(1, length + 1)
        ax.fill_between(episodes, held.min(axis=0), held.max(axis=0), color="tab:blue", alpha=0.25, lw=0)
        ax.plot(episodes, np.median(held, axis=0), color="tab:blue", lw=1.5)
    for ax in axes[-1]:
        ax.set_xlabel("episode")
    for ax in axes[:, 0]:
        ax.set_ylabel("mean of last 100")
    fig.suptitle("Trailing 100-episode mean score: median over seeds, min-max band; dashed: 0.5 (solved)")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def plot_episodes_to_solve(rows: list[dict[str, Any]], path: Path) -> None:
    """Per setup: a box over the solved seeds and each seed as a point. Runs that did not solve
    within their cap are drawn on the "not solved" line above every solved one (x); unfinished runs
    at the episodes they have played so far (a lower bound, grey)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    names = [s.name for s in SETUPS if any(r["setup"] == s.name for r in rows)]
    fig, ax = plt.subplots(figsize=(max(6, 0.9 * len(names) + 2), 5))
    rng = np.random.default_rng(0)
    known = [r["episodes_to_solve"] if r["solved"] else r["episodes"] for r in rows] + [SEED_REPORT_EPISODES]
    top = 1.25 * max(max(known), 1)  # where the unsolved runs go
    style = {
        "solved": dict(marker="o", color="tab:blue", label="solved"),
        "capped": dict(marker="x", color="tab:red", label="not solved within the cap"),
        "unfinished": dict(marker="d", color="tab:gray", label="unfinished (episodes so far)"),
    }
    labels, plotted, values = [], set(), [top]
    for i, name in enumerate(names):
        runs = [r for r in rows if r["setup"] == name]
        solved = [r["episodes_to_solve"] for r in runs if r["solved"]]
        if solved:
            ax.boxplot([solved], positions=[i], widths=0.5, showfliers=False)
        for r in runs:
            y = {"solved": r["episodes_to_solve"], "capped": top}.get(r["status"], max(r["episodes"], 1))
            values.append(y)
            kw = dict(style[r["status"]])
            if r["status"] in plotted:
                kw.pop("label")
            plotted.add(r["status"])
            ax.scatter(i + rng.uniform(-0.15, 0.15), y, s=30, zorder=3, **kw)
        labels.append(f"{name} ({len(solved)}/{len(runs)})")
    ax.axhline(top, color="tab:red", lw=0.8, alpha=0.5)
    ax.axhline(SEED_REPORT_EPISODES, color="tab:green", ls="--", lw=1, label="seed report (2,450)")
    ax.axhline(TARGET_EPISODES, color="tab:purple", ls=":", lw=1, label="target of the best setup (200)")
    if max(values) / max(min(values), 1) > 20:
        ax.set_yscale("log")
    ax.set_xticks(range(len(names)), labels, rotation=45, ha="right", fontsize=8)
    ax.set_xlim(-0.7, max(len(names), 1) - 0.3)
    ax.set_ylabel("episodes to solve (100-episode mean >= 0.5)")
    ax.set_title("Episodes to solve per setup (solved seeds / seeds)")
    ax.legend(fontsize=8, loc="best")
    ax.grid(alpha=0.3, axis="y")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def totals(rows: list[dict[str, Any]]) -> str:
    """One sentence on the runs behind the table: how many, how they ended, the training time."""
    count = {st: sum(r["status"] == st for r in rows) for st in ("solved", "capped", "unfinished")}
    hours = sum(r["wall_clock_s"] for r in rows) / 3600
    text = f"{len(rows)} runs: {count['solved']} solved, {count['capped']} capped"
    text += f", {count['unfinished']} unfinished" if count["unfinished"] else ""
    text += f"; {hours:.1f} hours of training in all (each run's training loop, summed)"
    resumed = [f"{r['setup']} seed {r['seed']}" for r in rows if r["resumes"]]
    text += f"; resumed from a checkpoint: {', '.join(resumed)}." if resumed else "; none resumed."
    seeds = {s.name: sum(r["setup"] == s.name for r in rows) for s in SETUPS}
    if short := [f"{name}: {n}" for name, n in seeds.items() if n < len(DEFAULT_SEEDS)]:
        text += f" Setups with fewer than {len(DEFAULT_SEEDS)} seeds: {', '.join(short)}."
    return text


def publish(rows: list[dict[str, Any]], docs: Path, page: Path) -> None:
    """Put a full benchmark's results where the docs show them: the table (with ``totals``) between
    the ``PUBLISH_BEGIN`` and ``PUBLISH_END`` lines of ``page`` (docs/benchmark.md), the plots in
    ``docs``, and runs.csv (run folders relative to the results folder) and summary.md in
    ``docs/benchmark/``."""
    text = Path(page).read_text()
    begin, end = text.find(PUBLISH_BEGIN), text.find(PUBLISH_END)
    if begin < 0 or end < begin:
        raise ValueError(f"{page} has no {PUBLISH_BEGIN!r} line followed by a {PUBLISH_END!r} line")
    if not rows:
        raise ValueError("no runs to publish")
    docs, table = Path(docs), markdown_table(rows)
    (docs / "benchmark").mkdir(parents=True, exist_ok=True)
    relative = ({**r, "run_dir": f"{r['setup']}/seed{r['seed']}"} for r in rows)
    write_csv(relative, docs / "benchmark" / "runs.csv")
    _write(docs / "benchmark" / "summary.md", table)
    plot_learning_curves(rows, docs / "learning_curves.png")
    plot_episodes_to_solve(rows, docs / "episodes_to_solve.png")
    block = f"{PUBLISH_BEGIN}\n{totals(rows)}\n\n{table}\n{PUBLISH_END}"
    _write(Path(page), text[:begin] + block + text[end + len(PUBLISH_END) :])


def report(out: Path, log=print) -> list[dict[str, Any]]:
    """runs.csv, both plots and summary.md from the run folders under ``out``; prints the table."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    rows = collect(out)
    write_csv(rows, out / "runs.csv")
    plot_learning_curves(rows, out / "learning_curves.png")
    plot_episodes_to_solve(rows, out / "episodes_to_solve.png")
    table = markdown_table(rows)
    _write(out / "summary.md", table)
    log(table)
    return rows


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
    caps: Caps = Caps(),
    after_solve: int = DEFAULT_AFTER_SOLVE,
    smoke: bool = False,
    progress_bar: bool = False,
    verbose: int = 1,
    log=print,
) -> dict[tuple[str, int], str]:
    """Launch (or skip) every (setup, seed), rewriting runs.csv after each; then the full report."""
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


def main(argv: list[str] | None = None) -> None:
    if str(ROOT) not in sys.path:  # the after-solve callback is imported by name: benchmarks.compare_setups
        sys.path.insert(0, str(ROOT))
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("--out", type=Path, default=None, help=f"results folder (default {DEFAULT_OUT})")
    parser.add_argument("--seeds", type=int, nargs="+", default=list(DEFAULT_SEEDS))
    parser.add_argument("--only", nargs="+", metavar="NAME", help="these setups of the matrix only")
    parser.add_argument("--run", metavar="NAME", help="exactly one run: this setup, with --seed")
    parser.add_argument("--seed", type=int, help="the seed of --run")
    parser.add_argument("--cap-timesteps", type=float, default=DEFAULT_CAP, help="SB3 timesteps per run")
    parser.add_argument(
        "--cap-episodes",
        type=int,
        default=SEED_REPORT_EPISODES,
        help=f"episodes per unsolved run (default {SEED_REPORT_EPISODES}, the seed report's; 0: none)",
    )
    parser.add_argument(
        "--cap-minutes", type=float, default=None, help="training minutes per run (default: none)"
    )
    parser.add_argument(
        "--after-solve",
        type=int,
        default=DEFAULT_AFTER_SOLVE,
        metavar="EPISODES",
        help=f"episodes a solved run trains on, to see a collapse (default {DEFAULT_AFTER_SOLVE}; 0: stop)",
    )
    parser.add_argument("--report", action="store_true", help="no training: CSV, plots and table only")
    parser.add_argument(
        "--publish",
        action="store_true",
        help="--report, then the table into docs/benchmark.md, the plots and runs.csv into docs/",
    )
    parser.add_argument("--list", action="store_true", help="print the matrix and each row's command")
    parser.add_argument("--smoke", action="store_true", help=f"CI: seed 0, {SMOKE_CAP} timesteps, tiny nets")
    parser.add_argument("--progress-bar", action="store_true")
    args = parser.parse_args(argv)
    try:
        if args.list:
            for s in SETUPS:
                print(f"{s.name:17} {s.what}\n    {s.command()}")
            return
        if (args.run is None) != (args.seed is None):
            raise ValueError("--run NAME and --seed S go together")
        out = args.out or (SMOKE_OUT if args.smoke else DEFAULT_OUT)
        if args.report or args.publish:
            marker = Path(out) / "benchmark.json"
            kind = json.loads(marker.read_text())["kind"] if marker.is_file() else None
            if args.publish and kind != "full":
                raise ValueError(f"{out} holds no full benchmark ({marker}: {kind}): nothing to publish")
            rows = report(out)
            if args.publish:
                publish(rows, ROOT / "docs", ROOT / "docs" / "benchmark.md")
            return
        setups = select([args.run] if args.run else args.only)
        seeds = [args.seed] if args.run else args.seeds
        if args.smoke:
            seeds = seeds if args.run else seeds[:1]
            run_benchmark(setups, seeds, out, Caps(SMOKE_CAP), 0, True, verbose=0)
        else:
            caps = Caps(
                int(args.cap_timesteps),
                args.cap_episodes or None,
                None if args.cap_minutes is None else 60 * args.cap_minutes,
            )
            run_benchmark(setups, seeds, out, caps, args.after_solve, False, args.progress_bar)
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
