#pragma once
#include <string>
#include <vector>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/tile_key.hpp"

struct ReportArgs {
  std::vector<std::string> worlds;  // paths
  std::vector<std::string> views;   // orbit, mid, low, grazing, corner, pole, specular
  std::vector<int> Ns;
  std::vector<std::string> methods;  // or {"all"}
  std::string outDir = "report";
  bool quick = false;
  int width = 192, height = 108;
  int frames = 2;
  int maxTiles = 250;
  std::string look = "plain";  // plain (fixed shading: geometry and normals) or full
  // Where every march of the report (the references' and the methods') stops: a gap below this
  // fraction of a pixel's footprint (RenderSettings::hitFraction).
  double hitFraction = 0.25;
  // The step cap of every march of the report. A ray that reaches it is a miss, and where that
  // happens depends on the surface marched: near a silhouette, the reference and a method then
  // disagree on hit or miss for a reason that is not interpolation. The renderer's default (256)
  // is a frame-time budget; at 8 times that, a few rays that graze the glyph's silhouette still
  // reach the cap, but its flips fall from about 90 pixels to 0-9 (docs/report/README.md).
  int maxSteps = 2048;
};

// `worldgen report`: error against run time for every method, side by side. Returns exit code.
int runReport(const ReportArgs& args);
// Redraws a report's gnuplot plots from its results.csv (no measuring). Returns exit code.
int replotReport(const std::string& dir);

// Convergence on a fixed function: the band-limited function of each key's level at the smallest
// of Ns, baked at every N of Ns and sampled by every method at the same points against direct
// evaluation of that function. RMS height (m) and RMS normal angle (deg) per method and N.
struct ConvergenceRow {
  std::string method;
  int N;
  double heightRms, normalRmsDeg;
};
std::vector<ConvergenceRow> convergenceStudy(const regolith::terrain::Body& body,
                                             const std::vector<regolith::terrain::TileKey>& keys,
                                             const std::vector<int>& Ns, int pointsPerTile);
// Observed orders (least-squares slope against N - 1) of one method's rows with N >= minN: value
// and gradient.
struct ConvergenceOrders {
  double value, gradient;
};
ConvergenceOrders convergenceOrders(const std::vector<ConvergenceRow>& rows, const std::string& method,
                                    int minN = 0);
// The N of the report's convergence study.
extern const std::vector<int> kConvergenceNs;
