"""The paper's Q-learning baseline (Sec. 5.1, Eq. 10) as a TorchRL ``LossModule``."""

from __future__ import annotations

import torch
from tensordict import TensorDict, TensorDictBase

from rrcc_torch._td_loss import LinearTDLoss, Transition, check_finite_update
from rrcc_torch.checks import as_int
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

    A batch of transitions is mean-reduced: the update is the mean of the per-transition ones.

    Args:
        actor_network: the actor, a :class:`~rrcc_torch.QBoltzmannPolicy` (any
            :class:`~rrcc_torch.GibbsBoltzmannPolicy` is accepted); its ``theta`` are the Q
            weights, and the max draws its uniform starts from the actor's ``generator``.
        gamma: the discount ``γ``, in ``[0, 1]``. Defaults to ``0.9``.
        alpha: ``α``, the step size (a number > 0); the lr of :meth:`make_optimizer`.
            Defaults to ``0.2``.
        step_size: how ``α`` is read: ``"value"`` or ``"literal"`` (see above). Defaults to
            ``"value"``.
        n_max_starts: the number of uniformly drawn starts of the ascent for
            ``max_a' Q(s', a')``, besides the action taken (an int >= 0). Defaults to ``20``.
        max_sweeps: the most sweeps of each ascent (an int >= 1). Defaults to ``50``.

    Raises:
        TypeError: if ``actor_network`` is not a :class:`~rrcc_torch.GibbsBoltzmannPolicy`.
        ValueError: on an unknown ``step_size`` or an argument out of its range.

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
        """``max_a' Q(s', a')`` by coordinate ascent from the taken and uniform actions.

        Runs without autograd; the ``n_max_starts`` uniform starts per transition are drawn
        from the actor's ``generator``.

        Args:
            tr: a batch of ``B`` transitions as :meth:`transition` reads it.

        Returns:
            The best local maximum of ``Q(s', ·)`` found per transition, ``[B]``.
        """
        actor = self.actor_network
        v, c0 = actor.energy_weights(tr.next_state_idx)
        batch = v.shape[0]
        uniform = actor.gibbs.uniform_cells(batch * self.n_max_starts, actor.generator)
        starts = torch.cat(
            [tr.action_cells[:, None], uniform.reshape(batch, self.n_max_starts, -1)], dim=1
        )
        _, energy = actor.gibbs.ascend(v, starts, self.max_sweeps)
        return c0 + energy

    def _update_rows(self, tr: Transition) -> torch.Tensor | None:
        """:meth:`update` row by row in one compiled call, or None where the backend has none.
        The rows' ascent starts are drawn up front, row after row as the row-by-row updates
        draw them (one draw of ``n_max_starts`` per row: torch's generator gives other numbers
        to one larger draw)."""
        actor = self.actor_network
        batch, n_s = tr.state_idx.shape
        out = actor.backend.q_steps(self, tr, self.row_starts(tr.action_cells),
                                    self.pair_rate(n_s, tr.action_idx.shape[-1]))
        if out is None:
            return None
        diag, done = out
        if done < batch:  # rows before it are applied, as the row-by-row updates would be
            check_finite_update(float(diag[done, 0]))
        return diag

    def row_starts(self, action_cells: torch.Tensor) -> torch.Tensor:
        """The ascent starts of a row-by-row update, ``[B, 1 + n_max_starts, D]`` long: each
        row's cells taken, then ``n_max_starts`` uniform cells drawn row after row (one draw
        per row: torch's generator gives other numbers to one larger draw)."""
        actor = self.actor_network
        uniform = torch.stack([actor.gibbs.uniform_cells(self.n_max_starts, actor.generator)
                               for _ in range(action_cells.shape[0])])
        return torch.cat([action_cells[:, None].to(torch.long), uniform], dim=1)

    def pair_rate(self, n_s: int, n_a: int) -> float:
        """The step of an active pair of Θ per unit TD error: ``α c / (T_s T_a)`` (Eq. 9)."""
        return self.alpha * self._scale / (n_s * n_a)

    def _terms(self, tr: Transition) -> tuple[torch.Tensor, torch.Tensor]:
        q = self.actor_network.theta_value(tr.state_idx, tr.action_idx)
        dtype = q.dtype  # the Q weights': float64 weights get a float64 target
        target = tr.reward.to(dtype) + self.gamma * tr.bootstrap.to(dtype) * \
            self.max_next_value(tr)
        return q, target

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The Q-learning loss and its diagnostics, for a batch of transitions.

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
                  transition; no bootstrap where it is set.

        Returns:
            A tensordict of batch size ``[]`` holding scalar tensors, with the target
                ``y = r + γ max_a' Q(s', a')`` (:meth:`max_next_value`, no gradient):

                * ``"loss_qvalue"``: the batch mean of ``½ c (y - Q(s, a))²`` (``c = T_s T_a``
                  with ``step_size="value"``, else 1); differentiable with respect to the
                  actor's ``theta``;
                * ``"td_error"``: the batch mean of ``y - Q(s, a)``, detached;
                * ``"q_value"``: the batch mean of ``Q(s, a)``, detached.

        Raises:
            KeyError: if an entry the loss reads is missing.
            ValueError: on an empty batch, or entries of the wrong shape, dtype or range
                (NaN or inf rewards or observations, cells off the grid, ...).
        """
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

    @property
    def online_kind(self) -> str | None:
        """``"qlearning"``: the backend may fuse an online step of this loss (this class
        itself, not a subclass); else None."""
        return "qlearning" if type(self) is QLearningLoss else None

    def make_optimizer(self) -> torch.optim.SGD:
        """Plain SGD with lr ``alpha`` on the Q weights.

        Returns:
            ``torch.optim.SGD`` over the actor's ``theta`` at lr ``alpha``; stepped on
                ``loss_qvalue``, it performs the Q-learning update.
        """
        return torch.optim.SGD([self.actor_network.theta], lr=self.alpha)

    @torch.no_grad()
    def step(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The Q-learning update in place, without autograd; returns the diagnostics.

        Updates the actor's ``theta`` as one step of :meth:`make_optimizer`'s SGD on
        ``loss_qvalue`` does.

        Args:
            tensordict: a batch of transitions, as :meth:`forward` reads it.

        Returns:
            A tensordict of batch size ``[]`` holding the scalar diagnostics of
                :meth:`forward`, from the weights before the update: ``"td_error"`` (the batch
                mean of ``y - Q(s, a)``) and ``"q_value"`` (of ``Q(s, a)``).

        Raises:
            ValueError: if the TD error is NaN or inf (the weights diverged), or on a bad
                batch (as :meth:`forward`).
            KeyError: if an entry the loss reads is missing.
        """
        diag = self.update(self.transition(tensordict))
        td_error, q = diag.mean(0).unbind()
        return TensorDict({"td_error": td_error, "q_value": q}, batch_size=[])

    @torch.no_grad()
    def update(self, tr: Transition, sequential: bool = False) -> torch.Tensor:
        """The Q-learning update in place on transitions read by :meth:`transition`.

        Args:
            tr: ``B`` transitions, as :meth:`transition` returns them.
            sequential: update on each transition in turn, in batch order (transition ``b``
                sees the weights that ``0 .. b-1`` left, and draws its ascent's starts after
                theirs), instead of once on the batch mean. Defaults to ``False``.

        Returns:
            ``(y - Q(s, a), Q(s, a))`` per transition, ``[B, 2]`` in the weights' dtype, each
                from the weights its update saw.

        Raises:
            ValueError: if the TD error is NaN or inf (the weights diverged).

        Example:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import Bounded
            >>> from rrcc_torch import QBoltzmannPolicy, QLearningLoss
            >>> policy = QBoltzmannPolicy.from_specs(
            ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
            ...     seed=0)
            >>> loss = QLearningLoss(policy)
            >>> td = policy(TensorDict({"observation": torch.rand(4, 3)}, [4]))
            >>> td["next"] = TensorDict({"observation": torch.rand(4, 3),
            ...     "reward": torch.ones(4, 1), "terminated": torch.zeros(4, 1, dtype=torch.bool)},
            ...     [4])
            >>> loss.update(loss.transition(td), sequential=True).shape
            torch.Size([4, 2])
        """
        if sequential and tr.state_idx.shape[0] > 1:
            fused = self._update_rows(tr)
            if fused is not None:
                return fused
            return torch.cat([self.update(tr.row(b)) for b in range(tr.state_idx.shape[0])])
        q, target = self._terms(tr)
        batch, n_s = tr.state_idx.shape
        n_a = tr.action_idx.shape[-1]
        check_finite_update(float((target - q).sum()))
        per_pair = self.pair_rate(n_s, n_a) * (target - q) / batch
        tr.outer_update(self.actor_network.theta, per_pair, backend=self.actor_network.backend)
        return torch.stack([target - q, q], dim=-1)
