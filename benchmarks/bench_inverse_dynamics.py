"""Inverse-dynamics time per frame on the bundled squat resampled to 1,000 frames.

Prints µs per frame for the whole coupled pipeline (coupling evaluation, RNEA with the ground
reaction, projection Gᵀτ) and, measured in the same run, for bare Pinocchio RNEA calls on the
same configurations as a baseline. Goal: ≤ 10 µs per frame including the coupling. Timings
are the best of several repeats (shared machines are noisy).
"""

from __future__ import annotations

import time

import numpy as np
import pinocchio as pin

from kneeopt import resources
from kneeopt.leg.coupling import read_coupling
from kneeopt.leg.inverse_dynamics import coupled_state, generalized_forces
from kneeopt.leg.loads import read_loads
from kneeopt.leg.model import load_leg
from kneeopt.leg.motion import motion_from_arrays, read_motion

FRAMES, REPEATS = 1000, 7


def best(fn):
    ts = []
    for _ in range(REPEATS):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def main():
    leg = load_leg(resources.leg_urdf())
    coupling = read_coupling(resources.coupling_path("squat"))
    m = read_motion(resources.data_file("squat_motion.csv"))
    loads = read_loads(resources.data_file("squat_loads.csv"))
    t = np.linspace(m.time[0], m.time[-1], FRAMES)
    coords = {n: np.interp(t, m.time, m.q[:, i]) for i, n in enumerate(m.names)}
    motion = motion_from_arrays(t, coords)
    wrench = loads.wrench_at_origin(t)
    data = leg.create_data()

    full = best(lambda: generalized_forces(leg, coupling, motion.q, motion.qd, motion.qdd,
                                           wrench, "tibia", data))
    st = coupled_state(leg, coupling, motion.q, motion.qd, motion.qdd)

    def bare():
        for i in range(FRAMES):
            pin.rnea(leg.model, data, st.q[i], st.v[i], st.a[i])

    base = best(bare)
    coup = best(lambda: coupled_state(leg, coupling, motion.q, motion.qd, motion.qdd))
    print(f"frames: {FRAMES}, model nq={leg.model.nq}")
    print(f"coupled inverse dynamics with ground reaction: {full / FRAMES * 1e6:.2f} us/frame "
          f"(goal <= 10 us/frame)")
    print(f"  of which coupling (vectorised splines):     {coup / FRAMES * 1e6:.2f} us/frame")
    print(f"baseline: bare pin.rnea loop, same frames:     {base / FRAMES * 1e6:.2f} us/frame")
    print(f"ratio full / baseline: {full / base:.2f}")


if __name__ == "__main__":
    main()
