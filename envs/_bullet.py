"""Shared PyBullet helpers: one DIRECT client per env, URDF lookup, TinyRenderer images."""

from __future__ import annotations

import math
import os
import tempfile
from pathlib import Path

import numpy as np
import pybullet as p

from ._urdf import ASSETS, COMMITTED, asset_name, render_text


class BulletClient:
    """Owns one PyBullet physics client in DIRECT mode (no GUI, no shared memory).

    Every call goes through ``self.id`` (``physicsClientId``), so many envs can live in one
    process.  ``close()`` is idempotent and also runs on garbage collection.
    """

    def __init__(self) -> None:
        self.id: int = p.connect(p.DIRECT)
        if self.id < 0:
            raise RuntimeError("pybullet could not open a DIRECT physics client")

    @property
    def connected(self) -> bool:
        return self.id >= 0 and p.isConnected(physicsClientId=self.id)

    def close(self) -> None:
        if self.id >= 0:
            try:
                if p.isConnected(physicsClientId=self.id):
                    p.disconnect(physicsClientId=self.id)
            finally:
                self.id = -1

    def __del__(self) -> None:  # guarded: the module may be half torn down at exit
        try:
            self.close()
        except Exception:
            pass


_TMP: dict[tuple[str, int], Path] = {}


def urdf_path(kind: str, n: int) -> str:
    """Path of the URDF for ``kind`` ('crawler' | 'arm') with ``n`` legs/links.

    The paper's variants ship as files in ``envs/assets``; any other count is rendered once per
    process into a temporary directory.
    """
    if n in COMMITTED[kind]:
        path = ASSETS / asset_name(kind, n)
        if path.exists():
            return str(path)
    key = (kind, n)
    if key not in _TMP:
        fd, name = tempfile.mkstemp(prefix=f"rrcc_{kind}{n}_", suffix=".urdf")
        with os.fdopen(fd, "w") as fh:
            fh.write(render_text(kind, n))
        _TMP[key] = Path(name)
    return str(_TMP[key])


def tiny_render(
    cid: int,
    target: tuple[float, float, float],
    distance: float,
    yaw: float,
    pitch: float,
    width: int,
    height: int,
) -> np.ndarray:
    """An ``uint8 [height, width, 3]`` RGB image from PyBullet's CPU TinyRenderer."""
    view = p.computeViewMatrixFromYawPitchRoll(
        cameraTargetPosition=target, distance=distance, yaw=yaw, pitch=pitch, roll=0.0,
        upAxisIndex=2, physicsClientId=cid,
    )
    proj = p.computeProjectionMatrixFOV(
        fov=45.0, aspect=width / height, nearVal=0.01, farVal=20.0, physicsClientId=cid
    )
    _, _, rgba, _, _ = p.getCameraImage(
        width, height, viewMatrix=view, projectionMatrix=proj,
        renderer=p.ER_TINY_RENDERER, lightDirection=[1.0, -1.0, 2.0], shadow=0,
        physicsClientId=cid,
    )
    img = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    return np.ascontiguousarray(img[..., :3])


def load_plane(cid: int, size: float = 20.0, z: float = 0.0) -> int:
    """A static ground plane at height ``z`` drawn as a slab (no pybullet_data needed)."""
    col = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=cid)
    vis = p.createVisualShape(
        p.GEOM_BOX, halfExtents=[size, size, 0.05], rgbaColor=[0.85, 0.85, 0.8, 1],
        visualFramePosition=[0, 0, -0.05], physicsClientId=cid,
    )
    return p.createMultiBody(0, col, vis, [0, 0, z], physicsClientId=cid)


def deg(x: float) -> float:
    return x * 180.0 / math.pi
