"""Small-tensor code runs on one intra-op thread.

A Gibbs action or an update touches a few thousand numbers per op; torch's thread pool gains
nothing there and, when other processes hold the cores, a pool of two makes one ``log_`` of the
Gumbel noise take ~16 ms instead of ~40 µs on this 2-core machine (docs/benchmarks.md).
"""

from __future__ import annotations

import functools
from collections.abc import Callable
from typing import Any

import torch

__all__ = ["single_thread"]


class single_thread:  # noqa: N801 - used like a function: ``with single_thread():``
    """Run the block (or, as ``@single_thread()``, the function) with one intra-op thread and
    restore the caller's setting afterwards; with one thread already, it costs one call.

    Example:
        >>> import torch
        >>> from rrcc_torch.threads import single_thread
        >>> before = torch.get_num_threads()
        >>> with single_thread():
        ...     inside = torch.get_num_threads()
        >>> inside, torch.get_num_threads() == before
        (1, True)
    """

    def __enter__(self) -> None:
        self._threads = torch.get_num_threads()
        if self._threads != 1:
            torch.set_num_threads(1)

    def __exit__(self, *exc: object) -> None:
        if self._threads != 1:
            torch.set_num_threads(self._threads)

    def __call__(self, fn: Callable[..., Any]) -> Callable[..., Any]:
        @functools.wraps(fn)
        def wrapper(*args: Any, **kwargs: Any) -> Any:
            threads = torch.get_num_threads()
            if threads == 1:
                return fn(*args, **kwargs)
            torch.set_num_threads(1)
            try:
                return fn(*args, **kwargs)
            finally:
                torch.set_num_threads(threads)

        return wrapper
