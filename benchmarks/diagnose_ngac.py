"""Why the paper's NGAC does not learn on a gymnasium task: its terms over training.

Trains NGAC with ``train()``'s defaults (the paper's settings: 200 + 200 rectangles at
activation 0.1 with their complements, α 0.2, V₀ 20, α_p 0.001, γ 0.9; 20 cells per action
axis on a gymnasium env) on ``--env`` for ``--steps`` decision steps, one env, through
``OnlineLoop``, and reports per window of ``--window`` steps:

* ``avg_reward``: the mean reward per step (the uniform random policy's, measured on the same
  env and seed, is printed first);
* ``delta`` and ``abs_delta``: the mean TD error δ and mean |δ|;
* ``adv`` and ``adv_pos``: the mean advantage Â of the actions taken and the fraction > 0;
* ``value`` against ``ret``: the mean V(s) of the visited states and the mean discounted return
  that actually followed them (γ, summed to the end of the episode or of the run);
* ``entropy``: the Gibbs policy's exact entropy at the visited states (nats; uniform: log C);
* ``mean_action`` and ``end_mass``: its mean action and the probability of the end cells;
* ``tv``: the mean total-variation distance between π(·|s) and π(·|s') over 200 pairs of the
  window's visited states (0: the same distribution in every state).

Before training it prints how much two states' codings overlap (the mean fraction of active
features two uniform random states of the coding's box share, 4,000 pairs); after training, how
many of the action coding's rectangles hold each action cell (the end cells against the
others).

Usage: ``python benchmarks/diagnose_ngac.py --env Pendulum-v1 --steps 30000 [--seed 0]
[--edges even] [--lmbda 0.9] [--csv results/learners/diagnosis_pendulum.csv]``. Exact
probabilities need a small action grid (``C`` ≤ 100,000 cells).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import torch
from _timing import write_rows  # benchmarks/_timing.py

from rrcc_torch.trainers import OnlineLoop, TrainConfig, get_task, make_agent

FIELDS = ["step", "avg_reward", "delta", "abs_delta", "adv", "adv_pos", "value", "ret",
          "entropy", "mean_action", "end_mass", "tv"]


def feature_overlap(coding, pairs: int = 4000, seed: int = 0) -> float:
    """The mean fraction of active features two uniform random inputs of the box share."""
    g = torch.Generator().manual_seed(seed)
    low, high = coding.low, coding.high
    x = low + (high - low) * torch.rand(2, pairs, low.numel(), generator=g)
    a, b = coding(x[0]), coding(x[1])
    n = a.shape[-1]
    shared = (a[:, :, None] == b[:, None, :]).any(-1).sum(-1)
    return float(shared.float().mean()) / n


def cell_coverage(policy) -> torch.Tensor:
    """How many of the action coding's rectangles (not their complements) hold each cell of
    the grid, ``[C]`` in the order of ``gibbs.grid()``."""
    coding, grid = policy.action_coding, policy.gibbs.grid()
    inside = (grid[:, None, :] >= coding.lower[None]) & (grid[:, None, :] < coding.upper[None])
    return inside.all(-1).sum(-1)


def random_reward(task, seed: int, steps: int) -> float:
    env = task.env(seed)
    torch.manual_seed(seed)
    td = env.rollout(steps, break_when_any_done=False)
    env.close()
    return float(td["next", "reward"].mean())


def diagnose(env_id: str, steps: int, window: int, seed: int, **settings
             ) -> tuple[float, float, list[dict]]:
    task = get_task(env_id)
    config = TrainConfig(task=env_id, seed=seed, **settings)
    config.check()  # the algo's defaults where left at None (gamma among them)
    torch.manual_seed(seed)
    env = task.env(seed)
    policy, loss = make_agent(task, "ngac", env, seed, config)
    overlap = feature_overlap(policy.state_coding)
    cover = cell_coverage(policy)
    grid = policy.gibbs.grid()  # [C, D] cells, the order of exact_probs
    centres = policy.action_coding.cell_centres(grid).double()
    ends = ((grid == 0) | (grid == policy.action_coding.cells - 1)).any(-1)
    loop = OnlineLoop(env, policy, loss, config.alpha_p)
    loop.start()
    per_step: dict[str, list] = {k: [] for k in ("reward", "delta", "adv", "value", "done")}
    probs = []
    for _ in range(steps):
        reward, _, _ = loop.step()
        tr, diag = loop.transition, loop.diagnostics.double()
        with torch.no_grad():
            v, c0 = policy.energy_weights(tr.state_idx)
            probs.append(policy.gibbs.exact_probs(v, policy.boltzmann_scale(v, c0))[0].double())
        per_step["reward"].append(reward)
        per_step["delta"].append(float(diag[0, 0]))
        per_step["adv"].append(float(diag[0, 1]))
        per_step["value"].append(float(diag[0, 2]))
        per_step["done"].append(bool(loop.ended[0]))
    env.close()
    # the discounted return that followed each state, to the end of its episode (or the run)
    ret, after = [0.0] * steps, 0.0
    for t in range(steps - 1, -1, -1):
        if per_step["done"][t]:  # the episode ended at t: nothing of the next one counts
            after = 0.0
        after = per_step["reward"][t] + config.gamma * after
        ret[t] = after
    g = torch.Generator().manual_seed(seed)
    rows = []
    for start in range(0, steps - window + 1, window):
        part = slice(start, start + window)
        p = torch.stack(probs[part])
        entropy = -(p * p.clamp_min(1e-300).log()).sum(-1)
        i, j = torch.randint(window, (2, 200), generator=g)
        deltas = per_step["delta"][part]
        advs = per_step["adv"][part]
        rows.append({
            "step": start + window,
            "avg_reward": sum(per_step["reward"][part]) / window,
            "delta": sum(deltas) / window,
            "abs_delta": sum(abs(d) for d in deltas) / window,
            "adv": sum(advs) / window,
            "adv_pos": sum(a > 0 for a in advs) / window,
            "value": sum(per_step["value"][part]) / window,
            "ret": sum(ret[part]) / window,
            "entropy": float(entropy.mean()),
            "mean_action": float((p @ centres).mean()),
            "end_mass": float(p[:, ends].sum(-1).mean()),
            "tv": float(0.5 * (p[i] - p[j]).abs().sum(-1).mean()),
        })
    at_ends = cover[ends]
    print(f"rectangles holding each action cell: {cover.tolist() if cover.numel() <= 40 else ''}"
          f" end cells {int(at_ends.min())}-{int(at_ends.max())}, the others "
          f"{int(cover[~ends].min())}-{int(cover[~ends].max())}")
    return overlap, math.log(grid.shape[0]), rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--steps", type=int, default=30000)
    parser.add_argument("--window", type=int, default=1000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--edges", choices=["inside", "even"], default="inside",
                        help="the codings' rectangles at the box's edges (default: the paper's)")
    parser.add_argument("--lmbda", type=float, default=0.0, help="NGAC(λ)'s λ (default: 0)")
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args()
    task = get_task(args.env)
    print(f"{args.env}: uniform random policy {random_reward(task, args.seed, args.steps):.3f} "
          f"reward per step over {args.steps:,} steps")
    overlap, max_entropy, rows = diagnose(args.env, args.steps, args.window, args.seed,
                                          edges=args.edges, lmbda=args.lmbda)
    print(f"two random states share {overlap:.3f} of their active state features; "
          f"uniform policy entropy {max_entropy:.3f} nats")
    print(" ".join(f"{k:>11}" for k in FIELDS))
    for row in rows:
        print(" ".join(f"{row[k]:>11.4g}" for k in FIELDS))
    if args.csv:
        write_rows(args.csv, rows, FIELDS)
        print(f"wrote {args.csv}")


if __name__ == "__main__":
    main()
