"""What a folder holds: its files, DICOM files (by suffix or their preamble) in its tree, and the
files of a DICOM study tree (a PACS export: ``DICOM/ST0/SE1/IM0001``)."""
from __future__ import annotations

import os
from pathlib import Path

from preint.errors import InputError

from slicer.io.readers.common import quote

TIFF_SUFFIXES = (".tif", ".tiff")
#: Subfolder levels searched for DICOM files (patient / study / series / ... in export trees).
MAX_DEPTH = 6
#: Files looked at in one tree at most: more is a disk, not a study.
MAX_FILES = 200_000


def walk_files(folder, *, max_depth=MAX_DEPTH):
    """The files of ``folder`` and its subfolders down to ``max_depth`` levels, sorted; names
    starting with "." (files and folders) skipped, symbolic links to folders not followed."""
    return sorted(_files(Path(folder), max_depth))


def _files(folder, max_depth):
    """:func:`walk_files` unsorted and lazily (a search for one file stops at it)."""
    count = 0
    for root, dirs, files in os.walk(folder):
        depth = len(Path(root).relative_to(folder).parts)
        dirs[:] = sorted(d for d in dirs if not d.startswith(".")) if depth < max_depth else []
        for name in files:
            count += 1
            if count > MAX_FILES:
                raise InputError(f"folder {quote(folder)} holds over {MAX_FILES} files in its "
                                 f"{max_depth} levels of subfolders; give the folder of one study "
                                 "or series")
            path = Path(root) / name
            if not name.startswith(".") and _is_file(path):
                yield path


def _is_file(path):
    """``path.is_file()``, False where it cannot be looked at (``/proc/1/cwd`` as a user: its
    PermissionError would escape ``is_file``)."""
    try:
        return path.is_file()
    except OSError:
        return False


def is_dicom_file(path) -> bool:
    """True for a file with the DICOM preamble ("DICM" at byte 128)."""
    try:
        with open(path, "rb") as fh:
            fh.seek(128)
            return fh.read(4) == b"DICM"
    except OSError:
        return False


def folder_files(path):
    """The files directly in folder ``path`` (names starting with "." skipped), sorted."""
    return sorted(p for p in path.iterdir() if _is_file(p) and not p.name.startswith("."))


def holds_dicom(path) -> bool:
    """True for a folder with DICOM files in it or its subfolders (:data:`MAX_DEPTH` levels)."""
    return any(is_dicom_name(p) for p in _files(path, MAX_DEPTH))     # the first one decides


def no_volume_in(path):
    """The InputError for a folder that holds no DICOM files and no TIFF slices."""
    return InputError(f"volume path {quote(path)} is a directory without DICOM or TIFF slices (in "
                      f"it or {MAX_DEPTH} levels of subfolders for DICOM); give a volume file, a "
                      "folder of DICOM files or a folder of .tif slices")


def is_dicom_name(path) -> bool:
    """A ``.dcm``/``.dicom`` suffix, or the DICOM preamble (export trees name files IM0001)."""
    return path.suffix.lower() in (".dcm", ".dicom") or is_dicom_file(path)
