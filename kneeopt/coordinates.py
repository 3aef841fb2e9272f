"""Names and kinds of the leg's generalized coordinates.

One catalogue shared by the file readers, the URDF writer and the model checks, so that a
coordinate is called the same everywhere (``knee_flexion`` in code, ``knee_flexion_deg`` in a
CSV header, ``knee_flexion`` in an OpenSim .mot column).
"""

from __future__ import annotations

#: Pelvis (root) coordinates in the order of the URDF chain: translations of the pelvis origin
#: in the ground frame, then tilt (about z), list (about x), rotation (about y), as OpenSim's
#: ``ground_pelvis`` joint.
PELVIS = ("pelvis_tx", "pelvis_ty", "pelvis_tz", "pelvis_tilt", "pelvis_list", "pelvis_rotation")

#: Hip coordinates: flexion (about pelvis z), adduction (x), rotation (y), as gait2392.
HIP = ("hip_flexion", "hip_adduction", "hip_rotation")

#: Tibiofemoral chain in URDF order: translations of the tibial origin in S_f, then rotations.
KNEE = ("knee_ap", "knee_si", "knee_ml", "knee_flexion", "knee_adduction", "knee_rotation")

#: Patellofemoral chain, same form as the knee.
PATELLA = ("patella_ap", "patella_si", "patella_ml", "patella_flexion", "patella_adduction",
           "patella_rotation")

#: Coordinates driven by a motion file (the leg's independent coordinates).
INDEPENDENT = PELVIS + HIP + ("knee_flexion",)

#: Coordinates that follow splines of knee flexion, in coupling-file column order.
DEPENDENT = ("knee_adduction", "knee_rotation", "knee_ap", "knee_si", "knee_ml") + (
    "patella_flexion", "patella_adduction", "patella_rotation", "patella_ap", "patella_si",
    "patella_ml")

ALL = PELVIS + HIP + KNEE + PATELLA

_TRANSLATIONAL_SUFFIXES = ("_ap", "_si", "_ml", "_tx", "_ty", "_tz")


def is_translational(name: str) -> bool:
    """True for a translational coordinate (metres), False for a rotational one (radians)."""
    return name.endswith(_TRANSLATIONAL_SUFFIXES)


def file_unit(name: str) -> str:
    """Unit suffix used for ``name`` in kneeopt CSV files: ``'mm'`` or ``'deg'``.

    Pelvis translations are whole-body positions and stay in metres (``pelvis_ty_m``).
    """
    if name in PELVIS[:3]:
        return "m"
    return "mm" if is_translational(name) else "deg"
