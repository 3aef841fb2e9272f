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
total potential in the free degrees of freedom, found by damped Newton with CasADi's exact
Hessian (Ipopt where Newton does not settle) and then checked (the free generalized forces
must vanish):

* condylar contacts (:mod:`kneeopt.implant.contact`, F = k δ², potential k δ₊³ / 3);
* the PS cam on the post (:func:`cam_post_symbolic`, the same law);
* soft tissue (:mod:`kneeopt.implant.soft_tissue`), Eqn 2.1 through its strain energy;
* the actuators (compression, anterior force, internal torque);
* optional Coulomb friction (μ, 0.04 in the dissertation) as an incremental dissipation
  potential μ N ‖Δs_t‖ over a load step, with N and the contact point of the previous step and
  Δs_t the tangential slip of the insert's material point there (regularised over
  :data:`FRICTION_SLIP_M`): the minimiser of each step then balances a friction force of
  magnitude μ N opposing the slip. It needs load stepping (``previous``), as the dissertation's
  quasi-static runs do; a solve without ``previous`` (the seat) has no friction.

On a prescribed degree of freedom the generalized force is the reaction the rig applies (the
measured torque or force in displacement control).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from kneeopt.errors import KneeoptError
from kneeopt.io.cache import BoundedCache
from kneeopt.io.casadi_buffers import FastFunction
from kneeopt.frames import joint_transform, joint_transform_symbolic, side_sign
from kneeopt.implant.contact import active_arcs, arc_centres, overclosure_symbolic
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
                                               d.cam_post.post_height, d.cam_post.post_face_radius)
        fib = None if self.fibres is None else (
            self.fibres.names, self.fibres.origin.tobytes(), self.fibres.insertion.tobytes(),
            self.fibres.stiffness.tobytes(), self.fibres.rest_length.tobytes())
        return (tuple(geo), cam, fib, self.side, self.stiffness, self.cam_width)

    @property
    def label(self) -> str:
        pcl = any(n.startswith("PCL") for n in self.fibres.names) if self.fibres else False
        lig = ("no ligaments" if self.fibres is None else
               "ligaments" if pcl or self.design.kind == "PS" else "ligaments, no PCL")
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
    """Overclosure (m) of the PS cam into the post for the pose (R, p) of S_t in S_f: a
    one-element list of CasADi expressions.

    Crossed cylinders: the cam, radius r along the femoral z axis through ``cam_centre``
    (S_f), and the post's rounded posterior face, radius ρ about a vertical (tibial y) axis
    ρ in front of ``post_face_x`` (S_t, z = 0). Their surfaces meet where the distance of the
    two axes along their common normal falls below r + ρ (exact for crossed cylinders while
    the nearest points lie within the cam's ``width`` and below the post's top, which holds
    for the rotations of a PS knee); the cam being behind the post, that distance is counted
    from the cam towards the post. Above the post's top the cam is free (overclosure −1 m).
    The width enters only through the validity of the contact (the rounded post touches the
    cam near its middle)."""
    import casadi as ca

    a = ca.mtimes(R.T, ca.DM([0.0, 0.0, 1.0]))            # cam axis in S_t
    c = ca.mtimes(R.T, ca.DM(cam.cam_centre) - p)          # cam centre in S_t
    post = ca.DM([cam.post_face_x + cam.post_face_radius, 0.0, 0.0])
    n = ca.cross(a, ca.DM([0.0, 1.0, 0.0]))                 # common normal (≈ −x)
    n = -n / ca.norm_2(n)                                  # from the cam towards the post
    dist = ca.dot(post - c, n)
    d = cam.cam_radius + cam.post_face_radius - dist
    # Height of the common normal's foot on the post axis: where the cam axis passes the post.
    return [ca.if_else(c[1] - cam.cam_radius < cam.post_height, d, -1.0)]


#: CasADi functions and solvers per knee (and active arcs), least recently used dropped first:
#: a study builds a set per configuration and flexion.
_CACHE = BoundedCache(96)
_N_PRM = 1 + 3 + 6 + 9 + 3 + 1 + 6 + 7 * _N_FRICTION


def arc_key(knee, flexion):
    """The condyle arcs that can touch at ``flexion`` (rad): part of the functions' cache key."""
    return tuple(active_arcs(knee.design.condyles[c], flexion) for c in CONDYLES)


def _functions(knee: ImplantKnee, arcs=None):
    """CasADi (w, prm) -> potential and its pieces, cached per knee (and per set of active
    arcs, :func:`arc_key`; default all arcs)."""
    key = (knee.key, arcs)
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
    for ci, name in enumerate(CONDYLES):
        d, x, n = overclosure_symbolic(knee.design.condyles[name], R, t,
                                       None if arcs is None else arcs[ci])
        U += k * ca.fmax(d, 0) ** 3 / 3
        deltas.append(d)
        points.append(x)
        normals.append(n)
    if knee.design.cam_post is not None:
        (d,) = cam_post_symbolic(knee.design.cam_post, R, t, knee.cam_width)
        U += k * ca.fmax(d, 0) ** 3 / 3
        deltas.append(d)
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
    gen = ca.Function("implant_reaction", [w, prm], [reaction])
    rep = ca.Function("implant_report", [w, prm],
                      [q, ca.vertcat(*deltas), ca.horzcat(*points), ca.horzcat(*normals),
                       tension])
    # The Functions (for the matching NLP's graph) and their buffer-called twins (numeric).
    out = (gen, rep, w, prm, P, FastFunction(gen), FastFunction(rep))
    _CACHE[key] = out
    return out


def describe_fixed(fixed: dict) -> str:
    """Prescribed test DOF in file-boundary units, for messages: ``rotation 21.7 deg, ap 0 mm``."""
    if not fixed:
        return "nothing prescribed"
    def clean(x):
        return 0.0 if abs(x) < 1e-9 else x

    return ", ".join(f"{k} {clean(math.degrees(v)):.4g} deg" if k in ("adduction", "rotation")
                     else f"{k} {clean(v * 1e3):.4g} mm" for k, v in fixed.items())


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


def _nlp(knee, free, arcs=None):
    ck = ("nlp", knee.key, tuple(free), arcs)
    if ck not in _CACHE:
        import casadi as ca

        _, _, ws, ps, P = _functions(knee, arcs)[:5]
        xs = ca.SX.sym("xs", len(free))
        wfix = ca.SX.sym("wfix", 5)
        scale = np.array([1.0 if i < 2 else 0.01 for i in free])   # rad and 10 mm
        ww = ca.vertcat(*[xs[free.index(i)] * scale[free.index(i)] if i in free else wfix[i]
                          for i in range(5)])
        f = ca.substitute(P, ca.vertcat(ws, ps), ca.vertcat(ww, ps))
        g = ca.gradient(f, xs)
        newton = (FastFunction(ca.Function("implant_newton", [xs, ca.vertcat(wfix, ps)],
                                           [g, ca.hessian(f, xs)[0]])),
                  FastFunction(ca.Function("implant_energy", [xs, ca.vertcat(wfix, ps)], [f])))
        _CACHE[ck] = (ca.nlpsol("implant", "ipopt", {"x": xs, "f": f,
                                                     "p": ca.vertcat(wfix, ps)},
                                {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                                 "ipopt.tol": 1e-14, "ipopt.max_iter": 300}), scale, newton)
    return _CACHE[ck]


#: Largest Newton step in the scaled free DOF (rad, and 10 mm units).
MAX_NEWTON_STEP = 0.1


def _minimise(newton, x, p, scale, tol, max_iter=40, polish=False):
    """Damped Newton on the total potential in the scaled free DOF, exact Hessian (CasADi),
    Armijo backtracking, the Hessian shifted to positive definite where it is not: the
    minimiser (scaled), or None if it does not reach |generalized force| ≤ ``tol`` (``polish``:
    return the last iterate instead, for a start that is already converged)."""
    grad_hess, energy = newton
    x = np.array(x, float)
    f0 = float(energy(x, p)[0][0, 0])
    for _ in range(max_iter):
        g, H = (np.array(v) for v in grad_hess(x, p))
        g = g.ravel()
        if np.abs(g / scale).max() <= tol:
            return x
        H = 0.5 * (H + H.T)
        shift = 0.0
        for _ in range(8):
            try:
                L = np.linalg.cholesky(H + shift * np.eye(len(x)))
                break
            except np.linalg.LinAlgError:
                shift = max(1e-8 * np.abs(H).max(), 10 * shift)
        else:
            return x if polish else None
        dx = -np.linalg.solve(L.T, np.linalg.solve(L, g))
        # At most 0.1 rad or 1 mm per step: Newton on a contact potential can otherwise leap
        # to a far stationary point (the tibia turned over) instead of the nearby one.
        dx *= min(1.0, MAX_NEWTON_STEP / np.abs(dx).max())
        t, slope = 1.0, float(g @ dx)
        for _ in range(30):
            f1 = float(energy(x + t * dx, p)[0][0, 0])
            if f1 <= f0 + 1e-4 * t * slope or abs(f1 - f0) <= 1e-15 * max(1.0, abs(f0)):
                break
            t *= 0.5
        else:
            return x if polish else None
        x, f0 = x + t * dx, f1
    g = np.array(grad_hess(x, p)[0]).ravel()
    return x if (polish or np.abs(g / scale).max() <= tol) else None


def _with(w, free, values):
    out = np.array(w, float).copy()
    out[free] = values
    return out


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


def rig_frame(knee, q) -> tuple:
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
        Initial pose (:data:`COORDINATES`); default :func:`seated_start`.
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
    arcs = arc_key(knee, flexion)
    gen = _functions(knee, arcs)[5]
    q = (seated_start(knee, flexion, compression) if start is None
         else np.array(start, float))
    q[0] = flexion
    if frame is None:
        frame = rig_frame(knee, q)
    R0, p0 = (np.asarray(a, float) for a in frame)
    _, p = joint_transform(*q, knee.side)
    w = np.r_[q[1], q[2], R0.T @ (p - p0)]
    for name, v in fixed.items():
        w[TEST_DOF.index(name)] = v
    prm = parameters(knee, flexion, compression, (R0, p0), internal_torque, anterior_force,
                     friction, previous)
    free = [i for i, n in enumerate(TEST_DOF) if n not in fixed]
    solver, scale, newton = _nlp(knee, free, arcs)
    pw = np.r_[w, prm]
    x = _minimise(newton, w[free] / scale, pw, scale, tol) if free else np.zeros(0)
    status = "Newton"
    if x is None:
        # Newton from this start did not settle (a far start, a snap): Ipopt's globalisation.
        sol = solver(x0=w[free] / scale, p=pw)
        x = np.array(sol["x"]).ravel()
        status = solver.stats()["return_status"]
        # Ipopt may stop "at an acceptable level" just short of the tolerance on these stiff
        # contacts: Newton steps on the stationarity equations (exact Hessian) polish it.
        x = _minimise(newton, x, pw, scale, tol, max_iter=8, polish=True)
    Q = np.array(gen(_with(w, free, x * scale), prm)).ravel()
    w = _with(w, free, x * scale)
    if np.abs(w[:2]).max() > math.pi / 2:
        raise ImplantEquilibriumError(
            f"{knee.label}: no equilibrium at flexion {math.degrees(flexion):.1f} deg, "
            f"compression {compression:g} N, IE torque {internal_torque:g} N·m, AP force "
            f"{anterior_force:g} N, {describe_fixed(fixed)}: the solver turned the tibia by "
            f"{math.degrees(np.abs(w[:2]).max()):.0f} deg looking for one. Fix: lower the load, "
            "or add compression")
    if free and np.abs(Q[free]).max() > tol:
        raise ImplantEquilibriumError(
            f"{knee.label}: no equilibrium at flexion {math.degrees(flexion):.1f} deg, "
            f"compression {compression:g} N, IE torque {internal_torque:g} N·m, AP force "
            f"{anterior_force:g} N, {describe_fixed(fixed)} (solver: {status}, largest "
            f"residual {np.abs(Q[free]).max():.2e})."
            " Fix: lower the load, or prescribe smaller steps")
    return _state(knee, w, prm, Q, (R0, p0), fixed, arcs)


def state_at(knee, flexion: float, compression: float, u, frame, internal_torque=0.0,
             anterior_force=0.0) -> ImplantState:
    """The state at test-DOF values ``u`` (5,) in ``frame`` without solving (frictionless):
    reactions, contacts and tensions there, e.g. to check another solver's equilibrium
    (the free DOF's reactions must vanish)."""
    knee = _as_knee(knee)
    R0, p0 = (np.asarray(x, float) for x in frame)
    prm = parameters(knee, flexion, compression, (R0, p0), internal_torque, anterior_force)
    w = np.asarray(u, float).copy()
    arcs = arc_key(knee, flexion)
    Q = np.array(_functions(knee, arcs)[5](w, prm)).ravel()
    return _state(knee, w, prm, Q, (R0, p0), {}, arcs)


def _state(knee, w, prm, Q, frame, fixed, arcs=None) -> ImplantState:
    rep = _functions(knee, arcs)[6]
    flexion, compression, internal_torque, anterior_force, friction = (
        float(prm[0]), float(prm[1]), float(prm[2]), float(prm[3]), float(prm[22]))
    qq, deltas, pts, nrm, ten = (np.array(v) for v in rep(w, prm))
    names = list(CONDYLES) + (["cam"] if knee.design.cam_post is not None else [])
    over = dict(zip(names, deltas.ravel()))
    if max(over.values()) > MAX_OVERCLOSURE_M:
        worst = max(over, key=over.get)
        raise ImplantEquilibriumError(
            f"{knee.label}: at flexion {math.degrees(flexion):.1f} deg, compression "
            f"{compression:g} N, {describe_fixed(fixed)}, the {worst} contact overcloses by "
            f"{over[worst] * 1e3:.1f} mm: the prescribed motion drives the femur through the "
            "insert, where the rigid-contact law has no meaning. Fix: prescribe a smaller "
            "displacement (the 'si' offset is from the start pose)")
    force = {k: knee.stiffness * max(v, 0.0) ** 2 for k, v in over.items()}
    points = {k: pts[:, i] for i, k in enumerate(CONDYLES)}
    normals = {k: nrm[:, i] for i, k in enumerate(CONDYLES)}
    d = knee.design
    out_of = any(abs(points[k][0] - d.condyles[k].dwell[0]) > FOOTPRINT_M[0]
                 or abs(points[k][2] - d.condyles[k].dwell[2]) > FOOTPRINT_M[1]
                 for k in CONDYLES) or (max(over[k] for k in CONDYLES) <= 0 and compression > 1.0)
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
    (d,) = cam_post_symbolic(high, ca.DM(R), ca.DM(p), knee.cam_width)
    return -float(ca.evalf(d))


def engagement_flexion(design, seating=50.0, side="right", step_deg=1.0) -> float:
    """Flexion (rad) at which the cam of a PS ``design`` first reaches the post along the
    seated path of its CR form (same articular geometry, no cam): :func:`cam_gap` in
    ``step_deg`` steps, interpolated linearly where it changes sign; raises ValueError if it
    never engages by 130°."""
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
