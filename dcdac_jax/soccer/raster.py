"""One lane's state as a picture: an RGB array drawn with numpy alone (no matplotlib, no display).

The frames of the Gymnasium adapters' ``render_mode="rgb_array"``; :mod:`dcdac_jax.soccer.render`
draws the matplotlib pictures of whole episodes.
"""

from __future__ import annotations

import jax
import numpy as np

from dcdac_jax.soccer.env import Env
from dcdac_jax.soccer.params import GOAL_DEPTH

__all__ = ["render_rgb"]

_PITCH_RGB = (232, 243, 227)
_LINE_RGB = (122, 143, 116)
_GOAL_RGB = (170, 170, 170)
_ATTACKER_RGB = (31, 119, 180)
_GOALIE_RGB = (255, 140, 0)
_DEFENDER_RGB = (214, 39, 40)


def render_rgb(env: Env, state, scale: float = 6.0) -> np.ndarray:
    """One lane's ``state`` as a picture: uint8 ``[H, W, 3]``, ``scale`` pixels per metre.

    The half pitch (x in [0, 52.5], y in [-34, 34], 2 m margin) with the penalty box and the goal
    on the right; rows grow with y as rcssserver's y grows downward (rcssmonitor's view).
    Attackers blue, the goalkeeper orange, other defenders red (1 m discs with a dark dot 1 m
    along the body direction), the ball black.
    """
    s = jax.device_get(state)
    p = env.default_params
    length, width = float(p.pitch_half_length), float(p.pitch_half_width)
    x0, x1, y0, y1 = -2.0, length + GOAL_DEPTH + 2.0, -width - 2.0, width + 2.0
    h, w = round((y1 - y0) * scale), round((x1 - x0) * scale)
    xs = (x0 + (np.arange(w) + 0.5) / scale)[None, :]
    ys = (y0 + (np.arange(h) + 0.5) / scale)[:, None]
    img = np.full((h, w, 3), 255, np.uint8)
    t = 1.0 / scale  # half line thickness: lines about 2 px wide

    def box(xa, xb, ya, yb):
        return (xs >= xa) & (xs <= xb) & (ys >= ya) & (ys <= yb)

    def outline(xa, xb, ya, yb):
        return box(xa - t, xb + t, ya - t, yb + t) & ~box(xa + t, xb - t, ya + t, yb - t)

    def disc(centre, radius):
        return (xs - float(centre[0])) ** 2 + (ys - float(centre[1])) ** 2 <= radius**2

    goal, bx, bw = float(p.goal_half_width), float(p.penalty_area_x), float(p.penalty_area_half_width)
    img[box(0.0, length, -width, width)] = _PITCH_RGB
    img[outline(0.0, length, -width, width)] = _LINE_RGB
    img[outline(bx, length, -bw, bw)] = _LINE_RGB
    img[box(length, length + GOAL_DEPTH, -goal, goal)] = _GOAL_RGB
    img[outline(length, length + GOAL_DEPTH, -goal, goal)] = (68, 68, 68)
    a = env.scenario.num_offense
    for i, (pos, body) in enumerate(zip(np.asarray(s.player_pos), np.asarray(s.player_body))):
        rgb = _ATTACKER_RGB if i < a else _GOALIE_RGB if i == a else _DEFENDER_RGB
        img[disc(pos, 1.0)] = rgb
        img[disc(pos + np.array([np.cos(body), np.sin(body)]), 0.35)] = (20, 20, 20)
    img[disc(np.asarray(s.ball_pos), 0.7)] = (0, 0, 0)
    return img
