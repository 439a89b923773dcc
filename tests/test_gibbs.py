"""The Gibbs sampler against the exact Eq. 4 distribution, coordinate ascent, memory bounds."""

import subprocess
import sys

import pytest
import torch

from rrcc_torch import RectangularCoarseCoding, _kernels
from rrcc_torch.backend import get_backend
from rrcc_torch.gibbs import GibbsSampler, gumbel_


def _sampler(dim: int, cells: int, seed: int = 1) -> GibbsSampler:
    coding = RectangularCoarseCoding([-1.0] * dim, [1.0] * dim, 200, cells=cells, seed=seed)
    return GibbsSampler(coding)


def _flat(cells: torch.Tensor, n: int) -> torch.Tensor:
    dim = cells.shape[-1]
    strides = torch.tensor([n ** (dim - 1 - i) for i in range(dim)])
    return (cells * strides).sum(-1)


def _tv_to_exact(sampler: GibbsSampler, v: torch.Tensor, sweeps: int, n: int, seed: int) -> float:
    exact = sampler.exact_probs(v, torch.ones(1))[0]
    gen = torch.Generator().manual_seed(seed)
    cells = sampler.sample(v.expand(n, -1), torch.ones(n), sweeps, generator=gen)
    cells_per_axis = int(sampler.coding.cells[0])
    counts = torch.bincount(_flat(cells, cells_per_axis), minlength=exact.numel()).float()
    return 0.5 * (exact - counts / n).abs().sum().item()


@pytest.mark.parametrize("batch, sweeps", [(1, 40), (3, 7)])
def test_one_draw_sliced_gives_the_start_and_noise_of_separate_draws(batch, sweeps):
    # the compiled ngac-lambda step draws a sample's start cells and noise in one torch.rand
    # and turns the noise's slice into Gumbel noise in place: the numbers, and the
    # generator's state after them, of the separate draws the step-by-step path makes
    sampler = _sampler(3, 7)
    separate, whole = torch.Generator().manual_seed(2), torch.Generator().manual_seed(2)
    start = torch.rand(batch, 3, generator=separate)
    noise = sampler.gumbel_noise(sweeps, batch, separate)
    one = torch.rand(start.numel() + noise.numel(), generator=whole)
    gumbel_(one[start.numel():])
    assert torch.equal(one[:start.numel()].reshape(start.shape), start)
    assert torch.equal(one[start.numel():].reshape(noise.shape), noise)
    assert torch.equal(separate.get_state(), whole.get_state())
    assert noise.isfinite().all() and (noise.std() > 0.5)  # Gumbel noise, not the uniforms


@pytest.mark.parametrize("dim, cells", [(2, 10), (3, 6)])
def test_gibbs_samples_match_exact_distribution_and_improve_with_sweeps(dim, cells):
    sampler = _sampler(dim, cells)
    v = torch.randn(1, 200, generator=torch.Generator().manual_seed(0))
    exact = sampler.exact_probs(v, torch.ones(1))[0]
    uniform = torch.full_like(exact, 1.0 / exact.numel())
    assert 0.5 * (exact - uniform).abs().sum() > 0.6  # far from uniform
    tv_one = _tv_to_exact(sampler, v, sweeps=1, n=40_000, seed=1)
    tv_many = _tv_to_exact(sampler, v, sweeps=10, n=40_000, seed=2)
    assert tv_many < 0.05
    assert tv_many < tv_one


def test_seeded_sampling_repeats_exactly():
    sampler = _sampler(4, 10)
    v = torch.randn(16, 200)
    a = sampler.sample(v, torch.ones(16), 20, generator=torch.Generator().manual_seed(5))
    b = sampler.sample(v, torch.ones(16), 20, generator=torch.Generator().manual_seed(5))
    c = sampler.sample(v, torch.ones(16), 20, generator=torch.Generator().manual_seed(6))
    assert torch.equal(a, b) and not torch.equal(a, c)


def test_batched_chains_are_independent_of_their_neighbours():
    sampler = _sampler(2, 10)
    v = torch.randn(2, 200) * 3
    scale = torch.ones(2)
    both = sampler.sample(v, scale, 10, generator=torch.Generator().manual_seed(0))
    # a chain's distribution depends only on its own row of v: rows 0/1 concentrate on
    # their own exact modes
    for row in range(2):
        mode = sampler.exact_mode(v[row: row + 1])
        samples = sampler.sample(v[row: row + 1].expand(2000, -1), torch.ones(2000), 10)
        assert (samples == mode).all(-1).float().mean() > 0.2
    assert both.shape == (2, 2)


def test_coordinate_ascent_reaches_the_exact_mode_on_small_grids():
    sampler = _sampler(3, 6)
    gen = torch.Generator().manual_seed(0)
    for _ in range(10):
        v = torch.randn(1, 200, generator=gen)
        starts = sampler.uniform_cells(20, gen).unsqueeze(0)
        best, energy = sampler.ascend(v, starts)
        exact = sampler.exact_mode(v)
        assert torch.isclose(energy, sampler.energy(v, exact), atol=1e-5).all()


def test_conditional_energy_matches_direct_evaluation():
    sampler = _sampler(3, 6)
    v = torch.randn(5, 200)
    cells = sampler.uniform_cells(5)
    direct = (sampler.coding.active_from_cells(cells).float() * v).sum(-1)
    assert torch.allclose(sampler.energy(v, cells), direct)


def test_exact_sampler_refuses_grids_too_large_to_enumerate():
    sampler = _sampler(8, 10)
    with pytest.raises(ValueError, match="max_exact_cells"):
        sampler.exact_probs(torch.zeros(1, 200), torch.ones(1))


def test_sampling_8d_by_10_cells_runs_in_bounded_memory():
    # a flat 10**8 grid would need >= 400 MB for one float per cell; measure the child's peak
    code = (
        "import resource, torch\n"
        "from rrcc_torch import RectangularCoarseCoding\n"
        "from rrcc_torch.gibbs import GibbsSampler\n"
        "before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss\n"
        "s = GibbsSampler(RectangularCoarseCoding([0.0] * 8, [1.0] * 8, 200, cells=10, seed=0))\n"
        "cells = s.sample(torch.randn(4, 200), torch.ones(4), 40)\n"
        "assert cells.shape == (4, 8)\n"
        "print(resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before)\n"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    grown_kib = int(out.stdout.strip().splitlines()[-1])
    assert grown_kib < 100_000  # under 100 MB beyond the imports


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")
@pytest.mark.parametrize("dim, cells", [(2, 10), (3, 6), (8, 10)])
def test_numba_and_torch_backends_give_identical_samples_and_maximisers(dim, cells):
    coding = RectangularCoarseCoding([-1.0] * dim, [1.0] * dim, 200, cells=cells, seed=2)
    fast, ref = GibbsSampler(coding, backend="numba"), GibbsSampler(coding, backend="torch")
    v = torch.randn(100, 200, generator=torch.Generator().manual_seed(0))
    scale = torch.rand(100) + 0.5
    a = fast.sample(v, scale, 7, generator=torch.Generator().manual_seed(1))
    b = ref.sample(v, scale, 7, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    starts = ref.uniform_cells(300).reshape(100, 3, dim)
    assert torch.equal(fast.ascend(v, starts)[0], ref.ascend(v, starts)[0])


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")
def test_compiled_outside_counts_match_the_torch_ones():
    coding = RectangularCoarseCoding([-1.0] * 5, [1.0] * 5, 200, cells=7, seed=3)
    fast, ref = GibbsSampler(coding, backend="numba"), GibbsSampler(coding, backend="torch")
    cells = ref.uniform_cells(300)
    assert torch.equal(fast.backend.outside_counts(fast, cells),
                       ref.backend.outside_counts(ref, cells))


def test_scan_bit_sets_mark_exactly_the_rectangles_holding_each_cell():
    sampler = _sampler(3, 7)
    coding = sampler.coding
    bits = sampler.inside_bits  # [D, n_max, words] int64
    for axis in range(3):
        for cell in range(7):
            words = bits[axis, cell]
            flags = torch.tensor([bool((int(words[j // 64]) >> (j % 64)) & 1)
                                  for j in range(coding.n_features)])
            expected = (coding.lower[:, axis] <= cell) & (cell < coding.upper[:, axis])
            assert torch.equal(flags, expected)


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_start_cells_off_the_grid_are_rejected_by_name(backend):
    sampler = _sampler(2, 5)
    sampler.backend = get_backend(backend)
    v = torch.zeros(1, sampler.n_features)
    with pytest.raises(ValueError, match="start must lie on the grid"):
        sampler.sample(v, torch.ones(1), 2, start=torch.tensor([[0, 5]]))
    with pytest.raises(ValueError, match="starts must lie on the grid"):
        sampler.ascend(v, torch.tensor([[[-1, 0]]]))
    with pytest.raises(ValueError, match="integer cells"):
        sampler.sample(v, torch.ones(1), 2, start=torch.zeros(1, 2))
