"""The tibiofemoral 5-5 parallel mechanism: loop closure along the flexion arc.

Five rigid links join the femur and tibia (Sancisi & Parenti-Castelli 2011; the dissertation's
Chapter 3.2.2 and Appendix B): three isometric ligament fibres (ACL, PCL, MCL) and the two
condylar contacts as sphere pairs (the lateral sphere-on-sphere pair keeps the sum of its radii
between centres, the medial ball-and-socket the difference). Link i joins ``a_i`` (S_f) to
``b_i`` (S_t) with length ``l_i``. With flexion θ given, the closure equations

    |a_i − R(θ, β, γ) b_i − p|² = l_i²,   i = 1..5   (docs/conventions.md's transform)

fix the other five coordinates x = (β, γ, ap, si, ml). They are solved by CasADi's Newton
rootfinder with the exact Jacobian, continuing along the arc from the previous pose, and the
slope dx/dθ comes from the implicit function theorem (−J_x⁻¹ J_θ), exact as well, for the
coupling the leg consumes.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType

import numpy as np

from kneeopt.errors import KneeoptError
from kneeopt.frames import joint_transform_symbolic

#: Link names in the order of the mechanism's arrays.
LINKS = ("ACL iso", "PCL iso", "MCL iso", "lateral contact", "medial contact")
#: Coordinates the closure solves for, in order.
COORDINATES = ("knee_adduction", "knee_rotation", "knee_ap", "knee_si", "knee_ml")


class MechanismError(KneeoptError):
    """The mechanism does not assemble, jumps branch or is singular at some flexion."""


@dataclass(frozen=True)
class TFMechanism:
    """Parameters of a 5-5 mechanism (SI).

    Attributes
    ----------
    a : ndarray (5, 3)
        Femoral ends of the links (fibre origins, femoral sphere centres), S_f, m.
    b : ndarray (5, 3)
        Tibial ends (fibre insertions, tibial sphere centres), S_t, m.
    length : ndarray (5,)
        Link lengths, m (fibre lengths; sum / difference of the sphere radii).
    side : {'right', 'left'}
    names : tuple[str]
    """

    a: np.ndarray
    b: np.ndarray
    length: np.ndarray
    side: str = "right"
    names: tuple = LINKS


@dataclass(frozen=True)
class TFMotion:
    """The mechanism's passive motion.

    Attributes
    ----------
    flexion : ndarray (K,)
        rad.
    x : ndarray (K, 5)
        :data:`COORDINATES` (rad, m).
    slope : ndarray (K, 5)
        dx/dθ.
    residual : ndarray (K, 5)
        |a_i − R b_i − p| − l_i after solving, m.
    """

    flexion: np.ndarray
    x: np.ndarray
    slope: np.ndarray
    residual: np.ndarray


def _functions(side):
    """CasADi functions of (x, θ, a, b, l): squared-length residuals, their Jacobians, distances."""
    import casadi as ca

    x = ca.SX.sym("x", 5)
    th = ca.SX.sym("theta")
    a = ca.SX.sym("a", 3, 5)
    b = ca.SX.sym("b", 3, 5)
    ln = ca.SX.sym("l", 5)
    R, p = joint_transform_symbolic(th, x[0], x[1], x[2], x[3], x[4], side)
    d = a - ca.mtimes(R, b) - ca.repmat(p, 1, 5)
    sq = ca.sum1(d * d).T                                   # (5,) squared distances
    g = sq - ln**2
    dist = ca.sqrt(sq)
    res = ca.Function("closure", [x, th, a, b, ln], [g])
    jac = ca.Function("closure_jac", [x, th, a, b, ln], [ca.jacobian(g, x), ca.jacobian(g, th)])
    dst = ca.Function("distance", [x, th, a, b], [dist])
    return res, jac, dst


def solve_tf(mech: TFMechanism, flexion, x0=None, tol=1e-12, max_step=(0.1, 0.1, 0.005, 0.005,
                                                                        0.005)) -> TFMotion:
    """Trace the mechanism along ``flexion`` (rad, increasing or decreasing), by continuation.

    Parameters
    ----------
    mech : TFMechanism
    flexion : array (K,)
    x0 : array (5,), optional
        Starting guess at the first angle (default: no rotation, the tibial origin 20 mm
        below the femoral one).
    tol : float
        Closure tolerance on every link length, m.
    max_step : (5,)
        Largest change of each coordinate between consecutive angles (rad, m) before the
        step is called a branch jump.

    Raises
    ------
    MechanismError
        No assembly at an angle (names it and the link whose length cannot be met), a branch
        jump, or a singular closure Jacobian.
    """
    import casadi as ca

    res, jac, dst = _functions(mech.side)
    A, B, L = ca.DM(mech.a.T), ca.DM(mech.b.T), ca.DM(mech.length)
    xs, th = ca.SX.sym("x", 5), ca.SX.sym("theta")
    rf = ca.rootfinder("tf_closure", "newton",
                       ca.Function("g", [xs, th], [res(xs, th, A, B, L)]),
                       {"abstol": 1e-16, "abstolStep": 1e-16, "max_iter": 60,
                        "error_on_fail": False})
    flexion = np.atleast_1d(np.asarray(flexion, float))
    x = np.array([0.0, 0.0, 0.0, -0.02, 0.0]) if x0 is None else np.asarray(x0, float)
    X, S, E = (np.zeros((flexion.size, 5)) for _ in range(3))
    for k, t in enumerate(flexion):
        guess = x if k < 2 else X[k - 1] + (X[k - 1] - X[k - 2])  # extrapolate along the arc
        xk = np.array(rf(ca.DM(guess), t)).ravel()
        d = np.array(dst(xk, t, A, B)).ravel()
        err = d - mech.length
        _check_assembly(mech, t, d, rf.stats()["success"] and np.abs(err).max() <= tol)
        Jx, Jt = (np.array(m) for m in jac(xk, t, A, B, L))
        _check_regular(Jx, t)
        if k > 0:
            _check_branch(X[k - 1], xk, flexion[k - 1], t, np.asarray(max_step))
        X[k], S[k], E[k] = xk, -np.linalg.solve(Jx, Jt).ravel(), err
        x = xk
    return TFMotion(flexion, X, S, E)


def _check_assembly(mech: TFMechanism, t, d, assembled: bool):
    """MechanismError unless the mechanism ``assembled`` at flexion ``t`` (rad), naming the
    link whose length (m) the closest pose's distances ``d`` (m) miss most."""
    if assembled:
        return
    err = d - mech.length
    i = int(np.argmax(np.abs(err)))
    raise MechanismError(
        f"the mechanism does not assemble at knee flexion {math.degrees(t):.2f} deg: link "
        f"'{mech.names[i]}' of length {mech.length[i] * 1e3:.3f} mm cannot be met (closest "
        f"{d[i] * 1e3:.3f} mm). Fix: check the link's attachments and length, or stop the "
        "flexion range before this angle")


def _check_regular(Jx, t):
    """MechanismError if the closure Jacobian ``Jx`` (5, 5) is singular at flexion ``t``."""
    cond = np.linalg.cond(Jx)
    if not np.isfinite(cond) or cond > 1e12:
        raise MechanismError(f"the closure Jacobian is singular at knee flexion "
                             f"{math.degrees(t):.2f} deg (condition number {cond:.2e}): the "
                             "mechanism is at a singular pose. Fix: move the links apart")


def _check_branch(x_prev, x, t_prev, t, max_step):
    """MechanismError if a coordinate changed by more than ``max_step`` (5,) (rad, m)
    between consecutive poses ``x_prev`` and ``x`` (flexion ``t_prev``, ``t``, rad)."""
    if not np.any(np.abs(x - x_prev) > max_step):
        return
    j = int(np.argmax(np.abs(x - x_prev) / max_step))
    raise MechanismError(
        f"branch jump between knee flexion {math.degrees(t_prev):.2f} and "
        f"{math.degrees(t):.2f} deg: {COORDINATES[j]} changes by {x[j] - x_prev[j]:.4g}. "
        "Fix: use smaller flexion steps or check the mechanism")


def mechanism_from_dict(d: dict, side=None) -> TFMechanism:
    """Build from ``{"links": {name: {"a_mm", "b_mm", "length_mm"}}, "side"}`` (file units mm)."""
    names = tuple(d["links"])
    a = np.array([d["links"][n]["a_mm"] for n in names], float) * 1e-3
    b = np.array([d["links"][n]["b_mm"] for n in names], float) * 1e-3
    ln = np.array([d["links"][n]["length_mm"] for n in names], float) * 1e-3
    return TFMechanism(a, b, ln, side or d.get("side", "right"), names)


_FIX = "see data/mechanism_reference.json"
_PF_VECTORS = ("n1", "q1_mm", "n2", "q2_mm", "c1_mm", "d1_mm")


def _mechanism_document(path) -> dict:
    """The JSON object of a mechanism file, read strictly (UTF-8, no NaN/Infinity)."""
    from kneeopt.errors import JSONFileError
    from kneeopt.io.json_files import expect_object, read_json

    try:
        d = read_json(path, "mechanism JSON", "data/mechanism_reference.json")
    except JSONFileError as e:
        raise MechanismError(str(e)) from None
    return expect_object(d, f"{path}: (document)", MechanismError, _FIX)


def _check_links(d, path):
    """``links``: an object of links, each with ``a_mm``, ``b_mm`` (3 numbers) and a positive
    ``length_mm``; errors name the key path (``links.ACL iso.a_mm``)."""
    from kneeopt.io.json_files import expect_number, expect_object, expect_vector

    links = expect_object(d.get("links"), f"{path}: links", MechanismError,
                          "give 'links' with 'a_mm', 'b_mm', 'length_mm' for each of the five "
                          "links")
    for name, link in links.items():
        where = f"{path}: links.{name}"
        expect_object(link, where, MechanismError, _FIX)
        for key in ("a_mm", "b_mm"):
            expect_vector(link.get(key), 3, f"{where}.{key}", MechanismError,
                          "three numbers, mm")
        expect_number(link.get("length_mm"), f"{where}.length_mm", MechanismError,
                      "a positive length, mm", lo=0.0, lo_open=True)


def read_mechanism(path) -> tuple:
    """Read a mechanism JSON (see data/mechanism_reference.json): (TFMechanism, start pose).

    Raises
    ------
    MechanismError
        A malformed file (not UTF-8, invalid JSON, ``NaN``/``Infinity``), a value of the wrong
        type at a key path (``links.ACL iso.a_mm``), or not five links.
    """
    from kneeopt.io.json_files import expect_vector

    path = Path(path)
    d = _mechanism_document(path)
    _check_links(d, path)
    if d.get("side", "right") not in ("right", "left"):
        raise MechanismError(f"{path}: side: must be 'right' or 'left', got {d.get('side')!r}")
    mech = mechanism_from_dict(d)
    if mech.a.shape != (5, 3) or mech.b.shape != (5, 3) or mech.length.shape != (5,):
        raise MechanismError(f"{path}: a 5-5 mechanism needs five links, got {len(mech.names)}")
    start = expect_vector(d.get("start", [0.0, 0.0, 0.0, -0.02, 0.0]), 5, f"{path}: start",
                          MechanismError, "knee_adduction, knee_rotation (rad), knee_ap, "
                          "knee_si, knee_ml (m)")
    return mech, np.asarray(start, float)


def tf_coupling(motion: TFMotion, patella, source="mechanism"):
    """A leg coupling: the mechanism's tibiofemoral motion and ``patella``'s patellar columns
    (a Coupling evaluated at the same flexion; the patellofemoral mechanism will replace it)."""
    from kneeopt.coordinates import DEPENDENT
    from kneeopt.leg.coupling import Coupling

    pq = patella.q(motion.flexion)
    cols = {n: motion.x[:, i] for i, n in enumerate(COORDINATES)}
    for i, n in enumerate(patella.names):
        if n.startswith("patella_"):
            cols[n] = pq[:, i]
    return Coupling(DEPENDENT, motion.flexion, np.column_stack([cols[n] for n in DEPENDENT]),
                    "error", source)


def _error_scales(target, names):
    """Each coordinate's range in the target (the dissertation's normalisation), but at least
    1° or 1 mm, so a coordinate the target holds constant still counts."""
    floor = np.array([1e-3 if n.endswith(("_ap", "_si", "_ml")) else math.radians(1.0)
                      for n in names])
    return np.maximum(np.ptp(np.asarray(target, float), axis=0), floor)


@dataclass(frozen=True)
class FitResult:
    """Result of :func:`fit_tf`.

    Attributes
    ----------
    mechanism : TFMechanism
        Fitted parameters.
    motion : TFMotion
        The fitted mechanism traced on the target's flexion samples.
    rms : dict
        RMS error per coordinate against the target (rad or m).
    status : str
        Ipopt's return status.
    iterations : int
    seconds : float
    """

    mechanism: TFMechanism
    motion: TFMotion
    rms: dict
    status: str
    iterations: int
    seconds: float


def fit_tf(start: TFMechanism, flexion, target, x0=None, r_lig=2.5e-3, r_contact=2.0e-3,
           tol=1e-12) -> FitResult:
    """Fit the mechanism's attachments and lengths to a passive motion, as one NLP.

    Simultaneous approach (all poses are decision variables and the closure equations are
    equality constraints; exact derivatives from CasADi; Ipopt), with the dissertation's
    bounds: fibre attachments within ``r_lig`` of their starting points, sphere centres within
    ``r_contact``, link lengths within twice those of their starting lengths. The objective
    is the squared error of the five coordinates, each divided by its range in the target.

    Parameters
    ----------
    start : TFMechanism
        Starting parameters (and the centres of the bounds).
    flexion : array (K,)
        Flexion samples, rad.
    target : array (K, 5)
        :data:`COORDINATES` to fit (rad, m).
    x0 : array (5,), optional
        Start pose for tracing ``start`` (one of the NLP's two initial pose sets).

    Raises
    ------
    MechanismError
        Ipopt did not converge, or the fitted mechanism does not assemble along the samples.
    """
    import time

    flexion = np.asarray(flexion, float)
    target = np.asarray(target, float)
    t0 = time.perf_counter()
    inits = _pose_starts(start, flexion, target, x0)
    is_fibre = np.array(["contact" not in n for n in start.names])
    nlp = _tf_fit_nlp(start, flexion, target, np.where(is_fibre, r_lig, r_contact))
    best, statuses, iters = None, [], 0
    for X_init in inits:
        v, stats = nlp.solve(X_init)
        statuses.append(stats["return_status"])
        iters += int(stats["iter_count"])
        if not stats["success"]:
            continue
        fit = _traced_fit(nlp, v, start, flexion, target, tol)
        if fit is not None and (best is None or fit[0] < best[0]):
            best = (*fit, stats["return_status"])
    if best is None:
        raise MechanismError(f"the mechanism fit did not converge to a mechanism that assembles "
                             f"along the samples (Ipopt: {statuses}). Fix: start from parameters "
                             "closer to the motion, or widen the bounds")
    _, fitted, motion, status = best
    err = motion.x - target
    rms = {c: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, c in enumerate(COORDINATES)}
    return FitResult(fitted, motion, rms, status, iters, time.perf_counter() - t0)


#: Millimetres per metre. :func:`fit_tf`'s decision variables (positions, lengths,
#: translations) are in millimetres: Ipopt behaves far better on O(1) numbers than on metres,
#: whose squares sit near 1e-4.
_MM = 1e3


def _pose_starts(start: TFMechanism, flexion, target, x0) -> list:
    """Starts for the fit's poses (the problem is not convex): the target itself, and the
    start mechanism's own motion when it assembles (traced from ``x0``, default the target's
    first pose). Each (K, 5), :data:`COORDINATES` (rad, m)."""
    inits = [target]
    try:
        inits.append(solve_tf(start, flexion, target[0] if x0 is None else x0).x)
    except MechanismError:
        pass
    return inits


def _per_coordinate(rotation: float, translation: float) -> np.ndarray:
    """(5,): ``rotation`` for each rotation of :data:`COORDINATES`, ``translation`` for each
    translation."""
    return np.array([translation if c.endswith(("_ap", "_si", "_ml")) else rotation
                     for c in COORDINATES])


def _blocks(**sizes) -> dict:
    """Slices of a vector made of consecutive blocks of the given sizes, by block name."""
    out, end = {}, 0
    for name, n in sizes.items():
        out[name] = slice(end, end + n)
        end += n
    return out


@dataclass(frozen=True, eq=False)
class _TFFitNLP:
    """:func:`fit_tf`'s NLP, built once by :func:`_tf_fit_nlp` and solved from each start.

    The decision vector (mm, :data:`_MM`) is made of the ``blocks`` ``a`` and ``b`` (the
    femoral and tibial ends, (3, 5) column by column), ``length`` (5,) and ``poses`` (the K
    poses, (5, K) column by column, each coordinate scaled by ``pose_scale``).

    Attributes
    ----------
    solver : casadi.Function
        Ipopt on the NLP.
    blocks : dict
        Name -> slice of the decision vector.
    w0 : ndarray
        The start mechanism's ``a``, ``b`` and ``length`` blocks, mm.
    lbx, ubx, lbg, ubg : ndarray
        Bounds of the variables and of the constraints (closure, attachments, steps).
    pose_scale : ndarray (5,)
        Decision-variable units per SI unit of each coordinate (1 per rad, 1000 per m).
    rng : ndarray (5,)
        Each coordinate's error scale (rad, m), as in the objective.
    """

    solver: object
    blocks: dict
    w0: np.ndarray
    lbx: np.ndarray
    ubx: np.ndarray
    lbg: np.ndarray
    ubg: np.ndarray
    pose_scale: np.ndarray
    rng: np.ndarray

    def solve(self, X_init):
        """Ipopt from the start mechanism and the poses ``X_init`` (K, 5) (rad, m); returns
        the solution vector (mm) and the solver's stats."""
        sol = self.solver(x0=np.r_[self.w0, (X_init * self.pose_scale).ravel()],
                          lbx=self.lbx, ubx=self.ubx, lbg=self.lbg, ubg=self.ubg)
        return np.array(sol["x"]).ravel(), self.solver.stats()

    def mechanism(self, v, start: TFMechanism) -> TFMechanism:
        """The mechanism of solution vector ``v``, SI (``start``'s side and link names)."""
        b = self.blocks
        return TFMechanism(v[b["a"]].reshape(-1, 3) / _MM, v[b["b"]].reshape(-1, 3) / _MM,
                           v[b["length"]] / _MM, start.side, start.names)

    def first_pose(self, v) -> np.ndarray:
        """The first sample's pose (5,) of solution vector ``v``, :data:`COORDINATES` (rad, m)."""
        return v[self.blocks["poses"]].reshape(-1, self.pose_scale.size)[0] / self.pose_scale


def _tf_fit_nlp(start: TFMechanism, flexion, target, rad) -> _TFFitNLP:
    """Build :func:`fit_tf`'s NLP: closure at every sample (equalities, mm²), the ends within
    ``rad`` of their starting points, the lengths within ``2 rad`` of theirs, and consecutive
    poses within :func:`_largest_steps`; objective the range-scaled squared pose error.

    Parameters
    ----------
    start : TFMechanism
    flexion : ndarray (K,)
        rad.
    target : ndarray (K, 5)
        :data:`COORDINATES`, rad and m.
    rad : ndarray (5,)
        Bound radius of each link's ends, m.
    """
    import casadi as ca

    K, mm = flexion.size, _MM
    sx = _per_coordinate(1.0, mm)                                # pose scaling, per coordinate
    a_s, b_s = ca.SX.sym("a", 3, len(LINKS)), ca.SX.sym("b", 3, len(LINKS))
    l_s, X_s = ca.SX.sym("l", len(LINKS)), ca.SX.sym("X", len(COORDINATES), K)
    a, b, ln = a_s / mm, b_s / mm, l_s / mm
    X = X_s / ca.repmat(ca.DM(sx), 1, K)
    rng = _error_scales(target, COORDINATES)
    res, _, _ = _functions(start.side)
    g = [res(X[:, k], flexion[k], a, b, ln) * mm**2 for k in range(K)]
    f = ca.sumsqr((X - ca.DM(target.T)) / ca.DM(rng))
    A0, B0, L0 = start.a.T * mm, start.b.T * mm, start.length * mm
    ineq = _within_radius(a_s, b_s, A0, B0, rad)
    steps = np.tile(_largest_steps(target) * sx, K - 1)
    cont = [X_s[:, k + 1] - X_s[:, k] for k in range(K - 1)]
    w = ca.vertcat(ca.vec(a_s), ca.vec(b_s), l_s, ca.vec(X_s))
    nlp = {"x": w, "f": f, "g": ca.vertcat(*g, *ineq, *cont)}
    solver = ca.nlpsol("tf_fit", "ipopt", nlp, {"ipopt.print_level": 0, "print_time": False,
                                                "ipopt.sb": "yes", "ipopt.tol": 1e-10,
                                                "ipopt.constr_viol_tol": 1e-9})
    blocks = _blocks(a=a_s.numel(), b=b_s.numel(), length=l_s.numel(), poses=X_s.numel())
    lbx, ubx = _variable_bounds(blocks, L0, rad)
    n_eq, n_ineq = sum(gk.numel() for gk in g), len(ineq)
    lbg = np.r_[np.zeros(n_eq), np.full(n_ineq, -np.inf), -steps]
    ubg = np.r_[np.zeros(n_eq + n_ineq), steps]
    w0 = np.r_[A0.ravel(order="F"), B0.ravel(order="F"), L0]
    return _TFFitNLP(solver, blocks, w0, lbx, ubx, lbg, ubg, sx, rng)


def _within_radius(a_s, b_s, A0, B0, rad) -> list:
    """Inequalities (≤ 0, mm²): each link's ends ``a_s``, ``b_s`` (3, 5), mm, within ``rad``
    (5,), m, of their starting points ``A0``, ``B0`` (3, 5), mm."""
    import casadi as ca

    ineq = []
    for i in range(len(rad)):
        ineq += [ca.sumsqr(a_s[:, i] - A0[:, i]) - (rad[i] * _MM) ** 2,
                 ca.sumsqr(b_s[:, i] - B0[:, i]) - (rad[i] * _MM) ** 2]
    return ineq


def _largest_steps(target) -> np.ndarray:
    """Largest change (5,) of each coordinate between consecutive poses (rad, m): the target's
    largest step times 3, at least 5° / 5 mm, so that all samples lie on one assembly branch,
    not on several."""
    return np.maximum(3 * np.abs(np.diff(target, axis=0)).max(axis=0),
                      _per_coordinate(math.radians(5), 5e-3))


def _variable_bounds(blocks: dict, L0, rad):
    """(lbx, ubx): the lengths ``L0`` (5,), mm, within twice ``rad`` (5,), m; every other
    variable free (the ends are bounded by :func:`_within_radius`)."""
    n = max(s.stop for s in blocks.values())
    lbx, ubx = np.full(n, -np.inf), np.full(n, np.inf)
    lbx[blocks["length"]] = L0 - 2 * rad * _MM
    ubx[blocks["length"]] = L0 + 2 * rad * _MM
    return lbx, ubx


def _traced_fit(nlp: _TFFitNLP, v, start: TFMechanism, flexion, target, tol):
    """The mechanism of solution ``v`` traced along ``flexion`` from its first pose:
    (objective, TFMechanism, TFMotion), or None where the poses do not trace into one
    continuous motion."""
    fitted = nlp.mechanism(v, start)
    try:
        motion = solve_tf(fitted, flexion, nlp.first_pose(v), tol=tol)
    except MechanismError:
        return None
    return float(np.sum(((motion.x - target) / nlp.rng) ** 2)), fitted, motion


@dataclass(frozen=True)
class PFMechanism:
    """The patellofemoral zero-DoF mechanism (the dissertation's ``closure_patella``).

    A hinge joins patella and femur: the axis through ``q1`` along ``n1`` in S_f, matched by
    the axis through ``q2`` along ``n2`` in S_p, the patellar point ``q2`` held at ``lam``
    along the femoral axis; the isometric patellar ligament of length ``length`` joins ``c1``
    (tibia, S_t) to ``d1`` (patella, S_p). With the tibia's pose given, six closure equations
    fix the patella's six coordinates. All vectors (3,) in m; ``n1``, ``n2`` unit.
    """

    n1: np.ndarray
    q1: np.ndarray
    n2: np.ndarray
    q2: np.ndarray
    c1: np.ndarray
    d1: np.ndarray
    length: float
    lam: float
    side: str = "right"


#: Patellar coordinates the PF closure solves for, in order.
PF_COORDINATES = ("patella_flexion", "patella_adduction", "patella_rotation", "patella_ap",
                  "patella_si", "patella_ml")
#: The PF mechanism as one parameter vector (the closure functions' ``P``, and the first part
#: of :func:`fit_pf`'s decision vector): :class:`PFMechanism` field -> slice.
_PF_BLOCKS = MappingProxyType(_blocks(n1=3, q1=3, n2=3, q2=3, c1=3, d1=3, length=1,
                                        lam=1))
#: The fields that are lengths (scaled to mm in :func:`fit_pf`); ``n1``, ``n2`` are unit axes.
_PF_LENGTHS = ("q1", "q2", "c1", "d1", "length", "lam")


def _pf_scales(length_scale: float) -> np.ndarray:
    """(20,): ``length_scale`` on each length entry of a :data:`_PF_BLOCKS` vector, 1 on the
    axes."""
    out = np.ones(_PF_BLOCKS["lam"].stop)
    for name in _PF_LENGTHS:
        out[_PF_BLOCKS[name]] = length_scale
    return out


def _pf_vector(pf: PFMechanism, length_scale: float = 1.0) -> np.ndarray:
    """``pf`` as a :data:`_PF_BLOCKS` vector (20,), lengths multiplied by ``length_scale``."""
    v = np.concatenate([np.atleast_1d(np.asarray(getattr(pf, n), float)) for n in _PF_BLOCKS])
    return v * _pf_scales(length_scale)


def _pf_from_vector(v, side: str, length_scale: float = 1.0) -> PFMechanism:
    """The :class:`PFMechanism` of a :data:`_PF_BLOCKS` vector whose lengths are in units of
    ``1 / length_scale`` m (SI for 1)."""
    w = np.asarray(v, float)[:_PF_BLOCKS["lam"].stop] / _pf_scales(length_scale)
    fields = {n: (float(w[sl][0]) if sl.stop - sl.start == 1 else w[sl])
              for n, sl in _PF_BLOCKS.items()}
    return PFMechanism(**fields, side=side)


def _pf_functions(side):
    import casadi as ca

    y = ca.SX.sym("y", 6)
    th = ca.SX.sym("theta")
    xt = ca.SX.sym("xt", 5)
    P = ca.SX.sym("P", _PF_BLOCKS["lam"].stop)                 # the mechanism, _PF_BLOCKS
    n1, q1, n2, q2, c1, d1, length, lam = (P[sl] for sl in _PF_BLOCKS.values())
    Rt, pt = joint_transform_symbolic(th, xt[0], xt[1], xt[2], xt[3], xt[4], side)
    Rp, pp = joint_transform_symbolic(y[0], y[1], y[2], y[3], y[4], y[5], side)
    lig = ca.mtimes(Rp, d1) + pp - (ca.mtimes(Rt, c1) + pt)
    axis = ca.mtimes(Rp, n2) - n1
    hinge = ca.mtimes(Rp, q2) + pp - (lam * n1 + q1)
    # Two components of the axis match suffice (unit axes): the third is dependent.
    g = ca.vertcat(ca.sumsqr(lig) - length**2, axis[0], axis[1], hinge)
    res = ca.Function("pf", [y, th, xt, P], [g])
    jac = ca.Function("pf_jac", [y, th, xt, P], [ca.jacobian(g, y), ca.jacobian(g, th),
                                                 ca.jacobian(g, xt)])
    return res, jac, ca.Function("pf_lig", [y, th, xt, P], [ca.norm_2(lig)])


def solve_pf(pf: PFMechanism, tf_motion: TFMotion, y0=None, tol=1e-12):
    """Patellar coordinates along a tibiofemoral motion: (K, 6) poses and (K, 6) d/dθ.

    The slope combines the closure's dependence on flexion directly and through the tibia's
    coordinates (their slopes from ``tf_motion``). Raises MechanismError where it cannot close.
    """
    import casadi as ca

    res, jac, lig = _pf_functions(pf.side)
    P = ca.DM(_pf_vector(pf))
    ys, th, xt = ca.SX.sym("y", 6), ca.SX.sym("theta"), ca.SX.sym("xt", 5)
    rf = ca.rootfinder("pf_closure", "newton", ca.Function("g", [ys, ca.vertcat(th, xt)],
                                                           [res(ys, th, xt, P)]),
                       {"abstol": 1e-16, "abstolStep": 1e-16, "max_iter": 60,
                        "error_on_fail": False})
    y = np.zeros(6) if y0 is None else np.asarray(y0, float)
    K = tf_motion.flexion.size
    Y, S = np.zeros((K, 6)), np.zeros((K, 6))
    for k, (t, xk) in enumerate(zip(tf_motion.flexion, tf_motion.x)):
        guess = y if k < 2 else Y[k - 1] + (Y[k - 1] - Y[k - 2])
        yk = np.array(rf(ca.DM(guess), ca.DM(np.r_[t, xk]))).ravel()
        r = np.array(res(yk, t, xk, P)).ravel()
        err = float(np.array(lig(yk, t, xk, P)).ravel()[0]) - pf.length
        if not rf.stats()["success"] or abs(err) > tol or np.abs(r[1:]).max() > tol:
            raise MechanismError(
                f"the patellofemoral mechanism does not assemble at knee flexion "
                f"{math.degrees(t):.2f} deg (patellar ligament off by {err * 1e3:.4f} mm). Fix: "
                "check the ligament attachments and length or the hinge axis")
        Jy, Jt, Jx = (np.array(m) for m in jac(yk, t, xk, P))
        S[k] = -np.linalg.solve(Jy, Jt.ravel() + Jx @ tf_motion.slope[k])
        Y[k] = yk
        y = yk
    return Y, S


def pf_from_dict(d: dict, side="right") -> PFMechanism:
    """Build from ``{"n1", "q1_mm", "n2", "q2_mm", "c1_mm", "d1_mm", "length_mm", "lambda_mm"}``."""
    mm = 1e-3
    return PFMechanism(np.asarray(d["n1"], float), np.asarray(d["q1_mm"], float) * mm,
                       np.asarray(d["n2"], float), np.asarray(d["q2_mm"], float) * mm,
                       np.asarray(d["c1_mm"], float) * mm, np.asarray(d["d1_mm"], float) * mm,
                       float(d["length_mm"]) * mm, float(d["lambda_mm"]) * mm, side)


def fit_pf(start: PFMechanism, tf_motion: TFMotion, target, y0=None, r_axis=5e-3,
           max_tilt=math.pi / 10, r_lig=3e-3):
    """Fit the patellofemoral mechanism to a patellar motion, as one NLP (Ipopt).

    As :func:`fit_tf`: the six patellar coordinates at every sample of ``tf_motion`` are
    variables and the closure equations constraints. The dissertation's bounds: each axis
    within ``max_tilt`` of its starting direction and ``r_axis`` of its starting position,
    the ligament attachments within ``r_lig``. ``target`` (K, 6) is :data:`PF_COORDINATES`.

    Returns
    -------
    (PFMechanism, Y (K, 6), rms dict, ipopt status)
    """
    target = np.asarray(target, float)
    solver, lbg, ubg, sy = _pf_fit_nlp(start, tf_motion, target, r_axis, max_tilt, r_lig)
    try:
        Y0 = solve_pf(start, tf_motion, target[0] if y0 is None else y0)[0]
    except MechanismError:
        Y0 = target
    sol = solver(x0=np.r_[_pf_vector(start, _MM), (Y0 * sy).ravel()], lbg=lbg, ubg=ubg)
    st = solver.stats()
    if not st["success"]:
        raise MechanismError(f"the patellofemoral fit did not converge ({st['return_status']})")
    v = np.array(sol["x"]).ravel()
    pf = _pf_from_vector(v, start.side, _MM)
    n = _PF_BLOCKS["lam"].stop
    Yf = solve_pf(pf, tf_motion, v[n:n + len(PF_COORDINATES)] / sy)[0]
    err = Yf - target
    rms = {c: float(np.sqrt(np.mean(err[:, j] ** 2))) for j, c in enumerate(PF_COORDINATES)}
    return pf, Yf, rms, st["return_status"]


def _pf_fit_nlp(start: PFMechanism, tf_motion: TFMotion, target, r_axis, max_tilt, r_lig):
    """:func:`fit_pf`'s NLP: (Ipopt solver, lbg, ubg, pose scale (6,)).

    Decision vector: the mechanism as a :data:`_PF_BLOCKS` vector with its lengths in mm,
    then the K patellar poses (6, K) column by column (rad, mm). Constraints: the closure at
    every sample (scaled to mm² and mm), unit axes, the axes' points in their z = 0 planes
    (equalities); then the axis tilts, the points' and attachments' radii and a positive
    ligament length (≥ 0).
    """
    import casadi as ca

    K, mm = tf_motion.flexion.size, _MM
    res, _, _ = _pf_functions(start.side)
    sy = np.array([1.0, 1.0, 1.0, mm, mm, mm])
    W = ca.SX.sym("w", _PF_BLOCKS["lam"].stop)                 # the mechanism, lengths in mm
    Y_s = ca.SX.sym("Y", len(PF_COORDINATES), K)
    P = W / ca.DM(_pf_scales(mm))
    Y = Y_s / ca.repmat(ca.DM(sy), 1, K)
    scale_g = ca.DM([mm**2, 1, 1, mm, mm, mm])
    g = [res(Y[:, k], tf_motion.flexion[k], tf_motion.x[k], P) * scale_g for k in range(K)]
    f = ca.sumsqr((Y - ca.DM(target.T)) / ca.DM(_error_scales(target, PF_COORDINATES)))
    w = {n: W[sl] for n, sl in _PF_BLOCKS.items()}
    cons = [ca.sumsqr(w["n1"]) - 1, ca.sumsqr(w["n2"]) - 1, w["q1"][2], w["q2"][2]]
    ineq = _pf_fit_bounds(start, w, r_axis, max_tilt, r_lig)
    solver = ca.nlpsol("pf_fit", "ipopt", {"x": ca.vertcat(W, ca.vec(Y_s)), "f": f,
                                           "g": ca.vertcat(*g, *cons, *ineq)},
                       {"ipopt.print_level": 0, "print_time": False, "ipopt.sb": "yes",
                        "ipopt.tol": 1e-10, "ipopt.constr_viol_tol": 1e-9})
    n_eq = 6 * K + len(cons)
    lbg = np.r_[np.zeros(n_eq), np.zeros(len(ineq))]
    ubg = np.r_[np.zeros(n_eq), np.full(len(ineq), np.inf)]
    return solver, lbg, ubg, sy


def _pf_fit_bounds(start: PFMechanism, w: dict, r_axis, max_tilt, r_lig) -> list:
    """The dissertation's bounds as expressions ≥ 0, on the blocks ``w`` (mm) of
    :func:`_pf_fit_nlp`: each axis within ``max_tilt`` of its starting direction, its point
    within ``r_axis`` and the ligament attachments within ``r_lig`` of theirs (m), and the
    ligament length positive (the closure holds only its square)."""
    import casadi as ca

    mm = _MM
    ra, rl = (r_axis * mm) ** 2, (r_lig * mm) ** 2
    near = [ra - ca.sumsqr(w[n] - ca.DM(getattr(start, n) * mm)) for n in ("q1", "q2")]
    near += [rl - ca.sumsqr(w[n] - ca.DM(getattr(start, n) * mm)) for n in ("c1", "d1")]
    tilt = [ca.dot(w[n], ca.DM(getattr(start, n))) - math.cos(max_tilt) for n in ("n1", "n2")]
    return tilt + near + [w["length"]]


def read_pf(path):
    """The patellofemoral mechanism of a mechanism JSON: (PFMechanism, start pose) or None.

    Raises :class:`MechanismError` for a malformed file or section, naming the key path
    (``patellofemoral.q1_mm``)."""
    from kneeopt.io.json_files import expect_number, expect_object, expect_vector

    path = Path(path)
    d = _mechanism_document(path)
    if "patellofemoral" not in d:
        return None
    where = f"{path}: patellofemoral"
    pf = expect_object(d["patellofemoral"], where, MechanismError, _FIX)
    for key in _PF_VECTORS:
        expect_vector(pf.get(key), 3, f"{where}.{key}", MechanismError, "three numbers")
    for key in ("length_mm", "lambda_mm"):
        expect_number(pf.get(key), f"{where}.{key}", MechanismError, "a number, mm")
    start = expect_vector(pf.get("start", [0.0] * 6), 6, f"{where}.start", MechanismError,
                          "six numbers")
    return pf_from_dict(pf, d.get("side", "right")), np.asarray(start, float)


def pf_coupling(tf_motion: TFMotion, pf: PFMechanism, y0, source="mechanism"):
    """The leg coupling of both mechanisms: tibiofemoral and patellofemoral coordinates.

    ``y0`` is the patella's pose at the PF mechanism's own first flexion; it is carried to
    ``tf_motion``'s first angle by solving from it.
    """
    from kneeopt.coordinates import DEPENDENT
    from kneeopt.leg.coupling import Coupling

    Y = solve_pf(pf, tf_motion, y0)[0]
    cols = {n: tf_motion.x[:, i] for i, n in enumerate(COORDINATES)}
    cols.update({n: Y[:, i] for i, n in enumerate(PF_COORDINATES)})
    return Coupling(DEPENDENT, tf_motion.flexion,
                    np.column_stack([cols[n] for n in DEPENDENT]), "error", source)
