"""PyBullet environments of the paper (Sec. 5), installed as ``rrcc_torch.envs``."""
