"""Bad input to the codings and the Gibbs sampler gets an error that names the problem; valid
input in the shapes and types the docs allow is taken."""

from __future__ import annotations

import pytest
import torch

from rrcc_torch import RectangularCoarseCoding, RegularGridCoding, _kernels
from rrcc_torch.gibbs import GibbsSampler

NAN, INF = float("nan"), float("inf")
BACKENDS = ["numba", "torch"] if _kernels.AVAILABLE else ["torch"]


def _coding(**kwargs) -> RectangularCoarseCoding:
    return RectangularCoarseCoding([-1.0] * 3, [1.0] * 3, 50, cells=6, seed=0, **kwargs)


def _sampler(backend: str = "torch") -> GibbsSampler:
    return GibbsSampler(_coding(), backend=backend)


def _v(*batch: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    return torch.randn(*batch, 50, generator=torch.Generator().manual_seed(0)).to(dtype)


# ---------------------------------------------------------------- codings: cells as input
@pytest.mark.parametrize("method", ["indices_from_cells", "active_from_cells"])
@pytest.mark.parametrize("cells, match", [
    (torch.tensor([[1.0, 2.0, 3.0]]), "integer cell indices"),
    (torch.tensor([[50, 3, 0]]), r"outside \[0, cells\)"),
    (torch.tensor([[-1, 3, 0]]), r"outside \[0, cells\)"),
    (torch.zeros(3, 2, dtype=torch.long), r"shape \[\*batch, 3\]"),
    (torch.zeros(9, dtype=torch.long), r"shape \[\*batch, 3\]"),
    ([[0, 1, 2]], "must be a torch.Tensor"),
], ids=["float", "above", "negative", "last-dim", "flat", "list"])
def test_cells_input_is_checked_as_cell_centres_checks_it(method, cells, match):
    coding = _coding()
    with pytest.raises(ValueError, match=match):
        getattr(coding, method)(cells)
    with pytest.raises(ValueError, match=match):
        coding.cell_centres(cells)


def test_checked_and_unchecked_cells_give_the_same_features():
    coding = _coding()
    cells = torch.randint(6, (4, 5, 3), generator=torch.Generator().manual_seed(0))
    for method in ("indices_from_cells", "active_from_cells"):
        checked = getattr(coding, method)(cells)
        assert checked.shape[:2] == (4, 5)
        assert torch.equal(checked, getattr(coding, method)(cells, check=False))
        assert torch.equal(checked, getattr(coding, method)(cells.int()))  # int32 cells too


# ---------------------------------------------------------------- codings: edge inputs
def test_forward_clamps_a_finite_float64_beyond_float32_like_active_and_dense():
    coding = RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 20, cells=10, seed=0)
    x = torch.tensor([[1e300, 0.5], [-1e300, 0.25]], dtype=torch.float64)
    boundary = torch.tensor([[1.0, 0.5], [0.0, 0.25]])  # what the clamp gives
    assert torch.equal(coding(x), coding(boundary))
    assert torch.equal(coding(x), coding.indices_from_active(coding.active(x)))
    assert torch.equal(coding.dense(x), coding.dense(boundary))
    with pytest.raises(ValueError, match="NaN"):
        coding(torch.tensor([[1e300, NAN]], dtype=torch.float64))


@pytest.mark.parametrize("low, high, match", [
    ([-3e38], [3e38], "high - low overflows float32"),
    ([0.0], [1e-44], r"cells / \(high - low\) overflows"),
    (torch.zeros(2, 2), torch.ones(2, 2), r"low must be a number or a 1-D sequence.*\(2, 2\)"),
    ([0.0, 0.0], [[1.0, 1.0]], r"high must be a number or a 1-D sequence"),
    (None, 1.0, "low must be a number or a 1-D sequence of numbers, got None"),
    ("a", "b", "low must be a number or a 1-D sequence of numbers, got 'a'"),
    (0.0, "b", "high must be a number or a 1-D sequence of numbers, got 'b'"),
    (0j, 1.0, "low must hold real numbers"),
], ids=["overflow", "underflow", "2d-low", "2d-high", "none", "str", "str-high", "complex"])
def test_bad_bounds_are_refused_at_construction_by_name(low, high, match):
    with pytest.raises(ValueError, match=match):
        RectangularCoarseCoding(low, high, 10, cells=10)
    with pytest.raises(ValueError, match=match):
        RegularGridCoding(low, high, 10)


def test_two_dimensional_cells_are_refused_not_flattened():
    with pytest.raises(ValueError, match="cells must be a number or a 1-D sequence"):
        RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 10, cells=[[3, 4]])


@pytest.mark.parametrize("n_features, dim, match", [
    (100, 0, "dim must be an int >= 1, got 0"),
    (-5, 2, "n_features must be an int >= 1, got -5"),
    (100, 2.5, "dim must be an int >= 1, got 2.5"),
    (100.0, 2, "n_features must be an int >= 1, got 100.0"),
])
def test_regular_grid_with_features_checks_its_counts(n_features, dim, match):
    with pytest.raises(ValueError, match=match):
        RegularGridCoding.with_features(0.0, 1.0, n_features, dim)


def test_regular_grid_refuses_more_cells_than_int64_indexes():
    with pytest.raises(ValueError, match=r"prod\(cells\) = 100000000000000000000"):
        RegularGridCoding(0.0, 1.0, [10**10, 10**10])
    assert RegularGridCoding(0.0, 1.0, [10**9, 10**9]).out_features == 10**18  # fits


# ---------------------------------------------------------------- sampler: construction
def test_sampler_refuses_a_non_integer_max_exact_cells_and_a_foreign_coding():
    with pytest.raises(ValueError, match="max_exact_cells must be an int >= 0, got 2.7"):
        GibbsSampler(_coding(), max_exact_cells=2.7)
    with pytest.raises(TypeError, match="coding must be a RectangularCoarseCoding"):
        GibbsSampler(RegularGridCoding(0.0, 1.0, 4))


# ---------------------------------------------------------------- sampler: arguments
@pytest.mark.parametrize("backend", BACKENDS)
def test_ascend_refuses_zero_starts_instead_of_returning_garbage(backend):
    sampler = _sampler(backend)
    with pytest.raises(ValueError, match="at least one start per row"):
        sampler.ascend(_v(4), torch.zeros(4, 0, 3, dtype=torch.long))
    with pytest.raises(ValueError, match=r"starts must have shape \[\*batch, S, 3\]"):
        sampler.ascend(_v(4), torch.zeros(4, 3, dtype=torch.long))


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("sweeps", [-1, 0, 2.5, "3"])
def test_sweeps_must_be_an_int_of_at_least_one(backend, sweeps):
    sampler = _sampler(backend)
    with pytest.raises(ValueError, match="sweeps must be an int >= 1"):
        sampler.sample(_v(4), torch.ones(4), sweeps)
    with pytest.raises(ValueError, match="max_sweeps must be an int >= 1"):
        sampler.ascend(_v(4), torch.zeros(4, 2, 3, dtype=torch.long), sweeps)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_python_number_scale_equals_the_same_scale_as_a_tensor(backend):
    sampler = _sampler(backend)
    v = _v(4)
    a = sampler.sample(v, 2.0, 5, generator=torch.Generator().manual_seed(1))
    b = sampler.sample(v, torch.full((4,), 2.0), 5, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    torch.testing.assert_close(sampler.exact_probs(v, 2.0),
                               sampler.exact_probs(v, torch.full((4,), 2.0)))


@pytest.mark.parametrize("scale, match", [
    ("1", "scale must be a real tensor"),
    (True, "scale must be a real tensor"),
    (torch.ones(4, dtype=torch.bool), "scale must be a real tensor"),
    (torch.ones(3), r"scale must have shape \[4\]"),
    (torch.ones(4, 1), r"scale must have shape \[4\]"),
    (NAN, "scale must be a finite number"),
    (torch.tensor([1.0, NAN, 1.0, 1.0]), "scale contains NaN"),
    (torch.tensor([1.0, INF, 1.0, 1.0]), "scale contains inf"),
], ids=["str", "bool", "bool-tensor", "short", "2d", "nan-float", "nan", "inf"])
@pytest.mark.parametrize("backend", BACKENDS)
def test_bad_scale_is_named(backend, scale, match):
    sampler = _sampler(backend)
    with pytest.raises(ValueError, match=match):
        sampler.sample(_v(4), scale, 3)
    with pytest.raises(ValueError, match=match):
        sampler.exact_probs(_v(4), scale)


@pytest.mark.parametrize("backend", BACKENDS)
def test_nan_or_inf_weights_are_refused_before_any_draw(backend):
    sampler = _sampler(backend)
    nan, inf = _v(4), _v(4)
    nan[2, 7], inf[1, 3] = NAN, -INF
    starts = torch.zeros(4, 2, 3, dtype=torch.long)
    gen = torch.Generator().manual_seed(0)
    state = gen.get_state()
    for bad, name in ((nan, "NaN"), (inf, "inf")):
        with pytest.raises(ValueError, match=f"v contains {name} values"):
            sampler.sample(bad, torch.ones(4), 3, generator=gen)
        with pytest.raises(ValueError, match=f"v contains {name} values"):
            sampler.ascend(bad, starts)
        with pytest.raises(ValueError, match=f"v contains {name} values"):
            sampler.exact_sample(bad, torch.ones(4), gen)
    assert torch.equal(gen.get_state(), state)


@pytest.mark.parametrize("backend", BACKENDS)
@pytest.mark.parametrize("v, match", [
    (_v(4, dtype=torch.float16), "float32 or float64 is needed"),
    (_v(4).long(), "float32 or float64 is needed"),
    (torch.randn(4, 49), r"v must have shape \[batch, T_a\] = \[4, 50\], got \(4, 49\)"),
    (torch.tensor(1.0), r"v must have shape \[batch, T_a\] = \[50\]"),
    ([[0.0] * 50], "v must be a torch.Tensor"),
], ids=["half", "int", "wrong-T", "scalar", "list"])
def test_bad_weights_are_named_by_every_method(backend, v, match):
    sampler = _sampler(backend)
    with pytest.raises(ValueError, match=match):
        sampler.sample(v, 1.0, 3)
    with pytest.raises(ValueError, match=match):
        sampler.ascend(v, torch.zeros(4, 2, 3, dtype=torch.long))
    with pytest.raises(ValueError, match=match):
        sampler.exact_probs(v, 1.0)
    with pytest.raises(ValueError, match=match):
        sampler.exact_mode(v)


@pytest.mark.parametrize("backend", BACKENDS)
def test_a_start_of_another_batch_is_named_as_the_start(backend):
    sampler = _sampler(backend)
    with pytest.raises(ValueError, match=r"start must have shape \[\*batch, 3\] with v's batch"):
        sampler.sample(_v(4), torch.ones(4), 3, start=torch.zeros(3, 3, dtype=torch.long))
    with pytest.raises(ValueError, match=r"starts must have shape .* with v's batch \[4\]"):
        sampler.ascend(_v(4), torch.zeros(3, 2, 3, dtype=torch.long))
    with pytest.raises(ValueError, match="start must be integer cells"):
        sampler.sample(_v(4), torch.ones(4), 3, start=torch.zeros(4, 3, dtype=torch.bool))


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")
def test_float64_weights_give_the_same_samples_on_both_backends():
    coding = _coding()
    fast, ref = GibbsSampler(coding, backend="numba"), GibbsSampler(coding, backend="torch")
    v = _v(64, dtype=torch.float64)
    scale = torch.rand(64, generator=torch.Generator().manual_seed(2)) + 0.5
    a = fast.sample(v, scale, 5, generator=torch.Generator().manual_seed(1))
    b = ref.sample(v, scale, 5, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)
    starts = ref.uniform_cells(64 * 3).reshape(64, 3, 3)
    (cells, energy), (ref_cells, ref_energy) = fast.ascend(v, starts), ref.ascend(v, starts)
    assert torch.equal(cells, ref_cells)
    assert energy.dtype == ref_energy.dtype == torch.float64


@pytest.mark.parametrize("backend", BACKENDS)
def test_any_batch_shape_is_flattened_and_restored(backend):
    sampler = _sampler(backend)
    v = _v(2, 3)
    starts = sampler.uniform_cells(2 * 3 * 4, torch.Generator().manual_seed(0))
    samples = sampler.sample(v, torch.ones(2, 3), 4, generator=torch.Generator().manual_seed(1))
    flat = sampler.sample(v.reshape(6, 50), torch.ones(6), 4,
                          generator=torch.Generator().manual_seed(1))
    assert samples.shape == (2, 3, 3) and torch.equal(samples.reshape(6, 3), flat)
    cells, energy = sampler.ascend(v, starts.reshape(2, 3, 4, 3))
    flat_cells, flat_energy = sampler.ascend(v.reshape(6, 50), starts.reshape(6, 4, 3))
    assert cells.shape == (2, 3, 3) and energy.shape == (2, 3)
    assert torch.equal(cells.reshape(6, 3), flat_cells)
    assert torch.equal(energy.reshape(6), flat_energy)
    assert sampler.exact_probs(v, 1.0).shape == (2, 3, 216)
    assert torch.equal(sampler.exact_mode(v).reshape(6, 3), sampler.exact_mode(v.reshape(6, 50)))
    assert sampler.sample(_v(), 1.0, 2).shape == (3,)  # one chain, no batch


def test_energy_checks_the_cells_it_is_given():
    sampler = _sampler()
    with pytest.raises(ValueError, match=r"outside \[0, cells\)"):
        sampler.energy(_v(1), torch.tensor([[0, 6, 0]]))
