"""A short demo: NGAC learns the built-in :class:`~rrcc_torch.toy.TargetEnv` on a TorchRL
collector and prints its average reward per window against a uniform random policy.

Run it with ``python -m rrcc_torch.demo [--steps N] [--seed S]``.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import torch
from torchrl.collectors import Collector

from rrcc_torch.ngac import NGACLoss
from rrcc_torch.policy import GibbsBoltzmannPolicy
from rrcc_torch.toy import TargetEnv

__all__ = ["run_demo"]


def run_demo(steps: int = 6000, seed: int = 0, window: int = 1000, alpha_p: float = 0.01,
             cells: int = 20, log: Callable[[str], None] = print) -> dict[str, list[float]]:
    """Train NGAC online (one update per decision step) and return the window averages."""
    torch.manual_seed(seed)
    env = TargetEnv(dim=2, seed=seed)
    random_env = TargetEnv(dim=2, seed=seed + 1)
    random_reward = random_env.rollout(window, break_when_any_done=False)["next", "reward"]
    policy = GibbsBoltzmannPolicy.from_specs(env.observation_spec, env.action_spec, cells=cells,
                                             seed=seed)
    loss = NGACLoss(policy)  # gamma 0.9, alpha 0.2, V initialised to 20 (Sec. 5.1)
    collector = Collector(env, policy, frames_per_batch=1, total_frames=steps,
                          auto_register_policy_transforms=False)
    log(f"uniform random policy: average reward {random_reward.mean().item():.3f}")
    log(f"{'steps':>7} {'avg reward':>11} {'seconds':>8}")
    start, rewards, windows = time.perf_counter(), [], []
    for batch in collector:
        loss.step(batch, alpha_p=alpha_p)
        rewards.append(batch["next", "reward"].sum().item())
        if len(rewards) % window == 0:
            windows.append(sum(rewards[-window:]) / window)
            log(f"{len(rewards):>7} {windows[-1]:>11.3f} {time.perf_counter() - start:>8.1f}")
    collector.shutdown()
    return {"random": [random_reward.mean().item()], "ngac": windows}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=6000)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    run_demo(args.steps, args.seed)


if __name__ == "__main__":
    main()
