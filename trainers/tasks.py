"""The tasks the trainers know: the paper's testbeds (Sec. 5) and a fast toy task."""

from __future__ import annotations

import logging
from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the CLI's help reads the task names without importing torchrl
    from torchrl.envs import EnvBase

__all__ = ["BUILT_IN", "GYM_CELLS", "TASKS", "Task", "get_task", "gym_task", "register_task"]


@dataclass(frozen=True)
class Task:
    """A named environment with the paper's grid resolution for it (docs/algorithm.md, D9);
    the paper's figures name their tasks in :mod:`rrcc_torch.trainers.paper.figures`.

    Attributes:
        name: the task's name, its key in :data:`TASKS` (e.g. ``"crawler-4"``).
        make_env: builds a fresh env of the task from a seed (None or an int >= 0): a TorchRL
            ``EnvBase`` (``CrawlerEnv``, ``ArmEnv`` or the toy ``TargetEnv``).
        cells: cells per axis of the regular grid on each action axis (and each continuous
            state axis): 100 for ``crawler-1`` to ``crawler-3`` and ``arm-4``, 10 for
            ``crawler-4`` and ``arm-8``, 20 for ``target-2``.
        renders: whether ``rrcc render`` can draw the task (an env whose ``render()`` returns
            an RGB frame); False for ``target-2``.
        unit: what one decision step's reward measures, as ``rrcc eval`` reports it:
            ``"cm per decision step"`` for the crawlers, ``"goals reached per decision step"``
            for the arms.
        make_envs: builds ``N`` envs stepped as one from ``(seed, N)``, or None (a
            ``SerialEnv`` of ``make_env``'s; see :meth:`envs`).
        make_render: builds the env ``rrcc render`` draws from a seed, or None (``make_env``'s
            own renders); a gymnasium task's is its env with ``render_mode="rgb_array"``.

    Example:
        >>> from rrcc_torch.trainers import get_task
        >>> task = get_task("crawler-4")
        >>> task.cells, task.unit
        (10, 'cm per decision step')
        >>> env = task.env(seed=0)
        >>> env.action_spec.shape
        torch.Size([8])
        >>> env.close()
    """

    name: str
    make_env: Callable[[int | None], EnvBase]
    cells: int  # regular partition of each action (and continuous state) axis
    renders: bool = True  # its env has render() (an RGB frame), as `rrcc render` needs
    unit: str = "reward per decision step"  # what one step's reward measures (rrcc eval)
    make_envs: Callable[[int | None, int], EnvBase] | None = None  # (seed, n) -> batched env
    make_render: Callable[[int | None], EnvBase] | None = None  # the env rrcc render draws

    def render_env(self, seed: int | None = None) -> EnvBase:
        """The env that ``rrcc render`` draws, seeded ``seed`` (``make_render``, else
        :meth:`env`); its ``render()`` returns an RGB frame ``[H, W, 3]`` uint8.

        Example:
            >>> from rrcc_torch.trainers import get_task
            >>> env = get_task("arm-4").render_env(seed=0)
            >>> _ = env.reset()
            >>> env.render().shape[-1]
            3
            >>> env.close()
        """
        return (self.make_render or self.make_env)(seed)

    def env(self, seed: int | None = None) -> EnvBase:
        """A fresh env of the task (``make_env(seed)``); close it when done.

        Args:
            seed: None or an int >= 0, passed to the env's constructor.

        Returns:
            The env, a TorchRL ``EnvBase`` with ``batch_size []``.

        Raises:
            ValueError: ``seed`` is not None or an int >= 0 (the PyBullet envs check it).

        Example:
            >>> from rrcc_torch.trainers import get_task
            >>> env = get_task("arm-4").env(seed=0)
            >>> env.observation_spec["joint_angles"].shape
            torch.Size([4])
            >>> env.close()
        """
        return self.make_env(seed)

    def envs(self, seed: int | None, num_envs: int) -> EnvBase:
        """``num_envs`` envs of the task stepped as one, env ``i`` seeded ``seed + i``.

        One env is :meth:`env` itself (batch size ``[]``). More are the task's own batched
        env where it has one (``make_envs``: the arms' ``ArmBatchEnv``, gymnasium's
        synchronous vector env), else a TorchRL ``SerialEnv`` of :meth:`env`'s.

        Args:
            seed: None or an int >= 0.
            num_envs: an int >= 1.

        Returns:
            The env, batch size ``[]`` for one env, else ``[num_envs]``.

        Example:
            >>> from rrcc_torch.trainers import get_task
            >>> env = get_task("target-2").envs(seed=0, num_envs=3)
            >>> env.reset()["observation"].shape
            torch.Size([3, 2])
            >>> env.close()
        """
        if num_envs == 1:
            return self.env(seed)
        if self.make_envs is not None:
            return self.make_envs(seed, num_envs)
        from functools import partial

        from torchrl.envs import SerialEnv

        return SerialEnv(num_envs, [partial(self.make_env, None if seed is None else seed + i)
                                    for i in range(num_envs)])


def _crawler(legs: int) -> Callable[[int | None], EnvBase]:
    def make(seed: int | None) -> EnvBase:
        from rrcc_torch.envs import CrawlerEnv

        return CrawlerEnv(legs=legs, seed=seed)

    return make


def _arm(links: int) -> Callable[[int | None], EnvBase]:
    def make(seed: int | None) -> EnvBase:
        from rrcc_torch.envs import ArmEnv

        return ArmEnv(links=links, seed=seed)

    return make


def _arms(links: int) -> Callable[[int | None, int], EnvBase]:
    def make(seed: int | None, num_envs: int) -> EnvBase:
        from rrcc_torch.envs import ArmBatchEnv

        return ArmBatchEnv(links=links, num_envs=num_envs, seed=seed)

    return make


def _target(seed: int | None) -> EnvBase:
    from rrcc_torch.toy import TargetEnv

    return TargetEnv(dim=2, seed=seed)


CRAWL, REACH = "cm per decision step", "goals reached per decision step"  # docs/envs.md
TASKS: dict[str, Task] = {
    "crawler-1": Task("crawler-1", _crawler(1), 100, unit=CRAWL),
    "crawler-2": Task("crawler-2", _crawler(2), 100, unit=CRAWL),
    "crawler-3": Task("crawler-3", _crawler(3), 100, unit=CRAWL),
    "crawler-4": Task("crawler-4", _crawler(4), 10, unit=CRAWL),
    "arm-4": Task("arm-4", _arm(4), 100, unit=REACH, make_envs=_arms(4)),
    "arm-8": Task("arm-8", _arm(8), 10, unit=REACH, make_envs=_arms(8)),
    "target-2": Task("target-2", _target, 20, renders=False,
                     unit="reward (1 at the target) per decision step"),
}
"""The tasks by name: ``crawler-1`` to ``crawler-4``, the crawler with 1 to 4 legs (Sec. 5.1,
rewards in cm per decision step); ``arm-4`` and ``arm-8``, the redundant arm with 4 and 8 links
(Sec. 5.2, rewards count goals reached); ``target-2``, the 2-D toy task
``rrcc_torch.toy.TargetEnv`` (no physics: a few hundred steps train in about a second);
and any registered with :func:`register_task`."""
BUILT_IN = frozenset(TASKS)
"""The names of the built-in tasks (those :func:`register_task` cannot replace)."""


GYM_CELLS = 20  # action (and bounded state) cells per axis on a gymnasium env's task


def _gym_ids() -> set[str]:
    try:
        import gymnasium
    except ImportError:  # pragma: no cover - gymnasium is a dependency
        return set()

    from rrcc_torch.envs import register_gym_envs

    register_gym_envs()
    return set(gymnasium.envs.registry)


def gym_task(env_id: str) -> Task:
    """A task for the gymnasium env ``env_id``, through TorchRL's ``GymEnv``.

    Its env is ``GymEnv(env_id)`` seeded with the run's seed (so that a run resumes exactly
    where the env is deterministic given its seed), and ``num_envs`` of them are gymnasium's
    synchronous vector env (``gymnasium.make_vec``, same-step autoreset) in TorchRL's
    ``GymWrapper``, env ``i`` seeded ``seed + i``; the grid has :data:`GYM_CELLS` cells per
    axis; ``rrcc render`` does not draw it.

    Args:
        env_id: a registered gymnasium id, e.g. ``"Pendulum-v1"``.

    Returns:
        The task, named ``env_id``.

    Raises:
        ValueError: if gymnasium has no env ``env_id``.

    Example:
        >>> from rrcc_torch.trainers.tasks import gym_task
        >>> task = gym_task("Pendulum-v1")
        >>> env = task.env(seed=0)
        >>> env.action_spec.shape, task.cells
        (torch.Size([1]), 20)
        >>> env.close()
    """
    if env_id not in _gym_ids():
        raise ValueError(f"unknown task or gymnasium id {env_id!r}; choose one of "
                         f"{sorted(TASKS)} or a registered gymnasium id such as 'Pendulum-v1'")

    def make(seed: int | None, **kwargs: Any) -> EnvBase:
        from torchrl.envs import GymEnv

        env = GymEnv(env_id, **kwargs)
        if seed is not None:
            env.set_seed(seed)
        return env

    def make_vec(seed: int | None, num_envs: int) -> EnvBase:
        import gymnasium
        from torchrl.envs import ExcludeTransform, GymWrapper

        vec = gymnasium.make_vec(env_id, num_envs=num_envs, vectorization_mode="sync",
                                 vector_kwargs={"autoreset_mode":
                                                gymnasium.vector.AutoresetMode.SAME_STEP})
        torchrl_log = logging.getLogger("torchrl")
        level = torchrl_log.level
        torchrl_log.setLevel(max(level, logging.WARNING))  # its notes on reading info specs
        try:
            env = GymWrapper(vec)
        finally:
            torchrl_log.setLevel(level)
        # the wrapper adds the info entries to the observations: drop them, so that N envs
        # give the entries one env gives (and the same policy codes either)
        info = {key for reader in env.info_dict_reader for key in reader.info_spec.keys(True, True)}
        extra = info & set(env.observation_spec.keys(True, True))
        if extra:
            env = env.append_transform(ExcludeTransform(*sorted(extra)))
        if seed is not None:
            env.set_seed(seed)
        return env

    def make_render(seed: int | None) -> EnvBase:
        import os

        os.environ.setdefault("MUJOCO_GL", "egl")  # MuJoCo's off-screen context, no display
        return make(seed, render_mode="rgb_array")

    return Task(env_id, make, GYM_CELLS, make_envs=make_vec, make_render=make_render)


def register_task(task: Task) -> Task:
    """Add ``task`` to :data:`TASKS` (in this process), so that :func:`train`, checkpoints,
    resume and evaluation find it by name, as gymnasium's ``register`` does for env ids.

    Its ``make_env(seed)`` (and ``make_envs(seed, n)``, if given) should return a TorchRL env;
    it is then seeded with ``seed`` (``set_seed``), so that its runs resume exactly where it is
    deterministic given its seed.

    Args:
        task: the task; its name must not be one of the paper's tasks.

    Returns:
        The task as registered.

    Raises:
        ValueError: if the name is one of the built-in tasks.

    Example:
        >>> from torchrl.envs import GymEnv
        >>> from rrcc_torch.trainers.tasks import Task, get_task, register_task
        >>> _ = register_task(Task("my-pendulum", lambda seed: GymEnv("Pendulum-v1"), 10,
        ...                        renders=False))
        >>> get_task("my-pendulum").cells
        10
        >>> from rrcc_torch.trainers.tasks import TASKS
        >>> del TASKS["my-pendulum"]  # registrations last for the process
    """
    if task.name in BUILT_IN:
        raise ValueError(f"{task.name!r} is a built-in task; register yours under another name")

    def seeded(env: EnvBase, seed: int | None) -> EnvBase:
        if seed is not None:
            env.set_seed(seed)  # a batched env seeds its envs seed, seed + 1, ...
        return env

    def make(seed: int | None) -> EnvBase:
        return seeded(task.make_env(seed), seed)

    make_envs = None if task.make_envs is None else (
        lambda seed, num_envs: seeded(task.make_envs(seed, num_envs), seed))
    TASKS[task.name] = Task(task.name, make, task.cells, task.renders, task.unit, make_envs,
                            task.make_render)
    return TASKS[task.name]


def get_task(name: str) -> Task:
    """The task called ``name``: one of :data:`TASKS`, or a gymnasium env by its id
    (:func:`gym_task`).

    Args:
        name: a key of :data:`TASKS`, e.g. ``"crawler-2"`` or ``"arm-8"``, or a registered
            gymnasium id ``"Name-vN"``, e.g. ``"Pendulum-v1"``.

    Returns:
        The :class:`Task`.

    Raises:
        ValueError: ``name`` is not a known task (the message lists the known ones).

    Example:
        >>> from rrcc_torch.trainers import get_task
        >>> task = get_task("arm-8")
        >>> task.cells, task.unit
        (10, 'goals reached per decision step')
        >>> get_task("arm-5")
        Traceback (most recent call last):
        ...
        ValueError: unknown task 'arm-5'; choose one of [...] or a gymnasium id such as ...
    """
    if name in TASKS:
        return TASKS[name]
    if isinstance(name, str) and name.startswith("env:"):
        raise ValueError(f"task {name!r} is an env that train(env=...) registered in another "
                         "process: register it again in this one (train(env=...) or "
                         "register_task(Task(...))) before resuming or loading its run")
    if isinstance(name, str) and "-v" in name:
        return gym_task(name)  # a gymnasium id ("Name-vN")
    raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)} or a gymnasium id "
                     "such as 'Pendulum-v1'")
