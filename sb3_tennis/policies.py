"""Course-style networks for SB3's DDPG and TD3: ``CoursePolicy``.

The networks of the Udacity deep-RL course's DDPG agents (``ddpg-bipedal/model.py``), which most
published Tennis solutions start from, differ from SB3's ``MlpPolicy`` in three ways:

- a normalisation layer after the first hidden layer (BatchNorm in the course's Tennis agents);
- the critic sees the state alone in its first layer and takes the action at its second;
- the course's initialisation: hidden weights uniform in ``±1 / sqrt(weight.size(0))`` (the
  course's ``hidden_init``, which reads the layer's output size), output weights in ``±3e-3``.

``CoursePolicy`` is SB3's ``TD3Policy`` with those networks, so ``DDPG("CoursePolicy", env)`` and
``TD3("CoursePolicy", env)`` train it and ``save``/``load`` restore it. With BatchNorm the policy
acts on the running statistics (SB3's ``predict`` puts the policy in eval mode, as the course code
puts its actor in eval mode to act); gradient steps use the batch's statistics (SB3's ``train``
puts the policy in training mode), and the target networks, always in eval mode, use running
statistics copied from the online networks at each soft update of the targets (every
``policy_delay`` gradient steps, as in SB3: every step for DDPG).

Importing this module registers ``CoursePolicy`` in ``DDPG.policy_aliases`` and
``TD3.policy_aliases``, so a zoo entry can name it as ``policy: CoursePolicy``.
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3 import DDPG, TD3
from stable_baselines3.common.policies import ContinuousCritic
from stable_baselines3.common.preprocessing import get_action_dim
from stable_baselines3.common.type_aliases import Schedule
from stable_baselines3.td3.policies import Actor, TD3Policy
from torch import nn

NORMS = {"batch": nn.BatchNorm1d, "layer": nn.LayerNorm, None: None}
OUTPUT_INIT = 3e-3


def course_init(layer: nn.Linear, output: bool = False) -> nn.Linear:
    """The course's ``reset_parameters``: weights uniform in ``±1 / sqrt(weight.size(0))`` for a
    hidden layer, ``±3e-3`` for an output layer; the bias keeps PyTorch's default."""
    bound = OUTPUT_INIT if output else 1 / math.sqrt(layer.weight.shape[0])
    nn.init.uniform_(layer.weight, -bound, bound)
    return layer


def foreach_optimizer(kwargs: dict[str, Any]) -> dict[str, Any]:
    """``kwargs`` of a ``TD3Policy`` with ``optimizer_kwargs`` defaulting to ``{"foreach": True}``:
    PyTorch's multi-tensor Adam, which it picks by itself on a GPU only. On a CPU it gives the same
    updates as its per-tensor loop, bit for bit, in fewer operations (faster on small networks)."""
    optimizer_kwargs = kwargs.get("optimizer_kwargs") or {}
    if "foreach" not in optimizer_kwargs and "fused" not in optimizer_kwargs:
        optimizer_kwargs = {**optimizer_kwargs, "foreach": True}
    return {**kwargs, "optimizer_kwargs": optimizer_kwargs}


def check_norm(norm: str | None) -> str | None:
    if norm not in NORMS:
        raise ValueError(f"norm={norm!r}; expected one of {list(NORMS)}")
    return norm


def first_layer(in_dim: int, units: int, norm: str | None, activation_fn: type[nn.Module]) -> nn.Sequential:
    """Linear, then the normalisation (if any), then the activation."""
    layers: list[nn.Module] = [course_init(nn.Linear(in_dim, units))]
    if NORMS[norm] is not None:
        layers.append(NORMS[norm](units))
    return nn.Sequential(*layers, activation_fn())


def hidden_layers(dims: list[int], activation_fn: type[nn.Module]) -> list[nn.Module]:
    layers: list[nn.Module] = []
    for d_in, d_out in zip(dims[:-1], dims[1:]):
        layers += [course_init(nn.Linear(d_in, d_out)), activation_fn()]
    return layers


def check_arch(net_arch: list[int], what: str) -> list[int]:
    if len(net_arch) < 1 + (what == "critic"):
        raise ValueError(
            f"the course-style {what} needs at least {1 + (what == 'critic')} hidden layers, got {net_arch}"
        )
    return net_arch


class CourseActor(Actor):
    """SB3's TD3 actor with the course's network: Linear-norm-activation, further hidden layers,
    a ``±3e-3`` output layer and tanh."""

    def __init__(self, *args: Any, norm: str | None = "batch", **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.norm = check_norm(norm)
        arch = check_arch(self.net_arch, "actor")
        self.mu = nn.Sequential(
            first_layer(self.features_dim, arch[0], norm, self.activation_fn),
            *hidden_layers(arch, self.activation_fn),
            course_init(nn.Linear(arch[-1], get_action_dim(self.action_space)), output=True),
            nn.Tanh(),
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "norm": self.norm}


class CourseQNetwork(nn.Module):
    """Q(s, a) with the action entering at the second layer: ``first(s)``, concatenated with ``a``,
    then the remaining hidden layers and a ``±3e-3`` output."""

    def __init__(
        self, obs_dim: int, action_dim: int, net_arch: list[int], norm: str | None, activation_fn: type
    ) -> None:
        super().__init__()
        self.first = first_layer(obs_dim, net_arch[0], norm, activation_fn)
        dims = [net_arch[0] + action_dim, *net_arch[1:]]
        self.rest = nn.Sequential(
            *hidden_layers(dims, activation_fn), course_init(nn.Linear(dims[-1], 1), output=True)
        )

    def forward(self, features: th.Tensor, actions: th.Tensor) -> th.Tensor:
        return self.rest(th.cat([self.first(features), actions], dim=1))


class CourseCritic(ContinuousCritic):
    """SB3's ``ContinuousCritic`` (``n_critics`` twins) made of :class:`CourseQNetwork`."""

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        net_arch: list[int],
        features_extractor: nn.Module,
        features_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        norm: str | None = "batch",
        **kwargs: Any,
    ) -> None:
        super().__init__(
            observation_space,
            action_space,
            net_arch,
            features_extractor,
            features_dim,
            activation_fn,
            **kwargs,
        )
        self.norm = check_norm(norm)
        check_arch(net_arch, "critic")
        self.q_networks = []
        for idx in range(self.n_critics):
            q_net = CourseQNetwork(features_dim, get_action_dim(action_space), net_arch, norm, activation_fn)
            self.add_module(f"qf{idx}", q_net)  # replaces SB3's plain MLP of the same name
            self.q_networks.append(q_net)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        with th.set_grad_enabled(not self.share_features_extractor):
            features = self.extract_features(obs, self.features_extractor)
        return tuple(q_net(features, actions) for q_net in self.q_networks)

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        with th.no_grad():
            features = self.extract_features(obs, self.features_extractor)
        return self.q_networks[0](features, actions)


class CoursePolicy(TD3Policy):
    """SB3's ``TD3Policy`` with the course's networks (see the module docstring).

    :param observation_space: Observation space
    :param action_space: Action space
    :param lr_schedule: Learning rate schedule (could be constant)
    :param net_arch: The hidden layers, as for ``MlpPolicy`` (a list for both networks, or
        ``dict(pi=[...], qf=[...])``); the critic needs at least two. Default ``[128, 128]``.
    :param norm: ``"batch"`` (BatchNorm, the course's Tennis agents), ``"layer"`` (LayerNorm) or
        None, after the first hidden layer of the actor and of every critic.
    :param kwargs: the other arguments of ``TD3Policy`` (``activation_fn``, ``n_critics``,
        ``optimizer_class``, ...); ``optimizer_kwargs`` defaults to ``{"foreach": True}``
        (:func:`foreach_optimizer`).
    """

    def __init__(
        self,
        observation_space: spaces.Space,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        norm: str | None = "batch",
        **kwargs: Any,
    ) -> None:
        self.norm = check_norm(norm)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            [128, 128] if net_arch is None else net_arch,
            **foreach_optimizer(kwargs),
        )

    def make_actor(self, features_extractor: Any = None) -> CourseActor:
        actor_kwargs = self._update_features_extractor(self.actor_kwargs, features_extractor)
        return CourseActor(**actor_kwargs, norm=self.norm).to(self.device)

    def make_critic(self, features_extractor: Any = None) -> CourseCritic:
        critic_kwargs = self._update_features_extractor(self.critic_kwargs, features_extractor)
        return CourseCritic(**critic_kwargs, norm=self.norm).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        return {**super()._get_constructor_parameters(), "norm": self.norm}


for _algo in (DDPG, TD3):
    _algo.policy_aliases["CoursePolicy"] = CoursePolicy
