"""Reading an env's observation spec as the box the state coding covers.

A ``Composite`` spec's leaves are flattened and concatenated in key order; each kind of leaf
gets its bounds and cells (``Bounded``: the given cells per dimension; ``Binary``: 2;
``Categorical`` / ``MultiCategorical``: one per category).

Example:
    >>> import torch
    >>> from torchrl.data import Binary, Bounded, Composite
    >>> from rrcc_torch.specs import bounds_from_spec
    >>> spec = Composite(angle=Bounded(-1.0, 1.0, shape=(2,)), touch=Binary(n=1))
    >>> keys, low, high, cells = bounds_from_spec(spec, cells=10)
    >>> keys, low, cells
    (['angle', 'touch'], [-1.0, -1.0, -0.5], [10, 10, 2])
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import torch
from tensordict.utils import NestedKey
from torchrl.data import Binary, Bounded, Categorical, Composite, MultiCategorical, TensorSpec

__all__ = ["BOOKKEEPING_KEYS", "bounds_from_spec", "element_values", "estimate_bounds",
           "given_bounds", "observation_leaves", "unboxed_keys"]


# entries that TorchRL's transforms add to an observation spec (StepCounter, InitTracker,
# RewardSum): bookkeeping, not state, so the default keys leave them out
BOOKKEEPING_KEYS = ("step_count", "is_init", "episode_reward")


def element_values(key: NestedKey, values: torch.Tensor, batch: torch.Size, n: int) -> torch.Tensor:
    """One batch element's ``n`` values of a spec tensor ``[*batch, *shape]``; ``ValueError``
    if the elements of the batch differ (one policy serves them all).

    Args:
        key: the spec entry's key, named in the error message.
        values: the spec's values (bounds, category counts, ...), ``[*batch, *shape]``.
        batch: the spec's batch shape, named in the error message.
        n: the number of values of one element, ``prod(shape)``.

    Returns:
        The first element's values, flattened: ``[n]`` in ``values``' dtype.

    Raises:
        ValueError: if the elements of the batch hold different values.

    Example:
        >>> import torch
        >>> from rrcc_torch.specs import element_values
        >>> element_values("angle", torch.tensor([[-1.0, -2.0], [-1.0, -2.0]]),
        ...                torch.Size([2]), 2)
        tensor([-1., -2.])
    """
    rows = values.reshape(-1, n)
    if rows.shape[0] > 1 and not bool((rows == rows[:1]).all()):
        raise ValueError(f"{key!r}: its bounds differ across the spec's batch {tuple(batch)}; "
                         "build the policy from one env's specs")
    return rows[0]


def given_bounds(name: str, given: tuple[Any, Any], n: int) -> tuple[list[float], list[float]]:
    """A user's box ``(low, high)`` of ``n`` dimensions as two lists of ``n`` finite floats
    with ``low < high``.

    Args:
        name: what the box is called in the error message (``"action_bounds"``, ...).
        given: ``(low, high)``, each one number or ``n`` numbers.
        n: the number of dimensions.

    Returns:
        low: ``n`` floats.
        high: ``n`` floats.

    Raises:
        ValueError: if ``given`` is not such a pair, naming ``name``.

    Example:
        >>> from rrcc_torch.specs import given_bounds
        >>> given_bounds("action_bounds", (-1.0, [1.0, 2.0]), 2)
        ([-1.0, -1.0], [1.0, 2.0])
    """
    if not (isinstance(given, (tuple, list)) and len(given) == 2):
        raise ValueError(f"{name} must be a pair (low, high), got {given!r}")
    try:
        lows, highs = (torch.as_tensor(b, dtype=torch.float64).flatten() for b in given)
    except (TypeError, ValueError, RuntimeError) as err:
        raise ValueError(f"{name} must hold numbers, got {given!r}") from err
    lows, highs = (b.expand(n) if b.numel() == 1 else b for b in (lows, highs))
    if lows.numel() != n or highs.numel() != n:
        raise ValueError(f"{name} must hold one value or {n} values (one per dimension) per "
                         f"bound, got {lows.numel()} and {highs.numel()}")
    if not (torch.isfinite(lows).all() and torch.isfinite(highs).all()
            and (highs > lows).all()):
        raise ValueError(f"{name} must be finite with high > low on every dimension, got low "
                         f"{lows.tolist()} and high {highs.tolist()}")
    return lows.tolist(), highs.tolist()


def _has_box(spec: TensorSpec) -> bool:
    """Whether a leaf spec gives a finite box (or is binary or categorical)."""
    if isinstance(spec, (Binary, MultiCategorical, Categorical)):
        return True
    return isinstance(spec, Bounded) and bool(
        torch.isfinite(spec.space.low).all() and torch.isfinite(spec.space.high).all())


def _leaf_bounds(key: NestedKey, spec: TensorSpec, cells: int, batch: torch.Size,
                 given: tuple[Any, Any] | None = None
                 ) -> tuple[list[float], list[float], list[int]]:
    n = int(torch.Size(spec.shape[len(batch):]).numel())  # one element of the batch
    if given is not None:  # the user's box, whatever the spec says
        low, high = given_bounds(f"observation_bounds[{key!r}]", given, n)
        return low, high, [cells] * n
    if isinstance(spec, Binary):  # 0/1 entries: two cells
        return [-0.5] * n, [1.5] * n, [2] * n
    if isinstance(spec, MultiCategorical):  # integer entries 0..k_i-1: one cell each
        ks = element_values(key, spec.nvec.expand(spec.shape), batch, n).tolist()
        return [-0.5] * n, [k - 0.5 for k in ks], ks
    if isinstance(spec, Categorical):  # integer entries 0..k-1: one cell each
        k = int(spec.space.n)
        return [-0.5] * n, [k - 0.5] * n, [k] * n
    if _has_box(spec):
        low = element_values(key, spec.space.low, batch, n).float().tolist()
        high = element_values(key, spec.space.high, batch, n).float().tolist()
        return low, high, [cells] * n
    raise ValueError(
        f"observation entry {key!r} has spec {type(spec).__name__} without a finite box; the "
        f"coarse coding needs one: pass observation_bounds={{{key!r}: (low, high)}}, build the "
        f"policy with GibbsBoltzmannPolicy.from_env(env) (bounds from a warm-up of random "
        f"steps), or leave the entry out with observation_keys="
    )


def observation_leaves(spec: TensorSpec, keys: Sequence[NestedKey] | None = None
                       ) -> tuple[dict[NestedKey, TensorSpec], torch.Size]:
    """The observation entries a policy codes, in order, and the spec's batch shape.

    Args:
        spec: an observation spec (a ``Composite``, or one leaf spec: ``"observation"``).
        keys: the ``Composite``'s entries to read (``None``: every leaf except those under
            ``"info"`` and :data:`BOOKKEEPING_KEYS`). Defaults to ``None``.

    Returns:
        leaves: ``key -> leaf spec``, in order.
        batch: the ``Composite``'s shape (``[]`` for a leaf spec).

    Raises:
        ValueError: if a key is not in the spec.

    Example:
        >>> from torchrl.data import Bounded, Composite, Unbounded
        >>> from rrcc_torch.specs import observation_leaves
        >>> spec = Composite(x=Unbounded(shape=(2,)), info=Composite(t=Unbounded(shape=(1,))))
        >>> list(observation_leaves(spec)[0])
        ['x']
    """
    if not isinstance(spec, Composite):
        return {"observation": spec}, torch.Size()
    if keys is None:
        keys = [k for k in spec.keys(True, True)
                if not (isinstance(k, tuple) and k[0] == "info") and k not in BOOKKEEPING_KEYS]
    leaves = {}
    for k in keys:
        if k not in spec.keys(True, True):
            raise ValueError(f"observation key {k!r} is not in the spec: "
                             f"{list(spec.keys(True, True))}")
        leaves[k] = spec[k]
    return leaves, spec.shape


def unboxed_keys(spec: TensorSpec, keys: Sequence[NestedKey] | None = None
                 ) -> list[NestedKey]:
    """The observation entries whose spec gives no finite box (``Unbounded``, or ``Bounded``
    with an infinite bound): those the coding needs bounds for.

    Args:
        spec: an observation spec.
        keys: the entries to read (as :func:`observation_leaves`). Defaults to ``None``.

    Returns:
        Their keys, in order.

    Example:
        >>> from torchrl.data import Bounded, Composite, Unbounded
        >>> from rrcc_torch.specs import unboxed_keys
        >>> unboxed_keys(Composite(x=Unbounded(shape=(2,)), y=Bounded(0.0, 1.0, shape=(1,))))
        ['x']
    """
    return [k for k, leaf in observation_leaves(spec, keys)[0].items() if not _has_box(leaf)]


def bounds_from_spec(
    spec: TensorSpec, cells: int, keys: Sequence[NestedKey] | None = None,
    bounds: Mapping[NestedKey, tuple[Any, Any]] | None = None,
) -> tuple[list[NestedKey], list[float], list[float], list[int]]:
    """Keys, per-dimension ``low``/``high`` and ``cells`` of a (Composite) observation spec.

    The entries named by ``keys`` (default: every leaf of a ``Composite`` in its key order,
    except those under ``"info"``, which hold per-step diagnostics rather than state, and the
    bookkeeping entries of TorchRL's transforms, :data:`BOOKKEEPING_KEYS`; the key
    ``"observation"`` for a plain spec) are flattened and concatenated in that order.
    ``Bounded`` entries get ``cells`` cells per dimension; ``Binary`` entries 2 cells;
    ``Categorical`` and ``MultiCategorical`` entries one cell per category. A ``Composite``'s
    own shape is a batch (a batched env's spec): the bounds are one element's (they must agree
    across the batch); a plain spec is one element's.

    Args:
        spec: an observation spec: a ``Composite``, or a single ``Bounded``, ``Binary``,
            ``Categorical`` or ``MultiCategorical`` spec.
        cells: the cells per dimension of ``Bounded`` entries.
        keys: the ``Composite``'s entries to read, in this order (``None``: the default above;
            a spec that is not a ``Composite`` ignores them). Defaults to ``None``.
        bounds: ``key -> (low, high)`` (each one number, or one per dimension of the entry)
            for entries the spec gives no finite box (``Unbounded``), or to override a spec's
            box; such entries get ``cells`` cells per dimension. Values outside the box are
            clamped to its boundary cells when coded. Defaults to ``None``.

    Returns:
        keys: the entries read, in order (``["observation"]`` for a plain spec).
        low: the lower bound of each flattened dimension (``-0.5`` for ``Binary`` and
            categorical entries, whose cells are centred on the integers).
        high: the upper bound of each dimension (``1.5`` for ``Binary``, ``k - 0.5`` for
            ``k`` categories).
        cells: the cells of each dimension.

    Raises:
        ValueError: if a key is not in the spec, an entry has no finite box and no
            ``bounds`` (``Unbounded``, ...), ``bounds`` name an entry that is not read or are
            not finite pairs of the entry's size, or the bounds differ across the batch.

    Example:
        >>> from torchrl.data import Bounded, Categorical
        >>> from rrcc_torch.specs import bounds_from_spec
        >>> bounds_from_spec(Bounded(0.0, 1.0, shape=(2,)), cells=5)
        (['observation'], [0.0, 0.0], [1.0, 1.0], [5, 5])
        >>> bounds_from_spec(Categorical(3), cells=5)[1:]
        ([-0.5], [2.5], [3])
    """
    leaves, batch = observation_leaves(spec, keys)
    bounds = dict(bounds or {})
    unknown = [k for k in bounds if k not in leaves]
    if unknown:
        raise ValueError(f"observation_bounds name entries that the policy does not read: "
                         f"{unknown}; it reads {list(leaves)}")
    low: list[float] = []
    high: list[float] = []
    n_cells: list[int] = []
    for k, leaf in leaves.items():
        lo, hi, c = _leaf_bounds(k, leaf, cells, batch, bounds.get(k))
        low += lo
        high += hi
        n_cells += c
    return list(leaves), low, high, n_cells


def estimate_bounds(env: Any, steps: int = 1000, margin: float = 0.1, seed: int | None = 0,
                    keys: Sequence[NestedKey] | None = None
                    ) -> dict[NestedKey, tuple[list[float], list[float]]]:
    """Bounds for the observation entries without a finite box, from a warm-up of random steps.

    The env runs ``steps`` decision steps under a uniform random policy (resetting when an
    episode ends); each unboxed entry's box is the range of what it showed, widened by
    ``margin`` times that range on each side (a dimension that never moved gets
    ``± margin · max(1, |value|)``, or ``± 1`` with ``margin=0``). Observations the learner
    later meets outside this box are clamped to its boundary cells. The random draws come
    from their own stream (``seed``); torch's global generator is left as it was. The env is
    left where the warm-up ended.

    Args:
        env: a TorchRL env (``EnvBase``).
        steps: warm-up decision steps (an int >= 1). Defaults to ``1000``.
        margin: the widening, a fraction of each dimension's range (a number >= 0).
            Defaults to ``0.1``.
        seed: seeds the random actions (``None``: torch's global generator). Defaults to ``0``.
        keys: the observation entries the policy will read (as :func:`observation_leaves`).
            Defaults to ``None``.

    Returns:
        ``key -> (low, high)`` for each entry without a finite box (empty when the spec
        bounds every entry), as :func:`bounds_from_spec` takes them.

    Raises:
        ValueError: on bad ``steps`` or ``margin``, or if a warm-up observation is NaN or
            infinite (named with its entry and step).

    Example:
        >>> from torchrl.envs import GymEnv
        >>> from rrcc_torch.specs import estimate_bounds
        >>> env = GymEnv("Swimmer-v5")
        >>> bounds = estimate_bounds(env, steps=200)
        >>> list(bounds), len(bounds["observation"][0])
        (['observation'], 8)
        >>> env.close()
    """
    from torchrl.envs.utils import RandomPolicy

    from rrcc_torch.checks import as_int, as_real, as_seed

    steps = as_int(steps, "steps")
    margin = as_real(margin, "margin", at_least=0.0)
    seed = as_seed(seed)
    todo = unboxed_keys(env.observation_spec, keys)
    if not todo:
        return {}
    with torch.random.fork_rng():
        if seed is not None:
            torch.manual_seed(seed)
        with torch.no_grad():
            rollout = env.rollout(steps, RandomPolicy(env.action_spec),
                                  break_when_any_done=False)
    batch = len(env.batch_size)
    bounds = {}
    for key in todo:
        values = torch.cat([rollout[key].reshape(*rollout.shape, -1).flatten(0, batch),
                            rollout["next", key].reshape(*rollout.shape, -1).flatten(0, batch)])
        values = values.to(torch.float64)
        bad = ~torch.isfinite(values)
        if bad.any():
            row = int(bad.any(-1).nonzero()[0]) % rollout.shape[-1]
            raise ValueError(f"warm-up observation {key!r} is NaN or infinite at step {row}: the "
                             "env produced it under random actions; pass observation_bounds= "
                             "instead, or fix the env")
        low, high = values.min(0).values, values.max(0).values
        width = high - low
        still = margin * torch.maximum(torch.ones_like(low), low.abs())  # never moved
        still = torch.where(still > 0, still, torch.ones_like(still))  # margin 0: ± 1
        pad = torch.where(width > 0, margin * width, still)
        bounds[key] = ((low - pad).tolist(), (high + pad).tolist())
    return bounds
