"""Weights & Biases logging of a training run (the ``wandb`` extra: ``pip install 'dcdac-jax[wandb]'``).

:class:`WandbLog` has the interface of the TensorBoard log: every ``metrics.csv`` row as scalars
at ``env_steps``, the final evaluation (also in the run summary), ``curves.png``, the
configuration as the W&B run config. ``metrics.csv`` stays the record of the run.

One W&B run per run directory: its id is kept in ``run_dir/wandb.json``, so a resumed training,
or a final evaluation made later, continues the same W&B run (``resume="allow"``); W&B's own
files go under ``run_dir/wandb``. Every key is plotted against the ``env_steps`` metric rather
than W&B's internal step, so the rows a resumed run logs again after its last checkpoint are
accepted (W&B keeps both copies; the later ones are the ones the CSV keeps). Several runs may
be open at once in one process (a vmapped group, a sweep): each ``WandbLog`` holds its own run
(W&B's ``reinit="create_new"``, hence wandb 0.19.10 or later).
Where the data goes (online, ``WANDB_MODE=offline``, ...) is W&B's usual configuration.
"""

from __future__ import annotations

import json
import numbers
from pathlib import Path
from typing import Any

from dcdac_jax.files import write_json

__all__ = ["DEFAULT_PROJECT", "ID_FILE", "WandbLog"]

DEFAULT_PROJECT = "dcdac-jax"
ID_FILE = "wandb.json"
"""The run directory's record of its W&B run: ``{"id", "project", "group"}``."""


def _number(v) -> bool:
    return isinstance(v, numbers.Real) and not isinstance(v, bool)


class WandbLog:
    """The W&B run of ``run_dir``, created on first use and continued afterwards.

    ``config``: a ``TrainConfig`` (or a plain dict) for the run config; ``start_env_steps``: the
    checkpoint a resumed run continues from (recorded in the summary as
    ``resumed_from_env_steps``); ``group``: a W&B group (a sweep groups its runs); ``project``:
    the W&B project (default ``dcdac-jax``). A continued run keeps the project and group it was
    created with unless others are given. ``ValueError`` when ``wandb`` is not installed.
    """

    def __init__(self, run_dir, config=None, start_env_steps: int = 0, group: str | None = None,
                 project: str | None = None):  # fmt: skip
        try:
            import wandb
        except ImportError:
            raise ValueError("--wandb needs wandb: pip install 'dcdac-jax[wandb]'") from None
        self._wandb = wandb
        self.run_dir = Path(run_dir)
        record = self.read_id(self.run_dir) or {}
        project = project or record.get("project") or DEFAULT_PROJECT
        group = group or record.get("group")
        (self.run_dir / "wandb").mkdir(parents=True, exist_ok=True)
        if config is not None and not isinstance(config, dict):
            config = config.to_dict()
        self.run = wandb.init(
            dir=str(self.run_dir),
            id=record.get("id"),  # None the first time: W&B picks one
            resume="allow",
            project=project,
            group=group,
            name=self.run_dir.name,
            config=config,
            reinit="create_new",
        )
        self.id: str = self.run.id
        write_json(self.run_dir / ID_FILE, {"id": self.id, "project": project, "group": group})
        self.run.define_metric("env_steps")
        self.run.define_metric("*", step_metric="env_steps")
        self.env_steps = int(start_env_steps)
        if start_env_steps:
            self.run.summary["resumed_from_env_steps"] = int(start_env_steps)
        self._closed = False

    @staticmethod
    def read_id(run_dir) -> dict[str, Any] | None:
        """``run_dir/wandb.json`` (the W&B run's id, project and group), or None before the first run."""
        path = Path(run_dir) / ID_FILE
        return json.loads(path.read_text()) if path.is_file() else None

    def row(self, row: dict) -> None:
        """One ``metrics.csv`` row: every numeric column as ``train/<column>`` at its ``env_steps``."""
        self.env_steps = int(row["env_steps"])
        data: dict[str, Any] = {f"train/{k}": float(v) for k, v in row.items() if _number(v) and k != "env_steps"}
        self.run.log({"env_steps": self.env_steps, **data})

    def evaluation(self, results: dict, env_steps: int) -> None:
        """Evaluation rows by who was evaluated (``{"policy": row, "demonstrator": row}``): the
        numeric fields as ``eval/<who>/<field>`` at ``env_steps``, and every field in the summary."""
        data: dict[str, Any] = {}
        for who, r in results.items():
            for k, v in r.items():
                if _number(v):
                    data[f"eval/{who}/{k}"] = float(v)
                self.run.summary[f"eval/{who}/{k}"] = v
        self.run.log({"env_steps": int(env_steps), **data})

    def image(self, path, name: str = "curves") -> None:
        """The image file ``path`` (``curves.png``) as ``name`` at the last logged ``env_steps``;
        nothing if there is no such file."""
        path = Path(path)
        if path.is_file():
            self.run.log({"env_steps": self.env_steps, name: self._wandb.Image(str(path))})

    def close(self) -> None:
        """Finish the run (its files are complete on disk, and uploaded when online)."""
        if not self._closed:
            self._closed = True
            self.run.finish()
