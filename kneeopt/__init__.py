"""kneeopt: knee biomechanics on Pinocchio, CasADi and proxsuite.

SI units inside (m, N, N·m, rad, s, kg); millimetres and degrees only at file and
plot boundaries, named in column headers (``knee_ap_mm``, ``knee_flexion_deg``).
Frames and angle conventions: see ``docs/conventions.md`` and :mod:`kneeopt.frames`.
"""

__version__ = "0.1.0"

from kneeopt.errors import KneeoptError  # noqa: F401  (re-exported for users)
