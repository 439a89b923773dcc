"""NGAC(λ) with compatible features: the recommended learner beyond the paper.

The paper's NGAC (:class:`~rrcc_torch.NGACLoss`) codes states and actions with complements
(Eq. 6/7), so about 82 % of two random states' active features are shared, and it regresses the
TD error on ``F(s) G(a)ᵀ`` itself, so ``w`` learns the critic's errors as a bias common to
every action. This learner keeps the paper's codings, policy and Gibbs sampler and changes
what is learned from them:

* only the rectangles that contain the input are features (the complements carry no
  weight: their rows and columns of ``θ`` and ``w`` stay zero);
* the advantage is fitted on the compatible features of the Boltzmann policy,
  ``ψ(s, a) = F(s) (G(a) - E_π G)ᵀ``, with ``E_π G`` exact on grids of at most
  ``exact_cells`` cells (the policy's energy of every cell), else estimated by a second,
  independent draw ``a'`` of the policy in the same state (``G(a) - G(a')``);
* TD(λ) traces for the critic (replacing; or a true-online TD(λ) critic, van Seijen &
  Sutton 2014) and for ``w`` (accumulating, ``ψ`` being signed), kept only on the rectangles
  that held the state within the last few steps (a row leaves them once ``(γλ)^k`` falls
  below ``trace_cutoff``), so the traces cost O(those rows × ``T_a``) a step, not
  O(``T_s T_a``) (``θ``'s step and its rescale to a new ``β`` stay one dense pass);
* optionally an average reward ``R̄`` subtracted from every reward (the differential TD error
  of the average-reward setting with ``γ = 1``);
* rewards divided by their running standard deviation;
* the policy's inverse temperature ``β`` adjusted so that its collision entropy
  ``-log P(a = a')`` (a running mean of ``Σ π²`` over the states met, exact on small grids,
  else of ``1{a = a'}`` from the two draws) stays at ``target_entropy`` times the grid's
  largest, ``log`` (number of cells), as SAC adjusts its α.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDict, TensorDictBase
from torch import nn

from rrcc_torch._td_loss import (
    LinearTDLoss,
    Transition,
    check_finite_update,
    indicator,
    ngac_diagnostics,
)
from rrcc_torch.checks import as_flag, as_int, as_real
from rrcc_torch.policy import GibbsBoltzmannPolicy

__all__ = ["NGACLambdaLoss"]

BETA_RANGE = (1e-6, 1e6)  # the inverse temperature is kept inside this range


class NGACLambdaLoss(LinearTDLoss):
    """NGAC(λ) on compatible features, with reward scaling and a target entropy.

    Owns the critic's ``critic_weights`` ``v`` (``[T_s]``, one per state rectangle, all
    ``v_init``) and the ``advantage_weights`` ``w`` (``[T_s, T_a]``, zero); the policy's
    ``theta`` holds the energy weights, ``β θ_nat / ρ_a`` on its ``[T_s, T_a]`` block (``ρ_a``
    the action coding's activation; zero elsewhere), and the policy divides each state's sum by
    its own number of rectangles (``normalize_state``, which this sets). With ``A(s)`` the
    rectangles containing ``s`` (``n(s)`` of them) and ``g(a) = G(a) / (T_a ρ_a)`` the
    action's rectangles, the policy is ``π(a|s) ∝ exp(β mean_{j ∈ A(s)} θ_nat,j · g(a))``, and
    one transition ``(s, a, r, s')`` gives

    * ``r̃ = r / σ_r`` (``σ_r`` the running standard deviation of the rewards so far, 1 before
      the second; with ``normalize_reward``), ``V(s) = mean_{j ∈ A(s)} v_j``,
      ``δ = r̃ - R̄ + γ V(s') - V(s)`` (``V(s') = 0`` if terminated), then
      ``R̄ ← R̄ + η δ`` (``η = average_reward_step``; 0 keeps ``R̄ = 0``);
    * ``ψ = g(a) - E_π g`` (exact), or ``g(a) - g(a')`` (drawn), and
      ``Â = mean_{j ∈ A(s)} w_j · ψ``;
    * rows last in ``A(s)`` more than ``K`` steps ago leave the traces (``K`` the largest
      ``k`` with ``(γλ)^k >= trace_cutoff``, :attr:`trace_horizon`); then ``z ← γλ z``,
      ``z_j = 1`` on ``A(s)``; ``Z ← γλ Z``, ``Z_j += ψ`` on ``A(s)``;
    * ``v ← v + α δ z`` and ``w ← w + α (δ Z - Â 1_{A(s)} ψ)`` (with ``λ = 0``: each active
      ``v_j`` moves by ``α δ``, each active row of ``w`` by ``α (δ - Â) ψ``);
    * true online instead (``true_online``), with ``x = 1_{A(s)} / n(s)`` (so ``V = v · x``)
      and ``a = α T_s ρ_s`` (``ρ_s`` the state coding's activation: ``V`` moves by about
      ``α δ``): ``z ← γλ z + (1 - a γλ zᵀx) x``,
      ``v ← v + a (δ + V(s) - V_old) z - a (V(s) - V_old) x``, ``V_old ← V(s')``;
    * ``θ_nat ← θ_nat + α_p w`` (the natural-gradient step);
    * ``c ← c + κ (Σ π² - c)`` (exact; drawn: ``1{a = a'}``),
      ``β ← β exp(κ (-log c / log C - H_t))`` (``H_t`` = :meth:`entropy_target`)
      (``C`` the grid's cells, ``κ = entropy_rate``), then ``theta = β θ_nat / ρ_a``.

    The traces (and ``V_old``) restart at zero after a transition that ends its episode.
    Updates run one transition at a time, in one compiled call per batch where the backend
    compiles, else in torch ops (the same update); in a batch of several, ``E_π g``, ``Σ π²``
    and ``a'`` of every row come from ``θ`` and ``β`` as they were before the batch, and the
    rows share one set of traces (so ``true_online`` needs batches of one env).

    The actions it learns from are the policy's samples, whatever drew them: ``train()``
    gives ``algo="ngac-lambda"`` a policy with ``uniform_on_repeat=1`` and
    ``repeat_of="observation"`` (a uniformly random cell after a step whose observation
    repeats the last one; :class:`~rrcc_torch.GibbsBoltzmannPolicy`), which this loss's own
    draw ``a'`` never mixes in.

    Args:
        actor_network: the policy, a :class:`~rrcc_torch.GibbsBoltzmannPolicy` (its own
            class: the sampler's energy is its ``theta``); its ``theta`` is overwritten with
            zeros and its ``normalize_state`` set.
        gamma: the discount ``γ``, in ``[0, 1]``. Defaults to ``0.98``.
        alpha: ``α``, the step of the critic and of ``w`` in value units (a number > 0).
            Defaults to ``0.2``.
        lmbda: ``λ``, the traces' decay, in ``[0, 1]``. Defaults to ``0.7``.
        v_init: the initial value of every critic weight (finite), in scaled reward units.
            Defaults to ``0.0``.
        target_entropy: the policy's collision entropy to hold, as a fraction of
            ``log C`` in ``(0, 1]``; ``None`` keeps ``β = 1``. Defaults to ``0.2``.
        normalize_reward: divide rewards by their running standard deviation. Defaults to
            ``True``.
        entropy_rate: ``κ``, the rate of the collision average and of ``β``'s steps, in
            ``(0, 1]``. Defaults to ``0.01``.
        exact_cells: the largest action grid (cells, an int >= 0) on which ``E_π g`` and
            ``Σ π²`` are computed exactly; larger grids draw ``a'``. Defaults to ``4096``.
        trace_cutoff: the trace weight ``(γλ)^k`` below which a rectangle met ``k`` steps
            ago leaves the traces, in ``[0, 1)``; 0 keeps every trace (dense). Defaults to
            ``0.01`` (12 steps at ``γλ = 0.98 · 0.7``).
        true_online: a true-online TD(λ) critic (dutch traces) instead of replacing traces
            (with ``γλ = 0`` both are TD(0) with the step ``α``). Defaults to ``False``.
        average_reward_step: ``η``, the step of the average reward ``R̄``, in ``[0, 1]``; 0
            keeps ``R̄ = 0`` (the discounted setting). Defaults to ``0.0``.
        entropy_anneal: ``τ``, the time constant in transitions over which the target falls
            from 1 (the uniform policy) to ``target_entropy`` (:meth:`entropy_target`), a
            number >= 0; 0 holds the target from the start. Defaults to ``25000``.
        axis_choices: ``k``, a floor under the target: the collision entropy held never
            falls below ``D log k`` nats, about ``k`` likely values on each of the ``D``
            action axes (capped at ``log C``), a number >= 1; 1: no floor. Defaults to
            ``1``.

    Raises:
        TypeError: if ``actor_network`` is not a :class:`~rrcc_torch.GibbsBoltzmannPolicy`
            of that very class (a subclass such as ``QBoltzmannPolicy`` scales its energy
            itself).
        ValueError: on an argument out of its range.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from rrcc_torch import GibbsBoltzmannPolicy, NGACLambdaLoss
        >>> policy = GibbsBoltzmannPolicy.from_specs(
        ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(1,)), cells=9, seed=0)
        >>> loss = NGACLambdaLoss(policy)
        >>> td = policy(TensorDict({"observation": torch.rand(4, 3)}, [4]))
        >>> td["next"] = TensorDict({"observation": torch.rand(4, 3),
        ...     "reward": torch.ones(4, 1), "terminated": torch.zeros(4, 1, dtype=torch.bool)},
        ...     [4])
        >>> loss.update(loss.transition(td), alpha_p=0.001, sequential=True).shape
        torch.Size([4, 3])
        >>> sorted(k for k in loss(td).keys() if k.startswith("loss_"))
        ['loss_actor', 'loss_advantage', 'loss_critic']
    """

    out_keys = ["loss_critic", "loss_advantage", "loss_actor"]
    _beta_range = BETA_RANGE  # where the compiled update reads it

    def __init__(
        self,
        actor_network: GibbsBoltzmannPolicy,
        *,
        gamma: float = 0.98,
        alpha: float = 0.2,
        lmbda: float = 0.7,
        v_init: float = 0.0,
        target_entropy: float | None = 0.2,
        normalize_reward: bool = True,
        entropy_rate: float = 0.01,
        exact_cells: int = 4096,
        trace_cutoff: float = 0.01,
        true_online: bool = False,
        average_reward_step: float = 0.0,
        entropy_anneal: float = 25_000.0,
        axis_choices: float = 1.0,
    ):
        if isinstance(actor_network, GibbsBoltzmannPolicy) and \
                type(actor_network) is not GibbsBoltzmannPolicy:
            raise TypeError(f"NGACLambdaLoss needs a GibbsBoltzmannPolicy itself (its energy "
                            f"is theta), got the subclass {type(actor_network).__name__}")
        super().__init__(actor_network, gamma=gamma, alpha=alpha, step_size="value")
        self.lmbda = float(as_real(lmbda, "lmbda", at_least=0.0, at_most=1.0))
        self.target_entropy = None if target_entropy is None else float(as_real(
            target_entropy, "target_entropy", above=0.0, at_most=1.0))
        self.normalize_reward = as_flag(normalize_reward, "normalize_reward")
        self.entropy_rate = float(as_real(entropy_rate, "entropy_rate", above=0.0,
                                          at_most=1.0))
        self.trace_cutoff = float(as_real(trace_cutoff, "trace_cutoff", at_least=0.0,
                                          below=1.0))
        self.true_online = as_flag(true_online, "true_online")
        self.average_reward_step = float(as_real(average_reward_step, "average_reward_step",
                                                 at_least=0.0, at_most=1.0))
        self.entropy_anneal = float(as_real(entropy_anneal, "entropy_anneal", at_least=0.0))
        n_s, n_a = actor_network.n_state_features, actor_network.n_action_features
        self._n_s, self._n_a = n_s, n_a
        self._rho_s = actor_network.state_coding.activation
        coding = actor_network.action_coding
        self._rho = coding.activation
        self._g_scale = 1.0 / (n_a * self._rho)
        cells = math.prod(coding.cells.tolist())
        self._log_cells = math.log(cells) if cells > 1 else 1.0
        self.axis_choices = float(as_real(axis_choices, "axis_choices", at_least=1.0))
        # the target's floor as a fraction of log C: D log k nats
        self._entropy_floor = min(1.0, coding.cells.numel() * math.log(self.axis_choices)
                                  / self._log_cells)
        self._grid_g: torch.Tensor | None = None  # g of every cell [C, T_a], if exact
        if cells <= as_int(exact_cells, "exact_cells", minimum=0):
            axes = [torch.arange(int(n)) for n in coding.cells.tolist()]
            every = torch.cartesian_prod(*axes).reshape(cells, -1)  # row-major
            self._grid_g = coding.active_from_cells(every).float() * self._g_scale
        self.critic_weights = nn.Parameter(torch.full((n_s,), float(as_real(v_init, "v_init"))))
        self.advantage_weights = nn.Parameter(torch.zeros(n_s, n_a))
        self.register_buffer("critic_trace", torch.zeros(n_s))
        self.register_buffer("advantage_trace", torch.zeros(n_s, n_a))
        # steps since each row's rectangle last held the state, -1 off the traces
        self.register_buffer("trace_age", torch.full((n_s,), -1, dtype=torch.long))

        # running reward statistics (count, mean, sum of squared deviations), collision
        # average and inverse temperature: float64 scalars, saved with the weights
        self.register_buffer("reward_stats", torch.tensor([0.0, 0.0, 0.0], dtype=torch.float64))
        self.register_buffer("collision", torch.tensor(1.0 / cells, dtype=torch.float64))
        self.register_buffer("inverse_temperature", torch.tensor(1.0, dtype=torch.float64))
        # R̄, the average scaled reward (differential TD error), and the true-online V_old
        self.register_buffer("average_reward", torch.tensor(0.0, dtype=torch.float64))
        self.register_buffer("previous_value", torch.tensor(0.0, dtype=torch.float64))
        self.register_buffer("updates", torch.tensor(0, dtype=torch.long))  # transitions learned
        actor_network.normalize_state = True  # Θ(s, ·): a mean over the rectangles of s
        with torch.no_grad():
            actor_network.theta.zero_()

    @property
    def online_kind(self) -> str | None:
        """``"ngac-lambda"``: the backend may fuse an online step of this loss (this class
        itself, not a subclass); else None."""
        return "ngac-lambda" if type(self) is NGACLambdaLoss else None

    # ------------------------------------------------------------------ values
    def _inside(self, idx: torch.Tensor, n: int) -> torch.Tensor:
        """The rectangles containing the input: the indices below ``n`` of one row."""
        return idx[idx < n]

    def _g(self, action_idx: torch.Tensor) -> torch.Tensor:
        """``g(a) = G(a) / (T_a ρ_a)``, dense ``[B, T_a]``, from action features ``[B, T_a]``."""
        return indicator(action_idx, 2 * self._n_a)[:, :self._n_a] * self._g_scale

    def _inside_sum(self, weights: torch.Tensor, state_idx: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor]:
        """The sum of ``weights``' rows (``[T_s]`` or ``[T_s, T_a]``) over the rectangles
        containing each state ``[B, T_s]``, and their number (at least 1), ``[B]``."""
        inside = (state_idx < self._n_s).to(weights.dtype)
        rows = weights[state_idx.clamp_max(self._n_s - 1)]  # complements: masked out below
        mask = inside.reshape(*inside.shape, *(1,) * (weights.ndim - 1))
        return (rows * mask).sum(1), inside.sum(-1).clamp_min(1.0)

    def state_value(self, state_idx: torch.Tensor) -> torch.Tensor:
        """``V(s)``: the mean critic weight of the rectangles containing ``s`` (0 if none).

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.

        Returns:
            ``V(s)``, ``[*B]``, differentiable with respect to ``critic_weights``.
        """
        total, count = self._inside_sum(self.critic_weights,
                                        state_idx.reshape(-1, state_idx.shape[-1]))
        return (total / count).reshape(state_idx.shape[:-1])

    @property
    def _online_step(self) -> float:
        """The true-online critic's step ``a = α T_s ρ_s``: V moves by about ``α δ``, as with
        the replacing trace."""
        return self.alpha * self._n_s * self._rho_s

    @property
    def trace_horizon(self) -> int:
        """How many steps a rectangle stays on the traces after it last held the state: the
        largest ``k`` with ``(γλ)^k >= trace_cutoff`` (``2**62``, never dropped, when the
        cutoff is 0 or ``γλ = 1``; 0 when ``γλ = 0``)."""
        decay = self.gamma * self.lmbda
        if decay == 0.0:
            return 0
        if self.trace_cutoff == 0.0 or decay >= 1.0:
            return 2**62
        return int(math.floor(math.log(self.trace_cutoff) / math.log(decay) + 1e-9))

    def entropy_target(self) -> float:
        """The collision entropy held now, as a fraction of ``log C``: ``target_entropy``, or
        with ``entropy_anneal = τ > 0``, ``target + (1 - target) exp(-t / τ)`` after ``t``
        transitions (from the uniform policy's 1 down to the target); never below
        ``D log k / log C`` (``k = axis_choices``).

        Returns:
            The fraction (``nan`` when ``target_entropy`` is None: no target).
        """
        if self.target_entropy is None:
            return math.nan
        goal = self.target_entropy
        if self.entropy_anneal != 0.0:
            fade = math.exp(-float(self.updates) / self.entropy_anneal)
            goal = self.target_entropy + (1.0 - self.target_entropy) * fade
        return max(goal, self._entropy_floor)

    def _reward_std(self) -> float:
        """The running standard deviation of the rewards so far (1 before the second)."""
        count, _, m2 = self.reward_stats.tolist()
        return math.sqrt(m2 / count) if count > 1 else 1.0

    def _scale_reward(self, reward: float) -> float:
        """Update the running statistics with ``reward`` and return it scaled (Welford)."""
        if not self.normalize_reward:
            return reward
        stats = self.reward_stats
        count, mean, m2 = stats.tolist()
        count += 1.0
        delta = reward - mean
        mean += delta / count
        m2 += delta * (reward - mean)
        stats.copy_(torch.tensor([count, mean, m2], dtype=torch.float64))
        return reward / max(self._reward_std(), 1e-8)

    def _expected_g(self, state_idx: torch.Tensor
                    ) -> tuple[torch.Tensor, torch.Tensor | None, torch.Tensor | None]:
        """``E_π g`` per state ``[B, T_a]`` (exact) or ``g(a')`` of a drawn ``a'``; with the
        exact ``Σ π²`` ``[B]`` (else None) and the drawn cells ``[B, D]`` (else None)."""
        policy = self.actor_network
        if self._grid_g is None:
            cells, _, _, second = policy.choose(None, state_idx, explore=False)
            return self._g(second), None, cells
        v, _ = policy.energy_weights(state_idx)  # c0 = 0: the complement columns are zero
        energy = v @ (self._grid_g / self._g_scale).T
        probs = torch.softmax(energy.double(), -1).float()  # [B, C]
        return probs @ self._grid_g, (probs.double() ** 2).sum(-1), None

    # ------------------------------------------------------------------ losses
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """The losses whose gradients give the λ = 0 update, and the diagnostics.

        A second action ``a'`` is drawn from the policy for each state (advancing its
        generator). Rewards are scaled by the current statistics, which this does not update.

        Args:
            tensordict: a batch of transitions of any batch size, as
                :meth:`~rrcc_torch.NGACLoss.forward` reads it.

        Returns:
            A tensordict of batch size ``[]`` holding scalar tensors: ``"loss_critic"``
                (``½ δ²``, differentiable with respect to ``critic_weights``),
                ``"loss_advantage"`` (``½ (δ - Â)²``, ``δ`` detached; with respect to
                ``advantage_weights``), ``"loss_actor"`` (``-Σ θ ⊙ w``, ``w`` detached; with
                respect to ``theta``), and the batch means of ``"td_error"``,
                ``"advantage"`` and ``"state_value"`` (detached).

        Raises:
            KeyError: if an entry the loss reads is missing.
            ValueError: on a bad batch (as :meth:`~rrcc_torch.NGACLoss.forward`).
        """
        tr = self.transition(tensordict)
        std = self._reward_std() if self.normalize_reward else 1.0
        value = self.state_value(tr.state_idx)
        next_value = self.state_value(tr.next_state_idx).detach()
        target = (tr.reward / max(std, 1e-8) - float(self.average_reward)
                  + self.gamma * tr.bootstrap * next_value)
        td_error = (target - value).detach()
        with torch.no_grad():
            expected, _, _ = self._expected_g(tr.state_idx)
        psi = self._g(tr.action_idx) - expected
        w = self.advantage_weights
        total, count = self._inside_sum(w, tr.state_idx)
        adv = (total * psi).sum(-1) / count
        theta = self.actor_network.theta[:self._n_s, :self._n_a]
        return TensorDict({
            "loss_critic": (0.5 * (target - value).pow(2)).mean(),
            "loss_advantage": (0.5 * (td_error - adv).pow(2)).mean(),
            "loss_actor": -(theta * w.detach()).sum(),
            "td_error": td_error.mean(),
            "advantage": adv.detach().mean(),
            "state_value": value.detach().mean(),
        }, batch_size=[])

    # ------------------------------------------------------------------ update
    @torch.no_grad()
    def step(self, tensordict: TensorDictBase, alpha_p: float = 0.001) -> TensorDictBase:
        """:meth:`update` on a batch of transitions as a TorchRL collector gives them: each
        in turn, in batch order, the traces restarting after each one whose episode ended
        (``("next", "done")``, truncated ones too, where the batch has it; else after
        ``terminated``). As in :meth:`update`, the ``E_π g``, ``Σ π²`` and ``a'`` of every row
        come from ``θ`` and ``β`` as they were before the batch, and the rows share one set of
        traces: a batch of one env's frames in time order is NGAC(λ)'s online update
        (``frames_per_batch=1`` exactly), one that mixes envs' frames is not.

        Args:
            tensordict: a batch of transitions of any batch size, as :meth:`forward` reads it.
            alpha_p: ``α_p``, the actor's step (a number >= 0). Defaults to ``0.001``.

        Returns:
            A tensordict of batch size ``[]``: the batch means of ``"td_error"`` (``δ``),
                ``"advantage"`` (``Â``) and ``"state_value"`` (``V(s)``), each transition's
                from the weights its update saw.

        Raises:
            ValueError: if the TD error is NaN or inf, if ``alpha_p`` is not a finite number
                >= 0, or on a bad batch (as :meth:`transition`).
            KeyError: if an entry the loss reads is missing.

        Example:
            >>> import torch
            >>> from tensordict import TensorDict
            >>> from torchrl.data import Bounded
            >>> from rrcc_torch import GibbsBoltzmannPolicy, NGACLambdaLoss
            >>> policy = GibbsBoltzmannPolicy.from_specs(
            ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
            ...     seed=0)
            >>> loss = NGACLambdaLoss(policy)
            >>> td = policy(TensorDict({"observation": torch.rand(4, 3)}, [4]))
            >>> td["next"] = TensorDict({"observation": torch.rand(4, 3),
            ...     "reward": torch.ones(4, 1), "done": torch.zeros(4, 1, dtype=torch.bool),
            ...     "terminated": torch.zeros(4, 1, dtype=torch.bool)}, [4])
            >>> sorted(loss.step(td).keys())
            ['advantage', 'state_value', 'td_error']
        """
        diag = self.update(self.transition(tensordict), alpha_p, sequential=True,
                           ended=self.ended(tensordict))
        return ngac_diagnostics(diag)

    @torch.no_grad()
    def update(self, tr: Transition, alpha_p: float = 0.001, sequential: bool = False,
               ended: torch.Tensor | None = None) -> torch.Tensor:
        """The update above, in place, on each transition in turn.

        Args:
            tr: ``B`` transitions, as :meth:`transition` returns them.
            alpha_p: ``α_p``, the actor's step (a number >= 0). Defaults to ``0.001``.
            sequential: must be ``True`` for a batch of more than one (the learner takes one
                transition at a time, in batch order). Defaults to ``False``.
            ended: which transitions end their episode (truncated ones too), ``[B]`` bool;
                the traces restart after them (and after every ``bootstrap = 0``). Defaults
                to ``None`` (only ``bootstrap``).

        Returns:
            ``(δ, Â, V(s))`` per transition, ``[B, 3]`` float32, each from the weights its
                update saw.

        Raises:
            ValueError: if the TD error is NaN or inf, if ``alpha_p`` is not a finite number
                >= 0, or for a batch without ``sequential``.
        """
        alpha_p = float(as_real(alpha_p, "alpha_p", at_least=0.0))
        batch = tr.state_idx.shape[0]
        if batch > 1 and not sequential:
            raise ValueError(f"NGACLambdaLoss learns from one transition at a time: a batch "
                             f"of {batch} needs sequential=True")
        policy = self.actor_network
        ended = torch.zeros(batch, dtype=torch.bool) if ended is None else ended.reshape(batch)
        expected, collisions, second_cells = self._expected_g(tr.state_idx)
        if collisions is None:  # drawn: did a' land on a's cell?
            collisions = (tr.action_cells == second_cells).all(-1).double()
        fused = policy.backend.ngac_lambda_steps(self, tr, ended, expected, collisions,
                                                 alpha_p)
        if fused is not None:
            diag, done = fused
            if done < batch:
                check_finite_update(float(diag[done, 0]))
            return diag.float()
        taken = self._g(tr.action_idx)
        v, w = self.critic_weights, self.advantage_weights
        z, big_z, age = self.critic_trace, self.advantage_trace, self.trace_age
        theta = policy.theta[:self._n_s, :self._n_a]
        decay, alpha, kappa = self.gamma * self.lmbda, self.alpha, self.entropy_rate
        horizon, step = self.trace_horizon, self._online_step
        out = torch.empty(batch, 3)
        for b in range(batch):
            s_in = self._inside(tr.state_idx[b], self._n_s)
            s2_in = self._inside(tr.next_state_idx[b], self._n_s)
            n_in = s_in.numel()
            value = float(v[s_in].double().sum()) / n_in if n_in else 0.0
            next_value = float(v[s2_in].double().sum()) / s2_in.numel() if s2_in.numel() else 0.0
            reward = self._scale_reward(float(tr.reward[b]))
            delta = (reward - float(self.average_reward) + self.gamma * float(tr.bootstrap[b])
                     * next_value - value)
            check_finite_update(delta)
            self.average_reward.add_(self.average_reward_step * delta)
            psi = taken[b] - expected[b]
            adv = float(w[s_in].double().sum(0) @ psi.double()) / n_in if n_in else 0.0
            if decay > 0:
                dutch = float(z[s_in].double().sum()) / n_in if n_in else 0.0
                on = age >= 0
                age[on] += 1
                off = age > horizon
                age[off], z[off], big_z[off] = -1, 0.0, 0.0
                z.mul_(decay)
                big_z.mul_(decay)
                age[s_in] = 0
                if self.true_online:  # dutch trace: z += (1 - a γλ zᵀx) x, x = 1_A(s) / n(s)
                    if n_in:  # a state in no rectangle has x = 0
                        z[s_in] += (1.0 - step * decay * dutch) / n_in
                    old = float(self.previous_value)
                    v.add_(z, alpha=step * (delta + value - old))
                    if n_in:
                        v[s_in] -= step * (value - old) / n_in
                    self.previous_value.fill_(next_value * float(tr.bootstrap[b]))
                else:
                    z[s_in] = 1.0  # replacing: binary features
                    v.add_(z, alpha=alpha * delta)
                big_z[s_in] += psi  # accumulating: ψ is signed
                w.add_(big_z, alpha=alpha * delta)
                w[s_in] -= (alpha * adv) * psi
                if float(tr.bootstrap[b]) == 0.0 or bool(ended[b]):
                    z.zero_()
                    big_z.zero_()
                    age.fill_(-1)
                    self.previous_value.zero_()
            else:
                v[s_in] += alpha * delta
                w[s_in] += (alpha * (delta - adv)) * psi
            self.updates.add_(1)
            beta_old = float(self.inverse_temperature)
            beta = beta_old
            if self.target_entropy is not None:
                self.collision.add_(kappa * (float(collisions[b]) - float(self.collision)))
                entropy = -math.log(max(float(self.collision), 1e-12)) / self._log_cells
                beta = min(max(beta_old * math.exp(kappa * (entropy - self.entropy_target())),
                               BETA_RANGE[0]), BETA_RANGE[1])
                self.inverse_temperature.fill_(beta)
            # θ = β θ_nat / ρ_a: rescale to the new β, then the step θ_nat += α_p w
            if beta != beta_old:
                theta.mul_(beta / beta_old)
            theta.add_(w, alpha=beta * alpha_p / self._rho)
            out[b, 0], out[b, 1], out[b, 2] = delta, adv, value
        return out
