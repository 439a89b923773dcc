"""Sampling quality per cost: total-variation distance of Gibbs samples to Eq. 4.

On grids small enough to enumerate (2-D x 10 and 3-D x 6 cells, ``T_a = 200`` rectangles) the
exact distribution ``P(a) ∝ exp(β Σ_k g_k(a) v_k)`` (Eq. 4, with Θ of Eq. 8 folded into ``v``)
is computed by ``GibbsSampler.exact_probs``. ``n`` independent chains, each started from a
uniformly random cell (D6), run ``sweeps`` systematic scans of Eq. 9; the histogram of their
final cells is compared with the exact distribution:
``TV = 1/2 Σ_a |P̂(a) - P(a)|``, averaged over ``--problems`` random weight vectors ``v``.

``v`` is normalised so that the energy ``Σ_k g_k(a) v_k`` has standard deviation 1 over the
grid; ``β`` is then the spread of Θ over the actions in units of the temperature. ``β = 2.5``
is Q-learning's Eq. 10 (``T = 0.4`` times the width of Q); NGAC's β grows as θ learns. The
``exact`` row is the TV of ``n`` exact draws: the noise floor of the estimate at that ``n``.
The cost column is one action at batch 1 (numba scan, one thread). The paper's default is
``sweeps = 5 x action dim`` (Sec. 5.1).

Usage: ``python benchmarks/bench_quality.py [--quick]``.
"""

from __future__ import annotations

import argparse
import statistics

import torch
from _timing import machine, per_call  # benchmarks/_timing.py

from rrcc_torch import RectangularCoarseCoding
from rrcc_torch.gibbs import GibbsSampler

GRIDS = [(2, 10), (3, 6)]  # (action dims, cells per axis)
BETAS = [1.0, 2.5, 10.0]
N_FEATURES = 200






def flat_index(cells: torch.Tensor, n_cells: torch.Tensor) -> torch.Tensor:
    """Row-major index of cells ``[B, D]`` in the grid (the order of ``sampler.grid()``)."""
    idx = torch.zeros(cells.shape[0], dtype=torch.long)
    for n in range(cells.shape[1]):
        idx = idx * int(n_cells[n]) + cells[:, n]
    return idx


def total_variation(samples: torch.Tensor, probs: torch.Tensor) -> float:
    """``1/2 Σ |P̂ - P|`` between the histogram of flat indices and ``probs [C]``."""
    hist = torch.bincount(samples, minlength=probs.numel()).double() / samples.numel()
    return 0.5 * (hist - probs.double()).abs().sum().item()


def normalised_weights(sampler: GibbsSampler, gen: torch.Generator) -> torch.Tensor:
    """Random ``v [1, T]`` scaled so that the energy over the grid has standard deviation 1."""
    v = torch.randn(1, sampler.n_features, generator=gen)
    energy = sampler.exact_logits(v, torch.ones(1))
    return v / energy.std()


def action_cost(sampler: GibbsSampler, v: torch.Tensor, sweeps: int, gen: torch.Generator,
                min_time: float) -> float:
    """Seconds per Gibbs action at batch 1."""
    one = torch.ones(1)
    return per_call(lambda: sampler.sample(v, one, sweeps, generator=gen), min_time)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="fewer chains, sweeps, problems")
    parser.add_argument("--chains", type=int, default=None, help="chains per estimate")
    parser.add_argument("--problems", type=int, default=None, help="random v per cell")
    args = parser.parse_args()
    torch.set_num_threads(1)
    chains = args.chains or (4000 if args.quick else 10_000)
    problems = args.problems or (2 if args.quick else 5)
    sweep_list = [1, 2, 3, 5, 10, 20] if args.quick else [1, 2, 3, 5, 10, 15, 20, 50]
    min_time = 0.05 if args.quick else 0.2
    gen = torch.Generator().manual_seed(0)
    print(f"machine: {machine()}")
    print(f"{chains} chains per estimate, mean over {problems} random v\n")

    for dim, n_cells in GRIDS:
        coding = RectangularCoarseCoding([-1.0] * dim, [1.0] * dim, N_FEATURES, cells=n_cells,
                                         seed=dim)
        sampler = GibbsSampler(coding)
        vs = [normalised_weights(sampler, gen) for _ in range(problems)]
        tv: dict[tuple[int, float], list[float]] = {}
        shape: dict[float, list[tuple[float, float]]] = {b: [] for b in BETAS}
        for v in vs:
            v_batch = v.expand(chains, -1).contiguous()
            for beta in BETAS:
                probs = sampler.exact_probs(v, torch.full((1,), beta))[0]
                entropy = -(probs * probs.clamp_min(1e-30).log()).sum().item()
                shape[beta].append((probs.max().item(), float(torch.tensor(entropy).exp())))
                scale = torch.full((chains,), beta)
                for sweeps in sweep_list:
                    cells = sampler.sample(v_batch, scale, sweeps, generator=gen)
                    tv.setdefault((sweeps, beta), []).append(
                        total_variation(flat_index(cells, coding.cells), probs))
                exact = torch.multinomial(probs, chains, replacement=True, generator=gen)
                tv.setdefault((0, beta), []).append(total_variation(exact, probs))
        cost = {s: action_cost(sampler, vs[0], s, gen, min_time) for s in sweep_list}

        print(f"### {dim}-D x {n_cells} cells ({n_cells ** dim} actions), paper default "
              f"{5 * dim} sweeps\n")
        desc = ", ".join(
            f"β={b}: max P {statistics.mean(m for m, _ in shape[b]):.3f}, "
            f"exp(entropy) {statistics.mean(e for _, e in shape[b]):.1f} cells" for b in BETAS)
        print(f"exact distributions: {desc}\n")
        print("| sweeps | µs per action (b=1) | " + " | ".join(f"TV β={b}" for b in BETAS) + " |")
        print("|---|---|" + "---|" * len(BETAS))
        for sweeps in sweep_list:
            mark = " (default)" if sweeps == 5 * dim else ""
            cells_tv = " | ".join(f"{statistics.mean(tv[sweeps, b]):.3f}" for b in BETAS)
            print(f"| {sweeps}{mark} | {cost[sweeps] * 1e6:.0f} | {cells_tv} |")
        floor = " | ".join(f"{statistics.mean(tv[0, b]):.3f}" for b in BETAS)
        print(f"| exact draws (noise floor) | - | {floor} |\n")


if __name__ == "__main__":
    main()
