"""RectangularCoarseCoding and RegularGridCoding: activation, grid edges, complements, checks."""

import pytest
import torch

from rrcc_torch import RectangularCoarseCoding, RegularGridCoding, _kernels
from rrcc_torch.backend import get_backend


def _uniform_inputs(cells: list[int], n: int, seed: int = 0) -> torch.Tensor:
    gen = torch.Generator().manual_seed(seed)
    x = torch.rand(n, len(cells), generator=gen)
    binary = torch.tensor(cells) == 2
    return torch.where(binary, (x > 0.5).float(), x)  # binary dims take the values 0 and 1


@pytest.mark.parametrize(
    "cells",
    [
        [100] * 2,
        [10] * 8,
        [100] * 8 + [2] * 4,
        [2, 100, 2, 100, 100, 2, 100, 100, 2, 100, 100, 100],
    ],
    ids=["2d", "8d", "12d-binary-last", "12d-binary-mixed"],
)
@pytest.mark.parametrize("seed", [0, 1])
def test_measured_activation_matches_target_within_0_01(cells, seed):
    d = len(cells)
    coding = RectangularCoarseCoding([0.0] * d, [1.0] * d, 200, cells=cells, seed=seed)
    x = _uniform_inputs(cells, 10_000, seed)
    measured = coding.active(x).float().mean().item()
    assert abs(measured - 0.1) <= 0.01


def test_activation_follows_the_requested_value():
    coding = RectangularCoarseCoding([0.0] * 4, [1.0] * 4, 300, cells=50, activation=0.3, seed=0)
    measured = coding.active(torch.rand(10_000, 4)).float().mean().item()
    assert abs(measured - 0.3) <= 0.015


def test_features_change_only_across_grid_lines():
    coding = RectangularCoarseCoding([-2.0, 0.0, 5.0], [2.0, 1.0, 9.0], 200, cells=[8, 20, 5],
                                     seed=3)
    gen = torch.Generator().manual_seed(0)
    cells = torch.stack([torch.randint(int(c), (500,), generator=gen) for c in coding.cells], -1)
    width = (coding.high - coding.low) / coding.cells
    # two random points strictly inside the same grid cell
    a = coding.low + (cells + 0.05 + 0.9 * torch.rand(500, 3, generator=gen)) * width
    b = coding.low + (cells + 0.05 + 0.9 * torch.rand(500, 3, generator=gen)) * width
    assert torch.equal(coding.active(a), coding.active(b))
    # and every rectangle edge is a grid line: in cell units it is a whole number in [0, cells]
    assert (coding.lower >= 0).all() and (coding.upper <= coding.cells).all()
    assert (coding.upper > coding.lower).all()
    edges_in_units = coding.low + coding.lower * width
    back_to_cells = (edges_in_units - coding.low) / width
    assert torch.allclose(back_to_cells, back_to_cells.round(), atol=1e-4)


def test_sensitive_dimensions_are_between_one_and_max_sensitive():
    coding = RectangularCoarseCoding([0.0] * 6, [1.0] * 6, 500, cells=100, max_sensitive=3,
                                     seed=0)
    k = coding.sensitive.sum(-1)
    assert k.min() >= 1 and k.max() <= 3
    assert set(k.tolist()) == {1, 2, 3}


def test_exactly_t_features_active_with_complements():
    coding = RectangularCoarseCoding([0.0] * 5, [1.0] * 5, 200, cells=10, seed=0)
    x = torch.rand(1000, 5)
    dense = coding.dense(x)
    assert dense.shape == (1000, 400)
    assert torch.equal(dense.sum(-1), torch.full((1000,), 200.0))
    idx = coding(x)
    assert idx.shape == (1000, 200) and idx.dtype == torch.long
    rebuilt = torch.zeros(1000, 400).scatter_(1, idx, 1.0)
    assert torch.equal(rebuilt, dense)
    j = torch.arange(200)
    assert ((idx == j) | (idx == j + 200)).all()


def test_same_seed_gives_identical_coding_and_other_seed_differs():
    a = RectangularCoarseCoding([0.0] * 3, [1.0] * 3, 200, cells=100, seed=7)
    b = RectangularCoarseCoding([0.0] * 3, [1.0] * 3, 200, cells=100, seed=7)
    c = RectangularCoarseCoding([0.0] * 3, [1.0] * 3, 200, cells=100, seed=8)
    assert torch.equal(a.lower, b.lower) and torch.equal(a.upper, b.upper)
    assert not torch.equal(a.lower, c.lower)


def test_state_dict_round_trip_reproduces_outputs_exactly():
    a = RectangularCoarseCoding([0.0] * 4, [1.0] * 4, 200, cells=100, seed=1)
    b = RectangularCoarseCoding([0.0] * 4, [1.0] * 4, 200, cells=100, seed=2)
    x = torch.rand(256, 4)
    assert not torch.equal(a(x), b(x))
    b.load_state_dict(a.state_dict())
    assert torch.equal(a(x), b(x))
    assert {"lower", "upper", "low", "high", "cells"} <= set(a.state_dict())


@pytest.mark.parametrize("batch", [(), (7,), (2, 3, 4)])
def test_arbitrary_batch_shapes(batch):
    coding = RectangularCoarseCoding([0.0] * 3, [1.0] * 3, 50, cells=10, seed=0)
    x = torch.rand(*batch, 3)
    assert coding(x).shape == (*batch, 50)
    assert coding.dense(x).shape == (*batch, 100)
    flat = coding(x.reshape(-1, 3)).reshape(*batch, 50)
    assert torch.equal(coding(x), flat)


def test_values_outside_the_box_clamp_to_the_boundary_cell():
    coding = RectangularCoarseCoding([0.0, -1.0], [1.0, 1.0], 200, cells=100, seed=0)
    outside = torch.tensor([[-5.0, 3.0], [1.5, -1.0001]])
    boundary = torch.tensor([[0.0, 0.99999], [0.99999, -1.0]])
    assert torch.equal(coding(outside), coding(boundary))


@pytest.mark.parametrize(
    "x, message",
    [
        (torch.rand(4, 3), "wrong last dimension"),
        (torch.ones(4, 2, dtype=torch.long), "floating dtype"),
        (torch.tensor([[0.1, float("nan")]]), "NaN"),
        (torch.tensor([[0.1, float("inf")]]), "inf"),
    ],
    ids=["shape", "dtype", "nan", "inf"],
)
def test_bad_input_raises_value_error_naming_the_problem(x, message):
    coding = RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 20, cells=10, seed=0)
    with pytest.raises(ValueError, match=message):
        coding(x)


def test_bad_construction_arguments_are_rejected():
    with pytest.raises(ValueError, match="high must be greater"):
        RectangularCoarseCoding([0.0], [0.0], 10)
    with pytest.raises(ValueError, match="activation"):
        RectangularCoarseCoding([0.0], [1.0], 10, activation=1.5)
    with pytest.raises(ValueError, match="max_sensitive"):
        RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 10, max_sensitive=3)
    with pytest.raises(ValueError, match="complement=True"):
        RectangularCoarseCoding([0.0], [1.0], 10, complement=False)(torch.rand(2, 1))


def test_regular_grid_is_one_hot_on_the_cells():
    grid = RegularGridCoding([0.0, 0.0], [1.0, 1.0], cells=[4, 5])
    x = torch.rand(1000, 2)
    dense = grid.dense(x)
    assert dense.shape == (1000, 20) and torch.equal(dense.sum(-1), torch.ones(1000))
    expected = (x[:, 0] * 4).long() * 5 + (x[:, 1] * 5).long()
    assert torch.equal(grid(x).squeeze(-1), expected)
    assert RegularGridCoding.with_features(0.0, 1.0, 256, dim=8).out_features == 256


@pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")
def test_compiled_and_torch_paths_give_the_same_indices_even_on_grid_lines():
    coding = RectangularCoarseCoding([-1.0, 0.0, 2.0], [1.0, 1.0, 7.0], 200, cells=[10, 100, 7],
                                     seed=0)
    gen = torch.Generator().manual_seed(0)
    x = torch.rand(2000, 3, generator=gen) * 1.2 - 0.1
    # points exactly on grid lines, and outside the box
    cells = torch.stack(
        [torch.randint(int(c) + 1, (500,), generator=gen) for c in coding.cells], -1
    )
    on_lines = coding.low + cells / coding.scale
    x = torch.cat([coding.low + x * (coding.high - coding.low), on_lines])
    c = coding.cell_index(x)
    torch_active = get_backend("torch").active_from_cells(coding, c)  # the torch reference
    assert torch.equal(coding.active_from_cells(c), torch_active)
    reference = coding.indices_from_active(torch_active)
    assert torch.equal(coding(x), reference)
    assert torch.equal(coding.indices_from_cells(c), reference)


def _coverage(coding):
    grid = torch.arange(int(coding.cells[0]))[:, None]
    inside = (grid[:, None, :] >= coding.lower[None]) & (grid[:, None, :] < coding.upper[None])
    return inside.all(-1).sum(-1).float()


def test_even_edges_cover_the_edge_cells_as_often_as_the_others():
    """Inside the box (the paper's), an edge cell lies in about half as many rectangles as a
    middle one; with ``edges="even"`` in as many, on average over seeds."""
    inside = torch.stack([_coverage(RectangularCoarseCoding([0.0], [1.0], 400, cells=20,
                                                            seed=s)) for s in range(10)])
    even = torch.stack([_coverage(RectangularCoarseCoding([0.0], [1.0], 400, cells=20, seed=s,
                                                          edges="even")) for s in range(10)])
    ends = [0, 19]
    assert inside.mean(0)[ends].mean() < 0.6 * inside.mean(0)[5:15].mean()
    assert abs(even.mean(0)[ends].mean() / even.mean(0)[5:15].mean() - 1.0) < 0.15
    coding = RectangularCoarseCoding([0.0] * 3, [1.0] * 3, 300, cells=10, seed=0, edges="even")
    assert (coding.lower >= 0).all() and (coding.upper <= 10).all()
    assert (coding.upper > coding.lower).all()
    x = torch.rand(64, 3)
    assert coding(x).shape == (64, 300)  # still exactly T active with complements


def test_unknown_edges_are_refused_by_name():
    with pytest.raises(ValueError, match="unknown edges 'wrap'"):
        RectangularCoarseCoding([0.0], [1.0], 10, cells=5, edges="wrap")
