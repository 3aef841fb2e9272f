"""The benchmarks' common inputs: the bundled right leg, the squat coupling, the bundled squat
motion resampled to a frame count (and differentiated again, as a motion file would be), and
its ground reaction. Imported by the ``bench_*.py`` scripts, which run from this folder."""

from __future__ import annotations

import numpy as np

from kneeopt import resources
from kneeopt.leg.coupling import read_coupling
from kneeopt.leg.loads import read_loads
from kneeopt.leg.model import load_leg
from kneeopt.leg.motion import motion_from_arrays, read_motion
from kneeopt.muscles.moment_arms import muscle_paths
from kneeopt.muscles.muscle_set import read_muscle_set


def resampled(motion, frames: int):
    """``motion``'s coordinates interpolated onto ``frames`` samples over the same time span,
    differentiated again (:func:`kneeopt.leg.motion.motion_from_arrays`)."""
    t = np.linspace(motion.time[0], motion.time[-1], frames)
    return motion_from_arrays(t, {n: np.interp(t, motion.time, motion.q[:, i])
                                  for i, n in enumerate(motion.names)})


def squat_inputs(frames: int):
    """(leg, coupling, motion, loads): the bundled leg and squat coupling, the squat resampled
    to ``frames`` frames (:func:`resampled`), and the squat's loads."""
    leg = load_leg(resources.leg_urdf())
    coupling = read_coupling(resources.coupling_path("squat"))
    motion = resampled(read_motion(resources.data_file("squat_motion.csv")), frames)
    return leg, coupling, motion, read_loads(resources.data_file("squat_loads.csv"))


def bundled_paths(leg):
    """The bundled ten-muscle set resolved on ``leg``."""
    return muscle_paths(leg, read_muscle_set(resources.muscles_path()))
