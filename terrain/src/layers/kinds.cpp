// The layer-kind registry and the descriptor machinery (layer_kinds.hpp): ranges and their
// messages, values by key, the generic factory and the generated documentation.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <limits>
#include <sstream>

#include "common.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/layer_glsl.hpp"
#include "regolith/terrain/layer_kinds.hpp"

namespace regolith::terrain {

// Each kind's descriptor, defined in its own file.
const LayerKind& fbmKind();
const LayerKind& billowKind();
const LayerKind& ridgedKind();
const LayerKind& erodedKind();
const LayerKind& terraceKind();
const LayerKind& cratersKind();
const LayerKind& constantKind();
const LayerKind& peakKind();

const std::vector<const LayerKind*>& layerKinds() {
  static const std::vector<const LayerKind*> kinds = {
      &fbmKind(),     &billowKind(),   &ridgedKind(), &erodedKind(),
      &cratersKind(), &constantKind(), &terraceKind(), &peakKind()};
  return kinds;
}

const LayerKind* findLayerKind(const std::string& name) {
  for (const LayerKind* k : layerKinds())
    if (k->name == name) return k;
  return nullptr;
}

namespace {
// Ten significant digits: exact for the table's values, readable for the value given.
std::string num(double v) {
  if (std::isinf(v)) return v > 0 ? "inf" : "-inf";
  char b[32];
  std::snprintf(b, sizeof b, "%.10g", v);
  return b;
}
}  // namespace

std::string LayerParam::range() const {
  if (type == Type::Choice) {
    std::string s;
    for (const auto& c : choices) s += (s.empty() ? "" : ", ") + ("\"" + c + "\"");
    return s;
  }
  std::string hiText = hiPerRadius > 0 ? num(hiPerRadius) + " R" : num(hi);
  return std::string(loOpen ? "(" : "[") + num(lo) + ", " + hiText +
         (hiOpen || std::isinf(hi) ? ")" : "]");
}

void LayerParam::check(const std::string& layer, double v, double radiusMeters) const {
  const std::string name = layer + "." + key;
  const double up = hiPerRadius > 0 && radiusMeters > 0 ? upper(radiusMeters) : hi;
  const bool unbounded = std::isinf(up);
  if (!std::isfinite(v)) {
    if (unbounded && loOpen)
      throw Error(name + " must be finite and > " + num(lo) + ", got " + num(v));
    throw Error(name + " must be finite, got " + num(v));
  }
  const bool bad = (loOpen ? !(v > lo) : !(v >= lo)) || (hiOpen ? !(v < up) : !(v <= up));
  if (!bad) return;
  if (unbounded) {
    if (loOpen) throw Error(name + " must be finite and > " + num(lo) + ", got " + num(v));
    throw Error(name + " must be >= " + num(lo) + (unit == " m" ? " metres" : "") + ", got " +
                num(v));
  }
  throw Error(name + " must be in " + std::string(loOpen ? "(" : "[") + num(lo) + ", " + num(up) +
              (hiOpen ? ")" : "]") + ", got " + num(v));
}

namespace {
// Sets key's value in a list of (key, value), replacing an earlier one.
template <class V>
void upsert(std::vector<std::pair<std::string, V>>& list, const std::string& key, const V& v) {
  for (auto& [k, x] : list)
    if (k == key) {
      x = v;
      return;
    }
  list.emplace_back(key, v);
}
}  // namespace

LayerValues& LayerValues::set(const std::string& key, double v) {
  upsert(num_, key, v);
  return *this;
}
LayerValues& LayerValues::set(const std::string& key, const std::string& word) {
  upsert(str_, key, word);
  return *this;
}
bool LayerValues::has(const std::string& key) const {
  for (const auto& e : num_)
    if (e.first == key) return true;
  for (const auto& e : str_)
    if (e.first == key) return true;
  return false;
}
double LayerValues::number(const LayerParam& p, const std::string& layer) const {
  for (const auto& [k, x] : num_)
    if (k == p.key) return x;
  if (!p.def) throw Error(layer + "." + p.key + " is required");
  return *p.def;
}
std::string LayerValues::word(const LayerParam& p) const {
  for (const auto& [k, x] : str_)
    if (k == p.key) return x;
  return p.choices.empty() ? std::string() : p.choices.front();
}

const LayerParam& LayerKind::param(const std::string& key) const {
  for (const LayerParam& p : params)
    if (p.key == key) return p;
  throw Error(name + " has no parameter \"" + key + "\"");
}

NodePtr makeLayer(const std::string& kind, const LayerContext& ctx, const LayerValues& values) {
  const LayerKind* k = findLayerKind(kind);
  if (!k) {
    std::string list;
    for (const LayerKind* x : layerKinds())
      list += (list.empty() ? "" : ", ") + ("\"" + x->name + "\"");
    throw Error("unknown layer kind \"" + kind + "\" (one of " + list + ")");
  }
  for (const auto& [key, v] : values.numbers()) {
    const LayerParam& p = k->param(key);
    if (p.type == LayerParam::Type::Choice)
      throw Error(kind + "." + key + " must be one of " + p.range());
    p.check(kind, v, ctx.radiusMeters);
    if (p.type == LayerParam::Type::Integer && v != std::floor(v))
      throw Error(kind + "." + key + " must be an integer, got " + num(v));
  }
  for (const auto& [key, w] : values.words()) {
    const LayerParam& p = k->param(key);
    if (std::find(p.choices.begin(), p.choices.end(), w) == p.choices.end())
      throw Error(kind + "." + key + " must be one of " + p.range() + ", got \"" + w + "\"");
  }
  return k->make(ctx, values);
}

const std::vector<LayerParam>& noiseParams() {
  using T = LayerParam::Type;
  constexpr double inf = std::numeric_limits<double>::infinity();
  static const std::vector<LayerParam> p = {
      {"basis",
       T::Choice,
       0,
       0,
       false,
       false,
       0,
       {},
       {"perlin", "simplex"},
       "",
       "gradient noise basis"},
      {"octaves", T::Integer, 1, kMaxOctaves, false, false, 0, 8.0, {}, "", "number of octaves"},
      {"wavelength",
       T::Number,
       0,
       inf,
       true,
       false,
       0,
       std::nullopt,
       {},
       " m",
       "of the first octave, on the reference radius"},
      {"lacunarity",
       T::Number,
       1,
       8,
       true,
       false,
       0,
       2.0,
       {},
       "",
       "wavelength ratio between octaves"},
      {"gain", T::Number, 0, 1, true, false, 0, 0.5, {}, "", "amplitude ratio between octaves"},
      {"amplitude",
       T::Number,
       0,
       inf,
       false,
       false,
       0,
       std::nullopt,
       {},
       " m",
       "amplitude A of the first octave"},
      {"seed", T::Integer, 0, 4294967295.0, false, false, 0, 0.0, {}, "", "random seed"},
  };
  return p;
}

NoiseParams noiseFromValues(const LayerValues& v, const std::string& layer) {
  const auto& t = noiseParams();
  NoiseParams p;
  p.basis = v.word(t[0]) == "simplex" ? NoiseBasis::Simplex : NoiseBasis::Perlin;
  p.octaves = static_cast<int>(v.number(t[1], layer));
  p.wavelengthMeters = v.number(t[2], layer);
  p.lacunarity = v.number(t[3], layer);
  p.gain = v.number(t[4], layer);
  p.amplitudeMeters = v.number(t[5], layer);
  p.seed = static_cast<std::uint32_t>(v.number(t[6], layer));
  return p;
}

namespace {
void paramTable(std::ostringstream& os, const std::vector<LayerParam>& params, std::size_t from) {
  os << "| key | type / range | default | meaning |\n|---|---|---|---|\n";
  for (std::size_t i = from; i < params.size(); ++i) {
    const LayerParam& p = params[i];
    std::string type, def;
    if (p.type == LayerParam::Type::Choice) {
      type = p.range();
      def = p.choices.front();
    } else {
      type =
          std::string(p.type == LayerParam::Type::Integer ? "integer, " : "") + p.range() + p.unit;
      def = p.def ? num(*p.def) : "required";
    }
    os << "| `" << p.key << "` | " << type << " | " << def << " | " << p.doc << " |\n";
  }
  os << "\n";
}
// Whether a kind's table starts with the noise keys.
bool startsWithNoise(const std::vector<LayerParam>& params) {
  const auto& n = noiseParams();
  if (params.size() < n.size()) return false;
  for (std::size_t i = 0; i < n.size(); ++i)
    if (params[i].key != n[i].key) return false;
  return true;
}
}  // namespace

std::string layerKindsMarkdown() {
  std::ostringstream os;
  os << "### Noise keys\n\nShared by the noise kinds and `warp`.\n\n";
  paramTable(os, noiseParams(), 0);
  for (const LayerKind* k : layerKinds()) {
    os << "### `" << k->name << "`\n\n" << k->formula << "\n\n";
    const bool noise = startsWithNoise(k->params);
    const std::size_t from = noise ? noiseParams().size() : 0;
    if (noise) os << (from < k->params.size() ? "The noise keys, and:\n\n" : "The noise keys.\n\n");
    if (from < k->params.size()) paramTable(os, k->params, from);
  }
  return os.str();
}

// ------------------------------------------------------------------ GLSL helpers
std::string GlslWriter::d(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.17glf", v);
  std::string s = b;
  if (s.find_first_of(".e") == std::string::npos) s.insert(s.size() - 2, ".0");
  return s;
}
std::string GlslWriter::f(double v) {
  char b[64];
  std::snprintf(b, sizeof b, "%.9g", v);
  std::string s = b;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}
void GlslWriter::octaves(std::ostream& os, const FbmSpec& s,
                         const std::function<void(int, const std::string&, double, double)>& body) {
  const char* noise = s.basis == NoiseBasis::Perlin ? "perlinGrad" : "simplexGrad";
  double k = s.k0, w = 1.0;
  for (int i = 0; i < s.octaves; ++i) {
    const glm::dvec3 o = octaveOffset(s.seed, i);
    os << "  n = " << noise << "(" << octaveSeed(s.seed, i) << "u, " << d(k) << " * x + dvec3(" << d(o.x)
       << ", " << d(o.y) << ", " << d(o.z) << "));\n";
    body(i, "n", octaveWeight(s, i, w), k);
    k *= s.lacunarity;
    w *= s.gain;
  }
}

}  // namespace regolith::terrain
