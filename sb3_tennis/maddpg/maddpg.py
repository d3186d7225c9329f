"""MADDPG: Lowe et al. 2017, "Multi-Agent Actor-Critic for Mixed Cooperative-Competitive
Environments" (https://arxiv.org/abs/1706.02275), with the TD3 refinements as flags (MATD3)."""

from __future__ import annotations

import warnings
from typing import Any, ClassVar

import numpy as np
import torch as th
from gymnasium import spaces
from stable_baselines3 import TD3
from stable_baselines3.common.buffers import ReplayBuffer
from stable_baselines3.common.noise import ActionNoise
from stable_baselines3.common.policies import BasePolicy
from stable_baselines3.common.type_aliases import GymEnv, ReplayBufferSamples, Schedule
from stable_baselines3.common.utils import polyak_update
from torch.nn import functional as F

from sb3_tennis.maddpg.policies import MADDPGPolicy, check_split
from sb3_tennis.safeload import N_STEPS_IGNORED_WARNING


class MultiAgentReplayBuffer(ReplayBuffer):
    """A replay buffer that also keeps every agent's own reward, read from ``info["rewards"]``
    (the joint view puts them there). Samples carry them as ``rewards`` of shape
    ``(batch, n_agents)``; the team reward SB3 passes in is not used.

    ``n_steps`` > 1 gives n-step returns as SB3's ``NStepReplayBuffer`` computes them, for each
    agent's own reward: the rewards of a sample's transition and the ``n_steps - 1`` after it,
    discounted by ``gamma`` and cut at the first that ends its episode (or at the newest one
    stored), with the observation after the last of them and ``discounts`` = ``gamma`` ** their
    number.
    """

    def __init__(
        self, *args: Any, n_agents: int = 2, n_steps: int = 1, gamma: float = 0.99, **kwargs: Any
    ) -> None:
        super().__init__(*args, **kwargs)
        if not (isinstance(n_steps, (int, np.integer)) and n_steps >= 1):
            raise ValueError(f"n_steps={n_steps!r}: expected an integer >= 1")
        if n_steps > 1 and self.optimize_memory_usage:
            raise ValueError("n_steps > 1 needs optimize_memory_usage=False (as SB3's NStepReplayBuffer)")
        self.n_agents, self.n_steps, self.gamma = n_agents, int(n_steps), gamma
        self.agent_rewards = np.zeros((self.buffer_size, self.n_envs, n_agents), dtype=np.float32)

    def add(self, obs, next_obs, action, reward, done, infos: list[dict[str, Any]]) -> None:
        try:
            rewards = np.array([info["rewards"] for info in infos], dtype=np.float32)
        except KeyError:
            raise ValueError(
                "MADDPG needs each agent's reward in info['rewards'] (the joint view gives them); "
                f"got info keys {sorted(infos[0])}"
            ) from None
        if rewards.shape != (self.n_envs, self.n_agents):
            raise ValueError(f"info['rewards'] has shape {rewards.shape[1:]}, expected ({self.n_agents},)")
        self.agent_rewards[self.pos] = rewards
        super().add(obs, next_obs, action, reward, done, infos)

    def _get_samples(self, batch_inds: np.ndarray, env=None) -> ReplayBufferSamples:
        # SB3's global-RNG sampling, as in ReplayBuffer._get_samples (seeded by the model's seed)
        env_indices = np.random.randint(0, high=self.n_envs, size=(len(batch_inds),))  # noqa: NPY002
        if self.n_steps > 1:
            return self._n_step_samples(batch_inds, env_indices, env)
        if self.optimize_memory_usage:
            next_obs = self.observations[(batch_inds + 1) % self.buffer_size, env_indices, :]
        else:
            next_obs = self.next_observations[batch_inds, env_indices, :]
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(next_obs, env),
            (self.dones[batch_inds, env_indices] * (1 - self.timeouts[batch_inds, env_indices])).reshape(
                -1, 1
            ),
            self._normalize_reward(self.agent_rewards[batch_inds, env_indices], env),  # VecNormalize's
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))

    def _n_step_samples(
        self, batch_inds: np.ndarray, env_indices: np.ndarray, env=None
    ) -> ReplayBufferSamples:
        steps = np.arange(self.n_steps)
        indices = (batch_inds[:, None] + steps) % self.buffer_size  # (batch, n_steps)
        rows = env_indices[:, None]
        newest = (self.pos - 1) % self.buffer_size  # its successor is not stored yet: a cut
        ends = np.logical_or(self.dones[indices, rows], self.timeouts[indices, rows]) | (indices == newest)
        last = np.where(ends.any(axis=1), ends.argmax(axis=1), self.n_steps - 1)  # the final step kept
        kept = steps <= last[:, None]  # (batch, n_steps)
        weights = (self.gamma ** steps.astype(np.float32) * kept)[:, :, None]  # SB3's float32 powers
        rewards = self._normalize_reward(self.agent_rewards[indices, rows], env)  # (batch, n_steps, agents)
        final = (batch_inds + last) % self.buffer_size
        data = (
            self._normalize_obs(self.observations[batch_inds, env_indices, :], env),
            self.actions[batch_inds, env_indices, :],
            self._normalize_obs(self.next_observations[final, env_indices, :], env),
            (self.dones[final, env_indices] * (1 - self.timeouts[final, env_indices])).reshape(-1, 1),
            (rewards * weights).sum(axis=1),  # (batch, agents)
            self.gamma ** kept.sum(axis=1, keepdims=True).astype(np.float32),
        )
        return ReplayBufferSamples(*tuple(map(self.to_torch, data)))


class MADDPG(TD3):
    """Multi-Agent Deep Deterministic Policy Gradient (MADDPG), for the joint-action view.
    Multi-Agent Actor-Critic for Mixed Cooperative-Competitive Environments.

    Paper: https://arxiv.org/abs/1706.02275 (Lowe et al. 2017)
    MATD3, its TD3 refinements: https://arxiv.org/abs/1910.01465 (Ackermann et al. 2019)

    Each agent i has a decentralised actor mu_i(o_i) and a centralised critic
    Q_i(o_1, o_2, a_1, a_2) trained on its own reward r_i, with target networks and soft updates.
    Actor i is updated through its own critic, with the other agents' actions from the replay
    buffer (as in the paper). All agents' networks are batched (:class:`BatchedMLP`). The agent
    split is read from the env's ``agent_split`` attribute (:class:`sb3_tennis.wrappers.TennisJointEnv`)
    or from ``policy_kwargs=dict(agent_split=...)``; each agent's reward from ``info["rewards"]``.

    The defaults are the paper's, not TD3's: one critic per agent (``twin_critics=False``), no
    target policy smoothing (``target_policy_noise=0.0``) and the actors updated on every critic
    update (``policy_delay=1``). MATD3 = ``twin_critics=True, target_policy_noise=0.2,
    policy_delay=2``.

    :param policy: The policy model to use (``"MlpPolicy"`` or :class:`MADDPGPolicy`, or a subclass)
    :param env: The environment to learn from (if registered in Gym, can be str): a view with an
        ``agent_split`` that puts every agent's reward in ``info["rewards"]`` (the joint view)
    :param learning_rate: learning rate for adam optimizer,
        the same learning rate will be used for all networks (actors and critics)
        it can be a function of the current progress remaining (from 1 to 0)
    :param buffer_size: size of the replay buffer
    :param learning_starts: how many steps of the model to collect transitions for before learning starts
    :param batch_size: Minibatch size for each gradient update
    :param tau: the soft update coefficient ("Polyak update", between 0 and 1)
    :param gamma: the discount factor
    :param train_freq: Update the model every ``train_freq`` steps. Alternatively pass a tuple of
        frequency and unit like ``(5, "step")`` or ``(2, "episode")``.
    :param gradient_steps: How many gradient steps to do after each rollout (see ``train_freq``)
        Set to ``-1`` means to do as many gradient steps as steps done in the environment
        during the rollout.
    :param action_noise: the action noise type (None by default), this can help
        for hard exploration problem. Cf common.noise for the different action noise type.
    :param replay_buffer_class: Replay buffer class to use. If ``None``,
        :class:`MultiAgentReplayBuffer`, which keeps every agent's own reward; another class must
        take its ``n_agents`` keyword and sample rewards of shape ``(batch, n_agents)``.
    :param replay_buffer_kwargs: Keyword arguments to pass to the replay buffer on creation
        (``n_agents`` is set from the agent split, and ``n_steps`` and ``gamma`` unless ``n_steps`` is 1).
    :param n_steps: n-step returns, each agent's own (as TD3's ``n_steps``, through
        :class:`MultiAgentReplayBuffer`; another ``replay_buffer_class`` must take ``n_steps`` and
        ``gamma`` to use it). 1 (the default): one-step targets, as in the paper.
    :param twin_critics: Two critics per agent, the target takes their minimum (TD3's clipped
        double Q). Off by default (the paper's single critic).
    :param target_policy_noise: Standard deviation of Gaussian noise added to target policy
        (smoothing noise); 0 (the default) turns it off.
    :param target_noise_clip: Limit for absolute value of target policy smoothing noise.
    :param policy_delay: Policy and target networks will only be updated once every policy_delay steps
        per training steps. The Q values will be updated policy_delay more often (update every training
        step). 1 by default: the actors and targets are updated on every critic update, as in the paper.
    :param share_actor: One actor for every agent, acting through each agent's own mirrored frame.
    :param policy_kwargs: additional arguments to be passed to the policy on creation
        (see :class:`MADDPGPolicy`: ``net_arch``, ``norm``, ``course``, ``agent_split``, ...)
    :param tensorboard_log: the log location for tensorboard (if None, no logging)
    :param verbose: Verbosity level: 0 for no output, 1 for info messages (such as device or wrappers
        used), 2 for debug messages
    :param seed: Seed for the pseudo random generators
    :param device: Device (cpu, cuda, ...) on which the code should be run.
        Setting it to auto, the code will be run on the GPU if possible.
    :param _init_setup_model: Whether or not to build the network at the creation of the instance
    """

    policy_aliases: ClassVar[dict[str, type[BasePolicy]]] = {"MlpPolicy": MADDPGPolicy}
    policy: MADDPGPolicy

    def __init__(
        self,
        policy: str | type[MADDPGPolicy],
        env: GymEnv | str,
        learning_rate: float | Schedule = 1e-3,
        buffer_size: int = 1_000_000,
        learning_starts: int = 100,
        batch_size: int = 256,
        tau: float = 0.005,
        gamma: float = 0.99,
        train_freq: int | tuple[int, str] = 1,
        gradient_steps: int = 1,
        action_noise: ActionNoise | None = None,
        replay_buffer_class: type[ReplayBuffer] | None = None,
        replay_buffer_kwargs: dict[str, Any] | None = None,
        twin_critics: bool = False,
        target_policy_noise: float = 0.0,
        target_noise_clip: float = 0.5,
        policy_delay: int = 1,
        n_steps: int = 1,
        share_actor: bool = False,
        policy_kwargs: dict[str, Any] | None = None,
        tensorboard_log: str | None = None,
        verbose: int = 0,
        seed: int | None = None,
        device: th.device | str = "auto",
        _init_setup_model: bool = True,
    ) -> None:
        self.twin_critics, self.share_actor = twin_critics, share_actor
        super().__init__(
            policy,
            env,
            learning_rate=learning_rate,
            buffer_size=buffer_size,
            learning_starts=learning_starts,
            batch_size=batch_size,
            tau=tau,
            gamma=gamma,
            train_freq=train_freq,
            gradient_steps=gradient_steps,
            action_noise=action_noise,
            replay_buffer_class=replay_buffer_class or MultiAgentReplayBuffer,
            replay_buffer_kwargs=replay_buffer_kwargs,
            n_steps=n_steps,
            policy_delay=policy_delay,
            target_policy_noise=target_policy_noise,
            target_noise_clip=target_noise_clip,
            policy_kwargs=policy_kwargs,
            tensorboard_log=tensorboard_log,
            verbose=verbose,
            seed=seed,
            device=device,
            _init_setup_model=False,
        )
        if _init_setup_model:
            self._setup_model()

    def _setup_model(self) -> None:
        if not isinstance(self.action_space, spaces.Box) or not isinstance(
            self.observation_space, spaces.Box
        ):
            raise ValueError("MADDPG needs Box observations and actions (the joint view)")
        self.policy_kwargs = dict(self.policy_kwargs)  # SB3 keeps the caller's dict: don't write into it
        split = self.policy_kwargs.get("agent_split")
        if split is None:
            if self.env is None or not self.env.has_attr("agent_split"):
                raise ValueError(
                    "MADDPG needs a view with an agent split (env attribute 'agent_split', as the joint "
                    "view TennisJointEnv has) or policy_kwargs=dict(agent_split=...)"
                )
            split = self.env.get_attr("agent_split")[0]
        split = check_split(split, self.observation_space.shape[0], self.action_space.shape[0])
        self.n_agents = len(split["actions"])
        own = dict(
            share_actor=self.share_actor, n_heads=self.n_agents, n_critics=2 if self.twin_critics else 1
        )
        given = {k: self.policy_kwargs[k] for k in own if k in self.policy_kwargs}
        if any(given[k] != own[k] for k in given):
            raise ValueError(
                f"policy_kwargs {given} contradict MADDPG's own settings {own}: give share_actor "
                "and twin_critics to MADDPG itself (n_heads is the number of agents)"
            )
        self.policy_kwargs.update(agent_split=split, **own)
        self.replay_buffer_kwargs = {**self.replay_buffer_kwargs, "n_agents": self.n_agents}
        if self.n_steps != 1:  # the buffer computes them (and refuses a bad n_steps): SB3's warning is moot
            self.replay_buffer_kwargs.update(n_steps=self.n_steps, gamma=self.gamma)
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message=N_STEPS_IGNORED_WARNING)
            super()._setup_model()

    def train(self, gradient_steps: int, batch_size: int = 100) -> None:
        self.policy.set_training_mode(True)
        self._update_learning_rate([self.actor.optimizer, self.critic.optimizer])
        slices = self.policy.agent_split["actions"]
        actor_losses, critic_losses = [], []
        for _ in range(gradient_steps):
            self._n_updates += 1
            data = self.replay_buffer.sample(batch_size, env=self._vec_normalize_env)
            # ALGO LOGIC: critics, each on its agent's own reward; min over twins if any
            with th.no_grad():
                next_actions = self.actor_target(data.next_observations)
                if self.target_policy_noise > 0:
                    noise = th.randn_like(next_actions) * self.target_policy_noise
                    next_actions = next_actions + noise.clamp(-self.target_noise_clip, self.target_noise_clip)
                next_q = (
                    self.critic_target.all_q(data.next_observations, next_actions.clamp(-1, 1))
                    .min(dim=0)
                    .values
                )
                discounts = data.discounts if data.discounts is not None else self.gamma  # n-step, as TD3
                target_q = data.rewards + (1 - data.dones) * discounts * next_q  # (batch, n_agents)
            current_q = self.critic.all_q(data.observations, data.actions)  # (critics, batch, n_agents)
            # Summed over agents and twins: each critic's parameters get their own MSE gradient.
            critic_loss = F.mse_loss(current_q, target_q.expand_as(current_q), reduction="sum") / batch_size
            critic_losses.append(critic_loss.item() / self.n_agents)
            self.critic.optimizer.zero_grad()
            critic_loss.backward()
            self.critic.optimizer.step()
            # ALGO LOGIC: actors through their own critic, other agents' actions from the buffer
            if self._n_updates % self.policy_delay == 0:
                own = self.actor(data.observations)
                mixed = data.actions.unsqueeze(0).repeat(self.n_agents, 1, 1)  # (agents, batch, act)
                for i, (lo, hi) in enumerate(slices):
                    mixed[i, :, lo:hi] = own[:, lo:hi]
                # The critics are only differentiated through: freezing their weights here skips
                # the weight-gradient half of their backward pass.
                self.critic.requires_grad_(False)
                q_own = self.critic.first_q_per_head(data.observations, mixed)  # (batch, agents)
                actor_loss = -q_own.mean(dim=0).sum()
                actor_losses.append(actor_loss.item() / self.n_agents)
                self.actor.optimizer.zero_grad()
                actor_loss.backward()
                self.critic.requires_grad_(True)
                self.actor.optimizer.step()
                polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)
                polyak_update(self.actor.parameters(), self.actor_target.parameters(), self.tau)
                # BatchNorm's running statistics (if any) are copied, as SB3's TD3 does
                polyak_update(self.critic_batch_norm_stats, self.critic_batch_norm_stats_target, 1.0)
                polyak_update(self.actor_batch_norm_stats, self.actor_batch_norm_stats_target, 1.0)
        self.logger.record("train/n_updates", self._n_updates, exclude="tensorboard")
        if actor_losses:
            self.logger.record("train/actor_loss", np.mean(actor_losses))
        self.logger.record("train/critic_loss", np.mean(critic_losses))

    @classmethod
    def load(cls, path: Any, env: Any = None, device: th.device | str = "auto", **kwargs: Any) -> MADDPG:
        """SB3's ``load``, refusing files that another algorithm saved (told by their policy class),
        with every pickled item of the file read by :mod:`sb3_tennis.safeload`'s reader (given
        ``custom_objects`` take precedence): nothing in the file runs."""
        from sb3_tennis.safeload import model_data, model_objects

        objects = model_objects(path, given=kwargs.pop("custom_objects", None))
        policy_class = objects.get("policy_class")
        if not (
            isinstance(policy_class, type) and issubclass(policy_class, MADDPGPolicy)
        ) or "n_agents" not in model_data(path):
            name = getattr(policy_class, "__name__", policy_class)
            raise ValueError(
                f"{str(path)!r} was not saved by MADDPG (its policy is {name}); "
                "load it with its own algorithm"
            )
        return super().load(path, env=env, device=device, custom_objects=objects, **kwargs)
