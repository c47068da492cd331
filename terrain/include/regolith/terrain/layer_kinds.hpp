#pragma once
// Layer kinds: one descriptor per kind of leaf layer (fbm, billow, ridged, eroded, terrace,
// craters, constant). A descriptor holds the kind's name, its formula in one line, its parameter
// table (key, type, range, default, unit, meaning), its factory and its GLSL twin. The world reader, the C++
// API's validation (a kind's constructor checks its values against the same table),
// `worldgen info --kinds` and the parameter tables of docs/worlds.md all walk these descriptors,
// so a range is written once. Each kind lives in one file under terrain/src/layers/, with its node
// class, its band-limit rule and its descriptor; the registry (kinds.cpp) lists them.
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "regolith/terrain/layer_glsl.hpp"
#include "regolith/terrain/layers.hpp"

namespace regolith::terrain {

struct LayerParam {
  enum class Type { Number, Integer, Choice };
  std::string key;
  Type type = Type::Number;
  double lo = 0, hi = 0;  // Number and Integer: the range (hi may be infinite)
  bool loOpen = false, hiOpen = false;
  double hiPerRadius = 0;            // > 0: the upper end is this times the reference radius
  std::optional<double> def;         // Number and Integer; absent: required
  std::vector<std::string> choices;  // Choice: the allowed words, the first is the default
  std::string unit;                  // as printed after a range, e.g. " m"
  std::string doc;                   // one line

  double upper(double radiusMeters) const {
    return hiPerRadius > 0 ? hiPerRadius * radiusMeters : hi;
  }
  // The range as written in messages and docs: "(1, 8]", "[0, inf) m", "\"perlin\", \"simplex\"".
  std::string range() const;
  // Throws Error "<layer>.<key> must be ..., got <v>" when v is outside the range.
  void check(const std::string& layer, double v, double radiusMeters = 0) const;
};

// Values of one layer's parameters, by key (numbers as doubles, choices as words).
class LayerValues {
 public:
  LayerValues& set(const std::string& key, double v);
  LayerValues& set(const std::string& key, const std::string& word);
  bool has(const std::string& key) const;
  const std::vector<std::pair<std::string, double>>& numbers() const { return num_; }
  const std::vector<std::pair<std::string, std::string>>& words() const { return str_; }
  // The value, or the parameter's default (throws Error when it is required and absent).
  double number(const LayerParam& p, const std::string& layer) const;
  std::string word(const LayerParam& p) const;

 private:
  std::vector<std::pair<std::string, double>> num_;
  std::vector<std::pair<std::string, std::string>> str_;
};

struct LayerKind {
  std::string name;
  std::string formula;  // one line for docs/worlds.md
  // What `worldgen info` calls the kind when a world leaves it out ("" for the kinds every
  // world's code has: fbm, constant).
  std::string label;
  std::vector<LayerParam> params;
  // Builds the layer; values are checked against `params` (and by the node's own cross-parameter
  // checks), throwing Error with the kind, key, range and value.
  NodePtr (*make)(const LayerContext& ctx, const LayerValues& values);
  // The GLSL twin (layer_glsl.hpp): writes the body of `vec4 f(dvec3 x)` for a node of this kind
  // from its spec; throws Error where the kind has no GPU port for those parameters. nullptr: no
  // port at all.
  void (*glsl)(const NodeSpec& spec, GlslWriter& w, std::ostream& body) = nullptr;
  const LayerParam& param(const std::string& key) const;  // throws Error for an unknown key
};

const std::vector<const LayerKind*>& layerKinds();
const LayerKind* findLayerKind(const std::string& name);  // nullptr when unknown
// The generic C++ entry point: a layer of the named kind from values by key. An unknown kind, an
// unknown key, a missing required key or a value out of range throws Error.
NodePtr makeLayer(const std::string& kind, const LayerContext& ctx, const LayerValues& values);
// The parameter tables of every kind, in Markdown (the generated part of docs/worlds.md).
std::string layerKindsMarkdown();

// The noise keys shared by the fractal kinds and the warp's fields.
const std::vector<LayerParam>& noiseParams();
// NoiseParams from values (the keys of noiseParams()), checked.
NoiseParams noiseFromValues(const LayerValues& v, const std::string& layer);

}  // namespace regolith::terrain
