// The cube sphere in GLSL: the twin of terrain/src/cube_sphere.cpp (same face table, same tie
// rule X, then Y, then Z on the vector as given, same projections; MATH.md sections 1 and 4).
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

int faceOf(dvec3 d) {
  dvec3 a = abs(d);
  if (a.x >= a.y && a.x >= a.z) return d.x < 0.0 ? 1 : 0;
  if (a.y >= a.z) return d.y < 0.0 ? 3 : 2;
  return d.z < 0.0 ? 5 : 4;
}

// Projection coordinates (U, V) of direction d on face f (d . e_m > 0), in double.
dvec2 projectOntoFace(int f, dvec3 d, int projection) {
  double m = dot(d, dvec3(faceMajor(f)));
  double sc = dot(d, dvec3(faceS(f))), tc = dot(d, dvec3(faceT(f)));
  if (projection == 0) return dvec2(sc / m, tc / m);
  // Equi-angular: U = (4/pi) atan2(sc, m); atan in float on the ratio is enough below level ~16.
  return dvec2(double(atan(float(sc), float(m))), double(atan(float(tc), float(m)))) * (4.0 / kPi);
}

// Gnomonic plane coordinate u from U, and c(u) = du/dU.
float planeFromProjection(float U, int projection) {
  return projection == 0 ? U : tan(0.25 * kPi * U);
}
float planeDerivative(float u, int projection) {
  return projection == 0 ? 1.0 : 0.25 * kPi * (1.0 + u * u);
}

// Gradient on the unit sphere from h_U, h_V (MATH.md 4), using the gnomonic (u, v, rho).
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
