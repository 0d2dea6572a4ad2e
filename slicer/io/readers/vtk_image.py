"""VTK image data, as ParaView and VTK write it: XML ``.vti`` and legacy ``.vtk`` (STRUCTURED_POINTS).

XML ``.vti`` (serial ImageData): point-data arrays in any of the three formats (``ascii``,
inline ``binary`` base64, ``appended`` raw or base64), little- or big-endian, UInt32 or UInt64
block headers, uncompressed or compressed per block (zlib; LZMA; LZ4 with the ``lz4``
package).  Several pieces in one file, and the pieces of a parallel ``.pvti`` (PImageData:
``.vti`` files beside it), are assembled into the whole extent.  Legacy ``.vtk``: ``DATASET
STRUCTURED_POINTS`` with ``SCALARS`` point data, ASCII or BINARY (big-endian, as the format
fixes it).

The file is memory-mapped (copy-on-write): appended raw little-endian arrays of a one-piece
file are views of the map, read as the renderer uses them; everything else is decoded into
memory.

Several point-data arrays are the file's channels: ``channel=`` picks one by index or name;
without it the array named by ``PointData Scalars=`` (XML), or the only one, is read.  Arrays
of several components (vectors) are refused.  Cell data are not volume samples and are skipped.

VTK's world frame is not anatomical: a file with the identity ``Direction`` (all legacy
files) is read unoriented with its ``Spacing`` (the box centred, as .npy or TIFF); a
``Direction`` that rotates the axes makes an oriented volume whose world is VTK's, taken as
RAS+ (a note says so).
"""
from __future__ import annotations

import base64
import lzma
import math
import mmap
import re
import xml.etree.ElementTree as ET

import numpy as np

from preint.errors import InputError

from slicer.io.readers.common import (Read, affine_from, check_alloc, choose_index, guarded, inflate,
                                      quote, reason)

#: VTK XML type names -> numpy kinds.
XML_TYPES = {"Int8": "i1", "UInt8": "u1", "Int16": "i2", "UInt16": "u2", "Int32": "i4",
             "UInt32": "u4", "Int64": "i8", "UInt64": "u8", "Float32": "f4", "Float64": "f8"}
#: Legacy type names -> numpy kinds.
LEGACY_TYPES = {"unsigned_char": "u1", "char": "i1", "unsigned_short": "u2", "short": "i2",
                "unsigned_int": "u4", "int": "i4", "unsigned_long": "u8", "long": "i8",
                "float": "f4", "double": "f8", "vtktypeint8": "i1", "vtktypeuint8": "u1",
                "vtktypeint16": "i2", "vtktypeuint16": "u2", "vtktypeint32": "i4",
                "vtktypeuint32": "u4", "vtktypeint64": "i8", "vtktypeuint64": "u8",
                "vtktypefloat32": "f4", "vtktypefloat64": "f8"}
_COMPRESSORS = ("vtkZLibDataCompressor", "vtkLZMADataCompressor", "vtkLZ4DataCompressor")
DAMAGED = "a header value is damaged"
#: VTK's array of ghost-cell marks (parallel pieces' overlap), not a channel.
GHOSTS = "vtkGhostType"


def read_vti(path, *, time=None, channel=None):
    """Read an XML ``.vti`` (see the module); ``time``: refused (one time step per file)."""
    where = f"VTK image file {quote(path)}"
    if time is not None:
        raise InputError(f"{where} holds one time step; leave --time (time=) out (a ParaView "
                         "series is one file per time step: give that file)")
    # Damaged attribute values fail in int(), float(), reshape, ...: one error naming the file.
    return guarded(where, DAMAGED, _read_vti, path, where, channel)


def read_legacy_vtk(path):
    """Read a legacy ``.vtk`` STRUCTURED_POINTS file (see the module)."""
    where = f"VTK legacy file {quote(path)}"
    return guarded(where, DAMAGED, _read_legacy, path, where)


def read_pvti(path, *, time=None, channel=None):
    """Read a parallel ``.pvti`` (its ``.vti`` pieces assembled; see the module)."""
    where = f"VTK parallel image file {quote(path)}"
    if time is not None:
        raise InputError(f"{where} holds one time step; leave --time (time=) out")
    return guarded(where, DAMAGED, _read_pvti, path, where, channel)


def _read_vti(path, where, channel):
    whole, spacing, direction, image, meta, blocks = _vti_blocks(path, where, channel)
    if len(blocks) == 1 and blocks[0][0] == whole:
        data = blocks[0][1]                            # the map's view when stored raw
    else:
        data = _assemble(whole, blocks, where)
    return _result(data, spacing, direction, image, meta, where, whole[0::2])


def _vti_blocks(path, where, channel):
    """``(whole extent, spacing, direction, ImageData element, meta, [(extent, data[z, y, x])])``:
    the chosen point-data array of each of the file's pieces."""
    blob = _mapped(path, where)
    root, appended = _parse(blob, where)
    head = _file_header(root, where)
    image = root.find("ImageData")
    whole, spacing, direction = _geometry(image, where)
    pieces = image.findall("Piece")
    if not pieces:
        raise InputError(f"{where} has no Piece element; the file is damaged")
    arrays, active = _point_arrays(pieces[0], where)
    index = _choose_array(where, arrays, active, channel)
    name = arrays[index].get("Name", f"array {index}")
    meta = {"vtk_array": name, "vtk_arrays": [a.get("Name", "") for a in arrays]}
    if len(arrays) > 1:
        meta.update({"channel": index, "channel_count": len(arrays), "channel_key": "array",
                     "channel_value": name})
    blocks = []
    for piece in pieces:
        ext = _extent(piece.get("Extent"), f"{where}: a Piece's Extent")
        node = _named_array(piece, name, index, where)
        dtype = _xml_dtype(node, head["order"], where)
        dims = _dims(ext)
        values = _array_values(node, dtype, math.prod(dims), head, appended, where, name)
        blocks.append((ext, values.reshape(dims[::-1])))  # [z, y, x]: x fastest in the file
    return whole, spacing, direction, image, meta, blocks


def _named_array(piece, name, index, where):
    """The piece's point-data array ``name`` (the one chosen in the first piece), one scalar."""
    arrays = _data_arrays(piece, "PointData/DataArray")
    found = [a for a in arrays if a.get("Name", "") == name] or arrays[index:index + 1]
    if not found:
        raise InputError(f"{where}: a piece has no point-data array {name!r}; the file is damaged")
    node = found[0]
    ncomp = int(node.get("NumberOfComponents", "1"))
    if ncomp != 1:
        raise InputError(f"{where}: point-data array {name!r} has {ncomp} components (a vector or "
                         "colour); a volume needs one scalar per node: extract one component "
                         "(ParaView: Calculator) or choose another array with --channel")
    return node


def _read_pvti(path, where, channel):
    root = _parse_small(path, where)
    if root.tag != "VTKFile" or root.get("type") != "PImageData":
        raise InputError(f"{where} holds VTK {root.get('type') or root.tag!r}, not PImageData; "
                         "a serial image is a .vti file")
    pimage = root.find("PImageData")
    whole, spacing, direction = _geometry(pimage, where, "PImageData")
    sources = [piece.get("Source") for piece in pimage.findall("Piece")]
    if not sources or not all(sources):
        raise InputError(f"{where} lists no piece files (Piece Source=...); the file is damaged")
    arrays = _data_arrays(pimage, "PPointData/PDataArray")
    active = pimage.find("PPointData").get("Scalars") if arrays else None
    name = None
    if arrays:
        index = _choose_array(where, arrays, active, channel)
        name = arrays[index].get("Name", "")
    blocks, meta = [], {}
    for src in sources:
        piece = path.parent / src
        piece_where = f"{where}, piece {quote(piece)}"
        if not piece.is_file():
            raise InputError(f"{where} lists piece {src!r}, which is not there ({quote(piece)}); "
                             "keep the .pvti beside its folder of .vti pieces as ParaView wrote them")
        _, pspacing, _, _, meta, more = _vti_blocks(piece, piece_where, name if name else channel)
        if not np.allclose(pspacing, spacing, rtol=1e-6, atol=0):
            raise InputError(f"{piece_where} has Spacing {pspacing}, not the file's {spacing}; "
                             "its pieces are of another image")
        blocks += more
    return _result(_assemble(whole, blocks, where), spacing, direction, pimage, meta, where,
                   whole[0::2])


def _parse_small(path, where):
    """The XML tree of a small file (a .pvti lists pieces; it holds no data)."""
    size = path.stat().st_size
    if size > 64 << 20:
        raise InputError(f"{where} has {size} bytes; a .pvti lists its pieces and holds no data: "
                         "check that it is one")
    try:
        return ET.fromstring(path.read_bytes())
    except ET.ParseError as exc:
        raise InputError(f"{where} is not valid VTK XML ({reason(exc)}); check that it is a "
                         "complete .pvti file") from None


def _assemble(whole, blocks, where):
    """The whole extent's ``[z, y, x]`` array from pieces (extent, data); pieces share their
    boundary nodes and ghost layers, which hold the same values, and every node must be in one."""
    dims = _dims(whole)
    dtype = blocks[0][1].dtype.newbyteorder("=")
    count = math.prod(dims)
    check_alloc(count * (dtype.itemsize + 1), where)
    out = np.zeros(dims[::-1], dtype)
    covered = np.zeros(dims[::-1], bool)
    for ext, values in blocks:
        lo = [max(ext[2 * a], whole[2 * a]) for a in range(3)]
        hi = [min(ext[2 * a + 1], whole[2 * a + 1]) for a in range(3)]
        if any(h < l for l, h in zip(lo, hi)):
            continue
        dst = tuple(slice(lo[a] - whole[2 * a], hi[a] - whole[2 * a] + 1) for a in (2, 1, 0))
        src = tuple(slice(lo[a] - ext[2 * a], hi[a] - ext[2 * a] + 1) for a in (2, 1, 0))
        out[dst] = values[src]
        covered[dst] = True
    if not covered.all():
        k, j, i = np.argwhere(~covered)[0]
        raise InputError(f"{where}: its pieces leave nodes of the WholeExtent uncovered (node "
                         f"({i + whole[0]}, {j + whole[2]}, {k + whole[4]}) first); a piece is "
                         "missing or its Extent is wrong")
    return out


def _read_legacy(path, where):
    blob = _mapped(path, where)
    lines, pos = _legacy_header(blob, where)
    fields = _legacy_fields(lines, where)
    dims, spacing = fields["DIMENSIONS"], fields.get("SPACING", (1.0, 1.0, 1.0))
    count = math.prod(dims)
    if fields["POINT_DATA"] != count:
        raise InputError(f"{where} has POINT_DATA {fields['POINT_DATA']} but DIMENSIONS "
                         f"{' '.join(map(str, dims))} make {count} points; fix the header")
    dtype = np.dtype(">" + fields["SCALARS"])
    if fields["ENCODING"] == "ASCII":
        values = _ascii_values(blob[pos:], dtype, count, where)
    else:
        need = count * dtype.itemsize
        if len(blob) - pos < need:
            raise InputError(f"{where} has {len(blob) - pos} data bytes but DIMENSIONS "
                             f"{' '.join(map(str, dims))} of {fields['SCALARS_NAME']} need {need}; "
                             "the file is truncated")
        values = np.frombuffer(blob, dtype=dtype, count=count, offset=pos)
    return _result(values.reshape(dims[::-1]), spacing, None, None,
                   {"vtk_array": fields["SCALARS_NAME"]}, where)


def _mapped(path, where):
    """The file as a copy-on-write memory map: arrays stored raw are viewed, not read, so a
    file larger than memory opens (pages are read when used; writes never reach the file)."""
    if path.stat().st_size == 0:
        raise InputError(f"{where} is empty; give a complete file")
    with open(path, "rb") as fh:
        return mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_COPY)


def _result(data, spacing, direction, image, meta, where, first=(0, 0, 0)):
    """``first``: the index of node (0, 0, 0) in the file's extent (``Origin`` is index 0's)."""
    if len(spacing) != 3 or min(spacing) <= 0 or not all(map(math.isfinite, spacing)):
        raise InputError(f"{where} has Spacing {' '.join(f'{v:g}' for v in spacing) or '(none)'}; "
                         "it must be three finite lengths > 0")
    data = np.ascontiguousarray(data)
    if direction is None or np.allclose(direction, np.eye(3), atol=1e-9):
        return Read(data, spacing=tuple(float(s) for s in spacing), meta=meta)
    origin = [float(v) for v in image.get("Origin", "0 0 0").split()]
    steps = (direction * np.asarray(spacing)).T          # rows: the world step of i, j, k
    origin = np.asarray(origin) + np.asarray(first, float) @ steps
    return Read(data, affine=affine_from(steps, origin), meta=meta,
                notes=["the file's Direction rotates its axes: VTK's world frame is taken as "
                       "RAS+ (it has no anatomical convention)"])


# -- XML ---------------------------------------------------------------------------------
def _parse(blob, where):
    """The XML tree (the AppendedData payload cut out: raw bytes are not XML) and that payload
    (a view of the map: nothing after the XML is read here)."""
    start = blob.find(b"<AppendedData")
    appended = None
    check_alloc(len(blob) if start < 0 else start, where, "its XML")
    xml_part = blob[:] if start < 0 else None
    if start >= 0:
        tag_end = blob.find(b">", start)
        mark = blob.find(b"_", tag_end)
        if tag_end < 0 or mark < 0:
            raise InputError(f"{where} has an AppendedData element without its '_' marker; the "
                             "file is damaged")
        encoding = re.search(rb'encoding\s*=\s*"([^"]*)"', blob[start:tag_end])
        appended = (encoding.group(1).decode("ascii", "replace") if encoding else "raw",
                    memoryview(blob)[mark + 1:])
        xml_part = blob[:start] + b"</VTKFile>"
    try:
        root = ET.fromstring(xml_part)
    except ET.ParseError as exc:
        raise InputError(f"{where} is not valid VTK XML ({reason(exc)}); check that it is a "
                         "complete .vti file") from None
    return root, appended


def _file_header(root, where):
    kind = root.get("type")
    if root.tag != "VTKFile" or kind != "ImageData":
        hint = ("a parallel file: give it the .pvti suffix" if kind == "PImageData"
                else "save the data as image data (.vti)")
        raise InputError(f"{where} holds VTK {kind or root.tag!r}, not ImageData; {hint}")
    order = {"LittleEndian": "<", "BigEndian": ">"}.get(root.get("byte_order", "LittleEndian"))
    header = {"UInt32": "u4", "UInt64": "u8"}.get(root.get("header_type", "UInt32"))
    compressor = root.get("compressor", "")
    if order is None or header is None or (compressor and compressor not in _COMPRESSORS):
        raise InputError(f"{where} has byte_order {root.get('byte_order')!r}, header_type "
                         f"{root.get('header_type')!r}, compressor {compressor!r}; expected "
                         "LittleEndian/BigEndian, UInt32/UInt64 and "
                         f"{', '.join(_COMPRESSORS)} or none")
    return {"order": order, "header": np.dtype(order + header), "compressor": compressor}


def _geometry(image, where, tag="ImageData"):
    """(whole extent x0 x1 y0 y1 z0 z1, spacing, direction 3x3 with the axes' unit directions
    in columns or None)."""
    if image is None:
        raise InputError(f"{where} has no {tag} element; the file is damaged")
    whole = _extent(image.get("WholeExtent"), f"{where}: WholeExtent")
    try:
        spacing = [float(v) for v in image.get("Spacing", "1 1 1").split()]
        direction = image.get("Direction")
        direction = (np.array([float(v) for v in direction.split()]).reshape(3, 3)
                     if direction else None)
    except ValueError:
        spacing = []
    if len(spacing) != 3:
        raise InputError(f"{where} has Spacing {image.get('Spacing')!r} and Direction "
                         f"{image.get('Direction')!r}; expected 3 lengths and 9 numbers")
    return whole, spacing, direction


def _extent(text, what):
    """Six whole numbers ``x0 x1 y0 y1 z0 z1`` (inclusive node indices), each axis ``x0 <= x1``."""
    try:
        ext = [int(v) for v in (text or "").split()]
    except ValueError:
        ext = []
    if len(ext) != 6 or any(ext[2 * a + 1] < ext[2 * a] for a in range(3)):
        raise InputError(f"{what} is {text!r}; expected 6 whole numbers x0 x1 y0 y1 z0 z1 "
                         "(x0 <= x1, ...)")
    return ext


def _dims(ext):
    return [ext[2 * a + 1] - ext[2 * a] + 1 for a in range(3)]


def _point_arrays(piece, where):
    """The piece's point-data arrays (VTK's ghost-cell marks, ``vtkGhostType``, are not data)
    and the name of the active scalars."""
    point = piece.find("PointData")
    arrays = _data_arrays(piece, "PointData/DataArray")
    if not arrays:
        cells = piece.find("CellData")
        extra = (" (it has cell data only: values per voxel cell, not per node; convert with "
                 "ParaView's Cell Data to Point Data)" if cells is not None and len(cells) else "")
        raise InputError(f"{where} has no point-data array{extra}")
    return arrays, point.get("Scalars")


def _data_arrays(element, path):
    """The ``path`` arrays under ``element`` less VTK's ghost-cell marks (``vtkGhostType``)."""
    return [a for a in element.findall(path) if a.get("Name") != GHOSTS]


def _choose_array(where, arrays, active, channel):
    names = [a.get("Name", "") for a in arrays]
    if channel is None:
        if active in names:
            return names.index(active)
        if len(arrays) == 1:
            return 0
    return choose_index(where, "channel", channel, len(arrays), "point-data arrays "
                        + ", ".join(map(repr, names)), labels=names)


def _xml_dtype(node, order, where):
    kind = XML_TYPES.get(node.get("type"))
    if kind is None:
        raise InputError(f"{where}: array {node.get('Name')!r} has type {node.get('type')!r}; "
                         f"expected one of {', '.join(XML_TYPES)}")
    return np.dtype(order + kind)


def _array_values(node, dtype, count, head, appended, where, name):
    fmt = node.get("format", "ascii")
    label = f"{where}, array {name!r}"
    if fmt == "ascii":
        return _ascii_values((node.text or "").encode(), dtype, count, label)
    if fmt == "binary":
        raw = _b64(re.sub(rb"\s+", b"", (node.text or "").encode()), label)
    elif fmt == "appended":
        if appended is None:
            raise InputError(f"{label} is 'appended' but the file has no AppendedData section")
        encoding, payload = appended
        offset = int(node.get("offset", "0"))
        if encoding == "base64":
            # From the offset (in characters) to the section's end: the arrays after this one
            # decode harmlessly behind it, as its header says how many bytes are its own.
            text = bytes(payload[offset:])
            text = text[:text.find(b"<")] if b"<" in text else text
            raw = _b64(re.sub(rb"\s+", b"", text), label)
        elif encoding == "raw":
            raw = payload[offset:]
        else:
            raise InputError(f"{label}: AppendedData encoding {encoding!r}; expected raw or base64")
    else:
        raise InputError(f"{label} has format {fmt!r}; expected ascii, binary or appended")
    return np.frombuffer(_blocks(memoryview(raw), dtype, count, head, label), dtype=dtype, count=count)


def _b64(text, label):
    """Base64 that may be several encodings end to end (VTK encodes a header on its own)."""
    try:
        return bytearray().join(base64.b64decode(seg, validate=True)
                                for seg in re.findall(rb"[^=]+=*", text))
    except ValueError as exc:
        raise InputError(f"{label} is not valid base64 ({reason(exc)}); the file is damaged") from None


def _blocks(raw, dtype, count, head, label):
    """The array's bytes from its block header (one byte count, or the compression header)."""
    hs = head["header"]
    need = count * dtype.itemsize

    def ints(n, at=0):
        if len(raw) < at + n * hs.itemsize:
            raise InputError(f"{label} ends inside its block header; the file is truncated")
        return [int(v) for v in np.frombuffer(raw, dtype=hs, count=n, offset=at)]

    if not head["compressor"]:
        (size,) = ints(1)
        if size != need or len(raw) < hs.itemsize + need:
            raise InputError(f"{label} holds {min(size, len(raw) - hs.itemsize)} bytes but its "
                             f"{count} points of {dtype.name} need {need}; the file is truncated "
                             "or its extent is wrong")
        return raw[hs.itemsize:hs.itemsize + need]        # a view (of the map, when appended raw)
    nblocks, block, last = ints(3)
    sizes = ints(nblocks, 3 * hs.itemsize)
    total = (nblocks - 1) * block + (last or block) if nblocks else 0
    if total != need:
        raise InputError(f"{label} inflates to {total} bytes but its {count} points of "
                         f"{dtype.name} need {need}; its extent or header is wrong")
    check_alloc(need, label)
    at = (3 + nblocks) * hs.itemsize
    out = bytearray()
    for k, csize in enumerate(sizes):
        expected = last if (k == nblocks - 1 and last) else block
        out += _inflate_block(bytes(raw[at:at + csize]), expected, head["compressor"], label)
        at += csize
    return out


def _inflate_block(chunk, expected, compressor, label):
    if compressor == "vtkZLibDataCompressor":
        return inflate(chunk, expected, label, kind="zlib", label="zlib-compressed")
    if compressor == "vtkLZMADataCompressor":
        try:
            out = lzma.LZMADecompressor().decompress(chunk, max_length=expected + 1)
        except lzma.LZMAError as exc:
            raise InputError(f"{label} does not inflate ({reason(exc)}); the file is damaged") from None
    else:
        try:
            import lz4.block  # deferred: optional extra (io), only for LZ4-compressed files
        except ImportError:
            raise InputError(f"{label} is LZ4-compressed, which needs the lz4 package (pip "
                             "install lz4), or save it from ParaView with zlib compression") from None
        try:
            out = lz4.block.decompress(chunk, uncompressed_size=expected)
        except Exception as exc:  # lz4 raises LZ4BlockError
            raise InputError(f"{label} does not inflate ({reason(exc)}); the file is damaged") from None
    if len(out) != expected:
        raise InputError(f"{label} inflates a block to {len(out)} bytes, not {expected}; the file "
                         "is damaged")
    return out


def _ascii_values(text, dtype, count, label):
    try:
        values = np.array(text.split()[:count + 1], dtype=np.float64)
    except ValueError as exc:
        raise InputError(f"{label}: ASCII values do not parse as numbers ({reason(exc)})") from None
    if values.size < count:
        raise InputError(f"{label} has {values.size} ASCII values but needs {count}; the file is "
                         "truncated")
    return values[:count].astype(dtype.newbyteorder("="))


# -- legacy ------------------------------------------------------------------------------
def _legacy_header(blob, where):
    """The header lines up to LOOKUP_TABLE (or SCALARS' line) and the byte offset after it."""
    lines, pos = [], 0
    while len(lines) < 64:
        end = blob.find(b"\n", pos)
        if end < 0:
            break
        line = blob[pos:end].decode("latin-1").strip()
        pos = end + 1
        lines.append(line)
        if line.upper().startswith("LOOKUP_TABLE"):
            return lines, pos
    raise InputError(f"{where} has no SCALARS ... / LOOKUP_TABLE header lines; only legacy "
                     "STRUCTURED_POINTS files with scalar point data are read")


def _legacy_fields(lines, where):
    if len(lines) < 4 or not lines[0].lower().startswith("# vtk datafile"):
        raise InputError(f"{where} does not start with '# vtk DataFile Version'; it is not a "
                         "legacy VTK file")
    fields = {"ENCODING": lines[2].upper()}
    if fields["ENCODING"] not in ("ASCII", "BINARY"):
        raise InputError(f"{where} has encoding {lines[2]!r} on line 3; expected ASCII or BINARY")
    for line in lines[3:]:
        key, _, rest = line.partition(" ")
        key, rest = key.upper(), rest.split()
        if key == "DATASET" and (not rest or rest[0].upper() != "STRUCTURED_POINTS"):
            raise InputError(f"{where} holds DATASET {' '.join(rest) or '(none)'}; only "
                             "STRUCTURED_POINTS (image data) is a volume")
        if key == "SCALARS" and len(rest) >= 2 and (rest[1].lower() not in LEGACY_TYPES
                                                   or rest[2:3] not in ([], ["1"])):
            raise InputError(f"{where} has SCALARS {' '.join(rest)}; one component of "
                             f"{', '.join(LEGACY_TYPES)} is read")
        try:
            if key == "DIMENSIONS":
                fields[key] = [int(v) for v in rest[:3]]
            elif key in ("SPACING", "ASPECT_RATIO"):
                fields["SPACING"] = [float(v) for v in rest[:3]]
            elif key == "POINT_DATA":
                fields[key] = int(rest[0])
            elif key == "SCALARS":
                fields["SCALARS_NAME"], fields[key] = rest[0], LEGACY_TYPES[rest[1].lower()]
        except (IndexError, KeyError, ValueError):
            raise InputError(f"{where} has a header line {line!r} that does not parse; fix the "
                             "header") from None
    if not any(line.upper().startswith("DATASET") for line in lines):
        raise InputError(f"{where} has no DATASET line before its data; only STRUCTURED_POINTS "
                         "(image data) is a volume")
    missing = [k for k in ("DIMENSIONS", "POINT_DATA", "SCALARS") if k not in fields]
    if missing or len(fields["DIMENSIONS"]) != 3 or min(fields["DIMENSIONS"]) < 1:
        raise InputError(f"{where} lacks {', '.join(missing) or 'three DIMENSIONS'}; a "
                         "STRUCTURED_POINTS file needs DIMENSIONS, POINT_DATA and SCALARS lines")
    return fields
