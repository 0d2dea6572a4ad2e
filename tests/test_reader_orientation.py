"""Patient orientation in the readers: every format's header gives the same RAS+ affine.

World = RAS+ patient millimetres.  NIfTI (nibabel) is RAS+ already; NRRD names
its space; MetaImage (ITK) and DICOM are LPS, so x and y flip.  The same patient
geometry written in each format must give the same voxel -> world affine.
"""
from pathlib import Path

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers import load_volume

SHARED = Path(__file__).resolve().parents[2] / "shared" / "data"
COLIN = SHARED / "mri_colin27_t1.nii.gz"
SMALL = SHARED / "mri_t1_small.nii.gz"
LPS = np.diag([-1.0, -1.0, 1.0, 1.0])
NX, NY, NZ = 5, 4, 3


def need(path):
    if not path.is_file():
        pytest.skip(f"shared test volume {path} is absent")
    return path


def coded():
    z, y, x = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (100 * z + 10 * y + x).astype(np.int16)


def geometry(oblique):
    """A voxel -> RAS affine: an LSA-like signed permutation, or an oblique rotation."""
    if oblique:
        c, s = np.cos(0.3), np.sin(0.3)
        rot = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]) @ np.array([[1, 0, 0], [0, 0, -1], [0, 1, 0]])
    else:
        rot = np.array([[-1.0, 0, 0], [0, 0, 1], [0, 1, 0]])      # i -> L, j -> S, k -> A
    a = np.eye(4)
    a[:3, :3] = rot * np.array([0.75, 1.25, 2.5])
    a[:3, 3] = (-90.5, 12.25, 33.0)
    return a


def write_nifti(path, data, affine):
    nib = pytest.importorskip("nibabel")
    nib.save(nib.Nifti1Image(np.ascontiguousarray(data.transpose(2, 1, 0)), affine), str(path))


def write_nrrd(path, data, affine, space="left-posterior-superior"):
    nrrd = pytest.importorskip("nrrd")
    flip = LPS if space == "left-posterior-superior" else np.eye(4)
    lps = flip @ affine
    nrrd.write(str(path), np.asfortranarray(data.transpose(2, 1, 0)),
               {"space": space, "space directions": lps[:3, :3].T, "space origin": lps[:3, 3]},
               index_order="F")


def write_mha(path, data, affine):
    """As ITK's MetaImageIO writes it: LPS; TransformMatrix number 3a+b = component b of axis a."""
    lps = LPS @ affine
    spacing = np.linalg.norm(lps[:3, :3], axis=0)
    directions = lps[:3, :3] / spacing                 # columns: unit direction of i, j, k
    fmt = lambda v: " ".join(repr(float(x)) for x in v)  # noqa: E731
    header = ["ObjectType = Image", "NDims = 3", "BinaryData = True",
              "BinaryDataByteOrderMSB = False", f"TransformMatrix = {fmt(directions.T.reshape(-1))}",
              f"Offset = {fmt(lps[:3, 3])}", "CenterOfRotation = 0 0 0",
              f"ElementSpacing = {fmt(spacing)}", f"DimSize = {data.shape[2]} {data.shape[1]} {data.shape[0]}",
              "ElementType = MET_SHORT", "ElementDataFile = LOCAL"]
    path.write_bytes(("\n".join(header) + "\n").encode() + data.astype("<i2").tobytes())


def nodes(vol):
    """World position of every node (nz, ny, nx, 3) through the volume's affine."""
    k, j, i = np.meshgrid(*(np.arange(n) for n in vol.data.shape), indexing="ij")
    idx = np.stack([i, j, k, np.ones_like(i)], -1).astype(np.float64)
    return (idx @ vol.affine.T)[..., :3]


# -- the real scans -----------------------------------------------------------------------
def test_colin27_is_ras_at_its_sform():
    # Uses ../shared/data/mri_colin27_t1.nii.gz (skips when absent).
    vol = load_volume(need(COLIN))
    assert vol.oriented and vol.axis_codes == "RAS" and not vol.oblique
    expect = np.array([[1.0, 0, 0, -90], [0, 1, 0, -125], [0, 0, 1, -71], [0, 0, 0, 1]])
    np.testing.assert_array_equal(vol.affine, expect)
    assert vol.metadata["sform_code"] == "mni"
    np.testing.assert_allclose(vol.center, (0, -17, 19))


def test_small_mri_is_lsa():
    # Uses ../shared/data/mri_t1_small.nii.gz (skips when absent).
    vol = load_volume(need(SMALL))
    assert vol.oriented and vol.axis_codes == "LSA" and vol.metadata["orientation"] == "LSA"
    expect = np.array([[-2.0, 0, 0, 0], [0, 0, 3, -254], [0, 2, 0, 0], [0, 0, 0, 1]])
    np.testing.assert_array_equal(vol.affine, expect)
    assert vol.spacing == (2.0, 2.0, 3.0)
    # Superior is +j: the last row of voxels (j = ny-1) lies 254 mm above the first.
    assert (vol.affine @ [0, 127, 0, 1])[2] - (vol.affine @ [0, 0, 0, 1])[2] == 254


def test_ras_and_lsa_copies_put_every_value_at_the_same_world_point(tmp_path):
    # Uses ../shared/data/mri_t1_small.nii.gz (skips when absent).
    nib = pytest.importorskip("nibabel")
    img = nib.as_closest_canonical(nib.load(str(need(SMALL))))     # the RAS copy
    nib.save(img, str(tmp_path / "ras.nii.gz"))
    ras, lsa = load_volume(tmp_path / "ras.nii.gz"), load_volume(SMALL)
    assert ras.axis_codes == "RAS" and lsa.axis_codes == "LSA"
    assert not np.array_equal(ras.data.shape, lsa.data.shape)       # really reordered
    # Map each LSA voxel's world point into RAS voxel indices and compare the values.
    inv = np.linalg.inv(ras.affine)
    world = nodes(lsa).reshape(-1, 3)
    ijk = np.rint(np.c_[world, np.ones(len(world))] @ inv.T)[:, :3].astype(int)
    np.testing.assert_array_equal(ras.data[ijk[:, 2], ijk[:, 1], ijk[:, 0]], lsa.data.reshape(-1))


# -- one geometry, every format -------------------------------------------------------------
@pytest.mark.parametrize("oblique", [False, True])
def test_nifti_nrrd_metaimage_agree(tmp_path, oblique):
    a = geometry(oblique)
    write_nifti(tmp_path / "v.nii", coded(), a)
    write_nrrd(tmp_path / "lps.nrrd", coded(), a)
    write_nrrd(tmp_path / "ras.nrrd", coded(), a, space="right-anterior-superior")
    write_mha(tmp_path / "v.mha", coded(), a)
    vols = {p: load_volume(tmp_path / p) for p in ("v.nii", "lps.nrrd", "ras.nrrd", "v.mha")}
    for name, vol in vols.items():
        np.testing.assert_array_equal(vol.data, coded())
        assert vol.oriented and vol.oblique == oblique, name
        # NIfTI stores its affine as float32; NRRD and our MetaImage writer keep 17 digits.
        tol = 1e-5 if name.endswith(".nii") and oblique else 1e-9
        np.testing.assert_allclose(vol.affine, a, rtol=0, atol=tol, err_msg=name)
        np.testing.assert_allclose(nodes(vol), nodes(vols["lps.nrrd"]), rtol=0, atol=tol * 100)
    if not oblique:
        assert {v.axis_codes for v in vols.values()} == {"LSA"}


def test_dicom_series_agrees_with_nrrd(tmp_path):
    pytest.importorskip("pydicom")
    from tests.dicom_series import ct_series

    orientation = (0.8, 0.6, 0.0, 0.0, 0.0, -1.0)        # oblique coronal (LPS cosines)
    stored = coded()
    lps = ct_series(tmp_path / "ct", stored, orientation=orientation, intercept=0.0,
                    pixel_spacing=(1.25, 0.75), step=2.5)
    vol = load_volume(tmp_path / "ct")
    write_nrrd(tmp_path / "same.nrrd", stored, LPS @ lps)
    ref = load_volume(tmp_path / "same.nrrd")
    np.testing.assert_allclose(vol.affine, LPS @ lps, rtol=0, atol=1e-9)
    np.testing.assert_allclose(vol.affine, ref.affine, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(vol.data, ref.data)
    assert vol.oblique and vol.axis_codes == "LIP"


def test_spacing_override_keeps_directions_and_origin(tmp_path):
    a = geometry(True)
    write_nrrd(tmp_path / "v.nrrd", coded(), a)
    vol = load_volume(tmp_path / "v.nrrd", spacing=(1, 2, 3))
    assert vol.spacing == pytest.approx((1, 2, 3), abs=1e-12)
    np.testing.assert_allclose(vol.rotation, a[:3, :3] / [0.75, 1.25, 2.5], atol=1e-12)
    np.testing.assert_allclose(vol.affine[:3, 3], a[:3, 3], atol=1e-12)
    assert any("overrides" in n for n in vol.notes)


def test_unoriented_formats_stay_unoriented(tmp_path):
    np.save(tmp_path / "v.npy", coded())
    coded().tofile(tmp_path / f"v_{NX}x{NY}x{NZ}_int16.raw")
    for name in ("v.npy", f"v_{NX}x{NY}x{NZ}_int16.raw"):
        vol = load_volume(tmp_path / name)
        assert not vol.oriented and "affine" not in vol.metadata


@pytest.mark.parametrize("writer", ["nrrd", "mha"])
def test_a_sheared_header_is_resampled_onto_its_rectilinear_grid(tmp_path, writer):
    a = geometry(True)
    a[:3, 2] += 0.4 * a[:3, 0] - 0.3 * a[:3, 1]              # k slants along i and j (shear)
    data = coded().astype(np.float32)                        # 100 k + 10 j + i: linear in the index
    (write_nrrd if writer == "nrrd" else write_mha)(tmp_path / f"s.{writer}", data, a)
    vol = load_volume(tmp_path / f"s.{writer}")
    # Integer files stay integer (MET_SHORT: rounded to the nearest value), float stay float.
    assert vol.data.dtype == (np.float32 if writer == "nrrd" else np.int16)
    assert any("sheared grid" in n for n in vol.notes)
    np.testing.assert_allclose(vol.metadata["sheared_affine"], a, atol=1e-5)
    # Linear in the index is linear in world: each resampled node holds it at its own position.
    kk, jj, ii = np.meshgrid(*(np.arange(n) for n in vol.data.shape), indexing="ij")
    idx = np.linalg.solve(a, vol.affine @ np.stack([ii, jj, kk, np.ones_like(ii)]).reshape(4, -1))
    expected = (100 * idx[2] + 10 * idx[1] + idx[0]).reshape(vol.data.shape)
    inside = ((idx[:3].T >= -1e-6) & (idx[:3].T <= np.array([NX, NY, NZ]) - 1 + 1e-6)).all(1)
    inside = inside.reshape(vol.data.shape)
    np.testing.assert_allclose(vol.data[inside], expected[inside], atol=2e-4 if writer == "nrrd" else 0.5)
    assert inside.sum() >= NX * NY * NZ // 2 and np.all(vol.data[~inside] == 0)
    np.testing.assert_allclose(vol.affine[:3, :3].T @ vol.affine[:3, :3], np.diag(vol.spacing) ** 2,
                               atol=1e-9)                      # no shear left


def test_nifti_codes(tmp_path):
    nib = pytest.importorskip("nibabel")
    xyz = np.ascontiguousarray(coded().transpose(2, 1, 0))
    a = geometry(False)
    img = nib.Nifti1Image(xyz, None)
    img.header.set_zooms((0.75, 1.25, 2.5))
    img.set_qform(a, code="scanner")
    img.set_sform(None, code="unknown")
    nib.save(img, str(tmp_path / "q.nii"))
    vol = load_volume(tmp_path / "q.nii")                     # the qform alone orients it
    np.testing.assert_allclose(vol.affine, a, atol=1e-6)
    assert vol.metadata["qform_code"] == "scanner"
    none = nib.Nifti1Image(xyz, None)
    none.header.set_zooms((0.75, 1.25, 2.5))
    none.set_qform(None, code="unknown")
    none.set_sform(None, code="unknown")
    nib.save(none, str(tmp_path / "none.nii"))
    vol = load_volume(tmp_path / "none.nii")                  # no codes: unoriented, pixdim spacing
    assert not vol.oriented and vol.spacing == (0.75, 1.25, 2.5)
    assert any("orientation is unknown" in n for n in vol.notes)
    sheared = a.copy()
    sheared[0, 1] = 0.5
    both = nib.Nifti1Image(xyz, None)
    both.set_qform(a, code="scanner")
    both.set_sform(sheared, code="aligned")
    nib.save(both, str(tmp_path / "both.nii"))
    vol = load_volume(tmp_path / "both.nii")                  # sheared sform: the qform is used
    np.testing.assert_allclose(vol.affine, a, atol=1e-6)
    assert any("sform has shear" in n for n in vol.notes)


def test_metaimage_header_as_itk_writes_it(tmp_path):
    # Header lines written by SimpleITK 2.x (sitk.WriteImage) for the oblique geometry() above:
    # its direction columns were LPS @ geometry(True)'s unit columns.  Reading it must give
    # geometry(True) back, which pins the TransformMatrix convention to ITK's.
    header = """ObjectType = Image
NDims = 3
BinaryData = True
BinaryDataByteOrderMSB = False
CompressedData = False
TransformMatrix = -0.95533648912560609 0 -0.29552020666133955 -0.29552020666133955 0 0.95533648912560598 0 1 0
Offset = 90.5 -12.25 33
CenterOfRotation = 0 0 0
AnatomicalOrientation = LIA
ElementSpacing = 0.75 1.25 2.5
DimSize = 5 4 3
ElementType = MET_SHORT
ElementDataFile = LOCAL
"""
    (tmp_path / "itk.mha").write_bytes(header.encode() + coded().astype("<i2").tobytes())
    vol = load_volume(tmp_path / "itk.mha")
    np.testing.assert_allclose(vol.affine, geometry(True), rtol=0, atol=1e-12)
    np.testing.assert_array_equal(vol.data, coded())
