"""Inverse-dynamics time per frame on the bundled squat resampled to 1,000 frames.

Measured in the same run on the same frames, each ``REPEATS`` times (median and range
printed; shared machines are noisy):

* the coupled pipeline (coupling, RNEA with the ground reaction, Gᵀτ, pelvis residual):
  per-frame path ``generalized_forces`` (one ``pin.rnea`` per frame) against
  ``batch_generalized_forces`` with its two backends, the numba kernel (``'compiled'``,
  plan built in the call) and the numpy recursion (``'numpy'``); goal ≤ 1.5 µs per frame;
* of which the coupling (vectorised splines, numpy path);
* RNEA alone: a bare ``pin.rnea`` loop (baseline), Pinocchio's own C++ batch
  ``pin.rneaInParallel`` on one thread, the batched numpy RNEA (``batch_dynamics.rnea``) and
  the compiled one (``compiled_dynamics.rnea``);
* the compiled kernel's one-off costs, in child processes with their own numba cache
  directory: importing it and the first call with an empty cache (compiling), then the same
  with the cache warm (what every later process pays);
* the numpy pipeline again in a child process with glibc's heap trimming and mmap
  threshold raised (``MALLOC_TRIM_THRESHOLD_``, ``MALLOC_MMAP_THRESHOLD_``): on this VM the
  page faults of freshly mapped memory cost a measurable part of the batched time;
* peak resident memory of ``batch_generalized_forces`` (default backend: compiled at this
  size) on ``RSS_FRAMES`` frames, in a child process (``ru_maxrss``), against the process
  before the call.

Ends with one JSON line ``{"benchmark": "inverse_dynamics", ...}`` (µs per frame, MB, s).
"""

from __future__ import annotations

import json
import os
import resource
import subprocess
import sys
import time

import numpy as np
import pinocchio as pin

from kneeopt import resources
from kneeopt.leg.batch_dynamics import (batch_generalized_forces, leg_dynamics, rnea,
                                        use_compiled)
from kneeopt.leg.coupling import read_coupling
from kneeopt.leg.inverse_dynamics import coupled_state, generalized_forces
from kneeopt.leg.loads import read_loads
from kneeopt.leg.model import load_leg
from kneeopt.leg.motion import read_motion

from bundled_squat import squat_inputs

FRAMES, REPEATS = 1000, 7
RSS_FRAMES = 1_000_000
_NO_TRIM = {"MALLOC_TRIM_THRESHOLD_": "4000000000", "MALLOC_MMAP_THRESHOLD_": "4000000000"}


def timed(fn, repeats=REPEATS):
    out = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return np.array(out)


def stats(seconds, frames=FRAMES):
    us = np.asarray(seconds) / frames * 1e6
    return float(np.median(us)), float(us.min()), float(us.max())


def fmt(s):
    return f"{s[0]:7.2f} µs/frame [{s[1]:.2f}–{s[2]:.2f}]"


def setup(frames=FRAMES):
    leg, coupling, motion, loads = squat_inputs(frames)
    return leg, coupling, motion, loads.wrench_at_origin(motion.time)


def batched_only():
    """Child process: the numpy pipeline alone (run with glibc's trimming off)."""
    leg, coupling, motion, wrench = setup()
    dyn = leg_dynamics(leg)
    s = timed(lambda: batch_generalized_forces(leg, coupling, motion.q, motion.qd, motion.qdd,
                                               wrench, "tibia", dyn, backend="numpy"))
    print(json.dumps({"batched": stats(s)}))


def first_call():
    """Child process: seconds to import the compiled kernel's module (numba with it) and of
    its first call on the squat (compiling, or loading the cache of NUMBA_CACHE_DIR)."""
    leg, coupling, motion, wrench = setup()
    t0 = time.perf_counter()
    from kneeopt.leg import compiled_dynamics as cd
    imported = time.perf_counter() - t0
    t0 = time.perf_counter()
    cd.compiled_generalized_forces(leg, coupling, motion.q, motion.qd, motion.qdd, wrench)
    print(json.dumps({"import_s": imported, "first_call_s": time.perf_counter() - t0}))


def one_off_costs():
    """(cold, warm): :func:`first_call` with an empty numba cache, then with it filled."""
    import tempfile

    with tempfile.TemporaryDirectory() as cache:
        env = {"NUMBA_CACHE_DIR": cache}
        return child("--first-call", env), child("--first-call", env)


def peak_rss(frames):
    """Child process: peak RSS of the batched pipeline on ``frames`` frames (squat
    interpolated, not re-differentiated: only the memory matters here)."""
    leg = load_leg(resources.leg_urdf())
    coupling = read_coupling(resources.coupling_path("squat"))
    m = read_motion(resources.data_file("squat_motion.csv"))
    loads = read_loads(resources.data_file("squat_loads.csv"))
    t = np.linspace(m.time[0], m.time[-1], frames)
    cols = [np.column_stack([np.interp(t, m.time, a[:, i]) for i in range(a.shape[1])])
            for a in (m.q, m.qd, m.qdd)]
    wrench = loads.wrench_at_origin(t)
    dyn = leg_dynamics(leg)
    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    t0 = time.perf_counter()
    out = batch_generalized_forces(leg, coupling, *cols, wrench, "tibia", dyn)
    seconds = time.perf_counter() - t0
    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024
    results = sum(a.nbytes for a in out) / 2**20
    print(json.dumps({"frames": frames, "peak_mb": peak, "before_mb": before,
                      "results_mb": results, "seconds": seconds,
                      "backend": "compiled" if use_compiled("auto", frames) else "numpy"}))


def child(arg, env=None):
    r = subprocess.run([sys.executable, __file__, arg], capture_output=True, text=True,
                       env={**os.environ, **(env or {})})
    if r.returncode:
        raise SystemExit(f"child '{arg}' failed:\n{r.stderr[-1500:]}")
    return json.loads(r.stdout.strip().splitlines()[-1])


def pipelines(leg, coupling, motion, wrench, dyn):
    """Medians of the coupled pipeline: per-frame path, compiled and numpy backends."""
    data = leg.create_data()
    args = (leg, coupling, motion.q, motion.qd, motion.qdd, wrench, "tibia")
    batch_generalized_forces(*args, dyn, backend="compiled")        # loaded before timing
    return {"path": stats(timed(lambda: generalized_forces(*args, data))),
            "compiled": stats(timed(lambda: batch_generalized_forces(*args, dyn,
                                                                     backend="compiled"))),
            "numpy": stats(timed(lambda: batch_generalized_forces(*args, dyn,
                                                                  backend="numpy"))),
            "coupling": stats(timed(lambda: coupled_state(leg, coupling, motion.q, motion.qd,
                                                          motion.qdd)))}


def rnea_alone(leg, coupling, motion, dyn):
    """Medians of the RNEA alone: pin.rnea loop, rneaInParallel, numpy and compiled."""
    from kneeopt.leg import compiled_dynamics

    data = leg.create_data()
    st = coupled_state(leg, coupling, motion.q, motion.qd, motion.qdd)

    def bare():
        for i in range(FRAMES):
            pin.rnea(leg.model, data, st.q[i], st.v[i], st.a[i])

    pool = pin.ModelPool(leg.model, 1)
    qT, vT, aT = (np.asfortranarray(x.T) for x in (st.q, st.v, st.a))
    tauT = np.zeros((leg.model.nv, FRAMES), order="F")
    return {"loop": stats(timed(bare)),
            "parallel": stats(timed(lambda: pin.rneaInParallel(1, pool, qT, vT, aT, tauT))),
            "numpy": stats(timed(lambda: rnea(dyn.plan, st.q, st.v, st.a))),
            "compiled": stats(timed(lambda: compiled_dynamics.rnea(dyn.tree, st.q, st.v,
                                                                   st.a)))}


def report(p, r, no_trim, cold, warm, rss):
    """Print the table of :func:`main`."""
    c = p["compiled"][0]
    print(f"frames: {FRAMES}; median [min–max] of {REPEATS} runs")
    print("coupled inverse dynamics with ground reaction (coupling, RNEA, G^T tau, residual):")
    print(f"  per-frame path (generalized_forces, baseline) {fmt(p['path'])}")
    print(f"  compiled (backend='compiled', numba)          {fmt(p['compiled'])}   "
          f"{p['path'][0] / c:5.1f}x faster; goal <= 1.5 µs/frame: "
          f"{'met' if c <= 1.5 else 'NOT met'}")
    print(f"  numpy (backend='numpy')                       {fmt(p['numpy'])}   "
          f"{p['path'][0] / p['numpy'][0]:5.1f}x faster")
    print(f"  numpy, glibc trimming off (child process)     {fmt(no_trim)}")
    print(f"  of which coupling (numpy splines)             {fmt(p['coupling'])}")
    print("RNEA alone on the same configurations:")
    print(f"  bare pin.rnea loop (baseline)                 {fmt(r['loop'])}")
    print(f"  pin.rneaInParallel, 1 thread (C++ batch)      {fmt(r['parallel'])}")
    print(f"  batch_dynamics.rnea (numpy batch)             {fmt(r['numpy'])}")
    print(f"  compiled_dynamics.rnea (numba)                {fmt(r['compiled'])}   "
          f"{r['loop'][0] / r['compiled'][0]:5.1f}x faster than the loop")
    print(f"compiled kernel, one-off per process: import {warm['import_s']:.2f} s + first "
          f"call {warm['first_call_s']:.2f} s with the cache warm; the first call compiles "
          f"in {cold['first_call_s']:.1f} s with the cache empty")
    per_frame = (rss["peak_mb"] - rss["before_mb"]) / rss["frames"] * 2**20 / 1024
    print(f"peak RSS, batch_generalized_forces ({rss['backend']}) on {rss['frames']:,} frames: "
          f"{rss['peak_mb']:.0f} MB ({rss['before_mb']:.0f} MB before the call; the results "
          f"are {rss['results_mb']:.0f} MB; {per_frame:.2f} kB per frame above the start) in "
          f"{rss['seconds']:.1f} s")


def main():
    leg, coupling, motion, wrench = setup()
    dyn = leg_dynamics(leg)
    cold, warm = one_off_costs()
    p = pipelines(leg, coupling, motion, wrench, dyn)
    r = rnea_alone(leg, coupling, motion, dyn)
    no_trim = child("--batched-only", _NO_TRIM)["batched"]
    rss = child("--rss")
    report(p, r, no_trim, cold, warm, rss)
    print(json.dumps({"benchmark": "inverse_dynamics", "frames": FRAMES, "repeats": REPEATS,
                      "id_us_per_frame": p["compiled"][0], "id_range": p["compiled"][1:],
                      "id_numpy_us_per_frame": p["numpy"][0],
                      "id_per_frame_path_us_per_frame": p["path"][0],
                      "id_numpy_no_trim_us_per_frame": no_trim[0],
                      "coupling_us_per_frame": p["coupling"][0],
                      "pin_rnea_loop_us_per_frame": r["loop"][0],
                      "pin_rnea_in_parallel_us_per_frame": r["parallel"][0],
                      "batch_rnea_us_per_frame": r["numpy"][0],
                      "compiled_rnea_us_per_frame": r["compiled"][0],
                      "compiled_import_s": warm["import_s"],
                      "compiled_first_call_warm_s": warm["first_call_s"],
                      "compiled_first_call_cold_s": cold["first_call_s"],
                      "rss_frames": rss["frames"], "rss_backend": rss["backend"],
                      "rss_peak_mb": rss["peak_mb"], "rss_before_mb": rss["before_mb"],
                      "goal_id_us_per_frame": 1.5}))


if __name__ == "__main__":
    if sys.argv[1:] == ["--batched-only"]:
        batched_only()
    elif sys.argv[1:] == ["--rss"]:
        peak_rss(RSS_FRAMES)
    elif sys.argv[1:] == ["--first-call"]:
        first_call()
    else:
        main()
