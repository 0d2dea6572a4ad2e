"""The one place OpenGL contexts are made (headless EGL by default)."""
from __future__ import annotations

import ctypes.util

import moderngl

from preint.errors import InputError

#: Debian/Ubuntu packages that provide headless EGL + Mesa software/hardware drivers.
DEBIAN_PACKAGES = "libegl1 libgl1 libgles2 libegl-mesa0 libgl1-mesa-dri libgbm1"


class ContextError(InputError):
    """No usable OpenGL context; the message (one sentence) says what to install.

    A subclass of :class:`preint.errors.InputError` so that the CLIs print it
    as one sentence with exit status 2: the fix is on the user's side
    (missing system libraries or drivers), not a bug.
    """


def _missing_libraries():
    """Names of the GL system libraries that the dynamic loader cannot find."""
    wanted = {"libEGL.so.1": "EGL", "libGL.so.1": "GL", "libgbm.so.1 (Mesa)": "gbm"}
    return [name for name, lib in wanted.items() if ctypes.util.find_library(lib) is None]


def _fail(errors, require):
    missing = _missing_libraries()
    what = f"missing {', '.join(missing)}" if missing else "; ".join(errors)
    return ContextError(
        f"could not create an OpenGL {require // 100}.{require % 100 // 10} context ({what}); "
        f"install a GL driver, e.g. on Debian/Ubuntu `apt-get install {DEBIAN_PACKAGES}`, "
        f"or run on a machine with a GPU driver")


def create_context(*, standalone=True, require=330):
    """Create a moderngl context.

    Parameters
    ----------
    standalone : bool
        True (default): a headless context, EGL first (works on Mesa llvmpipe
        and on NVIDIA/AMD/Intel drivers without a display), then moderngl's
        default backend (GLX/WGL/CGL).  False: attach to the window system
        context current in this thread (e.g. made by glfw); see
        :func:`create_window_context`.
    require : int
        Minimum OpenGL version as ``major*100 + minor*10`` (330 = 3.3 core).

    Returns
    -------
    moderngl.Context

    Raises
    ------
    ContextError
        When no context of at least ``require`` can be made; the message
        names the missing libraries and how to install them.
    """
    errors = []
    if not standalone:
        try:
            return _check_version(moderngl.create_context(require=require), require)
        except ContextError:
            raise
        except Exception as exc:  # moderngl raises plain Exception subclasses
            raise _fail([f"window context: {exc}"], require) from None
    for kwargs in ({"backend": "egl"}, {}):
        try:
            ctx = moderngl.create_standalone_context(require=require, **kwargs)
        except Exception as exc:
            errors.append(f"{kwargs.get('backend', 'default')} backend: {str(exc).strip()}")
            continue
        return _check_version(ctx, require)
    raise _fail(errors, require)


def _check_version(ctx, require):
    if ctx.version_code < require:
        version = ctx.info.get("GL_VERSION", "?")
        ctx.release()
        raise ContextError(
            f"the OpenGL driver offers version {version} but {require // 100}.{require % 100 // 10} "
            f"is needed; update the GPU driver or install Mesa (`apt-get install {DEBIAN_PACKAGES}`)")
    return ctx


def create_window_context(*, require=330):
    """Wrap the GL context current in this thread (made by glfw for the viewer)."""
    return create_context(standalone=False, require=require)


def context_info(ctx):
    """A dict of what the driver reports: renderer, vendor, version, 3D texture limit."""
    info = ctx.info
    return {
        "renderer": info.get("GL_RENDERER"),
        "vendor": info.get("GL_VENDOR"),
        "version": info.get("GL_VERSION"),
        "version_code": ctx.version_code,
        "max_3d_texture_size": int(info.get("GL_MAX_3D_TEXTURE_SIZE", 0)),
        "max_texture_size": int(info.get("GL_MAX_TEXTURE_SIZE", 0)),
        "max_array_texture_layers": int(info.get("GL_MAX_ARRAY_TEXTURE_LAYERS", 0)),
    }
