"""Online trainers, experiments and the ``rrcc`` CLI, installed as ``rrcc_torch.trainers``."""

from rrcc_torch.trainers.checkpoint import CheckpointError, load_checkpoint
from rrcc_torch.trainers.online import ALGOS, TrainConfig, TrainResult, make_agent, train
from rrcc_torch.trainers.tasks import TASKS, Task, get_task

__all__ = [
    "ALGOS",
    "TASKS",
    "CheckpointError",
    "Task",
    "TrainConfig",
    "TrainResult",
    "get_task",
    "load_checkpoint",
    "make_agent",
    "train",
]
