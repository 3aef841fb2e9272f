"""Coupled knee and patella coordinates as cubic splines of knee flexion.

A coupling maps knee flexion θ (rad) to the eleven dependent coordinates
(:data:`kneeopt.coordinates.DEPENDENT`: five tibiofemoral, six patellofemoral) and gives
their derivatives, so that ``q̇_dep = G θ̇`` and ``q̈_dep = G θ̈ + (dG/dθ) θ̇²``.

Splines are scipy's not-a-knot cubic, or OpenSim's SimmSpline (:mod:`kneeopt.leg.splines`),
one vector-valued spline for all coordinates so a whole motion is evaluated in one call.
Outside the data range a coupling raises :class:`~kneeopt.errors.CouplingRangeError` unless
built with ``extrapolate='linear'`` (value and slope continued from the end point, as
OpenSim's SimmSpline does).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from kneeopt.coordinates import DEPENDENT, file_unit, is_translational, kind
from kneeopt.errors import CouplingRangeError, DataFileError
from kneeopt.io.tables import UNITS, read_table
from kneeopt.leg.splines import KINDS, cubic_spline

EXTRAPOLATE = ("error", "linear")


@dataclass(frozen=True)
class Coupling:
    """Dependent coordinates as splines of knee flexion.

    Attributes
    ----------
    names : tuple[str]
        Dependent coordinate names, the order of the last axis of every output.
    flexion : ndarray (K,)
        Knots, rad.
    values : ndarray (K, 11)
        Data at the knots, SI (rad, m); translations are of the child origin in S_f.
    extrapolate : {'error', 'linear'}
    source : str
        File (or description) the data came from, for error messages.
    spline : {'not-a-knot', 'fmm'}
        scipy's not-a-knot cubic (default) or OpenSim's SimmSpline (Forsythe–Malcolm–Moler),
        so that an exported OpenSim model evaluates the same curves
        (:mod:`kneeopt.leg.splines`).
    """

    names: tuple
    flexion: np.ndarray
    values: np.ndarray
    extrapolate: str = "error"
    source: str = "<arrays>"
    spline: str = "not-a-knot"

    def __post_init__(self):
        if self.extrapolate not in EXTRAPOLATE:
            raise ValueError(f"extrapolate must be one of {EXTRAPOLATE}, got {self.extrapolate!r}")
        x = np.asarray(self.flexion, float)
        y = np.asarray(self.values, float)
        if x.ndim != 1 or y.shape != (x.size, len(self.names)):
            raise ValueError(f"flexion must be (K,) and values (K, {len(self.names)}); got "
                             f"{x.shape} and {y.shape}")
        if x.size < 2 or np.any(np.diff(x) <= 0):
            raise ValueError("coupling flexion knots must be at least 2 and strictly increasing")
        if self.spline not in KINDS:
            raise ValueError(f"spline must be one of {KINDS}, got {self.spline!r}")
        object.__setattr__(self, "_spline", cubic_spline(x, y, self.spline))

    @property
    def pieces(self):
        """The piecewise cubic this coupling evaluates (built once, at construction; do not
        modify): ``x`` the knots (K,), rad, and ``c`` (4, K − 1, 11) the coefficients of
        ``c[0] h³ + c[1] h² + c[2] h + c[3]``, ``h = θ − x[i]``, SI."""
        return self._spline

    @property
    def range(self):
        """(lowest, highest) knot flexion, rad."""
        return float(self.flexion[0]), float(self.flexion[-1])

    def _check(self, theta):
        lo, hi = self.range
        out = (theta < lo - 1e-12) | (theta > hi + 1e-12)
        if np.any(out) and self.extrapolate == "error":
            bad = float(np.asarray(theta)[out].flat[0])
            raise CouplingRangeError(
                f"knee flexion {math.degrees(bad):.4g} deg is outside the coupling's data range "
                f"[{math.degrees(lo):.4g}, {math.degrees(hi):.4g}] deg ({self.source}). Fix: use a "
                "coupling that covers the motion, or ask for linear extrapolation "
                "(extrapolate='linear', CLI --extrapolate linear)")
        return out

    def evaluate(self, theta):
        """Dependent coordinates and their first two derivatives at flexion ``theta``.

        Parameters
        ----------
        theta : float or ndarray (N,)
            Knee flexion, rad.

        Returns
        -------
        q : ndarray (N, 11)
            Dependent coordinates (rad, m).
        G : ndarray (N, 11)
            dq/dθ (rad/rad, m/rad).
        dG : ndarray (N, 11)
            d²q/dθ².
        """
        theta = np.atleast_1d(np.asarray(theta, float))
        out = self._check(theta)
        th = np.clip(theta, *self.range)
        sp = self._spline
        q, G, dG = sp(th), sp(th, 1), sp(th, 2)
        if np.any(out):
            # Linear continuation: value + slope * distance beyond the end; curvature zero.
            d = (theta - th)[out][:, None]
            q[out] = q[out] + G[out] * d
            dG[out] = 0.0
        return q, G, dG

    def q(self, theta):
        """Dependent coordinates at ``theta`` (rad), shape (N, 11)."""
        return self.evaluate(theta)[0]

    def translation_factors(self, scale: float) -> np.ndarray:
        """(11,): ``scale`` on the translational coordinates, 1 on the rotational ones."""
        return np.array([scale if is_translational(n) else 1.0 for n in self.names])

    def evaluate_on(self, leg, theta):
        """:meth:`evaluate` for ``leg``: the translations multiplied by the leg's
        ``knee_translation_scale`` (a subject scaled from the generic leg; 1 otherwise).

        Returns (q, G, dG), each (N, 11), SI.
        """
        out = self.evaluate(theta)
        scale = getattr(leg, "knee_translation_scale", 1.0)
        if scale == 1.0:
            return out
        f = self.translation_factors(scale)
        return tuple(a * f for a in out)

    def scaled(self, scale: float) -> "Coupling":
        """The same coupling with its translations multiplied by ``scale``."""
        return Coupling(self.names, self.flexion, self.values * self.translation_factors(scale),
                        self.extrapolate, f"{self.source} (translations x{scale:.6g})",
                        self.spline)


def constant_coupling(values=None, flexion_range=(-math.pi, math.pi)):
    """A coupling whose dependent coordinates do not change with flexion.

    ``values`` maps coordinate name -> SI value (default all zero): a hinge knee about the
    femoral z axis through the S_f origin. Used for analytic checks.
    """
    row = np.array([float((values or {}).get(n, 0.0)) for n in DEPENDENT])
    x = np.linspace(flexion_range[0], flexion_range[1], 4)
    return Coupling(DEPENDENT, x, np.tile(row, (4, 1)), "error", "constant coupling")


def read_coupling(path, extrapolate="error", spline="not-a-knot") -> Coupling:
    """Read a coupling file: ``knee_flexion_deg`` then one column per dependent coordinate.

    Units are in the column names (``knee_adduction_deg``, ``knee_ap_mm``, ``patella_si_mm``;
    angles in deg or rad, translations in mm or m; a unit that does not fit its column, or an
    unknown column, is an error). OpenSim .mot/.sto files with
    the same base names are accepted too. ``spline`` chooses the spline kind (``'fmm'`` for
    OpenSim's SimmSpline).

    Raises
    ------
    DataFileError
        Missing column (named, with the header it expects), NaN, non-increasing flexion.
    """
    need = ("knee_flexion",) + DEPENDENT
    t = read_table(path, {n: kind(n) for n in need})
    for n in need:
        if n not in t:
            raise DataFileError(path, f"missing coupling column for '{n}'",
                                f"add a column '{n}_{file_unit(n)}' (columns needed: "
                                f"{', '.join(c + '_' + file_unit(c) for c in need)})", column=n)
    t.check_increasing("knee_flexion", "knee flexion")
    if len(t) < 2:
        raise DataFileError(path, "a coupling needs at least 2 rows", "add rows")
    values = np.column_stack([t[n] for n in DEPENDENT])
    return Coupling(DEPENDENT, t["knee_flexion"], values, extrapolate, str(path), spline)


def coupling_table(coupling: Coupling, flexion_deg):
    """Header and columns (file units) of ``coupling`` sampled at ``flexion_deg`` (degrees)."""
    q = coupling.q(np.radians(flexion_deg))
    header = ["knee_flexion_deg"] + [f"{n}_{file_unit(n)}" for n in coupling.names]
    cols = [np.asarray(flexion_deg, float)] + [q[:, i] / UNITS[file_unit(n)]
                                               for i, n in enumerate(coupling.names)]
    return header, cols
