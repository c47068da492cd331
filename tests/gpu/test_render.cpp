// The raymarcher on lavapipe: analytic silhouettes and shading, CPU/GPU sampler agreement, GLSL
// noise against the C++ reference, every method, bad cameras, and a clean validation layer.
#include <cmath>
#include <cstdint>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <set>
#include <memory>
#include <numbers>
#include <random>

#include <gtest/gtest.h>

#include "noise_eval.comp.h"
#include "gpu_test_context.hpp"
#include "regolith/engine/context.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/noise.hpp"
#include "regolith/terrain/samplers.hpp"
#include "regolith/terrain/world.hpp"
#include "project_face.comp.h"
#include "sample_tiles.comp.h"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;

namespace {


std::unique_ptr<Body> sphereBody(double R, int N = 33) {
  return std::make_unique<Body>(parseWorld("[shape]\ntype = \"sphere\"\nradius = " +
                                           std::to_string(R) + "\n[tiles]\nN = " +
                                           std::to_string(N) + "\n[render]\nsun = [1.0, 0.0, 0.0]\n"));
}

const Body& defaultBody() {
  static std::unique_ptr<Body> b = std::make_unique<Body>(
      loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/default.toml"));
  return *b;
}

bool isHit(const RenderImage& img, int x, int y) {
  return img.aux[std::size_t(y) * img.width + x].w >= 0.0f;
}

}  // namespace

TEST(Render, ZeroReliefSphereSilhouetteMatchesTheAnalyticDisc) {
  // Camera on +X at distance D looking at the centre: the disc's angular radius is asin(R / D);
  // in pixels from the image centre, tan(asin(R/D)) / tan(fov/2) * H/2. Each row's first and
  // last hit pixel must lie within half a pixel of the analytic edge (pixel centres sampled).
  const double R = 1.0e6, D = 3.0e6;
  auto body = sphereBody(R);
  RenderSettings s;
  s.width = 320;
  s.height = 240;
  s.aux = true;
  Renderer r(ctx(), *body, s);
  r.setTiles(uniformTiles(1));
  Camera cam;
  cam.position = {D, 0, 0};
  cam.forward = {-1, 0, 0};
  cam.up = {0, 0, 1};
  cam.fovYDeg = 60;
  const RenderImage img = r.render(cam);
  const double tanHalf = std::tan(30.0 * std::numbers::pi / 180.0);
  const double rho = std::tan(std::asin(R / D)) / tanHalf * s.height / 2.0;  // pixels
  int rows = 0;
  for (int y = 0; y < s.height; ++y) {
    const double dy = (y + 0.5) - s.height / 2.0;
    if (std::abs(dy) > rho - 2) continue;
    // Direction-space disc: a pixel hits when its ray's angle from the axis is below asin(R/D);
    // in the image plane that is a circle of radius rho (pinhole camera, tangent-plane units).
    const double half = std::sqrt(rho * rho - dy * dy);
    int first = -1, last = -1;
    for (int x = 0; x < s.width; ++x)
      if (isHit(img, x, y)) {
        if (first < 0) first = x;
        last = x;
      }
    ASSERT_GE(first, 0) << "row " << y;
    const double edgeL = s.width / 2.0 - half, edgeR = s.width / 2.0 + half;
    // first hit centre first + 0.5 must be the first centre inside: within half a pixel.
    EXPECT_NEAR(first + 0.5, edgeL, 1.0) << "row " << y;
    EXPECT_NEAR(last + 0.5, edgeR, 1.0) << "row " << y;
    EXPECT_GE(first + 0.5, edgeL - 0.5) << "row " << y;
    EXPECT_LE(last + 0.5, edgeR + 0.5) << "row " << y;
    ++rows;
  }
  EXPECT_GT(rows, 100);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Render, ZeroReliefSphereNormalsAreRadial) {
  // Every hit pixel's normal equals the direction of its hit point (no relief): analytic truth
  // for the whole shading pipeline's input.
  auto body = sphereBody(5.0e5);
  RenderSettings s;
  s.width = 160;
  s.height = 120;
  s.aux = true;
  Renderer r(ctx(), *body, s);
  r.setTiles(uniformTiles(1));
  const Camera cam = cameraFromGeodetic(*body, 20.0, 30.0, 1.0e6, 0.0, -90.0);
  const RenderImage img = r.render(cam);
  int hits = 0;
  double worst = 0;
  const double tanY = std::tan(30.0 * std::numbers::pi / 180.0);
  const glm::dvec3 fw = cam.forward, right = glm::normalize(glm::cross(fw, cam.up)),
                   up = glm::cross(right, fw);
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) {
      const glm::vec4 a = img.aux[std::size_t(y) * s.width + x];
      if (a.w < 0) continue;
      const double nx = ((x + 0.5) / s.width * 2 - 1) * tanY * s.width / s.height;
      const double ny = ((y + 0.5) / s.height * 2 - 1) * tanY;
      const glm::dvec3 d = glm::normalize(fw + nx * right - ny * up);
      const glm::dvec3 w = glm::normalize(cam.position + double(a.w) * d);
      worst = std::max(worst, glm::length(glm::dvec3(a.x, a.y, a.z) - w));
      ++hits;
    }
  EXPECT_GT(hits, 1000);
  EXPECT_LT(worst, 1e-3);  // float normal and float distance: ~1e-4 rad
}

TEST(Render, GpuSamplersMatchTheCpuSamplers) {
  // The shader's samplers.glsl against terrain/src/samplers.cpp on the same tiles. Values are
  // compared relative to the tile's height range (float arithmetic on both sides: 1e-5),
  // derivatives relative to the largest derivative of that method on that tile.
  const Body& b = defaultBody();
  const std::vector<TileKey> keys = {TileKey::make(0, 3, 2, 5), TileKey::make(4, 5, 17, 3)};
  const int stride = b.desc().tiles.N + 2 * b.desc().tiles.pad;
  engine::Image atlas = createImage2DArray(ctx(), stride, stride, 2, VK_FORMAT_R32G32B32A32_SFLOAT,
                                           VK_IMAGE_USAGE_SAMPLED_BIT);
  std::vector<std::shared_ptr<const HermiteTile>> tiles;
  for (std::uint32_t i = 0; i < keys.size(); ++i) {
    tiles.push_back(b.tile(keys[i]));
    uploadImageLayer(ctx(), atlas, i, tiles[i]->texels.data(), tiles[i]->bytes());
  }
  VkSamplerCreateInfo si{VK_STRUCTURE_TYPE_SAMPLER_CREATE_INFO};
  VkSampler sampler;
  ASSERT_EQ(vkCreateSampler(ctx().device(), &si, nullptr, &sampler), VK_SUCCESS);
  std::mt19937_64 rng(1);
  std::uniform_real_distribution<float> u(0, 1);
  const std::uint32_t n = 4096;
  std::vector<glm::vec4> pts(n);
  for (auto& p : pts) p = {float(rng() % 2), u(rng), u(rng), 0};
  pts[0] = {0, 0, 0, 0};
  pts[1] = {1, 1, 1, 0};
  Buffer in = createBuffer(ctx(), n * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  Buffer out = createBuffer(ctx(), n * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  uploadBuffer(ctx(), in, pts.data(), n * 16);
  for (int m = 0; m <= 4; ++m) {
    ComputePipelineDesc d;
    d.spirv = sample_tiles_comp_spv;
    d.words = sizeof(sample_tiles_comp_spv) / 4;
    d.bindings = {VK_DESCRIPTOR_TYPE_COMBINED_IMAGE_SAMPLER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                  VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
    d.pushConstantBytes = 4;
    d.specialization = {std::uint32_t(b.desc().tiles.N), std::uint32_t(b.desc().tiles.pad),
                        std::uint32_t(m)};
    ComputePipeline p(ctx(), d);
    p.bindImage(0, atlas, sampler);
    p.bindBuffer(1, in);
    p.bindBuffer(2, out);
    ctx().submitAndWait([&](VkCommandBuffer cb) { p.dispatch(cb, (n + 63) / 64, 1, 1, &n); });
    std::vector<glm::vec4> res(n);
    downloadBuffer(ctx(), out, res.data(), n * 16);
    double scaleG[2] = {1e-30, 1e-30};
    std::vector<TileSample> cpu(n);
    for (std::uint32_t i = 0; i < n; ++i) {
      const int L = int(pts[i].x);
      cpu[i] = sampleTile(*tiles[L], SampleMethod(m), {pts[i].y, pts[i].z});
      scaleG[L] = std::max({scaleG[L], std::abs(cpu[i].hs), std::abs(cpu[i].ht)});
    }
    double worstV = 0, worstG = 0;
    for (std::uint32_t i = 0; i < n; ++i) {
      const int L = int(pts[i].x);
      const auto& t = *tiles[L];
      const double range = std::max(t.maxHeight - t.minHeight, 1e-3);
      worstV = std::max(worstV, std::abs(t.heightRef + res[i].x - cpu[i].height) / range);
      worstG = std::max(worstG, std::max(std::abs(res[i].y - cpu[i].hs), std::abs(res[i].z - cpu[i].ht)) / scaleG[L]);
    }
    std::printf("%-12s GPU vs CPU: value %.2e of range, gradient %.2e of max\n",
                toString(SampleMethod(m)), worstV, worstG);
    EXPECT_LT(worstV, 1e-5) << toString(SampleMethod(m));
    // Finite-difference gradients divide a float difference by half a texel: 1e-4 for those.
    EXPECT_LT(worstG, m == 4 ? 1e-5 : 1e-4) << toString(SampleMethod(m));
  }
  vkDestroySampler(ctx().device(), sampler, nullptr);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Render, GlslNoiseMatchesTheCppReference) {
  // noise.glsl (double split, float kernel) against noise.cpp (double throughout): float
  // rounding of an O(1) value, 1e-5 absolute; gradients 1e-4 (float, |grad| up to ~6); at lattice
  // coordinates up to 1e9.
  std::mt19937_64 rng(2);
  std::normal_distribution<double> nd;
  const std::uint32_t n = 8192;
  std::vector<glm::dvec4> pts(n);
  for (std::uint32_t i = 0; i < n; ++i) {
    const double k = std::pow(10.0, double(i % 10));  // 1 .. 1e9
    glm::dvec3 w = glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng)));
    pts[i] = glm::dvec4(k * w, double(i % 7));
  }
  Buffer in = createBuffer(ctx(), n * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  Buffer o1 = createBuffer(ctx(), n * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  Buffer o2 = createBuffer(ctx(), n * 16, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  Buffer o3 = createBuffer(ctx(), n * 64, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  uploadBuffer(ctx(), in, pts.data(), n * 32);
  ComputePipelineDesc d;
  d.spirv = noise_eval_comp_spv;
  d.words = sizeof(noise_eval_comp_spv) / 4;
  d.bindings = {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER,
                VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
  d.pushConstantBytes = 4;
  ComputePipeline p(ctx(), d);
  p.bindBuffer(0, in);
  p.bindBuffer(1, o1);
  p.bindBuffer(2, o2);
  p.bindBuffer(3, o3);
  ctx().submitAndWait([&](VkCommandBuffer cb) { p.dispatch(cb, (n + 63) / 64, 1, 1, &n); });
  std::vector<glm::vec4> rp(n), rs(n);
  downloadBuffer(ctx(), o1, rp.data(), n * 16);
  downloadBuffer(ctx(), o2, rs.data(), n * 16);
  double wv = 0, wg = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    const glm::dvec3 q(pts[i]);
    const auto seed = std::uint32_t(pts[i].w);
    const NoiseSample a = perlinGrad(seed, q), b = simplexGrad(seed, q);
    wv = std::max({wv, std::abs(rp[i].x - a.value), std::abs(rs[i].x - b.value)});
    wg = std::max({wg, glm::length(glm::dvec3(rp[i].y, rp[i].z, rp[i].w) - a.grad),
                   glm::length(glm::dvec3(rs[i].y, rs[i].z, rs[i].w) - b.grad)});
  }
  // perlinHess (eroded fBm's GPU reference): value and gradient as perlinGrad; the Hessian
  // (entries up to ~17 per lattice unit squared) to float rounding, 1e-3.
  std::vector<glm::vec4> rh(4 * std::size_t(n));
  downloadBuffer(ctx(), o3, rh.data(), n * 64);
  double hv = 0, hh = 0;
  for (std::uint32_t i = 0; i < n; ++i) {
    const NoiseHessianSample a = perlinHess(std::uint32_t(pts[i].w), glm::dvec3(pts[i]));
    hv = std::max({hv, std::abs(rh[4 * i].x - a.value),
                   glm::length(glm::dvec3(rh[4 * i].y, rh[4 * i].z, rh[4 * i].w) - a.grad)});
    for (int c = 0; c < 3; ++c)
      for (int r = 0; r < 3; ++r) hh = std::max(hh, std::abs(double(rh[4 * i + 1 + c][r]) - a.hess[c][r]));
  }
  std::printf("GLSL vs C++ noise: value %.2e, gradient %.2e; perlinHess value/gradient %.2e, Hessian %.2e\n",
              wv, wg, hv, hh);
  EXPECT_LT(wv, 1e-5);
  EXPECT_LT(wg, 1e-4);
  EXPECT_LT(hv, 1e-4);
  EXPECT_LT(hh, 1e-3);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Render, EveryMethodRendersTheDefaultWorld) {
  // All six methods on one view; images saved into the build tree; each is a world (not blank,
  // not one colour); Hermite is closer to the reference than bilinear (image RMS).
  const Body& b = defaultBody();
  const Camera cam = cameraFromGeodetic(b, 10.0, 20.0, 2.0e5, 30.0, -50.0);
  std::vector<std::vector<std::uint32_t>> images;
  for (int m = 0; m <= 5; ++m) {
    RenderSettings s;
    s.look = Look::Plain;  // compares geometry and normals, not looks
    s.width = 160;
    s.height = 90;
    s.method = RenderMethod(m);
    Renderer r(ctx(), b, s);
    r.setTiles(tilesAroundCamera(b, cam, s.height, 8, 300));
    RenderStats st;
    const RenderImage img = r.render(cam, &st);
    std::size_t distinct = 0;
    std::vector<std::uint32_t> seen;
    for (std::size_t i = 0; i < img.rgba.size(); i += 7) seen.push_back(img.rgba[i]);
    std::sort(seen.begin(), seen.end());
    distinct = std::size_t(std::unique(seen.begin(), seen.end()) - seen.begin());
    EXPECT_GT(distinct, 50u) << toString(RenderMethod(m));
    images.push_back(img.rgba);
    std::printf("%-12s %.2f ms, steps mean %.1f p95 %.0f max %.0f\n", toString(RenderMethod(m)),
                st.gpuMs, st.stepsMean, st.stepsP95, st.stepsMax);
  }
  auto rms = [&](int a, int c) {
    double s = 0;
    for (std::size_t i = 0; i < images[a].size(); ++i)
      for (int k = 0; k < 3; ++k) {
        const double d = double((images[a][i] >> (8 * k)) & 255u) - double((images[c][i] >> (8 * k)) & 255u);
        s += d * d;
      }
    return std::sqrt(s / (3.0 * double(images[a].size())));
  };
  const double hermite = rms(4, 5), bilinear = rms(1, 5);
  std::printf("image RMS against the reference: hermite %.2f, bilinear %.2f\n", hermite, bilinear);
  EXPECT_LT(hermite, bilinear);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Render, BadCamerasGiveDefinedImages) {
  // Inside the terrain, at the centre, and at 1e12 m: a defined image, no non-finite normal.
  const Body& b = defaultBody();
  RenderSettings s;
  s.width = 64;
  s.height = 48;
  s.aux = true;
  Renderer r(ctx(), b, s);
  r.setTiles(uniformTiles(1));
  std::vector<Camera> cams;
  cams.push_back(cameraFromGeodetic(b, 5.0, 5.0, -3000.0, 0.0, 0.0));
  Camera c0;
  c0.position = {0, 0, 0};
  cams.push_back(c0);
  Camera far;
  far.position = {1e12, 0, 0};
  far.forward = {-1, 0, 0};
  far.up = {0, 0, 1};
  far.fovYDeg = 0.01;
  cams.push_back(far);
  for (std::size_t ci = 0; ci < cams.size(); ++ci) {
    const RenderImage img = r.render(cams[ci]);
    for (const auto& a : img.aux)
      ASSERT_TRUE(std::isfinite(a.x) && std::isfinite(a.y) && std::isfinite(a.z) && std::isfinite(a.w))
          << "camera " << ci;
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

#include <OpenImageIO/imageio.h>

TEST(Render, GoldenImageOfTheDefaultWorld) {
  // The default world, Hermite, one fixed camera, against tests/golden/default_hermite.png.
  // Thresholds: lavapipe is deterministic for one build, so on this machine the difference is 0;
  // a different LLVM or CPU may contract float operations differently, which moves silhouette and
  // crater-rim pixels by a shade: mean |diff| <= 1 level of 255 per channel, and at most 0.5 % of
  // pixels differ by more than 24 levels. Set REGOLITH_UPDATE_GOLDEN=1 to rewrite the file.
  const Body& b = defaultBody();
  RenderSettings s;
  s.look = Look::Plain;  // compares geometry and normals, not looks
  s.width = 320;
  s.height = 180;
  Renderer r(ctx(), b, s);
  r.setSun({-0.3, 1.0, 0.5});  // the golden image's sun (the world's own is now a low one)
  const Camera cam = cameraFromGeodetic(b, 10.0, 20.0, 2.0e5, 30.0, -50.0);
  r.setTiles(tilesAroundCamera(b, cam, s.height, 8, 400));
  const RenderImage img = r.render(cam);
  const std::string path = std::string(REGOLITH_SOURCE_DIR) + "/tests/golden/default_hermite.png";
  std::vector<unsigned char> rgb(std::size_t(s.width) * s.height * 3);
  for (std::size_t i = 0; i < img.rgba.size(); ++i)
    for (int c = 0; c < 3; ++c) rgb[3 * i + c] = (img.rgba[i] >> (8 * c)) & 0xffu;
  if (std::getenv("REGOLITH_UPDATE_GOLDEN")) {
    auto out = OIIO::ImageOutput::create(path);
    ASSERT_TRUE(out && out->open(path, OIIO::ImageSpec(s.width, s.height, 3, OIIO::TypeDesc::UINT8)));
    ASSERT_TRUE(out->write_image(OIIO::TypeDesc::UINT8, rgb.data()) && out->close());
  }
  auto in = OIIO::ImageInput::open(path);
  ASSERT_TRUE(in) << "missing golden image " << path;
  ASSERT_EQ(in->spec().width, s.width);
  ASSERT_EQ(in->spec().height, s.height);
  std::vector<unsigned char> gold(rgb.size());
  ASSERT_TRUE(in->read_image(0, 0, 0, 3, OIIO::TypeDesc::UINT8, gold.data()));
  double sum = 0;
  std::size_t big = 0;
  for (std::size_t i = 0; i < rgb.size(); ++i) {
    const int d = std::abs(int(rgb[i]) - int(gold[i]));
    sum += d;
    big += d > 24;
  }
  const double mean = sum / double(rgb.size());
  std::printf("golden: mean |diff| %.3f, %zu channel values differ by more than 24\n", mean, big);
  EXPECT_LE(mean, 1.0);
  EXPECT_LE(double(big), 0.005 * double(rgb.size()));
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Render, GpuFaceProjectionMatchesTheCppInDouble) {
  // The shader's cube_sphere.glsl (faceOf, projectOntoFace, with its own double atan) against
  // terrain's cube_sphere.cpp at random directions, both projections. Tile-local addressing at
  // level 24 needs the face coordinate to ~1e-9; double gives 1e-16, stated as 1e-14.
  std::mt19937_64 rng(5);
  std::normal_distribution<double> nd;
  const std::uint32_t n = 4096;
  std::vector<glm::dvec4> dirs(n);
  for (auto& d : dirs) d = glm::dvec4(glm::normalize(glm::dvec3(nd(rng), nd(rng), nd(rng))), 6.371e6 + nd(rng));
  Buffer in = createBuffer(ctx(), n * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  Buffer out = createBuffer(ctx(), n * 32, VK_BUFFER_USAGE_STORAGE_BUFFER_BIT, true);
  uploadBuffer(ctx(), in, dirs.data(), n * 32);
  for (Projection pr : {Projection::Gnomonic, Projection::EquiAngular}) {
    ComputePipelineDesc d;
    d.spirv = project_face_comp_spv;
    d.words = sizeof(project_face_comp_spv) / 4;
    d.bindings = {VK_DESCRIPTOR_TYPE_STORAGE_BUFFER, VK_DESCRIPTOR_TYPE_STORAGE_BUFFER};
    d.pushConstantBytes = 4;
    d.specialization = {pr == Projection::Gnomonic ? 0u : 1u};
    ComputePipeline p(ctx(), d);
    p.bindBuffer(0, in);
    p.bindBuffer(1, out);
    ctx().submitAndWait([&](VkCommandBuffer cb) { p.dispatch(cb, (n + 63) / 64, 1, 1, &n); });
    std::vector<glm::dvec4> res(n);
    downloadBuffer(ctx(), out, res.data(), n * 32);
    double worst = 0, worstLen = 0;
    for (std::uint32_t i = 0; i < n; ++i) {
      const FaceCoord fc = faceFromDirection(pr, glm::dvec3(dirs[i]));
      ASSERT_EQ(int(res[i].x), fc.face) << i;
      worst = std::max({worst, std::abs(res[i].y - fc.uv.x), std::abs(res[i].z - fc.uv.y)});
      const double len = glm::length(glm::dvec3(dirs[i]) * dirs[i].w);
      worstLen = std::max(worstLen, std::abs(res[i].w - len) / len);
    }
    std::printf("%s projection GPU vs CPU: worst |dUV| %.3g; double length() relative %.3g\n",
                toString(pr), worst, worstLen);
    EXPECT_LT(worst, 1e-14) << toString(pr);
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

// The default march is camera-relative fp32: its SPIR-V declares no 64-bit capability, so it
// runs on devices without shaderFloat64 (the fp64 march and the reference do declare Float64).
TEST(Render, Fp32MarchDeclaresNo64BitCapability) {
  auto capabilities = [](const std::string& path) {
    std::ifstream in(path, std::ios::binary);
    EXPECT_TRUE(in) << path;
    std::vector<std::uint32_t> w;
    for (std::uint32_t x; in.read(reinterpret_cast<char*>(&x), 4);) w.push_back(x);
    std::set<std::uint32_t> caps;
    for (std::size_t i = 5; i < w.size();) {  // after the 5-word header: (count << 16) | opcode
      const std::uint32_t op = w[i] & 0xffffu, n = w[i] >> 16;
      if (n == 0) break;
      if (op == 17 && i + 1 < w.size()) caps.insert(w[i + 1]);  // OpCapability
      i += n;
    }
    return caps;
  };
  constexpr std::uint32_t kFloat64 = 10, kInt64 = 11;
  const auto c32 = capabilities(std::string(REGOLITH_ENGINE_SPV_DIR) + "/raymarch.comp.spv");
  const auto c64 = capabilities(std::string(REGOLITH_ENGINE_SPV_DIR) + "/raymarch64.comp.spv");
  EXPECT_FALSE(c32.empty());
  EXPECT_EQ(c32.count(kFloat64), 0u);
  EXPECT_EQ(c32.count(kInt64), 0u);
  EXPECT_EQ(c64.count(kFloat64), 1u);  // the scan sees capabilities at all
}

// The fp32 and fp64 marches draw the same image: from orbit, mid altitude, low and grazing on the
// default world, and 5 m above the Earth. They differ only where a hit or a level blend lands on
// the other side of a rounding.
TEST(Render, Fp32MarchMatchesTheFp64March) {
  const Body earth(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  struct V {
    const Body* b;
    double lat, lon, alt, heading, pitch;
  };
  const V views[] = {{&defaultBody(), 10, 20, 2e6, 0, -90},  {&defaultBody(), 10, 20, 2e5, 30, -40},
                     {&defaultBody(), 10, 20, 3000, 60, -8}, {&defaultBody(), 10, 20, 600, 90, -2},
                     {&earth, 27.0, -81.0, 5.0, 45, -5},
                     // On a cube edge (faces +X and +Y) and at a cube corner (+X, +Y, +Z), low,
                     // looking across them: the fp32 face choice against the fp64 one.
                     {&defaultBody(), 0.0, 45.0, 50.0, 90, -6},
                     {&defaultBody(), 35.2643897, 45.0, 50.0, 45, -6}};
  for (const V& v : views) {
    const double ground = v.b->surfaceAtLatLon(v.lat, v.lon, Source::direct()).heightMeters;
    const Camera cam = cameraFromGeodetic(*v.b, v.lat, v.lon, std::max(ground, 0.0) + v.alt, v.heading, v.pitch);
    const auto keys = tilesAroundCamera(*v.b, cam, 90, v.b->desc().maxLevel, 300);
    RenderImage img[2];
    for (int p = 0; p < 2; ++p) {
      RenderSettings s;
      s.look = Look::Plain;  // compares geometry and normals, not looks
      s.width = 160;
      s.height = 90;
      s.precision = p == 0 ? MarchPrecision::Float32 : MarchPrecision::Float64;
      Renderer r(ctx(), *v.b, s);
      r.setTiles(keys);
      img[p] = r.render(cam);
    }
    double sum = 0;
    std::size_t off = 0;
    for (std::size_t i = 0; i < img[0].rgba.size(); ++i) {
      int worst = 0;
      for (int k = 0; k < 3; ++k) {
        const int d = std::abs(int((img[0].rgba[i] >> (8 * k)) & 255u) - int((img[1].rgba[i] >> (8 * k)) & 255u));
        sum += d;
        worst = std::max(worst, d);
      }
      off += worst > 8;
    }
    const double mean = sum / (3.0 * double(img[0].rgba.size()));
    const double frac = double(off) / double(img[0].rgba.size());
    std::printf("alt %.0f pitch %.0f: mean |diff| %.4f levels, %.3f %% of pixels off by > 8\n", v.alt, v.pitch,
                mean, 100 * frac);
    // 0.1 levels mean and 0.5 % of pixels: a 1-degree heading error gives a mean near 1.
    EXPECT_LT(mean, 0.1) << v.alt;
    EXPECT_LT(frac, 0.005) << v.alt;
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

// The step bound along the ray (the gap closes at most at m - w.d) against the plain Lipschitz
// bound on grazing views: the same pixels hit, in fewer steps, and none tunnels. Both marches stop
// at the first sample with a gap below a quarter pixel footprint, so at grazing incidence they
// can stop at different points of a near miss; where the along-ray hit is farther, the CPU walks
// the ray between the two hits on the same tiles (Hermite, steps of at most gap / Lambda) and no
// point may lie deeper than that tolerance below the surface. Pixels where the plain march ran
// out of steps are left out (it draws the surface under its last point there).
TEST(Render, AlongRayBoundFindsWhatTheLipschitzBoundFinds) {
  const Body earth(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  struct V {
    const Body* b;
    double lat, lon, above, heading, pitch;
  };
  const V views[] = {{&earth, 27.0, -81.0, 5.0, 45, -5}, {&earth, 27.0, -81.0, 10.0, 45, -1},
                     {&defaultBody(), 10, 20, 3000, 60, -8}, {&defaultBody(), 10, 20, 200, 90, -2}};
  for (const V& v : views) {
    const Body& b = *v.b;
    const double ground = b.surfaceAtLatLon(v.lat, v.lon, Source::direct()).heightMeters;
    const Camera cam = cameraFromGeodetic(b, v.lat, v.lon, ground + v.above, v.heading, v.pitch);
    const auto keys = tilesAroundCamera(b, cam, 90, b.desc().maxLevel, 300);
    std::set<std::uint64_t> keySet;
    int maxL = 0;
    for (const auto& k : keys) {
      keySet.insert(k.pack());
      maxL = std::max(maxL, k.level);
    }
    RenderImage img[2];
    RenderStats st[2];
    RenderSettings s;
    s.look = Look::Plain;  // compares geometry and normals, not looks
    double lambda = 1;
    for (int k = 0; k < 2; ++k) {
      s.width = 160;
      s.height = 90;
      s.aux = true;
      s.boundAlongRay = k == 0;
      Renderer r(ctx(), b, s);
      r.setTiles(keys);
      img[k] = r.render(cam, &st[k]);
      lambda = st[k].lambda;
    }
    const double R = b.referenceRadius();
    const Projection pr = b.desc().tiles.projection;
    auto gapAt = [&](const glm::dvec3& X) {  // the same tiles, Hermite, on the CPU
      const glm::dvec3 w = glm::normalize(X);
      for (int L = maxL; L >= 0; --L) {
        const TileKey k = tileContaining(pr, w, L);
        if (!keySet.count(k.pack())) continue;
        const auto tile = b.tile(k);
        const SurfaceSample ss = sampleSurface(*tile, SampleMethod::Hermite,
                                               k.tileCoord(projectOntoFace(pr, k.face, w)), R);
        return glm::length(X) - (R + ss.height);
      }
      return 1e30;
    };
    const double pixelAngle = 2 * std::tan(0.5 * cam.fovYDeg * std::numbers::pi / 180) / s.height;
    std::size_t compared = 0, differ = 0, walked = 0, tunnelled = 0;
    for (int y = 0; y < s.height; ++y)
      for (int x = 0; x < s.width; ++x) {
        const std::size_t i = std::size_t(y) * s.width + x;
        if (img[1].steps[i] >= std::uint32_t(s.maxSteps)) continue;
        ++compared;
        const double ta = img[0].aux[i].w, tp = img[1].aux[i].w;
        if ((ta > 0) != (tp > 0)) {
          ++differ;
          continue;
        }
        if (ta <= 0 || ta <= tp) continue;
        ++walked;
        const glm::dvec3 d = pixelRay(cam, s.width, s.height, x, y);
        for (double t = tp; t < ta;) {
          const double tol = std::max(0.25 * t * pixelAngle, 1e-3);
          const double g = gapAt(cam.position + t * d);
          if (g < -2 * tol) {
            ++tunnelled;
            break;
          }
          t += std::max(g, tol) / lambda;
        }
      }
    std::printf("%.0f m above, pitch %.0f: steps mean %.1f / p95 %.0f (along the ray) against %.1f / %.0f; "
                "%zu of %zu pixels hit or miss differently; %zu farther hits walked, %zu tunnelled\n",
                v.above, v.pitch, st[0].stepsMean, st[0].stepsP95, st[1].stepsMean, st[1].stepsP95, differ,
                compared, walked, tunnelled);
    // A pixel whose ray is tangent to within a rounding may go either way: at most 0.2 %.
    EXPECT_LE(double(differ), 0.002 * double(compared)) << v.above;
    EXPECT_EQ(tunnelled, 0u) << v.above;
    EXPECT_LE(st[0].stepsMean, st[1].stepsMean) << v.above;
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

// Renderers whose pipelines are equal share the compiled pipeline (Context keeps no cache of its
// own beyond the live ones): the tiles' N is a uniform, not a specialization constant, so a
// renderer of another N compiles nothing. A renderer that shares renders what it renders alone,
// in a context of its own, bit for bit.
TEST(Render, RenderersOfAnotherNShareThePipelineAndRenderAsAlone) {
  WorldDesc d17 = loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/default.toml");
  WorldDesc d33 = d17;
  d17.tiles.N = 17;
  d33.tiles.N = 33;
  const Body b17(d17), b33(d33);
  RenderSettings s;
  s.look = Look::Plain;
  s.width = 96;
  s.height = 54;
  const Camera cam = cameraFromGeodetic(b33, 10.0, 20.0, 2.0e5, 30.0, -50.0);
  Context shared;
  RenderImage a;
  {
    Renderer r17(shared, b17, s);
    const std::size_t compiled = shared.pipelinesCompiled(), reused = shared.pipelinesShared();
    EXPECT_GT(compiled, 0u);
    Renderer r33(shared, b33, s);
    EXPECT_EQ(shared.pipelinesCompiled(), compiled) << "the second renderer compiled nothing";
    EXPECT_GT(shared.pipelinesShared(), reused);
    r33.setTiles(tilesAroundCamera(b33, cam, s.height, 6, 200));
    a = r33.render(cam);
  }
  Context alone;
  Renderer r(alone, b33, s);
  r.setTiles(tilesAroundCamera(b33, cam, s.height, 6, 200));
  const RenderImage b = r.render(cam);
  EXPECT_EQ(a.rgba, b.rgba);
  EXPECT_EQ(shared.messageCount(), 0u);
  EXPECT_EQ(alone.messageCount(), 0u);
}
