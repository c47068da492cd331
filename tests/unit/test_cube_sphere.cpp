// Cube sphere: face table, projections and their inverse, exact Jacobians, sphere gradient and
// radial normal (docs/math.md sections 1, 4, 5).
#include <gtest/gtest.h>

#include <array>
#include <cmath>
#include <glm/geometric.hpp>
#include <random>
#include <string>
#include <vector>

#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/error.hpp"
#include "tolerances.hpp"

namespace {

using regolith::terrain::directionFromFace;
using regolith::terrain::FaceCoord;
using regolith::terrain::faceFrame;
using regolith::terrain::faceFromDirection;
using regolith::terrain::FaceJacobian;
using regolith::terrain::faceJacobian;
using regolith::terrain::Projection;
using regolith::terrain::projectOntoFace;
namespace tol = regolith::tol;

constexpr std::array<Projection, 2> kProjections = {Projection::Gnomonic, Projection::EquiAngular};
constexpr int kRandomSamples = 20000;
// Distance from a face edge for the "near edge" samples, in projection units (the brief: 1e-7).
constexpr double kNearEdge = 1e-7;
// Furthest the padding samples go past |U| = 1 (inside both projections' domains).
constexpr double kPaddingReach = 1.25;

double maxAbs(const glm::dvec3& a) {
  return std::max({std::abs(a.x), std::abs(a.y), std::abs(a.z)});
}
double dist(const glm::dvec3& a, const glm::dvec3& b) {
  return maxAbs(a - b);
}
double dist(const glm::dvec2& a, const glm::dvec2& b) {
  return std::max(std::abs(a.x - b.x), std::abs(a.y - b.y));
}

glm::dvec3 randomDirection(std::mt19937_64& rng) {
  std::normal_distribution<double> g(0.0, 1.0);
  glm::dvec3 d(g(rng), g(rng), g(rng));
  return d / glm::length(d);
}

// (U, V) samples on one face: uniform interior, within kNearEdge of every edge and corner, exactly
// on edges and corners.
std::vector<glm::dvec2> faceSamples(std::mt19937_64& rng, int randomCount) {
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::uniform_real_distribution<double> off(0.0, kNearEdge);
  std::vector<glm::dvec2> out;
  for (int i = 0; i < randomCount; ++i) out.emplace_back(uni(rng), uni(rng));
  for (double sgn : {-1.0, 1.0}) {
    for (int i = 0; i < 50; ++i) {
      const double edge = sgn * (1.0 - off(rng));
      out.emplace_back(edge, uni(rng));
      out.emplace_back(uni(rng), edge);
      out.emplace_back(sgn, uni(rng));  // exactly on an edge
      out.emplace_back(uni(rng), sgn);
      out.emplace_back(edge, sgn * (1.0 - off(rng)));   // near a corner
      out.emplace_back(edge, -sgn * (1.0 - off(rng)));  // near the other corners
    }
    for (double sgn2 : {-1.0, 1.0}) out.emplace_back(sgn, sgn2);  // exactly on corners
  }
  return out;
}

TEST(CubeSphere, FaceTableMatchesMathMd) {
  // docs/math.md section 1, row by row: e_m, e_s, e_t.
  const std::array<std::array<glm::dvec3, 3>, 6> expected = {{
      {{{1, 0, 0}, {0, 0, -1}, {0, -1, 0}}},
      {{{-1, 0, 0}, {0, 0, 1}, {0, -1, 0}}},
      {{{0, 1, 0}, {1, 0, 0}, {0, 0, 1}}},
      {{{0, -1, 0}, {1, 0, 0}, {0, 0, -1}}},
      {{{0, 0, 1}, {1, 0, 0}, {0, -1, 0}}},
      {{{0, 0, -1}, {-1, 0, 0}, {0, -1, 0}}},
  }};
  for (int f = 0; f < 6; ++f) {
    const auto& fr = faceFrame(f);
    const auto& e = expected[static_cast<std::size_t>(f)];
    EXPECT_EQ(fr.major, e[0]) << "face " << f;
    EXPECT_EQ(fr.s, e[1]) << "face " << f;
    EXPECT_EQ(fr.t, e[2]) << "face " << f;
    // Left-handed frames: e_s x e_t = -e_m.
    EXPECT_EQ(glm::cross(fr.s, fr.t), -fr.major) << "face " << f;
    // face = 2 * axis + (component < 0), and the face of its own major axis is itself.
    EXPECT_EQ(faceFromDirection(Projection::Gnomonic, fr.major).face, f);
  }
}

TEST(CubeSphere, ProjectionNamesAndPlaneConversions) {
  EXPECT_STREQ(regolith::terrain::toString(Projection::Gnomonic), "gnomonic");
  EXPECT_STREQ(regolith::terrain::toString(Projection::EquiAngular), "equi-angular");
  for (Projection p : kProjections) {
    for (double U = -kPaddingReach; U <= kPaddingReach; U += 0.125) {
      const double u = regolith::terrain::planeFromProjection(p, U);
      EXPECT_NEAR(regolith::terrain::projectionFromPlane(p, u), U, tol::kProjectionRoundTrip);
      // c(u) = du/dU against a central difference.
      const double h = tol::kJacobianStep;
      const double fd = (regolith::terrain::planeFromProjection(p, U + h) -
                         regolith::terrain::planeFromProjection(p, U - h)) /
                        (2.0 * h);
      EXPECT_NEAR(regolith::terrain::planeDerivative(p, u), fd, tol::kJacobianFd) << U;
    }
  }
  EXPECT_EQ(regolith::terrain::planeFromProjection(Projection::EquiAngular, 0.0), 0.0);
}

TEST(CubeSphere, FaceToDirectionToFaceRoundTrip) {
  std::mt19937_64 rng(1234);
  for (Projection p : kProjections) {
    for (int f = 0; f < 6; ++f) {
      for (const glm::dvec2& UV : faceSamples(rng, kRandomSamples / 6)) {
        const glm::dvec3 w = directionFromFace(p, f, UV);
        ASSERT_NEAR(glm::length(w), 1.0, tol::kUnitLength);
        // The face's own inverse recovers (U, V) (also on and near its edges).
        ASSERT_LT(dist(projectOntoFace(p, f, w), UV), tol::kProjectionRoundTrip)
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
        // The major-axis inverse may pick an adjacent face only on an edge (up to rounding); it
        // stays in [-1, 1]^2 and gives the same direction.
        const FaceCoord fc = faceFromDirection(p, w);
        ASSERT_LE(std::abs(fc.uv.x), 1.0);
        ASSERT_LE(std::abs(fc.uv.y), 1.0);
        if (fc.face == f) {
          ASSERT_LT(dist(fc.uv, UV), tol::kProjectionRoundTrip);
        } else {
          const bool onEdge = std::abs(std::abs(UV.x) - 1.0) < tol::kProjectionRoundTrip ||
                              std::abs(std::abs(UV.y) - 1.0) < tol::kProjectionRoundTrip;
          ASSERT_TRUE(onEdge) << "face changed away from an edge: " << UV.x << " " << UV.y;
        }
        ASSERT_LT(dist(directionFromFace(p, fc.face, fc.uv), w), tol::kProjectionRoundTrip);
      }
    }
  }
}

TEST(CubeSphere, DirectionToFaceToDirectionRoundTrip) {
  std::mt19937_64 rng(99);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::uniform_real_distribution<double> off(0.0, kNearEdge);
  std::uniform_real_distribution<double> scale(1e-3, 1e3);
  std::vector<glm::dvec3> dirs;
  for (int i = 0; i < kRandomSamples; ++i) dirs.push_back(randomDirection(rng));
  // Directions within 1e-7 of edges (two components nearly equal in magnitude) and of corners.
  for (int i = 0; i < 2000; ++i) {
    const double a = 1.0 - off(rng);
    const double b = uni(rng);
    const double c = 1.0 - off(rng);
    for (const glm::dvec3& d :
         {glm::dvec3(1.0, a, b), glm::dvec3(b, -1.0, a), glm::dvec3(a, b, -1.0),
          glm::dvec3(-1.0, a, c), glm::dvec3(c, -a, 1.0)}) {
      dirs.push_back(d);
    }
  }
  // Exactly on edges and corners (exact ties).
  for (int i = 0; i < 200; ++i) {
    const double b = uni(rng);
    for (const glm::dvec3& d :
         {glm::dvec3(1.0, 1.0, b), glm::dvec3(-1.0, b, 1.0), glm::dvec3(b, -1.0, -1.0),
          glm::dvec3(1.0, -1.0, 1.0), glm::dvec3(-1.0, -1.0, -1.0)}) {
      dirs.push_back(d);
    }
  }
  for (Projection p : kProjections) {
    for (const glm::dvec3& d : dirs) {
      const double k = scale(rng);  // the inverse needs no normalisation
      const FaceCoord fc = faceFromDirection(p, k * d);
      ASSERT_LE(std::abs(fc.uv.x), 1.0);
      ASSERT_LE(std::abs(fc.uv.y), 1.0);
      const glm::dvec3 w = directionFromFace(p, fc.face, fc.uv);
      ASSERT_NEAR(glm::length(w), 1.0, tol::kUnitLength);
      ASSERT_LT(dist(w, d / glm::length(d)), tol::kProjectionRoundTrip)
          << toString(p) << " d " << d.x << " " << d.y << " " << d.z;
    }
  }
}

TEST(CubeSphere, TiesFollowXThenYThenZAndLandOnTheEdge) {
  struct Case {
    glm::dvec3 d;
    int face;
  };
  const std::array<Case, 8> cases = {{
      {{1.0, 1.0, 0.3}, 0},     // |x| = |y|: X
      {{-2.0, 2.0, 0.5}, 1},    // |x| = |y|, x < 0: -X
      {{0.2, -1.0, 1.0}, 3},    // |y| = |z|: Y
      {{0.2, 1.0, -1.0}, 2},    // |y| = |z|: +Y
      {{1.0, 0.1, -1.0}, 0},    // |x| = |z|: X
      {{1.0, 1.0, 1.0}, 0},     // corner: X
      {{-1.0, -1.0, -1.0}, 1},  // corner: -X
      {{0.0, 0.0, -3.0}, 5},
  }};
  for (Projection p : kProjections) {
    for (const Case& c : cases) {
      const FaceCoord fc = faceFromDirection(p, c.d);
      EXPECT_EQ(fc.face, c.face) << toString(p) << " " << c.d.x << " " << c.d.y << " " << c.d.z;
      const bool tie = c.face != 5;
      if (tie) {
        // On the edge, |U| or |V| is exactly 1 (docs/math.md section 1: error 0): gnomonic divides
        // equal numbers; equi-angular rounds (4/pi) * atan2(m, m) = (4/pi) * (pi/4) to 1.
        const double edge = std::max(std::abs(fc.uv.x), std::abs(fc.uv.y));
        EXPECT_EQ(edge, 1.0) << toString(p);
      }
    }
  }
}

TEST(CubeSphere, ProjectOntoNeighbourFaceExtendsPastTheEdge) {
  // A direction just past the +s edge of face 2 (+Y), i.e. on face 0 (+X): projected onto face 2
  // it has U slightly above 1, and the extended projection gives the direction back.
  std::mt19937_64 rng(7);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  std::uniform_real_distribution<double> past(1.0, kPaddingReach);
  for (Projection p : kProjections) {
    for (int i = 0; i < 1000; ++i) {
      const int f = static_cast<int>(rng() % 6);
      const glm::dvec2 UV(past(rng), uni(rng));
      const glm::dvec3 w = directionFromFace(p, f, UV);
      EXPECT_NE(faceFromDirection(p, w).face, f);
      const glm::dvec2 back = projectOntoFace(p, f, w);
      EXPECT_GT(back.x, 1.0);
      EXPECT_LT(dist(back, UV), tol::kProjectionRoundTrip);
    }
  }
}

TEST(CubeSphere, BadInputThrowsWithRange) {
  auto expectMessage = [](auto&& fn, const std::string& needle) {
    try {
      fn();
      ADD_FAILURE() << "no throw, expected: " << needle;
    } catch (const regolith::Error& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  expectMessage([] { (void)faceFrame(6); }, "face must be in [0, 5], got 6");
  expectMessage([] { (void)faceFrame(-1); }, "face must be in [0, 5], got -1");
  expectMessage([] { (void)faceFromDirection(Projection::Gnomonic, glm::dvec3(0.0)); },
                "direction must be finite and non-zero");
  expectMessage([] { (void)faceFromDirection(Projection::Gnomonic, glm::dvec3(NAN, 1.0, 0.0)); },
                "direction must be finite and non-zero");
  expectMessage([] { (void)projectOntoFace(Projection::Gnomonic, 0, glm::dvec3(-1.0, 0.0, 0.0)); },
                "direction . e_m must be > 0 for face 0");
  expectMessage([] { (void)directionFromFace(Projection::EquiAngular, 0, glm::dvec2(2.0, 0.0)); },
                "equi-angular (U, V) must be in (-2, 2)");
  expectMessage([] { (void)directionFromFace(Projection::Gnomonic, 7, glm::dvec2(0.0)); },
                "face must be in [0, 5], got 7");
  expectMessage(
      [] {
        (void)regolith::terrain::radialNormal(glm::dvec3(0.0, 0.0, 1.0), 0.0, glm::dvec3(0.0));
      },
      "radius r must be finite and > 0");
}

// Jacobian samples: random interior points plus points near/on edges and corners and in the
// padding past them.
std::vector<glm::dvec2> jacobianSamples(std::mt19937_64& rng) {
  std::vector<glm::dvec2> pts = faceSamples(rng, 300);
  for (double a : {-kPaddingReach, kPaddingReach}) {
    for (double b : {-kPaddingReach, -1.0, 0.0, 1.0 - kNearEdge, kPaddingReach}) {
      pts.emplace_back(a, b);
      pts.emplace_back(b, a);
    }
  }
  return pts;
}

TEST(CubeSphere, JacobianMatchesCentralDifferences) {
  std::mt19937_64 rng(42);
  const double h = tol::kJacobianStep;
  const glm::dvec2 dU(h, 0.0);
  const glm::dvec2 dV(0.0, h);
  for (Projection p : kProjections) {
    for (int f = 0; f < 6; ++f) {
      for (const glm::dvec2& UV : jacobianSamples(rng)) {
        const FaceJacobian J = faceJacobian(p, f, UV);
        ASSERT_LT(dist(J.w, directionFromFace(p, f, UV)), tol::kProjectionRoundTrip);
        const glm::dvec3 fdU =
            (directionFromFace(p, f, UV + dU) - directionFromFace(p, f, UV - dU)) / (2.0 * h);
        const glm::dvec3 fdV =
            (directionFromFace(p, f, UV + dV) - directionFromFace(p, f, UV - dV)) / (2.0 * h);
        ASSERT_LT(dist(J.wU, fdU), tol::kJacobianFd)
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
        ASSERT_LT(dist(J.wV, fdV), tol::kJacobianFd)
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
        // Mixed derivative: difference the exact first derivatives (both orders).
        const glm::dvec3 fdUV =
            (faceJacobian(p, f, UV + dV).wU - faceJacobian(p, f, UV - dV).wU) / (2.0 * h);
        const glm::dvec3 fdVU =
            (faceJacobian(p, f, UV + dU).wV - faceJacobian(p, f, UV - dU).wV) / (2.0 * h);
        ASSERT_LT(dist(J.wUV, fdUV), tol::kJacobianFd)
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
        ASSERT_LT(dist(J.wUV, fdVU), tol::kJacobianFd)
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
        // w is unit, so its derivatives are tangent.
        ASSERT_LT(std::abs(glm::dot(J.wU, J.w)), tol::kProjectionRoundTrip);
        ASSERT_LT(std::abs(glm::dot(J.wV, J.w)), tol::kProjectionRoundTrip);
      }
    }
  }
}

// Known 3-D field H(x) = sin(3x) + x y z + cos(2y - z) and its gradient.
double fieldH(const glm::dvec3& q) {
  return std::sin(3.0 * q.x) + q.x * q.y * q.z + std::cos(2.0 * q.y - q.z);
}
glm::dvec3 fieldGradH(const glm::dvec3& q) {
  const double s = std::sin(2.0 * q.y - q.z);
  return {3.0 * std::cos(3.0 * q.x) + q.y * q.z, q.x * q.z - 2.0 * s, q.x * q.y + s};
}

TEST(CubeSphere, SphereGradientMatchesTangentialProjection) {
  // h(U, V) = H(k w(U, V)); h_U = k grad H . w_U; the sphere gradient is k P_T grad H(k w).
  std::mt19937_64 rng(5);
  for (Projection p : kProjections) {
    for (double k : {1.0, 2.5}) {
      for (int f = 0; f < 6; ++f) {
        for (const glm::dvec2& UV : jacobianSamples(rng)) {
          const FaceJacobian J = faceJacobian(p, f, UV);
          const glm::dvec3 g = fieldGradH(k * J.w);
          const double hU = k * glm::dot(g, J.wU);
          const double hV = k * glm::dot(g, J.wV);
          const glm::dvec3 expected = k * (g - glm::dot(g, J.w) * J.w);
          const glm::dvec3 got = regolith::terrain::sphereGradientFromFace(p, f, UV, hU, hV);
          const double scale = k * glm::length(g);
          ASSERT_LT(dist(got, expected), tol::kSphereGradientRel * scale)
              << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
          // Tangent to the sphere, and consistent with the chain rule h_U = grad_S h . w_U.
          ASSERT_LT(std::abs(glm::dot(got, J.w)), tol::kTangencyRel * scale);
          ASSERT_NEAR(glm::dot(got, J.wU), hU, tol::kSphereGradientRel * scale);
          ASSERT_NEAR(glm::dot(got, J.wV), hV, tol::kSphereGradientRel * scale);
        }
      }
    }
  }
}

TEST(CubeSphere, SphereGradientMatchesMetricInversion) {
  // General form: grad_S h = [(G h_U - F h_V) w_U + (E h_V - F h_U) w_V] / (EG - F^2), with the
  // metric of J = [w_U w_V]; independent of the gnomonic closed form.
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> uni(-1.0, 1.0);
  for (Projection p : kProjections) {
    for (int f = 0; f < 6; ++f) {
      for (const glm::dvec2& UV : jacobianSamples(rng)) {
        const double hU = uni(rng);
        const double hV = uni(rng);
        const FaceJacobian J = faceJacobian(p, f, UV);
        const double E = glm::dot(J.wU, J.wU);
        const double F = glm::dot(J.wU, J.wV);
        const double G = glm::dot(J.wV, J.wV);
        const glm::dvec3 expected =
            ((G * hU - F * hV) * J.wU + (E * hV - F * hU) * J.wV) / (E * G - F * F);
        const glm::dvec3 got = regolith::terrain::sphereGradientFromFace(p, f, UV, hU, hV);
        ASSERT_LT(dist(got, expected), tol::kSphereGradientRel * glm::length(expected))
            << toString(p) << " face " << f << " UV " << UV.x << " " << UV.y;
      }
    }
  }
}

TEST(CubeSphere, RadialNormalOfConstantRadiusIsRadial) {
  std::mt19937_64 rng(3);
  for (int i = 0; i < 1000; ++i) {
    const glm::dvec3 w = randomDirection(rng);
    for (double r : {1.0, 6.371e6}) {
      const glm::dvec3 n = regolith::terrain::radialNormal(w, r, glm::dvec3(0.0));
      EXPECT_LT(dist(n, w), tol::kUnitLength);
    }
  }
}

TEST(CubeSphere, RadialNormalIsPerpendicularToSurfaceTangents) {
  // r(w) = R (1 + a H(k w)); x(U, V) = r(w) w; x_U = r_U w + r w_U with r_U = R a k grad H . w_U.
  // grad_S r = R a k P_T grad H (independent of sphereGradientFromFace).
  constexpr double R = 6.371e6;
  constexpr double a = 0.05;
  constexpr double k = 3.0;
  std::mt19937_64 rng(8);
  const double h = tol::kJacobianStep;
  for (Projection p : kProjections) {
    for (int f = 0; f < 6; ++f) {
      for (const glm::dvec2& UV : jacobianSamples(rng)) {
        const FaceJacobian J = faceJacobian(p, f, UV);
        const glm::dvec3 g = R * a * k * fieldGradH(k * J.w);
        const double r = R * (1.0 + a * fieldH(k * J.w));
        const glm::dvec3 gradSr = g - glm::dot(g, J.w) * J.w;
        const glm::dvec3 xU = glm::dot(g, J.wU) * J.w + r * J.wU;
        const glm::dvec3 xV = glm::dot(g, J.wV) * J.w + r * J.wV;
        const glm::dvec3 n = regolith::terrain::radialNormal(J.w, r, gradSr);
        ASSERT_NEAR(glm::length(n), 1.0, tol::kUnitLength);
        ASSERT_LT(std::abs(glm::dot(n, xU)), tol::kNormalTangentRel * glm::length(xU));
        ASSERT_LT(std::abs(glm::dot(n, xV)), tol::kNormalTangentRel * glm::length(xV));
        // Outward, and the same as x_V x x_U (frames are left-handed).
        ASSERT_GT(glm::dot(n, J.w), 0.0);
        const glm::dvec3 cross = glm::normalize(glm::cross(xV, xU));
        ASSERT_LT(dist(n, cross), tol::kNormalTangentRel);

        // Tangents by central differences of the surface point itself.
        auto x = [&](const glm::dvec2& q) {
          const glm::dvec3 w = directionFromFace(p, f, q);
          return R * (1.0 + a * fieldH(k * w)) * w;
        };
        const glm::dvec3 fdU = (x(UV + glm::dvec2(h, 0.0)) - x(UV - glm::dvec2(h, 0.0))) / (2 * h);
        const glm::dvec3 fdV = (x(UV + glm::dvec2(0.0, h)) - x(UV - glm::dvec2(0.0, h))) / (2 * h);
        ASSERT_LT(std::abs(glm::dot(n, fdU)), tol::kJacobianFd * glm::length(fdU));
        ASSERT_LT(std::abs(glm::dot(n, fdV)), tol::kJacobianFd * glm::length(fdV));
      }
    }
  }
}

}  // namespace
