"""Random rectangular coarse coding (Sec. 3, Eq. 6/7) and the regular grid it is compared with.

A feature is a hyper-rectangle in a random subspace of the input (its *sensitive* dimensions);
it is 1 when the input lies inside and ignores the other dimensions. Rectangle edges lie on the
lines of a regular grid of ``cells`` per dimension (Sec. 5.1), so every computation can run on
integer cell indices.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import torch
from torch import nn

from rrcc_torch.backend import TorchBackend, get_backend
from rrcc_torch.checks import (
    TORCH_MAX_SEED,
    as_cell_input,
    as_flag,
    as_float_input,
    as_int,
    as_real,
    as_seed,
    per_dim,
)

__all__ = ["EDGES", "RectangularCoarseCoding", "RegularGridCoding"]

EDGES = ("inside", "even")  # where rectangles may start: wholly inside the box, or clipped

Bounds = float | Sequence[float] | torch.Tensor
MAX_INT64 = 2**63 - 1  # the largest feature count whose indices fit a LongTensor


def _entries(value: Any, name: str) -> int:
    """Number of entries of a bound or cell count: a number or a 1-D sequence/tensor of numbers,
    else ``ValueError`` naming ``name`` (a 2-D ``low`` is refused, not flattened)."""
    try:
        t = torch.as_tensor(value)
    except (TypeError, ValueError, RuntimeError) as err:
        raise ValueError(f"{name} must be a number or a 1-D sequence of numbers, got "
                         f"{value!r}") from err
    if t.ndim > 1:
        raise ValueError(f"{name} must be a number or a 1-D sequence of numbers, got shape "
                         f"{tuple(t.shape)}")
    if t.is_complex():
        raise ValueError(f"{name} must hold real numbers, got {value!r}")
    return t.numel()


class _GridCoding(nn.Module):
    """Shared part of the codings: the input box, its regular grid, and the input checks."""

    low: torch.Tensor
    high: torch.Tensor
    cells: torch.Tensor

    def __init__(self, low: Bounds, high: Bounds, cells: int | Sequence[int] | torch.Tensor,
                 backend: str | TorchBackend = "auto"):
        super().__init__()
        self.backend = get_backend(backend)  # where the hot loops run (rrcc_torch.backend)
        dim = max(_entries(b, name) for b, name in ((low, "low"), (high, "high"),
                                                    (cells, "cells")))
        if dim == 0:
            raise ValueError("low, high and cells must have at least one entry")
        low_t = per_dim(low, dim, "low", torch.float32)
        high_t = per_dim(high, dim, "high", torch.float32)
        cells_t = per_dim(cells, dim, "cells", torch.long)
        if not (torch.isfinite(low_t).all() and torch.isfinite(high_t).all()):
            raise ValueError("low and high must be finite")
        if (high_t <= low_t).any():
            raise ValueError("high must be greater than low on every dimension")
        if (cells_t < 1).any():
            raise ValueError("cells must be >= 1 on every dimension")
        width = high_t - low_t
        if not torch.isfinite(width).all():  # the scale would be 0: every input in one cell
            raise ValueError(f"high - low overflows float32 on some dimension (got "
                             f"{width.tolist()}); the input box must be narrower")
        scale = cells_t / width  # cells per input unit
        if not torch.isfinite(scale).all():
            raise ValueError(f"cells / (high - low) overflows float32 on some dimension "
                             f"(high - low = {width.tolist()}); the input box must be wider")
        self.register_buffer("low", low_t)
        self.register_buffer("high", high_t)
        self.register_buffer("cells", cells_t)
        self.register_buffer("scale", scale)
        self._in_dim = dim  # a plain int: read on every call

    @property
    def in_dim(self) -> int:
        """``d``, the number of input dimensions."""
        return self._in_dim

    def cell_index(self, x: torch.Tensor) -> torch.Tensor:
        """Grid cell of each input component, ``[*B, d]`` long.

        Values outside ``[low, high]`` are clamped to the boundary cell.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite.

        Returns:
            The cell index of each component, ``[*B, d]`` long, in ``[0, cells)`` per axis.

        Raises:
            ValueError: if ``x`` is not a floating tensor ``[*B, d]`` or holds NaN or inf.
        """
        x = as_float_input(x, self.in_dim).to(torch.float32)
        f = ((x - self.low) * self.scale).clamp_min(0)  # clamped before the long: no overflow
        return torch.floor(torch.minimum(f, (self.cells - 1).to(f.dtype))).long()

    def cell_centres(self, cells: torch.Tensor, check: bool = True) -> torch.Tensor:
        """Centre of grid cells ``[*B, d]`` (long) in input units, float32.

        Args:
            cells: cell indices ``[*B, d]``, an integer dtype, ``0 <= cell < cells`` per axis.
            check: check ``cells``' dtype, shape and range; ``False`` skips that for cells
                known to be valid. Defaults to ``True``.

        Returns:
            The centre of each cell in input units, ``[*B, d]`` float32.

        Raises:
            ValueError: with ``check``, if ``cells`` are not integer cells ``[*B, d]`` on the
                grid.
        """
        if check:
            cells = as_cell_input(cells, self.cells)
        return self.backend.cell_centres(self, cells)


class RectangularCoarseCoding(_GridCoding):
    """Sparse binary features from random hyper-rectangles (Sec. 3, Eq. 6/7; D1, D2).

    Each of the ``n_features`` rectangles picks ``k`` sensitive dimensions (``k`` uniform in
    ``1..max_sensitive``) and on each an interval of whole grid cells, sized so that the expected
    activation under uniform input is ``activation``. Dimensions with few cells (binary inputs
    such as touch sensors are dimensions with ``cells=2``) are sized first and the finest
    dimension last, so the finest one absorbs the rounding of the others; widths are rounded
    stochastically, which makes the expected activation exact.

    With ``complement=True`` the output has ``2T`` features (Eq. 6/7): ``f_j`` and ``1 - f_j``,
    so exactly ``T`` are active for every input and :meth:`forward` returns their indices as a
    fixed-size ``[*B, T]`` LongTensor (``j`` when ``f_j = 1``, else ``T + j``).

    Inputs outside ``[low, high]`` are clamped to the boundary cell. Bad input (wrong last
    dimension, integer dtype, NaN or inf) raises ``ValueError``.

    Args:
        low: the lower corner of the input box, in input units: a scalar (every dimension) or a
            per-dimension sequence/tensor, finite (stored as float32). The input dimension
            ``d`` is the largest number of entries of ``low``, ``high`` and ``cells``.
        high: the upper corner of the input box, like ``low``; ``high > low`` on every
            dimension.
        n_features: ``T``, the number of rectangles (an int >= 1). Defaults to ``200``.
        cells: grid cells per dimension (an int >= 1, or one per dimension); rectangle edges
            lie on grid lines. Defaults to ``100``.
        activation: expected fraction of inputs inside a rectangle under uniform input, in
            ``(0, 1)``. Defaults to ``0.1``.
        max_sensitive: the largest number of sensitive dimensions per rectangle, in
            ``[1, d]``. Defaults to ``None``: ``min(d, 4)``.
        complement: add the complement features of Eq. 6/7. Defaults to ``True``.
        seed: seed of the rectangles (an int in ``[0, 2**64 - 1]``, what torch's generators
            take); ``None`` draws from torch's global generator. Defaults to ``None``.
        edges: where a rectangle may start on a sensitive dimension: ``"inside"`` (the paper's:
            wholly inside the box, so a cell at the box's edge lies in about half as many
            rectangles as one in the middle) or ``"even"`` (it may start up to ``width - 1``
            cells before the box and is clipped to it, so every cell lies in a rectangle
            equally often; clipped rectangles are narrower). Defaults to ``"inside"``.
        backend: where the coding runs, ``"auto"``, ``"numba"`` or ``"torch"`` (or a backend
            of :mod:`rrcc_torch.backend`): the same indices either way. Defaults to
            ``"auto"``: numba where it imports.

    Raises:
        ValueError: if an argument is out of its range (``high <= low`` on some dimension,
            bounds that are not finite, a bound or cell count with the wrong number of
            entries, ...).

    The rectangles (``lower``/``upper`` cell bounds, inclusive/exclusive) are buffers, so they
    travel in the ``state_dict``.

    Example:
        >>> import torch
        >>> from rrcc_torch import RectangularCoarseCoding
        >>> coding = RectangularCoarseCoding(low=[0.0, 0.0], high=[1.0, 1.0], n_features=200,
        ...                                  cells=100, seed=0)
        >>> x = torch.rand(5, 3, 2)
        >>> coding(x).shape          # active indices, exactly T per input
        torch.Size([5, 3, 200])
        >>> coding.dense(x).sum(-1)[0, 0].item()
        200.0
    """

    lower: torch.Tensor
    upper: torch.Tensor

    def __init__(
        self,
        low: Bounds,
        high: Bounds,
        n_features: int = 200,
        cells: int | Sequence[int] | torch.Tensor = 100,
        activation: float = 0.1,
        max_sensitive: int | None = None,
        complement: bool = True,
        seed: int | None = None,
        backend: str | TorchBackend = "auto",
        edges: str = "inside",
    ):
        super().__init__(low, high, cells, backend)
        dim = self.in_dim
        if edges not in EDGES:
            raise ValueError(f"unknown edges {edges!r}; choose one of {list(EDGES)}")
        self.edges = edges
        self.n_features = as_int(n_features, "n_features")
        self.activation = as_real(activation, "activation", above=0.0, below=1.0)
        self.max_sensitive = as_int(min(dim, 4) if max_sensitive is None else max_sensitive,
                                    "max_sensitive", 1, dim)
        self.complement = as_flag(complement, "complement")
        seed = as_seed(seed, maximum=TORCH_MAX_SEED)
        gen = torch.Generator().manual_seed(seed) if seed is not None else None
        lower, upper = self._draw_rectangles(gen)
        self.register_buffer("lower", lower)
        self.register_buffer("upper", upper)

    def _draw_rectangles(self, gen: torch.Generator | None) -> tuple[torch.Tensor, torch.Tensor]:
        dim, cells = self.in_dim, self.cells.tolist()
        lower = torch.zeros(self.n_features, dim, dtype=torch.long)
        upper = self.cells.expand(self.n_features, dim).clone()
        # "fine" dimensions can carry the whole target activation on their own
        fine = [i for i in range(dim) if cells[i] * self.activation >= 1.0]

        def rand() -> float:
            return torch.rand((), generator=gen).item()

        def randint(high: int) -> int:  # uniform in [0, high)
            return int(torch.randint(high, (), generator=gen).item())

        for j in range(self.n_features):
            k = 1 + randint(self.max_sensitive)
            dims = torch.randperm(dim, generator=gen)[:k].tolist()
            if fine and not any(i in fine for i in dims):
                spare = [i for i in fine if i not in dims]
                dims[-1] = spare[randint(len(spare))]
            dims.sort(key=lambda i: cells[i])  # coarse first, finest last
            target = self.activation
            for pos, i in enumerate(dims):
                remaining = len(dims) - pos
                share = target ** (1.0 / remaining)  # this dimension's fraction of the box
                want = share * cells[i]
                width = int(want) + (1 if rand() < want - int(want) else 0)  # stochastic rounding
                width = min(max(width, 1), cells[i])
                if self.edges == "inside":
                    start = randint(cells[i] - width + 1)
                    lower[j, i], upper[j, i] = start, start + width
                else:  # every cell equally often inside: start before the box, then clip
                    start = randint(cells[i] + width - 1) - (width - 1)
                    lower[j, i], upper[j, i] = max(start, 0), min(start + width, cells[i])
                target = min(target * cells[i] / width, 1.0)
        return lower, upper

    @property
    def out_features(self) -> int:
        """Length of the dense feature vector: ``2T`` with complements, else ``T``."""
        return 2 * self.n_features if self.complement else self.n_features

    @property
    def sensitive(self) -> torch.Tensor:
        """``[T, d]`` bool: which dimensions each rectangle is sensitive to."""
        return (self.lower > 0) | (self.upper < self.cells)

    def active_from_cells(self, cells: torch.Tensor, check: bool = True) -> torch.Tensor:
        """``f_j`` for inputs given as grid cells ``[*B, d]`` (integer): ``[*B, T]`` bool.

        Cells must lie on the grid (``0 <= cell < cells`` per axis), else ``ValueError``;
        ``check=False`` skips that check for cells known to be valid.

        Args:
            cells: cell indices ``[*B, d]``, an integer dtype.
            check: check ``cells``' dtype, shape and range. Defaults to ``True``.

        Returns:
            Whether each rectangle contains each input, ``[*B, T]`` bool.

        Raises:
            ValueError: with ``check``, if ``cells`` are not integer cells ``[*B, d]`` on the
                grid.
        """
        if check:
            cells = as_cell_input(cells, self.cells)
        return self.backend.active_from_cells(self, cells)

    def active(self, x: torch.Tensor) -> torch.Tensor:
        """``f_j(x)`` for all rectangles: ``[*B, T]`` bool.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite; values outside ``[low, high]`` are
                clamped to the boundary cell.

        Returns:
            Whether each rectangle contains each input, ``[*B, T]`` bool.

        Raises:
            ValueError: if ``x`` is not a floating tensor ``[*B, d]`` or holds NaN or inf.
        """
        return self.active_from_cells(self.cell_index(x), check=False)  # on the grid

    def indices_from_active(self, active: torch.Tensor) -> torch.Tensor:
        """Active feature indices of Eq. 6/7 from the rectangle activity ``[*B, T]``.

        Args:
            active: whether each rectangle is active, ``[*B, T]`` bool (as :meth:`active`
                returns it).

        Returns:
            The index of each rectangle's active feature, ``[*B, T]`` long: ``j`` where
                rectangle ``j`` is active, else ``T + j`` (its complement).
        """
        j = torch.arange(self.n_features, device=active.device)
        return torch.where(active, j, j + self.n_features)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Indices of the ``T`` active features of Eq. 6/7, ``[*B, T]`` long.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite; values outside ``[low, high]`` are
                clamped to the boundary cell.

        Returns:
            The active feature indices, ``[*B, T]`` long: ``j`` where rectangle ``j``
                contains the input, else ``T + j``.

        Raises:
            ValueError: with ``complement=False`` (the number of active features varies:
                use :meth:`active` or :meth:`dense`), or if ``x`` is not a floating tensor
                ``[*B, d]`` or holds NaN or inf.
        """
        if not self.complement:
            raise ValueError(
                "forward returns a fixed number of active indices only with complement=True; "
                "use active() or dense() for complement=False"
            )
        x = as_float_input(x, self.in_dim, finite=False)
        return self.backend.indices(self, x)

    def indices_from_cells(self, cells: torch.Tensor, check: bool = True) -> torch.Tensor:
        """Indices of the active features of Eq. 6/7 for inputs given as grid cells ``[*B, d]``
        (integer), ``[*B, T]`` long.

        Cells must lie on the grid (``0 <= cell < cells`` per axis), else ``ValueError``;
        ``check=False`` skips that check for cells known to be valid.

        Args:
            cells: cell indices ``[*B, d]``, an integer dtype.
            check: check ``cells``' dtype, shape and range. Defaults to ``True``.

        Returns:
            The active feature indices, ``[*B, T]`` long: ``j`` where rectangle ``j``
                contains the cell, else ``T + j``.

        Raises:
            ValueError: with ``check``, if ``cells`` are not integer cells ``[*B, d]`` on the
                grid.
        """
        if check:
            cells = as_cell_input(cells, self.cells)
        return self.backend.indices_from_cells(self, cells)

    def dense(self, x: torch.Tensor) -> torch.Tensor:
        """The 0/1 feature vector ``[*B, 2T]`` (``[*B, T]`` without complements), float32.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite; values outside ``[low, high]`` are
                clamped to the boundary cell.

        Returns:
            ``[f, 1 - f]`` along the last dimension, ``[*B, 2T]`` float32 (``f``, ``[*B, T]``,
                with ``complement=False``).

        Raises:
            ValueError: if ``x`` is not a floating tensor ``[*B, d]`` or holds NaN or inf.
        """
        f = self.active(x).float()
        return torch.cat([f, 1.0 - f], dim=-1) if self.complement else f

    def extra_repr(self) -> str:
        """The coding's sizes and settings, for ``repr``."""
        return (
            f"in_dim={self.in_dim}, n_features={self.n_features}, activation={self.activation}, "
            f"max_sensitive={self.max_sensitive}, complement={self.complement}"
        )


class RegularGridCoding(_GridCoding):
    """One-hot coding on a regular grid, the baseline of Fig. 2.

    Every grid cell is a feature; exactly one is active per input. Same interface as
    :class:`RectangularCoarseCoding`: :meth:`forward` returns the active index ``[*B, 1]`` and
    :meth:`dense` the one-hot vector ``[*B, prod(cells)]``. Cells are numbered row-major (the
    last dimension varies fastest); inputs outside ``[low, high]`` are clamped to the boundary
    cell.

    Args:
        low: the lower corner of the input box, in input units: a scalar (every dimension) or a
            per-dimension sequence/tensor, finite (stored as float32). The input dimension
            ``d`` is the largest number of entries of ``low``, ``high`` and ``cells``.
        high: the upper corner of the input box, like ``low``; ``high > low`` on every
            dimension.
        cells: grid cells per dimension (an int >= 1, or one per dimension).
        backend: where the coding runs (see :class:`RectangularCoarseCoding`). Defaults to
            ``"auto"``.

    Raises:
        ValueError: if an argument is out of its range, or if ``prod(cells)`` exceeds
            ``2**63 - 1`` (a LongTensor index).

    Example:
        >>> import torch
        >>> from rrcc_torch import RegularGridCoding
        >>> grid = RegularGridCoding(low=0.0, high=1.0, cells=[4, 4])
        >>> grid(torch.tensor([[0.1, 0.9]]))
        tensor([[3]])
        >>> grid.out_features
        16
    """

    strides: torch.Tensor

    def __init__(self, low: Bounds, high: Bounds, cells: int | Sequence[int] | torch.Tensor,
                 backend: str | TorchBackend = "auto"):
        super().__init__(low, high, cells, backend)
        total = math.prod(self.cells.tolist())
        if total > MAX_INT64:  # the cell indices (and out_features) would wrap in int64
            raise ValueError(f"the grid has prod(cells) = {total} cells, more than a LongTensor "
                             f"index holds (2**63 - 1); use fewer cells")
        strides = torch.ones_like(self.cells)
        for i in range(self.in_dim - 2, -1, -1):
            strides[i] = strides[i + 1] * self.cells[i + 1]
        self.register_buffer("strides", strides)

    @classmethod
    def with_features(cls, low: Bounds, high: Bounds, n_features: int, dim: int
                      ) -> RegularGridCoding:
        """A grid of ``m**dim`` cells with ``m = round(n_features ** (1/dim))`` (at least 1);
        ``n_features`` and ``dim`` must be ints >= 1.

        Args:
            low: the lower corner of the input box: a scalar or ``dim`` values.
            high: the upper corner of the input box: a scalar or ``dim`` values.
            n_features: the wanted number of features (an int >= 1); the grid has about as
                many.
            dim: ``d``, the number of input dimensions (an int >= 1).

        Returns:
            The coding, with ``m`` cells on each of the ``dim`` dimensions.

        Raises:
            ValueError: if ``n_features`` or ``dim`` is not an int >= 1, or the bounds do not
                fit ``dim``.
        """
        n_features = as_int(n_features, "n_features")
        dim = as_int(dim, "dim")
        m = max(1, round(n_features ** (1.0 / dim)))
        return cls(per_dim(low, dim, "low", torch.float32),
                   per_dim(high, dim, "high", torch.float32), m)

    @property
    def out_features(self) -> int:
        """Length of the one-hot feature vector: ``prod(cells)``."""
        return int(self.cells.prod().item())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Index of the active cell, ``[*B, 1]`` long.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite.

        Returns:
            The row-major index of each input's cell, ``[*B, 1]`` long, in
                ``[0, prod(cells))``.

        Raises:
            ValueError: if ``x`` is not a floating tensor ``[*B, d]`` or holds NaN or inf.
        """
        return (self.cell_index(x) * self.strides).sum(-1, keepdim=True)

    def dense(self, x: torch.Tensor) -> torch.Tensor:
        """One-hot features ``[*B, prod(cells)]``, float32.

        Args:
            x: inputs ``[*B, d]``, a floating dtype, finite.

        Returns:
            A 1 at each input's cell and 0 elsewhere, ``[*B, prod(cells)]`` float32.

        Raises:
            ValueError: if ``x`` is not a floating tensor ``[*B, d]`` or holds NaN or inf.
        """
        return torch.nn.functional.one_hot(self(x).squeeze(-1), self.out_features).float()
