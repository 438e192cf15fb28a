"""A synthetic talking mouth with exact ground truth, for the tracking tests and the benchmark.

A textured face (smooth random texture on skin and lips, so that optical flow
has something to hold on to, as real skin pores and lip wrinkles do) is warped
by an analytic deformation: the upper lip rises by ``u(t)``, the lower lip drops
by ``l(t)`` (both tapering to zero at the corners), the corners move apart by
``w(t)``, and the whole head translates by ``head(t)``. The gap that opens
between the lips is filled with a dark mouth interior. The six lip points are
moved by the same deformation, so their positions are exact. Backward warping
uses a fixed-point inversion of the (smooth, monotone) deformation.
"""

from __future__ import annotations

import cv2
import numpy as np

POINT_NAMES = ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner", "lower_outer")


def _texture(rng, shape, sigma, amp):
    t = cv2.GaussianBlur(rng.standard_normal(shape).astype(np.float32), (0, 0), sigma)
    return 1.0 + amp * t / (t.std() + 1e-9)


class SynthFace:
    """A face of size (w, h) with the mouth at rest; ``frame(u, l, w, head)`` renders a deformed one."""

    def __init__(self, *, size=(320, 240), seed=0):
        rng = np.random.default_rng(seed)
        W, H = size
        s = W / 320.0
        self.size, self.s = size, s
        yy, xx = np.mgrid[0:H, 0:W].astype(np.float32)
        self.xx, self.yy = xx, yy
        bg = 90 * _texture(rng, (H, W), 3 * s, 0.25)
        img = np.dstack([bg * 0.9, bg, bg * 1.1])
        cx, cy = W / 2.0, H / 2.0
        face = ((xx - cx) / (70 * s)) ** 2 + ((yy - cy) / (95 * s)) ** 2 < 1.0
        skin = _texture(rng, (H, W), 1.2 * s, 0.12)
        skin_col = np.array([120, 150, 205], np.float32)
        img[face] = (skin_col[None, :] * skin[face][:, None])
        for ex in (cx - 28 * s, cx + 28 * s):  # eyes and brows give the head tracker structure
            cv2.ellipse(img, (int(ex), int(cy - 30 * s)), (int(12 * s), int(6 * s)), 0, 0, 360, (60, 50, 40), -1)
            cv2.ellipse(img, (int(ex), int(cy - 44 * s)), (int(14 * s), int(3 * s)), 0, 0, 360, (50, 60, 80), -1)
        cv2.ellipse(img, (int(cx), int(cy + 8 * s)), (int(7 * s), int(5 * s)), 0, 0, 360, (95, 115, 170), -1)
        # Lips: seam at y0, half width hw; upper lip 9 px, lower lip 12 px thick at the middle (at s = 1).
        self.cx, self.y0, self.hw = cx, cy + 45 * s, 32 * s
        self.tu, self.tl = 9 * s, 12 * s
        rel = np.clip((xx - cx) / self.hw, -1, 1)
        shape = np.sqrt(np.clip(1 - rel ** 2, 0, 1))
        inside_x = np.abs(xx - cx) < self.hw
        upper = inside_x & (yy < self.y0) & (yy > self.y0 - self.tu * shape)
        lower = inside_x & (yy >= self.y0) & (yy < self.y0 + self.tl * shape)
        lipt = _texture(rng, (H, W), 1.0 * s, 0.15)
        lip_col = np.array([95, 80, 175], np.float32)
        lips = upper | lower
        img[lips] = lip_col[None, :] * lipt[lips][:, None]
        img = np.clip(img, 0, 255).astype(np.float32)
        # The upper part's image continues the upper lip 3 px below the seam and the lower
        # part's the lower lip 3 px above it, so that interpolation at an inner edge sees lip only.
        ext_u = inside_x & (yy >= self.y0 - 1) & (yy < self.y0 + 3)
        ext_l = inside_x & (yy < self.y0 + 1) & (yy >= self.y0 - 3)
        self.rest_up = img.copy()
        self.rest_up[ext_u] = lip_col[None, :] * lipt[ext_u][:, None]
        self.rest_lo = img.copy()
        self.rest_lo[ext_l] = lip_col[None, :] * lipt[ext_l][:, None]
        self.rest = img
        self.mouth_col = np.array([40, 30, 60], np.float32)
        self.interior = (self.mouth_col[None, None, :] * _texture(rng, (H, W), 2 * s, 0.2)[..., None])
        # At rest the lips touch along a dark seam 1 px wide: the upper lip's inner edge is at
        # y0 - 0.5, the lower's at y0 + 0.5. Outer edges lie between the last skin and first lip row.
        uo = np.ceil(self.y0 - self.tu + 1e-9) - 0.5
        lo_ = np.ceil(self.y0 + self.tl - 1e-9) - 0.5
        self.points0 = np.array([[cx - self.hw, self.y0], [cx + self.hw, self.y0],
                                 [cx, uo], [cx, self.y0 - 0.5], [cx, self.y0 + 0.5],
                                 [cx, lo_]], np.float64)
        self.face_box = (cx - 70 * s, cy - 80 * s, 140 * s, 160 * s)

    # Deformation of rest coordinates (x, y) -> displacement, upper part (y < y0) and lower part.
    def _taper(self, x):
        r = np.clip((x - self.cx) / self.hw, -1.0, 1.0)
        return 1.0 - r ** 2

    def _vert_weight(self, y, upper):
        s = self.s
        if upper:  # 1 on the upper lip and 4 px above it, fading to 0 over 20 px towards the nose
            d = (self.y0 - self.tu - 4 * s) - y
            fade = 20 * s
        else:
            d = y - (self.y0 + self.tl + 6 * s)
            fade = 30 * s
        z = np.clip(d / fade, 0.0, 1.0)
        return 1.0 - z * z * (3 - 2 * z)

    def _horiz(self, x, y, w):
        # The corners and the tissue within ~6 px of them (|r| in [0.8, 1.2]) move together
        # by w/2; inside, the lips stretch linearly; outside, the motion fades out by |r| = 2.
        s = self.s
        r = (x - self.cx) / self.hw
        a = np.abs(r)
        g = np.where(a <= 0.8, a / 0.8, np.where(a <= 1.2, 1.0, np.clip((2.0 - a) / 0.8, 0.0, 1.0)))
        vy = np.clip((np.abs(y - self.y0) - 8 * s) / (30 * s), 0, 1)
        return 0.5 * w * np.sign(r) * g * (1 - vy * vy * (3 - 2 * vy))

    def _disp(self, x, y, u, l, w, upper):
        dx = self._horiz(x, y, w)
        if upper:
            dy = -u * self._taper(x) * self._vert_weight(y, True)
        else:
            dy = l * self._taper(x) * self._vert_weight(y, False)
        return dx, dy

    def _inverse(self, X, Y, u, l, w, upper):
        x, y = X.copy(), Y.copy()
        for _ in range(8):
            dx, dy = self._disp(x, y, u, l, w, upper)
            x, y = X - dx, Y - dy
        return x, y

    def truth(self, u, l, w, head=(0.0, 0.0)):
        """The six points for lip displacements u, l (px, opening positive), width change w, head shift."""
        p = self.points0.copy()
        # The convention of the sample videos: lips closed (gap under 2.5 px) have both inner
        # points on the seam.
        closed = 1.0 + u + l < 2.5 * self.s
        for i, upper in enumerate((None, None, True, True, False, False)):
            x, y = p[i]
            if upper is None:
                dx, dy = self._horiz(x, y, w), 0.0
            else:
                dx, dy = self._disp(x, y, u, l, w, upper)
            p[i] = (x + dx, y + dy)
        if closed:   # both inner points on the seam (its centre)
            p[3, 1] = p[4, 1] = 0.5 * (p[3, 1] + p[4, 1])
        return p + np.asarray(head, np.float64)

    def frame(self, u, l, w, head=(0.0, 0.0), *, noise=0.0, rng=None):
        """Render one BGR uint8 frame."""
        X = self.xx - np.float32(head[0])
        Y = self.yy - np.float32(head[1])
        xu, yu = self._inverse(X, Y, u, l, w, True)
        xl, yl = self._inverse(X, Y, u, l, w, False)
        up = cv2.remap(self.rest_up, xu.astype(np.float32), yu.astype(np.float32), cv2.INTER_CUBIC,
                       borderMode=cv2.BORDER_REFLECT)
        lo = cv2.remap(self.rest_lo, xl.astype(np.float32), yl.astype(np.float32), cv2.INTER_CUBIC,
                       borderMode=cv2.BORDER_REFLECT)
        # Pixel coverage of the upper lip, the opening and the lower lip (anti-aliased edges:
        # the boundaries lie at source row y0 of each part; d(source y)/dy is ~1 near the lips).
        inside = (np.abs(xu - self.cx) < self.hw)  # in rest coordinates, so it moves with the corners
        a_u = np.clip(yu - self.y0 + 1.0, 0.0, 1.0)      # share of the pixel below the upper lip's edge
        a_l = np.clip(self.y0 - yl + 1.0, 0.0, 1.0)      # share above the lower lip's edge
        a_u = np.where(inside, a_u, (yu >= self.y0).astype(np.float32))
        a_l = np.where(inside, a_l, (yl < self.y0).astype(np.float32))
        gap = np.where(inside, np.clip(a_u + a_l - 1.0, 0.0, 1.0), 0.0)
        c_up, c_lo = 1.0 - a_u, 1.0 - a_l
        tot = c_up + c_lo + gap
        out = (c_up[..., None] * up + c_lo[..., None] * lo + gap[..., None] * self.interior) / tot[..., None]
        if noise > 0:
            out = out + (rng if rng is not None else np.random.default_rng(0)).normal(0, noise, out.shape)
        return np.clip(out + 0.5, 0, 255).astype(np.uint8)


def trajectories(n, fps, *, amp=8.0, head_px=3.0, seed=0):
    """Lip-like trajectories (px) for n frames: u, l, w and head (n, 2).

    Openings and closings are step responses of an underdamped second-order system
    (xi = 0.35, wn = 30 rad/s), as the lip model has them, with targets switching
    every 0.2-0.35 s; the head drifts smoothly by about ``head_px``.
    """
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fps
    xi, wn = 0.35, 30.0
    dt = 1.0 / fps
    target = np.zeros(n)
    k, open_ = 0, False
    while k < n:
        dur = int(rng.uniform(0.2, 0.35) * fps)
        target[k:k + dur] = rng.uniform(0.5, 1.0) if open_ else 0.0
        open_ = not open_
        k += dur
    target[: int(0.4 * fps)] = 0.0
    sub = 20  # integrate with small steps
    x = v = 0.0
    resp = np.zeros(n)
    for i in range(n):
        for _ in range(sub):
            a = wn * wn * (target[i] - x) - 2 * xi * wn * v
            v += a * dt / sub
            x += v * dt / sub
        resp[i] = x
    resp = np.maximum(resp, 0.0)  # visible displacements: the lips meet, never overlap
    u = 0.4 * amp * resp
    l = amp * resp
    w = -0.3 * amp * resp
    head = np.stack([head_px * np.sin(2 * np.pi * 0.4 * t + 0.3) * (1 - np.exp(-t)),
                     0.6 * head_px * np.sin(2 * np.pi * 0.25 * t) * (1 - np.exp(-t))], axis=1)
    return t, u, l, w, head


def make_clip(n=60, *, size=(320, 240), fps=30.0, amp=8.0, head_px=3.0, noise=2.0, seed=0):
    """Frames (list of BGR uint8) and the truth points (n, 6, 2) of a synthetic talking mouth."""
    face = SynthFace(size=size, seed=seed)
    t, u, l, w, head = trajectories(n, fps, amp=amp * face.s, head_px=head_px * face.s, seed=seed)
    rng = np.random.default_rng(seed + 1)
    frames = [face.frame(u[i], l[i], w[i], head[i], noise=noise, rng=rng) for i in range(n)]
    truth = np.stack([face.truth(u[i], l[i], w[i], head[i]) for i in range(n)])
    return face, frames, truth, dict(t=t, u=u, l=l, w=w, head=head)
