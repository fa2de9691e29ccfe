// Parallax mapping, thesis sections 5.4.4 - 5.4.6.
//
// Tangent basis (agent/src/scene/geometry.rs): T = direction of increasing u, B = cross(N, T) =
// direction of increasing v, N out of the surface; E = normalized tangent-space vector to the eye.
// Height 1 is the surface, 0 the deepest point. A view ray entering at uv descends by
// (1 - height) * height_scale and moves by -E.xy / E.z per unit of depth, so the per-layer step is
// delta = -E.xy * height_scale / (E.z * layers): both components negative in this basis (the
// thesis's vec2(-E.x, E.y) belongs to its basis with v flipped).

#if FEAT_PARALLAX == 1
// Welsh 2004, offset limiting: v = h * scale - bias with scale = height_scale (0.04) and
// bias = scale / 2 (0.02). A raised texel (v > 0) is seen earlier along the ray, i.e. toward E.
vec2 parallax_uv(vec2 uv, vec3 E, float lod, inout float iters) {
    float h = height_at(uv, lod);
    float v = h * u_height_scale - 0.5 * u_height_scale;
    iters = max(iters, 1.0);
    return uv + v * E.xy;
}
#endif

#if FEAT_PARALLAX >= 2
uniform int u_layers;

// McGuire 2005 linear search (steep); with FEAT_PARALLAX 3 the Tatarchuk 2006 step back and
// linear interpolation between the last two layers (POM).
vec2 parallax_uv(vec2 uv, vec3 E, float lod, inout float iters) {
    float n = float(u_layers);
#if SAFE_MATH
    n = clamp(n, 1.0, float(FEAT_LAYERS));
    float ez = max(E.z, EZ_MIN);            // grazing view: limit the offset instead of exploding
#else
    float ez = E.z;
#endif
    float layer_step = 1.0 / n;  // not `step`: that names a built-in function
    float height = 1.0;
    vec2 offset = uv;
    float h = height_at(offset, lod);
    vec2 delta = -E.xy * u_height_scale / (ez * n);
    int it = 0;
#if SAFE_MATH
    // height falls by `layer_step` per layer and h >= 0, so n + 1 iterations always suffice.
    for (int i = 0; i <= FEAT_LAYERS && h < height; ++i) {
#else
    while (h < height) {
#endif
        height -= layer_step;
        offset += delta;
        h = height_at(offset, lod);
        ++it;
    }
    iters = max(iters, float(it));
#if FEAT_PARALLAX == 3
    vec2 prev = offset - delta;
    float h_prev = height_at(prev, lod) - (height + layer_step);
    float h_cur = h - height;
#if SAFE_MATH
    float denom = h_cur - h_prev;
    float w = abs(denom) > 1e-6 ? clamp(h_cur / denom, 0.0, 1.0) : 0.0;
#else
    float w = h_cur / (h_cur - h_prev);
#endif
    offset = w * prev + (1.0 - w) * offset;
#endif
    return offset;
}
#endif
