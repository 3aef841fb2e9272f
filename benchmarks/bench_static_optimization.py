"""Static-optimisation time per frame on the ``full`` model (ten muscles, knee and hip flexion).

The bundled squat resampled to 1,000 frames. Measured in the same run on the same problem,
median [min–max] of ``REPEATS`` runs (shared machines are noisy):

* the solvers on the assembled problem: ``qp warm`` (proxsuite dense QP, built once, updated
  and warm-started per frame: kneeopt's per-frame default), ``qp cold`` (re-initialised
  every frame, the baseline), ``nlp`` (CasADi + Ipopt, warm-started, one run) and ``batch``
  (:func:`kneeopt.muscles.batch_so.solve_batch`: closed form, active-set refinement,
  proxsuite fallback, vectorised KKT checks); each with its own time per frame and the whole
  loop including the KKT checks;
* the same with the loads ×3 and 1 N·m reserves, where muscles saturate;
* the whole chain (inverse dynamics, muscle kinematics, capacity, problem, solve with KKT
  checks): ``static_optimization`` (per-frame path) against ``batch_static_optimization``
  (compiled inverse dynamics, loaded before timing), with the batched chain's stages timed
  apart (the moment arms dominate); goal ≤ 10 µs per frame batched;
* peak resident memory of the batched chain on ``RSS_FRAMES`` frames (ID + SO, kinematics
  not kept), in a child process; and of the whole ``kneeopt so`` command on a motion and
  loads file of ``RSS_FRAMES`` frames (reading, solving, writing its CSVs), goal <= 2 GB.

(OpenSim 4.6's StaticOptimization on the same model: benchmarks/bench_opensim.py.) Ends with
one JSON line ``{"benchmark": "static_optimization", ...}`` (µs per frame, MB).
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import tempfile
import time
from collections import Counter
from dataclasses import replace
from pathlib import Path

import numpy as np
from proxsuite import proxqp

from kneeopt import resources
from kneeopt.leg.batch_dynamics import batch_generalized_forces, leg_dynamics
from kneeopt.leg.inverse_dynamics import inverse_dynamics, loads_wrenches
from kneeopt.leg.loads import Loads
from kneeopt.muscles import batch_so
from kneeopt.muscles import static_optimization as so
from kneeopt.muscles.moment_arms import muscle_kinematics
from kneeopt.muscles.physiology import capacity

from bundled_squat import bundled_paths, squat_inputs

FRAMES, REPEATS = 1000, 3
RSS_FRAMES = 1_000_000


def cold_qp(p):
    """Baseline: a fresh QP per frame, no warm start."""
    n, C = p.n_var, len(p.coordinates)
    lo, up = p.bounds()
    times = []
    for i in range(len(p.time)):
        A, b = p.frame(i)
        t0 = time.perf_counter()
        qp = proxqp.dense.QP(n, C, 0, True)
        qp.settings.eps_abs, qp.settings.eps_rel, qp.settings.verbose = 1e-9, 0.0, False
        qp.init(2 * np.eye(n), np.zeros(n), A, b, None, None, None, lo, up)
        qp.solve()
        times.append(time.perf_counter() - t0)
    return np.array(times)


def stats(values, frames=FRAMES):
    us = np.asarray(values) / frames * 1e6
    return float(np.median(us)), float(us.min()), float(us.max())


def fmt(s):
    return f"{s[0]:8.2f} [{s[1]:.2f}–{s[2]:.2f}]"


def timed(fn, repeats=REPEATS):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def setup(frames=FRAMES):
    """Leg, coupling, paths, the squat resampled to ``frames`` frames, and its loads."""
    leg, coupling, motion, loads = squat_inputs(frames)
    return leg, coupling, bundled_paths(leg), motion, loads


def problem(leg, coupling, paths, motion, loads, reserves=None):
    idr = inverse_dynamics(leg, coupling, motion, loads)
    mk = muscle_kinematics(paths, coupling, motion.q)
    cap = capacity(paths.muscles, mk.length, mk.moment_arm, motion.qd, "linear")
    names, coords = so.MODELS["full"]
    k = leg.independent.index("knee_flexion")
    return so.build_problem(mk, cap, idr, motion.time, motion.q[:, k], names, coords, reserves)


def solver_rows(p):
    """Per solver: (solver time stats, whole-loop stats, iterations, statuses)."""
    rows = {}
    for label, fn, reps in (("qp warm", lambda: so.solve_qp(p), REPEATS),
                            ("batch", lambda: batch_so.solve_batch(p), REPEATS),
                            ("nlp", lambda: so.solve_nlp(p), 1)):
        solver, loop, res = [], [], None
        for _ in range(reps):
            t0 = time.perf_counter()
            res = fn()
            loop.append(time.perf_counter() - t0)
            solver.append(res.solve_time.sum())
        rows[label] = (stats(solver, len(p.time)), stats(loop, len(p.time)),
                       float(res.iterations.mean()), Counter(res.status), res)
    cold = [cold_qp(p).sum() for _ in range(REPEATS)]
    rows["qp cold"] = (stats(cold, len(p.time)), None, float("nan"), Counter(), None)
    return rows


def print_solvers(title, rows):
    print(title)
    base = rows["qp cold"][0][0]
    for label in ("qp warm", "qp cold", "nlp", "batch"):
        solver, loop, iters, status, _ = rows[label]
        loop_txt = f"whole loop {fmt(loop)}" if loop else " " * 30
        print(f"  {label:8s} solver {fmt(solver)}  {loop_txt}  {base / solver[0]:6.1f}x vs cold QP"
              + (f"  ({iters:.1f} iterations)" if np.isfinite(iters) else "")
              + (f"  {dict(status)}" if label == "batch" else ""))
    a = rows["batch"][4].activation
    print(f"  batch vs qp warm: max |Δa| {np.abs(a - rows['qp warm'][4].activation).max():.1e}, "
          f"vs nlp {np.abs(a - rows['nlp'][4].activation).max():.1e} (proxsuite at eps 1e-9 "
          "leaves inactive muscles up to 1e-7 off their bound)")


def chain_rows(leg, coupling, paths, motion, loads):
    dyn = leg_dynamics(leg)
    path = stats(timed(lambda: so.static_optimization(leg, coupling, paths, motion, loads,
                                                      "full")))
    # The compiled inverse dynamics, loaded before timing (one-off cost per process:
    # bench_inverse_dynamics).
    w = loads_wrenches(leg, loads, motion.time)
    batch_generalized_forces(leg, coupling, motion.q, motion.qd, motion.qdd, w, "tibia", dyn,
                             backend="compiled")
    batch = stats(timed(lambda: batch_so.batch_static_optimization(
        leg, coupling, paths, motion, loads, "full", dynamics=dyn, backend="compiled")))
    stage = {"inverse dynamics (batched, compiled)": lambda: batch_generalized_forces(
        leg, coupling, motion.q, motion.qd, motion.qdd, w, "tibia", dyn, backend="compiled"),
        "muscle kinematics (moment_arms)": lambda: muscle_kinematics(paths, coupling, motion.q)}
    p = problem(leg, coupling, paths, motion, loads)
    stage["solve + KKT checks (solve_batch)"] = lambda: batch_so.solve_batch(p)
    return path, batch, {k: stats(timed(f)) for k, f in stage.items()}


def peak_rss(frames):
    """Child process: peak RSS of the batched ID + SO chain on ``frames`` frames."""
    leg, coupling, paths, m, loads = setup(401)
    t = np.linspace(m.time[0], m.time[-1], frames)
    cols = [np.column_stack([np.interp(t, m.time, a[:, i]) for i in range(a.shape[1])])
            for a in (m.q, m.qd, m.qdd)]
    motion = replace(m, time=t, q=cols[0], qd=cols[1], qdd=cols[2])
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    res, idr, _ = batch_so.batch_static_optimization(leg, coupling, paths, motion, loads, "full",
                                                     reserves=1.0, keep_kinematics=False)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    print(json.dumps({"frames": frames, "peak_mb": peak, "before_mb": before,
                      "seconds": seconds, "statuses": dict(Counter(res.status))}))


def long_files(folder: Path, frames: int):
    """The bundled squat's motion and loads files, down and up again, repeated to ``frames``
    rows at the bundled 100 Hz; returns their paths."""
    out = []
    for name in ("squat_motion.csv", "squat_loads.csv"):
        lines = [ln for ln in resources.data_file(name).read_text().splitlines()
                 if not ln.startswith("#")]
        d = np.loadtxt(lines[1:], delimiter=",")
        cycle = np.vstack([d, d[-2:0:-1]])
        rows = np.tile(cycle, (frames // len(cycle) + 1, 1))[:frames]
        rows[:, 0] = np.arange(frames) * (d[1, 0] - d[0, 0])
        out.append(folder / name)
        np.savetxt(out[-1], rows, delimiter=",", header=lines[0], comments="", fmt="%.9g")
    return out


def cli_rss(frames):
    """Peak RSS (MB) and wall time of ``kneeopt so --model full`` on ``frames`` frames, files
    in and out, in a child process (call before any other child: ``RUSAGE_CHILDREN`` keeps
    the largest child's peak)."""
    with tempfile.TemporaryDirectory() as d:
        motion, loads = long_files(Path(d), frames)
        t0 = time.perf_counter()
        r = subprocess.run([sys.executable, "-m", "kneeopt", "so", "--motion", str(motion),
                            "--loads", str(loads), "--model", "full", "--out",
                            str(Path(d) / "so")], capture_output=True, text=True)
        seconds = time.perf_counter() - t0
        if r.returncode:
            raise SystemExit(f"kneeopt so failed:\n{r.stderr[-1500:]}")
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024, seconds


def main():
    leg, coupling, paths, motion, loads = setup()
    p = problem(leg, coupling, paths, motion, loads)
    rows = solver_rows(p)
    heavy = Loads(loads.time, loads.force * 3, loads.point, loads.moment * 3, loads.body,
                  loads.source)
    sat = solver_rows(problem(leg, coupling, paths, motion, heavy, reserves=1.0))
    path, batch, stages = chain_rows(leg, coupling, paths, motion, loads)
    cli_mb, cli_s = cli_rss(RSS_FRAMES)     # the first child: RUSAGE_CHILDREN is its peak
    r = subprocess.run([sys.executable, __file__, "--rss"], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"memory child failed:\n{r.stderr[-1500:]}")
    rss = json.loads(r.stdout.strip().splitlines()[-1])

    print(f"static optimisation, full model ({len(p.muscles)} muscles, {len(p.coordinates)} "
          f"coordinates), {FRAMES} frames of the bundled squat; µs per frame, median "
          f"[min–max] of {REPEATS} runs (nlp: 1)")
    print_solvers("solvers, the squat's loads:", rows)
    print_solvers("solvers, loads x3 and 1 N·m reserves (muscles saturate: "
                  f"{sat['batch'][4].saturation()['saturated_frames']} frames):", sat)
    warm = rows["qp warm"][0][0]
    print(f"goal <= 100 µs per frame (warm QP, solver): {'met' if warm <= 100 else 'NOT met'} "
          f"({warm:.1f} µs)")
    print("whole chain (inverse dynamics, moment arms, capacity, problem, solve, KKT checks):")
    print(f"  per-frame path (static_optimization)     {fmt(path)}")
    print(f"  batched (batch_static_optimization)      {fmt(batch)}   {path[0] / batch[0]:5.1f}x "
          f"faster; goal <= 10 µs/frame: {'met' if batch[0] <= 10 else 'NOT met'}")
    for k, s in stages.items():
        print(f"    {k:38s} {fmt(s)}")
    print(f"peak RSS, batched ID + SO on {rss['frames']:,} frames (reserves 1 N·m, kinematics "
          f"not kept): {rss['peak_mb']:.0f} MB ({rss['before_mb']:.0f} MB before) in "
          f"{rss['seconds']:.1f} s; statuses {rss['statuses']}")
    print(f"peak RSS, `kneeopt so --model full` on a {RSS_FRAMES:,}-frame motion file (read, "
          f"solved, written): {cli_mb:.0f} MB in {cli_s:.0f} s; goal <= 2048 MB: "
          f"{'met' if cli_mb <= 2048 else 'NOT met'}")
    print(json.dumps({
        "benchmark": "static_optimization", "frames": FRAMES, "repeats": REPEATS,
        "qp_warm_solver_us_per_frame": warm, "qp_cold_solver_us_per_frame": rows["qp cold"][0][0],
        "nlp_solver_us_per_frame": rows["nlp"][0][0],
        "batch_solve_us_per_frame": rows["batch"][1][0],
        "qp_warm_loop_us_per_frame": rows["qp warm"][1][0],
        "saturated_batch_solve_us_per_frame": sat["batch"][1][0],
        "saturated_qp_warm_loop_us_per_frame": sat["qp warm"][1][0],
        "so_whole_chain_us_per_frame": batch[0], "so_whole_chain_range": batch[1:],
        "so_whole_chain_per_frame_path_us_per_frame": path[0],
        "stages_us_per_frame": {k: s[0] for k, s in stages.items()},
        "rss_frames": rss["frames"], "rss_peak_mb": rss["peak_mb"],
        "cli_so_rss_peak_mb": cli_mb, "cli_so_seconds": cli_s}))


if __name__ == "__main__":
    if sys.argv[1:] == ["--rss"]:
        peak_rss(RSS_FRAMES)
    else:
        main()
