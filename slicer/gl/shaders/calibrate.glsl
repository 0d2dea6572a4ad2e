#version 330 core
// The device calibration's kernels (slicer.gl.calibration): planes drawn in one call and
// blended like the slab pass, each fragment integrating u_slabs samples the way a slab does.
// SAMPLE_RIEMANN: a volume fetch and the dependent TF fetch per sample.  SAMPLE_PREINT: a
// volume fetch and the dependent fetch of a (front, back, length) table per slab, the back
// value reused as the next slab's front.  Neither: the fixed cost of a fragment.
// One file, two stages: the loader inserts "#define VERTEX_SHADER" or "#define FRAGMENT_SHADER".

#if defined VERTEX_SHADER

in vec3 in_pos;              // x, y in clip space; z the plane's depth into the volume, [0, 1]
out vec3 v_uvw;

void main() {
    v_uvw = vec3(in_pos.xy * 0.5 + 0.5, in_pos.z);
    gl_Position = vec4(in_pos.xy, 0.0, 1.0);
}

#elif defined FRAGMENT_SHADER

uniform sampler3D u_volume;
uniform sampler2D u_tf;       // (n, 1) RGBA: Riemann samples
uniform sampler3D u_table;    // (n, n, lengths) RGBA: pre-integrated slabs
uniform int u_slabs;
uniform float u_step;         // the slab length in texture units along z

in vec3 v_uvw;
out vec4 f_color;

void main() {
    vec4 acc = vec4(0.0);
#if defined SAMPLE_PREINT
    float front = texture(u_volume, v_uvw).r;
    // Cut segments have their own lengths: a length that varies across the image.
    float seg_length = fract(dot(v_uvw.xy, vec2(7.0, 3.0)));
#endif
#if defined SAMPLE_PREINT || defined SAMPLE_RIEMANN
    for (int k = 1; k <= u_slabs; ++k) {
        float s = texture(u_volume, v_uvw + vec3(0.0, 0.0, u_step * float(k))).r;
#if defined SAMPLE_PREINT
        vec4 c = texture(u_table, vec3(front, s, seg_length));
        front = s;
#else
        vec4 c = texture(u_tf, vec2(s, 0.5));
#endif
        acc += (1.0 - acc.a) * c;
    }
#else
    acc = vec4(0.01 * v_uvw, 0.01);
#endif
    f_color = acc;
}

#endif
