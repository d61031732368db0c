// Rounding (Myles et al. 2010, Section 4): roundWithoutCollapse rounds all integer variables at once in order of
// confidence, avoiding collapsed and flipped triangles; releaseFoldedFeatureEdges frees one edge of every feature
// sector that closes to angle 0 in the unrounded map.
#include "parametrization/rounding.h"

#include <algorithm>
#include <cmath>

namespace tmesh::param {

/// Finds sectors around vertices, bounded by two iso-constrained feature edges, whose parametric angle closes to 0
/// in the solution `wedgeUv`, and marks one bounding edge of each (the one deviating more from the field) in
/// `dropIso`. Returns the number of edges marked.
int releaseFoldedFeatureEdges(const Mesh& mesh, const std::vector<IsoConstraint>& iso, std::vector<char>& dropIso,
                              const std::function<Vec2(int)>& wedgeUv, const std::vector<int>& cornerWedge) {
  const auto& om = mesh.om;
  std::vector<double> deviation(mesh.numEdges(), -1);
  std::vector<int> count(mesh.numVertices(), 0);
  for (const auto& c : iso) {
    deviation[c.edge] = c.deviation;
    ++count[c.p];
    ++count[c.q];
  }
  auto cornerAngle = [&](HalfedgeHandle h) { // parametric angle of face(h) at from(h)
    int f = om.face_handle(h).idx(), k = cornerIndex(mesh, f, om.from_vertex_handle(h).idx());
    Vec2 p = wedgeUv(cornerWedge[3 * f + k]), a = wedgeUv(cornerWedge[3 * f + (k + 1) % 3]),
         b = wedgeUv(cornerWedge[3 * f + (k + 2) % 3]);
    Vec2 da = a - p, db = b - p;
    return std::atan2(da.x() * db.y() - da.y() * db.x(), da.dot(db));
  };
  int released = 0;
  for (int vi = 0; vi < mesh.numVertices(); ++vi) {
    if (count[vi] < 2) continue;
    auto vh = om.vertex_handle(vi);
    // Start at a constrained outgoing halfedge with a face on its left.
    HalfedgeHandle start;
    for (auto h : om.voh_range(vh))
      if (!om.is_boundary(h) && deviation[om.edge_handle(h).idx()] >= 0 && !dropIso[om.edge_handle(h).idx()]) {
        start = h;
        break;
      }
    if (!start.is_valid()) continue;
    HalfedgeHandle h = start;
    double sum = 0;
    int sectorStart = om.edge_handle(start).idx(), guard = 0;
    auto constrained = [&](int e) { return e >= 0 && deviation[e] >= 0 && !dropIso[e]; };
    do {
      sum += cornerAngle(h);
      HalfedgeHandle next = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
      int en = om.edge_handle(next).idx();
      if (om.is_boundary(next)) {
        // The sector ends at the boundary; continue after the boundary gap.
        for (auto hb : om.voh_range(vh))
          if (om.is_boundary(om.opposite_halfedge_handle(hb)) && !om.is_boundary(hb)) next = hb;
        sum = 0;
        sectorStart = om.edge_handle(next).idx();
        if (next == start) break;
      } else if (constrained(en)) {
        if (sum < 0.25 * M_PI && constrained(sectorStart)) {
          int worse = deviation[sectorStart] > deviation[en] ? sectorStart : en;
          dropIso[worse] = 1;
          ++released;
        }
        sum = 0;
        sectorStart = en;
      }
      h = next;
    } while (h != start && ++guard < 1000);
  }
  return released;
}

/// Rounds every roundable free variable to an integer, all at once but in order of confidence (closest to an
/// integer first): the nearest integer unless that makes a triangle whose corners are then fully determined collapse
/// to a line or flip, in which case the other neighbouring integer is tried. Returns the number of variables whose
/// nearest integer was rejected.
int roundWithoutCollapse(const Problem& P, const std::vector<char>& roundable, Eigen::VectorXd& value,
                         std::vector<char>& fixed, const std::vector<double>& preferred) {
  const int nwc = int(P.wedgeExpr.size());
  std::vector<std::vector<int>> usedBy(P.nFree);
  for (int wc = 0; wc < nwc; ++wc)
    for (auto [j, c] : P.wedgeExpr[wc])
      if (roundable[j]) usedBy[j].push_back(wc);
  std::vector<std::vector<int>> wedgeFaces(nwc / 2);
  for (int c = 0; c < 3 * P.nf; ++c) wedgeFaces[P.cornerWedge[c]].push_back(c / 3);
  auto determined = [&](int wc, double& v) {
    v = 0;
    for (auto [j, c] : P.wedgeExpr[wc]) {
      if (!fixed[j]) return false;
      v += c * value[j];
    }
    return true;
  };
  auto collapses = [&](int f) {
    double uv[3][2];
    bool all[2] = {true, true};
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 2; ++c) all[c] = determined(2 * P.cornerWedge[3 * f + k] + c, uv[k][c]) && all[c];
    for (int c = 0; c < 2; ++c)
      if (all[c] && std::abs(uv[0][c] - uv[1][c]) < 1e-9 && std::abs(uv[0][c] - uv[2][c]) < 1e-9) return true;
    // Two corners fully determined at the same point: the edge between them collapses.
    bool point[3];
    for (int k = 0; k < 3; ++k)
      point[k] = determined(2 * P.cornerWedge[3 * f + k], uv[k][0]) && determined(2 * P.cornerWedge[3 * f + k] + 1, uv[k][1]);
    for (int k = 0; k < 3; ++k) {
      int l = (k + 1) % 3;
      if (point[k] && point[l] && std::abs(uv[k][0] - uv[l][0]) < 1e-9 && std::abs(uv[k][1] - uv[l][1]) < 1e-9)
        return true;
    }
    if (all[0] && all[1]) {
      double area = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1]) - (uv[1][1] - uv[0][1]) * (uv[2][0] - uv[0][0]);
      if (area <= 0) return true;
    }
    return false;
  };
  std::vector<int> order;
  for (int i = 0; i < P.nFree; ++i)
    if (roundable[i]) order.push_back(i);
  auto gap = [&](int i) { return std::abs(value[i] - std::round(value[i])); };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return gap(a) < gap(b); });
  std::vector<int> faces;
  int conflicts = 0;
  for (int i : order) {
    const double x = preferred.empty() || std::isnan(preferred[i]) ? value[i] : preferred[i];
    const double nearest = std::round(x), other = x < nearest ? nearest - 1 : nearest + 1;
    faces.clear();
    for (int wc : usedBy[i])
      for (int f : wedgeFaces[wc / 2]) faces.push_back(f);
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    fixed[i] = 1;
    bool done = false;
    for (double candidate : {nearest, other, 2 * nearest - other, 2 * other - nearest}) {
      value[i] = candidate;
      if (std::none_of(faces.begin(), faces.end(), collapses)) {
        done = true;
        if (candidate != nearest) ++conflicts;
        break;
      }
    }
    if (!done) value[i] = nearest; // no better choice: stiffening and the repair deal with it
  }
  return conflicts;
}

} // namespace tmesh::param
