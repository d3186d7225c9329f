"""The benchmark's report: runs.csv, the Markdown tables, the plots, and the page they are published
to (docs/benchmark.md, between its markers). ``benchmarks/compare_setups.py`` is the command;
:mod:`benchmarks.matrix` the setups and the runs."""

from __future__ import annotations

import collections
import csv
import io
import math
import statistics
from collections.abc import Iterable
from pathlib import Path
from typing import Any

from benchmarks.matrix import (
    CSV_COLUMNS,
    DEFAULT_SEEDS,
    PUBLISH_BEGIN,
    PUBLISH_END,
    SEED_REPORT_EPISODES,
    SETUPS,
    TABLE_COLUMNS,
    TARGET_EPISODES,
    _write,
    collect,
)
from sb3_tennis.plot import read_scores
from sb3_tennis.run import cpu_of
from sb3_tennis.score import SOLVED_MEAN, ScoreTracker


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
    writer.writerows([_cell(row.get(c)) for c in CSV_COLUMNS] for row in rows)  # older rows lack some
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
        if "scores" in row:  # a matrix study's row carries its scores
            scores = row["scores"]
        else:
            scores = read_scores(Path(row["run_dir"]) / "scores.csv", row["episodes"]).get("score", [])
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
    cpus = collections.Counter(cpu_of(r.get("machine")) or "not recorded" for r in rows)
    if len(cpus) > 1 or "not recorded" not in cpus:
        shown = ", ".join(f"{cpu}: {n}" for cpu, n in cpus.items())
        text += f" Machines (where each run's last session ran): {shown}."
    seeds = {s.name: sum(r["setup"] == s.name for r in rows) for s in SETUPS}
    if short := [f"{name}: {n}" for name, n in seeds.items() if n < len(DEFAULT_SEEDS)]:
        text += f" Setups with fewer than {len(DEFAULT_SEEDS)} seeds: {', '.join(short)}."
    return text


def publish(rows: list[dict[str, Any]], docs: Path, page: Path) -> None:
    """Put a full benchmark's results where the docs show them: the table (with ``totals``) between
    the ``PUBLISH_BEGIN`` and ``PUBLISH_END`` lines of ``page`` (docs/benchmark.md), then rliable's
    ranking (``rank``); the plots, runs.csv (run folders relative to the results folder), summary.md
    and ranking.md in ``docs/benchmark/``."""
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
    plot_learning_curves(rows, docs / "benchmark" / "learning_curves.png")
    plot_episodes_to_solve(rows, docs / "benchmark" / "episodes_to_solve.png")
    ranking = rank(rows, docs / "benchmark")
    block = f"{PUBLISH_BEGIN}\n{totals(rows)}\n\n{table}\n{ranking}\n{PUBLISH_END}"
    _write(Path(page), text[:begin] + block + text[end + len(PUBLISH_END) :])


def report(out: Path, log=print, ranking: bool = False) -> list[dict[str, Any]]:
    """runs.csv, both plots and summary.md from the run folders under ``out``; prints the table."""
    return report_rows(collect(Path(out)), out, log, ranking)


def rank(rows: list[dict[str, Any]], folder: Path) -> str:
    """rliable's ranking of ``rows`` (``benchmarks.stats``): ranking.md and its plots in ``folder``;
    returns the Markdown. Unfinished runs are left out (their court steps to solve are not known
    yet, unsolved so far is not unsolved), and named."""
    from benchmarks import stats

    order = [s.name for s in SETUPS]
    Path(folder).mkdir(parents=True, exist_ok=True)
    unfinished = [r for r in rows if r.get("status") == "unfinished"]
    rows = [r for r in rows if r.get("status") != "unfinished"]
    names = ", ".join(f"{r['setup']} seed {r['seed']}" for r in unfinished)
    text = f"Left out of the ranking, unfinished: {names}.\n" if unfinished else ""
    if rows:
        result = stats.ranking(rows, order)
        text = (text and text + "\n") + stats.markdown(result)
        stats.plot(rows, order, result, Path(folder))
    else:
        text += "No finished run to rank yet.\n"
    _write(Path(folder) / "ranking.md", text)
    return text


def report_rows(
    rows: list[dict[str, Any]], out: Path, log=print, ranking: bool = False
) -> list[dict[str, Any]]:
    """runs.csv, the plots and summary.md of ``rows`` (``collect``'s, or a matrix study's) in ``out``;
    with ``ranking``, also rliable's ranking (ranking.md, iqm.png, performance_profile.png,
    improvement.png)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    if ranking and rows:
        text = rank(rows, out)
        log(text)
    write_csv(rows, out / "runs.csv")
    plot_learning_curves(rows, out / "learning_curves.png")
    plot_episodes_to_solve(rows, out / "episodes_to_solve.png")
    table = markdown_table(rows)
    _write(out / "summary.md", table)
    log(table)
    return rows
