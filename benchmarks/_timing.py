"""What the benchmarks share: a one-line machine description, a per-call timer, a CSV
writer for their tables and the env alone under random actions, stepped as the trainer steps
it."""

from __future__ import annotations

import csv
import os
import platform
import statistics
import time
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np
import torch


def machine() -> str:
    """One line naming the CPU, cores, torch threads and library versions."""
    model = platform.processor() or "unknown CPU"
    try:
        with open("/proc/cpuinfo") as fh:
            model = next(ln.split(":", 1)[1].strip() for ln in fh if ln.startswith("model name"))
    except (OSError, StopIteration):
        pass
    try:
        import numba

        numba_version = numba.__version__
    except ImportError:
        numba_version = "absent"
    return (f"{model}, nproc={os.cpu_count()}, torch {torch.__version__} "
            f"(threads={torch.get_num_threads()}), numpy {np.__version__}, numba {numba_version}")


def write_rows(path: Path, rows: Sequence[dict], fields: Sequence[str] | None = None) -> None:
    """Write ``rows`` to the CSV file ``path`` (its folder made if missing), one column per
    name in ``fields`` (default: the first row's keys)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(fields or rows[0]))
        writer.writeheader()
        writer.writerows(rows)


def per_call(fn: Callable[[], object], min_time: float, repeats: int = 5) -> float:
    """Median seconds per call of ``fn`` over ``repeats`` blocks of about ``min_time / repeats``
    seconds each (after one warm-up call)."""
    fn()
    t0 = time.perf_counter()
    fn()
    once = max(time.perf_counter() - t0, 1e-7)
    n = max(1, int(min_time / repeats / once))
    blocks = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        for _ in range(n):
            fn()
        blocks.append((time.perf_counter() - t0) / n)
    return statistics.median(blocks)


def fmt_time(seconds: float) -> str:
    """Seconds as a short human string (s, ms or µs, 3 significant digits)."""
    if seconds >= 1.0:
        return f"{seconds:.3g} s"
    if seconds >= 1e-3:
        return f"{seconds * 1e3:.3g} ms"
    return f"{seconds * 1e6:.3g} µs"


def random_steps(env) -> Callable[[], float]:
    """One step of ``env`` (reset first) under uniformly random actions
    (``action_spec.rand()``), stepped as the trainer's loop steps it: directly where the loop
    steps it directly (one of this library's PyBullet envs, ``ArmBatchEnv``, a ``SerialEnv``
    of them, a plain gymnasium env or vector env: ``trainers.loop._direct_stepper``, its
    observation entries read), else through ``step_and_maybe_reset``. The returned call takes
    one step and gives the sum of its rewards."""
    from types import SimpleNamespace

    from rrcc_torch.trainers.loop import _direct_stepper

    keys = [k for k in env.observation_spec.keys() if k != "info"]
    state = {"td": env.reset()}  # the root the TorchRL step acts on
    # what the loop's stepper reads of a policy: the entries it codes and the action's
    direct = _direct_stepper(env, SimpleNamespace(in_keys=keys, out_keys=["action"]))
    if direct is not None:
        def step() -> float:
            _, reward, _, done = direct.step(env.action_spec.rand())
            if done.any():
                direct.reset()
            return float(reward.sum())
        return step

    def step_td() -> float:
        td = state["td"]
        td["action"] = env.action_spec.rand()
        full, state["td"] = env.step_and_maybe_reset(td)
        return float(full["next", "reward"].sum())
    return step_td
