"""Episode pictures for the half-field-offense simulator: trajectory PNGs and animated GIFs.

A visualisation tool, not a hot path: :func:`dcdac_jax.soccer.episode.rollout_episode` records
one lane's episode (re-exported here), ``plot_episode`` draws the whole episode on the half pitch
(trajectories fade in from faint at the start to strong at the end, like Fig. 4 of the paper)
and ``animate_episode`` plays it cycle by cycle with short trails.

Coordinates are rcssserver's global frame in metres: the offense attacks +x (the goal line is
x = 52.5), and **y grows downward** (rcssserver convention). The pictures therefore draw the y
axis inverted (negative y at the top), so they look like the rcssserver monitor (``rcssmonitor``)
with the attacked goal on the right. Body directions are drawn in the same frame, so angle +90
degrees points down the picture.

Colours: attackers in blue shades, the goalkeeper in orange, the other defenders in red shades,
the ball in black. Matplotlib runs with the non-interactive Agg backend (no display needed).
"""

from __future__ import annotations

import math

import matplotlib

matplotlib.use("Agg")  # no display; must precede pyplot

import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib import animation  # noqa: E402
from matplotlib.collections import LineCollection  # noqa: E402
from matplotlib.lines import Line2D  # noqa: E402
from matplotlib.patches import Arc, Rectangle  # noqa: E402

from dcdac_jax.soccer.actions import random_policy  # noqa: E402,F401  (re-exported)
from dcdac_jax.soccer.episode import (  # noqa: E402,F401  (re-exported: recording, then drawing)
    MAX_RENDER_STEPS,
    Episode,
    go_to_ball_and_shoot_policy,
    rollout_episode,
)
from dcdac_jax.soccer.params import GOAL_DEPTH, EnvParams  # noqa: E402

# pitch geometry not in EnvParams (rcssserver field constants)
_GOAL_AREA_LENGTH = 5.5
_GOAL_AREA_HALF_WIDTH = 9.16
_CENTRE_CIRCLE_R = 9.15
_PENALTY_SPOT_DIST = 11.0
_PITCH_COLOUR = "#e8f3e3"
_LINE_COLOUR = "#7a8f74"


# ----------------------------------------------------------------------------------- drawing


def _player_styles(num_offense: int, num_defense: int):
    """[(label, rgb)] per player: attackers blue shades, goalkeeper orange, defenders red shades."""
    blues = plt.get_cmap("Blues")
    reds = plt.get_cmap("Reds")
    styles = []
    for i in range(num_offense):
        shade = 0.85 - 0.45 * (i / max(num_offense - 1, 1)) if num_offense > 1 else 0.8
        styles.append((f"attacker {i + 1}", blues(shade)[:3]))
    if num_defense >= 1:
        styles.append(("goalkeeper", (1.0, 0.55, 0.0)))
    nf = num_defense - 1
    for j in range(max(nf, 0)):
        shade = 0.85 - 0.45 * (j / max(nf - 1, 1)) if nf > 1 else 0.75
        styles.append((f"defender {j + 1}", reds(shade)[:3]))
    return styles


def draw_pitch(ax, params: EnvParams | None = None):
    """Half pitch (x in [0, 52.5], y in [-34, 34]) with the y axis inverted like rcssmonitor."""
    p = EnvParams() if params is None else params
    L, W = float(p.pitch_half_length), float(p.pitch_half_width)
    g, bx, bw = float(p.goal_half_width), float(p.penalty_area_x), float(p.penalty_area_half_width)
    kw = dict(color=_LINE_COLOUR, lw=1.2, zorder=1)
    ax.set_facecolor("white")
    ax.add_patch(Rectangle((0, -W), L, 2 * W, facecolor=_PITCH_COLOUR, edgecolor=_LINE_COLOUR, lw=1.5, zorder=0))
    ax.add_patch(Rectangle((bx, -bw), L - bx, 2 * bw, fill=False, ec=_LINE_COLOUR, lw=1.2, zorder=1))
    ax.add_patch(
        Rectangle(
            (L - _GOAL_AREA_LENGTH, -_GOAL_AREA_HALF_WIDTH),
            _GOAL_AREA_LENGTH,
            2 * _GOAL_AREA_HALF_WIDTH,
            fill=False,
            ec=_LINE_COLOUR,
            lw=1.0,
            zorder=1,
        )
    )
    ax.add_patch(Rectangle((L, -g), GOAL_DEPTH, 2 * g, facecolor="#d9d9d9", edgecolor="#444444", lw=1.8, zorder=1))
    # centre circle: the half on this side of the halfway line (x = 0)
    ax.add_patch(Arc((0, 0), 2 * _CENTRE_CIRCLE_R, 2 * _CENTRE_CIRCLE_R, theta1=-90, theta2=90, **kw))  # pyright: ignore[reportArgumentType]
    ax.plot([0], [0], marker="o", ms=2.5, color=_LINE_COLOUR, zorder=1)
    spot = L - _PENALTY_SPOT_DIST
    ax.plot([spot], [0], marker="o", ms=2.5, color=_LINE_COLOUR, zorder=1)
    half = math.degrees(math.acos((spot - bx) / _CENTRE_CIRCLE_R))  # penalty arc outside the box
    ax.add_patch(Arc((spot, 0), 2 * _CENTRE_CIRCLE_R, 2 * _CENTRE_CIRCLE_R, theta1=180 - half, theta2=180 + half, **kw))  # pyright: ignore[reportArgumentType]
    ax.set_xlim(-2.0, L + GOAL_DEPTH + 2.0)
    ax.set_ylim(W + 2.0, -W - 2.0)  # inverted: rcssserver y grows downward
    ax.set_aspect("equal")
    ax.set_xlabel("x [m] (attacking toward +x)")
    ax.set_ylabel("y [m] (rcssserver: y grows downward)")
    ax.tick_params(labelsize=8)


def _fading_segments(xy: np.ndarray, rgb, alpha_min=0.08, alpha_max=1.0, lw=1.8, zorder=3):
    """LineCollection for a path ``xy`` [N, 2] whose alpha grows linearly along it."""
    seg = np.stack([xy[:-1], xy[1:]], axis=1)  # [N-1, 2, 2]
    n = len(seg)
    alpha = np.linspace(alpha_min, alpha_max, n) if n > 1 else np.full((n,), alpha_max)
    colours = np.concatenate([np.tile(np.asarray(rgb, float), (n, 1)), alpha[:, None]], axis=1)
    return LineCollection(seg, colors=colours, linewidths=lw, zorder=zorder, capstyle="round")  # pyright: ignore[reportArgumentType]


def _heading(ax, pos, body, rgb, length=1.8, zorder=5):
    d = np.stack([np.cos(body), np.sin(body)], axis=-1) * length
    return ax.plot([pos[0], pos[0] + d[0]], [pos[1], pos[1] + d[1]], color=rgb, lw=1.2, zorder=zorder)[0]


def _title(episode: Episode, title: str | None) -> str:
    base = f"{episode.scenario}: {episode.outcome_name}, {episode.length} cycles"
    return base if title is None else f"{title}\n{base}"


def _legend_handles(styles):
    h = [Line2D([], [], color=c, marker="o", lw=2, ms=7, mec="k", mew=0.6, label=lbl) for lbl, c in styles]
    h.append(Line2D([], [], color="k", marker="o", lw=1.5, ms=5, label="ball"))
    h.append(Line2D([], [], color="0.4", marker="o", lw=0, ms=6, mfc="none", label="start"))
    return h


def _legend(ax, handles):
    """Legend below the pitch, so it hides no trajectory."""
    ax.legend(
        handles=handles,
        loc="upper center",
        bbox_to_anchor=(0.5, -0.07),
        fontsize=7,
        frameon=False,
        ncol=min(len(handles), 4),
        handlelength=2.2,
        columnspacing=1.2,
    )


def plot_episode(
    episode: Episode,
    path,
    title: str | None = None,
    params: EnvParams | None = None,
    dpi: int = 120,
    figsize=(6.4, 7.6),
):
    """Write a PNG of the whole episode on the half pitch.

    Each trajectory (players ``episode.players`` [T+1, P, 2], ball ``episode.ball`` [T+1, 2]) is
    drawn as segments fading in from faint (start) to strong (end); hollow circles mark start
    positions, filled circles the final positions with a tick for the body direction. The
    title gives the scenario, the outcome and the length. Returns ``path``.
    """
    styles = _player_styles(episode.num_offense, episode.num_defense)
    fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
    draw_pitch(ax, params)
    for i, (_, rgb) in enumerate(styles):
        xy = episode.players[:, i]
        ax.add_collection(_fading_segments(xy, rgb, lw=2.0))
        ax.plot(*xy[0], marker="o", ms=6, mfc="none", mec=rgb, mew=1.2, zorder=4)
        ax.plot(*xy[-1], marker="o", ms=8, color=rgb, mec="k", mew=0.6, zorder=6)
        _heading(ax, xy[-1], episode.body[-1, i], "k", zorder=7)
    ax.add_collection(_fading_segments(episode.ball, (0.0, 0.0, 0.0), lw=1.4, zorder=5))
    ax.plot(*episode.ball[0], marker="o", ms=5, mfc="none", mec="k", mew=1.0, zorder=6)
    ax.plot(*episode.ball[-1], marker="o", ms=5, color="k", mec="white", mew=0.8, zorder=8)
    _legend(ax, _legend_handles(styles))
    ax.set_title(_title(episode, title), fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def animate_episode(
    episode: Episode,
    path,
    fps: int = 10,
    trail: int = 12,
    title: str | None = None,
    params: EnvParams | None = None,
    dpi: int = 80,
    figsize=(6.4, 7.6),
):
    """Write an animated GIF (PillowWriter), one frame per recorded state (T+1 frames).

    Frame t shows every player and the ball at step t with a trail over the previous
    ``trail`` cycles (fading), and body-direction ticks. Returns ``path``.
    """
    styles = _player_styles(episode.num_offense, episode.num_defense)
    fig, ax = plt.subplots(figsize=figsize, dpi=dpi)
    draw_pitch(ax, params)
    _legend(ax, _legend_handles(styles)[:-1])
    paths = [episode.players[:, i] for i in range(len(styles))] + [episode.ball]
    rgbs = [c for _, c in styles] + [(0.0, 0.0, 0.0)]
    trails = [
        ax.add_collection(LineCollection([], linewidths=2.0 if k < len(styles) else 1.4, zorder=3))
        for k in range(len(paths))
    ]
    dots = [ax.plot([], [], marker="o", ms=8, color=c, mec="k", mew=0.6, lw=0, zorder=6)[0] for c in rgbs[:-1]]
    dots.append(ax.plot([], [], marker="o", ms=5, color="k", mec="white", mew=0.8, lw=0, zorder=8)[0])
    ticks = [ax.plot([], [], color="k", lw=1.2, zorder=7)[0] for _ in styles]
    n = episode.ball.shape[0]
    lead = f"{title}\n" if title else ""
    head = ax.set_title(f"{lead}{episode.scenario}: cycle {n - 1}/{n - 1}  {episode.outcome_name}", fontsize=10)

    def update(t):
        lo = max(0, t - trail)
        for k, xy in enumerate(paths):
            seg = np.stack([xy[lo:t], xy[lo + 1 : t + 1]], axis=1) if t > lo else np.zeros((0, 2, 2))
            m = len(seg)
            alpha = np.linspace(0.1, 1.0, m) if m > 1 else np.ones((m,))
            trails[k].set_segments(seg)  # pyright: ignore[reportAttributeAccessIssue]
            trails[k].set_color(np.concatenate([np.tile(np.asarray(rgbs[k], float), (m, 1)), alpha[:, None]], axis=1))  # pyright: ignore[reportArgumentType]
            dots[k].set_data([xy[t, 0]], [xy[t, 1]])
        for i, tk in enumerate(ticks):
            p, b = episode.players[t, i], episode.body[t, i]
            tk.set_data([p[0], p[0] + 1.8 * math.cos(b)], [p[1], p[1] + 1.8 * math.sin(b)])
        status = episode.outcome_name if t == n - 1 else "IN_PLAY"
        head.set_text(f"{lead}{episode.scenario}: cycle {t}/{n - 1}  {status}")
        return trails + dots + ticks + [head]

    fig.tight_layout()
    anim = animation.FuncAnimation(fig, update, frames=n, blit=False)
    anim.save(path, writer=animation.PillowWriter(fps=fps), dpi=dpi)
    plt.close(fig)
    return path


__all__ = [
    "MAX_RENDER_STEPS",
    "Episode",
    "rollout_episode",
    "random_policy",
    "go_to_ball_and_shoot_policy",
    "plot_episode",
    "animate_episode",
    "draw_pitch",
]
