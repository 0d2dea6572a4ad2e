"""A moderngl renderer of Dear ImGui draw data (imgui-bundle), no PyOpenGL.

ImGui builds its frame as draw lists (vertices ``pos 2f, uv 2f, colour 4 x u8``,
32-bit indices (imgui-bundle's build), commands with a clip rectangle and a texture); :class:`ImGuiGL`
uploads them into one dynamic buffer pair per frame and draws each command with
a scissor, alpha blending ``(SRC_ALPHA, ONE_MINUS_SRC_ALPHA)``.  Textures follow
ImGui 1.92's protocol (``BackendFlags_.renderer_has_textures``): the font atlas
and any other ImGui texture arrive in ``draw_data.textures`` with a status
(create, update, destroy) and are mirrored as RGBA8 moderngl textures, whose GL
names are handed back as texture ids.
"""
from __future__ import annotations

import ctypes

import moderngl
import numpy as np

from slicer.gl.glsl import program_sources

__all__ = ["ImGuiGL", "VERTEX_BYTES", "INDEX_BYTES"]

#: ImDrawVert: pos (2 float32), uv (2 float32), colour (4 uint8).
VERTEX_BYTES = 20
#: ImDrawIdx: imgui-bundle builds ImGui with 32-bit indices.
INDEX_BYTES = 4


def _vector_bytes(vector, item_bytes):
    """The raw bytes of an ImGui ImVector (copied)."""
    count = vector.size()
    return ctypes.string_at(vector.data_address(), count * item_bytes) if count else b""


class ImGuiGL:
    """Draws ImGui's draw data with a moderngl context.

    Parameters
    ----------
    ctx : moderngl.Context
        The window's context (the draw goes to ``ctx.screen``).
    """

    def __init__(self, ctx):
        from imgui_bundle import imgui  # deferred: the view extra
        self.imgui, self.ctx = imgui, ctx
        io = imgui.get_io()
        # No renderer_has_vtx_offset: every command's vtx_offset stays 0 (moderngl draws
        # have no base vertex).
        io.backend_flags |= imgui.BackendFlags_.renderer_has_textures.value
        vertex, fragment = program_sources("imgui")
        self.program = ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        self.vbo = ctx.buffer(reserve=1 << 16, dynamic=True)
        self.ibo = ctx.buffer(reserve=1 << 15, dynamic=True)
        self.vao = self._vao()
        self.textures = {}

    def _vao(self):
        return self.ctx.vertex_array(self.program, [(self.vbo, "2f 2f 4f1", "in_pos", "in_uv", "in_color")],
                                     index_buffer=self.ibo, index_element_size=INDEX_BYTES)

    def _sync_textures(self, draw_data):
        status = self.imgui.ImTextureStatus
        for tex in draw_data.textures:
            if tex.status == status.want_create or tex.status == status.want_updates:
                pixels = np.ascontiguousarray(tex.get_pixels_array(), dtype=np.uint8)
                old = self.textures.pop(tex.unique_id, None)
                if old is not None:
                    old.release()
                gl = self.ctx.texture((tex.width, tex.height), 4, pixels.tobytes())
                gl.filter = (moderngl.LINEAR, moderngl.LINEAR)
                self.textures[tex.unique_id] = gl
                tex.set_tex_id(gl.glo)
                tex.set_status(status.ok)
            elif tex.status == status.want_destroy and tex.unused_frames > 0:
                old = self.textures.pop(tex.unique_id, None)
                if old is not None:
                    old.release()
                tex.set_tex_id(0)
                tex.set_status(status.destroyed)

    def render(self, draw_data, framebuffer_size):
        """Draw ``draw_data`` (``imgui.get_draw_data()``) into the window of ``framebuffer_size``."""
        ctx = self.ctx
        self._sync_textures(draw_data)
        width, height = framebuffer_size
        (x0, y0), (w, h) = draw_data.display_pos, draw_data.display_size
        if w <= 0 or h <= 0:
            return
        sx, sy = width / w, height / h
        self.program["u_projection"].write(np.array([
            [2.0 / w, 0, 0, 0], [0, -2.0 / h, 0, 0], [0, 0, -1, 0],
            [-(2 * x0 + w) / w, (2 * y0 + h) / h, 0, 1]], dtype="f4").tobytes())
        self.program["u_texture"].value = 0
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.SRC_ALPHA, moderngl.ONE_MINUS_SRC_ALPHA
        ctx.blend_equation = moderngl.FUNC_ADD
        ctx.disable(moderngl.DEPTH_TEST | moderngl.CULL_FACE)
        for draw_list in draw_data.cmd_lists:
            self._draw_list(draw_list, (x0, y0), (sx, sy), height)
        ctx.scissor = None
        ctx.disable(moderngl.BLEND)

    def _draw_list(self, draw_list, origin, scale, height):
        vertices = _vector_bytes(draw_list.vtx_buffer, VERTEX_BYTES)
        indices = _vector_bytes(draw_list.idx_buffer, INDEX_BYTES)
        if not indices:
            return
        if len(vertices) > self.vbo.size or len(indices) > self.ibo.size:
            self.vao.release(), self.vbo.release(), self.ibo.release()
            self.vbo = self.ctx.buffer(reserve=2 * len(vertices), dynamic=True)
            self.ibo = self.ctx.buffer(reserve=2 * len(indices), dynamic=True)
            self.vao = self._vao()
        self.vbo.write(vertices)
        self.ibo.write(indices)
        (x0, y0), (sx, sy) = origin, scale
        for cmd in draw_list.cmd_buffer:
            left, top, right, bottom = cmd.clip_rect
            box = ((left - x0) * sx, (top - y0) * sy, (right - x0) * sx, (bottom - y0) * sy)
            if box[2] <= box[0] or box[3] <= box[1]:
                continue
            self.ctx.scissor = (int(box[0]), int(height - box[3]), int(box[2] - box[0]), int(box[3] - box[1]))
            tex = self._texture(cmd.get_tex_id())
            if tex is not None:
                tex.use(0)
            self.vao.render(moderngl.TRIANGLES, vertices=cmd.elem_count, first=cmd.idx_offset)

    def _texture(self, glo):
        for tex in self.textures.values():
            if tex.glo == glo:
                return tex
        return None

    def release(self):
        """Free the program, buffers and textures."""
        for tex in self.textures.values():
            tex.release()
        self.textures.clear()
        for obj in (self.vao, self.vbo, self.ibo, self.program):
            obj.release()
