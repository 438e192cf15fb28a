"""The browser study: VCMRT and DAM stimuli, rendered, with a static page that runs them.

:func:`make_study` writes a folder that a viewer opens in a browser, from disk
(``file://``) or from any static web server, without network::

    study/
      index.html  study.js  study.css     the page (lipcal/evaluate/assets)
      study-data.js                       the items, as ``window.LIPCAL_STUDY = {...}``
      stimuli/*.mp4                       H.264 clips (yuv420p, no audio)

The page runs the two tests of the paper (section 5):

* **VCMRT**: per item the viewer watches the reference clip of the target
  syllables, then the two synthetic animations of the pair (A and B, sides
  drawn at random), picks the one that matches and rates it 0-100 (the paper's
  bands are shown);
* **DAM**: a reference clip, then the synthetic clip of the same text; six
  0-100 ratings (:data:`lipcal.evaluate.items.DAM_FEATURES`).

Each test opens with practice trials (``practice`` per test, default 1,
:func:`lipcal.evaluate.items.practice_items`), marked on the page and in the
CSV and left out of the scores. The page speaks English or Chinese (``lang``,
:mod:`lipcal.evaluate.strings`); the CSV is the same in both.

VCMRT clips say the item inside a carrier phrase (default ``ba X ba``,
:data:`lipcal.evaluate.items.DEFAULT_CARRIER`, which says why; ``carrier=None``
for items alone); the page tells the viewer the carrier. The synthetic clips are
the synthesizer's animation (:func:`lipcal.synth.animate`)
from the profile under test, rendered by :func:`lipcal.synth.render_video`. A
reference clip is a real video where one is given (``real``), else the
synthesizer's rendering from the reference profile (the default profile), and
the page says so. The order of items, and which side shows the target, is drawn
per viewer from a seed ``study_seed XOR FNV-1a(viewer ID)`` with mulberry32;
the page shows the seed, puts it in the CSV's file name, and writes rows in
the order shown. The CSV has the columns of :data:`lipcal.evaluate.score.COLUMNS`:
per trial its position, whether it is practice, the side (A or B) on which the
target appeared, the response time and the number of replays.

Real videos (``real``): either one video, the DAM reference at rate label
``real_rate`` (text from ``real_text``, or from ``text.txt`` / ``truth.json``
beside it), or a folder laid out per rate label (the layout of
``sample_videos/``)::

    DIR/<rate>/video.mp4                     DAM reference (text in truth.json "text" or text.txt)
    DIR/<rate>/vcmrt/<syll>_<syll>.mp4       VCMRT reference of a target, e.g. habitual/vcmrt/zai_dai.mp4
                                             (said in the study's carrier phrase)

A ``truth.json`` "rate" (syllables/min) replaces the label's nominal rate for
that DAM item's synthetic clip. Real clips are re-encoded to the stimulus size
(H.264 plays in every browser; a phone's HEVC may not).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
import tempfile
from dataclasses import dataclass
from fractions import Fraction
from importlib import resources
from pathlib import Path

from ..errors import LipcalError, ParameterError, VideoError
from .distance import item_weight
from .items import (
    DAM_FEATURES,
    DEFAULT_CARRIER,
    check_carrier,
    dam_items,
    in_carrier,
    parse_rates,
    practice_items,
    vcmrt_items,
)
from .strings import STRINGS, check_lang, render_page, strings

__all__ = ["STUDY_FORMAT", "ASSETS", "Stimulus", "StudyPlan", "StudyResult", "plan_study", "write_page",
           "make_study", "find_real"]

STUDY_FORMAT = "lipcal-study"
ASSETS = ("index.html", "study.js", "study.css")
_VIDEO_EXT = (".mp4", ".mov", ".m4v", ".mkv", ".webm", ".avi")
_MAX_REAL_S = 120.0

SYNTHETIC_NOTE = STRINGS["en"]["note.synthetic"]
PARTIAL_NOTE = STRINGS["en"]["note.partial"]


@dataclass(frozen=True)
class Stimulus:
    """One clip of the study.

    Attributes
    ----------
    file : str
        Path relative to the study folder (``stimuli/....mp4``).
    kind : str
        ``synthetic`` (profile under test), ``reference`` (reference profile) or ``real``.
    text : str
        What is said (pinyin or characters).
    rate : float
        Syllables/min of the animation (real clips: as given).
    source : str
        The real video's path (real clips), else ``""``.
    """

    file: str
    kind: str
    text: str
    rate: float
    source: str = ""


@dataclass(frozen=True)
class StudyPlan:
    """What a study shows: the manifest for the page and the clips to make."""

    manifest: dict
    stimuli: tuple


@dataclass(frozen=True)
class StudyResult:
    """What :func:`make_study` wrote."""

    path: Path
    n_vcmrt: int
    n_dam: int
    n_stimuli: int
    seed: int
    reference_kind: str
    warnings: tuple = ()
    n_practice: int = 0
    lang: str = "en"


# ------------------------------------------------------------- real videos
def _text_beside(folder, what):
    truth = folder / "truth.json"
    if truth.is_file():
        try:
            data = json.loads(truth.read_text(encoding="utf-8"))
        except (OSError, ValueError) as exc:
            raise ParameterError(f"cannot read {truth}: {exc}") from None
        if isinstance(data, dict) and isinstance(data.get("text"), str) and data["text"].strip():
            rate = data.get("rate")
            return data["text"].strip(), float(rate) if isinstance(rate, (int, float)) else None
    txt = folder / "text.txt"
    if txt.is_file():
        text = txt.read_text(encoding="utf-8").strip()
        if text:
            return text, None
    raise ParameterError(f"no text for the real video {what}: put a text.txt (or truth.json with \"text\") "
                         "beside it, or give --real-text")


def find_real(path, *, rates, real_text=None, real_rate="habitual"):
    """Find the real clips under ``path`` (see the module docstring).

    Returns
    -------
    dam : dict
        Rate label to ``(video path, text, rate or None)``.
    vcmrt : dict
        ``(rate label, target pinyin)`` to video path.
    """
    path = Path(path)
    dam, vcmrt = {}, {}
    if path.is_file():
        if real_rate not in rates:
            raise ParameterError(f"--real-rate {real_rate!r} is not one of the study's rates ({', '.join(rates)})")
        if real_text:
            text, rate = real_text, None
        else:
            text, rate = _text_beside(path.parent, path)
        dam[real_rate] = (path, text, rate)
        return dam, vcmrt
    if not path.is_dir():
        raise ParameterError(f"real video {path} does not exist; give a video file or a folder laid out "
                             "as <rate>/video.mp4 (see 'lipcal eval make --help')")
    for label in rates:
        folder = path / label
        video = folder / "video.mp4"
        if video.is_file():
            text, rate = (real_text, None) if real_text else _text_beside(folder, video)
            dam[label] = (video, text, rate)
        vfolder = folder / "vcmrt"
        if vfolder.is_dir():
            for f in sorted(vfolder.iterdir()):
                if f.suffix.lower() in _VIDEO_EXT:
                    vcmrt[(label, " ".join(f.stem.split("_")))] = f
    if not dam and not vcmrt:
        raise ParameterError(f"no real videos found under {path}: expected <rate>/video.mp4 or "
                             f"<rate>/vcmrt/<syll>_<syll>.mp4 for a rate in {', '.join(rates)}")
    return dam, vcmrt


# ------------------------------------------------------------------- plan
def _clip_name(kind, label, text, rate):
    safe = "_".join(text.split()) if text.isascii() else hashlib.sha1(text.encode()).hexdigest()[:10]
    safe = "".join(c for c in safe if c.isalnum() or c in "_-")
    return f"stimuli/{kind}-{label}-{safe}-{rate:g}.mp4"


def plan_study(*, vcmrt, dam, real_dam=None, real_vcmrt=None, carrier=DEFAULT_CARRIER, seed=0, title=None,
               tree=None, about=None, practice_vcmrt=(), practice_dam=(), lang="en"):
    """The page's manifest and the clips it needs, for given items.

    Parameters
    ----------
    vcmrt : sequence of VcmrtItem
    dam : sequence of DamItem
    real_dam : dict, optional
        Rate label to ``(path, text, rate or None)`` (from :func:`find_real`).
    real_vcmrt : dict, optional
        ``(rate label, target)`` to path.
    carrier : str or None
        Carrier phrase of the VCMRT clips (``X`` = the item); None: items alone.
    seed : int
        The study seed (mixed with each viewer's ID by the page).
    tree : ConfusionTree, optional
        Tree of the item weights recorded in the manifest.
    about : dict, optional
        Provenance recorded in the manifest (profiles, lipcal version, real videos).
    practice_vcmrt, practice_dam : sequence of VcmrtItem, DamItem
        Practice items (their reference clips are always the synthesizer's).
    lang : str
        Interface language (:data:`lipcal.evaluate.strings.LANGUAGES`).

    Returns
    -------
    StudyPlan
        ``stimuli`` holds each clip once (items share clips).
    """
    real_dam, real_vcmrt = real_dam or {}, real_vcmrt or {}
    carrier = check_carrier(carrier)
    text = strings(lang)
    stimuli = {}

    def said(text):
        return in_carrier(text, carrier)[0]

    def clip(kind, label, text, rate, source=""):
        if kind == "real":
            name = f"stimuli/real-{label}-{hashlib.sha1(str(source).encode()).hexdigest()[:10]}.mp4"
        else:
            name = _clip_name(kind, label, text, rate)
        stimuli.setdefault(name, Stimulus(name, kind, text, float(rate), str(source)))
        return name

    kinds = set()

    def vcmrt_entry(it, real_ok=True):
        src = real_vcmrt.get((it.rate, it.target)) if real_ok else None
        if src is not None:
            ref, ref_kind = clip("real", it.rate, said(it.target), it.rate_spm, src), "real"
        else:
            ref, ref_kind = clip("reference", it.rate, said(it.target), it.rate_spm), "synthetic"
        return ref_kind, {
            "id": it.id, "rate": it.rate, "rate_spm": it.rate_spm, "syllables": it.syllables,
            "target": it.target, "foil": it.foil,
            "weight": item_weight(it.target, it.foil, tree=tree),
            "reference": ref, "reference_kind": ref_kind,
            "clips": {"target": clip("synthetic", it.rate, said(it.target), it.rate_spm),
                      "foil": clip("synthetic", it.rate, said(it.foil), it.rate_spm)},
        }

    def dam_entry(it, real_ok=True):
        real = real_dam.get(it.rate) if real_ok else None
        if real is not None:
            path, said_text, rate = real
            rate = rate if rate is not None else it.rate_spm
            ref, ref_kind = clip("real", it.rate, said_text, rate, path), "real"
        else:
            said_text, rate = it.text, it.rate_spm
            ref, ref_kind = clip("reference", it.rate, said_text, rate), "synthetic"
        return ref_kind, {"id": it.id, "rate": it.rate, "rate_spm": rate, "text": said_text, "syllables": "",
                          "reference": ref, "reference_kind": ref_kind,
                          "synthetic": clip("synthetic", it.rate, said_text, rate)}

    v_out, d_out = [], []
    for it in vcmrt:
        ref_kind, entry = vcmrt_entry(it)
        kinds.add(ref_kind)
        v_out.append(entry)
    for it in dam:
        ref_kind, entry = dam_entry(it)
        kinds.add(ref_kind)
        d_out.append(entry)
    practice = {"vcmrt": [vcmrt_entry(it, real_ok=False)[1] for it in practice_vcmrt],
                "dam": [dam_entry(it, real_ok=False)[1] for it in practice_dam]}
    note = None
    if "synthetic" in kinds:
        note = text["note.synthetic"] if "real" not in kinds else text["note.partial"]
    content = json.dumps([v_out, d_out, carrier, int(seed)], sort_keys=True, ensure_ascii=True)
    manifest = {
        "format": STUDY_FORMAT, "version": 2, "id": hashlib.sha1(content.encode()).hexdigest()[:12],
        "seed": int(seed) & 0xFFFFFFFF,
        "lang": check_lang(lang),
        "title": title or text["study.title"],
        "reference_note": note,
        "carrier": carrier,
        "features": {code: text[f"feature.{code}"] for code in DAM_FEATURES},
        "about": dict(about or {}),
        "vcmrt": v_out, "dam": d_out,
        "practice": practice,
        "strings": text,
    }
    return StudyPlan(manifest, tuple(stimuli.values()))


def write_page(folder, manifest):
    """Write the page (assets and ``study-data.js``) into ``folder``; the clips go beside it.

    ``index.html`` is written in the manifest's language (``lang``, default ``en``).
    """
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    lang = check_lang(manifest.get("lang", "en"))
    assets = resources.files("lipcal.evaluate") / "assets"
    for name in ASSETS:
        data = (assets / name).read_bytes()
        if name == "index.html":
            data = render_page(data.decode("utf-8"), lang).encode("utf-8")
        (folder / name).write_bytes(data)
    data = json.dumps(manifest, indent=1, ensure_ascii=True, allow_nan=False)
    (folder / "study-data.js").write_text(f"window.LIPCAL_STUDY = {data};\n", encoding="ascii")


# ------------------------------------------------------------- rendering
def _transcode(src, dst, *, size, max_seconds=_MAX_REAL_S):
    """Re-encode a real video to H.264 yuv420p fitting ``size``, no audio."""
    import av

    w_max, h_max = size
    try:
        with av.open(str(src)) as inp:
            vstreams = [s for s in inp.streams if s.type == "video"]
            if not vstreams:
                raise VideoError(f"{src} has no video stream")
            vs = vstreams[0]
            fps = vs.average_rate or vs.guessed_rate or 30
            with av.open(str(dst), "w") as out:
                enc = None
                n = 0
                for frame in inp.decode(vs):
                    if frame.time is not None and frame.time > max_seconds:
                        raise VideoError(f"real video {src} is longer than {max_seconds:g} s; cut it to "
                                         "the utterance (a study clip should be short)")
                    if enc is None:
                        scale = min(w_max / frame.width, h_max / frame.height, 1.0)
                        w = max(2, int(frame.width * scale) // 2 * 2)
                        h = max(2, int(frame.height * scale) // 2 * 2)
                        enc = out.add_stream("libx264", rate=fps)
                        enc.width, enc.height, enc.pix_fmt = w, h, "yuv420p"
                        enc.options = {"crf": "23"}
                    img = frame.reformat(width=enc.width, height=enc.height, format="yuv420p")
                    img.pts, img.time_base = n, Fraction(1) / Fraction(fps)   # constant frame rate
                    for packet in enc.encode(img):
                        out.mux(packet)
                    n += 1
                if enc is None:
                    raise VideoError(f"{src} has no decodable frames")
                for packet in enc.encode():
                    out.mux(packet)
    except av.error.FFmpegError as exc:
        raise VideoError(f"cannot read real video {src}: {exc}") from None
    return n


def _render_clip(stim, path, *, profile, reference_profile, size, fps):
    from ..synth import animate
    from ..synth.render import render_video

    prof = profile if stim.kind == "synthetic" else reference_profile
    try:
        anim = animate(stim.text, profile=prof, rate=stim.rate, fps=fps)
        render_video(anim, path, size=size, audio=False)
    except LipcalError as exc:
        message = f"clip {stim.text!r} at {stim.rate:g} syllables/min ({stim.kind}): {exc}"
        try:
            new = type(exc)(message)
        except TypeError:  # an error class that needs its diagnostic (OutOfRangeError): keep it as the cause
            new = LipcalError(message)
        raise new from exc


def make_study(out, *, profile=None, reference_profile=None, real=None, real_text=None, real_rate="habitual",
               rates=None, pairs=None, n_double=8, n_triple=8, carrier=DEFAULT_CARRIER, dam_text=None, seed=0,
               size=(320, 240), fps=30.0, tree=None, overwrite=False, progress=None, practice=1, lang="en"):
    """Build a study folder: render every clip, write the page.

    Parameters
    ----------
    out : str or Path
        The study folder. Written atomically: built beside it, then renamed.
    profile : Profile, optional
        The profile under test (default: the default profile).
    reference_profile : Profile, optional
        The reference clips' profile when there is no real video (default: the default profile).
    real : str or Path, optional
        A real video or a folder of them (see the module docstring).
    real_text, real_rate : str
        Text and rate label of a single real video.
    rates : dict or str, optional
        Rate labels to syllables/min (default: slow 117, habitual 190, fast 286).
    pairs : sequence of (str, str), optional
        Syllable pairs (default: the paper's figure 9).
    n_double, n_triple : int
        Double and triple items per rate.
    carrier : str or None
        Carrier phrase of the VCMRT clips (default ``ba X ba``; None: items alone).
    dam_text : str, optional
        Text of the DAM clips where no real video gives one (default: 八百标兵奔北坡).
    seed : int
        Study seed: items drawn, and mixed with each viewer's ID for the order.
    size : (int, int)
        Clip size in px.
    fps : float
    tree : ConfusionTree, optional
        Tree of the weights recorded in the manifest (scoring uses its own ``--tree``).
    overwrite : bool
        Replace an existing ``out`` folder.
    progress : callable, optional
        Called as ``progress(done, total)`` after each clip.
    practice : int
        Practice trials opening each test (0 to
        :data:`lipcal.evaluate.items.MAX_PRACTICE`; marked, not scored).
    lang : str
        Interface language: ``en`` or ``zh`` (:data:`lipcal.evaluate.strings.LANGUAGES`).

    Returns
    -------
    StudyResult
        With a warning when the reference clips are synthetic and come from the
        profile under test itself (the targets then match them exactly).
    """
    from ..profile import default_profile

    out = Path(out)
    profile = profile if profile is not None else default_profile()
    reference_profile = reference_profile if reference_profile is not None else default_profile()
    rates = parse_rates(rates)
    lang = check_lang(lang)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ParameterError(f"seed must be a whole number >= 0, got {seed!r}")
    w, h = size
    if not (16 <= w <= 1920 and 16 <= h <= 1080) or w % 2 or h % 2:
        raise ParameterError(f"clip size {w}x{h} must be even and between 16x16 and 1920x1080")
    if out.exists() and not (out.is_dir() and (overwrite or not any(out.iterdir()))):
        raise ParameterError(f"{out} exists; remove it, choose another -o, or pass --overwrite")
    lo, hi = profile.valid_range
    for label, r in rates.items():
        if not lo <= r <= hi:
            raise ParameterError(f"rate {label}={r:g} is outside the profile's valid range {lo:g}-{hi:g} "
                                 "syllables/min; choose --rates inside it")
    kw = {} if pairs is None else {"pairs": pairs}
    v_items = vcmrt_items(n_double=n_double, n_triple=n_triple, rates=rates, seed=seed, **kw)
    texts = {label: dam_text for label in rates} if dam_text else None
    d_items = dam_items(rates=rates, texts=texts)
    p_vcmrt, p_dam = practice_items(n=practice, rates=rates, pairs=pairs or ())
    real_dam, real_vcmrt = ({}, {}) if real is None else find_real(real, rates=rates, real_text=real_text,
                                                                   real_rate=real_rate)
    from .._version import __version__

    about = {"lipcal": __version__, "profile": profile.data.get("name", ""),
             "reference_profile": reference_profile.data.get("name", ""),
             "real": None if real is None else str(real), "size": [w, h], "fps": fps}
    plan = plan_study(vcmrt=v_items, dam=d_items, real_dam=real_dam, real_vcmrt=real_vcmrt, carrier=carrier,
                      seed=seed, tree=tree, about=about, practice_vcmrt=p_vcmrt, practice_dam=p_dam, lang=lang)
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        (tmp / "stimuli").mkdir()
        total = len(plan.stimuli)
        for i, stim in enumerate(plan.stimuli):
            path = tmp / stim.file
            if stim.kind == "real":
                _transcode(stim.source, path, size=size)
            else:
                _render_clip(stim, path, profile=profile, reference_profile=reference_profile,
                             size=size, fps=fps)
            if progress is not None:
                progress(i + 1, total)
        write_page(tmp, plan.manifest)
        if out.exists():
            old = Path(tempfile.mkdtemp(prefix=f".{out.name}.old.", dir=out.parent))
            os.replace(out, old / out.name)
            os.replace(tmp, out)
            shutil.rmtree(old, ignore_errors=True)
        else:
            os.replace(tmp, out)
    except BaseException:
        shutil.rmtree(tmp, ignore_errors=True)
        raise
    kinds = {it["reference_kind"] for it in plan.manifest["vcmrt"] + plan.manifest["dam"]}
    ref_kind = "mixed" if len(kinds) > 1 else (kinds.pop() if kinds else "synthetic")
    warnings = ()
    if ref_kind != "real" and profile == reference_profile:
        warnings = ("the profile under test is the reference profile: each synthetic reference clip is "
                    "identical to its target's animation, so those items test nothing about the profile; "
                    "give --real videos or another --profile / --reference-profile",)
    n_practice = len(plan.manifest["practice"]["vcmrt"]) + len(plan.manifest["practice"]["dam"])
    return StudyResult(out, len(plan.manifest["vcmrt"]), len(plan.manifest["dam"]), len(plan.stimuli),
                       plan.manifest["seed"], ref_kind, warnings, n_practice, lang)
