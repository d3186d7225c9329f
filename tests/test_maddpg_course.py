"""MADDPG's course-style networks (``norm``, ``course``): per-member normalisation, the course's
init and critics that take the joint action at their second layer, under MADDPG and SB3's TD3/DDPG."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.env_util import make_vec_env
from stable_baselines3.common.logger import configure
from torch.nn import functional as F

from sb3_tennis import MADDPG
from sb3_tennis.config import read_entry, resolve
from sb3_tennis.maddpg import MADDPGPolicy
from sb3_tennis.maddpg.policies import BatchedMLP, MemberBatchNorm, MemberLayerNorm
from sb3_tennis.train import algorithms, zoo_config_path
from sb3_tennis.wrappers import TennisJointEnv

COURSE = dict(net_arch=[64, 32], course=True, norm="batch")
TINY = dict(learning_starts=50, batch_size=32, buffer_size=2000, seed=0, device="cpu")


@pytest.fixture
def joint():
    return make_vec_env(TennisJointEnv, n_envs=2, seed=0)


def course_model(env, algo=MADDPG, policy_kwargs=COURSE, **kwargs):
    policy = "MlpPolicy" if algo is MADDPG else MADDPGPolicy
    return algo(policy, env, policy_kwargs=policy_kwargs, **{**TINY, **kwargs})


def obs_batch(n=8, dim=48, seed=0):
    return th.tensor(np.random.default_rng(seed).normal(size=(n, dim)), dtype=th.float32, requires_grad=True)


# --- BatchedMLP: one normalisation per member ------------------------------------------------


def test_batch_norm_is_per_member_and_the_first_k_members_use_their_own_statistics():
    th.manual_seed(0)
    mlp = BatchedMLP(3, 5, [4], 2, norm="batch").train()
    x = th.randn(3, 10, 5) * 2 + 1
    h = th.baddbmm(mlp.biases[0], x, mlp.weights[0])  # the first layer, before the norm
    expected = th.stack([F.batch_norm(h[j], None, None, training=True) for j in range(3)])
    out = th.baddbmm(mlp.biases[1], th.relu(expected), mlp.weights[1])
    assert th.allclose(mlp(x), out, atol=1e-5)
    running = mlp.norm.running_mean.view(3, 4)
    assert th.allclose(running, 0.1 * h.mean(dim=1), atol=1e-6)  # momentum 0.1, from zeros
    before = running.clone()
    assert th.allclose(mlp(x[:2], members=2), out[:2], atol=1e-5)  # the first 2 members alone
    assert th.equal(running[2], before[2])  # member 2's statistics untouched
    assert not th.equal(running[:2], before[:2])
    mlp.eval()  # running statistics: a row's output does not depend on the rest of the batch
    assert th.allclose(mlp(x)[:, :1], mlp(x[:, :1]), atol=1e-6)


def test_layer_norm_has_per_member_affine_parameters():
    th.manual_seed(0)
    mlp = BatchedMLP(2, 5, [4], 1, norm="layer")
    assert isinstance(mlp.norm, MemberLayerNorm) and mlp.norm.weight.shape == (2, 1, 4)
    with th.no_grad():
        mlp.norm.weight[1].fill_(2.0)
        mlp.norm.bias[1].fill_(0.5)
    x = th.randn(2, 6, 5)
    h = th.baddbmm(mlp.biases[0], x, mlp.weights[0])
    normed = F.layer_norm(h, (4,))
    expected = th.stack([normed[0], 2 * normed[1] + 0.5])
    assert th.allclose(mlp(x), th.baddbmm(mlp.biases[1], th.relu(expected), mlp.weights[1]), atol=1e-5)
    assert th.allclose(mlp(x[:1], members=1), mlp(x)[:1], atol=1e-6)


def test_course_init_and_the_extra_input_at_the_second_layer():
    th.manual_seed(0)
    mlp = BatchedMLP(4, 48, [64, 32], 1, course_init=True, extra_dim=4)
    w0, w1, w2 = (w.detach() for w in mlp.weights)
    assert w0.shape == (4, 48, 64) and w1.shape == (4, 64 + 4, 32)
    # the course's hidden_init: 1/sqrt(output size) (nn.Linear's weight.size(0)), not 1/sqrt(fan-in)
    assert 0.95 / np.sqrt(64) < w0.abs().max() <= 1 / np.sqrt(64)
    assert 0.95 / np.sqrt(32) < w1.abs().max() <= 1 / np.sqrt(32)
    assert w2.abs().max() <= 3e-3
    assert mlp.biases[1].abs().max() <= 1 / np.sqrt(68)  # biases: nn.Linear's default
    x, extra = th.randn(5, 48), th.randn(5, 4, requires_grad=True)
    assert mlp(x, extra=extra).shape == (4, 5, 1)
    assert th.autograd.grad(mlp(x, extra=extra).sum(), extra)[0].abs().min() > 0
    with pytest.raises(ValueError, match="at least one hidden layer"):
        BatchedMLP(1, 3, [], 1, norm="batch")


# --- the policy ---------------------------------------------------------------------------------


@pytest.mark.parametrize("share_actor", [False, True])
@pytest.mark.parametrize("twin_critics", [False, True])
def test_course_option_builds_the_course_networks(joint, share_actor, twin_critics):
    model = course_model(joint, share_actor=share_actor, twin_critics=twin_critics)
    actor, critic = model.actor.mu, model.critic.q
    actors, critics = 1 if share_actor else 2, 2 * (1 + twin_critics)
    assert isinstance(actor.norm, MemberBatchNorm) and actor.norm.num_features == actors * 64
    assert isinstance(critic.norm, MemberBatchNorm) and critic.norm.num_features == critics * 64
    assert critic.weights[0].shape == (critics, 48, 64)  # the joint observation alone
    assert critic.weights[1].shape == (critics, 64 + 4, 32)  # the joint action joins here
    assert actor.weights[0].abs().max() <= 1 / np.sqrt(64) and actor.weights[-1].abs().max() <= 3e-3
    assert model.actor_target.training is False and model.critic_target.training is False


def test_default_networks_have_no_norm_and_take_the_action_first(joint):
    model = MADDPG("MlpPolicy", joint, policy_kwargs=dict(net_arch=[16]), **TINY)
    assert model.policy.norm is None and model.policy.course is False
    assert model.actor.mu.norm is None and model.critic.q.norm is None
    assert model.critic.q.weights[0].shape == (2, 48 + 4, 16)


def test_course_critic_i_sees_both_observations_and_both_actions(joint):
    model = course_model(joint)
    model.policy.set_training_mode(False)
    obs, actions = obs_batch(), th.zeros(8, 4, requires_grad=True)
    q = model.critic.q1_forward(obs, actions)
    assert q.shape == (8, 2)
    for i in (0, 1):
        g_obs, g_act = th.autograd.grad(q[:, i].sum(), (obs, actions), retain_graph=True)
        assert g_obs.abs().sum(0).min() > 0 and g_act.abs().sum(0).min() > 0


@pytest.mark.parametrize("train_mode", [False, True])
def test_first_q_per_head_matches_the_first_twin(joint, train_mode):
    model = course_model(joint, twin_critics=True)
    model.policy.set_training_mode(train_mode)
    obs, actions = obs_batch(n=16).detach(), th.rand(16, 4) * 2 - 1
    running = model.critic.q.norm.running_mean.view(4, 64)  # members: (twin, head)
    q_all = model.critic.all_q(obs, actions)[0]
    after_all = running.clone()
    q_heads = model.critic.first_q_per_head(obs, actions.expand(2, -1, -1))
    assert th.allclose(q_heads, q_all, atol=1e-6)
    if train_mode:  # the actor update evaluates the first twins alone: only their statistics move
        assert th.equal(running[2:], after_all[2:]) and not th.equal(running[:2], after_all[:2])
    q1 = model.critic.q1_forward(obs, actions)  # stock TD3's actor loss: the first twin alone too
    assert th.allclose(q1, q_all, atol=1e-6)
    if train_mode:
        assert th.equal(running[2:], after_all[2:])


@pytest.mark.parametrize("algo", [MADDPG, TD3])
def test_batch_norm_acts_on_running_statistics_and_targets_copy_them(joint, algo):
    model = course_model(joint, algo=algo, tau=0.1, **({"policy_delay": 1} if algo is TD3 else {}))
    model.learn(300)
    stats = model.actor.mu.norm.running_mean.clone()
    assert not th.allclose(stats, th.zeros_like(stats))  # training batches updated them
    obs = joint.reset()
    batch, _ = model.predict(obs, deterministic=True)
    alone = np.concatenate([model.predict(o[None], deterministic=True)[0] for o in obs])
    assert np.allclose(batch, alone, atol=1e-6)  # eval mode: a row's action is its own
    assert th.equal(model.actor.mu.norm.running_mean, stats)  # acting does not move them
    model.set_logger(configure(None, []))
    target_weight = model.critic_target.q.weights[0].detach().clone()
    model.train(gradient_steps=1, batch_size=32)
    for online, target in [(model.actor, model.actor_target), (model.critic, model.critic_target)]:
        o, t = online.state_dict(), target.state_dict()
        running = [k for k in o if "running_" in k]
        assert running and all(th.equal(o[k], t[k]) for k in running)  # copied, not averaged
    new_target = model.critic_target.q.weights[0].detach()
    assert th.allclose(new_target, 0.9 * target_weight + 0.1 * model.critic.q.weights[0].detach(), atol=1e-7)


@pytest.mark.parametrize(
    "make",
    [
        lambda env: course_model(env),
        lambda env: course_model(env, share_actor=True, twin_critics=True, policy_delay=2),
        lambda env: course_model(env, policy_kwargs={**COURSE, "norm": "layer"}),
        lambda env: course_model(env, algo=TD3),
        lambda env: course_model(env, algo=DDPG, policy_kwargs=dict(net_arch=[32], norm="batch")),
    ],
    ids=["maddpg", "matd3-shared", "maddpg-layer", "td3", "ddpg-norm-only"],
)
def test_course_save_load_round_trip(tmp_path, joint, make):
    model = make(joint)
    model.learn(300)
    model.save(tmp_path / "m.zip")
    loaded = type(model).load(tmp_path / "m.zip", env=joint, device="cpu")
    assert (loaded.policy.norm, loaded.policy.course) == (model.policy.norm, model.policy.course)
    a, b = model.policy.state_dict(), loaded.policy.state_dict()
    assert a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)  # running stats included
    obs = joint.reset()
    assert np.array_equal(
        model.predict(obs, deterministic=True)[0], loaded.predict(obs, deterministic=True)[0]
    )
    loaded.learn(100, reset_num_timesteps=False)
    if to_target_update := -loaded._n_updates % loaded.policy_delay:
        loaded.train(gradient_steps=to_target_update, batch_size=32)
    # The target statistics still follow the online ones: the loaded model's aliases are live.
    o, t = loaded.critic.state_dict(), loaded.critic_target.state_dict()
    assert all(th.equal(o[k], t[k]) for k in o if "running_" in k)


def test_bad_options_are_refused(joint):
    with pytest.raises(ValueError, match="norm='group'"):
        course_model(joint, policy_kwargs=dict(norm="group"))
    with pytest.raises(ValueError, match="critic needs at least 2 hidden layers"):
        course_model(joint, policy_kwargs=dict(net_arch=[16], course=True))


def test_course_entry_builds_the_course_maddpg():
    entry = read_entry(zoo_config_path("maddpg"), "course")[1]
    hp = resolve(entry, algorithms()["maddpg"], n_actions=4)
    kwargs = hp.algo_kwargs
    assert hp.n_envs == 1 and kwargs["share_actor"] is True
    assert kwargs["policy_kwargs"] == dict(net_arch=[128, 128], course=True, norm="batch")
    model = MADDPG(hp.policy, make_vec_env(TennisJointEnv, n_envs=1), **{**kwargs, "buffer_size": 1000})
    assert model.policy.course and isinstance(model.actor.mu.norm, MemberBatchNorm)
    assert model.critic.q.weights[1].shape == (2, 128 + 4, 128)
