"""NGAC(λ): λ = 0 is Fig. 3, the traces equal a plain dense-trace NumPy loop, bad settings."""

import copy

import numpy as np
import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss

T_S, T_A = 30, 20


def _policy(seed=0):
    return GibbsBoltzmannPolicy.from_specs(
        Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=5,
        n_state_features=T_S, n_action_features=T_A, seed=seed).double()


def _batch(policy, n, seed=0):
    g = torch.Generator().manual_seed(seed)
    td = policy(TensorDict({"observation": torch.rand(n, 3, generator=g)}, [n]))
    td["next"] = TensorDict({
        "observation": torch.rand(n, 3, generator=g), "reward": torch.randn(n, 1, generator=g),
        "terminated": torch.rand(n, 1, generator=g) < 0.05}, [n])
    return td


def _numpy_ngac_lambda(loss, tr, lmbda, alpha_p, replacing, gamma, alpha):
    """The NGAC(λ) recursion on dense arrays, transition by transition."""
    v = loss.critic_weights.detach().numpy().copy()
    w = loss.advantage_weights.detach().numpy().copy()
    theta = loss.actor_network.theta.detach().numpy().copy()
    z, big_z = np.zeros_like(v), np.zeros_like(w)
    out = []
    for b in range(tr.state_idx.shape[0]):
        s, a, s2 = (x[b].numpy() for x in (tr.state_idx, tr.action_idx, tr.next_state_idx))
        f = np.zeros(len(v))
        f[s] = 1.0
        g = np.zeros(w.shape[1])
        g[a] = 1.0
        psi = np.outer(f, g)
        value, next_value = v[s].mean(), v[s2].mean()
        boot = float(tr.bootstrap[b])
        delta = float(tr.reward[b]) + gamma * boot * next_value - value
        adv = (psi * w).sum() / (T_S * T_A)
        z *= gamma * lmbda
        big_z *= gamma * lmbda
        if replacing:
            z = np.maximum(z, f)
            big_z = np.maximum(big_z, psi)
        else:
            z += f
            big_z += psi
        v += alpha * delta * z  # value-space steps: an active weight moves by α δ
        w += alpha * (delta * big_z - adv * psi)
        theta += alpha_p * w
        if boot == 0.0:
            z[:], big_z[:] = 0.0, 0.0
        out.append((delta, adv, value))
    return v, w, theta, np.array(out)


@pytest.mark.parametrize("trace", ["replacing", "accumulating"])
def test_traces_equal_a_plain_dense_trace_numpy_loop_over_100_transitions(trace):
    policy = _policy()
    loss = NGACLoss(policy, lmbda=0.8, trace=trace, gamma=0.95, alpha=0.1).double()
    td = _batch(policy, 100)
    tr = loss.transition(td)
    v, w, theta, terms = _numpy_ngac_lambda(loss, tr, 0.8, 0.01, trace == "replacing", 0.95,
                                            0.1)
    got = loss.update(tr, alpha_p=0.01, sequential=True)
    assert tr.bootstrap.eq(0).any()  # an episode ended inside: the traces restarted there
    np.testing.assert_allclose(got.numpy(), terms, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(loss.critic_weights.detach().numpy(), v, rtol=1e-9, atol=1e-12)
    np.testing.assert_allclose(loss.advantage_weights.detach().numpy(), w, rtol=1e-9,
                               atol=1e-12)
    np.testing.assert_allclose(policy.theta.detach().numpy(), theta, rtol=1e-9, atol=1e-12)


def test_lambda_zero_is_fig3_and_keeps_its_state_as_before():
    policy = _policy()
    plain, zero = NGACLoss(policy), NGACLoss(copy.deepcopy(policy), lmbda=0.0)
    assert plain.state_dict().keys() == zero.state_dict().keys()  # no trace buffers
    td = _batch(policy, 16)
    a = plain.update(plain.transition(td), 0.01, sequential=True)
    b = zero.update(zero.transition(td), 0.01, sequential=True)
    assert torch.equal(a, b)
    assert torch.equal(plain.advantage_weights, zero.advantage_weights)
    assert torch.equal(plain.actor_network.theta, zero.actor_network.theta)


def test_the_trace_recursion_without_decay_is_fig3_to_rounding():
    """λ > 0 with γλ forced to 0 runs the trace code on Fig. 3's numbers."""
    policy = _policy()
    fig3 = NGACLoss(policy, gamma=0.0).double()
    traced = NGACLoss(copy.deepcopy(policy), gamma=0.0, lmbda=0.5).double()
    td = _batch(policy, 16)
    fig3.update(fig3.transition(td), 0.01, sequential=True)
    traced.update(traced.transition(td), 0.01, sequential=True)
    for x, y in ((fig3.critic_weights, traced.critic_weights),
                 (fig3.advantage_weights, traced.advantage_weights),
                 (fig3.actor_network.theta, traced.actor_network.theta)):
        torch.testing.assert_close(x, y, rtol=1e-12, atol=1e-12)


def test_an_ended_episode_restarts_the_traces():
    policy = _policy()
    loss = NGACLoss(policy, lmbda=0.9)
    td = _batch(policy, 2)
    tr = loss.transition(td)
    loss.update(tr.row(0), 0.01, ended=torch.tensor([False]))
    assert loss.advantage_trace.abs().sum() > 0
    loss.update(tr.row(1), 0.01, ended=torch.tensor([True]))
    assert loss.critic_trace.abs().sum() == 0 and loss.advantage_trace.abs().sum() == 0


@pytest.mark.parametrize("kwargs, message", [
    ({"lmbda": 1.5}, "lmbda must be a finite number >= 0 and <= 1, got 1.5"),
    ({"lmbda": -0.1}, "lmbda"),
    ({"lmbda": 0.5, "trace": "dutch"}, "unknown trace 'dutch'"),
])
def test_bad_trace_settings_are_refused_naming_them(kwargs, message):
    with pytest.raises(ValueError, match=message):
        NGACLoss(_policy(), **kwargs)


def test_a_batch_without_sequential_is_refused_for_traces():
    policy = _policy()
    loss = NGACLoss(policy, lmbda=0.5)
    with pytest.raises(ValueError, match="needs sequential=True"):
        loss.update(loss.transition(_batch(policy, 4)), 0.01)


def test_train_with_traces_resumes_exactly(tmp_path):
    from rrcc_torch.trainers import train

    run = {"task": "target-2", "steps": 200, "window": 100, "checkpoint_every": 100,
           "lmbda": 0.7, "trace": "accumulating"}
    train(**run, out=tmp_path / "run", stop_after=100)
    resumed = train(**run, out=tmp_path / "run", resume=True)
    straight = train(**run)
    assert [r["avg_reward"] for r in resumed.curve] == [r["avg_reward"] for r in straight.curve]
    assert torch.equal(resumed.loss.advantage_trace, straight.loss.advantage_trace)


def test_the_compiled_trace_update_equals_the_torch_one_to_rounding():
    torch_policy = _policy().use_backend("torch")
    compiled_policy = copy.deepcopy(torch_policy).use_backend("numba")
    a = NGACLoss(torch_policy, lmbda=0.8).double()
    b = NGACLoss(compiled_policy, lmbda=0.8).double()
    td = _batch(torch_policy, 50)
    da = a.update(a.transition(td), 0.01, sequential=True)
    db = b.update(b.transition(td), 0.01, sequential=True)
    torch.testing.assert_close(da.double(), db, rtol=1e-9, atol=1e-12)
    for x, y in ((a.advantage_weights, b.advantage_weights), (a.critic_trace, b.critic_trace),
                 (a.actor_network.theta, b.actor_network.theta)):
        torch.testing.assert_close(x, y, rtol=1e-9, atol=1e-12)


def test_step_updates_a_collectors_batch_in_turn_restarting_the_traces_where_it_was_done():
    # a truncated episode (done, not terminated) ends the traces as train()'s loop ends them
    policy = _policy(1)
    td = _batch(policy, 6, seed=1)
    td["next", "terminated"] = torch.zeros(6, 1, dtype=torch.bool)
    td["next", "done"] = torch.tensor([False, False, True, False, False, False]).reshape(6, 1)
    stepped, updated = (NGACLoss(copy.deepcopy(policy), lmbda=0.8) for _ in range(2))
    stepped.step(td, alpha_p=0.01)
    tr = updated.transition(td)
    updated.update(tr, alpha_p=0.01, sequential=True, ended=td["next", "done"].reshape(6))
    for name in ("critic_weights", "advantage_weights", "critic_trace", "advantage_trace"):
        assert torch.equal(getattr(stepped, name), getattr(updated, name)), name
    ignored = NGACLoss(copy.deepcopy(policy), lmbda=0.8)  # the flags matter here
    ignored.update(tr, alpha_p=0.01, sequential=True)
    assert not torch.equal(ignored.critic_weights, stepped.critic_weights)


def test_traces_have_no_autograd_form_so_sgd_is_refused():
    from rrcc_torch.trainers import TrainConfig

    with pytest.raises(ValueError, match=r"NGAC\(λ\) \(lmbda=0.5\) has no autograd form"):
        NGACLoss(_policy(), lmbda=0.5).make_optimizer()
    with pytest.raises(ValueError, match="lmbda=0.5 needs update 'step'"):
        TrainConfig(task="target-2", algo="ngac", lmbda=0.5, update="sgd").check()
    NGACLoss(_policy()).make_optimizer()  # Fig. 3's
