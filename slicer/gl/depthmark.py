"""Planes drawn in parts with a depth mark between parts: the early depth test then rejects
fragments before shading where the mark says they cannot change the pixel.

Shared by early ray termination (:mod:`slicer.gl.termination`: depth 0 where the pixel is
opaque) and MIP/MinIP skipping by bound (:mod:`slicer.gl.boundskip`: depth from the running
result).  The mark is a full-screen pass that reads the colour target (texture unit 7)
into a framebuffer with only the depth attachment, so it never samples the attachment it
writes; the planes' framebuffer tests that depth without writing it.
"""
from __future__ import annotations

import moderngl

__all__ = ["MarkTargets", "MARK_UNIT"]

#: Texture unit the marking passes read the colour target from.
MARK_UNIT = 7


class MarkTargets:
    """A depth texture with a planes framebuffer and a mark framebuffer over the renderer's targets."""

    def __init__(self, ctx):
        self.ctx = ctx
        self._targets = None       # (color, index, depth, planes fbo, mark fbo)

    def get(self, color, index):
        """``(planes framebuffer with depth, mark framebuffer)``; remade when the targets change."""
        t = self._targets
        if t is None or t[0] is not color or t[1] is not index:   # the objects (held here)
            self.release()
            depth = self.ctx.depth_texture(color.size)
            planes = self.ctx.framebuffer(color_attachments=[color, index], depth_attachment=depth)
            mark = self.ctx.framebuffer(depth_attachment=depth)
            self._targets = (color, index, depth, planes, mark)
        return self._targets[3], self._targets[4]

    def draw(self, vao_planes, *, first, parts, blend, targets, marking, before=None, render=None):
        """Draw the vertex ``parts`` ``[(start, count, ...)]`` after ``first``, marking between them.

        ``targets``: ``(color, index)`` textures; ``marking``: ``(vertex array of the marking
        pass, depth function of the planes' test against the mark (cleared to 1))``;
        ``before(part)``: called before each part is drawn (its
        uniforms); ``render(vao_planes, first, part)``: draws a part instead of one draw call
        (streamed bricks bind a window per brick, :mod:`slicer.gl.streaming`).  Leaves depth
        testing off and the depth function ``<``.
        """
        ctx = self.ctx
        color = targets[0]
        mark_vao, depth_func = marking
        planes, mark = self.get(*targets)
        mark.use()
        mark.clear(depth=1.0)
        ctx.enable(moderngl.DEPTH_TEST)
        for i, part in enumerate(parts):
            planes.use()
            planes.depth_mask = False
            ctx.depth_func = depth_func
            ctx.blend_func, ctx.blend_equation = blend
            if before is not None:
                before(part)
            if render is not None:
                render(vao_planes, first, part)
            else:
                vao_planes.render(moderngl.TRIANGLES, vertices=part[1], first=first + part[0])
            if i + 1 < len(parts):
                mark.use()
                mark.depth_mask = True
                ctx.depth_func = "1"
                color.use(MARK_UNIT)
                ctx.disable(moderngl.BLEND)
                mark_vao.render(moderngl.TRIANGLES, vertices=3)
                ctx.enable(moderngl.BLEND)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"

    def release(self):
        if self._targets is not None:
            for obj in self._targets[2:][::-1]:
                obj.release()
            self._targets = None
