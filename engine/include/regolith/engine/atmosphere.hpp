#pragma once
// The atmosphere on the CPU: the model the renderer shades with (shaders/atmosphere.h, compiled
// here as C++), on LUTs built by the same code the GPU's compute passes run. For tests (it is
// what the GPU must reproduce, and what is held against a brute-force integral) and for users who
// want sky values without a GPU. docs/atmosphere.md derives the model.
#include <memory>
#include <vector>

#include <glm/vec3.hpp>
#include <glm/vec4.hpp>

#include "regolith/terrain/look.hpp"

namespace regolith::engine {

struct AtmosphereLutSizes {
  int transmittanceW, transmittanceH, multiScattering, irradianceW, irradianceH;
  int multiScatteringLayers;  // the diffuse field's SH coefficients, one layer each
  int fieldIterations;        // its iterations from the isotropic start
  int viewSamples;     // samples along a ray in scattering()
  int viewSlices;      // the renderer's view volume: slices per column
  int viewColumnPixels;  // and the column's width and height in pixels
};
AtmosphereLutSizes atmosphereLutSizes();

class Atmosphere {
 public:
  // bottomRadius: the ground's radius (m) in the atmosphere frame (the body's reference radius).
  Atmosphere(const terrain::AtmosphereDesc& desc, double bottomRadius);
  ~Atmosphere();
  Atmosphere(const Atmosphere&) = delete;
  Atmosphere& operator=(const Atmosphere&) = delete;

  double bottomRadius() const;
  double topRadius() const;
  // The LUTs as the GPU builds them: rows of RGBA floats (A = 1), x fastest.
  const std::vector<glm::vec4>& transmittanceTable() const;
  // The diffuse field: kFieldLayers layers of multiScattering^2 texels, one per SH coefficient.
  const std::vector<glm::vec4>& multiScatteringTable() const;
  const std::vector<glm::vec4>& irradianceTable() const;

  // The transmittance from radius r with view cosine mu to the top, from the LUT (bilinear).
  glm::vec3 transmittance(double r, double mu) const;
  // The same computed directly (the LUT texel's integral at any (r, mu)).
  glm::vec3 transmittanceDirect(double r, double mu) const;
  // The light scattered towards x (atmosphere frame, metres from the centre) along the ray
  // x + t v, t in [0, tMax], per unit sun illuminance, the sun in direction s (unit); the ray's
  // transmittance in *T when given. With samples = viewSamples, what the renderer computes for
  // the pixels of the horizon and limb band. Single scattering only when multiple is false. Not for
  // concurrent calls on one object.
  glm::vec3 scattering(const glm::dvec3& x, const glm::dvec3& v, double tMax, const glm::dvec3& s,
                       int samples, glm::vec3* T = nullptr, bool multiple = true) const;
  // The same light as the renderer's view volume integrates it (kViewSlices slices of
  // kSliceSamples samples, shaders/atmosphere.h): the value at its last slice.
  glm::vec3 viewRay(const glm::dvec3& x, const glm::dvec3& v, double tMax, const glm::dvec3& s,
                    glm::vec3* T = nullptr, bool multiple = true) const;
  // The part of the ray inside the atmosphere and above the ground sphere (what a view ray of
  // the renderer integrates when it meets no terrain); false when there is none.
  bool viewSegment(const glm::dvec3& x, const glm::dvec3& v, double& t0, double& t1) const;
  // The sky's irradiance on a horizontal surface at radius r, sun at cosine muS, from the LUT.
  glm::vec3 skyIrradiance(double r, double muS) const;

 private:
  struct Model;
  std::unique_ptr<Model> m_;
};

}  // namespace regolith::engine
