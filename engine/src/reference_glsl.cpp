#include "regolith/engine/reference_glsl.hpp"

#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>
#include <utility>
#include <vector>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/layer_glsl.hpp"
#include "regolith/terrain/layer_kinds.hpp"

namespace regolith::engine {

using terrain::FbmSpec;
using terrain::HeightNode;
using terrain::NodeSpec;

namespace {

const auto& lf = terrain::GlslWriter::d;
const auto& fl = terrain::GlslWriter::f;

struct Gen final : terrain::GlslWriter {
  std::ostringstream out;
  int next = 0;
  std::vector<std::pair<std::string, std::string>> helpers;  // name, code: each once, in order

  void helper(const std::string& name, const std::string& code) override {
    for (const auto& h : helpers)
      if (h.first == name) return;
    helpers.emplace_back(name, code);
  }

  std::string fbmField(const FbmSpec& s, double amp) override {
    const std::string name = "node" + std::to_string(next++);
    std::ostringstream os;
    os << "vec4 " << name << "(dvec3 x) {\n  vec4 n, acc = vec4(0.0);\n";
    octaves(os, s, [&](int, const std::string& n, double w, double k) {
      os << "  acc += vec4(" << fl(w) << " * " << n << ".x, " << fl(w * k) << " * " << n << ".yzw);\n";
    });
    os << "  return " << fl(amp) << " * acc;\n}\n";
    out << os.str();
    return name;
  }

  std::string emit(const HeightNode& node) {
    const NodeSpec sp = node.spec();
    const auto kids = node.children();
    std::vector<std::string> c;
    for (const HeightNode* k : kids) c.push_back(emit(*k));
    const std::string name = "node" + std::to_string(next++);
    std::ostringstream os;
    os << "vec4 " << name << "(dvec3 x) {\n";
    if (sp.layer) {  // a leaf layer: its kind's GLSL twin (terrain/src/layers/)
      if (!sp.layer->glsl)
        throw Error("method \"reference\": layer kind \"" + sp.layer->name + "\" has no GPU port (use a tile method)");
      sp.layer->glsl(sp, *this, os);
      os << "}\n";
      out << os.str();
      return name;
    }
    switch (sp.kind) {
      case NodeSpec::Kind::Warp: {
        const std::string g0 = fbmField(sp.fbm[0], 1.0), g1 = fbmField(sp.fbm[1], 1.0),
                          g2 = fbmField(sp.fbm[2], 1.0);
        os << "  vec4 a = " << g0 << "(x), b = " << g1 << "(x), c = " << g2 << "(x);\n"
           << "  dvec3 q = x + " << lf(sp.amplitude) << " * dvec3(a.x, b.x, c.x);\n"
           << "  vec4 f = " << c[0] << "(q);\n"
           << "  float s = " << fl(sp.amplitude) << ";\n"
           << "  return vec4(f.x, f.yzw + s * (f.y * a.yzw + f.z * b.yzw + f.w * c.yzw));\n";
        break;
      }
      case NodeSpec::Kind::Sum:
        os << "  return vec4(0.0)";
        for (const auto& k : c) os << " + " << k << "(x)";
        os << ";\n";
        break;
      case NodeSpec::Kind::Affine:
        os << "  vec4 v = " << c[0] << "(x);\n  return vec4(" << fl(sp.scale) << " * v.x + "
           << fl(sp.constant) << ", " << fl(sp.scale) << " * v.yzw);\n";
        break;
      case NodeSpec::Kind::Mask:
        os << "  vec4 v = " << c[0] << "(x), m = " << c[1] << "(x);\n"
           << "  float u = (m.x - " << fl(sp.low) << ") / " << fl(sp.high - sp.low) << ";\n"
           << "  float S = 0.0, dS = 0.0;\n"
           << "  if (u >= 1.0) S = 1.0; else if (u > 0.0) { S = smoothStep7(u); float v = u * (1.0 - u); "
              "dS = 140.0 * v * v * v / "
           << fl(sp.high - sp.low) << "; }\n"
           << "  return vec4(v.x * S, S * v.yzw + (v.x * dS) * m.yzw);\n";
        break;
      default:
        throw Error("method \"reference\": this height graph has a node without a GPU port");
    }
    os << "}\n";
    out << os.str();
    return name;
  }
};



}  // namespace

std::string generateReferenceGlsl(const terrain::Body& body) {
  const auto& w = body.desc();
  if (w.shape.kind == terrain::ShapeKind::Mesh)
    throw Error("method \"reference\": shape-model bodies have no direct GPU evaluation (use a tile method)");
  if (w.shape.kind == terrain::ShapeKind::Sh)
    throw Error("method \"reference\": spherical-harmonic shapes have no GPU evaluation yet (use a tile method)");
  Gen g;
  const std::string root = g.emit(*w.height);
  std::ostringstream os;
  os << "// Generated for world \"" << w.name << "\": only the layers it declares.\n";
  for (const auto& h : g.helpers) os << h.second;
  os << g.out.str();
  os << "vec4 heightGraph(dvec3 x) { return " << root << "(x); }\n";
  if (w.shape.kind == terrain::ShapeKind::Ellipsoid) {
    const double a = w.shape.equatorialMeters, c = a * (1 - w.shape.flattening);
    const double e2 = w.shape.flattening * (2 - w.shape.flattening);
    const double kappa = 1 / (c * c) - 1 / (a * a);
    os << "double baseRadius(dvec3 w, out vec3 gradS) {\n"
       << "  double r0 = " << lf(c) << " / sqrt(1.0 - " << lf(e2) << " * (1.0 - w.z * w.z));\n"
       << "  gradS = vec3(-" << lf(kappa) << " * w.z * r0 * r0 * r0 * (dvec3(0, 0, 1) - w.z * w));\n"
       << "  return r0;\n}\n";
  } else {
    os << "double baseRadius(dvec3 w, out vec3 gradS) { gradS = vec3(0.0); return "
       << lf(w.shape.radiusMeters) << "; }\n";
  }
  return os.str();
}

}  // namespace regolith::engine
