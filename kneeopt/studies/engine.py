"""The study engine: a study's samples in chunks on Dask, written as they finish, resumable.

A *study* (:mod:`~kneeopt.studies.laxity_mc`, :mod:`~kneeopt.studies.tkr_sweep`,
:mod:`~kneeopt.studies.trial_batch`) has two parts:

* its **model** — a small, picklable, immutable description of what one sample runs
  (``definition()``, ``setup()``, ``evaluate(context, inputs)``), the only part shipped to the
  workers. ``setup()`` builds the expensive objects (kinetostatic knee, compiled CasADi
  functions and their workspace, designs, legs); each worker process builds them once per
  model and keeps them in its :class:`StudyCache`, a ``WorkerPlugin`` held by the worker
  (``distributed.get_worker().plugins``), keyed by the model's definition. No CasADi object
  crosses the network, and kneeopt keeps no module-global state;
* its **sampling**, which stays on the client — ``kind`` (its name in study.json),
  ``definition()`` (everything that changes a number, for ``study.json``), ``sample_inputs()``
  (every sample's inputs as a dict of scalars, drawn up front from the seed and the sample's
  index, so a sample's numbers do not depend on which worker, how many workers, or which run
  computes it), ``input_columns()``, ``tables`` (names of further per-sample tables the
  model's ``evaluate`` returns beside its outputs), ``cost_hint_s`` (seconds per sample, for
  the chunk size) and ``finish(directory, results, tables)`` (summaries and figures; returns
  the headline).

:func:`run_study` submits chunks of samples (:func:`auto_chunk_size`: about
:data:`TARGET_TASK_S` seconds each, so Dask's per-task cost of a few milliseconds stays below
1 %, and at least :data:`CHUNKS_PER_WORKER` chunks per worker for balance), writes every
finished chunk as a Parquet part (:mod:`~kneeopt.studies.results`), and merges the parts when
all are in. A sample that raises is a row with ``status='failed'`` and its error; a worker
lost while running a chunk is replaced by Dask and its chunk run again, and a chunk that keeps
killing workers (Dask's ``KilledWorker``) is split into single samples, and those still
blamed run again one at a time at the end, so that only the one that kills them is recorded
as failed. Interrupted (Ctrl-C, SIGTERM, a kill), the study keeps
its finished chunks: ``resume=True`` runs only the samples missing.

Engines: ``workers=N`` (default: the cores this process may use) starts a ``LocalCluster`` of
N worker processes with one thread each (the solvers hold the GIL, and one BLAS thread each,
as Dask's nanny sets); ``scheduler="tcp://HOST:PORT"`` runs on an existing cluster (``dask
scheduler``, ``dask worker``) whose workers can import kneeopt at this version and read the
study's input files (the same paths: a shared filesystem; the versions of kneeopt and of
:data:`MATCHED_PACKAGES` are checked on every worker at the start and by every task, and a
mismatch is refused, naming the worker and the package); ``workers=0`` runs in this process
without Dask (the reference for the others, and for debugging). A script that starts a
``LocalCluster`` must guard its top level with ``if __name__ == "__main__":`` (Dask starts its
workers by spawning Python processes that import the script's main module).
"""

from __future__ import annotations

import datetime
import hashlib
import json
import logging
import math
import os
import shutil
import sys
import time
import uuid
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path

from distributed.diagnostics.plugin import WorkerPlugin

from kneeopt import __version__
from kneeopt.errors import StudyError
from kneeopt.reports.html import write_index_html
from kneeopt.studies import results as files

#: Wall time one task (chunk) should take, s: Dask's own cost per task (scheduling,
#: serialisation, a round trip; ``benchmarks/bench_studies.py`` measures it) is then small.
TARGET_TASK_S = 2.0
#: Chunks per worker at least, so that an uneven chunk does not leave workers idle at the end.
CHUNKS_PER_WORKER = 4
#: Name of the worker plugin holding each worker's models.
PLUGIN_NAME = "kneeopt-studies"
#: study.json is rewritten (with the counts so far) at most this often while a study runs, s.
SAVE_EVERY_S = 5.0
#: How long a scheduler is tried before it is reported unreachable, s.
CONNECT_TIMEOUT_S = 10.0
#: How long a scheduler without workers is waited for, s.
WAIT_FOR_WORKERS_S = 60.0
#: Distributions whose versions every worker must share with the client: each changes the
#: numbers (kneeopt's model, its solvers, their arithmetic), so a worker with another
#: version would break "the same seed gives the same numbers".
MATCHED_PACKAGES = ("pin", "casadi", "proxsuite", "numpy", "scipy")


def model_key(model) -> str:
    """The cache key of a study's model: a hash of its definition (JSON, sorted keys)."""
    text = json.dumps(model.definition(), sort_keys=True, default=str)
    return f"{type(model).__name__}-{hashlib.sha256(text.encode()).hexdigest()[:16]}"


class StudyCache(WorkerPlugin):
    """A worker process's built models, by :func:`model_key` (at most ``size``, least
    recently used dropped first).

    Registered on every worker of a cluster by :func:`run_study` (``Client.register_plugin``;
    workers that join later get it too); used in-process without Dask (``workers=0``).

    Parameters
    ----------
    size : int
        Models kept at once (a long-lived cluster serving several studies keeps the latest).
    """

    name = PLUGIN_NAME

    def __init__(self, size: int = 2):
        self.size = size
        self._contexts = OrderedDict()
        #: Models built by this process so far (each costs a ``setup()``).
        self.builds = 0
        self._versions = None

    def setup(self, worker):
        """Called by the worker when the plugin is registered: nothing is built yet."""

    def teardown(self, worker):
        """Drop every model (the worker closes, or the plugin is replaced)."""
        self._contexts.clear()

    def context(self, model):
        """``model.setup()``, built on the first call for this model and kept."""
        key = model_key(model)
        if key in self._contexts:
            self._contexts.move_to_end(key)
            return self._contexts[key]
        context = model.setup()
        self.builds += 1
        self._contexts[key] = context
        while len(self._contexts) > self.size:
            self._contexts.popitem(last=False)
        return context

    def __len__(self):
        return len(self._contexts)

    def versions(self) -> dict:
        """This worker process's :func:`package_versions` (read once, then kept)."""
        if self._versions is None:
            self._versions = package_versions()
        return self._versions


def package_versions() -> dict:
    """{name: version} of kneeopt, Python (major.minor) and :data:`MATCHED_PACKAGES` in
    this process (None for a package that is not installed)."""
    import importlib.metadata as md
    import platform

    import kneeopt

    out = {"kneeopt": kneeopt.__version__,
           "python": ".".join(platform.python_version_tuple()[:2])}
    for name in MATCHED_PACKAGES:
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def version_mismatch(expected: dict, found: dict) -> str:
    """``'kneeopt 0.2 (here 0.1), numpy ...'`` for every package whose version in ``found``
    differs from ``expected``; ``''`` when they all agree."""
    return ", ".join(f"{name} {found.get(name)} (here {want})"
                     for name, want in expected.items() if found.get(name) != want)


def _this_worker():
    """(the Dask worker running this task, its cache), creating the cache there if the
    plugin was never registered on it."""
    from distributed import get_worker

    worker = get_worker()
    cache = worker.plugins.get(PLUGIN_NAME)
    if cache is None:
        cache = worker.plugins.setdefault(PLUGIN_NAME, StudyCache())
    return worker, cache


def run_chunk(model, indices, inputs, run: int, versions=None):
    """The Dask task: evaluate samples ``indices`` (their ``inputs``) of ``model`` on this
    worker, with its cached context. Returns (rows, tables) as :func:`evaluate_chunk`.

    ``versions`` (the client's :func:`package_versions`): a worker with other versions (one
    that joined after the study's check) raises :class:`StudyError`, so the chunk's samples
    are failed rows saying which package differs, not numbers from other code."""
    worker, cache = _this_worker()
    if versions is not None:
        differ = version_mismatch(versions, cache.versions())
        if differ:
            raise StudyError(f"worker {worker.address} has {differ}. Fix: install the "
                             "client's kneeopt and its pinned dependencies on that worker, "
                             "then run the study again with --resume --retry-failed")
    return evaluate_chunk(model, cache, indices, inputs, run, worker.address)


def evaluate_chunk(model, cache: StudyCache, indices, inputs, run: int, worker: str):
    """Evaluate each sample; a sample that raises an ``Exception`` becomes a failed row.

    Returns
    -------
    rows : list of dict
        ``sample``, the inputs, the outputs (absent when failed), :data:`results.META`.
    tables : dict
        Further table name -> columns (dict of lists), with ``sample`` and ``run``.
    """
    rows, tables = [], {}
    try:
        context, setup_error = cache.context(model), None
    except Exception as e:                      # every sample of the chunk fails with it
        context, setup_error = None, f"setting up the study on {worker}: {_describe(e)}"
    for i, inp in zip(indices, inputs):
        t0 = time.perf_counter()
        outputs, extra, error = {}, {}, setup_error
        if error is None:
            try:
                out = model.evaluate(context, inp)
                outputs, extra = out if isinstance(out, tuple) else (out, {})
            except Exception as e:
                error = _describe(e)
        rows.append({"sample": int(i), **inp, **outputs,
                     "status": "failed" if error else "ok", "error": error or "",
                     "seconds": time.perf_counter() - t0, "worker": worker, "run": int(run)})
        for name, cols in extra.items():
            n = len(next(iter(cols.values()))) if cols else 0
            t = tables.setdefault(name, {})
            for key, value in {"sample": [int(i)] * n, "run": [int(run)] * n, **cols}.items():
                t.setdefault(key, []).extend(list(value))
    return rows, tables


def _describe(e: BaseException) -> str:
    """``'TypeName: message'`` of an exception (one line)."""
    text = " ".join(str(e).split())
    return f"{type(e).__name__}: {text}" if text else type(e).__name__


def available_cores() -> int:
    """Cores this process may run on (its CPU affinity), at least 1."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except AttributeError:                      # not Linux
        return max(1, os.cpu_count() or 1)


def auto_chunk_size(samples: int, workers: int, cost_s: float) -> int:
    """Samples per task: about :data:`TARGET_TASK_S` of work at ``cost_s`` seconds a
    sample, but at least :data:`CHUNKS_PER_WORKER` tasks per worker; at least 1."""
    by_time = max(1, round(TARGET_TASK_S / max(cost_s, 1e-6)))
    by_balance = max(1, math.ceil(samples / (CHUNKS_PER_WORKER * max(workers, 1))))
    return int(max(1, min(by_time, by_balance)))


def chunks_of(indices, size: int) -> list:
    """``indices`` in consecutive lists of at most ``size``."""
    indices = list(indices)
    return [indices[k:k + size] for k in range(0, len(indices), size)]


# --- engines ----------------------------------------------------------------------------------

class SerialEngine:
    """Samples evaluated in this process, one after the other (``workers=0``)."""

    workers = 1
    address = "serial"
    dashboard = None

    def __init__(self):
        self.cache = StudyCache()

    def run(self, model, chunks, inputs, run):
        """Yield (chunk indices, rows, tables) as each chunk finishes."""
        for idx in chunks:
            rows, tables = evaluate_chunk(model, self.cache, idx, [inputs[i] for i in idx],
                                          run, "serial")
            yield idx, rows, tables

    def close(self):
        """Nothing to stop."""


class DaskEngine:
    """A Dask client: on a new ``LocalCluster`` of ``workers`` processes, or on the cluster
    of ``scheduler``. Close it with :meth:`close` (the local cluster is stopped; an existing
    cluster is left running, this study's tasks cancelled).

    Parameters
    ----------
    workers : int, optional
        Local worker processes (default :func:`available_cores`); ignored with ``scheduler``.
    scheduler : str, optional
        Address of a running scheduler, e.g. ``tcp://10.0.0.5:8786``.
    """

    def __init__(self, workers=None, scheduler=None):
        from distributed import Client, LocalCluster

        self.cluster, self.client, self.futures = None, None, []
        #: The client's package_versions() each task checks its worker against (an
        #: existing cluster only: a local cluster runs this environment).
        self.versions = None
        if scheduler:
            try:
                self.client = Client(scheduler, timeout=f"{CONNECT_TIMEOUT_S}s",
                                     set_as_default=False)
            except (OSError, TimeoutError) as e:
                raise StudyError(f"--scheduler {scheduler}: no Dask scheduler answers there "
                                 f"({_describe(e)}). Fix: start one (`dask scheduler`) and "
                                 "give its address (tcp://HOST:PORT), or leave --scheduler "
                                 "out to run on this machine") from None
            self._wait_for_workers(scheduler)
            self._check_versions(scheduler)
        else:
            n = available_cores() if workers is None else int(workers)
            dashboard = ":0" if _has_bokeh() else None
            # Errors only: Dask's warnings at a Ctrl-C (every running task "ended with
            # CancelledError") would bury the one line saying how to resume.
            self.cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                        dashboard_address=dashboard,
                                        silence_logs=logging.ERROR)
            self.client = Client(self.cluster, set_as_default=False)
        self.client.register_plugin(StudyCache(), name=PLUGIN_NAME)
        info = self.client.scheduler_info()
        self.address = info["address"] if scheduler is None else scheduler
        self.workers = max(1, len(info.get("workers", {})))
        self.dashboard = (self.client.dashboard_link
                          if "dashboard" in info.get("services", {}) else None)

    def _wait_for_workers(self, scheduler):
        try:
            self.client.wait_for_workers(1, timeout=WAIT_FOR_WORKERS_S)
        except TimeoutError:
            self.client.close()
            raise StudyError(f"--scheduler {scheduler}: the scheduler has no workers after "
                             f"{WAIT_FOR_WORKERS_S:g} s. Fix: start some with `dask worker "
                             f"{scheduler}` (in the environment where kneeopt is installed)"
                             ) from None

    def _check_versions(self, scheduler):
        """Refuse a cluster whose workers run other versions of kneeopt or of
        :data:`MATCHED_PACKAGES` than this client (Dask itself only warns)."""
        here = package_versions()
        found = self.client.run(package_versions)
        differ = {w: d for w, v in sorted(found.items()) if (d := version_mismatch(here, v))}
        if differ:
            self.client.close()
            listed = "; ".join(f"{w}: {d}" for w, d in differ.items())
            raise StudyError(f"--scheduler {scheduler}: {len(differ)} of {len(found)} workers "
                             f"run other versions than this client ({listed}). The same study "
                             "must run the same code everywhere to give the same numbers. "
                             f"Fix: install kneeopt {here['kneeopt']} with its pinned "
                             "dependencies in the workers' environment (pip install of this "
                             "checkout), then restart them") from None
        self.versions = here

    def run(self, model, chunks, inputs, run):
        """Submit every chunk; yield (chunk indices, rows, tables) as each finishes.

        A chunk whose task keeps killing workers (``KilledWorker``) is split into single
        samples. Dask blames every task that was on a dying worker, so a single sample with
        ``KilledWorker`` may be a bystander of the one that kills: such suspects run again at
        the end, one at a time with nothing else of the study on the cluster, and only a
        sample that still kills its workers then is a failed row."""
        from distributed import KilledWorker, as_completed

        tag = uuid.uuid4().hex[:8]
        pending, suspects = {}, []

        def submit(idx):
            f = self.client.submit(run_chunk, model, idx, [inputs[i] for i in idx], run,
                                   self.versions, key=f"kneeopt-{tag}-{idx[0]}-{len(idx)}",
                                   pure=False)
            self.futures.append(f)
            pending[f.key] = idx
            return f

        queue = as_completed([submit(idx) for idx in chunks], loop=self.client.loop)
        for future in queue:
            idx = pending.pop(future.key)
            try:
                rows, tables = _outcome(future, idx, inputs, run)
            except KilledWorker:
                if len(idx) > 1:
                    for i in idx:
                        queue.add(submit([i]))
                else:
                    suspects.append(idx)
                continue
            yield idx, rows, tables
        for idx in suspects:                  # alone now: only the sample itself is blamed
            future = submit(idx)
            pending.pop(future.key)
            try:
                rows, tables = _outcome(future, idx, inputs, run)
            except KilledWorker as e:
                rows, tables = _failed_rows(idx, inputs, run, f"the sample killed every "
                                            f"worker that ran it ({_describe(e)})"), {}
            yield idx, rows, tables

    def close(self):
        """Cancel this study's tasks; stop the local cluster."""
        try:
            if self.cluster is not None:        # a local cluster just stops, workers first
                self.cluster.close()
            elif self.client is not None and self.futures:
                self.client.cancel(self.futures)
        finally:
            if self.client is not None:
                self.client.close()
        self.client = self.cluster = None


def _outcome(future, idx, inputs, run):
    """(rows, tables) of a finished chunk task, its future released; a task that raised (not
    a sample: those are rows already) gives failed rows; ``KilledWorker`` propagates."""
    from distributed import KilledWorker

    try:
        return future.result()
    except KilledWorker:
        raise
    except Exception as e:              # the task itself failed (not a sample)
        return _failed_rows(idx, inputs, run, _describe(e)), {}
    finally:
        future.release()


def _failed_rows(idx, inputs, run, error):
    return [{"sample": int(i), **inputs[i], "status": "failed", "error": error,
             "seconds": math.nan, "worker": "", "run": int(run)} for i in idx]


def _has_bokeh() -> bool:
    """Whether Dask's dashboard can run (it needs bokeh)."""
    import importlib.util

    return importlib.util.find_spec("bokeh") is not None


def make_engine(workers=None, scheduler=None):
    """:class:`SerialEngine` for ``workers == 0``, else a :class:`DaskEngine`."""
    if workers is not None and (workers != int(workers) or workers < 0):
        raise StudyError(f"workers={workers}: give a whole number >= 0 (0: in this process, "
                         "without Dask)")
    if workers == 0 and not scheduler:
        return SerialEngine()
    return DaskEngine(workers, scheduler)


# --- progress ---------------------------------------------------------------------------------

class StudyProgress:
    """Samples done and failed, rate and ETA: a tqdm bar (``tqdm.auto``: the terminal or a
    notebook widget) or a ``progress(done, total)`` callable, or nothing.

    Parameters
    ----------
    progress : bool or callable
    total, done, failed : int
        Samples in the study, already done (resumed), of which failed.
    label : str
    """

    def __init__(self, progress, total, done, failed, label):
        self.callback = progress if callable(progress) else None
        self.total, self.done, self.failed = total, done, failed
        self.bar = None
        if progress is True:
            tqdm = _tqdm()

            self.bar = tqdm(total=total, initial=done, desc=label, unit="sample",
                            file=sys.stderr, mininterval=0.5, dynamic_ncols=True, smoothing=0.1)
            self.bar.set_postfix(failed=failed, refresh=False)

    def message(self, text: str):
        """A line above the bar (nothing without one)."""
        if self.bar is not None:
            self.bar.write(text, file=sys.stderr)

    def update(self, rows):
        """Count a finished chunk's ``rows``."""
        self.done += len(rows)
        self.failed += sum(r["status"] == "failed" for r in rows)
        if self.bar is not None:
            self.bar.set_postfix(failed=self.failed, refresh=False)
            self.bar.update(len(rows))
        if self.callback is not None:
            self.callback(self.done, self.total)

    def close(self):
        """Finish the bar."""
        if self.bar is not None:
            self.bar.close()
            self.bar = None


def _tqdm():
    """tqdm's notebook widget where ipywidgets can show it, else its text bar (tqdm.auto
    falls back to the text bar too, with a warning that would fill a saved notebook)."""
    import importlib.util

    if "ipykernel" in sys.modules and importlib.util.find_spec("ipywidgets") is not None:
        from tqdm.auto import tqdm
    else:
        from tqdm import tqdm
    return tqdm


# --- the study directory ------------------------------------------------------------------------

def _now() -> str:
    return datetime.datetime.now(datetime.timezone.utc).isoformat(timespec="seconds")


def _versions() -> dict:
    """The versions study.json records: :func:`package_versions`, Python's in full, and the
    engine's and the result files' libraries."""
    import importlib.metadata as md

    out = {**package_versions(), "python": sys.version.split()[0]}
    for name in ("dask", "distributed", "pyarrow", "pandas"):
        try:
            out[name] = md.version(name)
        except md.PackageNotFoundError:
            out[name] = None
    return out


def _definition_doc(study) -> dict:
    """The study's definition as stored in study.json (a JSON round trip)."""
    return json.loads(json.dumps(files._finite(study.definition()), default=str))


def check_directory(out, study, resume=False, overwrite=False):
    """Check ``out`` for ``study`` before anything is computed or written; returns the
    study.json document to resume from, or None for a new study.

    New (``resume`` False, or nothing to resume): ``out`` must be new or empty, or with
    ``overwrite`` a directory kneeopt wrote. Resumed: ``out`` must hold the same study (kind
    and definition); anything else is a :class:`~kneeopt.errors.StudyError` naming the
    difference.
    """
    from kneeopt.io.tables import check_output_directory

    out = Path(out)
    if resume and overwrite:
        raise StudyError("--resume and --overwrite together: --resume finishes the study in "
                         "--out, --overwrite replaces it. Fix: give one of them")
    doc = files.read_study_json(out) if out.is_dir() else None
    if resume and doc is not None:
        _check_same(out, doc, study.kind, _definition_doc(study))
        return doc
    if resume and out.is_dir() and any(out.iterdir()):
        raise StudyError(f"--resume: {out} holds no study.json, so there is no study to resume. "
                         "Fix: give the --out of the interrupted study, or leave --resume out "
                         "with a new --out")
    try:
        check_output_directory(out, overwrite)
    except FileExistsError:
        hint = (" or --resume to finish the study it holds" if doc is not None else "")
        raise FileExistsError(f"{out} exists; kneeopt never overwrites results. Fix: choose a "
                              f"new --out, pass --overwrite to replace it{hint}") from None
    return None


def create_directory(out, study, samples: int) -> dict:
    """Start a new study in ``out`` (checked by :func:`check_directory`): a directory kneeopt
    wrote there is removed (``overwrite``: a study is written as it runs, so that it can
    resume, not swapped in whole at the end), then the marker and study.json are written.
    Returns the study.json document."""
    out = Path(out)
    if out.is_dir() and any(out.iterdir()):
        old = Path(f"{out}.old-{uuid.uuid4().hex[:8]}")
        out.rename(old)
        shutil.rmtree(old, ignore_errors=True)
    out.mkdir(parents=True, exist_ok=True)
    files.write_marker(out)
    definition = _definition_doc(study)
    doc = {"study": study.kind, "definition": definition, "seed": definition.get("seed"),
           "samples": int(samples), "kneeopt_version": __version__,
           "versions": _versions(), "status": "running", "created": _now(), "runs": []}
    files.write_json_atomic(out / files.STUDY_JSON, doc)
    return doc


def _check_same(out, doc, kind, definition):
    if doc.get("study") != kind:
        raise StudyError(f"--resume: {out} holds a {doc.get('study')} study, not {kind}. Fix: "
                         "give that study's --out, or a new --out")
    old = doc.get("definition", {})
    keys = sorted(k for k in set(old) | set(definition) if old.get(k) != definition.get(k))
    if keys:
        diff = "; ".join(f"{k}: {old.get(k)!r} there, {definition.get(k)!r} now" for k in keys)
        raise StudyError(f"--resume: {out} holds a different study ({diff}). Fix: resume it "
                         "with the options it was started with, or choose a new --out (or "
                         "--overwrite to replace it)")


# --- running --------------------------------------------------------------------------------------

@dataclass(frozen=True)
class StudyResult:
    """A finished study.

    Attributes
    ----------
    directory : Path
    results : pandas.DataFrame
        One row per sample (the merged ``results.parquet``).
    tables : dict
        Further tables by name (DataFrames).
    headline : dict
        The study's summary numbers (also in study.json).
    computed : int
        Samples computed by this run (a resumed run computes only the missing ones).
    failed : int
        Failed samples in the whole study.
    seconds : float
        Wall time of this run.
    compute_seconds : float
        Of which from the first chunk submitted to the last one written (the engine's start
        and the summaries excluded; 0 when nothing was computed).
    workers : int
    engine : str
        ``serial``, or the scheduler's address.
    chunk_size : int
    """

    directory: Path
    results: object
    tables: dict
    headline: dict
    computed: int
    failed: int
    seconds: float
    compute_seconds: float
    workers: int
    engine: str
    chunk_size: int


def run_study(study, out, *, workers=None, scheduler=None, resume=False, overwrite=False,
              chunk_size=None, retry_failed=False, progress=True) -> StudyResult:
    """Run (or resume) ``study`` into directory ``out``.

    Parameters
    ----------
    study
        A study object (module docstring), e.g. :class:`~kneeopt.studies.laxity_mc.LaxityStudy`.
    out : str or Path
        The study's directory (:mod:`kneeopt.studies.results`).
    workers : int, optional
        Local worker processes (default: the cores available); 0: in this process, no Dask.
    scheduler : str, optional
        Address of an existing Dask scheduler (``workers`` is then ignored).
    resume : bool
        Run only the samples ``out`` lacks (``out`` must hold the same study); with nothing
        to resume, start it.
    overwrite : bool
        Replace an ``out`` that kneeopt wrote.
    chunk_size : int, optional
        Samples per task (default :func:`auto_chunk_size`).
    retry_failed : bool
        With ``resume``: compute the failed samples again too.
    progress : bool or callable
        A progress bar (True), none (False), or ``progress(done, total)``.

    Returns
    -------
    StudyResult

    Raises
    ------
    StudyError
        Options out of range, a different study in ``out``, an unreachable scheduler.
    FileExistsError
        ``out`` exists and neither ``resume`` nor ``overwrite``.
    KeyboardInterrupt
        Ctrl-C (or the CLI's SIGTERM): the finished chunks stay in ``out`` for ``resume``.
    """
    t0 = time.perf_counter()
    out = Path(out)
    if chunk_size is not None and (chunk_size != int(chunk_size) or chunk_size < 1):
        raise StudyError(f"chunk_size={chunk_size}: give a whole number >= 1 (or leave it out "
                         "for the automatic size)")
    doc = check_directory(out, study, resume, overwrite)
    inputs = study.sample_inputs()
    have = files.read_results(out) if doc is not None else files.empty_results()
    done = set(have["sample"].tolist()) if len(have) else set()
    if retry_failed and len(have):
        done -= set(have.loc[have["status"] == "failed", "sample"].tolist())
    todo = [i for i in range(len(inputs)) if i not in done]
    failed_before = int((have.loc[have["sample"].isin(done), "status"] == "failed").sum()
                        ) if len(have) else 0
    # The engine before anything is written: a scheduler that cannot be reached leaves no
    # directory behind.
    engine = make_engine(workers, scheduler) if todo else None
    try:
        if doc is None:
            doc = create_directory(out, study, len(inputs))
    except BaseException:
        if engine is not None:
            engine.close()
        raise
    run = len(doc.get("runs", [])) + 1
    record = {"run": run, "started": _now(), "computed": 0, "failed": 0}
    doc["runs"] = list(doc.get("runs", [])) + [record]
    computed, size = 0, 0
    bar = StudyProgress(progress, len(inputs), len(done), failed_before, study.kind)
    try:
        if todo:
            size = int(chunk_size or auto_chunk_size(len(todo), engine.workers,
                                                     study.cost_hint_s))
            record.update(engine=engine.address, workers=engine.workers, chunk_size=size)
            _save(out, doc, "running")
            if engine.dashboard:
                bar.message(f"Dask dashboard: {engine.dashboard}")
            saved = t_compute = time.monotonic()
            for _, rows, tables in engine.run(study.model, chunks_of(todo, size), inputs, run):
                files.write_chunk(out, uuid.uuid4().hex[:12], rows, tables)
                computed += len(rows)
                record["computed"] = computed
                record["failed"] += sum(r["status"] == "failed" for r in rows)
                bar.update(rows)
                if time.monotonic() - saved > SAVE_EVERY_S:      # for whoever watches
                    _save(out, doc, "running")
                    saved = time.monotonic()
            record["compute_seconds"] = time.monotonic() - t_compute
    except BaseException:
        bar.close()
        record.update(finished=_now(), seconds=time.perf_counter() - t0)
        _save(out, doc, "interrupted")
        raise
    finally:
        if engine is not None:
            engine.close()
    bar.close()
    return _finish(out, study, doc, record, t0, computed, engine, size)


def _save(out, doc, status):
    doc["status"] = status
    files.write_json_atomic(Path(out) / files.STUDY_JSON, doc)


def _finish(out, study, doc, record, t0, computed, engine, size) -> StudyResult:
    """Merge the parts, write the study's summaries and the final study.json."""
    results = files.order_columns(files.read_results(out), ("sample", *study.input_columns()))
    tables = {}
    for name in study.tables:
        t = files.read_table(out, name, results)
        if t is not None:
            tables[name] = t
    files.write_parquet_atomic(out / f"{files.RESULTS}.parquet", results)
    for name, t in tables.items():
        files.write_parquet_atomic(out / f"{name}.parquet", t)
    headline = study.finish(out, results, tables)
    files.remove_parts(out)
    failed = int((results["status"] == "failed").sum()) if len(results) else 0
    record.update(finished=_now(), seconds=time.perf_counter() - t0)
    doc.update(counts={"samples": int(len(results)), "ok": int(len(results) - failed),
                       "failed": failed}, headline=headline,
               files=sorted({p.name for p in Path(out).iterdir() if not p.name.startswith(".")}
                            | {"index.html"}))
    _save(out, doc, "complete")
    # The page to read the study in a browser: summary, figures, definition and files (study.json
    # as its run record); replaced on a resumed study's finish.
    write_index_html(out, run=files.STUDY_JSON, overwrite=True)
    return StudyResult(Path(out), results, tables, headline, computed, failed,
                       time.perf_counter() - t0, record.get("compute_seconds", 0.0),
                       engine.workers if engine else 0,
                       engine.address if engine else "none", size)


__all__ = ["TARGET_TASK_S", "CHUNKS_PER_WORKER", "StudyCache", "run_chunk", "evaluate_chunk",
           "auto_chunk_size", "chunks_of", "SerialEngine", "DaskEngine", "make_engine",
           "StudyProgress", "check_directory", "create_directory", "StudyResult", "run_study", "model_key",
           "available_cores"]
