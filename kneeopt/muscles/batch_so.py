"""Static optimisation of every frame at once: a closed form where no bound is active, an
active-set refinement where one is, proxsuite where that does not settle.

Each frame's problem (:mod:`kneeopt.muscles.static_optimization`) is

    minimise zᵀz   subject to   W z = b,   lower ≤ z ≤ upper,

with ``z = [a; x]`` the activations and reserve controls and ``W = [A, diag(R)]`` (no reserve
columns without reserves). Three stages, all vectorised over frames:

1. **Closed form** (minimum-norm solution). Without active bounds the solution is
   ``z = Wᵀ λ`` with ``(W Wᵀ) λ = b`` (a C×C system per frame, C the driven coordinates;
   ``W Wᵀ = A Aᵀ + diag(R²)``), and the multipliers are ``y = −2λ``, ``ν = 0``. If every
   activation lies within its bounds this is the frame's exact KKT point.
2. **Active-set refinement** on the frames where the closed form leaves a bound (on the
   bundled squat every frame of the ``full`` model: its antagonists would pull with negative
   activation; about a quarter of the ``quad`` model's): a semismooth Newton method on the
   dual, i.e. the primal-dual active-set method (Hintermüller, Ito & Kunisch 2003, SIAM J
   Optim 13:865): full steps first, then an exact line search on the concave dual function
   so that it cannot cycle. The activations are ``a = clip(Aᵀλ)``; on the sets of activations below, within
   and above their bounds the Newton point solves the same C×C system with the bound
   columns moved to the right-hand side, and the bound multipliers follow from stationarity
   (``ν = 2 (Aᵀλ − a)``). When the Newton point keeps its sets it satisfies every KKT
   condition exactly (to round-off): the equalities by construction, stationarity, bounds
   and multiplier signs by ``a = clip(Aᵀλ)``. It settles in 2–5 steps here. It is accepted
   only on its KKT residuals, as every other solution.
3. **proxsuite** (the dense QP of :func:`~kneeopt.muscles.static_optimization.solve_qp`, same
   settings, warm-started along frame order) for the frames where the refinement does not
   settle within its iteration limit or meets a singular system (e.g. no reserves and every
   muscle at a bound).

The KKT residuals of every frame (equality, stationarity, bounds, complementarity, as
:func:`~kneeopt.muscles.static_optimization.kkt_residuals`) are computed here, vectorised,
from the returned primal and dual solution, and held to the tolerances of
:mod:`kneeopt.muscles.static_optimization` (``EQUALITY_TOL_NM``, ``STATIONARITY_TOL``,
``BOUND_TOL``, ``COMPLEMENTARITY_TOL`` relative to the largest multiplier); a frame that
misses one is reported with :mod:`~kneeopt.muscles.static_optimization`'s own messages (beyond
the muscles' reach, or a solver failure). Closed-form and active-set frames meet them by
orders of magnitude (equality residuals 1e-14 to 2e-10 N·m, stationarity and
complementarity 0 by construction).

:func:`batch_static_optimization` is the whole chain of
:func:`~kneeopt.muscles.static_optimization.static_optimization` (inverse dynamics, muscle
kinematics, capacity, problem, solve), in chunks of frames so that long motions keep a
bounded working set.
"""

from __future__ import annotations

import time

import numpy as np

from kneeopt.muscles import static_optimization as so

#: Frames per chunk of the batched solve and of the whole chain (muscle_kinematics is
#: fastest per frame near 1,000 frames: 7.6 µs at 1,000, 10.4 µs at 4,000 measured here).
DEFAULT_CHUNK = 1024

#: Active-set iterations before a frame is handed to proxsuite. Measured: the refinement
#: settles in 2–5 steps on the bundled squat and on it with the loads ×3.
MAX_ACTIVE_SET_ITER = 25

#: Undamped steps of the refinement before the line search is used (most frames settle in
#: them; the line search only guards against cycling).
FULL_STEPS = 3

#: Statuses of the frames solved here (proxsuite's own statuses are kept for the rest).
CLOSED_FORM, ACTIVE_SET = "CLOSED_FORM", "ACTIVE_SET"


def _gram(A, R):
    """W Wᵀ = A Aᵀ + diag(R²) per frame: A (n, C, M), R (C,) or None -> (n, C, C)."""
    C = A.shape[1]
    K = np.empty((A.shape[0], C, C))
    for j in range(C):
        for k in range(j, C):
            K[:, j, k] = np.einsum("nm,nm->n", A[:, j], A[:, k])
            K[:, k, j] = K[:, j, k]
    if R is not None:
        K[:, np.arange(C), np.arange(C)] += R ** 2
    return K


def _solve_small(K, rhs):
    """Solve K λ = rhs per frame (K (n, C, C) symmetric); also a mask of frames whose K is
    singular to working precision (their λ is left at 0)."""
    n, C = rhs.shape
    if C == 1:
        det = K[:, 0, 0]
    elif C == 2:
        det = K[:, 0, 0] * K[:, 1, 1] - K[:, 0, 1] * K[:, 1, 0]
    else:
        det = np.linalg.det(K)
    scale = np.prod(np.abs(K[:, np.arange(C), np.arange(C)]), axis=1)
    singular = ~(np.abs(det) > 1e-12 * scale)
    lam = np.zeros((n, C))
    ok = ~singular
    if C == 1:
        lam[ok, 0] = rhs[ok, 0] / det[ok]
    elif C == 2:
        Ko, ro, d = K[ok], rhs[ok], det[ok]
        lam[ok, 0] = (Ko[:, 1, 1] * ro[:, 0] - Ko[:, 0, 1] * ro[:, 1]) / d
        lam[ok, 1] = (Ko[:, 0, 0] * ro[:, 1] - Ko[:, 1, 0] * ro[:, 0]) / d
    elif ok.any():
        lam[ok] = np.linalg.solve(K[ok], rhs[ok][..., None])[..., 0]
    return lam, singular


def _assemble(A, R, lam, free=None, fixed=None):
    """z = [a; x] (n, n_var) from λ: a = Aᵀλ on the free activations (``fixed`` elsewhere),
    x = R λ."""
    a = np.einsum("ncm,nc->nm", A, lam)
    if free is not None:
        a = np.where(free, a, fixed)
    return a if R is None else np.hstack([a, lam * R])


def closed_form(A, b, R=None):
    """Minimum-norm solution of ``min zᵀz s.t. [A, diag R] z = b`` for every frame.

    Parameters
    ----------
    A : array (n, C, M)
        Generalized force per unit activation, N·m.
    b : array (n, C)
        Generalized forces the activations and reserves must produce, N·m.
    R : array (C,), optional
        Reserve optimal forces, N·m (None: no reserves).

    Returns
    -------
    z : ndarray (n, M [+ C])
        Activations, then reserve controls.
    y : ndarray (n, C)
        Equality multipliers (``2z + Wᵀy = 0``).
    singular : ndarray (n,) of bool
        Frames whose ``W Wᵀ`` is singular (z and y are zero there).
    """
    lam, singular = _solve_small(_gram(A, R), b)
    return _assemble(A, R, lam), -2.0 * lam, singular


def active_set(A, b, R, lower, upper, lam0, max_iter=MAX_ACTIVE_SET_ITER):
    """Active-set refinement: semismooth Newton on the dual, with an exact line search.

    The solution is ``a = clip(Aᵀλ)``, ``x = Rλ`` for the λ that makes ``W z(λ) = b``. On the
    current sets (activations below, within, above their bounds at ``u = Aᵀλ``) the Newton
    point solves ``(A_F A_Fᵀ + diag R²) λ⁺ = b − A_B a_B`` (the primal-dual active-set step,
    Hintermüller, Ito & Kunisch 2003). If λ⁺ has the same sets, it is exact (``W z = b`` with
    ``z = clip(Wᵀλ⁺)``) and the frame is done; otherwise the first :data:`FULL_STEPS` steps
    go to λ⁺, later ones to the maximum of the concave dual function θ along λ → λ⁺
    (:func:`_line_search`), so that it cannot cycle.

    Parameters
    ----------
    A, b, R
        As :func:`closed_form` (the frames to refine).
    lower, upper : float
        Activation bounds (reserves are unbounded).
    lam0 : array (n, C)
        Starting multipliers (the closed form's λ = −y/2).
    max_iter : int

    Returns
    -------
    z : ndarray (n, n_var)
    y : ndarray (n, C)
    nu : ndarray (n, n_var)
        Bound multipliers (≤ 0 at a lower bound, ≥ 0 at an upper one, 0 elsewhere).
    settled : ndarray (n,) of bool
        Exact within ``max_iter`` steps with regular systems; the other frames' outputs are
        meaningless.
    iterations : ndarray (n,) of int
        Newton steps per frame.
    """
    n, C, M = A.shape
    lam = lam0.copy()
    settled = np.zeros(n, bool)
    iters = np.zeros(n, int)
    todo = np.arange(n)
    for it in range(max_iter):
        if not todo.size:
            break
        At, bt, lt = A[todo], b[todo], lam[todo]
        u = np.einsum("ncm,nc->nm", At, lt)
        free, low = (u > lower) & (u < upper), u <= lower
        fixed = np.where(low, lower, np.where(free, 0.0, upper))
        target, sing = _solve_small(_gram(At * free[:, None, :], R),
                                    bt - np.einsum("ncm,nm->nc", At, fixed))
        u_new = np.einsum("ncm,nc->nm", At, target)
        same = ~sing & (((u_new > lower) & (u_new < upper)) == free).all(axis=1) & (
            (u_new <= lower) == low).all(axis=1)
        iters[todo] += 1
        lam[todo[same]] = target[same]
        settled[todo[same]] = True
        move = ~same & ~sing
        if move.any() and it < FULL_STEPS:
            lam[todo[move]] = target[move]          # plain primal-dual active-set step
        elif move.any():
            t = _line_search(At[move], bt[move], R, lt[move], target[move] - lt[move],
                             lower, upper)
            lam[todo[move]] = lt[move] + t[:, None] * (target[move] - lt[move])
        todo = todo[move]
    z, y, nu = _kkt_point(A, R, lam, lower, upper)
    return z, y, nu, settled, iters


def _line_search(A, b, R, lam, d, lower, upper):
    """Step t > 0 maximising the dual θ(λ + t d) of each frame (exactly).

    ``θ'(t) = 2 dᵀ(b − W z(λ + t d))`` is piecewise linear and non-increasing (θ concave),
    with breaks where an activation ``u_i + t w_i`` (w = Aᵀd) meets a bound; it is evaluated
    at the breaks and its zero interpolated in the segment where it changes sign. A direction
    along which θ keeps rising (no zero) gives t = 1.
    """
    u, w = np.einsum("ncm,nc->nm", A, lam), np.einsum("ncm,nc->nm", A, d)
    with np.errstate(divide="ignore", invalid="ignore"):
        br = np.concatenate([(lower - u) / w, (upper - u) / w], axis=1)
    br = np.where(np.isfinite(br) & (br > 0.0), br, np.inf)
    T = np.sort(np.concatenate([np.zeros((len(u), 1)), br], axis=1), axis=1)
    Tf = np.where(np.isfinite(T), T, 0.0)

    def slope(t, r=slice(None)):                    # θ'(t)/2 of frames r at steps t (n, K)
        a = np.clip(u[r, None, :] + t[..., None] * w[r, None, :], lower, upper)
        out = np.einsum("nc,nc->n", d[r], b[r])[:, None] - np.einsum("nkm,nm->nk", a, w[r])
        if R is not None:
            out -= np.einsum("nc,nkc->nk", R ** 2 * d[r],
                             lam[r, None, :] + t[..., None] * d[r, None, :])
        return out

    D = np.where(np.isfinite(T), slope(Tf), -np.inf)
    k = np.argmax(D <= 0.0, axis=1)                 # first break where θ' ≤ 0
    rising = ~(D <= 0.0).any(axis=1)
    k = np.maximum(k, 1)
    rows = np.arange(len(u))
    t0, t1, d0, d1 = Tf[rows, k - 1], T[rows, k], D[rows, k - 1], D[rows, k]
    with np.errstate(divide="ignore", invalid="ignore"):
        t = t0 + d0 * (t1 - t0) / (d0 - d1)
    # Past the last break θ' is linear: its zero from its values at the break and 1 beyond.
    last = np.flatnonzero(~np.isfinite(t1))
    if last.size:
        s0 = slope(t0[last][:, None], last)[:, 0]
        s1 = slope(t0[last][:, None] + 1.0, last)[:, 0]
        with np.errstate(divide="ignore", invalid="ignore"):
            t[last] = t0[last] + s0 / (s0 - s1)
    t = np.where(rising | ~np.isfinite(t) | (t <= 0.0), 1.0, t)
    return t


def _kkt_point(A, R, lam, lower, upper):
    """(z, y, ν) at multipliers λ: z = [clip(Aᵀλ); Rλ], y = −2λ, ν = 2(Aᵀλ − a)."""
    u = np.einsum("ncm,nc->nm", A, lam)
    a = np.clip(u, lower, upper)
    nu = 2.0 * (u - a)
    if R is None:
        return a, -2.0 * lam, nu
    return (np.hstack([a, R * lam]), -2.0 * lam,
            np.hstack([nu, np.zeros_like(lam)]))


def kkt_residuals_batch(A, b, R, lower, upper, z, y, nu):
    """:func:`~kneeopt.muscles.static_optimization.kkt_residuals` of every frame at once.

    Parameters
    ----------
    A : array (n, C, M)
    b : array (n, C)
    R : array (C,) or None
        Reserve optimal forces (the reserve columns of W are ``diag(R)``).
    lower, upper : array (n_var,)
        Bounds of z (reserves ±inf).
    z, nu : array (n, n_var)
        Primal solution and bound multipliers (ν ≤ 0 at lower, ≥ 0 at upper bounds).
    y : array (n, C)
        Equality multipliers, ``2z + Wᵀy + ν = 0``.

    Returns
    -------
    equality, stationarity, bounds, complementarity : ndarray (n,)
        As ``kkt_residuals`` per frame (N·m; dimensionless; activation; multiplier times
        capped gap).
    """
    M = A.shape[2]
    Wz = np.einsum("ncm,nm->nc", A, z[:, :M])
    Wty = np.einsum("ncm,nc->nm", A, y)
    if R is not None:
        Wz = Wz + R * z[:, M:]
        Wty = np.hstack([Wty, R * y])
    eq = np.abs(Wz - b).max(axis=1)
    st = np.abs(2.0 * z + Wty + nu).max(axis=1)
    viol = np.maximum(np.max(lower - z, axis=1, initial=0.0), np.max(z - upper, axis=1,
                                                                      initial=0.0))
    with np.errstate(invalid="ignore"):
        gap = np.where(nu < 0, z - lower, upper - z)
    gap = np.minimum(np.abs(np.nan_to_num(gap, posinf=1.0, neginf=1.0)), 1.0)
    return eq, st, viol, np.max(np.abs(nu) * gap, axis=1, initial=0.0)


def _within_tolerances(res, nu):
    """Per frame: every KKT residual within :mod:`static_optimization`'s tolerances (the
    complementarity one relative to the largest multiplier, as there)."""
    eq, st, viol, comp = res
    comp_tol = so.COMPLEMENTARITY_TOL * np.maximum(1.0, np.abs(nu).max(axis=1, initial=0.0))
    return ((eq <= so.EQUALITY_TOL_NM) & (st <= so.STATIONARITY_TOL) & (viol <= so.BOUND_TOL)
            & (comp <= comp_tol))


class _Proxsuite:
    """proxsuite's dense QP for the frames the batch leaves, created on the first one (most
    motions never need it) and warm-started from the previous one it solved (as
    :func:`~kneeopt.muscles.static_optimization.solve_qp` does along a motion)."""

    def __init__(self, p: so.SOProblem, eps_abs, max_iter):
        self.p, self.eps_abs, self.max_iter = p, eps_abs, max_iter
        self.qp = None

    def _create(self, A, b):
        from proxsuite import proxqp

        p = self.p
        lo, up = p.bounds()
        big = 1e20  # proxsuite's box wants finite numbers; reserve controls are unbounded
        qp = proxqp.dense.QP(p.n_var, len(p.coordinates), 0, True)
        s = qp.settings
        s.eps_abs, s.eps_rel, s.max_iter, s.verbose = self.eps_abs, 0.0, self.max_iter, False
        s.initial_guess = proxqp.InitialGuess.EQUALITY_CONSTRAINED_INITIAL_GUESS
        qp.init(2.0 * np.eye(p.n_var), np.zeros(p.n_var), A, b, None, None, None,
                np.where(np.isfinite(lo), lo, -big), np.where(np.isfinite(up), up, big))
        qp.solve()
        # proxsuite 0.8.0 crashes if asked to warm start before a first solve.
        s.initial_guess = proxqp.InitialGuess.WARM_START_WITH_PREVIOUS_RESULT
        return qp

    def solve(self, i):
        """(z, y, ν, status, iterations, seconds) of frame ``i`` of the problem."""
        A, b = self.p.frame(i)
        t0 = time.perf_counter()
        if self.qp is None:
            self.qp = self._create(A, b)
        else:
            self.qp.update(A=A, b=b, update_preconditioner=False)
            self.qp.solve()
        r, n = self.qp.results, self.p.n_var
        return (r.x.copy(), r.y.copy(), r.z[-n:].copy(), str(r.info.status).split(".")[-1],
                int(r.info.iter), time.perf_counter() - t0)


def _solve_chunk(p, sl, lower, upper, prox, max_active_iter):
    """Closed form, refinement and fallback of frames ``sl``: (z, y, ν, status, iterations,
    seconds per frame)."""
    A, b, R = p.A[sl], p.b[sl], p.reserve_optimal
    n, M = A.shape[0], A.shape[2]
    t0 = time.perf_counter()
    z, y, singular = closed_form(A, b, R)
    nu = np.zeros_like(z)
    status = np.full(n, CLOSED_FORM, dtype=object)
    iters = np.ones(n, int)
    seconds = np.full(n, (time.perf_counter() - t0) / max(n, 1))
    a = z[:, :M]
    bad = singular | (a < p.min_activation).any(axis=1) | (a > 1.0).any(axis=1)
    idx = np.flatnonzero(bad)
    if idx.size:
        t1 = time.perf_counter()
        zr, yr, nur, ok, it = active_set(A[idx], b[idx], R, p.min_activation, 1.0,
                                         -0.5 * y[idx], max_active_iter)
        z[idx], y[idx], nu[idx], iters[idx] = zr, yr, nur, it + 1
        status[idx] = ACTIVE_SET
        seconds[idx] += (time.perf_counter() - t1) / idx.size
        for i in idx[~ok]:
            z[i], y[i], nu[i], status[i], iters[i], seconds[i] = prox.solve(sl.start + i)
    return z, y, nu, status, iters, seconds


def solve_batch(p: so.SOProblem, chunk: int = DEFAULT_CHUNK, eps_abs: float = 1e-9,
                max_iter: int = 1000, max_active_iter: int = MAX_ACTIVE_SET_ITER,
                progress=None) -> so.SOResult:
    """Solve every frame of ``p``: closed form, active-set refinement, proxsuite fallback.

    Parameters
    ----------
    p : SOProblem
    chunk : int
        Frames per vectorised pass (bounds the working memory, about 1 kB per frame).
    eps_abs, max_iter : float, int
        proxsuite's settings for the fallback frames (as :func:`solve_qp`).
    max_active_iter : int
        Active-set iterations before a frame goes to proxsuite.
    progress : callable(done, total), optional

    Returns
    -------
    SOResult
        ``solver`` is ``'batch'``; ``status`` per frame ``'CLOSED_FORM'``, ``'ACTIVE_SET'``
        or proxsuite's; ``iterations`` the linear solves (closed form 1) or proxsuite's
        iterations; ``solve_time`` each stage's time shared among its frames (proxsuite
        frames their own), s.

    Raises
    ------
    StaticOptimizationError
        At the first frame (in time order) whose KKT residuals miss a tolerance, with
        :mod:`~kneeopt.muscles.static_optimization`'s message (beyond the muscles' reach, with
        the nearest achievable forces, or a solver failure).
    """
    N, M, C = len(p.time), len(p.muscles), len(p.coordinates)
    lower, upper = p.bounds()
    prox = _Proxsuite(p, eps_abs, max_iter)
    act, ctrl = np.zeros((N, M)), np.zeros((N, C))
    status, iters = [], np.zeros(N, int)
    eq, st, viol, comp, secs = (np.zeros(N) for _ in range(5))
    chunk = max(int(chunk), 1)
    for lo in range(0, N, chunk):
        sl = slice(lo, min(lo + chunk, N))
        z, y, nu, stat, it, dt = _solve_chunk(p, sl, lower[0], upper[0], prox, max_active_iter)
        res = kkt_residuals_batch(p.A[sl], p.b[sl], p.reserve_optimal, lower, upper, z, y, nu)
        bad = np.flatnonzero(~_within_tolerances(res, nu))
        if bad.size:
            i = int(bad[0])
            _raise_for_frame(p, lo + i, z[i], y[i], nu[i], stat[i])
        eq[sl], st[sl], viol[sl], comp[sl] = res
        act[sl] = z[:, :M]
        if p.reserve_optimal is not None:
            ctrl[sl] = z[:, M:]
        status.extend(stat.tolist())
        iters[sl], secs[sl] = it, dt
        if progress is not None:
            progress(sl.stop, N)
    return so.SOResult(p, "batch", act, ctrl, status, iters, eq, st, viol, comp, secs)


def _raise_for_frame(p, i, z, y, nu, status):
    """Raise static_optimization's error for frame ``i`` (beyond reach, or a failure)."""
    so._check_frame(p, i, z, y, nu, status, "batch")
    # _check_frame accepted what the vectorised check refused: the two disagree.
    raise so.StaticOptimizationError(
        f"{p.where(i)}: the batched KKT check refused a solution that the per-frame check "
        f"accepts ({status}). Fix: report the problem with this frame; solve_qp solves it "
        "frame by frame")


def _problem_arrays(N, M, C):
    """Empty full-length arrays of an SOProblem: A, b, F, P, moment_arm."""
    return (np.empty((N, C, M)), np.empty((N, C)), np.empty((N, M)), np.empty((N, M)),
            np.empty((N, C, M)))


def batch_static_optimization(leg, coupling, paths, motion, loads=None, model="full",
                              physiology="linear", reserves=None, muscles=None,
                              coordinates=None, min_activation=0.0,
                              chunk: int = DEFAULT_CHUNK, dynamics=None,
                              keep_kinematics: bool = True, progress=None,
                              backend: str = "auto"):
    """The whole chain of :func:`~kneeopt.muscles.static_optimization.static_optimization`,
    batched: inverse dynamics (:func:`kneeopt.leg.batch_dynamics.batch_generalized_forces`),
    muscle kinematics, capacity and problem per chunk of frames, then :func:`solve_batch`.

    Parameters
    ----------
    leg, coupling, paths, motion, loads, model, physiology, reserves, muscles, coordinates,
    min_activation
        As :func:`~kneeopt.muscles.static_optimization.static_optimization` (``loads`` one
        :class:`~kneeopt.leg.loads.Loads` or a sequence of them).
    chunk : int
        Frames per pass of every stage. The working memory is a few MB per thousand frames
        of the chunk; what grows with the motion is the results (about 1.4 kB per frame, and
        0.9 kB more with ``keep_kinematics``).
    dynamics : LegDynamics, optional
        :func:`kneeopt.leg.batch_dynamics.leg_dynamics` of ``leg`` (built here if not given).
    keep_kinematics : bool
        Return the muscle kinematics of the whole motion (lengths and moment arms about every
        independent coordinate, 0.9 kB per frame); False returns None in its place.
    progress : callable(done, total), optional
        Called with ``total`` = 2N: the first N steps build the frames' problems, the next
        N solve them.
    backend : {'auto', 'compiled', 'numpy'}
        The inverse dynamics' implementation
        (:func:`~kneeopt.leg.batch_dynamics.batch_generalized_forces`; same numbers).

    Returns
    -------
    result : SOResult
        From :func:`solve_batch` (``solver`` ``'batch'``).
    inverse_dynamics : InverseDynamicsResult
    kinematics : MuscleKinematics or None
    """
    from kneeopt.leg.batch_dynamics import batch_generalized_forces, leg_dynamics
    from kneeopt.leg.inverse_dynamics import InverseDynamicsResult, loads_wrenches
    from kneeopt.muscles.batch_moment_arms import batch_muscle_kinematics, moment_arm_plan
    from kneeopt.muscles.moment_arms import MuscleKinematics
    from kneeopt.muscles.physiology import capacity

    if model not in so.MODELS:
        raise so.StaticOptimizationError(f"model must be one of {list(so.MODELS)}, got "
                                         f"{model!r}")
    names, coords = so.MODELS[model]
    names = tuple(muscles if muscles is not None else names)
    coords = tuple(coordinates if coordinates is not None else coords)
    motion = motion.on(leg)
    dyn = leg_dynamics(leg) if dynamics is None else dynamics
    N = len(motion.time)
    # Progress over 2N steps: building each frame's problem (ID, moment arms, capacity), then
    # solving it, so the bar's rate and ETA cover the whole chain.
    step = progress if progress is not None else (lambda done, total: None)
    step(0, 2 * N)
    wrench = None if loads is None else loads_wrenches(leg, loads, motion.time)
    tau, tau_full, residual = batch_generalized_forces(leg, coupling, motion.q, motion.qd,
                                                       motion.qdd, wrench, "tibia", dyn, chunk,
                                                       backend)
    idr = InverseDynamicsResult(time=motion.time, names=tuple(leg.independent), tau=tau,
                                tau_full=tau_full, pelvis_wrench=residual,
                                cutoff_hz=motion.cutoff_hz)
    k = leg.independent.index("knee_flexion")
    full, kin, problem = None, None, None
    # Lengths and moment arms frames-last (kneeopt/muscles/batch_moment_arms.py; the numbers of
    # muscle_kinematics to round-off: tests/test_batch_moment_arms.py), planned once here.
    plan = moment_arm_plan(paths, coupling)
    for lo in range(0, N, max(int(chunk), 1)):
        sl = slice(lo, min(lo + max(int(chunk), 1), N))
        mk = batch_muscle_kinematics(plan, coupling, motion.q[sl])
        cap = capacity(paths.muscles, mk.length, mk.moment_arm, motion.qd[sl], physiology)
        demand = {c: tau[sl, leg.independent.index(c)] for c in coords
                  if c in leg.independent}
        p = so.build_problem(mk, cap, demand, motion.time[sl], motion.q[sl, k], names, coords,
                             reserves, min_activation)
        if full is None:
            full = _problem_arrays(N, len(p.muscles), len(p.coordinates))
            problem = p
            if keep_kinematics:
                kin = (np.empty((N,) + mk.length.shape[1:]),
                       np.empty((N,) + mk.moment_arm.shape[1:]), np.empty((N, mk.length.shape[1]),
                                                                           bool))
        for dst, src in zip(full, (p.A, p.b, p.force_per_activation, p.passive_force,
                                   p.moment_arm)):
            dst[sl] = src
        if kin is not None:
            kin[0][sl], kin[1][sl], kin[2][sl] = mk.length, mk.moment_arm, mk.wrapped
        step(sl.stop, 2 * N)
    from dataclasses import replace

    problem = replace(problem, time=np.asarray(motion.time, float),
                      flexion=np.asarray(motion.q[:, k], float), A=full[0], b=full[1],
                      force_per_activation=full[2], passive_force=full[3], moment_arm=full[4])
    result = solve_batch(problem, chunk, progress=lambda done, total: step(N + done, 2 * N))
    mk_all = (MuscleKinematics(mk.muscles, mk.coordinates, kin[0], kin[1], kin[2])
              if kin is not None else None)
    return result, idr, mk_all
