"""Motions of the independent coordinates and their time derivatives.

A motion file has ``time_s`` and ``knee_flexion_deg``; hip and pelvis columns are optional
(missing = 0): ``hip_flexion_deg``, ``hip_adduction_deg``, ``hip_rotation_deg``,
``pelvis_tx_m``, ``pelvis_ty_m``, ``pelvis_tz_m``, ``pelvis_tilt_deg``, ``pelvis_list_deg``,
``pelvis_rotation_deg``. OpenSim .mot/.sto with the same base names are accepted.

Velocities and accelerations come from a quintic interpolating spline of each coordinate
(scipy :func:`~scipy.interpolate.make_interp_spline`, as OpenSim's inverse dynamics tool
differentiates a 5th-order spline), optionally after a zero-phase Butterworth low-pass filter.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.interpolate import make_interp_spline
from scipy.signal import butter, sosfiltfilt

from kneeopt.coordinates import INDEPENDENT, file_unit
from kneeopt.errors import DataFileError
from kneeopt.io.tables import UNITS, read_table

#: Butterworth order of the optional low-pass filter (applied forward and backward).
FILTER_ORDER = 4


@dataclass(frozen=True)
class Motion:
    """Independent coordinates over time, SI.

    Attributes
    ----------
    time : ndarray (N,)
        s, strictly increasing.
    q, qd, qdd : ndarray (N, 10)
        Coordinates (rad, m), velocities and accelerations, columns in
        :data:`kneeopt.coordinates.INDEPENDENT` order.
    cutoff_hz : float or None
        Low-pass cut-off applied before differentiation (None: unfiltered).
    source : str
    """

    time: np.ndarray
    q: np.ndarray
    qd: np.ndarray
    qdd: np.ndarray
    cutoff_hz: float | None = None
    source: str = "<arrays>"

    @property
    def names(self):
        """Column names of ``q`` (the independent coordinates)."""
        return INDEPENDENT

    def column(self, name):
        """Values of coordinate ``name`` over time, SI, shape (N,)."""
        return self.q[:, INDEPENDENT.index(name)]


def lowpass(time, values, cutoff_hz, order=FILTER_ORDER, where="motion"):
    """Zero-phase Butterworth low-pass filter of ``values`` (N, k) sampled at ``time`` (N,).

    Requires uniform sampling; raises :class:`DataFileError` otherwise or when the cut-off is
    not below the Nyquist frequency.
    """
    dt = np.diff(time)
    if np.ptp(dt) > 1e-6 * dt.mean():
        raise DataFileError(where, "filtering needs uniformly sampled time",
                            "resample the motion or omit the cut-off", column="time_s")
    fs = 1.0 / dt.mean()
    if not 0 < cutoff_hz < fs / 2:
        raise DataFileError(where, f"cut-off {cutoff_hz} Hz must lie in (0, {fs / 2:.6g}) Hz, "
                            "below the Nyquist frequency", "choose a lower cut-off")
    sos = butter(order, cutoff_hz / (fs / 2), output="sos")
    return sosfiltfilt(sos, values, axis=0)


def motion_from_arrays(time, coords, cutoff_hz=None, source="<arrays>") -> Motion:
    """Build a :class:`Motion` from ``time`` (N,) s and ``coords``: name -> (N,) SI values.

    Coordinates not given are zero. Raises :class:`DataFileError` for fewer than 6 frames,
    non-increasing time, or unknown coordinate names.
    """
    time = np.asarray(time, float)
    unknown = [k for k in coords if k not in INDEPENDENT]
    if unknown:
        raise DataFileError(source, f"unknown coordinate(s) {unknown}",
                            f"use names from {list(INDEPENDENT)}")
    if time.ndim != 1 or time.size < 6:
        raise DataFileError(source, "a motion needs at least 6 frames to differentiate",
                            "add frames")
    if np.any(np.diff(time) <= 0):
        i = int(np.nonzero(np.diff(time) <= 0)[0][0]) + 1
        raise DataFileError(source, f"time must be strictly increasing (row {i + 1})",
                            "sort rows and remove duplicate times", column="time_s")
    q = np.zeros((time.size, len(INDEPENDENT)))
    for k, v in coords.items():
        q[:, INDEPENDENT.index(k)] = np.asarray(v, float)
    if cutoff_hz is not None:
        q = lowpass(time, q, cutoff_hz, where=source)
    sp = make_interp_spline(time, q, k=5, axis=0)
    return Motion(time, sp(time), sp(time, 1), sp(time, 2), cutoff_hz, source)


def read_motion(path, cutoff_hz=None) -> Motion:
    """Read a motion CSV (or OpenSim .mot/.sto) and differentiate it.

    Raises
    ------
    DataFileError
        Missing ``time_s`` or ``knee_flexion_deg``, NaN (with line), non-increasing time.
    """
    t = read_table(path)
    for n in ("time", "knee_flexion"):
        if n not in t:
            raise DataFileError(path, f"missing column for '{n}'",
                                f"add '{'time_s' if n == 'time' else 'knee_flexion_deg'}'", column=n)
    t.check_increasing("time", "time")
    coords = {n: t[n] for n in INDEPENDENT if n in t}
    return motion_from_arrays(t["time"], coords, cutoff_hz, source=str(path))


def motion_table(motion: Motion):
    """Header and columns (file units) of a motion, for writing."""
    header = ["time_s"] + [f"{n}_{file_unit(n)}" for n in INDEPENDENT]
    cols = [motion.time] + [motion.q[:, i] / UNITS[file_unit(n)] for i, n in enumerate(INDEPENDENT)]
    return header, cols
