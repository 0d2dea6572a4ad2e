uniform mat4 u_mvp;
#if defined BOUND_DEPTH
uniform float u_bound_depth;   // window depth in [0, 1] of every vertex of this draw
#endif
in vec3 in_pos;
out vec3 v_world;
#if defined OWNED_PLANES
in float in_brick;             // the brick drawing this vertex (b = ix + nx (iy + ny iz))
in float in_steps;             // and its slab multiple
flat out float v_brick;
flat out float v_steps;
#endif

void main() {
    v_world = in_pos;
#if defined OWNED_PLANES
    v_brick = in_brick;
    v_steps = in_steps;
#endif
    gl_Position = u_mvp * vec4(in_pos, 1.0);
#if defined BOUND_DEPTH
    // The geometry is already cut at the near plane; a constant depth only feeds the test.
    gl_Position.z = (2.0 * u_bound_depth - 1.0) * gl_Position.w;
#endif
}
