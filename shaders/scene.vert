// One vertex shader for every program; see scene.frag. FEAT_EXTRA_GEOMETRY is the program of
// scene 1's extra objects, the only geometry that moves (u_model); the room is in world space.
#include "lib/common.glsl"

layout(location = 0) in vec3 a_pos;
layout(location = 1) in vec3 a_normal;
layout(location = 2) in vec3 a_tangent;   // direction of increasing u
layout(location = 3) in vec2 a_uv;

uniform mat4 u_view_proj;
#if USES_EYE
uniform vec3 u_eye;                        // camera position, world space
#endif
#if FEAT_EXTRA_GEOMETRY
uniform mat4 u_model;                      // rotation, translation and uniform scale only
#endif

out vec2 v_uv;
#if USES_EYE
out vec3 v_eye_ts;                         // to the eye, tangent space, not normalized
#endif
out vec3 v_light_ts[NUM_LIGHTS];           // to each light, tangent space, not normalized

void main() {
#if FEAT_EXTRA_GEOMETRY
    vec4 world = u_model * vec4(a_pos, 1.0);
    mat3 normal_matrix = mat3(u_model);
#else
    vec4 world = vec4(a_pos, 1.0);
    mat3 normal_matrix = mat3(1.0);
#endif
    vec3 N = safe_normalize(normal_matrix * a_normal, vec3(0.0, 0.0, 1.0));
    vec3 T = normal_matrix * a_tangent;
    // Gram-Schmidt keeps TBN orthonormal, so tangent-space lengths are world lengths.
    T = safe_normalize(T - N * dot(N, T), vec3(1.0, 0.0, 0.0));
    vec3 B = cross(N, T);
    mat3 TBN = mat3(T, B, N);
    // v * TBN = (dot(v, T), dot(v, B), dot(v, N)): world vector into tangent space.
    for (int i = 0; i < NUM_LIGHTS; ++i) {
        v_light_ts[i] = (u_light_pos[i].xyz - world.xyz) * TBN;
    }
#if USES_EYE
    v_eye_ts = (u_eye - world.xyz) * TBN;
#endif
    v_uv = a_uv * UV_SCALE;
    gl_Position = u_view_proj * world;
}
