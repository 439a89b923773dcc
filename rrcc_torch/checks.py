"""Input checks shared by the modules: bad input gets a ValueError that names the problem."""

from __future__ import annotations

import math
import numbers
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:  # the scalar checks run without torch (the CLI's help imports them)
    import torch

MAX_SEED = 2**62  # a user's seed: from_specs seeds its codings with 3 * seed + k, below 2**64
TORCH_MAX_SEED = 2**64 - 1  # what torch.Generator.manual_seed takes: the codings' own seeds


def as_int(value: Any, name: str, minimum: int = 1, maximum: int | None = None,
           span: str | None = None) -> int:
    """``value`` as an ``int`` in ``[minimum, maximum]`` (a Python or NumPy integer, not a bool,
    a float such as 2.5 or a string such as '20'), else ``ValueError`` naming ``name`` (``span``:
    the allowed range as the message states it)."""
    ok = isinstance(value, numbers.Integral) and not isinstance(value, bool)
    if ok and minimum <= int(value) and (maximum is None or int(value) <= maximum):
        return int(value)
    span = span or (f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]")
    raise ValueError(f"{name} must be an int {span}, got {value!r}")


def as_cells(value: Any, name: str = "cells") -> int | tuple[int, ...]:
    """Grid cells: one int >= 1 for every axis, or a non-empty sequence of them, one per axis
    (returned as a tuple), else ``ValueError`` naming ``name``."""
    if isinstance(value, Sequence) and not isinstance(value, str):
        if len(value) == 0:
            raise ValueError(f"{name} must be an int >= 1 or one per axis, got an empty list")
        return tuple(as_int(v, f"{name}[{i}]") for i, v in enumerate(value))
    return as_int(value, name)


def as_real(value: Any, name: str, *, above: float | None = None, at_least: float | None = None,
            below: float | None = None, at_most: float | None = None) -> float:
    """``value`` as a finite ``float`` within the given bounds, else ``ValueError`` naming
    ``name`` (NaN, inf, strings and bools are refused)."""
    ok = isinstance(value, numbers.Real) and not isinstance(value, bool)
    x = float(value) if ok else math.nan
    ok = ok and math.isfinite(x) and (above is None or x > above) and (
        at_least is None or x >= at_least) and (below is None or x < below) and (
        at_most is None or x <= at_most)
    if ok:
        return x
    bounds = [f"> {above:g}" if above is not None else "",
              f">= {at_least:g}" if at_least is not None else "",
              f"< {below:g}" if below is not None else "",
              f"<= {at_most:g}" if at_most is not None else ""]
    wanted = " and ".join(b for b in bounds if b)
    raise ValueError(f"{name} must be a finite number{' ' + wanted if wanted else ''}, "
                     f"got {value!r}")


def as_flag(value: Any, name: str) -> bool:
    """``value`` as a ``bool`` (Python or NumPy bool only: a string such as ``'no'`` is
    refused rather than read as True)."""
    if _is_bool(value):
        return bool(value)
    raise ValueError(f"{name} must be True or False, got {value!r}")


def _is_bool(value: Any) -> bool:
    """A Python or NumPy bool."""
    return isinstance(value, bool) or type(value).__name__ == "bool_"


def as_repeats(value: Any, name: str = "uniform_on_repeat") -> int:
    """A count of repeats, an int >= 0; ``True``/``False`` read as 1/0 (the option was a
    flag before it was a count, and saved configs hold flags)."""
    if _is_bool(value):
        return int(bool(value))
    return as_int(value, name, minimum=0)


def as_seed(value: Any, name: str = "seed", optional: bool = True,
            maximum: int = MAX_SEED) -> int | None:
    """An int in ``[0, maximum]`` (or ``None`` where ``optional``), else ``ValueError``;
    ``maximum`` is ``MAX_SEED`` (2**62) or ``TORCH_MAX_SEED`` (2**64 - 1)."""
    if value is None and optional:
        return None
    span = {MAX_SEED: "in [0, 2**62]", TORCH_MAX_SEED: "in [0, 2**64 - 1]"}.get(maximum)
    return as_int(value, name, 0, maximum, span)


def as_float_input(x: torch.Tensor, dim: int, name: str = "input", finite: bool = True
                   ) -> torch.Tensor:
    """Return ``x`` as a floating tensor ``[*B, dim]``, or raise ``ValueError`` naming the problem.

    Rejects non-tensors, integer or boolean dtypes (floats are needed), a wrong last dimension,
    and (unless ``finite=False``, for callers that check it themselves) NaN or infinite entries.
    """
    import torch
    if not isinstance(x, torch.Tensor):
        raise ValueError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    x = x.detach()  # the codings are piecewise constant: nothing to differentiate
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
    import torch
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
    """Broadcast a scalar or per-dimension sequence to a 1-D tensor of length ``dim``
    (for an integer ``dtype`` the values must be whole: 2.5 cells is an error, not 2)."""
    import torch
    try:
        raw = torch.as_tensor(value)
    except (TypeError, ValueError, RuntimeError) as err:
        raise ValueError(f"{name} must be a number or a sequence of numbers, got "
                         f"{value!r}") from err
    if not dtype.is_floating_point and (raw.dtype == torch.bool or (
            raw.is_floating_point() and not torch.equal(raw, raw.round()))):
        raise ValueError(f"{name} must hold whole numbers, got {value!r}")
    t = raw.to(dtype).flatten()
    if t.numel() == 1:
        t = t.expand(dim).clone()
    if t.numel() != dim:
        raise ValueError(f"{name} must be a scalar or have {dim} entries, got {t.numel()}")
    return t
