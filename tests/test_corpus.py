"""fit-corpus on a Dask LocalCluster: recovery of known speakers, resume, failure isolation, killed workers.

The test corpus is built from the synthesizer at the GESTURE level: each speaker has a known profile, each
"video" of the manifest is a JSON file with the opening gestures of one synthesized passage at one rate (the
synthesizer's CV target steps and its true dynamics, with tracking-like measurement noise), fitted by
:func:`lipcal.fit.fit_from_gestures`. Fitting real videos takes ~1.5 min per speaker on this machine (tracking
and gesture cutting), too slow for the suite; the corrupted speaker's file is a real ``.mp4`` path and goes
through :func:`lipcal.fit.fit_videos`, which must fail it alone.
"""

import csv
import functools
import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest

pytest.importorskip("distributed", reason="fit-corpus needs the optional extra lipcal[corpus] (dask[distributed])")

from distributed.diagnostics.plugin import SchedulerPlugin, WorkerPlugin  # noqa: E402

from lipcal.cli import main  # noqa: E402
from lipcal.corpus import fit_corpus, fit_speaker, read_manifest  # noqa: E402
from lipcal.errors import ParameterError  # noqa: E402
from lipcal.model import viscoelastic as ve  # noqa: E402
from lipcal.profile import Estimate, Profile, default_profile  # noqa: E402

TEXT = "八百标兵奔北坡，炮兵并排北边跑。"
RATES = (117.0, 190.0, 286.0)
# (lower s, v, xi), (upper s, v, xi), force slope as a fraction of F/m at the reference rate per syl/min,
# strategy speed share (1 keep_velocity, 0 keep_amplitude)
SPEAKERS = {
    "spk1": ((5.0, 125.0, 0.27), (2.5, 62.0, 0.30), 0.0035, 1.0),
    "spk2": ((6.5, 150.0, 0.35), (3.0, 70.0, 0.38), 0.0050, 0.0),
    "spk3": ((4.0, 100.0, 0.22), (2.0, 48.0, 0.25), 0.0030, 1.0),
    "spk4": ((5.5, 130.0, 0.38), (2.8, 66.0, 0.40), 0.0040, 0.0),
    "spk5": ((4.5, 110.0, 0.31), (2.2, 55.0, 0.28), 0.0040, 1.0),
    "spk6": ((7.0, 140.0, 0.25), (3.5, 75.0, 0.33), 0.0045, 0.0),
}
NOISE = {"s": 0.08, "wn": 0.05, "xi": 0.03}  # relative sd of s and wn per gesture; absolute sd of xi


def read_rows(path):
    with open(path, newline="") as fh:
        return list(csv.DictReader(fh))


def speaker_profile(lower, upper, frac, share):
    base = default_profile().to_dict()
    ref = base["model"]["reference_rate"]
    unit = base["units"]["nonlinear_length_mm"]
    regions = {}
    for name, (s, v, xi) in (("lower_lip", lower), ("upper_lip", upper)):
        a = ve.force_per_mass_from_gesture(s=s, v=v, xi=xi, nonlinear_unit_mm=unit)
        wn = ve.natural_frequency_from_gesture(s=s, v=v, xi=xi)
        slope = frac * a
        regions[name] = {"xi": Estimate.exact(xi).to_dict(), "wn": Estimate.exact(round(wn, 4)).to_dict(),
                         "s_ref": Estimate.exact(s).to_dict(), "v_ref": Estimate.exact(v).to_dict(),
                         "force": {"model": "linear", "slope": Estimate.exact(round(slope, 4)).to_dict(),
                                   "intercept": Estimate.exact(round(a - slope * ref, 3)).to_dict(),
                                   "valid_range": [100.0, 320.0]}}
    label = "keep_velocity" if share == 1.0 else "keep_amplitude"
    base.update(regions=regions, rates=[], name="test corpus speaker",
                strategy={"label": label, "speed_share": Estimate.exact(share).to_dict(),
                          "evidence": {"method": "synthetic", "note": "test corpus"}})
    return Profile.from_dict(base)


def gesture_file(profile, rate, path, rng):
    """Opening gestures of one synthesized passage, measured with noise; returns the true region values."""
    from lipcal.synth import animate

    a = animate(TEXT, profile=profile, rate=rate, fps=30.0)
    syl = a.syllables
    gestures = []
    for g in a.gestures:
        if g.kind != "opening" or g.syllable < 0 or g.region not in a.regions:
            continue
        if abs(g.onset - syl[g.syllable].initial_end) > 1e-6:  # the CV openings that define s (CONTRACTS, S1)
            continue
        truth = a.regions[g.region]
        s = g.step * (1 + rng.normal(0, NOISE["s"]))
        wn = truth.wn * (1 + rng.normal(0, NOISE["wn"]))
        xi = float(np.clip(truth.xi + rng.normal(0, NOISE["xi"]), 0.05, 0.95))
        v = 2 * s * wn * math.sqrt(1 - xi**2) / math.pi  # v = s / (T/4), eqs. 7-8
        gestures.append({"region": g.region, "onset": g.onset, "s": s, "v": v, "wn": wn, "xi": xi})
    dur = syl[-1].end - syl[0].start
    utt = {"start": syl[0].start, "end": syl[-1].end, "syllables": len(syl), "rate": 60 * len(syl) / dur}
    path.write_text(json.dumps({"gestures": gestures, "utterance": utt}))
    return {r: a.regions[r] for r in ("upper_lip", "lower_lip")}, utt["rate"]


def fit_gesture_files(videos, *, transcript=None, mm_per_px=None, seed=0):
    """The per-speaker fit of the test corpus (runs on the Dask workers): gesture JSON, or a real video."""
    from lipcal.fit import fit_from_gestures, fit_videos
    from lipcal.gestures import Gesture
    from lipcal.rate import Utterance

    if any(Path(v).name == "bug.json" for v in videos):
        raise RuntimeError("a fault in the fitter")  # not a LipcalError: retried, then recorded as internal
    if any(str(v).endswith(".mp4") for v in videos):
        return fit_videos(videos, transcript=transcript, mm_per_px=mm_per_px, seed=seed)
    gv, uv = [], []
    for v in videos:
        d = json.loads(Path(v).read_text())
        gs = []
        for g in d["gestures"]:
            t4 = g["s"] / g["v"]
            gs.append(Gesture(g["region"], "opening", g["onset"], g["onset"] + t4, g["onset"] + 2 * t4, g["s"],
                              g["v"], g["wn"], g["xi"], 0.05, 8, dynamics="local"))
        gv.append(gs)
        u = d["utterance"]
        uv.append([Utterance(u["start"], u["end"], u["syllables"], u["rate"], "given")])
    return fit_from_gestures(gv, uv, seed=seed)


@pytest.fixture(scope="session")
def corpus(tmp_path_factory):
    """Six known speakers x three rates, one speaker whose only video is corrupted, one that trips a fault."""
    root = tmp_path_factory.mktemp("corpus")
    rng = np.random.default_rng(20090707)
    truth, lines = {}, ["speaker,video"]
    for spk, spec in SPEAKERS.items():
        prof = speaker_profile(*spec)
        truth[spk] = {"profile": prof, "rates": []}
        for rate in RATES:
            name = f"{spk}_{int(rate)}.json"
            regions, measured = gesture_file(prof, rate, root / name, rng)
            truth[spk]["rates"].append((measured, regions))
            lines.append(f"{spk},{name}")
    (root / "broken.mp4").write_bytes(b"\x00\x00\x00\x18ftypmp42" + bytes(rng.integers(0, 256, 4000, dtype=np.uint8)))
    lines.append("broken,broken.mp4")
    (root / "bug.json").write_text("{}")
    lines.append("buggy,bug.json")
    (root / "manifest.csv").write_text("\n".join(lines) + "\n")
    return root, truth


@pytest.fixture(scope="session")
def first_run(corpus, tmp_path_factory):
    root, _ = corpus
    out = tmp_path_factory.mktemp("out")
    # per-speaker HTML reports off here (~6 s each); test_fit_speaker_writes_its_folder makes one
    res = fit_corpus(root / "manifest.csv", out, workers=2, seed=0, population=True, fit=fit_gesture_files,
                     report=False)
    return out, res


def test_every_speaker_recovered(corpus, first_run):
    _, truth = corpus
    out, res = first_run
    for spk, tr in truth.items():
        prof = json.loads((out / spk / "profile.json").read_text())
        for r in ("upper_lip", "lower_lip"):
            xi = Estimate.from_dict(prof["regions"][r]["xi"])
            true_xi = tr["profile"].region(r).xi.mean
            # 36 checks (6 speakers x 2 regions x 3 kinds): the true value within 1.7 half-widths of the fit's own
            # 95% interval (~3.3 sd, a 0.1% miss chance each) keeps the family-wise false alarm near 4%.
            assert abs(xi.mean - true_xi) <= 1.7 * (xi.hi - xi.lo) / 2, (spk, r, xi, true_xi)
            recs = sorted(prof["rates"], key=lambda d: d["rate"]["mean"])
            assert len(recs) == 3, spk
            for rec, (measured, regions) in zip(recs, tr["rates"]):
                assert rec["rate"]["mean"] == pytest.approx(measured, rel=1e-6)
                for q in ("s", "v"):
                    e = Estimate.from_dict(rec[r][q])
                    assert abs(e.mean - getattr(regions[r], q)) <= 1.7 * (e.hi - e.lo) / 2, (spk, r, q, e)
    rows = read_rows(out / "summary.csv")
    assert [r["speaker"] for r in rows] == [*SPEAKERS, "broken", "buggy"]
    assert all(r["status"] == "ok" and r["error"] == "" for r in rows[:-2])
    assert (out / "summary.html").is_file() and (out / "summary_damping.png").is_file()
    assert all((out / s / "profile.json").is_file() for s in SPEAKERS)


def test_fit_speaker_writes_its_folder(corpus, tmp_path):
    root, _ = corpus
    job = read_manifest(root / "manifest.csv")[0]
    o = fit_speaker(job, tmp_path, seed=0, fit=fit_gesture_files, report=True)
    assert o.status == "ok" and o.fitted
    assert sorted(p.name for p in tmp_path.iterdir()) == [".failed", job.speaker] or \
        sorted(p.name for p in tmp_path.iterdir()) == [job.speaker]
    folder = tmp_path / job.speaker
    assert (folder / "report" / "report.html").is_file() and (folder / "result.json").is_file()
    assert Profile.from_dict(json.loads((folder / "profile.json").read_text())).strategy.label
    again = fit_speaker(job, tmp_path, seed=0, fit=fit_gesture_files)
    assert again.status == "ok" and not again.fitted


def test_corrupted_video_fails_only_its_speaker(first_run):
    out, res = first_run
    assert res.n_failed == 2 and res.n_fitted == 6
    rows = {r["speaker"]: r for r in read_rows(out / "summary.csv")}
    assert rows["broken"]["status"] == "failed" and rows["broken"]["error"]
    assert not (out / "broken").exists()
    # a fault that is not a LipcalError: retried, then recorded for its speaker only
    assert rows["buggy"]["status"] == "failed" and "RuntimeError: a fault in the fitter" in rows["buggy"]["error"]


def test_population_narrows_intervals(first_run):
    out, res = first_run
    assert res.population is not None
    rows = read_rows(out / "summary.csv")
    for row in rows[:-2]:
        for r in ("upper_lip", "lower_lip"):
            n = float(row[f"{r}.xi_narrowing"])
            assert 0.0 <= n < 1.0
            lo, hi = float(row[f"{r}.xi_pooled_lo"]), float(row[f"{r}.xi_pooled_hi"])
            own = float(row[f"{r}.xi_hi"]) - float(row[f"{r}.xi_lo"])
            assert lo < float(row[f"{r}.xi_pooled"]) < hi and hi - lo <= own * 1.05  # normal approx vs quantiles


def test_second_run_does_no_work(corpus, first_run):
    root, _ = corpus
    out, _ = first_run
    before = {p: p.stat().st_mtime_ns for p in out.glob("spk*/profile.json")}
    jobs = [j for j in read_manifest(root / "manifest.csv") if j.speaker in SPEAKERS]  # failed ones are retried
    res = fit_corpus(jobs, out, workers=1, fit=fit_gesture_files)
    assert res.n_fitted == 0 and all(not o.fitted for o in res.outcomes)
    assert {p: p.stat().st_mtime_ns for p in out.glob("spk*/profile.json")} == before


def counted_fit(videos, *, log, die_in_first_fit=None, **kw):
    """:func:`fit_gesture_files`, logging each attempt's pid; the first fit of ``die_in_first_fit`` kills its worker."""
    spk = Path(videos[0]).name.split("_")[0].removesuffix(".mp4")
    with open(Path(log) / f"{spk}.attempts", "a") as fh:
        fh.write(f"{os.getpid()}\n")
    if spk == die_in_first_fit and len((Path(log) / f"{spk}.attempts").read_text().split()) == 1:
        os.kill(os.getpid(), signal.SIGKILL)
    return fit_gesture_files(videos, **kw)


def key_speaker(key):
    """The speaker of a fit-corpus task key (``lipcal-speaker-<speaker>-<8 hex>``), else None."""
    key = str(key)
    return key[len("lipcal-speaker-"):].rsplit("-", 1)[0] if key.startswith("lipcal-speaker-") else None


def kill_now(pid):
    """SIGKILL ``pid`` and return once it can run no more code (a zombie, or reaped)."""
    import psutil

    proc = psutil.Process(pid)
    proc.kill()
    try:
        while proc.status() != psutil.STATUS_ZOMBIE:
            time.sleep(0.001)
    except psutil.NoSuchProcess:
        pass


class KillWhenWritten(WorkerPlugin):
    """Kill a worker when a victim's task has returned (its folder in place), before the scheduler hears of it."""

    def __init__(self, victims, markers):
        self.victims, self.markers = victims, markers

    def transition(self, key, start, finish, **kwargs):
        spk = key_speaker(key)
        marker = Path(self.markers) / f"killed-{spk}"
        if (start, finish) == ("executing", "memory") and spk in self.victims and not marker.exists():
            marker.write_text(f"{os.getpid()}\n")
            os.kill(os.getpid(), signal.SIGKILL)


class KillHolderWhenDone(SchedulerPlugin):
    """Kill the worker holding a victim's result the moment the scheduler has it, before any client does."""

    def __init__(self, victims, markers):
        self.victims, self.markers = victims, markers

    async def start(self, scheduler):
        self.scheduler = scheduler

    def transition(self, key, start, finish, *args, **kwargs):
        spk = key_speaker(key)
        marker = Path(self.markers) / f"killed-{spk}"
        if (start, finish) == ("processing", "memory") and spk in self.victims and not marker.exists():
            (ws,) = self.scheduler.tasks[key].who_has
            marker.write_text(f"{ws.pid}\n")
            kill_now(ws.pid)


# The worker of a victim speaker is killed at one of three moments: in its fit (Dask reruns the task, which fits
# again); after its task has returned, before the scheduler hears of it, with no rerun allowed (Dask gives up on
# the task, the folder is in place); after the scheduler has the result, before fit_corpus gathers it (Dask reruns
# the task, which finds the folder, or for the broken video fails again with its own error).
@pytest.mark.parametrize("timing,allowed_failures,victims", [
    ("computing", 3, ("spk2",)),
    ("written", 0, ("spk2",)),
    ("computed", 3, ("spk2", "broken")),
])
def test_killed_worker_loses_and_duplicates_nothing(corpus, tmp_path, timing, allowed_failures, victims):
    import dask
    from distributed import Client, LocalCluster

    root, _ = corpus
    keep = ("spk1", "spk2", "broken") if "broken" in victims else ("spk1", "spk2")
    jobs = [j for j in read_manifest(root / "manifest.csv") if j.speaker in keep]
    log, out, markers = tmp_path / "log", tmp_path / "out", tmp_path / "markers"
    log.mkdir()
    markers.mkdir()
    fit = functools.partial(counted_fit, log=str(log), die_in_first_fit="spk2" if timing == "computing" else None)
    with dask.config.set({"distributed.scheduler.allowed-failures": allowed_failures}), \
            LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None) as cluster, \
            Client(cluster) as client:  # a caller with a current Client of its own is part of the case
        client.wait_for_workers(2)
        if timing == "written":
            client.register_plugin(KillWhenWritten(victims, str(markers)))
        elif timing == "computed":
            client.register_plugin(KillHolderWhenDone(victims, str(markers)))
        res = fit_corpus(jobs, out, scheduler=cluster.scheduler_address, fit=fit, report=False)
    attempts = {j.speaker: (log / f"{j.speaker}.attempts").read_text().split() for j in jobs}
    if timing == "computing":
        assert len(attempts["spk2"]) == 2  # killed in its first fit, fitted again
    else:
        assert sorted(p.name for p in markers.iterdir()) == sorted(f"killed-{v}" for v in victims)
        assert len(attempts["spk2"]) == 1  # its folder was kept, not fitted again
        # the outcome is that of the attempt which wrote the folder
        (o,) = [o for o in res.outcomes if o.speaker == "spk2"]
        assert o.worker.endswith(f":{attempts['spk2'][0]}") and o.seconds > 0
    if "broken" in victims:
        assert len(attempts["broken"]) >= 2  # its lost result was computed again
    fitted = [s for s in keep if s != "broken"]
    expected = [(j.speaker, "ok" if j.speaker in fitted else "failed", True) for j in jobs]
    assert [(o.speaker, o.status, o.fitted) for o in res.outcomes] == expected
    assert res.n_fitted == len(fitted) and res.n_failed == len(keep) - len(fitted)
    assert sorted(p.name for p in out.iterdir() if not p.name.startswith(".")) == sorted(
        fitted + ["summary.csv", "summary.html", "summary_damping.png", "summary_force_slope.png",
                  "summary_strategies.png", "summary_wn.png"])
    assert not list(out.glob(".*.partial-*"))
    rows = read_rows(out / "summary.csv")
    assert [(r["speaker"], r["status"]) for r in rows] == [(s, st) for s, st, _ in expected]
    assert all(r["error"] == "" for r in rows if r["speaker"] in fitted)
    if "broken" in keep:  # failed with its own fit's error, not as a lost result
        (broken,) = [j for j in jobs if j.speaker == "broken"]
        alone = fit_speaker(broken, tmp_path, fit=fit_gesture_files, report=False)
        assert alone.status == "failed" and "internal error" not in alone.error
        assert rows[-1]["error"] == alone.error


@pytest.mark.parametrize("content,needle", [
    ("speaker\nspk1\n", "'video'"),
    ("speaker,video,age\nspk1,a.mp4,3\n", "unknown column 'age'"),
    ("speaker,video\n,a.mp4\n", "line 2: empty speaker"),
    ("speaker,video\nspk1,a.mp4\n../x,b.mp4\n", "line 3"),
    ("speaker,video,mm_per_px\nspk1,a.mp4,-1\n", "positive"),
    ("speaker,video,mm_per_px\nspk1,a.mp4,0.3\nspk1,b.mp4,0.4\n", "line 3"),
    ("speaker,video\nspk1,a.mp4\nspk1,a.mp4\n", "twice"),
    ("speaker,video\n", "no rows"),
    ("", "empty"),
])
def test_manifest_errors_name_the_row(tmp_path, content, needle):
    path = tmp_path / "m.csv"
    path.write_text(content)
    with pytest.raises(ParameterError, match=needle.replace("(", r"\(")):
        read_manifest(path)


def test_cli_fit_corpus_bad_manifest_is_one_line(tmp_path, capsys):
    path = tmp_path / "m.csv"
    path.write_text("speaker,video\n,a.mp4\n")
    assert main(["fit-corpus", str(path), "-o", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "line 2" in err and len(err.strip().splitlines()) == 1


def test_cli_fit_corpus_missing_video_fails_its_speaker(tmp_path, capsys):
    path = tmp_path / "m.csv"
    path.write_text("speaker,video\nonly,missing.mp4\n")
    code = main(["fit-corpus", str(path), "-o", str(tmp_path / "out"), "--workers", "1"])
    out = capsys.readouterr().out
    assert code == 3 and "failed: only" in out and "no such video file" in out
    (row,) = read_rows(tmp_path / "out" / "summary.csv")
    assert row["status"] == "failed" and "missing.mp4" in row["error"]


def test_fit_speaker_never_deletes_a_foreign_folder(corpus, tmp_path):
    root, _ = corpus
    job = read_manifest(root / "manifest.csv")[0]
    (tmp_path / job.speaker).mkdir()
    (tmp_path / job.speaker / "notes.txt").write_text("the user's")
    o = fit_speaker(job, tmp_path, fit=fit_gesture_files, report=False)
    assert o.status == "failed" and "move it away" in o.error
    assert (tmp_path / job.speaker / "notes.txt").read_text() == "the user's"
    assert not list(tmp_path.glob(".*.partial-*"))
