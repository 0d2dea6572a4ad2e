#version 330 core
// Viewer: draw a premultiplied linear RGBA render (a float texture, row 0 at the top as the
// numpy array is uploaded) into the window, over an opaque background, sRGB-encoded exactly
// as slicer.image.to_display does for PNG files, so screenshots match saved renders.
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

out vec2 v_uv;

void main() {
    // One triangle covering the viewport; no vertex buffer needed.
    vec2 corner = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    // uv.y runs down the image: texture row 0 (the array's first row) is the top of the window.
    v_uv = vec2(corner.x, 1.0 - corner.y);
    gl_Position = vec4(corner * 2.0 - 1.0, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler2D u_image;
uniform vec3 u_background;  // linear RGB in 0..1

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
    f_color = vec4(srgb_encode(src.rgb + (1.0 - src.a) * u_background), 1.0);
}

#endif
