"""compositing="iso": pre-integrated isosurfaces against the analytic sphere and the CPU reference.

The field is the distance to the box centre, ``f = |p|``, sampled on 64³ nodes of a unit box
(spacing 1/63): the surface ``f = R`` is a sphere of radius R.  Its trilinear reconstruction is
not exactly ``|p|`` (|p| is convex, so the interpolant lies above it and its crossing inside the
sphere): the reference's exact crossings of the trilinear field lie up to 2.1e-4 world units
(0.013 voxels) inside R.  The GL slab's linear interpolation between its end samples adds the
rest.  Bounds are in world units, the box edge being 1 (1e-3 = 0.063 voxels).

The hit points are read with a ``fragment_main`` instrument
(``benchmarks/shaders/iso_hit_main.glsl``, as the benchmarks' instruments): the renderer's own
``segment_cut``, ``value_at`` and ``iso_hit`` give each segment's hit, and the fragment writes
the hit's box-frame position with alpha 1, so that back-to-front "over" keeps the nearest hit
per pixel.
"""
from pathlib import Path

import numpy as np
import pytest

from preint.errors import InputError
from slicer import Camera, Classification, Clipping, Isosurfaces, Lighting, Sampling, Volume
from slicer.reference.rays import reference_iso
from slicer.engine.renderer import Renderer, render
from tests.test_viewer import display  # noqa: F401  (the Xvfb fixture)

N = 64
R = 0.3
FLAT = Lighting(ambient=1.0, diffuse=0.0, specular=0.0)

HIT_MAIN = (Path(__file__).resolve().parents[1] / "benchmarks" / "shaders" /
            "iso_hit_main.glsl").read_text()


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


@pytest.fixture(scope="module")
def hit_renderer(gl_session):
    with Renderer(ctx=gl_session, fragment_main=HIT_MAIN) as r:
        yield r


@pytest.fixture(scope="module")
def sphere():
    ax = np.linspace(-0.5, 0.5, N)
    z, y, x = np.meshgrid(ax, ax, ax, indexing="ij")
    return Volume(np.sqrt(x * x + y * y + z * z).astype(np.float32), spacing=(1 / (N - 1),) * 3)


def _camera(projection="orthographic", size=48):
    return Camera.fit((1.0, 1.0, 1.0), width=size, height=size, azimuth=30, elevation=20,
                      projection=projection)


def _analytic_depth(camera):
    """Ray parameter of the sphere |p| = R per pixel (NaN where the ray misses), and cos(ray, normal)."""
    o, d = camera.rays()
    b = np.sum(o * d, axis=-1)
    disc = b * b - (np.sum(o * o, axis=-1) - R * R)
    t = -b - np.sqrt(np.where(disc >= 0, disc, np.nan))
    n = (o + t[..., None] * d) / R
    return t, np.abs(np.sum(n * d, axis=-1))


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
@pytest.mark.parametrize("jitter", [False, True])
def test_sphere_hit_lies_on_the_analytic_radius(hit_renderer, sphere, projection, jitter):
    cam = _camera(projection)
    frame = hit_renderer.render(sphere, cam, Classification(iso=R),
                                Sampling(compositing="iso", rate=1.0, jitter=jitter))
    img = frame.image
    hit = img[..., 3] > 0
    t_true, cos = _analytic_depth(cam)
    # The same pixels are covered, except where the trilinear sphere (slightly smaller) and
    # the analytic one differ: rays grazing the rim.
    assert np.all(hit[cos > 0.2] & np.isfinite(t_true[cos > 0.2]))
    assert not np.any(hit & ~np.isfinite(t_true))
    radius = np.linalg.norm(img[..., :3][hit], axis=-1)
    assert np.max(np.abs(radius - R)) <= 1e-3          # measured 2.8e-4 (0.017 voxels)
    # Depth along the ray (the slab's hit) where the ray meets the surface at >= 60 degrees
    # from tangent: measured 3e-4.
    o, d = cam.rays()
    depth = np.sum((img[..., :3] - o) * d, axis=-1)
    steep = hit & (cos > 0.5)
    assert np.max(np.abs(depth[steep] - t_true[steep])) <= 1e-3


def test_sphere_hit_matches_the_trilinear_crossing(hit_renderer, sphere):
    """The slab's hit against the exact crossing of the same trilinear field (the reference)."""
    cam = _camera()
    frame = hit_renderer.render(sphere, cam, Classification(iso=R), Sampling(compositing="iso"))
    _, info = reference_iso(sphere, cam, R)
    ref = info["hit_points"]
    hit = frame.image[..., 3] > 0
    assert np.array_equal(hit, np.isfinite(ref[..., 0]))
    r_gpu = np.linalg.norm(frame.image[..., :3][hit], axis=-1)
    r_ref = np.linalg.norm(ref[hit], axis=-1)
    assert np.max(np.abs(r_ref - R)) <= 2.5e-4         # trilinear reconstruction of |p|
    assert np.max(np.abs(r_gpu - r_ref)) <= 2.5e-4     # the slab's linearisation (measured 1.5e-4)


def test_node_split_hits_the_trilinear_crossing_at_any_rate(hit_renderer, sphere):
    """split="nodes": pieces between node planes, where the trilinear field is smooth."""
    cam = _camera()
    _, info = reference_iso(sphere, cam, R)
    ref = info["hit_points"]
    err = {}
    for split in ("none", "nodes"):
        img = hit_renderer.render(sphere, cam, Classification(iso=R),
                                  Sampling(compositing="iso", rate=0.5, split=split)).image
        hit = img[..., 3] > 0
        assert np.array_equal(hit, np.isfinite(ref[..., 0]))
        err[split] = np.max(np.abs(np.linalg.norm(img[..., :3][hit], axis=-1) -
                                   np.linalg.norm(ref[hit], axis=-1)))
    assert err["nodes"] <= 1e-4 and err["none"] >= 3 * err["nodes"], err   # measured 7.5e-5, 5.0e-4


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_shaded_sphere_against_reference(renderer, sphere, projection):
    cam = _camera(projection)
    frame = renderer.render(sphere, cam, Classification(iso=R), Sampling(compositing="iso"))
    ref, info = reference_iso(sphere, cam, R)
    _, cos = _analytic_depth(cam)
    diff = np.abs(frame.image - ref)
    inner = np.nan_to_num(cos) > 0.3          # the rim: a hit moves far along a grazing ray
    assert np.max(diff[inner]) <= 2e-3
    assert np.mean(diff) <= 1e-4
    assert frame.info.iso == (R,) and frame.info.compositing == "iso"
    assert frame.info.lighting.diffuse == Lighting().diffuse    # shaded by default


def test_two_semitransparent_surfaces_composite_in_depth_order(renderer, sphere):
    """The centre ray meets outer, inner, inner, outer: C = a_o c_o + ... in that order."""
    red, blue = (1.0, 0.0, 0.0), (0.0, 0.0, 1.0)
    cam = Camera.fit((1.0, 1.0, 1.0), width=33, height=33)
    iso = Isosurfaces(values=[0.35, 0.2], colors=[blue, red], opacities=[0.5, 0.4])
    img = renderer.render(sphere, cam, Classification(iso=iso, lighting=FLAT),
                          Sampling(compositing="iso")).image
    t, a_o, a_i = 1.0, 0.5, 0.4
    expect = np.zeros(4)
    for colour, a in ((blue, a_o), (red, a_i), (red, a_i), (blue, a_o)):
        expect[:3] += t * a * np.array(colour)
        t *= 1 - a
    expect[3] = 1 - t
    np.testing.assert_allclose(img[16, 16], expect, atol=1e-5)
    # Between the two radii only the outer surface (twice) is met.
    ring = img[16, 16 + 9]          # 9 pixels of 1.05/33 = 0.286 from the centre
    np.testing.assert_allclose(ring, [0, 0, 0.5 + 0.5 * 0.5, 0.75], atol=1e-5)
    ref, _ = reference_iso(sphere, cam, iso, lighting=FLAT)
    assert np.mean(np.abs(img - ref)) <= 2e-3


def test_clip_plane_opens_the_sphere(renderer, hit_renderer, sphere):
    """Keep z <= 0.05: rays enter the clipped region inside the sphere and hit its far side."""
    cam = _camera()
    clip = Clipping(planes=[(0.0, 0.0, -1.0, -0.05)])
    sampling = Sampling(compositing="iso", clipping=clip)
    points = hit_renderer.render(sphere, cam, Classification(iso=R), sampling).image
    hit = points[..., 3] > 0
    assert hit.sum() > 100
    assert np.all(points[..., 2][hit] <= 0.05 + 1e-4)
    assert np.max(np.abs(np.linalg.norm(points[..., :3][hit], axis=-1) - R)) <= 1e-3
    _, info = reference_iso(sphere, cam, R, clipping=clip)
    assert np.mean(hit == np.isfinite(info["hit_points"][..., 0])) >= 0.995
    img = renderer.render(sphere, cam, Classification(iso=R), sampling).image
    ref, _ = reference_iso(sphere, cam, R, clipping=clip)
    assert np.mean(np.abs(img - ref)) <= 1e-3


@pytest.mark.parametrize("jitter", [False, True])
def test_bricks_draw_the_same_surfaces_and_skip_bricks_without_one(renderer, sphere, jitter):
    """Bricks whose range (apron included) holds no iso value are skipped: the same image."""
    cam = _camera()
    cls = Classification(iso=Isosurfaces(values=[0.2, 0.35], opacities=0.5))
    # One slab per fragment: 8-cell bricks' apron grows with packing, and fewer are skipped.
    whole = renderer.render(sphere, cam, cls, Sampling(compositing="iso", jitter=jitter,
                                                       slabs_per_fragment=1)).image
    for skip in (True, False):
        bricked = renderer.render(sphere, cam, cls, Sampling(compositing="iso", bricks=8, slabs_per_fragment=1,
                                                             skip_empty=skip, jitter=jitter))
        np.testing.assert_allclose(bricked.image, whole, atol=1e-5)
        info = bricked.info.bricks
        assert info.skipped == 0 if not skip else info.skipped >= info.total // 4, info
    assert info.total == 8 ** 3 and "iso" in renderer.render(
        sphere, cam, cls, Sampling(compositing="iso", bricks=8)).info.bricks.skip_rule


def test_keyword_render_and_raw_units(sphere):
    """Iso values are data units: a uint8 volume's raw 0..255, whatever the texture holds."""
    data = np.round(np.asarray(sphere.data) * 255 / float(np.max(sphere.data))).astype(np.uint8)
    vol = Volume(data, spacing=sphere.spacing)
    value = R * 255 / float(np.max(sphere.data))
    cam = _camera(size=32)
    img = render(vol, cam, None, compositing="iso", iso=value).image
    ref, _ = reference_iso(vol, cam, value)
    assert np.mean(np.abs(img - ref)) <= 2e-3
    as_float = render(sphere, cam, None, compositing="iso", iso=R).image
    assert abs(np.mean(img[..., 3]) - np.mean(as_float[..., 3])) <= 0.01
    assert np.mean(img[..., 3]) > 0.1


def test_isosurfaces_validation():
    assert Isosurfaces(values=0.5).colors == (Isosurfaces(values=[0.5]).colors[0],)
    assert Isosurfaces(values=[1, 2], opacities=0.3).opacities == (0.3, 0.3)
    assert Isosurfaces(values=[1, 2], colors=[(1, 0, 0)]).colors == ((1.0, 0.0, 0.0),) * 2
    bad = [dict(values=[]), dict(values=[np.nan]), dict(values=list(range(9))), dict(values=[1, 1]),
           dict(values=[1, 2, 3], colors=[(1, 0, 0)] * 2), dict(values=1, colors=[(2, 0, 0)]),
           dict(values=1, opacities=1.5), dict(values=[1, 2], opacities=[1, 1, 1]),
           dict(values="skin")]
    for kw in bad:
        with pytest.raises(InputError, match="iso"):
            Isosurfaces(**kw)


def test_iso_frame_errors(renderer, sphere):
    cam = _camera(size=16)
    cases = [(Classification(iso=2.0), Sampling(compositing="iso"), "outside"),
             (Classification(), Sampling(compositing="iso"), "needs iso values"),
             (Classification(iso=R), Sampling(compositing="iso", slicing="2d"), "slicing='3d'"),
             (Classification(iso=R), Sampling(compositing="mip"), "only with compositing='iso'"),
             (Classification(iso=R, scalar_range=(0.0, 0.2)), Sampling(compositing="iso"), "outside")]
    for cls, sampling, message in cases:
        with pytest.raises(InputError, match=message):
            renderer.render(sphere, cam, cls, sampling)
    with pytest.raises(InputError, match="termination"):
        Sampling(compositing="iso", termination=True)


def test_viewer_state_picks_iso_and_moves_the_value(renderer, sphere):
    """Keys i , . (and the panel's slider through set_iso_value) drive real iso frames."""
    from slicer.app.viewer import ISO_STEP, ViewState
    cam = _camera(size=32)
    lo, hi = sphere.data_range
    st = ViewState(sphere.extent, cam, Sampling(slicing="2d", compositing="mip"), Classification(),
                   data_range=lambda: sphere.data_range)
    assert st.key("i") and st.sampling.compositing == "iso" and st.sampling.slicing == "3d"
    cls, sampling = st.frame_options()
    assert cls.iso.values == (pytest.approx(0.5 * (lo + hi)),)
    first = renderer.render(sphere, cam, cls, sampling)
    assert st.key(".") and st.iso.values[0] == pytest.approx(0.5 * (lo + hi) + ISO_STEP * (hi - lo))
    assert st.set_iso_value(R)
    frame = renderer.render(sphere, cam, *st.frame_options())
    ref, _ = reference_iso(sphere, cam, R)
    assert np.mean(np.abs(frame.image - ref)) <= 1e-3
    assert np.mean(frame.image[..., 3]) != pytest.approx(np.mean(first.image[..., 3]))
    assert "iso 0.3" in st.describe()
    assert not st.set_iso_value(R)                  # unchanged: nothing to redraw
    st.set_iso_value(hi + 5.0)                      # clamped to the range
    assert st.iso.values == (hi,) and not st.key(".")
    assert st.key("i") and st.sampling.compositing == "mip"
    assert st.frame_options()[0].iso is None        # other modes draw no surfaces
    assert st.key("c") and st.sampling.compositing == "minip"


# -- the CLI ----------------------------------------------------------------------------------
@pytest.fixture
def sphere_file(tmp_path, sphere):
    path = tmp_path / "sphere.npy"
    np.save(path, np.asarray(sphere.data))
    return path


def _cli(argv, capsys):
    from slicer.app.cli import main
    code = main([str(a) for a in argv])
    return code, capsys.readouterr().err


def test_cli_iso_equals_the_api(sphere_file, tmp_path, capsys, sphere):
    from PIL import Image
    from slicer.io.image import to_display
    out = tmp_path / "iso.png"
    code, err = _cli(["render", sphere_file, "-o", out, "--size", 32, 32, "--compositing", "iso",
                      "--iso", 0.35, "--iso", 0.2, "--iso-color", "0,0,1", "--iso-color", "1,0,0",
                      "--iso-opacity", 0.5, "--spacing", *(1 / (N - 1),) * 3], capsys)
    assert code == 0, err
    assert "iso surfaces at 0.35, 0.2 (data units)" in err and "Blinn-Phong" in err
    cam = Camera.fit(sphere.extent, width=32, height=32)
    iso = Isosurfaces(values=[0.35, 0.2], colors=[(0, 0, 1), (1, 0, 0)], opacities=0.5)
    api = render(sphere, cam, None, compositing="iso", iso=iso).image
    with Image.open(out) as im:
        px = np.asarray(im).astype(int)
    assert np.max(np.abs(px - to_display(api).astype(int))) <= 1


@pytest.mark.parametrize("extra,needle", [
    (["--iso", "0.3"], "only with --compositing iso"),
    (["--compositing", "iso"], "needs at least one --iso"),
    (["--compositing", "iso", "--iso", "7"], "outside the data range"),
    (["--compositing", "iso", "--iso", "0.3", "--iso-opacity", "0.5", "--iso-opacity", "1",
      "--iso-opacity", "1"], "iso opacities"),
    (["--compositing", "iso", "--iso", "0.3", "--slicing", "2d"], "slicing='3d'"),
])
def test_cli_iso_errors_exit_2_without_a_file(sphere_file, tmp_path, capsys, extra, needle):
    out = tmp_path / "x.png"
    code, err = _cli(["render", sphere_file, "-o", out, "--size", 8, 8, *extra], capsys)
    assert code == 2 and needle in err and len(err.strip().splitlines()) == 1, err
    assert not out.exists()


def test_cli_help_explains_iso_units(capsys):
    from slicer.app.cli import main
    with pytest.raises(SystemExit):
        main(["render", "--help"])
    text = " ".join(capsys.readouterr().out.split())
    assert "--iso V" in text and "iso value in the data's units" in text
    assert "iso: shaded surfaces at the --iso values" in text


def test_eye_inside_the_sphere_sees_its_wall_at_distance_r(hit_renderer, sphere):
    """Drawing starts at the near plane: from (near) the centre every ray meets the wall at R."""
    cam = Camera(width=24, height=24, azimuth=30, elevation=20, distance=0.01,
                 projection="perspective", fov=60.0)
    points = hit_renderer.render(sphere, cam, Classification(iso=R), Sampling(compositing="iso")).image
    assert np.all(points[..., 3] > 0)
    assert np.max(np.abs(np.linalg.norm(points[..., :3], axis=-1) - R)) <= 1e-3


def test_viewer_window_iso_keys_match_the_offscreen_render(display, tmp_path):
    """``slicer view`` under Xvfb: i (iso, middle of the range), . (up 1 %), screenshot."""
    import os
    import subprocess
    import sys

    from PIL import Image
    from slicer.app.demo import demo_scene
    from slicer.io.image import to_display
    shot = tmp_path / "shot.png"
    done = subprocess.run(
        [sys.executable, "-m", "slicer", "view", "--demo", "--no-panels", "--size", "64", "64",
         "--frames", "4", "--script", "key i; key .", "--screenshot", str(shot)],
        env=dict(os.environ, DISPLAY=display), capture_output=True, text=True, timeout=180)
    assert done.returncode == 0, done.stderr
    volume, _ = demo_scene()
    lo, hi = volume.data_range
    value = 0.5 * (lo + hi) + 0.01 * (hi - lo)
    assert f"3d iso, rate 1, 4 slabs/fragment, iso {value:.6g}" in done.stdout
    cam = Camera.fit(volume.extent, width=64, height=64, framing="sphere")
    rgba = render(volume, cam, None, compositing="iso", iso=value).image
    with Image.open(shot) as im:
        got = np.asarray(im.convert("RGB")).astype(int)
    assert np.abs(got - to_display(rgba).astype(int)).max() <= 1
    assert np.mean(rgba[..., 3]) > 0.2


def test_two_hits_in_one_slab_are_ordered_by_position(renderer, sphere):
    """Values 0.3 voxels apart share slabs: entering, blue (outer) is in front; leaving, red."""
    blue, red = (0.0, 0.0, 1.0), (1.0, 0.0, 0.0)
    iso = Isosurfaces(values=[0.305, 0.3], colors=[blue, red], opacities=0.6)
    cam = _camera(size=32)
    cls = Classification(iso=iso, lighting=FLAT)
    img = renderer.render(sphere, cam, cls, Sampling(compositing="iso")).image
    ref, _ = reference_iso(sphere, cam, iso, lighting=FLAT)
    _, cos = _analytic_depth(cam)
    inner = np.nan_to_num(cos) > 0.3
    # Centre rays: blue, red, red, blue, so blue 0.6 + 0.4^3 * 0.6 = 0.638, red 0.4 * 0.6 * 1.4.
    assert np.max(np.abs(img - ref)[inner]) <= 2e-3
    np.testing.assert_allclose(img[16, 16, :3], [0.24 * 1.4, 0.0, 0.6 + 0.064 * 0.6], atol=1e-3)
    swapped = renderer.render(sphere, cam, Classification(iso=Isosurfaces(
        values=[0.305, 0.3], colors=[red, blue], opacities=0.6), lighting=FLAT),
        Sampling(compositing="iso")).image
    np.testing.assert_allclose(swapped[16, 16, :3], img[16, 16, 2::-1], atol=1e-3)


def test_oriented_volume_hits_agree_with_the_reference_in_the_world(hit_renderer):
    """The CT phantom (LPS, oriented): GL hit points (box frame, mapped to the world) and the
    reference's world hit points, in mm."""
    from slicer.io.synthetic import ct_head
    vol = ct_head(shape=(48, 48, 24), noise=0.0)
    cam = Camera.fit(vol, view="left", width=32, height=32, elevation=20)
    img = hit_renderer.render(vol, cam, Classification(iso=-300.0), Sampling(compositing="iso")).image
    _, info = reference_iso(vol, cam, -300.0)
    hit = img[..., 3] > 0
    ref_hit = np.isfinite(info["hit_distance"])
    assert hit.mean() > 0.3 and np.mean(hit == ref_hit) >= 0.99
    m = vol.box_to_world
    world = img[..., :3].astype(np.float64) @ m[:3, :3].T + m[:3, 3]
    both = hit & ref_hit
    gap = np.linalg.norm(world[both] - info["hit_points"][both], axis=-1)
    assert np.median(gap) <= 0.05 * min(vol.spacing)


def test_a_field_linear_in_world_space_is_hit_exactly(hit_renderer):
    """f = a . p is trilinear-exact and linear along every ray: the reference's bisection lands
    on the plane a . p = v to round-off, and the slab's interpolation is exact up to float32."""
    a = np.array([0.3, -0.5, 0.8])
    n = 17
    ax = np.linspace(-0.5, 0.5, n)
    z, y, x = np.meshgrid(ax, ax, ax, indexing="ij")
    vol = Volume((a[0] * x + a[1] * y + a[2] * z).astype(np.float64).astype(np.float32),
                 spacing=(1 / (n - 1),) * 3)
    cam = _camera(size=24)
    value = 0.1
    _, info = reference_iso(vol, cam, value, lighting=FLAT)
    ref = info["hit_points"]
    hit = np.isfinite(ref[..., 0])
    assert hit.mean() > 0.3
    assert np.max(np.abs(ref[hit] @ a - value)) <= 1e-7          # measured 3.9e-9 (float32 nodes)
    img = hit_renderer.render(vol, cam, Classification(iso=value), Sampling(compositing="iso")).image
    got = img[..., 3] > 0
    assert np.mean(got == hit) >= 0.99
    assert np.max(np.abs(img[..., :3][got].astype(np.float64) @ a - value)) <= 2e-6   # measured 6.6e-8


def test_bricks_with_a_clip_plane_draw_the_same_surfaces(renderer, sphere):
    cam = _camera()
    clip = Clipping(planes=[(0.0, 0.0, -1.0, -0.05)])
    cls = Classification(iso=Isosurfaces(values=[0.2, 0.35], opacities=0.5))
    whole = renderer.render(sphere, cam, cls, Sampling(compositing="iso", clipping=clip)).image
    bricked = renderer.render(sphere, cam, cls, Sampling(compositing="iso", clipping=clip, bricks=8))
    np.testing.assert_allclose(bricked.image, whole, atol=1e-5)
    assert bricked.info.bricks.skipped > 0 and np.mean(whole[..., 3]) > 0.1
