"""What truncating ``ngac-lambda``'s traces saves: its update's cost per transition with
``trace_cutoff`` 0.01 (the default: a rectangle leaves the traces 12 steps after it last held
the state, at γλ = 0.686) against 0 (dense traces), inside the training loop.

Two learners (the defaults but the cutoff; the same seed) train side by side on ``--env`` in
interleaved blocks of ``--block`` steps after a warm-up, so a machine whose load changes slows
both alike; only ``loss.update`` is timed (the action, the env and the loop are not). Printed:
microseconds per update for each, their ratio, and the rows the traces hold on average.

Usage: ``python benchmarks/bench_traces.py [--env Pendulum-v1] [--steps 10000]
[--block 500]``. One torch thread; no timing is asserted.
"""

from __future__ import annotations

import argparse
import time

import torch

from rrcc_torch.trainers import OnlineLoop, TrainConfig, get_task, make_agent


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--steps", type=int, default=10_000)
    parser.add_argument("--block", type=int, default=500)
    parser.add_argument("--warmup", type=int, default=2_000)
    args = parser.parse_args()
    torch.set_num_threads(1)
    task = get_task(args.env)
    loops, spent, held = {}, {}, {}
    for cutoff in (0.01, 0.0):
        # no uniform actions, no held draws: the trajectories docs/learners.md reports
        # (measured before their searches)
        config = TrainConfig(task=args.env, algo="ngac-lambda", trace_cutoff=cutoff,
                             uniform_on_repeat=0, noise_hold=1)
        config.check()
        env = task.env(0)
        policy, loss = make_agent(task, config.algo, env, 0, config)
        loop = OnlineLoop(env, policy, loss, config.alpha_p)
        loop.start()
        for _ in range(args.warmup):
            loop.step()
        update = loss.update

        def timed(*a, _update=update, _cutoff=cutoff, _loss=loss, **k):
            start = time.perf_counter()
            out = _update(*a, **k)
            spent[_cutoff] += time.perf_counter() - start
            held[_cutoff] += int((_loss.trace_age >= 0).sum())
            return out

        loss.update = timed
        loops[cutoff], spent[cutoff], held[cutoff] = loop, 0.0, 0
    for _ in range(args.steps // args.block):
        for loop in loops.values():
            for _ in range(args.block):
                loop.step()
    updates = args.steps // args.block * args.block
    per = {c: 1e6 * spent[c] / updates for c in loops}
    for cutoff, loop in loops.items():
        print(f"trace_cutoff {cutoff}: {per[cutoff]:.0f} µs per update, traces on "
              f"{held[cutoff] / updates:.0f} of {loop.loss.trace_age.numel()} rows on average")
    print(f"truncated ÷ dense: {per[0.01] / per[0.0]:.2f}")


if __name__ == "__main__":
    main()
