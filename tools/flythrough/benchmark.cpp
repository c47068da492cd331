#include "benchmark.hpp"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <sstream>
#include <vector>

#include "fly_app.hpp"
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/body.hpp"
#include "regolith/terrain/error.hpp"

namespace regolith::fly {

namespace {
using Clock = std::chrono::steady_clock;
double msSince(Clock::time_point t0) {
  return std::chrono::duration<double, std::milli>(Clock::now() - t0).count();
}
constexpr double kScales[] = {1.0, 0.85, 0.7, 0.6, 0.5, 0.42, 0.35, 0.3, 0.25};  // as fly_app.cpp
}  // namespace

int runBenchmark(const BenchOptions& o) {
  using namespace engine;
  std::unique_ptr<terrain::Body> body;
  try {
    body = std::make_unique<terrain::Body>(openWorld(o.world));
  } catch (const std::exception& e) {
    std::fprintf(stderr, "flythrough: error: %s\n", e.what());
    return 2;
  }
  const auto& c0 = body->desc().camera;
  Camera cam;
  if (o.camera) {
    const auto& v = *o.camera;
    cam = cameraFromGeodetic(*body, v[0], v[1], v[2], std::isnan(v[3]) ? c0.headingDeg : v[3],
                             std::isnan(v[4]) ? c0.pitchDeg : v[4]);
  } else {
    cam = cameraFromGeodetic(*body, c0.latDeg, c0.lonDeg, c0.altitudeMeters, c0.headingDeg,
                             c0.pitchDeg);
  }
  std::vector<RenderMethod> methods;
  if (o.methods == "all") {
    for (int m = 0; m <= 5; ++m) methods.push_back(RenderMethod(m));
  } else {
    std::stringstream ss(o.methods);
    for (std::string t; std::getline(ss, t, ',');) methods.push_back(renderMethodFromString(t));
  }
  const Context ctx;
  std::printf("flythrough benchmark: world %s on %s, %d timed frames after one warm-up, GPU ms from "
              "timestamps (median)\n",
              body->desc().name.c_str(), ctx.deviceName().c_str(), o.frames);
  auto timeOne = [&](RenderMethod m, int w, int h, const std::vector<terrain::TileKey>& keys,
                     double* createMs) {
    RenderSettings s;
    s.width = w;
    s.height = h;
    s.method = m;
    const auto t0 = Clock::now();
    Renderer r(ctx, *body, s);
    if (createMs) *createMs = msSince(t0);
    r.setTiles(keys);
    RenderStats st;
    r.render(cam, &st);  // warm-up
    std::vector<double> ms;
    for (int i = 0; i < o.frames; ++i) {
      r.render(cam, &st);
      ms.push_back(st.gpuMs);
    }
    std::sort(ms.begin(), ms.end());
    return ms[ms.size() / 2];
  };
  const int sizes[2][2] = {{640, 360}, {1280, 720}};
  std::vector<terrain::TileKey> keys[2];
  for (int i = 0; i < 2; ++i)
    keys[i] = tilesAroundCamera(*body, cam, sizes[i][1], body->desc().maxLevel,
                                std::size_t(o.maxTiles));
  std::printf("tiles: %zu at 360 lines, %zu at 720 lines (max %d)\n", keys[0].size(),
              keys[1].size(), o.maxTiles);
  std::printf("%-12s %12s %12s %14s   %s\n", "method", "640x360 ms", "1280x720 ms",
              "renderer new ms", "dynres @ 1280x720, target ms");
  for (RenderMethod m : methods) {
    double createMs = 0;
    const double a = timeOne(m, 640, 360, keys[0], &createMs);
    const double b = timeOne(m, 1280, 720, keys[1], nullptr);
    // The steady state of the dynamic resolution: the largest step whose measured GPU time fits
    // the target. As the controller does, predict the step from the pixel count, then measure
    // it and walk down (or up) one step at a time until the measurement agrees.
    const int nScales = int(sizeof kScales / sizeof kScales[0]);
    auto measure = [&](int j) {
      if (j == 0) return b;
      const int w = std::max(16, int(std::lround(1280 * kScales[j])));
      const int h = std::max(16, int(std::lround(720 * kScales[j])));
      return w == 640 && h == 360 ? a : timeOne(m, w, h, keys[1], nullptr);
    };
    int chosen = nScales - 1;
    for (int j = 0; j < nScales; ++j)
      if (b * kScales[j] * kScales[j] <= o.targetMs) {
        chosen = j;
        break;
      }
    double chosenMs = measure(chosen);
    while (chosenMs > o.targetMs && chosen + 1 < nScales) chosenMs = measure(++chosen);
    while (chosen > 0) {
      const double up = measure(chosen - 1);
      if (up > o.targetMs) break;
      chosenMs = up;
      --chosen;
    }
    const int cw = int(std::lround(1280 * kScales[chosen])), ch = int(std::lround(720 * kScales[chosen]));
    std::printf("%-12s %12.1f %12.1f %14.0f   %dx%d (%.0f %%) %.1f ms%s\n", toString(m), a, b,
                createMs, cw, ch, 100 * kScales[chosen], chosenMs,
                chosenMs > o.targetMs ? " (lowest step, still over target)" : "");
    std::fflush(stdout);
  }
  std::printf("target %.1f ms\n", o.targetMs);
  return 0;
}

}  // namespace regolith::fly
