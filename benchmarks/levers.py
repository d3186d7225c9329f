"""Measure the levers of the fastest setup: variants of one zoo entry, each trained until solved or a cap.

    python benchmarks/levers.py --list
    python benchmarks/levers.py utd4-1court --seed 0          # one variant, one seed
    python benchmarks/levers.py --report                      # the ablation table of every run so far
    python benchmarks/levers.py --rank course-episode200-tau005 course-episode200-tau005-decay40k
    python benchmarks/levers.py --rank course course-nstep3 --plots docs/benchmark/levers   # + rliable plots
    python benchmarks/levers.py --power course-episode200-tau005   # seeds needed to tell 1.5x apart
    python benchmarks/levers.py --rank course course-utd8 --cpu "AMD EPYC"   # one CPU group's runs only

A variant is the base entry (``zoo_configs/ddpg.yml``, the shared view's) with some keys replaced
(``VARIANTS``; ``view``, ``algo`` and ``obs`` pick the setup, default shared, ddpg and local, and
the base entry is then that view's in ``zoo_configs/<algo>.yml``). Each run goes to
``<out>/<variant>/seed<S>/`` (a ``python -m sb3_tennis.train`` run folder) and stops when solved,
after ``--cap-episodes`` episodes, ``--cap-steps`` timesteps (court steps on a one-court joint
view) or ``--cap-seconds`` of training; one line per run is
appended to ``<out>/levers.csv``. A run killed before its line (Ctrl-C, SIGTERM, SIGKILL) is
continued from its last complete checkpoint by the next command that names it, with the caps given
then; its line counts the times (``resumes``): a resumed run plays new episodes from its
checkpoint, so it is not the uninterrupted run of its seed. A run that finished but was killed
before its line gets its line from its ``summary.json``, without training. A variant or seed named
twice runs once, and a run whose line another process wrote meanwhile is skipped. Runs on one core
each (``train`` sets one torch thread), so two can share this 2-core machine; their wall-clocks are
then comparable with each other, not with a run on an idle machine.
"""

from __future__ import annotations

import argparse
import csv
import io
import sys
from pathlib import Path
from typing import Any

import yaml

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:  # run as a script: benchmarks/ is then not importable by itself
    sys.path.insert(0, str(ROOT))

from benchmarks.matrix import SEED_REPORT_EPISODES  # noqa: E402
from benchmarks.report import _median_with_unsolved, _num, read_csv  # noqa: E402
from sb3_tennis.config import read_entry  # noqa: E402
from sb3_tennis.run import Run, RunBusy, atomic_write, cpu_of  # noqa: E402
from sb3_tennis.train import Setup, train, zoo_config_path  # noqa: E402

DEFAULT_OUT = ROOT / "benchmarks" / "results-levers"
COLUMNS = (
    "variant", "seed", "solved_at", "episodes", "env_steps", "timesteps", "gradient_steps", "wall_clock",
    "best_mean", "stopped_by", "cap_episodes", "cap_seconds", "machine", "resumes", "cap_steps",
)  # fmt: skip
NO_STEP_CAP = 10**8  # the timesteps of a run without --cap-steps: its other caps stop it
COURSE_NOISE = {"noise_type": "course-ou", "sigma": 0.1, "theta": 0.15}


def noise(**kwargs: Any) -> list[dict[str, Any]]:
    """A ``callback:`` list with the noise callback only."""
    return [{"sb3_tennis.callbacks.ActionNoiseCallback": kwargs}]


def per_episode(updates: int, max_per_step: int = 32) -> dict[str, Any]:
    return {
        "sb3_tennis.callbacks.UpdatesPerEpisodeCallback": {"updates": updates, "max_per_step": max_per_step}
    }


EPISODE200 = [*noise(**COURSE_NOISE), per_episode(200)]  # the callbacks of course-episode200


def course(**overrides: Any) -> dict[str, Any]:
    """A variant of the course-style baseline (``zoo_configs/ddpg.yml:course``, shared view)."""
    return {"entry": "ddpg:course", **overrides}


VARIANTS: dict[str, dict[str, Any]] = {
    # The shared view's earlier entry (8 courts, 4 gradient steps per step: 0.5 per court step) and its levers
    "base": {"entry": "ddpg:shared-8courts"},
    "utd1-8courts": {"entry": "ddpg:shared-8courts", "gradient_steps": 8},
    "utd2-2courts": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 2}},
    "utd4-1court": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 1}},
    "utd8-1court": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 1}, "gradient_steps": 8},
    "nstep3": {"entry": "ddpg:shared-8courts", "n_steps": 3},
    "utd4-1court-nstep3": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 1}, "n_steps": 3},
    "utd2-2courts-nstep3": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 2}, "n_steps": 3},
    "utd4-1court-b128": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 1}, "batch_size": 128},
    "utd4-1court-tau005": {"entry": "ddpg:shared-8courts", "env_kwargs": {"n_courts": 1}, "tau": 0.005},
    "full": {"entry": "ddpg:shared-8courts", "obs": "full"},  # setup 2's observation: the other racket's too
    "full-2courts": {"entry": "ddpg:shared-8courts", "obs": "full", "env_kwargs": {"n_courts": 2}},
    "full-4courts": {"entry": "ddpg:shared-8courts", "obs": "full", "env_kwargs": {"n_courts": 4}},
    "full-utd4-1court": {"entry": "ddpg:shared-8courts", "obs": "full", "env_kwargs": {"n_courts": 1}},
    "full-utd1-8courts": {"entry": "ddpg:shared-8courts", "obs": "full", "gradient_steps": 8},
    "maddpg": {"view": "joint", "algo": "maddpg", "entry": "maddpg:8envs"},  # 8 envs, 4 gradient steps
    "maddpg-4envs": {"view": "joint", "algo": "maddpg", "entry": "maddpg:8envs", "n_envs": 4},
    "maddpg-2envs": {"view": "joint", "algo": "maddpg", "entry": "maddpg:8envs", "n_envs": 2},
    "maddpg-b512": {"view": "joint", "algo": "maddpg", "entry": "maddpg:8envs", "batch_size": 512},
    # The course-style baseline and its levers, one at a time.
    "course": course(),
    "course-layernorm": course(policy_kwargs="dict(net_arch=[128, 128], norm='layer')"),
    "course-nonorm": course(policy_kwargs="dict(net_arch=[128, 128], norm=None)"),
    "course-sb3-mlp": course(policy="MlpPolicy", policy_kwargs="dict(net_arch=[128, 128])"),
    "course-gaussian-ou": course(
        callback=noise(noise_type="ornstein-uhlenbeck", sigma=0.2, theta=0.15, dt=1.0)
    ),
    "course-sigma-decay": course(callback=noise(**COURSE_NOISE, final_sigma=0.0, decay_steps=30_000)),
    "course-nstep3": course(n_steps=3),
    "course-utd2": course(gradient_steps=2),
    "course-utd8": course(gradient_steps=8),
    "course-2courts": course(env_kwargs={"n_courts": 2}),
    "course-8courts": course(env_kwargs={"n_courts": 8}),
    "course-b256": course(batch_size=256),
    # the shipped TD3 entry of the shared view on one court: 4 updates per court step, not 0.5
    "td3-1court": {"algo": "td3", "entry": "td3:shared-8courts", "env_kwargs": {"n_courts": 1}},
    "course-episode400": course(callback=[*noise(**COURSE_NOISE), per_episode(400, max_per_step=64)]),
    # levers of the default (course-episode200): more learning from each of its gradient steps
    "course-episode200-tau005": course(callback=EPISODE200, tau=0.005),
    "course-episode200-lr1e3": course(callback=EPISODE200, learning_rate=1e-3),
    "course-episode200-b64": course(callback=EPISODE200, batch_size=64),
    # levers of the default (course-episode200-tau005): the noise fades out (sigma, and with it the
    # course noise's drift, linearly to 0 over 20,000 or 10,000 court steps: 2 timesteps each)
    "course-episode200-tau005-decay40k": course(
        callback=[*noise(**COURSE_NOISE, final_sigma=0.0, decay_steps=40_000), per_episode(200)], tau=0.005
    ),
    # ... and with half the batch (64): noisier gradients, a cheaper gradient step
    "course-episode200-tau005-b64": course(callback=EPISODE200, tau=0.005, batch_size=64),
    "course-episode200-tau005-decay20k": course(
        callback=[*noise(**COURSE_NOISE, final_sigma=0.0, decay_steps=20_000), per_episode(200)], tau=0.005
    ),
    # ... and with 3-step returns (SB3's n_steps), as the course baseline's course-nstep3
    "course-episode200-tau005-nstep3": course(callback=EPISODE200, tau=0.005, n_steps=3),
    # ... and with target networks that follow twice as fast again (tau 0.01)
    "course-episode200-tau01": course(callback=EPISODE200, tau=0.01),
    # a lever of the default (course-episode200-tau005) for wall-clock: half the gradient steps an
    # episode, the targets moving as far per episode (tau 0.01)
    "course-episode100-tau01": course(callback=[*noise(**COURSE_NOISE), per_episode(100)], tau=0.01),
    # levers of the default (course-episode200-tau005) for episodes: twice the budget an episode;
    # a shorter horizon; half the noise (and its drift); twice the learning rate
    "course-episode400-tau005": course(
        callback=[*noise(**COURSE_NOISE), per_episode(400, max_per_step=64)], tau=0.005
    ),
    "course-episode200-tau005-gamma095": course(callback=EPISODE200, tau=0.005, gamma=0.95),
    "course-episode200-tau005-sigma005": course(
        callback=[*noise(**{**COURSE_NOISE, "sigma": 0.05}), per_episode(200)], tau=0.005
    ),
    "course-episode200-tau005-lr4e4": course(callback=EPISODE200, tau=0.005, learning_rate=4e-4),
    "course-episode200-tau005-lr8e4": course(callback=EPISODE200, tau=0.005, learning_rate=8e-4),
    # ... and the first 2,000 timesteps (1,000 court steps, about 50 episodes) played at random
    # (SB3's learning_starts: uniform actions), which hit the ball in about 1 episode of 5
    "course-episode200-tau005-warmup2k": course(callback=EPISODE200, tau=0.005, learning_starts=2000),
    # ... and for the slow seeds' plateau (one or two hits an episode for 200 episodes): half as many
    # updates again an episode; twice the noise (and its drift towards the net and up); twice the units
    "course-episode300-tau005": course(
        callback=[*noise(**COURSE_NOISE), per_episode(300, max_per_step=48)], tau=0.005
    ),
    "course-episode200-tau005-sigma02": course(
        callback=[*noise(**{**COURSE_NOISE, "sigma": 0.2}), per_episode(200)], tau=0.005
    ),
    "course-episode200-tau005-net256": course(
        callback=EPISODE200, tau=0.005, policy_kwargs="dict(net_arch=[256, 256], norm='batch')"
    ),
    # ... and at most 8 updates a court step (not 32): fewer on the short episodes before the first
    # hits (200 updates of an episode of 15 court steps drawn from a buffer of a few hundred)
    "course-episode200-tau005-max8": course(
        callback=[*noise(**COURSE_NOISE), per_episode(200, max_per_step=8)], tau=0.005
    ),
    "course-episode200-tau005-max4": course(
        callback=[*noise(**COURSE_NOISE), per_episode(200, max_per_step=4)], tau=0.005
    ),
    # study shared-ddpg-entry's trial 8 (docs/tuning.md), on seeds the study never saw
    "study-trial8": course(
        learning_rate=9.196549768176405e-05,
        tau=0.010358079977006635,
        callback=[
            *noise(noise_type="course-ou", sigma=0.060318681409517266, theta=0.15),
            per_episode(400),
        ],
    ),
    # study joint-maddpg-entry's trial 5 (docs/tuning.md), on seeds the study never saw, against the
    # hand-set joint entry the study searched around (zoo_configs/maddpg.yml's sb3_tennis/TennisJoint-v0)
    "joint-entry": {"view": "joint", "algo": "maddpg"},
    "study-maddpg-trial5": {"view": "joint", "algo": "maddpg", "entry": "maddpg:study-trial5"},
    "maddpg-course": {"view": "joint", "algo": "maddpg", "entry": "maddpg:course"},
    # MADDPG's entry of the comparison (the default's recipe, joint view), 3-step returns per agent
    "maddpg-nstep3": {"view": "joint", "algo": "maddpg", "n_steps": 3},
    # the seed report's configuration (independent DDPG, its hyperparameters, the course's noise)
    "seed-report": {"view": "independent", "entry": "ddpg:seed-report"},
    # ... with both learners learning at every step from every court step (local critics)
    "seed-report-simultaneous": {"view": "joint", "algo": "maddpg", "entry": "maddpg:seed-report"},
    # ... with SB3's Gaussian OU noise (dt = 1) in place of the course's drifting one, same sigma, theta
    "seed-report-simultaneous-gaussian": {
        "view": "joint",
        "algo": "maddpg",
        "entry": "maddpg:seed-report",
        "callback": noise(noise_type="ornstein-uhlenbeck", sigma=0.15, theta=0.2),
    },
    "course-td3": course(algo="td3"),  # TD3's three refinements on top, then each one removed:
    "course-td3-no-smoothing": course(algo="td3", target_policy_noise=0.0),
    "course-td3-one-critic": course(
        algo="td3", policy_kwargs="dict(net_arch=[128, 128], norm='batch', n_critics=1)"
    ),
    "course-td3-no-delay": course(algo="td3", policy_delay=1),
    # sb3-contrib's CrossQ and TQC, their shared-view entries on one court (4 updates per court step)
    "crossq-1court": {"algo": "crossq", "env_kwargs": {"n_courts": 1}},
    "tqc-1court": {"algo": "tqc", "env_kwargs": {"n_courts": 1}},
    # the course baseline with many updates while episodes are short (timesteps: 2 per court step)
    "course-layernorm-utd16-early": course(
        policy_kwargs="dict(net_arch=[128, 128], norm='layer')",
        callback=[
            *noise(**COURSE_NOISE),
            {"sb3_tennis.callbacks.GradientStepsCallback": {"schedule": {0: 16, 10_000: 4}}},
        ],
    ),
    # a fixed number of updates per episode: many per step while episodes are short, few in rallies
    "course-episode200": course(callback=[*noise(**COURSE_NOISE), per_episode(200)]),
    "course-layernorm-episode200": course(
        callback=[*noise(**COURSE_NOISE), per_episode(200)],
        policy_kwargs="dict(net_arch=[128, 128], norm='layer')",
    ),
    "utd4-1court-sigma-decay": {
        "entry": "ddpg:shared-8courts",
        "env_kwargs": {"n_courts": 1},
        "callback": [
            {
                "sb3_tennis.callbacks.ActionNoiseCallback": {
                    "noise_type": "ornstein-uhlenbeck",
                    "sigma": 0.3,
                    "theta": 0.15,
                    "dt": 1.0,
                    "final_sigma": 0.05,
                    "decay_steps": 50000,
                }
            }
        ],
    },  # fmt: skip
}


def base_entry(view: str = "shared", algo: str = "ddpg", entry: str | None = None) -> dict[str, Any]:
    """The view's entry in zoo_configs/<algo>.yml, or ``entry`` (``"<file>:<name>"``: the entry
    ``name`` of zoo_configs/<file>.yml), as ``python -m sb3_tennis.train`` reads it."""
    if entry is not None:
        file, name = entry.split(":")
        return read_entry(zoo_config_path(file), name)[1]
    return Setup(view, algo).entry()[1]


def done_runs(out: Path) -> set[tuple[str, int]]:
    """(variant, seed) of the rows already in levers.csv: a re-run skips them."""
    path = out / "levers.csv"
    if not path.exists():
        return set()
    with open(path, newline="") as f:
        return {(row["variant"], int(row["seed"])) for row in csv.DictReader(f)}


def run_variant(
    name: str, seed: int, out: Path, cap_episodes: int, cap_seconds: float, cap_steps: int | None = None
) -> dict[str, Any]:
    if name not in VARIANTS:
        raise ValueError(f"unknown variant {name!r}; expected one of {list(VARIANTS)}")
    folder = out / name / f"seed{seed}"
    folder.mkdir(parents=True, exist_ok=True)
    resumes_txt = folder / "resumes.txt"
    resumes = int(resumes_txt.read_text()) if resumes_txt.exists() else 0
    caps = {
        "total_timesteps": cap_steps or NO_STEP_CAP,
        "max_episodes": cap_episodes,
        "max_seconds": cap_seconds,
    }
    run = Run(folder)
    summary = run.summary()  # finished, and killed before its row: the row, nothing to train
    if summary is not None:
        cap_episodes, cap_seconds, cap_steps = (
            run.setup().get(k) for k in ("max_episodes", "max_seconds", "total_timesteps")
        )
    elif run.state_json.exists():  # killed before its row: on from its last complete checkpoint
        atomic_write(resumes_txt, str(resumes + 1).encode())  # before: a run killed again counts it
        try:
            summary = train(Setup(**caps), resume=folder, progress_bar=False, verbose=0)
        except ValueError:  # refused (another process holds it, a bad checkpoint): no resume happened
            atomic_write(resumes_txt, str(resumes).encode())
            raise
        resumes += 1
    else:
        config = folder / "variant.yml"
        overrides = dict(VARIANTS[name])
        view, algo, obs, entry = (
            overrides.pop(k, d)
            for k, d in (("view", "shared"), ("algo", "ddpg"), ("obs", "local"), ("entry", None))
        )
        variant = {name: {**base_entry(view, algo, entry), **overrides}}
        config.write_text(yaml.safe_dump(variant, sort_keys=False))
        setup = Setup(view, algo, obs, seed=seed, config=f"{config}:{name}", **caps)
        # a folder without a checkpoint holds nothing to keep (a run killed while it started)
        summary = train(setup, out=folder, overwrite=True, progress_bar=False, verbose=0)
    row = {"variant": name, "seed": seed, **{k: summary.get(k) for k in COLUMNS[2:-2]}}
    row.update(cap_episodes=cap_episodes, cap_seconds=cap_seconds, resumes=resumes)
    row.update(cap_steps=cap_steps if cap_steps not in (None, NO_STEP_CAP) else "")
    append_row(out / "levers.csv", row)
    return row


def append_row(path: Path, row: dict[str, Any]) -> None:
    """Append ``row`` to levers.csv; a file with older columns is first rewritten with today's (the
    new columns empty in its rows)."""
    if path.exists():
        with open(path, newline="") as f:
            reader = csv.DictReader(f)
            if tuple(reader.fieldnames or ()) != COLUMNS:
                old = list(reader)
                text = io.StringIO()
                writer = csv.DictWriter(text, COLUMNS, lineterminator="\n")
                writer.writeheader()
                writer.writerows({k: r.get(k, "") for k in COLUMNS} for r in old)
                atomic_write(path, text.getvalue().encode())
    new = not path.exists()
    with open(path, "a", newline="") as f:
        writer = csv.DictWriter(f, COLUMNS, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerow(row)


def describe(value: Any) -> Any:
    """A ``callback:`` list as ``Name(key=value, ...)``, the noise callback left out when it is the
    course baseline's; anything else as it is."""
    if not isinstance(value, list):
        return value
    parts = []
    for spec in value:
        ((name, kwargs),) = spec.items()
        if not (name.endswith("ActionNoiseCallback") and kwargs == COURSE_NOISE):
            args = ", ".join(f"{k}={v}" for k, v in kwargs.items())
            parts.append(f"{name.rsplit('.', 1)[-1]}({args})")
    return " + ".join(parts)


def cpu(row: dict[str, str]) -> str:
    """The CPU of a row's ``machine`` (``"AMD EPYC"``), "" where it was not recorded."""
    return cpu_of(row.get("machine"))


# CPUs measured to give the same runs (the same seed, episodes and steps; docs/training.md), each
# with the name its runs go under: ``table`` and ``rank`` count a seed once a group
SAME_RUNS = {
    "AMD EPYC family 23 model 1": "AMD EPYC",
    "AMD EPYC family 25 model 1": "AMD EPYC",
    "AMD EPYC family 26 model 2": "AMD EPYC",
    "Intel(R) Xeon(R) Processor family 6 model 167": "Intel Xeon",
}


def runs_of(row: dict[str, str]) -> str:
    """The name a row's runs go under: its CPU's group of ``SAME_RUNS``, else its CPU."""
    return SAME_RUNS.get(cpu(row), cpu(row)) or "not recorded"


def of_cpu(rows: list[dict[str, str]], group: str | None) -> list[dict[str, str]]:
    """The rows whose runs go under ``group`` (``runs_of``); all of them for None."""
    if group is None:
        return rows
    groups = sorted({runs_of(r) for r in rows})
    if group not in groups:
        raise ValueError(f"--cpu {group!r}: levers.csv has runs of {groups}")
    return [r for r in rows if runs_of(r) == group]


def run_key(row: dict[str, str]) -> tuple:
    """What makes two rows one run: the same variant, seed, solve, court steps and gradient steps."""
    return row["variant"], row["seed"], row["solved_at"], row["env_steps"], row.get("gradient_steps")


def distinct_runs(rows: list[dict[str, str]], variants: list[str]) -> list[dict[str, str]]:
    """The runs of ``variants``, one per seed and ``runs_of`` group: the row that went furthest (the
    solved one, else the most court steps: a run its wall-clock cap cut short is the start of the
    same seed's longer run on a CPU of its group), and a run that another CPU reproduced (the same
    seed, episodes and steps) once, the first."""
    reproduced: dict[tuple, dict[str, str]] = {}
    for r in rows:
        if r["variant"] in variants:
            reproduced.setdefault(run_key(r), r)
    furthest: dict[tuple, dict[str, str]] = {}
    for r in reproduced.values():
        key = (r["variant"], runs_of(r), r["seed"])
        held = furthest.setdefault(key, r)
        if not held["solved_at"] and (r["solved_at"] or float(r["env_steps"]) > float(held["env_steps"])):
            furthest[key] = r
    return list(furthest.values())


def wall_clock(rows: list[dict[str, str]], runs: list[dict[str, str]]) -> str:
    """The median wall-clock to solve of ``runs``, a variant's ``distinct_runs`` of one group; where
    CPUs of the group ran them (the rows of ``rows`` that are these runs), each CPU's median and run
    count."""

    def minutes(runs: list[dict[str, str]]) -> str:
        wall = _median_with_unsolved([float(r["wall_clock"]) if r["solved_at"] else None for r in runs])
        return "unsolved" if wall is None else f"{wall / 60:.1f} min"

    furthest = {run_key(r) for r in runs}
    by_cpu: dict[str, dict[str, dict[str, str]]] = {}
    for r in rows:
        if run_key(r) in furthest:
            by_cpu.setdefault(cpu(r) or "not recorded", {}).setdefault(r["seed"], r)
    if len(by_cpu) == 1 or minutes(runs) == "unsolved":
        return minutes(runs)
    return "; ".join(f"{minutes([*seeds.values()])} ({name}, {len(seeds)})" for name, seeds in by_cpu.items())


def table(rows: list[dict[str, str]]) -> str:
    """The ablation table: per variant, the seeds solved and the medians to solve over every seed
    run (an unsolved seed counts as never solving, so a median is "unsolved" unless half solved).
    Rows of several CPUs get a column naming them, and a row per variant and ``runs_of`` group: the
    same seed takes another course on a CPU of another group. A seed counts once a group (its
    ``distinct_runs`` row, whose wall-clock is that of the CPU that ran it)."""
    by_cpu = len({runs_of(r) for r in rows}) > 1
    header = (
        "| variant | what it changes | " + "machine | " * by_cpu + "solved | episodes | court steps"
        " | gradient steps | wall-clock |\n|---|---|" + "---|" * by_cpu + "---:|---:|---:|---:|---:|\n"
    )
    lines = []
    unique = distinct_runs(rows, list(dict.fromkeys(r["variant"] for r in rows)))
    for name, machine in dict.fromkeys((r["variant"], runs_of(r) if by_cpu else "") for r in rows):
        runs = [r for r in unique if r["variant"] == name and (not by_cpu or runs_of(r) == machine)]
        solved = [bool(r["solved_at"]) for r in runs]

        def median(key: str, runs=runs, solved=solved) -> float | None:
            return _median_with_unsolved([float(r[key]) if ok else None for r, ok in zip(runs, solved)])

        changes = {  # the course-style baseline's entry goes without saying
            k: describe(v) for k, v in VARIANTS.get(name, {}).items() if (k, v) != ("entry", "ddpg:course")
        }
        cells = [
            name,
            ", ".join(f"{k}: {v}" for k, v in changes.items()).replace("|", "/") or "-",
            *([machine] if by_cpu else []),
            f"{sum(solved)}/{len(runs)}",
            _num(_median_with_unsolved([int(r["solved_at"]) if r["solved_at"] else None for r in runs])),
            _num(median("env_steps")),
            _num(median("gradient_steps")),
            wall_clock(rows, runs),
        ]
        lines.append("| " + " | ".join(cells) + " |\n")
    return header + "".join(lines)


def rank(
    rows: list[dict[str, str]], variants: list[str], reps: int | None = None, plots: Path | None = None
) -> str:
    """The comparison's ranking (``benchmarks.stats``: rliable's IQM of court steps to solve with
    bootstrap intervals, the probability of improvement) of the given variants' runs; a run that
    another machine reproduced (the same seed, episodes and steps) counts once. Where the runs left
    come from several CPUs, each variant is ranked once per CPU (``name (CPU)``; the CPUs of
    ``SAME_RUNS`` under one name): a seed takes another course on another CPU. With ``plots``, a
    folder, rliable's plots of the ranking go there (``benchmarks.stats.plot``)."""
    from benchmarks import stats

    missing = [v for v in variants if not any(r["variant"] == v for r in rows)]
    if len(variants) < 2 or missing:
        without = f" ({', '.join(missing)}: no runs in levers.csv)" if missing else ""
        raise ValueError(f"--rank takes two or more variants with runs; got {variants}{without}")
    unique = distinct_runs(rows, variants)
    by_cpu = len({runs_of(r) for r in unique}) > 1
    setup = lambda r: f"{r['variant']} ({runs_of(r)})" if by_cpu else r["variant"]  # noqa: E731
    runs = [
        {
            "setup": setup(r),
            "solved": bool(r["solved_at"]),
            "env_steps_to_solve": float(r["env_steps"]) if r["solved_at"] else None,
            "env_steps": float(r["env_steps"]),
        }
        for r in unique
    ]
    order = list(dict.fromkeys(setup(r) for v in variants for r in unique if r["variant"] == v))
    result = stats.ranking(runs, order, reps)
    if plots is not None:
        plots.mkdir(parents=True, exist_ok=True)
        stats.plot(runs, order, result, plots, reps)
    return stats.markdown(result)


def power(rows: list[dict[str, str]], variant: str, ratio: float) -> str:
    """``benchmarks.stats.power``'s table for the distinct runs of ``variant`` (the runs of every
    CPU pooled: each is a sample of one training): how many seeds a side
    a comparison needs to tell an entry ``ratio`` times faster from it."""
    from benchmarks import stats

    unique = distinct_runs(rows, [variant])
    unsolved = sum(not r["solved_at"] for r in unique)
    if len(unique) < 2 or unsolved:
        raise ValueError(
            f"--power takes a variant with 2 or more runs, all solved; {variant} has {len(unique)} "
            f"in levers.csv, {unsolved} of them unsolved"
        )
    steps = [float(r["env_steps"]) for r in unique]
    head = f"{variant}: {len(steps)} runs, court steps to solve {min(steps):,.0f} to {max(steps):,.0f}\n\n"
    return head + stats.power_markdown(steps, ratio)


def check_arguments(args: argparse.Namespace) -> None:
    """Every variant, seed and cap of a command, checked before any run starts."""
    from sb3_tennis.train import check_seed

    unknown = [name for name in args.variants if name not in VARIANTS]
    if unknown:
        raise ValueError(f"unknown variant(s) {unknown}; --list shows them")
    for seed in args.seed:
        check_seed(seed, "--seed")
    if args.cap_episodes < 1:
        raise ValueError(f"--cap-episodes {args.cap_episodes}: expected an integer >= 1")
    if not args.cap_seconds > 0:
        raise ValueError(f"--cap-seconds {args.cap_seconds:g}: expected seconds > 0")
    if args.cap_steps is not None and args.cap_steps < 1:
        raise ValueError(f"--cap-steps {args.cap_steps}: expected an integer >= 1")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter
    )
    parser.add_argument("variants", nargs="*")
    parser.add_argument("--seed", type=int, nargs="+", default=[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT)
    parser.add_argument("--cap-episodes", type=int, default=SEED_REPORT_EPISODES)
    parser.add_argument("--cap-seconds", type=float, default=900)
    parser.add_argument("--cap-steps", type=int, default=None, help="stop after this many timesteps")
    parser.add_argument(
        "--power",
        action="store_true",
        help="how many seeds a side tell an entry --ratio times faster than each variant given",
    )
    parser.add_argument("--ratio", type=float, default=1.5, help="the speed-up of --power (default 1.5)")
    parser.add_argument("--plots", type=Path, help="with --rank: write rliable's plots into this folder")
    parser.add_argument(
        "--cpu", help="with --report, --rank or --power: the runs of this CPU group only ('AMD EPYC')"
    )
    parser.add_argument("--list", action="store_true")
    parser.add_argument("--report", action="store_true")
    parser.add_argument(
        "--rank", action="store_true", help="rank the variants given by court steps to solve (rliable)"
    )
    args = parser.parse_args(argv)
    args.variants, args.seed = list(dict.fromkeys(args.variants)), list(dict.fromkeys(args.seed))
    csv_path = Path(args.out, "levers.csv")
    if (args.report or args.rank or args.power) and not csv_path.is_file():
        parser.error(f"no levers.csv in --out {args.out}: no run recorded there yet")
    if not (args.list or args.report or args.rank or args.variants):
        parser.error("name the variants to run (--list shows them), or give --list, --report or --rank")
    if args.plots and not args.rank:
        parser.error("--plots goes with --rank")
    if args.cpu and not (args.report or args.rank or args.power):
        parser.error("--cpu goes with --report, --rank or --power")
    if args.power and not (args.variants and args.ratio > 1):
        parser.error(f"--power takes the variants to measure and a --ratio above 1 (got {args.ratio:g})")
    if args.list:
        for name, overrides in VARIANTS.items():
            print(f"{name:26} {overrides}")
        return
    if args.report or args.rank or args.power:
        try:
            rows = of_cpu(read_csv(csv_path), args.cpu)
            if args.report:
                text = table(rows)
            elif args.rank:
                text = rank(rows, args.variants, plots=args.plots)
            else:
                text = "\n".join(power(rows, v, args.ratio) for v in args.variants)
        except ValueError as e:
            sys.exit(f"error: {e}")
        print(text, end="")
        return
    try:
        check_arguments(args)
        for name in args.variants:
            for seed in args.seed:
                if (name, seed) in done_runs(args.out):  # read again: another process may have written it
                    print(f"{name} seed {seed}: in {args.out / 'levers.csv'} already, skipped", flush=True)
                    continue
                try:
                    row = run_variant(
                        name, seed, args.out, args.cap_episodes, args.cap_seconds, args.cap_steps
                    )
                except RunBusy as e:  # another process trains it: the next run, as compare_setups does
                    print(f"{name} seed {seed}: skipped, {e}", flush=True)
                    continue
                print(row, flush=True)
    except ValueError as e:
        sys.exit(f"error: {e}")


if __name__ == "__main__":
    main()
