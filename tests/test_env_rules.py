"""One test per rule of TENNIS_SPEC.md."""

import numpy as np
import pytest

from sb3_tennis import core
from sb3_tennis.core import racket_corners
from sb3_tennis.tennis import TennisParallelEnv

from .conftest import A, B, act, park_rackets, place

f32 = np.float32
REST = float(core.RACKET_REST_Y)


def ball(env):
    return env.core.ball(0)


def racket(env, agent):
    return env.core.racket(agent, 0)


# --- Reset and serve ---------------------------------------------------------------------------
def test_serve():
    sides = []
    for seed in range(40):
        env = TennisParallelEnv()
        obs, _ = env.reset(seed=seed)
        bx, by, bvx, bvy = ball(env)
        assert 6 <= abs(bx) <= 8 and by == 6 and bvx == 0 and bvy == 0
        sides.append(np.sign(bx))
        ax, ay, avx, avy = racket(env, A)
        rx, ry, rvx, rvy = racket(env, B)
        assert -8 <= ax <= -6 and 6 <= rx <= 8 and ay == ry == f32(-1.5)
        assert avx == avy == rvx == rvy == 0
        assert env.core.last_hitter() == core.NOBODY
        for o in obs.values():
            assert np.all(o[:16] == 0) and np.any(o[16:] != 0)
    assert 10 < sides.count(1) < 30  # both sides, roughly equally often


def test_rackets_fall_onto_the_floor_and_rest_on_their_lowest_corner(env):
    for _ in range(5):
        env.step(act())
    for agent in (A, B):
        x, y, vx, vy = racket(env, agent)
        assert y == core.RACKET_REST_Y and vy == 0
        assert racket_corners(x, y, agent)[:, 1].min() == pytest.approx(float(core.FLOOR_Y), abs=1e-5)


# --- Integration -------------------------------------------------------------------------------
def test_float32_free_fall_and_ball_velocity_clamp(env):
    park_rackets(env, ball=(4.0, 8.0, 15.0, 3.0))
    x, y, vx, vy = f32(4.0), f32(8.0), f32(15.0), f32(3.0)
    for _ in range(3):
        env.step(act())
        for _ in range(5):  # the reference semi-implicit Euler in float32
            vx = np.clip(vx, f32(-9), f32(9))
            vy = np.clip(vy, f32(-9), f32(9))
            vy = f32(vy + core.GRAVITY * core.DT)
            x = f32(x + vx * core.DT)
            y = f32(y + vy * core.DT)
        assert ball(env).tolist() == [x, y, vx, vy]  # bit for bit
    assert vx == 9  # clamped once, then kept
    # A fast fall: the clamp makes -9 + g dt the ball's terminal vy.
    park_rackets(env, ball=(4.0, 8.0, 0.0, -30.0))
    env.step(act())
    assert ball(env)[3] == f32(f32(-9.0) + core.GRAVITY * core.DT)


# --- Actions -----------------------------------------------------------------------------------
@pytest.mark.parametrize("jump, expect_jump", [(0.5, False), (0.51, True), (1.0, True), (-1.0, False)])
def test_jump_threshold(env, jump, expect_jump):
    park_rackets(env, ball=(4.0, 8.0, 0.0, 0.0))
    env.step(act((0, jump), (0, jump)))
    for agent in (A, B):
        _, y, _, vy = racket(env, agent)
        assert (y > REST) == expect_jump
        if expect_jump:
            assert vy > 0


def test_jump_is_a_height_test_not_a_grounded_test(env):
    # In the air above y = -1.5: no jump. In the air below it, falling: the jump sets vy = 7.
    place(env, ball=(4.0, 8.0, 0, 0), rackets={A: (-8.0, -1.4, 0, 0), B: (8.0, -1.6, 0, -3.0)})
    env.step(act((0, 1), (0, 1)))
    assert racket(env, A)[3] < 0
    assert racket(env, B)[3] > 0
    # The first physics step of B: vy = 7, then gravity.
    place(env, ball=(4.0, 8.0, 0, 0), rackets={B: (8.0, -1.0, 0, 0)})
    assert racket(env, B)[1] > core.JUMP_BELOW_Y


def test_move_speed_and_mirrored_sign_convention(env):
    park_rackets(env, ball=(4.0, 8.0, 0.0, 0.0))
    place(env, rackets={A: (-8.0, REST, 0, 0), B: (8.0, REST, 0, 0)})
    obs = env.step(act((0.5, 0), (0.5, 0)))[0]  # +a0 = towards the net, for both
    assert racket(env, A)[2] == 15 and racket(env, B)[2] == -15
    assert racket(env, A)[0] > -8 and racket(env, B)[0] < 8
    for o in obs.values():
        assert o[18] == 15  # the newest frame's m * vx
    obs = env.step(act((-1, 0), (1, 0)))[0]
    assert racket(env, A)[2] == 30 and racket(env, B)[2] == 30  # B moves away from the net
    assert obs["player_1"][18] == 30 and obs["player_0"][18] == -30


def test_net_limit_puts_the_racket_back_and_keeps_its_velocity(env):
    park_rackets(env, ball=(4.0, 8.0, 0.0, 0.0))
    place(env, rackets={A: (-0.5, REST, 0, 0), B: (0.7, REST, 0, 0)})
    env.step(act((0, 0), (0, 0)))
    assert racket(env, A)[0] == -1 and racket(env, B)[0] == 1
    env.step(act((1, 0), (1, 0)))  # pushing into the net: put back each physics step, then moved
    x_a, _, vx_a, _ = racket(env, A)
    x_b, _, vx_b, _ = racket(env, B)
    assert vx_a == 30 and vx_b == -30
    assert x_a == f32(f32(-1) + f32(30) * core.DT) and x_b == -x_a


def test_wall_stops_the_racket_on_its_outermost_corner(env):
    park_rackets(env, ball=(4.0, 8.0, 0.0, 0.0))
    place(env, rackets={A: (-10.5, REST, 0, 0), B: (10.5, REST, 0, 0)})
    env.step(act((-1, 0), (-1, 0)))  # both away from the net, into their walls
    for agent, m in ((A, 1), (B, -1)):
        x, _, vx, _ = racket(env, agent)
        assert m * x == core.RACKET_WALL_X and vx == 0
        outer = racket_corners(x, REST, agent)[:, 0]
        assert (outer.min() if m == 1 else -outer.max()) == pytest.approx(-12.27, abs=1e-5)


# --- Ball against racket -----------------------------------------------------------------------
def contact_setup(agent, approach_speed, tangential=0.0, gap=0.01):
    """A ball just touching the +u face of a resting racket, moving into it."""
    bodies = np.zeros((1, 12), np.float32)
    m = core.mirror(agent)
    c = core.racket_column(agent)
    bodies[0, c : c + 4] = (m * -5.0, REST, 0, 0)
    u = np.array([m * core.RACKET_COS, core.RACKET_SIN], np.float64)
    w = np.array([-m * core.RACKET_SIN, core.RACKET_COS], np.float64)
    centre = np.array([m * -5.0 + m * core.RACKET_OFFSET_X, REST + core.RACKET_OFFSET_Y])
    pos = centre + u * (core.RACKET_HALF_U + core.BALL_RADIUS - gap)
    vel = -approach_speed * u + tangential * w
    bodies[0, 0:4] = (*pos, *vel)
    return bodies, u, w, c


@pytest.mark.parametrize("agent", [A, B])
def test_ball_racket_bounce_restitution_one_with_both_masses(agent):
    bodies, u, w, c = contact_setup(agent, approach_speed=4.0, tangential=1.5)
    before_ball, before_racket = bodies[0, 2:4].astype(float), bodies[0, c + 2 : c + 4].astype(float)
    assert core._ball_racket(bodies, 0, agent)
    vb, vr = bodies[0, 2:4].astype(float), bodies[0, c + 2 : c + 4].astype(float)
    rel_before, rel_after = (before_ball - before_racket) @ u, (vb - vr) @ u
    assert rel_after == pytest.approx(-rel_before, rel=1e-5)  # restitution 1
    p_before = core.BALL_MASS * before_ball + core.RACKET_MASS * before_racket
    assert core.BALL_MASS * vb + core.RACKET_MASS * vr == pytest.approx(p_before, abs=1e-5)
    assert vb @ w == pytest.approx(1.5, rel=1e-5)  # no friction: tangential speed kept
    # With both masses: the ball leaves at (mb - mr) / (mb + mr) of -4, not at +4.
    assert vb @ u == pytest.approx(
        4.0 * (core.RACKET_MASS - core.BALL_MASS) / (core.BALL_MASS + core.RACKET_MASS) + 0, rel=1e-5
    )


def test_ball_racket_no_bounce_below_threshold():
    bodies, u, _, c = contact_setup(A, approach_speed=1.5)
    assert core._ball_racket(bodies, 0, A)
    rel_after = (bodies[0, 2:4].astype(float) - bodies[0, c + 2 : c + 4].astype(float)) @ u
    assert rel_after == pytest.approx(0.0, abs=1e-6)  # the normal velocity is cancelled
    bodies, u, _, c = contact_setup(A, approach_speed=2.0)  # at the threshold it bounces
    core._ball_racket(bodies, 0, A)
    rel_after = (bodies[0, 2:4].astype(float) - bodies[0, c + 2 : c + 4].astype(float)) @ u
    assert rel_after == pytest.approx(2.0, rel=1e-5)


def test_ball_is_pushed_out_and_corner_normal_is_radial():
    bodies, u, _, _ = contact_setup(A, approach_speed=0.0, gap=0.2)
    core._ball_racket(bodies, 0, A)
    centre = np.array([-5.0 + core.RACKET_OFFSET_X, REST + core.RACKET_OFFSET_Y])
    assert (bodies[0, 0:2] - centre) @ u == pytest.approx(core.RACKET_HALF_U + core.BALL_RADIUS, abs=1e-5)
    # A ball beyond the top corner (+u +w), moving straight at it: it bounces straight back.
    corner = racket_corners(-5.0, REST, A)[0]
    diag = (corner - centre) / np.linalg.norm(corner - centre)
    bodies = np.zeros((1, 12), np.float32)
    bodies[0, 8:12] = (-5.0, REST, 0, 0)
    bodies[0, 0:4] = (*(corner + diag * 0.49), *(-3.0 * diag))
    assert core._ball_racket(bodies, 0, A)
    vb = bodies[0, 2:4].astype(float)
    assert vb / np.linalg.norm(vb) == pytest.approx(diag, abs=1e-5)
    # Not touching: nothing happens.
    bodies[0, 0:4] = (*(corner + diag * 0.6), *(-3.0 * diag))
    assert not core._ball_racket(bodies, 0, A)


def test_hitting_the_ball_sets_the_last_hitter(env):
    # The ball falls onto the middle of B's upper face, which faces up and towards the net.
    face = np.array(
        [
            8.0 - core.RACKET_OFFSET_X - core.RACKET_HALF_U * core.RACKET_COS,
            REST + core.RACKET_OFFSET_Y + core.RACKET_HALF_U * core.RACKET_SIN,
        ]
    )
    park_rackets(env, ball=(face[0], face[1] + 0.7, 0.0, -3.0))
    place(env, rackets={B: (8.0, REST, 0, 0)})
    env.step(act())
    assert env.core.last_hitter() == B
    assert ball(env)[2] < 0  # it bounced off towards the net


# --- Rewards and episode end -------------------------------------------------------------------
@pytest.mark.parametrize(
    "last, rewarded",
    [(core.NOBODY, B), (B, B), (A, A)],
)
def test_crossing_reward_and_last_hitter_becomes_a(env, last, rewarded):
    park_rackets(env, ball=(-0.6, 3.0, 9.0, 0.0), last_hitter=last)
    rew = env.step(act())[1]
    assert rew == {"player_0": 0.0, "player_1": 0.0}  # still overlapping the plane
    rew = env.step(act())[1]
    expected = {"player_0": 0.0, "player_1": 0.0}
    expected["player_1" if rewarded == A else "player_0"] = core.HIT_REWARD
    assert rew == expected
    assert env.core.last_hitter() == A  # the build's quirk, whoever was rewarded


def test_crossing_reward_fires_when_the_ball_leaves_the_plane_on_its_own_side(env):
    park_rackets(env, ball=(0.3, 3.0, 6.0, 0.0), last_hitter=A)  # touches the plane, never crosses
    rew = env.step(act())[1]
    assert rew["player_1"] == core.HIT_REWARD and ball(env)[0] > 0


@pytest.mark.parametrize("y, rewarded", [(9.4, True), (10.6, False), (-0.6, True)])
def test_crossing_reward_only_within_the_trigger_height(env, y, rewarded):
    park_rackets(env, ball=(-0.6, y, 9.0, 9.0 if y < 0 else 0.0), last_hitter=A)
    total = sum(env.step(act())[1]["player_1"] for _ in range(2))
    assert (total == core.HIT_REWARD) == rewarded


@pytest.mark.parametrize(
    "ball_state, last, penalised",
    [
        ((-4.0, -2.7, 0, -5.0), B, A),  # floor A penalises A, whoever hit last
        ((4.0, -2.7, 0, -5.0), A, B),  # floor B penalises B
        ((-11.6, 3.0, -9.0, 0), A, A),  # wall: A if A hit last
        ((11.6, 3.0, 9.0, 0), B, B),  # wall: otherwise B
        ((-11.6, 3.0, -9.0, 0), core.NOBODY, B),  # nobody hit it yet: B
        ((-0.7, -1.5, 9.0, 0), A, A),  # net: A if A hit last
        ((0.7, -1.5, -9.0, 0), B, B),  # net: otherwise B
    ],
)
def test_penalties_end_the_episode(env, ball_state, last, penalised):
    park_rackets(env, ball=ball_state, last_hitter=last)
    _, rew, term, trunc, _ = env.step(act())
    expected = {"player_0": 0.0, "player_1": 0.0}
    expected["player_1" if penalised == A else "player_0"] = core.MISS_REWARD
    assert rew == expected
    assert term == {"player_0": True, "player_1": True}
    assert trunc == {"player_0": False, "player_1": False}
    assert env.agents == []


def test_penalty_sets_the_other_agents_reward_to_zero():
    bodies = np.zeros((1, 12), np.float32)
    bodies[0, 4:12] = (10.0, REST, 0, 0, -10.0, REST, 0, 0)
    bodies[0, 0:4] = (-4.0, -2.7, 0.0, -5.0)
    flags = np.zeros((1, 4), np.int64)
    rewards = np.array([[0.1, 0.1]])  # both earned +0.1 earlier in this env step
    assert core._physics_step(bodies, flags, np.zeros((1, 2, 2), np.float32), rewards, 0)
    assert rewards[0].tolist() == [0.0, 0.1 + core.MISS_REWARD]


def keep_ball_in_play(env):
    env.core.bodies[0, 0:4] = (5.0, 6.0, 0.0, 0.0)


def test_truncation_on_step_1001():
    env = TennisParallelEnv()
    env.reset(seed=0)
    assert env.max_cycles == 1001
    for step in range(1, 1001):
        keep_ball_in_play(env)
        _, _, term, trunc, _ = env.step(act())
        assert not term["player_0"] and not trunc["player_0"], step
    keep_ball_in_play(env)
    _, _, term, trunc, _ = env.step(act())
    assert trunc == {"player_0": True, "player_1": True} and not term["player_0"]
    assert env.agents == [] and env.core.episode_steps() == 1001


# --- Observations ------------------------------------------------------------------------------
def frame(env, agent, ball_velocity=False):
    m = core.mirror(agent)
    x, y, vx, vy = racket(env, agent)
    bx, by, bvx, bvy = ball(env)
    tail = (m * bvx, bvy) if ball_velocity else (m * vx, vy)
    return np.array([m * x, y, m * vx, vy, m * bx, by, *tail], np.float32)


@pytest.mark.parametrize("ball_velocity", [False, True])
def test_observation_layout_and_stacking(ball_velocity):
    env = TennisParallelEnv(observe_ball_velocity=ball_velocity)
    obs, _ = env.reset(seed=4)
    names = {B: "player_0", A: "player_1"}
    history = {agent: [np.zeros(8), np.zeros(8), frame(env, agent, ball_velocity)] for agent in names}
    for agent, name in names.items():
        assert np.array_equal(obs[name], np.concatenate(history[agent]))
    env.core.bodies[0, 0:4] = (3.0, 4.0, -2.0, 1.0)  # a moving ball, so slots 6-7 tell
    for _ in range(4):
        obs = env.step(act((0.3, 0), (-0.4, 0)))[0]
        for agent, name in names.items():
            history[agent] = history[agent][1:] + [frame(env, agent, ball_velocity)]
            assert np.array_equal(obs[name], np.concatenate(history[agent]))
            newest = obs[name][16:]
            racket_velocity = newest[2:4]
            assert np.array_equal(newest[6:8], racket_velocity) != ball_velocity


def test_mirrored_state_gives_swapped_observations():
    e1, e2 = TennisParallelEnv(), TennisParallelEnv()
    e1.reset(seed=0)
    e2.reset(seed=0)
    place(e1, ball=(2.0, 3.0, -1.0, 0.5), rackets={A: (-6.0, -1.7, 3.0, 0.0), B: (7.0, REST, 0, 0)})
    place(e2, ball=(-2.0, 3.0, 1.0, 0.5), rackets={B: (6.0, -1.7, -3.0, 0.0), A: (-7.0, REST, 0, 0)})
    for step in range(6):
        o1 = e1.step(act((0.2, 0.0), (0.7, 0.6)))[0]
        o2 = e2.step(act((0.7, 0.6), (0.2, 0.0)))[0]
        if step < 2:  # the stacks still hold frames from before the states were placed
            continue
        assert np.array_equal(o1["player_0"], o2["player_1"])
        assert np.array_equal(o1["player_1"], o2["player_0"])
