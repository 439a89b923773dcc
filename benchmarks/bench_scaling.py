"""Scaling: decision steps/s with 1, 2, 4, 8 envs on this machine.

Acting only (no learning), with TorchRL's ``RandomPolicy`` and with the paper's
``GibbsBoltzmannPolicy`` (untrained, so its actions are uniform over the grid cells, but every
action costs the full coding + 5 × D Gibbs sweeps). Three ways to run ``n`` envs:

* ``serial``: the baseline, one env in-process, ``Collector(env, policy, frames_per_batch=k)``
  (only for ``n = 1``);
* ``ParallelEnv``: ``Collector(ParallelEnv(n, make_env), policy, frames_per_batch=k·n)``: the
  envs step in ``n`` worker processes in lock-step, the policy acts in the main process on a
  batch of ``n`` observations;
* ``MultiSyncCollector``: ``n`` worker processes, each with its own env and its own copy of the
  policy, gathered every ``k·n`` frames.

``k`` (``--steps-per-batch``) is the number of decision steps per env in one batch. Steps/s
count decision steps over all envs, measured for ``--seconds`` after one warm-up batch (worker
start-up is not timed). Speed-up is relative to ``serial`` with the same policy, measured in the
same run.

Usage: ``python benchmarks/bench_scaling.py [--quick] [--task crawler-2] [--sizes 1 2 4 8]``.
Main process on one torch thread; no timing is asserted.
"""

from __future__ import annotations

import argparse
import functools
import multiprocessing as mp
import os
import time
from collections.abc import Callable

import torch
from torchrl.collectors import BaseCollector, Collector, MultiSyncCollector
from torchrl.envs import EnvBase, ParallelEnv

from rrcc_torch import GibbsBoltzmannPolicy
from rrcc_torch.trainers.tasks import get_task

POLICIES = ("random", "gibbs")
METHODS = ("serial", "ParallelEnv", "MultiSyncCollector")


def make_env(task_name: str, seed: int) -> EnvBase:
    """Module level, so that worker processes can unpickle it."""
    torch.set_num_threads(1)
    return get_task(task_name).env(seed)


def make_gibbs(task_name: str, seed: int) -> GibbsBoltzmannPolicy:
    """The paper's actor for ``task_name``, built from one env's specs (then closed)."""
    task = get_task(task_name)
    env = task.env(seed)
    try:
        return GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec,
                                               cells=task.cells, seed=seed)
    finally:
        env.close()


def build(method: str, policy: str, task_name: str, n: int, k: int, seed: int
          ) -> tuple[BaseCollector, Callable[[], None]]:
    """A collector running ``n`` envs; returns it and a function closing what it opened."""
    frames = k * n
    envs = [functools.partial(make_env, task_name, seed + i) for i in range(n)]
    if method == "serial":
        env = envs[0]()
        pol = make_gibbs(task_name, seed) if policy == "gibbs" else None
        col = Collector(env, pol, frames_per_batch=frames, total_frames=-1,
                        auto_register_policy_transforms=False)
        return col, env.close
    if method == "ParallelEnv":
        penv = ParallelEnv(n, envs)
        pol = make_gibbs(task_name, seed) if policy == "gibbs" else None
        col = Collector(penv, pol, frames_per_batch=frames, total_frames=-1,
                        auto_register_policy_transforms=False)

        def close() -> None:
            if not penv.is_closed:
                penv.close()

        return col, close
    if method == "MultiSyncCollector":
        factory = functools.partial(make_gibbs, task_name, seed) if policy == "gibbs" else None
        col = MultiSyncCollector(envs, policy_factory=factory, frames_per_batch=frames,
                                 total_frames=-1, auto_register_policy_transforms=False)
        return col, lambda: None
    raise ValueError(method)


def measure(method: str, policy: str, task_name: str, n: int, k: int, seconds: float,
            seed: int) -> tuple[float, float]:
    """(steps/s over all envs, seconds spent starting the workers and warming up)."""
    t_start = time.perf_counter()
    col, close = build(method, policy, task_name, n, k, seed)
    it = iter(col)
    next(it)  # warm-up batch (numba caches, worker start)
    setup = time.perf_counter() - t_start
    frames = 0
    t0 = time.perf_counter()
    while True:
        batch = next(it)
        frames += batch.numel()
        elapsed = time.perf_counter() - t0
        if elapsed >= seconds:
            break
    col.shutdown()
    close()
    return frames / elapsed, setup


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="short runs, sizes 1 and 2")
    ap.add_argument("--task", default="crawler-2")
    ap.add_argument("--sizes", nargs="+", type=int, default=None)
    ap.add_argument("--policies", nargs="+", default=list(POLICIES), choices=POLICIES)
    ap.add_argument("--methods", nargs="+", default=list(METHODS[1:]), choices=METHODS[1:])
    ap.add_argument("--steps-per-batch", type=int, default=8)
    ap.add_argument("--seconds", type=float, default=None, help="timed seconds per config")
    ap.add_argument("--start-method", default="fork", choices=("fork", "spawn", "forkserver"),
                    help="worker start method (fork: start-up in well under a second)")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    mp.set_start_method(args.start_method, force=True)
    sizes = args.sizes or ([1, 2] if args.quick else [1, 2, 4, 8])
    seconds = args.seconds or (1.0 if args.quick else 4.0)
    k = args.steps_per_batch
    torch.set_num_threads(1)

    print(f"Task {args.task}, {k} steps per env per batch, {seconds:g} s timed per config; "
          f"os.cpu_count() = {os.cpu_count()}, workers start by {args.start_method!r}.\n")
    print("| policy | method | envs | steps/s | speed-up vs serial | start-up s |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    for policy in args.policies:
        base, setup = measure("serial", policy, args.task, 1, k, seconds, args.seed)
        print(f"| {policy} | serial | 1 | {base:,.0f} | 1.00 | {setup:.1f} |", flush=True)
        for method in args.methods:
            for n in sizes:
                rate, setup = measure(method, policy, args.task, n, k, seconds, args.seed)
                print(f"| {policy} | {method} | {n} | {rate:,.0f} | {rate / base:.2f} | "
                      f"{setup:.1f} |", flush=True)


if __name__ == "__main__":
    main()
