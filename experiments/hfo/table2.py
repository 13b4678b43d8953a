"""Table 2 in the real server: the default command's teams played in HFO, beside the simulator.

    python experiments/hfo/table2.py --dir experiments/results/hfo/table2

Reads ``DIR/<scenario>-s<seed>/``: ``run/eval.json`` (the run's own final evaluation in the
simulator it trained in, with its demonstrator's), ``hfo-noisy.json`` and ``hfo-fullstate.json``
(``dcdac hfo eval`` without and with ``--fullstate``, each with its simulated rate beside it),
and agent2d's own offense from ``experiments/results/hfo/agent2d_yardstick.json``. Writes
``DIR/table2.json`` and ``DIR/table2.md``: per seed the simulated and server rates and their
gap, per scenario the mean +- std over seeds beside the demonstrator, agent2d's offense and the
paper.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

PAPER = {"2v2": {"demonstrator": 0.52, "dcdac": 0.63}, "4v5": {"demonstrator": 0.205, "dcdac": 0.35}}
"""The paper's Table 2 (goal rates)."""

HFO_RESULTS = Path(__file__).resolve().parents[1] / "results" / "hfo"
YARDSTICK = HFO_RESULTS / "agent2d_yardstick.json"
PANEL = HFO_RESULTS / "panel" / "panel.json"


def read_seed(folder: Path) -> dict:
    """One seed's row: the run's simulated rates and its team's in HFO (both modes where played)."""
    ev = json.loads((folder / "run" / "eval.json").read_text())
    row = {"seed_dir": folder.name, "simulated": ev["goal_rate"], "demonstrator": ev["demonstrator"]["goal_rate"]}
    for mode in ("noisy", "fullstate"):
        path = folder / f"hfo-{mode}.json"
        if path.exists():
            h = json.loads(path.read_text())
            sim = h.get("simulated", {})
            simulated = sim.get("goal_rate")
            row[mode] = {
                "trials": h["trials"],
                "goal_rate": h["goal_rate"],
                "ci95": h["ci95"],
                "outcome_shares": h["outcome_shares"],
                "simulated": simulated,
                "gap": None if simulated is None else round(simulated - h["goal_rate"], 4),
            }
    return row


def yardstick() -> dict:
    """agent2d's own offense in the server (no fullstate) by scenario."""
    runs = json.loads(YARDSTICK.read_text())["runs"]
    return {r["scenario"]: r["goal_rate"] for r in runs if not r["fullstate"]}


def demonstrator_in_hfo() -> dict:
    """The scripted demonstrator in the server without fullstate, by scenario (the fidelity panel)."""
    rows = json.loads(PANEL.read_text())["rows"]
    return {
        r["scenario"]: r["server"]["goal_rate"]
        for r in rows
        if r["policy"].startswith("scripted") and r["mode"] == "noisy"
    }


def summarise(rows: list[dict]) -> dict:
    """Mean and standard deviation over seeds of each column present in every row (the standard
    deviation ``None`` for a single seed)."""
    out = {}
    for key in ("simulated", "demonstrator", "noisy", "fullstate"):
        vals = [r[key] if key in ("simulated", "demonstrator") else r[key]["goal_rate"] for r in rows if key in r]
        if len(vals) == len(rows) and vals:
            out[key] = {"mean": statistics.fmean(vals), "std": statistics.stdev(vals) if len(vals) > 1 else None}
    return out


def markdown(doc: dict) -> str:
    def cell(s):
        if not s:
            return "-"
        return f"{s['mean']:.3f}" if s["std"] is None else f"{s['mean']:.3f} +- {s['std']:.3f}"

    lines = [
        "| scenario | seeds | simulator (`server`) | HFO, no fullstate | HFO, `--fullstate` "
        "| demonstrator: simulator / HFO | agent2d's offense in HFO | DCDAC (paper) |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for sc, d in doc["scenarios"].items():
        s = d["summary"]
        lines.append(f"| {sc} | {len(d['seeds'])} | {cell(s.get('simulated'))} | **{cell(s.get('noisy'))}** | "
                     f"{cell(s.get('fullstate'))} | {cell(s.get('demonstrator'))} / {d['demonstrator_hfo'] or '-'} | "
                     f"{d['agent2d']:.3f} | {PAPER.get(sc, {}).get('dcdac', '-')} |")  # fmt: skip
    lines += [
        "",
        "| run | simulated (its run's evaluation) | HFO, no fullstate (95% CI) | simulated beside it | gap "
        "| HFO, `--fullstate` (95% CI) | simulated beside it | gap |",
        "| --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for sc, d in doc["scenarios"].items():
        for r in d["seeds"]:
            cols = [f"{sc}/{r['seed_dir']}", f"{r['simulated']:.3f}"]
            for mode in ("noisy", "fullstate"):
                m = r.get(mode)
                if m is None:
                    cols += ["-", "-", "-"]
                    continue
                ci = f"{m['goal_rate']:.3f} ({m['ci95'][0]:.3f}-{m['ci95'][1]:.3f}), {m['trials']} trials"
                sim = "-" if m["simulated"] is None else f"{m['simulated']:.3f}"
                gap = "-" if m["gap"] is None else f"{m['gap']:+.3f}"
                cols += [ci, sim, gap]
            lines.append("| " + " | ".join(cols) + " |")
    return "\n".join(lines) + "\n"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--dir", type=Path, required=True)
    args = ap.parse_args(argv)
    agent2d, demo = yardstick(), demonstrator_in_hfo()
    scenarios: dict[str, dict] = {}
    for folder in sorted(p for p in args.dir.iterdir() if (p / "run" / "eval.json").exists()):
        scenario = folder.name.split("-s")[0]
        scenarios.setdefault(scenario, {"seeds": []})["seeds"].append(read_seed(folder))
    for sc, d in scenarios.items():
        d["summary"], d["agent2d"], d["demonstrator_hfo"] = summarise(d["seeds"]), agent2d.get(sc), demo.get(sc)
    doc = {"scenarios": scenarios, "paper": PAPER}
    (args.dir / "table2.json").write_text(json.dumps(doc, indent=2) + "\n")
    (args.dir / "table2.md").write_text(markdown(doc))
    print(markdown(doc))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
