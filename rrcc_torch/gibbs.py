"""Gibbs sampling of a Boltzmann distribution over a regular action grid (Sec. 4.2, Eq. 9).

The distribution is ``P(a) ∝ exp(scale · Σ_k g_k(a) v_k)`` where ``g_k`` are the rectangles of
an action :class:`~rrcc_torch.coding.RectangularCoarseCoding` and ``v`` a per-state weight
vector (for Eq. 8, ``v_k = (u_k - u_{T+k}) / (T_s T_a)`` with ``u = F(s)ᵀθ``; the complement
features only add a constant). The joint grid is never enumerated on the sampling path
(D6): resampling axis ``n`` changes only the rectangles sensitive to ``n``, so a
conditional costs O(rectangles touching ``n`` × cells on ``n``). For each rectangle the sampler
keeps an *outside count*, the number of axes on which the current action lies outside it; the
rectangle is active iff the count is 0, and moving one axis updates the counts incrementally.
"""

from __future__ import annotations

import math
import numbers

import numpy as np
import torch
from torch import nn

from rrcc_torch.backend import TorchBackend, get_backend
from rrcc_torch.checks import as_int, as_real
from rrcc_torch.coding import RectangularCoarseCoding
from rrcc_torch.threads import single_thread

__all__ = ["GibbsSampler"]

_WEIGHT_DTYPES = (torch.float32, torch.float64)  # what both backends compute in


def _all_finite(t: torch.Tensor) -> bool:
    """Whether every entry of the real tensor ``t`` is finite: one float64 sum on CPU (finite
    only if every entry is; NaN and inf propagate), ~1.5 µs for a few hundred entries against
    ~8 µs for ``torch.isfinite(t).all()``; only a non-finite sum is looked at entry by entry
    (a float64 sum of huge finite values can overflow)."""
    if t.is_cpu and not t.requires_grad and t.dtype in _WEIGHT_DTYPES:
        a = t.numpy()
        return math.isfinite(a.sum(dtype=np.float64)) or bool(np.isfinite(a).all())
    return bool(torch.isfinite(t).all())


def _refuse_non_finite(t: torch.Tensor, name: str) -> None:
    """``ValueError`` naming NaN or inf in ``t`` (called once ``_all_finite`` failed)."""
    bad = "NaN" if bool(torch.isnan(t).any()) else "inf"
    raise ValueError(f"{name} contains {bad} values; {name} must be finite")


@single_thread()
def gumbel_(u: torch.Tensor) -> torch.Tensor:
    """Standard Gumbel noise ``-log(-log(u))`` from uniforms ``u`` in ``[0, 1)``, in place
    (``u`` clamped to ``[1e-20, 1 - 1e-7]`` first), on one intra-op thread. A contiguous
    slice of a larger draw gets the same values as a tensor of its own.

    Args:
        u: float uniforms, changed in place.

    Returns:
        ``u``, now holding the noise.
    """
    return u.clamp_(1e-20, 1.0 - 1e-7).log_().neg_().log_().neg_()


class GibbsSampler(nn.Module):
    """Systematic-scan Gibbs sampler, coordinate ascent and an exact flat sampler.

    Args:
        coding: the action coding whose grid (``coding.cells``) defines the discrete actions
            and whose ``T`` rectangles are the ``g_k``.
        max_exact_cells: the largest joint grid the exact (flat) methods will enumerate (an
            int >= 0). Defaults to ``100_000``.
        backend: ``"numba"`` runs the scan as a compiled loop (fast at small batches),
            ``"torch"`` as batched tensor operations; ``"auto"`` picks numba when it imports
            (or a backend of :mod:`rrcc_torch.backend`). Both draw the same noise from the same
            generator and give the same samples. Defaults to ``None``: the coding's.

    Raises:
        TypeError: if ``coding`` is not a :class:`~rrcc_torch.RectangularCoarseCoding`.
        ValueError: on an unknown ``backend``, ``backend="numba"`` without numba, or a
            ``max_exact_cells`` that is not an int >= 0.

    The methods take any batch shape ``*B``: ``v`` is ``[*B, T]`` (float32 or float64, finite),
    ``scale`` is ``[*B]``, a one-element tensor or a Python number (broadcast to every row);
    actions are cell indices ``[*B, D]`` (long). Batched chains are independent. Bad input
    (a wrong shape or dtype, NaN or inf weights, cells off the grid) raises ``ValueError``.

    Example:
        >>> import torch
        >>> from rrcc_torch import RectangularCoarseCoding
        >>> from rrcc_torch.gibbs import GibbsSampler
        >>> coding = RectangularCoarseCoding([-1.0] * 3, [1.0] * 3, 50, cells=6, seed=0)
        >>> sampler = GibbsSampler(coding)
        >>> v = torch.randn(4, 50)
        >>> cells = sampler.sample(v, torch.ones(4), sweeps=15)
        >>> cells.shape
        torch.Size([4, 3])
        >>> sampler.exact_probs(v, torch.ones(4)).shape     # 6**3 cells, small enough
        torch.Size([4, 216])
    """

    axis_features: torch.Tensor
    outside_table: torch.Tensor
    inside_table: torch.Tensor
    cell_mask: torch.Tensor

    def __init__(self, coding: RectangularCoarseCoding, max_exact_cells: int = 100_000,
                 backend: str | TorchBackend | None = None):
        super().__init__()
        if not isinstance(coding, RectangularCoarseCoding):
            raise TypeError(f"coding must be a RectangularCoarseCoding, got "
                            f"{type(coding).__name__}")
        self.backend = coding.backend if backend is None else get_backend(backend)
        self.coding = coding
        self.max_exact_cells = as_int(max_exact_cells, "max_exact_cells", minimum=0)
        self._build_tables()
        # the tables derive from the coding's buffers: rebuild them after a state_dict load
        self.register_load_state_dict_post_hook(GibbsSampler._rebuild_after_load)

    @staticmethod
    def _rebuild_after_load(module: GibbsSampler, _keys: object) -> None:
        module._build_tables()  # a named hook, so samplers and policies pickle

    @property
    def action_dim(self) -> int:
        """``D``, the number of action axes (the coding's input dimension)."""
        return self.coding.in_dim

    @property
    def n_features(self) -> int:
        """``T``, the number of rectangles of the coding (the length of ``v``)."""
        return self.coding.n_features

    def _build_tables(self) -> None:
        coding = self.coding
        lower, upper, cells = coding.lower, coding.upper, coding.cells
        dim, n_feat = coding.in_dim, coding.n_features
        sensitive = coding.sensitive  # [T, D]
        per_axis = [torch.nonzero(sensitive[:, n]).flatten() for n in range(dim)]
        width = max(1, max(len(s) for s in per_axis))
        n_max = int(cells.max())
        # feature index n_feat is a dummy: never outside, weight 0 (pads the per-axis lists)
        axis_features = torch.full((dim, width), n_feat, dtype=torch.long)
        outside = torch.zeros(dim, n_max, width, dtype=torch.long)
        cell = torch.arange(n_max)
        for n, feats in enumerate(per_axis):
            axis_features[n, : len(feats)] = feats
            lo, hi = lower[feats, n], upper[feats, n]
            out = (cell[:, None] < lo[None, :]) | (cell[:, None] >= hi[None, :])
            outside[n, :, : len(feats)] = out.long()
        self.register_buffer("axis_features", axis_features, persistent=False)
        self.register_buffer("outside_table", outside, persistent=False)
        self.register_buffer("inside_table", (1 - outside).float(), persistent=False)
        # the compiled scan's bit sets: bit j of word j // 64 is rectangle j (int64 words)
        words = (n_feat + 63) // 64
        bit = torch.ones(64, dtype=torch.long) << torch.arange(64)
        inside = (cell[None, :, None] >= lower.T[:, None, :]) & \
            (cell[None, :, None] < upper.T[:, None, :])  # [D, n_max, T]

        def pack(flags: torch.Tensor) -> torch.Tensor:  # [..., T] bool -> [..., words] int64
            padded = torch.zeros(*flags.shape[:-1], words * 64, dtype=torch.long)
            padded[..., :n_feat] = flags.long()
            return (padded.reshape(*flags.shape[:-1], words, 64) * bit).sum(-1)

        self.register_buffer("inside_bits", pack(inside).contiguous(), persistent=False)
        self.register_buffer("sensitive_bits", pack(sensitive.T).contiguous(), persistent=False)
        mask = torch.where(cell[None, :] < cells[:, None], 0.0, float("-inf"))
        self.register_buffer("cell_mask", mask, persistent=False)
        self._grid_features: torch.Tensor | None = None  # exact methods: built on first use

    # ------------------------------------------------------------------ helpers
    def uniform_cells(self, batch: int, generator: torch.Generator | None = None) -> torch.Tensor:
        """Uniformly random cells ``[batch, D]`` (``batch`` an int >= 0).

        Args:
            batch: the number of cells to draw (an int >= 0).
            generator: the generator to draw from; ``None``: torch's global one. Defaults to
                ``None``.

        Returns:
            Cells ``[batch, D]`` long, each axis uniform over its ``cells``.
        """
        batch = as_int(batch, "batch", minimum=0)
        u = torch.rand(batch, self.action_dim, generator=generator)
        return self.backend.uniform_cells(self, u)

    def active(self, cells: torch.Tensor, check: bool = True) -> torch.Tensor:
        """``g_k(a)`` for actions given as cells ``[*B, D]``: ``[*B, T]`` bool (``check=False``:
        the cells are known to lie on the grid).

        Args:
            cells: actions as integer cells ``[*B, D]``.
            check: check that ``cells`` are integer cells on the grid. Defaults to ``True``.

        Returns:
            Whether each rectangle contains each action, ``[*B, T]`` bool.
        """
        return self.coding.active_from_cells(cells, check=check)

    def energy(self, v: torch.Tensor, cells: torch.Tensor, check: bool = True) -> torch.Tensor:
        """``Σ_k g_k(a) v_k`` for ``v [*B, T]`` and cells ``[*B, D]`` (or ``[*B, S, D]``).

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64.
            cells: actions as integer cells ``[*B, D]``, or ``S`` actions per row
                ``[*B, S, D]``.
            check: check that ``cells`` are integer cells on the grid. Defaults to ``True``.

        Returns:
            The energy of each action, ``[*B]`` (``[*B, S]``), in ``v``'s dtype.
        """
        g = self.active(cells, check).to(v.dtype)
        if g.ndim == v.ndim + 1:
            v = v.unsqueeze(-2)
        return (g * v).sum(-1)

    # ------------------------------------------------------------------ the scan
    def _check_weights(self, v: torch.Tensor) -> tuple[torch.Tensor, torch.Size]:
        """``v [*B, T]`` as a flat ``[B, T]`` view and its batch shape ``*B``; ``ValueError`` on
        a non-tensor, a dtype other than float32/float64, a wrong last dimension, NaN or inf."""
        if not isinstance(v, torch.Tensor):
            raise ValueError(f"v must be a torch.Tensor, got {type(v).__name__}")
        if v.dtype not in _WEIGHT_DTYPES:
            raise ValueError(f"v has dtype {v.dtype}; float32 or float64 is needed (cast with "
                             ".float())")
        n_features = self.n_features
        if v.ndim == 0 or v.shape[-1] != n_features:
            expected = [*v.shape[:-1], n_features]
            raise ValueError(f"v must have shape [batch, T_a] = {expected}, got "
                             f"{tuple(v.shape)}")
        flat = v if v.ndim == 2 else v.reshape(-1, n_features)
        if flat.requires_grad:  # sampling has no gradient: read the values only
            flat = flat.detach()
        if not _all_finite(flat):
            _refuse_non_finite(flat, "v")
        return flat, v.shape[:-1]

    @staticmethod
    def _check_scale(scale: torch.Tensor | float, batch_shape: torch.Size, batch: int,
                     dtype: torch.dtype) -> torch.Tensor:
        """``scale`` ``[*B]``, one element or a Python number, as a flat ``[B]`` tensor of
        ``dtype``; ``ValueError`` on anything else or on NaN or inf."""
        if isinstance(scale, torch.Tensor):
            if scale.dtype == torch.bool or scale.is_complex():
                raise ValueError(f"scale must be a real tensor or number, got {scale.dtype}")
        elif isinstance(scale, numbers.Real) and not isinstance(scale, bool):
            scale = torch.tensor(as_real(scale, "scale"), dtype=dtype)  # rounded to dtype
        else:
            raise ValueError(f"scale must be a real tensor [*batch] or a number, got {scale!r}")
        if scale.shape == batch_shape:
            scale = scale if scale.ndim == 1 else scale.reshape(-1)
        elif scale.ndim > 1 or scale.numel() != 1:
            raise ValueError(f"scale must have shape {list(batch_shape)} (v's batch), [1] or [], "
                             f"got {tuple(scale.shape)}")
        scale = scale.to(dtype).expand(batch).contiguous()  # a scalar [1] broadcasts
        if not _all_finite(scale):
            _refuse_non_finite(scale, "scale")
        return scale

    def _check_cells(self, cells: torch.Tensor, name: str, batch_shape: torch.Size,
                     per_row: bool = False) -> torch.Tensor:
        """Start cells ``[*B, D]`` (``[*B, S, D]`` with ``per_row``) as a contiguous int64 copy
        ``[B, D]`` (``[B, S, D]``); they must lie on the grid (the compiled scan reads its
        tables at them)."""
        if not isinstance(cells, torch.Tensor):
            raise ValueError(f"{name} must be a torch.Tensor of integer cells, got "
                             f"{type(cells).__name__}")
        dim = self.action_dim
        if cells.is_floating_point() or cells.is_complex() or cells.dtype == torch.bool or \
                cells.ndim == 0 or cells.shape[-1] != dim:
            raise ValueError(f"{name} must be integer cells {self._cells_shape(per_row)}, got "
                             f"{cells.dtype} {tuple(cells.shape)}")
        lead = cells.shape[:-2] if per_row else cells.shape[:-1]
        if (per_row and cells.ndim < 2) or lead != batch_shape:
            raise ValueError(f"{name} must have shape {self._cells_shape(per_row)} with v's "
                             f"batch {list(batch_shape)}, got {tuple(cells.shape)}")
        if per_row and cells.shape[-2] == 0:
            raise ValueError(f"{name} must hold at least one start per row, got "
                             f"{tuple(cells.shape)}")
        if len(batch_shape) != 1:  # [*B] flattened
            cells = cells.reshape((-1, cells.shape[-2], dim) if per_row else (-1, dim))
        cells = cells.to(torch.long).contiguous().clone()
        if self.backend.checks_grid():  # else the compiled scan checks the grid itself
            flat = cells.reshape(-1, dim)
            if not bool(((flat >= 0) & (flat < self.coding.cells)).all()):
                self.refuse_off_grid(name)
        return cells

    def _cells_shape(self, per_row: bool) -> str:
        return f"[*batch, {'S, ' if per_row else ''}{self.action_dim}]"

    def refuse_off_grid(self, name: str) -> None:
        """Raise the ``ValueError`` for start cells ``name`` off the grid.

        Args:
            name: what the cells are called in the message (``"start"``, ``"starts"``).

        Raises:
            ValueError: always.
        """
        raise ValueError(f"{name} must lie on the grid: 0 <= cell < "
                         f"{self.coding.cells.tolist()} per axis")

    @single_thread()
    def gumbel_noise(self, sweeps: int, batch: int,
                     generator: torch.Generator | None = None) -> torch.Tensor:
        """Gumbel-max noise for ``sweeps`` scans of ``batch`` chains, all drawn at once:
        ``[sweeps, D, batch, max cells]`` float32.

        Args:
            sweeps: the number of scans.
            batch: the number of chains.
            generator: the generator to draw from; ``None``: torch's global one. Defaults to
                ``None``.

        Returns:
            Standard Gumbel noise ``-log(-log(u))``, ``[sweeps, D, batch, max(cells)]``
                float32, one value per scan, axis, chain and cell.
        """
        return gumbel_(torch.rand(self.noise_shape(sweeps, batch), generator=generator))

    def noise_shape(self, sweeps: int, batch: int) -> tuple[int, int, int, int]:
        """The shape of :meth:`gumbel_noise`'s draw for ``sweeps`` scans of ``batch`` chains:
        ``(sweeps, D, batch, max cells)``."""
        return (sweeps, self.action_dim, batch, self.outside_table.shape[1])

    @single_thread()
    def _scan(
        self,
        v: torch.Tensor,
        scale: torch.Tensor,
        cells: torch.Tensor,
        sweeps: int,
        generator: torch.Generator | None,
        greedy: bool,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """``sweeps`` scans of checked, flat input: ``v [B, T]`` (float32/float64), ``scale
        [B]`` of ``v``'s dtype, a fresh copy of ``cells [B, D]`` on the grid (updated in place
        and returned); ``noise`` (sampling): the scans' Gumbel noise, else drawn."""
        if greedy:
            noise = None
        elif noise is None:
            noise = self.gumbel_noise(sweeps, cells.shape[0], generator)
        return self.backend.scan(self, v, scale, cells, sweeps, noise, greedy)

    def sample(
        self,
        v: torch.Tensor,
        scale: torch.Tensor,
        sweeps: int,
        start: torch.Tensor | None = None,
        generator: torch.Generator | None = None,
        noise: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Gibbs samples ``[*B, D]`` after ``sweeps`` (an int >= 1) systematic scans (D6).

        One sweep resamples every axis once from its conditional (Eq. 9). ``start`` (cells
        ``[*B, D]`` on the grid) defaults to uniformly random cells.

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.
            scale: the inverse temperature, ``[*B]``, one element or a Python number.
            sweeps: the number of systematic scans (an int >= 1).
            start: the chains' first cells, integer ``[*B, D]`` on the grid; ``None``:
                uniformly random cells. Defaults to ``None``.
            generator: the generator of the start and the noise; ``None``: torch's global
                one. Defaults to ``None``.
            noise: the scans' Gumbel noise, ``[sweeps, D, prod(B), max cells]`` float32 (as
                :meth:`gumbel_noise` draws it); ``None``: drawn from ``generator``. Defaults
                to ``None``.

        Returns:
            The cells after the last scan, ``[*B, D]`` long.

        Raises:
            ValueError: on a wrong shape or dtype, NaN or inf in ``v`` or ``scale``, a
                ``start`` off the grid, ``noise`` of another shape, or ``sweeps`` not an int
                >= 1.
        """
        flat, batch_shape = self._check_weights(v)
        scale = self._check_scale(scale, batch_shape, flat.shape[0], flat.dtype)
        sweeps = as_int(sweeps, "sweeps")
        if start is None:  # uniform cells lie on the grid; a fresh tensor, updated in place
            cells = self.uniform_cells(flat.shape[0], generator)
        else:
            cells = self._check_cells(start, "start", batch_shape)
        if noise is not None:
            shape = self.noise_shape(sweeps, flat.shape[0])
            if tuple(noise.shape) != shape or noise.dtype != torch.float32:
                raise ValueError(f"noise must be float32 of shape {list(shape)}, got "
                                 f"{noise.dtype} {list(noise.shape)}")
        cells = self._scan(flat, scale, cells, sweeps, generator, greedy=False, noise=noise)
        return cells if len(batch_shape) == 1 else cells.reshape(*batch_shape, self.action_dim)

    def ascend(
        self, v: torch.Tensor, starts: torch.Tensor, max_sweeps: int = 50
    ) -> tuple[torch.Tensor, torch.Tensor]:
        """Coordinate-wise ascent of ``Σ g v`` (``v [*B, T]``) from several starts ``[*B, S, D]``
        (``S >= 1``).

        Each start moves one axis at a time to its conditional maximiser until a sweep changes
        nothing (or ``max_sweeps``, an int >= 1). Returns the best local maximiser per row
        ``[*B, D]`` and its energy ``[*B]``.

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.
            starts: ``S >= 1`` start cells per row, integer ``[*B, S, D]`` on the grid.
            max_sweeps: the most sweeps per start (an int >= 1). Defaults to ``50``.

        Returns:
            cells: the best local maximiser of each row, ``[*B, D]`` long.
            energy: its energy ``Σ_k g_k(a) v_k``, ``[*B]`` in ``v``'s dtype.

        Raises:
            ValueError: on a wrong shape or dtype, NaN or inf in ``v``, ``starts`` off the
                grid, or ``max_sweeps`` not an int >= 1.
        """
        v, batch_shape = self._check_weights(v)
        starts = self._check_cells(starts, "starts", batch_shape, per_row=True)
        max_sweeps = as_int(max_sweeps, "max_sweeps")
        cells, energy = self._ascend(v, starts, max_sweeps)
        if len(batch_shape) != 1:  # [*B] restored
            return cells.reshape(*batch_shape, self.action_dim), energy.reshape(batch_shape)
        return cells, energy

    @single_thread()
    def _ascend(self, v: torch.Tensor, starts: torch.Tensor, max_sweeps: int
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """:meth:`ascend` of checked, flat input: ``v [B, T]``, a fresh copy of ``starts [B, S,
        D]``."""
        return self.backend.ascend(self, v, starts, max_sweeps)

    # ------------------------------------------------------------------ exact, small grids
    def grid(self) -> torch.Tensor:
        """Every cell of the joint grid ``[C, D]`` (row-major), for grids up to
        ``max_exact_cells``.

        Returns:
            The ``C = prod(cells)`` cells, ``[C, D]`` long, the last axis varying fastest.

        Raises:
            ValueError: if ``C`` exceeds ``max_exact_cells``.
        """
        total = math.prod(self.coding.cells.tolist())  # Python ints: no int64 wrap
        if total > self.max_exact_cells:
            raise ValueError(
                f"the joint action grid has {total} cells, more than max_exact_cells="
                f"{self.max_exact_cells}; use Gibbs sampling"
            )
        axes = [torch.arange(int(n)) for n in self.coding.cells]
        return torch.cartesian_prod(*axes).reshape(total, self.action_dim)

    def _exact_logits(self, v: torch.Tensor, scale: torch.Tensor | float | None
                      ) -> tuple[torch.Tensor, torch.Size]:
        """Checked :meth:`exact_logits` as a flat ``[B, C]`` and the batch shape ``*B``
        (``scale=None``: 1)."""
        v, batch_shape = self._check_weights(v)
        if scale is None:
            scale = torch.ones(v.shape[0], dtype=v.dtype)
        else:  # a tensor keeps its dtype (the product promotes), a number takes v's
            dtype = scale.dtype if isinstance(scale, torch.Tensor) else v.dtype
            scale = self._check_scale(scale, batch_shape, v.shape[0], dtype)
        if self._grid_features is None:  # [C, T], cached
            self._grid_features = self.active(self.grid(), check=False).to(torch.float32)
        return (v @ self._grid_features.to(v.dtype).T) * scale[:, None], batch_shape

    def exact_logits(self, v: torch.Tensor, scale: torch.Tensor | float) -> torch.Tensor:
        """Unnormalised log-probabilities of every grid cell, ``[*B, C]`` (Eq. 4).

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.
            scale: the inverse temperature, ``[*B]``, one element or a Python number.

        Returns:
            ``scale · Σ_k g_k(a) v_k`` for every cell ``a`` of :meth:`grid`, ``[*B, C]``; a
                tensor ``scale`` promotes the dtype with ``v``'s, a number takes ``v``'s.

        Raises:
            ValueError: on bad ``v`` or ``scale``, or a grid larger than ``max_exact_cells``.
        """
        logits, batch_shape = self._exact_logits(v, scale)
        return logits.reshape(*batch_shape, -1)

    def exact_probs(self, v: torch.Tensor, scale: torch.Tensor | float) -> torch.Tensor:
        """The exact Boltzmann distribution over the flat grid, ``[*B, C]`` (Eq. 4).

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.
            scale: the inverse temperature, ``[*B]``, one element or a Python number.

        Returns:
            The probability of every cell of :meth:`grid`, ``[*B, C]`` (the softmax of
                :meth:`exact_logits`), summing to 1 per row.

        Raises:
            ValueError: on bad ``v`` or ``scale``, or a grid larger than ``max_exact_cells``.
        """
        return torch.softmax(self.exact_logits(v, scale), dim=-1)

    def exact_sample(
        self, v: torch.Tensor, scale: torch.Tensor | float,
        generator: torch.Generator | None = None
    ) -> torch.Tensor:
        """Exact samples ``[*B, D]`` by flat enumeration (Eq. 4).

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.
            scale: the inverse temperature, ``[*B]``, one element or a Python number.
            generator: the generator to draw from; ``None``: torch's global one. Defaults to
                ``None``.

        Returns:
            One cell per row drawn from :meth:`exact_probs`, ``[*B, D]`` long.

        Raises:
            ValueError: on bad ``v`` or ``scale``, or a grid larger than ``max_exact_cells``.
        """
        logits, batch_shape = self._exact_logits(v, scale)
        probs = torch.softmax(logits, dim=-1)
        flat = torch.multinomial(probs, 1, generator=generator).squeeze(-1)
        return self.grid()[flat].reshape(*batch_shape, self.action_dim)

    def exact_mode(self, v: torch.Tensor) -> torch.Tensor:
        """The most probable cell ``[*B, D]`` by flat enumeration.

        Args:
            v: per-rectangle weights ``[*B, T]``, float32 or float64, finite.

        Returns:
            The cell maximising ``Σ_k g_k(a) v_k`` per row (the first one in :meth:`grid`'s
                order on a tie), ``[*B, D]`` long.

        Raises:
            ValueError: on bad ``v``, or a grid larger than ``max_exact_cells``.
        """
        logits, batch_shape = self._exact_logits(v, None)
        return self.grid()[logits.argmax(-1)].reshape(*batch_shape, self.action_dim)
