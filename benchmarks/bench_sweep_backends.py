"""Sweeps on Ray against the local pool: scaling at 2 workers, Ray's overhead per run, and a
projection of the paper's 240-run sweep onto a larger cluster.

One short real sweep, run three times in this process, each into a fresh folder: Ray with 1
CPU, Ray with 2 CPUs, and the local process pool with 2 workers. The sweep is the paper's six
learning-curve tasks × NGAC (α_p 0.001) and Q-learning × ``--seeds`` seeds, ``--steps`` decision
steps per run (``rrcc reproduce curves --labels``' runs, shortened).

* Runs/hour: runs ÷ the sweep's wall time (the whole ``run_all`` call: Ray's start, the worker
  processes' start and imports, scheduling, training, the curves written).
* Scaling efficiency: runs/hour with 2 CPUs ÷ (2 × runs/hour with 1 CPU).
* Ray's overhead per run: (wall time with 1 CPU − the runs' own seconds, each measured inside its
  task around the whole run: env built, trained, files written) ÷ runs; against a 100k-step run
  of the same tasks at the per-step cost measured here.
* Projection (on paper): the 240 runs at their lengths (100k steps for Fig. 7, 300k for the
  others) on W workers, each run costing its steps × the per-step cost of its task and learner
  measured in the 2-CPU Ray sweep (two busy cores, as on a loaded node) plus the overhead per
  run; runs start in the sweep's order as workers free up (greedy list scheduling, what Ray does
  with one queue of equal tasks), and longest first for comparison.

Usage: ``python benchmarks/bench_sweep_backends.py [--steps 5000] [--seeds 1] [--workers 64]
[--json results/bench_sweep_backends.json]``. Needs the ``ray`` extra. No timing is asserted.
"""

from __future__ import annotations

import argparse
import heapq
import json
import tempfile
import time
from pathlib import Path

from _timing import machine

from rrcc_torch.trainers.online import read_curve
from rrcc_torch.trainers.paper.figures import DEFAULT_STEPS, FIGURES, LABELS
from rrcc_torch.trainers.paper.reproduce import sweep_runs
from rrcc_torch.trainers.sweep import Storage, run_all

LEARNERS = ["ngac-0.001", "qlearning"]  # the other NGAC labels differ only in alpha_p


def sweep_once(backend: str, workers: int, steps: int, seeds: int) -> dict:
    """Wall time of the sweep and, per run, its task's seconds and per-step cost."""
    with tempfile.TemporaryDirectory() as root:
        runs = sweep_runs(list(FIGURES), seeds, steps, root, LEARNERS)
        start = time.perf_counter()
        records = run_all(runs, Storage(Path(root) / "work"), backend=backend, workers=workers,
                          log=lambda line: None)
        wall = time.perf_counter() - start
        per_run = {}
        for run in runs:
            curve = read_curve(Path(run.curve))
            # per decision step, past the first window (which loads the compiled kernels)
            per_step = ((curve[-1]["seconds"] - curve[0]["seconds"])
                        / (curve[-1]["step"] - curve[0]["step"]))
            record = next(r for r in records if r["name"] == run.name)
            per_run[run.name] = {"task": run.settings["task"], "algo": run.settings["algo"],
                                 "seconds": record["seconds"], "per_step": per_step}
    return {"backend": backend, "workers": workers, "wall": wall, "runs": len(runs),
            "runs_per_hour": len(runs) / wall * 3600, "per_run": per_run}


def makespan(durations: list[float], workers: int) -> float:
    """Greedy list scheduling: each run, in order, starts on the first worker to be free."""
    free = [0.0] * min(workers, len(durations))
    for seconds in durations:
        heapq.heapreplace(free, free[0] + seconds)
    return max(free)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5000)
    parser.add_argument("--seeds", type=int, default=1)
    parser.add_argument("--workers", type=int, default=64,
                        help="the cluster of the projection (default: 64 workers)")
    parser.add_argument("--json", type=Path, default=None)
    args = parser.parse_args()
    print(machine())
    sweeps = [sweep_once("ray", 1, args.steps, args.seeds),
              sweep_once("ray", 2, args.steps, args.seeds),
              sweep_once("local", 2, args.steps, args.seeds)]
    ray1, ray2, local2 = sweeps
    efficiency = ray2["runs_per_hour"] / (2 * ray1["runs_per_hour"])
    local_efficiency = local2["runs_per_hour"] / (2 * ray1["runs_per_hour"])
    own = sum(r["seconds"] for r in ray1["per_run"].values())
    overhead = (ray1["wall"] - own) / ray1["runs"]
    # per-step cost of each (task, algo), from the two-CPU sweep
    cost: dict[tuple[str, str], list[float]] = {}
    for r in ray2["per_run"].values():
        cost.setdefault((r["task"], r["algo"]), []).append(r["per_step"])
    cost_of = {key: sum(v) / len(v) for key, v in cost.items()}
    fixed = [r["seconds"] - r["per_step"] * args.steps for r in ray2["per_run"].values()]
    fixed_per_run = sum(fixed) / len(fixed)  # env built, kernels loaded, files written
    mean_step = sum(cost_of.values()) / len(cost_of)
    run_100k = 100_000 * mean_step + fixed_per_run
    # the paper's sweep: 10 seeds x 4 learners x 6 figures, in the sweep's order
    paper = sweep_runs(list(FIGURES), 10, None, "unused", list(LABELS))
    durations = [cost_of[(r.settings["task"], r.settings["algo"])] * DEFAULT_STEPS[
        r.key.split("/")[0]] + fixed_per_run + overhead for r in paper]
    total = sum(durations)
    projection = {w: {"in_order_h": makespan(durations, w) / 3600,
                      "longest_first_h": makespan(sorted(durations, reverse=True), w) / 3600}
                  for w in (2, 16, args.workers)}
    print(f"\nsweep: {ray1['runs']} runs of {args.steps:,} steps (6 tasks x {LEARNERS} x "
          f"{args.seeds} seed(s))\n")
    print("| backend | CPUs | wall s | runs/hour |")
    print("|---|---|---|---|")
    for s in sweeps:
        print(f"| {s['backend']} | {s['workers']} | {s['wall']:.1f} | {s['runs_per_hour']:.0f} |")
    print(f"\nscaling efficiency, Ray 2 CPUs vs 1: {efficiency:.2f} (local pool of 2 vs Ray 1: "
          f"{local_efficiency:.2f})")
    print(f"Ray's overhead per run (1 CPU): {overhead:.2f} s = {overhead / run_100k:.2%} of a "
          f"100k-step run ({run_100k:.0f} s at {mean_step * 1e3:.2f} ms/step + "
          f"{fixed_per_run:.1f} s fixed)")
    step_1 = sum(r["per_step"] for r in ray1["per_run"].values()) / ray1["runs"]
    step_2 = sum(r["per_step"] for r in ray2["per_run"].values()) / ray2["runs"]
    print(f"mean cost per decision step: {step_1 * 1e3:.2f} ms with 1 CPU busy, "
          f"{step_2 * 1e3:.2f} ms with 2 (x{step_2 / step_1:.2f})")
    print(f"\nprojection of the 240-run sweep: {total / 3600:.1f} CPU-hours")
    print("| workers | in the sweep's order (h) | longest first (h) |")
    print("|---|---|---|")
    for w, p in projection.items():
        print(f"| {w} | {p['in_order_h']:.2f} | {p['longest_first_h']:.2f} |")
    print(f"longest single run: {max(durations) / 3600:.2f} h (the floor with any number of "
          "workers)")
    if args.json:
        args.json.parent.mkdir(parents=True, exist_ok=True)
        args.json.write_text(json.dumps({
            "machine": machine(), "steps": args.steps, "seeds": args.seeds, "sweeps": sweeps,
            "efficiency": efficiency, "local_efficiency": local_efficiency,
            "per_step_1cpu_s": step_1, "per_step_2cpu_s": step_2,
            "overhead_per_run_s": overhead, "run_100k_s": run_100k,
            "per_step_s": {f"{t} {a}": c for (t, a), c in cost_of.items()},
            "fixed_per_run_s": fixed_per_run, "cpu_hours": total / 3600,
            "projection_h": projection, "longest_run_h": max(durations) / 3600,
        }, indent=2) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
