"""Trained policies in the package: export, names/load round trip, ``pretrained:NAME`` everywhere,
and every shipped policy still plays."""

import json
import shutil

import gymnasium as gym
import numpy as np
import pytest
import torch as th
import yaml
from PIL import Image
from stable_baselines3 import DDPG
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.td3.policies import TD3Policy

from sb3_tennis import MADDPG, evaluate, pretrained, video
from sb3_tennis.evaluate import EPISODES, SEED, dict_policy, load_court_policy
from sb3_tennis.wrappers import FrozenPolicy, TennisSelfPlayEnv
from tests.conftest import Touch, with_item

UNKNOWN = r"unknown pretrained policy 'nope'; known: \['md', 'sp'\]"


@pytest.fixture(scope="module")
def exported(tiny_runs, tmp_path_factory):
    """A package folder with the self-play run as ``sp`` and the MADDPG run as ``md``."""
    folder = tmp_path_factory.mktemp("pretrained")
    pretrained.export(tiny_runs["selfplay"], "sp", folder)
    pretrained.export(tiny_runs["maddpg"], "md", folder)
    return folder


@pytest.fixture
def package(exported, monkeypatch):
    monkeypatch.setenv(pretrained.DIR_ENV, str(exported))
    return exported


def court_obs(n=6, seed=0):
    return np.random.default_rng(seed).normal(size=(n, 2, 24)).astype(np.float32)


@pytest.mark.parametrize("name, run, algo", [("sp", "selfplay", DDPG), ("md", "maddpg", MADDPG)])
def test_export_then_load_gives_the_run_model_and_its_record(package, tiny_runs, name, run, algo):
    assert pretrained.names() == ["md", "sp"]
    model, original = pretrained.load(name), algo.load(tiny_runs[run] / "model.zip", device="cpu")
    assert type(model) is algo
    state, expected = model.policy.state_dict(), original.policy.state_dict()
    assert state.keys() == expected.keys() and all(th.equal(state[k], expected[k]) for k in state)
    obs = original.observation_space.sample()
    act, expected_act = (m.predict(obs, deterministic=True)[0] for m in (model, original))
    assert np.array_equal(act, expected_act)
    # acting only: no optimizer moments, none of the run's training state, a smaller file
    assert model.actor.optimizer.state_dict()["state"] == {} and model.tensorboard_log is None
    assert pretrained.path(name).stat().st_size < (tiny_runs[run] / "model.zip").stat().st_size
    doc = yaml.safe_load((tiny_runs[run] / "run.yml").read_text())
    info = pretrained.info(name)
    assert {k: info[k] for k in ("view", "algo", "obs", "seed")} == {
        k: doc["setup"][k] for k in ("view", "algo", "obs", "seed")
    }
    assert (info["entry"], info["hyperparams"]) == ("tiny", doc["hyperparams"])
    assert info["solved_at"] is None and info["training_timesteps"] == 300
    scores = evaluate.evaluate(load_court_policy(tiny_runs[run]), EPISODES, SEED)
    assert info["evaluation"] == {"episodes": EPISODES, "seed": SEED, "mean_score": round(np.mean(scores), 4)}


def test_a_loaded_policy_trains_on(package):
    model = pretrained.load("sp", env=make_vec_env(TennisSelfPlayEnv, n_envs=2, seed=1))
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(200)
    assert model.num_timesteps == 200
    assert any(not th.equal(before[k], v) for k, v in model.policy.state_dict().items())


def test_the_record_holds_the_episode_the_run_solved_at(tiny_runs, tmp_path):
    run = tmp_path / "run"
    shutil.copytree(tiny_runs["selfplay"], run)
    scores = [0.0] * 60 + [1.0] * 60  # the 100-episode mean reaches 0.5 on episode 110
    rows = [f"{i + 1},{i},{s},0,0" for i, s in enumerate(scores)]
    (run / "scores.csv").write_text("\n".join(["episode,steps,score,mean_100,wall_clock", *rows]) + "\n")
    info = pretrained.read_info(pretrained.export(run, "solved", tmp_path / "pkg"))
    assert (info["solved_at"], info["training_episodes"]) == (110, 120)


def test_pretrained_names_are_taken_wherever_a_policy_is(package, tiny_runs, tmp_path, capsys):
    run_policy = load_court_policy(tiny_runs["selfplay"])
    obs = court_obs()
    for spec in ("pretrained:sp", pretrained.path("sp")):
        assert np.array_equal(load_court_policy(spec)(obs), run_policy(obs))  # evaluate, crossplay
    evaluate.main(["pretrained:md", "--episodes", "4"])
    assert json.loads(capsys.readouterr().out)["episodes"] == 4
    # video
    obs_dict = {"player_0": obs[0, 0], "player_1": obs[0, 1]}
    got, want = video.load_policy("pretrained:sp")(obs_dict), dict_policy(run_policy)(obs_dict)
    assert all(np.array_equal(got[a], want[a]) for a in want)
    video.main(["--policy", "pretrained:sp", "--out", str(tmp_path / "m.gif"), "--max-steps", "5"])
    with Image.open(tmp_path / "m.gif") as gif:
        assert gif.n_frames == 6
    # the self-play view's opponent, directly and through gym.make
    racket = FrozenPolicy.load(tiny_runs["selfplay"] / "model.zip")
    for env in (
        TennisSelfPlayEnv(opponent="pretrained:sp"),
        gym.make("sb3_tennis/TennisSelfPlay-v0", opponent="pretrained:sp").unwrapped,
    ):
        (opponent,) = env.pool.opponents
        assert np.array_equal(opponent(obs[:, 0]), racket(obs[:, 0]))
    with pytest.raises(ValueError, match=r"opponent 'pretrained:md' observes shape \(48,\)"):
        TennisSelfPlayEnv(opponent="pretrained:md")  # a joint-view policy drives both rackets


class SmallPolicy(TD3Policy):
    """A policy class of a project's own, as SB3 pickles it by reference into a saved model."""


def test_a_model_with_its_own_policy_class_exports_and_loads(tiny_runs, tmp_path, monkeypatch):
    run = tmp_path / "run"
    run.mkdir()
    shutil.copy(tiny_runs["selfplay"] / "run.yml", run)
    model = DDPG(SmallPolicy, make_vec_env(TennisSelfPlayEnv, n_envs=1), policy_kwargs=dict(net_arch=[8]))
    model.save(run / "model.zip")
    monkeypatch.setenv(pretrained.DIR_ENV, str(tmp_path / "pkg"))
    pretrained.export(run, "own")
    loaded = pretrained.load("own")
    assert type(loaded.policy) is SmallPolicy and loaded.policy.net_arch == [8]
    obs = court_obs()
    assert np.array_equal(load_court_policy("pretrained:own")(obs), load_court_policy(run)(obs))


@pytest.mark.parametrize("name", ["sp", "md"])
def test_a_pretrained_file_that_would_run_code_is_refused_unrun(package, tmp_path, monkeypatch, name):
    (tmp_path / "pkg").mkdir()
    with_item(
        package / f"{name}.zip",
        tmp_path / "pkg" / f"{name}.zip",
        "observation_space",
        Touch(tmp_path / "pwned"),
    )
    monkeypatch.setenv(pretrained.DIR_ENV, str(tmp_path / "pkg"))
    with pytest.raises(ValueError, match="observation_space: posix.system is not a class a model is made of"):
        pretrained.load(name)
    if name == "md":  # MADDPG's own load, called directly, reads the file so too
        with pytest.raises(ValueError, match="observation_space: posix.system is not a class"):
            MADDPG.load(tmp_path / "pkg" / "md.zip")
    assert not (tmp_path / "pwned").exists()


def test_unknown_names_are_refused_with_the_known_ones(package, tmp_path):
    for call in (
        lambda: pretrained.load("nope"),
        lambda: pretrained.info("nope"),
        lambda: load_court_policy("pretrained:nope"),
        lambda: video.load_policy("pretrained:nope"),
        lambda: TennisSelfPlayEnv(opponent="pretrained:nope"),
    ):
        with pytest.raises(ValueError, match=UNKNOWN):
            call()
    with pytest.raises(SystemExit, match=UNKNOWN):
        evaluate.main(["pretrained:nope"])
    with pytest.raises(SystemExit, match=UNKNOWN):
        video.main(["--policy", "pretrained:nope", "--out", str(tmp_path / "m.gif")])
    assert not (tmp_path / "m.gif").exists()


def test_export_refuses_bad_input_and_writes_nothing(tiny_runs, tmp_path):
    to = tmp_path / "pkg"
    for run, name, match in [
        (tiny_runs["selfplay"], "../up", r"bad name '\.\./up'"),
        (tiny_runs["independent"], "ind", "independent view"),
        (tmp_path, "x", "holds no run"),
    ]:
        with pytest.raises(ValueError, match=match):
            pretrained.export(run, name, to)
    assert not to.exists()
    first = pretrained.export(tiny_runs["selfplay"], "sp", to)
    with pytest.raises(ValueError, match="exists; pass force=True"):
        pretrained.export(tiny_runs["maddpg"], "sp", to)
    assert pretrained.read_info(first)["algo"] == "ddpg"
    pretrained.export(tiny_runs["maddpg"], "sp", to, force=True)
    assert pretrained.read_info(first)["algo"] == "maddpg"
    assert sorted(p.name for p in to.iterdir()) == ["sp.zip"]  # no temporary file left behind


def test_export_and_list_commands(tiny_runs, tmp_path, monkeypatch, capsys):
    monkeypatch.setenv(pretrained.DIR_ENV, str(tmp_path))
    pretrained.main(["list"])
    assert "no pretrained policies" in capsys.readouterr().out
    pretrained.main(["export", str(tiny_runs["maddpg"]), "maddpg-tiny"])
    assert capsys.readouterr().out.startswith(f"wrote {tmp_path / 'maddpg-tiny.zip'}")
    pretrained.main(["list"])
    assert capsys.readouterr().out.startswith("maddpg-tiny: joint view, maddpg, local obs, seed 0")
    with pytest.raises(SystemExit, match="independent view"):
        pretrained.main(["export", str(tiny_runs["independent"]), "ind"])
    (tmp_path / "notes.zip").write_bytes(b"not a zip")  # a stray file hides no policy
    pretrained.main(["list"])
    lines = capsys.readouterr().out.splitlines()
    assert lines[0].startswith("maddpg-tiny: joint view") and lines[1].startswith("notes: ")
    assert "is no pretrained policy" in lines[1]


def test_a_policy_of_an_unknown_algorithm_is_refused_by_name(tiny_runs, tmp_path, monkeypatch):
    monkeypatch.setenv(pretrained.DIR_ENV, str(tmp_path))
    pretrained.export(tiny_runs["selfplay"], "odd", tmp_path)
    monkeypatch.setattr(pretrained, "info", lambda name: {"algo": "sac"})
    with pytest.raises(ValueError, match=r"'odd' records algo 'sac'; expected one of \['ddpg', 'td3'"):
        pretrained.load("odd")


@pytest.mark.parametrize("name", pretrained.names())
def test_shipped_policy_still_plays(name):
    info = pretrained.info(name)
    assert {"view", "algo", "obs", "seed", "entry", "solved_at"} <= info.keys()
    assert type(pretrained.load(name)).__name__.lower() == info["algo"]  # read by sb3_tennis.safeload
    scores = evaluate.evaluate(load_court_policy(f"{pretrained.PREFIX}{name}"), EPISODES, SEED)
    assert np.mean(scores) >= 0.5, f"{name}: mean score {np.mean(scores):.3f} over {EPISODES} episodes"


@pytest.mark.parametrize("name", ["selfplay-ddpg", "maddpg"])
def test_the_documented_command_of_a_shipped_policy_trains_what_it_was_trained_with(name):
    """docs/pretrained.md's "trained by" command: its entry holds the recorded hyperparameters, less
    the benchmark's StopAtEpisode, whose episode the command's --max-episodes gives (with --no-stop)."""
    from pathlib import Path

    from sb3_tennis.config import read_entry
    from sb3_tennis.train import zoo_config_path

    page = (Path(__file__).parents[1] / "docs" / "pretrained.md").read_text()
    (row,) = [line for line in page.splitlines() if line.startswith(f"| `{name}` |")]
    command = row.split("`")[3].split()
    file, key = command[command.index("--config") + 1].removeprefix("zoo_configs/").split(":")
    info = pretrained.info(name)
    assert int(command[command.index("--seed") + 1]) == info["seed"] and "--no-stop" in command
    recorded = dict(info["hyperparams"])
    stops = [c for c in recorded["callback"] if "benchmarks.compare_setups.StopAtEpisode" in c]
    recorded["callback"] = [c for c in recorded["callback"] if c not in stops]
    assert read_entry(zoo_config_path(file.removesuffix(".yml")), key)[1] == recorded
    episodes = int(command[command.index("--max-episodes") + 1])
    assert [c["benchmarks.compare_setups.StopAtEpisode"]["episode"] for c in stops] == [episodes]
    assert info["training_episodes"] == episodes
