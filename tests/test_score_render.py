"""Score tracking, rendering and match recording."""

import json
import re

import numpy as np
import pytest
from PIL import Image

from sb3_tennis import ScoreTracker, episode_score
from sb3_tennis.render import HEIGHT, WIDTH, to_pixels
from sb3_tennis.score import reaches
from sb3_tennis.tennis import TennisParallelEnv
from sb3_tennis.video import load_policy, record_match


def test_episode_score_is_max_over_agents():
    assert episode_score([0.09, -0.01]) == 0.09
    assert episode_score([-0.01, 0.0]) == 0.0


def test_tracker_solves_on_the_episode_the_trailing_mean_reaches_target():
    t = ScoreTracker()
    for _ in range(150):
        assert not t.add(0.4)
    assert not t.solved and t.mean == pytest.approx(0.4)
    # 0.4 -> 0.6: the trailing mean reaches 0.5 after 50 episodes of 0.6 (episode 200).
    hits = [t.add(0.6) for _ in range(60)]
    assert hits.index(True) == 49
    assert t.solved_at == 200 and t.episodes == 210
    assert t.best_mean == pytest.approx(0.52)
    for _ in range(100):
        t.add(0.0)
    assert t.solved_at == 200  # the first time is kept after a collapse
    assert t.mean == 0.0


def test_evaluate_calls_a_mean_solved_as_the_tracker_does(monkeypatch, capsys):
    from sb3_tennis import evaluate

    scores = [0.4, 0.6] * 50  # a mean of 0.5, summed in floats: 0.49999999999999994
    assert np.mean(scores) < 0.5 and reaches(float(np.mean(scores))) and not reaches(0.4999)
    monkeypatch.setattr(evaluate, "load_court_policy", lambda path: None)
    monkeypatch.setattr(evaluate, "evaluate", lambda policy, episodes, seed: scores)
    evaluate.main(["pretrained:shared-ddpg"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["solved"] is True
    scores = [1.0] * 3  # a mean of 1 over 3 episodes: solving is over 100
    evaluate.main(["pretrained:shared-ddpg", "--episodes", "3"])
    assert json.loads(capsys.readouterr().out.strip().splitlines()[-1])["solved"] is False


def test_tracker_needs_a_full_window_and_sums_of_tenths():
    t = ScoreTracker(window=100)
    assert t.add(5.0) is False  # one great episode is not 100
    t = ScoreTracker(window=10)
    for _ in range(10):
        t.add(sum([0.1] * 5))  # 0.5 in floats is 0.49999999999999994
    assert t.solved_at == 10
    with pytest.raises(ValueError, match="nan"):
        t.add(float("nan"))
    with pytest.raises(ValueError, match="window"):
        ScoreTracker(window=0)


def test_rgb_frame_shows_the_ball_where_the_state_says():
    env = TennisParallelEnv(render_mode="rgb_array")
    env.reset(seed=0)
    for bx, by in [(-6.0, 4.0), (3.5, 0.0), (9.0, 7.5)]:
        env.core.bodies[0, 0:2] = (bx, by)
        frame = env.render()
        assert frame.shape == (HEIGHT, WIDTH, 3) and frame.dtype == np.uint8
        ys, xs = np.nonzero(np.all(frame == (230, 200, 20), axis=-1))
        col, row = to_pixels(bx, by)
        assert abs(xs.mean() - col) < 1.0 and abs(ys.mean() - row) < 1.0
        assert xs.max() - xs.min() == pytest.approx(24, abs=2)  # diameter 1 world unit


def test_render_modes():
    with pytest.warns(UserWarning, match="without a render_mode"):
        assert TennisParallelEnv().render() is None
    with pytest.raises(ValueError, match="'rgb'"):
        TennisParallelEnv(render_mode="rgb")


def test_human_render_without_display_says_so(monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    env = TennisParallelEnv(render_mode="rgb_array")
    env.render_mode = "human"
    with pytest.raises(RuntimeError, match="needs a display"):
        env.reset(seed=0)


def test_human_render_shows_each_frame_in_one_window(monkeypatch):
    import matplotlib
    import matplotlib.pyplot as plt

    matplotlib.use("Agg")  # no display here: a windowed backend's name, and no waiting
    monkeypatch.setattr(matplotlib, "get_backend", lambda: "TkAgg")
    pauses = []
    monkeypatch.setattr(plt, "pause", pauses.append)
    monkeypatch.setattr(plt, "ion", lambda: None)  # interactive mode would outlive the test
    env = TennisParallelEnv(render_mode="human")
    frames = TennisParallelEnv(render_mode="rgb_array")  # the same episode, drawn as arrays
    assert env.reset(seed=3) is not None and frames.reset(seed=3) is not None
    for _ in range(3):
        actions = {agent: np.array([0.5, 1.0]) for agent in env.agents}
        env.step(actions)
        frames.step(actions)
    figure = env._renderer._figure
    assert pauses == [1 / env.metadata["render_fps"]] * 4  # the reset, then every step
    assert len(figure.axes) == 1 and len(figure.axes[0].images) == 1  # one window, its image updated
    np.testing.assert_array_equal(figure.axes[0].images[0].get_array(), frames.render())
    env.close()
    assert not plt.fignum_exists(figure.number) and env._renderer is None


def test_record_match_writes_every_frame(tmp_path):
    path = tmp_path / "match.gif"
    scores = record_match(path, seed=1, episodes=2)
    assert len(scores) == 2
    with Image.open(path) as gif:
        assert gif.size == (WIDTH, HEIGHT)
        n_frames = gif.n_frames
    env = TennisParallelEnv()
    policy = load_policy("random", seed=1)
    expected = 0
    for episode in range(2):
        obs, _ = env.reset(seed=1 if episode == 0 else None)
        expected += 1
        while env.agents:
            obs = env.step(policy(obs))[0]
            expected += 1
    assert n_frames == expected


def test_load_policy_rejects_bad_specs():
    with pytest.raises(ValueError, match="'nonsense'"):
        load_policy("nonsense")
    assert load_policy("sb3_tennis.video:random_policy") is not None
    with pytest.raises(ValueError, match=r"\.mp4"):
        record_match("out.mp4")
    for spec, error in (
        ("nomod:act", "No module named 'nomod'"),
        ("sb3_tennis:nothere", "no attribute 'nothere'"),
    ):
        with pytest.raises(ValueError, match=f"policy '{spec}': .*{error}"):
            load_policy(spec)
    with pytest.raises(ValueError, match="seed -4: expected an integer >= 0"):
        load_policy("random", seed=-4)


@pytest.mark.parametrize(
    "kwargs, message",
    [
        ({"episodes": 0}, "episodes 0: expected an integer >= 1"),
        ({"fps": 0}, "fps 0: expected an integer >= 1"),
        ({"max_steps": 0}, "max_steps 0: expected an integer >= 1"),
        ({"seed": -1}, "seed -1: expected an integer >= 0"),
    ],
)
def test_record_match_refuses_bad_arguments_before_playing(kwargs, message, tmp_path):
    played = []
    with pytest.raises(ValueError, match=message):
        record_match(tmp_path / "m.gif", lambda obs: played.append(obs) or {}, **kwargs)
    assert not played and not (tmp_path / "m.gif").exists()


def test_the_video_command_refuses_bad_flags_and_a_saved_file_before_loading(tmp_path, monkeypatch, capsys):
    from sb3_tennis import video

    monkeypatch.setattr(video, "load_policy", lambda *a: pytest.fail("loaded before the check"))
    (tmp_path / "mine.gif").write_bytes(b"the user's")
    for args, message in [
        (["--out", "x.mp4"], "--out 'x.mp4' must end in .gif"),
        (["--out", str(tmp_path / "m.gif"), "--max-steps", "0"], "--max-steps 0: expected an integer >= 1"),
        (["--out", str(tmp_path / "m.gif"), "--seed", "-3"], "--seed -3: expected an integer >= 0"),
        (["--out", str(tmp_path / "mine.gif")], "mine.gif' exists; give another --out, or --overwrite"),
    ]:
        with pytest.raises(SystemExit, match=re.escape(message) if "exists" not in message else message):
            video.main(args)
    assert (tmp_path / "mine.gif").read_bytes() == b"the user's" and not (tmp_path / "m.gif").exists()
    monkeypatch.undo()
    video.main(["--out", str(tmp_path / "mine.gif"), "--max-steps", "3", "--overwrite"])
    assert Image.open(tmp_path / "mine.gif").format == "GIF" and "wrote" in capsys.readouterr().out
