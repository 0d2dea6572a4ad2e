"""Volume model, readers and GL-limit checks (slicer/model/volume.py).

Readers are lossless, so round trips compare exactly; every reader is checked on
files written here in tmp_path with data whose axes are all different lengths and
whose values encode their own index, so a swapped axis cannot pass.
"""
import gzip
import json
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest

from preint.errors import InputError
from slicer.gl.gpu import check_gl_limits, texture_nbytes, value_offset, value_scale
from slicer.model.volume import Volume
from slicer.io.readers import load_volume

# The real scans live in the shared data folder next to the project (tests only; the
# package never needs it).  Tests that use them skip when a file is absent.
SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
COLIN = SHARED / "mri_colin27_t1.nii.gz"
SMALL = SHARED / "mri_t1_small.nii.gz"

NX, NY, NZ = 5, 4, 3


def coded(dtype="uint16"):
    """data[z, y, x] = 100 z + 10 y + x: every value names its own index."""
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (100 * z + 10 * y + x).astype(dtype)


def need(path):
    if not path.is_file():
        pytest.skip(f"shared test volume {path} is absent")
    return path


# -- real MRI volumes (../shared/data) ----------------------------------------------------
def test_colin27_matches_nibabel_transposed():
    # Uses ../shared/data/mri_colin27_t1.nii.gz (skips when absent).
    nib = pytest.importorskip("nibabel")
    vol = load_volume(need(COLIN))
    raw = np.asanyarray(nib.load(str(COLIN)).dataobj)  # raw[i, j, k], x first
    assert raw.shape == (181, 217, 181)
    assert vol.data.shape == (181, 217, 181)  # [z, y, x] = (nz, ny, nx)
    assert vol.shape_xyz == (181, 217, 181)
    assert vol.data.dtype == np.uint8 and vol.data.flags.c_contiguous
    assert vol.spacing == (1.0, 1.0, 1.0)
    assert vol.metadata["orientation"] == "RAS"
    for i, j, k in [(90, 108, 90), (60, 150, 100), (120, 40, 70)]:
        assert vol.data[k, j, i] == raw[i, j, k]
    assert vol.data[90, 108, 90] == raw[90, 108, 90] > 0  # a brain voxel, not background
    np.testing.assert_array_equal(vol.data, raw.transpose(2, 1, 0))
    assert vol.data_range == (float(raw.min()), float(raw.max()))
    np.testing.assert_allclose(vol.extent, (180, 216, 180))


def test_small_mri_is_anisotropic_int16():
    # Uses ../shared/data/mri_t1_small.nii.gz (skips when absent).
    nib = pytest.importorskip("nibabel")
    vol = load_volume(need(SMALL))
    raw = np.asanyarray(nib.load(str(SMALL)).dataobj)
    assert raw.shape == (128, 128, 62)
    assert vol.data.shape == (62, 128, 128)
    assert vol.data.dtype == np.int16
    assert vol.spacing == (2.0, 2.0, 3.0)
    np.testing.assert_allclose(vol.extent, (254, 254, 183))
    np.testing.assert_allclose(vol.box_min, (-127, -127, -91.5))
    assert value_scale(vol) == 65535 and value_offset(vol) == -32768
    assert vol.metadata["orientation"] == "LSA"
    i, j, k = np.unravel_index(np.argmax(raw), raw.shape)
    assert vol.data[k, j, i] == raw[i, j, k] == 255
    assert vol.data[31, 64, 64] == raw[64, 64, 31]
    np.testing.assert_array_equal(vol.data, raw.transpose(2, 1, 0))


# -- Volume model ------------------------------------------------------------------------
def test_geometry_follows_conventions():
    vol = Volume(np.zeros((NZ, NY, NX), np.float32), spacing=(0.5, 2.0, 3.0))
    assert vol.shape_xyz == (NX, NY, NZ)
    np.testing.assert_array_equal(vol.extent, (2.0, 6.0, 6.0))
    np.testing.assert_array_equal(vol.box_min, (-1.0, -3.0, -3.0))
    np.testing.assert_array_equal(vol.box_max, (1.0, 3.0, 3.0))
    x, y, z = vol.node_positions()
    # node (i, j, k) at (i sx - ex/2, ...): first node on box_min, last on box_max
    np.testing.assert_allclose(x, [-1.0, -0.5, 0.0, 0.5, 1.0])
    np.testing.assert_allclose(y, [-3.0, -1.0, 1.0, 3.0])
    np.testing.assert_allclose(z, [-3.0, 0.0, 3.0])


@pytest.mark.parametrize("dtype, scale", [("uint8", 255), ("uint16", 65535), ("int16", 65535),
                                          ("float32", 1)])
def test_gl_value_scale(dtype, scale):
    vol = Volume(coded(dtype))
    assert vol.data.dtype == dtype and vol.notes == ()
    assert value_scale(vol) == scale
    assert vol.data_range == (0.0, 234.0)
    # uint8 is uploaded as 16 bits (slicer.gl.gpu.texture_data).
    assert texture_nbytes(vol) == NX * NY * NZ * {"uint8": 2}.get(dtype, np.dtype(dtype).itemsize)


@pytest.mark.parametrize("dtype, values, expect", [
    ("int32", (0, 255), "uint8"), ("int64", (0, 40000), "uint16"), ("int32", (-5, 300), "int16"),
    ("int8", (-3, 3), "int16"), ("uint32", (7, 65535), "uint16"), ("bool", (0, 1), "uint8")])
def test_integer_types_convert_losslessly(dtype, values, expect):
    data = np.full((NZ, NY, NX), values[0], dtype=dtype)
    data[1, 2, 3] = values[1]
    vol = Volume(data)
    assert vol.data.dtype == expect
    np.testing.assert_array_equal(vol.data.astype(np.int64), data.astype(np.int64))
    assert vol.notes and expect in vol.notes[0]


def test_integers_out_of_range_are_refused():
    data = np.zeros((NZ, NY, NX), np.int32)
    data[0, 0, 0], data[0, 0, 1] = -1, 70000
    with pytest.raises(InputError, match=r"int32 with values -1\.\.70000.*float32"):
        Volume(data)


def test_float64_becomes_float32_with_a_note():
    data = np.linspace(0, 1, NX * NY * NZ).reshape(NZ, NY, NX)
    vol = Volume(data)
    assert vol.data.dtype == np.float32
    np.testing.assert_allclose(vol.data, data, rtol=1e-7)
    assert vol.notes == ("converted float64 to float32",)
    with pytest.raises(InputError, match="beyond the float32 range"):
        Volume(np.full((2, 2, 2), 1e300))


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_values_are_refused(bad):
    for dtype in ("float32", "float64"):
        data = np.zeros((NZ, NY, NX), dtype)
        data[1, 1, 1] = bad
        with pytest.raises(InputError, match=r"'probe' has 1 NaN or infinite value.*nan_to_num"):
            Volume(data, name="probe")


def test_dimensions_are_checked():
    with pytest.raises(InputError, match=r"has 2 dimensions \(shape \(4, 5\)\)"):
        Volume(np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match="has 4 dimensions"):
        Volume(np.zeros((3, 4, 5, 2), np.uint8))
    vol = Volume(coded()[..., None])  # trailing singleton: squeezed
    assert vol.data.shape == (NZ, NY, NX)
    with pytest.raises(InputError, match="at least 2 nodes per axis"):
        Volume(np.zeros((1, 4, 5), np.uint8))
    with pytest.raises(InputError, match="dtype complex128"):
        Volume(np.zeros((2, 2, 2), complex))


@pytest.mark.parametrize("spacing", [(1, 1, 0), (1, -2, 1), (1, 1), (1, np.nan, 1), "abc"])
def test_bad_spacing(spacing):
    with pytest.raises(InputError, match="must be three finite lengths > 0"):
        Volume(coded(), spacing=spacing)


def test_big_endian_array_becomes_native():
    vol = Volume(coded(">u2"))
    assert vol.data.dtype == np.uint16 and vol.data.dtype.isnative
    np.testing.assert_array_equal(vol.data, coded())


def test_resolve_range():
    vol = Volume(coded("float32") - 10)
    assert vol.resolve_range(None, (0, 1)) == ((0.0, 1.0), "transfer-function domain")
    assert vol.resolve_range("data", (0, 1)) == ((-10.0, 224.0), "data range")
    assert vol.resolve_range((5, 7.5), (0, 1)) == ((5.0, 7.5), "--range")
    with pytest.raises(InputError, match=r"scalar_range \(--range\) \(3, 3\) must be finite with lo < hi"):
        vol.resolve_range((3, 3), (0, 1))
    with pytest.raises(InputError, match="lo < hi"):
        vol.resolve_range((0, np.nan), (0, 1))
    with pytest.raises(InputError, match="must be two numbers"):
        vol.resolve_range((1, 2, 3), (0, 1))
    with pytest.raises(InputError, match="not understood"):
        vol.resolve_range("auto", (0, 1))
    with pytest.raises(InputError, match="transfer function's domain"):
        vol.resolve_range(None, (1, 0))
    flat = Volume(np.full((2, 2, 2), 4.0, np.float32), name="flat")
    with pytest.raises(InputError, match=r"'flat' is constant \(4\).*--range LO HI"):
        flat.resolve_range("data", (0, 1))


def test_fraction_outside():
    vol = Volume(coded())  # 60 distinct values 0..234
    values = coded().ravel()
    assert vol.fraction_outside(0, 234) == 0.0
    assert vol.fraction_outside(10, 200) == np.mean((values < 10) | (values > 200))
    assert vol.fraction_outside(1000, 2000) == 1.0


def reference_box_downsample(data, f):
    """Mean of each f-block, partial last blocks included: plain loops, float64."""
    nz, ny, nx = data.shape
    fx, fy, fz = f
    out = np.zeros((-(-nz // fz), -(-ny // fy), -(-nx // fx)))
    for k in range(out.shape[0]):
        for j in range(out.shape[1]):
            for i in range(out.shape[2]):
                block = data[k * fz:(k + 1) * fz, j * fy:(j + 1) * fy, i * fx:(i + 1) * fx]
                out[k, j, i] = block.astype(np.float64).mean()
    return out


def test_downsample_box_and_stride():
    rng = np.random.default_rng(3)
    data = rng.random((7, 6, 9)).astype(np.float32)
    vol = Volume(data, spacing=(1.0, 2.0, 0.5), name="r")
    half = vol.downsample(2)
    assert half.shape_xyz == (5, 3, 4) and half.spacing == (2.0, 4.0, 1.0)
    np.testing.assert_allclose(half.data, reference_box_downsample(data, (2, 2, 2)), rtol=1e-6)
    mixed = vol.downsample((3, 1, 2))
    np.testing.assert_allclose(mixed.data, reference_box_downsample(data, (3, 1, 2)), rtol=1e-6)
    assert mixed.spacing == (3.0, 2.0, 1.0)
    strided = vol.downsample(2, method="stride")
    np.testing.assert_array_equal(strided.data, data[::2, ::2, ::2])
    # Odd node counts with (n - 1) divisible by the factor keep the extent under stride.
    np.testing.assert_allclose(Volume(data[:, :5, :]).downsample(2, method="stride").extent,
                               Volume(data[:, :5, :]).extent)


def test_downsample_integer_rounds_and_keeps_dtype():
    data = np.array([[[0, 1], [2, 4]], [[255, 255], [1, 0]]], np.uint8)
    down = Volume(np.tile(data, (2, 2, 2))).downsample(2)
    assert down.data.dtype == np.uint8
    np.testing.assert_array_equal(down.data, np.rint(reference_box_downsample(np.tile(data, (2, 2, 2)),
                                                                              (2, 2, 2))))


def test_downsample_errors():
    vol = Volume(coded())
    with pytest.raises(InputError, match="whole number >= 1"):
        vol.downsample(1.5)
    with pytest.raises(InputError, match="whole number >= 1"):
        vol.downsample(0)
    with pytest.raises(InputError, match="whole number >= 1"):
        vol.downsample((2, 2))
    with pytest.raises(InputError, match="fewer than 2 nodes"):
        vol.downsample(3)
    with pytest.raises(InputError, match="method 'cubic' is unknown"):
        vol.downsample(2, method="cubic")


def test_check_gl_limits():
    vol = Volume(np.zeros((100, 40, 300), np.uint16), name="big")
    assert check_gl_limits(vol, max_3d_texture_size=300, memory_budget_bytes=2_400_000) == 2_400_000
    with pytest.raises(InputError, match=r"'big' \(300x40x100 uint16\) has 300 nodes along x, more "
                                         r"than this GPU's GL_MAX_3D_TEXTURE_SIZE of 256; downsample "
                                         r"it by 2 \(Volume\.downsample\(2\)\)"):
        check_gl_limits(vol, max_3d_texture_size=256, memory_budget_bytes=10**9)
    with pytest.raises(InputError, match=r"needs 2\.3 MiB .* budget of 0\.1 MiB; downsample it by 3"):
        check_gl_limits(vol, max_3d_texture_size=2048, memory_budget_bytes=100_000)
    # The suggested factor really fits, and the one below it does not.
    small = vol.downsample(3, method="stride")
    assert check_gl_limits(small, max_3d_texture_size=2048, memory_budget_bytes=100_000) <= 100_000
    with pytest.raises(InputError):
        check_gl_limits(vol.downsample(2, method="stride"), max_3d_texture_size=2048,
                        memory_budget_bytes=100_000)
    with pytest.raises(InputError, match="crop it; downsampling alone cannot make it fit"):
        check_gl_limits(vol, max_3d_texture_size=2048, memory_budget_bytes=10)
    # uint8 takes 2 bytes per texel on the GPU: 100*40*300*2 bytes; the factor counts them too.
    byte = Volume(np.zeros((100, 40, 300), np.uint8), name="byte")
    with pytest.raises(InputError, match=r"needs 2\.3 MiB .* budget of 0\.1 MiB; downsample it by 3"):
        check_gl_limits(byte, max_3d_texture_size=2048, memory_budget_bytes=100_000)


# -- readers: numpy ----------------------------------------------------------------------
def test_npy_round_trip(tmp_path):
    np.save(tmp_path / "v.npy", coded())
    vol = load_volume(tmp_path / "v.npy", spacing=(1, 2, 3))
    np.testing.assert_array_equal(vol.data, coded())
    assert vol.spacing == (1.0, 2.0, 3.0) and vol.name == "v"
    assert vol.source == str(tmp_path / "v.npy") and vol.metadata["format"] == "npy"
    assert load_volume(tmp_path / "v.npy", name="other").spacing == (1.0, 1.0, 1.0)


def test_npz_keys(tmp_path):
    np.savez(tmp_path / "a.npz", coded())
    np.savez(tmp_path / "b.npz", data=coded(), spacing=[0.5, 0.25, 2])
    np.savez(tmp_path / "c.npz", volume=coded("float32"), labels=np.zeros(3))
    np.savez(tmp_path / "d.npz", one=coded(), two=coded())
    assert load_volume(tmp_path / "a.npz").spacing == (1.0, 1.0, 1.0)
    b = load_volume(tmp_path / "b.npz")
    np.testing.assert_array_equal(b.data, coded())
    assert b.spacing == (0.5, 0.25, 2.0)
    assert load_volume(tmp_path / "b.npz", spacing=(3, 3, 3)).spacing == (3.0, 3.0, 3.0)
    assert load_volume(tmp_path / "c.npz").data.dtype == np.float32
    with pytest.raises(InputError, match=r"holds arrays \['one', 'two'\]; store the volume under the key"):
        load_volume(tmp_path / "d.npz")
    np.savez(tmp_path / "e.npz", data=coded(), spacing=[1, 0, 1])
    with pytest.raises(InputError, match="spacing.*must be three finite lengths > 0"):
        load_volume(tmp_path / "e.npz")


# -- readers: raw --------------------------------------------------------------------------
def test_raw_by_name_convention(tmp_path):
    path = tmp_path / f"head_{NX}x{NY}x{NZ}_uint16.raw"
    coded().tofile(path)
    vol = load_volume(path)
    np.testing.assert_array_equal(vol.data, coded())
    assert vol.name == f"head_{NX}x{NY}x{NZ}_uint16"
    other = tmp_path / f"ct_int16_{NX}X{NY}X{NZ}.raw"  # dtype first, upper-case X
    coded("int16").tofile(other)
    np.testing.assert_array_equal(load_volume(other, spacing=(1, 1, 2)).data, coded("int16"))


def test_raw_explicit_options_and_big_endian(tmp_path):
    path = tmp_path / "scan.bin"
    coded(">f4").tofile(path)
    vol = load_volume(path, shape=(NX, NY, NZ), dtype="float32", endian="big", spacing=(1, 1, 4))
    np.testing.assert_array_equal(vol.data, coded("float32"))
    assert vol.spacing == (1.0, 1.0, 4.0)
    # A file with an unknown suffix is raw when a shape is given.
    odd = tmp_path / "scan.vol"
    coded("uint8").tofile(odd)
    np.testing.assert_array_equal(load_volume(odd, shape=(NX, NY, NZ), dtype=np.uint8).data,
                                  coded("uint8"))
    # Reading big-endian bytes as little gives other numbers: endianness matters.
    assert not np.array_equal(load_volume(path, shape=(NX, NY, NZ), dtype="float32",
                                          endian="little").data, coded("float32"))


@pytest.mark.parametrize("sidecar_name", ["vol.raw.json", "vol.json"])
def test_raw_sidecar(tmp_path, sidecar_name):
    path = tmp_path / "vol.raw"
    path.write_bytes(b"HEADER!!" + coded(">i2").tobytes())
    (tmp_path / sidecar_name).write_text(json.dumps(
        {"shape": [NX, NY, NZ], "dtype": "int16", "spacing": [0.5, 0.5, 1.5], "endian": "big",
         "offset": 8, "name": "knee"}))
    vol = load_volume(path)
    assert vol.name == "knee"
    np.testing.assert_array_equal(vol.data, coded("int16"))
    assert vol.spacing == (0.5, 0.5, 1.5)
    assert vol.metadata["sidecar"] == str(tmp_path / sidecar_name)
    assert load_volume(path, spacing=(2, 2, 2)).spacing == (2.0, 2.0, 2.0)  # arguments win


def test_raw_errors(tmp_path):
    path = tmp_path / "vol_5x4x3_uint16.raw"
    path.write_bytes(coded().tobytes()[:-2])
    with pytest.raises(InputError, match=r"has 118 data bytes but shape 5x4x3 of uint16 needs 120 "
                                         r"\(5\*4\*3\*2\); check the shape, dtype and offset"):
        load_volume(path)
    anonymous = tmp_path / "anonymous.raw"
    anonymous.write_bytes(bytes(60))
    with pytest.raises(InputError, match="does not say its shape and dtype; pass --shape X Y Z"):
        load_volume(anonymous)
    with pytest.raises(InputError, match="does not say its dtype"):
        load_volume(anonymous, shape=(5, 4, 3))
    with pytest.raises(InputError, match="dtype 'uint12' .* is unknown"):
        load_volume(anonymous, shape=(5, 4, 3), dtype="uint12")
    with pytest.raises(InputError, match="endian 'middle' .* is unknown"):
        load_volume(anonymous, shape=(5, 4, 3), dtype="uint8", endian="middle")
    with pytest.raises(InputError, match=r"shape \(5, 4\) .* must be three positive whole numbers"):
        load_volume(anonymous, shape=(5, 4), dtype="uint8")
    (tmp_path / "anonymous.json").write_text('{"shape": [5, 4, 3], "dtpye": "uint8"}')
    with pytest.raises(InputError, match=r"unknown key\(s\) \['dtpye'\]"):
        load_volume(anonymous)
    (tmp_path / "anonymous.json").write_text('{"shape": [5, 4, 3],')
    with pytest.raises(InputError, match="is not valid JSON"):
        load_volume(anonymous)


# -- readers: file-level errors ---------------------------------------------------------------
def test_file_errors(tmp_path):
    with pytest.raises(InputError, match="does not exist; check the path"):
        load_volume(tmp_path / "missing.nii.gz")
    with pytest.raises(InputError, match="is a directory"):
        load_volume(tmp_path)
    (tmp_path / "v.xyz").write_bytes(b"x")
    with pytest.raises(InputError, match=r"unknown suffix; use one of \.npy"):
        load_volume(tmp_path / "v.xyz")
    np.save(tmp_path / "v.npy", coded())
    with pytest.raises(InputError, match="option shape is only for raw files"):
        load_volume(tmp_path / "v.npy", shape=(5, 4, 3))
    (tmp_path / "bad.npy").write_bytes(b"not numpy")
    with pytest.raises(InputError, match="is not a readable .npy array"):
        load_volume(tmp_path / "bad.npy")
    (tmp_path / "bad.nii.gz").write_bytes(gzip.compress(b"not nifti" * 50))
    with pytest.raises(InputError, match="NIfTI file .* cannot be read"):
        load_volume(tmp_path / "bad.nii.gz")
    np.save(tmp_path / "flat.npy", np.zeros((4, 5), np.uint8))
    with pytest.raises(InputError, match=r"'.*flat\.npy' has 2 dimensions"):
        load_volume(tmp_path / "flat.npy")


def test_missing_optional_reader_names_the_extra(tmp_path, monkeypatch):
    (tmp_path / "v.nii").write_bytes(b"x")
    (tmp_path / "v.nrrd").write_bytes(b"x")
    # A None entry in sys.modules makes `import` fail as if the package were not installed.
    monkeypatch.setitem(sys.modules, "nibabel", None)
    monkeypatch.setitem(sys.modules, "nrrd", None)
    with pytest.raises(InputError, match=r"needs nibabel.*pip install preint-slicer\[io\]"):
        load_volume(tmp_path / "v.nii")
    with pytest.raises(InputError, match=r"needs pynrrd.*pip install preint-slicer\[io\]"):
        load_volume(tmp_path / "v.nrrd")


# -- readers: NIfTI and NRRD (written with their own libraries) -------------------------------
@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_round_trip(tmp_path, suffix):
    nib = pytest.importorskip("nibabel")
    xyz = np.ascontiguousarray(coded("int16").transpose(2, 1, 0))  # [i, j, k] as nibabel holds it
    affine = np.diag([0.8, 1.2, 2.5, 1.0])
    nib.save(nib.Nifti1Image(xyz, affine), str(tmp_path / f"t{suffix}"))
    vol = load_volume(tmp_path / f"t{suffix}")
    np.testing.assert_array_equal(vol.data, coded("int16"))
    assert vol.data.dtype == np.int16
    np.testing.assert_allclose(vol.spacing, (0.8, 1.2, 2.5), rtol=1e-6)
    np.testing.assert_allclose(vol.metadata["affine"], affine, rtol=1e-7)  # float32 header
    assert vol.metadata["orientation"] == "RAS" and vol.name == "t"
    # 4D with one time point is squeezed.
    nib.save(nib.Nifti1Image(xyz[..., None], affine), str(tmp_path / f"t4{suffix}"))
    np.testing.assert_array_equal(load_volume(tmp_path / f"t4{suffix}").data, coded("int16"))


@pytest.mark.parametrize("suffix", [".mgh", ".mgz"])
def test_freesurfer_mgh_round_trip_and_frames(tmp_path, suffix):
    """FreeSurfer's conformed orientation (LIA, as T1.mgz) written by nibabel; 4D frames by time."""
    nib = pytest.importorskip("nibabel")
    xyz = np.ascontiguousarray(coded("int16").transpose(2, 1, 0))
    lia = np.array([[-1.0, 0, 0, 3], [0, 0, 1, -2], [0, -1, 0, 5], [0, 0, 0, 1]])
    nib.save(nib.MGHImage(xyz, lia), str(tmp_path / f"T1{suffix}"))
    vol = load_volume(tmp_path / f"T1{suffix}")
    np.testing.assert_array_equal(vol.data, coded("int16"))
    np.testing.assert_allclose(vol.affine, lia, atol=1e-6)
    assert vol.axis_codes == "LIA" and vol.name == "T1" and vol.metadata["format"] == "mgh"
    frames = np.stack([xyz + 1000 * t for t in range(3)], -1)
    nib.save(nib.MGHImage(frames, lia), str(tmp_path / f"f{suffix}"))
    vol = load_volume(tmp_path / f"f{suffix}", time=2)
    np.testing.assert_array_equal(vol.data, coded("int16") + 2000)
    assert (vol.metadata["time"], vol.metadata["time_count"]) == (2, 3)
    with pytest.raises(InputError, match=r"MGH file .*f\.mg.' has 3 time points \(4th axis\); choose one"):
        load_volume(tmp_path / f"f{suffix}")
    with pytest.raises(InputError, match=r"has no channel axis"):
        load_volume(tmp_path / f"f{suffix}", time=0, channel=0)
    whole = (tmp_path / f"T1{suffix}").read_bytes()
    (tmp_path / f"cut{suffix}").write_bytes(whole[:len(whole) // 2])
    with pytest.raises(InputError, match=r"MGH file .*cut\.mg.' (has \d+ bytes but .* truncated|cannot be read)"):
        load_volume(tmp_path / f"cut{suffix}")


@pytest.mark.parametrize("suffix", [".nii", ".nii.gz"])
def test_nifti_blocks_chosen_by_time_and_channel(tmp_path, suffix):
    """4D (time) and 5D (components) NIfTI: one block is read, with every index checked."""
    nib = pytest.importorskip("nibabel")
    xyz = np.ascontiguousarray(coded("int16").transpose(2, 1, 0))
    affine = np.diag([0.8, 1.2, 2.5, 1.0])
    series = np.stack([xyz + 1000 * t for t in range(3)], -1)            # (5, 4, 3, 3)
    nib.save(nib.Nifti1Image(series, affine), str(tmp_path / f"t{suffix}"))
    for t in range(3):
        vol = load_volume(tmp_path / f"t{suffix}", time=t)
        np.testing.assert_array_equal(vol.data, coded("int16") + 1000 * t)
        assert vol.metadata["time"] == t and vol.spacing == pytest.approx((0.8, 1.2, 2.5))
    with pytest.raises(InputError, match=r"has 3 time points \(4th axis\); choose one with "
                                         r"--time / time= from 0\.\.2"):
        load_volume(tmp_path / f"t{suffix}")
    with pytest.raises(InputError, match=r"time 3 of NIfTI file .* is not one of 0\.\.2"):
        load_volume(tmp_path / f"t{suffix}", time=3)
    with pytest.raises(InputError, match=r"has no channel axis .*leave --channel"):
        load_volume(tmp_path / f"t{suffix}", time=0, channel=0)
    vectors = np.stack([series + 10000 * c for c in range(2)], -1)       # (5, 4, 3, 3, 2)
    nib.save(nib.Nifti1Image(vectors, affine), str(tmp_path / f"v{suffix}"))
    vol = load_volume(tmp_path / f"v{suffix}", time=2, channel=1)
    np.testing.assert_array_equal(vol.data, coded("int16") + 2000 + 10000)
    assert (vol.metadata["time"], vol.metadata["channel"]) == (2, 1)
    with pytest.raises(InputError, match=r"has 2 channels \(5th axis\)"):
        load_volume(tmp_path / f"v{suffix}", time=0)
    with pytest.raises(InputError, match=r"no channel labelled 'red'"):
        load_volume(tmp_path / f"v{suffix}", time=0, channel="red")
    with pytest.raises(InputError, match=r"has no time axis \(shape \(5, 4, 3\)\)"):
        nib.save(nib.Nifti1Image(xyz, affine), str(tmp_path / f"s{suffix}"))
        load_volume(tmp_path / f"s{suffix}", time=0)
    nib.save(nib.Nifti1Image(vectors[..., None, :], affine), str(tmp_path / f"w{suffix}"))
    with pytest.raises(InputError, match=r"dimensions \[6\] hold more than one block"):
        load_volume(tmp_path / f"w{suffix}", time=0, channel=0)
    with pytest.raises(InputError, match=r"only for Zarr / OME-Zarr stores, NIfTI, MGH, MINC, NRRD, MetaImage, VTK .vti/.pvti and DICOM, but .*a.npy. is npy"):
        np.save(tmp_path / "a.npy", coded())
        load_volume(tmp_path / "a.npy", time=0)


def test_nrrd_round_trip(tmp_path):
    nrrd = pytest.importorskip("nrrd")
    xyz = np.asfortranarray(coded("float32").transpose(2, 1, 0))
    nrrd.write(str(tmp_path / "a.nrrd"), xyz, {"spacings": [0.5, 1.0, 2.0]}, index_order="F")
    vol = load_volume(tmp_path / "a.nrrd")
    np.testing.assert_array_equal(vol.data, coded("float32"))
    assert vol.spacing == (0.5, 1.0, 2.0) and vol.data.flags.c_contiguous
    directions = np.array([[0.0, 0.7, 0.0], [-1.5, 0.0, 0.0], [0.0, 0.0, 3.0]])
    nrrd.write(str(tmp_path / "b.nrrd"), xyz.astype(np.uint16),
               {"space": "left-posterior-superior", "space directions": directions,
                "space origin": [1.0, 2.0, 3.0], "endian": "big", "encoding": "gzip"},
               index_order="F")
    vol = load_volume(tmp_path / "b.nrrd")
    np.testing.assert_array_equal(vol.data, coded())
    np.testing.assert_allclose(vol.spacing, (0.7, 1.5, 3.0))
    assert vol.metadata["space"] == "left-posterior-superior"
    # LPS -> RAS+ flips x and y: i runs posterior, j right, k superior; node 0 at (-1, -2, 3).
    assert vol.metadata["orientation"] == vol.axis_codes == "PRS"
    np.testing.assert_array_equal(vol.affine @ [0, 0, 0, 1], (-1, -2, 3, 1))
    # C-order writing of the same [z, y, x] array gives the same file content.
    nrrd.write(str(tmp_path / "c.nrrd"), coded(), index_order="C")
    np.testing.assert_array_equal(load_volume(tmp_path / "c.nrrd").data, coded())


def test_nrrd_blocks_chosen_by_kind(tmp_path):
    """A diffusion-style list axis first (space direction 'none'), and a time axis last."""
    nrrd = pytest.importorskip("nrrd")
    xyz = coded("float32").transpose(2, 1, 0)
    dwi = np.stack([xyz + 1000 * g for g in range(4)], 0)               # [list, x, y, z]
    none = [np.nan] * 3
    nrrd.write(str(tmp_path / "dwi.nrrd"), np.asfortranarray(dwi),
               {"kinds": ["list", "domain", "domain", "domain"], "space": "right-anterior-superior",
                "space directions": np.array([none, [0.5, 0, 0], [0, 1, 0], [0, 0, 2]], float),
                "space origin": [0.0, 0.0, 0.0]}, index_order="F")
    vol = load_volume(tmp_path / "dwi.nrrd", channel=3)
    np.testing.assert_array_equal(vol.data, coded("float32") + 3000)
    assert vol.spacing == (0.5, 1.0, 2.0) and vol.metadata["channel"] == 3
    with pytest.raises(InputError, match=r"has 4 channels \(axis 0, kind list\).* from 0\.\.3"):
        load_volume(tmp_path / "dwi.nrrd")
    with pytest.raises(InputError, match=r"has no time axis"):
        load_volume(tmp_path / "dwi.nrrd", time=0)
    series = np.stack([xyz + 1000 * t for t in range(2)], -1)           # [x, y, z, time]
    nrrd.write(str(tmp_path / "ts.nrrd"), np.asfortranarray(series),
               {"kinds": ["domain", "domain", "domain", "time"], "spacings": [1, 2, 3, np.nan]},
               index_order="F")
    vol = load_volume(tmp_path / "ts.nrrd", time=1)
    np.testing.assert_array_equal(vol.data, coded("float32") + 1000)
    assert vol.spacing == (1.0, 2.0, 3.0)
    with pytest.raises(InputError, match=r"time 2 of NRRD file .* is not one of 0\.\.1"):
        load_volume(tmp_path / "ts.nrrd", time=2)
    two = np.stack([dwi, dwi], -1)                                      # two list axes
    nrrd.write(str(tmp_path / "two.nrrd"), np.asfortranarray(two),
               {"kinds": ["list", "domain", "domain", "domain", "vector"]}, index_order="F")
    with pytest.raises(InputError, match=r"axes 0 and 4 that both hold several channel points"):
        load_volume(tmp_path / "two.nrrd", channel=0)


# -- readers: MetaImage (headers written by hand) ---------------------------------------------
def mhd_header(element_type="MET_USHORT", msb=False, datafile="LOCAL", extra=()):
    lines = ["ObjectType = Image", "NDims = 3", "BinaryData = True",
             f"BinaryDataByteOrderMSB = {msb}", f"DimSize = {NX} {NY} {NZ}",
             "ElementSpacing = 0.5 0.75 2", "AnatomicalOrientation = RAI",
             f"ElementType = {element_type}", *extra, f"ElementDataFile = {datafile}"]
    return ("\n".join(lines) + "\n").encode()


def test_mhd_with_separate_data_file(tmp_path):
    coded().tofile(tmp_path / "img.raw")
    (tmp_path / "img.mhd").write_bytes(mhd_header(datafile="img.raw"))
    vol = load_volume(tmp_path / "img.mhd")
    np.testing.assert_array_equal(vol.data, coded())
    assert vol.spacing == (0.5, 0.75, 2.0) and vol.metadata["AnatomicalOrientation"] == "RAI"
    assert not vol.oriented          # no TransformMatrix/Offset: nothing says where it lies
    (tmp_path / "gone.mhd").write_bytes(mhd_header(datafile="gone.raw"))
    with pytest.raises(InputError, match="names data file 'gone.raw', which does not exist"):
        load_volume(tmp_path / "gone.mhd")


@pytest.mark.parametrize("element_type, dtype", [("MET_UCHAR", "u1"), ("MET_USHORT", "u2"),
                                                 ("MET_SHORT", "i2"), ("MET_FLOAT", "f4")])
@pytest.mark.parametrize("msb", [False, True])
def test_mha_local_types_and_byte_order(tmp_path, element_type, dtype, msb):
    stored = coded(np.dtype(dtype).newbyteorder(">" if msb else "<"))
    (tmp_path / "v.mha").write_bytes(mhd_header(element_type, msb) + stored.tobytes())
    vol = load_volume(tmp_path / "v.mha")
    assert vol.data.dtype == np.dtype(dtype) and vol.data.flags.writeable
    np.testing.assert_array_equal(vol.data, coded(dtype))


def test_mha_compressed_and_header_sizes(tmp_path):
    packed = zlib.compress(coded().tobytes())
    (tmp_path / "z.mha").write_bytes(
        mhd_header(extra=["CompressedData = True", f"CompressedDataSize = {len(packed)}"]) + packed)
    np.testing.assert_array_equal(load_volume(tmp_path / "z.mha").data, coded())
    (tmp_path / "h.raw").write_bytes(b"\0" * 16 + coded().tobytes())
    (tmp_path / "h.mhd").write_bytes(mhd_header(datafile="h.raw", extra=["HeaderSize = 16"]))
    np.testing.assert_array_equal(load_volume(tmp_path / "h.mhd").data, coded())
    (tmp_path / "e.mhd").write_bytes(mhd_header(datafile="h.raw", extra=["HeaderSize = -1"]))
    np.testing.assert_array_equal(load_volume(tmp_path / "e.mhd").data, coded())
    (tmp_path / "bad.mha").write_bytes(mhd_header(extra=["CompressedData = True"]) + b"garbage")
    with pytest.raises(InputError, match="marked CompressedData but does not inflate"):
        load_volume(tmp_path / "bad.mha")


def test_mha_errors(tmp_path):
    (tmp_path / "short.mha").write_bytes(mhd_header() + coded().tobytes()[:-4])
    with pytest.raises(InputError, match="has 116 data bytes but DimSize 5x4x3 of MET_USHORT needs 120"):
        load_volume(tmp_path / "short.mha")
    (tmp_path / "type.mha").write_bytes(mhd_header("MET_LONG_LONG") + bytes(480))
    with pytest.raises(InputError, match="ElementType 'MET_LONG_LONG'; use one of MET_UCHAR"):
        load_volume(tmp_path / "type.mha")
    (tmp_path / "flat.mha").write_bytes(
        mhd_header().replace(b"NDims = 3", b"NDims = 2").replace(b"DimSize = 5 4 3", b"DimSize = 5 4")
        .replace(b"ElementSpacing = 0.5 0.75 2", b"ElementSpacing = 1 1") + bytes(40))
    with pytest.raises(InputError, match="has 2 dimensions"):
        load_volume(tmp_path / "flat.mha")
    (tmp_path / "noend.mhd").write_bytes(b"NDims = 3\nDimSize = 5 4 3\n")
    with pytest.raises(InputError, match="has no ElementDataFile line"):
        load_volume(tmp_path / "noend.mhd")
    (tmp_path / "rgb.mha").write_bytes(mhd_header(extra=["ElementNumberOfChannels = 3"]) + bytes(360))
    with pytest.raises(InputError, match=r"has 3 channels \(ElementNumberOfChannels\); choose one with --channel"):
        load_volume(tmp_path / "rgb.mha")
    (tmp_path / "5d.mha").write_bytes(mhd_header().replace(b"NDims = 3", b"NDims = 5")
                                      .replace(b"DimSize = 5 4 3", b"DimSize = 5 4 3 2 2") + bytes(480))
    with pytest.raises(InputError, match="has NDims 5; up to 4 .x y z and time. can be read"):
        load_volume(tmp_path / "5d.mha")


def mha_4d(path, blocks, *, channels, compressed=False):
    """A 4D MetaImage (x y z t) of ``blocks[t][c]`` (each [z, y, x]), channels interleaved, with
    ITK's 4x4 TransformMatrix (a rotation about z in the spatial part) and a 4-number Offset."""
    arr = np.stack([np.stack(b, -1) for b in blocks])            # [t, z, y, x, c]
    payload = arr.astype("<u2").tobytes()
    if compressed:
        payload = zlib.compress(payload)
    lines = ["ObjectType = Image", "NDims = 4", "BinaryData = True", "BinaryDataByteOrderMSB = False",
             f"CompressedData = {compressed}", f"DimSize = {NX} {NY} {NZ} {len(blocks)}",
             "ElementSpacing = 0.5 0.75 2 350", "TransformMatrix = 0 1 0 0 -1 0 0 0 0 0 1 0 0 0 0 1",
             "Offset = 10 20 30 0", f"ElementNumberOfChannels = {channels}", "ElementType = MET_USHORT",
             "ElementDataFile = LOCAL"]
    path.write_bytes(("\n".join(lines) + "\n").encode() + payload)


@pytest.mark.parametrize("compressed", [False, True])
def test_mha_4d_and_vector_blocks_are_chosen_with_time_and_channel(tmp_path, compressed):
    blocks = [[coded() + 1000 * t + 100 * c for c in range(2)] for t in range(3)]
    mha_4d(tmp_path / "4d.mha", blocks, channels=2, compressed=compressed)
    vol = load_volume(tmp_path / "4d.mha", time=2, channel=1)
    np.testing.assert_array_equal(vol.data, blocks[2][1])
    assert (vol.metadata["time"], vol.metadata["time_count"]) == (2, 3)
    assert (vol.metadata["channel"], vol.metadata["channel_count"]) == (1, 2)
    # The spatial part of the 4x4 matrix: i runs along LPS +y (RAS -y), j along LPS -x (RAS +x).
    assert vol.oriented and vol.spacing == (0.5, 0.75, 2.0)
    np.testing.assert_allclose(vol.affine[:3, :3], [[0, 0.75, 0], [-0.5, 0, 0], [0, 0, 2]])
    np.testing.assert_allclose(vol.affine[:3, 3], [-10, -20, 30])
    with pytest.raises(InputError, match=r"has 3 time points \(NDims 4: the 4th DimSize\); choose one"):
        load_volume(tmp_path / "4d.mha", channel=0)
    with pytest.raises(InputError, match=r"time 3 of .* is not one of 0..2"):
        load_volume(tmp_path / "4d.mha", time=3, channel=0)
    mha_4d(tmp_path / "t.mha", [[b[0]] for b in blocks], channels=1, compressed=compressed)
    np.testing.assert_array_equal(load_volume(tmp_path / "t.mha", time=1).data, blocks[1][0])
    with pytest.raises(InputError, match=r"has no channel axis \(DimSize 5 4 3 3, ElementNumberOfChannels 1\)"):
        load_volume(tmp_path / "t.mha", time=1, channel=0)
    (tmp_path / "s.mha").write_bytes(mhd_header() + coded().tobytes())
    with pytest.raises(InputError, match="has no time axis"):
        load_volume(tmp_path / "s.mha", time=0)


# -- voxel -> world affine ------------------------------------------------------------
def test_affine_defaults_to_the_centred_box():
    vol = Volume(np.zeros((NZ, NY, NX), np.float32), spacing=(0.5, 2.0, 3.0))
    assert not vol.oriented and vol.axis_codes == "RAS" and not vol.oblique
    np.testing.assert_array_equal(vol.box_to_world, np.eye(4))
    # node (0, 0, 0) sits on box_min, the last node on box_max
    np.testing.assert_array_equal(vol.affine @ [0, 0, 0, 1], [*vol.box_min, 1])
    np.testing.assert_array_equal(vol.affine @ [NX - 1, NY - 1, NZ - 1, 1], [*vol.box_max, 1])


def test_oriented_affine_gives_spacing_codes_and_box_frame():
    a = np.array([[-2.0, 0, 0, 10], [0, 0, 3, 5], [0, 2, 0, 1], [0, 0, 0, 1]])
    vol = Volume(np.zeros((NZ, NY, NX), np.float32), affine=a)
    assert vol.oriented and vol.spacing == (2.0, 2.0, 3.0) and vol.axis_codes == "LSA"
    # every node maps to the same world point through the affine and through the box frame
    idx = np.array([[1, 2, 1, 1], [NX - 1, 0, NZ - 1, 1]], dtype=np.float64)
    local = idx[:, :3] * vol.spacing + vol.box_min
    via_box = (vol.box_to_world @ np.c_[local, np.ones(2)].T).T
    np.testing.assert_allclose(via_box, (a @ idx.T).T, atol=1e-12)
    assert abs(np.linalg.det(vol.rotation) - 1) < 1e-12        # this LSA is a proper rotation of RAS


def test_sheared_affine_is_refused():
    a = np.eye(4)
    a[0, 1] = 0.1
    with pytest.raises(InputError, match="shear"):
        Volume(np.zeros((NZ, NY, NX), np.float32), affine=a)
