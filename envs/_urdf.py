"""URDF text for the crawler (Sec. 5.1) and the redundant arm (Sec. 5.2).

One generator per robot renders the model for any leg/link count.  The paper's variants are
committed, rendered, in ``envs/assets/`` (``crawler_legs{1..4}.urdf``, ``arm_links{4,8}.urdf``)
so that a user can open and inspect them; ``tests/test_envs_assets.py`` checks that they are
up to date with the generators (re-render them with ``python -m rrcc_torch.envs._urdf``).
Other counts (arm with K != 4, 8) are rendered into a temporary file on demand.

Why a template rather than hand-written files: the variants differ only in how many identical
legs/links they carry, so a generator keeps every variant consistent (same link sizes, same
limits, same inertias) and lets the arm take any K >= 2.
"""

from __future__ import annotations

import math
from pathlib import Path

ASSETS = Path(__file__).resolve().parent / "assets"

# ----------------------------------------------------------------------------------------------
# Crawler geometry (metres, kilograms).  A bridge-shaped body: a top plate resting on a front and
# a rear skid; the legs hang from the plate into the gap between the skids, side by side along y
# (Fig. 6: the legs are "arranged in parallel").  Every leg has a hip and a knee (pitch joints,
# axis y) and a touch sensor (a sphere) at its tip.  Hip angle 0 = upper leg pointing down.
# ----------------------------------------------------------------------------------------------
CRAWLER = {
    "body_length": 0.24,  # along x
    "leg_pitch": 0.05,  # spacing of the legs along y
    "plate_thickness": 0.02,
    "hip_height": 0.06,  # hip axis above the ground when the skids rest on it
    "skid_length": 0.04,  # along x, one at each end of the body
    "upper": 0.04,  # hip -> knee
    "lower": 0.04,  # knee -> tip centre
    "tip_radius": 0.008,
    "knee_radius": 0.008,
    "body_mass": 0.3,
    "leg_mass": 0.05,  # per link
    "hip_limit": math.radians(60.0),  # symmetric limits keep the robot mirror-symmetric, so a
    "knee_limit": math.radians(120.0),  # uniform random policy has zero expected drift
    "effort": 3.0,  # N m
    "velocity": 8.0,  # rad/s, motor speed limit
}


def _inertia_box(m: float, sx: float, sy: float, sz: float) -> str:
    ixx = m * (sy * sy + sz * sz) / 12.0
    iyy = m * (sx * sx + sz * sz) / 12.0
    izz = m * (sx * sx + sy * sy) / 12.0
    return f'<inertia ixx="{ixx:.6g}" iyy="{iyy:.6g}" izz="{izz:.6g}" ixy="0" ixz="0" iyz="0"/>'


def _tiny_link(name: str) -> str:
    return (
        f'  <link name="{name}"><inertial><mass value="0.001"/>'
        '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial></link>\n'
    )


def crawler_urdf(legs: int) -> str:
    """URDF of a crawler with ``legs`` legs; the body moves in the x-z plane (planar root)."""
    g = CRAWLER
    width = g["leg_pitch"] * legs + 0.02
    L, T, H = g["body_length"], g["plate_thickness"], g["hip_height"]
    skid_h = H  # skids span from the ground to the plate's underside
    parts = ['<?xml version="1.0"?>\n', f'<robot name="crawler_{legs}leg">\n']
    # Planar root (x slide, z slide, pitch), as MuJoCo's planar walkers: the paper's crawler is a
    # side-view robot, so it must not roll over sideways or yaw.  These joints are passive.
    parts.append(_tiny_link("world"))
    parts.append(_tiny_link("root_x"))
    parts.append(_tiny_link("root_z"))
    parts.append(
        '  <joint name="slide_x" type="prismatic"><parent link="world"/><child link="root_x"/>'
        '<axis xyz="1 0 0"/><limit lower="1" upper="-1" effort="0" velocity="1000"/>'
        "</joint>\n"
        '  <joint name="slide_z" type="prismatic"><parent link="root_x"/><child link="root_z"/>'
        '<axis xyz="0 0 1"/><limit lower="-1" upper="10" effort="0" velocity="1000"/></joint>\n'
        '  <joint name="pitch" type="continuous"><parent link="root_z"/><child link="body"/>'
        '<axis xyz="0 1 0"/></joint>\n'
    )
    # Body frame: on the ground, at the middle of the body; the hips are at (0, y_i, H).
    plate_z = H + T / 2
    skid_x = L / 2 - g["skid_length"] / 2
    body = [f'  <link name="body"><inertial><origin xyz="0 0 {plate_z:.4f}"/>'
            f'<mass value="{g["body_mass"]}"/>{_inertia_box(g["body_mass"], L, width, H)}'
            "</inertial>\n"]
    boxes = [(0.0, plate_z, L, T), (skid_x, skid_h / 2, g["skid_length"], skid_h),
             (-skid_x, skid_h / 2, g["skid_length"], skid_h)]
    for kind in ("visual", "collision"):
        for x, z, sx, sz in boxes:
            colour = '<material name="body"><color rgba="0.25 0.45 0.8 1"/></material>'
            body.append(
                f'    <{kind}><origin xyz="{x:.4f} 0 {z:.4f}"/><geometry>'
                f'<box size="{sx:.4f} {width:.4f} {sz:.4f}"/></geometry>'
                f'{colour if kind == "visual" else ""}</{kind}>\n'
            )
    body.append("  </link>\n")
    parts.extend(body)
    m, up, lo = g["leg_mass"], g["upper"], g["lower"]
    for i in range(legs):
        y = (i - (legs - 1) / 2) * g["leg_pitch"]
        parts.append(
            f'  <joint name="hip{i}" type="revolute"><parent link="body"/>'
            f'<child link="upper{i}"/><origin xyz="0 {y:.4f} {H:.4f}"/><axis xyz="0 1 0"/>'
            f'<limit lower="{-g["hip_limit"]:.6f}" upper="{g["hip_limit"]:.6f}" '
            f'effort="{g["effort"]}" velocity="{g["velocity"]}"/></joint>\n'
            f'  <link name="upper{i}"><inertial><origin xyz="0 0 {-up / 2:.4f}"/>'
            f'<mass value="{m}"/>{_inertia_box(m, 0.01, 0.01, up)}</inertial>\n'
            f'    <visual><origin xyz="0 0 {-up / 2:.4f}"/><geometry>'
            f'<box size="0.008 0.008 {up:.4f}"/></geometry>'
            '<material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>\n'
            f'    <collision><origin xyz="0 0 {-up:.4f}"/><geometry>'
            f'<sphere radius="{g["knee_radius"]}"/></geometry></collision>\n'
            "  </link>\n"
            f'  <joint name="knee{i}" type="revolute"><parent link="upper{i}"/>'
            f'<child link="lower{i}"/><origin xyz="0 0 {-up:.4f}"/><axis xyz="0 1 0"/>'
            f'<limit lower="{-g["knee_limit"]:.6f}" upper="{g["knee_limit"]:.6f}" '
            f'effort="{g["effort"]}" velocity="{g["velocity"]}"/></joint>\n'
            f'  <link name="lower{i}"><inertial><origin xyz="0 0 {-lo / 2:.4f}"/>'
            f'<mass value="{m}"/>{_inertia_box(m, 0.01, 0.01, lo)}</inertial>\n'
            f'    <visual><origin xyz="0 0 {-lo / 2:.4f}"/><geometry>'
            f'<box size="0.007 0.007 {lo:.4f}"/></geometry>'
            '<material name="leg"><color rgba="0.9 0.55 0.1 1"/></material></visual>\n'
            f'    <visual><origin xyz="0 0 {-lo:.4f}"/><geometry>'
            f'<sphere radius="{g["tip_radius"]}"/></geometry>'
            '<material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>\n'
            f'    <collision><origin xyz="0 0 {-lo:.4f}"/><geometry>'
            f'<sphere radius="{g["tip_radius"]}"/></geometry></collision>\n'
            "  </link>\n"
        )
    parts.append("</robot>\n")
    return "".join(parts)


# ----------------------------------------------------------------------------------------------
# Redundant arm (Sec. 5.2): K equal links of total reach ARM["reach"], in the horizontal x-y
# plane, revolute joints about z.  Joint 0 (shoulder) turns the whole arm; the others bend it.
# ----------------------------------------------------------------------------------------------
ARM = {
    "reach": 1.0,
    "link_radius": 0.02,
    "height": 0.05,  # the arm plane's height above the floor
    "shoulder_limit": math.pi,
    "bend_limit": math.radians(160.0),
}


def arm_urdf(links: int) -> str:
    """URDF of a planar arm with ``links`` links; the base is fixed at the origin."""
    a = ARM
    ln = a["reach"] / links
    r, h = a["link_radius"], a["height"]
    parts = ['<?xml version="1.0"?>\n', f'<robot name="arm_{links}link">\n',
             '  <link name="base"><inertial><mass value="1"/>'
             '<inertia ixx="0.01" iyy="0.01" izz="0.01" ixy="0" ixz="0" iyz="0"/></inertial>'
             '<visual>'
             '<origin xyz="0 0 0.025"/><geometry>'
             '<cylinder radius="0.05" length="0.05"/></geometry>'
             '<material name="base"><color rgba="0.2 0.2 0.2 1"/></material></visual></link>\n']
    parent = "base"
    for i in range(links):
        lim = a["shoulder_limit"] if i == 0 else a["bend_limit"]
        origin = f"0 0 {h:.4f}" if i == 0 else f"{ln:.6f} 0 0"
        shade = 0.35 + 0.5 * i / max(links - 1, 1)
        parts.append(
            f'  <joint name="j{i}" type="revolute"><parent link="{parent}"/>'
            f'<child link="link{i}"/><origin xyz="{origin}"/><axis xyz="0 0 1"/>'
            f'<limit lower="{-lim:.6f}" upper="{lim:.6f}" effort="10" velocity="10"/></joint>\n'
            f'  <link name="link{i}"><inertial><origin xyz="{ln / 2:.6f} 0 0"/>'
            f'<mass value="0.1"/>{_inertia_box(0.1, ln, 2 * r, 2 * r)}</inertial>\n'
            f'    <visual><origin xyz="{ln / 2:.6f} 0 0"/><geometry>'
            f'<box size="{ln:.6f} {2 * r:.4f} {2 * r:.4f}"/></geometry>'
            f'<material name="l{i}"><color rgba="{shade:.2f} {shade:.2f} 0.95 1"/>'
            "</material></visual>\n"
            f'    <visual><geometry><cylinder radius="{r * 1.2:.4f}" length="{2.4 * r:.4f}"/>'
            '</geometry><material name="joint"><color rgba="0 0 0 1"/></material></visual>\n'
            f'    <collision><origin xyz="{ln / 2:.6f} 0 0"/><geometry>'
            f'<box size="{ln:.6f} {2 * r:.4f} {2 * r:.4f}"/></geometry></collision>\n'
            "  </link>\n"
        )
        parent = f"link{i}"
    # end-effector: a fixed sphere at the last link's tip; only it can touch the goal
    parts.append(
        f'  <joint name="tip" type="fixed"><parent link="{parent}"/><child link="tip"/>'
        f'<origin xyz="{ln:.6f} 0 0"/></joint>\n'
        '  <link name="tip"><inertial><mass value="0.01"/>'
        '<inertia ixx="1e-6" iyy="1e-6" izz="1e-6" ixy="0" ixz="0" iyz="0"/></inertial>\n'
        f'    <visual><geometry><sphere radius="{r * 1.3:.4f}"/></geometry>'
        '<material name="tip"><color rgba="0.85 0.1 0.1 1"/></material></visual>\n'
        f'    <collision><geometry><sphere radius="{r:.4f}"/></geometry></collision>\n'
        "  </link>\n</robot>\n"
    )
    return "".join(parts)


def asset_name(kind: str, n: int) -> str:
    """File name of a committed variant: ``crawler_legs2.urdf``, ``arm_links8.urdf``."""
    return f"crawler_legs{n}.urdf" if kind == "crawler" else f"arm_links{n}.urdf"


COMMITTED = {"crawler": (1, 2, 3, 4), "arm": (4, 8)}


def render_text(kind: str, n: int) -> str:
    return crawler_urdf(n) if kind == "crawler" else arm_urdf(n)


def write_assets() -> None:
    """Re-render the committed URDF files of the paper's variants into ``envs/assets/``."""
    ASSETS.mkdir(exist_ok=True)
    for kind, counts in COMMITTED.items():
        for n in counts:
            (ASSETS / asset_name(kind, n)).write_text(render_text(kind, n))


if __name__ == "__main__":
    write_assets()
