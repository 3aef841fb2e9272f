"""Batched static optimisation: the closed form and the active-set refinement are exact KKT
points, equal to proxsuite solved tightly, on the bundled squat (full and quad models, with
and without reserves), on saturated frames, with the proxsuite fallback forced; the vectorised
KKT residuals equal the per-frame ones; errors as solve_qp's; the whole chain as
static_optimization's."""

import numpy as np
import pytest

from kneeopt.leg.inverse_dynamics import inverse_dynamics
from kneeopt.leg.loads import Loads
from kneeopt.muscles import batch_so as bs
from kneeopt.muscles import static_optimization as so
from kneeopt.muscles.moment_arms import muscle_kinematics
from kneeopt.muscles.physiology import capacity

#: proxsuite's default tolerance (solve_qp's eps_abs = 1e-9) leaves a muscle at an inactive
#: lower bound up to 1e-7 above it (measured 9.8e-8 on the squat; Ipopt at tol 1e-12 agrees
#: with the batch to 3e-9); at eps_abs = 1e-12 (2000 iterations) it agrees with the batch to
#: 1e-11 or better.
TIGHT = {"eps_abs": 1e-12, "max_iter": 2000}


def _problem(leg, coupling, paths, motion, loads, model, reserves, physiology="linear"):
    idr = inverse_dynamics(leg, coupling, motion, loads)
    mk = muscle_kinematics(paths, coupling, motion.q)
    cap = capacity(paths.muscles, mk.length, mk.moment_arm, motion.qd, physiology)
    names, coords = so.MODELS[model]
    k = leg.independent.index("knee_flexion")
    return so.build_problem(mk, cap, idr, motion.time, motion.q[:, k], names, coords, reserves)


def _scaled(loads, factor):
    return Loads(loads.time, loads.force * factor, loads.point, loads.moment * factor,
                 loads.body, loads.source)


def _assert_exact(res):
    """KKT residuals of an exact solution: round-off only."""
    assert res.equality_residual.max() <= 1e-9
    assert res.stationarity.max() <= 1e-12
    assert res.bound_violation.max() == 0.0
    assert res.complementarity.max() <= 1e-12


@pytest.fixture(scope="module")
def problems(leg, squat_coupling, paths, squat):
    motion, loads = squat
    cases = {("full", None): loads, ("full", 1.0): loads, ("quad", 1.0): loads,
             ("full", 1.0, "x3"): _scaled(loads, 3.0), ("quad", 1.0, "x3"): _scaled(loads, 3.0)}
    return {key: _problem(leg, squat_coupling, paths, motion, ld, key[0], key[1])
            for key, ld in cases.items()}


@pytest.mark.parametrize("key", [("full", None), ("full", 1.0), ("quad", 1.0),
                                 ("full", 1.0, "x3"), ("quad", 1.0, "x3")])
def test_equals_proxsuite_on_the_squat(problems, key):
    p = problems[key]
    res = bs.solve_batch(p)
    _assert_exact(res)
    assert set(res.status) <= {bs.CLOSED_FORM, bs.ACTIVE_SET}
    ref = so.solve_qp(p, **TIGHT)
    assert np.abs(res.activation - ref.activation).max() <= 1e-9
    assert np.abs(res.reserve_torque - ref.reserve_torque).max() <= 1e-6   # N·m
    assert np.abs(res.activation - so.solve_qp(p).activation).max() <= 2e-7
    if key[-1] == "x3":
        # Three times the load: muscles at full activation on many frames.
        assert res.saturation()["saturated_frames"] > 50
        assert (res.activation[res.saturated] == 1.0).all()


def test_closed_form_is_the_minimum_norm_solution(problems):
    """Frames without an active bound: z = W⁺ b (the pseudo-inverse), exactly a KKT point."""
    p = problems[("quad", 1.0)]
    res = bs.solve_batch(p)
    cf = np.flatnonzero(np.array(res.status) == bs.CLOSED_FORM)
    assert cf.size > 100
    for i in cf[::20]:
        W, b = p.frame(i)
        z = np.linalg.pinv(W) @ b
        assert np.allclose(res.activation[i], z[:4], rtol=0, atol=1e-12)
        assert np.allclose(res.reserve_control[i], z[4:], rtol=0, atol=1e-10)
    z, y, sing = bs.closed_form(p.A[cf], p.b[cf], p.reserve_optimal)
    assert not sing.any()
    lo, up = p.bounds()
    eq, st, viol, comp = bs.kkt_residuals_batch(p.A[cf], p.b[cf], p.reserve_optimal, lo, up, z,
                                                y, np.zeros_like(z))
    assert eq.max() <= 1e-12 * np.abs(p.b[cf]).max() and st.max() <= 1e-14
    assert viol.max() == 0.0 and comp.max() == 0.0


def test_proxsuite_fallback(problems):
    """With no active-set iterations allowed, the frames with active bounds go to proxsuite
    (warm-started in frame order) and come back as solve_qp's."""
    p = problems[("quad", 1.0)]
    res = bs.solve_batch(p, max_active_iter=0)
    stat = np.array(res.status)
    assert set(stat) == {bs.CLOSED_FORM, "PROXQP_SOLVED"}
    ref = so.solve_qp(p)
    fb = stat == "PROXQP_SOLVED"
    assert np.abs(res.activation[fb] - ref.activation[fb]).max() <= 1e-8
    assert res.equality_residual.max() <= so.EQUALITY_TOL_NM


def test_batched_kkt_residuals_equal_per_frame(problems):
    p = problems[("full", 1.0)]
    rng = np.random.default_rng(0)
    n = 30
    z = rng.uniform(-0.2, 1.2, (n, p.n_var))
    y, nu = rng.normal(size=(n, 2)) * 50, rng.normal(size=(n, p.n_var))
    lo, up = p.bounds()
    got = bs.kkt_residuals_batch(p.A[:n], p.b[:n], p.reserve_optimal, lo, up, z, y, nu)
    for i in range(n):
        W, b = p.frame(i)
        ref = so.kkt_residuals(W, b, lo, up, z[i], y[i], nu[i])
        assert np.allclose([g[i] for g in got], ref, rtol=1e-13, atol=1e-12)


def test_out_of_reach_frame_is_the_same_error(leg, squat_coupling, paths, squat):
    motion, loads = squat
    p = _problem(leg, squat_coupling, paths, motion, loads, "quad", None)
    with pytest.raises(so.StaticOptimizationError) as ref:
        so.solve_qp(p)
    with pytest.raises(so.StaticOptimizationError) as got:
        bs.solve_batch(p)
    assert str(got.value).split(" [")[0] == str(ref.value).split(" [")[0]
    assert "frame 0 (t = 0.000 s" in str(got.value) and "beyond the muscles' reach" in str(
        got.value)


@pytest.mark.parametrize("physiology", ["linear", "hill"])
def test_whole_chain_equals_static_optimization(leg, squat_coupling, paths, squat, physiology):
    motion, loads = squat
    ref, ref_id, ref_mk = so.static_optimization(leg, squat_coupling, paths, motion, loads,
                                                 "full", physiology, reserves=1.0)
    got, got_id, got_mk = bs.batch_static_optimization(leg, squat_coupling, paths, motion,
                                                       loads, "full", physiology, reserves=1.0,
                                                       chunk=97)
    assert np.abs(got_id.tau - ref_id.tau).max() <= 1e-9
    assert np.abs(got_id.pelvis_wrench - ref_id.pelvis_wrench).max() <= 1e-9
    assert np.abs(got_mk.moment_arm - ref_mk.moment_arm).max() <= 1e-15
    assert np.abs(got.problem.A - ref.problem.A).max() <= 1e-9
    assert np.abs(got.problem.b - ref.problem.b).max() <= 1e-9
    _assert_exact(got)
    assert np.abs(got.activation - so.solve_qp(got.problem, **TIGHT).activation).max() <= 1e-9
    assert np.abs(got.activation - ref.activation).max() <= 2e-7
    # The produced generalized forces reproduce the inverse dynamics.
    produced = got.muscle_torque()
    for j, c in enumerate(got.problem.coordinates):
        assert np.abs(produced[:, j] - got_id.column(c)).max() <= 1e-8
    # Without the kinematics kept, and with the compiled inverse dynamics: the same numbers.
    compact = bs.batch_static_optimization(leg, squat_coupling, paths, motion, loads, "full",
                                           physiology, reserves=1.0, keep_kinematics=False,
                                           backend="compiled")
    assert compact[2] is None
    assert np.abs(compact[1].tau - got_id.tau).max() <= 1e-12
    assert np.abs(compact[0].activation - got.activation).max() <= 1e-12
