r"""Waters (1987) linear muscles acting on a 2-D lip and perioral mesh.

The mouth region is a set of mesh nodes in millimetres in the *face frame*:
origin at the mouth centre at rest, ``x`` to the image's right, ``y`` down (as in
the image), ``z`` toward the camera. The nodes are the four lip contours
(upper outer, upper inner, lower inner, lower outer, with the two corners shared)
and a regular grid of perioral skin nodes that the renderer turns into a dense
warp. Every node carries a *side*: upper lip and the skin above the mouth line,
lower lip and the skin below it, or both (the corners). The lips part along the
mouth line, so the muscles that act on one lip (levator labii superioris on the
upper, depressor labii inferioris and mentalis on the lower) move only the nodes
of that side (beyond the corners, where the skin is continuous across the
mouth line, their action is shared across it).

Muscles (bilateral ones as left/right pairs sharing one contraction):

* **Linear muscles** (Waters 1987): a bony attachment ``v1`` and a skin
  insertion ``v2``. A node ``p`` at distance ``D = |p - v1|`` and at angle ``mu``
  from the muscle's axis ``v2 - v1`` moves toward the attachment,

  .. math:: p' = p + k\,A(\mu)\,R(D)\,\frac{v_1 - p}{|v_1 - p|},\quad
            A = \cos\Big(\frac{\mu}{\Omega}\frac{\pi}{2}\Big),\quad
            R = \begin{cases}\cos\big((1 - D/R_s)\frac{\pi}{2}\big) & D \le R_s\\
                \cos\big(\frac{D - R_s}{R_f - R_s}\frac{\pi}{2}\big) & R_s < D \le R_f\end{cases}

  with ``k`` the contraction (mm of skin displacement at full influence), ``Omega``
  the zone's half angle, ``R_s`` and ``R_f`` the start and the end of the radial
  fall-off; nodes outside the cone or beyond ``R_f`` do not move. Attachments
  lie behind the skin (``z < 0``), so a pull also retracts the skin slightly.
  Levator labii superioris, depressor labii inferioris, zygomaticus major,
  risorius, depressor anguli oris and mentalis are linear muscles.
* **Orbicularis oris** as a sphincter: an elliptical zone (semi-axes ``a``, ``b``)
  around the mouth with fall-off ``f = cos(rho pi/2)`` of the elliptical radius
  ``rho``. Its pars peripheralis contracts the mouth toward its centre: a node
  moves by ``-k f x / a`` horizontally and by ``k f`` toward the mouth line
  vertically (the lips press together); its pars marginalis protrudes and
  rounds them: ``dz = k f``, the corners drawn toward the midline, and the red
  lips away from the mouth line grown taller toward the corners (the tissue
  bunches), so a rounded mouth is round rather than pinched.

The jaw carries the lower side: a jaw opening (``JAW_SHARE`` = 0.6 of the
lower lip's opening, :func:`jaw_displacement`) lowers the lower lip, the chin
and the skin over the mandible; the muscles provide the rest.

Every displacement is linear in the contractions, so the deformation of any
point is ``basis(points) @ c``. :func:`solve_contractions` finds the
non-negative contractions (muscles only pull) whose deformation puts the six
control points where an :class:`~lipcal.synth.animation.Animation` asks:
upper lip midpoints (outer and inner) up by ``upper_lip``, lower lip midpoints
down by ``lower_lip``, each corner out by ``width / 2`` (and at its rest
height), the outer midpoints forward by ``protrusion``. It is a small
non-negative least-squares problem (``scipy.optimize.nnls``, with a light
Tikhonov term that picks the least total contraction among equivalent
solutions). The muscles are not independent enough to match every target
exactly: the residual is the muscle model's own deviation, below 0.05 mm over
the range of speech (tests/test_synth_muscles.py states the bound).

Examples
--------
>>> from lipcal.synth.muscles import MuscleModel
>>> model = MuscleModel()
>>> shape = model.shape(upper_lip=2.0, lower_lip=5.0, width=-4.0, protrusion=2.0)
>>> pts = shape.points                     # (6, 2) mm, POINT_NAMES order
>>> round(float(pts[3, 1]), 1), round(float(pts[4, 1]), 1)   # inner midpoints, y down
(-2.0, 5.0)
>>> round(float(pts[1, 0] - pts[0, 0]), 1)                   # corner to corner
46.0
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import optimize

from ..errors import ParameterError

__all__ = [
    "POINT_NAMES",
    "SIDE_UPPER",
    "SIDE_LOWER",
    "SIDE_BOTH",
    "LinearMuscle",
    "SphincterMuscle",
    "FaceGeometry",
    "LipMesh",
    "LipShape",
    "MuscleModel",
    "linear_muscle_displacement",
    "sphincter_displacement",
    "default_muscles",
    "jaw_displacement",
    "JAW_SHARE",
    "solve_contractions",
]

POINT_NAMES = ("left_corner", "right_corner", "upper_outer", "upper_inner", "lower_inner", "lower_outer")
"""The six named lip points, in the order of every ``(..., 6, 2)`` array."""

SIDE_UPPER, SIDE_LOWER, SIDE_BOTH = 1, -1, 0


# ------------------------------------------------------------------ muscles
@dataclass(frozen=True)
class LinearMuscle:
    """A Waters linear muscle.

    Attributes
    ----------
    name : str
    attachment : tuple of float
        Bony attachment ``v1`` (x, y, z) in mm, face frame.
    insertion : tuple of float
        Skin insertion ``v2`` (x, y, z) in mm.
    zone_angle : float
        Half angle ``Omega`` of the cone of influence (rad).
    r_start, r_finish : float
        Radial fall-off start ``R_s`` and end ``R_f`` (mm from the attachment).
    side : int
        Nodes it acts on: ``SIDE_UPPER``, ``SIDE_LOWER`` or ``SIDE_BOTH`` (all).
    group : str
        Muscles of one group (left and right) share one contraction.
    """

    name: str
    attachment: tuple
    insertion: tuple
    zone_angle: float
    r_start: float
    r_finish: float
    side: int
    group: str


@dataclass(frozen=True)
class SphincterMuscle:
    """The orbicularis oris: an elliptical sphincter around the mouth.

    ``mode`` is ``"contract"`` (pars peripheralis: toward the centre and the
    mouth line) or ``"protrude"`` (pars marginalis: forward, ``+z``).
    """

    name: str
    centre: tuple
    semi_axes: tuple
    mode: str
    group: str
    purse: float = 1.0
    flat: float = 0.0
    evert: float = 0.0
    side: int = SIDE_BOTH


def _as_points(points):
    p = np.asarray(points, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise ParameterError(f"points must have shape (n, 2) or (n, 3) in mm, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise ParameterError("points must be finite numbers (mm)")
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    return p


def _smoothstep(t):
    t = np.clip(t, 0.0, 1.0)
    return t * t * (3.0 - 2.0 * t)


def _side_gain(p, sides, muscle_side, half_width):
    """How much of a one-sided action reaches each point (1 on its side, 0 on the other).

    The lips part between the corners, so there the sides are separate; at the
    corners (the modiolus holds them) and beyond, the skin is one across the
    mouth line. So within 6 mm of the line a one-sided action is shared: half
    and half at a corner and beyond it, fading to separate sides over the 8 mm
    inside each corner and 6 mm above and below the line. The lips therefore
    part in a rounded opening that closes toward the corners.
    """
    if sides is None or muscle_side == SIDE_BOTH:
        return np.ones(len(p))
    sides = np.asarray(sides)
    joined = 1.0 - _smoothstep((half_width - np.abs(p[:, 0])) / 8.0)
    share = 0.5 * joined * np.clip(1.0 - np.abs(p[:, 1]) / 6.0, 0.0, 1.0)
    return np.where(sides == muscle_side, 1.0 - share, np.where(sides == -muscle_side, share, 0.5 * joined))


def _linear_unit(p, muscle, sides, half_width=25.0):
    """Displacement per mm of contraction, (n, 3)."""
    v1 = np.asarray(muscle.attachment, dtype=float)
    v2 = np.asarray(muscle.insertion, dtype=float)
    axis = (v2 - v1) / np.linalg.norm(v2 - v1)
    rel = p - v1
    dist = np.linalg.norm(rel, axis=1)
    safe = np.where(dist > 1e-9, dist, 1.0)
    cos_mu = np.clip(rel @ axis / safe, -1.0, 1.0)
    mu = np.arccos(cos_mu)
    omega = muscle.zone_angle
    ang = np.where(mu < omega, np.cos(mu / omega * (np.pi / 2)), 0.0)
    rs, rf = muscle.r_start, muscle.r_finish
    rad = np.where(dist <= rs, np.cos((1.0 - dist / rs) * (np.pi / 2)),
                   np.where(dist < rf, np.cos((dist - rs) / (rf - rs) * (np.pi / 2)), 0.0))
    gain = ang * rad * _side_gain(p, sides, muscle.side, half_width) * (dist > 1e-9)
    return (-rel / safe[:, None]) * gain[:, None]


def _sphincter_unit(p, muscle, sides):
    c = np.asarray(muscle.centre, dtype=float)
    a, b = muscle.semi_axes
    dx, dy = p[:, 0] - c[0], p[:, 1] - c[1]
    h = muscle.flat
    rho = np.sqrt((dx / a) ** 2 + (np.maximum(np.abs(dy) - h, 0.0) / (b - h)) ** 2)
    f = np.where(rho < 1.0, np.cos(rho * (np.pi / 2)), 0.0)
    out = np.zeros_like(p)
    out[:, 0] = -f * dx / a * muscle.purse
    if muscle.mode == "protrude":
        out[:, 2] = f
        # rounding: the tissue pushed toward the midline bunches up, so the red lips away
        # from the mouth line grow taller toward the corners (none at the midline or on the line)
        out[:, 1] = np.sign(dy) * f * muscle.evert * (np.abs(dx) / a) * np.minimum(np.abs(dy) / 3.0, 1.0)
        return out
    if sides is None:
        side = -np.sign(dy)           # above the line (dy < 0) counts as upper
    else:
        side = np.asarray(sides, dtype=float)
    out[:, 1] = f * side              # upper side moves down (+y), lower side up
    return out


JAW_SHARE = 0.6
"""Share of a lower-lip opening that the jaw provides (the rest is the lip's own muscles).

Jaw lowering carries the lower lip (Westbury 1988; Gracco 1988: about half to
two thirds of the lower lip's opening in speech); 0.6 is used.
"""


def jaw_displacement(points, opening, *, sides=None, half_width=25.0):
    """Displacement (n, 3) of ``points`` by a jaw opening of ``opening`` mm (lower side only).

    The jaw lowers the lower lip, the chin and the skin over the mandible by
    ``opening`` (a frontal view of its rotation, whose arc at the chin is nearly
    vertical). Its reach starts right at the mouth line between the corners and
    lower down further to the sides (beside the corners the skin is bound to the
    upper face), fades over the cheeks (``|x|`` 1.6-2.0 mouth half widths) and
    below the chin (1.4-2.6 half widths down, the neck).

    Examples
    --------
    >>> d = jaw_displacement([[0.0, 5.0], [0.0, -5.0], [80.0, 10.0]], 4.0)
    >>> d[:, 1].tolist()
    [4.0, 0.0, 0.0]
    """
    p = _as_points(points)
    if not np.isfinite(opening) or opening < 0:
        raise ParameterError(f"jaw opening must be a finite number >= 0 (mm), got {opening!r}")
    return opening * _jaw_unit(p, sides, half_width)


def _jaw_unit(p, sides, half_width):
    c = half_width
    x, y = np.abs(p[:, 0]), p[:, 1]
    if sides is None:
        sides = np.where(y > 0, SIDE_LOWER, SIDE_UPPER)
    lower = _side_gain(p, sides, SIDE_LOWER, half_width)
    reach = np.maximum(0.0, x - 0.8 * c)      # beside the corners the full pull starts lower
    m = _smoothstep((y + 3.0) / (reach + 3.0))
    m = m * (1.0 - _smoothstep((x - 1.6 * c) / (0.4 * c))) * (1.0 - _smoothstep((y - 1.4 * c) / (1.2 * c)))
    out = np.zeros_like(p)
    out[:, 1] = lower * m
    return out


def linear_muscle_displacement(points, muscle, contraction, *, sides=None, half_width=25.0):
    """Displacement of ``points`` by one Waters linear muscle.

    Parameters
    ----------
    points : array_like, shape (n, 2) or (n, 3)
        Rest positions (mm, face frame).
    muscle : LinearMuscle
    contraction : float
        ``k`` (mm), >= 0.
    sides : array_like of int, optional
        Side of each point; omitted, every point is in reach.
    half_width : float
        Mouth half width (mm): beyond the corners a one-sided muscle reaches
        across the mouth line (see the module).

    Returns
    -------
    ndarray, shape (n, 3)
        Displacement (mm).

    Examples
    --------
    >>> m = {m.name: m for m in default_muscles()}["risorius_left"]
    >>> d = linear_muscle_displacement([[-25.0, 0.0], [25.0, 0.0]], m, 2.0)
    >>> bool(d[0, 0] < -1.0), float(abs(d[1]).max())   # the left corner moves out, the right not at all
    (True, 0.0)
    """
    if not isinstance(muscle, LinearMuscle):
        raise ParameterError("muscle must be a LinearMuscle")
    k = float(contraction)
    if not np.isfinite(k) or k < 0:
        raise ParameterError(f"contraction must be a finite number >= 0 (muscles only pull), got {contraction!r}")
    return k * _linear_unit(_as_points(points), muscle, sides, half_width)


def sphincter_displacement(points, muscle, contraction, *, sides=None):
    """Displacement of ``points`` by the orbicularis oris sphincter (see the module).

    Examples
    --------
    >>> oo = [m for m in default_muscles() if m.name == "orbicularis_oris"][0]
    >>> d = sphincter_displacement([[-20.0, 0.0], [0.0, -5.0]], oo, 1.0, sides=[0, 1])
    >>> bool(d[0, 0] > 0), bool(d[1, 1] > 0)      # corner inward, upper lip down
    (True, True)
    """
    if not isinstance(muscle, SphincterMuscle):
        raise ParameterError("muscle must be a SphincterMuscle")
    k = float(contraction)
    if not np.isfinite(k) or k < 0:
        raise ParameterError(f"contraction must be a finite number >= 0 (muscles only pull), got {contraction!r}")
    return k * _sphincter_unit(_as_points(points), muscle, sides)


def _unit(points, muscle, sides, half_width):
    if isinstance(muscle, LinearMuscle):
        return _linear_unit(points, muscle, sides, half_width)
    return _sphincter_unit(points, muscle, sides)


def _pair(name, group, attachment, insertion, zone_deg, r_start, r_finish, side):
    """Left muscle as given (x < 0) and its mirror image on the right."""
    ax, ay, az = attachment
    ix, iy, iz = insertion
    kw = dict(zone_angle=np.deg2rad(zone_deg), r_start=r_start, r_finish=r_finish, side=side, group=group)
    return (LinearMuscle(f"{name}_left", (ax, ay, az), (ix, iy, iz), **kw),
            LinearMuscle(f"{name}_right", (-ax, ay, az), (-ix, iy, iz), **kw))


def default_muscles(half_width=25.0):
    """The perioral muscles for a mouth of half width ``half_width`` mm.

    Positions follow facial anatomy scaled to the mouth (attachments on the
    maxilla, zygoma and mandible, behind the skin); zones are wide enough that
    neighbouring muscles overlap, as in Waters' face.

    Returns
    -------
    tuple of LinearMuscle and SphincterMuscle
    """
    s = half_width / 25.0
    muscles = []
    muscles += _pair("levator_labii_superioris", "levator_labii_superioris",
                     (-13 * s, -34 * s, -3), (-9 * s, -6 * s, 0), 45, 32.5 * s, 43.5 * s, SIDE_UPPER)
    muscles += _pair("depressor_labii_inferioris", "depressor_labii_inferioris",
                     (-15 * s, 36 * s, -3), (-9 * s, 9 * s, 0), 55, 24 * s, 65 * s, SIDE_LOWER)
    muscles += _pair("risorius", "risorius",
                     (-62 * s, 3 * s, -20), (-25 * s, 0, 0), 28, 37 * s, 58 * s, SIDE_BOTH)
    muscles += _pair("zygomaticus_major", "zygomaticus_major",
                     (-50 * s, -36 * s, -22), (-25 * s, 0, 0), 26, 43 * s, 64 * s, SIDE_BOTH)
    muscles += _pair("depressor_anguli_oris", "depressor_anguli_oris",
                     (-36 * s, 38 * s, -10), (-25 * s, 1 * s, 0), 26, 38 * s, 56 * s, SIDE_BOTH)
    muscles += _pair("mentalis", "mentalis",
                     (-5 * s, 16 * s, -10), (-5 * s, 30 * s, 0), 40, 14 * s, 30 * s, SIDE_LOWER)
    muscles.append(SphincterMuscle("orbicularis_oris", (0.0, 0.0, 0.0), (44 * s, 34 * s),
                                   "contract", "orbicularis_oris", purse=1.0, flat=10.5 * s))
    muscles.append(SphincterMuscle("orbicularis_oris_marginalis", (0.0, 0.0, 0.0), (40 * s, 22 * s),
                                   "protrude", "orbicularis_oris_marginalis", purse=4.0,
                                   flat=10.5 * s, evert=1.5))
    return tuple(muscles)


# --------------------------------------------------------------------- mesh
@dataclass(frozen=True)
class FaceGeometry:
    """Rest mouth geometry (mm): width and the midline heights of the red lips.

    Defaults are the bundled profile's ``geometry`` block (an adult mouth).
    """

    mouth_width_mm: float = 50.0
    upper_lip_height_mm: float = 8.0
    lower_lip_height_mm: float = 10.0

    def __post_init__(self):
        for name in ("mouth_width_mm", "upper_lip_height_mm", "lower_lip_height_mm"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or not np.isfinite(v) or v <= 0:
                raise ParameterError(f"geometry {name} must be a positive number (mm), got {v!r}")
        if self.mouth_width_mm < 20 or self.mouth_width_mm > 90:
            raise ParameterError(f"geometry mouth_width_mm must be within 20-90 mm, got {self.mouth_width_mm}")

    @classmethod
    def from_profile(cls, profile):
        g = profile.geometry if profile is not None else {}
        keys = ("mouth_width_mm", "upper_lip_height_mm", "lower_lip_height_mm")
        return cls(**{k: float(g[k]) for k in keys if k in g})


@dataclass(frozen=True)
class LipMesh:
    """Rest nodes of the lip contours and the perioral skin grid.

    Attributes
    ----------
    contours : dict of str to ndarray (m, 2)
        ``upper_outer``, ``upper_inner``, ``lower_inner``, ``lower_outer``:
        rest nodes from the left corner to the right corner (ends included).
    sides : dict of str to ndarray (m,)
        Side of each contour node (the corners are ``SIDE_BOTH``).
    grid_x, grid_y : ndarray
        Skin grid coordinates (mm): nodes at every ``(grid_x[j], grid_y[i])``.
    control : ndarray, shape (6, 2)
        Rest positions of the POINT_NAMES points.
    """

    contours: dict
    sides: dict
    grid_x: np.ndarray
    grid_y: np.ndarray
    control: np.ndarray
    control_sides: np.ndarray = field(repr=False)


def _build_mesh(geom, n_half=12, spacing=1.0, margin=(56.0, 26.0, 68.0)):
    c = geom.mouth_width_mm / 2.0
    hu, hl = geom.upper_lip_height_mm, geom.lower_lip_height_mm
    # nodes denser near the corners: x = c sin(theta)
    theta = np.linspace(-np.pi / 2, np.pi / 2, 2 * n_half + 1)
    x = c * np.sin(theta)
    x[n_half] = 0.0
    t = np.clip(np.abs(x) / c, 0.0, 1.0)
    bow = 1.0 + 0.12 * np.exp(-((np.abs(x) - 0.24 * c) / (0.16 * c)) ** 2)
    bow0 = 1.0 + 0.12 * np.exp(-((0.24 * c) / (0.16 * c)) ** 2)
    upper_outer = np.column_stack([x, -hu * (1 - t**2) ** 0.6 * bow / bow0])
    lower_outer = np.column_stack([x, hl * (1 - t**2) ** 0.7])
    inner = np.column_stack([x, np.zeros_like(x)])
    contours = {"upper_outer": upper_outer, "upper_inner": inner.copy(),
                "lower_inner": inner.copy(), "lower_outer": lower_outer}
    sides = {}
    for name, arr in contours.items():
        s = np.full(len(arr), SIDE_UPPER if name.startswith("upper") else SIDE_LOWER)
        s[0] = s[-1] = SIDE_BOTH
        sides[name] = s
    mx, top, bottom = margin
    grid_x = np.arange(-mx, mx + 1e-9, spacing)
    grid_y = np.arange(-top, bottom + 1e-9, spacing)
    control = np.array([[-c, 0.0], [c, 0.0], [0.0, upper_outer[n_half, 1]], [0.0, 0.0], [0.0, 0.0],
                        [0.0, lower_outer[n_half, 1]]])
    control_sides = np.array([SIDE_BOTH, SIDE_BOTH, SIDE_UPPER, SIDE_UPPER, SIDE_LOWER, SIDE_LOWER])
    return LipMesh(contours, sides, grid_x, grid_y, control, control_sides)


@dataclass(frozen=True)
class LipShape:
    """The deformed mouth for one set of region displacements.

    Attributes
    ----------
    contours : dict of str to ndarray (m, 2)
        Deformed lip contours (mm, face frame).
    points : ndarray, shape (6, 2)
        The POINT_NAMES points (mm, face frame).
    protrusion : ndarray, shape (6,)
        Forward displacement ``z`` of the six points (mm).
    contractions : ndarray
        Contraction of each muscle group (mm), in ``MuscleModel.groups`` order.
    """

    contours: dict
    points: np.ndarray
    protrusion: np.ndarray
    contractions: np.ndarray


# -------------------------------------------------------------------- solve
_MAX_REGION_MM = 40.0
_ROW_WEIGHTS = np.array([1.0, 1.0, 1.0, 1.0, 1.0, 0.3, 0.5])
_TIKHONOV = 0.005


def solve_contractions(basis_rows, targets, *, weights=_ROW_WEIGHTS, tikhonov=_TIKHONOV):
    """Non-negative contractions ``c`` minimising ``|W (B c - b)|^2 + t^2 |c|^2``.

    Parameters
    ----------
    basis_rows : ndarray, shape (r, g)
        Displacement of each target coordinate per mm of each group's contraction.
    targets : ndarray, shape (n, r)
        Requested target displacements per frame (mm).

    Returns
    -------
    ndarray, shape (n, g)

    Examples
    --------
    >>> B = np.array([[1.0, -1.0]])
    >>> solve_contractions(B, np.array([[2.0], [-1.0]]), weights=np.ones(1), tikhonov=0.0).round(3)
    array([[2., 0.],
           [0., 1.]])
    """
    B = np.asarray(basis_rows, dtype=float)
    T = np.atleast_2d(np.asarray(targets, dtype=float))
    w = np.asarray(weights, dtype=float)
    A = np.vstack([B * w[:, None], tikhonov * np.eye(B.shape[1])])
    out = np.empty((T.shape[0], B.shape[1]))
    rhs = np.zeros(A.shape[0])
    for i, row in enumerate(T):
        rhs[: B.shape[0]] = row * w
        out[i] = optimize.nnls(A, rhs)[0]
    return out


# -------------------------------------------------------------------- model
class MuscleModel:
    """The lip mesh and its muscles, with the region-to-contraction solve.

    Parameters
    ----------
    geometry : FaceGeometry, optional
        Rest mouth (default: an adult mouth, 50 mm wide).
    muscles : tuple, optional
        Muscles (default :func:`default_muscles` for the geometry).

    Attributes
    ----------
    mesh : LipMesh
    muscles : tuple
    groups : tuple of str
        Contraction groups, the columns of every contraction array; the last
        is ``"jaw"``, the jaw opening (mm), set to ``JAW_SHARE`` of the lower
        lip's opening rather than solved.
    """

    def __init__(self, geometry=None, *, muscles=None):
        self.geometry = geometry if geometry is not None else FaceGeometry()
        if not isinstance(self.geometry, FaceGeometry):
            raise ParameterError("geometry must be a FaceGeometry")
        self.muscles = tuple(muscles) if muscles is not None else default_muscles(self.geometry.mouth_width_mm / 2)
        groups = []
        for m in self.muscles:
            if m.group not in groups:
                groups.append(m.group)
        self.groups = tuple(groups) + ("jaw",)
        self._n_muscles = len(groups)
        self.mesh = _build_mesh(self.geometry)
        self._control_basis = self.basis(self.mesh.control, self.mesh.control_sides)
        self._rows = self._target_rows()
        self._contour_basis = {k: self.basis(v, self.mesh.sides[k]) for k, v in self.mesh.contours.items()}

    # -- the linear map from contractions to displacements
    def basis(self, points, sides=None):
        """Displacement per mm of each group's contraction: ndarray (n, 3, g)."""
        p = _as_points(points)
        out = np.zeros((len(p), 3, len(self.groups)))
        for m in self.muscles:
            out[:, :, self.groups.index(m.group)] += _unit(p, m, sides, self.geometry.mouth_width_mm / 2.0)
        out[:, :, -1] = _jaw_unit(p, sides, self.geometry.mouth_width_mm / 2.0)
        return out

    def displace(self, points, contractions, *, sides=None):
        """Displacements (n, 3) of ``points`` for one contraction vector (g,) (mm)."""
        c = np.asarray(contractions, dtype=float)
        if c.shape != (len(self.groups),) or not np.all(np.isfinite(c)) or np.any(c < 0):
            raise ParameterError(f"contractions must be {len(self.groups)} finite numbers >= 0 (mm)")
        return self.basis(points, sides) @ c

    def _target_rows(self):
        b = self._control_basis
        # rows: uo_y, ui_y, li_y, lo_y, right corner x, right corner y, mean z of the outer midpoints
        return np.array([b[2, 1], b[3, 1], b[4, 1], b[5, 1], b[1, 0], b[1, 1], 0.5 * (b[2, 2] + b[5, 2])])

    def targets(self, upper_lip, lower_lip, width, protrusion):
        """The target rows for region displacements (arrays of one length)."""
        u, lo, w, pr = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (upper_lip, lower_lip, width, protrusion))
        z = np.zeros_like(u)
        return np.column_stack([-u, -u, lo, lo, w / 2.0, z, pr])

    def contractions(self, upper_lip, lower_lip, width, protrusion):
        """Muscle group contractions (n, g) that realise region displacements (mm).

        Parameters
        ----------
        upper_lip, lower_lip, width, protrusion : array_like, shape (n,)
            Region displacements in the conventions of
            :class:`~lipcal.synth.animation.Animation` (mm).
        """
        arrays = [np.atleast_1d(np.asarray(a, dtype=float)) for a in (upper_lip, lower_lip, width, protrusion)]
        n = arrays[0].shape
        if any(a.shape != n or a.ndim != 1 for a in arrays):
            raise ParameterError("upper_lip, lower_lip, width and protrusion must be 1-D arrays of one length")
        if not all(np.all(np.isfinite(a)) for a in arrays):
            raise ParameterError("region displacements must be finite numbers (mm)")
        for name, a in zip(("upper_lip", "lower_lip", "width", "protrusion"), arrays):
            if a.size and np.abs(a).max() > _MAX_REGION_MM:
                raise ParameterError(
                    f"{name} reaches {a[np.argmax(np.abs(a))]:.1f} mm, beyond the +-{_MAX_REGION_MM:g} mm a "
                    "mouth can move; check the animation's units (mm) or its profile's displacements")
        jaw = JAW_SHARE * np.maximum(arrays[1], 0.0)
        rest = self.targets(*arrays) - jaw[:, None] * self._rows[:, -1][None, :]
        muscles = solve_contractions(self._rows[:, : self._n_muscles], rest)
        return np.column_stack([muscles, jaw])

    def control_points(self, contractions):
        """Deformed POINT_NAMES positions (n, 6, 3) for contractions (n, g)."""
        c = np.atleast_2d(contractions)
        rest = np.column_stack([self.mesh.control, np.zeros(6)])
        return rest[None] + np.einsum("pdg,ng->npd", self._control_basis, c)

    def deform_contours(self, contractions):
        """Deformed contours (dict of (m, 2) arrays, mm) for one contraction vector."""
        out = {}
        for k, rest in self.mesh.contours.items():
            out[k] = rest + (self._contour_basis[k][:, :2, :] @ contractions)
        return out

    def shape(self, *, upper_lip=0.0, lower_lip=0.0, width=0.0, protrusion=0.0):
        """The :class:`LipShape` for one set of region displacements (mm)."""
        c = self.contractions([upper_lip], [lower_lip], [width], [protrusion])[0]
        pts = self.control_points(c[None])[0]
        return LipShape(self.deform_contours(c), pts[:, :2].copy(), pts[:, 2].copy(), c)
