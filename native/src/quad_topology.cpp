#include "tmesh/quad_mesh.h"

#include <sstream>
#include <vector>

namespace tmesh {

void computeQuadTopology(QuadMesh& quads) {
  const int nq = int(quads.Q.rows());
  const int nv = int(quads.V.rows());
  TMESH_CHECK(quads.Q.cols() == 4 || nq == 0, "quads must be #Q by 4");
  quads.adjacentQuad = RowMatrixXi::Constant(nq, 4, -1);
  quads.adjacentSide = RowMatrixXi::Constant(nq, 4, -1);
  quads.vertexValence = Eigen::VectorXi::Zero(nv);
  // The sides leaving each vertex (4 q + k for side k of quad q, from corner k to corner k + 1), in (q, k) order.
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) {
      const int a = quads.Q(q, k), b = quads.Q(q, (k + 1) % 4);
      TMESH_CHECK(a >= 0 && a < nv && b >= 0 && b < nv, "quad " << q << " has a corner out of range");
      TMESH_CHECK(a != b, "quad " << q << " has a repeated corner");
      ++quads.vertexValence[a];
    }
  std::vector<int> begin(size_t(nv) + 1, 0), sides(size_t(nq) * 4);
  for (int v = 0; v < nv; ++v) begin[v + 1] = begin[v] + quads.vertexValence[v];
  std::vector<int> fill(begin.begin(), begin.end() - 1);
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) sides[fill[quads.Q(q, k)]++] = 4 * q + k;
  auto head = [&](int s) { return quads.Q(s / 4, (s % 4 + 1) % 4); };
  // The side a -> b of an earlier quad, or -1.
  auto sameDirection = [&](int s) {
    const int a = quads.Q(s / 4, s % 4), b = head(s);
    for (int i = begin[a]; i < begin[a + 1] && sides[i] < s; ++i)
      if (head(sides[i]) == b) return sides[i];
    return -1;
  };
  // Two traced iso-lines can join the same two grid points (a digon of the map: seen on loose parts of the corpus
  // cycloidal at the whole mesh's scale): a failure of that map (the param stage's finer grid or remeshed copy takes
  // over), not an internal error.
  for (int s = 0; s < 4 * nq; ++s) {
    const int other = sameDirection(s);
    if (other < 0) continue;
    const int a = quads.Q(s / 4, s % 4);
    std::ostringstream os;
    os << "fine quad mesh: the side " << a << "->" << head(s) << " at (" << quads.V.row(a)
       << ") is used twice in the same direction (quads " << other / 4 << " and " << s / 4
       << "): two iso-lines of the parametrization join the same grid points";
    throw AlgorithmFailure(os.str());
  }
  std::vector<char> onBoundary(nv, 0);
  for (int q = 0; q < nq; ++q) {
    for (int k = 0; k < 4; ++k) {
      const int a = quads.Q(q, k), b = quads.Q(q, (k + 1) % 4);
      int twin = -1; // the side b -> a (at most one: no side is used twice)
      for (int i = begin[b]; i < begin[b + 1] && twin < 0; ++i)
        if (head(sides[i]) == a) twin = sides[i];
      if (twin < 0) {
        onBoundary[a] = onBoundary[b] = 1;
        continue;
      }
      quads.adjacentQuad(q, k) = twin / 4;
      quads.adjacentSide(q, k) = twin % 4;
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
