"""One trial of a subject: inverse dynamics, moment arms and static optimisation (quadriceps
only and the full set) of an OpenSim IK motion under its ground reactions, as one report.

``kneeopt report trial`` writes a directory, as a whole (temporary sibling, renamed at the end):

* ``summary.md`` and ``index.html``: peak knee moments (N·m and N·m/kg), peak quadriceps force
  (N and body weights) in both models, the co-contraction increase, the frames where a muscle
  is at full activation, the reserves used, and how every input column was used;
* figures against time and knee flexion (``--format png|svg|pdf``);
* CSVs (``torques.csv``, ``residuals.csv``, ``moment_arms.csv``, ``lengths.csv``,
  ``forces_<model>.csv``, ``activations_<model>.csv``, ``solver_<model>.csv``) and OpenSim
  ``.sto`` files (``torques.sto`` labelled as OpenSim's InverseDynamicsTool, and
  ``forces_<model>.sto`` / ``activations_<model>.sto`` as its StaticOptimization);
* ``run.json``: the inputs, the subject, the column accounting and the headline numbers;
* ``subject/``: the scaled leg when the trial was run from ``--mass``/``--height``.
"""

from __future__ import annotations

import json
import shutil
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from kneeopt import __version__
from kneeopt.coordinates import is_translational
from kneeopt.io.tables import (check_output_directory, replace_directory_atomic,
                               write_csv_atomic, write_opensim_table)
from kneeopt.leg.inverse_dynamics import InverseDynamicsResult, inverse_dynamics
from kneeopt.leg.model import GRAVITY
from kneeopt.muscles.moment_arms import MuscleKinematics, muscle_kinematics
from kneeopt.muscles.static_optimization import QUADRICEPS, static_optimization
from kneeopt.reports import style
from kneeopt.reports.html import write_index_html
from kneeopt.reports.inverse_dynamics_report import (residual_table, torque_sto_columns,
                                                     torque_table)
from kneeopt.progress import Progress
from kneeopt.reports.static_optimization_report import (activation_table, force_table,
                                                        solver_text, summary, write_so_sto)

MODELS = ("quad", "full")

#: A reserve torque above this (N·m) counts as "used" in the summary.
RESERVE_USED_NM = 0.5


@dataclass(frozen=True)
class TrialResult:
    """Everything computed for one trial (SI).

    Attributes
    ----------
    inverse_dynamics : InverseDynamicsResult
    kinematics : MuscleKinematics
        Lengths and moment arms of every muscle along the motion.
    so : dict[str, SOResult]
        Static optimisation per model (``'quad'``, ``'full'``).
    flexion : ndarray (N,)
        Knee flexion, rad.
    """

    inverse_dynamics: InverseDynamicsResult
    kinematics: MuscleKinematics
    so: dict
    flexion: np.ndarray


def run_trial(leg, paths, coupling, motion, loads, reserves=1.0, solver="batch",
              physiology="linear", progress=True) -> TrialResult:
    """Inverse dynamics, moment arms and both static optimisations of one trial.

    ``reserves``: reserve optimal force on each driven coordinate, N·m (None: none, and a
    frame beyond the muscles' reach is an error saying so).
    """
    motion = motion.on(leg)
    idr = inverse_dynamics(leg, coupling, motion, loads)
    mk = muscle_kinematics(paths, coupling, motion.q)
    so = {}
    for m in MODELS:
        bar = Progress(f"trial: static optimisation, {m} ({solver})") if progress else None
        so[m] = static_optimization(leg, coupling, paths, motion, loads, m, physiology, solver,
                                    reserves, progress=bar)[0]
    return TrialResult(idr, mk, so, motion.column("knee_flexion"))


def headline(result: TrialResult, body_mass_kg: float) -> dict:
    """The summary numbers (module docstring); moments in N·m and N·m/kg, forces in N and body
    weights."""
    bw = body_mass_kg * float(np.linalg.norm(GRAVITY))
    k = result.inverse_dynamics.column("knee_flexion")
    out = {"body_mass_kg": body_mass_kg, "body_weight_N": bw,
           "peak_knee_extensor_moment_Nm": float(max(0.0, -k.min())),
           "peak_knee_flexor_moment_Nm": float(max(0.0, k.max())),
           "frames": int(k.size)}
    out["peak_knee_extensor_moment_Nm_per_kg"] = out["peak_knee_extensor_moment_Nm"] / body_mass_kg
    out["peak_knee_flexor_moment_Nm_per_kg"] = out["peak_knee_flexor_moment_Nm"] / body_mass_kg
    for m, res in result.so.items():
        q = res.total_force(QUADRICEPS)
        out[f"peak_quadriceps_force_{m}_N"] = float(q.max())
        out[f"peak_quadriceps_force_{m}_BW"] = float(q.max() / bw)
        out[f"mean_quadriceps_force_{m}_N"] = float(q.mean())
        out[f"saturated_frames_{m}"] = res.saturation()
        rt = np.abs(res.reserve_torque)
        out[f"reserves_{m}"] = {c: {"max_abs_Nm": float(rt[:, j].max()),
                                    "frames_over_Nm": RESERVE_USED_NM,
                                    "frames": int((rt[:, j] > RESERVE_USED_NM).sum())}
                                for j, c in enumerate(res.problem.coordinates)}
    fq, ff = (result.so[m].total_force(QUADRICEPS) for m in MODELS)
    out["co_contraction_increase_mean_percent"] = (100.0 * (ff.mean() / fq.mean() - 1.0)
                                                   if fq.mean() > 0 else float("nan"))
    out["co_contraction_increase_peak_percent"] = (100.0 * (ff.max() / fq.max() - 1.0)
                                                   if fq.max() > 0 else float("nan"))
    return out


def moment_arm_table(mk: MuscleKinematics, time, flexion, coordinates):
    """``time_s, knee_flexion_deg, <muscle>_<coordinate>_mm`` along the trial."""
    header, cols = ["time_s", "knee_flexion_deg"], [time, np.degrees(flexion)]
    for c in coordinates:
        for m in mk.muscles:
            header.append(f"{m}_{c}_mm")
            cols.append(mk.about(c)[:, mk.of(m)] * 1e3)
    return header, cols


def _summary_md(h: dict, inputs: dict, result: TrialResult) -> str:
    lines = [f"# Trial {inputs.get('trial', '')}".rstrip(), "",
             f"Motion: `{inputs['motion']}`; ground reactions: `{inputs['loads']}`; "
             f"{inputs['side']} leg; subject: {inputs['subject']}; body mass "
             f"{h['body_mass_kg']:.1f} kg; coupling: {inputs['coupling']}; {h['frames']} frames.",
             "", "| quantity | value |", "|---|---|",
             f"| peak knee extensor moment | {h['peak_knee_extensor_moment_Nm']:.1f} N·m "
             f"({h['peak_knee_extensor_moment_Nm_per_kg']:.2f} N·m/kg) |",
             f"| peak knee flexor moment | {h['peak_knee_flexor_moment_Nm']:.1f} N·m "
             f"({h['peak_knee_flexor_moment_Nm_per_kg']:.2f} N·m/kg) |"]
    for m, label in (("quad", "quadriceps only"), ("full", "all ten muscles")):
        lines.append(f"| peak quadriceps force, {label} | {h[f'peak_quadriceps_force_{m}_N']:.0f}"
                     f" N ({h[f'peak_quadriceps_force_{m}_BW']:.2f} BW) |")
    lines.append(f"| co-contraction increase of the quadriceps force (full vs quadriceps only) "
                 f"| {h['co_contraction_increase_mean_percent']:+.0f} % mean, "
                 f"{h['co_contraction_increase_peak_percent']:+.0f} % at the peak |")
    for m in MODELS:
        sat = h[f"saturated_frames_{m}"]
        per = ", ".join(f"{k} {v}" for k, v in sat["per_muscle"].items()) or "none"
        lines.append(f"| frames with a muscle at full activation, {m} | "
                     f"{sat['saturated_frames']} of {h['frames']} ({per}) |")
        used = "; ".join(f"{c}: up to {v['max_abs_Nm']:.2f} N·m, above {RESERVE_USED_NM} N·m on "
                         f"{v['frames']} frames" for c, v in h[f"reserves_{m}"].items())
        lines.append(f"| reserves used, {m} | {used} |")
    sat_full = h["saturated_frames_full"]["saturated_frames"]
    if sat_full:
        lines += ["", f"**{sat_full} frames have a muscle at full activation in the full model**:"
                  " there the forces are a capacity limit of the muscle set, not the optimiser's "
                  "choice, and the co-contraction figure is bounded by it."]
    lines += ["", "## Inputs, column by column", "", "| file | column | use | as | reason |",
              "|---|---|---|---|---|"]
    for key in ("motion_columns", "loads_columns"):
        for e in inputs.get(key, []):
            name = e.get("column") or e.get("force") or ""
            lines.append(f"| {key.split('_')[0]} | {name} | {e['use']} | {e.get('as') or ''} | "
                         f"{e.get('reason', '')} |")
    return "\n".join(lines) + "\n"


def _figures(tmp: Path, result: TrialResult, h: dict, fmt: str):
    with style.figure_style() as plt:
        return _draw(plt, tmp, result, h, fmt)


def _draw(plt, tmp, result, h, fmt):
    t, th = result.inverse_dynamics.time, np.degrees(result.flexion)
    bw = h["body_weight_N"]
    captions = {}
    # Knee moment.
    fig, ax = plt.subplots(1, 2, figsize=(style.TWO_COLUMN_IN, 2.8), layout="constrained")
    tau = result.inverse_dynamics.column("knee_flexion")
    for a, x, xl in ((ax[0], t, style.label("time", "s")),
                     (ax[1], th, style.label("knee flexion", "deg"))):
        a.plot(x, tau, color="k")
        a.axhline(0, color="0.7", lw=0.8)
        a.set_xlabel(xl)
        a.set_ylabel(style.label("knee flexion moment", "N·m"))
    name = f"fig_knee_moment.{fmt}"
    style.save_figure(fig, tmp / name, fmt)
    captions[name] = ("Net knee flexion moment by inverse dynamics (negative: extensor demand), "
                      "against time and knee flexion.")
    # Quadriceps force, both models.
    fig, ax = plt.subplots(1, 2, figsize=(style.TWO_COLUMN_IN, 2.8), layout="constrained",
                           sharey=True)
    for m, colour, label in (("quad", "#0072B2", "quadriceps only"),
                             ("full", "#D55E00", "all ten muscles")):
        q = result.so[m].total_force(QUADRICEPS)
        ax[0].plot(t, q, color=colour, label=label)
        ax[1].plot(th, q, color=colour, label=label)
    ax[0].set_xlabel(style.label("time", "s"))
    ax[1].set_xlabel(style.label("knee flexion", "deg"))
    ax[0].set_ylabel(style.label("total quadriceps force", "N"))
    sec = ax[1].secondary_yaxis("right", functions=(lambda f: f / bw, lambda b: b * bw))
    sec.set_ylabel(style.label("force", "body weights"))
    style.legend_outside(fig, ax[0].get_legend_handles_labels()[0], where="bottom", ncol=2)
    name = f"fig_quadriceps_force.{fmt}"
    style.save_figure(fig, tmp / name, fmt)
    captions[name] = "Total quadriceps force by static optimisation (min Σa²), both muscle sets."
    # Every muscle of the full model, one shared scale.
    res = result.so["full"]
    names = res.problem.muscles
    fig, ax = plt.subplots(figsize=(style.TWO_COLUMN_IN, 3.2), layout="constrained")
    for i, mname in enumerate(names):
        ax.plot(th, res.force[:, i], color=style.muscle_colour(mname),
                label=style.MUSCLE_NAMES.get(mname, mname))
    sat = res.saturated.any(axis=1)
    if sat.any():
        ax.plot(th[sat], np.zeros(sat.sum()), "|", color="k", ms=8,
                label="a muscle at full activation")
    ax.set_xlabel(style.label("knee flexion", "deg"))
    ax.set_ylabel(style.label("muscle force", "N"))
    style.legend_outside(fig, ax.get_legend_handles_labels()[0])
    name = f"fig_muscle_forces.{fmt}"
    style.save_figure(fig, tmp / name, fmt)
    captions[name] = ("Muscle forces of the full model against knee flexion (one scale for all); "
                      "ticks mark frames where a muscle is at full activation.")
    # Knee moment arms along the trial.
    mk = result.kinematics
    fig, ax = plt.subplots(figsize=(style.TWO_COLUMN_IN, 3.0), layout="constrained")
    order = np.argsort(th)
    for mname in mk.muscles:
        ax.plot(th[order], mk.about("knee_flexion")[order, mk.of(mname)] * 1e3,
                color=style.muscle_colour(mname), label=style.MUSCLE_NAMES.get(mname, mname))
    ax.axhline(0, color="0.7", lw=0.8)
    ax.set_xlabel(style.label("knee flexion", "deg"))
    ax.set_ylabel(style.label("knee flexion moment arm", "mm"))
    style.legend_outside(fig, ax.get_legend_handles_labels()[0])
    name = f"fig_moment_arms.{fmt}"
    style.save_figure(fig, tmp / name, fmt)
    captions[name] = ("Knee moment arms (r = −dL/dθ, extensors negative) of every muscle along "
                      "the trial, against knee flexion.")
    return captions


def _sto_files(tmp: Path, result: TrialResult):
    idr = result.inverse_dynamics
    write_opensim_table(tmp / "torques.sto", idr.time, torque_sto_columns(idr), False,
                        "Inverse Dynamics Generalized Forces")
    for m, res in result.so.items():
        write_so_sto(tmp, res, f"_{m}")


def report_trial(out, motion_path, loads_path, *, side="right", subject=None, mass_kg=None,
                 height_m=None, femur_length_m=None, tibia_length_m=None,
                 knee_angle_sign="positive", force_id=None, ignore=(), cutoff_hz=None,
                 coupling="passive", extrapolate="error", reserves=1.0, solver="batch",
                 physiology="linear", overwrite=False, fmt="png", progress=True,
                 load_body="foot") -> dict:
    """The whole trial pipeline: the subject (a folder from ``kneeopt scale`` or scaled here
    from ``mass_kg``/``height_m``), the motion and ground reactions in OpenSim's or kneeopt's
    formats, :func:`run_trial` and :func:`write_trial_report`. Returns the headline.

    Raises
    ------
    FileExistsError
        ``out`` exists and not ``overwrite`` (checked before anything is computed).
    KneeoptError
        Any input error, naming the file, column, option and the fix.
    """
    import tempfile

    from kneeopt import resources
    from kneeopt.errors import KneeoptError
    from kneeopt.leg.coupling import read_coupling
    from kneeopt.leg.model import load_leg
    from kneeopt.leg.motion import read_motion
    from kneeopt.muscles.moment_arms import muscle_paths
    from kneeopt.muscles.muscle_set import muscles_for_leg, read_muscle_set
    from kneeopt.opensim.ground_reactions import read_ground_reactions
    from kneeopt.reports.subject_report import scaled_subject, subject_files, write_subject

    check_output_directory(out, overwrite)
    with tempfile.TemporaryDirectory() as scratch:
        if subject is None:
            if mass_kg is None or height_m is None:
                raise KneeoptError("report trial needs the subject: --subject DIR (from "
                                   "`kneeopt scale`) or --mass KG and --height M")
            subject = Path(scratch) / "subject"
            write_subject(subject, scaled_subject(mass_kg, height_m, femur_length_m,
                                                  tibia_length_m), {"command": "report trial"})
            copy_subject, described = subject, f"scaled here from {mass_kg:g} kg, {height_m:g} m"
        else:
            copy_subject, described = None, f"`{subject}`"
            if mass_kg is None:
                mass_kg = subject_mass(subject)
        urdf, muscles = subject_files(subject, side)
        leg = load_leg(urdf)
        paths = muscle_paths(leg, muscles_for_leg(read_muscle_set(muscles), leg))
        motion = read_motion(motion_path, cutoff_hz, leg.independent, side, knee_angle_sign,
                             ignore)
        grf = read_ground_reactions(loads_path, side, force_id, load_body, leg.bodies)
        cp = read_coupling(resources.coupling_path(coupling), extrapolate)
        result = run_trial(leg, paths, cp, motion, grf.loads, reserves, solver, physiology,
                           progress)
        inputs = {"trial": Path(motion_path).stem, "motion": str(motion_path),
                  "loads": str(loads_path), "side": side, "subject": described,
                  "urdf": str(urdf), "muscles": str(muscles), "coupling": coupling,
                  "knee_angle_sign": knee_angle_sign, "force_id": force_id,
                  "lowpass_cutoff_hz": cutoff_hz, "reserves_Nm": reserves, "solver": solver,
                  "physiology": physiology, "motion_columns": list(motion.columns),
                  "loads_columns": list(grf.report)}
        return write_trial_report(out, result, inputs, mass_kg, copy_subject, overwrite, fmt)


def subject_mass(directory) -> float:
    """Body mass (kg) recorded in a subject folder's run.json (``mass_kg``, or the OpenSim
    model's ``model_mass_kg``)."""
    from kneeopt.errors import SpecimenError

    path = Path(directory) / "run.json"
    try:
        run = json.loads(path.read_text())
    except (FileNotFoundError, json.JSONDecodeError) as e:
        raise SpecimenError(f"{path}: cannot read the subject's body mass ({e}). Fix: pass "
                            "--mass KG") from None
    mass = run.get("mass_kg") or run.get("model_mass_kg") if isinstance(run, dict) else None
    if not isinstance(mass, (int, float)) or not mass > 0:
        raise SpecimenError(f"{path}: no body mass (mass_kg). Fix: pass --mass KG")
    return float(mass)


def write_trial_report(out, result: TrialResult, inputs: dict, body_mass_kg: float,
                       subject_dir=None, overwrite=False, fmt="png") -> dict:
    """Write the trial's directory (module docstring) as a whole; returns the headline."""
    fmt = style.check_format(fmt)
    h = headline(result, body_mass_kg)
    idr, mk = result.inverse_dynamics, result.kinematics
    about = [c for c in ("knee_flexion", "hip_flexion", "ankle_angle") if c in mk.coordinates]

    def write(tmp):
        write_csv_atomic(tmp / "torques.csv", *torque_table(idr))
        write_csv_atomic(tmp / "residuals.csv", *residual_table(idr))
        write_csv_atomic(tmp / "moment_arms.csv", *moment_arm_table(mk, idr.time, result.flexion,
                                                                    about))
        write_csv_atomic(tmp / "lengths.csv", ["time_s"] + [f"{m}_length_mm" for m in mk.muscles],
                         [idr.time] + [mk.length[:, i] * 1e3 for i in range(len(mk.muscles))])
        for m, res in result.so.items():
            write_csv_atomic(tmp / f"forces_{m}.csv", *force_table(res))
            write_csv_atomic(tmp / f"activations_{m}.csv", *activation_table(res))
            (tmp / f"solver_{m}.csv").write_text(solver_text(res))
        _sto_files(tmp, result)
        captions = _figures(tmp, result, h, fmt)
        (tmp / "summary.md").write_text(_summary_md(h, inputs, result))
        info = {**inputs, "headline": h, "kneeopt_version": __version__,
                "so": {m: summary(res) for m, res in result.so.items()},
                "generalized_forces": [f"{n}_{'N' if is_translational(n) else 'Nm'}"
                                       for n in idr.names]}
        (tmp / "run.json").write_text(json.dumps(info, indent=1) + "\n")
        if subject_dir is not None:
            shutil.copytree(subject_dir, tmp / "subject")
        write_index_html(tmp, captions=captions)

    replace_directory_atomic(out, write, overwrite, command="kneeopt report trial")
    return h
