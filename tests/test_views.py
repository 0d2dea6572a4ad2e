"""Named views, orbit frames and box framing (slicer/model/camera.py, docs/conventions.md).

World = patient RAS+ mm (+x right, +y anterior, +z superior).  A named view is what an
observer standing at that side of the patient sees; oriented volumes render the same
picture whatever their voxel order, and the phantom's left marker and nose land where the
convention says, in the image.
"""
import itertools
import math
from pathlib import Path

import numpy as np
import pytest

from preint.presets import get_preset
from slicer import Camera, Volume
from slicer.model.camera import PATIENT_FRAME, VIEWS, WORLD_FRAME, view_angles
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import ct_head
from slicer.io.readers import load_volume

DATA = Path(__file__).resolve().parent.parent.parent / "shared" / "data"
SMALL, COLIN = DATA / "mri_t1_small.nii.gz", DATA / "mri_colin27_t1.nii.gz"

#: The brief's table: eye position (from the target) and image up, per view.
EYE_UP = {"anterior": ((0, 1, 0), (0, 0, 1)), "posterior": ((0, -1, 0), (0, 0, 1)),
          "left": ((-1, 0, 0), (0, 0, 1)), "right": ((1, 0, 0), (0, 0, 1)),
          "superior": ((0, 0, 1), (0, 1, 0)), "inferior": ((0, 0, -1), (0, 1, 0))}


def _corners(vol):
    s = np.array(list(itertools.product((-1, 1), repeat=3)), dtype=np.float64)
    m = vol.box_to_world
    return (s * vol.box_max) @ m[:3, :3].T + m[:3, 3]


def _ndc(cam, points, near=1e-3, far=1e4):
    """Normalised device coordinates (N, 2) of world points through the camera's matrices."""
    pv = cam.projection_matrix(near, far) @ cam.view_matrix()
    clip = np.c_[points, np.ones(len(points))] @ pv.T
    return clip[:, :2] / clip[:, 3:]


def _pixel(cam, point):
    """(row, col) of a world point's projection (fractional pixel indices)."""
    x, y = _ndc(cam, np.asarray([point], dtype=np.float64))[0]
    return (1 - y) / 2 * cam.height - 0.5, (x + 1) / 2 * cam.width - 0.5


# -- the frames and the named views ----------------------------------------------------------
@pytest.mark.parametrize("view", list(VIEWS))
def test_named_views_put_the_eye_and_up_where_the_convention_says(view):
    cam = Camera.fit((3.0, 4.0, 5.0), view=view, width=8, height=8, target=(1.0, 2.0, 3.0))
    right, up, back = cam.basis()
    eye, want_up = EYE_UP[view]
    np.testing.assert_allclose(back, eye, atol=1e-15)
    np.testing.assert_allclose(up, want_up, atol=1e-15)
    np.testing.assert_allclose(cam.eye, np.add((1.0, 2.0, 3.0), cam.distance * np.array(eye)), atol=1e-12)
    assert cam.frame == PATIENT_FRAME and (cam.azimuth, cam.elevation) == view_angles(view)
    if view in ("anterior", "superior", "inferior", "posterior"):
        # Anterior/inferior: the patient's left (-x) on the image right; posterior/superior: right.
        assert right[0] == (-1.0 if view in ("anterior", "inferior") else 1.0)
    else:   # left: anterior on the image left; right: anterior on the image right
        assert right[1] == (-1.0 if view == "left" else 1.0)


def test_azimuth_orbits_about_superior_and_elevation_lifts_towards_it():
    for view in ("anterior", "left"):
        base = Camera.fit((2, 2, 2), view=view)
        turned = Camera.fit((2, 2, 2), view=view, azimuth=37.0, elevation=21.0)
        b0, b1 = base.basis()[2], turned.basis()[2]
        assert b1[2] == pytest.approx(math.sin(math.radians(21.0)), abs=1e-14)   # lifted towards +z
        horizontal = b1[:2] / np.linalg.norm(b1[:2])
        # The eye turned 37 degrees about +z, towards the image right of the start view.
        assert float(horizontal @ b0[:2]) == pytest.approx(math.cos(math.radians(37.0)), abs=1e-12)
        assert float(horizontal @ base.basis()[0][:2]) > 0
        np.testing.assert_array_equal(turned.orbit_axis, (0.0, 0.0, 1.0))
    # Azimuth 90 from anterior is the left view.
    np.testing.assert_allclose(Camera.fit((2, 2, 2), view="anterior", azimuth=90).basis(),
                               Camera.fit((2, 2, 2), view="left").basis(), atol=1e-15)


def test_unoriented_volumes_keep_the_world_frame():
    vol = Volume(np.zeros((3, 4, 5), np.float32), spacing=(1.0, 2.0, 3.0))
    cam = Camera.fit(vol, azimuth=30.0, elevation=10.0, roll=5.0, width=9, height=7)
    old = Camera(width=9, height=7, azimuth=30.0, elevation=10.0, roll=5.0)
    assert cam.frame == WORLD_FRAME
    for a, b in zip(cam.basis(), old.basis()):
        np.testing.assert_array_equal(a, b)                    # bit for bit today's convention
    # An oriented volume defaults to the anterior view.
    assert Camera.fit(ct_head(shape=(8, 8, 6)), width=4, height=4).frame == PATIENT_FRAME


@pytest.mark.parametrize("bad", [((1, 0, 0), (0, 1, 0), (0, 0, -1)),      # left-handed
                                 ((1, 0, 0), (0, 1, 0.1), (0, 0, 1)), "up", ((1, 0), (0, 1))])
def test_bad_frames_and_views_are_refused(bad):
    with pytest.raises(ValueError, match="frame"):
        Camera(frame=bad)
    with pytest.raises(ValueError, match="view 'front' is unknown"):
        Camera.fit((1, 1, 1), view="front")
    with pytest.raises(ValueError, match="not both"):
        Camera.fit((1, 1, 1), view="left", frame=PATIENT_FRAME)
    with pytest.raises(ValueError, match="framing"):
        Camera.fit((1, 1, 1), framing="tight")


# -- framing -------------------------------------------------------------------------------------
def _oblique_volume():
    t = math.radians(30.0)
    rot = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    a = np.eye(4)
    a[:3, :3] = rot @ np.diag([2.0, 1.0, 3.0])
    a[:3, 3] = (5.0, -7.0, 11.0)
    return Volume(np.zeros((6, 9, 5), np.float32), affine=a)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("size, angles", [((64, 48), (0, 0, 0)), ((40, 90), (35, 20, 10)),
                                          ((50, 50), (-120, -60, 0))])
def test_box_framing_touches_the_margin(projection, size, angles):
    vol = _oblique_volume()
    az, el, ro = angles
    for view in (None, "left"):
        cam = Camera.fit(vol, view=view, width=size[0], height=size[1], azimuth=az, elevation=el,
                         roll=ro, projection=projection, margin=1.05)
        ndc = np.abs(_ndc(cam, _corners(vol)))
        # The farthest corner sits on the margin (NDC 1/1.05) along the binding axis; none beyond.
        assert ndc.max() == pytest.approx(1 / 1.05, abs=1e-9)
        np.testing.assert_allclose(cam.target, vol.center, atol=1e-12)
        zoomed = Camera.fit(vol, view=view, width=size[0], height=size[1], azimuth=az,
                            elevation=el, roll=ro, projection=projection, zoom=1.2)
        if projection == "orthographic":
            assert zoomed.view_height == pytest.approx(cam.view_height / 1.2, rel=1e-12)


def test_box_framing_fills_more_than_the_sphere_for_a_head():
    vol = ct_head(shape=(16, 16, 10))
    box = Camera.fit(vol, view="anterior", width=64, height=64)
    sphere = Camera.fit(vol, view="anterior", width=64, height=64, framing="sphere")
    # The head's box fills 95 % of the width; the sphere framing left it about 2/3.
    assert box.view_height == pytest.approx(1.05 * vol.extent[0], rel=1e-12)
    assert sphere.view_height / box.view_height > 1.3


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_turntable_keeps_one_framing_that_contains_every_frame(projection):
    vol = _oblique_volume()
    cams = Camera.turntable(vol, 12, view="anterior", width=60, height=40, azimuth=10.0,
                            elevation=15.0, projection=projection)
    assert len(cams) == 12
    assert len({(c.view_height, c.distance) for c in cams}) == 1
    np.testing.assert_allclose([c.azimuth for c in cams], 10.0 + 30.0 * np.arange(12), atol=1e-12)
    worst = [np.abs(_ndc(c, _corners(vol))).max() for c in cams]
    assert max(worst) == pytest.approx(1 / 1.05, abs=1e-9)    # the widest frame touches the margin
    assert min(worst) < max(worst) - 0.02                     # the others have room to spare
    for c in cams:                                            # turning about superior (+z)
        assert c.basis()[2][2] == pytest.approx(math.sin(math.radians(15.0)), abs=1e-12)


# -- rendering: orientation invariance -----------------------------------------------------------
def _render(r, vol, cam, **opts):
    base = dict(renderer=r, slices=24)
    base.update(opts)
    return render(vol, cam, base.pop("tf", get_preset("ct-skin")), **base).image


def test_all_48_axis_orders_of_the_phantom_give_the_same_image(ctx):
    """Every signed permutation of the voxel axes (with its affine) renders one picture."""
    letters = ("RL", "AP", "SI")
    codes = ["".join(letters[p][s] for p, s in zip(perm, signs))
             for perm in itertools.permutations(range(3)) for signs in itertools.product((0, 1), repeat=3)]
    assert len(set(codes)) == 48
    ref_vol = ct_head(shape=(40, 40, 24), noise=0, orientation="RAS")
    cam = Camera.fit(ref_vol, view="anterior", azimuth=30.0, elevation=20.0, width=48, height=48)
    worst = 0.0
    with Renderer(ctx=ctx) as r:
        ref = _render(r, ref_vol, cam)
        for code in codes:
            vol = ct_head(shape=(40, 40, 24), noise=0, orientation=code)
            assert vol.axis_codes == code
            worst = max(worst, float(np.abs(_render(r, vol, cam) - ref).max()))
    assert ref[..., 3].max() > 0.9 and ref[..., 3].mean() > 0.3
    assert worst <= 1e-4, worst


def test_oblique_affine_equals_the_rotation_applied_to_the_camera(ctx):
    """A phantom whose affine is rotated by R about its centre = the phantom seen by a frame F R."""
    vol = ct_head(shape=(40, 40, 24), noise=0)
    t, u = math.radians(25.0), math.radians(-40.0)
    rz = np.array([[math.cos(t), -math.sin(t), 0], [math.sin(t), math.cos(t), 0], [0, 0, 1]])
    rx = np.array([[1, 0, 0], [0, math.cos(u), -math.sin(u)], [0, math.sin(u), math.cos(u)]])
    rot = rz @ rx
    a = vol.affine.copy()
    a[:3, :3] = rot @ a[:3, :3]
    a[:3, 3] = vol.center - a[:3, :3] @ (0.5 * (np.array(vol.shape_xyz) - 1.0))
    oblique = Volume(vol.data, affine=a)
    assert oblique.oblique and not vol.oblique
    np.testing.assert_allclose(oblique.center, vol.center, atol=1e-9)
    for projection in ("orthographic", "perspective"):
        cam = Camera.fit(oblique, view="left", azimuth=20.0, elevation=10.0, width=48, height=40,
                         projection=projection)
        turned = cam.replace(frame=np.array(cam.frame) @ rot)
        with Renderer(ctx=ctx) as r:
            img, ref = _render(r, oblique, cam), _render(r, vol, turned)
        assert ref[..., 3].mean() > 0.2
        np.testing.assert_allclose(img, ref, atol=1e-4)


@pytest.mark.skipif(not SMALL.exists(), reason="needs ../shared/data/mri_t1_small.nii.gz")
def test_ras_and_lsa_copies_of_a_scan_give_the_same_image(ctx, tmp_path):
    # Uses ../shared/data/mri_t1_small.nii.gz (skips when absent).
    nib = pytest.importorskip("nibabel")
    nib.save(nib.as_closest_canonical(nib.load(str(SMALL))), str(tmp_path / "ras.nii.gz"))
    lsa, ras = load_volume(SMALL), load_volume(tmp_path / "ras.nii.gz")
    assert (lsa.axis_codes, ras.axis_codes) == ("LSA", "RAS")
    tf = get_preset("mri-t1")
    with Renderer(ctx=ctx) as r:
        for view in ("anterior", "left"):
            cam = Camera.fit(lsa, view=view, azimuth=15.0, elevation=10.0, width=48, height=48)
            a, b = _render(r, lsa, cam, tf=tf), _render(r, ras, cam, tf=tf)
            assert a[..., 3].mean() > 0.1
            np.testing.assert_allclose(a, b, atol=1e-4)


# -- rendering: the named views put the anatomy where the convention says -------------------------
@pytest.fixture(scope="module")
def phantom():
    return ct_head(shape=(64, 64, 40), noise=0)


def _mip_peak(r, vol, cam):
    """(row, col) of the brightest MIP pixel: the dense marker sphere (1900 HU)."""
    img = render(vol, cam, None, renderer=r, compositing="mip", scalar_range=(-1000.0, 2000.0),
                 slices=64).image
    return np.unravel_index(int(np.argmax(img[..., 0])), img.shape[:2])


@pytest.mark.parametrize("view", list(VIEWS))
def test_named_views_show_the_marker_and_nose_where_the_convention_says(ctx, phantom, view):
    marks = phantom.metadata["landmarks"]
    cam = Camera.fit(phantom, view=view, width=64, height=64)
    w = cam.width
    with Renderer(ctx=ctx) as r:
        row, col = _mip_peak(r, phantom, cam)
        skin = _render(r, phantom, cam, slices=64)[..., 3]
    # The image's brightest pixel is the marker's projection (within a pixel or two).
    want = _pixel(cam, marks["marker"])
    assert abs(row - want[0]) <= 2 and abs(col - want[1]) <= 2, (row, col, want)
    if view == "anterior":
        assert col > w / 2 + 10            # the patient's left on the image right
    if view in ("posterior", "superior"):
        assert col < w / 2 - 10            # ... on the image left
    centre = _pixel(cam, marks["head_center"])
    nose = _pixel(cam, marks["nose_tip"])
    if view in ("left", "right", "superior", "inferior"):
        # Skin at the nose tip's projection, air at its mirror image across the head centre.
        nr, nc = (int(round(v)) for v in nose)
        mirror = (int(round(2 * centre[0] - nose[0])), int(round(2 * centre[1] - nose[1])))
        inward = (nr + int(np.sign(centre[0] - nose[0])), nc + int(np.sign(centre[1] - nose[1])))
        assert skin[inward] > 0.5 and skin[mirror] < 0.05, (skin[inward], skin[mirror])
    if view == "left":
        assert nose[1] < w / 2 - 10        # anterior on the image left
    if view == "right":
        assert nose[1] > w / 2 + 10
    if view in ("superior", "inferior"):
        assert nose[0] < cam.height / 2 - 10    # anterior up
    if view in ("anterior", "posterior", "left", "right"):
        assert _pixel(cam, marks["vertex"])[0] < centre[0] - 10    # superior up


def _silhouette(vol, cam, value):
    """Pixels hit by the projection of some node whose value exceeds ``value``, (H, W) bool."""
    k, j, i = np.nonzero(vol.data > value)
    points = (vol.affine @ np.stack([i, j, k, np.ones_like(i)]).astype(np.float64))[:3].T
    x, y = _ndc(cam, points).T
    col = np.floor((x + 1) / 2 * cam.width).astype(int)
    row = np.floor((1 - y) / 2 * cam.height).astype(int)
    inside = (col >= 0) & (col < cam.width) & (row >= 0) & (row < cam.height)
    out = np.zeros((cam.height, cam.width), bool)
    out[row[inside], col[inside]] = True
    return out


def _iou(a, b):
    return (a & b).sum() / (a | b).sum()


@pytest.mark.parametrize("path", [COLIN, SMALL], ids=["colin27", "mri_t1_small"])
def test_mri_views_are_upright(ctx, path):
    """The rendered head's outline is the data's own projection, not its upside-down copy.

    Uses ../shared/data (skips when absent).  The outline: pixels with alpha > 0.5; the
    data's: the projected nodes above the value where the mri-t1 preset turns opaque.
    """
    if not path.exists():
        pytest.skip(f"needs {path}")
    vol = load_volume(path)
    tf = get_preset("mri-t1")
    (lo, hi), _ = vol.resolve_range(None, tf.domain, domain_units=tf.domain_units)
    first = tf.scalars[np.argmax(tf.extinction > 0)]
    value = lo + (first - tf.domain[0]) / (tf.domain[1] - tf.domain[0]) * (hi - lo)
    with Renderer(ctx=ctx) as r:
        for view in ("anterior", "left"):
            cam = Camera.fit(vol, view=view, width=48, height=48)
            seen = _render(r, vol, cam, tf=tf, slices=48)[..., 3] > 0.5
            want = _silhouette(vol, cam, value)
            assert _iou(seen, want) > 0.6
            assert _iou(seen, want) > _iou(seen, want[::-1]) + 0.08, view


# -- the CLI and the viewer -----------------------------------------------------------------------
def _cli(argv, capsys):
    from slicer.app.cli import main

    code = main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return code, out, err


def test_cli_view_renders_the_named_view(tmp_path, capsys):
    """--view left of the phantom is the API's left view (the default, anterior: test above)."""
    vol = ct_head()                              # what synthetic:ct_head makes
    common = ["--tf", "ct-skin", "--size", 32, 32, "--slices", 16]
    for view in ("left",):
        out = tmp_path / f"{view}.npy"
        extra = ["--view", view] if view else []
        code, _, err = _cli(["render", "synthetic:ct_head", *common, *extra, "-o", out], capsys)
        assert code == 0, err
        cam = Camera.fit(vol, view=view or "anterior", width=32, height=32)
        expect = render(vol, cam, get_preset("ct-skin"), slices=16).image
        np.testing.assert_allclose(np.load(out), expect, atol=1e-6)
    with pytest.raises(SystemExit) as exc:              # argparse: exit 2 naming the choices
        _cli(["render", "synthetic:ct_head", "--view", "front", "-o", tmp_path / "x.png"], capsys)
    assert exc.value.code == 2 and "invalid choice: 'front'" in capsys.readouterr().err


def test_cli_info_prints_the_orientation(capsys):
    code, out, _ = _cli(["info", "synthetic:ct_head"], capsys)
    assert code == 0
    assert "orient   LPS (voxel axes i j k point left, posterior, superior), not oblique" in out
    assert "voxel->world [" in out and "centre   (0, -10, 45) world" in out
    vol = ct_head(noise=0)
    rows = [line.split("[")[1].rstrip("]").split() for line in out.splitlines()
            if line.rstrip().endswith("]") and "[" in line and "range" not in line]
    np.testing.assert_allclose(np.array(rows, dtype=float), vol.affine, atol=1e-4)


def test_cli_info_of_an_unoriented_volume(tmp_path, capsys):
    path = tmp_path / "v.npy"
    np.save(path, np.zeros((3, 4, 5), np.float32))
    code, out, _ = _cli(["info", path], capsys)
    assert code == 0 and "orient   none (no affine)" in out


def test_viewer_keys_step_through_the_named_views():
    from slicer.app.viewer import VIEW_CYCLE, ViewState

    st = ViewState((2.0, 2.0, 2.0), Camera.fit((2.0, 2.0, 2.0), width=16, height=16, azimuth=10.0))
    seen = []
    for _ in range(7):
        assert st.key("v")
        seen.append(st.view)
        np.testing.assert_allclose(st.camera().basis()[2], EYE_UP[st.view][0], atol=1e-12)
        np.testing.assert_allclose(st.camera().basis()[1], EYE_UP[st.view][1], atol=1e-12)
    assert seen == list(VIEW_CYCLE) + ["anterior"]
    st.drag(10, 0)
    assert st.view is None and st.camera().frame == PATIENT_FRAME      # orbiting in the patient frame
    assert st.key("a") and st.view == "anterior" and "anterior view" in st.describe()
