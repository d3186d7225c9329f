"""The Tennis environment of the Udacity deep-RL course, as a PettingZoo parallel env."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import AECEnv, ParallelEnv
from pettingzoo.utils.conversions import parallel_to_aec_wrapper
from pettingzoo.utils.wrappers import OrderEnforcingWrapper

from sb3_tennis.core import (
    MAX_CYCLES,
    OBS_SIZE,
    OBSERVE_BALL_VELOCITY,
    RENDER_FPS,
    TennisCourts,
    check_max_cycles,
    warn_no_render_mode,
)

AGENTS = ("player_0", "player_1")


class TennisParallelEnv(ParallelEnv):
    """Two rackets keep a ball in play over a net: Unity ML-Agents 0.4 "Tennis", in numpy.

    ## Description
    A faithful re-implementation of the Udacity build of Tennis (Unity ML-Agents 0.4, Unity
    2017.3): a 2-D court with a net at x = 0, one racket on each side, one ball. An agent earns
    +0.1 when the ball crosses the net after it hit it and -0.01 when it lets the ball drop on its
    side or hits it out. The task is cooperative in practice: the longer the rally, the more both
    agents earn. The physics runs in float32 with the build's constants; the batched core behind
    it (:class:`sb3_tennis.core.TennisCourts`) steps many courts at once.

    ## Agents
    | index | name | racket | side | mirror m |
    |---|---|---|---|---|
    | 0 | ``player_0`` | B | right (x > 0) | -1 |
    | 1 | ``player_1`` | A | left (x < 0) | +1 |

    (Index 0 is B, as in the Udacity build.) Each agent sees and acts in its own mirrored frame,
    in which its side is negative x: world x is multiplied by m.

    ## Action Space
    ``Box(-1, 1, (2,), float32)`` per agent; finite values outside [-1, 1] are clamped.

    | index | meaning |
    |---|---|
    | 0 | move: racket vx = 30 * m * a0 (+1 = towards the net, for both agents) |
    | 1 | jump: if a1 > 0.5 and the racket is below y = -1.5, its vy is set to 7 |

    The action is applied on each of the 5 physics steps (0.02 s each) of one env step. A racket
    that passed x = -1 (A) or x = +1 (B) is put back there before each physics step (the build's
    net limit, with its velocity unchanged).

    ## Observation Space
    ``Box(-inf, inf, (24,), float32)`` per agent: 3 stacked frames of 8 values, oldest first
    (slots 16-23 are the newest frame; after a reset slots 0-15 are 0). One frame:

    | slot | value |
    |---|---|
    | 0, 1 | m * x_racket, y_racket |
    | 2, 3 | m * vx_racket, vy_racket |
    | 4, 5 | m * x_ball, y_ball |
    | 6, 7 | m * vx_racket, vy_racket (the 0.4 build's bug), or with
    ``observe_ball_velocity=True`` m * vx_ball, vy_ball (the ML-Agents 0.7 fix) |

    ## Rewards
    - +0.1 on the exit event of the "over" trigger (the ball, radius 0.5, overlapped the plane
      x = 0 for y in [-1, 9] on the previous physics step and no longer does): to A if A hit the
      ball last, otherwise to B (also when nobody hit it yet). Then the last hitter becomes A
      (a quirk of the build). The event also fires when the ball touches the plane and comes back.
    - -0.01 when the ball touches a floor (floor A penalises A, floor B penalises B), a wall or the
      net (A if A hit last, otherwise B). The other agent's reward for that step is set to 0.

    Rewards of the 5 physics steps of an env step are summed. The episode **score** is the maximum
    over the two agents of their summed rewards; the task is solved when the mean score over 100
    consecutive episodes reaches 0.5 (:class:`sb3_tennis.score.ScoreTracker`).

    ## Starting State
    The ball at (s * U(6, 8), 6) at rest, s = +-1 with equal probability; racket A at
    (-U(6, 8), -1.5), B at (U(6, 8), -1.5), at rest (they fall onto the floor within a few steps).
    Nobody has hit the ball.

    ## Episode End
    - Termination: the ball touches a floor, a wall or the net.
    - Truncation: on the ``max_cycles``-th step (1001 in the build: 5,000 physics steps).

    ## Arguments
    ``tennis_v0.parallel_env(render_mode=None, max_cycles=1001, observe_ball_velocity=False)``; the
    same arguments give the AEC env, ``tennis_v0.env(...)`` (``tennis_v0.raw_env(...)`` without
    PettingZoo's ``OrderEnforcingWrapper``).

    - ``render_mode``: None, ``"rgb_array"`` (a frame of the court with the running scores) or
      ``"human"`` (a matplotlib window; needs a display).
    - ``max_cycles``: the step on which an episode still going is truncated.
    - ``observe_ball_velocity``: observe the ball's velocity in slots 6-7 (off in the build).

    Seeding: ``reset(seed=s)`` seeds the court's own random stream (SplitMix64 from
    ``numpy.random.SeedSequence(s)``); ``reset()`` without a seed continues it. The same seed gives
    the same episodes, bit for bit.

    ## Departures from the Unity build
    - Gymnasium semantics: the observation returned with ``terminated``/``truncated`` is the true
      last observation, and ``reset()`` serves a new ball (Unity returned the next episode's first
      frame with the done flag, and its Python reset did not re-serve after a time-out).
    - Randomness comes from the env's own seeded generator; Unity's cannot be reproduced.
    - PhysX's contact solver is approximated: ball-racket contacts are circle-vs-box with the normal
      from the box's closest point to the ball's centre (corners act as points), restitution 1,
      no friction, an impulse with both masses (0.75 vs 4), and no bounce (the normal velocity is
      cancelled) below a relative normal speed of 2, PhysX's bounce threshold. The ball is pushed
      out of the racket along that normal. Rackets rest on the floor on their lowest corner and
      stop at the walls on their outermost corner; they do not collide with the net: the net limit
      puts a racket past x = -1 / +1 back there before each physics step, so within a step its
      position reaches -0.4 / +0.4 at most, where its box overlaps the net and reaches about 0.4
      into the other half (the spec's racket-net contact is that limit alone).
    - On a physics step where the ball both leaves the "over" plane and touches the floor, a wall
      or the net, the crossing reward is counted first, then the penalty.

    ## Version History
    - v0: first release.
    """

    metadata = {
        "name": "tennis_v0",
        "render_modes": ["human", "rgb_array"],
        "render_fps": RENDER_FPS,
        "is_parallelizable": True,
    }

    def __init__(
        self,
        render_mode: str | None = None,
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
    ) -> None:
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(
                f"render_mode={render_mode!r} is not supported; expected None or one of "
                f"{self.metadata['render_modes']}"
            )
        self.render_mode = render_mode
        self.possible_agents = list(AGENTS)
        self.agents: list[str] = []
        self.core = TennisCourts(1, max_cycles, observe_ball_velocity)
        self._actions = np.zeros((1, 2, 2), np.float64)  # the core clamps them
        self._renderer = None
        # one object per agent, returned on every call, as PettingZoo wants
        self.observation_spaces = {a: spaces.Box(-np.inf, np.inf, (OBS_SIZE,), np.float32) for a in AGENTS}
        self.action_spaces = {a: spaces.Box(-1.0, 1.0, (2,), np.float32) for a in AGENTS}
        self.state_space = spaces.Box(-np.inf, np.inf, self.core.bodies.shape[1:], np.float32)  # state()

    @property
    def max_cycles(self) -> int:
        return self.core.max_cycles

    @max_cycles.setter
    def max_cycles(self, value: int) -> None:
        self.core.max_cycles = check_max_cycles(value)

    def observation_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self.observation_spaces[agent]

    def action_space(self, agent: str) -> spaces.Box:
        self._check_agent(agent)
        return self.action_spaces[agent]

    def _check_agent(self, agent: str) -> None:
        if agent not in AGENTS:
            raise ValueError(f"unknown agent {agent!r}; expected one of {list(AGENTS)}")

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict]]:
        obs = self.core.reset(seed=seed)[0]
        self.agents = list(AGENTS)
        if self.render_mode == "human":
            self.render()
        return {AGENTS[0]: obs[0], AGENTS[1]: obs[1]}, {AGENTS[0]: {}, AGENTS[1]: {}}

    def step(self, actions: dict[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        if not self.agents:
            raise ValueError("step() called after the episode ended: call reset() first")
        if not isinstance(actions, Mapping):
            raise ValueError(
                f"actions must be a dict {{agent: action}} for the agents {list(AGENTS)}, "
                f"got a {type(actions).__name__}"
            )
        if len(actions) != 2 or AGENTS[0] not in actions or AGENTS[1] not in actions:
            missing = [a for a in AGENTS if a not in actions]
            unknown = [a for a in actions if a not in AGENTS]
            raise ValueError(
                f"actions must hold one action per agent {list(AGENTS)}; missing {missing}, unknown {unknown}"
            )
        for i, agent in enumerate(AGENTS):
            a = np.asarray(actions[agent], dtype=np.float64)
            if a.shape != (2,):
                raise ValueError(
                    f"action for agent {agent!r} has shape {a.shape}, expected (2,): {actions[agent]!r}"
                )
            if not np.isfinite(a).all():
                raise ValueError(
                    f"action for agent {agent!r} is not finite: {actions[agent]!r} "
                    "(expected finite floats; values outside [-1, 1] are clamped)"
                )
            self._actions[0, i] = a
        obs, rew, term, trunc = self.core.step(self._actions)
        o, r, te, tr = obs[0], rew[0], bool(term[0]), bool(trunc[0])
        if te or tr:
            self.agents = []
        if self.render_mode == "human":
            self.render()
        return (
            {AGENTS[0]: o[0], AGENTS[1]: o[1]},
            {AGENTS[0]: float(r[0]), AGENTS[1]: float(r[1])},
            {AGENTS[0]: te, AGENTS[1]: te},
            {AGENTS[0]: tr, AGENTS[1]: tr},
            {AGENTS[0]: {}, AGENTS[1]: {}},
        )

    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            warn_no_render_mode(self)
            return None
        from sb3_tennis.render import CourtRenderer

        if self._renderer is None:
            self._renderer = CourtRenderer()
        frame = self._renderer.draw(self.core, 0)
        if self.render_mode == "rgb_array":
            return frame
        self._renderer.show(frame, self.metadata["render_fps"])
        return None

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None

    def state(self) -> np.ndarray:
        """The global state: ball (x, y, vx, vy), then rackets B and A (x, y, vx, vy), world frame."""
        return self.core.bodies[0].copy()


def parallel_env(**kwargs: Any) -> TennisParallelEnv:
    """PettingZoo parallel Tennis (see :class:`TennisParallelEnv`)."""
    return TennisParallelEnv(**kwargs)


def raw_env(**kwargs: Any) -> AECEnv:
    """PettingZoo AEC Tennis, unwrapped: the parallel env through ``parallel_to_aec_wrapper``."""
    return parallel_to_aec_wrapper(parallel_env(**kwargs))


def env(**kwargs: Any) -> AECEnv:
    """PettingZoo AEC Tennis: :func:`raw_env` in PettingZoo's ``OrderEnforcingWrapper``."""
    return OrderEnforcingWrapper(raw_env(**kwargs))
