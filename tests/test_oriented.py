"""Oriented volumes (voxel->world affine): rendered in the box frame, the world camera's view.

A volume whose affine rotates it by R about its centre c, seen by a camera orbiting c,
must look exactly like the unoriented volume seen by the camera turned by R^-1; a
reflection in the affine is the unoriented volume with its data mirrored.  Checked in the
GL renderer (pre-integrated and Riemann, lit, 2D stacks, perspective) and the CPU reference.
"""
import math

import numpy as np
import pytest

from preint.transfer import TransferFunction
from slicer import Camera, Lighting, Volume, plan
from slicer.model.options import Sampling
from slicer.reference.rays import render_reference
from slicer.engine.renderer import Renderer, render

SPACING = (0.2, 0.25, 0.15)
CENTER = np.array([12.0, -30.0, 7.5])


def _data(shape_xyz=(9, 7, 11), seed=3):
    """A smooth, asymmetric float32 field (no mirror symmetry, so a flip would show)."""
    nx, ny, nz = shape_xyz
    z, y, x = np.meshgrid(*(np.linspace(0, 1, n) for n in (nz, ny, nx)), indexing="ij")
    v = 0.5 + 0.3 * np.sin(3 * x + 1.3 * y * y) * np.cos(2.2 * z + x) + 0.2 * x * (1 - z)
    return v.astype(np.float32)


def _tf():
    return TransferFunction([0.0, 0.3, 0.6, 1.0], [[0.9, 0.3, 0.1], [0.2, 0.9, 0.3],
                                                  [0.2, 0.4, 1.0], [1, 1, 1]],
                            [0.5, 4.0, 1.0, 8.0])


def _ry(theta_deg):
    t = math.radians(theta_deg)
    return np.array([[math.cos(t), 0.0, math.sin(t)], [0.0, 1.0, 0.0], [-math.sin(t), 0.0, math.cos(t)]])


def _oriented(data, rotation):
    """``data`` placed with direction cosines ``rotation`` (columns), box centre at CENTER."""
    nz, ny, nx = data.shape
    a = np.eye(4)
    a[:3, :3] = rotation * np.array(SPACING)
    mid = 0.5 * (np.array([nx, ny, nz], dtype=np.float64) - 1.0)
    a[:3, 3] = CENTER - a[:3, :3] @ mid
    return Volume(data, affine=a)


def _pairs(theta, mirror):
    """(oriented volume, its unoriented equivalent) for a turn by theta about y, maybe mirrored in x."""
    data = _data()
    flip = np.diag([-1.0, 1.0, 1.0]) if mirror else np.eye(3)
    vol = _oriented(data, _ry(theta) @ flip)
    plain = Volume(data[:, :, ::-1] if mirror else data, spacing=SPACING)
    return vol, plain


def _cameras(vol, theta, projection="orthographic", size=(28, 24)):
    w, h = size
    cam = Camera.fit(vol.extent, width=w, height=h, azimuth=35.0, elevation=20.0, roll=10.0,
                     projection=projection, target=tuple(vol.center))
    return cam, cam.replace(azimuth=35.0 - theta, target=(0.0, 0.0, 0.0))


def test_box_to_world_is_the_identity_for_unoriented_volumes():
    vol = Volume(_data(), spacing=SPACING)
    assert not vol.oriented
    np.testing.assert_array_equal(vol.box_to_world, np.eye(4))


@pytest.mark.parametrize("theta, mirror", [(0.0, False), (40.0, False), (90.0, False),
                                           (-125.0, True), (0.0, True)])
def test_plan_of_an_oriented_volume_is_the_turned_cameras_plan(theta, mirror):
    vol, plain = _pairs(theta, mirror)
    cam, turned = _cameras(vol, theta)
    # The oriented box frame is the plain one, mirrored in x where the affine reflects.
    flip = np.diag([-1.0 if mirror else 1.0, 1.0, 1.0, 1.0])
    for sampling in (Sampling(slices=12), Sampling(slicing="2d"), Sampling(rate=1.5)):
        a, b = plan(vol, cam, sampling), plan(plain, turned, sampling)
        np.testing.assert_allclose(a.normal, flip[:3, :3] @ b.normal, atol=1e-12)
        assert (a.slices, a.planes, a.axis) == (b.slices, b.planes, b.axis)
        for name in ("d0", "delta", "max_len", "needed_len"):
            assert getattr(a, name) == pytest.approx(getattr(b, name), rel=1e-12, abs=1e-12)
        assert a.view.mirrored is mirror
        # Same clip coordinates for the same box-frame vertices: the same picture.
        verts = np.c_[a.vertices.astype(np.float64), np.ones(len(a.vertices))]
        np.testing.assert_allclose(verts @ a.mvp.T, verts @ flip @ b.mvp.T, atol=1e-9)


@pytest.mark.parametrize("theta, mirror", [(40.0, False), (-125.0, True), (0.0, True)])
@pytest.mark.parametrize("options", [
    dict(method="preint", slices=14),
    dict(method="riemann", slices=14),
    dict(method="preint", slices=10, lighting=Lighting(), jitter=True, seed=2),
    dict(method="riemann", slicing="2d"),
    dict(method="preint", compositing="under", rate=1.3),
])
def test_gl_oriented_volume_equals_unoriented_with_turned_camera(ctx, theta, mirror, options):
    vol, plain = _pairs(theta, mirror)
    tf = _tf()
    for projection in ("orthographic", "perspective"):
        cam, turned = _cameras(vol, theta, projection)
        with Renderer(ctx=ctx) as r:
            a = render(vol, cam, tf, renderer=r, **options).image
            b = render(plain, turned, tf, renderer=r, **options).image
        assert a[..., 3].max() > 0.3
        np.testing.assert_allclose(a, b, atol=1e-4)


@pytest.mark.parametrize("compositing", ["mip", "xray"])
def test_gl_oriented_scalar_modes(ctx, compositing):
    vol, plain = _pairs(-125.0, True)
    cam, turned = _cameras(vol, -125.0)
    with Renderer(ctx=ctx) as r:
        a = render(vol, cam, None, renderer=r, compositing=compositing, slices=9).image
        b = render(plain, turned, None, renderer=r, compositing=compositing, slices=9).image
    assert a[..., 3].sum() > 10
    np.testing.assert_allclose(a, b, atol=1e-4)


@pytest.mark.parametrize("theta, mirror, lit", [(40.0, False, False), (-125.0, True, True)])
def test_reference_oriented_volume_equals_unoriented_with_turned_camera(theta, mirror, lit):
    vol, plain = _pairs(theta, mirror)
    cam, turned = _cameras(vol, theta, size=(10, 9))
    opts = dict(table_size=64, step=0.05, max_halvings=0, lighting=Lighting() if lit else None)
    a, _ = render_reference(vol, cam, _tf(), **opts)
    b, _ = render_reference(plain, turned, _tf(), **opts)
    assert a[..., 3].max() > 0.3
    np.testing.assert_allclose(a, b, atol=1e-9)


def test_gl_oriented_matches_the_reference(ctx):
    """The oriented GL frame is the converged integral of the oriented volume (world camera)."""
    vol, _ = _pairs(-125.0, True)
    cam, _ = _cameras(vol, -125.0, size=(12, 10))
    ref, info = render_reference(vol, cam, _tf(), table_size=256, tol=2e-4)
    img = render(vol, cam, _tf(), ctx=ctx, slices=400, table_size=256).image
    assert info["converged"] and ref[..., 3].max() > 0.3
    np.testing.assert_allclose(img, ref, atol=3e-3)


def test_camera_fit_takes_a_target():
    cam = Camera.fit((2.0, 2.0, 2.0), width=8, height=8, target=(1.0, 2.0, 3.0))
    np.testing.assert_allclose(cam.eye, (1.0, 2.0, 3.0 + cam.distance))
    with pytest.raises(Exception, match="target"):
        Camera(target=(0.0, float("nan"), 0.0))
