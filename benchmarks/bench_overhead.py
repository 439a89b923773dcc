"""Agent overhead: training transitions/s against the env's own transitions/s, and the learner's
cost per transition against a bare compiled floor.

For each task (default crawler-4 and arm-8) and each number of envs ``N`` (default 1, 8 and
16: ``Task.envs``, a ``SerialEnv`` of crawlers or one ``ArmBatchEnv``) this builds, in one
process,

* the env under uniformly random actions, stepped as the trainer steps it
  (``action_spec.rand()``; directly, past TorchRL's tensordicts, as the loop steps them:
  the env's own speed; ``_timing.random_steps``), and
* the env under the paper's agent (NGAC and Q-learning) in the trainer's loop
  (:class:`rrcc_torch.trainers.loop.OnlineLoop`: act, step, update on each transition),

and runs them **interleaved** in blocks (random, NGAC, Q-learning, random, ...), so a machine
whose load changes during the run slows all variants alike. The *ratio* is training
transitions/s divided by random transitions/s; the *agent cost* is the difference of their
times per transition (what the learner adds to the env).

The *floor* is a bare compiled loop of what one NGAC transition must compute at these sizes and
nothing else: the ``T_s · T_a`` (state, action) pair updates of Fig. 3 steps 2 and 4 (``Â`` and
``w``), the critic's ``T_s`` weights (step 3), and one Gibbs action (Eq. 8 folded over the
active state features, the Gumbel noise drawn in the loop, ``5 D`` scans of Eq. 9), on
pre-coded states, with the library's own kernels. It leaves out what the learner does besides:
the dense ``θ += α_p w`` of step 5, coding the next state, the env glue.

Usage: ``python benchmarks/bench_overhead.py [--quick] [--tasks crawler-4 arm-8]
[--nums 1 8 16]``. One torch thread; no timing is asserted.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
import torch
from _timing import random_steps  # benchmarks/_timing.py

from rrcc_torch import _kernels
from rrcc_torch.jit import njit
from rrcc_torch.trainers.loop import OnlineLoop
from rrcc_torch.trainers.online import make_agent
from rrcc_torch.trainers.tasks import get_task

ALGOS = ("ngac", "qlearning")
ALPHA_P = 0.001  # the trainer's default actor step
pair_sum, pair_add, energy_weights = _kernels.pair_sum, _kernels.pair_add, _kernels.energy_weights
scan = _kernels.scan


@dataclass
class Variant:
    """One loop: ``step`` takes one step of the env's ``n`` sub-envs (and learns, if training)."""

    name: str
    n: int
    step: Callable[[], None]
    close: Callable[[], None]
    seconds: float = 0.0
    steps: int = 0

    def run(self, count: int) -> None:
        t0 = time.perf_counter()
        for _ in range(count):
            self.step()
        self.seconds += time.perf_counter() - t0
        self.steps += count

    @property
    def rate(self) -> float:
        """Transitions per second."""
        return self.steps * self.n / self.seconds


def random_variant(task_name: str, n: int, seed: int) -> Variant:
    env = get_task(task_name).envs(seed, n)
    return Variant("random", n, random_steps(env), env.close)


def train_variant(task_name: str, algo: str, n: int, seed: int) -> Variant:
    task = get_task(task_name)
    torch.manual_seed(seed)
    env = task.envs(seed, n)
    policy, loss = make_agent(task, algo, env, seed)
    loop = OnlineLoop(env, policy, loss, ALPHA_P)
    loop.start()
    return Variant(algo, n, loop.step, env.close)


@njit
def floor_loop(steps, states, actions, critic, w, theta, lower, upper, inside, sensitive,
               n_cells, sweeps, rate):  # pragma: no cover - compiled
    """``steps`` transitions of the bare NGAC arithmetic on pre-coded ``states [K, T_s]`` and
    ``actions [K, T_a]``: pair sums and updates, critic, one Gibbs action each."""
    k_states, n_s = states.shape
    n_a = actions.shape[1]
    dim = n_cells.shape[0]
    n_max = int(n_cells.max())
    adv = np.empty(1, dtype=np.float64)
    coef = np.empty(1, dtype=np.float64)
    v = np.empty((1, n_a), dtype=theta.dtype)
    c0 = np.empty(1, dtype=theta.dtype)
    cells = np.zeros((1, dim), dtype=np.int64)
    scale = np.ones(1, dtype=theta.dtype)
    noise = np.empty((sweeps, dim, 1, n_max), dtype=np.float32)
    total = 0
    for t in range(steps):
        s = states[t % k_states:t % k_states + 1]
        a = actions[t % k_states:t % k_states + 1]
        pair_sum(s, a, w, adv)  # step 2: Â over the T_s T_a active pairs
        value = 0.0
        for j in range(n_s):  # step 3: V(s) and its update
            value += critic[s[0, j]]
        delta = 1.0 - value / n_s
        for j in range(n_s):
            critic[s[0, j]] += rate * delta
        coef[0] = rate * (delta - adv[0] / (n_s * n_a))
        pair_add(s, a, coef, w)  # step 4: the T_s T_a pairs of w
        energy_weights(s, theta, n_a, float(n_s * n_a), False, v, c0)  # Eq. 8 folded
        for q in range(sweeps):  # the scans' Gumbel noise
            for i in range(dim):
                for c in range(n_max):
                    noise[q, i, 0, c] = -np.log(-np.log(np.random.random() * 0.9999999 + 1e-20))
        for i in range(dim):
            cells[0, i] = np.random.randint(0, n_cells[i])
        scan(cells, v, scale, lower, upper, inside, sensitive, n_cells, noise, sweeps, False)
        total += cells[0, 0]
    return total


def floor_us(task_name: str, seed: int, steps: int) -> float:
    """µs per transition of :func:`floor_loop` at the task's sizes (paper settings)."""
    task = get_task(task_name)
    env = task.env(seed)
    policy, loss = make_agent(task, "ngac", env, seed)
    obs = policy.observation(env.reset()).reshape(1, -1)
    env.close()
    gen = torch.Generator().manual_seed(seed)
    low, high = policy.state_coding.low, policy.state_coding.high
    states = policy.state_coding(low + (high - low) * torch.rand(64, obs.shape[-1],
                                                                 generator=gen))
    cells = policy.gibbs.uniform_cells(64, gen)
    actions = policy.action_coding.indices_from_cells(cells)
    lower, upper, inside, sensitive, n_cells = policy.backend._tables(policy.gibbs)
    args = (states.numpy(), actions.numpy(), loss.critic_weights.detach().numpy().copy(),
            loss.advantage_weights.detach().numpy().copy(), policy.theta.detach().numpy(),
            lower, upper, inside, sensitive, n_cells, policy.sweeps, 0.001)
    floor_loop(10, *args)  # compile
    t0 = time.perf_counter()
    floor_loop(steps, *args)
    return (time.perf_counter() - t0) / steps * 1e6


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help="few steps (a smoke test)")
    ap.add_argument("--tasks", nargs="+", default=["crawler-4", "arm-8"])
    ap.add_argument("--nums", nargs="+", type=int, default=[1, 8, 16])
    ap.add_argument("--transitions", type=int, default=None,
                    help="transitions per variant per interleaved block")
    ap.add_argument("--rounds", type=int, default=None, help="interleaved rounds")
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args()
    per_block = args.transitions or (64 if args.quick else 800)
    rounds = args.rounds or (2 if args.quick else 3)
    torch.set_num_threads(1)

    print(f"Interleaved loops: {rounds} rounds x {per_block} transitions per variant (after a "
          "warm-up block each); one thread.\n")
    print("| task | N | loop | transitions/s | ratio to random | agent µs/transition |")
    print("| --- | ---: | --- | ---: | ---: | ---: |")
    agent: dict[tuple[str, int, str], float] = {}
    for task_name in args.tasks:
        for n in args.nums:
            block = max(1, per_block // n)
            variants = [random_variant(task_name, n, args.seed)]
            variants += [train_variant(task_name, a, n, args.seed) for a in ALGOS]
            for v in variants:
                v.run(max(2, block // 4))
                v.seconds, v.steps = 0.0, 0
            for _ in range(rounds):
                for v in variants:
                    v.run(block)
            base = variants[0].rate
            for v in variants:
                v.close()
                cost = (1.0 / v.rate - 1.0 / base) * 1e6
                agent[task_name, n, v.name] = cost
                extra = "" if v.name == "random" else f"{cost:,.0f}"
                print(f"| {task_name} | {n} | {v.name} | {v.rate:,.0f} | {v.rate / base:.2f} | "
                      f"{extra} |")

    steps = 200 if args.quick else 3000
    print(f"\nThe floor: a bare compiled loop of the NGAC arithmetic ({steps} transitions), "
          "against the learner's agent cost per transition in the interleaved run above:\n")
    print("| task | floor µs/transition | N | NGAC agent µs/transition | × floor |")
    print("| --- | ---: | ---: | ---: | ---: |")
    for task_name in args.tasks:
        floor = floor_us(task_name, args.seed, steps)
        for n in args.nums:
            cost = agent[task_name, n, "ngac"]
            print(f"| {task_name} | {floor:,.0f} | {n} | {cost:,.0f} | {cost / floor:.2f} |")


if __name__ == "__main__":
    main()
