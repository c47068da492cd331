#pragma once
// The GPU tier's shared Vulkan context (one per test binary), with a private XDG_RUNTIME_DIR
// when the environment has none (the validation layer and WSI want one).
#include <cstdlib>
#include <filesystem>
#include <memory>
#include <string>

#include <cmath>
#include <numbers>

#include <glm/geometric.hpp>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/body.hpp"

inline const regolith::engine::Context& ctx() {
  static std::unique_ptr<regolith::engine::Context> c = [] {
    if (!std::getenv("XDG_RUNTIME_DIR")) {
      static std::string dir = "/tmp/regolith-gpu-test-xdg";
      std::filesystem::create_directories(dir);
      std::filesystem::permissions(dir, std::filesystem::perms::owner_all);
      setenv("XDG_RUNTIME_DIR", dir.c_str(), 1);
    }
    return std::make_unique<regolith::engine::Context>();
  }();
  return *c;
}

using regolith::engine::pixelRay;  // the shader's ray through pixel (x, y)

// Pixels whose ray meets the body's minimum-radius sphere must show terrain (or sea): the
// surface lies outside that sphere, so such a ray hits it first. Sky there is a hole.
inline int holes(const regolith::terrain::Body& b, const regolith::engine::Camera& c, const regolith::engine::RenderImage& img) {
  const double r0 = b.minRadius();
  int n = 0;
  for (int y = 0; y < img.height; ++y)
    for (int x = 0; x < img.width; ++x) {
      const glm::dvec3 d = pixelRay(c, img.width, img.height, x, y);
      const double bq = glm::dot(c.position, d), cq = glm::dot(c.position, c.position) - r0 * r0;
      const double disc = bq * bq - cq;
      // Rays tangent to within 1e-6 of the sphere are left out (float ray directions).
      if (disc <= 1e-6 * r0 * r0 || -bq - std::sqrt(disc) <= 0) continue;
      if (img.aux[std::size_t(y) * img.width + x].w < 0) ++n;
    }
  return n;
}

inline int nonFinite(const regolith::engine::RenderImage& img) {
  int n = 0;
  for (const auto& a : img.aux)
    n += !(std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z) && std::isfinite(a.w));
  return n;
}

