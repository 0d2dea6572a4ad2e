"""MIP/MinIP skipping by bound: brick groups that cannot change the running result are rejected.

A bricked "mip" frame composites with ``MAX`` (the colour and the index target alike), which
does not depend on the drawing order, so bricks may be drawn by decreasing *bound* (the
largest normalised scalar ``t`` any of their segments reads: the brick's range over its
nodes and apron, :func:`slicer.bricks.brick_ranges`) instead of by visibility.  They are
drawn in groups (:func:`bound_groups`); after each group a full-screen pass
(``shaders/bound_mark.glsl``) writes ``1 - m`` into depth, ``m`` the running maximum, and
every vertex of the next group sits at window depth ``1 - g - MARGIN``, ``g`` the group's
bound (the ``BOUND_DEPTH`` variant of ``shaders/slab.glsl``).  The depth test (``<``, no
depth writes) rejects a fragment before shading where ``m >= g + MARGIN``: every value it
could add is ``<= g < m``, so the pixel keeps its value.  "minip" mirrors it (increasing
lower bounds, depth ``m`` and ``g - MARGIN``).

Exactness: a rejected fragment changes neither the colour nor the index target.  The cap
then ends at the nearest plane *drawn* at its pixel; its segment contributes the entry's
value (as unbricked) and that plane's front value (already in the result), so the image is
the unbricked one.  ``MARGIN`` (1e-4 in ``t``) covers the 24-bit depth quantum (6e-8) and
the float32 rounding of the shader's ``t`` against the float64 bound.
"""
from __future__ import annotations

import moderngl
import numpy as np

from .glsl import program_sources

__all__ = ["BoundSkipper", "bound_groups", "MARGIN", "GROUPS"]

#: Margin in normalised scalar between a group's bound and a rejecting running result.
MARGIN = 1e-4
#: Groups (mark passes + 1) a bricked MIP/MinIP frame is drawn in (bench_bricks measures it).
GROUPS = 16


def bound_groups(count, bound, *, groups=GROUPS):
    """``((first, count, bound), ...)``: consecutive bricks in about ``groups`` parts of equal vertex count.

    Parameters
    ----------
    count : (B,) int
        Vertices of each brick, in drawing order (bricks sorted by bound).
    bound : (B,) float
        Each brick's bound; a group's bound is its first brick's (the loosest, by the sort).
    """
    count = np.asarray(count, np.int64)
    ends = np.cumsum(count)
    total = int(ends[-1]) if len(ends) else 0
    if total == 0:
        return ()
    # A group ends at the first brick whose end passes its share of the vertices.
    cuts = np.unique(np.searchsorted(ends, total * np.arange(1, groups + 1) / groups, side="left"))
    out, start_brick = [], 0
    for last in cuts:
        first_v = int(ends[start_brick] - count[start_brick])
        n = int(ends[last]) - first_v
        if n > 0:
            out.append((first_v, n, float(bound[start_brick])))
        start_brick = last + 1
        if start_brick >= len(count):
            break
    return tuple(out)


class BoundSkipper:
    """The marking programs (mip, minip), an empty vertex array, and depth targets per colour target."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.programs = {}
        for mode, define in (("mip", "MODE_MIP"), ("minip", "MODE_MINIP")):
            vertex, fragment = program_sources("bound_mark", (define,))
            self.programs[mode] = ctx.program(vertex_shader=vertex, fragment_shader=fragment)
        self.vaos = {mode: ctx.vertex_array(p, []) for mode, p in self.programs.items()}
        self._targets = None       # (color, index, depth, planes fbo, mark fbo)

    def targets(self, color, index):
        """``(planes framebuffer with depth, mark framebuffer)`` over the renderer's targets."""
        t = self._targets
        if t is None or t[0] is not color or t[1] is not index:
            self._release_targets()
            depth = self.ctx.depth_texture(color.size)
            planes = self.ctx.framebuffer(color_attachments=[color, index], depth_attachment=depth)
            mark = self.ctx.framebuffer(depth_attachment=depth)
            self._targets = (color, index, depth, planes, mark)
        return self._targets[3], self._targets[4]

    def draw_planes(self, vao_planes, *, first, blend, groups, color, index, mode, program):
        """Draw the plane vertex ``groups`` (after ``first``), marking the running result after each."""
        ctx = self.ctx
        planes, mark = self.targets(color, index)
        mark.use()
        mark.clear(depth=1.0)
        self.programs[mode]["u_color"].value = 7
        ctx.enable(moderngl.DEPTH_TEST)
        for i, (start, count, bound) in enumerate(groups):
            planes.use()
            planes.depth_mask = False
            ctx.depth_func = "<"
            ctx.blend_func, ctx.blend_equation = blend
            depth = 1.0 - bound - MARGIN if mode == "mip" else bound - MARGIN
            program["u_bound_depth"].value = float(min(max(depth, 0.0), 1.0))
            vao_planes.render(moderngl.TRIANGLES, vertices=count, first=first + start)
            if i + 1 < len(groups):
                mark.use()
                mark.depth_mask = True
                ctx.depth_func = "1"
                color.use(7)
                ctx.disable(moderngl.BLEND)
                self.vaos[mode].render(moderngl.TRIANGLES, vertices=3)
                ctx.enable(moderngl.BLEND)
        ctx.disable(moderngl.DEPTH_TEST)
        ctx.depth_func = "<"

    def _release_targets(self):
        if self._targets is not None:
            for obj in self._targets[2:][::-1]:
                obj.release()
            self._targets = None

    def release(self):
        self._release_targets()
        for obj in list(self.vaos.values()) + list(self.programs.values()):
            obj.release()
