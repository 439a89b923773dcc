"""Action selection: Gibbs sampling (Eq. 9) against exact flat enumeration of Eq. 4.

Both sample the same distribution ``P(a) ∝ exp(Σ_k g_k(a) v_k)`` over the ``N^D`` cells of the
action grid (Eq. 4 with Θ of Eq. 8 folded into per-feature weights ``v``, as
``GibbsBoltzmannPolicy.energy_weights`` does); the cost of computing ``v`` from the state is the
same for both and is left out. Methods timed, per action, on one thread:

* ``gibbs`` -- ``GibbsSampler.sample`` with ``sweeps = 5 D`` (Sec. 5.1; 40 at 8-D), numba scan
  and torch scan, at batch 1 (the online setting) and batch 64 (cost per action).
* ``flat (core)`` -- ``GibbsSampler.exact_sample``: the library's own flat route (the grid's
  ``[C, T]`` features built on first use and kept); only up to ``max_exact_cells``.
* ``flat (cached G)`` -- the best case for flat selection: the grid's ``[C, T]`` feature
  matrix built once and kept (``C·T`` floats of memory), then ``G v``, softmax, one draw. Only
  where the matrix fits (8 MB at 10^4 cells; 80 GB at 10^8).
* ``flat (factored)`` -- exact flat selection in bounded memory and at about the cached
  cost per cell: the grid is cut into blocks (prefix axes x the last axes, up to 10^5 cells);
  a block's exponents are ``G_tail (p ⊙ v)`` with ``G_tail`` the cached features of the last
  axes and ``p`` the rectangles' tests on the prefix (see :class:`FactoredFlat`). Timed on the
  whole grid where it has up to ``--blocks`` blocks, else on that many and extrapolated
  linearly (every block costs the same).

The factored method is the fair flat baseline (the best we could write); the core's
``exact_sample`` refuses the grids where the claim is made. The ratio at 8-D x 10 cells (10^8)
against Gibbs at batch 1 is the paper's claim (Sec. 4.2: Gibbs ">= 10^4 x cheaper").

Usage: ``python benchmarks/bench_selection.py [--quick]``.
"""

from __future__ import annotations

import argparse

import torch
from _timing import fmt_time, machine, per_call  # benchmarks/_timing.py

from rrcc_torch import RectangularCoarseCoding
from rrcc_torch.gibbs import GibbsSampler

CASES = [(2, 100), (4, 10), (6, 10), (8, 10)]  # (action dims D, cells per axis N)
N_FEATURES = 200  # T_a (Sec. 5.1)






def axis_inside(coding: RectangularCoarseCoding, n_cells: int) -> list[torch.Tensor]:
    """Per axis ``n``: ``[N, T]`` float, 1 where cell ``c`` lies in rectangle ``j``'s interval
    on ``n`` (rectangles insensitive to ``n`` span the whole axis)."""
    c = torch.arange(n_cells)[:, None]
    return [((coding.lower[:, n] <= c) & (c < coding.upper[:, n])).float()
            for n in range(coding.in_dim)]


class FactoredFlat:
    """Exact flat selection of Eq. 4 in bounded memory, about as cheap per cell as possible.

    The grid is enumerated as (prefix, tail) with the last ``tail_axes`` axes in the tail:
    ``g_k(a) = p_k(prefix) · G_tail[tail, k]``, where ``p_k`` is the AND of rectangle ``k``'s
    per-axis tests on the prefix axes, so a block's exponents are ``G_tail (p ⊙ v)``, one
    matrix-vector product with the cached ``[N^tail_axes, T]`` tail (the cost per cell of
    ``G v`` with ``G`` cached, without the memory). A draw is exact: pass 1 computes each
    block's log-sum-exp, a block is drawn from them, then a cell inside it.
    """

    def __init__(self, coding: RectangularCoarseCoding, n_cells: int, tail_axes: int):
        self.dim, self.n_cells, self.tail_axes = coding.in_dim, n_cells, tail_axes
        self.inside = axis_inside(coding, n_cells)
        tail = torch.ones(1, coding.n_features)
        for n in range(self.dim - tail_axes, self.dim):  # row-major: last axis fastest
            tail = (tail[:, None, :] * self.inside[n][None, :, :]).reshape(-1, tail.shape[-1])
        self.g_tail = tail  # [N^tail_axes, T]
        self.n_prefix = n_cells ** (self.dim - tail_axes)

    def prefix_mask(self, prefix: int) -> torch.Tensor:
        p = torch.ones(self.g_tail.shape[1])
        for n in range(self.dim - self.tail_axes - 1, -1, -1):
            p = p * self.inside[n][prefix % self.n_cells]
            prefix //= self.n_cells
        return p

    def block_logits(self, v: torch.Tensor, prefix: int) -> torch.Tensor:
        return self.g_tail @ (self.prefix_mask(prefix) * v)  # Eq. 4's exponents, one block

    def sample(self, v: torch.Tensor, generator: torch.Generator, n_prefix: int | None = None
               ) -> int:
        """Flat index of one exact draw (over the first ``n_prefix`` blocks, default all)."""
        n_prefix = n_prefix or self.n_prefix
        lse = torch.stack([torch.logsumexp(self.block_logits(v, b), 0) for b in range(n_prefix)])
        block = int(torch.multinomial(torch.softmax(lse, 0), 1, generator=generator))
        inner = torch.multinomial(torch.softmax(self.block_logits(v, block), 0), 1,
                                  generator=generator)
        return block * self.g_tail.shape[0] + int(inner)


def bench_case(dim: int, n_cells: int, min_time: float, max_blocks: int,
               gen: torch.Generator, cached_per_cell: float | None) -> dict[str, object]:
    """Time every method on one ``dim``-D grid of ``n_cells`` cells per axis."""
    coding = RectangularCoarseCoding([-1.0] * dim, [1.0] * dim, N_FEATURES, cells=n_cells,
                                     seed=0)
    sweeps = 5 * dim  # Sec. 5.1: iterations = action dimension x 5
    total = n_cells ** dim
    v1 = 0.5 * torch.randn(1, N_FEATURES, generator=gen)  # per-feature weights of Eq. 8
    v, one = v1[0], torch.ones(1)
    v64, ones64 = v1.expand(64, -1).contiguous(), torch.ones(64)
    row: dict[str, object] = {"case": f"{dim}-D x {n_cells}", "cells": total, "sweeps": sweeps}
    for backend in ("numba", "torch"):
        sampler = GibbsSampler(coding, backend=backend)
        row[f"gibbs_{backend}"] = per_call(
            lambda s=sampler: s.sample(v1, one, sweeps, generator=gen), min_time)
        row[f"gibbs_{backend}_b64"] = per_call(
            lambda s=sampler: s.sample(v64, ones64, sweeps, generator=gen), min_time) / 64
    sampler = GibbsSampler(coding, backend="numba", max_exact_cells=100_000)
    if total <= sampler.max_exact_cells:
        row["flat_core"] = per_call(lambda: sampler.exact_sample(v1, one, gen), min_time)
        g_cached = sampler.active(sampler.grid()).float()  # [C, T], kept
        # the factored enumeration gives the core's exact logits (Eq. 4), block by block
        for k in sorted({1, dim // 2, dim}):
            check = FactoredFlat(coding, n_cells, k)
            logits = torch.cat([check.block_logits(v, i) for i in range(check.n_prefix)])
            assert torch.allclose(logits, sampler.exact_logits(v1, one)[0], atol=1e-5)
        row["flat_cached"] = per_call(
            lambda: torch.multinomial(torch.softmax(g_cached @ v, -1), 1, generator=gen),
            min_time)
        row["cached_per_cell"] = row["flat_cached"] / total
    elif cached_per_cell is not None:
        row["flat_cached"] = cached_per_cell * total
        row["flat_cached_extrapolated"] = True
    tail_axes = max(k for k in range(1, dim + 1) if n_cells ** k <= 100_000)
    flat = FactoredFlat(coding, n_cells, tail_axes)
    blocks = min(flat.n_prefix, max_blocks)
    t_blocks = per_call(lambda: flat.sample(v, gen, blocks), min_time, repeats=3)
    row["flat_factored"] = t_blocks * (flat.n_prefix + 1) / (blocks + 1)
    row["factored_measured_cells"] = blocks * flat.g_tail.shape[0]
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short timings, fewer cells")
    parser.add_argument("--blocks", type=int, default=None,
                        help="blocks of 1e5 cells timed for the factored flat method where "
                             "the grid has more (default 10, 3 with --quick)")
    parser.add_argument("--json", type=str, default=None,
                        help="also write the 8-D ratio here (docs/results.md reads "
                             "results/bench_selection.json)")
    args = parser.parse_args()
    torch.set_num_threads(1)
    min_time = 0.2 if args.quick else 1.0
    max_blocks = args.blocks or (3 if args.quick else 10)
    gen = torch.Generator().manual_seed(0)
    print(f"machine: {machine()}\n")

    rows = []
    cached_per_cell = None  # seconds per cell of the cached-G method (largest grid it fit)
    for dim, n_cells in CASES:
        row = bench_case(dim, n_cells, min_time, max_blocks, gen, cached_per_cell)
        cached_per_cell = row.get("cached_per_cell", cached_per_cell)
        rows.append(row)
        print(f"done {row['case']}", flush=True)

    print("\n| grid | cells | sweeps | Gibbs numba b=1 | Gibbs numba b=64, per action "
          "| Gibbs torch b=1 | flat: core exact_sample | flat: cached G | flat: factored "
          "| factored / Gibbs (b=1) | cached / Gibbs (b=1) |")
    print("|" + "---|" * 11)
    for r in rows:
        gibbs = r["gibbs_numba"]
        core = fmt_time(r["flat_core"]) if "flat_core" in r else "refused (> 1e5 cells)"
        cached = fmt_time(r["flat_cached"]) if "flat_cached" in r else "n/a"
        if r.get("flat_cached_extrapolated"):
            cached += f" (extrap.; needs {r['cells'] * N_FEATURES * 4 / 1e9:.3g} GB)"
        factored = fmt_time(r["flat_factored"])
        if r["factored_measured_cells"] < r["cells"]:
            factored += f" (extrap. from {r['factored_measured_cells']:.0e} cells)"
        ratio_cached = f"{r['flat_cached'] / gibbs:.3g}" if "flat_cached" in r else "n/a"
        print(f"| {r['case']} | {r['cells']:.0e} | {r['sweeps']} | {fmt_time(gibbs)} "
              f"| {fmt_time(r['gibbs_numba_b64'])} | {fmt_time(r['gibbs_torch'])} "
              f"| {core} | {cached} | {factored} | {r['flat_factored'] / gibbs:.3g} "
              f"| {ratio_cached} |")
    last = rows[-1]
    print(f"\n8-D x 10 ({last['cells']:.0e} cells), {last['sweeps']} sweeps, batch 1: Gibbs "
          f"(numba) {fmt_time(last['gibbs_numba'])} per action; exact flat selection "
          f"{fmt_time(last['flat_factored'])} (factored) -> ratio "
          f"{last['flat_factored'] / last['gibbs_numba']:.3g} x; the paper claims >= 1e4 x.")
    if args.json:
        import json

        with open(args.json, "w") as fh:
            json.dump({"ratio_8d": last["flat_factored"] / last["gibbs_numba"],
                       "gibbs_8d_s": last["gibbs_numba"], "flat_8d_s": last["flat_factored"],
                       "sweeps": last["sweeps"], "machine": machine(),
                       "command": "python benchmarks/bench_selection.py --json "
                                  "results/bench_selection.json"}, fh, indent=2)

if __name__ == "__main__":
    main()
