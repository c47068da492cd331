// worldgen: the world-generation CLI (validate, query, sample; render/bake/export/report come
// with later issues). Every command takes an optional WORLD: a path to a .toml file, the name of
// a shipped world (earth, mars, moon, rubble, bilobe, default), or nothing for the embedded
// default world.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <numbers>
#include <random>
#include <sstream>

#include <CLI/CLI.hpp>
#include <glm/geometric.hpp>

#include "bake_cmd.hpp"
#include "export_cmd.hpp"
#ifdef REGOLITH_HAS_ENGINE
#include "render_cmd.hpp"
#include "report_cmd.hpp"
#endif
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/layer_kinds.hpp"
#include "regolith/terrain/mesh.hpp"
#include "regolith/terrain/noise.hpp"
#include "regolith/terrain/noise_simd.hpp"
#include "regolith/terrain/tile_store.hpp"
#include "regolith/terrain/world.hpp"
#include "regolith/tools/cli.hpp"
#include "regolith/tools/files.hpp"
#include "regolith/tools/worlds.hpp"

using namespace regolith;
using namespace regolith::terrain;
using tools::numberList;
using tools::openWorld;

namespace {

using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}

void printInfo(const WorldDesc& w, const Body& b, double buildMs) {
  std::printf("world: %s (%s)\n", w.name.c_str(), w.file.c_str());
  std::printf("body: %s, shape %s", toString(w.body), toString(w.shape.kind));
  switch (w.shape.kind) {
    case ShapeKind::Sphere: std::printf(", radius %.3f m\n", w.shape.radiusMeters); break;
    case ShapeKind::Ellipsoid:
      std::printf(", a = %.3f m, f = 1/%.9g\n", w.shape.equatorialMeters, 1.0 / w.shape.flattening);
      break;
    case ShapeKind::Mesh:
      std::printf(", mesh %s (scale %g), mean radius %.3f m\n", w.shape.meshPath.c_str(),
                  w.shape.meshScale, w.shape.radiusMeters);
      break;
    case ShapeKind::Sh:
      std::printf(", spherical harmonics %s%s order %d (%zu coefficients, %s), r = %g m + %g m x f, mean radius %.6g m\n",
                  toString(w.shape.sh.basis), w.shape.sh.legacy ? " (legacy)" : "", w.shape.sh.order,
                  w.shape.sh.coefficients.size(), w.shape.shSource.c_str(), w.shape.shOffset,
                  w.shape.shScale, w.shape.radiusMeters);
      break;
  }
  if (const auto& r = b.shapeReport())
    std::printf("shape model: %zu triangles, loaded with its BVH in %.2f s; %zu exact rays baked into "
                "level-%d N=%d Hermite tiles in %.2f s; radius %.3f .. %.3f m; not star-shaped: "
                "%.3f %% of directions\n",
                r->triangles, r->levelSetSeconds, r->raysCast, r->bakeLevel,
                r->bakeN, r->bakeSeconds, r->minRadius, r->maxRadius, 100.0 * r->nonStarFraction);
  std::printf("bounding shell: %.3f .. %.3f m (reference radius %.3f m)\n", b.minRadius(),
              b.maxRadius(), b.referenceRadius());
  std::printf("layers (%zu):\n", w.layers.size());
  for (const auto& l : w.layers)
    std::printf("  %-12s %-8s %s%s\n", l.name.empty() ? "-" : l.name.c_str(), l.type.c_str(),
                l.description.c_str(), l.visible ? "" : "  [hidden: mask only]");
  if (w.seaLevelMeters) std::printf("sea level: %.3f m\n", *w.seaLevelMeters);
  std::printf("tiles: N=%d padding=%d projection=%s twist=%s max_level=%d (query level %d)\n",
              w.tiles.N, w.tiles.pad, toString(w.tiles.projection), toString(w.tiles.twist),
              w.maxLevel, b.defaultLevel());
  std::printf("render: sun (%.3f, %.3f, %.3f), camera lat %.4f lon %.4f alt %.1f m heading %.1f pitch %.1f\n",
              w.sunDirection.x, w.sunDirection.y, w.sunDirection.z, w.camera.latDeg,
              w.camera.lonDeg, w.camera.altitudeMeters, w.camera.headingDeg, w.camera.pitchDeg);
  std::string used, out;
  for (const auto& f : w.usedFeatures) used += (used.empty() ? "" : ", ") + f;
  for (const auto& f : w.leftOut) out += (out.empty() ? "" : ", ") + f;
  std::printf("uses: %s\n", used.c_str());
  std::printf("left out (not built into this run): %s\n", out.empty() ? "nothing" : out.c_str());
  {
    std::string layers;
    for (const auto& f : w.usedFeatures)
      if (f.rfind("layer:", 0) == 0 || f == "warp" || f == "mask") layers += " " + f;
    {
      const auto& L = w.look;
      if (L.atmosphere) {
        const auto& a = *L.atmosphere;
        std::printf("look: atmosphere %s (%.0f km; Rayleigh %.3g/%.3g/%.3g 1/m, H %.0f m; Mie %.3g 1/m, H %.0f m, g %.2f; "
                    "ozone %s; diffuse field read to SH band %d): LUTs built at load, shaded as specialization constants",
                    a.preset.empty() ? "custom" : a.preset.c_str(), a.thicknessMeters / 1e3, a.rayleighScattering.x,
                    a.rayleighScattering.y, a.rayleighScattering.z, a.rayleighScaleHeight, a.mieScattering.y,
                    a.mieScaleHeight, a.mieG, a.ozoneHalfWidthMeters > 0 ? "yes" : "none", a.diffuseOrder);
      } else {
        std::printf("look: no atmosphere (no atmosphere code is compiled: a specialization constant)");
      }
      std::printf("; %zu material rule%s; sun %.0f lux, exposure EV100 %.1f; shadows by a second march\n",
                  L.materials.size(), L.materials.size() == 1 ? "" : "s", L.sunIlluminanceLux, L.exposureEv100);
    }
    std::printf("render variant: raymarch.comp (camera-relative fp32; raymarch64.comp for --precision fp64), "
                "method, projection and sea as specialization constants (one pipeline per method; %s); "
                "reference = generated GLSL with only:%s%s\n",
                w.seaLevelMeters ? "the sea is marched with the terrain" : "no sea code",
                layers.c_str(),
                w.shape.kind == ShapeKind::Mesh || w.shape.kind == ShapeKind::Sh
                    ? " (no GPU port of this base shape: worldgen report casts its reference on the CPU)"
                    : "");
  }
  std::printf("SIMD target: %s; OpenVDB in this build: %s\n", simd::activeTargetName().c_str(),
              buildHasOpenVDB() ? "yes" : "no");
  std::printf("body built in %.1f ms\n", buildMs);
}

void printPointJson(const Body& b, const SurfacePoint& p) {
  const glm::dmat3 enu = b.enuFrame(p.latDeg, p.lonDeg);
  std::printf("{\"lat\": %.12g, \"lon\": %.12g, \"height\": %.9g, \"geodetic_height\": %.9g, "
              "\"radius\": %.12g, \"level\": %d,\n \"point\": [%.12g, %.12g, %.12g],\n"
              " \"normal\": [%.12g, %.12g, %.12g], \"slope_deg\": %.9g,\n"
              " \"enu\": {\"east\": [%.12g, %.12g, %.12g], \"north\": [%.12g, %.12g, %.12g], "
              "\"up\": [%.12g, %.12g, %.12g]}}\n",
              p.latDeg, p.lonDeg, p.heightMeters, p.geodeticHeightMeters, p.radiusMeters, p.level,
              p.position.x, p.position.y, p.position.z, p.normal.x, p.normal.y, p.normal.z,
              p.slopeDeg, enu[0].x, enu[0].y, enu[0].z, enu[1].x, enu[1].y, enu[1].z, enu[2].x,
              enu[2].y, enu[2].z);
}

void printPoint(const Body& b, const SurfacePoint& p) {
  const glm::dmat3 enu = b.enuFrame(p.latDeg, p.lonDeg);
  std::printf("source: %s\n", p.level < 0 ? "reference (direct evaluation)"
                                          : ("Hermite tiles, level " + std::to_string(p.level)).c_str());
  std::printf("height (radial, above the reference surface): %.4f m\n", p.heightMeters);
  std::printf("geodetic height of the surface point: %.4f m at lat %.9f lon %.9f\n",
              p.geodeticHeightMeters, p.latDeg, p.lonDeg);
  std::printf("point (body frame): (%.4f, %.4f, %.4f) m, radius %.4f m\n", p.position.x,
              p.position.y, p.position.z, p.radiusMeters);
  std::printf("normal: (%.9f, %.9f, %.9f), slope %.4f deg\n", p.normal.x, p.normal.y, p.normal.z,
              p.slopeDeg);
  std::printf("ENU: east (%.6f, %.6f, %.6f) north (%.6f, %.6f, %.6f) up (%.6f, %.6f, %.6f)\n",
              enu[0].x, enu[0].y, enu[0].z, enu[1].x, enu[1].y, enu[1].z, enu[2].x, enu[2].y,
              enu[2].z);
}

int runSample(const Body& b, int level) {
  std::printf("\nsamples at level %d (Hermite 2x2 from baked tiles vs direct evaluation):\n", level);
  std::printf("%9s %9s %13s %13s %10s  %s\n", "lat", "lon", "tile h [m]", "direct h [m]", "dh [m]",
              "normal (body frame)");
  const double pts[][2] = {{0, 0},        {35.2, 139.7}, {-45, -120},
                           {89.9, 10},    {35.26, 45},   {-10, 179.99}};
  const auto t0 = Clock::now();
  for (const auto& p : pts) {
    const SurfacePoint s = b.surfaceAtLatLon(p[0], p[1], Source::tiles(level));
    const SurfacePoint r = b.surfaceAtLatLon(p[0], p[1], Source::direct());
    std::printf("%9.3f %9.3f %13.4f %13.4f %10.2e  (%.6f, %.6f, %.6f)\n", p[0], p[1],
                s.heightMeters, r.heightMeters, s.heightMeters - r.heightMeters, s.normal.x,
                s.normal.y, s.normal.z);
  }
  const double ms = msSince(t0);
  const double perTile = double(b.cachedBytes()) / double(b.bakeTile(TileKey::make(0, level, 0, 0)).bytes());
  std::printf("\n%d tiles of %d^2 (+%d padding) baked and sampled in %.1f ms\n", int(perTile + 0.5),
              b.desc().tiles.N, b.desc().tiles.pad, ms);
  return 0;
}

// A contact-binary ("bilobed") asteroid: an icosphere displaced by a positive radial function
// (two lobes along +-X joined by a neck, plus low-frequency bumps), so it is star-shaped by
// construction. Radius ~ `radius` metres.
TriangleMesh makeBilobe(double radius, int subdiv, std::uint32_t seed) {
  TriangleMesh m;
  const double t = (1.0 + std::sqrt(5.0)) / 2.0;
  m.vertices = {{-1, t, 0}, {1, t, 0}, {-1, -t, 0}, {1, -t, 0}, {0, -1, t}, {0, 1, t},
                {0, -1, -t}, {0, 1, -t}, {t, 0, -1}, {t, 0, 1}, {-t, 0, -1}, {-t, 0, 1}};
  m.triangles = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11}, {1, 5, 9}, {5, 11, 4},
                 {11, 10, 2}, {10, 7, 6}, {7, 1, 8},  {3, 9, 4},  {3, 4, 2},   {3, 2, 6}, {3, 6, 8},
                 {3, 8, 9},  {4, 9, 5},  {2, 4, 11},  {6, 2, 10}, {8, 6, 7},   {9, 8, 1}};
  for (auto& v : m.vertices) v = glm::normalize(v);
  for (int s = 0; s < subdiv; ++s) {
    std::map<std::pair<std::uint32_t, std::uint32_t>, std::uint32_t> mid;
    auto midpoint = [&](std::uint32_t a, std::uint32_t b) {
      const auto key = std::minmax(a, b);
      auto it = mid.find(key);
      if (it != mid.end()) return it->second;
      m.vertices.push_back(glm::normalize(m.vertices[a] + m.vertices[b]));
      const auto id = static_cast<std::uint32_t>(m.vertices.size() - 1);
      mid[key] = id;
      return id;
    };
    std::vector<std::array<std::uint32_t, 3>> next;
    for (const auto& tr : m.triangles) {
      const auto a = midpoint(tr[0], tr[1]), b = midpoint(tr[1], tr[2]), c = midpoint(tr[2], tr[0]);
      next.push_back({tr[0], a, c});
      next.push_back({tr[1], b, a});
      next.push_back({tr[2], c, b});
      next.push_back({a, b, c});
    }
    m.triangles = std::move(next);
  }
  for (auto& v : m.vertices) {
    const double x = v.x;
    // Two lobes (x^2 term) with a neck (x^4 term); r in about [0.62, 1.0] of radius.
    double r = 0.62 + 0.62 * x * x - 0.24 * x * x * x * x;
    r *= 1.0 + 0.06 * fbmScalar(FbmSpec{NoiseBasis::Perlin, 4, 1.5, 2.0, 0.5, seed}, v).value;
    v *= radius * r;
  }
  return m;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"worldgen: validate, query and sample Regolith worlds"};
  app.require_subcommand(1);
  std::string world;
  auto* info = app.add_subcommand("info", "validate a world and print what it uses and leaves out");
  info->add_option("world", world, "world file, shipped world name, or empty for the default");
  bool kinds = false;
  info->add_flag("--kinds", kinds, "print every layer kind's parameter table (Markdown) instead");

  auto* query = app.add_subcommand("query", "height, normal, point and ENU frame at a lat/lon");
  query->add_option("world", world, "world file, shipped world name, or empty for the default");
  double lat = 0, lon = 0;
  int level = -1;
  bool reference = false, json = false;
  query->add_option("--lat", lat, "latitude, degrees")->required()->check(CLI::Range(-90.0, 90.0));
  query->add_option("--lon", lon, "longitude, degrees")->required();
  auto* lvl = query->add_option("--level", level, "tile level (0..28)")->check(CLI::Range(0, kMaxTileLevel));
  query->add_flag("--reference", reference, "direct evaluation of the height graph")->excludes(lvl);
  query->add_flag("--json", json, "print JSON");

  auto* sample = app.add_subcommand("sample", "bake tiles and compare sampled heights with direct evaluation");
  sample->add_option("world", world, "world file, shipped world name, or empty for the default");
  int sampleLevel = 6;
  sample->add_option("--level", sampleLevel, "tile level (0..28)")->check(CLI::Range(0, kMaxTileLevel));

#ifdef REGOLITH_HAS_ENGINE
  auto* render = app.add_subcommand("render", "render an image with the Vulkan raymarcher");
  render->add_option("world", world, "world file, shipped world name, or empty for the default");
  RenderArgs ra;
  std::string camera, size = "640x360";
  render->add_option("--camera", camera, "lat,lon,alt[,heading,pitch] (degrees, metres)");
  render->add_option("--size", size, "WxH");
  render->add_option("--method", ra.method, "nearest|bilinear|bicubic|fastbicubic|hermite|reference");
  render->add_option("--level", ra.level, "uniform tile level (default: the streaming quadtree)")
      ->check(CLI::Range(0, 8));
  render->add_option("-o,--output", ra.output, "output image (.png, or .exr with --exr)");
  render->add_flag("--exr", ra.exr, "write an EXR: linear radiance before tone mapping, depth (Z) and normals (N.X, N.Y, N.Z)");
  render->add_flag("--stats", ra.stats, "print steps per pixel");
  render->add_option("--frames", ra.frames, "frames to time (median)")->check(CLI::Range(1, 100));
  render->add_option("--max-tiles", ra.maxTiles, "tile budget of the streaming selection")
      ->check(CLI::Range(6, 20000));
  render->add_option("--pixels-per-texel", ra.pixelsPerTexel,
                     "streaming target: a tile splits while its texels cover more pixels than this")
      ->check(CLI::Range(0.1, 64.0));
  render->add_option("--precision", ra.precision,
                     "march precision: fp32 (camera-relative floats, any device) or fp64 (needs shaderFloat64)")
      ->check(CLI::IsMember({"fp32", "fp64"}));
  render->add_option("--step-bound", ra.stepBound,
                     "safe-step bound: along-ray (the gap's closing rate m - w.d; default) or lipschitz "
                     "(sqrt(1 + m^2) for every step)")
      ->check(CLI::IsMember({"along-ray", "lipschitz"}));
  std::string look = "full", sun;
  render->add_option("--look", look, "full (atmosphere, shadows, materials, water, exposure) or plain (fixed shading)")
      ->check(CLI::IsMember({"full", "plain"}));
  render->add_option("--sun", sun, "azimuth,elevation of the sun at the camera's position (degrees; default: the world's sun)");
  render->add_flag("--no-shadows", ra.noShadows, "full look without the shadow march");
  render->add_flag("--antialias", ra.antialias,
                   "full look: adaptive supersampling of edges (about 1.5x the frame, and its pipeline's compile at load)");
  render->add_option("--accumulate", ra.accumulate,
                     "the image is the mean of N frames whose samples move within each pixel (temporal "
                     "accumulation, as the flythrough at rest); the frames timed are those N")
      ->check(CLI::Range(2, 256));
  render->add_option("--relaxation", ra.relaxation,
                     "over-relaxation of the safe step, [1, 1.99) (1: plain safe steps)")
      ->check(CLI::Range(1.0, 1.99));

  auto* report = app.add_subcommand("report", "error against run time: every method, side by side");
  ReportArgs rep;
  std::vector<std::string> repWorlds;
  std::string repViews, repNs = "16,32,48", repMethods = "all", repSize;
  bool repReplot = false;
  report->add_option("worlds", repWorlds, "world files or shipped world names");
  report->add_flag("--replot", repReplot, "redraw the plots of the report in -o from its results.csv, measuring nothing");
  report->add_option("--views", repViews, "orbit,mid,low,grazing,corner,pole,specular");
  report->add_option("--N", repNs, "comma-separated tile sizes");
  report->add_option("--methods", repMethods, "all, or a comma-separated list");
  report->add_option("-o,--output", rep.outDir, "output folder")->required();
  report->add_flag("--quick", rep.quick, "small images, views mid and low, N = 16,32 (about 2 minutes)");
  report->add_option("--size", repSize, "WxH (default 192x108; quick 160x90)");
  report->add_option("--look", rep.look, "plain (default: fixed shading, so methods compare geometry) or full")
      ->check(CLI::IsMember({"full", "plain"}));
  report->add_option("--hit-fraction", rep.hitFraction,
                     "every march (references and methods) stops where the gap is below this fraction of a pixel footprint (default 0.25)")
      ->check(CLI::Range(0.01, 1.0));
  report->add_option("--max-steps", rep.maxSteps,
                     "step cap of every march (references and methods; default 2048, the renderer's own is 256)")
      ->check(CLI::Range(16, 4096));
#endif

  auto* mk = app.add_subcommand("make-shape", "write the bilobed asteroid mesh that worlds/bilobe.toml uses");
  std::string out;
  double radius = 350.0;
  int subdiv = 5;
  mk->add_option("-o,--output", out, "OBJ file to write")->required();
  mk->add_option("--radius", radius, "half length, metres");
  mk->add_option("--subdiv", subdiv, "icosphere subdivisions")->check(CLI::Range(1, 7));

  // Tile store and exports (bake_cmd.cpp, export_cmd.cpp; docs/bake.md).
  auto* bake = app.add_subcommand("bake", "bake tiles into a crash-safe, resumable tile store");
  bake->add_option("world", world, "world file, shipped world name, or empty for the default");
  tools::BakeArgs ba;
  bake->add_option("--max-level", ba.maxLevel, "deepest level (all levels 0..L are baked)")
      ->required()->check(CLI::Range(0, kMaxTileLevel));
  auto* bakeFaces = bake->add_option("--faces", ba.faces, "comma-separated cube faces 0..5 (default all)");
  bake->add_option("--region", ba.region, "lat0,lon0,lat1,lon1 in degrees (lon0 > lon1 crosses the date line)")
      ->excludes(bakeFaces);
  auto* shardOpt = bake->add_option("--shard", ba.shard, "i/n: bake the i-th of n deterministic slices of the keys");
  auto* shardEnv = bake->add_flag("--shard-from-env", ba.shardFromEnv,
                                  "i/n from the job array: Slurm, Grid Engine, or PBS with --shard-count")
                       ->excludes(shardOpt);
  bake->add_option("--shard-count", ba.shardCount, "with --shard-from-env: the array's size (PBS exports none)")
      ->needs(shardEnv)->check(CLI::Range(1, 1 << 30));
  bake->add_flag("--mpi", ba.mpi, "under mpirun: rank 0 hands out keys, each rank bakes one part of a store set "
                                  "(a folder), rank 0 indexes it")
      ->excludes(shardOpt)->excludes(shardEnv);
  bake->add_option("--threads", ba.threads, "bake threads (default: all cores)")->check(CLI::Range(1, 1024));
  bake->add_option("--batch", ba.batch, "tiles per transaction (default: adaptive)")->check(CLI::Range(1, 100000));
  bake->add_option("-o,--output", ba.output, "tile store (SQLite file, or a store set's folder); an existing one is resumed")->required();
  bake->add_flag("--quiet", ba.quiet, "no progress output");

  auto* merge = app.add_subcommand("merge", "merge shard stores of one world into one store");
  tools::MergeArgs ma;
  merge->add_option("output", ma.output, "store to create or extend")->required();
  merge->add_option("inputs", ma.inputs, "shard stores")->required();

  auto* index = app.add_subcommand("index", "write the index of a store set: a folder of part-NNNN stores");
  std::string indexDir;
  index->add_option("folder", indexDir, "the store set's folder")->required();

  auto* verify = app.add_subcommand("verify", "check every tile's checksum in a store (exit 1 on corruption)");
  tools::VerifyArgs va;
  std::string verifyWorld;
  verify->add_option("store", va.store, "tile store")->required();
  verify->add_option("--world", verifyWorld, "also check the world hash against this world");
  verify->add_option("--bench", va.bench, "time K reads against K fresh bakes and compare them (needs --world)")
      ->check(CLI::Range(1, 1000000));

  auto* exp = app.add_subcommand("export", "export heightmaps, Hermite tiles, meshes or OpenVDB level sets");
  exp->add_option("world", world, "world file, shipped world name, or empty for the default");
  tools::ExportArgs ea;
  exp->add_option("--what", ea.what, "heightmap | hermite | mesh | vdb")->required();
  exp->add_option("-o,--output", ea.output, "output file (hermite: prefix of PREFIX_face<k>.exr)")->required();
  exp->add_option("--size", ea.size, "heightmap WxH (equirectangular)");
  exp->add_option("--level", ea.level, "tile level")->check(CLI::Range(0, kMaxTileLevel));
  exp->add_flag("--reference", ea.reference, "heightmap: direct evaluation instead of tiles");
  exp->add_option("--region", ea.region, "mesh: lat0,lon0,lat1,lon1 in degrees");
  exp->add_option("--mesh-n", ea.meshN, "mesh: vertices per tile edge")->check(CLI::Range(2, 257));
  exp->add_option("--voxel", ea.voxel, "vdb: voxel size in metres");
  // Streaming from a baked store instead of producing tiles (Body::attachStore).
  std::string storePath;
  for (auto* c : {query, sample, exp}) c->add_option("--store", storePath, "read tiles from this baked store (same world)");
#ifdef REGOLITH_HAS_ENGINE
  render->add_option("--store", storePath, "read tiles from this baked store (same world)");
#endif
  if (const auto rc = tools::parseCommandLine(app, "worldgen", argc, argv)) return *rc;

  return tools::guarded("worldgen", [&]() -> int {
    if (*info && kinds) {
      std::fputs(layerKindsMarkdown().c_str(), stdout);
      return 0;
    }
    if (*mk) {
      const TriangleMesh m = makeBilobe(radius, subdiv, 7);
      tools::PendingFile pf(out);
      try {
        saveObj(m, pf.temp().string());
      } catch (const Error& e) {
        throw Error(out + ": write failed (disk full or over a file-size limit?)");
      }
      pf.commit();
      std::printf("wrote %s: %zu vertices, %zu triangles\n", out.c_str(), m.vertices.size(),
                  m.triangles.size());
      return 0;
    }
    if (*merge) return tools::runMerge(ma);
    if (*index) return tools::runIndex(indexDir);
    if (*verify && verifyWorld.empty()) return tools::runVerify(nullptr, va);
    if (*verify) world = verifyWorld;
#ifdef REGOLITH_HAS_ENGINE
    if (*report) {
      auto split = [](const std::string& s) {
        std::vector<std::string> v;
        std::stringstream ss(s);
        for (std::string t; std::getline(ss, t, ',');)
          if (!t.empty()) v.push_back(t);
        return v;
      };
      if (repReplot) {
        if (!repWorlds.empty()) throw Error("report --replot takes no worlds (it reads -o's results.csv)");
        return replotReport(rep.outDir);
      }
      if (repWorlds.empty()) throw Error("report: name at least one world");
      for (const auto& wname : repWorlds) rep.worlds.push_back(tools::worldFile(wname));
      if (rep.quick) {
        rep.width = 160;
        rep.height = 90;
        rep.frames = 2;
        rep.maxTiles = 150;
        if (repNs == "16,32,48") repNs = "16,32";
        if (repViews.empty()) repViews = "mid,low";
      }
      if (repViews.empty()) repViews = "orbit,mid,low,grazing,corner,pole,specular";
      rep.views = split(repViews);
      rep.methods = split(repMethods);
      for (const auto& n : split(repNs)) rep.Ns.push_back(tools::integerArg("--N", n, 4, 257));
      if (rep.Ns.empty()) throw Error("--N: name at least one tile size");
      if (rep.views.empty()) throw Error("--views: name at least one view");
      if (rep.methods.empty()) throw Error("--methods: name at least one method (or all)");
      if (!repSize.empty()) {
        const tools::SizeArg sz = tools::parseSize("--size", repSize, 16, 1920, 1920LL * 1080);
        rep.width = sz.width;
        rep.height = sz.height;
      }
      return runReport(rep);
    }
#endif
    const WorldDesc w = openWorld(world);
    const auto t0 = Clock::now();
    Body body(w);
    const double buildMs = msSince(t0);
    if (*bake) {
      if (ba.mpi) return tools::runBakeMpi(body, ba);
      if (const int ranks = tools::mpiLauncherRanks(); ranks > 1)
        throw Error("bake: started by an MPI launcher as one of " + std::to_string(ranks) +
                    " ranks, but without --mpi: every rank would bake the whole selection; add --mpi");
      return tools::runBake(body, ba);
    }
    if (*verify) return tools::runVerify(&body, va);
    if (!storePath.empty())
      body.attachStore(std::make_shared<const TileStore>(storePath, StoreMode::ReadOnly));
    if (*exp) return tools::runExport(body, ea);
    if (*info) {
      printInfo(w, body, buildMs);
      return 0;
    }
    if (*sample) {
      printInfo(w, body, buildMs);
      return runSample(body, sampleLevel);
    }
#ifdef REGOLITH_HAS_ENGINE
    if (*render) {
      ra.look = look;
      if (!sun.empty()) {
        const std::vector<double> v = numberList("--sun", sun, "azimuth,elevation");
        if (v.size() != 2) throw Error("--sun expects azimuth,elevation; got " + std::to_string(v.size()) + " numbers");
        requireRange("--sun elevation", v[1], -90.0, 90.0);
        ra.sunAzimuth = v[0];
        ra.sunElevation = v[1];
      }
      if (!camera.empty()) {
        const tools::CameraArg c = tools::parseCamera("--camera", camera);
        ra.lat = c.lat;
        ra.lon = c.lon;
        ra.alt = c.alt;
        ra.heading = c.heading;
        ra.pitch = c.pitch;
      }
      const tools::SizeArg sz = tools::parseSize("--size", size, 16, 8192, 4096LL * 4096);
      ra.width = sz.width;
      ra.height = sz.height;
      return runRender(body, ra);
    }
#endif
    if (*query) {
      const Source src = reference ? Source::direct() : Source::tiles(level);
      const SurfacePoint p = body.surfaceAtLatLon(lat, lon, src);
      if (json) printPointJson(body, p);
      else printPoint(body, p);
      return 0;
    }
    return 0;
  });
}
