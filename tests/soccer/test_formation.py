"""agent2d's Delaunay formation (dcdac_jax/soccer/formation.py) against a float64 brute-force
interpolation over the same samples, and the table script's parser."""

import importlib.util
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np
import pytest

from dcdac_jax.soccer import deterministic, formation, make_env, skills

ROOT = Path(__file__).resolve().parents[2]
P = deterministic(make_env("2v2").default_params)

with np.load(formation.TABLE) as _f:
    BALL, POSITIONS, TRIANGLES = _f["ball"].astype(np.float64), _f["positions"].astype(np.float64), _f["triangles"]

home_all = jax.jit(jax.vmap(lambda b: formation.home_position(jnp.arange(1, 12), b)))


def reference(point):
    """Players 1..11 [11, 2] at ``point`` by float64 barycentric weights in the first triangle that
    contains it (orientation signs), found by looping over every triangle."""
    for tri in TRIANGLES:
        (x0, y0), (x1, y1), (x2, y2) = BALL[tri]
        det = (y1 - y2) * (x0 - x2) + (x2 - x1) * (y0 - y2)
        w0 = ((y1 - y2) * (point[0] - x2) + (x2 - x1) * (point[1] - y2)) / det
        w1 = ((y2 - y0) * (point[0] - x2) + (x0 - x2) * (point[1] - y2)) / det
        w = np.array([w0, w1, 1.0 - w0 - w1])
        if (w >= -1e-9).all():
            return np.einsum("v,vpc->pc", w, POSITIONS[tri])
    raise AssertionError(f"{point} lies in no triangle")


def test_table_covers_the_pitch_and_every_triangle_is_proper():
    assert BALL.shape[1] == 2 and POSITIONS.shape == (len(BALL), 11, 2)
    np.testing.assert_allclose(formation.EXTENT, [54.5, 36.0])
    assert formation.EXTENT[0] >= P.pitch_half_length and formation.EXTENT[1] >= P.pitch_half_width
    corners = BALL[TRIANGLES]
    e1, e2 = corners[:, 1] - corners[:, 0], corners[:, 2] - corners[:, 0]
    area = 0.5 * np.abs(e1[:, 0] * e2[:, 1] - e1[:, 1] * e2[:, 0])
    assert (area > 1e-3).all()
    np.testing.assert_allclose(area.sum(), 4 * 54.5 * 36.0, rtol=1e-9)  # a partition of the rectangle


def test_samples_are_reproduced_exactly():
    np.testing.assert_allclose(home_all(jnp.asarray(BALL, jnp.float32)), POSITIONS, atol=2e-5)


def test_matches_float64_interpolation_at_random_points():
    rng = np.random.default_rng(3)
    pts = np.c_[rng.uniform(-54.5, 54.5, 300), rng.uniform(-36.0, 36.0, 300)]
    got = np.asarray(home_all(jnp.asarray(pts, jnp.float32)))
    want = np.stack([reference(p) for p in pts])
    np.testing.assert_allclose(got, want, atol=1e-4)


def test_outside_the_samples_the_ball_is_clipped_to_them():
    got = home_all(jnp.asarray([[70.0, 50.0], [-60.0, 0.0]], jnp.float32))
    want = home_all(jnp.asarray([[54.5, 36.0], [-54.5, 0.0]], jnp.float32))
    np.testing.assert_allclose(got, want, atol=1e-6)


def test_formation_point_switch_uses_the_team_frame():
    # the defense (right team) sees the ball mirrored: its home position is -home(-ball)
    on = P.replace(agent2d_formation=True)
    ball = jnp.asarray([30.0, -8.0], jnp.float32)
    unums = jnp.asarray([1, 2, 3, 6])
    got = skills.formation_point(unums, ball, False, on)
    want = -np.asarray(formation.home_position(unums, -ball))
    np.testing.assert_allclose(got, want, atol=1e-5)
    own = skills.formation_point(unums, ball, True, on)
    np.testing.assert_allclose(own, formation.home_position(unums, ball), atol=1e-5)
    # off: the linear fit, as before
    off = skills.formation_point(unums, ball, False, P)
    assert np.abs(np.asarray(off) - np.asarray(got)).max() > 0.5


def _table_script():
    spec = importlib.util.spec_from_file_location("formation_table", ROOT / "experiments/hfo/formation_table.py")
    mod = importlib.util.module_from_spec(spec)
    assert spec.loader is not None
    spec.loader.exec_module(mod)
    return mod


def test_table_script_parses_samples_and_refuses_other_files():
    mod = _table_script()
    rows = "\n".join(f"{u} {u}.5 -{u}" for u in range(1, 12))
    text = (f"Formation DelaunayTriangulation 2\nBegin Samples 2 2\n----- 0 -----\nBall 1 2\n{rows}\n"
            f"----- 1 -----\nBall -3 4.5\n{rows}\nEnd Samples\n")  # fmt: skip
    ball, pos = mod.parse(text)
    np.testing.assert_array_equal(ball, [[1.0, 2.0], [-3.0, 4.5]])
    assert pos.shape == (2, 11, 2) and pos[1, 10].tolist() == [11.5, -11.0]
    with pytest.raises(ValueError, match="no 'Ball' samples"):
        mod.parse("Formation Static\n")
    with pytest.raises(ValueError, match="players 1..11"):
        mod.parse("Ball 0 0\n1 0 0\n3 0 0\n")
