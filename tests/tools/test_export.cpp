// worldgen export read back with the library that reads each format (docs/bake.md "Exports"):
// EXR and 16-bit PNG heightmaps and Hermite face EXRs through OpenImageIO, OBJ/PLY meshes through
// terrain's mesh loader, .vdb level sets through OpenVDB; values against the body's own queries,
// and byte-identical output for a repeated export. `oiiotool --info` is run where installed.
#include <unistd.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>
#include <string>
#include <utility>
#include <vector>

#include <OpenImageIO/imageio.h>
#include <glm/geometric.hpp>
#include <gtest/gtest.h>
#ifdef REGOLITH_HAS_OPENVDB
#include <openvdb/openvdb.h>
#endif

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/mesh.hpp"

using namespace regolith;
using namespace regolith::terrain;
namespace fs = std::filesystem;

namespace {

const char* kWorld = R"(
name = "export test"
body = "asteroid"
[shape]
type = "sphere"
radius = 2.0e4
[[layers]]
type = "fbm"
octaves = 4
wavelength = 8.0e3
amplitude = 600.0
seed = 3
[tiles]
N = 9
max_level = 6
)";

class Export : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = fs::temp_directory_path() / ("regolith_export_" + std::to_string(::getpid()));
    fs::create_directories(dir_);
    std::ofstream(file("w.toml")) << kWorld;
    body_ = new Body(loadWorld(file("w.toml")));
  }
  static void TearDownTestSuite() {
    delete body_;
    fs::remove_all(dir_);
  }
  static std::string file(const std::string& n) { return (dir_ / n).string(); }
  static int worldgen(const std::string& args) {
    const std::string cmd = std::string("'") + REGOLITH_WORLDGEN + "' export '" + file("w.toml") + "' " + args +
                            " > '" + file("log.txt") + "' 2>&1";
    return std::system(cmd.c_str());
  }
  static std::string log() {
    std::ifstream f(file("log.txt"));
    return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
  }
  static inline fs::path dir_;
  static inline Body* body_ = nullptr;
};

bool haveTool(const char* name) {
  return std::system((std::string("command -v ") + name + " > /dev/null 2>&1").c_str()) == 0;
}

std::string readAll(const std::string& p) {
  std::ifstream f(p, std::ios::binary);
  return std::string(std::istreambuf_iterator<char>(f), std::istreambuf_iterator<char>());
}

}  // namespace

TEST_F(Export, HeightmapExrReadsBackWithQueryValues) {
  ASSERT_EQ(worldgen("--what heightmap --size 64x32 --level 2 -o " + file("h.exr")), 0) << log();
  auto in = OIIO::ImageInput::open(file("h.exr"));
  ASSERT_TRUE(in) << OIIO::geterror();
  const OIIO::ImageSpec& spec = in->spec();
  ASSERT_EQ(spec.width, 64);
  ASSERT_EQ(spec.height, 32);
  ASSERT_EQ(spec.nchannels, 4);
  EXPECT_EQ(spec.channelnames[0], "height");
  EXPECT_EQ(spec.channelnames[3], "normal.U");
  EXPECT_FLOAT_EQ(spec.get_float_attribute("regolith:body_radius"), 2.0e4f);
  EXPECT_EQ(spec.get_string_attribute("regolith:projection"), "equirectangular");
  EXPECT_EQ(spec.get_float_attribute("regolith:height_scale"), 1.0f);
  std::vector<float> px(64 * 32 * 4);
  ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, px.data()));
  in->close();
  for (auto [i, j] : std::vector<std::pair<int, int>>{{0, 0}, {17, 9}, {63, 31}, {40, 20}}) {
    const double lat = 90.0 - 180.0 * (j + 0.5) / 32, lon = -180.0 + 360.0 * (i + 0.5) / 64;
    const SurfacePoint p = body_->surfaceAtLatLon(lat, lon, Source::tiles(2));
    const float* v = &px[4 * (j * 64 + i)];
    EXPECT_EQ(v[0], float(p.heightMeters)) << i << "," << j;
    EXPECT_NEAR(std::sqrt(v[1] * v[1] + v[2] * v[2] + v[3] * v[3]), 1.0, 1e-5);
    EXPECT_GT(v[3], 0.5f);  // up component of an outward normal on gentle terrain
  }
  // Deterministic: a second export is byte-identical.
  ASSERT_EQ(worldgen("--what heightmap --size 64x32 --level 2 -o " + file("h2.exr")), 0) << log();
  EXPECT_EQ(readAll(file("h.exr")), readAll(file("h2.exr")));
  if (haveTool("oiiotool"))
    EXPECT_EQ(std::system(("oiiotool --info '" + file("h.exr") + "' > /dev/null").c_str()), 0);
}

TEST_F(Export, HeightmapPng16RoundTripsWithOffsetAndScale) {
  ASSERT_EQ(worldgen("--what heightmap --size 64x32 --level 2 -o " + file("h.exr")), 0) << log();
  ASSERT_EQ(worldgen("--what heightmap --size 64x32 --level 2 -o " + file("h.png")), 0) << log();
  auto e = OIIO::ImageInput::open(file("h.exr"));
  ASSERT_TRUE(e);
  std::vector<float> ex(64 * 32);
  ASSERT_TRUE(e->read_image(0, 0, 0, 1, OIIO::TypeDesc::FLOAT, ex.data()));
  auto in = OIIO::ImageInput::open(file("h.png"));
  ASSERT_TRUE(in) << OIIO::geterror();
  EXPECT_EQ(in->spec().format, OIIO::TypeDesc::UINT16);
  ASSERT_EQ(in->spec().nchannels, 1);
  const double offset = std::stod(in->spec().get_string_attribute("regolith:height_offset"));
  const double scale = std::stod(in->spec().get_string_attribute("regolith:height_scale"));
  EXPECT_EQ(std::stod(in->spec().get_string_attribute("regolith:body_radius")), 2.0e4);
  std::vector<std::uint16_t> v(64 * 32);
  ASSERT_TRUE(in->read_image(0, 0, 0, 1, OIIO::TypeDesc::UINT16, v.data()));
  double worst = 0;
  for (std::size_t k = 0; k < v.size(); ++k) worst = std::max(worst, std::abs(offset + scale * v[k] - ex[k]));
  EXPECT_LE(worst, 0.5 * scale + 1e-3);
  EXPECT_GT(scale, 0.0);
  auto n = OIIO::ImageInput::open(file("h_normal.png"));
  ASSERT_TRUE(n);
  EXPECT_EQ(n->spec().nchannels, 3);
  EXPECT_EQ(n->spec().format, OIIO::TypeDesc::UINT16);
}

TEST_F(Export, HermiteFaceExrHoldsTheTiles) {
  ASSERT_EQ(worldgen("--what hermite --level 1 -o " + file("herm")), 0) << log();
  for (int f = 0; f < 6; ++f) ASSERT_TRUE(fs::exists(file("herm_face" + std::to_string(f) + ".exr")));
  auto in = OIIO::ImageInput::open(file("herm_face3.exr"));
  ASSERT_TRUE(in) << OIIO::geterror();
  const int S = 2 * 8 + 1;
  ASSERT_EQ(in->spec().width, S);
  ASSERT_EQ(in->spec().nchannels, 4);
  EXPECT_EQ(in->spec().channelnames[1], "S");
  EXPECT_EQ(in->spec().get_int_attribute("regolith:face"), 3);
  EXPECT_EQ(in->spec().get_int_attribute("regolith:tile_N"), 9);
  std::vector<float> px(S * S * 4);
  ASSERT_TRUE(in->read_image(0, 0, 0, 4, OIIO::TypeDesc::FLOAT, px.data()));
  // Tile (x 1, y 0) of face 3 owns its columns 0..8 (the last column) and rows 0..7.
  const HermiteTile t = body_->bakeTile(TileKey::make(3, 1, 1, 0));
  for (auto [i, j] : std::vector<std::pair<int, int>>{{0, 0}, {1, 4}, {7, 7}, {8, 3}, {5, 2}}) {
    const float* v = &px[4 * ((0 * 8 + j) * S + (1 * 8 + i))];
    const auto& tv = t.at(i, j);
    EXPECT_EQ(v[0], float(tv.x + t.heightRef));
    EXPECT_EQ(v[1], tv.y);
    EXPECT_EQ(v[2], tv.z);
    EXPECT_EQ(v[3], tv.w);
  }
}

TEST_F(Export, MeshesParseWithTheMeshLoader) {
  ASSERT_EQ(worldgen("--what mesh --level 1 --mesh-n 5 -o " + file("m.obj")), 0) << log();
  ASSERT_EQ(worldgen("--what mesh --level 1 --mesh-n 5 -o " + file("m.ply")), 0) << log();
  // 2 x 2 tiles of 4 x 4 quads per face, 8 x 8 quads: a closed cube sphere shares its face
  // edges, so V = 6 x 8^2 + 2 (Euler: V - E + F = 2 with E = 3F / 2).
  const std::size_t nv = 6 * 8 * 8 + 2, nt = 6 * 4 * 16 * 2;
  for (const char* name : {"m.obj", "m.ply"}) {
    const TriangleMesh m = loadMesh(file(name));
    EXPECT_EQ(m.vertices.size(), nv) << name;
    EXPECT_EQ(m.triangles.size(), nt) << name;
    // Watertight: every edge belongs to exactly two triangles, once in each direction.
    std::map<std::pair<std::uint32_t, std::uint32_t>, int> edges;
    for (const auto& tr : m.triangles)
      for (int e = 0; e < 3; ++e) ++edges[{tr[e], tr[(e + 1) % 3]}];
    std::size_t open = 0;
    for (const auto& [e, n] : edges) open += n != 1 || edges.count({e.second, e.first}) == 0;
    EXPECT_EQ(open, 0u) << name << ": open or repeated edges";
    double vol = 0;
    for (const auto& tr : m.triangles)
      vol += glm::dot(m.vertices[tr[0]], glm::cross(m.vertices[tr[1]], m.vertices[tr[2]])) / 6.0;
    const double sphere = 4.0 / 3.0 * 3.14159265358979323846 * std::pow(2.0e4, 3);
    EXPECT_NEAR(vol / sphere, 1.0, 0.15) << name << ": closed and outward";
    for (const auto& v : m.vertices) {
      EXPECT_GE(glm::length(v), body_->minRadius() - 1.0);
      EXPECT_LE(glm::length(v), body_->maxRadius() + 1.0);
    }
  }
  // Normals: one unit `vn` per vertex in the OBJ.
  std::ifstream obj(file("m.obj"));
  std::size_t nn = 0;
  for (std::string line; std::getline(obj, line);)
    if (line.rfind("vn ", 0) == 0) {
      std::istringstream ls(line.substr(3));
      double x, y, z;
      ls >> x >> y >> z;
      EXPECT_NEAR(std::sqrt(x * x + y * y + z * z), 1.0, 1e-5);
      ++nn;
    }
  EXPECT_EQ(nn, nv);
  // A region mesh is a part of the whole.
  ASSERT_EQ(worldgen("--what mesh --level 2 --mesh-n 3 --region 0,0,30,40 -o " + file("r.ply")), 0) << log();
  const TriangleMesh r = loadMesh(file("r.ply"));
  EXPECT_GT(r.triangles.size(), 8u);
  EXPECT_LT(r.triangles.size(), 6u * 16 * 8);
}

TEST_F(Export, VdbLevelSetReadsBack) {
#ifdef REGOLITH_HAS_OPENVDB
  ASSERT_EQ(worldgen("--what vdb --level 1 --voxel 800 -o " + file("s.vdb")), 0) << log();
  openvdb::initialize();
  openvdb::io::File f(file("s.vdb"));
  f.open();
  auto base = f.readGrid("surface");
  f.close();
  auto grid = openvdb::gridPtrCast<openvdb::FloatGrid>(base);
  ASSERT_TRUE(grid);
  EXPECT_EQ(grid->getGridClass(), openvdb::GRID_LEVEL_SET);
  EXPECT_NEAR(grid->voxelSize()[0], 800.0, 1e-9);
  EXPECT_EQ(grid->metaValue<double>("regolith:body_radius"), 2.0e4);
  auto acc = grid->getConstAccessor();
  auto at = [&](const glm::dvec3& p) {
    const auto ijk = grid->transform().worldToIndexCellCentered(openvdb::Vec3d(p.x, p.y, p.z));
    return acc.getValue(ijk);
  };
  EXPECT_LT(at({0, 0, 0}), 0.0f);         // inside
  EXPECT_GT(at({0, 0, 3.0e4}), 0.0f);     // outside
  for (const glm::dvec3 d : {glm::dvec3(1, 0, 0), glm::normalize(glm::dvec3(1, 2, 3)), glm::dvec3(0, 0, -1)}) {
    const SurfacePoint p = body_->surfaceAt(d, Source::tiles(1));
    EXPECT_LT(std::abs(at(p.position)), 2.0f * 800.0f) << "surface point " << d.x << "," << d.y << "," << d.z;
  }
  if (haveTool("vdb_print"))
    EXPECT_EQ(std::system(("vdb_print '" + file("s.vdb") + "' > /dev/null").c_str()), 0);
#else
  EXPECT_NE(worldgen("--what vdb -o " + file("s.vdb")), 0);
  EXPECT_NE(log().find("REGOLITH_WITH_OPENVDB=OFF"), std::string::npos) << log();
#endif
}
