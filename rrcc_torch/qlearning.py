"""The paper's Q-learning baseline (Sec. 5.1, Eq. 10) as a TorchRL ``LossModule``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from rrcc_torch._checks import as_int
from rrcc_torch._td_loss import LinearTDLoss, Transition, check_finite_update
from rrcc_torch.policy import QBoltzmannPolicy

__all__ = ["QLearningLoss"]


class QLearningLoss(LinearTDLoss):
    """One-step Q-learning over the same coding and sampler as the actor-critic (D7).

    ``Q(s, a)`` is the actor's Θ (Eq. 8 form, weights ``actor_network.theta``); the target is
    ``r + γ max_a' Q(s', a')`` (no bootstrap when terminated). The max is taken over the local
    maximisers that coordinate-wise ascent on the Gibbs conditionals reaches from the action
    taken and ``n_max_starts`` uniformly drawn actions: the grid is never enumerated.

    ``loss_qvalue``, stepped by SGD with lr ``alpha`` (``loss.make_optimizer()``), moves
    ``Q(s, a)`` by ``α (target - Q)`` (``step_size="value"``, D4), i.e. each active weight
    by ``α (target - Q)``; ``step_size="literal"`` is the plain gradient step, ``T_s T_a`` times
    smaller. :meth:`step` does the same in place without autograd.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from rrcc_torch import QBoltzmannPolicy, QLearningLoss
        >>> policy = QBoltzmannPolicy.from_specs(
        ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10, seed=0)
        >>> loss = QLearningLoss(policy)
        >>> td = policy(TensorDict({"observation": torch.rand(4, 3)}, [4]))
        >>> td["next"] = TensorDict({"observation": torch.rand(4, 3), "reward": torch.ones(4, 1),
        ...     "done": torch.zeros(4, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(4, 1, dtype=torch.bool)}, [4])
        >>> loss(td)["loss_qvalue"].backward()
        >>> loss.make_optimizer().step()
    """

    out_keys = ["loss_qvalue"]
    actor_network: QBoltzmannPolicy

    def __init__(
        self,
        actor_network: QBoltzmannPolicy,
        *,
        gamma: float = 0.9,
        alpha: float = 0.2,
        step_size: str = "value",
        n_max_starts: int = 20,
        max_sweeps: int = 50,
    ):
        super().__init__(actor_network, gamma=gamma, alpha=alpha, step_size=step_size)
        self.n_max_starts = as_int(n_max_starts, "n_max_starts", minimum=0)
        self.max_sweeps = as_int(max_sweeps, "max_sweeps")
        n_s, n_a = actor_network.n_state_features, actor_network.n_action_features
        self._scale = float(n_s * n_a) if step_size == "value" else 1.0

    @torch.no_grad()
    def max_next_value(self, tr: Transition) -> torch.Tensor:
        """``max_a' Q(s', a')`` by coordinate ascent from the taken and uniform actions."""
        actor = self.actor_network
        v, c0 = actor.energy_weights(tr.next_state_idx)
        batch = v.shape[0]
        uniform = actor.gibbs.uniform_cells(batch * self.n_max_starts, actor.generator)
        starts = torch.cat(
            [tr.action_cells[:, None], uniform.reshape(batch, self.n_max_starts, -1)], dim=1
        )
        _, energy = actor.gibbs.ascend(v, starts, self.max_sweeps)
        return c0 + energy

    def _terms(self, tr: Transition) -> tuple[torch.Tensor, torch.Tensor]:
        q = self.actor_network.theta_value(tr.state_idx, tr.action_idx)
        dtype = q.dtype  # the Q weights': float64 weights get a float64 target
        target = tr.reward.to(dtype) + self.gamma * tr.bootstrap.to(dtype) * \
            self.max_next_value(tr)
        return q, target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tr = self.transition(tensordict)
        q, target = self._terms(tr)
        loss = 0.5 * self._scale * (target - q).pow(2)
        return TensorDict(
            {
                "loss_qvalue": loss.mean(),
                "td_error": (target - q).detach().mean(),
                "q_value": q.detach().mean(),
            },
            batch_size=[],
        )

    def make_optimizer(self) -> torch.optim.SGD:
        """Plain SGD with lr ``alpha`` on the Q weights."""
        return torch.optim.SGD([self.actor_network.theta], lr=self.alpha)

    @torch.no_grad()
    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The Q-learning update in place, without autograd; returns the diagnostics."""
        tr = self.transition(tensordict)
        q, target = self._terms(tr)
        batch, n_s = tr.state_idx.shape
        n_a = tr.action_idx.shape[-1]
        check_finite_update(float((target - q).sum()))
        per_pair = self.alpha * self._scale / (n_s * n_a) * (target - q) / batch
        tr.outer_update(self.actor_network.theta, per_pair, inplace=True)
        return TensorDict({"td_error": (target - q).mean(), "q_value": q.mean()}, batch_size=[])
