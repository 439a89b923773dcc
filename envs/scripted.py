"""Hand-written controllers for the two environments (used by tests, benchmarks and docs).

* ``CrawlerGait`` — a four-pose crawl cycle per leg (reach forward in the air, plant, pull back,
  lift), legs in two groups half a cycle apart, as the paper's learned gaits "move two legs
  alternately" (Sec. 5.1).
* ``arm_solution`` — the three decision steps of Fig. 11-12 (curl, rotate, extend).
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ._urdf import CRAWLER

# Hip angle > 0 swings the foot backwards (-x), so pulling a planted foot from a negative to a
# positive hip angle drags the body forwards.  Knee > 0 folds the shank backwards, lifting the foot.
_HIP = math.radians(40.0)
_LIFT = math.radians(80.0)
CRAWL_POSES = (
    (-_HIP, _LIFT),  # 0: swing the foot forwards in the air
    (-_HIP, 0.0),  # 1: plant it (the step ends when the touch sensor switches on)
    (_HIP, 0.0),  # 2: pull back: the planted foot drags the body forwards
    (_HIP, _LIFT),  # 3: lift the foot (ends when the touch sensor switches off)
)


class CrawlerGait:
    """Closed-loop scripted crawl for any leg count.

    Call it with the last observation (a mapping with ``"touch_event"``, e.g. the TensorDict
    from ``env.reset()``/``env.step()['next']``, or gymnasium's ``info``); it returns the next
    target angles as a numpy array ``[2L]``.  A phase is repeated while a touch event cut the
    previous step short, and advanced once a step ended by itself (arrived or stalled).

    Example:
        >>> from rrcc_torch.envs import CrawlerEnv
        >>> from rrcc_torch.envs.scripted import CrawlerGait
        >>> import torch
        >>> env = CrawlerEnv(legs=2); gait = CrawlerGait(2); td = env.reset()
        >>> total = 0.0
        >>> for _ in range(40):
        ...     td["action"] = torch.as_tensor(gait(td), dtype=torch.float32)
        ...     td = env.step(td)["next"]
        ...     total += float(td["reward"])  # doctest: +SKIP
        >>> env.close()
    """

    def __init__(self, legs: int, hip: float = _HIP, lift: float = _LIFT) -> None:
        self.legs = legs
        self.poses = ((-hip, lift), (-hip, 0.0), (hip, 0.0), (hip, lift))
        self.phase = 0
        self._started = False
        self.hip_limit, self.knee_limit = CRAWLER["hip_limit"], CRAWLER["knee_limit"]

    def reset(self) -> None:
        self.phase = 0
        self._started = False

    def __call__(self, obs: Mapping[str, Any] | None = None) -> np.ndarray:
        event = False
        if obs is not None and "touch_event" in obs:
            event = bool(np.asarray(obs["touch_event"]).reshape(-1)[0])
        if self._started and not event:
            self.phase = (self.phase + 1) % len(self.poses)
        self._started = True
        out = np.empty(2 * self.legs)
        for i in range(self.legs):
            # two groups half a cycle apart; with one leg there is only group 0
            k = (self.phase + 2 * (i % 2)) % len(self.poses)
            out[2 * i: 2 * i + 2] = self.poses[k]
        return out


def arm_solution(links: int) -> list[np.ndarray]:
    """The three-step reach of Fig. 11-12 for the default ``ArmEnv`` layout: curl, rotate,
    extend.  Returns the three target vectors ``[K]``.
    """
    from .arm import arm_keyposes

    curl, rotated, extended = arm_keyposes(links)
    return [curl, rotated, extended]
