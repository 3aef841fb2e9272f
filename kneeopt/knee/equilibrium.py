"""Kinetostatic equilibrium of the tibia at a fixed flexion (the dissertation's ``equilibrium_M2``).

The femur is fixed. At a given flexion θ the tibia's five other coordinates
x = (β, γ, ap, si, ml) (CONVENTIONS.md: S_t in S_f) are unknown, and so is the magnitude c of
the action that holds the flexion. The six equations are the balance of every force on the
tibia and of their moments about the S_f origin, all expressed in S_f:

* ligament fibres (Eqn 2.1, :mod:`kneeopt.knee.ligaments`), pulling each insertion towards its
  origin;
* the sphere-pair contacts (:mod:`kneeopt.knee.contact`);
* the tibial weight, along −y of S_f (Appendix B: "always along the global y axis"), at the
  tibial centre of mass;
* an external :class:`Load` (force at a point and a moment, both given in S_t);
* the flexion hold: Appendix B's counter force, directed along the tibial x axis at the tibial
  centre of mass with the magnitude that cancels the moment about the flexion axis
  (``hold='counter_force'``, default), or a pure torque about the femoral z axis
  (``hold='flexion_torque'``), which does no work on the other coordinates at zero adduction
  (the rotation coordinate's axis has a femoral z component of sin β).

The residual and its exact Jacobian are CasADi functions of the pose and of every model number
(attachments, stiffnesses, zero-load lengths, contacts, loads), built once per model shape, so
calibration and sensitivities differentiate the same expressions. Equilibria are found by
Newton's method with Levenberg–Marquardt damping (the exact Jacobian; CasADi's own Newton
rootfinder is undamped, and damping is needed where slack fibres leave the tibia nearly free:
the parabolic toe of Eqn 2.1 has zero stiffness at zero strain), with load continuation: the
weight is applied from the kinematic model's passive pose, then the external load is ramped
from the weight-only pose, halving a step that fails.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from kneeopt.errors import KneeoptError
from kneeopt.frames import joint_transform_symbolic, side_sign
from kneeopt.knee.contact import contact_force_symbolic
from kneeopt.knee.ligaments import EPSILON_L, FibreSet, fibre_force_symbolic

#: Unknown pose coordinates, in order (the sixth unknown is the hold's magnitude).
POSE = ("knee_adduction", "knee_rotation", "knee_ap", "knee_si", "knee_ml")
HOLDS = ("counter_force", "flexion_torque", "ligament")
#: Gravity direction in S_f of the laxity rig (Appendix B: along −y of S_f).
GRAVITY_DOWN_SF = np.array([0.0, -1.0, 0.0])
#: Length (m) that weighs moments against forces in the line search and the tolerance test.
MOMENT_SCALE_M = 0.05


class EquilibriumError(KneeoptError):
    """No equilibrium was found (the load dislocates the knee, or the model is unstable)."""


@dataclass(frozen=True)
class Load:
    """An external load on the tibia: a force at a tibial point and a pure moment.

    Attributes
    ----------
    force : ndarray (3,)
        N, in S_t (``frame='tibia'``, clinical loads that turn with the tibia) or in S_f
        (``frame='femur'``, loads of fixed direction such as a ground reaction).
    point : ndarray (3,)
        Point of application, S_t, m (default the tibial origin).
    moment : ndarray (3,)
        Pure moment, N·m, in the same frame as the force.
    name : str
    frame : {'tibia', 'femur'}
    """

    force: np.ndarray = field(default_factory=lambda: np.zeros(3))
    point: np.ndarray = field(default_factory=lambda: np.zeros(3))
    moment: np.ndarray = field(default_factory=lambda: np.zeros(3))
    name: str = "none"
    frame: str = "tibia"

    def __post_init__(self):
        if self.frame not in ("tibia", "femur"):
            raise EquilibriumError(f"load '{self.name}': frame '{self.frame}'; use 'tibia' (S_t) "
                                   "or 'femur' (S_f)")

    def scaled(self, s: float) -> "Load":
        """The same load times ``s``."""
        return Load(np.asarray(self.force) * s, np.asarray(self.point),
                    np.asarray(self.moment) * s, self.name, self.frame)

    def vector(self) -> np.ndarray:
        """(10,) force, point, moment, and 1 for a load in S_f (0 in S_t)."""
        return np.r_[np.asarray(self.force, float), np.asarray(self.point, float),
                     np.asarray(self.moment, float), float(self.frame == "femur")]


def anterior_force(newton: float, point=(0.0, 0.0, 0.0)) -> Load:
    """Anterior drawer (+x of S_t; negative = posterior), N, at ``point`` (S_t, m)."""
    return Load(np.array([newton, 0.0, 0.0]), np.asarray(point, float), np.zeros(3),
                f"AP {newton:+g} N")


def internal_torque(newton_metre: float, side="right") -> Load:
    """Internal rotation torque (+s·y of S_t; negative = external), N·m."""
    return Load(np.zeros(3), np.zeros(3), np.array([0.0, side_sign(side) * newton_metre, 0.0]),
                f"IE {newton_metre:+g} N·m")


def adduction_torque(newton_metre: float, side="right") -> Load:
    """Adduction (varus) torque (+s·x of S_t, the floating axis at neutral rotation;
    negative = abduction/valgus), N·m."""
    return Load(np.zeros(3), np.zeros(3), np.array([side_sign(side) * newton_metre, 0.0, 0.0]),
                f"AA {newton_metre:+g} N·m")


@dataclass(frozen=True)
class KneeModel:
    """The kinetostatic knee (immutable; every solve takes it as its first argument).

    Attributes
    ----------
    fibres : FibreSet
    contacts : tuple[SphereContact]
    tibia_com : ndarray (3,)
        Tibial centre of mass, S_t, m.
    tibia_weight : float
        N (the dissertation: 50 N).
    side : {'right', 'left'}
    hold : {'counter_force', 'flexion_torque', 'ligament'}
        ``'ligament'``: a tension of unknown magnitude from ``counter_point`` (S_t) towards a
        femur-fixed point given per solve (e.g. the patellar ligament towards the patella).
    counter_point : ndarray (3,) or None
        Where the counter force (or ligament) acts, S_t, m (default: the centre of mass, as
        Appendix B).
    epsilon_l : float
    mechanism : TFMechanism or None
        The kinematic model the fibres and contacts come from; its passive motion is the
        continuation's starting pose.
    mechanism_start : ndarray (5,) or None
        Pose guess of the mechanism at 0° flexion.
    source : str
    """

    fibres: FibreSet
    contacts: tuple
    tibia_com: np.ndarray
    tibia_weight: float = 50.0
    side: str = "right"
    hold: str = "counter_force"
    counter_point: np.ndarray | None = None
    epsilon_l: float = EPSILON_L
    mechanism: object = None
    mechanism_start: np.ndarray | None = None
    source: str = "<arrays>"

    def __post_init__(self):
        if self.hold not in HOLDS:
            raise EquilibriumError(f"hold='{self.hold}': use one of {', '.join(HOLDS)}")
        if self.fibres.side != self.side:
            raise EquilibriumError(f"the fibres are of a {self.fibres.side} knee, the model "
                                   f"{self.side}. Fix: mirror the fibres (mirror_fibres)")

    def parameters(self, flexion: float, load: Load, weight_scale: float = 1.0,
                   gravity=GRAVITY_DOWN_SF, hold_target=(0.0, 0.0, 0.0)) -> np.ndarray:
        """The parameter vector of the CasADi functions (see :func:`_functions`).

        ``gravity``: unit direction of gravity in S_f; ``hold_target``: the femur-fixed point
        (S_f, m) a ``'ligament'`` hold pulls towards.
        """
        f, c = self.fibres, self.contacts
        cp = self.tibia_com if self.counter_point is None else self.counter_point
        return np.r_[flexion, f.origin.ravel(), f.insertion.ravel(), f.stiffness, f.rest_length,
                     np.ravel([x.femoral_centre for x in c]), np.ravel([x.tibial_centre for x in c]),
                     [x.rest_distance for x in c], [x.stiffness for x in c],
                     np.asarray(self.tibia_com, float), self.tibia_weight * weight_scale,
                     np.asarray(gravity, float), np.asarray(cp, float),
                     np.asarray(hold_target, float), load.vector()]

    @property
    def shape_key(self):
        return (len(self.fibres.names), tuple(x.kind for x in self.contacts), self.side,
                self.hold, float(self.epsilon_l))


_CACHE = {}
#: Residual-only function of each combined residual-and-Jacobian function (for line searches).
_RESIDUAL_OF = {}


def _functions(key):
    """CasADi functions of one model shape: residual, Jacobian and the structures' forces.

    Parameters p (see :meth:`KneeModel.parameters`): θ; origins (3n), insertions (3n), K (n),
    L₀ (n); contact femoral (3m) and tibial (3m) centres, rest distances (m), stiffnesses (m);
    centre of mass (3), weight (1), gravity direction in S_f (3), counter point (3), hold
    target (3); load force (3), point (3), moment (3), load frame flag (1).
    """
    if key in _CACHE:
        return _CACHE[key]
    import casadi as ca

    n, kinds, side, hold, eps_l = key
    m = len(kinds)
    z = ca.SX.sym("z", 6)
    size = 1 + 8 * n + 8 * m + 13 + 10
    p = ca.SX.sym("p", size)
    k = 0

    def take(count):
        nonlocal k
        v = p[k:k + count]
        k += count
        return v

    th = take(1)
    A = ca.reshape(take(3 * n), 3, n)
    B = ca.reshape(take(3 * n), 3, n)
    K, L0 = take(n), take(n)
    CF = ca.reshape(take(3 * m), 3, m)
    CT = ca.reshape(take(3 * m), 3, m)
    C0, CK = take(m), take(m)
    com, weight, gdir, cpt, tgt = take(3), take(1), take(3), take(3), take(3)
    fe, pe, me, in_femur = take(3), take(3), take(3), take(1)
    R, t = joint_transform_symbolic(th, z[0], z[1], z[2], z[3], z[4], side)
    F, M = ca.SX.zeros(3), ca.SX.zeros(3)
    lengths, tensions, fib_f, con_d, con_f = [], [], [], [], []
    for i in range(n):
        ins = ca.mtimes(R, B[:, i]) + t
        d = A[:, i] - ins
        L = ca.norm_2(d)
        T = fibre_force_symbolic((L - L0[i]) / L0[i], K[i], eps_l)
        f = T * d / L
        F += f
        M += ca.cross(ins, f)
        lengths.append(L)
        tensions.append(T)
        fib_f.append(f)
    for j in range(m):
        ct = ca.mtimes(R, CT[:, j]) + t
        d = CF[:, j] - ct
        D = ca.norm_2(d)
        fn = contact_force_symbolic(D, C0[j], CK[j], kinds[j])
        f = fn * d / D
        F += f
        M += ca.cross(ct, f)
        con_d.append(D)
        con_f.append(f)
    w_at = ca.mtimes(R, com) + t
    fw = weight * gdir
    F += fw
    M += ca.cross(w_at, fw)
    e_at = ca.mtimes(R, pe) + t
    fe_f = in_femur * fe + (1 - in_femur) * ca.mtimes(R, fe)
    me_f = in_femur * me + (1 - in_femur) * ca.mtimes(R, me)
    F += fe_f
    M += ca.cross(e_at, fe_f) + me_f
    if hold == "counter_force":
        c_at = ca.mtimes(R, cpt) + t
        fc = z[5] * R[:, 0]
        F += fc
        M += ca.cross(c_at, fc)
        hold_force, hold_moment = fc, ca.cross(c_at, fc)
    elif hold == "ligament":
        c_at = ca.mtimes(R, cpt) + t
        d = tgt - c_at
        fc = z[5] * d / ca.norm_2(d)
        F += fc
        M += ca.cross(c_at, fc)
        hold_force, hold_moment = fc, ca.cross(c_at, fc)
    else:
        hold_force, hold_moment = ca.SX.zeros(3), ca.vertcat(0, 0, z[5])
        M += hold_moment
    res = ca.vertcat(F, M)
    fun = ca.Function("knee_equilibrium", [z, p], [res, ca.jacobian(res, z)])
    # Generalized forces of the six coordinates (θ, β, γ, ap, si, ml) by virtual work: the
    # tibia's angular velocity ω_j = vee(∂R/∂q_j Rᵀ) and the velocity of its point at the S_f
    # origin v_j = ∂t/∂q_j − ω_j × t give Q_j = F·v_j + M·ω_j. The hold's magnitude enters Q
    # linearly; eliminating it with Q_θ = 0 leaves five equations in the pose alone, whose
    # Jacobian is minus the stiffness matrix: the damped flow ẋ = Q seeks stable equilibria.
    q = ca.vertcat(th, z[:5])
    Rq, tq = joint_transform_symbolic(q[0], q[1], q[2], q[3], q[4], q[5], side)
    cols = []
    for j in range(6):
        dR = ca.jacobian(ca.vec(Rq), q[j])
        W = ca.mtimes(ca.reshape(dR, 3, 3), Rq.T)
        w_j = ca.vertcat(W[2, 1], W[0, 2], W[1, 0])
        v_j = ca.jacobian(tq, q[j]) - ca.cross(w_j, tq)
        cols.append(ca.vertcat(v_j, w_j))
    T = ca.horzcat(*cols)
    Q = ca.mtimes(T.T, res)
    a0 = ca.substitute(Q[0], z[5], ca.SX(0))
    a1 = ca.substitute(ca.jacobian(Q[0], z[5]), z[5], ca.SX(0))
    c_star = -a0 / a1
    Qr = ca.substitute(Q[1:], z[5], c_star)
    flow = ca.Function("knee_flow", [z[:5], p], [Qr, ca.jacobian(Qr, z[:5]), c_star])
    gen = ca.Function("knee_generalized_forces", [z, p], [Q])
    res_only = ca.Function("knee_residual", [z, p], [res])
    cat = lambda xs, rows: ca.horzcat(*xs) if xs else ca.SX.zeros(rows, 0)  # noqa: E731
    report = ca.Function("knee_structures", [z, p], [
        ca.vertcat(*lengths) if n else ca.SX.zeros(0), ca.vertcat(*tensions) if n else ca.SX.zeros(0),
        cat(fib_f, 3), ca.vertcat(*con_d) if m else ca.SX.zeros(0), cat(con_f, 3),
        fw, fe_f, hold_force, hold_moment, R, t])
    jac_p = ca.Function("knee_equilibrium_dp", [z, p], [ca.jacobian(res, p)])
    _CACHE[key] = (fun, report, jac_p, size, flow, gen, res_only)
    _RESIDUAL_OF[id(fun)] = res_only
    return _CACHE[key]


_NUMERIC = {}


def _numeric(key):
    """The residual-and-Jacobian function of one model shape for numerical solving, called
    through its buffers (:mod:`kneeopt.io.casadi_buffers`; the Function itself stays in
    :func:`_functions` for the calibration NLP, which embeds it in its own graph)."""
    if key not in _NUMERIC:
        from kneeopt.io.casadi_buffers import FastFunction

        fns = _functions(key)
        fun = FastFunction(fns[0])
        _RESIDUAL_OF[id(fun)] = FastFunction(fns[6])
        _NUMERIC[key] = fun
    return _NUMERIC[key]


@dataclass(frozen=True)
class Equilibrium:
    """A solved equilibrium (SI; vectors in S_f unless named otherwise).

    Attributes
    ----------
    flexion : float
        rad.
    x : ndarray (5,)
        :data:`POSE` (rad, m).
    hold : float
        Counter force (N, along the tibial x axis), flexion torque (N·m, about S_f z) or
        ligament tension (N), as the model's ``hold``.
    residual : ndarray (6,)
        Force (N) and moment (N·m, about the S_f origin) sums at the solution.
    load : Load
    iterations : int
        Newton iterations over all continuation steps.
    steps : int
        Continuation steps taken.
    stable : bool
        Every eigenvalue of the generalized-force Jacobian (minus the stiffness, hold
        eliminated) has a negative real part: the damped knee would stay here.
    gravity : ndarray (3,)
        Direction of gravity in S_f used.
    hold_target : ndarray (3,)
        The femur-fixed point of a ``'ligament'`` hold (S_f, m).
    """

    flexion: float
    x: np.ndarray
    hold: float
    residual: np.ndarray
    load: Load
    iterations: int
    steps: int
    stable: bool = True
    gravity: np.ndarray = field(default_factory=lambda: GRAVITY_DOWN_SF.copy())
    hold_target: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def parameters(self, model: "KneeModel") -> np.ndarray:
        """The CasADi parameter vector of this equilibrium's model, flexion and loads."""
        return model.parameters(self.flexion, self.load, 1.0, self.gravity, self.hold_target)


def _scaled_norm(r):
    return float(np.linalg.norm(np.r_[r[:3], r[3:] / MOMENT_SCALE_M]))


#: Variable scales for the damped Newton step: 1 rad, 10 mm, 100 N (or N·m) of hold.
_Z_SCALE = np.array([1.0, 1.0, 0.01, 0.01, 0.01, 100.0])


def _newton(fun, z, p, tol, max_iter=60):
    """Newton's method with a backtracking line search, Levenberg–Marquardt steps as fallback.

    Works in scaled variables and residuals (moments divided by :data:`MOMENT_SCALE_M`, pose
    in rad and 10 mm). Each iteration tries the Newton step with the exact Jacobian, halving it
    until ‖r‖ falls (Armijo); where that fails or the Jacobian is singular (slack fibres,
    contacts that just touch) it takes damped steps ``(JᵀJ + μ diag(JᵀJ) + μ I) δ = −Jᵀ r``
    with μ growing until ‖r‖ falls. Returns (z, iterations, residual), or None.
    """
    w = np.r_[1.0, 1.0, 1.0, np.full(3, 1.0 / MOMENT_SCALE_M)]

    res_only = _RESIDUAL_OF.get(id(fun))

    def evaluate(zz):
        r_, J_ = (np.array(v) for v in fun(zz, p))
        return r_.ravel(), J_

    def residual(zz):
        if res_only is None:
            return evaluate(zz)[0]
        return np.array(res_only(zz, p)).ravel()

    def done(r_):
        return np.abs(r_[:3]).max() <= tol and np.abs(r_[3:]).max() <= tol

    r, J = evaluate(z)
    for it in range(max_iter):
        if done(r):
            return z, it, r
        Js, rs = (J * _Z_SCALE[None, :]) * w[:, None], r * w
        n0 = float(np.linalg.norm(rs))
        accepted = None
        try:
            d = np.linalg.solve(Js, -rs)
            ok = bool(np.all(np.isfinite(d))) and np.abs(d).max() < 1e6
        except np.linalg.LinAlgError:
            ok = False      # singular: go straight to the damped steps
        if ok:
            # At most 0.5 rad and 5 mm per step: a nearly singular Jacobian (slack fibres)
            # would otherwise throw the trial far off the joint.
            d = d / max(1.0, np.abs(d).max() / 0.5)
            alpha = 1.0
            while alpha >= 1.0 / 1024:
                zn = z + alpha * d * _Z_SCALE
                rn = residual(zn)      # the Jacobian only once a step is accepted
                if np.all(np.isfinite(rn)) and np.linalg.norm(rn * w) <= (1 - 1e-4 * alpha) * n0:
                    accepted = (zn, *evaluate(zn))
                    break
                alpha *= 0.5
        if accepted is None:
            g, H = Js.T @ rs, Js.T @ Js
            mu = 1e-3
            for _ in range(25):
                d = np.linalg.solve(H + mu * (np.diag(np.diag(H)) + np.eye(6)), -g)
                zn = z + d * _Z_SCALE
                rn = residual(zn)
                if np.all(np.isfinite(rn)) and np.linalg.norm(rn * w) < n0:
                    accepted = (zn, *evaluate(zn))
                    break
                mu *= 10
        if accepted is None:
            # No step lowers the residual: a floor of rounding errors if it is already tiny.
            return (z, it, r) if done(r / 10) or n0 < 10 * tol else None
        z, r, J = accepted
    return (z, max_iter, r) if done(r) else None


def _is_stable(flow, x, p) -> bool:
    """Stability of the equilibrium at pose x: eigenvalues of ∂Q/∂x (scaled) in the left half
    plane (the stiffness is positive definite for a conservative load)."""
    S = _Z_SCALE[:5]
    J = (S[:, None] * np.array(flow(x, p)[1])) * S[None, :]
    return bool(np.all(np.linalg.eigvals(J).real < 0))


def _relax(flow, fun, z, p, tol, max_iter=400):
    """Pseudo-transient continuation: implicit steps of the damped motion ẋ = Q(x).

    ``Q`` are the generalized forces on the five free coordinates with the hold eliminated
    (see :func:`_functions`); their Jacobian is minus the stiffness, so the damped motion
    settles in a stable equilibrium the way the dissertation's Adams model did with dampers in
    parallel with every fibre. Each step solves ``(I/Δt − S J S) δ = S Q`` in scaled
    variables (rad, 10 mm); Δt grows as ‖Q‖ falls (switched evolution relaxation), so the
    last steps are Newton steps. The result is polished on the six equilibrium equations.
    Returns (z, iterations, residual) or None.
    """
    S = _Z_SCALE[:5]
    x = np.asarray(z[:5], float).copy()

    def ev(xx):
        Q_, J_, c_ = flow(xx, p)
        return np.array(Q_).ravel() * S, (S[:, None] * np.array(J_)) * S[None, :], float(c_)

    Q, J, c = ev(x)
    nq = float(np.linalg.norm(Q))
    dt = 0.01 / max(nq, 1e-12)
    for it in range(max_iter):
        if not np.isfinite(nq):
            return None
        if nq < 1e-7:
            out = _newton(fun, np.r_[x, c], p, tol, max_iter=20)
            if out is not None:
                return out[0], it + out[1], out[2]
        for _ in range(30):
            try:
                d = np.linalg.solve(np.eye(5) / dt - J, Q)
            except np.linalg.LinAlgError:
                dt *= 0.25
                continue
            big = max(np.abs(d[:2]).max() / 0.1, np.abs(d[2:]).max() / 0.5)
            if big > 1.0 or not np.all(np.isfinite(d)):
                dt *= 0.25 / max(big, 1.0) if np.isfinite(big) else 0.25
                continue
            xn = x + d * S
            Qn, Jn, cn = ev(xn)
            nn = float(np.linalg.norm(Qn))
            if np.isfinite(nn) and nn < 4 * nq + 1e-9:
                break
            dt *= 0.25
        else:
            return None
        dt = min(dt * min(10.0, max(0.5, nq / max(nn, 1e-300))), 1e12)
        x, Q, J, c, nq = xn, Qn, Jn, cn, nn
    return None


def _solve_stable(fun, flow, z, prm, tol):
    """Newton from ``z``; if it fails, or lands on an unstable equilibrium (a saddle of the
    energy), the damped relaxation, which settles where the loaded knee would. Returns
    (z, iterations, residual) or None."""
    out = _newton(fun, z, prm, tol)
    if out is None or not _is_stable(flow, out[0][:5], prm):
        relaxed = _relax(flow, fun, z, prm, tol)
        if relaxed is not None and (out is None or _is_stable(flow, relaxed[0][:5], prm)):
            out = relaxed
    return out


def passive_pose(model: KneeModel, flexion: float) -> np.ndarray:
    """The kinematic model's passive pose at ``flexion`` (rad): (5,) :data:`POSE`."""
    from kneeopt.knee.mechanism import solve_tf

    if model.mechanism is None:
        raise EquilibriumError("the model has no kinematic mechanism to start from. Fix: give "
                               "a start pose (start=...) or build the model with its mechanism")
    th = np.linspace(0.0, flexion, max(2, int(abs(math.degrees(flexion)) // 2) + 2))
    return solve_tf(model.mechanism, th, model.mechanism_start).x[-1]


def _continue(model, flexion, z, load, lam_from_to, weight_from_to, tol, what, max_halvings=12,
              gravity=GRAVITY_DOWN_SF, hold_target=(0.0, 0.0, 0.0)):
    """Continuation of the load (and weight) fraction; returns (z, iterations, steps, r)."""
    fns = _functions(model.shape_key)
    fun, flow = _numeric(model.shape_key), fns[4]
    (l0, l1), (w0, w1) = lam_from_to, weight_from_to
    s, ds, iters, steps, r = 0.0, 1.0, 0, 0, None
    halvings = 0
    while s < 1.0 - 1e-15:
        s_try = min(1.0, s + ds)
        lam = l0 + (l1 - l0) * s_try
        w = w0 + (w1 - w0) * s_try
        prm = model.parameters(flexion, load.scaled(lam), w, gravity, hold_target)
        out = _solve_stable(fun, flow, z, prm, tol)
        if out is None:
            halvings += 1
            if halvings > max_halvings:
                raise EquilibriumError(
                    f"{what}: no equilibrium at knee flexion {math.degrees(flexion):.1f} deg "
                    f"beyond {100 * (l0 + (l1 - l0) * s):.1f} % of the load '{load.name}' (weight "
                    f"{100 * (w0 + (w1 - w0) * s):.0f} %): Newton fails even with load steps of "
                    f"{100 * ds:.2g} %. The load dislocates the knee or the model has no stable "
                    "pose here. Fix: lower the load, check the ligaments' zero-load lengths and "
                    "the contacts")
            ds *= 0.5
            continue
        z, it, r = out
        iters += it
        steps += 1
        s = s_try
        ds = min(1.0 - s, 2 * ds) if it < 6 else ds
        if ds <= 0:
            break
    return z, iters, steps, r


def weight_only(model: KneeModel, flexion, tol=1e-9, max_step_deg=5.0, gravity=GRAVITY_DOWN_SF,
                hold_target=(0.0, 0.0, 0.0)) -> list:
    """Equilibria under the tibial weight alone at each ``flexion`` (rad, any order).

    The weight is applied at full extension from the kinematic model's passive pose; the
    path is then continued in flexion (steps of at most ``max_step_deg``, halved where Newton
    fails), each pose predicted from the last one plus the passive motion's change. Applying
    the weight directly at a flexed passive pose does not work: there the fibres are slack or
    at their zero-load length, where the parabolic law has no stiffness.
    """
    from kneeopt.knee.mechanism import solve_tf

    if model.mechanism is None:
        raise EquilibriumError("weight-only poses start from the kinematic model: build the "
                               "model with its mechanism, or give solve_equilibrium a start")
    flexion = np.atleast_1d(np.asarray(flexion, float))
    targets = np.unique(np.r_[0.0, flexion])
    if targets[0] < 0:
        raise EquilibriumError(f"flexion {math.degrees(targets[0]):g} deg: the weight-only path "
                               "starts at full extension; give flexion >= 0")
    step = math.radians(max_step_deg)
    grid = [0.0]
    for a, b in zip(targets[:-1], targets[1:]):
        n = max(1, int(math.ceil((b - a) / step - 1e-9)))
        grid += list(np.linspace(a, b, n + 1)[1:])
    grid = np.array(grid)
    passive = solve_tf(model.mechanism, grid, model.mechanism_start).x
    fun = _numeric(model.shape_key)
    kw = dict(gravity=gravity, hold_target=hold_target)
    z, iters, steps, _ = _continue(model, 0.0, np.r_[passive[0], 0.0], Load(), (0.0, 0.0),
                                   (0.0, 1.0), tol, "tibial weight", **kw)
    found = {0.0: (z.copy(), iters, steps)}
    for k in range(1, grid.size):
        a, b = grid[k - 1], grid[k]
        frac, ds, z_prev = 0.0, 1.0, z
        while frac < 1.0 - 1e-12:
            f1 = min(1.0, frac + ds)
            th = a + (b - a) * f1
            xp = passive[k - 1] + (passive[k] - passive[k - 1]) * f1
            xq = passive[k - 1] + (passive[k] - passive[k - 1]) * frac
            guess = z_prev + np.r_[xp - xq, 0.0]
            prm = model.parameters(th, Load(), 1.0, gravity, hold_target)
            out = _solve_stable(fun, _functions(model.shape_key)[4], guess, prm, tol)
            if out is None:
                ds *= 0.5
                if ds < 1e-3:
                    raise EquilibriumError(
                        f"tibial weight: the weight-only path has no equilibrium beyond knee "
                        f"flexion {math.degrees(a + (b - a) * frac):.2f} deg (Newton fails even "
                        "in 0.005 deg steps). Fix: check the ligaments' zero-load lengths and "
                        "the contacts")
                continue
            z_prev, it, _ = out
            iters += it
            steps += 1
            frac = f1
        z = z_prev
        found[float(b)] = (z.copy(), iters, steps)
    out = []
    for th in flexion:
        key = min(found, key=lambda g: abs(g - th))
        zz, it, st = found[key]
        prm = model.parameters(th, Load(), 1.0, gravity, hold_target)
        r = np.array(fun(zz, prm)[0]).ravel()
        out.append(Equilibrium(float(th), zz[:5].copy(), float(zz[5]), r, Load(), it, st,
                               _is_stable(_functions(model.shape_key)[4], zz[:5], prm),
                               np.asarray(gravity, float), np.asarray(hold_target, float)))
    return out


def solve_equilibrium(model: KneeModel, flexion: float, load: Load = None, start=None,
                      tol=1e-9, what="equilibrium", gravity=GRAVITY_DOWN_SF,
                      hold_target=(0.0, 0.0, 0.0)) -> Equilibrium:
    """Equilibrium under the tibial weight and ``load`` at ``flexion`` (rad).

    Continuation: from ``start`` (a pose (5,), or an :class:`Equilibrium` under the weight
    alone at this flexion; default the kinematic model's passive pose, with the weight ramped
    from zero), the external load is ramped from zero to full, halving a step whose Newton
    iteration fails.

    Parameters
    ----------
    tol : float
        Largest force (N) and moment (N·m) residual accepted.
    what : str
        Names the test in error messages.
    gravity : array (3,)
        Unit direction of gravity in S_f (default −y, the laxity rig of Appendix B).
    hold_target : array (3,)
        For ``hold='ligament'``: the femur-fixed point (S_f, m) the hold pulls towards.

    Raises
    ------
    EquilibriumError
        No equilibrium (names the test, flexion and the load fraction reached).
    """
    load = Load() if load is None else load
    iters = steps = 0
    if isinstance(start, Equilibrium):
        if abs(start.flexion - flexion) > 1e-12:
            raise EquilibriumError(f"{what}: the start equilibrium is at {math.degrees(start.flexion):g}"
                                   f" deg, not {math.degrees(flexion):g} deg")
        z = np.r_[start.x, start.hold]
    elif start is None:
        w = weight_only(model, [flexion], tol=tol, gravity=gravity, hold_target=hold_target)[0]
        z, iters, steps = np.r_[w.x, w.hold], w.iterations, w.steps
    else:
        z, it, st, _ = _continue(model, flexion, np.r_[np.asarray(start, float), 0.0], Load(),
                                 (0.0, 0.0), (0.0, 1.0), tol, f"{what} (tibial weight)",
                                 gravity=gravity, hold_target=hold_target)
        iters, steps = it, st
    fun = _numeric(model.shape_key)
    if np.any(load.vector()[[0, 1, 2, 6, 7, 8]] != 0):
        z, it, st, r = _continue(model, flexion, z, load, (0.0, 1.0), (1.0, 1.0), tol, what,
                                 gravity=gravity, hold_target=hold_target)
        iters, steps = iters + it, steps + st
    prm = model.parameters(flexion, load, 1.0, gravity, hold_target)
    r = np.array(fun(z, prm)[0]).ravel()
    return Equilibrium(float(flexion), z[:5].copy(), float(z[5]), r, load, iters, steps,
                       _is_stable(_functions(model.shape_key)[4], z[:5], prm),
                       np.asarray(gravity, float), np.asarray(hold_target, float))


def generalized_forces(model: KneeModel, flexion: float, x, load: Load = None,
                       hold: float = 0.0, gravity=GRAVITY_DOWN_SF,
                       hold_target=(0.0, 0.0, 0.0)) -> np.ndarray:
    """Generalized forces (6,) on (knee_flexion, :data:`POSE`) at pose ``x``, by virtual work.

    Every force on the tibia (fibres, contacts, weight, ``load``, the hold of magnitude
    ``hold``): N·m for the three rotations, N for the translations. At an equilibrium with its
    solved hold all six vanish; with ``hold=0`` the first entry is minus the flexion moment the
    hold provides (and the difference of the two calls is the hold's own share).
    """
    gen = _functions(model.shape_key)[5]
    load = Load() if load is None else load
    return np.array(gen(np.r_[np.asarray(x, float), hold],
                        model.parameters(flexion, load, 1.0, gravity, hold_target))).ravel()


@dataclass(frozen=True)
class Structures:
    """Forces of every structure at an equilibrium (on the tibia, S_f; moments about the S_f
    origin).

    Attributes
    ----------
    fibre_length, fibre_tension : ndarray (n,)
        m, N.
    fibre_force : ndarray (n, 3)
    contact_distance : ndarray (m,)
        Centre distances, m.
    contact_force : ndarray (m, 3)
    weight, external, hold_force : ndarray (3,)
    hold_moment : ndarray (3,)
    R : ndarray (3, 3)
        Orientation of S_t in S_f.
    p : ndarray (3,)
        Tibial origin in S_f.
    """

    fibre_length: np.ndarray
    fibre_tension: np.ndarray
    fibre_force: np.ndarray
    contact_distance: np.ndarray
    contact_force: np.ndarray
    weight: np.ndarray
    external: np.ndarray
    hold_force: np.ndarray
    hold_moment: np.ndarray
    R: np.ndarray
    p: np.ndarray


def structures(model: KneeModel, eq: Equilibrium) -> Structures:
    """Every structure's force at ``eq``."""
    report = _functions(model.shape_key)[1]
    out = [np.array(v) for v in report(np.r_[eq.x, eq.hold], eq.parameters(model))]
    L, T, Ff, D, Fc, W, E, H, HM, R, t = out
    return Structures(L.ravel(), T.ravel(), Ff.T.reshape(-1, 3), D.ravel(), Fc.T.reshape(-1, 3),
                      W.ravel(), E.ravel(), H.ravel(), HM.ravel(), R, t.ravel())
