"""A seeds × settings grid of :func:`~rrcc_torch.trainers.train` runs over one task or env,
run on a sweep backend (:mod:`rrcc_torch.trainers.sweep`: a local pool or Ray).

Layout of ``results``: each run's finished curve in ``runs/<label>_seed<k>.csv`` (the ledger: a
run is done when its curve has the run's steps), its checkpoint in the storage (default
``<results>/work/<label>_seed<k>/``), and ``summary.csv``: one row per finished run (label,
seed, steps, the mean reward of its last windows). The label names the grid's values, e.g.
``alpha_p=0.001,gamma=0.95``. The same call resumes a grid stopped as a whole.
"""

from __future__ import annotations

import csv
import itertools
from collections.abc import Callable, Mapping, Sequence
from dataclasses import asdict, fields
from pathlib import Path
from typing import Any

from rrcc_torch.checks import as_int
from rrcc_torch.trainers.sweep import Run, Storage, check_backend, plan, run_all

__all__ = ["grid_runs", "run_grid"]

SUMMARY_FIELDS = ["label", "seed", "steps", "end_of_training"]


def _label(combo: Mapping[str, Any]) -> str:
    """The grid point's name, a folder name: ``/`` in a value (``ALE/Pong-v5``) becomes ``-``."""
    text = ",".join(f"{key}={value}" for key, value in combo.items()) or "run"
    return text.replace("/", "-")


def grid_runs(settings: Mapping[str, Any], grid: Mapping[str, Sequence[Any]], seeds: int,
              results: str | Path, first_seed: int = 0) -> list[Run]:
    """The grid's runs, seed by seed, then in the grid's order (the last key varies fastest);
    every run's settings are checked (:meth:`TrainConfig.check`) before any is returned."""
    from rrcc_torch.trainers.config import TrainConfig

    names = {f.name for f in fields(TrainConfig)}
    for key in [*settings, *grid]:
        if key not in names or key == "seed":
            hint = "; the seeds are seeds=" if key == "seed" else ""
            raise ValueError(f"{key!r} is not a setting a grid can vary or fix{hint} (fields "
                             f"of TrainConfig but seed: {sorted(names - {'seed'})})")
    both = sorted(set(settings) & set(grid))
    if both:
        raise ValueError(f"{both} given both as a fixed setting and in the grid: give each once")
    for key, values in grid.items():
        if isinstance(values, str) or not isinstance(values, Sequence) or not values:
            raise ValueError(f"grid[{key!r}] must be a non-empty list of values, got {values!r}")
    combos = [dict(zip(grid, values, strict=True)) for values in itertools.product(*grid.values())]
    labels = [_label(combo) for combo in combos]
    twice = sorted({label for label in labels if labels.count(label) > 1})
    if twice:
        raise ValueError(f"the grid names some runs twice ({', '.join(twice)}): give each value "
                         "once")
    runs = []
    for seed in range(first_seed, first_seed + seeds):
        for combo, label in zip(combos, labels, strict=True):
            config = TrainConfig(**{**settings, **combo, "seed": seed})
            config.check()
            if config.steps % config.window:  # a curve of whole windows is what says done
                raise ValueError(f"steps must be a multiple of window in a grid (a run of "
                                 f"{config.steps} steps would never finish its last window of "
                                 f"{config.window}), got steps={config.steps}")
            run_settings = {k: v for k, v in asdict(config).items()
                            if k in settings or k in combo or k in ("seed", "steps")}
            runs.append(Run(f"{label} seed {seed}", f"{label}_seed{seed}",
                            str(Path(results) / "runs" / f"{label}_seed{seed}.csv"),
                            run_settings))
    return runs


def run_grid(grid: Mapping[str, Sequence[Any]] | None = None, seeds: int = 3,
             results: str | Path = "runs/sweep", first_seed: int = 0,
             storage: str | Path | None = None,
             backend: str = "local", workers: int = 2, address: str | None = None,
             log: Callable[[str], None] = print, progress: bool = False,
             **settings: Any) -> Path:
    """Train every run of ``seeds`` × ``grid`` not done yet; write ``<results>/summary.csv``.

    Args:
        grid: setting -> the values it takes (fields of
            :class:`~rrcc_torch.trainers.TrainConfig` but ``seed``); None: one setting.
        seeds: how many seeds of each grid point: ``first_seed .. first_seed + seeds - 1``.
        results: the curves and the summary (see the module docstring).
        first_seed: the first seed (an int >= 0), e.g. to keep a search's seeds apart from
            those a benchmark reports. Defaults to ``0``.
        storage: the runs' checkpoints: a folder or a ``pyarrow.fs`` URI (default
            ``<results>/work``).
        backend: ``"local"`` (a process pool) or ``"ray"``.
        workers: local processes side by side (1: in this process), or the CPUs of a local
            Ray instance.
        address: with ``backend="ray"``: the cluster to join.
        log: gets a line per finished run.
        progress: a bar over the grid's decision steps.
        settings: fixed :class:`~rrcc_torch.trainers.TrainConfig` fields of every run
            (``task=``, ``steps=``, ...).

    Returns:
        The path of ``summary.csv``.

    Raises:
        ValueError: a setting that is not a ``TrainConfig`` field (or ``seed``), one given twice,
            a bad value (:meth:`TrainConfig.check`), an empty grid list, ``seeds`` below 1.
        SweepError: a finished curve or checkpoint the grid would overwrite (nothing runs).

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers.grid import run_grid
        >>> out = tempfile.mkdtemp()
        >>> path = run_grid({"alpha_p": [0.001, 0.01]}, seeds=1, results=out, workers=1,
        ...                 log=lambda line: None, task="target-2", steps=200, window=100)
        >>> [row.split(",")[0] for row in path.read_text().splitlines()]
        ['label', 'alpha_p=0.001', 'alpha_p=0.01']
    """
    from rrcc_torch.trainers.online import read_curve
    from rrcc_torch.trainers.paper.reproduce import tail_mean

    seeds = as_int(seeds, "seeds")
    first_seed = as_int(first_seed, "first_seed", minimum=0)
    check_backend(backend, address)
    runs = grid_runs(settings, grid or {}, seeds, results, first_seed)
    store = Storage(Path(results) / "work" if storage is None else storage)
    todo = plan(runs, store, hint=f"pass another results= (and storage=) than {results}")
    log(f"{len(runs) - len(todo)} of {len(runs)} runs done in {results}, {len(todo)} to run")
    run_all(todo, store, backend=backend, workers=workers, address=address, log=log,
            progress=progress)
    labels = list(dict.fromkeys(run.key.rsplit("_seed", 1)[0] for run in runs))
    rows = []
    for run in sorted(runs, key=lambda r: (labels.index(r.key.rsplit("_seed", 1)[0]),
                                           int(r.settings["seed"]))):
        curve = read_curve(Path(run.curve))
        if curve:  # grid point by grid point, seed by seed
            rows.append({"label": run.key.rsplit("_seed", 1)[0], "seed": run.settings["seed"],
                         "steps": int(curve[-1]["step"]), "end_of_training": tail_mean(curve)})
    path = Path(results) / "summary.csv"
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=SUMMARY_FIELDS)
        writer.writeheader()
        writer.writerows(rows)
    return path
