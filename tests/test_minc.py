"""MINC reading (slicer.io.readers.minc) on MINC 1 files written here (benchmarks/minc_files.py)."""
import os

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers import load_volume

nibabel = pytest.importorskip("nibabel")
from benchmarks.minc_files import write_minc1  # noqa: E402


def coded():
    k, j, i = np.meshgrid(np.arange(4), np.arange(5), np.arange(6), indexing="ij")
    return (1000 + 100 * k + 10 * j + i).astype(np.int16)          # [z, y, x]


@pytest.mark.parametrize("name", ["v.mnc", "v.mnc.gz"])
def test_minc_volume_is_placed_in_ras(tmp_path, name):
    write_minc1(tmp_path / name, coded())
    vol = load_volume(tmp_path / name)
    # xspace (the file's fastest dimension) is i; world = MINC's, RAS+ mm.
    np.testing.assert_array_equal(vol.data, coded())
    assert vol.data.dtype == np.float32 and vol.axis_codes == "RAS"
    np.testing.assert_allclose(vol.affine, [[0.5, 0, 0, 10], [0, 0.75, 0, 20], [0, 0, 2, 30],
                                            [0, 0, 0, 1]])
    assert vol.metadata["minc_dimensions"] == ["zspace", "yspace", "xspace"]


def test_direction_cosines_and_starts(tmp_path):
    """Each axis runs along its direction cosines; its start is a distance along them."""
    cos = np.array([[0, 1, 0], [-1, 0, 0], [0, 0, 1]], float)      # x along +y, y along -x
    step, start = (0.5, 0.75, 2.0), (10.0, 20.0, 30.0)
    write_minc1(tmp_path / "r.mnc", coded(), step=step, start=start, cosines=cos)
    vol = load_volume(tmp_path / "r.mnc")
    expected = np.eye(4)
    expected[:3, :3] = (cos * np.array(step)[:, None]).T                # columns: i, j, k steps
    expected[:3, 3] = cos.T @ np.array(start)
    np.testing.assert_allclose(vol.affine, expected, atol=1e-12)
    assert vol.axis_codes == "ALS"
    np.testing.assert_array_equal(vol.data, coded())


def test_real_values_from_the_scaling(tmp_path):
    stored = (coded() - 1000).astype(np.int16)
    write_minc1(tmp_path / "s.mnc", stored, real_range=(-1.0, 2.0))
    vol = load_volume(tmp_path / "s.mnc")
    lo, hi = stored.min(), stored.max()
    np.testing.assert_allclose(vol.data, -1.0 + 3.0 * (stored - lo) / (hi - lo), rtol=0, atol=1e-6)


def test_time_and_vector_dimensions_are_chosen(tmp_path):
    series = np.stack([coded(), coded() + 1, coded() + 2])
    write_minc1(tmp_path / "t.mnc", series)
    with pytest.raises(InputError, match=r"has 3 time points \(the 'time' dimension\); choose one "
                                         r"with --time / time= from 0\.\.2"):
        load_volume(tmp_path / "t.mnc")
    vol = load_volume(tmp_path / "t.mnc", time=2)
    np.testing.assert_array_equal(vol.data, coded() + 2)
    assert vol.metadata["time"] == 2 and vol.metadata["time_count"] == 3
    with pytest.raises(InputError, match=r"has no channel axis \(dimensions time, zspace"):
        load_volume(tmp_path / "t.mnc", time=0, channel=0)
    write_minc1(tmp_path / "v.mnc", np.stack([coded(), -coded()]), extra="vector_dimension")
    np.testing.assert_array_equal(load_volume(tmp_path / "v.mnc", channel=1).data, -coded())
    write_minc1(tmp_path / "3d.mnc", coded())
    with pytest.raises(InputError, match=r"has no time axis \(dimensions zspace, yspace, xspace\)"):
        load_volume(tmp_path / "3d.mnc", time=0)


def test_minc_refusals(tmp_path):
    (tmp_path / "junk.mnc").write_bytes(b"CDF\x01" + b"\xff" * 60)
    with pytest.raises(InputError, match=r"MINC file .*junk\.mnc. cannot be read .*complete \.mnc file"):
        load_volume(tmp_path / "junk.mnc")
    write_minc1(tmp_path / "flat.mnc", coded(), step=(0.5, 0.0, 2.0))
    with pytest.raises(InputError, match=r"flat\.mnc. cannot be read \(zooms must be positive\)"):
        load_volume(tmp_path / "flat.mnc")                      # nibabel's words, one sentence
    write_minc1(tmp_path / "nan.mnc", coded(), start=(float("nan"), 0.0, 0.0))
    with pytest.raises(InputError, match=r"nan\.mnc. has voxel->world .*: not finite or a zero "
                                         r"step; fix its dimensions' step, start"):
        load_volume(tmp_path / "nan.mnc")


@pytest.mark.parametrize("name", ["small.mnc", "minc2-4d-d.mnc"])
def test_minc2_files(name):
    """MINC 2 (HDF5) files, nibabel's own test files: read with h5py (the io extra) as nibabel
    reads them, the fastest dimension as i (``minc2-4d-d``: time, xspace, yspace, zspace, so
    zspace is i); without h5py, one sentence naming the fix."""
    path = os.path.join(os.path.dirname(nibabel.__file__), "tests", "data", name)
    if not os.path.exists(path):
        pytest.skip("nibabel's test data are not installed")
    four = name.startswith("minc2-4d")
    try:
        import h5py  # noqa: F401
    except ImportError:
        with pytest.raises(InputError, match=r"is MINC 2 \(HDF5\), which needs h5py: pip install h5py"):
            load_volume(path, time=0 if four else None)
        return
    vol = load_volume(path, time=1 if four else None)
    img = nibabel.load(path)
    arr = np.asarray(img.dataobj[1] if four else img.dataobj, dtype=np.float32)
    np.testing.assert_array_equal(vol.data, arr)
    np.testing.assert_allclose(vol.affine, np.asarray(img.affine)[:, [2, 1, 0, 3]])
    assert vol.axis_codes == ("SAR" if four else "RAS")
