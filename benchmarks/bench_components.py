"""Cost per call of the hot-path components against plain NumPy loops.

The setting is the paper's largest crawler (Sec. 5.1, Table 1, 4 legs): a 12-D state (8 joint
angles on 10 cells, 4 touch bits on 2 cells), an 8-D action on 10 cells per axis,
``T_s = T_a = 200`` rectangles (D9). Components, each at batch 1 and 64, on one thread:

* coding forward -- ``RectangularCoarseCoding.forward``: active indices of Eq. 6;
* Θ evaluation -- ``policy.energy_weights`` (``v``: the per-action-feature weights of Eq. 8 for
  one state) and ``policy.theta_value`` (Θ(s, a) of Eq. 8 for one pair);
* one Gibbs sweep -- ``GibbsSampler.sample(..., sweeps=1)`` (Eq. 9 on every axis once, with
  the per-call set-up), and the marginal cost of a sweep, ``(t(41) - t(1)) / 40``;
* one NGAC update -- ``NGACLoss.step`` (Fig. 3 steps 2-5, mean over the batch, D4/D5).

Each reference is written from the paper as plain loops over the batch, the features and the
candidate cells, with NumPy for the small vectors inside (``np_*`` below); the reference
results are checked against the library's before timing. The ratio NumPy / torch is what the
vectorisation (and the incremental Gibbs counts of D6) buys.

Usage: ``python benchmarks/bench_components.py [--quick]``.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch
from _timing import fmt_time, machine, per_call  # benchmarks/_timing.py
from tensordict import TensorDict

from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss, RectangularCoarseCoding

T = 200  # T_s = T_a (Sec. 5.1)
ACTION_DIM, ACTION_CELLS = 8, 10
STATE_LOW = [-1.0] * 8 + [-0.5] * 4
STATE_HIGH = [1.0] * 8 + [1.5] * 4
STATE_CELLS = [10] * 8 + [2] * 4
GAMMA, ALPHA, ALPHA_P = 0.9, 0.2, 0.001






# ---------------------------------------------------------------- plain NumPy references
class NumpyCoding:
    """Rectangles as arrays; membership tested one feature at a time (Sec. 3, Eq. 6)."""

    def __init__(self, coding: RectangularCoarseCoding):
        self.low = coding.low.numpy().astype(np.float64)
        self.high = coding.high.numpy().astype(np.float64)
        self.cells = coding.cells.numpy()
        self.lower, self.upper = coding.lower.numpy(), coding.upper.numpy()
        self.n = coding.n_features

    def cell_index(self, x: np.ndarray) -> np.ndarray:
        idx = np.floor((x - self.low) * self.cells / (self.high - self.low)).astype(np.int64)
        return np.minimum(np.maximum(idx, 0), self.cells - 1)

    def active_from_cells(self, c: np.ndarray) -> np.ndarray:
        """f_j for one input given as cells ``[d]``: loop over the rectangles."""
        f = np.zeros(self.n, dtype=bool)
        for j in range(self.n):
            f[j] = bool(np.all((self.lower[j] <= c) & (c < self.upper[j])))
        return f

    def indices(self, x: np.ndarray) -> np.ndarray:
        """Active indices of Eq. 6 (``j`` if f_j = 1 else ``T + j``) for ``x [B, d]``."""
        out = np.empty((x.shape[0], self.n), dtype=np.int64)
        for b in range(x.shape[0]):
            f = self.active_from_cells(self.cell_index(x[b]))
            for j in range(self.n):
                out[b, j] = j if f[j] else self.n + j
        return out


def np_energy_weights(theta: np.ndarray, state_idx: np.ndarray) -> np.ndarray:
    """``v`` of Eq. 8 with the complements folded in: ``u = Σ_{j active} θ_j``,
    ``v = (u[:T_a] - u[T_a:]) / (T_s T_a)``; loop over the batch and the active rows."""
    n_s, n_a = state_idx.shape[1], theta.shape[1] // 2
    out = np.empty((state_idx.shape[0], n_a))
    for b in range(state_idx.shape[0]):
        u = np.zeros(theta.shape[1])
        for j in state_idx[b]:
            u += theta[j]
        out[b] = (u[:n_a] - u[n_a:]) / (n_s * n_a)
    return out


def np_theta_value(theta: np.ndarray, state_idx: np.ndarray, action_idx: np.ndarray
                   ) -> np.ndarray:
    """Θ(s, a) of Eq. 8: ``1/(T_s T_a) Σ_j Σ_k F_j G_k θ_jk`` over the active pairs."""
    out = np.empty(state_idx.shape[0])
    for b in range(state_idx.shape[0]):
        total = 0.0
        for j in state_idx[b]:
            total += theta[j, action_idx[b]].sum()
        out[b] = total / (state_idx.shape[1] * action_idx.shape[1])
    return out


def np_gibbs_sweep(coding: NumpyCoding, v: np.ndarray, cells: np.ndarray,
                   rng: np.random.Generator) -> np.ndarray:
    """One systematic sweep of Eq. 9 per chain: for each axis, Θ of every candidate cell on it
    (all rectangles re-tested), then a draw from the softmax."""
    cells = cells.copy()
    for b in range(cells.shape[0]):
        for n in range(cells.shape[1]):
            logits = np.empty(coding.cells[n])
            for d in range(coding.cells[n]):
                a = cells[b].copy()
                a[n] = d
                g = np.all((coding.lower <= a) & (a < coding.upper), axis=1)  # g_k(a)
                logits[d] = g @ v[b]
            p = np.exp(logits - logits.max())
            cells[b, n] = rng.choice(len(p), p=p / p.sum())
    return cells


class NumpyNGAC:
    """Fig. 3 steps 2-5 with the eligibility F(s)G(a)/(T_s T_a) (Sec. 4.1), value-space steps
    (D4), the updated w in step 5 (D5), and the batch mean of per-transition updates."""

    def __init__(self, coding: NumpyCoding, critic: np.ndarray, w: np.ndarray, theta: np.ndarray):
        self.coding = coding
        self.critic, self.w, self.theta = critic.copy(), w.copy(), theta.copy()

    def step(self, obs: np.ndarray, action_idx: np.ndarray, next_obs: np.ndarray,
             reward: np.ndarray, bootstrap: np.ndarray, alpha_p: float) -> None:
        s_idx, s_next = self.coding.indices(obs), self.coding.indices(next_obs)
        batch = obs.shape[0]
        critic_new, w_new = self.critic.copy(), self.w.copy()
        for b in range(batch):
            value = self.critic[s_idx[b]].mean()  # Eq. 3
            target = reward[b] + GAMMA * bootstrap[b] * self.critic[s_next[b]].mean()
            delta = target - value  # step 3
            adv = sum(self.w[j, action_idx[b]].sum() for j in s_idx[b]) / (
                s_idx.shape[1] * action_idx.shape[1])  # step 2: Â = ψᵀw
            critic_new[s_idx[b]] += ALPHA * delta / batch  # V(s) moves by αδ
            for j in s_idx[b]:  # step 4: Â moves by α(δ - Â)
                w_new[j, action_idx[b]] += ALPHA * (delta - adv) / batch
        self.critic, self.w = critic_new, w_new
        self.theta += alpha_p * self.w  # step 5 with the updated w


# ---------------------------------------------------------------- the benchmark
def build(seed: int = 0) -> tuple[GibbsBoltzmannPolicy, NGACLoss]:
    state = RectangularCoarseCoding(STATE_LOW, STATE_HIGH, T, cells=STATE_CELLS, seed=seed)
    action = RectangularCoarseCoding([-1.0] * ACTION_DIM, [1.0] * ACTION_DIM, T,
                                     cells=ACTION_CELLS, seed=seed + 1)
    policy = GibbsBoltzmannPolicy(state, action, seed=seed + 2)
    loss = NGACLoss(policy, gamma=GAMMA, alpha=ALPHA)
    with torch.no_grad():  # non-trivial parameters, as after some learning
        gen = torch.Generator().manual_seed(seed)
        policy.theta.normal_(0.0, 5.0, generator=gen)
        loss.advantage_weights.normal_(0.0, 1.0, generator=gen)
        loss.critic_weights.add_(torch.randn(2 * T, generator=gen))
    return policy, loss


def observations(batch: int, gen: torch.Generator) -> torch.Tensor:
    x = torch.rand(batch, 12, generator=gen)
    x[:, :8] = 2 * x[:, :8] - 1
    x[:, 8:] = (x[:, 8:] > 0.5).float()  # touch bits
    return x


def bench(batch: int, min_time: float) -> list[tuple[str, float, float]]:
    """Rows (component, torch seconds per call, numpy seconds per call) at ``batch``."""
    policy, loss = build()
    coding, sampler = policy.state_coding, policy.gibbs
    np_coding, np_action = NumpyCoding(coding), NumpyCoding(policy.action_coding)
    gen = torch.Generator().manual_seed(1)
    rng = np.random.default_rng(1)
    obs, next_obs = observations(batch, gen), observations(batch, gen)
    cells = sampler.uniform_cells(batch, gen)
    theta = policy.theta.detach().numpy().astype(np.float64)
    with torch.no_grad():
        state_idx = coding(obs)
        action_idx = policy.action_indices(cells)
        v, _ = policy.energy_weights(state_idx)
    scale = torch.ones(batch)
    obs_np, state_np, action_np = obs.numpy(), state_idx.numpy(), action_idx.numpy()
    v_np, cells_np = v.numpy().astype(np.float64), cells.numpy()
    td = TensorDict({
        "observation": obs, "action_cells": cells,
        "next": {"observation": next_obs, "reward": torch.randn(batch, 1, generator=gen),
                 "done": torch.zeros(batch, 1, dtype=torch.bool),
                 "terminated": torch.zeros(batch, 1, dtype=torch.bool)},
    }, [batch])

    # the references compute what the library computes
    assert np.array_equal(np_coding.indices(obs_np), state_np)
    assert np.allclose(np_energy_weights(theta, state_np), v_np, atol=1e-6)
    with torch.no_grad():
        theta_t = policy.theta_value(state_idx, action_idx).numpy()
    assert np.allclose(np_theta_value(theta, state_np, action_np), theta_t, rtol=1e-4, atol=1e-5)
    ref = NumpyNGAC(np_coding, loss.critic_weights.detach().numpy().astype(np.float64),
                    loss.advantage_weights.detach().numpy().astype(np.float64), theta)
    reward_np = td["next", "reward"].numpy()[:, 0].astype(np.float64)
    ones_np = np.ones(batch)
    ref.step(obs_np, action_np, next_obs.numpy(), reward_np, ones_np, ALPHA_P)
    _, check_loss = build()
    check_loss.step(td, ALPHA_P)
    assert np.allclose(ref.theta, check_loss.actor_network.theta.detach().numpy(), atol=1e-4)
    assert np.allclose(ref.w, check_loss.advantage_weights.detach().numpy(), atol=1e-4)
    assert np.allclose(ref.critic, check_loss.critic_weights.detach().numpy(), atol=1e-4)

    np_time = min_time / 2  # the loops are slow; fewer repeats suffice
    rows = []
    with torch.no_grad():
        rows.append(("coding forward (state, Eq. 6)", per_call(lambda: coding(obs), min_time),
                     per_call(lambda: np_coding.indices(obs_np), np_time)))
        rows.append(("Θ: energy_weights v (Eq. 8)",
                     per_call(lambda: policy.energy_weights(state_idx), min_time),
                     per_call(lambda: np_energy_weights(theta, state_np), np_time)))
        rows.append(("Θ: theta_value Θ(s,a) (Eq. 8)",
                     per_call(lambda: policy.theta_value(state_idx, action_idx), min_time),
                     per_call(lambda: np_theta_value(theta, state_np, action_np), np_time)))
        one = per_call(lambda: sampler.sample(v, scale, 1, cells, gen), min_time)
        many = per_call(lambda: sampler.sample(v, scale, 41, cells, gen), min_time)
        np_sweep = per_call(lambda: np_gibbs_sweep(np_action, v_np, cells_np, rng), np_time)
        rows.append(("Gibbs: one sweep incl. set-up (Eq. 9)", one, np_sweep))
        rows.append(("Gibbs: marginal sweep (t(41)-t(1))/40", (many - one) / 40, np_sweep))
    rows.append(("NGAC update, loss.step (Fig. 3)", per_call(lambda: loss.step(td, ALPHA_P),
                                                             min_time),
                 per_call(lambda: ref.step(obs_np, action_np, next_obs.numpy(), reward_np,
                                           ones_np, ALPHA_P), np_time)))
    return rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="short timings")
    args = parser.parse_args()
    torch.set_num_threads(1)
    min_time = 0.1 if args.quick else 0.5
    print(f"machine: {machine()}\n")
    results = {b: bench(b, min_time) for b in (1, 64)}
    print("| component | batch | torch per call | per item | NumPy loop per call "
          "| NumPy / torch |")
    print("|---|---|---|---|---|---|")
    for batch, rows in results.items():
        for name, t_torch, t_np in rows:
            print(f"| {name} | {batch} | {fmt_time(t_torch)} | {fmt_time(t_torch / batch)} "
                  f"| {fmt_time(t_np)} | {t_np / t_torch:.3g} |")


if __name__ == "__main__":
    main()
