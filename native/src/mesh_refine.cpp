#include "tmesh/mesh.h"

#include <algorithm>

namespace tmesh {

int MidpointSubdivision::midpoint(int a, int b) const {
  const std::array<int, 3> key{std::min(a, b), std::max(a, b), -1};
  auto it = std::lower_bound(edgeMidpoints.begin(), edgeMidpoints.end(), key);
  return it != edgeMidpoints.end() && (*it)[0] == key[0] && (*it)[1] == key[1] ? (*it)[2] : -1;
}

MidpointSubdivision subdivideMidpoint(const RowMatrixXd& V, const RowMatrixXi& F) {
  MidpointSubdivision out;
  const int nv = int(V.rows()), nf = int(F.rows());
  auto& edges = out.edgeMidpoints;
  edges.reserve(size_t(3) * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      edges.push_back({std::min(a, b), std::max(a, b), -1});
    }
  std::sort(edges.begin(), edges.end());
  edges.erase(std::unique(edges.begin(), edges.end()), edges.end());
  out.V.resize(nv + Eigen::Index(edges.size()), 3);
  out.V.topRows(nv) = V;
  for (size_t i = 0; i < edges.size(); ++i) {
    edges[i][2] = nv + int(i);
    out.V.row(nv + Eigen::Index(i)) = 0.5 * (V.row(edges[i][0]) + V.row(edges[i][1]));
  }
  out.F.resize(4 * Eigen::Index(nf), 3);
  out.parent.resize(size_t(4) * nf);
  for (int f = 0; f < nf; ++f) {
    const int a = F(f, 0), b = F(f, 1), c = F(f, 2);
    const int ab = out.midpoint(a, b), bc = out.midpoint(b, c), ca = out.midpoint(c, a);
    out.F.row(4 * f + 0) << a, ab, ca;
    out.F.row(4 * f + 1) << ab, b, bc;
    out.F.row(4 * f + 2) << ca, bc, c;
    out.F.row(4 * f + 3) << ab, bc, ca;
    for (int i = 0; i < 4; ++i)
      out.parent[size_t(4 * f + i)] = f;
  }
  return out;
}

} // namespace tmesh
