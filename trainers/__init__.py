"""Online trainers, experiments and the ``rrcc`` CLI, installed as ``rrcc_torch.trainers``."""

from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint
from rrcc_torch.trainers.evaluate import (
    average_reward,
    load_policy,
    load_pretrained,
    pretrained_manifest,
    pretrained_names,
)
from rrcc_torch.trainers.online import (
    ALGOS,
    ResumeError,
    TrainConfig,
    TrainResult,
    make_agent,
    train,
)
from rrcc_torch.trainers.tasks import TASKS, Task, get_task

__all__ = [
    "ALGOS",
    "TASKS",
    "CheckpointError",
    "ResumeError",
    "average_reward",
    "load_policy",
    "load_pretrained",
    "pretrained_manifest",
    "pretrained_names",
    "Task",
    "TrainConfig",
    "TrainResult",
    "get_task",
    "load_checkpoint",
    "make_agent",
    "train",
]
