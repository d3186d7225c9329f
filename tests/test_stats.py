"""The comparison's ranking with rliable (benchmarks/stats.py), on runs whose answer is known."""

import numpy as np
import pytest
from scipy import stats as scipy_stats

from benchmarks import stats


def runs(name, steps, unsolved=0, played=None):
    rows = [
        dict(setup=name, solved=True, env_steps_to_solve=float(s), env_steps=float(s) + 500) for s in steps
    ]
    if unsolved:
        rows += [dict(setup=name, solved=False, env_steps_to_solve=None, env_steps=float(played))] * unsolved
    return rows


def test_unsolved_runs_count_as_one_more_than_the_most_court_steps_any_run_played():
    rows = runs("a", [10_000, 20_000]) + runs("b", [], unsolved=2, played=15_000)
    scores = stats.steps_to_solve(rows, ["b", "a", "c"])
    assert list(scores) == ["b", "a"]  # in the given order, setups without runs left out
    assert scores["a"].shape == (2, 1) and scores["a"].ravel().tolist() == [10_000, 20_000]
    assert scores["b"].ravel().tolist() == [20_501, 20_501]  # behind every solved run, not at its own 15k


def test_an_unsolved_run_ranks_behind_the_slowest_solve_and_the_median_is_the_runs_median():
    stopped = [10_000.0, 20_000.0, 30_000.0, 50_000.0]  # runs that stop at their solve: the last played most
    rows = [dict(setup="a", solved=True, env_steps_to_solve=s, env_steps=s) for s in stopped]
    rows += [dict(setup="b", solved=True, env_steps_to_solve=s, env_steps=s) for s in stopped[:3]]
    rows += runs("b", [], unsolved=1, played=15_000)
    result = stats.ranking(rows, ["a", "b"], reps=100)
    assert result["censor"] == 50_001
    assert result["improvement"]["a", "b"]["p"] == pytest.approx(8.5 / 16)  # 50k beats the unsolved run
    assert result["aggregates"]["a"]["median"] == 25_000  # not the mean, 27,500
    scores = stats.steps_to_solve(rows, ["a", "b"])
    profile, _ = stats.profiles(scores, np.array([30_000.0, 50_000.0]), reps=50)
    assert profile["a"].tolist() == [0.75, 1.0] and profile["b"].tolist() == [0.75, 0.75]  # solved at tau: in
    rows += [dict(setup="c", solved=False, env_steps_to_solve=None, env_steps=9.0)] * 4
    rows += [dict(setup="d", solved=False, env_steps_to_solve=None, env_steps=9.0)] * 4
    text = stats.markdown(stats.ranking(rows, ["a", "b", "c", "d"], reps=50))
    assert "| 3 | c |" in text and "| 3 | d |" in text  # one IQM, one rank


def test_the_iqm_is_the_interquartile_mean_and_its_interval_holds_it():
    steps = np.arange(1, 21) * 1000.0
    (agg,) = stats.aggregates({"a": steps.reshape(-1, 1)}, reps=300).values()
    assert agg["iqm"] == pytest.approx(scipy_stats.trim_mean(steps, 0.25))
    assert agg["median"] == pytest.approx(np.median(steps))
    assert agg["iqm_ci"][0] < agg["iqm"] < agg["iqm_ci"][1] and agg["runs"] == 20


def test_a_clear_difference_is_significant_and_two_draws_of_one_setup_are_not():
    rng = np.random.default_rng(0)
    fast, slow = rng.normal(25_000, 2_000, 10), rng.normal(45_000, 2_000, 10)
    same_a = rng.normal(30_000, 5_000, 5)
    same_b = same_a[::-1] + rng.normal(0, 2_000, 5)  # one setup again: its runs, jittered
    rows = runs("fast", fast) + runs("slow", slow) + runs("same-a", same_a) + runs("same-b", same_b)
    result = stats.ranking(rows, ["slow", "same-a", "same-b", "fast"], reps=300)
    assert result["ranked"][0] == "fast" and result["ranked"][-1] == "slow"
    poi = result["improvement"]
    assert poi["fast", "slow"]["p"] == 1.0 and poi["fast", "slow"]["significant"]
    middle = tuple(result["ranked"][1:3])
    assert set(middle) == {"same-a", "same-b"}
    assert not poi[middle]["significant"] and poi[middle]["ci"][0] < 0.5 < poi[middle]["ci"][1]
    text = stats.markdown(result)
    assert f"| {middle[0]} | {middle[1]} |" in text and "no: indistinguishable" in text
    assert "| 1 | fast | 10 |" in text


def test_a_setup_of_too_few_runs_is_listed_not_ranked_or_compared():
    rows = runs("a", [1_000, 1_100, 1_200]) + runs("b", [9_000, 9_500, 9_900, 9_950])
    rows += runs("c", [20_000, 21_000, 22_000, 23_000])
    result = stats.ranking(rows, ["a", "b", "c"], reps=100)
    assert result["ranked"] == ["b", "c"] and result["unranked"] == ["a"]  # a's IQM of 3 runs is their mean
    assert list(result["improvement"]) == [("b", "c")]
    text = stats.markdown(result)
    assert "| - | a | 3 |" in text and "| 1 | b | 4 |" in text and "fewer than 4 runs (-)" in text


def test_the_verdict_is_the_exact_test_adjusted_over_the_pairs_not_the_bootstrap_interval():
    # 4 runs against 4, completely separated: every bootstrap resample separates them (interval [1, 1]),
    # while the exact two-sided Mann-Whitney p is 2/70; with more pairs in the table the adjusted p grows
    rows = runs("a", [1_000, 1_100, 1_200, 1_300]) + runs("b", [9_000, 9_500, 9_900, 9_950])
    rows += runs("c", [9_100, 9_600, 9_800, 9_990]) + runs("d", [9_050, 9_700, 9_850, 9_960])
    result = stats.ranking(rows, ["a", "b", "c", "d"], reps=100)
    poi = result["improvement"]
    best = poi["a", result["ranked"][1]]
    assert best["ci"] == (1.0, 1.0) and best["p_value"] == pytest.approx(2 / 70)
    assert set(result["ranked"][1:]) == {"b", "c", "d"}
    adjusted = scipy_stats.false_discovery_control([p["p_value"] for p in poi.values()])
    assert [p["adjusted"] for p in poi.values()] == pytest.approx(adjusted.tolist())
    assert best["significant"] == (best["adjusted"] < stats.ALPHA)
    alone = stats.ranking(runs("a", [1_000, 1_100, 1_200, 1_300]) + runs("b", [9_000, 9_500, 9_900, 9_950]),
                          ["a", "b"], reps=100)["improvement"]["a", "b"]  # fmt: skip
    assert alone["adjusted"] == pytest.approx(2 / 70) and alone["significant"]


def test_the_bootstrap_is_reproducible_by_its_seed_and_leaves_numpys_generator_alone():
    rng = np.random.default_rng(1)
    scores = {"a": rng.normal(30_000, 8_000, (6, 1)), "b": rng.normal(35_000, 8_000, (6, 1))}
    np.random.seed(7)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    first = stats.aggregates(scores, reps=200, seed=3)
    assert (np.random.get_state()[1] == before).all()  # noqa: NPY002
    np.random.seed(99)  # noqa: NPY002  (rliable draws from numpy's global generator)
    assert stats.aggregates(scores, reps=200, seed=3) == first
    assert stats.aggregates(scores, reps=200, seed=4) != first


def test_the_profile_counts_the_runs_solved_within_each_budget():
    rows = runs("a", [1_000, 2_000, 3_000, 4_000]) + runs("b", [], unsolved=4, played=5_000)
    scores = stats.steps_to_solve(rows, ["a", "b"])
    profile, cis = stats.profiles(scores, np.array([500.0, 2_500.0, 5_000.0]), reps=100)  # up to the censor
    assert profile["a"].tolist() == [0.0, 0.5, 1.0] and profile["b"].tolist() == [0.0, 0.0, 0.0]
    assert cis["a"].shape == (2, 3)


def test_the_plots_are_written(tmp_path):
    rows = runs("a", [1_000, 2_000, 3_000, 3_500]) + runs("b", [2_500, 4_000, 4_100], unsolved=1, played=9)
    rows += runs("c", [], unsolved=1, played=9)  # listed, not ranked
    result = stats.ranking(rows, ["a", "b", "c"], reps=100)
    paths = stats.plot(rows, ["a", "b", "c"], result, tmp_path, reps=100)
    assert [p.name for p in paths] == ["iqm.png", "performance_profile.png", "improvement.png"]
    assert all(p.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" for p in paths)


def test_power_of_a_speedup_that_no_spread_hides_is_the_exact_tests_reach():
    same = [30_000.0, 30_000.0, 30_000.0]  # every seed alike: a faster entry is faster on every seed
    two, four = stats.power(same, 1.5, runs=2, sims=200), stats.power(same, 1.5, runs=4, sims=200)
    assert two["power"] == 0.0  # 2 against 2: the smallest two-sided p is 2/6, never under 0.05
    assert four["power"] == 1.0  # 4 against 4: 2/70 = 0.029
    assert two["false_speedup"] == four["false_speedup"] == 0.0  # an equal entry never shows 1.5x


def test_power_grows_with_seeds_and_an_entry_no_faster_shows_a_speedup_less_often():
    steps = [
        20_000.0,
        21_000.0,
        23_000.0,
        30_000.0,
        37_000.0,
        46_000.0,
        59_000.0,
    ]  # a spread like the default's
    results = [stats.power(steps, 1.5, n, sims=1_000) for n in (2, 5, 10, 20)]
    assert [r["power"] for r in results] == sorted(r["power"] for r in results)
    assert results[0]["power"] == 0.0 and results[-1]["power"] > 0.6
    assert [r["false_speedup"] for r in results] == sorted(
        (r["false_speedup"] for r in results), reverse=True
    )
    assert results[0]["false_speedup"] > 0.05
    barely = stats.power(steps, 1.0001, 10, sims=2_000)  # next to no speed-up: a coin toss
    assert 0.4 < barely["false_speedup"] < 0.6
    assert stats.power(steps, 1.5, 5, sims=300, seed=3) == stats.power(steps, 1.5, 5, sims=300, seed=3)


@pytest.mark.parametrize(
    ("steps", "ratio", "runs", "match"),
    [
        ([30_000.0], 1.5, 4, "2 or more positive court steps"),
        ([30_000.0, -1.0], 1.5, 4, "2 or more positive court steps"),
        ([30_000.0, 20_000.0], 1.0, 4, "ratio 1.0: expected a speed-up above 1"),
        ([30_000.0, 20_000.0], 1.5, 1, "runs 1: expected 2 or more seeds a side"),
    ],
)
def test_power_refuses_what_it_cannot_measure(steps, ratio, runs, match):
    with pytest.raises(ValueError, match=match):
        stats.power(steps, ratio, runs)
