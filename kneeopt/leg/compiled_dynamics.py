"""Inverse dynamics compiled with numba: one frame at a time, every frame in one call.

The compiled backend of :func:`kneeopt.leg.batch_dynamics.batch_generalized_forces` (same
conventions, same outputs to round-off). The recursive Newton–Euler algorithm
(Featherstone 2008, *Rigid Body Dynamics Algorithms*, Springer, §5.3 and Table 5.1, in the
form of Pinocchio's ``rnea``) runs in a compiled loop over frames; inside a frame every joint's spatial vectors are a few scalars of
small work arrays that stay in the first-level cache:

* forward pass, joint ``j`` with parent ``λ``: ``v_j = X_j v_λ + S_j q̇_j``,
  ``a_j = X_j a_λ + S_j q̈_j + v_j × S_j q̇_j``, ``a_0 = −g`` (gravity as a base
  acceleration, Featherstone §5.3);
* body forces ``f_j = I_j a_j + v_j ×* I_j v_j − f_j^ext``;
* backward pass ``τ_j = S_jᵀ f_j``, ``f_λ += X_jᵀ f_j``.

Conventions are Pinocchio's: spatial vectors linear part first; a joint's frame is its child
body's frame; external forces are given in world axes about the world origin (as
``batch_dynamics.rnea(..., frame='world')``). Each joint works in a frame W_j that shares
the joint frame's origin and has the joint axis along ``sign · e_k`` (W_j = the joint frame
for an axis along ±x, ±y or ±z); the rotation of W_j in the joint frame is folded into the
constants (placements, levers, inertias), so the recursion never rotates back and forth.
A rotation about e_k mixes two components, a zero placement rotation or offset costs
nothing, a massless body gets no inertial force, and a subtree with neither mass nor load is
skipped. The plan is read from the model (:func:`kneeopt.leg.tree_plan.tree_plan`), so any
tree of 1-DoF revolute and prismatic joints works.

:func:`compiled_generalized_forces` is the coupled inverse dynamics of
:func:`kneeopt.leg.batch_dynamics.batch_generalized_forces` (same outputs): the coupled
state (q, q̇, q̈ of every joint from the independent coordinates through the coupling's
piecewise cubics, evaluated in the loop), the RNEA, the projection ``τ_ind = Gᵀ τ`` and the
pelvis residual, frame by frame in the same loop; :func:`rnea` is the same loop with every
joint independent.

The one compiled kernel (:func:`_frames`) takes about 10 s to compile; numba's on-disk cache
keeps it in ``__pycache__`` beside this file, else (read-only package) in the user's cache
folder, or where ``NUMBA_CACHE_DIR`` points; with no writable place at all it is compiled
once per process.
"""

from __future__ import annotations

from dataclasses import dataclass
from types import MappingProxyType
from typing import NamedTuple

import numba
import numpy as np

from kneeopt.leg.batch_dynamics import (DynamicsInputError, _check_state, _external_forces,
                                        _loads_by_joint)
from kneeopt.leg.tree_plan import TreePlan, read_only, tree_plan

# Compiled without numba's reference counting (``_nrt=False``): every array a kernel uses
# comes from Python, and each array passed to a helper or taken as a view would otherwise
# cost two atomic reference-count calls, which in a loop over joints cost more than the
# dynamics (numba issue #2350). The helpers are inlined into the two kernels (numba IR
# inlining: a called helper costs about 0.2 µs a frame more), which alone are cached.
_OPTIONS = MappingProxyType({"nogil": True, "_nrt": False})
_inline = numba.njit(inline="always", **_OPTIONS)


def _kernel(function):
    """``numba.njit`` with the on-disk cache, or without it where numba finds no writable
    place for one (neither beside this file, nor the user's cache folder, nor
    ``NUMBA_CACHE_DIR``), where numba would raise at import."""
    try:
        return numba.njit(cache=True, **_OPTIONS)(function)
    except RuntimeError:
        return numba.njit(**_OPTIONS)(function)


# --- one frame -----------------------------------------------------------------------------
# Work arrays, allocated once per call (_workspace): motion M (njoints, 12) =
# [v_lin, v_ang, a_lin, a_ang] of W_j (m/s, rad/s, m/s², rad/s²); force F (njoints, 6) =
# [f (N), m (N·m)] at W_j's origin, W_j axes; world pose of W_j: rotation R (njoints, 3, 3)
# and origin P (njoints, 3) (m); trig T (njoints, 3) = cos θ, sin θ, θ with θ = sign · q.
# The helpers index them element by element (row j, component i), so that everything of a
# frame stays in scalars and these few hundred doubles.


def _workspace(plan: TreePlan):
    """Work arrays of one call (see the comment above); M[0] holds the base acceleration −g
    and R[0] the identity."""
    nj = plan.njoints
    M = np.zeros((nj, 12))
    M[0, 6:] = -plan.gravity
    R = np.zeros((nj, 3, 3))
    R[0] = np.eye(3)
    return M, np.zeros((nj, 6)), R, np.zeros((nj, 3)), np.zeros((nj, 3))


@_inline
def _cyclic(k):
    """The two other axes of e_k in cyclic order: (k + 1, k + 2) mod 3."""
    return (k + 1 if k < 2 else 0), (k - 1 if k > 0 else 2)


@_inline
def _sub_cross(U, j, lo, O, o, w):
    """U[j, lo:lo+3] −= O[o] × U[j, w:w+3] (O[o] a constant 3-vector)."""
    x, y, z = U[j, w], U[j, w + 1], U[j, w + 2]
    U[j, lo] -= O[o, 1] * z - O[o, 2] * y
    U[j, lo + 1] -= O[o, 2] * x - O[o, 0] * z
    U[j, lo + 2] -= O[o, 0] * y - O[o, 1] * x


@_inline
def _rotate(U, j, lo, Q, r, transpose):
    """U[j, lo:lo+3] ← Q[r] u, or Q[r]ᵀ u, in place (Q (·, 3, 3) rotations)."""
    x, y, z = U[j, lo], U[j, lo + 1], U[j, lo + 2]
    for i in range(3):
        if transpose:
            U[j, lo + i] = Q[r, 0, i] * x + Q[r, 1, i] * y + Q[r, 2, i] * z
        else:
            U[j, lo + i] = Q[r, i, 0] * x + Q[r, i, 1] * y + Q[r, i, 2] * z


@_inline
def _axis_rotate(U, j, lo, k, c, s):
    """U[j, lo:lo+3] ← R_k(θ)ᵀ u for s = sin θ (−sin θ gives R_k(θ) u); two components."""
    a, b = _cyclic(k)
    ua, ub = U[j, lo + a], U[j, lo + b]
    U[j, lo + a] = c * ua + s * ub
    U[j, lo + b] = c * ub - s * ua


@_inline
def _revolute_motion(M, j, k, c, s, w, al):
    """Rotate the four 3-vectors of M[j] about e_k into the joint frame; add S q̇ = w e_k,
    S q̈ = al e_k and the bias v × S q̇ (rad/s, rad/s²)."""
    for lo in range(0, 12, 3):
        _axis_rotate(M, j, lo, k, c, s)
    a, b = _cyclic(k)
    M[j, 3 + k] += w
    M[j, 9 + k] += al
    M[j, 6 + a] += w * M[j, b]
    M[j, 6 + b] -= w * M[j, a]
    M[j, 9 + a] += w * M[j, 3 + b]
    M[j, 9 + b] -= w * M[j, 3 + a]


@_inline
def _prismatic_motion(M, j, k, d, w, al, rotating):
    """Move M[j] by d e_k (m) to the child origin (only if the parent has angular motion,
    ``rotating``); add S q̇ = w e_k, S q̈ = al e_k and the bias ω × w e_k."""
    a, b = _cyclic(k)
    if rotating:
        for lo in range(0, 12, 6):
            M[j, lo + a] += d * M[j, lo + 3 + b]
            M[j, lo + b] -= d * M[j, lo + 3 + a]
        M[j, 6 + a] += w * M[j, 3 + b]
        M[j, 6 + b] -= w * M[j, 3 + a]
    M[j, k] += w
    M[j, 6 + k] += al


@_inline
def _motion(plan, j, M, c, s, th, w, al):
    """Row ``j`` of M from its parent's: ``X_j v_λ + S q̇`` and ``X_j a_λ + S q̈ + v × S q̇``
    (Featherstone 2008, Table 5.1). θ, w, al: sign times q, q̇, q̈ (rad or m)."""
    p = plan.parent[j]
    for i in range(12):
        M[j, i] = M[p, i]
    rotating = not plan.angular_zero[p]
    if plan.has_translation[j] and rotating:
        _sub_cross(M, j, 0, plan.translation, j, 3)
        _sub_cross(M, j, 6, plan.translation, j, 9)
    if plan.has_rotation[j]:
        for lo in range(0, 12, 3):
            _rotate(M, j, lo, plan.rotation, j, True)
    if plan.revolute[j]:
        _revolute_motion(M, j, plan.axis_index[j], c, s, w, al)
    else:
        _prismatic_motion(M, j, plan.axis_index[j], th, w, al, rotating)


@_inline
def _inertia_times(plan, j, M, lo):
    """I_j M[j, lo:lo+3] (kg·m² times rad/s or rad/s²), as three scalars."""
    I = plan.inertia
    x, y, z = M[j, lo], M[j, lo + 1], M[j, lo + 2]
    if plan.inertia_diagonal[j]:
        return I[j, 0, 0] * x, I[j, 1, 1] * y, I[j, 2, 2] * z
    return (I[j, 0, 0] * x + I[j, 0, 1] * y + I[j, 0, 2] * z,
            I[j, 1, 0] * x + I[j, 1, 1] * y + I[j, 1, 2] * z,
            I[j, 2, 0] * x + I[j, 2, 1] * y + I[j, 2, 2] * z)


@_inline
def _body_force(plan, j, M, F):
    """F[j] ← I a + v ×* I v of body ``j`` from M[j] (W_j frame): with the centre of mass c,
    ``f = m (a − c × α + ω × (v − c × ω))`` (N) and the moment about the origin
    ``I_c α + ω × I_c ω + c × f`` (N·m) (Featherstone 2008, §2.13–2.15)."""
    C, mass = plan.lever, plan.mass[j]
    cx, cy, cz = C[j, 0], C[j, 1], C[j, 2]
    wx, wy, wz = M[j, 3], M[j, 4], M[j, 5]
    vx = M[j, 0] - (cy * wz - cz * wy)
    vy = M[j, 1] - (cz * wx - cx * wz)
    vz = M[j, 2] - (cx * wy - cy * wx)
    fx = mass * (M[j, 6] - (cy * M[j, 11] - cz * M[j, 10]) + wy * vz - wz * vy)
    fy = mass * (M[j, 7] - (cz * M[j, 9] - cx * M[j, 11]) + wz * vx - wx * vz)
    fz = mass * (M[j, 8] - (cx * M[j, 10] - cy * M[j, 9]) + wx * vy - wy * vx)
    ix, iy, iz = _inertia_times(plan, j, M, 3)
    ax, ay, az = _inertia_times(plan, j, M, 9)
    F[j, 0], F[j, 1], F[j, 2] = fx, fy, fz
    F[j, 3] = ax + wy * iz - wz * iy + cy * fz - cz * fy
    F[j, 4] = ay + wz * ix - wx * iz + cz * fx - cx * fz
    F[j, 5] = az + wx * iy - wy * ix + cx * fy - cy * fx


@_inline
def _pose(plan, j, R, P, c, s, th):
    """World rotation and origin (m) of W_j from its parent's (Pinocchio's ``data.oMi``, in
    W_j axes)."""
    p, Q, t = plan.parent[j], plan.rotation, plan.translation
    for i in range(3):
        P[j, i] = P[p, i] + R[p, i, 0] * t[j, 0] + R[p, i, 1] * t[j, 1] + R[p, i, 2] * t[j, 2]
        for r in range(3):
            R[j, i, r] = R[p, i, r]
    if plan.has_rotation[j]:
        for i in range(3):
            x, y, z = R[p, i, 0], R[p, i, 1], R[p, i, 2]
            for r in range(3):
                R[j, i, r] = x * Q[j, 0, r] + y * Q[j, 1, r] + z * Q[j, 2, r]
    k = plan.axis_index[j]
    if plan.revolute[j]:
        a, b = _cyclic(k)
        for i in range(3):
            ra, rb = R[j, i, a], R[j, i, b]
            R[j, i, a] = c * ra + s * rb
            R[j, i, b] = c * rb - s * ra
    else:
        for i in range(3):
            P[j, i] += th * R[j, i, k]


@_inline
def _forward(plan, qva, s, active, posed, M, F, R, P, T):
    """Forward pass of row ``s`` of qva = (q, v, a), each (·, nv) (SI): motion, world poses
    (joints in ``posed``) and body forces of the joints in ``active``."""
    q, v, a = qva
    for j in range(1, plan.njoints):
        if not active[j]:
            continue
        i, sg = plan.iv[j], plan.axis_sign[j]
        th = sg * q[s, i]
        cos, sin = 1.0, 0.0
        if plan.revolute[j]:
            cos, sin = np.cos(th), np.sin(th)
        T[j, 0], T[j, 1], T[j, 2] = cos, sin, th
        _motion(plan, j, M, cos, sin, th, sg * v[s, i], sg * a[s, i])
        if posed[j]:
            _pose(plan, j, R, P, cos, sin, th)
        if plan.mass[j] > 0.0:
            _body_force(plan, j, M, F)
        else:
            for r in range(6):
                F[j, r] = 0.0


@_inline
def _subtract_loads(load_joint, loads, n, R, P, F):
    """F[j] −= each load of frame n, loads (N, L, 6) = [f (N); m (N·m) about the world
    origin] in world axes, moved to W_j (``oMi.actInv``): ``Rᵀ f``, ``Rᵀ (m − p × f)``."""
    for l in range(load_joint.size):
        j = load_joint[l]
        fx, fy, fz = loads[n, l, 0], loads[n, l, 1], loads[n, l, 2]
        mx = loads[n, l, 3] - (P[j, 1] * fz - P[j, 2] * fy)
        my = loads[n, l, 4] - (P[j, 2] * fx - P[j, 0] * fz)
        mz = loads[n, l, 5] - (P[j, 0] * fy - P[j, 1] * fx)
        for i in range(3):
            F[j, i] -= R[j, 0, i] * fx + R[j, 1, i] * fy + R[j, 2, i] * fz
            F[j, 3 + i] -= R[j, 0, i] * mx + R[j, 1, i] * my + R[j, 2, i] * mz


@_inline
def _force_to_parent(plan, j, F, T):
    """F[j] (W_j) -> the parent's W frame, in place: ``X_jᵀ f``."""
    k = plan.axis_index[j]
    if plan.revolute[j]:
        _axis_rotate(F, j, 0, k, T[j, 0], -T[j, 1])
        _axis_rotate(F, j, 3, k, T[j, 0], -T[j, 1])
    else:
        a, b = _cyclic(k)
        d = T[j, 2]
        F[j, 3 + a] -= d * F[j, b]
        F[j, 3 + b] += d * F[j, a]
    if plan.has_rotation[j]:
        _rotate(F, j, 0, plan.rotation, j, False)
        _rotate(F, j, 3, plan.rotation, j, False)
    if plan.has_translation[j]:
        t = plan.translation
        F[j, 3] += t[j, 1] * F[j, 2] - t[j, 2] * F[j, 1]
        F[j, 4] += t[j, 2] * F[j, 0] - t[j, 0] * F[j, 2]
        F[j, 5] += t[j, 0] * F[j, 1] - t[j, 1] * F[j, 0]


@_inline
def _world_wrench(F, R, j, wrench, n):
    """wrench[n] ← F[j] in world axes (same point): [R f; R m]."""
    for r in range(6):
        lo, i = 3 * (r // 3), r % 3
        wrench[n, r] = R[j, i, 0] * F[j, lo] + R[j, i, 1] * F[j, lo + 1] + R[j, i, 2] * F[j, lo + 2]


@_inline
def _backward(plan, active, F, R, T, tau, n, wrench_joint, wrench):
    """Backward pass of frame n: ``τ_j = S_jᵀ f_j`` into tau[n] (N, nv), ``f_λ += X_jᵀ f_j``;
    the wrench through ``wrench_joint`` (world axes, about its origin) into wrench[n]."""
    for j in range(plan.njoints - 1, 0, -1):
        i = plan.iv[j]
        if not active[j]:
            tau[n, i] = 0.0
            continue
        k = plan.axis_index[j]
        tau[n, i] = plan.axis_sign[j] * (F[j, 3 + k] if plan.revolute[j] else F[j, k])
        if j == wrench_joint:
            _world_wrench(F, R, j, wrench, n)
        p = plan.parent[j]
        if p > 0:
            _force_to_parent(plan, j, F, T)
            for r in range(6):
                F[p, r] += F[j, r]


@_inline
def _rnea_frame(plan, qva, s, n, masks, load_joint, loads, ws, tau, wrench_joint, wrench):
    """RNEA of one frame (Featherstone 2008, Table 5.1): state row ``s`` of qva = (q, v, a);
    loads[n], and out tau[n] (nv,) and wrench[n] (6,); ``masks`` = (active, posed)."""
    M, F, R, P, T = ws
    active, posed = masks
    _forward(plan, qva, s, active, posed, M, F, R, P, T)
    _subtract_loads(load_joint, loads, n, R, P, F)
    _backward(plan, active, F, R, T, tau, n, wrench_joint, wrench)


# --- the coupled state and the loop over frames ------------------------------------------


class SplinePlan(NamedTuple):
    """The coupling's piecewise cubics, read-only, for the compiled loop.

    Attributes
    ----------
    knots : ndarray (K,)
        Knee flexion at the knots, rad.
    coefficients : ndarray (K − 1, 4, m)
        Per interval i, the dependent coordinate ``c0 h³ + c1 h² + c2 h + c3`` with
        ``h = θ − knots[i]`` (rad), SI, already multiplied by the leg's translation factors
        (:meth:`~kneeopt.leg.coupling.Coupling.evaluate_on`).
    linear : bool
        Continue linearly outside the knots (``extrapolate='linear'``); else the caller has
        checked the range.
    """

    knots: np.ndarray
    coefficients: np.ndarray
    linear: bool


class CoupledIndices(NamedTuple):
    """Where the coupled state goes: ``ind_v`` (n_ind,), ``dep_v`` (m,) velocity indices
    of the independent and dependent coordinates (int64, read-only); ``flexion``, the column
    of knee flexion in the independent coordinates."""

    ind_v: np.ndarray
    dep_v: np.ndarray
    flexion: int


@_inline
def _spline(sp, th, S):
    """Dependent coordinates, dq/dθ and d²q/dθ² at flexion θ (rad) into S (3, m), as
    :meth:`~kneeopt.leg.coupling.Coupling.evaluate` (linear continuation if ``sp.linear``)."""
    x, C = sp.knots, sp.coefficients
    lo, hi = x[0], x[x.size - 1]
    t = lo if th < lo else (hi if th > hi else th)             # NaN stays NaN
    i = min(max(np.searchsorted(x, t, side="right") - 1, 0), x.size - 2)
    h = t - x[i]
    beyond = sp.linear and (th < lo - 1e-12 or th > hi + 1e-12)
    for c in range(C.shape[2]):
        c0, c1, c2 = C[i, 0, c], C[i, 1, c], C[i, 2, c]
        S[1, c] = (3.0 * c0 * h + 2.0 * c1) * h + c2
        S[0, c] = ((c0 * h + c1) * h + c2) * h + C[i, 3, c]
        S[2, c] = 6.0 * c0 * h + 2.0 * c1
        if beyond:
            S[0, c] += S[1, c] * (th - t)
            S[2, c] = 0.0


@_inline
def _coupled_state(sp, ix, ind, n, S, qva):
    """Full q, q̇, q̈ of frame n into qva = (q, v, a), each (1, nv), from ind = (q_ind,
    qd_ind, qdd_ind), each (N, n_ind): ``q_dep = Φ(θ)``, ``q̇_dep = G θ̇``,
    ``q̈_dep = G θ̈ + (dG/dθ) θ̇²`` (SI); S (3, m) the spline values and derivatives."""
    q_ind, qd_ind, qdd_ind = ind
    q, v, a = qva
    k = ix.flexion
    thd, thdd = qd_ind[n, k], qdd_ind[n, k]
    _spline(sp, q_ind[n, k], S)
    for i in range(ix.ind_v.size):
        r = ix.ind_v[i]
        q[0, r], v[0, r], a[0, r] = q_ind[n, i], qd_ind[n, i], qdd_ind[n, i]
    for i in range(ix.dep_v.size):
        r = ix.dep_v[i]
        q[0, r] = S[0, i]
        v[0, r] = S[1, i] * thd
        a[0, r] = S[1, i] * thdd + S[2, i] * (thd * thd)


@_inline
def _project(ix, tau_full, n, S, tau):
    """τ_ind = Gᵀ τ of frame n: tau[n] (n_ind,) from tau_full[n] (nv,), G = S[1] (m,)."""
    for i in range(ix.ind_v.size):
        tau[n, i] = tau_full[n, ix.ind_v[i]]
    if ix.dep_v.size:
        acc = 0.0
        for i in range(ix.dep_v.size):
            acc += tau_full[n, ix.dep_v[i]] * S[1, i]
        tau[n, ix.flexion] += acc


@_kernel
def _frames(plan, sp, ix, ind, masks, load_joint, loads, wrench_joint, ws, out):
    """The loop over frames: coupled state, RNEA, projection and transmitted wrench of each
    (see :func:`compiled_generalized_forces`; :func:`rnea` passes every joint as independent
    and no coupled coordinate). ``ind`` = (q_ind, qd_ind, qdd_ind), each (N, n_ind);
    ``masks`` = (active, posed); ``ws`` = (work arrays of :func:`_workspace`, S (3, m),
    (q, v, a) each (1, nv)); ``out`` = (tau (N, n_ind), tau_full (N, nv), wrench (N, 6),
    q_full (N, nv), with no rows when not wanted)."""
    tau, tau_full, wrench, q_full = out
    work, S, qva = ws
    for n in range(ind[0].shape[0]):
        _coupled_state(sp, ix, ind, n, S, qva)
        _rnea_frame(plan, qva, 0, n, masks, load_joint, loads, work, tau_full, wrench_joint,
                    wrench)
        _project(ix, tau_full, n, S, tau)
        if q_full.shape[0]:
            for r in range(plan.nv):
                q_full[n, r] = qva[0][0, r]


# --- one call ------------------------------------------------------------------------------


def _masks(plan: TreePlan, load_joints, wrench_joint):
    """(active, posed, wrench_joint): joints whose subtree has mass or load; joints whose
    world pose is needed; the wrench joint, −1 when none or when nothing acts beyond it."""
    loaded = plan.ancestors[load_joints].any(axis=0)
    active = plan.subtree_mass | loaded
    if wrench_joint is None or not active[wrench_joint]:
        return active, loaded, -1
    return active, loaded | plan.ancestors[wrench_joint], int(wrench_joint)


def _stacked(loads: dict, n):
    """{joint id: (n, 6)} -> (joint ids (L,), C-contiguous (n, L, 6))."""
    ids = np.array(sorted(loads), np.int64)
    arr = np.empty((n, ids.size, 6))
    for c, j in enumerate(ids):
        arr[:, c] = loads[j]
    return ids, arr


def _run(plan: TreePlan, sp: SplinePlan, ix: CoupledIndices, ind, loads: dict, wrench_joint,
         keep_q: bool):
    """Run :func:`_frames` on ``ind`` (three C-contiguous (N, n_ind) arrays) with ``loads``
    ({joint id: (N, 6)}, world); returns (tau, tau_full, wrench, q_full)."""
    n, nv = ind[0].shape[0], plan.nv
    ids, arr = _stacked(loads, n)
    active, posed, wj = _masks(plan, ids, wrench_joint)
    out = (np.empty((n, ix.ind_v.size)), np.empty((n, nv)), np.zeros((n, 6)),
           np.empty((n if keep_q else 0, nv)))
    ws = (_workspace(plan), np.empty((3, ix.dep_v.size)), tuple(np.empty((1, nv))
                                                                for _ in range(3)))
    _frames(plan, sp, ix, ind, (active, posed), ids, arr, wj, ws, out)
    return out


def _all_independent(nv: int):
    """Spline and indices that make every joint independent (no coupled coordinate)."""
    sp = SplinePlan(read_only(np.array([0.0, 1.0])), read_only(np.zeros((1, 4, 0))), False)
    ix = CoupledIndices(read_only(np.arange(nv, dtype=np.int64)),
                        read_only(np.zeros(0, np.int64)), 0)
    return sp, ix


def rnea(plan: TreePlan, q, v, a, fext=None, wrench_joint: int | None = None):
    """Generalized forces of every frame, compiled (Pinocchio's ``rnea`` frame by frame).

    Parameters
    ----------
    plan : TreePlan
        From :func:`tree_plan`.
    q, v, a : array (N, nv)
        Joint configurations (rad, m), velocities and accelerations, Pinocchio's order.
    fext : array (N, njoints, 6) or mapping joint id -> array (N, 6), optional
        External spatial force on each joint's body, [force (N); moment (N·m)], world axes,
        moment about the world origin (``batch_dynamics.rnea(..., frame='world')``).
    wrench_joint : int, optional
        Joint whose transmitted wrench to return: the spatial force the parent exerts on the
        subtree through the joint, world axes, moment about the joint's origin.

    Returns
    -------
    tau : ndarray (N, nv)
        Generalized forces (N·m for revolute, N for prismatic joints).
    wrench : ndarray (N, 6)
        Only with ``wrench_joint``: [force (N); moment (N·m)].

    Raises
    ------
    DynamicsInputError
        Shapes that do not match the model.
    """
    ind = tuple(np.ascontiguousarray(x) for x in _check_state(plan, q, v, a))
    loads = _external_forces(plan, fext, ind[0].shape[0])
    _, tau, wrench, _ = _run(plan, *_all_independent(plan.nv), ind, loads, wrench_joint, False)
    return tau if wrench_joint is None else (tau, wrench)


# --- the coupled leg -----------------------------------------------------------------------


@dataclass(frozen=True)
class CoupledPlan:
    """A leg and a coupling prepared for :func:`compiled_generalized_forces` (build once
    with :func:`coupled_plan`).

    Attributes
    ----------
    tree : TreePlan
    spline : SplinePlan
    indices : CoupledIndices
    coupling : Coupling
        The coupling the spline was read from (checked on every call).
    pelvis_joint : int
    pelvis_ancestors : frozenset
        Joint ids between the universe and the pelvis joint (excluded).
    pelvis_chain_massless : bool
        No mass on ``pelvis_ancestors``: the residual is the wrench through the pelvis joint.
    """

    tree: TreePlan
    spline: SplinePlan
    indices: CoupledIndices
    coupling: object
    pelvis_joint: int
    pelvis_ancestors: frozenset
    pelvis_chain_massless: bool


def _spline_plan(leg, coupling) -> SplinePlan:
    """The coupling's cubics (the kind it was built with) with the leg's translation scale."""
    sp = coupling.pieces
    scale = getattr(leg, "knee_translation_scale", 1.0)
    f = coupling.translation_factors(scale) if scale != 1.0 else np.ones(len(coupling.names))
    coef = np.ascontiguousarray(np.transpose(sp.c, (1, 0, 2)) * f)
    return SplinePlan(read_only(sp.x), read_only(coef), coupling.extrapolate == "linear")


def coupled_plan(leg, coupling, tree: TreePlan | None = None) -> CoupledPlan:
    """Prepare ``leg`` (:class:`~kneeopt.leg.model.Leg`) and ``coupling``
    (:class:`~kneeopt.leg.coupling.Coupling`) for :func:`compiled_generalized_forces`;
    ``tree``: the leg model's :func:`~kneeopt.leg.tree_plan.tree_plan` if already built (as
    ``leg.dynamics.tree``; about 1 ms to build, the rest about 0.2 ms)."""
    tree = tree_plan(leg.model) if tree is None else tree
    pj = leg.body_joint("pelvis")
    anc = frozenset(np.flatnonzero(tree.ancestors[pj]).tolist()) - {pj}
    idx = CoupledIndices(read_only(np.asarray(leg.ind_v, np.int64)),
                         read_only(np.asarray(leg.dep_v, np.int64)),
                         leg.independent.index("knee_flexion"))
    return CoupledPlan(tree, _spline_plan(leg, coupling), idx, coupling, pj, anc,
                       not any(tree.mass[j] > 0 for j in anc))


def _independent(leg, q_ind, qd_ind, qdd_ind):
    """The independent coordinates and rates as C-contiguous float arrays (N, n_ind); rates
    default to zero. DynamicsInputError for shapes that do not fit ``leg``."""
    q_ind = np.ascontiguousarray(np.atleast_2d(np.asarray(q_ind, float)))
    shape = (q_ind.shape[0], len(leg.independent))
    out = []
    for name, x in (("q_ind", q_ind), ("qd_ind", qd_ind), ("qdd_ind", qdd_ind)):
        x = np.zeros(shape) if x is None else np.ascontiguousarray(np.atleast_2d(
            np.asarray(x, float)))
        if x.shape != shape:
            raise DynamicsInputError(f"{name} must have shape {shape} (frames, "
                                     f"leg.independent), got {x.shape}. Fix: one row per "
                                     "frame in each")
        out.append(x)
    return tuple(out)


def _check_flexion_range(coupling, theta):
    """Raise the coupling's own CouplingRangeError for flexion outside its knots (unless it
    extrapolates linearly)."""
    if coupling.extrapolate == "linear" or theta.size == 0:
        return
    lo, hi = coupling.range
    if theta.min() < lo - 1e-12 or theta.max() > hi + 1e-12:
        coupling.evaluate(theta)


def _check_plan(plan: CoupledPlan, leg, coupling):
    """DynamicsInputError unless ``plan`` was built for this coupling and a leg of this structure
    (the kernel does not check indices)."""
    if plan.coupling is not coupling:
        raise DynamicsInputError("plan was built for another coupling. Fix: "
                                 "coupled_plan(leg, coupling)")
    if (plan.tree.njoints, plan.tree.nv, plan.indices.ind_v.size) != (
            leg.model.njoints, leg.model.nv, len(leg.independent)):
        raise DynamicsInputError("plan was built for a leg with other joints. Fix: "
                                 "coupled_plan(leg, coupling)")


def _residual_source(plan: CoupledPlan, loads: dict):
    """The joint whose transmitted wrench is the pelvis residual, or None when the residual
    must come from :func:`~kneeopt.leg.inverse_dynamics.pelvis_residual` (mass or load
    between the ground and the pelvis), as in ``batch_generalized_forces``."""
    if plan.pelvis_chain_massless and not set(loads) & plan.pelvis_ancestors:
        return plan.pelvis_joint
    return None


def compiled_generalized_forces(leg, coupling, q_ind, qd_ind=None, qdd_ind=None, wrench=None,
                                body: str = "tibia", plan: CoupledPlan | None = None):
    """Coupled inverse dynamics of many frames, compiled: what
    :func:`kneeopt.leg.batch_dynamics.batch_generalized_forces` returns.

    Parameters
    ----------
    leg : Leg
    coupling : Coupling
    q_ind, qd_ind, qdd_ind : array (N, len(leg.independent))
        Independent coordinates and rates (SI), ``leg.independent`` order; rates default to
        zero.
    wrench : array (N, 6) or mapping str -> array (N, 6), optional
        External wrench on ``body`` about the ground origin, ground axes, [f (N); m (N·m)];
        or body -> wrench for loads on several bodies.
    body : str
        Link the wrench acts on when ``wrench`` is an array.
    plan : CoupledPlan, optional
        From :func:`coupled_plan` for this leg and coupling (built here when not given).

    Returns
    -------
    tau : ndarray (N, len(leg.independent))
        Gᵀ τ: generalized forces of the independent coordinates (N·m, N).
    tau_full : ndarray (N, nv)
        RNEA generalized forces of every joint.
    pelvis_wrench : ndarray (N, 6)
        Residual wrench on the pelvis: force (N) then moment about the pelvis origin (N·m),
        ground axes.

    Raises
    ------
    CouplingRangeError
        Knee flexion outside the coupling's knots with ``extrapolate='error'``.
    DynamicsInputError
        Arrays whose shapes do not fit the leg, or a ``plan`` built for another coupling or
        for a leg of another structure.
    """
    plan = coupled_plan(leg, coupling) if plan is None else plan
    _check_plan(plan, leg, coupling)
    ind = _independent(leg, q_ind, qd_ind, qdd_ind)
    _check_flexion_range(coupling, ind[0][:, plan.indices.flexion])
    loads = _loads_by_joint(leg, wrench, body, ind[0].shape[0])
    source = _residual_source(plan, loads)
    tau, tau_full, residual, q_full = _run(plan.tree, plan.spline, plan.indices, ind, loads,
                                           source, source is None)
    if source is None:
        from kneeopt.leg.inverse_dynamics import pelvis_residual

        residual = pelvis_residual(leg, q_full, tau_full)
    return tau, tau_full, residual
