// The CPU twin of the atmosphere: shaders/atmosphere.h compiled as member functions of Model, on
// LUTs built texel for texel as atmosphere_lut.comp builds them, sampled as the GPU's linear
// filter samples them (texel centres, clamp to edge).
#include "regolith/engine/atmosphere.hpp"

#include <algorithm>
#include <cmath>
#include <type_traits>

#include <glm/common.hpp>
#include <glm/exponential.hpp>
#include <glm/geometric.hpp>
#include <glm/trigonometric.hpp>
#include <glm/vec2.hpp>

namespace regolith::engine {

namespace shaderside {
using glm::abs;
using glm::clamp;
using glm::cos;
using glm::dot;
using glm::exp;
using glm::length;
using glm::max;
using glm::min;
using glm::mix;
using glm::step;
using glm::sin;
using glm::sqrt;
using glm::vec2;
using glm::vec3;
using glm::vec4;
using glm::pow;

struct Model {
  std::vector<vec4> trans, ms, irr;
  bool withMultiple = true;
  int kAtmoFieldBands = 4;     // the field's bands that view queries read (the LUTs are built from all 4)
  bool kAtmoTmsSingle = true;  // false while scattering() or viewRay() takes the single scattering alone

  static vec4 sample4(const std::vector<vec4>& t, int W, int H, vec2 uv, int layer = 0) {
    const float x = uv.x * float(W) - 0.5f, y = uv.y * float(H) - 0.5f;
    const float fx = std::floor(x), fy = std::floor(y);
    const float ax = x - fx, ay = y - fy;
    auto at = [&](int i, int j) {
      i = std::clamp(i, 0, W - 1);
      j = std::clamp(j, 0, H - 1);
      return t[(std::size_t(layer) * std::size_t(H) + std::size_t(j)) * std::size_t(W) + std::size_t(i)];
    };
    const int i = int(fx), j = int(fy);
    return (at(i, j) * (1 - ax) + at(i + 1, j) * ax) * (1 - ay) + (at(i, j + 1) * (1 - ax) + at(i + 1, j + 1) * ax) * ay;
  }
  static vec3 sample(const std::vector<vec4>& t, int W, int H, vec2 uv, int layer = 0) {
    return vec3(sample4(t, W, H, uv, layer));
  }
  vec4 transmittanceLut(float r, float mu) { return sample4(trans, kTransmittanceW, kTransmittanceH, transmittanceUv(r, mu)); }
  vec3 multiScatteringLut(float r, float muS, int layer) {
    if (!withMultiple) return vec3(0.0f);
    return sample(ms, kMultiScatteringSize, kMultiScatteringSize, multiScatteringUv(r, muS), layer);
  }

#include "atmosphere.h"

  Medium gMedium;
};
}  // namespace shaderside

struct Atmosphere::Model : shaderside::Model {};

AtmosphereLutSizes atmosphereLutSizes() {
  using M = shaderside::Model;
  return {M::kTransmittanceW, M::kTransmittanceH, M::kMultiScatteringSize, M::kIrradianceW, M::kIrradianceH,
          M::kFieldLayers, M::kFieldIterations, M::kViewSamples, M::kViewSlices, M::kViewColumnPixels};
}

Atmosphere::Atmosphere(const terrain::AtmosphereDesc& d, double bottom) : m_(std::make_unique<Model>()) {
  using glm::vec3;
  auto& g = m_->gMedium;
  g.bottom = float(bottom);
  g.top = float(bottom + d.thicknessMeters);
  g.rayleighScattering = vec3(d.rayleighScattering);
  g.rayleighHeight = float(d.rayleighScaleHeight);
  g.mieScattering = vec3(d.mieScattering);
  g.mieHeight = float(d.mieScaleHeight);
  g.mieExtinction = vec3(d.mieScattering + d.mieAbsorption);
  g.mieG = float(d.mieG);
  g.ozoneAbsorption = vec3(d.ozoneAbsorption);
  g.ozoneCentre = float(d.ozoneCentreMeters);
  g.ozoneHalfWidth = float(d.ozoneHalfWidthMeters);
  g.groundAlbedo = vec3(d.groundAlbedo);
  Model& m = *m_;
  g.mieScaled = m.mieScaledMoments(g.mieG);
  g.mieTrunc = m.mieTruncation(g.mieG);
  // As atmosphere_lut.comp: each texel from its centre's coordinates.
  auto build = [&](int W, int H, std::vector<glm::vec4>& out, auto&& texel) {
    out.resize(std::size_t(W) * std::size_t(H));
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        const glm::vec2 uv((float(x) + 0.5f) / float(W), (float(y) + 0.5f) / float(H));
        const auto v = texel(uv, W, H);
        if constexpr (std::is_same_v<std::decay_t<decltype(v)>, glm::vec4>)
          out[std::size_t(y) * std::size_t(W) + std::size_t(x)] = v;
        else
          out[std::size_t(y) * std::size_t(W) + std::size_t(x)] = glm::vec4(v, 1.0f);
      }
  };
  build(Model::kTransmittanceW, Model::kTransmittanceH, m.trans, [&](glm::vec2 uv, int, int) {
    const glm::vec2 rmu = m.transmittanceRMu(uv);
    return m.integrateTransmittance(rmu.x, rmu.y);
  });
  auto rMuS = [&](glm::vec2 uv, int W, int H) {
    const float muS = 2.0f * m.atmoUnitFromTexel(uv.x, W) - 1.0f;
    const float r = g.bottom + m.atmoUnitFromTexel(uv.y, H) * (g.top - g.bottom);
    return glm::vec2(r, muS);
  };
  // The diffuse field: Hillaire's Psi_ms as its isotropic start (c0 = Psi / Y00), then
  // kFieldIterations iterations, each reading the one before (the GPU ping-pongs two images).
  constexpr int S = Model::kMultiScatteringSize;
  constexpr std::size_t layer = std::size_t(S) * S;
  m.ms.assign(layer * Model::kFieldLayers, glm::vec4(0.0f, 0.0f, 0.0f, 1.0f));
  for (int y = 0; y < S; ++y)
    for (int x = 0; x < S; ++x) {
      const glm::vec2 p = rMuS(glm::vec2((float(x) + 0.5f) / float(S), (float(y) + 0.5f) / float(S)), S, S);
      m.ms[std::size_t(y) * S + std::size_t(x)] = glm::vec4(m.integrateMultiScattering(p.x, p.y) / 0.282095f, 1.0f);
    }
  for (int it = 0; it < Model::kFieldIterations; ++it) {
    std::vector<glm::vec4> next(m.ms.size());
    for (int y = 0; y < S; ++y)
      for (int x = 0; x < S; ++x) {
        const glm::vec2 p = rMuS(glm::vec2((float(x) + 0.5f) / float(S), (float(y) + 0.5f) / float(S)), S, S);
        vec3 c[Model::kFieldLayers];
        m.integrateField(p.x, p.y, c);
        for (int l = 0; l < Model::kFieldLayers; ++l) next[layer * std::size_t(l) + std::size_t(y) * S + std::size_t(x)] = glm::vec4(c[l], 1.0f);
      }
    m.ms = std::move(next);
  }
  build(Model::kIrradianceW, Model::kIrradianceH, m.irr, [&](glm::vec2 uv, int W, int H) {
    const glm::vec2 p = rMuS(uv, W, H);
    return m.integrateSkyIrradiance(p.x, p.y);
  });
  m.kAtmoFieldBands = d.diffuseOrder;
}

Atmosphere::~Atmosphere() = default;

double Atmosphere::bottomRadius() const { return m_->gMedium.bottom; }
double Atmosphere::topRadius() const { return m_->gMedium.top; }
const std::vector<glm::vec4>& Atmosphere::transmittanceTable() const { return m_->trans; }
const std::vector<glm::vec4>& Atmosphere::multiScatteringTable() const { return m_->ms; }
const std::vector<glm::vec4>& Atmosphere::irradianceTable() const { return m_->irr; }

glm::vec3 Atmosphere::transmittance(double r, double mu) const { return glm::vec3(m_->transmittanceLut(float(r), float(mu))); }
glm::vec3 Atmosphere::transmittanceDirect(double r, double mu) const {
  return glm::vec3(m_->integrateTransmittance(float(r), float(mu)));
}

glm::vec3 Atmosphere::scattering(const glm::dvec3& x, const glm::dvec3& v, double tMax, const glm::dvec3& s,
                                 int samples, glm::vec3* T, bool multiple) const {
  m_->withMultiple = multiple;
  m_->kAtmoTmsSingle = multiple;
  glm::vec3 t;
  const glm::vec3 L = m_->integrateScattering(glm::vec3(x), glm::vec3(v), float(tMax), glm::vec3(s), samples, false, t);
  m_->withMultiple = true;
  m_->kAtmoTmsSingle = true;
  if (T) *T = t;
  return L;
}

glm::vec3 Atmosphere::viewRay(const glm::dvec3& x, const glm::dvec3& v, double tMax, const glm::dvec3& s,
                              glm::vec3* T, bool multiple) const {
  m_->withMultiple = multiple;
  m_->kAtmoTmsSingle = multiple;
  glm::vec3 t;
  const glm::vec3 L = m_->integrateViewRay(glm::vec3(x), glm::vec3(v), float(tMax), glm::vec3(s), t);
  m_->withMultiple = true;
  m_->kAtmoTmsSingle = true;
  if (T) *T = t;
  return L;
}

bool Atmosphere::viewSegment(const glm::dvec3& x, const glm::dvec3& v, double& t0, double& t1) const {
  float a = 0, b = 0;
  const bool hit = m_->viewSegment(glm::vec3(x), glm::vec3(v), a, b);
  t0 = a;
  t1 = b;
  return hit;
}

glm::vec3 Atmosphere::skyIrradiance(double r, double muS) const {
  return Model::sample(m_->irr, Model::kIrradianceW, Model::kIrradianceH, m_->irradianceUv(float(r), float(muS)));
}

}  // namespace regolith::engine
