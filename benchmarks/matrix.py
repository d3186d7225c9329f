"""The benchmark's matrix and its runs: the setups (:data:`SETUPS`), the caps, reading a run folder
into a row of runs.csv, and launching, resuming or skipping one run. ``benchmarks/compare_setups.py``
is the command; :mod:`benchmarks.report` makes the tables and plots."""

from __future__ import annotations

import fcntl
import json
import math
import sys
import zipfile
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml
from stable_baselines3.common.callbacks import BaseCallback

from sb3_tennis import views
from sb3_tennis.callbacks import UPDATE_CALLBACKS, callback_items, callback_name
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
    "policy_kwargs": "dict(net_arch=[16, 16])",  # two layers: the course-style critic needs them
}
STOP_CALLBACK = "benchmarks.compare_setups.StopAtEpisode"
PUBLISH_BEGIN = "<!-- the table of benchmarks/compare_setups.py --publish: begin -->"
PUBLISH_END = "<!-- the table of benchmarks/compare_setups.py --publish: end -->"

CSV_COLUMNS = (
    "setup", "seed", "view", "algo", "obs", "config", "status", "solved", "episodes_to_solve",
    "env_steps_to_solve", "gradient_steps_to_solve", "timesteps_to_solve", "wall_clock_to_solve_s",
    "best_mean_100", "collapsed", "collapsed_at", "min_mean_after_solve", "episodes_after_solve",
    "final_mean_100", "episodes", "env_steps", "gradient_steps", "timesteps", "wall_clock_s", "cap",
    "cap_episodes", "cap_seconds", "resumes", "run_dir", "machine",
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

    def command(
        self, seed: int | str = "S", caps: Caps | None = None, out: str = "benchmarks/results"
    ) -> str:
        """The plain training command of this row: what the benchmark runs with ``caps`` (default:
        the benchmark's own), less --after-solve."""
        caps = caps or Caps(DEFAULT_CAP, SEED_REPORT_EPISODES)
        parts = ["python -m sb3_tennis.train", f"--view {self.view}", f"--algo {self.algo}"]
        if self.obs != "local":
            parts.append(f"--obs {self.obs}")
        if self.config:
            parts.append(f"--config {self.config}")
        parts += [f"--seed {seed}", f"--total-timesteps {caps.timesteps}"]
        if caps.episodes is not None:
            parts.append(f"--max-episodes {caps.episodes}")
        if caps.seconds is not None:
            parts.append(f"--max-seconds {caps.seconds:g}")
        parts.append(f"--out {out}/{self.name}/seed{seed}")
        return " ".join(parts)


SETUPS: tuple[BenchSetup, ...] = (  # in the order the matrix runs them, seed by seed
    BenchSetup("shared-ddpg", "shared", "ddpg", what="shared parameters, mirrored observations"),
    BenchSetup("full-obs-ddpg", "shared", "ddpg", "full", what="setup 2: full observation, own action"),
    BenchSetup("maddpg", "joint", "maddpg", what="setup 4: MADDPG"),
    BenchSetup("joint-ddpg", "joint", "ddpg", what="setup 1: joint action, centralised"),
    BenchSetup("selfplay-ddpg", "selfplay", "ddpg", what="one learner against its frozen snapshots"),
    BenchSetup("independent-ddpg", "independent", "ddpg", what="setup 3: independent learners"),
    BenchSetup("shared-td3", "shared", "td3", what="shared parameters, mirrored observations"),
    BenchSetup("matd3", "joint", "maddpg", config="zoo_configs/maddpg.yml:matd3", what="setup 4: MATD3"),
    BenchSetup("joint-td3", "joint", "td3", what="setup 1: joint action, centralised"),
    BenchSetup("full-obs-td3", "shared", "td3", "full", what="setup 2: full observation, own action"),
    BenchSetup("selfplay-td3", "selfplay", "td3", what="one learner against its frozen snapshots"),
    BenchSetup("independent-td3", "independent", "td3", what="setup 3: independent learners"),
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
    return [c for c in callback_items(spec) if callback_name(c) != STOP_CALLBACK]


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
    n = int(state["episodes"])  # rows past the checkpoint are dropped on resume: not read here either
    cols = read_scores(folder / "scores.csv", n) if (folder / "scores.csv").is_file() else {}
    row: dict[str, Any] = analyse_scores(*(cols.get(c, []) for c in ("score", "steps", "wall_clock")))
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
        machine=(Run(folder).summary() or {}).get("machine", ""),  # where its last session ran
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
    # callbacks that set gradient_steps themselves would undo the override's 1 per step
    kept = [c for c in callback_list(entry.get("callback")) if callback_name(c) not in UPDATE_CALLBACKS]
    entry["callback"] = kept
    return entry


def smoke_config(bench_setup: BenchSetup, folder: Path) -> str:
    """``smoke_entry`` written into the run folder; returns its spec for ``--config``."""
    path = folder / "smoke_config.yml"
    _write(path, yaml.safe_dump({"smoke": smoke_entry(bench_setup)}, sort_keys=False))
    return f"{path}:smoke"


def _warn_if_stale(
    folder: Path, bench_setup: BenchSetup, seed: int, entry: dict[str, Any], exact: bool = False
) -> None:
    doc = Run(folder).read()
    recorded = {k: doc["setup"][k] for k in ("view", "algo", "obs", "seed")}
    wanted = {"view": bench_setup.view, "algo": bench_setup.algo, "obs": bench_setup.obs, "seed": seed}
    if recorded != wanted:
        raise ValueError(f"{folder} holds a run of {recorded}, not of {wanted}: move it away")
    recorded_hp = {**doc["hyperparams"], "callback": callback_list(doc["hyperparams"].get("callback"))}
    wanted_hp = {**entry, "callback": callback_list(entry.get("callback"))}
    if recorded_hp != wanted_hp and exact:
        raise ValueError(
            f"{folder} was trained with other hyperparameters than its entry has now: a study counts "
            "only runs of its own entries; use another --out"
        )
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
    wait: bool = False,
    exact: bool = False,
) -> str:
    """Train, continue or skip the run (``bench_setup``, ``seed``) in ``out``. Returns what it did:
    ``started``, ``resumed``, ``after-solve``, ``skipped`` (finished) or ``locked`` (another process
    is training it; with ``wait``, it waits for that process instead, then goes on). ``exact`` (a
    study's run): a folder trained with other caps or hyperparameters is refused, not continued."""
    folder = run_dir(out, bench_setup.name, seed)
    folder.mkdir(parents=True, exist_ok=True)
    tag = f"[{bench_setup.name} seed {seed}]"
    with open(folder / ".lock", "w") as lock:
        try:
            fcntl.flock(lock, fcntl.LOCK_EX | (0 if wait else fcntl.LOCK_NB))
        except BlockingIOError:
            log(f"{tag} locked: another process is training it")
            return "locked"
        bench = json.loads((folder / "bench.json").read_text()) if (folder / "bench.json").is_file() else {}
        if bench and bool(bench.get("smoke")) != smoke:
            kind = "a smoke run" if bench.get("smoke") else "a full run"
            raise ValueError(f"{folder} holds {kind}: use another --out")
        made = {k: bench.get(k) for k in caps.record()}
        if exact and bench and made != caps.record():
            raise ValueError(f"{folder} holds a run made with the caps {made}, not {caps.record()}: a "
                             "study counts only runs of its own caps; use another --out")  # fmt: skip
        actions = []
        for _ in range(3):  # at most: start or resume, then the after-solve phase, then nothing to do
            if read_state(folder) is None:
                setup = bench_setup.setup(seed, caps.timesteps)
                setup.max_episodes, setup.max_seconds = caps.episodes, caps.seconds
                if smoke:
                    setup.config = smoke_config(bench_setup, folder)
                    if bench_setup.view == "independent":
                        setup.phase_steps = SMOKE_PHASE_STEPS
                # without a checkpoint nothing is recorded: a run killed before its first starts again
                action, kwargs = "started", {"out": folder, "overwrite": not Run(folder).state_json.exists()}
            else:
                entry = smoke_entry(bench_setup) if smoke else bench_setup.entry()
                _warn_if_stale(folder, bench_setup, seed, entry, exact)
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
