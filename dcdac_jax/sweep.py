"""``dcdac sweep``: train and evaluate a grid of configurations over seeds, resumably.

A sweep is a base configuration (``--scenario``, ``--algo``, ``--env-steps``, ``--set`` pairs), a
grid (``--grid KEY=V1,V2,...``, dotted keys and JSON values as in ``--set``; the cartesian product
of all grids) and ``--seeds N``. Every variant x seed is an ordinary run directory
``OUT/runs/<variant>-s<seed>`` (``dcdac train``'s files, resumable with ``dcdac train --resume``),
then its final policy is evaluated (``eval.json``); the demonstrator is evaluated once. The
results land in ``OUT/results.csv`` / ``results.json`` / ``results.md`` (mean +- sample std over
seeds, each seed's goal rate with its 95% interval, env steps and wall time of every run) and
``OUT/results.png`` (training curves, seed bands, the demonstrator's line).

Run again with the same arguments, a sweep continues where it stopped: finished runs are not
retrained, an unfinished one resumes from its checkpoint, a run directory whose configuration is
not the sweep's is named and left alone (not reported). Every configuration is validated before
anything is compiled.
"""

from __future__ import annotations

import dataclasses
import itertools
import json
import sys
import time
from pathlib import Path
from typing import Any

from dcdac_jax.files import read_csv, write_json
from dcdac_jax.learn.config import VALUE_KEYS, TrainConfig
from dcdac_jax.learn.overrides import apply_overrides
from dcdac_jax.run_dir import continues_run, read_run
from dcdac_jax.sweep_report import mean_std, write_results

__all__ = ["Sweep", "mean_std", "parse_grid", "run_sweep"]


def parse_grid(pairs) -> dict[str, list[Any]]:
    """``["beta.beta0=0,0.1,0.5"]`` -> ``{"beta.beta0": [0, 0.1, 0.5]}`` (values JSON, a bare word a
    string; a JSON list value is written ``[64,64]`` and kept whole)."""
    grid: dict[str, list[Any]] = {}
    for pair in pairs:
        key, sep, text = pair.partition("=")
        if not sep or not key or not text:
            raise ValueError(f"--grid {pair!r}: expected KEY=V1,V2,..., e.g. --grid beta.beta0=0,0.1")
        if key in grid:
            raise ValueError(f"--grid {key}: given twice")
        values, depth, cur = [], 0, ""
        for ch in text:  # split on commas outside brackets
            depth += ch in "[{"
            depth -= ch in "]}"
            if ch == "," and depth == 0:
                values.append(cur)
                cur = ""
            else:
                cur += ch
        values.append(cur)
        parsed = []
        for v in values:
            try:
                parsed.append(json.loads(v))
            except json.JSONDecodeError:
                parsed.append(v)
        if len({json.dumps(v) for v in parsed}) != len(parsed):
            raise ValueError(f"--grid {key}: repeated values {values}")
        grid[key] = parsed
    return grid


def _label(key: str, value) -> str:
    text = json.dumps(value).replace(" ", "").replace('"', "")
    short = key.split(".")[-1]
    return f"{short}{text}".replace("/", "_")


@dataclasses.dataclass(frozen=True)
class Sweep:
    """The validated plan: ``variants`` = ``[(name, {key: value}, TrainConfig without seed)]``;
    ``named`` the named override sets crossed with the grid (``{}`` for a plain grid)."""

    out: Path
    base: TrainConfig
    grid: dict
    sets: tuple[str, ...]
    seeds: int
    variants: list
    named: dict = dataclasses.field(default_factory=dict)
    seed_major: bool = False

    def runs(self):
        """``(variant name, seed, overrides, config)`` of every run, variant-major (seed-major
        with ``seed_major``: every variant's seed 0 first, so a partial sweep compares them all)."""
        order = (
            [(v, s) for s in range(self.seeds) for v in self.variants]
            if self.seed_major
            else [(v, s) for v in self.variants for s in range(self.seeds)]
        )
        for (name, overrides, cfg), seed in order:
            yield name, seed, overrides, dataclasses.replace(cfg, seed=seed)

    def spec(self) -> dict:
        spec = dict(base=self.base.to_dict(), grid=self.grid, sets=list(self.sets), seeds=self.seeds)
        return spec | ({"variants": self.named} if self.named else {})


def plan(
    out,
    scenario: str,
    algo: str | None,
    env_steps: int | None,
    grid_pairs,
    set_pairs,
    seeds: int,
    vmap: bool = False,
    named=None,
    seed_major: bool = False,
) -> Sweep:
    """Every run's configuration, validated (``ValueError`` naming the grid value) before any work;
    with ``vmap``, also that the grid varies only values (:data:`dcdac_jax.learn.config.VALUE_KEYS`).

    ``named``: ``{name: [KEY=VALUE, ...]}``, named override sets (e.g. the methods of a paper
    figure) applied on top of the ``--set`` pairs, each crossed with the grid.
    """
    if not isinstance(seeds, int) or seeds < 1:
        raise ValueError(f"--seeds must be an integer >= 1, got {seeds!r}")
    kw: dict[str, Any] = dict(scenario=scenario) | ({} if algo is None else dict(algo=algo))
    if env_steps is not None:
        kw["env_steps"] = env_steps
    base = apply_overrides(TrainConfig.for_scenario(**kw), list(set_pairs)).validate()
    grid = parse_grid(grid_pairs)
    fixed = {p.partition("=")[0] for p in set_pairs}
    for key in grid:
        if key == "seed":
            raise ValueError("--grid seed: use --seeds N")
        if key in fixed:
            raise ValueError(f"--grid {key}: also fixed by --set")
    named = {str(k): list(v) for k, v in (named or {}).items()}
    for label, pairs in named.items():
        if not label or any(c in label for c in "/ \\"):
            raise ValueError(f"variant name {label!r}: it names a directory; no spaces or slashes")
        clash = [p.partition("=")[0] for p in pairs if p.partition("=")[0] in grid]
        if clash:
            raise ValueError(f"variant {label}: {clash[0]} is also in the grid")
    variants = []
    keys = list(grid)
    for label, named_pairs in named.items() or [("", [])]:
        for values in itertools.product(*(grid[k] for k in keys)) if keys else [()]:
            overrides = dict(zip(keys, values))
            pairs = [f"{k}={json.dumps(v)}" for k, v in overrides.items()]
            try:
                cfg = apply_overrides(apply_overrides(base, named_pairs), pairs).validate()
            except (TypeError, ValueError) as e:
                raise ValueError(
                    f"{'variant ' + label + ': ' if label else ''}--grid {', '.join(pairs)}: {e}"
                ) from None
            name = "-".join([label] * bool(label) + [_label(k, v) for k, v in overrides.items()]) or "base"
            variants.append((name, overrides, cfg))
    if vmap:
        shaped = [k for k in keys if k not in VALUE_KEYS]
        if shaped:
            raise ValueError(
                f"--vmap --grid {shaped[0]}: {shaped[0]} shapes the compiled program, so its variants cannot share "
                f"one vmapped program; --vmap grids may vary only {', '.join(k for k in VALUE_KEYS if k != 'seed')} "
                "(and --seeds). Run this grid without --vmap, or one --vmap sweep per value"
            )
    return Sweep(Path(out), base, grid, tuple(set_pairs), seeds, variants, named, seed_major)


def _same_spec(stored: dict, sweep: Sweep) -> bool:
    """Whether a stored ``sweep.json`` describes ``sweep``: equal apart from how the base
    configuration is written (a sweep written before a ``TrainConfig`` field was added lacks it)
    and from named variants that ``sweep`` adds (every stored one kept with its overrides: a
    figure may grow a method; its runs so far stay its runs)."""
    if not isinstance(stored, dict) or not isinstance(stored.get("base"), dict):
        return False
    try:
        base = TrainConfig.from_dict(stored["base"])
    except (TypeError, ValueError):
        return False
    spec = sweep.spec()
    old, new = stored.get("variants"), spec.get("variants")
    if isinstance(old, dict) and isinstance(new, dict) and any(new.get(k, object()) != v for k, v in old.items()):
        return False
    if isinstance(old, dict) != isinstance(new, dict):
        return False
    ignored = ("base", "variants")
    rest = {k: v for k, v in spec.items() if k not in ignored}
    return base == sweep.base and {k: v for k, v in stored.items() if k not in ignored} == rest


def _trained(run_dir: Path, cfg: TrainConfig) -> bool:
    """Every chunk of the run is in its ``metrics.csv``."""
    return len(read_csv(run_dir / "metrics.csv")[0]) >= cfg.num_chunks


def _evaluated(run_dir: Path, name: str, episodes: int) -> bool:
    """The run's ``eval.json`` is this sweep's evaluation: the variant's name as its policy and
    ``episodes`` episodes (``dcdac train``'s own evaluation, 1,000 episodes on the run's key with
    the demonstrator beside, is not)."""
    path = run_dir / "eval.json"
    if not path.exists():
        return False
    ev = json.loads(path.read_text())
    return ev.get("policy") == name and ev.get("episodes") == episodes and "demonstrator" not in ev


def run_sweep(
    sweep: Sweep,
    *,
    eval_episodes: int = 2000,
    log=None,
    progress: bool = False,
    vmap: bool = False,
    only=None,
    wandb: bool = False,
) -> dict:
    """Train, evaluate and report every run of ``sweep``; returns the results dict.

    ``only``: variant names to train; the other variants' unfinished runs are left for a later
    call (listed as ``pending`` in the results) and their finished ones reported as usual.

    ``wandb``: every run also logs to Weights & Biases, grouped under the sweep directory's name.

    ``vmap``: the runs still to train go through one ``jit(vmap(update_chunk))`` program (one
    group of :func:`dcdac_jax.train.run_group`) instead of one after another; each still has its
    own run directory.
    """

    from dcdac_jax.evaluate import evaluate_demonstrator, evaluate_run, policy_eval_key
    from dcdac_jax.logs import open_logs
    from dcdac_jax.train import run_group, steps_per_chunk

    log = log or (lambda *a: print(*a, file=sys.stderr, flush=True))
    if not isinstance(eval_episodes, int) or eval_episodes < 1:
        raise ValueError(f"--eval-episodes must be an integer >= 1, got {eval_episodes!r}")
    out = sweep.out
    out.mkdir(parents=True, exist_ok=True)
    spec_path = out / "sweep.json"
    spec = sweep.spec()
    if spec_path.exists() and not _same_spec(json.loads(spec_path.read_text()), sweep):
        raise ValueError(f"{out} holds another sweep ({spec_path} differs); choose another --out")
    write_json(spec_path, spec)
    demonstrator = evaluate_demonstrator(sweep.base.make_env(), eval_episodes, out / "demonstrator.json")
    rows, skipped, pending = [], [], []
    runs = [(name, seed, ov, cfg, out / "runs" / f"{name}-s{seed}") for name, seed, ov, cfg in sweep.runs()]
    todo, unevaluated = [], []
    for i, (name, seed, _, cfg, run_dir) in enumerate(runs):
        if (run_dir / "config.json").exists():
            saved, _ = read_run(run_dir)
            if not continues_run(saved, cfg):
                skipped.append(str(run_dir))
                log(f"[{i + 1}/{len(runs)}] {run_dir}: its config.json is not this sweep's; left alone")
                continue
        trained = _trained(run_dir, cfg)
        if trained and _evaluated(run_dir, name, eval_episodes):
            log(f"[{i + 1}/{len(runs)}] {name} seed {seed}: finished, not retrained")
        elif trained:
            unevaluated.append(i)
        elif only is not None and name not in only:
            pending.append(str(run_dir))
        else:
            todo.append(i)
    for i in unevaluated:  # trained (here or by `dcdac train`), not evaluated the sweep's way
        name, seed, _, _, run_dir = runs[i]
        log(f"[{i + 1}/{len(runs)}] {name} seed {seed}: trained, evaluating ({eval_episodes} episodes)")
        evaluate_run(run_dir, eval_episodes, policy_eval_key(seed), name, {})
    groups = [todo] if vmap and todo else [[i] for i in todo]  # one vmapped program, or one run at a time
    for group in groups:
        if vmap:
            log(f"training {len(group)} runs as one vmapped program")
        else:
            name, seed, _, _, run_dir = runs[group[0]]
            log(f"[{group[0] + 1}/{len(runs)}] training {name} seed {seed} -> {run_dir}")
        t0 = time.perf_counter()
        run_group([runs[i][3] for i in group], [runs[i][4] for i in group], progress=progress, log=lambda *a: None,
                  wandb=wandb, wandb_group=out.resolve().name)  # fmt: skip
        wall = time.perf_counter() - t0
        for i in group:
            name, seed, _, _, run_dir = runs[i]
            extra = {"train_wall_s": round(wall, 1)} | ({"vmapped_runs": len(group)} if vmap else {})
            row = evaluate_run(run_dir, eval_episodes, policy_eval_key(seed), name, extra)
            for lg in open_logs(run_dir, wandb=wandb):  # the run's own W&B run, continued
                lg.evaluation(
                    {"policy": row, "demonstrator": demonstrator}, runs[i][3].num_chunks * steps_per_chunk(runs[i][3])
                )
                lg.close()
    for name, seed, overrides, _, run_dir in runs:
        if str(run_dir) in skipped or str(run_dir) in pending:
            continue
        ev = json.loads((run_dir / "eval.json").read_text())
        last = read_csv(run_dir / "metrics.csv")[0][-1]
        rows.append(dict(variant=name, seed=seed, **{k: json.dumps(v) for k, v in overrides.items()},
                         goal_rate=ev["goal_rate"], ci95_low=ev["ci95_low"], ci95_high=ev["ci95_high"],
                         episodes=ev["episodes"], env_steps=int(float(last["env_steps"])),
                         wall_s=float(last.get("wall_s", "nan")), run_dir=str(run_dir)))  # fmt: skip
    results = dict(spec=spec, demonstrator=demonstrator, runs=rows, left_alone=skipped, pending=pending)
    write_results(out, sweep, results)
    return results
