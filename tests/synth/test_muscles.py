"""Tests of the Waters muscle model (lipcal/synth/muscles.py)."""

import numpy as np
import pytest

from lipcal.errors import ParameterError
from lipcal.synth.muscles import (
    JAW_SHARE,
    POINT_NAMES,
    SIDE_BOTH,
    SIDE_LOWER,
    SIDE_UPPER,
    FaceGeometry,
    LinearMuscle,
    MuscleModel,
    SphincterMuscle,
    default_muscles,
    jaw_displacement,
    linear_muscle_displacement,
    sphincter_displacement,
)


@pytest.fixture(scope="module")
def model():
    return MuscleModel()


@pytest.fixture(scope="module")
def grid():
    """Perioral points every 1.5 mm with their side (above/below the mouth line)."""
    x, y = np.meshgrid(np.arange(-70, 70.1, 1.5), np.arange(-45, 50.1, 1.5))
    pts = np.column_stack([x.ravel(), y.ravel() + 0.25])     # no point exactly on the mouth line
    sides = np.where(pts[:, 1] < 0, SIDE_UPPER, SIDE_LOWER)
    return pts, sides


def _speech_like(rng, n):
    """Region displacements over the range the visemes and dynamics produce (mm).

    Openings up to 6 (upper) and 12 (lower) mm with up to 1.5 mm of compression,
    width from -11 (rounded) to +6 (spread) mm, protrusion -0.8 to 5.5 mm,
    rounding coming with protrusion (lipcal.synth.visemes: width = 5 spreading
    - 10 rounding, protrusion = 5 protrusion).
    """
    rounding = rng.uniform(0, 1, n) * (rng.uniform(size=n) < 0.5)
    spreading = rng.uniform(0, 1, n) * (rounding == 0)
    prot = 5 * rounding * rng.uniform(0.6, 1.1, n) + rng.uniform(-0.8, 0.5, n)
    width = 5 * spreading - 10 * rounding + rng.uniform(-1, 1, n)
    upper = rng.uniform(-1.5, 6, n)
    lower = np.maximum(rng.uniform(-1.5, 12, n), -upper)
    return upper, lower, width, prot


def test_zero_contraction_leaves_mesh_unchanged(model, grid):
    pts, sides = grid
    zero = np.zeros(len(model.groups))
    np.testing.assert_array_equal(model.displace(pts, zero, sides=sides), 0.0)
    shape = model.shape()                          # all region displacements zero
    np.testing.assert_allclose(shape.contractions, 0.0, atol=1e-12)
    for name, rest in model.mesh.contours.items():
        np.testing.assert_allclose(shape.contours[name], rest, atol=1e-12)
    np.testing.assert_allclose(shape.points, model.mesh.control, atol=1e-12)


@pytest.mark.parametrize("muscle", [m for m in default_muscles() if isinstance(m, LinearMuscle)],
                         ids=lambda m: m.name)
def test_linear_muscle_moves_only_its_zone(muscle, grid):
    pts, sides = grid
    d = linear_muscle_displacement(pts, muscle, 3.0, sides=sides)
    moved = np.linalg.norm(d, axis=1) > 0
    p3 = np.column_stack([pts, np.zeros(len(pts))])
    v1, v2 = np.asarray(muscle.attachment), np.asarray(muscle.insertion)
    rel = p3 - v1
    dist = np.linalg.norm(rel, axis=1)
    cos_mu = rel @ (v2 - v1) / (dist * np.linalg.norm(v2 - v1))
    in_zone = (np.arccos(np.clip(cos_mu, -1, 1)) < muscle.zone_angle) & (dist < muscle.r_finish)
    if muscle.side != SIDE_BOTH:
        # its own side; from 8 mm inside the mouth corners (|x| > 17 mm) outward, where the
        # lips join, it also reaches 6 mm across the mouth line
        across = (np.abs(pts[:, 0]) > 17.0) & (np.abs(pts[:, 1]) < 6.0)
        in_zone &= (sides == muscle.side) | across
    assert moved.sum() > 20, "the muscle must move a patch of skin"
    assert not np.any(moved & ~in_zone), "a point outside the zone of influence moved"
    # every moved point moves toward the attachment (skin is pulled, never pushed)
    assert np.all(np.einsum("ij,ij->i", d[moved], v1 - p3[moved]) > 0)
    # a muscle acts mainly on its own side: beyond the opposite mouth corner the skin
    # moves less than a third as much as at the muscle's own insertion
    norm = np.linalg.norm(d, axis=1)
    far = pts[:, 0] * np.sign(v2[0]) < -25
    assert norm[far].max(initial=0.0) < norm.max() / 3


@pytest.mark.parametrize("muscle", [m for m in default_muscles() if isinstance(m, SphincterMuscle)],
                         ids=lambda m: m.name)
def test_sphincter_moves_only_inside_its_ellipse(muscle, grid):
    pts, sides = grid
    d = sphincter_displacement(pts, muscle, 2.0, sides=sides)
    moved = np.linalg.norm(d, axis=1) > 0
    a, b = muscle.semi_axes
    h = muscle.flat
    rho = np.hypot(pts[:, 0] / a, np.maximum(np.abs(pts[:, 1]) - h, 0) / (b - h))
    assert moved.sum() > 20
    assert not np.any(moved & (rho >= 1.0))
    if muscle.mode == "contract":
        # toward the mouth: corners inward, the lips toward the mouth line
        inside = moved & (np.abs(pts[:, 0]) > 1)
        assert np.all(d[inside, 0] * pts[inside, 0] < 0)
        assert np.all(d[moved, 1] * pts[moved, 1] < 0)
    else:
        assert np.all(d[moved, 2] > 0)             # protrusion: forward


@pytest.mark.parametrize("muscle", default_muscles(), ids=lambda m: m.name)
def test_displacement_grows_monotonically_with_contraction(muscle, grid):
    pts, sides = grid
    fn = linear_muscle_displacement if isinstance(muscle, LinearMuscle) else sphincter_displacement
    levels = np.linspace(0.0, 8.0, 9)
    norms = np.array([np.linalg.norm(fn(pts, muscle, k, sides=sides), axis=1) for k in levels])
    moved = norms[-1] > 0
    assert np.all(np.diff(norms[:, moved], axis=0) > 0)


def test_control_points_follow_requested_regions(model, rng):
    up, lo, wd, pr = _speech_like(rng, 400)
    c = model.contractions(up, lo, wd, pr)
    assert np.all(c >= 0), "muscles only pull"
    pts = model.control_points(c)
    rest = model.mesh.control
    d = pts[:, :, :2] - rest
    # Tolerance 0.05 mm: the six targets are met by non-negative least squares over
    # eight muscle groups whose inner/outer lip responses are matched by the zones;
    # 0.05 mm is a seventh of a pixel in the sample videos (0.36 mm/px), below what
    # any tracker resolves, so the rendered points are the requested curves.
    tol = 0.05
    np.testing.assert_allclose(d[:, 2, 1], -up, atol=tol)      # upper outer up (y is down)
    np.testing.assert_allclose(d[:, 3, 1], -up, atol=tol)      # upper inner
    np.testing.assert_allclose(d[:, 4, 1], lo, atol=tol)       # lower inner down
    np.testing.assert_allclose(d[:, 5, 1], lo, atol=tol)       # lower outer
    np.testing.assert_allclose(d[:, 1, 0] - d[:, 0, 0], wd, atol=tol)
    np.testing.assert_allclose(d[:, 0, 0], -d[:, 1, 0], atol=1e-9)   # symmetric face
    np.testing.assert_allclose(d[:, :2, 1], 0.0, atol=tol)     # corners keep their height
    np.testing.assert_allclose(0.5 * (pts[:, 2, 2] + pts[:, 5, 2]), pr, atol=tol)
    # midpoints stay on the midline
    np.testing.assert_allclose(d[:, 2:, 0], 0.0, atol=1e-9)


def test_region_displacement_monotonic_in_request(model):
    lower = np.linspace(0, 12, 25)
    z = np.zeros_like(lower)
    c = model.contractions(z, lower, z, z)
    dli = model.groups.index("depressor_labii_inferioris")
    assert np.all(np.diff(c[:, dli]) > 0)
    y = model.control_points(c)[:, 5, 1]
    assert np.all(np.diff(y) > 0)


def test_contours_move_with_the_lips(model):
    rest = model.mesh.contours
    shape = model.shape(upper_lip=3.0, lower_lip=8.0, width=2.0)
    # every interior node of the lower lip moves down; the upper lip moves up except near
    # the corners, where the lips are joined and follow the jaw a little; most at the middle
    dl = shape.contours["lower_inner"][1:-1, 1] - rest["lower_inner"][1:-1, 1]
    du = shape.contours["upper_inner"][1:-1, 1] - rest["upper_inner"][1:-1, 1]
    inside = np.abs(rest["upper_inner"][1:-1, 0]) < 17.0
    assert np.all(dl > 0) and np.all(du[inside] < 0)
    assert np.all(dl - du > 0), "the lips part everywhere between the corners"
    mid = len(dl) // 2
    assert dl[mid] == pytest.approx(dl.max())
    # lips parted: the inner contours no longer touch (an aperture of 11 mm at the middle)
    gap = shape.contours["lower_inner"][:, 1] - shape.contours["upper_inner"][:, 1]
    assert gap[len(gap) // 2] == pytest.approx(11.0, abs=0.05)


def test_rounding_narrows_and_protrudes(model):
    shape = model.shape(width=-8.0, protrusion=4.0)
    assert shape.points[1, 0] - shape.points[0, 0] == pytest.approx(50.0 - 8.0, abs=0.05)
    oom = model.groups.index("orbicularis_oris_marginalis")
    assert shape.contractions[oom] > 0


def test_point_names_and_geometry():
    assert POINT_NAMES[0] == "left_corner" and len(POINT_NAMES) == 6
    m = MuscleModel(FaceGeometry(mouth_width_mm=44.0))
    assert m.mesh.control[1, 0] - m.mesh.control[0, 0] == pytest.approx(44.0)


@pytest.mark.parametrize("bad", [dict(mouth_width_mm=-3.0), dict(upper_lip_height_mm=float("nan")),
                                 dict(mouth_width_mm=200.0)])
def test_bad_geometry(bad):
    with pytest.raises(ParameterError):
        FaceGeometry(**bad)


def test_bad_inputs(model, grid):
    pts, sides = grid
    m = default_muscles()[0]
    with pytest.raises(ParameterError, match="muscles only pull"):
        linear_muscle_displacement(pts, m, -1.0)
    with pytest.raises(ParameterError, match="shape"):
        linear_muscle_displacement(np.zeros(3), m, 1.0)
    with pytest.raises(ParameterError, match="finite"):
        model.contractions([np.nan], [0.0], [0.0], [0.0])
    with pytest.raises(ParameterError, match="one length"):
        model.contractions([0.0, 1.0], [0.0], [0.0], [0.0])
    with pytest.raises(ParameterError, match="upper_lip reaches 100.0 mm"):
        model.contractions([100.0], [0.0], [0.0], [0.0])
    with pytest.raises(ParameterError):
        model.displace(pts, -np.ones(len(model.groups)))


def test_jaw_carries_the_lower_side(model, grid):
    pts, sides = grid
    d = jaw_displacement(pts, 5.0, sides=sides)
    moved = np.abs(d[:, 1]) > 0
    # only downward, never above the mouth line between the corners, all of the lower lip
    assert np.all(d[:, 1] >= 0) and np.all(d[:, [0, 2]] == 0)
    assert not np.any(moved & (sides == SIDE_UPPER) & (np.abs(pts[:, 0]) <= 17))
    lip = (np.abs(pts[:, 0]) < 15) & (pts[:, 1] > 0) & (pts[:, 1] < 20)
    np.testing.assert_allclose(d[lip, 1], 5.0)
    # the jaw opening is JAW_SHARE of the lower lip's opening, the muscles do the rest
    c = model.contractions([2.0, 0.0], [8.0, -1.0], [0.0, 0.0], [0.0, 0.0])
    np.testing.assert_allclose(c[:, model.groups.index("jaw")], [JAW_SHARE * 8.0, 0.0])
    with pytest.raises(ParameterError):
        jaw_displacement(pts, -1.0)


def test_skin_is_continuous_beyond_the_corners(model):
    # Beyond the corners the upper and lower sides of the mouth line are one skin: 3 mm and
    # more past a corner they move together (within 0.05 mm), for a wide open, spread mouth.
    x = np.linspace(28.0, 55.0, 28)
    c = model.contractions([4.7], [17.0], [11.0], [0.0])[0]
    for sign in (1.0, -1.0):
        up = model.displace(np.column_stack([sign * x, np.full_like(x, -1e-6)]), c, sides=np.full(x.size, 1))
        lo = model.displace(np.column_stack([sign * x, np.full_like(x, 1e-6)]), c, sides=np.full(x.size, -1))
        np.testing.assert_allclose(up, lo, atol=0.05)
