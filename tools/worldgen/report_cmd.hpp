#pragma once
#include <string>
#include <vector>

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
};

// `worldgen report`: error against run time for every method, side by side. Returns exit code.
int runReport(const ReportArgs& args);
