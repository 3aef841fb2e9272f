"""Implant equilibrium under compression: the quasi-static test rig of a TKR design.

The femoral component is fixed at a flexion; the tibial insert moves. Its pose (CONVENTIONS.md:
S_t in S_f, joint coordinates θ, β, γ, ap, si, ml) is written in the test frame's degrees of
freedom :data:`TEST_DOF`: ab/adduction β and internal rotation γ (the joint coordinates), and
the tibial origin's translation ``u`` along the axes of a fixed test frame (R₀, p₀), by default
the starting pose, p = p₀ + R₀ u. The actuators of an Instron-style rig keep their directions,
so the compressive force acts along R₀'s y axis, the anterior force along its x axis, and the
internal torque about the tibial axis (its work is T γ, the rotation being the last angle of
the sequence).

Loads on the insert, each with a potential, so that an equilibrium is a stationary point of the
total potential in the free degrees of freedom, found by Ipopt with CasADi's exact Hessian and
then checked (the free generalized forces must vanish):

* condylar contacts (:mod:`kneeopt.implant.contact`, F = k δ², potential k δ₊³ / 3);
* the PS cam on the post (:func:`cam_post_symbolic`, the same law);
* soft tissue (:mod:`kneeopt.implant.soft_tissue`), Eqn 2.1 through its strain energy;
* the actuators (compression, anterior force, internal torque);
* optional Coulomb friction (μ, 0.04 in the dissertation) as an incremental dissipation
  potential μ N ‖Δs_t‖ over a load step, with N and the contact point of the previous step and
  Δs_t the tangential slip of the insert's material point there (regularised over
  :data:`FRICTION_SLIP_M`): the minimiser of each step then balances a friction force of
  magnitude μ N opposing the slip. It needs load stepping (``previous``), as the dissertation's
  quasi-static runs do; the first step of a sweep has no friction.

On a prescribed degree of freedom the generalized force is the reaction the rig applies (the
measured torque or force in displacement control).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from kneeopt.errors import KneeoptError
from kneeopt.frames import joint_transform, joint_transform_symbolic, side_sign
from kneeopt.implant.contact import arc_centres, overclosure_symbolic
from kneeopt.implant.designs import CONDYLES, CamPost, ImplantDesign
from kneeopt.knee.contact import CONTACT_STIFFNESS
from kneeopt.knee.ligaments import (EPSILON_L, FibreSet, fibre_energy_symbolic,
                                    fibre_force_symbolic)

#: Joint coordinates, in order (ImplantState.q).
COORDINATES = ("knee_flexion", "knee_adduction", "knee_rotation", "knee_ap", "knee_si", "knee_ml")
#: The rig's degrees of freedom (ImplantState.u): rad, rad, m, m, m.
TEST_DOF = ("adduction", "rotation", "ap", "si", "ml")
#: Half-size of the insert's dished region about each dwell point (AP, ML), m: a contact
#: beyond it has left the insert (an assumption of this project: a mid-size insert about 46 mm
#: deep and 30 mm wide per condyle).
FOOTPRINT_M = (0.022, 0.015)
#: Width of the PS cam along the femoral z axis, m (assumed, mid-size PS femoral box).
CAM_WIDTH_M = 0.016
#: Slip over which friction reaches 71 % of μN (regularisation of the Coulomb cone), m.
FRICTION_SLIP_M = 1e-5
#: Largest overclosure accepted (m): 1 mm is 100 kN under the contact law, far beyond any
#: physiological load; deeper means the prescribed motion drives the femur through the insert.
MAX_OVERCLOSURE_M = 1e-3
#: Contacts that carry friction (the cam–post pair is frictionless here).
_N_FRICTION = len(CONDYLES)


class ImplantEquilibriumError(KneeoptError):
    """No equilibrium of the implant (the femur leaves the insert, or the solver fails)."""


@dataclass(frozen=True)
class ImplantKnee:
    """An implanted knee: a design, the soft tissue kept, the contact law.

    Attributes
    ----------
    design : ImplantDesign
    fibres : FibreSet or None
        Origins in S_f, insertions in S_t (m); None without ligaments.
    side : {'right', 'left'}
    stiffness : float
        k of F = k δ², N/m² (condyles and cam–post).
    cam_width : float
        m.
    """

    design: ImplantDesign
    fibres: FibreSet | None = None
    side: str = "right"
    stiffness: float = CONTACT_STIFFNESS
    cam_width: float = CAM_WIDTH_M

    @property
    def key(self):
        """A hashable summary of everything the CasADi functions depend on."""
        d = self.design
        geo = [(c.arcs.tobytes(), c.coronal_radius, c.insert_sagittal_radius,
                c.insert_coronal_radius, c.dwell.tobytes(), c.distal_point.tobytes(),
                c.insert_lip_radius, c.dish_half_angle)
               for c in (d.condyles[k] for k in CONDYLES)]
        cam = None if d.cam_post is None else (d.cam_post.cam_centre.tobytes(),
                                               d.cam_post.cam_radius, d.cam_post.post_face_x,
                                               d.cam_post.post_height)
        fib = None if self.fibres is None else (
            self.fibres.names, self.fibres.origin.tobytes(), self.fibres.insertion.tobytes(),
            self.fibres.stiffness.tobytes(), self.fibres.rest_length.tobytes())
        return (tuple(geo), cam, fib, self.side, self.stiffness, self.cam_width)

    @property
    def label(self) -> str:
        lig = "no ligaments" if self.fibres is None else (
            "with PCL" if any(n.startswith("PCL") for n in self.fibres.names) else
            "ligaments, no PCL")
        return f"{self.design.name} {self.design.kind} ({lig})"


@dataclass(frozen=True)
class ImplantState:
    """An implant equilibrium (SI).

    Attributes
    ----------
    q : ndarray (6,)
        :data:`COORDINATES` (rad, m).
    u : ndarray (5,)
        :data:`TEST_DOF` in the test frame (rad, m).
    reaction : ndarray (5,)
        Generalized force the rig applies on each test DOF (N·m on the rotations, N on the
        translations; ≈ 0 on the free ones). On ``rotation`` it is the internal torque needed,
        on ``ap`` the anterior force.
    frame : tuple (R₀ (3, 3), p₀ (3,))
        The test frame in S_f.
    overclosure, contact_force : dict
        Per condyle (and ``'cam'`` for PS): m, N.
    contact_point, contact_normal : dict
        Per condyle, S_t, m and unit (insert into femur).
    fibre_tension : ndarray (n,)
        N, in the order of the knee's fibres (empty without ligaments).
    dislocated : bool
        A contact left the insert's footprint, or no condyle touches under compression.
    compression, friction : float
        N and μ of this solve.
    """

    q: np.ndarray
    u: np.ndarray
    reaction: np.ndarray
    frame: tuple
    overclosure: dict
    contact_force: dict
    contact_point: dict
    contact_normal: dict
    fibre_tension: np.ndarray
    dislocated: bool
    compression: float = 0.0
    friction: float = 0.0
    loads: dict = field(default_factory=dict)


def cam_post_symbolic(cam: CamPost, R, p, width=CAM_WIDTH_M):
    """Overclosures (m) of the PS cam's two ends into the post, for the pose (R, p) of S_t in
    S_f: a list of two CasADi expressions.

    The cam is a cylinder of radius r and ``width`` along the femoral z axis through
    ``cam_centre`` (S_f); the post's posterior face is the plane x = ``post_face_x`` of S_t,
    up to ``post_height``. The cam is behind the post (smaller x) and overcloses where its
    anterior extent passes the face; a tilted cylinder's extent is largest at an end, r √(1 −
    a_x²) in front of its axis (a the axis in S_t). The line contact is carried by its two
    ends, each with half the stiffness: smooth in the tilt, where the deeper end alone (a
    maximum) would put a kink in the potential at zero tilt. Above the post's top an end is
    free (overclosure −1 m)."""
    import casadi as ca

    a = ca.mtimes(R.T, ca.DM([0.0, 0.0, 1.0]))
    reach_x = cam.cam_radius * ca.sqrt(1 - a[0] ** 2)
    reach_y = cam.cam_radius * ca.sqrt(1 - a[1] ** 2)
    out = []
    for s in (-0.5, 0.5):
        end = ca.mtimes(R.T, ca.DM(cam.cam_centre + np.array([0.0, 0.0, s * width])) - p)
        d = end[0] + reach_x - cam.post_face_x
        out.append(ca.if_else(end[1] - reach_y < cam.post_height, d, -1.0))
    return out


_CACHE = {}
_N_PRM = 1 + 3 + 6 + 9 + 3 + 1 + 6 + 7 * _N_FRICTION


def _functions(knee: ImplantKnee):
    """CasADi (w, prm) -> potential and its pieces, cached per knee."""
    key = knee.key
    if key in _CACHE:
        return _CACHE[key]
    import casadi as ca

    w = ca.SX.sym("w", 5)
    prm = ca.SX.sym("prm", _N_PRM)
    th, comp, torque, ant = prm[0], prm[1], prm[2], prm[3]
    e_c, e_ap = prm[4:7], prm[7:10]
    R0 = ca.reshape(prm[10:19], 3, 3)
    p0 = prm[19:22]
    mu = prm[22]
    q_prev = prm[23:29]
    t = p0 + ca.mtimes(R0, w[2:5])
    R, _ = joint_transform_symbolic(th, w[0], w[1], 0, 0, 0, knee.side)
    k = knee.stiffness
    U, deltas, points, normals = 0, [], [], []
    for name in CONDYLES:
        d, x, n = overclosure_symbolic(knee.design.condyles[name], R, t)
        U += k * ca.fmax(d, 0) ** 3 / 3
        deltas.append(d)
        points.append(x)
        normals.append(n)
    if knee.design.cam_post is not None:
        ends = cam_post_symbolic(knee.design.cam_post, R, t, knee.cam_width)
        U += sum(k / 2 * ca.fmax(d, 0) ** 3 / 3 for d in ends)
        deltas.append(ca.fmax(ends[0], ends[1]))
    tension = ca.SX(0, 1)
    if knee.fibres is not None:
        f = knee.fibres
        ins = ca.mtimes(R, ca.DM(f.insertion.T)) + ca.repmat(t, 1, len(f.names))
        vec = ca.DM(f.origin.T) - ins
        length = ca.sqrt(ca.sum1(vec**2)).T
        strain = length / ca.DM(f.rest_length) - 1
        U += ca.sum1(fibre_energy_symbolic(strain, ca.DM(f.stiffness), ca.DM(f.rest_length),
                                           EPSILON_L))
        tension = fibre_force_symbolic(strain, ca.DM(f.stiffness), EPSILON_L)
    # Incremental friction: slip of the insert's material point at last step's contact.
    Rp, tp = joint_transform_symbolic(q_prev[0], q_prev[1], q_prev[2], q_prev[3], q_prev[4],
                                      q_prev[5], knee.side)
    D = 0
    for i in range(_N_FRICTION):
        base = 29 + 7 * i
        xc, nc, N = prm[base:base + 3], prm[base + 3:base + 6], prm[base + 6]
        slip = ca.mtimes(R.T, ca.mtimes(R - Rp, xc) + t - tp)
        st = slip - ca.dot(slip, nc) * nc
        D += mu * N * (ca.sqrt(ca.sumsqr(st) + FRICTION_SLIP_M**2) - FRICTION_SLIP_M)
    W = comp * ca.dot(e_c, t) + ant * ca.dot(e_ap, t) + torque * w[1]
    P = U + D - W
    reaction = ca.gradient(P, w)
    q = ca.vertcat(th, w[0], w[1], t[0], t[1], side_sign(knee.side) * t[2])
    out = (ca.Function("implant_reaction", [w, prm], [reaction]),
           ca.Function("implant_report", [w, prm],
                       [q, ca.vertcat(*deltas), ca.horzcat(*points), ca.horzcat(*normals),
                        tension]),
           w, prm, P)
    _CACHE[key] = out
    return out


def rep_cam(knee):
    """CasADi (w, prm) -> the cam's two end overclosures (m), cached."""
    ck = ("cam", knee.key)
    if ck not in _CACHE:
        import casadi as ca

        _, _, w, prm, _ = _functions(knee)
        R, _ = joint_transform_symbolic(prm[0], w[0], w[1], 0, 0, 0, knee.side)
        t = prm[19:22] + ca.mtimes(ca.reshape(prm[10:19], 3, 3), w[2:5])
        _CACHE[ck] = ca.Function("cam_ends", [w, prm], [ca.vertcat(*cam_post_symbolic(
            knee.design.cam_post, R, t, knee.cam_width))])
    return _CACHE[ck]


def _as_knee(knee) -> ImplantKnee:
    return knee if isinstance(knee, ImplantKnee) else ImplantKnee(knee)


def default_start(knee, flexion: float, compression=0.0) -> np.ndarray:
    """The condyles' profile points of ``flexion`` over the dwell points, pressed in by the
    overclosure that shares ``compression`` between them: (6,) :data:`COORDINATES`."""
    knee = _as_knee(knee)
    c = knee.design.condyles["medial"]
    C = arc_centres(c)
    k = int(np.clip(np.searchsorted(c.arcs[:, 1], flexion, side="right"), 0, len(c.arcs) - 1))
    n = np.array([-math.sin(flexion), -math.cos(flexion), 0.0])
    R, _ = joint_transform(flexion, 0.0, 0.0, 0.0, 0.0, 0.0)
    press = math.sqrt(max(compression, 1.0) / 2 / knee.stiffness)
    p = C[k] + c.arcs[k, 2] * n - R @ c.dwell + R @ np.array([0.0, press, 0.0])
    return np.array([flexion, 0.0, 0.0, p[0], p[1], side_sign(knee.side) * p[2]])


_SEATED = {}


def seated_start(knee, flexion: float, compression=0.0) -> np.ndarray:
    """A start pose (6,) for ``flexion`` (rad): :func:`default_start` for a CR design; for a
    PS design, whose cam may overclose the post there, the bare insert's seated poses
    continued from extension in 10° steps under 50 N (cached)."""
    knee = _as_knee(knee)
    if knee.design.cam_post is None or flexion < knee.design.cam_post.engagement - 0.2:
        return default_start(knee, flexion, compression)
    bare = ImplantKnee(knee.design, None, knee.side, knee.stiffness, knee.cam_width)
    key = (bare.key, round(float(flexion), 12))
    if key not in _SEATED:
        q = None
        for f in np.r_[np.arange(0.0, flexion, math.radians(10.0)), flexion]:
            q = solve_implant(bare, float(f), 50.0, {}, start=q).q
        _SEATED[key] = q
    return _SEATED[key].copy()


def _nlp(knee, free):
    ck = ("nlp", knee.key, tuple(free))
    if ck not in _CACHE:
        import casadi as ca

        _, _, ws, ps, P = _functions(knee)
        xs = ca.SX.sym("xs", len(free))
        wfix = ca.SX.sym("wfix", 5)
        scale = np.array([1.0 if i < 2 else 0.01 for i in free])   # rad and 10 mm
        ww = ca.vertcat(*[xs[free.index(i)] * scale[free.index(i)] if i in free else wfix[i]
                          for i in range(5)])
        f = ca.substitute(P, ca.vertcat(ws, ps), ca.vertcat(ww, ps))
        _CACHE[ck] = (ca.nlpsol("implant", "ipopt", {"x": xs, "f": f,
                                                     "p": ca.vertcat(wfix, ps)},
                                {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                 "ipopt.tol": 1e-14, "ipopt.max_iter": 300}), scale)
    return _CACHE[ck]


def parameters(knee, flexion, compression, frame, internal_torque=0.0, anterior_force=0.0,
               friction=0.0, previous: "ImplantState" = None) -> np.ndarray:
    """The CasADi parameter vector of one solve (see :func:`solve_implant`)."""
    knee = _as_knee(knee)
    R0, p0 = frame
    fr = np.zeros(6 + 7 * _N_FRICTION)
    if previous is not None and friction > 0:
        fr[:6] = previous.q
        for i, name in enumerate(CONDYLES):
            fr[6 + 7 * i:6 + 7 * i + 7] = np.r_[previous.contact_point[name],
                                                previous.contact_normal[name],
                                                previous.contact_force[name]]
    return np.r_[flexion, compression, internal_torque, anterior_force, R0[:, 1], R0[:, 0],
                 np.asarray(R0).ravel(order="F"), p0, friction, fr]


def test_frame(knee, q) -> tuple:
    """The test frame (R₀, p₀) of a pose ``q`` (6,): the tibia's axes and origin in S_f."""
    knee = _as_knee(knee)
    return joint_transform(*q, knee.side)


def solve_implant(knee, flexion: float, compression: float, fixed: dict = None,
                  internal_torque=0.0, anterior_force=0.0, start=None, frame=None,
                  friction=0.0, previous: ImplantState = None, tol=1e-7) -> ImplantState:
    """Equilibrium of the insert at ``flexion`` (rad) under ``compression`` (N).

    Parameters
    ----------
    knee : ImplantKnee or ImplantDesign
        A bare design is solved without ligaments.
    fixed : dict
        Prescribed :data:`TEST_DOF` (name -> rad or m in the test frame); the rest are free.
    internal_torque, anterior_force : float
        Applied by the rig, N·m and N.
    start : array (6,), optional
        Initial pose (:data:`COORDINATES`); default :func:`default_start`.
    frame : (R₀, p₀), optional
        Test frame; default that of ``start`` (so translations are displacements from it).
    friction : float
        Coulomb coefficient μ; needs ``previous`` (the last step's state) to act.
    tol : float
        Largest free generalized force accepted, N or N·m.

    Raises
    ------
    ImplantEquilibriumError
        No equilibrium (names the design, flexion, loads and prescribed DOF).
    """
    knee = _as_knee(knee)
    fixed = dict(fixed or {})
    for name in fixed:
        if name not in TEST_DOF:
            raise ValueError(f"fixed: unknown degree of freedom '{name}'; use {TEST_DOF}")
    gen, rep, _, _, _ = _functions(knee)
    q = (seated_start(knee, flexion, compression) if start is None
         else np.array(start, float))
    q[0] = flexion
    if frame is None:
        frame = test_frame(knee, q)
    R0, p0 = (np.asarray(a, float) for a in frame)
    _, p = joint_transform(*q, knee.side)
    w = np.r_[q[1], q[2], R0.T @ (p - p0)]
    for name, v in fixed.items():
        w[TEST_DOF.index(name)] = v
    prm = parameters(knee, flexion, compression, (R0, p0), internal_torque, anterior_force,
                     friction, previous)
    free = [i for i, n in enumerate(TEST_DOF) if n not in fixed]
    solver, scale = _nlp(knee, free)
    sol = solver(x0=w[free] / scale, p=np.r_[w, prm])
    w[free] = np.array(sol["x"]).ravel() * scale
    Q = np.array(gen(w, prm)).ravel()
    if free and np.abs(Q[free]).max() > tol:
        raise ImplantEquilibriumError(
            f"{knee.label}: no equilibrium at flexion {math.degrees(flexion):.1f} deg, "
            f"compression {compression:g} N, IE torque {internal_torque:g} N·m, AP force "
            f"{anterior_force:g} N, prescribed {fixed} (Ipopt: "
            f"{solver.stats()['return_status']}, largest residual {np.abs(Q[free]).max():.2e})."
            " Fix: lower the load, or prescribe smaller steps")
    return _state(knee, w, prm, Q, (R0, p0), fixed)


def state_at(knee, flexion: float, compression: float, u, frame, internal_torque=0.0,
             anterior_force=0.0) -> ImplantState:
    """The state at test-DOF values ``u`` (5,) in ``frame`` without solving (frictionless):
    reactions, contacts and tensions there, e.g. to check another solver's equilibrium
    (the free DOF's reactions must vanish)."""
    knee = _as_knee(knee)
    R0, p0 = (np.asarray(x, float) for x in frame)
    prm = parameters(knee, flexion, compression, (R0, p0), internal_torque, anterior_force)
    w = np.asarray(u, float).copy()
    Q = np.array(_functions(knee)[0](w, prm)).ravel()
    return _state(knee, w, prm, Q, (R0, p0), {})


def _state(knee, w, prm, Q, frame, fixed) -> ImplantState:
    rep = _functions(knee)[1]
    flexion, compression, internal_torque, anterior_force, friction = (
        float(prm[0]), float(prm[1]), float(prm[2]), float(prm[3]), float(prm[22]))
    qq, deltas, pts, nrm, ten = (np.array(v) for v in rep(w, prm))
    names = list(CONDYLES) + (["cam"] if knee.design.cam_post is not None else [])
    over = dict(zip(names, deltas.ravel()))
    if max(over.values()) > MAX_OVERCLOSURE_M:
        worst = max(over, key=over.get)
        raise ImplantEquilibriumError(
            f"{knee.label}: at flexion {math.degrees(flexion):.1f} deg, compression "
            f"{compression:g} N, prescribed {fixed}, the {worst} contact overcloses by "
            f"{over[worst] * 1e3:.1f} mm: the prescribed motion drives the femur through the "
            "insert, where the rigid-contact law has no meaning. Fix: prescribe a smaller "
            "displacement (the 'si' offset is from the start pose)")
    force = {k: knee.stiffness * max(v, 0.0) ** 2 for k, v in over.items()}
    if "cam" in over:
        ends = np.array(rep_cam(knee)(w, prm)).ravel()
        force["cam"] = float(sum(knee.stiffness / 2 * max(e, 0.0) ** 2 for e in ends))
    points = {k: pts[:, i] for i, k in enumerate(CONDYLES)}
    normals = {k: nrm[:, i] for i, k in enumerate(CONDYLES)}
    d = knee.design
    out_of = any(abs(points[k][0] - d.condyles[k].dwell[0]) > FOOTPRINT_M[0]
                 or abs(points[k][2] - d.condyles[k].dwell[2]) > FOOTPRINT_M[1]
                 for k in CONDYLES) or (max(over[k] for k in CONDYLES) <= 0 and compression > 0)
    return ImplantState(qq.ravel(), w, Q, frame, over, force,
                        points, normals, ten.ravel(), out_of, float(compression),
                        float(friction), {"internal_torque": float(internal_torque),
                                          "anterior_force": float(anterior_force)})


def cam_gap(knee, q) -> float:
    """Distance (m) from the PS cam's front to the post face at pose ``q`` (6,), positive
    while the cam is clear, negative once engaged (overclosure); the cam's height is
    ignored."""
    import casadi as ca

    knee = _as_knee(knee)
    cam = knee.design.cam_post
    if cam is None:
        raise ValueError(f"{knee.design.name} ({knee.design.kind}) has no cam and post")
    R, p = joint_transform(*q, knee.side)
    high = replace(cam, post_height=1e3)
    ends = cam_post_symbolic(high, ca.DM(R), ca.DM(p), knee.cam_width)
    return -max(float(ca.evalf(e)) for e in ends)


def engagement_flexion(design, seating=50.0, side="right", step_deg=1.0) -> float:
    """Flexion (rad) at which the cam of a PS ``design`` first reaches the post along the
    seated path of its CR form (same articular geometry, no cam), by bisection of
    :func:`cam_gap`; raises ValueError if it never engages by 130°."""
    from dataclasses import replace as _replace

    cr = ImplantKnee(_replace(design, kind="CR", cam_post=None), None, side)
    ps = ImplantKnee(design, None, side)
    start, prev = None, None
    for f in np.arange(0.0, 130.0 + step_deg / 2, step_deg):
        st = solve_implant(cr, math.radians(f), seating, {}, start=start)
        start = st.q
        g = cam_gap(ps, st.q)
        if g <= 0:
            if prev is None:
                return 0.0
            f0, g0 = prev
            return math.radians(f0 + (f - f0) * g0 / (g0 - g))
        prev = (f, g)
    raise ValueError(f"{design.name}: the cam never reaches the post by 130 deg")
