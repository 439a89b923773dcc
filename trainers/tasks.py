"""The tasks the trainers know: the paper's testbeds (Sec. 5) and a fast toy task."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:  # the CLI's help reads the task names without importing torchrl
    from torchrl.envs import EnvBase

__all__ = ["TASKS", "Task", "get_task"]


@dataclass(frozen=True)
class Task:
    """A named environment with the paper's grid resolution for it (D9); the paper's figures
    name their tasks in :mod:`rrcc_torch.trainers.paper.figures`.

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

    def env(self, seed: int | None = None) -> EnvBase:
        return self.make_env(seed)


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


def _target(seed: int | None) -> EnvBase:
    from rrcc_torch.toy import TargetEnv

    return TargetEnv(dim=2, seed=seed)


CRAWL, REACH = "cm per decision step", "goals reached per decision step"  # docs/envs.md
TASKS: dict[str, Task] = {
    "crawler-1": Task("crawler-1", _crawler(1), 100, unit=CRAWL),
    "crawler-2": Task("crawler-2", _crawler(2), 100, unit=CRAWL),
    "crawler-3": Task("crawler-3", _crawler(3), 100, unit=CRAWL),
    "crawler-4": Task("crawler-4", _crawler(4), 10, unit=CRAWL),
    "arm-4": Task("arm-4", _arm(4), 100, unit=REACH),
    "arm-8": Task("arm-8", _arm(8), 10, unit=REACH),
    "target-2": Task("target-2", _target, 20, renders=False,
                     unit="reward (1 at the target) per decision step"),
}


def get_task(name: str) -> Task:
    """The task called ``name``; ``ValueError`` naming the known tasks otherwise."""
    if name not in TASKS:
        raise ValueError(f"unknown task {name!r}; choose one of {sorted(TASKS)}")
    return TASKS[name]
