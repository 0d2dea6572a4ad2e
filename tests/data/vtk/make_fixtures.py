"""Writes the VTK image files beside this script with VTK itself (``pip install vtk``).

``python3 tests/data/vtk/make_fixtures.py``: a 6 x 5 x 4 grid (x fastest) holding
``1000 + 100 k + 10 j + i`` as int16 ("density") and its negative as float32 ("negated"),
spacing (0.5, 0.75, 2), origin (10, 20, 30), in every encoding the readers take.  The
files are committed (tests/test_vtk_image.py reads them); this script documents how they
were made (VTK 9.7.2) and needs vtk only to run.
"""
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
NX, NY, NZ = 6, 5, 4


def values():
    k, j, i = np.meshgrid(np.arange(NZ), np.arange(NY), np.arange(NX), indexing="ij")
    return (1000 + 100 * k + 10 * j + i).astype(np.int16)


def image(direction=None, two=False):
    import vtk
    from vtk.util.numpy_support import numpy_to_vtk

    img = vtk.vtkImageData()
    img.SetDimensions(NX, NY, NZ)
    img.SetSpacing(0.5, 0.75, 2.0)
    img.SetOrigin(10.0, 20.0, 30.0)
    if direction is not None:
        img.SetDirectionMatrix(*np.asarray(direction, float).ravel())
    a = numpy_to_vtk(values().ravel(), deep=True)
    a.SetName("density")
    img.GetPointData().SetScalars(a)
    if two:
        b = numpy_to_vtk((-values()).astype(np.float32).ravel(), deep=True)
        b.SetName("negated")
        img.GetPointData().AddArray(b)
    return img


def write_xml(name, img, mode, compressor=None, header64=False, big=False):
    import vtk

    w = vtk.vtkXMLImageDataWriter()
    w.SetFileName(str(HERE / name))
    w.SetInputData(img)
    {"ascii": w.SetDataModeToAscii, "binary": w.SetDataModeToBinary,
     "appended": w.SetDataModeToAppended}[mode]()
    if mode == "appended":
        w.SetEncodeAppendedData(False)
    if compressor is None:
        w.SetCompressorTypeToNone()
    elif compressor == "zlib":
        w.SetCompressorTypeToZLib()
    elif compressor == "lzma":
        w.SetCompressorTypeToLZMA()
    elif compressor == "lz4":
        w.SetCompressorTypeToLZ4()
    if header64:
        w.SetHeaderTypeToUInt64()
    if big:
        w.SetByteOrderToBigEndian()
    w.Write()


def main():
    import vtk

    write_xml("ascii.vti", image(two=True), "ascii")
    write_xml("binary.vti", image(two=True), "binary")
    write_xml("binary_zlib.vti", image(two=True), "binary", "zlib")
    write_xml("appended.vti", image(two=True), "appended")
    write_xml("appended_zlib64.vti", image(two=True), "appended", "zlib", header64=True)
    write_xml("appended_lzma_big.vti", image(two=True), "appended", "lzma", big=True)
    w = vtk.vtkXMLImageDataWriter()                       # appended, base64-encoded
    w.SetFileName(str(HERE / "appended_base64.vti"))
    w.SetInputData(image(two=True))
    w.SetDataModeToAppended()
    w.SetEncodeAppendedData(True)
    w.SetCompressorTypeToNone()
    w.Write()
    rot = [[0, -1, 0], [1, 0, 0], [0, 0, 1]]             # i along +y, j along -x
    write_xml("rotated.vti", image(direction=rot), "appended", "zlib")
    for mode in ("binary", "ascii"):
        w = vtk.vtkStructuredPointsWriter()
        w.SetFileName(str(HERE / f"legacy_{mode}.vtk"))
        w.SetInputData(image())
        w.SetFileTypeToBinary() if mode == "binary" else w.SetFileTypeToASCII()
        w.Write()
    pieces()


def pieces():
    """LZ4 blocks; and VTK's wavelet source (which splits into pieces, unlike a static image)
    on a grid whose extent starts at (-2, 0, 1): one piece, two pieces in one .vti, and parallel
    files (pieces in .vti files beside the .pvti, with and without a ghost layer)."""
    import vtk

    write_xml("appended_lz4.vti", image(two=True), "appended", "lz4")
    src = vtk.vtkRTAnalyticSource()
    src.SetWholeExtent(-2, 3, 0, 4, 1, 4)
    info = vtk.vtkImageChangeInformation()
    info.SetInputConnection(src.GetOutputPort())
    info.SetOutputSpacing(0.5, 0.75, 2.0)
    info.SetOutputOrigin(10.0, 20.0, 30.0)
    for name, count in (("wavelet.vti", 1), ("wavelet_two_pieces.vti", 2)):
        w = vtk.vtkXMLImageDataWriter()
        w.SetFileName(str(HERE / name))
        w.SetInputConnection(info.GetOutputPort())
        w.SetNumberOfPieces(count)
        w.SetDataModeToBinary()
        w.Write()
    for name, ghosts in (("wavelet.pvti", 0), ("wavelet_ghosts.pvti", 1)):
        w = vtk.vtkXMLPImageDataWriter()
        w.SetFileName(str(HERE / name))
        w.SetInputConnection(info.GetOutputPort())
        w.SetNumberOfPieces(3)
        w.SetStartPiece(0)
        w.SetEndPiece(2)
        w.SetGhostLevel(ghosts)
        w.SetDataModeToAppended()
        w.SetCompressorTypeToZLib()
        w.Write()


if __name__ == "__main__":
    main()
