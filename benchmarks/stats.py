"""The ranking of the setups, with rliable (Agarwal et al., "Deep RL at the edge of the statistical
precipice", NeurIPS 2021): the interquartile mean (IQM) of court steps to solve with stratified
bootstrap 95% confidence intervals, performance profiles (the fraction of runs solved within a number
of court steps) and the probability of improvement between setups.

The score of a run is its court steps to solve, lower is better. A run that did not solve within its
caps counts as ``censor`` court steps: one more than the most court steps any run of the comparison
played, so that it ranks behind every solved run, the slowest included. That is a ranking
convention, not a bound: an unsolved run's true court steps to solve are only known to exceed those
it played, and the censor value moves with the slowest run of the comparison, so IQMs compare within
one publication, not across two. One task (Tennis), so the stratified bootstrap resamples runs
within each setup.
"""

from __future__ import annotations

import warnings
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

CONFIDENCE = 0.95
REPS = 2_000  # bootstrap resamples of the aggregates (as rliable's own profiles)
POI_REPS = 1_000  # of the probability of improvement (a Mann-Whitney U test per resample)
PROFILE_POINTS = 60
MIN_RUNS = 3  # runs per setup below which a bootstrap interval says nothing: no verdict


def _rliable():
    from rliable import library, metrics

    return library, metrics


def _interval_estimates(scores: dict[str, Any], func: Any, reps: int, seed: int) -> tuple[dict, dict]:
    """rliable's stratified bootstrap, reproducible by ``seed``."""
    library, _ = _rliable()
    with warnings.catch_warnings():  # arch deprecates the RandomState that rliable hands it
        warnings.simplefilter("ignore", FutureWarning)
        return library.get_interval_estimates(
            scores,
            func,
            reps=reps,
            confidence_interval_size=CONFIDENCE,
            random_state=np.random.RandomState(seed),
        )


def censor(rows: Sequence[dict[str, Any]]) -> float:
    """Where an unsolved run counts: one court step more than the most any run played (a run
    stopped at its solve may be the one that played the most)."""
    return float(max([r["env_steps"] or r["env_steps_to_solve"] or 0 for r in rows] + [0]) + 1)


def steps_to_solve(rows: Sequence[dict[str, Any]], order: Sequence[str]) -> dict[str, np.ndarray]:
    """Per setup (in ``order``, those with runs), its runs' court steps to solve as rliable's
    (runs, tasks) matrix, unsolved runs at ``censor``."""
    cap = censor(rows)
    out = {}
    for name in order:
        runs = [r for r in rows if r["setup"] == name]
        if runs:
            values = [float(r["env_steps_to_solve"]) if r["solved"] else cap for r in runs]
            out[name] = np.array(values).reshape(-1, 1)
    return out


def aggregates(
    scores: dict[str, np.ndarray], reps: int | None = None, seed: int = 0
) -> dict[str, dict[str, Any]]:
    """Per setup: runs, IQM and median of court steps to solve, each with its 95% interval
    (``reps`` bootstrap resamples, default ``REPS``)."""
    _, metrics = _rliable()
    reps = reps or REPS

    def func(x: np.ndarray) -> np.ndarray:
        return np.array([metrics.aggregate_iqm(x), np.median(x)])  # rliable's median is of task means

    points, intervals = _interval_estimates(scores, func, reps, seed)
    return {
        name: {
            "runs": int(scores[name].shape[0]),
            "iqm": float(points[name][0]),
            "iqm_ci": (float(intervals[name][0, 0]), float(intervals[name][1, 0])),
            "median": float(points[name][1]),
            "median_ci": (float(intervals[name][0, 1]), float(intervals[name][1, 1])),
        }
        for name in scores
    }


def improvement(
    scores: dict[str, np.ndarray], pairs: Sequence[tuple[str, str]], reps: int | None = None, seed: int = 0
) -> dict[tuple[str, str], dict[str, Any]]:
    """P(X < Y): the probability that a run of setup X solves in fewer court steps than a run of Y
    (rliable's probability of improvement on negated steps), with its 95% interval; ``significant``
    when the interval excludes 0.5, None (no verdict) when a setup has fewer than ``MIN_RUNS`` runs
    (``reps`` resamples, default ``POI_REPS``)."""
    _, metrics = _rliable()
    reps = reps or POI_REPS
    data = {f"{x},{y}": (-scores[x], -scores[y]) for x, y in pairs}
    points, intervals = _interval_estimates(data, metrics.probability_of_improvement, reps, seed)
    out = {}
    for x, y in pairs:
        low, high = (float(v) for v in intervals[f"{x},{y}"].ravel())
        out[x, y] = {
            "p": float(points[f"{x},{y}"]),
            "ci": (low, high),
            "significant": (low > 0.5 or high < 0.5)
            if min(len(scores[x]), len(scores[y])) >= MIN_RUNS
            else None,
        }
    return out


def profiles(
    scores: dict[str, np.ndarray], taus: np.ndarray, reps: int | None = None, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The fraction of each setup's runs solved within tau court steps (at most tau), for each tau,
    with 95% intervals (rliable's performance profile of the negated steps)."""
    library, _ = _rliable()
    reps = reps or REPS
    np.random.seed(seed)  # noqa: NPY002  (create_performance_profile bootstraps with numpy's global one)
    negated = {name: -s for name, s in scores.items()}
    # rliable counts -steps > -(tau + 0.5), which for whole court steps is steps <= tau
    profile, cis = library.create_performance_profile(negated, -(taus + 0.5), reps=reps)
    return profile, cis


def ranking(rows: Sequence[dict[str, Any]], order: Sequence[str], reps: int | None = None) -> dict[str, Any]:
    """The setups by IQM (best first), their aggregates, and the probability of improvement of each
    over the next one and of the best over every other."""
    scores = steps_to_solve(rows, order)
    agg = aggregates(scores, reps)
    ranked = sorted(agg, key=lambda n: (agg[n]["iqm"], order.index(n)))
    pairs = list(zip(ranked, ranked[1:]))
    pairs += [(ranked[0], other) for other in ranked[2:]]
    return {
        "censor": censor(rows),
        "ranked": ranked,
        "aggregates": agg,
        "improvement": improvement(scores, pairs, reps and min(reps, POI_REPS)) if pairs else {},
    }


def _steps(value: float) -> str:
    return f"{value / 1000:,.1f}k"


def markdown(result: dict[str, Any]) -> str:
    """The ranking as Markdown: a table of IQMs and medians with intervals, then a sentence per
    neighbouring pair saying whether the difference is significant."""
    agg, cap = result["aggregates"], result["censor"]
    lines = [
        f"Court steps to solve (unsolved runs count as {_steps(cap)}, one more than any run played: "
        "they rank behind every solved run, a convention that compares within this table only); "
        f"IQM and median with stratified-bootstrap {CONFIDENCE:.0%} intervals (rliable).",
        "",
        "| rank | setup | runs | IQM court steps (95% CI) | median court steps (95% CI) |",
        "|---:|---|---:|---:|---:|",
    ]
    for name in result["ranked"]:
        a = agg[name]
        i = 1 + sum(agg[other]["iqm"] < a["iqm"] for other in agg)  # setups of one IQM share a rank
        iqm = f"{_steps(a['iqm'])} ({_steps(a['iqm_ci'][0])}-{_steps(a['iqm_ci'][1])})"
        med = f"{_steps(a['median'])} ({_steps(a['median_ci'][0])}-{_steps(a['median_ci'][1])})"
        lines.append(f"| {i} | {name} | {a['runs']} | {iqm} | {med} |")
    lines += ["", "Probability that a run of X solves in fewer court steps than a run of Y:", ""]
    lines += ["| X | Y | P(X faster) (95% CI) | significant |", "|---|---|---:|---|"]
    for (x, y), p in result["improvement"].items():
        verdict = {True: "yes", False: "no: indistinguishable", None: f"too few runs (under {MIN_RUNS})"}[
            p["significant"]
        ]
        lines.append(f"| {x} | {y} | {p['p']:.2f} ({p['ci'][0]:.2f}-{p['ci'][1]:.2f}) | {verdict} |")
    return "\n".join(lines) + "\n"


def plot(
    rows: Sequence[dict[str, Any]],
    order: Sequence[str],
    result: dict[str, Any],
    folder: Path,
    reps: int | None = None,
) -> list[Path]:
    """rliable's plots in ``folder``: ``iqm.png`` (IQM and median with intervals),
    ``performance_profile.png`` and ``improvement.png``; returns their paths."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from rliable import plot_utils

    folder = Path(folder)
    scores = steps_to_solve(rows, order)
    ranked, agg = result["ranked"], result["aggregates"]
    points = {n: np.array([agg[n]["iqm"], agg[n]["median"]]) / 1000 for n in ranked}
    intervals = {n: np.array([agg[n]["iqm_ci"], agg[n]["median_ci"]]).T / 1000 for n in ranked}
    fig, _ = plot_utils.plot_interval_estimates(
        points, intervals, ["IQM", "Median"], algorithms=ranked[::-1], xlabel="",
        subfigure_width=4.5, row_height=0.5,
    )  # fmt: skip
    fig.supxlabel("court steps to solve (1,000s)", y=-0.25, fontsize="large")
    paths = [folder / "iqm.png"]
    fig.savefig(paths[-1], dpi=90, bbox_inches="tight")
    plt.close(fig)

    taus = np.linspace(0, result["censor"] - 1, PROFILE_POINTS)  # up to the most any run played
    profile, cis = profiles(scores, taus, reps)
    fig, ax = plt.subplots(figsize=(7, 4))
    plot_utils.plot_performance_profiles(
        profile, taus / 1000, performance_profile_cis=cis, ax=ax,
        xlabel="court steps (thousands)", ylabel="fraction of runs solved", labelsize="medium",
    )  # fmt: skip
    ax.legend(fontsize=7, loc="upper left")
    paths.append(folder / "performance_profile.png")
    fig.savefig(paths[-1], dpi=90, bbox_inches="tight")
    plt.close(fig)

    if result["improvement"]:
        estimates = {f"{x},{y}": p["p"] for (x, y), p in result["improvement"].items()}
        cis = {f"{x},{y}": np.array(p["ci"]) for (x, y), p in result["improvement"].items()}
        height = max(2.5, 0.45 * len(estimates) + 1)
        ax = plot_utils.plot_probability_of_improvement(
            estimates, cis, figsize=(5, height), xlabel="P(X solves in fewer court steps than Y)",
            xticks=[0.0, 0.25, 0.5, 0.75, 1.0],
        )  # fmt: skip
        ax.set_xlim(0, 1)
        paths.append(folder / "improvement.png")
        ax.figure.savefig(paths[-1], dpi=90, bbox_inches="tight")
        plt.close(ax.figure)
    return paths
