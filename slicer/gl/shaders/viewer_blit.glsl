#version 330 core
// Viewer: draw the renderer's float target (GL rows: row 0 at the bottom) into the window,
// finished like slicer.gl.passes.finish (u_mode 0: premultiplied RGBA as it is; 1: mip/minip,
// grey = red where alpha > 0; 2: xray, grey = red / green where blue > 0), over an opaque
// background, sRGB-encoded exactly as slicer.io.image.to_display does for PNG files, so
// screenshots match saved renders.
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

out vec2 v_uv;

void main() {
    // One triangle covering the viewport; no vertex buffer needed.
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    // The render target is in GL order: its row 0 is the bottom of the window.
    v_uv = corner;
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler2D u_image;
uniform vec3 u_background;  // linear RGB in 0..1
uniform int u_mode;         // 0 premultiplied RGBA, 1 mip/minip, 2 xray

in vec2 v_uv;
out vec4 f_color;

vec3 srgb_encode(vec3 x) {
    x = clamp(x, 0.0, 1.0);
    vec3 lo = 12.92 * x;
    vec3 hi = 1.055 * pow(x, vec3(1.0 / 2.4)) - 0.055;
    return mix(hi, lo, vec3(lessThanEqual(x, vec3(0.0031308))));
}

void main() {
    vec4 src = texture(u_image, v_uv);
    if (u_mode == 1) {
        src = src.a > 0.0 ? vec4(vec3(src.r), 1.0) : vec4(0.0);
    } else if (u_mode == 2) {
        src = src.b > 0.0 ? vec4(vec3(src.g > 0.0 ? src.r / max(src.g, 1e-30) : 0.0), 1.0) : vec4(0.0);
    }
    f_color = vec4(srgb_encode(src.rgb + (1.0 - src.a) * u_background), 1.0);
}

#endif
