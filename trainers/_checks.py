"""Argument checks of the trainers: a wrong type is a ``TypeError``, a bad value a
``ValueError``, and both messages name the argument and what it allows."""

from __future__ import annotations

import math
import numbers
from typing import Any

__all__ = ["MAX_SEED", "check_int", "check_positive_real", "check_seed"]

MAX_SEED = 2**62  # the agent seeds its codings with 3 * seed + k (torch takes seeds < 2**64)


def check_int(value: Any, name: str, minimum: int = 1, maximum: int | None = None,
              span: str | None = None) -> int:
    """``value`` as a Python ``int`` in ``[minimum, maximum]``: a Python or NumPy integer, not a
    bool, a float such as ``20.5`` or a string such as ``'20'`` (``span``: the allowed range as
    the messages state it).

    Example:
        >>> from rrcc_torch.trainers._checks import check_int
        >>> check_int(20, "steps")
        20
        >>> check_int(20.5, "steps")
        Traceback (most recent call last):
        ...
        TypeError: steps must be an int >= 1, got float 20.5
    """
    span = span or (f">= {minimum}" if maximum is None else f"in [{minimum}, {maximum}]")
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int {span}, got {type(value).__name__} {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        raise ValueError(f"{name} must be an int {span}, got {value!r}")
    return int(value)


def check_seed(value: Any, name: str = "seed") -> int:
    """``value`` as a seed: an int in ``[0, MAX_SEED]``."""
    return check_int(value, name, minimum=0, maximum=MAX_SEED, span="in [0, 2**62]")


def check_positive_real(value: Any, name: str) -> float:
    """``value`` as a finite Python ``float`` > 0 (a Python or NumPy number, not a bool or a
    string; NaN and infinities are refused).

    Example:
        >>> from rrcc_torch.trainers._checks import check_positive_real
        >>> check_positive_real(float("nan"), "alpha_p")
        Traceback (most recent call last):
        ...
        ValueError: alpha_p must be a finite number > 0, got nan
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise TypeError(f"{name} must be a finite number > 0, got {type(value).__name__} "
                        f"{value!r}")
    x = float(value)
    if not (math.isfinite(x) and x > 0):
        raise ValueError(f"{name} must be a finite number > 0, got {value!r}")
    return x
