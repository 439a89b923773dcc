"""A small built-in task for demos and tests: point at a random target (no physics)."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

__all__ = ["TargetEnv"]


class TargetEnv(EnvBase):
    """Each step shows a target ``x ~ U[0, 1]^dim``; the action is a point in ``[0, 1]^dim``.

    The reward is ``exp(-‖a - x‖² / (2 σ²))`` (1 at the target, about ``2πσ²`` on average for
    a uniform random policy in 2-D), and the next target is drawn afresh, independently of the
    action: a continuing contextual bandit that a learner solves by mapping targets to actions.

    Example:
        >>> from torchrl.envs.utils import check_env_specs
        >>> from rrcc_torch.toy import TargetEnv
        >>> env = TargetEnv(dim=2, seed=0)
        >>> check_env_specs(env)
        >>> env.rollout(3)["next", "reward"].shape
        torch.Size([3, 1])
    """

    def __init__(self, dim: int = 2, sigma: float = 0.15, seed: int | None = None,
                 device: str = "cpu"):
        super().__init__(device=device, batch_size=torch.Size([]))
        self.dim = int(dim)
        self.sigma = float(sigma)
        box = Bounded(0.0, 1.0, shape=(self.dim,), dtype=torch.float32)
        self.observation_spec = Composite(observation=box)
        self.action_spec = Bounded(0.0, 1.0, shape=(self.dim,), dtype=torch.float32)
        self.reward_spec = Unbounded(shape=(1,), dtype=torch.float32)
        self._gen = torch.Generator()
        self._set_seed(seed)

    def _set_seed(self, seed: int | None) -> None:
        self._gen.manual_seed(int(torch.randint(2**62, ())) if seed is None else int(seed))

    def _target(self) -> torch.Tensor:
        return torch.rand(self.dim, generator=self._gen)

    def hold_next_reset(self) -> None:
        """Make the next reset keep the current target (used to resume a run exactly)."""
        self._hold = True

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        if not getattr(self, "_hold", False):
            self._current = self._target()
        self._hold = False
        false = torch.zeros(1, dtype=torch.bool)
        return TensorDict(
            {"observation": self._current.clone(), "done": false, "terminated": false.clone()},
            batch_size=[],
        )

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = tensordict.get("action").to(torch.float32)
        if action.shape != (self.dim,) or not torch.isfinite(action).all():
            raise ValueError(f"action must be a finite tensor of shape ({self.dim},)")
        dist2 = (action.clamp(0.0, 1.0) - self._current).pow(2).sum()
        reward = torch.exp(-dist2 / (2 * self.sigma**2)).reshape(1)
        self._current = self._target()
        false = torch.zeros(1, dtype=torch.bool)
        return TensorDict(
            {"observation": self._current.clone(), "reward": reward, "done": false,
             "terminated": false.clone()},
            batch_size=[],
        )
