"""The batched Tennis physics core: N courts stepped by one compiled kernel.

This is the only simulation in the project. The PettingZoo env is this core with ``n_courts=1``;
the SB3 views and the benchmarks use it with many courts. The rules are those of the Udacity
"Tennis" build (Unity ML-Agents 0.4), as written down in ``TENNIS_SPEC.md``; the docstring of
:class:`sb3_tennis.tennis.TennisParallelEnv` lists them for users.

Why numba: one numpy operation on a tiny array costs about 3 us on the reference 2-core machine,
and a physics step needs about 60 of them, so plain numpy broadcasting tops out near 1,000
court-steps/s for one court. A compiled loop over the same arrays is 20-1,000x faster.

Array layout (all owned by :class:`TennisCourts`, indexed by court ``n``):

- ``bodies[n]`` float32 (12,): ball x, y, vx, vy, then for agent 0 and agent 1 racket x, y, vx, vy
  (world coordinates; agent 0 is racket B on the right, agent 1 is racket A on the left);
- ``flags[n]`` int64 (4,): last hitter (-1 nobody, 0 = B, 1 = A), ball overlapped the "over"
  plane on the previous physics step (0/1), env steps taken this episode, episode over (0/1);
- ``rng[n]`` uint64: the court's SplitMix64 state (serves are drawn inside the kernel, so that
  auto-reset needs no Python loop and court n of a batch replays a single court with the same seed).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import asdict, dataclass, fields
from typing import Any

import numpy as np
from numba import njit

f32 = np.float32

# --- Constants of the build (world units, seconds) -------------------------------------------
DT = f32(0.02)  # physics step
GRAVITY = f32(-9.81)
PHYSICS_STEPS = 5  # physics steps per env step
BALL_RADIUS = f32(0.5)
BALL_MASS = f32(0.75)
BALL_VMAX = f32(9.0)  # the ball's vx and vy are clamped to +-9 before each physics step
RACKET_MASS = f32(4.0)
FLOOR_Y = f32(-3.25)  # top of both floors
WALL_X = f32(12.27)  # inner faces of the walls at +-12.27
NET_HALF_WIDTH = f32(0.05)
NET_TOP = f32(-1.0)
NET_BOTTOM = f32(-5.0)
OVER_Y_MIN = f32(-1.0)  # the "over" trigger: the plane x = 0 for y in [-1, 9]
OVER_Y_MAX = f32(9.0)
MOVE_SPEED = f32(30.0)
JUMP_SPEED = f32(7.0)
JUMP_BELOW_Y = f32(-1.5)  # jump only while the racket is below this height
NET_LIMIT_X = f32(1.0)  # a racket past x = -1 (A) / +1 (B) is put back there
BOUNCE_THRESHOLD = f32(2.0)  # PhysX: no bounce below this relative normal speed
HIT_REWARD = 0.1
MISS_REWARD = -0.01

# Racket collider of A (mirror x for B): box tilted +55 deg, centred at p + (OFFSET_X, OFFSET_Y).
RACKET_ANGLE = np.deg2rad(55.0)
RACKET_COS = f32(np.cos(RACKET_ANGLE))
RACKET_SIN = f32(np.sin(RACKET_ANGLE))
RACKET_HALF_U = f32(0.55)  # half-extent along u = (cos, sin)
RACKET_HALF_W = f32(0.9375)  # half-extent along w = (-sin, cos)
RACKET_OFFSET_X = f32(-0.28679)
RACKET_OFFSET_Y = f32(-0.40958)
# Lowest corner and outermost corner of the box, relative to the racket's position.
_CORNER_DY = RACKET_HALF_U * RACKET_SIN + RACKET_HALF_W * RACKET_COS
_CORNER_DX = RACKET_HALF_U * RACKET_COS + RACKET_HALF_W * RACKET_SIN
RACKET_REST_Y = f32(FLOOR_Y + _CORNER_DY - RACKET_OFFSET_Y)  # y of a racket resting on the floor
# In a racket's mirrored frame (m * x), its position never goes below this (the wall stop).
RACKET_WALL_X = f32(-WALL_X + _CORNER_DX - RACKET_OFFSET_X)

OBS_FRAME = 8
OBS_FRAMES = 3
OBS_SIZE = OBS_FRAME * OBS_FRAMES

# Column indices of ``bodies`` and ``flags``.
BALL_X, BALL_Y, BALL_VX, BALL_VY = 0, 1, 2, 3
LAST_HITTER, PREV_OVERLAP, STEPS, DONE = 0, 1, 2, 3
NOBODY, AGENT_B, AGENT_A = -1, 0, 1
RACKET_B, RACKET_A = 4, 8  # column of each racket's x in ``bodies``

# Error codes returned by the kernel, with (court, agent, component) in ``err``.
OK, ERR_NONFINITE, ERR_FINISHED = 0, 1, 2

_U64 = np.uint64


def racket_column(agent: int) -> int:
    """Index of racket ``agent``'s x in ``bodies`` (then y, vx, vy)."""
    return 4 + 4 * agent


def mirror(agent: int) -> int:
    """The mirror multiplier m: +1 for agent 1 (A, left), -1 for agent 0 (B, right)."""
    return 1 if agent == AGENT_A else -1


# --- Kernel ------------------------------------------------------------------------------------
@njit(cache=True)
def _uniform(rng, n):
    """SplitMix64: next uniform float in [0, 1) of court n's stream."""
    z = rng[n] + _U64(0x9E3779B97F4A7C15)
    rng[n] = z
    z = (z ^ (z >> _U64(30))) * _U64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> _U64(27))) * _U64(0x94D049BB133111EB)
    z = z ^ (z >> _U64(31))
    return float(z >> _U64(11)) * (1.0 / 9007199254740992.0)


@njit(cache=True)
def _overlaps_over_plane(bx, by):
    """Does the ball overlap the "over" trigger (x = 0, y in [-1, 9])?"""
    dy = f32(0.0)
    if by < OVER_Y_MIN:
        dy = OVER_Y_MIN - by
    elif by > OVER_Y_MAX:
        dy = by - OVER_Y_MAX
    return bx * bx + dy * dy < BALL_RADIUS * BALL_RADIUS


@njit(cache=True)
def _touches_net(bx, by):
    qx = min(max(bx, -NET_HALF_WIDTH), NET_HALF_WIDTH)
    qy = min(max(by, NET_BOTTOM), NET_TOP)
    dx = bx - qx
    dy = by - qy
    return dx * dx + dy * dy <= BALL_RADIUS * BALL_RADIUS


@njit(cache=True)
def _write_frames(bodies, obs, n, ball_velocity):
    """Shift court n's frame stacks by one frame and append the newest one (oldest first)."""
    for k in range(2):
        m = f32(1.0) if k == AGENT_A else f32(-1.0)
        c = 4 + 4 * k
        for i in range(OBS_SIZE - OBS_FRAME):
            obs[n, k, i] = obs[n, k, i + OBS_FRAME]
        base = OBS_SIZE - OBS_FRAME
        obs[n, k, base + 0] = m * bodies[n, c]
        obs[n, k, base + 1] = bodies[n, c + 1]
        obs[n, k, base + 2] = m * bodies[n, c + 2]
        obs[n, k, base + 3] = bodies[n, c + 3]
        obs[n, k, base + 4] = m * bodies[n, BALL_X]
        obs[n, k, base + 5] = bodies[n, BALL_Y]
        if ball_velocity:  # the layout ML-Agents 0.7 fixed
            obs[n, k, base + 6] = m * bodies[n, BALL_VX]
            obs[n, k, base + 7] = bodies[n, BALL_VY]
        else:  # the 0.4 build's bug: the racket's own velocity again
            obs[n, k, base + 6] = m * bodies[n, c + 2]
            obs[n, k, base + 7] = bodies[n, c + 3]


@njit(cache=True)
def _serve(bodies, flags, rng, obs, returns, n, ball_velocity):
    """Reset court n: serve a new ball from the court's stream, zero the frame stack."""
    side = 1.0 if _uniform(rng, n) < 0.5 else -1.0
    bodies[n, BALL_X] = f32(side * (6.0 + 2.0 * _uniform(rng, n)))
    bodies[n, BALL_Y] = f32(6.0)
    a, b = RACKET_A, RACKET_B
    bodies[n, a] = f32(-(6.0 + 2.0 * _uniform(rng, n)))
    bodies[n, b] = f32(6.0 + 2.0 * _uniform(rng, n))
    for c in (a, b):
        bodies[n, c + 1] = f32(-1.5)
    for c in (BALL_VX, BALL_VY, a + 2, a + 3, b + 2, b + 3):
        bodies[n, c] = f32(0.0)
    flags[n, LAST_HITTER] = NOBODY
    flags[n, PREV_OVERLAP] = 0
    flags[n, STEPS] = 0
    flags[n, DONE] = 0
    returns[n, 0] = 0.0
    returns[n, 1] = 0.0
    obs[n] = f32(0.0)
    _write_frames(bodies, obs, n, ball_velocity)


@njit(cache=True)
def _ball_racket(bodies, n, k):
    """Circle-vs-oriented-box contact of the ball with racket k. Returns True on contact.

    Corners and edges: the contact normal points from the closest point of the box to the ball's
    centre, so a corner acts like a rounded corner of radius 0. If the centre is inside the box,
    the normal is the face of least penetration. The ball is pushed out of the box along the
    normal (the racket is velocity-driven every physics step, so it is not moved).
    """
    m = f32(1.0) if k == AGENT_A else f32(-1.0)
    c = 4 + 4 * k
    ux, uy = m * RACKET_COS, RACKET_SIN
    wx, wy = -m * RACKET_SIN, RACKET_COS
    dx = bodies[n, BALL_X] - (bodies[n, c] + m * RACKET_OFFSET_X)
    dy = bodies[n, BALL_Y] - (bodies[n, c + 1] + RACKET_OFFSET_Y)
    lu = dx * ux + dy * uy
    lw = dx * wx + dy * wy
    qu = min(max(lu, -RACKET_HALF_U), RACKET_HALF_U)
    qw = min(max(lw, -RACKET_HALF_W), RACKET_HALF_W)
    eu = lu - qu
    ew = lw - qw
    d2 = eu * eu + ew * ew
    if d2 > BALL_RADIUS * BALL_RADIUS:
        return False
    if d2 > f32(0.0):
        d = f32(np.sqrt(d2))
        nu, nw = eu / d, ew / d
        depth = BALL_RADIUS - d
    else:  # centre inside the box
        pu = RACKET_HALF_U - abs(lu)
        pw = RACKET_HALF_W - abs(lw)
        if pu < pw:
            nu, nw = (f32(1.0) if lu >= 0 else f32(-1.0)), f32(0.0)
            depth = pu + BALL_RADIUS
        else:
            nu, nw = f32(0.0), (f32(1.0) if lw >= 0 else f32(-1.0))
            depth = pw + BALL_RADIUS
    nx = nu * ux + nw * wx
    ny = nu * uy + nw * wy
    bodies[n, BALL_X] += nx * depth
    bodies[n, BALL_Y] += ny * depth
    vn = (bodies[n, BALL_VX] - bodies[n, c + 2]) * nx + (bodies[n, BALL_VY] - bodies[n, c + 3]) * ny
    if vn < f32(0.0):
        restitution = f32(1.0) if -vn >= BOUNCE_THRESHOLD else f32(0.0)
        j = -(f32(1.0) + restitution) * vn / (f32(1.0) / BALL_MASS + f32(1.0) / RACKET_MASS)
        bodies[n, BALL_VX] += j / BALL_MASS * nx
        bodies[n, BALL_VY] += j / BALL_MASS * ny
        bodies[n, c + 2] -= j / RACKET_MASS * nx
        bodies[n, c + 3] -= j / RACKET_MASS * ny
    return True


@njit(cache=True)
def _physics_step(bodies, flags, actions, rewards, n):
    """One 0.02 s physics step of court n. Returns True if the rally ended (terminal)."""
    # Actions (TennisAgent.AgentAction): jump, move, net limit.
    for k in range(2):
        m = f32(1.0) if k == AGENT_A else f32(-1.0)
        c = 4 + 4 * k
        a0 = min(max(actions[n, k, 0], f32(-1.0)), f32(1.0))
        a1 = min(max(actions[n, k, 1], f32(-1.0)), f32(1.0))
        if a1 > f32(0.5) and bodies[n, c + 1] < JUMP_BELOW_Y:
            bodies[n, c + 3] = JUMP_SPEED
        bodies[n, c + 2] = MOVE_SPEED * m * a0
        if m * bodies[n, c] > -NET_LIMIT_X:
            bodies[n, c] = -m * NET_LIMIT_X
    # Integration: clamp the ball's velocity, gravity, then positions (semi-implicit Euler).
    bodies[n, BALL_VX] = min(max(bodies[n, BALL_VX], -BALL_VMAX), BALL_VMAX)
    bodies[n, BALL_VY] = min(max(bodies[n, BALL_VY], -BALL_VMAX), BALL_VMAX)
    for c in (0, 4, 8):
        bodies[n, c + 3] += GRAVITY * DT
        bodies[n, c] += bodies[n, c + 2] * DT
        bodies[n, c + 1] += bodies[n, c + 3] * DT
    # Rackets against floor (restitution 0) and walls (stop).
    for k in range(2):
        m = f32(1.0) if k == AGENT_A else f32(-1.0)
        c = 4 + 4 * k
        if bodies[n, c + 1] < RACKET_REST_Y:
            bodies[n, c + 1] = RACKET_REST_Y
            if bodies[n, c + 3] < f32(0.0):
                bodies[n, c + 3] = f32(0.0)
        if m * bodies[n, c] < RACKET_WALL_X:
            bodies[n, c] = m * RACKET_WALL_X
            bodies[n, c + 2] = f32(0.0)
    # Ball against rackets: sets the last hitter.
    for k in range(2):
        if _ball_racket(bodies, n, k):
            flags[n, LAST_HITTER] = k
    bx = bodies[n, BALL_X]
    by = bodies[n, BALL_Y]
    # The "over" trigger's exit event: +0.1 to A if A hit last, else to B; then last hitter = A.
    overlap = _overlaps_over_plane(bx, by)
    if flags[n, PREV_OVERLAP] == 1 and not overlap:
        rewards[n, AGENT_A if flags[n, LAST_HITTER] == AGENT_A else AGENT_B] += HIT_REWARD
        flags[n, LAST_HITTER] = AGENT_A
    flags[n, PREV_OVERLAP] = 1 if overlap else 0
    # Ball against floor, walls, net: the rally ends, one agent is penalised.
    penalised = NOBODY
    if by - BALL_RADIUS <= FLOOR_Y:
        penalised = AGENT_A if bx < f32(0.0) else AGENT_B
    elif abs(bx) + BALL_RADIUS >= WALL_X or _touches_net(bx, by):
        penalised = AGENT_A if flags[n, LAST_HITTER] == AGENT_A else AGENT_B
    if penalised != NOBODY:
        rewards[n, penalised] += MISS_REWARD
        rewards[n, 1 - penalised] = 0.0  # SetReward(0) on the other agent
        return True
    return False


@njit(cache=True)
def _step_kernel(
    bodies, flags, rng, obs, returns, actions, rewards, terminated, truncated,
    final_obs, final_returns, final_steps, max_cycles, ball_velocity, autoreset, err,
):  # fmt: skip
    n_courts = bodies.shape[0]
    # Validate everything before simulating anything: a refused step changes nothing.
    for n in range(n_courts):
        if flags[n, DONE] == 1 and not autoreset:
            err[0] = n
            return ERR_FINISHED
        for k in range(2):
            for i in range(2):
                if not np.isfinite(actions[n, k, i]):
                    err[0], err[1], err[2] = n, k, i
                    return ERR_NONFINITE
    for n in range(n_courts):
        rewards[n, 0] = 0.0
        rewards[n, 1] = 0.0
        term = False
        for _ in range(PHYSICS_STEPS):
            if _physics_step(bodies, flags, actions, rewards, n):
                term = True
                break
        flags[n, STEPS] += 1
        trunc = (not term) and flags[n, STEPS] >= max_cycles
        terminated[n] = term
        truncated[n] = trunc
        returns[n, 0] += rewards[n, 0]
        returns[n, 1] += rewards[n, 1]
        _write_frames(bodies, obs, n, ball_velocity)
        if term or trunc:
            flags[n, DONE] = 1
            final_obs[n] = obs[n]
            final_returns[n, 0] = returns[n, 0]
            final_returns[n, 1] = returns[n, 1]
            final_steps[n] = flags[n, STEPS]
            if autoreset:
                _serve(bodies, flags, rng, obs, returns, n, ball_velocity)
    return OK


@njit(cache=True)
def _reset_kernel(bodies, flags, rng, obs, returns, mask, ball_velocity):
    for n in range(bodies.shape[0]):
        if mask[n]:
            _serve(bodies, flags, rng, obs, returns, n, ball_velocity)


def court_seed_state(seed: int) -> np.uint64:
    """The SplitMix64 state of a court seeded with ``seed`` (via numpy's SeedSequence)."""
    return np.random.SeedSequence(seed).generate_state(1, np.uint64)[0]


MAX_CYCLES = 1001  # the build's truncation step: 5,000 physics steps
OBSERVE_BALL_VELOCITY = False  # the 0.4 build observes the racket's own velocity in slots 6-7
N_COURTS = 1  # courts of the shared view (and of a core) unless told otherwise
RENDER_FPS = 10  # frames a second of a rendered match: one env step a frame, 0.1 s of the court's time


def warn_no_render_mode(env: object) -> None:
    """What Gymnasium's and PettingZoo's envs say when ``render()`` is called without a render mode."""
    from gymnasium import logger

    modes = getattr(env, "metadata", {}).get("render_modes", [])
    logger.warn(
        f"{type(env).__name__}.render() without a render_mode gives no frame: make it with one of {modes}"
    )


def clamp_actions(actions: Any) -> np.ndarray:
    """``actions`` as float64, finite values clamped to [-1, 1] as the court clamps them (so that a
    finite value beyond float32's range is clamped rather than cast to inf); others are left as they are."""
    a = np.asarray(actions, dtype=np.float64)
    return np.where(np.isfinite(a), np.clip(a, -1.0, 1.0), a)


def check_count(value: int, name: str) -> int:
    """``value`` as an int, refused unless it is a whole number >= 1 (``name`` says what it is)."""
    number = isinstance(value, (int, float, np.integer, np.floating)) and not isinstance(value, bool)
    if not number or not np.isfinite(value) or int(value) != value or value < 1:
        raise ValueError(f"{name} must be a positive integer, got {value!r}")
    return int(value)


def check_max_cycles(value: int) -> int:
    """``max_cycles`` as an int, refused unless it is a positive integer."""
    return check_count(value, "max_cycles")


def check_courts(value: int) -> int:
    """``n_courts`` as an int, refused unless it is a positive integer."""
    return check_count(value, "n_courts")


def check_flag(value: bool, name: str = "observe_ball_velocity") -> bool:
    """``value`` as a bool, refused unless it is one (the string "false" would be true)."""
    if not isinstance(value, (bool, np.bool_)):
        raise ValueError(f"{name} must be true or false, got {value!r}")
    return bool(value)


@dataclass(frozen=True)
class CourtSettings:
    """What makes one court differ from another: the truncation step and what the rackets observe.

    A run records it (``env_kwargs`` of run.yml), and everything that plays a trained policy again
    (evaluate, the video, cross-play, a resumed run) builds its court from it.

    :param max_cycles: an episode still going is truncated on this env step.
    :param observe_ball_velocity: the ball's velocity in observation slots 6-7 (the ML-Agents 0.7 fix).
    """

    max_cycles: int = MAX_CYCLES
    observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY

    def __post_init__(self) -> None:
        object.__setattr__(self, "max_cycles", check_max_cycles(self.max_cycles))
        object.__setattr__(self, "observe_ball_velocity", check_flag(self.observe_ball_velocity))

    @classmethod
    def of(cls, env_kwargs: dict[str, Any] | None) -> CourtSettings:
        """The settings named in ``env_kwargs`` (a view's keyword arguments); the rest are ignored."""
        kwargs = env_kwargs or {}
        return cls(**{f.name: kwargs[f.name] for f in fields(cls) if f.name in kwargs})

    def kwargs(self) -> dict[str, Any]:
        """The settings as keyword arguments of a view or of :class:`TennisCourts`."""
        return asdict(self)

    def courts(self, n_courts: int = N_COURTS, autoreset: bool = False) -> TennisCourts:
        """``n_courts`` courts with these settings."""
        return TennisCourts(n_courts, self.max_cycles, self.observe_ball_velocity, autoreset)


class TennisCourts:
    """N Tennis courts stepped together.

    :param n_courts: number of courts N.
    :param max_cycles: an episode still going is truncated on this env step (1001 in the build).
    :param observe_ball_velocity: put the ball's velocity in observation slots 6-7 (the ML-Agents
        0.7 fix) instead of the racket's own velocity again (the 0.4 build's bug, the default).
    :param autoreset: serve a new ball on a finished court inside :meth:`step`; its last
        observation, returns and length are then in ``final_obs``, ``final_returns`` and
        ``final_steps``. Without it, stepping a finished court raises ``ValueError``.

    Actions have shape ``(N, 2, 2)``; observations ``(N, 2, 24)``; rewards ``(N, 2)``;
    ``terminated`` and ``truncated`` ``(N,)``. Agent index 0 is racket B (right side), index 1 is
    racket A (left side), as in the Udacity build. Arrays returned by :meth:`reset` and
    :meth:`step` are fresh copies.
    """

    def __init__(
        self,
        n_courts: int = N_COURTS,
        max_cycles: int = MAX_CYCLES,
        observe_ball_velocity: bool = OBSERVE_BALL_VELOCITY,
        autoreset: bool = False,
    ) -> None:
        n = self.n_courts = check_courts(n_courts)
        self.max_cycles = check_max_cycles(max_cycles)
        self.observe_ball_velocity = check_flag(observe_ball_velocity)
        self.autoreset = bool(autoreset)
        self.bodies = np.zeros((n, 12), np.float32)
        self.flags = np.zeros((n, 4), np.int64)
        self.flags[:, DONE] = 1  # nothing is served before reset()
        self.served = np.zeros(n, np.bool_)  # courts reset at least once: the others cannot step
        self.rng = np.zeros(n, np.uint64)
        self.obs = np.zeros((n, 2, OBS_SIZE), np.float32)
        self.returns = np.zeros((n, 2), np.float64)
        self.rewards = np.zeros((n, 2), np.float64)
        self.terminated = np.zeros(n, np.bool_)
        self.truncated = np.zeros(n, np.bool_)
        self.final_obs = np.zeros((n, 2, OBS_SIZE), np.float32)
        self.final_returns = np.zeros((n, 2), np.float64)
        self.final_steps = np.zeros(n, np.int64)
        self._actions = np.zeros((n, 2, 2), np.float32)
        self._err = np.zeros(3, np.int64)
        self.seed(None)

    def seed(self, seed: int | Sequence[int] | None) -> None:
        """Seed every court: an int seeds court i with ``seed + i`` (SB3's VecEnv convention),
        a sequence gives each court its own seed, None draws fresh entropy."""
        if seed is None:
            seeds = np.random.SeedSequence().generate_state(self.n_courts, np.uint32)
        elif isinstance(seed, (int, np.integer)):
            seeds = [int(seed) + i for i in range(self.n_courts)]
        elif not isinstance(seed, Sequence | np.ndarray) or isinstance(seed, str):
            raise ValueError(f"seed must be a non-negative integer, a sequence of them or None, got {seed!r}")
        else:
            seeds = list(seed)
            if len(seeds) != self.n_courts:
                raise ValueError(f"got {len(seeds)} seeds for {self.n_courts} courts")
        for i, s in enumerate(seeds):
            if int(s) != s or s < 0:
                raise ValueError(f"seeds must be non-negative integers, got {s!r}")
            self.rng[i] = court_seed_state(int(s))

    def reset(self, seed: int | Sequence[int] | None = None, courts=None) -> np.ndarray:
        """Serve a new ball on every court (or on the ``courts`` given: indices or a mask).

        With a seed, the courts are reseeded first (see :meth:`seed`); without one, each court
        continues its own random stream. Returns the observations of all courts.
        """
        if seed is not None:
            self.seed(seed)
        mask = np.ones(self.n_courts, np.bool_)
        if courts is not None:
            mask = np.zeros(self.n_courts, np.bool_)
            mask[courts] = True
        _reset_kernel(
            self.bodies, self.flags, self.rng, self.obs, self.returns, mask,
            self.observe_ball_velocity,
        )  # fmt: skip
        self.served |= mask
        return self.obs.copy()

    def step(self, actions: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Advance every court by one env step (5 physics steps) with ``actions`` of shape
        ``(N, 2, 2)``. Returns ``(obs, rewards, terminated, truncated)``.

        Finite actions are clamped to [-1, 1]. Non-finite actions, a wrong shape, a court never
        served by :meth:`reset`, or (without autoreset) a finished court raise ``ValueError`` and
        nothing is simulated.
        """
        actions = np.asarray(actions)
        if not self.served.all():
            raise ValueError(f"court {int(np.argmin(self.served))} was never served: call reset() first")
        if actions.shape != self._actions.shape:
            raise ValueError(
                f"actions have shape {actions.shape}, expected {self._actions.shape} "
                "(courts, agents, action components)"
            )
        self._actions[...] = clamp_actions(actions)
        code = _step_kernel(
            self.bodies, self.flags, self.rng, self.obs, self.returns, self._actions,
            self.rewards, self.terminated, self.truncated, self.final_obs, self.final_returns,
            self.final_steps, self.max_cycles, self.observe_ball_velocity, self.autoreset,
            self._err,
        )  # fmt: skip
        if code == ERR_NONFINITE:
            n, k, i = self._err
            raise ValueError(
                f"non-finite action {actions[n, k].tolist()} for agent {k} on court {n} "
                f"(component {i}): actions must be finite floats, clamped to [-1, 1]"
            )
        if code == ERR_FINISHED:
            raise ValueError(
                f"court {self._err[0]} has finished its episode: call reset() first "
                "(or create the courts with autoreset=True)"
            )
        return self.obs.copy(), self.rewards.copy(), self.terminated.copy(), self.truncated.copy()

    # --- Introspection, for rendering and tests ---------------------------------------------
    def ball(self, court: int = 0) -> np.ndarray:
        """Ball (x, y, vx, vy) of a court, a copy."""
        return self.bodies[court, 0:4].copy()

    def racket(self, agent: int, court: int = 0) -> np.ndarray:
        """Racket (x, y, vx, vy) of agent 0 (B) or 1 (A) on a court, a copy."""
        c = racket_column(agent)
        return self.bodies[court, c : c + 4].copy()

    def last_hitter(self, court: int = 0) -> int:
        """-1 nobody, 0 = B, 1 = A."""
        return int(self.flags[court, LAST_HITTER])

    def episode_steps(self, court: int = 0) -> int:
        return int(self.flags[court, STEPS])


def racket_corners(x: float, y: float, agent: int) -> np.ndarray:
    """World coordinates (4, 2) of the corners of racket ``agent``'s collider at (x, y)."""
    m = mirror(agent)
    u = np.array([m * RACKET_COS, RACKET_SIN]) * RACKET_HALF_U
    w = np.array([-m * RACKET_SIN, RACKET_COS]) * RACKET_HALF_W
    c = np.array([x + m * RACKET_OFFSET_X, y + RACKET_OFFSET_Y])
    return np.stack([c + u + w, c + u - w, c - u - w, c - u + w])
