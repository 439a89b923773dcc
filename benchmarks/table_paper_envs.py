"""The paper's tasks side by side: one markdown table from ``bench_ppo.py``'s result files.

For each file (one task each, e.g. ``results/paper_envs/crawler-2.json``) and each learner in
it: the training reward per step over the 5,000 steps ending at 25k and 50k steps (means over
seeds) and at the end of the run (mean ± standard deviation over seeds, and per seed), and the
seconds per 1000 steps (rough when the runs shared the machine: read a one-run cost table for
ratios).

Usage: ``python benchmarks/table_paper_envs.py results/paper_envs/*.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path

WINDOW, TAIL = 1000, 5  # bench_ppo.py's curve: 1000-step windows; the score: the last 5


def at(curve: list[float], steps: int) -> float:
    """The mean reward per step over the 5,000 steps ending at ``steps`` (1000-step windows)."""
    end = steps // WINDOW
    return statistics.fmean(curve[end - TAIL:end])


def rows(path: Path) -> list[str]:
    """The table rows of one result file, one per learner."""
    held = json.loads(path.read_text())
    by_learner: dict[str, list[dict]] = {}
    for run in sorted(held["runs"], key=lambda r: r["seed"]):
        by_learner.setdefault(run["learner"], []).append(run)
    out = []
    for learner, runs in by_learner.items():
        steps = min(r.get("steps", held["steps"]) for r in runs)
        points = [p for p in (25_000, 50_000) if p < steps]
        tails = [at(r["curve"], steps) for r in runs]
        spread = statistics.stdev(tails) if len(tails) > 1 else 0.0
        seconds = [1000 * r["seconds"] / r.get("steps", held["steps"]) for r in runs]
        early = " / ".join(f"{statistics.fmean(at(r['curve'], p) for r in runs):.3f}"
                           for p in points) or "–"
        out.append(
            f"| {held['task']} | {learner} | {len(runs)} | {steps:,} | {early} | "
            f"**{statistics.fmean(tails):.3f}** ± {spread:.3f} | "
            f"{', '.join(f'{t:.3f}' for t in tails)} | {min(seconds):.2f}–{max(seconds):.2f} |")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args()
    print("| task | learner | seeds | steps | at 25k / 50k | at the end, mean ± std | per seed "
          "| s per 1000 steps |")
    print("| --- | --- | ---: | ---: | ---: | ---: | --- | ---: |")
    for path in args.files:
        for row in rows(path):
            print(row)


if __name__ == "__main__":
    main()
