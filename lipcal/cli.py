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

from ._version import __version__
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
    from . import viscoelastic as ve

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
                     "Syllables are counted in the audio, or from --text. A file without audio needs "
                     "--text or --rates; utterance times then come from --boundaries or the file's duration."))
    p.add_argument("file", help="video or audio file")
    p.add_argument("--text", help="transcript (Chinese characters or pinyin); punctuation splits utterances")
    p.add_argument("--rates", metavar="R1,R2,...", help="rate of each utterance (syllables/min), given")
    p.add_argument("--boundaries", metavar="T0,T1,...",
                   help="utterance boundaries in s (n+1 times for n utterances) for --rates or --text")
    p.add_argument("--min-pause", type=float, default=0.8, metavar="S",
                   help="a silence at least this long ends an utterance (default 0.8 s)")
    p.add_argument("--counter", choices=("adaptive", "dejong"), default="adaptive",
                   help="syllable counter: lipcal's adaptive one (default) or plain de Jong & Wempe 2009")
    p.add_argument("--json", action="store_true", help="print JSON instead of a table")


def _run_rate(args):
    from .rate import measure_rate

    rep = measure_rate(
        args.file, text=args.text,
        rates=None if args.rates is None else _floats(args.rates, "--rates"),
        boundaries=None if args.boundaries is None else _floats(args.boundaries, "--boundaries"),
        min_pause=args.min_pause, method=args.counter)
    if args.json:
        print(json.dumps(rep.to_dict(), indent=2, ensure_ascii=False))
        return 0
    from rich.table import Table

    table = Table(title=f"speech rate of {args.file} (utterance times from {rep.timing})")
    for col in ("#", "start (s)", "end (s)", "syllables", "rate (syl/min)", "source", "text"):
        table.add_column(col)
    for i, u in enumerate(rep.utterances):
        table.add_row(str(i), f"{u.start:.3f}", f"{u.end:.3f}", str(u.syllables), f"{u.rate:.1f}", u.source, u.text)
    con = _console()
    con.print(table)
    if rep.text_utterances and rep.audio_utterances:
        counted = ", ".join(f"{u.syllables} ({u.rate:.0f}/min)" for u in rep.audio_utterances)
        con.print(f"counted in the audio: {counted}")
    return 0


# ----------------------------------------------------------------- track
def _add_track(sub):
    p = sub.add_parser(
        "track", help="track six lip points through a video -> CSV",
        description=("Find the lips (or take them from --init), track the six lip points with the "
                     "improved optical flow and write one CSV row per frame: frame, t, <point>_x/_y/_conf "
                     "for left_corner, right_corner, upper_outer, upper_inner, lower_inner, lower_outer, "
                     "and the head-compensated upper/lower lip displacement and mouth width (px)."))
    p.add_argument("video", help="video file (MP4, MOV, MKV, ...)")
    p.add_argument("-o", "--output", required=True, help="tracks CSV to write")
    p.add_argument("--overlay", metavar="OUT.mp4", help="also write a video with the points and lip contour drawn")
    p.add_argument("--init", metavar="POINTS.json",
                   help='six lip points of frame 0: {"frame": 0, "points": {"left_corner": [x, y], ...}}')
    p.add_argument("--no-smooth", action="store_true", help="skip the RTS smoothing")


def _run_track(args):
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    from .track import track_video, write_overlay

    with Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.completed}/{task.total} frames"),
                  TimeRemainingColumn(), console=_console(stderr=True), transient=True) as bar:
        task = bar.add_task("tracking", total=None)

        def progress(done, total):
            bar.update(task, completed=done, total=total)

        tracks = track_video(args.video, init=args.init, progress=progress, smooth=not args.no_smooth)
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


# ------------------------------------------------------------------ main
_COMMANDS = ("profile", "model", "rate", "track")


def build_parser():
    """The argument parser of ``lipcal`` (used by the README's CLI reference)."""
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
    except Exception as exc:  # an internal fault: one line, traceback only on request
        if os.environ.get("LIPCAL_DEBUG"):
            raise
        print(f"lipcal: internal error ({type(exc).__name__}: {exc}); this is a bug in lipcal, "
              "please report it with LIPCAL_DEBUG=1 output", file=sys.stderr)
        return 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
