"""What a folder holds: TIFF slices (by suffix) or DICOM files (by their preamble)."""
from __future__ import annotations

from preint.errors import InputError

from ._common import quote

TIFF_SUFFIXES = (".tif", ".tiff")


def is_dicom_file(path) -> bool:
    """True for a file with the DICOM preamble ("DICM" at byte 128)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(128)
            return fh.read(4) == b"DICM"
    except OSError:
        return False


def folder_format(path):
    """"tiff" or "dicom" for a folder of such slices; an InputError otherwise."""
    files = sorted(p for p in path.iterdir() if p.is_file() and not p.name.startswith("."))
    if any(p.suffix.lower() in TIFF_SUFFIXES for p in files):
        return "tiff"
    if any(p.suffix.lower() in (".dcm", ".dicom") or is_dicom_file(p) for p in files):
        return "dicom"
    raise InputError(f"volume path {quote(path)} is a directory without DICOM or TIFF slices; give "
                     "a volume file, a folder of DICOM files or a folder of .tif slices")
