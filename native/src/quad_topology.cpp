#include "tmesh/quad_mesh.h"

#include <unordered_map>

namespace tmesh {

void computeQuadTopology(QuadMesh& quads) {
  const int nq = int(quads.Q.rows());
  const int nv = int(quads.V.rows());
  TMESH_CHECK(quads.Q.cols() == 4 || nq == 0, "quads must be #Q by 4");
  quads.adjacentQuad = RowMatrixXi::Constant(nq, 4, -1);
  quads.adjacentSide = RowMatrixXi::Constant(nq, 4, -1);
  quads.vertexValence = Eigen::VectorXi::Zero(nv);
  std::unordered_map<uint64_t, int> directed; // (a -> b) -> 4 q + k
  directed.reserve(size_t(nq) * 4);
  auto key = [](int a, int b) { return (uint64_t(uint32_t(a)) << 32) | uint32_t(b); };
  for (int q = 0; q < nq; ++q) {
    for (int k = 0; k < 4; ++k) {
      int a = quads.Q(q, k), b = quads.Q(q, (k + 1) % 4);
      TMESH_CHECK(a >= 0 && a < nv && b >= 0 && b < nv, "quad " << q << " has a corner out of range");
      TMESH_CHECK(a != b, "quad " << q << " has a repeated corner");
      auto [it, inserted] = directed.emplace(key(a, b), 4 * q + k);
      TMESH_CHECK(inserted, "quad side " << a << "->" << b << " is used twice in the same direction (quads "
                                         << it->second / 4 << " and " << q << "): non-manifold or inconsistently "
                                         << "oriented quad mesh");
      ++quads.vertexValence[a];
    }
  }
  std::vector<char> onBoundary(nv, 0);
  for (int q = 0; q < nq; ++q) {
    for (int k = 0; k < 4; ++k) {
      int a = quads.Q(q, k), b = quads.Q(q, (k + 1) % 4);
      auto it = directed.find(key(b, a));
      if (it == directed.end()) {
        onBoundary[a] = onBoundary[b] = 1;
        continue;
      }
      quads.adjacentQuad(q, k) = it->second / 4;
      quads.adjacentSide(q, k) = it->second % 4;
    }
  }
  quads.singularVertices.clear();
  for (int v = 0; v < nv; ++v) {
    int val = quads.vertexValence[v];
    if (val == 0) continue;
    if (onBoundary[v] ? val != 2 : val != 4) quads.singularVertices.push_back(v);
  }
}

} // namespace tmesh
