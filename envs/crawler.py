"""The several-legged crawling robot of Sec. 5.1 (Fig. 6, Table 1) as a TorchRL env.

``CrawlerSim`` is the PyBullet core (numpy in, numpy out); ``CrawlerEnv`` wraps it as a TorchRL
``EnvBase`` and ``rrcc_torch.envs.gym_api.CrawlerGym`` as a gymnasium env.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p
import torch
from torchrl.data import Binary, Bounded, Composite, Unbounded

from ._base import (
    BulletEnvBase,
    StepInfo,
    check_image_size,
    check_max_steps,
    check_noise,
    check_seed,
    check_settings,
    closed_error,
    whole,
)
from ._bullet import BulletClient, load_plane, tiny_render, urdf_path
from ._urdf import CRAWLER

LEGS_ALLOWED = (1, 2, 3, 4)
NOISE_MAX = 1.0  # init_noise is a fraction of each joint's half range around the centred start


def check_legs(legs: int) -> int:
    """``legs`` as an int in ``LEGS_ALLOWED``; ``ValueError`` naming them otherwise."""
    count = whole(legs)
    if count not in LEGS_ALLOWED:
        raise ValueError(f"legs must be one of {LEGS_ALLOWED}, got {legs!r}")
    return count


@dataclass(frozen=True)
class CrawlerPhysics:
    """Simulation settings of the crawler (see docs/envs.md, "Physics settings").

    ``time_step`` 1/200 s, 20 PGS solver iterations and motor ``position_gain`` 1: the cheapest
    settings found at which the joint motors hold their targets under load (knee error ~1 deg;
    at 1/100 s with 10 iterations the knees buckled) and a held start pose neither sinks nor
    creeps (tested).  The reference 1/240 s with 100 iterations gives the same qualitative
    behaviour (scripted gait forward, random zero drift) with about half the gait's speed, see
    docs/envs.md.  Tips move at most 8 rad/s x 0.088 m = 0.7 m/s, 3.5 mm per substep, below the
    8 mm tip radius.  The decision step ends when every joint is within ``arrive_tol`` rad of its
    target, when the joints stall (all move less than ``stall_tol`` rad per substep for
    ``stall_substeps`` substeps, e.g. a leg pressed on the ground), when a touch sensor changes,
    or after ``max_substeps`` (the time cap, 1 s).
    """

    time_step: float = 1.0 / 200.0
    solver_iterations: int = 20
    max_substeps: int = 200
    arrive_tol: float = 0.02
    stall_tol: float = 1e-3
    stall_substeps: int = 4
    position_gain: float = 1.0
    tip_friction: float = 1.0
    body_friction: float = 0.3


def check_physics(physics: Any) -> CrawlerPhysics:
    """``physics``, or the default ``CrawlerPhysics()`` for None; ``TypeError`` otherwise."""
    return check_settings(physics, CrawlerPhysics, "physics")


def check_crawler_noise(init_noise: float) -> float:
    """``init_noise`` as a float in ``[0, 1]``: a start pose noised by more than a joint's half
    range would leave the joint limits; ``ValueError`` naming the bound otherwise."""
    return check_noise(init_noise, NOISE_MAX, " (a fraction of each joint's half range)")


class CrawlerSim:
    """PyBullet core of the crawler: ``reset()`` and ``step(targets)`` on numpy arrays."""

    def __init__(self, legs: int, physics: CrawlerPhysics | None = None) -> None:
        self.legs = legs
        self.phys = check_physics(physics)  # before the client opens
        self.client = BulletClient()
        cid = self.client.id
        ph = self.phys
        p.setGravity(0, 0, -9.81, physicsClientId=cid)
        p.setPhysicsEngineParameter(
            fixedTimeStep=ph.time_step, numSolverIterations=ph.solver_iterations,
            numSubSteps=0, deterministicOverlappingPairs=1, physicsClientId=cid,
        )
        self.plane = load_plane(cid)
        self.robot = p.loadURDF(urdf_path("crawler", legs), useFixedBase=True, physicsClientId=cid)
        # joints 0-2 are the passive planar root (slide x, slide z, pitch); then hip, knee per leg
        self.joints = list(range(3, 3 + 2 * legs))
        self.tips = [3 + 2 * i + 1 for i in range(legs)]
        self._tip_index = {link: i for i, link in enumerate(self.tips)}
        for j in range(3):
            p.setJointMotorControl2(self.robot, j, p.VELOCITY_CONTROL, force=0.0,
                                    physicsClientId=cid)
            p.changeDynamics(self.robot, j, linearDamping=0.0, angularDamping=0.0,
                             physicsClientId=cid)
        p.changeDynamics(self.plane, -1, lateralFriction=1.0, physicsClientId=cid)
        p.changeDynamics(self.robot, 2, lateralFriction=ph.body_friction, physicsClientId=cid)
        for j in self.joints:
            p.changeDynamics(self.robot, j, lateralFriction=ph.tip_friction, physicsClientId=cid)
        hip, knee = CRAWLER["hip_limit"], CRAWLER["knee_limit"]
        self.low = np.array([-hip, -knee] * legs, dtype=np.float64)
        self.high = -self.low
        self.effort = float(CRAWLER["effort"])
        self.velocity = float(CRAWLER["velocity"])
        # Start pose: all joints 0 (legs straight down; the tips lift the body off its skids),
        # settled under gravity for 0.3 s, then saved so every reset restores it exactly.
        reach = CRAWLER["upper"] + CRAWLER["lower"] + CRAWLER["tip_radius"]
        p.resetJointState(self.robot, 1, reach - CRAWLER["hip_height"], physicsClientId=cid)
        self._drive(np.zeros(2 * legs))
        for _ in range(int(0.3 / ph.time_step)):
            p.stepSimulation(physicsClientId=cid)
        self._state = p.saveState(physicsClientId=cid)
        self.q = self._angles()
        self.touch = self._touch()

    # -- sensing ------------------------------------------------------------------------------
    def _angles(self) -> np.ndarray:
        states = p.getJointStates(self.robot, self.joints, physicsClientId=self.client.id)
        return np.fromiter((s[0] for s in states), dtype=np.float64, count=len(self.joints))

    def _touch_bits(self) -> int:
        """Bit ``i`` set while tip ``i`` touches the ground."""
        bits = 0
        for c in p.getContactPoints(self.robot, self.plane, physicsClientId=self.client.id):
            i = self._tip_index.get(c[3])
            if i is not None:
                bits |= 1 << i
        return bits

    def _touch(self, bits: int | None = None) -> np.ndarray:
        """The touch sensors as 0/1 floats (of ``bits``, or read now)."""
        bits = self._touch_bits() if bits is None else bits
        return np.array([(bits >> i) & 1 for i in range(self.legs)], dtype=np.float64)

    def body_x(self) -> float:
        return p.getJointState(self.robot, 0, physicsClientId=self.client.id)[0]

    def body_pose(self) -> tuple[float, float, float]:
        """(x, z, pitch) of the body: the planar root joints."""
        s = p.getJointStates(self.robot, [0, 1, 2], physicsClientId=self.client.id)
        return s[0][0], s[1][0], s[2][0]

    # -- acting -------------------------------------------------------------------------------
    def _drive(self, targets: np.ndarray) -> None:
        cid = self.client.id
        for j, t in zip(self.joints, targets, strict=True):
            p.setJointMotorControl2(
                self.robot, j, p.POSITION_CONTROL, targetPosition=float(t), force=self.effort,
                maxVelocity=self.velocity, positionGain=self.phys.position_gain, velocityGain=1.0,
                physicsClientId=cid,
            )

    def reset_noisy(self, rng: np.random.Generator, noise: float) -> None:
        """Back to the start pose moved by uniform noise, ``noise`` × half the joint range
        (``noise`` = 0: the plain start, no draw)."""
        if noise > 0.0:
            span = (self.high - self.low) / 2
            self.reset(rng.uniform(-1.0, 1.0, size=span.shape) * span * noise)
        else:
            self.reset()

    def reset(self, q0: np.ndarray | None = None) -> None:
        """Back to the settled start pose; ``q0`` (optional) overrides the joint angles."""
        cid = self.client.id
        p.restoreState(self._state, physicsClientId=cid)
        if q0 is not None:
            for j, q in zip(self.joints, q0, strict=True):
                p.resetJointState(self.robot, j, float(q), physicsClientId=cid)
            self._drive(q0)
        else:
            self._drive(np.zeros(2 * self.legs))
        self.q = self._angles()
        self.touch = self._touch()

    def step(self, targets: np.ndarray) -> tuple[float, StepInfo]:
        """One decision step (Sec. 5.1): drive the motors to ``targets`` (already clipped).

        Returns the reward (forward displacement of the body in cm) and what ended the step.
        """
        cid, robot, joints = self.client.id, self.robot, self.joints
        ph = self.phys
        arrive_tol, stall_tol = ph.arrive_tol, ph.stall_tol
        self._drive(targets)
        x0 = self.body_x()
        bits0 = sum(1 << i for i, t in enumerate(self.touch.tolist()) if t)
        goal = targets.tolist()
        q = q_prev = self.q.tolist()
        bits = bits0
        stalled = 0
        event = False
        n = 0
        # the substep loop runs on Python floats (a handful of joints: cheaper than numpy)
        while n < ph.max_substeps:
            p.stepSimulation(physicsClientId=cid)
            n += 1
            q = [s[0] for s in p.getJointStates(robot, joints, physicsClientId=cid)]
            bits = self._touch_bits()
            if bits != bits0:
                event = True  # a touch sensor changed on the way: stop here (Sec. 5.1)
                break
            if all(abs(a - b) < arrive_tol for a, b in zip(q, goal, strict=True)):
                break  # arrived
            still = all(abs(a - b) < stall_tol for a, b in zip(q, q_prev, strict=True))
            stalled = stalled + 1 if still else 0
            if stalled >= ph.stall_substeps:
                break  # blocked (e.g. a leg pressing on the ground): as far as it goes
            q_prev = q
        self.q, self.touch = np.array(q, dtype=np.float64), self._touch(bits)
        reward = (self.body_x() - x0) * 100.0  # centimetres
        return reward, StepInfo(substeps=n, event=event)

    def render(self, width: int = 320, height: int = 240) -> np.ndarray:
        """An RGB image ``uint8 [height, width, 3]`` following the body; ``ValueError`` for a
        size that is not an int >= 1, ``RuntimeError`` once closed."""
        width, height = check_image_size(width, height)
        if self.client.id < 0:
            raise closed_error(type(self).__name__)
        x, z, _ = self.body_pose()
        return tiny_render(self.client.id, (x, 0.0, 0.05), 0.5, 15.0, -12.0, width, height)

    def close(self) -> None:
        self.client.close()


class CrawlerEnv(BulletEnvBase):
    """Several-legged crawling robot (Sec. 5.1, Fig. 6) in PyBullet, as a TorchRL env.

    Observation (separate keys, Table 1: 3L dims): ``"joint_angles"`` (``Bounded`` float32
    ``[2L]``, hip/knee angles in rad, bounds = joint limits) and ``"touch"`` (``Binary`` float32
    ``[L]``, 1. = the leg's tip touches the ground).  Action ``"action"``: target joint angles,
    ``Bounded`` float32 ``[2L]`` (out-of-range targets are clipped to the limits).  One decision
    step drives the motors until the joints arrive, a touch sensor changes, the joints stall, or
    1 s passes; ``"reward"`` (float32 ``[1]``) = forward (+x) displacement of the body during
    the step in **cm**.  Continuing task: ``"terminated"`` stays False and only ``max_steps``
    (if given) sets ``"truncated"`` (``"done"`` = either; bool ``[1]`` each).  Extra keys, under
    ``"info"`` (diagnostics, not state): ``("info", "substeps")`` (int64 ``[1]``, physics
    substeps of 1/200 s with the default physics) and ``("info", "touch_event")`` (bool ``[1]``,
    a touch change ended the step).

    Args:
        legs: number of legs ``L``, one of 1, 2, 3, 4.
        seed: None or an int >= 0; seeds the draws of the noisy start poses (it matters only
            with ``init_noise`` > 0: the simulation itself has no randomness).
        max_steps: None (never truncated) or an int >= 1: ``"truncated"`` is set after that
            many decision steps since the last reset.
        device: the torch device of the specs and of the output tensors (the simulation runs
            on the CPU).
        init_noise: a float in ``[0, 1]``: each reset moves every joint of the start pose by
            uniform noise of up to ``init_noise`` × half its range, so the start stays within
            the joint limits; 0 restores the settled start pose exactly, without a draw.
        physics: the simulation settings, a
            :class:`~rrcc_torch.envs.crawler.CrawlerPhysics` (None: its defaults, a 1/200 s
            time step and 20 solver iterations).

    Raises:
        ValueError: ``legs``, ``seed``, ``max_steps`` or ``init_noise`` not as described above
            (checked before a PyBullet client opens).
        TypeError: ``physics`` is neither None nor a ``CrawlerPhysics``.

    Example:
        >>> from rrcc_torch.envs import CrawlerEnv
        >>> env = CrawlerEnv(legs=2, seed=0)
        >>> td = env.rollout(5)
        >>> td["next", "touch"].shape
        torch.Size([5, 2])
        >>> env.close()
    """

    def __init__(
        self,
        legs: int = 2,
        seed: int | None = None,
        max_steps: int | None = None,
        device: str | torch.device = "cpu",
        init_noise: float = 0.0,
        physics: CrawlerPhysics | None = None,
    ) -> None:
        legs = check_legs(legs)
        self.legs = legs
        self.init_noise = check_crawler_noise(init_noise)
        max_steps = check_max_steps(max_steps)  # before a client opens
        seed = check_seed(seed)
        physics = check_physics(physics)
        sim = CrawlerSim(legs, physics)
        super().__init__(sim, seed=seed, max_steps=max_steps, device=device)
        low = torch.as_tensor(sim.low, dtype=torch.float32)
        high = torch.as_tensor(sim.high, dtype=torch.float32)
        d = self.device
        self.observation_spec = Composite(
            joint_angles=Bounded(low, high, shape=(2 * legs,), dtype=torch.float32, device=d),
            touch=Binary(n=legs, shape=(legs,), dtype=torch.float32, device=d),
            info=Composite(
                substeps=Unbounded(shape=(1,), dtype=torch.int64, device=d),
                touch_event=Binary(n=1, shape=(1,), dtype=torch.bool, device=d),
                shape=(), device=d,
            ),
            shape=(),
            device=d,
        )
        self._finish_specs(low, high)

    event_key = "touch_event"

    def _observation(self) -> dict[str, torch.Tensor]:
        sim: CrawlerSim = self.sim
        return {
            "joint_angles": torch.as_tensor(sim.q, dtype=torch.float32).clamp_(
                self._low, self._high
            ),
            "touch": torch.as_tensor(sim.touch, dtype=torch.float32),
        }

    def _reset_sim(self) -> None:
        self.sim.reset_noisy(self._rng, self.init_noise)

    def render(self, width: int = 320, height: int = 240) -> np.ndarray:
        """A side view of the crawler that follows its body (PyBullet's TinyRenderer).

        Args:
            width: image width in pixels, an int >= 1.
            height: image height in pixels, an int >= 1.

        Returns:
            The RGB image, a NumPy ``uint8`` array ``[height, width, 3]``.

        Raises:
            ValueError: ``width`` or ``height`` is not an int >= 1.
            RuntimeError: the env is closed.

        Example:
            >>> from rrcc_torch.envs import CrawlerEnv
            >>> env = CrawlerEnv(legs=1)
            >>> image = env.render(width=64, height=48)
            >>> image.shape, image.dtype
            ((48, 64, 3), dtype('uint8'))
            >>> env.close()
        """
        return super().render(width, height)

