"""The single-agent views agree with the environment, row by row."""

import inspect

import gymnasium as gym
import numpy as np
import pytest
from stable_baselines3.common.env_checker import check_env
from stable_baselines3.common.env_util import make_vec_env

import sb3_tennis  # noqa: F401  (registers the Gymnasium views)
from sb3_tennis.tennis import AGENTS, TennisParallelEnv
from sb3_tennis.wrappers import (
    OpponentPool,
    TennisJointEnv,
    TennisSelfPlayEnv,
    TennisSharedVecEnv,
    full_observations,
)
from sb3_tennis.wrappers.common import MIRROR_SIGNS


def env_obs(obs):
    return np.stack([obs[a] for a in AGENTS])


def test_shared_rows_agree_with_the_env_across_auto_resets():
    n, seed = 3, 7
    vec = TennisSharedVecEnv(n)
    vec.seed(seed)
    rows = vec.reset()
    singles = [TennisParallelEnv() for _ in range(n)]
    obs = [env_obs(e.reset(seed=seed + i)[0]) for i, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    episodes = 0
    for _ in range(200):
        for i in range(n):
            assert np.array_equal(rows[2 * i : 2 * i + 2], obs[i])
        actions = rng.uniform(-1, 1, (2 * n, 2)).astype(np.float32)
        rows, rewards, dones, infos = vec.step(actions)
        for i, e in enumerate(singles):
            o, r, te, tr, _ = e.step({a: actions[2 * i + k] for k, a in enumerate(AGENTS)})
            assert np.array_equal(rewards[2 * i : 2 * i + 2], np.float32([r[a] for a in AGENTS]))
            done = te["player_0"] or tr["player_0"]
            assert dones[2 * i] == dones[2 * i + 1] == done
            if done:
                episodes += 1
                for k in (0, 1):
                    assert np.array_equal(infos[2 * i + k]["terminal_observation"], env_obs(o)[k])
                assert infos[2 * i]["episode_score"] == max(e.core.final_returns[0])
                assert "episode_score" not in infos[2 * i + 1]  # one court, one episode
                o = e.reset()[0]
            obs[i] = env_obs(o)
    assert episodes > 2 * n


def test_full_observations_express_the_other_racket_in_my_frame():
    env = TennisParallelEnv()
    obs = env_obs(env.reset(seed=0)[0])
    full = full_observations(obs)
    assert full.shape == (2, 48)
    x_b, x_a = env.core.racket(0)[0], env.core.racket(1)[0]
    # Newest frame of the other racket, slot 0: its x in my frame (m = -1 for B, +1 for A).
    assert full[0, 24 + 16] == -x_a and full[1, 24 + 16] == x_b
    assert np.array_equal(full[0, 24:], obs[1] * MIRROR_SIGNS)
    vec = TennisSharedVecEnv(1, obs="full")
    vec.seed(0)
    assert np.array_equal(vec.reset(), full)


@pytest.mark.parametrize("max_cycles", [3])
def test_truncation_survives_every_view(max_cycles):
    vec = TennisSharedVecEnv(2, max_cycles=max_cycles)
    vec.reset()
    for _step in range(max_cycles):
        _, _, dones, infos = vec.step(np.zeros((4, 2)))
    assert dones.all() and all(info["TimeLimit.truncated"] for info in infos)
    for env_id in ("sb3_tennis/TennisJoint-v0", "sb3_tennis/TennisSelfPlay-v0"):
        vec = make_vec_env(env_id, n_envs=2, env_kwargs={"max_cycles": max_cycles})
        vec.reset()
        action = np.zeros((2, *vec.action_space.shape))
        for _ in range(max_cycles):
            _, _, dones, infos = vec.step(action)
        assert dones.all() and all(info["TimeLimit.truncated"] for info in infos), env_id
        assert all("episode_score" in info for info in infos)
    # And a real termination is not a time-out.
    vec = TennisSharedVecEnv(1)
    vec.reset()
    vec.courts.bodies[0, 0:4] = (3.0, -2.7, 0.0, -5.0)
    _, _, dones, infos = vec.step(np.zeros((2, 2)))
    assert dones.all() and not infos[0]["TimeLimit.truncated"]


def test_joint_view_agrees_with_the_env():
    joint, env = TennisJointEnv(), TennisParallelEnv()
    obs_j, _ = joint.reset(seed=3)
    obs_e = env_obs(env.reset(seed=3)[0])
    assert joint.observation_space.shape == (48,) and joint.action_space.shape == (4,)
    rng = np.random.default_rng(1)
    while True:
        assert np.array_equal(obs_j, obs_e.reshape(-1))
        action = rng.uniform(-1, 1, 4).astype(np.float32)
        obs_j, reward, te_j, tr_j, info = joint.step(action)
        o, r, te, tr, _ = env.step({"player_0": action[:2], "player_1": action[2:]})
        obs_e = env_obs(o)
        assert info["rewards"].tolist() == [r["player_0"], r["player_1"]]
        assert reward == r["player_0"] + r["player_1"]
        if te_j or tr_j:
            assert (te_j, tr_j) == (te["player_0"], tr["player_0"])
            assert info["episode_score"] == max(env.core.final_returns[0])
            break
    assert joint.agent_split["observations"] == [slice(0, 24), slice(24, 48)]
    assert TennisJointEnv(obs="full").observation_space.shape == (96,)


def test_selfplay_view_plays_the_opponent_on_the_other_side():
    calls = []

    def opponent(obs):
        calls.append(obs.copy())
        return np.array([1.0, 0.0], np.float32)  # always towards the net

    sp = TennisSelfPlayEnv(opponent=opponent)
    env = TennisParallelEnv()
    for episode, seed in enumerate([5, None, None]):
        obs, info = sp.reset(seed=seed)
        o = env_obs(env.reset(seed=seed)[0])
        side = episode % 2  # alternate: player_0 first
        assert info["side"] == AGENTS[side]
        assert np.array_equal(obs, o[side])
        action = np.array([-0.5, 0.0], np.float32)
        for _ in range(4):
            calls.clear()
            obs, reward, *_ = sp.step(action)
            assert np.array_equal(calls[0], o[1 - side])  # the opponent sees its own frame
            joint = {AGENTS[side]: action, AGENTS[1 - side]: np.array([1.0, 0.0])}
            res = env.step(joint)
            o = env_obs(res[0])
            assert np.array_equal(obs, o[side]) and reward == res[1][AGENTS[side]]


def test_selfplay_without_opponent_plays_a_random_racket_and_is_deterministic():
    a, b = gym.make("sb3_tennis/TennisSelfPlay-v0"), gym.make("sb3_tennis/TennisSelfPlay-v0")
    oa, ob = a.reset(seed=1)[0], b.reset(seed=1)[0]
    start = a.unwrapped.courts.racket(1)[0]  # player_0 learns first: the opponent is player_1
    for _ in range(10):
        oa, ob = a.step(np.zeros(2))[0], b.step(np.zeros(2))[0]
        assert np.array_equal(oa, ob)
    assert a.unwrapped.courts.racket(1)[0] != start  # the random opponent moved


@pytest.mark.parametrize("env_id", ["sb3_tennis/TennisJoint-v0", "sb3_tennis/TennisSelfPlay-v0"])
@pytest.mark.parametrize("obs", ["local", "full"])
def test_checkers_pass_on_the_registered_views(env_id, obs):
    from gymnasium.utils.env_checker import check_env as gym_check_env

    env = gym.make(env_id, obs=obs)
    check_env(env.unwrapped)
    gym_check_env(env.unwrapped)


def test_pool_sampling_rules():
    rng = np.random.default_rng(0)
    pool = OpponentPool(max_size=3, sampling="latest")
    assert pool.sample(rng) is None
    for k in range(5):
        pool.add(k)
    assert pool.opponents == [2, 3, 4] and pool.sample(rng) == 4
    pool.sampling = "uniform"
    assert {pool.sample(rng) for _ in range(200)} == {2, 3, 4}
    pool = OpponentPool(max_size=10, sampling="mix", latest_prob=0.5)
    for k in range(10):
        pool.add(k)
    draws = [pool.sample(rng) for _ in range(2000)]
    assert 0.5 < draws.count(9) / 2000 < 0.6  # 0.5 + 0.5 / 10
    with pytest.raises(ValueError, match="'best'"):
        OpponentPool(sampling="best")


@pytest.mark.parametrize(
    ("kwargs", "match"),
    [
        ({"pool_size": 0}, r"pool_size=0: expected a whole number >= 1"),
        ({"pool_size": None}, r"pool_size=None: expected a whole number >= 1"),
        ({"latest_prob": "0.5"}, r"latest_prob='0.5': expected a number in \[0, 1\]"),
        ({"sampling": "best"}, r"unknown sampling='best'"),
    ],
)
def test_a_bad_pool_argument_is_named_as_the_env_takes_it(kwargs, match):
    with pytest.raises(ValueError, match=match):
        gym.make("sb3_tennis/TennisSelfPlay-v0", **kwargs)


@pytest.mark.parametrize("env", [TennisJointEnv, TennisSelfPlayEnv, TennisSharedVecEnv, TennisParallelEnv])
def test_observe_ball_velocity_takes_true_or_false_only(env):
    with pytest.raises(ValueError, match="observe_ball_velocity must be true or false, got 'false'"):
        env(observe_ball_velocity="false")  # a string would be true


def test_bad_view_arguments():
    with pytest.raises(ValueError, match="'global'"):
        TennisSharedVecEnv(obs="global")
    with pytest.raises(ValueError, match="'left'"):
        TennisSelfPlayEnv(side="left")
    with pytest.raises(ValueError, match=r"not callable|neither"):
        TennisSelfPlayEnv(opponent=42)
    with pytest.raises(ValueError, match=r"shape \(5, 2\), expected \(4, 2\)"):
        TennisSharedVecEnv(2).step(np.zeros((5, 2)))
    shared = TennisSharedVecEnv(1)
    shared.reset()
    shared.step_async(np.full((2, 2), np.nan))
    with pytest.raises(ValueError, match="non-finite action"):
        shared.step_wait()
    with pytest.raises(RuntimeError, match="without step_async"):  # the refused actions are not kept
        shared.step_wait()
    with pytest.raises(ValueError, match=r"expected \(4,\)"):
        env = TennisJointEnv()
        env.reset(seed=0)
        env.step(np.zeros(2))


@pytest.mark.parametrize("view", [TennisJointEnv, TennisSelfPlayEnv])
def test_stepping_an_ended_episode_says_to_reset(view):
    env = view(max_cycles=1)
    env.reset(seed=0)
    assert env.step(env.action_space.sample())[3]  # truncated on its first step
    with pytest.raises(ValueError, match=r"after the episode ended: call reset\(\) first") as e:
        env.step(env.action_space.sample())
    assert "autoreset" not in str(e.value)
    env.reset()
    env.step(env.action_space.sample())


@pytest.mark.parametrize("env_class", [TennisJointEnv, TennisSelfPlayEnv, TennisParallelEnv])
def test_docstrings_follow_the_gymnasium_template(env_class):
    doc = inspect.getdoc(env_class)
    sections = ["Description", "Action Space", "Observation Space", "Rewards", "Starting State"]
    sections += ["Episode End", "Arguments", "Version History"]
    positions = [doc.find(f"## {section}\n") for section in sections]
    assert -1 not in positions and positions == sorted(positions), dict(zip(sections, positions))
    arguments = doc[doc.index("## Arguments") : doc.index("## Version History")]
    for name in inspect.signature(env_class.__init__).parameters:
        assert name == "self" or f"{name}=" in arguments, name


def test_the_views_clamp_huge_finite_actions_as_the_court_does():
    """A finite action beyond float32's range is clamped to 1, not cast to inf and refused."""
    huge, one = TennisSharedVecEnv(), TennisSharedVecEnv()
    huge.seed(3), one.seed(3)
    huge.reset(), one.reset()
    for _ in range(20):
        a, b = (
            huge.step(np.array([[1e39, 0.0], [0.0, -1e300]])),
            one.step(np.array([[1.0, 0.0], [0.0, -1.0]])),
        )
        assert np.array_equal(a[0], b[0]) and np.array_equal(a[1], b[1])
    rackets = [TennisSelfPlayEnv(opponent=lambda obs, v=v: np.array([v, 0.0])) for v in (1e39, 1.0)]
    traces = []
    for env in rackets:
        env.reset(seed=5)
        trace, done = [], False
        while not done:
            obs, reward, terminated, truncated, _ = env.step(np.array([1e39, 0.0]))
            trace.append((obs.tolist(), reward))
            done = terminated or truncated
        traces.append(trace)
    assert traces[0] == traces[1] and len(traces[0]) > 1


def test_the_shared_view_renders_as_gymnasiums_envs_do():
    for env in (TennisSharedVecEnv(1), TennisSelfPlayEnv(), TennisParallelEnv()):
        env.reset()
        with pytest.warns(UserWarning, match=r"render\(\) without a render_mode gives no frame"):
            assert env.render() is None  # no render mode: no frame, and a warning, as Gymnasium's envs
    env = TennisSharedVecEnv(2, render_mode="rgb_array")
    env.reset()
    frame = env.render()
    assert frame.shape == (360, 600, 3) and frame.dtype == np.uint8
    assert env.metadata["render_fps"] == TennisSelfPlayEnv.metadata["render_fps"] == 10  # videos at 10 fps
    images = env.get_images()  # SB3's VecEnv contract: one per row, here its court's frame
    assert len(images) == env.num_envs == 4 and images[0] is images[1] and images[2] is images[3]
    assert np.array_equal(images[0], frame) and not np.array_equal(images[0], images[2])


def test_an_env_method_of_the_shared_view_runs_once_for_all_rows():
    env = TennisSharedVecEnv(2)
    env.seed(3)
    once = env.reset()
    env.seed(3)
    results = env.env_method("reset")  # one reset of the courts, not one per row
    assert len(results) == 4 and all(np.array_equal(r, once) for r in results)
