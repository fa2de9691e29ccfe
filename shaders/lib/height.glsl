// Height map access shared by the parallax and shadow loops.
//
// Inside loops the height is read with textureLod at one LOD computed before the loop from the
// derivatives of the unshifted uv: implicit derivatives are undefined in divergent control flow,
// and textureGrad inside the loop costs about a quarter more on llvmpipe.

uniform sampler2D u_height_map;
uniform float u_height_scale;

float height_lod(vec2 uv) {
    vec2 size = vec2(textureSize(u_height_map, 0));
    vec2 dx = dFdx(uv) * size;
    vec2 dy = dFdy(uv) * size;
    float d = max(dot(dx, dx), dot(dy, dy));
    return max(0.5 * log2(max(d, 1e-12)), 0.0);
}

float height_at(vec2 uv, float lod) {
    return textureLod(u_height_map, uv, lod).r;
}
