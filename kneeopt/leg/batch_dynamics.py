"""Inverse dynamics of many frames at once: Pinocchio's RNEA batched over frames in numpy.

Pinocchio computes one configuration per call; from Python each ``pin.rnea`` costs about
3–8 µs for the leg, most of it call overhead. Here the recursive Newton–Euler algorithm
(Featherstone 2008, *Rigid Body Dynamics Algorithms*, Springer, §5.3 and Table 5.1; the
form of Pinocchio's ``rnea``) runs once over the joints of the kinematic tree, every
operation acting on all frames together (frames-last arrays, each row a contiguous run of
frames):

* forward pass, joint ``j`` with parent ``λ``: ``v_j = X_j v_λ + S_j q̇_j`` and
  ``a_j = X_j a_λ + S_j q̈_j + v_j × S_j q̇_j`` with ``a_0 = −g`` (gravity as a base
  acceleration, Featherstone §5.3);
* body forces ``f_j = I_j a_j + v_j ×* I_j v_j − f_j^ext``;
* backward pass ``τ_j = S_jᵀ f_j``, ``f_λ += X_jᵀ f_j`` (``X_jᵀ`` the dual of ``X_j``).

Everything is in Pinocchio's local joint frames with Pinocchio's conventions (spatial vectors
linear part first; a joint's frame is its child body's frame; ``model.jointPlacements[j]`` is
that frame at q = 0 in the parent joint's frame). The structure is read from the model —
``model.joints``, ``jointPlacements``, ``inertias``, ``parents``, ``gravity`` — so any tree of
one-degree-of-freedom joints works: revolute about x, y, z or any unit axis
(``JointModelRevoluteUnaligned``), prismatic likewise. Its constants are used to skip work:
a joint about ±e_k rotates two components, a placement without rotation or offset costs
nothing, a massless body has no inertial force. An unaligned axis ``u`` is handled as
``R_u(q) = Q R_z(q) Qᵀ`` with a constant ``Q`` taking e_z to ``u``.

:func:`batch_generalized_forces` is the coupled inverse dynamics of
:func:`kneeopt.leg.inverse_dynamics.generalized_forces` on top of it (same outputs), in
chunks of frames so that long motions keep a bounded working set; for long motions (or when
asked, ``backend='compiled'``) it runs the same algorithm frame by frame in a numba kernel
instead (:mod:`kneeopt.leg.compiled_dynamics`).
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from kneeopt.errors import KneeoptError, LegModelError

if TYPE_CHECKING:                  # tree_plan imports this module
    from kneeopt.leg.tree_plan import TreePlan

#: Frames per chunk: large enough that numpy's per-call cost (about 0.45 ms a chunk for the
#: leg) is small against the work, small enough that each row (4 x 8 bytes per frame) stays
#: in the core's caches (measured best near 1,000 here; 0.7–0.8 µs per frame of work).
DEFAULT_CHUNK = 1024

#: Implementations of :func:`batch_generalized_forces`.
BACKENDS = ("auto", "compiled", "numpy")
#: Frames from which ``backend='auto'`` takes the compiled kernel: there the time it saves
#: (about 1.1 µs a frame, ``benchmarks/bench_inverse_dynamics.py``) exceeds its one-off cost
#: in a process that has not loaded it yet (about 0.4 s: importing numba, 0.2 s, and reading
#: the cached kernel, 0.2 s).
COMPILED_FROM_FRAMES = 400_000

#: Components a rotation about axis k mixes, in cyclic order (k, a, b): _CYCLIC[k] = (a, b).
_CYCLIC = ((1, 2), (2, 0), (0, 1))


class DynamicsInputError(KneeoptError, ValueError):
    """Arrays given to the batched dynamics have the wrong shape or frame convention."""


@dataclass(frozen=True)
class JointPlan:
    """Constants of one joint for the batched recursion (all in SI, Pinocchio frames).

    The joint moves about or along ``sign · e_k`` of a working frame W; W is the joint's
    local frame C rotated by ``post`` (``u_C = post @ u_W``; None when the axis is aligned,
    W = C).

    Attributes
    ----------
    id, parent : int
        Pinocchio joint ids.
    iv : int
        Velocity (= configuration) index.
    revolute : bool
        Revolute (True) or prismatic.
    k, sign : int, float
        Axis index and sign in W.
    axis : ndarray (3,)
        Unit axis in the joint's local frame C.
    pre : ndarray (3, 3) or None
        Rotation of W (at q = 0) in the parent joint's frame: placement rotation times
        ``post``; None for identity.
    post : ndarray (3, 3) or None
        Rotation of W in C (None: identity).
    offset : ndarray (3,) or None
        Placement translation in the parent joint's frame, m (None: zero).
    mass : float
        kg; 0 for a massless body (no inertial force is computed).
    lever : ndarray (3,)
        Centre of mass in C, m.
    inertia : ndarray (3, 3)
        Rotational inertia about the centre of mass, C axes, kg·m².
    inertia_diagonal : bool
        ``inertia`` is diagonal (three products instead of a matrix product).
    """

    id: int
    parent: int
    iv: int
    revolute: bool
    k: int
    sign: float
    axis: np.ndarray
    pre: np.ndarray | None
    post: np.ndarray | None
    offset: np.ndarray | None
    mass: float
    lever: np.ndarray
    inertia: np.ndarray
    inertia_diagonal: bool


@dataclass(frozen=True)
class RneaPlan:
    """A Pinocchio model of 1-DoF joints prepared for :func:`rnea` (immutable; build once).

    Attributes
    ----------
    nv, njoints : int
        As the Pinocchio model (``njoints`` counts the universe, joint 0).
    joints : tuple[JointPlan]
        Joints 1 .. njoints−1 in Pinocchio's order (every parent before its children).
    gravity : ndarray (6,)
        ``model.gravity`` [linear (m/s²); angular (rad/s²)], world frame.
    ancestors : tuple[frozenset]
        Per joint id, the ids on its path from the universe (itself included).
    names : tuple[str]
        Joint names, by id.
    iv, sign, revolute_mask : ndarray (njoints − 1,)
        Per joint of ``joints``: velocity index, axis sign, revolute or not.
    revolute_id, revolute_iv, revolute_sign : ndarray
        Ids, velocity indices and signs of the revolute joints (their sines and cosines are
        computed together).
    bodies : tuple[JointPlan]
        The joints whose bodies have mass.
    nchildren : tuple[int]
        Number of child joints, by id.
    """

    nv: int
    njoints: int
    joints: tuple
    gravity: np.ndarray
    ancestors: tuple
    names: tuple
    iv: np.ndarray
    sign: np.ndarray
    revolute_mask: np.ndarray
    revolute_id: np.ndarray
    revolute_iv: np.ndarray
    revolute_sign: np.ndarray
    bodies: tuple
    nchildren: tuple


def _joint_axis(jm, name):
    """(revolute, unit axis in the joint frame) of a 1-DoF Pinocchio joint model."""
    short = jm.shortname()
    if short in ("JointModelRX", "JointModelRY", "JointModelRZ",
                 "JointModelPX", "JointModelPY", "JointModelPZ"):
        axis = np.zeros(3)
        axis["XYZ".index(short[-1])] = 1.0
        return short[-2] == "R", axis
    if short in ("JointModelRevoluteUnaligned", "JointModelPrismaticUnaligned"):
        axis = np.array(jm.extract().axis, float)
        return short == "JointModelRevoluteUnaligned", axis / np.linalg.norm(axis)
    raise LegModelError(f"joint '{name}' is a {short}; the batched dynamics handles revolute and "
                        "prismatic joints with one degree of freedom (RX/RY/RZ, PX/PY/PZ, "
                        "RevoluteUnaligned, PrismaticUnaligned). Fix: model the joint as a "
                        "chain of such joints, or use pin.rnea")


def _working_frame(axis):
    """(k, sign, post): the axis as sign·e_k of a frame W, ``post`` = rotation of W in C."""
    k = int(np.argmax(np.abs(axis)))
    if abs(abs(axis[k]) - 1.0) < 1e-14:
        return k, float(np.sign(axis[k])), None
    # Orthonormal, right-handed basis with e_z along the axis: Q e_z = axis.
    helper = np.eye(3)[int(np.argmin(np.abs(axis)))]
    e1 = np.cross(helper, axis)
    e1 /= np.linalg.norm(e1)
    return 2, 1.0, np.column_stack([e1, np.cross(axis, e1), axis])


def _joint_plan(model, j):
    name = model.names[j]
    if model.nqs[j] != 1 or model.nvs[j] != 1 or model.idx_qs[j] != model.idx_vs[j]:
        raise LegModelError(f"joint '{name}' has nq={model.nqs[j]}, nv={model.nvs[j]}; the batched "
                            "dynamics needs one configuration and one velocity per joint. Fix: "
                            "use bounded revolute or prismatic joints, or pin.rnea")
    revolute, axis = _joint_axis(model.joints[j], name)
    k, sign, post = _working_frame(axis)
    M = model.jointPlacements[j]
    rot = np.array(M.rotation)
    pre = rot if post is None else rot @ post
    if np.array_equal(pre, np.eye(3)):
        pre = None
    offset = np.array(M.translation)
    inertia = model.inertias[j]
    Ic = np.array(inertia.inertia)
    return JointPlan(j, int(model.parents[j]), int(model.idx_vs[j]), revolute, k, sign, axis,
                     pre, post, offset if offset.any() else None, float(inertia.mass),
                     np.array(inertia.lever), Ic, bool(np.array_equal(Ic, np.diag(np.diag(Ic)))))


def rnea_plan(model: pin.Model) -> RneaPlan:
    """Read a Pinocchio model into an :class:`RneaPlan` for :func:`rnea`.

    Raises
    ------
    LegModelError
        A joint that is not a one-DoF revolute or prismatic joint (names it), or ``nq != nv``.
    """
    if model.nq != model.nv:
        raise LegModelError(f"model has nq={model.nq}, nv={model.nv}; the batched dynamics "
                            "needs one configuration per velocity. Fix: use bounded revolute "
                            "and prismatic joints only, or pin.rnea")
    joints = tuple(_joint_plan(model, j) for j in range(1, model.njoints))
    anc = [frozenset()]
    for jp in joints:
        anc.append(anc[jp.parent] | {jp.id})
    g = model.gravity
    rev = [jp for jp in joints if jp.revolute]
    return RneaPlan(model.nv, model.njoints, joints, np.r_[g.linear, g.angular], tuple(anc),
                    tuple(model.names), np.array([jp.iv for jp in joints], int),
                    np.array([jp.sign for jp in joints]),
                    np.array([jp.revolute for jp in joints], bool),
                    np.array([jp.id for jp in rev], int), np.array([jp.iv for jp in rev], int),
                    np.array([jp.sign for jp in rev]), tuple(jp for jp in joints if jp.mass > 0),
                    tuple(int(c) for c in np.bincount(np.array(model.parents[1:], int),
                                                      minlength=model.njoints)))


# --- spatial vectors as rows ------------------------------------------------------------
# Component by component, frames last, so that every operation runs over contiguous memory
# and a component a joint leaves alone is shared, not copied. A motion is a list of three
# rows (4n,): component i of [v_lin | v_ang | a_lin | a_ang] (velocity and acceleration, n
# frames each); a force is three rows (2n,): component i of [force | moment]. A rotation
# about e_k mixes rows a and b (_CYCLIC[k]) and leaves row k.


def _rot_rows(U, k, c, s, transpose):
    """Rows of R_k(q) U, or of R_k(q)ᵀ U; ``c``, ``s`` cosines and signed sines tiled as the
    rows are. Row k is shared with ``U``."""
    a, b = _CYCLIC[k]
    ua, ub = U[a], U[b]
    na, nb, t = ua * c, ub * c, ub * s
    if transpose:
        na += t
        np.multiply(ua, s, out=t)
        nb -= t
    else:
        na -= t
        np.multiply(ua, s, out=t)
        nb += t
    out = [None, None, None]
    out[a], out[b], out[k] = na, nb, U[k]
    return out


def _matrix_rows(M, U):
    """Rows of M @ U for a constant matrix M (3, 3)."""
    return list(M @ np.stack(U))


def _offset_motion(p, X, n):
    """Motion rows at a new origin ``p`` (parent frame): v − p × ω for velocity and
    acceleration (Featherstone 2008, ch. 2); the angular rows are shared."""
    out = list(X)
    for i in range(3):
        j, k = _CYCLIC[i]
        if not (p[j] or p[k]):
            continue
        row = X[i].copy()
        lin = row.reshape(4, n)[0::2]
        if p[j]:
            lin -= p[j] * X[k].reshape(4, n)[1::2]
        if p[k]:
            lin += p[k] * X[j].reshape(4, n)[1::2]
        out[i] = row
    return out


def _shift_moment(p, F, n, sign):
    """Force rows with the moment moved: m + sign · p × f (sign −1: to a point p away)."""
    out = list(F)
    for i in range(3):
        j, k = _CYCLIC[i]
        if not (p[j] or p[k]):
            continue
        row = F[i].copy()
        if p[j]:
            row[n:] += (sign * p[j]) * F[k][:n]
        if p[k]:
            row[n:] -= (sign * p[k]) * F[j][:n]
        out[i] = row
    return out


def _forward_joint(jp, X, n, q, qd, qdd, cs, ang_zero):
    """Motion rows of joint ``jp`` in its own frame from its parent's ``X`` (not modified).

    ``q``, ``qd``, ``qdd`` (n,) are the joint's coordinate and rates; ``cs`` the cosines and
    signed sines of q (revolute). ``ang_zero``: the
    parent's angular rows are all zero (a chain of translations from the universe). Returns
    the rows and the new ``ang_zero``.
    """
    if jp.offset is not None and not ang_zero:
        X = _offset_motion(jp.offset, X, n)
    if jp.pre is not None:
        X = _matrix_rows(jp.pre.T, X)
    if jp.revolute:
        X, ang_zero = _revolute_motion(jp, X, n, qd, qdd, cs), False
    else:
        X = _prismatic_motion(jp, X, n, q, qd, qdd, ang_zero)
    return (X if jp.post is None else _matrix_rows(jp.post, X)), ang_zero


def _revolute_motion(jp, X, n, qd, qdd, cs):
    """Rotation about sign·e_k by q, then S q̇, S q̈ and the bias v_j × S q̇, working frame."""
    k, (a, b) = jp.k, _CYCLIC[jp.k]
    add, sub = (np.add, np.subtract) if jp.sign > 0 else (np.subtract, np.add)
    X = _rot_rows(X, k, *_tiled(cs, 4), transpose=True)
    row = X[k].copy()
    add(row[n:2 * n], qd, out=row[n:2 * n])
    add(row[3 * n:], qdd, out=row[3 * n:])
    X[k] = row
    # v_j × S q̇ with S q̇ = (0, w e_k): (v × w e_k, ω × w e_k) joins the acceleration.
    m = 2 * n
    w2 = np.concatenate((qd, qd))
    t = X[b][:m] * w2
    add(X[a][m:], t, out=X[a][m:])
    np.multiply(X[a][:m], w2, out=t)
    sub(X[b][m:], t, out=X[b][m:])
    return X


def _prismatic_motion(jp, X, n, q, qd, qdd, ang_zero):
    """Translation along sign·e_k by q, then S q̇, S q̈ and the bias v_j × S q̇."""
    k, (a, b) = jp.k, _CYCLIC[jp.k]
    add = np.add if jp.sign > 0 else np.subtract
    X = list(X)
    row = X[k].copy()
    add(row[:n], qd, out=row[:n])
    add(row[2 * n:3 * n], qdd, out=row[2 * n:3 * n])
    X[k] = row
    if ang_zero:
        return X         # no rotation so far: translating changes nothing else
    xa, xb = X[a], X[b]
    na, nb = xa.copy(), xb.copy()
    A, B, XA, XB = (r.reshape(4, n) for r in (na, nb, xa, xb))
    # v − (d e_k) × ω at the child origin, for the velocity and the acceleration; then
    # v_j × S q̇ with S q̇ = (w e_k, 0): (ω × w e_k, 0).
    d = q if jp.sign > 0 else -q
    A[0::2] += d * XB[1::2]
    B[0::2] -= d * XA[1::2]
    w = qd if jp.sign > 0 else -qd
    A[2] += w * XB[1]
    B[2] -= w * XA[1]
    X[a], X[b] = na, nb
    return X


def _body_force(jp, X, n):
    """f = I a + v ×* I v of joint ``jp``'s body: force rows (2n,), its local frame.

    With the velocity and acceleration of the centre of mass c, ``v_c = v − c × ω`` and
    ``a_c = a − c × α``, the force is ``f = m (a_c + ω × v_c)`` and the moment about c
    ``I_c α + ω × I_c ω`` (the body's Newton–Euler equations, Featherstone 2008, ch. 2);
    the moment about the joint origin adds ``c × f``. Zero entries of c cost nothing.
    """
    R = [r.reshape(4, n) for r in X]
    v, w, acc, alpha = ([R[i][blk] for i in range(3)] for blk in range(4))
    c = jp.lever
    vc = _sub_cross_const(v, c, w)
    ac = _sub_cross_const(acc, c, alpha)
    f = _cross_rows(w, vc)
    for i in range(3):
        f[i] += ac[i]
        f[i] *= jp.mass
    if jp.inertia_diagonal:
        Iw = [jp.inertia[i, i] * w[i] for i in range(3)]
        Ia = [jp.inertia[i, i] * alpha[i] for i in range(3)]
    else:
        Iw = list(jp.inertia @ np.stack(w))
        Ia = list(jp.inertia @ np.stack(alpha))
    mom = _cross_rows(w, Iw)
    cf = _sub_cross_const([0.0, 0.0, 0.0], c, f)        # −c × f
    out = []
    for i in range(3):
        row = np.empty(2 * n)
        row[:n] = f[i]
        np.add(mom[i], Ia[i], out=row[n:])
        if not isinstance(cf[i], float):
            row[n:] -= cf[i]
        out.append(row)
    return out


def _sub_cross_const(u, c, w):
    """Rows of u − c × w for a constant c (3,); rows c leaves alone are shared with u."""
    out = list(u)
    for i in range(3):
        j, k = _CYCLIC[i]
        if c[j]:
            out[i] = out[i] - c[j] * w[k]
        if c[k]:
            out[i] = out[i] + c[k] * w[j]
    return out


def _cross_rows(a, b):
    """Rows of a × b for rows a, b (n,)."""
    out = []
    for i in range(3):
        j, k = _CYCLIC[i]
        r = a[j] * b[k]
        r -= a[k] * b[j]
        out.append(r)
    return out


def _backward_joint(jp, F, n, d, cs, tau):
    """The joint's force rows in its parent's frame from its own rows ``F``; τ_j = Sᵀ f
    written into ``tau`` (n,)."""
    Y = F if jp.post is None else _matrix_rows(jp.post.T, F)
    k, (a, b) = jp.k, _CYCLIC[jp.k]
    np.multiply(Y[k][n:] if jp.revolute else Y[k][:n], jp.sign, out=tau)
    if jp.revolute:
        Y = _rot_rows(Y, k, *_tiled(cs, 2), transpose=False)
    else:
        # Moment about the parent-side origin: m + (d e_k) × f.
        na, nb = Y[a].copy(), Y[b].copy()
        na[n:] -= d * Y[b][:n]
        nb[n:] += d * Y[a][:n]
        Y = list(Y)
        Y[a], Y[b] = na, nb
    if jp.pre is not None:
        Y = _matrix_rows(jp.pre, Y)
    if jp.offset is not None:
        Y = _shift_moment(jp.offset, Y, n, 1.0)
    return Y


def _force_down(jp, F, n, d, cs):
    """Force rows in the parent's frame -> the joint's frame (inverse of the backward step)."""
    if jp.offset is not None:
        F = _shift_moment(jp.offset, F, n, -1.0)
    if jp.pre is not None:
        F = _matrix_rows(jp.pre.T, F)
    k, (a, b) = jp.k, _CYCLIC[jp.k]
    if jp.revolute:
        F = _rot_rows(F, k, *_tiled(cs, 2), transpose=True)
    else:
        # Moment about the child origin: m − (d e_k) × f.
        na, nb = F[a].copy(), F[b].copy()
        na[n:] += d * F[b][:n]
        nb[n:] -= d * F[a][:n]
        F = list(F)
        F[a], F[b] = na, nb
    return F if jp.post is None else _matrix_rows(jp.post, F)


def _world_rotations(plan, needed, n, cs):
    """World rotation of the joints in ``needed`` (with their ancestors), ``data.oMi[j]``'s,
    by columns: three rows (3n,), row i column i (n frames per component). None: identity."""
    R = {0: None}
    for jp in plan.joints:
        if jp.id not in needed:
            continue
        Rw = R[jp.parent]
        if jp.pre is not None:
            Rw = _identity_columns(n) if Rw is None else Rw
            Rw = _matrix_rows(jp.pre.T, Rw)                  # R · pre, column by column
        if jp.revolute:
            Rw = _identity_columns(n) if Rw is None else Rw
            Rw = _rot_rows(Rw, jp.k, *_tiled(cs[jp.id], 3),
                           transpose=True)                     # R · R_k(q)
        if jp.post is not None:
            Rw = _matrix_rows(jp.post, _identity_columns(n) if Rw is None else Rw)
        R[jp.id] = Rw
    return R


def _identity_columns(n):
    return list(np.repeat(np.eye(3), n, axis=1))


def _to_world(R, F, n):
    """Force rows in a joint frame -> world axes (same point), (6, n) [f; m]."""
    F2 = np.stack(F).reshape(3, 2, n)
    if R is not None:
        F2 = np.einsum("irn,ipn->rpn", np.stack(R).reshape(3, 3, n), F2)
    return np.ascontiguousarray(F2.transpose(1, 0, 2)).reshape(6, n)


def _trig(plan, qT):
    """Per revolute joint id, the cosines and signed sines (sign · sin q) of its angle, (n,)."""
    qr = qT[plan.revolute_iv]
    c, s = np.cos(qr), plan.revolute_sign[:, None] * np.sin(qr)
    return {j: (c[r], s[r]) for r, j in enumerate(plan.revolute_id)}


def _tiled(cs, times):
    """Cosines and sines repeated ``times`` over, to rotate rows of that many blocks at once
    (made when needed rather than kept: fewer fresh pages, which cost here)."""
    c, s = cs
    return np.concatenate((c,) * times), np.concatenate((s,) * times)


def _local_loads(plan, fext, frame, n, qT, cs):
    """External forces as rows in each loaded joint's frame: {joint id: rows (2n,)}."""
    out = {}
    for j, w in fext.items():
        W = np.asarray(w, float).T                      # (6, n)
        F = list(np.concatenate([W[:3], W[3:]], axis=1))
        if frame == "world":
            for jp in plan.joints:
                if jp.id in plan.ancestors[j]:
                    F = _force_down(jp, F, n, jp.sign * qT[jp.iv], cs.get(jp.id))
        out[j] = F
    return out


def _rnea_chunk(plan, qT, vT, aT, fext, frame, wrench_joints):
    """RNEA of one chunk, frames-last inputs (nv, n). Returns τ (nv, n) and the wrenches."""
    n = qT.shape[1]
    cs = _trig(plan, qT)
    X = {0: list(np.concatenate([np.zeros((3, 2 * n)), np.repeat(-plan.gravity[:3, None], n, 1),
                                 np.repeat(-plan.gravity[3:, None], n, 1)], axis=1))}
    zero = {0: not plan.gravity[3:].any()}
    left = list(plan.nchildren)
    F = {}
    for jp in plan.joints:
        i = jp.iv
        rows, z = _forward_joint(jp, X[jp.parent], n, qT[i], vT[i], aT[i], cs.get(jp.id),
                                 zero[jp.parent])
        left[jp.parent] -= 1
        if not left[jp.parent]:
            del X[jp.parent]           # keep only the rows children still need
        if jp.mass > 0.0:
            F[jp.id] = _body_force(jp, rows, n)
        if left[jp.id]:
            X[jp.id], zero[jp.id] = rows, z
    for j, ext in _local_loads(plan, fext, frame, n, qT, cs).items():
        F[j] = [-e for e in ext] if j not in F else [f - e for f, e in zip(F[j], ext)]
    needed = set().union(*(plan.ancestors[j] for j in wrench_joints)) if wrench_joints else ()
    R = _world_rotations(plan, needed, n, cs) if needed else {}
    tau = np.zeros((plan.nv, n))
    wrenches = {}
    for jp in reversed(plan.joints):
        Fj = F.pop(jp.id, None)
        if Fj is None:
            continue           # nothing with mass or load beyond this joint
        if jp.id in wrench_joints:
            wrenches[jp.id] = _to_world(R[jp.id], Fj, n)
        Y = _backward_joint(jp, Fj, n, qT[jp.iv] if jp.sign > 0 else -qT[jp.iv], cs.get(jp.id),
                            tau[jp.iv])
        if not jp.parent:
            continue
        if jp.parent in F:
            for row, y in zip(F[jp.parent], Y):
                row += y
        else:
            F[jp.parent] = Y
    return tau, wrenches


def _external_forces(plan, fext, n):
    """Normalise ``fext`` to {joint id: (n, 6)}, dropping joints with no force."""
    if fext is None:
        return {}
    if isinstance(fext, Mapping):
        out = {}
        for j, w in fext.items():
            w = np.asarray(w, float)
            if not 0 < int(j) < plan.njoints or w.shape != (n, 6):
                raise DynamicsInputError(
                    f"external force on joint {j!r}: expected a joint id in 1..{plan.njoints - 1} "
                    f"and an array ({n}, 6), got shape {w.shape}. Fix: key forces by Pinocchio "
                    "joint id (model.getJointId(name)), one row [f; m] per frame")
            out[int(j)] = w
        return out
    arr = np.asarray(fext, float)
    if arr.shape != (n, plan.njoints, 6):
        raise DynamicsInputError(f"fext must have shape ({n}, {plan.njoints}, 6) (frames, "
                                 f"joints including the universe, [f; m]); got {arr.shape}. Fix: "
                                 "pass one spatial force per joint and frame, or a mapping "
                                 "joint id -> (N, 6)")
    return {j: arr[:, j] for j in range(1, plan.njoints) if arr[:, j].any()}


def _check_state(plan, q, v, a):
    arrs = []
    for name, x in (("q", q), ("v", v), ("a", a)):
        x = np.atleast_2d(np.asarray(x, float))
        if x.ndim != 2 or x.shape[1] != plan.nv:
            raise DynamicsInputError(f"{name} must have shape (N, {plan.nv}) (frames, joint "
                                     f"velocities), got {x.shape}. Fix: one row per frame")
        arrs.append(x)
    if not arrs[0].shape == arrs[1].shape == arrs[2].shape:
        raise DynamicsInputError(f"q, v, a must have the same shape, got {arrs[0].shape}, "
                                 f"{arrs[1].shape}, {arrs[2].shape}. Fix: one row per frame in "
                                 "each")
    return arrs


def rnea(plan: RneaPlan, q, v, a, fext=None, frame: str = "world", wrench_joints=(),
         chunk: int = DEFAULT_CHUNK):
    """Generalized forces of every frame (Pinocchio's ``rnea``, batched).

    Parameters
    ----------
    plan : RneaPlan
        From :func:`rnea_plan`.
    q, v, a : array (N, nv)
        Joint configurations (rad, m), velocities and accelerations, Pinocchio's order.
    fext : array (N, njoints, 6) or mapping joint id -> array (N, 6), optional
        External spatial force on each joint's body, [force (N); moment (N·m)]. With
        ``frame='world'`` (default) in world axes and the moment about the world origin
        (what :meth:`kneeopt.leg.loads.Loads.wrench_at_origin` returns); with
        ``frame='local'`` in the joint's local frame about its origin, as ``pin.rnea``'s
        ``fext``. Joint 0 (the universe) is ignored.
    frame : {'world', 'local'}
        Frame of ``fext``.
    wrench_joints : sequence of int
        Joints whose transmitted wrench to return: the spatial force the parent exerts on
        the subtree through the joint (the joint's body and all beyond it), world axes,
        moment about the joint's origin.
    chunk : int
        Frames per pass (bounds the working memory: about 1 kB per frame and joint).

    Returns
    -------
    tau : ndarray (N, nv)
        Generalized forces (N·m for revolute, N for prismatic joints), equal to
        ``pin.rnea(model, data, q[i], v[i], a[i], fext_local[i])`` for each frame ``i``.
    wrenches : ndarray (N, len(wrench_joints), 6)
        Only if ``wrench_joints`` is non-empty: [force (N); moment (N·m)] per joint.

    Raises
    ------
    DynamicsInputError
        Shapes that do not match the model, or an unknown ``frame``.
    """
    q, v, a = _check_state(plan, q, v, a)
    if frame not in ("world", "local"):
        raise DynamicsInputError(f"frame must be 'world' or 'local', got {frame!r}. Fix: "
                                 "'world' for wrenches about the world origin in world axes, "
                                 "'local' for Pinocchio's joint frames")
    n = q.shape[0]
    forces = _external_forces(plan, fext, n)
    wj = tuple(int(j) for j in wrench_joints)
    tau = np.empty((n, plan.nv))
    wr = np.empty((n, len(wj), 6))
    chunk = max(int(chunk), 1)
    for lo in range(0, n, chunk):
        sl = slice(lo, min(lo + chunk, n))
        t, w = _rnea_chunk(plan, np.ascontiguousarray(q[sl].T), np.ascontiguousarray(v[sl].T),
                           np.ascontiguousarray(a[sl].T), {j: f[sl] for j, f in forces.items()},
                           frame, wj)
        tau[sl] = t.T
        for i, j in enumerate(wj):
            # A subtree without mass or load transmits nothing.
            wr[sl, i] = w[j].T if j in w else 0.0
    return (tau, wr) if wj else tau


# --- the coupled leg -----------------------------------------------------------------------


@dataclass(frozen=True)
class LegDynamics:
    """A :class:`~kneeopt.leg.model.Leg` prepared for :func:`batch_generalized_forces`.

    Attributes
    ----------
    plan : RneaPlan
        The leg's Pinocchio model read for :func:`rnea`.
    pelvis_joint : int
        Joint that carries the pelvis body.
    pelvis_chain_massless : bool
        The joints between the ground and the pelvis carry no mass, so the residual of
        :func:`kneeopt.leg.inverse_dynamics.pelvis_residual` is the wrench transmitted
        through the pelvis joint and is read off the recursion (else it is computed as there).
    tree : TreePlan
        The same model read for the compiled kernel (:func:`kneeopt.leg.tree_plan.tree_plan`).
    """

    plan: RneaPlan
    pelvis_joint: int
    pelvis_chain_massless: bool
    tree: TreePlan


def leg_dynamics(leg) -> LegDynamics:
    """Prepare ``leg`` (a :class:`~kneeopt.leg.model.Leg`) once for the batched inverse
    dynamics, numpy and compiled; about 2 ms, so keep it with the leg (``leg.dynamics``)."""
    from kneeopt.leg.tree_plan import tree_plan

    plan = rnea_plan(leg.model)
    pj = leg.body_joint("pelvis")
    chain = plan.ancestors[pj] - {pj}
    massless = all(jp.mass == 0.0 for jp in plan.joints if jp.id in chain)
    return LegDynamics(plan, pj, massless, tree_plan(leg.model, plan))


def _loads_by_joint(leg, wrench, body, n):
    """{joint id: (n, 6) wrench about the ground origin} from one wrench on ``body`` or a
    mapping body -> wrench (summed per joint)."""
    if wrench is None:
        return {}
    items = wrench.items() if isinstance(wrench, Mapping) else [(body, wrench)]
    out = {}
    for b, w in items:
        w = np.broadcast_to(np.atleast_2d(np.asarray(w, float)), (n, 6))
        jid = leg.body_joint(b)
        out[jid] = out[jid] + w if jid in out else w
    return out


def _coupled_state_T(leg, coupling, q_ind, qd_ind, qdd_ind):
    """:func:`kneeopt.leg.inverse_dynamics.coupled_state` frames-last: q, q̇, q̈ (nv, n) of
    every joint and dq_dep/dθ (n, 11). ``q = Φ(q_ind)``, ``q̇ = G q̇_ind``,
    ``q̈ = G q̈_ind + (dG/dθ) θ̇²`` (tested equal to ``coupled_state``)."""
    k = leg.independent.index("knee_flexion")
    th, thd, thdd = q_ind[:, k], qd_ind[:, k], qdd_ind[:, k]
    q_dep, G, dG = coupling.evaluate_on(leg, th)
    n, nv = th.size, leg.model.nv
    qT, vT, aT = np.empty((nv, n)), np.empty((nv, n)), np.empty((nv, n))
    qT[leg.ind_v], vT[leg.ind_v], aT[leg.ind_v] = q_ind.T, qd_ind.T, qdd_ind.T
    qT[leg.dep_v] = q_dep.T
    vT[leg.dep_v] = G.T * thd
    aT[leg.dep_v] = G.T * thdd + dG.T * thd ** 2
    return qT, vT, aT, G


def _project_T(leg, tauT, G):
    """τ_ind = Gᵀ τ (:func:`kneeopt.leg.inverse_dynamics.project`) from τ (nv, n), as
    (n, n_ind)."""
    out = tauT[leg.ind_v]
    k = leg.independent.index("knee_flexion")
    out[k] += np.einsum("in,ni->n", tauT[leg.dep_v], G)
    return out.T


def use_compiled(backend: str, frames: int) -> bool:
    """Whether ``backend`` ('auto', 'compiled' or 'numpy') runs ``frames`` frames on the
    compiled kernel (:mod:`kneeopt.leg.compiled_dynamics`); 'auto' does from
    :data:`COMPILED_FROM_FRAMES` frames."""
    if backend not in BACKENDS:
        raise DynamicsInputError(f"backend must be one of {list(BACKENDS)}, got {backend!r}. "
                                 "Fix: 'auto' (compiled for long motions), 'compiled' or "
                                 "'numpy'")
    return backend == "compiled" or (backend == "auto" and frames >= COMPILED_FROM_FRAMES)


def batch_generalized_forces(leg, coupling, q_ind, qd_ind=None, qdd_ind=None, wrench=None,
                             body: str = "tibia", dynamics: LegDynamics | None = None,
                             chunk: int = DEFAULT_CHUNK, backend: str = "auto"):
    """Coupled inverse dynamics of many frames: what
    :func:`kneeopt.leg.inverse_dynamics.generalized_forces` returns, batched.

    Two implementations with the same outputs (to round-off, about 1e-15 relative; tests):

    * ``'numpy'``: per chunk of frames, the coupled state
      (:func:`~kneeopt.leg.inverse_dynamics.coupled_state`), the batched RNEA (:func:`rnea`)
      with the loads in world frame, the projection ``τ_ind = Gᵀ τ``
      (:func:`~kneeopt.leg.inverse_dynamics.project`) and the pelvis residual;
    * ``'compiled'``: the same, frame by frame in one numba kernel
      (:func:`kneeopt.leg.compiled_dynamics.compiled_generalized_forces`), about 2x
      faster per frame, at a one-off cost per process of about 0.4 s (importing numba,
      loading the cached kernel; about 9 s the first time after an install, to compile);
    * ``'auto'`` (default): compiled from :data:`COMPILED_FROM_FRAMES` frames, where the
      one-off cost is repaid; numpy below.

    Parameters
    ----------
    leg : Leg
    coupling : Coupling
    q_ind, qd_ind, qdd_ind : array (N, len(leg.independent))
        Independent coordinates and rates (SI), ``leg.independent`` order; rates default to
        zero.
    wrench : array (N, 6) or mapping str -> array (N, 6), optional
        External wrench on ``body`` about the ground origin, ground axes, [f (N); m (N·m)]
        (:meth:`~kneeopt.leg.loads.Loads.wrench_at_origin`); or body -> wrench for loads on
        several bodies.
    body : str
        Link the wrench acts on when ``wrench`` is an array.
    dynamics : LegDynamics, optional
        From :func:`leg_dynamics` (built here when not given, about 2 ms).
    chunk : int
        Frames per pass of the numpy path: its working memory is about 2 kB per frame of the
        chunk, whatever N (the compiled path works frame by frame).
    backend : {'auto', 'compiled', 'numpy'}

    Returns
    -------
    tau : ndarray (N, len(leg.independent))
        Gᵀ τ: generalized forces of the independent coordinates (N·m, N).
    tau_full : ndarray (N, nv)
        RNEA generalized forces of every joint.
    pelvis_wrench : ndarray (N, 6)
        Residual wrench on the pelvis: force (N) then moment about the pelvis origin (N·m),
        ground axes.
    """
    from kneeopt.leg.inverse_dynamics import pelvis_residual

    dyn = leg_dynamics(leg) if dynamics is None else dynamics
    q_ind = np.atleast_2d(np.asarray(q_ind, float))
    if use_compiled(backend, q_ind.shape[0]):
        from kneeopt.leg.compiled_dynamics import compiled_generalized_forces, coupled_plan

        return compiled_generalized_forces(leg, coupling, q_ind, qd_ind, qdd_ind, wrench, body,
                                           coupled_plan(leg, coupling, dyn.tree))
    n, nind = q_ind.shape
    qd_ind = np.zeros_like(q_ind) if qd_ind is None else np.atleast_2d(qd_ind)
    qdd_ind = np.zeros_like(q_ind) if qdd_ind is None else np.atleast_2d(qdd_ind)
    loads = _loads_by_joint(leg, wrench, body, n)
    read_residual = dyn.pelvis_chain_massless and not (
        set(loads) & (dyn.plan.ancestors[dyn.pelvis_joint] - {dyn.pelvis_joint}))
    tau, tau_full, residual = np.empty((n, nind)), np.empty((n, dyn.plan.nv)), np.empty((n, 6))
    pj = dyn.pelvis_joint
    chunk = max(int(chunk), 1)
    for lo in range(0, n, chunk):
        sl = slice(lo, min(lo + chunk, n))
        qT, vT, aT, G = _coupled_state_T(leg, coupling, q_ind[sl], qd_ind[sl], qdd_ind[sl])
        tT, w = _rnea_chunk(dyn.plan, qT, vT, aT, {j: f[sl] for j, f in loads.items()},
                            "world", (pj,) if read_residual else ())
        tau_full[sl] = tT.T
        tau[sl] = _project_T(leg, tT, G)
        if read_residual:
            residual[sl] = w[pj].T if pj in w else 0.0
        else:
            residual[sl] = pelvis_residual(leg, qT.T, tau_full[sl])
    return tau, tau_full, residual
