"""The fidelity panel: policies played in the real HFO server and in the simulator, side by side.

    python experiments/hfo/panel.py --trials 300 --episodes 2000 \
        --out experiments/results/hfo/panel/panel.json

Each policy of ``--policies`` (default :data:`PANEL`) is played in HFO against agent2d's
defense without ``--fullstate`` and with it (``dcdac_jax.hfo.play.run_policy``, ``--trials``
each), and in the simulator with agent2d's defense rules (``--sim agent2d``) and the matching
perception (``hfo`` against no fullstate, ``exact`` against fullstate; ``--episodes`` each).
Writes the JSON (updated policy by policy, so an interrupted panel keeps what finished), a
Markdown table and the plot of simulated against server rate beside it. Rows already in the
JSON are not played again.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

from dcdac_jax.bench import cpu_identity
from dcdac_jax.hfo.build import find_build
from dcdac_jax.hfo.match import free_port
from dcdac_jax.hfo.play import HFOSettings, policy_scenario, run_policy, server_overrides, simulated
from dcdac_jax.hfo.server import OUTCOMES, build_versions

PANEL = (
    "scripted:2v2",
    "random:2v2",
    "pretrained:2v2",
    "pretrained:2v2@greedy",
    "pretrained:2v2-agent2d",
    "pretrained:2v2-agent2d@greedy",
    "experiments/results/hfo/panel/panel-2v2-early.npz",
    "experiments/results/hfo/panel/panel-2v2-late.npz",
)
"""The panel: the demonstrator, a random policy, a team trained in each simulator sampled and
greedy, an early and a late checkpoint of one run (``dcdac train --sim agent2d`` to 0.4M and
3M env steps, each exported with ``Policy.export``; the run's files beside them in ``run/``).
``@greedy``: the most likely action."""

TARGETS = {"goal_rate": 0.03, "outcome_share": 0.05, "mean_length_rel": 0.10}
"""The panel's targets: each policy's simulated goal rate within 0.03 of the server's, each
outcome share within 0.05, the mean trial length within 10%."""


def gaps(server: dict, sim: dict) -> dict:
    """How far the simulator is from the server for one policy and mode."""
    n = sim["episodes"]
    shares = {k: sim[f"n_{k}"] / n for k in OUTCOMES if f"n_{k}" in sim}
    return {
        "goal_rate": sim["goal_rate"] - server["goal_rate"],
        "outcome_shares": {k: shares[k] - server["outcome_shares"][k] for k in shares},
        "mean_length_rel": sim["mean_length"] / server["mean_length"] - 1.0,
    }


def markdown(doc: dict) -> str:
    lines = ["| policy | mode | HFO trials | HFO goal rate (95% CI) | simulator goal rate (95% CI) | gap | "
             "outcome shares HFO / sim (goal, captured, out, time) | mean length HFO / sim |",
             "| --- | --- | --- | --- | --- | --- | --- | --- |"]  # fmt: skip
    for r in doc["rows"]:
        h, s, g = r["server"], r["simulated"], r["gap"]
        n = s["episodes"]
        sim_sh = [s.get(f"n_{k}", 0) / n for k in OUTCOMES]
        sh = " / ".join(f"{h['outcome_shares'][k]:.2f}-{v:.2f}" for k, v in zip(OUTCOMES, sim_sh, strict=True))
        lines.append(
            f"| {r['policy']} | {r['mode']} | {h['episodes']} | {h['goal_rate']:.3f} ({h['ci95'][0]:.3f}-"
            f"{h['ci95'][1]:.3f}) | {s['goal_rate']:.3f} ({s['ci95_low']:.3f}-{s['ci95_high']:.3f}) | "
            f"{g['goal_rate']:+.3f} | {sh} | {h['mean_length']:.0f} / {s['mean_length']:.0f} |"
        )
    return "\n".join(lines) + "\n"


def plot(doc: dict, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 5.5))
    for mode, marker in (("noisy", "o"), ("fullstate", "s")):
        rows = [r for r in doc["rows"] if r["mode"] == mode]
        if not rows:
            continue
        x = [r["server"]["goal_rate"] for r in rows]
        y = [r["simulated"]["goal_rate"] for r in rows]
        xe = [[r["server"]["goal_rate"] - r["server"]["ci95"][0] for r in rows],
              [r["server"]["ci95"][1] - r["server"]["goal_rate"] for r in rows]]  # fmt: skip
        ax.errorbar(x, y, xerr=xe, fmt=marker, label="HFO " + ("without fullstate" if mode == "noisy" else "fullstate"),
                    capsize=2)  # fmt: skip
        for r, xi, yi in zip(rows, x, y, strict=True):
            ax.annotate(r["policy"].replace("pretrained:", "").split("/")[-1], (xi, yi), fontsize=6,
                        xytext=(3, 3), textcoords="offset points")  # fmt: skip
    ax.plot([0, 1], [0, 1], "k-", lw=0.8, label="y = x")
    ax.fill_between([0, 1], [-0.03, 0.97], [0.03, 1.03], color="grey", alpha=0.2, label="within 0.03")
    ax.set_xlim(0, 1)
    ax.set_ylim(0, 1)
    ax.set_xlabel("goal rate in the real HFO server")
    ax.set_ylabel("goal rate in the simulator (agent2d defense, matching perception)")
    ax.set_title("Fidelity panel, 2v2 against agent2d", fontsize=10)
    ax.legend(fontsize=7, loc="upper left")
    fig.tight_layout()
    fig.savefig(path, dpi=130)
    plt.close(fig)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--policies", nargs="+", default=list(PANEL))
    p.add_argument("--trials", type=int, default=300)
    p.add_argument("--episodes", type=int, default=2000)
    p.add_argument("--modes", nargs="+", choices=("noisy", "fullstate"), default=["noisy", "fullstate"])
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--hfo", type=Path, default=None)
    p.add_argument("--out", type=Path, required=True)
    p.add_argument("--plot-only", action="store_true", help="redraw the table and the plot from --out")
    p.add_argument("--resimulate", action="store_true",
                   help="play every row of --out again in the simulator only (the simulator changed)")  # fmt: skip
    args = p.parse_args(argv)
    doc = json.loads(args.out.read_text()) if args.out.exists() else {"rows": []}
    if args.resimulate:
        for r in doc["rows"]:
            spec, _, variant = r["policy"].partition("@")
            fullstate = r["mode"] == "fullstate"
            r["simulated"] = simulated(spec, args.episodes, args.seed, server_overrides(fullstate), variant == "greedy")
            r["gap"] = gaps(r["server"], r["simulated"])
            print(f"{r['policy']} {r['mode']}: simulator {r['simulated']['goal_rate']:.3f}, gap "
                  f"{r['gap']['goal_rate']:+.3f}", flush=True)  # fmt: skip
        args.out.write_text(json.dumps(doc, indent=1) + "\n")
    elif not args.plot_only:
        hfo = find_build(args.hfo)
        doc.update(cpu=cpu_identity(), versions=build_versions(hfo), targets=TARGETS, trials=args.trials,
                   episodes=args.episodes)  # fmt: skip
        for mode, entry in ((m, e) for m in args.modes for e in args.policies):  # a mode's column at a time
            spec, _, variant = entry.partition("@")
            greedy = variant == "greedy"
            scenario = policy_scenario(spec)
            if any(r["policy"] == entry and r["mode"] == mode for r in doc["rows"]):
                continue
            fullstate = mode == "fullstate"
            settings = HFOSettings(hfo=hfo, trials=args.trials, seed=args.seed, port=free_port(), greedy=greedy)
            t0 = time.perf_counter()
            server = run_policy(settings, spec, scenario, fullstate)
            sim = simulated(spec, args.episodes, args.seed, server_overrides(fullstate), greedy)
            row = {"policy": entry, "mode": mode, "scenario": scenario, "server": server, "simulated": sim,
                   "gap": gaps(server, sim), "wall_s": round(time.perf_counter() - t0, 1)}  # fmt: skip
            doc["rows"].append(row)
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(json.dumps(doc, indent=1) + "\n")
            print(f"{entry} {mode}: HFO {server['goal_rate']:.3f} over {server['episodes']}, simulator "
                  f"{sim['goal_rate']:.3f}, gap {row['gap']['goal_rate']:+.3f} ({row['wall_s']} s)",
                  flush=True)  # fmt: skip
    args.out.with_suffix(".md").write_text(markdown(doc))
    plot(doc, args.out.with_suffix(".png"))
    print(f"wrote {args.out}, {args.out.with_suffix('.md')} and {args.out.with_suffix('.png')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
