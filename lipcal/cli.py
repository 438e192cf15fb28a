"""The ``lipcal`` command line: parses arguments and calls the library, nothing more.

Errors a user can cause (a :class:`~lipcal.errors.LipcalError`) print one line on
stderr and exit with status 2; an internal fault prints one line and exits with
status 1 (set ``LIPCAL_DEBUG=1`` to see its traceback); Ctrl-C exits with 130.

Each subcommand is a pair: ``_add_<name>(subparsers)`` declares it and
``_run_<name>(args)`` runs it, returning the exit status.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

from ._version import __version__
from .atomic import atomic_write_json
from .errors import LipcalError, ParameterError

__all__ = ["main", "build_parser"]


# ------------------------------------------------------------------ helpers
def _console(stderr=False):
    from rich.console import Console

    return Console(stderr=stderr, highlight=False)


def _load_profile_arg(path):
    from .profile import default_profile, load_profile

    return default_profile() if path is None else load_profile(path)


# --------------------------------------------------------------- profile
def _add_profile(sub):
    p = sub.add_parser("profile", help="inspect and validate speaker profiles",
                       description="Inspect and validate speaker profiles.")
    psub = p.add_subparsers(dest="profile_command", metavar="ACTION", required=True)
    check = psub.add_parser("check", help="validate a profile file (exit 0 if valid, 2 if not)",
                            description="Validate a profile against the schema and the model.")
    check.add_argument("file", help="profile JSON")
    show = psub.add_parser("show", help="print a profile's key parameters",
                           description="Print a profile's key parameters (the default profile if FILE is omitted).")
    show.add_argument("file", nargs="?", help="profile JSON (default: the bundled default profile)")
    psub.add_parser("default", help="print the bundled default profile as JSON",
                    description="Print the bundled default profile as JSON (to start a profile of your own).")
    psub.add_parser("schema", help="print the profile's JSON Schema",
                    description="Print the profile's JSON Schema.")


def _fmt(e, digits=3):
    return f"{e.mean:.{digits}g} [{e.lo:.{digits}g}, {e.hi:.{digits}g}]"


def _run_profile(args):
    from .profile import default_profile, load_profile, schema

    if args.profile_command == "check":
        p = load_profile(args.file)
        print(f"{args.file}: valid lipcal profile (version {p.data['version']}, "
              f"strategy {p.strategy.label}, valid rates {p.valid_range[0]:g}-{p.valid_range[1]:g})")
        return 0
    if args.profile_command == "default":
        sys.stdout.write(default_profile().to_json())
        return 0
    if args.profile_command == "schema":
        print(json.dumps(schema(), indent=2))
        return 0
    p = default_profile() if args.file is None else load_profile(args.file)
    from rich.table import Table

    table = Table(title=p.data.get("name", args.file or "profile"))
    for col in ("region", "xi", "wn (rad/s)", "s_ref (mm)", "v_ref (mm/s)", "force model"):
        table.add_column(col)
    for name in p.region_names:
        r = p.region(name)
        table.add_row(name, _fmt(r.xi), _fmt(r.wn), _fmt(r.s_ref), _fmt(r.v_ref),
                      f"{r.force_block['model']} on {r.force.valid_range[0]:g}-{r.force.valid_range[1]:g}")
    con = _console()
    con.print(table)
    con.print(f"strategy: {p.strategy.label}   reference rate: {p.reference_rate:g} syllables/min")
    return 0


# ----------------------------------------------------------------- model
def _add_model(sub):
    p = sub.add_parser(
        "model", help="the lip model as a calculator (eqs. 5-12)",
        description=("Given a rate and a speed (or a displacement), print the other, the force per "
                     "mass, the natural frequency and the contraction time. Parameters come from a "
                     "profile (the default profile if none is given) or are set explicitly."))
    p.add_argument("--profile", help="profile JSON (default: the bundled default profile)")
    p.add_argument("--region", default="lower_lip", help="lip region (default: lower_lip)")
    p.add_argument("--rate", type=float, help="speech rate, syllables/min (gives F/m from the profile)")
    p.add_argument("--force-per-mass", type=float, metavar="A",
                   help="F/m in mm/s^2, instead of taking it from the profile at --rate")
    p.add_argument("--xi", type=float, help="damping ratio (overrides the profile)")
    p.add_argument("--alpha", type=float, help="eq. 10 exponent (overrides the profile)")
    what = p.add_mutually_exclusive_group()
    what.add_argument("--speed", type=float, metavar="V", help="mean lip speed, mm/s: print s by eq. 12")
    what.add_argument("--displacement", type=float, metavar="S", help="displacement, mm: print v by eq. 11")
    p.add_argument("--extrapolate", action="store_true",
                   help="allow a rate outside the profile's valid range")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _run_model(args):
    from .model import viscoelastic as ve

    profile = _load_profile_arg(args.profile)
    region = profile.region(args.region)
    xi = args.xi if args.xi is not None else region.xi.mean
    alpha = args.alpha if args.alpha is not None else profile.alpha
    unit = profile.nonlinear_unit_mm
    if args.force_per_mass is not None:
        a = args.force_per_mass
    else:
        rate = args.rate if args.rate is not None else profile.reference_rate
        a = region.force(rate, extrapolate=args.extrapolate)
    kw = dict(force_per_mass=a, xi=xi, alpha=alpha, nonlinear_unit_mm=unit)
    if args.speed is not None:
        v = args.speed
        s = ve.displacement_from_speed(v, **kw)
    elif args.displacement is not None:
        s = args.displacement
        v = ve.speed_from_displacement(s, **kw)
    elif args.force_per_mass is None:
        k = profile.kinematics(args.region, args.rate if args.rate is not None else profile.reference_rate,
                               extrapolate=args.extrapolate)
        s, v = k.s, k.v
    else:
        raise ParameterError("give --speed or --displacement together with --force-per-mass")
    wn = ve.natural_frequency_from_gesture(s=s, v=v, xi=xi)
    out = {
        "region": args.region,
        "rate": args.rate if args.rate is not None else (None if args.force_per_mass is not None
                                                        else profile.reference_rate),
        "force_per_mass_mm_s2": a,
        "xi": xi,
        "alpha": alpha,
        "nonlinear_unit_mm": unit,
        "s_mm": s,
        "v_mm_s": v,
        "wn_rad_s": wn,
        "contraction_time_T4_s": ve.contraction_time(xi=xi, wn=wn),
        "rise_time_exact_s": ve.rise_time(xi=xi, wn=wn),
        "speed_limit_mm_s": ve.speed_limit(force_per_mass=a, xi=xi, alpha=alpha, nonlinear_unit_mm=unit),
    }
    if args.json:
        print(json.dumps(out, indent=2))
        return 0
    from rich.table import Table

    table = Table(title=f"lip model, {args.region}", show_header=True)
    table.add_column("quantity")
    table.add_column("value", justify="right")
    labels = {
        "rate": "rate (syllables/min)", "force_per_mass_mm_s2": "F/m (mm/s^2)", "xi": "damping ratio xi",
        "s_mm": "displacement s (mm)", "v_mm_s": "mean speed v (mm/s)", "wn_rad_s": "natural frequency wn (rad/s)",
        "contraction_time_T4_s": "contraction time T/4 (s)", "rise_time_exact_s": "exact rise time (s)",
        "speed_limit_mm_s": "eq. 12 speed limit (mm/s)",
    }
    for key, label in labels.items():
        value = out[key]
        table.add_row(label, "-" if value is None else f"{value:.4g}")
    _console().print(table)
    return 0


# ------------------------------------------------------------------ rate
def _floats(text, what):
    try:
        return [float(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise ParameterError(f"{what} must be comma-separated numbers, got {text!r}") from None


def _add_rate(sub):
    p = sub.add_parser(
        "rate", help="speech rate per utterance of a video or audio file",
        description=("Split the speech into utterances at pauses and print each one's rate (syllables/min, "
                     "from the first syllable's onset to the last one's end, short pauses included). "
                     "Syllables are counted in the audio, or from --text, or given by --syllables (any "
                     "language). A count the audio cannot be trusted for is marked low-confidence, with the "
                     "reason. A file without audio needs --text, --syllables or --rates; utterance times then "
                     "come from --boundaries or the file's duration."))
    p.add_argument("file", help="video or audio file")
    given = p.add_mutually_exclusive_group()
    given.add_argument("--text", help="transcript (Chinese characters or pinyin); punctuation splits utterances")
    given.add_argument("--syllables", type=int, metavar="N",
                       help="the syllable count of the file's one utterance (any language), timed by the audio")
    given.add_argument("--rates", metavar="R1,R2,...", help="rate of each utterance (syllables/min), given")
    p.add_argument("--boundaries", metavar="T0,T1,...",
                   help="utterance boundaries in s (n+1 times for n utterances) for --rates, --text or --syllables")
    p.add_argument("--min-pause", type=float, default=0.8, metavar="S",
                   help="a silence at least this long ends an utterance (default 0.8 s)")
    p.add_argument("--counter", choices=("twoband", "adaptive", "dejong"), default="twoband",  # lipcal.rate.METHODS
                   help=("syllable counter: two-band sonorant peaks (default), lipcal's earlier adaptive one, "
                         "or plain de Jong & Wempe 2009"))
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _run_rate(args):
    from .rate import measure_rate

    rep = measure_rate(
        args.file, text=args.text, syllables=args.syllables,
        rates=None if args.rates is None else _floats(args.rates, "--rates"),
        boundaries=None if args.boundaries is None else _floats(args.boundaries, "--boundaries"),
        min_pause=args.min_pause, method=args.counter)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2, ensure_ascii=False))
        return 0
    from rich.table import Table

    table = Table(title=f"speech rate of {args.file} (utterance times from {rep.timing})")
    for col in ("#", "start (s)", "end (s)", "syl.", "syl/min", "source", "conf."):
        table.add_column(col, no_wrap=True)
    table.add_column("text", overflow="fold", min_width=8)
    for i, u in enumerate(rep.utterances):
        table.add_row(str(i), f"{u.start:.3f}", f"{u.end:.3f}", str(u.syllables), f"{u.rate:.1f}", u.source,
                      "ok" if u.confident else "low", u.text)
    con = _console()
    con.print(table)
    if rep.utterances is not rep.audio_utterances and rep.audio_utterances:
        counted = ", ".join(f"{u.syllables} ({u.rate:.0f}/min)" for u in rep.audio_utterances)
        con.print(f"counted in the audio: {counted}")
    for i, why in rep.low_confidence:
        con.print(f"low confidence, utterance {i}: {why}", markup=False, highlight=False)
    for note in () if rep.audio_check is None else rep.audio_check.notes():
        con.print(f"audio: {note}", markup=False, highlight=False)
    return 0


# ------------------------------------------------------------------ eval
def _add_eval(sub):
    p = sub.add_parser("eval", help="the paper's DAM and VCMRT as a browser study, scoring, objective measures",
                       description=("Evaluate synthetic lips: build a browser study (VCMRT and DAM), score "
                                    "viewers' answers the paper's way, or compute objective measures."))
    esub = p.add_subparsers(dest="eval_command", metavar="ACTION", required=True)
    make = esub.add_parser(
        "make", help="build a self-contained study folder (index.html, scripts, clips)",
        description=("Build a static study folder: open its index.html in a browser (from disk or any static "
                     "server; no network). Without --real the reference clips are the synthesizer's rendering "
                     "from the reference (default) profile, and the page says so. A real folder holds "
                     "<rate>/video.mp4 (DAM clip, text in truth.json or text.txt) and optionally "
                     "<rate>/vcmrt/<syll>_<syll>.mp4 (VCMRT references)."))
    make.add_argument("--profile", help="profile under test (default: the bundled default profile)")
    make.add_argument("--reference-profile", help="profile of synthetic reference clips (default: the default profile)")
    make.add_argument("--real", metavar="DIR_OR_VIDEO", help="real video(s) for the reference clips")
    make.add_argument("--real-text", help="text of a single --real video (else text.txt/truth.json beside it)")
    make.add_argument("--real-rate", default="habitual", help="rate label of a single --real video (default habitual)")
    make.add_argument("-o", "--output", required=True, metavar="DIR", help="study folder to write")
    make.add_argument("--seed", type=int, default=0, help="study seed (items drawn; order mixed with viewer ID)")
    make.add_argument("--rates", help="rate labels, e.g. slow=117,habitual=190,fast=286 (the default)")
    make.add_argument("--items", metavar="PAIRS",
                      help="syllable pairs to use instead of figure 9's, e.g. ban/fan,zai/zhai")
    make.add_argument("--n-double", type=int, default=8, help="double-syllable items per rate (default 8)")
    make.add_argument("--n-triple", type=int, default=8, help="triple-syllable items per rate (default 8)")
    make.add_argument("--carrier", default="ba X ba",
                      help="carrier phrase of the VCMRT clips, X = the item (default 'ba X ba'; 'none': items alone)")
    make.add_argument("--dam-text", help="text of the DAM clips without a real video (default 八百标兵奔北坡)")
    make.add_argument("--tree", help="confusion tree JSON for the weights recorded in the study")
    make.add_argument("--size", default="320x240", help="clip size WxH in px (default 320x240)")
    make.add_argument("--practice", type=int, default=1, metavar="N",
                      help="practice trials opening each test, 0-3 (default 1; marked in the CSV, not scored)")
    make.add_argument("--lang", default="en", metavar="LANG",
                      help="language of the page the viewers see: en (English, default) or zh (Chinese)")
    make.add_argument("--overwrite", action="store_true", help="replace an existing output folder")

    score = esub.add_parser("score", help="score responses CSVs (VCMRT weighted, DAM mean and sd)",
                            description=("Score the CSVs the study page downloads: VCMRT per rate x syllable "
                                         "count (weights by visual distance; weight-0 items dropped), DAM mean "
                                         "and sd per rate x feature; practice trials are left out."))
    score.add_argument("responses", nargs="+", help="responses CSV file(s)")
    score.add_argument("-o", "--output", metavar="JSON", help="write scores.json here (else print it)")
    score.add_argument("--table", action="store_true", help="print the scores beside the paper's Table 1")
    score.add_argument("--tree", help="confusion tree JSON (default: docs/model.md#confusion-tree)")

    obj = esub.add_parser(
        "objective", help="trajectory agreement with a tracked video, and a machine VCMRT",
        description=("(a) with --tracks: DTW-aligned correlation, RMS error and lip vertex error between the "
                     "synthesizer's curves for --text at --rate and a tracks CSV (lipcal track's, or a sample "
                     "video's points.csv); (b) with --machine: a nearest-template classifier on synthesized "
                     "lip curves per VCMRT item, weighted as for viewers."))
    obj.add_argument("--profile", help="profile of the synthesizer (default: the default profile)")
    what = obj.add_mutually_exclusive_group()
    what.add_argument("--tracks", help="tracks CSV of a real video (px) or a points.csv (mm)")
    what.add_argument("--video", help="a real video: tracked with 'lipcal track' first")
    obj.add_argument("--text", help="what the tracked video says (default: truth.json beside --tracks)")
    obj.add_argument("--rate", type=float,
                     help="its rate, syllables/min (default: truth.json's, else the profile's reference rate)")
    obj.add_argument("--mm-per-px", type=float,
                     help="scale of the tracks (else truth.json's mm_per_px, else from --mouth-width-mm)")
    obj.add_argument("--mouth-width-mm", type=float,
                     help="rest mouth width in mm to scale px tracks (default: the profile's, 50 mm)")
    obj.add_argument("--machine", action="store_true", help="run the machine VCMRT")
    obj.add_argument("--items", metavar="PAIRS", help="pairs for the machine VCMRT (default: figure 9's)")
    obj.add_argument("--rates", help="rate labels (default slow=117,habitual=190,fast=286)")
    obj.add_argument("--n-double", type=int, default=8, help="double-syllable items per rate (default 8)")
    obj.add_argument("--n-triple", type=int, default=8, help="triple-syllable items per rate (default 8)")
    obj.add_argument("--carrier", default="ba X ba", help="carrier phrase, X = the item (default 'ba X ba')")
    obj.add_argument("--tokens", type=int, default=8, help="test tokens per member and item (default 8)")
    obj.add_argument("--noise-mm", type=float, default=0.3, help="token noise, mm (default 0.3)")
    obj.add_argument("--gain-sd", type=float, default=0.15, help="token amplitude sd (default 0.15)")
    obj.add_argument("--rate-jitter", type=float, default=0.05, help="token relative rate sd (default 0.05)")
    obj.add_argument("--seed", type=int, default=0)
    obj.add_argument("--tree", help="confusion tree JSON (default: docs/model.md#confusion-tree)")
    obj.add_argument("-o", "--output", metavar="JSON", help="write the results here as JSON")


def _parse_pairs(text):
    pairs = []
    for part in text.split(","):
        a, sep, b = part.strip().partition("/")
        if not sep or not a.strip() or not b.strip():
            raise ParameterError(f"pair {part!r} must be two syllables joined by /, e.g. ban/fan")
        pairs.append((a.strip(), b.strip()))
    return pairs


def _check_output_folders(*paths):
    """Refuse, before any long work, outputs whose folder does not exist (``None``: not asked for)."""
    for path in paths:
        if path is None:
            continue
        folder = Path(path).parent
        if str(folder) and not folder.is_dir():
            raise ParameterError(f"cannot write {path}: folder {folder} does not exist; create it first "
                                 f"(mkdir -p {folder})")


def _run_eval(args):
    if args.eval_command == "make":
        return _run_eval_make(args)
    if args.eval_command == "score":
        from .evaluate.score import paper_table, read_responses, score_responses
        from .evaluate.tree import load_tree

        scores = score_responses(read_responses(args.responses), tree=load_tree(args.tree))
        if args.output:
            atomic_write_json(args.output, scores.to_dict())
            print(f"{args.output}: {scores.n_vcmrt} VCMRT rows ({scores.n_dropped} of weight 0 dropped), "
                  f"{scores.n_dam} DAM rows, {len(scores.viewers)} viewer(s), "
                  f"{scores.n_practice} practice rows left out")
        elif not args.table:
            print(scores.to_json(), end="")
        if args.table:
            _console().print(paper_table(scores))
        return 0
    return _run_eval_objective(args)


def _run_eval_make(args):
    from .evaluate.study import make_study

    try:
        w, h = (int(x) for x in args.size.lower().split("x"))
    except ValueError:
        raise ParameterError(f"--size {args.size!r} must be WxH, e.g. 320x240") from None
    from .evaluate.tree import load_tree
    from .profile import load_profile

    profile = _load_profile_arg(args.profile)
    ref = load_profile(args.reference_profile) if args.reference_profile else None
    pairs = _parse_pairs(args.items) if args.items else None
    tree = load_tree(args.tree)
    from rich.progress import Progress

    with Progress(console=_console(stderr=True), transient=True) as bar:
        task = bar.add_task("rendering clips", total=None)
        result = make_study(args.output, profile=profile, reference_profile=ref, real=args.real,
                            real_text=args.real_text, real_rate=args.real_rate, rates=args.rates, pairs=pairs,
                            n_double=args.n_double, n_triple=args.n_triple, carrier=args.carrier,
                            dam_text=args.dam_text, seed=args.seed, size=(w, h), tree=tree, overwrite=args.overwrite,
                            practice=args.practice, lang=args.lang,
                            progress=lambda done, total: bar.update(task, completed=done, total=total))
    print(f"{result.path}: {result.n_vcmrt} VCMRT and {result.n_dam} DAM items ({result.n_practice} practice), "
          f"{result.n_stimuli} clips, study seed {result.seed}, reference clips {result.reference_kind}, "
          f"page in {result.lang}; open {result.path / 'index.html'} in a browser")
    for warning in result.warnings:
        print(f"lipcal: warning: {warning}", file=sys.stderr)
    return 0


def _run_eval_objective(args):
    import numpy as np

    from .evaluate import objective as ob

    if not args.tracks and not args.video and not args.machine:
        raise ParameterError("give --tracks or --video (trajectory agreement) and/or --machine (machine VCMRT)")
    profile = _load_profile_arg(args.profile)
    out, con = {}, _console()
    from rich.table import Table

    if args.tracks or args.video:
        from pathlib import Path

        from .synth import animate

        source = args.tracks or args.video
        text, rate, mm_per_px = args.text, args.rate, args.mm_per_px
        truth = Path(source).parent / "truth.json"
        if truth.is_file():
            try:
                info = json.loads(truth.read_text(encoding="utf-8"))
                if text is None:
                    text = info["text"]
                    rate = rate if rate is not None else float(info["rate"])
                if mm_per_px is None and isinstance(info.get("mm_per_px"), (int, float)):
                    mm_per_px = float(info["mm_per_px"])
            except (OSError, ValueError, KeyError, TypeError) as exc:
                raise ParameterError(f"cannot read text and rate from {truth}: {exc}; give --text") from None
        if not text:
            raise ParameterError("trajectory agreement needs --text: what the video says (or a truth.json beside it)")
        width = args.mouth_width_mm or profile.geometry.get("mouth_width_mm", 50.0)
        if args.video:
            from .tracking.track import track_video

            real, scale = ob.curves_from_tracks(track_video(args.video), mm_per_px=mm_per_px, mouth_width_mm=width)
        else:
            real, scale = ob.read_tracks_curves(args.tracks, mm_per_px=mm_per_px, mouth_width_mm=width)
        dt = float(np.median(np.diff(real.t))) if real.t.size > 1 else 0.0
        if not dt > 0:
            raise ParameterError(f"{args.tracks}: frame times t do not increase")
        anim = animate(text, profile=profile, rate=rate, fps=1.0 / dt)
        agree = ob.trajectory_agreement(ob.curves_from_animation(anim), real)
        out["trajectory"] = dict(agree.to_dict(), mm_per_px=scale, rate=anim.rate, text=text)
        table = Table(title=f"trajectory agreement after DTW ({agree.n_aligned} frame pairs)")
        for col in ("curve", "correlation", "RMS error (mm)"):
            table.add_column(col, justify="right" if col != "curve" else "left")
        for name, r in agree.correlation.items():
            table.add_row(name, "-" if r is None else f"{r:.3f}", f"{agree.rmse_mm[name]:.3f}")
        con.print(table)
        con.print(f"lip vertex error: {agree.lip_vertex_error_mm:.3f} mm (mean over frames of the largest "
                  f"lip-vertex error); scale {scale:.4g} mm/px")
    if args.machine:
        from .evaluate.items import vcmrt_items
        from .evaluate.tree import load_tree

        kw = {"pairs": _parse_pairs(args.items)} if args.items else {}
        items = vcmrt_items(n_double=args.n_double, n_triple=args.n_triple, rates=args.rates, seed=args.seed, **kw)
        res = ob.machine_vcmrt(items, profile=profile, carrier=args.carrier, n_tokens=args.tokens,
                               noise_mm=args.noise_mm, gain_sd=args.gain_sd, rate_jitter=args.rate_jitter,
                               seed=args.seed,
                               tree=load_tree(args.tree))
        out["machine_vcmrt"] = res.to_dict()
        table = Table(title="machine VCMRT (weighted score, 100 = every token told apart)")
        table.add_column("rate")
        for n in ("1", "2", "3"):
            table.add_column(f"{n}-syll", justify="right")
        for rate, cells in res.cells.items():
            table.add_row(rate, *[f"{cells[n]:.1f}" if n in cells else "-" for n in ("1", "2", "3")])
        con.print(table)
        hard = sorted(res.items, key=lambda r: r.margin)[:5]
        con.print("hardest items (smallest margin): " + "; ".join(
            f"{r.target}/{r.foil} at {r.rate} (accuracy {r.accuracy:.2f}, margin {r.margin:.2f})" for r in hard))
    if args.output:
        atomic_write_json(args.output, out)
        con.print(f"wrote {args.output}")
    return 0


# ----------------------------------------------------------------- track
def _add_track(sub):
    p = sub.add_parser(
        "track", help="track six lip points through a video -> CSV",
        description=("Find the lips (or take them from --init), track the six lip points with the "
                     "improved optical flow, checked against the face-landmark model, and write one CSV row "
                     "per frame: frame, t, <point>_x/_y/_conf for left_corner, right_corner, upper_outer, "
                     "upper_inner, lower_inner, lower_outer, and the head-compensated upper/lower lip "
                     "displacement and mouth width (px)."))
    p.add_argument("video", help="video file (MP4, MOV, MKV, ...)")
    p.add_argument("-o", "--output", required=True, help="tracks CSV to write")
    p.add_argument("--overlay", metavar="OUT.mp4", help="also write a video with the points and lip contour drawn")
    p.add_argument("--init", metavar="POINTS.json",
                   help='six lip points of frame 0: {"frame": 0, "points": {"left_corner": [x, y], ...}}')
    p.add_argument("--no-smooth", action="store_true", help="skip the RTS smoothing")
    p.add_argument("--backend", choices=("opencv", "torch"), default="opencv",
                   help="dense flow of the tracker: OpenCV DIS (default) or the same DIS in batched torch "
                        "(lipcal[torch])")
    p.add_argument("--finder", choices=("landmarks", "colour"), default="landmarks",
                   help=("where the lips come from: the face-landmark model (MediaPipe Face Mesh), which also "
                         "checks the flow in every frame (default), or the face box and lip colour of earlier "
                         "releases (faces the model cannot see, e.g. drawn ones)"))


def _run_track(args):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .tracking.track import track_video, write_overlay

    _check_output_folders(args.output, args.overlay)
    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
                  TimeRemainingColumn(), console=_console(stderr=True), transient=True) as bar:
        task = bar.add_task("tracking", total=None)

        def progress(done, total):
            bar.update(task, completed=done, total=total)

        tracks = track_video(args.video, init=args.init, progress=progress, smooth=not args.no_smooth,
                             backend=args.backend, finder=args.finder)
        tracks.to_csv(args.output)
        if args.overlay:
            otask = bar.add_task("overlay", total=tracks.n_frames)
            write_overlay(args.video, tracks, args.overlay,
                          progress=lambda done, total: bar.update(otask, completed=done, total=total))
    valid = float(tracks.valid.mean())
    msg = f"{args.output}: {tracks.n_frames} frames, {valid:.0%} with confident lip points"
    if args.overlay:
        msg += f"; overlay {args.overlay}"
    print(msg)
    return 0


# ----------------------------------------------------------------- synth
def _size_arg(text):
    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError:
        raise argparse.ArgumentTypeError(f"size must be WIDTHxHEIGHT in px, e.g. 640x480, got {text!r}") from None
    return (w, h)


def _add_synth(sub):
    p = sub.add_parser(
        "synth", help="Mandarin text + rate + profile -> lip animation video and curves",
        description=("Synthesize the lip motion of a Mandarin text (characters or pinyin) at a speech rate "
                     "with a speaker profile's dynamics, render it over a real face photograph as H.264 "
                     "MP4 (optionally with espeak-ng speech), and/or write the curves for other tools. "
                     "Outputs are written atomically: an interrupted run leaves none of them."))
    p.add_argument("--text", required=True, help="Mandarin text, e.g. 中国科大 or zhong1 guo2 ke1 da4")
    p.add_argument("--rate", type=float, help="speech rate, syllables/min (default: the profile's reference rate)")
    p.add_argument("--profile", help="profile JSON (default: the bundled default profile)")
    p.add_argument("-o", "--output", metavar="OUT.mp4", help="video to write")
    p.add_argument("--curves", metavar="C.csv", help="per-frame region curves CSV (- for standard output)")
    p.add_argument("--arkit", metavar="A.csv",
                   help="ARKit-52 blendshape CSV as Live Link Face records it (- for standard output)")
    p.add_argument("--timecode", metavar="HH:MM:SS:FF",
                   help=("timecode of the --arkit CSV's first frame, Live Link Face's HH:MM:SS:FF[.mmm] "
                         "(default 00:00:00:00; FF counts 30 fps frames, 60 fps above --fps 30)"))
    p.add_argument("--cues", metavar="C.json",
                   help="Rhubarb Lip Sync mouth cues, JSON (TSV for a .tsv name) (- for standard output)")
    p.add_argument("--cues-format", metavar="FORMAT",
                   help="format of --cues: json or tsv, Rhubarb's export formats (default: tsv for a .tsv name, "
                        "else json)")
    p.add_argument("--extended-shapes", metavar="SHAPES", default=None,
                   help=("Rhubarb extended mouth shapes the --cues may use besides A-F, as Rhubarb's "
                         "--extendedShapes: letters of GHX (default GHX; '' for A-F only; a shape left out "
                         "becomes G->A, H->C, X->A)"))
    p.add_argument("--gif", metavar="OUT.gif", help="also write an animated GIF (320 px wide, 15 fps)")
    p.add_argument("--png", metavar="DIR", help="also write every frame as DIR/frame_NNNNN.png")
    p.add_argument("--audio", action="store_true", help="add Mandarin speech from espeak-ng to the video")
    p.add_argument("--size", type=_size_arg, default=(640, 480), metavar="WxH", help="video size (default 640x480)")
    p.add_argument("--fps", type=float, default=30.0, help="frames per second (default 30)")
    p.add_argument("--crf", type=int, default=23, help="H.264 quality, 0-51, lower is better (default 23)")
    p.add_argument("--head-motion", type=float, default=0.0, metavar="PX",
                   help="smooth random head motion, peak px per axis (default 0)")
    p.add_argument("--noise", type=float, default=0.0, metavar="SD", help="sensor noise sd, 8-bit levels (default 0)")
    p.add_argument("--seed", type=int, default=0, help="seed of head motion and noise (default 0)")


_STDOUT = "-"


def _write_output(path, data):
    """Write an export's bytes to ``path`` atomically, or to standard output for ``-``."""
    if path == _STDOUT:
        sys.stdout.flush()
        out = getattr(sys.stdout, "buffer", None)
        if out is None:
            sys.stdout.write(data.decode("utf-8"))
        else:
            out.write(data)
        sys.stdout.flush()
        return
    from .atomic import atomic_write_bytes

    atomic_write_bytes(path, data)


def _synth_exports(args, anim):
    """The export files' bytes by path, built (and so checked) before anything is rendered or written."""
    from .synth import arkit, rhubarb

    if args.timecode is not None and not args.arkit:
        raise ParameterError("--timecode sets the start of the --arkit CSV; give --arkit A.csv too")
    if (args.cues_format is not None or args.extended_shapes is not None) and not args.cues:
        raise ParameterError("--cues-format and --extended-shapes shape the Rhubarb cues; give --cues C.json too")
    to_stdout = [name for name, path in (("--curves", args.curves), ("--arkit", args.arkit), ("--cues", args.cues))
                 if path == _STDOUT]
    if len(to_stdout) > 1:
        raise ParameterError(f"{' and '.join(to_stdout)} both ask for standard output (-); send one there and "
                             "write the others to files")
    for option, path in (("-o", args.output), ("--gif", args.gif), ("--png", args.png)):
        if path == _STDOUT:
            raise ParameterError(f"{option} cannot write to standard output; give a file name "
                                 "(- is for --curves, --arkit or --cues)")
    exports = []
    if args.curves:
        from .synth.export import curves_csv

        exports.append((args.curves, curves_csv(anim)))
    if args.arkit:
        exports.append((args.arkit, arkit.arkit_csv(anim, start_timecode=args.timecode)))
    if args.cues:
        fmt = args.cues_format
        if fmt is None:
            fmt = "tsv" if Path(args.cues).suffix.lower() == ".tsv" else "json"
        shapes = rhubarb.EXTENDED_SHAPES if args.extended_shapes is None else args.extended_shapes
        exports.append((args.cues, rhubarb.rhubarb_cues(anim, format=fmt.strip().lower(), extended_shapes=shapes)))
    return [(path, text.encode("utf-8")) for path, text in exports]


def _run_synth(args):
    from .errors import OutOfRangeError
    from .synth import animate

    outputs = [a for a in (args.output, args.curves, args.arkit, args.cues, args.gif, args.png) if a]
    if not outputs:
        raise ParameterError("nothing to write: give -o OUT.mp4 and/or --curves, --arkit, --cues, --gif, --png")
    if args.audio and not args.output:
        raise ParameterError("--audio needs a video: give -o OUT.mp4")
    profile = _load_profile_arg(args.profile)
    try:
        anim = animate(args.text, profile=profile, rate=args.rate, fps=args.fps)
    except OutOfRangeError as exc:  # the library's hint names --extrapolate, which synth does not offer
        lo, hi = exc.valid_range
        raise OutOfRangeError(f"rate {exc.rate:g} syllables/min is outside the profile's valid range [{lo:g}, {hi:g}]; "
                              "the synthesizer does not extrapolate: ask for a rate inside it, or use a profile "
                              "fitted at that rate", rate=exc.rate, valid_range=exc.valid_range) from None
    exports = _synth_exports(args, anim)
    written = []
    try:
        if args.output:
            from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

            from .synth.render import render_video

            with Progress(TextColumn("{task.description}"), BarColumn(),
                          TextColumn("{task.completed}/{task.total} frames"), TimeRemainingColumn(),
                          console=_console(stderr=True), transient=True) as bar:
                task = bar.add_task("rendering", total=anim.n_frames)
                render_video(anim, args.output, size=args.size, audio=args.audio, head_motion_px=args.head_motion,
                             noise_sd=args.noise, crf=args.crf, seed=args.seed,
                             progress=lambda done, total: bar.update(task, completed=done, total=total))
                written.append(args.output)
        if args.gif:
            from .synth.render import render_frames, write_gif

            write_gif(render_frames(anim, size=args.size, head_motion_px=args.head_motion, noise_sd=args.noise,
                                    seed=args.seed), args.gif, fps=args.fps / 2, every=2)
            written.append(args.gif)
        if args.png:
            import shutil
            import tempfile

            from .synth.render import render_frames, write_png_frames

            png_dir = Path(args.png)
            if not png_dir.parent.is_dir():
                raise ParameterError(f"cannot write PNG frames: folder {png_dir.parent} does not exist")
            staging = Path(tempfile.mkdtemp(prefix=f".{png_dir.name}.", dir=png_dir.parent))
            try:       # frames go to a folder beside and move in only when all are written
                write_png_frames(render_frames(anim, size=args.size, head_motion_px=args.head_motion,
                                               noise_sd=args.noise, seed=args.seed), staging)
                png_dir.mkdir(exist_ok=True)
                for f in sorted(staging.iterdir()):
                    os.replace(f, png_dir / f.name)
            finally:
                shutil.rmtree(staging, ignore_errors=True)
        # files first (atomic; undone below on failure), standard output last: it cannot be taken back
        for path, data in sorted(exports, key=lambda e: e[0] == _STDOUT):
            _write_output(path, data)
            if path != _STDOUT:
                written.append(path)
    except BaseException:
        # each writer is atomic (a failed one leaves its file as it was); remove what this run completed
        for path in written:
            Path(path).unlink(missing_ok=True)
        raise
    names = ", ".join("standard output" if o == _STDOUT else o for o in outputs)
    summary = (f"{anim.n_frames} frames ({anim.duration:.2f} s, {len(anim.syllables)} syllables at "
               f"{anim.rate:g} syllables/min) -> {names}")
    # with an export on standard output, the summary goes to stderr: stdout holds the export only
    print(summary, file=sys.stderr if _STDOUT in outputs else sys.stdout)
    return 0


# ------------------------------------------------------------------- fit
def _add_fit(sub):
    p = sub.add_parser(
        "fit", help="fit a speaker profile to video(s): SINDy/step-response identification + emcee",
        description=("Track the lips, measure the speech rate, find the gestures, identify the lip dynamics "
                     "and sample the posterior of the speaker's parameters; write the profile JSON (every "
                     "number with mean, sd and 95% interval) and, with --report, an HTML uncertainty report. "
                     "Give one video with several rates separated by pauses, or one video per rate. The tracks "
                     "and the utterances are written beside the profile (PROFILE.tracks.csv, "
                     "PROFILE.utterances.csv; PROFILE.VIDEO.* for several videos) as soon as each is known, "
                     "and --tracks and --utterances take them back; so are every gesture (PROFILE.gestures.csv), "
                     "a Praat TextGrid per video of the utterances, syllable nuclei and gestures "
                     "(PROFILE.TextGrid) and the posterior samples (PROFILE.posterior.npz), from which "
                     "'lipcal report PROFILE -o DIR' draws the report again."))
    p.add_argument("videos", nargs="*", metavar="VIDEO",
                   help="video file(s); may be left out when --tracks and --utterances are given")
    p.add_argument("-o", "--output", required=True, help="profile JSON to write")
    p.add_argument("--tracks", action="append", metavar="CSV",
                   help=("lip tracks made earlier, instead of tracking (once per video, in the videos' order): "
                         "lipcal's, OpenFace 2.0's (x_48 ... y_67) or a MediaPipe mesh CSV"))
    p.add_argument("--utterances", action="append", metavar="FILE",
                   help=("the utterances of a video (once per video): CSV or JSON of start,end[,syllables]"
                         "[,group] (s), or a Praat TextGrid; syllables not given are counted in the audio"))
    p.add_argument("--utterance-tier", metavar="NAME", help="the TextGrid tier that holds the utterances")
    p.add_argument("--report", metavar="DIR", help="also write report.html and its PNG figures into DIR "
                                                   "(lipcal report draws it again later)")
    text = p.add_mutually_exclusive_group()
    text.add_argument("--text", help="transcript (Chinese characters or pinyin): syllables counted from it")
    text.add_argument("--transcript", metavar="FILE", help="transcript in a UTF-8 file")
    scale = p.add_mutually_exclusive_group()
    scale.add_argument("--mm-per-px", type=float, metavar="X", help="millimetres per pixel at the lips")
    scale.add_argument("--mouth-width-mm", type=float, metavar="W",
                       help="the speaker's mouth width at rest (mm) to scale pixels (default: adult mean 52 mm)")
    p.add_argument("--seed", type=int, default=0, help="seed of the sampler (same seed, same profile)")
    p.add_argument("--backend", choices=("opencv", "torch"), default="opencv",
                   help=("tracker's dense-flow backend (torch needs the [torch] extra; it tracks the videos "
                         "together in this process, their dense steps batched across videos)"))
    p.add_argument("--jobs", type=int, default=None, metavar="N",
                   help=("worker processes for tracking (not with --backend torch) and gesture fitting, one video "
                         "each (default: the available cores; 0: in this process); as a rule the profile does not "
                         "depend on N >= 1"))


def _kept(output, videos, tracks, utterances):
    """Where ``lipcal fit`` keeps its files beside the profile (:func:`lipcal.results.kept_files`)."""
    from .results import kept_files, kept_names

    n = max(len(videos), len(tracks or ()), len(utterances or ()))
    return kept_files(output, kept_names(videos, tracks, n))


def _run_fit(args):
    from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn
    from rich.table import Table

    from .fit import fit_videos
    from .profile import atomic_write_bytes

    _check_output_folders(args.output, args.report)
    kept = _kept(args.output, args.videos, args.tracks, args.utterances)
    keep_tracks, keep_utterances = list(kept.tracks), list(kept.utterances)
    names = {"track": "tracking", "rate": "speech rate", "gestures": "gestures", "identify": "identification",
             "posterior": "posterior (emcee)"}
    with Progress(TextColumn("{task.description:<20}"), BarColumn(), TextColumn("{task.percentage:>3.0f}%"),
                  TimeElapsedColumn(), console=_console(stderr=True), transient=True) as bar:
        tasks = {}

        def progress(stage, done, total):
            if stage not in tasks:
                tasks[stage] = bar.add_task(names.get(stage, stage), total=total)
            bar.update(tasks[stage], completed=min(done, total), total=total)

        started = time.time()
        try:
            res = fit_videos(args.videos, tracks=args.tracks, utterances=args.utterances,
                             utterance_tier=args.utterance_tier, keep_tracks=keep_tracks,
                             keep_utterances=keep_utterances, keep_gestures=kept.gestures,
                             keep_textgrids=list(kept.textgrids), text=args.text, transcript=args.transcript,
                             mm_per_px=args.mm_per_px, mouth_width_mm=args.mouth_width_mm, seed=args.seed,
                             progress=progress, backend=args.backend, jobs=args.jobs)
        except LipcalError as exc:
            made = [p for p in (*keep_tracks, *keep_utterances, *kept.textgrids, kept.gestures)
                    if p.exists() and p.stat().st_mtime >= started - 1]
            if not made:
                raise
            again = " ".join(f"--tracks {p}" for p in keep_tracks if p in made)
            raise LipcalError(f"{exc}; kept: {', '.join(map(str, made))}"
                              + (f" (rerun with {again})" if again else "")) from None
    from .results import FitRecord

    record = FitRecord.from_fit(res)
    record.write(args.output, names=kept.names)
    atomic_write_bytes(args.output, res.profile.to_json().encode("utf-8"))
    if args.report:    # after the profile and the files it is drawn from: lipcal report can draw it again
        from .report import write_report

        report = write_report(record, args.report)
    post = res.posterior
    con = _console()
    table = Table(title=f"lipcal fit: {args.output}")
    for col in ("rate group", "rate (syl/min)", "region", "s (mm)", "v (mm/s)", "wn (rad/s)"):
        table.add_column(col)
    for i, g in enumerate(res.groups):
        for r in post.regions:
            at = post.at_rates[r][i]
            table.add_row(g.label, _fmt(g.rate), r, _fmt(at["s"]), _fmt(at["v"]), _fmt(at["wn"]))
    con.print(table)
    est = post.estimates
    con.print("damping ratio: " + ", ".join(f"{r} {_fmt(est[r + '.xi'])}" for r in post.regions))
    line = f"strategy: {post.strategy.label}"
    if "lambda" in est:
        line += f" (speed share {_fmt(est['lambda'])}, P = {post.strategy.probabilities[post.strategy.label]:.2f})"
    con.print(line)
    con.print(f"MCMC: {post.n_steps} steps, max tau {post.tau.max():.0f}, acceptance {post.acceptance_fraction:.2f}")
    for w in res.warnings:
        con.print(f"[yellow]warning:[/yellow] {w}")
    if args.report:
        con.print(f"report: {report.html}")
    return 0


# ---------------------------------------------------------------- report
def _add_report(sub):
    p = sub.add_parser(
        "report", help="draw a fit's HTML report again from the files kept beside its profile",
        description=("Draw the HTML report of a fit again, without refitting, from the profile and the files "
                     "lipcal fit kept beside it: PROFILE.posterior.npz (the posterior samples), "
                     "PROFILE.gestures.csv, and each video's PROFILE.tracks.csv and PROFILE.utterances.csv. "
                     "A missing or damaged file is named (exit status 2)."))
    p.add_argument("profile", metavar="PROFILE", help="the profile JSON written by lipcal fit")
    p.add_argument("-o", "--output", required=True, metavar="DIR", help="folder for report.html and its PNGs")


def _run_report(args):
    from .report import redraw_report

    if not Path(args.profile).is_file():
        raise ParameterError(f"{args.profile}: no such profile; give the profile JSON that lipcal fit -o wrote")
    _check_output_folders(args.output)
    out = redraw_report(args.profile, args.output)
    print(f"report: {out.html} ({len(out.images)} figures)")
    return 0


# ------------------------------------------------------------ fit-corpus
def _add_fit_corpus(sub):
    p = sub.add_parser(
        "fit-corpus", help="fit every speaker of a manifest on Dask (resumable); corpus summary",
        description=("Fit one profile per speaker of MANIFEST.csv (columns speaker,video and optional "
                     "transcript,mm_per_px; several rows per speaker = several videos) as Dask tasks. Writes "
                     "OUTDIR/<speaker>/profile.json and report/, OUTDIR/summary.csv and summary.html. A rerun "
                     "skips finished speakers; a failing video fails only its speaker (exit status 3 when any "
                     "speaker failed; its error is in summary.csv). Needs lipcal[corpus]."))
    p.add_argument("manifest", metavar="MANIFEST.csv", help="the corpus manifest")
    p.add_argument("-o", "--output", required=True, metavar="OUTDIR", help="folder of the results")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--scheduler", metavar="ADDRESS", help="a running Dask scheduler (tcp://host:8786)")
    where.add_argument("--workers", type=int, default=2, metavar="N",
                       help="worker processes of the local cluster (default 2, one thread each)")
    p.add_argument("--seed", type=int, default=0, help="seed of every speaker's sampler")
    p.add_argument("--population", action="store_true",
                   help="also fit population priors over the speakers (pooled intervals and their narrowing)")
    p.add_argument("--no-report", action="store_true", help="skip the per-speaker HTML reports")


def _run_fit_corpus(args):
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    from .corpus import fit_corpus, read_manifest

    jobs = read_manifest(args.manifest)
    with Progress(TextColumn("speakers"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=_console(stderr=True), transient=True) as bar:
        task = bar.add_task("speakers", total=len(jobs))

        def progress(outcome, done, total):
            bar.update(task, completed=done, total=total)

        res = fit_corpus(jobs, args.output, scheduler=args.scheduler, workers=args.workers, seed=args.seed,
                         population=args.population, report=not args.no_report, progress=progress)
    con = _console()
    con.print(f"{len(jobs)} speakers: {res.n_fitted} fitted now, "
              f"{len(jobs) - res.n_fitted - res.n_failed} already done, {res.n_failed} failed "
              f"({res.seconds:.0f} s)")
    for o in res.outcomes:
        if o.status == "failed":
            con.print(f"[red]failed:[/red] {o.speaker}: {o.error}", soft_wrap=True)
    for note in res.notes:
        con.print(f"[yellow]note:[/yellow] {note}")
    con.print(f"summary: {res.summary_csv}, {res.summary_html}", soft_wrap=True)
    return 0 if res.n_failed == 0 else 3


# ------------------------------------------------------------------ main
_COMMANDS = ("profile", "model", "rate", "eval", "track", "synth", "fit", "report", "fit-corpus")


def build_parser():
    """The argument parser of ``lipcal`` (docs/cli.md is generated from it)."""
    parser = argparse.ArgumentParser(
        prog="lipcal",
        description=("Calibrate a speaker's speech-rate-dependent lip dynamics from video "
                     "(Zhou & Wang 2009) and drive a Mandarin lip-animation synthesizer."),
    )
    parser.add_argument("--version", action="version", version=f"lipcal {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in _COMMANDS:
        globals()[f"_add_{name.replace('-', '_')}"](sub)
    return parser


def main(argv=None):
    """Run the command line; returns the exit status (also used as ``sys.exit`` code)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return globals()[f"_run_{args.command.replace('-', '_')}"](args)
    except LipcalError as exc:
        print(f"lipcal: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print("lipcal: interrupted; no output was written", file=sys.stderr)
        return 130
    except BrokenPipeError:
        # The reader of our stdout went away (``lipcal rate ... | head``): not an error of ours.
        # Point stdout at devnull so the interpreter's final flush does not complain again.
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # an internal fault: one line, traceback only on request
        if os.environ.get("LIPCAL_DEBUG"):
            raise
        print(f"lipcal: internal error ({type(exc).__name__}: {exc}); this is a bug in lipcal, "
              "please report it with LIPCAL_DEBUG=1 output", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
