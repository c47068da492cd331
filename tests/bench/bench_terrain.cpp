// regolith::terrain benchmarks (Google Benchmark). They print timings and never fail: compare
// methods as ratios measured in the same run, single thread.
//
// Names: BM_<Impl>/<function>/<output>[/<target>]
//   Impl     Scalar (double reference, noise.hpp / fbm.hpp) or Simd (noise_simd.hpp batch path)
//   function perlin | simplex (one octave) | fbm8 (8-octave Perlin fBm)
//   output   value | grad (value + analytic gradient) | fd (value + 3 forward differences,
//            i.e. 4 value evaluations and the differencing pass)
//   target   the Highway target forced for the run (AVX3, AVX2, SSE4, SSSE3, EMU128)
// Counter per_pt: time per point (inverted iteration-invariant rate), items_per_second likewise.
//
// Structure: every section registers its benchmarks from a function handed to a Registrar (needed
// for benchmarks registered at run time, like the per-target ones); plain BENCHMARK() macros work
// too. main() runs the registrars and then Google Benchmark. Append new sections at the end.
#include <benchmark/benchmark.h>

#include <cstddef>
#include <cstdint>
#include <glm/geometric.hpp>
#include <glm/vec3.hpp>
#include <random>
#include <string>
#include <vector>

#include "regolith/terrain/fbm.hpp"
#include "regolith/terrain/noise.hpp"
#include "regolith/terrain/noise_simd.hpp"

namespace {

namespace rt = regolith::terrain;
namespace simd = regolith::terrain::simd;

// ------------------------------------------------------------------ shared scaffolding
std::vector<void (*)()>& registrars() {
  static std::vector<void (*)()> r;
  return r;
}
struct Registrar {
  explicit Registrar(void (*fn)()) { registrars().push_back(fn); }
};

// Reports time per point: per_pt (s/pt, printed with an SI prefix, e.g. 1.2ns) and items/s.
void setPerPoint(benchmark::State& st, std::size_t pointsPerIteration) {
  st.SetItemsProcessed(static_cast<std::int64_t>(st.iterations()) *
                       static_cast<std::int64_t>(pointsPerIteration));
  st.counters["per_pt"] = benchmark::Counter(
      static_cast<double>(pointsPerIteration),
      benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
}

// Forces a Highway target for the lifetime of the object (0 = default dispatch).
struct ScopedTarget {
  explicit ScopedTarget(std::int64_t id) { simd::forceTarget(id); }
  ~ScopedTarget() { simd::forceTarget(0); }
  ScopedTarget(const ScopedTarget&) = delete;
  ScopedTarget& operator=(const ScopedTarget&) = delete;
};

struct PointSet {
  std::vector<double> x, y, z;
  std::size_t size() const { return x.size(); }
  glm::dvec3 operator[](std::size_t i) const { return {x[i], y[i], z[i]}; }
};

// n points within 1 % of the sphere of radius r (uniform random directions), fixed seed.
PointSet spherePoints(std::size_t n, double r, std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  std::normal_distribution<double> gauss;
  std::uniform_real_distribution<double> shell(0.99, 1.01);
  PointSet p;
  p.x.resize(n);
  p.y.resize(n);
  p.z.resize(n);
  for (std::size_t i = 0; i < n; ++i) {
    const glm::dvec3 d =
        glm::normalize(glm::dvec3{gauss(rng), gauss(rng), gauss(rng)}) * (r * shell(rng));
    p.x[i] = d.x;
    p.y[i] = d.y;
    p.z[i] = d.z;
  }
  return p;
}

// ------------------------------------------------------------------ noise
constexpr std::size_t kNoisePoints = 1000000;
constexpr double kNoiseK = 1e3;          // lattice units per unit x (radius / wavelength)
constexpr double kFdStepLattice = 1e-3;  // forward-difference step, lattice units
constexpr std::uint32_t kNoiseSeed = 1u;

enum class Func { Perlin, Simplex, Fbm8 };
enum class Output { Value, Grad, Fd };
const char* funcName(Func f) {
  return f == Func::Perlin ? "perlin" : f == Func::Simplex ? "simplex" : "fbm8";
}
const char* outputName(Output o) {
  return o == Output::Value ? "value" : o == Output::Grad ? "grad" : "fd";
}

rt::FbmSpec fbm8Spec() {
  rt::FbmSpec s;
  s.basis = rt::NoiseBasis::Perlin;
  s.octaves = 8;
  s.k0 = kNoiseK;
  s.seed = kNoiseSeed;
  return s;
}

// Inputs: for one-octave noise the lattice coordinates p = k x; for fBm the points x themselves.
// Index 0 is the set itself, 1..3 the set shifted by the FD step along x, y, z.
struct NoiseInputs {
  PointSet base[2];  // [0] lattice coordinates (k x), [1] unit-sphere points x
  std::vector<double> shifted[2][3];
  double step[2];  // FD step in the set's own units
};

const NoiseInputs& noiseInputs() {
  static const NoiseInputs in = [] {
    NoiseInputs r;
    r.base[1] = spherePoints(kNoisePoints, 1.0, 2024);
    r.base[0] = r.base[1];
    for (std::size_t i = 0; i < kNoisePoints; ++i) {
      r.base[0].x[i] *= kNoiseK;
      r.base[0].y[i] *= kNoiseK;
      r.base[0].z[i] *= kNoiseK;
    }
    // fBm: the step in x is the lattice step of the finest octave.
    r.step[0] = kFdStepLattice;
    r.step[1] = kFdStepLattice / (kNoiseK * 128.0);
    for (int s = 0; s < 2; ++s) {
      const std::vector<double>* axes[3] = {&r.base[s].x, &r.base[s].y, &r.base[s].z};
      for (int a = 0; a < 3; ++a) {
        r.shifted[s][a] = *axes[a];
        for (double& v : r.shifted[s][a]) v += r.step[s];
      }
    }
    return r;
  }();
  return in;
}

double scalarValue(Func f, const glm::dvec3& q) {
  switch (f) {
    case Func::Perlin:
      return rt::perlin(kNoiseSeed, q);
    case Func::Simplex:
      return rt::simplex(kNoiseSeed, q);
    case Func::Fbm8:
      return rt::fbmScalar(fbm8Spec(), q).value;
  }
  return 0.0;
}
rt::NoiseSample scalarGrad(Func f, const glm::dvec3& q) {
  switch (f) {
    case Func::Perlin:
      return rt::perlinGrad(kNoiseSeed, q);
    case Func::Simplex:
      return rt::simplexGrad(kNoiseSeed, q);
    case Func::Fbm8:
      return rt::fbmScalar(fbm8Spec(), q);
  }
  return {};
}

// Scalar reference. Note: the reference's value-only entry points (perlin, simplex, and
// fbmScalar(..).value) evaluate the gradient internally, so value ~ grad in cost here.
void BM_Scalar(benchmark::State& st, Func f, Output o) {
  const NoiseInputs& in = noiseInputs();
  const int s = f == Func::Fbm8 ? 1 : 0;
  const PointSet& p = in.base[s];
  const double h = in.step[s];
  for (auto _ : st) {
    double acc = 0.0;
    for (std::size_t i = 0; i < p.size(); ++i) {
      const glm::dvec3 q = p[i];
      if (o == Output::Value) {
        acc += scalarValue(f, q);
      } else if (o == Output::Grad) {
        const rt::NoiseSample n = scalarGrad(f, q);
        acc += n.value + n.grad.x + n.grad.y + n.grad.z;
      } else {
        const double v = scalarValue(f, q);
        const double gx = (scalarValue(f, q + glm::dvec3{h, 0, 0}) - v) / h;
        const double gy = (scalarValue(f, q + glm::dvec3{0, h, 0}) - v) / h;
        const double gz = (scalarValue(f, q + glm::dvec3{0, 0, h}) - v) / h;
        acc += v + gx + gy + gz;
      }
    }
    benchmark::DoNotOptimize(acc);
  }
  setPerPoint(st, p.size());
}

struct SimdOut {
  std::vector<float> v, gx, gy, gz, vx, vy, vz;
  explicit SimdOut(std::size_t n) : v(n), gx(n), gy(n), gz(n), vx(n), vy(n), vz(n) {}
};

void simdCall(Func f, const double* x, const double* y, const double* z, std::size_t n, float* v,
              float* gx, float* gy, float* gz) {
  if (f == Func::Fbm8) {
    simd::fbmBatch(fbm8Spec(), x, y, z, n, v, gx, gy, gz);
  } else {
    simd::noiseBatch(f == Func::Perlin ? rt::NoiseBasis::Perlin : rt::NoiseBasis::Simplex,
                     kNoiseSeed, x, y, z, n, v, gx, gy, gz);
  }
}

void BM_Simd(benchmark::State& st, Func f, Output o, std::int64_t target) {
  const ScopedTarget forced(target);
  const NoiseInputs& in = noiseInputs();
  const int s = f == Func::Fbm8 ? 1 : 0;
  const PointSet& p = in.base[s];
  const std::size_t n = p.size();
  const float invH = static_cast<float>(1.0 / in.step[s]);
  SimdOut out(n);
  for (auto _ : st) {
    if (o == Output::Value) {
      simdCall(f, p.x.data(), p.y.data(), p.z.data(), n, out.v.data(), nullptr, nullptr, nullptr);
    } else if (o == Output::Grad) {
      simdCall(f, p.x.data(), p.y.data(), p.z.data(), n, out.v.data(), out.gx.data(), out.gy.data(),
               out.gz.data());
    } else {
      simdCall(f, p.x.data(), p.y.data(), p.z.data(), n, out.v.data(), nullptr, nullptr, nullptr);
      simdCall(f, in.shifted[s][0].data(), p.y.data(), p.z.data(), n, out.vx.data(), nullptr,
               nullptr, nullptr);
      simdCall(f, p.x.data(), in.shifted[s][1].data(), p.z.data(), n, out.vy.data(), nullptr,
               nullptr, nullptr);
      simdCall(f, p.x.data(), p.y.data(), in.shifted[s][2].data(), n, out.vz.data(), nullptr,
               nullptr, nullptr);
      for (std::size_t i = 0; i < n; ++i) {
        out.gx[i] = (out.vx[i] - out.v[i]) * invH;
        out.gy[i] = (out.vy[i] - out.v[i]) * invH;
        out.gz[i] = (out.vz[i] - out.v[i]) * invH;
      }
    }
    benchmark::DoNotOptimize(out.v.data());
    benchmark::DoNotOptimize(out.gx.data());
    benchmark::ClobberMemory();
  }
  setPerPoint(st, n);
}

void registerNoiseBenchmarks() {
  const Func funcs[] = {Func::Perlin, Func::Simplex, Func::Fbm8};
  const Output outputs[] = {Output::Value, Output::Grad, Output::Fd};
  for (Func f : funcs) {
    for (Output o : outputs) {
      const std::string name = std::string("BM_Scalar/") + funcName(f) + "/" + outputName(o);
      benchmark::RegisterBenchmark(name.c_str(), [f, o](benchmark::State& st) {
        BM_Scalar(st, f, o);
      })->Unit(benchmark::kMillisecond);
    }
  }
  for (const simd::Target& t : simd::supportedTargets()) {
    for (Func f : funcs) {
      for (Output o : outputs) {
        const std::string name =
            std::string("BM_Simd/") + funcName(f) + "/" + outputName(o) + "/" + t.name;
        const std::int64_t id = t.id;
        benchmark::RegisterBenchmark(name.c_str(), [f, o, id](benchmark::State& st) {
          BM_Simd(st, f, o, id);
        })->Unit(benchmark::kMillisecond);
      }
    }
  }
}
const Registrar noiseRegistrar(registerNoiseBenchmarks);

}  // namespace

int main(int argc, char** argv) {
  for (void (*fn)() : registrars()) fn();
  benchmark::Initialize(&argc, argv);
  if (benchmark::ReportUnrecognizedArguments(argc, argv)) return 1;
  benchmark::RunSpecifiedBenchmarks();
  benchmark::Shutdown();
  return 0;
}

// --- samplers and tiles (added elsewhere) ---
// Append sections below: define benchmarks with BENCHMARK(), or a registration function plus
// `const Registrar xRegistrar(fn);` inside an anonymous namespace (it runs before main()).

// Samplers: per sample, every method on one tile, coherent (a raster walk) and random access,
// value + gradient (finite differences for the four baselines, analytic for Hermite).
// Tiles: a 256^2 (+ padding) Hermite tile of 8-octave fBm on 1 and 2 threads.
#include <random>

#include "regolith/terrain/hermite_tile.hpp"
#include "regolith/terrain/layers.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/tile_key.hpp"

namespace {

using namespace regolith::terrain;

NodePtr benchFbm() {
  NoiseParams p;
  p.octaves = 8;
  p.wavelengthMeters = 2e5;
  p.amplitudeMeters = 1000;
  p.seed = 3;
  return makeFbm(LayerContext{1e6}, p);
}

const HermiteTile& samplerTile() {
  static const HermiteTile t = [] {
    TileBakeSettings s;
    s.N = 65;
    return bakeTile<float>(*benchFbm(), TileKey::make(2, 4, 5, 6), s, 1e6);
  }();
  return t;
}

void BM_Sampler(benchmark::State& st, SampleMethod m, bool random, bool gradient) {
  const HermiteTile& t = samplerTile();
  const std::size_t n = 1 << 16;
  std::vector<glm::dvec2> pts(n);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> u(0, 1);
  for (std::size_t i = 0; i < n; ++i)
    pts[i] = random ? glm::dvec2(u(rng), u(rng))
                    : glm::dvec2(double(i % 256) / 255.0, double(i / 256) / 255.0);
  double sink = 0;
  for (auto _ : st) {
    for (const auto& p : pts) {
      const TileSample s = sampleTile(t, m, p, gradient);
      sink += s.height + s.hs;
    }
  }
  benchmark::DoNotOptimize(sink);
  setPerPoint(st, n);
}

// With a scratch (what Body and the streamer do) and without one ("fresh": the grid and the
// batch buffers allocated and first touched again for every tile).
void BM_TileBake(benchmark::State& st, int threads, bool fresh) {
  const NodePtr g = benchFbm();
  TileBakeSettings s;
  s.N = 256;
  s.pad = 2;
  s.threads = threads;
  std::uint32_t x = 0;
  TileBakeScratch scratch;
  for (auto _ : st) {
    const TileKey k = TileKey::make(1, 6, x++ % 64, 9);
    const HermiteTile t =
        fresh ? bakeTile<float>(*g, k, s, 1e6) : bakeTile<float>(*g, k, s, 1e6, scratch);
    benchmark::DoNotOptimize(t.texels.data());
  }
  st.counters["texels"] = double((s.N + 2 * s.pad + 2) * (s.N + 2 * s.pad + 2));
}

void registerSamplerBenchmarks() {
  for (SampleMethod m : {SampleMethod::Nearest, SampleMethod::Bilinear, SampleMethod::Bicubic,
                         SampleMethod::FastBicubic, SampleMethod::Hermite})
    for (bool random : {false, true})
      for (bool grad : {false, true}) {
        const std::string name = std::string("BM_Sampler/") + toString(m) + "/" +
                                 (random ? "random" : "coherent") + (grad ? "/value+grad" : "/value");
        benchmark::RegisterBenchmark(name.c_str(), [m, random, grad](benchmark::State& st) {
          BM_Sampler(st, m, random, grad);
        });
      }
  for (bool fresh : {false, true})
    for (int th : {1, 2})
      benchmark::RegisterBenchmark(
          ("BM_TileBake256/fbm8/threads:" + std::to_string(th) + (fresh ? "/fresh" : "/scratch"))
              .c_str(),
          [th, fresh](benchmark::State& st) { BM_TileBake(st, th, fresh); })
          ->Unit(benchmark::kMillisecond)
          ->UseRealTime();
}
const Registrar samplerRegistrar(registerSamplerBenchmarks);

}  // namespace

// Queries through the library API on the default world: height + normal at a direction, from
// the Hermite tiles (resident in the body's cache after the first pass) and by direct evaluation.
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/world.hpp"
#include <memory>
#include "regolith/terrain/cube_sphere.hpp"

namespace {

const Body& queryBody() {
  static const Body b(loadWorld(REGOLITH_SOURCE_DIR "/worlds/default.toml"));
  return b;
}

void BM_Query(benchmark::State& st, bool reference) {
  const Body& b = queryBody();
  std::mt19937_64 rng(7);
  std::normal_distribution<double> nd(0.0, 0.02);
  std::vector<glm::dvec3> dirs(4096);
  for (auto& d : dirs) d = glm::normalize(glm::dvec3(0.4 + nd(rng), 0.5 + nd(rng), 0.77 + nd(rng)));
  const Source src = reference ? Source::direct() : Source::tiles(10);
  for (const auto& d : dirs) benchmark::DoNotOptimize(b.surfaceAt(d, src));  // warm the tile cache
  for (auto _ : st)
    for (const auto& d : dirs) benchmark::DoNotOptimize(b.surfaceAt(d, src).heightMeters);
  setPerPoint(st, dirs.size());
}
BENCHMARK_CAPTURE(BM_Query, tiles_level10, false);
BENCHMARK_CAPTURE(BM_Query, reference, true);

// 1000 random default queries (Source{}: level-12 Hermite tiles) on a body that has baked
// nothing: each query bakes only its cell (what Body::surfaceAt does), against baking each
// query's whole tile first (what it did before cells; the tile is then sampled the same way).
// Time per 1000 queries; the body is built outside the timing.
void BM_ColdQueries(benchmark::State& st, const char* world, bool wholeTiles) {
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<double> lat(-90, 90), lon(-180, 180);
  std::vector<std::pair<double, double>> pts(1000);
  for (auto& p : pts) p = {lat(rng), lon(rng)};
  for (auto _ : st) {
    st.PauseTiming();
    auto b = std::make_unique<Body>(loadWorld(std::string(REGOLITH_SOURCE_DIR "/worlds/") + world + ".toml"));
    st.ResumeTiming();
    for (const auto& [la, lo] : pts) {
      if (!wholeTiles) {
        benchmark::DoNotOptimize(b->surfaceAtLatLon(la, lo, Source{}).heightMeters);
        continue;
      }
      const glm::dvec3 w = b->directionAt(la, lo);
      const TileKey k = tileContaining(b->desc().tiles.projection, w, b->defaultLevel());
      const auto t = b->tile(k);
      benchmark::DoNotOptimize(
          sampleSurface(*t, SampleMethod::Hermite, k.tileCoord(projectOntoFace(b->desc().tiles.projection, k.face, w)),
                        b->referenceRadius()).height);
    }
    st.PauseTiming();
    b.reset();
    st.ResumeTiming();
  }
}
BENCHMARK_CAPTURE(BM_ColdQueries, earth_cells, "earth", false)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ColdQueries, earth_whole_tiles, "earth", true)->Unit(benchmark::kMillisecond)->Iterations(1);
BENCHMARK_CAPTURE(BM_ColdQueries, default_cells, "default", false)->Unit(benchmark::kMillisecond)->Iterations(3);
BENCHMARK_CAPTURE(BM_ColdQueries, default_whole_tiles, "default", true)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace

// Streaming: one 65^2 tile of the Earth-sized world at a coarse, a middle and a fine level,
// full and band-limited (the octaves below two texels left out), on one thread; and tiles per
// second through the streamer (a whole selection, produced in the waiting mode) on 1 and 2
// threads.
#include <map>
#include <memory>

#include <tbb/task_arena.h>

#include "regolith/terrain/streaming.hpp"

namespace {

const Body& earthBody(int threads) {
  static std::map<int, std::unique_ptr<Body>> bodies;
  auto& b = bodies[threads];
  if (!b) {
    BodyOptions o;
    o.threads = threads;
    o.tileCacheBytes = 1;  // measure production, not the cache
    b = std::make_unique<Body>(loadWorld(REGOLITH_SOURCE_DIR "/worlds/earth.toml"), o);
  }
  return *b;
}

void BM_StreamTile(benchmark::State& st, int level, bool bandLimited) {
  const Body& b = earthBody(1);
  const glm::dvec3 w = b.directionAt(46.5, 8.0);
  const TileKey k = tileContaining(b.desc().tiles.projection, w, level);
  for (auto _ : st) {
    const HermiteTile t = b.bakeTile(k, bandLimited);
    benchmark::DoNotOptimize(t.texels.data());
  }
}

void BM_StreamSelection(benchmark::State& st, int threads) {
  const Body& b = earthBody(1);
  View v;
  const double lat = 46.5, lon = 8.0;
  v.position = b.geodeticToBody(lat, lon, 3000.0);
  const glm::dmat3 enu = b.enuFrame(lat, lon);
  v.forward = glm::normalize(enu[1] - 0.3 * enu[2]);
  v.up = glm::normalize(glm::cross(glm::cross(v.forward, enu[2]), v.forward));
  std::size_t tiles = 0;
  for (auto _ : st) {
    StreamSettings s;
    s.wait = true;
    s.threads = threads;
    s.lod.maxTiles = 600;
    tbb::task_arena arena(threads);
    arena.execute([&] {
      TileStreamer streamer(b, s);
      tiles += streamer.update(v).tiles.size();
    });
  }
  st.counters["tiles/s"] = benchmark::Counter(double(tiles), benchmark::Counter::kIsRate);
}

void registerStreamBenchmarks() {
  for (int level : {2, 8, 14})
    for (bool lim : {false, true})
      benchmark::RegisterBenchmark(("BM_StreamTile65/earth/level:" + std::to_string(level) +
                                    (lim ? "/band-limited" : "/full"))
                                       .c_str(),
                                   [level, lim](benchmark::State& st) { BM_StreamTile(st, level, lim); })
          ->Unit(benchmark::kMillisecond);
  for (int th : {1, 2})
    benchmark::RegisterBenchmark(("BM_StreamSelection/earth/3km/threads:" + std::to_string(th)).c_str(),
                                 [th](benchmark::State& st) { BM_StreamSelection(st, th); })
        ->Unit(benchmark::kMillisecond)
        ->UseRealTime()
        ->Iterations(2);
}
const Registrar streamRegistrar(registerStreamBenchmarks);

}  // namespace
