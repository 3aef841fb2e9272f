"""Static-optimisation output files: activations, forces and the solver's per-frame record."""

from __future__ import annotations

import numpy as np

from kneeopt.io.json_files import dumps
from kneeopt.io.tables import replace_directory_atomic, write_csv_atomic, write_opensim_table
from kneeopt.muscles.static_optimization import SOResult


def activation_table(res: SOResult):
    """``time_s, knee_flexion_deg, <muscle>_activation..., reserve_<coordinate>_control``."""
    p = res.problem
    header = ["time_s", "knee_flexion_deg"] + [f"{m}_activation" for m in p.muscles]
    cols = [p.time, np.degrees(p.flexion)] + [res.activation[:, i] for i in range(len(p.muscles))]
    if p.reserve_optimal is not None:
        header += [f"reserve_{c}_control" for c in p.coordinates]
        cols += [res.reserve_control[:, j] for j in range(len(p.coordinates))]
    return header, cols


def force_table(res: SOResult):
    """``time_s, knee_flexion_deg, <muscle>_N..., reserve_<coordinate>_Nm``."""
    p = res.problem
    f = res.force
    header = ["time_s", "knee_flexion_deg"] + [f"{m}_N" for m in p.muscles]
    cols = [p.time, np.degrees(p.flexion)] + [f[:, i] for i in range(len(p.muscles))]
    if p.reserve_optimal is not None:
        header += [f"reserve_{c}_Nm" for c in p.coordinates]
        cols += [res.reserve_torque[:, j] for j in range(len(p.coordinates))]
    return header, cols


def solver_text(res: SOResult) -> str:
    """solver.csv: status, iterations, our KKT residuals and the muscles at full activation
    (space-separated, empty when none) per frame."""
    p = res.problem
    rows = ["time_s,knee_flexion_deg,status,iterations,equality_residual_Nm,stationarity,"
            "bound_violation,complementarity,solve_time_us,saturated_muscles"]
    sat = res.saturated
    for i in range(len(p.time)):
        names = " ".join(m for j, m in enumerate(p.muscles) if sat[i, j])
        rows.append(f"{p.time[i]:.6g},{np.degrees(p.flexion[i]):.6g},{res.status[i]},"
                    f"{res.iterations[i]},{res.equality_residual[i]:.3e},"
                    f"{res.stationarity[i]:.3e},{res.bound_violation[i]:.3e},"
                    f"{res.complementarity[i]:.3e},{res.solve_time[i] * 1e6:.1f},{names}")
    return "\n".join(rows) + "\n"


def summary(res: SOResult) -> dict:
    """Headline numbers of one run (for run.json and the console)."""
    from kneeopt.muscles.static_optimization import QUADRICEPS

    q = res.total_force(QUADRICEPS)
    out = {"solver": res.solver, "frames": int(len(res.problem.time)),
           "muscles": list(res.problem.muscles), "coordinates": list(res.problem.coordinates),
           "statuses": sorted(set(res.status)),
           "max_equality_residual_Nm": float(res.equality_residual.max()),
           "max_stationarity": float(res.stationarity.max()),
           "mean_iterations": float(res.iterations.mean()),
           "mean_solve_time_us": float(res.solve_time.mean() * 1e6),
           "peak_quadriceps_force_N": float(q.max()), "mean_quadriceps_force_N": float(q.mean()),
           **res.saturation()}
    if res.problem.reserve_optimal is not None:
        out["reserve_optimal_force_Nm"] = res.problem.reserve_optimal.tolist()
        out["max_abs_reserve_torque_Nm"] = np.abs(res.reserve_torque).max(axis=0).tolist()
    return out


def write_static_optimization(out, res: SOResult, inputs: dict, overwrite=False,
                              sto=False) -> dict:
    """Write activations.csv, forces.csv, solver.csv and run.json into directory ``out``, as a
    whole (:func:`kneeopt.io.tables.replace_directory_atomic`); with ``sto`` also
    ``activations.sto`` and ``forces.sto`` labelled by actuator as OpenSim's
    StaticOptimization writes them (reserves as ``reserve_<coordinate>``)."""
    info = {**inputs, **summary(res)}
    text, run = solver_text(res), dumps(info, "run.json", indent=1)

    def write(tmp):
        write_csv_atomic(tmp / "activations.csv", *activation_table(res))
        write_csv_atomic(tmp / "forces.csv", *force_table(res))
        (tmp / "solver.csv").write_text(text)
        if sto:
            write_so_sto(tmp, res)
        (tmp / "run.json").write_text(run)

    replace_directory_atomic(out, write, overwrite, "kneeopt so")
    return info


def write_so_sto(tmp, res: SOResult, suffix: str = ""):
    """``activations{suffix}.sto`` and ``forces{suffix}.sto`` in directory ``tmp``, as
    OpenSim's StaticOptimization writes them (reserves as ``reserve_<coordinate>`` columns:
    their controls, and their torques in N·m or N)."""
    p = res.problem
    act = {m: res.activation[:, i] for i, m in enumerate(p.muscles)}
    frc = {m: res.force[:, i] for i, m in enumerate(p.muscles)}
    if p.reserve_optimal is not None:
        for j, c in enumerate(p.coordinates):
            act[f"reserve_{c}"] = res.reserve_control[:, j]
            frc[f"reserve_{c}"] = res.reserve_torque[:, j]
    write_opensim_table(tmp / f"activations{suffix}.sto", p.time, act, False,
                        "Static Optimization activations")
    write_opensim_table(tmp / f"forces{suffix}.sto", p.time, frc, False,
                        "Static Optimization forces")


#: The progress display lives in kneeopt.progress; kept here for earlier imports.
from kneeopt.progress import Progress  # noqa: E402,F401
