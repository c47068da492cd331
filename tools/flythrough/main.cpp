// flythrough: fly any world from orbit to the ground, live. See docs/flythrough.md.
//   flythrough [WORLD] [--size WxH] [--present fifo|mailbox|immediate] [--camera lat,lon,alt,h,p]
//   flythrough WORLD --path FILE --frames N --screenshot out.png     (unattended, exits)
//   flythrough [WORLD] --benchmark                                    (offscreen, no window)
#include <cmath>
#include <cstdio>
#include <sstream>

#include <CLI/CLI.hpp>

#include "benchmark.hpp"
#include "fly_app.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/tools/cli.hpp"

using namespace regolith;


int main(int argc, char** argv) {
  CLI::App app{"Regolith flythrough: fly a world from orbit to the ground"};
  fly::FlyOptions o;
  std::string size = "1280x720", present = "fifo", camera;
  bool benchmark = false, dynres = false, noDynres = false;
  fly::BenchOptions bo;
  app.add_option("world", o.world, "world file, shipped world name, or empty for the default");
  app.add_option("--size", size, "window size WxH");
  app.add_option("--present", present, "present mode: fifo|mailbox|immediate (falls back to fifo)");
  app.add_option("--camera", camera, "start camera lat,lon,alt[,heading,pitch] (degrees, metres)");
  app.add_option("--method", o.method, "nearest|bilinear|bicubic|fastbicubic|hermite|reference");
  app.add_option("--path", o.pathFile, "camera path to replay (docs/flythrough.md)");
  app.add_option("--frames", o.frames, "run unattended for N frames, then exit")
      ->check(CLI::Range(1, 100000));
  app.add_option("--screenshot", o.screenshot, "unattended: write the last frame here (PNG)");
  app.add_option("--record", o.record, "record the camera path to this file");
  app.add_option("--screenshot-dir", o.screenshotDir, "folder for F12 screenshots and paths");
  app.add_flag("--dynres", dynres, "dynamic resolution on (default when interactive)");
  app.add_flag("--no-dynres", noDynres, "dynamic resolution off (default when unattended)");
  app.add_option("--target-ms", o.targetMs, "GPU frame-time target of the dynamic resolution")
      ->check(CLI::Range(1.0, 1000.0));
  app.add_option("--store", o.store, "read tiles from this baked store of the same world (worldgen bake)");
  app.add_option("--max-tiles", o.maxTiles, "resident tile budget")->check(CLI::Range(6, 2000));
  app.add_option("--level", o.level, "uniform tiles at this level instead of the camera-driven choice")
      ->check(CLI::Range(0, 12));
  app.add_flag("--warm-all", o.warmAll, "create a renderer per method at load (no hitch on switch)");
  app.add_flag("--benchmark", benchmark, "offscreen: GPU ms per method at 640x360 and 1280x720");
  app.add_option("--bench-frames", bo.frames, "benchmark: timed frames per case")
      ->check(CLI::Range(1, 100));
  app.add_option("--bench-methods", bo.methods, "benchmark: all, or a comma-separated list");
  app.add_flag("--overlay", o.overlay, "start with the tile/level overlay on");
  bool noAccumulate = false;
  app.add_flag("--no-accumulate", noAccumulate, "no temporal accumulation while the camera rests");
  if (const auto rc = tools::parseCommandLine(app, "flythrough", argc, argv)) return *rc;
  std::setvbuf(stdout, nullptr, _IOLBF, 0);  // progress lines appear at once when piped
  return tools::guarded("flythrough", [&]() -> int {
    if (!camera.empty()) {
      const tools::CameraArg c = tools::parseCamera("--camera", camera);
      // heading and pitch left out: the world's start camera (as worldgen render)
      o.camera = std::array<double, 5>{c.lat, c.lon, c.alt, c.heading.value_or(std::nan("")),
                                       c.pitch.value_or(std::nan(""))};
    }
    const tools::SizeArg sz = tools::parseSize("--size", size, 16, 8192, 8192LL * 8192);
    o.width = sz.width;
    o.height = sz.height;
    if (present == "fifo") o.presentMode = VK_PRESENT_MODE_FIFO_KHR;
    else if (present == "mailbox") o.presentMode = VK_PRESENT_MODE_MAILBOX_KHR;
    else if (present == "immediate") o.presentMode = VK_PRESENT_MODE_IMMEDIATE_KHR;
    else throw Error("--present: '" + present + "' (expected fifo, mailbox or immediate)");
    if (dynres) o.dynres = true;
    if (noDynres) o.dynres = false;
    if (noAccumulate) o.accumulate = false;
    if (benchmark) {
      bo.world = o.world;
      bo.camera = o.camera;
      bo.maxTiles = o.maxTiles;
      bo.targetMs = o.targetMs;
      return fly::runBenchmark(bo);
    }
    return fly::runFly(o);
  });
}
