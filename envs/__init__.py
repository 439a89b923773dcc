"""PyBullet environments of the paper (Sec. 5), installed as ``rrcc_torch.envs``.

* ``CrawlerEnv`` — the several-legged crawling robot (Sec. 5.1), 1-4 legs.
* ``ArmEnv`` — the planar redundant-arm reaching task (Sec. 5.2), K >= 2 links (paper: 4, 8).
* ``ArmBatchEnv`` — ``num_envs`` such arms stepped as one TorchRL env (``batch_size [N]``).

Importing this package registers the gymnasium ids ``rrcc/Crawler-v0`` (kwarg ``legs``) and
``rrcc/Arm-v0`` (kwarg ``links``).
"""

from .arm import ArmEnv
from .arm_batch import ArmBatchEnv
from .crawler import CrawlerEnv
from .gym_api import register_gym_envs

register_gym_envs()

__all__ = ["ArmBatchEnv", "ArmEnv", "CrawlerEnv", "register_gym_envs"]
