"""Containers and sizes: variable frame rate, rotation metadata, 4K, one frame, a long video
with its progress bar and Ctrl-C."""

import os
import pty
import select
import signal
import subprocess
import sys
import time

import numpy as np

from .conftest import assert_clean_success, cli_env, make_badinput

TOL_PX = 3.0   # as in test_pictures: a fifth of the lower lip's travel at 320x240


def test_variable_frame_rate_keeps_the_true_times(track, corpus, base_tracks):
    import av

    run, tr, _ = track("vfr")
    assert_clean_success(run)
    with av.open(str(corpus["vfr"])) as c:
        s = c.streams.video[0]
        pts = np.sort([float(p.pts * s.time_base) for p in c.demux(s) if p.pts is not None])
    assert np.ptp(np.diff(pts)) > 0.02             # the file really is VFR (33 and 67 ms steps)
    np.testing.assert_allclose(tr.t - tr.t[0], pts - pts[0], atol=1e-3)
    # Each kept frame is the clean video's frame at the same time: same lips.
    k = np.round(tr.t * make_badinput.FPS).astype(int)
    assert np.abs(tr.lower_lip_px - base_tracks.lower_lip_px[k]).max() < TOL_PX


def test_rotation_metadata_is_applied(track, base_tracks):
    # Stored sideways with "rotate 90": the viewer sees the face upright, and so must lipcal.
    run, tr, _ = track("rotated")
    assert_clean_success(run)
    assert tr.t.size == base_tracks.t.size
    assert np.median(np.abs(tr.points - base_tracks.points)) < 1.5
    assert np.abs(tr.lower_lip_px - base_tracks.lower_lip_px).max() < TOL_PX


# Linux counts the pages a child inherits at fork in its peak RSS, so the child is started by
# a small launcher process (a fresh interpreter, ~10 MiB), not by this test process.
_LAUNCHER = ("import os, subprocess, sys; p = subprocess.Popen(sys.argv[1:], stdout=subprocess.DEVNULL, "
             "stderr=subprocess.DEVNULL); _, st, ru = os.wait4(p.pid, 0); "
             "print(os.waitstatus_to_exitcode(st), ru.ru_maxrss)")


def _peak_rss_mb(*args):
    """Run ``python -m lipcal ARGS``; return (exit code, the child's own peak RSS in MiB)."""
    res = subprocess.run([sys.executable, "-c", _LAUNCHER, sys.executable, "-m", "lipcal", *map(str, args)],
                         capture_output=True, text=True, env=cli_env(), check=True)
    rc, kib = res.stdout.split()
    return int(rc), int(kib) / 1024.0      # Linux: ru_maxrss in KiB


def test_4k_memory_stays_bounded(corpus, tmp_path):
    # A 4K BGR frame is 3840*2160*3 B = 23.7 MiB. Streaming holds a fixed set of frame-sized
    # buffers (FFmpeg's frame-thread pool, the current and previous frames, colour and
    # grey conversions, the detector's working images), not the video. We allow 40 such
    # buffers over the 640x480 run (~950 MiB): a tracker that kept the decoded frames of
    # even 2 s of 4K (60 frames, 1.4 GiB) fails it. Measured: ~700 MiB (see
    # tools/bench_badinput.py, where a 4x longer 4K clip peaks at the same RSS).
    rc_small, small = _peak_rss_mb("track", corpus["vga"], "-o", tmp_path / "vga.csv")
    rc_big, big = _peak_rss_mb("track", corpus["uhd"], "-o", tmp_path / "uhd.csv")
    assert rc_small == 0 and rc_big == 0
    frame_mib = 3840 * 2160 * 3 / 2 ** 20
    assert big - small < 40 * frame_mib, (small, big)


def test_one_frame_video_gives_one_row(track):
    # One frame is a video: its lips are found and written; nothing can be fitted from it
    # (see test_fit_inputs), but tracking it is not an error.
    run, tr, _ = track("one_frame")
    assert_clean_success(run)
    assert tr.t.size == 1 and tr.valid.all()


def _interrupt(args, cwd, *, until, timeout=120):
    """Start lipcal with stderr on a terminal (so rich draws its progress bar), wait until the
    terminal shows ``until(text)``, send SIGINT (Ctrl-C), return (exit code, terminal text)."""
    previous = signal.getsignal(signal.SIGINT)
    if previous is signal.SIG_IGN:
        # started as a shell's background job: exec would keep SIGINT ignored in the child
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return _interrupt_child(args, cwd, until=until, timeout=timeout)
    finally:
        signal.signal(signal.SIGINT, previous)


def _interrupt_child(args, cwd, *, until, timeout):
    master, slave = pty.openpty()
    p = subprocess.Popen([sys.executable, "-m", "lipcal", *map(str, args)], cwd=cwd, stdout=subprocess.DEVNULL,
                         stderr=slave, stdin=subprocess.DEVNULL, env={**cli_env(), "TERM": "xterm"})
    os.close(slave)
    seen, t0 = b"", time.monotonic()
    try:
        while not until(seen.decode("utf-8", "replace")):
            assert time.monotonic() - t0 < timeout, seen[-500:]
            assert p.poll() is None, f"finished before the interrupt: {seen[-500:]!r}"
            if select.select([master], [], [], 0.2)[0]:
                try:
                    seen += os.read(master, 65536)
                except OSError:
                    break
        p.send_signal(signal.SIGINT)
        rc = p.wait(timeout=60)
        while select.select([master], [], [], 0.2)[0]:
            try:
                chunk = os.read(master, 65536)
            except OSError:
                break
            if not chunk:
                break
            seen += chunk
    finally:
        if p.poll() is None:
            p.kill()
        os.close(master)
    return rc, seen.decode("utf-8", "replace")


def _progress(text):
    """(largest N, its total) of the 'N/TOTAL frames' counts the progress bar has shown."""
    import re

    done = [(int(a), int(b)) for a, b in re.findall(r"(\d+)/(\d+) frames", text)]
    return max(done, default=(0, 0))


def test_long_video_streams_shows_progress_and_stops_on_ctrl_c(corpus, sentinel):
    # 60 s at 320x240 (~1800 frames). The progress bar counts frames against the total from
    # the header while tracking (streamed: counting starts long before the file could be
    # decoded whole); Ctrl-C exits 130 with one line and leaves the previous output as it was.
    folder = sentinel.parent
    before = sorted(os.listdir(folder))
    rc, text = _interrupt(["track", corpus["long"], "-o", sentinel], folder, until=lambda s: _progress(s)[0] >= 60)
    assert rc == 130, text[-800:]
    assert "Traceback" not in text
    assert "interrupted; no output was written" in text
    done, total = _progress(text)
    assert abs(total - 1800) <= 30           # the header's estimate, known from the start
    assert 60 <= done < total
    assert sentinel.read_bytes() == b"previous result\n"
    assert sorted(os.listdir(folder)) == before          # no temp file left beside it


def test_ctrl_c_during_synth_rendering_leaves_nothing(tmp_path):
    out = tmp_path / "out.mp4"
    rc, text = _interrupt(["synth", "--text", "八百标兵奔北坡，炮兵并排北边跑。" * 3, "-o", out, "--size", "320x240"],
                          tmp_path, until=lambda s: "rendering" in s and "/" in s.split("rendering")[-1])
    assert rc == 130, text[-800:]
    assert "Traceback" not in text
    assert os.listdir(tmp_path) == []
