"""The multi-link redundant-arm reaching task of Sec. 5.2 (Fig. 11-12) as a TorchRL env.

Layout (all lengths in units of the arm's reach, 1 m): the arm's base is at the origin and it
starts stretched along +x.  A ring of obstacles (radius 0.55 to 0.75) surrounds the base, cut by
two slots: the *start slot* around 0 deg and the *goal slot* around 135 deg, with the goal (a
sphere) at radius 0.92 in the goal slot.  The stretched arm cannot turn (the ring blocks it), a
curled arm (reach < 0.55) turns freely, so the best reaches take three decision steps, curl,
rotate, extend, as in Fig. 11-12.  The slots are one-sided (they open clockwise of their axis):
the scripted curl is a zig-zag ("accordion") that stays inside that band while it folds/unfolds.

Stepping is kinematic: a decision step interpolates the joint angles linearly from the current
angles to the targets in substeps (no point of the arm moves more than ``max_travel`` = 0.1 per
substep, half the ring's thickness, so no obstacle is tunnelled through), sets each substep's
pose with ``resetJointStatesMultiDof`` and asks PyBullet's own collision detection
(``performCollisionDetection`` + ``getContactPoints``) for contacts.  At the first contact with an
obstacle the arm stops at the last contact-free substep (``collision`` = True); if the tip touches
the goal the episode terminates with reward 1.  Links of the arm do not collide with each other
(PyBullet's default for one multibody; think of the links as stacked in layers).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import pybullet as p
import torch
from torchrl.data import Binary, Bounded, Composite, Unbounded

from rrcc_torch.jit import njit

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
from ._urdf import ARM

LINKS_MIN = 2
LINKS_PAPER = (4, 8)
_MAX_LINKS = 32
_SAMPLES = 17  # poses sampled to size the substeps
# init_noise is in rad around the all-zero start: at most the smallest joint limit (the bends'
# 160 deg), so a noisy start never leaves the limits
NOISE_MAX = min(ARM["shoulder_limit"], ARM["bend_limit"])


@njit
def _largest_chord(q, targets, s, link):  # pragma: no cover - compiled
    """Largest distance a joint or the tip moves between neighbouring samples ``s`` of the
    joint-space line from ``q`` to ``targets`` (planar forward kinematics, links of ``link``)."""
    n_links = q.shape[0]
    prev = np.zeros((n_links, 2))
    cur = np.zeros((n_links, 2))
    best = 0.0
    for i in range(s.shape[0]):
        ang = 0.0
        x = 0.0
        y = 0.0
        for j in range(n_links):
            ang += q[j] + s[i] * (targets[j] - q[j])
            x += link * np.cos(ang)
            y += link * np.sin(ang)
            cur[j, 0] = x
            cur[j, 1] = y
        if i > 0:
            for j in range(n_links):
                d2 = (cur[j, 0] - prev[j, 0]) ** 2 + (cur[j, 1] - prev[j, 1]) ** 2
                if d2 > best:
                    best = d2
        prev[:, :] = cur
    return np.sqrt(best)


@njit
def _substep_count(q, targets, s, link, max_travel):  # pragma: no cover - compiled
    """Substeps of the interpolation from ``q`` to ``targets`` (see ``ArmSim.substeps_for``)."""
    travel = _largest_chord(q, targets, s, link) * (s.shape[0] - 1) * 1.1  # chord-vs-arc gap
    return max(1, int(np.ceil(travel / max_travel)))


@njit
def _substep_poses(q, targets, s, link, max_travel):  # pragma: no cover - compiled
    """Every substep's pose ``[n, K, 1]`` (``q + k delta`` with ``delta = (targets - q) / n``,
    the last one ``targets``), shaped as ``resetJointStatesMultiDof`` takes them, and delta."""
    n = _substep_count(q, targets, s, link, max_travel)
    delta = (targets - q) / n
    poses = np.empty((n, q.shape[0], 1))
    for k in range(n - 1):
        poses[k, :, 0] = q + (k + 1) * delta
    poses[n - 1, :, 0] = targets
    return poses, delta


@dataclass(frozen=True)
class ArmLayout:
    """Obstacle ring, slots and goal (angles in radians, lengths in units of the reach)."""

    ring_inner: float = 0.55
    ring_outer: float = 0.75
    start_axis: float = 0.0
    goal_axis: float = math.radians(135.0)
    goal_radius_pos: float = 0.92
    goal_size: float = 0.07
    margin: float = 0.05  # free band on the counter-clockwise side of each slot axis
    box_step_deg: float = 5.0  # angular size of the ring's boxes
    curl: float = math.radians(80.0)  # zig-zag half angle of the scripted curl
    max_travel: float = 0.1  # max displacement of any arm point per collision-checked substep


def check_layout(layout: Any) -> ArmLayout:
    """``layout``, or the default ``ArmLayout()`` for None; ``TypeError`` otherwise."""
    return check_settings(layout, ArmLayout, "layout")


def check_arm_noise(init_noise: float) -> float:
    """``init_noise`` (rad) as a float in ``[0, NOISE_MAX]`` (the bend limit, 160 deg), so the
    noisy start stays within the joint limits; ``ValueError`` naming the bound otherwise."""
    limit = f" (rad: the smallest joint limit, {math.degrees(NOISE_MAX):g} deg)"
    return check_noise(init_noise, NOISE_MAX, limit)


def _slot_width(links: int, lay: ArmLayout) -> float:
    """Clockwise half-width of a slot: the accordion's band where it crosses the ring."""
    ln = ARM["reach"] / links
    # the zig-zag with half angle a has length cos(a); it reaches the ring when cos(a) >= inner
    a = math.acos(lay.ring_inner)
    return ln * math.sin(a) + lay.margin


def arm_keyposes(links: int, layout: ArmLayout | None = None) -> tuple[np.ndarray, ...]:
    """The curl, rotate and extend targets of the three-step solution (Fig. 11-12).

    Curl: a zig-zag ("accordion") with half angle ``a = layout.curl`` along the start axis, on
    its clockwise side (joint 0 = axis - a, then bends +2a, -2a, +2a, ...); the linear path from
    the stretched arm to it only shortens the zig-zag along the axis.  Rotate: the same shape
    turned to the goal axis (reach < ring_inner, so it passes the ring).  Extend: straight along
    the goal axis; the tip meets the goal on the way.
    """
    lay = check_layout(layout)
    a = lay.curl
    bends = np.array([(2 * a if i % 2 == 0 else -2 * a) for i in range(links - 1)])
    curl = np.concatenate([[lay.start_axis - a], bends])
    rotated = np.concatenate([[lay.goal_axis - a], bends])
    extended = np.zeros(links)
    extended[0] = lay.goal_axis
    return curl, rotated, extended


def ring_boxes(links: int, lay: ArmLayout) -> list[tuple[float, float, float]]:
    """(x, y, yaw) of the ring's boxes, leaving out those that overlap a slot's band."""
    w_cw = _slot_width(links, lay)
    r_mid = 0.5 * (lay.ring_inner + lay.ring_outer)
    half_r = 0.5 * (lay.ring_outer - lay.ring_inner)
    half_t = lay.ring_outer * math.tan(math.radians(lay.box_step_deg) / 2) * 1.05
    boxes = []
    n = int(round(360.0 / lay.box_step_deg))
    for k in range(n):
        th = math.radians(k * lay.box_step_deg)
        corners = [
            ((r_mid + sr * half_r) * math.cos(th) - st * half_t * math.sin(th),
             (r_mid + sr * half_r) * math.sin(th) + st * half_t * math.cos(th))
            for sr in (-1, 1) for st in (-1, 1)
        ]
        blocked = False
        for axis in (lay.start_axis, lay.goal_axis):
            ca, sa = math.cos(axis), math.sin(axis)
            for x, y in corners:
                along, perp = x * ca + y * sa, -x * sa + y * ca
                if along > 0 and -w_cw <= perp <= lay.margin:
                    blocked = True
        if blocked:
            continue
        boxes.append((r_mid * math.cos(th), r_mid * math.sin(th), th))
    return boxes


class ArmSim:
    """PyBullet core of the arm task: kinematic, collision-checked joint interpolation."""

    def __init__(self, links: int, layout: ArmLayout | None = None) -> None:
        self.links = links
        self.lay = check_layout(layout)  # before the client opens
        lay = self.lay
        self.client = BulletClient()
        cid = self.client.id
        self.plane = load_plane(cid)
        self.arm = p.loadURDF(urdf_path("arm", links), useFixedBase=True, physicsClientId=cid)
        self.joints = list(range(links))
        self.tip_link = links  # the fixed "tip" sphere
        h = ARM["height"]
        # the floor is only drawn: no contacts between it and the arm
        for j in range(-1, links + 1):
            p.setCollisionFilterPair(self.arm, self.plane, j, -1, 0, physicsClientId=cid)
        half = [0.5 * (lay.ring_outer - lay.ring_inner),
                lay.ring_outer * math.tan(math.radians(lay.box_step_deg) / 2) * 1.05, 0.05]
        boxes = ring_boxes(links, lay)
        cols = p.createCollisionShapeArray(
            [p.GEOM_BOX] * len(boxes), halfExtents=[half] * len(boxes),
            collisionFramePositions=[[x, y, 0.0] for x, y, _ in boxes],
            collisionFrameOrientations=[p.getQuaternionFromEuler([0, 0, t]) for *_, t in boxes],
            physicsClientId=cid,
        )
        self.obstacles = p.createMultiBody(0, cols, -1, [0, 0, h], physicsClientId=cid)
        self._boxes, self._half, self._drawn = boxes, half, False
        gx = lay.goal_radius_pos * math.cos(lay.goal_axis)
        gy = lay.goal_radius_pos * math.sin(lay.goal_axis)
        self.goal_xy = np.array([gx, gy])
        gcol = p.createCollisionShape(p.GEOM_SPHERE, radius=lay.goal_size, physicsClientId=cid)
        gvis = p.createVisualShape(p.GEOM_SPHERE, radius=lay.goal_size,
                                   rgbaColor=[0.1, 0.75, 0.2, 0.9], physicsClientId=cid)
        self.goal = p.createMultiBody(0, gcol, gvis, [gx, gy, h], physicsClientId=cid)
        shoulder, bend = ARM["shoulder_limit"], ARM["bend_limit"]
        self.low = np.array([-shoulder] + [-bend] * (links - 1))
        self.high = -self.low
        ln = ARM["reach"] / links
        self._link = ln
        self._s = np.linspace(0.0, 1.0, _SAMPLES)
        self.q = np.zeros(links)
        self._set(self.q)

    def _set(self, q: np.ndarray) -> None:
        p.resetJointStatesMultiDof(
            self.arm, self.joints, q.reshape(-1, 1).tolist(), physicsClientId=self.client.id
        )

    def _contacts(self) -> tuple[bool, bool]:
        """(collided with an obstacle, tip touches the goal) at the current pose."""
        cid = self.client.id
        p.performCollisionDetection(physicsClientId=cid)
        return self._classify(p.getContactPoints(bodyA=self.arm, physicsClientId=cid))

    def _classify(self, found: tuple) -> tuple[bool, bool]:
        """(any contact with an obstacle, the tip among the goal's contacts) of ``found``."""
        hit = goal = False
        for c in found:
            if c[2] == self.obstacles:
                hit = True
            elif c[2] == self.goal and c[3] == self.tip_link:
                goal = True
        return hit, goal

    def reset(self, q0: np.ndarray | None = None) -> None:
        self.q = np.zeros(self.links) if q0 is None else np.asarray(q0, dtype=np.float64)
        self._set(self.q)

    def reset_noisy(self, rng: np.random.Generator, noise: float) -> None:
        """Back to the stretched start moved by uniform noise of ``noise`` rad per joint, kept
        collision-free (up to 100 draws, else the plain start; ``noise`` = 0: no draw)."""
        if noise > 0.0:
            for _ in range(100):
                self.reset(rng.uniform(-1.0, 1.0, size=self.links) * noise)
                if not self._contacts()[0]:
                    return
        self.reset()

    def substeps_for(self, targets: np.ndarray) -> int:
        """Substeps of the interpolation: no arm point travels more than ``max_travel`` in one.

        The planar forward kinematics of ``_SAMPLES`` poses along the joint-space line give each
        joint's (and the tip's) largest chord between neighbouring samples; link points move
        affinely between their end joints, so the largest speed is at a joint or the tip.  The
        path is cut so that the fastest point moves at most ``max_travel`` per substep (with
        10 % for the gap between chord and arc).
        """
        return _substep_count(self.q, np.asarray(targets, dtype=np.float64), self._s,
                              self._link, self.lay.max_travel)

    def step(self, targets: np.ndarray) -> tuple[float, StepInfo]:
        """One decision step (Sec. 5.2): move toward ``targets``; stop at a collision or goal."""
        q0 = self.q
        poses, delta = _substep_poses(q0, np.asarray(targets, dtype=np.float64), self._s,
                                      self._link, self.lay.max_travel)
        cid, arm, joints = self.client.id, self.arm, self.joints
        set_pose, detect, contacts = (p.resetJointStatesMultiDof, p.performCollisionDetection,
                                      p.getContactPoints)
        # the hot loop of the arm: three PyBullet calls per substep, _contacts() inlined
        for k, pose in enumerate(poses.tolist(), start=1):
            set_pose(arm, joints, pose, physicsClientId=cid)
            detect(physicsClientId=cid)
            found = contacts(bodyA=arm, physicsClientId=cid)
            if not found:
                continue
            hit, goal = self._classify(found)
            if hit:  # back to the last contact-free pose
                self.q = q0 + (k - 1) * delta
                self._set(self.q)
                return 0.0, StepInfo(substeps=k, event=True)
            if goal:
                self.q = poses[k - 1, :, 0].copy()
                return 1.0, StepInfo(substeps=k, event=False, terminated=True)
        self.q = poses[-1, :, 0].copy()
        return 0.0, StepInfo(substeps=len(poses), event=False)

    def tip_xy(self) -> np.ndarray:
        s = p.getLinkState(self.arm, self.tip_link, computeForwardKinematics=1,
                           physicsClientId=self.client.id)
        return np.array(s[4][:2])

    def _draw_ring(self) -> None:
        """Visual-only bodies for the ring, made on the first ``render()`` (cheap construction;
        ``createVisualShapeArray`` crashes pybullet 3.2.7 with this many shapes)."""
        cid, h = self.client.id, ARM["height"]
        half = [self._half[0], self._half[1] / 1.05, self._half[2]]  # no z-fighting overlaps
        vis = p.createVisualShape(p.GEOM_BOX, halfExtents=half,
                                  rgbaColor=[0.45, 0.45, 0.45, 1], physicsClientId=cid)
        for x, y, t in self._boxes:
            p.createMultiBody(0, -1, vis, [x, y, h], p.getQuaternionFromEuler([0, 0, t]),
                              physicsClientId=cid)
        self._drawn = True

    def render(self, width: int = 320, height: int = 320) -> np.ndarray:
        """An RGB image ``uint8 [height, width, 3]`` from above; ``ValueError`` for a size that
        is not an int >= 1, ``RuntimeError`` once closed."""
        width, height = check_image_size(width, height)
        if self.client.id < 0:
            raise closed_error(type(self).__name__)
        if not self._drawn:
            self._draw_ring()
        return tiny_render(self.client.id, (0.0, 0.0, 0.0), 3.0, 0.0, -89.0, width, height)

    def close(self) -> None:
        self.client.close()


def check_links(links: int) -> int:
    """``links`` as an int in ``[LINKS_MIN, 32]``; ``ValueError`` naming them otherwise."""
    count = whole(links)
    if count is None or not LINKS_MIN <= count <= _MAX_LINKS:
        raise ValueError(
            f"links must be an int in [{LINKS_MIN}, {_MAX_LINKS}] (the paper uses "
            f"{LINKS_PAPER}), got {links!r}"
        )
    return count


def arm_observation_spec(low: torch.Tensor, high: torch.Tensor, batch: tuple[int, ...],
                         device: torch.device) -> Composite:
    """Joint angles in ``[low, high]`` and the ``info`` entries, for a batch shape."""
    links = low.shape[-1]
    return Composite(
        joint_angles=Bounded(low, high, shape=(*batch, links), dtype=torch.float32,
                             device=device),
        info=Composite(
            substeps=Unbounded(shape=(*batch, 1), dtype=torch.int64, device=device),
            collision=Binary(n=1, shape=(*batch, 1), dtype=torch.bool, device=device),
            shape=batch, device=device,
        ),
        shape=batch, device=device,
    )


class ArmEnv(BulletEnvBase):
    """Planar K-link redundant arm reaching a goal behind obstacles (Sec. 5.2, Fig. 11-12).

    Observation ``"joint_angles"``: ``Bounded`` float32 ``[K]`` (rad; shoulder within +-pi,
    bends within +-160 deg).  Action ``"action"``: target angles, ``Bounded`` float32 ``[K]``,
    clipped to the limits.  A decision step moves the joints linearly toward the targets and
    stops at the first collision (PyBullet collision detection).  ``"reward"`` (float32 ``[1]``):
    1 when the tip reaches the goal (then ``"terminated"``; ``reset()`` puts the arm back at its
    start), else 0, so a step's reward counts goals reached.  ``"truncated"`` is set only by
    ``max_steps``; ``"done"`` = either (bool ``[1]`` each).  The best solutions take three steps
    (curl, rotate, extend; ``scripted.arm_solution``).  Extra keys, under ``"info"``:
    ``("info", "substeps")`` (int64 ``[1]``, collision-checked poses) and
    ``("info", "collision")`` (bool ``[1]``, a collision stopped the step).

    Args:
        links: number of equal links ``K`` (1 m of reach in all), an int in ``[2, 32]`` (the
            paper uses 4 and 8).
        seed: None or an int >= 0; seeds the draws of the noisy start poses (it matters only
            with ``init_noise`` > 0: the task itself has no randomness).
        max_steps: None (an episode ends only at the goal) or an int >= 1: ``"truncated"`` is
            set after that many decision steps since the last reset.
        device: the torch device of the specs and of the output tensors (the simulation runs
            on the CPU).
        init_noise: in rad, a float in ``[0, 160 deg]`` (2.793, the bend limit, so the start
            stays within the joint limits): each reset moves every joint of the stretched start
            by uniform noise of up to ``init_noise``, redrawn until the pose is collision-free
            (at most 100 draws, else the plain start); 0 gives the stretched start, without a
            draw.
        layout: the obstacle ring, slots and goal, an :class:`~rrcc_torch.envs.arm.ArmLayout`
            (None: its defaults, the ring from radius 0.55 to 0.75, the goal slot at 135 deg
            and the goal at radius 0.92).

    Raises:
        ValueError: ``links``, ``seed``, ``max_steps`` or ``init_noise`` not as described above
            (checked before a PyBullet client opens).
        TypeError: ``layout`` is neither None nor an ``ArmLayout``.

    Example:
        >>> import torch
        >>> from rrcc_torch.envs import ArmEnv
        >>> from rrcc_torch.envs.scripted import arm_solution
        >>> env = ArmEnv(links=4)
        >>> td = env.reset()
        >>> for target in arm_solution(4):
        ...     td["action"] = torch.as_tensor(target, dtype=torch.float32)
        ...     td = env.step(td)["next"]
        >>> bool(td["terminated"]), float(td["reward"])
        (True, 1.0)
        >>> env.close()
    """

    event_key = "collision"

    def __init__(
        self,
        links: int = 4,
        seed: int | None = None,
        max_steps: int | None = None,
        device: str | torch.device = "cpu",
        init_noise: float = 0.0,
        layout: ArmLayout | None = None,
    ) -> None:
        links = check_links(links)
        self.links = links
        self.init_noise = check_arm_noise(init_noise)
        max_steps = check_max_steps(max_steps)  # before a client opens
        seed = check_seed(seed)
        layout = check_layout(layout)
        sim = ArmSim(links, layout)
        super().__init__(sim, seed=seed, max_steps=max_steps, device=device)
        low = torch.as_tensor(sim.low, dtype=torch.float32)
        high = torch.as_tensor(sim.high, dtype=torch.float32)
        self.observation_spec = arm_observation_spec(low, high, (), self.device)
        self._finish_specs(low, high)

    def _observation(self) -> dict[str, torch.Tensor]:
        q = torch.as_tensor(self.sim.q, dtype=torch.float32)
        return {"joint_angles": q.clamp_(self._low, self._high)}

    def _reset_sim(self) -> None:
        self.sim.reset_noisy(self._rng, self.init_noise)

    def render(self, width: int = 320, height: int = 320) -> np.ndarray:
        """A top view of the arm, the obstacle ring and the goal (PyBullet's TinyRenderer).

        Args:
            width: image width in pixels, an int >= 1.
            height: image height in pixels, an int >= 1.

        Returns:
            The RGB image, a NumPy ``uint8`` array ``[height, width, 3]``.

        Raises:
            ValueError: ``width`` or ``height`` is not an int >= 1.
            RuntimeError: the env is closed.

        Example:
            >>> from rrcc_torch.envs import ArmEnv
            >>> env = ArmEnv(links=4)
            >>> env.render(width=64, height=64).shape
            (64, 64, 3)
            >>> env.close()
        """
        return super().render(width, height)
