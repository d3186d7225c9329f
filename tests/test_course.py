# ruff: noqa: NPY002  (the noise draws from NumPy's global generator, as SB3's own noises do)
"""The course's exploration noise and the course-style networks (``CoursePolicy``)."""

import numpy as np
import pytest
import torch as th
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.callbacks import BaseCallback
from stable_baselines3.common.noise import VectorizedActionNoise
from torch import nn

from sb3_tennis.callbacks import (
    ActionNoiseCallback,
    CourseOUActionNoise,
    GradientStepsCallback,
    UpdatesPerEpisodeCallback,
)
from sb3_tennis.config import read_entry, resolve
from sb3_tennis.policies import CoursePolicy
from sb3_tennis.train import algorithms, zoo_config_path
from sb3_tennis.wrappers import TennisSharedVecEnv

TINY = dict(learning_starts=40, batch_size=16, buffer_size=1000, device="cpu", seed=0)


def shared_env(n_courts=2):
    env = TennisSharedVecEnv(n_courts)
    env.seed(0)
    return env


# --- the course's noise ------------------------------------------------------------------------


@pytest.mark.parametrize("sigma, theta", [(0.15, 0.2), (0.1, 0.15)])
def test_course_ou_drifts_to_sigma_over_two_theta_and_stays_positive(sigma, theta):
    np.random.seed(0)
    noise = CourseOUActionNoise(2, sigma, theta)
    samples = np.array([noise() for _ in range(20_000)])
    assert (samples > 0).all()  # uniform increments on [0, 1): the process never goes below 0
    assert samples[1000:].mean(axis=0) == pytest.approx([sigma / (2 * theta)] * 2, rel=0.02)
    # A Gaussian OU process at the same sigma and theta would have mean 0.
    assert samples[1000:].mean() > 0.3


def test_course_ou_is_the_course_recursion_and_resets_to_zero():
    np.random.seed(3)
    u1, u2 = np.random.random(3), np.random.random(3)
    np.random.seed(3)
    noise = CourseOUActionNoise(3, sigma=0.2, theta=0.15)
    first, second = noise(), noise()
    assert np.allclose(first, 0.2 * u1)  # from x = 0: dx = theta * (0 - 0) + sigma * U[0, 1)
    assert np.allclose(second, first + 0.15 * (0 - first) + 0.2 * u2)
    for _ in range(50):
        noise()
    noise.reset()
    assert np.array_equal(noise.state, np.zeros(3))


def test_course_ou_one_process_per_row_each_reset_alone():
    np.random.seed(0)
    vec = VectorizedActionNoise(CourseOUActionNoise(2, 0.2, 0.15), n_envs=3)
    for _ in range(30):
        vec()
    vec.reset(indices=[1])  # what SB3 does for a row whose episode ended
    states = [n.state for n in vec.noises]
    assert np.array_equal(states[1], np.zeros(2))
    assert (states[0] > 0).all() and (states[2] > 0).all()


def test_noise_callback_installs_course_ou_per_row_and_decays_its_sigma():
    env = shared_env()
    model = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), **TINY)
    cb = ActionNoiseCallback("course-ou", sigma=0.15, theta=0.2, final_sigma=0.05, decay_steps=100)
    model.learn(200, callback=cb)
    noises = model.action_noise.noises
    assert len(noises) == env.num_envs
    assert all(isinstance(n, CourseOUActionNoise) and n._theta == 0.2 for n in noises)
    assert np.allclose(noises[0]._sigma, 0.05)


def test_a_noise_pull_that_would_diverge_or_never_pull_is_refused():
    for noise_type, kwargs, message in [
        (
            "course-ou",
            {"theta": 2.5},
            r"theta = 2.5: expected > 0 and < 2 \(each step multiplies the noise by 1 - th",
        ),
        ("ornstein-uhlenbeck", {"theta": 0.5, "dt": 4}, r"theta \* dt = 2: expected > 0 and < 2"),
        ("course-ou", {"theta": 0}, r"theta = 0: .*\(each step adds to the noise and never pulls it back"),
        ("ornstein-uhlenbeck", {"theta": 0}, r"theta \* dt = 0: expected > 0 and < 2"),
    ]:
        with pytest.raises(ValueError, match=message):
            ActionNoiseCallback(noise_type, **kwargs)
    ActionNoiseCallback("course-ou", theta=1.9, dt=4)  # course-ou has no dt
    ActionNoiseCallback("normal", theta=5)  # nor any pull


def test_seed_report_entry_uses_the_course_noise():
    entry = read_entry(zoo_config_path("ddpg"), "seed-report")[1]
    (noise,) = [c["sb3_tennis.callbacks.ActionNoiseCallback"] for c in entry["callback"]]
    assert noise["noise_type"] == "course-ou" and noise["sigma"] == 0.15 and noise["theta"] == 0.2


# --- course-style networks ---------------------------------------------------------------------


@pytest.mark.parametrize("algo", [DDPG, TD3])
def test_course_policy_networks_have_the_course_layout(algo):
    env = shared_env()
    model = algo("CoursePolicy", env, policy_kwargs=dict(net_arch=[64, 32]), **TINY)
    policy = model.policy
    assert isinstance(policy, CoursePolicy)
    first = policy.actor.mu[0]
    assert [type(m) for m in first] == [nn.Linear, nn.BatchNorm1d, nn.ReLU]
    out = policy.actor.mu[-2]
    assert out.weight.abs().max() <= 3e-3
    assert first[0].weight.abs().max() <= 1 / np.sqrt(64)  # the course's hidden_init: 1/sqrt(size(0))
    n_critics = 1 if algo is DDPG else 2
    assert len(policy.critic.q_networks) == n_critics
    for q in policy.critic.q_networks:
        assert q.first[0].in_features == 24  # the state alone in the critic's first layer
        assert q.rest[0].in_features == 64 + 2  # the action joins at the second layer
        assert isinstance(q.first[1], nn.BatchNorm1d)


@pytest.mark.parametrize("norm, layer", [("layer", nn.LayerNorm), (None, None)])
def test_course_policy_norm_choice(norm, layer):
    model = DDPG("CoursePolicy", shared_env(), policy_kwargs=dict(norm=norm), **TINY)
    kinds = [type(m) for m in model.policy.actor.mu[0]]
    assert kinds == ([nn.Linear, layer, nn.ReLU] if layer else [nn.Linear, nn.ReLU])
    with pytest.raises(ValueError, match="norm='group'"):
        DDPG("CoursePolicy", shared_env(), policy_kwargs=dict(norm="group"), **TINY)


def test_course_policy_acts_on_running_statistics_and_learns_them():
    env = shared_env()
    model = DDPG("CoursePolicy", env, **TINY)
    bn = model.policy.actor.mu[0][1]
    model.learn(300)
    stats = bn.running_mean.clone()
    assert not th.allclose(stats, th.zeros_like(stats))  # training batches updated them
    obs = env.reset()
    batch, _ = model.predict(obs, deterministic=True)
    alone = np.concatenate([model.predict(o[None], deterministic=True)[0] for o in obs])
    # Eval mode: each row's action is independent of the rest of the batch (batch statistics
    # would mix the rows, and fail outright on a batch of one).
    assert np.allclose(batch, alone, atol=1e-6)
    assert th.equal(bn.running_mean, stats)  # acting does not move the statistics
    assert model.policy.actor_target.mu[0][1].training is False


@pytest.mark.parametrize("algo", [DDPG, TD3])
def test_course_policy_save_load_round_trip(algo, tmp_path):
    env = shared_env()
    model = algo("CoursePolicy", env, policy_kwargs=dict(norm="batch"), **TINY)
    model.learn(200)
    model.save(tmp_path / "m.zip")
    loaded = algo.load(tmp_path / "m.zip", env=env, device="cpu")
    assert isinstance(loaded.policy, CoursePolicy) and loaded.policy.norm == "batch"
    a, b = model.policy.state_dict(), loaded.policy.state_dict()
    assert a.keys() == b.keys() and all(th.equal(a[k], b[k]) for k in a)  # running stats included
    obs = env.reset()
    assert np.array_equal(model.predict(obs)[0], loaded.predict(obs)[0])
    loaded.learn(100)  # and it trains on from there


def test_course_policy_adam_is_multi_tensor_with_the_same_updates_as_the_loop():
    fused = DDPG("CoursePolicy", shared_env(), policy_kwargs=dict(optimizer_kwargs={"fused": True}), **TINY)
    assert (
        fused.policy.actor.optimizer.defaults["fused"]
        and not fused.policy.actor.optimizer.defaults["foreach"]
    )
    models = {}
    for name, kwargs in (("default", None), ("loop", {"foreach": False})):
        models[name] = DDPG("CoursePolicy", shared_env(), policy_kwargs=dict(optimizer_kwargs=kwargs), **TINY)
        models[name].learn(300)  # each seeded at its creation, then trained
    for name, foreach in (("default", True), ("loop", False)):
        for net in (models[name].policy.actor, models[name].policy.critic):
            assert net.optimizer.defaults["foreach"] is foreach
    a, b = models["default"].policy.state_dict(), models["loop"].policy.state_dict()
    assert models["default"]._n_updates > 0 and all(th.equal(a[k], b[k]) for k in a)  # bit for bit


def test_course_entry_trains_through_the_project_loader():
    entry = read_entry(zoo_config_path("ddpg"), "course")[1]
    hp = resolve(entry, algorithms()["ddpg"])
    assert hp.policy == "CoursePolicy" and hp.algo_kwargs["policy_kwargs"]["norm"] == "batch"
    model = DDPG(hp.policy, shared_env(1), **{**hp.algo_kwargs, "buffer_size": 1000}, device="cpu")
    assert isinstance(model.policy, CoursePolicy)


def test_gradient_steps_schedule_sets_the_updates_per_step():
    env = shared_env(1)
    model = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), gradient_steps=1, **TINY)
    cb = GradientStepsCallback({0: 3, 100: 1})
    model.learn(100, callback=cb)  # 50 env steps of 2 rows; updates after timestep 40 (step 21 on)
    assert model.gradient_steps == 1 and cb.gradient_steps_at(99) == 3
    assert model._n_updates == 29 * 3 + 1  # steps 21-49 at 3 updates, step 50 (timestep 100) at 1
    model.learn(100, callback=cb, reset_num_timesteps=False)
    assert model._n_updates == 88 + 50  # 1 per env step from timestep 100 on
    for bad in ({10: 2}, {0: 0}, {}):
        with pytest.raises(ValueError, match="schedule="):
            GradientStepsCallback(bad)


def test_updates_per_episode_follow_the_mean_episode_length():
    cb = UpdatesPerEpisodeCallback(200, max_per_step=32, window=2)
    assert cb.gradient_steps() == 32  # before any episode: the most per step
    cb.lengths.extend([10, 30])
    assert cb.gradient_steps() == 10  # 200 updates over episodes of 20 steps
    cb.lengths.extend([1000, 1000])
    assert cb.gradient_steps() == 1  # rallies: at least 1 per step
    env = shared_env(1)
    model = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[16]), **TINY)
    cb = UpdatesPerEpisodeCallback(60, max_per_step=8, window=3)
    model.learn(300, callback=cb)
    assert len(cb.lengths) == 3 and model.gradient_steps == min(8, max(1, round(60 * 3 / sum(cb.lengths))))
    with pytest.raises(ValueError, match="updates=0"):
        UpdatesPerEpisodeCallback(0)


class EpisodeCount(BaseCallback):
    def _on_step(self) -> bool:
        self.n = getattr(self, "n", 0) + sum("episode_length" in info for info in self.locals["infos"])
        return True


@pytest.mark.parametrize("n_courts, train_freq", [(4, 1), (2, 3)])
def test_the_budget_per_episode_holds_for_several_courts_and_train_freq(n_courts, train_freq):
    env, kwargs = shared_env(n_courts), {**TINY, "learning_starts": 0, "train_freq": train_freq}
    model = DDPG("MlpPolicy", env, policy_kwargs=dict(net_arch=[8]), **kwargs)
    budget, count = UpdatesPerEpisodeCallback(30, max_per_step=16, window=20), EpisodeCount()
    model.learn(1200, callback=[budget, count])  # episodes of 15 steps (a dropped serve): 2 a court step
    assert budget.courts == n_courts and budget.train_freq == train_freq
    # 30 updates a court episode (the first ones at 16 a step); counted per row, 15 or fewer
    assert count.n >= 30 and 27 < model._n_updates / count.n < 36


def test_the_budget_per_episode_goes_on_after_save_and_load(tmp_path):
    model = DDPG("MlpPolicy", shared_env(1), policy_kwargs=dict(net_arch=[8]), **TINY)
    model.learn(200, callback=UpdatesPerEpisodeCallback(20, max_per_step=4, window=3))
    lengths = list(model.episode_lengths)
    assert len(lengths) == 3
    model.save(tmp_path / "m.zip")
    loaded = DDPG.load(tmp_path / "m.zip", env=shared_env(1), device="cpu")
    cb = UpdatesPerEpisodeCallback(20, max_per_step=4, window=3)
    loaded.learn(2, callback=cb, reset_num_timesteps=False)  # a resumed run: not at the most per step
    assert list(cb.lengths) == lengths and loaded.episode_lengths is cb.lengths
    assert loaded.gradient_steps == round(20 * 3 / sum(lengths)) < 4


def test_the_budget_per_episode_needs_train_freq_in_steps():
    model = DDPG(
        "MlpPolicy", shared_env(1), policy_kwargs=dict(net_arch=[8]), train_freq=(1, "episode"), **TINY
    )
    with pytest.raises(ValueError, match="needs train_freq in steps; the model has 1 episode"):
        model.learn(10, callback=UpdatesPerEpisodeCallback(200))


def test_an_empty_net_arch_is_refused_not_replaced_by_the_default():
    with pytest.raises(ValueError, match=r"needs at least 1 hidden layers, got \[\]"):
        DDPG(CoursePolicy, shared_env(1), policy_kwargs=dict(net_arch=[]))
