"""Muscle kinematics for static optimisation: the reference against the frames-last version.

On the bundled squat resampled to 1,000 frames (the ten muscles of the bundled set, the
foot-less leg, the squat coupling), in the same run, on the same frames and with the same
number of repeats, interleaved so that a busy machine slows both alike:

* ``muscle_kinematics`` (:mod:`kneeopt.muscles.moment_arms`, the reference): lengths and
  moment arms about all ten independent coordinates;
* ``batch_muscle_kinematics`` (:mod:`kneeopt.muscles.batch_moment_arms`), the same numbers
  (checked here: max differences printed), about all ten coordinates and about the two the
  ``full`` static optimisation drives (knee and hip flexion);
* the batched static-optimisation chain as it is
  (:func:`kneeopt.muscles.batch_so.batch_static_optimization`, compiled inverse dynamics
  loaded before timing), and the chain projected with
  the reference's muscle kinematics replaced by the new one (chain − reference + new, from
  the medians).

Times are µs per frame and per muscle-frame, median [min–max] of ``REPEATS`` runs (the
machine is shared; medians and ranges, not best cases). Ends with one JSON line
``{"benchmark": "batch_moment_arms", ...}``.
"""

from __future__ import annotations

import json
import time

import numpy as np

from kneeopt.leg.batch_dynamics import leg_dynamics
from kneeopt.muscles import batch_so
from kneeopt.muscles.batch_moment_arms import batch_muscle_kinematics, moment_arm_plan
from kneeopt.muscles.moment_arms import muscle_kinematics
from kneeopt.muscles.static_optimization import MODELS

from bundled_squat import bundled_paths, squat_inputs

FRAMES, REPEATS = 1000, 21
CHAIN_GOAL_US = 10.0


def setup(frames=FRAMES):
    """Leg, coupling, paths, the squat resampled to ``frames`` frames, and its loads."""
    leg, coupling, motion, loads = squat_inputs(frames)
    return leg, coupling, bundled_paths(leg), motion.on(leg), loads


def interleaved(fns: dict, repeats=REPEATS) -> dict:
    """Seconds per call of each function: ``repeats`` rounds, each calling every function
    once (the order reversed every other round)."""
    out = {k: [] for k in fns}
    names = list(fns)
    for r in range(repeats):
        for k in (names if r % 2 == 0 else names[::-1]):
            t0 = time.perf_counter()
            fns[k]()
            out[k].append(time.perf_counter() - t0)
    return {k: np.array(v) for k, v in out.items()}


def stats(seconds, per):
    """median, min, max of ``seconds`` in µs per ``per`` units."""
    us = np.asarray(seconds) / per * 1e6
    return float(np.median(us)), float(us.min()), float(us.max())


def project(chain, reference, new):
    """Chain time with the reference kinematics replaced by the new, from the medians,
    µs per frame (quartiles of differences of independent runs would mean nothing)."""
    return float((np.median(chain) - np.median(reference) + np.median(new)) / FRAMES * 1e6)


def fmt(s):
    return f"{s[0]:7.2f} [{s[1]:.2f}–{s[2]:.2f}]"


def main():
    leg, coupling, paths, motion, loads = setup()
    q = motion.q
    n_m = len(paths.muscles.muscles)
    t0 = time.perf_counter()
    plan = moment_arm_plan(paths, coupling)
    plan_ms = (time.perf_counter() - t0) * 1e3
    driven = MODELS["full"][1]
    ref = muscle_kinematics(paths, coupling, q)
    new = batch_muscle_kinematics(plan, coupling, q)
    d_len = float(np.abs(ref.length - new.length).max())
    d_arm = float(np.abs(ref.moment_arm - new.moment_arm).max())
    dyn = leg_dynamics(leg)
    fns = {
        "reference (muscle_kinematics, 10 coordinates)": lambda: muscle_kinematics(
            paths, coupling, q),
        "batch_muscle_kinematics, 10 coordinates": lambda: batch_muscle_kinematics(
            plan, coupling, q),
        f"batch_muscle_kinematics, {len(driven)} driven": lambda: batch_muscle_kinematics(
            plan, coupling, q, driven),
        "SO chain (batch_static_optimization)": lambda: batch_so.batch_static_optimization(
            leg, coupling, paths, motion, loads, "full", dynamics=dyn, backend="compiled")}
    for f in fns.values():
        f()
    sec = interleaved(fns)
    names = list(fns)
    ref_s, all_s, drv_s, chain_s = (sec[k] for k in names)
    # Projected chain: the medians, the reference swapped for the new.
    proj_all, proj_drv = (project(chain_s, ref_s, x) for x in (all_s, drv_s))

    print(f"muscle kinematics of {n_m} muscles, {FRAMES} frames of the bundled squat "
          f"(foot-less leg, squat coupling); µs, median [min–max] of {REPEATS} interleaved "
          f"runs; plan built once in {plan_ms:.1f} ms")
    print(f"same numbers: max |ΔL| {d_len:.1e} m, max |Δr| {d_arm:.1e} m "
          f"(wrapped flags equal: {bool(np.array_equal(ref.wrapped, new.wrapped))})")
    print(f"  {'':48s} {'per frame':>22s} {'per muscle-frame':>24s}")
    for k in names[:3]:
        print(f"  {k:48s} {fmt(stats(sec[k], FRAMES)):>22s} "
              f"{fmt(stats(sec[k], FRAMES * n_m)):>24s}   "
              f"{np.median(ref_s) / np.median(sec[k]):4.1f}x")
    print(f"  {names[3]:48s} {fmt(stats(chain_s, FRAMES)):>22s}   (with the reference)")
    print(f"  {'SO chain projected, new kinematics (10 coords)':48s} {proj_all:7.2f}"
          "   (chain − reference + new, medians)")
    print(f"  {'SO chain projected, new kinematics (driven)':48s} {proj_drv:7.2f}")
    print(f"goal <= {CHAIN_GOAL_US:g} µs per frame for the whole chain (projected, median): "
          f"{'met' if proj_all <= CHAIN_GOAL_US else 'NOT met'} ({proj_all:.2f})")
    print(json.dumps({
        "benchmark": "batch_moment_arms", "frames": FRAMES, "muscles": n_m,
        "repeats": REPEATS, "plan_ms": plan_ms,
        "max_length_difference_m": d_len, "max_moment_arm_difference_m": d_arm,
        "reference_us_per_frame": stats(ref_s, FRAMES)[0],
        "reference_us_per_frame_range": stats(ref_s, FRAMES)[1:],
        "batch_us_per_frame": stats(all_s, FRAMES)[0],
        "batch_us_per_frame_range": stats(all_s, FRAMES)[1:],
        "batch_driven_us_per_frame": stats(drv_s, FRAMES)[0],
        "reference_us_per_muscle_frame": stats(ref_s, FRAMES * n_m)[0],
        "batch_us_per_muscle_frame": stats(all_s, FRAMES * n_m)[0],
        "speedup": float(np.median(ref_s) / np.median(all_s)),
        "so_chain_us_per_frame": stats(chain_s, FRAMES)[0],
        "so_chain_us_per_frame_range": stats(chain_s, FRAMES)[1:],
        "so_chain_projected_us_per_frame": proj_all,
        "so_chain_projected_driven_us_per_frame": proj_drv,
        "goal_so_chain_us_per_frame": CHAIN_GOAL_US}))


if __name__ == "__main__":
    main()
