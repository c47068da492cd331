// The atmosphere model (engine/src/atmosphere.cpp, the CPU twin of shaders/atmosphere.h) against
// an independent brute-force integral in double, and the physical checks any sky must pass.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <numbers>
#include <random>

#include <glm/geometric.hpp>

#include "regolith/engine/atmosphere.hpp"

using regolith::engine::Atmosphere;
using regolith::terrain::AtmosphereDesc;
using regolith::terrain::atmospherePreset;

namespace {

constexpr double kPi = std::numbers::pi;
constexpr double kEarthRadius = 6378137.0;
const regolith::engine::AtmosphereLutSizes kSizes = regolith::engine::atmosphereLutSizes();

// The medium in double, written from the model's definition (docs/atmosphere.md), not from the
// shader's code.
struct Brute {
  AtmosphereDesc d;
  double Rb, Rt;
  Brute(const AtmosphereDesc& a, double R) : d(a), Rb(R), Rt(R + a.thicknessMeters) {}
  glm::dvec3 extinction(double h) const {
    h = std::max(h, 0.0);
    const double oz = d.ozoneHalfWidthMeters > 0
                          ? std::max(0.0, 1.0 - std::abs(h - d.ozoneCentreMeters) / d.ozoneHalfWidthMeters)
                          : 0.0;
    return d.rayleighScattering * std::exp(-h / d.rayleighScaleHeight) +
           (d.mieScattering + d.mieAbsorption) * std::exp(-h / d.mieScaleHeight) + d.ozoneAbsorption * oz;
  }
  // Distance along (x, v) to the sphere of radius R from inside (far root), or -1.
  static double exitDistance(const glm::dvec3& x, const glm::dvec3& v, double R) {
    const double b = glm::dot(x, v), c = glm::dot(x, x) - R * R;
    const double disc = b * b - c;
    if (disc < 0) return -1;
    return -b + std::sqrt(disc);
  }
  bool hitsGround(const glm::dvec3& x, const glm::dvec3& v) const {
    const double b = glm::dot(x, v), c = glm::dot(x, x) - Rb * Rb;
    return b < 0 && b * b - c >= 0;
  }
  // Transmittance along x + t v for t in [0, L], midpoint rule with n steps.
  glm::dvec3 transmittance(const glm::dvec3& x, const glm::dvec3& v, double L, int n) const {
    glm::dvec3 tau(0);
    const double dt = L / n;
    for (int i = 0; i < n; ++i) tau += extinction(glm::length(x + v * ((i + 0.5) * dt)) - Rb) * dt;
    return glm::exp(-tau);
  }
  glm::dvec3 transmittanceToTop(const glm::dvec3& x, const glm::dvec3& v, int n) const {
    if (hitsGround(x, v)) return glm::dvec3(0);
    return transmittance(x, v, exitDistance(x, v, Rt), n);
  }
  // Single scattering per unit sun illuminance along x + t v, t in [0, L].
  glm::dvec3 single(const glm::dvec3& x, const glm::dvec3& v, double L, const glm::dvec3& s, int n, int nSun) const {
    const double nu = glm::dot(v, s);
    const double pR = 3.0 / (16.0 * kPi) * (1 + nu * nu);
    const double g = d.mieG;
    const double pM = 3.0 / (8.0 * kPi) * (1 - g * g) / (2 + g * g) * (1 + nu * nu) /
                      std::pow(1 + g * g - 2 * g * nu, 1.5);
    glm::dvec3 tau(0), Ls(0);
    const double dt = L / n;
    for (int i = 0; i < n; ++i) {
      const glm::dvec3 p = x + v * ((i + 0.5) * dt);
      const double h = std::max(glm::length(p) - Rb, 0.0);
      const glm::dvec3 ext = extinction(h);
      const glm::dvec3 Tview = glm::exp(-(tau + 0.5 * ext * dt));
      const glm::dvec3 sc = d.rayleighScattering * std::exp(-h / d.rayleighScaleHeight) * pR +
                            d.mieScattering * std::exp(-h / d.mieScaleHeight) * pM;
      Ls += Tview * sc * transmittanceToTop(p, s, nSun) * dt;
      tau += ext * dt;
    }
    return Ls;
  }
};

glm::dvec3 dirFrom(double elevationDeg, double azimuthDeg) {
  const double e = elevationDeg * kPi / 180, a = azimuthDeg * kPi / 180;
  return {std::cos(e) * std::cos(a), std::cos(e) * std::sin(a), std::sin(e)};
}

double relErr(const glm::dvec3& a, const glm::dvec3& b) {
  double e = 0;
  for (int k = 0; k < 3; ++k) e = std::max(e, std::abs(a[k] - b[k]) / std::max(std::abs(b[k]), 1e-30));
  return e;
}

// The view/sun pairs: altitude (m), view elevation, sun elevation and azimuth (degrees).
struct Case {
  const char* what;
  double alt, viewEl, sunEl, sunAz;
};
const Case kCases[] = {
    {"ground zenith, noon", 1, 90, 60, 0},        {"ground 30 deg, noon", 1, 30, 60, 180},
    {"ground horizon, noon", 1, 2, 60, 90},       {"ground horizon toward sun, sunset", 1, 2, 1, 0},
    {"ground horizon away from sun, sunset", 1, 2, 1, 180}, {"ground zenith, sunset", 1, 90, 1, 0},
    {"ground 10 deg, sun 10 deg", 1, 10, 10, 30}, {"1 km zenith, sun 30", 1e3, 90, 30, 0},
    {"1 km horizon, sun 30", 1e3, 0.5, 30, 60},   {"10 km down 30, sun 45", 1e4, -30, 45, 0},
    {"10 km horizon, sunset", 1e4, -1, 2, 10},    {"30 km zenith, sun 20", 3e4, 90, 20, 0},
    {"80 km limb, sun 10", 8e4, -8, 10, 45},      {"99 km (top layer) down, noon", 9.9e4, -60, 70, 0},
    {"99 km limb, sun 0", 9.9e4, -10, 0, 0},      {"99 km up, sun 40", 9.9e4, 40, 40, 90},
};

}  // namespace

TEST(Atmosphere, TransmittanceMatchesBruteForceWithinOnePercent) {
  const AtmosphereDesc d = *atmospherePreset("earth");
  Atmosphere atm(d, kEarthRadius);
  Brute b(d, kEarthRadius);
  double worst = 0, worstLut = 0;
  for (double alt : {1.0, 1e3, 5e3, 2e4, 6e4, 9.9e4})
    for (double el : {90.0, 45.0, 10.0, 3.0, 0.5, -0.5, -3.0}) {
      const glm::dvec3 x(0, 0, kEarthRadius + alt);
      const glm::dvec3 v = dirFrom(el, 0);
      if (b.hitsGround(x, v)) continue;
      const glm::dvec3 ref = b.transmittanceToTop(x, v, 20000);
      const double mu = v.z;
      const glm::dvec3 direct(atm.transmittanceDirect(x.z, mu)), lut(atm.transmittance(x.z, mu));
      // Per channel: 1 % where T >= 1e-3; below that (long grazing paths) a relative error
      // means little, and the bar is 1e-5 absolute (1 % of 1e-3).
      for (int k = 0; k < 3; ++k) {
        if (ref[k] >= 1e-3) {
          worst = std::max(worst, std::abs(direct[k] - ref[k]) / ref[k]);
          worstLut = std::max(worstLut, std::abs(lut[k] - ref[k]) / ref[k]);
        } else {
          EXPECT_LT(std::abs(lut[k] - ref[k]), 1e-5) << "altitude " << alt << " elevation " << el;
        }
      }
    }
  std::printf("transmittance: largest relative error %.4f%% (direct), %.4f%% (LUT)\n", 100 * worst, 100 * worstLut);
  // The model's 40-step midpoint rule and the LUT's bilinear interpolation: 1 % (the bar).
  EXPECT_LT(worst, 0.01);
  EXPECT_LT(worstLut, 0.01);
}

TEST(Atmosphere, SingleScatteringMatchesBruteForceWithinOnePercent) {
  for (const char* preset : {"earth", "mars"}) {
    const AtmosphereDesc d = *atmospherePreset(preset);
    const double R = std::string(preset) == "earth" ? kEarthRadius : 3389500.0;
    Atmosphere atm(d, R);
    Brute b(d, R);
    double worst = 0, worstBand = 0;
    for (const Case& c : kCases) {
      const glm::dvec3 x(0, 0, R + c.alt);
      const glm::dvec3 v = dirFrom(c.viewEl, 0), s = dirFrom(c.sunEl, c.sunAz);
      const double L = b.hitsGround(x, v) ? [&] {
        const double bb = glm::dot(x, v), cc = glm::dot(x, x) - R * R;
        return -bb - std::sqrt(bb * bb - cc);
      }() : Brute::exitDistance(x, v, b.Rt);
      const glm::dvec3 ref = b.single(x, v, L, s, 2000, 800);
      glm::vec3 T;
      const glm::dvec3 got(atm.viewRay(x, v, L, s, &T, false));
      // The horizon and limb band's own-ray integral (28 samples crowded towards the ray's
      // lowest point), to the same bar.
      const glm::dvec3 band(atm.scattering(x, v, L, s, kSizes.viewSamples, nullptr, false));
      const double e = std::max(relErr(got, ref), relErr(band, ref));
      worstBand = std::max(worstBand, relErr(band, ref));
      worst = std::max(worst, e);
      if (std::getenv("ATMO_VERBOSE")) std::printf("  %s %s: %.3f%%\n", preset, c.what, 100 * e);
      EXPECT_LT(e, 0.01) << preset << ": " << c.what << " got " << got.x << " " << got.y << " " << got.z
                         << " ref " << ref.x << " " << ref.y << " " << ref.z;
    }
    std::printf("single scattering (%s, %zu view/sun pairs): largest relative error %.3f%% (the view volume's "
                "%d slices of 2 samples and the band's %d samples), %.3f%% (the band alone)\n",
                preset, std::size(kCases), 100 * worst, kSizes.viewSlices, kSizes.viewSamples, 100 * worstBand);
  }
}

namespace {

// The sky as the renderer shades it, on the CPU twin: the ray's part inside the atmosphere, up to
// the ground sphere when it meets it.
glm::dvec3 skyLuminance(const Atmosphere& atm, const glm::dvec3& x, const glm::dvec3& v, const glm::dvec3& s,
                        bool multiple = true) {
  double t0 = 0, t1 = 0;
  if (!atm.viewSegment(x, v, t0, t1)) return glm::dvec3(0);
  return glm::dvec3(atm.viewRay(x + v * t0, v, t1 - t0, s, nullptr, multiple));
}

double blueOverRed(const glm::dvec3& L) { return L.z / L.x; }

}  // namespace

TEST(Atmosphere, SkyColoursAreThoseOfASky) {
  const AtmosphereDesc d = *atmospherePreset("earth");
  Atmosphere atm(d, kEarthRadius);
  const glm::dvec3 x(0, 0, kEarthRadius + 2.0);
  const glm::dvec3 noon = dirFrom(60, 0), sunset = dirFrom(0.5, 0);
  const glm::dvec3 zenith = skyLuminance(atm, x, dirFrom(90, 0), noon);
  const glm::dvec3 horizonNoon = skyLuminance(atm, x, dirFrom(1, 0), noon);
  const glm::dvec3 horizonSunset = skyLuminance(atm, x, dirFrom(1, 0), sunset);
  std::printf("blue/red: zenith at noon %.2f, horizon at noon %.2f, horizon towards the sun at sunset %.2f\n",
              blueOverRed(zenith), blueOverRed(horizonNoon), blueOverRed(horizonSunset));
  EXPECT_GT(blueOverRed(zenith), blueOverRed(horizonNoon)) << "the zenith sky is bluer than the horizon at noon";
  EXPECT_LT(blueOverRed(horizonSunset), blueOverRed(horizonNoon)) << "the horizon at sunset is redder than at noon";
  EXPECT_LT(blueOverRed(horizonSunset), 1.0) << "the sunset horizon towards the sun is red over blue";
  // Above the atmosphere, looking away from the planet: black.
  const glm::dvec3 above(0, 0, atm.topRadius() + 1.0);
  EXPECT_EQ(skyLuminance(atm, above, dirFrom(30, 0), noon), glm::dvec3(0));
  EXPECT_EQ(skyLuminance(atm, glm::dvec3(0, 0, 1e10), dirFrom(90, 0), noon), glm::dvec3(0));
}

TEST(Atmosphere, NoNanInsideAtTheEdgeOrFromFarAway) {
  for (const char* preset : {"earth", "mars"}) {
    const AtmosphereDesc d = *atmospherePreset(preset);
    const double R = std::string(preset) == "earth" ? kEarthRadius : 3389500.0;
    Atmosphere atm(d, R);
    const double top = atm.topRadius();
    int n = 0;
    for (double r : {R - 500.0, R, R + 1e-3, R + 1.0, 0.5 * (R + top), top - 1e-3, top, top + 1e-3,
                     top + 1.0, 2.0 * top, 1e8, 1e10})
      for (int iv = 0; iv < 40; ++iv)
        for (double sunEl : {90.0, 10.0, 0.0, -5.0, -90.0}) {
          // Towards the planet's limb from far away, and everywhere around it from near.
          const double el = r > 2 * top ? -90.0 + 0.5 * std::asin(std::min(1.0, top / r)) * 180 / kPi * iv / 20.0
                                        : -90.0 + 180.0 * iv / 39.0;
          const glm::dvec3 x(0, 0, r), v = dirFrom(el, 10.0 * iv), s = dirFrom(sunEl, 40);
          const glm::dvec3 L = skyLuminance(atm, x, v, s);
          for (int k = 0; k < 3; ++k) {
            ASSERT_TRUE(std::isfinite(L[k]) && L[k] >= 0) << preset << " r " << r << " el " << el << " sun " << sunEl;
          }
          ++n;
        }
    EXPECT_GT(n, 2000);
  }
}

namespace {

// Multiple scattering by Monte Carlo in double (an independent reference): paths from the viewer
// by delta tracking against the largest extinction, a next-event estimate towards the sun at
// every collision and at the Lambertian ground (brute-force transmittance), directions sampled
// uniformly and weighted by the phase function. One channel at a time.
struct PathTracer {
  const Brute& b;
  std::mt19937_64 rng{12345};
  std::uniform_real_distribution<double> U{0.0, 1.0};
  explicit PathTracer(const Brute& br) : b(br) {}
  double ext(double h, int k) const { return b.extinction(h)[k]; }
  double sigR(double h, int k) const { return b.d.rayleighScattering[k] * std::exp(-std::max(h, 0.0) / b.d.rayleighScaleHeight); }
  double sigM(double h, int k) const { return b.d.mieScattering[k] * std::exp(-std::max(h, 0.0) / b.d.mieScaleHeight); }
  double phaseMix(double h, int k, double nu) const {
    const double pR = 3.0 / (16.0 * kPi) * (1 + nu * nu);
    const double g = b.d.mieG;
    const double pM = 3.0 / (8.0 * kPi) * (1 - g * g) / (2 + g * g) * (1 + nu * nu) / std::pow(1 + g * g - 2 * g * nu, 1.5);
    const double r = sigR(h, k), m = sigM(h, k);
    return (r * pR + m * pM) / (r + m);
  }
  double sunT(const glm::dvec3& p, const glm::dvec3& s, int k) const { return b.transmittanceToTop(p, s, 300)[k]; }
  double hgPdf(double mu) const {
    const double g = b.d.mieG;
    return (1 - g * g) / (4 * kPi * std::pow(1 + g * g - 2 * g * mu, 1.5));
  }
  // A direction about v from Henyey-Greenstein (the inverse of its cumulative in mu).
  glm::dvec3 hgDir(const glm::dvec3& v) {
    const double g = b.d.mieG, u = U(rng), ph = 2 * kPi * U(rng);
    double mu;
    if (std::abs(g) < 1e-6) {
      mu = 1 - 2 * u;
    } else {
      const double q = (1 - g * g) / (1 - g + 2 * g * u);
      mu = (1 + g * g - q * q) / (2 * g);
    }
    mu = std::clamp(mu, -1.0, 1.0);
    const glm::dvec3 a = std::abs(v.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
    const glm::dvec3 e1 = glm::normalize(glm::cross(v, a)), e2 = glm::cross(v, e1);
    const double st = std::sqrt(std::max(0.0, 1 - mu * mu));
    return glm::normalize(e1 * (st * std::cos(ph)) + e2 * (st * std::sin(ph)) + v * mu);
  }
  glm::dvec3 uniformDir() {
    const double z = 1 - 2 * U(rng), ph = 2 * kPi * U(rng), r = std::sqrt(std::max(0.0, 1 - z * z));
    return {r * std::cos(ph), r * std::sin(ph), z};
  }
  // Returns (all orders, single scattering) for one path.
  std::pair<double, double> path(glm::dvec3 x, glm::dvec3 v, const glm::dvec3& s, int k, double majorant) {
    double w = 1, L = 0, L1 = 0;
    for (int bounce = 0; bounce < 40; ++bounce) {
      // The distance to the ground or out of the atmosphere.
      const double bb = glm::dot(x, v), cg = glm::dot(x, x) - b.Rb * b.Rb;
      const bool ground = bb < 0 && bb * bb - cg >= 0;
      const double tEnd = ground ? -bb - std::sqrt(std::max(bb * bb - cg, 0.0)) : Brute::exitDistance(x, v, b.Rt);
      double t = 0;
      bool collided = false;
      while (true) {
        t += -std::log(1 - U(rng)) / majorant;
        if (t >= tEnd) break;
        const double h = glm::length(x + v * t) - b.Rb;
        if (U(rng) * majorant < ext(h, k)) {
          collided = true;
          break;
        }
      }
      if (!collided && !ground) break;  // escaped
      if (!collided) {
        // The Lambertian ground: next event, then a cosine-weighted bounce.
        const glm::dvec3 g = x + v * tEnd, n = glm::normalize(g);
        const double cs = glm::dot(n, s);
        if (cs > 0) L += w * b.d.groundAlbedo[k] / kPi * cs * sunT(g, s, k);
        w *= b.d.groundAlbedo[k];
        const glm::dvec3 a = std::abs(n.x) < 0.9 ? glm::dvec3(1, 0, 0) : glm::dvec3(0, 1, 0);
        const glm::dvec3 e1 = glm::normalize(glm::cross(n, a)), e2 = glm::cross(n, e1);
        const double r1 = U(rng), ph = 2 * kPi * U(rng), sr = std::sqrt(r1);
        v = glm::normalize(e1 * (sr * std::cos(ph)) + e2 * (sr * std::sin(ph)) + n * std::sqrt(1 - r1));
        x = g + n * 1e-3;
      } else {
        x = x + v * t;
        const double h = glm::length(x) - b.Rb;
        w *= (sigR(h, k) + sigM(h, k)) / ext(h, k);
        const double e = w * phaseMix(h, k, glm::dot(v, s)) * sunT(x, s, k);
        L += e;
        if (bounce == 0) L1 += e;
        // The next direction from a mixture: uniform with Rayleigh's share of the scattering,
        // Henyey-Greenstein (Mie's g) with Mie's; weighted by the phase over the mixture's pdf
        // (bounded: Cornette-Shanks over Henyey-Greenstein is at most 3 / (2 + g^2)), so a
        // forward-peaked dust phase does not rest on the few uniform directions near its peak.
        const double r = sigR(h, k), m = sigM(h, k), pm = m / (r + m);
        const glm::dvec3 nv = U(rng) < pm ? hgDir(v) : uniformDir();
        const double mu = glm::dot(v, nv);
        const double pdf = (1 - pm) / (4 * kPi) + pm * hgPdf(mu);
        w *= phaseMix(h, k, mu) / pdf;
        v = nv;
      }
      if (bounce >= 3) {  // Russian roulette
        const double q = std::min(1.0, w);
        if (U(rng) >= q) break;
        w /= q;
      }
    }
    return {L, L1};
  }
};

}  // namespace

namespace {

// The model's multiple scattering (and the sky seen, all orders) at a low sun against the path
// tracer, for one preset, 2 m above its ground.
void checkMultipleScatteringAtALowSun(const char* preset, double radius, double g = -2) {
  AtmosphereDesc d = *atmospherePreset(preset);
  if (g > -2) d.mieG = g;
  Atmosphere atm(d, radius);
  Brute b(d, radius);
  PathTracer pt(b);
  const glm::dvec3 x(0, 0, radius + 2.0);
  const double sunEl = 5.0;  // a low sun
  const glm::dvec3 s = dirFrom(sunEl, 0);
  struct View { const char* what; double el, az; };
  const View views[] = {{"zenith", 90, 0}, {"30 deg away from the sun", 30, 180}, {"10 deg across", 10, 90}};
  // 300,000 paths per channel: standard errors of 0.5-2.3 % of the multiple part (at 60,000 they
  // were 1-5 %, as large as the error measured).
  constexpr int kPaths = 300000;
  for (const View& vw : views) {
    const glm::dvec3 v = dirFrom(vw.el, vw.az);
    const glm::dvec3 model = skyLuminance(atm, x, v, s, true), modelSingle = skyLuminance(atm, x, v, s, false);
    for (int k = 0; k < 3; ++k) {
      double majorant = 0;
      for (double h = 0; h <= d.thicknessMeters; h += 100) majorant = std::max(majorant, b.extinction(h)[k]);
      double sum = 0, sum2 = 0, sum1 = 0;
      for (int i = 0; i < kPaths; ++i) {
        const auto [L, L1] = pt.path(x, v, s, k, majorant);
        sum += L - L1;
        sum2 += (L - L1) * (L - L1);
        sum1 += L1;
      }
      const double mean = sum / kPaths, se = std::sqrt(std::max(sum2 / kPaths - mean * mean, 0.0) / kPaths);
      const double mMult = model[k] - modelSingle[k];
      const double err = (mMult - mean) / mean;
      const double total = mean + sum1 / kPaths, totalErr = (model[k] - total) / total;
      std::printf("%s: sun %.0f deg, %s, channel %d: multiple scattering model %.4e, Monte Carlo %.4e +- %.1f%%: "
                  "%+.1f%%; total %+.1f%%\n",
                  preset, sunEl, vw.what, k, mMult, mean, 100 * se / mean, 100 * err, 100 * totalErr);
      // The diffuse field (SH l <= 2, iterated from Hillaire's isotropic start with the real
      // phases) against the full transport. The bar: the multiple part within 5 %, plus two
      // standard errors of the Monte Carlo (measured: -2.6 % to +2.5 %; Hillaire's isotropic
      // approximation alone was -5 % to -30 %, docs/atmosphere.md). The sky a user sees (all
      // orders) within 2 % (measured: within 1.1 %).
      EXPECT_LT(std::abs(err), 0.05 + 2 * se / mean) << preset << " " << vw.what << " channel " << k;
      EXPECT_LT(std::abs(totalErr), 0.02 + 2 * se / total) << preset << " " << vw.what << " channel " << k;
    }
  }
}

}  // namespace

TEST(Atmosphere, MultipleScatteringNearAMonteCarloReferenceAtALowSun) {
  checkMultipleScatteringAtALowSun("earth", kEarthRadius);
}

// Mars: dust (Mie, g = 0.65, single-scattering albedo 0.77 to 0.97) scatters most of the light, and
// multiple scattering is a larger part of the sky than on the Earth.
TEST(Atmosphere, MarsMultipleScatteringNearAMonteCarloReferenceAtALowSun) {
  checkMultipleScatteringAtALowSun("mars", 3389500.0, std::getenv("MIEG") ? std::atof(std::getenv("MIEG")) : -2);
}
