"""How well ``soccer.memory`` predicts where HFO's agents look: a real game's cycles replayed through it.

    python experiments/hfo/view_fidelity.py tests/fixtures/views/view_2v2.npz [--json OUT]

For each offense agent of the fixture (``view_fixture.py``), its cycles in order feed
``memory.look`` with the true world of the server and the agent's own body direction; after each
cycle the model's face direction (body + neck) and view width are compared with the agent's
recorded ones. Prints the share of cycles whose face is within 10 and 30 degrees, the median
error and the share of view widths the model gets right, by width; and for the defenders, how
often the model's picture lists them and how far from the truth it places them.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from dcdac_jax.soccer import make_env, memory
from dcdac_jax.soccer.env import reset_state


def replay(fixture: dict, overrides: dict | None = None) -> dict:
    """``fixture`` (the arrays of ``view_fixture.py``) replayed -> per agent-cycle arrays:
    ``face_error`` (degrees, model minus real, wrapped), ``view_model``, ``view_real``,
    ``neck_model``, ``neck_real`` (the face relative to the body, degrees), ``picture`` [N, 4]:
    per defender and cycle (is goalie, distance m, error m of where the model remembers it or
    nan, listed)."""
    env = make_env("2v2", perception="hfo", **(overrides or {}))
    params, sc = env.default_params, env.scenario
    cycles, unums = fixture["cycle"], fixture["unum"]
    base = reset_state(jax.random.key(0), params, sc)
    look = jax.jit(lambda mem, st: memory.look(mem, st, params, sc))
    init = jax.jit(lambda st: memory.initial(st, params, sc))
    by_cycle = {}
    for i, (t, u) in enumerate(zip(cycles, unums, strict=True)):
        by_cycle.setdefault(int(t), {})[int(u)] = i
    face_err, view_model, view_real, neck_model, neck_real, picture = [], [], [], [], [], []
    for me in sorted(set(unums.tolist())):
        mem, last = None, None
        for t in sorted(by_cycle):
            rows = by_cycle[t]
            if me not in rows or len(rows) < 2:
                mem = None
                continue
            i = rows[me]
            j = next(k for u, k in rows.items() if u != me)
            pos = np.concatenate([fixture["pos"][[i, j]], fixture["defenders"][i]], axis=0)
            body = np.zeros(4, np.float32)
            body[0] = np.radians(fixture["body"][i])
            st = base.replace(player_pos=jnp.asarray(pos), player_body=jnp.asarray(body),
                              ball_pos=jnp.asarray(fixture["ball"][i]), ball_vel=jnp.asarray(fixture["ball_vel"][i]),
                              time=jnp.int32(t))  # fmt: skip
            if mem is None or last is None or t != last + 1:  # a new trial or a gap: start the picture anew
                mem = init(st)
            mem = look(mem, st)
            last = t
            real_face = fixture["body"][i] + fixture["neck"][i]
            err = (np.degrees(float(mem.face[0])) - real_face + 180.0) % 360.0 - 180.0
            face_err.append(err)
            neck_model.append((np.degrees(float(mem.face[0])) - fixture["body"][i] + 180.0) % 360.0 - 180.0)
            neck_real.append(float(fixture["neck"][i]))
            for k in range(2):  # the defenders (the goalie first) in the model's picture
                listed = int(mem.count[0, 2 + k]) < params.player_pos_count_thr
                err = float(np.linalg.norm(np.asarray(mem.pos[0, 2 + k]) - pos[2 + k]))
                dist = float(np.linalg.norm(pos[2 + k] - pos[0]))
                picture.append((k == 0, dist, err if listed else np.nan, listed))
            view_model.append(float(mem.view[0]))
            view_real.append(float(fixture["view"][i]))
    return {"face_error": np.asarray(face_err), "view_model": np.asarray(view_model),
            "view_real": np.asarray(view_real), "neck_model": np.asarray(neck_model),
            "neck_real": np.asarray(neck_real), "picture": np.asarray(picture, np.float64)}  # fmt: skip


def summary(r: dict) -> dict:
    e = np.abs(r["face_error"])
    agree = float(np.mean(r["view_model"] == r["view_real"]))
    out = {"cycles": len(e), "face_within_10": float(np.mean(e <= 10)), "face_within_30": float(np.mean(e <= 30)),
           "face_median_error": float(np.median(e)), "view_agree": agree}  # fmt: skip
    pic = r["picture"]
    for name, sel in (("goalie", pic[:, 0] == 1), ("field", pic[:, 0] == 0)):
        listed = sel & (pic[:, 3] == 1)
        out[f"{name}_picture"] = {"listed_share": float(np.mean(pic[sel, 3])),
                                  "error_median_m": float(np.median(pic[listed, 2])),
                                  "error_p90_m": float(np.percentile(pic[listed, 2], 90))}  # fmt: skip
    out["view_shares"] = {int(w): [float(np.mean(r["view_real"] == w)), float(np.mean(r["view_model"] == w))]
                          for w in (45.0, 90.0, 180.0)}  # fmt: skip
    out["neck_abs_mean"] = [float(np.mean(np.abs(r["neck_real"]))), float(np.mean(np.abs(r["neck_model"])))]
    widths = sorted(set(np.unique(r["view_real"]).tolist()) | set(np.unique(r["view_model"]).tolist()))
    for w in widths:
        sel = r["view_real"] == w
        model = {int(m): int(np.sum(r["view_model"][sel] == m)) for m in widths}
        out[f"real_{int(w)}"] = {"share": float(np.mean(sel)), "model": model}
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("fixture", type=Path)
    p.add_argument("--json", type=Path)
    args = p.parse_args(argv)
    s = summary(replay(dict(np.load(args.fixture))))
    print(json.dumps(s, indent=1))
    if args.json:
        args.json.write_text(json.dumps(s, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
