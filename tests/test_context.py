"""The GL context: created headless on this machine (no skipping), reported, clear errors."""
import pytest

from preint.errors import InputError
from slicer.gl.context import DEBIAN_PACKAGES, ContextError, context_info, create_context


def test_session_context_is_gl33_or_newer(ctx):
    info = context_info(ctx)
    assert info["version_code"] >= 330
    assert info["max_3d_texture_size"] >= 256
    assert info["max_array_texture_layers"] >= 256
    assert info["renderer"] and info["version"]


def test_float_render_target_and_readback(ctx):
    # RGBA32F keeps values outside [0, 1] and below 8-bit resolution.
    import numpy as np
    tex = ctx.texture((4, 2), 4, dtype="f4")
    fbo = ctx.framebuffer(color_attachments=[tex])
    fbo.clear(0.25, 1e-5, 2.5, 1.0)
    got = np.frombuffer(fbo.read(components=4, dtype="f4"), np.float32).reshape(2, 4, 4)
    np.testing.assert_array_equal(got[..., 0], 0.25)
    np.testing.assert_allclose(got[..., 1], 1e-5, rtol=1e-6)
    np.testing.assert_array_equal(got[..., 2], 2.5)
    fbo.release(), tex.release()


def test_create_context_twice_and_release():
    a = create_context()
    b = create_context()
    assert a.version_code >= 330 and b.version_code >= 330
    a.release(), b.release()


def test_impossible_version_is_one_sentence_context_error():
    with pytest.raises(ContextError) as err:
        create_context(require=990)
    msg = str(err.value)
    assert isinstance(err.value, InputError)
    assert "9.9" in msg and DEBIAN_PACKAGES in msg and "\n" not in msg


def test_shader_sources_and_variants():
    from slicer.gl.glsl import available_shaders, program_sources
    assert "slab" in available_shaders()
    vertex, fragment = program_sources("slab", ("SLICING_3D", "MODE_PREINT"))
    # #defines go right after #version, which must stay the first directive.
    lines = vertex.splitlines()
    at = lines.index("#version 330 core")
    assert lines[at + 1:at + 4] == ["#define VERTEX_SHADER", "#define SLICING_3D", "#define MODE_PREINT"]
    assert all(line.startswith("//") for line in lines[:at])
    lines = fragment.splitlines()
    assert lines[lines.index("#version 330 core") + 1] == "#define FRAGMENT_SHADER"
    with pytest.raises(KeyError, match="no shader 'nope'.*slab"):
        program_sources("nope")


def test_every_slab_variant_compiles(ctx):
    from slicer.gl.glsl import program_sources
    for slicing in ("SLICING_3D", "SLICING_2D"):
        for mode in (("MODE_PREINT",), ("MODE_RIEMANN",), ("MODE_MIP",), ("MODE_MINIP",),
                     ("MODE_XRAY",), ("MODE_FETCH", "FETCH_PREINT"), ("MODE_FETCH", "FETCH_RIEMANN")):
            extras = [(), ("PERSPECTIVE",), ("CAP",), ("PERSPECTIVE", "CAP"), ("JITTER",),
                      ("CAP", "JITTER")]
            if mode in (("MODE_PREINT",), ("MODE_RIEMANN",)) and slicing == "SLICING_3D":
                extras += [("LIGHTING",), ("LIGHTING", "CAP", "JITTER", "PERSPECTIVE")]
            for extra in extras:
                vertex, fragment = program_sources("slab", (slicing,) + mode + extra)
                ctx.program(vertex_shader=vertex, fragment_shader=fragment).release()
    assert ctx.error == "GL_NO_ERROR"
