// Parallax mapping, thesis sections 5.4.4 - 5.4.6.
//
// Tangent basis (agent/src/scene/geometry.rs): T = direction of increasing u, B = cross(N, T) =
// direction of increasing v, N out of the surface; E = normalized tangent-space vector to the eye.
// Height 1 is the surface, 0 the deepest point. A view ray entering at uv descends by
// (1 - height) * HEIGHT_SCALE and moves by -E.xy / E.z per unit of depth, so the per-layer step
// is delta = -E.xy * HEIGHT_SCALE / (E.z * layers): both components negative in this basis (the
// thesis's vec2(-E.x, E.y) belongs to its basis with v flipped).

#if FEAT_PARALLAX == 1
// Welsh 2004, offset limiting: v = h * scale - bias with scale = HEIGHT_SCALE (0.04) and
// bias = scale / 2 (0.02). A raised texel (v > 0) is seen earlier along the ray, i.e. toward E.
vec2 parallax_uv(vec2 uv, vec3 E) {
    float h = height_at(uv);
    float v = h * HEIGHT_SCALE - 0.5 * HEIGHT_SCALE;
    DEBUG_ONLY(g_iters = max(g_iters, 1.0);)
    return uv + v * E.xy;
}
#endif

#if FEAT_PARALLAX >= 2
// McGuire 2005 linear search (steep) through FEAT_LAYERS layers, a compile-time constant of
// the scene (thesis: `const int numSteps = 30`); with FEAT_PARALLAX 3 the Tatarchuk 2006 step
// back and linear interpolation between the last two layers (POM).
vec2 parallax_uv(vec2 uv, vec3 E) {
#if SAFE_MATH
    float ez = max(E.z, EZ_MIN);            // grazing view: limit the offset instead of exploding
#else
    float ez = E.z;
#endif
    const float layer_step = 1.0 / float(FEAT_LAYERS);  // not `step`: that names a built-in
    float height = 1.0;
    vec2 offset = uv;
    float h = height_at(offset);
    vec2 delta = -E.xy * HEIGHT_SCALE / (ez * float(FEAT_LAYERS));
    DEBUG_ONLY(int it = 0;)
#if SAFE_MATH
    // height falls by `layer_step` per layer and h >= 0, so FEAT_LAYERS + 1 iterations suffice.
    for (int i = 0; i <= FEAT_LAYERS && h < height; ++i) {
#else
    while (h < height) {
#endif
        height -= layer_step;
        offset += delta;
        h = height_at(offset);
        DEBUG_ONLY(++it;)
    }
    DEBUG_ONLY(g_iters = max(g_iters, float(it));)
#if FEAT_PARALLAX == 3
    vec2 prev = offset - delta;
    float h_prev = height_at(prev) - (height + layer_step);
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
