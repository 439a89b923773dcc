"""Runs trained past 100,000 steps: where does a curve flatten, or does it still rise?

The sweep stops every run at ``DEFAULT_STEPS``. A longer run is an ordinary ``rrcc train`` run
(extending a finished sweep run with ``--resume`` and a larger ``--steps`` gives exactly the
run a straight one of that length would), e.g.::

    rrcc train --task crawler-4 --algo ngac --alpha-p 0.001 --seed 0 --steps 500000 \\
        --out runs/long/crawler-4-ngac-0.001-s0
    rrcc paper longer --runs runs/long --results results

copies each run's curve to ``results/long/<task>-<label>_seed<k>.csv`` (the name from the
run's own checkpoint), and plots them all in ``results/long.png``; the results page
(``rrcc paper report``) then lists them beside the sweep's length.
"""

from __future__ import annotations

import shutil
from pathlib import Path

from rrcc_torch.trainers.checkpoint import load_checkpoint
from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.plots import plot_curves

__all__ = ["collect", "read_long"]


def _name(config: dict) -> str:
    label = f"ngac-{config['alpha_p']:g}" if config["algo"] == "ngac" else config["algo"]
    return f"{config['task']}-{label}_seed{config['seed']}"


def collect(runs: str | Path = "runs/long", results: str | Path = "results") -> list[Path]:
    """Copy the curve of every run folder under ``runs`` into ``results/long/`` and plot.

    Raises:
        FileNotFoundError: ``runs`` is no folder, is one run's own folder, or holds no run
            folder (nothing is written then).
    """
    runs, target = Path(runs), Path(results) / "long"
    if not runs.is_dir():
        raise FileNotFoundError(
            f"no folder {runs} of longer runs: train one there first (a copy of a sweep run's "
            f"folder, then rrcc train ... --steps N --resume --out {runs}/NAME)")
    if (runs / "checkpoint.pt").is_file():
        raise FileNotFoundError(f"{runs} is one run's folder: pass the folder that holds the "
                                f"run folders (here {runs.parent})")
    found = [run for run in sorted(runs.iterdir())
             if (run / "checkpoint.pt").is_file() and (run / "curve.csv").is_file()]
    if not found:  # nothing to copy: nothing written
        raise FileNotFoundError(f"no run folders (each with checkpoint.pt and curve.csv) in "
                                f"{runs}")
    target.mkdir(parents=True, exist_ok=True)
    written = []
    for run in found:
        dest = target / f"{_name(load_checkpoint(run / 'checkpoint.pt')['config'])}.csv"
        shutil.copyfile(run / "curve.csv", dest)
        written.append(dest)
    curves = read_long(results)
    if curves:
        series = {name: ([r["step"] for r in rows], [r["avg_reward"] for r in rows],
                         [0.0] * len(rows)) for name, rows in curves.items()}
        plot_curves(series, Path(results) / "long.png",
                    title="single runs trained past 100,000 steps")
    return written


def read_long(results: str | Path = "results") -> dict[str, list[dict[str, float]]]:
    """``name -> curve rows`` of the committed longer runs (empty if there are none)."""
    folder = Path(results) / "long"
    if not folder.is_dir():
        return {}
    return {path.stem: read_curve(path) for path in sorted(folder.glob("*.csv"))}
