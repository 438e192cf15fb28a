"""Calibrate a corpus: one ``lipcal fit`` per speaker, run as Dask tasks.

The manifest is a CSV with columns ``speaker,video`` and optional
``transcript,mm_per_px``; several rows of one speaker are that speaker's
videos (fitted together by :func:`lipcal.fit.fit_videos`). Relative paths are
relative to the manifest's folder. ``transcript`` is a UTF-8 file (as
``lipcal fit --transcript``); a speaker's rows must agree on it and on
``mm_per_px`` (blank = the same as unset).

:func:`fit_corpus` submits one task per speaker to a Dask distributed
scheduler (a :class:`distributed.LocalCluster` of worker processes with one
thread each, or any scheduler address). Each task writes its speaker's
results into a hidden folder beside ``OUTDIR/<speaker>`` and renames it into
place when complete (an atomic rename), so ``OUTDIR/<speaker>/profile.json``
exists only for finished speakers and a rerun skips them. A speaker whose fit
raises a :class:`~lipcal.errors.LipcalError` (a corrupted video, too few
gestures) is recorded as failed in ``OUTDIR/summary.csv`` and the others go
on. A worker that dies mid-task loses nothing: the scheduler runs the task
again elsewhere (Dask's ``allowed-failures``, default 3). A worker that dies
after its speaker's folder is in place, before the client has the task's
answer, loses nothing either: the speaker is ``ok`` from its folder, whether
Dask reruns the task (which finds the folder) or gives up on it. A task that
raises an unexpected exception is retried ``retries`` times, then recorded as
that speaker's internal error (the others go on). If two attempts of one
speaker both finish, the second finds the folder in place and discards its
copy: one result per speaker.

Dask is imported only by :func:`fit_corpus` (the optional extra
``lipcal[corpus]``).

Examples
--------
>>> import tempfile, pathlib
>>> d = pathlib.Path(tempfile.mkdtemp())
>>> (d / "a.mp4").write_bytes(b"")
0
>>> _ = (d / "m.csv").write_text("speaker,video\\nspk1,a.mp4\\nspk1,a2.mp4\\nspk2,a.mp4\\n")
>>> [(j.speaker, len(j.videos)) for j in read_manifest(d / "m.csv")]
[('spk1', 2), ('spk2', 1)]
"""

from __future__ import annotations

import csv
import io
import json
import math
import os
import re
import shutil
import time
import uuid
from dataclasses import dataclass
from pathlib import Path

from .atomic import atomic_write_bytes, atomic_write_json
from .errors import LipcalError, ParameterError
from .speaker_results import RESULT_FILE, SUMMARY_PARAMETERS, is_finished, read_result, speaker_values
from .textfile import read_text

__all__ = ["MANIFEST_COLUMNS", "SpeakerJob", "SpeakerOutcome", "CorpusResult", "read_manifest", "fit_speaker",
           "fit_corpus", "summary_rows", "SUMMARY_PARAMETERS"]

MANIFEST_COLUMNS = ("speaker", "video", "transcript", "mm_per_px")
"""Columns a manifest may have (``speaker`` and ``video`` are required)."""

_SAFE = re.compile(r"^[A-Za-z0-9_][A-Za-z0-9_.\-]*$")


@dataclass(frozen=True)
class SpeakerJob:
    """One speaker of a manifest.

    Attributes
    ----------
    speaker : str
        Also the name of its output folder.
    videos : tuple of Path
    transcript : Path or None
    mm_per_px : float or None
    rows : tuple of int
        The manifest's line numbers (header = line 1) of its rows.
    """

    speaker: str
    videos: tuple
    transcript: Path | None = None
    mm_per_px: float | None = None
    rows: tuple = ()


@dataclass(frozen=True)
class SpeakerOutcome:
    """What one speaker's task did: ``status`` ``ok`` or ``failed``; ``fitted``: whether this run fitted it."""

    speaker: str
    status: str
    fitted: bool
    error: str = ""
    seconds: float = 0.0
    worker: str = ""


@dataclass(frozen=True)
class CorpusResult:
    """The outcome of :func:`fit_corpus`.

    Attributes
    ----------
    outcomes : tuple of SpeakerOutcome
        In manifest order.
    rows : tuple of dict
        The summary table (as written to ``summary.csv``).
    summary_csv, summary_html : Path
    population : lipcal.population.PopulationModel or None
    seconds : float
        Wall time of the run.
    notes : tuple of str
        E.g. why the population model could not be fitted.
    """

    outcomes: tuple
    rows: tuple
    summary_csv: Path
    summary_html: Path
    population: object = None
    seconds: float = 0.0
    notes: tuple = ()

    @property
    def n_fitted(self):
        """Speakers fitted successfully in this run (not reused from an earlier one)."""
        return sum(o.fitted and o.status == "ok" for o in self.outcomes)

    @property
    def n_failed(self):
        return sum(o.status == "failed" for o in self.outcomes)


# ------------------------------------------------------------- manifest
def _positive(text, where):
    try:
        x = float(text)
    except ValueError:
        raise ParameterError(f"{where}: mm_per_px {text!r} is not a number; give millimetres per pixel, "
                             "e.g. 0.36") from None
    if not math.isfinite(x) or x <= 0:
        raise ParameterError(f"{where}: mm_per_px must be a positive number, got {text!r}")
    return x


def read_manifest(path):
    """Read and validate a corpus manifest.

    Parameters
    ----------
    path : str or Path
        CSV, UTF-8, header ``speaker,video[,transcript][,mm_per_px]``.

    Returns
    -------
    tuple of SpeakerJob
        In order of first appearance. Videos are not opened here: a missing or
        broken video fails its speaker at fit time, not the whole corpus.

    Raises
    ------
    ParameterError
        Naming the line: missing columns, an unknown column, an empty field, a
        speaker name unfit for a folder, a bad ``mm_per_px``, a repeated video,
        or rows of one speaker that disagree on ``transcript`` or ``mm_per_px``.
    """
    path = Path(path)
    text = read_text(path, what="manifest", hint="give a CSV with columns speaker,video")
    reader = csv.reader(io.StringIO(text))
    try:
        header = next(reader)
    except StopIteration:
        raise ParameterError(f"manifest {path} is empty; it needs a header speaker,video") from None
    except csv.Error as exc:
        raise ParameterError(f"manifest {path}: not valid CSV ({exc})") from None
    header = [h.strip() for h in header]
    unknown = [h for h in header if h not in MANIFEST_COLUMNS]
    if unknown:
        raise ParameterError(f"manifest {path}: unknown column {unknown[0]!r}; the columns are "
                             f"{', '.join(MANIFEST_COLUMNS)}")
    for need in ("speaker", "video"):
        if need not in header:
            raise ParameterError(f"manifest {path}: no {need!r} column; the header must name speaker,video")
    if len(set(header)) != len(header):
        raise ParameterError(f"manifest {path}: a column is named twice in the header")
    base = path.parent
    jobs, seen = {}, set()
    try:
        rows = list(reader)
    except csv.Error as exc:
        raise ParameterError(f"manifest {path}: not valid CSV ({exc})") from None
    for i, row in enumerate(rows, start=2):
        where = f"manifest {path.name} line {i}"
        if not any(c.strip() for c in row):
            continue
        if len(row) != len(header):
            raise ParameterError(f"{where}: {len(row)} fields, the header has {len(header)}")
        rec = {h: c.strip() for h, c in zip(header, row)}
        spk, video = rec["speaker"], rec["video"]
        if not spk:
            raise ParameterError(f"{where}: empty speaker")
        if not _SAFE.match(spk):
            raise ParameterError(f"{where}: speaker {spk!r} cannot name a folder; use letters, digits, _ . -")
        if not video:
            raise ParameterError(f"{where}: empty video for speaker {spk!r}")
        vpath = Path(video) if Path(video).is_absolute() else base / video
        if (spk, vpath) in seen:
            raise ParameterError(f"{where}: speaker {spk!r} lists video {video!r} twice")
        seen.add((spk, vpath))
        tr = rec.get("transcript") or None
        tpath = None if tr is None else (Path(tr) if Path(tr).is_absolute() else base / tr)
        mm = _positive(rec["mm_per_px"], where) if rec.get("mm_per_px") else None
        if spk in jobs:
            j = jobs[spk]
            if j.transcript != tpath:
                raise ParameterError(f"{where}: speaker {spk!r} has another transcript than on line {j.rows[0]}; "
                                     "a speaker's videos share one transcript")
            if j.mm_per_px != mm:
                raise ParameterError(f"{where}: speaker {spk!r} has another mm_per_px than on line {j.rows[0]}; "
                                     "a speaker's videos share one scale")
            jobs[spk] = SpeakerJob(spk, j.videos + (vpath,), tpath, mm, j.rows + (i,))
        else:
            jobs[spk] = SpeakerJob(spk, (vpath,), tpath, mm, (i,))
    if not jobs:
        raise ParameterError(f"manifest {path} has no rows; add one line speaker,video per video")
    return tuple(jobs.values())


# ------------------------------------------------------------- one speaker
def _video_fit(videos, *, transcript=None, mm_per_px=None, seed=0):
    from .fit import fit_videos

    return fit_videos(list(videos), transcript=transcript, mm_per_px=mm_per_px, seed=seed)


def _write_json(path, obj):
    """``obj`` as JSON at ``path`` (atomic), its folder made if needed."""
    Path(path).parent.mkdir(exist_ok=True)
    atomic_write_json(path, obj, indent=1)


def _failure_path(outdir, speaker):
    return Path(outdir) / ".failed" / f"{speaker}.json"


def fit_speaker(job, outdir, *, seed=0, fit=None, report=True):
    """Fit one speaker and put its results in ``outdir/<speaker>`` (the Dask task).

    Parameters
    ----------
    job : SpeakerJob
    outdir : str or Path
        Must exist.
    seed : int
    fit : callable, optional
        ``fit(videos, *, transcript, mm_per_px, seed) -> lipcal.fit.FitResult``;
        default :func:`lipcal.fit.fit_videos`.
    report : bool
        Also write ``report/report.html`` (:func:`lipcal.report.write_report`).

    Returns
    -------
    SpeakerOutcome
        ``failed`` (with the one-line error) when the fit raised a LipcalError;
        a finished speaker is not fitted again.
    """
    outdir = Path(outdir)
    final = outdir / job.speaker
    if is_finished(final):
        return SpeakerOutcome(job.speaker, "ok", False)
    fit = _video_fit if fit is None else fit
    t0 = time.perf_counter()
    worker = f"{os.uname().nodename}:{os.getpid()}"
    try:
        res = fit(job.videos, transcript=job.transcript, mm_per_px=job.mm_per_px, seed=seed)
    except LipcalError as exc:
        err = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        _write_json(_failure_path(outdir, job.speaker), {"speaker": job.speaker, "error": err,
                                                         "error_type": type(exc).__name__})
        return SpeakerOutcome(job.speaker, "failed", True, err, time.perf_counter() - t0, worker)
    tmp = outdir / f".{job.speaker}.partial-{uuid.uuid4().hex[:12]}"
    tmp.mkdir()
    try:
        (tmp / "profile.json").write_bytes(res.profile.to_json().encode("utf-8"))
        if report:
            from .report import write_report

            write_report(res, tmp / "report")
        secs = time.perf_counter() - t0
        _write_json(tmp / RESULT_FILE, {"speaker": job.speaker, "videos": [str(v) for v in job.videos],
                                        "seed": seed, "seconds": secs, "worker": worker,
                                        "warnings": list(getattr(res, "warnings", ()))})
        try:
            os.rename(tmp, final)
        except OSError:
            if is_finished(final):  # another attempt of this speaker finished first: keep its result
                shutil.rmtree(tmp, ignore_errors=True)
                return SpeakerOutcome(job.speaker, "ok", False, "", secs, worker)
            if not final.exists():
                raise
            # a folder of that name that holds no finished result (not ours to delete): fail the speaker
            err = f"{final} exists but holds no finished result; move it away to fit {job.speaker}"
            _write_json(_failure_path(outdir, job.speaker), {"speaker": job.speaker, "error": err,
                                                             "error_type": "ParameterError"})
            return SpeakerOutcome(job.speaker, "failed", True, err, secs, worker)
    finally:
        if tmp.exists():
            shutil.rmtree(tmp, ignore_errors=True)
    _failure_path(outdir, job.speaker).unlink(missing_ok=True)
    return SpeakerOutcome(job.speaker, "ok", True, "", secs, worker)


# ------------------------------------------------------------- summary
def _num(x):
    return "" if x is None or not math.isfinite(x) else f"{x:.6g}"


def summary_rows(jobs, outdir, outcomes=None, *, population=None):
    """The corpus table: one dict per speaker (manifest order), every value a string.

    Columns: ``speaker, status, fitted_this_run, videos, strategy, speed_share(_lo, _hi)``, then per region
    and parameter of :data:`SUMMARY_PARAMETERS` ``<region>.<p>``, ``_lo``, ``_hi`` (95% interval), the
    region's ``force_model``, and with a population model ``<region>.<p>_pooled`` (``_lo``, ``_hi``) and
    ``<region>.<p>_narrowing`` (1 - pooled interval width / the speaker's own), then ``seconds, error``.
    """
    outdir = Path(outdir)
    by = {o.speaker: o for o in (outcomes or ())}
    rows = []
    for job in jobs:
        o = by.get(job.speaker)
        row = {"speaker": job.speaker, "status": "", "fitted_this_run": "", "videos": str(len(job.videos)),
               "strategy": "", "speed_share": "", "speed_share_lo": "", "speed_share_hi": ""}
        folder = outdir / job.speaker
        if is_finished(folder):
            prof = json.loads((folder / "profile.json").read_text("utf-8"))
            info = read_result(folder)
            vals, label, share = speaker_values(prof)
            row.update(status="ok", strategy=label, seconds=_num(info.get("seconds")), error="")
            if share:
                row.update(speed_share=_num(share[0]), speed_share_lo=_num(share[1]), speed_share_hi=_num(share[2]))
            for (r, p), v in sorted(vals.items()):
                if p == "force_model":
                    row[f"{r}.force_model"] = v
                    continue
                m, lo, hi = v if v else (None, None, None)
                row[f"{r}.{p}"], row[f"{r}.{p}_lo"], row[f"{r}.{p}_hi"] = _num(m), _num(lo), _num(hi)
                if population is not None:
                    sh = population.pooled_.get((job.speaker, r, p))
                    if sh is not None:
                        row[f"{r}.{p}_pooled"] = _num(sh[0])
                        row[f"{r}.{p}_pooled_lo"] = _num(sh[1])
                        row[f"{r}.{p}_pooled_hi"] = _num(sh[2])
                        row[f"{r}.{p}_narrowing"] = _num(sh[3])
        else:
            fail = _failure_path(outdir, job.speaker)
            err = json.loads(fail.read_text("utf-8"))["error"] if fail.is_file() else "not fitted"
            row.update(status="failed", error=err, seconds=_num(o.seconds) if o else "")
        row["fitted_this_run"] = "" if o is None else ("yes" if o.fitted else "no")
        rows.append(row)
    return rows


def _write_csv(path, rows):
    cols = []
    for r in rows:
        for k in r:
            if k not in cols:
                cols.append(k)
    cols = [c for c in cols if c not in ("seconds", "error")] + ["seconds", "error"]
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=cols, restval="", lineterminator="\n")
    w.writeheader()
    w.writerows(rows)
    atomic_write_bytes(path, buf.getvalue().encode("utf-8"))


# ------------------------------------------------------------- the corpus
def _task_outcome(future, speaker, outdir):
    """The outcome of a speaker's task in this run, from its future or from the speaker's folder.

    Parameters
    ----------
    future : distributed.Future
        The finished task (:func:`fit_speaker` for ``speaker``).
    speaker : str
    outdir : Path

    Returns
    -------
    SpeakerOutcome
        The task's own when it fitted the speaker or its fit failed; ``ok`` and fitted, with the seconds and
        worker of the attempt that wrote them, when the speaker's results are in place although the task
        raised (a worker lost too often) or a rerun of the task found them (its worker lost after the
        rename); ``failed`` as an internal error when the task raised and left no results.
    """
    o = error = None
    try:
        o = future.result()
    except Exception as exc:  # a fault in the fit (after retries) or a worker lost too often
        error = exc
    if o is not None and o.fitted and o.status == "ok":
        return o
    folder = outdir / speaker
    if is_finished(folder):  # written atomically by an attempt of this run: the speaker is done, whatever the task says
        _failure_path(outdir, speaker).unlink(missing_ok=True)
        info = read_result(folder)
        return SpeakerOutcome(speaker, "ok", True, "", float(info.get("seconds", 0.0)), str(info.get("worker", "")))
    if o is not None:
        return o
    err = f"internal error ({type(error).__name__}: {str(error).splitlines()[0] if str(error) else ''})"
    _write_json(_failure_path(outdir, speaker), {"speaker": speaker, "error": err,
                                                 "error_type": type(error).__name__})
    return SpeakerOutcome(speaker, "failed", True, err)


def _client(scheduler, workers):
    try:
        from distributed import Client, LocalCluster
    except ImportError:
        raise ParameterError("fit-corpus needs Dask distributed: pip install 'lipcal[corpus]'") from None
    if scheduler is not None:
        try:
            return Client(scheduler, timeout="20s"), None
        except (OSError, TimeoutError) as exc:
            raise ParameterError(f"cannot reach the Dask scheduler {scheduler}: {exc}") from None
    try:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True, dashboard_address=None)
    except (RuntimeError, OSError) as exc:
        raise ParameterError(f"cannot start a local Dask cluster of {workers} workers ({exc}); from Python, call "
                             "fit_corpus in a script guarded by if __name__ == '__main__'") from None
    return Client(cluster), cluster


def fit_corpus(manifest, outdir, *, scheduler=None, workers=2, seed=0, population=False, fit=None, report=True,
               retries=2, progress=None):
    """Fit every speaker of a manifest on Dask; write per-speaker results and the corpus summary.

    Parameters
    ----------
    manifest : str, Path or sequence of SpeakerJob
        See :func:`read_manifest`.
    outdir : str or Path
        Created if missing (its parent must exist).
    scheduler : str, optional
        Address of a running Dask scheduler (``tcp://host:8786``); default: a
        LocalCluster of ``workers`` processes, one thread each.
    workers : int
    seed : int
        Seed of every speaker's sampler.
    population : bool
        Also fit :class:`lipcal.population.PopulationModel` over the fitted
        speakers and add pooled intervals and their narrowing to the summary.
    fit : callable, optional
        Per-speaker fit (see :func:`fit_speaker`); must be importable on the workers.
    report : bool
        Per-speaker HTML reports.
    retries : int
        Reruns of a task that raised an unexpected exception.
    progress : callable, optional
        ``progress(outcome, done, total)`` after each speaker.

    Returns
    -------
    CorpusResult
    """
    jobs = tuple(manifest) if not isinstance(manifest, (str, Path)) else read_manifest(manifest)
    if not jobs or not all(isinstance(j, SpeakerJob) for j in jobs):
        raise ParameterError("give a manifest path or a non-empty sequence of SpeakerJob")
    if scheduler is None and (not isinstance(workers, int) or workers < 1):
        raise ParameterError(f"workers must be a positive integer, got {workers!r}")
    outdir = Path(outdir)
    if not outdir.exists():
        if not outdir.parent.is_dir():
            raise ParameterError(f"cannot create {outdir}: {outdir.parent} does not exist")
        outdir.mkdir()
    if not outdir.is_dir():
        raise ParameterError(f"{outdir} is not a folder; give a folder for the corpus results")
    for stale in outdir.glob(".*.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    (outdir / ".failed").mkdir(exist_ok=True)
    t0 = time.perf_counter()
    outcomes = {j.speaker: SpeakerOutcome(j.speaker, "ok", False) for j in jobs if is_finished(outdir / j.speaker)}
    todo = [j for j in jobs if j.speaker not in outcomes]
    done = len(outcomes)
    if progress is not None:
        for o in outcomes.values():
            progress(o, done, len(jobs))
    if todo:
        from distributed import as_completed

        client, cluster = _client(scheduler, workers)
        try:
            futs = {client.submit(fit_speaker, j, str(outdir.resolve()), seed=seed, fit=fit, report=report,
                                  key=f"lipcal-speaker-{j.speaker}-{uuid.uuid4().hex[:8]}", retries=retries,
                                  pure=False): j
                    for j in todo}
            # on this client's own loop: by default as_completed tracks futures on the caller's current client,
            # whose other event loop then breaks the gather of a result lost with its worker
            for fut in as_completed(list(futs), loop=client.loop):
                o = _task_outcome(fut, futs[fut].speaker, outdir)
                outcomes[o.speaker] = o
                done += 1
                if progress is not None:
                    progress(o, done, len(jobs))
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    for stale in outdir.glob(".*.partial-*"):
        shutil.rmtree(stale, ignore_errors=True)
    ordered = tuple(outcomes[j.speaker] for j in jobs)
    pop, notes = None, []
    if population:
        from .population import PopulationModel, speaker_table

        table = speaker_table(jobs, outdir)
        try:
            pop = PopulationModel().fit(table)
        except LipcalError as exc:
            notes.append(f"population model not fitted: {exc}")
    rows = summary_rows(jobs, outdir, ordered, population=pop)
    csv_path = outdir / "summary.csv"
    _write_csv(csv_path, rows)
    from .report_corpus import write_corpus_report

    html_path = write_corpus_report(rows, outdir, population=pop)
    return CorpusResult(outcomes=ordered, rows=tuple(rows), summary_csv=csv_path, summary_html=html_path,
                        population=pop, seconds=time.perf_counter() - t0, notes=tuple(notes))
