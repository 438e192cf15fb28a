"""Measure what lipcal does with each bad-input case: behaviour, exit code, wall time, peak RSS.

Generates the corpus of tools/make_badinput.py (plus a long video, 10 minutes by
default, made by stream copy, and 4K clips of two lengths) into a temporary folder,
runs each case through the CLI in a child process, and prints a Markdown table. Peak
RSS is the child's own (``os.wait4``'s ``ru_maxrss``). Linux counts a forked child's
inherited pages in its peak, so this script stays small: it never imports lipcal (the
corpus is made by a child running tools/make_badinput.py).

    python tools/bench_badinput.py               # full: 10-minute video tracked to the end
    python tools/bench_badinput.py --long-s 60   # quicker
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _make_corpus(work, long_s):
    """Run tools/make_badinput.py in a child (keeps lipcal out of this process); return {case: Path}."""
    res = subprocess.run([sys.executable, str(ROOT / "tools" / "make_badinput.py"), str(work), "--long-s", str(long_s),
                          "--uhd-frames", "4", "--uhd16"], capture_output=True, text=True, check=True)
    return {k: Path(v) for k, v in json.loads(res.stdout).items()}


def run(args, *, interrupt_after=None, stdin_tty=False):
    """Run ``python -m lipcal ARGS``; return (rc, wall s, peak RSS MiB, stdout, stderr)."""
    env = {**os.environ, "COLUMNS": "200", "PYTHONWARNINGS": "default"}
    env.pop("LIPCAL_DEBUG", None)
    with tempfile.TemporaryFile("w+") as out, tempfile.TemporaryFile("w+") as err:
        t0 = time.perf_counter()
        p = subprocess.Popen([sys.executable, "-m", "lipcal", *map(str, args)], stdout=out, stderr=err, env=env,
                             stdin=subprocess.DEVNULL)
        if interrupt_after is not None:
            try:
                p.wait(timeout=interrupt_after)
            except subprocess.TimeoutExpired:
                p.send_signal(signal.SIGINT)
        _, status, usage = os.wait4(p.pid, 0)
        wall = time.perf_counter() - t0
        p.returncode = os.waitstatus_to_exitcode(status)
        out.seek(0)
        err.seek(0)
        return p.returncode, wall, usage.ru_maxrss / 1024.0, out.read(), err.read()


def _behaviour(rc, stdout, stderr):
    lines = [ln for ln in stderr.strip().splitlines() if ln.strip()]
    if "Traceback" in stderr:
        return "TRACEBACK"
    if rc == 0:
        last = [ln for ln in stdout.strip().splitlines() if ln.strip()]
        text = last[-1] if last else "ok"
        if lines:
            text += f" [stderr: {len(lines)} line(s): {lines[0][:80]}]"
        return text
    return lines[0] if len(lines) == 1 else f"{len(lines)} stderr lines: {' | '.join(lines)[:200]}"


def _confident(csv_path):
    """Share of frames whose six confidences are all >= lipcal.tracking.track.MIN_CONF (0.3), read with csv."""
    import csv

    try:
        with open(csv_path, newline="", encoding="utf-8") as f:
            rows = list(csv.DictReader(f))
    except OSError as exc:
        return f"(no tracks: {exc.strerror})"
    ok = sum(all(float(v) >= 0.3 for k, v in r.items() if k.endswith("_conf")) for r in rows)
    return f"{ok / max(1, len(rows)):.0%} of {len(rows)} frames confident"


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--long-s", type=float, default=600.0, help="length of the long video, s (default 600)")
    ap.add_argument("--keep", metavar="DIR", help="write the corpus here and keep it")
    args = ap.parse_args(argv)
    # A shell's background job starts with SIGINT ignored, and exec keeps that: give the children
    # the default Ctrl-C (a handler here becomes SIG_DFL in them, which Python then catches).
    signal.signal(signal.SIGINT, signal.default_int_handler)
    work = Path(args.keep) if args.keep else Path(tempfile.mkdtemp(prefix="lipcal_badinput_"))
    t0 = time.perf_counter()
    c = _make_corpus(work, args.long_s)
    print(f"corpus: {work} ({time.perf_counter() - t0:.1f} s to make)", file=sys.stderr)
    o = work / "out"
    o.mkdir(exist_ok=True)
    text = "八百标兵奔北坡"
    cases = [
        ("empty file", ["track", c["empty"], "-o", o / "a.csv"]),
        ("random bytes .mp4", ["track", c["random"], "-o", o / "a.csv"]),
        ("PNG named .mp4", ["track", c["png"], "-o", o / "a.csv"]),
        ("MP4 truncated at 10%", ["track", c["truncated_10"], "-o", o / "a.csv"]),
        ("MP4 truncated at 50%", ["track", c["truncated_50"], "-o", o / "a.csv"]),
        ("MP4 truncated at 90%", ["track", c["truncated_90"], "-o", o / "a.csv"]),
        ("audio only: track", ["track", c["audio_only"], "-o", o / "a.csv"]),
        ("audio only: rate", ["rate", c["audio_only"]]),
        ("video only: rate", ["rate", c["video_only"]]),
        ("video only: rate --text", ["rate", c["video_only"], "--text", text]),
        ("video only: rate --rates", ["rate", c["video_only"], "--rates", "190"]),
        ("video only: track", ["track", c["video_only"], "-o", o / "vo.csv"]),
        ("no face", ["track", c["no_face"], "-o", o / "a.csv"]),
        ("side view (profile)", ["track", c["side_view"], "-o", o / "a.csv"]),
        ("face leaves the frame", ["track", c["leaves_frame"], "-o", o / "lf.csv"]),
        ("black stretch 0.6 s", ["track", c["black_stretch"], "-o", o / "bs.csv"]),
        ("frozen stretch 0.8 s", ["track", c["frozen_stretch"], "-o", o / "fz.csv"]),
        ("very dark (x0.08)", ["track", c["dark"], "-o", o / "dk.csv"]),
        ("blown out (x3)", ["track", c["blown_out"], "-o", o / "bo.csv"]),
        ("variable frame rate", ["track", c["vfr"], "-o", o / "vfr.csv"]),
        ("rotation metadata 90", ["track", c["rotated"], "-o", o / "rot.csv"]),
        ("1-frame video", ["track", c["one_frame"], "-o", o / "one.csv"]),
        ("1-frame video: fit", ["fit", c["one_frame"], "--text", "八百", "-o", o / "p.json"]),
        ("640x480, 4 frames", ["track", c["vga"], "-o", o / "vga.csv"]),
        ("4K, 4 frames", ["track", c["uhd"], "-o", o / "uhd.csv"]),
        ("4K, 16 frames", ["track", c["uhd16"], "-o", o / "uhd16.csv"]),
        (f"{args.long_s / 60:g}-min video 320x240: Ctrl-C at 5 s", ["track", c["long"], "-o", o / "int.csv"], 5.0),
        (f"{args.long_s / 60:g}-min video 320x240: track", ["track", c["long"], "-o", o / "long.csv"]),
        ("text: empty", ["synth", "--text", "", "--curves", o / "s.csv"]),
        ("text: punctuation only", ["synth", "--text", "，。！？", "--curves", o / "s.csv"]),
        ("text: Latin letters", ["synth", "--text", "hello world", "--curves", o / "s.csv"]),
        ("text: unknown to pypinyin", ["synth", "--text", "八百\U0002B740", "--curves", o / "s.csv"]),
        ("rate 500 (synth)", ["synth", "--text", "八百", "--rate", "500", "--curves", o / "s.csv"]),
        ("rate 500 (model)", ["model", "--rate", "500"]),
        ("speed 1000 mm/s (model)", ["model", "--speed", "1000"]),
    ]
    if "carphone_distorted" in c:
        cases.insert(19, ("heavy compression (carphone_distorted)", ["track", c["carphone_distorted"], "-o",
                                                                     o / "cd.csv"]))
    prof = json.loads((ROOT / "lipcal" / "data" / "default_profile.json").read_text("utf-8"))
    bad_profiles = {
        "profile: field missing (regions.upper_lip.wn)": json.dumps(
            {**prof, "regions": {**prof["regions"], "upper_lip": {k: v for k, v in prof["regions"]["upper_lip"].items()
                                                                  if k != "wn"}}}),
        "profile: wrong type (model.alpha)": json.dumps({**prof, "model": {**prof["model"], "alpha": "half"}}),
        "profile: NaN": json.dumps(prof).replace('"alpha": 0.5', '"alpha": NaN'),
        "profile: xi = 1.3": json.dumps(prof).replace('"mean": 0.4,', '"mean": 1.3,', 1),
        "profile: version 0": json.dumps({**prof, "version": 0}),
        "profile: version 2 (future)": json.dumps({**prof, "version": 2}),
        "profile: truncated JSON": json.dumps(prof)[:1000],
    }
    for i, (name, content) in enumerate(bad_profiles.items()):
        f = o / f"profile{i}.json"
        f.write_text(content, encoding="utf-8")
        cases.append((name + ": check", ["profile", "check", f]))
        cases.append((name + ": synth", ["synth", "--text", "八百", "--profile", f, "--curves", o / "s.csv"]))

    rows = []
    for case in cases:
        name, argv_ = case[0], case[1]
        interrupt = case[2] if len(case) > 2 else None
        print(f"running: {name}", file=sys.stderr)
        rc, wall, rss, out, err = run(argv_, interrupt_after=interrupt)
        what = _behaviour(rc, out, err)
        if rc == 0 and argv_[0] == "track":
            what = f"{_confident(argv_[argv_.index('-o') + 1])}" + (f"; {what}" if "[stderr" in what else "")
        if interrupt is not None:
            left = (o / "int.csv").exists()
            what += f" (output file {'LEFT BEHIND' if left else 'absent'})"
        rows.append((name, what, rc, wall, rss))
    print("| case | what lipcal does | exit | time (s) | peak RSS (MiB) |")
    print("|---|---|---|---|---|")
    for name, what, rc, wall, rss in rows:
        print(f"| {name} | {what.replace('|', '/')} | {rc} | {wall:.1f} | {rss:.0f} |")
    load = os.getloadavg()
    print(f"\nmachine: {os.cpu_count()} CPUs, load average {load[0]:.1f} at the end; corpus in {work}")


if __name__ == "__main__":
    main()
