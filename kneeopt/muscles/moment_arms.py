"""Musculotendon lengths and exact moment arms along the coupled knee.

Path points and wrap cylinders are placed on the bodies' joint frames (``data.oMi``) and moved
with the bodies' spatial Jacobians (``data.J``): by default from the batched recursion of
:mod:`kneeopt.leg.batch_kinematics`, or from Pinocchio itself with ``backend='pinocchio'``
(same numbers to round-off). The length of a path is the sum of its straight segments and, where a
segment wraps, of the tangent lines and the helix (:mod:`kneeopt.muscles.wrapping`). Its
gradient follows from the unit vectors of the segments (the helix's tangent points slide
without changing the length to first order):

    dL/dq = Σ_straight u_k · (J_{k+1} − J_k)
          + Σ_wrapped  u_in · (J_C(t1) − J_k) + u_out · (J_{k+1} − J_C(t2))

where ``J_x`` is the world-frame Jacobian of the point ``x`` of its body and ``J_C(t)`` that of
the cylinder body's material point at the tangent point ``t``. Chaining through the coupling,
``J G`` with ``G = ∂q/∂q_ind``, gives the derivative along the independent coordinates, and the
moment arm about each one is ``r = −dL/dq_ind`` (Sherman, Seth & Delp 2013, J Biomech Eng 135:
021019): a knee extensor has r < 0 about ``knee_flexion``. This is exact, not a finite
difference, and equals the generalized force per newton of tension (virtual work).

In practice the tension's line of action is collected as a unit wrench on each body it pulls
(``(u, x × u)`` about the ground origin) and ``dL/dq = Σ_bodies wrench · J_body``, so every
frame, segment and muscle is handled in a few array operations; forward kinematics and the
bodies' spatial Jacobians come from :mod:`kneeopt.leg.batch_kinematics` (Pinocchio's recursion,
batched over frames, tested against Pinocchio).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from kneeopt.errors import MuscleModelError
from kneeopt.leg.batch_kinematics import JointTree, joint_tree, kinematics, kinematics_pinocchio
from kneeopt.leg.coupling import Coupling
from kneeopt.leg.model import Leg
from kneeopt.muscles.muscle_set import MuscleSet, check_on_leg, foot_fixed_at_neutral
from kneeopt.muscles.wrapping import cylinder_wrap, helix_points


@dataclass(frozen=True)
class MuscleKinematics:
    """Lengths and moment arms of a muscle set along a motion.

    Attributes
    ----------
    muscles : tuple[str]
    coordinates : tuple[str]
        Independent coordinates, last axis of ``moment_arm``.
    length : ndarray (N, M)
        Musculotendon length, m.
    moment_arm : ndarray (N, M, 10)
        r = −dL/dq_ind: m per rad for rotations (m/m for the pelvis translations, always 0).
    wrapped : ndarray (N, M) of bool
        Some segment of the muscle touches its wrap cylinder.
    """

    muscles: tuple
    coordinates: tuple
    length: np.ndarray
    moment_arm: np.ndarray
    wrapped: np.ndarray

    def about(self, coordinate: str) -> np.ndarray:
        """Moment arms (N, M) about ``coordinate``, m."""
        if coordinate not in self.coordinates:
            raise MuscleModelError(f"no coordinate '{coordinate}'. Fix: use one of "
                                   f"{list(self.coordinates)}")
        return self.moment_arm[:, :, self.coordinates.index(coordinate)]

    def of(self, muscle: str) -> int:
        """Column index of ``muscle``."""
        if muscle not in self.muscles:
            raise MuscleModelError(f"no muscle '{muscle}'. Fix: use one of {list(self.muscles)}")
        return self.muscles.index(muscle)


@dataclass(frozen=True)
class MusclePaths:
    """A muscle set resolved against a leg: index arrays built once, reused for every motion.

    Like a Pinocchio model it is immutable; :func:`muscle_kinematics` evaluates it. Build with
    :func:`muscle_paths`. Attributes other than ``leg`` and ``muscles`` are internal.
    """

    leg: Leg
    muscles: MuscleSet
    tree: JointTree
    joints: tuple            # Pinocchio joint ids carrying points or cylinders ("slots")
    masks: np.ndarray        # (J, nv): 1 where a joint velocity moves that slot
    point_slot: np.ndarray   # (P,)
    point_loc: np.ndarray    # (P, 3) in the slot joint's frame
    point_live: np.ndarray   # (P,) bool: bounds a segment that changes length
    fixed_length: np.ndarray  # (M,) summed length of segments within one body (constant)
    straight: tuple          # (a, b, muscle) index arrays of segments spanning two bodies
    wrap: tuple              # (a, b, muscle, cylinder) index arrays (W,)
    cyl_slot: np.ndarray     # (C,)
    cyl_centre: np.ndarray   # (C, 3) in the slot joint's frame
    cyl_axes: np.ndarray     # (C, 3, 3) columns e1, e2, axis in the slot joint's frame
    cyl_radius: np.ndarray   # (C,)
    cyl_direction: np.ndarray  # (C,)
    groups: tuple            # (plus slot, minus slot, rows, owners, unique owners, columns)
    incidence: tuple         # (S, M) and (W, M) 0/1: which muscle each segment or wrap is in
    rigid_v: np.ndarray      # velocity indices of joints that move every slot alike
    muscle_points: tuple     # per muscle, its point indices
    muscle_wraps: tuple      # per muscle, {segment: wrap index}


def muscle_paths(leg: Leg, muscles: MuscleSet) -> MusclePaths:
    """Check ``muscles`` against ``leg`` and resolve it for :func:`muscle_kinematics`.

    On a foot-less leg, attachments on the ``foot`` are fixed to the tibia at the neutral
    ankle (:func:`~kneeopt.muscles.muscle_set.foot_fixed_at_neutral`).
    """
    if not leg.has_foot:
        muscles = foot_fixed_at_neutral(muscles)
    check_on_leg(muscles, leg)
    slots: dict[int, int] = {}         # Pinocchio joint id -> slot, in order of first use
    cyl = [_place(leg, slots, c.body, c.centre) for c in muscles.cylinders.values()]
    seg = _segments(leg, slots, muscles, cyl)
    joints = tuple(sorted(slots, key=slots.get))
    masks = _support_masks(leg.model, joints)
    point_slot = np.array(seg.point_slot, int)
    st = np.array(seg.straight, int).reshape(-1, 3).T
    wr = np.array(seg.wrap, int).reshape(-1, 4).T
    cyl_slot = np.array([c[0] for c in cyl], int)
    groups = _tension_groups(leg, masks, point_slot, cyl_slot, st, wr)
    live = np.zeros(len(point_slot), bool)
    live[np.concatenate([st[0], st[1], wr[0], wr[1]])] = True
    cw = list(muscles.cylinders.values())
    return MusclePaths(
        leg, muscles, joint_tree(leg.model), joints, masks, point_slot,
        np.array(seg.point_loc), live, seg.fixed,
        tuple(st), tuple(wr), cyl_slot, np.array([c[1] for c in cyl]).reshape(-1, 3),
        np.array([c[2] @ w.rotation() for c, w in zip(cyl, cw)]).reshape(-1, 3, 3),
        np.array([w.radius for w in cw]), np.array([w.direction for w in cw], float),
        groups, (_incidence(st[2], len(muscles.muscles)),
                 _incidence(wr[2], len(muscles.muscles))),
        np.flatnonzero(masks.all(axis=0)),
        tuple(seg.muscle_points), tuple(seg.muscle_wraps))


def _place(leg: Leg, slots: dict, frame_name: str, location):
    """(slot, location in the frame's parent joint frame (m), the frame's rotation in it)
    of a point given in frame ``frame_name``; a joint seen for the first time gets the next
    slot in ``slots`` (joint id -> slot, updated here)."""
    f = leg.model.frames[leg.frame_id(frame_name)]
    slot = slots.setdefault(f.parentJoint, len(slots))
    return slot, f.placement.rotation @ location + f.placement.translation, f.placement.rotation


@dataclass
class _Segments:
    """What :func:`_segments` finds in a muscle set: every via point's slot and location (in
    its joint frame, m); the straight segments (point a, point b, muscle) and wrapped ones
    (point a, point b, muscle, cylinder) that change length; each muscle's constant length
    from segments on one body (m, (M,)); per muscle its point indices and segment -> wrap
    row."""

    point_slot: list
    point_loc: list
    straight: list
    wrap: list
    fixed: np.ndarray
    muscle_points: list
    muscle_wraps: list


def _segments(leg: Leg, slots: dict, muscles: MuscleSet, cyl) -> _Segments:
    """Sort every muscle's segments into straight, wrapped and constant-length ones
    (:class:`_Segments`); ``cyl`` the cylinders' :func:`_place`. MuscleModelError for a wrap
    that can never change (both points and the cylinder on one body)."""
    names = list(muscles.cylinders)
    out = _Segments([], [], [], [], np.zeros(len(muscles.muscles)), [], [])
    for m_i, m in enumerate(muscles.muscles):
        idx = []
        for pt in m.points:
            slot, loc, _ = _place(leg, slots, pt.body, pt.location)
            idx.append(len(out.point_slot))
            out.point_slot.append(slot)
            out.point_loc.append(loc)
        rows = {}
        for seg in range(len(idx) - 1):
            a, b = idx[seg], idx[seg + 1]
            if seg in m.wraps:
                c = names.index(m.wraps[seg])
                if out.point_slot[a] == out.point_slot[b] == cyl[c][0]:
                    raise MuscleModelError(
                        f"{muscles.source}: muscle '{m.name}', segment {seg}: both points and "
                        f"cylinder '{m.wraps[seg]}' move with one body, so the wrap never "
                        "changes. Fix: drop the wrap or attach the points to different bodies")
                rows[seg] = len(out.wrap)
                out.wrap.append((a, b, m_i, c))
            elif out.point_slot[a] == out.point_slot[b]:
                # Both ends on one body: constant length, no work.
                out.fixed[m_i] += np.linalg.norm(out.point_loc[b] - out.point_loc[a])
            else:
                out.straight.append((a, b, m_i))
        out.muscle_points.append(tuple(idx))
        out.muscle_wraps.append(rows)
    return out


def _support_masks(model, joints) -> np.ndarray:
    """(len(joints), nv): 1 where velocity column v moves the body of each joint (its
    supporting joints, the universe excluded)."""
    masks = np.zeros((len(joints), model.nv))
    for k, jid in enumerate(joints):
        for j in model.supports[jid]:
            if j > 0:
                masks[k, model.idx_vs[j]] = 1.0
    return masks


def _tension_groups(leg: Leg, masks, point_slot, cyl_slot, st, wr) -> tuple:
    """The tension rows grouped by the pair of slots they join, for the moment arms.

    Tension rows in evaluation order: straight segments, then the lines into and out of each
    wrap. Row r pulls slot plus[r] and pushes slot minus[r] (the two ends of one line). Per
    pair (plus, minus): (plus, minus, rows, their muscles, whether each row has its own
    muscle, the independent columns that can do work)."""
    plus = np.concatenate([point_slot[st[1]], cyl_slot[wr[3]], point_slot[wr[1]]])
    minus = np.concatenate([point_slot[st[0]], point_slot[wr[0]], cyl_slot[wr[3]]])
    owner = np.concatenate([st[2], wr[2], wr[2]])
    ind, dep = masks[:, leg.ind_v], masks[:, leg.dep_v]
    k_flex = leg.independent.index("knee_flexion")
    groups = []
    for a_, b_ in sorted({(int(x), int(y)) for x, y in zip(plus, minus) if x != y}):
        rows = np.flatnonzero((plus == a_) & (minus == b_))
        # Only columns whose joints move one body and not the other can do work (the pelvis
        # coordinates move every body alike, so their moment arms are exactly zero).
        cols = set(np.flatnonzero(ind[a_] != ind[b_]))
        if np.any(dep[a_] != dep[b_]):
            cols.add(k_flex)
        groups.append((a_, b_, rows, owner[rows], len(set(owner[rows])) == len(rows),
                       np.array(sorted(cols), int)))
    return tuple(groups)


def _incidence(rows_owner, n_muscles):
    """(rows, M) 0/1 matrix: which muscle each row belongs to (sums rows per muscle)."""
    E = np.zeros((len(rows_owner), n_muscles))
    E[np.arange(len(rows_owner)), rows_owner] = 1.0
    return E


def _cross(a, b, out):
    """Cross product over the last axis into ``out`` (faster than np.cross for short vectors)."""
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def _norm(v):
    return np.sqrt(np.einsum("...i,...i->...", v, v))


# Products of many tiny 3x3 matrices: matmul loops over them one by one; column sums (C v)
# and einsum (Cᵀ v) are several times faster here.
def _mv(C, v):
    """C @ v over the leading axes (C (..., 3, 3), v (..., 3), broadcasting)."""
    return C[..., 0] * v[..., 0:1] + C[..., 1] * v[..., 1:2] + C[..., 2] * v[..., 2:3]


def _mtv(C, v):
    """Cᵀ @ v over the leading axes (einsum is the fast one for the transpose)."""
    return np.einsum("...ji,...j->...i", C, v)


def muscle_kinematics(paths: MusclePaths, coupling: Coupling, q_ind,
                      return_paths: bool = False, backend: str = "batch",
                      moment_arms: bool = True):
    """Lengths and moment arms of every muscle at every frame (vectorised over frames).

    Parameters
    ----------
    paths : MusclePaths
        From :func:`muscle_paths` (a muscle set for ``leg.side`` on a leg).
    coupling : Coupling
        Knee and patella coupled to flexion; the moment arm about ``knee_flexion`` moves the
        coupled coordinates along it.
    q_ind : array (N, 10)
        Independent coordinates (SI), :data:`kneeopt.coordinates.INDEPENDENT` order.
    return_paths : bool
        Also return the path polylines in ground (for drawing): a list over muscles of arrays
        (N, K, 3), m, wrapped arcs sampled.
    backend : {'batch', 'pinocchio'}
        Body placements and Jacobians from the batched recursion (fast, default) or from
        Pinocchio one frame at a time (the reference; same numbers to round-off).
    moment_arms : bool
        False: lengths only (no Jacobians, no tension wrenches; ``moment_arm`` is all zeros),
        e.g. for a finite-difference baseline that must not compute the analytic answer.

    Returns
    -------
    MuscleKinematics, or (MuscleKinematics, paths) with ``return_paths``.

    Raises
    ------
    MuscleModelError
        A path point lies inside its wrap cylinder (names muscle, cylinder and flexion).
    """
    leg = paths.leg
    q_ind, q, G_flex = _configurations(paths, coupling, q_ind, return_paths)
    R, o, J = _body_kinematics(paths, q, backend, moment_arms)
    X = _point_positions(paths, R, o, return_paths)
    flexion = q_ind[:, leg.independent.index("knee_flexion")]
    length, wrapped, Wr, arcs = _lengths_and_wrenches(paths, R, o, X, flexion, return_paths)
    dL = np.zeros((len(q_ind), len(paths.muscles.muscles), len(leg.independent)))
    if moment_arms:
        _add_length_gradient(dL, paths, J, G_flex, Wr)
    # 0.0 - dL rather than -dL: no negative zeros in the files (coordinates a muscle spans not).
    mk = MuscleKinematics(paths.muscles.names, tuple(leg.independent), length, 0.0 - dL,
                          wrapped)
    if not return_paths:
        return mk
    return mk, _polylines(paths, X, arcs)


def _configurations(paths: MusclePaths, coupling: Coupling, q_ind, return_paths: bool):
    """Check ``q_ind`` and complete it with the coupled coordinates.

    Parameters
    ----------
    paths : MusclePaths
    coupling : Coupling
    q_ind : array (N, 10)
        Independent coordinates, rad and m.
    return_paths : bool
        False: the coordinates that move every body carrying a path alike (the pelvis') are
        set to zero; lengths and moment arms do not depend on them, and zero is cheaper.

    Returns
    -------
    q_ind : ndarray (N, 10)
        As given, as floats, rad and m.
    q : ndarray (N, nv)
        Every coordinate of the leg (velocity order), rad and m.
    G_flex : ndarray (N, D)
        Derivatives of the D dependent coordinates along knee flexion, rad/rad or m/rad.

    Raises
    ------
    ValueError
        ``q_ind`` is not (N, 10).
    """
    leg = paths.leg
    q_ind = np.atleast_2d(np.asarray(q_ind, float))
    if q_ind.ndim != 2 or q_ind.shape[1] != len(leg.independent):
        raise ValueError(f"q_ind must have shape (N, {len(leg.independent)}) with columns "
                         f"{list(leg.independent)}; got {q_ind.shape}")
    k_flex = leg.independent.index("knee_flexion")
    q_dep, G_flex, _ = coupling.evaluate_on(leg, q_ind[:, k_flex])
    q = np.empty((q_ind.shape[0], leg.model.nv))
    q[:, leg.ind_v], q[:, leg.dep_v] = q_ind, q_dep
    if not return_paths:
        q[:, paths.rigid_v] = 0.0
    return q_ind, q, G_flex


def _body_kinematics(paths: MusclePaths, q, backend: str, moment_arms: bool):
    """Placements and spatial Jacobians of the joints that carry points or cylinders.

    Parameters
    ----------
    paths : MusclePaths
    q : ndarray (N, nv)
        Every coordinate of the leg, rad and m.
    backend : {'batch', 'pinocchio'}
        As for :func:`muscle_kinematics`.
    moment_arms : bool
        False: the batched recursion skips the Jacobians (``J`` is None).

    Returns
    -------
    R : ndarray (N, J, 3, 3)
        Rotation of each slot joint's frame in ground.
    o : ndarray (N, J, 3)
        Origin of each slot joint's frame in ground, m.
    J : ndarray (6, nv, N) or None
        World-frame spatial Jacobian, frames last (only a few columns are used), m/rad or
        m/m (linear rows) and rad/rad or rad/m (angular rows).

    Raises
    ------
    ValueError
        Unknown ``backend``.
    """
    if backend == "batch":
        return kinematics(paths.tree, q, paths.joints, frames_last_jacobian=True,
                          jacobian=moment_arms)
    if backend == "pinocchio":
        R, o, J = kinematics_pinocchio(paths.leg.model, q, paths.joints)
        return R, o, np.moveaxis(J, 0, -1)
    raise ValueError(f"backend must be 'batch' or 'pinocchio', got {backend!r}")


def _point_positions(paths: MusclePaths, R, o, all_points: bool) -> np.ndarray:
    """Ground positions of the path points, one matrix product per body.

    Parameters
    ----------
    paths : MusclePaths
    R : ndarray (N, J, 3, 3)
        Slot joints' rotations in ground.
    o : ndarray (N, J, 3)
        Slot joints' origins in ground, m.
    all_points : bool
        Every point (for drawing); otherwise only those that bound a segment spanning two
        bodies or a wrap (the others only add a constant length).

    Returns
    -------
    ndarray (N, P, 3)
        m; rows of the points left out are uninitialised.
    """
    n = R.shape[0]
    X = np.empty((n, len(paths.point_slot), 3))
    for k in range(len(paths.joints)):
        on = np.flatnonzero((paths.point_slot == k) & (paths.point_live | all_points))
        if on.size:
            # BLAS on (3N, 3) x (3, P_k).
            Xk = (R[:, k].reshape(3 * n, 3) @ paths.point_loc[on].T).reshape(n, 3, on.size)
            X[:, on] = np.swapaxes(Xk, 1, 2) + o[:, k, None, :]
    return X


def _lengths_and_wrenches(paths: MusclePaths, R, o, X, flexion, return_paths: bool):
    """Musculotendon lengths and the unit-tension wrench of every straight line.

    The wrench rows are in the order :attr:`MusclePaths.groups` indexes them: the segments
    spanning two bodies, then the lines into each wrap, then the lines out of each wrap.

    Parameters
    ----------
    paths : MusclePaths
    R : ndarray (N, J, 3, 3)
        Slot joints' rotations in ground.
    o : ndarray (N, J, 3)
        Slot joints' origins in ground, m.
    X : ndarray (N, P, 3)
        Ground positions of the points, m.
    flexion : ndarray (N,)
        Knee flexion, rad (for error messages).
    return_paths : bool
        Also sample the wrapped arcs.

    Returns
    -------
    length : ndarray (N, M)
        m.
    wrapped : ndarray (N, M) of bool
    Wr : ndarray (N, S + 2 W, 6)
        Unit-tension wrenches (u, x × u) about the ground origin: unitless and m.
    arcs : ndarray (N, W, n, 3) or None
        The wrapped arcs in ground, m (None unless ``return_paths`` and some wrap).
    """
    (sa, _, _), (wa, _, _, _) = paths.straight, paths.wrap
    n, M, S, Wn = X.shape[0], len(paths.muscles.muscles), sa.size, wa.size
    length = np.broadcast_to(paths.fixed_length, (n, M)).copy()
    wrapped = np.zeros((n, M), bool)
    Wr = np.empty((n, S + 2 * Wn, 6))
    straight_rows, into_rows, out_rows = np.split(Wr, [S, S + Wn], axis=1)
    arcs = None
    if S:
        length += _straight_lines(paths, X, straight_rows)
    if Wn:
        wrap_length, wrap_touch, arcs = _wrapped_lines(paths, R, o, X, flexion, into_rows,
                                                       out_rows, return_paths)
        length += wrap_length
        wrapped |= wrap_touch
    return length, wrapped, Wr, arcs


def _straight_lines(paths: MusclePaths, X, rows) -> np.ndarray:
    """Lengths and unit-tension wrenches of the segments spanning two bodies.

    Parameters
    ----------
    paths : MusclePaths
    X : ndarray (N, P, 3)
        Ground positions of the points, m.
    rows : ndarray (N, S, 6)
        Filled with each segment's wrench (u, x × u) about the ground origin (unitless, m).

    Returns
    -------
    ndarray (N, M)
        The segments' lengths summed per muscle, m.
    """
    sa, sb, _ = paths.straight
    d = X[:, sb] - X[:, sa]
    ell = _norm(d)
    rows[..., :3] = d / ell[..., None]
    _cross(X[:, sb], rows[..., :3], rows[..., 3:])
    return ell @ paths.incidence[0]


def _wrapped_lines(paths: MusclePaths, R, o, X, flexion, into_rows, out_rows,
                   return_paths: bool):
    """Lengths of the wrapping segments and the wrenches of their lines into and out of the
    cylinders.

    Parameters
    ----------
    paths : MusclePaths
    R : ndarray (N, J, 3, 3)
        Slot joints' rotations in ground.
    o : ndarray (N, J, 3)
        Slot joints' origins in ground, m.
    X : ndarray (N, P, 3)
        Ground positions of the points, m.
    flexion : ndarray (N,)
        Knee flexion, rad (for error messages).
    into_rows, out_rows : ndarray (N, W, 6)
        Filled with the wrenches (u, x × u) about the ground origin of the lines from the first
        point to the first tangent point and from the second tangent point to the second
        point (unitless, m).
    return_paths : bool
        Also sample the arcs.

    Returns
    -------
    length : ndarray (N, M)
        The wrapping segments' lengths summed per muscle, m.
    wrapped : ndarray (N, M) of bool
        Some segment of the muscle touches its cylinder.
    arcs : ndarray (N, W, n, 3) or None
        The arcs in ground, m (with ``return_paths``).

    Raises
    ------
    MuscleModelError
        A point inside its cylinder, or a path clear of the cylinder's wrong side.
    """
    wa, wb, _, wc = paths.wrap
    n = X.shape[0]
    C, centre = _cylinder_frames(paths, R, o)
    pa = _mtv(C, X[:, wa] - centre).reshape(-1, 3)
    pb = _mtv(C, X[:, wb] - centre).reshape(-1, 3)
    rad = np.tile(paths.cyl_radius[wc], n)
    dirn = np.tile(paths.cyl_direction[wc], n)
    wp = cylinder_wrap(pa, pb, rad, dirn)
    _check_wraps(paths, wp, flexion)
    _tangent_lines(C, centre, wp, X[:, wa], X[:, wb], into_rows, out_rows)
    inc = paths.incidence[1]
    length = wp.length.reshape(n, -1) @ inc
    wrapped = (wp.wrapped.reshape(n, -1).astype(float) @ inc) > 0
    arcs = _ground_arcs(C, centre, wp, rad, dirn) if return_paths else None
    return length, wrapped, arcs


def _tangent_lines(C, centre, wp, xa, xb, into_rows, out_rows):
    """Unit-tension wrenches of the lines into and out of the wraps.

    Parameters
    ----------
    C : ndarray (N, W, 3, 3)
        Cylinder axes (columns e1, e2, axis) in ground.
    centre : ndarray (N, W, 3)
        Cylinder centres in ground, m.
    wp : CylinderPath
        The wraps of every frame, frame-major (N W,), in the cylinder frames.
    xa, xb : ndarray (N, W, 3)
        Ground positions of each wrapping segment's first and second point, m.
    into_rows, out_rows : ndarray (N, W, 6)
        Filled with the wrenches (u, x × u) about the ground origin of the lines from ``xa``
        to the first tangent point and from the second tangent point to ``xb`` (unitless, m).
    """
    n = xa.shape[0]
    t1 = _mv(C, wp.t1.reshape(n, -1, 3)) + centre
    t2 = _mv(C, wp.t2.reshape(n, -1, 3)) + centre
    u1 = t1 - xa
    u1 /= _norm(u1)[..., None]
    u2 = xb - t2
    u2 /= _norm(u2)[..., None]
    into_rows[..., :3], out_rows[..., :3] = u1, u2
    _cross(t1, u1, into_rows[..., 3:])
    _cross(t2, u2, out_rows[..., 3:])


def _ground_arcs(C, centre, wp, radius, direction) -> np.ndarray:
    """The wrapped arcs sampled in ground, for drawing.

    Parameters
    ----------
    C : ndarray (N, W, 3, 3)
        Cylinder axes (columns e1, e2, axis) in ground.
    centre : ndarray (N, W, 3)
        Cylinder centres in ground, m.
    wp : CylinderPath
        The wraps of every frame, frame-major (N W,), in the cylinder frames.
    radius, direction : ndarray (N W,)
        Each wrap's cylinder radius (m) and sense (+1 or -1).

    Returns
    -------
    ndarray (N, W, n, 3)
        m; unwrapped frames repeat the first tangent point.
    """
    n, W = centre.shape[:2]
    arc = helix_points(wp, radius, direction).reshape(n, W, -1, 3)
    return np.einsum("nwij,nwkj->nwki", C, arc) + centre[:, :, None, :]


def _cylinder_frames(paths: MusclePaths, R, o):
    """The frame of each wrap's cylinder in ground.

    Parameters
    ----------
    paths : MusclePaths
    R : ndarray (N, J, 3, 3)
        Slot joints' rotations in ground.
    o : ndarray (N, J, 3)
        Slot joints' origins in ground, m.

    Returns
    -------
    C : ndarray (N, W, 3, 3)
        Columns e1, e2, axis in ground.
    centre : ndarray (N, W, 3)
        Centre in ground, m.
    """
    _, _, _, wc = paths.wrap
    slot = paths.cyl_slot[wc]
    Rs = R[:, slot]
    C = np.einsum("nwik,wkj->nwij", Rs, paths.cyl_axes[wc], optimize=True)
    centre = _mv(Rs, paths.cyl_centre[wc]) + o[:, slot]
    return C, centre


def _check_wraps(paths: MusclePaths, wp, flexion):
    """Raise at the first wrap whose point lies inside its cylinder or whose straight path
    passes clear of the cylinder's wrong side.

    Parameters
    ----------
    paths : MusclePaths
    wp : CylinderPath
        The wraps of every frame, frame-major (N W,).
    flexion : ndarray (N,)
        Knee flexion, rad (reported in degrees).

    Raises
    ------
    MuscleModelError
        Names the muscle, the cylinder and its radius (mm), the frame and the flexion (deg).
    """
    muscles, (wa, _, wm, wc) = paths.muscles, paths.wrap
    for flag, problem, fix in (
            (wp.inside, "a path point lies inside", "move the point or the cylinder so the "
             "point stays outside it over the motion"),
            (wp.wrong_side, "the straight path passes clear of the other side of",
             "check the cylinder's 'direction' (the sense the path turns about its axis) or "
             "its placement")):
        if np.any(flag):
            i, w = divmod(int(np.argmax(flag)), wa.size)
            name = list(muscles.cylinders)[wc[w]]
            raise MuscleModelError(
                f"{muscles.source}: muscle '{muscles.muscles[wm[w]].name}': {problem} wrap "
                f"cylinder '{name}' (radius {paths.cyl_radius[wc[w]] * 1e3:.1f} mm) at frame {i} "
                f"(knee flexion {np.degrees(flexion[i]):.1f} deg). Fix: {fix}")


def _add_length_gradient(dL, paths: MusclePaths, J, G_flex, Wr):
    """Add each tension row's generalized force, dL/dq_ind, to its muscle.

    A row's generalized force is its wrench · (J_plus − J_minus), the Jacobians chained through
    the coupling (:func:`_relative_jacobian`).

    Parameters
    ----------
    dL : ndarray (N, M, 10)
        Accumulated in place: m/rad or m/m.
    paths : MusclePaths
    J : ndarray (6, nv, N)
        World-frame spatial Jacobian, frames last.
    G_flex : ndarray (N, D)
        Derivatives of the dependent coordinates along knee flexion, rad/rad or m/rad.
    Wr : ndarray (N, S + 2 W, 6)
        Unit-tension wrenches about the ground origin (unitless, m).
    """
    for a_, b_, rows, owners, unique, cols in paths.groups:
        dJ = _relative_jacobian(paths, J, G_flex, a_, b_, cols)
        contrib = Wr[:, rows] @ np.moveaxis(dJ, -1, 0)               # (N, rows, cols)
        if unique:
            dL[:, owners[:, None], cols[None, :]] += contrib
        else:
            np.add.at(dL, (slice(None), owners[:, None], cols[None, :]), contrib)


def _relative_jacobian(paths: MusclePaths, J, G_flex, plus: int, minus: int, cols):
    """Jacobian of slot ``plus`` relative to slot ``minus`` along independent columns ``cols``.

    Chained through the coupling: identity on the independent coordinates, dq_dep/dθ for knee
    flexion.

    Parameters
    ----------
    paths : MusclePaths
    J : ndarray (6, nv, N)
        World-frame spatial Jacobian, frames last.
    G_flex : ndarray (N, D)
        Derivatives of the dependent coordinates along knee flexion, rad/rad or m/rad.
    plus, minus : int
        Slots the rows pull and push.
    cols : ndarray (C,) of int
        Independent coordinates the pair's rows can do work on.

    Returns
    -------
    ndarray (6, C, N)
        Linear rows m/rad or m/m, angular rows rad/rad or rad/m.
    """
    leg, masks = paths.leg, paths.masks
    v = leg.ind_v[cols]
    dJ = J[:, v, :] * (masks[plus, v] - masks[minus, v])[:, None]
    kc = np.flatnonzero(cols == leg.independent.index("knee_flexion"))
    if kc.size:
        w = masks[plus, leg.dep_v] - masks[minus, leg.dep_v]
        nz = np.flatnonzero(w)                 # the coupled joints of this body pair
        dJ[:, kc[0], :] += np.einsum("rdn,nd->rn", J[:, leg.dep_v[nz], :], G_flex[:, nz] * w[nz])
    return dJ


def _polylines(paths: MusclePaths, X, arcs) -> list:
    """Each muscle's path as a polyline in ground, for drawing.

    Parameters
    ----------
    paths : MusclePaths
    X : ndarray (N, P, 3)
        Ground positions of every point, m.
    arcs : ndarray (N, W, n, 3) or None
        The wrapped arcs in ground, m.

    Returns
    -------
    list of ndarray (N, K, 3)
        Per muscle, its points with the arcs of its wraps between them, m.
    """
    polylines = []
    for pts, rows in zip(paths.muscle_points, paths.muscle_wraps):
        poly = [X[:, pts[0]][:, None]]
        for seg in range(len(pts) - 1):
            if seg in rows:
                poly.append(arcs[:, rows[seg]])
            poly.append(X[:, pts[seg + 1]][:, None])
        polylines.append(np.concatenate(poly, axis=1))
    return polylines


def flexion_sweep(flexion_deg, hip_deg=(0.0, 0.0, 0.0), independent=None) -> np.ndarray:
    """Independent coordinates for a knee-flexion sweep with the pelvis at rest.

    Parameters
    ----------
    flexion_deg : array (N,)
        Knee flexion, degrees.
    hip_deg : (3,)
        Hip flexion, adduction, rotation held fixed, degrees.
    independent : sequence of str, optional
        Column order (default :data:`kneeopt.coordinates.INDEPENDENT`).

    Returns
    -------
    ndarray (N, 10)
        SI (rad), pelvis coordinates zero.
    """
    from kneeopt.coordinates import INDEPENDENT

    names = INDEPENDENT if independent is None else independent
    th = np.radians(np.asarray(flexion_deg, float))
    q = np.zeros((th.size, len(names)))
    q[:, names.index("knee_flexion")] = th
    for n, v in zip(("hip_flexion", "hip_adduction", "hip_rotation"), hip_deg):
        q[:, names.index(n)] = np.radians(v)
    return q
