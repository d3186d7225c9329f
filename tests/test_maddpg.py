"""MADDPG: decentralised actors, centralised critics on per-agent rewards, SB3 contracts."""

import inspect
import warnings

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure

from sb3_tennis import MADDPG
from sb3_tennis.maddpg import MADDPGPolicy, MultiAgentReplayBuffer
from sb3_tennis.wrappers import TennisJointEnv, TennisSelfPlayEnv

TINY = dict(learning_starts=50, batch_size=32, buffer_size=2000, policy_kwargs=dict(net_arch=[16]), seed=0)


@pytest.fixture
def joint():
    return make_vec_env(TennisJointEnv, n_envs=2, seed=0)


def obs_batch(n=8, dim=48, seed=0):
    return th.tensor(np.random.default_rng(seed).normal(size=(n, dim)), dtype=th.float32, requires_grad=True)


@pytest.mark.parametrize("share_actor", [False, True])
def test_actor_i_ignores_the_other_rackets_observation(joint, share_actor):
    model = MADDPG("MlpPolicy", joint, share_actor=share_actor, **TINY)
    obs = obs_batch()
    actions = model.actor(obs)
    for i, (lo, hi) in enumerate([(0, 2), (2, 4)]):
        grad = th.autograd.grad(actions[:, lo:hi].sum(), obs, retain_graph=True)[0]
        own, other = (slice(0, 24), slice(24, 48)) if i == 0 else (slice(24, 48), slice(0, 24))
        assert grad[:, other].abs().max() == 0
        assert grad[:, own].abs().max() > 0


def test_critic_i_sees_the_other_rackets_observation_and_action(joint):
    model = MADDPG("MlpPolicy", joint, **TINY)
    obs = obs_batch()
    actions = th.zeros(8, 4, requires_grad=True)
    q = model.critic.q1_forward(obs, actions)  # (batch, agents)
    assert q.shape == (8, 2)
    for i in (0, 1):
        g_obs, g_act = th.autograd.grad(q[:, i].sum(), (obs, actions), retain_graph=True)
        other_obs, other_act = (slice(24, 48), slice(2, 4)) if i == 0 else (slice(0, 24), slice(0, 2))
        assert g_obs[:, other_obs].abs().max() > 0 and g_act[:, other_act].abs().max() > 0


@pytest.mark.parametrize("course", [False, True])
def test_local_critic_i_sees_only_its_own_rackets_observation_and_action(tmp_path, joint, course):
    """local_critics: independent learners' critics, Q_i(o_i, a_i), every twin, and in the actor
    update (each head on its own action batch); save/load keeps them local."""
    kwargs = dict(net_arch=[16, 16], local_critics=True, course=course, norm="batch" if course else None)
    model = MADDPG("MlpPolicy", joint, twin_critics=True, **{**TINY, "policy_kwargs": kwargs})
    assert model.critic.q.weights[0].shape == (4, 24 if course else 26, 16)  # (twins x heads, in, out)
    obs, actions = obs_batch(), th.rand(8, 4, requires_grad=True)
    own = {0: (slice(0, 24), slice(0, 2)), 1: (slice(24, 48), slice(2, 4))}
    for twin in model.critic(obs, actions):
        for i in (0, 1):
            g_obs, g_act = th.autograd.grad(twin[:, i].sum(), (obs, actions), retain_graph=True)
            other_obs, other_act = own[1 - i]
            assert g_obs[:, other_obs].abs().max() == 0 and g_act[:, other_act].abs().max() == 0
            assert g_obs[:, own[i][0]].abs().max() > 0 and g_act[:, own[i][1]].abs().max() > 0
    per_head = th.rand(2, 8, 4, requires_grad=True)  # head i on per_head[i] (MADDPG's actor update)
    q = model.critic.first_q_per_head(obs, per_head)
    (g,) = th.autograd.grad(q[:, 0].sum(), per_head)
    assert g[1].abs().max() == 0 and g[0, :, 2:].abs().max() == 0 and g[0, :, :2].abs().max() > 0
    model.policy.set_training_mode(False)  # the same joint action for both heads: the first twin
    same = model.critic.first_q_per_head(obs, actions.expand(2, -1, -1))
    assert th.allclose(same, model.critic.q1_forward(obs, actions), atol=1e-6)
    model.learn(200)
    model.save(tmp_path / "local.zip")
    loaded = MADDPG.load(tmp_path / "local.zip", env=joint, device="cpu")
    assert loaded.policy.local_critics and loaded.critic.local
    a, b = model.policy.state_dict(), loaded.policy.state_dict()
    assert a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)
    with pytest.raises(ValueError, match="local critics need one reward stream per agent"):
        TD3(MADDPGPolicy, joint, policy_kwargs=dict(local_critics=True))  # one team reward


def fill_buffer(model, reward_agent, n=500):
    """Random transitions in which only ``reward_agent`` is ever rewarded (+1), never done."""
    rng = np.random.default_rng(0)
    buf = model.replay_buffer
    for _ in range(n):
        obs = rng.normal(size=(2, 48)).astype(np.float32)
        rewards = np.zeros((2, 2), np.float32)
        rewards[:, reward_agent] = 1.0
        infos = [{"rewards": r} for r in rewards]
        buf.add(obs, obs, rng.uniform(-1, 1, (2, 4)), rewards.sum(1), np.zeros(2), infos)


def test_critic_i_learns_agent_is_own_reward(joint):
    model = MADDPG("MlpPolicy", joint, gamma=0.0, learning_rate=3e-3, **TINY)
    model.set_logger(configure(None, []))
    fill_buffer(model, reward_agent=1)
    obs, act = th.tensor(np.random.default_rng(1).normal(size=(64, 48)), dtype=th.float32), th.zeros(64, 4)
    model.train(gradient_steps=300, batch_size=64)
    q = model.critic.q1_forward(obs, act).mean(dim=0)
    assert q[1].item() == pytest.approx(1.0, abs=0.15)  # agent 1 is rewarded
    assert abs(q[0].item()) < 0.15  # agent 0 never is


def test_sampled_rewards_are_normalised_as_sb3s_replay_buffer_does(joint):
    model = MADDPG("MlpPolicy", joint, **TINY)
    fill_buffer(model, reward_agent=1)

    class Normalize:  # the part of VecNormalize the buffer calls
        def normalize_obs(self, obs):
            return obs

        def normalize_reward(self, reward):
            return reward / 4

    raw = model.replay_buffer.sample(64).rewards
    np.random.seed(0)  # noqa: NPY002 (SB3's buffers sample with NumPy's global generator)
    plain = model.replay_buffer.sample(64).rewards
    np.random.seed(0)  # noqa: NPY002
    scaled = model.replay_buffer.sample(64, env=Normalize()).rewards
    assert raw.shape == (64, 2) and plain.abs().sum() > 0 and th.equal(scaled, plain / 4)


def test_targets_move_by_exactly_tau(joint):
    model = MADDPG("MlpPolicy", joint, tau=0.1, **TINY)
    model.set_logger(configure(None, []))
    fill_buffer(model, reward_agent=0, n=100)
    targets = [
        p.detach().clone() for p in [*model.critic_target.parameters(), *model.actor_target.parameters()]
    ]
    model.train(gradient_steps=1, batch_size=32)
    online = [*model.critic.parameters(), *model.actor.parameters()]
    new = [*model.critic_target.parameters(), *model.actor_target.parameters()]
    for old_t, new_t, p in zip(targets, new, online):
        assert th.allclose(new_t, 0.9 * old_t + 0.1 * p, atol=1e-7)
        assert not th.equal(new_t, old_t)


def test_td3_refinements_switch_on_and_off(joint):
    plain = MADDPG("MlpPolicy", joint, **TINY)
    assert plain.critic.n_critics == 1 and plain.policy_delay == 1 and plain.target_policy_noise == 0
    matd3 = MADDPG("MlpPolicy", joint, twin_critics=True, target_policy_noise=0.2, policy_delay=2, **TINY)
    assert matd3.critic.n_critics == 2 and len(matd3.critic(obs_batch(), th.zeros(8, 4))) == 2
    matd3.set_logger(configure(None, []))
    fill_buffer(matd3, reward_agent=0, n=100)
    actor = [p.detach().clone() for p in matd3.actor.parameters()]
    matd3.train(gradient_steps=1, batch_size=32)  # update 1: critics only
    assert all(th.equal(a, p) for a, p in zip(actor, matd3.actor.parameters()))
    matd3.train(gradient_steps=1, batch_size=32)  # update 2: the delayed actor update
    assert not all(th.equal(a, p) for a, p in zip(actor, matd3.actor.parameters()))
    shared = MADDPG("MlpPolicy", joint, share_actor=True, **TINY)
    assert shared.actor.mu.members == 1 and plain.actor.mu.members == 2


def params_equal(a, b):
    sa, sb = a.policy.state_dict(), b.policy.state_dict()
    return sa.keys() == sb.keys() and all(th.equal(sa[k], sb[k]) for k in sa)


@pytest.mark.parametrize(
    "make",
    [
        lambda env: TD3(MADDPGPolicy, env, **TINY),
        lambda env: DDPG(MADDPGPolicy, env, **{**TINY, "policy_kwargs": dict(net_arch=[16])}),  # SB3's DDPG
        # writes n_critics=1 into the policy_kwargs it is given: not into TINY's
        lambda env: MADDPG("MlpPolicy", env, **TINY),
        lambda env: MADDPG(
            "MlpPolicy",
            env,
            twin_critics=True,
            target_policy_noise=0.1,
            policy_delay=3,
            share_actor=True,
            **TINY,
        ),
    ],
)
def test_learn_and_save_load_contract(tmp_path, joint, make):
    model = make(joint)
    model.learn(300)
    model.save(tmp_path / "m.zip")
    model.save_replay_buffer(tmp_path / "buffer.pkl")
    algo = type(model)
    loaded = algo.load(tmp_path / "m.zip", env=joint)
    assert params_equal(model, loaded)
    obs = joint.reset()
    assert np.array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    for attr in ("policy_delay", "target_policy_noise", "tau", "batch_size"):
        assert getattr(loaded, attr) == getattr(model, attr)
    assert loaded.policy.agent_split == model.policy.agent_split
    assert loaded.policy.share_actor == model.policy.share_actor
    if isinstance(model, MADDPG):
        assert (loaded.twin_critics, loaded.share_actor) == (model.twin_critics, model.share_actor)
        with open(tmp_path / "m.zip", "rb") as f:  # as SB3 finds a file: ".zip" added, or an open file
            for source in (tmp_path / "m", str(tmp_path / "m"), f):
                assert params_equal(model, MADDPG.load(source, env=joint))
        loaded.load_replay_buffer(tmp_path / "buffer.pkl")
        assert isinstance(loaded.replay_buffer, MultiAgentReplayBuffer)
        assert np.array_equal(loaded.replay_buffer.agent_rewards, model.replay_buffer.agent_rewards)
    loaded.learn(100, reset_num_timesteps=False)
    assert loaded.num_timesteps == model.num_timesteps + 100 and not params_equal(model, loaded)


class NoRewardsJoint(TennisJointEnv):
    def step(self, action):
        obs, reward, te, tr, info = super().step(action)
        del info["rewards"]
        return obs, reward, te, tr, info


def test_bad_input_is_refused(tmp_path, joint):
    with pytest.raises(ValueError, match="agent split"):
        MADDPG("MlpPolicy", make_vec_env(TennisSelfPlayEnv, n_envs=1), **TINY)
    model = MADDPG("MlpPolicy", make_vec_env(NoRewardsJoint, n_envs=1), **{**TINY, "learning_starts": 5})
    with pytest.raises(ValueError, match=r"info\['rewards'\]"):
        model.learn(10)
    bad_split = {"observations": [[0, 24], [24, 50]], "actions": [[0, 2], [2, 4]]}
    with pytest.raises(ValueError, match=r"\[24, 50\).*size 48"):
        MADDPG("MlpPolicy", joint, **{**TINY, "policy_kwargs": dict(net_arch=[16], agent_split=bad_split)})
    with pytest.raises(ValueError, match="tile the action"):
        TD3(
            MADDPGPolicy,
            joint,
            policy_kwargs=dict(
                agent_split={"observations": [[0, 24], [24, 48]], "actions": [[0, 2], [1, 4]]}
            ),
        )
    TD3("MlpPolicy", joint, **TINY).save(tmp_path / "td3.zip")
    with pytest.raises(ValueError, match="not saved by MADDPG.*TD3Policy"):
        MADDPG.load(tmp_path / "td3.zip", env=joint)
    (tmp_path / "junk.zip").write_bytes(b"junk")
    with pytest.raises(ValueError, match="junk.zip"):
        MADDPG.load(tmp_path / "junk.zip")


def test_every_constructor_argument_is_documented_as_sb3_does():
    arguments = [name for name in inspect.signature(MADDPG.__init__).parameters if name != "self"]
    assert [name for name in arguments if f":param {name}:" not in MADDPG.__doc__] == []
    assert "ClassVar" in MADDPG.__annotations__["policy_aliases"]
    assert MADDPG.policy_aliases == {"MlpPolicy": MADDPGPolicy}


def test_policy_kwargs_that_contradict_maddpgs_own_settings_are_refused(joint):
    with pytest.raises(ValueError, match=r"policy_kwargs \{'share_actor': True, 'n_critics': 2\} contradict"):
        MADDPG(
            "MlpPolicy",
            joint,
            **{**TINY, "policy_kwargs": dict(net_arch=[16], share_actor=True, n_critics=2)},
        )
    model = MADDPG("MlpPolicy", joint, share_actor=True, **{**TINY, "policy_kwargs": dict(share_actor=True)})
    assert model.policy.share_actor is True  # agreeing with MADDPG's own: accepted


def test_the_critics_target_takes_a_buffers_n_step_discounts():
    """A buffer that gives discounts (SB3's n-step buffer does) sets the bootstrap's discount, as
    in SB3's TD3: discounts of 0 train as gamma 0 does."""
    models = [
        MADDPG(
            "MlpPolicy",
            make_vec_env(TennisJointEnv, n_envs=2, seed=0),
            **{**TINY, "learning_starts": 10**4, "gamma": g},
        )
        for g in (0.0, 0.99)
    ]
    for m in models:
        m.learn(60)  # the same rollouts (the same seed, no training): the same buffers
    sample = models[1].replay_buffer.sample
    models[1].replay_buffer.sample = lambda *a, **k: sample(*a, **k)._replace(
        discounts=th.zeros(TINY["batch_size"], 1)
    )
    for m in models:
        np.random.seed(0), th.manual_seed(0)  # noqa: NPY002 (SB3 samples batches with np.random)
        m.train(gradient_steps=1, batch_size=TINY["batch_size"])
    a, b = (m.critic.state_dict() for m in models)
    assert all(th.equal(a[k], b[k]) for k in a)


def test_an_empty_net_arch_gives_linear_actors_as_in_sb3(joint):
    """net_arch=[] is no hidden layer, as SB3's DDPG builds it, not the default two."""
    model = MADDPG("MlpPolicy", joint, **{**TINY, "policy_kwargs": dict(net_arch=[])})
    assert [tuple(w.shape) for w in model.policy.actor.mu.weights] == [(2, 24, 2)]
    sb3 = DDPG("MlpPolicy", joint, policy_kwargs=dict(net_arch=[]), seed=0)
    assert [m for m in sb3.actor.mu if isinstance(m, th.nn.Linear)][0].in_features == 48


def fill_both(buffers, n, rng, n_envs=2):
    """The same random transitions (some terminated, some truncated) into every buffer; each
    agent's reward as the team reward of SB3's buffers."""
    for _ in range(n):
        obs, next_obs = rng.normal(size=(2, n_envs, 48)).astype(np.float32)
        action = rng.uniform(-1, 1, size=(n_envs, 4)).astype(np.float32)
        rewards = rng.choice([0.0, 0.1, -0.01], size=(n_envs, 2)).astype(np.float32)
        done = rng.random(n_envs) < 0.25
        infos = [{"rewards": r, "TimeLimit.truncated": bool(rng.random() < 0.3)} for r in rewards]
        for agent, buffer in buffers:
            reward = rewards.sum(axis=1) if agent is None else rewards[:, agent]
            buffer.add(obs, next_obs, action, reward, done, infos)


@pytest.mark.parametrize("n_transitions", [37, 130])  # part-filled; full and wrapped around
def test_n_step_returns_are_sb3s_for_each_agents_own_reward(n_transitions):
    from gymnasium import spaces
    from stable_baselines3.common.buffers import NStepReplayBuffer

    box = dict(observation_space=spaces.Box(-9, 9, (48,)), action_space=spaces.Box(-1, 1, (4,)), n_envs=2)
    ours = MultiAgentReplayBuffer(100, **box, n_agents=2, n_steps=3, gamma=0.9)
    sb3 = [NStepReplayBuffer(100, **box, n_steps=3, gamma=0.9) for _ in range(2)]
    fill_both([(None, ours), (0, sb3[0]), (1, sb3[1])], n_transitions, np.random.default_rng(3))
    np.random.seed(1)  # noqa: NPY002 (SB3's buffers sample with NumPy's global generator)
    mine = ours.sample(256)
    for agent, buffer in enumerate(sb3):
        np.random.seed(1)  # noqa: NPY002
        theirs = buffer.sample(256)
        assert th.equal(mine.rewards[:, agent : agent + 1], theirs.rewards)
        for field in ("observations", "actions", "next_observations", "dones", "discounts"):
            assert th.equal(getattr(mine, field), getattr(theirs, field)), field
    assert len(set(mine.discounts.flatten().tolist())) > 1  # some cut short by an episode's end
    assert mine.rewards.shape == (256, 2)


def test_maddpg_n_steps_trains_on_n_step_returns_and_is_saved(tmp_path, joint):
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # not SB3's warning that a custom buffer ignores n_steps
        model = MADDPG("MlpPolicy", joint, n_steps=3, **TINY)
    assert (model.replay_buffer.n_steps, model.replay_buffer.gamma) == (3, model.gamma)
    model.learn(120)
    assert model.replay_buffer.sample(32).discounts is not None
    one_step = MADDPG("MlpPolicy", joint, **TINY).learn(20)
    assert one_step.replay_buffer.sample(1).discounts is None  # n_steps 1: one-step samples, as before
    model.save(tmp_path / "m.zip")
    loaded = MADDPG.load(tmp_path / "m.zip", env=joint)
    assert (loaded.n_steps, loaded.replay_buffer.n_steps) == (3, 3)
    with pytest.raises(ValueError, match=r"n_steps=0: expected an integer >= 1"):
        MADDPG("MlpPolicy", joint, n_steps=0, **TINY)
