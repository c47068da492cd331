// The atmosphere presets (sources in docs/worlds.md, "Atmosphere").
#include "regolith/terrain/look.hpp"

namespace regolith::terrain {

std::optional<AtmosphereDesc> atmospherePreset(const std::string& name) {
  AtmosphereDesc d;
  d.preset = name;
  if (name == "earth") {
    // Bruneton 2017 and Hillaire 2020 (their shared Earth parameters): Rayleigh for air at
    // 680/550/440 nm, scale height 8 km; Mie for a continental aerosol, scattering 3.996e-6,
    // absorption 0.444e-6, scale height 1.2 km, g = 0.8; ozone (Penndorf cross-sections at a
    // mean column of 300 Dobson units) in a tent 25 +- 15 km.
    d.thicknessMeters = 100e3;
    d.rayleighScattering = {5.802e-6, 13.558e-6, 33.100e-6};
    d.rayleighScaleHeight = 8e3;
    d.mieScattering = glm::dvec3(3.996e-6);
    d.mieAbsorption = glm::dvec3(0.444e-6);
    d.mieScaleHeight = 1.2e3;
    d.mieG = 0.8;
    d.ozoneAbsorption = {0.650e-6, 1.881e-6, 0.085e-6};
    d.ozoneCentreMeters = 25e3;
    d.ozoneHalfWidthMeters = 15e3;
    d.groundAlbedo = glm::dvec3(0.3);
    // Its aerosols scatter a tenth of what the air does: reading the field's bands 3 and 4 moves
    // the Monte Carlo comparison by 0.4 % at most (docs/atmosphere.md), for 9 more LUT reads.
    d.diffuseOrder = 2;
    return d;
  }
  if (name == "mars") {
    // CO2 Rayleigh scaled from air by number density (610 Pa, 210 K: 8.3e-3 of the Earth's) and
    // cross-section (2.4x air), scale height 11.1 km; dust of visible optical depth 0.3 (a clear
    // season) mixed to the same scale height (so 2.7e-5 1/m extinction at the ground),
    // single-scattering albedo 0.97 / 0.93 / 0.77 at 680 / 550 / 440 nm and asymmetry g = 0.65
    // (Pathfinder and MARCI/CRISM retrievals); no ozone to speak of.
    d.thicknessMeters = 100e3;
    d.rayleighScattering = {0.116e-6, 0.271e-6, 0.662e-6};
    d.rayleighScaleHeight = 11.1e3;
    d.mieScattering = {2.62e-5, 2.51e-5, 2.08e-5};
    d.mieAbsorption = {0.081e-5, 0.189e-5, 0.621e-5};
    d.mieScaleHeight = 11.1e3;
    d.mieG = 0.65;
    d.ozoneAbsorption = glm::dvec3(0);
    d.ozoneHalfWidthMeters = 0;
    d.groundAlbedo = {0.32, 0.20, 0.12};
    return d;
  }
  return std::nullopt;
}

std::vector<std::string> atmospherePresetNames() { return {"earth", "mars"}; }

}  // namespace regolith::terrain
