#pragma once
// The GLSL twin of a layer kind, for the `reference` render method (the height graph written
// out as shader code, docs/architecture.md). A kind's port (LayerKind::glsl) writes the body of
// `vec4 f(dvec3 x)`, returning (H in metres, dH/dx), with the helpers below; the engine's
// generator (engine/src/reference_glsl.cpp) calls it for each leaf and writes the composition
// nodes itself. Text only: nothing here touches a GPU. The GLSL noise functions it calls are
// those of shaders/noise.glsl.
#include <functional>
#include <ostream>
#include <string>

#include "regolith/terrain/fbm.hpp"

namespace regolith::terrain {

class GlslWriter {
 public:
  virtual ~GlslWriter() = default;
  static std::string f(double v);  // a float literal
  static std::string d(double v);  // a double literal
  // Per octave i of s, unrolled: "n = <noise>(seed_i, k_i * x + o_i);" (n a vec4: value and
  // d/dp), then body(i, "n", weight_i, k_i) writes what the octave adds.
  static void octaves(std::ostream& os, const FbmSpec& s,
                      const std::function<void(int, const std::string&, double, double)>& body);
  // A function `vec4 name(dvec3 x)` = amp * fBm(s) with its gradient d/dx; returns its name.
  virtual std::string fbmField(const FbmSpec& s, double amp) = 0;
  // Code placed once before the graph's functions (a kind's helper functions), by name.
  virtual void helper(const std::string& name, const std::string& code) = 0;
};

}  // namespace regolith::terrain
