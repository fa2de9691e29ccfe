// One fragment shader for every program. The agent compiles it per program with one #define
// per known flag (FEAT_SPECULAR, FEAT_BUMP, FEAT_PARALLAX 0 none / 1 simple / 2 steep / 3 POM,
// FEAT_LAYERS, FEAT_SHADOW 0 none / 1 ray-marched / 2 height map, FEAT_SHADOW_STEPS,
// FEAT_EXTRA_GEOMETRY, FEAT_DEBUG), SAFE_MATH 0|1 and the scene's constants (HEIGHT_SCALE,
// SHADOW_SOFTENING, ...), so each program holds only its features and its counts are
// compile-time constants. Scene 1's extra objects get their own program from this source:
// bump mapping and specular, no parallax, no shadow (the thesis's teapots had their own shader).
#include "lib/common.glsl"

#if FEAT_DEBUG
// Check builds only (the stability check reads it): the most iterations any loop of this
// fragment ran. Measured programs have neither the counter nor the extra outputs.
float g_iters = 0.0;
#define DEBUG_ONLY(s) s
#else
#define DEBUG_ONLY(s)
#endif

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

// One level each (GL_LINEAR, no mipmaps, thesis §5.4.1): every fetch is at LOD 0, read with
// textureLod so no derivatives are computed for a choice there is not.
uniform sampler2D u_base_color;
#if FEAT_BUMP
uniform sampler2D u_normal_map;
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
#if FEAT_PARALLAX > 0
    vec2 uv_p = parallax_uv(uv, E);
#else
    vec2 uv_p = uv;
#endif
    vec3 base = textureLod(u_base_color, uv_p, 0.0).rgb;
#if FEAT_BUMP
    vec3 n = safe_normalize(textureLod(u_normal_map, uv_p, 0.0).rgb * 2.0 - 1.0,
                            vec3(0.0, 0.0, 1.0));
#else
    vec3 n = vec3(0.0, 0.0, 1.0);
#endif
#if FEAT_SHADOW > 0
    // The height under the corrected coordinate, shared by the 8 lights' shadow tests.
    float h0 = height_at(uv_p);
#endif

    vec3 light = vec3(0.0);
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        vec3 Lv = v_light_ts[i];
        vec3 L = safe_normalize(Lv, vec3(0.0, 0.0, 1.0));
        float ndotl = max(dot(n, L), 0.0);
        // As the thesis (§5.4.2, §5.4.7): where the light does not reach the surface its
        // diffuse term is 0, and it gets no specular term and no shadow test.
        if (ndotl > 0.0) {
            float att = attenuation(length(Lv));
            vec3 term = MAT_DIFFUSE * u_light_diffuse[i].rgb * ndotl * att;
#if FEAT_SPECULAR
            term += MAT_SPECULAR * u_light_specular[i].rgb * specular_power(n, L, E, att);
#endif
#if FEAT_SHADOW > 0
            term *= self_shadow(uv_p, h0, L);
#endif
            light += term;
        }
    }
    vec3 color = light * base;
    // No clamp and no NaN mask here: the guards above keep the maths finite, and the stability
    // check must see what the maths produced (an RGBA8 target clamps on write anyway).
    o_color = vec4(color, 1.0);
#if FEAT_DEBUG
    o_debug_uv = vec4(uv, uv_p);
    o_debug_eye = vec4(E, g_iters);
#endif
}
