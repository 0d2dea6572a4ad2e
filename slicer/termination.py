"""Early ray termination: front-to-back planes, chunked, with a depth mark of opaque pixels.

With ``Sampling(termination=True)`` the planes are composited front to back
("under" blending; an "over" frame is drawn that way, the same image to
rounding) and drawn in chunks of ``termination_every`` slices.  After each
chunk a full-screen pass (``shaders/terminate.glsl``) writes depth 0 where
the accumulated opacity reached ``1 - termination_epsilon``; the plane pass
tests depth (``<=`` against the cleared 1, no depth writes), so later plane
fragments there are rejected before shading.  What a terminated pixel leaves
out is at most ``(1 - alpha) <= epsilon`` of its colour (premultiplied, unlit
colours <= 1).  The cap is drawn after the planes through a framebuffer
without depth, as before.
"""
from __future__ import annotations

import moderngl

from .glsl import program_sources

__all__ = ["Terminator", "chunks"]


def chunks(n_vertices, planes, every):
    """Vertex ranges ``[(first, count)]`` of about ``every`` planes' worth each (whole triangles)."""
    if n_vertices == 0:
        return []
    per = max(3, int(round(n_vertices / max(planes, 1) * every / 3)) * 3)
    return [(s, min(per, n_vertices - s)) for s in range(0, n_vertices, per)]


class Terminator:
    """The marking program, its empty vertex array, and depth targets per colour target."""

    def __init__(self, ctx):
        self.ctx = ctx
        vertex, fragment = program_sources("terminate")
        self.program = ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        self.vao = ctx.vertex_array(self.program, [])
        self._targets = None       # (key, depth, planes fbo, mark fbo)

    def targets(self, color, index):
        """``(planes framebuffer with depth, mark framebuffer)`` over the renderer's targets."""
        key = (color, index)      # the objects (held here), so a new target never matches
        if self._targets is None or self._targets[0][0] is not color or self._targets[0][1] is not index:
            self._release_targets()
            depth = self.ctx.depth_texture(color.size)
            planes = self.ctx.framebuffer(color_attachments=[color, index], depth_attachment=depth)
            mark = self.ctx.framebuffer(depth_attachment=depth)
            self._targets = (key, depth, planes, mark)
        return self._targets[2], self._targets[3]

    def draw_planes(self, vao_planes, *, first, blend, parts, color, index, epsilon):
        """Draw the plane vertex ``parts`` (after ``first``), marking opaque pixels after each."""
        ctx = self.ctx
        planes, mark = self.targets(color, index)
        mark.use()
        mark.clear(depth=1.0)
        self.program["u_epsilon"].value = float(epsilon)
        self.program["u_color"].value = 7
        ctx.enable(moderngl.DEPTH_TEST)
        for i, (start, count) in enumerate(parts):
            planes.use()
            planes.depth_mask = False
            ctx.depth_func = "<="
            ctx.blend_func, ctx.blend_equation = blend
            vao_planes.render(moderngl.TRIANGLES, vertices=count, first=first + start)
            if i + 1 < len(parts):
                mark.use()
                mark.depth_mask = True
                ctx.depth_func = "1"
                color.use(7)
                ctx.disable(moderngl.BLEND)
                self.vao.render(moderngl.TRIANGLES, vertices=3)
                ctx.enable(moderngl.BLEND)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"

    def _release_targets(self):
        if self._targets is not None:
            for obj in self._targets[1:][::-1]:
                obj.release()
            self._targets = None

    def release(self):
        self._release_targets()
        self.vao.release()
        self.program.release()
