// `worldgen render`: one still image through regolith::engine, written with OpenImageIO.
#include "render_cmd.hpp"

#include "regolith/tools/images.hpp"
#include "regolith/tools/progress.hpp"

#include <algorithm>
#include <chrono>
#include <memory>
#include <cmath>
#include <cstdio>
#include <vector>

#include <OpenImageIO/imageio.h>
#include <glm/geometric.hpp>

#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/streaming.hpp"

using namespace regolith;
using namespace regolith::engine;

namespace {

void writeImage(const std::string& path, const RenderImage& img, bool exr) {
  const std::size_t n = std::size_t(img.width) * img.height;
  if (!exr) {
    tools::writeRgb8(path, img.width, img.height, img.rgba);
    return;
  }
  // EXR: linear radiance before the display transform (exposed: 1 is a sunlit white surface at
  // the world's exposure), alpha (1 where terrain), Z (distance in metres, inf for sky), normals.
  std::vector<float> px(n * 8);
  for (std::size_t i = 0; i < n; ++i) {
    for (int c = 0; c < 3; ++c)
      px[8 * i + c] = img.radiance.empty() ? std::pow(float((img.rgba[i] >> (8 * c)) & 0xffu) / 255.0f, 2.2f)
                                           : img.radiance[i][c];
    const glm::vec4 a = img.aux.empty() ? glm::vec4(0, 0, 0, -1) : img.aux[i];
    px[8 * i + 3] = a.w >= 0 ? 1.0f : 0.0f;
    px[8 * i + 4] = a.w >= 0 ? a.w : INFINITY;
    px[8 * i + 5] = a.x;
    px[8 * i + 6] = a.y;
    px[8 * i + 7] = a.z;
  }
  OIIO::ImageSpec spec(img.width, img.height, 8, OIIO::TypeDesc::FLOAT);
  spec.channelnames = {"R", "G", "B", "A", "Z", "N.X", "N.Y", "N.Z"};
  spec.alpha_channel = 3;
  spec.z_channel = 4;
  spec.attribute("compression", "zip");
  tools::writeImage(path, spec, px.data(), OIIO::TypeDesc::FLOAT);
}

}  // namespace

int runRender(const terrain::Body& body, const RenderArgs& a) {
  const auto& cam0 = body.desc().camera;
  const double lat = a.lat.value_or(cam0.latDeg), lon = a.lon.value_or(cam0.lonDeg);
  const double alt = a.alt.value_or(cam0.altitudeMeters);
  const double heading = a.heading.value_or(cam0.headingDeg), pitch = a.pitch.value_or(cam0.pitchDeg);
  const Camera cam = cameraFromGeodetic(body, lat, lon, alt, heading, pitch);
  {
    // A camera under the ground sees the inside of the body: render it, but say so.
    const double rc = glm::length(cam.position);
    const double rs = body.surfaceAt(cam.position, terrain::Source::direct()).radiusMeters;
    if (rc < rs)
      std::fprintf(stderr, "worldgen: warning: the camera is %.1f m below the surface at lat %.4f lon %.4f "
                   "(altitude %.1f m above the reference surface); raise --camera's altitude\n",
                   rs - rc, lat, lon, alt);
  }
  // Sized before the device is touched: a uniform level is 6 x 4^L tiles, all resident at once.
  if (a.level >= 0) {
    const auto& t = body.desc().tiles;
    const double tiles = 6.0 * std::ldexp(1.0, 2 * a.level);
    const double mib = tiles * double(t.N + 2 * t.pad) * double(t.N + 2 * t.pad) * 16.0 / (1 << 20);
    if (tiles > a.maxTiles)
      throw Error("render --level " + std::to_string(a.level) + " is " + std::to_string(std::llround(tiles)) +
                  " tiles (" + std::to_string(std::llround(mib)) + " MiB), more than --max-tiles " +
                  std::to_string(a.maxTiles) + "; leave --level out to stream the tiles the camera needs");
  }
  RenderSettings s;
  s.width = a.width;
  s.height = a.height;
  s.method = renderMethodFromString(a.method);
  s.aux = a.exr;
  s.radiance = a.exr;
  s.relaxation = a.relaxation;
  s.precision = marchPrecisionFromString(a.precision);
  s.boundAlongRay = a.stepBound != "lipschitz";
  s.look = lookFromString(a.look);
  s.shadows = !a.noShadows;
  s.antialias = a.antialias;
  s.accumulate = a.accumulate >= 2;
  if (s.accumulate && a.exr)
    throw Error("render: --accumulate averages the displayed image, and --exr's radiance, depth and normals "
                "are one frame's; use one or the other");
  const Context ctx;
  Renderer r(ctx, body, s);
  if (a.sunAzimuth) r.setSun(terrain::directionFromLocal(lat, lon, *a.sunAzimuth, *a.sunElevation));
  // Tiles: a uniform level when asked, else the streaming quadtree, waited for (an offscreen
  // render is deterministic: the same camera gives the same tiles and the same image).
  std::unique_ptr<tools::Progress> progress;  // outlives the streamer, which calls it
  std::unique_ptr<terrain::TileStreamer> streamer;
  std::vector<terrain::TileKey> keys;
  using clock = std::chrono::steady_clock;
  const auto t0 = clock::now();
  if (a.level >= 0) {
    keys = uniformTiles(a.level);
    r.setTiles(keys);
  } else {
    StillStreaming still = stillStreaming(body, std::size_t(a.maxTiles), a.pixelsPerTexel);
    // Tile production is most of a cold render: counted on stderr (a bar on a terminal).
    progress = std::make_unique<tools::Progress>("render", "tiles produced", 0);
    still.stream.onProduced = [p = progress.get()](const terrain::TileKey& k, std::size_t) {
      p->setNote("level " + std::to_string(k.level));
      p->add();
    };
    streamer = std::make_unique<terrain::TileStreamer>(body, still.stream);
    r.setStreamer(*streamer, still.gpu);
  }
  RenderStats st;
  RenderImage img = r.render(cam, &st);  // first frame: tile production and JIT warm-up, not counted
  const double firstMs = std::chrono::duration<double, std::milli>(clock::now() - t0).count();
  if (progress) progress->finish();
  if (streamer) keys = streamer->selection().tiles;
  std::vector<double> ms;
  // With --accumulate N the first frame is the mean's first; the N - 1 after it are timed.
  const int frames = s.accumulate ? a.accumulate - 1 : std::max(a.frames, 1);
  for (int i = 0; i < frames; ++i) {
    img = r.render(cam, &st);
    ms.push_back(st.gpuMs);
  }
  std::sort(ms.begin(), ms.end());
  writeImage(a.output, img, a.exr);
  int nan = 0;
  for (const auto& v : img.aux) nan += !(std::isfinite(v.x) && std::isfinite(v.y) && std::isfinite(v.z));
  int levelMin = 99, levelMax = 0;
  for (const auto& k : keys) {
    levelMin = std::min(levelMin, k.level);
    levelMax = std::max(levelMax, k.level);
  }
  std::printf("rendered %s: %dx%d, method %s, on %s\n", a.output.c_str(), a.width, a.height,
              toString(s.method), ctx.deviceName().c_str());
  std::printf("camera: lat %.6f lon %.6f alt %.1f m heading %.1f pitch %.1f\n", lat, lon, alt,
              heading, pitch);
  if (streamer) {
    const auto& ss = st.stream;
    std::printf("tiles: %zu streamed (levels %d..%d, %zu leaves, %zu culled%s), produced in %.0f ms "
                "(%.2f ms per tile on one worker), CPU %.1f MiB, GPU atlas %.1f MiB\n",
                ss.gpuResident, levelMin, levelMax, streamer->selection().leaves,
                streamer->selection().culled, streamer->selection().truncated ? ", capped" : "",
                firstMs, ss.cpu.produceMsMean, double(ss.cpu.cpuBytes) / (1 << 20),
                double(ss.atlasBytes) / (1 << 20));
  } else {
    std::printf("tiles: %zu (uniform level %d), baked in %.0f ms, uploaded in %.0f ms\n", st.tiles,
                a.level, st.bakeMs, st.uploadMs);
  }
  std::printf("frame: %.2f ms GPU (median of %zu)%s\n", ms[ms.size() / 2], ms.size(),
              s.accumulate ? (", the image the mean of " + std::to_string(r.accumulated()) + " frames").c_str() : "");
  if (a.stats)
    std::printf("steps per pixel: mean %.1f, p95 %.0f, max %.0f (safe-step Lambda %.4f)%s\n",
                st.stepsMean, st.stepsP95, st.stepsMax, st.lambda,
                nan ? " WARNING: non-finite normals" : "");
  // A tile that could not be produced (a corrupted stored tile, say) is never drawn: its parent
  // stands in. The image is written, but the run says so and fails.
  const std::size_t failed = streamer ? st.stream.cpu.failed : 0;
  if (failed)
    std::fprintf(stderr, "worldgen: error: %zu tile%s could not be produced and coarser tiles stand in for "
                 "them in %s (first: %s)\n", failed, failed == 1 ? "" : "s", a.output.c_str(),
                 st.stream.cpu.firstFailure.c_str());
  return nan || failed ? 3 : 0;
}
