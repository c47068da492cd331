#version 460
// Evaluates tileValueGrad (shaders/samplers.glsl, the renderer's own code) at a list of
// (layer, s, t) points, for the CPU-GPU sampler agreement test.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 64) in;
layout(constant_id = 0) const int kN = 33;
layout(constant_id = 1) const int kPad = 2;
layout(constant_id = 2) const int kMethod = 4;
layout(binding = 0) uniform sampler2DArray atlas;
layout(std430, binding = 1) readonly buffer In { vec4 points[]; };  // x: layer, y: s, z: t
layout(std430, binding = 2) writeonly buffer Out { vec4 results[]; };  // value, h_s, h_t
layout(push_constant) uniform Push { uint count; } pc;
#include "samplers.glsl"
void main() {
  uint i = gl_GlobalInvocationID.x;
  if (i >= pc.count) return;
  vec4 p = points[i];
  results[i] = vec4(tileValueGrad(kMethod, int(p.x), p.yz), 0.0);
}
