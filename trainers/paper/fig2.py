"""Fig. 2 of the paper: distinction ("linear independence") rate of random rectangular coarse
coding against a regular grid with the same number of features, in 2-D and 8-D.

Sec. 3: one input ``x`` is drawn uniformly from ``[0, 1]^d``, the other ``x'`` from the normal
distribution centred on ``x`` with deviation 0.1 (clipped to the box here, so that both lie in
the coded region); the *distinction rate* is the probability that their feature vectors
differ. A one-hot grid can only tell the two apart when they fall in different cells; a random
coding tells them apart when any rectangle holds one and not the other.

**How features are counted (our decision).** The x-axis is the number of hyper-rectangles, as
the paper's caption says ("the number of the features (i.e., hyper rectangles)"): a grid of
``m^d`` cells has ``m^d`` rectangles (its cells), and the random coding is compared at
``T = m^d`` rectangles, i.e. ``RectangularCoarseCoding(..., complement=False)``. The
complement features of Eq. 6/7 are ``1 - f_j``: they carry no information about the input
beyond ``f_j`` and cannot change whether two feature vectors differ, so counting them would
only halve the random coding's budget. Because a reader might count weights instead (the
complemented coding has ``2T`` weights per output), the run also reports the random coding at
``2T = m^d`` (``method="random_2T"``, ``T = m^d / 2``), so the comparison can be read either
way.

Run ``rrcc reproduce fig2 [--results results]`` (or :func:`run_fig2`); it writes
``results/fig2.csv`` and ``results/fig2.png`` (two panels, 2-D and 8-D) in about a minute on
one core.
"""

from __future__ import annotations

import csv
import math
from collections.abc import Sequence
from pathlib import Path

import torch
from torch import nn

from rrcc_torch.coding import RectangularCoarseCoding, RegularGridCoding

__all__ = ["draw_pairs", "features_differ", "distinction_rate", "run_fig2"]

NOISE_STD = 0.1  # Sec. 3: the deviation of x' around x
#: grid cells per axis swept for each dimension (the grid's feature count is m**d)
GRID_CELLS = {2: [2, 3, 4, 5, 6, 8, 10, 13, 16, 20, 25, 32, 50, 100], 8: [2, 3, 4]}
#: extra feature counts of the random coding in 8-D, so that its curve is not three points
EXTRA_RANDOM_COUNTS = {2: [], 8: [8, 16, 32, 64, 128, 512, 1024, 2048]}


def draw_pairs(dim: int, n_pairs: int, seed: int, sigma: float = NOISE_STD
               ) -> tuple[torch.Tensor, torch.Tensor]:
    """The input pairs of Fig. 2: ``x ~ U[0,1]^d`` and ``x' ~ N(x, sigma^2 I)`` clipped to the
    box, each ``[n_pairs, dim]`` float32."""
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(n_pairs, dim, generator=gen)
    x_near = (x + sigma * torch.randn(n_pairs, dim, generator=gen)).clamp_(0.0, 1.0)
    return x, x_near


def _rectangles_differ(coding: RectangularCoarseCoding, x: torch.Tensor, x_near: torch.Tensor,
                       first_chunk: int = 32, max_chunk: int = 1024) -> torch.Tensor:
    """``[B]`` bool: some rectangle ``f_j`` holds exactly one of ``x``, ``x'``.

    Same test as ``(coding.active(x) != coding.active(x')).any(-1)`` (the complements of
    Eq. 6/7 differ exactly when ``f_j`` does), but over the rectangles in growing chunks,
    dropping the pairs already told apart, so that codings with tens of thousands of
    rectangles stay cheap.
    """
    c = coding.cell_index(x).to(torch.int16)  # [B, d] grid cells (< 2**15 per axis)
    c_near = coding.cell_index(x_near).to(torch.int16)
    lower_all, upper_all = coding.lower.to(torch.int16), coding.upper.to(torch.int16)
    differ = torch.zeros(x.shape[0], dtype=torch.bool)
    left = torch.arange(x.shape[0])  # pairs not told apart yet
    start, chunk = 0, first_chunk
    while start < coding.n_features and left.numel() > 0:
        lower = lower_all[start:start + chunk]  # [t, d], inclusive
        upper = upper_all[start:start + chunk]  # [t, d], exclusive
        a, b = c[left, None, :], c_near[left, None, :]
        inside_a = ((lower <= a) & (a < upper)).all(-1)  # f_j(x), [b, t]
        inside_b = ((lower <= b) & (b < upper)).all(-1)  # f_j(x')
        hit = (inside_a != inside_b).any(-1)
        differ[left[hit]] = True
        left = left[~hit]
        start += chunk
        chunk = min(2 * chunk, max_chunk)
    return differ


def features_differ(coding: nn.Module, x: torch.Tensor, x_near: torch.Tensor) -> torch.Tensor:
    """``[B]`` bool: the feature vectors of ``x`` and ``x'`` differ (any component)."""
    with torch.no_grad():
        if isinstance(coding, RectangularCoarseCoding):
            return _rectangles_differ(coding, x, x_near)
        if isinstance(coding, RegularGridCoding):  # one-hot: differ iff the cell differs
            return (coding(x) != coding(x_near)).any(-1)
        return (coding.dense(x) != coding.dense(x_near)).any(-1)


def distinction_rate(coding: nn.Module, n_pairs: int, seed: int, sigma: float = NOISE_STD
                     ) -> float:
    """Fraction of Fig. 2's pairs (``x ~ U[0,1]^d``, ``x' ~ N(x, sigma^2)`` clipped to the box)
    whose feature vectors under ``coding`` differ.

    ``coding`` is a :class:`~rrcc_torch.RectangularCoarseCoding`, a
    :class:`~rrcc_torch.RegularGridCoding` (or any module with ``in_dim`` and ``dense``) on the
    box ``[0, 1]^d``. The pairs depend only on ``(d, n_pairs, seed, sigma)``, so codings
    evaluated with the same seed see the same pairs (a paired comparison).

    Example:
        >>> from rrcc_torch import RegularGridCoding
        >>> from rrcc_torch.trainers.paper.fig2 import distinction_rate
        >>> distinction_rate(RegularGridCoding(0.0, 1.0, [1, 1]), 1000, seed=0)  # one cell
        0.0
    """
    x, x_near = draw_pairs(coding.in_dim, n_pairs, seed, sigma)
    return features_differ(coding, x, x_near).double().mean().item()


def _mean_std(values: Sequence[float]) -> tuple[float, float]:
    mean = sum(values) / len(values)
    var = sum((v - mean) ** 2 for v in values) / max(1, len(values) - 1)
    return mean, math.sqrt(var)


def _random_rates(dim: int, n_rect: int, cells: int, n_pairs: int, seed: int, n_seeds: int
                  ) -> list[float]:
    rates = []
    for k in range(n_seeds):
        coding = RectangularCoarseCoding([0.0] * dim, [1.0] * dim, n_rect, cells=cells,
                                         complement=False, seed=1000 * dim + 17 * k + seed)
        rates.append(distinction_rate(coding, n_pairs, seed))
    return rates


def run_fig2(out_dir: str | Path = "results", n_pairs: int = 10_000, seed: int = 0,
             n_seeds: int = 5, cells: int = 100, dims: Sequence[int] = (2, 8),
             plot: bool = True, verbose: bool = True) -> list[dict[str, float | int | str]]:
    """Sweep the number of features in 2-D and 8-D and write ``fig2.csv`` (and ``fig2.png``).

    For every grid size ``m`` in ``GRID_CELLS[d]`` the regular grid has ``N = m^d`` features;
    the random coding (``n_seeds`` codings, rectangle edges on a grid of ``cells`` per axis,
    10 % activation, D1) is measured at ``T = N`` rectangles (``method="random"``) and at
    ``2T = N`` (``method="random_2T"``), plus a few more counts in 8-D. All rates use the same
    ``n_pairs`` pairs per dimension (``seed``). Returns the CSV rows.
    """
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    rows: list[dict[str, float | int | str]] = []

    def add(dim: int, method: str, n_features: int, n_rect: int, rates: Sequence[float]) -> None:
        mean, std = _mean_std(rates)
        rows.append({"dim": dim, "method": method, "n_features": n_features,
                     "n_rectangles": n_rect, "mean": round(mean, 5), "std": round(std, 5),
                     "n_codings": len(rates), "n_pairs": n_pairs})
        if verbose:
            print(f"d={dim} {method:9s} N={n_features:6d} T={n_rect:6d} "
                  f"rate={mean:.4f} ± {std:.4f}", flush=True)

    for dim in dims:
        grid_counts = []
        for m in GRID_CELLS[dim]:
            n = m ** dim
            grid_counts.append(n)
            grid = RegularGridCoding([0.0] * dim, [1.0] * dim, m)
            add(dim, "grid", n, n, [distinction_rate(grid, n_pairs, seed)])
        for n in sorted(set(grid_counts) | set(EXTRA_RANDOM_COUNTS.get(dim, []))):
            add(dim, "random", n, n, _random_rates(dim, n, cells, n_pairs, seed, n_seeds))
        for n in grid_counts:
            if n >= 2:  # complements counted: 2T = N
                add(dim, "random_2T", n, n // 2,
                    _random_rates(dim, n // 2, cells, n_pairs, seed, n_seeds))

    with open(out / "fig2.csv", "w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    if plot:
        plot_fig2(rows, out / "fig2.png")
    return rows


def plot_fig2(rows: Sequence[dict[str, float | int | str]], path: str | Path) -> None:
    """Two panels (2-D above, 8-D below, as in the paper's Fig. 2): rate against features."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    dims = sorted({int(r["dim"]) for r in rows})
    fig, axes = plt.subplots(len(dims), 1, figsize=(6.0, 3.2 * len(dims)), squeeze=False)
    styles = {
        "random": dict(label="random rectangles, T = N", color="C0", marker="o", ls="-"),
        "random_2T": dict(label="random rectangles, 2T = N (complements counted)", color="C0",
                          marker=".", ls="--", alpha=0.6),
        "grid": dict(label="regular grid, N = m^d cells", color="C3", marker="s", ls="-"),
    }
    for ax, dim in zip(axes[:, 0], dims, strict=True):
        for method, style in styles.items():
            sel = sorted((r for r in rows if r["dim"] == dim and r["method"] == method),
                         key=lambda r: r["n_features"])
            if not sel:
                continue
            ax.errorbar([r["n_features"] for r in sel], [r["mean"] for r in sel],
                        yerr=[r["std"] for r in sel], capsize=2, ms=4, **style)
        ax.set_xscale("log")
        ax.set_ylim(0.0, 1.02)
        ax.set_title(f"{dim}-dimensional input")
        ax.set_xlabel("number of features N (hyper-rectangles)")
        ax.set_ylabel("distinction rate")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=7, loc="lower right")
    fig.suptitle("Fig. 2: x ~ U[0,1]^d, x' ~ N(x, 0.1²); P(F(x) ≠ F(x'))", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
