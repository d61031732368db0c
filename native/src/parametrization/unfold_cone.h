#pragma once
// The cone unfolding of the parametrization (step 4d of the outline in solve_attempt.cpp): a new layout of the disk
// around a cone whose triangles are positive but whose angle sum is off by whole turns (a branch point).
#include "parametrization/weighted_solver.h"

namespace tmesh::param {

/// Global -> local index maps over the vertices, triangles and edges of the mesh for the disks of unfoldCone: -1
/// outside the disk; every entry set is reset before the next disk, so one allocation serves all cones.
struct DiskIndex {
  std::vector<int> vertex, face, edge;
  /// The triangles with det J < minDet of the current map, ascending (after the first unfoldCone; kept up to date by
  /// it), so that the untangler's region needs no pass over the mesh.
  bool badKnown = false;
  std::vector<int> bad;
  explicit DiskIndex(const Mesh& mesh)
      : vertex(mesh.numVertices(), -1), face(mesh.numFaces(), -1), edge(mesh.numEdges(), -1) {}
};

/// Lays out again the disk around the fold cone c (a cone whose triangles are all positive but whose angle sum is off
/// by whole turns, next to a regular vertex `isFold` marks with the opposite error). A branch point cannot be removed
/// by a deformation that keeps the triangles positive, so the interior is re-initialized: in the smallest disk of
/// 2..maxRings vertex rings around c (and its folded neighbours) whose boundary winds around c by the cone angle,
/// the interior is embedded by Tutte's method in the plane of w = z^(2 pi / cone angle) (z around c, the boundary on
/// the unit circle at its angles around c, made monotone), a Moebius map of the disk takes c to w = 0, and the radii
/// are stretched to the boundary's; then the untangler smooths the result with a small epsilon, so that the barrier
/// keeps this unbranched start. Triangles touching another cone stay out of the disk (the transitions around that cone
/// would move c's image). Kept only with fewer bad triangles, or as many and fewer fold vertices. Returns whether kept.
/// Works on the disk only (`index` maps it, and keeps the map's bad triangles for the untangler's region): beyond the
/// disk it copies and compares the unknowns (no Jacobians of the whole map after the first call).
bool unfoldCone(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow, Eigen::VectorXd& x,
                const Eigen::VectorXd& value, const Eigen::VectorXi& quarter, const std::vector<char>& isFold, int c,
                int maxRings, double minDet, DiskIndex& index, const ProgressCallback& progress);

} // namespace tmesh::param
