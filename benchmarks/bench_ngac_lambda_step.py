"""Where ngac-lambda's time per transition goes, measured inside the trainer's loop.

For each task (default crawler-2, crawler-4 and arm-8) this trains ``ngac-lambda`` with its
defaults in the trainer's loop (:class:`rrcc_torch.trainers.loop.OnlineLoop`, one env, seed 0)
for ``--warmup`` steps, then times ``--steps`` more with a clock around each part the step
calls: the env (the loop's direct step of it and, where an episode ends, its restart; for an
env the loop does not step directly, ``step_and_maybe_reset``), the random draws, made in torch
(``torch.rand``, and ``gumbel_``, which turns the uniforms of the two Gibbs samples per step
into Gumbel noise: the update's draw ``a'`` and the next action), the compiled step
(``ngac_lambda_online``: ``s'`` coded, ``a'``'s scans, the update, the next action's scans and
its uniform actions) and the compiled calls of the steps that go step by step (a reset state
acted on, ``act_next=False``: ``act``, ``act_coded``, ``ngac_lambda_steps``, ``grid_indices``);
*the rest* is the step's time minus those: the Python around the calls (on a grid small enough
for an exact ``E_π g``, its torch ops too). The parts are timed where they run, after the env
has stepped (so with its caches cold), not in a warm loop of their own. The clocks add ~1 µs
per timed call. ``--warmup`` should pass the first episode end, or the first reset's
compilation is timed.

Usage: ``python benchmarks/bench_ngac_lambda_step.py [--tasks crawler-2 crawler-4 arm-8]
[--steps 5000] [--warmup 2000] [--csv results/ngac_lambda_step.csv]``. One torch thread; no
timing is asserted.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import torch
from _timing import machine, write_rows  # benchmarks/_timing.py

from rrcc_torch import _kernels, gibbs
from rrcc_torch.trainers import TrainConfig, get_task, make_agent
from rrcc_torch.trainers.loop import OnlineLoop

PARTS = {"env": None, "draws (torch)": None, "compiled step": "ngac_lambda_online",
         "other compiled calls": ("act", "act_coded", "ngac_lambda_steps", "grid_indices")}


def _clocked(fn, spent: dict, name: str):
    def timed(*args, **kwargs):
        start = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            spent[name] += time.perf_counter() - start
    return timed


def measure(task_name: str, steps: int, warmup: int) -> dict:
    """µs per step of the loop and of each of its parts on ``task_name``."""
    task = get_task(task_name)
    config = TrainConfig(task=task_name, algo="ngac-lambda", seed=0)
    config.check()
    torch.manual_seed(0)
    env = task.env(0)
    policy, loss = make_agent(task, "ngac-lambda", env, 0, config)
    loop = OnlineLoop(env, policy, loss, config.alpha_p)
    loop.start()
    for _ in range(warmup):
        loop.step()
    spent = dict.fromkeys(PARTS, 0.0)
    kernels = {name: part for part, names in PARTS.items() if names
               for name in ((names,) if isinstance(names, str) else names)}
    saved = {name: getattr(_kernels, name) for name in kernels}
    if loop._direct is not None:  # the paper's envs: stepped directly, a restart where one ends
        for name in ("step", "reset"):
            setattr(loop._direct, name, _clocked(getattr(loop._direct, name), spent, "env"))
    else:
        env.step_and_maybe_reset = _clocked(env.step_and_maybe_reset, spent, "env")
    rand, gumbel = torch.rand, gibbs.gumbel_
    torch.rand = _clocked(rand, spent, "draws (torch)")
    gibbs.gumbel_ = _clocked(gumbel, spent, "draws (torch)")  # as the step-by-step path calls it
    loop._fused._gumbel = gibbs.gumbel_  # as the compiled step calls it
    for name, part in kernels.items():
        setattr(_kernels, name, _clocked(saved[name], spent, part))
    try:
        start = time.perf_counter()
        for _ in range(steps):
            loop.step()
        total = time.perf_counter() - start
    finally:
        for name, fn in saved.items():
            setattr(_kernels, name, fn)
        torch.rand, gibbs.gumbel_ = rand, gumbel
        env.close()
    row = {"task": task_name, "step": 1e6 * total / steps}
    row.update({part: 1e6 * spent[part] / steps for part in PARTS})
    row["the rest"] = row["step"] - sum(row[part] for part in PARTS)
    return row


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--tasks", nargs="+", default=["crawler-2", "crawler-4", "arm-8"])
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--warmup", type=int, default=2000)
    ap.add_argument("--csv", type=Path, default=None)
    args = ap.parse_args()
    torch.set_num_threads(1)
    rows = [measure(name, args.steps, args.warmup) for name in args.tasks]
    fields = ["task", "step", *PARTS, "the rest"]
    print(f"\n{machine()}\nngac-lambda, µs per step ({args.steps:,} steps after "
          f"{args.warmup:,})\n")
    print("| " + " | ".join(fields) + " |")
    print("| --- |" + " ---: |" * (len(fields) - 1))
    for row in rows:
        print(f"| {row['task']} | " + " | ".join(f"{row[f]:.0f}" for f in fields[1:]) + " |")
    if args.csv:
        write_rows(args.csv, rows, fields)


if __name__ == "__main__":
    main()
