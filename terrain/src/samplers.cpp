// CPU samplers over Hermite tiles: nearest, bilinear, Catmull-Rom bicubic, fast bicubic and
// Hermite 2x2. See samplers.hpp.
#include "regolith/terrain/samplers.hpp"

#include <algorithm>
#include <cmath>

#include "regolith/terrain/hermite.hpp"

namespace regolith::terrain {

const char* toString(SampleMethod m) {
  switch (m) {
    case SampleMethod::Nearest: return "nearest";
    case SampleMethod::Bilinear: return "bilinear";
    case SampleMethod::Bicubic: return "bicubic";
    case SampleMethod::FastBicubic: return "fastbicubic";
    case SampleMethod::Hermite: return "hermite";
  }
  return "?";
}

int requiredPad(SampleMethod m) {
  switch (m) {
    case SampleMethod::Nearest:
    case SampleMethod::Bilinear:
    case SampleMethod::Hermite: return 1;
    case SampleMethod::Bicubic:
    case SampleMethod::FastBicubic: return 2;
  }
  return 2;
}

namespace {

template <class Real>
struct View {
  const BasicHermiteTile<Real>& t;
  double H(int i, int j) const { return double(t.at(i, j).x); }
  int lo() const { return -t.pad; }
  int hi() const { return t.N - 1 + t.pad; }  // last valid node index
};

// Cell index and fraction for a continuous texel coordinate, the cell [i0, i0 + 1] kept inside
// [first, last + 1].
inline void cell(double sigma, int first, int last, int& i0, double& a) {
  const double f = std::floor(sigma);
  i0 = std::clamp(static_cast<int>(f), first, last);
  a = sigma - i0;
}

template <class Real>
double nearest(const View<Real>& v, double x, double y) {
  // floor(x + 1/2): ties round up, the same rule as the shader (samplers.glsl).
  const int i = std::clamp(static_cast<int>(std::floor(x + 0.5)), v.lo(), v.hi());
  const int j = std::clamp(static_cast<int>(std::floor(y + 0.5)), v.lo(), v.hi());
  return v.H(i, j);
}

template <class Real>
double bilinear(const View<Real>& v, double x, double y) {
  int i, j;
  double a, b;
  cell(x, v.lo(), v.hi() - 1, i, a);
  cell(y, v.lo(), v.hi() - 1, j, b);
  const double h0 = v.H(i, j) + a * (v.H(i + 1, j) - v.H(i, j));
  const double h1 = v.H(i, j + 1) + a * (v.H(i + 1, j + 1) - v.H(i, j + 1));
  return h0 + b * (h1 - h0);
}

// Catmull-Rom (Keys a = -0.5) weights for taps at -1, 0, 1, 2.
inline void catmullRom(double a, double w[4]) {
  const double a2 = a * a, a3 = a2 * a;
  w[0] = -0.5 * a3 + a2 - 0.5 * a;
  w[1] = 1.5 * a3 - 2.5 * a2 + 1.0;
  w[2] = -1.5 * a3 + 2.0 * a2 + 0.5 * a;
  w[3] = 0.5 * a3 - 0.5 * a2;
}

template <class Real>
double bicubic(const View<Real>& v, double x, double y) {
  int i, j;
  double a, b, wx[4], wy[4];
  cell(x, v.lo() + 1, v.hi() - 2, i, a);
  cell(y, v.lo() + 1, v.hi() - 2, j, b);
  catmullRom(a, wx);
  catmullRom(b, wy);
  double sum = 0;
  for (int q = 0; q < 4; ++q) {
    double row = 0;
    for (int p = 0; p < 4; ++p) row += wx[p] * v.H(i - 1 + p, j - 1 + q);
    sum += wy[q] * row;
  }
  return sum;
}

// Sigg-Hadwiger "fast bicubic": the cubic B-spline's 4 weights per axis folded into 2 bilinear
// taps (GPU Gems 2, ch. 20). The B-spline is used because its weights are positive: with
// Catmull-Rom weights the two folded taps land inside the central cell and the result is exactly
// bilinear (-w0 + w2 + 2 w3 = alpha). The B-spline approximates (it does not pass through the
// nodes): it trades a smoothed surface for 4 taps.
inline void foldTaps(double a, double& g0, double& g1, double& o0, double& o1) {
  const double a2 = a * a, a3 = a2 * a, m = 1.0 - a;
  const double w0 = m * m * m / 6.0, w1 = (3.0 * a3 - 6.0 * a2 + 4.0) / 6.0,
               w2 = (-3.0 * a3 + 3.0 * a2 + 3.0 * a + 1.0) / 6.0, w3 = a3 / 6.0;
  g0 = w0 + w1;
  g1 = w2 + w3;
  o0 = w1 / g0;  // offset from tap -1 towards tap 0 (g0 >= 2/3 > 0)
  o1 = w3 / g1;  // offset from tap 1 towards tap 2 (g1 >= 1/6 > 0)
}

template <class Real>
double fastBicubic(const View<Real>& v, double x, double y) {
  int i, j;
  double a, b, gx0, gx1, ox0, ox1, gy0, gy1, oy0, oy1;
  cell(x, v.lo() + 1, v.hi() - 2, i, a);
  cell(y, v.lo() + 1, v.hi() - 2, j, b);
  foldTaps(a, gx0, gx1, ox0, ox1);
  foldTaps(b, gy0, gy1, oy0, oy1);
  const double x0 = i - 1 + ox0, x1 = i + 1 + ox1, y0 = j - 1 + oy0, y1 = j + 1 + oy1;
  return gy0 * (gx0 * bilinear(v, x0, y0) + gx1 * bilinear(v, x1, y0)) +
         gy1 * (gx0 * bilinear(v, x0, y1) + gx1 * bilinear(v, x1, y1));
}

template <class Real>
HermiteResult<double> hermite(const BasicHermiteTile<Real>& t, double x, double y) {
  int i, j;
  double a, b;
  cell(x, -t.pad, t.N - 2 + t.pad, i, a);
  cell(y, -t.pad, t.N - 2 + t.pad, j, b);
  // The blend runs in the tile's own precision (float tiles: float, as on the GPU); the texels
  // of the 2x2 footprint are two adjacent pairs in memory.
  const auto* row0 = &t.at(i, j);
  const auto* row1 = row0 + t.stride();
  const HermiteResult<Real> r =
      hermiteBlend<Real>(row0[0], row0[1], row1[0], row1[1], Real(a), Real(b));
  return {double(r.value), double(r.dAlpha), double(r.dBeta)};
}

}  // namespace

template <class Real>
TileSample sampleTile(const BasicHermiteTile<Real>& tile, SampleMethod method, glm::dvec2 st,
                      bool withGradient) {
  st = glm::clamp(st, glm::dvec2(0.0), glm::dvec2(1.0));
  const double n1 = tile.N - 1;
  const double x = st.x * n1, y = st.y * n1;
  TileSample out;
  if (method == SampleMethod::Hermite) {
    const HermiteResult<double> r = hermite(tile, x, y);
    out.height = tile.heightRef + r.value;
    out.hs = r.dAlpha * n1;
    out.ht = r.dBeta * n1;
    return out;
  }
  const View<Real> v{tile};
  auto value = [&](double px, double py) {
    switch (method) {
      case SampleMethod::Nearest: return nearest(v, px, py);
      case SampleMethod::Bilinear: return bilinear(v, px, py);
      case SampleMethod::Bicubic: return bicubic(v, px, py);
      default: return fastBicubic(v, px, py);
    }
  };
  out.height = tile.heightRef + value(x, y);
  if (withGradient) {
    const double e = kFdStepTexels;
    out.hs = (value(x + e, y) - value(x - e, y)) / (2.0 * e) * n1;
    out.ht = (value(x, y + e) - value(x, y - e)) / (2.0 * e) * n1;
  }
  return out;
}

namespace {

SurfaceSample toSurface(const TileKey& key, Projection projection, glm::dvec2 st, const TileSample& ts,
                        double radiusMeters) {
  const glm::dvec2 UV = key.projectionCoord(st);
  const double dsdU = std::ldexp(1.0, key.level - 1);  // h_U = h_s ds/dU
  SurfaceSample out;
  out.height = ts.height;
  out.direction = directionFromFace(projection, key.face, UV);
  out.gradS = sphereGradientFromFace(projection, key.face, UV, ts.hs * dsdU, ts.ht * dsdU);
  out.normal = radialNormal(out.direction, radiusMeters + ts.height, out.gradS);
  return out;
}

}  // namespace

template <class Real>
SurfaceSample sampleSurface(const BasicHermiteTile<Real>& tile, SampleMethod method,
                            glm::dvec2 st, double radiusMeters) {
  st = glm::clamp(st, glm::dvec2(0.0), glm::dvec2(1.0));
  return toSurface(tile.key, tile.projection, st, sampleTile(tile, method, st, true), radiusMeters);
}

glm::ivec2 cellOf(int tileN, glm::dvec2 st) {
  st = glm::clamp(st, glm::dvec2(0.0), glm::dvec2(1.0));
  const double n1 = tileN - 1;
  // The whole tile's cell(x, -pad, N - 2 + pad) picks floor(x) (N - 1 at the far edge, whose
  // blend reads nodes N - 1 and N); the cell starting at N - 2 holds both at its x = 1.
  return {std::clamp(int(std::floor(st.x * n1)), 0, tileN - 2),
          std::clamp(int(std::floor(st.y * n1)), 0, tileN - 2)};
}

TileSample sampleTileCell(const TileCell& c, glm::dvec2 st) {
  st = glm::clamp(st, glm::dvec2(0.0), glm::dvec2(1.0));
  const double n1 = c.tileN - 1;
  // The cell's own (s', t') = tile texel coordinate - (i0, j0), in [0, 1] (N = 2: one cell).
  const glm::dvec2 local(st.x * n1 - c.i0, st.y * n1 - c.j0);
  const TileSample t = sampleTile(c.nodes, SampleMethod::Hermite, local, true);
  return {t.height, t.hs * n1, t.ht * n1};  // d/ds = (N - 1) d/ds'
}

SurfaceSample sampleSurfaceCell(const TileCell& c, glm::dvec2 st, double radiusMeters) {
  st = glm::clamp(st, glm::dvec2(0.0), glm::dvec2(1.0));
  return toSurface(c.nodes.key, c.nodes.projection, st, sampleTileCell(c, st), radiusMeters);
}

template TileSample sampleTile<float>(const BasicHermiteTile<float>&, SampleMethod, glm::dvec2,
                                      bool);
template TileSample sampleTile<double>(const BasicHermiteTile<double>&, SampleMethod, glm::dvec2,
                                       bool);
template SurfaceSample sampleSurface<float>(const BasicHermiteTile<float>&, SampleMethod,
                                            glm::dvec2, double);
template SurfaceSample sampleSurface<double>(const BasicHermiteTile<double>&, SampleMethod,
                                             glm::dvec2, double);

}  // namespace regolith::terrain
