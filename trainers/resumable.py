"""An env wrapper whose next reset can return the current state: how the trainer resumes a run
on an env it did not write (a gymnasium env), exactly where the env is deterministic given its
seed.

The trainer rebuilds the env from its seed, replays the logged actions into it, holds the state
it reached, and TorchRL's collector, whose first act is a reset, starts from there. The paper's
envs have this built in (``hold_next_reset``); :class:`HeldResetEnv` gives it to any TorchRL
env. An env that is not deterministic given its seed (one that draws from an unseeded
generator, or from the wall clock) replays into another state: the resumed run goes on from
there, as a new run with the same learner would.
"""

from __future__ import annotations

from typing import Any

from tensordict import TensorDictBase
from torchrl.envs import EnvBase

__all__ = ["HeldResetEnv"]


class HeldResetEnv(EnvBase):
    """``env`` with :meth:`hold_next_reset`: the next reset returns the current state.

    Steps, resets, seeds and specs are ``env``'s; the wrapper adds no entries.

    Args:
        env: a TorchRL env (e.g. ``GymEnv("Pendulum-v1")``).
        owns: close ``env`` when the wrapper closes (``False`` for an env the caller keeps).
            Defaults to ``True``.

    Example:
        >>> import torch
        >>> from torchrl.envs import GymEnv
        >>> from rrcc_torch.trainers.resumable import HeldResetEnv
        >>> env = HeldResetEnv(GymEnv("Pendulum-v1"))
        >>> _ = env.set_seed(0)
        >>> td = env.reset()
        >>> _, td = env.step_and_maybe_reset(env.rand_action(td))
        >>> env.hold_next_reset()
        >>> torch.equal(env.reset()["observation"], td["observation"])
        True
        >>> env.close()
    """

    def __init__(self, env: EnvBase, owns: bool = True):
        super().__init__(device=env.device, batch_size=env.batch_size)
        self.env = env
        self.owns = owns
        self.observation_spec = env.observation_spec.clone()
        self.action_spec = env.action_spec.clone()
        self.reward_spec = env.reward_spec.clone()
        self.done_spec = env.done_spec.clone()
        self._last: TensorDictBase | None = None  # the state the last step or reset reached
        self._hold = False

    def hold_next_reset(self) -> None:
        """Make the next reset return the current state instead of restarting."""
        self._hold = True

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        if self._hold and self._last is not None:
            self._hold = False
            return self._last.clone()
        out = self.env.reset(tensordict, **kwargs)
        self._last = out.exclude(*self.action_keys).clone()
        return out

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        out = self.env.step(tensordict.clone(False))["next"]
        keys = [*self.observation_spec.keys(True, True), *self.done_keys]
        self._last = out.select(*keys).clone()
        return out

    def _set_seed(self, seed: int | None) -> int | None:
        return self.env.set_seed(seed)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Close the wrapper, and the wrapped env if the wrapper owns it.

        Args:
            raise_if_closed: as TorchRL's ``EnvBase.close``. Defaults to ``True``.
        """
        if self.owns:
            self.env.close(raise_if_closed=raise_if_closed)
        super().close(raise_if_closed=raise_if_closed)
