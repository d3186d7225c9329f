"""MADDPG's policy: decentralised actors (one per agent) and centralised critics, batched.

Every group of same-shaped networks (the agents' actors, the critics of every agent and every
twin) is one :class:`BatchedMLP`: stacked weights and one batched matmul per layer, instead of a
Python loop over networks. That is what keeps a gradient step for both agents about as cheap as one
TD3 step (``benchmarks/maddpg_speed.py``).

``norm`` and ``course`` give them the networks of the Udacity course's agents, as
:class:`sb3_tennis.policies.CoursePolicy` does for DDPG and TD3: a normalisation layer after the
first hidden layer, the course's initialisation, and critics that take the joint action at their
second layer. Each member keeps its own normalisation statistics and affine parameters.
``local_critics`` gives each agent critics of its own observation and action only: independent
learners trained together.
"""

from __future__ import annotations

import math
from typing import Any

import torch as th
from gymnasium import spaces
from stable_baselines3.common.policies import BaseModel, BasePolicy
from stable_baselines3.common.type_aliases import PyTorchObs, Schedule
from stable_baselines3.td3.policies import TD3Policy
from torch import nn
from torch.nn import functional as F

from sb3_tennis.policies import OUTPUT_INIT, check_arch, check_norm, foreach_optimizer

AgentSplit = dict[str, list[list[int]]]  # {"observations": [[start, stop], ...], "actions": [...]}


def equal_split(obs_dim: int, act_dim: int, n_agents: int) -> AgentSplit:
    """Equal consecutive slices of the observation and of the action, one per agent."""
    if obs_dim % n_agents or act_dim % n_agents:
        raise ValueError(f"cannot split obs {obs_dim} and action {act_dim} equally between {n_agents} agents")
    o, a = obs_dim // n_agents, act_dim // n_agents
    return {
        "observations": [[i * o, (i + 1) * o] for i in range(n_agents)],
        "actions": [[i * a, (i + 1) * a] for i in range(n_agents)],
    }


def check_split(split: Any, obs_dim: int, act_dim: int) -> AgentSplit:
    """Validate an agent split against the spaces: per agent one observation and one action
    slice; the action slices tile the action in order, the observation slices lie inside it."""
    if not isinstance(split, dict) or set(split) != {"observations", "actions"}:
        raise ValueError(f"agent_split must be a dict with 'observations' and 'actions', got {split!r}")
    obs = [
        [int(s.start), int(s.stop)] if isinstance(s, slice) else [int(v) for v in s]
        for s in split["observations"]
    ]
    act = [
        [int(s.start), int(s.stop)] if isinstance(s, slice) else [int(v) for v in s] for s in split["actions"]
    ]
    if len(obs) != len(act) or len(obs) < 1:
        raise ValueError(f"agent_split has {len(obs)} observation slices but {len(act)} action slices")
    for lo, hi in obs:
        if not 0 <= lo < hi <= obs_dim:
            raise ValueError(f"observation slice [{lo}, {hi}) lies outside the observation (size {obs_dim})")
    if [lo for lo, _ in act] != [0] + [hi for _, hi in act[:-1]] or act[-1][1] != act_dim:
        raise ValueError(f"action slices {act} must tile the action (size {act_dim}) in order")
    return {"observations": obs, "actions": act}


class MemberBatchNorm(nn.BatchNorm1d):
    """BatchNorm with every member's own statistics and affine parameters: ``(k, batch, d)`` is
    normalised as ``(batch, k * d)`` with the first ``k`` members' share of one
    ``BatchNorm1d(members * d)``."""

    def __init__(self, members: int, dim: int) -> None:
        super().__init__(members * dim)
        self.members = members

    def forward(self, x: th.Tensor) -> th.Tensor:
        k, batch, d = x.shape
        stats = [self.running_mean, self.running_var, self.weight, self.bias]
        if k < self.members:  # views: F.batch_norm updates these members' running statistics in place
            stats = [t[: k * d] for t in stats]
        if self.training:
            self.num_batches_tracked.add_(1)
        flat = x.transpose(0, 1).reshape(batch, k * d)
        y = F.batch_norm(flat, *stats, self.training, self.momentum, self.eps)
        return y.reshape(batch, k, d).transpose(0, 1)


class MemberLayerNorm(nn.Module):
    """LayerNorm with every member's own affine parameters, on ``(k, batch, d)``."""

    def __init__(self, members: int, dim: int) -> None:
        super().__init__()
        self.weight = nn.Parameter(th.ones(members, 1, dim))
        self.bias = nn.Parameter(th.zeros(members, 1, dim))

    def forward(self, x: th.Tensor) -> th.Tensor:
        k = x.shape[0]
        w, b = (self.weight, self.bias) if k == self.weight.shape[0] else (self.weight[:k], self.bias[:k])
        return th.addcmul(b, F.layer_norm(x, x.shape[-1:]), w)


MEMBER_NORMS = {"batch": MemberBatchNorm, "layer": MemberLayerNorm}


class BatchedMLP(nn.Module):
    """``members`` MLPs of the same shape evaluated together: input ``(members, batch, in)``
    (or ``(batch, in)``, shared by all members) -> ``(members, batch, out)``.

    :param norm: ``"batch"``, ``"layer"`` or None: a normalisation after the first layer, before
        its activation, with each member's own statistics and affine parameters.
    :param course_init: the course's initialisation (hidden weights uniform in
        ``±1 / sqrt(out)``, output weights in ``±3e-3``); otherwise each member is initialised
        like ``nn.Linear``. Biases are ``nn.Linear``'s either way.
    :param extra_dim: the size of an extra input (``forward``'s ``extra``) joined to the first
        layer's output, as the second layer's input.
    """

    def __init__(
        self,
        members: int,
        in_dim: int,
        hidden: list[int],
        out_dim: int,
        activation_fn: type[nn.Module] = nn.ReLU,
        squash: bool = False,
        norm: str | None = None,
        course_init: bool = False,
        extra_dim: int = 0,
    ) -> None:
        super().__init__()
        check_norm(norm)
        if (norm or extra_dim) and not hidden:
            raise ValueError(f"norm={norm!r} and extra_dim={extra_dim} need at least one hidden layer")
        dims = [in_dim, *hidden, out_dim]
        fan_ins = dims[:-1]
        if extra_dim:
            fan_ins[1] += extra_dim
        self.members = members
        self.weights = nn.ParameterList()
        self.biases = nn.ParameterList()
        for i, (d_in, d_out) in enumerate(zip(fan_ins, dims[1:])):
            bound = 1 / math.sqrt(d_in)
            w_bound = bound
            if course_init:  # the course's hidden_init reads weight.size(0): nn.Linear's output size
                w_bound = OUTPUT_INIT if i == len(fan_ins) - 1 else 1 / math.sqrt(d_out)
            self.weights.append(nn.Parameter(th.empty(members, d_in, d_out).uniform_(-w_bound, w_bound)))
            self.biases.append(nn.Parameter(th.empty(members, 1, d_out).uniform_(-bound, bound)))
        self.norm = MEMBER_NORMS[norm](members, dims[1]) if norm else None
        self.activation = activation_fn()
        self.squash = squash

    def forward(self, x: th.Tensor, extra: th.Tensor | None = None, members: int | None = None) -> th.Tensor:
        """``extra``: ``(batch, extra_dim)`` or ``(members, batch, extra_dim)``, joined after the
        first layer; ``members``: evaluate only the first ``members`` networks."""
        k = members or self.members
        if x.dim() == 2:
            x = x.unsqueeze(0).expand(k, -1, -1)
        last = len(self.weights) - 1
        for i, (w, b) in enumerate(zip(self.weights, self.biases)):
            if k < self.members:  # a slice costs a copy in the backward pass: only when needed
                w, b = w[:k], b[:k]
            x = th.baddbmm(b, x, w)
            if i == 0 and self.norm is not None:
                x = self.norm(x)
            if i < last:
                x = self.activation(x)
            if i == 0 and extra is not None:
                x = th.cat([x, extra.expand(k, *extra.shape[-2:])], dim=2)
        return th.tanh(x) if self.squash else x


class DecentralizedActor(BasePolicy):
    """One deterministic actor per agent: actor i sees only its observation slice and outputs its
    action slice. With ``share_actor`` one set of weights serves every agent (their observations
    and actions must have the same sizes, as the rackets' mirrored frames do); its BatchNorm, if
    any, then takes its statistics over every agent's rows. ``norm`` and ``course``: as for
    :class:`MADDPGPolicy`."""

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        agent_split: AgentSplit,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        share_actor: bool = False,
        norm: str | None = None,
        course: bool = False,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, squash_output=True, **kwargs)
        self.agent_split, self.share_actor = agent_split, share_actor
        self.norm, self.course = check_norm(norm), course
        self.net_arch, self.activation_fn = net_arch, activation_fn
        obs_sizes = {hi - lo for lo, hi in agent_split["observations"]}
        act_sizes = {hi - lo for lo, hi in agent_split["actions"]}
        if len(obs_sizes) != 1 or len(act_sizes) != 1:
            raise ValueError(
                f"the agents' slices differ in size ({agent_split}); the batched actors need equal sizes"
            )
        self.n_agents = len(agent_split["actions"])
        index = th.tensor([list(range(lo, hi)) for lo, hi in agent_split["observations"]])
        self.register_buffer("obs_index", index, persistent=False)
        members = 1 if share_actor else self.n_agents
        self.mu = BatchedMLP(
            members,
            obs_sizes.pop(),
            net_arch,
            act_sizes.pop(),
            activation_fn,
            squash=True,
            norm=norm,
            course_init=course,
        )

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            agent_split=self.agent_split,
            net_arch=self.net_arch,
            activation_fn=self.activation_fn,
            share_actor=self.share_actor,
            norm=self.norm,
            course=self.course,
        )
        return data

    def agent_observations(self, obs: th.Tensor) -> th.Tensor:
        """``(batch, obs_dim)`` -> ``(n_agents, batch, obs_i)``."""
        return obs[:, self.obs_index].transpose(0, 1)

    def forward(self, obs: th.Tensor) -> th.Tensor:
        per_agent = self.agent_observations(obs.float())  # (agents, batch, obs_i)
        if self.share_actor:
            n, b, d = per_agent.shape
            actions = self.mu(per_agent.reshape(1, n * b, d)).reshape(n, b, -1)
        else:
            actions = self.mu(per_agent)
        return actions.transpose(0, 1).reshape(obs.shape[0], -1)  # agents' slices, in order

    def _predict(self, observation: PyTorchObs, deterministic: bool = False) -> th.Tensor:
        return self(observation)


class CentralizedCritics(BaseModel):
    """Critics that see every observation and every action: ``n_critics`` twins for each of
    ``n_heads`` reward streams (1 for SB3's TD3/DDPG on the team reward, one per agent for
    MADDPG). ``forward`` returns a tuple of ``n_critics`` tensors of shape ``(batch, n_heads)``,
    the shape SB3's TD3 expects when ``n_heads`` is 1. With ``course`` the joint observation alone
    enters the first layer and the joint action joins at the second (the course's critic);
    ``norm``: as for :class:`MADDPGPolicy`.

    :param local_split: the agent split (one head per agent): then head i's critics see only agent
        i's observation and action slices, ``Q_i(o_i, a_i)``: independent learners' critics.
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        net_arch: list[int],
        activation_fn: type[nn.Module] = nn.ReLU,
        n_critics: int = 2,
        n_heads: int = 1,
        norm: str | None = None,
        course: bool = False,
        local_split: AgentSplit | None = None,
        **kwargs: Any,
    ) -> None:
        super().__init__(observation_space, action_space, **kwargs)
        self.n_critics, self.n_heads, self.course = n_critics, n_heads, course
        obs_dim, act_dim = observation_space.shape[0], action_space.shape[0]
        members = n_critics * n_heads
        self.local = local_split is not None
        if local_split is not None:
            if len(local_split["actions"]) != n_heads:
                raise ValueError(
                    f"local critics need one reward stream per agent: n_heads {n_heads}, "
                    f"{len(local_split['actions'])} agents (MADDPG sets it; SB3's TD3 has one)"
                )
            obs_index, act_index = (
                th.tensor([list(range(lo, hi)) for lo, hi in local_split[k]])
                for k in ("observations", "actions")
            )
            heads = th.arange(members) % n_heads  # member m: twin m // n_heads of head m % n_heads
            self.register_buffer("obs_index", obs_index[heads], persistent=False)  # (members, obs_i)
            self.register_buffer("act_index", act_index[heads], persistent=False)  # (members, act_i)
            obs_dim, act_dim = obs_index.shape[1], act_index.shape[1]
        if course:
            net_arch = check_arch(net_arch, "critic")
            self.q = BatchedMLP(
                members, obs_dim, net_arch, 1, activation_fn, norm=norm, course_init=True, extra_dim=act_dim
            )
        else:
            self.q = BatchedMLP(members, obs_dim + act_dim, net_arch, 1, activation_fn, norm=norm)

    def q_members(self, obs: th.Tensor, actions: th.Tensor, members: int | None = None) -> th.Tensor:
        """``(members, batch, 1)`` for actions ``(batch, act)``, or ``(members, batch, act)``
        (one action batch per member)."""
        obs = obs.float()
        if self.local:  # each member's own agent's slices: (k, batch, obs_i) and (k, batch, act_i)
            k = members or self.n_critics * self.n_heads
            obs = obs[:, self.obs_index[:k]].transpose(0, 1)
            if actions.dim() == 2:
                actions = actions[:, self.act_index[:k]].transpose(0, 1)
            else:
                actions = actions.gather(2, self.act_index[:k].unsqueeze(1).expand(-1, actions.shape[1], -1))
        if self.course:
            return self.q(obs, extra=actions, members=members)
        if actions.dim() == 3 and obs.dim() == 2:
            obs = obs.unsqueeze(0).expand(actions.shape[0], -1, -1)
        return self.q(th.cat([obs, actions], dim=-1), members=members)

    def all_q(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``(n_critics, batch, n_heads)``: every twin of every head."""
        q = self.q_members(obs, actions)  # (critics * heads, batch, 1)
        return q.reshape(self.n_critics, self.n_heads, -1).transpose(1, 2)

    def first_q_per_head(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``(batch, n_heads)`` from the first twin only, head i evaluated on its own action
        batch ``actions[i]`` (``actions``: ``(n_heads, batch, act)``; MADDPG's actor update)."""
        return self.q_members(obs, actions, members=self.n_heads).squeeze(-1).transpose(0, 1)

    def forward(self, obs: th.Tensor, actions: th.Tensor) -> tuple[th.Tensor, ...]:
        return tuple(self.all_q(obs, actions))

    def q1_forward(self, obs: th.Tensor, actions: th.Tensor) -> th.Tensor:
        """``(batch, n_heads)`` from the first twin only (TD3's actor loss), as SB3's touches only
        its first critic: the other twins' BatchNorm statistics are not updated by the actor loss."""
        return self.first_q_per_head(obs, actions)


class MADDPGPolicy(TD3Policy):
    """Decentralised actors and centralised critics for the joint-action view.

    It plugs into SB3's stock ``TD3`` and ``DDPG`` (``TD3(MADDPGPolicy, joint_env)``): they then
    train decentralised actors against centralised critics on the team reward. :class:`MADDPG`
    uses it with one critic per agent, each on that agent's own reward.

    :param agent_split: the agents' observation and action slices, as the joint view's
        ``agent_split`` gives them; None splits both spaces equally between ``n_agents``.
    :param share_actor: one actor for every agent (through their mirrored frames).
    :param n_heads: reward streams of the critics (1: team reward; MADDPG sets one per agent).
    :param norm: ``"batch"`` (BatchNorm), ``"layer"`` (LayerNorm) or None: a normalisation after
        the first hidden layer of every actor and critic, each with its own statistics. With
        BatchNorm the actors act on running statistics (SB3's ``predict`` sets eval mode) and the
        target networks use the online networks' running statistics, copied at every target update.
    :param course: the course's networks (as :class:`sb3_tennis.policies.CoursePolicy`): the
        course's initialisation, and critics that take the joint action at their second layer
        (they then need at least two hidden layers). ``course=True, norm="batch"`` is the course's
        Tennis agent.
    :param local_critics: each agent's critics see only its own observation and action,
        ``Q_i(o_i, a_i)``, in place of everything: MADDPG then trains independent DDPG (or TD3)
        learners, simultaneously, from one buffer (the seed report's setup 3). Needs one reward
        stream per agent (MADDPG's ``n_heads``).
    :param kwargs: the other arguments of ``TD3Policy``; ``optimizer_kwargs`` defaults to
        ``{"foreach": True}`` (:func:`sb3_tennis.policies.foreach_optimizer`).
    """

    def __init__(
        self,
        observation_space: spaces.Box,
        action_space: spaces.Box,
        lr_schedule: Schedule,
        net_arch: list[int] | dict[str, list[int]] | None = None,
        activation_fn: type[nn.Module] = nn.ReLU,
        agent_split: AgentSplit | None = None,
        n_agents: int = 2,
        share_actor: bool = False,
        n_critics: int = 2,
        n_heads: int = 1,
        norm: str | None = None,
        course: bool = False,
        local_critics: bool = False,
        **kwargs: Any,
    ) -> None:
        obs_dim, act_dim = observation_space.shape[0], action_space.shape[0]
        if agent_split is None:
            agent_split = equal_split(obs_dim, act_dim, n_agents)
        self.agent_split = check_split(agent_split, obs_dim, act_dim)
        self.share_actor, self.n_heads = share_actor, n_heads
        self.norm, self.course, self.local_critics = check_norm(norm), course, bool(local_critics)
        super().__init__(
            observation_space,
            action_space,
            lr_schedule,
            [256, 256] if net_arch is None else net_arch,
            activation_fn,
            n_critics=n_critics,
            **foreach_optimizer(kwargs),
        )

    def make_actor(self, features_extractor: Any = None) -> DecentralizedActor:
        return DecentralizedActor(
            self.observation_space,
            self.action_space,
            self.agent_split,
            self.actor_kwargs["net_arch"],
            self.activation_fn,
            self.share_actor,
            self.norm,
            self.course,
        ).to(self.device)

    def make_critic(self, features_extractor: Any = None) -> CentralizedCritics:
        return CentralizedCritics(
            self.observation_space,
            self.action_space,
            self.critic_kwargs["net_arch"],
            self.activation_fn,
            self.critic_kwargs["n_critics"],
            self.n_heads,
            self.norm,
            self.course,
            self.agent_split if self.local_critics else None,
        ).to(self.device)

    def _get_constructor_parameters(self) -> dict[str, Any]:
        data = super()._get_constructor_parameters()
        data.update(
            agent_split=self.agent_split,
            share_actor=self.share_actor,
            n_heads=self.n_heads,
            norm=self.norm,
            course=self.course,
            local_critics=self.local_critics,
        )
        return data


MlpPolicy = MADDPGPolicy
