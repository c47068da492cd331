#include "regolith/tools/cli.hpp"

#include <cerrno>
#include <climits>
#include <cmath>
#include <csignal>
#include <cstdio>
#include <cstdlib>
#include <exception>
#include <new>
#include <sstream>

#include <CLI/CLI.hpp>

#include "regolith/terrain/error.hpp"

namespace regolith::tools {

std::vector<double> numberList(const std::string& option, const std::string& text, const char* expected) {
  std::vector<double> v;
  if (text.empty()) throw Error(option + ": empty (expected " + expected + ")");
  std::stringstream ss(text);
  std::string tok;
  while (std::getline(ss, tok, ',')) {
    char* end = nullptr;
    errno = 0;
    const double d = std::strtod(tok.c_str(), &end);
    if (tok.empty() || end != tok.c_str() + tok.size() || !std::isfinite(d) || errno == ERANGE)
      throw Error(option + ": '" + tok + "' is not a finite number (expected " + expected + ")");
    v.push_back(d);
  }
  if (text.back() == ',') throw Error(option + ": trailing comma (expected " + expected + ")");
  return v;
}

int integerArg(const std::string& option, const std::string& text, int lo, int hi) {
  char* end = nullptr;
  errno = 0;
  const long v = std::strtol(text.c_str(), &end, 10);
  if (text.empty() || end != text.c_str() + text.size() || errno == ERANGE)
    throw Error(option + ": '" + text + "' is not an integer");
  if (v < lo || v > hi)
    throw Error(option + ": " + text + " is out of range [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
  return int(v);
}

CameraArg parseCamera(const std::string& option, const std::string& text) {
  const std::vector<double> v = numberList(option, text, "lat,lon,alt[,heading,pitch]");
  if (v.size() != 3 && v.size() != 5)
    throw Error(option + " expects lat,lon,alt or lat,lon,alt,heading,pitch; got " + std::to_string(v.size()) +
                " numbers");
  requireRange((option + " latitude").c_str(), v[0], -90.0, 90.0);
  requireRange((option + " longitude").c_str(), v[1], -1e6, 1e6);
  CameraArg c{v[0], v[1], v[2], std::nullopt, std::nullopt};
  if (v.size() == 5) {
    requireRange((option + " heading").c_str(), v[3], -360.0, 360.0);
    requireRange((option + " pitch").c_str(), v[4], -90.0, 90.0);
    c.heading = v[3];
    c.pitch = v[4];
  }
  return c;
}

SizeArg parseSize(const std::string& option, const std::string& text, int minSide, int maxSide,
                  long long maxPixels) {
  const auto x = text.find('x');
  if (x == std::string::npos || text.find('x', x + 1) != std::string::npos)
    throw Error(option + " expects WxH (two integers), got '" + text + "'");
  SizeArg s;
  s.width = integerArg(option + " width", text.substr(0, x), minSide, maxSide);
  s.height = integerArg(option + " height", text.substr(x + 1), minSide, maxSide);
  if (static_cast<long long>(s.width) * s.height > maxPixels)
    throw Error(option + ": " + text + " is " + std::to_string(static_cast<long long>(s.width) * s.height) +
                " pixels, more than the " + std::to_string(maxPixels) + " allowed");
  return s;
}

std::optional<int> parseCommandLine(CLI::App& app, const char* tool, int argc, char** argv) {
  try {
    app.parse(argc, argv);
  } catch (const CLI::CallForHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForAllHelp& e) {
    return app.exit(e);
  } catch (const CLI::CallForVersion& e) {
    return app.exit(e);
  } catch (const CLI::ParseError& e) {
    std::fprintf(stderr, "%s: error: %s (see %s --help)\n", tool, e.what(), tool);
    return 2;
  }
  return std::nullopt;
}

int guarded(const char* tool, const std::function<int()>& body) {
  std::signal(SIGXFSZ, SIG_IGN);  // writes past the file-size limit fail with EFBIG instead
  try {
    return body();
  } catch (const std::bad_alloc&) {
    std::fprintf(stderr, "%s: error: out of memory\n", tool);
  } catch (const std::exception& e) {
    std::string m = e.what();
    for (char& c : m)
      if (c == '\n') c = ' ';  // one line
    std::fprintf(stderr, "%s: error: %s\n", tool, m.c_str());
  } catch (...) {
    std::fprintf(stderr, "%s: error: unknown exception\n", tool);
  }
  return 2;
}

}  // namespace regolith::tools
