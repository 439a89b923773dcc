"""NGACLoss against a plain-loop reference of Fig. 3 written from the paper."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss

T_S, T_A = 30, 20


def _policy(seed=0):
    return GibbsBoltzmannPolicy.from_specs(
        Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
        n_state_features=T_S, n_action_features=T_A, seed=seed,
    )


def _transition(policy, batch=(), terminated=False, seed=0):
    gen = torch.Generator().manual_seed(seed)
    td = TensorDict({"observation": torch.rand(*batch, 3, generator=gen)}, batch)
    policy(td)
    td["next"] = TensorDict(
        {
            "observation": torch.rand(*batch, 3, generator=gen),
            "reward": torch.randn(*batch, 1, generator=gen),
            "done": torch.full((*batch, 1), terminated),
            "terminated": torch.full((*batch, 1), terminated),
        },
        batch,
    )
    return td


def _reference_fig3(policy, critic, w, theta, td, alpha, alpha_p, gamma, literal=False):
    """Fig. 3, steps 2-5, with plain Python loops over the dense features (Eq. 3, 6-8)."""
    f_s = policy.state_coding.dense(td["observation"]).tolist()
    f_next = policy.state_coding.dense(td["next", "observation"]).tolist()
    g_a = policy.action_coding.dense(td["action"]).tolist()
    reward = td["next", "reward"].item()
    end = td["next", "terminated"].item()
    n_s, n_a = len(f_s), len(g_a)
    t_s, t_a = n_s // 2, n_a // 2
    value = sum(critic[i] * f_s[i] for i in range(n_s)) / t_s  # Eq. 3, ||F|| = T_s
    next_value = 0.0 if end else sum(critic[i] * f_next[i] for i in range(n_s)) / t_s
    psi = [[f_s[j] * g_a[k] / (t_s * t_a) for k in range(n_a)] for j in range(n_s)]
    adv = sum(psi[j][k] * w[j][k] for j in range(n_s) for k in range(n_a))  # step 2
    delta = reward + gamma * next_value - value  # step 3
    for i in range(n_s):  # V(s) <- V(s) + alpha delta: each active weight moves by alpha delta
        critic[i] += alpha * delta * f_s[i] / (t_s if literal else 1)
    for j in range(n_s):  # step 4
        for k in range(n_a):
            basis = psi[j][k] if literal else f_s[j] * g_a[k]
            w[j][k] += alpha * (delta - adv) * basis
    for j in range(n_s):  # step 5, with the w just updated
        for k in range(n_a):
            theta[j][k] += alpha_p * w[j][k]
    return delta, adv


def _prepare(policy, loss, seed=1):
    gen = torch.Generator().manual_seed(seed)
    with torch.no_grad():
        policy.theta.normal_(generator=gen)
        loss.critic_weights.add_(torch.randn(loss.critic_weights.shape, generator=gen))
        loss.advantage_weights.normal_(generator=gen)


@pytest.mark.parametrize("terminated", [False, True], ids=["continuing", "terminated"])
@pytest.mark.parametrize("step_size", ["value", "literal"])
@pytest.mark.parametrize("route", ["sgd", "step"])
def test_one_step_matches_plain_loop_reference(route, step_size, terminated):
    policy = _policy()
    loss = NGACLoss(policy, gamma=0.9, alpha=0.2, step_size=step_size)
    _prepare(policy, loss)
    td = _transition(policy, terminated=terminated)
    critic = loss.critic_weights.detach().tolist()
    w = loss.advantage_weights.detach().tolist()
    theta = policy.theta.detach().tolist()
    delta, adv = _reference_fig3(policy, critic, w, theta, td, 0.2, 0.001, 0.9,
                                 literal=step_size == "literal")
    if route == "sgd":
        optim = loss.make_optimizer(alpha_p=0.001)
        out = loss(td)
        optim.zero_grad()
        sum(out[k] for k in out.keys() if k.startswith("loss_")).backward()
        optim.step()
    else:
        out = loss.step(td, alpha_p=0.001)
    assert out["td_error"].item() == pytest.approx(delta, abs=1e-5)
    assert out["advantage"].item() == pytest.approx(adv, abs=1e-5)
    assert torch.allclose(loss.critic_weights.detach(), torch.tensor(critic), atol=1e-5)
    assert torch.allclose(loss.advantage_weights.detach(), torch.tensor(w), atol=1e-5)
    assert torch.allclose(policy.theta.detach(), torch.tensor(theta), atol=1e-5)


def test_critic_starts_at_v_init_and_theta_moves_by_the_updated_w():
    policy = _policy()
    loss = NGACLoss(policy, v_init=20.0)
    td = _transition(policy)
    assert loss.state_value(policy.state_indices(td)).item() == pytest.approx(20.0)
    loss.step(td, alpha_p=0.5)
    # w started at zero, so theta = 0.5 * w_new exactly (step 5 uses the updated w)
    assert loss.advantage_weights.abs().sum() > 0
    assert torch.allclose(policy.theta, 0.5 * loss.advantage_weights)


def test_batches_are_mean_reduced_and_sgd_equals_step_on_any_batch_shape():
    a_policy, b_policy = _policy(), _policy()
    a, b = NGACLoss(a_policy), NGACLoss(b_policy)
    td = _transition(a_policy, batch=(2, 3))
    optim = a.make_optimizer(alpha_p=0.01)
    out = a(td)
    assert out["loss_critic"].shape == ()
    sum(out[k] for k in out.keys() if k.startswith("loss_")).backward()
    optim.step()
    b.step(td, alpha_p=0.01)
    for p, q in zip(a.parameters(), b.parameters(), strict=True):
        assert torch.allclose(p, q, atol=1e-6)


def test_set_keys_renames_what_the_loss_reads():
    policy = _policy()
    loss = NGACLoss(policy)
    td = _transition(policy)
    td.rename_key_("action_cells", "cells")
    td["next"].rename_key_("reward", "r")
    loss.set_keys(action_cells="cells", reward="r")
    assert "cells" in loss.in_keys and ("next", "r") in loss.in_keys
    assert torch.isfinite(loss(td)["loss_critic"])
    with pytest.raises(ValueError, match="not an accepted"):
        loss.set_keys(nonsense="x")


def test_missing_next_and_nan_reward_give_clear_errors():
    policy = _policy()
    loss = NGACLoss(policy)
    td = _transition(policy)
    with pytest.raises(KeyError, match="next"):
        loss(td.exclude("next"))
    td["next", "reward"] = torch.full((1,), float("nan"))
    with pytest.raises(ValueError, match="NaN"):
        loss(td)


@pytest.mark.parametrize("loss_class", ["NGACLoss", "QLearningLoss"])
def test_float64_weights_give_a_float64_td_target(loss_class):
    """γ, the reward and the bootstrap flag enter the target in the weights' dtype: with V = 20
    (Q = 20) everywhere and reward 0, δ is 0.9 · 20 - 20 exactly in float64."""
    import rrcc_torch

    policy_class = rrcc_torch.QBoltzmannPolicy if loss_class == "QLearningLoss" else \
        GibbsBoltzmannPolicy
    policy = policy_class.from_specs(
        Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
        n_state_features=T_S, n_action_features=T_A, seed=0)
    if loss_class == "NGACLoss":
        loss = NGACLoss(policy).double()
    else:
        with torch.no_grad():
            policy.theta.fill_(20.0)
        loss = rrcc_torch.QLearningLoss(policy).double()
    td = _transition(policy)
    td["next", "reward"] = torch.zeros(1)
    out = loss(td)
    assert out["td_error"].dtype == torch.float64
    assert out["td_error"].item() == 0.9 * 20.0 - 20.0


@pytest.mark.parametrize("batch", [(), (4,)])
def test_the_policy_writes_the_features_it_coded_and_the_loss_reads_them(batch):
    policy = _policy()
    td = _transition(policy, batch)
    assert torch.equal(td["state_features"], policy.state_coding(td["observation"]))
    assert torch.equal(td["action_features"],
                       policy.action_coding.indices_from_cells(td["action_cells"]))
    recoded = td.clone()
    del recoded["state_features"], recoded["action_features"]  # the loss codes them itself
    bad = td.clone()
    bad["state_features"] = torch.full_like(td["state_features"], 10**6)  # not indices: recoded
    outs = []
    for case in (td, recoded, bad):
        loss = NGACLoss(_policy())
        stats = loss.step(case, 0.01)
        outs.append((stats["td_error"], loss.critic_weights.detach().clone(),
                     loss.actor_network.theta.detach().clone()))
    for other in outs[1:]:
        assert all(torch.equal(a, b) for a, b in zip(outs[0], other, strict=True))
