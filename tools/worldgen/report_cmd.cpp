// `worldgen report`: error against run time, every method side by side (docs/report/README.md).
//
// For each world, view and N: the same tiles (chosen once per view) are rendered with each method
// and with the reference (the height graph evaluated per ray step on the GPU, or cast on the CPU
// with the raymarcher's own march where the graph or the shape has no GPU port). Image PSNR
// compares shaded images over the pixels where both agree on hit or miss (the flips are counted
// apart); a shading-only PSNR shades the reference's hit points with each method's normal. Height
// and normal errors are measured on the visible surface points (the reference render's hit
// directions), by the CPU samplers (the same code as the shader's, agreeing to 1e-5, tests/gpu):
// interpolation against what the tiles hold (Source::function), truncation (that against the full
// graph) and total. A fixed-function convergence study fits orders per method; SH glyph worlds
// also get the paper's Figs. 1, 2 and 5.
#include "report_cmd.hpp"

#include "regolith/tools/images.hpp"

#include <array>
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <memory>
#include <numbers>
#include <optional>
#include <random>
#include <set>
#include <sstream>

#include <OpenImageIO/imageio.h>
#include <glm/geometric.hpp>
#include <tbb/parallel_for.h>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;
namespace fs = std::filesystem;

namespace {

using Clock = std::chrono::steady_clock;

void savePng(const std::string& path, int w, int h, const std::vector<std::uint32_t>& rgba) {
  tools::writeRgb8(path, w, h, rgba);
}

// PSNR of two RGBA8 images over the pixels where `use` is set (all when empty).
double psnr(const std::vector<std::uint32_t>& a, const std::vector<std::uint32_t>& b,
            const std::vector<bool>& use = {}) {
  double se = 0;
  std::size_t count = 0;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (!use.empty() && !use[i]) continue;
    ++count;
    for (int c = 0; c < 3; ++c) {
      const double d = double((a[i] >> (8 * c)) & 255u) - double((b[i] >> (8 * c)) & 255u);
      se += d * d;
    }
  }
  const double mse = se / (3.0 * double(std::max<std::size_t>(count, 1)));
  return mse <= 0 ? INFINITY : 10.0 * std::log10(255.0 * 255.0 / mse);
}

// Hit/miss agreement of two renders with aux (distance > 0: ground): the pixels that flip, and
// the mask of those that do not.
int countFlips(const RenderImage& a, const RenderImage& b, std::vector<bool>* agree) {
  int flips = 0;
  if (agree) agree->assign(a.aux.size(), true);
  for (std::size_t i = 0; i < a.aux.size() && i < b.aux.size(); ++i)
    if ((a.aux[i].w > 0) != (b.aux[i].w > 0)) {
      ++flips;
      if (agree) (*agree)[i] = false;
    }
  return flips;
}

// Angle between unit vectors, accurate for tiny angles (acos of a dot product is not).
double angleBetween(const glm::dvec3& a, const glm::dvec3& b) {
  return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

// The reference for worlds whose height graph has no GPU port (eroded fBm, shape models): every
// pixel's ray cast on the CPU against direct evaluation, shaded with the raymarcher's own formulas
// (shaders/raymarch.glsl: sky, terrain colour, diffuse + specular, the sea on the base ellipsoid).
// aux.w is the hit distance (-1: sky), like the GPU reference's.
glm::dvec3 mixv(const glm::dvec3& a, const glm::dvec3& b, double t) { return a + (b - a) * t; }
double smooth(double e0, double e1, double x) {
  const double t = std::clamp((x - e0) / (e1 - e0), 0.0, 1.0);
  return t * t * (3 - 2 * t);
}
// The raymarcher's terrain shading (shaders/raymarch.glsl) in double: linear colour of a surface
// point with normal n seen along d, the sun towards L.
glm::dvec3 shadeTerrain(const glm::dvec3& n, const glm::dvec3& position, double radius, double R,
                        double shellMax, const glm::dvec3& L, const glm::dvec3& d) {
  const double ambient = 0.08;
  const glm::dvec3 w = glm::normalize(position);
  const double slope = 1.0 - std::clamp(glm::dot(n, w), 0.0, 1.0);
  const double relief = std::max(shellMax - R, 1e-3);
  const double hn = (radius - R) / relief, sl = std::sqrt(slope * 2.0);
  const glm::dvec3 soil(0.32, 0.29, 0.26), rock(0.20, 0.19, 0.185), high(0.55, 0.55, 0.58);
  const glm::dvec3 base = mixv(soil, rock, smooth(0.15, 0.45, sl));
  const glm::dvec3 albedo = mixv(base, high, smooth(0.6, 1.0, hn) * (1.0 - smooth(0.3, 0.6, sl)));
  const double diff = std::max(glm::dot(n, L), 0.0);
  const double spec = std::pow(std::max(glm::dot(n, glm::normalize(L - d)), 0.0), 48.0) * 0.25;
  return albedo * (ambient + diff) + glm::dvec3(glm::dot(n, L) >= 0 ? spec : 0.0);
}

// Display value of a linear colour channel (the images' gamma), before 8-bit quantisation.
double display(double c) { return std::pow(std::clamp(c, 0.0, 1.0), 1.0 / 2.2); }

// The reference cast on the CPU, marching as `march` (the methods' settings: size, stopping
// tolerance, step cap, over-relaxation) does with the tiles' bounds shellMax and lambda.
RenderImage cpuReference(const Body& b, const Camera& cam, const RenderSettings& march, double shellMax,
                         double lambda) {
  const int W = march.width, H = march.height;
  const auto& wd = b.desc();
  const glm::dvec3 L = glm::normalize(wd.sunDirection);
  const double ambient = 0.08, R = b.referenceRadius();
  const glm::dvec3 fw = glm::normalize(cam.forward), right = glm::normalize(glm::cross(fw, cam.up)),
                   up = glm::cross(right, fw);
  const double tanY = std::tan(0.5 * cam.fovYDeg * std::numbers::pi / 180.0), aspect = double(W) / H;
  std::vector<glm::dvec3> origins(std::size_t(W) * H, cam.position), dirs(origins.size());
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      const double nx = ((x + 0.5) / W * 2 - 1), ny = ((y + 0.5) / H * 2 - 1);
      dirs[std::size_t(y) * W + x] = glm::normalize(fw + nx * tanY * aspect * right - ny * tanY * up);
    }
  std::vector<std::optional<RayHit>> hits(dirs.size());
  // The methods' stopping rule and step cap, so the reference and the methods agree on what is
  // ground and what is sky.
  MarchRule rule;
  rule.footprint = march.hitFraction * 2.0 * tanY / H;
  rule.maxSteps = march.maxSteps;
  rule.relaxation = march.relaxation;
  rule.slope = std::sqrt(std::max(lambda * lambda - 1.0, 0.0));  // the renderer's bound for these tiles
  rule.withSea = true;
  b.raycastBatch(origins.data(), dirs.data(), dirs.size(), Source::direct(), hits.data(), rule);
  const bool ell = wd.shape.kind == ShapeKind::Ellipsoid;
  const double ea = ell ? wd.shape.equatorialMeters : R, ec = ell ? ea * (1.0 - wd.shape.flattening) : R;
  RenderImage img;
  img.width = W;
  img.height = H;
  img.rgba.resize(dirs.size());
  img.aux.assign(dirs.size(), glm::vec4(0, 0, 0, -1));
  img.steps.assign(dirs.size(), 0);
  for (std::size_t i = 0; i < dirs.size(); ++i) {
    const glm::dvec3 d = dirs[i];
    const double s = std::max(glm::dot(d, L), 0.0);
    glm::dvec3 c = glm::dvec3(0.02, 0.03, 0.06) + glm::dvec3(1.0, 0.9, 0.7) * std::pow(s, 800.0) * 4.0;
    const auto& h = hits[i];
    double tHit = h && !h->startedInside ? h->distance : -1;
    if (h) img.steps[i] = std::uint32_t(h->steps);
    // The sea is part of the marched surface (MarchRule::withSea): a hit whose terrain lies
    // below the sea there is sea, with the normal of the sea ellipsoid.
    double tSea = -1;
    glm::dvec3 seaN(0);
    if (h && !h->startedInside && wd.seaLevelMeters) {
      const glm::dvec3 X = cam.position + h->distance * d;
      if (b.seaRadius(glm::normalize(X)) > h->surface.radiusMeters) {
        const double sa = ea + *wd.seaLevelMeters, sc = ec + *wd.seaLevelMeters;
        const glm::dvec3 k(1.0, 1.0, sa / sc);
        tSea = h->distance;
        seaN = glm::normalize(X * k * k);
      }
    }
    if (h && h->startedInside) {
      c = glm::dvec3(0.01);
      img.aux[i] = glm::vec4(glm::vec3(-d), 0.0f);
    } else if (tSea >= 0) {
      const double diff = std::max(glm::dot(seaN, L), 0.0);
      const glm::dvec3 rl = -L - 2.0 * glm::dot(-L, seaN) * seaN;  // reflect(-L, n)
      const double spec = std::pow(std::max(glm::dot(rl, -d), 0.0), 120.0);
      c = glm::dvec3(0.02, 0.08, 0.18) * (ambient + diff) + glm::dvec3(0.6) * spec;
      img.aux[i] = glm::vec4(glm::vec3(seaN), float(tSea));
    } else if (tHit >= 0) {
      const glm::dvec3 n = h->surface.normal;
      c = shadeTerrain(n, h->surface.position, h->surface.radiusMeters, R, shellMax, L, d);
      img.aux[i] = glm::vec4(glm::vec3(n), float(tHit));
    }
    std::uint32_t px = 255u << 24;
    for (int k = 0; k < 3; ++k)
      px |= std::uint32_t(display(c[k]) * 255.0 + 0.5) << (8 * k);
    img.rgba[i] = px;
  }
  return img;
}

struct View {
  std::string name;
  double lat, lon, altFrac, heading, pitch;  // altitude as a fraction of the radius
};

std::vector<View> viewsFor(const Body& b, const std::vector<std::string>& names) {
  const auto& c = b.desc().camera;
  // Sub-solar point, for the specular view: look at it from 25 degrees away.
  const glm::dvec3 s = b.desc().sunDirection;
  const double sLat = std::asin(std::clamp(s.z, -1.0, 1.0)) * 180 / std::numbers::pi;
  const double sLon = std::atan2(s.y, s.x) * 180 / std::numbers::pi;
  std::map<std::string, View> all = {
      {"orbit", {"orbit", c.latDeg, c.lonDeg, 2.5, 0, -90}},
      {"mid", {"mid", c.latDeg, c.lonDeg, 0.05, 30, -35}},
      {"low", {"low", c.latDeg, c.lonDeg, 2e-3, 60, -12}},
      {"grazing", {"grazing", c.latDeg, c.lonDeg, 3e-4, 90, -1.5}},
      {"corner", {"corner", 35.2643896828, 45.0, 0.03, 0, -70}},
      {"pole", {"pole", 89.0, 0.0, 0.03, 180, -70}},
      {"specular", {"specular", std::clamp(sLat - 25.0, -89.0, 89.0), sLon, 0.15, 0, -65}}};
  std::vector<View> v;
  for (const auto& n : names) {
    auto it = all.find(n);
    if (it == all.end())
      throw Error("--views: unknown view \"" + n + "\" (orbit, mid, low, grazing, corner, pole, specular)");
    v.push_back(it->second);
  }
  return v;
}

// A view's camera. On a sphere or an ellipsoid: geodetic, at the view's altitude above the surface
// point below it, in that point's east-north-up frame. On a shape model (a mesh, far from its
// reference sphere: a contact binary's neck or ends are tilted by tens of degrees), the frame is
// the surface's own: up is the surface normal averaged over a patch about the view's altitude
// across (so a boulder does not tilt the view), north the body axis projected onto the tangent
// plane, and the camera stands above the surface point along that up, so a grazing view looks
// along the ground instead of off into space.
Camera viewCamera(const Body& b, const View& v) {
  const double R = b.referenceRadius();
  const SurfacePoint p0 = b.surfaceAtLatLon(v.lat, v.lon, Source::direct());
  if (b.desc().shape.kind != ShapeKind::Mesh)
    return cameraFromGeodetic(b, v.lat, v.lon, p0.geodeticHeightMeters + v.altFrac * R, v.heading, v.pitch);
  const glm::dvec3 w = p0.direction;
  const glm::dvec3 ax = std::abs(w.z) < 0.9 ? glm::dvec3(0, 0, 1) : glm::dvec3(1, 0, 0);
  const glm::dvec3 t1 = glm::normalize(glm::cross(ax, w)), t2 = glm::cross(w, t1);
  // The patch: two rings of 8 directions at angular radii 0.5 and 1 x the patch radius.
  const double patch = std::clamp(std::max(v.altFrac, 0.02), 0.02, 0.3);
  glm::dvec3 up = p0.normal;
  for (int ring = 1; ring <= 2; ++ring)
    for (int i = 0; i < 8; ++i) {
      const double a = 2 * std::numbers::pi * i / 8, r = 0.5 * ring * patch;
      const glm::dvec3 d = glm::normalize(w + r * (std::cos(a) * t1 + std::sin(a) * t2));
      up += b.surfaceAt(d, Source::direct()).normal;
    }
  up = glm::normalize(up);
  glm::dvec3 north = glm::dvec3(0, 0, 1) - up.z * up;
  if (glm::length(north) < 1e-6) north = glm::dvec3(1, 0, 0) - up.x * up;
  north = glm::normalize(north);
  const glm::dvec3 east = glm::cross(north, up);
  const double k = std::numbers::pi / 180.0, h = v.heading * k, pt = v.pitch * k;
  const glm::dvec3 horiz = std::sin(h) * east + std::cos(h) * north;
  Camera c;
  c.position = p0.position + v.altFrac * R * up;
  c.forward = glm::normalize(std::cos(pt) * horiz + std::sin(pt) * up);
  c.up = glm::normalize(-std::sin(pt) * horiz + std::cos(pt) * up);
  return c;
}

// The deepest tile of the set containing w.
std::optional<TileKey> findKey(const std::set<std::uint64_t>& set, Projection pr,
                               const glm::dvec3& w, int maxLevel) {
  for (int L = maxLevel; L >= 0; --L) {
    const TileKey k = tileContaining(pr, w, L);
    if (set.count(k.pack())) return k;
  }
  return std::nullopt;
}

// Height and normal error statistics over the visible points.
struct ErrStats {
  double hRms = 0, hMax = 0, nMean = 0, nP95 = 0, nMax = 0;  // metres; degrees
};
struct ErrAcc {
  double hs = 0, hmax = 0;
  std::vector<double> n;
  void add(double dh, double nDeg) {
    hs += dh * dh;
    hmax = std::max(hmax, std::abs(dh));
    n.push_back(nDeg);
  }
  ErrStats done() {
    ErrStats e;
    if (n.empty()) return e;
    std::sort(n.begin(), n.end());
    double sum = 0;
    for (double v : n) sum += v;
    e.hRms = std::sqrt(hs / double(n.size()));
    e.hMax = hmax;
    e.nMean = sum / double(n.size());
    e.nP95 = n[std::size_t(0.95 * double(n.size() - 1))];
    e.nMax = n.back();
    return e;
  }
};

struct Row {
  std::string world, view, method, variant;
  int N;
  double psnr;       // shaded image against the reference image, pixels where both agree on hit/miss
  int flips;         // pixels that are sky in one image and ground in the other
  double psnrShade;  // the reference's hit points shaded with this method's normal (float, no quantisation)
  ErrStats total;    // against the full height graph
  ErrStats interp;   // against the function the tiles hold (Body::tileFunction(level))
  ErrStats trunc;    // that function against the full graph (the same for every method)
  double gpuMs, cpuNs;
  int reads;
  double bytesPerFace;
  double stepsMean;
  double bakeMs = 0;  // wall ms per tile to produce this variant's tiles (0: not produced)
};

int texelReads(RenderMethod m) {  // per value + gradient (finite differences: 5 evaluations)
  switch (m) {
    case RenderMethod::Nearest: return 5;
    case RenderMethod::Bilinear: return 20;
    case RenderMethod::Bicubic: return 80;
    case RenderMethod::FastBicubic: return 80;  // 4 bilinear taps each; 4 texels per tap on lavapipe
    case RenderMethod::Hermite: return 4;
    default: return 0;
  }
}

double cpuNsPerSample(const HermiteTile& t, SampleMethod m) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  std::vector<glm::dvec2> pts(20000);
  for (auto& p : pts) p = {u(rng), u(rng)};
  double sink = 0;
  const auto t0 = Clock::now();
  for (const auto& p : pts) sink += sampleTile(t, m, p, true).hs;
  const double ns = std::chrono::duration<double, std::nano>(Clock::now() - t0).count();
  if (sink == 1234.5) std::printf(" ");
  return ns / double(pts.size());
}

// The error-against-time front: the rows (indices) no other row beats in both GPU time and error.
std::vector<std::size_t> paretoFront(const std::vector<Row>& rows, const std::vector<std::size_t>& idx,
                                     const std::function<double(const Row&)>& err) {
  std::vector<std::size_t> front;
  for (std::size_t i : idx) {
    bool dominated = false;
    for (std::size_t j : idx) {
      if (i == j) continue;
      const Row &a = rows[j], &b = rows[i];
      if (a.gpuMs <= b.gpuMs && err(a) <= err(b) && (a.gpuMs < b.gpuMs || err(a) < err(b))) {
        dominated = true;
        break;
      }
    }
    if (!dominated) front.push_back(i);
  }
  std::sort(front.begin(), front.end(), [&](std::size_t x, std::size_t y) { return rows[x].gpuMs < rows[y].gpuMs; });
  return front;
}

// The standard rows of the methods (not the reference) for one world and view.
std::vector<std::size_t> methodRows(const std::vector<Row>& rows, const std::string& wv) {
  std::vector<std::size_t> idx;
  for (std::size_t i = 0; i < rows.size(); ++i)
    if (rows[i].world + "_" + rows[i].view == wv && rows[i].variant == "standard" &&
        rows[i].method.rfind("reference", 0) != 0)
      idx.push_back(i);
  return idx;
}

double totalNormal(const Row& r) { return r.total.nMean; }
double totalHeight(const Row& r) { return r.total.hRms; }
double interpNormal(const Row& r) { return r.interp.nMean; }
double interpHeight(const Row& r) { return r.interp.hRms; }

// The plot command's clauses, one per method's data block (block i of the data file; the
// reference's blocks are counted but not drawn), joined by ", ".
void plotMethods(const std::set<std::string>& methods,
                 const std::function<void(int, const std::string&)>& clause, std::ostream& gp) {
  int i = 0;
  bool first = true;
  for (const auto& m : methods) {
    if (m.rfind("reference", 0) != 0) {
      if (!first) gp << ", ";
      clause(i, m);
      first = false;
    }
    ++i;
  }
}

void writePlots(const std::string& dir, const std::vector<Row>& rows) {
  // Data files for gnuplot, one per view (error against time, with the front) and PSNR against
  // N per method.
  std::set<std::string> views;
  for (const auto& r : rows) views.insert(r.world + "_" + r.view);
  std::ofstream gp(dir + "/plots.gp");
  gp << "set terminal pngcairo size 1400,560 noenhanced\nset grid\nset key top left\n";
  for (const auto& v : views) {
    // The methods with standard rows in this view only: gnuplot does not count an empty data
    // block, so a method missing here would shift every later index.
    std::set<std::string> methods;
    for (const auto& r : rows)
      if (r.world + "_" + r.view == v && r.variant == "standard") methods.insert(r.method);
    // Interpolation error (against the function the tiles hold): what the method itself costs.
    // The total error is mostly truncation where band limiting drops detail, the same for every
    // method, so its plot would show the band limit, not the methods.
    const std::string dat = dir + "/ert_" + v + ".dat";
    std::ofstream d(dat);
    for (const auto& m : methods) {
      d << "# " << m << "\n";
      for (const auto& r : rows)
        if (r.world + "_" + r.view == v && r.method == m && r.variant == "standard")
          d << r.gpuMs << " " << r.interp.nMean << " " << r.N << " " << r.interp.hRms << "\n";
      d << "\n\n";
    }
    d << "# front: interpolation normal error\n";
    for (std::size_t i : paretoFront(rows, methodRows(rows, v), interpNormal))
      d << rows[i].gpuMs << " " << rows[i].interp.nMean << "\n";
    d << "\n\n# front: interpolation height RMS\n";
    for (std::size_t i : paretoFront(rows, methodRows(rows, v), interpHeight))
      d << rows[i].gpuMs << " " << rows[i].interp.hRms << "\n";
    d << "\n\n";
    // A log axis needs a positive error: a view that sees no surface has none, and gnuplot would
    // stop the whole script at its plot ("all points y value undefined").
    bool positiveN = false, positiveH = false;
    for (std::size_t i : methodRows(rows, v)) {
      positiveN = positiveN || rows[i].interp.nMean > 0;
      positiveH = positiveH || rows[i].interp.hRms > 0;
    }
    gp << "set output '" << dir << "/error_vs_time_" << v << ".png'\n"
       << "set multiplot layout 1,2 title 'interpolation error against GPU time: " << v
       << " (labels: N; dashed: the front)" << (positiveN ? "" : "; no surface in view") << "'\n"
       << "set xlabel 'GPU ms per frame'\n";
    auto panel = [&](const char* title, const char* ylabel, int col, int frontIndex, bool positive) {
      gp << "set title '" << title << "'\nset ylabel '" << ylabel << "'\n" << (positive ? "set logscale y\n" : "unset logscale y\n")
         << "plot ";
      plotMethods(methods, [&](int i, const std::string& m) {
        gp << "'" << dat << "' index " << i << " using 1:" << col << " with linespoints title '" << m
           << "', '' index " << i << " using 1:" << col << ":3 with labels offset 0.8,0.6 notitle";
      }, gp);
      gp << ", '' index " << frontIndex << " using 1:2 with steps dt 2 lc rgb 'black' title 'front'\n";
    };
    const int nBlocks = int(methods.size());
    panel("normal", "mean normal error, interpolation [deg]", 2, nBlocks, positiveN);
    panel("height", "height RMS, interpolation [m]", 4, nBlocks + 1, positiveH);
    gp << "unset multiplot\nunset logscale y\n";
    const std::string pd = dir + "/psnr_" + v + ".dat";
    std::ofstream p(pd);
    for (const auto& m : methods) {
      p << "# " << m << "\n";
      for (const auto& r : rows)
        if (r.world + "_" + r.view == v && r.method == m && r.variant == "standard")
          p << r.N << " " << (std::isfinite(r.psnr) ? r.psnr : 99.0) << "\n";
      p << "\n\n";
    }
    gp << "set output '" << dir << "/psnr_vs_N_" << v << ".png'\n"
       << "set title 'image PSNR against N: " << v << "'\nset xlabel 'N (nodes per tile edge)'\n"
       << "set ylabel 'PSNR [dB]'\nset logscale x 2\nplot ";
    plotMethods(methods, [&](int i, const std::string& m) {
      gp << "'" << pd << "' index " << i << " using 1:2 with linespoints title '" << m << "'";
    }, gp);
    gp << "\nunset logscale x\n";
  }
  gp.close();
  if (std::system(("gnuplot " + dir + "/plots.gp 2>" + dir + "/gnuplot.log").c_str()) != 0)
    std::fprintf(stderr, "report: gnuplot failed or is missing (see %s/gnuplot.log); data files kept\n",
                 dir.c_str());
}

double median(std::vector<double> v) {
  if (v.empty()) return NAN;
  std::sort(v.begin(), v.end());
  const std::size_t n = v.size();
  return n % 2 ? v[n / 2] : 0.5 * (v[n / 2 - 1] + v[n / 2]);
}

// Least-squares slope of log(err) against log(N - 1), negated: the observed order.
double fitOrder(const std::vector<int>& Ns, const std::vector<double>& err) {
  double sx = 0, sy = 0, sxx = 0, sxy = 0;
  int n = 0;
  for (std::size_t i = 0; i < Ns.size(); ++i) {
    if (!(err[i] > 0)) continue;
    const double x = std::log(double(Ns[i] - 1)), y = std::log(err[i]);
    sx += x;
    sy += y;
    sxx += x * x;
    sxy += x * y;
    ++n;
  }
  if (n < 2) return NAN;
  return -(n * sxy - sx * sy) / (n * sxx - sx * sx);
}

}  // namespace

const std::vector<int> kConvergenceNs = {16, 32, 48, 64, 96};

std::vector<ConvergenceRow> convergenceStudy(const terrain::Body& body,
                                             const std::vector<terrain::TileKey>& keys,
                                             const std::vector<int>& Ns, int pointsPerTile) {
  if (keys.empty() || Ns.empty()) return {};
  const int N0 = *std::min_element(Ns.begin(), Ns.end());
  WorldDesc d0 = body.desc();
  d0.tiles.N = N0;
  const Body b0(d0);  // its band limit (at the coarsest N) fixes the function for every N
  const SampleMethod ms[] = {SampleMethod::Nearest, SampleMethod::Bilinear, SampleMethod::Bicubic,
                             SampleMethod::FastBicubic, SampleMethod::Hermite};
  // The same points for every N: tile-local (s, t), the direction and the function there.
  std::mt19937_64 rng(42);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  struct Pt {
    std::size_t key;
    glm::dvec2 st;
    SurfacePoint f;
  };
  std::vector<Pt> pts;
  for (std::size_t k = 0; k < keys.size(); ++k)
    for (int i = 0; i < pointsPerTile; ++i) pts.push_back({k, {u(rng), u(rng)}, {}});
  tbb::parallel_for(std::size_t(0), pts.size(), [&](std::size_t i) {
    const TileKey& k = keys[pts[i].key];
    const glm::dvec3 w = directionFromFace(d0.tiles.projection, k.face, k.projectionCoord(pts[i].st));
    pts[i].f = b0.surfaceAt(w, Source::function(k.level));
  });
  std::vector<ConvergenceRow> out;
  for (int N : Ns) {
    std::vector<HermiteTile> tiles;
    for (const TileKey& k : keys) tiles.push_back(b0.bakeTileOf(b0.levelHeight(k.level), k, N, true));
    for (SampleMethod m : ms) {
      double hs = 0, ns = 0;
      for (const Pt& p : pts) {
        const SurfaceSample s = sampleSurface(tiles[p.key], m, p.st, b0.referenceRadius());
        const double dh = b0.referenceRadius() + s.height - p.f.radiusMeters;
        const double dn = angleBetween(s.normal, p.f.normal) * 180 / std::numbers::pi;
        hs += dh * dh;
        ns += dn * dn;
      }
      out.push_back({toString(m), N, std::sqrt(hs / double(pts.size())), std::sqrt(ns / double(pts.size()))});
    }
  }
  return out;
}

ConvergenceOrders convergenceOrders(const std::vector<ConvergenceRow>& rows, const std::string& method,
                                    int minN) {
  std::vector<int> Ns;
  std::vector<double> h, n;
  for (const auto& r : rows)
    if (r.method == method && r.N >= minN) {
      Ns.push_back(r.N);
      h.push_back(r.heightRms);
      n.push_back(r.normalRmsDeg);
    }
  return {fitOrder(Ns, h), fitOrder(Ns, n)};
}

namespace {
// The rows of a results.csv this command wrote (the column order of writeRow).
std::vector<Row> readRows(const std::string& path) {
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot be read");
  std::string line;
  std::getline(in, line);
  if (line.find(",interp_height_rms_m,") == std::string::npos)
    throw Error(path + ": not a results.csv of this version of worldgen report (no interpolation columns)");
  std::vector<Row> rows;
  int n = 1;
  while (std::getline(in, line)) {
    ++n;
    std::vector<std::string> f;
    std::stringstream ss(line);
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    if (f.size() != 29) throw Error(path + ":" + std::to_string(n) + ": expected 29 columns, got " + std::to_string(f.size()));
    try {
      auto d = [&](int i) { return std::stod(f[std::size_t(i)]); };
      auto stats = [&](int i) { return ErrStats{d(i), d(i + 1), d(i + 2), d(i + 3), d(i + 4)}; };
      rows.push_back({f[0], f[1], f[2], f[3], std::stoi(f[4]), d(5), std::stoi(f[6]), d(7), stats(8),
                      stats(13), stats(18), d(23), d(24), std::stoi(f[25]), d(26), d(27), d(28)});
    } catch (const std::exception&) {
      throw Error(path + ":" + std::to_string(n) + ": a column is not a number");
    }
  }
  return rows;
}
}  // namespace

int replotReport(const std::string& dir) {
  const std::vector<Row> rows = readRows(dir + "/results.csv");
  writePlots(dir, rows);
  std::printf("report: plots for %zu rows redrawn in %s\n", rows.size(), dir.c_str());
  return 0;
}

int runReport(const ReportArgs& a) {
  fs::create_directories(a.outDir);
  // Where the report's own time goes (printed at the end and written to report.md).
  std::map<std::string, double> phase;
  auto since = [](Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); };
  const Context ctx;
  std::vector<RenderMethod> methods;
  if (a.methods.empty() || a.methods[0] == "all") {
    methods = {RenderMethod::Nearest, RenderMethod::Bilinear, RenderMethod::Bicubic,
               RenderMethod::FastBicubic, RenderMethod::Hermite};
  } else {
    for (const auto& m : a.methods)
      if (m != "reference") methods.push_back(renderMethodFromString(m));
  }
  std::vector<Row> rows;
  std::ofstream csv(a.outDir + "/results.csv");
  // Column order of the error statistics, for each of total, interpolation and truncation.
  csv << "world,view,method,variant,N,psnr_db,flips,psnr_shading_db,"
         "height_rms_m,height_max_m,normal_mean_deg,normal_p95_deg,normal_max_deg,"
         "interp_height_rms_m,interp_height_max_m,interp_normal_mean_deg,interp_normal_p95_deg,interp_normal_max_deg,"
         "trunc_height_rms_m,trunc_height_max_m,trunc_normal_mean_deg,trunc_normal_p95_deg,trunc_normal_max_deg,"
         "gpu_ms,cpu_ns_per_sample,texel_reads_per_sample,bytes_per_face,steps_mean,bake_ms_per_tile\n";
  // Rows go to the CSV as they are measured (flushed), so an interrupted report keeps them.
  auto writeRow = [&](const Row& r) {
    auto stats = [](const ErrStats& e) {
      char b[160];
      std::snprintf(b, sizeof b, "%.6g,%.6g,%.5g,%.5g,%.5g", e.hRms, e.hMax, e.nMean, e.nP95, e.nMax);
      return std::string(b);
    };
    char head[256], tail[256];
    std::snprintf(head, sizeof head, "%s,%s,%s,%s,%d,%.3f,%d,%.3f,", r.world.c_str(), r.view.c_str(),
                  r.method.c_str(), r.variant.c_str(), r.N, r.psnr, r.flips, r.psnrShade);
    std::snprintf(tail, sizeof tail, ",%.4g,%.4g,%d,%.6g,%.2f,%.4g\n", r.gpuMs, r.cpuNs, r.reads,
                  r.bytesPerFace, r.stepsMean, r.bakeMs);
    csv << head << stats(r.total) << "," << stats(r.interp) << "," << stats(r.trunc) << tail << std::flush;
  };
  const auto start = Clock::now();
  std::size_t total = a.worlds.size(), done = 0;
  std::vector<std::string> cpuReferenced;
  std::map<std::string, std::vector<ConvergenceRow>> convergence;  // per world
  // SH glyph worlds get the paper's experiments; their N = 10 images make the Fig. 1 strip.
  std::set<std::string> glyphWorlds;
  std::map<std::string, std::vector<std::uint32_t>> fig1;  // world/view/method
  for (const auto& path : a.worlds) {
    WorldDesc base = loadWorld(path);
    const std::string wname = fs::path(path).stem().string();
    if (base.shape.kind == ShapeKind::Sh) glyphWorlds.insert(wname);
    const Body probe(base);
    bool cpuRef = false;  // no GPU port of this height graph: the CPU reference (cpuReference)
    try {
      RenderSettings probeSettings;
      probeSettings.width = probeSettings.height = 8;
      probeSettings.method = RenderMethod::Reference;
      Renderer check(ctx, probe, probeSettings);  // the reference must exist for this world
    } catch (const Error& e) {
      std::fprintf(stderr, "report: %s: %s; the reference is cast on the CPU instead\n", wname.c_str(), e.what());
      cpuReferenced.push_back(wname + " (" + e.what() + ")");
      cpuRef = true;
    }
    const auto views = viewsFor(probe, a.views);
    // Bodies and renderers are kept across views: a pipeline is compiled once per world, variant,
    // N and method (on lavapipe each takes about a second), and tiles are cached per body.
    std::map<std::string, std::unique_ptr<Body>> bodies;
    // Production time per tile (wall, one tile at a time with the bake's own row parallelism),
    // from the tiles of a view that a body does not hold yet: they are baked here, once, and the
    // renders find them cached. A view whose tiles an earlier view baked keeps that figure.
    std::map<const Body*, double> bakeMsOf;
    auto bakeMissing = [&](const Body& b, const std::vector<TileKey>& keys) {
      const auto b0 = Clock::now();
      std::size_t baked = 0;
      for (const auto& k : keys)
        if (!b.isCached(k)) {
          b.tile(k);
          ++baked;
        }
      if (baked > 0)
        bakeMsOf[&b] = std::chrono::duration<double, std::milli>(Clock::now() - b0).count() / double(baked);
      phase["tiles (bake + upload)"] += since(b0);
      return bakeMsOf[&b];
    };
    std::map<std::string, std::unique_ptr<Renderer>> renderers;
    // One body per distinct tile set: variants whose tiles are the same (the fp64 march, the
    // reference's tiles at the largest N) share the standard body, so its tiles bake once.
    auto bodyFor = [&](const WorldDesc& d) -> const Body& {
      const std::string key = "N " + std::to_string(d.tiles.N) + " twist " + toString(d.tiles.twist) +
                              " band " + (d.bandLimit ? "on" : "off");
      auto& b = bodies[key];
      if (!b) b = std::make_unique<Body>(d);
      return *b;
    };
    auto rendererFor = [&](const std::string& key, const Body& b, const RenderSettings& s) -> Renderer& {
      auto& r = renderers[key];
      if (!r) {
        const auto t0 = Clock::now();
        r = std::make_unique<Renderer>(ctx, b, s);
        phase["pipelines"] += since(t0);
      }
      return *r;
    };
    total = a.worlds.size() * views.size() * a.Ns.size();
    for (const auto& v : views) {
      const double R = probe.referenceRadius();
      const Camera cam = viewCamera(probe, v);
      // One tile set per view (chosen with N = 33), so N alone changes the resolution.
      WorldDesc d33 = base;
      d33.tiles.N = 33;
      const Body b33(d33);
      const auto keys = tilesAroundCamera(b33, cam, a.height, base.maxLevel, std::size_t(a.maxTiles));
      std::set<std::uint64_t> keySet;
      int maxL = 0;
      for (const auto& k : keys) {
        keySet.insert(k.pack());
        maxL = std::max(maxL, k.level);
      }
      // The fixed-function convergence study, once per world, on the first view's finest tiles
      // (at most four).
      if (!convergence.count(wname)) {
        const auto tc = Clock::now();
        std::vector<TileKey> finest;
        for (const auto& k : keys)
          if (k.level == maxL && finest.size() < 4) finest.push_back(k);
        convergence[wname] = convergenceStudy(probe, finest, kConvergenceNs, a.quick ? 400 : 2000);
        phase["convergence study"] += since(tc);
      }
      // The reference image of one tile set: the GPU reference (direct evaluation per step) or the
      // CPU cast, marching with that set's shell and safe-step bound, as the set's tile renders do
      // (the hit or miss of a grazing ray depends on where the steps land, so an image compared
      // with a tile render must take the same steps). `frames` more renders after the first, for
      // the timing; the first is returned in `first` (the determinism check).
      RenderSettings rs;
      rs.look = lookFromString(a.look);  // plain unless --look full: the report compares geometry, not looks
      rs.width = a.width;
      rs.height = a.height;
      rs.hitFraction = a.hitFraction;
      rs.maxSteps = a.maxSteps;
      rs.aux = true;
      rs.method = RenderMethod::Reference;
      auto renderReference = [&](const Body& b, int frames, RenderStats& st, std::vector<double>& ms,
                                 RenderImage* first) {
        RenderImage img;
        auto tp = Clock::now();
        if (!cpuRef) {
          Renderer& ref = rendererFor("reference/" + std::to_string(b.desc().tiles.N), b, rs);
          bakeMissing(b, keys);
          tp = Clock::now();
          ref.setTiles(keys);
          phase["tiles (bake + upload)"] += since(tp);
          tp = Clock::now();
          img = ref.render(cam, &st);
          if (first) *first = img;
          for (int f = 0; f < frames; ++f) {
            img = ref.render(cam, &st);
            ms.push_back(st.gpuMs);
          }
          if (frames == 0) ms.push_back(st.gpuMs);
          phase["reference renders"] += since(tp);
          return img;
        }
        // The shell (for the height colouring) and the step bound from a tile render of the set.
        RenderSettings hs = rs;
        hs.method = RenderMethod::Hermite;
        hs.aux = true;  // the same renderer serves the Hermite rows, which need hit or miss per pixel
        Renderer& hr = rendererFor("standard/" + std::to_string(b.desc().tiles.N) + "/hermite", b, hs);
        bakeMissing(b, keys);
        tp = Clock::now();
        hr.setTiles(keys);
        RenderStats hst;
        hr.render(cam, &hst);
        phase["tiles (bake + upload)"] += since(tp);
        tp = Clock::now();
        img = cpuReference(b, cam, rs, hst.shellMax, hst.lambda);
        st.shellMax = hst.shellMax;
        if (first) *first = img;  // cast once: the determinism check is the GPU reference's
        ms.push_back(1e3 * since(tp));  // CPU ms, all cores
        double sum = 0;
        for (auto n : img.steps) sum += n;
        st.stepsMean = sum / double(img.steps.size());
        phase["reference renders (CPU)"] += since(tp);
        return img;
      };
      // The standard tile set of one N (the body its standard rows and its reference share).
      auto standardDesc = [&](int N) {
        WorldDesc d = base;
        d.tiles.N = N;
        d.tiles.twist = TwistMode::FiniteDifference;
        return d;
      };
      // The reference at the largest N gives the visible points (its hit points) and the image
      // of that N's rows; every other N gets its own reference image (below).
      const int maxN = *std::max_element(a.Ns.begin(), a.Ns.end());
      const Body& bn = bodyFor(standardDesc(maxN));
      RenderStats rst;
      RenderImage refFirst;
      std::vector<double> refMs;
      const RenderImage refImg = renderReference(bn, a.frames, rst, refMs, &refFirst);
      auto tp = Clock::now();
      std::sort(refMs.begin(), refMs.end());
      savePng(a.outDir + "/" + wname + "_" + v.name + "_reference.png", a.width, a.height, refImg.rgba);
      // Visible surface points and the reference surface there (direct evaluation), the tile
      // holding each, and the view ray through it (for the shading-only metric).
      std::vector<glm::dvec3> dirs, rays;
      std::vector<std::optional<TileKey>> keyOf;
      const glm::dvec3 fw = glm::normalize(cam.forward), right = glm::normalize(glm::cross(fw, cam.up)),
                       up = glm::cross(right, fw);
      const double tanY = std::tan(0.5 * cam.fovYDeg * std::numbers::pi / 180.0);
      for (int y = 0; y < a.height; y += (a.quick ? 2 : 1))
        for (int x = 0; x < a.width; x += (a.quick ? 2 : 1)) {
          const glm::vec4 aux = refImg.aux[std::size_t(y) * a.width + x];
          if (aux.w <= 0) continue;
          const double nx = ((x + 0.5) / a.width * 2 - 1) * tanY * a.width / a.height;
          const double ny = ((y + 0.5) / a.height * 2 - 1) * tanY;
          const glm::dvec3 dd = glm::normalize(fw + nx * right - ny * up);
          dirs.push_back(glm::normalize(cam.position + double(aux.w) * dd));
          rays.push_back(dd);
          keyOf.push_back(findKey(keySet, base.tiles.projection, dirs.back(), maxL));
        }
      std::vector<SurfacePoint> refPts(dirs.size());
      bn.surfaceBatch(dirs.data(), dirs.size(), Source::direct(), refPts.data());
      const glm::dvec3 sunL = glm::normalize(base.sunDirection);
      // Shading of the reference's hit points with a given normal, in display units (0..1).
      auto shadeAt = [&](std::size_t i, const glm::dvec3& n) {
        return shadeTerrain(n, refPts[i].position, refPts[i].radiusMeters, R, rst.shellMax, sunL, rays[i]);
      };
      // The reference against itself, measured the same way as every method (a determinism
      // check: another frame, and direct evaluation again at the same points); one row per N.
      Row refSelf;
      {
        std::vector<SurfacePoint> again(dirs.size());
        bn.surfaceBatch(dirs.data(), dirs.size(), Source::direct(), again.data());
        ErrAcc e;
        for (std::size_t i = 0; i < dirs.size(); ++i)
          e.add(again[i].radiusMeters - refPts[i].radiusMeters,
                angleBetween(again[i].normal, refPts[i].normal) * 180 / std::numbers::pi);
        const ErrStats st = e.done();
        refSelf = {wname, v.name, cpuRef ? "reference-cpu" : "reference", "standard", 0,
                   psnr(refFirst.rgba, refImg.rgba), countFlips(refFirst, refImg, nullptr), INFINITY,
                   st, st, ErrStats{}, refMs[refMs.size() / 2], 0, 0, 0, rst.stepsMean};
      }
      phase["direct evaluation"] += since(tp);
      // What each variant's tiles hold at the visible points (Source::function of the point's
      // tile level), once per variant body.
      std::map<const Body*, std::vector<SurfacePoint>> fnPtsOf;
      auto functionPoints = [&](const Body& bv) -> const std::vector<SurfacePoint>& {
        auto& f = fnPtsOf[&bv];
        if (f.empty() && !dirs.empty()) {
          const auto t0 = Clock::now();
          f.resize(dirs.size());
          tbb::parallel_for(std::size_t(0), dirs.size(), [&](std::size_t i) {
            f[i] = keyOf[i] ? bv.surfaceAt(dirs[i], Source::function(keyOf[i]->level)) : refPts[i];
          });
          phase["direct evaluation"] += since(t0);
        }
        return f;
      };
      for (int N : a.Ns) {
        struct Variant {
          std::string name;
          int n;
          TwistMode twist;
        };
        std::vector<Variant> variants = {{"standard", N, TwistMode::FiniteDifference}};
        // Band limiting off (every octave in every tile), when the world has it on: what
        // band limiting saves in production time and costs in error.
        if (base.bandLimit) variants.push_back({"full-octaves", N, TwistMode::FiniteDifference});
        if (!a.quick) {
          variants.push_back({"zero-twist", N, TwistMode::Zero});
          variants.push_back({"equal-storage-2N", 2 * N - 1, TwistMode::FiniteDifference});
          variants.push_back({"fp64-march", N, TwistMode::FiniteDifference});
        }
        // This N's reference image: the march of this N's standard tiles (their shell and step
        // bound), which its standard, zero-twist and fp64 rows take too. Equal storage and
        // full octaves march with their own tiles' bounds, so their flips also count the march's
        // difference. One render (its time is the row's); the largest N's is the view's.
        RenderImage refOfN;
        const RenderImage* refN = &refImg;
        {
          Row r = refSelf;
          r.N = N;
          if (N != maxN) {
            RenderStats nst;
            std::vector<double> nms;
            refOfN = renderReference(bodyFor(standardDesc(N)), 0, nst, nms, nullptr);
            refN = &refOfN;
            r.gpuMs = nms.front();
            r.stepsMean = nst.stepsMean;
          }
          rows.push_back(r);
          writeRow(r);
        }
        for (const auto& var : variants) {
          WorldDesc dv = base;
          dv.tiles.N = var.n;
          dv.tiles.twist = var.twist;
          if (var.name == "full-octaves") dv.bandLimit = false;
          const Body& bv = bodyFor(dv);
          // Production time of this variant's tiles (bakeMissing).
          const double bakeMs = bakeMissing(bv, keys);
          const std::vector<SurfacePoint>& fnPts = functionPoints(bv);
          // Truncation: the tiles' function against the full graph (method-independent).
          ErrStats trunc;
          {
            ErrAcc e;
            for (std::size_t i = 0; i < dirs.size(); ++i)
              if (keyOf[i])
                e.add(fnPts[i].radiusMeters - refPts[i].radiusMeters,
                      angleBetween(fnPts[i].normal, refPts[i].normal) * 180 / std::numbers::pi);
            trunc = e.done();
          }
          for (RenderMethod m : methods) {
            if ((var.name == "zero-twist" || var.name == "full-octaves" || var.name == "fp64-march") &&
                m != RenderMethod::Hermite)
              continue;
            if (var.name == "equal-storage-2N" && m == RenderMethod::Hermite) continue;
            RenderSettings ms = rs;
            ms.method = m;
            ms.aux = true;  // hit or miss per pixel, for the flips
            if (var.name == "fp64-march") {
              if (!ctx.supportsFloat64()) continue;
              ms.precision = MarchPrecision::Float64;
            }
            Renderer& r = rendererFor(var.name + "/" + std::to_string(var.n) + "/" + toString(m), bv, ms);
            auto tq = Clock::now();
            r.setTiles(keys);
            phase["tiles (bake + upload)"] += since(tq);
            tq = Clock::now();
            RenderStats st;
            RenderImage img = r.render(cam, &st);
            std::vector<double> t;
            for (int f = 0; f < a.frames; ++f) {
              img = r.render(cam, &st);
              t.push_back(st.gpuMs);
            }
            phase["method renders"] += since(tq);
            tq = Clock::now();
            std::sort(t.begin(), t.end());
            if (var.name == "standard")
              savePng(a.outDir + "/" + wname + "_" + v.name + "_N" + std::to_string(N) + "_" +
                          toString(m) + ".png",
                      a.width, a.height, img.rgba);
            if (var.name == "standard" && N == 10 && glyphWorlds.count(wname)) {
              fig1[wname + "/" + v.name + "/" + toString(m)] = img.rgba;
              fig1[wname + "/" + v.name + "/reference"] = refN->rgba;
            }
            // Errors at the visible points, from the same tiles: total (against the full graph),
            // interpolation (against what the tiles hold), and the shading of the reference's
            // hit points with this method's normal.
            ErrAcc totalAcc, interp;
            double shadeSe = 0;
            std::size_t shadeN = 0;
            for (std::size_t i = 0; i < dirs.size(); ++i) {
              const std::optional<TileKey>& k = keyOf[i];
              if (!k) continue;
              const auto tile = bv.tile(*k);
              const glm::dvec2 st2 = k->tileCoord(projectOntoFace(dv.tiles.projection, k->face, dirs[i]));
              const SurfaceSample smp = sampleSurface(*tile, SampleMethod(int(m)), st2, bv.referenceRadius());
              const double rS = bv.referenceRadius() + smp.height;
              totalAcc.add(rS - refPts[i].radiusMeters,
                        angleBetween(smp.normal, refPts[i].normal) * 180.0 / std::numbers::pi);
              interp.add(rS - fnPts[i].radiusMeters,
                         angleBetween(smp.normal, fnPts[i].normal) * 180.0 / std::numbers::pi);
              const glm::dvec3 cm = shadeAt(i, smp.normal), cr = shadeAt(i, refPts[i].normal);
              for (int c = 0; c < 3; ++c) {
                const double dc = display(cm[c]) - display(cr[c]);
                shadeSe += dc * dc;
              }
              shadeN += 3;
            }
            const double shadeMse = shadeSe / double(std::max<std::size_t>(shadeN, 1));
            std::vector<bool> agree;
            const int flips = countFlips(*refN, img, &agree);
            phase["sampled errors"] += since(tq);
            tq = Clock::now();
            const auto t0 = bv.tile(keys.front());
            const double cpuNs = cpuNsPerSample(*t0, SampleMethod(int(m)));
            phase["CPU sampling bench"] += since(tq);
            const double bytesTile = double(t0->bytes()) / (m == RenderMethod::Hermite ? 1.0 : 4.0);
            Row row{wname, v.name, toString(m), var.name, var.n, psnr(img.rgba, refN->rgba, agree),
                    flips, shadeMse > 0 ? -10.0 * std::log10(shadeMse) : INFINITY,
                    totalAcc.done(), interp.done(), trunc, t[t.size() / 2],
                    cpuNs, texelReads(m),
                    bytesTile * double(keys.size()) / 6.0, st.stepsMean, bakeMs};
            rows.push_back(row);
            writeRow(row);
          }
        }
        ++done;
        const double el = std::chrono::duration<double>(Clock::now() - start).count();
        std::fprintf(stderr, "report: %zu/%zu (%s %s N=%d) %.0f s elapsed, ~%.0f s left\n", done, total,
                     wname.c_str(), v.name.c_str(), N, el, el / double(done) * double(total - done));
      }
    }
  }
  csv.close();
  writePlots(a.outDir, rows);

  // report.md
  std::ofstream md(a.outDir + "/report.md");
  md << "# Error against run time\n\nDevice: " << ctx.deviceName() << ". Image " << a.width << "x"
     << a.height << ", GPU ms = median of " << a.frames << " frames (timestamp queries).\n\n"
     << "Three errors at each visible surface point (the reference render's hit points), each as "
        "height RMS and mean normal angle:\n\n"
        "- **interpolation**: the method's reconstruction from the tiles against the function the "
        "tiles hold (the band-limited height graph of the point's tile level, "
        "`Source::function(level)`): what the method itself costs;\n"
        "- **truncation**: that function against the full height graph: what band limiting "
        "leaves out, the same for every method;\n"
        "- **total**: the reconstruction against the full graph.\n\n"
        "Image PSNR compares the shaded image with the reference render over the pixels where "
        "both agree on ground or sky; the pixels that flip are counted apart (`flips`). Shading "
        "PSNR shades the reference's hit points with each method's normal (float, before 8-bit "
        "quantisation; peak 1): the normal's effect on the image without silhouettes. Texel reads "
        "are per value + gradient (finite differences take 5 reconstructions). Bytes per face "
        "assume 16 B/texel for Hermite and 4 B/texel for the scalar methods.\n\n";
  md << "| world | view | N | method | PSNR dB (flips) | shading PSNR dB | height RMS m: interp / trunc / total "
        "| normal mean deg: interp / trunc / total | GPU ms | reads |\n"
        "|---|---|---|---|---|---|---|---|---|---|\n";
  for (const auto& r : rows) {
    if (r.variant != "standard") continue;
    char b[640];
    std::snprintf(b, sizeof b,
                  "| %s | %s | %d | %s | %.2f (%d) | %.2f | %.3g / %.3g / %.3g | %.3g / %.3g / %.3g | %.2f | %d |\n",
                  r.world.c_str(), r.view.c_str(), r.N, r.method.c_str(), r.psnr, r.flips, r.psnrShade,
                  r.interp.hRms, r.trunc.hRms, r.total.hRms, r.interp.nMean, r.trunc.nMean,
                  r.total.nMean, r.gpuMs, r.reads);
    md << b;
  }
  // Finds the standard row of a method for the same world, view and N as r.
  auto partner = [&](const Row& r, const char* method) -> const Row* {
    for (const auto& o : rows)
      if (o.world == r.world && o.view == r.view && o.N == r.N && o.variant == "standard" && o.method == method)
        return &o;
    return nullptr;
  };
  auto dB = [](double ref, double x) { return x > 0 && ref > 0 ? 20.0 * std::log10(ref / x) : NAN; };
  // Interpolation error: Hermite against the others, median over views per world and N.
  md << "\n## Interpolation error: Hermite against the other methods\n\n"
        "Median over the views of Hermite's interpolation height RMS below bilinear's and "
        "bicubic's (dB), and of the best finite-difference method's mean interpolation normal "
        "error over Hermite's (x); the count of rows where Hermite's interpolation height RMS is "
        "above bilinear's.\n\n"
        "| world | N | views | height dB below bilinear | below bicubic | normal: best FD / Hermite | rows H > BL |\n"
        "|---|---|---|---|---|---|---|\n";
  std::set<std::pair<std::string, int>> worldN;
  for (const auto& r : rows)
    if (r.method == "hermite" && r.variant == "standard") worldN.insert({r.world, r.N});
  int interpLosses = 0, totalLosses = 0;
  std::ostringstream lossList;
  for (const auto& [w, N] : worldN) {
    std::vector<double> gBL, gBC, nr;
    int losses = 0;
    for (const auto& h : rows) {
      if (h.world != w || h.N != N || h.method != "hermite" || h.variant != "standard") continue;
      const Row *bl = partner(h, "bilinear"), *bc = partner(h, "bicubic");
      // A view that sees no surface has no error to compare (0 / 0): it is left out of the
      // medians, and the views column counts the views that enter them.
      if (bl) {
        if (const double g = dB(bl->interp.hRms, h.interp.hRms); std::isfinite(g)) gBL.push_back(g);
        losses += h.interp.hRms > bl->interp.hRms;
        if (h.total.hRms > bl->total.hRms) {
          ++totalLosses;
          lossList << "  - " << h.world << " " << h.view << " N = " << h.N << ": Hermite "
                   << h.total.hRms << " m, bilinear " << bl->total.hRms << " m\n";
        }
      }
      if (bc)
        if (const double g = dB(bc->interp.hRms, h.interp.hRms); std::isfinite(g)) gBC.push_back(g);
      double best = INFINITY;
      for (const char* fd : {"bilinear", "bicubic", "fastbicubic"})
        if (const Row* o = partner(h, fd)) best = std::min(best, o->interp.nMean);
      if (std::isfinite(best) && h.interp.nMean > 0) nr.push_back(best / h.interp.nMean);
    }
    interpLosses += losses;
    char b[320];
    std::snprintf(b, sizeof b, "| %s | %d | %zu | %+.1f | %+.1f | %.2f | %d |\n", w.c_str(), N, gBL.size(),
                  median(gBL), median(gBC), median(nr), losses);
    md << b;
  }
  md << "\nRows where Hermite's interpolation height RMS is above bilinear's: " << interpLosses << ".\n";
  md << "\n## Total error\n\nRows where Hermite's total height RMS (against the full graph) is "
        "above bilinear's: "
     << totalLosses << (totalLosses ? ":\n\n" + lossList.str() : std::string(".\n"));
  // Summary against the paper's claims.
  md << "\n## Against the paper's claims\n\n";
  double minGain = 1e9, maxGain = -1e9;
  int normalWins = 0, normalCases = 0;
  std::vector<double> normalRed;
  for (const auto& h : rows) {
    if (h.method != "hermite" || h.variant != "standard") continue;
    for (const auto& o : rows) {
      if (o.world != h.world || o.view != h.view || o.N != h.N || o.variant != "standard") continue;
      if (o.method == "bilinear") {
        minGain = std::min(minGain, h.psnr - o.psnr);
        maxGain = std::max(maxGain, h.psnr - o.psnr);
      }
      if (o.method == "bilinear" || o.method == "bicubic" || o.method == "fastbicubic") {
        ++normalCases;
        normalWins += h.total.nMean < o.total.nMean;
        if (o.method == "bicubic" && o.total.nMean > 0)
          normalRed.push_back(100.0 * (1.0 - h.total.nMean / o.total.nMean));
      }
    }
  }
  std::sort(normalRed.begin(), normalRed.end());
  char b[1024];
  std::snprintf(b, sizeof b,
                "- Image PSNR over bilinear (pixels that agree on hit or miss): %+.1f to %+.1f dB here "
                "(paper: +8 to +41 dB on its scenes).\n"
                "- Lower mean total normal error than every finite-difference method in %d of %d cases; "
                "against 16-tap bicubic + finite differences the reduction is %.0f %% to %.0f %% "
                "(paper: 9 to 13 %% on complex surfaces).\n"
                "- Texel reads per value + gradient: Hermite 4, bilinear + FD 20, bicubic + FD 80.\n",
                minGain, maxGain, normalWins, normalCases, normalRed.empty() ? 0.0 : normalRed.front(),
                normalRed.empty() ? 0.0 : normalRed.back());
  md << b;
  // The error-against-time front per world: in how many views a Hermite row is on it.
  md << "\n## The error-against-time front\n\nPer view, the standard rows (every method and N) "
        "that no other row beats in both GPU time and error; the plots draw the interpolation "
        "fronts dashed. Counted for the interpolation error (what the method costs) and for the "
        "total error (which band limiting's truncation dominates where it drops detail), each as "
        "mean normal angle and height RMS: the views where a Hermite row is on the front.\n\n"
        "| world | views | interpolation: normal | height | total: normal | height | methods on the interpolation normal front |\n"
        "|---|---|---|---|---|---|---|\n";
  {
    std::map<std::string, std::set<std::string>> viewsOf;
    for (const auto& r : rows) viewsOf[r.world].insert(r.view);
    const std::array<double (*)(const Row&), 4> errs = {interpNormal, interpHeight, totalNormal, totalHeight};
    for (const auto& [w, vs] : viewsOf) {
      std::array<int, 4> on{};
      std::set<std::string> who;
      for (const auto& v : vs) {
        const auto idx = methodRows(rows, w + "_" + v);
        for (std::size_t e = 0; e < errs.size(); ++e) {
          bool h = false;
          for (std::size_t i : paretoFront(rows, idx, errs[e])) {
            h = h || rows[i].method == "hermite";
            if (e == 0) who.insert(rows[i].method);
          }
          on[e] += h;
        }
      }
      std::string names;
      for (const auto& m : who) names += (names.empty() ? "" : ", ") + m;
      char bb[512];
      std::snprintf(bb, sizeof bb, "| %s | %zu | %d of %zu | %d of %zu | %d of %zu | %d of %zu | %s |\n", w.c_str(),
                    vs.size(), on[0], vs.size(), on[1], vs.size(), on[2], vs.size(), on[3], vs.size(),
                    names.c_str());
      md << bb;
    }
  }
  // Convergence on a fixed function.
  {
    std::ofstream cc(a.outDir + "/convergence.csv");
    cc << "world,method,N,height_rms_m,normal_rms_deg\n";
    for (const auto& [w, cr] : convergence)
      for (const auto& r : cr) {
        char bb[256];
        std::snprintf(bb, sizeof bb, "%s,%s,%d,%.6g,%.6g\n", w.c_str(), r.method.c_str(), r.N, r.heightRms,
                      r.normalRmsDeg);
        cc << bb;
      }
  }
  if (!convergence.empty()) {
    md << "\n## Convergence on a fixed function\n\nPer world, the band-limited function of a "
          "view's finest tiles at N = "
       << kConvergenceNs.front()
       << " is baked at every N below and sampled at the same points (against direct evaluation "
          "of that function; RMS height and RMS normal angle), so only the texel spacing "
          "changes. Orders are least-squares slopes against N - 1 over every N, and in brackets "
          "over N >= 48 (the asymptotic range: at N = 16 the finest octave has just entered). "
          "Theory for a C4 function: nearest 1, bilinear 2 "
          "(gradient by finite differences 1), Catmull-Rom bicubic 3 (2), the cubic B-spline "
          "(fast bicubic) 2 (2), Hermite 4 (3).\n\n";
    for (const auto& [w, cr] : convergence) {
      md << "### " << w << "\n\n| method |";
      for (int N : kConvergenceNs) md << " N " << N << " height m / normal deg |";
      md << " order: value | gradient |\n|---|";
      for (std::size_t i = 0; i < kConvergenceNs.size() + 2; ++i) md << "---|";
      md << "\n";
      for (const char* m : {"nearest", "bilinear", "bicubic", "fastbicubic", "hermite"}) {
        md << "| " << m << " |";
        for (int N : kConvergenceNs)
          for (const auto& r : cr)
            if (r.method == m && r.N == N) {
              char bb[96];
              std::snprintf(bb, sizeof bb, " %.3g / %.3g |", r.heightRms, r.normalRmsDeg);
              md << bb;
            }
        const ConvergenceOrders o = convergenceOrders(cr, m), f = convergenceOrders(cr, m, 48);
        char bb[128];
        std::snprintf(bb, sizeof bb, " %.2f (%.2f) | %.2f (%.2f) |\n", o.value, f.value, o.gradient, f.gradient);
        md << bb;
      }
      md << "\n";
    }
  }
  // Hermite's standard row against its row in another variant, same world, view and N.
  auto hermitePairs = [&](const char* variant, const std::function<void(const Row&, const Row&)>& fn) {
    for (const auto& h : rows) {
      if (h.method != "hermite" || h.variant != "standard") continue;
      for (const auto& f : rows)
        if (f.world == h.world && f.view == h.view && f.N == h.N && f.method == "hermite" &&
            f.variant == variant)
          fn(h, f);
    }
  };
  // Band limiting.
  // The paper's experiments, on the SH glyph worlds.
  for (const auto& gw : glyphWorlds) {
    md << "\n## The paper's experiments: " << gw << "\n\n"
          "The paper's own test scene: an SH glyph (here one real diffusion-MRI ODF of order 8), six "
          "level-0 tiles of N x N nodes, against its direct evaluation (the reference is cast on the "
          "CPU with the raymarcher's stopping rule). Image PSNR over the pixels where the reference "
          "and the method agree on hit or miss; flips apart.\n\n";
    std::set<std::string> gviews;
    std::set<int> gN;
    for (const auto& r : rows)
      if (r.world == gw && r.variant == "standard" && r.method.rfind("reference", 0) != 0) {
        gviews.insert(r.view);
        gN.insert(r.N);
      }
    const char* gm[] = {"nearest", "bilinear", "bicubic", "fastbicubic", "hermite"};
    for (const auto& v : gviews) {
      md << "### Fig. 2: PSNR against N (" << v << " view)\n\n| N | nearest | bilinear + FD | bicubic16 + FD | "
            "fast bicubic + FD | Hermite | Hermite - bicubic16 | Hermite - bilinear |\n|---|---|---|---|---|---|---|---|\n";
      int aboveBicubic = 0, casesBicubic = 0, above8 = 0, cases8 = 0;
      for (int N : gN) {
        std::map<std::string, const Row*> at;
        for (const auto& r : rows)
          if (r.world == gw && r.view == v && r.N == N && r.variant == "standard") at[r.method] = &r;
        if (!at.count("hermite")) continue;
        md << "| " << N;
        for (const char* m : gm) {
          char bb[64];
          if (at.count(m)) std::snprintf(bb, sizeof bb, " | %.2f (%d)", at[m]->psnr, at[m]->flips);
          else std::snprintf(bb, sizeof bb, " | -");
          md << bb;
        }
        const double h = at["hermite"]->psnr;
        const double dbc = at.count("bicubic") ? h - at["bicubic"]->psnr : NAN;
        const double dbl = at.count("bilinear") ? h - at["bilinear"]->psnr : NAN;
        char bb[96];
        std::snprintf(bb, sizeof bb, " | %+.2f | %+.2f |\n", dbc, dbl);
        md << bb;
        if (N >= 8 && std::isfinite(dbc)) {
          ++casesBicubic;
          aboveBicubic += dbc > 0;
        }
        if (N >= 16 && std::isfinite(dbl)) {
          ++cases8;
          above8 += dbl >= 8.0;
        }
      }
      md << "\nShading PSNR (the reference's hit points shaded with each method's normal; no silhouettes):\n\n"
            "| N | nearest | bilinear + FD | bicubic16 + FD | fast bicubic + FD | Hermite |\n|---|---|---|---|---|---|\n";
      for (int N : gN) {
        md << "| " << N;
        for (const char* m : gm) {
          const Row* r = nullptr;
          for (const auto& o : rows)
            if (o.world == gw && o.view == v && o.N == N && o.variant == "standard" && o.method == m) r = &o;
          char bb[32];
          std::snprintf(bb, sizeof bb, r ? " | %.2f" : " | -", r ? r->psnrShade : 0.0);
          md << bb;
        }
        md << " |\n";
      }
      md << "\nHermite above 16-tap bicubic at " << aboveBicubic << " of " << casesBicubic
         << " N >= 8 (paper, Fig. 2: above it at every N); at least bilinear + 8 dB at " << above8 << " of "
         << cases8 << " N >= 16 (paper: +8 to +41 dB).\n\n";
      // Fig. 5: equal storage, Hermite at N x N x 4 channels against bicubic at 2N x 2N x 1.
      md << "### Fig. 5: equal storage (" << v << " view)\n\n| Hermite N x N x 4 | PSNR | bicubic16 2N x 2N x 1 | "
            "PSNR | Hermite - bicubic | fast bicubic 2N | PSNR | height RMS mm: Hermite / bicubic | "
            "normal mean deg: Hermite / bicubic | shading PSNR: Hermite / bicubic |\n|---|---|---|---|---|---|---|---|---|---|\n";
      for (int N : gN) {
        const Row *h = nullptr, *bc = nullptr, *fb = nullptr;
        for (const auto& r : rows)
          if (r.world == gw && r.view == v && r.variant == "standard") {
            if (r.N == N && r.method == "hermite") h = &r;
            if (r.N == 2 * N && r.method == "bicubic") bc = &r;
            if (r.N == 2 * N && r.method == "fastbicubic") fb = &r;
          }
        if (!h || !bc) continue;
        char bb[384];
        std::snprintf(bb, sizeof bb, "| %d | %.2f | %d | %.2f | %+.2f | %d | %.2f | %.3g / %.3g | %.3g / %.3g | %.1f / %.1f |\n",
                      N, h->psnr, 2 * N, bc->psnr, h->psnr - bc->psnr, 2 * N, fb ? fb->psnr : NAN,
                      1e3 * h->total.hRms, 1e3 * bc->total.hRms, h->total.nMean, bc->total.nMean, h->psnrShade,
                      bc->psnrShade);
        md << bb;
      }
      md << "\n(paper, Fig. 5: at 16^2 x 4 against 32^2 x 1, Hermite +1.2 dB over 16-tap bicubic.)\n\n";
      // Fig. 1: the N = 10 comparison.
      const std::string key = gw + "/" + v + "/";
      if (fig1.count(key + "reference") && fig1.count(key + "hermite")) {
        std::vector<std::string> order = {"reference"};
        for (const char* m : gm)
          if (fig1.count(key + m)) order.push_back(m);
        const int W = a.width, H = a.height, n = int(order.size());
        std::vector<std::uint32_t> strip(std::size_t(W) * n * H);
        for (int i = 0; i < n; ++i) {
          const auto& im = fig1[key + order[std::size_t(i)]];
          for (int y = 0; y < H; ++y)
            for (int x = 0; x < W; ++x)
              strip[std::size_t(y) * W * n + std::size_t(i) * W + x] = im[std::size_t(y) * W + x];
        }
        const std::string name = "fig1_" + gw + "_" + v + "_N10.png";
        savePng(a.outDir + "/" + name, W * n, H, strip);
        md << "### Fig. 1: N = 10\n\n`" << name << "`, left to right:";
        for (const auto& o : order) md << " " << o;
        md << ".\n\n![N = 10](" << name << ")\n";
      }
    }
  }
  md << "\n## Band limiting\n\nHermite tiles with what their texels cannot hold left out "
        "(standard) against every octave in every tile (full-octaves): production time per tile "
        "and the error against the full height graph.\n\n"
        "| world | view | N | bake ms/tile limited | full | saved | height RMS m limited | full | "
        "normal mean deg limited | full |\n|---|---|---|---|---|---|---|---|---|---|\n";
  hermitePairs("full-octaves", [&](const Row& h, const Row& f) {
    char bb[512];
    std::snprintf(bb, sizeof bb, "| %s | %s | %d | %.2f | %.2f | %.0f %% | %.4g | %.4g | %.3g | %.3g |\n",
                  h.world.c_str(), h.view.c_str(), h.N, h.bakeMs, f.bakeMs,
                  f.bakeMs > 0 ? 100.0 * (1.0 - h.bakeMs / f.bakeMs) : 0.0, h.total.hRms, f.total.hRms, h.total.nMean,
                  f.total.nMean);
    md << bb;
  });
  // March precision.
  {
    std::ostringstream t;
    hermitePairs("fp64-march", [&](const Row& h, const Row& f) {
      char bb[512];
      std::snprintf(bb, sizeof bb, "| %s | %s | %d | %.2f | %.2f | %.2f | %.2f | %.2f | %.4g | %.4g |\n",
                    h.world.c_str(), h.view.c_str(), h.N, h.gpuMs, f.gpuMs,
                    f.gpuMs > 0 ? h.gpuMs / f.gpuMs : 0.0, h.psnr, f.psnr, h.total.nMean, f.total.nMean);
      t << bb;
    });
    if (!t.str().empty())
      md << "\n## March precision\n\nHermite with the camera-relative fp32 march (standard, any "
            "device) against the march in double (fp64-march, needs shaderFloat64).\n\n"
            "| world | view | N | GPU ms fp32 | fp64 | ratio | PSNR dB fp32 | fp64 | normal mean deg fp32 | fp64 |\n"
            "|---|---|---|---|---|---|---|---|---|---|\n"
         << t.str();
  }
  md << "\n## Where the report's time went\n\n| phase | s |\n|---|---|\n";
  for (const auto& [k, v] : phase) {
    char pb[160];
    std::snprintf(pb, sizeof pb, "| %s | %.1f |\n", k.c_str(), v);
    md << pb;
    std::fprintf(stderr, "report: %-24s %7.1f s\n", k.c_str(), v);
  }
  for (const auto& cr : cpuReferenced)
    md << "\nReference cast on the CPU for " << cr
       << ": every pixel's ray against direct evaluation (all cores), shaded with the "
          "raymarcher's formulas in double; its row's `gpu_ms` is that CPU time, and its PSNR "
          "includes the shading's float-against-double rounding.\n";
  md << "\nPlots: `error_vs_time_<world>_<view>.png` (one point per method and N), "
        "`psnr_vs_N_<world>_<view>.png`; raw rows in `results.csv` (variants: full-octaves "
        "Hermite (band limiting off), zero-twist Hermite, fp64-march Hermite (the march in double), equal storage: scalar methods at "
        "2N - 1).\n";
  md.close();
  std::printf("report: %zu rows in %s/results.csv, summary in %s/report.md (%.0f s)\n", rows.size(),
              a.outDir.c_str(), a.outDir.c_str(),
              std::chrono::duration<double>(Clock::now() - start).count());
  return 0;
}
