"""Decision steps per second of the PyBullet envs under a uniform random policy.

Usage: ``python benchmarks/bench_envs.py [--steps N] [--batch N ...] [--arm-costs]
[--against REV] [--shared-world N ...] [--torchrl-floor N ...] [--only-extras]``.
Runs on one core (torch threads = 1). For each variant it prints: decision
steps/s through the TorchRL env (``step_and_maybe_reset`` with ``action_spec.rand()``),
decision steps/s of the bare PyBullet core (numpy actions, no TensorDicts), mean substeps per
decision step, and the mean reward.

``--batch N1 N2 ...`` adds the arms as ``ArmBatchEnv`` (``N`` arms per TorchRL step), decision
steps/s counted over all arms. ``--arm-costs`` adds what one collision-checked substep of the
8-link arm costs in PyBullet (setting the pose; ``performCollisionDetection`` +
``getContactPoints``; ``getClosestPoints`` against the obstacle ring, what conservative
advancement would need) and the decision steps/s that the substep count alone allows.
``--against REV`` checks the arm core against ``envs/arm.py`` as it was at git revision ``REV``
(loaded beside the current module): identical trajectories (random targets with noisy resets,
4 and 8 links), then decision steps/s of the bare 8-link core and of ``ArmBatchEnv`` with 64
arms, old and current in alternating rounds, so a change in the machine's load hits both.
``--shared-world N1 N2 ...`` measures the alternative to ``ArmBatchEnv``'s one PyBullet world
per arm: ``N`` 8-link arms in one world around one obstacle ring (collision filters keep the
arms from touching each other), one ``performCollisionDetection`` per substep for all of them;
it prints the cost per arm-substep of setting the poses and of the whole substep, and checks
that every arm's contacts agree with a lone ``ArmSim``'s at the same poses.
``--torchrl-floor N1 N2 ...`` measures what TorchRL's step machinery alone allows: the same
``step_and_maybe_reset`` loop on the 8-link ``ArmEnv`` and on ``ArmBatchEnv`` with ``N`` arms,
each beside a twin env with the same specs whose ``_step`` costs nothing (it returns a copy of a
prebuilt output), in alternating rounds; decision steps/s counted over all arms.
"""

from __future__ import annotations

import argparse
import importlib.util
import os
import subprocess
import sys
import tempfile
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import torch
from tensordict import TensorDictBase
from torchrl.envs import EnvBase

from rrcc_torch.envs import ArmBatchEnv, ArmEnv, CrawlerEnv, arm_batch
from rrcc_torch.envs import arm as arm_module
from rrcc_torch.envs.crawler import CrawlerSim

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


def core_rate(sim_cls: type, n: int, steps: int) -> float:
    """Decision steps/s of a bare PyBullet core ``sim_cls(n)`` (numpy actions, uniform random
    targets, a reset after each goal)."""
    sim = sim_cls(n)
    acts = np.random.default_rng(0).uniform(sim.low, sim.high, size=(steps, sim.low.size))
    t0 = time.perf_counter()
    for a in acts:
        if sim.step(a)[1].terminated:
            sim.reset()
    dt = time.perf_counter() - t0
    sim.close()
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


class ZeroCostTwin(EnvBase):
    """An env with ``env``'s specs whose reset and step return copies of a prebuilt output: what
    a TorchRL step costs when the simulation costs nothing."""

    def __init__(self, env: EnvBase) -> None:
        super().__init__(device=env.device, batch_size=env.batch_size)
        self.observation_spec = env.observation_spec.clone()
        self.action_spec = env.action_spec.clone()
        self.reward_spec = env.reward_spec.clone()
        self.done_spec = env.done_spec.clone()
        self._out = self.full_observation_spec.zero().update(self.full_done_spec.zero())
        self._out["reward"] = self.full_reward_spec.zero()["reward"]

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        return self._out.exclude("reward").clone()

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self._out.clone()

    def _set_seed(self, seed: int | None) -> None:
        pass


def loop_rate(env: EnvBase, decisions: int) -> float:
    """Decision steps/s (over all of ``env``'s arms) of a ``step_and_maybe_reset`` loop with
    ``action_spec.rand()``."""
    td = env.reset()
    for _ in range(10):  # warm-up
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)
    arms = max(1, env.batch_size.numel())
    steps = max(20, decisions // arms)
    t0 = time.perf_counter()
    for _ in range(steps):
        td["action"] = env.action_spec.rand()
        _, td = env.step_and_maybe_reset(td)
    return steps * arms / (time.perf_counter() - t0)


def torchrl_floor(sizes: list[int], decisions: int, links: int = 8, rounds: int = 4) -> None:
    """The real arm env beside its zero-cost twin, per batch size, in alternating rounds."""
    envs = [("ArmEnv", ArmEnv(links=links, seed=0))]
    envs += [(f"ArmBatchEnv × {n}", ArmBatchEnv(links=links, num_envs=n, seed=0))
             for n in sizes]
    rates: dict[str, tuple[list[float], list[float]]] = {name: ([], []) for name, _ in envs}
    twins = {name: ZeroCostTwin(env) for name, env in envs}
    for _ in range(rounds):
        for name, env in envs:
            rates[name][0].append(loop_rate(env, decisions))
            rates[name][1].append(loop_rate(twins[name], decisions))
    print()
    print(f"| {links}-link arm, decision steps/s | real env (median; range) "
          "| same specs, zero-cost step (median; range) |")
    print("| --- | ---: | ---: |")
    for name, env in envs:
        real, zero = rates[name]
        print(f"| {name} | {np.median(real):,.0f} ({min(real):,.0f}–{max(real):,.0f}) "
              f"| {np.median(zero):,.0f} ({min(zero):,.0f}–{max(zero):,.0f}) |")
        env.close()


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


class SharedWorld:
    """``n`` arms in one PyBullet world around one obstacle ring (``--shared-world``)."""

    def __init__(self, n: int, links: int) -> None:
        import pybullet as p

        from rrcc_torch.envs._bullet import urdf_path
        from rrcc_torch.envs.arm import ArmSim

        self.sim = sim = ArmSim(links)
        self.cid = cid = sim.client.id
        self.arms = [sim.arm] + [p.loadURDF(urdf_path("arm", links), useFixedBase=True,
                                            physicsClientId=cid) for _ in range(n - 1)]
        for body in (sim.obstacles, sim.goal):  # group 2 meets group 1 (the arms) only
            p.setCollisionFilterGroupMask(body, -1, 2, 1, physicsClientId=cid)
        for arm in self.arms:
            for link in range(-1, links + 1):
                p.setCollisionFilterGroupMask(arm, link, 1, 2, physicsClientId=cid)
        self.owner = {arm: i for i, arm in enumerate(self.arms)}

    def set_poses(self, poses: list[list[list[float]]]) -> None:
        import pybullet as p

        for arm, pose in zip(self.arms, poses, strict=True):
            p.resetJointStatesMultiDof(arm, self.sim.joints, pose, physicsClientId=self.cid)

    def substep(self, poses: list[list[list[float]]]) -> list[tuple[bool, bool]]:
        """(hit an obstacle, tip on the goal) of every arm after one collision check."""
        import pybullet as p

        self.set_poses(poses)
        p.performCollisionDetection(physicsClientId=self.cid)
        flags = [[False, False] for _ in self.arms]
        for c in p.getContactPoints(physicsClientId=self.cid):
            a, b, link_a = c[1], c[2], c[3]
            if a not in self.owner:  # put the arm first
                a, b, link_a = b, a, c[4]
            if a in self.owner and b == self.sim.obstacles:
                flags[self.owner[a]][0] = True
            elif a in self.owner and b == self.sim.goal and link_a == self.sim.tip_link:
                flags[self.owner[a]][1] = True
        return [(hit, goal) for hit, goal in flags]


def shared_world(sizes: list[int], links: int = 8, rounds: int = 100) -> None:
    """Cost per arm-substep with ``N`` arms in one PyBullet world, against one world per arm."""
    from rrcc_torch.envs.arm import ArmSim

    lone = ArmSim(links)
    rng = np.random.default_rng(0)
    print()
    print(f"| {links}-link arms in one PyBullet world | set poses, µs per arm | whole substep, "
          "µs per arm | contacts differing from a lone arm's |")
    print("| ---: | ---: | ---: | ---: |")
    for n in sizes:
        world = SharedWorld(n, links)
        poses = rng.uniform(lone.low, lone.high, size=(rounds, n, links)) * 0.6
        lists = [pose[:, :, None].tolist() for pose in poses]
        t0 = time.perf_counter()
        for pose in lists:
            world.set_poses(pose)
        set_us = (time.perf_counter() - t0) / (rounds * n) * 1e6
        t0 = time.perf_counter()
        for pose in lists:
            world.substep(pose)
        step_us = (time.perf_counter() - t0) / (rounds * n) * 1e6
        checked = min(rounds, 10)
        differ = 0
        for r in range(checked):
            for i, flags in enumerate(world.substep(lists[r])):
                lone._set(poses[r, i])
                differ += flags != lone._contacts()
        world.sim.close()
        print(f"| {n} | {set_us:.1f} | {step_us:.1f} | {differ} of {checked * n} |")
    lone.close()


def arm_sim_at(rev: str) -> type:
    """``ArmSim`` of ``envs/arm.py`` at git revision ``rev``, imported beside the current one
    (its relative imports resolve in ``rrcc_torch.envs``; it takes the current ``ArmLayout``)."""
    root = Path(__file__).resolve().parents[1]
    text = subprocess.run(["git", "show", f"{rev}:envs/arm.py"], cwd=root, check=True,
                          capture_output=True, text=True).stdout
    path = Path(tempfile.mkdtemp()) / "arm.py"
    path.write_text(text)
    spec = importlib.util.spec_from_file_location("rrcc_torch.envs._arm_at_rev", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[spec.name] = module  # dataclasses look their module up there
    spec.loader.exec_module(module)
    module.ArmLayout = arm_module.ArmLayout  # so that check_layout accepts the batch env's layout
    return module.ArmSim


@contextmanager
def batch_sim(sim_cls: type):
    """``ArmBatchEnv`` building its arms from ``sim_cls`` inside the block."""
    current = arm_batch.ArmSim
    arm_batch.ArmSim = sim_cls
    try:
        yield
    finally:
        arm_batch.ArmSim = current


def trajectory(sim_cls: type, links: int, steps: int, seed: int) -> list[tuple]:
    """Joint angles, reward and step info after each of ``steps`` random (partly clipped)
    targets, with a noisy reset every 97 steps and after each goal."""
    sim = sim_cls(links)
    rng = np.random.default_rng(seed)
    out = []
    for i in range(steps):
        reward, info = sim.step(np.clip(rng.uniform(1.2 * sim.low, 1.2 * sim.high),
                                        sim.low, sim.high))
        out.append((sim.q.tolist(), reward, info.substeps, info.event, info.terminated))
        if info.terminated or i % 97 == 0:
            sim.reset_noisy(rng, 0.5)
    sim.close()
    return out


def against(rev: str, steps: int, rounds: int = 4) -> None:
    """The arm core against its version at ``rev``: same trajectories, then speed."""
    old = arm_sim_at(rev)
    print()
    print(f"| arm core at {rev} vs now | links | steps | steps that differ |")
    print("| --- | ---: | ---: | ---: |")
    for links in (4, 8):
        for seed in range(2):
            a = trajectory(old, links, 1000, seed)
            b = trajectory(arm_module.ArmSim, links, 1000, seed)
            differ = sum(x != y for x, y in zip(a, b, strict=True))
            print(f"| seed {seed} | {links} | 1000 | {differ} |")
    rates: dict[str, list[float]] = {}
    for _ in range(rounds):
        for name, sim_cls in ((rev, old), ("now", arm_module.ArmSim)):
            rates.setdefault(f"core|{name}", []).append(core_rate(sim_cls, 8, steps))
            with batch_sim(sim_cls):
                rates.setdefault(f"batch|{name}", []).append(bench_batch(8, 64, steps)[0])
    print()
    print(f"| 8-link arm, decision steps/s | at {rev} ({rounds} rounds) | now | median ratio |")
    print("| --- | --- | --- | ---: |")
    for kind, label in (("core", "bare core"), ("batch", "ArmBatchEnv, 64 arms")):
        was, now = rates[f"{kind}|{rev}"], rates[f"{kind}|now"]
        ratio = float(np.median(now) / np.median(was))
        print(f"| {label} | {', '.join(f'{x:,.0f}' for x in was)} | "
              f"{', '.join(f'{x:,.0f}' for x in now)} | {ratio:.2f} |")


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--steps", type=int, default=3000)
    ap.add_argument("--arm-costs", action="store_true", help="the 8-link arm's substep costs")
    ap.add_argument("--batch", type=int, nargs="*", default=[], help="ArmBatchEnv sizes")
    ap.add_argument("--against", metavar="REV",
                    help="compare the arm core with envs/arm.py at this git revision")
    ap.add_argument("--shared-world", type=int, nargs="*", default=[],
                    help="arms per PyBullet world to measure (8 links)")
    ap.add_argument("--torchrl-floor", type=int, nargs="*", default=None, metavar="N",
                    help="the 8-link ArmEnv and ArmBatchEnv of N arms beside zero-cost twins")
    ap.add_argument("--only-extras", action="store_true",
                    help="skip the per-variant table (print only --batch/--arm-costs/...)")
    args = ap.parse_args()
    torch.set_num_threads(1)
    torch.manual_seed(0)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})  # one core
    if not args.only_extras:
        print("| variant | env steps/s | core steps/s | substeps/decision | mean reward |")
        print("| --- | ---: | ---: | ---: | ---: |")
    for kind, n in [] if args.only_extras else VARIANTS:
        rate, sub, rew = bench_env(kind, n, args.steps)
        core = core_rate(CrawlerSim if kind == "crawler" else arm_module.ArmSim, n,
                         args.steps)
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
    if args.shared_world:
        shared_world(args.shared_world)
    if args.torchrl_floor is not None:
        torchrl_floor(args.torchrl_floor, args.steps)
    if args.against:
        against(args.against, args.steps)


if __name__ == "__main__":
    main()
