"""Implant equilibrium under compression against closed forms, ranking and dislocation."""

import copy
import math

import numpy as np
import pytest

from kneeopt.frames import joint_transform
from kneeopt.implant.designs import design_from_dict, read_designs
from kneeopt.implant.stability import ImplantEquilibriumError, solve_implant
from kneeopt.knee.contact import CONTACT_STIFFNESS

from tests.test_implant_designs import BASE


def _drawer(design, flexion_deg, force, compression=667.0):
    """Load control: anterior force with compression, all but flexion free; returns the
    tibial origin's anterior displacement along the seated tibia (m) and the state."""
    th = math.radians(flexion_deg)
    base = solve_implant(design, th, compression, {})
    st = solve_implant(design, th, compression, {}, anterior_force=force, start=base.q)
    R0, p0 = joint_transform(*base.q)
    _, p = joint_transform(*st.q)
    assert st.u[2] == pytest.approx((R0.T @ (p - p0))[0], abs=1e-12)   # the test frame's AP
    return st.u[2], st, base


@pytest.mark.parametrize("force", [50.0, 100.0])
def test_single_radius_drawer_is_a_ball_in_socket(force):
    """With one sagittal radius in contact, each condyle is a ball in a socket: the line of
    centres tilts until the contact force balances compression and drawer, tan α = F/F_c, and
    the femur shifts by (R_i − R_f + δ) sin α (δ the overclosure under the resultant)."""
    d = read_designs()[("low_conformity_single_radius", "CR")]
    a, st, base = _drawer(d, 30.0, force)
    alpha = math.atan(force / 667.0)
    delta = math.sqrt(math.hypot(667.0, force) / 2 / CONTACT_STIFFNESS)
    assert a == pytest.approx((0.105 - 0.041 + delta) * math.sin(alpha), rel=2e-4)
    assert abs(st.q[1]) < 1e-9 and abs(st.q[2] - base.q[2]) < 1e-9     # symmetric: no VV, IE
    assert np.abs(st.reaction).max() < 1e-6                            # all free: balanced


def test_conforming_pair_barely_moves_under_a_drawer():
    """A nearly conforming pair (sagittal 40 mm in 40.5 mm): 100 N of drawer at 667 N moves the
    femur by (0.5 mm + δ) sin α, about 0.08 mm; the flat single-radius design by 9.5 mm."""
    near = copy.deepcopy(BASE)
    for c in near["condyles"].values():
        c["sagittal_arcs_deg_mm"] = [[0, 130, 40.0]]
        c["insert_sagittal_radius_mm"] = 40.5
    a_conf, _, _ = _drawer(design_from_dict(near, "CR"), 30.0, 100.0)
    a_flat, _, _ = _drawer(read_designs()[("low_conformity_single_radius", "CR")], 30.0, 100.0)
    assert 0 < a_conf < 1e-4 and a_flat > 50 * a_conf


def test_higher_conformity_resists_more():
    """Displacement control as the dissertation's validation (667 N, VV and SI free): every
    higher-conformity design needs more IE torque at 2° and more AP force at 1 mm than every
    lower-conformity one, at 0° and 15°."""
    designs = read_designs()
    for flex in (0.0, 15.0):
        th = math.radians(flex)
        react = {}
        for (name, kind), d in designs.items():
            if kind != "CR":
                continue
            base = solve_implant(d, th, 667.0, {})
            g0 = base.q[2]
            ie = solve_implant(d, th, 667.0, {"rotation": g0 + math.radians(2), "ap": 0.0,
                                              "ml": 0.0}, start=base.q)
            ap = solve_implant(d, th, 667.0, {"rotation": g0, "ap": 1e-3, "ml": 0.0},
                               start=base.q)
            assert abs(ie.reaction[0]) < 1e-6 and abs(ie.reaction[3]) < 1e-6
            react[name] = (ie.reaction[1], ap.reaction[2])
        for h in [n for n in react if n.startswith("high")]:
            for lo in [n for n in react if n.startswith("low")]:
                assert react[h][0] > react[lo][0] > 0 and react[h][1] > react[lo][1] > 0, (h, lo)


def test_dislocation_is_reported():
    """A drawer the flat insert cannot hold in its dish: the contact leaves the footprint. A
    drawer without compression is held only where the dish's normal turns horizontal, far up
    its wall: dislocated too. A solve that cannot balance is an error naming the loads."""
    d = read_designs()[("low_conformity_single_radius", "CR")]
    a, st, _ = _drawer(d, 30.0, 100.0)
    assert not st.dislocated
    _, st, _ = _drawer(d, 30.0, 400.0)
    assert st.dislocated
    assert solve_implant(d, math.radians(30), 0.0, {}, anterior_force=100.0).dislocated
    with pytest.raises(ImplantEquilibriumError, match="at flexion 30.0 deg, compression 667 N"
                                                      ".*overcloses by 500.*through the insert"):
        solve_implant(d, math.radians(30), 667.0, {"si": 0.5})   # tibia 0.5 m up
    with pytest.raises(ImplantEquilibriumError, match="no equilibrium at flexion 30.0 deg, "
                                                      "compression 0 N.*IE torque 3 N·m"):
        solve_implant(d, math.radians(30), 0.0, {"ap": 0.0, "ml": 0.0}, internal_torque=3.0)
