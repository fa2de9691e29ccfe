// Self-shadowing, thesis section 5.4.7. L = normalized tangent-space light direction. The light
// ray rises from the surface toward the light and moves by +L.xy / L.z per unit of height in
// this basis (T = +u, B = +v), hence vec2(L.x, L.y) where the thesis's flipped-v basis had
// vec2(L.x, -L.y).

#if FEAT_SHADOW == 1
uniform int u_shadow_steps;

// Ray marching (5.4.7.1): start one step above the surface (the first step is skipped), rise by
// `layer_step` while the height field stays below the ray and the ray below 1. 1 = lit, 0 = shadowed.
float self_shadow(vec2 uv, vec3 L, float lod, inout float iters) {
    float n = float(u_shadow_steps);
#if SAFE_MATH
    if (L.z <= 0.0) return 0.0;             // light at or below the horizon: in shadow
    n = clamp(n, 1.0, float(FEAT_SHADOW_STEPS));
    float lz = max(L.z, LZ_MIN);
#else
    float lz = L.z;
#endif
    float layer_step = 1.0 / n;  // not `step`: that names a built-in function
    vec2 ldelta = L.xy * u_height_scale / (lz * n);
    vec2 offset = uv;
    float h = height_at(offset, lod);
    float height = h + layer_step;
    int it = 0;
#if SAFE_MATH
    // height rises by `layer_step` per iteration from >= layer_step to 1: at most n iterations.
    for (int i = 0; i <= FEAT_SHADOW_STEPS && h < height && height < 1.0; ++i) {
#else
    while (h < height && height < 1.0) {
#endif
        height += layer_step;
        offset += ldelta;
        h = height_at(offset, lod);
        ++it;
    }
    iters = max(iters, float(it));
    return h < height ? 1.0 : 0.0;
}
#endif

#if FEAT_SHADOW == 2
uniform float u_shadow_softening;

// Approximate soft shadows from the height map (5.4.7.2, Tatarchuk 2006): seven samples along
// the light ray, shadow = (1 - max_k s_k) * 0.45.
float self_shadow(vec2 uv, vec3 L, float lod, inout float iters) {
#if SAFE_MATH
    if (L.z <= 0.0) return 0.0;
#endif
    vec2 r = L.xy * u_height_scale;
    float h0 = height_at(uv, lod);
    float s = -1e30;
    s = max(s, (height_at(uv + r * 0.88 * 4.0, lod) - h0 - 0.88) * 4.22 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.77 * 4.0, lod) - h0 - 0.77) * 4.33 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.66 * 4.0, lod) - h0 - 0.66) * 4.44 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.55 * 4.0, lod) - h0 - 0.55) * 4.55 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.44 * 4.0, lod) - h0 - 0.44) * 4.66 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.33 * 4.0, lod) - h0 - 0.33) * 4.77 * u_shadow_softening);
    s = max(s, (height_at(uv + r * 0.22 * 4.0, lod) - h0 - 0.22) * 4.88 * u_shadow_softening);
    iters = max(iters, 7.0);
    float shadow = (1.0 - s) * 0.45;
#if SAFE_MATH
    // Never negative light. Above 1 it brightens texels that look down a slope toward the
    // light, as in the thesis; the height map's range bounds it (at most 0.45 * (1 + 1.88 * 4.88)).
    shadow = max(shadow, 0.0);
#endif
    return shadow;
}
#endif
