"""Cost of reading one transition in the losses: the NumPy path against the plain torch path.

Usage: ``python benchmarks/bench_transition.py [--batches 200] [--rounds 8]``. For crawler-4 and
arm-8 with each agent, one-frame batches from the trainer's collector are read by
``LinearTDLoss.transition`` with its NumPy path (``_transition_numpy``) and with it switched off
(the plain path of small torch ops), in alternating rounds; it prints the median and the fastest
round, µs per transition, and checks that both paths read the same numbers.
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from rrcc_torch.trainers.online import make_agent, online_collector
from rrcc_torch.trainers.tasks import get_task


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--batches", type=int, default=200)
    ap.add_argument("--rounds", type=int, default=8)
    args = ap.parse_args()
    torch.set_num_threads(1)
    print("| task | algo | NumPy path, µs (fastest) | plain path, µs (fastest) | ratio |")
    print("| --- | --- | ---: | ---: | ---: |")
    for name in ("crawler-4", "arm-8"):
        task = get_task(name)
        for algo in ("ngac", "qlearning"):
            env = task.env(0)
            policy, loss = make_agent(task, algo, env, 0)
            collector = online_collector(env, policy, -1)
            batches = [batch.clone() for batch, _ in zip(collector, range(args.batches),
                                                         strict=False)]
            collector.shutdown()
            fast = loss._transition_numpy
            modes = {"numpy": fast, "plain": lambda tensordict: None}
            times: dict[str, list[float]] = {mode: [] for mode in modes}
            with torch.no_grad():
                for a, b in zip(fast(batches[0]), _plain(loss, batches[0]), strict=True):
                    assert torch.equal(a, b)  # both paths read the same numbers
                for rnd in range(args.rounds + 1):  # round 0 warms up
                    for mode in (modes if rnd % 2 else reversed(list(modes))):
                        loss._transition_numpy = modes[mode]
                        t0 = time.perf_counter()
                        for batch in batches:
                            loss.transition(batch)
                        if rnd:
                            times[mode].append((time.perf_counter() - t0) / len(batches) * 1e6)
            loss._transition_numpy = fast
            med = {mode: statistics.median(v) for mode, v in times.items()}
            print(f"| {name} | {algo} | {med['numpy']:.0f} ({min(times['numpy']):.0f}) | "
                  f"{med['plain']:.0f} ({min(times['plain']):.0f}) | "
                  f"{med['numpy'] / med['plain']:.2f} |")
            env.close()


def _plain(loss, batch):
    """The plain path's reading of ``batch``."""
    fast = loss._transition_numpy
    loss._transition_numpy = lambda tensordict: None
    try:
        return loss.transition(batch)
    finally:
        loss._transition_numpy = fast


if __name__ == "__main__":
    main()
