#pragma once
// How a world looks (docs/worlds.md, [atmosphere], [[materials]], [water], [render]): the
// atmosphere's gases and aerosols, the surface materials chosen by rules on height, slope and
// latitude, the water, and the light. Data only: the renderer (regolith::engine) shades with it,
// the queries never read it. A world without an [atmosphere] table has none, and its renderer
// compiles no atmosphere code.
#include <cstddef>
#include <optional>
#include <string>
#include <vector>

#include <glm/vec3.hpp>

namespace regolith::terrain {

// A planetary atmosphere in the model of docs/atmosphere.md (Rayleigh + Mie + an ozone tent),
// coefficients at the ground in 1/m for the RGB primaries 680, 550 and 440 nm.
struct AtmosphereDesc {
  std::string preset;                       // "earth", "mars" or "" (every value given)
  double thicknessMeters = 100e3;           // top of the atmosphere above the reference radius
  glm::dvec3 rayleighScattering{0};         // 1/m
  double rayleighScaleHeight = 8e3;         // m
  glm::dvec3 mieScattering{0};              // 1/m
  glm::dvec3 mieAbsorption{0};              // 1/m
  double mieScaleHeight = 1.2e3;            // m
  double mieG = 0.8;                        // Cornette-Shanks asymmetry, in (-1, 1)
  glm::dvec3 ozoneAbsorption{0};            // 1/m at the peak
  double ozoneCentreMeters = 25e3;          // altitude of the peak
  double ozoneHalfWidthMeters = 15e3;       // 0: no ozone
  glm::dvec3 groundAlbedo{0.3};             // the ground's mean albedo, for multiple scattering
  // The diffuse field's SH bands that view rays read, 2 or 4 (the field always holds 4): 2 leaves
  // out bands whose light a medium with little forward-peaked scattering does not need (the
  // Earth preset: docs/atmosphere.md), for 6 LUT reads per air sample instead of 15.
  int diffuseOrder = 4;
};
// The literature presets (values and sources in docs/worlds.md); nullopt for an unknown name.
std::optional<AtmosphereDesc> atmospherePreset(const std::string& name);
std::vector<std::string> atmospherePresetNames();

// A surface material and the rule that places it. Rules are applied in order, each laid over the
// result so far with its weight: the product of soft bands in height above the sea (or the
// reference surface when there is none), slope and |latitude|. A band [lo, hi] with `fade` is
// smoothstep(lo - fade, lo + fade, x) * (1 - smoothstep(hi - fade, hi + fade, x)); the renderer
// widens the height fade by the height change across the pixel, so boundaries do not alias.
struct MaterialRule {
  std::string name;
  glm::dvec3 albedo{0.3};               // linear RGB
  double roughness = 0.8;               // GGX alpha = roughness^2, in [0.02, 1]
  double heightLo = -1e30, heightHi = 1e30, heightFade = 50;  // m
  double slopeLo = 0, slopeHi = 90, slopeFade = 4;            // degrees
  double latitudeLo = 0, latitudeHi = 90, latitudeFade = 2;   // degrees of |latitude|
  // The height the rule sees is raised by latitudeLift * |sin(latitude)| (a snow line that falls
  // towards the poles) and by noise * n, n a band-limited noise in [-1, 1] of wavelength
  // noiseWavelength (m).
  double latitudeLift = 0, noise = 0, noiseWavelength = 2000;
};

struct WaterDesc {
  glm::dvec3 shallow{0.03, 0.16, 0.17};  // albedo of shallow water (linear RGB)
  glm::dvec3 deep{0.005, 0.025, 0.06};   // and of deep water
  double depthScale = 60;                // m: depth at which deep takes over (1 - e^-depth/scale)
  double roughness = 0.25;               // sun glint lobe (GGX alpha = roughness^2)
  double shoreWidth = 3;                 // m of depth over which the shore blends into land
};

inline constexpr std::size_t kMaxMaterials = 8;  // rules per world (the shader's fixed table)

struct LookDesc {
  std::optional<AtmosphereDesc> atmosphere;
  std::vector<MaterialRule> materials;   // empty: one grey material
  WaterDesc water;
  double sunIlluminanceLux = 120000;     // at the top of the atmosphere (or the ground)
  double exposureEv100 = 15;             // camera exposure (EV at ISO 100; 15: sunny 16)
};

}  // namespace regolith::terrain
