"""rcssserver physics for one lane: dash, turn, kick, movement with noise, collisions, stamina.

Sources (rcssserver): ``Player::dash``, ``Player::turn``, ``Player::kick``, ``MPObject::_inc``,
``Stadium::collisions``, ``Player::updateStamina``. Angles in radians (rcssserver's protocol uses degrees), y grows
"down" as in rcssserver, so a positive angle turns to the player's right.

A cycle (``simulate``): every player's one command is applied against the state left by the
previous cycle (dash/kick add to acceleration accumulators, turn writes the body angle), then
every object moves, overlapping objects are separated, and stamina recovers.
"""

from __future__ import annotations

import functools
import math
import operator

import jax
import jax.numpy as jnp
from flax import struct

from dcdac_jax.soccer import threefry
from dcdac_jax.soccer.params import EnvParams, unit
from dcdac_jax.soccer.state import EnvState

NONE, DASH, TURN, KICK = 0, 1, 2, 3
PI = math.pi


@struct.dataclass
class Command:
    """One low-level command per player: ``kind`` in {NONE, DASH, TURN, KICK} [P] int32.

    ``power`` [P]: dash/kick power in [-100, 100], or the turn moment in radians for TURN.
    ``direction`` [P]: dash/kick direction relative to the body, radians.
    """

    kind: jax.Array
    power: jax.Array
    direction: jax.Array

    @staticmethod
    def noop(n: int) -> Command:
        z = jnp.zeros((n,), jnp.float32)
        return Command(jnp.zeros((n,), jnp.int32), z, z)


def concat_commands(*cmds: Command) -> Command:
    return jax.tree.map(lambda *xs: jnp.concatenate(xs, axis=0), *cmds)


def norm_angle(a):
    """Wrap radians to [-pi, pi) (to float rounding: a result may land on pi itself).

    ``a - 2 pi floor((a + pi) / 2 pi)``: a floor and a multiply, where the float remainder
    (``%``) costs a division and sign fixes on every element.
    """
    return a - (2 * PI) * jnp.floor((a + PI) * (1.0 / (2 * PI)))


# atan(a) = a * P(a^2) on [0, 1], P of degree 8: a weighted least-squares fit to float64 atan
# on Chebyshev nodes (maximum error 9e-8 rad evaluated in float32)
_ATAN_COEFFS = (
    0.9999999403953552,
    -0.33332908153533936,
    0.19989615678787231,
    -0.1418042629957199,
    0.10549730807542801,
    -0.0730803832411766,
    0.04035060852766037,
    -0.01461702212691307,
    0.0024848973844200373,
)


def atan2(y, x):
    """``arctan2(y, x)`` in radians, [-pi, pi], within 4e-7 rad of the exact value.

    A polynomial on the octant ``min(|x|, |y|) / max(|x|, |y|)`` and three reflections: plain
    multiplies and selects, which XLA vectorises on CPU where its own atan2 runs element by
    element. Signs follow ``arctan2``: atan2(+-0, x < 0) = +-pi, atan2(0, 0) = 0.
    """
    ax, ay = jnp.abs(x), jnp.abs(y)
    big, small = jnp.maximum(ax, ay), jnp.minimum(ax, ay)
    a = small / jnp.where(big > 0, big, 1.0)
    s = a * a
    p = jnp.float32(_ATAN_COEFFS[-1])
    for c in _ATAN_COEFFS[-2::-1]:
        p = p * s + c
    r = a * p
    r = jnp.where(ay > ax, PI / 2 - r, r)
    r = jnp.where(x < 0, PI - r, r)
    return jnp.where(jnp.signbit(y), -r, r)


def angle_of(v):
    """Direction of vectors [..., 2] in radians (:func:`atan2`; atan2(0, 0) = 0)."""
    return atan2(v[..., 1], v[..., 0])


def dot(u, v):
    """u . v over the last axis of size 2 [..., 2] -> [...].

    Written with explicit components: XLA on CPU handles a reduction over a trailing axis of
    size 2 far more slowly than two slices.
    """
    return u[..., 0] * v[..., 0] + u[..., 1] * v[..., 1]


def _slices(x, axis: int):
    """The slices of ``x`` along ``axis``, in index order."""
    axis = axis % x.ndim
    return [jax.lax.index_in_dim(x, i, axis, keepdims=False) for i in range(x.shape[axis])]


def sum_axis(x, axis: int):
    """``jnp.sum(x, axis)`` for a small ``axis`` (players, ball-path samples), written out as
    slice additions in index order: XLA on CPU reduces a short axis of a batched array far more
    slowly than it adds the slices."""
    return functools.reduce(operator.add, _slices(x, axis))


def any_axis(x, axis: int):
    """``jnp.any(x, axis)`` for a small ``axis``, written out as :func:`sum_axis` is."""
    return functools.reduce(operator.or_, _slices(x, axis))


def length(v):
    return jnp.sqrt(dot(v, v))


def safe_length(v):
    """|v| with a gradient- and NaN-safe zero."""
    return jnp.sqrt(jnp.maximum(dot(v, v), 1e-12))


def dash_accel(power, direction, body, stamina, effort, params: EnvParams):
    """``Player::dash``: (accel [..., 2], stamina after the dash).

    Direction snaps to ``dash_angle_step``; back dashes (power < 0) cost twice the stamina;
    the rate is 1 straight ahead, ``side_dash_rate`` at 90 degrees, ``back_dash_rate`` behind.
    """
    power = jnp.clip(power, -params.max_power, params.max_power)
    step = params.dash_angle_step * (PI / 180.0)
    direction = jnp.clip(direction, -PI, PI)
    direction = step * jnp.round(direction / step)
    back = power < 0
    need = jnp.where(back, -2.0 * power, power)
    need = jnp.minimum(need, stamina + params.extra_stamina)
    stamina = jnp.maximum(0.0, stamina - need)
    power = jnp.where(back, -need / 2.0, need)
    adir = jnp.abs(direction)
    side = params.side_dash_rate
    rate = jnp.where(
        adir <= PI / 2,
        side + (1.0 - side) * (1.0 - adir / (PI / 2)),
        params.back_dash_rate - (params.back_dash_rate - side) * (1.0 - (adir - PI / 2) / (PI / 2)),
    )
    mag = jnp.abs(effort * power * rate * params.dash_power_rate)
    angle = body + direction + jnp.where(back, PI, 0.0)
    return mag[..., None] * unit(angle), stamina


def turn_body(body, moment, speed, noise_u, params: EnvParams):
    """``Player::turn``: moment clipped to +-180 deg, scaled by 1 + U(-rand, rand), over inertia.

    ``noise_u`` is U(0, 1) [...]; ``speed`` the player's current |v| (m/cycle).
    """
    moment = jnp.clip(moment, -PI, PI)
    r = params.player_rand * (2.0 * noise_u - 1.0)
    return norm_angle(body + moment * (1.0 + r) / (1.0 + params.inertia_moment * speed))


def kick_efficiency(player_pos, body, ball_pos, params: EnvParams):
    """(kickable [...] bool, efficiency [...], dir_diff [...], dist_ball [...]) of ``Player::kick``.

    efficiency = kick_power_rate * (1 - 0.25 dir_diff/pi - 0.25 dist_ball/kickable_margin),
    so accel = power * efficiency.
    """
    rel = ball_pos - player_pos
    d = length(rel)
    kickable = d <= params.kickable_area
    dir_diff = jnp.abs(norm_angle(angle_of(rel) - body))
    dist_ball = jnp.clip(d - params.player_size - params.ball_size, 0.0, params.kickable_margin)
    eff = params.kick_power_rate * (1.0 - 0.25 * dir_diff / PI - 0.25 * dist_ball / params.kickable_margin)
    return kickable, eff, dir_diff, dist_ball


def kick_accel(power, direction, player_pos, body, ball_pos, ball_vel, noise_r, noise_a, params: EnvParams):
    """``Player::kick``: ball acceleration [..., 2] (zero if the ball is not kickable).

    ``noise_r``, ``noise_a`` are U(0, 1) draws for the kick noise radius and angle.
    """
    power = jnp.clip(power, -params.max_power, params.max_power)
    direction = jnp.clip(direction, -PI, PI)
    kickable, eff, dir_diff, dist_ball = kick_efficiency(player_pos, body, ball_pos, params)
    accel = (power * eff)[..., None] * unit(body + direction)
    pos_rate = 0.5 + 0.25 * (dir_diff / PI + dist_ball / params.kickable_margin)
    speed_rate = 0.5 + 0.5 * length(ball_vel) / (params.ball_speed_max * params.ball_decay)
    max_rand = params.kick_rand * (jnp.abs(power) / params.max_power) * (pos_rate + speed_rate)
    accel = accel + (max_rand * noise_r)[..., None] * unit((2.0 * noise_a - 1.0) * PI)
    return jnp.where(kickable[..., None], accel, 0.0)


def move(pos, vel, accel, accel_max, speed_max, rand, decay, noise_r, noise_a):
    """``MPObject::_inc``: clip accel, v += a, clip speed, uniform-disc noise, p += v, v *= decay.

    Shapes [..., 2]; noise draws U(0, 1) [...]. Returns (pos, vel).
    """
    a_len = length(accel)
    accel = accel * jnp.where(a_len > accel_max, accel_max / jnp.maximum(a_len, 1e-12), 1.0)[..., None]
    vel = vel + accel
    v_len = length(vel)
    vel = vel * jnp.where(v_len > speed_max, speed_max / jnp.maximum(v_len, 1e-12), 1.0)[..., None]
    v_len = jnp.minimum(v_len, speed_max)
    vel = vel + (rand * v_len * noise_r)[..., None] * unit((2.0 * noise_a - 1.0) * PI)
    pos = pos + vel
    return pos, vel * decay


def collide(ball_pos, ball_vel, player_pos, player_vel, params: EnvParams):
    """One pass of rcssserver's collision rule.

    Overlapping players are pushed apart by half the overlap each; a ball overlapping a player is
    pushed out by the whole overlap; every object that collided gets velocity -0.1 v.
    Returns (ball_pos, ball_vel, player_pos, player_vel, collided_ball [P], collided_player [P]).
    """
    p = player_pos.shape[0]
    # player-player
    rel = player_pos[:, None, :] - player_pos[None, :, :]  # [P, P, 2], i minus j
    dist = safe_length(rel)
    not_self = ~jnp.eye(p, dtype=bool)
    overlap = jnp.where(not_self, jnp.maximum(0.0, 2 * params.player_size - dist), 0.0)
    fallback = jnp.array([1.0, 0.0])
    direction = jnp.where((dist > 1e-6)[..., None], rel / dist[..., None], fallback)
    push = sum_axis(0.5 * overlap[..., None] * direction, axis=1)
    hit_player = any_axis(overlap > 0, axis=1)
    # ball-player
    brel = ball_pos[None, :] - player_pos  # [P, 2]
    bdist = safe_length(brel)
    boverlap = jnp.maximum(0.0, params.player_size + params.ball_size - bdist)
    bdir = jnp.where((bdist > 1e-6)[..., None], brel / bdist[..., None], fallback)
    hit_ball = boverlap > 0
    ball_pos = ball_pos + sum_axis(boverlap[:, None] * bdir, axis=0)
    ball_vel = jnp.where(any_axis(hit_ball, axis=0), -0.1 * ball_vel, ball_vel)
    player_pos = player_pos + push
    player_vel = jnp.where((hit_player | hit_ball)[:, None], -0.1 * player_vel, player_vel)
    return ball_pos, ball_vel, player_pos, player_vel, hit_ball, hit_player


def update_stamina(stamina, effort, recovery, capacity, params: EnvParams):
    """``Player::updateStamina`` (once per cycle after movement)."""
    smax = params.stamina_max
    recovery = jnp.where(
        stamina <= params.recover_dec_thr * smax,
        jnp.maximum(params.recover_min, recovery - params.recover_dec),
        recovery,
    )
    effort = jnp.where(
        stamina <= params.effort_dec_thr * smax, jnp.maximum(params.effort_min, effort - params.effort_dec), effort
    )
    effort = jnp.where(stamina >= params.effort_inc_thr * smax, jnp.minimum(1.0, effort + params.effort_inc), effort)
    inc = jnp.minimum(jnp.minimum(recovery * params.stamina_inc_max, smax - stamina), capacity)
    inc = jnp.maximum(inc, 0.0)
    return stamina + inc, effort, recovery, capacity - inc


def simulate(state: EnvState, cmd: Command, key: jax.Array, params: EnvParams) -> EnvState:
    """Apply one command per player and advance the world by one cycle (no referee)."""
    n = state.num_players
    u = threefry.uniform(key, (7 * n + 2,))
    turn_u, kick_r, kick_a, pl_r, pl_a = (u[i * n : (i + 1) * n] for i in range(5))
    ball_r, ball_a = u[5 * n], u[5 * n + 1]
    is_dash, is_turn, is_kick = cmd.kind == DASH, cmd.kind == TURN, cmd.kind == KICK

    dash_a, stamina_after = dash_accel(cmd.power, cmd.direction, state.player_body, state.stamina, state.effort, params)
    player_accel = jnp.where(is_dash[:, None], dash_a, 0.0)
    stamina = jnp.where(is_dash, stamina_after, state.stamina)

    speed = length(state.player_vel)
    body = jnp.where(is_turn, turn_body(state.player_body, cmd.power, speed, turn_u, params), state.player_body)

    ka = kick_accel(
        cmd.power,
        cmd.direction,
        state.player_pos,
        state.player_body,
        state.ball_pos[None],
        state.ball_vel[None],
        kick_r,
        kick_a,
        params,
    )
    ball_accel = sum_axis(jnp.where(is_kick[:, None], ka, 0.0), axis=0)

    ball_pos, ball_vel = move(
        state.ball_pos,
        state.ball_vel,
        ball_accel,
        params.ball_accel_max,
        params.ball_speed_max,
        params.ball_rand,
        params.ball_decay,
        ball_r,
        ball_a,
    )
    player_pos, player_vel = move(
        state.player_pos,
        state.player_vel,
        player_accel,
        params.player_accel_max,
        params.player_speed_max,
        params.player_rand,
        params.player_decay,
        pl_r,
        pl_a,
    )
    ball_pos, ball_vel, player_pos, player_vel, hit_ball, hit_player = collide(
        ball_pos, ball_vel, player_pos, player_vel, params
    )
    stamina, effort, recovery, capacity = update_stamina(stamina, state.effort, state.recovery, state.capacity, params)
    return state.replace(
        ball_pos=ball_pos,
        ball_vel=ball_vel,
        player_pos=player_pos,
        player_vel=player_vel,
        player_body=body,
        stamina=stamina,
        effort=effort,
        recovery=recovery,
        capacity=capacity,
        collided_ball=hit_ball,
        collided_player=hit_player,
    )
