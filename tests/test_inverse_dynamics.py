"""Unit tests on torques: analytic pendulum, statics by energy and virtual work, power balance,
mirror symmetry, Newton's law on the residual, and passive vs squat on the bundled squat."""

import numpy as np
import pinocchio as pin
import pytest

from kneeopt import resources
from kneeopt.coordinates import INDEPENDENT
from kneeopt.leg.coupling import constant_coupling
from kneeopt.leg.inverse_dynamics import coupled_state, generalized_forces, inverse_dynamics
from kneeopt.leg.loads import Loads, read_loads
from kneeopt.leg.motion import read_motion

K = INDEPENDENT.index("knee_flexion")
H = INDEPENDENT.index("hip_flexion")


def _ind(n, **kw):
    q = np.zeros((n, len(INDEPENDENT)))
    for k, v in kw.items():
        q[:, INDEPENDENT.index(k)] = v
    return q


def test_pendulum_tibia_under_gravity(leg):
    """Femur vertical and fixed, hinge knee: τ = m g d sin θ for the tibia alone."""
    th = np.radians(np.linspace(-10, 130, 29))
    tau, _, _ = generalized_forces(leg, constant_coupling(), _ind(th.size, knee_flexion=th))
    inertia = leg.model.inertias[leg.body_joint("tibia")]
    m, c = inertia.mass, inertia.lever
    assert abs(c[0]) < 1e-15 and abs(c[2]) < 1e-15  # COM on the tibial axis
    d, g = -c[1], 9.80665
    assert np.allclose(tau[:, K], m * g * d * np.sin(th), rtol=0, atol=1e-9)


def _potential(leg, coupling, q_ind):
    st = coupled_state(leg, coupling, q_ind)
    d = leg.create_data()
    return np.array([pin.computePotentialEnergy(leg.model, d, q) for q in st.q])


@pytest.mark.parametrize("fixture", ["wild_coupling", "passive"])
def test_statics_equal_potential_gradient(leg, fixture, request):
    """Zero velocity: τ_ind = dV/dq_ind along the coupled path (central differences)."""
    coupling = request.getfixturevalue(fixture)
    lo, hi = coupling.range
    rng = np.random.default_rng(11)
    q = rng.uniform(-0.5, 0.5, (12, len(INDEPENDENT)))
    q[:, K] = rng.uniform(lo + 0.05, hi - 0.05, 12)
    tau, _, _ = generalized_forces(leg, coupling, q)
    h = 1e-6
    for j in range(len(INDEPENDENT)):
        e = np.zeros(len(INDEPENDENT))
        e[j] = h
        dV = (_potential(leg, coupling, q + e) - _potential(leg, coupling, q - e)) / (2 * h)
        assert np.allclose(tau[:, j], dV, rtol=1e-7, atol=1e-6), INDEPENDENT[j]
    # The coupling matters: with the knee translations frozen the knee torque differs.
    assert np.abs(tau[:, K] - generalized_forces(leg, constant_coupling(), q)[0][:, K]).max() > 0.05


def test_external_force_virtual_work(leg, wild_coupling):
    """A force F at a tibia-fixed point P: τ_ind = −Fᵀ ∂P/∂q_ind (gravity subtracted)."""
    rng = np.random.default_rng(5)
    q = rng.uniform(-0.4, 0.4, (8, len(INDEPENDENT)))
    q[:, K] = rng.uniform(0.2, 1.8, 8)
    P_local = np.array([0.03, -0.35, 0.01])  # a point on the shank, S_t
    F = np.array([30.0, 400.0, -20.0])
    m, d = leg.model, leg.create_data()
    ft = leg.frame_id("tibia")

    def P(qi):
        st = coupled_state(leg, wild_coupling, qi)
        out = []
        for qq in st.q:
            pin.framesForwardKinematics(m, d, qq)
            out.append(d.oMf[ft].act(P_local))
        return np.array(out)

    p0 = P(q)
    wrench = np.hstack([np.tile(F, (8, 1)), np.cross(p0, F)])
    tau_load = generalized_forces(leg, wild_coupling, q, wrench=wrench)[0]
    tau_free = generalized_forces(leg, wild_coupling, q)[0]
    h = 1e-6
    for j in range(len(INDEPENDENT)):
        e = np.zeros(len(INDEPENDENT))
        e[j] = h
        dP = (P(q + e) - P(q - e)) / (2 * h)
        assert np.allclose(tau_load[:, j] - tau_free[:, j], -dP @ F, rtol=1e-7, atol=1e-6)


def test_power_balance_fast_motion(leg, wild_coupling):
    """No external load: τ_ind · q̇_ind = dE/dt (kinetic + potential) along a fast motion."""
    t = np.linspace(0.0, 1.0, 41)
    w = 2 * np.pi * 1.5  # 1.5 Hz, ±1 rad of flexion: far from quasi-static

    def state(t):
        q = _ind(t.size)
        qd, qdd = np.zeros_like(q), np.zeros_like(q)
        for j, (a, b) in enumerate([(0.05, 0.1), (0.03, -0.2), (0.02, 0.3), (0.3, 0.2),
                                    (0.2, -0.1), (0.25, 0.4), (0.6, 0.5), (0.3, -0.3),
                                    (0.4, 0.1), (1.0, 1.0)]):
            q[:, j] = b + a * np.sin(w * t + j)
            qd[:, j] = a * w * np.cos(w * t + j)
            qdd[:, j] = -a * w * w * np.sin(w * t + j)
        return q, qd, qdd

    def energy(t):
        q, qd, _ = state(t)
        st = coupled_state(leg, wild_coupling, q, qd)
        d = leg.create_data()
        return np.array([pin.computeKineticEnergy(leg.model, d, a, b)
                         + pin.computePotentialEnergy(leg.model, d, a) for a, b in zip(st.q, st.v)])

    q, qd, qdd = state(t)
    tau = generalized_forces(leg, wild_coupling, q, qd, qdd)[0]
    power = np.einsum("ij,ij->i", tau, qd)
    h = 1e-5
    dE = (energy(t + h) - energy(t - h)) / (2 * h)
    assert np.abs(power).max() > 50.0  # a motion where the check has teeth
    assert np.allclose(power, dE, rtol=1e-6, atol=1e-4)


def test_residual_obeys_newton_in_statics(leg, passive):
    """At rest: pelvis residual + external force + total weight = 0 (force balance)."""
    q = _ind(3, knee_flexion=np.radians([20, 60, 100]), hip_flexion=0.5, pelvis_tilt=-0.2)
    F = np.array([[5.0, 350.0, 3.0]] * 3)
    p = np.array([[0.05, 0.0, 0.08]] * 3)
    wrench = np.hstack([F, np.cross(p, F)])
    _, _, res = generalized_forces(leg, passive, q, wrench=wrench)
    mass = sum(i.mass for i in leg.model.inertias)
    weight = mass * np.array([0, -9.80665, 0])
    assert np.allclose(res[:, :3] + F + weight, 0, atol=1e-9)
    # Moments about the pelvis origin balance too (residual, load, weight at the COM).
    st = coupled_state(leg, passive, q)
    d = leg.create_data()
    for i, qq in enumerate(st.q):
        com = pin.centerOfMass(leg.model, d, qq)
        o = d.oMi[leg.body_joint("pelvis")].translation
        total = res[i, 3:] + np.cross(p[i] - o, F[i]) + np.cross(com - o, weight)
        assert np.allclose(total, 0, atol=1e-9)


def _bundled_squat():
    return (read_motion(resources.data_file("squat_motion.csv")),
            read_loads(resources.data_file("squat_loads.csv")))


def test_passive_vs_squat_on_bundled_squat(leg, passive, squat_coupling, capsys):
    motion, loads = _bundled_squat()
    a = inverse_dynamics(leg, squat_coupling, motion, loads).column("knee_flexion")
    b = inverse_dynamics(leg, passive, motion, loads).column("knee_flexion")
    rms = float(np.sqrt(np.mean((a - b) ** 2)))
    with capsys.disabled():
        print(f"\n[bundled squat] knee flexion torque peak {a.min():.1f} N·m (squat coupling); "
              f"RMS difference squat vs passive coupling {rms:.3f} N·m")
    # The dissertation (Fig. 3.8): the net torque hardly changes with the coupling.
    assert 0 < rms < 0.03 * np.abs(a).max()
    assert -80 < a.min() < -30  # an extensor demand of bodyweight-squat size at 94°


def test_mirror_leg_gives_same_torques(leg, leg_left, squat_coupling):
    """A left leg doing the mirrored squat needs the same sagittal torques."""
    motion, loads = _bundled_squat()
    from dataclasses import replace

    flip = np.ones(len(INDEPENDENT))
    for n in ("pelvis_tz", "pelvis_list", "pelvis_rotation"):
        flip[INDEPENDENT.index(n)] = -1
    m2 = replace(motion, q=motion.q * flip, qd=motion.qd * flip, qdd=motion.qdd * flip)
    z = np.array([1, 1, -1])
    l2 = Loads(loads.time, loads.force * z, loads.point * z, loads.moment * -z, "tibia", "mirror")
    r = inverse_dynamics(leg, squat_coupling, motion, loads)
    l = inverse_dynamics(leg_left, squat_coupling, m2, l2)
    for n in ("knee_flexion", "hip_flexion", "hip_adduction", "hip_rotation"):
        assert np.allclose(r.column(n), l.column(n), atol=1e-9), n


def test_coupled_jacobian_matches_finite_differences(leg, wild_coupling):
    from kneeopt.leg.inverse_dynamics import coupled_jacobian

    q = _ind(1, knee_flexion=0.7, hip_flexion=0.3)
    G = coupled_jacobian(leg, coupled_state(leg, wild_coupling, q).G_flexion[0])
    h = 1e-6
    for j in range(len(INDEPENDENT)):
        e = np.zeros(len(INDEPENDENT))
        e[j] = h
        dq = (coupled_state(leg, wild_coupling, q + e).q - coupled_state(leg, wild_coupling, q - e).q)
        assert np.allclose(dq[0] / (2 * h), G[:, j], atol=1e-7)
