"""Gymnasium versions of the two environments and their registration.

``gymnasium.make("rrcc/Crawler-v0", legs=3)`` and ``gymnasium.make("rrcc/Arm-v0", links=8)``
run the same PyBullet cores as the TorchRL envs.  Observations are ``Dict`` spaces with the same
keys as the TorchRL envs (``"joint_angles"`` Box float32, crawler also ``"touch"`` MultiBinary),
so ``torchrl.envs.GymEnv`` wrapping them yields the same keys.  ``info`` carries
``"substeps"`` and ``"touch_event"`` / ``"collision"``.  Neither id sets a time limit (the crawler
is a continuing task); pass ``max_episode_steps=`` to ``gymnasium.make`` to add one.
``init_noise`` (default 0) perturbs the start pose as in the TorchRL envs (same bounds), drawn
from the generator ``reset(seed=...)`` seeds (None or an int >= 0, checked here: gymnasium's own
check raises its ``Error``, not a ``ValueError``).
"""

from __future__ import annotations

from typing import Any

import gymnasium as gym
import numpy as np
import pybullet as p
from gymnasium import spaces

from ._base import check_action, check_seed, closed_error
from .arm import ArmLayout, ArmSim, check_arm_noise, check_layout, check_links
from .crawler import CrawlerPhysics, CrawlerSim, check_crawler_noise, check_legs, check_physics

CRAWLER_ID = "rrcc/Crawler-v0"
ARM_ID = "rrcc/Arm-v0"


def _check_render_mode(render_mode: str | None) -> None:
    """Checked (with the other options) before a sim and its PyBullet client exist, so a bad one
    leaks nothing."""
    if render_mode not in (None, "rgb_array"):
        raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}")


class _BulletGym(gym.Env):
    metadata = {"render_modes": ["rgb_array"], "render_fps": 10}
    event_key = "event"

    def __init__(self, sim: Any, render_mode: str | None, init_noise: float) -> None:
        self.init_noise = init_noise  # checked (with render_mode) before the sim was built
        self.sim = sim
        self.render_mode = render_mode
        low, high = sim.low.astype(np.float32), sim.high.astype(np.float32)
        self._low, self._high = low, high
        self.action_space = spaces.Box(low, high, dtype=np.float32)

    def _obs(self) -> dict[str, np.ndarray]:
        raise NotImplementedError

    def _check_open(self) -> None:
        """``RuntimeError`` once ``close()`` released the sim's PyBullet client."""
        if self.sim.client.id < 0:
            raise closed_error(type(self).__name__)

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, Any]]:
        self._check_open()
        super().reset(seed=check_seed(seed))
        self.sim.reset_noisy(self.np_random, self.init_noise)  # seeded by reset(seed=...)
        return self._obs(), {"substeps": 0, self.event_key: False}

    def step(
        self, action: Any
    ) -> tuple[dict[str, np.ndarray], float, bool, bool, dict[str, Any]]:
        targets = check_action(action, self.action_space.shape[0])
        targets = np.clip(targets, self.sim.low, self.sim.high)
        try:
            reward, info = self.sim.step(targets)
        except p.error:  # checked here only: the open env's step pays nothing for it
            if self.sim.client.id < 0:
                raise closed_error(type(self).__name__) from None
            raise
        out = {"substeps": info.substeps, self.event_key: info.event}
        return self._obs(), float(reward), bool(info.terminated), False, out

    def render(self) -> np.ndarray | None:
        if self.render_mode != "rgb_array":
            return None
        self._check_open()
        return self.sim.render()

    def close(self) -> None:
        sim = self.__dict__.get("sim")
        if sim is not None:
            sim.close()

    def _angles(self) -> np.ndarray:
        return np.clip(self.sim.q.astype(np.float32), self._low, self._high)


class CrawlerGym(_BulletGym):
    """Gymnasium crawler (Sec. 5.1); see ``CrawlerEnv`` for the semantics.

    Example:
        >>> import gymnasium as gym
        >>> import rrcc_torch.envs  # registers the ids
        >>> env = gym.make("rrcc/Crawler-v0", legs=3)
        >>> obs, info = env.reset(seed=0)
        >>> sorted(obs)
        ['joint_angles', 'touch']
        >>> env.close()
    """

    event_key = "touch_event"

    def __init__(
        self, legs: int = 2, render_mode: str | None = None,
        physics: CrawlerPhysics | None = None, init_noise: float = 0.0,
    ) -> None:
        legs = check_legs(legs)
        _check_render_mode(render_mode)
        init_noise = check_crawler_noise(init_noise)
        physics = check_physics(physics)
        super().__init__(CrawlerSim(legs, physics), render_mode, init_noise)
        self.observation_space = spaces.Dict({
            "joint_angles": spaces.Box(self._low, self._high, dtype=np.float32),
            "touch": spaces.MultiBinary(legs),
        })

    def _obs(self) -> dict[str, np.ndarray]:
        return {"joint_angles": self._angles(), "touch": self.sim.touch.astype(np.int8)}


class ArmGym(_BulletGym):
    """Gymnasium redundant-arm reaching task (Sec. 5.2); see ``ArmEnv`` for the semantics.

    Example:
        >>> import gymnasium as gym
        >>> import rrcc_torch.envs  # registers the ids
        >>> env = gym.make("rrcc/Arm-v0", links=8)
        >>> obs, info = env.reset(seed=0)
        >>> obs["joint_angles"].shape
        (8,)
        >>> env.close()
    """

    event_key = "collision"

    def __init__(
        self, links: int = 4, render_mode: str | None = None, layout: ArmLayout | None = None,
        init_noise: float = 0.0,
    ) -> None:
        links = check_links(links)
        _check_render_mode(render_mode)
        init_noise = check_arm_noise(init_noise)
        layout = check_layout(layout)
        super().__init__(ArmSim(links, layout), render_mode, init_noise)
        self.observation_space = spaces.Dict({
            "joint_angles": spaces.Box(self._low, self._high, dtype=np.float32),
        })

    def _obs(self) -> dict[str, np.ndarray]:
        return {"joint_angles": self._angles()}


def register_gym_envs() -> None:
    """Register the gymnasium ids ``rrcc/Crawler-v0`` and ``rrcc/Arm-v0``.

    ``rrcc/Crawler-v0`` makes a ``rrcc_torch.envs.gym_api.CrawlerGym`` (keyword ``legs``,
    default 2), ``rrcc/Arm-v0`` an ``ArmGym`` (keyword ``links``, default 4); both also take
    ``render_mode`` (None or ``"rgb_array"``) and ``init_noise``, and neither sets a time limit
    (pass ``max_episode_steps=`` to ``gymnasium.make``). Importing ``rrcc_torch.envs`` calls
    it; an id already registered is left as it is, so calling it again does nothing.

    Returns:
        None.

    Example:
        >>> import gymnasium as gym
        >>> from rrcc_torch.envs import register_gym_envs
        >>> register_gym_envs()  # a no-op here: importing rrcc_torch.envs registered them
        >>> "rrcc/Crawler-v0" in gym.registry and "rrcc/Arm-v0" in gym.registry
        True
        >>> env = gym.make("rrcc/Arm-v0", links=8, max_episode_steps=10)
        >>> obs, info = env.reset(seed=0)
        >>> obs["joint_angles"].shape, sorted(info)
        ((8,), ['collision', 'substeps'])
        >>> env.close()
    """
    if CRAWLER_ID not in gym.registry:
        gym.register(id=CRAWLER_ID, entry_point="rrcc_torch.envs.gym_api:CrawlerGym",
                     kwargs={"legs": 2})
    if ARM_ID not in gym.registry:
        gym.register(id=ARM_ID, entry_point="rrcc_torch.envs.gym_api:ArmGym",
                     kwargs={"links": 4})
