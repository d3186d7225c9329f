"""One racket learns, the other is a frozen opponent: the self-play view and its opponent pool.

This module imports neither torch nor SB3 (``gym.make("sb3_tennis/TennisSelfPlay-v0")`` needs
neither): an opponent given as an SB3 model, a saved model or ``"pretrained:NAME"`` is loaded
through :mod:`sb3_tennis.wrappers.snapshots`, which does. ``FrozenPolicy`` and
``SelfPlayCallback`` are importable from here too (from that module, when first asked for).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from gymnasium import spaces

from sb3_tennis import pretrained
from sb3_tennis.config import is_int, is_number
from sb3_tennis.core import MAX_CYCLES, OBSERVE_BALL_VELOCITY
from sb3_tennis.tennis import AGENTS
from sb3_tennis.wrappers.common import agent_observations, obs_size
from sb3_tennis.wrappers.court_env import CourtEnv

Opponent = Callable[[np.ndarray], np.ndarray]  # its own observation -> its (2,) action
SIDES = ("alternate", "random", *AGENTS)
SAMPLING = ("latest", "uniform", "mix")
# The names this module hands out from sb3_tennis.wrappers.snapshots (torch and SB3), on first use
SNAPSHOT_NAMES = ("FrozenPolicy", "SelfPlayCallback")

if TYPE_CHECKING:
    from sb3_tennis.wrappers.snapshots import FrozenPolicy, SelfPlayCallback  # noqa: F401


def __getattr__(name: str) -> Any:
    if name in SNAPSHOT_NAMES:
        from sb3_tennis.wrappers import snapshots

        return getattr(snapshots, name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


POOL_ARGS = ("max_size", "sampling", "latest_prob")


def check_pool(max_size: Any, sampling: Any, latest_prob: Any, names: tuple[str, ...] = POOL_ARGS) -> None:
    """Refuse a bad pool argument, by its ``names`` (the self-play env's are ``pool_size``, ...)."""
    if sampling not in SAMPLING:
        raise ValueError(f"unknown {names[1]}={sampling!r}; expected one of {list(SAMPLING)}")
    if not (is_int(max_size) and max_size >= 1):
        raise ValueError(f"{names[0]}={max_size!r}: expected a whole number >= 1")
    if not (is_number(latest_prob) and 0.0 <= latest_prob <= 1.0):
        raise ValueError(f"{names[2]}={latest_prob!r}: expected a number in [0, 1]")


class OpponentPool:
    """Snapshots of past learners to play against.

    Sampling rule, once per episode: ``"latest"`` always the newest snapshot; ``"uniform"`` any
    snapshot with equal probability; ``"mix"`` the newest with probability ``latest_prob``, else
    uniform over the pool. The pool keeps the ``max_size`` newest snapshots. While it is empty,
    :meth:`sample` returns None (the self-play env then plays a uniformly random racket).
    """

    def __init__(self, max_size: int = 20, sampling: str = "mix", latest_prob: float = 0.5) -> None:
        check_pool(max_size, sampling, latest_prob)
        self.max_size, self.sampling, self.latest_prob = int(max_size), sampling, float(latest_prob)
        self.opponents: list[Opponent] = []

    def __len__(self) -> int:
        return len(self.opponents)

    def add(self, opponent: Opponent) -> None:
        self.opponents.append(opponent)
        del self.opponents[: -self.max_size]

    def sample(self, rng: np.random.Generator) -> Opponent | None:
        if not self.opponents:
            return None
        if self.sampling == "latest" or (self.sampling == "mix" and rng.random() < self.latest_prob):
            return self.opponents[-1]
        return self.opponents[int(rng.integers(len(self.opponents)))]


def as_opponent(opponent: Any, obs_dim: int) -> Opponent:
    """An SB3 model, a saved model's path, ``"pretrained:NAME"`` (:mod:`sb3_tennis.pretrained`) or
    a callable, checked against the view's spaces."""
    name = f"{str(opponent)!r} " if isinstance(opponent, (str, Path)) else ""
    if isinstance(opponent, (str, Path)):
        from sb3_tennis.wrappers.snapshots import FrozenPolicy

        opponent = FrozenPolicy.load(pretrained.resolve(opponent))
    elif hasattr(opponent, "policy") and hasattr(opponent, "predict"):  # an SB3 model
        from sb3_tennis.wrappers.snapshots import FrozenPolicy

        opponent = FrozenPolicy.from_model(opponent)
    if not callable(opponent):
        raise ValueError(f"opponent {opponent!r} is neither an SB3 model, a model path nor a callable")
    obs_space, act_space = (
        getattr(opponent, "observation_space", None),
        getattr(opponent, "action_space", None),
    )
    if obs_space is not None and obs_space.shape != (obs_dim,):
        raise ValueError(f"opponent {name}observes shape {obs_space.shape}, but this view gives ({obs_dim},)")
    if act_space is not None and act_space.shape != (2,):
        raise ValueError(f"opponent {name}acts with shape {act_space.shape}, but a racket takes (2,)")
    return opponent


class TennisSelfPlayEnv(CourtEnv):
    """Self-play: a Gymnasium env for one racket of Tennis; the other is driven by a frozen opponent.

    ## Description
    The court of :class:`sb3_tennis.tennis.TennisParallelEnv`, seen by one agent, the learner. The
    other racket is played by an opponent drawn once per episode from a pool (:class:`OpponentPool`):
    whatever was given as ``opponent``, then the snapshots of the learner that
    :class:`SelfPlayCallback` adds while it trains. With an empty pool the opponent is a uniformly
    random racket, so ``gym.make`` and rl_zoo3 create this env with no arguments. Which racket
    learns is the ``side`` rule's choice; by default the sides alternate per episode, so that one
    model learns to play both.

    ## Action Space
    ``Box(-1, 1, (2,), float32)``: the learner's racket's action in its own mirrored frame, as one
    agent's of the PettingZoo env (index 0: move, +1 = towards the net; index 1: jump if above 0.5).
    Finite values outside [-1, 1] are clamped; a non-finite action raises ``ValueError``.

    ## Observation Space
    ``Box(-inf, inf, (24,), float32)``; with ``obs="full"``, ``Box(-inf, inf, (48,), float32)``.

    | slots | value |
    |---|---|
    | 0-23 | the learner's racket's 24, in its mirrored frame |
    | 24-47 | with ``obs="full"`` only: the opponent's 24, in the learner's frame |

    The 24 are the PettingZoo env's: 3 stacked frames of (racket x, y, vx, vy, ball x, y, then the
    racket's velocity again, or the ball's with ``observe_ball_velocity=True``).

    ## Rewards
    The learner's own reward under the PettingZoo env's rules: +0.1 for playing the ball over the net,
    -0.01 for dropping it or hitting it out (the details in ``TennisParallelEnv``'s Rewards).

    ## Starting State
    A new serve, as in the PettingZoo env. ``reset`` then picks the learner's side and draws the
    opponent; ``info["side"]`` (on every ``reset`` and ``step``) names the learner's agent,
    ``"player_0"`` or ``"player_1"``.

    ## Episode End
    - Termination: the ball touches a floor, a wall or the net.
    - Truncation: on the ``max_cycles``-th step (the env's own limit; no ``TimeLimit`` wrapper).

    On the last step ``info`` holds the episode's Tennis score (``episode_score``, the maximum over
    both rackets' returns), ``episode_returns`` (player_0, player_1) and ``episode_length``.

    ## Arguments
    ``gym.make("sb3_tennis/TennisSelfPlay-v0", opponent=None, side="alternate", obs="local",
    pool_size=20, sampling="mix", latest_prob=0.5, max_cycles=1001, observe_ball_velocity=False,
    render_mode=None)``

    - ``opponent``: the pool's first opponent: an SB3 model, a saved model's ``.zip`` path,
      ``"pretrained:NAME"`` (a policy shipped in the package, :mod:`sb3_tennis.pretrained`) or any
      callable ``obs -> action``. The first three are frozen into a :class:`FrozenPolicy`, which
      needs torch and SB3; a callable or None needs neither.
    - ``side``: ``"alternate"`` (player_0, player_1, ... per episode), ``"random"``, or a fixed
      ``"player_0"`` / ``"player_1"``.
    - ``obs``: ``"local"`` or ``"full"`` (see Observation Space).
    - ``pool_size``, ``sampling``, ``latest_prob``: the pool's (:class:`OpponentPool`).
    - ``max_cycles``: the step on which an episode still going is truncated.
    - ``observe_ball_velocity``: observe the ball's velocity (off in the Unity build).
    - ``render_mode``: None or ``"rgb_array"`` (a frame of the court).

    :meth:`add_opponent` puts another opponent in the pool, :meth:`set_opponent` plays only
    against one from the current episode on. Seeding: ``reset(seed=s)`` seeds the court's stream
    (the same serves as ``tennis_v0`` with the same seed) and ``np_random`` (the side, the pool's
    draws and the random racket).

    ## Version History
    - v0: first release.
    """

    def __init__(
        self,
        opponent: Any = None,
        side: str = "alternate",
        obs: str = "local",
        pool_size: int = 20,
        sampling: str = "mix",
        latest_prob: float = 0.5,
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
        render_mode: str | None = None,
    ) -> None:
        super().__init__(obs, max_cycles, observe_ball_velocity, render_mode)
        if side not in SIDES:
            raise ValueError(f"unknown side={side!r}; expected one of {list(SIDES)}")
        self.side_rule = side
        dim = obs_size(obs)
        self.observation_space = spaces.Box(-np.inf, np.inf, (dim,), np.float32)
        self.action_space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        check_pool(pool_size, sampling, latest_prob, ("pool_size", "sampling", "latest_prob"))
        self.pool = OpponentPool(pool_size, sampling, latest_prob)
        if opponent is not None:
            self.add_opponent(opponent)
        self.side = 0
        self.episodes = -1  # since the last seeded reset: "alternate" starts with player_0
        self.opponent: Opponent | None = None
        self._obs: np.ndarray | None = None

    def add_opponent(self, opponent: Any) -> None:
        """Put an opponent (SB3 model, path or callable) in the pool."""
        self.pool.add(as_opponent(opponent, self.observation_space.shape[0]))

    def set_opponent(self, opponent: Any) -> None:
        """Play only against ``opponent`` from now on, starting with the current episode."""
        self.pool.opponents.clear()
        self.add_opponent(opponent)
        self.opponent = self.pool.opponents[-1]

    def _choose_side(self) -> int:
        if self.side_rule == "alternate":
            return self.episodes % 2
        if self.side_rule == "random":
            return int(self.np_random.integers(2))
        return AGENTS.index(self.side_rule)

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        obs = self._serve(seed)
        self.episodes = 0 if seed is not None else self.episodes + 1
        self.side = self._choose_side()
        self.opponent = self.pool.sample(self.np_random)
        self._obs = agent_observations(obs, self.obs_mode)
        return self._obs[self.side].copy(), {"side": AGENTS[self.side]}

    def _opponent_action(self, obs: np.ndarray) -> np.ndarray:
        if self.opponent is None:
            return self.np_random.uniform(-1.0, 1.0, 2)
        return np.asarray(self.opponent(obs), dtype=np.float64).reshape(2)  # the core clamps

    def step(self, action: np.ndarray):
        if self._obs is None:
            raise RuntimeError("step() called before reset()")
        action = np.asarray(action, dtype=np.float64)  # the court clamps it
        if action.shape != (2,):
            raise ValueError(f"action has shape {action.shape}, expected (2,): {action.tolist()}")
        actions = np.empty((2, 2), np.float64)
        actions[self.side] = action
        actions[1 - self.side] = self._opponent_action(self._obs[1 - self.side])
        obs, rewards, terminated, truncated, info = self._step_court(actions)
        self._obs = agent_observations(obs, self.obs_mode)
        info["side"] = AGENTS[self.side]
        return self._obs[self.side].copy(), float(rewards[self.side]), terminated, truncated, info
