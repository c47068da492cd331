#version 460
// The atmosphere's LUTs, built at load (one dispatch per pass; shaders/atmosphere.h):
// pass 0 the transmittance; 1 the diffuse field's isotropic start, Hillaire's Psi_ms (reads 0);
// 3 one iteration of the diffuse field (reads 0 and the field before it, kFieldLayers layers);
// 2 the sky irradiance (reads 0 and the last field).
#extension GL_GOOGLE_include_directive : require
layout(local_size_x = 8, local_size_y = 8, local_size_z = 1) in;
layout(constant_id = 0) const int kPass = 0;

#include "gpu_types.h"
layout(std140, binding = 0) uniform Look { LookParams look; };
layout(binding = 1) uniform sampler2DArray transmittanceTex;
layout(binding = 2) uniform sampler2DArray multiScatteringTex;
layout(rgba32f, binding = 3) writeonly uniform image2DArray lut;

#include "atmosphere_medium.glsl"
const int kAtmoFieldBands = 4;  // the LUTs are built from the whole field
#include "atmosphere.h"

void main() {
  ivec2 px = ivec2(gl_GlobalInvocationID.xy);
  // The image's own size: a spec-constant ternary of ivec2 sizes here compiled (glslang 11,
  // Mesa 22.3) to a size that wrote 16 of the transmittance LUT's 64 rows.
  ivec2 size = imageSize(lut).xy;
  if (px.x >= size.x || px.y >= size.y) return;
  loadMedium();
  vec2 uv = (vec2(px) + 0.5) / vec2(size);
  vec3 v;
  float alpha = 1.0;
  if (kPass == 0) {
    // The transmittance, and the Mie density's integral on the same path in alpha (the delta-M
    // scaled medium's sun transmittance, sunTransmittanceScaled).
    vec2 rmu = transmittanceRMu(uv);
    vec4 t = integrateTransmittance(rmu.x, rmu.y);
    v = t.rgb;
    alpha = t.a;
  } else {
    // Texel centres: x = mu_s from -1 to 1, y = the altitude from the ground to the top.
    float muS = 2.0 * atmoUnitFromTexel(uv.x, size.x) - 1.0;
    float r = gMedium.bottom + atmoUnitFromTexel(uv.y, size.y) * (gMedium.top - gMedium.bottom);
    if (kPass == 3) {
      vec3 c[kFieldLayers];
      integrateField(r, muS, c);
      for (int l = 1; l < kFieldLayers; ++l) imageStore(lut, ivec3(px, l), vec4(c[l], 1.0));
      v = c[0];
    } else if (kPass == 1) {
      // Psi_ms is the isotropic field's mean radiance: c0 = Psi / Y00, the rest 0.
      v = integrateMultiScattering(r, muS) / 0.282095;
      for (int l = 1; l < kFieldLayers; ++l) imageStore(lut, ivec3(px, l), vec4(0.0, 0.0, 0.0, 1.0));
    } else {
      v = integrateSkyIrradiance(r, muS);
    }
  }
  imageStore(lut, ivec3(px, 0), vec4(v, alpha));
}
