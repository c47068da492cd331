// Scalar reference noise in double, with exact gradients and Hessians.
#include "regolith/terrain/noise.hpp"

#include "regolith/terrain/fbm.hpp"

#include <cmath>

namespace regolith::terrain {

const char* toString(NoiseBasis b) {
  switch (b) {
    case NoiseBasis::Perlin: return "perlin";
    case NoiseBasis::Simplex: return "simplex";
  }
  return "?";
}

LatticePoint splitLattice(const glm::dvec3& p) {
  LatticePoint lp{};
  for (int i = 0; i < 3; ++i) {
    const double c = std::floor(p[i]);
    lp.cell[i] = static_cast<std::int64_t>(c);
    lp.frac[i] = p[i] - c;  // exact (Sterbenz) unless -1/2 < p < 0, where it may round to 1
  }
  return lp;
}

namespace {

inline glm::dvec3 gradient(std::uint32_t h) {
  const unsigned i = h >> 28;
  return {kGradX[i], kGradY[i], kGradZ[i]};
}

// Quintic fade and its first two derivatives.
inline double fade(double t) { return t * t * t * (t * (t * 6.0 - 15.0) + 10.0); }
inline double fade1(double t) { return 30.0 * t * t * (t * (t - 2.0) + 1.0); }
inline double fade2(double t) { return 60.0 * t * (t * (2.0 * t - 3.0) + 1.0); }

}  // namespace

NoiseHessianSample perlinHess(std::uint32_t seed, const LatticePoint& lp) {
  // n = sum_c W_c(f) v_c(f), W_c = prod_k a_k, a_k = u_k or 1 - u_k, v_c = g_c . (f - c).
  double u[3], du[3], ddu[3];
  for (int k = 0; k < 3; ++k) {
    u[k] = fade(lp.frac[k]);
    du[k] = fade1(lp.frac[k]);
    ddu[k] = fade2(lp.frac[k]);
  }
  NoiseHessianSample out;
  for (int c = 0; c < 8; ++c) {
    const int o[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
    const glm::dvec3 g = gradient(latticeHash(seed, lp.cell[0] + o[0], lp.cell[1] + o[1],
                                              lp.cell[2] + o[2]));
    const glm::dvec3 d{lp.frac[0] - o[0], lp.frac[1] - o[1], lp.frac[2] - o[2]};
    const double v = glm::dot(g, d);
    double a[3], da[3], dda[3];
    for (int k = 0; k < 3; ++k) {
      const double sgn = o[k] ? 1.0 : -1.0;
      a[k] = o[k] ? u[k] : 1.0 - u[k];
      da[k] = sgn * du[k];
      dda[k] = sgn * ddu[k];
    }
    const double W = a[0] * a[1] * a[2];
    const glm::dvec3 dW{da[0] * a[1] * a[2], a[0] * da[1] * a[2], a[0] * a[1] * da[2]};
    out.value += W * v;
    out.grad += dW * v + W * g;
    for (int j = 0; j < 3; ++j) {
      for (int k = j; k < 3; ++k) {
        double ddW;
        if (j == k) {
          ddW = dda[j] * a[(j + 1) % 3] * a[(j + 2) % 3];
        } else {
          const int m = 3 - j - k;
          ddW = da[j] * da[k] * a[m];
        }
        const double hjk = ddW * v + dW[j] * g[k] + dW[k] * g[j];
        out.hess[j][k] += hjk;
        if (j != k) out.hess[k][j] += hjk;
      }
    }
  }
  return out;
}

NoiseHessianSample perlinHess(std::uint32_t seed, const glm::dvec3& p) {
  return perlinHess(seed, splitLattice(p));
}

NoiseSample perlinGrad(std::uint32_t seed, const glm::dvec3& p) {
  const LatticePoint lp = splitLattice(p);
  double u[3], du[3];
  for (int k = 0; k < 3; ++k) {
    u[k] = fade(lp.frac[k]);
    du[k] = fade1(lp.frac[k]);
  }
  NoiseSample out;
  for (int c = 0; c < 8; ++c) {
    const int o[3] = {c & 1, (c >> 1) & 1, (c >> 2) & 1};
    const glm::dvec3 g = gradient(latticeHash(seed, lp.cell[0] + o[0], lp.cell[1] + o[1],
                                              lp.cell[2] + o[2]));
    const glm::dvec3 d{lp.frac[0] - o[0], lp.frac[1] - o[1], lp.frac[2] - o[2]};
    const double v = glm::dot(g, d);
    double a[3], da[3];
    for (int k = 0; k < 3; ++k) {
      a[k] = o[k] ? u[k] : 1.0 - u[k];
      da[k] = o[k] ? du[k] : -du[k];
    }
    const double W = a[0] * a[1] * a[2];
    out.value += W * v;
    out.grad += glm::dvec3{da[0] * a[1] * a[2], a[0] * da[1] * a[2], a[0] * a[1] * da[2]} * v +
                W * g;
  }
  return out;
}

double perlin(std::uint32_t seed, const glm::dvec3& p) { return perlinGrad(seed, p).value; }

namespace {

// Simplex lattice split that keeps precision at |p| ~ 1e9: the skewed cell I is an int64 and the
// offset d0 = p - unskew(I) is formed as (p - (I - q)) + r/6 with sum(I) = 6q + r, so the large
// terms cancel exactly in double.
struct SimplexCell {
  std::int64_t cell[3];
  glm::dvec3 d0;
};

SimplexCell simplexSplit(const glm::dvec3& p) {
  constexpr double F3 = 1.0 / 3.0;
  const double s = (p.x + p.y + p.z) * F3;
  SimplexCell sc{};
  for (int k = 0; k < 3; ++k) sc.cell[k] = static_cast<std::int64_t>(std::floor(p[k] + s));
  const std::int64_t sum = sc.cell[0] + sc.cell[1] + sc.cell[2];
  std::int64_t q = sum / 6, r = sum % 6;
  if (r < 0) {
    r += 6;
    q -= 1;
  }
  const double r6 = static_cast<double>(r) / 6.0;
  for (int k = 0; k < 3; ++k) sc.d0[k] = (p[k] - static_cast<double>(sc.cell[k] - q)) + r6;
  return sc;
}

template <bool kHess>
NoiseHessianSample simplexImpl(std::uint32_t seed, const glm::dvec3& p) {
  constexpr double G3 = 1.0 / 6.0;
  const SimplexCell sc = simplexSplit(p);
  const glm::dvec3 d0 = sc.d0;
  // Corner order by sorting the offset components.
  int i1[3] = {0, 0, 0}, i2[3] = {0, 0, 0};
  if (d0.x >= d0.y) {
    if (d0.y >= d0.z) {
      i1[0] = 1; i2[0] = 1; i2[1] = 1;
    } else if (d0.x >= d0.z) {
      i1[0] = 1; i2[0] = 1; i2[2] = 1;
    } else {
      i1[2] = 1; i2[0] = 1; i2[2] = 1;
    }
  } else {
    if (d0.y < d0.z) {
      i1[2] = 1; i2[1] = 1; i2[2] = 1;
    } else if (d0.x < d0.z) {
      i1[1] = 1; i2[1] = 1; i2[2] = 1;
    } else {
      i1[1] = 1; i2[0] = 1; i2[1] = 1;
    }
  }
  const int offs[4][3] = {{0, 0, 0}, {i1[0], i1[1], i1[2]}, {i2[0], i2[1], i2[2]}, {1, 1, 1}};
  NoiseHessianSample out;
  for (int c = 0; c < 4; ++c) {
    const glm::dvec3 o{double(offs[c][0]), double(offs[c][1]), double(offs[c][2])};
    const glm::dvec3 d = d0 - o + (c * G3);
    const double t = kSimplexR2 - glm::dot(d, d);
    if (t <= 0.0) continue;
    const glm::dvec3 g = gradient(latticeHash(seed, sc.cell[0] + offs[c][0],
                                              sc.cell[1] + offs[c][1], sc.cell[2] + offs[c][2]));
    const double gd = glm::dot(g, d);
    const double t2 = t * t, t3 = t2 * t, t4 = t2 * t2;
    out.value += t4 * gd;
    out.grad += -8.0 * t3 * gd * d + t4 * g;
    if constexpr (kHess) {
      for (int j = 0; j < 3; ++j)
        for (int k = 0; k < 3; ++k)
          out.hess[j][k] += 48.0 * t2 * gd * d[j] * d[k] -
                            8.0 * t3 * ((j == k ? gd : 0.0) + d[j] * g[k] + g[j] * d[k]);
    }
  }
  out.value *= kSimplexScale;
  out.grad *= kSimplexScale;
  if constexpr (kHess) out.hess *= kSimplexScale;
  return out;
}

}  // namespace

double simplex(std::uint32_t seed, const glm::dvec3& p) {
  return simplexImpl<false>(seed, p).value;
}
NoiseSample simplexGrad(std::uint32_t seed, const glm::dvec3& p) {
  const auto s = simplexImpl<false>(seed, p);
  return {s.value, s.grad};
}
NoiseHessianSample simplexHess(std::uint32_t seed, const glm::dvec3& p) {
  return simplexImpl<true>(seed, p);
}

NoiseSample noiseGrad(NoiseBasis b, std::uint32_t seed, const glm::dvec3& p) {
  return b == NoiseBasis::Perlin ? perlinGrad(seed, p) : simplexGrad(seed, p);
}
NoiseHessianSample noiseHess(NoiseBasis b, std::uint32_t seed, const glm::dvec3& p) {
  return b == NoiseBasis::Perlin ? perlinHess(seed, p) : simplexHess(seed, p);
}

NoiseSample fbmScalar(const FbmSpec& spec, const glm::dvec3& x) {
  NoiseSample out;
  double k = spec.k0, w = 1.0;
  for (int i = 0; i < spec.octaves; ++i) {
    const NoiseSample n = noiseGrad(spec.basis, octaveSeed(spec.seed, i),
                                    k * x + octaveOffset(spec.seed, i));
    const double wi = octaveWeight(spec, i, w);
    out.value += wi * n.value;
    out.grad += (wi * k) * n.grad;
    k *= spec.lacunarity;
    w *= spec.gain;
  }
  return out;
}

}  // namespace regolith::terrain
