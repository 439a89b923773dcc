"""Online trainers, experiments and the ``rrcc`` CLI, installed as ``rrcc_torch.trainers``.

Names are imported on first use, so that ``rrcc --help`` answers without loading torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint
    from rrcc_torch.trainers.config import ALGOS, TrainConfig
    from rrcc_torch.trainers.evaluate import (
        average_reward,
        load_policy,
        load_pretrained,
        pretrained_manifest,
        pretrained_names,
    )
    from rrcc_torch.trainers.grid import run_grid
    from rrcc_torch.trainers.loop import OnlineLoop
    from rrcc_torch.trainers.online import (
        ResumeError,
        RunFolderError,
        TrainResult,
        make_agent,
        train,
    )
    from rrcc_torch.trainers.sweep import Storage, SweepError
    from rrcc_torch.trainers.tasks import TASKS, Task, get_task

_HOMES = {
    "ALGOS": "config", "TrainConfig": "config",
    "CheckpointError": "checkpoint", "load_checkpoint": "checkpoint",
    "average_reward": "evaluate", "load_policy": "evaluate", "load_pretrained": "evaluate",
    "pretrained_manifest": "evaluate", "pretrained_names": "evaluate",
    "ResumeError": "online", "RunFolderError": "online", "TrainResult": "online",
    "make_agent": "online", "train": "online", "OnlineLoop": "loop",
    "TASKS": "tasks", "Task": "tasks", "get_task": "tasks",
    "run_grid": "grid", "Storage": "sweep", "SweepError": "sweep",
}
__all__ = sorted(_HOMES)


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        module = importlib.import_module(f"rrcc_torch.trainers.{_HOMES[name]}")
        value = getattr(module, name)
        globals()[name] = value
        return value
    raise AttributeError(f"module 'rrcc_torch.trainers' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
