"""A specimen description (segment data and joint centres, JSON) -> a kneeopt leg URDF.

The URDF realises the project's joint conventions as chains of single-axis joints:

* ``ground`` -> six pelvis joints (translations in ground, then tilt z, list x, rotation y)
  -> ``pelvis``; the root is free so inverse dynamics can report the residual at the pelvis.
* ``pelvis`` -> hip flexion (z), adduction (s·x), rotation (s·y) -> ``femur``; the femur frame
  has its origin at the hip centre and the axes of S_f.
* ``femur`` -> ``knee_ap`` (x), ``knee_si`` (y), ``knee_ml`` (s·z) prismatic, then
  ``knee_flexion`` (-z), ``knee_adduction`` (s·x), ``knee_rotation`` (s·y) -> ``tibia`` (S_t),
  i.e. ``R = Rz(-α) Rx(sβ) Ry(sγ)`` and ``p`` in S_f as :func:`kneeopt.frames.joint_transform`.
* ``femur`` -> the same six-joint form -> ``patella`` (S_p).

Links between the single-axis joints are massless. A left leg is the mirror image of a right
leg in the sagittal (x-y) plane: z coordinates and the Ixz, Iyz products change sign.
"""

from __future__ import annotations

import json
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from kneeopt.coordinates import HIP, KNEE, PATELLA, PELVIS
from kneeopt.errors import SpecimenError
from kneeopt.frames import side_sign

#: Joint axes (in the joint frame) of a right leg; ``s`` multiplies the entries marked below.
_AXES = {
    "pelvis_tx": ("prismatic", (1, 0, 0), False),
    "pelvis_ty": ("prismatic", (0, 1, 0), False),
    "pelvis_tz": ("prismatic", (0, 0, 1), False),
    "pelvis_tilt": ("revolute", (0, 0, 1), False),
    "pelvis_list": ("revolute", (1, 0, 0), False),
    "pelvis_rotation": ("revolute", (0, 1, 0), False),
    "hip_flexion": ("revolute", (0, 0, 1), False),
    "hip_adduction": ("revolute", (1, 0, 0), True),
    "hip_rotation": ("revolute", (0, 1, 0), True),
    "knee_ap": ("prismatic", (1, 0, 0), False),
    "knee_si": ("prismatic", (0, 1, 0), False),
    "knee_ml": ("prismatic", (0, 0, 1), True),
    "knee_flexion": ("revolute", (0, 0, -1), False),
    "knee_adduction": ("revolute", (1, 0, 0), True),
    "knee_rotation": ("revolute", (0, 1, 0), True),
}
for _k in ("ap", "si", "ml", "flexion", "adduction", "rotation"):
    _AXES[f"patella_{_k}"] = _AXES[f"knee_{_k}"]


def expected_axis(joint: str, side: str):
    """Type and unit axis (joint frame) that joint ``joint`` must have in a ``side`` leg."""
    kind, axis, mirrored = _AXES[joint]
    s = side_sign(side) if mirrored else 1
    return kind, tuple(float(s * a) for a in axis)


_SEGMENTS = ("pelvis", "femur", "tibia", "patella")
_CENTRES = ("hip_in_pelvis_m", "knee_in_femur_m", "ankle_in_tibia_m")


def load_specimen(path) -> dict:
    """Read and check a specimen JSON; returns the dict with arrays as lists (SI units).

    Raises :class:`SpecimenError` naming the missing or unphysical field.
    """
    path = Path(path)
    try:
        spec = json.loads(path.read_text())
    except FileNotFoundError:
        raise SpecimenError(f"{path}: file not found. Fix: check the path") from None
    except json.JSONDecodeError as e:
        raise SpecimenError(f"{path}, line {e.lineno}: invalid JSON ({e.msg}). Fix: correct the "
                            "syntax") from None
    check_specimen(spec, str(path))
    return spec


def check_specimen(spec: dict, where: str = "specimen") -> None:
    """Validate a specimen dict: side, four segments with mass/COM/inertia, joint centres."""
    if spec.get("side") not in ("right", "left"):
        raise SpecimenError(f"{where}: 'side' must be 'right' or 'left'. Fix: set \"side\": \"right\"")
    segs = spec.get("segments")
    if not isinstance(segs, dict):
        raise SpecimenError(f"{where}: no 'segments' object. Fix: add segments {list(_SEGMENTS)}")
    for name in _SEGMENTS:
        seg = segs.get(name)
        if seg is None:
            raise SpecimenError(f"{where}: segment '{name}' missing. Fix: add segments.{name} with "
                                "mass_kg, com_m, inertia_kgm2")
        m = seg.get("mass_kg")
        if not isinstance(m, (int, float)) or not m > 0:
            raise SpecimenError(f"{where}: segments.{name}.mass_kg must be a positive number (kg)")
        com = seg.get("com_m")
        if not (isinstance(com, list) and len(com) == 3):
            raise SpecimenError(f"{where}: segments.{name}.com_m must be 3 numbers (m, segment frame)")
        inertia = seg.get("inertia_kgm2")
        if not (isinstance(inertia, list) and len(inertia) == 6):
            raise SpecimenError(f"{where}: segments.{name}.inertia_kgm2 must be 6 numbers "
                                "[Ixx, Iyy, Izz, Ixy, Ixz, Iyz] about the COM (kg·m²)")
        ixx, iyy, izz, ixy, ixz, iyz = inertia
        I = np.array([[ixx, ixy, ixz], [ixy, iyy, iyz], [ixz, iyz, izz]])
        ev = np.linalg.eigvalsh(I)
        if ev.min() <= 0 or 2 * ev.max() > ev.sum() * (1 + 1e-9):
            raise SpecimenError(f"{where}: segments.{name}.inertia_kgm2 is not a physical inertia "
                                f"(principal moments {ev} must be positive and satisfy the triangle "
                                "inequality). Fix: check the values and their order")
    centres = spec.get("joint_centres", {})
    for c in _CENTRES:
        v = centres.get(c)
        if not (isinstance(v, list) and len(v) == 3):
            raise SpecimenError(f"{where}: joint_centres.{c} must be 3 numbers (m). Fix: add it")


def mirror_specimen(spec: dict) -> dict:
    """The same specimen as the other leg: z -> -z for points, Ixz and Iyz change sign."""
    out = json.loads(json.dumps(spec))
    out["side"] = "left" if spec["side"] == "right" else "right"
    for seg in out["segments"].values():
        seg["com_m"][2] = -seg["com_m"][2]
        seg["inertia_kgm2"][4] = -seg["inertia_kgm2"][4]
        seg["inertia_kgm2"][5] = -seg["inertia_kgm2"][5]
    for c in _CENTRES:
        out["joint_centres"][c][2] = -out["joint_centres"][c][2]
    return out


def _vec(v):
    return " ".join(f"{float(x):.10g}" for x in v)


def _link(name, seg=None):
    if seg is None:
        return f'  <link name="{name}"/>\n'
    ixx, iyy, izz, ixy, ixz, iyz = seg["inertia_kgm2"]
    return (f'  <link name="{name}">\n    <inertial>\n'
            f'      <origin xyz="{_vec(seg["com_m"])}" rpy="0 0 0"/>\n'
            f'      <mass value="{seg["mass_kg"]:.10g}"/>\n'
            f'      <inertia ixx="{ixx:.10g}" ixy="{ixy:.10g}" ixz="{ixz:.10g}" iyy="{iyy:.10g}" '
            f'iyz="{iyz:.10g}" izz="{izz:.10g}"/>\n    </inertial>\n  </link>\n')


def _joint(name, parent, child, side, origin=(0, 0, 0)):
    kind, axis = expected_axis(name, side)
    lim = 10.0 if kind == "prismatic" else 2 * np.pi
    return (f'  <joint name="{name}" type="{kind}">\n'
            f'    <parent link="{parent}"/>\n    <child link="{child}"/>\n'
            f'    <origin xyz="{_vec(origin)}" rpy="0 0 0"/>\n'
            f'    <axis xyz="{_vec(axis)}"/>\n'
            f'    <limit lower="{-lim:.6g}" upper="{lim:.6g}" effort="1e6" velocity="1e3"/>\n'
            f'  </joint>\n')


def _fixed(name, parent, child, origin):
    return (f'  <joint name="{name}" type="fixed">\n    <parent link="{parent}"/>\n'
            f'    <child link="{child}"/>\n    <origin xyz="{_vec(origin)}" rpy="0 0 0"/>\n'
            f'  </joint>\n')


def _chain(names, first_parent, last_child, side, origin):
    out, parent = [], first_parent
    for i, j in enumerate(names):
        child = last_child if i == len(names) - 1 else f"{j}_link"
        if child != last_child:
            out.append(_link(child))
        out.append(_joint(j, parent, child, side, origin if i == 0 else (0, 0, 0)))
        parent = child
    return "".join(out)


def specimen_to_urdf(spec: dict) -> str:
    """URDF text of the leg described by ``spec`` (see module docstring for the structure)."""
    check_specimen(spec)
    side = spec["side"]
    seg, jc = spec["segments"], spec["joint_centres"]
    name = escape(spec.get("name", "kneeopt_leg"))
    parts = [f'<?xml version="1.0"?>\n<!-- Written by `kneeopt write-urdf` from a specimen '
             f'description; edit the specimen JSON, not this file. side={side} -->\n'
             f'<robot name="{name}_{side}">\n', _link("ground")]
    parts.append(_chain(PELVIS, "ground", "pelvis", side, (0, 0, 0)))
    parts.append(_link("pelvis", seg["pelvis"]))
    parts.append(_chain(HIP, "pelvis", "femur", side, jc["hip_in_pelvis_m"]))
    parts.append(_link("femur", seg["femur"]))
    parts.append(_chain(KNEE, "femur", "tibia", side, jc["knee_in_femur_m"]))
    parts.append(_link("tibia", seg["tibia"]))
    parts.append(_chain(PATELLA, "femur", "patella", side, jc["knee_in_femur_m"]))
    parts.append(_link("patella", seg["patella"]))
    # Named frames users and later modules need: S_f origin, malleoli mid-point.
    parts.append(_link("femur_sf"))
    parts.append(_fixed("femur_sf_fixed", "femur", "femur_sf", jc["knee_in_femur_m"]))
    parts.append(_link("tibia_ankle"))
    parts.append(_fixed("tibia_ankle_fixed", "tibia", "tibia_ankle", jc["ankle_in_tibia_m"]))
    parts.append("</robot>\n")
    return "".join(parts)
