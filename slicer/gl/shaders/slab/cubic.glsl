#if defined FILTER_CUBIC && defined SLICING_3D
// Cubic B-spline reconstruction from 8 trilinear fetches (Sigg & Hadwiger 2005, "Fast
// third-order texture filtering", GPU Gems 2 ch. 20).  Per axis, at node index x = i + a
// (i = floor(x)), s(x) = w0 c[i-1] + w1 c[i] + w2 c[i+1] + w3 c[i+2] with the cubic B-spline
// weights below (all >= 0, sum 1).  A linear fetch at i - 1 + w1 / g0 returns
// (w0 c[i-1] + w1 c[i]) / g0 with g0 = w0 + w1 (> 0: at least 1/6), and one at
// i + 1 + w3 / g1 returns (w2 c[i+1] + w3 c[i+2]) / g1 with g1 = w2 + w3, so that
// s = g0 T(i + h0) + g1 T(i + h1), h0 = w1 / g0 - 1, h1 = w3 / g1 + 1.  The tensor product
// of the three axes is 2 x 2 x 2 trilinear fetches (each a 2 x 2 x 2 blend of texels).
// Lighting differentiates this spline (cubic_gradient): no precomputed gradient texture.
// The hardware blends with its own weight precision (8 fractional bits on many GPUs and on
// llvmpipe, measured): that rounding of h0, h1 is the method's error floor (docs/filters.md).
struct Bspline {
    vec3 g0, g1, h0, h1;       // per axis: pair weights and offsets from i
};

Bspline bspline_weights(vec3 a) {
    vec3 b = 1.0 - a;
    vec3 w0 = b * b * b / 6.0;
    vec3 w1 = (3.0 * a * a * a - 6.0 * a * a + 4.0) / 6.0;
    vec3 w3 = a * a * a / 6.0;
    Bspline w;
    w.g0 = w0 + w1;
    w.g1 = 1.0 - w.g0;
    w.h0 = w1 / w.g0 - 1.0;
    w.h1 = w3 / w.g1 + 1.0;
    return w;
}

// One trilinear fetch at node index x: texel 0 is node u_coef_shift - 1.  The whole-volume
// texture (shift 0: texel 0 = pad node -1) reads (x + 1.5) / shape as before windows came in,
// bit for bit: the compiler folds the literal 1.5 into the weights' offsets (h0 = w1 / g0 - 1),
// and subtracting a uniform 0 afterwards changes no bit, where a uniform 1.5 did (6.6e-6, measured).
float coef_at(vec3 x) {
    return textureLod(u_volume, ((x + 1.5) - u_coef_shift) / u_coef_shape, 0.0).r;
}

float bspline_sum(vec3 i, Bspline w) {
    vec3 p0 = i + w.h0;
    vec3 p1 = i + w.h1;
    float z0 = w.g0.y * (w.g0.x * coef_at(vec3(p0.x, p0.y, p0.z)) + w.g1.x * coef_at(vec3(p1.x, p0.y, p0.z)))
             + w.g1.y * (w.g0.x * coef_at(vec3(p0.x, p1.y, p0.z)) + w.g1.x * coef_at(vec3(p1.x, p1.y, p0.z)));
    float z1 = w.g0.y * (w.g0.x * coef_at(vec3(p0.x, p0.y, p1.z)) + w.g1.x * coef_at(vec3(p1.x, p0.y, p1.z)))
             + w.g1.y * (w.g0.x * coef_at(vec3(p0.x, p1.y, p1.z)) + w.g1.x * coef_at(vec3(p1.x, p1.y, p1.z)));
    return w.g0.z * z0 + w.g1.z * z1;
}

vec3 cubic_index(vec3 p, out vec3 i) {  // node index clamped to the box, split into i + a
    vec3 idx = clamp((p - u_box_min) / u_spacing, vec3(0.0), u_shape - 1.0);
    i = floor(idx);
    return idx - i;
}

// Raw scalar of the cubic B-spline at p (box frame).
float cubic_value(vec3 p) {
    vec3 i;
    vec3 a = cubic_index(p, i);
    return bspline_sum(i, bspline_weights(a));
}

// Gradient of the same spline, raw units per world unit (the gradient texture's units):
// central differences of the cubic value one node apart along each axis (48 fetches), each
// end clamped to the box like every sample.  Not the spline's exact derivative (24 fetches
// with derivative weights): that one amplifies what a scan holds near the Nyquist frequency
// (the prefilter gains 3x there, the derivative more) and lit MRI showed cell-periodic
// stripes (docs/filters.md); differences one node apart respond with zero there, equal (for
// "cubic") the node central differences of the linear filter's gradient texture at the nodes,
// and are smooth (C2) in between.
vec3 cubic_gradient(vec3 p) {
    vec3 g;
    for (int k = 0; k < 3; ++k) {
        vec3 e = vec3(0.0);
        e[k] = u_spacing[k];
        g[k] = (cubic_value(p + e) - cubic_value(p - e)) / (2.0 * u_spacing[k]);
    }
    return g;
}
#endif
