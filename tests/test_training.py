"""SB3's DDPG and TD3 on every view; callbacks; the training command and its configs."""

import io
import json
import pickle
import shutil
import sys
import warnings
import zipfile

import numpy as np
import pytest
import torch as th
import yaml
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.env_util import make_vec_env

from sb3_tennis.callbacks import ActionNoiseCallback, TennisScoreCallback
from sb3_tennis.config import parse_expression, read_entry, resolve
from sb3_tennis.plot import read_scores
from sb3_tennis.run import machine
from sb3_tennis.train import ENV_IDS, Setup, algorithms, train, zoo_config_path
from sb3_tennis.train import main as train_main
from sb3_tennis.wrappers import FrozenPolicy, SelfPlayCallback, TennisSelfPlayEnv, TennisSharedVecEnv
from tests.conftest import Touch, with_item

TINY = dict(learning_starts=50, batch_size=32, buffer_size=2000, policy_kwargs=dict(net_arch=[16]))


def make_view(view, obs="local"):
    if view == "shared":
        env = TennisSharedVecEnv(2, obs=obs)
        env.seed(0)
        return env
    env_id = {"joint": "sb3_tennis/TennisJoint-v0", "selfplay": "sb3_tennis/TennisSelfPlay-v0"}[view]
    return make_vec_env(env_id, n_envs=2, seed=0, env_kwargs={"obs": obs})


def params_equal(a, b):
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    return sa.keys() == sb.keys() and all(th.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.parametrize("algo", [DDPG, TD3])
@pytest.mark.parametrize(
    "view, obs",
    [
        ("shared", "local"),
        ("shared", "full"),
        ("joint", "local"),
        ("selfplay", "local"),
        ("selfplay", "full"),
    ],
)
def test_learn_save_load_round_trip(tmp_path, algo, view, obs):
    env = make_view(view, obs)
    model = algo("MlpPolicy", env, seed=0, **TINY)
    before = {k: v.clone() for k, v in model.policy.state_dict().items()}
    model.learn(200)
    assert any(not th.equal(before[k], v) for k, v in model.policy.state_dict().items())  # it trained
    model.save(tmp_path / "m.zip")
    loaded = algo.load(tmp_path / "m.zip", env=env)
    assert params_equal(model, loaded)
    obs_batch = env.reset()
    assert np.array_equal(
        model.predict(obs_batch, deterministic=True)[0], loaded.predict(obs_batch, deterministic=True)[0]
    )
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps > model.num_timesteps


@pytest.mark.slow
@pytest.mark.parametrize("algo", ["crossq", "tqc"])
def test_sb3_contrib_algorithms_train_on_the_shared_view_from_their_entry(tmp_path, algo):
    entry = read_entry(zoo_config_path(algo), ENV_IDS["shared"])[1]
    tiny = {"n_timesteps": 300, "env_kwargs": {"n_courts": 2}, "learning_starts": 50, "batch_size": 32}
    config = tmp_path / "c.yml"
    config.write_text(yaml.safe_dump({"tiny": {**entry, **tiny, "buffer_size": 1000}}))
    summary = train(Setup("shared", algo, config=f"{config}:tiny"), tmp_path / "run", progress_bar=False)
    assert summary["timesteps"] >= 300 and summary["gradient_steps"] > 0
    loaded = algorithms()[algo].load(tmp_path / "run" / "model.zip", device="cpu")
    assert type(loaded).__name__ == {"crossq": "CrossQ", "tqc": "TQC"}[algo]


def test_selfplay_opponent_stays_frozen_and_pool_grows_on_schedule():
    env = make_vec_env(TennisSelfPlayEnv, n_envs=1, seed=0)
    model = TD3("MlpPolicy", env, seed=0, **TINY)
    callback = SelfPlayCallback(every=100)
    model.learn(450, callback=callback)
    pool = env.envs[0].unwrapped.pool
    assert callback.snapshots == 4 and len(pool) == 4
    first = pool.opponents[0]
    frozen = {k: v.clone() for k, v in first.policy.state_dict().items()}
    model.learn(300, callback=callback, reset_num_timesteps=False)
    assert all(th.equal(frozen[k], v) for k, v in first.policy.state_dict().items())
    assert not all(th.equal(frozen[k], v) for k, v in model.policy.state_dict().items() if k in frozen)
    assert len(pool) == 7
    # a new callback on a model trained before (a resumed run, whose pool was not saved): one snapshot
    # at once, then on the schedule from the model's timesteps (not one a step until it catches up)
    env = make_vec_env(TennisSelfPlayEnv, n_envs=1, seed=0)
    model.set_env(env)
    resumed = SelfPlayCallback(every=100)
    model.learn(150, callback=resumed, reset_num_timesteps=False)  # timesteps 750 -> 900
    assert resumed.snapshots == 3 and len(env.envs[0].unwrapped.pool) == 3  # at 750, 800 and 900
    model.learn(250, callback=resumed)  # SB3's default reset_num_timesteps=True: counted from 0 again
    assert resumed.snapshots == 5  # at 100 and 200


def test_the_score_callback_refuses_a_target_it_could_never_reach():
    for key, bad in (("target", float("nan")), ("target", "x"), ("window", 0)):
        with pytest.raises(ValueError, match=f"TennisScoreCallback: {key}={bad!r}; expected"):
            TennisScoreCallback(**{key: bad})


def test_opponent_with_other_spaces_is_refused(tmp_path):
    full = TD3("MlpPolicy", make_view("selfplay", "full"), seed=0, **TINY)
    with pytest.raises(ValueError, match=r"observes shape \(48,\).*gives \(24,\)"):
        TennisSelfPlayEnv(opponent=full)
    full.save(tmp_path / "full.zip")
    assert TennisSelfPlayEnv(opponent=str(tmp_path / "full.zip"), obs="full").pool.opponents
    (tmp_path / "broken.zip").write_bytes(b"not a zip")
    with pytest.raises(ValueError, match="broken.zip"):
        FrozenPolicy.load(tmp_path / "broken.zip")


def test_a_policy_file_is_read_without_running_code_from_it(tmp_path):
    from sb3_tennis.evaluate import main as evaluate_main

    model = TD3("MlpPolicy", make_view("selfplay"), seed=0, **TINY)
    model.save(tmp_path / "model.zip")
    obs = np.zeros((3, 24), np.float32)
    for key in ("policy_class", "observation_space", "policy_kwargs"):  # what a policy is built from
        bad = with_item(tmp_path / "model.zip", tmp_path / f"{key}.zip", key, Touch(tmp_path / "pwned"))
        with pytest.raises(ValueError, match=f"{key}: posix.system is not a class a model is made of"):
            FrozenPolicy.load(bad)
        with pytest.raises(SystemExit, match="posix.system is not a class"):
            evaluate_main([str(bad), "--episodes", "1"])
        assert not (tmp_path / "pwned").exists()
    global_pwn = b"cpwn.policies\nPolicy\n."  # a pickle of one global, the class pwn.policies.Policy
    unimported = with_item(tmp_path / "model.zip", tmp_path / "u.zip", "policy_class", global_pwn)
    with pytest.raises(ValueError, match=r"pwn.policies.Policy: its module is not imported"):
        FrozenPolicy.load(unimported)  # refused before its module is imported
    assert "pwn" not in sys.modules
    # the items a policy does not need (schedules, buffer classes) are left unread
    ignored = with_item(tmp_path / "model.zip", tmp_path / "lr.zip", "lr_schedule", Touch(tmp_path / "pwned"))
    policy = FrozenPolicy.load(ignored)
    assert not (tmp_path / "pwned").exists()
    assert np.array_equal(policy(obs), FrozenPolicy.from_model(model)(obs))


class TensorBytes:
    """A pickle as torch pickles a tensor's storage: ``torch.storage._load_from_bytes(b)``, which
    torch reads with ``weights_only=False``; here ``b`` holds a :class:`Touch`."""

    def __init__(self, path):
        self.raw = io.BytesIO()
        th.save(Touch(path), self.raw)

    def __reduce__(self):
        import torch.storage

        return (torch.storage._load_from_bytes, (self.raw.getvalue(),))


def test_a_model_and_its_replay_buffer_load_without_running_code_from_them(tmp_path):
    from stable_baselines3.common.noise import NormalActionNoise
    from stable_baselines3.common.vec_env import VecNormalize

    from sb3_tennis.safeload import load_model, load_replay_buffer, sb3_reads_safely

    noise = NormalActionNoise(np.zeros(2), np.full(2, 0.1))
    model = DDPG("MlpPolicy", make_view("selfplay"), seed=0, action_noise=noise, **TINY)
    model.learn(80)
    model.save(tmp_path / "model.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    loaded = load_model(DDPG, tmp_path / "model.zip", device="cpu")
    load_replay_buffer(loaded, tmp_path / "buffer.pkl")
    obs = np.random.default_rng(0).normal(size=(3, 24)).astype(np.float32)
    act = loaded.predict(obs, deterministic=True)[0]
    assert np.array_equal(act, model.predict(obs, deterministic=True)[0])
    assert loaded.num_timesteps == model.num_timesteps == 80
    assert repr(loaded.action_noise) == repr(model.action_noise)  # SB3's VectorizedActionNoise of two
    assert loaded.train_freq == model.train_freq
    state = loaded.action_space.np_random.bit_generator.state  # a space's generator, as SB3 reads it
    assert state == DDPG.load(tmp_path / "model.zip").action_space.np_random.bit_generator.state
    assert np.array_equal(loaded.replay_buffer.observations, model.replay_buffer.observations)
    assert loaded.replay_buffer.pos == model.replay_buffer.pos
    pwned = tmp_path / "pwned"
    for key in ("action_noise", "_last_obs", "train_freq", "replay_buffer_class", "policy_class"):
        bad = with_item(tmp_path / "model.zip", tmp_path / f"{key}.zip", key, Touch(pwned))
        with pytest.raises(ValueError, match=f"{key}: posix.system is not a class a model is made of"):
            load_model(DDPG, bad, device="cpu")
        assert not pwned.exists()
    tensor = with_item(tmp_path / "model.zip", tmp_path / "t.zip", "_last_obs", TensorBytes(pwned))
    with pytest.raises(
        ValueError, match="_last_obs: torch.storage._load_from_bytes: not a name a model file"
    ):
        load_model(DDPG, tensor, device="cpu")
    (tmp_path / "touch.pkl").write_bytes(pickle.dumps(Touch(pwned)))
    with pytest.raises(ValueError, match=r"replay buffer .*touch.pkl.*: posix.system is not a class"):
        load_replay_buffer(loaded, tmp_path / "touch.pkl")
    (tmp_path / "dict.pkl").write_bytes(pickle.dumps({"observations": []}))
    with pytest.raises(ValueError, match="holds a dict, not a replay buffer"):
        load_replay_buffer(loaded, tmp_path / "dict.pkl")
    assert loaded.replay_buffer.pos == model.replay_buffer.pos  # kept as it was
    # inside sb3_reads_safely (rl_zoo3's commands), SB3's own loads read files so too
    VecNormalize(make_view("selfplay")).save(tmp_path / "vecnormalize.pkl")
    with sb3_reads_safely():
        with pytest.raises(ValueError, match="action_noise: posix.system is not a class"):
            DDPG.load(tmp_path / "action_noise.zip", device="cpu")
        with pytest.raises(ValueError, match=r"replay buffer .*touch.pkl.*: posix.system is not a class"):
            loaded.load_replay_buffer(tmp_path / "touch.pkl")
        with pytest.raises(ValueError, match=r"VecNormalize statistics .*touch.pkl.*: posix.system is not"):
            VecNormalize.load(tmp_path / "touch.pkl", make_view("selfplay"))
        with pytest.raises(ValueError, match="holds a dict, not a replay buffer"):
            loaded.load_replay_buffer(tmp_path / "dict.pkl")
        with pytest.raises(ValueError, match="holds a dict, not VecNormalize statistics"):
            VecNormalize.load(tmp_path / "dict.pkl", make_view("selfplay"))
        stats = VecNormalize.load(tmp_path / "vecnormalize.pkl", make_view("selfplay"))
        assert isinstance(stats, VecNormalize) and stats.obs_rms.mean.shape == (24,)
        assert isinstance(
            DDPG.load(tmp_path / "model.zip", device="cpu").action_noise, type(model.action_noise)
        )
    assert not pwned.exists()
    DDPG.load(tmp_path / "action_noise.zip", device="cpu")  # outside, SB3's own load runs it: a live file
    assert pwned.exists()


def short(text):
    return pickle.SHORT_BINUNICODE + bytes([len(text)]) + text.encode()


def named(module, name):
    """Protocol 4's lookup of ``module``'s ``name``, which may be dotted."""
    return short(module) + short(name) + pickle.STACK_GLOBAL


P4 = pickle.PROTO + b"\x04"
LINEAR = named("torch.nn.modules.linear", "Linear")
RMS = (
    named("stable_baselines3.common.running_mean_std", "RunningMeanStd") + pickle.EMPTY_TUPLE + pickle.NEWOBJ
)
STRUCTURED = pickle.dumps(np.dtype([("a", "<f8")]), protocol=4)  # plain V8, then fields set by BUILD


def test_a_model_with_n_step_returns_loads_without_sb3s_spurious_warning(tmp_path):
    from stable_baselines3.common.buffers import NStepReplayBuffer

    from sb3_tennis.safeload import load_model

    DDPG("MlpPolicy", make_view("selfplay"), seed=0, n_steps=3, gamma=0.9, **TINY).save(tmp_path / "m.zip")
    with pytest.warns(UserWarning, match="`n_steps=3` is ignored because a custom"):
        DDPG.load(tmp_path / "m.zip")  # SB3's own load warns, though the saved buffer computes them
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        loaded = load_model(DDPG, tmp_path / "m.zip", device="cpu")
    assert isinstance(loaded.replay_buffer, NStepReplayBuffer)
    assert (loaded.replay_buffer.n_steps, loaded.replay_buffer.gamma) == (3, 0.9)


@pytest.mark.parametrize(
    "raw, message",
    [
        # os.system reached through a dotted name from an allowed module
        (P4 + named("numpy.random._generator", "np._core._methods.os.system") + short("touch pwned")
         + pickle.TUPLE1 + pickle.REDUCE + pickle.STOP, "_methods.os.system: not a name a model file holds"),
        (P4 + named("numpy", "load") + pickle.STOP, "numpy.load is not a class a model is made of"),
        (P4 + named("rl_zoo3.benchmark", "X") + pickle.STOP, "benchmark.X: its module is not imported"),
        (pickle.dumps(np.array([None], dtype=object), protocol=4), "dtype object: only plain"),  # pointers
        (STRUCTURED, r"dtype \|V8: its state is not a plain dtype's"),
        (P4 + LINEAR + pickle.BININT1 + b"\x02" + pickle.BININT1 + b"\x02" + pickle.TUPLE2 + pickle.REDUCE
         + pickle.STOP, "torch.nn.modules.linear.Linear: a model file names it, never makes one"),
        (P4 + LINEAR + pickle.EMPTY_DICT + short("forward") + pickle.NONE + pickle.SETITEM + pickle.BUILD
         + pickle.STOP, "state for <class 'torch.nn.modules.linear.Linear'>: a file sets none on a class"),
        (P4 + named("torch.export.unflatten", "InterpreterModule") + pickle.STOP,
         "InterpreterModule is not a class a model is made of"),  # an nn.Module outside torch.nn
        # a made object's class changed by slot state, its hooks set, its methods hidden
        (P4 + RMS + pickle.NONE + pickle.EMPTY_DICT + short("__class__") + LINEAR + pickle.SETITEM
         + pickle.TUPLE2 + pickle.BUILD + pickle.STOP, "its state is a tuple, not a dict"),
        (P4 + RMS + pickle.EMPTY_DICT + short("__reduce_ex__") + pickle.NONE + pickle.SETITEM + pickle.BUILD
         + pickle.STOP, "attribute '__reduce_ex__' refused"),
        (P4 + RMS + pickle.EMPTY_DICT + short("update") + pickle.NONE + pickle.SETITEM + pickle.BUILD
         + pickle.STOP, "attribute 'update' would hide its method"),
        (P4 + RMS + pickle.MARK + pickle.NONE + pickle.APPENDS + pickle.STOP, "fills only list, deque"),
        # a made class called (VectorizedActionNoise deep-copies what it is given)
        (P4 + named("stable_baselines3.common.noise", "VectorizedActionNoise") + pickle.NONE
         + pickle.BININT1 + b"\x01" + pickle.TUPLE2 + pickle.REDUCE + pickle.STOP, "ActionNoise: not called"),
        # numpy.ndarray called on the file's bytes as StringDType records: pointers the file chose
        (P4 + named("numpy", "ndarray") + pickle.BININT1 + b"\x01" + pickle.TUPLE1 + short("T")
         + pickle.SHORT_BINBYTES + b"\x10" + b"A" * 16 + pickle.TUPLE3 + pickle.REDUCE + pickle.STOP,
         "numpy.ndarray: a model file names it, never makes one"),
        (P4 + named("numpy", "dtype") + short("T") + pickle.TUPLE1 + pickle.REDUCE + pickle.STOP, "plain"),
        (b"(ipwn\nX\n.", "item"),  # protocol 0's INST: no model file has it
        (b"\x80\x04truncated", "item"),
    ],
)  # fmt: skip
def test_the_model_reader_refuses_what_a_model_file_never_holds(tmp_path, raw, message):
    from sb3_tennis.safeload import load_model

    model = DDPG("MlpPolicy", make_view("selfplay"), seed=0, **TINY)
    model.save(tmp_path / "model.zip")
    bad = with_item(tmp_path / "model.zip", tmp_path / "bad.zip", "item", raw)
    load_model(DDPG, tmp_path / "model.zip", device="cpu")  # the reader's own imports (MODEL_MODULES), once
    before, forward, pi = set(sys.modules), th.nn.Linear.forward, np.pi
    with pytest.raises(ValueError, match=message):
        load_model(DDPG, bad, device="cpu")
    assert set(sys.modules) == before and th.nn.Linear.forward is forward and np.pi == pi
    assert not (tmp_path / "pwned").exists()


def drive_callback(callback, model, infos_per_step):
    callback.init_callback(model)
    callback.on_training_start({}, {})
    results = []
    for infos in infos_per_step:
        callback.update_locals({"infos": infos})
        results.append(callback.on_step())
    callback.on_training_end()
    return results


def test_score_callback_logs_the_max_over_agents_and_stops_when_solved(tmp_path):
    model = DDPG("MlpPolicy", make_view("joint"), **TINY)
    model.set_logger(
        __import__("stable_baselines3.common.logger", fromlist=["configure"]).configure(None, [])
    )
    cb = TennisScoreCallback(window=3, target=0.5, csv_path=tmp_path / "s.csv")
    scripted = [0.1, 0.9, 0.2, 0.6, 0.7, 0.0]  # trailing means: -, -, 0.4, 0.567 -> solved at 4
    steps = [[{}, {"episode_score": s, "episode_returns": np.array([s, -0.01])}] for s in scripted]
    results = drive_callback(cb, model, steps)
    assert results == [True, True, True, False, False, False]
    assert cb.solved_at == 4
    assert model.logger.name_to_value["tennis/score"] == 0.0
    assert model.logger.name_to_value["tennis/solved_at_episode"] == 4
    cols = read_scores(tmp_path / "s.csv")
    assert cols["score"] == scripted and cols["episode"] == [1, 2, 3, 4, 5, 6]
    assert cols["steps"] == [2, 4, 6, 8, 10, 12]  # env steps: 2 courts per step


def test_action_noise_callback_installs_course_noise_and_decays_it():
    env = make_view("shared")
    model = DDPG("MlpPolicy", env, **TINY)
    cb = ActionNoiseCallback(sigma=0.4, theta=0.15, dt=1.0, final_sigma=0.1, decay_steps=100)
    model.learn(200, callback=cb)
    noise = model.action_noise
    assert len(noise.noises) == env.num_envs
    assert noise.noises[0]._dt == 1.0 and noise.noises[0]._theta == 0.15
    assert np.allclose(noise.noises[0]._sigma, 0.1)
    with pytest.raises(ValueError, match="'pink'"):
        ActionNoiseCallback(noise_type="pink")


def test_the_noise_goes_on_over_a_models_later_learn_calls():
    """As SB3 keeps a model's own action_noise: the independent view's phases are learn() calls."""
    env = make_view("shared")
    model = DDPG("MlpPolicy", env, **TINY)
    cb = ActionNoiseCallback(sigma=0.4, theta=0.15, dt=1.0)
    model.learn(30, callback=cb)
    noise = model.action_noise
    state = [n.noise_prev.copy() for n in noise.noises]
    assert any(np.any(s != 0) for s in state)  # mid-episode: the processes have moved off 0
    model.learn(30, callback=cb, reset_num_timesteps=False)
    assert model.action_noise is noise  # the same processes, not fresh ones at 0
    other = DDPG("MlpPolicy", make_view("shared"), **TINY)
    other.learn(10, callback=cb)  # the callback on another model: processes of its own
    assert other.action_noise is not noise and model.action_noise is noise


def test_parse_expression_is_safe():
    assert parse_expression("dict(net_arch=[256, 128], activation_fn=nn.Tanh)") == {
        "net_arch": [256, 128],
        "activation_fn": th.nn.Tanh,
    }
    assert parse_expression("dict(net_arch=dict(pi=[64], qf=[400, 300]))")["net_arch"]["qf"] == [400, 300]
    assert parse_expression("dict(a=-1.5, b=[-2])") == {"a": -1.5, "b": [-2]}
    for bad in ["__import__('os').system('true')", "dict(a=open('x'))", "nn.Module", "[1, 2", "{**a}"]:
        with pytest.raises(ValueError, match="cannot"):
            parse_expression(bad)
    with pytest.raises(ValueError, match="cannot negate 'a' .*: not a number"):
        parse_expression("dict(net_arch=-'a')")
    with pytest.raises(ValueError, match="dict\\(\\) takes name=value keywords only"):
        parse_expression("dict(net_arch=[64], **{'x': 1})")


def test_resolve_rejects_unknown_keys_and_reads_schedules():
    with pytest.raises(
        ValueError, match=r"unknown hyperparameter\(s\) \['learning_rat'\].*accepted: .*learning_rate"
    ):
        resolve({"learning_rat": 1e-3}, TD3)
    hp = resolve(
        {
            "learning_rate": "lin_0.002",
            "noise_type": "normal",
            "noise_std": 0.3,
            "n_timesteps": 1e5,
            "train_freq": [1, "episode"],
        },
        TD3,
    )
    assert hp.algo_kwargs["learning_rate"](0.5) == pytest.approx(0.001)
    assert hp.algo_kwargs["train_freq"] == (1, "episode") and hp.n_timesteps == 100_000
    assert np.allclose(hp.algo_kwargs["action_noise"]._sigma, 0.3)


@pytest.mark.parametrize("algo", ["ddpg", "td3", "maddpg", "crossq", "tqc"])
def test_every_zoo_entry_resolves(algo):
    entries = yaml.safe_load(zoo_config_path(algo).read_text())
    if algo != "maddpg":
        assert set(ENV_IDS.values()) <= set(entries)
    for name in entries:
        resolve(read_entry(zoo_config_path(algo), name)[1], algorithms()[algo])


def tiny_config(tmp_path, file="tiny.yml", **extra):
    entry = {
        "learning_starts": 50,
        "batch_size": 32,
        "buffer_size": 5000,
        "gradient_steps": 1,
        "policy_kwargs": "dict(net_arch=[16])",
        **extra,
    }
    path = tmp_path / file
    path.write_text(yaml.safe_dump({"tiny": entry}))
    return f"{path}:tiny"


@pytest.mark.parametrize(
    "view",
    ["shared", *(pytest.param(v, marks=pytest.mark.slow) for v in ("selfplay", "independent", "joint"))],
)
def test_training_command_writes_every_file_and_resumes(tmp_path, view):
    out = tmp_path / "run"
    phases = {"phase_steps": 100} if view == "independent" else {}
    setup = Setup(view=view, algo="td3", config=tiny_config(tmp_path), total_timesteps=400, **phases)
    summary = train(setup, out, progress_bar=False, verbose=0)
    models = ["model_player_0.zip", "model_player_1.zip"] if view == "independent" else ["model.zip"]
    for name in [*models, "scores.csv", "scores.png", "run.yml", "checkpoint/state.json"]:
        assert (out / name).is_file(), name
    assert any((out / "tb").rglob("events.out.tfevents*"))
    cols = read_scores(out / "scores.csv")
    assert cols["episode"] == list(range(1, summary["episodes"] + 1))
    assert summary["timesteps"] >= 400
    assert json.loads((out / "summary.json").read_text()) == summary
    assert summary["machine"] == machine() and "torch" in summary["machine"]  # where it was measured
    state = json.loads((out / "checkpoint/state.json").read_text())
    resumed = train(Setup(total_timesteps=800), resume=out, progress_bar=False, verbose=0)
    assert resumed["timesteps"] >= 800 and resumed["episodes"] > summary["episodes"]
    assert resumed["env_steps"] > state["env_steps"]
    cols = read_scores(out / "scores.csv")
    assert cols["episode"] == list(range(1, resumed["episodes"] + 1))
    assert cols["steps"] == sorted(cols["steps"])  # the step count continues


@pytest.mark.slow
def test_the_independent_learners_draw_from_seeds_of_their_own(tmp_path):
    """Learner i's model and courts are seeded seed + 1000 i: the learners of a run, and those of
    neighbouring seeds, share no seed (SB3 seeds a model's env again with the model's seed)."""
    config = tiny_config(tmp_path, n_envs=2)
    setup = Setup("independent", "ddpg", config=config, seed=7, total_timesteps=200, phase_steps=100)
    train(setup, tmp_path / "run", progress_bar=False, verbose=0)
    seeds = []
    for i in range(2):
        with zipfile.ZipFile(tmp_path / "run" / f"model_player_{i}.zip") as z:
            seeds.append(json.loads(z.read("data"))["seed"])
    assert seeds == [7, 1007]


@pytest.mark.slow
@pytest.mark.parametrize("view", ["shared", "selfplay"])
def test_a_resumed_run_is_deterministic_from_its_checkpoint(tmp_path, view):
    setup = Setup(view=view, algo="ddpg", config=tiny_config(tmp_path), total_timesteps=400)
    train(setup, tmp_path / "a", progress_bar=False, verbose=0)
    shutil.copytree(tmp_path / "a", tmp_path / "b")
    for name in "ab":
        train(Setup(total_timesteps=1200), resume=tmp_path / name, progress_bar=False, verbose=0)
    a, b = (read_scores(tmp_path / name / "scores.csv") for name in "ab")
    assert len(a["episode"]) > 20 and a["steps"] == b["steps"] and a["score"] == b["score"]


def test_training_command_refuses_bad_input_before_training(tmp_path):
    for setup, match in [
        (Setup(view="central"), r"unknown view 'central'.*'shared'"),
        (Setup(algo="ppo2"), r"unknown algo 'ppo2'.*'ddpg'"),
        (Setup(algo="maddpg", view="shared"), r"maddpg trains on the joint view"),
        (Setup(obs="global"), r"unknown obs 'global'"),
        (Setup(config=tiny_config(tmp_path, "bad.yml", learning_rat=1.0)), r"\['learning_rat'\]"),
        (Setup(config=f"{tmp_path}/nope.yml"), r"nope.yml.*does not exist"),
        (Setup(config=tiny_config(tmp_path).replace(":tiny", ":other")), r"no entry 'other'.*\['tiny'\]"),
    ]:
        with pytest.raises(ValueError, match=match):
            train(setup, tmp_path / "run", progress_bar=False)
        assert not (tmp_path / "run" / "scores.csv").exists()
    with pytest.raises(ValueError, match="holds no run"):
        train(Setup(), resume=tmp_path, progress_bar=False)


@pytest.mark.parametrize("view", ["shared", "joint", "independent"])
def test_evaluate_plays_the_trained_policies(tmp_path, view):
    from sb3_tennis.evaluate import dict_policy, evaluate, load_court_policy, main
    from sb3_tennis.score import episode_score
    from sb3_tennis.tennis import AGENTS, TennisParallelEnv

    out = tmp_path / "run"
    phases = {"phase_steps": 100} if view == "independent" else {}
    train(Setup(view=view, algo="ddpg", config=tiny_config(tmp_path), total_timesteps=300, **phases),
          out, progress_bar=False, verbose=0)  # fmt: skip
    policy = load_court_policy(out)
    scores = evaluate(policy, episodes=3, seed=40)
    by_hand = []
    for i in range(3):  # the same episodes, one at a time, through the PettingZoo env
        env, act = TennisParallelEnv(), dict_policy(policy)
        obs, _ = env.reset(seed=40 + i)
        returns = np.zeros(2)
        while env.agents:
            obs, rewards, *_ = env.step(act(obs))
            returns += [rewards[a] for a in AGENTS]
        by_hand.append(episode_score(returns))
    assert scores == pytest.approx(by_hand)
    if view == "joint":
        main(
            [
                str(out / "model.zip"),
                "--episodes",
                "2",
                "--video",
                str(tmp_path / "m.gif"),
                "--video-steps",
                "5",
            ]
        )
        assert (tmp_path / "m.gif").stat().st_size > 0
    with pytest.raises(ValueError, match="holds no run"):
        load_court_policy(tmp_path)


FUNCTION = "is a function, not a subclass of"
UNTRUSTED = "is not in a package a config may import from: sb3_tennis, stable_baselines3"
POPEN = [{"subprocess.Popen": {"args": ["touch", "pwned"]}}]
SET_SEED = "stable_baselines3.common.utils.set_random_seed"


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("callback", [{"os.system": {"command": "touch pwned"}}], f"'os.system' {UNTRUSTED}"),
        ("callback", "builtins.print", f"'builtins.print' {UNTRUSTED}"),
        ("callback", "pwn.Callback", f"'pwn.Callback' {UNTRUSTED}"),  # pwn.py is never imported
        ("callback", "rl_zoo3.benchmark.X", "'rl_zoo3.benchmark.X' is a command of its package"),  # never run
        ("callback", SET_SEED, f"{FUNCTION} stable_baselines3's BaseCallback"),
        ("callback", ["sb3_tennis.callbacks.CSV_FIELDS"], "'sb3_tennis.callbacks.CSV_FIELDS' is a tuple"),
        ("env_wrapper", POPEN, f"'subprocess.Popen' {UNTRUSTED}"),
        ("env_wrapper", "sb3_tennis.callbacks.TennisScoreCallback", "the class TennisScoreCallback, not"),
        ("replay_buffer_class", SET_SEED, f"{FUNCTION} stable_baselines3's ReplayBuffer"),
        ("replay_buffer_class", 5, "5 is not a class name"),
        (
            "callback",
            [{"sb3_tennis.callbacks.ActionNoiseCallback": 5}],
            "the arguments of .* a mapping, got 5",
        ),
    ],
)
def test_configs_name_classes_of_the_right_kind_only(tmp_path, monkeypatch, key, value, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "pwn.py").write_text("open('pwned', 'w').close()\nclass Callback: pass\n")
    monkeypatch.syspath_prepend(str(tmp_path))  # importable: only the config's rule keeps it out
    message = f"{key}: .*{message}"
    with pytest.raises(ValueError, match=message):
        resolve({key: value}, DDPG)
    config = tiny_config(tmp_path, **{key: value})
    with pytest.raises(SystemExit, match=message):  # through the training command: nothing trains
        train_main(["--view", "joint", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "pwned").exists() and not (tmp_path / "run").exists()


RUNS_A_COMMAND = {"parse_args", "parse_known_args", "system", "popen", "call", "check_call", "check_output",
                  "getoutput", "run", "Popen", "main", "Fire", "urlopen", "urlretrieve", "download_from_hub",
                  "hf_hub_download", "snapshot_download", "execl", "execv", "execve", "execvp"}  # fmt: skip


def top_level_calls(body: list) -> set[str]:
    """The names a module's import calls: every call outside function bodies and the module's
    ``__main__`` guard (class bodies, decorators, defaults and bases run at import), each by the
    name it is called with and, for an imported alias, the name it was imported as."""
    import ast

    aliases = {}  # from subprocess import run as sh: sh() is a call of run
    calls = set()
    for node in body:
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            aliases.update({a.asname: a.name for a in node.names if a.asname})
        elif (
            isinstance(node, ast.If) and ast.unparse(node.test).replace("'", '"') == '__name__ == "__main__"'
        ):
            calls |= top_level_calls(node.orelse)
        elif isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            heads = [*node.decorator_list, *node.args.defaults, *node.args.kw_defaults]
            calls |= {ast.unparse(n.func) for h in heads if h for n in ast.walk(h) if isinstance(n, ast.Call)}
        elif isinstance(node, ast.ClassDef):
            heads = [*node.decorator_list, *node.bases, *node.keywords]
            calls |= {ast.unparse(n.func) for h in heads for n in ast.walk(h) if isinstance(n, ast.Call)}
            calls |= top_level_calls(node.body)
        else:
            blocks = [
                getattr(node, k)
                for k in ("body", "orelse", "finalbody")
                if isinstance(getattr(node, k, None), list)
            ]
            blocks += [handler.body for handler in getattr(node, "handlers", [])]
            heads = [node] if not blocks else [getattr(node, k, None) for k in ("test", "iter", "subject")]
            heads += [item.context_expr for item in getattr(node, "items", [])]
            heads += [handler.type for handler in getattr(node, "handlers", [])]
            heads += [case.guard for case in getattr(node, "cases", [])]
            calls |= {ast.unparse(n.func) for h in heads if h for n in ast.walk(h) if isinstance(n, ast.Call)}
            blocks += [case.body for case in getattr(node, "cases", [])]
            for block in blocks:
                calls |= top_level_calls(block)
    return calls | {aliases[c] for c in calls if c in aliases}


def test_every_module_of_the_trusted_packages_that_runs_a_command_on_import_is_never_imported():
    """COMMAND_MODULES is checked against the installed packages (and ``benchmarks/``): a module
    whose import parses the program's arguments, starts a process or downloads is in it, and so
    refused by ``distrust``."""
    import ast
    import importlib.util
    from pathlib import Path

    from sb3_tennis.config import COMMAND_MODULES, PROJECT_ROOT, TRUSTED_PACKAGES

    source = """
import x
from subprocess import run as sh
if __name__ == '__main__':
    main()
def f(a=p.parse_args()):
    run()
with open(a):
    g()
class A(make()):
    args = p.parse_known_args()
    def m(self):
        sh()
try:
    pass
except h():
    sh()
"""
    expected = {"open", "g", "p.parse_args", "make", "p.parse_known_args", "h", "sh", "run"}
    assert top_level_calls(ast.parse(source).body) == expected
    roots = [Path(importlib.util.find_spec(package).origin).parent for package in TRUSTED_PACKAGES]
    commands = set()
    for root in [*roots, PROJECT_ROOT / "benchmarks"]:
        for file in root.rglob("*.py"):
            calls = top_level_calls(ast.parse(file.read_text(encoding="utf-8")).body)
            if any(call.rpartition(".")[2] in RUNS_A_COMMAND for call in calls):
                commands.add(".".join(file.relative_to(root.parent).with_suffix("").parts))
    assert commands == set(COMMAND_MODULES)  # rl_zoo3.benchmark today; a new one fails here


def test_an_env_wrapper_with_bad_arguments_is_named_before_anything_is_written(tmp_path):
    wrapper = [{"gymnasium.wrappers.TimeLimit": {"max_steps": 50}}]  # its argument: max_episode_steps
    config = tiny_config(tmp_path, env_wrapper=wrapper)
    message = r"error: env_wrapper \w*TimeLimit with \{'max_steps': 50\}: .*unexpected keyword .*'max_steps'"
    with pytest.raises(SystemExit, match=message):
        train_main(["--view", "joint", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "callback, message",
    [
        ({"ActionNoiseCallback": {"final_sigma": 0.0, "decay_steps": 0}}, "decay_steps=0; expected a whole"),
        (
            {"ActionNoiseCallback": {"sigma": "abc"}},
            "ActionNoiseCallback: sigma='abc'; expected a number >= 0",
        ),
        ({"ActionNoiseCallback": {"dt": -1}}, "dt=-1; expected a number > 0"),
        ({"UpdatesPerEpisodeCallback": {"updates": "x"}}, "UpdatesPerEpisodeCallback: updates='x'; expected"),
        ({"GradientStepsCallback": {"schedule": {0: "a"}}}, "schedule=\\{0: 'a'\\}: expected"),
        ({"GradientStepsCallback": {"schedule": 4}}, "schedule=4: expected"),
    ],
)
def test_bad_callback_arguments_are_refused_before_the_run_folder_is_written(tmp_path, callback, message):
    ((name, kwargs),) = callback.items()
    config = tiny_config(tmp_path, callback=[{f"sb3_tennis.callbacks.{name}": kwargs}])
    with pytest.raises(SystemExit, match=message):
        train_main(["--view", "shared", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


def test_the_projects_benchmarks_are_trusted_and_another_benchmarks_package_is_not(tmp_path, monkeypatch):
    from sb3_tennis.config import import_class

    assert import_class("benchmarks.matrix.StopAtEpisode", "callback").__name__ == "StopAtEpisode"
    (tmp_path / "benchmarks").mkdir()
    (tmp_path / "benchmarks" / "__init__.py").write_text(f"open({str(tmp_path / 'pwned')!r}, 'w').close()\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    for name in [m for m in sys.modules if m.partition(".")[0] == "benchmarks"]:
        monkeypatch.delitem(sys.modules, name)  # not imported yet: the other package comes first
    with pytest.raises(ValueError, match=f"'benchmarks.x.Y' would import 'benchmarks' from {tmp_path}"):
        import_class("benchmarks.x.Y", "callback")
    assert not (tmp_path / "pwned").exists()


def test_a_folder_named_like_a_trusted_package_in_the_working_folder_is_not_imported(tmp_path, monkeypatch):
    from sb3_tennis.config import distrust, import_class

    (tmp_path / "rl_zoo3").mkdir()
    (tmp_path / "rl_zoo3" / "__init__.py").write_text(f"open({str(tmp_path / 'pwned')!r}, 'w').close()\n")
    for name in [m for m in sys.modules if m.partition(".")[0] == "rl_zoo3"]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.chdir(tmp_path)
    assert distrust("rl_zoo3.callbacks") is None  # the installed one, while the folder is not on the path
    monkeypatch.syspath_prepend(str(tmp_path))  # what python -m does with the working folder
    with pytest.raises(ValueError, match=f"'rl_zoo3.callbacks.X' would import 'rl_zoo3' from {tmp_path}"):
        import_class("rl_zoo3.callbacks.X", "callback")
    assert not (tmp_path / "pwned").exists()


def test_classes_of_the_right_kind_are_accepted():
    from stable_baselines3.common.buffers import ReplayBuffer

    hp = resolve(
        {
            "callback": ["sb3_tennis.wrappers.selfplay.SelfPlayCallback"],
            "env_wrapper": [{"gymnasium.wrappers.ClipAction": None}],
            "replay_buffer_class": "stable_baselines3.common.buffers.ReplayBuffer",
        },
        TD3,
    )
    assert hp.callbacks == [(SelfPlayCallback, {})] and hp.algo_kwargs["replay_buffer_class"] is ReplayBuffer
    assert hp.env_wrappers[0][0].__name__ == "ClipAction"


@pytest.mark.parametrize(
    "key, value, message",
    [
        ("batch_size", "big", "'big' is not an integer >= 1"),
        ("noise_type", "abnormal", "'abnormal' is not 'normal' or 'ornstein-uhlenbeck'"),
        ("noise_type", "ornstein-uhlenbeck ", "'ornstein-uhlenbeck ' is not 'normal' or 'ornstein"),
        ("batch_size", 32.5, "32.5 is not an integer >= 1"),
        ("batch_size", 0, "0 is not an integer >= 1"),
        ("batch_size", True, "True is not an integer >= 1"),
        ("gamma", "0.99", r"'0.99' is not a number in \[0, 1\]"),
        ("gamma", 5, r"5 is not a number in \[0, 1\]"),
        ("learning_rate", "lin_abc", r"'lin_abc' is not a number > 0 or 'lin_<number > 0>'"),
        ("learning_rate", -0.1, "-0.1 is not a number > 0"),
        ("tau", 0, r"0 is not a number in \(0, 1\]"),
        ("buffer_size", 1e6, "1000000.0 is not an integer >= 1"),
        ("train_freq", [1, "epoch"], r"\[1, 'epoch'\] is not an integer >= 1 or \[n, 'step' \| 'episode'\]"),
        ("gradient_steps", 0, r"0 is not an integer >= 1, or -1"),
        ("n_timesteps", "2e6", "'2e6' is not a whole number >= 1"),
        ("n_envs", 0, "0 is not an integer >= 1"),
        ("env_kwargs", 5, "5 is not a mapping"),
        ("policy", "LstmPolicy", r"'LstmPolicy' is not a policy of TD3; expected one of \['MlpPolicy'"),
        ("policy_kwargs", "dict(net_arch=[-5])", r"net_arch \[-5\] is not a list of layer sizes"),
        ("policy_kwargs", {"net_arch": [64, "x"]}, r"net_arch \[64, 'x'\] is not a list of layer sizes"),
        ("policy_kwargs", "dict(net_arch=dict(pi=[64], qf=[0]))", r"net_arch \{'pi': \[64\], 'qf': \[0\]\}"),
        ("policy_kwargs", {"activation_fn": "nn.ReLU"}, r"activation_fn 'nn.ReLU' is not a torch activation"),
        ("policy_kwargs", "[64, 64]", r"'\[64, 64\]' is not a mapping"),
        ("policy_kwargs", "dict(a=os)", r"cannot evaluate 'os'"),
    ],
)  # fmt: skip
def test_config_values_of_the_wrong_type_or_range_are_refused_naming_the_key(tmp_path, key, value, message):
    message = f"{key}: {message}"
    with pytest.raises(ValueError, match=message):
        resolve({key: value}, TD3)
    with pytest.raises(ValueError, match=message):  # before training: no run folder
        train(Setup(view="joint", algo="td3", config=tiny_config(tmp_path, **{key: value})), tmp_path / "run")
    assert not (tmp_path / "run").exists()


def test_noise_type_and_noise_std_go_together():
    with pytest.raises(ValueError, match="noise_type 'normal' needs noise_std"):
        resolve({"noise_type": "normal"}, TD3)
    with pytest.raises(ValueError, match=r"noise_std 0.3 needs noise_type \(its kind: 'normal' or 'ornstein"):
        resolve({"noise_std": 0.3}, TD3)
    noise = resolve({"noise_type": "ornstein-uhlenbeck", "noise_std": 0.3}, TD3).algo_kwargs["action_noise"]
    assert type(noise).__name__ == "OrnsteinUhlenbeckActionNoise" and noise._sigma.tolist() == [0.3, 0.3]


def test_an_entry_that_is_not_a_mapping_is_refused(tmp_path):
    path = tmp_path / "c.yml"
    path.write_text("key: 5\n")
    with pytest.raises(
        ValueError,
        match=r"entry 'key' of config file .*c.yml' must map hyperparameter names to values, got 5",
    ):
        read_entry(f"{path}:key")


def test_evaluate_refuses_bad_arguments_before_playing(tmp_path, monkeypatch):
    from sb3_tennis import evaluate

    out = tmp_path / "run"
    train(Setup(view="joint", algo="ddpg", config=tiny_config(tmp_path), total_timesteps=100), out,
          progress_bar=False, verbose=0)  # fmt: skip
    monkeypatch.setattr(evaluate, "load_court_policy", lambda *a: pytest.fail("loaded before the check"))
    with pytest.raises(SystemExit, match=r"--episodes 0: expected an integer >= 1"):
        evaluate.main([str(out), "--episodes", "0"])
    with pytest.raises(SystemExit, match=r"--seed -1: expected an integer from 0 to 4294967196 \(court i"):
        evaluate.main([str(out), "--seed", "-1"])
    with pytest.raises(SystemExit, match=r"--seed 4294967290: expected an integer from 0 to 4294967286"):
        evaluate.main([str(out), "--seed", "4294967290", "--episodes", "10"])  # court 9 past NumPy's seeds
    monkeypatch.undo()
    assert len(evaluate.evaluate(evaluate.load_court_policy(out), 2, 2**32 - 2)) == 2  # the last seeds work
    monkeypatch.setattr(evaluate, "evaluate", lambda *a, **k: pytest.fail("evaluated before the check"))
    with pytest.raises(SystemExit, match=r"--video 'x.mp4' must end in .gif"):
        evaluate.main([str(out), "--video", "x.mp4"])
    with pytest.raises(SystemExit, match=r"--video-steps 0: expected an integer >= 1"):
        evaluate.main([str(out), "--video", "m.gif", "--video-steps", "0"])
    with pytest.raises(SystemExit, match=r"--video-steps needs --video"):
        evaluate.main([str(out), "--video-steps", "5"])
    (tmp_path / "mine.gif").write_bytes(b"the user's")
    with pytest.raises(
        SystemExit, match=r"--video: '.*mine.gif' exists; give another --video, or --overwrite"
    ):
        evaluate.main([str(out), "--video", str(tmp_path / "mine.gif")])
    assert (tmp_path / "mine.gif").read_bytes() == b"the user's"
    (tmp_path / "file").write_text("")
    with pytest.raises(
        SystemExit, match=r"--video '.*file/m.gif': '.*file' is not a folder this process can"
    ):
        evaluate.main([str(out), "--video", str(tmp_path / "file" / "m.gif")])


def test_evaluate_counts_the_actions_at_their_bounds():
    """A saturated actor (every action at -1 or +1) shows 1.0; racket B at the bounds and racket A
    inside them half that; a jump of 0.98 is not at its bound."""
    from sb3_tennis import evaluate

    def constant(a, b):
        return lambda obs: np.broadcast_to(np.float32([a, b]), (*obs.shape[:2], 2)).copy()

    for actions, shares in (([1.0, -1.0], (1.0, 1.0)), ([-1.0, 0.98], (1.0, 0.0))):
        policy = evaluate.ActionsAtBounds(constant(*actions))
        assert len(evaluate.evaluate(policy, episodes=3)) == 3
        assert policy.shares() == dict(zip(("move", "jump"), shares))
    inside = np.float32([[0.3, -0.2], [1.0, -1.0]])  # racket A inside the bounds, racket B at them
    policy = evaluate.ActionsAtBounds(lambda obs: np.broadcast_to(inside, (*obs.shape[:2], 2)).copy())
    evaluate.evaluate(policy, episodes=2)
    assert policy.shares() == {"move": 0.5, "jump": 0.5}


def test_evaluate_in_python_plays_the_episodes_of_the_command(tmp_path, capsys):
    """evaluate()'s defaults are the command's (100 episodes, seed 12345): the same numbers."""
    from sb3_tennis import evaluate

    out = tmp_path / "run"
    train(Setup(view="joint", algo="ddpg", config=tiny_config(tmp_path), total_timesteps=100), out,
          progress_bar=False, verbose=0)  # fmt: skip
    scores = evaluate.evaluate(evaluate.load_court_policy(out))
    evaluate.main([str(out)])
    printed = json.loads(capsys.readouterr().out)
    assert printed["episodes"] == len(scores) == 100
    assert printed["mean_score"] == round(float(np.mean(scores)), 4) and printed["max"] == round(
        max(scores), 4
    )
    assert set(printed["actions_at_bound"]) == {"move", "jump"}
    assert all(0 <= share <= 1 for share in printed["actions_at_bound"].values())


def test_evaluate_and_the_video_rebuild_the_court_of_the_run(tmp_path, monkeypatch):
    """A run trained on another court is evaluated and filmed on that court, not on the default one."""
    from sb3_tennis import core, evaluate, video
    from sb3_tennis.core import CourtSettings
    from sb3_tennis.run import Run

    out = tmp_path / "run"
    config = tiny_config(tmp_path, env_kwargs={"observe_ball_velocity": True, "max_cycles": 300})
    setup = Setup(view="joint", algo="ddpg", config=config, total_timesteps=200)
    train(setup, out, progress_bar=False, verbose=0)
    court = CourtSettings(max_cycles=300, observe_ball_velocity=True)
    assert Run(out).read()["court"] == {"max_cycles": 300, "observe_ball_velocity": True}
    policy = evaluate.load_court_policy(out)
    assert policy.court == court
    generation = Run(out).checkpoint_state()["folder"]  # the run's model files too: their folder's court
    for model in (out / "model.zip", out / "checkpoint" / generation / "model.zip"):
        assert evaluate.load_court_policy(model).court == court
    (tmp_path / "alone").mkdir()
    (tmp_path / "alone" / "model.zip").write_bytes((out / "model.zip").read_bytes())
    assert evaluate.load_court_policy(tmp_path / "alone" / "model.zip").court == CourtSettings()

    built = []

    class Recorded(core.TennisCourts):
        def __init__(self, *args, **kwargs):
            super().__init__(*args, **kwargs)
            built.append(self)

    monkeypatch.setattr(core, "TennisCourts", Recorded)
    lengths = []
    step = Recorded.step

    def recording_step(self, actions):
        obs, rewards, terminated, truncated = step(self, actions)
        lengths.extend(self.final_steps[terminated | truncated].tolist())
        assert (self.final_steps[truncated] == 300).all()  # a time-out on step 300, not 1001
        return obs, rewards, terminated, truncated

    monkeypatch.setattr(Recorded, "step", recording_step)
    evaluate.evaluate(policy, episodes=4, seed=3)
    (played,) = built
    assert (played.n_courts, played.max_cycles, played.observe_ball_velocity) == (4, 300, True)
    assert len(lengths) >= 4 and max(lengths) <= 300  # every evaluation episode ends by step 300

    films = []
    real = video.TennisParallelEnv
    monkeypatch.setattr(video, "TennisParallelEnv", lambda **kwargs: films.append(kwargs) or real(**kwargs))
    video.record_match(tmp_path / "match.gif", evaluate.dict_policy(policy), seed=3, max_steps=5)
    assert films == [{"render_mode": "rgb_array", "max_cycles": 300, "observe_ball_velocity": True}]
    assert evaluate.evaluate(lambda obs: np.zeros((len(obs), 2, 2), np.float32), 2, 3) != []  # default court


def test_crossplay_refuses_runs_of_different_courts():
    from sb3_tennis.core import CourtSettings
    from sb3_tennis.crossplay import crossplay

    def player(court):
        def act(obs):
            return np.zeros((obs.shape[0], 2, 2), np.float32)

        act.court = court
        return act

    with pytest.raises(ValueError, match="trained on different courts"):
        crossplay({"a": player(CourtSettings()), "b": player(CourtSettings(max_cycles=300))}, episodes=1)
    result = crossplay({"a": player(CourtSettings(max_cycles=5)), "b": player(None)}, episodes=1)
    assert result.scores.shape[:2] == (2, 2)


def test_a_selfplay_callback_off_the_selfplay_view_is_refused(tmp_path):
    config = tiny_config(
        tmp_path, callback=[{"sb3_tennis.wrappers.selfplay.SelfPlayCallback": {"every": 300}}]
    )
    with pytest.raises(
        SystemExit, match="SelfPlayCallback plays the self-play view's opponents; the shared view"
    ):
        train_main(["--view", "shared", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()  # refused before the run folder
    model = TD3("MlpPolicy", make_view("joint", "local"), seed=0, **TINY)  # in Python: at learn's start
    with pytest.raises(ValueError, match="SelfPlayCallback needs the self-play view"):
        model.learn(10, callback=SelfPlayCallback(every=5))
    assert model.num_timesteps == 0


def test_a_budget_per_episode_with_train_freq_in_episodes_is_refused_before_the_run_folder(tmp_path):
    config = tiny_config(
        tmp_path,
        train_freq=[1, "episode"],
        callback=[{"sb3_tennis.callbacks.UpdatesPerEpisodeCallback": {"updates": 50}}],
    )
    with pytest.raises(SystemExit, match=r"needs train_freq in steps; the entry has \(1, 'episode'\)"):
        train_main(["--view", "shared", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


def test_train_freq_in_episodes_on_more_than_one_env_is_refused_before_the_run_folder(tmp_path):
    config = tiny_config(tmp_path, train_freq=[1, "episode"])
    with pytest.raises(SystemExit, match=r"train_freq \[1, 'episode'\]: .* the shared view runs 2 rows"):
        train_main(["--view", "shared", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


@pytest.mark.parametrize(
    "key, value, by",
    [("seed", 3, "--seed"), ("device", "cuda", "cpu"), ("verbose", 2, "command"),
     ("tensorboard_log", "tb", "tb/"), ("action_noise", 0.1, "noise_type and noise_std")],
)  # fmt: skip
def test_arguments_the_command_sets_are_refused_in_an_entry_before_the_run_folder(tmp_path, key, value, by):
    config = tiny_config(tmp_path, **{key: value})
    with pytest.raises(SystemExit, match=f"{key}: not a key of an entry; it is set by .*{by}"):
        train_main(["--view", "joint", "--config", config, "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()


def test_a_config_that_is_not_yaml_is_refused_naming_the_file(tmp_path):
    path = tmp_path / "c.yml"
    path.write_text("tiny:\n  batch_size: [1\n")
    with pytest.raises(SystemExit, match=r"config file .*c.yml' is not valid YAML"):
        train_main(["--view", "joint", "--config", f"{path}:tiny", "--out", str(tmp_path / "run")])
    assert not (tmp_path / "run").exists()
