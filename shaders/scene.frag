// One fragment shader for every scene. The agent compiles it per scene with one #define per
// known flag (FEAT_SPECULAR, FEAT_BUMP, FEAT_PARALLAX 0 none / 1 simple / 2 steep / 3 POM,
// FEAT_LAYERS, FEAT_SHADOW 0 none / 1 ray-marched / 2 height map, FEAT_SHADOW_STEPS,
// FEAT_EXTRA_GEOMETRY, FEAT_DEBUG) and SAFE_MATH 0|1, so each program holds only its features.
#include "lib/common.glsl"
#include "lib/lighting.glsl"
#if FEAT_PARALLAX > 0 || FEAT_SHADOW > 0
#include "lib/height.glsl"
#endif
#if FEAT_PARALLAX > 0
#include "lib/parallax.glsl"
#endif
#if FEAT_SHADOW > 0
#include "lib/shadow.glsl"
#endif

uniform sampler2D u_base_color;
#if FEAT_BUMP
uniform sampler2D u_normal_map;
#endif

#if FEAT_EXTRA_GEOMETRY
// 1 while drawing the room, 0 for the curved extra objects: those are normal-mapped and lit
// but get no parallax offset and no self-shadowing (the thesis drew its teapots with their own,
// simpler shader).
uniform int u_relief;
#define RELIEF (u_relief != 0)
#else
#define RELIEF true
#endif

in vec2 v_uv;
#if USES_EYE
in vec3 v_eye_ts;
#endif
in vec3 v_light_ts[NUM_LIGHTS];

layout(location = 0) out vec4 o_color;
#if FEAT_DEBUG
layout(location = 1) out vec4 o_debug_uv;    // (uv_in, uv_out)
layout(location = 2) out vec4 o_debug_eye;   // (E_ts normalized, max loop iterations)
#endif

void main() {
    vec2 uv = v_uv;
#if USES_EYE
    vec3 E = safe_normalize(v_eye_ts, vec3(0.0, 0.0, 1.0));
#endif
    float iters = 0.0;
    // Derivatives of the unshifted uv, taken in uniform control flow.
    vec2 gx = dFdx(uv);
    vec2 gy = dFdy(uv);
#if FEAT_PARALLAX > 0 || FEAT_SHADOW > 0
    float lod = height_lod(uv);
#endif
    vec2 uv_p = uv;
#if FEAT_PARALLAX > 0
    if (RELIEF) {
        uv_p = parallax_uv(uv, E, lod, iters);
    }
#endif
    vec3 base = textureGrad(u_base_color, uv_p, gx, gy).rgb;
#if FEAT_BUMP
    vec3 n = safe_normalize(textureGrad(u_normal_map, uv_p, gx, gy).rgb * 2.0 - 1.0,
                            vec3(0.0, 0.0, 1.0));
#else
    vec3 n = vec3(0.0, 0.0, 1.0);
#endif

    vec3 light = vec3(0.0);
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 Lv = v_light_ts[i];
        float d = length(Lv);
        vec3 L = safe_normalize(Lv, vec3(0.0, 0.0, 1.0));
        float att = attenuation(d);
        float ndotl = max(dot(n, L), 0.0);
#if FEAT_SHADOW == 1
        // As the thesis: the ray is marched only where the light reaches the surface.
        float shadow = RELIEF ? 0.0 : 1.0;
        if (RELIEF && ndotl > 0.0) {
            shadow = self_shadow(uv_p, L, lod, iters);
        }
#elif FEAT_SHADOW == 2
        float shadow = 1.0;
        if (RELIEF) {
            shadow = self_shadow(uv_p, L, lod, iters);
        }
#else
        float shadow = 1.0;
#endif
        vec3 term = MAT_DIFFUSE * u_light_diffuse[i].rgb * ndotl * att;
#if FEAT_SPECULAR
        if (ndotl > 0.0) {
            term += MAT_SPECULAR * u_light_specular[i].rgb * specular_power(n, L, E, att);
        }
#endif
        light += term * shadow;
    }
    vec3 color = light * base;
    // No clamp and no NaN mask here: the guards above keep the maths finite, and the stability
    // check must see what the maths produced (an RGBA8 target clamps on write anyway).
    o_color = vec4(color, 1.0);
#if FEAT_DEBUG
    o_debug_uv = vec4(uv, uv_p);
    o_debug_eye = vec4(E, iters);
#endif
}
