#version 460
// Copies every texel of a 2D-array texture into an SSBO: out[(l * h + y) * w + x] = tex[x, y, l].
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(binding = 0) uniform sampler2DArray tex;
layout(std430, binding = 1) writeonly buffer Out { vec4 texels[]; };

void main() {
  ivec3 size = textureSize(tex, 0);
  ivec3 p = ivec3(gl_GlobalInvocationID);
  if (p.x >= size.x || p.y >= size.y || p.z >= size.z) return;
  texels[(p.z * size.y + p.y) * size.x + p.x] = texelFetch(tex, p, 0);
}
