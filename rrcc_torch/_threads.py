"""Small-tensor code runs on one intra-op thread.

A Gibbs action or an update touches a few thousand numbers per op; torch's thread pool gains
nothing there and, when other processes hold the cores, a pool of two makes one ``log_`` of the
Gumbel noise take ~17 ms instead of ~11 µs on this 2-core machine (docs/benchmarks.md).
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager

import torch

__all__ = ["single_thread"]


@contextmanager
def single_thread() -> Iterator[None]:
    """Run the block (or, as ``@single_thread()``, the function) with one intra-op thread and
    restore the caller's setting afterwards; switching costs about a microsecond."""
    threads = torch.get_num_threads()
    if threads == 1:
        yield
        return
    torch.set_num_threads(1)
    try:
        yield
    finally:
        torch.set_num_threads(threads)
