"""Fig. 2 (Sec. 3): the distinction rate and the random-coding-vs-grid comparison.

What the full run (``rrcc reproduce fig2``, ``results/fig2.csv``) shows, and
what these fast checks pin down:

* 8-D: the random coding distinguishes nearby inputs far better than a grid with the same
  number of features (0.999 against 0.49 at 256 features).
* 2-D: the random coding also wins at equal counts up to a few thousand features (0.98 against
  0.82 at 100), also when its complement features are counted (2T = N: 0.94 against 0.82);
  but it can never beat the grid its rectangle edges lie on, so at ``m = cells`` lines per
  axis the two tie at that grid's resolution (0.9977 at N = 10^4 with ``cells=100``).
"""

import doctest

import pytest
import torch

from rrcc_torch import RectangularCoarseCoding, RegularGridCoding
from rrcc_torch.trainers.paper import fig2
from rrcc_torch.trainers.paper.fig2 import distinction_rate, draw_pairs, features_differ, run_fig2

PAIRS = 3000


def _random(dim: int, n: int, seed: int, cells: int = 100, complement: bool = False
            ) -> RectangularCoarseCoding:
    return RectangularCoarseCoding([0.0] * dim, [1.0] * dim, n, cells=cells,
                                   complement=complement, seed=seed)


def _grid(dim: int, m: int) -> RegularGridCoding:
    return RegularGridCoding([0.0] * dim, [1.0] * dim, m)


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_8d_random_coding_distinguishes_better_than_a_grid_of_equal_size(seed):
    grid_rate = distinction_rate(_grid(8, 2), PAIRS, seed=seed)  # 2**8 = 256 cells
    random_rate = distinction_rate(_random(8, 256, seed), PAIRS, seed=seed)
    half_rate = distinction_rate(_random(8, 128, seed), PAIRS, seed=seed)  # 2T = 256
    assert grid_rate < 0.6
    assert random_rate > 0.98 and half_rate > 0.95
    assert random_rate > grid_rate + 0.3


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_2d_random_coding_wins_at_100_features(seed):
    grid_rate = distinction_rate(_grid(2, 10), PAIRS, seed=seed)  # 10 x 10 cells
    random_rate = distinction_rate(_random(2, 100, seed), PAIRS, seed=seed)
    half_rate = distinction_rate(_random(2, 50, seed), PAIRS, seed=seed)  # 2T = 100
    assert random_rate > grid_rate + 0.1
    assert half_rate > grid_rate + 0.05


def test_2d_random_coding_is_bounded_by_the_grid_of_its_edges():
    # pairs in the same cell of the coding's own grid get identical features, so at m = cells
    # the grid is at least as good, however many rectangles are drawn (exact, same pairs)
    for cells in (10, 20):
        grid_rate = distinction_rate(_grid(2, cells), PAIRS, seed=0)
        random_rate = distinction_rate(_random(2, 20 * cells * cells, 0, cells=cells), PAIRS,
                                       seed=0)
        assert random_rate <= grid_rate
        assert random_rate > grid_rate - 0.02  # and with many rectangles it gets there


@pytest.mark.parametrize("coding", [_random(3, 50, 0), _grid(3, 4)], ids=["random", "grid"])
def test_identical_inputs_are_never_distinguished(coding):
    assert distinction_rate(coding, 1000, seed=0, sigma=0.0) == 0.0


def test_one_feature_per_cell_finer_than_the_noise_distinguishes_almost_all():
    # cells of width 0.001 against a deviation of 0.1: same cell only by rare chance (or when
    # both points are clipped onto the same boundary cell)
    assert distinction_rate(_grid(1, 1000), 5000, seed=0) > 0.98
    assert distinction_rate(_grid(2, 100), 5000, seed=0) > 0.98


def test_one_cell_distinguishes_nothing_and_rates_lie_in_0_1():
    assert distinction_rate(_grid(2, 1), 1000, seed=0) == 0.0
    rate = distinction_rate(_random(2, 5, 0), 1000, seed=0)
    assert 0.0 <= rate <= 1.0


def test_chunked_test_matches_the_coding_and_ignores_complements():
    x, x_near = draw_pairs(4, 2000, seed=3)
    coding = _random(4, 3000, seed=5)
    expected = (coding.active(x) != coding.active(x_near)).any(-1)
    assert torch.equal(features_differ(coding, x, x_near), expected)
    with_complements = _random(4, 3000, seed=5, complement=True)
    dense = (with_complements.dense(x) != with_complements.dense(x_near)).any(-1)
    assert torch.equal(dense, expected)
    grid = _grid(4, 3)
    dense_grid = (grid.dense(x) != grid.dense(x_near)).any(-1)
    assert torch.equal(features_differ(grid, x, x_near), dense_grid)


def test_pairs_follow_the_paper():
    x, x_near = draw_pairs(2, 20_000, seed=0)
    assert x.min() >= 0 and x.max() <= 1 and x_near.min() >= 0 and x_near.max() <= 1
    inner = ((x > 0.4) & (x < 0.6)).all(-1)  # away from the clipping
    assert abs((x_near - x)[inner].std().item() - 0.1) < 0.01
    assert torch.equal(draw_pairs(2, 10, seed=1)[0], draw_pairs(2, 10, seed=1)[0])


def test_small_run_writes_csv_and_png(tmp_path, monkeypatch):
    monkeypatch.setitem(fig2.GRID_CELLS, 2, [2, 4])
    monkeypatch.setitem(fig2.GRID_CELLS, 8, [2])
    monkeypatch.setitem(fig2.EXTRA_RANDOM_COUNTS, 8, [16])
    rows = run_fig2(tmp_path, n_pairs=300, n_seeds=2, verbose=False)
    assert (tmp_path / "fig2.csv").exists() and (tmp_path / "fig2.png").stat().st_size > 0
    methods = {(r["dim"], r["method"]) for r in rows}
    assert methods == {(d, m) for d in (2, 8) for m in ("grid", "random", "random_2T")}
    header = (tmp_path / "fig2.csv").read_text().splitlines()[0]
    assert header == "dim,method,n_features,n_rectangles,mean,std,n_codings,n_pairs"


def test_module_examples_run():
    assert doctest.testmod(fig2).failed == 0
