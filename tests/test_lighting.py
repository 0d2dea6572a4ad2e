"""Local illumination, the back-weighted table and the density model, against float64 references.

References: a plain-loop central-difference gradient, a per-entry Gauss-Legendre
quadrature of the back-weighted integral (``_back_entry``), closed forms for
constant TFs and volumes, the shading identity of a planar ramp (constant
normal: shaded = f * unshaded + s * alpha) and the CPU reference renderer.
"""
import math

import numpy as np
import pytest

from preint.errors import InputError
from preint.lighting import bake_back_weighted
from preint.table import bake_arrays
from preint.transfer import TransferFunction
from slicer.model.camera import Camera
from slicer.numeric.gradients import node_gradients
from slicer.model.lighting import Lighting, density_tf, parse_light
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render
from slicer.io.synthetic import constant_volume, ramp_volume
from slicer.model.volume import Volume

N = 64


@pytest.fixture(scope="module")
def renderer(gl_session):
    with Renderer(ctx=gl_session) as r:
        yield r


def _tf(scale=1.0):
    return TransferFunction([0.0, 0.3, 0.65, 1.0],
                            [[0.9, 0.2, 0.1], [0.1, 0.8, 0.3], [0.2, 0.3, 1.0], [1.0, 1.0, 0.2]],
                            np.array([0.05, 0.35, 0.1, 0.25]) * scale)


# -- gradients --------------------------------------------------------------------------
def _gradient_loops(data, spacing):
    """Central differences written out node by node (one-sided at the borders)."""
    nz, ny, nx = data.shape
    out = np.zeros(data.shape + (3,))
    d = data.astype(np.float64)
    for z in range(nz):
        for y in range(ny):
            for x in range(nx):
                for a, (idx, n) in enumerate(((x, nx), (y, ny), (z, nz))):
                    lo, hi = max(idx - 1, 0), min(idx + 1, n - 1)
                    if a == 0:
                        v_lo, v_hi = d[z, y, lo], d[z, y, hi]
                    elif a == 1:
                        v_lo, v_hi = d[z, lo, x], d[z, hi, x]
                    else:
                        v_lo, v_hi = d[lo, y, x], d[hi, y, x]
                    out[z, y, x, a] = (v_hi - v_lo) / ((hi - lo) * spacing[a])
    return out


def test_node_gradients_match_loops_and_linear_fields():
    rng = np.random.default_rng(3)
    data = rng.random((4, 5, 6)).astype(np.float32)
    spacing = (0.5, 1.25, 2.0)
    np.testing.assert_allclose(node_gradients(data, spacing), _gradient_loops(data, spacing),
                               rtol=1e-5, atol=1e-5)
    # A linear field has the exact constant gradient everywhere, borders included.
    z, y, x = np.meshgrid(*(np.arange(n) * s for n, s in zip((4, 5, 6), spacing[::-1])),
                          indexing="ij")
    lin = (2.0 * x - 3.0 * y + 0.5 * z).astype(np.float32)
    g = node_gradients(lin, spacing)
    np.testing.assert_allclose(g.reshape(-1, 3), np.tile([2.0, -3.0, 0.5], (lin.size, 1)),
                               rtol=0, atol=2e-5)


def _sphere(n=24):
    """``s = 1 - |p| / R`` on the nodes of a cube (analytic normals: radial)."""
    c = np.linspace(-1.0, 1.0, n)
    z, y, x = np.meshgrid(c, c, c, indexing="ij")
    r = np.sqrt(x * x + y * y + z * z)
    data = np.clip(1.0 - r / 0.9, 0.0, 1.0).astype(np.float32)
    return Volume(data, spacing=(2.0 / (n - 1),) * 3, name="sphere"), (x, y, z, r)


def test_sphere_gradients_are_radial_on_cpu_and_in_the_gl_texture(renderer):
    vol, (x, y, z, r) = _sphere()
    g = node_gradients(vol.data, vol.spacing)
    inside = (r > 0.25) & (r < 0.75)
    radial = -np.stack([x, y, z], axis=-1)[inside] / r[inside][:, None]
    unit = g[inside] / np.linalg.norm(g[inside], axis=1)[:, None]
    # Central differences of a cone are radial up to O(h^2 / r^2): within 3 degrees here.
    assert np.degrees(np.arccos(np.clip(np.sum(unit * radial, axis=1), -1, 1))).max() < 3.0
    # The GL texture holds exactly these float32 values (x fastest, as data[z, y, x]).
    with renderer.ctx:  # outside render() the renderer's context is not made current for us
        tex = renderer.resources.gradient_texture(vol)
        texels = np.frombuffer(tex.read(), dtype=np.float32).reshape(g.shape)
    np.testing.assert_array_equal(texels, g)


@pytest.mark.parametrize("axis", [0, 1, 2])
def test_gradient_stacks_hold_the_node_gradients_in_stack_order(renderer, axis):
    """Layer ``l``, row ``r``, column ``c`` of the stack along ``axis`` is the node gradient there."""
    from slicer.planning.frameplan import STACK_AXES

    vol, _ = _sphere(9)
    vol = Volume(vol.data[:7, :8, :9].copy(), spacing=(0.5, 0.75, 1.0), name="box")
    g = node_gradients(vol.data, vol.spacing)                   # [z, y, x, 3]
    col, row = STACK_AXES[axis]
    shape = vol.shape_xyz
    with renderer.ctx:
        tex = renderer.resources.gradient_stack(vol, axis)
        texels = np.frombuffer(tex.read(), dtype=np.float32).reshape(shape[axis], shape[row], shape[col], 3)
    for layer in range(shape[axis]):
        for r in range(shape[row]):
            idx = [0, 0, 0]
            idx[axis], idx[row] = layer, r
            for c in range(shape[col]):
                idx[col] = c
                np.testing.assert_array_equal(texels[layer, r, c], g[idx[2], idx[1], idx[0]])


# -- back-weighted table ------------------------------------------------------------------
def _back_entry(colors, tau, i, j, d, nodes=48, panels=8):
    """(C, alpha, C_back, W_back) of entry (i, j, d) by Gauss-Legendre on each TF interval."""
    x_gl, w_gl = np.polynomial.legendre.leggauss(nodes)
    x_gl, w_gl = 0.5 * (x_gl + 1), 0.5 * w_gl
    m = max(abs(j - i), 1)
    step = 0.0 if i == j else (j - i) / m
    acc_c, acc_cb, acc_w = np.zeros(3), np.zeros(3), 0.0
    phi0 = 0.0                    # optical depth in front of the piece
    for q in range(m):
        xa, xb = i + q * step, i + (q + 1) * step
        ta, tb = np.interp([xa, xb], np.arange(len(tau)), tau)
        ca = np.array([np.interp(xa, np.arange(len(tau)), colors[:, k]) for k in range(3)])
        cb = np.array([np.interp(xb, np.arange(len(tau)), colors[:, k]) for k in range(3)])
        ell = d / m
        for p in range(panels):
            v = (p + x_gl) / panels                  # position within the piece
            w = w_gl / panels
            tau_v = ta + (tb - ta) * v
            phi = phi0 + ell * (ta * v + 0.5 * (tb - ta) * v * v)
            omega = (q + v) / m
            dens = ell * tau_v * np.exp(-phi) * w
            col = ca[None, :] + (cb - ca)[None, :] * v[:, None]
            acc_c += (dens[:, None] * col).sum(0)
            acc_cb += (dens[:, None] * col * omega[:, None]).sum(0)
            acc_w += (dens * omega).sum()
        phi0 += 0.5 * ell * (ta + tb)
    return acc_c, -math.expm1(-phi0), acc_cb, acc_w


def test_back_weighted_table_matches_quadrature_reference():
    colors, tau = _tf(scale=8.0).sample(9)
    lengths = np.array([0.2, 1.0, 3.0])
    back, main = bake_back_weighted(colors, tau, lengths=lengths, with_main=True)
    worst = 0.0
    for k, d in enumerate(lengths):
        for i in range(9):
            for j in range(9):
                c, a, cb, wb = _back_entry(colors, tau, i, j, d)
                worst = max(worst, np.abs(main[k, i, j] - np.r_[c, a]).max(),
                            np.abs(back[k, i, j] - np.r_[cb, wb]).max())
    assert worst < 1e-5
    # The plain table computed alongside is the one preint bakes; front + back = whole.
    np.testing.assert_allclose(main, bake_arrays(colors, tau, lengths=lengths, method="exact"),
                               rtol=0, atol=1e-6)
    assert np.all(back <= main + 1e-7) and np.all(back >= 0)


def test_back_weighted_constant_tf_closed_form():
    colors = np.tile([0.3, 0.6, 0.9], (4, 1))
    for tau in (1e-6, 0.7, 40.0):
        back = bake_back_weighted(colors, np.full(4, tau), lengths=[0.5, 2.0])
        for k, d in enumerate((0.5, 2.0)):
            x = tau * d
            wb = (-math.expm1(-x) - x * math.exp(-x)) / x     # ∫ x ω e^{-x ω} dω
            np.testing.assert_allclose(back[k, ..., 3], wb, rtol=1e-5, atol=1e-9)
            np.testing.assert_allclose(back[k, ..., :3], np.broadcast_to(wb * colors[0], (4, 4, 3)),
                                       rtol=1e-5, atol=1e-9)


# -- shading against identities and the reference ------------------------------------------
LIGHT = Lighting(ambient=0.25, diffuse=0.6, specular=0.5, shininess=8.0, light=("world", (1.0, 2.0, 3.0)))


@pytest.mark.parametrize("method", ["preint", "riemann"])
@pytest.mark.parametrize("slicing,axis", [("3d", "z"), ("2d", "z"), ("2d", "x")])
def test_ramp_constant_gradient_gives_constant_lighting(renderer, method, slicing, axis):
    """2D stacks along z: the ramp along z is across the layers, along x within them."""
    vol = ramp_volume((9, 10, 11), axis=axis, spacing=(1.0, 0.8, 1.2))
    cam = Camera.fit(vol.extent, width=40, height=36, azimuth=30, elevation=20)
    opts = dict(method=method, slicing=slicing, slices=40, table_size=N, renderer=renderer)
    plain = render(vol, cam, _tf(3.0), **opts).image
    lit = render(vol, cam, _tf(3.0), lighting=LIGHT, **opts).image
    if slicing == "2d":
        assert renderer.last_info.stack_axis == "z"
    # N = +axis everywhere; orthographic: V = -view_dir, so f and s are constants.
    e = np.eye(3)["xyz".index(axis)]
    lvec = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    h = lvec - cam.view_direction
    h /= np.linalg.norm(h)
    f = 0.25 + 0.6 * abs(lvec @ e)
    s = 0.5 * abs(h @ e) ** 8
    np.testing.assert_allclose(lit[..., 3], plain[..., 3], rtol=0, atol=1e-6)
    np.testing.assert_allclose(lit[..., :3], f * plain[..., :3] + s * plain[..., 3:], rtol=0, atol=2e-5)
    assert plain[..., 3].max() > 0.5


def test_reference_lighting_reduces_to_unshaded_and_to_the_ramp_identity():
    vol = ramp_volume((6, 6, 6), axis="z")
    cam = Camera.fit(vol.extent, width=10, height=10, azimuth=30, elevation=20)
    plain, _ = render_reference(vol, cam, _tf(3.0), table_size=N, tol=1e-5)
    flat, _ = render_reference(vol, cam, _tf(3.0), table_size=N, tol=1e-5,
                               lighting=Lighting(ambient=1.0, diffuse=0.0, specular=0.0))
    np.testing.assert_allclose(flat, plain, rtol=0, atol=1e-12)
    lit, _ = render_reference(vol, cam, _tf(3.0), table_size=N, tol=1e-5, lighting=LIGHT)
    serial, _ = render_reference(vol, cam, _tf(3.0), table_size=N, tol=1e-5, lighting=LIGHT,
                                 parallel=False)
    np.testing.assert_array_equal(serial, lit)
    lvec = np.array([1.0, 2.0, 3.0]) / math.sqrt(14.0)
    h = (lvec - cam.view_direction) / np.linalg.norm(lvec - cam.view_direction)
    f, s = 0.25 + 0.6 * lvec[2], 0.5 * h[2] ** 8
    np.testing.assert_allclose(lit[..., :3], f * plain[..., :3] + s * plain[..., 3:], rtol=0, atol=1e-10)


@pytest.fixture(scope="module")
def sphere_case():
    vol, _ = _sphere(20)
    tf = TransferFunction([0.0, 0.35, 0.5, 0.65, 1.0],
                          [[1, 1, 1], [0.9, 0.6, 0.3], [0.9, 0.6, 0.3], [0.3, 0.6, 0.9], [0.3, 0.6, 0.9]],
                          [0.0, 0.0, 6.0, 0.5, 0.5])
    cam = Camera.fit(vol.extent, width=32, height=32, azimuth=35, elevation=25)
    ref, info = render_reference(vol, cam, tf, table_size=N, tol=2e-4, lighting=LIGHT)
    assert info["converged"]
    return vol, tf, cam, ref


@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_sphere_shaded_against_reference(renderer, sphere_case, slicing):
    vol, tf, cam, ref = sphere_case
    errs = {}
    for method, slices in (("preint", 64), ("preint", 256), ("riemann", 64), ("riemann", 256)):
        img = render(vol, cam, tf, method=method, slicing=slicing, slices=slices, table_size=N,
                     lighting=LIGHT, renderer=renderer).image
        errs[method, slices] = np.abs(img - ref).max()
    # Pre-integration: lighting linear between slices (O(Δ²)); Riemann: O(Δ) classification.
    # Measured 3d: preint 2.7e-3 (64), 4.3e-4 (256); Riemann 7.8e-3 (64).
    # Measured 2d (gradient stacks): preint 2.4e-3 (64), 1.8e-4 (256); Riemann 4.2e-3 (64).
    assert errs["preint", 256] < 1e-3
    assert errs["preint", 64] < 8e-3
    assert errs["preint", 256] < errs["preint", 64]
    assert errs["riemann", 256] < errs["riemann", 64]
    assert errs["preint", 64] < errs["riemann", 64]
    # Jittered slabs still cover every ray once: the same accuracy at 256 slabs.
    img = render(vol, cam, tf, slicing=slicing, slices=256, table_size=N, lighting=LIGHT, jitter=True,
                 seed=7, renderer=renderer).image
    assert np.abs(img - ref).max() < 1e-3
    # Shading changes the image well beyond these errors.
    plain = render(vol, cam, tf, slicing=slicing, slices=256, table_size=N, renderer=renderer).image
    assert np.abs(plain - ref).max() > 20 * errs["preint", 256]


@pytest.mark.parametrize("slicing", ["3d", "2d"])
def test_sphere_shaded_perspective_against_reference(renderer, sphere_case, slicing):
    """Perspective: V = -ray direction per pixel, in both renderers."""
    vol, tf, _, _ = sphere_case
    cam = Camera.fit(vol.extent, width=24, height=24, azimuth=35, elevation=25,
                     projection="perspective", fov=40)
    ref, info = render_reference(vol, cam, tf, table_size=N, tol=2e-4, lighting=LIGHT)
    assert info["converged"]
    # Measured 3d: preint 4.2e-3 (64), 2.5e-4 (256); Riemann 3.7e-4 (256).
    # Measured 2d: preint 2.5e-3 (64), 1.4e-4 (256); Riemann 1.6e-4 (256).
    for method, slices, bound in (("preint", 64, 8e-3), ("preint", 256, 1e-3), ("riemann", 256, 1e-3)):
        img = render(vol, cam, tf, method=method, slicing=slicing, slices=slices, table_size=N,
                     lighting=LIGHT, renderer=renderer).image
        assert np.abs(img - ref).max() < bound, (method, slices)


def test_headlight_equals_the_world_light_along_the_view_axis(renderer, sphere_case):
    vol, tf, cam, _ = sphere_case
    back = cam.basis()[2]
    right = cam.basis()[0]
    opts = dict(slices=48, table_size=N)
    head = render(vol, cam, tf, lighting=Lighting(), **opts, renderer=renderer).image
    world = render(vol, cam, tf, lighting=Lighting(light=("world", tuple(back))), **opts, renderer=renderer).image
    view = render(vol, cam, tf, lighting=Lighting(light=("view", (2.0, 0.0, 0.0))), **opts, renderer=renderer).image
    world_r = render(vol, cam, tf, lighting=Lighting(light=("world", tuple(right))), **opts, renderer=renderer).image
    np.testing.assert_allclose(head, world, rtol=0, atol=1e-6)
    np.testing.assert_allclose(view, world_r, rtol=0, atol=1e-6)
    assert np.abs(head - view).max() > 0.05


@pytest.mark.parametrize("method", ["preint", "riemann"])
def test_unit_ambient_lighting_reproduces_unshaded(renderer, sphere_case, method):
    vol, tf, cam, _ = sphere_case
    plain = render(vol, cam, tf, method=method, slices=32, table_size=N, renderer=renderer).image
    flat = render(vol, cam, tf, method=method, slices=32, table_size=N,
                           lighting=Lighting(ambient=1.0, diffuse=0.0, specular=0.0), renderer=renderer).image
    np.testing.assert_allclose(flat, plain, rtol=0, atol=2e-6)


# -- density --------------------------------------------------------------------------------
def test_density_tf_scales_extinction_by_t():
    tf = _tf()
    colors, tau = tf.sample(N + 1)
    d_colors, d_tau = density_tf(tf, N + 1).sample(N + 1)
    np.testing.assert_array_equal(d_colors, colors)
    np.testing.assert_allclose(d_tau, tau * np.arange(N + 1) / N, rtol=1e-15, atol=0)


@pytest.mark.parametrize("method", ["preint", "riemann"])
def test_density_constant_volume_closed_form(renderer, method):
    tau, value = 0.9, 0.5
    vol = constant_volume((6, 7, 8), value)
    tf = TransferFunction([0.0, 1.0], [[0.8, 0.5, 0.2]] * 2, [tau, tau])
    cam = Camera.fit(vol.extent, width=16, height=16)           # along -z: chord = extent z
    img = render(vol, cam, tf, method=method, slices=20, table_size=N + 1, density=True, renderer=renderer).image
    alpha = 1.0 - math.exp(-tau * value * vol.extent[2])
    np.testing.assert_allclose(img[8, 8, 3], alpha, rtol=1e-5)
    np.testing.assert_allclose(img[8, 8, :3], np.array([0.8, 0.5, 0.2]) * alpha, rtol=1e-5)


# -- bad input ------------------------------------------------------------------------------
def test_bad_lighting_input(renderer):
    with pytest.raises(InputError, match="shininess"):
        Lighting(shininess=0.5)
    with pytest.raises(InputError, match="light"):
        Lighting(light=("world", (0, 0, 0)))
    with pytest.raises(InputError, match="--light"):
        parse_light("sun")
    assert parse_light("view:1,0,0") == ("view", (1.0, 0.0, 0.0))
    vol = constant_volume((4, 4, 4), 0.5)
    cam = Camera.fit(vol.extent, width=8, height=8)
    with pytest.raises(InputError, match="compositing"):
        render(vol, cam, None, compositing="mip", lighting=Lighting(), renderer=renderer).image
    budget = renderer.memory_budget_bytes
    try:
        renderer.memory_budget_bytes = 12 * 64 - 1          # one byte short of the 4x4x4 gradients
        with pytest.raises(InputError, match="gradient texture"):
            render(constant_volume((4, 4, 4), 0.25), cam, _tf(), lighting=Lighting(), renderer=renderer,
                   streaming=False).image
        # 2D stacks: each gradient stack is counted in the budget like the 3D gradient texture.
        with pytest.raises(InputError, match="gradient stack along z"):
            render(constant_volume((4, 4, 4), 0.75), cam, _tf(), slicing="2d", lighting=Lighting(),
                   renderer=renderer).image
        renderer.memory_budget_bytes = 12 * 64
        render(constant_volume((4, 4, 4), 0.75), cam, _tf(), slicing="2d", lighting=Lighting(),
               renderer=renderer)
    finally:
        renderer.memory_budget_bytes = budget


# -- command line ---------------------------------------------------------------------------
def _cli_scene(tmp_path):
    vol = ramp_volume((9, 10, 11), axis="z", spacing=(1.0, 0.8, 1.2))
    np.save(tmp_path / "ramp.npy", vol.data)
    return vol


def test_cli_shading_options_match_the_api(tmp_path, renderer):
    import json
    import subprocess
    import sys

    vol = _cli_scene(tmp_path)
    tf = _tf(3.0)
    tf_path = tmp_path / "tf.json"
    tf_path.write_text(json.dumps({
        "format": "preint-tf", "version": 1, "domain": [0, 1],
        "points": [{"s": float(s), "color": list(map(float, c)), "extinction": float(e)}
                   for s, c, e in zip(tf.scalars, tf.colors, tf.extinction)]}))
    cam = Camera.fit(vol.extent, width=24, height=20, azimuth=30, elevation=20)
    api = render(vol, cam, tf, slices=20, table_size=N, lighting=LIGHT, jitter=True, seed=4,
                          density=True, renderer=renderer).image
    out = tmp_path / "lit.npy"
    # A separate process: the CLI makes and releases its own GL context.
    proc = subprocess.run(
        [sys.executable, "-m", "slicer", "render", str(tmp_path / "ramp.npy"), "--spacing", "1", "0.8",
         "1.2", "--tf", str(tf_path), "-o", str(out), "--size", "24", "20", "--azimuth", "30",
         "--elevation", "20", "--slices", "20", "--table-size", str(N), "--shading", "--ambient", "0.25",
         "--diffuse", "0.6", "--specular", "0.5", "--shininess", "8", "--light", "world:1,2,3",
         "--jitter", "--seed", "4", "--density"], capture_output=True, text=True, timeout=120)
    err = proc.stderr
    assert proc.returncode == 0, err
    assert "Blinn-Phong" in err and "jitter seed 4" in err and "density" in err
    np.testing.assert_allclose(np.load(out), api, rtol=0, atol=1e-6)


@pytest.mark.parametrize("bad,word", [(["--light", "sun"], "--light"), (["--ambient", "-1"], "ambient"),
                                      (["--shading", "--compositing", "mip"], "compositing")])
def test_cli_bad_shading_options_exit_2(tmp_path, capsys, bad, word):
    from slicer.app.cli import main

    _cli_scene(tmp_path)
    out = tmp_path / "x.npy"
    try:
        code = main(["render", str(tmp_path / "ramp.npy"), "--tf", "grey", "-o", str(out),
                     "--size", "8", "8", *bad])
    except SystemExit as stop:      # argparse's own type errors: usage and exit 2
        code = stop.code
    err = capsys.readouterr().err
    assert code == 2 and word in err and "Traceback" not in err
    assert not out.exists()


def test_viewer_keys_toggle_lighting_and_jitter():
    from slicer.model.options import Sampling
    from slicer.app.viewer import ViewState

    cam = Camera(width=16, height=16)
    state = ViewState((2.0, 2.0, 2.0), cam, Sampling(method="preint", slicing="3d", compositing="over"))
    assert state.key("l") and state.frame_options()[0].lighting == Lighting()
    assert state.key("j") and state.frame_options()[1].jitter is True
    assert "lit" in state.describe() and "jitter" in state.describe()
    state.key("2")                                   # 2D stacks are shaded too (gradient stacks)
    assert state.frame_options()[0].lighting == Lighting()
    state.key("3")
    assert state.key("l") and state.frame_options()[0].lighting is None


def test_renderer_survives_another_context_made_in_between(ctx):
    """A CLI call (own context, released) between two frames of a shared-context renderer."""
    from slicer.engine.renderer import render

    vol = ramp_volume((6, 7, 8), axis="z")
    cam = Camera.fit(vol.extent, width=16, height=12, azimuth=30)
    with Renderer(ctx=ctx) as r:
        first = render(vol, cam, _tf(3.0), table_size=N, lighting=LIGHT, renderer=r).image
        render(vol, cam, _tf(3.0), table_size=N)
        again = render(vol, cam, _tf(3.0), table_size=N, lighting=LIGHT, renderer=r).image
    np.testing.assert_array_equal(again, first)
    assert first[..., 3].max() > 0.5
