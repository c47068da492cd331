// worldgen: the world-generation CLI. This slice: `info` and `sample` on the embedded default
// world (the world-file format arrives with the worlds issue).
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numbers>

#include <CLI/CLI.hpp>

#include "regolith/terrain/error.hpp"
#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "regolith/terrain/samplers.hpp"

using namespace regolith;
using namespace regolith::terrain;

namespace {

// The default world: a 1000 km rocky moon with continents, ridges and craters.
struct DefaultWorld {
  double radius = 1.0e6;
  NodePtr graph;
  TileBakeSettings tiles;
  int level = 3;
};

DefaultWorld makeDefaultWorld() {
  DefaultWorld w;
  const LayerContext ctx{w.radius};
  NoiseParams cont;
  cont.octaves = 6;
  cont.wavelengthMeters = 8e5;
  cont.amplitudeMeters = 2500;
  cont.seed = 1;
  RidgedParams ridge;
  ridge.noise.octaves = 6;
  ridge.noise.wavelengthMeters = 2e5;
  ridge.noise.amplitudeMeters = 600;
  ridge.noise.seed = 2;
  CraterParams cr;
  cr.maxRadiusMeters = 2e4;
  cr.depthRatio = 0.1;
  cr.classes = 5;
  cr.density = 0.35;
  cr.seed = 3;
  auto continents = makeFbm(ctx, cont);
  w.graph = makeSum({continents, makeMask(makeRidged(ctx, ridge), continents, 0.0, 1500.0),
                     makeCraters(ctx, cr)});
  w.tiles.N = 65;
  w.tiles.projection = Projection::EquiAngular;
  return w;
}

glm::dvec3 directionFromLatLon(double latDeg, double lonDeg) {
  const double la = latDeg * std::numbers::pi / 180.0, lo = lonDeg * std::numbers::pi / 180.0;
  return {std::cos(la) * std::cos(lo), std::cos(la) * std::sin(lo), std::sin(la)};
}

int runInfo(const DefaultWorld& w) {
  std::printf("world: default (embedded)\n");
  std::printf("body: sphere, radius %.0f m\n", w.radius);
  std::printf("relief bound: +-%.0f m\n", w.graph->maxAbsHeight());
  std::printf("tiles: N=%d pad=%d projection=%s twist=%s\n", w.tiles.N, w.tiles.pad,
              toString(w.tiles.projection), toString(w.tiles.twist));
  std::printf("SIMD target: %s\n", simd::activeTargetName().c_str());
  std::printf("height graph:\n%s", describeGraph(*w.graph).c_str());
  return 0;
}

int runSample(const DefaultWorld& w, int level) {
  runInfo(w);
  std::printf("\nsamples at level %d (Hermite 2x2 from baked tiles vs direct evaluation):\n",
              level);
  std::printf("%8s %8s %12s %12s %10s  %s\n", "lat", "lon", "tile h [m]", "direct h [m]",
              "dh [m]", "normal (body frame)");
  const double pts[][2] = {{0, 0}, {35.2, 139.7}, {-45, -120}, {89.9, 10}, {35.26, 45}, {-10, 179.99}};
  double bakeMs = 0;
  int tiles = 0;
  for (const auto& p : pts) {
    const glm::dvec3 dir = directionFromLatLon(p[0], p[1]);
    const TileKey key = tileContaining(w.tiles.projection, dir, level);
    const auto t0 = std::chrono::steady_clock::now();
    const HermiteTile tile = bakeTile<float>(*w.graph, key, w.tiles, w.radius);
    bakeMs += std::chrono::duration<double, std::milli>(std::chrono::steady_clock::now() - t0).count();
    ++tiles;
    const glm::dvec2 st = key.tileCoord(projectOntoFace(w.tiles.projection, key.face, dir));
    const SurfaceSample s = sampleSurface(tile, SampleMethod::Hermite, st, w.radius);
    const double ref = w.graph->eval(dir).value;
    std::printf("%8.3f %8.3f %12.3f %12.3f %10.2e  (%.6f, %.6f, %.6f)  %s\n", p[0], p[1],
                s.height, ref, s.height - ref, s.normal.x, s.normal.y, s.normal.z,
                key.toString().c_str());
  }
  std::printf("\nbaked %d tiles of %d^2 (+%d padding) in %.2f ms (%.2f ms per tile)\n", tiles,
              w.tiles.N, w.tiles.pad, bakeMs, bakeMs / tiles);
  return 0;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"worldgen: validate, sample and (later) render, bake and report Regolith worlds"};
  app.require_subcommand(1);
  auto* info = app.add_subcommand("info", "describe the embedded default world");
  int level = 6;
  auto* sample = app.add_subcommand("sample", "bake tiles and sample heights and normals");
  sample->add_option("--level", level, "tile level (0..28)")->check(CLI::Range(0, kMaxTileLevel));
  CLI11_PARSE(app, argc, argv);
  try {
    const DefaultWorld w = makeDefaultWorld();
    if (*info) return runInfo(w);
    if (*sample) return runSample(w, level);
  } catch (const regolith::Error& e) {
    std::fprintf(stderr, "worldgen: error: %s\n", e.what());
    return 2;
  }
  return 0;
}
