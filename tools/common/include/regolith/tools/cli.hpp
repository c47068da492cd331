#pragma once
// Option values read whole and checked (no "10abc" read as 10, no "10x10x10" as 10x10), and the
// tool boundary: whatever a command throws becomes one "tool: error: ..." line and exit code 2.
#include <functional>
#include <optional>
#include <string>
#include <vector>

namespace CLI {
class App;
}

namespace regolith::tools {

// Comma-separated numbers, each token read whole and finite.
std::vector<double> numberList(const std::string& option, const std::string& text, const char* expected);
// One integer, read whole, in [lo, hi].
int integerArg(const std::string& option, const std::string& text, int lo, int hi);

// --camera lat,lon,alt[,heading,pitch]: degrees and metres; latitude in [-90, 90], altitude
// finite, heading and pitch (when given) in [-360, 360] and [-90, 90].
struct CameraArg {
  double lat = 0, lon = 0, alt = 0;
  std::optional<double> heading, pitch;
};
CameraArg parseCamera(const std::string& option, const std::string& text);

// WxH, both integers in [minSide, maxSide], at most maxPixels in all.
struct SizeArg {
  int width = 0, height = 0;
};
SizeArg parseSize(const std::string& option, const std::string& text, int minSide, int maxSide,
                  long long maxPixels);

// Parses argv into app. Returns the exit code when the tool should stop now: 0 after --help, 2
// with one "tool: error: ..." line for a bad command line (CLI11's own codes, 105 for a range,
// are not passed on).
std::optional<int> parseCommandLine(CLI::App& app, const char* tool, int argc, char** argv);

// Runs a command at the tool boundary: every exception (regolith's, the standard library's,
// allocation failures, a library's own) becomes one "tool: error: ..." line and exit code 2. Also
// ignores SIGXFSZ, so a write past `ulimit -f` fails with an error message instead of killing the
// process without one.
int guarded(const char* tool, const std::function<int()>& body);

}  // namespace regolith::tools
