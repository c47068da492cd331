// Baking Hermite tiles from a height function's analytic gradient (docs/math.md sections 2 and 3).
#include "regolith/terrain/hermite_tile.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/parallel_for.h>
#include <tbb/task_arena.h>

#include "regolith/terrain/error.hpp"

namespace regolith::terrain {

const char* toString(TwistMode m) {
  return m == TwistMode::Zero ? "zero" : "finite-difference";
}

void TileBakeSettings::validate() const {
  requireRange("tile N", N, kMinTileN, kMaxTileN);
  requireRange("tile padding", pad, kMinTilePad, kMaxTilePad);
  requireRange("tile threads", threads, 0, 1024);
}

namespace {

// Per-node results on the evaluation grid, which extends one ring beyond the padding so the
// finite-difference twist of the outermost padding node reads evaluated neighbours.
struct Grid {
  int M = 0;
  std::vector<double> h, S, T, slope;
  explicit Grid(int m)
      : M(m), h(std::size_t(m) * m), S(h.size()), T(h.size()), slope(h.size()) {}
  std::size_t idx(int gi, int gj) const { return std::size_t(gj) * M + gi; }
};

// Gnomonic plane coordinates and c(u) of the grid's columns (x) or rows (y), computed once.
struct Axis {
  std::vector<double> u, c;
};
Axis axisOf(const TileKey& key, const TileBakeSettings& s, int ext, int M, bool rows) {
  Axis a;
  for (int g = 0; g < M; ++g) {
    // i / (N - 1), not i * d: the last node lands exactly on s = 1, so the shared edge nodes of
    // neighbouring tiles get identical directions and identical bits.
    const double st = (g - ext) / double(s.N - 1);
    const glm::dvec2 UV = key.projectionCoord(rows ? glm::dvec2(0.0, st) : glm::dvec2(st, 0.0));
    const double U = rows ? UV.y : UV.x;
    a.u.push_back(planeFromProjection(s.projection, U));
    a.c.push_back(planeDerivative(s.projection, a.u.back()));
  }
  return a;
}

void bakeRow(const HeightNode& f, const TileKey& key, const TileBakeSettings& s, const Axis& ax,
             const Axis& ay, int gj, Grid& g) {
  const double d = 1.0 / (s.N - 1);
  const double dUds = std::ldexp(1.0, 1 - key.level);
  std::vector<glm::dvec3> x(g.M), wU(g.M), wV(g.M);
  std::vector<HeightSample> out(g.M);
  for (int gi = 0; gi < g.M; ++gi) {
    const FaceJacobian J = faceJacobianFromPlane(key.face, ax.u[gi], ay.u[gj], ax.c[gi], ay.c[gj]);
    x[gi] = J.w;
    wU[gi] = J.wU;
    wV[gi] = J.wV;
  }
  f.evalBatch(x.data(), x.size(), out.data());
  for (int gi = 0; gi < g.M; ++gi) {
    const std::size_t k = g.idx(gi, gj);
    const glm::dvec3 grad = out[gi].grad;
    g.h[k] = out[gi].value;
    g.S[k] = d * dUds * glm::dot(grad, wU[gi]);
    g.T[k] = d * dUds * glm::dot(grad, wV[gi]);
    const glm::dvec3 gs = grad - glm::dot(grad, x[gi]) * x[gi];  // P_T grad = grad_S h
    g.slope[k] = glm::length(gs);
  }
}

}  // namespace

template <class Real>
BasicHermiteTile<Real> bakeTile(const HeightNode& f, const TileKey& key,
                                const TileBakeSettings& s, double radiusMeters) {
  s.validate();
  requireAbove("radius", radiusMeters, 0.0);
  const int N = s.N, pad = s.pad;
  const int ext = pad + (s.twist == TwistMode::FiniteDifference ? 1 : 0);
  Grid g(N + 2 * ext);
  const Axis ax = axisOf(key, s, ext, g.M, false), ay = axisOf(key, s, ext, g.M, true);

  auto rows = [&](const tbb::blocked_range<int>& r) {
    for (int gj = r.begin(); gj != r.end(); ++gj) bakeRow(f, key, s, ax, ay, gj, g);
  };
  if (s.threads == 1) {
    rows(tbb::blocked_range<int>(0, g.M));
  } else if (s.threads == 0) {
    tbb::parallel_for(tbb::blocked_range<int>(0, g.M), rows);
  } else {
    tbb::task_arena arena(s.threads);
    arena.execute([&] { tbb::parallel_for(tbb::blocked_range<int>(0, g.M), rows); });
  }

  BasicHermiteTile<Real> t;
  t.key = key;
  t.N = N;
  t.pad = pad;
  t.projection = s.projection;
  t.twist = s.twist;
  const int stride = N + 2 * pad;
  double lo = std::numeric_limits<double>::infinity(), hi = -lo, slope = 0;
  for (int j = -pad; j < N + pad; ++j)
    for (int i = -pad; i < N + pad; ++i) {
      const std::size_t k = g.idx(i + ext, j + ext);
      lo = std::min(lo, g.h[k]);
      hi = std::max(hi, g.h[k]);
      slope = std::max(slope, g.slope[k]);
    }
  // Midrange reference: stored |H| <= (max - min) / 2, the smallest float error for the tile.
  t.heightRef = 0.5 * (lo + hi);
  t.minHeight = lo;
  t.maxHeight = hi;
  t.maxSlopeRad = slope / radiusMeters;
  t.texels.resize(std::size_t(stride) * stride);
  for (int j = -pad; j < N + pad; ++j)
    for (int i = -pad; i < N + pad; ++i) {
      const int gi = i + ext, gj = j + ext;
      const std::size_t k = g.idx(gi, gj);
      double X = 0;
      if (s.twist == TwistMode::FiniteDifference)
        X = 0.25 * ((g.S[g.idx(gi, gj + 1)] - g.S[g.idx(gi, gj - 1)]) +
                    (g.T[g.idx(gi + 1, gj)] - g.T[g.idx(gi - 1, gj)]));
      t.texels[std::size_t(j + pad) * stride + (i + pad)] =
          typename BasicHermiteTile<Real>::Texel(Real(g.h[k] - t.heightRef), Real(g.S[k]),
                                                 Real(g.T[k]), Real(X));
    }
  return t;
}

template BasicHermiteTile<float> bakeTile<float>(const HeightNode&, const TileKey&,
                                                 const TileBakeSettings&, double);
template BasicHermiteTile<double> bakeTile<double>(const HeightNode&, const TileKey&,
                                                   const TileBakeSettings&, double);

}  // namespace regolith::terrain
