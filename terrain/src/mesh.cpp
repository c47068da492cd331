#include "regolith/terrain/mesh.hpp"

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include <glm/geometric.hpp>

#include "regolith/terrain/error.hpp"

namespace regolith::terrain {

namespace {

[[noreturn]] void fail(const std::string& path, int line, const std::string& what) {
  throw Error(path + ":" + std::to_string(line) + ": " + what);
}

std::uint32_t resolveIndex(long long idx, std::size_t nverts, const std::string& path, int line) {
  long long i = idx > 0 ? idx - 1 : static_cast<long long>(nverts) + idx;
  if (idx == 0 || i < 0 || i >= static_cast<long long>(nverts))
    fail(path, line, "face index " + std::to_string(idx) + " outside the " +
                         std::to_string(nverts) + " vertices defined so far");
  return static_cast<std::uint32_t>(i);
}

TriangleMesh loadObj(std::istream& in, const std::string& path) {
  TriangleMesh m;
  std::string s;
  int line = 0;
  while (std::getline(in, s)) {
    ++line;
    std::istringstream ls(s);
    std::string tag;
    if (!(ls >> tag) || tag[0] == '#') continue;
    if (tag == "v") {
      glm::dvec3 v;
      if (!(ls >> v.x >> v.y >> v.z)) fail(path, line, "vertex needs three numbers");
      if (!std::isfinite(v.x) || !std::isfinite(v.y) || !std::isfinite(v.z))
        fail(path, line, "vertex coordinate is not finite");
      m.vertices.push_back(v);
    } else if (tag == "f") {
      std::vector<std::uint32_t> poly;
      std::string tok;
      while (ls >> tok) {
        long long idx = 0;
        try {
          idx = std::stoll(tok.substr(0, tok.find('/')));
        } catch (...) {
          fail(path, line, "bad face index '" + tok + "'");
        }
        poly.push_back(resolveIndex(idx, m.vertices.size(), path, line));
      }
      if (poly.size() < 3) fail(path, line, "face needs at least three vertices");
      for (std::size_t k = 1; k + 1 < poly.size(); ++k)
        m.triangles.push_back({poly[0], poly[k], poly[k + 1]});
    }
  }
  return m;
}

TriangleMesh loadPly(std::istream& in, const std::string& path) {
  std::string s;
  int line = 0;
  std::size_t nv = 0, nf = 0;
  bool ascii = false;
  while (std::getline(in, s)) {
    ++line;
    std::istringstream ls(s);
    std::string tag;
    ls >> tag;
    if (tag == "format") {
      std::string f;
      ls >> f;
      ascii = f == "ascii";
      if (!ascii) fail(path, line, "only ASCII PLY is supported, got format " + f);
    } else if (tag == "element") {
      std::string what;
      std::size_t n = 0;
      ls >> what >> n;
      if (what == "vertex") nv = n;
      if (what == "face") nf = n;
    } else if (tag == "end_header") {
      break;
    }
  }
  if (!ascii) fail(path, line, "missing 'format ascii 1.0' header");
  TriangleMesh m;
  for (std::size_t i = 0; i < nv; ++i) {
    if (!std::getline(in, s)) fail(path, line, "file ends inside the vertex list");
    ++line;
    std::istringstream ls(s);
    glm::dvec3 v;
    if (!(ls >> v.x >> v.y >> v.z)) fail(path, line, "vertex needs three numbers");
    m.vertices.push_back(v);
  }
  for (std::size_t i = 0; i < nf; ++i) {
    if (!std::getline(in, s)) fail(path, line, "file ends inside the face list");
    ++line;
    std::istringstream ls(s);
    std::size_t k = 0;
    ls >> k;
    std::vector<std::uint32_t> poly;
    for (std::size_t j = 0; j < k; ++j) {
      long long idx = -1;
      if (!(ls >> idx) || idx < 0 || static_cast<std::size_t>(idx) >= nv)
        fail(path, line, "bad face index");
      poly.push_back(static_cast<std::uint32_t>(idx));
    }
    if (poly.size() < 3) fail(path, line, "face needs at least three vertices");
    for (std::size_t j = 1; j + 1 < poly.size(); ++j)
      m.triangles.push_back({poly[0], poly[j], poly[j + 1]});
  }
  return m;
}

}  // namespace

TriangleMesh loadMesh(const std::string& path) {
  // Sized and typed before it is read: a regular file of at most 512 MiB.
  std::error_code ec;
  const auto st = std::filesystem::status(path, ec);
  if (ec || !std::filesystem::exists(st)) throw Error(path + ": cannot open mesh file (no such file)");
  if (std::filesystem::is_directory(st)) throw Error(path + ": is a folder, not a mesh file (.obj or .ply)");
  if (!std::filesystem::is_regular_file(st)) throw Error(path + ": not a regular file (a mesh is an .obj or .ply file)");
  if (std::filesystem::file_size(path, ec) > (std::uintmax_t(512) << 20))
    throw Error(path + ": mesh file larger than 512 MiB");
  std::ifstream in(path);
  if (!in) throw Error(path + ": cannot open mesh file");
  const bool ply = path.size() > 4 && (path.substr(path.size() - 4) == ".ply" ||
                                       path.substr(path.size() - 4) == ".PLY");
  TriangleMesh m = ply ? loadPly(in, path) : loadObj(in, path);
  if (m.vertices.size() < 4 || m.triangles.size() < 4)
    throw Error(path + ": a closed mesh needs at least 4 vertices and 4 triangles, got " +
                std::to_string(m.vertices.size()) + " and " + std::to_string(m.triangles.size()));
  return m;
}

void saveObj(const TriangleMesh& m, const std::string& path) {
  std::ofstream out(path);
  if (!out) throw Error(path + ": cannot write mesh file");
  out.precision(9);
  for (const auto& v : m.vertices) out << "v " << v.x << ' ' << v.y << ' ' << v.z << '\n';
  for (const auto& t : m.triangles)
    out << "f " << t[0] + 1 << ' ' << t[1] + 1 << ' ' << t[2] + 1 << '\n';
  out.close();  // the last buffer is written here: a full disk shows only after it
  if (!out) throw Error(path + ": write failed (disk full or over a file-size limit?)");
}

double meanVertexRadius(const TriangleMesh& m) {
  double s = 0;
  for (const auto& v : m.vertices) s += glm::length(v);
  return m.vertices.empty() ? 0.0 : s / static_cast<double>(m.vertices.size());
}

}  // namespace regolith::terrain
