"""A module's own random stream, and how it behaves in other processes.

A module with :class:`OwnGenerator` draws from its own ``generator``, not from torch's global
one, in the process that built it (or last seeded it: its home). Sent to another process (a
collector's worker, forked or spawned, or a pickled module loaded there), it seeds
``generator`` from torch's global generator before each call, so that its draws there follow
torch's global RNG, as TorchRL's own modules' draws do.
"""

from __future__ import annotations

import os
import uuid

import torch

from rrcc_torch.checks import TORCH_MAX_SEED, as_seed

__all__ = ["OwnGenerator"]

# this process's token: a module acts "at home" in the process that built it (or last seeded
# it); a fork draws a new token in the child, a new process has its own (pids can repeat:
# every container's entry point is pid 1)
_PROCESS = [uuid.uuid4().int]
if hasattr(os, "register_at_fork"):
    os.register_at_fork(after_in_child=lambda: _PROCESS.__setitem__(0, uuid.uuid4().int))


class OwnGenerator:
    """Mixin: ``generator``, seeded at construction, followed away from home (module doc).

    Example:
        >>> import torch
        >>> from rrcc_torch._rng import OwnGenerator
        >>> class Dice(OwnGenerator):
        ...     def __init__(self, seed):
        ...         self.init_generator(seed)
        ...     def roll(self):
        ...         self.follow_global_rng_away_from_home()
        ...         return int(torch.randint(6, (), generator=self.generator))
        >>> Dice(0).roll() == Dice(0).roll()
        True
    """

    generator: torch.Generator

    def init_generator(self, seed: int | None) -> None:
        """Seed ``generator`` with ``seed`` (None: a draw from torch's global generator) and
        make this process the home (``seed`` in ``[0, 2**64 - 1]``)."""
        seed = as_seed(seed, maximum=TORCH_MAX_SEED)
        self.generator = torch.Generator()
        self.generator.manual_seed(seed if seed is not None else int(torch.randint(2**62, ())))
        self._home = _PROCESS[0]

    def manual_seed(self, seed: int):
        """Seed the module's own draws (``generator``) with ``seed`` and make this process its
        home, where torch's global RNG plays no part.

        Args:
            seed: an int in ``[0, 2**64 - 1]``.

        Returns:
            module (OwnGenerator): the module itself.

        Raises:
            ValueError: if ``seed`` is not an int in ``[0, 2**64 - 1]``.
        """
        self.generator.manual_seed(as_seed(seed, maximum=TORCH_MAX_SEED, optional=False))
        self._home = _PROCESS[0]
        return self

    def follow_global_rng_away_from_home(self) -> None:
        """Away from home (a collector's worker, forked or unpickled there), seed ``generator``
        from torch's global generator, so the draws follow torch's global RNG there
        (``collector.set_seed(...)`` seeds it per worker; seeding it again restarts them)."""
        if self.__dict__.get("_home") != _PROCESS[0]:
            self.generator.manual_seed(int(torch.randint(2**62, ())))

    def __getstate__(self) -> dict:
        # torch cannot send a Generator to a spawned process (a collector's worker): its state
        # travels as bytes (a temporary tensor would travel as shared memory freed before the
        # worker maps it); the NumPy views of the buffers are rebuilt where they land
        state = self.__dict__.copy()
        state["generator"] = self.generator.get_state().numpy().tobytes()
        state.pop("_numpy_views", None)
        return state

    def __setstate__(self, state: dict) -> None:
        generator = torch.Generator()
        generator.set_state(torch.frombuffer(bytearray(state["generator"]), dtype=torch.uint8))
        super().__setstate__({**state, "generator": generator})
