// `worldgen report --quick` on two shipped worlds, asserting only what must hold on any machine:
// at every N and view, Hermite's image PSNR is above bilinear's and its mean normal error below
// every finite-difference method's; the reference against itself gives zero error; the CSV has
// every row the options asked for. No timing asserts.
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

#include <gtest/gtest.h>

#include "report_cmd.hpp"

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
  struct R {
    double psnr, hRms, nMean;
  };
  std::map<std::string, R> rows;  // world/view/N/method
  int fullRows = 0;
  while (std::getline(csv, line)) {
    std::stringstream ss(line);
    std::vector<std::string> f;
    for (std::string x; std::getline(ss, x, ',');) f.push_back(x);
    ASSERT_EQ(f.size(), 17u) << line;
    if (f[3] == "full-octaves") {
      // Band limiting off: Hermite only, with its production time measured.
      ASSERT_EQ(f[2], "hermite") << line;
      EXPECT_GT(std::stod(f[16]), 0.0) << line;
      ++fullRows;
      continue;
    }
    ASSERT_EQ(f[3], "standard");
    if (f[2] != "reference") {
      EXPECT_GT(std::stod(f[16]), 0.0) << line;
    }
    rows[f[0] + "/" + f[1] + "/" + f[4] + "/" + f[2]] = {std::stod(f[5]), std::stod(f[6]), std::stod(f[8])};
  }
  // 2 worlds x 2 views x 2 N x (reference + 5 methods), and a full-octaves Hermite row each.
  EXPECT_EQ(rows.size(), 2u * 2 * 2 * 6);
  EXPECT_EQ(fullRows, 2 * 2 * 2);
  for (const char* world : {"default", "rubble"})
    for (const char* view : {"mid", "low"})
      for (int N : {16, 32}) {
        const std::string k = std::string(world) + "/" + view + "/" + std::to_string(N) + "/";
        ASSERT_TRUE(rows.count(k + "hermite")) << k;
        const R ref = rows[k + "reference"], h = rows[k + "hermite"];
        EXPECT_TRUE(std::isinf(ref.psnr)) << k << " the reference renders identically twice";
        EXPECT_EQ(ref.hRms, 0.0) << k;
        EXPECT_EQ(ref.nMean, 0.0) << k;
        EXPECT_GT(h.psnr, rows[k + "bilinear"].psnr) << k;
        for (const char* fd : {"nearest", "bilinear", "bicubic", "fastbicubic"})
          EXPECT_LT(h.nMean, rows[k + fd].nMean) << k << " vs " << fd;
      }
  EXPECT_TRUE(std::filesystem::exists(a.outDir + "/report.md"));
}
