"""Render lipcal's sample speaker over other real portraits, with truth, so tracking is not judged on one face.

The sample videos (tools/make_sample_videos.py) are rendered over scikit-image's astronaut;
the same speaker, animation and render settings are rendered here over:

- ``hopper``: matplotlib's sample photograph of Grace Hopper (``grace_hopper.jpg``, US Navy,
  public domain), at the habitual rate;
- ``grid_lbax4n``, ``grid_pwij3p``: frame 0 of two clips of the GRID corpus shipped in
  ``tests/data/grid`` (M. Cooke, J. Barker, S. Cunningham, X. Shao 2006, CC BY 4.0), at the
  slow and the fast rate: 360x288 video frames, so the rendered face is a 3.6x enlargement.

Each photograph's mouth is found by the landmark model (:func:`lipcal.tracking.landmarks.find_landmark_lips`);
the photograph is turned about the mouth until the corners are level, its own lips (the mesh's outer
lip contour grown by 0.12 mouth widths) are painted out, and it is cropped with the astronaut's
proportions (mouth width 43/150 of the crop's height, the mouth 30/43 mouth widths below its
middle), as a :class:`lipcal.synth.render.FacePhoto`. Each video: ``<out>/<name>/video.mp4``
(640x480, no audio), ``points.csv`` (the sample videos' layout) and ``meta.json``.

Usage::

    python tools/make_portrait_videos.py [--out DIR] [--seconds S] [NAMES...]

(default: all three into ``out/portraits``, about a minute.)
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
GRID = ROOT / "tests" / "data" / "grid"
PORTRAITS = {"hopper": "habitual", "grid_lbax4n": "slow", "grid_pwij3p": "fast"}


def picture(name):
    """The portrait (h, w, 3) uint8 BGR of a name in :data:`PORTRAITS`."""
    import cv2

    if name == "hopper":
        import matplotlib.cbook

        with matplotlib.cbook.get_sample_data("grace_hopper.jpg") as f:
            data = np.frombuffer(f.read(), np.uint8)
        return cv2.imdecode(data, cv2.IMREAD_COLOR)
    if name.startswith("grid_"):
        from lipcal.tracking.video import iter_frames

        return next(iter_frames(GRID / f"{name[5:]}.mpg", stop=1)).image
    raise ValueError(f"unknown portrait {name!r}: one of {', '.join(PORTRAITS)}")


def face_photo(bgr):
    """A :class:`lipcal.synth.render.FacePhoto` of a portrait (see the module)."""
    import cv2

    from lipcal.synth.render import FacePhoto
    from lipcal.tracking.landmarks import find_landmark_lips

    lips = find_landmark_lips(bgr)
    L, R = lips.points[0], lips.points[1]
    angle = float(np.degrees(np.arctan2(R[1] - L[1], R[0] - L[0])))
    c = 0.5 * (L + R)
    M = cv2.getRotationMatrix2D((float(c[0]), float(c[1])), angle, 1.0)
    level = cv2.warpAffine(bgr, M, (bgr.shape[1], bgr.shape[0]), flags=cv2.INTER_CUBIC,
                           borderMode=cv2.BORDER_REFLECT)
    lips = find_landmark_lips(level)
    p = lips.points
    width = lips.mouth_width
    cx = 0.5 * (p[0, 0] + p[1, 0])
    cy = 0.5 * (0.5 * (p[0, 1] + p[1, 1]) + 0.5 * (p[3, 1] + p[4, 1]))
    # the photograph's own lips, grown by 0.12 mouth widths (the renderer's lips are thinner than
    # most real ones: a ring of the old lips would show around them)
    poly = np.vstack([lips.contours["upper_outer"], lips.contours["lower_outer"][::-1]])
    centre = poly.mean(axis=0)
    d = poly - centre
    grown = centre + d * (1.0 + 0.12 * width / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-9))
    return FacePhoto(image=np.ascontiguousarray(cv2.cvtColor(level, cv2.COLOR_BGR2RGB)), mouth=(float(cx), float(cy)),
                     mouth_width=float(width), crop_height=float(width * 150.0 / 43.0),
                     crop_centre_y=float(cy - width * 30.0 / 43.0), own_mouth=grown)


def render_portrait(name, out, *, seconds=None, rate_label=None):
    """Render the sample speaker over portrait ``name`` into ``out/name``; returns the folder."""
    from lipcal.profile import atomic_write_bytes
    from lipcal.synth.render import render_video
    from tools.make_sample_videos import RATES, RENDER, SEED, make_animation, points_csv, sample_profile

    label = rate_label or PORTRAITS[name]
    photo = face_photo(picture(name))
    folder = Path(out) / name
    folder.mkdir(parents=True, exist_ok=True)
    rate, repeats = RATES[label]
    anim = make_animation(sample_profile(), rate, repeats, max_seconds=seconds)
    res = render_video(anim, folder / "video.mp4", size=RENDER["size"], fps=RENDER["fps"], audio=False,
                       head_motion_px=RENDER["head_motion_px"], noise_sd=RENDER["noise_sd"], crf=RENDER["crf"],
                       seed=SEED + int(rate), photo=photo)
    atomic_write_bytes(folder / "points.csv", points_csv(anim, res))
    meta = {"portrait": name, "rate": label, "frames": res.n_frames, "mm_per_px": res.mm_per_px,
            "photo_mouth": list(photo.mouth), "photo_mouth_width_px": photo.mouth_width}
    atomic_write_bytes(folder / "meta.json", (json.dumps(meta, indent=1) + "\n").encode("utf-8"))
    return folder


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help=f"portraits among {', '.join(PORTRAITS)} (default: all)")
    ap.add_argument("--out", default=str(ROOT / "out" / "portraits"), help="output folder (default out/portraits)")
    ap.add_argument("--seconds", type=float, default=None, help="cut each video to this many seconds")
    args = ap.parse_args(argv)
    unknown = sorted(set(args.names) - set(PORTRAITS))
    if unknown:
        ap.error(f"unknown portrait {', '.join(unknown)}: choose among {', '.join(PORTRAITS)}")
    for name in args.names or list(PORTRAITS):
        folder = render_portrait(name, args.out, seconds=args.seconds)
        print(f"{name}: {folder}")
    return 0


if __name__ == "__main__":
    sys.path.insert(0, str(ROOT))
    sys.exit(main())
