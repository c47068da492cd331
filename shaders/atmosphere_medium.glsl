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
  vec4 mieScaled;
  float mieTrunc;
};
#define REGOLITH_MEDIUM_DECLARED 1
Medium gMedium;

float mieTruncation(float g);
vec4 mieScaledMoments(float g);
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
  gMedium.mieScaled = mieScaledMoments(gMedium.mieG);
  gMedium.mieTrunc = mieTruncation(gMedium.mieG);
}

vec2 transmittanceUv(float r, float mu);
vec2 multiScatteringUv(float r, float muS);
vec4 transmittanceLut(float r, float mu) {
  return textureLod(transmittanceTex, vec3(transmittanceUv(r, mu), 0.0), 0.0);
}
// View rays take the single scattering with the TMS correction (shaders/atmosphere.h).
const bool kAtmoTmsSingle = true;
vec3 multiScatteringLut(float r, float muS, int layer) {
  return textureLod(multiScatteringTex, vec3(multiScatteringUv(r, muS), float(layer)), 0.0).rgb;
}
#endif
