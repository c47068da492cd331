// The world format: shipped worlds parse, every malformed file gives its exact expected error,
// and a bounded random-mutation fuzz finds no crash, hang or stray exception.
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include <gtest/gtest.h>

#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::terrain;
namespace fs = std::filesystem;

namespace {

const std::string kWorlds = std::string(REGOLITH_SOURCE_DIR) + "/worlds";
const std::string kBad = std::string(REGOLITH_SOURCE_DIR) + "/tests/unit/bad_worlds";

std::string readFile(const std::string& p) {
  std::ifstream in(p);
  std::ostringstream s;
  s << in.rdbuf();
  return s.str();
}

std::vector<std::string> shippedWorlds() {
  std::vector<std::string> v;
  for (const auto& e : fs::directory_iterator(kWorlds))
    if (e.path().extension() == ".toml") v.push_back(e.path().string());
  std::sort(v.begin(), v.end());
  return v;
}

}  // namespace

TEST(World, ShippedWorldsParse) {
  const auto worlds = shippedWorlds();
  ASSERT_GE(worlds.size(), 6u);
  for (const auto& p : worlds) {
    const std::string text = readFile(p);
    if (!buildHasOpenVDB() && text.find("\"mesh\"") != std::string::npos) continue;
    const WorldDesc w = loadWorld(p);
    EXPECT_FALSE(w.name.empty()) << p;
    // Every shipped world has height layers but the SH glyph, whose shape is the whole surface.
    EXPECT_TRUE(!w.layers.empty() || w.shape.kind == ShapeKind::Sh) << p;
    ASSERT_TRUE(w.height) << p;
    EXPECT_TRUE(std::isfinite(w.height->eval({0.0, 0.0, 1.0}).value)) << p;
    EXPECT_NEAR(glm::length(w.sunDirection), 1.0, 1e-12);
  }
}

TEST(World, ParsesEveryKey) {
  const WorldDesc w = parseWorld(R"(
name = "all keys"
body = "asteroid"
sea_level = -3.0
[shape]
type = "ellipsoid"
equatorial_radius = 1000.0
flattening = 0.1
[[layers]]
name = "base"
type = "fbm"
basis = "simplex"
octaves = 3
wavelength = 200.0
lacunarity = 2.5
gain = 0.4
amplitude = 20.0
seed = 4294967295
scale = 2.0
offset = 1.0
visible = false
[[layers]]
type = "ridged"
wavelength = 100.0
amplitude = 5.0
offset_ridge = 0.9
ridge_gain = 1.5
mask = { layer = "base", low = -1.0, high = 1.0 }
warp = { wavelength = 300.0, amplitude = 20.0, octaves = 2 }
[[layers]]
type = "eroded"
wavelength = 100.0
amplitude = 5.0
erosion = 3.0
[[layers]]
type = "craters"
max_radius = 50.0
classes = 3
density = 0.3
power_law_slope = 2.5
depth_ratio = 0.15
rim_ratio = 0.05
ejecta_reach = 2.5
seed = 9
[[layers]]
type = "billow"
wavelength = 10.0
amplitude = 1.0
[[layers]]
type = "constant"
height = 2.5
[[layers]]
type = "terrace"
wavelength = 20.0
amplitude = 2.0
steps = 3.0
[[layers]]
type = "peak"
lat = 5.0
lon = -10.0
height = 30.0
radius = 100.0
[tiles]
N = 33
padding = 3
projection = "gnomonic"
max_level = 10
twist = "zero"
[render]
sun = [0.0, 3.0, 4.0]
camera = { lat = 10.0, lon = -170.0, alt = 500.0, heading = 45.0, pitch = -20.0 }
sun_illuminance = 100000.0
exposure = 14.0
[atmosphere]
preset = "earth"
thickness = 500.0
rayleigh_scattering = [5e-6, 1.2e-5, 3e-5]
rayleigh_scale_height = 100.0
mie_scattering = 4e-6
mie_absorption = 4e-7
mie_scale_height = 50.0
mie_g = 0.7
ozone_absorption = [6e-7, 1.8e-6, 8e-8]
ozone_centre = 200.0
ozone_half_width = 100.0
ground_albedo = [0.3, 0.3, 0.25]
diffuse_order = 4
[[materials]]
name = "snow"
albedo = 0.9
roughness = 0.5
height = [1.0, 100.0]
slope = [0.0, 40.0]
latitude = [0.0, 90.0]
height_fade = 2.0
slope_fade = 3.0
latitude_fade = 1.0
latitude_lift = 10.0
noise = 1.0
noise_wavelength = 30.0
[water]
shallow = [0.0, 0.2, 0.2]
deep = [0.0, 0.0, 0.1]
depth_scale = 10.0
roughness = 0.3
shore_width = 1.0
)");
  EXPECT_EQ(w.body, BodyKind::Asteroid);
  EXPECT_EQ(w.shape.kind, ShapeKind::Ellipsoid);
  EXPECT_DOUBLE_EQ(w.shape.flattening, 0.1);
  ASSERT_EQ(w.layers.size(), 8u);
  EXPECT_FALSE(w.layers[0].visible);
  EXPECT_EQ(*w.seaLevelMeters, -3.0);
  EXPECT_EQ(w.tiles.N, 33);
  EXPECT_EQ(w.tiles.pad, 3);
  EXPECT_EQ(w.tiles.projection, Projection::Gnomonic);
  EXPECT_EQ(w.tiles.twist, TwistMode::Zero);
  EXPECT_EQ(w.maxLevel, 10);
  EXPECT_NEAR(w.sunDirection.y, 0.6, 1e-15);
  EXPECT_EQ(w.camera.lonDeg, -170.0);
  EXPECT_EQ(w.look.sunIlluminanceLux, 100000.0);
  EXPECT_EQ(w.look.exposureEv100, 14.0);
  ASSERT_TRUE(w.look.atmosphere);
  EXPECT_EQ(w.look.atmosphere->preset, "earth");
  EXPECT_EQ(w.look.atmosphere->thicknessMeters, 500.0);
  EXPECT_EQ(w.look.atmosphere->mieScattering, glm::dvec3(4e-6));
  EXPECT_EQ(w.look.atmosphere->ozoneAbsorption.y, 1.8e-6);
  EXPECT_EQ(w.look.atmosphere->groundAlbedo.z, 0.25);
  EXPECT_EQ(w.look.atmosphere->mieG, 0.7);
  EXPECT_EQ(w.look.atmosphere->diffuseOrder, 4);  // the Earth preset's 2, overridden
  ASSERT_EQ(w.look.materials.size(), 1u);
  EXPECT_EQ(w.look.materials[0].name, "snow");
  EXPECT_EQ(w.look.materials[0].heightHi, 100.0);
  EXPECT_EQ(w.look.materials[0].slopeHi, 40.0);
  EXPECT_EQ(w.look.materials[0].noiseWavelength, 30.0);
  EXPECT_EQ(w.look.water.depthScale, 10.0);
  EXPECT_EQ(w.look.water.shallow, glm::dvec3(0.0, 0.2, 0.2));
  EXPECT_TRUE(w.leftOut.size() <= 3);  // only the other base shapes
  for (const auto& l : w.leftOut) EXPECT_TRUE(l.find("shape model") != std::string::npos ||
                                              l.find("sphere") != std::string::npos ||
                                              l.find("spherical-harmonic") != std::string::npos) << l;
}

TEST(World, MalformedFilesGiveTheirExactError) {
  int n = 0;
  for (const auto& e : fs::directory_iterator(kBad)) {
    if (e.path().extension() != ".toml") continue;
    const std::string path = e.path().string();
    std::istringstream in(readFile(path));
    std::string expect, line;
    while (std::getline(in, line)) {
      const std::string tag = buildHasOpenVDB() ? "# expect: " : "# expect-novdb: ";
      if (line.rfind("# expect: ", 0) == 0 && expect.empty()) expect = line.substr(10);
      if (line.rfind(tag, 0) == 0) expect = line.substr(tag.size());
    }
    ASSERT_FALSE(expect.empty()) << path << " has no '# expect:' line";
    for (std::size_t p; (p = expect.find("{dir}")) != std::string::npos;)
      expect.replace(p, 5, e.path().parent_path().string());
    try {
      loadWorld(path);
      ADD_FAILURE() << path << " parsed without error";
    } catch (const WorldError& err) {
      EXPECT_EQ(std::string(err.what()), path + ":" + expect);
      EXPECT_EQ(err.file(), path);
    }
    ++n;
  }
  EXPECT_GE(n, 25);
}

TEST(World, FuzzedWorldsNeverCrash) {
  // Bounded random mutation of the shipped world texts (byte flips, deletions, duplicated and
  // swapped lines, inserted tokens): every parse either succeeds or throws regolith::Error.
  // Runs for a fixed number of mutations (deterministic seed) under a wall-clock cap.
  std::vector<std::string> texts;
  for (const auto& p : shippedWorlds()) {
    const std::string t = readFile(p);
    if (t.find("\"mesh\"") == std::string::npos) texts.push_back(t);  // mesh loads are slow
  }
  const char* tokens[] = {"=", "[", "]", "{", "}", "\"", "nan", "inf", "-1", "1e308", "0",
                          "[[layers]]", "type = \"craters\"", "octaves = 99", "\n", "#", ",",
                          "9223372036854775807", "-9223372036854775808", "true", "\"\\u0000\""};
  std::mt19937_64 rng(1234);
  const auto start = std::chrono::steady_clock::now();
  int parsed = 0, refused = 0;
  for (int it = 0; it < 3000; ++it) {
    std::string s = texts[rng() % texts.size()];
    const int edits = 1 + int(rng() % 4);
    for (int k = 0; k < edits && !s.empty(); ++k) {
      const std::size_t pos = rng() % s.size();
      switch (rng() % 4) {
        case 0: s[pos] = char(rng() % 256); break;
        case 1: s.erase(pos, 1 + rng() % 8); break;
        case 2: s.insert(pos, tokens[rng() % std::size(tokens)]); break;
        default: {
          const std::size_t a = s.rfind('\n', pos), b = s.find('\n', pos);
          if (a != std::string::npos && b != std::string::npos) s.insert(a, s.substr(a, b - a));
        }
      }
    }
    try {
      const WorldDesc w = parseWorld(s, "fuzz.toml", kWorlds);
      EXPECT_TRUE(std::isfinite(w.height->eval({0.6, 0.0, 0.8}).value));
      ++parsed;
    } catch (const Error&) {
      ++refused;
    }
    if (std::chrono::steady_clock::now() - start > std::chrono::seconds(60)) break;
  }
  EXPECT_GT(refused, 0);
  EXPECT_GT(parsed + refused, 500);
}
