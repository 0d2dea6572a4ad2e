"""DICOM series reading (slicer.io.readers.dicom) on small series written here with pydicom."""
import re

import numpy as np
import pytest

from preint.errors import InputError
from slicer.io.readers import load_volume

pydicom = pytest.importorskip("pydicom")
from tests.dicom_series import ct_series, ct_slice  # noqa: E402

LPS = np.diag([-1.0, -1.0, 1.0, 1.0])


def stored(nz=4, ny=5, nx=6):
    """Stored values that name their own index: 1000 + 100 k + 10 j + i."""
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    return (1000 + 100 * k + 10 * j + i).astype(np.int16)


def test_series_sorted_rescaled_and_placed(tmp_path):
    lps = ct_series(tmp_path / "ct", stored(), order=[2, 0, 3, 1])   # files written shuffled
    vol = load_volume(tmp_path / "ct")
    assert vol.data.dtype == np.int16                                  # HU = stored - 1024, lossless
    np.testing.assert_array_equal(vol.data, stored().astype(np.int32) - 1024)
    np.testing.assert_allclose(vol.affine, LPS @ lps, rtol=0, atol=1e-12)
    assert vol.spacing == pytest.approx((0.8, 0.5, 1.5))
    assert vol.axis_codes == "LPS" and not vol.oblique
    assert vol.metadata["SeriesInstanceUID"] == "1.2.3.4.5" and vol.metadata["Modality"] == "CT"
    assert vol.metadata["slice_positions_mm"] == pytest.approx([30, 31.5, 33, 34.5])
    # One file of the series stands for the whole series.
    np.testing.assert_array_equal(load_volume(tmp_path / "ct" / "s002.dcm").data, vol.data)


def test_oblique_series(tmp_path):
    c, s = np.cos(0.4), np.sin(0.4)
    orientation = (c, s, 0.0, 0.0, 0.0, -1.0)
    lps = ct_series(tmp_path / "ob", stored(), orientation=orientation, order=[3, 1, 0, 2])
    vol = load_volume(tmp_path / "ob")
    assert vol.oblique
    np.testing.assert_allclose(vol.affine, LPS @ lps, rtol=0, atol=1e-9)
    np.testing.assert_array_equal(vol.data, stored().astype(np.int32) - 1024)
    # Reversed normal: slices numbered against the normal are still sorted along it.
    lps2 = ct_series(tmp_path / "rev", stored(), orientation=(1, 0, 0, 0, -1, 0))
    np.testing.assert_allclose(load_volume(tmp_path / "rev").affine, LPS @ lps2, atol=1e-12)


@pytest.mark.parametrize("slope, intercept, dtype", [(1.0, 0.0, np.int16), (2.0, -1024.0, np.int16),
                                                     (1.0, 40000.0, np.uint16), (0.5, 0.0, np.float32),
                                                     (1000.0, 0.0, np.float32)])
def test_rescale_keeps_integers_when_lossless(tmp_path, slope, intercept, dtype):
    ct_series(tmp_path / "r", stored(), slope=slope, intercept=intercept)
    vol = load_volume(tmp_path / "r")
    assert vol.data.dtype == dtype
    np.testing.assert_array_equal(vol.data.astype(np.float64), stored() * slope + intercept)


def test_gaps(tmp_path):
    data = stored(nz=5)
    base = np.array([10.0, -20.0, 30.0])
    jitter = [base + [0, 0, z] for z in (0, 1.5, 3.005, 4.5, 6.0)]     # 0.005 mm: uniform enough
    ct_series(tmp_path / "ok", data, positions=jitter)
    vol = load_volume(tmp_path / "ok")
    assert vol.spacing[2] == pytest.approx(1.5) and not vol.notes
    assert "acquired_slice_positions_mm" not in vol.metadata
    twice = [base + [0, 0, z] for z in (0, 1.5, 1.5, 3.0, 4.5)]
    ct_series(tmp_path / "twice", data, positions=twice)
    with pytest.raises(InputError, match="two slices at position 31.5 mm"):
        load_volume(tmp_path / "twice")
    far = [base + [0, 0, z] for z in (0, 1.5, 3.0, 4.5, 150.0)]      # 97 slices at 1.5 mm for 5
    ct_series(tmp_path / "far", data, positions=far)
    with pytest.raises(InputError, match=r"non-uniform slice spacing: 96 slice\(s\) missing between "
                                         r"positions 34\.5 and 180 mm .* need 101 slices for 5"):
        load_volume(tmp_path / "far")


def _linear_in_depth(z):
    """Stored values (5 rows, 6 columns per slice) of a field linear in the slice depth z (mm)."""
    z = np.asarray(z, float)[:, None, None]
    return np.broadcast_to(100 + 40 * z + 3 * np.arange(6), (len(z), 5, 6)).astype(np.int16)


@pytest.mark.parametrize("zs, count, what", [
    ((0, 1.5, 4.5, 6.0, 7.5), 6, r"1 slice\(s\) missing between positions 31\.5 and 34\.5 mm"),
    ((0, 1.5, 3.2, 4.5, 6.0), 5, r"a gap of 1\.7 mm between positions 31\.5 and 33\.2 mm"),
    ((0, 1.0, 2.0, 3.0, 5.0, 7.0, 9.0), 10,                          # 1 mm, then 2 mm
     r"1 slice\(s\) missing between positions 33 and 35 mm .*, and 2 other odd gap\(s\)"),
])
def test_irregular_slices_are_resampled_onto_a_uniform_grid(tmp_path, zs, count, what):
    """Missing files or a change of spacing: the slices interpolated linearly along the normal,
    so a field linear in depth is the same at every resampled slice (rounded), with a note."""
    base = np.array([10.0, -20.0, 30.0])
    ct_series(tmp_path / "s", _linear_in_depth(zs), positions=[base + [0, 0, z] for z in zs],
              intercept=0.0)
    vol = load_volume(tmp_path / "s")
    span = zs[-1] - zs[0]
    grid = np.linspace(0, span, count)
    assert vol.data.shape[0] == count and vol.spacing[2] == pytest.approx(span / (count - 1))
    np.testing.assert_allclose(vol.data, _linear_in_depth(grid), atol=0.5)      # rounded to int16
    assert vol.data.dtype == np.int16
    assert vol.metadata["slice_positions_mm"] == pytest.approx(30 + grid)
    assert vol.metadata["acquired_slice_positions_mm"] == pytest.approx(30 + np.array(zs))
    (note,) = [n for n in vol.notes if "not uniform" in n]
    assert re.search(what, note) and f"onto {count} slices" in note
    # Slices on the grid are copied bit for bit: the first and the last.
    np.testing.assert_array_equal(vol.data[0], _linear_in_depth([0])[0])
    np.testing.assert_array_equal(vol.data[-1], _linear_in_depth([span])[0])


def test_gantry_tilt_is_resampled_onto_an_untilted_grid(tmp_path, capsys):
    # Stored values linear in LPS position, so that the bilinear resampling is exact: every
    # resampled node must hold the function at its own world position (to rounding).
    nz, ny, nx = 4, 5, 6
    k, j, i = np.meshgrid(np.arange(nz), np.arange(ny), np.arange(nx), indexing="ij")
    lps_x, lps_y, lps_z = 10 + 0.8 * i, -20 + 0.5 * j + 0.3 * k, 30 + 1.5 * k      # y creeps
    f = lambda x, y, z: 5 * x + 10 * y + 2 * z + 2000                              # noqa: E731
    data = np.rint(f(lps_x, lps_y, lps_z)).astype(np.int16)
    tilt = [np.array([10.0, -20.0 + 0.3 * z, 30.0 + 1.5 * z]) for z in range(nz)]
    ct_series(tmp_path / "tilt", data, positions=tilt)
    vol = load_volume(tmp_path / "tilt")
    assert not vol.oblique and vol.spacing == pytest.approx((0.8, 0.5, 1.5))
    assert any("sheared grid (voxel axes 11.3 degrees from perpendicular" in n for n in vol.notes)
    np.testing.assert_allclose(vol.metadata["sheared_affine"][:3, 2], LPS[:3, :3] @ [0, 0.3, 1.5])
    kk, jj, ii = np.meshgrid(*(np.arange(n) for n in vol.data.shape), indexing="ij")
    world = LPS @ vol.affine @ np.stack([ii, jj, kk, np.ones_like(ii)]).reshape(4, -1)
    expected = (f(*world[:3]) - 1024).reshape(vol.data.shape)
    inside = vol.data != vol.data.min()
    assert vol.data.shape == (4, 7, 6) and inside.sum() >= nz * (ny - 1) * nx
    assert np.abs(vol.data[inside] - expected[inside]).max() <= 0.5
    # The CLI says what was done, in `slicer info` and in the render report.
    from slicer.app.cli import main
    assert main(["info", str(tmp_path / "tilt")]) == 0
    assert "\nnote     sheared grid (voxel axes 11.3 degrees from perpendicular, e.g. a gantry tilt) " \
           "resampled onto a rectilinear one: 6x5x4 -> 6x7x4 nodes" in capsys.readouterr().out
    # Positions off one straight line are no grid, tilted or not.
    bent = tilt[:2] + [tilt[2] + [0, 0.4, 0], tilt[3]]
    ct_series(tmp_path / "bent", data, positions=bent)
    with pytest.raises(InputError, match=r"offset sideways irregularly: .*s002\.dcm lies 0\.4 mm off"):
        load_volume(tmp_path / "bent")
    # A file missing from the tilted series: interpolated along the slanted line, then unsheared.
    (tmp_path / "tilt" / "s002.dcm").unlink()
    gap = load_volume(tmp_path / "tilt")
    assert gap.data.shape == vol.data.shape
    assert any("1 slice(s) missing between positions 31.5 and 34.5 mm" in n for n in gap.notes)
    assert np.abs(gap.data[inside] - expected[inside]).max() <= 1.0        # rounded twice


def test_several_series_are_listed_and_chosen(tmp_path):
    folder = tmp_path / "study"
    ct_series(folder / "a", stored(), series_uid="1.2.3.10", description="bone")
    ct_series(folder / "b", stored(nz=3), series_uid="1.2.3.20", description="soft", intercept=0.0)
    for sub in ("a", "b"):
        for f in (folder / sub).iterdir():
            f.rename(folder / f"{sub}_{f.name}")
    with pytest.raises(InputError, match=r"holds 2 series: 1\.2\.3\.10 \(bone, 4 file\(s\)\); "
                                         r"1\.2\.3\.20 \(soft, 3 file\(s\)\); choose one with "
                                         r"series=UID \(CLI: --series UID\)"):
        load_volume(folder)
    vol = load_volume(folder, series="1.2.3.20")
    np.testing.assert_array_equal(vol.data, stored(nz=3))
    with pytest.raises(InputError, match=r"has no series '9\.9'"):
        load_volume(folder, series="9.9")
    np.save(tmp_path / "v.npy", stored())
    with pytest.raises(InputError, match="series is only for DICOM"):
        load_volume(tmp_path / "v.npy", series="1.2.3.20")


def test_study_trees_are_searched_to_six_levels(tmp_path, capsys):
    """A PACS export: DICOMDIR at the top, series in ST0/SE1 and ST0/SE2 with extensionless
    names; hidden folders and folders deeper than six levels are not searched."""
    from slicer.app.cli import main

    tree = tmp_path / "DICOM"
    ct_series(tree / "ST0" / "SE1", stored(), series_uid="1.2.3.10", description="bone")
    ct_series(tree / "ST0" / "SE2", stored(nz=3), series_uid="1.2.3.20", description="soft")
    for f in (tree / "ST0" / "SE1").iterdir():
        f.rename(f.with_name(f"IM{f.stem[1:]}"))                  # IM000: no suffix, a preamble
    ct_series(tree / ".trash", stored(), series_uid="1.2.3.99")
    ct_series(tree.joinpath(*"abcdefg"), stored(), series_uid="1.2.3.77")      # 7 levels down
    (tree / "DICOMDIR").write_bytes(b"\0" * 128 + b"DICM" + bytes(64))
    with pytest.raises(InputError, match=r"holds 2 series: 1\.2\.3\.10 \(bone, 4 file\(s\), in ST0/SE1\); "
                                         r"1\.2\.3\.20 \(soft, 3 file\(s\), in ST0/SE2\); choose one"):
        load_volume(tree)
    np.testing.assert_array_equal(load_volume(tree, series="1.2.3.10").data, stored().astype(np.int32) - 1024)
    assert main(["info", str(tree), "--series", "1.2.3.20"]) == 0
    assert "6 x 5 x 3 (x y z)" in capsys.readouterr().out
    # One slice's path reads its own folder's series, not the rest of the tree.
    one = next((tree / "ST0" / "SE2").iterdir())
    assert load_volume(one).data.shape == (3, 5, 6)
    # A tree with only one series (the study folder above it) loads directly.
    np.testing.assert_array_equal(load_volume(tree / "ST0" / "SE2").data, stored(nz=3).astype(np.int32) - 1024)


def test_unreadable_entries_in_a_tree_are_skipped(tmp_path):
    """A folder walk meets entries it may not stat (``/proc/1/cwd`` in a container, even as
    root): they are skipped, not a traceback (found by benchmarks.fuzz on ``slicer info /``)."""
    from slicer.io.readers.folders import walk_files

    ct_series(tmp_path / "ct", stored())
    (tmp_path / "ct" / "proc_cwd").symlink_to("/proc/1/cwd")
    files = walk_files(tmp_path)
    assert [f.name for f in files if f.suffix == ".dcm"] == [f"s{k:03d}.dcm" for k in range(4)]
    assert load_volume(tmp_path / "ct").data.shape == (4, 5, 6)


def test_mixed_sizes_single_slice_and_bad_headers(tmp_path):
    folder = tmp_path / "mixed"
    ct_series(folder, stored())
    ct_slice(folder / "big.dcm", np.zeros((7, 6), np.int16), position=(10, -20, 36))
    with pytest.raises(InputError, match=r"mixes slice sizes: 6x7 .*big\.dcm.* and 6x5 .*s000\.dcm"):
        load_volume(folder)
    one = tmp_path / "one"
    one.mkdir()
    ct_slice(one / "x.dcm", np.zeros((5, 6), np.int16), position=(0, 0, 0))
    with pytest.raises(InputError, match="holds a single slice; a volume needs at least 2"):
        load_volume(one)
    (tmp_path / "broken.dcm").write_bytes(b"\0" * 128 + b"DICM" + b"\xff" * 20)
    with pytest.raises(InputError, match=r"broken\.dcm' (cannot be read|holds no image)"):
        load_volume(tmp_path / "broken.dcm")


def test_localizers_in_a_series_are_left_out_with_a_note(tmp_path):
    folder = tmp_path / "planned"
    lps = ct_series(folder, stored(), header={"ImageType": ["ORIGINAL", "PRIMARY", "AXIAL"]})
    scout = {"ImageType": ["ORIGINAL", "PRIMARY", "LOCALIZER"]}
    # A three-plane scout in the series it planned: other sizes and orientations.
    for name, orient in (("sag", (0, 1, 0, 0, 0, -1)), ("cor", (1, 0, 0, 0, 0, -1)),
                         ("ax", (1, 0, 0, 0, 1, 0))):
        ct_slice(folder / f"{name}.dcm", np.full((9, 8), 77, np.int16), position=(0, 0, 0),
                 orientation=orient, header=scout)
    vol = load_volume(folder)
    np.testing.assert_array_equal(vol.data, stored().astype(np.int32) - 1024)
    np.testing.assert_allclose(vol.affine, LPS @ lps, rtol=0, atol=1e-12)
    assert vol.metadata["dicom_files"] == 4
    (note,) = [n for n in vol.notes if "localizer" in n]
    assert note.startswith("3 localizer image(s) of DICOM folder") and "'ax.dcm'" in note
    # Without the mark the scouts are slices of another stack: refused, naming the files.
    plain = tmp_path / "plain"
    ct_series(plain, stored())
    ct_slice(plain / "sag.dcm", np.zeros((5, 6), np.int16), position=(0, 0, 0),
             orientation=(0, 1, 0, 0, 0, -1))
    with pytest.raises(InputError, match="mixes slice orientations"):
        load_volume(plain)
    # A series of localizers only is read as it is (here: one image, too few for a volume).
    only = tmp_path / "only"
    only.mkdir()
    ct_slice(only / "x.dcm", np.zeros((5, 6), np.int16), position=(0, 0, 0), header=scout)
    with pytest.raises(InputError, match="holds a single slice"):
        load_volume(only)


def test_compressed_without_decoder(tmp_path):
    from pydicom.encaps import encapsulate
    from pydicom.uid import MPEG2MPML

    # No Python decoder exists for MPEG-2 video; the io extra decodes the image syntaxes.
    folder = tmp_path / "mpeg"
    ct_series(folder, stored(nz=2), transfer_syntax=MPEG2MPML,
              encapsulated=encapsulate([b"\x00\x00\x01\xb3" + bytes(20)]))
    with pytest.raises(InputError, match=r"is compressed \(MPEG2 Main Profile.*no decoder for it is "
                                         r"installed; install one"):
        load_volume(folder)


@pytest.mark.parametrize("syntax", ["JPEG2000Lossless", "RLELossless"])
def test_compressed_series_decode_with_the_io_extra(tmp_path, syntax):
    """JPEG 2000 and RLE encoded here; the io extra's pylibjpeg decodes them (and JPEG-LS,
    JPEG Lossless, which pydicom cannot encode).  Signed values below zero included."""
    import pydicom
    import pydicom.uid

    # 64 x 64: the J2K encoder wants room for its resolution levels.
    data = (stored(nz=3, ny=64, nx=64) - 9000).astype(np.int16)    # below zero: PixelRepresentation 1
    ct_series(tmp_path / "plain", data, intercept=0.0)
    for f in (tmp_path / "plain").iterdir():
        ds = pydicom.dcmread(f)
        ds.compress(getattr(pydicom.uid, syntax))
        (tmp_path / "packed").mkdir(exist_ok=True)
        ds.save_as(tmp_path / "packed" / f.name, enforce_file_format=True)
    assert pydicom.dcmread(next((tmp_path / "packed").iterdir())).file_meta.TransferSyntaxUID.is_compressed
    vol = load_volume(tmp_path / "packed")
    assert vol.data.dtype == np.int16
    np.testing.assert_array_equal(vol.data, data)


def write_enhanced(path, frames, positions, orientation, pixel_spacing, slope, intercept,
                   per_frame=None):
    """``per_frame``: for each frame ``{sequence: {keyword: value}}`` functional groups to add."""
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.sequence import Sequence
    from pydicom.uid import EnhancedCTImageStorage, ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = EnhancedCTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID, ds.SOPInstanceUID = EnhancedCTImageStorage, meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.SeriesInstanceUID, ds.SeriesDescription = "CT", "1.2.3.99", "enhanced"
    ds.NumberOfFrames = len(frames)
    ds.Rows, ds.Columns = frames.shape[1:]
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    shared = Dataset()
    shared.PixelMeasuresSequence = Sequence([Dataset()])
    shared.PixelMeasuresSequence[0].PixelSpacing = list(pixel_spacing)
    shared.PlaneOrientationSequence = Sequence([Dataset()])
    shared.PlaneOrientationSequence[0].ImageOrientationPatient = list(orientation)
    shared.PixelValueTransformationSequence = Sequence([Dataset()])
    shared.PixelValueTransformationSequence[0].RescaleSlope = slope
    shared.PixelValueTransformationSequence[0].RescaleIntercept = intercept
    ds.SharedFunctionalGroupsSequence = Sequence([shared])
    per = []
    for f, p in enumerate(positions):
        item = Dataset()
        item.PlanePositionSequence = Sequence([Dataset()])
        item.PlanePositionSequence[0].ImagePositionPatient = [float(v) for v in p]
        for seq, fields in (per_frame[f] if per_frame else {}).items():
            inner = Dataset()
            for key, value in fields.items():
                setattr(inner, key, value)
            setattr(item, seq, Sequence([inner]))
        per.append(item)
    ds.PerFrameFunctionalGroupsSequence = Sequence(per)
    ds.PixelData = np.ascontiguousarray(frames, dtype="<i2").tobytes()
    ds.save_as(str(path), enforce_file_format=True)


def test_enhanced_multiframe(tmp_path):
    data = stored()
    positions = [np.array([5.0, 6.0, 7.0 + 2.0 * k]) for k in (2, 0, 3, 1)]   # frames out of order
    frames = data[[2, 0, 3, 1]]
    write_enhanced(tmp_path / "e.dcm", frames, positions, (1, 0, 0, 0, 1, 0), (0.5, 0.8), 1, -1024)
    vol = load_volume(tmp_path / "e.dcm")
    np.testing.assert_array_equal(vol.data, data.astype(np.int32) - 1024)
    expect = np.array([[0.8, 0, 0, 5], [0, 0.5, 0, 6], [0, 0, 2, 7], [0, 0, 0, 1]])
    np.testing.assert_allclose(vol.affine, LPS @ expect, atol=1e-12)
    assert vol.metadata["SeriesDescription"] == "enhanced"


def test_cli_series_option(tmp_path, capsys):
    from slicer.app.cli import main

    folder = tmp_path / "study"
    for uid, sub in (("1.2.3.10", "a"), ("1.2.3.20", "b")):
        ct_series(tmp_path / sub, stored(), series_uid=uid)
        for f in (tmp_path / sub).iterdir():
            folder.mkdir(exist_ok=True)
            f.rename(folder / f"{sub}_{f.name}")
    assert main(["info", str(folder)]) == 2
    err = capsys.readouterr().err
    assert "holds 2 series: 1.2.3.10" in err and "--series UID" in err and "Traceback" not in err
    assert main(["info", str(folder), "--series", "1.2.3.20"]) == 0
    assert "6x5x4" in capsys.readouterr().out.replace(" ", "")


def test_negative_stored_values_stay_int16(tmp_path):
    data = (stored() - 3000).astype(np.int16)            # -2000..-1655 stored, PixelRepresentation 1
    ct_series(tmp_path / "neg", data, intercept=0.0)
    vol = load_volume(tmp_path / "neg")
    assert vol.data.dtype == np.int16 and vol.data_range == (-2000.0, -1655.0)
    np.testing.assert_array_equal(vol.data, data)


def _phases(folder, volumes, headers):
    """Write each ``volumes[p]`` as one phase of one series, slices at the same positions."""
    folder.mkdir(parents=True)
    for p, (data, header) in enumerate(zip(volumes, headers)):
        for k in range(data.shape[0]):
            ct_slice(folder / f"p{p}_s{k}.dcm", data[k], position=(10.0, -20.0, 30.0 + 1.5 * k),
                     instance=100 * p + k + 1, header=header)


def test_phases_chosen_by_time_and_echo(tmp_path):
    """Repeated slice positions: time points by TemporalPositionIdentifier / TriggerTime, echoes."""
    vols = [stored() + 100 * p for p in range(3)]
    _phases(tmp_path / "cardiac", vols, [{"TriggerTime": t} for t in ("700", "0", "350")])
    for t, p in enumerate((1, 2, 0)):                    # time points in the order of their values
        vol = load_volume(tmp_path / "cardiac", time=t)
        np.testing.assert_array_equal(vol.data, vols[p].astype(np.int32) - 1024)
        assert vol.metadata["time_key"] == "TriggerTime" and vol.metadata["time"] == t
        assert vol.spacing == pytest.approx((0.8, 0.5, 1.5))
    with pytest.raises(InputError, match=r"has 3 time points \(TriggerTime 0, 350, 700\); choose one "
                                         r"with --time / time= from 0\.\.2"):
        load_volume(tmp_path / "cardiac")
    with pytest.raises(InputError, match=r"has no channel axis"):
        load_volume(tmp_path / "cardiac", time=0, channel=0)
    # Two time points x two echoes; TemporalPositionIdentifier wins over AcquisitionNumber.
    headers = [{"TemporalPositionIdentifier": tp, "AcquisitionNumber": str(7 - p), "EchoNumbers": e}
               for p, (tp, e) in enumerate([("1", "1"), ("1", "2"), ("2", "1"), ("2", "2")])]
    vols = [stored() + 10 * p for p in range(4)]
    _phases(tmp_path / "dyn", vols, headers)
    vol = load_volume(tmp_path / "dyn", time=1, channel=0)
    np.testing.assert_array_equal(vol.data, vols[2].astype(np.int32) - 1024)
    assert (vol.metadata["time_key"], vol.metadata["channel_key"]) == \
        ("TemporalPositionIdentifier", "EchoNumbers")
    with pytest.raises(InputError, match=r"has 2 channels \(EchoNumbers 1, 2\)"):
        load_volume(tmp_path / "dyn", time=0)
    # Nothing tells two slices at one position apart: the old sentence names them.
    _phases(tmp_path / "same", [stored(), stored()], [{}, {}])
    with pytest.raises(InputError, match=r"two slices at position 30 mm"):
        load_volume(tmp_path / "same")
    with pytest.raises(InputError, match=r"has no time axis \(no repeated slice positions"):
        ct_series(tmp_path / "one", stored())
        load_volume(tmp_path / "one", time=0)


def test_enhanced_phases_chosen_by_functional_groups(tmp_path):
    """A multi-frame file with two time points (TemporalPositionIndex) x two echoes."""
    vols = [stored() + 10 * p for p in range(4)]          # p = 2 * time + echo
    frames, positions, groups = [], [], []
    for p, vol in enumerate(vols):
        for k in (3, 1, 0, 2):                              # frames out of order
            frames.append(vol[k])
            positions.append(np.array([5.0, 6.0, 7.0 + 2.0 * k]))
            groups.append({"FrameContentSequence": {"TemporalPositionIndex": p // 2 + 1},
                           "MREchoSequence": {"EffectiveEchoTime": [9.5, 4.2][p % 2]}})
    write_enhanced(tmp_path / "e.dcm", np.array(frames), positions, (1, 0, 0, 0, 1, 0), (0.5, 0.8),
                   1, -1024, per_frame=groups)
    vol = load_volume(tmp_path / "e.dcm", time=1, channel=0)      # echo 4.2 ms is p % 2 == 1
    np.testing.assert_array_equal(vol.data, vols[3].astype(np.int32) - 1024)
    assert (vol.metadata["time_key"], vol.metadata["channel_value"]) == ("TemporalPositionIndex", 4.2)
    with pytest.raises(InputError, match=r"has 2 channels \(EffectiveEchoTime 4.2, 9.5\)"):
        load_volume(tmp_path / "e.dcm", time=0)
    with pytest.raises(InputError, match=r"has no time axis"):
        write_enhanced(tmp_path / "one.dcm", stored(), [np.array([5.0, 6.0, 7.0 + 2.0 * k])
                                                        for k in range(4)], (1, 0, 0, 0, 1, 0),
                       (0.5, 0.8), 1, -1024)
        load_volume(tmp_path / "one.dcm", time=0)
