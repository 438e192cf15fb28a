"""A torch backend for the tracker's dense step (the optional extra ``lipcal[torch]``).

The default tracker (:class:`lipcal.tracking.flow.LipFlow`) predicts each frame's lip
motion with OpenCV's DIS dense flow (``PRESET_MEDIUM``) on a crop around the
mouth and refines it with LK. The later steps (forward-backward checked LK,
median flow, the fall-back to the dense value where LK disagrees by over 1 px,
the re-registration to frame 0) take the dense prediction as it is, so two dense
methods that differ by a pixel give tracks that differ by a pixel: a backend that
agrees with the default one must compute the same field on the same crop
(docs/design/torch-backend.md).

:func:`dense_flow` is DIS written in torch, step for step as OpenCV 5 computes
it (Kroeger et al. 2016): an INTER_AREA pyramid (coarsest and finest scale from
the image size as OpenCV picks them, :func:`dis_scales`: on an image under 46 px
on its longer side the finest scale 1 becomes 0, and OpenCV's DIS object keeps
that), per scale the patch inverse search (8x8 patches, stride
3, mean-normalised, 12 + 12 Gauss-Newton steps in a forward and a backward pass
over OpenCV's 8 fixed stripes with spatial propagation, here as a wavefront over
the stripes' anti-diagonals), the densification (photometric weights), and the
variational refinement (5 fixed-point x 5 red-black SOR iterations, colour and
gradient constancy, alpha 20, delta 5, gamma 10, epsilon 0.01), bilinear
upscaling between scales. It runs on a batch of frame pairs of one size (frames
of one video or of several), on the GPU when torch sees one, else on the CPU
(one thread: the work is many small operations). Against ``cv2.DISOpticalFlow``
(tests): the pyramid and gradients are equal, the refinement and the whole field
equal to float rounding (<= 0.002 px on sample crops).

:class:`TorchLipFlow` is a LipFlow whose dense step is :func:`dense_flow` on the
exact crop the default backend uses (``LipFlow._dense_crop``), with the settings
the default backend's DIS object has by then; it computes the next frame pairs in
one batch on the current crop and uses each only if the tracker asks for that crop
of those frames (the crop follows the lips: the batch doubles while it stays put
and restarts at one when it moves; a frame rescaled to the reference's light is
computed alone from the frame given).

:func:`~lipcal.tracking.batch.track_videos` tracks several videos at once, one thread each, and a
:class:`DenseBatcher` computes the dense requests of all of them together: once
every tracker is waiting on it (or done) it concatenates the requests of one crop
size into one :func:`dense_flow` call. A pair's field does not depend on what else
is in its batch, so every video's tracks are those it gets alone. How often
requests can be merged depends on the crops: each follows its own lips, so two
videos' crops share a size only by chance (``tools/bench_corpus.py`` counts it).

It takes the image gradients from kornia; the pyramid, the warps and the rest are written here, as kornia's do
other arithmetic than OpenCV's (docs/design/kornia.md). torch and kornia are imported only here, and only when
called.
"""

from __future__ import annotations

import importlib
import math
import threading
import time
from dataclasses import dataclass

import numpy as np

from ..errors import ParameterError
from .flow import LipFlow, robust_groups

__all__ = ["available", "require_torch", "default_device", "dense_flow", "dis_scales", "DISScales", "DenseBatcher",
           "BatchCancelled", "check_batch_options", "TorchLipFlow"]


def _missing():
    """The first of the backend's packages (torch, kornia) that cannot be imported, or None."""
    for name in ("torch", "kornia"):
        try:
            importlib.import_module(name)
        except ImportError:
            return name
    return None


def available():
    """Whether torch and kornia can be imported."""
    return _missing() is None


def require_torch():
    """torch, once torch and kornia are known to import; else a ParameterError that names the missing one."""
    missing = _missing()
    if missing is not None:
        raise ParameterError(f"the torch backend needs torch and kornia ({missing} is not installed): "
                             f"pip install 'lipcal[torch]'")
    import torch

    return torch


def default_device():
    """``cuda`` when a GPU is visible to torch, else ``cpu``."""
    torch = require_torch()
    return "cuda" if torch.cuda.is_available() else "cpu"


# OpenCV's DIS PRESET_MEDIUM: patch size, patch stride, I1 border, EPS and INF of dis_flow.cpp
PSZ, PSTR, BSZ, EPS, INF = 8, 3, 16, 0.001, 1e10
DIS_VR_EPSILON = 0.01  # OpenCV 5's DIS refines with epsilon 0.01 (getVariationalRefinementEpsilon), not VR's 0.001
torch = F = kfilters = None  # bound by _load() on first use (torch and kornia stay optional)


def _load():
    global torch, F, kfilters
    torch = require_torch()
    import kornia.filters as kfilters_
    import torch.nn.functional as F_

    F, kfilters = F_, kfilters_
    return torch


def _area_taps(n_src, n_dst):
    """OpenCV INTER_AREA taps of a downscale: (index (n_dst, K), weight (n_dst, K) float32), in OpenCV's order."""
    scale = n_src / n_dst
    taps = []
    for dx in range(n_dst):
        fsx1 = dx * scale
        fsx2 = fsx1 + scale
        cell = min(scale, n_src - fsx1)
        sx1, sx2 = math.ceil(fsx1), math.floor(fsx2)
        sx2 = min(sx2, n_src - 1)
        sx1 = min(sx1, sx2)
        t = []
        if sx1 - fsx1 > 1e-3:
            t.append((sx1 - 1, (sx1 - fsx1) / cell))
        for sx in range(sx1, sx2):
            t.append((sx, 1.0 / cell))
        if fsx2 - sx2 > 1e-3:
            t.append((sx2, min(min(fsx2 - sx2, 1.0), cell) / cell))
        taps.append(t)
    k = max(len(t) for t in taps)
    idx = np.zeros((n_dst, k), np.int64)
    wt = np.zeros((n_dst, k), np.float32)
    for d, t in enumerate(taps):
        for m, (i, a) in enumerate(t):
            idx[d, m], wt[d, m] = i, a
    return idx, wt


def area_half(img, h, w):
    """cv2.resize(img, (w, h), INTER_AREA) of a (B, H, W) float tensor of uint8 values."""
    B, H, W = img.shape
    if H == 2 * h and W == 2 * w:
        s = img[:, 0::2, 0::2] + img[:, 0::2, 1::2] + img[:, 1::2, 0::2] + img[:, 1::2, 1::2]
        return torch.floor((s + 2) / 4)
    xi, xw = (torch.as_tensor(v, device=img.device) for v in _area_taps(W, w))
    yi, yw = (torch.as_tensor(v, device=img.device) for v in _area_taps(H, h))
    buf = torch.zeros(B, H, w, device=img.device)
    for k in range(xi.shape[1]):   # horizontal pass, float32, taps in order
        buf = buf + img[:, :, xi[:, k]] * xw[:, k]
    out = None
    for k in range(yi.shape[1]):   # vertical pass
        term = yw[:, k, None] * buf[:, yi[:, k], :]
        out = term if out is None else out + term
    return torch.round(out).clamp(0, 255)


def sobel3(img):
    """cv2.spatialGradient (3x3 Sobel, BORDER_REFLECT_101) of (B, h, w) float -> (gx, gy), with kornia's filters.

    kornia's Sobel kernels correlated over a reflected border (``spatial_gradient`` itself replicates the border, which
    OpenCV does not). The images are integer grey levels (the pyramid's), so the result is exact on any device and
    precision of convolution, TF32 included (docs/design/kornia.md).
    """
    k = kfilters.get_spatial_gradient_kernel2d("sobel", 1)   # (2, 3, 3): d/dx, d/dy
    x = img[:, None]
    gx = kfilters.filter2d(x, k[0:1], border_type="reflect")[:, 0]
    gy = kfilters.filter2d(x, k[1:2], border_type="reflect")[:, 0]
    return gx, gy


def _ssd_setup(I1e, i, j, ux, uy, h, w, psz=PSZ):
    """Bilinear weights and the (psz+1)^2 I1 window of patches at top-left (i, j) shifted by (ux, uy). Shapes (n,)."""
    iI = torch.clamp(i + uy + BSZ, BSZ - psz + 1.0, BSZ + h - 1.0)
    jI = torch.clamp(j + ux + BSZ, BSZ - psz + 1.0, BSZ + w - 1.0)
    fi, fj = torch.floor(iI), torch.floor(jI)
    w11 = (iI - fi) * (jI - fj)
    w10 = (iI - fi) * (fj + 1 - jI)
    w01 = (fi + 1 - iI) * (jI - fj)
    w00 = (fi + 1 - iI) * (fj + 1 - jI)
    return fi.long(), fj.long(), w00, w01, w10, w11


def _patch_diff(I1e, b, P0, i, j, ux, uy, h, w):
    """diff (n, psz, psz) between I1 (bilinear at the shifted patch) and the I0 patch P0 (n, psz, psz)."""
    psz = P0.shape[1]
    fi, fj, w00, w01, w10, w11 = _ssd_setup(I1e, i, j, ux, uy, h, w, psz)
    we = I1e.shape[2]
    r9 = torch.arange(psz + 1, device=fi.device)
    off = r9[:, None] * we + r9[None, :]                                   # (9, 9) offsets in a row-major image
    base = (b * I1e.shape[1] + fi) * we + fj
    win = I1e.reshape(-1)[base[:, None, None] + off]                       # (n, 9, 9)
    A, Bm, C, D = win[:, :-1, :-1], win[:, :-1, 1:], win[:, 1:, :-1], win[:, 1:, 1:]
    e = lambda x: x[:, None, None]  # noqa: E731
    return e(w00) * A + e(w01) * Bm + e(w10) * C + e(w11) * D - P0


def _ssd(d):
    n = float(d.shape[1] * d.shape[2])
    s = d.sum(dim=(1, 2))
    return (d * d).sum(dim=(1, 2)) - s * s / n, s


def _cells_order(hs, ws, nstripes=8):
    """For the forward and backward passes: per diagonal step, the cells (is, js) and their two spatial neighbours."""
    sz = int(math.ceil(hs / nstripes))
    passes = []
    for direction in (1, -1):
        steps = {}
        for s in range(nstripes):
            a, e = min(s * sz, hs), min((s + 1) * sz, hs)
            for is_ in range(a, e):
                r = is_ - a if direction == 1 else e - 1 - is_
                for js in range(ws):
                    c = js if direction == 1 else ws - 1 - js
                    has_h = c > 0
                    has_v = r > 0
                    steps.setdefault(r + c, []).append((is_, js, has_h, js - direction, has_v, is_ - direction))
        passes.append([np.array(steps[k]) for k in sorted(steps)])
    return passes


def inverse_search(I0, I1, I0x, I0y, Ux, Uy, n_iter=12, psz=PSZ):
    """Sparse flow Sx, Sy (B, hs, ws) by DIS patch inverse search with spatial propagation (8 stripes)."""
    B, h, w = I0.shape
    dev = I0.device
    ws, hs = 1 + (w - psz) // PSTR, 1 + (h - psz) // PSTR
    I1e = F.pad(I1[:, None], (BSZ, BSZ, BSZ, BSZ), mode="replicate")[:, 0]
    def unf(x):
        return F.unfold(x[:, None], psz, stride=PSTR).view(B, psz, psz, hs, ws).permute(0, 3, 4, 1, 2)

    P0, Px, Py = unf(I0), unf(I0x), unf(I0y)      # (B, hs, ws, 8, 8)
    xx = (Px.double() ** 2).sum(dim=(3, 4)).float()
    yy = (Py.double() ** 2).sum(dim=(3, 4)).float()
    xy = (Px.double() * Py.double()).sum(dim=(3, 4)).float()
    gxs = Px.double().sum(dim=(3, 4)).float()
    gys = Py.double().sum(dim=(3, 4)).float()
    det = xx * yy - xy * xy
    det = torch.where(det.abs() < EPS, torch.full_like(det, EPS), det)
    iH11, iH12, iH22 = yy / det, -xy / det, xx / det
    c = psz // 2
    Sx = Ux[:, c::PSTR, c::PSTR][:, :hs, :ws].clone()
    Sy = Uy[:, c::PSTR, c::PSTR][:, :hs, :ws].clone()
    for steps in _cells_order(hs, ws):
        for cells in steps:
            n = cells.shape[0]
            bi = torch.arange(B, device=dev).repeat_interleave(n)
            ci = torch.as_tensor(np.tile(cells[:, 0], B), device=dev)
            cj = torch.as_tensor(np.tile(cells[:, 1], B), device=dev)
            hh = torch.as_tensor(np.tile(cells[:, 2], B).astype(bool), device=dev)
            hj = torch.as_tensor(np.tile(np.clip(cells[:, 3], 0, ws - 1), B), device=dev)
            hv = torch.as_tensor(np.tile(cells[:, 4], B).astype(bool), device=dev)
            vi = torch.as_tensor(np.tile(np.clip(cells[:, 5], 0, hs - 1), B), device=dev)
            pi = (ci * PSTR).float()
            pj = (cj * PSTR).float()
            p0 = P0[bi, ci, cj]
            # the three candidates (own, horizontal and vertical neighbour's) in one evaluation, then chosen in order
            cand_x = torch.cat([Sx[bi, ci, cj], Sx[bi, ci, hj], Sx[bi, vi, cj]])
            cand_y = torch.cat([Sy[bi, ci, cj], Sy[bi, ci, hj], Sy[bi, vi, cj]])
            rep = lambda x: torch.cat([x, x, x])  # noqa: E731
            cs, _ = _ssd(_patch_diff(I1e, rep(bi), rep(p0), rep(pi), rep(pj), cand_x, cand_y, h, w))
            m = bi.shape[0]
            sx, sy, best = cand_x[:m], cand_y[:m], cs[:m]
            for k, mask in ((1, hh), (2, hv)):
                take = mask & (cs[k * m:(k + 1) * m] < best)
                best = torch.where(take, cs[k * m:(k + 1) * m], best)
                sx = torch.where(take, cand_x[k * m:(k + 1) * m], sx)
                sy = torch.where(take, cand_y[k * m:(k + 1) * m], sy)
            ux, uy = sx.clone(), sy.clone()
            h11, h12, h22 = iH11[bi, ci, cj], iH12[bi, ci, cj], iH22[bi, ci, cj]
            gx, gy = gxs[bi, ci, cj], gys[bi, ci, cj]
            px, py = Px[bi, ci, cj], Py[bi, ci, cj]
            prev = torch.full_like(ux, INF)
            active = torch.ones_like(hh)
            for _ in range(n_iter):
                d = _patch_diff(I1e, bi, p0, pi, pj, ux, uy, h, w)
                ssd, sd = _ssd(d)
                dUx = (d * px).sum(dim=(1, 2)) - sd * gx / (psz * psz)
                dUy = (d * py).sum(dim=(1, 2)) - sd * gy / (psz * psz)
                dx = h11 * dUx + h12 * dUy
                dy = h12 * dUx + h22 * dUy
                ux = torch.where(active, ux - dx, ux)
                uy = torch.where(active, uy - dy, uy)
                active = active & ~(ssd >= prev)
                prev = ssd
                if not bool(active.any()):
                    break
            keep = torch.sqrt((ux - sx) ** 2 + (uy - sy) ** 2) <= psz
            Sx[bi, ci, cj] = torch.where(keep, ux, sx)
            Sy[bi, ci, cj] = torch.where(keep, uy, sy)
    return Sx, Sy


def _overlaps(n, psz=PSZ):
    """For each pixel row (or column) 0..n-1: the sparse rows overlapping it (n, K) and a validity mask."""
    start, end = 0, -1
    k_max = -(-psz // PSTR)
    idx = np.zeros((n, k_max), np.int64)
    ok = np.zeros((n, k_max), bool)
    for i in range(n):
        if i % PSTR == 0 and i + psz <= n:
            end += 1
        if i - psz >= 0 and (i - psz) % PSTR == 0 and start < end:
            start += 1
        k = np.arange(start, end + 1)
        idx[i, :k.size] = k
        ok[i, :k.size] = True
    return idx, ok


def densify(Sx, Sy, I0, I1, psz=PSZ):
    B, h, w = I0.shape
    dev = I0.device
    iy, oky = (torch.as_tensor(v, device=dev) for v in _overlaps(h, psz))
    ix, okx = (torch.as_tensor(v, device=dev) for v in _overlaps(w, psz))
    ii = torch.arange(h, device=dev, dtype=torch.float32)[:, None]
    jj = torch.arange(w, device=dev, dtype=torch.float32)[None, :]
    sum_u = torch.zeros(B, h, w, device=dev)
    sum_v = torch.zeros(B, h, w, device=dev)
    sum_c = torch.zeros(B, h, w, device=dev)
    I1f = I1.reshape(B, -1)
    for a in range(iy.shape[1]):
        for b in range(ix.shape[1]):
            m = (oky[:, a, None] & okx[None, :, b])
            sx = Sx[:, iy[:, a, None], ix[None, :, b]]
            sy = Sy[:, iy[:, a, None], ix[None, :, b]]
            jm = torch.clamp(jj + sx, 0.0, w - 1.0 - EPS)
            im = torch.clamp(ii + sy, 0.0, h - 1.0 - EPS)
            jl, il = jm.long(), im.long()
            ju, iu = jl + 1, il + 1
            def g(r, c):
                return torch.gather(I1f, 1, (r * w + c).reshape(B, -1)).reshape(B, h, w)

            jlf, ilf, juf, iuf = jl.float(), il.float(), ju.float(), iu.float()
            diff = ((jm - jlf) * (im - ilf) * g(iu, ju) + (juf - jm) * (im - ilf) * g(iu, jl)
                    + (jm - jlf) * (iuf - im) * g(il, ju) + (juf - jm) * (iuf - im) * g(il, jl) - I0)
            coef = 1.0 / torch.clamp(diff.abs(), min=1.0)
            coef = torch.where(m, coef, torch.zeros_like(coef))
            sum_u = sum_u + coef * sx
            sum_v = sum_v + coef * sy
            sum_c = sum_c + coef
    return sum_u / sum_c, sum_v / sum_c


def remap_replicate(src, mx, my):
    """cv2.remap(src, mx, my, INTER_LINEAR, BORDER_REPLICATE) of float (B, h, w) (OpenCV 5: float coordinates)."""
    B, h, w = src.shape
    x0, y0 = torch.floor(mx), torch.floor(my)
    fx, fy = mx - x0, my - y0
    x0, y0 = x0.long(), y0.long()
    f = src.reshape(B, -1)

    def g(yy, xx):
        return torch.gather(f, 1, (yy.clamp(0, h - 1) * w + xx.clamp(0, w - 1)).reshape(B, -1)).reshape(B, h, w)
    def lerp(t, a, b):  # a + t (b - a) with one rounding (OpenCV 5's fused multiply-add)
        return (t.double() * (b - a).double() + a.double()).float()
    top = lerp(fx, g(y0, x0), g(y0, x0 + 1))
    bot = lerp(fx, g(y0 + 1, x0), g(y0 + 1, x0 + 1))
    return lerp(fy, top, bot)


def _dx(a):  # cv2.Sobel(a, -1, 1, 0, ksize=1, BORDER_REPLICATE): a[x+1] - a[x-1]
    p = F.pad(a[:, None], (1, 1, 0, 0), mode="replicate")[:, 0]
    return p[:, :, 2:] - p[:, :, :-2]


def _dy(a):
    p = F.pad(a[:, None], (0, 0, 1, 1), mode="replicate")[:, 0]
    return p[:, 2:, :] - p[:, :-2, :]


def variational_refinement(I0, I1, Wu, Wv, *, alpha=20.0, delta=5.0, gamma=10.0, epsilon=0.001, fp_iter=5,
                           sor_iter=5, omega=1.6):
    """OpenCV's VariationalRefinement.calcUV on (B, h, w) images and flow (red-black SOR)."""
    B, h, w = I0.shape
    dev = I0.device
    zeta2, eps2 = np.float32(0.1) ** 2, np.float32(epsilon) ** 2
    zeta2, eps2 = float(zeta2), float(eps2)
    ii = torch.arange(h, device=dev, dtype=torch.float32)[:, None]
    jj = torch.arange(w, device=dev, dtype=torch.float32)[None, :]
    warped = remap_replicate(I1, jj + Wu, ii + Wv)
    avg = I0 * 0.5 + warped * 0.5
    Iz = warped - I0
    Ix, Iy, Ixz, Iyz = _dx(avg), _dy(avg), _dx(Iz), _dy(Iz)
    Ixx, Ixy, Iyy = _dx(Ix), _dy(Ix), _dy(Iy)
    red = ((torch.arange(h, device=dev)[:, None] + torch.arange(w, device=dev)[None, :]) % 2 == 0)
    du = torch.zeros_like(Wu)
    dv = torch.zeros_like(Wv)
    tu, tv = Wu.clone(), Wv.clone()
    a2, d2, g2 = alpha / 2, delta / 2, gamma / 2
    dn = Ix * Ix + Iy * Iy + zeta2
    dnx = Ixx * Ixx + Ixy * Ixy + zeta2
    dny = Iyy * Iyy + Ixy * Ixy + zeta2

    def right(a):  # a[i, j+1], replicated
        return torch.cat([a[:, :, 1:], a[:, :, -1:]], dim=2)

    def down(a):
        return torch.cat([a[:, 1:, :], a[:, -1:, :]], dim=1)

    def shift0(a, axis, k):  # a moved by k along axis, zeros brought in
        z = torch.zeros_like(a)
        if axis == 2:
            if k > 0:
                z[:, :, k:] = a[:, :, :-k]
            else:
                z[:, :, :k] = a[:, :, -k:]
        else:
            if k > 0:
                z[:, k:, :] = a[:, :-k, :]
            else:
                z[:, :k, :] = a[:, -k:, :]
        return z

    for _ in range(fp_iter):
        Ik1z = Iz + Ix * du + Iy * dv
        wt = (d2 / torch.sqrt(Ik1z * Ik1z / dn + eps2)) / dn
        A11 = wt * (Ix * Ix) + zeta2
        A12 = wt * (Ix * Iy)
        A22 = wt * (Iy * Iy) + zeta2
        b1 = -wt * (Iz * Ix)
        b2 = -wt * (Iz * Iy)
        Ik1zx = Ixz + Ixx * du + Ixy * dv
        Ik1zy = Iyz + Ixy * du + Iyy * dv
        wt = g2 / torch.sqrt(Ik1zx * Ik1zx / dnx + Ik1zy * Ik1zy / dny + eps2)
        A11 = A11 + wt * (Ixx * Ixx / dnx + Ixy * Ixy / dny)
        A12 = A12 + wt * (Ixx * Ixy / dnx + Ixy * Iyy / dny)
        A22 = A22 + wt * (Ixy * Ixy / dnx + Iyy * Iyy / dny)
        b1 = b1 + -wt * (Ixx * Ixz / dnx + Ixy * Iyz / dny)
        b2 = b2 + -wt * (Ixy * Ixz / dnx + Iyy * Iyz / dny)
        # smoothness weights from the current flow (forward differences, replicated border)
        ux, vx = right(tu) - tu, right(tv) - tv
        uy, vy = down(tu) - tu, down(tv) - tv
        W = a2 / torch.sqrt(ux * ux + vx * vx + uy * uy + vy * vy + eps2)
        Wh = W.clone()
        Wh[:, :, -1] = 0.0   # no link right of the last column
        Wv_ = W.clone()
        Wv_[:, -1, :] = 0.0  # no link below the last row
        for Wd, nxt, dim in ((Wh, right, 2), (Wv_, down, 1)):  # links to the right, then below
            du_ = Wd * (nxt(Wu) - Wu)
            dv_ = Wd * (nxt(Wv) - Wv)
            A11 = A11 + Wd + shift0(Wd, dim, 1)
            A22 = A22 + Wd + shift0(Wd, dim, 1)
            b1 = b1 + du_ - shift0(du_, dim, 1)
            b2 = b2 + dv_ - shift0(dv_, dim, 1)
        Wl = shift0(W, 2, 1)   # weight of the left neighbour (0 at the border)
        Wu_ = shift0(W, 1, 1)  # weight of the row above
        for _ in range(sor_iter):
            for colour in (red, ~red):
                su = Wl * shift0(du, 2, 1) + W * shift0(du, 2, -1) + Wu_ * shift0(du, 1, 1) + W * shift0(du, 1, -1)
                sv = Wl * shift0(dv, 2, 1) + W * shift0(dv, 2, -1) + Wu_ * shift0(dv, 1, 1) + W * shift0(dv, 1, -1)
                nu = du + omega * ((su + b1 - dv * A12) / A11 - du)
                du = torch.where(colour, nu, du)
                nv = dv + omega * ((sv + b2 - du * A12) / A22 - dv)
                dv = torch.where(colour, nv, dv)
        tu, tv = Wu + du, Wv + dv
    return tu, tv


@dataclass(frozen=True)
class DISScales:
    """The pyramid OpenCV's DIS computes a field on, and the settings it keeps for its next call.

    Attributes
    ----------
    coarsest, finest : int
        The coarsest and the finest scale (scale ``k`` is the image at ``1 / 2**k`` of its size); the search starts
        at ``coarsest`` and the field is taken from ``finest``.
    patch_size : int
        The patch side at every scale.

    Notes
    -----
    OpenCV keeps ``finest`` and ``patch_size`` in the DIS object (they are its ``FinestScale`` and ``PatchSize``
    from then on), so a small image changes what every later call on that object computes.
    """

    coarsest: int
    finest: int
    patch_size: int


# autoSelectPatchSizeAndScales: the finest scale asked for -> (patch size, scales between coarsest and finest)
_AUTO_PATCH = {1: (8, 2), 3: (12, 4), 4: (12, 5)}


def dis_scales(shape, *, finest_scale=1, patch_size=PSZ):
    """The scales OpenCV 5's ``DISOpticalFlow.calc`` takes for an image of ``shape``, as ``dis_flow.cpp`` picks them.

    The coarsest scale is where a search of a quarter of the longer side has shrunk to a patch, but no coarser than
    the scale where the shorter side still holds a patch (``min(side) // patch_size``, an integer division)::

        coarsest = min(int(log(max(w, h) / (4.0 * patch_size)) / log(2) + 0.5),
                       int(log(min(w, h) // patch_size) / log(2)))

    Below 0 (the longer side under 12 px, or the shorter one under a patch) OpenCV refuses the image. Where that is
    coarser than ``finest_scale``, the field is taken from the coarsest scale; but where it is finer
    (``autoSelectPatchSizeAndScales``, after Kroeger's ``run_dense.cpp``, e.g. PRESET_MEDIUM's finest scale 1 on an
    image whose longer side is under 46 px) the patch size and both scales are chosen again from the image's
    *width*: the patch 8 px (12 for a finest scale of 3 or 4), ``coarsest = max(0, floor(log2(2 w / (5 patch))))``
    in float32, and the finest that minus 2 (4 for 3, 5 for 4), at least 0. OpenCV keeps the new finest scale and
    patch size in the object (see :class:`DISScales`).

    Parameters
    ----------
    shape : tuple
        ``(h, w)`` of the image (more leading axes are ignored: ``(B, h, w)``).
    finest_scale, patch_size : int
        The DIS object's ``FinestScale`` and ``PatchSize`` before the call (PRESET_MEDIUM: 1 and 8).

    Returns
    -------
    DISScales

    Raises
    ------
    ParameterError
        An image OpenCV refuses (``StsBadSize``), or one whose coarsest scale would be smaller than a patch, on
        which OpenCV reads outside its buffers (it crashes or returns garbage).

    Examples
    --------
    >>> dis_scales((171, 181))            # the fast sample's mouth crop: scales 2 and 1
    DISScales(coarsest=2, finest=1, patch_size=8)
    >>> dis_scales((40, 45))              # too small for scale 1 (longer side under 46 px): chosen again
    DISScales(coarsest=1, finest=0, patch_size=8)
    >>> dis_scales((40, 45), finest_scale=0)   # as OpenCV's DIS computes it from its second call on
    DISScales(coarsest=0, finest=0, patch_size=8)
    """
    h, w = (int(v) for v in tuple(shape)[-2:])
    psz, finest = int(patch_size), int(finest_scale)
    if psz < 1 or finest < 0:
        raise ParameterError(f"finest_scale must be >= 0 and patch_size >= 1, got {finest_scale!r} and "
                             f"{patch_size!r}")
    small = min(w, h) // psz
    coarsest = -1 if small == 0 else min(int(math.log(max(w, h) / (4.0 * psz)) / math.log(2.0) + 0.5),
                                         int(math.log(small) / math.log(2.0)))
    if coarsest < 0:
        raise ParameterError(f"frames of {w}x{h} px are too small for DIS (OpenCV refuses them too): they must be "
                             f"at least {psz} px on their shorter side and 12 px on their longer one")
    if coarsest < finest:
        psz, back = _AUTO_PATCH.get(finest, (8, 2))
        ratio = np.float32(np.float32(2.0) * np.float32(w)) / np.float32(np.float32(5.0) * np.float32(psz))
        coarsest = max(0, int(math.floor(np.log2(ratio))))
        finest = max(coarsest - back, 0)
    rows, cols = h >> finest, w >> finest
    for _ in range(finest, coarsest):
        rows, cols = rows // 2, cols // 2
    if rows < psz or cols < psz:
        raise ParameterError(f"frames of {w}x{h} px give DIS a coarsest scale of {cols}x{rows} px, under its "
                             f"{psz} px patch (OpenCV reads outside its buffers there); give frames at least "
                             f"{psz * 2 ** coarsest} px high and wide or wider frames")
    return DISScales(coarsest, finest, psz)


def _dis(prev, nxt, scales):
    """DIS (OpenCV's PRESET_MEDIUM) of (B, H, W) float tensors of uint8 values on ``scales`` -> (B, H, W, 2)."""
    B, H, W = prev.shape
    coarsest, finest, psz = scales.coarsest, scales.finest, scales.patch_size
    I0s, I1s = {}, {}
    frac = 1
    rows = cols = 0
    for i in range(coarsest + 1):
        if i == finest:
            rows, cols = H // frac, W // frac
            I0s[i], I1s[i] = area_half(prev, rows, cols), area_half(nxt, rows, cols)
        elif i > finest:
            rows, cols = I0s[i - 1].shape[1] // 2, I0s[i - 1].shape[2] // 2
            I0s[i], I1s[i] = area_half(I0s[i - 1], rows, cols), area_half(I1s[i - 1], rows, cols)
        frac *= 2
    Ux = torch.zeros_like(I0s[coarsest])
    Uy = torch.zeros_like(I0s[coarsest])
    for i in range(coarsest, finest - 1, -1):
        I0, I1 = I0s[i], I1s[i]
        gx, gy = sobel3(I0)
        Sx, Sy = inverse_search(I0, I1, gx, gy, Ux, Uy, psz=psz)
        Ux, Uy = densify(Sx, Sy, I0, I1, psz=psz)
        Ux, Uy = variational_refinement(I0, I1, Ux, Uy, epsilon=DIS_VR_EPSILON)
        if i > finest:
            size = I0s[i - 1].shape[1:]
            Ux = F.interpolate(Ux[:, None], size=size, mode="bilinear", align_corners=False)[:, 0] * 2
            Uy = F.interpolate(Uy[:, None], size=size, mode="bilinear", align_corners=False)[:, 0] * 2
    U = torch.stack([Ux, Uy], dim=1)
    U = F.interpolate(U, size=(H, W), mode="bilinear", align_corners=False) * (1 << finest)
    return U.permute(0, 2, 3, 1)


def dense_flow(prev, nxt, *, finest_scale=1, patch_size=PSZ, device=None):
    """Dense optical flow from ``prev`` to ``nxt`` for a batch of frame pairs: OpenCV's DIS (PRESET_MEDIUM) in torch.

    Parameters
    ----------
    prev, nxt : ndarray, shape (B, H, W) uint8
        Gray frames; pair ``i`` is ``(prev[i], nxt[i])``. As small as OpenCV's DIS takes (:func:`dis_scales`: e.g.
        12x12 px).
    finest_scale, patch_size : int
        DIS's finest pyramid scale and patch size (PRESET_MEDIUM: 1, i.e. half resolution, and 8;
        ``LipFlow.dense_finest_scale``). On a small image OpenCV chooses other ones (:func:`dis_scales`), as here.
    device : str, optional
        Default :func:`default_device`.

    Returns
    -------
    ndarray, shape (B, H, W, 2) float32
        ``(dx, dy)`` px: the content at ``(x, y)`` of ``prev`` is at ``(x + dx, y + dy)`` in ``nxt``; the
        same field as a new ``cv2.DISOpticalFlow_create(cv2.DISOPTICAL_FLOW_PRESET_MEDIUM)`` (given these
        ``setFinestScale``, ``setPatchSize``) computes for each pair, to float rounding.

    Raises
    ------
    ParameterError
        Not uint8 stacks of one shape, an empty batch, or frames too small for DIS (:func:`dis_scales`).

    Notes
    -----
    OpenCV's DIS object keeps the finest scale and patch size it chose for a small image (:class:`DISScales`), so
    a second call on the same object can compute another field on the same pair. To follow one object, pass the
    ``finest`` and ``patch_size`` of ``dis_scales(shape, ...)`` of the previous call (:class:`TorchLipFlow` does).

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
    torch = _load()
    a, b = np.asarray(prev), np.asarray(nxt)
    if a.ndim != 3 or a.shape != b.shape or a.dtype != np.uint8 or b.dtype != np.uint8:
        raise ParameterError(f"prev and nxt must both be (B, H, W) uint8, got {a.shape} {a.dtype} and "
                             f"{b.shape} {b.dtype}")
    if a.shape[0] == 0:
        raise ParameterError(f"the batch must hold at least one pair, got {a.shape}")
    for name, v in (("finest_scale", finest_scale), ("patch_size", patch_size)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < (0 if name == "finest_scale" else 1):
            raise ParameterError(f"{name} must be a {'non-negative' if name == 'finest_scale' else 'positive'} "
                                 f"integer, got {v!r}")
    scales = dis_scales(a.shape, finest_scale=int(finest_scale), patch_size=int(patch_size))
    dev = default_device() if device is None else device
    # On the CPU the work is thousands of small operations: torch's intra-op threads only contend, so it runs on
    # one thread and batches instead (docs/design/torch-backend.md#threads).
    threads = torch.get_num_threads()
    try:
        if str(dev).startswith("cpu"):
            torch.set_num_threads(1)
        with torch.no_grad():
            ta = torch.as_tensor(a, device=dev).float()
            tb = torch.as_tensor(b, device=dev).float()
            return _dis(ta, tb, scales).cpu().numpy().astype(np.float32)
    finally:
        torch.set_num_threads(threads)


class BatchCancelled(Exception):
    """Raised in a tracker's thread when :func:`lipcal.tracking.batch.track_videos` stops the others after a failure."""


class _Request:
    __slots__ = ("prev", "nxt", "key", "out", "error", "done")

    def __init__(self, prev, nxt, finest_scale, patch_size):
        self.prev, self.nxt = prev, nxt
        self.key = (prev.shape[1], prev.shape[2], finest_scale, patch_size)
        self.out = self.error = None
        self.done = False


class DenseBatcher:
    """The dense-flow requests of several trackers, each in its own thread, computed in shared :func:`dense_flow` calls.

    A tracker (a :class:`TorchLipFlow` built with ``batcher=``) is a member from :meth:`enter` to :meth:`leave`.
    :meth:`compute` queues its request (a stack of frame pairs of one size) and blocks. When every member is waiting
    in :meth:`compute` or has left, the thread that made it so computes all pending requests: those of one crop size
    ``(h, w)``, finest scale and patch size are concatenated into one :func:`dense_flow` call (of at most
    ``max_pairs`` pairs; requests are never split), then every caller gets its own rows. Whatever shares a shape
    is merged, so a crop rule that makes shapes coincide more often is merged more often.

    Parameters
    ----------
    device : str, optional
        Of :func:`dense_flow` (default :func:`default_device`).
    max_pairs : int, optional
        Most frame pairs in one call, to bound memory (default: no limit; one request larger than it is one call).

    Attributes
    ----------
    requests_ : int
        Requests computed.
    calls_ : int
        :func:`dense_flow` calls made for them (each request alone would be ``requests_`` calls).
    pairs_ : int
        Frame pairs computed.
    merged_ : int
        Requests that shared their call with another request (of another tracker: a tracker has one request
        pending at most); ``merged_ / requests_`` is the share merged.
    rounds_ : int
        Times the pending requests were computed.
    seconds_ : float
        Wall time spent in :func:`dense_flow` (s).

    Notes
    -----
    A member must call :meth:`leave` however it ends (``try: ... finally: batcher.leave()``), or the others wait for
    it for ever. A request that is computed alone (no members) is computed at once. Where a merged call raises, each
    of its requests is computed again alone, so an error reaches only the request that causes it (the others get
    their fields). Calls are made one at a time, in the thread that completes the round.

    Between two rounds the members run side by side: nothing a tracker touches is shared between trackers
    (:func:`lipcal.tracking.face.find_lips` keeps one OpenCV Haar cascade per thread, as the cascade is not
    thread-safe).

    Examples
    --------
    >>> import threading, numpy as np, cv2
    >>> rng = np.random.default_rng(0)
    >>> a = cv2.GaussianBlur((rng.random((40, 48)) * 255).astype(np.uint8), (0, 0), 2.0)
    >>> b = np.roll(a, 2, axis=1)
    >>> batcher = DenseBatcher(device="cpu")
    >>> batcher.enter(2)
    >>> def member(out):
    ...     try:
    ...         out.append(batcher.compute(a[None], b[None]))
    ...     finally:
    ...         batcher.leave()
    >>> outs = [[], []]
    >>> threads = [threading.Thread(target=member, args=(o,)) for o in outs]
    >>> for t in threads: t.start()                    # doctest: +SKIP
    >>> for t in threads: t.join()                     # doctest: +SKIP
    >>> batcher.requests_, batcher.calls_, batcher.merged_   # doctest: +SKIP
    (2, 1, 2)
    """

    def __init__(self, *, device=None, max_pairs=None):
        if max_pairs is not None and (isinstance(max_pairs, bool) or not isinstance(max_pairs, (int, np.integer))
                                      or max_pairs < 1):
            raise ParameterError(f"max_pairs must be a positive integer or None, got {max_pairs!r}")
        self.device = device
        self.max_pairs = None if max_pairs is None else int(max_pairs)
        self._cond = threading.Condition()
        self._members = 0
        self._pending = []
        self._busy = False
        self._cancelled = False
        self.requests_ = self.calls_ = self.pairs_ = self.merged_ = self.rounds_ = 0
        self.seconds_ = 0.0

    def enter(self, n=1):
        """Count ``n`` more members (call before their threads start, so that no round starts without them)."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
            raise ParameterError(f"n must be a positive integer, got {n!r}")
        with self._cond:
            self._members += int(n)

    def leave(self):
        """One member is done (finished or failed): the round may go on without it."""
        with self._cond:
            if self._members <= 0:
                raise ParameterError("DenseBatcher.leave without a member: call enter first")
            self._members -= 1
            self._cond.notify_all()

    def open(self, n):
        """A new set of ``n`` members (``track_videos``): refused while other members are in; clears a cancel."""
        with self._cond:
            if self._members:
                raise ParameterError("this DenseBatcher is in use by other trackers; give each track_videos "
                                     "call its own")
            self._cancelled = False
            self._members = int(n)

    def cancel(self):
        """Every waiting and later :meth:`compute` raises ``BatchCancelled`` (``track_videos`` after a failure)."""
        with self._cond:
            self._cancelled = True
            for r in self._pending:
                r.error, r.done = BatchCancelled(), True
            self._pending = []
            self._cond.notify_all()

    def compute(self, prev, nxt, *, finest_scale=1, patch_size=PSZ):
        """:func:`dense_flow` of the pairs ``(prev[i], nxt[i])``, in a call shared with the other members' requests.

        Parameters
        ----------
        prev, nxt : ndarray, shape (B, H, W) uint8
        finest_scale, patch_size : int

        Returns
        -------
        ndarray, shape (B, H, W, 2) float32
            What ``dense_flow(prev, nxt, finest_scale=finest_scale, patch_size=patch_size, device=device)``
            returns.
        """
        a, b = np.asarray(prev), np.asarray(nxt)
        if a.ndim != 3 or a.shape != b.shape:
            raise ParameterError(f"prev and nxt must both be (B, H, W), got {a.shape} and {b.shape}")
        req = _Request(a, b, int(finest_scale), int(patch_size))
        with self._cond:
            if self._cancelled:
                raise BatchCancelled()
            self._pending.append(req)
            while not req.done:
                if not self._busy and len(self._pending) >= self._members:
                    batch, self._pending, self._busy = self._pending, [], True
                    self._cond.release()
                    try:
                        self._run(batch)
                    finally:
                        self._cond.acquire()
                        self._busy = False
                        self._cond.notify_all()
                else:
                    self._cond.wait()
        if req.error is not None:
            raise req.error
        return req.out

    def _chunks(self, batch):
        """The requests grouped by key (in order of arrival), each group cut into calls of at most max_pairs."""
        groups = {}
        for r in batch:
            groups.setdefault(r.key, []).append(r)
        for reqs in groups.values():
            chunk, n = [], 0
            for r in reqs:
                m = r.prev.shape[0]
                if chunk and self.max_pairs is not None and n + m > self.max_pairs:
                    yield chunk
                    chunk, n = [], 0
                chunk.append(r)
                n += m
            yield chunk

    def _call(self, reqs):
        prev = reqs[0].prev if len(reqs) == 1 else np.concatenate([r.prev for r in reqs])
        nxt = reqs[0].nxt if len(reqs) == 1 else np.concatenate([r.nxt for r in reqs])
        t0 = time.perf_counter()
        out = dense_flow(prev, nxt, finest_scale=reqs[0].key[2], patch_size=reqs[0].key[3], device=self.device)
        self.seconds_ += time.perf_counter() - t0
        self.calls_ += 1
        self.pairs_ += prev.shape[0]
        k = 0
        for r in reqs:
            m = r.prev.shape[0]
            r.out = out[k:k + m]
            k += m

    def _run(self, batch):
        """Compute a round's requests (outside the lock; every member is waiting or gone)."""
        self.rounds_ += 1
        try:
            for reqs in self._chunks(batch):
                try:
                    self._call(reqs)
                    if len(reqs) > 1:
                        self.merged_ += len(reqs)
                except Exception as exc:
                    if len(reqs) == 1:
                        reqs[0].error = exc
                        continue
                    for r in reqs:  # alone, so that the error reaches only the request that causes it
                        try:
                            self._call([r])
                        except Exception as exc1:
                            r.error = exc1
        finally:
            for r in batch:
                if r.out is None and r.error is None:  # (an error that is no Exception, e.g. KeyboardInterrupt)
                    r.error = BatchCancelled()
                r.done = True
            self.requests_ += len(batch)


def check_batch_options(batch, batcher, device):
    """The checks :class:`TorchLipFlow` and :func:`~lipcal.tracking.batch.track_videos` make of their options."""
    if isinstance(batch, bool) or not isinstance(batch, int) or batch < 1:
        raise ParameterError(f"batch must be a positive integer, got {batch!r}")
    if batcher is not None and not isinstance(batcher, DenseBatcher):
        raise ParameterError(f"batcher must be a DenseBatcher, got {type(batcher).__name__}")
    if batcher is not None and device is not None:
        raise ParameterError("give device or batcher, not both (a batcher computes on its own device)")


class TorchLipFlow(LipFlow):
    """:class:`~lipcal.tracking.flow.LipFlow` with its dense prediction computed by :func:`dense_flow` in batches.

    Parameters
    ----------
    frames : sequence of ndarray (H, W) uint8
        The video's gray frames, in order (the tracker is fed the same frames).
    batch : int
        Most frame pairs computed at once. A batch is computed on the current crop and a pair is used only if the
        tracker asks for that same crop, so the batch starts at 1 and doubles while the crop stays put.
    device : str, optional
        Default :func:`default_device`.
    batcher : DenseBatcher, optional
        Send the dense requests to this batcher (shared with other trackers, each in its own thread; it computes
        them on its own device) instead of calling :func:`dense_flow` here. The tracker must be one of its members
        while it runs (:meth:`DenseBatcher.enter`, :meth:`DenseBatcher.leave`);
        :func:`~lipcal.tracking.batch.track_videos` does that.
    **options
        Of :class:`lipcal.tracking.flow.LipFlow`.

    Attributes
    ----------
    pairs_computed_, pairs_used_ : int
        Frame pairs computed and used so far (their ratio is the cost of the speculation).
    dis_settings_ : tuple of int or None
        ``(finest_scale, patch_size)`` every field is computed with, set at the first dense step
        (``dense_finest_scale``, PRESET_MEDIUM's patch of 8), as the OpenCV backend's DIS object has them before
        each call: on a crop too small for them OpenCV chooses others for that call (:func:`dis_scales`) and keeps
        them in the object, and :class:`~lipcal.tracking.flow.LipFlow` sets them back after the call, so each field
        depends on its own crop only.
    takes_level_matched_frames : bool
        True, as :class:`~lipcal.tracking.flow.LipFlow`: :meth:`update` takes the frames of ``frames`` in order, each as
        read or rescaled to the reference's light by :func:`lipcal.tracking.track.track_video`
        (:func:`lipcal.tracking.face.match_level`). A pair computed ahead is used only where the frames given are the
        ones it was computed on (their crops compared); a rescaled pair is computed alone from the frames given.
        So this backend computes the fields the OpenCV one does (within 0.1 px of its tracks).
    """

    takes_level_matched_frames = True

    def __init__(self, frames, *, batch=32, device=None, batcher=None, **options):
        super().__init__(**options)
        check_batch_options(batch, batcher, device)
        self.frames = list(frames)
        self.batch = batch
        self.device = device
        self.batcher = batcher
        self.cursor_ = 0
        self.flows_ = {}
        self.run_ = 1
        self.pairs_computed_ = 0
        self.pairs_used_ = 0

    def _dense(self, prev, nxt, settings):
        fs, psz = settings
        if self.batcher is None:
            return dense_flow(prev, nxt, finest_scale=fs, patch_size=psz, device=self.device)
        return self.batcher.compute(prev, nxt, finest_scale=fs, patch_size=psz)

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
        self.run_ = 1
        return out

    def update(self, gray):
        # the frame after the last one (as read, or rescaled to the reference's level by lipcal.tracking.track)
        if self.cursor_ + 1 >= len(self.frames):
            raise ParameterError(f"TorchLipFlow was given more frames than its frame list holds "
                                 f"({len(self.frames)}); build it with the video's frames")
        self.cursor_ += 1
        return super().update(gray)

    def _dense_displacements(self, a, b, helpers, cuts):
        import cv2

        i = self.cursor_ - 1   # a is frame i, b frame i + 1 (as read or level-matched)
        crop = self._dense_crop(helpers, a.shape)
        x0, y0, x1, y1 = crop
        if self.dis_settings_ is None:
            fs = self.settings.dense_finest_scale
            self.dis_settings_ = (1 if fs is None else int(fs), PSZ)
        settings = self.dis_settings_
        pa, pb = np.ascontiguousarray(a[y0:y1, x0:x1]), np.ascontiguousarray(b[y0:y1, x0:x1])
        as_read = (np.array_equal(pa, self.frames[i][y0:y1, x0:x1])
                   and np.array_equal(pb, self.frames[i + 1][y0:y1, x0:x1]))
        fl = self.flows_.pop((i, crop, settings), None) if as_read else None
        if fl is None and not as_read:
            # a frame rescaled to the reference's light (lipcal.tracking.face.match_level): this pair alone, from the
            # frames given (the pairs computed ahead stay for frames that come as read)
            fl = self._dense(pa[None], pb[None], settings)[0]
            self.pairs_computed_ += 1
        elif fl is None:
            self.run_ = 1 if self.flows_ else min(self.batch, 2 * self.run_)  # a miss restarts the doubling
            j = min(len(self.frames) - 1, i + self.run_)
            prev = np.stack([f[y0:y1, x0:x1] for f in self.frames[i:j]])
            nxt = np.stack([f[y0:y1, x0:x1] for f in self.frames[i + 1:j + 1]])
            # The next pairs on the same crop, with the same settings (LipFlow sets its DIS object back after a call).
            out = self._dense(prev, nxt, settings)
            self.pairs_computed_ += j - i
            self.flows_ = {(i + n, crop, settings): out[n] for n in range(1, j - i)}
            fl = out[0]
        self.pairs_used_ += 1
        x0, y0 = crop[0], crop[1]
        q = (helpers - [x0, y0]).astype(np.float32)
        v = cv2.remap(fl, q[:, 0].reshape(-1, 1), q[:, 1].reshape(-1, 1), cv2.INTER_LINEAR,
                      borderMode=cv2.BORDER_REPLICATE).reshape(-1, 2)
        return robust_groups(v, np.ones(v.shape[0], bool), cuts)[0]
