// The cube sphere in GLSL: the twin of terrain/src/cube_sphere.cpp (same face table, same tie
// rule X, then Y, then Z on the vector as given, same projections; docs/math.md sections 1 and 4).
#ifndef REGOLITH_CUBE_SPHERE_GLSL
#define REGOLITH_CUBE_SPHERE_GLSL

const float kPi = 3.14159265358979;

// Face table (OpenGL major axis): major, s, t axes.
vec3 faceMajor(int f) {
  return f == 0 ? vec3(1, 0, 0) : f == 1 ? vec3(-1, 0, 0) : f == 2 ? vec3(0, 1, 0)
       : f == 3 ? vec3(0, -1, 0) : f == 4 ? vec3(0, 0, 1) : vec3(0, 0, -1);
}
vec3 faceS(int f) {
  return f == 0 ? vec3(0, 0, -1) : f == 1 ? vec3(0, 0, 1) : f == 5 ? vec3(-1, 0, 0) : vec3(1, 0, 0);
}
vec3 faceT(int f) {
  return f == 2 ? vec3(0, 0, 1) : f == 3 ? vec3(0, 0, -1) : vec3(0, -1, 0);
}

#ifndef REGOLITH_FP32_ONLY
int faceOf(dvec3 d) {
  dvec3 a = abs(d);
  if (a.x >= a.y && a.x >= a.z) return d.x < 0.0 ? 1 : 0;
  if (a.y >= a.z) return d.y < 0.0 ? 3 : 2;
  return d.z < 0.0 ? 5 : 4;
}

const double kPiD = 3.14159265358979323846lf;

// atan in double (GLSL has no double transcendentals) for the face ratio |x| <= 1 (a little
// beyond is fine): reduce by pi/4 and by pi/16 to |x| <= 0.2, then 12 terms of the series
// (the next term is below 2e-19). A float atan would put the tile-local address of a level-24
// tile off by half a tile (its ulp, 6e-8 of the face, is 0.4 m on the Earth).
double atan64(double x) {
  double sgn = x < 0.0 ? -1.0 : 1.0;
  x = abs(x);
  double base = 0.0;
  if (x > 0.41421356237309504880lf) {  // tan(pi/8)
    x = (x - 1.0) / (x + 1.0);          // in (-0.415, 0.415]
    base = 0.25 * kPiD;
  }
  double s2 = x < 0.0 ? -1.0 : 1.0;
  double xs = abs(x), add = 0.0;
  const double c16 = 0.19891236737965800691lf;  // tan(pi/16)
  if (xs > c16) {
    xs = (xs - c16) / (1.0 + xs * c16);
    add = kPiD / 16.0;
  }
  double x2 = xs * xs, term = xs, sum = xs;
  for (int k = 1; k <= 11; ++k) {
    term *= -x2;
    sum += term / double(2 * k + 1);
  }
  return sgn * (base + s2 * (add + sum));
}

// Projection coordinates (U, V) of direction d on face f (d . e_m > 0), in double.
dvec2 projectOntoFace(int f, dvec3 d, int projection) {
  double m = dot(d, dvec3(faceMajor(f)));
  double sc = dot(d, dvec3(faceS(f))), tc = dot(d, dvec3(faceT(f)));
  if (projection == 0) return dvec2(sc / m, tc / m);
  // Equi-angular: U = (4/pi) atan(sc / m) (m > 0 on the face), in double.
  return dvec2(atan64(sc / m), atan64(tc / m)) * (4.0 / kPiD);
}

#endif  // REGOLITH_FP32_ONLY

// Gnomonic plane coordinate u from U, and c(u) = du/dU.
float planeFromProjection(float U, int projection) {
  return projection == 0 ? U : tan(0.25 * kPi * U);
}
float planeDerivative(float u, int projection) {
  return projection == 0 ? 1.0 : 0.25 * kPi * (1.0 + u * u);
}

// Gradient on the unit sphere from h_U, h_V (docs/math.md 4), using the gnomonic (u, v, rho).
vec3 sphereGradientFromFace(int f, vec2 UV, float hU, float hV, int projection) {
  float u = planeFromProjection(UV.x, projection), v = planeFromProjection(UV.y, projection);
  float rho = sqrt(1.0 + u * u + v * v);
  float hu = hU / planeDerivative(u, projection), hv = hV / planeDerivative(v, projection);
  vec3 em = faceMajor(f);
  return rho * (hu * (faceS(f) - u * em) + hv * (faceT(f) - v * em));
}

// Outward unit normal of r(w) w: n ~ r w - grad_S r.
vec3 radialNormal(vec3 w, float r, vec3 gradS) { return normalize(r * w - gradS); }

#endif
