"""Decision steps per second of the PyBullet envs under a uniform random policy (issue 3).

Usage: ``python benchmarks/bench_envs.py [--steps N]``.  Runs on one core (torch threads = 1).
For each variant it prints: decision steps/s through the TorchRL env (``step_and_maybe_reset``
with ``action_spec.rand()``), decision steps/s of the bare PyBullet core (numpy actions, no
TensorDicts), mean substeps per decision step, and the mean reward.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from rrcc_torch.envs import ArmEnv, CrawlerEnv

VARIANTS = [("crawler", 1), ("crawler", 2), ("crawler", 3), ("crawler", 4), ("arm", 4), ("arm", 8)]


def bench_env(kind: str, n: int, steps: int) -> tuple[float, float, float]:
    env = CrawlerEnv(legs=n, seed=0) if kind == "crawler" else ArmEnv(links=n, seed=0)
    td = env.reset()
    for _ in range(50):  # warm-up
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)
    sub = 0
    rew = 0.0
    t0 = time.perf_counter()
    for _ in range(steps):
        td["action"] = env.action_spec.rand()
        out, td = env.step_and_maybe_reset(td)
        sub += int(out["next", "info", "substeps"])
        rew += float(out["next", "reward"])
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt, sub / steps, rew / steps


def bench_core(kind: str, n: int, steps: int) -> float:
    env = CrawlerEnv(legs=n) if kind == "crawler" else ArmEnv(links=n)
    sim = env.sim
    rng = np.random.default_rng(0)
    acts = rng.uniform(sim.low, sim.high, size=(steps, sim.low.size))
    t0 = time.perf_counter()
    for a in acts:
        _, info = sim.step(a)
        if info.terminated:
            sim.reset()
    dt = time.perf_counter() - t0
    env.close()
    return steps / dt


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    print("| variant | env steps/s | core steps/s | substeps/decision | mean reward |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for kind, n in VARIANTS:
        rate, sub, rew = bench_env(kind, n, args.steps)
        core = bench_core(kind, n, args.steps)
        name = f"crawler, {n} leg{'s' if n > 1 else ''}" if kind == "crawler" else f"arm, {n} links"
        print(f"| {name} | {rate:,.0f} | {core:,.0f} | {sub:.1f} | {rew:+.4f} |")


if __name__ == "__main__":
    main()
