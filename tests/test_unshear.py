"""slicer.numeric.unshear: sheared grids resampled onto rectilinear ones (readers: test_dicom, test_reader_orientation)."""
import numpy as np
import pytest

from preint.errors import InputError
from slicer.numeric.unshear import shear_angle, unshear
from slicer.model.volume import Volume


def sheared(u02=0.3, u12=-0.4):
    a = np.diag([0.5, 0.7, 2.0, 1.0])
    a[0, 2], a[1, 2] = u02 * 0.5, u12 * 0.7        # k slants along i and j
    return a


def test_every_node_holds_the_bilinear_value_at_its_world_position():
    rng = np.random.default_rng(1)
    data = rng.standard_normal((5, 6, 7)).astype(">f4")          # big-endian, as MGH holds it
    a = sheared()
    cos = 0.3 * 0.5 / np.hypot(np.hypot(0.3 * 0.5, 0.4 * 0.7), 2.0)            # k against i
    assert shear_angle(a) == pytest.approx(np.degrees(np.arcsin(max(cos, 0.4 * 0.7 / np.hypot(
        np.hypot(0.3 * 0.5, 0.4 * 0.7), 2.0)))))
    out, new, note = unshear(data, a, where="x")
    assert out.dtype == np.float32 and shear_angle(new) == 0 and note.startswith("sheared grid")
    # Slice z of the output is slice z of the input shifted: a float64 bilinear reference.
    inv = np.linalg.inv(a)
    for z, y, x in np.ndindex(out.shape):
        i, j, k, _ = inv @ new @ [x, y, z, 1]
        assert abs(k - z) < 1e-9
        if 0 <= i <= 6 and 0 <= j <= 5:
            i0, j0 = min(int(i), 5), min(int(j), 4)
            fi, fj = i - i0, j - j0
            s = data[z].astype(np.float64)
            v = ((1 - fj) * ((1 - fi) * s[j0, i0] + fi * s[j0, i0 + 1])
                 + fj * ((1 - fi) * s[j0 + 1, i0] + fi * s[j0 + 1, i0 + 1]))
            assert out[z, y, x] == pytest.approx(v, abs=1e-5)
        elif min(i, j) < -1e-6 or i > 6 + 1e-6 or j > 5 + 1e-6:
            assert out[z, y, x] == data.min()
    # Slice 0 lands on its own nodes.
    z0 = np.argwhere(np.isin(out[0], data[0]))
    assert len(z0) == data[0].size


def test_degenerate_and_runaway_shears_are_refused():
    flat = np.eye(4)
    flat[:3, 2] = [1.0, 0.0, 1e-9]                                 # k along i: no grid
    with pytest.raises(InputError, match=r"x has voxel axes that are \(nearly\) parallel"):
        unshear(np.zeros((3, 3, 3), np.int16), flat, where="x")
    steep = sheared(u02=40.0, u12=0.0)                             # 84.3 degrees
    with pytest.raises(InputError, match=r"x: its shear \(84.3 degrees\) would grow the grid from "
                                         r"3x3x3 to 83x3x3 nodes"):
        unshear(np.zeros((3, 3, 3), np.int16), steep, where="x")
    with pytest.raises(InputError, match=r"has shear .*slicer\.numeric\.unshear\.unshear does; load_volume does it"):
        Volume(np.zeros((3, 3, 3), np.float32), affine=sheared())
