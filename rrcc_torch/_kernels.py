"""Compiled (numba) hot loops: the coding's feature indices and the Gibbs sampler's scan.

``grid_indices`` is :meth:`RectangularCoarseCoding.forward` for a flat batch (same float32
arithmetic as the torch path). ``scan`` is the sampler's torch scan written as loops (Eq. 9
conditionals from the rectangles touching the axis, incremental outside counts, Gumbel-max draws
from pre-drawn noise): each conditional is built with a difference array over the axis's cells,
so it costs O(rectangles touching the axis + cells on the axis). ``AVAILABLE`` is False where
numba cannot be imported; the modules then use their torch paths.
"""

from __future__ import annotations

import numpy as np

try:
    import numba

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    AVAILABLE = False


def _grid_indices(x, low, scale, cells, lower, upper, out):  # pragma: no cover - compiled
    """Active feature indices (Eq. 6/7) of ``x [B, d]`` into ``out [B, T]``; False on NaN/inf."""
    batch, dim = x.shape
    n_feat = lower.shape[0]
    cell = np.empty(dim, dtype=np.int64)
    for b in range(batch):
        for i in range(dim):
            value = x[b, i]
            if not np.isfinite(value):
                return False
            k = int(np.floor((value - low[i]) * scale[i]))
            if k < 0:
                k = 0
            elif k >= cells[i]:
                k = cells[i] - 1
            cell[i] = k
        for j in range(n_feat):
            inside = True
            for i in range(dim):
                if cell[i] < lower[j, i] or cell[i] >= upper[j, i]:
                    inside = False
                    break
            out[b, j] = j if inside else j + n_feat
    return True


def _active_cells(cells, lower, upper, out):  # pragma: no cover - compiled
    """``out[b, j]`` = rectangle ``j`` contains the input given as grid cells ``cells[b]``."""
    batch, dim = cells.shape
    n_feat = lower.shape[0]
    for b in range(batch):
        for j in range(n_feat):
            inside = True
            for i in range(dim):
                if cells[b, i] < lower[j, i] or cells[b, i] >= upper[j, i]:
                    inside = False
                    break
            out[b, j] = inside


def _outside_counts(cells, lower, upper, out):  # pragma: no cover - compiled
    """``out[b, j]``: on how many axes ``cells[b]`` lies outside rectangle ``j``; the last
    column (the sampler's dummy rectangle) is 0."""
    batch, dim = cells.shape
    n_feat = lower.shape[0]
    for b in range(batch):
        for j in range(n_feat):
            count = 0
            for i in range(dim):
                if cells[b, i] < lower[j, i] or cells[b, i] >= upper[j, i]:
                    count += 1
            out[b, j] = count
        out[b, n_feat] = 0


def _scan(cells, counts, v_axis, axis_features, axis_lo, axis_hi, n_cells, noise, sweeps,
          greedy):  # pragma: no cover - compiled
    batch, dim = cells.shape
    width = axis_features.shape[1]
    n_max = noise.shape[3] if noise.shape[0] > 0 else int(n_cells.max())
    logits = np.empty(n_max + 1, dtype=np.float64)
    others = np.empty(width, dtype=np.int64)
    for b in range(batch):
        for sweep in range(sweeps):
            changed = False
            for n in range(dim):
                n_c = n_cells[n]
                cur = cells[b, n]
                for d in range(n_c + 1):
                    logits[d] = 0.0
                for m in range(width):
                    lo = axis_lo[n, m]
                    hi = axis_hi[n, m]
                    outside_now = 1 if (cur < lo or cur >= hi) else 0
                    other = counts[b, axis_features[n, m]] - outside_now
                    others[m] = other
                    if other == 0:  # active on every other axis: contributes on [lo, hi)
                        w = v_axis[b, n, m]
                        logits[lo] += w
                        logits[hi] -= w
                best = -np.inf
                arg = 0
                acc = 0.0
                for d in range(n_c):  # prefix sum of the difference array
                    acc += logits[d]
                    val = acc
                    if not greedy:
                        val += noise[sweep, n, b, d]
                    if val > best:
                        best = val
                        arg = d
                if arg != cur:
                    changed = True
                for m in range(width):
                    lo = axis_lo[n, m]
                    hi = axis_hi[n, m]
                    counts[b, axis_features[n, m]] = others[m] + (1 if (arg < lo or arg >= hi)
                                                                  else 0)
                cells[b, n] = arg
            if greedy and not changed:
                break


if AVAILABLE:
    _jit = numba.njit(cache=True, nogil=True)
    grid_indices, active_cells = _jit(_grid_indices), _jit(_active_cells)
    outside_counts, scan = _jit(_outside_counts), _jit(_scan)
else:  # pragma: no cover
    grid_indices = active_cells = outside_counts = scan = None
