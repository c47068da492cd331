// The atmosphere model: one source for the GPU (atmosphere_lut.comp builds the LUTs, raymarch.glsl
// shades with them) and the CPU (engine/src/atmosphere.cpp, the same code on the same LUTs, which
// the tests hold against a brute-force double integral). docs/atmosphere.md derives it.
//
// The model is Hillaire 2020 ("A Scalable and Production Ready Sky and Atmosphere Rendering
// Technique"): Rayleigh, Mie and an ozone layer over a spherical planet; a transmittance LUT in
// Bruneton's (r, mu) parametrisation; the diffuse light field (every order of scattering but the
// direct sun) as spherical harmonics up to l = 4 per (r, mu_s), started from Hillaire's isotropic
// Psi_ms and iterated with the real phase functions; and single scattering integrated along each
// view ray with both. The field is the diffuse light of the delta-M scaled medium (Wiscombe 1977):
// the part k_5 of Mie scattering that forms the phase function's forward peak counts as not
// scattered, so that an l <= 4 field can hold what is left; the view ray's single scattering
// keeps the exact phase and extinction (docs/atmosphere.md).
//
// Both languages compile this file: the includer provides
//   vec4 transmittanceLut(float r, float mu);    // T from radius r (m), view cosine mu, to the top,
//                                                 // and in w the Mie density's integral on that path (m)
//   vec3 multiScatteringLut(float r, float muS, int layer);  // the field's SH coefficient `layer`
//   Medium gMedium;                               // the atmosphere (below), already filled in
//   int kAtmoFieldBands;                          // 2 or 4: the field's SH bands view rays read (a
//                                                 // specialization constant on the GPU)
//   bool kAtmoTmsSingle;                          // view rays' single scattering with the TMS
//                                                 // correction (the GPU: always); false: the real
//                                                 // medium's alone (the CPU twin's multiple = false)
// In C++ the file is included inside a class (engine/src/atmosphere.cpp), so those are members and
// the functions below are member functions; literals carry an f suffix (GLSL accepts it) so that
// glm's overloads resolve, and out-parameters go through ATMO_OUT.
#ifndef REGOLITH_ATMOSPHERE_H
#define REGOLITH_ATMOSPHERE_H

#ifdef __cplusplus
#define ATMO_OUT(T) T&
#define ATMO_INOUT(T) T&
#define ATMO_CONST static constexpr
#define ATMO_OUT_ARRAY(T, name, n) T (&name)[n]
#else
#define ATMO_OUT(T) out T
#define ATMO_INOUT(T) inout T
#define ATMO_CONST const
#define ATMO_OUT_ARRAY(T, name, n) out T name[n]
#endif

// LUT sizes (texels). The transmittance LUT is x: mu mapping, y: r mapping; the multiple-scattering
// LUT is x: mu_s in [-1, 1], y: altitude.
ATMO_CONST int kTransmittanceW = 256;
ATMO_CONST int kTransmittanceH = 64;
ATMO_CONST int kMultiScatteringSize = 32;
ATMO_CONST int kTransmittanceSteps = 256;    // midpoint steps per transmittance texel
ATMO_CONST int kMultiScatteringDirs = 64;    // 8 x 8 directions per texel of Hillaire's Psi_ms
ATMO_CONST int kMultiScatteringSteps = 20;   // steps along each of them
// The diffuse field's LUT: kMultiScatteringSize^2 texels of kFieldLayers SH coefficients (RGB
// each), iterated kFieldIterations times from Psi_ms. Each iteration integrates per texel
// kFieldSkyRings + kFieldGroundRings rings of directions (crowded towards the horizon) times
// kFieldAzimuths azimuths over half the circle (the field is symmetric about the sun's plane),
// each ray with kFieldSamples samples.
ATMO_CONST int kFieldOrder = 4;    // SH bands l <= 4
ATMO_CONST int kFieldLayers = 15;  // the functions even in y: (l + 1) per band
ATMO_CONST int kFieldIterations = 3;
ATMO_CONST int kFieldSkyRings = 12;
ATMO_CONST int kFieldGroundRings = 4;
ATMO_CONST int kFieldAzimuths = 8;
ATMO_CONST int kFieldSamples = 20;
ATMO_CONST int kViewSamples = 28;            // samples along a ray in integrateScattering
// A ray grazes the ground sphere when its lowest point lies inside its segment and within this
// many scale heights (the larger of Rayleigh's and Mie's) of the ground (grazingRay): beyond that
// the air is less than exp(-8) = 3e-4 as dense as at the ground.
ATMO_CONST float kGrazingScaleHeights = 8.0f;
// The renderer's view volume (atmosphere_view.comp): per column of 8 x 8 pixels, kViewSlices
// slices along the ray's part in the atmosphere, slice k ending at t = tMax ((k + 1) / K)^2,
// each integrated with kSliceSamples midpoint samples.
ATMO_CONST int kViewSlices = 32;
ATMO_CONST int kSliceSamples = 2;
ATMO_CONST int kViewColumnPixels = 8;
ATMO_CONST float kAtmoPi = 3.14159265358979f;

#ifndef REGOLITH_MEDIUM_DECLARED  // (atmosphere_medium.glsl declares it first on the GPU)
struct Medium {
  float bottom, top;       // radii of the ground and of the top of the atmosphere (m)
  vec3 rayleighScattering; // 1/m at the ground
  float rayleighHeight;    // scale height (m)
  vec3 mieScattering;      // 1/m at the ground
  float mieHeight;         // scale height (m)
  vec3 mieExtinction;      // 1/m at the ground (scattering + absorption)
  float mieG;              // Cornette-Shanks asymmetry
  vec3 ozoneAbsorption;    // 1/m at the peak of the tent
  float ozoneCentre;       // altitude of the peak (m)
  float ozoneHalfWidth;    // the tent falls to 0 this far above and below (m); 0: no ozone
  vec3 groundAlbedo;
  vec4 mieScaled;          // k1' .. k4' of the delta-M scaled Mie phase (mieScaledMoments)
  float mieTrunc;          // the delta-M truncation f = k5 (mieTruncation)
};
#endif

float atmoRayleighDensity(float h) { return exp(-max(h, 0.0f) / gMedium.rayleighHeight); }
float atmoMieDensity(float h) { return exp(-max(h, 0.0f) / gMedium.mieHeight); }
float atmoOzoneDensity(float h) {
  return gMedium.ozoneHalfWidth > 0.0f
             ? max(0.0f, 1.0f - abs(h - gMedium.ozoneCentre) / gMedium.ozoneHalfWidth)
             : 0.0f;
}
vec3 atmoExtinction(float h) {
  return gMedium.rayleighScattering * atmoRayleighDensity(h) + gMedium.mieExtinction * atmoMieDensity(h) +
         gMedium.ozoneAbsorption * atmoOzoneDensity(h);
}
// The delta-M scaled medium's extinction (mieTruncation): the forward peak's share f of Mie
// scattering removed.
vec3 atmoExtinctionScaled(float h) {
  return atmoExtinction(h) - gMedium.mieTrunc * gMedium.mieScattering * atmoMieDensity(h);
}

// Whether the ray x + t v (v unit) over its segment [t0, t1] in the atmosphere misses the ground
// sphere and passes its lowest point within kGrazingScaleHeights scale heights of the ground: the
// view volume's columns are too coarse for such rays (shading.glsl integrates them per pixel).
bool grazingRay(vec3 x, vec3 v, float t0, float t1, bool onGround) {
  float tLow = -dot(x, v);
  return !onGround && tLow > t0 && tLow < t1 &&
         length(x + v * tLow) - gMedium.bottom <
             kGrazingScaleHeights * max(gMedium.rayleighHeight, gMedium.mieHeight);
}

// (1 - exp(-ext dt)) / ext per channel, the weight of a segment of length dt in the
// energy-conserving step; by its series where ext dt is small (in float, 1 - exp(-x) is 0 for
// x < 6e-8: the thin top of the atmosphere would scatter nothing).
vec3 segmentWeight(vec3 ext, float dt) {
  vec3 x = ext * dt;
  vec3 exact = (vec3(1.0f) - exp(-x)) / max(ext, vec3(1e-30f));
  vec3 series = dt * (vec3(1.0f) - x * (0.5f - x * (1.0f / 6.0f)));
  return mix(exact, series, step(x, vec3(1e-2f)));
}

float rayleighPhase(float nu) { return 3.0f / (16.0f * kAtmoPi) * (1.0f + nu * nu); }
// Cornette-Shanks (the normalised form of Henyey-Greenstein with the Rayleigh-like factor).
float miePhase(float g, float nu) {
  float k = 3.0f / (8.0f * kAtmoPi) * (1.0f - g * g) / (2.0f + g * g);
  float den = 1.0f + g * g - 2.0f * g * nu;
  return k * (1.0f + nu * nu) / (den * sqrt(den));
}
// The Legendre moments k_l = 2 pi int p(mu) P_l(mu) dmu of Cornette-Shanks (k_0 = 1). It is
// Henyey-Greenstein (k_l = g^l) times 3 (1 + mu^2) / (2 (2 + g^2)), and
// mu^2 P_l = A P_(l+2) + B P_l + C P_(l-2), A = (l+1)(l+2) / ((2l+1)(2l+3)),
// B = (2l^2 + 2l - 1) / ((2l-1)(2l+3)), C = l(l-1) / ((2l-1)(2l+1)). Rayleigh's are k_2 = 1/10 and
// 0 for every other l >= 1.
float mieMoment(float g, int l) {
  float L = float(l);
  float A = (L + 1.0f) * (L + 2.0f) / ((2.0f * L + 1.0f) * (2.0f * L + 3.0f));
  float B = (2.0f * L * L + 2.0f * L - 1.0f) / ((2.0f * L - 1.0f) * (2.0f * L + 3.0f));
  float C = L * (L - 1.0f) / ((2.0f * L - 1.0f) * (2.0f * L + 1.0f));
  float gl = pow(abs(g), L) * (g < 0.0f && l % 2 == 1 ? -1.0f : 1.0f);
  float g2 = g * g;
  // g^(l-2) as g^l / g^2 loses nothing for l >= 2; for l = 1 the C term is 0.
  float glm2 = l >= 2 ? pow(abs(g), L - 2.0f) * (g < 0.0f && l % 2 == 1 ? -1.0f : 1.0f) : 0.0f;
  return 3.0f / (2.0f * (2.0f + g2)) * (gl * (1.0f + B) + A * gl * g2 + C * glm2);
}
// Delta-M for a field of l <= 4 (Wiscombe 1977): the truncation f = k_5, and the scaled moments
// k_l' = (k_l - f) / (1 - f). The scaled medium scatters (1 - f) sigma_M with the phase of
// moments k', and its Mie extinction is sigma_M,ext - f sigma_M.
float mieTruncation(float g) { return max(mieMoment(g, kFieldOrder + 1), 0.0f); }
vec4 mieScaledMoments(float g) {
  float f = mieTruncation(g);
  return (vec4(mieMoment(g, 1), mieMoment(g, 2), mieMoment(g, 3), mieMoment(g, 4)) - vec4(f)) / (1.0f - f);
}
// The scaled medium's Mie phase: its l <= 4 Legendre series, clamped at 0.
float mieScaledPhase(float nu) {
  float n2 = nu * nu;
  float p2 = 1.5f * n2 - 0.5f, p3 = nu * (2.5f * n2 - 1.5f), p4 = (35.0f * n2 * n2 - 30.0f * n2 + 3.0f) / 8.0f;
  vec4 k = gMedium.mieScaled;
  return max(1.0f + 3.0f * k.x * nu + 5.0f * k.y * p2 + 7.0f * k.z * p3 + 9.0f * k.w * p4, 0.0f) / (4.0f * kAtmoPi);
}
// The real spherical harmonics l <= 4 that are even in y (cos(m phi)), of a unit direction given as
// x, y^2 and z, in the field's order: band by band, m = 0 .. l.
void shField(float x, float y2, float z, ATMO_OUT_ARRAY(float, Y, kFieldLayers)) {
  float z2 = z * z, x2 = x * x, c2 = x2 - y2, c3 = x * (x2 - 3.0f * y2);
  Y[0] = 0.282095f;
  Y[1] = 0.488603f * z;
  Y[2] = 0.488603f * x;
  Y[3] = 0.315392f * (3.0f * z2 - 1.0f);
  Y[4] = 1.092548f * x * z;
  Y[5] = 0.546274f * c2;
  Y[6] = 0.373176f * z * (5.0f * z2 - 3.0f);
  Y[7] = 0.457046f * x * (5.0f * z2 - 1.0f);
  Y[8] = 1.445306f * z * c2;
  Y[9] = 0.590044f * c3;
  Y[10] = 0.105786f * (35.0f * z2 * z2 - 30.0f * z2 + 3.0f);
  Y[11] = 0.669046f * x * z * (7.0f * z2 - 3.0f);
  Y[12] = 0.473087f * c2 * (7.0f * z2 - 1.0f);
  Y[13] = 1.770131f * z * c3;
  Y[14] = 0.625836f * (x2 * x2 - 6.0f * x2 * y2 + y2 * y2);
}

// Distance from radius r along a direction of cosine mu (to the local zenith) to the sphere of
// radius R (r <= R: the far root); the rounding-safe forms of Bruneton 2017.
float distanceToSphereFar(float r, float mu, float R) {
  float disc = r * r * (mu * mu - 1.0f) + R * R;
  return max(-r * mu + sqrt(max(disc, 0.0f)), 0.0f);
}
float distanceToTop(float r, float mu) { return distanceToSphereFar(r, mu, gMedium.top); }
float distanceToBottom(float r, float mu) {
  float disc = r * r * (mu * mu - 1.0f) + gMedium.bottom * gMedium.bottom;
  return max(-r * mu - sqrt(max(disc, 0.0f)), 0.0f);
}
bool rayHitsGround(float r, float mu) {
  return mu < 0.0f && r * r * (mu * mu - 1.0f) + gMedium.bottom * gMedium.bottom >= 0.0f;
}

// The transmittance LUT's coordinates (Bruneton 2017, 2.3): x_mu from the distance to the top
// between its extremes at this r, x_r = rho / H; texel centres at the ends.
float atmoTexelCoord(float x, int n) { return 0.5f / float(n) + x * (1.0f - 1.0f / float(n)); }
float atmoUnitFromTexel(float u, int n) { return (u - 0.5f / float(n)) / (1.0f - 1.0f / float(n)); }
vec2 transmittanceUv(float r, float mu) {
  float H = sqrt(gMedium.top * gMedium.top - gMedium.bottom * gMedium.bottom);
  float rho = sqrt(max(r * r - gMedium.bottom * gMedium.bottom, 0.0f));
  float d = distanceToTop(r, mu);
  float dMin = gMedium.top - r, dMax = rho + H;
  float xMu = dMax > dMin ? (d - dMin) / (dMax - dMin) : 0.0f;
  return vec2(atmoTexelCoord(clamp(xMu, 0.0f, 1.0f), kTransmittanceW),
              atmoTexelCoord(clamp(rho / H, 0.0f, 1.0f), kTransmittanceH));
}
// The inverse: (r, mu) of a texel centre uv.
vec2 transmittanceRMu(vec2 uv) {
  float xMu = atmoUnitFromTexel(uv.x, kTransmittanceW), xR = atmoUnitFromTexel(uv.y, kTransmittanceH);
  float H = sqrt(gMedium.top * gMedium.top - gMedium.bottom * gMedium.bottom);
  float rho = H * xR;
  float r = sqrt(rho * rho + gMedium.bottom * gMedium.bottom);
  float dMin = gMedium.top - r, dMax = rho + H;
  float d = dMin + xMu * (dMax - dMin);
  float mu = d == 0.0f ? 1.0f : (H * H - rho * rho - d * d) / (2.0f * r * d);
  return vec2(r, clamp(mu, -1.0f, 1.0f));
}

// The transmittance to the top from (r, mu), by the midpoint rule, and in w the Mie density's
// integral D_M on the same path (a LUT texel).
vec4 integrateTransmittance(float r, float mu) {
  float d = distanceToTop(r, mu);
  float dt = d / float(kTransmittanceSteps);
  vec3 depth = vec3(0.0f);
  float mieDepth = 0.0f;
  for (int i = 0; i < kTransmittanceSteps; ++i) {
    float t = (float(i) + 0.5f) * dt;
    // (r - t)^2 at mu = -1 cancels in float: never below 0.
    float ri = sqrt(max(r * r + t * t + 2.0f * r * mu * t, 0.0f));
    depth += atmoExtinction(ri - gMedium.bottom) * dt;
    mieDepth += atmoMieDensity(ri - gMedium.bottom) * dt;
  }
  return vec4(exp(-depth), mieDepth);
}

// The sun's transmittance at (r, mu_s): 0 where the planet is in the way.
vec3 sunTransmittance(float r, float muS) {
  return rayHitsGround(r, muS) ? vec3(0.0f) : vec3(transmittanceLut(r, muS));
}
// The same in the delta-M scaled medium: the forward peak's share f of Mie scattering stays in
// the beam, T' = T exp(f sigma_M D_M) (one LUT read: D_M is its w).
vec3 sunTransmittanceScaled(float r, float muS) {
  vec4 t = transmittanceLut(r, muS);
  return rayHitsGround(r, muS) ? vec3(0.0f) : vec3(t) * exp(gMedium.mieTrunc * gMedium.mieScattering * t.w);
}

// The multiple-scattering LUT's coordinates: mu_s in [-1, 1] across, altitude up.
vec2 multiScatteringUv(float r, float muS) {
  float x = clamp(0.5f + 0.5f * muS, 0.0f, 1.0f);
  float y = clamp((r - gMedium.bottom) / (gMedium.top - gMedium.bottom), 0.0f, 1.0f);
  return vec2(atmoTexelCoord(x, kMultiScatteringSize), atmoTexelCoord(y, kMultiScatteringSize));
}

// One texel of the multiple-scattering LUT (Hillaire 2020, 5.5): from a point at radius r with the
// sun at cosine muS, integrate over the sphere of directions the second-order luminance L_2 (single
// scattering arriving there, with the lit ground's bounce) and the transfer f_ms (the fraction of
// isotropically scattered light that scatters again towards the point). The orders beyond are the
// geometric sum L_2 / (1 - f_ms). One change from the paper: the first scattering of L_2 uses the
// real phase functions (Hillaire takes it isotropic too); the LUT still depends on (r, mu_s)
// only, and the Monte Carlo comparison in docs/atmosphere.md moves 2-4 % closer. Like the field it
// starts, it is the delta-M scaled medium's.
vec3 integrateSecondOrder(float r, float muS, ATMO_OUT(vec3) transfer) {
  vec3 x = vec3(0.0f, 0.0f, r);
  vec3 s = vec3(sqrt(max(1.0f - muS * muS, 0.0f)), 0.0f, muS);
  vec3 L2 = vec3(0.0f), fms = vec3(0.0f);
  for (int k = 0; k < kMultiScatteringDirs; ++k) {
    // An 8 x 8 grid of directions, uniform in cos(theta) and phi (equal solid angles).
    float ct = 1.0f - 2.0f * (float(k / 8) + 0.5f) / 8.0f;
    float ph = 2.0f * kAtmoPi * (float(k % 8) + 0.5f) / 8.0f;
    float st = sqrt(max(1.0f - ct * ct, 0.0f));
    vec3 v = vec3(st * cos(ph), st * sin(ph), ct);
    bool ground = rayHitsGround(r, ct);
    float tMax = ground ? distanceToBottom(r, ct) : distanceToTop(r, ct);
    float dt = tMax / float(kMultiScatteringSteps);
    vec3 T = vec3(1.0f), L = vec3(0.0f), F = vec3(0.0f);
    float nu = dot(v, s);
    for (int i = 0; i < kMultiScatteringSteps; ++i) {
      vec3 p = x + v * ((float(i) + 0.5f) * dt);
      float rp = length(p);
      float h = rp - gMedium.bottom;
      vec3 sR = gMedium.rayleighScattering * atmoRayleighDensity(h);
      vec3 sM = (1.0f - gMedium.mieTrunc) * gMedium.mieScattering * atmoMieDensity(h);
      vec3 sigmaS = sR + sM;
      vec3 ext = atmoExtinctionScaled(h);
      vec3 Tseg = exp(-ext * dt);
      // The energy-conserving step (Hillaire 2015): integrate exp(-ext t) S over the segment.
      vec3 w = segmentWeight(ext, dt);
      vec3 S = (sR * rayleighPhase(nu) + sM * mieScaledPhase(nu)) * sunTransmittanceScaled(rp, dot(p, s) / rp);
      L += T * S * w;
      F += T * sigmaS * w;
      T *= Tseg;
    }
    if (ground) {
      // The lit ground: Lambertian with the world's albedo, seen through T.
      vec3 g = x + v * tMax;
      float rg = length(g);
      float mu = max(dot(g, s) / rg, 0.0f);
      L += T * sunTransmittanceScaled(rg, dot(g, s) / rg) * mu * gMedium.groundAlbedo / kAtmoPi;
    }
    // Each direction carries 4 pi / 64 of solid angle; the isotropic phase of the last bounce
    // weights it by 1 / (4 pi): together 1 / 64.
    L2 += L * (1.0f / float(kMultiScatteringDirs));
    fms += F * (1.0f / float(kMultiScatteringDirs));
  }
  transfer = fms;
  return L2;
}
vec3 integrateMultiScattering(float r, float muS) {
  vec3 fms;
  vec3 L2 = integrateSecondOrder(r, muS, fms);
  return L2 / max(vec3(1.0f) - fms, vec3(1e-6f));
}

// The diffuse light scattered at p (radius rp, sun cosine muS) towards a viewer looking along v,
// with the scattering coefficients sR (Rayleigh) and sM (the scaled medium's Mie, (1 - f) sigma_M)
// there: the field (kFieldLayers SH coefficients in the frame with z up and x towards the sun's
// azimuth) convolved with each phase function, which on SH is a product (Funk-Hecke: band l times
// k_l). Rayleigh's is exact (its series ends at l = 2); Mie's is the scaled phase's, whose series
// ends at l = 4 like the field.
vec3 diffuseInscatter(vec3 p, float rp, float muS, vec3 v, vec3 s, vec3 sR, vec3 sM) {
  vec3 up = p / rp;
  vec3 sx = s - up * muS;
  float len = length(sx);
  // The sun at the zenith or nadir: the field is symmetric about up, any x will do.
  vec3 other = abs(up.x) < 0.9f ? vec3(1.0f, 0.0f, 0.0f) : vec3(0.0f, 1.0f, 0.0f);
  vec3 ex = len > 1e-4f ? sx / len : normalize(other - up * dot(other, up));
  float vz = dot(v, up), vx = dot(v, ex);
  float vy2 = max(1.0f - vx * vx - vz * vz, 0.0f);
  float Y[kFieldLayers];
  shField(vx, vy2, vz, Y);
  vec3 b0 = multiScatteringLut(rp, muS, 0) * Y[0];
  vec3 b1 = multiScatteringLut(rp, muS, 1) * Y[1] + multiScatteringLut(rp, muS, 2) * Y[2];
  vec3 b2 = multiScatteringLut(rp, muS, 3) * Y[3] + multiScatteringLut(rp, muS, 4) * Y[4] +
            multiScatteringLut(rp, muS, 5) * Y[5];
  vec3 b3 = vec3(0.0f), b4 = vec3(0.0f);
  // Bands 3 and 4 reach the view through Mie's moments alone; a world whose medium does not need
  // them leaves their 9 reads out (AtmosphereDesc::diffuseOrder).
  if (kAtmoFieldBands > 2) {
    for (int l = 6; l < 10; ++l) b3 += multiScatteringLut(rp, muS, l) * Y[l];
    for (int l = 10; l < 15; ++l) b4 += multiScatteringLut(rp, muS, l) * Y[l];
  }
  vec3 jR = max(b0 + 0.1f * b2, vec3(0.0f));
  vec4 k = gMedium.mieScaled;
  vec3 jM = max(b0 + k.x * b1 + k.y * b2 + k.z * b3 + k.w * b4, vec3(0.0f));
  return sR * jR + sM * jM;
}
// The sky's irradiance on the ground sphere from the field (the clamped cosine on SH: pi, 2 pi / 3,
// pi / 4, 0 and -pi / 24 for l = 0 .. 4, at n = up: only the m = 0 functions, Y_l0(up)).
vec3 fieldGroundIrradiance(float r, float muS) {
  return max(kAtmoPi * 0.282095f * multiScatteringLut(r, muS, 0) +
                 (2.0f * kAtmoPi / 3.0f) * 0.488603f * multiScatteringLut(r, muS, 1) +
                 (kAtmoPi / 4.0f) * 0.630784f * multiScatteringLut(r, muS, 3) -
                 (kAtmoPi / 24.0f) * 0.846288f * multiScatteringLut(r, muS, 10),
             vec3(0.0f));
}

// One sample of a ray at distance t standing for a segment dt long, added to L in the
// energy-conserving form, then the transmittances carried across the segment: T (the real
// medium's) and Ts (the delta-M scaled medium's). A view ray (field = false): the single
// scattering with the real phases phR, phM, and the diffuse field's light (the scaled medium's),
// both through Ts. A ray of the field's own integration (field = true): all of it in the scaled
// medium (the sun through T', Mie with the scaled phase phM, here mieScaledPhase), through Ts.
void scatterSample(vec3 x, vec3 v, float t, float dt, vec3 s, float phR, float phM, bool field,
                   ATMO_INOUT(vec3) L, ATMO_INOUT(vec3) T, ATMO_INOUT(vec3) Ts) {
    vec3 p = x + v * t;
    float rp = length(p);
    float h = rp - gMedium.bottom;
    float muS = dot(p, s) / rp;
    vec3 sR = gMedium.rayleighScattering * atmoRayleighDensity(h);
    vec3 sM = gMedium.mieScattering * atmoMieDensity(h);
    vec3 sMs = (1.0f - gMedium.mieTrunc) * sM;
    vec3 ext = atmoExtinction(h);
    vec3 extS = ext - gMedium.mieTrunc * sM;
    vec3 D = diffuseInscatter(p, rp, muS, v, s, sR, sMs);
    if (field) {
      L += Ts * (sunTransmittanceScaled(rp, muS) * (sR * phR + sMs * phM) + D) * segmentWeight(extS, dt);
    } else if (kAtmoTmsSingle) {
      // The TMS correction (Nakajima and Tanaka 1988): the single scattering with the exact phase
      // (sigma p = sigma' p / (1 - f)) but the scaled medium's attenuation, so that the paths
      // through the forward peak that the scaled medium counts as unscattered stay in.
      L += Ts * (sunTransmittanceScaled(rp, muS) * (sR * phR + sM * phM) + D) * segmentWeight(extS, dt);
    } else {
      // The single scattering of the real medium alone (the CPU twin's tests: multiple = false).
      L += T * (sunTransmittance(rp, muS) * (sR * phR + sM * phM)) * segmentWeight(ext, dt) +
           Ts * D * segmentWeight(extS, dt);
    }
    T *= exp(-ext * dt);
    Ts *= exp(-extS * dt);
}

// The light scattered towards x along the view ray x + t v, t in [0, tMax] (all in the atmosphere
// frame), per unit sun illuminance, with the sun in direction s; the ray's transmittance comes
// back in `transmittance`. Midpoint samples crowd towards the ray's lowest point tc (where the
// air is densest): the part before it gets samples * tc / tMax of them at t = tc (1 - (1 - u)^2),
// the part after the rest at t = tc + (tMax - tc) u^2; docs/atmosphere.md gives the measured error.
// field: a ray of the diffuse field's integration, all in the delta-M scaled medium (scatterSample);
// its transmittance is then the scaled medium's.
vec3 integrateScattering(vec3 x, vec3 v, float tMax, vec3 s, int samples, bool field,
                         ATMO_OUT(vec3) transmittance) {
  float nu = dot(v, s);
  float phR = rayleighPhase(nu), phM = field ? mieScaledPhase(nu) : miePhase(gMedium.mieG, nu);
  vec3 T = vec3(1.0f), Ts = vec3(1.0f), L = vec3(0.0f);
  float tc = clamp(-dot(x, v), 0.0f, tMax);
  int nA = tMax > 0.0f ? int(float(samples) * tc / tMax + 0.5f) : 0;
  float tPrev = 0.0f;
  for (int i = 0; i < samples; ++i) {
    bool before = i < nA;
    float n = before ? float(nA) : float(samples - nA);
    float k = before ? float(i) : float(i - nA);
    float ub = (k + 1.0f) / n, um = (k + 0.5f) / n;
    float t1 = before ? tc * mix(ub, 1.0f - (1.0f - ub) * (1.0f - ub), 0.5f) : tc + (tMax - tc) * ub * ub;
    float t = before ? tc * mix(um, 1.0f - (1.0f - um) * (1.0f - um), 0.5f) : tc + (tMax - tc) * um * um;
    float dt = t1 - tPrev;
    tPrev = t1;
    scatterSample(x, v, t, dt, s, phR, phM, field, L, T, Ts);
  }
  transmittance = field ? Ts : T;
  return L;
}

// One texel of the diffuse field: from a point at radius r with the sun at cosine muS, the light
// arriving from every direction (integrateScattering along the ray, on the field so far, plus the
// Lambertian ground lit by the sun and by the field's sky), projected on the kFieldLayers SH
// functions. The
// rings crowd towards the horizon from both sides (mu = mu_h + (1 - mu_h) u^2 above it, mu_h -
// (1 + mu_h) u^2 below), where the light changes fastest.
void integrateField(float r, float muS, ATMO_OUT_ARRAY(vec3, c, kFieldLayers)) {
  vec3 x = vec3(0.0f, 0.0f, r);
  vec3 s = vec3(sqrt(max(1.0f - muS * muS, 0.0f)), 0.0f, muS);
  float q = gMedium.bottom / r;
  float muH = -sqrt(max(1.0f - q * q, 0.0f));
  for (int l = 0; l < kFieldLayers; ++l) c[l] = vec3(0.0f);
  for (int k = 0; k < kFieldSkyRings + kFieldGroundRings; ++k) {
    bool sky = k < kFieldSkyRings;
    float n = sky ? float(kFieldSkyRings) : float(kFieldGroundRings);
    float u = (float(sky ? k : k - kFieldSkyRings) + 0.5f) / n;
    float span = sky ? 1.0f - muH : 1.0f + muH;
    float ct = sky ? muH + span * u * u : muH - span * u * u;
    float dmu = span * 2.0f * u / n;
    float st = sqrt(max(1.0f - ct * ct, 0.0f));
    bool ground = rayHitsGround(r, ct);
    float tMax = ground ? distanceToBottom(r, ct) : distanceToTop(r, ct);
    for (int a = 0; a < kFieldAzimuths; ++a) {
      float ph = kAtmoPi * (float(a) + 0.5f) / float(kFieldAzimuths);
      vec3 v = vec3(st * cos(ph), st * sin(ph), ct);
      vec3 T;
      vec3 L = integrateScattering(x, v, tMax, s, kFieldSamples, true, T);
      if (ground) {
        vec3 g = x + v * tMax;
        float rg = length(g);
        float mu = dot(g, s) / rg;
        L += T * (gMedium.groundAlbedo / kAtmoPi) *
             (max(mu, 0.0f) * sunTransmittanceScaled(rg, mu) + fieldGroundIrradiance(rg, mu));
      }
      // Solid angle: dmu times pi / kFieldAzimuths, twice (the mirrored half, y -> -y).
      float dw = dmu * 2.0f * kAtmoPi / float(kFieldAzimuths);
      float Y[kFieldLayers];
      shField(v.x, v.y * v.y, v.z, Y);
      for (int l = 0; l < kFieldLayers; ++l) c[l] += L * (Y[l] * dw);
    }
  }
}

// The sky's irradiance on a horizontal surface at radius r with the sun at cosine muS, per unit
// sun illuminance (the sun itself excluded): the hemisphere in 8 rings (uniform in cos) of 8
// directions, each sky luminance integrated with kIrradianceSamples samples.
ATMO_CONST int kIrradianceW = 64;   // mu_s
ATMO_CONST int kIrradianceH = 16;   // altitude
ATMO_CONST int kIrradianceSamples = 16;
vec3 integrateSkyIrradiance(float r, float muS) {
  vec3 x = vec3(0.0f, 0.0f, r);
  vec3 s = vec3(sqrt(max(1.0f - muS * muS, 0.0f)), 0.0f, muS);
  vec3 E = vec3(0.0f);
  for (int k = 0; k < 64; ++k) {
    float ct = (float(k / 8) + 0.5f) / 8.0f;
    float ph = 2.0f * kAtmoPi * (float(k % 8) + 0.5f) / 8.0f;
    float st = sqrt(max(1.0f - ct * ct, 0.0f));
    vec3 v = vec3(st * cos(ph), st * sin(ph), ct);
    vec3 T;
    vec3 L = integrateScattering(x, v, distanceToTop(r, ct), s, kIrradianceSamples, false, T);
    // cos(theta) dOmega with dOmega = 2 pi / 64 (the upper hemisphere in 64 equal parts).
    E += L * (ct * 2.0f * kAtmoPi / 64.0f);
  }
  return E;
}
vec2 irradianceUv(float r, float muS) {
  float x = clamp(0.5f + 0.5f * muS, 0.0f, 1.0f);
  float y = clamp((r - gMedium.bottom) / (gMedium.top - gMedium.bottom), 0.0f, 1.0f);
  return vec2(atmoTexelCoord(x, kIrradianceW), atmoTexelCoord(y, kIrradianceH));
}

// The end of view slice k of a ray tMax long.
float sliceEnd(int k, float tMax) {
  float u = float(k + 1) / float(kViewSlices);
  return tMax * u * u;
}
// Adds the ray's segment [tA, tB] to the light scattered towards x (L) and the transmittances
// (T, and Ts of the scaled medium) so far, with n midpoint samples; phR and phM the phase
// functions at this ray's angle.
void scatterSegment(vec3 x, vec3 v, float tA, float tB, vec3 s, float phR, float phM, int n,
                    ATMO_INOUT(vec3) L, ATMO_INOUT(vec3) T, ATMO_INOUT(vec3) Ts) {
  float dt = (tB - tA) / float(n);
  for (int i = 0; i < n; ++i) scatterSample(x, v, tA + (float(i) + 0.5f) * dt, dt, s, phR, phM, false, L, T, Ts);
}
// The whole ray as the view volume integrates it: the value at the end of its last slice.
vec3 integrateViewRay(vec3 x, vec3 v, float tMax, vec3 s, ATMO_OUT(vec3) transmittance) {
  float nu = dot(v, s);
  float phR = rayleighPhase(nu), phM = miePhase(gMedium.mieG, nu);
  vec3 L = vec3(0.0f), T = vec3(1.0f), Ts = vec3(1.0f);
  float tA = 0.0f;
  for (int k = 0; k < kViewSlices; ++k) {
    float tB = sliceEnd(k, tMax);
    scatterSegment(x, v, tA, tB, s, phR, phM, kSliceSamples, L, T, Ts);
    tA = tB;
  }
  transmittance = T;
  return L;
}
// The part of the ray x + t v (|x| may be anywhere, inside or far outside) that lies in the
// atmosphere: [t0, t1], false when it misses. The near root in the form that does not cancel.
bool atmosphereSegment(vec3 x, vec3 v, ATMO_OUT(float) t0, ATMO_OUT(float) t1) {
  float b = dot(x, v);
  float c = dot(x, x) - gMedium.top * gMedium.top;
  // b^2 - c as R^2 - |x - b v|^2: no cancellation for a viewer far outside (1e10 m).
  vec3 q = x - v * b;
  float disc = gMedium.top * gMedium.top - dot(q, q);
  t0 = 0.0f;
  t1 = 0.0f;
  if (disc < 0.0f) return false;
  float sq = sqrt(disc);
  t1 = -b + sq;
  if (t1 <= 0.0f) return false;
  t0 = c > 0.0f ? c / (-b + sq) : 0.0f;
  return true;
}
// The ray's part in the atmosphere up to the ground sphere: [t0, t1]; false when it misses.
// `ground`: whether the ground sphere ends it (the view volume and its pixels compare this).
bool viewSegment(vec3 x, vec3 v, ATMO_OUT(float) t0, ATMO_OUT(float) t1, ATMO_OUT(bool) ground) {
  ground = false;
  if (!atmosphereSegment(x, v, t0, t1)) return false;
  // Up to the ground sphere where the ray meets it (from above it: a viewer below it, in a deep
  // valley, ignores it).
  float b = dot(x, v);
  float c = dot(x, x) - gMedium.bottom * gMedium.bottom;
  vec3 q = x - v * b;
  float disc = gMedium.bottom * gMedium.bottom - dot(q, q);
  if (c > 0.0f && b < 0.0f && disc >= 0.0f) {
    float tg = c / (-b + sqrt(disc));
    ground = tg < t1;
    t1 = min(t1, tg);
  }
  return t1 > t0;
}
bool viewSegment(vec3 x, vec3 v, ATMO_OUT(float) t0, ATMO_OUT(float) t1) {
  bool ground;
  return viewSegment(x, v, t0, t1, ground);
}

#endif
