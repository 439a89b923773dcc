"""Input checks shared by the modules: bad input gets a ValueError that names the problem."""

from __future__ import annotations

from collections.abc import Sequence

import torch


def as_float_input(x: torch.Tensor, dim: int, name: str = "input", finite: bool = True
                   ) -> torch.Tensor:
    """Return ``x`` as a floating tensor ``[*B, dim]``, or raise ``ValueError`` naming the problem.

    Rejects non-tensors, integer or boolean dtypes (floats are needed), a wrong last dimension,
    and (unless ``finite=False``, for callers that check it themselves) NaN or infinite entries.
    """
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    if not x.is_floating_point():
        raise ValueError(
            f"{name} has dtype {x.dtype}; a floating dtype is needed (cast with .float())"
        )
    if x.ndim == 0 or x.shape[-1] != dim:
        raise ValueError(
            f"{name} must have shape [*batch, {dim}], got {tuple(x.shape)} "
            f"(wrong last dimension)"
        )
    if finite and not torch.isfinite(x).all():
        bad = "NaN" if torch.isnan(x).any() else "inf"
        raise ValueError(f"{name} contains {bad} values")
    return x


def as_cell_input(cells: torch.Tensor, n_cells: torch.Tensor, name: str = "cells") -> torch.Tensor:
    """Return integer cell indices ``[*B, D]`` after checking dtype, shape and range."""
    dim = n_cells.numel()
    if not isinstance(cells, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(cells).__name__}")
    if cells.is_floating_point() or cells.dtype == torch.bool:
        raise ValueError(f"{name} has dtype {cells.dtype}; integer cell indices are needed")
    if cells.ndim == 0 or cells.shape[-1] != dim:
        raise ValueError(f"{name} must have shape [*batch, {dim}], got {tuple(cells.shape)}")
    if (cells < 0).any() or (cells >= n_cells).any():
        raise ValueError(f"{name} holds indices outside [0, cells) on some axis")
    return cells.long()


def per_dim(value: float | int | Sequence | torch.Tensor, dim: int, name: str,
            dtype: torch.dtype) -> torch.Tensor:
    """Broadcast a scalar or per-dimension sequence to a 1-D tensor of length ``dim``."""
    t = torch.as_tensor(value, dtype=dtype).flatten()
    if t.numel() == 1:
        t = t.expand(dim).clone()
    if t.numel() != dim:
        raise ValueError(f"{name} must be a scalar or have {dim} entries, got {t.numel()}")
    return t
