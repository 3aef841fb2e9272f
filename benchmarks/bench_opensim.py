"""kneeopt against OpenSim 4.6 on the same exported model, motion and loads, timed in one run.

OpenSim runs in a subprocess (benchmarks/opensim_bench_runner.py; tests/opensim_runner.py
says why); every timed OpenSim loop has its name lookups done before it. Each comparison runs
both sides ``REPEATS`` times and prints the median per frame with the range [min–max]:

* **inverse dynamics**: OpenSim's C++ InverseDynamicsTool on the bundled squat resampled to
  ``ID_FRAMES`` frame counts over the same 1.5 s; its per-frame cost is the slope between the
  two counts (file reading, model set-up and output writing cancel). The tool fits and
  differentiates the coordinates itself, so kneeopt's figure is also given with the motion's
  quintic-spline differentiation included. kneeopt: the per-frame path
  (``generalized_forces``, one ``pin.rnea`` per frame) and the batched one
  (``batch_generalized_forces``, its compiled backend loaded before timing, and its numpy
  backend) on the larger count. The earlier measurement, OpenSim's
  InverseDynamicsSolver called from Python per frame, is kept for reference.
* **lengths + moment arms** of the ten muscles about four coordinates, per muscle and frame
  (kneeopt ``muscle_kinematics`` against OpenSim's GeometryPath from Python).
* **static optimisation, the whole chain**: OpenSim's StaticOptimization (AnalyzeTool: its
  own inverse dynamics, moment arms and optimiser per frame) at its default convergence
  criterion 1e-4 and at 1e-8 (the agreement checks'), per frame as the slope between two
  time windows; kneeopt's whole chain (inverse dynamics, moment arms, capacity, QP, KKT
  checks) on the frames of the longer window, per-frame path (``static_optimization``,
  proxsuite per frame) and batched (``batch_static_optimization``, compiled inverse
  dynamics), the batched one also as
  the slope between the same two windows (``so_whole_chain_us_per_frame``: the same
  definition as OpenSim's figure). The QP solve alone (the earlier measurement) is kept too.

Goals (issue "Speed to the limit"): inverse dynamics ≥ 20× OpenSim's C++ tool per frame,
moment arms ≥ 10×, the static optimisation chain ≥ 800× OpenSim's StaticOptimization at its
default tolerance. Ends with one JSON line ``{"benchmark": "opensim", ...}`` (µs per frame).
"""

from __future__ import annotations

import json
import subprocess
import sys
import tempfile
import time
from dataclasses import replace
from pathlib import Path

import numpy as np

from kneeopt import resources
from kneeopt.leg.batch_dynamics import batch_generalized_forces, leg_dynamics
from kneeopt.leg.coupling import read_coupling
from kneeopt.leg.inverse_dynamics import generalized_forces
from kneeopt.leg.loads import read_loads
from kneeopt.leg.model import load_leg
from kneeopt.leg.motion import motion_from_arrays, read_motion
from kneeopt.muscles import static_optimization as so
from kneeopt.muscles.batch_so import batch_static_optimization
from kneeopt.muscles.moment_arms import muscle_kinematics, muscle_paths
from kneeopt.muscles.muscle_set import read_muscle_set
from kneeopt.opensim.osim_export import PATELLA_COORDINATE, write_opensim_export

from bundled_squat import resampled

RUNNER = Path(__file__).resolve().parent / "opensim_bench_runner.py"
REPEATS = 3
#: Frame counts of the resampled squat for the InverseDynamicsTool slope.
ID_FRAMES = (1001, 4001)
#: Time windows of the StaticOptimization slope (s), where OpenSim's optimiser converges.
SO_WINDOWS = ((0.05, 0.75), (0.05, 1.45))


def timed(fn, repeats=REPEATS):
    """Seconds of ``repeats`` calls of ``fn``."""
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def per_frame(seconds, frames):
    """(median, min, max) µs per frame."""
    us = np.asarray(seconds) / frames * 1e6
    return float(np.median(us)), float(us.min()), float(us.max())


def slope(small, large, n_small, n_large):
    """(median, min, max) µs per frame of the per-repeat slopes between two frame counts."""
    s = (np.asarray(large) - np.asarray(small)) / (n_large - n_small) * 1e6
    return float(np.median(s)), float(s.min()), float(s.max())


def median_slope(small, large, n_small, n_large):
    """(slope of the medians, and the slopes of the 25th and 75th percentiles) µs per frame:
    for differences of a fraction of a millisecond, where per-repeat pairs are noise."""
    q = [(np.percentile(large, p) - np.percentile(small, p)) / (n_large - n_small) * 1e6
         for p in (50, 25, 75)]
    return float(q[0]), float(min(q[1:])), float(max(q[1:]))


def opensim(job, tmp):
    path = Path(tmp) / f"{job['task']}_{time.monotonic_ns()}.json"
    path.write_text(json.dumps(job))
    r = subprocess.run([sys.executable, str(RUNNER), str(path)], capture_output=True, text=True)
    if r.returncode:
        raise SystemExit(f"OpenSim run failed (is opensim installed?):\n{r.stderr[-1500:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def window(motion, t0, t1):
    """The frames of ``motion`` with t0 ≤ t ≤ t1 (derivatives as computed on the whole)."""
    k = (motion.time >= t0 - 1e-9) & (motion.time <= t1 + 1e-9)
    return replace(motion, time=motion.time[k], q=motion.q[k], qd=motion.qd[k],
                   qdd=motion.qdd[k])


def fmt(stat):
    return f"{stat[0]:9.2f} [{stat[1]:.2f}–{stat[2]:.2f}]"


def inverse_dynamics_rows(leg, coupling, paths, motion, loads, tmp, dyn):
    """ID: kneeopt per-frame path and batched against the InverseDynamicsTool slope."""
    fine = {}
    for frames in ID_FRAMES:
        m = resampled(motion, frames)
        info = write_opensim_export(Path(tmp) / f"id_{frames}.osim", paths, coupling, m, loads)
        fine[frames] = (m, info)
    n1, n2 = ID_FRAMES
    m2 = fine[n2][0]
    w2 = loads.wrench_at_origin(m2.time)
    body = loads.body
    path_s = timed(lambda: generalized_forces(leg, coupling, m2.q, m2.qd, m2.qdd, w2, body))
    # The compiled backend, loaded before timing (its one-off cost per process is in
    # bench_inverse_dynamics); the numpy backend beside it.
    batch_generalized_forces(leg, coupling, m2.q, m2.qd, m2.qdd, w2, body, dyn,
                             backend="compiled")
    batch_s = timed(lambda: batch_generalized_forces(leg, coupling, m2.q, m2.qd, m2.qdd, w2,
                                                     body, dyn, backend="compiled"))
    numpy_s = timed(lambda: batch_generalized_forces(leg, coupling, m2.q, m2.qd, m2.qdd, w2,
                                                     body, dyn, backend="numpy"))
    t2 = m2.time
    q2 = {n: m2.q[:, i] for i, n in enumerate(m2.names)}

    def with_derivatives():
        m = motion_from_arrays(t2, q2)
        batch_generalized_forces(leg, coupling, m.q, m.qd, m.qdd, loads.wrench_at_origin(t2),
                                 body, dyn, backend="compiled")

    diff_s = timed(with_derivatives)
    res = opensim({"task": "id_tool", "model": fine[n2][1]["model"],
                   "motions": [str(fine[n1][1]["motion"]), str(fine[n2][1]["motion"])],
                   "external_loads": str(fine[n2][1]["external_loads"]), "repeats": REPEATS,
                   "results_dir": tmp}, tmp)
    runs = res["runs"]
    tool = slope(runs[0]["seconds"], runs[1]["seconds"], runs[0]["frames"], runs[1]["frames"])
    return {"path": per_frame(path_s, n2), "batch": per_frame(batch_s, n2),
            "numpy": per_frame(numpy_s, n2),
            "batch_with_derivatives": per_frame(diff_s, n2), "opensim_tool": tool,
            "frames": (runs[0]["frames"], runs[1]["frames"])}


def id_solver_row(leg, coupling, motion, loads, info, tmp):
    """The earlier measurement: InverseDynamicsSolver from Python on the 401 frames."""
    n = len(motion.time)
    k = leg.independent.index("knee_flexion")
    add = lambda a: np.column_stack([a, a[:, k]]).tolist()  # noqa: E731
    w = loads.wrench_at_origin(motion.time)
    ours = timed(lambda: generalized_forces(leg, coupling, motion.q, motion.qd, motion.qdd, w,
                                            loads.body))
    res = opensim({"task": "id_solver", "model": info["model"], "time": motion.time.tolist(),
                   "coordinates": list(leg.independent) + [PATELLA_COORDINATE],
                   "q": add(motion.q), "u": add(motion.qd), "udot": add(motion.qdd),
                   "external_loads": info["external_loads"], "repeats": REPEATS}, tmp)
    return per_frame(ours, n), per_frame(res["seconds"], n)


def moment_arm_row(leg, coupling, paths, motion, info, tmp):
    n, n_m = len(motion.time), len(paths.muscles.muscles)
    k = leg.independent.index("knee_flexion")
    ours = timed(lambda: muscle_kinematics(paths, coupling, motion.q))
    res = opensim({"task": "paths", "model": info["model"],
                   "q": np.column_stack([motion.q, motion.q[:, k]]).tolist(),
                   "coordinates": list(leg.independent) + [PATELLA_COORDINATE],
                   "muscles": list(paths.muscles.names),
                   "about": ["hip_flexion", "hip_adduction", "hip_rotation", "knee_flexion"],
                   "repeats": REPEATS}, tmp)
    return per_frame(ours, n * n_m), per_frame(res["seconds"], n * n_m)


def static_optimization_rows(leg, coupling, paths, motion, loads, info, tmp, dyn):
    names, driven = so.MODELS["full"]
    m = window(motion, *SO_WINDOWS[1])
    n = len(m.time)
    path_s, qp_only = [], []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        res, _, _ = so.static_optimization(leg, coupling, paths, m, loads, "full")
        path_s.append(time.perf_counter() - t0)
        qp_only.append(res.solve_time.sum())
    batch_s = timed(lambda: batch_static_optimization(leg, coupling, paths, m, loads, "full",
                                                      dynamics=dyn, backend="compiled"))
    # The batched chain as OpenSim's figure is taken: the slope between the two windows (its
    # fixed set-up, such as planning the moment arms, cancels), over more repeats since the
    # difference is a fraction of a millisecond.
    small = window(motion, *SO_WINDOWS[0])
    n_small = len(small.time)
    reps = 7 * REPEATS
    t_small, t_large = ([timed(lambda mm=mm: batch_static_optimization(
        leg, coupling, paths, mm, loads, "full", dynamics=dyn, backend="compiled"), 1)[0]
        for _ in range(reps)]
        for mm in (small, m))
    rows = {"path": per_frame(path_s, n), "batch_with_setup": per_frame(batch_s, n),
            "batch": median_slope(t_small, t_large, n_small, n),
            "qp_only": per_frame(qp_only, n), "frames": n}
    for tol in (1e-4, 1e-8):
        runs = []
        for t0, t1 in SO_WINDOWS:
            r = opensim({"task": "so", "model": info["model"], "motion": info["motion"],
                         "external_loads": info["external_loads"],
                         "reserves": list(leg.independent[:6]) + ["hip_adduction",
                                                                  "hip_rotation"],
                         "reserve_optimal_force": 1e6, "t0": t0, "t1": t1, "results_dir": tmp,
                         "tolerance": tol, "repeats": REPEATS}, tmp)
            runs.append(r)
        rows[f"opensim_{tol:g}"] = slope(runs[0]["seconds"], runs[1]["seconds"],
                                         runs[0]["frames"], runs[1]["frames"])
    return rows


def main():
    leg = load_leg(resources.leg_urdf())
    coupling = read_coupling(resources.coupling_path("squat"), spline="fmm")
    paths = muscle_paths(leg, read_muscle_set(resources.muscles_path()))
    motion = read_motion(resources.data_file("squat_motion.csv"))
    loads = read_loads(resources.data_file("squat_loads.csv"))
    dyn = leg_dynamics(leg)
    tmp = tempfile.mkdtemp()
    info = write_opensim_export(Path(tmp) / "leg.osim", paths, coupling, motion, loads)
    info = {k: str(v) for k, v in info.items()}

    idr = inverse_dynamics_rows(leg, coupling, paths, motion, loads, tmp, dyn)
    solver_ours, solver_osim = id_solver_row(leg, coupling, motion, loads, info, tmp)
    ma_ours, ma_osim = moment_arm_row(leg, coupling, paths, motion, info, tmp)
    sor = static_optimization_rows(leg, coupling, paths, motion, loads, info, tmp, dyn)

    print(f"kneeopt vs OpenSim 4.6 on the exported model; median µs per frame [min–max] of "
          f"{REPEATS} runs each side")
    n1, n2 = idr["frames"]
    tool = idr["opensim_tool"][0]
    print(f"inverse dynamics, bundled squat resampled to {n2} frames (OpenSim: slope "
          f"{n1} -> {n2} frames of the C++ InverseDynamicsTool)")
    print(f"  OpenSim InverseDynamicsTool          {fmt(idr['opensim_tool'])}")
    for label, key in (("kneeopt per-frame (pin.rnea loop)", "path"),
                       ("kneeopt batched, compiled", "batch"),
                       ("kneeopt batched, numpy", "numpy"),
                       ("kneeopt compiled + differentiation", "batch_with_derivatives")):
        print(f"  {label:36s} {fmt(idr[key])}   {tool / idr[key][0]:6.1f}x vs OpenSim  "
              f"(goal >= 20x: {'met' if tool / idr[key][0] >= 20 else 'NOT met'})")
    print(f"  earlier measurement, 401 frames: OpenSim InverseDynamicsSolver from Python "
          f"{fmt(solver_osim)}, kneeopt per-frame {fmt(solver_ours)}")
    ratio = ma_osim[0] / ma_ours[0]
    print(f"lengths + moment arms (4 coordinates), per muscle and frame: kneeopt {fmt(ma_ours)}"
          f"  OpenSim {fmt(ma_osim)}  {ratio:6.1f}x (goal >= 10x: "
          f"{'met' if ratio >= 10 else 'NOT met'})")
    print(f"static optimisation, full model, whole chain, {sor['frames']} frames "
          f"(t = {SO_WINDOWS[1][0]}–{SO_WINDOWS[1][1]} s)")
    for tol in (1e-4, 1e-8):
        default = " (default)" if tol == 1e-4 else ""
        print(f"  OpenSim StaticOptimization, tolerance {tol:g}{default}"
              f"  {fmt(sor[f'opensim_{tol:g}'])}")
    osim_so = sor["opensim_0.0001"][0]
    for label, key in (("kneeopt per-frame path (proxsuite)", "path"),
                       ("kneeopt batched, with its set-up", "batch_with_setup"),
                       ("kneeopt batched (slope, as OpenSim)", "batch"),
                       ("kneeopt per-frame QP solve only", "qp_only")):
        r = osim_so / sor[key][0]
        print(f"  {label:36s} {fmt(sor[key])}   {r:8.1f}x vs OpenSim at its default "
              f"(goal >= 800x: {'met' if r >= 800 else 'NOT met'})")
    print(json.dumps({
        "benchmark": "opensim", "repeats": REPEATS,
        "id_us_per_frame": idr["batch"][0], "id_numpy_us_per_frame": idr["numpy"][0],
        "id_per_frame_path_us_per_frame": idr["path"][0],
        "id_with_derivatives_us_per_frame": idr["batch_with_derivatives"][0],
        "opensim_id_tool_us_per_frame": tool, "opensim_id_tool_range": idr["opensim_tool"][1:],
        "id_frames": n2, "opensim_id_solver_python_us_per_frame": solver_osim[0],
        "moment_arms_us_per_muscle_frame": ma_ours[0],
        "opensim_moment_arms_us_per_muscle_frame": ma_osim[0],
        "so_whole_chain_us_per_frame": sor["batch"][0],
        "so_whole_chain_per_frame_path_us_per_frame": sor["path"][0],
        "so_whole_chain_with_setup_us_per_frame": sor["batch_with_setup"][0],
        "so_qp_only_us_per_frame": sor["qp_only"][0], "so_frames": sor["frames"],
        "opensim_so_us_per_frame": osim_so, "opensim_so_range": sor["opensim_0.0001"][1:],
        "opensim_so_tol1e-8_us_per_frame": sor["opensim_1e-08"][0]}))


if __name__ == "__main__":
    main()
