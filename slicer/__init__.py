"""slicer: OpenGL texture-slicing volume renderer with pre-integrated compositing.

Public API: :class:`Renderer` (``render(volume, camera, classification, sampling) -> Frame``),
:func:`render` (the keyword convenience), the option objects :class:`Sampling`,
:class:`Classification`, :class:`Clipping` (crop box, clip planes) and
:class:`Isosurfaces` (``compositing="iso"``), :func:`plan` (the GL-free frame plan), :class:`Frame`,
:class:`Camera`, :class:`Volume`, :func:`load_volume` and :class:`Lighting`.
Importing ``slicer`` loads no GL; the renderer's names load moderngl on first use.
"""
__version__ = "0.1.0"

from slicer.model.camera import Camera
from slicer.model.frame import Frame, FrameInfo, TableInfo
from slicer.model.lighting import Lighting
from slicer.model.options import Classification, Clipping, Isosurfaces, Sampling
from slicer.planning.frameplan import FramePlan, plan
from slicer.model.volume import Volume
from slicer.io.readers import load_volume

__all__ = ["Renderer", "render", "Frame", "FrameInfo", "TableInfo", "Camera", "Volume",
           "load_volume", "Lighting", "Sampling", "Classification", "Clipping", "Isosurfaces", "plan", "FramePlan",
           "__version__"]


def __getattr__(name):
    # Lazy so that reading volumes or planning frames does not import moderngl.
    if name in ("Renderer", "render"):
        from slicer.engine import renderer  # deferred: the renderer imports moderngl

        return getattr(renderer, name)
    raise AttributeError(f"module 'slicer' has no attribute {name!r}")
