// Real spherical harmonics with analytic surface gradients (sh.hpp) and the NIfTI reader.
//
// Fully normalised associated Legendre functions with the Condon-Shortley phase,
// Pbar_l^m = sqrt((2l+1)/(4 pi) (l-m)!/(l+m)!) P_l^m(cos theta), by the stable recurrences
//   Pbar_0^0 = 1 / sqrt(4 pi),   Pbar_m^m = -sqrt((2m+1)/(2m)) sin(theta) Pbar_{m-1}^{m-1},
//   Pbar_{m+1}^m = sqrt(2m+3) z Pbar_m^m,
//   Pbar_l^m = a_lm (z Pbar_{l-1}^m - b_lm Pbar_{l-2}^m),
//   a_lm = sqrt((4l^2-1)/(l^2-m^2)),  b_lm = sqrt(((l-1)^2-m^2)/(4(l-1)^2-1)).
// For m >= 1 the same recurrences run on Q_l^m = Pbar_l^m / sin(theta) (finite at the poles), from
// which the derivatives come without dividing by sin(theta):
//   d Pbar_l^m / d theta = l z Q_l^m - sqrt((2l+1)(l^2-m^2)/(2l-1)) Q_{l-1}^m   (m >= 1),
//   d Pbar_l^0 / d theta = sqrt(l(l+1)) Pbar_l^1,
//   (1/sin theta) d/d phi [Pbar_l^m cos(m phi)] = -m Q_l^m sin(m phi), and cos for sin.
// The gradient on the unit sphere is (d f/d theta) e_theta + (1/sin theta)(d f/d phi) e_phi.
#include "regolith/terrain/sh.hpp"

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <memory>
#include <numbers>

#include <nifti2_io.h>

#include "regolith/terrain/body.hpp"
#include "regolith/terrain/cube_sphere.hpp"
#include "regolith/terrain/error.hpp"
#include "regolith/terrain/world.hpp"

namespace regolith::terrain {

const char* toString(ShBasis b) {
  switch (b) {
    case ShBasis::Tournier07: return "tournier07";
    case ShBasis::Descoteaux07: return "descoteaux07";
  }
  return "?";
}

int ShExpansion::orderForCount(std::size_t n) {
  for (int L = 0; L <= kMaxShOrder; L += 2)
    if (std::size_t(count(L)) == n) return L;
  return -1;
}

void ShExpansion::validate() const {
  if (order < 0 || order > kMaxShOrder || order % 2 != 0)
    throw Error("sh: the order must be even and in [0, " + std::to_string(kMaxShOrder) + "], got " +
                std::to_string(order));
  if (coefficients.size() != std::size_t(count(order)))
    throw Error("sh: order " + std::to_string(order) + " needs " + std::to_string(count(order)) +
                " coefficients, got " + std::to_string(coefficients.size()));
  for (double c : coefficients)
    if (!std::isfinite(c)) throw Error("sh: the coefficients must be finite");
}

double ShExpansion::eval(const glm::dvec3& w, glm::dvec3* gradS) const {
  const int L = order;
  const double z = std::clamp(w.z, -1.0, 1.0);
  const double s = std::sqrt(w.x * w.x + w.y * w.y);
  const double phi = std::atan2(w.y, w.x);
  const double cphi = std::cos(phi), sphi = std::sin(phi);
  constexpr double kSqrt2 = std::numbers::sqrt2;
  const double k = (basis == ShBasis::Tournier07 && legacy) ? 1.0 : kSqrt2;
  double f = 0, fTheta = 0, fPhi = 0;  // f, df/dtheta, (1/sin theta) df/dphi
  auto index = [](int l, int m) { return l * (l - 1) / 2 + m + l; };
  // m = 0 column: Pbar_l^0 (its theta derivative, sqrt(l(l+1)) Pbar_l^1, comes with m = 1 below).
  {
    double p2 = 0, p1 = 0.5 / std::sqrt(std::numbers::pi);  // Pbar_{l-2}^0, Pbar_{l-1}^0
    for (int l = 0; l <= L; ++l) {
      double p = p1;  // Pbar_0^0
      if (l == 1) {
        p = std::sqrt(3.0) * z * p1;
      } else if (l >= 2) {
        const double a = std::sqrt((4.0 * l * l - 1.0) / (double(l) * l));
        const double b = std::sqrt((double(l - 1) * (l - 1)) / (4.0 * (l - 1) * (l - 1) - 1.0));
        p = a * (z * p1 - b * p2);
      }
      if (l >= 1) {
        p2 = p1;
        p1 = p;
      }
      if (l % 2 == 0) f += coefficients[std::size_t(index(l, 0))] * p;
    }
  }
  // m >= 1 columns.
  double qmm = 0;  // Q_m^m
  double cm = 1, sm = 0;  // cos(m phi), sin(m phi)
  for (int m = 1; m <= L; ++m) {
    qmm = -std::sqrt((2.0 * m + 1.0) / (2.0 * m)) * (m == 1 ? 0.5 / std::sqrt(std::numbers::pi) : s * qmm);
    const double cn = cm * cphi - sm * sphi, sn = sm * cphi + cm * sphi;
    cm = cn;
    sm = sn;
    double q2 = 0, q1 = 0;  // Q_{l-2}^m, Q_{l-1}^m
    for (int l = m; l <= L; ++l) {
      double q;
      if (l == m) {
        q = qmm;
      } else if (l == m + 1) {
        q = std::sqrt(2.0 * m + 3.0) * z * qmm;
      } else {
        const double a = std::sqrt((4.0 * l * l - 1.0) / (double(l) * l - double(m) * m));
        const double b = std::sqrt((double(l - 1) * (l - 1) - double(m) * m) / (4.0 * (l - 1) * (l - 1) - 1.0));
        q = a * (z * q1 - b * q2);
      }
      if (m == 1 && l % 2 == 0 && l > 0)  // d Pbar_l^0 / d theta = sqrt(l(l+1)) s Q_l^1
        fTheta += coefficients[std::size_t(index(l, 0))] * std::sqrt(double(l) * (l + 1)) * s * q;
      if (l % 2 == 0) {
        const double p = s * q;
        const double dp = l * z * q - std::sqrt((2.0 * l + 1.0) * (double(l) * l - double(m) * m) / (2.0 * l - 1.0)) * q1;
        // The cos(m phi) and sin(m phi) functions' coefficients in this basis.
        double cCos, cSin;
        const double cPos = coefficients[std::size_t(index(l, m))], cNeg = coefficients[std::size_t(index(l, -m))];
        if (basis == ShBasis::Tournier07) {
          cCos = cPos;
          cSin = cNeg;
        } else {
          cSin = cPos;
          cCos = (legacy || m % 2 == 0) ? cNeg : -cNeg;
        }
        cCos *= k;
        cSin *= k;
        f += p * (cCos * cm + cSin * sm);
        fTheta += dp * (cCos * cm + cSin * sm);
        fPhi += m * q * (-cCos * sm + cSin * cm);
      }
      q2 = q1;
      q1 = q;
    }
  }
  if (gradS) {
    const glm::dvec3 eTheta{z * cphi, z * sphi, -s}, ePhi{-sphi, cphi, 0.0};
    *gradS = fTheta * eTheta + fPhi * ePhi;
  }
  return f;
}

namespace {
struct NiftiFree {
  void operator()(nifti_image* p) const { nifti_image_free(p); }
};
using NiftiPtr = std::unique_ptr<nifti_image, NiftiFree>;

NiftiPtr openNifti(const std::string& path, bool data) {
  std::error_code ec;
  if (!std::filesystem::is_regular_file(path, ec))
    throw Error("NIfTI file " + path + ": not found or not a regular file");
  nifti_set_debug_level(0);
  NiftiPtr im(nifti_image_read(path.c_str(), data ? 1 : 0));
  if (!im || (data && !im->data)) throw Error("NIfTI file " + path + ": cannot be read as NIfTI-1 or NIfTI-2");
  if (im->ndim != 4 && !(im->ndim == 5 && im->nt == 1))
    throw Error("NIfTI file " + path + ": a 4-D volume (x, y, z, coefficients) is needed, it has " +
                std::to_string(im->ndim) + " dimensions");
  return im;
}
}  // namespace

std::array<int, 4> niftiShape(const std::string& path) {
  const NiftiPtr im = openNifti(path, false);
  const std::int64_t nt = im->ndim == 5 ? im->nu : im->nt;
  return {int(im->nx), int(im->ny), int(im->nz), int(nt)};
}

std::vector<double> readNiftiVoxel(const std::string& path, const std::array<int, 3>& v) {
  const std::array<int, 4> shape = niftiShape(path);  // checks before the data are read
  if (std::int64_t(shape[0]) * shape[1] * shape[2] * shape[3] > (std::int64_t(1) << 31))
    throw Error("NIfTI file " + path + ": a volume of more than 2^31 values is not read whole");
  for (int a = 0; a < 3; ++a)
    if (v[a] < 0 || v[a] >= shape[a])
      throw Error("NIfTI file " + path + ": voxel (" + std::to_string(v[0]) + ", " + std::to_string(v[1]) +
                  ", " + std::to_string(v[2]) + ") is outside the volume (" + std::to_string(shape[0]) +
                  " x " + std::to_string(shape[1]) + " x " + std::to_string(shape[2]) + ")");
  const NiftiPtr im = openNifti(path, true);
  const std::int64_t nx = im->nx, ny = im->ny, nz = im->nz;
  const double slope = im->scl_slope != 0 && std::isfinite(im->scl_slope) ? im->scl_slope : 1.0;
  const double inter = im->scl_slope != 0 && std::isfinite(im->scl_inter) ? im->scl_inter : 0.0;
  std::vector<double> out(static_cast<std::size_t>(shape[3]));
  for (int t = 0; t < shape[3]; ++t) {
    const std::int64_t i = v[0] + nx * (v[1] + ny * (v[2] + nz * std::int64_t(t)));
    double x;
    switch (im->datatype) {
      case NIFTI_TYPE_FLOAT32: x = static_cast<const float*>(im->data)[i]; break;
      case NIFTI_TYPE_FLOAT64: x = static_cast<const double*>(im->data)[i]; break;
      case NIFTI_TYPE_INT16: x = static_cast<const std::int16_t*>(im->data)[i]; break;
      case NIFTI_TYPE_INT32: x = static_cast<const std::int32_t*>(im->data)[i]; break;
      case NIFTI_TYPE_UINT8: x = static_cast<const std::uint8_t*>(im->data)[i]; break;
      case NIFTI_TYPE_UINT16: x = static_cast<const std::uint16_t*>(im->data)[i]; break;
      default:
        throw Error("NIfTI file " + path + ": voxel data type " + std::to_string(im->datatype) +
                    " is not supported (float32, float64 or integers)");
    }
    out[std::size_t(t)] = slope * x + inter;
  }
  return out;
}

namespace {

// r(w) = offset + scale f(w). Its radius range and slope bound come from a 6 x 128 x 128 grid of
// directions, widened by the largest slope seen times the grid's half diagonal (x 1.5): between
// grid points r cannot go further than that from the nearest sample while the slope stays within
// the bound, and the slope itself is widened by 20 %.
class ShShape final : public BaseShape {
 public:
  ShShape(ShExpansion f, double offset, double scale) : f_(std::move(f)), a_(offset), b_(scale) {
    f_.validate();
    constexpr int n = 128;
    double lo = INFINITY, hi = -INFINITY, g = 0;
    glm::dvec3 wLo{0};
    for (int face = 0; face < 6; ++face)
      for (int j = 0; j < n; ++j)
        for (int i = 0; i < n; ++i) {
          const glm::dvec2 uv{-1.0 + 2.0 * (i + 0.5) / n, -1.0 + 2.0 * (j + 0.5) / n};
          const glm::dvec3 w = directionFromFace(Projection::EquiAngular, face, uv);
          glm::dvec3 gr;
          const double r = radius(w, &gr);
          if (r < lo) {
            lo = r;
            wLo = w;
          }
          hi = std::max(hi, r);
          g = std::max(g, std::sqrt(gr.x * gr.x + gr.y * gr.y + gr.z * gr.z));
        }
    const double lat = std::asin(std::clamp(wLo.z, -1.0, 1.0)) * 180.0 / std::numbers::pi;
    const double lon = std::atan2(wLo.y, wLo.x) * 180.0 / std::numbers::pi;
    auto where = [&] {
      char b[96];
      std::snprintf(b, sizeof b, " near latitude %.2f, longitude %.2f", lat, lon);
      return std::string(b);
    };
    if (!(lo > 0))
      throw Error("shape.type = \"sh\": the radius offset + scale f(w) reaches " + std::to_string(lo) +
                  " m" + where() + "; it must stay above zero everywhere (raise shape.offset)");
    const double halfDiagonal = std::sqrt(2.0) * 0.5 * (std::numbers::pi / 2) / n * 1.2;  // equi-angular cells
    const double pad = 1.5 * g * halfDiagonal;
    if (!(lo - pad > 0))
      throw Error("shape.type = \"sh\": the radius comes within " + std::to_string(pad) + " m of zero" + where() +
                  " (sampled minimum " + std::to_string(lo) + " m); raise shape.offset");
    min_ = lo - pad;
    max_ = hi + pad;
    slope_ = 1.2 * g / min_;
  }
  double radius(const glm::dvec3& w, glm::dvec3* gradS) const override {
    const double v = f_.eval(w, gradS);
    if (gradS) *gradS *= b_;
    return a_ + b_ * v;
  }
  double minRadius() const override { return min_; }
  double maxRadius() const override { return max_; }
  double maxSlope() const override { return slope_; }

 private:
  ShExpansion f_;
  double a_, b_;
  double min_ = 0, max_ = 0, slope_ = 0;
};

}  // namespace

std::unique_ptr<BaseShape> makeShShape(const ShapeDesc& d) {
  return std::make_unique<ShShape>(d.sh, d.shOffset, d.shScale);
}

}  // namespace regolith::terrain
