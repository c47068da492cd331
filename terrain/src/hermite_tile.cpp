// Baking Hermite tiles from a height function's analytic gradient (docs/math.md sections 2 and 3).
#include "regolith/terrain/hermite_tile.hpp"

#include <algorithm>
#include <cmath>
#include <limits>

#include <tbb/blocked_range.h>
#include <tbb/enumerable_thread_specific.h>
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
  std::vector<double> h, S, T, slope;  // slope: |grad_S h|^2
  void resize(int m) {
    M = m;
    const std::size_t n = std::size_t(m) * m;
    h.resize(n);
    S.resize(n);
    T.resize(n);
    slope.resize(n);
  }
  std::size_t idx(int gi, int gj) const { return std::size_t(gj) * M + gi; }
};

// Gnomonic plane coordinates and c(u) of the grid's columns (x) or rows (y), computed once.
struct Axis {
  std::vector<double> u, c;
};
Axis axisOf(const TileKey& key, const TileBakeSettings& s, int ext, int M, bool rows, int origin) {
  Axis a;
  for (int g = 0; g < M; ++g) {
    // i / (N - 1), not i * d: the last node lands exactly on s = 1, so the shared edge nodes of
    // neighbouring tiles get identical directions and identical bits. `origin` is the tile node
    // of the grid's first inner node (0 for a whole tile, i0 for a cell).
    const double st = (g - ext + origin) / double(s.N - 1);
    const glm::dvec2 UV = key.projectionCoord(rows ? glm::dvec2(0.0, st) : glm::dvec2(st, 0.0));
    const double U = rows ? UV.y : UV.x;
    a.u.push_back(planeFromProjection(s.projection, U));
    a.c.push_back(planeDerivative(s.projection, a.u.back()));
  }
  return a;
}

// Per-thread buffers for a block of rows, reused from block to block.
struct RowScratch {
  BatchScratch batch;
  std::vector<glm::dvec3> x, wU, wV;
  std::vector<HeightSample> out;
};

// Rows [gj0, gj1) in one batch: small batches waste SIMD lanes on their tails and pay each
// node's per-call work once per row.
void bakeRows(const HeightNode& f, const TileKey& key, const TileBakeSettings& s, const Axis& ax,
              const Axis& ay, int gj0, int gj1, Grid& g, RowScratch& r) {
  const double d = 1.0 / (s.N - 1);
  const double dUds = std::ldexp(1.0, 1 - key.level);
  const std::size_t n = std::size_t(gj1 - gj0) * g.M;
  r.x.resize(n);
  r.wU.resize(n);
  r.wV.resize(n);
  r.out.resize(n);
  std::size_t k = 0;
  const FaceFrame& frame = faceFrame(key.face);
  for (int gj = gj0; gj < gj1; ++gj)
    for (int gi = 0; gi < g.M; ++gi, ++k) {
      const FaceJacobian J = faceTangentsFromPlane(frame, ax.u[gi], ay.u[gj], ax.c[gi], ay.c[gj]);
      r.x[k] = J.w;
      r.wU[k] = J.wU;
      r.wV[k] = J.wV;
    }
  f.evalBatch(r.x.data(), n, r.out.data(), r.batch);
  k = 0;
  for (int gj = gj0; gj < gj1; ++gj)
    for (int gi = 0; gi < g.M; ++gi, ++k) {
      const std::size_t t = g.idx(gi, gj);
      const glm::dvec3 grad = r.out[k].grad;
      g.h[t] = r.out[k].value;
      g.S[t] = d * dUds * glm::dot(grad, r.wU[k]);
      g.T[t] = d * dUds * glm::dot(grad, r.wV[k]);
      const glm::dvec3 gs = grad - glm::dot(grad, r.x[k]) * r.x[k];  // P_T grad = grad_S h
      g.slope[t] = glm::dot(gs, gs);  // squared: one square root per tile, of the maximum
    }
}

// Points per batch of rows: large enough to amortise the per-call work, small enough to stay in
// the core's L2 (about 150 bytes per point in flight).
constexpr int kBatchPoints = 2048;

}  // namespace

struct TileBakeScratch::Impl {
  Grid grid;
  RowScratch rows;                                        // serial bakes
  tbb::enumerable_thread_specific<RowScratch> perThread;  // parallel bakes
  bool busy = false;
};

TileBakeScratch::TileBakeScratch() : impl_(std::make_unique<Impl>()) {}
TileBakeScratch::~TileBakeScratch() = default;

template <class Real>
BasicHermiteTile<Real> bakeTile(const HeightNode& f, const TileKey& key,
                                const TileBakeSettings& s, double radiusMeters) {
  TileBakeScratch scratch;
  return bakeTile<Real>(f, key, s, radiusMeters, scratch);
}

namespace {

// The height function at the tile's centre, (s, t) = (1/2, 1/2), through the batch path.
double centreHeight(const HeightNode& f, const TileKey& key, Projection projection, RowScratch& r) {
  r.x.assign(1, directionFromFace(projection, key.face, key.projectionCoord({0.5, 0.5})));
  r.out.resize(1);
  f.evalBatch(r.x.data(), 1, r.out.data(), r.batch);
  return r.out[0].value;
}

// The nodes [i0, i0 + n) x [j0, j0 + n) of tile `key` (N = s.N) with s.pad nodes of padding, as a
// tile of n nodes per edge: a whole tile for (0, 0, N).
template <class Real>
BasicHermiteTile<Real> bakeNodes(const HeightNode& f, const TileKey& key, const TileBakeSettings& s,
                                 double radiusMeters, TileBakeScratch& scratch, int i0, int j0, int n) {
  s.validate();
  requireAbove("radius", radiusMeters, 0.0);
  TileBakeScratch::Impl& sc = scratch.impl();
  if (sc.busy) throw Error("bakeTile: this scratch is already in use by a running bake");
  struct Busy {
    bool& b;
    ~Busy() { b = false; }
  } busy{sc.busy};
  sc.busy = true;
  const int N = n, pad = s.pad;
  const int ext = pad + (s.twist == TwistMode::FiniteDifference ? 1 : 0);
  Grid& g = sc.grid;
  g.resize(N + 2 * ext);
  const Axis ax = axisOf(key, s, ext, g.M, false, i0), ay = axisOf(key, s, ext, g.M, true, j0);

  const int rowsPerBlock = std::max(1, kBatchPoints / g.M);
  const int blocks = (g.M + rowsPerBlock - 1) / rowsPerBlock;
  auto block = [&](int b, RowScratch& r) {
    bakeRows(f, key, s, ax, ay, b * rowsPerBlock, std::min(g.M, (b + 1) * rowsPerBlock), g, r);
  };
  if (s.threads == 1 || blocks == 1) {
    for (int b = 0; b < blocks; ++b) block(b, sc.rows);
  } else {
    auto run = [&] {
      tbb::parallel_for(tbb::blocked_range<int>(0, blocks, 1), [&](const tbb::blocked_range<int>& r) {
        RowScratch& rs = sc.perThread.local();
        for (int b = r.begin(); b != r.end(); ++b) block(b, rs);
      });
    };
    if (s.threads == 0) {
      run();
    } else {
      tbb::task_arena arena(s.threads);
      arena.execute(run);
    }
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
  // The reference height is the function at the tile's centre: a value any part of the tile can
  // compute without the rest, so a cell baked alone (bakeTileCell) stores the tile's very bits.
  // Stored |H| <= max - min (the midrange would halve that, but needs every node first).
  t.heightRef = centreHeight(f, key, s.projection, sc.rows);
  t.minHeight = lo;
  t.maxHeight = hi;
  t.maxSlopeRad = std::sqrt(slope) / radiusMeters;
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

}  // namespace

template <class Real>
BasicHermiteTile<Real> bakeTile(const HeightNode& f, const TileKey& key,
                                const TileBakeSettings& s, double radiusMeters,
                                TileBakeScratch& scratch) {
  return bakeNodes<Real>(f, key, s, radiusMeters, scratch, 0, 0, s.N);
}

TileCell bakeTileCell(const HeightNode& f, const TileKey& key, const TileBakeSettings& settings,
                      int i0, int j0, double radiusMeters, TileBakeScratch& scratch) {
  settings.validate();
  requireRange("cell column", i0, 0, settings.N - 2);
  requireRange("cell row", j0, 0, settings.N - 2);
  TileBakeSettings s = settings;
  s.pad = 1;       // the Hermite 2x2 reads nodes 0..2 of the cell's 3 x 3 (the far edge: x = 1)
  s.threads = 1;   // 36 evaluations: not worth a task
  TileCell c;
  c.nodes = bakeNodes<float>(f, key, s, radiusMeters, scratch, i0, j0, 2);
  c.i0 = i0;
  c.j0 = j0;
  c.tileN = settings.N;
  return c;
}

template BasicHermiteTile<float> bakeTile<float>(const HeightNode&, const TileKey&,
                                                 const TileBakeSettings&, double);
template BasicHermiteTile<double> bakeTile<double>(const HeightNode&, const TileKey&,
                                                   const TileBakeSettings&, double);
template BasicHermiteTile<float> bakeTile<float>(const HeightNode&, const TileKey&,
                                                 const TileBakeSettings&, double, TileBakeScratch&);
template BasicHermiteTile<double> bakeTile<double>(const HeightNode&, const TileKey&,
                                                   const TileBakeSettings&, double,
                                                   TileBakeScratch&);

}  // namespace regolith::terrain
