// The TOML world format (docs/worlds.md): parse, validate with file:line:column messages, and
// build the height graph.
#include "regolith/terrain/world.hpp"

#include <algorithm>
#include <cmath>
#include <numbers>
#include <filesystem>
#include <fstream>
#include <limits>
#include <map>
#include <set>
#include <sstream>

#include <toml++/toml.h>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/mesh.hpp"

namespace regolith::terrain {

WorldError::WorldError(std::string file, int line, int column, const std::string& message)
    : Error(file + ":" + std::to_string(line) + ":" + std::to_string(column) + ": " + message),
      file_(std::move(file)),
      line_(line),
      column_(column),
      message_(message) {}

const char* toString(BodyKind k) {
  switch (k) {
    case BodyKind::Planet: return "planet";
    case BodyKind::Moon: return "moon";
    case BodyKind::Asteroid: return "asteroid";
  }
  return "?";
}
const char* toString(ShapeKind k) {
  switch (k) {
    case ShapeKind::Sphere: return "sphere";
    case ShapeKind::Ellipsoid: return "ellipsoid";
    case ShapeKind::Mesh: return "mesh";
    case ShapeKind::Sh: return "sh";
  }
  return "?";
}

bool buildHasOpenVDB() {
#ifdef REGOLITH_HAS_OPENVDB
  return true;
#else
  return false;
#endif
}

namespace {

std::size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<std::size_t> prev(b.size() + 1), cur(b.size() + 1);
  for (std::size_t j = 0; j <= b.size(); ++j) prev[j] = j;
  for (std::size_t i = 1; i <= a.size(); ++i) {
    cur[0] = i;
    for (std::size_t j = 1; j <= b.size(); ++j)
      cur[j] = std::min({prev[j] + 1, cur[j - 1] + 1, prev[j - 1] + (a[i - 1] != b[j - 1])});
    std::swap(prev, cur);
  }
  return prev[b.size()];
}

std::string num(double v) {
  std::ostringstream os;
  os.precision(10);
  os << v;
  return os.str();
}

struct Ctx {
  std::string file;
  std::string baseDir;
  [[noreturn]] void fail(const toml::source_region& r, const std::string& msg) const {
    throw WorldError(file, static_cast<int>(r.begin.line), static_cast<int>(r.begin.column), msg);
  }
};

// A table being read: tracks the keys used so unknown keys can be reported with a hint.
class Table {
 public:
  Table(const Ctx& c, const toml::table& t, std::string path)
      : c_(c), t_(t), path_(std::move(path)) {}

  std::string key(const std::string& k) const { return path_.empty() ? k : path_ + "." + k; }
  const toml::node* get(const std::string& k) {
    seen_.insert(k);
    return t_.get(k);
  }
  bool has(const std::string& k) const { return t_.contains(k); }
  const toml::source_region& where() const { return t_.source(); }
  const Ctx& ctx() const { return c_; }
  const std::string& path() const { return path_; }

  [[noreturn]] void fail(const toml::node& n, const std::string& msg) const {
    c_.fail(n.source(), msg);
  }
  [[noreturn]] void failHere(const std::string& msg) const { c_.fail(t_.source(), msg); }

  const toml::node& required(const std::string& k) {
    const toml::node* n = get(k);
    if (!n) failHere("missing required key " + key(k));
    return *n;
  }

  // A real number in [lo, hi] (open ends when loOpen / hiOpen). Integers are accepted.
  std::optional<double> number(const std::string& k, double lo, double hi, bool loOpen = false,
                               bool hiOpen = false, const char* unit = "") {
    const toml::node* n = get(k);
    if (!n) return std::nullopt;
    double v;
    if (const auto* f = n->as_floating_point()) {
      v = f->get();
    } else if (const auto* i = n->as_integer()) {
      v = static_cast<double>(i->get());
    } else {
      fail(*n, key(k) + " must be a number, got " + typeName(*n));
    }
    const bool bad = !std::isfinite(v) || (loOpen ? !(v > lo) : !(v >= lo)) ||
                     (hiOpen ? !(v < hi) : !(v <= hi));
    if (bad) {
      fail(*n, key(k) + " must be in " + std::string(loOpen ? "(" : "[") + num(lo) + ", " +
                   (std::isinf(hi) ? std::string("inf") : num(hi)) + (hiOpen ? ")" : "]") + unit +
                   ", got " + num(v));
    }
    return v;
  }
  double number(const std::string& k, double lo, double hi, double def, bool loOpen = false,
                bool hiOpen = false, const char* unit = "") {
    return number(k, lo, hi, loOpen, hiOpen, unit).value_or(def);
  }
  double requiredNumber(const std::string& k, double lo, double hi, bool loOpen = false,
                        bool hiOpen = false, const char* unit = "") {
    required(k);
    return *number(k, lo, hi, loOpen, hiOpen, unit);
  }
  std::int64_t integer(const std::string& k, std::int64_t lo, std::int64_t hi, std::int64_t def) {
    const toml::node* n = get(k);
    if (!n) return def;
    const auto* i = n->as_integer();
    if (!i) fail(*n, key(k) + " must be an integer, got " + typeName(*n));
    const std::int64_t v = i->get();
    if (v < lo || v > hi)
      fail(*n, key(k) + " must be in [" + std::to_string(lo) + ", " + std::to_string(hi) +
                   "], got " + std::to_string(v));
    return v;
  }
  // One number (the same for all three) or [r, g, b], each in [lo, hi].
  std::optional<glm::dvec3> rgb(const std::string& k, double lo, double hi, const char* unit = "") {
    const toml::node* n = get(k);
    if (!n) return std::nullopt;
    auto check = [&](const toml::node& e) {
      const auto d = e.value<double>();
      if (!d || !e.is_number()) fail(e, key(k) + " must be a number or an array of 3 numbers, got " + typeName(e));
      if (!std::isfinite(*d) || *d < lo || *d > hi)
        fail(e, key(k) + " must be in [" + num(lo) + ", " + num(hi) + "]" + unit + ", got " + num(*d));
      return *d;
    };
    if (const auto* a = n->as_array()) {
      if (a->size() != 3) fail(*n, key(k) + " must be an array of 3 numbers (r, g, b), got " + std::to_string(a->size()));
      return glm::dvec3(check((*a)[0]), check((*a)[1]), check((*a)[2]));
    }
    const double v = check(*n);
    return glm::dvec3(v);
  }
  std::optional<std::string> string(const std::string& k) {
    const toml::node* n = get(k);
    if (!n) return std::nullopt;
    const auto* s = n->as_string();
    if (!s) fail(*n, key(k) + " must be a string, got " + typeName(*n));
    return s->get();
  }
  // One of `choices`; the message lists them.
  std::string choice(const std::string& k, const std::vector<std::string>& choices,
                     const std::string& def) {
    const auto s = string(k);
    if (!s) {
      if (def.empty()) failHere("missing required key " + key(k));
      return def;
    }
    if (std::find(choices.begin(), choices.end(), *s) == choices.end()) {
      std::string list;
      for (const auto& c : choices) list += (list.empty() ? "" : ", ") + ("\"" + c + "\"");
      fail(*get(k), key(k) + " must be one of " + list + ", got \"" + *s + "\"" + hint(*s, choices));
    }
    return *s;
  }
  bool boolean(const std::string& k, bool def) {
    const toml::node* n = get(k);
    if (!n) return def;
    const auto* b = n->as_boolean();
    if (!b) fail(*n, key(k) + " must be true or false, got " + typeName(*n));
    return b->get();
  }
  std::optional<Table> table(const std::string& k) {
    const toml::node* n = get(k);
    if (!n) return std::nullopt;
    const auto* t = n->as_table();
    if (!t) fail(*n, key(k) + " must be a table, got " + typeName(*n));
    return Table(c_, *t, key(k));
  }

  // Every key present must be one of `allowed`.
  void finish(const std::vector<std::string>& allowed) const {
    for (auto&& [k, v] : t_) {
      const std::string ks(k.str());
      if (std::find(allowed.begin(), allowed.end(), ks) != allowed.end()) continue;
      c_.fail(k.source(), "unknown key " + key(ks) + hint(ks, allowed));
    }
  }

  static std::string typeName(const toml::node& n) {
    switch (n.type()) {
      case toml::node_type::string: return "a string";
      case toml::node_type::integer: return "an integer";
      case toml::node_type::floating_point: return "a float";
      case toml::node_type::boolean: return "a boolean";
      case toml::node_type::array: return "an array";
      case toml::node_type::table: return "a table";
      default: return "a date/time";
    }
  }
  static std::string hint(const std::string& got, const std::vector<std::string>& options) {
    // Quadratic in the lengths: no hint for a name longer than any key could be.
    if (got.size() > 64) return "";
    std::string best;
    std::size_t bd = std::numeric_limits<std::size_t>::max();
    for (const auto& o : options) {
      const std::size_t d = editDistance(got, o);
      if (d < bd) {
        bd = d;
        best = o;
      }
    }
    if (best.empty() || bd > std::max<std::size_t>(2, got.size() / 3)) return "";
    return " (did you mean \"" + best + "\"?)";
  }

 private:
  const Ctx& c_;
  const toml::table& t_;
  std::string path_;
  std::set<std::string> seen_;
};

constexpr double kInf = std::numeric_limits<double>::infinity();

// Reads the parameters of a table (a layer kind's, or the warp's noise keys) with the ranges and
// defaults of the kind's descriptor (layer_kinds.hpp); errors carry file:line:column.
LayerValues readParams(Table& t, const std::vector<LayerParam>& params, double radius) {
  LayerValues v;
  for (const LayerParam& p : params) {
    switch (p.type) {
      case LayerParam::Type::Choice:
        v.set(p.key, t.choice(p.key, p.choices, p.choices.front()));
        break;
      case LayerParam::Type::Integer:
        v.set(p.key, static_cast<double>(t.integer(p.key, static_cast<std::int64_t>(p.lo),
                                                   static_cast<std::int64_t>(p.hi),
                                                   static_cast<std::int64_t>(p.def.value_or(0)))));
        break;
      case LayerParam::Type::Number:
        v.set(p.key, p.def ? t.number(p.key, p.lo, p.upper(radius), *p.def, p.loOpen, p.hiOpen, p.unit.c_str())
                           : t.requiredNumber(p.key, p.lo, p.upper(radius), p.loOpen, p.hiOpen, p.unit.c_str()));
        break;
    }
  }
  return v;
}

std::vector<std::string> keysOf(const std::vector<LayerParam>& params) {
  std::vector<std::string> k;
  for (const LayerParam& p : params) k.push_back(p.key);
  return k;
}

struct PendingLayer {
  LayerInfo info;
  NodePtr node;
  bool masked = false;
  std::string maskLayer;
  double maskLow = 0, maskHigh = 0;
  toml::source_region maskWhere;
};

PendingLayer readLayer(Table& t, const LayerContext& ctx, std::set<std::string>& features) {
  PendingLayer L;
  std::vector<std::string> kinds;
  for (const LayerKind* k : layerKinds()) kinds.push_back(k->name);
  L.info.type = t.choice("type", kinds, "");
  L.info.name = t.string("name").value_or("");
  L.info.visible = t.boolean("visible", true);
  std::vector<std::string> allowed = {"type", "name", "visible", "scale", "offset", "mask", "warp"};
  const LayerKind& kind = *findLayerKind(L.info.type);
  try {
    L.node = kind.make(ctx, readParams(t, kind.params, ctx.radiusMeters));
    const auto keys = keysOf(kind.params);
    allowed.insert(allowed.end(), keys.begin(), keys.end());
  } catch (const WorldError&) {
    throw;
  } catch (const Error& e) {  // a cross-parameter check inside the layer
    t.failHere(t.path() + ": " + e.what());
  }
  features.insert("layer:" + L.info.type);
  if (auto w = t.table("warp")) {
    WarpParams wp;
    wp.field = noiseFromValues(readParams(*w, noiseParams(), ctx.radiusMeters), "warp");
    w->finish(keysOf(noiseParams()));
    try {
      L.node = makeWarp(ctx, wp, L.node);
    } catch (const Error& e) {
      w->failHere(e.what());
    }
    features.insert("warp");
  }
  const double scale = t.number("scale", -1e6, 1e6, 1.0);
  const double offset = t.number("offset", -1e7, 1e7, 0.0, false, false, " m");
  if (scale != 1.0) L.node = makeScale(L.node, scale);
  if (offset != 0.0) L.node = makeOffset(L.node, offset);
  if (auto m = t.table("mask")) {
    L.masked = true;
    L.maskWhere = m->where();
    L.maskLayer = m->string("layer").value_or("");
    if (L.maskLayer.empty()) m->failHere("missing required key " + m->key("layer"));
    L.maskLow = m->requiredNumber("low", -1e7, 1e7, false, false, " m");
    L.maskHigh = m->requiredNumber("high", -1e7, 1e7, false, false, " m");
    if (!(L.maskHigh > L.maskLow))
      m->fail(m->required("high"), m->key("high") + " must be > " + m->key("low") + " (" +
                                       num(L.maskLow) + "), got " + num(L.maskHigh));
    m->finish({"layer", "low", "high"});
    features.insert("mask");
  }
  t.finish(allowed);
  L.info.description = L.node->describe();
  return L;
}

}  // namespace

namespace {

// [atmosphere], [[materials]] and [water] (look.hpp).
void readLook(Table& top, WorldDesc& w, std::set<std::string>& features) {
  if (auto a = top.table("atmosphere")) {
    AtmosphereDesc d;
    if (auto p = a->string("preset")) {
      auto pre = atmospherePreset(*p);
      if (!pre) {
        std::string list;
        for (const auto& n : atmospherePresetNames()) list += (list.empty() ? "" : ", ") + ("\"" + n + "\"");
        a->fail(*a->get("preset"), "atmosphere.preset must be one of " + list + ", got \"" + *p + "\"" +
                                       Table::hint(*p, atmospherePresetNames()));
      }
      d = *pre;
    } else {
      for (const char* k : {"rayleigh_scattering", "mie_scattering"})
        if (!a->has(k)) a->failHere(std::string("[atmosphere] without a preset needs atmosphere.") + k);
    }
    const double R = w.shape.referenceRadius();
    d.thicknessMeters = a->number("thickness", 1.0, 10.0 * R, d.thicknessMeters, false, false, " m");
    d.rayleighScattering = a->rgb("rayleigh_scattering", 0, 1e-2, " 1/m").value_or(d.rayleighScattering);
    d.rayleighScaleHeight = a->number("rayleigh_scale_height", 1.0, d.thicknessMeters, d.rayleighScaleHeight, false, false, " m");
    d.mieScattering = a->rgb("mie_scattering", 0, 1e-2, " 1/m").value_or(d.mieScattering);
    d.mieAbsorption = a->rgb("mie_absorption", 0, 1e-2, " 1/m").value_or(d.mieAbsorption);
    d.mieScaleHeight = a->number("mie_scale_height", 1.0, d.thicknessMeters, d.mieScaleHeight, false, false, " m");
    d.mieG = a->number("mie_g", -0.99, 0.99, d.mieG, false, false);
    d.ozoneAbsorption = a->rgb("ozone_absorption", 0, 1e-2, " 1/m").value_or(d.ozoneAbsorption);
    d.ozoneCentreMeters = a->number("ozone_centre", 0, d.thicknessMeters, d.ozoneCentreMeters, false, false, " m");
    d.ozoneHalfWidthMeters = a->number("ozone_half_width", 0, d.thicknessMeters, d.ozoneHalfWidthMeters, false, false, " m");
    d.groundAlbedo = a->rgb("ground_albedo", 0, 1).value_or(d.groundAlbedo);
    d.diffuseOrder = int(a->integer("diffuse_order", 2, 4, d.diffuseOrder));
    if (d.diffuseOrder == 3) a->fail(*a->get("diffuse_order"), "atmosphere.diffuse_order must be 2 or 4, got 3");
    a->finish({"preset", "thickness", "rayleigh_scattering", "rayleigh_scale_height", "mie_scattering",
               "mie_absorption", "mie_scale_height", "mie_g", "ozone_absorption", "ozone_centre",
               "ozone_half_width", "ground_albedo", "diffuse_order"});
    w.look.atmosphere = d;
    features.insert("atmosphere");
  }
  if (const toml::node* m = top.get("materials")) {
    const auto* arr = m->as_array();
    if (!arr || !arr->is_array_of_tables()) top.fail(*m, "materials must be an array of tables ([[materials]])");
    if (arr->size() > kMaxMaterials)
      top.fail(*m, "at most " + std::to_string(kMaxMaterials) + " [[materials]], got " + std::to_string(arr->size()));
    for (std::size_t i = 0; i < arr->size(); ++i) {
      Table t(top.ctx(), *(*arr)[i].as_table(), "materials[" + std::to_string(i) + "]");
      MaterialRule r;
      r.name = t.string("name").value_or("material " + std::to_string(i));
      r.albedo = t.rgb("albedo", 0, 1).value_or(r.albedo);
      r.roughness = t.number("roughness", 0.02, 1.0, r.roughness);
      auto band = [&](const char* key, double lo, double hi, double& a, double& b, const char* unit) {
        if (const toml::node* n = t.get(key)) {
          const auto* v = n->as_array();
          if (!v || v->size() != 2) t.fail(*n, t.key(key) + " must be [low, high]");
          for (int j = 0; j < 2; ++j) {
            const auto d = (*v)[std::size_t(j)].value<double>();
            if (!d || !std::isfinite(*d) || *d < lo || *d > hi)
              t.fail(*n, t.key(key) + " must hold two numbers in [" + num(lo) + ", " + num(hi) + "]" + unit);
            (j == 0 ? a : b) = *d;
          }
          if (!(a <= b)) t.fail(*n, t.key(key) + " must have low <= high, got [" + num(a) + ", " + num(b) + "]");
        }
      };
      band("height", -1e7, 1e7, r.heightLo, r.heightHi, " m");
      band("slope", 0, 90, r.slopeLo, r.slopeHi, " deg");
      band("latitude", 0, 90, r.latitudeLo, r.latitudeHi, " deg");
      r.heightFade = t.number("height_fade", 0, 1e6, r.heightFade, false, false, " m");
      r.slopeFade = t.number("slope_fade", 0, 45, r.slopeFade, false, false, " deg");
      r.latitudeFade = t.number("latitude_fade", 0, 45, r.latitudeFade, false, false, " deg");
      r.latitudeLift = t.number("latitude_lift", -1e6, 1e6, r.latitudeLift, false, false, " m");
      r.noise = t.number("noise", 0, 1e6, r.noise, false, false, " m");
      r.noiseWavelength = t.number("noise_wavelength", 1.0, 1e7, r.noiseWavelength, false, false, " m");
      t.finish({"name", "albedo", "roughness", "height", "slope", "latitude", "height_fade", "slope_fade",
                "latitude_fade", "latitude_lift", "noise", "noise_wavelength"});
      w.look.materials.push_back(r);
    }
    features.insert("materials");
  }
  if (auto wt = top.table("water")) {
    if (!w.seaLevelMeters) wt->failHere("[water] needs sea_level (a world without a sea has no water)");
    WaterDesc& d = w.look.water;
    d.shallow = wt->rgb("shallow", 0, 1).value_or(d.shallow);
    d.deep = wt->rgb("deep", 0, 1).value_or(d.deep);
    d.depthScale = wt->number("depth_scale", 1e-3, 1e5, d.depthScale, false, false, " m");
    d.roughness = wt->number("roughness", 0.02, 1.0, d.roughness);
    d.shoreWidth = wt->number("shore_width", 0, 1e4, d.shoreWidth, false, false, " m");
    wt->finish({"shallow", "deep", "depth_scale", "roughness", "shore_width"});
  }
}
}  // namespace

glm::dvec3 directionFromLocal(double latDeg, double lonDeg, double azimuthDeg, double elevationDeg) {
  const double k = std::numbers::pi / 180.0;
  const double la = latDeg * k, lo = lonDeg * k, az = azimuthDeg * k, el = elevationDeg * k;
  const glm::dvec3 up(std::cos(la) * std::cos(lo), std::cos(la) * std::sin(lo), std::sin(la));
  const glm::dvec3 east(-std::sin(lo), std::cos(lo), 0.0);
  const glm::dvec3 north(-std::sin(la) * std::cos(lo), -std::sin(la) * std::sin(lo), std::cos(la));
  return std::cos(el) * (std::sin(az) * east + std::cos(az) * north) + std::sin(el) * up;
}

namespace {

// toml++ limits the nesting of inline values, not of table headers or dotted keys: a header of
// thousands of dotted parts nests that deep, and recursion over it overflows the stack. A world
// nests a few levels, so deeper keys are refused before parsing, with their line.
void refuseDeepKeys(std::string_view text, const Ctx& c) {
  constexpr int kMaxDepth = 16;
  std::size_t line = 1, pos = 0;
  while (pos < text.size()) {
    const std::size_t end = std::min(text.find('\n', pos), text.size());
    const std::string_view l = text.substr(pos, end - pos);
    std::size_t i = l.find_first_not_of(" \t");
    if (i != std::string_view::npos && l[i] != '#') {
      const bool header = l[i] == '[';
      int dots = 0;
      char quote = 0;
      for (; i < l.size(); ++i) {
        const char ch = l[i];
        if (quote) {
          if (ch == quote) quote = 0;
          continue;
        }
        if (ch == '"' || ch == '\'') quote = ch;
        else if (ch == '.') ++dots;
        else if ((header && ch == ']') || (!header && ch == '=')) break;
      }
      if (dots > kMaxDepth)
        throw WorldError(c.file, int(line), 1, "a key nested " + std::to_string(dots + 1) +
                                                  " levels deep (at most " + std::to_string(kMaxDepth + 1) + ")");
    }
    pos = end + 1;
    ++line;
  }
}

}  // namespace

WorldDesc parseWorld(std::string_view text, const std::string& file, const std::string& baseDir) {
  const Ctx c{file, baseDir};
  refuseDeepKeys(text, c);
  toml::table root;
  try {
    root = toml::parse(text, file);
  } catch (const toml::parse_error& e) {
    c.fail(e.source(), "syntax error: " + std::string(e.description()));
  }
  Table top(c, root, "");
  WorldDesc w;
  w.file = file;
  std::set<std::string> features;

  w.name = top.string("name").value_or(std::filesystem::path(file).stem().string());
  const std::string body = top.choice("body", {"planet", "moon", "asteroid"}, "planet");
  w.body = body == "planet" ? BodyKind::Planet : body == "moon" ? BodyKind::Moon : BodyKind::Asteroid;

  // Shape.
  auto shape = top.table("shape");
  if (!shape) top.failHere("missing required table [shape]");
  const std::string sk = shape->choice("type", {"sphere", "ellipsoid", "mesh", "sh"}, "");
  if (sk == "sphere") {
    w.shape.kind = ShapeKind::Sphere;
    w.shape.radiusMeters = shape->requiredNumber("radius", 1.0, 1e9, false, false, " m");
    w.shape.equatorialMeters = w.shape.radiusMeters;
    shape->finish({"type", "radius"});
  } else if (sk == "ellipsoid") {
    w.shape.kind = ShapeKind::Ellipsoid;
    w.shape.equatorialMeters = shape->requiredNumber("equatorial_radius", 1.0, 1e9, false, false, " m");
    const bool hasF = shape->has("flattening"), hasInv = shape->has("inverse_flattening");
    if (hasF == hasInv)
      shape->failHere("[shape] of type \"ellipsoid\" needs exactly one of shape.flattening or "
                      "shape.inverse_flattening");
    w.shape.flattening = hasF ? *shape->number("flattening", 0, 0.5, false, false)
                              : 1.0 / *shape->number("inverse_flattening", 2, kInf, false, false);
    w.shape.radiusMeters = w.shape.equatorialMeters * (1.0 - w.shape.flattening / 3.0);  // mean
    shape->finish({"type", "equatorial_radius", "flattening", "inverse_flattening"});
  } else if (sk == "sh") {
    // r(w) = offset + scale f(w), f a real SH expansion (sh.hpp): coefficients inline or one
    // voxel of a NIfTI coefficient volume.
    w.shape.kind = ShapeKind::Sh;
    ShExpansion& f = w.shape.sh;
    f.basis = shape->choice("basis", {"tournier07", "descoteaux07"}, "tournier07") == "tournier07"
                  ? ShBasis::Tournier07
                  : ShBasis::Descoteaux07;
    f.legacy = shape->boolean("legacy", false);
    w.shape.shOffset = shape->number("offset", -1e9, 1e9, 0.0, false, false, " m");
    w.shape.shScale = shape->number("scale", -1e9, 1e9, 1.0, false, false, " m");
    const bool hasInline = shape->has("coefficients"), hasFile = shape->has("file");
    if (hasInline == hasFile)
      shape->failHere("[shape] of type \"sh\" needs exactly one of shape.coefficients (an array) or "
                      "shape.file (a NIfTI coefficient volume, with shape.voxel)");
    const toml::node* src = shape->get(hasInline ? "coefficients" : "file");
    if (hasInline) {
      const auto* a = src->as_array();
      if (!a) shape->fail(*src, "shape.coefficients must be an array of numbers");
      if (a->size() > std::size_t(ShExpansion::count(kMaxShOrder)))
        shape->fail(*src, "shape.coefficients: at most " + std::to_string(ShExpansion::count(kMaxShOrder)) +
                              " (order " + std::to_string(kMaxShOrder) + ")");
      for (const auto& e : *a) {
        const auto d = e.value<double>();
        if (!d || !std::isfinite(*d)) shape->fail(e, "shape.coefficients must be finite numbers");
        f.coefficients.push_back(*d);
      }
      w.shape.shSource = "inline";
    } else {
      const auto rel = shape->string("file");
      std::filesystem::path p(*rel);
      if (p.is_relative()) p = std::filesystem::path(baseDir) / p;
      const std::string path = p.lexically_normal().string();
      std::array<int, 3> voxel{0, 0, 0};
      if (const toml::node* v = shape->get("voxel")) {
        const auto* a = v->as_array();
        if (!a || a->size() != 3) shape->fail(*v, "shape.voxel must be an array of 3 integers (i, j, k)");
        for (int k = 0; k < 3; ++k) {
          const auto i = (*a)[std::size_t(k)].value<std::int64_t>();
          if (!i || *i < 0 || *i > 1000000) shape->fail(*v, "shape.voxel must hold 3 integers >= 0");
          voxel[std::size_t(k)] = int(*i);
        }
      }
      try {
        f.coefficients = readNiftiVoxel(path, voxel);
      } catch (const Error& e) {
        shape->fail(*src, std::string("shape.file: ") + e.what());
      }
      w.shape.shSource = path + " voxel (" + std::to_string(voxel[0]) + ", " + std::to_string(voxel[1]) +
                         ", " + std::to_string(voxel[2]) + ")";
    }
    const int avail = ShExpansion::orderForCount(f.coefficients.size());
    if (avail < 0)
      shape->fail(*src, "shape: " + std::to_string(f.coefficients.size()) +
                            " coefficients is no even-order symmetric basis ((L + 1)(L + 2) / 2 for L = 0, 2, 4, ...)");
    f.order = avail;
    if (const toml::node* o = shape->get("order")) {
      const auto* i = o->as_integer();
      if (!i || i->get() < 0 || i->get() > avail || i->get() % 2 != 0)
        shape->fail(*o, "shape.order must be an even integer in [0, " + std::to_string(avail) +
                            "] (the coefficients go to order " + std::to_string(avail) + ")");
      f.order = int(i->get());
      f.coefficients.resize(std::size_t(ShExpansion::count(f.order)));
    }
    // The mean radius over the sphere (every basis has Y_0^0 = 1 / sqrt(4 pi)): the reference.
    w.shape.radiusMeters = w.shape.shOffset + w.shape.shScale * f.coefficients[0] * 0.5 / std::sqrt(std::numbers::pi);
    try {
      (void)makeShShape(w.shape);  // refuses a radius that reaches zero, with where
    } catch (const Error& e) {
      shape->fail(*shape->get("type"), e.what());
    }
    w.shape.equatorialMeters = w.shape.radiusMeters;
    shape->finish({"type", "basis", "legacy", "offset", "scale", "coefficients", "file", "voxel", "order"});
  } else {
    w.shape.kind = ShapeKind::Mesh;
    const auto relOpt = shape->string("file");
    if (!relOpt) shape->failHere("missing required key shape.file");
    const std::string rel = *relOpt;
    std::filesystem::path p(rel);
    if (p.is_relative()) p = std::filesystem::path(baseDir) / p;
    w.shape.meshPath = p.lexically_normal().string();
    w.shape.meshScale = shape->number("scale", 0, 1e9, 1.0, true);
    w.shape.meshVoxelMeters = shape->number("voxel_size", 0, 1e9, 0.0);
    try {
      const TriangleMesh m = loadMesh(w.shape.meshPath);
      w.shape.radiusMeters = meanVertexRadius(m) * w.shape.meshScale;
    } catch (const Error& e) {
      shape->fail(*shape->get("file"), std::string("shape.file: ") + e.what());
    }
    if (!(w.shape.radiusMeters > 0)) shape->fail(*shape->get("file"), "shape.file: degenerate mesh");
    w.shape.equatorialMeters = w.shape.radiusMeters;
    shape->finish({"type", "file", "scale", "voxel_size"});
    features.insert("shape:mesh");
  }
  if (w.shape.kind != ShapeKind::Mesh) features.insert("shape:" + sk);

  // Layers.
  const LayerContext ctx{w.shape.referenceRadius()};
  std::vector<PendingLayer> layers;
  if (const toml::node* ln = top.get("layers")) {
    const auto* arr = ln->as_array();
    if (!arr) top.fail(*ln, "layers must be an array of tables ([[layers]]), got " + Table::typeName(*ln));
    if (arr->size() > 64) top.fail(*ln, "layers must have at most 64 entries, got " + std::to_string(arr->size()));
    for (std::size_t i = 0; i < arr->size(); ++i) {
      const auto* lt = (*arr)[i].as_table();
      if (!lt) top.fail((*arr)[i], "layers[" + std::to_string(i) + "] must be a table");
      Table t(c, *lt, "layers[" + std::to_string(i) + "]");
      layers.push_back(readLayer(t, ctx, features));
      const std::string& nm = layers.back().info.name;
      for (std::size_t j = 0; j + 1 < layers.size(); ++j)
        if (!nm.empty() && layers[j].info.name == nm)
          t.fail(*t.get("name"), "layers[" + std::to_string(i) + "].name \"" + nm +
                                     "\" is already used by layers[" + std::to_string(j) + "]");
    }
  }
  // Masks refer to layers by name (the unmasked node of that layer).
  std::vector<NodePtr> unmasked;
  for (const auto& L : layers) unmasked.push_back(L.node);
  std::vector<NodePtr> visible;
  for (auto& L : layers) {
    if (L.masked) {
      std::vector<std::string> names;
      NodePtr m;
      for (std::size_t j = 0; j < layers.size(); ++j) {
        names.push_back(layers[j].info.name);
        if (layers[j].info.name == L.maskLayer) m = unmasked[j];
      }
      if (!m)
        c.fail(L.maskWhere, "mask.layer \"" + L.maskLayer + "\" names no layer" +
                                Table::hint(L.maskLayer, names));
      if (m == unmasked[static_cast<std::size_t>(&L - layers.data())])
        c.fail(L.maskWhere, "mask.layer \"" + L.maskLayer + "\" is the layer itself");
      L.node = makeMask(L.node, m, L.maskLow, L.maskHigh);
      L.info.description = L.node->describe() + " of " + L.info.description;
    }
    w.layers.push_back(L.info);
    if (L.info.visible) visible.push_back(L.node);
  }
  w.height = visible.empty() ? makeConstant(0.0)
             : visible.size() == 1 ? visible[0]
                                   : makeSum(visible);
  // The height graph must be usable, checked at load (so `info` refuses what a query, bake or
  // render would fail on later, without a file): a finite height and slope bound, relief below
  // the body's radius, and finite values and gradients at a spread of directions (a warp that
  // throws the lattice coordinates past what a double holds gives NaN, whatever the bounds say).
  {
    const double bound = w.height->maxAbsHeight(), slope = w.height->maxGradient();
    const double R = w.shape.radiusMeters;
    auto perLayer = [&] {
      std::string v;
      for (std::size_t i = 0; i < visible.size(); ++i)
        v += (i ? ", " : "") + std::string("layer ") + std::to_string(i + 1) + ": " + num(visible[i]->maxAbsHeight()) + " m";
      return v.empty() ? std::string() : " (" + v + ")";
    };
    if (!std::isfinite(bound) || !std::isfinite(slope))
      top.failHere("the layers' height bound is " + num(bound) + " m and slope bound " + num(slope) +
                   ": not finite; lower the amplitudes" + perLayer());
    // Bounds may be loose (a rubble pile's is 1.5 x its radius while its relief is not), so
    // only a bound far past any body is refused here; a surface that reaches the centre is
    // caught by the samples below.
    if (R > 0 && bound > 10.0 * R)
      top.failHere("the layers' height bound is " + num(bound) + " m, more than 10 times the body's radius (" +
                   num(R) + " m); lower the amplitudes" + perLayer());
    for (int i = 0; i < 64; ++i) {
      // A Fibonacci sphere: 64 directions spread over the whole body.
      const double z = 1.0 - (2.0 * i + 1.0) / 64.0, r = std::sqrt(1.0 - z * z);
      const double phi = 2.399963229728653 * i;
      const glm::dvec3 d(r * std::cos(phi), r * std::sin(phi), z);
      const HeightSample hs = w.height->eval(d);
      if (!std::isfinite(hs.value) || !std::isfinite(hs.grad.x) || !std::isfinite(hs.grad.y) || !std::isfinite(hs.grad.z))
        top.failHere("the height graph is not finite at direction (" + num(d.x) + ", " + num(d.y) + ", " + num(d.z) +
                     "): a warp or amplitude too large for double precision");
      if (std::abs(hs.value) > 1.001 * bound + 1e-9)
        top.failHere("the height graph reaches " + num(hs.value) + " m, above its own bound " + num(bound) + " m");
      if (R > 0 && hs.value <= -R)
        top.failHere("the layers reach " + num(hs.value) + " m at direction (" + num(d.x) + ", " + num(d.y) + ", " +
                     num(d.z) + "), below the body's centre (radius " + num(R) + " m); lower the amplitudes" + perLayer());
    }
  }

  if (auto s = top.number("sea_level", -1e7, 1e7, false, false, " m")) {
    w.seaLevelMeters = *s;
    features.insert("sea");
  }

  // Tiles.
  if (auto t = top.table("tiles")) {
    w.tiles.N = static_cast<int>(t->integer("N", kMinTileN, kMaxTileN, 65));
    w.tiles.pad = static_cast<int>(t->integer("padding", kMinTilePad, kMaxTilePad, 2));
    w.tiles.projection = t->choice("projection", {"gnomonic", "equiangular"}, "equiangular") ==
                                 "gnomonic"
                             ? Projection::Gnomonic
                             : Projection::EquiAngular;
    w.tiles.twist = t->choice("twist", {"fd", "zero"}, "fd") == "zero" ? TwistMode::Zero
                                                                       : TwistMode::FiniteDifference;
    w.maxLevel = static_cast<int>(t->integer("max_level", 0, kMaxTileLevel, 20));
    w.bandLimit = t->boolean("band_limit", true);
    t->finish({"N", "padding", "projection", "twist", "max_level", "band_limit"});
  }

  // Render defaults.
  if (auto r = top.table("render")) {
    if (const toml::node* s = r->get("sun")) {
      const auto* a = s->as_array();
      if (!a || a->size() != 3)
        r->fail(*s, "render.sun must be an array of 3 numbers (a direction in the body frame)");
      glm::dvec3 v;
      for (int k = 0; k < 3; ++k) {
        const auto d = (*a)[static_cast<std::size_t>(k)].value<double>();
        if (!d || !std::isfinite(*d)) r->fail(*s, "render.sun must be an array of 3 finite numbers");
        v[k] = *d;
      }
      // Scaled by its largest component first: [1e200, 1e200, 1e200] is a direction too.
      const double m = std::max({std::abs(v.x), std::abs(v.y), std::abs(v.z)});
      if (!(m > 0)) r->fail(*s, "render.sun must not be the zero vector");
      v /= m;
      w.sunDirection = v / std::sqrt(v.x * v.x + v.y * v.y + v.z * v.z);
    }
    if (auto cam = r->table("camera")) {
      w.camera.latDeg = cam->number("lat", -90, 90, 0.0, false, false, " deg");
      w.camera.lonDeg = cam->number("lon", -540, 540, 0.0, false, false, " deg");
      w.camera.altitudeMeters = cam->number("alt", -1e7, 1e12, 1e6, false, false, " m");
      w.camera.headingDeg = cam->number("heading", -360, 360, 0.0, false, false, " deg");
      w.camera.pitchDeg = cam->number("pitch", -90, 90, -90.0, false, false, " deg");
      cam->finish({"lat", "lon", "alt", "heading", "pitch"});
    }
    // The sun as azimuth (degrees clockwise from north) and elevation above the horizon at the
    // default camera's latitude and longitude.
    if (auto sl = r->table("sun_local")) {
      if (r->has("sun")) sl->failHere("give render.sun or render.sun_local, not both");
      const double az = sl->requiredNumber("azimuth", -360, 360, false, false, " deg");
      const double el = sl->requiredNumber("elevation", -90, 90, false, false, " deg");
      sl->finish({"azimuth", "elevation"});
      w.sunDirection = directionFromLocal(w.camera.latDeg, w.camera.lonDeg, az, el);
    }
    w.look.sunIlluminanceLux = r->number("sun_illuminance", 1e-3, 1e7, 120000.0, false, false, " lux");
    w.look.exposureEv100 = r->number("exposure", -10, 25, 15.0, false, false, " EV100");
    r->finish({"sun", "sun_local", "camera", "sun_illuminance", "exposure"});
  }
  readLook(top, w, features);
  top.finish({"name", "body", "shape", "layers", "sea_level", "tiles", "render", "atmosphere",
              "materials", "water"});

  w.usedFeatures.assign(features.begin(), features.end());
  std::vector<std::pair<std::string, std::string>> optional;
  for (const LayerKind* k : layerKinds())
    if (!k->label.empty()) optional.emplace_back("layer:" + k->name, k->label);
  for (const auto& [f, what] : std::initializer_list<std::pair<const char*, const char*>>{
      {"warp", "domain warp"},                {"mask", "layer masks"},
      {"sea", "sea level / water"},           {"shape:mesh", "shape model (mesh)"},
      {"shape:sh", "spherical-harmonic shape"},
      {"shape:ellipsoid", "ellipsoid base shape"},
      {"atmosphere", "atmosphere (scattering LUTs)"}, {"materials", "material rules"}})
    optional.emplace_back(f, what);
  for (const auto& [f, what] : optional)
    if (!features.count(f)) w.leftOut.push_back(what);
  return w;
}

WorldDesc loadWorld(const std::string& path) {
  // Sized before it is read: a world file is a regular file of at most 1 MiB (so /dev/zero, a
  // FIFO or a folder is refused at once, not read until memory runs out).
  constexpr std::size_t kMaxBytes = std::size_t(1) << 20;
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) throw Error(path + ": cannot open world file (no such file)");
  if (std::filesystem::is_directory(st)) throw Error(path + ": is a folder, not a world file");
  if (!std::filesystem::is_regular_file(st)) throw Error(path + ": not a regular file (a world is a .toml file)");
  std::ifstream in(path, std::ios::binary);
  if (!in) throw Error(path + ": cannot open world file");
  std::string text(kMaxBytes + 1, '\0');
  in.read(text.data(), std::streamsize(text.size()));
  text.resize(std::size_t(in.gcount()));
  if (text.size() > kMaxBytes) throw Error(path + ": world file larger than 1 MiB");
  return parseWorld(text, path, std::filesystem::path(path).parent_path().string());
}

}  // namespace regolith::terrain
