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

from slicer.gl.depthmark import MARK_UNIT, MarkTargets
from slicer.gl.glsl import compile_program, program_sources

__all__ = ["Terminator", "chunks", "chunk_vertices"]


def chunk_vertices(n_vertices, planes, every):
    """Vertices in about ``every`` planes' worth of ``n_vertices`` over ``planes`` (whole triangles).

    ``planes`` counts every slab's plane (``FramePlan.planes``), drawn or not, so that a packed
    frame (``Sampling.slabs_per_fragment``) is marked every ``every`` slabs too.
    """
    return max(3, int(round(n_vertices / max(planes, 1) * every / 3)) * 3)


def chunks(n_vertices, planes, every):
    """Vertex ranges ``[(first, count)]`` of about ``every`` planes' worth each (whole triangles)."""
    if n_vertices == 0:
        return []
    per = chunk_vertices(n_vertices, planes, every)
    return [(s, min(per, n_vertices - s)) for s in range(0, n_vertices, per)]


class Terminator:
    """The marking program, its empty vertex array, and the depth targets (:class:`MarkTargets`)."""

    def __init__(self, ctx):
        self.ctx = ctx
        vertex, fragment = program_sources("terminate")
        self.program = compile_program(ctx, vertex, fragment)
        self.vao = ctx.vertex_array(self.program, [])
        self.marks = MarkTargets(ctx)

    def draw_planes(self, vao_planes, *, first, blend, parts, color, index, epsilon, render=None):
        """Draw the plane vertex ``parts`` (after ``first``), marking opaque pixels after each.

        ``render``: draws one part (:meth:`slicer.gl.streaming.StreamDraw.render_part`: streamed
        bricks, each with its window), else one draw call per part.
        """
        self.program["u_epsilon"].value = float(epsilon)
        self.program["u_color"].value = MARK_UNIT
        self.marks.draw(vao_planes, first=first, parts=parts, blend=blend, targets=(color, index),
                        marking=(self.vao, "<="), render=render)

    def release(self):
        self.marks.release()
        self.vao.release()
        self.program.release()
