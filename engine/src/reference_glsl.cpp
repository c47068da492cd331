#include "regolith/engine/reference_glsl.hpp"

#include <cmath>
#include <cstdio>
#include <functional>
#include <sstream>

#include "regolith/terrain/error.hpp"

namespace regolith::engine {

using terrain::FbmSpec;
using terrain::HeightNode;
using terrain::NodeSpec;

namespace {

std::string lf(double v) {  // a double literal
  char b[64];
  std::snprintf(b, sizeof b, "%.17glf", v);
  std::string s = b;
  if (s.find_first_of(".e") == std::string::npos) s.insert(s.size() - 2, ".0");
  return s;
}
std::string fl(double v) {  // a float literal
  char b[64];
  std::snprintf(b, sizeof b, "%.9g", v);
  std::string s = b;
  if (s.find_first_of(".e") == std::string::npos) s += ".0";
  return s;
}

const char* noiseFn(terrain::NoiseBasis b) {
  return b == terrain::NoiseBasis::Perlin ? "perlinGrad" : "simplexGrad";
}

// Emits one octave loop, unrolled: `body` gets (n, weight, k) per octave as GLSL expressions.
void octaves(std::ostringstream& os, const FbmSpec& s,
             const std::function<void(int, const std::string&, double, double)>& body) {
  double k = s.k0, w = 1.0;
  for (int i = 0; i < s.octaves; ++i) {
    const glm::dvec3 o = terrain::octaveOffset(s.seed, i);
    os << "  n = " << noiseFn(s.basis) << "(" << terrain::octaveSeed(s.seed, i) << "u, " << lf(k)
       << " * x + dvec3(" << lf(o.x) << ", " << lf(o.y) << ", " << lf(o.z) << "));\n";
    body(i, "n", terrain::octaveWeight(s, i, w), k);
    k *= s.lacunarity;
    w *= s.gain;
  }
}

struct Gen {
  std::ostringstream out;
  int next = 0;
  bool craterHelper = false;

  std::string fbmField(const FbmSpec& s, double amp) {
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
    switch (sp.kind) {
      case NodeSpec::Kind::Fbm: {
        out << "";  // fbmField emits its own function; call it
        const std::string f = fbmField(sp.fbm[0], sp.amplitude);
        os << "  return " << f << "(x);\n";
        break;
      }
      case NodeSpec::Kind::Billow:
        os << "  vec4 n, acc = vec4(0.0);\n";
        octaves(os, sp.fbm[0], [&](int, const std::string& n, double w, double k) {
          os << "  acc += vec4(" << fl(w) << " * (2.0 * smoothAbs(" << n << ".x) - 1.0), "
             << fl(2.0 * w * k) << " * smoothAbsSlope(" << n << ".x) * " << n << ".yzw);\n";
        });
        os << "  return " << fl(sp.amplitude) << " * acc;\n";
        break;
      case NodeSpec::Kind::Ridged:
        os << "  vec4 n, acc = vec4(0.0);\n  float weight = 1.0; vec3 gw = vec3(0.0);\n";
        octaves(os, sp.fbm[0], [&](int, const std::string& n, double w, double k) {
          os << "  { float a = " << fl(sp.offset) << " - smoothAbs(" << n << ".x);\n"
             << "    vec3 ga = -smoothAbsSlope(" << n << ".x) * " << fl(k) << " * " << n << ".yzw;\n"
             << "    float s = a * a * weight; vec3 gs = (2.0 * a * weight) * ga + (a * a) * gw;\n"
             << "    acc += " << fl(w) << " * vec4(s, gs);\n"
             << "    float wn = s * " << fl(sp.ridgeGain) << ";\n"
             << "    if (wn >= 1.0) { weight = 1.0; gw = vec3(0.0); }\n"
             << "    else { weight = wn * (2.0 - wn); gw = (2.0 - 2.0 * wn) * " << fl(sp.ridgeGain)
             << " * gs; } }\n";
        });
        os << "  return " << fl(sp.amplitude) << " * acc;\n";
        break;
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
      case NodeSpec::Kind::Craters: {
        craterHelper = true;
        const auto& p = sp.craters;
        os << "  vec4 acc = vec4(0.0);\n";
        for (int j = 0; j < p.classes; ++j) {
          const double rmax = p.maxRadiusMeters / std::ldexp(1.0, j);
          const double k = sp.radius / (2.0 * p.ejectaReach * rmax);
          const std::uint32_t seed = terrain::octaveSeed(p.seed ^ 0xC3A7E125u, j);
          const double weight = j == p.classes - 1 ? sp.lastClassFade : 1.0;
          os << "  acc += " << fl(weight) << " * craterClass(x, " << lf(k) << ", " << seed << "u, " << lf(rmax) << ", "
             << fl(p.density) << ", " << fl(std::pow(0.5, p.powerLawSlope)) << ", "
             << fl(p.powerLawSlope) << ", " << fl(p.ejectaReach) << ", " << fl(p.depthRatio) << ", "
             << fl(p.rimRatio) << ", " << lf(sp.radius) << ");\n";
        }
        os << "  return acc;\n";
        break;
      }
      case NodeSpec::Kind::Terrace: {
        // terrain/src/layers/terrace.cpp: H = A T(n), grad H = A S7'(frac(s n)) grad n.
        const std::string f = fbmField(sp.fbm[0], 1.0);
        os << "  vec4 n = " << f << "(x);\n"
           << "  float su = " << fl(sp.steps) << " * n.x, m = floor(su), t = su - m, om = 1.0 - t;\n"
           << "  float dT = 140.0 * t * t * t * om * om * om;\n"
           << "  return vec4(" << fl(sp.amplitude) << " * (m + smoothStep7(t)) / " << fl(sp.steps) << ", "
           << fl(sp.amplitude) << " * dT * n.yzw);\n";
        break;
      }
      case NodeSpec::Kind::Constant:
        os << "  return vec4(" << fl(sp.constant) << ", 0.0, 0.0, 0.0);\n";
        break;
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
      case NodeSpec::Kind::Eroded: {
        // terrain/src/layers/fractal.cpp ErodedNode::eval: D sums the octaves' raw gradients, K = dD/dx.
        const FbmSpec& f = sp.fbm[0];
        if (f.basis != terrain::NoiseBasis::Perlin)
          throw Error("method \"reference\": eroded fBm on simplex noise has no GPU port yet (use a tile method)");
        // One loop over constant tables (not unrolled): the octave body with its Hessian is
        // large, and an unrolled copy per octave makes the driver's compile take minutes.
        std::ostringstream seeds, ks, offs, ws;
        double k = f.k0, w = 1.0;
        for (int i = 0; i < f.octaves; ++i) {
          const glm::dvec3 o = terrain::octaveOffset(f.seed, i);
          const char* sep = i ? ", " : "";
          seeds << sep << terrain::octaveSeed(f.seed, i) << "u";
          ks << sep << lf(k);
          offs << sep << "dvec3(" << lf(o.x) << ", " << lf(o.y) << ", " << lf(o.z) << ")";
          ws << sep << fl(terrain::octaveWeight(f, i, w));
          k *= f.lacunarity;
          w *= f.gain;
        }
        const std::string no = std::to_string(f.octaves);
        os << "  const uint seeds[" << no << "] = uint[" << no << "](" << seeds.str() << ");\n"
           << "  const double ks[" << no << "] = double[" << no << "](" << ks.str() << ");\n"
           << "  const dvec3 offs[" << no << "] = dvec3[" << no << "](" << offs.str() << ");\n"
           << "  const float ws[" << no << "] = float[" << no << "](" << ws.str() << ");\n"
           << "  vec3 D = vec3(0.0); mat3 K = mat3(0.0); mat3 H; vec4 acc = vec4(0.0);\n"
           << "  for (int i = 0; i < " << no << "; ++i) {\n"
           << "    vec4 n = perlinHess(seeds[i], ks[i] * x + offs[i], H);\n"
           << "    float k = float(ks[i]);\n"
           << "    D += n.yzw; K += k * H;\n"
           << "    float den = 1.0 + " << fl(sp.erosion) << " * dot(D, D);\n"
           << "    acc += ws[i] * vec4(n.x / den, (k / den) * n.yzw - (2.0 * " << fl(sp.erosion)
           << " * n.x / (den * den)) * (K * D));\n"
           << "  }\n";
        os << "  return " << fl(sp.amplitude) << " * acc;\n";
        break;
      }
      default:
        throw Error("method \"reference\": this height graph has a node without a GPU port");
    }
    os << "}\n";
    out << os.str();
    return name;
  }
};

const char* kCraterHelper = R"(
// One crater size class (terrain/src/layers/craters.cpp CraterNode::addClass), value and gradient.
float craterUnit(uint h) { return float(h >> 8) * (1.0 / 16777216.0); }
vec4 craterClass(dvec3 x, double k, uint seed, double rmax, float density, float lo, float slope,
                 float qe, float depthRatio, float rimRatio, double R) {
  dvec3 p = k * x;
  dvec3 c0 = floor(p - 0.5);
  vec4 acc = vec4(0.0);
  for (int dz = 0; dz <= 1; ++dz)
  for (int dy = 0; dy <= 1; ++dy)
  for (int dx = 0; dx <= 1; ++dx) {
    dvec3 cc = c0 + dvec3(dx, dy, dz);
    Cell cell = cellOf(cc);
    uint h0 = latticeHash(seed, cell);
    if (craterUnit(h0) >= density) continue;
    uint h1 = latticeHash(h0, cell), h2 = latticeHash(h1, cell), h3 = latticeHash(h2, cell),
         h4 = latticeHash(h3, cell);
    dvec3 pc = cc + dvec3(craterUnit(h1), craterUnit(h2), craterUnit(h3));
    float u = craterUnit(h4);
    double rmin = 0.5 * rmax;
    double r = rmin * double(pow(1.0 - u * (1.0 - lo), -1.0 / slope));
    double rho = k * 2.0 * double(sin(float(r / (2.0 * R))));
    vec3 d = vec3(p - pc);
    float q2 = float(dot(p - pc, p - pc) / (rho * rho));
    if (q2 >= qe * qe) continue;
    float D = depthRatio * 2.0 * float(r), Hr = rimRatio * 2.0 * float(r);
    float kr = float(k / (rho * rho));
    if (q2 <= 1.0) {
      float a = 1.0 - q2, a2 = a * a;
      acc += vec4(Hr - (Hr + D) * a2 * a2, (kr * 8.0 * (Hr + D) * a2 * a) * d);
    } else {
      float q = sqrt(q2);
      float t = (q - 1.0) / (qe - 1.0), om = 1.0 - t;
      float dE = -140.0 * t * t * t * om * om * om;
      acc += vec4(Hr * (1.0 - smoothStep7(t)), (kr * Hr * dE / ((qe - 1.0) * q)) * d);
    }
  }
  return acc;
}
)";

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
  if (g.craterHelper) os << kCraterHelper;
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
