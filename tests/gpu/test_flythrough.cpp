// The flythrough application end to end, as a person or a demo script runs it: the binary under
// the X server the GPU tier runs in (scripts/test.sh: xvfb-run), on lavapipe.
//  - a camera path is replayed unattended (--path --frames --screenshot), recorded (--record),
//    the recording replayed again, and the last frame compared with an offscreen
//    `worldgen render` of the same camera;
//  - every shipped world opens in the running application and its screenshot is saved to
//    <build>/screenshots/<world>.png;
//  - bad input: a broken world file in unattended mode exits 2 naming file:line; no display
//    gives the "no display" message and points at `worldgen render`.
// Deterministic: fixed frame counts, no timing asserts.
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <sstream>
#include <string>
#include <vector>

#include <OpenImageIO/imageio.h>
#include <gtest/gtest.h>

namespace fs = std::filesystem;

namespace {

const fs::path kWork = fs::path(FLYTHROUGH_TEST_WORK_DIR);

struct Rgb {
  int w = 0, h = 0;
  std::vector<unsigned char> px;  // RGB8
};

Rgb readRgb(const fs::path& p) {
  Rgb img;
  auto in = OIIO::ImageInput::open(p.string());
  if (!in) return img;
  const auto& spec = in->spec();
  std::vector<unsigned char> all(std::size_t(spec.width) * spec.height * spec.nchannels);
  if (!in->read_image(0, 0, 0, spec.nchannels, OIIO::TypeDesc::UINT8, all.data())) return img;
  img.w = spec.width;
  img.h = spec.height;
  img.px.resize(std::size_t(img.w) * img.h * 3);
  for (std::size_t i = 0; i < std::size_t(img.w) * img.h; ++i)
    for (int c = 0; c < 3; ++c) img.px[3 * i + c] = all[i * spec.nchannels + std::size_t(std::min(c, spec.nchannels - 1))];
  return img;
}

// Is it a world? Luminance standard deviation (0..1), the fraction of pixels of the sky colour
// (the colour of the top-left corner, within 12 levels per channel) and the number of distinct
// 4-bit-quantised colours.
struct Look {
  double lumaSd = 0, skyFraction = 0;
  int colours = 0;
};
Look look(const Rgb& img) {
  Look l;
  const std::size_t n = std::size_t(img.w) * img.h;
  if (!n) return l;
  double sum = 0, sum2 = 0;
  std::size_t sky = 0;
  std::vector<bool> seen(4096, false);
  for (std::size_t i = 0; i < n; ++i) {
    const unsigned char* p = &img.px[3 * i];
    const double y = (0.2126 * p[0] + 0.7152 * p[1] + 0.0722 * p[2]) / 255.0;
    sum += y;
    sum2 += y * y;
    bool isSky = true;
    for (int c = 0; c < 3; ++c) isSky &= std::abs(int(p[c]) - int(img.px[c])) <= 12;
    sky += isSky;
    seen[std::size_t((p[0] >> 4) << 8 | (p[1] >> 4) << 4 | (p[2] >> 4))] = true;
  }
  const double mean = sum / double(n);
  l.lumaSd = std::sqrt(std::max(0.0, sum2 / double(n) - mean * mean));
  l.skyFraction = double(sky) / double(n);
  for (bool s : seen) l.colours += s;
  return l;
}

struct Diff {
  double meanAbs = 0;       // mean over pixels and channels, 0..255
  double fractionOver = 0;  // pixels with some channel off by more than 24 levels
};
Diff diff(const Rgb& a, const Rgb& b) {
  Diff d;
  const std::size_t n = std::size_t(a.w) * a.h;
  double sum = 0;
  std::size_t over = 0;
  for (std::size_t i = 0; i < n; ++i) {
    int worst = 0;
    for (int c = 0; c < 3; ++c) {
      const int e = std::abs(int(a.px[3 * i + c]) - int(b.px[3 * i + c]));
      sum += e;
      worst = std::max(worst, e);
    }
    over += worst > 24;
  }
  d.meanAbs = sum / double(3 * n);
  d.fractionOver = double(over) / double(n);
  return d;
}

// Runs a command with stdout+stderr to `log`; returns its exit status.
int run(const std::string& cmd, const fs::path& log) {
  const std::string full = cmd + " > '" + log.string() + "' 2>&1";
  const int rc = std::system(full.c_str());
  return WIFEXITED(rc) ? WEXITSTATUS(rc) : -1;
}

std::string slurp(const fs::path& p) {
  std::ifstream in(p);
  std::stringstream ss;
  ss << in.rdbuf();
  return ss.str();
}

class Flythrough : public ::testing::Test {
 protected:
  void SetUp() override {
    fs::create_directories(kWork);
    if (!std::getenv("XDG_RUNTIME_DIR")) {
      const fs::path x = kWork / "xdg";
      fs::create_directories(x);
      fs::permissions(x, fs::perms::owner_all, fs::perm_options::replace);
      setenv("XDG_RUNTIME_DIR", x.c_str(), 1);
    }
  }
  static bool haveDisplay() {
    const char* d = std::getenv("DISPLAY");
    return d && *d;
  }
  static std::string fly() { return std::string("'") + FLYTHROUGH_BIN + "'"; }
  static std::string worldgen() { return std::string("'") + WORLDGEN_BIN + "'"; }
};

// The path: from high above, down and turning, ending on a view with sky and ground. Uniform
// level-2 tiles on both sides, so the flythrough and worldgen draw exactly the same tiles (the
// camera-driven choice of each tool is compared in the report, not here).
TEST_F(Flythrough, RecordedPathMatchesOffscreenRender) {
  if (!haveDisplay()) GTEST_SKIP() << "no X display (run under xvfb-run)";
  const fs::path path = kWork / "descent.path", rec = kWork / "descent_recorded.path";
  {
    std::ofstream p(path);
    p << "# geo t lat lon alt heading pitch\n"
         "geo 0 10 20 900000 0 -60\n"
         "geo 1 10.2 20.2 500000 15 -40\n"
         "geo 2 10.5 20.5 300000 30 -40\n";
  }
  // Streamed tiles (the default), waited for in unattended runs, with the same tile budget as
  // the worldgen render below, so both select the same tiles for the last camera.
  const std::string common = " default --size 320x180 --max-tiles 512 --frames 6 --no-dynres";
  const fs::path a = kWork / "path_first.png", b = kWork / "path_replayed.png",
                 ref = kWork / "path_worldgen.png";
  ASSERT_EQ(run(fly() + common + " --path '" + path.string() + "' --record '" + rec.string() +
                    "' --screenshot '" + a.string() + "'",
                kWork / "path_first.log"),
            0)
      << slurp(kWork / "path_first.log");
  ASSERT_TRUE(fs::exists(rec));
  // The recording has one body-frame key per frame.
  int keys = 0;
  {
    std::ifstream r(rec);
    for (std::string line; std::getline(r, line);) keys += !line.empty() && line[0] != '#';
  }
  EXPECT_EQ(keys, 6);
  ASSERT_EQ(run(fly() + common + " --path '" + rec.string() + "' --screenshot '" + b.string() + "'",
                kWork / "path_replayed.log"),
            0)
      << slurp(kWork / "path_replayed.log");
  ASSERT_EQ(run(worldgen() + " render default --camera 10.5,20.5,300000,30,-40 --size 320x180 "
                             "--max-tiles 512 --frames 1 -o '" + ref.string() + "'",
                kWork / "path_worldgen.log"),
            0)
      << slurp(kWork / "path_worldgen.log");
  const Rgb ia = readRgb(a), ib = readRgb(b), ir = readRgb(ref);
  ASSERT_EQ(ib.w, 320);
  ASSERT_EQ(ib.h, 180);
  ASSERT_EQ(ir.w, ib.w);
  ASSERT_EQ(ir.h, ib.h);
  const Look lk = look(ib);
  std::printf("replayed frame: luma sd %.3f, sky %.1f %%, %d colours\n", lk.lumaSd,
              100 * lk.skyFraction, lk.colours);
  // A world, not a blank or one-colour frame: visible contrast, a horizon (some sky, but
  // not only sky at pitch -40 from 300 km on the Moon) and shading.
  EXPECT_GT(lk.lumaSd, 0.03);
  EXPECT_GT(lk.skyFraction, 0.02);
  EXPECT_LT(lk.skyFraction, 0.9);
  EXPECT_GT(lk.colours, 20);
  // Thresholds, for both comparisons below: mean |diff| under 0.1 levels of 255 and under 0.1 %
  // of pixels off by more than 24 levels. The camera is bit-identical (the recording writes 17
  // digits; the last frame of a replay is the last key), and so are the streamed tiles (chosen
  // for that camera and waited for), method and size, so the frames agree exactly when the
  // renderer is deterministic (it is here: 0.000). The margin is for a device whose float
  // rounding differs between pipelines. Measured against this view: heading off by 1 degree
  // gives a mean of 0.8 levels (fails); a whole world or altitude change fails by far.
  const Diff dab = diff(ia, ib);
  std::printf("first run vs replay of its recording: mean |diff| %.3f levels, %.3f %% pixels > 24\n",
              dab.meanAbs, 100 * dab.fractionOver);
  EXPECT_LT(dab.meanAbs, 0.1) << "replaying the recording changed the image";
  EXPECT_LT(dab.fractionOver, 0.001) << "replaying the recording changed the image";
  // Same tiles, camera, method and size as worldgen render.
  const Diff d = diff(ib, ir);
  std::printf("flythrough vs worldgen render: mean |diff| %.3f levels, %.3f %% pixels > 24\n",
              d.meanAbs, 100 * d.fractionOver);
  EXPECT_LT(d.meanAbs, 0.1);
  EXPECT_LT(d.fractionOver, 0.001);
}

TEST_F(Flythrough, EveryShippedWorldOpensAndIsSaved) {
  if (!haveDisplay()) GTEST_SKIP() << "no X display (run under xvfb-run)";
  const fs::path shots = fs::path(FLYTHROUGH_SCREENSHOT_DIR);
  fs::create_directories(shots);
  std::vector<fs::path> worlds;
  for (const auto& e : fs::directory_iterator(fs::path(REGOLITH_SOURCE_DIR) / "worlds"))
    if (e.path().extension() == ".toml") worlds.push_back(e.path());
  std::sort(worlds.begin(), worlds.end());
  ASSERT_GE(worlds.size(), 6u);
  for (const auto& w : worlds) {
    const std::string name = w.stem().string();
    const fs::path out = shots / (name + ".png"), log = kWork / ("world_" + name + ".log");
    // The world's own start camera, one frame, the camera-driven tile choice (kept small: the
    // whole file should stay under a minute on a loaded 2-core machine).
    const int rc = run(fly() + " '" + w.string() + "' --size 400x225 --frames 1 --screenshot '" +
                           out.string() + "'",
                       log);
    EXPECT_EQ(rc, 0) << name << ":\n" << slurp(log);
    const Rgb img = readRgb(out);
    ASSERT_EQ(img.w, 400) << name;
    const Look lk = look(img);
    std::printf("%-8s luma sd %.3f, sky %.1f %%, %d colours -> %s\n", name.c_str(), lk.lumaSd,
                100 * lk.skyFraction, lk.colours, out.c_str());
    EXPECT_GT(lk.lumaSd, 0.01) << name << ": one colour";
    EXPECT_LT(lk.skyFraction, 0.995) << name << ": nothing but sky";
    EXPECT_GT(lk.colours, 8) << name;
  }
}

TEST_F(Flythrough, BrokenWorldUnattendedExitsWithFileAndLine) {
  // Parsing happens before any window opens, but runFly checks the display first.
  if (!haveDisplay()) GTEST_SKIP() << "no X display (run under xvfb-run)";
  const fs::path bad = kWork / "broken.toml";
  {
    std::ofstream f(bad);
    // As tests/unit/bad_worlds/camera_lat_range.toml: the error is at line 5, column 18.
    f << "[shape]\ntype = \"sphere\"\nradius = 1000.0\n[render]\ncamera = { lat = 95.0, lon = 0.0 }\n";
  }
  const fs::path log = kWork / "broken.log";
  EXPECT_EQ(run(fly() + " '" + bad.string() + "' --frames 1", log), 2);
  const std::string out = slurp(log);
  EXPECT_NE(out.find("broken.toml:5:18"), std::string::npos) << out;
  std::printf("%s", out.c_str());
}

TEST_F(Flythrough, NoDisplayPointsAtWorldgenRender) {
  const fs::path log = kWork / "nodisplay.log";
  EXPECT_EQ(run("env -u DISPLAY -u WAYLAND_DISPLAY " + fly() + " default --frames 1", log), 1);
  const std::string out = slurp(log);
  EXPECT_NE(out.find("no display"), std::string::npos) << out;
  EXPECT_NE(out.find("worldgen render"), std::string::npos) << out;
}

}  // namespace
