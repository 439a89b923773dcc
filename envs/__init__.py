"""PyBullet environments of the paper (Sec. 5), installed as ``rrcc_torch.envs``."""

from .arm import ArmEnv
from .crawler import CrawlerEnv

__all__ = ["ArmEnv", "CrawlerEnv"]
