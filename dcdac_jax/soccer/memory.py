"""What an HFO attacker knows without ``--fullstate``: librcsc's world model, cycle by cycle.

With ``EnvParams.perception = "hfo"`` each attacker keeps a :class:`Memory` of every player and
the ball, updated once per cycle by :func:`look`:

- its neck turns the face toward the ball it believes in, at most ``max_neck_angle`` either
  side of the body, unless the ball was seen at the last look, is within the visible distance
  or beyond the neck's reach: then the neck scans toward where the picture is oldest (HFO's
  agents set librcsc's ``Neck_TurnToBallOrScan``, whose scan is ``Neck_ScanField``);
- its view width follows the believed ball distance as agent2d's ``View_Tactical`` sets it
  (wide beyond ``view_wide_dist`` or with the ball forgotten, normal beyond
  ``view_normal_dist``, nearer ``View_Synch``'s pattern of one normal cycle and two narrow
  ones: 45, 90 and 180 degrees, rcssserver's ``visible_angle`` times 0.5, 1 and 2 without
  ``synch_see``; the distances fitted to a recorded game, ``tests/fixtures/views/view_2v2.npz``),
  and a see message comes every ``see_period_*`` cycles for that width (rcssserver sends one
  each 75 / 150 / 300 ms of 100 ms cycles);
- on a see cycle an object within half the view width of the face, or within
  ``visible_distance`` of the attacker, is seen where rcssserver's quantised sight puts it
  (:func:`dcdac_jax.soccer.perception.seen_positions`, with ``sight_noise``); its count
  restarts at 0;
- an object not seen keeps its last seen position and its count grows: a player is forgotten
  at ``player_pos_count_thr`` cycles (librcsc's ``PlayerObject::posValid``), the ball's
  relative position is valid below ``ball_rpos_count_thr`` (``BallObject::rposValid``); an
  unseen ball moves on with its believed velocity, decaying as the ball does (librcsc's
  ``BallObject::update``).

Not modelled: the attacker's own localisation error (it knows where it is), players seen far
away without their uniform number (``unum_far_length``), teammates' messages (``say``), the
neck's scan when the ball is lost and ghost checks of remembered players inside the view.
"""

from __future__ import annotations

import jax
import jax.numpy as jnp
from flax import struct

from dcdac_jax.soccer import perception
from dcdac_jax.soccer.params import EnvParams, Scenario
from dcdac_jax.soccer.physics import atan2

__all__ = ["Memory", "face_direction", "in_view", "initial", "look", "view_width"]

DEG = jnp.pi / 180.0
_FORGOTTEN = 1 << 20  # a count for "never seen"


class Memory(struct.PyTreeNode):
    """Each attacker's picture of the world (A attackers, P players). Counts are cycles since the
    object was last seen (librcsc's ``posCount``)."""

    pos: jax.Array  # [A, P, 2] where each attacker believes each player is (m); its own row exact
    count: jax.Array  # [A, P] int32
    ball_pos: jax.Array  # [A, 2] where each attacker believes the ball is (m)
    ball_vel: jax.Array  # [A, 2] its believed ball velocity (m/cycle)
    ball_count: jax.Array  # [A] int32
    face: jax.Array  # [A] the face direction of the last look (radians, global)
    view: jax.Array  # [A] the view width of the last look (degrees)


def _wrap(a):
    """Angles into [-pi, pi)."""
    return (a + jnp.pi) % (2.0 * jnp.pi) - jnp.pi


def _ball_from(self_pos, body, ball_pos):
    """``(bearing of the ball from the body [A] in [-pi, pi), distance [A] m)``."""
    rel = ball_pos - self_pos
    return _wrap(atan2(rel[:, 1], rel[:, 0]) - body), jnp.sqrt(jnp.sum(rel**2, axis=-1))


def _neck(bearing, params: EnvParams):
    """The neck angle [A] (radians) turned toward ``bearing``, within ``max_neck_angle``."""
    return jnp.clip(bearing, -params.max_neck_angle * DEG, params.max_neck_angle * DEG)


def face_direction(self_pos, body, ball_pos, params: EnvParams):
    """[A] the face direction (radians) turned toward ``ball_pos`` [A, 2] within
    ``max_neck_angle`` of ``body`` [A]; self_pos [A, 2]."""
    return body + _neck(_ball_from(self_pos, body, ball_pos)[0], params)


SCAN_DIRECTIONS = 7
"""Face directions a scanning neck chooses from, evenly spread over the neck's range."""


def scan_direction(self_pos, body, width, pos, count, params: EnvParams):
    """[A] the face direction (radians) a scanning neck turns to: of :data:`SCAN_DIRECTIONS`
    spread over body +- ``max_neck_angle``, the one whose view of ``width`` [A] (degrees) holds
    the most cycles of staleness (counts [A, P], capped at ``player_pos_count_thr``) of the
    remembered players ``pos`` [A, P, 2] (librcsc's ``Neck_ScanPlayers``: look where the picture
    is oldest)."""
    offsets = jnp.linspace(-params.max_neck_angle, params.max_neck_angle, SCAN_DIRECTIONS) * DEG  # [K]
    faces = body[:, None] + offsets[None, :]  # [A, K]
    rel = pos - self_pos[:, None, :]  # [A, P, 2]
    d = jnp.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    bearing = atan2(rel[..., 1], rel[..., 0])  # [A, P]
    off = jnp.abs(_wrap(bearing[:, None, :] - faces[:, :, None]))  # [A, K, P]
    stale = jnp.minimum(count, params.player_pos_count_thr).astype(jnp.float32)
    stale = jnp.where(d > params.visible_distance, stale, 0.0)  # sensed anyway
    inside = off <= 0.5 * width[:, None, None] * DEG
    score = jnp.sum(jnp.where(inside, stale[:, None, :], 0.0), axis=-1)  # [A, K]
    best = jnp.argmax(score, axis=-1)
    return jnp.take_along_axis(faces, best[:, None], axis=-1)[:, 0]


def view_width(self_pos, ball_pos, ball_count, params: EnvParams, time=0):
    """``(width degrees [A], see period cycles [A])`` by the believed ball distance at cycle
    ``time``: wide beyond ``view_wide_dist`` or with the ball lost, normal beyond
    ``view_normal_dist``; nearer, the see-synchronising pattern of librcsc's ``View_Synch``
    (one normal cycle, then ``view_synch_cycle - 1`` narrow ones)."""
    return _view_width(jnp.sqrt(jnp.sum((ball_pos - self_pos) ** 2, axis=-1)), ball_count, params, time)


def _view_width(d, ball_count, params: EnvParams, time):
    """:func:`view_width` from the believed ball distance ``d`` [A]."""
    lost = ball_count >= params.ball_vel_count_thr
    wide = lost | (d > params.view_wide_dist)
    normal = ~wide & ((d > params.view_normal_dist) | (time % params.view_synch_cycle == 0))
    width = jnp.where(wide, params.view_wide, jnp.where(normal, params.view_normal, params.view_narrow))
    period = jnp.where(wide, params.see_period_wide, jnp.where(normal, params.see_period_normal,
                                                                  params.see_period_narrow))  # fmt: skip
    return width, period


def _geometry(self_pos, face, targets):
    """``(rel [A, N, 2], distance [A, N], bearing from the face [A, N] in [-pi, pi))``."""
    rel = targets[None, :, :] - self_pos[:, None, :]
    d = jnp.sqrt(rel[..., 0] ** 2 + rel[..., 1] ** 2)
    return rel, d, _wrap(atan2(rel[..., 1], rel[..., 0]) - face[:, None])


def in_view(self_pos, face, width, targets, params: EnvParams):
    """bool [A, N]: each target [N, 2] within half the view ``width`` [A] (degrees) of the face
    [A] (radians), or within ``visible_distance`` of the viewer [A, 2]."""
    _, d, off = _geometry(self_pos, face, targets)
    return _visible(d, off, width, params)


def _visible(d, off, width, params: EnvParams):
    return (jnp.abs(off) <= 0.5 * width[:, None] * DEG) | (d <= params.visible_distance)


def _seen(self_pos, rel, d, off, params: EnvParams, normals):
    """Where rcssserver's sight puts each target (:func:`perception.seen_positions` with the
    face as the viewer's direction) from the geometry of :func:`_geometry`: the bearing rounded
    to a whole degree turns the unit vector ``rel / d`` by the rounding's residual (under half a
    degree: its sine and cosine to third order), so no angle is converted back."""
    delta = jnp.round(off / DEG) * DEG - off  # [A, N], |delta| <= 0.5 degree
    c, sn = 1.0 - 0.5 * delta * delta, delta - delta * delta * delta / 6.0
    inv = 1.0 / jnp.maximum(d, 1e-12)
    ux, uy = rel[..., 0] * inv, rel[..., 1] * inv
    seen_d = jnp.where(d > 0.0, perception.seen_distance(d, params), 0.0)
    seen = self_pos[:, None, :] + seen_d[..., None] * jnp.stack([ux * c - uy * sn, uy * c + ux * sn], axis=-1)
    return seen + (params.sight_noise * d)[..., None] * normals


def look(mem: Memory, state, params: EnvParams, sc: Scenario) -> Memory:
    """``mem`` after the cycle of ``state`` (the state after the step: its time, positions)."""
    a, p = sc.num_offense, sc.num_players
    me, body = state.player_pos[:a], state.player_body[:a]
    # the ball moves on in the picture until it is seen again
    ball_guess = mem.ball_pos + mem.ball_vel
    to_ball, ball_dist = _ball_from(me, body, ball_guess)
    width, period = _view_width(ball_dist, mem.ball_count, params, state.time)
    # librcsc's Neck_TurnToBallOrScan: a ball seen at the last look, within the visible distance or
    # beyond the neck's reach lets the neck scan the field; otherwise it turns to the ball
    reach = (params.max_neck_angle + 0.5 * width + 2.0) * DEG
    scan = (mem.ball_count <= 0) | (ball_dist < params.visible_distance - 0.2)
    scan = params.neck_scan & (scan | (jnp.abs(to_ball) > reach))
    face = jnp.where(scan, scan_direction(me, body, width, mem.pos, mem.count, params), body + _neck(to_ball, params))
    see = state.time % period == 0  # [A]: a see message this cycle
    sight = jnp.concatenate([state.player_pos, state.ball_pos[None]], axis=0)  # [P + 1, 2]
    # the sight error's draws only when there is one (params are the same for every lane)
    normals = jax.lax.cond(params.sight_noise > 0.0, lambda: perception.sight_normals(state, a),
                           lambda: jnp.broadcast_to(jnp.zeros_like(state.player_pos)[None], (a, p, 2)))  # fmt: skip
    noise = jnp.concatenate([normals, jnp.zeros((a, 1, 2))], axis=1)  # the ball: quantised only
    rel, d, off = _geometry(me, face, sight)
    seen_where = _seen(me, rel, d, off, params, noise)  # [A, P + 1, 2]
    visible = _visible(d, off, width, params) & see[:, None]  # [A, P + 1]
    own = jnp.eye(a, p, dtype=bool)
    pos = jnp.where((visible[:, :p] & ~own)[..., None], seen_where[:, :p], mem.pos)
    pos = jnp.where(own[..., None], state.player_pos[None], pos)
    count = jnp.where(visible[:, :p] | own, 0, jnp.minimum(mem.count + 1, _FORGOTTEN))
    ball_seen = visible[:, p]
    ball_pos = jnp.where(ball_seen[:, None], seen_where[:, p], ball_guess)
    ball_vel = jnp.where(ball_seen[:, None], state.ball_vel[None], mem.ball_vel * params.ball_decay)
    ball_count = jnp.where(ball_seen, 0, jnp.minimum(mem.ball_count + 1, _FORGOTTEN))
    f32 = lambda x: jnp.asarray(x, jnp.float32)
    return Memory(f32(pos), count.astype(jnp.int32), f32(ball_pos), f32(ball_vel), ball_count.astype(jnp.int32),
                  f32(face), f32(width))  # fmt: skip


def initial(state, params: EnvParams, sc: Scenario) -> Memory:
    """The picture at an episode's start: each attacker knows itself and the ball (which it
    watches as the trial begins, quantised as seen); the other players are not known until it
    sees them."""
    a, p = sc.num_offense, sc.num_players
    me = state.player_pos[:a]
    rel, d, off = _geometry(me, state.player_body[:a], state.ball_pos[None])
    ball = _seen(me, rel, d, off, params, jnp.zeros((a, 1, 2)))[:, 0]
    own = jnp.eye(a, p, dtype=bool)
    return Memory(
        pos=jnp.broadcast_to(state.player_pos[None], (a, p, 2)),
        count=jnp.where(own, 0, _FORGOTTEN).astype(jnp.int32),
        ball_pos=ball,
        ball_vel=jnp.zeros((a, 2)),
        ball_count=jnp.zeros((a,), jnp.int32),
        face=state.player_body[:a],
        view=jnp.full((a,), params.view_wide, jnp.float32),
    )
