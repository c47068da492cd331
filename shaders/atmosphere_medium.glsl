// The GPU side of shaders/atmosphere.h: the medium from the look buffer and the LUT lookups.
// The includer declares `look` (LookParams) and the samplers transmittanceTex, multiScatteringTex.
#ifndef REGOLITH_ATMOSPHERE_MEDIUM_GLSL
#define REGOLITH_ATMOSPHERE_MEDIUM_GLSL

struct Medium {
  float bottom, top;
  vec3 rayleighScattering;
  float rayleighHeight;
  vec3 mieScattering;
  float mieHeight;
  vec3 mieExtinction;
  float mieG;
  vec3 ozoneAbsorption;
  float ozoneCentre;
  float ozoneHalfWidth;
  vec3 groundAlbedo;
  vec2 mieMoments;
};
#define REGOLITH_MEDIUM_DECLARED 1
Medium gMedium;

vec2 mieLegendreMoments(float g);
void loadMedium() {
  gMedium.bottom = look.radii.x;
  gMedium.top = look.radii.y;
  gMedium.rayleighScattering = look.rayleigh.xyz;
  gMedium.rayleighHeight = look.rayleigh.w;
  gMedium.mieScattering = look.mieScattering.xyz;
  gMedium.mieHeight = look.mieScattering.w;
  gMedium.mieExtinction = look.mieExtinction.xyz;
  gMedium.mieG = look.radii.w;
  gMedium.ozoneAbsorption = look.ozone.xyz;
  gMedium.ozoneCentre = look.mieExtinction.w;
  gMedium.ozoneHalfWidth = look.ozone.w;
  gMedium.groundAlbedo = look.groundAlbedo.xyz;
  gMedium.mieMoments = mieLegendreMoments(gMedium.mieG);
}

vec2 transmittanceUv(float r, float mu);
vec2 multiScatteringUv(float r, float muS);
vec3 transmittanceLut(float r, float mu) {
  return textureLod(transmittanceTex, vec3(transmittanceUv(r, mu), 0.0), 0.0).rgb;
}
vec3 multiScatteringLut(float r, float muS, int layer) {
  return textureLod(multiScatteringTex, vec3(multiScatteringUv(r, muS), float(layer)), 0.0).rgb;
}
#endif
