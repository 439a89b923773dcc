"""The paper's learning-curve experiments (Fig. 7-10, 13-14) as resumable sweeps.

Each run (algorithm × seed) trains online with :func:`~rrcc_torch.trainers.train` in its own
work folder (checkpointed, so a killed run resumes) and, when it finishes, its curve is copied to
``<results>/<figure>/runs/<label>_seed<k>.csv``. A run counts as done when that curve has
exactly the requested length in whole windows; a rerun skips done runs, so a sweep can be
stopped and continued. A curve longer than requested (or of other windows) is never overwritten: the
sweep refuses to start and names it. :func:`aggregate` turns the finished runs of a length into
``<results>/<figure>.csv`` (mean and std over runs per window) and ``<results>/<figure>.png``,
and keeps a figure's files when it has no runs of that length.
"""

from __future__ import annotations

import csv
import json
import statistics
from collections.abc import Callable
from pathlib import Path

from rrcc_torch.checks import as_flag, as_int
from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.paper.figures import (
    DEFAULT_STEPS,
    FIGURES,
    LABELS,
    TAIL,
    WINDOW,
    describe_lengths,
)
from rrcc_torch.trainers.sweep import Run, Storage, SweepError, check_backend, plan, run_all

__all__ = ["DEFAULT_STEPS", "FIGURES", "LABELS", "WINDOW", "SweepError", "aggregate",
           "describe_lengths", "run_sweep", "sweep_runs", "work_folder"]


def work_folder(results: str | Path) -> Path:
    """Where a sweep into ``results`` keeps its runs' checkpoints: ``<results>/work``."""
    return Path(results) / "work"


def last_step(path: Path) -> int:
    """The last step a run's curve CSV reached (0 for a missing or empty file)."""
    rows = read_curve(path)
    return int(rows[-1]["step"]) if rows else 0


def sweep_runs(figures: list[str], seeds: int, steps: int | None, results: str | Path,
               labels: list[str] | None = None) -> list[Run]:
    """The sweep's runs, seed by seed and, within a seed, learner by learner across the
    figures (in the order of :data:`LABELS`), each in ``<figure>/<label>_seed<k>`` of the
    storage, its curve copied to ``<results>/<figure>/runs/<label>_seed<k>.csv``."""
    runs = []
    for seed in range(seeds):
        for label in labels or list(LABELS):
            for fig in figures:
                algo, alpha_p = LABELS[label]
                n = steps or DEFAULT_STEPS[fig]
                runs.append(Run(
                    f"{fig} {label} seed {seed}", f"{fig}/{label}_seed{seed}",
                    str(Path(results) / fig / "runs" / f"{label}_seed{seed}.csv"),
                    {"task": FIGURES[fig], "algo": algo, "alpha_p": alpha_p, "steps": n,
                     "seed": seed, "window": WINDOW, "checkpoint_every": max(1000, n // 10)}))
    return runs


def run_sweep(figure: str | list[str], seeds: int = 10, steps: int | None = None,
              workers: int = 2, results: str | Path = "runs/reproduce",
              work: str | Path | None = None, labels: list[str] | None = None,
              log: Callable[[str], None] = print, progress: bool = False,
              backend: str = "local", address: str | None = None) -> list[Path | None]:
    """Run every (figure, label, seed) not done yet, then aggregate each figure.

    Args:
        figure: a figure of :data:`FIGURES`, or a list of them.
        seeds: runs seeds ``0 .. seeds - 1`` of each learner.
        steps: decision steps per run, a multiple of :data:`WINDOW` (default: each figure's
            :data:`DEFAULT_STEPS`).
        workers: processes training side by side (1: in this process); with Ray and no
            ``address``, the CPUs of the local Ray instance.
        results: the folder of the curves and figures; a run is done when
            ``<results>/<figure>/runs/<label>_seed<k>.csv`` has exactly ``steps`` steps.
        work: the runs' checkpoints: a folder or a ``pyarrow.fs`` URI such as
            ``s3://bucket/sweep`` (default :func:`work_folder` of ``results``; see
            :class:`~rrcc_torch.trainers.sweep.Storage`).
        labels: the learners of :data:`LABELS` to run (default all).
        log: gets one line per finished run, and what was skipped.
        progress: one progress bar over the whole sweep: runs done, decision steps done, and
            the ETA from the rate measured in this call.
        backend: ``"local"`` (a process pool) or ``"ray"`` (a Ray task per run, retried from
            its last checkpoint when its worker or node is lost).
        address: with ``backend="ray"``: the Ray cluster to join (None: a local instance).

    Returns:
        Each figure's aggregate CSV, or None for a figure left as it was (no runs of the length).

    Jobs start seed by seed and, within a seed, learner by learner across the figures (in the
    order of :data:`LABELS`: the paper's main NGAC step and Q-learning first), so a sweep cut
    short has the first seeds of every figure. Before any run starts, ``SweepError`` names the
    finished curves (or checkpoints) that the sweep would overwrite: longer than ``steps``, of
    other windows, or of other settings.
    """
    figures = [figure] if isinstance(figure, str) else list(figure)
    for fig in figures:
        if fig not in FIGURES:
            raise ValueError(f"unknown figure {fig!r}; choose one of {sorted(FIGURES)}")
    if steps is not None:
        steps = as_int(steps, "steps")
        if steps % WINDOW:
            raise ValueError(f"steps must be a multiple of the curve's window of {WINDOW} "
                             f"decision steps (a run of {steps} would never finish its last "
                             f"window), got {steps}")
    seeds, workers = as_int(seeds, "seeds"), as_int(workers, "workers")
    progress = as_flag(progress, "progress")
    labels = labels or list(LABELS)
    unknown = [label for label in labels if label not in LABELS]
    if unknown:
        raise ValueError(f"unknown learners {unknown}; choose from {list(LABELS)}")
    check_backend(backend, address)
    storage = Storage(work_folder(results) if work is None else work)
    runs = sweep_runs(figures, seeds, steps, results, labels)
    lengths = describe_lengths({fig: steps or DEFAULT_STEPS[fig] for fig in figures})
    todo = plan(runs, storage, hint=f"A sweep of {lengths} steps per run never replaces them "
                f"(in {results} or {storage.where}): pass another --results (and --work), or "
                "the runs' own --steps")
    on = f"{workers} worker(s)" if backend == "local" else (
        f"Ray at {address}" if address else f"Ray ({workers} CPU(s) here)")
    log(f"{', '.join(figures)}: {len(runs) - len(todo)} of {len(runs)} runs done (curves of the "
        f"requested length in {results}), {len(todo)} to run with {on}")

    def redraw(run: Run, _record: dict) -> None:  # each finished run updates its figure
        fig = run.key.split("/", 1)[0]
        aggregate(fig, results, steps=run.steps, log=log)

    run_all(todo, storage, backend=backend, workers=workers, address=address, log=log,
            progress=progress, on_finish=redraw)
    return [aggregate(fig, results, steps=steps or DEFAULT_STEPS[fig], log=log)
            for fig in figures]


def tail_mean(curve: list[dict[str, float]], upto: int | None = None) -> float:
    """A run's end-of-training reward: the mean of its last ``TAIL`` windows (of ``upto``)."""
    rows = curve[:upto] if upto is not None else curve
    return statistics.fmean(r["avg_reward"] for r in rows[-TAIL:])


def _seed_order(path: Path) -> tuple[str, int, str]:
    """Sort key: label, then seed as a number (seed 10 after seed 9)."""
    label, seed = path.stem.rsplit("_seed", 1)
    return label, int(seed) if seed.isdigit() else -1, seed


def _read_runs(folder: Path) -> dict[str, list[list[dict[str, float]]]]:
    runs: dict[str, list[list[dict[str, float]]]] = {}
    for (label, _, _), path in sorted((_seed_order(p), p) for p in folder.glob("*_seed*.csv")):
        rows = read_curve(path)
        if rows:
            runs.setdefault(label, []).append(rows)
    return runs


def _kept_because(figure: str, results: Path, runs: dict[str, list], steps: int | None
                  ) -> str | None:
    """Why :func:`aggregate` keeps the figure's files as they are, or None: no run of the
    length, or fewer runs of a learner than its summary already holds."""
    length = f"{steps:,} steps" if steps is not None else "any length"
    if not runs:
        return f"no finished run of {length} in {results / figure / 'runs'}"
    path = results / f"{figure}.json"
    if not path.is_file():
        return None
    try:
        before = json.loads(path.read_text()).get("labels", {})
    except (json.JSONDecodeError, AttributeError):
        return None  # not a summary of ours: rewrite it
    if not isinstance(before, dict):
        return None  # not a summary of ours: rewrite it
    fewer = [f"{label} {len(runs.get(label, []))} of {entry.get('runs')}"
             for label, entry in before.items() if isinstance(entry, dict)
             and entry.get("steps") == steps and isinstance(entry.get("runs"), int)
             and len(runs.get(label, [])) < entry["runs"]]
    if fewer:
        return f"{path} summarises more runs of {length} than are left ({', '.join(fewer)})"
    return None


def aggregate(figure: str, results: str | Path = "results", steps: int | None = None,
              log: Callable[[str], None] = print) -> Path | None:
    """Mean/std over finished runs per label and window; writes CSV, PNG and a summary JSON.

    Only runs of ``steps`` steps count (any length where None). A figure with no such run, or
    with fewer runs of a learner than its summary already counts, keeps its files: nothing is
    written, ``log`` says why, and None is returned.
    """
    from rrcc_torch.trainers.plots import plot_curves

    results = Path(results)
    runs = _read_runs(results / figure / "runs")
    if steps is not None:  # only runs of the sweep's length count
        runs = {k: [r for r in v if int(r[-1]["step"]) == steps] for k, v in runs.items()}
        runs = {k: v for k, v in runs.items() if v}
    why = _kept_because(figure, results, runs, steps)
    if why is not None:
        log(f"{figure}: kept {results / figure}.csv, .json and .png as they were: {why}")
        return None
    rows, series, summary = [], {}, {}
    for label in [lb for lb in LABELS if lb in runs]:
        curves = runs[label]
        n_windows = min(len(c) for c in curves)
        steps_axis, means, stds = [], [], []
        for i in range(n_windows):
            values = [c[i]["avg_reward"] for c in curves]
            mean = statistics.fmean(values)
            std = statistics.pstdev(values) if len(values) > 1 else 0.0
            step = curves[0][i]["step"]
            rows.append({"label": label, "step": step, "mean": mean, "std": std,
                         "runs": len(values)})
            steps_axis.append(step)
            means.append(mean)
            stds.append(std)
        # "end of training": each run's average over its last TAIL windows
        tail = min(TAIL, n_windows)
        final = [tail_mean(c, n_windows) for c in curves]
        summary[label] = {
            "runs": len(curves), "tail_windows": tail, "final_mean": statistics.fmean(final),
            "final_std": statistics.pstdev(final) if len(final) > 1 else 0.0,
            "finals": final,  # each run's end of training, in the order of its seed
            "steps": steps_axis[-1] if steps_axis else 0,
            "run_seconds": sum(c[-1]["seconds"] for c in curves),
        }
        series[f"{label} (n={len(curves)})"] = (steps_axis, means, stds)
    out_csv = results / f"{figure}.csv"
    out_csv.parent.mkdir(parents=True, exist_ok=True)
    with out_csv.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=["label", "step", "mean", "std", "runs"])
        writer.writeheader()
        writer.writerows(rows)
    (results / f"{figure}.json").write_text(json.dumps(
        {"figure": figure, "task": FIGURES[figure], "labels": summary}, indent=2) + "\n")
    from rrcc_torch.trainers.tasks import TASKS

    task = FIGURES[figure]
    plot_curves(series, results / f"{figure}.png",
                title=f"Fig. {figure[3:]}: {task}, mean ± std over runs",
                ylabel=f"average reward ({TASKS[task].unit})")
    return out_csv
