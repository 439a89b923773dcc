"""rrcc-torch: random rectangular coarse coding, Gibbs-sampled Boltzmann policies and the
natural-gradient actor-critic of Kimura's paper, as TorchRL modules."""

from rrcc_torch.coding import RectangularCoarseCoding, RegularGridCoding
from rrcc_torch.gibbs import GibbsSampler
from rrcc_torch.ngac import NGACLoss
from rrcc_torch.policy import GibbsBoltzmannPolicy, QBoltzmannPolicy
from rrcc_torch.qlearning import QLearningLoss

__all__ = [
    "GibbsBoltzmannPolicy",
    "GibbsSampler",
    "NGACLoss",
    "QBoltzmannPolicy",
    "QLearningLoss",
    "RectangularCoarseCoding",
    "RegularGridCoding",
]
__version__ = "0.1.0"
