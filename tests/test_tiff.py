"""TIFF stacks (slicer.io.readers.tiff) written here with tifffile."""
import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers import load_volume

tifffile = pytest.importorskip("tifffile")


def stack(nz=3, ny=4, nx=5, dtype=np.uint16):
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    return (100 * k + 10 * j + i).astype(dtype)


def test_multipage_plain_imagej_and_ome(tmp_path):
    tifffile.imwrite(tmp_path / "plain.tif", stack(), photometric="minisblack")
    vol = load_volume(tmp_path / "plain.tif")
    np.testing.assert_array_equal(vol.data, stack())          # page = z, row = y, column = x
    assert vol.spacing == (1.0, 1.0, 1.0) and not vol.oriented
    assert any("gives no spacing; 1 is used" in n for n in vol.notes)
    assert load_volume(tmp_path / "plain.tif", spacing=(2, 3, 4)).spacing == (2.0, 3.0, 4.0)
    tifffile.imwrite(tmp_path / "ij.tif", stack(), imagej=True, resolution=(1 / 0.5, 1 / 0.25),
                     metadata={"spacing": 2.0, "unit": "um", "axes": "ZYX"})
    vol = load_volume(tmp_path / "ij.tif")
    np.testing.assert_array_equal(vol.data, stack())
    assert vol.spacing == (0.5, 0.25, 2.0) and vol.metadata["unit"] == "um"
    tifffile.imwrite(tmp_path / "o.ome.tif", stack(dtype=np.float32), ome=True,
                     metadata={"axes": "ZYX", "PhysicalSizeX": 0.5, "PhysicalSizeY": 0.25,
                               "PhysicalSizeZ": 0.002, "PhysicalSizeZUnit": "mm"})
    vol = load_volume(tmp_path / "o.ome.tif")
    np.testing.assert_array_equal(vol.data, stack(dtype=np.float32))
    assert vol.spacing == pytest.approx((0.5, 0.25, 2.0)) and vol.metadata["unit"] == "µm"
    assert vol.name == "o"


def test_folder_in_natural_order(tmp_path):
    folder = tmp_path / "slices"
    folder.mkdir()
    for k in range(12):                       # slice10 after slice9, not after slice1
        tifffile.imwrite(folder / f"slice{k}.tif", np.full((4, 5), k, np.uint8))
    (folder / "notes.txt").write_text("not a slice")
    vol = load_volume(folder)
    np.testing.assert_array_equal(vol.data[:, 0, 0], np.arange(12))
    assert vol.data.shape == (12, 4, 5) and vol.metadata["tiff_files"][10] == "slice10.tif"
    tifffile.imwrite(folder / "slice12.tif", np.zeros((3, 5), np.uint8))
    with pytest.raises(InputError, match=r"mixes slices: slice0\.tif is \(4, 5\) uint8, slice12\.tif "
                                         r"is \(3, 5\)"):
        load_volume(folder)


def test_bad_tiffs(tmp_path):
    tifffile.imwrite(tmp_path / "rgb.tif", np.zeros((3, 4, 5, 3), np.uint8), photometric="rgb")
    with pytest.raises(InputError, match=r"rgb\.tif' holds an image of shape .* not a 3D greyscale"):
        load_volume(tmp_path / "rgb.tif")
    tifffile.imwrite(tmp_path / "flat.tif", np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match=r"flat\.tif' holds an image of shape \[4, 5\]"):
        load_volume(tmp_path / "flat.tif")
    (tmp_path / "junk.tif").write_bytes(b"II*\0" + bytes(40))
    with pytest.raises(InputError, match=r"junk\.tif' cannot be read \(.+\)"):
        load_volume(tmp_path / "junk.tif")
