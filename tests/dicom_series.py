"""Small synthetic DICOM files written with pydicom, for the reader tests."""
import numpy as np


def ct_slice(path, pixels, *, position, orientation=(1, 0, 0, 0, 1, 0), pixel_spacing=(0.5, 0.8),
             slope=1.0, intercept=-1024.0, series_uid="1.2.3.4.5", description="head",
             transfer_syntax=None, instance=1, encapsulated=None, header=None):
    """Write one CT Image Storage slice; ``pixels[row, col]`` int16 stored values.

    ``header``: more elements by keyword (``{"TriggerTime": "350"}``)."""
    from pydicom.dataset import Dataset, FileMetaDataset
    from pydicom.uid import CTImageStorage, ExplicitVRLittleEndian, generate_uid

    meta = FileMetaDataset()
    meta.MediaStorageSOPClassUID = CTImageStorage
    meta.MediaStorageSOPInstanceUID = generate_uid()
    meta.TransferSyntaxUID = transfer_syntax or ExplicitVRLittleEndian
    ds = Dataset()
    ds.file_meta = meta
    ds.SOPClassUID, ds.SOPInstanceUID = CTImageStorage, meta.MediaStorageSOPInstanceUID
    ds.Modality, ds.SeriesDescription, ds.InstanceNumber = "CT", description, instance
    ds.StudyInstanceUID, ds.SeriesInstanceUID = "1.2.3.4", series_uid
    ds.Rows, ds.Columns = pixels.shape
    ds.SamplesPerPixel, ds.PhotometricInterpretation = 1, "MONOCHROME2"
    ds.BitsAllocated, ds.BitsStored, ds.HighBit, ds.PixelRepresentation = 16, 16, 15, 1
    ds.PixelSpacing = [f"{v:.10g}" for v in pixel_spacing]
    ds.ImageOrientationPatient = [f"{v:.10g}" for v in orientation]
    ds.ImagePositionPatient = [f"{v:.10g}" for v in position]
    ds.RescaleSlope, ds.RescaleIntercept = f"{slope:.10g}", f"{intercept:.10g}"
    ds.PixelData = np.ascontiguousarray(pixels, dtype="<i2").tobytes()
    for key, value in (header or {}).items():
        setattr(ds, key, value)
    if encapsulated is not None:        # compressed transfer syntaxes: a fragment sequence
        ds.PixelData = encapsulated
        ds["PixelData"].VR = "OB"
    ds.save_as(str(path), enforce_file_format=True)


def ct_series(folder, stored, *, origin=(10.0, -20.0, 30.0), orientation=(1, 0, 0, 0, 1, 0),
              pixel_spacing=(0.5, 0.8), step=1.5, positions=None, order=None, **kw):
    """Write ``stored[k, row, col]`` as slices k along the normal row x col (LPS mm).

    Returns the 4x4 voxel (i=col, j=row, k) -> LPS affine the series encodes.
    """
    folder.mkdir(parents=True, exist_ok=True)
    o = np.asarray(orientation, dtype=np.float64)
    row, col = o[:3], o[3:]
    normal = np.cross(row, col)
    lps = np.eye(4)
    lps[:3, 0], lps[:3, 1], lps[:3, 2] = row * pixel_spacing[1], col * pixel_spacing[0], normal * step
    lps[:3, 3] = origin
    n = stored.shape[0]
    if positions is None:
        positions = [np.asarray(origin) + k * step * normal for k in range(n)]
    for k in (order if order is not None else range(n)):
        ct_slice(folder / f"s{k:03d}.dcm", stored[k], position=positions[k], orientation=orientation,
                 pixel_spacing=pixel_spacing, instance=k + 1, **kw)
    return lps
