"""The URDF of `arm-cli urdf` loaded in Pinocchio and Robotics Toolbox agrees with arm-core:
forward kinematics, mass matrix and gravity torques at random configurations, to 1e-9."""

import numpy as np
import pinocchio as pin
import pytest
import roboticstoolbox as rtb
from roboticstoolbox.models.URDF.URDFRobot import URDF_file

from armcli_helper import evaluate, run

TOL = 1e-9
JOINTS = ["joint1", "joint2", "joint3", "joint4"]
LINKS = ["link1", "link2", "link3", "link4"]


@pytest.fixture(scope="module")
def urdf_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("urdf") / "dtu_arm.urdf"
    run("urdf", "--out", str(path))
    return path


@pytest.fixture(scope="module")
def configs():
    rng = np.random.default_rng(6)
    lo = np.array([-2.6, 0.0, -2.2, -2.2])
    hi = np.array([2.6, np.pi, 2.2, 2.2])
    qs = lo + (hi - lo) * rng.random((12, 4))
    return qs, evaluate(qs)


def rz(angle):
    c, s = np.cos(angle), np.sin(angle)
    t = np.eye(4)
    t[:2, :2] = [[c, -s], [s, c]]
    return t


def test_urdf_limits_and_tree(urdf_path):
    model = pin.buildModelFromUrdf(str(urdf_path))
    assert model.nq == 4
    assert list(model.names)[1:] == JOINTS
    np.testing.assert_allclose(model.lowerPositionLimit, [-2.6, 0.0, -2.2, -2.2])
    np.testing.assert_allclose(model.upperPositionLimit, [2.6, np.pi, 2.2, 2.2])
    for name in ["flange", "stylus_tip", "camera", "camera_optical"]:
        assert model.existFrame(name), name
    # Mass of the arm: 60 + 80 + 80 + 40 g (spec/ARM.md).
    assert sum(i.mass for i in model.inertias) == pytest.approx(0.26, abs=1e-12)


def test_pinocchio_matches_arm_core(urdf_path, configs):
    qs, ref = configs
    model = pin.buildModelFromUrdf(str(urdf_path))
    model.gravity.linear = np.array([0.0, 0.0, -9.81])
    data = model.createData()
    for q, r in zip(qs, ref):
        pin.framesForwardKinematics(model, data, q)
        tip = data.oMf[model.getFrameId("stylus_tip")].homogeneous
        np.testing.assert_allclose(tip, r["stylus"], atol=TOL)
        cam = data.oMf[model.getFrameId("camera")].homogeneous
        np.testing.assert_allclose(cam, r["camera"], atol=TOL)
        opt = data.oMf[model.getFrameId("camera_optical")].homogeneous
        np.testing.assert_allclose(opt, r["camera_optical"], atol=TOL)
        np.testing.assert_allclose(
            data.oMf[model.getFrameId("flange")].homogeneous, r["frames"][4], atol=TOL
        )
        # DH frame j is link j+1's frame turned back by q_(j+1).
        for j in range(1, 4):
            link = data.oMf[model.getFrameId(LINKS[j])].homogeneous
            np.testing.assert_allclose(link @ rz(-q[j]), r["frames"][j], atol=TOL)
        m = pin.crba(model, data, q)
        m = np.triu(m) + np.triu(m, 1).T
        np.testing.assert_allclose(m, r["mass_matrix"], atol=TOL)
        g = pin.computeGeneralizedGravity(model, data, q)
        np.testing.assert_allclose(g, r["gravity"], atol=TOL)
        # The gravity torques are not trivially zero (the test can fail).
        assert np.abs(g).max() > 1e-3


def test_robotics_toolbox_matches_arm_core(urdf_path, configs):
    qs, ref = configs
    links, name, *_ = URDF_file(str(urdf_path))
    robot = rtb.Robot(links, name=name)
    assert robot.n == 4
    robot.gravity = [0.0, 0.0, -9.81]
    for q, r in zip(qs, ref):
        np.testing.assert_allclose(
            robot.fkine(q, end="stylus_tip").A, r["stylus"], atol=TOL
        )
        np.testing.assert_allclose(robot.fkine(q, end="camera").A, r["camera"], atol=TOL)
        np.testing.assert_allclose(robot.inertia(q), r["mass_matrix"], atol=TOL)
        np.testing.assert_allclose(robot.gravload(q), r["gravity"], atol=TOL)
