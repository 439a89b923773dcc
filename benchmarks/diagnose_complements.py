"""Do the complement features keep a linear learner from learning Pendulum-v1?

The simplest linear learner on the library's own state coding: one-step Q-learning with
ε-greedy actions over 5 torques (-2, -1, 0, 1, 2), ``Q(s, a)`` the mean weight of the active
features of ``s`` for ``a``, each active weight moved by ``α δ`` (a step in value units, as the
paper's critic). The coding is :class:`~rrcc_torch.RectangularCoarseCoding` on the raw
observation (cos θ, sin θ, θ̇) on 20 cells per dimension, with or without its complements, at
the paper's size (200 rectangles, activation 0.1) and a finer one (1,000 at 0.05). Everything
else is fixed (γ 0.98, α 0.1, ε 0.1). Every ``--every`` steps the greedy policy is evaluated
over 5 episodes seeded 10,000-10,004, as ``bench_learners.py`` does.

Usage: ``python benchmarks/diagnose_complements.py [--steps 50000] [--seeds 3]
[--csv results/learners/diagnosis_complements.csv]``. Prints one row per coding: the greedy
return at each evaluation, mean ± std over seeds.
"""

from __future__ import annotations

import argparse
import statistics
from pathlib import Path

import numpy as np
from _timing import write_rows  # benchmarks/_timing.py

CODINGS = {  # label: (complement, rectangles, activation)
    "complements, 200 at 0.1 (the paper's)": (True, 200, 0.1),
    "complements, 1000 at 0.05": (True, 1000, 0.05),
    "no complements, 200 at 0.1": (False, 200, 0.1),
    "no complements, 1000 at 0.05": (False, 1000, 0.05),
}
TORQUES = np.linspace(-2.0, 2.0, 5)
EVAL_SEED = 10_000


def run(complement: bool, n: int, activation: float, seed: int, steps: int, every: int,
        gamma: float = 0.98, alpha: float = 0.1, epsilon: float = 0.1) -> list[float]:
    """Greedy returns of one Q-learning run, one per evaluation."""
    import gymnasium

    from rrcc_torch import RectangularCoarseCoding

    coding = RectangularCoarseCoding([-1.0, -1.0, -8.0], [1.0, 1.0, 8.0], n, 20, activation,
                                     complement=complement, seed=3 * seed)
    low, scale = coding.low.numpy(), coding.scale.numpy()
    top = coding.cells.numpy() - 1
    lower, upper = coding.lower.numpy(), coding.upper.numpy()

    def features(obs: np.ndarray) -> np.ndarray:  # the active features' indices
        cells = np.floor(np.minimum(np.maximum((obs - low) * scale, 0), top)).astype(np.int64)
        inside = ((cells >= lower) & (cells < upper)).all(1)
        return np.flatnonzero(np.concatenate([inside, ~inside]) if complement else inside)

    weights = np.zeros((coding.out_features, len(TORQUES)))

    def q(idx: np.ndarray) -> np.ndarray:
        return weights[idx].mean(0) if len(idx) else np.zeros(len(TORQUES))

    def evaluate() -> float:
        env = gymnasium.make("Pendulum-v1")
        total = 0.0
        for i in range(5):
            obs, _ = env.reset(seed=EVAL_SEED + i)
            done = False
            while not done:
                obs, reward, terminated, truncated, _ = env.step(
                    [TORQUES[int(np.argmax(q(features(obs))))]])
                total += float(reward)
                done = terminated or truncated
        return total / 5

    rng = np.random.default_rng(seed)
    env = gymnasium.make("Pendulum-v1")
    obs, _ = env.reset(seed=seed)
    idx = features(obs)
    returns = []
    for t in range(1, steps + 1):
        act = int(rng.integers(len(TORQUES))) if rng.random() < epsilon else int(
            np.argmax(q(idx)))
        obs, reward, terminated, truncated, _ = env.step([TORQUES[act]])
        next_idx = features(obs)
        target = reward + (0.0 if terminated else gamma * q(next_idx).max())
        weights[idx, act] += alpha * (target - q(idx)[act])
        if terminated or truncated:
            obs, _ = env.reset()
            next_idx = features(obs)
        idx = next_idx
        if t % every == 0:
            returns.append(evaluate())
    return returns


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--every", type=int, default=10_000)
    parser.add_argument("--seeds", type=int, default=3)
    parser.add_argument("--csv", type=Path, default=None)
    args = parser.parse_args()
    rows = []
    for label, (complement, n, activation) in CODINGS.items():
        per_seed = [run(complement, n, activation, seed, args.steps, args.every)
                    for seed in range(args.seeds)]
        for k, step in enumerate(range(args.every, args.steps + 1, args.every)):
            values = [r[k] for r in per_seed]
            rows.append({"coding": label, "step": step, "mean": round(statistics.fmean(values), 1),
                         "std": round(statistics.pstdev(values), 1),
                         "per_seed": " ".join(f"{v:.0f}" for v in values)})
        print(label, "|", " | ".join(f"{r['mean']:.0f} ± {r['std']:.0f}" for r in rows
                                     if r["coding"] == label), flush=True)
    if args.csv:
        write_rows(args.csv, rows)


if __name__ == "__main__":
    main()
