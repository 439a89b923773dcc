"""Online trainers, experiments and the ``rrcc`` CLI, installed as ``rrcc_torch.trainers``."""
