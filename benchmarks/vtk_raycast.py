"""VTK's GPU ray caster on a slicer frame's data, TF, image size and sample distance.

``vtk_frame_ms(volume, camera, classification, info)`` renders the volume's box-frame
grid with ``vtkGPUVolumeRayCastMapper`` offscreen (llvmpipe here), sample distance =
the frame's slab spacing, automatic adjustment off, the TF as VTK colour and scalar
opacity with opacity unit distance 1 (``alpha_i = 1 - exp(-tau_i)``), camera from
:func:`slicer.planning.frameplan.box_view`.  Returns ``{"ms": median, "error": None}`` or
``{"ms": None, "error": why}`` when VTK or its offscreen window is missing.
``vtk_frame_image`` returns VTK's image itself (RGBA read back as floats, over a black
background: premultiplied, 8-bit precision), ``vtk_images`` in a spawned process.
"""
from __future__ import annotations

import multiprocessing
import statistics
import time

import numpy as np

from preint import get_preset
from slicer.io.readers import load_volume
from slicer.io.synthetic import ct_head
from slicer.model.camera import Camera
from slicer.model.options import Classification, sized_classification
from slicer.planning.frameplan import box_view

__all__ = ["vtk_frame_ms", "vtk_frame_image", "vtk_cases", "vtk_scenes", "vtk_images",
           "load_source"]

_CACHE = {}


def _image(volume):
    import vtk  # deferred: vtk is an optional extra
    from vtk.util import numpy_support  # deferred: vtk is an optional extra
    key = id(volume.data)
    if key not in _CACHE:
        img = vtk.vtkImageData()
        img.SetDimensions(*volume.shape_xyz)
        img.SetSpacing(*map(float, volume.spacing))
        img.SetOrigin(*map(float, volume.box_min))
        arr = numpy_support.numpy_to_vtk(np.ascontiguousarray(volume.data).ravel(), deep=True)
        img.GetPointData().SetScalars(arr)
        _CACHE.clear()
        _CACHE[key] = (volume.data, img)
    return _CACHE[key][1]


def _property(tf, n, value_range=None):
    import vtk  # deferred: vtk is an optional extra
    colors, tau = tf.sample(n)
    # The TF's samples sit at t = j / (n - 1) of the frame's scalar range (slicer's mapping).
    xs = tf.sample_positions(n) if value_range is None else np.linspace(*value_range, n)
    ctf, otf = vtk.vtkColorTransferFunction(), vtk.vtkPiecewiseFunction()
    for x, c, t in zip(xs, colors, tau):
        ctf.AddRGBPoint(float(x), *map(float, c))
        otf.AddPoint(float(x), float(-np.expm1(-t)))
    prop = vtk.vtkVolumeProperty()
    prop.SetColor(ctf)
    prop.SetScalarOpacity(otf)
    prop.SetScalarOpacityUnitDistance(1.0)
    prop.SetInterpolationTypeToLinear()
    prop.ShadeOff()
    return prop


def _camera(ren, volume, camera):
    view = box_view(volume, camera)
    right, up, back = view.basis
    cam = ren.GetActiveCamera()
    cam.SetPosition(*map(float, view.eye))
    cam.SetFocalPoint(*map(float, view.eye - back))
    cam.SetViewUp(*map(float, up))
    if camera.projection == "orthographic":
        cam.ParallelProjectionOn()
        cam.SetParallelScale(camera.view_height / 2)
    else:
        cam.SetViewAngle(camera.fov)
    ren.ResetCameraClippingRange()


def _scene(volume, camera, classification, sample_distance, value_range):
    """VTK's offscreen window and volume actor for the frame, rendered once."""
    import vtk  # deferred: vtk is an optional extra

    mapper = vtk.vtkGPUVolumeRayCastMapper()
    mapper.SetInputData(_image(volume))
    mapper.SetAutoAdjustSampleDistances(False)
    mapper.SetSampleDistance(float(sample_distance))
    actor = vtk.vtkVolume()
    actor.SetMapper(mapper)
    n = sized_classification(classification)[0].table_size          # table_size="auto"
    actor.SetProperty(_property(classification.tf, n, value_range))
    ren = vtk.vtkRenderer()
    ren.AddVolume(actor)
    ren.SetBackground(0.0, 0.0, 0.0)
    win = vtk.vtkRenderWindow()
    win.SetOffScreenRendering(1)
    win.SetMultiSamples(0)
    win.SetSize(camera.width, camera.height)
    win.AddRenderer(ren)
    _camera(ren, volume, camera)
    win.Render()
    return win, actor


def vtk_frame_image(volume, camera, classification, sample_distance, value_range=None):
    """VTK's image of the frame, ``(H, W, 4)`` float32 rows top first, or raises."""
    import vtk  # deferred: vtk is an optional extra
    from vtk.util import numpy_support  # deferred: vtk is an optional extra
    win, _ = _scene(volume, camera, classification, sample_distance, value_range)
    arr = vtk.vtkFloatArray()
    win.GetRGBAPixelData(0, 0, camera.width - 1, camera.height - 1, 0, arr)
    win.Finalize()
    img = numpy_support.vtk_to_numpy(arr).reshape(camera.height, camera.width, 4)
    return np.ascontiguousarray(img[::-1], dtype=np.float32)


def vtk_frame_ms(volume, camera, classification, info, repeats=3, value_range=None):
    try:
        # deferred: vtk is an optional extra
        import vtk  # noqa: F401
    except ImportError as exc:
        return {"ms": None, "error": f"vtk not installed ({exc})"}
    try:
        win, actor = _scene(volume, camera, classification, info.slab_spacing, value_range)
        times = []
        for _ in range(repeats):
            actor.Modified()
            t0 = time.perf_counter()
            win.Render()
            win.WaitForCompletion()
            times.append(1e3 * (time.perf_counter() - t0))
        renderer = win.ReportCapabilities().splitlines()[:3]
        win.Finalize()
        return {"ms": statistics.median(times), "error": None, "window": type(win).__name__,
                "gl": [line.strip() for line in renderer]}
    except Exception as exc:     # no offscreen window on this machine, a driver refusal...
        return {"ms": None, "error": f"{type(exc).__name__}: {exc}"}


def _worker(shape, image, jobs):
    class _Info:
        def __init__(self, spacing):
            self.slab_spacing = spacing
    vol = ct_head(shape=shape)
    out = []
    for preset, view, spacing in jobs:
        cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **view)
        out.append(vtk_frame_ms(vol, cam, Classification(tf=get_preset(preset)), _Info(spacing)))
    return out


def _with_volumes(jobs):
    """``(volume, job)`` per job ``(source, ...)``, each source's volume loaded once in turn."""
    volumes = {}
    for job in jobs:
        if job[0] not in volumes:
            volumes.clear()
            volumes[job[0]] = load_source(job[0])
        yield volumes[job[0]], job


def _spawned(worker, *args):
    """``worker(*args)`` in a fresh (spawned) process (see :func:`vtk_cases`)."""
    with multiprocessing.get_context("spawn").Pool(1) as pool:
        return pool.apply(worker, args)


def _scene_worker(image, jobs):
    class _Info:
        def __init__(self, spacing):
            self.slab_spacing = spacing
    out = []
    for vol, (_, preset, view, spacing, value_range) in _with_volumes(jobs):
        cam = Camera.fit(vol.extent, width=image, height=image, target=vol.center, **view)
        out.append(vtk_frame_ms(vol, cam, Classification(tf=get_preset(preset)), _Info(spacing),
                                value_range=value_range))
    return out


def _image_worker(jobs):
    return [vtk_frame_image(vol, camera, Classification(tf=get_preset(preset)), distance, value_range)
            for vol, (_, preset, camera, distance, value_range) in _with_volumes(jobs)]


def vtk_images(jobs):
    """:func:`vtk_frame_image` per ``(source, preset, Camera, sample distance, (lo, hi))``.

    ``source`` as :func:`load_source`; a spawned process, as :func:`vtk_cases`.
    """
    return _spawned(_image_worker, list(jobs))


def load_source(source):
    """The volume of ``source``: ``("ct_head", (nx, ny, nz))`` or ``("file", path)``."""
    if source[0] == "ct_head":
        return ct_head(shape=tuple(source[1]))
    return load_volume(source[1])


def vtk_scenes(image, jobs):
    """:func:`vtk_frame_ms` per ``(source, preset, view keywords, sample distance, (lo, hi))``.

    ``source`` as :func:`load_source`; a spawned process, as :func:`vtk_cases`.
    """
    return _spawned(_scene_worker, int(image), list(jobs))


def vtk_cases(shape, image, jobs):
    """:func:`vtk_frame_ms` of the phantom for each ``(preset, view keywords, sample distance)``.

    Runs in a fresh (spawned) process: VTK's own EGL context must not share a
    process with the moderngl context being measured (it leaves that one unusable).
    """
    return _spawned(_worker, tuple(shape), int(image), list(jobs))
