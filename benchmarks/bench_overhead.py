"""Agent overhead: training decision steps/s against the env's own steps/s.

For each task (default crawler-4 and arm-8) this builds, in one process, a TorchRL
one-frame ``Collector`` (``rrcc_torch.trainers.online.online_collector``, the trainer's) for

* the env under TorchRL's ``RandomPolicy`` (the env's own speed through the collector; once
  more through a default ``Collector``, to show what the trainer's collector options save), and
* the env under the paper's agent (NGAC and Q-learning), with one in-place update per decision
  step (``loss.step``) and the trainer's per-step bookkeeping, exactly as
  :func:`rrcc_torch.trainers.train` does,

and runs them **interleaved** in blocks (random, NGAC, Q-learning, random, ...), so a machine
whose load changes during the run slows all variants alike. The ratio is training steps/s divided
by random steps/s. ``train()`` itself is also timed once per algorithm as a cross-check.

A second, manual loop (no collector) times each part of a step with ``time.perf_counter``: the
policy's forward (coding + Gibbs sampling), ``env.step_and_maybe_reset`` and the update. The
collector's own cost is what the collector loop takes beyond those parts.

``--profile`` adds a cProfile of the training loop (top functions by own time).

Usage: ``python benchmarks/bench_overhead.py [--quick] [--tasks crawler-4 arm-8] [--profile]``.
Runs on one thread (``torch.set_num_threads(1)``); no timing is asserted.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field

import torch
from tensordict import TensorDictBase
from torchrl.collectors import Collector, RandomPolicy

from rrcc_torch.trainers import train
from rrcc_torch.trainers.online import make_agent, online_collector
from rrcc_torch.trainers.tasks import get_task

ALGOS = ("ngac", "qlearning")
ALPHA_P = 0.001  # the trainer's default actor step


@dataclass
class Variant:
    """One collector loop: ``step`` runs one decision step (and the update, if any)."""

    name: str
    step: Callable[[], int]  # returns the substeps the env took
    close: Callable[[], None]
    seconds: float = 0.0
    steps: int = 0
    substeps: int = 0

    def run(self, n: int) -> None:
        t0 = time.perf_counter()
        sub = 0
        for _ in range(n):
            sub += self.step()
        self.seconds += time.perf_counter() - t0
        self.steps += n
        self.substeps += sub

    @property
    def rate(self) -> float:
        return self.steps / self.seconds


def _substeps(batch: TensorDictBase) -> int:
    return int(batch["next", "info", "substeps"].sum())


def random_variant(task_name: str, seed: int, plain: bool = False) -> Variant:
    """Random actions through the trainer's collector, or (``plain``) a default ``Collector``."""
    env = get_task(task_name).env(seed)
    collector = (Collector(env, RandomPolicy(env.action_spec), frames_per_batch=1,
                           total_frames=-1, auto_register_policy_transforms=False)
                 if plain else online_collector(env, RandomPolicy(env.action_spec)))
    it: Iterator[TensorDictBase] = iter(collector)

    def step() -> int:
        return _substeps(next(it))

    def close() -> None:
        collector.shutdown()
        env.close()

    return Variant("random, default Collector" if plain else "random", step, close)


def train_variant(task_name: str, algo: str, seed: int) -> Variant:
    """The trainer's loop body: collector batch, ``loss.step``, bookkeeping (online.py)."""
    task = get_task(task_name)
    torch.manual_seed(seed)
    env = task.env(seed)
    policy, loss = make_agent(task, algo, env, seed)
    collector = online_collector(env, policy)
    it: Iterator[TensorDictBase] = iter(collector)
    ngac = algo == "ngac"
    totals = {"reward": 0.0, "td": 0.0}

    def step() -> int:
        batch = next(it)
        stats = loss.step(batch, ALPHA_P) if ngac else loss.step(batch)
        batch["action_cells"].reshape(-1)  # the trainer records the cells taken
        totals["reward"] += float(batch["next", "reward"].sum())
        totals["td"] += float(stats["td_error"])
        return _substeps(batch)

    def close() -> None:
        collector.shutdown()
        env.close()

    return Variant(algo, step, close)


@dataclass
class Breakdown:
    """Mean milliseconds per decision step of each part of a manual (collector-free) loop."""

    policy: list[float] = field(default_factory=list)
    env: list[float] = field(default_factory=list)
    update: list[float] = field(default_factory=list)
    random_env: list[float] = field(default_factory=list)

    @staticmethod
    def ms(values: list[float]) -> float:
        return 1000.0 * sum(values) / max(1, len(values))


def breakdown(task_name: str, algo: str, steps: int, seed: int) -> Breakdown:
    """Time policy forward, env step and update separately, plus random-action env steps."""
    task = get_task(task_name)
    torch.manual_seed(seed)
    env = task.env(seed)
    rand_env = task.env(seed)
    policy, loss = make_agent(task, algo, env, seed)
    ngac = algo == "ngac"
    out = Breakdown()
    td = env.reset()
    rtd = rand_env.reset()
    clock = time.perf_counter
    with torch.no_grad():  # as inside a collector's rollout
        for i in range(steps + 20):  # the first 20 steps warm up and are not recorded
            t0 = clock()
            policy(td)
            t1 = clock()
            full, td = env.step_and_maybe_reset(td)
            t2 = clock()
            loss.step(full, ALPHA_P) if ngac else loss.step(full)
            t3 = clock()
            rtd["action"] = rand_env.action_spec.rand()
            _, rtd = rand_env.step_and_maybe_reset(rtd)
            t4 = clock()
            if i >= 20:
                out.policy.append(t1 - t0)
                out.env.append(t2 - t1)
                out.update.append(t3 - t2)
                out.random_env.append(t4 - t3)
    env.close()
    rand_env.close()
    return out


def trainer_rate(task_name: str, algo: str, steps: int, seed: int) -> float:
    """Steps/s of ``rrcc_torch.trainers.train`` itself (no output dir), as a cross-check."""
    result = train(task=task_name, algo=algo, steps=steps, seed=seed, window=steps,
                   checkpoint_every=steps)
    return steps / result.seconds


GROUPS = ("physics (pybullet)", "numba kernels", "torch ops", "tensordict", "torchrl",
          "rrcc_torch (Python)", "envs (Python)", "other")


def _group(filename: str, func: str) -> str:
    if "pybullet" in func:
        return GROUPS[0]
    if filename.endswith("_kernels.py"):
        return GROUPS[1]
    if "torch._C" in func or "built-in method torch" in func or "/torch/" in filename:
        return GROUPS[2]
    if "/tensordict/" in filename:
        return GROUPS[3]
    if "/torchrl/" in filename:
        return GROUPS[4]
    if "/rrcc_torch/" in filename and "/envs/" not in filename:
        return GROUPS[5]
    if "/envs/" in filename:
        return GROUPS[6]
    return GROUPS[7]


# (file, function) whose cumulative time per step the profile reports
HOT = (("policy.py", "forward"), ("gibbs.py", "_scan"), ("coding.py", "forward"),
       ("ngac.py", "step"), ("qlearning.py", "step"), ("_td_loss.py", "transition"),
       ("_td_loss.py", "outer_update"), ("qlearning.py", "max_next_value"),
       ("_base.py", "_step"), ("common.py", "step"))


def profile_training(task_name: str, algo: str, steps: int, seed: int, top: int
                     ) -> tuple[dict[str, float], float, dict[str, float], str]:
    """cProfile of the collector training loop: own time per group (share), calls per step,
    cumulative ms per step of the ``HOT`` functions, and the top functions by own time."""
    variant = train_variant(task_name, algo, seed)
    variant.run(20)
    prof = cProfile.Profile()
    prof.enable()
    variant.run(steps)
    prof.disable()
    variant.close()
    stats = pstats.Stats(prof)
    shares = dict.fromkeys(GROUPS, 0.0)
    hot = {f"{f}:{fn}": 0.0 for f, fn in HOT}
    calls = 0
    for (filename, _line, func), (_cc, nc, tt, ct, _callers) in stats.stats.items():  # type: ignore[attr-defined]
        shares[_group(filename, func)] += tt
        calls += nc
        key = f"{filename.rsplit('/', 1)[-1]}:{func}"
        if key in hot and (key != "common.py:step" or "/torchrl/envs/" in filename):
            hot[key] += 1000.0 * ct / steps
    total = sum(shares.values())
    shares = {k: v / total for k, v in shares.items()}
    buf = io.StringIO()
    pstats.Stats(prof, stream=buf).strip_dirs().sort_stats("tottime").print_stats(top)
    return shares, calls / steps, hot, buf.getvalue()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few steps (a smoke test)")
    ap.add_argument("--tasks", nargs="+", default=["crawler-4", "arm-8"])
    ap.add_argument("--algos", nargs="+", default=list(ALGOS), choices=ALGOS)
    ap.add_argument("--block", type=int, default=None, help="steps per interleaved block")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds")
    ap.add_argument("--breakdown-steps", type=int, default=None)
    ap.add_argument("--no-trainer", action="store_true", help="skip the train() cross-check")
    ap.add_argument("--profile", action="store_true", help="cProfile the training loops")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    block = args.block or (30 if args.quick else 250)
    rounds = args.rounds or (2 if args.quick else 3)
    n_break = args.breakdown_steps or (30 if args.quick else 200)
    torch.set_num_threads(1)

    print(f"Interleaved collector loops: {rounds} rounds x {block} steps per variant "
          f"(after 20 warm-up steps each); one thread.\n")
    print("| task | loop | steps/s | ratio to random | substeps/step | train() steps/s |")
    print("| --- | --- | ---: | ---: | ---: | ---: |")
    rates: dict[tuple[str, str], float] = {}
    for task_name in args.tasks:
        variants = [random_variant(task_name, args.seed)]
        variants += [train_variant(task_name, a, args.seed) for a in args.algos]
        variants.append(random_variant(task_name, args.seed, plain=True))
        for v in variants:
            v.run(20)
            v.seconds = 0.0
            v.steps = v.substeps = 0
        for _ in range(rounds):
            for v in variants:
                v.run(block)
        base = variants[0].rate
        for v in variants:
            v.close()
            rates[task_name, v.name] = v.rate  # the ratio's base: "random", first
            cross = "" if v.name not in ALGOS or args.no_trainer else \
                f"{trainer_rate(task_name, v.name, block, args.seed):,.0f}"
            ratio = v.rate / base
            print(f"| {task_name} | {v.name} | {v.rate:,.0f} | {ratio:.2f} | "
                  f"{v.substeps / v.steps:.1f} | {cross} |")

    print(f"\nPer-step breakdown, manual loop without a collector ({n_break} steps), ms:\n")
    print("| task | algo | policy forward | env step | update | sum | random-action env step "
          "| collector loop | collector overhead |")
    print("| --- | --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for task_name in args.tasks:
        for algo in args.algos:
            b = breakdown(task_name, algo, n_break, args.seed)
            parts = b.ms(b.policy) + b.ms(b.env) + b.ms(b.update)
            loop_ms = 1000.0 / rates[task_name, algo]
            print(f"| {task_name} | {algo} | {b.ms(b.policy):.2f} | {b.ms(b.env):.2f} | "
                  f"{b.ms(b.update):.2f} | {parts:.2f} | {b.ms(b.random_env):.2f} | "
                  f"{loop_ms:.2f} | {loop_ms - parts:.2f} |")

    if args.profile:
        profiles = {(t, a): profile_training(t, a, n_break, args.seed, 15)
                    for t in args.tasks for a in args.algos}
        print(f"\ncProfile of the collector training loop ({n_break} steps): share of own "
              "time per group (cProfile's per-call cost inflates the Python-heavy groups)\n")
        print("| task | algo | Python calls/step | " + " | ".join(GROUPS) + " |")
        print("| --- | --- | ---: | " + " | ".join("---:" for _ in GROUPS) + " |")
        for (t, a), (shares, calls, _hot, _text) in profiles.items():
            cells = " | ".join(f"{100 * shares[g]:.0f} %" for g in GROUPS)
            print(f"| {t} | {a} | {calls:,.0f} | {cells} |")
        names = [f"{f}:{fn}" for f, fn in HOT]
        print("\nCumulative ms per step under cProfile (inflated by the profiler; compare within "
              "a row)\n")
        print("| task | algo | " + " | ".join(f"`{n}`" for n in names) + " |")
        print("| --- | --- | " + " | ".join("---:" for _ in names) + " |")
        for (t, a), (_shares, _calls, hot, _text) in profiles.items():
            print(f"| {t} | {a} | " + " | ".join(f"{hot[n]:.2f}" for n in names) + " |")
        for (t, a), (_shares, _calls, _hot, text) in profiles.items():
            print(f"\ncProfile, {t} {a}: top 15 functions by own time\n\n```")
            print(text.strip())
            print("```")

if __name__ == "__main__":
    main()
