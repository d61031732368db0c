#pragma once
// Steps 1-2 of the parametrization (Myles et al. 2010, Section 4): matchings of the facet field, vertex indices,
// merging of close singularities, the dual spanning tree with its combing, and the pruned primal cut.
#include "parametrization/common.h"

namespace tmesh::param {

struct CutGraph {
  std::vector<Vec3> normal;     // #F unit normals
  std::vector<Vec3> dir;        // #F faceDir projected and normalized
  std::vector<int> matching;    // #E: transport of dir_A across the edge ~ R^m dir_B (interior edges)
  std::vector<int> comb;        // #F
  std::vector<Vec3> u, v;       // #F combed frame (u = target of grad u / h, v = n x u)
  std::vector<char> isTree;     // #E dual spanning tree edges
  std::vector<char> isCut;      // #E
  std::vector<int> rotation;    // #E: combed matching (uv_B = R^rotation uv_A + t); 0 off the cut
  Eigen::VectorXi quarter;      // #V index * 4 at interior vertices
  std::vector<char> isSingular; // #V
  std::vector<std::array<int, 2>> merges; // (kept, removed) singular vertex pairs (mergeCloseSingularities)
  std::vector<std::array<int, 2>> featureMoves; // (feature vertex, cone) moved onto feature curves
};

/// Matchings, indices (merged by mergeCloseSingularities when asked), combing and the cut of the facet field faceDir.
CutGraph buildCutGraph(const Mesh& mesh, const RowMatrixXd& faceDir, const std::vector<char>& isFeatureEdge,
                       bool mergeClose, double onto, const std::vector<std::array<int, 2>>& moves);

} // namespace tmesh::param
