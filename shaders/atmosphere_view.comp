#version 460
// The view volume, once per frame before the march (shaders/atmosphere.h): for each column of
// kViewColumnPixels x kViewColumnPixels pixels, the ray through its centre, integrated slice by
// slice over its part in the atmosphere above the ground sphere; layer k holds the light
// scattered towards the camera (rgb, per unit sun illuminance) and the transmittance at the end
// of slice k (alpha: whether the ray ends on the ground sphere, in layer 1 whether it grazes the
// ground sphere, and the segment's length).
// raymarch.glsl interpolates both at each pixel's own hit distance.
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;

#include "gpu_types.h"
layout(std140, binding = 0) uniform Frame { FrameParams frame; };
layout(std140, binding = 1) uniform Look { LookParams look; };
layout(binding = 2) uniform sampler2DArray transmittanceTex;
layout(binding = 3) uniform sampler2DArray multiScatteringTex;
layout(rgba32f, binding = 4) writeonly uniform image2DArray inscatter;
layout(rgba32f, binding = 5) writeonly uniform image2DArray transmittance;

#include "atmosphere_medium.glsl"
// The diffuse field's SH bands that view rays read: 2 or 4 (AtmosphereDesc::diffuseOrder).
layout(constant_id = 0) const int kAtmoFieldBands = 4;
#include "atmosphere.h"

void main() {
  ivec2 col = ivec2(gl_GlobalInvocationID.xy);
  ivec2 size = imageSize(inscatter).xy;
  if (col.x >= size.x || col.y >= size.y) return;
  loadMedium();
  // The column's centre, in the pixel coordinates of the raymarcher's ndc.
  vec2 at = (vec2(col) + 0.5) * float(kViewColumnPixels);
  vec2 ndc = at / vec2(frame.size.xy) * 2.0 - 1.0;
  vec3 d = normalize(frame.forward.xyz + ndc.x * frame.right.w * frame.right.xyz - ndc.y * frame.up.w * frame.up.xyz);
  vec3 k = vec3(1.0, 1.0, look.radii.z);
  vec3 cA = frame.camDir.xyz * frame.camDir.w * k;
  vec3 dA = normalize(d * k);
  vec3 sA = normalize(frame.sun.xyz * k);
  float t0, t1;
  vec3 L = vec3(0.0), T = vec3(1.0), Ts = vec3(1.0);
  // Whether the column's ray ends on the ground sphere (alpha of the inscatter layers): a pixel
  // whose neighbourhood disagrees with its own ray integrates itself (shading.glsl).
  bool onGround;
  bool inside = viewSegment(cA, dA, t0, t1, onGround);
  float ground = inside && onGround ? 1.0 : 0.0;
  // Whether the column's ray grazes the ground sphere (alpha of inscatter layer 1; grazingRay in
  // atmosphere.h): pixels next to such a column integrate themselves.
  float grazes = inside && grazingRay(cA, dA, t0, t1, onGround) ? 1.0 : 0.0;
  float tMax = inside ? t1 - t0 : 0.0;
  vec3 x = cA + dA * (inside ? t0 : 0.0);
  float nu = dot(dA, sA);
  float phR = rayleighPhase(nu), phM = miePhase(gMedium.mieG, nu);
  float tA = 0.0;
  for (int s = 0; s < kViewSlices; ++s) {
    float tB = sliceEnd(s, tMax);
    scatterSegment(x, dA, tA, tB, sA, phR, phM, kSliceSamples, L, T, Ts);
    tA = tB;
    imageStore(inscatter, ivec3(col, s), vec4(L, s == 1 ? grazes : ground));
    imageStore(transmittance, ivec3(col, s), vec4(T, tMax));
  }
}
