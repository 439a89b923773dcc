"""What the crawler and arm TorchRL envs share: action checks, seeding, step/reset, close."""

from __future__ import annotations

import math
import numbers
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np
import pybullet as p
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Binary, Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

from rrcc_torch.checks import as_int, as_real


@dataclass
class StepInfo:
    """What happened inside one decision step."""

    substeps: int  # simulation substeps (crawler) / interpolation substeps (arm)
    event: bool  # crawler: a touch change ended the step; arm: a collision ended it
    terminated: bool = False  # arm: the goal was reached


class Sim(Protocol):
    low: np.ndarray
    high: np.ndarray

    def step(self, targets: np.ndarray) -> tuple[float, StepInfo]: ...
    def close(self) -> None: ...


def check_action(action: Any, dim: int, batch: tuple[int, ...] = ()) -> np.ndarray:
    """Validate actions (shape ``[*batch, dim]``, floating dtype, finite); raise ``ValueError``.

    ``None`` (what ``tensordict.get("action")`` gives when the entry is missing) is refused as a
    missing action, not as an array of dtype object."""
    if action is None:
        raise ValueError(
            'no action: the "action" entry is missing (a TorchRL env steps on a tensordict with '
            f'td["action"] set to the target angles, shape {(*batch, dim)})'
        )
    if isinstance(action, torch.Tensor):
        if action.is_floating_point():
            arr = action.detach().to("cpu", torch.float64).numpy()
        else:
            raise ValueError(
                f"action must be a floating-point tensor of target angles, got dtype {action.dtype}"
            )
    else:
        arr0 = np.asarray(action)
        if not np.issubdtype(arr0.dtype, np.floating):
            raise ValueError(
                f"action must be a floating-point array of target angles, got dtype {arr0.dtype}"
            )
        arr = arr0.astype(np.float64)
    if arr.shape != (*batch, dim):
        raise ValueError(f"action must have shape {(*batch, dim)}, got {tuple(arr.shape)}")
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr).all(-1)).tolist() if batch else None
        where = f" (rows {bad})" if batch else ""
        raise ValueError(f"action contains NaN or inf{where}: {arr.tolist()}")
    return arr


def whole(value: Any) -> int | None:
    """``value`` as an ``int`` if it is an integer (Python or NumPy, not a bool), else None."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        return None
    return int(value)


def check_noise(init_noise: float, high: float = math.inf, bound: str = "") -> float:
    """``init_noise`` as a finite float in ``[0, high]`` (a Python or NumPy real: a string such
    as ``'0.1'`` or a bool is refused); ``ValueError`` naming it otherwise.

    ``bound`` says in the message what ``high`` is (e.g. "the bend limit").
    """
    try:  # as_real decides what a number is; this message also says what ``high`` is
        return as_real(init_noise, "init_noise", at_least=0.0,
                       at_most=None if math.isinf(high) else high)
    except ValueError:
        upper = "" if math.isinf(high) else f" and <= {float(high)!r}{bound}"
        raise ValueError(f"init_noise must be a finite number >= 0{upper}, "
                         f"got {init_noise!r}") from None


def _optional_int(value: Any, minimum: int, wanted: str) -> int | None:
    """``value`` as an ``int`` >= ``minimum`` (Python or NumPy, not a bool) or None;
    ``ValueError`` "``wanted``, got ``value``" otherwise."""
    if value is None:
        return None
    count = whole(value)
    if count is None or count < minimum:
        raise ValueError(f"{wanted}, got {value!r}")
    return count


def check_image_size(width: Any, height: Any) -> tuple[int, int]:
    """``(width, height)`` of a rendered image as ints >= 1 (Python or NumPy integers; a bool, a
    float such as 32.5 or a string such as '32' is refused); ``ValueError`` naming the bad one.

    Checked before PyBullet sees them: a negative size aborts the interpreter inside
    ``getCameraImage`` and a zero one gives an empty image.
    """
    return (as_int(width, "width", span=">= 1 (pixels)"),
            as_int(height, "height", span=">= 1 (pixels)"))


def closed_error(name: str) -> RuntimeError:
    """The error for stepping, resetting or rendering env ``name`` after ``close()``."""
    return RuntimeError(f"{name} is closed (close() released its PyBullet client): make a new "
                        "env to step, reset or render")


def check_seed(seed: int | None) -> int | None:
    """``seed`` as an ``int`` >= 0 or None (checked before NumPy, TorchRL or gymnasium see it)."""
    return _optional_int(seed, 0, "seed must be None or an int >= 0")


def check_max_steps(max_steps: int | None) -> int | None:
    """``max_steps`` as a positive int or None."""
    return _optional_int(max_steps, 1, "max_steps must be a positive int or None")


def check_settings(value: Any, cls: type, name: str) -> Any:
    """``value``, or a default ``cls()`` for None; ``TypeError`` naming ``cls`` for anything
    else (a settings dataclass such as ``CrawlerPhysics``, checked before a client opens)."""
    if value is None:
        return cls()
    if not isinstance(value, cls):
        article = "an" if cls.__name__[0] in "AEIOU" else "a"
        raise TypeError(f"{name} must be {article} {cls.__name__} or None, got "
                        f"{type(value).__name__} {value!r}")
    return value


def control_specs(low: torch.Tensor, high: torch.Tensor, batch: tuple[int, ...],
                  device: torch.device) -> tuple[Bounded, Unbounded, Composite]:
    """Action (target angles in ``[low, high]``), reward and done specs for a batch shape."""
    dim = low.shape[-1]
    action = Bounded(low, high, shape=(*batch, dim), dtype=torch.float32, device=device)
    reward = Unbounded(shape=(*batch, 1), dtype=torch.float32, device=device)
    bool1 = {"n": 1, "shape": (*batch, 1), "dtype": torch.bool, "device": device}
    done = Composite(done=Binary(**bool1), terminated=Binary(**bool1),
                     truncated=Binary(**bool1), shape=batch, device=device)
    return action, reward, done


class ClosesOnCollection:
    """Mixin: an env that is garbage-collected unclosed closes itself (its PyBullet clients)."""

    def __del__(self) -> None:
        try:  # guarded: the interpreter may be half torn down
            if not self.__dict__.get("is_closed", True):
                self.close()
        except Exception:
            pass


class BulletEnvBase(ClosesOnCollection, EnvBase):
    """Unbatched TorchRL env around a PyBullet ``Sim``; subclasses set the observation spec.

    Subclasses define ``_observation()`` (dict of observation tensors), ``_reset_sim()`` and
    ``event_key`` ("touch_event" or "collision").
    """

    event_key: str = "event"

    def __init__(
        self, sim: Sim, seed: int | None, max_steps: int | None, device: str | torch.device
    ) -> None:
        seed = check_seed(seed)  # the subclasses check both before their sim's client opens
        max_steps = check_max_steps(max_steps)
        super().__init__(device=device, batch_size=torch.Size([]))
        self.sim = sim
        self.max_steps = max_steps
        self._count = 0
        self._rng = np.random.default_rng(seed)
        self._seed = seed
        self.is_closed = False
        if seed is not None:
            self.set_seed(seed)

    def _finish_specs(self, low: torch.Tensor, high: torch.Tensor) -> None:
        d = self.device
        self._low, self._high = low.to(d), high.to(d)
        self._dim = int(low.numel())
        self.action_spec, self.reward_spec, self.done_spec = control_specs(low, high, (), d)

    # -- TorchRL hooks --------------------------------------------------------------------------
    def _observation(self) -> dict[str, torch.Tensor]:
        raise NotImplementedError

    def _reset_sim(self) -> None:
        raise NotImplementedError

    def _pack(
        self, substeps: int, event: bool, terminated: bool, truncated: bool
    ) -> dict[str, torch.Tensor]:
        out = self._observation()
        d = self.device
        # per-step diagnostics live under "info": they are not part of the state
        out["info"] = {
            "substeps": torch.tensor([substeps], dtype=torch.int64, device=d),
            self.event_key: torch.tensor([event], dtype=torch.bool, device=d),
        }
        out["terminated"] = torch.tensor([terminated], device=d)
        out["truncated"] = torch.tensor([truncated], device=d)
        out["done"] = torch.tensor([terminated or truncated], device=d)
        return out

    def hold_next_reset(self) -> None:
        """Make the next reset return the current state instead of restarting.

        The trainers use it to resume a run exactly: they replay the logged actions into a fresh
        env, hold it, and a TorchRL collector's initial reset then starts from that state.
        """
        self._hold = True

    def _closed(self) -> bool:
        """Whether ``close()`` ran (or the sim's client is gone): PyBullet calls would fail."""
        return self.__dict__.get("is_closed", False) or self.sim.client.id < 0

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs: Any) -> TensorDictBase:
        self._restart()
        return TensorDict(self._pack(0, False, False, False), batch_size=(), device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        reward, info, truncated = self._advance(tensordict.get("action"))
        out = self._pack(info.substeps, info.event, info.terminated, truncated)
        out["reward"] = torch.tensor([reward], dtype=torch.float32, device=self.device)
        return TensorDict(out, batch_size=(), device=self.device)

    def _restart(self) -> None:
        """Start a new episode (or, held, keep the current state: :meth:`hold_next_reset`):
        what ``reset`` does to the sim, without its tensordict."""
        if self._closed():
            raise closed_error(type(self).__name__)
        if self.__dict__.get("_hold", False):
            self._hold = False
            return
        self._reset_sim()
        self._count = 0

    def _advance(self, action: Any) -> tuple[float, StepInfo, bool]:
        """One decision step on ``action`` (checked, then clipped to the joint limits): what
        ``step`` does to the sim, without its tensordicts. Returns ``(reward, info,
        truncated)``."""
        targets = check_action(action, self._dim)
        targets = np.clip(targets, self.sim.low, self.sim.high)  # documented: clip to limits
        try:
            reward, info = self.sim.step(targets)
        except p.error:  # checked here only: the open env's step pays nothing for it
            if self._closed():
                raise closed_error(type(self).__name__) from None
            raise
        self._count += 1
        return reward, info, self.max_steps is not None and self._count >= self.max_steps

    def _set_seed(self, seed: int | None) -> None:
        seed = check_seed(seed)
        self._seed = seed
        self._rng = np.random.default_rng(seed)

    # -- extras ---------------------------------------------------------------------------------
    def render(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An ``rgb_array`` image ``uint8 [height, width, 3]`` (PyBullet TinyRenderer);
        ``width`` and ``height`` must be ints >= 1 (``ValueError``), the env open
        (``RuntimeError`` once closed)."""
        width, height = check_image_size(width, height)
        if self._closed():
            raise closed_error(type(self).__name__)
        return self.sim.render(width, height)

    @property
    def client_id(self) -> int:
        """The PyBullet physics client id of this env (-1 once closed)."""
        return self.sim.client.id

    def close(self, *, raise_if_closed: bool = True) -> None:
        sim = self.__dict__.get("sim")
        if sim is not None:
            sim.close()
        self.is_closed = True
