#include "camera_path.hpp"

#include <algorithm>
#include <cstdio>
#include <fstream>
#include <sstream>

#include <glm/geometric.hpp>

#include "fly_camera.hpp"
#include "regolith/terrain/error.hpp"

namespace regolith::fly {

engine::Camera CameraPath::at(double t) const {
  if (keys.empty()) throw Error("camera path: no keys");
  if (t <= keys.front().t) return keys.front().cam;
  if (t >= keys.back().t) return keys.back().cam;
  const auto it = std::upper_bound(keys.begin(), keys.end(), t,
                                   [](double v, const PathKey& k) { return v < k.t; });
  const PathKey& b = *it;
  const PathKey& a = *(it - 1);
  const double u = (t - a.t) / (b.t - a.t);
  engine::Camera c = a.cam;
  c.position = a.cam.position + (b.cam.position - a.cam.position) * u;
  c.forward = glm::normalize(a.cam.forward + (b.cam.forward - a.cam.forward) * u);
  c.up = glm::normalize(a.cam.up + (b.cam.up - a.cam.up) * u);
  // Keep up orthogonal to forward (the renderer expects it).
  const glm::dvec3 right = glm::normalize(glm::cross(c.forward, c.up));
  c.up = glm::cross(right, c.forward);
  return c;
}

CameraPath loadPath(const std::string& file, const terrain::Body& body) {
  std::ifstream in(file);
  if (!in) throw Error(file + ": cannot open camera path");
  CameraPath p;
  std::string line;
  int lineNo = 0;
  while (std::getline(in, line)) {
    ++lineNo;
    const auto first = line.find_first_not_of(" \t\r");
    if (first == std::string::npos || line[first] == '#') continue;
    std::istringstream ss(line);
    const std::string where = file + ":" + std::to_string(lineNo) + ": ";
    PathKey k;
    if (line.compare(first, 3, "geo") == 0) {
      std::string tag;
      double lat, lon, alt, heading, pitch;
      if (!(ss >> tag >> k.t >> lat >> lon >> alt >> heading >> pitch))
        throw Error(where + "expected 'geo t lat lon alt heading pitch'");
      k.cam = engine::cameraFromGeodetic(body, lat, lon, alt, heading, pitch);
    } else {
      glm::dvec3 pos, fw, up;
      if (!(ss >> k.t >> pos.x >> pos.y >> pos.z >> fw.x >> fw.y >> fw.z >> up.x >> up.y >> up.z))
        throw Error(where + "expected 't px py pz fx fy fz ux uy uz' (10 numbers) or a 'geo' line");
      if (glm::length(fw) < 1e-9 || glm::length(up) < 1e-9)
        throw Error(where + "forward and up must be non-zero");
      k.cam.position = pos;
      k.cam.forward = glm::normalize(fw);
      k.cam.up = glm::normalize(up);
    }
    std::string extra;
    if (ss >> extra) throw Error(where + "unexpected '" + extra + "' after the key");
    if (!p.keys.empty() && !(k.t > p.keys.back().t))
      throw Error(where + "times must increase (" + std::to_string(k.t) + " after " +
                  std::to_string(p.keys.back().t) + ")");
    p.keys.push_back(k);
  }
  if (p.keys.empty()) throw Error(file + ": the camera path has no keys");
  return p;
}

void savePath(const std::string& file, const CameraPath& path, const std::string& worldName) {
  FILE* f = std::fopen(file.c_str(), "w");
  if (!f) throw Error(file + ": cannot write camera path");
  std::fprintf(f, "# regolith camera path v1, world %s\n", worldName.c_str());
  std::fprintf(f, "# t px py pz fx fy fz ux uy uz  (seconds; body frame, metres; unit forward, up)\n");
  for (const auto& k : path.keys) {
    const auto& c = k.cam;
    std::fprintf(f, "%.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g %.17g\n", k.t,
                 c.position.x, c.position.y, c.position.z, c.forward.x, c.forward.y, c.forward.z,
                 c.up.x, c.up.y, c.up.z);
  }
  if (std::fclose(f) != 0) throw Error(file + ": write failed");
}

}  // namespace regolith::fly
