"""Threads: what torch's intra-op pool does to the small tensors of the hot path.

Times, in one run, (1) the Gumbel-noise op of one 8-D x 10 Gibbs action with 40 sweeps
(``rand -> clamp -> log -> neg -> log -> neg`` on 40 x 8 x 10 numbers) on 1 and on 2 threads,
and (2) one 8-D crawler-4 NGAC policy action with the caller set to 2 threads (the policy's scan
runs on one thread: ``rrcc_torch/_threads.py``). ``--busy N`` first starts N processes that
spin on a core each, as the sweep's workers do, which is when a thread pool hurts.

Usage: ``python benchmarks/bench_threads.py [--busy 2]``.
"""

from __future__ import annotations

import argparse
import multiprocessing as mp
import time

import torch
from _timing import fmt_time, machine, per_call  # benchmarks/_timing.py

from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import get_task


def _spin(stop: float) -> None:
    while time.time() < stop:
        pass


def noise_op() -> None:
    u = torch.rand(40, 8, 1, 10)
    u.clamp_(1e-20, 1.0 - 1e-7).log_().neg_().log_().neg_()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--busy", type=int, default=0, help="spinning processes to start first")
    parser.add_argument("--min-time", type=float, default=1.0)
    args = parser.parse_args()
    spinners = [mp.Process(target=_spin, args=(time.time() + 600,), daemon=True)
                for _ in range(args.busy)]
    for p in spinners:
        p.start()
    try:
        task = get_task("crawler-4")
        env = task.env(0)
        policy, _ = make_agent(task, "ngac", env, seed=0)
        td = env.reset()
        rows = []
        for threads in (1, 2):
            torch.set_num_threads(threads)
            seconds = per_call(noise_op, args.min_time)
            rows.append((f"Gumbel noise op, {threads} thread(s)", seconds))
        torch.set_num_threads(2)
        rows.append(("policy action, caller at 2 threads",
                     per_call(lambda: policy(td.clone()), args.min_time)))
        env.close()
    finally:
        for p in spinners:
            p.terminate()
    print(machine())
    print(f"busy processes: {args.busy}\n")
    print("| what | per call |\n| --- | --- |")
    for name, seconds in rows:
        print(f"| {name} | {fmt_time(seconds)} |")
    print(f"\nnoise op, 2 threads / 1 thread: {rows[1][1] / rows[0][1]:.1f} x")


if __name__ == "__main__":
    main()
