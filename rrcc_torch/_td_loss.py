"""What the two TD losses share: their tensordict keys and the reading of one transition."""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import NamedTuple

import torch
from tensordict import TensorDict, TensorDictBase
from tensordict.utils import NestedKey
from torchrl.objectives import LossModule

from rrcc_torch.backend import TorchBackend
from rrcc_torch.checks import as_cell_input, as_real
from rrcc_torch.policy import GibbsBoltzmannPolicy

STEP_SIZES = ("value", "literal")


class Transition(NamedTuple):
    """One batch of transitions, flattened to ``[B]``, in feature-index form."""

    state_idx: torch.Tensor  # [B, T_s] active F(s)
    action_idx: torch.Tensor  # [B, T_a] active G(a)
    action_cells: torch.Tensor  # [B, D]
    next_state_idx: torch.Tensor  # [B, T_s] active F(s')
    reward: torch.Tensor  # [B]
    bootstrap: torch.Tensor  # [B] float: 0 where the episode terminated, else 1

    def row(self, b: int) -> Transition:
        """Transition ``b`` alone, as a batch of one (views, no copies)."""
        return Transition(*(t[b:b + 1] for t in self))

    def outer_update(self, target: torch.Tensor, coef: torch.Tensor,
                     backend: TorchBackend | None = None) -> torch.Tensor:
        """``target + Σ_b coef_b F(s_b) G(a_b)ᵀ`` (each active pair of transition ``b`` moves by
        ``coef_b``), ``target`` ``[2T_s, 2T_a]``: out of place as one dense rank-B update, or
        in place on ``backend`` when one is given (a compiled loop over the active pairs on
        numba)."""
        if backend is not None:
            return backend.pair_add(self, target, coef)
        f = indicator(self.state_idx, target.shape[0], target.dtype)
        g = indicator(self.action_idx, target.shape[1], target.dtype)
        return torch.addmm(target, (f * coef[:, None]).T, g)


def written_features(tensordict: TensorDictBase, key: NestedKey, batch: int, n: int,
                     backend: TorchBackend) -> torch.Tensor | None:
    """The feature indices ``[batch, n]`` a policy wrote at ``key`` (long, on the CPU, each in
    ``[0, 2n)``), or None where they are absent or not such indices (the loss then codes)."""
    idx = tensordict.get(key, None)
    if (idx is None or idx.dtype != torch.long or idx.device.type != "cpu"
            or idx.ndim == 0 or idx.shape[-1] != n or idx.numel() != batch * n):
        return None
    idx = idx.reshape(batch, n).contiguous()
    return idx if backend.in_range(idx, 2 * n) else None


def _entry(tensordict: TensorDictBase, key: NestedKey, batch: int) -> torch.Tensor:
    value = tensordict.get(key, None)
    if value is None:
        raise KeyError(f"the loss reads ('next', {key!r}), which the tensordict lacks")
    if value.numel() != batch:
        raise ValueError(f"('next', {key!r}) must hold one value per transition ({batch}), got "
                         f"shape {tuple(value.shape)}")
    return value.reshape(batch)


def indicator(idx: torch.Tensor, size: int, dtype: torch.dtype = torch.float32) -> torch.Tensor:
    """Dense 0/1 rows ``[B, size]`` with ones at ``idx [B, T]``."""
    return torch.zeros(idx.shape[0], size, dtype=dtype).scatter_(1, idx, 1.0)


def ngac_diagnostics(diag: torch.Tensor) -> TensorDictBase:
    """The batch means of an NGAC update's ``(δ, Â, V(s))`` rows as the scalar entries
    ``"td_error"``, ``"advantage"`` and ``"state_value"`` (float32, batch size ``[]``)."""
    td_error, adv, value = diag.mean(0).to(torch.float32).unbind()
    return TensorDict({"td_error": td_error, "advantage": adv, "state_value": value},
                      batch_size=[])


def check_finite_update(td_error: float) -> None:
    """``ValueError`` when an update's (mean) TD error is NaN or inf: the weights diverged."""
    if not math.isfinite(td_error):
        raise ValueError(f"the update diverged: its TD error is {td_error} (the weights hold NaN "
                         "or inf; a smaller step size alpha/alpha_p keeps them finite)")


class LinearTDLoss(LossModule):
    """Base of :class:`~rrcc_torch.NGACLoss` and :class:`~rrcc_torch.QLearningLoss`.

    Reads ``actor_network.in_keys`` at the root and under ``"next"``, the action cells, and
    ``("next", reward | done | terminated)``. Batches of any shape are flattened; the losses
    are mean-reduced over them.
    """

    @dataclass
    class _AcceptedKeys:
        """Configurable tensordict keys (set with ``.set_keys(...)``).

        Attributes:
            action_cells: the per-axis cell indices the policy wrote. Defaults to
                ``"action_cells"``.
            state_features: the active state features the policy wrote for ``s``; when
                absent, the loss codes the observation itself. Defaults to
                ``"state_features"``.
            action_features: the active action features the policy wrote; when absent, the
                loss codes the action cells itself. Defaults to ``"action_features"``.
            reward: the reward, read under ``"next"``. Defaults to ``"reward"``.
            done: end of a trajectory, read under ``"next"``. Defaults to ``"done"``.
            terminated: end of an episode without bootstrap, read under ``"next"``;
                when absent, ``done`` is used. Defaults to ``"terminated"``.
        """

        action_cells: NestedKey = "action_cells"
        state_features: NestedKey = "state_features"
        action_features: NestedKey = "action_features"
        reward: NestedKey = "reward"
        done: NestedKey = "done"
        terminated: NestedKey = "terminated"

    default_keys = _AcceptedKeys
    tensor_keys: _AcceptedKeys
    actor_network: GibbsBoltzmannPolicy

    def __init__(self, actor_network: GibbsBoltzmannPolicy, *, gamma: float, alpha: float,
                 step_size: str):
        super().__init__()
        if not isinstance(actor_network, GibbsBoltzmannPolicy):
            raise TypeError(f"actor_network must be a GibbsBoltzmannPolicy (or a subclass such "
                            f"as QBoltzmannPolicy), got {type(actor_network).__name__}")
        if step_size not in STEP_SIZES:
            raise ValueError(f"unknown step_size {step_size!r}; choose one of {STEP_SIZES}")
        self.actor_network = actor_network
        self.gamma = as_real(gamma, "gamma", at_least=0.0, at_most=1.0)
        self.alpha = as_real(alpha, "alpha", above=0.0)
        self.step_size = step_size
        self._in_keys: list[NestedKey] | None = None

    def _set_in_keys(self) -> None:
        keys = self.tensor_keys
        obs = list(self.actor_network.in_keys)
        self._in_keys = [
            *obs, *[("next", k) for k in obs], keys.action_cells, keys.state_features,
            keys.action_features,
            ("next", keys.reward), ("next", keys.done), ("next", keys.terminated),
        ]

    @property
    def in_keys(self) -> list[NestedKey]:
        if self._in_keys is None:
            self._set_in_keys()
        return self._in_keys

    @in_keys.setter
    def in_keys(self, values: list[NestedKey]) -> None:
        self._in_keys = values

    def _forward_value_estimator_keys(self, **kwargs) -> None:
        self._set_in_keys()

    def make_value_estimator(self, value_type=None, **hyperparams) -> None:
        raise NotImplementedError(
            f"{type(self).__name__} computes its own one-step TD target from its linear "
            "weights (the paper's online update); it takes no TorchRL value estimator")

    def ended(self, tensordict: TensorDictBase) -> torch.Tensor | None:
        """Which of the batch's transitions (flattened, ``[B]`` bool) end their episode,
        truncated ones too: ``("next", done)``; None where the batch has no such entry."""
        nxt = tensordict.get("next", None)
        done = None if nxt is None else nxt.get(self.tensor_keys.done, None)
        return None if done is None else done.reshape(-1)

    def transition(self, tensordict: TensorDictBase) -> Transition:
        """Read and check one batch of transitions.

        Args:
            tensordict: a batch of transitions of any batch size ``[*B]``, with the entries
                the loss's ``forward`` reads.

        Returns:
            The batch flattened to ``B`` transitions in feature-index form: the active
                features of ``s`` and ``s'`` (``[B, T_s]`` long), of the action (``[B, T_a]``),
                the action cells (``[B, D]``), the reward and the bootstrap factor (``[B]``
                float32, 0 where the episode terminated, else 1).

        Raises:
            KeyError: if an entry the loss reads is missing.
            ValueError: on an empty batch, or entries of the wrong shape, dtype or range.
        """
        fast = self.actor_network.backend.transition(self, tensordict)
        if fast is not None:
            return fast
        keys = self.tensor_keys
        actor = self.actor_network
        nxt = tensordict.get("next", None)
        if nxt is None:
            raise KeyError("the loss needs the transition's 'next' entries (a collector's output)")
        cells = tensordict.get(keys.action_cells, None)
        if cells is None:
            raise KeyError(f"the loss reads the action cells at {keys.action_cells!r}, "
                           "which the policy writes")
        state_coding = actor.state_coding
        d_s = state_coding.in_dim
        obs = actor.observation(tensordict).reshape(-1, d_s)
        batch = obs.shape[0]
        if batch == 0:
            raise ValueError("the loss needs at least one transition (the batch is empty)")
        cells = as_cell_input(cells, actor.action_coding.cells, name=str(keys.action_cells))
        if cells.numel() != batch * actor.action_dim:
            raise ValueError(f"{keys.action_cells!r} must have shape [*batch, {actor.action_dim}]"
                             f" for the {batch} transition(s), got {tuple(cells.shape)}")
        cells = cells.reshape(batch, actor.action_dim)
        reward = _entry(nxt, keys.reward, batch).to(torch.float32)
        if not math.isfinite(reward.sum(dtype=torch.float64).item()):
            raise ValueError("reward contains NaN or inf")
        if nxt.get(keys.terminated, None) is not None:
            ended = _entry(nxt, keys.terminated, batch)
        else:
            ended = _entry(nxt, keys.done, batch)
        next_obs = actor.observation(nxt).reshape(-1, d_s)
        if next_obs.shape[0] != batch:
            raise ValueError(f"'next' holds {next_obs.shape[0]} observation(s) for {batch} "
                             "transition(s)")
        state_idx = written_features(tensordict, keys.state_features, batch,
                                     actor.n_state_features, actor.backend)
        if state_idx is None:
            both = state_coding(torch.cat([obs, next_obs]))
            state_idx, next_idx = both[:batch], both[batch:]
        else:
            next_idx = state_coding(next_obs)
        action_idx = written_features(tensordict, keys.action_features, batch,
                                      actor.n_action_features, actor.backend)
        return Transition(
            state_idx=state_idx,
            action_idx=actor.action_indices(cells) if action_idx is None else action_idx,
            action_cells=cells,
            next_state_idx=next_idx,
            reward=reward,
            bootstrap=1.0 - ended.reshape(-1).to(torch.float32),
        )
