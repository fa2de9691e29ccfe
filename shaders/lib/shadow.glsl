// Self-shadowing, thesis section 5.4.7, called only where the light reaches the surface
// (ndotl > 0). L = normalized tangent-space light direction; h0 = the height at uv, read once
// per fragment for all 8 lights. The light ray rises from the surface toward the light and
// moves by +L.xy / L.z per unit of height in this basis (T = +u, B = +v), hence vec2(L.x, L.y)
// where the thesis's flipped-v basis had vec2(L.x, -L.y).

#if FEAT_SHADOW == 1
// Ray marching (5.4.7.1) through FEAT_SHADOW_STEPS steps (thesis: `const int numShadowSteps =
// 30`): start one step above the surface (the first step is skipped), rise by `layer_step`
// while the height field stays below the ray and the ray below 1. 1 = lit, 0 = shadowed.
float self_shadow(vec2 uv, float h0, vec3 L) {
#if SAFE_MATH
    if (L.z <= 0.0) return 0.0;             // light at or below the horizon: in shadow
    float lz = max(L.z, LZ_MIN);
#else
    float lz = L.z;
#endif
    const float layer_step = 1.0 / float(FEAT_SHADOW_STEPS);  // not `step`: a built-in
    vec2 ldelta = L.xy * HEIGHT_SCALE / (lz * float(FEAT_SHADOW_STEPS));
    vec2 offset = uv;
    float h = h0;
    float height = h + layer_step;
    DEBUG_ONLY(int it = 0;)
#if SAFE_MATH
    // height rises by `layer_step` per iteration from >= layer_step to 1: at most
    // FEAT_SHADOW_STEPS iterations.
    for (int i = 0; i <= FEAT_SHADOW_STEPS && h < height && height < 1.0; ++i) {
#else
    while (h < height && height < 1.0) {
#endif
        height += layer_step;
        offset += ldelta;
        h = height_at(offset);
        DEBUG_ONLY(++it;)
    }
    DEBUG_ONLY(g_iters = max(g_iters, float(it));)
    return h < height ? 1.0 : 0.0;
}
#endif

#if FEAT_SHADOW == 2
// Approximate soft shadows from the height map (5.4.7.2, Tatarchuk 2006): seven samples along
// the light ray, shadow = (1 - max_k s_k) * 0.45, softening SHADOW_SOFTENING (thesis: 1).
float self_shadow(vec2 uv, float h0, vec3 L) {
#if SAFE_MATH
    if (L.z <= 0.0) return 0.0;
#endif
    vec2 r = L.xy * HEIGHT_SCALE;
    float s = (height_at(uv + r * 0.88 * 4.0) - h0 - 0.88) * (4.22 * SHADOW_SOFTENING);
    s = max(s, (height_at(uv + r * 0.77 * 4.0) - h0 - 0.77) * (4.33 * SHADOW_SOFTENING));
    s = max(s, (height_at(uv + r * 0.66 * 4.0) - h0 - 0.66) * (4.44 * SHADOW_SOFTENING));
    s = max(s, (height_at(uv + r * 0.55 * 4.0) - h0 - 0.55) * (4.55 * SHADOW_SOFTENING));
    s = max(s, (height_at(uv + r * 0.44 * 4.0) - h0 - 0.44) * (4.66 * SHADOW_SOFTENING));
    s = max(s, (height_at(uv + r * 0.33 * 4.0) - h0 - 0.33) * (4.77 * SHADOW_SOFTENING));
    s = max(s, (height_at(uv + r * 0.22 * 4.0) - h0 - 0.22) * (4.88 * SHADOW_SOFTENING));
    DEBUG_ONLY(g_iters = max(g_iters, 7.0);)
    float shadow = (1.0 - s) * 0.45;
#if SAFE_MATH
    // Never negative light. Above 1 it brightens texels that look down a slope toward the
    // light, as in the thesis; the height map's range bounds it (at most 0.45 * (1 + 1.88 * 4.88)).
    shadow = max(shadow, 0.0);
#endif
    return shadow;
}
#endif
