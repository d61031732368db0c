#pragma once
// Feature-preserving isotropic remeshing of a copy (internal to the pipeline's mesh preparation): CAD tessellations
// and other meshes of needles and caps give the cross-field and the parametrization ill-conditioned systems and
// triangles with every corner on a feature curve. CGAL's Polygon Mesh Processing `isotropic_remeshing` (Botsch and
// Kobbelt 2004: split long edges, collapse short ones, flip towards valence 6, tangential relaxation, projection onto
// the input surface) makes triangles of about one edge length while the feature curves stay where they are.
#include "tmesh/eigen.h"

#include <array>
#include <vector>

namespace tmesh::detail {

/// Share of triangles whose smallest angle is below `angleDegrees` (0 for an empty mesh).
double sliverShare(const RowMatrixXd& V, const RowMatrixXi& F, double angleDegrees);

struct RemeshedMesh {
  RowMatrixXd V;
  RowMatrixXi F;
  std::vector<int> faceOrigin;                 ///< #F: the input triangle nearest each triangle's centroid
  std::vector<int> vertexOrigin;               ///< #V: the input vertex at the same position (a kept corner), or -1
  std::vector<std::array<int, 2>> constrained; ///< the pieces of the constrained edges (vertex pairs)
};

/// For each query point, the index of the segment (a vertex pair of V) nearest to it; -1 for all when there is none.
std::vector<int> nearestSegments(const RowMatrixXd& V, const std::vector<std::array<int, 2>>& segments,
                                 const RowMatrixXd& queries);

/// Remeshes the valid, oriented manifold mesh (V, F) towards edges of `edgeLength`. The `constrained` edges (vertex
/// pairs of input edges; boundary edges always are) may be split and collapsed along their chains but not flipped,
/// their vertices slide only along the chains; the `corners` do not move. `iterations` rounds of the four steps.
RemeshedMesh remeshIsotropic(const RowMatrixXd& V, const RowMatrixXi& F,
                             const std::vector<std::array<int, 2>>& constrained, const std::vector<int>& corners,
                             double edgeLength, int iterations);

} // namespace tmesh::detail
