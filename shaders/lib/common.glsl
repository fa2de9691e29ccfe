// Shared by both stages: the light block and the guarded helpers.
// Constants (NUM_LIGHTS, ATT_C, ATT_L, ATT_Q, SHININESS, ...) and the feature flags are #defines
// written by the agent (agent/src/scene/shader.rs) in front of this source.

// Only parallax, the specular half vector and the debug output need the eye vector.
#define USES_EYE (FEAT_PARALLAX > 0 || FEAT_SPECULAR || FEAT_DEBUG)

// std140: each vec4 takes 16 bytes, so the agent packs exactly 4 floats per light and member.
layout(std140) uniform Lights {
    vec4 u_light_pos[NUM_LIGHTS];       // xyz = world position
    vec4 u_light_diffuse[NUM_LIGHTS];   // rgb
#if FEAT_SPECULAR
    vec4 u_light_specular[NUM_LIGHTS];  // rgb
#endif
};

// normalize() of a zero vector is NaN; with SAFE_MATH a short vector falls back to `fallback`.
vec3 safe_normalize(vec3 v, vec3 fallback) {
#if SAFE_MATH
    float len = length(v);
    return len > 1e-6 ? v / len : fallback;
#else
    return normalize(v);
#endif
}
