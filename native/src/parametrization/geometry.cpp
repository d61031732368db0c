// Small geometry helpers of the parametrization stage: rotations and angles in a triangle's tangent plane, corner
// lookup, parametric corner angles, and vertex-ring growth (used by the cone unfolding and the release passes).
#include "parametrization/common.h"

#include <cmath>

namespace tmesh::param {

/// x rotated by k quarter turns counter-clockwise around the unit normal n (x in the plane of n).
Vec3 rotateQuarter(Vec3 x, const Vec3& n, int k) {
  for (int i = 0; i < mod4(k); ++i) x = n.cross(x);
  return x;
}

/// Angle from d to x, counter-clockwise around n.
double angleAround(const Vec3& x, const Vec3& d, const Vec3& n) { return std::atan2(d.cross(x).dot(n), d.dot(x)); }

int cornerIndex(const Mesh& mesh, int f, int v) {
  for (int k = 0; k < 3; ++k)
    if (mesh.F(f, k) == v) return k;
  TMESH_CHECK(false, "vertex " << v << " is not a corner of triangle " << f);
  return -1;
}

double signedUvArea(const RowMatrixXd& uv, int f) {
  Vec2 a = uv.row(3 * f).transpose(), b = uv.row(3 * f + 1).transpose(), c = uv.row(3 * f + 2).transpose();
  Vec2 e1 = b - a, e2 = c - a;
  return 0.5 * (e1.x() * e2.y() - e1.y() * e2.x());
}

/// The parametric corner angles of a triangle with corners p[0..2] in (u, v).
std::array<double, 3> cornerAngles(const std::array<Vec2, 3>& p) {
  std::array<double, 3> angle;
  for (int k = 0; k < 3; ++k) {
    const Vec2 x = p[(k + 1) % 3] - p[k], y = p[(k + 2) % 3] - p[k];
    angle[k] = std::atan2(x.x() * y.y() - x.y() * y.x(), x.dot(y));
  }
  return angle;
}

/// Adds the parametric corner angles of triangle f, corners p[0..2] in (u, v), to the angle sums of its vertices.
void addCornerAngles(const Mesh& mesh, int f, const std::array<Vec2, 3>& p, std::vector<double>& sum) {
  const std::array<double, 3> angle = cornerAngles(p);
  for (int k = 0; k < 3; ++k) sum[mesh.F(f, k)] += angle[k];
}

/// Marks the vertices within `rings` rings of the marked set; `front` lists the marked vertices to grow from.
void growVertexRings(const Mesh& mesh, std::vector<char>& marked, std::vector<int> front, int rings) {
  for (int r = 0; r < rings && !front.empty(); ++r) {
    std::vector<int> next;
    for (int v : front)
      for (auto w : mesh.om.vv_range(mesh.om.vertex_handle(v)))
        if (!marked[w.idx()]) marked[w.idx()] = 1, next.push_back(w.idx());
    front.swap(next);
  }
}

} // namespace tmesh::param
