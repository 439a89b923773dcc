"""The compiled (numba) hot path against the torch code it replaces."""

from __future__ import annotations

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import (
    GibbsBoltzmannPolicy,
    NGACLoss,
    QBoltzmannPolicy,
    QLearningLoss,
    RectangularCoarseCoding,
    _kernels,
)
from rrcc_torch.backend import get_backend
from rrcc_torch.gibbs import GibbsSampler

pytestmark = pytest.mark.skipif(not _kernels.AVAILABLE, reason="numba not installed")


def _policy(cls=GibbsBoltzmannPolicy, seed: int = 0) -> GibbsBoltzmannPolicy:
    policy = cls.from_specs(Bounded(0.0, 1.0, shape=(5,)), Bounded(-1.0, 1.0, shape=(4,)),
                            cells=10, seed=seed)
    with torch.no_grad():  # a non-trivial theta
        policy.theta.normal_(generator=torch.Generator().manual_seed(seed))
    return policy


def _batch(policy: GibbsBoltzmannPolicy, n: int, seed: int = 0) -> TensorDict:
    gen = torch.Generator().manual_seed(seed)
    td = policy(TensorDict({"observation": torch.rand(n, 5, generator=gen)}, [n]))
    td["next"] = TensorDict({
        "observation": torch.rand(n, 5, generator=gen),
        "reward": torch.randn(n, 1, generator=gen),
        "done": torch.zeros(n, 1, dtype=torch.bool),
        "terminated": torch.rand(n, 1, generator=gen) < 0.3,
    }, [n])
    return td


def _torch_only(policy: GibbsBoltzmannPolicy, monkeypatch) -> None:
    """From here on, ``policy`` and the losses run their torch code only."""
    policy.use_backend("torch")


def test_compiled_energy_weights_and_theta_value_match_the_autograd_path():
    policy = _policy()
    state_idx = policy.state_indices(_batch(policy, 16))
    action_idx = policy.action_indices(policy.gibbs.uniform_cells(16))
    ref_v, ref_c0 = policy.energy_weights(state_idx)  # grad enabled: the torch path
    ref_q = policy.theta_value(state_idx, action_idx)
    assert ref_q.requires_grad
    with torch.no_grad():
        v, c0 = policy.energy_weights(state_idx)
        q = policy.theta_value(state_idx, action_idx)
    assert torch.equal(v, ref_v)  # same float32 sums in the same order
    torch.testing.assert_close(c0, ref_c0, rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(q, ref_q.detach(), rtol=1e-5, atol=1e-6)


def test_compiled_uniform_cells_and_centres_equal_the_torch_formulas():
    coding = RectangularCoarseCoding([-1.0, 0.0, 2.0], [1.0, 0.3, 7.0], 50, cells=[10, 7, 100],
                                     seed=0)
    sampler = GibbsSampler(coding)
    cells = sampler.uniform_cells(5000, torch.Generator().manual_seed(0))
    u = torch.rand(5000, 3, generator=torch.Generator().manual_seed(0))
    assert torch.equal(cells, torch.minimum((u * coding.cells).long(), coding.cells - 1))
    width = (coding.high - coding.low) / coding.cells
    assert torch.equal(coding.cell_centres(cells), coding.low + (cells.float() + 0.5) * width)


def test_compiled_ascent_matches_the_torch_ascent():
    coding = RectangularCoarseCoding([-1.0] * 4, [1.0] * 4, 200, cells=10, seed=1)
    fast, ref = GibbsSampler(coding, backend="numba"), GibbsSampler(coding, backend="torch")
    v = torch.randn(50, 200, generator=torch.Generator().manual_seed(0))
    starts = ref.uniform_cells(50 * 21).reshape(50, 21, 4)
    cells, energy = fast.ascend(v, starts)
    ref_cells, ref_energy = ref.ascend(v, starts)
    assert torch.equal(cells, ref_cells)
    torch.testing.assert_close(energy, ref_energy, rtol=1e-5, atol=1e-5)


@pytest.mark.parametrize("batch", [1, 7])
def test_compiled_ngac_step_equals_the_torch_step(batch, monkeypatch):
    policy, ref_policy = _policy(), _policy()
    loss, ref = NGACLoss(policy), NGACLoss(ref_policy)
    td = _batch(policy, batch)
    out = loss.step(td.clone(), alpha_p=0.01)
    _torch_only(ref_policy, monkeypatch)
    ref_out = ref.step(td.clone(), alpha_p=0.01)
    for name in ("critic_weights", "advantage_weights"):
        torch.testing.assert_close(getattr(loss, name), getattr(ref, name), rtol=1e-5, atol=1e-6)
    torch.testing.assert_close(policy.theta, ref_policy.theta, rtol=1e-5, atol=1e-6)
    for key in ("td_error", "advantage", "state_value"):
        torch.testing.assert_close(out[key], ref_out[key], rtol=1e-5, atol=1e-6)


def test_compiled_q_learning_step_equals_the_torch_step(monkeypatch):
    policy, ref_policy = _policy(QBoltzmannPolicy), _policy(QBoltzmannPolicy)
    loss, ref = QLearningLoss(policy), QLearningLoss(ref_policy)
    td = _batch(policy, 5)
    ref_policy(td.clone())  # the same draws from both generators so far
    loss.step(td.clone())
    _torch_only(ref_policy, monkeypatch)
    ref.step(td.clone())
    torch.testing.assert_close(policy.theta, ref_policy.theta, rtol=1e-5, atol=1e-5)


def test_cached_numpy_views_follow_replaced_and_reloaded_parameters():
    policy = _policy()
    state_idx = policy.state_indices(_batch(policy, 3))
    with torch.no_grad():
        before = policy.energy_weights(state_idx)[0]
        policy.load_state_dict(_policy(seed=1).state_dict())  # copied in place
        after_load = policy.energy_weights(state_idx)[0]
        policy.double()  # new storage for theta
        policy.theta.mul_(2.0)
        after_double = policy.energy_weights(state_idx)[0]
    assert not torch.equal(before, after_load)
    assert after_double.dtype == torch.float64
    torch.testing.assert_close(after_double, 2.0 * after_load.double(), rtol=1e-6, atol=1e-7)


def test_out_of_range_state_indices_raise_instead_of_reading_past_theta():
    policy = _policy()
    bad = torch.full((1, policy.n_state_features), 10 ** 6)
    with torch.no_grad(), pytest.raises(IndexError, match="state feature indices"):
        policy.energy_weights(bad)


@pytest.mark.parametrize("algo, steps", [("ngac", 150), ("qlearning", 30)])  # torch Q is slow
def test_training_with_and_without_the_kernels_takes_the_same_actions(algo, steps, monkeypatch):
    from rrcc_torch.trainers import train

    fast = train(task="target-2", algo=algo, steps=steps, seed=3, window=10)
    monkeypatch.setattr(_kernels, "AVAILABLE", False)  # every module takes its torch path
    slow = train(task="target-2", algo=algo, steps=steps, seed=3, window=10)
    assert slow.policy.backend.name == slow.policy.gibbs.backend.name == "torch"
    assert [r["avg_reward"] for r in fast.curve] == [r["avg_reward"] for r in slow.curve]
    torch.testing.assert_close(fast.policy.theta, slow.policy.theta, rtol=1e-4, atol=1e-4)


def test_huge_inputs_land_in_the_boundary_cells_on_both_paths(monkeypatch):
    coding = RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 50, cells=10, seed=0)
    x = torch.tensor([[1e30, -1e30], [3e38, 0.55]])
    assert coding.cell_index(x).tolist() == [[9, 0], [9, 5]]
    compiled = coding(x)
    coding.backend = get_backend("torch")
    assert torch.equal(compiled, coding(x))


def test_bad_sampler_arguments_raise_instead_of_reading_past_the_arrays():
    coding = RectangularCoarseCoding([-1.0] * 3, [1.0] * 3, 50, cells=6, seed=0)
    fast, ref = GibbsSampler(coding, backend="numba"), GibbsSampler(coding, backend="torch")
    with pytest.raises(ValueError, match=r"v must have shape \[batch, T_a\] = \[4, 50\]"):
        fast.sample(torch.randn(4, 10), torch.ones(4), 3)
    v = torch.randn(4, 50, generator=torch.Generator().manual_seed(0))
    a = fast.sample(v, torch.ones(1), 3, generator=torch.Generator().manual_seed(1))
    b = ref.sample(v, torch.ones(1), 3, generator=torch.Generator().manual_seed(1))
    assert torch.equal(a, b)  # a scalar scale broadcasts on both backends
    starts = ref.uniform_cells(8).reshape(2, 4, 3)
    nan = torch.full((2, 50), float("nan"))
    for sampler in (fast, ref):  # refused by both backends, not coded as garbage
        with pytest.raises(ValueError, match="NaN"):
            sampler.ascend(nan, starts)
    policy = _policy()
    s_idx = policy.state_indices(_batch(policy, 2))
    with torch.no_grad(), pytest.raises(IndexError, match="feature indices"):
        policy.theta_value(s_idx, torch.full((2, 200), 400))
    with torch.no_grad(), pytest.raises(ValueError, match="same batch shape"):
        policy.theta_value(s_idx, torch.zeros(1, 200, dtype=torch.long))


def test_large_finite_rewards_pass_and_centres_follow_the_coding_dtype():
    policy = _policy()
    loss = NGACLoss(policy)
    td = _batch(policy, 2)
    td["next", "reward"] = torch.full((2, 1), 3e38)
    loss.transition(td)  # finite: accepted (a float32 sum would overflow)
    coding = RectangularCoarseCoding([0.0], [1.0], 10, cells=4, seed=0).double()
    assert coding.cell_centres(torch.tensor([[1]])).dtype == torch.float64


def test_cached_views_follow_a_transposed_theta(monkeypatch):
    policy = _policy()
    state_idx = policy.state_indices(_batch(policy, 3))
    with torch.no_grad():
        policy.energy_weights(state_idx)  # fills the cache
        policy.theta.data = policy.theta.data.t()  # same storage, other strides
        compiled = policy.energy_weights(state_idx)[0]
        policy.use_backend("torch")
        reference = policy.energy_weights(state_idx)[0]
    assert torch.equal(compiled, reference)


def test_the_one_call_action_reads_a_reloaded_moved_or_reshaped_policy_again():
    # its tables are cached on the policy: each change must reach the next action
    obs = torch.rand(6, 5, generator=torch.Generator().manual_seed(3))

    def act(policy):
        policy.generator.manual_seed(9)
        with torch.no_grad():
            return policy.choose(obs)[0]

    policy, donor = _policy(), _policy(seed=1)
    act(policy)  # fills the cache
    policy.load_state_dict(donor.state_dict())  # copied in place, the sampler's tables rebuilt
    assert torch.equal(act(policy), act(donor))
    policy.double()
    donor.double()  # new storage for theta and the boxes
    assert torch.equal(act(policy), act(donor))
    policy.theta.data = policy.theta.data.t()  # same storage, other strides
    reference = _policy(seed=1).double()
    with torch.no_grad():
        reference.theta.copy_(policy.theta)
    assert torch.equal(act(policy), act(reference))
    policy.state_coding = _policy(seed=2).state_coding.double()  # the same T_s: accepted
    smaller = GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(5,)),
                                              Bounded(-1.0, 1.0, shape=(4,)), cells=10,
                                              seed=0, n_state_features=50)
    policy.state_coding = smaller.state_coding.double()  # theta no longer fits it
    with pytest.raises(ValueError, match="theta must have shape"):
        act(policy)


@pytest.mark.parametrize("cls", [GibbsBoltzmannPolicy, QBoltzmannPolicy])
@pytest.mark.parametrize("batch", [(), (3,), (2, 2)])
def test_one_call_action_equals_the_step_by_step_path(cls, batch):
    policy = _policy(cls, seed=2)
    for rep in range(20):
        obs = torch.rand(*batch, 5, generator=torch.Generator().manual_seed(rep)) * 1.4 - 0.2
        td = TensorDict({"observation": obs}, list(batch))
        state = policy.generator.get_state()
        with torch.no_grad():
            assert policy._fused(greedy=False)
            fused = policy(td.clone())
            after_fused = policy.generator.get_state()
            policy.generator.set_state(state)
            flat = policy.state_coding(obs.reshape(-1, 5))
            cells = policy.select_cells(flat).reshape(*batch, 4)
        assert torch.equal(fused["action_cells"], cells)
        assert torch.equal(fused["action"], policy.action_coding.cell_centres(cells))
        assert torch.equal(after_fused, policy.generator.get_state())  # the same draws


def test_one_call_action_names_a_nan_observation_and_leaves_the_policy_usable():
    policy = _policy()
    obs = torch.rand(2, 5)
    obs[1, 3] = float("nan")
    with torch.no_grad(), pytest.raises(ValueError, match="NaN"):
        policy(TensorDict({"observation": obs}, [2]))
    with torch.no_grad():
        assert policy(TensorDict({"observation": torch.rand(2, 5)}, [2]))["action"].shape == (2, 4)


def test_one_call_action_is_used_only_where_it_equals_the_policy():
    class Hotter(QBoltzmannPolicy):
        def boltzmann_scale(self, v, c0):
            return 2.0 * super().boltzmann_scale(v, c0)

    hot = _policy(Hotter)
    warm = GibbsBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(5,)),
                                           Bounded(-1.0, 1.0, shape=(4,)), cells=10, seed=0,
                                           warm_start=True)
    with torch.no_grad():
        assert _policy(QBoltzmannPolicy)._fused(False)
        assert not hot._fused(False)  # a temperature the kernel does not know
        assert not warm._fused(False)  # its start
        assert not _policy()._fused(True)  # the greedy ascent
    assert not _policy()._fused(False)  # gradients tracked: the autograd-safe path


def test_one_call_action_skips_subclasses_and_checks_theta_and_draws_nothing_on_bad_input():
    class Mine(GibbsBoltzmannPolicy):
        def select_cells(self, state_idx, greedy=False):
            raise RuntimeError("the override runs")

    mine = Mine.from_specs(Bounded(0.0, 1.0, shape=(5,)), Bounded(-1.0, 1.0, shape=(4,)),
                           cells=10, seed=0)
    td = TensorDict({"observation": torch.rand(5)}, [])
    with torch.no_grad(), pytest.raises(RuntimeError, match="the override runs"):
        mine(td)
    policy = _policy()
    state = policy.generator.get_state()
    with torch.no_grad(), pytest.raises(ValueError, match="NaN"):
        policy(TensorDict({"observation": torch.full((5,), float("nan"))}, []))
    assert torch.equal(policy.generator.get_state(), state)  # as the step-by-step path
    policy.theta.data = torch.zeros(20, 30)
    with torch.no_grad(), pytest.raises(ValueError, match="theta must have shape"):
        policy(td)
    with torch.no_grad(), pytest.raises(ValueError, match="theta must have shape"):
        policy.energy_weights(policy.state_coding(torch.rand(1, 5)))
    with pytest.raises(ValueError, match="n_width_actions must be an int >= 1"):
        QBoltzmannPolicy.from_specs(Bounded(0.0, 1.0, shape=(5,)), Bounded(-1.0, 1.0, shape=(4,)),
                                    cells=10, seed=0, n_width_actions=0)


def test_float64_inputs_beyond_float32_are_clamped_like_inputs_outside_the_box():
    coding = RectangularCoarseCoding([0.0, 0.0], [1.0, 1.0], 50, cells=10, seed=0)
    big = coding(torch.tensor([[1e39, 0.5]], dtype=torch.float64))
    assert torch.equal(big, coding(torch.tensor([[1.0, 0.5]])))
    with pytest.raises(ValueError, match="inf"):
        coding(torch.tensor([[float("inf"), 0.5]], dtype=torch.float64))


def test_the_compiled_coding_reads_float64_as_the_coding_rounds_it_to_float32():
    coding = RectangularCoarseCoding([0.0, -1.0], [1.0, 1.0], 50, cells=10, seed=0)
    gen = torch.Generator().manual_seed(0)
    x = torch.cat([torch.rand(200, 2, generator=gen, dtype=torch.float64) * 3 - 1,
                   torch.tensor([[1e39, -1e39], [0.1 + 1e-12, 0.3 - 1e-12]],
                                dtype=torch.float64)])
    out = torch.empty(x.shape[0], 50, dtype=torch.long)
    assert _kernels.grid_indices(x.numpy(), *_kernels.views(
        coding, "low", "scale", "cells", "lower", "upper"), out.numpy())
    coding.backend = get_backend("torch")
    assert torch.equal(out, coding(x))
    bad = x[:3].clone()
    bad[1, 0] = float("nan")
    assert not _kernels.grid_indices(bad.numpy(), *_kernels.views(
        coding, "low", "scale", "cells", "lower", "upper"), out[:3].numpy())


def test_policies_and_losses_pickle():
    import pickle

    policy = _policy(QBoltzmannPolicy)
    loss = QLearningLoss(policy)
    clone = pickle.loads(pickle.dumps(loss))
    assert torch.equal(clone.actor_network.theta, policy.theta)
    clone.actor_network.load_state_dict(policy.state_dict())  # the named hook rebuilds tables


def test_compiled_kernels_are_cached_in_the_user_cache_not_the_package(tmp_path):
    import subprocess
    import sys

    script = ("import numba\n"
              "from rrcc_torch.jit import njit\n"
              "@njit\n"
              "def twice(x):\n"
              "    return 2 * x\n"
              "assert twice(3) == 6\n"
              "assert numba.config.CACHE_DIR == '', numba.config.CACHE_DIR\n")
    env = {k: v for k, v in __import__("os").environ.items() if k != "NUMBA_CACHE_DIR"}
    env["XDG_CACHE_HOME"] = str(tmp_path / "cache")
    (tmp_path / "twice.py").write_text(script)  # numba caches functions of source files only
    subprocess.run([sys.executable, "twice.py"], env=env, check=True, cwd=tmp_path)
    cached = list((tmp_path / "cache" / "rrcc-torch" / "numba").rglob("*.nbi"))
    assert cached, "no cache index written in the user cache folder"
