"""The natural-gradient actor-critic of Fig. 3 as a TorchRL ``LossModule``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from rrcc_torch import _kernels
from rrcc_torch._checks import as_real
from rrcc_torch._td_loss import LinearTDLoss, Transition, check_finite_update
from rrcc_torch.policy import GibbsBoltzmannPolicy

__all__ = ["NGACLoss"]


class NGACLoss(LinearTDLoss):
    """Natural-gradient actor-critic (Fig. 3) with rectangular coarse coding.

    Owns the critic's ``critic_weights`` (V of Eq. 3 over ``F(s)``, initialised to ``v_init``)
    and the ``advantage_weights`` ``w`` (``[2T_s, 2T_a]``, zero); the actor's ``theta`` lives in
    ``actor_network``. With the eligibility approximated as ``ψ = F(s) G(a)ᵀ / (T_s T_a)``
    (Sec. 4.1), one transition gives

    * ``Â = ψᵀ w`` (step 2), ``δ = r + γ V(s') - V(s)`` (step 3, ``V(s') = 0`` if terminated);
    * ``loss_critic``: its SGD step with lr ``alpha`` is ``V(s) ← V(s) + α δ`` (step 3);
    * ``loss_advantage``: its SGD step with lr ``alpha`` moves ``w`` so that ``Â`` moves by
      ``α (δ - Â)`` (step 4);
    * ``loss_actor = -Σ θ ⊙ w_new``, where ``w_new`` is ``w`` after that step: its SGD step with
      lr ``alpha_p`` is ``θ ← θ + α_p w_new`` (step 5, with the *updated* ``w``, D5).

    So ``loss.make_optimizer(alpha_p)`` (plain SGD, lr ``alpha`` on the critic and ``w``,
    ``alpha_p`` on ``θ``) stepped on the sum of the ``loss_*`` entries is exactly Fig. 3.
    :meth:`step` does the same update in place without autograd, which is faster.

    ``step_size="value"`` (default, D4) reads ``α`` as a step in value space, as in tile
    coding: each active critic weight moves by ``αδ``. ``step_size="literal"`` takes the
    gradient reading ``w ← w + α (δ - Â) ψ`` and ``V``'s weights by ``α δ F(s)/‖F(s)‖``, which is
    ``T_s`` (critic) and ``T_s T_a`` (advantage) times smaller.

    A batch of transitions is mean-reduced: the update is the mean of the per-transition ones.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss
        >>> policy = GibbsBoltzmannPolicy.from_specs(
        ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10, seed=0)
        >>> loss = NGACLoss(policy)
        >>> optim = loss.make_optimizer(alpha_p=0.001)
        >>> td = policy(TensorDict({"observation": torch.rand(8, 3)}, [8]))
        >>> td["next"] = TensorDict({"observation": torch.rand(8, 3), "reward": torch.ones(8, 1),
        ...     "done": torch.zeros(8, 1, dtype=torch.bool),
        ...     "terminated": torch.zeros(8, 1, dtype=torch.bool)}, [8])
        >>> out = loss(td)
        >>> sorted(k for k in out.keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_advantage', 'loss_critic']
        >>> sum(out[k] for k in out.keys() if k.startswith("loss_")).backward()
        >>> optim.step()
    """

    out_keys = ["loss_critic", "loss_advantage", "loss_actor"]

    def __init__(
        self,
        actor_network: GibbsBoltzmannPolicy,
        *,
        gamma: float = 0.9,
        alpha: float = 0.2,
        v_init: float = 20.0,
        step_size: str = "value",
    ):
        super().__init__(actor_network, gamma=gamma, alpha=alpha, step_size=step_size)
        n_s, n_a = actor_network.n_state_features, actor_network.n_action_features
        self.critic_weights = nn.Parameter(torch.full((2 * n_s,), as_real(v_init, "v_init")))
        self.advantage_weights = nn.Parameter(torch.zeros(2 * n_s, 2 * n_a))
        value_steps = step_size == "value"
        # loss scales that make an SGD step of lr alpha the value-space step (D4)
        self._critic_scale = float(n_s) if value_steps else 1.0
        self._advantage_scale = float(n_s * n_a) if value_steps else 1.0

    def state_value(self, state_idx: torch.Tensor) -> torch.Tensor:
        """V(s) of Eq. 3: the mean of the critic weights of the ``T_s`` active features."""
        return self.critic_weights[state_idx].mean(-1)

    def advantage(self, state_idx: torch.Tensor, action_idx: torch.Tensor) -> torch.Tensor:
        """Â(s, a) = ψᵀ w (Fig. 3 step 2): the mean of ``w`` over the active pairs."""
        if state_idx.shape[:-1] != action_idx.shape[:-1]:
            raise ValueError(f"state and action features need the same batch shape, got "
                             f"{tuple(state_idx.shape)} and {tuple(action_idx.shape)}")
        flat = state_idx.reshape(-1, state_idx.shape[-1])
        rows = nn.functional.embedding_bag(flat, self.advantage_weights, mode="sum")
        pairs = rows.gather(-1, action_idx.reshape(flat.shape[0], -1)).sum(-1)
        return pairs.reshape(state_idx.shape[:-1]) / (state_idx.shape[-1] * action_idx.shape[-1])

    def _terms(self, tr: Transition) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        value = self.state_value(tr.state_idx)
        next_value = self.state_value(tr.next_state_idx).detach()
        dtype = value.dtype  # the critic's: float64 weights get a float64 target
        target = tr.reward.to(dtype) + self.gamma * tr.bootstrap.to(dtype) * next_value
        return value, target, self.advantage(tr.state_idx, tr.action_idx)

    def _advantage_step(self, tr: Transition, td_error: torch.Tensor, adv: torch.Tensor,
                        inplace: bool = False) -> torch.Tensor:
        """``w_new``: ``w`` after the SGD step of lr ``alpha`` on ``loss_advantage`` (step 4)."""
        n_s, n_a = tr.state_idx.shape[-1], tr.action_idx.shape[-1]
        per_pair = self.alpha * self._advantage_scale / (n_s * n_a) * (td_error - adv.detach())
        return tr.outer_update(self.advantage_weights.detach(), per_pair / td_error.shape[0],
                               inplace=inplace)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        tr = self.transition(tensordict)
        value, target, adv = self._terms(tr)
        td_error = (target - value).detach()
        loss_critic = 0.5 * self._critic_scale * (target - value).pow(2)
        loss_advantage = 0.5 * self._advantage_scale * (td_error - adv).pow(2)
        w_new = self._advantage_step(tr, td_error, adv)
        loss_actor = -(self.actor_network.theta * w_new).sum()
        return TensorDict(
            {
                "loss_critic": loss_critic.mean(),
                "loss_advantage": loss_advantage.mean(),
                "loss_actor": loss_actor,
                "td_error": td_error.mean(),
                "advantage": adv.detach().mean(),
                "state_value": value.detach().mean(),
            },
            batch_size=[],
        )

    def make_optimizer(self, alpha_p: float = 0.001) -> torch.optim.SGD:
        """Plain SGD that, stepped on the summed ``loss_*``, performs Fig. 3 exactly."""
        alpha_p = as_real(alpha_p, "alpha_p", at_least=0.0)
        return torch.optim.SGD(
            [
                {"params": [self.critic_weights, self.advantage_weights], "lr": self.alpha},
                {"params": [self.actor_network.theta], "lr": alpha_p},
            ],
            lr=self.alpha,
        )

    @torch.no_grad()
    def step(self, tensordict: TensorDictBase, alpha_p: float = 0.001) -> TensorDictBase:
        """Fig. 3 steps 2-5 in place, without autograd; returns the diagnostics."""
        alpha_p = as_real(alpha_p, "alpha_p", at_least=0.0)
        tr = self.transition(tensordict)
        batch, n_s = tr.state_idx.shape
        n_a = tr.action_idx.shape[-1]
        params = (self.critic_weights, self.advantage_weights, self.actor_network.theta)
        if self.actor_network._compiled() and all(p.is_contiguous() for p in params):
            self.actor_network._check_theta()
            diag = torch.empty(batch, 3, dtype=torch.float64)  # δ, Â, V(s) per transition
            _kernels.ngac_step(
                tr.state_idx.numpy(), tr.action_idx.numpy(), tr.next_state_idx.numpy(),
                tr.reward.numpy(), tr.bootstrap.numpy(),
                *_kernels.views(self, "critic_weights", "advantage_weights"),
                *_kernels.views(self.actor_network, "theta"),
                self.gamma, self.alpha * self._critic_scale / n_s,
                self.alpha * self._advantage_scale / (n_s * n_a), float(alpha_p), diag.numpy(),
            )
            check_finite_update(float(diag[:, 0].sum()))
            td_error, adv, value = diag.mean(0).to(torch.float32).unbind()
            return TensorDict({"td_error": td_error, "advantage": adv, "state_value": value},
                              batch_size=[])
        value, target, adv = self._terms(tr)
        td_error = target - value
        check_finite_update(float(td_error.sum()))
        critic_step = self.alpha * self._critic_scale / n_s * td_error / batch
        self.critic_weights.index_put_(
            (tr.state_idx.flatten(),), critic_step.repeat_interleave(n_s), accumulate=True
        )
        self._advantage_step(tr, td_error, adv, inplace=True)
        self.actor_network.theta.add_(self.advantage_weights, alpha=float(alpha_p))
        return TensorDict(
            {"td_error": td_error.mean(), "advantage": adv.mean(), "state_value": value.mean()},
            batch_size=[],
        )
