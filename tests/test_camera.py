"""Camera conventions (slicer/model/camera.py docstring) checked numerically."""
import math

import numpy as np
import pytest

from slicer.model.camera import Camera


def test_default_view_looks_down_minus_z_with_y_up():
    cam = Camera(width=4, height=2)
    right, up, back = cam.basis()
    np.testing.assert_allclose(right, [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(up, [0, 1, 0], atol=1e-15)
    np.testing.assert_allclose(back, [0, 0, 1], atol=1e-15)
    np.testing.assert_allclose(cam.eye, [0, 0, 4])


def test_azimuth_elevation_roll_directions():
    # azimuth 90 moves the eye to +x; elevation 90 to +y.
    np.testing.assert_allclose(Camera(azimuth=90).basis()[2], [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(Camera(elevation=90).basis()[2], [0, 1, 0], atol=1e-15)
    # roll 90: world +x (was image right) now points image-up.
    right, up, _ = Camera(roll=90).basis()
    np.testing.assert_allclose(up, [1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(right, [0, -1, 0], atol=1e-15)


@pytest.mark.parametrize("az,el,roll", [(0, 0, 0), (30, 20, 0), (-120, 75, 33)])
def test_basis_is_orthonormal_and_right_handed(az, el, roll):
    r, u, b = Camera(azimuth=az, elevation=el, roll=roll).basis()
    m = np.stack([r, u, b])
    np.testing.assert_allclose(m @ m.T, np.eye(3), atol=1e-14)
    np.testing.assert_allclose(np.cross(r, u), b, atol=1e-14)


def test_orthographic_pixel_centres_and_rays():
    cam = Camera(width=4, height=2, view_height=2.0)
    origins, dirs = cam.rays()
    assert origins.shape == dirs.shape == (2, 4, 3)
    # Half-width 2 (aspect 2): column centres at x = -1.5, -0.5, 0.5, 1.5; rows at y = +0.5, -0.5.
    np.testing.assert_allclose(origins[0, :, 0], [-1.5, -0.5, 0.5, 1.5])
    np.testing.assert_allclose(origins[:, 0, 1], [0.5, -0.5])
    np.testing.assert_allclose(dirs, np.broadcast_to([0, 0, -1], dirs.shape))


def test_perspective_rays_match_projection_matrix():
    cam = Camera.fit((2, 3, 1), width=7, height=5, azimuth=40, elevation=-25,
                     projection="perspective", fov=40)
    origins, dirs = cam.rays()
    pv = cam.projection_matrix(0.1, 50) @ cam.view_matrix()
    x, y = cam.pixel_ndc()
    for t in (1.0, 3.7):
        p = origins + t * dirs
        clip = np.einsum("ij,hwj->hwi", pv, np.concatenate([p, np.ones(p.shape[:2] + (1,))], -1))
        np.testing.assert_allclose(clip[..., 0] / clip[..., 3], x, atol=1e-12)
        np.testing.assert_allclose(clip[..., 1] / clip[..., 3], y, atol=1e-12)
    # The central ray of an odd-sized image is the view direction.
    np.testing.assert_allclose(dirs[2, 3], cam.view_direction, atol=1e-12)


def test_fit_contains_bounding_sphere():
    extent = (3.0, 1.0, 2.0)
    radius = 0.5 * math.sqrt(14)
    ortho = Camera.fit(extent, width=300, height=200, framing="sphere")
    assert ortho.view_height == pytest.approx(2 * radius * 1.05)  # the narrower side is the height
    persp = Camera.fit(extent, width=200, height=300, projection="perspective", fov=30,
                       framing="sphere")
    half_angle_x = math.atan(math.tan(math.radians(15)) * 200 / 300)
    assert persp.distance * math.sin(half_angle_x) == pytest.approx(radius * 1.05)


@pytest.mark.parametrize("bad", [dict(width=0), dict(fov=180), dict(projection="fisheye"),
                                 dict(distance=-1), dict(azimuth=float("nan"))])
def test_bad_parameters_name_themselves(bad):
    name = next(iter(bad))
    with pytest.raises(ValueError, match=name):
        Camera(**bad)
