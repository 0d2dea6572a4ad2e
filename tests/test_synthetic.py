"""Synthetic volumes (slicer/io/synthetic.py) against hand-evaluated formulas."""
import math

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.synthetic import constant_volume, marschner_lobb, marschner_lobb_value, phantom, ramp_volume


def ml_by_hand(x, y, z, f_m=6.0, alpha=0.25):
    """Marschner & Lobb 1994, eqs. as published, one point at a time with math."""
    r = math.sqrt(x * x + y * y)
    rho_r = math.cos(2 * math.pi * f_m * math.cos(math.pi * r / 2))
    return (1 - math.sin(math.pi * z / 2) + alpha * (1 + rho_r)) / (2 * (1 + alpha))


def test_marschner_lobb_known_values():
    # Centre: r = 0, rho_r = cos(12 pi) = 1 -> (1 + 0.5) / 2.5; top face z = 1 -> 0.5 / 2.5.
    assert marschner_lobb_value(0, 0, 0) == pytest.approx(0.6, abs=1e-15)
    assert marschner_lobb_value(0, 0, 1) == pytest.approx(0.2, abs=1e-15)
    assert marschner_lobb_value(0, 0, -1) == pytest.approx(1.0, abs=1e-15)
    for p in [(0.3, -0.7, 0.2), (1, 1, -1), (-0.55, 0.1, 0.9)]:
        assert marschner_lobb_value(*p, f_m=4.0, alpha=0.5) == pytest.approx(
            ml_by_hand(*p, f_m=4.0, alpha=0.5), abs=1e-14)


def test_marschner_lobb_grid():
    vol = marschner_lobb()
    assert vol.data.shape == (41, 41, 41) and vol.data.dtype == np.float32
    assert vol.spacing == pytest.approx((0.05, 0.05, 0.05), abs=1e-15)
    np.testing.assert_allclose(vol.box_min, (-1, -1, -1), atol=1e-14)
    np.testing.assert_allclose(vol.box_max, (1, 1, 1), atol=1e-14)
    lo, hi = vol.data_range
    assert 0.0 <= lo < 0.01 and 0.99 < hi <= 1.0
    x, y, z = vol.node_positions()
    # Asymmetric nodes: data[k, j, i] must be the signal at (x_i, y_j, z_k).
    for i, j, k in [(0, 20, 30), (40, 7, 3), (13, 29, 40), (20, 20, 20)]:
        assert vol.data[k, j, i] == pytest.approx(ml_by_hand(x[i], y[j], z[k]), abs=1e-7)
    # The slow sine runs along world z only: a column in z differs from another by the sine term.
    col = vol.data[:, 5, 11].astype(np.float64)
    expect = (np.sin(np.pi * z[0] / 2) - np.sin(np.pi * z / 2)) / 2.5
    np.testing.assert_allclose(col - col[0], expect, atol=2e-7)


def test_marschner_lobb_options():
    vol = marschner_lobb(9, f_m=2.0, alpha=1.0)
    assert vol.data.shape == (9, 9, 9) and vol.spacing == (0.25, 0.25, 0.25)
    assert vol.data[2, 6, 1] == pytest.approx(ml_by_hand(-0.75, 0.5, -0.5, 2.0, 1.0), abs=1e-7)
    with pytest.raises(InputError, match="n = 1 must be a whole number of nodes >= 2"):
        marschner_lobb(1)


def test_phantom_structure():
    vol = phantom(64)
    t = vol.metadata["tissues"]
    assert vol.data.shape == (64, 64, 64) and vol.data.dtype == np.uint8
    assert vol.data_range == (0.0, 255.0)
    assert t["skull"] > t["brain"] > t["skin"] > t["ventricle_left"] > 0 and t["lesion_a"] == 255
    c = 32  # node nearest the centre (x = y = z = 1/63)
    assert vol.data[c, c, c] == t["brain"]
    assert vol.data[0, 0, 0] == 0 and vol.data[-1, -1, -1] == 0
    # Walking out from the centre along +x meets brain, then skull, then background.
    row = vol.data[c, c, c:]
    assert row.max() == t["skull"] and row[-1] == 0
    assert np.argmax(row == t["skull"]) < np.argmax(row == 0)
    # A lesion centre at (0.28, 0.35, 0.18) is at full brightness; a ventricle centre is dark.
    idx = lambda v: int(round((v + 1) * 63 / 2))
    assert vol.data[idx(0.18), idx(0.35), idx(0.28)] == 255
    assert vol.data[idx(0.0), idx(0.10), idx(-0.11)] == t["ventricle_left"]
    # Left-right symmetric apart from the lesions.
    body = vol.data.astype(int)
    assert np.mean(body == body[:, :, ::-1]) > 0.99


def test_phantom_uint16_and_errors():
    small, wide = phantom(48), phantom(48, dtype="uint16", spacing=(1, 1, 2))
    assert wide.data.dtype == np.uint16 and wide.data_range == (0.0, 65535.0)
    assert wide.spacing == (1.0, 1.0, 2.0)
    # Same shapes, values scaled from 0..255 to 0..65535 (blended edges to rounding).
    assert wide.metadata["tissues"]["brain"] == 257 * small.metadata["tissues"]["brain"]
    np.testing.assert_allclose(wide.data / 65535.0, small.data / 255.0, atol=0.5 / 255 + 1e-9)
    with pytest.raises(InputError, match="phantom dtype 'float32' is not supported"):
        phantom(8, dtype="float32")


@pytest.mark.parametrize("axis, a", [("x", 0), ("y", 1), ("z", 2)])
def test_ramp_volume(axis, a):
    shape = (4, 5, 6)
    vol = ramp_volume(shape, axis=axis, lo=-2.0, hi=3.0, spacing=(0.5, 1.0, 2.0))
    assert vol.shape_xyz == shape and vol.data.dtype == np.float32
    pos = vol.node_positions()
    for i, j, k in [(0, 0, 0), (3, 4, 5), (1, 2, 3), (2, 0, 4)]:
        p = (pos[0][i], pos[1][j], pos[2][k])
        # Linear in the world coordinate: lo on the lower face, hi on the upper face.
        expect = -2.0 + 5.0 * (p[a] - vol.box_min[a]) / vol.extent[a]
        assert vol.data[k, j, i] == pytest.approx(expect, abs=1e-6)
    assert vol.data_range == (-2.0, 3.0)


def test_ramp_errors():
    with pytest.raises(InputError, match="ramp axis 'w' is unknown"):
        ramp_volume((2, 2, 2), axis="w")
    with pytest.raises(InputError, match="must be three node counts"):
        ramp_volume((2, 2))
    with pytest.raises(InputError, match="ramp ends"):
        ramp_volume((2, 2, 2), hi=float("inf"))


def test_constant_volume():
    vol = constant_volume((3, 4, 5), 0.25, spacing=(1, 2, 3))
    assert vol.data.shape == (5, 4, 3) and vol.data.dtype == np.float32
    assert np.all(vol.data == 0.25) and vol.spacing == (1.0, 2.0, 3.0)
    assert constant_volume((2, 2, 2), 7, dtype="int16").data_range == (7.0, 7.0)
    with pytest.raises(InputError, match="cannot be stored exactly as uint8"):
        constant_volume((2, 2, 2), 300, dtype="uint8")
    with pytest.raises(InputError, match="cannot be stored exactly"):
        constant_volume((2, 2, 2), float("nan"))
