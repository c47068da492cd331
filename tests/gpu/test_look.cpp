// The full look on the GPU: the atmosphere's LUTs against the CPU twin, the sky's colours in a
// render, terrain shadows against a peak of closed-form shape, and the limb from orbit.
#include <algorithm>
#include <cmath>
#include <cstdio>
#include <numbers>
#include <string>

#include <gtest/gtest.h>

#include <glm/geometric.hpp>

#include "gpu_test_context.hpp"
#include "look_gpu.hpp"
#include "regolith/engine/atmosphere.hpp"
#include "regolith/engine/display.hpp"
#include "regolith/engine/renderer.hpp"
#include "regolith/terrain/world.hpp"

using namespace regolith;
using namespace regolith::engine;
using namespace regolith::terrain;

namespace {

constexpr double kPi = std::numbers::pi;

std::unique_ptr<Body> bodyOf(const std::string& toml) { return std::make_unique<Body>(parseWorld(toml)); }

glm::dvec3 rgbAt(const RenderImage& img, int x, int y) {
  const std::uint32_t p = img.rgba[std::size_t(y) * img.width + x];
  return {double(p & 255u), double((p >> 8) & 255u), double((p >> 16) & 255u)};
}

// The mean colour of row y's pixels (8-bit sRGB values).
glm::dvec3 rowMean(const RenderImage& img, int y) {
  glm::dvec3 s(0);
  for (int x = 0; x < img.width; ++x) s += rgbAt(img, x, y);
  return s / double(img.width);
}

}  // namespace

TEST(Look, GpuLutsEqualTheCpuTwin) {
  // Every texel written (alpha 1, or the transmittance LUT's depth), none non-finite, and each within 2e-3 relative (or 1e-3 of the
  // table's largest value) of the CPU build: the same code, so what is left is float rounding
  // and the device's exp/sqrt, whose errors the integrals accumulate over up to 256 steps. The
  // diffuse field's higher SH coefficients are differences of large terms and often near 0, so
  // each is held relative to the field's mean there (its l = 0 coefficient in layer 0): the error
  // in the light it reconstructs.
  for (const char* preset : {"earth", "mars"}) {
    const double R = std::string(preset) == "earth" ? 6378137.0 : 3396190.0;
    const auto body = bodyOf("[shape]\ntype = \"sphere\"\nradius = " + std::to_string(R) +
                             "\n[atmosphere]\npreset = \"" + preset + "\"\n");
    LookResources gpu(ctx(), body->desc(), R, true);
    const Atmosphere cpu(*body->desc().look.atmosphere, R);
    const std::vector<glm::vec4>* tables[3] = {&cpu.transmittanceTable(), &cpu.multiScatteringTable(),
                                               &cpu.irradianceTable()};
    for (int k = 0; k < 3; ++k) {
      const std::vector<float> g = gpu.download(k);
      const std::vector<glm::vec4>& c = *tables[k];
      ASSERT_EQ(g.size(), 4 * c.size()) << preset << " LUT " << k;
      double top = 0;
      for (const auto& v : c) top = std::max({top, double(v.x), double(v.y), double(v.z)});
      double worst = 0;
      std::size_t unwritten = 0, bad = 0;
      const int side = atmosphereLutSizes().multiScattering;
      const std::size_t layer = k == 1 ? std::size_t(side) * std::size_t(side) : c.size();
      // The transmittance LUT's alpha is the Mie density's integral along the texel's path (the
      // delta-M scaled sun), held like the colour, relative to its own largest value; an unwritten
      // texel would read 0 there against a positive depth.
      double topDepth = 0;
      if (k == 0)
        for (const auto& v : c) topDepth = std::max(topDepth, double(v.w));
      for (std::size_t i = 0; i < c.size(); ++i) {
        if (k != 0) unwritten += g[4 * i + 3] != 1.0f;
        for (int ch = 0; ch < (k == 0 ? 4 : 3); ++ch) {
          const double a = g[4 * i + std::size_t(ch)], b = c[i][ch];
          if (!std::isfinite(a)) {
            ++bad;
            continue;
          }
          const double scale = std::abs(double(c[i % layer][ch]));
          const double e = std::abs(a - b) / std::max(scale, 1e-3 * (ch == 3 ? topDepth : top));
          worst = std::max(worst, e);
        }
      }
      std::printf("%s LUT %d: %zu texels, largest difference from the CPU twin %.2e (relative)\n", preset, k,
                  c.size(), worst);
      EXPECT_EQ(unwritten, 0u) << preset << " LUT " << k;
      EXPECT_EQ(bad, 0u) << preset << " LUT " << k;
      EXPECT_LT(worst, 2e-3) << preset << " LUT " << k;
    }
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, RenderedSkyIsBlueAtTheZenithAndRedAtSunset) {
  // A bare Earth-sized sphere with the Earth's air, seen from 2 m: rows from 10 degrees below
  // the horizon (the top of the image at 50 degrees up).
  const double R = 6378137.0;
  const auto body = bodyOf("[shape]\ntype = \"sphere\"\nradius = 6378137.0\n[atmosphere]\npreset = \"earth\"\n"
                           "[tiles]\nN = 17\n");
  RenderSettings s;
  s.width = 96;
  s.height = 96;
  s.shadows = false;
  Renderer r(ctx(), *body, s);
  const Camera cam = cameraFromGeodetic(*body, 0.0, 0.0, 2.0, 0.0, 20.0, 60.0);
  r.setTiles(uniformTiles(0));
  auto blueOverRed = [](const glm::dvec3& c) { return c.z / std::max(c.x, 1.0); };
  r.setSun(directionFromLocal(0, 0, 180.0, 60.0));  // noon, behind the camera
  const RenderImage noon = r.render(cam);
  // The horizon is at pitch 0: row (0.5 - tan(20 deg) / (2 tan(30 deg))) * H from the top... the
  // rows just above it and the top row.
  const int horizonRow = int(std::lround((0.5 + std::tan(20 * kPi / 180) / (2 * std::tan(30 * kPi / 180))) * s.height)) - 3;
  const glm::dvec3 zenithish = rowMean(noon, 0), horizonNoon = rowMean(noon, horizonRow);
  r.setSun(directionFromLocal(0, 0, 0.0, 1.0));  // sunset ahead of the camera
  const RenderImage sunset = r.render(cam);
  const glm::dvec3 horizonSunset = rowMean(sunset, horizonRow);
  std::printf("blue/red: top row at noon %.2f, horizon at noon %.2f, horizon at sunset %.2f (row %d)\n",
              blueOverRed(zenithish), blueOverRed(horizonNoon), blueOverRed(horizonSunset), horizonRow);
  EXPECT_GT(blueOverRed(zenithish), blueOverRed(horizonNoon));
  EXPECT_LT(blueOverRed(horizonSunset), blueOverRed(horizonNoon));
  EXPECT_LT(blueOverRed(horizonSunset), 1.0);
  // Above the atmosphere looking away from the planet: black, but for the dither (one level).
  const Camera space = cameraFromGeodetic(*body, 0.0, 0.0, 5.0e5, 0.0, 90.0, 30.0);
  const RenderImage black = r.render(space);
  double brightest = 0;
  for (int y = 0; y < s.height; ++y)
    for (int x = 0; x < s.width; ++x) brightest = std::max(brightest, glm::length(rgbAt(black, x, y)));
  EXPECT_LE(brightest, std::sqrt(3.0) * 1.0) << "the sky above the atmosphere is black";
  // From 1e10 m the planet is a few pixels; the image is defined and the validation layer clean.
  const Camera far = cameraFromGeodetic(*body, 0.0, 0.0, 1.0e10, 0.0, -90.0, 0.1);
  r.render(far);
  (void)R;
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, PeakShadowHasItsAnalyticLength) {
  // A peak H = 400 m, base radius 1 km on a 10,000 km sphere, the sun 10 degrees above the
  // eastern horizon: the shadow falls west, its tip where the sun's grazing ray leaves the
  // peak. The analytic tip comes from the closed form of the height (Source::direct), by
  // bisection on the ground distance with a 0.5 m march towards the sun; the rendered tip is
  // the farthest dark pixel west of the summit on the summit's image row.
  const double R = 1.0e7, H = 400.0, rho = 1000.0, el = 10.0;
  const auto body = bodyOf("[shape]\ntype = \"sphere\"\nradius = 1.0e7\n[[layers]]\ntype = \"peak\"\nheight = 400.0\n"
                           "radius = 1000.0\n[tiles]\nN = 65\nmax_level = 16\n");
  const Body& b = *body;
  const glm::dvec3 sun = directionFromLocal(0, 0, 90.0, el);
  const glm::dvec3 west = -b.enuFrame(0, 0)[0], up(1, 0, 0);
  auto groundPoint = [&](double d) {
    const glm::dvec3 dir = std::cos(d / R) * up + std::sin(d / R) * west;
    return b.surfaceAt(dir, Source::direct()).position;
  };
  auto shadowed = [&](double d) {
    const glm::dvec3 p = groundPoint(d) + 0.01 * up;
    for (double s = 0.5; s < 4000.0; s += 0.5) {
      const glm::dvec3 q = p + s * sun;
      const glm::dvec3 dir = glm::normalize(q);
      if (glm::length(q) < b.surfaceAt(dir, Source::direct()).radiusMeters) return true;
    }
    return false;
  };
  double lo = rho, hi = 4000.0;  // shadowed at lo (the peak's base), lit at hi
  ASSERT_TRUE(shadowed(lo + 1.0));
  ASSERT_FALSE(shadowed(hi));
  for (int i = 0; i < 30; ++i) (shadowed(0.5 * (lo + hi)) ? lo : hi) = 0.5 * (lo + hi);
  const double analytic = 0.5 * (lo + hi);
  const double flat = [&] {  // the flat-ground closed form, max_r h(r) / tan(el) + r, for the log
    double best = 0;
    for (double q = 0; q <= 1; q += 1e-5) best = std::max(best, H * std::pow(1 - q * q, 4) / std::tan(el * kPi / 180) + q * rho);
    return best;
  }();

  RenderSettings s;
  s.width = 480;
  s.height = 270;
  s.aux = true;
  Renderer r(ctx(), b, s);
  r.setSun(sun);
  const Camera cam = cameraFromGeodetic(b, 0.0, 0.0, 2900.0, 0.0, -90.0);
  const auto keys = tilesAroundCamera(b, cam, s.height, 14, 2000);
  int deepest = 0;
  for (const auto& k : keys) deepest = std::max(deepest, k.level);
  r.setTiles(keys);
  const RenderImage img = r.render(cam);
  const double texel = R * (kPi / 2) / double(1 << deepest) / 64.0;
  const double pixel = 2900.0 * 2 * std::tan(30 * kPi / 180) / s.height;
  // The summit's row: the row of the pixel nearest the summit (the image centre).
  const int row = s.height / 2;
  const double lit = glm::length(rgbAt(img, s.width - 5, row));
  double tip = 0;
  for (int x = s.width / 2; x >= 0; --x) {
    const glm::vec4 a = img.aux[std::size_t(row) * s.width + x];
    if (a.w < 0) continue;
    if (glm::length(rgbAt(img, x, row)) < 0.3 * lit) {
      const glm::dvec3 hitDir = glm::normalize(cam.position + double(a.w) * pixelRay(cam, s.width, s.height, x, row));
      tip = std::max(tip, R * std::acos(std::clamp(glm::dot(hitDir, up), -1.0, 1.0)));
    }
  }
  // East of the summit nothing is dark but the peak's own far slope, within the base.
  double eastDark = 0;
  for (int x = s.width / 2; x < s.width; ++x) {
    const glm::vec4 a = img.aux[std::size_t(row) * s.width + x];
    if (a.w >= 0 && glm::length(rgbAt(img, x, row)) < 0.3 * lit) {
      const glm::dvec3 hitDir = glm::normalize(cam.position + double(a.w) * pixelRay(cam, s.width, s.height, x, row));
      eastDark = std::max(eastDark, R * std::acos(std::clamp(glm::dot(hitDir, up), -1.0, 1.0)));
    }
  }
  std::printf("peak shadow: rendered tip %.1f m west of the summit, analytic %.1f m (flat ground %.1f m); "
              "texel %.1f m (level %d), pixel %.1f m; darkest east of the summit at %.1f m\n",
              tip, analytic, flat, texel, deepest, pixel, eastDark);
  // Within one texel of the finest tiles (which here are coarser than a pixel).
  ASSERT_GE(texel, pixel);
  EXPECT_NEAR(tip, analytic, texel);
  EXPECT_LT(eastDark, rho);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, RadianceIsTheImageBeforeTheDisplayTransform) {
  // RenderSettings::radiance (worldgen render --exr): finite, non-negative, and the displayed
  // image is its display transform (displayEncode, the same code on the CPU) within the dither's
  // one level plus one of rounding, on the Earth at a low sun.
  const Body b(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  RenderSettings s;
  s.width = 160;
  s.height = 90;
  s.radiance = true;
  Renderer r(ctx(), b, s);
  const auto& c0 = b.desc().camera;
  const Camera cam = cameraFromGeodetic(b, c0.latDeg, c0.lonDeg, c0.altitudeMeters, c0.headingDeg, c0.pitchDeg);
  r.setTiles(tilesAroundCamera(b, cam, s.height, 10, 300));
  const RenderImage img = r.render(cam);
  ASSERT_EQ(img.radiance.size(), img.rgba.size());
  int worst = 0;
  for (std::size_t i = 0; i < img.rgba.size(); ++i) {
    const glm::vec3 e = displayEncode(glm::vec3(img.radiance[i]));
    for (int c = 0; c < 3; ++c) {
      ASSERT_TRUE(std::isfinite(img.radiance[i][c]) && img.radiance[i][c] >= 0.0f) << i;
      worst = std::max(worst, std::abs(int((img.rgba[i] >> (8 * c)) & 255u) - int(std::lround(e[c] * 255.0f))));
    }
  }
  std::printf("radiance: the displayed image is displayEncode(radiance) within %d levels\n", worst);
  EXPECT_LE(worst, 2);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, SkyAboveTheLimbDimsOutwards) {
  // The Earth from 2,000 km at a low sun: above the limb the sky's light comes from ever thinner
  // air, so in every image column the sky pixels get no brighter going up from the limb. The view
  // volume's columns (8 x 8 pixels) cannot follow the exponential rise of a grazing ray's light:
  // before grazing rays integrated themselves, 171 sky pixels at 640 x 360 were brighter than the
  // one below them, up to 290x (bright slivers along the limb).
  const Body b(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  const Camera cam = cameraFromGeodetic(b, 37.0, 25.5, 2.0e6, 300.0, -50.0);
  RenderSettings s;
  s.width = 320;
  s.height = 180;
  s.radiance = true;
  s.aux = true;
  Renderer r(ctx(), b, s);
  r.setSun(directionFromLocal(37.0, 25.5, 250.0, 10.0));
  r.setTiles(tilesAroundCamera(b, cam, s.height, 6, 300));
  const RenderImage img = r.render(cam);
  ASSERT_EQ(img.aux.size(), img.radiance.size());
  auto lum = [&](int x, int y) {
    const glm::vec4 v = img.radiance[std::size_t(y) * s.width + x];
    return double(v.x + v.y + v.z);
  };
  auto sky = [&](int x, int y) { return img.aux[std::size_t(y) * s.width + x].w < 0.0f; };
  // Brighter by more than 20 % and 1e-4 (far below one display level at this exposure).
  int brighter = 0, columns = 0;
  double worst = 1.0;
  for (int x = 0; x < s.width; ++x) {
    int y0 = 0;
    while (y0 < s.height && sky(x, y0)) ++y0;
    if (y0 == s.height || y0 == 0) continue;  // no limb in this column
    ++columns;
    for (int y = y0 - 1; y > 0 && sky(x, y - 1); --y)
      if (lum(x, y - 1) > 1.2 * lum(x, y) + 1e-4) {
        ++brighter;
        worst = std::max(worst, lum(x, y - 1) / std::max(lum(x, y), 1e-9));
      }
  }
  std::printf("limb: %d columns; %d sky pixels brighter than the one below them (worst %.2fx)\n", columns, brighter,
              worst);
  EXPECT_GT(columns, 100);
  EXPECT_EQ(brighter, 0);
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, AccumulationConvergesWhileTheCameraRests) {
  // RenderSettings::accumulate: the first frame of a resting camera is the plain render bit for
  // bit; then each frame's samples move within the pixel (R2) and the image is their running mean,
  // which converges towards a supersampled image: here 4 x 4 samples per pixel (a render at 4x the
  // size, averaged in display space). Moving the camera, or the sun, starts afresh. The
  // convergence is measured in the plain look: the full look's material noise and view volume
  // follow the pixel's size, so a render at 4x the size is another image there (on the edges the
  // same comparison gave 8.2 levels at 1 frame and 6.0 after 32). The full look is checked for
  // its fresh frames and its reset.
  const Body b(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  const Camera cam = cameraFromGeodetic(b, 37.0, 25.5, 2.0e6, 300.0, -50.0);
  const auto keys = tilesAroundCamera(b, cam, 360, 6, 300);
  auto make = [&](int w, int h, bool acc) {
    RenderSettings s;
    s.width = w;
    s.height = h;
    s.accumulate = acc;
    s.look = Look::Plain;
    auto r = std::make_unique<Renderer>(ctx(), b, s);
    r->setTiles(keys);
    return r;
  };
  const int W = 160, H = 90, S = 4;
  auto plain = make(W, H, false), acc = make(W, H, true), big = make(W * S, H * S, false);
  const RenderImage ref4 = big->render(cam);
  auto chan = [](const RenderImage& img, std::size_t i, int c) { return double((img.rgba[i] >> (8 * c)) & 255u); };
  // The 4 x 4 supersampled colour of pixel (x, y), channel c.
  auto reference = [&](int x, int y, int c) {
    double m = 0;
    for (int j = 0; j < S; ++j)
      for (int i = 0; i < S; ++i) m += chan(ref4, std::size_t(y * S + j) * (W * S) + (x * S + i), c);
    return m / (S * S);
  };
  // Mean absolute difference from it (8-bit levels, all channels) over the pixels where one
  // sample is more than 4 levels off in some channel: the edges, where one sample aliases (away
  // from them both images differ from the reference by the dither's level or so).
  std::vector<char> edge;
  auto error = [&](const RenderImage& img) {
    double sum = 0;
    std::size_t n = 0;
    for (int y = 0; y < H; ++y)
      for (int x = 0; x < W; ++x) {
        if (!edge[std::size_t(y) * W + x]) continue;
        ++n;
        for (int c = 0; c < 3; ++c) sum += std::abs(chan(img, std::size_t(y) * W + x, c) - reference(x, y, c));
      }
    return sum / (3.0 * double(std::max<std::size_t>(n, 1)));
  };
  const RenderImage one = plain->render(cam);
  edge.assign(std::size_t(W) * H, 0);
  std::size_t edges = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x)
      for (int c = 0; c < 3; ++c)
        if (std::abs(chan(one, std::size_t(y) * W + x, c) - reference(x, y, c)) > 4.0) {
          edge[std::size_t(y) * W + x] = 1;
          ++edges;
          break;
        }
  RenderStats st;
  const RenderImage first = acc->render(cam, &st);
  EXPECT_EQ(st.accumulated, 1);
  EXPECT_EQ(first.rgba, one.rgba);  // a fresh image is the plain render
  RenderImage last;
  for (int k = 1; k < 32; ++k) last = acc->render(cam, &st);
  EXPECT_EQ(st.accumulated, 32);
  const double e1 = error(one), e32 = error(last);
  std::printf("accumulation: on the %zu of %d pixels where one sample is over 4 levels off, the mean |difference| "
              "from a 4 x 4 supersampled image is %.2f levels at 1 frame, %.2f after 32\n", edges, W * H, e1, e32);
  EXPECT_GT(edges, 20u);
  EXPECT_LT(e32, 0.5 * e1);
  // A moved camera: a fresh image again.
  Camera moved = cam;
  moved.position *= 1.0 + 1e-6;
  const RenderImage again = acc->render(moved, &st);
  EXPECT_EQ(st.accumulated, 1);
  EXPECT_EQ(again.rgba, plain->render(moved).rgba);
  // So does a new sun.
  acc->setSun(directionFromLocal(37.0, 25.5, 200.0, 30.0));
  (void)acc->render(moved, &st);
  EXPECT_EQ(st.accumulated, 1);
  // The full look (atmosphere, shadows, materials, supersampling off).
  {
    RenderSettings s;
    s.width = W;
    s.height = H;
    Renderer fullPlain(ctx(), b, s);
    s.accumulate = true;
    Renderer fullAcc(ctx(), b, s);
    fullPlain.setTiles(keys);
    fullAcc.setTiles(keys);
    EXPECT_EQ(fullAcc.render(cam, &st).rgba, fullPlain.render(cam).rgba);
    EXPECT_EQ(st.accumulated, 1);
    RenderImage later;
    for (int k = 1; k < 8; ++k) later = fullAcc.render(cam, &st);
    EXPECT_EQ(st.accumulated, 8);
    EXPECT_NE(later.rgba, fullPlain.render(cam).rgba);  // the mean moved off the one sample
    EXPECT_EQ(fullAcc.render(moved, &st).rgba, fullPlain.render(moved).rgba);
    EXPECT_EQ(st.accumulated, 1);
  }
  EXPECT_EQ(ctx().messageCount(), 0u);
}

TEST(Look, SupersamplingChangesOnlyEdgePixels) {
  // RenderSettings::antialias: pixels whose display colour is within the edge contrast (0.15 of
  // full scale, 38 levels, plus the dither's level) of all four neighbours are left as the march
  // drew them, bit for bit; edge pixels (a coast and the limb from orbit) are resolved from five
  // rays, so some change.
  const Body b(loadWorld(std::string(REGOLITH_SOURCE_DIR) + "/worlds/earth.toml"));
  const Camera cam = cameraFromGeodetic(b, 37.0, 25.5, 2.0e6, 300.0, -50.0);
  const auto keys = tilesAroundCamera(b, cam, 90, 6, 200);
  RenderImage img[2];
  for (int k = 0; k < 2; ++k) {
    RenderSettings s;
    s.width = 160;
    s.height = 90;
    s.antialias = k == 1;
    Renderer r(ctx(), b, s);
    r.setTiles(keys);
    img[k] = r.render(cam);
  }
  const int W = 160, H = 90;
  auto chan = [&](int k, int x, int y, int c) { return int((img[k].rgba[std::size_t(y) * W + x] >> (8 * c)) & 255u); };
  std::size_t changed = 0, calmChanged = 0, calm = 0;
  for (int y = 0; y < H; ++y)
    for (int x = 0; x < W; ++x) {
      int contrast = 0;
      for (auto [dx, dy] : {std::pair{1, 0}, {-1, 0}, {0, 1}, {0, -1}}) {
        const int qx = std::clamp(x + dx, 0, W - 1), qy = std::clamp(y + dy, 0, H - 1);
        for (int c = 0; c < 3; ++c) contrast = std::max(contrast, std::abs(chan(0, x, y, c) - chan(0, qx, qy, c)));
      }
      const bool diff = img[0].rgba[std::size_t(y) * W + x] != img[1].rgba[std::size_t(y) * W + x];
      changed += diff;
      if (contrast <= 36) {  // 0.15 * 255 less the dither's two levels between two pixels
        ++calm;
        calmChanged += diff;
      }
    }
  std::printf("supersampling: %zu of %d pixels changed; %zu of %zu calm pixels changed\n", changed, W * H,
              calmChanged, calm);
  EXPECT_GT(changed, 20u);
  EXPECT_EQ(calmChanged, 0u);
  EXPECT_EQ(ctx().messageCount(), 0u);
}
