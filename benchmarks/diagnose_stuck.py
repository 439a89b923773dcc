"""Where ``ngac-lambda``'s reward stops: how often the state stays where it was, over training.

Trains ``ngac-lambda`` with its defaults (``ALGO_DEFAULTS``, any setting overridable) on
``--task`` for ``--steps`` decision steps through ``OnlineLoop`` and reports per window of
``--window`` steps:

* ``avg_reward``: the mean reward per step (arm: goals per step);
* ``stay``: the fraction of steps whose next state has the same coding as the state (on an arm,
  a move that stops at once at a collision);
* ``fired``: the fraction of steps whose action the repeat escape (``uniform_on_repeat``) made
  uniformly random;
* ``states``: how many different coded states the window visited;
* ``target`` and ``held``: the collision entropy the temperature controller aims at and its
  running estimate of the policy's, as fractions of ``log C``;
* ``beta``: the inverse temperature ``β``.

On an arm it then reports, from the pose where training ended, the fraction of 2,000 uniformly
random targets that move the arm at all (the rest stop at once at a collision).

Usage: ``python benchmarks/diagnose_stuck.py --task arm-8 --steps 100000 [--seed 100]
[--epsilon 0.02] [--uniform-on-repeat 0] [--axis-choices 3] [--csv F]``.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np
import torch
from _timing import write_rows  # benchmarks/_timing.py

from rrcc_torch.trainers import OnlineLoop, TrainConfig, get_task, make_agent

FIELDS = ["step", "avg_reward", "stay", "fired", "states", "target", "held", "beta"]


def diagnose(task_name: str, steps: int, window: int, seed: int, **settings) -> list[dict]:
    task = get_task(task_name)
    config = TrainConfig(task=task_name, algo="ngac-lambda", seed=seed, steps=steps, **settings)
    config.check()
    torch.manual_seed(seed)
    env = task.env(seed)
    policy, loss = make_agent(task, "ngac-lambda", env, seed, config)
    loop = OnlineLoop(env, policy, loss, config.alpha_p)
    loop.start()
    rows, reward_sum, stays, fired, seen = [], 0.0, 0, 0, set()
    k = policy.uniform_on_repeat
    for t in range(1, steps + 1):
        reward, _, _ = loop.step(act_next=False)  # the repeat memory: of this step's sample
        tr = loop.transition
        reward_sum += reward
        stays += bool(torch.equal(tr.state_idx, tr.next_state_idx))
        memory = policy.repeats  # of the step's one sample: did the escape make it uniform
        fired += bool(k and memory is not None and (memory["run"] >= k).any())
        seen.add(tuple(tr.state_idx[0].tolist()))
        if t % window == 0:
            rows.append({
                "step": t, "avg_reward": reward_sum / window, "stay": stays / window,
                "fired": fired / window,
                "states": len(seen), "target": loss.entropy_target(),
                "held": -math.log(float(loss.collision)) / loss._log_cells,
                "beta": float(loss.inverse_temperature),
            })
            print(", ".join(f"{k} {v:.4g}" for k, v in rows[-1].items()), flush=True)
            reward_sum, stays, fired, seen = 0.0, 0, 0, set()
    sim = getattr(env, "sim", None)
    if sim is not None and hasattr(sim, "q"):  # an arm: which moves leave the final pose
        pose, rng = sim.q.copy(), np.random.default_rng(seed)
        low, high = env.action_spec.space.low.numpy(), env.action_spec.space.high.numpy()
        moved = 0
        for _ in range(2000):
            sim.reset(pose)
            sim.step(rng.uniform(low, high))
            moved += bool(np.abs(sim.q - pose).max() > 1e-9)
        print(f"from the final pose, uniformly random targets that move the arm: "
              f"{moved / 2000:.3f}")
    env.close()
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--task", default="arm-8")
    parser.add_argument("--steps", type=int, default=100_000)
    parser.add_argument("--window", type=int, default=5_000)
    parser.add_argument("--seed", type=int, default=100)
    parser.add_argument("--axis-choices", type=float, default=None,
                        help="ngac-lambda's floor under its target entropy (default: its own)")
    parser.add_argument("--epsilon", type=float, default=None,
                        help="the policy's chance of a uniformly random action (default: "
                             "0)")
    parser.add_argument("--uniform-on-repeat", type=int, default=None,
                        help="a uniform action after this many repeats in a row (default: "
                             "ngac-lambda's)")
    parser.add_argument("--noise-hold", type=int, default=None,
                        help="steps over which a sample's Gibbs draws are held (default: "
                             "ngac-lambda's)")
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args()
    settings = {key: value for key, value in (("axis_choices", args.axis_choices),
                                              ("epsilon", args.epsilon),
                                              ("uniform_on_repeat", args.uniform_on_repeat),
                                              ("noise_hold", args.noise_hold))
                if value is not None}
    rows = diagnose(args.task, args.steps, args.window, args.seed, **settings)
    if args.csv is not None:
        write_rows(args.csv, rows, FIELDS)
        print(f"written to {args.csv}")


if __name__ == "__main__":
    main()
