"""The numba-compiled RNEA against Pinocchio's, frame by frame (the bundled leg and random
trees of 1-DoF joints with unaligned axes, prismatic joints, rotated placements and massless
bodies; external forces in world frame; transmitted wrenches), and the compiled coupled
inverse dynamics against batch_generalized_forces (squat with its ground reaction, random
motions, a foot, a scaled subject, linear extrapolation, the pelvis residual computed rather
than read off the recursion); bad input."""

import dataclasses

import numpy as np
import pinocchio as pin
import pytest

from kneeopt import resources
from kneeopt.coordinates import INDEPENDENT
from kneeopt.errors import CouplingRangeError, LegModelError
from kneeopt.leg import batch_dynamics as bd
from kneeopt.leg import compiled_dynamics as cd
from kneeopt.leg import tree_plan as tp
from kneeopt.leg.coupling import Coupling
from kneeopt.leg.model import load_leg

REL = 1e-12
_JOINTS = (pin.JointModelRX, pin.JointModelRY, pin.JointModelRZ, pin.JointModelPX,
           pin.JointModelPY, pin.JointModelPZ, "revolute", "prismatic")


def _unit(rng):
    v = rng.normal(size=3)
    return v / np.linalg.norm(v)


def _placement(rng):
    """Identity, pure translation, pure rotation or both (each branch of the kernel)."""
    R = pin.rpy.rpyToMatrix(*rng.uniform(-1, 1, 3))
    p = rng.uniform(-0.3, 0.3, 3)
    return [pin.SE3.Identity(), pin.SE3(np.eye(3), p), pin.SE3(R, np.zeros(3)),
            pin.SE3(R, p)][rng.integers(4)]


def _joint(rng):
    kind = _JOINTS[rng.integers(len(_JOINTS))]
    if kind == "revolute":
        return pin.JointModelRevoluteUnaligned(_unit(rng))
    if kind == "prismatic":
        return pin.JointModelPrismaticUnaligned(_unit(rng))
    return kind()


def _random_tree(seed, njoints=14):
    """A random tree of random 1-DoF joints: a prismatic chain from the universe (no angular
    motion), then random parents, joint types, placements, full inertias; about a third of
    the bodies massless; oblique gravity."""
    rng = np.random.default_rng(seed)
    model = pin.Model()
    j = 0
    for axis in (pin.JointModelPX(), pin.JointModelPrismaticUnaligned(_unit(rng))):
        j = model.addJoint(j, axis, _placement(rng), f"slide{j}")
    for i in range(njoints - 2):
        j = model.addJoint(int(rng.integers(0, j + 1)), _joint(rng), _placement(rng), f"j{i}")
        if rng.uniform() < 0.65:
            A = rng.normal(size=(3, 3)) * 0.1
            model.appendBodyToJoint(j, pin.Inertia(rng.uniform(0.5, 3), rng.uniform(-0.2, 0.2, 3),
                                                   A @ A.T + 0.01 * np.eye(3)), pin.SE3.Identity())
    model.gravity.linear = rng.normal(size=3) * 5
    if seed == 2:
        model.gravity.angular = rng.normal(size=3)     # even the prismatic chain rotates
    return model


def _states(model, n, rng, scale=1.5):
    return tuple(rng.uniform(-scale, scale, (n, model.nv)) for _ in range(3))


def _pinocchio(model, q, v, a, fext_local):
    """pin.rnea per frame with local forces; also data.f (transmitted wrenches, local) and
    data.oMi."""
    data = model.createData()
    tau, f, R = np.empty((len(q), model.nv)), [], []
    for i in range(len(q)):
        forces = pin.StdVec_Force()
        for j in range(model.njoints):
            forces.append(pin.Force(fext_local[i, j]))
        tau[i] = pin.rnea(model, data, q[i], v[i], a[i], forces)
        f.append([data.f[j].vector.copy() for j in range(model.njoints)])
        pin.forwardKinematics(model, data, q[i])
        R.append([data.oMi[j].copy() for j in range(model.njoints)])
    return tau, np.array(f), R


def _world(fext_local, poses):
    """Local joint-frame forces -> world axes, moment about the world origin (oMi.act)."""
    out = np.zeros_like(fext_local)
    for i, frame in enumerate(poses):
        for j in range(1, len(frame)):
            out[i, j] = frame[j].act(pin.Force(fext_local[i, j])).vector
    return out


def _err(got, ref):
    """Largest error relative to the largest reference value."""
    return np.abs(got - ref).max() / max(np.abs(ref).max(), 1e-300)


@pytest.fixture(scope="module")
def foot_leg():
    return load_leg(resources.leg_urdf("right", foot=True))


@pytest.mark.parametrize("which", ["leg", "tree0", "tree1", "tree2"])
def test_rnea_matches_pinocchio(which, leg):
    model = leg.model if which == "leg" else _random_tree(int(which[-1]))
    rng = np.random.default_rng(len(which) + 7)
    plan = tp.tree_plan(model)
    q, v, a = _states(model, 25, rng)
    zero = np.zeros((25, model.njoints, 6))
    ref0, _, poses = _pinocchio(model, q, v, a, zero)
    assert _err(cd.rnea(plan, q, v, a), ref0) <= REL
    fl = rng.normal(size=zero.shape) * 20
    fl[:, 0] = 0.0
    ref, f_local, poses = _pinocchio(model, q, v, a, fl)
    for j in range(1, model.njoints):
        tau, W = cd.rnea(plan, q, v, a, _world(fl, poses), wrench_joint=j)
        assert _err(tau, ref) <= REL
        W_ref = np.array([pin.SE3(poses[i][j].rotation, np.zeros(3)).act(
            pin.Force(f_local[i, j])).vector for i in range(len(q))])
        assert np.abs(W - W_ref).max() <= REL * max(1.0, np.abs(W_ref).max())


def test_loads_on_some_joints_and_massless_subtrees(leg):
    """Loads as a mapping on a massless joint of the patella chain and on the tibia; joints
    beyond every mass and load give zero."""
    model, rng = leg.model, np.random.default_rng(3)
    plan = tp.tree_plan(model)
    q, v, a = _states(model, 30, rng)
    fl = np.zeros((30, model.njoints, 6))
    jt, jp = leg.body_joint("tibia"), leg.joint_id("patella_si")
    fl[:, jt], fl[:, jp] = rng.normal(size=(30, 6)) * 100, rng.normal(size=(30, 6))
    ref, _, poses = _pinocchio(model, q, v, a, fl)
    world = _world(fl, poses)
    assert _err(cd.rnea(plan, q, v, a, {jt: world[:, jt], jp: world[:, jp]}), ref) <= REL
    tree = _random_tree(5)
    tree.addJoint(tree.njoints - 1, pin.JointModelRevoluteUnaligned(_unit(rng)),
                  _placement(rng), "idle_leaf")
    tplan = tp.tree_plan(tree)
    idle = [tplan.iv[j] for j in range(1, tree.njoints) if not tplan.subtree_mass[j]]
    assert idle
    assert np.all(cd.rnea(tplan, *_states(tree, 4, rng))[:, idle] == 0.0)


def test_plan_is_named_read_only_arrays_by_joint_id(leg):
    plan = tp.tree_plan(leg.model)
    nj = leg.model.njoints
    for name, value in plan._asdict().items():
        if isinstance(value, np.ndarray):
            assert not value.flags.writeable, name
            assert value.shape[0] == nj or name == "gravity", name
    assert plan.mass[leg.body_joint("tibia")] == pytest.approx(leg.model.inertias[15].mass)
    assert plan.parent[1] == 0 and plan.parent[0] == -1


def _check_coupled(leg, coupling, q, qd, qdd, wrench, body="tibia"):
    ref = bd.batch_generalized_forces(leg, coupling, q, qd, qdd, wrench, body, backend="numpy")
    got = cd.compiled_generalized_forces(leg, coupling, q, qd, qdd, wrench, body)
    worst = 0.0
    for r, g, what in zip(ref, got, ("tau", "tau_full", "pelvis_wrench")):
        assert g.shape == r.shape, what
        assert _err(g, r) <= REL, what
        worst = max(worst, _err(g, r))
    return worst


def test_coupled_pipeline_on_the_squat(leg, squat_coupling, squat):
    motion, loads = squat
    w = loads.wrench_at_origin(motion.time)
    _check_coupled(leg, squat_coupling, motion.q, motion.qd, motion.qdd, w)
    _check_coupled(leg, squat_coupling, motion.q, motion.qd, motion.qdd, None)
    _check_coupled(leg, squat_coupling, motion.q, None, None, w)          # statics
    plan = cd.coupled_plan(leg, squat_coupling)
    one = cd.compiled_generalized_forces(leg, squat_coupling, motion.q[3], motion.qd[3],
                                         motion.qdd[3], w[3], plan=plan)
    full = cd.compiled_generalized_forces(leg, squat_coupling, motion.q, motion.qd,
                                          motion.qdd, w, plan=plan)
    for o, f in zip(one, full):
        assert np.array_equal(o[0], f[3])


def test_coupled_pipeline_random_motions(leg, leg_left, wild_coupling, foot_leg):
    """Fast random motions on the wild coupling, loads on two bodies and on the pelvis, both
    sides and the leg with a foot."""
    rng = np.random.default_rng(8)
    for lg in (leg, leg_left, foot_leg):
        m = len(lg.independent)
        q = rng.uniform(-0.6, 0.6, (50, m))
        q[:, lg.independent.index("knee_flexion")] = rng.uniform(-0.3, 2.3, 50)
        qd, qdd = rng.uniform(-4, 4, q.shape), rng.uniform(-30, 30, q.shape)
        loads = {"tibia": rng.normal(size=(50, 6)) * 200, "patella": rng.normal(size=(50, 6))}
        if lg.has_foot:
            loads["foot"] = rng.normal(size=(50, 6)) * 300
        _check_coupled(lg, wild_coupling, q, qd, qdd, loads)
        _check_coupled(lg, wild_coupling, q, qd, qdd, rng.normal(size=(50, 6)) * 50, "pelvis")


def test_coupled_pipeline_scaled_subject(tmp_path, squat_coupling, squat):
    """A subject scaled from the generic leg: coupling translations scaled by the femur."""
    from kneeopt.leg.specimen import specimen_to_urdf
    from kneeopt.reports.subject_report import scaled_subject

    path = tmp_path / "subject.urdf"
    path.write_text(specimen_to_urdf(scaled_subject(110.0, 2.0).specimen))
    subject = load_leg(path)
    assert subject.knee_translation_scale != 1.0
    motion, loads = squat
    m = motion.on(subject)
    _check_coupled(subject, squat_coupling, m.q, m.qd, m.qdd,
                   {"foot": loads.wrench_at_origin(m.time)})


def test_pelvis_residual_computed_when_the_chain_has_mass(leg, squat_coupling, squat):
    """Mass on a pelvis translation: the residual is no longer the wrench through the pelvis
    joint and comes from pelvis_residual, as in batch_generalized_forces."""
    model = leg.model.copy()
    model.inertias[leg.joint_id("pelvis_ty")] = pin.Inertia(2.0, np.array([0.1, 0.0, 0.0]),
                                                            np.eye(3) * 0.01)
    heavy = dataclasses.replace(leg, model=model)
    motion, loads = squat
    assert not cd.coupled_plan(heavy, squat_coupling).pelvis_chain_massless
    _check_coupled(heavy, squat_coupling, motion.q, motion.qd, motion.qdd,
                   loads.wrench_at_origin(motion.time))


def test_coupling_range_and_linear_extrapolation(leg, squat_coupling):
    rng = np.random.default_rng(11)
    lo, hi = squat_coupling.range
    q = rng.uniform(-0.3, 0.3, (20, len(INDEPENDENT)))
    k = INDEPENDENT.index("knee_flexion")
    q[:, k] = np.linspace(lo - 0.3, hi + 0.3, 20)
    q[5, k], q[6, k] = lo, hi                                  # the end knots exactly
    with pytest.raises(CouplingRangeError, match="outside the coupling's data range"):
        cd.compiled_generalized_forces(leg, squat_coupling, q)
    linear = Coupling(squat_coupling.names, squat_coupling.flexion, squat_coupling.values,
                      "linear", spline="fmm")
    qd, qdd = rng.normal(size=q.shape), rng.normal(size=q.shape)
    _check_coupled(leg, linear, q, qd, qdd, rng.normal(size=(20, 6)) * 100)


def test_unsupported_joints_and_bad_input_are_clear_errors(leg, squat_coupling):
    model = pin.Model()
    model.addJoint(0, pin.JointModelSpherical(), pin.SE3.Identity(), "ball")
    with pytest.raises(LegModelError, match=r"nq=4, nv=3.*pin\.rnea"):
        tp.tree_plan(model)
    model = pin.Model()
    model.addJoint(0, pin.JointModelHX(), pin.SE3.Identity(), "screw")
    with pytest.raises(LegModelError, match=r"'screw' is a JointModelHX.*Fix"):
        tp.tree_plan(model)
    plan = tp.tree_plan(leg.model)
    z = np.zeros((3, leg.model.nv))
    with pytest.raises(bd.DynamicsInputError, match=r"v must have shape \(N, 21\)"):
        cd.rnea(plan, z, z[:, :5], z)
    with pytest.raises(bd.DynamicsInputError, match=r"joint 99.*model.getJointId"):
        cd.rnea(plan, z, z, z, {99: np.zeros((3, 6))})
    q = np.zeros((3, len(INDEPENDENT)))
    with pytest.raises(bd.DynamicsInputError, match=r"qd_ind must have shape \(3, 10\)"):
        cd.compiled_generalized_forces(leg, squat_coupling, q, q[:, :4])
    other = Coupling(squat_coupling.names, squat_coupling.flexion, squat_coupling.values)
    plan = cd.coupled_plan(leg, squat_coupling)
    with pytest.raises(ValueError, match="another coupling"):
        cd.compiled_generalized_forces(leg, other, q, plan=plan)
    foot = load_leg(resources.leg_urdf("right", foot=True))
    with pytest.raises(ValueError, match="leg with other joints"):
        cd.compiled_generalized_forces(foot, squat_coupling, np.zeros((3, 11)), plan=plan)
    q[1, INDEPENDENT.index("knee_flexion")] = np.nan        # NaN in, NaN out (as scipy)
    linear = Coupling(squat_coupling.names, squat_coupling.flexion, squat_coupling.values,
                      "linear")
    tau, tau_full, _ = cd.compiled_generalized_forces(leg, linear, q)
    ref = bd.batch_generalized_forces(leg, linear, q)
    assert np.isnan(tau[1]).any() and np.array_equal(np.isnan(tau_full), np.isnan(ref[1]))


def test_backends_of_batch_generalized_forces(monkeypatch, leg, squat_coupling, squat):
    """'compiled' and 'numpy' give the same numbers; 'auto' takes the compiled kernel from
    COMPILED_FROM_FRAMES frames; an unknown backend is refused by name."""
    motion, loads = squat
    args = (leg, squat_coupling, motion.q, motion.qd, motion.qdd,
            loads.wrench_at_origin(motion.time), "tibia", leg.dynamics)
    ref = bd.batch_generalized_forces(*args, backend="numpy")
    got = bd.batch_generalized_forces(*args, backend="compiled")
    for r, g in zip(ref, got):
        assert _err(g, r) <= REL
    n = len(motion.time)
    assert not bd.use_compiled("auto", n) and bd.use_compiled("compiled", 1)
    assert not bd.use_compiled("numpy", 10 ** 9)
    assert bd.use_compiled("auto", bd.COMPILED_FROM_FRAMES)
    calls = []
    monkeypatch.setattr(cd, "compiled_generalized_forces",
                        lambda *a, **k: calls.append(len(a[2])) or got)
    monkeypatch.setattr(bd, "COMPILED_FROM_FRAMES", n)
    bd.batch_generalized_forces(*args)
    bd.batch_generalized_forces(*(args[:2] + (motion.q[:-1], motion.qd[:-1], motion.qdd[:-1],
                                              args[5][:-1]) + args[6:]))
    assert calls == [n]                    # n frames compiled, n - 1 not
    with pytest.raises(bd.DynamicsInputError, match=r"backend must be one of \['auto', "
                       r"'compiled', 'numpy'\], got 'fast'"):
        bd.batch_generalized_forces(*args, backend="fast")
