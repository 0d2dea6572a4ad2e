"""MIP/MinIP skipping by bound: brick groups that cannot change the running result are rejected.

A bricked "mip" frame composites with ``MAX`` (the colour and the index target alike), which
does not depend on the drawing order, so bricks may be drawn by decreasing *bound* (the
largest normalised scalar ``t`` any of their segments reads: the brick's range over its
nodes and apron, :func:`slicer.planning.bricks.brick_ranges`) instead of by visibility.  They are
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

from slicer.gl.depthmark import MARK_UNIT, MarkTargets
from slicer.gl.glsl import compile_program, program_sources
from slicer.gl.passes import MODE_DEFINES
from slicer.planning.bricks import BOUND_GROUPS as GROUPS, bound_groups  # GL-free: planned with the bricks

__all__ = ["BoundSkipper", "bound_groups", "MARGIN", "GROUPS"]

#: Margin in normalised scalar between a group's bound and a rejecting running result.
MARGIN = 1e-4


class BoundSkipper:
    """The marking programs (mip, minip), an empty vertex array, and depth targets per colour target."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.programs = {}
        for mode in ("mip", "minip"):
            vertex, fragment = program_sources("bound_mark", (MODE_DEFINES[mode],))
            self.programs[mode] = compile_program(ctx, vertex, fragment)
        self.vaos = {mode: ctx.vertex_array(p, []) for mode, p in self.programs.items()}
        self.marks = MarkTargets(ctx)

    def draw_planes(self, vao_planes, *, first, blend, groups, color, index, mode, program):
        """Draw the plane vertex ``groups`` (after ``first``), marking the running result after each."""
        self.programs[mode]["u_color"].value = MARK_UNIT

        def bound_depth(group):
            bound = group[2]
            depth = 1.0 - bound - MARGIN if mode == "mip" else bound - MARGIN
            program["u_bound_depth"].value = float(min(max(depth, 0.0), 1.0))

        self.marks.draw(vao_planes, first=first, parts=groups, blend=blend, targets=(color, index),
                        marking=(self.vaos[mode], "<"), before=bound_depth)

    def release(self):
        self.marks.release()
        for obj in list(self.vaos.values()) + list(self.programs.values()):
            obj.release()
