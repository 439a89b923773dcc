"""Checkpoints: safe to load (``torch.load(weights_only=True)``), checked, written atomically."""

from __future__ import annotations

import os
from collections.abc import Mapping
from dataclasses import fields
from pathlib import Path
from typing import Any

import torch

from rrcc_torch.trainers.config import TrainConfig

__all__ = ["FORMAT", "CheckpointError", "load_checkpoint", "policy_state", "save_checkpoint"]

FORMAT = "rrcc-checkpoint/1"
_REQUIRED = ("format", "config", "step", "loss")
_RUN = ("task", "algo", "seed")  # what a checkpoint's config must name to rebuild its agent


class CheckpointError(ValueError):
    """A file that is not a usable checkpoint: corrupt, truncated, or for another task.

    Example:
        >>> import tempfile, pathlib
        >>> from rrcc_torch.trainers import CheckpointError, load_checkpoint
        >>> bad = pathlib.Path(tempfile.mkdtemp()) / "bad.pt"
        >>> _ = bad.write_bytes(b"not a checkpoint")
        >>> try:
        ...     load_checkpoint(bad)
        ... except CheckpointError as err:
        ...     print("corrupt" in str(err))
        True
    """


def save_checkpoint(path: str | Path, payload: dict[str, Any]) -> Path:
    """Write ``payload`` (tensors, numbers, strings, lists and dicts only) atomically.

    The file is written beside ``path`` and renamed over it only when complete: an
    interruption (Ctrl-C, a kill) or a failed write (a full disk) leaves the previous
    checkpoint as it was and no partial file behind. A failed write raises ``OSError`` naming
    the file.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    try:
        torch.save({"format": FORMAT, **payload}, tmp)
        os.replace(tmp, path)  # a crash mid-write never leaves a half-written checkpoint
    except OSError as err:
        tmp.unlink(missing_ok=True)
        kept = "the previous checkpoint is kept" if path.is_file() else "no checkpoint written"
        raise OSError(err.errno, f"could not write {path} ({err.strerror or err}); {kept}"
                      ) from err
    except BaseException:  # KeyboardInterrupt mid-write: leave no partial file
        tmp.unlink(missing_ok=True)
        raise
    return path


def load_checkpoint(path: str | Path, task: str | None = None, algo: str | None = None
                    ) -> dict[str, Any]:
    """Load and check a checkpoint; ``CheckpointError`` names what is wrong.

    Only tensors and plain containers are unpickled (``weights_only=True``), onto the CPU.
    The check reads no tensor: it is cheap beside the load.

    Args:
        path: the checkpoint file (``str`` or ``Path``): a run's ``checkpoint.pt`` or a
            shipped pretrained policy.
        task: None, or the task (a name in :data:`TASKS`) the checkpoint must be for.
        algo: None, or the algorithm (``"ngac"`` or ``"qlearning"``) it must be for.

    Returns:
        The checkpoint, a dict: ``"format"`` (``"rrcc-checkpoint/1"``), ``"config"`` (the
        run's :class:`TrainConfig` as a dict), ``"step"`` (decision steps trained, an int) and
        ``"loss"`` (the learner's ``state_dict``, the policy's weights under
        ``"actor_network."``); a run's checkpoint also holds what a resume needs:
        ``"seconds"``, ``"optimizer"`` (None for ``update="step"``), ``"rng"``, ``"actions"``
        (the action cells taken, int16 ``[step, action dim]``) and ``"window"`` (the open
        window's sums).

    Raises:
        CheckpointError: no file at ``path``; a file that is not a readable rrcc checkpoint
            (corrupt, truncated, another format); a config without a known task, algorithm
            and seed or with a setting :meth:`TrainConfig.check` refuses; a ``step`` that is
            not an int >= 0 or a ``loss`` that is not a state dict; or another ``task`` or
            ``algo`` than the ones asked for.

    Example:
        >>> import tempfile
        >>> from rrcc_torch.trainers import load_checkpoint, train
        >>> out = tempfile.mkdtemp()
        >>> _ = train(task="target-2", steps=100, window=50, out=out)
        >>> state = load_checkpoint(f"{out}/checkpoint.pt", task="target-2", algo="ngac")
        >>> state["step"], state["config"]["seed"]
        (100, 0)
        >>> sorted(state)
        ['actions', 'config', 'format', 'loss', 'optimizer', 'rng', 'seconds', 'step', 'window']
    """
    path = Path(path)
    if not path.is_file():
        raise CheckpointError(f"no checkpoint at {path}")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as err:  # corrupt, truncated, or not a torch file at all
        # torch's own text (chained, not repeated) suggests weights_only=False: never here
        raise CheckpointError(
            f"{path} is not a readable rrcc checkpoint: corrupt, truncated, or not a checkpoint "
            f"(torch.load(weights_only=True) failed with {type(err).__name__})"
        ) from err
    if not isinstance(payload, dict) or payload.get("format") != FORMAT:
        raise CheckpointError(f"{path} is not an rrcc checkpoint (expected format {FORMAT!r})")
    missing = [k for k in _REQUIRED if k not in payload]
    if missing:
        raise CheckpointError(f"{path} lacks the entries {missing}")
    _check_contents(path, payload)
    config = payload["config"]
    for name, wanted in (("task", task), ("algo", algo)):
        if wanted is not None and config.get(name) != wanted:
            raise CheckpointError(
                f"{path} is a checkpoint for {name} {config.get(name)!r}, not {wanted!r}"
            )
    return payload


def _check_contents(path: Path, payload: dict[str, Any]) -> None:
    """``CheckpointError`` for a checkpoint whose entries have the wrong kind: a config that is
    not a dict of a known task, algorithm and seed (or holds a setting ``TrainConfig.check``
    refuses), a ``step`` that is not an int >= 0, or a ``loss`` that is not a state dict of
    tensors. Cheap: no tensor is read."""
    config = payload["config"]
    if not isinstance(config, Mapping):
        raise CheckpointError(f"{path} has a config of type {type(config).__name__}, not a "
                              "dict of the run's settings")
    missing = [k for k in _RUN if k not in config]
    if missing:
        raise CheckpointError(f"{path} has a config without {missing}: it does not say which "
                              "agent it holds")
    names = [k for k in ("task", "algo", "update") if k in config and
             not isinstance(config[k], str)]
    if names:
        raise CheckpointError(f"{path} has a config whose {names[0]} is {config[names[0]]!r}, "
                              "not a name")
    known = {f.name for f in fields(TrainConfig)}
    try:  # the settings it has, checked as train() checks them (missing ones are defaults)
        TrainConfig(**{k: v for k, v in config.items() if k in known}).check()
    except (ValueError, TypeError) as err:
        raise CheckpointError(f"{path} has a bad config: {err}") from None
    step = payload["step"]
    if isinstance(step, bool) or not isinstance(step, int) or step < 0:
        raise CheckpointError(f"{path} has step {step!r}, not an int >= 0")
    loss = payload["loss"]
    if not isinstance(loss, Mapping) or not all(
            isinstance(k, str) and isinstance(v, torch.Tensor) for k, v in loss.items()):
        raise CheckpointError(f"{path} has a loss of type {type(loss).__name__} that is not a "
                              "state dict (names to tensors)")


def policy_state(payload: dict[str, Any]) -> dict[str, torch.Tensor]:
    """The policy's ``state_dict`` inside a checkpoint's loss state."""
    prefix = "actor_network."
    return {k[len(prefix):]: v for k, v in payload["loss"].items() if k.startswith(prefix)}
