"""The CPU reference renderer against closed forms and plain-numpy quadratures."""
import math

import numpy as np
import pytest

from preint.errors import InputError
from preint.transfer import TransferFunction
from slicer.reference import kernels as k
from slicer.model.camera import Camera
from slicer.reference.rays import NotConvergedWarning, reference_mip, render_reference
from slicer.io.synthetic import constant_volume, marschner_lobb, ramp_volume
from slicer.model.volume import Volume


def flat_tf(color, tau, domain=(0.0, 1.0)):
    return TransferFunction([domain[0], domain[1]], [color, color], [tau, tau])


def chord_lengths(camera, box_min, box_max):
    """Length of each pixel ray inside the box: a plain numpy slab test."""
    o, d = camera.rays()
    with np.errstate(divide="ignore", invalid="ignore"):
        ta = (box_min - o) / d
        tb = (box_max - o) / d
    near = np.nanmax(np.minimum(ta, tb), axis=-1)
    far = np.nanmin(np.maximum(ta, tb), axis=-1)
    return np.clip(far - np.maximum(near, 0.0), 0.0, None)


def trapezoid(y, x):
    return float(np.sum(0.5 * (y[1:] + y[:-1]) * np.diff(x)))


def simpson(f, a, b, n=20000):
    x = np.linspace(a, b, 2 * n + 1)
    y = f(x)
    return (b - a) / (6 * n) * (y[0] + y[-1] + 4 * y[1:-1:2].sum() + 2 * y[2:-1:2].sum())


# -- kernels ------------------------------------------------------------------------------------
def test_trilinear_matches_hand_computation():
    data = np.arange(8, dtype=np.float32).reshape(2, 2, 2) ** 2  # v[z, y, x] = (4z + 2y + x)^2
    fx, fy, fz = 0.25, 0.5, 0.75
    v = lambda z, y, x: float(data[z, y, x])
    expected = ((1 - fz) * ((1 - fy) * ((1 - fx) * v(0, 0, 0) + fx * v(0, 0, 1))
                            + fy * ((1 - fx) * v(0, 1, 0) + fx * v(0, 1, 1)))
                + fz * ((1 - fy) * ((1 - fx) * v(1, 0, 0) + fx * v(1, 0, 1))
                        + fy * ((1 - fx) * v(1, 1, 0) + fx * v(1, 1, 1))))
    assert k.trilinear(data, fx, fy, fz) == pytest.approx(expected, abs=1e-12)
    # Nodes are exact and the far corner is reached (clamped, not read past the end).
    assert k.trilinear(data, 1.0, 1.0, 1.0) == 49.0
    assert k.trilinear(data, 1.0 + 1e-9, 0.0, 0.0) == 1.0


@pytest.mark.parametrize("ell, tau0, tau1, c0, c1", [
    (0.3, 0.0, 0.0, (1, 0.5, 0.2), (0.1, 0.9, 0.3)),
    (0.3, 1.0, 1.0, (1, 1, 1), (1, 1, 1)),
    (1.0, 0.2, 3.0, (0.9, 0.1, 0.4), (0.0, 1.0, 0.6)),
    (2.0, 40.0, 5.0, (0.2, 0.3, 1.0), (1.0, 0.0, 0.5)),   # optical depth 45: cut into pieces
    (0.05, 0.0, 400.0, (1.0, 1.0, 0.0), (0.0, 0.5, 1.0)),  # extinction switches on inside
])
def test_piece_matches_fine_quadrature(ell, tau0, tau1, c0, c1):
    nodes, weights = np.polynomial.legendre.leggauss(8)
    nodes, weights = 0.5 * (nodes + 1), 0.5 * weights
    acc = np.array([0.0, 0.0, 0.0, 1.0])
    k.composite_piece(acc, ell, tau0, tau1, *c0, *c1, nodes, weights, 0.25)
    c0, c1 = np.array(c0), np.array(c1)
    phi = lambda u: ell * (tau0 * u + 0.5 * (tau1 - tau0) * u * u)
    # dC/du = ell tau(u) c(u) exp(-phi(u)): the defining integral, by Simpson's rule.
    expected = [simpson(lambda u: ell * (tau0 + (tau1 - tau0) * u) * (c0[ch] + (c1[ch] - c0[ch]) * u)
                        * np.exp(-phi(u)), 0.0, 1.0) for ch in range(3)]
    np.testing.assert_allclose(acc[:3], expected, rtol=0, atol=1e-12)
    assert acc[3] == pytest.approx(math.exp(-phi(1.0)), abs=1e-15)


def test_substep_splits_at_tf_samples_and_clamps():
    """A sub-step whose scalar crosses several samples and leaves [0, 1] on both sides."""
    colors = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0], [1.0, 1.0, 1.0]])
    tau = np.array([0.0, 5.0, 0.5, 2.0])
    nodes, weights = np.polynomial.legendre.leggauss(8)
    nodes, weights = 0.5 * (nodes + 1), 0.5 * weights
    ell, xa, xb = 0.7, -0.8, 3.9  # sample coordinate x = t (n - 1), unclamped
    acc = np.array([0.0, 0.0, 0.0, 1.0])
    k.composite_substep(acc, ell, xa, xb, colors, tau, nodes, weights, 0.25)
    grid = np.arange(4.0)
    x_of = lambda u: np.clip(xa + (xb - xa) * u, 0, 3)
    tau_of = lambda u: np.interp(x_of(u), grid, tau)
    # Optical depth to u by a cumulative fine trapezoid (independent of the kernel's split).
    u = np.linspace(0, 1, 400001)
    depth = np.concatenate([[0], np.cumsum(0.5 * (tau_of(u[1:]) + tau_of(u[:-1])) * np.diff(u))]) * ell
    for ch in range(3):
        f = ell * tau_of(u) * np.interp(x_of(u), grid, colors[:, ch]) * np.exp(-depth)
        assert acc[ch] == pytest.approx(trapezoid(f, u), abs=2e-9)
    assert acc[3] == pytest.approx(math.exp(-depth[-1]), abs=1e-10)
    # The same sub-step walked backwards gives the back-to-front order: same transmittance.
    back = np.array([0.0, 0.0, 0.0, 1.0])
    k.composite_substep(back, ell, xb, xa, colors, tau, nodes, weights, 0.25)
    assert back[3] == pytest.approx(acc[3], abs=1e-14)


# -- whole renders ------------------------------------------------------------------------------
@pytest.mark.parametrize("projection", ["orthographic", "perspective"])
def test_constant_volume_is_beer_lambert(projection):
    vol = constant_volume((9, 5, 7), 0.5, spacing=(0.25, 0.5, 0.3))
    cam = Camera.fit(vol.extent, width=24, height=20, azimuth=35, elevation=-25, roll=10,
                     projection=projection, zoom=1.3)
    color, tau = np.array([0.9, 0.5, 0.2]), 1.7
    image, info = render_reference(vol, cam, flat_tf(color, tau), table_size=16)
    length = chord_lengths(cam, vol.box_min, vol.box_max)
    assert (length > 0).mean() > 0.3 and (length == 0).any()  # the test sees edges and misses
    alpha = -np.expm1(-tau * length)
    np.testing.assert_allclose(image[..., 3], alpha, rtol=0, atol=1e-6)
    np.testing.assert_allclose(image[..., :3], alpha[..., None] * color, rtol=0, atol=1e-6)
    assert info["converged"] and info["max_change"] <= 1e-4


def test_ramp_along_the_view_axis_matches_1d_quadrature():
    """Scalar linear in z, viewed down -z; the ramp overshoots the TF domain on both sides."""
    ez, lo, hi = 3.0, -0.5, 1.5
    vol = ramp_volume((3, 3, 13), axis="z", lo=lo, hi=hi, spacing=(1.0, 1.0, ez / 12))
    n = 6
    tf = TransferFunction([0.0, 0.3, 0.55, 1.0], [[1, 0, 0], [0, 1, 0], [0.2, 0.2, 1], [1, 1, 1]],
                          [0.2, 3.0, 0.1, 1.5])
    cam = Camera(width=4, height=4, view_height=1.0, distance=10.0)  # all rays inside the box
    image, info = render_reference(vol, cam, tf, table_size=n)
    colors, tau = tf.sample(n)
    grid = np.linspace(0.0, 1.0, n)
    # Along the ray (z from +ez/2 down to -ez/2) the scalar falls from hi to lo.
    z = np.linspace(0.0, ez, 600001)  # distance from the entry face
    t = np.clip(hi + (lo - hi) * z / ez, 0.0, 1.0)  # TF domain [0, 1]
    tau_z = np.interp(t, grid, tau)
    depth = np.concatenate([[0], np.cumsum(0.5 * (tau_z[1:] + tau_z[:-1]) * np.diff(z))])
    expected = [trapezoid(tau_z * np.interp(t, grid, colors[:, ch]) * np.exp(-depth), z)
                for ch in range(3)] + [-np.expm1(-depth[-1])]
    np.testing.assert_allclose(image.reshape(-1, 4), np.tile(expected, (16, 1)), rtol=0, atol=1e-6)
    assert info["converged"]


def test_oblique_view_lengthens_the_path_by_one_over_cos():
    """Ramp in z, constant colour, τ linear in t: α = 1 − exp(−L mean τ) with L = ez / cos θ."""
    ez = 2.0
    vol = ramp_volume((41, 41, 5), axis="z", lo=0.0, hi=1.0, spacing=(0.5, 0.5, ez / 4))
    tf = TransferFunction([0.0, 1.0], [[0.3, 0.6, 0.9]] * 2, [0.5, 2.5])
    for azimuth, elevation in [(40.0, 0.0), (0.0, -55.0), (30.0, 30.0)]:
        cam = Camera(width=6, height=6, azimuth=azimuth, elevation=elevation, view_height=2.0,
                     distance=30.0)
        image, _ = render_reference(vol, cam, tf, table_size=32)
        cos_theta = abs(cam.view_direction[2])
        length = ez / cos_theta
        # Sanity: these rays cross both z faces (the numpy chord equals ez / cos θ).
        np.testing.assert_allclose(chord_lengths(cam, vol.box_min, vol.box_max), length, rtol=1e-12)
        alpha = -math.expm1(-length * 0.5 * (0.5 + 2.5))
        np.testing.assert_allclose(image[..., 3], alpha, rtol=0, atol=1e-6)
        np.testing.assert_allclose(image[..., :3], alpha * np.array([0.3, 0.6, 0.9]) * np.ones((6, 6, 1)),
                                   rtol=0, atol=1e-6)


def test_two_by_two_volume_placement_and_trilinear_by_hand():
    """One ray through a 2x2x2 cell at a chosen (x, y): the scalar is linear in z between the
    bilinear values on the two z faces, so with τ = a·t the opacity is 1 − exp(−ez a (sf + sb)/2)."""
    v = np.array([[[0.1, 0.9], [0.4, 0.2]], [[0.7, 0.3], [0.0, 1.0]]], dtype=np.float32)  # [z, y, x]
    spacing = (2.0, 1.0, 0.5)
    vol = Volume(v, spacing=spacing)
    x, y = 0.4, -0.2  # world; box is [-1, 1] x [-0.5, 0.5] x [-0.25, 0.25]
    fx, fy = (x + 1.0) / 2.0, (y + 0.5) / 1.0
    bilinear = lambda f: ((1 - fy) * ((1 - fx) * f[0, 0] + fx * f[0, 1])
                          + fy * ((1 - fx) * f[1, 0] + fx * f[1, 1]))
    s_back, s_front = bilinear(v[0].astype(float)), bilinear(v[1].astype(float))  # eye on +z
    a = 3.0
    tf = TransferFunction([0.0, 1.0], [[1, 1, 1]] * 2, [0.0, a])
    cam = Camera(width=1, height=1, target=(x, y, 0.0), view_height=0.01, distance=5.0)
    image, _ = render_reference(vol, cam, tf, table_size=8)
    expected = -math.expm1(-0.5 * a * (s_front + s_back) / 2)
    assert image[0, 0, 3] == pytest.approx(expected, abs=1e-6)
    # Moving the ray across the cell changes the answer (the test sees the placement).
    other, _ = render_reference(vol, cam.replace(target=(-x, y, 0.0)), tf, table_size=8)
    assert abs(other[0, 0, 3] - expected) > 1e-2


def spiky_tf():
    """Narrow, strongly absorbing peaks (the case where Riemann sampling fails)."""
    s = [0.0, 0.28, 0.3, 0.32, 0.6, 0.62, 0.64, 1.0]
    c = [[0, 0, 0], [1, 0.2, 0], [1, 0.2, 0], [1, 0.2, 0], [0, 0.4, 1], [0.2, 1, 1], [0, 0.4, 1], [1, 1, 1]]
    tau = [0.0, 0.0, 60.0, 0.0, 0.0, 25.0, 0.0, 0.0]
    return TransferFunction(s, c, tau, name="spiky")


@pytest.fixture(scope="module")
def ml_case():
    vol = marschner_lobb(21)
    cam = Camera.fit(vol.extent, width=20, height=16, azimuth=20, elevation=35)
    return vol, cam, spiky_tf()


def test_marschner_lobb_spiky_tf_converges(ml_case):
    vol, cam, tf = ml_case
    image, info = render_reference(vol, cam, tf, table_size=256, tol=1e-4)
    assert info["converged"] and info["max_change"] <= 1e-4
    assert info["step"] < 0.05  # it really halved: the first step is 0.05
    assert info["range"] == (0.0, 1.0)
    assert image[..., 3].max() > 0.5  # the peaks are hit: a real test image
    # One more halving agrees within the tolerance (convergence is real, not declared).
    finer, _ = render_reference(vol, cam, tf, step=info["step"] / 2, max_halvings=0)
    assert np.abs(finer - image).max() <= 1e-4


def test_not_converged_warns(ml_case):
    vol, cam, tf = ml_case
    with pytest.warns(NotConvergedWarning, match="did not converge"):
        _, info = render_reference(vol, cam, tf, max_halvings=1, tol=1e-6)
    assert not info["converged"] and info["max_change"] > 1e-6 and info["halvings"] == 1


def test_parallel_equals_serial(ml_case):
    vol, cam, tf = ml_case
    par, _ = render_reference(vol, cam, tf, step=0.02, max_halvings=0)
    ser, _ = render_reference(vol, cam, tf, step=0.02, max_halvings=0, parallel=False)
    np.testing.assert_array_equal(par, ser)


def test_mip_of_a_ramp_across_the_image():
    vol = ramp_volume((11, 3, 5), axis="x", lo=10.0, hi=20.0, spacing=(0.2, 0.5, 0.5))
    cam = Camera(width=8, height=2, view_height=0.5, distance=5.0)  # 2 world units wide
    mip = reference_mip(vol, cam, scalar_range=(12.0, 18.0))
    o, _ = cam.rays()
    x = o[..., 0]
    expected = np.clip((10.0 + (x + 1.0) / 2.0 * 10.0 - 12.0) / 6.0, 0, 1)
    np.testing.assert_allclose(mip, expected, rtol=0, atol=1e-6)


def test_bad_options_are_input_errors():
    vol = constant_volume((3, 3, 3), 0.5)
    cam = Camera(width=2, height=2)
    tf = flat_tf((1, 1, 1), 1.0)
    for kwargs, word in [({"step": 0.0}, "step"), ({"step": 0.6}, "half the smallest"),
                         ({"tol": -1}, "tol"), ({"table_size": 1}, "table_size"),
                         ({"max_halvings": 1.5}, "max_halvings"), ({"scalar_range": (1, 0)}, "range")]:
        with pytest.raises(InputError, match=word):
            render_reference(vol, cam, tf, **kwargs)
    with pytest.raises(InputError, match="Camera"):
        render_reference(vol, "camera", tf)
    with pytest.raises(InputError, match="Volume"):
        render_reference(np.zeros((3, 3, 3)), cam, tf)
    with pytest.raises(InputError, match="tf must be a transfer function"):
        render_reference(vol, cam, None)
