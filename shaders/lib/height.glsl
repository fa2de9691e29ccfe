// Height map access shared by the parallax and shadow loops.
//
// The height map has one level (GL_LINEAR, no mipmaps, thesis §5.4.1), so every read is at LOD
// 0: textureLod needs no derivatives, which are undefined in the loops' divergent control
// flow, and costs about a quarter less than textureGrad on llvmpipe.

uniform sampler2D u_height_map;

float height_at(vec2 uv) {
    return textureLod(u_height_map, uv, 0.0).r;
}
