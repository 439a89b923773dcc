"""Where the hot loops run: one backend object, chosen when a module is built.

Every dual-path operation of the codings, the Gibbs sampler, the policies and the losses lives
here once: :class:`TorchBackend` computes with torch ops (any device, autograd), and
:class:`NumbaBackend` runs the compiled kernels of ``rrcc_torch._kernels`` on NumPy views of the
modules' CPU buffers, handing any call it cannot serve (a tensor off the CPU, a gradient to
track) to the torch code, which gives the same numbers. The modules call their backend and
never ask which one it is.

``backend="auto"`` (every module's default) is numba where it imports, torch otherwise; a
policy shares its backend with its codings and its sampler
(:meth:`~rrcc_torch.GibbsBoltzmannPolicy.use_backend` switches them together).

Example:
    >>> from rrcc_torch.backend import get_backend
    >>> get_backend("torch").name
    'torch'
    >>> get_backend("auto") is get_backend(get_backend("auto").name)
    True
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Any

import numpy as np
import torch

from rrcc_torch import _kernels

if TYPE_CHECKING:
    from rrcc_torch._td_loss import Transition
    from rrcc_torch.coding import RectangularCoarseCoding, _GridCoding
    from rrcc_torch.gibbs import GibbsSampler
    from rrcc_torch.policy import GibbsBoltzmannPolicy

__all__ = ["BACKENDS", "NumbaBackend", "TorchBackend", "get_backend"]

BACKENDS = ("auto", "numba", "torch")
_NO_NOISE = torch.zeros(0, 1, 1, 1)  # the compiled scan's noise argument when greedy


class TorchBackend:
    """The operations in torch ops: any device, differentiable where the math is.

    Example:
        >>> from rrcc_torch import RectangularCoarseCoding
        >>> from rrcc_torch.backend import TorchBackend
        >>> coding = RectangularCoarseCoding([0.0], [1.0], 10, cells=4, seed=0,
        ...                                  backend="torch")
        >>> isinstance(coding.backend, TorchBackend)
        True
    """

    name = "torch"

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"

    def __reduce__(self) -> tuple:  # one shared instance per process, also after pickling
        return get_backend, (self.name,)

    # ------------------------------------------------------------------ coding (Eq. 6/7)
    def cell_centres(self, coding: _GridCoding, cells: torch.Tensor) -> torch.Tensor:
        """Centres of checked cells ``[*B, d]``, float32 (D8)."""
        width = (coding.high - coding.low) / coding.cells
        return coding.low + (cells.float() + 0.5) * width

    def active_from_cells(self, coding: RectangularCoarseCoding, cells: torch.Tensor
                          ) -> torch.Tensor:
        """``f_j`` of checked cells ``[*B, d]``: ``[*B, T]`` bool."""
        c = cells.unsqueeze(-2)  # [*B, 1, d]
        return ((coding.lower <= c) & (c < coding.upper)).all(-1)

    def indices(self, coding: RectangularCoarseCoding, x: torch.Tensor) -> torch.Tensor:
        """Active feature indices of Eq. 6/7 of floating inputs ``[*B, d]``: ``[*B, T]``."""
        return coding.indices_from_active(coding.active(x))

    def indices_from_cells(self, coding: RectangularCoarseCoding, cells: torch.Tensor
                           ) -> torch.Tensor:
        """Active feature indices of Eq. 6/7 of checked cells ``[*B, d]``: ``[*B, T]``."""
        return coding.indices_from_active(self.active_from_cells(coding, cells))

    # ------------------------------------------------------------------ Gibbs sampler (Eq. 9)
    def uniform_cells(self, sampler: GibbsSampler, u: torch.Tensor) -> torch.Tensor:
        """Cells ``[B, D]`` from uniforms ``u [B, D]``."""
        cells = sampler.coding.cells
        return torch.minimum((u * cells).long(), cells - 1)

    def outside_counts(self, sampler: GibbsSampler, cells: torch.Tensor) -> torch.Tensor:
        """On how many axes each row of ``cells [B, D]`` lies outside each rectangle,
        ``[B, T + 1]`` (the last column, a dummy rectangle, is 0)."""
        coding = sampler.coding
        c = cells.unsqueeze(-2)  # [B, 1, D]
        counts = ((c < coding.lower) | (c >= coding.upper)).sum(-1)
        return torch.cat([counts, counts.new_zeros(counts.shape[0], 1)], dim=-1)

    def checks_grid(self) -> bool:
        """Whether cells must be checked to lie on the grid before a scan (the compiled scan
        checks them itself)."""
        return True

    def scan(self, sampler: GibbsSampler, v: torch.Tensor, scale: torch.Tensor,
             cells: torch.Tensor, sweeps: int, noise: torch.Tensor | None, greedy: bool
             ) -> torch.Tensor:
        """``sweeps`` systematic scans of Eq. 9 from ``cells [B, D]`` (updated in place and
        returned); ``noise`` the pre-drawn Gumbel noise (None: greedy)."""
        batch, dim = cells.shape
        counts = self.outside_counts(sampler, cells)
        v_ext = torch.cat([v, v.new_zeros(batch, 1)], dim=-1)
        v_axis = v_ext[:, sampler.axis_features] * scale[:, None, None]  # [B, D, M]
        for sweep in range(sweeps):
            changed = False
            for n in range(dim):  # Eq. 9: resample axis n given the others
                feats = sampler.axis_features[n]
                outside_n = sampler.outside_table[n]
                others = counts[:, feats] - outside_n[cells[:, n]]  # [B, M]
                free = (others == 0).to(v.dtype) * v_axis[:, n]
                inside = sampler.inside_table[n].to(v.dtype)  # float32: itself, no copy
                logits = free @ inside.T + sampler.cell_mask[n]  # [B, N]
                if noise is not None:
                    logits = logits + noise[sweep, n]
                new = logits.argmax(-1)
                if greedy and not changed:
                    changed = bool((new != cells[:, n]).any())
                counts[:, feats] = others + outside_n[new]
                cells[:, n] = new
            if greedy and not changed:
                break
        return cells

    def ascend(self, sampler: GibbsSampler, v: torch.Tensor, starts: torch.Tensor,
               max_sweeps: int) -> tuple[torch.Tensor, torch.Tensor]:
        """Coordinate ascent of ``Σ g v`` (``v [B, T]``) from ``starts [B, S, D]``: the best end
        ``[B, D]`` and its energy ``[B]``."""
        batch, n_starts, dim = starts.shape
        flat_v = v.repeat_interleave(n_starts, dim=0)
        ones = torch.ones(batch * n_starts, dtype=v.dtype)
        ends = self.scan(sampler, flat_v, ones, starts.reshape(-1, dim), max_sweeps, None,
                         greedy=True)
        ends = ends.reshape(batch, n_starts, dim)
        energy = sampler.energy(v, ends, check=False)  # [B, S], on the grid
        best = energy.argmax(-1)
        rows = torch.arange(batch)
        return ends[rows, best], energy[rows, best]

    # ------------------------------------------------------------------ policy (Eq. 8, 10)
    def theta_value(self, policy: GibbsBoltzmannPolicy, state_idx: torch.Tensor,
                    action_idx: torch.Tensor) -> torch.Tensor:
        """Θ(s, a) of Eq. 8 ``[*B]``, differentiable with respect to ``theta``."""
        u = policy.state_action_weights(state_idx)
        return u.gather(-1, action_idx).sum(-1) / self.energy_norm(policy, state_idx)

    @staticmethod
    def energy_norm(policy: GibbsBoltzmannPolicy, state_idx: torch.Tensor
                    ) -> torch.Tensor | int:
        """The divisor of Eq. 8's sum: ``T_s T_a``, or with ``policy.normalize_state`` the
        number of rectangles containing each state (at least 1) times ``T_a``, ``[*B]``."""
        n_s, n_a = policy.n_state_features, policy.n_action_features
        if not policy.normalize_state:
            return n_s * n_a
        return (state_idx < n_s).sum(-1).clamp_min(1) * n_a

    def energy_weights(self, policy: GibbsBoltzmannPolicy, state_idx: torch.Tensor
                       ) -> tuple[torch.Tensor, torch.Tensor]:
        """``(v [*B, T_a], c0 [*B])`` with ``Θ(s, a) = c0 + Σ_k g_k(a) v_k`` (Eq. 8)."""
        n_a = policy.n_action_features
        norm = self.energy_norm(policy, state_idx)
        u = policy.state_action_weights(state_idx)
        if not isinstance(norm, int):
            norm = norm.to(u.dtype)
            return (u[..., :n_a] - u[..., n_a:]) / norm[..., None], u[..., n_a:].sum(-1) / norm
        return (u[..., :n_a] - u[..., n_a:]) / norm, u[..., n_a:].sum(-1) / norm

    def spread(self, policy: GibbsBoltzmannPolicy, v: torch.Tensor, c0: torch.Tensor,
               cells: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and population std of Q over the cells ``[B, S, D]`` (Eq. 10's offset and
        width), ``[B]`` each."""
        q = c0[:, None] + policy.gibbs.energy(v, cells)
        return q.mean(-1), q.std(-1, correction=0)

    def fuses(self, policy: GibbsBoltzmannPolicy) -> bool:
        """Whether :meth:`act` can act for ``policy`` in one call (asked before any draw)."""
        return False

    def act(self, policy: GibbsBoltzmannPolicy, obs: torch.Tensor | None, draws: dict[str, Any],
            state_idx: torch.Tensor | None = None
            ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """A whole Gibbs action for checked observations ``[B, d_s]`` (or, given
        ``state_idx [B, T_s]``, for those coded states) and the policy's draws, in one call:
        cells and actions ``[B, D]``, state features ``[B, T_s]`` and action features
        ``[B, T_a]``."""
        raise NotImplementedError(f"the {self.name} backend acts step by step")

    # ------------------------------------------------------------------ losses (Fig. 3)
    def pair_add(self, tr: Transition, target: torch.Tensor, coef: torch.Tensor) -> torch.Tensor:
        """``target += Σ_b coef_b F(s_b) G(a_b)ᵀ`` in place (``target [2T_s, 2T_a]``)."""
        from rrcc_torch._td_loss import indicator

        f = indicator(tr.state_idx, target.shape[0], target.dtype)
        g = indicator(tr.action_idx, target.shape[1], target.dtype)
        return target.addmm_((f * coef[:, None]).T, g)

    def q_steps(self, loss: Any, tr: Transition, starts: torch.Tensor,
                pair_rate: float) -> tuple[torch.Tensor, int] | None:
        """Q-learning on each transition in turn in one call (the ascent of row ``b`` from
        ``starts[b]``, every active pair moved by ``pair_rate (y - Q)``), returning ``(y - Q,
        Q)`` per transition ``[B, 2]`` and the first row whose TD error is not finite (``B``
        when none), or None: the loss then steps row by row in torch ops."""
        return None

    def ngac_trace_steps(self, loss: Any, tr: Transition, ended: torch.Tensor,
                         critic_rate: float, pair_rate: float,
                         alpha_p: float) -> tuple[torch.Tensor, int] | None:
        """NGAC(λ) on each transition in turn in one call (``NGACLoss``'s trace recursion),
        returning ``(δ, Â, V(s))`` per transition ``[B, 3]`` float64 and the first row whose
        TD error is not finite (``B`` when none), or None: the loss then steps in torch ops."""
        return None

    def ngac_lambda_steps(self, loss: Any, tr: Transition, ended: torch.Tensor,
                          expected: torch.Tensor, collisions: torch.Tensor,
                          alpha_p: float) -> tuple[torch.Tensor, int] | None:
        """``NGACLambdaLoss``'s update on each transition in turn in one call, given each
        row's ``E_π g`` (or ``g(a')``) ``expected [B, T_a]`` and collision sample ``[B]``,
        returning ``(δ, Â, V(s))`` per transition ``[B, 3]`` float64 and the first row whose TD
        error is not finite (``B`` when none), or None: the loss then steps in torch ops."""
        return None

    def online_step(self, policy: GibbsBoltzmannPolicy, loss: Any) -> OnlineStep | None:
        """One compiled call per online step for ``loss`` (the paper's NGAC, λ = 0, or
        Q-learning) on ``policy``: code the next states, update on the transitions, choose
        the next actions (:class:`OnlineStep`); or None, and the loop steps through
        ``policy.choose`` and ``loss.update``."""
        return None

    def ngac_step(self, loss: Any, tr: Transition, critic_step: float, advantage_step: float,
                  alpha_p: float, sequential: bool = False) -> torch.Tensor | None:
        """Fig. 3 steps 2-5 in one call (each active critic weight moves by ``critic_step · δ``,
        each active advantage pair by ``advantage_step · (δ - Â)``, ``θ`` by ``α_p w``), on
        the batch mean or (``sequential``) on each transition in turn, returning ``(δ, Â,
        V(s))`` per transition ``[B, 3]`` float64, or None: the loss then steps in torch
        ops."""
        return None

    def in_range(self, idx: torch.Tensor, size: int) -> bool:
        """Whether every entry of the index tensor ``idx [B, n]`` lies in ``[0, size)``."""
        return bool(((idx >= 0) & (idx < size)).all())

    def transition(self, loss: Any, tensordict: Any) -> Transition | None:
        """One batch of transitions read in a few compiled calls, or None: the loss then reads
        it in torch ops (and names any problem)."""
        return None


class NumbaBackend(TorchBackend):
    """The operations as compiled kernels on NumPy views of CPU buffers; a call with a tensor
    off the CPU, or with a gradient to track, runs the torch code instead.

    Example:
        >>> from rrcc_torch.backend import get_backend
        >>> from rrcc_torch.jit import AVAILABLE
        >>> get_backend("numba").name if AVAILABLE else "numba"
        'numba'
    """

    name = "numba"

    @staticmethod
    def _serves(*tensors: torch.Tensor) -> bool:
        return all(t.device.type == "cpu" for t in tensors)

    @staticmethod
    def _no_grad(*params: torch.Tensor) -> bool:
        return not (torch.is_grad_enabled() and any(p.requires_grad for p in params))

    # ------------------------------------------------------------------ coding
    def cell_centres(self, coding, cells):
        if not self._serves(cells) or cells.ndim == 0:
            return super().cell_centres(coding, cells)
        flat = cells.reshape(-1, coding.in_dim).to(torch.long).contiguous()
        out = torch.empty(flat.shape, dtype=torch.promote_types(coding.low.dtype, torch.float32))
        _kernels.cell_centres(flat.numpy(), *_kernels.views(coding, "low", "high", "cells"),
                              out.numpy())
        return out.reshape(cells.shape)

    def _per_rectangle(self, kernel, coding, cells, dtype):
        """``kernel(cells, lower, upper, out)`` over a flat batch: ``[*B, T]`` of ``dtype``."""
        flat = cells.reshape(-1, coding.in_dim).to(torch.long).contiguous()
        out = torch.empty(flat.shape[0], coding.n_features, dtype=dtype)
        kernel(flat.numpy(), *_kernels.views(coding, "lower", "upper"), out.numpy())
        return out.reshape(*cells.shape[:-1], coding.n_features)

    def active_from_cells(self, coding, cells):
        if not self._serves(cells):
            return super().active_from_cells(coding, cells)
        return self._per_rectangle(_kernels.active_cells, coding, cells, torch.bool)

    def indices(self, coding, x):
        if not self._serves(x):
            return super().indices(coding, x)
        flat = x.reshape(-1, coding.in_dim).to(torch.float32).contiguous()
        out = torch.empty(flat.shape[0], coding.n_features, dtype=torch.long)
        ok = _kernels.grid_indices(
            flat.numpy(), *_kernels.views(coding, "low", "scale", "cells", "lower", "upper"),
            out.numpy())
        if not ok:  # NaN or inf, or a finite float64 beyond float32's range: the torch code
            return super().indices(coding, x)  # raises, naming which, or clamps
        return out.reshape(*x.shape[:-1], coding.n_features)

    def indices_from_cells(self, coding, cells):
        if not self._serves(cells):
            return super().indices_from_cells(coding, cells)
        return self._per_rectangle(_kernels.cell_indices, coding, cells, torch.long)

    # ------------------------------------------------------------------ Gibbs sampler
    @staticmethod
    def _tables(sampler) -> tuple:
        """The compiled scan's tables: rectangles, per-axis bit sets, cells per axis."""
        lower, upper, cells = _kernels.views(sampler.coding, "lower", "upper", "cells")
        return (lower, upper, *_kernels.views(sampler, "inside_bits", "sensitive_bits"), cells)

    def uniform_cells(self, sampler, u):
        out = torch.empty(u.shape, dtype=torch.long)
        _kernels.uniform_cells(u.numpy(), *_kernels.views(sampler.coding, "cells"), out.numpy())
        return out

    def outside_counts(self, sampler, cells):
        coding = sampler.coding
        out = torch.empty(cells.shape[0], coding.n_features + 1, dtype=torch.long)
        _kernels.outside_counts(cells.numpy(), coding.lower.numpy(), coding.upper.numpy(),
                                out.numpy())
        return out

    def checks_grid(self) -> bool:
        return False

    def scan(self, sampler, v, scale, cells, sweeps, noise, greedy):
        if not _kernels.scan(
            cells.numpy(), v.contiguous().numpy(), scale.numpy(), *self._tables(sampler),
            (_NO_NOISE if noise is None else noise).numpy(), sweeps, greedy,
        ):
            sampler.refuse_off_grid("start")
        return cells

    def ascend(self, sampler, v, starts, max_sweeps):
        batch, _, dim = starts.shape
        cells = torch.empty(batch, dim, dtype=torch.long)
        best = torch.empty(batch, dtype=torch.float64)
        if not _kernels.ascend(v.contiguous().numpy(), starts.numpy(), *self._tables(sampler),
                               max_sweeps, cells.numpy(), best.numpy()):
            sampler.refuse_off_grid("starts")
        return cells, best.to(v.dtype)

    # ------------------------------------------------------------------ policy
    def _compiles(self, policy) -> bool:
        """The policy's kernels serve: ``theta`` on the CPU, no gradient to track."""
        return self._serves(policy.theta) and self._no_grad(policy.theta)

    def theta_value(self, policy, state_idx, action_idx):
        if not self._compiles(policy) or policy.normalize_state:  # the rows read: torch's
            return super().theta_value(policy, state_idx, action_idx)
        policy.check_theta()
        if state_idx.shape[:-1] != action_idx.shape[:-1]:
            raise ValueError(f"state and action features need the same batch shape, got "
                             f"{tuple(state_idx.shape)} and {tuple(action_idx.shape)}")
        (theta,) = _kernels.views(policy, "theta")
        s_idx = state_idx.reshape(-1, state_idx.shape[-1]).to(torch.long).contiguous()
        a_idx = action_idx.reshape(-1, action_idx.shape[-1]).to(torch.long).contiguous()
        if not (_kernels.in_range(s_idx.numpy(), theta.shape[0])
                and _kernels.in_range(a_idx.numpy(), theta.shape[1])):
            raise IndexError(f"feature indices must lie in [0, {theta.shape[0]}) (state) "
                             f"and [0, {theta.shape[1]}) (action)")
        out = torch.empty(state_idx.shape[:-1], dtype=torch.float64)
        _kernels.pair_sum(s_idx.numpy(), a_idx.numpy(), theta, out.reshape(-1).numpy())
        return (out / self.energy_norm(policy, state_idx)).to(policy.theta.dtype)

    def energy_weights(self, policy, state_idx):
        if not self._compiles(policy):
            return super().energy_weights(policy, state_idx)
        policy.check_theta()
        n_a = policy.n_action_features
        norm = policy.n_state_features * n_a
        flat = state_idx.reshape(-1, state_idx.shape[-1]).to(torch.long).contiguous()
        (theta,) = _kernels.views(policy, "theta")
        v = torch.empty(flat.shape[0], n_a, dtype=policy.theta.dtype)
        c0 = torch.empty(flat.shape[0], dtype=policy.theta.dtype)
        if not _kernels.energy_weights(flat.numpy(), theta, n_a, float(norm),
                                       policy.normalize_state, v.numpy(), c0.numpy()):
            raise IndexError(f"state feature indices must lie in [0, {theta.shape[0]})")
        return v.reshape(*state_idx.shape[:-1], n_a), c0.reshape(state_idx.shape[:-1])

    def spread(self, policy, v, c0, cells):
        if not self._compiles(policy):
            return super().spread(policy, v, c0, cells)
        out = torch.empty(v.shape[0], 2, dtype=torch.float64)
        _kernels.spread(v.contiguous().numpy(), c0.contiguous().numpy(), cells.numpy(),
                        *_kernels.views(policy.action_coding, "lower", "upper"), out.numpy())
        out = out.to(v.dtype)
        return out[:, 0], out[:, 1]

    def fuses(self, policy):
        return self._compiles(policy)

    @staticmethod
    def _act_tables(policy) -> tuple:
        """``(theta, n_cells, lower, upper, inside, sensitive, low, high, action dtype)``: the
        NumPy views :meth:`act` passes, cached on the policy and read again only when one of
        their tensors (or a module holding them) was replaced, moved or reshaped (a reload,
        ``.to``, ``.double()``); the check reads the modules' own tables, not their
        attributes. ``theta``'s shape is checked on every call."""
        own = policy.__dict__
        modules = own["_modules"]
        gibbs, box = modules["gibbs"], modules["action_coding"]
        grid = gibbs._modules["coding"]
        tensors = (own["_parameters"]["theta"], *(grid._buffers[k] for k in (
            "cells", "lower", "upper")), gibbs._buffers["inside_bits"],
            gibbs._buffers["sensitive_bits"], box._buffers["low"], box._buffers["high"])
        cache = own.setdefault("_numpy_views", {})  # beside the views (not pickled)
        hit = cache.get("act")
        policy.check_theta()  # against the state coding's T_s, which the key leaves out
        layout = [(t.data_ptr(), t.shape, t.stride(), t.dtype) for t in tensors]
        if hit is not None and hit[0] == layout and all(
                a is b for a, b in zip(hit[1], tensors, strict=True)):
            return hit[2]
        tables = (*(t.detach().numpy() for t in tensors),
                  torch.promote_types(box.low.dtype, torch.float32))
        cache["act"] = (layout, tensors, tables)
        return tables

    def act(self, policy, obs, draws, state_idx=None):
        theta, n_cells, lower, upper, inside, sensitive, low, high, dtype = \
            self._act_tables(policy)
        batch, dim = draws["u_start"].shape
        cells = np.empty((batch, dim), dtype=np.int64)
        action = torch.empty(batch, dim, dtype=dtype)
        action_idx = np.empty((batch, policy.n_action_features), dtype=np.int64)
        tail = (theta, float(policy.n_state_features * policy.n_action_features),
                policy.normalize_state, draws["u_width"].numpy(), draws["temperature"],
                draws["min_width"], draws["u_start"].numpy(), n_cells, lower, upper, inside,
                sensitive, draws["noise"].numpy(), policy.sweeps, low, high, cells,
                action.numpy(), action_idx)
        if state_idx is not None:
            if not _kernels.act_coded(state_idx.numpy(), *tail):
                raise IndexError(f"state feature indices must lie in [0, {theta.shape[0]})")
            return torch.from_numpy(cells), action, state_idx, torch.from_numpy(action_idx)
        state_idx = torch.empty(batch, policy.n_state_features, dtype=torch.long)
        ok = _kernels.act(
            obs.numpy(), *_kernels.views(policy.state_coding, "low", "scale", "cells", "lower",
                                         "upper"),
            *tail, state_idx.numpy())
        if not ok:  # not reached: the policy checked the observation
            raise ValueError("observation contains NaN or inf")
        return torch.from_numpy(cells), action, state_idx, torch.from_numpy(action_idx)

    # ------------------------------------------------------------------ losses
    def pair_add(self, tr, target, coef):
        if not (self._serves(target) and target.is_contiguous()):
            return super().pair_add(tr, target, coef)
        _kernels.pair_add(tr.state_idx.contiguous().numpy(), tr.action_idx.contiguous().numpy(),
                          coef.to(target.dtype).contiguous().numpy(), target.detach().numpy())
        return target

    def ngac_step(self, loss, tr, critic_step, advantage_step, alpha_p, sequential=False):
        params = (loss.critic_weights, loss.advantage_weights, loss.actor_network.theta)
        if not (self._compiles(loss.actor_network) and all(
                p.is_contiguous() and self._serves(p) for p in params)):
            return None
        loss.actor_network.check_theta()
        diag = torch.empty(tr.state_idx.shape[0], 3, dtype=torch.float64)  # δ, Â, V(s) each
        (_kernels.ngac_steps if sequential else _kernels.ngac_step)(
            tr.state_idx.numpy(), tr.action_idx.numpy(), tr.next_state_idx.numpy(),
            tr.reward.numpy(), tr.bootstrap.numpy(),
            *_kernels.views(loss, "critic_weights", "advantage_weights"),
            *_kernels.views(loss.actor_network, "theta"),
            loss.gamma, critic_step, advantage_step, alpha_p, diag.numpy(),
        )
        return diag

    def online_step(self, policy, loss):
        kind = getattr(loss, "online_kind", None)
        if kind == "ngac-lambda":
            return NGACLambdaStep(policy, loss)
        return None if kind is None else OnlineStep(policy, loss, kind)  # asked each step

    def q_steps(self, loss, tr, starts, pair_rate):
        policy = loss.actor_network
        if not (self._compiles(policy) and policy.theta.is_contiguous()):
            return None
        policy.check_theta()
        (theta,) = _kernels.views(policy, "theta")
        if not all(self.in_range(idx, theta.shape[0]) for idx in (tr.state_idx,
                                                                   tr.next_state_idx)):
            raise IndexError(f"state feature indices must lie in [0, {theta.shape[0]})")
        if not self.in_range(tr.action_idx, theta.shape[1]):
            raise IndexError(f"action feature indices must lie in [0, {theta.shape[1]})")
        batch = tr.state_idx.shape[0]
        diag = torch.empty(batch, 2, dtype=policy.theta.dtype)
        n_a = policy.n_action_features
        done = _kernels.q_steps(
            tr.state_idx.contiguous().numpy(), tr.action_idx.contiguous().numpy(),
            tr.next_state_idx.contiguous().numpy(),
            tr.reward.to(policy.theta.dtype).contiguous().numpy(),
            tr.bootstrap.to(policy.theta.dtype).contiguous().numpy(),
            starts.contiguous().numpy(), theta, n_a, float(policy.n_state_features * n_a),
            loss.gamma, pair_rate, *self._tables(policy.gibbs), loss.max_sweeps, diag.numpy())
        if done < 0:
            policy.gibbs.refuse_off_grid("starts")
        return diag, int(done)

    def ngac_trace_steps(self, loss, tr, ended, critic_rate, pair_rate, alpha_p):
        params = (loss.critic_weights, loss.advantage_weights, loss.actor_network.theta,
                  loss.critic_trace, loss.advantage_trace)
        if not (self._compiles(loss.actor_network) and all(
                p.is_contiguous() and self._serves(p) for p in params)):
            return None
        loss.actor_network.check_theta()
        diag = torch.empty(tr.state_idx.shape[0], 3, dtype=torch.float64)
        done = _kernels.ngac_trace_steps(
            tr.state_idx.contiguous().numpy(), tr.action_idx.contiguous().numpy(),
            tr.next_state_idx.contiguous().numpy(), tr.reward.numpy(), tr.bootstrap.numpy(),
            ended.to(torch.bool).contiguous().numpy(),
            *(p.detach().numpy() for p in params), loss.gamma, loss.gamma * loss.lmbda,
            critic_rate, pair_rate, alpha_p, loss.trace == "replacing", diag.numpy())
        return diag, int(done)

    def ngac_lambda_steps(self, loss, tr, ended, expected, collisions, alpha_p):
        policy = loss.actor_network
        if not _ngac_lambda_serves(self, loss):
            return None
        policy.check_theta()
        diag = torch.empty(tr.state_idx.shape[0], 3, dtype=torch.float64)
        v, w, *rest = (*_kernels.views(loss, *_NGAC_LAMBDA_STATE),
                       *_ngac_lambda_settings(loss, alpha_p))
        done = _kernels.ngac_lambda_steps(
            tr.state_idx.contiguous().numpy(), tr.action_idx.contiguous().numpy(),
            tr.next_state_idx.contiguous().numpy(), tr.reward.numpy(), tr.bootstrap.numpy(),
            ended.to(torch.bool).contiguous().numpy(),
            expected.to(torch.float32).contiguous().numpy(),
            collisions.to(torch.float64).contiguous().numpy(), v, w,
            *_kernels.views(policy, "theta"), *rest, diag.numpy())
        return diag, int(done)

    def in_range(self, idx, size):
        return bool(_kernels.in_range(idx.contiguous().numpy(), size))

    def transition(self, loss, tensordict):
        """The batch read in a few NumPy and compiled calls (small torch ops cost ~5-20 µs each
        here, ~0.25 ms per one-frame batch in torch ops); the same numbers. None when anything
        is off: the loss then reads it in torch ops and names the problem."""
        from rrcc_torch._td_loss import Transition, written_features

        keys, actor = loss.tensor_keys, loss.actor_network
        nxt = tensordict.get("next", None)
        cells = tensordict.get(keys.action_cells, None)
        if nxt is None or cells is None or cells.dtype != torch.long or cells.device.type != "cpu":
            return None
        reward = nxt.get(keys.reward, None)
        ended = nxt.get(keys.terminated, None)
        if ended is None:
            ended = nxt.get(keys.done, None)
        obs, next_obs = _observation_numpy(actor, tensordict), _observation_numpy(actor, nxt)
        if reward is None or ended is None or obs is None or next_obs is None:
            return None
        batch, dim = obs.shape[0], actor.action_dim
        if not (batch > 0 and next_obs.shape[0] == batch and cells.ndim > 0
                and cells.shape[-1] == dim and cells.numel() == batch * dim
                and reward.numel() == batch and ended.numel() == batch
                and reward.dtype in (torch.float32, torch.float64) and ended.dtype == torch.bool
                and reward.device.type == "cpu" and ended.device.type == "cpu"
                and not reward.requires_grad):
            return None
        c = cells.numpy().reshape(batch, dim)
        n_cells = _kernels.views(actor.action_coding, "cells")[0]
        if c.min() < 0 or (c >= n_cells).any():
            return None
        r = reward.numpy().reshape(batch).astype(np.float32)
        if not math.isfinite(r.sum(dtype=np.float64)):
            return None
        coding, n_s = actor.state_coding, actor.n_state_features
        written = written_features(tensordict, keys.state_features, batch, n_s, self)
        # code s' (and s, unless the policy wrote its features) in one call
        todo = next_obs if written is not None else np.concatenate([obs, next_obs])
        todo = np.ascontiguousarray(todo)
        idx = np.empty((todo.shape[0], n_s), dtype=np.int64)
        if not _kernels.grid_indices(
                todo, *_kernels.views(coding, "low", "scale", "cells", "lower", "upper"), idx):
            return None  # NaN or inf: the torch reading says which
        coded = torch.from_numpy(idx)
        state_idx = written if written is not None else coded[:batch]
        c = np.ascontiguousarray(c)
        a_idx = written_features(tensordict, keys.action_features, batch,
                                 actor.n_action_features, self)
        if a_idx is None:
            a_idx = torch.empty(batch, actor.n_action_features, dtype=torch.long)
            _kernels.cell_indices(c, *_kernels.views(actor.action_coding, "lower", "upper"),
                                  a_idx.numpy())
        bootstrap = np.float32(1.0) - ended.numpy().reshape(batch).astype(np.float32)
        return Transition(
            state_idx=state_idx, action_idx=a_idx,
            action_cells=torch.from_numpy(c), next_state_idx=coded[-batch:],
            reward=torch.from_numpy(r), bootstrap=torch.from_numpy(bootstrap),
        )


class OnlineStep:
    """One online step of ``B`` envs in one compiled call (``_kernels.online_step``): the
    next observations coded, the update on the ``B`` transitions in batch order
    (``NGACLoss.update`` / ``QLearningLoss.update`` with ``sequential=True``), then the next
    actions from the coded next states, or from the reset observations where an episode
    restarted. The draws are those of the step-by-step path, in its order: the update's
    (Q-learning's ascent starts), then the actions' (``policy.choose``), so a run is the same
    run to the bit. Built by :meth:`NumbaBackend.online_step`; each call first checks that it
    still serves, reading the kernel's tables again only when one of their tensors was
    replaced or moved or a setting changed.

    Args:
        policy: the actor (its compiled action path serves: ``policy._fused(False)``).
        loss: an ``NGACLoss`` with ``lmbda = 0`` (``kind = "ngac"``) or a ``QLearningLoss``
            (``"qlearning"``) on ``policy``.
        kind: which update.
    """

    def __init__(self, policy: GibbsBoltzmannPolicy, loss: Any, kind: str):
        self.policy, self.loss, self.kind = policy, loss, kind
        self._n_weights = 3 if kind == "ngac" else 1  # theta (and NGAC's critic and w)
        self._bound: tuple = ()  # (sources, their layout, tables, settings, serves)

    def _sources(self) -> tuple[torch.Tensor, ...]:
        """Every tensor the kernel reads: the weights, then the codings' and the sampler's
        tables (:func:`_coding_sources`)."""
        theta = self.policy.__dict__["_parameters"]["theta"]
        own = self.loss.__dict__["_parameters"]
        weights = ((theta, own["critic_weights"], own["advantage_weights"])
                   if self.kind == "ngac" else (theta,))
        return (*weights, *_coding_sources(self.policy))

    def _tables(self) -> dict[str, Any] | None:
        """The kernel's fixed arguments, or None where the compiled step does not serve now
        (the policy's settings no longer let it act in one compiled call, or a weight is not
        a contiguous CPU tensor: the loop then steps through ``policy.choose`` and
        ``loss.update``, with the same numbers). Read again only when one of their tensors
        was replaced or moved (:func:`_layout`) or a setting that decides it changed."""
        policy = self.policy
        sources = self._sources()
        settings = (policy.sampler, policy.warm_start, policy.backend, type(policy),
                    policy.mixes_uniform)
        bound, layout = self._bound, _layout(sources, self._n_weights)
        if bound and bound[3] == settings and bound[1] == layout:
            return bound[2] if bound[4] else None
        weights = sources[:self._n_weights]
        with torch.no_grad():
            serves = policy._fused(False) and not policy.mixes_uniform and all(
                t.is_contiguous() and t.device.type == "cpu" for t in weights)
        tables = None
        if serves:
            policy.check_theta()
            lower, upper, inside, sensitive, n_cells = NumbaBackend._tables(policy.gibbs)
            tables = {
                "coding": _kernels.views(policy.state_coding, "low", "scale", "cells", "lower",
                                         "upper"),
                "numpy": tuple(t.detach().numpy() for t in weights),
                "norm": float(policy.n_state_features * policy.n_action_features),
                "grid": (n_cells, lower, upper, inside, sensitive),
                "box": _kernels.views(policy.action_coding, "low", "high"),
                "action": torch.promote_types(policy.action_coding.low.dtype, torch.float32),
            }
        self._bound = (sources, layout, tables, settings, serves)
        return tables

    def __call__(self, state_idx: np.ndarray, action_idx: np.ndarray, cells: torch.Tensor,
                 next_obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                 act_obs: np.ndarray | None, act_next: bool, alpha_p: float,
                 ended: np.ndarray | None = None) -> tuple:
        """One step: ``B`` transitions from the coded states ``state_idx [B, T_s]``, their
        actions (``action_idx [B, T_a]``, ``cells [B, D]``), the next observations
        ``next_obs [B, d_s]`` (float32 or float64), rewards ``[B]`` (floating) and terminated
        flags ``[B]`` (bool); the next actions act on the next states, or on ``act_obs [B,
        d_s]`` (the reset observations, where an episode restarted), unless ``act_next`` is
        False. ``ended`` (which episodes ended, truncated ones too) is not read: neither
        learner keeps traces.

        Returns:
            ``(next_idx, diag, chosen)``: the coded next states ``[B, T_s]``, the update's
                per-transition terms (as ``loss.update`` returns them) and the next actions'
                ``(cells, action, state_idx, action_idx)`` (None without ``act_next``); or
                None, nothing drawn or done, where the compiled step does not serve now.

        Raises:
            ValueError: a next or reset observation holds NaN or inf (named by the coding),
                or the update diverged (as ``loss.update`` says it).
        """
        policy, loss = self.policy, self.loss
        tables = self._tables()
        if tables is None:
            return None
        batch, n_s = state_idx.shape
        n_a = action_idx.shape[1]
        alpha_p = float(alpha_p)
        if self.kind == "qlearning":  # the update's draws come first, as in loss.update
            starts = loss.row_starts(cells).numpy()
        draws = _NO_DRAWS
        if act_next:
            policy.follow_global_rng_away_from_home()  # as policy.choose does before it draws
            draws = policy._draws(batch)
        next_idx = torch.empty(batch, n_s, dtype=torch.long)
        if act_next:
            dim = cells.shape[1]
            act_state = next_idx if act_obs is None else torch.empty(batch, n_s,
                                                                     dtype=torch.long)
            out_cells = torch.empty(batch, dim, dtype=torch.long)
            action = torch.empty(batch, dim, dtype=tables["action"])
            out_idx = torch.empty(batch, n_a, dtype=torch.long)
        else:
            act_state, out_cells, action, out_idx = next_idx, _NO_CELLS, _NO_ACTION, _NO_CELLS
        if act_obs is None:
            act_obs = next_obs[:0]
        n_cells, lower, upper, inside, sensitive = tables["grid"]
        act = (act_state.numpy(), tables["norm"], policy.normalize_state,
               draws["u_width"].numpy(), draws["temperature"], draws["min_width"],
               draws["u_start"].numpy(), n_cells, lower, upper, inside, sensitive,
               draws["noise"].numpy(), policy.sweeps, *tables["box"], out_cells.numpy(),
               action.numpy(), out_idx.numpy())
        if self.kind == "ngac":
            diag = torch.empty(batch, 3, dtype=torch.float64)
            theta, critic, w = tables["numpy"]
            critic_rate, pair_rate = loss.step_rates(n_s, n_a)
            starts, max_sweeps = _NO_STARTS, 0
        else:
            diag = torch.empty(batch, 2, dtype=policy.theta.dtype)
            (theta,) = tables["numpy"]
            critic, w = theta[:0, 0], theta[:0]
            critic_rate, pair_rate, max_sweeps = 0.0, loss.pair_rate(n_s, n_a), loss.max_sweeps
        code = _kernels.online_step(
            next_obs, act_obs, *tables["coding"], state_idx, action_idx, reward, terminated,
            critic, w, theta, starts, loss.gamma, critic_rate, pair_rate, alpha_p, max_sweeps,
            next_idx.numpy(), diag.numpy(), *act)
        if code:
            self._refuse(code, next_obs, act_obs, diag)
        chosen = None
        if act_next:
            if policy.action_dtype is not None and action.dtype != policy.action_dtype:
                action = action.to(policy.action_dtype)
            policy.__dict__["_last_cells"] = out_cells  # a plain attribute
            chosen = (out_cells, action, act_state, out_idx)
        return next_idx, diag, chosen

    def _refuse(self, code: int, next_obs: np.ndarray, act_obs: np.ndarray,
                diag: torch.Tensor) -> None:
        """Raise what the step-by-step path raises for a kernel's error ``code``."""
        if code in (1, 2):  # the coding's own reading names the problem
            self.policy.state_coding(torch.from_numpy(next_obs if code == 1 else act_obs))
        if code == 3:
            from rrcc_torch._td_loss import check_finite_update  # it imports this module

            bad = diag[:, 0][~torch.isfinite(diag[:, 0])]
            check_finite_update(float(bad[0]) if len(bad) else math.inf)
        if code == 4:  # not reached: the starts are the cells taken and uniform cells
            self.policy.gibbs.refuse_off_grid("starts")
        raise ValueError(f"the online step failed (code {code})")


class NGACLambdaStep:
    """One online step of :class:`~rrcc_torch.NGACLambdaLoss` in one compiled call
    (``_kernels.ngac_lambda_online``), without the tensordicts, transitions and checks of the
    step-by-step path: the next observations coded, the update's draw of ``a'`` (or its exact
    ``E_π g``), the update on the ``B`` transitions in batch order, then the next actions from
    the coded next states (with the policy's uniform actions mixed in). The draws are made
    first, in torch, in the step-by-step order (``loss.update``'s, then ``policy.choose``'s;
    each group in one ``torch.rand``, which gives the numbers of its separate draws; with the
    policy's ``noise_hold`` above 1 the action's Gibbs draws come from
    ``policy.gibbs_draws``, held or drawn, and only the mixing's uniforms from one more), and the
    numbers are the step-by-step path's, so a run is the same run to the bit. A step whose
    next actions act on reset states, or are not drawn now (``act_next=False``), is left to
    the step-by-step path (the call returns None). Built by :meth:`NumbaBackend.online_step`;
    each call first checks that it still serves, reading the kernel's tables again only when
    one of their tensors was replaced or moved or a setting changed.

    Args:
        policy: the actor (its compiled action path serves: ``policy._fused(False)``).
        loss: the ``NGACLambdaLoss`` on ``policy``.
    """

    def __init__(self, policy: GibbsBoltzmannPolicy, loss: Any):
        from rrcc_torch.gibbs import gumbel_  # it imports this module

        self.policy, self.loss, self._gumbel = policy, loss, gumbel_
        self._bound: tuple = ()  # (sources, their layout, tables, settings)

    def _sources(self) -> tuple[torch.Tensor, ...]:
        """Every tensor the kernel reads: the weights (``theta``, ``V``'s and ``w``), the
        loss's traces and statistics, then the codings' and the sampler's tables
        (:func:`_coding_sources`)."""
        own = self.loss.__dict__
        return (self.policy.__dict__["_parameters"]["theta"],
                own["_parameters"]["critic_weights"], own["_parameters"]["advantage_weights"],
                *(own["_buffers"][k] for k in _NGAC_LAMBDA_STATE[2:]),
                *_coding_sources(self.policy),
                self.policy.__dict__["_modules"]["gibbs"]._buffers["outside_table"])

    def _tables(self) -> dict[str, Any] | None:
        """The kernel's fixed arguments, or None where the compiled step does not serve now
        (the policy no longer acts in one compiled call, or a weight or trace is not a
        contiguous CPU tensor). Read again only when one of their tensors was replaced or
        moved (:func:`_layout`) or a setting that decides it changed."""
        policy = self.policy
        sources = self._sources()
        settings = (policy.sampler, policy.warm_start, policy.backend, type(policy))
        bound, layout = self._bound, _layout(sources, 3)
        if bound and bound[3] == settings and bound[1] == layout:
            return bound[2]
        tables = None
        with torch.no_grad():  # the step updates in place, tracking no gradient
            serves = policy._fused(False) and _ngac_lambda_serves(policy.backend, self.loss)
        if serves:  # _act_tables checks theta's shape
            theta, n_cells, lower, upper, inside, sensitive, low, high, dtype = \
                NumbaBackend._act_tables(policy)
            tables = {
                "coding": _kernels.views(policy.state_coding, "low", "scale", "cells", "lower",
                                         "upper"),
                "state": _kernels.views(self.loss, *_NGAC_LAMBDA_STATE),
                "theta": theta, "grid": (n_cells, lower, upper, inside, sensitive),
                "box": (low, high), "action": dtype,
                "norm": float(policy.n_state_features * policy.n_action_features),
                "max_cells": policy.gibbs.outside_table.shape[1],
            }
        self._bound = (sources, layout, tables, settings)
        return tables

    def __call__(self, state_idx: np.ndarray, action_idx: np.ndarray, cells: torch.Tensor,
                 next_obs: np.ndarray, reward: np.ndarray, terminated: np.ndarray,
                 act_obs: np.ndarray | None, act_next: bool, alpha_p: float,
                 ended: np.ndarray | None = None) -> tuple | None:
        """One step, with the arguments and results of :meth:`OnlineStep.__call__`;
        ``ended [B]`` (bool: the episodes that ended there, truncated ones too; None: the
        terminated ones) restarts the traces. None, nothing drawn or done, where the
        compiled step does not serve now or the next actions act on reset states
        (``act_obs``) or are not drawn (``act_next=False``). The draws all come before the
        call, so after an update that diverges, which ends the run, the generator has also
        made the next actions' draws, which the step-by-step path never reaches.

        Raises:
            ValueError: a next observation holds NaN or inf, or the update diverged (each as
                the step-by-step path says it).
        """
        if not act_next or act_obs is not None:
            return None
        tables = self._tables()
        if tables is None:
            return None
        policy, loss = self.policy, self.loss
        if not _kernels.all_finite(next_obs):  # named before any draw, as step by step
            policy.state_coding(torch.from_numpy(next_obs))
        batch, n_s = state_idx.shape
        dim, n_a = cells.shape[1], action_idx.shape[1]
        sweeps, generator = policy.sweeps, policy.generator
        head, size = batch * dim, sweeps * dim * batch * tables["max_cells"]
        shape = (sweeps, dim, batch, tables["max_cells"])
        draw_second = loss._grid_g is None
        if draw_second:  # the update's draws come first, as in loss.update
            policy.follow_global_rng_away_from_home()
            first = torch.rand(head + size, generator=generator)  # u_start, then the noise
            self._gumbel(first[head:])
            first = first.numpy()
            u_start_a, noise_a = first[:head].reshape(batch, dim), first[head:].reshape(shape)
            expected = np.empty((batch, loss._n_a), dtype=np.float32)
            same = np.empty(batch, dtype=np.float64)
        else:
            with torch.no_grad():
                exact, sums, _ = loss._expected_g(torch.from_numpy(state_idx))
            expected = exact.to(torch.float32).contiguous().numpy()
            same = sums.to(torch.float64).contiguous().numpy()
            u_start_a, noise_a = _NO_START, _NO_NOISE
        policy.follow_global_rng_away_from_home()  # as policy.choose does
        k, mixes = policy.uniform_on_repeat, policy.mixes_uniform
        # the action's u_start and noise, then (mixing) _mix_uniform's u_pick and u_unif
        if policy.noise_hold > 1:  # held or drawn by the policy, then the mixing's draws
            u_start_n, noise_n = (t.numpy() for t in policy.gibbs_draws(batch))
            second = torch.rand(batch + head if mixes else 0, generator=generator).numpy()
            mix_at = 0
        else:
            second = torch.rand(head + size + (batch + head if mixes else 0),
                                generator=generator)
            self._gumbel(second[head:head + size])
            second = second.numpy()
            u_start_n = second[:head].reshape(batch, dim)
            noise_n = second[head:head + size].reshape(shape)
            mix_at = head + size
        next_idx = np.empty((batch, n_s), dtype=np.int64)
        seen = next_obs if policy.repeat_of == "observation" else next_idx  # coded in the call
        last, has_last, run = seen, False, np.zeros(batch, dtype=np.int64)
        if mixes:
            u_pick = second[mix_at:mix_at + batch]
            u_unif = second[mix_at + batch:].reshape(batch, dim)
            memory = policy._repeats
            if k and memory is not None and tuple(memory[0].shape) == seen.shape:
                last, has_last, run = _numpy(memory[0]), True, memory[1].numpy().copy()
        else:
            u_pick, u_unif, k = _NO_PICK, np.empty((0, dim), dtype=np.float32), 0
        diag = torch.empty(batch, 3, dtype=torch.float64)
        out_cells, raw_cells = np.empty((batch, dim), dtype=np.int64), np.empty(
            (batch, dim), dtype=np.int64)
        action = torch.empty(batch, dim, dtype=tables["action"])
        out_action, out_idx = action.numpy(), np.empty((batch, n_a), dtype=np.int64)
        rows = batch if draw_second else 0
        n_cells, lower, upper, inside, sensitive = tables["grid"]
        done = _kernels.ngac_lambda_online(
            next_obs, *tables["coding"], state_idx, action_idx, cells.numpy(), reward,
            terminated, np.ascontiguousarray(terminated if ended is None else ended,
                                             dtype=np.bool_),
            expected, same, draw_second, tables["theta"], tables["norm"],
            policy.normalize_state, u_start_a, noise_a, u_start_n, noise_n, n_cells, lower,
            upper, inside, sensitive, sweeps, *tables["box"], *tables["state"],
            *_ngac_lambda_settings(loss, alpha_p), u_pick, policy.epsilon, u_unif, k, seen,
            last, has_last, next_idx, diag.numpy(), np.empty((rows, dim), dtype=np.int64),
            np.empty((rows, dim), dtype=out_action.dtype), np.empty((rows, n_a), dtype=np.int64),
            raw_cells, out_cells, out_action, out_idx, run)
        if done < 0:  # not reached: the observations are finite
            policy.state_coding(torch.from_numpy(next_obs))
        if done < batch:
            from rrcc_torch._td_loss import check_finite_update  # it imports this module

            check_finite_update(float(diag[done, 0]))
        own = policy.__dict__  # plain attributes (Module.__setattr__ would only look them up)
        if k:  # the repeat memory, as _mix_uniform keeps it
            own["_repeats"] = (torch.from_numpy(seen.copy()), torch.from_numpy(run))
        own["_last_cells"] = torch.from_numpy(raw_cells)  # the sample's, before any mixing
        if policy.action_dtype is not None and action.dtype != policy.action_dtype:
            action = action.to(policy.action_dtype)
        coded = torch.from_numpy(next_idx)
        return coded, diag.float(), (torch.from_numpy(out_cells), action, coded,
                                     torch.from_numpy(out_idx))


_NO_START = np.empty((0, 1), dtype=np.float32)
_NO_NOISE = np.empty((0, 0, 0, 0), dtype=np.float32)
_NO_PICK = np.empty(0, dtype=np.float32)
_NO_DRAWS = {"u_width": torch.empty(0, 1), "temperature": 1.0, "min_width": 0.0,
             "u_start": torch.empty(0, 1), "noise": torch.empty(0, 1, 1, 1)}
_NO_CELLS = torch.empty(0, 1, dtype=torch.long)
_NO_STARTS = np.empty((0, 1, 1), dtype=np.int64)
_NO_ACTION = torch.empty(0, 1)


def _coding_sources(policy: GibbsBoltzmannPolicy) -> tuple[torch.Tensor, ...]:
    """The tables a compiled step reads from ``policy``'s modules as they are now (one replaced
    is read anew; a reload, ``.to`` or ``.double()`` replaces entries): the state coding's
    ``low, scale, cells, lower, upper``, the sampler's grid (its coding's ``cells, lower,
    upper``, its ``inside_bits, sensitive_bits``) and the action box's ``low, high``."""
    modules = policy.__dict__["_modules"]
    state, box, gibbs = modules["state_coding"], modules["action_coding"], modules["gibbs"]
    grid = gibbs._modules["coding"]._buffers
    return (*(state._buffers[k] for k in ("low", "scale", "cells", "lower", "upper")),
            *(grid[k] for k in ("cells", "lower", "upper")), gibbs._buffers["inside_bits"],
            gibbs._buffers["sensitive_bits"], box._buffers["low"], box._buffers["high"])


def _layout(sources: tuple[torch.Tensor, ...], n_weights: int) -> list:
    """What a compiled step's cached NumPy views of ``sources`` depend on: each tensor's
    identity (the step holds the tensors, so their ids stay theirs) and storage (``.data =``,
    ``set_``, ``share_memory_`` move it under the same tensor), and for the first
    ``n_weights``, the parameters, their shape, strides and dtype too (``.to`` keeps a
    parameter and replaces its data)."""
    return [*map(id, sources), *map(torch.Tensor.data_ptr, sources),
            *((t.shape, t.stride(), t.dtype) for t in sources[:n_weights])]


def _observation_numpy(actor: GibbsBoltzmannPolicy, tensordict: Any) -> np.ndarray | None:
    """The policy's observation as float32 ``[B, d_s]`` NumPy (a view for one entry), or None
    where the torch reading must read it (an entry missing, off the CPU, not float32, ...)."""
    rows = tensordict.batch_size.numel()
    if rows == 0:
        return None
    parts = []
    for key in actor.in_keys:
        value = tensordict.get(key, None)
        if value is None or value.dtype != torch.float32 or not value.is_cpu \
                or value.requires_grad:
            return None
        parts.append(value.numpy().reshape(rows, -1))
    obs = parts[0] if len(parts) == 1 else np.concatenate(parts, axis=1)
    # a contiguous array, as the kernels are compiled for (a strided one would compile anew)
    return np.ascontiguousarray(obs) if obs.shape[1] == actor.state_coding.in_dim else None


def _ngac_lambda_serves(backend: NumbaBackend, loss: Any) -> bool:
    """Whether ``backend``'s compiled update serves ``loss`` (an ``NGACLambdaLoss``): its
    tensors and the policy's ``theta`` contiguous CPU tensors, no gradient to track."""
    own, buffers = loss.__dict__["_parameters"], loss.__dict__["_buffers"]
    theta = loss.actor_network.__dict__["_parameters"]["theta"]
    tensors = (theta, own["critic_weights"], own["advantage_weights"], buffers["critic_trace"],
               buffers["advantage_trace"])  # the other buffers move with them
    return backend._no_grad(theta) and all(
        t.is_contiguous() and t.device.type == "cpu" for t in tensors)


def _ngac_lambda_settings(loss: Any, alpha_p: float) -> tuple:
    """The compiled update's settings, in its order: ``settings, horizon, normalize_reward,
    true_online`` (read from ``loss`` on every call: a setting changed between steps applies
    from the next update, as step by step)."""
    target = -1.0 if loss.target_entropy is None else loss.target_entropy
    settings = np.array([
        loss.gamma, loss.gamma * loss.lmbda, loss.alpha, alpha_p, loss.entropy_rate, target,
        loss._log_cells, loss._rho, loss._g_scale, loss._online_step,
        loss.average_reward_step, loss.entropy_anneal, *loss._beta_range, loss._entropy_floor])
    return settings, loss.trace_horizon, loss.normalize_reward, loss.true_online


def _numpy(x: torch.Tensor) -> np.ndarray:
    """``x`` as NumPy, bfloat16 and float16 (which NumPy or numba lack) widened to float32
    (exact: the same values compare equal)."""
    return (x.float() if x.dtype in (torch.bfloat16, torch.float16) else x).numpy()


# NGACLambdaLoss's weights, traces and statistics, in the compiled update's order
_NGAC_LAMBDA_STATE = ("critic_weights", "advantage_weights", "critic_trace", "advantage_trace",
                      "trace_age", "reward_stats", "collision", "inverse_temperature",
                      "average_reward", "previous_value", "updates")
_INSTANCES: dict[str, TorchBackend] = {"torch": TorchBackend(), "numba": NumbaBackend()}


def get_backend(name: str | TorchBackend = "auto") -> TorchBackend:
    """The backend called ``name`` (``"auto"``: numba where it imports, else torch), or
    ``name`` itself when it is a backend already.

    Args:
        name: ``"auto"``, ``"numba"`` or ``"torch"``, or a backend. Defaults to ``"auto"``.

    Returns:
        The process's shared instance of that backend.

    Raises:
        ValueError: on an unknown name, or ``"numba"`` without the numba package.
    """
    if isinstance(name, TorchBackend):
        return name
    if name not in BACKENDS:
        raise ValueError(f"unknown backend {name!r}; choose one of {BACKENDS}")
    if name == "numba" and not _kernels.AVAILABLE:
        raise ValueError("backend='numba' needs the numba package")
    if name == "auto":
        name = "numba" if _kernels.AVAILABLE else "torch"
    return _INSTANCES[name]
