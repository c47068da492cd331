// `worldgen report --quick` on two shipped worlds, asserting only what must hold on any machine:
// at every N and view, Hermite's interpolation error (against the function the tiles hold) is
// below bilinear's, its image PSNR above bilinear's and its mean normal error below every
// finite-difference method's; truncation is the same for every method; the reference against
// itself gives zero error and zero flips; the CSV has every row the options asked for; and on a
// fixed function the fitted orders of convergence match theory. No timing asserts.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iterator>
#include <map>
#include <sstream>

#include <gtest/gtest.h>

#include "regolith/terrain/world.hpp"
#include "report_cmd.hpp"

using namespace regolith::terrain;

namespace {
// Column indices of results.csv (the header is checked below).
enum Col {
  kWorld, kView, kMethod, kVariant, kN, kPsnr, kFlips, kPsnrShade,
  kHRms, kHMax, kNMean, kNP95, kNMax,
  kIHRms, kIHMax, kINMean, kINP95, kINMax,
  kTHRms, kTHMax, kTNMean, kTNP95, kTNMax,
  kGpuMs, kCpuNs, kReads, kBytes, kSteps, kBakeMs, kColumns
};
}  // namespace

TEST(Report, QuickReportOnTwoWorlds) {
  ReportArgs a;
  const std::string w = std::string(REGOLITH_SOURCE_DIR) + "/worlds/";
  a.worlds = {w + "default.toml", w + "rubble.toml"};
  a.views = {"mid", "low"};
  a.Ns = {16, 32};
  a.methods = {"all"};
  a.quick = true;
  a.width = 160;
  a.height = 90;
  a.frames = 2;
  a.maxTiles = 150;
  a.outDir = (std::filesystem::temp_directory_path() / "regolith_report_test").string();
  std::filesystem::remove_all(a.outDir);
  ASSERT_EQ(runReport(a), 0);
  std::ifstream csv(a.outDir + "/results.csv");
  std::string line;
  std::getline(csv, line);  // header
  ASSERT_EQ(std::count(line.begin(), line.end(), ',') + 1, kColumns) << line;
  ASSERT_NE(line.find(",interp_height_rms_m,"), std::string::npos);
  std::map<std::string, std::vector<std::string>> rows;  // world/view/N/method
  int fullRows = 0;
  while (std::getline(csv, line)) {
    std::stringstream ss(line);
    std::vector<std::string> f;
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), std::size_t(kColumns)) << line;
    if (f[kVariant] == "full-octaves") {
      // Band limiting off: Hermite only, with its production time measured; nothing truncated.
      ASSERT_EQ(f[kMethod], "hermite") << line;
      EXPECT_GT(std::stod(f[kBakeMs]), 0.0) << line;
      EXPECT_EQ(std::stod(f[kTHRms]), 0.0) << line;
      ++fullRows;
      continue;
    }
    ASSERT_EQ(f[kVariant], "standard");
    if (f[kMethod] != "reference") {
      EXPECT_GT(std::stod(f[kBakeMs]), 0.0) << line;
    }
    rows[f[kWorld] + "/" + f[kView] + "/" + f[kN] + "/" + f[kMethod]] = f;
  }
  // 2 worlds x 2 views x 2 N x (reference + 5 methods), and a full-octaves Hermite row each.
  EXPECT_EQ(rows.size(), 2u * 2 * 2 * 6);
  EXPECT_EQ(fullRows, 2 * 2 * 2);
  auto num = [](const std::vector<std::string>& r, Col c) { return std::stod(r[c]); };
  for (const char* world : {"default", "rubble"})
    for (const char* view : {"mid", "low"})
      for (int N : {16, 32}) {
        const std::string k = std::string(world) + "/" + view + "/" + std::to_string(N) + "/";
        ASSERT_TRUE(rows.count(k + "hermite")) << k;
        const auto &ref = rows[k + "reference"], &h = rows[k + "hermite"], &bl = rows[k + "bilinear"];
        EXPECT_TRUE(std::isinf(num(ref, kPsnr))) << k << " the reference renders identically twice";
        EXPECT_EQ(num(ref, kFlips), 0.0) << k << " the reference flips no pixel against itself";
        EXPECT_EQ(num(ref, kHRms), 0.0) << k;
        EXPECT_EQ(num(ref, kNMean), 0.0) << k;
        // Interpolation: the method alone, against what the tiles hold.
        EXPECT_LT(num(h, kIHRms), num(bl, kIHRms)) << k;
        EXPECT_GT(num(h, kPsnr), num(bl, kPsnr)) << k;
        for (const char* fd : {"nearest", "bilinear", "bicubic", "fastbicubic"}) {
          EXPECT_LT(num(h, kNMean), num(rows[k + fd], kNMean)) << k << " vs " << fd;
          EXPECT_LT(num(h, kINMean), num(rows[k + fd], kINMean)) << k << " vs " << fd;
          // Truncation does not depend on the method.
          EXPECT_EQ(num(h, kTHRms), num(rows[k + fd], kTHRms)) << k << " vs " << fd;
        }
      }
  EXPECT_TRUE(std::filesystem::exists(a.outDir + "/report.md"));
  EXPECT_TRUE(std::filesystem::exists(a.outDir + "/convergence.csv"));
  // The plots can be redrawn from the CSV alone, and name the front.
  const std::string gp = a.outDir + "/plots.gp";
  std::filesystem::remove(gp);
  EXPECT_EQ(replotReport(a.outDir), 0);
  std::ifstream g(gp);
  const std::string script((std::istreambuf_iterator<char>(g)), std::istreambuf_iterator<char>());
  EXPECT_NE(script.find("title 'front'"), std::string::npos);
}

// The fixed-function convergence study on the Earth (eroded and ridged fBm, no C1 feature): the
// observed orders over N = 48..96 (the asymptotic range) against theory for a C4 function.
// Tolerance 0.3: the spread of the fitted slope over the random points and tiles.
// The orders are measured on the Earth's smooth layers (fBm continents, eroded mountains, simplex
// hills): the theory's orders hold for smooth functions, and a creased layer (the Earth's ridged
// ranges: crests rounded over 1 % of a cell) acts as a kink at any practical N and caps every
// method's order (the report's per-world study shows that on the whole graph).
TEST(Report, FixedFunctionOrdersMatchTheory) {
  const Body b(parseWorld(R"(
name = "smooth Earth"
body = "planet"
[shape]
type = "ellipsoid"
equatorial_radius = 6378137.0
inverse_flattening = 298.257223563
[[layers]]
name = "continents"
type = "fbm"
octaves = 8
wavelength = 4.0e6
amplitude = 3000.0
offset = -500.0
seed = 11
[[layers]]
name = "mountains"
type = "eroded"
octaves = 10
wavelength = 6.0e5
amplitude = 1800.0
erosion = 1.5
seed = 12
mask = { layer = "continents", low = 0.0, high = 2000.0 }
[[layers]]
name = "hills"
type = "fbm"
basis = "simplex"
octaves = 8
wavelength = 2.0e4
amplitude = 120.0
seed = 13
[tiles]
N = 65
projection = "equiangular"
twist = "fd"
)"));
  std::vector<TileKey> keys;
  const TileKey k0 = tileContaining(b.desc().tiles.projection,
                                    b.geodeticToBody(46.5, 8.0, 0.0) / b.referenceRadius(), 9);
  keys.push_back(k0);
  keys.push_back(TileKey::make(k0.face, k0.level, k0.x + 1, k0.y));
  const auto rows = convergenceStudy(b, keys, kConvergenceNs, 1500);
  const ConvergenceOrders bl = convergenceOrders(rows, "bilinear", 48);
  const ConvergenceOrders h = convergenceOrders(rows, "hermite", 48);
  std::printf("orders: bilinear %.2f / %.2f, hermite %.2f / %.2f\n", bl.value, bl.gradient, h.value, h.gradient);
  EXPECT_NEAR(bl.value, 2.0, 0.3);
  EXPECT_NEAR(h.value, 4.0, 0.3);
  EXPECT_NEAR(h.gradient, 3.0, 0.3);
}
