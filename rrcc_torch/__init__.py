"""rrcc-torch: random rectangular coarse coding, Gibbs-sampled Boltzmann policies and the
natural-gradient actor-critic of Kimura's paper, as TorchRL modules."""

__version__ = "0.1.0"
