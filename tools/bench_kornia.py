"""Benchmark kornia against the torch backend's own operations and OpenCV, on the sample videos' mouth crops.

Usage::

    python tools/bench_kornia.py [--frames 31] [--tracks 45]

The crops are those the default tracker (``LipFlow(dense_fallback=False)``, dense on every frame) hands DIS on
the first ``--frames`` frames of each sample video. For each operation of :mod:`lipcal.tracking.flow_torch` that
kornia offers, it prints the largest difference from OpenCV's result, the share of values that differ, and the
time per call (one thread) as a ratio to the backend's own. Then, with each kornia alternative in the backend's
place, the whole DIS field against OpenCV's (every third pair), also with the convolutions' inputs rounded as a
GPU rounds them by torch's default (TF32); with ``--tracks N``, the tracks of ``track_video(backend="torch")``
on the first N frames (losslessly cut) against the OpenCV backend's; and kornia's RANSAC against
``fit_similarity`` on the head fits of the same frames. docs/design/kornia.md reads the numbers. All numbers
come from this one run.
"""

from __future__ import annotations

import argparse
import contextlib
import subprocess
import tempfile
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
VIDEOS = ("slow", "habitual", "fast")


def _frames(name, n):
    from lipcal.tracking.video import iter_frames

    return [f.image for f in iter_frames(ROOT / "sample_videos" / name / "video.mp4", gray=True, stop=n)]


def _start_points(name):
    row = np.loadtxt(ROOT / "sample_videos" / name / "points.csv", delimiter=",", skiprows=1, max_rows=1)
    return row[2:14].reshape(6, 2)


def crops_and_fits(name, n):
    """The (prev, next) crops DIS gets on frames 0..n-1 (dense on every frame), and the head fits' inputs."""
    from lipcal.tracking import flow as FL

    fr = _frames(name, n)
    lf = FL.LipFlow(dense_fallback=False)
    crop_of, last = lf._dense_crop, {}

    def recorded(helpers, shape):
        last["crop"] = crop_of(helpers, shape)
        return last["crop"]

    fits, fit = [], FL.fit_similarity

    def fit_recorded(src, dst, *, threshold=1.0):
        fits.append((np.array(src), np.array(dst), threshold))
        return fit(src, dst, threshold=threshold)

    lf._dense_crop = recorded
    FL.fit_similarity = fit_recorded
    try:
        lf.start(fr[0], _start_points(name))
        pairs = []
        for k in range(1, n):
            lf.update(fr[k])
            x0, y0, x1, y1 = last["crop"]
            pairs.append(tuple(np.ascontiguousarray(f[y0:y1, x0:x1]) for f in (fr[k - 1], fr[k])))
    finally:
        FL.fit_similarity = fit
    return pairs, fits


def alternatives():
    """kornia's counterparts of the backend's operations, with the backend's signatures."""
    import kornia
    import torch
    from kornia.filters import filter2d, spatial_gradient
    from kornia.geometry.transform import pyrdown, remap, resize

    def area(img, h, w):   # adaptive average pooling, rounded half up as OpenCV rounds to uint8
        return torch.floor(resize(img[:, None], (h, w), interpolation="area")[:, 0] + 0.5).clamp(0, 255)

    def pyr(img, h, w):    # the 5x5 Gaussian pyramid (kornia rounds odd sides down, as here)
        return torch.floor(pyrdown(img[:, None])[:, 0, :h, :w] + 0.5).clamp(0, 255)

    def grad_replicate(img):
        g = spatial_gradient(img[:, None], mode="sobel", order=1, normalized=False)[:, 0]
        return g[:, 0], g[:, 1]

    def warp(src, mx, my):
        return remap(src[:, None], mx, my, mode="bilinear", padding_mode="border", align_corners=True)[:, 0]

    kx, ky = torch.tensor([[[-1.0, 0.0, 1.0]]]), torch.tensor([[[-1.0], [0.0], [1.0]]])
    return kornia.__version__, {
        "kornia resize(area)": area, "kornia pyrdown": pyr, "kornia spatial_gradient": grad_replicate,
        "kornia remap": warp,
        "kornia filter2d [-1 0 1]": (lambda a: filter2d(a[:, None], kx, border_type="replicate")[:, 0],
                                     lambda a: filter2d(a[:, None], ky, border_type="replicate")[:, 0]),
    }


def _clock(fns, reps=30, rounds=7):
    """Median seconds per call of each function, timed in alternating rounds (a shared machine's load moves)."""
    out = [[] for _ in fns]
    for _ in range(rounds):
        for fn, t in zip(fns, out):
            t0 = time.perf_counter()
            for _ in range(reps):
                fn()
            t.append((time.perf_counter() - t0) / reps)
    return [float(np.median(t)) for t in out]


def bench_ops(pairs, alts):
    import cv2
    import torch

    from lipcal.tracking import flow_torch as FT

    stats = {}
    kdx, kdy = alts["kornia filter2d [-1 0 1]"]

    def note(key, ours, ref):
        d = np.abs(np.asarray(ours, np.float64) - ref)
        s = stats.setdefault(key, [0.0, 0, 0])
        s[0], s[1], s[2] = max(s[0], float(d.max())), s[1] + int((d > 0).sum()), s[2] + d.size

    T = lambda a: torch.tensor(a[None]).float()  # noqa: E731
    for a, b in pairs:
        sc = FT.dis_scales(a.shape)
        levels = [a]
        for i in range(1, sc.coarsest + 1):
            h, w = levels[-1].shape[0] // 2, levels[-1].shape[1] // 2
            levels.append(cv2.resize(levels[-1], (w, h), interpolation=cv2.INTER_AREA))
        for lo, hi in zip(levels[:-1], levels[1:]):
            note("area_half", FT.area_half(T(lo), *hi.shape)[0], hi)
            side = "even sides" if lo.shape == (2 * hi.shape[0], 2 * hi.shape[1]) else "odd side"
            note(f"kornia resize(area), {side}", alts["kornia resize(area)"](T(lo), *hi.shape)[0], hi)
            note("kornia pyrdown", alts["kornia pyrdown"](T(lo), *hi.shape)[0], hi)
        for img in levels[1:]:
            ref = np.stack(cv2.spatialGradient(img))
            note("sobel3", np.stack([g[0] for g in FT.sobel3(T(img))]), ref)
            note("kornia spatial_gradient", np.stack([g[0] for g in alts["kornia spatial_gradient"](T(img))]), ref)
        # the refinement's warp: the finest level moved by OpenCV's field there, and its x/y differences
        I1 = levels[sc.finest].astype(np.float32)
        h, w = I1.shape
        fl = cv2.resize(cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None), (w, h))
        yy, xx = np.mgrid[0:h, 0:w].astype(np.float32)
        mx, my = xx + fl[..., 0] / 2 ** sc.finest, yy + fl[..., 1] / 2 ** sc.finest
        ref = cv2.remap(I1, mx, my, cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)
        args = (T(I1), T(mx), T(my))
        note("remap_replicate", FT.remap_replicate(*args)[0], ref)
        note("kornia remap", alts["kornia remap"](*args)[0], ref)
        dref = np.stack([cv2.Sobel(ref, -1, 1, 0, ksize=1, borderType=cv2.BORDER_REPLICATE),
                         cv2.Sobel(ref, -1, 0, 1, ksize=1, borderType=cv2.BORDER_REPLICATE)])
        note("_dx, _dy", np.stack([FT._dx(T(ref))[0], FT._dy(T(ref))[0]]), dref)
        note("kornia filter2d [-1 0 1]", np.stack([kdx(T(ref))[0], kdy(T(ref))[0]]), dref)
    # speed on a crop of the tracker's size (184x243: an odd width) and its even-sided cut (184x242)
    odd = T(cv2.resize(pairs[-1][0], (243, 184), interpolation=cv2.INTER_AREA))
    even = odd[:, :, :242].contiguous()
    lvl = FT.area_half(odd, 92, 121)
    rng = np.random.default_rng(0)
    mx = T(np.mgrid[0:92, 0:121][1] + rng.uniform(-3, 3, (92, 121)))
    my = T(np.mgrid[0:92, 0:121][0] + rng.uniform(-3, 3, (92, 121)))
    rows = [("area_half, odd side", "area_half", lambda: FT.area_half(odd, 92, 121),
             "kornia resize(area), odd side", lambda: alts["kornia resize(area)"](odd, 92, 121)),
            ("area_half, even sides", "area_half", lambda: FT.area_half(even, 92, 121),
             "kornia resize(area), even sides", lambda: alts["kornia resize(area)"](even, 92, 121)),
            ("area_half, odd side", "area_half", lambda: FT.area_half(odd, 92, 121),
             "kornia pyrdown", lambda: alts["kornia pyrdown"](odd, 92, 121)),
            ("sobel3 (kornia filter2d)", "sobel3", lambda: FT.sobel3(lvl),
             "kornia spatial_gradient", lambda: alts["kornia spatial_gradient"](lvl)),
            ("sobel3 (kornia filter2d)", "sobel3", lambda: FT.sobel3(lvl),
             "torch slicing (before kornia)", lambda: _sobel_slices(lvl)),
            ("remap_replicate", "remap_replicate", lambda: FT.remap_replicate(lvl, mx, my),
             "kornia remap", lambda: alts["kornia remap"](lvl, mx, my)),
            ("_dx, _dy", "_dx, _dy", lambda: (FT._dx(lvl), FT._dy(lvl)),
             "kornia filter2d [-1 0 1]", lambda: (kdx(lvl), kdy(lvl)))]
    print(f"\noperations on {len(pairs)} crop pairs: largest |difference| from OpenCV (grey levels), share of values "
          f"that differ; time per call on 184x243 px (area) or 92x121 px, 1 thread, and the alternative's ratio to it")
    print(f"{'flow_torch':25s} {'max |diff|':>10s} {'differ':>7s}   {'alternative':29s} {'max |diff|':>10s} "
          f"{'differ':>7s} {'us':>6s} {'time ratio':>10s}")
    for ours, key, f_ours, alt, f_alt in rows:
        t_ours, t_alt = _clock([f_ours, f_alt])
        so, sa = stats[key], stats.get(alt)
        alt_cells = f"{sa[0]:10.4g} {sa[1] / sa[2]:7.2%}" if sa else f"{'':10s} {'':7s}"
        print(f"{ours:25s} {so[0]:10.4g} {so[1] / so[2]:7.2%}   {alt:29s} {alt_cells} {t_ours * 1e6:6.0f} "
              f"{t_alt / t_ours:10.2f}", flush=True)


def _sobel_slices(img):
    import torch.nn.functional as F

    p = F.pad(img[:, None], (1, 1, 1, 1), mode="reflect")[:, 0]
    gx = (p[:, :-2, 2:] - p[:, :-2, :-2]) + 2 * (p[:, 1:-1, 2:] - p[:, 1:-1, :-2]) + (p[:, 2:, 2:] - p[:, 2:, :-2])
    gy = (p[:, 2:, :-2] - p[:, :-2, :-2]) + 2 * (p[:, 2:, 1:-1] - p[:, :-2, 1:-1]) + (p[:, 2:, 2:] - p[:, :-2, 2:])
    return gx, gy


@contextlib.contextmanager
def swapped(changes):
    from lipcal.tracking import flow_torch as FT

    old = {k: getattr(FT, k) for k in changes}
    for k, f in changes.items():
        setattr(FT, k, f)
    try:
        yield
    finally:
        for k, f in old.items():
            setattr(FT, k, f)


def tf32(x):
    """float32 rounded to TF32's 10-bit mantissa: what a GPU's convolutions take by torch's default."""
    i = x.contiguous().view(__import__("torch").int32)
    return ((i + 0x1000) & ~0x1FFF).view(x.dtype)


def _variants(alts):
    from lipcal.tracking import flow_torch as FT

    kdx, kdy = alts["kornia filter2d [-1 0 1]"]
    sobel = FT.sobel3
    return {"flow_torch as it is": {},
            "sobel3 in TF32 (simulated)": {"sobel3": lambda img: sobel(tf32(img))},
            "kornia resize(area)": {"area_half": alts["kornia resize(area)"]},
            "kornia pyrdown": {"area_half": alts["kornia pyrdown"]},
            "kornia spatial_gradient": {"sobel3": alts["kornia spatial_gradient"]},
            "kornia remap": {"remap_replicate": alts["kornia remap"]},
            "kornia filter2d [-1 0 1]": {"_dx": kdx, "_dy": kdy},
            "the same in TF32 (simulated)": {"_dx": lambda a: kdx(tf32(a)), "_dy": lambda a: kdy(tf32(a))}}


def bench_fields(pairs_by_video, alts):
    import cv2

    from lipcal.tracking import flow_torch as FT

    pairs = [p for ps in pairs_by_video.values() for p in ps[::3]]
    ref = [cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM).calc(a, b, None) for a, b in pairs]
    print(f"\nthe DIS field with each alternative in the backend ({len(pairs)} pairs): |difference| from OpenCV's "
          f"field (px), from the backend's, time per pair as a ratio to the backend's")
    print(f"{'backend with':28s} {'vs cv2 max':>10s} {'p99':>9s} {'vs ours max':>11s} {'time ratio':>10s}")
    variants = _variants(alts)
    errs = {v: [] for v in variants}
    gaps = {v: [] for v in variants}
    secs = dict.fromkeys(variants, 0.0)
    for k, (a, b) in enumerate(pairs):   # the variants in turn on each pair (a shared machine's load moves)
        for name, changes in variants.items():
            with swapped(changes):
                t0 = time.perf_counter()
                f = FT.dense_flow(a[None], b[None], device="cpu")[0]
                secs[name] += time.perf_counter() - t0
            if not changes:
                ours = f
            errs[name].append(np.linalg.norm(f - ref[k], axis=2).ravel())
            gaps[name].append(np.linalg.norm(f - ours, axis=2).max())
    for name in variants:
        e = np.concatenate(errs[name])
        print(f"{name:28s} {e.max():10.4g} {np.quantile(e, 0.99):9.2g} {max(gaps[name]):11.4g} "
              f"{secs[name] / secs['flow_torch as it is']:10.2f}")


def bench_tracks(n, alts):
    from lipcal.tracking.track import track_video

    print(f"\ntracks of the first {n} frames: the torch backend with each alternative against the OpenCV backend "
          f"(largest distance of a point, px; frames over 0.1 px)")
    names = ["flow_torch as it is", "kornia resize(area)", "kornia remap"]
    print(f"{'video':9s} " + " ".join(f"{v:>26s}" for v in names))
    with tempfile.TemporaryDirectory() as tmp:
        for video in VIDEOS:
            clip = Path(tmp) / f"{video}.mkv"   # FFV1: the decoded frames as they are
            subprocess.run(["ffmpeg", "-v", "error", "-y", "-i", str(ROOT / "sample_videos" / video / "video.mp4"),
                            "-frames:v", str(n), "-c:v", "ffv1", str(clip)], check=True)
            ref = track_video(clip, backend="opencv").points
            cells = []
            for name in names:
                with swapped(_variants(alts)[name]):
                    d = np.linalg.norm(track_video(clip, backend="torch").points - ref, axis=2).max(axis=1)
                cells.append(f"{d.max():.4f} ({(d > 0.1).sum()})")
            print(f"{video:9s} " + " ".join(f"{c:>26s}" for c in cells), flush=True)


def bench_similarity(fits):
    import torch
    from kornia.geometry.ransac import RANSAC

    from lipcal.tracking import flow as FL

    def kornia_fit(src, dst, threshold):   # kornia has no similarity model: its affine one, then our refit
        _, inl = RANSAC("affine", inl_th=float(threshold), max_iter=10, confidence=0.995, seed=0)(
            torch.tensor(src, dtype=torch.float32), torch.tensor(dst, dtype=torch.float32))
        inl = inl.numpy().astype(bool)
        return (FL._similarity_lsq(src[inl], dst[inl]) if inl.sum() >= 3 else np.eye(2, 3)), inl

    kornia_fit(*fits[0])   # its first call sets up what later ones reuse
    moved, same, t_cv, t_k = [], 0, [], []
    for src, dst, th in fits:
        t0 = time.perf_counter()
        m1, i1 = FL.fit_similarity(src, dst, threshold=th)
        t1 = time.perf_counter()
        m2, i2 = kornia_fit(src, dst, th)
        t_cv.append(t1 - t0)
        t_k.append(time.perf_counter() - t1)
        moved.append(np.linalg.norm(FL.apply_similarity(m1, src) - FL.apply_similarity(m2, src), axis=1).max())
        same += bool(np.array_equal(i1, i2))
    moved = np.array(moved)
    print(f"\nthe head's similarity on {len(fits)} fits: kornia RANSAC('affine') and the least-squares similarity "
          f"of its inliers against fit_similarity (OpenCV): the same inliers in {same}, skin points {moved.max():.3f} "
          f"px apart at most (over 0.1 px in {(moved > 0.1).sum()}), time ratio {np.median(t_k) / np.median(t_cv):.1f}"
          f" ({np.median(t_cv) * 1e6:.0f} us for OpenCV's)")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--frames", type=int, default=31, help="frames of each sample video for the crops (default 31)")
    ap.add_argument("--tracks", type=int, default=0, help="also compare the tracks of this many frames (0: no)")
    args = ap.parse_args(argv)
    import cv2
    import torch

    from lipcal.tracking import flow_torch as FT

    FT._load()   # binds torch in the module: the benchmark calls its operations directly
    torch.set_num_threads(1)
    version, alts = alternatives()
    print(f"kornia {version}, torch {torch.__version__}, OpenCV {cv2.__version__}")
    crops, fits = {}, []
    for v in VIDEOS:
        crops[v], f = crops_and_fits(v, args.frames)
        fits += f
    sizes = sorted({a.shape for ps in crops.values() for a, _ in ps})
    print(f"{sum(map(len, crops.values()))} crop pairs, {sizes[0]} to {sizes[-1]} px")
    bench_ops([p for ps in crops.values() for p in ps], alts)
    bench_fields(crops, alts)
    if args.tracks:
        bench_tracks(args.tracks, alts)
    bench_similarity(fits)


if __name__ == "__main__":
    main()
