"""rrcc-torch: random rectangular coarse coding, Gibbs-sampled Boltzmann policies and the
natural-gradient actor-critic of Kimura's paper, as TorchRL modules.

The classes are imported on first use (``from rrcc_torch import NGACLoss`` works as usual), so
that ``rrcc --help`` and other torch-free entry points start without loading torch.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from rrcc_torch.coding import RectangularCoarseCoding, RegularGridCoding
    from rrcc_torch.gibbs import GibbsSampler
    from rrcc_torch.ngac import NGACLoss
    from rrcc_torch.ngac_lambda import NGACLambdaLoss
    from rrcc_torch.policy import GibbsBoltzmannPolicy, QBoltzmannPolicy
    from rrcc_torch.qlearning import QLearningLoss

_HOMES = {
    "GibbsBoltzmannPolicy": "rrcc_torch.policy",
    "GibbsSampler": "rrcc_torch.gibbs",
    "NGACLambdaLoss": "rrcc_torch.ngac_lambda",
    "NGACLoss": "rrcc_torch.ngac",
    "QBoltzmannPolicy": "rrcc_torch.policy",
    "QLearningLoss": "rrcc_torch.qlearning",
    "RectangularCoarseCoding": "rrcc_torch.coding",
    "RegularGridCoding": "rrcc_torch.coding",
}
__all__ = sorted(_HOMES)
__version__ = "0.1.0"


def __getattr__(name: str) -> Any:
    if name in _HOMES:
        value = getattr(importlib.import_module(_HOMES[name]), name)
        globals()[name] = value  # later look-ups skip this function
        return value
    raise AttributeError(f"module 'rrcc_torch' has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
