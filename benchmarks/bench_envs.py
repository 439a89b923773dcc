"""Decision steps per second of the PyBullet envs under a uniform random policy (issue 3).

Usage: ``python benchmarks/bench_envs.py [--steps N] [--batch N ...] [--arm-costs]``. Runs on
one core (torch threads = 1). For each variant it prints: decision steps/s through the TorchRL
env (``step_and_maybe_reset`` with ``action_spec.rand()``), decision steps/s of the bare
PyBullet core (numpy actions, no TensorDicts), mean substeps per decision step, and the mean
reward.

``--batch N1 N2 ...`` adds the arms as ``ArmBatchEnv`` (``N`` arms per TorchRL step), decision
steps/s counted over all arms. ``--arm-costs`` adds what one collision-checked substep of the
8-link arm costs in PyBullet (setting the pose; ``performCollisionDetection`` +
``getContactPoints``; ``getClosestPoints`` against the obstacle ring, what conservative
advancement would need) and the decision steps/s that the substep count alone allows.
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np
import torch

from rrcc_torch.envs import ArmBatchEnv, ArmEnv, CrawlerEnv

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


def bench_batch(links: int, num_envs: int, decisions: int) -> tuple[float, float]:
    """Decision steps/s over all arms of an ``ArmBatchEnv``, and its mean substeps."""
    env = ArmBatchEnv(links=links, num_envs=num_envs, seed=0)
    td = env.reset()
    for _ in range(10):  # warm-up
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)
    steps = max(20, decisions // num_envs)
    sub = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        td["action"] = env.action_spec.rand()
        out, td = env.step_and_maybe_reset(td)
        sub += int(out["next", "info", "substeps"].sum())
    dt = time.perf_counter() - t0
    env.close()
    return steps * num_envs / dt, sub / (steps * num_envs)


def per_call_us(fn, n: int = 2000) -> float:
    fn()
    t0 = time.perf_counter()
    for _ in range(n):
        fn()
    return (time.perf_counter() - t0) / n * 1e6


def arm_costs(links: int = 8, steps: int = 1000) -> None:
    """Per-call costs at the poses a random policy's substeps visit, and the floor they set."""
    import pybullet as p

    env = ArmEnv(links=links, seed=0)
    sim, cid = env.sim, env.sim.client.id
    rng = np.random.default_rng(0)
    poses: list[list[list[float]]] = []
    while len(poses) < 500:  # the substep poses of random decision steps
        q0 = sim.q.copy()
        _, info = sim.step(rng.uniform(sim.low, sim.high))
        n = info.substeps
        poses += (q0 + np.outer(np.arange(1, n + 1), (sim.q - q0) / n))[:, :, None].tolist()
        if info.terminated:
            sim.reset()
    substeps = 0
    t0 = time.perf_counter()
    for _ in range(steps):
        _, info = sim.step(rng.uniform(sim.low, sim.high))
        substeps += info.substeps
        if info.terminated:
            sim.reset()
    core_us = (time.perf_counter() - t0) / steps * 1e6
    per_decision = substeps / steps
    cycle = iter(poses * 100)

    def set_pose() -> None:
        p.resetJointStatesMultiDof(sim.arm, sim.joints, next(cycle), physicsClientId=cid)

    def set_and_contacts() -> None:
        set_pose()
        sim._contacts()

    n_calls = min(2000, len(poses) * 100 - 1)
    set_us = per_call_us(set_pose, n_calls)
    both_us = per_call_us(set_and_contacts, n_calls)
    closest_us = per_call_us(
        lambda: p.getClosestPoints(sim.arm, sim.obstacles, 2.0, physicsClientId=cid), n=200)
    sizing_us = per_call_us(lambda: sim.substeps_for(rng.uniform(sim.low, sim.high)))
    env.close()
    floor = per_decision * both_us + sizing_us
    print()
    print(f"| {links}-link arm, at the poses a random policy visits | µs |")
    print("| --- | ---: |")
    print(f"| set the pose (resetJointStatesMultiDof) | {set_us:.1f} |")
    print(f"| set the pose + performCollisionDetection + getContactPoints | {both_us:.1f} |")
    print(f"| getClosestPoints(arm, obstacle ring) | {closest_us:.1f} |")
    print(f"| substep sizing (once per decision) | {sizing_us:.1f} |")
    print(f"| substeps per decision (random policy) | {per_decision:.1f} |")
    print(f"| PyBullet floor per decision | {floor:.0f} (= {1e6 / floor:,.0f} decision steps/s)"
          " |")
    print(f"| bare core per decision (all of `ArmSim.step`) | {core_us:.0f} "
          f"(= {1e6 / core_us:,.0f} decision steps/s) |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--arm-costs", action="store_true", help="the 8-link arm's substep costs")
    ap.add_argument("--batch", type=int, nargs="*", default=[], help="ArmBatchEnv sizes")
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
    if args.batch:
        print()
        print("| variant | arms per TorchRL step | decision steps/s (all arms) "
              "| substeps/decision |")
        print("| --- | ---: | ---: | ---: |")
        for links in (4, 8):
            for n in args.batch:
                rate, sub = bench_batch(links, n, args.steps)
                print(f"| ArmBatchEnv, {links} links | {n} | {rate:,.0f} | {sub:.1f} |")
    if args.arm_costs:
        arm_costs()


if __name__ == "__main__":
    main()
