"""Hand-written controllers for the two environments (used by tests, benchmarks and docs).

* ``CrawlerGait`` — a rowing cycle per leg (stroke, lift, swing, plant) driven by the touch
  sensors, legs in two groups half a cycle apart (Sec. 5.1: learned gaits "move two legs
  alternately").
* ``arm_solution`` — the three decision steps of Fig. 11-12 (curl, rotate, extend).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

# Hip angle > 0 swings the foot backwards (-x), so pulling a planted foot from a negative to a
# positive hip angle drags the body forwards.  Knee > 0 folds the shank backwards and up.
_FRONT = math.radians(20.0)  # hip angle where the foot is planted
_BACK = math.radians(30.0)  # hip angle where the stroke ends
_BACK_KNEE = math.radians(30.0)  # knee at the stroke's end: the foot just on the ground
_FOLD = math.radians(110.0)  # knee fold that keeps the foot clear of the ground while swinging


class CrawlerGait:
    """Closed-loop scripted crawl for any leg count (a rowing cycle per leg).

    Each leg cycles through: *stroke* (planted foot pulled from hip -20 deg to +30 deg: it drags
    the body forwards), *lift* (fold the knee back, 110 deg), *swing* (folded leg forwards, clear
    of the ground), *plant* (unfold the knee until the touch sensor switches on).  A phase ends
    when its leg's joints arrive, or for *plant* when its touch bit switches on.  Odd legs
    start half a cycle later, so two groups alternate, as the paper's learned
    gaits "move two legs alternately" (Sec. 5.1).

    Call it with the last observation (a mapping with ``"joint_angles"`` and ``"touch"``: the
    TensorDict from ``env.reset()``/``env.step()['next']`` or gymnasium's observation); it
    returns the next target angles as a numpy array ``[2L]``.

    Example:
        >>> import torch
        >>> from rrcc_torch.envs import CrawlerEnv
        >>> from rrcc_torch.envs.scripted import CrawlerGait
        >>> env = CrawlerEnv(legs=2); gait = CrawlerGait(2); td = env.reset(); x = 0.0
        >>> for _ in range(100):
        ...     td["action"] = torch.as_tensor(gait(td), dtype=torch.float32)
        ...     td = env.step(td)["next"]; x += float(td["reward"])
        >>> x > 10.0  # centimetres forward
        True
        >>> env.close()
    """

    STROKE, LIFT, SWING, PLANT = range(4)

    def __init__(self, legs: int, front: float = _FRONT, back: float = _BACK,
                 fold: float = _FOLD, back_knee: float = _BACK_KNEE, tol: float = 0.05) -> None:
        self.legs = legs
        self.front, self.back, self.fold, self.tol = front, back, fold, tol
        self.back_knee = back_knee
        self.reset()

    def reset(self) -> None:
        self.phase = [self.STROKE if i % 2 == 0 else self.SWING for i in range(self.legs)]

    def _target(self, phase: int) -> tuple[float, float]:
        return {
            self.STROKE: (self.back, self.back_knee),
            self.LIFT: (self.back, self.fold),
            self.SWING: (-self.front, self.fold),
            self.PLANT: (-self.front, 0.0),
        }[phase]

    def __call__(self, obs: Mapping[str, Any]) -> np.ndarray:
        q = np.asarray(obs["joint_angles"], dtype=np.float64).reshape(-1)
        touch = np.asarray(obs["touch"], dtype=np.float64).reshape(-1)
        out = np.empty(2 * self.legs)
        for i in range(self.legs):
            ph = self.phase[i]
            hip, knee = self._target(ph)
            arrived = abs(q[2 * i] - hip) < self.tol and abs(q[2 * i + 1] - knee) < self.tol
            if (ph != self.PLANT and arrived) or (ph == self.PLANT and (touch[i] > 0.5 or arrived)):
                ph = self.phase[i] = (ph + 1) % 4
            out[2 * i: 2 * i + 2] = self._target(ph)
        return out


def arm_solution(links: int) -> list[np.ndarray]:
    """The three-step reach of Fig. 11-12 for the default ``ArmEnv`` layout: curl, rotate,
    extend.  Returns the three target vectors ``[K]``.
    """
    from .arm import arm_keyposes

    curl, rotated, extended = arm_keyposes(links)
    return [curl, rotated, extended]
