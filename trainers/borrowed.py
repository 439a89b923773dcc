"""The env a caller passes to :func:`~rrcc_torch.trainers.train`: trained on, never closed.

``train(env=my_env)`` registers a task whose env is ``my_env`` itself; everything that builds a
task's env (training, evaluation) closes it when done. :class:`BorrowedEnv` stands between:
it steps, resets and seeds ``my_env``, and closing it leaves ``my_env`` open for the caller.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["BorrowedEnv"]


class BorrowedEnv(EnvBase):
    """``env`` itself, except that closing this wrapper leaves ``env`` open.

    Steps, resets, seeds and specs are ``env``'s; the wrapper adds no entries.

    Args:
        env: a TorchRL env (e.g. ``GymEnv("Pendulum-v1")``) that its owner closes.

    Example:
        >>> from torchrl.envs import GymEnv
        >>> from rrcc_torch.trainers.borrowed import BorrowedEnv
        >>> mine = GymEnv("Pendulum-v1")
        >>> env = BorrowedEnv(mine)
        >>> _ = env.set_seed(0)
        >>> env.rollout(3)["next", "observation"].shape
        torch.Size([3, 3])
        >>> env.close()
        >>> mine.is_closed
        False
        >>> mine.close()
    """

    def __init__(self, env: EnvBase):
        super().__init__(device=env.device, batch_size=env.batch_size)
        self.env = env
        self.observation_spec = env.observation_spec.clone()
        self.action_spec = env.action_spec.clone()
        self.reward_spec = env.reward_spec.clone()
        self.done_spec = env.done_spec.clone()

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        return self.env.reset(tensordict, **kwargs)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        return self.env.step(tensordict.clone(False))["next"]

    def _set_seed(self, seed: int | None) -> int | None:
        return self.env.set_seed(seed)
