// Raymarcher benchmark (prints, never asserts): the same 640x360 view per method, GPU ms median
// of several frames with timestamp queries, steps per pixel, and the ratios hermite/bicubic and
// hermite/bilinear from the same run; then renders of every shipped world from orbit, mid
// altitude and near the ground, and a method-comparison strip, written to the output folder.
//   bench_render [OUTDIR] [--quick] [--descent] [--only METHOD] [--look]
// The method figures use the plain look (geometry and normals); --look instead measures the full
// look (atmosphere, materials, water, shadows) against the plain one on the same tiles.
#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <map>
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>

#include "regolith/tools/images.hpp"
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/streaming.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;

namespace {

void savePng(const std::string& path, int w, int h, const std::vector<std::uint32_t>& rgba) {
  try {
    tools::writeRgb8(path, w, h, rgba);
  } catch (const Error& e) {
    std::fprintf(stderr, "%s\n", e.what());
  }
}

double median(std::vector<double> v) {
  std::sort(v.begin(), v.end());
  return v[v.size() / 2];
}

// A scripted descent on the Earth-sized world from 1e7 m to 1 m above the ground at 640x360,
// tiles produced in the background while frames are drawn: per-frame CPU time (selection,
// integration, the frame), GPU time, tiles produced and uploaded per frame, and memory.
void runDescent(const Context& ctx, const std::string& worlds, int frames, int inFlight) {
  const Body b(loadWorld(worlds + "/earth.toml"));
  RenderSettings rs;
  rs.look = Look::Plain;  // the figures of docs/performance.md's descent table
  Renderer r(ctx, b, rs);
  StreamSettings ss;
  ss.lod.maxTiles = 1024;
  if (inFlight > 0) ss.maxInFlight = inFlight;
  TileStreamer st(b, ss);
  GpuStreamSettings g;
  g.atlasLayers = 1024;
  r.setStreamer(st, g);
  const double lat = 46.5, lon = 8.0;
  const double ground = b.surfaceAtLatLon(lat, lon, Source::direct()).heightMeters;
  std::vector<double> frameMs, gpuMs, integrateMs, updateMs;
  std::vector<double> uploaded, missing, selected;
  std::size_t producedBefore = 0, maxCpu = 0, maxGpu = 0, atlasBytes = 0;
  std::vector<double> produced;
  using clock = std::chrono::steady_clock;
  for (int f = 0; f <= frames; ++f) {
    const double alt = std::pow(10.0, 7.0 - 7.0 * f / frames);
    const double pitch = -90.0 + 80.0 * f / frames;
    const Camera c = cameraFromGeodetic(b, lat, lon + 1e-4 * f, ground + alt, 30.0, pitch);
    RenderStats s;
    const auto t0 = clock::now();
    r.render(c, &s);
    const double ms = std::chrono::duration<double, std::milli>(clock::now() - t0).count();
    if (f == 0) continue;  // the first frame waits for the six roots and warms the pipeline
    frameMs.push_back(ms);
    gpuMs.push_back(s.gpuMs);
    integrateMs.push_back(s.stream.integrateMs);
    updateMs.push_back(s.stream.updateMs);
    uploaded.push_back(double(s.stream.uploaded));
    missing.push_back(double(s.stream.cpu.missing));
    selected.push_back(double(s.stream.cpu.selected));
    produced.push_back(double(s.stream.cpu.produced - producedBefore));
    producedBefore = s.stream.cpu.produced;
    maxCpu = std::max(maxCpu, s.stream.cpu.cpuBytes);
    maxGpu = std::max(maxGpu, s.stream.gpuResident);
    atlasBytes = s.stream.atlasBytes;
  }
  auto pct = [](std::vector<double> v, double q) {
    std::sort(v.begin(), v.end());
    return v[std::min(v.size() - 1, std::size_t(q * double(v.size())))];
  };
  auto row = [&](const char* name, const std::vector<double>& v) {
    std::printf("  %-26s median %8.2f  p99 %8.2f  max %8.2f\n", name, pct(v, 0.5), pct(v, 0.99),
                pct(v, 1.0));
  };
  std::printf("descent: earth, 1e7 m -> 1 m above the ground, %d frames at %dx%d, background production, "
              "%d tiles in flight\n",
              frames, rs.width, rs.height, ss.maxInFlight);
  row("frame wall ms", frameMs);
  row("GPU ms", gpuMs);
  row("selection + requests ms", updateMs);
  row("integration ms", integrateMs);
  row("tiles produced / frame", produced);
  row("tiles uploaded / frame", uploaded);
  // Detail starved: selected tiles not yet resident (their nearest resident ancestor stands in).
  row("selected tiles", selected);
  row("selected, not resident", missing);
  std::printf("  memory: CPU tiles max %.1f MiB (budget %.0f MiB), GPU atlas %.1f MiB for %u layers, "
              "at most %zu tiles drawn\n\n",
              double(maxCpu) / (1 << 20), double(ss.cpuBudgetBytes) / (1 << 20),
              double(atlasBytes) / (1 << 20),
              g.atlasLayers, maxGpu);
}

}  // namespace

// The full look's cost: for the Earth (air, sea, materials) and the default moon (airless), the
// same fixed tiles drawn plain, full without shadows and full, from orbit, 10 km and 100 m, with
// a low sun; GPU ms medians and the ratios to plain from one run.
void runLook(const Context& ctx, const std::string& worlds, const std::string& outDir, int frames) {
  std::printf("look cost (640x360, hermite, fixed tiles, GPU ms median of %d; ratios to plain from the same run)\n",
              frames);
  std::printf("%-8s %-8s %10s %12s %10s %10s %10s %10s %10s\n", "world", "view", "plain", "no shadows", "full",
              "full+AA", "x nosh", "x full", "x AA");
  for (const char* name : {"earth", "default"}) {
    const Body b(loadWorld(worlds + "/" + name + ".toml"));
    const auto& c0 = b.desc().camera;
    const struct {
      const char* tag;
      double alt, pitch;
    } views[] = {{"orbit", 2.0e6, -60}, {"10km", 1.0e4, -15}, {"100m", 100.0, -8}};
    for (const auto& v : views) {
      const double h = std::max(b.surfaceAtLatLon(c0.latDeg, c0.lonDeg, Source::direct()).heightMeters, 0.0);
      const Camera c = cameraFromGeodetic(b, c0.latDeg, c0.lonDeg, h + v.alt, 60.0, v.pitch);
      const auto keys = tilesAroundCamera(b, c, 360, b.desc().maxLevel, 1000);
      const glm::dvec3 sun = directionFromLocal(c0.latDeg, c0.lonDeg, 100.0, 8.0);
      double ms[4];
      for (int k = 0; k < 4; ++k) {
        RenderSettings s;
        s.width = 640;
        s.height = 360;
        s.look = k == 0 ? Look::Plain : Look::Full;
        s.shadows = k >= 2;
        s.antialias = k == 3;
        Renderer r(ctx, b, s);
        r.setSun(sun);
        r.setTiles(keys);
        RenderStats st;
        RenderImage img = r.render(c, &st);
        std::vector<double> t;
        for (int f = 0; f < frames; ++f) {
          img = r.render(c, &st);
          t.push_back(st.gpuMs);
        }
        ms[k] = median(t);
        static const char* tags[4] = {"plain", "noshadows", "full", "full_aa"};
        savePng(outDir + "/look_" + name + "_" + v.tag + "_" + tags[k] + ".png", 640, 360, img.rgba);
      }
      std::printf("%-8s %-8s %10.2f %12.2f %10.2f %10.2f %10.3f %10.3f %10.3f\n", name, v.tag, ms[0], ms[1], ms[2],
                  ms[3], ms[1] / ms[0], ms[2] / ms[0], ms[3] / ms[2]);
    }
  }
}

int main(int argc, char** argv) {
  std::string outDir = "bench_render_out";
  bool quick = false, descent = false, look = false;
  int inFlight = 0;  // --in-flight N: the streamer's maxInFlight in the descent (0: its default)
  std::string only;  // --only METHOD: that method alone, fixed and streamed (quick A/B of a change)
  for (int i = 1; i < argc; ++i) {
    if (std::strcmp(argv[i], "--quick") == 0) quick = true;
    else if (std::strcmp(argv[i], "--only") == 0 && i + 1 < argc) only = argv[++i];
    else if (std::strcmp(argv[i], "--descent") == 0) descent = true;
    else if (std::strcmp(argv[i], "--look") == 0) look = true;
    else if (std::strcmp(argv[i], "--in-flight") == 0 && i + 1 < argc) inFlight = std::atoi(argv[++i]);
    else if (argv[i][0] == '-') {
      std::printf("usage: bench_render [OUT_DIR] [--quick] [--descent [--in-flight N]] [--only METHOD] [--look]\n"
                  "  prints GPU ms per method on one 640x360 view, the ratios, and renders of each\n"
                  "  shipped world into OUT_DIR (default bench_render_out); --descent: the streamed\n"
                  "  Earth descent instead; --look: the full look's cost against the plain one\n");
      return std::strcmp(argv[i], "--help") == 0 ? 0 : 2;
    } else outDir = argv[i];
  }
  std::filesystem::create_directories(outDir);
  const std::string worlds = REGOLITH_SOURCE_DIR "/worlds";
  const Context ctx;
  std::printf("device: %s\n\n", ctx.deviceName().c_str());
  if (descent) {
    runDescent(ctx, worlds, 30, inFlight);
    return 0;
  }
  if (look) {
    runLook(ctx, worlds, outDir, quick ? 3 : 5);
    return ctx.messageCount() == 0 ? 0 : 1;
  }

  // 1. Methods on two views of the default world: 640x360 from 200 km (about 3.5 steps per
  // pixel) and 320x180 from 30 km looking 20 degrees down (the near-ground march, ~10 steps).
  const Body def(loadWorld(worlds + "/default.toml"));
  const int frames = quick ? 5 : 7;
  struct ViewSpec {
    const char* name;
    double alt, pitch;
    int w, h;
  };
  // "sky": the orbit camera looking up, no ray meets the shell: the per-pixel cost outside the march.
  const ViewSpec viewSpecs[] = {{"orbit", 2.0e5, -25.0, 640, 360}, {"near", 3.0e4, -20.0, 320, 180},
                                {"sky", 2.0e5, 60.0, 640, 360}};
  const int W = 640, H = 360;
  std::vector<std::vector<std::uint32_t>> strip;
  for (const ViewSpec& vs : viewSpecs) {
    const Camera cam = cameraFromGeodetic(def, 10.0, 20.0, vs.alt, 40.0, vs.pitch);
    const auto keys = tilesAroundCamera(def, cam, vs.h, def.desc().maxLevel, 800);
    std::printf("view %s: default world, lat 10 lon 20 alt %.0f km, pitch %.0f, %dx%d; %zu tiles (N=%d)\n",
                vs.name, vs.alt * 1e-3, vs.pitch, vs.w, vs.h, keys.size(), def.desc().tiles.N);
    std::printf("%-12s %10s %10s %8s %8s %8s %8s\n", "method", "GPU ms", "px/s (M)", "steps", "p95", "max",
                "vector");
    auto measure = [&](RenderMethod m, MarchPrecision pr, const char* label) {
      RenderSettings s;
      s.look = Look::Plain;
      s.width = vs.w;
      s.height = vs.h;
      s.method = m;
      s.precision = pr;
      Renderer r(ctx, def, s);
      r.setTiles(keys);
      RenderStats st;
      RenderImage img = r.render(cam, &st);  // JIT warm-up
      std::vector<double> t;
      for (int f = 0; f < frames; ++f) {
        img = r.render(cam, &st);
        t.push_back(st.gpuMs);
      }
      const double med = median(t);
      std::printf("%-12s %10.2f %10.2f %8.2f %8.0f %8.0f %8.2f\n", label, med, vs.w * vs.h / med * 1e-3,
                  st.stepsMean, st.stepsP95, st.stepsMax, st.stepsVectorMean);
      return std::make_pair(med, img);
    };
    const bool first = &vs == &viewSpecs[0];
    std::map<RenderMethod, double> vms;
    for (RenderMethod m : {RenderMethod::Reference, RenderMethod::Nearest, RenderMethod::Bilinear,
                           RenderMethod::Bicubic, RenderMethod::FastBicubic, RenderMethod::Hermite}) {
      if (!only.empty() && only != toString(m)) continue;
      auto [med, img] = measure(m, MarchPrecision::Float32, toString(m));
      vms[m] = med;
      if (first) {
        savePng(outDir + "/method_" + toString(m) + ".png", vs.w, vs.h, img.rgba);
        strip.push_back(img.rgba);
      } else {
        savePng(outDir + "/" + vs.name + "_" + toString(m) + ".png", vs.w, vs.h, img.rgba);
      }
    }
    // The same view through the streaming quadtree (what worldgen render and the flythrough
    // draw: the level blend, waited for so every frame sees the same tiles).
    auto measureStreamed = [&](RenderMethod m) {
      RenderSettings s;
      s.look = Look::Plain;
      s.width = vs.w;
      s.height = vs.h;
      s.method = m;
      Renderer r(ctx, def, s);
      StreamSettings ss;
      ss.wait = true;
      TileStreamer streamer(def, ss);
      GpuStreamSettings g;
      g.fadeFrames = 0;
      g.uploadsPerFrame = int(ss.lod.maxTiles);
      g.atlasLayers = std::uint32_t(ss.lod.maxTiles);
      r.setStreamer(streamer, g);
      RenderStats st;
      r.render(cam, &st);  // production and JIT warm-up
      std::vector<double> t;
      for (int f = 0; f < frames; ++f) {
        r.render(cam, &st);
        t.push_back(st.gpuMs);
      }
      const double med = median(t);
      std::printf("%-12s %10.2f %10.2f %8.2f %8.0f %8.0f %8.2f  (streamed, %zu tiles)\n",
                  (std::string(toString(m)) + "/s").c_str(), med, vs.w * vs.h / med * 1e-3,
                  st.stepsMean, st.stepsP95, st.stepsMax, st.stepsVectorMean, st.stream.gpuResident);
      return med;
    };
    std::map<RenderMethod, double> sms;
    for (RenderMethod m : {RenderMethod::Bilinear, RenderMethod::Bicubic, RenderMethod::Hermite})
      if (only.empty() || only == toString(m)) sms[m] = measureStreamed(m);
    // The same Hermite view with the march in double (the fp32 march's comparison).
    double hermite64 = 0;
    if (ctx.supportsFloat64() && only.empty()) hermite64 = measure(RenderMethod::Hermite, MarchPrecision::Float64, "hermite fp64").first;
    std::printf("ratios (%s, same run): hermite/bicubic %.3f, hermite/bilinear %.3f, "
                "hermite/fastbicubic %.3f, hermite/reference %.3f, hermite fp32/fp64 march %.3f\n",
                vs.name, vms[RenderMethod::Hermite] / vms[RenderMethod::Bicubic],
                vms[RenderMethod::Hermite] / vms[RenderMethod::Bilinear],
                vms[RenderMethod::Hermite] / vms[RenderMethod::FastBicubic],
                vms[RenderMethod::Hermite] / vms[RenderMethod::Reference],
                hermite64 > 0 ? vms[RenderMethod::Hermite] / hermite64 : 0.0);
    std::printf("ratios (%s streamed, same run): hermite/bicubic %.3f, hermite/bilinear %.3f\n\n",
                vs.name, sms[RenderMethod::Hermite] / sms[RenderMethod::Bicubic],
                sms[RenderMethod::Hermite] / sms[RenderMethod::Bilinear]);
  }
  // Comparison strip: the middle third of each image side by side, reference first.
  {
    const int cw = W / 3, n = int(strip.size());
    std::vector<std::uint32_t> img(std::size_t(cw) * n * H);
    for (int k = 0; k < n; ++k)
      for (int y = 0; y < H; ++y)
        for (int x = 0; x < cw; ++x)
          img[std::size_t(y) * cw * n + k * cw + x] = strip[k][std::size_t(y) * W + x + cw];
    savePng(outDir + "/method_strip.png", cw * n, H, img);
  }
  if (quick) return 0;

  // 2. Every shipped world from orbit, mid altitude and near the ground (Hermite).
  std::printf("\nshipped worlds (hermite, 640x360):\n");
  for (const char* name : {"default", "earth", "mars", "moon", "rubble", "bilobe"}) {
    const std::string path = worlds + "/" + name + ".toml";
    if (std::string(name) == "bilobe" && !buildHasOpenVDB()) continue;
    const Body b(loadWorld(path));
    const double R = b.referenceRadius();
    const auto& c0 = b.desc().camera;
    const struct {
      const char* tag;
      double alt, pitch;
    } views[] = {{"orbit", 2.5 * R, -90}, {"mid", 0.05 * R, -30}, {"ground", 2e-4 * R + 2.0, -8}};
    for (const auto& v : views) {
      // Altitude above the surface itself (for a shape model the reference sphere may lie inside).
      const double h = b.surfaceAtLatLon(c0.latDeg, c0.lonDeg, Source::direct()).geodeticHeightMeters;
      const Camera c = cameraFromGeodetic(b, c0.latDeg, c0.lonDeg, h + v.alt, 20.0, v.pitch);
      RenderSettings s;
      s.width = W;
      s.height = H;
      Renderer r(ctx, b, s);
      r.setTiles(tilesAroundCamera(b, c, H, b.desc().maxLevel, 1000));
      RenderStats st;
      r.render(c, &st);
      const RenderImage img = r.render(c, &st);
      std::printf("  %-8s %-7s %8.2f ms  steps mean %5.1f p95 %4.0f  tiles %zu\n", name, v.tag,
                  st.gpuMs, st.stepsMean, st.stepsP95, st.tiles);
      savePng(outDir + "/" + name + "_" + v.tag + ".png", W, H, img.rgba);
    }
  }
  std::printf("\nimages in %s\n", outDir.c_str());
  return ctx.messageCount() == 0 ? 0 : 1;
}
