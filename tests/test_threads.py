"""Small-tensor paths run on one intra-op thread and give the caller's setting back."""

import pytest
import torch

from rrcc_torch import RectangularCoarseCoding, _kernels
from rrcc_torch.backend import get_backend
from rrcc_torch.gibbs import GibbsSampler
from rrcc_torch.threads import single_thread
from rrcc_torch.trainers import train


@pytest.fixture
def two_threads():
    before = torch.get_num_threads()
    torch.set_num_threads(2)
    yield
    torch.set_num_threads(before)


def test_single_thread_restores_the_callers_setting_even_after_an_error(two_threads):
    with pytest.raises(RuntimeError), single_thread():
        assert torch.get_num_threads() == 1
        raise RuntimeError("inside")
    assert torch.get_num_threads() == 2


@pytest.mark.parametrize("backend", ["numba", "torch"])
def test_gibbs_sampling_runs_on_one_thread_and_restores_two(two_threads, monkeypatch, backend):
    coding = RectangularCoarseCoding([-1.0] * 3, [1.0] * 3, 50, cells=5, seed=0)
    sampler = GibbsSampler(coding)
    sampler.backend = get_backend(backend)
    seen = []
    log_ = torch.Tensor.log_

    def spy(self):  # the Gumbel noise's log_, the op a busy thread pool slows ~1000 x
        seen.append(torch.get_num_threads())
        return log_(self)

    monkeypatch.setattr(torch.Tensor, "log_", spy)
    sampler.sample(torch.randn(4, sampler.n_features), torch.ones(4), sweeps=3)
    assert seen and set(seen) == {1}
    assert torch.get_num_threads() == 2


def test_training_runs_on_one_thread_and_restores_two(two_threads, monkeypatch):
    seen = []
    act = _kernels.act  # the NGAC policy's one-call action

    def spy(*args):
        seen.append(torch.get_num_threads())
        return act(*args)

    monkeypatch.setattr(_kernels, "act", spy)
    train(task="target-2", algo="ngac", steps=20, seed=0, window=10)
    assert seen and set(seen) == {1}
    assert torch.get_num_threads() == 2
