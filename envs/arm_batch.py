"""Many redundant arms in one TorchRL env (``batch_size [N]``), for throughput.

Each arm is an :class:`~rrcc_torch.envs.arm.ArmSim` with its own PyBullet client, stepped by the
same code as :class:`~rrcc_torch.envs.ArmEnv`, so arm ``i`` of the batch follows exactly the
trajectory a lone ``ArmEnv`` would under the same actions. What the batch buys is TorchRL's
per-step machinery (``EnvBase.step``, the spec'd output TensorDict) paid once for ``N`` decisions.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import pybullet as p
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.envs import EnvBase

from ._base import (
    ClosesOnCollection,
    check_action,
    check_image_size,
    check_max_steps,
    check_seed,
    closed_error,
    control_specs,
    whole,
)
from .arm import (
    ArmLayout,
    ArmSim,
    arm_observation_spec,
    check_arm_noise,
    check_layout,
    check_links,
)

__all__ = ["ArmBatchEnv"]


class ArmBatchEnv(ClosesOnCollection, EnvBase):
    """``num_envs`` independent K-link arm tasks (Sec. 5.2) stepped together.

    Same observation, action, reward and ``info`` entries as :class:`~rrcc_torch.envs.ArmEnv`,
    with a leading batch dimension ``[N]``. Arms whose episode ends (goal reached, or
    ``max_steps``) are reset by TorchRL's partial reset (the ``"_reset"`` mask that
    ``step_and_maybe_reset`` and the collectors pass); the others keep their state.
    ``init_noise`` starts each reset arm off the stretched pose as ``ArmEnv`` does, arm ``i``
    drawing from its own generator seeded ``seed + i``: it starts where
    ``ArmEnv(seed=seed + i, init_noise=...)`` would.

    Output keys, each with the leading ``[N]``: ``"joint_angles"`` (float32 ``[N, K]``, rad),
    ``"reward"`` (float32 ``[N, 1]``, 1 where an arm reached the goal, else 0),
    ``"terminated"``, ``"truncated"``, ``"done"`` (bool ``[N, 1]``), ``("info", "substeps")``
    (int64 ``[N, 1]``) and ``("info", "collision")`` (bool ``[N, 1]``).

    Args:
        links: number of links ``K`` of every arm, an int in ``[2, 32]``.
        num_envs: number of arms ``N``, an int >= 1; each opens its own PyBullet client.
        seed: None or an int >= 0; arm ``i`` draws its noisy starts from a generator seeded
            ``seed + i`` (it matters only with ``init_noise`` > 0).
        max_steps: None (an episode ends only at the goal) or an int >= 1: an arm's
            ``"truncated"`` is set after that many decision steps since its last reset.
        device: the torch device of the specs and of the output tensors (the simulations run
            on the CPU).
        layout: the obstacle ring, slots and goal of every arm, an
            :class:`~rrcc_torch.envs.arm.ArmLayout` (None: its defaults).
        init_noise: in rad, a float in ``[0, 160 deg]`` (2.793, the bend limit): the noise on
            each reset arm's stretched start, as in ``ArmEnv``; 0 gives the stretched start.

    Raises:
        ValueError: ``links``, ``num_envs``, ``seed``, ``max_steps`` or ``init_noise`` not as
            described above (checked before the first PyBullet client opens).
        TypeError: ``layout`` is neither None nor an ``ArmLayout``.

    Example:
        >>> import torch
        >>> from rrcc_torch.envs import ArmBatchEnv
        >>> env = ArmBatchEnv(links=8, num_envs=4)
        >>> td = env.reset()
        >>> td["action"] = env.action_spec.rand()
        >>> out, td = env.step_and_maybe_reset(td)
        >>> out["next", "joint_angles"].shape, out["next", "info", "substeps"].shape
        (torch.Size([4, 8]), torch.Size([4, 1]))
        >>> env.close()
    """

    def __init__(
        self,
        links: int = 4,
        num_envs: int = 8,
        seed: int | None = None,
        max_steps: int | None = None,
        device: str | torch.device = "cpu",
        layout: ArmLayout | None = None,
        init_noise: float = 0.0,
    ) -> None:
        count = whole(num_envs)
        if count is None or count < 1:
            raise ValueError(f"num_envs must be a positive int, got {num_envs!r}")
        links = check_links(links)
        max_steps = check_max_steps(max_steps)
        self.init_noise = check_arm_noise(init_noise)
        seed = check_seed(seed)
        layout = check_layout(layout)  # all checked before the first client opens
        num_envs = count
        super().__init__(device=device, batch_size=torch.Size([num_envs]))
        self.links, self.num_envs, self.max_steps = links, num_envs, max_steps
        self.sims = [ArmSim(links, layout) for _ in range(num_envs)]
        self._count = np.zeros(num_envs, dtype=np.int64)
        self._set_seed(seed)
        self.is_closed = False
        sim = self.sims[0]
        self._sim_low, self._sim_high = sim.low, sim.high
        low = torch.as_tensor(sim.low, dtype=torch.float32).expand(num_envs, links).clone()
        high = torch.as_tensor(sim.high, dtype=torch.float32).expand(num_envs, links).clone()
        self._low, self._high = low, high
        n = (num_envs,)
        self.observation_spec = arm_observation_spec(low, high, n, self.device)
        self.action_spec, self.reward_spec, self.done_spec = control_specs(
            low, high, n, self.device)
        if seed is not None:
            self.set_seed(seed)

    def _observation(self) -> dict[str, torch.Tensor]:
        """The arms' joint angles, ``[N, links]`` float32, clamped to the spec's box."""
        q = torch.from_numpy(np.stack([sim.q for sim in self.sims])).to(torch.float32)
        return {"joint_angles": torch.minimum(torch.maximum(q, self._low), self._high)}

    def _pack(self, substeps: np.ndarray, collision: np.ndarray, terminated: np.ndarray,
              truncated: np.ndarray) -> dict[str, Any]:
        col = torch.from_numpy
        return {
            **self._observation(),
            "info": {"substeps": col(substeps)[:, None], "collision": col(collision)[:, None]},
            "terminated": col(terminated)[:, None],
            "truncated": col(truncated)[:, None],
            "done": col(terminated | truncated)[:, None],
        }

    def _closed(self) -> bool:
        """Whether ``close()`` ran (or an arm's client is gone): PyBullet calls would fail."""
        return self.__dict__.get("is_closed", False) or any(
            sim.client.id < 0 for sim in self.__dict__.get("sims", []))

    def _restart(self, which: Any) -> None:
        """Start a new episode on the arms ``which`` (indices): what ``reset`` does to their
        sims, without its tensordict."""
        if self._closed():
            raise closed_error(type(self).__name__)
        for i in which:
            self.sims[i].reset_noisy(self._rngs[i], self.init_noise)
            self._count[i] = 0

    def _advance(self, action: Any) -> tuple[np.ndarray, ...]:
        """One decision step of every arm on ``action`` ``[N, links]`` (checked, then clipped
        to the joint limits): what ``step`` does to the sims, without its tensordicts. Returns
        ``(reward [N] float32, substeps, collision, terminated, truncated)``."""
        targets = check_action(action, self.links, (self.num_envs,))
        targets = np.clip(targets, self._sim_low, self._sim_high)  # documented: clip to limits
        n = self.num_envs
        reward = np.zeros(n, dtype=np.float32)
        substeps = np.zeros(n, dtype=np.int64)
        collision, terminated = np.zeros(n, dtype=bool), np.zeros(n, dtype=bool)
        try:
            for i, sim in enumerate(self.sims):
                reward[i], info = sim.step(targets[i])
                substeps[i], collision[i], terminated[i] = (info.substeps, info.event,
                                                            info.terminated)
        except p.error:  # checked here only: the open env's step pays nothing for it
            if self._closed():
                raise closed_error(type(self).__name__) from None
            raise
        self._count += 1
        truncated = (self._count >= self.max_steps if self.max_steps is not None
                     else np.zeros(n, dtype=bool))
        return reward, substeps, collision, terminated, truncated

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        mask = None if tensordict is None else tensordict.get("_reset", None)
        self._restart(range(self.num_envs) if mask is None
                      else np.flatnonzero(mask.reshape(self.num_envs).cpu().numpy()))
        zeros = np.zeros(self.num_envs, dtype=bool)
        out = self._pack(np.zeros(self.num_envs, dtype=np.int64), zeros, zeros, zeros)
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        reward, substeps, collision, terminated, truncated = self._advance(
            tensordict.get("action"))
        out = self._pack(substeps, collision, terminated, truncated)
        out["reward"] = torch.from_numpy(reward)[:, None]
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _set_seed(self, seed: int | None) -> None:
        """Arm ``i`` draws its noisy starts from ``default_rng(seed + i)`` (fresh entropy for
        ``None``); without ``init_noise`` the task has no randomness."""
        seed = check_seed(seed)
        self._seed = seed
        self._rngs = [np.random.default_rng(None if seed is None else seed + i)
                      for i in range(self.num_envs)]

    def render(self, index: int = 0, width: int = 320, height: int = 320) -> np.ndarray:
        """A top view of arm ``index``, its obstacle ring and goal (PyBullet's TinyRenderer).

        Args:
            index: which arm, an int in ``[0, num_envs)``.
            width: image width in pixels, an int >= 1.
            height: image height in pixels, an int >= 1.

        Returns:
            The RGB image, a NumPy ``uint8`` array ``[height, width, 3]``.

        Raises:
            ValueError: ``index`` is not an int in ``[0, num_envs)``, or ``width`` or
                ``height`` is not an int >= 1.
            RuntimeError: the env is closed.

        Example:
            >>> from rrcc_torch.envs import ArmBatchEnv
            >>> env = ArmBatchEnv(links=4, num_envs=2)
            >>> env.render(1, width=64, height=48).shape
            (48, 64, 3)
            >>> env.close()
        """
        arm = whole(index)
        if arm is None or not 0 <= arm < self.num_envs:
            raise ValueError(f"index must be an int in [0, {self.num_envs}) (which arm to "
                             f"render), got {index!r}")
        width, height = check_image_size(width, height)
        if self._closed():
            raise closed_error(type(self).__name__)
        return self.sims[arm].render(width, height)

    def close(self, *, raise_if_closed: bool = True) -> None:
        """Release every arm's PyBullet client; afterwards ``reset``, ``step`` and ``render``
        raise ``RuntimeError``. Closing a closed env does nothing (garbage collection also
        closes an env left open).

        Args:
            raise_if_closed: accepted for TorchRL's ``EnvBase.close`` signature and ignored:
                a second ``close()`` never raises.
        """
        for sim in self.__dict__.get("sims", []):
            sim.close()
        self.is_closed = True
