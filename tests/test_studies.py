"""Studies at scale on Dask (kneeopt.studies): the same numbers in this process, on a local
cluster and on a cluster started here; resume after a SIGKILL without redoing finished
samples; failed samples recorded as rows; the three studies and their commands.

Small studies and 2 workers throughout (the machine has 2 cores)."""

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

import test_trial_inputs as ti
from kneeopt.errors import StudyError
from kneeopt.studies import engine, laxity_mc, tkr_sweep, trial_batch

ROOT = Path(__file__).resolve().parents[1]
#: The laxity study of the engine tests: 24 samples, 4 flexions x 6 loads each.
STUDY = dict(samples=24, cov=0.15, rest_mm=0.5, seed=7, flexion_deg=(0.0, 30.0, 60.0, 90.0))
#: Columns that say where and when a sample ran, not what it computed.
WHERE = ["seconds", "worker", "run"]


def numbers(df):
    """The inputs, outputs and status of a results table (not where or when)."""
    return df.drop(columns=WHERE).reset_index(drop=True)


@pytest.fixture(scope="module")
def reference(tmp_path_factory):
    """The engine study run in this process, without Dask."""
    out = tmp_path_factory.mktemp("serial") / "study"
    return laxity_mc.laxity_monte_carlo(out, **STUDY, workers=0, progress=False)


def test_serial_reference_is_a_complete_study(reference):
    res = reference.results
    assert len(res) == STUDY["samples"] and res["sample"].tolist() == list(range(24))
    assert (res["status"] == "ok").all() and (res["worker"] == "serial").all()
    doc = json.loads((reference.directory / "study.json").read_text())
    assert doc["status"] == "complete" and doc["seed"] == 7 and doc["kneeopt_version"]
    assert doc["definition"]["cov"] == 0.15 and doc["counts"]["ok"] == 24
    assert not (reference.directory / "parts").exists()
    for name in ("results.parquet", "summary.parquet", "summary.md", "fig_laxity_spread.png",
                 ".kneeopt-output"):
        assert (reference.directory / name).is_file(), name
    pd.testing.assert_frame_equal(pd.read_parquet(reference.directory / "results.parquet"),
                                  res)


def test_sample_draws_depend_on_seed_and_index_only(reference):
    small = laxity_mc.make_study(**{**STUDY, "samples": 5})
    assert [small.draw(i) for i in range(5)] == reference.results[
        small.input_columns()].head(5).to_dict("records")
    other = laxity_mc.make_study(**{**STUDY, "seed": 8})
    assert other.draw(0) != small.draw(0)
    f = reference.results[[f"stiffness_factor_{u}" for u in small.units]].to_numpy()
    assert np.all(f > 0)                             # log-normal factors, mean 1
    assert abs(np.log(f).std() - np.sqrt(np.log1p(0.15**2))) < 0.03


def test_local_cluster_equals_serial(reference, tmp_path):
    res = laxity_mc.laxity_monte_carlo(tmp_path / "local", **STUDY, workers=2, progress=False)
    assert res.workers == 2 and res.computed == 24
    assert res.results["worker"].str.startswith("tcp://").all()
    assert res.results["worker"].nunique() == 2      # both workers ran samples
    pd.testing.assert_frame_equal(numbers(res.results), numbers(reference.results))


def test_first_order_beside_monte_carlo(reference):
    s = pd.read_parquet(reference.directory / "summary.parquet")
    assert len(s) == 4 * 3 * 2 * 5
    prim = s[s["primary"]]
    assert (prim["n"] == 24).all()
    assert np.all(np.isfinite(prim[["mc_sd", "first_order_sd", "first_order_p05"]]))
    # Same order of magnitude: the linearisation is about the same knee and the same draws.
    ratio = prim["mc_sd"] / prim["first_order_sd"]
    assert ratio.between(0.2, 5.0).all(), prim[["column", "mc_sd", "first_order_sd"]]
    # The first-order percentiles are those of the linearised laxity of the same samples.
    row = prim.iloc[0]
    nom = laxity_mc.make_study(**STUDY).nominal
    res = reference.results
    F = np.column_stack([res[f"stiffness_factor_{u}"] for u in nom.units])
    D = np.column_stack([res[f"rest_offset_{u}_mm"] for u in nom.units])
    lin = nom.values[row["column"]] + (F - 1) @ nom.d_factor[row["column"]] \
        + D @ nom.d_offset[row["column"]]
    assert row["first_order_p50"] == pytest.approx(np.percentile(lin, 50))


def test_failed_samples_are_rows(tmp_path):
    # Normal stiffness factors with a coefficient of variation of 0.5: some are negative.
    res = laxity_mc.laxity_monte_carlo(tmp_path / "f", samples=8, cov=0.5, rest_mm=0.0,
                                       seed=0, distribution="normal", flexion_deg=(30.0,),
                                       tests=("AP",), workers=0, progress=False).results
    f = res[[c for c in res.columns if c.startswith("stiffness_factor_")]].to_numpy()
    negative = (f <= 0).any(axis=1)
    assert negative.any() and not negative.all()
    failed = res["status"] == "failed"
    assert failed[negative].all()
    assert res.loc[negative, "error"].str.contains("LigamentError.*stiffness").all()
    assert res.loc[failed, "AP_anterior_30deg_tibial_ap_mm"].isna().all()
    assert (res.loc[~failed, "error"] == "").all()
    doc = json.loads((tmp_path / "f" / "study.json").read_text())
    assert doc["status"] == "complete" and doc["counts"]["failed"] == int(failed.sum())


_KILLED_RUN = textwrap.dedent("""
    import sys
    from kneeopt.studies.laxity_mc import laxity_monte_carlo
    if __name__ == "__main__":
        laxity_monte_carlo(sys.argv[1], **{study}, workers=2, chunk_size=1, progress=False)
""")


def test_resume_after_sigkill_redoes_nothing(reference, tmp_path):
    out = tmp_path / "killed"
    script = tmp_path / "run.py"
    script.write_text(_KILLED_RUN.format(study=repr(STUDY)))
    p = subprocess.Popen([sys.executable, str(script), str(out)], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 120
        while len(list((out / "parts").glob("results-*.parquet"))) < 3:
            assert p.poll() is None, p.stderr.read().decode()[-2000:]
            assert time.monotonic() < deadline, "no chunk finished in 120 s"
            time.sleep(0.02)
    finally:
        os.killpg(p.pid, signal.SIGKILL)          # the study and its workers, midway
        p.wait()
    assert not (out / "results.parquet").exists(), "the study finished before the kill"
    before = pd.concat([pd.read_parquet(f) for f in (out / "parts").glob("results-*.parquet")])
    done = set(before["sample"])
    assert 3 <= len(done) < 24
    assert json.loads((out / "study.json").read_text())["status"] == "running"

    res = laxity_mc.laxity_monte_carlo(out, **STUDY, workers=2, resume=True, progress=False)
    assert res.computed == 24 - len(done)             # each missing sample once, no other
    runs = res.results.set_index("sample")["run"]
    assert (runs[sorted(done)] == 1).all() and (runs.drop(sorted(done)) == 2).all()
    kept = res.results[res.results["sample"].isin(done)]
    pd.testing.assert_frame_equal(kept.reset_index(drop=True),
                                  before.sort_values("sample")[kept.columns].reset_index(
                                      drop=True))
    pd.testing.assert_frame_equal(numbers(res.results), numbers(reference.results))
    doc = json.loads((out / "study.json").read_text())
    assert doc["status"] == "complete" and [r["run"] for r in doc["runs"]] == [1, 2]
    assert doc["runs"][1]["computed"] == 24 - len(done)
    # Resuming a complete study computes nothing.
    again = laxity_mc.laxity_monte_carlo(out, **STUDY, workers=2, resume=True, progress=False)
    assert again.computed == 0
    pd.testing.assert_frame_equal(again.results, res.results)


def test_resume_refuses_another_study(reference):
    with pytest.raises(StudyError, match=r"different study \(cov: 0\.15 there, 0\.2 now\)"):
        laxity_mc.laxity_monte_carlo(reference.directory, **{**STUDY, "cov": 0.2},
                                     workers=0, resume=True, progress=False)
    with pytest.raises(FileExistsError, match="--resume to finish"):
        laxity_mc.laxity_monte_carlo(reference.directory, **STUDY, workers=0, progress=False)


@contextlib.contextmanager
def dask_cluster(directory, *worker_args, nworkers=2):
    """A Dask scheduler and ``nworkers`` worker processes on 127.0.0.1 (``dask scheduler``,
    ``dask worker ... worker_args``), stopped on exit; yields the scheduler's address."""
    dask = str(Path(sys.executable).parent / "dask")
    info = Path(directory) / "scheduler.json"
    # The scheduler unpickles task graphs too: both import the tests' study models.
    env = {**os.environ, "PYTHONPATH": os.pathsep.join(
        filter(None, [str(ROOT / "tests"), os.environ.get("PYTHONPATH")]))}
    procs = [subprocess.Popen([dask, "scheduler", "--host", "127.0.0.1", "--port", "0",
                               "--no-dashboard", "--scheduler-file", str(info)],
                              start_new_session=True, stdout=subprocess.DEVNULL,
                              stderr=subprocess.DEVNULL, env=env)]
    try:
        deadline = time.monotonic() + 60
        while not info.is_file() or not info.read_text().strip():
            assert procs[0].poll() is None and time.monotonic() < deadline
            time.sleep(0.1)
        address = json.loads(info.read_text())["address"]
        procs.append(subprocess.Popen([dask, "worker", address, "--nworkers", str(nworkers),
                                       "--nthreads", "1", "--no-dashboard", *worker_args],
                                      start_new_session=True, cwd=directory, env=env,
                                      stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL))
        yield address
    finally:
        for p in reversed(procs):
            os.killpg(p.pid, signal.SIGTERM)
        for p in reversed(procs):
            try:
                p.wait(timeout=20)
            except subprocess.TimeoutExpired:
                os.killpg(p.pid, signal.SIGKILL)
                p.wait()


@pytest.fixture
def cluster(tmp_path):
    """A Dask scheduler and two worker processes on 127.0.0.1: its address."""
    with dask_cluster(tmp_path) as address:
        yield address


def test_existing_cluster_equals_local(reference, cluster, tmp_path):
    from distributed import Client

    res = laxity_mc.laxity_monte_carlo(tmp_path / "remote", **STUDY, scheduler=cluster,
                                       progress=False)
    assert res.engine == cluster and res.computed == 24
    pd.testing.assert_frame_equal(numbers(res.results), numbers(reference.results))
    # Each worker process built the model once, and keeps it for the next study.
    with Client(cluster, set_as_default=False) as client:
        builds = client.run(lambda dask_worker: dask_worker.plugins["kneeopt-studies"].builds)
        pids = list(client.run(os.getpid).values())
    assert sorted(builds.values()) == [1, 1], builds

    # A worker lost midway (SIGKILL): its nanny starts another, Dask runs its task again,
    # and the study has every sample, with the same numbers.
    killed = []

    def kill_one(done, total):
        if not killed and done >= 2:
            os.kill(pids[0], signal.SIGKILL)
            killed.append(pids[0])

    lost = laxity_mc.laxity_monte_carlo(tmp_path / "lost", **STUDY, scheduler=cluster,
                                        chunk_size=1, progress=kill_one)
    assert killed and lost.failed == 0 and lost.computed == 24
    pd.testing.assert_frame_equal(numbers(lost.results), numbers(reference.results))


def test_workers_with_other_versions_are_refused(tmp_path):
    """A worker whose kneeopt is another version: the study is refused before anything is
    written, naming the worker, the package and both versions; and a task reaching such a
    worker (one that joined after the check) fails instead of computing."""
    from distributed import Client

    from study_models import DoublingModel

    preload = tmp_path / "other_kneeopt.py"
    preload.write_text("import kneeopt\nkneeopt.__version__ = '0.0.0+other'\n")
    here = engine.package_versions()["kneeopt"]
    with dask_cluster(tmp_path, "--preload", str(preload), nworkers=1) as address:
        with pytest.raises(StudyError, match=rf"--scheduler {address}: 1 of 1 workers run "
                           rf"other versions .*tcp://[^:]+:\d+: kneeopt 0\.0\.0\+other "
                           rf"\(here {re.escape(here)}\).*Fix: install kneeopt"):
            laxity_mc.laxity_monte_carlo(tmp_path / "x", samples=2, scheduler=address,
                                         progress=False)
        assert not (tmp_path / "x").exists()
        with Client(address, set_as_default=False) as client:
            task = client.submit(engine.run_chunk, DoublingModel(), [0], [{"x": 1.0}], 1,
                                 engine.package_versions(), pure=False)
            with pytest.raises(StudyError, match=r"worker tcp://.* has kneeopt 0\.0\.0\+other"):
                task.result()
            # Without the client's versions (the serial path), the same task computes.
            plain = client.submit(engine.run_chunk, DoublingModel(), [0], [{"x": 1.0}], 1,
                                  pure=False)
            assert plain.result()[0][0]["y"] == 2.0


def test_version_mismatch_lists_each_package():
    want = {"kneeopt": "0.1.0", "numpy": "2.4.6", "casadi": "3.8.2"}
    assert engine.version_mismatch(want, dict(want)) == ""
    assert engine.version_mismatch(want, {**want, "numpy": "2.4.5", "casadi": None}) == (
        "numpy 2.4.5 (here 2.4.6), casadi None (here 3.8.2)")
    assert set(engine.package_versions()) >= {"kneeopt", "python", *engine.MATCHED_PACKAGES}


def test_a_chunk_that_kills_its_workers_is_split_and_only_the_killer_fails():
    """Dask's KilledWorker on a chunk (here: its worker dies on the first try, as with
    allowed-failures = 0): the engine runs the chunk's samples one by one, and only the sample
    that kills its worker again is a failed row; the others have their numbers, including a
    bystander that Dask blamed for being queued on the dying worker (with one worker and
    Dask's default worker saturation, sample 3 is: it fails without the isolated rerun)."""
    import dask

    from study_models import DoublingModel

    inputs = [{"x": float(i)} for i in range(4)]
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        eng = engine.DaskEngine(workers=1)
        try:
            done = list(eng.run(DoublingModel(crash_at=2.0), [[0, 1, 2, 3]], inputs, 1))
        finally:
            eng.close()
    assert sorted(idx for idx, _, _ in done) == [[0], [1], [2], [3]]    # split, one by one
    rows = {r["sample"]: r for _, chunk, _ in done for r in chunk}
    assert [rows[i]["status"] for i in range(4)] == ["ok", "ok", "failed", "ok"]
    assert [rows[i]["y"] for i in (0, 1, 3)] == [0.0, 2.0, 6.0]
    assert "killed every worker that ran it" in rows[2]["error"]
    assert "KilledWorker" in rows[2]["error"]


def test_unreachable_scheduler_is_named_and_nothing_written(monkeypatch, tmp_path):
    monkeypatch.setattr(engine, "CONNECT_TIMEOUT_S", 1.0)
    with pytest.raises(StudyError, match="--scheduler tcp://127.0.0.1:9: no Dask scheduler"):
        laxity_mc.laxity_monte_carlo(tmp_path / "x", samples=2, scheduler="tcp://127.0.0.1:9",
                                     progress=False)
    assert not (tmp_path / "x").exists()


def test_chunk_sizes():
    assert engine.auto_chunk_size(10_000, 64, 0.15) == 13        # about 2 s a task
    assert engine.auto_chunk_size(24, 2, 0.15) == 3              # 4 tasks per worker at least
    assert engine.auto_chunk_size(5, 2, 30.0) == 1
    assert engine.chunks_of([1, 2, 3, 4, 5], 2) == [[1, 2], [3, 4], [5]]


# --- the TKR sweep and the trial batch ---------------------------------------------------------

def test_tkr_sweep_point_equals_tkr_match(tmp_path):
    from kneeopt.implant.designs import read_designs
    from kneeopt.implant.targets import read_targets
    from kneeopt.reports.tkr_report import configuration, run_match

    # The design's own insert (50 x 30 mm): the sweep's point is kneeopt tkr match's knee.
    name, test = "high_conformity_multi_radius", "IE_internal_0"
    res = tkr_sweep.tkr_sweep(tmp_path / "tkr", name, (50.0, 50.0), (30.0, 30.0), points=1,
                              tests=[test], laxity=False, workers=0, progress=False)
    row = res.results.iloc[0]
    assert row["status"] == "ok" and row["kind"] == "CR" and row["tissue"] == "ligaments"
    m = run_match(configuration(read_designs(), name, "CR"), read_targets()[test])["nlp"]
    assert row[f"{test}_compression_N"] == pytest.approx(m.compression[m.matched - 1], rel=1e-9)
    assert row[f"{test}_followed"] == m.matched / len(m.target.load)
    assert row["conformity_sagittal_0deg"] == pytest.approx(44.0 / 50.0)
    pts = res.tables["match_points"]
    assert len(pts) == len(m.target.load)
    assert np.allclose(pts["compression_N"], m.compression, equal_nan=True)
    assert (tmp_path / "tkr" / "fig_design_space.png").stat().st_size > 10_000
    assert res.headline["pareto_front"] == [0]


def test_tkr_sweep_points_and_checks():
    s = tkr_sweep.make_sweep(sagittal_mm=(50, 80), coronal_mm=(30, 40), points=3,
                             kinds=("CR", "PS"), tissues=("ligaments", "no_pcl"))
    inputs = s.sample_inputs()
    assert len(inputs) == 9 * 3                       # PS has no PCL to remove
    assert {(i["kind"], i["tissue"]) for i in inputs} == {("CR", "ligaments"), ("CR", "no_pcl"),
                                                          ("PS", "ligaments")}
    lhs = tkr_sweep.make_sweep(points=5, sampling="lhs", seed=3).radii()
    assert lhs.shape == (5, 2) and np.array_equal(lhs, tkr_sweep.make_sweep(
        points=5, sampling="lhs", seed=3).radii())
    # Every radius in its own fifth of the range (a Latin hypercube).
    assert sorted(((lhs[:, 0] - 50) // 6).astype(int)) == [0, 1, 2, 3, 4]
    from kneeopt.implant.designs import read_designs

    with pytest.raises(StudyError, match="femoral sagittal radius of 44 mm"):
        tkr_sweep.check_design(tkr_sweep.make_sweep(sagittal_mm=(40, 60)), read_designs())
    with pytest.raises(StudyError, match="lips of radius 80 mm"):
        tkr_sweep.check_design(tkr_sweep.make_sweep(sagittal_mm=(50, 90)), read_designs())


@pytest.fixture(scope="module")
def trials(tmp_path_factory):
    """Two gait2392-style trials with ExternalLoads (one's loads through a GRF .mot), and
    one without loads."""
    d = tmp_path_factory.mktemp("cohort")
    for k in range(3):
        ti._gait2392_ik(d / f"squat{k}_ik.mot", ti._coords())
    for k in range(2):
        ti._grf_mot(d / f"squat{k}_grf.mot", ti._grf(ti.T), ti._grf(ti.T + 1.0))
    (d / "squat0_external_loads.xml").write_text(
        ti._XML.format(right="calcn_r").replace("grf.mot", "squat0_grf.mot"))
    return d


def test_trial_batch(trials, tmp_path):
    from kneeopt.reports.trial_report import report_trial

    res = trial_batch.trial_batch(tmp_path / "batch", trials, mass_kg=75.0, height_m=1.75,
                                  knee_angle_sign="negative", force_id="ground_force_",
                                  workers=0, progress=False)
    r = res.results.set_index("trial")
    assert r.loc["squat0", "status"] == "ok" and r.loc["squat1", "status"] == "ok"
    assert r.loc["squat2", "status"] == "failed"
    assert "no ground reactions beside" in r.loc["squat2", "error"]
    # The same numbers as kneeopt report trial on the same files.
    h = report_trial(tmp_path / "one", trials / "squat0_ik.mot",
                     trials / "squat0_external_loads.xml", mass_kg=75.0, height_m=1.75,
                     knee_angle_sign="negative", progress=False)
    for key in ("peak_knee_extensor_moment_Nm", "peak_quadriceps_force_full_N",
                "co_contraction_increase_mean_percent"):
        # To the static optimisation's tolerance (the quadriceps saturate: bounds active).
        assert r.loc["squat0", key] == pytest.approx(h[key], rel=1e-8)
        assert r.loc["squat1", key] == pytest.approx(h[key], rel=1e-8)     # GRF .mot read
    frames = res.tables["frames"]
    assert set(frames["trial"]) == {"squat0", "squat1"}
    assert (frames.groupby("trial").size() == len(ti.T)).all()
    assert frames["quadriceps_force_full_N"].max() == pytest.approx(
        h["peak_quadriceps_force_full_N"])
    assert (tmp_path / "batch" / "frames.parquet").is_file()


def test_trial_list_file(trials, tmp_path):
    listing = tmp_path / "cohort.csv"
    listing.write_text("trial,motion,loads,mass_kg,height_m,knee_angle_sign\n"
                       f"a,{trials / 'squat0_ik.mot'},{trials / 'squat0_external_loads.xml'},"
                       "75,1.75,negative\n")
    rows = trial_batch.find_trials(listing)
    assert [r["trial"] for r in rows] == ["a"] and rows[0]["mass_kg"] == 75.0
    with pytest.raises(StudyError, match="have no subject"):
        trial_batch.make_batch(trials)
    (tmp_path / "empty").mkdir()
    with pytest.raises(StudyError, match="no trial found"):
        trial_batch.find_trials(tmp_path / "empty")


# --- the commands -------------------------------------------------------------------------------

@pytest.fixture
def kneeopt_main(monkeypatch):
    """kneeopt's main() with the study commands (until the lead adds them to FAMILIES)."""
    import kneeopt.cli as cli
    from kneeopt.cli import studies

    if studies not in cli.FAMILIES:
        monkeypatch.setattr(cli, "FAMILIES", cli.FAMILIES + (studies,))
    return cli.main


def test_commands_help(kneeopt_main, capsys):
    for argv in (["sweep", "laxity"], ["sweep", "tkr"], ["batch", "trials"]):
        assert kneeopt_main([*argv, "--help"]) == 0
        out = capsys.readouterr().out
        for option in ("--workers", "--scheduler", "--resume", "--out", "--overwrite"):
            assert option in out, (argv, option)
    assert kneeopt_main(["sweep", "laxity", "--cov", "nan", "--out", "x"]) == 2
    assert "--cov" in capsys.readouterr().err


def test_sweep_laxity_command(kneeopt_main, tmp_path, capsys):
    out = tmp_path / "mc"
    base = ["sweep", "laxity", "--samples", "3", "--flexion", "30", "--tests", "AP",
            "--workers", "0", "--out", str(out)]
    assert kneeopt_main(base) == 0
    assert "3 samples (0 failed" in capsys.readouterr().out
    assert len(pd.read_parquet(out / "results.parquet")) == 3
    assert kneeopt_main(base) == 2
    assert "--resume to finish" in capsys.readouterr().err
    assert kneeopt_main(base + ["--resume"]) == 0
    assert "0 computed by this run" in capsys.readouterr().out
    assert kneeopt_main(base + ["--resume", "--overwrite"]) == 2
    assert kneeopt_main([*base[:-1], str(tmp_path / "x"), "--tests", "AP,XY"]) == 2
    assert "--tests AP,XY" in capsys.readouterr().err
