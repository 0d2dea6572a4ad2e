#version 330 core
// Early ray termination: mark pixels whose front-to-back accumulated opacity reached
// 1 - u_epsilon by writing depth 0 there (slicer.gl.termination).  The plane pass tests depth,
// so the rasteriser rejects later plane fragments at marked pixels before shading them.
// Drawn into a framebuffer holding only the depth attachment: it samples the colour target,
// which no bound framebuffer writes meanwhile (no feedback loop).
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

void main() {
    // One triangle covering the viewport at the near plane (depth 0); no vertex buffer.
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(corner * 2.0 - 1.0, -1.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler2D u_color;     // the colour target (premultiplied, front to back)
uniform float u_epsilon;

void main() {
    if (texelFetch(u_color, ivec2(gl_FragCoord.xy), 0).a < 1.0 - u_epsilon) discard;
}

#endif
