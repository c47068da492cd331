// worldgen export (docs/bake.md "Exports"). Every export is deterministic: the same world and
// arguments give the same bytes (no dates or host names are written).
#include "export_cmd.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <map>
#include <numbers>
#include <sstream>

#include <OpenImageIO/imageio.h>
#include <glm/geometric.hpp>
#include <tbb/parallel_for.h>

#ifdef REGOLITH_HAS_OPENVDB
#include <openvdb/openvdb.h>
#include <openvdb/tools/MeshToVolume.h>
#endif

#include "bake_cmd.hpp"
#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/tile_store.hpp"
#include "regolith/tools/cli.hpp"
#include "regolith/tools/files.hpp"
#include "regolith/tools/images.hpp"
#include "regolith/tools/progress.hpp"

namespace regolith::tools {

using namespace regolith::terrain;

namespace {

std::string ext(const std::string& p) {
  const auto d = p.find_last_of('.');
  if (d == std::string::npos) return "";
  std::string e = p.substr(d + 1);
  std::transform(e.begin(), e.end(), e.begin(), [](unsigned char c) { return std::tolower(c); });
  return e;
}
std::string stem(const std::string& p) {
  const auto d = p.find_last_of('.');
  const auto s = p.find_last_of('/');
  if (d == std::string::npos || (s != std::string::npos && d < s)) return p;
  return p.substr(0, d);
}
std::string num(double v) {
  char b[40];
  std::snprintf(b, sizeof b, "%.17g", v);
  return b;
}

// Metadata every image carries (float attributes for EXR; PNG keeps them as text chunks).
void commonMeta(OIIO::ImageSpec& spec, const Body& body, bool text) {
  auto put = [&](const char* k, double v) {
    if (text) spec.attribute(k, num(v));
    else spec.attribute(k, float(v));
  };
  spec.attribute("regolith:world", body.desc().name);
  spec.attribute("regolith:world_hash", hashHex(worldHash(body)));
  put("regolith:body_radius", body.referenceRadius());
  spec.attribute("regolith:body_radius_units", "m");
  spec.attribute("Software", "regolith worldgen");
  // OpenEXR output stamps the time unless told otherwise; a fixed value keeps exports byte-identical.
  spec.attribute("DateTime", "");
}

// The coarsest level whose texels are no wider than the pixels: finer tiles would add detail the
// pixels cannot hold (and alias), and cost a tile bake per pixel.
int heightmapLevel(const Body& body, int W, int H) {
  const double pixel = std::min(2.0 * std::numbers::pi / W, std::numbers::pi / H);  // radians
  int L = 0;
  while (L < body.defaultLevel() && body.levelTexel(L) > pixel) ++L;
  return L;
}

int exportHeightmap(const Body& body, const ExportArgs& a) {
  // Sized before any work: two float buffers of 4 values per pixel, and the image.
  constexpr long long kMaxPixels = 64LL << 20;
  const SizeArg sz = parseSize("--size", a.size, 1, 65536, kMaxPixels);
  const int W = sz.width, H = sz.height;
  if (W < 2) throw Error("--size: a heightmap is at least 2 pixels wide");
  const std::string e = ext(a.output);
  if (e != "exr" && e != "png") throw Error("heightmap: -o must end in .exr or .png, got " + a.output);
  const int level = a.level >= 0 ? a.level : heightmapLevel(body, W, H);
  const Source src = a.reference ? Source::direct() : Source::tiles(level);
  if (!a.reference)
    std::printf("export: heightmap %dx%d from level-%d tiles (texel %.3g km, pixel %.3g km at the equator%s)\n", W, H,
                level, body.levelTexel(level) * body.referenceRadius() / 1e3,
                2.0 * std::numbers::pi / W * body.referenceRadius() / 1e3,
                a.level >= 0 ? "" : "; --level for finer tiles");
  std::fflush(stdout);
  // Equirectangular, pixel centres: lon = -180 + 360 (i + 0.5) / W, lat = 90 - 180 (j + 0.5) / H.
  // Rows in bands, each band's queries grouped by tile (Body::surfaceBatch).
  std::vector<float> hgt(std::size_t(W) * H), nrm(std::size_t(W) * H * 3);
  Progress progress("export", "heightmap rows", std::size_t(H));
  const int band = std::max(1, int((1 << 18) / W));
  std::vector<glm::dvec3> dirs;
  std::vector<SurfacePoint> pts;
  for (int j0 = 0; j0 < H; j0 += band) {
    const int j1 = std::min(H, j0 + band);
    dirs.resize(std::size_t(j1 - j0) * W);
    pts.resize(dirs.size());
    tbb::parallel_for(j0, j1, [&](int j) {
      const double lat = 90.0 - 180.0 * (j + 0.5) / H;
      for (int i = 0; i < W; ++i)
        dirs[std::size_t(j - j0) * W + i] = body.directionAt(lat, -180.0 + 360.0 * (i + 0.5) / W);
    });
    body.surfaceBatch(dirs.data(), dirs.size(), src, pts.data());
    tbb::parallel_for(j0, j1, [&](int j) {
      const double lat = 90.0 - 180.0 * (j + 0.5) / H;
      for (int i = 0; i < W; ++i) {
        const double lon = -180.0 + 360.0 * (i + 0.5) / W;
        const SurfacePoint& p = pts[std::size_t(j - j0) * W + i];
        const glm::dmat3 enu = body.enuFrame(lat, lon);
        const std::size_t k = std::size_t(j) * W + i;
        hgt[k] = float(p.heightMeters);
        for (int c = 0; c < 3; ++c) nrm[3 * k + c] = float(glm::dot(p.normal, enu[c]));
      }
    });
    progress.add(std::size_t(j1 - j0));
  }
  progress.finish();
  const auto [mn, mx] = std::minmax_element(hgt.begin(), hgt.end());
  const double lo = *mn, hi = *mx;
  auto meta = [&](OIIO::ImageSpec& s, bool text) {
    commonMeta(s, body, text);
    s.attribute("regolith:projection", "equirectangular");
    s.attribute("regolith:pixel_centres", "lon = -180 + 360 (i + 0.5) / W, lat = 90 - 180 (j + 0.5) / H (degrees, geodetic)");
    s.attribute("regolith:height", "radial height above the reference surface r0, metres");
    s.attribute("regolith:normal_frame", "local east, north, up");
    s.attribute("regolith:source", a.reference ? std::string("reference") : "tiles level " + std::to_string(level));
  };
  if (e == "exr") {
    std::vector<float> px(std::size_t(W) * H * 4);
    for (std::size_t k = 0; k < hgt.size(); ++k) {
      px[4 * k] = hgt[k];
      for (int c = 0; c < 3; ++c) px[4 * k + 1 + c] = nrm[3 * k + c];
    }
    OIIO::ImageSpec spec(W, H, 4, OIIO::TypeDesc::FLOAT);
    spec.channelnames = {"height", "normal.E", "normal.N", "normal.U"};
    spec.alpha_channel = -1;
    spec.attribute("compression", "zip");
    meta(spec, false);
    spec.attribute("regolith:height_offset", 0.0f);
    spec.attribute("regolith:height_scale", 1.0f);
    spec.attribute("regolith:height_min", float(lo));
    spec.attribute("regolith:height_max", float(hi));
    writeImage(a.output, spec, px.data(), OIIO::TypeDesc::FLOAT);
    std::printf("export: %s: %dx%d float EXR (height, normal.E/N/U), height %.3f .. %.3f m\n",
                a.output.c_str(), W, H, lo, hi);
  } else {
    // height = offset + scale * value, value in 0..65535.
    const double scale = hi > lo ? (hi - lo) / 65535.0 : 1.0;
    std::vector<std::uint16_t> g(hgt.size()), n(nrm.size());
    for (std::size_t k = 0; k < hgt.size(); ++k)
      g[k] = static_cast<std::uint16_t>(std::clamp(std::lround((hgt[k] - lo) / scale), 0L, 65535L));
    for (std::size_t k = 0; k < nrm.size(); ++k)
      n[k] = static_cast<std::uint16_t>(std::clamp(std::lround((nrm[k] * 0.5 + 0.5) * 65535.0), 0L, 65535L));
    OIIO::ImageSpec spec(W, H, 1, OIIO::TypeDesc::UINT16);
    meta(spec, true);
    spec.attribute("oiio:ColorSpace", "Linear");  // data, not a picture: no sRGB curve
    spec.attribute("regolith:height_offset", num(lo));
    spec.attribute("regolith:height_scale", num(scale));
    spec.attribute("ImageDescription", "height [m] = " + num(lo) + " + " + num(scale) + " * value; " +
                                           body.desc().name + ", radius " + num(body.referenceRadius()) + " m");
    writeImage(a.output, spec, g.data(), OIIO::TypeDesc::UINT16);
    const std::string np = stem(a.output) + "_normal.png";
    OIIO::ImageSpec ns(W, H, 3, OIIO::TypeDesc::UINT16);
    meta(ns, true);
    ns.attribute("oiio:ColorSpace", "Linear");
    ns.attribute("ImageDescription", "normal (east, north, up) = 2 value / 65535 - 1");
    writeImage(np, ns, n.data(), OIIO::TypeDesc::UINT16);
    std::printf("export: %s: %dx%d 16-bit PNG, height = %.6g + %.6g * value; normals in %s\n",
                a.output.c_str(), W, H, lo, scale, np.c_str());
  }
  return 0;
}

int exportHermite(const Body& body, const ExportArgs& a) {
  const int L = a.level >= 0 ? a.level : 0;
  requireRange("--level", L, 0, 8);
  const int N = body.desc().tiles.N, M = 1 << L;
  const int S = M * (N - 1) + 1;
  if (S > 16385) throw Error("hermite: a face image of " + std::to_string(S) + "^2 texels is too large; lower --level");
  const std::string pre = ext(a.output) == "exr" ? stem(a.output) : a.output;
  for (int f = 0; f < 6; ++f) {
    std::vector<float> px(std::size_t(S) * S * 4);
    tbb::parallel_for(0, M * M, [&](int id) {
      const TileKey k = TileKey::make(f, L, std::uint32_t(id % M), std::uint32_t(id / M));
      const auto t = body.tile(k);  // from an attached store when there is one
      // Shared edge nodes belong to one tile (the lower one; the last row/column to the last
      // tile), so every pixel has one writer and the image is deterministic.
      const int ni = int(k.x) == M - 1 ? N : N - 1, nj = int(k.y) == M - 1 ? N : N - 1;
      for (int j = 0; j < nj; ++j)
        for (int i = 0; i < ni; ++i) {
          const auto& v = t->at(i, j);
          const std::size_t o = (std::size_t(k.y) * (N - 1) + j) * S + (std::size_t(k.x) * (N - 1) + i);
          px[4 * o] = float(v.x + t->heightRef);
          px[4 * o + 1] = v.y;
          px[4 * o + 2] = v.z;
          px[4 * o + 3] = v.w;
        }
    });
    OIIO::ImageSpec spec(S, S, 4, OIIO::TypeDesc::FLOAT);
    spec.channelnames = {"H", "S", "T", "X"};
    spec.alpha_channel = -1;
    spec.attribute("compression", "zip");
    commonMeta(spec, body, false);
    spec.attribute("regolith:face", f);
    spec.attribute("regolith:level", L);
    spec.attribute("regolith:tile_N", N);
    spec.attribute("regolith:projection", toString(body.desc().tiles.projection));
    spec.attribute("regolith:twist", toString(body.desc().tiles.twist));
    spec.attribute("regolith:texel_spacing_st", float(1.0 / (N - 1)));
    spec.attribute("regolith:height_offset", 0.0f);
    spec.attribute("regolith:height_scale", 1.0f);
    spec.attribute("regolith:channels",
                   "H = r(w) - R_ref [m]; S, T = d dH/ds, d dH/dt; X = d^2 d2H/dsdt, d = 1/(N-1), (s, t) tile-local; "
                   "x = column along s, y = row along t; U = -1 + 2 x / (width - 1)");
    const std::string path = pre + "_face" + std::to_string(f) + ".exr";
    writeImage(path, spec, px.data(), OIIO::TypeDesc::FLOAT);
    std::printf("export: %s: %dx%d Hermite (H, S, T, X), face %d level %d\n", path.c_str(), S, S, f, L);
  }
  return 0;
}

struct Mesh {
  std::vector<glm::dvec3> p, n;
  std::vector<std::array<std::uint32_t, 3>> tri;
};

Mesh buildMesh(const Body& body, int L, int G, const std::string& region) {
  requireRange("--mesh-n", G, 2, 257);
  // Sized before any work: the whole body's vertex count bounds a region's, and key selection
  // walks every level up to L.
  constexpr double kMaxVertices = 2e7;
  requireRange("mesh --level", L, 0, 10);
  const double whole = 6.0 * std::ldexp(1.0, 2 * L) * double(G) * double(G);
  if (region.empty() && whole > kMaxVertices)
    throw Error("mesh: level " + std::to_string(L) + " with " + std::to_string(G) + " vertices per tile edge is " +
                num(whole) + " vertices, more than " + num(kMaxVertices) + "; lower --level or --mesh-n, or give --region");
  std::vector<TileKey> keys;
  for (const TileKey& k : selectKeys(body, L, "", region))
    if (k.level == L) keys.push_back(k);
  if (double(keys.size()) * G * G > kMaxVertices)
    throw Error("mesh: the region holds " + std::to_string(keys.size()) + " level-" + std::to_string(L) + " tiles, " +
                num(double(keys.size()) * G * G) + " vertices, more than " + num(kMaxVertices) +
                "; lower --level or --mesh-n");
  const Projection proj = body.desc().tiles.projection;
  Mesh m;
  // Vertices on a face's outer edge are shared with the neighbouring face: welded by direction
  // (rounded to 1e-10 rad, far below any vertex spacing), so the whole-body mesh is watertight.
  std::map<std::array<long long, 3>, std::uint32_t> edge;
  const std::uint64_t faceSpan = (std::uint64_t(1) << L) * std::uint64_t(G - 1);
  // Vertices shared inside a face: global grid index (face, X, Y); face edges are welded below.
  std::map<std::tuple<int, std::uint64_t, std::uint64_t>, std::uint32_t> index;
  std::vector<std::pair<TileKey, std::vector<SurfacePoint>>> grids(keys.size());
  tbb::parallel_for(std::size_t(0), keys.size(), [&](std::size_t t) {
    const TileKey& k = keys[t];
    std::vector<SurfacePoint> g(std::size_t(G) * G);
    for (int j = 0; j < G; ++j)
      for (int i = 0; i < G; ++i) {
        const glm::dvec3 w = directionFromFace(proj, k.face, k.projectionCoord({double(i) / (G - 1), double(j) / (G - 1)}));
        g[std::size_t(j) * G + i] = body.surfaceAt(w, Source::tiles(L));
      }
    grids[t] = {k, std::move(g)};
  });
  for (const auto& [k, g] : grids) {
    std::vector<std::uint32_t> id(g.size());
    for (int j = 0; j < G; ++j)
      for (int i = 0; i < G; ++i) {
        const auto key = std::make_tuple(k.face, std::uint64_t(k.x) * (G - 1) + i, std::uint64_t(k.y) * (G - 1) + j);
        auto it = index.find(key);
        if (it == index.end()) {
          const SurfacePoint& sp = g[std::size_t(j) * G + i];
          const std::uint64_t X = std::get<1>(key), Y = std::get<2>(key);
          std::uint32_t v = std::uint32_t(m.p.size());
          if (X == 0 || Y == 0 || X == faceSpan || Y == faceSpan) {
            const std::array<long long, 3> q{std::llround(sp.direction.x * 1e10), std::llround(sp.direction.y * 1e10),
                                             std::llround(sp.direction.z * 1e10)};
            const auto [e, fresh] = edge.emplace(q, v);
            v = e->second;
          }
          if (v == m.p.size()) {
            m.p.push_back(sp.position);
            m.n.push_back(sp.normal);
          }
          it = index.emplace(key, v).first;
        }
        id[std::size_t(j) * G + i] = it->second;
      }
    for (int j = 0; j + 1 < G; ++j)
      for (int i = 0; i + 1 < G; ++i) {
        const std::uint32_t a = id[j * G + i], b = id[j * G + i + 1], c = id[(j + 1) * G + i],
                            d = id[(j + 1) * G + i + 1];
        for (auto tr : {std::array<std::uint32_t, 3>{a, b, d}, std::array<std::uint32_t, 3>{a, d, c}}) {
          const glm::dvec3 nn = glm::cross(m.p[tr[1]] - m.p[tr[0]], m.p[tr[2]] - m.p[tr[0]]);
          if (glm::dot(nn, m.p[tr[0]] + m.p[tr[1]] + m.p[tr[2]]) < 0) std::swap(tr[1], tr[2]);  // outward
          m.tri.push_back(tr);
        }
      }
  }
  return m;
}

int exportMesh(const Body& body, const ExportArgs& a) {
  const int L = a.level >= 0 ? a.level : 2;
  const std::string e = ext(a.output);
  if (e != "obj" && e != "ply") throw Error("mesh: -o must end in .obj or .ply, got " + a.output);
  const Mesh m = buildMesh(body, L, a.meshN, a.region);
  writeFileAtomically(a.output, [&](std::FILE* f) {
  if (e == "obj") {
    std::fprintf(f, "# regolith worldgen export: %s, level %d tiles, %d vertices per tile edge, metres, body frame\n",
                 body.desc().name.c_str(), L, a.meshN);
    for (const auto& p : m.p) std::fprintf(f, "v %.10g %.10g %.10g\n", p.x, p.y, p.z);
    for (const auto& n : m.n) std::fprintf(f, "vn %.7f %.7f %.7f\n", n.x, n.y, n.z);
    for (const auto& t : m.tri)
      std::fprintf(f, "f %u//%u %u//%u %u//%u\n", t[0] + 1, t[0] + 1, t[1] + 1, t[1] + 1, t[2] + 1, t[2] + 1);
  } else {
    std::fprintf(f, "ply\nformat ascii 1.0\ncomment regolith worldgen export: %s, level %d, metres, body frame\n"
                    "element vertex %zu\nproperty double x\nproperty double y\nproperty double z\n"
                    "property float nx\nproperty float ny\nproperty float nz\n"
                    "element face %zu\nproperty list uchar int vertex_indices\nend_header\n",
                 body.desc().name.c_str(), L, m.p.size(), m.tri.size());
    for (std::size_t i = 0; i < m.p.size(); ++i)
      std::fprintf(f, "%.10g %.10g %.10g %.7f %.7f %.7f\n", m.p[i].x, m.p[i].y, m.p[i].z, m.n[i].x, m.n[i].y, m.n[i].z);
    for (const auto& t : m.tri) std::fprintf(f, "3 %u %u %u\n", t[0], t[1], t[2]);
  }
  });
  std::printf("export: %s: %zu vertices, %zu triangles (level %d)\n", a.output.c_str(), m.p.size(), m.tri.size(), L);
  return 0;
}

int exportVdb(const Body& body, const ExportArgs& a) {
#ifdef REGOLITH_HAS_OPENVDB
  if (ext(a.output) != "vdb") throw Error("vdb: -o must end in .vdb, got " + a.output);
  if (!a.region.empty())
    throw Error("vdb: --region is not supported: a level set needs a closed surface, and a region's "
                "mesh is open (export --what mesh --region for a region)");
  const double rMax = body.maxRadius();
  if (!std::isfinite(a.voxel) || a.voxel < 0)
    throw Error("vdb: --voxel must be a positive number of metres (0 or left out: the body's radius / 96), got " + num(a.voxel));
  const double voxel = a.voxel > 0 ? a.voxel : rMax / 96.0;
  // A level set is for bodies whose relief a voxel grid of at most 1024 across can show: the
  // default voxel must be finer than the relief, or the export is a smooth ball.
  const double relief = body.maxRadius() - body.minRadius();
  if (a.voxel == 0 && voxel > relief)
    throw Error("vdb: the default voxel (" + num(voxel) + " m, the radius / 96) is coarser than the body's relief (" +
                num(relief) + " m): the level set would show none of it, and a voxel fine enough needs more than 1024 "
                "across; export --what mesh instead, or give --voxel");
  if (rMax / voxel > 1024)
    throw Error("vdb: the body spans " + num(2 * rMax / voxel) +
                " voxels; a level set export is for small bodies (raise --voxel to at least " + num(rMax / 1024) + " m)");
  const int L = a.level >= 0 ? a.level : 2;
  // Mesh spacing at about a voxel: G - 1 segments per tile edge.
  const double tileArc = (std::numbers::pi / 2) * body.minRadius() / (1 << L);
  const int G = std::max(a.meshN, std::min(static_cast<int>(std::ceil(tileArc / voxel)) + 1, 129));
  const Mesh m = buildMesh(body, L, G, "");
  openvdb::initialize();
  std::vector<openvdb::Vec3s> pts(m.p.size());
  std::vector<openvdb::Vec3I> tri(m.tri.size());
  for (std::size_t i = 0; i < m.p.size(); ++i) pts[i] = openvdb::Vec3s(float(m.p[i].x), float(m.p[i].y), float(m.p[i].z));
  for (std::size_t i = 0; i < m.tri.size(); ++i) tri[i] = openvdb::Vec3I(m.tri[i][0], m.tri[i][1], m.tri[i][2]);
  auto xf = openvdb::math::Transform::createLinearTransform(voxel);
  auto grid = openvdb::tools::meshToLevelSet<openvdb::FloatGrid>(*xf, pts, tri, 3.0f);
  grid->setName("surface");
  grid->setGridClass(openvdb::GRID_LEVEL_SET);
  grid->insertMeta("regolith:world", openvdb::StringMetadata(body.desc().name));
  grid->insertMeta("regolith:world_hash", openvdb::StringMetadata(hashHex(worldHash(body))));
  grid->insertMeta("regolith:body_radius", openvdb::DoubleMetadata(body.referenceRadius()));
  grid->insertMeta("regolith:level", openvdb::Int32Metadata(L));
  grid->insertMeta("regolith:units", openvdb::StringMetadata("metres, body frame"));
  {
    PendingFile pf(a.output);
    openvdb::io::File file(pf.temp().string());
    file.write({grid});
    file.close();
    pf.commit();
  }
  std::printf("export: %s: level set 'surface', voxel %.4g m, %llu active voxels, from a %zu-triangle mesh (level %d)\n",
              a.output.c_str(), voxel, static_cast<unsigned long long>(grid->activeVoxelCount()), m.tri.size(), L);
  return 0;
#else
  (void)body;
  (void)a;
  throw Error("vdb export needs OpenVDB: this build has REGOLITH_WITH_OPENVDB=OFF");
#endif
}

}  // namespace

int runExport(const Body& body, const ExportArgs& a) {
  if (a.output.empty()) throw Error("export: -o OUTPUT is required");
  if (a.what == "heightmap") return exportHeightmap(body, a);
  if (a.what == "hermite") return exportHermite(body, a);
  if (a.what == "mesh") return exportMesh(body, a);
  if (a.what == "vdb") return exportVdb(body, a);
  throw Error("export --what must be heightmap, hermite, mesh or vdb, got '" + a.what + "'");
}

}  // namespace regolith::tools
