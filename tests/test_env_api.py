"""PettingZoo API, seeding, determinism, bad input, batched core vs single courts."""

import numpy as np
import pytest
from pettingzoo import AECEnv
from pettingzoo.test import api_test, parallel_api_test, parallel_seed_test
from pettingzoo.utils import BaseWrapper, OrderEnforcingWrapper, aec_to_parallel

from sb3_tennis import TennisCourts, core, tennis_v0
from sb3_tennis.tennis import AGENTS, TennisParallelEnv

from .conftest import act


def test_parallel_api():
    parallel_api_test(tennis_v0.parallel_env(), num_cycles=1000)


def test_parallel_seed():
    parallel_seed_test(tennis_v0.parallel_env, num_cycles=300)


def test_aec_api():
    api_test(tennis_v0.env(), num_cycles=200)
    api_test(tennis_v0.raw_env(), num_cycles=50)


def test_factories_follow_pettingzoo():
    """raw_env: the unwrapped AEC env; env: raw_env in OrderEnforcingWrapper; parallel_env: the
    parallel env, which aec_to_parallel gives back from env."""
    raw = tennis_v0.raw_env(max_cycles=7)
    assert isinstance(raw, AECEnv) and not isinstance(raw, BaseWrapper)
    wrapped = tennis_v0.env(max_cycles=7)
    assert isinstance(wrapped, OrderEnforcingWrapper) and type(wrapped.env) is type(raw)
    assert isinstance(tennis_v0.parallel_env(), TennisParallelEnv)
    par = aec_to_parallel(wrapped)
    assert isinstance(par, TennisParallelEnv) and par.max_cycles == 7
    assert raw.unwrapped.max_cycles == 7 and raw.metadata["name"] == "tennis_v0"
    raw.reset(seed=3)
    assert raw.agent_selection == "player_0" and raw.agents == list(AGENTS)


def test_spaces_and_agents():
    env = tennis_v0.parallel_env()
    assert env.possible_agents == ["player_0", "player_1"]
    for agent in env.possible_agents:
        obs_space, act_space = env.observation_space(agent), env.action_space(agent)
        assert obs_space.shape == (24,) and obs_space.dtype == np.float32
        assert np.all(np.isinf(obs_space.low)) and np.all(np.isinf(obs_space.high))
        assert act_space.shape == (2,) and act_space.dtype == np.float32
        assert np.all(act_space.low == -1) and np.all(act_space.high == 1)
    with pytest.raises(ValueError, match="player_7"):
        env.observation_space("player_7")
    assert env.observation_space("player_1") is env.observation_space("player_1")  # one object each
    assert env.action_space("player_0") is env.action_spaces["player_0"]
    env.reset(seed=0)
    assert env.state().shape == env.state_space.shape and env.state() in env.state_space
    assert tennis_v0.env().state_space == env.state_space  # the AEC env's too


def test_an_env_that_is_let_go_is_freed():
    import gc
    import weakref

    env = tennis_v0.parallel_env()
    env.observation_space("player_0"), env.action_space("player_1")
    ref = weakref.ref(env)
    del env
    gc.collect()
    assert ref() is None  # no cache holds it


def rollout(env, seed, steps, action_seed=1):
    rng = np.random.default_rng(action_seed)
    obs, _ = env.reset(seed=seed)
    trace = [np.stack([obs[a] for a in AGENTS])]
    for _ in range(steps):
        if not env.agents:
            obs, _ = env.reset()
        obs, rew, term, trunc, _ = env.step(act(rng.uniform(-1, 1, 2), rng.uniform(-1, 1, 2)))
        trace.append(np.stack([obs[a] for a in AGENTS]))
        trace.append(np.array([rew[a] for a in AGENTS] + [term["player_0"], trunc["player_0"]]))
    return trace


def test_same_seed_bit_identical_episodes():
    t1 = rollout(TennisParallelEnv(), seed=5, steps=400)
    t2 = rollout(TennisParallelEnv(), seed=5, steps=400)
    assert len(t1) == len(t2)
    assert all(np.array_equal(a, b) for a, b in zip(t1, t2))


def test_different_seeds_give_different_serves():
    serves = set()
    for seed in range(20):
        env = TennisParallelEnv()
        env.reset(seed=seed)
        serves.add(tuple(env.state()[[0, 4, 8]]))
    assert len(serves) == 20
    sides = {np.sign(ball_x) for ball_x, _, _ in serves}
    assert sides == {-1.0, 1.0}


def test_reset_without_seed_continues_the_stream():
    env = TennisParallelEnv()
    env.reset(seed=3)
    first = env.state()
    env.reset()
    assert not np.array_equal(first, env.state())
    env.reset(seed=3)
    assert np.array_equal(first, env.state())


def snapshot(env):
    c = env.core
    return [c.bodies.copy(), c.flags.copy(), c.rng.copy(), c.obs.copy(), c.returns.copy()]


@pytest.mark.parametrize(
    "actions, match",
    [
        (act((np.nan, 0.0)), r"player_0.*nan"),
        (act((0.0, 0.0), (0.0, np.inf)), r"player_1.*inf"),
        (act((0.0, 0.0), (0.0, -np.inf)), r"player_1.*inf"),
        ({"player_0": np.zeros(3), "player_1": np.zeros(2)}, r"player_0.*shape \(3,\).*expected \(2,\)"),
        ({"player_0": np.zeros((1, 2)), "player_1": np.zeros(2)}, r"player_0.*shape \(1, 2\)"),
        ({"player_0": np.zeros(2)}, r"missing \['player_1'\]"),
        ({**act(), "player_9": np.zeros(2)}, r"unknown \['player_9'\]"),
    ],
)
def test_bad_actions_raise_and_change_nothing(env, actions, match):
    env.step(act())
    before = snapshot(env)
    with pytest.raises(ValueError, match=match):
        env.step(actions)
    for a, b in zip(before, snapshot(env)):
        assert np.array_equal(a, b)


def test_step_after_end_raises(env):
    env.core.bodies[0, 0:4] = (3.0, -2.7, 0.0, -5.0)  # about to hit floor B
    env.step(act())
    assert env.agents == []
    before = snapshot(env)
    with pytest.raises(ValueError, match="episode ended"):
        env.step(act())
    for a, b in zip(before, snapshot(env)):
        assert np.array_equal(a, b)


def test_out_of_range_actions_are_clamped():
    e1, e2 = TennisParallelEnv(), TennisParallelEnv()
    e1.reset(seed=2)
    e2.reset(seed=2)
    for _ in range(8):
        o1 = e1.step(act((5.0, 3.0), (-7.0, 100.0)))[0]
        o2 = e2.step(act((1.0, 1.0), (-1.0, 1.0)))[0]
        assert all(np.array_equal(o1[a], o2[a]) for a in AGENTS)


def test_core_refuses_bad_batches():
    courts = TennisCourts(3)
    courts.reset(seed=0)
    with pytest.raises(ValueError, match=r"shape \(3, 2\).*expected \(3, 2, 2\)"):
        courts.step(np.zeros((3, 2)))
    bad = np.zeros((3, 2, 2), np.float32)
    bad[2, 1, 0] = np.nan
    before = courts.bodies.copy()
    with pytest.raises(ValueError, match=r"agent 1 on court 2"):
        courts.step(bad)
    assert np.array_equal(before, courts.bodies)
    with pytest.raises(ValueError, match="n_courts"):
        TennisCourts(0)
    with pytest.raises(ValueError, match="2 seeds for 3 courts"):
        courts.reset(seed=[1, 2])


def test_core_without_autoreset_refuses_finished_court():
    courts = TennisCourts(2)
    courts.reset(seed=0)
    courts.bodies[1, 0:4] = (3.0, -2.7, 0.0, -5.0)
    _, _, term, _ = courts.step(np.zeros((2, 2, 2)))
    assert term.tolist() == [False, True]
    with pytest.raises(ValueError, match="court 1 has finished"):
        courts.step(np.zeros((2, 2, 2)))
    courts.reset(courts=[1])
    courts.step(np.zeros((2, 2, 2)))


def test_batched_core_matches_single_courts():
    n, seed, steps = 6, 11, 300
    batch = TennisCourts(n, autoreset=True)
    obs_b = batch.reset(seed=seed)
    singles = [TennisParallelEnv() for _ in range(n)]
    obs_s = [e.reset(seed=seed + i)[0] for i, e in enumerate(singles)]
    rng = np.random.default_rng(0)
    # Play towards the ball a little so that rallies, hits and both rewards happen.
    finished = 0
    for _ in range(steps):
        for i in range(n):
            assert np.array_equal(obs_b[i], np.stack([obs_s[i][a] for a in AGENTS]))
        actions = rng.uniform(-1, 1, (n, 2, 2)).astype(np.float32)
        obs_b, rew_b, term_b, trunc_b = batch.step(actions)
        for i, e in enumerate(singles):
            o, r, te, tr, _ = e.step({a: actions[i, k] for k, a in enumerate(AGENTS)})
            assert [r[a] for a in AGENTS] == rew_b[i].tolist()
            assert (te["player_0"], tr["player_0"]) == (term_b[i], trunc_b[i])
            if te["player_0"] or tr["player_0"]:
                finished += 1
                assert np.array_equal(batch.final_obs[i], np.stack([o[a] for a in AGENTS]))
                o, _ = e.reset()
            obs_s[i] = o
    assert finished > n  # several episodes per court were compared, across auto-resets


def test_final_returns_and_steps_under_autoreset():
    courts = TennisCourts(1, autoreset=True)
    courts.reset(seed=0)
    courts.step(np.zeros((1, 2, 2)))  # a first, quiet step
    courts.bodies[0, 0:4] = (-3.0, -2.7, 0.0, -5.0)  # about to hit floor A
    _, rew, term, _ = courts.step(np.zeros((1, 2, 2)))
    assert term[0]
    assert courts.final_returns[0].tolist() == [0.0, core.MISS_REWARD]
    assert courts.final_steps[0] == 2
    assert courts.returns[0].tolist() == [0.0, 0.0] and courts.episode_steps(0) == 0
    assert courts.bodies[0, core.BALL_Y] == np.float32(6.0)  # a new serve


def test_a_court_never_served_cannot_step_and_huge_finite_actions_are_clamped():
    courts = TennisCourts(2, autoreset=True)
    with pytest.raises(ValueError, match=r"court 0 was never served: call reset\(\) first"):
        courts.step(np.zeros((2, 2, 2)))
    courts.reset(seed=0, courts=[0])
    with pytest.raises(ValueError, match="court 1 was never served"):
        courts.step(np.zeros((2, 2, 2)))
    huge, one = TennisCourts(1, autoreset=True), TennisCourts(1, autoreset=True)
    huge.reset(seed=4), one.reset(seed=4)
    for _ in range(30):  # beyond float32's range, yet finite: clamped to 1, as any value above 1
        assert [x.tolist() for x in huge.step(np.full((1, 2, 2), 1e39))] == [
            x.tolist() for x in one.step(np.ones((1, 2, 2)))
        ]
    env = tennis_v0.parallel_env()
    env.reset(seed=0)
    env.step({"player_0": np.array([1e39, -1e300]), "player_1": np.zeros(2)})  # no error


def test_bad_seeds_actions_and_max_cycles_are_refused_naming_the_value(env):
    with pytest.raises(
        ValueError, match=r"seed must be a non-negative integer, a sequence of them or None, got 1.5"
    ):
        env.reset(seed=1.5)
    with pytest.raises(ValueError, match=r"seeds must be non-negative integers, got -1"):
        env.reset(seed=-1)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"actions must be a dict \{agent: action\} .* got a list"):
        env.step([np.zeros(2), np.zeros(2)])
    for bad in (0, -1, 2.5, "x", float("inf")):
        with pytest.raises(ValueError, match=f"max_cycles must be a positive integer, got {bad!r}"):
            env.max_cycles = bad
    assert env.max_cycles == 1001
    env.max_cycles = 5
    assert env.core.max_cycles == 5
