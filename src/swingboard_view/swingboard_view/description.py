"""The linkage as a robot description: URDF text and the frame of every link at a crank angle.

No rclpy here. Every position comes from :class:`swingboard_dynamics.Linkage` (the four-bar
closure is solved there, never here): :func:`link_transforms` turns one ``Linkage.solve`` pose into
the transforms of the URDF's tree.

Frames (REP-103 units; the linkage plane is the x-y plane of ``base_link``):

``world``
    z up (what 3D viewers expect).
``base_link``
    the frame at A of BoardState and swingboard_dynamics: x horizontal, y up, z towards the viewer;
    ``world -> base_link`` is a fixed +90 deg rotation about x, so the linkage stands upright.
``crank_link``
    at A, x along A->B (joint ``crank_joint``: the measured crank angle).
``coupler_link``
    at B, x along B->C (``coupler_joint``: passive).
``rocker_link``
    at D, x along D->C->E (``rocker_joint``: passive). The board is drawn on it.
``board_point``
    E, fixed on the rocker ``rocker + board_extension`` from D: its origin in ``base_link`` is
    BoardState's ``board_point_position``.

A URDF is a tree, so the loop's last joint C (coupler end = rocker point C) is not in it; the
transforms close it because they come from the solved pose.
"""
from __future__ import annotations

import argparse
import math
import sys
from typing import NamedTuple

WORLD = "world"
BASE = "base_link"
CRANK = "crank_link"
COUPLER = "coupler_link"
ROCKER = "rocker_link"
BOARD_POINT = "board_point"
CRANK_JOINT = "crank_joint"   # = swingboard_common.names.CRANK_JOINT (the driver's JointState name)

# world -> base_link: +90 deg about x (base_link's y up becomes world z).
_WORLD_ROTATION = (math.sin(math.pi / 4.0), 0.0, 0.0, math.cos(math.pi / 4.0))


class Transform(NamedTuple):
    """One parent -> child transform: translation (m) and rotation quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def _about_z(angle: float) -> tuple[float, float, float, float]:
    half = 0.5 * angle
    return (0.0, 0.0, math.sin(half), math.cos(half))


def link_transforms(linkage, crank_angle: float) -> list[Transform]:
    """Transforms of every link of the URDF tree at ``crank_angle`` (rad, unwrapped).

    Parameters
    ----------
    linkage : swingboard_dynamics.Linkage
        The bed's linkage; its ``solve`` gives the coupler and rocker angles.
    crank_angle : float
        Measured crank angle, rad.

    Returns
    -------
    list of Transform
        world->base_link, base_link->crank_link, crank_link->coupler_link, base_link->rocker_link,
        rocker_link->board_point.

    Raises
    ------
    ValueError
        The linkage cannot close at ``crank_angle``.
    """
    pose = linkage.solve(crank_angle)
    config = linkage.config
    ground_angle = config.ground_angle
    d_point = (config.ground * math.cos(ground_angle), config.ground * math.sin(ground_angle), 0.0)
    return [
        Transform(WORLD, BASE, (0.0, 0.0, 0.0), _WORLD_ROTATION),
        Transform(BASE, CRANK, (0.0, 0.0, 0.0), _about_z(ground_angle + crank_angle)),
        Transform(CRANK, COUPLER, (config.crank, 0.0, 0.0), _about_z(pose.coupler_angle - crank_angle)),
        Transform(BASE, ROCKER, d_point, _about_z(ground_angle + pose.rocker_angle)),
        Transform(ROCKER, BOARD_POINT, (config.rocker + config.board_extension, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
    ]


# --- composing transforms (for checks and tests) ------------------------------------------------
def _quat_multiply(q, r):
    x1, y1, z1, w1 = q
    x2, y2, z2, w2 = r
    return (w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
            w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2,
            w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2,
            w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2)


def rotate(q, v):
    """Vector ``v`` rotated by unit quaternion ``q`` (x, y, z, w)."""
    x, y, z, w = q
    vx, vy, vz = v
    # t = 2 q_vec x v ; v' = v + w t + q_vec x t
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return (vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz), vz + w * tz + (x * ty - y * tx))


def frame_in(transforms, frame: str, root: str = BASE):
    """(translation, rotation) of ``frame`` in ``root``, composed along the parent chain.

    Parameters
    ----------
    transforms : iterable of Transform-like
        Anything with ``parent``, ``child``, ``translation``, ``rotation``.
    """
    by_child = {t.child: t for t in transforms}
    chain = []
    while frame != root:
        if frame not in by_child:
            raise KeyError(f"no transform chain from {root} to {frame}")
        chain.append(by_child[frame])
        frame = by_child[frame].parent
    translation, rotation = (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)
    for step in reversed(chain):
        offset = rotate(rotation, step.translation)
        translation = tuple(a + b for a, b in zip(translation, offset))
        rotation = _quat_multiply(rotation, step.rotation)
    return translation, rotation


# --- URDF -----------------------------------------------------------------------------------------
def _f(value: float) -> str:
    return f"{value:.9g}"


def _bar(length: float, diameter: float, colour: str) -> str:
    """Visual of a round bar from the link's origin along its x axis."""
    return (f'    <visual>\n      <origin xyz="{_f(length / 2)} 0 0" rpy="0 {_f(math.pi / 2)} 0"/>\n'
            f'      <geometry><cylinder length="{_f(length)}" radius="{_f(diameter / 2)}"/></geometry>\n'
            f'      <material name="{colour}"/>\n    </visual>\n')


def urdf(config) -> str:
    """URDF of the linkage ``config`` (swingboard_dynamics.LinkageConfig), frames as above.

    The joints carry the same names and zero positions as the transforms of
    :func:`link_transforms`, so a robot_state_publisher fed with the three joint angles draws the
    same picture; the passive joints are ``continuous`` (crank, coupler) and ``revolute`` within the
    rocker's swing.
    """
    from swingboard_dynamics import Linkage

    linkage = Linkage(config)
    diameters = {name: float(getattr(config.links.get(name), "diameter", None) or 0.01)
                 for name in ("crank", "coupler", "rocker")}
    g = config.ground_angle
    rocker_length = config.rocker + config.board_extension
    board = config.board
    board_distance = board.distance if board is not None else config.rocker + config.board_extension / 2
    return f"""<?xml version="1.0"?>
<!-- The swingboard crank-rocker, generated by swingboard_view.description from the linkage design
     (swingboard-description; config/linkage.yaml gives description/urdf/swingboard.urdf).
     A URDF is a tree: the loop joint C (coupler end = rocker point C) is closed by the TF the
     linkage_state_publisher node computes through swingboard_dynamics. Lengths in m. -->
<robot name="swingboard">
  <material name="frame"><color rgba="0.45 0.45 0.5 1"/></material>
  <material name="crank"><color rgba="0.85 0.35 0.1 1"/></material>
  <material name="coupler"><color rgba="0.2 0.5 0.85 1"/></material>
  <material name="rocker"><color rgba="0.25 0.65 0.3 1"/></material>
  <material name="board"><color rgba="0.9 0.85 0.7 1"/></material>

  <link name="{WORLD}"/>
  <joint name="world_joint" type="fixed">
    <parent link="{WORLD}"/><child link="{BASE}"/>
    <origin xyz="0 0 0" rpy="{_f(math.pi / 2)} 0 0"/>
  </joint>

  <link name="{BASE}">
    <visual>
      <origin xyz="{_f(config.ground / 2 * math.cos(g))} {_f(config.ground / 2 * math.sin(g))} -0.02" rpy="0 {_f(math.pi / 2)} {_f(g)}"/>
      <geometry><cylinder length="{_f(config.ground)}" radius="0.008"/></geometry>
      <material name="frame"/>
    </visual>
  </link>

  <link name="{CRANK}">
{_bar(config.crank, diameters["crank"], "crank")}  </link>
  <joint name="{CRANK_JOINT}" type="continuous">
    <parent link="{BASE}"/><child link="{CRANK}"/>
    <origin xyz="0 0 0" rpy="0 0 {_f(g)}"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="{COUPLER}">
{_bar(config.coupler, diameters["coupler"], "coupler")}  </link>
  <joint name="coupler_joint" type="continuous">
    <parent link="{CRANK}"/><child link="{COUPLER}"/>
    <origin xyz="{_f(config.crank)} 0 0" rpy="0 0 0"/>
    <axis xyz="0 0 1"/>
  </joint>

  <link name="{ROCKER}">
{_bar(rocker_length, diameters["rocker"], "rocker")}    <visual>
      <origin xyz="{_f(board_distance)} 0 0.0" rpy="0 0 0"/>
      <geometry><box size="0.30 0.015 0.20"/></geometry>
      <material name="board"/>
    </visual>
  </link>
  <joint name="rocker_joint" type="revolute">
    <parent link="{BASE}"/><child link="{ROCKER}"/>
    <origin xyz="{_f(config.ground * math.cos(g))} {_f(config.ground * math.sin(g))} 0" rpy="0 0 {_f(g)}"/>
    <axis xyz="0 0 1"/>
    <limit lower="{_f(linkage.rocker_min)}" upper="{_f(linkage.rocker_max)}" effort="0" velocity="0"/>
  </joint>

  <link name="{BOARD_POINT}"/>
  <joint name="board_point_joint" type="fixed">
    <parent link="{ROCKER}"/><child link="{BOARD_POINT}"/>
    <origin xyz="{_f(rocker_length)} 0 0" rpy="0 0 0"/>
  </joint>
</robot>
"""


def load_linkage_config(path: str = ""):
    """The linkage design at ``path`` (YAML), or swingboard_dynamics' default when empty."""
    from swingboard_dynamics import default_config, load_config

    return load_config(path) if path else default_config()


def main(argv=None) -> int:
    """``swingboard-description [--config YAML] [--out FILE]``: write the URDF of a linkage design."""
    parser = argparse.ArgumentParser(prog="swingboard-description", description=main.__doc__)
    parser.add_argument("--config", default="", help="linkage design YAML (default: the shipped design)")
    parser.add_argument("--out", help="file to write (default: stdout)")
    args = parser.parse_args(argv)
    text = urdf(load_linkage_config(args.config))
    if args.out:
        with open(args.out, "w") as stream:
            stream.write(text)
    else:
        sys.stdout.write(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
