"""The natural-gradient actor-critic of Fig. 3 as a TorchRL ``LossModule``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from rrcc_torch._td_loss import LinearTDLoss, Transition, check_finite_update, ngac_diagnostics
from rrcc_torch.checks import as_real
from rrcc_torch.policy import GibbsBoltzmannPolicy

__all__ = ["TRACES", "NGACLoss"]

TRACES = ("replacing", "accumulating")  # how an active feature enters its NGAC(λ) trace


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

    Args:
        actor_network: the actor, a :class:`~rrcc_torch.GibbsBoltzmannPolicy` (or a
            subclass): its ``theta`` is ``θ`` and its codings give ``F(s)`` and ``G(a)``.
        gamma: the discount ``γ``, in ``[0, 1]``. Defaults to ``0.9``.
        alpha: ``α``, the step size of the critic and of ``w`` (a number > 0); the lr of
            :meth:`make_optimizer`'s group for them. Defaults to ``0.2``.
        v_init: the initial value of every critic weight, so that ``V(s) = v_init``
            everywhere (finite). Defaults to ``20.0``.
        step_size: how ``α`` is read: ``"value"`` or ``"literal"`` (see above). Defaults to
            ``"value"``.
        lmbda: ``λ`` of NGAC(λ), in ``[0, 1]``: eligibility traces for the critic and for ``w``
            (below). ``0`` is Fig. 3 exactly. Defaults to ``0.0``.
        trace: how a feature active again enters its trace (``lmbda > 0``): ``"replacing"``
            (set to 1, for binary features) or ``"accumulating"`` (1 added). Defaults to
            ``"replacing"``.

    NGAC(λ) (``lmbda > 0``, the paper's Sec. 6 future work) keeps two traces, in the units of
    the index updates above: ``z`` over the critic's features and ``Z`` over ``w``'s (state,
    action) pairs. Each transition first decays both by ``γλ`` and enters its active
    features (``F(s)`` in ``z``, the pairs of ``F(s) G(a)ᵀ`` in ``Z``), then moves the critic
    by ``α δ z`` (each weight ``i`` by ``α δ z_i``, so ``λ = 0`` moves the active ones by
    ``α δ``) and ``w`` by ``α (δ Z - Â Ψ)`` with ``Ψ`` the active pairs (TD(λ) for the
    critic; for ``w``, the least-squares step of Fig. 3 with ``δ ψ`` replaced by ``δ e``, as
    in Bhatnagar et al.'s incremental NAC with traces). Both traces restart at zero after a
    transition that ends its episode (``bootstrap = 0``, or ``ended`` given to
    :meth:`update`). The traces are dense (``2T_s`` and ``2T_s × 2T_a`` entries, a few passes
    over ``Z`` per transition), updated one transition at a time (``update(...,
    sequential=True)`` for a batch) in one compiled call where numba serves the weights, else
    in torch ops.

    Raises:
        TypeError: if ``actor_network`` is not a :class:`~rrcc_torch.GibbsBoltzmannPolicy`.
        ValueError: on an unknown ``step_size`` or an argument out of its range.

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
        lmbda: float = 0.0,
        trace: str = "replacing",
    ):
        super().__init__(actor_network, gamma=gamma, alpha=alpha, step_size=step_size)
        self.lmbda = float(as_real(lmbda, "lmbda", at_least=0.0, at_most=1.0))
        if trace not in TRACES:
            raise ValueError(f"unknown trace {trace!r}; choose one of {list(TRACES)}")
        self.trace = trace
        n_s, n_a = actor_network.n_state_features, actor_network.n_action_features
        self.critic_weights = nn.Parameter(torch.full((2 * n_s,), as_real(v_init, "v_init")))
        self.advantage_weights = nn.Parameter(torch.zeros(2 * n_s, 2 * n_a))
        value_steps = step_size == "value"
        # loss scales that make an SGD step of lr alpha the value-space step (D4)
        self._critic_scale = float(n_s) if value_steps else 1.0
        self._advantage_scale = float(n_s * n_a) if value_steps else 1.0
        if self.lmbda > 0:  # only then: a λ = 0 learner's state is Fig. 3's, as before
            self.register_buffer("critic_trace", torch.zeros(2 * n_s))
            self.register_buffer("advantage_trace", torch.zeros(2 * n_s, 2 * n_a))

    def state_value(self, state_idx: torch.Tensor) -> torch.Tensor:
        """V(s) of Eq. 3: the mean of the critic weights of the ``T_s`` active features.

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.

        Returns:
            ``V(s)``, ``[*B]`` in ``critic_weights``' dtype, differentiable with respect to
                ``critic_weights``.
        """
        return self.critic_weights[state_idx].mean(-1)

    def advantage(self, state_idx: torch.Tensor, action_idx: torch.Tensor) -> torch.Tensor:
        """Â(s, a) = ψᵀ w (Fig. 3 step 2): the mean of ``w`` over the active pairs.

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.
            action_idx: active action features ``[*B, T_a]`` long, in ``[0, 2T_a)``.

        Returns:
            ``Â(s, a)``, ``[*B]`` in ``advantage_weights``' dtype, differentiable with respect
                to ``advantage_weights``.

        Raises:
            ValueError: if ``state_idx`` and ``action_idx`` have different batch shapes.
        """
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
        per_pair = self.step_rates(n_s, n_a)[1] * (td_error - adv.detach())
        return tr.outer_update(self.advantage_weights.detach(), per_pair / td_error.shape[0],
                               backend=self.actor_network.backend if inplace else None)

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The three losses of Fig. 3 and the diagnostics, for a batch of transitions.

        Args:
            tensordict: a batch of transitions of any batch size ``[*B]`` (at least one), as
                a collector writes it, holding (default keys; ``.set_keys(...)`` renames
                them):

                * the actor's ``in_keys`` at the root (``s``) and under ``"next"`` (``s'``);
                * ``"action_cells"``: the cells of the action taken, integer ``[*B, D]`` on
                  the action grid;
                * ``"state_features"`` and ``"action_features"`` (optional): the active
                  features the actor wrote, long ``[*B, T_s]`` and ``[*B, T_a]``; where they
                  are absent (or not such indices) the loss codes ``s`` and the cells itself;
                * ``("next", "reward")``: one finite value per transition;
                * ``("next", "terminated")``, else ``("next", "done")``: one flag per
                  transition; ``V(s') = 0`` where it is set.

        Returns:
            A tensordict of batch size ``[]`` holding scalar tensors, with
                ``δ = r + γ V(s') - V(s)`` (``V(s')`` detached) and ``Â = ψᵀ w``:

                * ``"loss_critic"``: the batch mean of ``½ c δ²`` (``c = T_s`` with
                  ``step_size="value"``, else 1); differentiable with respect to
                  ``critic_weights`` only;
                * ``"loss_advantage"``: the batch mean of ``½ c (δ - Â)²`` with ``δ`` detached
                  (``c = T_s T_a`` with ``step_size="value"``, else 1); differentiable with
                  respect to ``advantage_weights`` only;
                * ``"loss_actor"``: ``-Σ θ ⊙ w_new``, with ``w_new`` (detached) the
                  ``advantage_weights`` after an SGD step of lr ``alpha`` on
                  ``loss_advantage``; differentiable with respect to ``theta`` only (a sum
                  over ``θ``'s entries, the batch mean being in ``w_new``);
                * ``"td_error"``: the batch mean of ``δ``, detached;
                * ``"advantage"``: the batch mean of ``Â``, detached;
                * ``"state_value"``: the batch mean of ``V(s)``, detached.

        Raises:
            KeyError: if an entry the loss reads is missing.
            ValueError: on an empty batch, or entries of the wrong shape, dtype or range
                (NaN or inf rewards or observations, cells off the grid, ...).
        """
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

    @property
    def online_kind(self) -> str | None:
        """``"ngac"``: the backend may fuse an online step of this loss (the paper's NGAC,
        ``lmbda = 0``, this class itself); else None."""
        return "ngac" if self.lmbda == 0 and type(self) is NGACLoss else None

    def make_optimizer(self, alpha_p: float = 0.001) -> torch.optim.SGD:
        """Plain SGD that, stepped on the summed ``loss_*``, performs Fig. 3 exactly.

        Args:
            alpha_p: ``α_p``, the actor's step size: the lr on ``theta`` (a number >= 0).
                Defaults to ``0.001``.

        Returns:
            ``torch.optim.SGD`` with two parameter groups: ``critic_weights`` and
                ``advantage_weights`` at lr ``alpha``, the actor's ``theta`` at lr ``alpha_p``.

        Raises:
            ValueError: if ``alpha_p`` is not a finite number >= 0, or the loss has traces
                (``lmbda > 0``: NGAC(λ) has no autograd form; use :meth:`step` or
                :meth:`update`).
        """
        alpha_p = as_real(alpha_p, "alpha_p", at_least=0.0)
        if self.lmbda > 0:
            raise ValueError(f"NGAC(λ) (lmbda={self.lmbda}) has no autograd form: the losses "
                             "of forward are Fig. 3's, without traces; update in place with "
                             "step() or update() instead")
        return torch.optim.SGD(
            [
                {"params": [self.critic_weights, self.advantage_weights], "lr": self.alpha},
                {"params": [self.actor_network.theta], "lr": alpha_p},
            ],
            lr=self.alpha,
        )

    @torch.no_grad()
    def step(self, tensordict: TensorDictBase, alpha_p: float = 0.001) -> TensorDictBase:
        """Fig. 3 steps 2-5 in place, without autograd; returns the diagnostics.

        Updates ``critic_weights``, ``advantage_weights`` and the actor's ``theta`` as one step
        of :meth:`make_optimizer`'s SGD on the summed ``loss_*`` of :meth:`forward` does. With
        traces (``lmbda > 0``) it is NGAC(λ)'s update on each transition in turn, in batch
        order, the traces restarting after each one whose episode ended (``("next",
        "done")``, truncated ones too, where the batch has it; else after ``terminated``);
        the rows share one set of traces, so give it one env's frames in time order.

        Args:
            tensordict: a batch of transitions, as :meth:`forward` reads it.
            alpha_p: ``α_p``, the actor's step size (a number >= 0). Defaults to ``0.001``.

        Returns:
            A tensordict of batch size ``[]`` holding the scalar diagnostics of
                :meth:`forward`, from the weights before the update: ``"td_error"`` (the batch
                mean of ``δ``), ``"advantage"`` (of ``Â``) and ``"state_value"`` (of ``V(s)``).

        Raises:
            ValueError: if the TD error is NaN or inf (the weights diverged), if ``alpha_p``
                is not a finite number >= 0, or on a bad batch (as :meth:`forward`).
            KeyError: if an entry the loss reads is missing.
        """
        traces = self.lmbda > 0
        diag = self.update(self.transition(tensordict), alpha_p, sequential=traces,
                           ended=self.ended(tensordict) if traces else None)
        return ngac_diagnostics(diag)

    @torch.no_grad()
    def update(self, tr: Transition, alpha_p: float = 0.001, sequential: bool = False,
               ended: torch.Tensor | None = None) -> torch.Tensor:
        """Fig. 3 steps 2-5 in place on transitions read by :meth:`transition`.

        Args:
            tr: ``B`` transitions, as :meth:`transition` returns them.
            alpha_p: ``α_p``, the actor's step size (a number >= 0). Defaults to ``0.001``.
            sequential: update on each transition in turn, in batch order (transition ``b``
                sees the weights that ``0 .. b-1`` left: ``B`` online learners sharing the
                weights), instead of once on the batch mean. Defaults to ``False``.
                NGAC(λ) updates one transition at a time: a batch needs ``sequential``.
            ended: NGAC(λ): which transitions end their episode (truncated ones too), ``[B]``
                bool; the traces restart after them (and after every ``bootstrap = 0``).
                Defaults to ``None`` (only ``bootstrap``).

        Returns:
            ``(δ, Â, V(s))`` per transition, ``[B, 3]`` (float64 on the compiled path, else the
                weights' dtype), each from the weights its update saw.

        Raises:
            ValueError: if the TD error is NaN or inf (the weights diverged), or if ``alpha_p``
                is not a finite number >= 0.

        Example:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import Bounded
            >>> from rrcc_torch import GibbsBoltzmannPolicy, NGACLoss
            >>> policy = GibbsBoltzmannPolicy.from_specs(
            ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
            ...     seed=0)
            >>> loss = NGACLoss(policy)
            >>> td = policy(TensorDict({"observation": torch.rand(4, 3)}, [4]))
            >>> td["next"] = TensorDict({"observation": torch.rand(4, 3),
            ...     "reward": torch.ones(4, 1), "terminated": torch.zeros(4, 1, dtype=torch.bool)},
            ...     [4])
            >>> loss.update(loss.transition(td), sequential=True).shape
            torch.Size([4, 3])
        """
        alpha_p = float(as_real(alpha_p, "alpha_p", at_least=0.0))
        if self.lmbda > 0:
            return self._trace_update(tr, alpha_p, sequential, ended)
        n_s, n_a = tr.state_idx.shape[-1], tr.action_idx.shape[-1]
        diag = self.actor_network.backend.ngac_step(  # δ, Â, V(s) per transition, or None
            self, tr, *self.step_rates(n_s, n_a), alpha_p, sequential)
        if diag is not None:
            check_finite_update(float(diag[:, 0].sum()))
            return diag
        if sequential and tr.state_idx.shape[0] > 1:
            return torch.cat([self._torch_update(tr.row(b), alpha_p)
                              for b in range(tr.state_idx.shape[0])])
        return self._torch_update(tr, alpha_p)

    def step_rates(self, n_s: int, n_a: int) -> tuple[float, float]:
        """The steps of one active critic weight per unit ``δ`` and of one active pair of
        ``w`` per unit ``δ - Â`` (Fig. 3 steps 3 and 4): ``α c_V / T_s`` and
        ``α c_w / (T_s T_a)``."""
        return (self.alpha * self._critic_scale / n_s,
                self.alpha * self._advantage_scale / (n_s * n_a))

    def _torch_update(self, tr: Transition, alpha_p: float) -> torch.Tensor:
        """:meth:`update` on the batch mean in torch ops; ``(δ, Â, V(s))`` per transition."""
        batch, n_s = tr.state_idx.shape
        value, target, adv = self._terms(tr)
        td_error = target - value
        check_finite_update(float(td_error.sum()))
        critic_step = self.step_rates(n_s, 1)[0] * td_error / batch
        self.critic_weights.index_put_(
            (tr.state_idx.flatten(),), critic_step.repeat_interleave(n_s), accumulate=True
        )
        self._advantage_step(tr, td_error, adv, inplace=True)
        self.actor_network.theta.add_(self.advantage_weights, alpha=alpha_p)
        return torch.stack([td_error, adv, value], dim=-1)

    def _trace_update(self, tr: Transition, alpha_p: float, sequential: bool,
                      ended: torch.Tensor | None) -> torch.Tensor:
        """NGAC(λ): each transition in turn (see the class docstring)."""
        batch, n_s = tr.state_idx.shape
        if batch > 1 and not sequential:
            raise ValueError("NGAC(λ) learns from one transition at a time: a batch of "
                             f"{batch} needs sequential=True")
        n_a = tr.action_idx.shape[-1]
        critic_rate, pair_rate = self.step_rates(n_s, n_a)
        flags = torch.zeros(batch, dtype=torch.bool) if ended is None else ended.reshape(batch)
        fused = self.actor_network.backend.ngac_trace_steps(self, tr, flags, critic_rate,
                                                            pair_rate, alpha_p)
        if fused is not None:
            diag, done = fused
            if done < batch:  # the rows before it are applied, as in turn they would be
                check_finite_update(float(diag[done, 0]))
            return diag
        decay = self.gamma * self.lmbda
        z, big_z = self.critic_trace, self.advantage_trace
        out = []
        for b in range(batch):
            row = tr.row(b) if batch > 1 else tr
            value, target, adv = self._terms(row)
            td_error = target - value
            check_finite_update(float(td_error.sum()))
            s_idx, a_idx = row.state_idx[0], row.action_idx[0]
            z.mul_(decay)
            big_z.mul_(decay)
            pairs = (s_idx[:, None], a_idx[None, :])
            if self.trace == "replacing":
                z[s_idx] = 1.0
                big_z.index_put_(pairs, torch.ones((), dtype=big_z.dtype))
            else:
                z.index_put_((s_idx,), torch.ones((), dtype=z.dtype), accumulate=True)
                big_z.index_put_(pairs, torch.ones(n_s, n_a, dtype=big_z.dtype),
                                 accumulate=True)
            delta = float(td_error[0])
            self.critic_weights.add_(z, alpha=critic_rate * delta)  # TD(λ): α δ z
            w = self.advantage_weights
            w.add_(big_z, alpha=pair_rate * delta)  # α δ Z ...
            w.index_put_(pairs, torch.full((), -pair_rate * float(adv[0]), dtype=w.dtype),
                         accumulate=True)  # ... - α Â Ψ
            self.actor_network.theta.add_(w, alpha=alpha_p)  # step 5: θ ← θ + α_p w
            if float(row.bootstrap[0]) == 0.0 or (ended is not None and bool(ended[b])):
                z.zero_()
                big_z.zero_()
            out.append(torch.stack([td_error, adv, value], dim=-1))
        return torch.cat(out)
