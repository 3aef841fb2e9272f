"""Motion differentiation and filtering."""

import numpy as np
import pytest

from kneeopt.errors import DataFileError
from kneeopt.leg.motion import motion_from_arrays


def test_quintic_spline_differentiates_polynomials_exactly():
    t = np.linspace(0, 2, 41)
    q = 0.1 + 0.3 * t - 0.2 * t**2 + 0.05 * t**3 - 0.01 * t**5
    m = motion_from_arrays(t, {"knee_flexion": q})
    assert np.allclose(m.column("knee_flexion"), q, atol=1e-12)
    assert np.allclose(m.qd[:, -1], 0.3 - 0.4 * t + 0.15 * t**2 - 0.05 * t**4, atol=1e-9)
    assert np.allclose(m.qdd[:, -1], -0.4 + 0.3 * t - 0.2 * t**3, atol=1e-8)


def test_lowpass_keeps_slow_removes_fast():
    t = np.linspace(0, 4, 401)
    slow, fast = np.sin(2 * np.pi * 0.25 * t), 0.05 * np.sin(2 * np.pi * 30 * t)
    m = motion_from_arrays(t, {"knee_flexion": 1 + slow + fast}, cutoff_hz=6.0)
    inner = slice(50, -50)
    assert np.abs(m.column("knee_flexion")[inner] - 1 - slow[inner]).max() < 2e-3
    assert m.cutoff_hz == 6.0


def test_bad_motions():
    t = np.linspace(0, 1, 11)
    with pytest.raises(DataFileError, match="strictly increasing"):
        motion_from_arrays(t[::-1], {"knee_flexion": t})
    with pytest.raises(DataFileError, match="unknown coordinate"):
        motion_from_arrays(t, {"ankle_angle": t})
    with pytest.raises(DataFileError, match="uniformly sampled"):
        motion_from_arrays(t**2, {"knee_flexion": t}, cutoff_hz=1.0)
