#version 330 core
// MIP/MinIP bound skipping (slicer.gl.boundskip): copy the running result into depth so that the
// plane pass's depth test rejects a brick group's fragments where none can change it.
// MIP: depth = 1 - max so far; MINIP: depth = min so far (the colour target's red channel).
// Drawn into a framebuffer holding only the depth attachment: it samples the colour target,
// which no bound framebuffer writes meanwhile (no feedback loop).
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

void main() {
    // One triangle covering the viewport; no vertex buffer.
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler2D u_color;     // the colour target: grey = running max (mip) or min (minip)

void main() {
    float m = texelFetch(u_color, ivec2(gl_FragCoord.xy), 0).r;
#if defined MODE_MIP
    gl_FragDepth = clamp(1.0 - m, 0.0, 1.0);
#else
    gl_FragDepth = clamp(m, 0.0, 1.0);
#endif
}

#endif
