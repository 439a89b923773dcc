"""numba's ``njit`` as this library compiles with it, for the core's kernels and the envs' own.

Compiled functions are cached (``cache=True``) in a user cache folder, never inside the
installed package: ``$NUMBA_CACHE_DIR`` when set (numba's own setting), else
``$XDG_CACHE_HOME/rrcc-torch/numba`` (``~/.cache/rrcc-torch/numba`` by default). Only this
library's functions use that folder; numba's setting for other code is left as it was. Where
numba is not installed, :func:`njit` returns the function unchanged and :data:`AVAILABLE` is
False (the core then runs its torch paths).

Example:
    ``njit`` decorates functions of source files (numba caches nothing else):

    >>> from rrcc_torch.jit import cache_dir
    >>> cache_dir().name
    'numba'
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import TypeVar

__all__ = ["AVAILABLE", "cache_dir", "njit"]

F = TypeVar("F", bound=Callable)

try:
    import numba

    AVAILABLE = True
except ImportError:  # pragma: no cover - exercised only without numba
    numba = None
    AVAILABLE = False


def cache_dir() -> Path:
    """Where this library's compiled functions are cached (see the module docstring).

    Returns:
        ``$NUMBA_CACHE_DIR`` when set, else ``$XDG_CACHE_HOME/rrcc-torch/numba``
            (``~/.cache/rrcc-torch/numba`` when ``XDG_CACHE_HOME`` is unset or empty); the
            folder may not exist yet.
    """
    if os.environ.get("NUMBA_CACHE_DIR"):
        return Path(os.environ["NUMBA_CACHE_DIR"])
    base = os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache"
    return Path(base) / "rrcc-torch" / "numba"


@contextlib.contextmanager
def _our_cache() -> Iterator[None]:
    """numba's cache folder set to :func:`cache_dir` while a function is decorated (numba picks
    a function's cache folder then), and restored afterwards."""
    before = numba.config.CACHE_DIR
    if not before:
        folder = cache_dir()
        try:
            folder.mkdir(parents=True, exist_ok=True)
            numba.config.CACHE_DIR = str(folder)
        except OSError:  # no writable user cache: numba's own default (beside the source)
            pass
    try:
        yield
    finally:
        numba.config.CACHE_DIR = before


def njit(fn: F) -> F:
    """``numba.njit(cache=True, nogil=True)`` with the cache in :func:`cache_dir`.

    Where the folder cannot be created, numba's own default cache folder is used.

    Args:
        fn: the function to compile, defined in a source file.

    Returns:
        numba's compiled dispatcher for ``fn`` (compiled lazily, on its first call), or
            ``fn`` itself where numba is not installed.
    """
    if numba is None:  # pragma: no cover - exercised only without numba
        return fn
    with _our_cache():
        return numba.njit(cache=True, nogil=True)(fn)
