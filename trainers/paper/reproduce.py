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
import multiprocessing as mp
import queue
import shutil
import statistics
import time
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass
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

__all__ = ["DEFAULT_STEPS", "FIGURES", "LABELS", "WINDOW", "SweepError", "aggregate",
           "describe_lengths", "run_sweep", "work_folder"]


class SweepError(ValueError):
    """A sweep that would overwrite or mix finished runs (other lengths, other settings).

    Example:
        >>> import pathlib, tempfile
        >>> from rrcc_torch.trainers.paper.reproduce import SweepError, run_sweep
        >>> results = pathlib.Path(tempfile.mkdtemp())
        >>> runs = results / "fig13" / "runs"
        >>> runs.mkdir(parents=True)
        >>> _ = (runs / "qlearning_seed0.csv").write_text(
        ...     "step,avg_reward,td_error,seconds\\n1000,0,0,1\\n2000,0,0,2\\n")
        >>> try:  # a sweep of 1000-step runs would replace this 2000-step run
        ...     run_sweep("fig13", seeds=1, steps=1000, labels=["qlearning"], results=results)
        ... except SweepError as err:
        ...     print("holds a run of 2,000 steps" in str(err))
        True
    """


def work_folder(results: str | Path) -> Path:
    """Where a sweep into ``results`` keeps its runs' checkpoints: ``<results>/work``."""
    return Path(results) / "work"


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

    @property
    def name(self) -> str:
        return f"{self.figure} {self.label} seed {self.seed}"


def last_step(path: Path) -> int:
    """The last step a run's curve CSV reached (0 for a missing or empty file)."""
    rows = read_curve(path)
    return int(rows[-1]["step"]) if rows else 0


def _whole_windows(rows: list[dict[str, float]]) -> bool:
    """Whether a curve's rows are the windows of :data:`WINDOW` steps, 1 to n, in order."""
    return [int(r["step"]) for r in rows] == [WINDOW * (i + 1) for i in range(len(rows))]


def _state(job: Job) -> tuple[str, str]:
    """``("done" | "todo" | "conflict", why)`` for a job, from its curve in the results folder
    and its checkpoint in the work folder."""
    rows = read_curve(job.final_csv)
    if rows:
        if not _whole_windows(rows):
            return "conflict", (f"{job.final_csv} is not a curve of {WINDOW}-step windows (steps "
                                f"{int(rows[0]['step'])}, ...)")
        reached = int(rows[-1]["step"])
        if reached == job.steps:
            return "done", ""
        if reached > job.steps:
            return "conflict", f"{job.final_csv} holds a run of {reached:,} steps"
    ckpt = job.work_dir / "checkpoint.pt"
    if ckpt.is_file():
        from rrcc_torch.trainers.checkpoint import load_checkpoint
        from rrcc_torch.trainers.config import DEFAULTS, RUN_FIELDS

        saved = load_checkpoint(ckpt)
        config = saved["config"]
        algo, alpha_p = LABELS[job.label]
        wanted = {**{k: DEFAULTS[k] for k in RUN_FIELDS}, "task": FIGURES[job.figure],
                  "algo": algo, "alpha_p": alpha_p, "seed": job.seed, "window": WINDOW}
        other = [f"{k} {config.get(k, DEFAULTS.get(k))!r}" for k, v in wanted.items()
                 if config.get(k, DEFAULTS.get(k)) != v]
        if other:
            return "conflict", f"{ckpt} is a checkpoint of another run ({', '.join(other)})"
        if int(saved["step"]) > job.steps:
            return "conflict", f"{ckpt} is already at step {int(saved['step']):,}"
    return "todo", ""


_QUEUE = None  # in a pool worker: where its runs report each finished window


def _init_worker(progress_queue) -> None:
    global _QUEUE
    _QUEUE = progress_queue


def _run(job: Job, on_window: Callable[[dict[str, float]], None] | None = None) -> str:
    from rrcc_torch.trainers.online import train  # runs on one torch thread itself

    if on_window is None and _QUEUE is not None:
        def on_window(row: dict[str, float]) -> None:
            _QUEUE.put((job.name, int(row["step"])))

    algo, alpha_p = LABELS[job.label]
    resume = (job.work_dir / "checkpoint.pt").is_file()  # else: start afresh in the sweep's own
    train(task=FIGURES[job.figure], algo=algo, alpha_p=alpha_p, steps=job.steps, seed=job.seed,
          window=WINDOW, out=job.work_dir, resume=resume, force=not resume,
          checkpoint_every=max(1000, job.steps // 10), on_window=on_window)
    job.final_csv.parent.mkdir(parents=True, exist_ok=True)
    tmp = job.final_csv.with_suffix(".tmp")
    shutil.copyfile(job.work_dir / "curve.csv", tmp)
    tmp.replace(job.final_csv)  # written only when the run has finished
    return job.name


def _end_of_training(job: Job) -> str:
    rows = read_curve(job.final_csv)
    return f"end of training {tail_mean(rows):.4f}" if rows else "no curve"


def _clock(seconds: float) -> str:
    seconds = int(seconds)
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}"


def run_sweep(figure: str | list[str], seeds: int = 10, steps: int | None = None,
              workers: int = 2, results: str | Path = "runs/reproduce",
              work: str | Path | None = None, labels: list[str] | None = None,
              log: Callable[[str], None] = print, progress: bool = False) -> list[Path | None]:
    """Run every (figure, label, seed) not done yet, then aggregate each figure.

    Args:
        figure: a figure of :data:`FIGURES`, or a list of them.
        seeds: runs seeds ``0 .. seeds - 1`` of each learner.
        steps: decision steps per run, a multiple of :data:`WINDOW` (default: each figure's
            :data:`DEFAULT_STEPS`).
        workers: processes training side by side (1: in this process).
        results: the folder of the curves and figures; a run is done when
            ``<results>/<figure>/runs/<label>_seed<k>.csv`` has exactly ``steps`` steps.
        work: the runs' checkpoints (default :func:`work_folder` of ``results``).
        labels: the learners of :data:`LABELS` to run (default all).
        log: gets one line per finished run, and what was skipped.
        progress: one progress bar over the whole sweep: runs done, decision steps done, and
            the ETA from the rate measured in this call.

    Returns:
        Each figure's aggregate CSV, or None for a figure left as it was (no runs of the length).

    Jobs run seed by seed and, within a seed, learner by learner across the figures (in the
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
    work = work_folder(results) if work is None else Path(work)
    jobs = [Job(fig, label, seed, steps or DEFAULT_STEPS[fig], str(results), str(work))
            for seed in range(seeds) for label in labels for fig in figures]
    states = {job: _state(job) for job in jobs}
    conflicts = [why for state, why in states.values() if state == "conflict"]
    if conflicts:
        shown = "; ".join(conflicts[:3]) + (f"; and {len(conflicts) - 3} more"
                                            if len(conflicts) > 3 else "")
        raise SweepError(f"{len(conflicts)} of {len(jobs)} runs would overwrite finished work in "
                         f"{results} or {work}: {shown}. A sweep of "
                         f"{describe_lengths({j.figure: j.steps for j in jobs})} steps per run "
                         "never replaces them: pass another --results (and --work), or the "
                         "runs' own --steps")
    todo = [job for job in jobs if states[job][0] == "todo"]
    log(f"{', '.join(figures)}: {len(jobs) - len(todo)} of {len(jobs)} runs done (curves of the "
        f"requested length in {results}), {len(todo)} to run with {workers} worker(s)")
    if todo:
        _run_jobs(todo, workers, log, progress)
    return [aggregate(fig, results, steps=steps or DEFAULT_STEPS[fig], log=log)
            for fig in figures]


def _run_jobs(todo: list[Job], workers: int, log: Callable[[str], None],
              progress: bool) -> None:
    """Train ``todo``, one line per finished run and one bar over the sweep's decision steps."""
    from tqdm import tqdm

    start = time.perf_counter()
    done_steps = {job.name: 0 for job in todo}  # what the bar counted of each run
    bar = tqdm(total=sum(job.steps for job in todo), unit="step", unit_scale=True,
               desc=f"0/{len(todo)} runs", disable=not progress, smoothing=0.05)
    finished = 0

    def say(line: str) -> None:
        if progress:
            with tqdm.external_write_mode():  # above the bar, which is redrawn below
                log(line)
        else:
            log(line)

    def advance(name: str, step: int) -> None:  # a run reports a window (or its resume point)
        bar.update(max(0, step - done_steps[name]))
        done_steps[name] = max(done_steps[name], step)

    def finish(job: Job) -> None:
        nonlocal finished
        finished += 1
        advance(job.name, job.steps)
        bar.set_description_str(f"{finished}/{len(todo)} runs")
        say(f"finished {job.name}: {job.steps:,} steps, {_end_of_training(job)} "
            f"({_clock(time.perf_counter() - start)} into the sweep)")
        aggregate(job.figure, job.results, steps=job.steps, log=say)

    try:
        if workers <= 1:
            for job in todo:
                _run(job, on_window=lambda row, j=job: advance(j.name, int(row["step"])))
                finish(job)
            return
        ctx = mp.get_context("spawn")
        reports = ctx.Queue()
        # a worker that dies (killed, out of memory) breaks the pool: the sweep stops with
        # BrokenProcessPool instead of waiting for its run forever; rerun it to continue
        with ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker,
                                 initargs=(reports,)) as pool:
            pending = {pool.submit(_run, job): job for job in todo}
            while pending:
                try:
                    name, step = reports.get(timeout=0.5)
                    advance(name, step)
                except queue.Empty:
                    pass
                for future in [f for f in pending if f.done()]:
                    job = pending.pop(future)
                    future.result()  # a run's error stops the sweep, with its traceback
                    finish(job)
    finally:
        bar.close()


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
