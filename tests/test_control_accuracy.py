"""The one cut-error definition: lateral and along errors on hand-drawn centrelines, the tolerance rule."""

import numpy as np
import pytest

from rosebot.control.accuracy import CutError, cut_error, cut_tolerance, project_to_centreline
from rosebot.control.cutter import load_cutter_geometry
from rosebot.control.errors import ControlError

LINE = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.0, 0.0, 0.2]])
RADII = np.array([0.005, 0.004, 0.003])


def test_tolerance_is_half_the_spare_opening():
    assert cut_tolerance(0.008, 0.014) == pytest.approx(0.003)
    assert cut_tolerance(0.014, 0.014) == 0.0
    assert cut_tolerance(0.016, 0.014) < 0
    assert cut_tolerance(0.008) == pytest.approx((load_cutter_geometry().jaw_opening_m - 0.008) / 2)
    with pytest.raises(ControlError, match="diameter_m"):
        cut_tolerance(0.0)


def test_lateral_and_along_errors_on_a_straight_branch():
    err = cut_error([0.002, 0.0, 0.1], LINE, RADII, [0.0, 0.0, 0.13], 0.014)
    assert err.lateral_m == pytest.approx(0.002)
    assert err.along_m == pytest.approx(0.03)
    assert err.diameter_m == pytest.approx(0.008)
    assert err.tolerance_m == pytest.approx(0.003)
    assert err.within_tolerance


def test_the_tolerance_boundary():
    # diameter 8 mm at z = 0.1: the cross-section fits the 14 mm opening up to 3 mm off the centreline
    assert cut_error([0.0029, 0, 0.1], LINE, RADII, [0, 0, 0.1], 0.014).within_tolerance
    assert not cut_error([0.0031, 0, 0.1], LINE, RADII, [0, 0, 0.1], 0.014).within_tolerance


def test_projection_onto_a_bent_centreline():
    bent = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, 0.1], [0.1, 0.0, 0.1]])
    s, dist, r = project_to_centreline(bent, np.full(3, 0.004), [0.05, 0.01, 0.11])
    assert s == pytest.approx(0.15) and dist == pytest.approx(np.hypot(0.01, 0.01)) and r == pytest.approx(0.004)
    s, _, _ = project_to_centreline(bent, np.full(3, 0.004), [-0.5, 0.0, -0.5])
    assert s == 0.0  # clamped to the base


def test_validation():
    with pytest.raises(ControlError, match="points"):
        cut_error([0, 0, 0], np.zeros((1, 3)), np.ones(1), [0, 0, 0])
    with pytest.raises(ControlError, match="radii"):
        cut_error([0, 0, 0], LINE, np.ones(2), [0, 0, 0])
    with pytest.raises(ControlError, match="lateral_m"):
        CutError(-1.0, 0.0, 0.01, 0.002)
