"""zoo_configs/ run by rl_zoo3 itself (and by python -m sb3_tennis.zoo where rl_zoo3 cannot express a
view or an algorithm); the project's loader and rl_zoo3 read every entry the same way."""

import argparse
import contextlib
import io
import json
import subprocess
import sys

import gymnasium as gym
import imageio.v3 as iio
import numpy as np
import pytest
import rl_zoo3.enjoy
import rl_zoo3.train
import rl_zoo3.utils
import yaml
from huggingface_sb3 import EnvironmentName
from rl_zoo3.exp_manager import ExperimentManager

from sb3_tennis import zoo
from sb3_tennis.config import parse_expression
from sb3_tennis.train import ENV_IDS, Setup, algorithms, train, zoo_config_path
from tests import zoo_reading
from tests.conftest import Touch, with_item

ZOO_DIR = zoo_config_path("ddpg").parent
BUILTIN_ALGOS = set(rl_zoo3.utils.ALGOS)  # rl_zoo3's own, before any registration
VIEW_OF = {env_id: view for view, env_id in ENV_IDS.items()}
GYM_VIEWS = (ENV_IDS["joint"], ENV_IDS["selfplay"])  # registered by sb3_tennis: plain rl_zoo3 runs them
NAMED_ENTRY_ENV = ENV_IDS["joint"]  # where an entry keyed by name (seed-report, ...) is run, unless
# it sets courts (the shared view) or adds snapshots of itself to a pool (the self-play view)
# Updates start late: an entry's UpdatesPerEpisodeCallback gives up to 32 gradient steps per step
OVERRIDES = {"learning_starts": 250, "batch_size": 32, "buffer_size": 2000}
PARAMS = ["-params", *(f"{k}:{v}" for k, v in OVERRIDES.items())]
FAST = ["--seed", "0", "--num-threads", "1", "--verbose", "0"]


def zoo_entries(mark_slow=False):
    """(algo, entry name) of every zoo config entry; with ``mark_slow``, those slow to train are
    marked slow: entries keyed by name, the independent view's (two learners) and sb3-contrib's
    (each of these took 2-10 s, the others 0.5-2 s)."""
    return [
        pytest.param(
            path.stem,
            name,
            id=f"{path.stem}:{name}",
            marks=[pytest.mark.slow] if mark_slow and slow_to_train(path.stem, name) else [],
        )
        for path in sorted(ZOO_DIR.glob("*.yml"))
        for name in yaml.safe_load(path.read_text())
    ]


def slow_to_train(algo, name):
    return name not in VIEW_OF or name == ENV_IDS["independent"] or algo in ("crossq", "tqc")


def env_of(algo, name):
    """An entry keyed by name runs on the joint view, on the shared view if it sets courts, or on the
    self-play view if it has a SelfPlayCallback."""
    if name in VIEW_OF:
        return name
    entry = entry_of(algo, name)
    if any(key.endswith(".SelfPlayCallback") for c in entry.get("callback", []) for key in c):
        return ENV_IDS["selfplay"]
    return ENV_IDS["shared"] if "n_courts" in entry.get("env_kwargs", {}) else NAMED_ENTRY_ENV


def conf_of(algo, name):
    path = ZOO_DIR / f"{algo}.yml"
    return str(path) if name in VIEW_OF else f"{path}:{name}"


def entry_of(algo, name):
    return yaml.safe_load((ZOO_DIR / f"{algo}.yml").read_text())[name]


def run_rl_zoo3(monkeypatch, main, argv):
    """rl_zoo3's own main (train or enjoy), unpatched, as `python -m rl_zoo3.<main>` would run it."""
    monkeypatch.setattr(sys, "argv", ["rl_zoo3", *argv])
    main()


def saved_run(log_dir, algo, env_id):
    name = EnvironmentName(env_id)
    return log_dir / algo / f"{name}_1", name


def check_model(path, algo, env_id, entry, timesteps=300, overrides=OVERRIDES):
    """The saved model loads, has the entry's hyperparameters and acts with the view's shapes."""
    model = algorithms()[algo].load(path, device="cpu")
    assert model.num_timesteps >= timesteps and model._n_updates > 0  # it trained
    expected = {**entry, **overrides}
    schedules = ("UpdatesPerEpisodeCallback", "GradientStepsCallback")  # they set gradient_steps
    scheduled = any(name.endswith(schedules) for c in entry.get("callback") or [] for name in c)
    for key, value in expected.items():
        if isinstance(value, (int, float)) and not isinstance(value, bool) and hasattr(model, key):
            if key not in ("learning_rate", "n_timesteps", "train_freq") and not (
                scheduled and key == "gradient_steps"
            ):
                assert getattr(model, key) == pytest.approx(value), key
    assert model.lr_schedule(1.0) == pytest.approx(float(entry["learning_rate"]))
    arch = parse_expression(entry["policy_kwargs"])["net_arch"]
    assert model.policy_kwargs["net_arch"] == arch
    obs_dim, act_dim = (48, 4) if env_id == ENV_IDS["joint"] else (24, 2)
    assert model.observation_space.shape == (obs_dim,)
    obs = np.random.default_rng(0).normal(size=(5, obs_dim)).astype(np.float32)
    actions, _ = model.predict(obs, deterministic=True)
    assert actions.shape == (5, act_dim) and np.all(np.abs(actions) <= 1)
    single, _ = model.predict(obs[0], deterministic=True)
    assert np.allclose(single, actions[0], atol=1e-6)


@pytest.mark.parametrize("algo, name", zoo_entries(mark_slow=True))
def test_every_entry_trains_saves_and_replays_through_rl_zoo3(tmp_path, monkeypatch, capsys, algo, name):
    env_id, entry = env_of(algo, name), entry_of(algo, name)
    if env_id == ENV_IDS["independent"]:  # two learners: the project's command, on the same entry
        with pytest.raises(
            SystemExit, match=r"cannot express.*python -m sb3_tennis\.train --view independent"
        ):
            zoo.main(["train", "--algo", algo, "--env", env_id, "-f", str(tmp_path)])
        config = tmp_path / "tiny.yml"
        overrides = {**OVERRIDES, "learning_starts": 120}  # each learner plays one phase of 152
        config.write_text(yaml.safe_dump({name: {**entry, **overrides}}))
        setup = Setup("independent", algo, config=f"{config}:{name}", total_timesteps=304, phase_steps=152)
        train(setup, tmp_path / "run", progress_bar=False, verbose=0)
        for side in ("player_0", "player_1"):
            check_model(tmp_path / "run" / f"model_{side}.zip", algo, env_id, entry, 100, overrides)
        return

    argv = ["--algo", algo, "--env", env_id, "--conf-file", conf_of(algo, name), "-n", "300", *PARAMS]
    argv += ["-f", str(tmp_path), *FAST]
    plain = algo in BUILTIN_ALGOS and name in GYM_VIEWS  # else: shared view, entry by name, maddpg
    if plain:  # rl_zoo3 unmodified: `python -m rl_zoo3.train --gym-packages sb3_tennis ...`
        run_rl_zoo3(
            monkeypatch, rl_zoo3.train.train, [*argv, "--gym-packages", "sb3_tennis", "--eval-freq", "-1"]
        )
    else:  # the project's entry point, which then runs rl_zoo3's own train
        zoo.main(["train", *argv, "--eval-freq", "100", "--eval-episodes", "1"])
        assert np.load(saved_run(tmp_path, algo, env_id)[0] / "evaluations.npz")["results"].size > 0
    run, env_name = saved_run(tmp_path, algo, env_id)
    check_model(run / f"{env_name}.zip", algo, env_id, entry)
    saved = yaml.load((run / env_name / "config.yml").read_text(), Loader=yaml.UnsafeLoader)
    assert dict(saved) == {**entry, **OVERRIDES}  # what rl_zoo3 trained with: the entry, overridden
    assert list(run.glob("*.monitor.csv"))

    capsys.readouterr()
    enjoy = ["--algo", algo, "--env", env_id, "-f", str(tmp_path), "-n", "200", "--no-render", "--seed", "1"]
    if plain:
        run_rl_zoo3(monkeypatch, rl_zoo3.enjoy.enjoy, [*enjoy, "--gym-packages", "sb3_tennis"])
    else:
        zoo.main(["enjoy", *enjoy])
    out = capsys.readouterr().out
    assert f"Loading {run / env_name}.zip" in out
    finished = (
        out.count("Tennis episode score:") if env_id == ENV_IDS["shared"] else out.count("Episode Reward:")
    )
    assert finished >= 1, out


@pytest.mark.parametrize("algo, name", zoo_entries())
def test_project_loader_and_rl_zoo3_read_every_entry_alike(algo, name):
    env_id, conf = env_of(algo, name), conf_of(algo, name)
    ours = zoo_reading.project_reading(algo, env_id, conf)
    managers = [zoo.TennisExperimentManager] + ([ExperimentManager] if name in VIEW_OF else [])
    for manager in managers:
        assert zoo_reading.rl_zoo3_reading(algo, env_id, conf, manager_class=manager) == ours, manager
    entry = entry_of(algo, name)
    assert ours["algo_kwargs"]["policy_kwargs"] == parse_expression(entry["policy_kwargs"])
    assert ours["n_timesteps"] == int(entry["n_timesteps"]) and ours["n_envs"] == entry.get("n_envs", 1)
    specs = entry.get("callback") or []
    specs = specs if isinstance(specs, list) else [specs]
    assert len(ours["callbacks"]) == len(specs)
    for (cls, state), spec in zip(ours["callbacks"], specs):
        name, kwargs = next(iter(spec.items())) if isinstance(spec, dict) else (spec, {})
        assert rl_zoo3.utils.get_class_by_name(name) is cls  # the config's dotted name names the class
        assert {k: state[k] for k in kwargs or {}} == (kwargs or {})


@pytest.mark.parametrize("env_id", [ENV_IDS["joint"], ENV_IDS["selfplay"]])
def test_noise_schedules_wrappers_and_expressions_read_alike(tmp_path, env_id):
    n_actions = 4 if env_id == ENV_IDS["joint"] else 2
    entry = {
        "n_timesteps": 1e5,
        "n_envs": 2,
        "learning_rate": "lin_0.002",
        "train_freq": [4, "step"],  # a list in the file, a tuple for SB3
        "noise_type": "normal" if n_actions == 4 else "ornstein-uhlenbeck",
        "noise_std": 0.3,
        "policy_kwargs": "dict(net_arch=dict(pi=[64], qf=[400, 300]), activation_fn=nn.Tanh)",
        "env_wrapper": [{"gymnasium.wrappers.TimeLimit": {"max_episode_steps": 50}}],
        "callback": ["sb3_tennis.wrappers.selfplay.SelfPlayCallback"],
    }
    conf = tmp_path / "td3.yml"
    conf.write_text(yaml.safe_dump({env_id: entry}))
    ours = zoo_reading.project_reading("td3", env_id, conf)
    for manager in (ExperimentManager, zoo.TennisExperimentManager):
        assert zoo_reading.rl_zoo3_reading("td3", env_id, conf, manager_class=manager) == ours
    kwargs = ours["algo_kwargs"]
    assert kwargs["learning_rate"] == pytest.approx([0.002, 0.001, 0.0])
    assert kwargs["train_freq"] == (4, "step")
    assert kwargs["policy_kwargs"]["activation_fn"] is parse_expression("nn.Tanh")
    noise_class, noise = kwargs["action_noise"]
    assert noise_class.__name__ == ("NormalActionNoise" if n_actions == 4 else "OrnsteinUhlenbeckActionNoise")
    assert noise["_sigma"] == pytest.approx([0.3] * n_actions)  # sized by the view's action space
    ((wrapper, settings),) = ours["env_wrappers"]  # rl_zoo3 swaps in its own TimeLimit subclass for both
    assert issubclass(wrapper, gym.wrappers.TimeLimit) and settings["_max_episode_steps"] == 50
    overridden = zoo_reading.project_reading("td3", env_id, conf, {"batch_size": 16, "gamma": 0.9})
    assert zoo_reading.rl_zoo3_reading("td3", env_id, conf, {"batch_size": 16, "gamma": 0.9}) == overridden
    assert overridden["algo_kwargs"]["batch_size"] == 16 and overridden != ours


def test_bad_keys_and_unsafe_expressions_are_refused_before_training(tmp_path):
    joint = ENV_IDS["joint"]
    bad = tmp_path / "bad.yml"
    bad.write_text(yaml.safe_dump({joint: {"n_timesteps": 100, "learning_rat": 0.1}}))
    accepted = r"unknown hyperparameter\(s\) \['learning_rat'\] for TD3; accepted: \[.*'learning_rate'"
    with pytest.raises(ValueError, match=accepted):
        zoo_reading.rl_zoo3_reading("td3", joint, bad, manager_class=zoo.TennisExperimentManager)
    base = ["train", "--algo", "td3", "--env", joint, "-f", str(tmp_path / "logs"), "-n", "100", *FAST]
    with pytest.raises(SystemExit, match=accepted):
        zoo.main([*base, "--conf-file", str(bad)])
    with pytest.raises(SystemExit, match=r"\['gradient_step'\].*accepted: .*'gradient_steps'"):
        zoo.main([*base, "-params", "gradient_step:2"])  # a typo in an override, on the default file
    unsafe = tmp_path / "unsafe.yml"
    unsafe.write_text(
        yaml.safe_dump({joint: {"n_timesteps": 100, "policy_kwargs": "__import__('os').getcwd()"}})
    )
    with pytest.raises(SystemExit, match="cannot evaluate"):
        zoo.main([*base, "--conf-file", str(unsafe)])
    shared = tmp_path / "shared.yml"
    shared.write_text(yaml.safe_dump({ENV_IDS["shared"]: {"n_timesteps": 100, "n_envs": 4}}))
    with pytest.raises(SystemExit, match=r"no n_envs \(use n_courts\)"):
        zoo.main([*base[:4], ENV_IDS["shared"], *base[5:], "--conf-file", str(shared)])
    with pytest.raises(SystemExit, match=r"names an entry: choose its view with --env"):
        zoo.main(["train", "--algo", "ddpg", "--conf-file", f"{ZOO_DIR / 'ddpg.yml'}:seed-report"])
    with pytest.raises(SystemExit, match=r"has no entry 'nope'.*'seed-report'"):
        zoo.main([*base[:2], "ddpg", *base[3:], "--conf-file", f"{ZOO_DIR / 'ddpg.yml'}:nope"])
    assert not list(tmp_path.rglob("*.zip"))


N100 = ["-n", "100"]


@pytest.mark.parametrize(
    ("env", "entry", "extra", "match"),
    [
        ("joint", {"learning_rate": 1e-3}, [], r"n_timesteps: the entry has none, and rl_zoo3 needs one"),
        ("joint", {"env_kwargs": {"foo": 1}}, N100, r"env_kwargs 'foo' of the joint view .*not an argument"),
        ("shared", {"env_kwargs": {"n_courts": 0}}, N100, r"n_courts must be a positive integer, got 0"),
        ("shared", {"env_kwargs": {"n_courts": "two"}}, N100, r"n_courts must be .*, got 'two'"),
        (
            "shared",
            {"train_freq": [1, "episode"]},
            N100,
            r"train_freq \[1, 'episode'\]: SB3 trains per episode",
        ),
    ],
)
def test_what_the_training_command_refuses_the_zoo_refuses_before_its_log_folder(
    tmp_path, env, entry, extra, match
):
    conf = tmp_path / "conf.yml"
    conf.write_text(yaml.safe_dump({ENV_IDS[env]: entry}))
    logs = tmp_path / "logs"
    argv = ["train", "--algo", "td3", "--env", ENV_IDS[env], "-f", str(logs), "--conf-file", str(conf), *FAST]
    with pytest.raises(SystemExit, match=match):
        zoo.main([*argv, *extra])
    assert not list(logs.rglob("*_1"))  # no run folder made


def test_a_missing_config_file_and_a_search_rl_zoo3_cannot_sample_are_refused(tmp_path):
    base = ["train", "--env", ENV_IDS["joint"], "-f", str(tmp_path / "logs"), *FAST]
    with pytest.raises(SystemExit, match=r"error: config file 'nothere.yml' does not exist"):
        zoo.main([*base, "--algo", "td3", "--conf-file", "nothere.yml"])
    with pytest.raises(SystemExit, match=r"no search space for --algo maddpg .*python tune.py --algo maddpg"):
        zoo.main([*base, "--algo", "maddpg", "-optimize", "--n-trials", "1", "-n", "50"])
    assert not (tmp_path / "logs").exists()


def test_evaluation_and_replay_play_the_entrys_court(tmp_path):
    conf = tmp_path / "velocity.yml"
    entry = {"n_timesteps": 100, "env_kwargs": {"n_courts": 2, "observe_ball_velocity": True}}
    conf.write_text(yaml.safe_dump({ENV_IDS["shared"]: entry}))
    with zoo.registered(), contextlib.redirect_stdout(io.StringIO()):
        manager = zoo.TennisExperimentManager(
            argparse.Namespace(),
            "td3",
            ENV_IDS["shared"],
            log_folder=str(tmp_path),
            config=str(conf),
            verbose=0,
        )
        raw, _ = manager.read_hyperparameters()
        manager._preprocess_hyperparams(raw)
        assert manager.eval_env_kwargs == {"observe_ball_velocity": True}  # rl_zoo3's own: {}
        assert manager.create_envs(1, eval_env=True).venv.courts.observe_ball_velocity
    # record_video hands create_test_env the run's config.yml as hyperparams, env_kwargs in it
    hyperparams = {"normalize": False, "env_kwargs": {"observe_ball_velocity": True}}
    render = {"render_mode": "rgb_array"}
    shared = zoo.create_test_env(ENV_IDS["shared"], n_envs=2, hyperparams=hyperparams, env_kwargs=render)
    assert shared.venv.courts.observe_ball_velocity
    joint = zoo.create_test_env(ENV_IDS["joint"], n_envs=1, hyperparams=hyperparams, env_kwargs=render)
    assert joint.get_attr("courts")[0].observe_ball_velocity
    joint.close()


def test_registration_is_scoped_and_the_non_gym_views_explain_themselves():
    with pytest.raises(gym.error.Error, match="VecEnv.*sb3_tennis.zoo"):
        gym.make(ENV_IDS["shared"])
    with pytest.raises(gym.error.Error, match="python -m sb3_tennis.train --view independent"):
        gym.make(ENV_IDS["independent"])
    with zoo.registered() as added:
        assert set(algorithms()) <= set(rl_zoo3.utils.ALGOS)
        assert sorted(added) == sorted(set(algorithms()) - BUILTIN_ALGOS)
        assert rl_zoo3.train.ExperimentManager is zoo.TennisExperimentManager
        assert yaml.UnsafeLoader is zoo.ZooYamlLoader
    assert set(rl_zoo3.utils.ALGOS) == BUILTIN_ALGOS
    assert rl_zoo3.train.ExperimentManager is ExperimentManager
    assert yaml.UnsafeLoader is not zoo.ZooYamlLoader
    assert rl_zoo3.enjoy.create_test_env is rl_zoo3.utils.create_test_env is not zoo.create_test_env


def frames(video):
    return iio.imread(video)


# joint: a subprocess, a fresh interpreter to start
@pytest.mark.parametrize("view", ["shared", pytest.param("joint", marks=pytest.mark.slow)])
def test_record_video_writes_the_match(tmp_path, monkeypatch, view):
    env_id = ENV_IDS[view]
    argv = ["--algo", "td3", "--env", env_id, "-n", "300", *PARAMS, "-f", str(tmp_path), *FAST]
    zoo.main(["train", *argv, "--eval-freq", "-1"])
    record = ["record_video", "--algo", "td3", "--env", env_id, "-f", str(tmp_path), "-n", "20"]
    if view == "shared":
        zoo.main(record)
    else:  # the command line itself (rl_zoo3's record_video has no --gym-packages: the entry point has)
        cmd = [sys.executable, "-m", "sb3_tennis.zoo", *record, "--gym-packages", "sb3_tennis"]
        subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    (video,) = (saved_run(tmp_path, "td3", env_id)[0] / "videos").glob("*.mp4")
    clip = frames(video)
    assert clip.shape[1:] == (360, 600, 3) and len(clip) >= 20
    assert iio.immeta(video)["fps"] == 10  # one frame an env step, as the envs' render_fps
    assert clip.std(axis=0).max() > 0  # the ball moves


def test_an_algorithm_without_a_project_config_needs_one_and_configs_run_no_code(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    joint = ENV_IDS["joint"]
    base = ["train", "--env", joint, "-f", str(tmp_path / "logs"), "-n", "100", *FAST]
    with pytest.raises(SystemExit, match=r"zoo_configs/ has no sac.yml .*rl_zoo3 would train .*--conf-file"):
        zoo.main([*base, "--algo", "sac"])
    pwn = tmp_path / "pwn.yml"
    pwn.write_text(yaml.safe_dump({joint: {"callback": [{"os.system": {"command": "touch pwned"}}]}}))
    with pytest.raises(
        SystemExit, match=r"callback: 'os.system' is not in a package a config may import from"
    ):
        zoo.main([*base, "--algo", "td3", "--conf-file", str(pwn)])
    assert not (tmp_path / "pwned").exists() and not list(tmp_path.rglob("*.zip"))


def test_enjoy_reads_a_run_folder_without_running_code_from_it(tmp_path):
    env_id = ENV_IDS["joint"]
    argv = ["--algo", "ddpg", "--env", env_id, "-n", "150", *PARAMS, "-f", str(tmp_path), *FAST]
    zoo.main(["train", *argv, "--eval-freq", "-1"])
    run, env_name = saved_run(tmp_path, "ddpg", env_id)
    enjoy = ["enjoy", "--algo", "ddpg", "--env", env_id, "-f", str(tmp_path), "-n", "20", "--no-render"]
    pwned = tmp_path / "pwned"
    args_yml, model = run / env_name / "args.yml", run / f"{env_name}.zip"
    good_args, good_model = args_yml.read_text(), model.read_bytes()
    tag = f'!!python/object/apply:os.system ["touch {pwned}"]'
    args_yml.write_text(good_args.replace("- - env_kwargs\n    - null", f"- - env_kwargs\n    - {tag}"))
    assert tag in args_yml.read_text()
    with pytest.raises(SystemExit, match="could not determine a constructor for the tag.*os.system"):
        zoo.main(enjoy)
    args_yml.write_text(good_args)
    config_yml = run / env_name / "config.yml"
    good_config = config_yml.read_text()
    evil = f"__import__('os').system('touch {pwned}') or {{}}"  # rl_zoo3 evals a normalize string
    config_yml.write_text(good_config + f"  - - normalize\n    - {json.dumps(evil)}\n")
    with pytest.raises(SystemExit, match=r"config.yml: normalize: cannot evaluate .*__import__"):
        zoo.main(enjoy)
    config_yml.write_text(good_config + "  - - callback\n    - os.system\n")
    with pytest.raises(SystemExit, match=r"config.yml: callback: 'os.system' is not in a package"):
        zoo.main(enjoy)
    config_yml.write_text(good_config)
    with_item(run / f"{env_name}.zip", tmp_path / "bad.zip", "action_noise", Touch(pwned))
    model.write_bytes((tmp_path / "bad.zip").read_bytes())
    with pytest.raises(
        SystemExit, match="error: action_noise: posix.system is not a class a model is made of"
    ):
        zoo.main(enjoy)
    assert not pwned.exists()
    model.write_bytes(good_model)
    with contextlib.redirect_stdout(io.StringIO()) as out:
        zoo.main(enjoy)  # the run as it was trained plays
    assert "Episode Reward:" in out.getvalue()


@pytest.mark.parametrize("test_mode", [False, True])
@pytest.mark.parametrize(
    "normalize", [None, "no config.yml", "obs_rms.pkl", False, True, "dict(norm_obs=True, norm_reward=False)",
                  {"norm_obs": True, "gamma": 0.9}],
)  # fmt: skip
def test_saved_hyperparams_are_rl_zoo3s_own_read_once_without_eval(tmp_path, normalize, test_mode):
    from collections import OrderedDict

    run = tmp_path / "run"
    run.mkdir()
    if normalize == "obs_rms.pkl":  # a folder without config.yml: normalized when it holds obs_rms.pkl
        (run / "obs_rms.pkl").write_bytes(b"")
    elif normalize != "no config.yml":  # as rl_zoo3 writes it: an OrderedDict, dumped with its tag
        saved = OrderedDict([("n_timesteps", 1000), ("policy", "MlpPolicy")])
        if normalize is not None:
            saved["normalize"] = normalize
        (run / "config.yml").write_text(yaml.dump(saved))
    for path in (str(run), str(tmp_path / "none")):
        ours = zoo.get_saved_hyperparams(path, norm_reward=True, test_mode=test_mode)
        assert ours == rl_zoo3.utils.get_saved_hyperparams(path, norm_reward=True, test_mode=test_mode)


@pytest.mark.parametrize(
    "text, message",
    [
        ("", "expected a mapping of hyperparameters, got NoneType"),
        ("[1]", "expected a mapping of hyperparameters, got list"),
        ("normalize: 'True'", "normalize: 'True' is not a bool, a mapping or a string of one"),
        ("normalize: 5", "normalize: 5 is not a bool, a mapping or a string of one"),
    ],
)
def test_a_saved_config_that_rl_zoo3_could_not_use_is_refused_naming_it(tmp_path, text, message):
    (tmp_path / "config.yml").write_text(text)
    with pytest.raises(ValueError, match=f"config.yml: {message}"):
        zoo.get_saved_hyperparams(str(tmp_path))


@pytest.mark.parametrize(
    "flag, full", [("--conf", "--conf-file"), ("--n-env", "--n-envs"), ("--al", "--algo")]
)
def test_an_abbreviated_option_this_entry_point_reads_is_refused(flag, full):
    """rl_zoo3 takes abbreviations; an unseen --conf would lose to the default config added after it."""
    with pytest.raises(SystemExit, match=f"error: {flag}: write {full} in full"):
        zoo.main(["train", "--env", ENV_IDS["joint"], f"{flag}=zoo_configs/ddpg.yml:seed-report"])


def test_a_replay_buffer_class_reaches_rl_zoo3_as_the_class_not_as_code_to_eval(tmp_path):
    from stable_baselines3.common.buffers import ReplayBuffer

    env_id = ENV_IDS["joint"]
    conf = tmp_path / "td3.yml"
    entry = {"n_timesteps": 1000, "replay_buffer_class": "stable_baselines3.common.buffers.ReplayBuffer"}
    conf.write_text(yaml.safe_dump({env_id: entry}))
    read = zoo_reading.rl_zoo3_reading("td3", env_id, conf, manager_class=zoo.TennisExperimentManager)
    assert read["algo_kwargs"]["replay_buffer_class"] is ReplayBuffer  # rl_zoo3 itself would eval the string


def test_the_docs_zoo_config_paths_work_from_any_folder(tmp_path, monkeypatch):
    from sb3_tennis.config import read_entry

    here = read_entry("zoo_configs/ddpg.yml:seed-report")
    monkeypatch.chdir(tmp_path)
    assert read_entry("zoo_configs/ddpg.yml:seed-report") == here  # the installed copy
    (tmp_path / "zoo_configs").mkdir()
    (tmp_path / "zoo_configs" / "ddpg.yml").write_text("seed-report: {batch_size: 64}\n")
    local = read_entry("zoo_configs/ddpg.yml:seed-report")
    assert local == ("seed-report", {"batch_size": 64})  # a file in the working directory comes first
    with pytest.raises(ValueError, match="'zoo_configs/nope.yml' does not exist"):
        read_entry("zoo_configs/nope.yml:x")


def test_rl_zoo3_gets_the_installed_zoo_configs_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no zoo_configs/ here
    seen = []
    monkeypatch.setattr(rl_zoo3.train, "train", lambda: seen.append(list(sys.argv)))
    env = ["--algo", "ddpg", "--env", ENV_IDS["shared"]]
    zoo.main(["train", *env, "--conf-file", "zoo_configs/ddpg.yml:course"])
    zoo.main(["train", *env, "-conf", "zoo_configs/ddpg.yml"])
    conf = [argv[argv.index("--conf-file") + 1] for argv in seen]
    assert conf == [f"{zoo_config_path('ddpg')}:course", str(zoo_config_path("ddpg"))]
    assert all(argv.count("--conf-file") == 1 and "-conf" not in argv for argv in seen)
