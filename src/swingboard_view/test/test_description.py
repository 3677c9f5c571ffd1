"""URDF and link transforms of the linkage: every position from swingboard_dynamics, the loop closed."""
import math
import pathlib
import xml.etree.ElementTree as ElementTree

import numpy as np
import pytest

from swingboard_dynamics import Linkage, default_config
from swingboard_view import description
from swingboard_view.description import (BASE, BOARD_POINT, COUPLER, CRANK, ROCKER, WORLD, frame_in,
                                         link_transforms, rotate, urdf)

PACKAGE = pathlib.Path(__file__).resolve().parents[1]
CRANK_ANGLES = [0.0, 0.3, 1.0, 2.5, math.pi, 4.4, -7.0, 25.3]


@pytest.fixture(scope="module")
def linkage():
    return Linkage(default_config())


@pytest.mark.parametrize("crank_angle", CRANK_ANGLES)
def test_board_point_frame_is_the_dynamics_board_point(linkage, crank_angle):
    transforms = link_transforms(linkage, crank_angle)
    (x, y, z), _ = frame_in(transforms, BOARD_POINT)
    position, _, _ = linkage.board_point_motion(crank_angle, 0.0, 0.0)
    assert abs(x - position[0]) <= 1e-12 and abs(y - position[1]) <= 1e-12 and z == 0.0


@pytest.mark.parametrize("crank_angle", CRANK_ANGLES)
def test_the_loop_closes_at_c_and_the_pins_are_the_solved_pose(linkage, crank_angle):
    transforms = link_transforms(linkage, crank_angle)
    pose = linkage.solve(crank_angle)
    config = linkage.config
    b_point, coupler_rotation = frame_in(transforms, COUPLER)
    c_from_coupler = np.add(b_point, rotate(coupler_rotation, (config.coupler, 0.0, 0.0)))
    d_point, rocker_rotation = frame_in(transforms, ROCKER)
    c_from_rocker = np.add(d_point, rotate(rocker_rotation, (config.rocker, 0.0, 0.0)))
    assert np.abs(c_from_coupler - c_from_rocker).max() < 1e-9
    np.testing.assert_allclose(b_point[:2], pose.B, atol=1e-12)
    np.testing.assert_allclose(c_from_rocker[:2], pose.C, atol=1e-9)


def test_ground_angle_tilts_the_whole_linkage():
    config = default_config().with_lengths(ground_angle=0.2)
    linkage = Linkage(config)
    transforms = link_transforms(linkage, 1.1)
    (x, y, _), _ = frame_in(transforms, BOARD_POINT)
    position, _, _ = linkage.board_point_motion(1.1, 0.0, 0.0)
    assert abs(x - position[0]) <= 1e-12 and abs(y - position[1]) <= 1e-12


def test_world_is_z_up_with_the_linkage_upright(linkage):
    transforms = link_transforms(linkage, 0.0)
    (x, y, z), _ = frame_in(transforms, BOARD_POINT, root=WORLD)
    (bx, by, bz), _ = frame_in(transforms, BOARD_POINT, root=BASE)
    assert (x, z) == pytest.approx((bx, by)) and y == pytest.approx(-bz)


def test_a_pose_that_cannot_close_raises(linkage):
    with pytest.raises(ValueError):
        link_transforms(linkage, math.nan)


def test_urdf_is_a_tree_with_every_transformed_link_and_the_configured_lengths(linkage):
    root = ElementTree.fromstring(urdf(default_config()))
    links = {element.get("name") for element in root.findall("link")}
    assert links == {WORLD, BASE, CRANK, COUPLER, ROCKER, BOARD_POINT}
    joints = {element.get("name"): element for element in root.findall("joint")}
    children = [joint.find("child").get("link") for joint in joints.values()]
    assert sorted(children) == sorted(links - {WORLD})          # a tree: one parent per link
    for transform in link_transforms(linkage, 0.7):
        joint = next(j for j in joints.values() if j.find("child").get("link") == transform.child)
        assert joint.find("parent").get("link") == transform.parent
    config = default_config()
    assert joints["coupler_joint"].find("origin").get("xyz").split()[0] == f"{config.crank:.9g}"
    assert joints["board_point_joint"].find("origin").get("xyz").split()[0] == \
        f"{config.rocker + config.board_extension:.9g}"
    assert joints["crank_joint"].get("type") == "continuous"


def test_shipped_urdf_is_the_generators_output_for_the_shipped_design():
    shipped = (PACKAGE / "description" / "urdf" / "swingboard.urdf").read_text()
    assert shipped == urdf(default_config()), "regenerate: swingboard-description --out description/urdf/swingboard.urdf"


def test_cli_writes_the_urdf(tmp_path, capsys):
    out = tmp_path / "bed.urdf"
    assert description.main(["--out", str(out)]) == 0
    assert out.read_text() == urdf(default_config())
