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

from collections.abc import Sequence

import torch
from tensordict.utils import NestedKey
from torchrl.data import Binary, Bounded, Categorical, Composite, MultiCategorical, TensorSpec

__all__ = ["BOOKKEEPING_KEYS", "bounds_from_spec", "element_values"]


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


def _leaf_bounds(key: NestedKey, spec: TensorSpec, cells: int, batch: torch.Size
                 ) -> tuple[list[float], list[float], list[int]]:
    n = int(torch.Size(spec.shape[len(batch):]).numel())  # one element of the batch
    if isinstance(spec, Binary):  # 0/1 entries: two cells
        return [-0.5] * n, [1.5] * n, [2] * n
    if isinstance(spec, MultiCategorical):  # integer entries 0..k_i-1: one cell each
        ks = element_values(key, spec.nvec.expand(spec.shape), batch, n).tolist()
        return [-0.5] * n, [k - 0.5 for k in ks], ks
    if isinstance(spec, Categorical):  # integer entries 0..k-1: one cell each
        k = int(spec.space.n)
        return [-0.5] * n, [k - 0.5] * n, [k] * n
    if isinstance(spec, Bounded):
        low = element_values(key, spec.space.low, batch, n).float().tolist()
        high = element_values(key, spec.space.high, batch, n).float().tolist()
        return low, high, [cells] * n
    raise ValueError(
        f"observation entry {key!r} has spec {type(spec).__name__}; the coarse coding needs "
        f"a bounded box: use Bounded, Binary or Categorical specs, or leave the entry out "
        f"with observation_keys="
    )


def bounds_from_spec(
    spec: TensorSpec, cells: int, keys: Sequence[NestedKey] | None = None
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

    Returns:
        keys: the entries read, in order (``["observation"]`` for a plain spec).
        low: the lower bound of each flattened dimension (``-0.5`` for ``Binary`` and
            categorical entries, whose cells are centred on the integers).
        high: the upper bound of each dimension (``1.5`` for ``Binary``, ``k - 0.5`` for
            ``k`` categories).
        cells: the cells of each dimension.

    Raises:
        ValueError: if a key is not in the spec, an entry has no bounded box (``Unbounded``,
            ...), or its bounds differ across the batch.

    Example:
        >>> from torchrl.data import Bounded, Categorical
        >>> from rrcc_torch.specs import bounds_from_spec
        >>> bounds_from_spec(Bounded(0.0, 1.0, shape=(2,)), cells=5)
        (['observation'], [0.0, 0.0], [1.0, 1.0], [5, 5])
        >>> bounds_from_spec(Categorical(3), cells=5)[1:]
        ([-0.5], [2.5], [3])
    """
    if not isinstance(spec, Composite):
        leaves = {"observation": spec}
        batch = torch.Size()
    else:
        batch = spec.shape
        if keys is None:
            keys = [k for k in spec.keys(True, True)
                    if not (isinstance(k, tuple) and k[0] == "info")
                    and k not in BOOKKEEPING_KEYS]
        leaves = {}
        for k in keys:
            if k not in spec.keys(True, True):
                raise ValueError(f"observation key {k!r} is not in the spec: "
                                 f"{list(spec.keys(True, True))}")
            leaves[k] = spec[k]
    low: list[float] = []
    high: list[float] = []
    n_cells: list[int] = []
    for k, leaf in leaves.items():
        lo, hi, c = _leaf_bounds(k, leaf, cells, batch)
        low += lo
        high += hi
        n_cells += c
    return list(leaves), low, high, n_cells
