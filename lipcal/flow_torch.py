"""A torch/kornia backend for the tracker's dense refinement (the optional extra ``lipcal[torch]``).

The default tracker (:class:`lipcal.flow.LipFlow`) predicts each frame's lip
motion with OpenCV's DIS dense flow on the mouth's crop, one frame pair at a
time, and refines it with LK. This backend replaces that dense step with a
coarse-to-fine dense Lucas-Kanade flow written in torch (kornia's Gaussian
pyramid and Sobel gradients; window sums by average pooling, ``grid_sample`` warps), computed for
many frame pairs at once: :func:`dense_flow` takes a batch of pairs (frames of
one video or of several, cropped to one size), on the GPU when there is one,
else on the CPU. Everything after the dense step (LK refinement, drift
correction, edge snapping, smoothing) is the default tracker's.

:class:`TorchLipFlow` holds the video's gray frames; at :meth:`start` and when
it runs past the computed frames it computes the flows of the next ``batch``
frame pairs on one crop around the mouth (margin: the lips and head can move
``dense_margin`` mouth widths in a batch), and :meth:`_dense_displacements`
samples them at the lip points' helpers. :func:`track_video` is
:func:`lipcal.track.track_video` with this backend.

torch and kornia are imported only here, and only when called.

Measured (CPU, no GPU was available; ``tools/bench_corpus.py``): this dense LK
does NOT reproduce DIS on the sample videos' fast lip motion. On 12 frame pairs
of the fast sample with the largest motion (6-16 px), sampled at the true lip
points, DIS errs by 1.7 px on average and this flow by 3.0 px (max 14 vs
22 px); through the whole tracker, over the first 60 frames of the fast and
slow samples, the points differ from the OpenCV backend's by a median of
0.22 / 0.51 px and up to 22 / 19 px, the head-compensated lip displacements by
up to 1.0 / 4.2 px; on CPU it runs at ~1 frame/s against OpenCV's ~15-18. The
0.1 px agreement the issue asks for is not reached: use the default
backend for calibration; this one is a batched, GPU-capable starting point.
"""

from __future__ import annotations

import numpy as np

from .errors import ParameterError
from .flow import LipFlow

__all__ = ["available", "default_device", "dense_flow", "TorchLipFlow", "track_video"]


def available():
    """Whether torch and kornia can be imported."""
    try:
        import kornia  # noqa: F401
        import torch  # noqa: F401
    except ImportError:
        return False
    return True


def _require():
    if not available():
        raise ParameterError("the torch backend needs torch and kornia: pip install 'lipcal[torch]'")
    import torch

    return torch


def default_device():
    """``cuda`` when a GPU is visible to torch, else ``cpu``."""
    torch = _require()
    return "cuda" if torch.cuda.is_available() else "cpu"


def _warp(img, flow):
    """``img`` sampled at ``x + flow`` (bilinear, border replicated); img (B,1,H,W), flow (B,2,H,W) px."""
    import torch
    import torch.nn.functional as F

    b, _, h, w = img.shape
    ys, xs = torch.meshgrid(torch.arange(h, device=img.device, dtype=img.dtype),
                            torch.arange(w, device=img.device, dtype=img.dtype), indexing="ij")
    gx = (xs + flow[:, 0]) * (2.0 / max(w - 1, 1)) - 1.0
    gy = (ys + flow[:, 1]) * (2.0 / max(h - 1, 1)) - 1.0
    return F.grid_sample(img, torch.stack([gx, gy], dim=-1), mode="bilinear", padding_mode="border",
                         align_corners=True)


def dense_flow(prev, nxt, *, levels=4, win=15, iters=4, reg_share=0.05, max_step=1.0, device=None):
    """Dense optical flow from ``prev`` to ``nxt`` for a batch of frame pairs (coarse-to-fine Lucas-Kanade).

    Parameters
    ----------
    prev, nxt : ndarray, shape (B, H, W) uint8, or torch tensors of that shape
        Gray frames; pair ``i`` is ``(prev[i], nxt[i])``.
    levels : int
        Pyramid levels (each halves the size): motions up to ~``win * 2**(levels-1) / 2`` px.
    win : int
        Odd window (px) of the local least squares.
    iters : int
        Gauss-Newton iterations per level.
    reg_share : float
        Damping of each window's normal equations, as a share of the mean structure tensor trace.
    max_step : float
        Largest update per iteration (px at that level).
    device : str, optional
        Default :func:`default_device`.

    Returns
    -------
    ndarray, shape (B, H, W, 2) float32
        ``(dx, dy)`` px: the content at ``(x, y)`` of ``prev`` is at ``(x + dx, y + dy)`` in ``nxt``.

    Examples
    --------
    >>> import numpy as np, cv2
    >>> rng = np.random.default_rng(0)
    >>> a = cv2.GaussianBlur((rng.random((64, 64)) * 255).astype(np.uint8), (0, 0), 2.0)
    >>> b = np.roll(a, (1, 3), axis=(0, 1))              # 3 px right, 1 px down
    >>> f = dense_flow(a[None], b[None], device="cpu")   # doctest: +SKIP
    >>> np.round(np.median(f[0, 16:48, 16:48], axis=(0, 1)), 1).tolist()   # doctest: +SKIP
    [3.0, 1.0]
    """
    torch = _require()
    import torch.nn.functional as F
    from kornia.filters import gaussian_blur2d, spatial_gradient
    from kornia.geometry.transform import build_pyramid

    def box(x):  # window mean, reflected borders (avg_pool is much faster than a box convolution on CPU)
        r = win // 2
        return F.avg_pool2d(F.pad(x, (r, r, r, r), mode="replicate"), win, stride=1)

    if not isinstance(win, int) or win < 3 or win % 2 == 0:
        raise ParameterError(f"win must be an odd integer >= 3, got {win!r}")
    if not isinstance(levels, int) or levels < 1:
        raise ParameterError(f"levels must be a positive integer, got {levels!r}")
    dev = default_device() if device is None else device
    a = torch.as_tensor(np.asarray(prev) if not torch.is_tensor(prev) else prev)
    b = torch.as_tensor(np.asarray(nxt) if not torch.is_tensor(nxt) else nxt)
    if a.ndim != 3 or a.shape != b.shape:
        raise ParameterError(f"prev and nxt must both be (B, H, W), got {tuple(a.shape)} and {tuple(b.shape)}")
    h, w = a.shape[1:]
    lv = max(1, min(levels, int(np.floor(np.log2(max(2, min(h, w)) / 8.0))) + 1))
    with torch.no_grad():
        a = a.to(dev, torch.float32).unsqueeze(1) / 255.0
        b = b.to(dev, torch.float32).unsqueeze(1) / 255.0
        pa = build_pyramid(a, lv - 1) if lv > 1 else [a]
        pb = build_pyramid(b, lv - 1) if lv > 1 else [b]
        flow = None
        for A, B in zip(reversed(pa), reversed(pb)):
            if flow is None:
                flow = torch.zeros(A.shape[0], 2, *A.shape[2:], device=dev)
            else:
                sy, sx = A.shape[2] / flow.shape[2], A.shape[3] / flow.shape[3]
                flow = torch.nn.functional.interpolate(flow, size=A.shape[2:], mode="bilinear", align_corners=True)
                flow = flow * torch.tensor([sx, sy], device=dev).view(1, 2, 1, 1)
            g = spatial_gradient(A, mode="sobel", normalized=True)  # (B,1,2,H,W): d/dx, d/dy per px
            ix, iy = g[:, :, 0], g[:, :, 1]
            ixx, ixy, iyy = box(torch.cat([ix * ix, ix * iy, iy * iy], dim=1)).split(1, dim=1)
            # Tikhonov damping (a share of the mean structure tensor): flat windows keep the coarser flow
            reg = reg_share * (ixx + iyy).mean(dim=(1, 2, 3), keepdim=True) + 1e-12
            ixx, iyy = ixx + reg, iyy + reg
            det = ixx * iyy - ixy * ixy
            for _ in range(iters):
                it = _warp(B, flow) - A
                bx, by = box(torch.cat([ix * it, iy * it], dim=1)).split(1, dim=1)
                du = -(iyy * bx - ixy * by) / det
                dv = -(ixx * by - ixy * bx) / det
                flow = flow + torch.cat([du, dv], dim=1).clamp(-max_step, max_step)
            flow = gaussian_blur2d(flow, (5, 5), (1.0, 1.0), border_type="replicate")
        return flow.permute(0, 2, 3, 1).cpu().numpy()


class TorchLipFlow(LipFlow):
    """:class:`lipcal.flow.LipFlow` with its dense prediction computed by :func:`dense_flow` in batches.

    Parameters
    ----------
    frames : sequence of ndarray (H, W) uint8
        The video's gray frames, in order (the tracker is fed the same frames).
    batch : int
        Frame pairs per batch.
    device : str, optional
        Default :func:`default_device`.
    **options
        Of :class:`lipcal.flow.LipFlow`.
    """

    def __init__(self, frames, *, batch=32, device=None, levels_dense=4, win_dense=15, **options):
        super().__init__(**options)
        if not isinstance(batch, int) or batch < 1:
            raise ParameterError(f"batch must be a positive integer, got {batch!r}")
        self.frames = list(frames)
        self.batch = batch
        self.device = device
        self.levels_dense = levels_dense
        self.win_dense = win_dense
        self.cursor_ = 0
        self.flows_ = {}

    def _locate(self, img, start):
        for i in range(start, len(self.frames)):
            if self.frames[i] is img or np.array_equal(self.frames[i], img):
                return i
        raise ParameterError("TorchLipFlow was given a frame that is not in its frame list; "
                             "build it with the video's frames")

    def start(self, gray, points, *, skin_points=None):
        out = super().start(gray, points, skin_points=skin_points)
        self.cursor_ = self._locate(gray, 0)
        self.flows_ = {}
        return out

    def _compute_from(self, i, points):
        """Flows of pairs (i, i+1) ... on a crop around ``points`` (helpers' positions)."""
        w = self.mouth_width_
        h_img, w_img = self.frames[0].shape
        m = (self.dense_margin + 0.3) * w
        x0 = int(max(0, points[:, 0].min() - m))
        x1 = int(min(w_img, points[:, 0].max() + m + 1))
        y0 = int(max(0, points[:, 1].min() - m))
        y1 = int(min(h_img, points[:, 1].max() + m + 1))
        j = min(len(self.frames) - 1, i + self.batch)
        prev = np.stack([f[y0:y1, x0:x1] for f in self.frames[i:j]])
        nxt = np.stack([f[y0:y1, x0:x1] for f in self.frames[i + 1:j + 1]])
        fl = dense_flow(prev, nxt, levels=self.levels_dense, win=self.win_dense, device=self.device)
        self.flows_ = {i + n: (fl[n], x0, y0, x1, y1) for n in range(j - i)}

    def _dense_displacements(self, a, b, helpers, cuts):
        import cv2

        i = self._locate(b, self.cursor_) - 1
        self.cursor_ = i + 1
        entry = self.flows_.get(i)
        if entry is not None:
            _, x0, y0, x1, y1 = entry
            pad = 0.1 * self.mouth_width_
            inside = (helpers[:, 0].min() - pad >= x0 and helpers[:, 0].max() + pad < x1
                      and helpers[:, 1].min() - pad >= y0 and helpers[:, 1].max() + pad < y1)
            if not inside:
                entry = None
        if entry is None:
            self._compute_from(i, helpers)
            entry = self.flows_[i]
        fl, x0, y0, _, _ = entry
        q = (helpers - [x0, y0]).astype(np.float32)
        v = cv2.remap(fl, q[:, 0].reshape(-1, 1), q[:, 1].reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
        return np.array([np.median(v[cuts[k]:cuts[k + 1]], axis=0) for k in range(len(cuts) - 1)])


def track_video(path, *, batch=32, device=None, **options):
    """:func:`lipcal.track.track_video` with the torch dense backend (reads the gray frames first).

    Parameters
    ----------
    path : str or Path
    batch : int
        Frame pairs per dense-flow batch.
    device : str, optional
        ``cuda`` or ``cpu`` (default: the GPU when there is one).
    **options
        Of :func:`lipcal.track.track_video` (``flow`` excepted).

    Returns
    -------
    lipcal.track.Tracks
    """
    _require()
    from . import track as T
    from .video import iter_frames

    if "flow" in options:
        raise ParameterError("track_video of the torch backend builds its own flow; do not pass flow=")
    frames = [fr.image for fr in iter_frames(path, gray=True)]
    return T.track_video(path, flow=TorchLipFlow(frames, batch=batch, device=device), **options)
