"""QLearningLoss and QBoltzmannPolicy (Eq. 10) against plain references."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import Bounded

from rrcc_torch import QBoltzmannPolicy, QLearningLoss

T_S, T_A = 30, 20


def _policy(seed=0, **kwargs):
    return QBoltzmannPolicy.from_specs(
        Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=5,
        n_state_features=T_S, n_action_features=T_A, seed=seed, **kwargs,
    )


def _transition(policy, terminated=False, seed=0):
    gen = torch.Generator().manual_seed(seed)
    td = TensorDict({"observation": torch.rand(3, generator=gen)}, [])
    policy(td)
    td["next"] = TensorDict(
        {"observation": torch.rand(3, generator=gen), "reward": torch.randn(1, generator=gen),
         "done": torch.tensor([terminated]), "terminated": torch.tensor([terminated])}, [])
    return td


@pytest.mark.parametrize("terminated", [False, True], ids=["continuing", "terminated"])
@pytest.mark.parametrize("route", ["sgd", "step"])
def test_one_step_matches_reference_with_exact_max(route, terminated):
    policy = _policy()
    loss = QLearningLoss(policy, gamma=0.9, alpha=0.2)
    with torch.no_grad():
        policy.theta.normal_(generator=torch.Generator().manual_seed(3))
    td = _transition(policy, terminated)
    theta = policy.theta.detach().clone()
    f_s = policy.state_coding.dense(td["observation"])
    f_next = policy.state_coding.dense(td["next", "observation"])
    g_a = policy.action_coding.dense(td["action"])
    grid = policy.gibbs.grid()
    g_all = policy.action_coding.dense(policy.action_coding.cell_centres(grid))  # [C, 2T_a]
    norm = T_S * T_A
    q = (f_s @ theta @ g_a) / norm  # Eq. 8 form
    q_next_max = ((f_next @ theta @ g_all.T) / norm).max()  # flat max over the 5x5 grid
    target = td["next", "reward"].item() + (0.0 if terminated else 0.9 * q_next_max.item())
    expected = theta + 0.2 * (target - q) * torch.outer(f_s, g_a)  # each active pair moves
    if route == "sgd":
        optim = loss.make_optimizer()
        loss(td)["loss_qvalue"].backward()
        optim.step()
    else:
        loss.step(td)
    assert torch.allclose(policy.theta.detach(), expected, atol=1e-5)


def test_q_starts_at_q_init_everywhere():
    policy = _policy(q_init=20.0)
    td = _transition(policy)
    s = policy.state_indices(td)
    a = policy.action_indices(td["action_cells"])
    assert policy.theta_value(s, a).item() == pytest.approx(20.0)


def test_offset_and_width_are_mean_and_std_over_uniform_actions():
    policy = _policy(n_width_actions=20)
    with torch.no_grad():
        policy.theta.normal_(generator=torch.Generator().manual_seed(0))
    td = _transition(policy)
    v, c0 = policy.energy_weights(policy.state_indices(td).unsqueeze(0))
    state = policy.generator.get_state()
    offset, width = policy.offset_width(v, c0)
    policy.generator.set_state(state)
    cells = policy.gibbs.uniform_cells(20, policy.generator)
    s = policy.state_indices(td)
    q = torch.stack([policy.theta_value(s, policy.action_indices(c)) for c in cells])
    assert offset.item() == pytest.approx(q.mean().item(), abs=1e-5)
    assert width.item() == pytest.approx(q.std(correction=0).item(), abs=1e-5)


def test_eq10_normalisation_makes_sampling_invariant_to_the_scale_of_q():
    a, b = _policy(seed=4), _policy(seed=4)
    with torch.no_grad():
        a.theta.normal_(generator=torch.Generator().manual_seed(1))
        b.theta.copy_(a.theta * 3.0 + 5.0)  # Q -> 3Q + 5: same offset/width-normalised logits
    obs = TensorDict({"observation": torch.rand(64, 3)}, [64])
    assert torch.equal(a(obs.clone())["action_cells"], b(obs.clone())["action_cells"])


@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_sequential_update_in_one_compiled_call_equals_row_by_row_updates_to_the_bit(dtype):
    """Eight transitions updated in turn (``sequential=True``: one compiled call on numba) give
    the weights, TD errors and draws of eight one-row updates in torch ops and kernels."""
    import copy

    policy = _policy(seed=1).to(dtype)
    with torch.no_grad():
        policy.theta.normal_(generator=torch.Generator().manual_seed(1))
    g = torch.Generator().manual_seed(2)
    td = policy(TensorDict({"observation": torch.rand(8, 3, generator=g)}, [8]))
    td["next"] = TensorDict({
        "observation": torch.rand(8, 3, generator=g), "reward": torch.randn(8, 1, generator=g),
        "terminated": torch.rand(8, 1, generator=g) < 0.3}, [8])
    fused = QLearningLoss(policy)
    rows = copy.deepcopy(fused)
    for _ in range(3):
        a = fused.update(fused.transition(td), sequential=True)
        tr = rows.transition(td)
        b = torch.cat([rows.update(tr.row(i)) for i in range(8)])
        assert torch.equal(a, b)
    assert torch.equal(fused.actor_network.theta, rows.actor_network.theta)
    assert torch.equal(fused.actor_network.generator.get_state(),
                       rows.actor_network.generator.get_state())

