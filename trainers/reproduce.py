"""The paper's learning-curve experiments (Fig. 7-10, 13-14) as resumable sweeps.

Each run (algorithm × seed) trains online with :func:`~rrcc_torch.trainers.train` in its own
work folder (checkpointed, so a killed run resumes) and, when it finishes, its curve is copied to
``results/<figure>/runs/<label>_seed<k>.csv``. A rerun skips finished runs, so a sweep can span
several sessions; :func:`aggregate` turns whatever has finished into ``results/<figure>.csv``
(mean and std over runs per window) and ``results/<figure>.png``.
"""

from __future__ import annotations

import csv
import json
import multiprocessing as mp
import shutil
import statistics
import time
from dataclasses import dataclass
from pathlib import Path

from rrcc_torch._checks import as_int
from rrcc_torch.trainers.online import read_curve

__all__ = ["DEFAULT_STEPS", "FIGURES", "LABELS", "WINDOW", "aggregate", "run_sweep"]

FIGURES: dict[str, str] = {
    "fig7": "crawler-1", "fig8": "crawler-2", "fig9": "crawler-3", "fig10": "crawler-4",
    "fig13": "arm-4", "fig14": "arm-8",
}
# decision steps per run (docs/training.md, *Run length*, says why): 300k where single runs
# extended past 100k took off there or kept rising and flattened by 200k-300k (crawler-2, -3,
# -4, arm-4; arm-8 still rising at 300k); 100k for crawler-1, whose curves are flat by 60k
DEFAULT_STEPS: dict[str, int] = {fig: 300_000 for fig in FIGURES}
DEFAULT_STEPS["fig7"] = 100_000


def describe_lengths(lengths: dict[str, int] | None = None, sep: str = ",") -> str:
    """Run lengths in words: the common one, then the others, e.g. "300,000 (100,000 for
    fig7)" (``sep=""``: the numbers without thousands separators)."""
    lengths = DEFAULT_STEPS if lengths is None else lengths
    values = list(lengths.values())
    common = max(set(values), key=values.count)
    other = [f"{steps:{sep}} for {fig}" for fig, steps in lengths.items() if steps != common]
    return f"{common:{sep}}" + (f" ({', '.join(other)})" if other else "")


WINDOW = 1000  # decision steps per curve point; a run's steps must be a multiple of it
TAIL = 5  # windows averaged per run for the end-of-training numbers (5 x 1000 steps)
# the paper's four learners: NGAC at three actor steps, and Q-learning (Sec. 5.1)
LABELS: dict[str, tuple[str, float]] = {
    "ngac-0.001": ("ngac", 0.001),
    "qlearning": ("qlearning", 0.001),
    "ngac-0.0005": ("ngac", 0.0005),
    "ngac-0.00025": ("ngac", 0.00025),
}


@dataclass(frozen=True)
class Job:
    figure: str
    label: str
    seed: int
    steps: int
    results: str
    work: str

    @property
    def final_csv(self) -> Path:
        return Path(self.results) / self.figure / "runs" / f"{self.label}_seed{self.seed}.csv"

    @property
    def work_dir(self) -> Path:
        return Path(self.work) / self.figure / f"{self.label}_seed{self.seed}"


def last_step(path: Path) -> int:
    """The last step a run's curve CSV reached (0 for a missing or empty file)."""
    rows = read_curve(path)
    return int(rows[-1]["step"]) if rows else 0


def _finished(job: Job) -> bool:
    return last_step(job.final_csv) >= job.steps


def _run(job: Job) -> str:
    from rrcc_torch.trainers.online import train  # runs on one torch thread itself

    algo, alpha_p = LABELS[job.label]
    train(task=FIGURES[job.figure], algo=algo, alpha_p=alpha_p, steps=job.steps, seed=job.seed,
          window=WINDOW, out=job.work_dir, resume=True,
          checkpoint_every=max(1000, job.steps // 10))
    job.final_csv.parent.mkdir(parents=True, exist_ok=True)
    tmp = job.final_csv.with_suffix(".tmp")
    shutil.copyfile(job.work_dir / "curve.csv", tmp)
    tmp.replace(job.final_csv)  # written only when the run has finished
    return f"{job.figure} {job.label} seed {job.seed}"


def run_sweep(figure: str | list[str], seeds: int = 10, steps: int | None = None,
              workers: int = 2, results: str | Path = "results",
              work: str | Path = "runs/reproduce", labels: list[str] | None = None,
              log=print) -> list[Path]:
    """Run every (figure, label, seed) not finished yet, then aggregate each figure.

    Jobs run seed by seed and, within a seed, learner by learner across the figures (in the
    order of :data:`LABELS`: the paper's main NGAC step and Q-learning first), so a sweep cut
    short has the first seeds of every figure. ``steps`` defaults to :data:`DEFAULT_STEPS`;
    it must be a multiple of :data:`WINDOW` (only whole windows are logged, and a run counts as
    finished when its curve reaches ``steps``).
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
    labels = labels or list(LABELS)
    jobs = [Job(fig, label, seed, steps or DEFAULT_STEPS[fig], str(results), str(work))
            for seed in range(seeds) for label in labels for fig in figures]
    todo = [job for job in jobs if not _finished(job)]
    log(f"{', '.join(figures)}: {len(jobs) - len(todo)} of {len(jobs)} runs done, "
        f"{len(todo)} to run with {workers} worker(s)")
    start = time.perf_counter()
    if todo:
        if workers <= 1:
            for job in todo:
                log(f"finished {_run(job)}")
                aggregate(job.figure, results, steps=job.steps)
        else:
            with mp.get_context("spawn").Pool(workers) as pool:
                for job, name in zip(todo, pool.imap(_run, todo), strict=True):
                    log(f"finished {name} ({time.perf_counter() - start:.0f} s into the sweep)")
                    aggregate(job.figure, results, steps=job.steps)
    return [aggregate(fig, results, steps=steps or DEFAULT_STEPS[fig]) for fig in figures]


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


def aggregate(figure: str, results: str | Path = "results", steps: int | None = None) -> Path:
    """Mean/std over finished runs per label and window; writes CSV, PNG and a summary JSON."""
    from rrcc_torch.trainers.plots import plot_curves

    results = Path(results)
    runs = _read_runs(results / figure / "runs")
    if steps is not None:  # only runs of the sweep's length count
        runs = {k: [r for r in v if int(r[-1]["step"]) == steps] for k, v in runs.items()}
        runs = {k: v for k, v in runs.items() if v}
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
    if series:
        plot_curves(series, results / f"{figure}.png",
                    title=f"{figure}: {FIGURES[figure]} (mean ± std over runs)")
    else:  # no run of this length yet: no picture of other runs' curves
        (results / f"{figure}.png").unlink(missing_ok=True)
    return out_csv
