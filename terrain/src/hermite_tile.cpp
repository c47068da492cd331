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
#include "tile_simd.hpp"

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
  std::vector<glm::dvec3> x;
  std::vector<double> invRho;
  std::vector<HeightSample> out;
};

// Rows [gj0, gj1) in one batch: small batches waste SIMD lanes on their tails and pay each
// node's per-call work once per row. The directions and the projection of the gradient onto the
// face tangents run in SIMD lanes (tile_simd.hpp), one row at a time.
void bakeRows(const HeightNode& f, const TileKey& key, const TileBakeSettings& s, const Axis& ax,
              const Axis& ay, int gj0, int gj1, Grid& g, RowScratch& r) {
  const double d = 1.0 / (s.N - 1);
  const double dUds = std::ldexp(1.0, 1 - key.level);
  const std::size_t M = std::size_t(g.M);
  const std::size_t n = std::size_t(gj1 - gj0) * M;
  r.x.resize(n);
  r.invRho.resize(n);
  r.out.resize(n);
  const FaceFrame& frame = faceFrame(key.face);
  for (int gj = gj0; gj < gj1; ++gj) {
    const std::size_t k = std::size_t(gj - gj0) * M;
    simd::tileRowDirections(frame, ax.u.data(), ay.u[gj], M, r.x.data() + k, r.invRho.data() + k);
  }
  f.evalBatch(r.x.data(), n, r.out.data(), r.batch);
  for (int gj = gj0; gj < gj1; ++gj) {
    const std::size_t k = std::size_t(gj - gj0) * M, t = g.idx(0, gj);
    // S = d (dU/ds) grad . w_U: the derivatives per tile step (docs/math.md section 3).
    simd::tileRowDerivatives(frame, ax.u.data(), ax.c.data(), ay.u[gj], ay.c[gj],
                             r.invRho.data() + k, d * dUds, r.out.data() + k, M, &g.h[t], &g.S[t],
                             &g.T[t], &g.slope[t]);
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

// The height range and the largest squared slope of some stored rows.
struct PackedRange {
  double lo = std::numeric_limits<double>::infinity(), hi = -lo, slope = 0;
};

// The stored rows [j0, j1) (j from -pad) of the evaluated grid as texels: the value relative to
// ref, S, T and the twist (the symmetrised difference of the neighbouring nodes' S and T when
// fdTwist; the grid then has one more ring than the padding).
template <class Real>
PackedRange packRows(const Grid& g, int N, int pad, int ext, bool fdTwist, double ref, int j0,
                     int j1, typename BasicHermiteTile<Real>::Texel* texels) {
  using Texel = typename BasicHermiteTile<Real>::Texel;
  const int stride = N + 2 * pad;
  PackedRange r;
  for (int j = j0; j < j1; ++j) {
    const std::size_t k0 = g.idx(ext - pad, j + ext);
    const double* h = &g.h[k0];
    const double* S = &g.S[k0];
    const double* T = &g.T[k0];
    const double* sl = &g.slope[k0];
    const double* Sn = fdTwist ? S + g.M : S;  // row j + 1
    const double* Ss = fdTwist ? S - g.M : S;  // row j - 1
    const double* Te = fdTwist ? T + 1 : T;    // column i + 1
    const double* Tw = fdTwist ? T - 1 : T;    // column i - 1
    Texel* out = texels + std::size_t(j + pad) * stride;
    for (int i = 0; i < stride; ++i) {
      r.lo = std::min(r.lo, h[i]);
      r.hi = std::max(r.hi, h[i]);
      r.slope = std::max(r.slope, sl[i]);
      const double X = fdTwist ? 0.25 * ((Sn[i] - Ss[i]) + (Te[i] - Tw[i])) : 0.0;
      out[i] = Texel(Real(h[i] - ref), Real(S[i]), Real(T[i]), Real(X));
    }
  }
  return r;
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

  BasicHermiteTile<Real> t;
  t.key = key;
  t.N = N;
  t.pad = pad;
  t.projection = s.projection;
  t.twist = s.twist;
  // The reference height is the function at the tile's centre: a value any part of the tile can
  // compute without the rest, so a cell baked alone (bakeTileCell) stores the tile's very bits.
  // Stored |H| <= max - min (the midrange would halve that, but needs every node first).
  t.heightRef = centreHeight(f, key, s.projection, sc.rows);
  const int stride = N + 2 * pad;
  t.texels.resize(std::size_t(stride) * stride);

  // Two passes over blocks of rows: evaluate the grid, then pack the stored rows (the twist reads
  // the neighbouring rows, which another block may evaluate).
  const int rowsPerBlock = std::max(1, kBatchPoints / g.M);
  const int blocks = (g.M + rowsPerBlock - 1) / rowsPerBlock;
  auto block = [&](int b, RowScratch& r) {
    bakeRows(f, key, s, ax, ay, b * rowsPerBlock, std::min(g.M, (b + 1) * rowsPerBlock), g, r);
  };
  const int packRowsPerBlock = std::max(1, kBatchPoints / stride);
  const int packBlocks = (stride + packRowsPerBlock - 1) / packRowsPerBlock;
  std::vector<PackedRange> ranges(static_cast<std::size_t>(packBlocks));
  auto pack = [&](int b) {
    const int r0 = -pad + b * packRowsPerBlock, r1 = std::min(N + pad, r0 + packRowsPerBlock);
    ranges[std::size_t(b)] = packRows<Real>(g, N, pad, ext, s.twist == TwistMode::FiniteDifference,
                                            t.heightRef, r0, r1, t.texels.data());
  };
  if (s.threads == 1 || blocks == 1) {
    for (int b = 0; b < blocks; ++b) block(b, sc.rows);
    for (int b = 0; b < packBlocks; ++b) pack(b);
  } else {
    auto run = [&] {
      tbb::parallel_for(tbb::blocked_range<int>(0, blocks, 1), [&](const tbb::blocked_range<int>& r) {
        RowScratch& rs = sc.perThread.local();
        for (int b = r.begin(); b != r.end(); ++b) block(b, rs);
      });
      tbb::parallel_for(tbb::blocked_range<int>(0, packBlocks, 1),
                        [&](const tbb::blocked_range<int>& r) {
                          for (int b = r.begin(); b != r.end(); ++b) pack(b);
                        });
    };
    if (s.threads == 0) {
      run();
    } else {
      tbb::task_arena arena(s.threads);
      arena.execute(run);
    }
  }

  double lo = std::numeric_limits<double>::infinity(), hi = -lo, slope = 0;
  for (const PackedRange& r : ranges) {
    lo = std::min(lo, r.lo);
    hi = std::max(hi, r.hi);
    slope = std::max(slope, r.slope);
  }
  t.minHeight = lo;
  t.maxHeight = hi;
  t.maxSlopeRad = std::sqrt(slope) / radiusMeters;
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
