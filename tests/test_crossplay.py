"""Cross-play: the matrix, which policy plays which racket, the command and its refusals."""

import csv

import numpy as np
import pytest
from PIL import Image

from sb3_tennis.core import AGENT_A, AGENT_B, BALL_X, TennisCourts
from sb3_tennis.crossplay import crossplay, main, paired, short_names
from sb3_tennis.evaluate import evaluate, load_court_policy
from sb3_tennis.tennis import AGENTS
from sb3_tennis.wrappers import FrozenPolicy


def tracker(offset: float, reach: float):
    """A scripted court policy: each racket runs under the ball (``offset`` towards the net) and
    jumps when the ball is within ``reach`` and less than 3 above it. (-0.5, 1.0) rallies."""

    def act(obs):
        newest = obs[..., 16:]
        rx, ry, bx, by = newest[..., 0], newest[..., 1], newest[..., 4], newest[..., 5]
        move = np.clip(3 * (bx - rx + offset), -1, 1)
        jump = ((np.abs(bx - rx) < reach) & (by - ry < 3)).astype(np.float32)
        return np.stack([move, jump], axis=-1).astype(np.float32)

    return act


def still(obs):
    return np.zeros((obs.shape[0], 2, 2), np.float32)


def test_matrix_has_a_row_and_column_per_policy_and_self_play_on_its_diagonal(tiny_runs):
    players = {
        "good": tracker(-0.5, 1.0),
        "fair": tracker(0.0, 1.0),
        "selfplay": tiny_runs["selfplay"],
        "maddpg": tiny_runs["maddpg"],
    }
    result = crossplay(players, episodes=20, seed=3)
    assert result.names == tuple(players)
    assert result.scores.shape == (4, 4, 20) and result.mean.shape == (4, 4)
    for i, player in enumerate(players.values()):
        policy = player if callable(player) else load_court_policy(player)
        assert result.scores[i, i].tolist() == evaluate(policy, episodes=20, seed=3)
    assert result.mean[0, 0] > 0.3  # the scripted tracker rallies with itself
    assert result.mean[0, 1] != result.mean[0, 0]  # with another partner it plays other episodes


def test_rows_are_racket_a_and_columns_racket_b():
    # A strong racket next to one that never moves scores only on the serves to its own side.
    result = crossplay({"good": tracker(-0.5, 1.0), "still": still}, episodes=100, seed=7)
    courts = TennisCourts(100)
    courts.reset(seed=7)
    to_a = courts.bodies[:, BALL_X] < 0  # racket A plays the left side
    assert 0.2 < to_a.mean() < 0.8
    good_as_a, good_as_b = result.scores[0, 1], result.scores[1, 0]
    assert good_as_a[to_a].mean() > 0.05 and good_as_a[~to_a].max() == 0.0
    assert good_as_b[~to_a].mean() > 0.05 and good_as_b[to_a].max() == 0.0


def test_each_racket_is_played_by_its_own_policy(tiny_runs):
    assert AGENTS[AGENT_A] == "player_1" and AGENTS[AGENT_B] == "player_0"
    obs = np.random.default_rng(0).normal(size=(5, 2, 24)).astype(np.float32)
    # independent run: racket A's model is model_player_1, racket B's model_player_0
    independent = load_court_policy(tiny_runs["independent"])
    racket_a = FrozenPolicy.load(tiny_runs["independent"] / "model_player_1.zip")
    racket_b = FrozenPolicy.load(tiny_runs["independent"] / "model_player_0.zip")
    as_a, as_b = paired(independent, still)(obs), paired(still, independent)(obs)
    assert np.array_equal(as_a[:, AGENT_A], racket_a(obs[:, AGENT_A])) and not as_a[:, AGENT_B].any()
    assert np.array_equal(as_b[:, AGENT_B], racket_b(obs[:, AGENT_B])) and not as_b[:, AGENT_A].any()
    # MADDPG: racket A's action is actor A's, which never sees racket B's observation
    maddpg = paired(load_court_policy(tiny_runs["maddpg"]), still)
    moved_b = obs.copy()
    moved_b[:, AGENT_B] += 1.0
    assert np.array_equal(maddpg(obs)[:, AGENT_A], maddpg(moved_b)[:, AGENT_A])
    # one joint-view network: its racket-A half, fed with both rackets' observations
    joint = FrozenPolicy.load(tiny_runs["joint"] / "model.zip")
    expected = joint(obs.reshape(5, 48)).reshape(5, 2, 2)[:, AGENT_A]
    assert np.array_equal(paired(load_court_policy(tiny_runs["joint"]), still)(obs)[:, AGENT_A], expected)


def test_command_writes_the_csv_and_the_heatmap(tiny_runs, tmp_path, capsys):
    runs = [str(tiny_runs[name]) for name in ("selfplay", "maddpg", "independent")]
    main([*runs, "--out", str(tmp_path / "xplay"), "--episodes", "3", "--seed", "5"])
    with open(tmp_path / "xplay" / "crossplay.csv", newline="") as f:
        rows = list(csv.DictReader(f))
    names = ["selfplay", "maddpg", "independent"]  # the runs' shared folders left out
    assert [(r["racket_a"], r["racket_b"]) for r in rows] == [(a, b) for a in names for b in names]
    expected = crossplay(runs, episodes=3, seed=5).mean.ravel()
    assert [float(r["mean_score"]) for r in rows] == pytest.approx(expected, abs=1e-4)
    assert {(r["episodes"], r["seed"]) for r in rows} == {("3", "5")}
    with Image.open(tmp_path / "xplay" / "crossplay.png") as png:
        assert png.format == "PNG" and png.width > 300 and png.height > 300
    header = "| racket A (player_1, left) \\ racket B (player_0, right) | selfplay | maddpg | independent |"
    assert header in capsys.readouterr().out


def test_bad_input_is_refused_before_any_play(tiny_runs, tmp_path):
    run = str(tiny_runs["selfplay"])
    (tmp_path / "empty").mkdir()
    (tmp_path / "file").write_text("")
    for args, match in [
        ([run, "--episodes", "0"], "--episodes 0: expected an integer >= 1"),
        ([run, "--seed", "-1"], r"--seed -1: expected an integer from 0 to 4294967196"),
        ([run, run], r"more than once: \['selfplay'\]"),
        (
            [run, f"{run}/model.zip"],
            r"more than once: \['selfplay', 'selfplay/model.zip'\]",
        ),  # one run, spelled twice
        ([run, f"{run}/../selfplay"], r"more than once: "),
        ([run, str(tmp_path / "empty")], "holds no run"),
        ([run, "pretrained:nope"], r"unknown pretrained policy 'nope'; known: \["),
    ]:
        with pytest.raises(SystemExit, match=match):
            main([*args, "--out", str(tmp_path / "out")])
        assert not (tmp_path / "out").exists()
    with pytest.raises(SystemExit, match=r"--out '.*file': expected a folder"):
        main([run, "--out", str(tmp_path / "file")])
    (tmp_path / "old").mkdir()
    (tmp_path / "old" / "crossplay.csv").write_text("a table of the user's\n")
    with pytest.raises(
        SystemExit, match=r"--out: '.*crossplay.csv' exists; give another --out, or --overwrite"
    ):
        main([run, "--episodes", "0", "--out", str(tmp_path / "old")])  # before the other flags: no play
    assert (tmp_path / "old" / "crossplay.csv").read_text() == "a table of the user's\n"
    with pytest.raises(ValueError, match="neither a court policy nor a run"):
        crossplay([42])


def test_names_leave_out_the_folders_all_runs_share():
    players = ["out/results/maddpg/seed0", "out/results/joint-ddpg/seed0", "pretrained:x", still]
    assert short_names(players) == ["maddpg/seed0", "joint-ddpg/seed0", "pretrained:x", "policy 4"]
    assert short_names(["runs/a"]) == ["runs/a"]
    assert short_names(["runs/a", "runs/a/model.zip"]) == ["a", "a/model.zip"]
