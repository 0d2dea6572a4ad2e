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
lower bounds, depth ``m`` and ``g - MARGIN``).  Which a mode is, is its row's ``bound``
(:data:`slicer.model.compositing.BOUNDS`: "max" or "min").

Exactness: a rejected fragment changes neither the colour nor the index target.  The cap
then ends at the nearest plane *drawn* at its pixel; its segment contributes the entry's
value (as unbricked) and that plane's front value (already in the result), so the image is
the unbricked one.  ``MARGIN`` (1e-4 in ``t``) covers the 24-bit depth quantum (6e-8) and
the float32 rounding of the shader's ``t`` against the float64 bound.
"""
from __future__ import annotations

from slicer.gl.depthmark import MARK_UNIT, MarkTargets
from slicer.gl.glsl import compile_program, program_sources
from slicer.planning.bricks import BOUND_GROUPS as GROUPS, bound_groups  # GL-free: planned with the bricks

__all__ = ["BoundSkipper", "bound_groups", "MARGIN", "GROUPS", "MARK_DEFINES"]

#: Margin in normalised scalar between a group's bound and a rejecting running result.
MARGIN = 1e-4
#: The marking shader's variant per bound: ``shaders/bound_mark.glsl`` marks ``1 - m`` (a
#: running maximum) with MODE_MIP, else ``m`` (a running minimum).
MARK_DEFINES = {"max": "MODE_MIP", "min": "MODE_MINIP"}


class BoundSkipper:
    """The marking programs (max, min bounds), an empty vertex array, and depth targets per colour target."""

    def __init__(self, ctx):
        self.ctx = ctx
        self.programs = {}
        for kind, define in MARK_DEFINES.items():
            vertex, fragment = program_sources("bound_mark", (define,))
            self.programs[kind] = compile_program(ctx, vertex, fragment)
        self.vaos = {kind: ctx.vertex_array(p, []) for kind, p in self.programs.items()}
        self.marks = MarkTargets(ctx)

    def draw_planes(self, vao_planes, *, first, blend, groups, color, index, bound, program):
        """Draw the plane vertex ``groups`` (after ``first``), marking the running result after each.

        ``bound``: the mode's row's bound, "max" (drawn by decreasing maxima) or "min".
        """
        self.programs[bound]["u_color"].value = MARK_UNIT

        def bound_depth(group):
            g = group[2]
            depth = 1.0 - g - MARGIN if bound == "max" else g - MARGIN
            program["u_bound_depth"].value = float(min(max(depth, 0.0), 1.0))

        self.marks.draw(vao_planes, first=first, parts=groups, blend=blend, targets=(color, index),
                        marking=(self.vaos[bound], "<"), before=bound_depth)

    def release(self):
        self.marks.release()
        for obj in list(self.vaos.values()) + list(self.programs.values()):
            obj.release()
