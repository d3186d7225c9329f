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

The verdict between two setups is the exact permutation Mann-Whitney test of their runs (scipy; all
orderings up to ``PERMUTATIONS``, else that many draws), two-sided, its p-values adjusted for the
number of pairs in the table (Benjamini-Hochberg, ``scipy.stats.false_discovery_control``):
significant when the adjusted p is under ``ALPHA``. The bootstrap interval of the probability of
improvement says how large the difference is; with a handful of runs a resample of two separated
setups always separates them, so that interval alone would call 4 runs against 3 significant where
no test of 7 runs can (the smallest two-sided p there is 2/35). A setup with fewer than
``MIN_RUNS`` runs is listed, not ranked: rliable's IQM of 3 runs trims nothing (it is their mean),
so its place would depend on the censor value.
"""

from __future__ import annotations

import contextlib
import warnings
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

CONFIDENCE = 0.95
REPS = 2_000  # bootstrap resamples of the aggregates (as rliable's own profiles)
POI_REPS = 1_000  # of the probability of improvement (a Mann-Whitney U test per resample)
PROFILE_POINTS = 60
MIN_RUNS = 4  # runs per setup below which a setup is listed, not ranked, and no pair gets a verdict
ALPHA = 0.05  # of the adjusted p-value
PERMUTATIONS = 20_000  # exact test up to this many orderings of two setups' runs (10 against 7: 19,448)


def _rliable():
    from rliable import library, metrics

    return library, metrics


@contextlib.contextmanager
def _seeded(seed: int) -> Iterator[None]:
    """numpy's global generator seeded for the block, then restored: rliable's bootstrap draws from
    it (``np.random.choice``), whatever generator it is given."""
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _interval_estimates(scores: dict[str, Any], func: Any, reps: int, seed: int) -> tuple[dict, dict]:
    """rliable's stratified bootstrap, reproducible by ``seed``."""
    library, _ = _rliable()
    with _seeded(seed), warnings.catch_warnings():  # arch deprecates the RandomState rliable hands it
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
    (rliable's probability of improvement on negated steps) with its 95% interval (``reps``
    resamples, default ``POI_REPS``); ``p_value``, the exact Mann-Whitney test's two-sided p, and
    ``adjusted``, that p adjusted over ``pairs`` (Benjamini-Hochberg); ``significant`` when the
    adjusted p is under ``ALPHA``. A pair with a setup of fewer than ``MIN_RUNS`` runs gets no
    p-value and no verdict (None)."""
    from scipy import stats as scipy_stats

    _, metrics = _rliable()
    reps = reps or POI_REPS
    data = {f"{x},{y}": (-scores[x], -scores[y]) for x, y in pairs}
    points, intervals = _interval_estimates(data, metrics.probability_of_improvement, reps, seed)
    tested = [(x, y) for x, y in pairs if min(len(scores[x]), len(scores[y])) >= MIN_RUNS]
    method = scipy_stats.PermutationMethod(n_resamples=PERMUTATIONS, rng=np.random.default_rng(seed))
    p_values = [
        scipy_stats.mannwhitneyu(scores[x], scores[y], method=method).pvalue.item() for x, y in tested
    ]
    verdicts = dict.fromkeys(pairs, {"p_value": None, "adjusted": None, "significant": None})
    if tested:
        for pair, p, q in zip(tested, p_values, scipy_stats.false_discovery_control(p_values)):
            verdicts[pair] = {"p_value": p, "adjusted": float(q), "significant": bool(q < ALPHA)}
    return {
        (x, y): {"p": float(points[f"{x},{y}"]), "ci": tuple(float(v) for v in intervals[f"{x},{y}"].ravel()),
                 **verdicts[x, y]}
        for x, y in pairs
    }  # fmt: skip


def profiles(
    scores: dict[str, np.ndarray], taus: np.ndarray, reps: int | None = None, seed: int = 0
) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The fraction of each setup's runs solved within tau court steps (at most tau), for each tau,
    with 95% intervals (rliable's performance profile of the negated steps)."""
    library, _ = _rliable()
    reps = reps or REPS
    negated = {name: -s for name, s in scores.items()}
    with _seeded(seed):  # rliable counts -steps > -(tau + 0.5): for whole court steps, steps <= tau
        return library.create_performance_profile(negated, -(taus + 0.5), reps=reps)


def ranking(rows: Sequence[dict[str, Any]], order: Sequence[str], reps: int | None = None) -> dict[str, Any]:
    """The setups of ``MIN_RUNS`` runs or more by IQM (best first), then the others (``unranked``),
    the aggregates of all, and the probability of improvement of each ranked setup over the next
    one and of the best over every other."""
    scores = steps_to_solve(rows, order)
    agg = aggregates(scores, reps)
    by_iqm = sorted(agg, key=lambda n: (agg[n]["iqm"], order.index(n)))
    ranked = [n for n in by_iqm if agg[n]["runs"] >= MIN_RUNS]
    pairs = list(zip(ranked, ranked[1:]))
    pairs += [(ranked[0], other) for other in ranked[2:]]
    return {
        "censor": censor(rows),
        "ranked": ranked,
        "unranked": [n for n in by_iqm if n not in ranked],
        "aggregates": agg,
        "improvement": improvement(scores, pairs, reps and min(reps, POI_REPS)) if pairs else {},
    }


POWER_RUNS = (2, 4, 5, 10, 20)  # seeds a side in ``power``'s table
POWER_SIMS = 4_000


def power(
    steps: Sequence[float], ratio: float, runs: int, sims: int = POWER_SIMS, seed: int = 0
) -> dict[str, float]:
    """How well ``runs`` seeds a side tell an entry ``ratio`` times faster from one whose court steps
    to solve are ``steps`` (solved runs), by resampling them: ``power``, the fraction of simulated
    comparisons in which the exact Mann-Whitney test (two-sided, under ``ALPHA``) finds the faster
    entry faster, and ``false_speedup``, the fraction in which an entry no faster (a second sample
    of ``steps``) shows a mean ``ratio`` times below the first's, as a study's value (the mean over
    its seeds) would."""
    from scipy import stats as scipy_stats

    steps = np.asarray(steps, dtype=float)
    if steps.ndim != 1 or len(steps) < 2 or not np.all(steps > 0):
        raise ValueError(f"power needs 2 or more positive court steps to solve, got {steps.tolist()}")
    if not ratio > 1:
        raise ValueError(f"ratio {ratio}: expected a speed-up above 1")
    if runs < 2:
        raise ValueError(f"runs {runs}: expected 2 or more seeds a side")
    rng = np.random.default_rng(seed)
    base, other, faster = (rng.choice(steps, size=(sims, runs)) for _ in range(3))
    faster /= ratio  # ties within a side (a run drawn twice) leave U as it is
    test = scipy_stats.mannwhitneyu(faster, base, axis=1, method="exact")
    found = (test.pvalue < ALPHA) & (test.statistic < runs * runs / 2)  # U: pairs where faster is slower
    return {
        "power": float(found.mean()),
        "false_speedup": float((other.mean(axis=1) * ratio <= base.mean(axis=1)).mean()),
    }


def power_markdown(steps: Sequence[float], ratio: float, runs: Sequence[int] = POWER_RUNS) -> str:
    """``power``'s table for several numbers of seeds a side."""
    lines = [
        f"| seeds a side | P(the test finds a {ratio:g}x faster entry faster) "
        f"| P(an entry no faster shows a {ratio:g}x lower mean) |",
        "|---:|---:|---:|",
    ]
    for n in runs:
        p = power(steps, ratio, n)
        lines.append(f"| {n} | {p['power']:.2f} | {p['false_speedup']:.2f} |")
    return "\n".join(lines) + "\n"


def _steps(value: float) -> str:
    return f"{value / 1000:,.1f}k"


def markdown(result: dict[str, Any]) -> str:
    """The ranking as Markdown: a table of IQMs and medians with intervals (setups of too few runs
    last, unranked), then a table of the pairs compared, with their test and verdict."""
    agg, cap, ranked = result["aggregates"], result["censor"], result["ranked"]
    lines = [
        f"Court steps to solve (unsolved runs count as {_steps(cap)}, one more than any run played: "
        "they rank behind every solved run, a convention that compares within this table only); "
        f"IQM and median with stratified-bootstrap {CONFIDENCE:.0%} intervals (rliable).",
        "",
        "| rank | setup | runs | IQM court steps (95% CI) | median court steps (95% CI) |",
        "|---:|---|---:|---:|---:|",
    ]
    for name in ranked + result.get("unranked", []):
        a = agg[name]
        # setups of one IQM share a rank
        i = 1 + sum(agg[other]["iqm"] < a["iqm"] for other in ranked) if name in ranked else "-"
        iqm = f"{_steps(a['iqm'])} ({_steps(a['iqm_ci'][0])}-{_steps(a['iqm_ci'][1])})"
        med = f"{_steps(a['median'])} ({_steps(a['median_ci'][0])}-{_steps(a['median_ci'][1])})"
        lines.append(f"| {i} | {name} | {a['runs']} | {iqm} | {med} |")
    if result.get("unranked"):
        lines += ["", f"Setups of fewer than {MIN_RUNS} runs (-) are listed, not ranked or compared."]
    lines += [
        "",
        "Probability that a run of X solves in fewer court steps than a run of Y (bootstrap interval), "
        "and the exact Mann-Whitney test's two-sided p, adjusted over the table's pairs "
        f"(Benjamini-Hochberg; significant under {ALPHA}):",
        "",
        "| X | Y | P(X faster) (95% CI) | p | adjusted p | significant |",
        "|---|---|---:|---:|---:|---|",
    ]
    for (x, y), p in result["improvement"].items():
        verdict = {True: "yes", False: "no: indistinguishable", None: f"too few runs (under {MIN_RUNS})"}[
            p["significant"]
        ]
        tests = " | ".join(f"{p[k]:.3f}" if p[k] is not None else "-" for k in ("p_value", "adjusted"))
        poi = f"{p['p']:.2f} ({p['ci'][0]:.2f}-{p['ci'][1]:.2f})"
        lines.append(f"| {x} | {y} | {poi} | {tests} | {verdict} |")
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
    import seaborn as sns  # rliable's own plotting library
    from rliable import plot_utils

    folder = Path(folder)
    scores = steps_to_solve(rows, order)
    shown, agg = result["ranked"] + result.get("unranked", []), result["aggregates"]
    palette = sns.color_palette("colorblind" if len(shown) <= 10 else "tab20", len(shown))  # one colour each
    colors = dict(zip(shown, palette))
    points = {n: np.array([agg[n]["iqm"], agg[n]["median"]]) / 1000 for n in shown}
    intervals = {n: np.array([agg[n]["iqm_ci"], agg[n]["median_ci"]]).T / 1000 for n in shown}
    fig, _ = plot_utils.plot_interval_estimates(
        points, intervals, ["IQM", "Median"], algorithms=shown[::-1], colors=colors, xlabel="",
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
        profile, taus / 1000, performance_profile_cis=cis, ax=ax, colors=colors,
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
