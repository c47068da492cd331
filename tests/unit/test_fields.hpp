#pragma once
// Analytic height functions for the tests: smooth (C-infinity) so convergence orders are clean.
#include <cmath>
#include <string>

#include <glm/geometric.hpp>

#include "regolith/terrain/layers.hpp"

namespace regolith::test {

// H(x) = A sum_k sin(a_k . x + phi_k), a handful of fixed low-frequency waves.
class SineField final : public terrain::HeightNode {
 public:
  explicit SineField(double amplitude, double freq = 3.0) : A_(amplitude), f_(freq) {}
  terrain::HeightSample eval(const glm::dvec3& x) const override {
    terrain::HeightSample h;
    for (int k = 0; k < 4; ++k) {
      const glm::dvec3 a = f_ * kDirs[k];
      const double arg = glm::dot(a, x) + kPhase[k];
      h.value += A_ * std::sin(arg);
      h.grad += (A_ * std::cos(arg)) * a;
    }
    return h;
  }
  double maxAbsHeight() const override { return 4 * A_; }
  double maxGradient() const override { return 4 * A_ * f_ * 1.7; }  // |a_k| <= 1.7
  std::string describe() const override { return "sines"; }
  terrain::NodeSpec spec() const override { return {}; }

 private:
  static constexpr glm::dvec3 kDirs[4] = {
      {1.0, 0.3, -0.5}, {-0.2, 1.1, 0.4}, {0.6, -0.7, 0.9}, {0.1, 0.2, -1.3}};
  static constexpr double kPhase[4] = {0.3, 1.1, -0.7, 2.0};
  double A_, f_;
};

}  // namespace regolith::test
