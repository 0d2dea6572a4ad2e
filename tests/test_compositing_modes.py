"""A compositing mode is one registry row and one GLSL function (slicer.model.compositing).

The toy mode "mean" (the average normalised scalar along each ray inside the volume,
``∫ t ds / chord``) is added with one :class:`Mode` row and one fragment ``main()``: it
reuses the X-ray path's sums (each segment adds its trapezoid integral of ``t`` and its
length, the cap marks coverage; the "mean" finish divides), draws through the real
Renderer, and is compared with float64 computations of the same mean.  The registry also
drives the option checks, the CLI's and the viewer's choices.
"""
import numpy as np
import pytest
from scipy.ndimage import map_coordinates

from preint.errors import InputError
from slicer.app.cli import build_parser, main
from slicer.app.viewer import BLIT_MODES, COMPOSITING_CYCLE, ViewState
from slicer.engine.renderer import render
from slicer.io.synthetic import ramp_volume
from slicer.model.camera import Camera
from slicer.model.compositing import MODES, OVER_BLEND, Mode, register_mode, unregister_mode
from slicer.model.lighting import Lighting
from slicer.model.options import CLASSIFYING, COMPOSITING, Classification, Sampling, check_compatible
from slicer.model.volume import Volume
from slicer.planning.blocks import COMPOSITE_MODES, composite

BUILT_IN = ("over", "under", "mip", "minip", "xray", "iso")

#: The mode's one GLSL function: the fragment main() of shaders/slab.glsl for MODE_MEAN.
MEAN_MAIN = """
void main() {
    vec3 p = v_world;
#if defined PERSPECTIVE
    vec3 r = normalize(p - u_eye);
#else
    vec3 r = u_view_dir;
#endif
#if !defined CAP
    float k = floor((dot(p, u_normal) - u_d0) / u_delta + 0.5);
    f_index = vec4(vec3(u_index_sign * k), 1.0);
#if defined SLICING_3D
    p = plane_point(k, r);
#endif
#endif
    Segment seg = segment_cut(p, r);
    float t_front = value_at(seg.p);
    float t_back = value_at(seg.p + seg.len * r);
#if defined CAP
    float covered = 1.0;       // one cap fragment per covered pixel
#else
    float covered = 0.0;
#endif
    // Added up by "over" blending with alpha 0: (sum of t ds, sum of ds, covered).
    f_color = vec4(0.5 * (t_front + t_back) * seg.len, seg.len, covered, 0.0);
}
"""

#: The mode's one row.
MEAN = Mode("mean", "mean intensity along the ray", classifies=False, define="MODE_MEAN",
            blend=(OVER_BLEND, OVER_BLEND), finish="mean", bricks=False, pack=False,
            fragment_main=MEAN_MAIN)


@pytest.fixture
def mean_mode():
    """The "mean" mode registered for one test, removed after it (other tests see the built-ins)."""
    register_mode(MEAN)
    try:
        yield MEAN
    finally:
        unregister_mode("mean")


def chords(camera, box_min, box_max):
    """float64 ``(origins, directions, entry, exit)`` of every pixel's ray in the box (0, 0: a miss)."""
    o, d = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        a, b = (box_min - o) / d, (box_max - o) / d
    near = np.maximum(np.nanmax(np.minimum(a, b), axis=-1), 0.0)
    far = np.nanmin(np.maximum(a, b), axis=-1)
    hit = far > near
    return o, d, np.where(hit, near, 0.0), np.where(hit, far, 0.0)


def interior(inside):
    """Pixels whose 8 neighbours are inside too (a silhouette pixel may be drawn either way)."""
    pad = np.pad(inside, 1, constant_values=False)
    h, w = inside.shape
    return np.logical_and.reduce([pad[dy:dy + h, dx:dx + w] for dy in range(3) for dx in range(3)])


def reference_mean(volume, camera, lo, hi, samples=2049):
    """The mean of ``t`` along each pixel ray in the box: composite Simpson of the trilinear scalar."""
    o, d, s0, s1 = chords(camera, volume.box_min, volume.box_max)
    u = np.linspace(0.0, 1.0, samples)
    s = s0[..., None] + (s1 - s0)[..., None] * u                       # (H, W, M)
    points = o[..., None, :] + s[..., None] * d[..., None, :]
    index = (points - volume.box_min) / volume.spacing                  # x, y, z voxel coordinates
    index = np.clip(index, 0.0, np.asarray(volume.shape_xyz) - 1.0)
    values = map_coordinates(volume.data.astype(np.float64), index[..., ::-1].reshape(-1, 3).T,
                             order=1).reshape(s.shape)
    t = np.clip((values - lo) / (hi - lo), 0.0, 1.0)
    weights = np.ones(samples)
    weights[1:-1:2], weights[2:-1:2] = 4.0, 2.0
    return (t @ weights) / weights.sum(), (s1 - s0) > 0


# -- rendering the toy mode --------------------------------------------------------------------

@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_mean_of_a_ramp_is_the_average_of_its_ends(ctx, renderer, mean_mode, projection):
    # Along any ray the ramp's t is linear, so its mean is the average of the entry and exit
    # values: exact but for float32 geometry (the X-ray test's 1e-4).
    vol = ramp_volume((9, 11, 13), axis="z", spacing=(1.0, 0.8, 0.6))
    cam = Camera.fit(vol.extent, width=24, height=24, azimuth=35.0, elevation=30.0, projection=projection)
    o, d, s0, s1 = chords(cam, vol.box_min, vol.box_max)
    inside = interior((s1 - s0) > 0)
    t0, t1 = ((o[..., 2] + s * d[..., 2] - vol.box_min[2]) / vol.extent[2] for s in (s0, s1))
    for slicing in ("3d", "2d"):
        frame = render(vol, cam, None, compositing="mean", slicing=slicing, slices=9, renderer=renderer)
        img = frame.image
        err = np.abs(img[..., 0] - 0.5 * (t0 + t1))[inside]
        assert err.max() < 1e-4, (slicing, err.max())
        assert np.all(img[..., 3][inside] == 1)
        np.testing.assert_array_equal(img[..., 0], img[..., 2])
        assert frame.info.compositing == "mean" and frame.info.method is None
        assert frame.info.slabs_per_fragment == 1           # its row: no packing, "auto" is 1
    assert any("MODE_MEAN" in defines for defines in renderer.programs)


def test_mean_along_z_with_planes_on_the_data_slices_is_exact(ctx, renderer, mean_mode):
    # Viewed along z with pixel centres on the nodes and the 2D stack's planes on the data
    # slices, every segment is one cell along z, where the scalar is linear: the trapezoid
    # sums are the exact mean, sum over cells of (v_k + v_k+1) / 2 / (nz - 1), to float32.
    nx, ny, nz = 11, 9, 7
    rng = np.random.default_rng(24)
    data = rng.random((nz, ny, nx))
    h = 0.25                                            # pixel = cell, in x and y
    vol = Volume(data.astype(np.float32), spacing=(h, h, 2 / (nz - 1)))
    cam = Camera(width=nx, height=ny, view_height=ny * h, distance=5.0)
    img = render(vol, cam, None, compositing="mean", slicing="2d", scalar_range=(0.0, 1.0),
                 renderer=renderer).image
    exact = (0.5 * (data[:-1] + data[1:])).sum(axis=0) / (nz - 1)       # float64
    want = exact[::-1]                                                  # row 0 is +y
    # Border pixel centres lie on the box's faces (either side of rasterisation): interior only.
    np.testing.assert_allclose(img[1:-1, 1:-1, 0], want[1:-1, 1:-1], atol=2e-6, rtol=0)


@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_mean_of_a_smooth_volume_matches_float64_quadrature(ctx, renderer, mean_mode, projection):
    # An oblique view of a smooth, non-linear volume: the frame's trapezoid slabs (spacing
    # min(spacing) / 4) against composite Simpson with 2049 samples per ray (float64, within
    # 1e-7 of 8193 samples).  The trapezoid's error on the trilinear scalar and float32 came to
    # 3.7e-5 on llvmpipe; 2e-4 is the bound asserted.
    n = 17
    z, y, x = np.meshgrid(*(np.linspace(-1, 1, n),) * 3, indexing="ij")
    data = 0.3 + 0.5 * np.exp(-2.0 * ((x - 0.2) ** 2 + y ** 2 + (z + 0.1) ** 2)) + 0.1 * x * z
    vol = Volume(data.astype(np.float32), spacing=(1.0, 0.9, 1.1))
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=25.0, elevation=35.0, projection=projection)
    lo, hi = float(data.min()), float(data.max())
    img = render(vol, cam, None, compositing="mean", rate=4.0, scalar_range=(lo, hi), renderer=renderer).image
    want, hit = reference_mean(vol, cam, lo, hi)
    inside = interior(hit)
    err = np.abs(img[..., 0] - want)[inside]
    assert err.max() < 2e-4, err.max()
    # The same sums as the X-ray path: the toy mode's image is xray's, unpacked.
    xray = render(vol, cam, None, compositing="xray", rate=4.0, scalar_range=(lo, hi),
                  slabs_per_fragment=1, renderer=renderer).image
    np.testing.assert_allclose(img, xray, atol=1e-6, rtol=0)


# -- what its row refuses ----------------------------------------------------------------------

def test_mean_is_refused_where_its_row_says_so(mean_mode):
    for options, what in [({"bricks": 16}, "bricks=16"), ({"streaming": True}, "streaming=True"),
                          ({"slabs_per_fragment": 4}, "slabs_per_fragment=4"),
                          ({"bricks": 16, "adaptive": 0.01}, "bricks=16")]:
        with pytest.raises(InputError, match=f"compositing='mean' does not combine with {what}"):
            Sampling(compositing="mean", **options)
    with pytest.raises(InputError, match="termination works with compositing 'over'/'under', not 'mean'"):
        Sampling(compositing="mean", termination=True)
    with pytest.raises(InputError, match="lighting works with compositing 'over'/'under', not 'mean'"):
        check_compatible(Classification(lighting=Lighting()), Sampling(compositing="mean"))
    with pytest.raises(InputError, match="iso= draws surfaces only with compositing='iso', not 'mean'"):
        check_compatible(Classification(iso=0.5), Sampling(compositing="mean"))
    with pytest.raises(InputError, match="compositing='mean' has no block compositing"):
        composite([np.zeros((2, 2, 4), np.float32)], "mean")
    assert "mean" not in COMPOSITE_MODES
    Sampling(compositing="mean", slabs_per_fragment=1, jitter=True)     # what it does support


def test_registering_checks_the_row(mean_mode):
    with pytest.raises(ValueError, match="registered already"):
        register_mode(MEAN)
    with pytest.raises(ValueError, match="MODE_XRAY of mode 'other' is xray's already"):
        register_mode(Mode("other", "-", False, "MODE_XRAY", (OVER_BLEND, OVER_BLEND)))
    with pytest.raises(ValueError, match="finish='grey' of mode 'other' is not known"):
        register_mode(Mode("other", "-", False, "MODE_OTHER", (OVER_BLEND, OVER_BLEND), finish="grey"))
    with pytest.raises(ValueError, match="needs a shader define"):
        register_mode(Mode("other", "-", False, None, (OVER_BLEND, OVER_BLEND)))
    with pytest.raises(ValueError, match="no compositing mode 'xray' was added by register_mode"):
        unregister_mode("xray")
    assert "other" not in MODES


# -- the registry drives the choices -----------------------------------------------------------

def _compositing_action():
    """The ``slicer render`` parser's --compositing option, as the CLI builds it."""
    sub = next(a for a in build_parser()._actions if a.dest == "command")
    return next(a for a in sub.choices["render"]._actions if "--compositing" in a.option_strings)


def test_the_registry_drives_the_cli_and_viewer_choices(mean_mode):
    assert tuple(COMPOSITING) == tuple(MODES) == BUILT_IN + ("mean",)
    assert tuple(CLASSIFYING) == ("over", "under")
    action = _compositing_action()
    assert tuple(action.choices) == tuple(MODES)
    assert "mean: mean intensity along the ray" in action.help
    assert tuple(COMPOSITING_CYCLE) == ("over", "under", "mip", "minip", "xray", "mean")
    assert BLIT_MODES["mean"] == BLIT_MODES["xray"] == 2              # the blit finishes it as xray
    state = ViewState((10.0, 10.0, 10.0), Camera.fit((10.0, 10.0, 10.0), width=16, height=16),
                      Sampling(compositing="xray"))
    state.key("c")
    assert state.sampling.compositing == "mean"
    state.key("c")
    assert state.sampling.compositing == "over"


def test_the_built_in_choices_without_the_toy_mode():
    assert tuple(COMPOSITING) == tuple(MODES) == BUILT_IN
    assert tuple(_compositing_action().choices) == BUILT_IN
    assert tuple(COMPOSITING_CYCLE) == ("over", "under", "mip", "minip", "xray")
    with pytest.raises(InputError, match="compositing='mean' is not known"):
        Sampling(compositing="mean")


def test_the_cli_renders_the_toy_mode(ctx, mean_mode, tmp_path, capsys):
    path = tmp_path / "ramp.npy"
    np.save(path, ramp_volume((8, 8, 8), axis="z").data)
    out = tmp_path / "mean.png"
    assert main(["render", str(path), "--compositing", "mean", "-o", str(out), "--size", "24", "24"]) == 0
    assert out.is_file()
    assert "mean of the normalised scalar (no TF)" in capsys.readouterr().err      # the report
    assert main(["render", str(path), "--compositing", "mean", "--bricks", "8", "-o",
                 str(tmp_path / "bricked.png")]) == 2
    assert "compositing='mean' does not combine with bricks=8" in capsys.readouterr().err
