"""The paper's tasks side by side: one markdown table from ``bench_ppo.py``'s result files.

For each file (one task each, e.g. ``results/paper_envs/crawler-2.json``) and each learner in
it: the training reward per step over the last 5,000 steps of every seed, their mean and
standard deviation (over seeds), the whole run's mean, and the seconds per 1000 steps (rough
when the runs shared the machine: read the one-run cost table for ratios).

Usage: ``python benchmarks/table_paper_envs.py results/paper_envs/*.json``.
"""

from __future__ import annotations

import argparse
import json
import statistics
from pathlib import Path


def rows(path: Path) -> list[str]:
    """The table rows of one result file, one per learner."""
    held = json.loads(path.read_text())
    by_learner: dict[str, list[dict]] = {}
    for run in sorted(held["runs"], key=lambda r: r["seed"]):
        by_learner.setdefault(run["learner"], []).append(run)
    out = []
    for learner, runs in by_learner.items():
        tails = [r["tail"] for r in runs]
        spread = statistics.stdev(tails) if len(tails) > 1 else 0.0
        seconds = [1000 * r["seconds"] / held["steps"] for r in runs]
        out.append(
            f"| {held['task']} | {learner} | {len(runs)} | "
            f"{', '.join(f'{t:.3f}' for t in tails)} | **{statistics.fmean(tails):.3f}** ± "
            f"{spread:.3f} | {statistics.fmean(r['mean'] for r in runs):.3f} | "
            f"{min(seconds):.2f}–{max(seconds):.2f} |")
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("files", nargs="+", type=Path)
    args = parser.parse_args()
    print("| task | learner | seeds | last 5,000 steps, per seed | mean ± std | whole run | "
          "s per 1000 steps |")
    print("| --- | --- | ---: | --- | ---: | ---: | ---: |")
    for path in args.files:
        for row in rows(path):
            print(row)


if __name__ == "__main__":
    main()
