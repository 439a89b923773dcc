"""Memory: resident set size sampled during one long online training run.

Runs :func:`rrcc_torch.trainers.train` (the trainer's loop, one update per transition, no
output directory) and, every ``--every`` steps (through ``on_window``), reads the
process's current RSS (``VmRSS``) and its peak so far (``VmHWM``) from ``/proc/self/status``
(``resource.getrusage`` where ``/proc`` is missing). A flat run shows the RSS settling after
the first samples and the peak not climbing; a leak shows a steady slope.

Usage: ``python benchmarks/bench_memory.py [--quick] [--task target-2] [--algo ngac]
[--num-envs 1] [--steps 100000] [--every 5000]``. One torch thread; no assertion on the numbers.
"""

from __future__ import annotations

import argparse
import resource
import time
from pathlib import Path

import torch

from rrcc_torch.trainers import train

STATUS = Path("/proc/self/status")


def rss_mib() -> tuple[float, float]:
    """(current RSS, peak RSS) of this process in MiB."""
    if STATUS.is_file():
        fields = {}
        for line in STATUS.read_text().splitlines():
            key, _, value = line.partition(":")
            if key in ("VmRSS", "VmHWM"):
                fields[key] = float(value.split()[0]) / 1024.0  # kB -> MiB
        return fields["VmRSS"], fields["VmHWM"]
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0  # kB on Linux
    return peak, peak


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="2,000 steps, a sample every 500")
    ap.add_argument("--task", default="target-2")
    ap.add_argument("--algo", default="ngac", choices=("ngac", "qlearning"))
    ap.add_argument("--num-envs", type=int, default=1)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--every", type=int, default=5_000, help="steps between samples")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    steps, every = (2_000, 500) if args.quick else (args.steps, args.every)
    torch.set_num_threads(1)

    before, _ = rss_mib()
    rows: list[tuple[int, float, float, float]] = []
    last = [time.perf_counter(), 0.0]

    def sample(row: dict[str, float]) -> None:
        now = time.perf_counter()
        rate = every / (now - last[0])
        last[0] = now
        rss, peak = rss_mib()
        rows.append((int(row["step"]), rss, peak, rate))

    t0 = time.perf_counter()
    train(task=args.task, algo=args.algo, steps=steps, seed=args.seed, window=every,
          checkpoint_every=steps, num_envs=args.num_envs, on_window=sample)
    wall = time.perf_counter() - t0

    print(f"{args.task} {args.algo}, {args.num_envs} env(s), {steps:,} transitions, sampled "
          f"every {every:,} "
          f"({wall:.0f} s wall); RSS before building the env: {before:.1f} MiB.\n")
    print("| step | RSS MiB | peak RSS MiB | steps/s in window |")
    print("| ---: | ---: | ---: | ---: |")
    for step, rss, peak, rate in rows:
        print(f"| {step:,} | {rss:.1f} | {peak:.1f} | {rate:,.0f} |")
    if len(rows) >= 3:
        # growth after the first sample (numba/torch caches, collector buffers settle there)
        (s1, r1, p1, _), (sn, rn, pn, _) = rows[0], rows[-1]
        slope = (rn - r1) / (sn - s1) * 10_000
        print(f"\nFrom step {s1:,} to {sn:,}: RSS {rn - r1:+.1f} MiB ({slope:+.2f} MiB per 10k "
              f"steps), peak RSS {pn - p1:+.1f} MiB.")


if __name__ == "__main__":
    main()
