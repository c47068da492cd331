#version 460
#extension GL_GOOGLE_include_directive : require
// v[i] *= factor for i < n (build-time compiled by regolith_add_shaders in tests/gpu).
#include "scale_common.glsl"

layout(local_size_x = 64) in;
layout(std430, binding = 0) buffer Data { float v[]; };
layout(push_constant) uniform Push { float factor; uint n; } pc;

void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i < pc.n) v[i] = scaleValue(v[i], pc.factor);
}
