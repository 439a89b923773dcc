"""Boltzmann policies over a regular action grid, sampled by Gibbs sampling (Sec. 4, Eq. 4/8/9).

:class:`GibbsBoltzmannPolicy` is the actor of the natural-gradient actor-critic: ``π(a|s) ∝
exp Θ(s, a)`` with Θ of Eq. 8. :class:`QBoltzmannPolicy` is the Q-learning baseline's actor:
``P(a) ∝ exp((Q(s, a) - offset(s)) / (T · width(s)))`` (Eq. 10) with ``Q`` of the same form.
"""

from __future__ import annotations

import math
import numbers
from collections.abc import Mapping, Sequence
from typing import TYPE_CHECKING, Any

import numpy as np
import torch
from tensordict import TensorDictBase
from tensordict.nn import InteractionType, TensorDictModuleBase, interaction_type
from tensordict.utils import NestedKey
from torch import nn
from torchrl.data import Bounded, Composite, MultiCategorical, TensorSpec

from rrcc_torch._rng import OwnGenerator

if TYPE_CHECKING:
    from torchrl.envs import EnvBase
from rrcc_torch.backend import TorchBackend, _numpy, get_backend
from rrcc_torch.checks import (
    as_cells,
    as_flag,
    as_float_input,
    as_int,
    as_real,
    as_repeats,
    as_seed,
)
from rrcc_torch.coding import RectangularCoarseCoding
from rrcc_torch.gibbs import GibbsSampler
from rrcc_torch.specs import (
    BOOKKEEPING_KEYS,
    bounds_from_spec,
    element_values,
    estimate_bounds,
    given_bounds,
)

__all__ = ["BOOKKEEPING_KEYS", "GibbsBoltzmannPolicy", "QBoltzmannPolicy", "bounds_from_spec"]

def _infinite_axes(spec: Any) -> str:
    """``" (axes [i, ...] unbounded)"`` for a ``Bounded`` spec with infinite bounds, else
    ``""``."""
    if not isinstance(spec, Bounded):
        return ""
    d = spec.shape[-1]
    finite = torch.isfinite(spec.space.low) & torch.isfinite(spec.space.high)
    axes = (~finite.reshape(-1, d)).any(0).nonzero().flatten().tolist()
    return f" (axes {axes} unbounded)" if axes else ""


SAMPLERS = ("gibbs", "exact")
REPEAT_OF = ("coding", "observation")  # what uniform_on_repeat compares between samples


class GibbsBoltzmannPolicy(OwnGenerator, TensorDictModuleBase):
    """Boltzmann policy over a regular action grid, sampled by Gibbs sampling (Sec. 4.2).

    ``π(a|s) ∝ exp Θ(s, a)`` (Eq. 4) with ``Θ(s, a) = 1/(T_s T_a) Σ_jk F_j(s) G_k(a) θ_jk``
    (Eq. 8), ``F``/``G`` the complemented state/action codings (Eq. 6/7) and ``θ`` the dense
    ``[2T_s, 2T_a]`` parameter ``theta``. The action grid has ``cells`` cells per axis; the action
    written is the chosen cell's centre inside the action bounds (D8).

    Sampling never enumerates the joint grid (D6): ``sweeps`` systematic Gibbs scans of Eq. 9
    from a uniformly random cell (or from the previous action with ``warm_start=True``).
    Under ``ExplorationType.RANDOM`` (the default) the policy samples; under ``DETERMINISTIC``,
    ``MODE``, ``MEAN`` or ``MEDIAN`` it returns the maximiser of Θ: exact (by enumerating the
    grid) on grids of at most ``exact_mode_cells`` cells (default 4096), else the best
    coordinate-ascent maximiser from ``mode_starts`` fixed starts, which can stop at a local
    maximum. ``sampler="exact"`` samples the flat Eq. 4 distribution instead, for grids of
    up to ``max_exact_cells`` cells.

    It reads the ``in_keys`` (concatenated along the last dimension, in order) and writes
    ``out_keys``: the action, the per-axis cell indices (``"action_cells"``, long ``[*B, D]``)
    and, under ``feature_keys``, the active features of Eq. 6/7 that it coded
    (``"state_features"``, long ``[*B, T_s]``, and ``"action_features"``, long ``[*B, T_a]``:
    feature ``j`` where rectangle ``j`` contains the input, else its complement ``T + j``). The
    losses read those instead of coding the state and the action again.
    Batched observations ``[*B, d]`` run independent chains; an empty batch writes empty
    outputs.

    The policy draws from its own ``generator`` (seeded by ``seed``, saved by the trainers'
    checkpoints), not from torch's global one. It can be sent to other processes (TorchRL's
    ``MultiSyncCollector`` and friends, spawned or forked): in a process other than the one
    that built it, it seeds ``generator`` from torch's global generator before each call, so
    its draws there follow torch's global RNG as TorchRL's own policies' do:
    ``collector.set_seed(...)`` gives the workers different streams, the same ones on a rerun
    (forked workers that are never seeded share torch's global state, and so draw alike, as
    theirs do). A whole pickled policy loaded in a new process does the same.
    ``manual_seed(s)`` seeds the draws and makes the current process the policy's home, where
    torch's global RNG plays no part (seeding ``generator`` itself there is overridden at the
    next call).
    ``state_dict`` carries no generator state (the trainers' checkpoints save it themselves).

    Args:
        state_coding: ``F``, the complemented (``complement=True``) coding of the observation
            (Eq. 6); its input dimension is the length ``d_s`` of the concatenated ``in_keys``.
        action_coding: ``G``, the complemented coding of the action (Eq. 7); its box is the
            action box and its ``cells`` the action grid (``D`` axes).
        in_keys: the observation entries, concatenated along the last dimension in this order
            (a single key may be given as a string). Defaults to ``("observation",)``.
        out_keys: two keys: where the action and the action cells are written. Defaults to
            ``("action", "action_cells")``. The module's ``out_keys`` attribute lists these
            two and the ``feature_keys``.
        feature_keys: two keys: where the active state and action features are written.
            Defaults to ``("state_features", "action_features")``.
        sweeps: Gibbs scans per action (an int >= 1). Defaults to ``None``: ``5 D``
            (Sec. 5.1).
        sampler: ``"gibbs"`` (Gibbs scans of Eq. 9) or ``"exact"`` (the flat Eq. 4
            distribution and the exact mode, for grids of at most the sampler's
            ``max_exact_cells``, 100 000, cells). Defaults to ``"gibbs"``.
        warm_start: start each Gibbs chain from the cells it last sampled (if the batch shape
            has not changed since) instead of a uniformly random cell. Defaults to ``False``.
        mode_starts: the number of fixed starts of the coordinate-ascent mode (an int >= 1),
            drawn uniformly from ``generator`` at construction and kept in the
            ``mode_starts`` buffer (``[mode_starts, D]`` long). Defaults to ``20``.
        exact_mode_cells: the largest grid (an int >= 0) on which the mode is found exactly,
            by enumeration. Defaults to ``4096``.
        theta_init: the initial value of every entry of ``theta`` (finite). Defaults to
            ``0.0``.
        normalize_state: sum Eq. 8 over the ``n(s)`` rectangles containing the state only
            (``theta``'s complement rows are not read) and divide by ``n(s) T_a`` (``n(s)`` at
            least 1) instead of ``T_s T_a``: each state's energy is then a mean over its own
            rectangles, whatever their number (what :class:`~rrcc_torch.NGACLambdaLoss`
            learns). Defaults to ``False`` (Eq. 8).
        epsilon: ``ε``, the probability that a sampled action is a uniformly random cell
            instead of the Boltzmann policy's draw, in ``[0, 1]`` (an escape from states where
            the policy's likely actions all lead to the same outcome); greedy actions and the
            draws a loss makes of the policy itself are never mixed. Defaults to ``0.0``.
        uniform_on_repeat: ``k``, an int >= 0: a sampled action is also a uniformly random
            cell once the state of that batch row has had the same coding for ``k`` samples
            in a row after the first (``k`` steps that changed nothing the policy can see);
            ``0``: never. ``True``/``False`` read as 1/0. Defaults to ``0``.
        repeat_of: what must repeat for ``uniform_on_repeat``: ``"coding"``, the state's
            active features, or ``"observation"``, the flat observation itself, exactly (a
            step after which nothing at all moved; :meth:`choose` then needs ``obs``).
            Defaults to ``"coding"``.
        noise_hold: ``k``, an int >= 1: the random numbers of a sampled action's Gibbs
            draw (its start cells and the Gumbel noise of its scans) are drawn anew every
            ``k``-th sample and held for the ``k - 1`` samples after it, as long as the batch
            size stays the same. Each sample is still a draw of the Boltzmann policy, but
            consecutive ones are correlated: where the policy changes little from one state
            to the next, so does the action (temporally correlated exploration, as SB3's
            ``sde_sample_freq``). Greedy actions, the draws a loss makes of the policy itself
            and the uniform cells of ``epsilon`` and ``uniform_on_repeat`` are never held.
            ``1``: every sample draws anew. Above 1 it needs ``sampler="gibbs"`` and
            ``warm_start=False`` (checked here and again at each sample). Defaults to ``1``.
        seed: seed of the policy's own ``generator`` (an int in ``[0, 2**64 - 1]``); ``None``
            draws one from torch's global generator. Defaults to ``None``.
        action_dtype: the floating-point dtype of the action written; ``None``: the action
            coding's (float32 at least). :meth:`from_specs` passes the action spec's.
            Defaults to ``None``.
        backend: where the policy runs, shared with its codings and sampler (``"auto"``,
            ``"numba"``, ``"torch"`` or a backend of :mod:`rrcc_torch.backend`). Defaults to
            ``None``: the action coding's.

    Raises:
        ValueError: if a coding has no complements, on an unknown ``sampler``, ``out_keys``
            or ``feature_keys`` that are not two keys, an ``action_dtype`` that is not a
            floating-point dtype, or an argument out of its range.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Binary, Bounded, Composite
        >>> from rrcc_torch import GibbsBoltzmannPolicy
        >>> obs_spec = Composite(joint_angles=Bounded(-1.0, 1.0, shape=(4,)),
        ...                      touch=Binary(n=2, dtype=torch.float32))
        >>> act_spec = Bounded(-1.0, 1.0, shape=(4,))
        >>> policy = GibbsBoltzmannPolicy.from_specs(obs_spec, act_spec, cells=10, seed=0)
        >>> td = TensorDict({"joint_angles": torch.zeros(3, 4), "touch": torch.ones(3, 2)}, [3])
        >>> policy(td)["action"].shape, td["action_cells"].dtype
        (torch.Size([3, 4]), torch.int64)
    """

    def __init__(
        self,
        state_coding: RectangularCoarseCoding,
        action_coding: RectangularCoarseCoding,
        *,
        in_keys: Sequence[NestedKey] = ("observation",),
        out_keys: Sequence[NestedKey] = ("action", "action_cells"),
        feature_keys: Sequence[NestedKey] = ("state_features", "action_features"),
        sweeps: int | None = None,
        sampler: str = "gibbs",
        warm_start: bool = False,
        mode_starts: int = 20,
        exact_mode_cells: int = 4096,
        theta_init: float = 0.0,
        seed: int | None = None,
        action_dtype: torch.dtype | None = None,
        backend: str | TorchBackend | None = None,
        normalize_state: bool = False,
        epsilon: float = 0.0,
        uniform_on_repeat: int | bool = 0,
        repeat_of: str = "coding",
        noise_hold: int = 1,
    ):
        super().__init__()
        if not (state_coding.complement and action_coding.complement):
            raise ValueError("the policy needs complemented codings (Eq. 6/7): complement=True")
        if sampler not in SAMPLERS:
            raise ValueError(f"unknown sampler {sampler!r}; choose one of {SAMPLERS}")
        if isinstance(out_keys, str) or len(out_keys) != 2:
            raise ValueError(f"out_keys must name the action and the action cells (two keys), "
                             f"got {out_keys!r}")
        if action_dtype is not None and not (isinstance(action_dtype, torch.dtype)
                                             and action_dtype.is_floating_point):
            raise ValueError(f"action_dtype must be None or a floating-point torch dtype (the "
                             f"policy writes cell centres), got {action_dtype!r}")
        self.in_keys = [in_keys] if isinstance(in_keys, str) else list(in_keys)
        if isinstance(feature_keys, str) or len(feature_keys) != 2:
            raise ValueError(f"feature_keys must name the state and the action features (two "
                             f"keys), got {feature_keys!r}")
        self.feature_keys = list(feature_keys)
        self.out_keys = [*out_keys, *self.feature_keys]
        self.action_dtype = action_dtype
        self.state_coding = state_coding
        self.action_coding = action_coding
        self.gibbs = GibbsSampler(action_coding)
        self.use_backend(action_coding.backend if backend is None else backend)
        action_dim = action_coding.in_dim
        self.sweeps = 5 * action_dim if sweeps is None else as_int(sweeps, "sweeps")  # Sec. 5.1
        self.sampler = sampler
        self.warm_start = as_flag(warm_start, "warm_start")
        self.normalize_state = as_flag(normalize_state, "normalize_state")
        self.epsilon = float(as_real(epsilon, "epsilon", at_least=0.0, at_most=1.0))
        self.uniform_on_repeat = as_repeats(uniform_on_repeat)
        if repeat_of not in REPEAT_OF:
            raise ValueError(f"unknown repeat_of {repeat_of!r}; choose one of {REPEAT_OF}")
        self.repeat_of = repeat_of
        self.noise_hold = as_int(noise_hold, "noise_hold")
        self._check_hold()
        # the held draws (u_start, Gumbel noise) and how many samples have used them
        self._held: tuple[torch.Tensor, torch.Tensor, int] | None = None
        # the coded states of the last sample and, per row, how many samples in a row repeated
        self._repeats: tuple[torch.Tensor, torch.Tensor] | None = None
        mode_starts = as_int(mode_starts, "mode_starts")
        self.exact_mode_cells = as_int(exact_mode_cells, "exact_mode_cells", minimum=0)
        n_s, n_a = state_coding.n_features, action_coding.n_features
        self.theta = nn.Parameter(torch.full((2 * n_s, 2 * n_a),
                                             as_real(theta_init, "theta_init")))
        self.init_generator(seed)
        starts = self.gibbs.uniform_cells(mode_starts, self.generator)
        self.register_buffer("mode_starts", starts)
        self._last_cells: torch.Tensor | None = None
        self._last_shape: torch.Size | None = None  # batch shape of the warm-start chains

    # ------------------------------------------------------------------ construction
    @classmethod
    def from_specs(
        cls,
        observation_spec: TensorSpec,
        action_spec: TensorSpec,
        cells: int | Sequence[int] = 100,
        n_state_features: int = 200,
        n_action_features: int = 200,
        sweeps: int | None = None,
        seed: int | None = None,
        *,
        observation_keys: Sequence[NestedKey] | None = None,
        state_cells: int | None = None,
        activation: float = 0.1,
        max_sensitive: int | None = None,
        action_activation: float | None = None,
        action_key: NestedKey = "action",
        backend: str | TorchBackend = "auto",
        observation_bounds: Mapping[NestedKey, tuple[Any, Any]] | None = None,
        action_bounds: tuple[Any, Any] | None = None,
        edges: str = "inside",
        **kwargs,
    ) -> GibbsBoltzmannPolicy:
        """Build the policy from an env's specs.

        ``observation_spec`` may be a ``Composite``: its leaves (or ``observation_keys``) are
        flattened and concatenated in key order (entries under ``"info"`` are skipped),
        ``Bounded`` entries coded on ``state_cells`` cells per dimension (default ``cells``),
        ``Binary`` ones on 2 cells. ``action_spec`` (a floating-point ``Bounded`` spec, or a
        ``Composite`` holding ``action_key``) gives the action box, cut into ``cells`` cells per
        axis; the action is written in its dtype. The specs of a batched env (``ArmBatchEnv``,
        ``SerialEnv``, ...) give the same policy as one env's: the ``Composite``'s shape is the
        batch. ``seed`` fixes both codings and the sampler.

        Args:
            observation_spec: the env's observation spec: a ``Composite`` or a single
                ``Bounded``, ``Binary``, ``Categorical`` or ``MultiCategorical`` spec (see
                :func:`~rrcc_torch.specs.bounds_from_spec`).
            action_spec: the env's action spec: a floating-point ``Bounded`` spec
                ``[*batch, D]``, or a ``Composite`` holding one at ``action_key``.
            cells: the action grid's cells per axis: an int >= 1, or one per action axis; and
                the state coding's (the largest of them) unless ``state_cells`` is given.
                Defaults to ``100``.
            n_state_features: ``T_s``, the number of rectangles of the state coding. Defaults
                to ``200``.
            n_action_features: ``T_a``, the number of rectangles of the action coding.
                Defaults to ``200``.
            sweeps: Gibbs scans per action; ``None``: ``5 D`` (Sec. 5.1). Defaults to
                ``None``.
            seed: an int in ``[0, 2**62]``; the state coding is seeded with ``3 seed``, the
                action coding with ``3 seed + 1`` and the policy's ``generator`` with
                ``3 seed + 2``. ``None`` draws all three from torch's global generator.
                Defaults to ``None``.
            observation_keys: the entries of a ``Composite`` observation spec to read, in this
                order; ``None``: every leaf except those under ``"info"`` and
                :data:`~rrcc_torch.specs.BOOKKEEPING_KEYS`. A spec that is not a
                ``Composite`` is read at ``"observation"``. Defaults to ``None``.
            state_cells: the state coding's cells per dimension of ``Bounded`` entries (an
                int >= 1); ``None``: ``cells`` (its largest entry where it has one per axis).
                Defaults to ``None``.
            activation: the state coding's expected activation (and the action coding's
                unless ``action_activation`` is given), in ``(0, 1)``. Defaults to ``0.1``.
            max_sensitive: the largest number of sensitive dimensions per rectangle of the
                state coding (in ``[1, d_s]``) and of the action coding (capped at ``D``);
                ``None``: ``min(d, 4)`` for each coding. Defaults to ``None``.
            action_activation: the action coding's expected activation, in ``(0, 1)``;
                ``None``: ``activation``. Defaults to ``None``.
            edges: both codings' rectangle placement at the box's edges, ``"inside"`` (the
                paper's) or ``"even"`` (:class:`~rrcc_torch.RectangularCoarseCoding`).
                Defaults to ``"inside"``.
            action_key: the key of the action in a ``Composite`` action spec and in the
                tensordict (``out_keys[0]``). Defaults to ``"action"``.
            backend: where the policy runs (see the class). Defaults to ``"auto"``.
            observation_bounds: ``key -> (low, high)`` for observation entries whose spec
                gives no finite box (``Unbounded``, as on MuJoCo envs), each bound one number
                or one per dimension; values outside are clamped to the boundary cells.
                :meth:`from_env` estimates them from a warm-up. Defaults to ``None``.
            action_bounds: ``(low, high)`` of the action box for an action spec without a
                finite one (or to override it), each one number or one per axis. Defaults to
                ``None``: the spec's.
            **kwargs (Any): further keyword arguments of the constructor (``feature_keys``,
                ``sampler``, ``warm_start``, ``mode_starts``, ``exact_mode_cells``,
                ``theta_init``, ``normalize_state``, ``epsilon``, ``uniform_on_repeat``,
                ``repeat_of``, ``noise_hold``, ``action_dtype``, and a
                subclass's own, such as :class:`QBoltzmannPolicy`'s ``temperature``);
                ``action_dtype`` defaults to the action spec's dtype.

        Returns:
            The policy, an instance of the class this is called on, reading the observation
                keys of ``observation_spec`` and writing ``action_key``, ``"action_cells"``
                and the ``feature_keys``.

        Raises:
            ValueError: if a spec cannot be read (an action spec that is not a floating-point
                ``Bounded`` one ``[*batch, D]``, an observation entry with no bounded box,
                bounds that differ across the batch, ...) or an argument is out of its range.
        """
        cells = as_cells(cells)
        state_cells = None if state_cells is None else as_int(state_cells, "state_cells")
        seed = as_seed(seed)
        batch = observation_spec.shape if isinstance(observation_spec, Composite) else ()
        if isinstance(action_spec, Composite):
            batch, action_spec = action_spec.shape, action_spec[action_key]
        batch = torch.Size(batch)
        if not action_spec.dtype.is_floating_point:
            raise ValueError(f"action_spec must hold floating-point target values (the policy "
                             f"writes cell centres of a continuous action box), got "
                             f"{type(action_spec).__name__} of dtype {action_spec.dtype}: "
                             "discrete actions are not supported")
        if action_bounds is not None:  # the user's box, whatever the spec says
            low, high = given_bounds("action_bounds", action_bounds, action_spec.shape[-1])
            action_spec = Bounded(torch.tensor(low), torch.tensor(high),
                                  shape=action_spec.shape, dtype=action_spec.dtype)
        if not (isinstance(action_spec, Bounded) and bool(
                torch.isfinite(action_spec.space.low).all()
                and torch.isfinite(action_spec.space.high).all())):
            raise ValueError(
                f"action_spec must be Bounded with finite bounds (a box of target values), got "
                f"{type(action_spec).__name__}{_infinite_axes(action_spec)}; pass "
                "action_bounds=(low, high) to give the box"
            )
        shape = action_spec.shape
        if shape[:len(batch)] != batch or len(shape) != len(batch) + 1:
            raise ValueError(
                f"action_spec must hold one vector of target values per element of the batch "
                f"{tuple(batch)} (shape [*batch, d]), got shape {tuple(shape)}")
        if isinstance(cells, tuple) and len(cells) != shape[-1]:
            raise ValueError(f"cells must be one int, or one per action axis ({shape[-1]}), got "
                             f"{len(cells)}: {list(cells)}")
        keys, s_low, s_high, s_cells = bounds_from_spec(
            observation_spec, state_cells or (max(cells) if isinstance(cells, tuple) else cells),
            observation_keys, observation_bounds
        )
        a_low = element_values(action_key, action_spec.space.low, batch, shape[-1]).float()
        a_high = element_values(action_key, action_spec.space.high, batch, shape[-1]).float()
        kwargs.setdefault("action_dtype", action_spec.dtype)

        def sub_seed(offset: int) -> int | None:
            return None if seed is None else seed * 3 + offset

        state_coding = RectangularCoarseCoding(
            s_low, s_high, n_state_features, s_cells, activation, max_sensitive,
            seed=sub_seed(0), backend=backend, edges=edges,
        )
        a_sens = None if max_sensitive is None else min(max_sensitive, a_low.numel())
        action_coding = RectangularCoarseCoding(
            a_low, a_high, n_action_features, cells,
            activation if action_activation is None else action_activation, a_sens,
            seed=sub_seed(1),
            backend=backend, edges=edges,
        )
        return cls(
            state_coding, action_coding, in_keys=keys, out_keys=(action_key, "action_cells"),
            sweeps=sweeps, seed=sub_seed(2), **kwargs,
        )

    @classmethod
    def from_env(cls, env: EnvBase, cells: int | Sequence[int] = 100, seed: int | None = None, *,
                 warmup_steps: int = 1000, margin: float = 0.1,
                 observation_bounds: Mapping[NestedKey, tuple[Any, Any]] | None = None,
                 **kwargs) -> GibbsBoltzmannPolicy:
        """Build the policy for ``env``, estimating the box of every observation entry its
        spec leaves unbounded from a warm-up of random steps (none where the spec bounds
        them all), so that any TorchRL or gymnasium env works with no code of the user's.

        Args:
            env: a TorchRL env (e.g. ``GymEnv("Swimmer-v5")``); the warm-up steps it.
            cells: as :meth:`from_specs`. Defaults to ``100``.
            seed: as :meth:`from_specs`; it also seeds the warm-up's random actions.
                Defaults to ``None``.
            warmup_steps: random decision steps of the warm-up (an int >= 1). Defaults to
                ``1000``.
            margin: each estimated box is widened by this fraction of its range on each side
                (see :func:`~rrcc_torch.specs.estimate_bounds`). Defaults to ``0.1``.
            observation_bounds: bounds given for some entries (they are not estimated).
                Defaults to ``None``.
            **kwargs (Any): further keyword arguments of :meth:`from_specs`.

        Returns:
            The policy, as :meth:`from_specs` builds it from ``env``'s specs and the bounds.

        Raises:
            ValueError: as :meth:`from_specs` and
                :func:`~rrcc_torch.specs.estimate_bounds` (a NaN warm-up observation).

        Example:
            >>> from torchrl.envs import GymEnv
            >>> from rrcc_torch import GibbsBoltzmannPolicy
            >>> env = GymEnv("Swimmer-v5")  # unbounded float64 observations
            >>> policy = GibbsBoltzmannPolicy.from_env(env, cells=10, seed=0,
            ...                                        warmup_steps=200)
            >>> policy(env.reset())["action"].shape
            torch.Size([2])
            >>> env.close()
        """
        given = dict(observation_bounds or {})
        estimated = estimate_bounds(env, warmup_steps, margin, seed=0 if seed is None else seed,
                                    keys=kwargs.get("observation_keys"))
        bounds = {**{k: v for k, v in estimated.items() if k not in given}, **given}
        return cls.from_specs(env.observation_spec, env.action_spec, cells, seed=seed,
                              observation_bounds=bounds or None, **kwargs)

    def use_backend(self, backend: str | TorchBackend) -> GibbsBoltzmannPolicy:
        """Run the policy, its codings and its sampler on ``backend`` (one shared object).

        Args:
            backend: ``"auto"``, ``"numba"`` or ``"torch"``, or a backend of
                :mod:`rrcc_torch.backend`. The actions and updates are the same on both.

        Returns:
            The policy itself.

        Raises:
            ValueError: on an unknown backend, or ``"numba"`` without the numba package.
        """
        self.backend = get_backend(backend)
        for module in (self.state_coding, self.action_coding, self.gibbs):
            module.backend = self.backend
        return self

    # ------------------------------------------------------------------ features
    @property
    def n_state_features(self) -> int:
        """``T_s``, the number of rectangles of the state coding."""
        return self.state_coding.n_features

    @property
    def n_action_features(self) -> int:
        """``T_a``, the number of rectangles of the action coding."""
        return self.action_coding.n_features

    @property
    def action_dim(self) -> int:
        """``D``, the number of action axes."""
        return self.action_coding.in_dim

    @property
    def output_spec(self) -> Composite:
        """The entries :meth:`forward` writes, for one element of the batch: the action (in the
        action box), the cells (``MultiCategorical`` over each axis's cells) and the active
        state and action features (long indices in ``[0, 2T)``).

        A ``Composite`` of shape ``[]``: at ``out_keys[0]`` a ``Bounded`` ``[D]`` of
        ``action_dtype`` (None: the action coding's, float32 at least); at ``out_keys[1]`` a
        ``MultiCategorical`` ``[D]`` long; at ``feature_keys`` ``Bounded`` ``[T_s]`` and
        ``[T_a]`` long.
        """
        coding, n_s, n_a = self.action_coding, self.n_state_features, self.n_action_features
        dtype = self.action_dtype or torch.promote_types(coding.low.dtype, torch.float32)
        spec = Composite()
        spec[self.out_keys[0]] = Bounded(coding.low.to(dtype), coding.high.to(dtype),
                                         shape=(self.action_dim,), dtype=dtype)
        spec[self.out_keys[1]] = MultiCategorical(nvec=coding.cells.tolist(), dtype=torch.long)
        spec[self.feature_keys[0]] = Bounded(0, 2 * n_s - 1, shape=(n_s,), dtype=torch.long)
        spec[self.feature_keys[1]] = Bounded(0, 2 * n_a - 1, shape=(n_a,), dtype=torch.long)
        return spec

    def observation(self, tensordict: TensorDictBase) -> torch.Tensor:
        """The concatenated observation ``[*B, d_s]`` read from the ``in_keys`` (the state
        coding checks it).

        Args:
            tensordict: a tensordict of batch size ``[*B]`` holding the ``in_keys``, each
                ``[*B]`` or ``[*B, ...]`` (flattened past the batch).

        Returns:
            The entries concatenated along the last dimension in ``in_keys`` order,
                ``[*B, d_s]``; entries that are not floating point are cast to float32.

        Raises:
            KeyError: if the tensordict lacks one of the ``in_keys``.
            ValueError: if the entries do not hold ``d_s`` values per element of the batch.
        """
        parts = []
        batch = tensordict.batch_size
        for key in self.in_keys:
            value = tensordict.get(key, None)
            if value is None:
                raise KeyError(f"the policy reads {key!r}, which the tensordict lacks")
            if not value.is_floating_point():
                value = value.float()
            # the dims past the tensordict's batch are the entry's features
            parts.append(value.reshape(*batch, 1) if value.ndim == len(batch)
                         else value.flatten(len(batch)))
        obs = torch.cat(parts, dim=-1) if len(parts) > 1 else parts[0]
        if obs.shape[-1] != self.state_coding.in_dim:
            shapes = ", ".join(f"{key!r}: {tuple(tensordict.get(key).shape)}"
                               for key in self.in_keys)
            raise ValueError(
                f"the observation has {obs.shape[-1]} values per element of the tensordict's "
                f"batch {tuple(batch)} (the tensordict's {shapes}), the policy expects "
                f"{self.state_coding.in_dim}: another env than the policy's, or a batch of "
                "observations in a tensordict without that batch size")
        return obs

    def state_indices(self, tensordict: TensorDictBase) -> torch.Tensor:
        """Active state features of Eq. 6 ``[*B, T_s]`` for the tensordict's observation.

        Args:
            tensordict: a tensordict of batch size ``[*B]`` holding the ``in_keys``.

        Returns:
            The state coding's active feature indices, ``[*B, T_s]`` long, in ``[0, 2T_s)``.
        """
        return self.state_coding(self.observation(tensordict))

    def action_indices(self, cells: torch.Tensor) -> torch.Tensor:
        """Active action features of Eq. 7 ``[*B, T_a]`` for actions given as cells.

        Args:
            cells: actions as integer cells ``[*B, D]`` on the action grid.

        Returns:
            The action coding's active feature indices, ``[*B, T_a]`` long, in ``[0, 2T_a)``.

        Raises:
            ValueError: if ``cells`` are not integer cells ``[*B, D]`` on the grid.
        """
        return self.action_coding.indices_from_cells(cells)

    def state_action_weights(self, state_idx: torch.Tensor) -> torch.Tensor:
        """``u = F(s)ᵀ θ``: ``[*B, 2T_a]``, the sum of θ's rows of the active state features
        (with ``normalize_state``, of the rectangles containing the state only: the complement
        rows are not read).

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.

        Returns:
            ``u``, ``[*B, 2T_a]`` in ``theta``'s dtype, differentiable with respect to
                ``theta``.
        """
        flat = state_idx.reshape(-1, state_idx.shape[-1])
        weights = None
        if self.normalize_state:  # the complements weigh 0
            weights = (flat < self.n_state_features).to(self.theta.dtype)
        u = nn.functional.embedding_bag(flat, self.theta, mode="sum",
                                        per_sample_weights=weights)
        return u.reshape(*state_idx.shape[:-1], -1)

    def theta_value(self, state_idx: torch.Tensor, action_idx: torch.Tensor) -> torch.Tensor:
        """Θ(s, a) of Eq. 8 ``[*B]``, differentiable with respect to ``theta``.

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.
            action_idx: active action features ``[*B, T_a]`` long, in ``[0, 2T_a)``.

        Returns:
            ``Σ θ_jk / (T_s T_a)`` over the active pairs ``(j, k)``, ``[*B]`` in ``theta``'s
                dtype (with ``normalize_state``: over the pairs whose state feature is a
                rectangle containing the state, divided by ``n(s) T_a``).
        """
        return self.backend.theta_value(self, state_idx, action_idx)

    def energy_weights(self, state_idx: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """``(v, c0)`` with ``Θ(s, a) = c0 + Σ_k g_k(a) v_k`` (Eq. 8 with the complements of
        Eq. 7 folded in): ``v [*B, T_a]``, ``c0 [*B]``.

        Args:
            state_idx: active state features ``[*B, T_s]`` long, in ``[0, 2T_s)``.

        Returns:
            v: ``(u_k - u_{T_a+k}) / (T_s T_a)`` with ``u = F(s)ᵀ θ``, ``[*B, T_a]`` in
                ``theta``'s dtype: the weights of the sampler's energy (with
                ``normalize_state``: ``u`` over the rectangles containing the state, divided
                by ``n(s) T_a``; :meth:`state_action_weights`).
            c0: ``Σ_k u_{T_a+k} / (T_s T_a)``, ``[*B]``: Θ of the action inside no rectangle
                (the same divisor).
        """
        return self.backend.energy_weights(self, state_idx)

    def boltzmann_scale(self, v: torch.Tensor, c0: torch.Tensor) -> torch.Tensor:
        """Inverse temperature of each state's Boltzmann distribution ``[B]``: 1 (Eq. 4).

        Args:
            v: the energy weights of :meth:`energy_weights` for flat states, ``[B, T_a]``.
            c0: their constants, ``[B]``.

        Returns:
            Ones, ``[B]`` in ``v``'s dtype.
        """
        return torch.ones(v.shape[0], dtype=v.dtype)

    # ------------------------------------------------------------------ acting
    def select_cells(self, state_idx: torch.Tensor, greedy: bool = False,
                     explore: bool = True) -> torch.Tensor:
        """Choose action cells ``[B, D]`` for flat state features ``[B, T_s]``.

        Runs without autograd. Sampling draws from ``generator`` and, with ``warm_start``,
        keeps the cells as the next call's start.

        Args:
            state_idx: active state features ``[B, T_s]`` long, in ``[0, 2T_s)``.
            greedy: return the maximiser of Θ (exact on grids of at most ``exact_mode_cells``
                cells or with ``sampler="exact"``, else the best coordinate-ascent maximiser
                from the ``mode_starts``) instead of a sample. Defaults to ``False``.
            explore: a behaviour sample, whose draws ``noise_hold`` may hold; ``False``: a
                draw of its own. Defaults to ``True``.

        Returns:
            The chosen cells, ``[B, D]`` long.
        """
        with torch.no_grad():
            v, c0 = self.energy_weights(state_idx)
            batch = v.shape[0]
            if greedy:
                grid = math.prod(self.action_coding.cells.tolist())  # Python ints: no wrap
                if self.sampler == "exact" or grid <= self.exact_mode_cells:
                    return self.gibbs.exact_mode(v)
                starts = self.mode_starts.expand(batch, -1, -1)
                return self.gibbs.ascend(v, starts)[0]
            scale = self.boltzmann_scale(v, c0)
            if explore:  # the fused paths act only where a hold is allowed
                self._check_hold()
            if self.sampler == "exact":
                return self.gibbs.exact_sample(v, scale, self.generator)
            start, noise = None, None
            if self.warm_start and self._last_cells is not None and \
                    self._last_cells.shape[0] == batch:
                start = self._last_cells
            if self.noise_hold > 1:  # the draws gibbs.sample would make, maybe held
                u_start, noise = self.gibbs_draws(batch, explore)
                start = self.gibbs.backend.uniform_cells(self.gibbs, u_start)
            held = () if noise is None else (noise,)  # the sampler's own call without a hold
            cells = self.gibbs.sample(v, scale, self.sweeps, start, self.generator, *held)
            self._last_cells = cells
            return cells

    def _fused(self, greedy: bool) -> bool:
        """Whether one backend call can act (``backend.act``): a Gibbs sample from a uniform
        start, where the backend fuses the steps, by this library's own classes (a subclass
        may override any step, so it acts step by step)."""
        return (not greedy and self.sampler == "gibbs" and not self.warm_start
                and type(self) in _FUSED and self.backend.fuses(self))

    def check_theta(self) -> None:
        """Raise ``ValueError`` unless ``theta`` is ``[2T_s, 2T_a]`` (compiled code indexes it).

        Raises:
            ValueError: if ``theta`` has another shape (e.g. after a bad ``load_state_dict``).
        """
        shape = (2 * self.n_state_features, 2 * self.n_action_features)
        if tuple(self.theta.shape) != shape:
            raise ValueError(f"theta must have shape {list(shape)} (2 T_s, 2 T_a), got "
                             f"{list(self.theta.shape)}")

    def _width_draws(self, batch: int) -> tuple[torch.Tensor, float, float]:
        """The uniforms, temperature and floor of Eq. 10's width for ``backend.act``: none
        here (inverse temperature 1)."""
        return torch.empty(0, self.action_dim), 1.0, 0.0

    def _act(self, obs: torch.Tensor | None, state_idx: torch.Tensor | None = None,
             explore: bool = True
             ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """Cells and actions ``[B, D]`` and the active state and action features
        (``[B, T_s]``, ``[B, T_a]``) for flat observations ``[B, d_s]`` (or the coded states
        ``state_idx``) in one compiled call;
        the same random draws, in the same order, and the same numbers as ``select_cells``."""
        if state_idx is None:
            # checked before any draw, as the step-by-step path rejects it before sampling; a
            # finite float64 beyond float32's range is clamped (as the coding clamps it), not inf
            if obs.dtype == torch.float64:
                big = torch.finfo(torch.float32).max
                obs = torch.where(torch.isfinite(obs), obs.clamp(-big, big), obs)
            obs = as_float_input(obs.to(torch.float32), self.state_coding.in_dim).contiguous()
            batch = obs.shape[0]
        else:
            batch = state_idx.shape[0]
        out = self.backend.act(self, obs, self._draws(batch, explore), state_idx)
        self._last_cells = out[0]
        return out

    def _draws(self, batch: int, explore: bool = True) -> dict[str, Any]:
        """The random draws of ``batch`` fused actions (``backend.act``), in the order and
        shapes the step-by-step path draws them (``explore``: a behaviour sample, whose Gibbs
        draws ``noise_hold`` may hold)."""
        u_width, temperature, min_width = self._width_draws(batch)  # as boltzmann_scale draws
        u_start, noise = self.gibbs_draws(batch, explore)
        return {"u_width": u_width, "temperature": temperature, "min_width": min_width,
                "u_start": u_start, "noise": noise}

    def gibbs_draws(self, batch: int, explore: bool = True) -> tuple[torch.Tensor, torch.Tensor]:
        """The random numbers of one Gibbs draw of ``batch`` actions: the start's uniforms
        ``[B, D]`` (as :meth:`GibbsSampler.uniform_cells` draws them), then the scans' Gumbel
        noise ``[sweeps, D, B, max cells]`` (as :meth:`GibbsSampler.gumbel_noise`), from
        ``generator``; with ``noise_hold`` k > 1 and ``explore``, those of the sample that
        began the hold, for k samples in a row of the same ``batch``.

        Args:
            batch: the number of chains (an int >= 0).
            explore: a behaviour sample (``noise_hold`` applies); ``False``: drawn anew and
                the hold left as it is. Defaults to ``True``.

        Returns:
            ``(u_start, noise)``, float32; held tensors are the same objects each time (not
                to be written to).
        """
        hold = explore and self.noise_hold > 1
        held = self._held
        if hold and held is not None and held[0].shape[0] == batch and \
                held[1].shape[0] == self.sweeps and held[2] < self.noise_hold:
            self._held = (held[0], held[1], held[2] + 1)
            return held[0], held[1]
        u_start = torch.rand(batch, self.action_dim, generator=self.generator)  # uniform_cells
        noise = self.gibbs.gumbel_noise(self.sweeps, batch, self.generator)  # as _scan draws
        if hold:
            self._held = (u_start, noise, 1)
        return u_start, noise

    def _check_hold(self) -> None:
        """``ValueError`` unless ``noise_hold`` is 1 or the draws it holds are those of a Gibbs
        chain from a uniform start (``sampler="gibbs"``, ``warm_start=False``), as set now."""
        if self.noise_hold > 1 and (self.warm_start or self.sampler != "gibbs"):
            raise ValueError("noise_hold > 1 holds the draws of a Gibbs chain from a uniform "
                             "start: it needs sampler='gibbs' and warm_start=False")

    @property
    def held(self) -> dict[str, Any] | None:
        """What ``noise_hold`` keeps between samples: the held draws (``"u_start"``,
        ``"noise"``) and how many samples have used them (``"used"``); ``None`` before the
        first behaviour sample (and with ``noise_hold`` 1). A checkpoint saves it so that a
        resumed run samples as the uninterrupted one; assign ``None`` to start a new hold."""
        if self._held is None:
            return None
        return {"u_start": self._held[0].clone(), "noise": self._held[1].clone(),
                "used": self._held[2]}

    @held.setter
    def held(self, value: dict[str, Any] | None) -> None:
        if value is None:
            self._held = None
            return
        u_start, noise, used = (value.get(key) if isinstance(value, Mapping) else None
                                for key in ("u_start", "noise", "used"))
        dim, max_cells = self.action_dim, self.gibbs.outside_table.shape[1]
        if not (isinstance(u_start, torch.Tensor) and isinstance(noise, torch.Tensor)
                and isinstance(used, numbers.Integral) and not isinstance(used, bool)
                and 1 <= used <= self.noise_hold
                and u_start.dim() == 2 and u_start.shape[1] == dim
                and tuple(noise.shape) == self.gibbs.noise_shape(self.sweeps, u_start.shape[0])
                and u_start.dtype == noise.dtype == torch.float32
                and bool(((u_start >= 0) & (u_start < 1)).all())
                and bool(torch.isfinite(noise).all())):
            raise ValueError(f"held must be None or a dict of a 'u_start' [B, {dim}] in "
                             f"[0, 1), a finite 'noise' [{self.sweeps}, {dim}, B, {max_cells}] "
                             f"(both float32) and 'used', an int in [1, {self.noise_hold}] "
                             f"(noise_hold), got {value!r}")
        self._held = (u_start.clone(), noise.clone(), int(used))

    def choose(self, obs: torch.Tensor | None = None, state_idx: torch.Tensor | None = None,
               greedy: bool = False, explore: bool = True
               ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        """:meth:`forward` on flat tensors, without a tensordict: what a training loop calls.

        Args:
            obs: flat observations ``[B, d_s]`` (the ``in_keys`` concatenated), or None when
                ``state_idx`` is given.
            state_idx: the states already coded, ``[B, T_s]`` long in ``[0, 2T_s)`` (as the
                state coding writes them), or None to code ``obs``; given both, ``obs`` is
                read only where ``needs_observation``. Defaults to ``None``.
            greedy: return the maximiser of Θ instead of a sample. Defaults to ``False``.
            explore: mix in the uniformly random cells of ``epsilon`` and
                ``uniform_on_repeat`` and use the draws ``noise_hold`` holds (the behaviour
                policy); ``False``: a draw of the Boltzmann policy itself, drawn anew, the
                hold left as it is. Defaults to ``True``.

        Returns:
            ``(cells, action, state_idx, action_idx)``: the chosen cells ``[B, D]`` long,
                their centres ``[B, D]`` (of ``action_dtype``; None: the action coding's,
                float32 at least), the active state features ``[B, T_s]`` and action features
                ``[B, T_a]``, long.

        Raises:
            ValueError: if ``obs`` has the wrong number of values or holds NaN or inf, if
                neither ``obs`` nor ``state_idx`` is given, or if a sample that compares
                observations (``needs_observation``) is given no ``obs``.

        Example:
            >>> import torch
            >>> from torchrl.data import Bounded
            >>> from rrcc_torch import GibbsBoltzmannPolicy
            >>> policy = GibbsBoltzmannPolicy.from_specs(
            ...     Bounded(0.0, 1.0, shape=(3,)), Bounded(-1.0, 1.0, shape=(2,)), cells=10,
            ...     seed=0)
            >>> cells, action, s_idx, a_idx = policy.choose(torch.rand(5, 3))
            >>> cells.shape, s_idx.shape, a_idx.shape
            (torch.Size([5, 2]), torch.Size([5, 200]), torch.Size([5, 200]))
        """
        if obs is None and state_idx is None:
            raise ValueError("choose needs the observations (obs) or the coded states "
                             "(state_idx)")
        if explore and not greedy and self.needs_observation:
            if obs is None:
                raise ValueError("uniform_on_repeat with repeat_of='observation' compares the "
                                 "observations: pass obs to choose (with state_idx if coded)")
            obs = as_float_input(obs, self.state_coding.in_dim, "obs")
            if state_idx is not None and obs.shape[:-1] != state_idx.shape[:-1]:
                raise ValueError(f"obs has {tuple(obs.shape[:-1])} rows and state_idx "
                                 f"{tuple(state_idx.shape[:-1])}: one observation per coded "
                                 "state")
        self.follow_global_rng_away_from_home()
        return self._choose(obs, state_idx, greedy, explore)

    def _choose(self, obs: torch.Tensor | None, state_idx: torch.Tensor | None, greedy: bool,
                explore: bool = True
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
        if self._fused(greedy):
            cells, action, state_idx, action_idx = self._act(obs, state_idx, explore)
        else:
            if state_idx is None:
                state_idx = self.state_coding(obs)
            own = {} if explore or self.noise_hold == 1 else {"explore": False}  # else as before
            cells = self.select_cells(state_idx, greedy=greedy, **own)
            action = self.action_coding.cell_centres(cells, check=False)
            action_idx = self.action_coding.indices_from_cells(cells, check=False)
        if explore and not greedy and self.mixes_uniform:
            cells, action, action_idx = self._mix_uniform(cells, action, action_idx,
                                                          state_idx, obs)
        if self.action_dtype is not None and action.dtype != self.action_dtype:
            action = action.to(self.action_dtype)
        return cells, action, state_idx, action_idx

    @property
    def mixes_uniform(self) -> bool:
        """Whether sampled actions may be uniformly random cells (``epsilon > 0`` or
        ``uniform_on_repeat``), so that the samples are not the Boltzmann policy's alone."""
        return self.epsilon > 0.0 or self.uniform_on_repeat > 0

    @property
    def needs_observation(self) -> bool:
        """Whether a sample compares the raw observations (``uniform_on_repeat`` with
        ``repeat_of="observation"``), so that :meth:`choose` needs ``obs`` even with the states
        already coded."""
        return self.uniform_on_repeat > 0 and self.repeat_of == "observation"

    @property
    def repeats(self) -> dict[str, torch.Tensor] | None:
        """What ``uniform_on_repeat`` remembers between samples: the last sample's coded
        states (``"state"``, ``[B, T_s]``; with ``repeat_of="observation"`` its observations
        ``[B, d_s]``) and, per row, how many samples in a row repeated them (``"run"``,
        ``[B]``); ``None`` before the first sample. A checkpoint saves it so
        that a resumed run samples as the uninterrupted one; assign ``None`` to forget it."""
        if self._repeats is None:
            return None
        return {"state": self._repeats[0].clone(), "run": self._repeats[1].clone()}

    @repeats.setter
    def repeats(self, value: dict[str, torch.Tensor] | None) -> None:
        if value is None:
            self._repeats = None
            return
        state, run = (value.get(key) if isinstance(value, Mapping) else None
                      for key in ("state", "run"))
        width = (self.state_coding.n_features if self.repeat_of == "coding"
                 else self.state_coding.in_dim)
        if not (isinstance(state, torch.Tensor) and isinstance(run, torch.Tensor)
                and state.dim() == 2 and state.shape[1] == width
                and run.shape == state.shape[:1] and not run.is_floating_point()
                and bool((run >= 0).all())):
            raise ValueError(f"repeats must be None or a dict of a 'state' [B, {width}] and "
                             f"a 'run' [B] of counts >= 0 (repeat_of={self.repeat_of!r}), "
                             f"got {value!r}")
        self._repeats = (state.clone(), run.long().clone())

    def _mix_uniform(self, cells: torch.Tensor, action: torch.Tensor, action_idx: torch.Tensor,
                     state_idx: torch.Tensor, obs: torch.Tensor | None
                     ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
        """Each row's cells replaced by a uniformly random cell with probability ``epsilon``,
        or (``uniform_on_repeat`` = k) where its state (its coding or its observation, as
        ``repeat_of`` says) has repeated the last sample's k times in a row; both draws are
        made for every row (``[B]`` then ``[B, D]`` uniforms), so the generator moves by the
        same amount whatever is picked."""
        batch = cells.shape[0]  # the bookkeeping in NumPy: a few µs instead of torch ops
        pick = (torch.rand(batch, generator=self.generator) < self.epsilon).numpy()
        if self.uniform_on_repeat:
            seen = (state_idx if self.repeat_of == "coding" else obs).detach()
            run = np.zeros(batch, dtype=np.int64)
            if self._repeats is not None and self._repeats[0].shape == seen.shape:
                last, last_run = self._repeats
                run = np.where((_numpy(last) == _numpy(seen)).all(-1),
                               last_run.numpy() + 1, run)
            self._repeats = (seen.clone(), torch.from_numpy(run))
            pick |= run >= self.uniform_on_repeat
        u = torch.rand(batch, self.action_dim, generator=self.generator)  # drawn every time
        if not pick.any():
            return cells, action, action_idx
        uniform = self.gibbs.backend.uniform_cells(self.gibbs, u)  # as gibbs.uniform_cells
        pick = torch.from_numpy(pick)[:, None]
        coding = self.action_coding
        cells = torch.where(pick, uniform, cells)
        action = torch.where(pick, coding.cell_centres(cells, check=False).to(action.dtype),
                             action)
        action_idx = torch.where(pick, coding.indices_from_cells(cells, check=False),
                                 action_idx)
        return cells, action, action_idx

    # ------------------------------------------------------------------ forward
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        """Code the observation, choose the action and write it with its cells and features.

        Samples under ``ExplorationType.RANDOM`` or when no exploration type is set; under any
        other it writes the maximiser of Θ (see the class docstring).

        Args:
            tensordict: a tensordict of batch size ``[*B]`` holding the ``in_keys`` (see
                :meth:`observation`).

        Returns:
            ``tensordict`` itself, with the ``out_keys`` written:

                * ``out_keys[0]`` (``"action"``): the chosen cells' centres in the action box,
                  ``[*B, D]`` of ``action_dtype`` (None: the action coding's, float32 at
                  least);
                * ``out_keys[1]`` (``"action_cells"``): the per-axis cell indices,
                  ``[*B, D]`` long;
                * ``feature_keys[0]`` (``"state_features"``): the active state features of
                  Eq. 6, ``[*B, T_s]`` long, in ``[0, 2T_s)``;
                * ``feature_keys[1]`` (``"action_features"``): the active action features of
                  Eq. 7, ``[*B, T_a]`` long, in ``[0, 2T_a)``.

        Raises:
            KeyError: if the tensordict lacks one of the ``in_keys``.
            ValueError: if the observation has the wrong number of values or holds NaN or
                inf.
        """
        self.follow_global_rng_away_from_home()
        obs = self.observation(tensordict)
        batch_shape = obs.shape[:-1]
        dim = self.action_dim
        if batch_shape.numel() == 0:  # nothing to act on: empty outputs of the right shapes
            dtype = self.action_dtype or torch.promote_types(self.action_coding.low.dtype,
                                                             torch.float32)
            tensordict.set(self.out_keys[0], torch.empty(*batch_shape, dim, dtype=dtype))
            tensordict.set(self.out_keys[1], torch.empty(*batch_shape, dim, dtype=torch.long))
            for key, n in zip(self.feature_keys, (self.n_state_features,
                                                  self.n_action_features), strict=True):
                tensordict.set(key, torch.empty(*batch_shape, n, dtype=torch.long))
            return tensordict
        if batch_shape != self._last_shape:  # warm starts only continue the same chains
            self._last_cells, self._last_shape = None, batch_shape
        mode = interaction_type()
        greedy = mode is not None and mode != InteractionType.RANDOM
        cells, action, state_idx, action_idx = self._choose(obs.reshape(-1, obs.shape[-1]),
                                                            None, greedy)
        tensordict.set(self.out_keys[0], action.reshape(*batch_shape, dim))
        tensordict.set(self.out_keys[1], cells.reshape(*batch_shape, dim))
        # the features the losses read instead of coding the state and action again
        tensordict.set(self.feature_keys[0], state_idx.reshape(*batch_shape, -1))
        tensordict.set(self.feature_keys[1], action_idx.reshape(*batch_shape, -1))
        return tensordict


class QBoltzmannPolicy(GibbsBoltzmannPolicy):
    """The Q-learning baseline's actor: Boltzmann exploration with offset/width (Eq. 10).

    ``Q(s, a)`` has the form of Eq. 8 over the same codings, with ``theta`` as its weights
    (initialised so that ``Q = q_init`` everywhere). ``P(a) ∝ exp((Q(s, a) - offset(s)) /
    (T · width(s)))`` where offset and width are the mean and standard deviation of ``Q(s, ·)``
    over ``n_width_actions`` uniformly drawn actions (D7); ``width`` is floored at
    ``min_width``. Sampling uses the same Gibbs sampler (the offset cancels in Eq. 9).

    Args:
        state_coding: the complemented state coding, as for :class:`GibbsBoltzmannPolicy`.
        action_coding: the complemented action coding, as for :class:`GibbsBoltzmannPolicy`.
        temperature: ``T`` of Eq. 10 (a number > 0). Defaults to ``0.4``.
        n_width_actions: the number of uniformly drawn actions per state over which the
            offset and width are taken (an int >= 1). Defaults to ``20``.
        min_width: the floor of ``width(s)`` (a number > 0). Defaults to ``1e-3``.
        q_init: the initial ``Q(s, a)`` everywhere: every entry of ``theta``, unless
            ``theta_init`` is given (finite). Defaults to ``20.0``.
        **kwargs (Any): the other keyword arguments of :class:`GibbsBoltzmannPolicy`
            (``in_keys``, ``out_keys``, ``feature_keys``, ``sweeps``, ``sampler``,
            ``warm_start``, ``mode_starts``, ``exact_mode_cells``, ``theta_init``, ``seed``,
            ``action_dtype``, ``backend``, ``normalize_state``, ``epsilon``,
            ``uniform_on_repeat``, ``repeat_of``, ``noise_hold``).

    Raises:
        ValueError: on an argument out of its range, or as :class:`GibbsBoltzmannPolicy`
            raises.

    Example:
        >>> import torch
        >>> from tensordict import TensorDict
        >>> from torchrl.data import Bounded
        >>> from rrcc_torch import QBoltzmannPolicy
        >>> spec = Bounded(0.0, 1.0, shape=(3,))
        >>> policy = QBoltzmannPolicy.from_specs(spec, Bounded(-1.0, 1.0, shape=(2,)), cells=10,
        ...                                      seed=0)
        >>> policy(TensorDict({"observation": torch.rand(3)}, []))["action_cells"].shape
        torch.Size([2])
    """

    def __init__(
        self,
        state_coding: RectangularCoarseCoding,
        action_coding: RectangularCoarseCoding,
        *,
        temperature: float = 0.4,
        n_width_actions: int = 20,
        min_width: float = 1e-3,
        q_init: float = 20.0,
        **kwargs,
    ):
        kwargs.setdefault("theta_init", as_real(q_init, "q_init"))
        super().__init__(state_coding, action_coding, **kwargs)
        self.temperature = as_real(temperature, "temperature", above=0.0)
        self.n_width_actions = as_int(n_width_actions, "n_width_actions")
        self.min_width = as_real(min_width, "min_width", above=0.0)

    def offset_width(self, v: torch.Tensor, c0: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Mean and standard deviation of Q over uniformly drawn actions, ``[B]`` each.

        Draws ``n_width_actions`` uniform cells per state from ``generator``.

        Args:
            v: the energy weights of :meth:`energy_weights` for flat states, ``[B, T_a]``.
            c0: their constants, ``[B]``.

        Returns:
            offset: the mean of ``Q(s, ·)`` over the drawn actions, ``[B]`` in ``v``'s dtype.
            width: their standard deviation (population, not floored), ``[B]``.
        """
        batch = v.shape[0]
        cells = self.gibbs.uniform_cells(batch * self.n_width_actions, self.generator)
        cells = cells.reshape(batch, self.n_width_actions, -1)
        return self.backend.spread(self, v, c0, cells)

    def boltzmann_scale(self, v: torch.Tensor, c0: torch.Tensor) -> torch.Tensor:
        """``1 / (T · width(s))`` of Eq. 10.

        Args:
            v: the energy weights of :meth:`energy_weights` for flat states, ``[B, T_a]``.
            c0: their constants, ``[B]``.

        Returns:
            ``1 / (temperature · max(width, min_width))``, ``[B]`` in ``v``'s dtype, with
                ``width`` from :meth:`offset_width` (a fresh draw of actions).
        """
        _, width = self.offset_width(v, c0)
        return 1.0 / (self.temperature * width.clamp_min(self.min_width))

    def _width_draws(self, batch: int) -> tuple[torch.Tensor, float, float]:
        """``offset_width``'s uniforms (drawn as ``uniform_cells`` draws them), ``T``, floor."""
        u = torch.rand(batch * self.n_width_actions, self.action_dim, generator=self.generator)
        return u, self.temperature, self.min_width



_FUSED = (GibbsBoltzmannPolicy, QBoltzmannPolicy)  # the classes whose steps backend.act does
