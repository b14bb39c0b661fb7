"""The Pinocchio robot: limits read once from the MJCF, joint helpers, input validation."""

import xml.etree.ElementTree as ET

import numpy as np
import pytest

from rosebot.control.errors import ControlError
from rosebot.control.frames import ARM_JOINTS, arm_mjcf_path
from rosebot.control.robot import (
    CutterGeometry,
    MotionLimits,
    Robot,
    load_cutter_geometry,
    load_motion_limits,
    read_custom_numerics,
)


@pytest.fixture(scope="module")
def robot():
    return Robot()


def _xml_numeric(name):
    for el in ET.parse(arm_mjcf_path()).getroot().iter("numeric"):
        if el.get("name") == name:
            return np.array([float(x) for x in el.get("data").split()])
    raise KeyError(name)


def test_limits_come_from_the_mjcf(robot):
    lim = load_motion_limits()
    assert np.array_equal(lim.v_max, _xml_numeric("rosebot/max_velocity"))
    assert np.array_equal(lim.a_max, _xml_numeric("rosebot/max_acceleration"))
    assert np.array_equal(lim.j_max, _xml_numeric("rosebot/max_jerk"))
    assert lim.control_rate_hz == _xml_numeric("rosebot/control_rate_hz")[0]
    assert lim.dt == pytest.approx(1 / lim.control_rate_hz)
    # joint ranges: the elbow's own +-pi, the others the class default +-2pi
    assert lim.q_max[2] == pytest.approx(3.1415) and lim.q_max[0] == pytest.approx(6.28319)
    assert np.array_equal(lim.q_min, -lim.q_max)
    cut = load_cutter_geometry()
    assert cut.jaw_opening_m == _xml_numeric("rosebot/jaw_opening")[0]
    assert (cut.jaw_open_rad, cut.jaw_closed_rad) == tuple(_xml_numeric("rosebot/jaw_open_closed"))
    assert np.array_equal(robot.limits.j_max, lim.j_max)
    assert set(read_custom_numerics()) >= {"max_velocity", "jaw_opening"}


def test_model_is_the_six_arm_joints(robot):
    assert robot.model.nq == 6
    assert tuple(robot.model.names[1:]) == ARM_JOINTS


def test_motion_limits_are_validated():
    good = load_motion_limits()
    with pytest.raises(ControlError, match="v_max"):
        MotionLimits(good.q_min, good.q_max, -good.v_max, good.a_max, good.j_max, 500.0)
    with pytest.raises(ControlError, match="q_min"):
        MotionLimits(good.q_max, good.q_min, good.v_max, good.a_max, good.j_max, 500.0)
    with pytest.raises(ControlError, match="6 finite"):
        MotionLimits(good.q_min[:5], good.q_max, good.v_max, good.a_max, good.j_max, 500.0)
    with pytest.raises(ControlError, match="factor"):
        good.scaled(1.5)
    assert np.allclose(good.scaled(0.5).v_max, good.v_max / 2)
    with pytest.raises(ControlError, match="jaw_closed_rad"):
        CutterGeometry(0.014, 0.4, 0.1)


def test_bad_inputs_name_the_argument(robot):
    with pytest.raises(ControlError, match="q must be 6"):
        robot.fk(np.zeros(5))
    with pytest.raises(ControlError, match="frame 'nope'"):
        robot.fk(np.zeros(6), "nope")
    with pytest.raises(ControlError, match="reference"):
        robot.jacobian(np.zeros(6), reference="body")
    with pytest.raises(ControlError, match="rng"):
        robot.random_configuration(0)
    with pytest.raises(ControlError, match="path"):
        read_custom_numerics("/nonexistent.xml")


def test_nearest_equivalent_stays_in_range_and_close(robot):
    rng = np.random.default_rng(0)
    for _ in range(200):
        q = robot.random_configuration(rng)
        ref = robot.random_configuration(rng, span=2 * np.pi)
        e = robot.nearest_equivalent(q, ref)
        assert robot.within_limits(e)
        assert np.allclose(np.mod(e - q + np.pi, 2 * np.pi) - np.pi, 0, atol=1e-9)  # same angles
        assert np.allclose(robot.fk(e), robot.fk(q), atol=1e-9)
        # no other in-range copy is nearer (the elbow's +-pi range holds one copy only)
        for j in (0, 1, 3, 4, 5):
            for k in (-1, 1):
                alt = e[j] + 2 * np.pi * k
                if robot.limits.q_min[j] <= alt <= robot.limits.q_max[j]:
                    assert abs(alt - ref[j]) >= abs(e[j] - ref[j]) - 1e-9


def test_random_configurations_are_within_limits_and_seeded(robot):
    a = [robot.random_configuration(np.random.default_rng(3)) for _ in range(2)]
    assert np.array_equal(a[0], a[1])
    rng = np.random.default_rng(4)
    assert all(robot.within_limits(robot.random_configuration(rng, span=7.0)) for _ in range(100))
