// The measurement behind the band-limit margins (docs/streaming.md; prints, never asserts).
//
// For each layer kind, one octave (one crater class) whose lattice cell (crater diameter) spans
// c texels of a Hermite tile: the error of keeping it in the tile (the tile against direct
// evaluation of that octave) and the error of leaving it out (the RMS of the octave's height about
// the mean that band limiting keeps when it drops the octave, docs/math.md 12, and its RMS slope
// angle). An octave belongs in a tile once keeping it clearly costs less than dropping
// it: the margin of a kind (kBandMargin in layers.hpp) is the smallest tabulated c where Hermite's
// height and slope ratios are both at most 1/sqrt(2) (keeping halves the squared error of
// dropping, 3 dB). Bilinear is shown beside Hermite for scale.
//   bench_bandlimit [--points K]
#include <cmath>
#include <cstdio>
#include <cstring>
#include <functional>
#include <random>
#include <string>
#include <vector>

#include <glm/geometric.hpp>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/tile_key.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith::terrain;

namespace {

constexpr double kRadius = 1.0e6;
constexpr int kLevel = 4, kN = 33;

struct Errors {
  double keepH, keepN, dropH, dropN;  // RMS height (m) and RMS normal angle (rad)
};

double angle(const glm::dvec3& a, const glm::dvec3& b) {
  return std::atan2(glm::length(glm::cross(a, b)), glm::dot(a, b));
}

Errors measure(const NodePtr& layer, SampleMethod m, int points) {
  WorldDesc d;
  d.name = "bandlimit-probe";
  d.shape.kind = ShapeKind::Sphere;
  d.shape.radiusMeters = kRadius;
  d.height = layer;
  d.tiles.N = kN;
  d.bandLimit = false;  // the tile holds the octave whatever its size
  const Body b(d);
  // What a tile holds in the octave's place when it leaves it out: the constant mean (0 for fBm).
  const double left = bandLimit(layer, 1.0)->eval(glm::dvec3(1, 0, 0)).value;
  // Tiles near a face centre and near a face corner (texels differ by ~6 % in size).
  const std::uint32_t n = 1u << kLevel;
  const TileKey keys[4] = {TileKey::make(0, kLevel, n / 2, n / 2), TileKey::make(2, kLevel, n / 2 - 1, n / 2),
                           TileKey::make(4, kLevel, 0, 0), TileKey::make(1, kLevel, n - 1, 1)};
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> u(0.0, 1.0);
  double kh = 0, kn = 0, dh = 0, dn = 0;
  int count = 0;
  for (const TileKey& k : keys) {
    const auto tile = b.tile(k);
    for (int i = 0; i < points; ++i) {
      const glm::dvec2 st{u(rng), u(rng)};
      const SurfaceSample s = sampleSurface(*tile, m, st, b.referenceRadius());
      const SurfacePoint ref = b.surfaceAt(s.direction, Source::direct());
      const double e = b.referenceRadius() + s.height - ref.radiusMeters;
      kh += e * e;
      const double en = angle(s.normal, ref.normal);
      kn += en * en;
      const double h = ref.radiusMeters - kRadius - left;
      dh += h * h;
      const double a = angle(ref.normal, s.direction);
      dn += a * a;
      ++count;
    }
  }
  return {std::sqrt(kh / count), std::sqrt(kn / count), std::sqrt(dh / count), std::sqrt(dn / count)};
}

}  // namespace

int main(int argc, char** argv) {
  int points = 3000;
  for (int i = 1; i + 1 < argc; ++i)
    if (std::strcmp(argv[i], "--points") == 0) points = std::atoi(argv[i + 1]);
  const double cs[] = {0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 3.0, 4.0};
  const LayerContext ctx{kRadius};
  // The texel spacing in x units at the face centre (where most of the four tiles lie).
  const double texel = (3.14159265358979323846 / 2) / double(1 << kLevel) / (kN - 1);
  struct Kind {
    const char* name;
    std::function<NodePtr(double cellX)> make;
    double margin;  // what layers.hpp uses
  };
  auto noise = [](NoiseBasis b, double cellX) {
    NoiseParams p;
    p.basis = b;
    p.octaves = 1;
    p.wavelengthMeters = cellX * kRadius;
    p.amplitudeMeters = 100.0;
    p.seed = 11;
    return p;
  };
  const std::vector<Kind> kinds = {
      {"fbm perlin", [&](double c) { return makeFbm(ctx, noise(NoiseBasis::Perlin, c)); },
       kBandMargin.fbm},
      {"fbm simplex", [&](double c) { return makeFbm(ctx, noise(NoiseBasis::Simplex, c)); },
       kBandMargin.fbm * kBandMargin.simplexFactor},
      {"billow perlin", [&](double c) { return makeBillow(ctx, noise(NoiseBasis::Perlin, c)); },
       kBandMargin.billow},
      {"ridged perlin",
       [&](double c) {
         RidgedParams r;
         r.noise = noise(NoiseBasis::Perlin, c);
         return makeRidged(ctx, r);
       },
       kBandMargin.ridged},
      {"eroded perlin",
       [&](double c) {
         ErodedParams e;
         e.noise = noise(NoiseBasis::Perlin, c);
         return makeEroded(ctx, e);
       },
       kBandMargin.eroded},
      {"craters",
       [&](double c) {
         CraterParams p;
         p.maxRadiusMeters = 0.5 * c * kRadius;  // diameter c in x units
         p.classes = 1;
         p.density = 1.0;
         p.seed = 5;
         return makeCraters(ctx, p);
       },
       kBandMargin.craters},
  };
  std::printf("# one octave (crater class) of c texels per cell (diameter); level %d, N = %d, "
              "%d points in each of 4 tiles\n",
              kLevel, kN, points);
  std::printf("# ratio = error keeping it in the tile / error leaving it out (< 1: keep)\n");
  std::printf("%-14s %5s | %9s %9s | %9s %9s | %9s %9s\n", "kind", "c", "H height", "H slope",
              "BL height", "BL slope", "drop h m", "drop deg");
  std::string summary;
  for (const Kind& k : kinds) {
    double chosen = 0;
    for (double c : cs) {
      const NodePtr layer = k.make(c * texel);
      const Errors h = measure(layer, SampleMethod::Hermite, points);
      const Errors bl = measure(layer, SampleMethod::Bilinear, points);
      std::printf("%-14s %5.2f | %9.3f %9.3f | %9.3f %9.3f | %9.3g %9.3g\n", k.name, c,
                  h.keepH / h.dropH, h.keepN / h.dropN, bl.keepH / bl.dropH, bl.keepN / bl.dropN,
                  h.dropH, h.dropN * 180 / 3.14159265358979323846);
      if (chosen == 0 && h.keepH / h.dropH <= std::sqrt(0.5) && h.keepN / h.dropN <= std::sqrt(0.5))
        chosen = c;
    }
    char line[160];
    std::snprintf(line, sizeof line, "%-14s measured margin %.2f texels, kBandMargin %.2f\n", k.name,
                  chosen, k.margin);
    summary += line;
  }
  std::printf("\n%s", summary.c_str());
  return 0;
}
