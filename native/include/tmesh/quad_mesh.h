#pragma once
/// Extraction of the fine integer-grid quad mesh from the seamless parametrization.
/// Paper: Myles et al. 2010, Section 5.1 ("Implementation"); algorithm after Ebke, Bommes, Campen, Kobbelt 2013,
/// "QEx: Robust quad mesh extraction", with exact (dyadic-quantized) predicates.
///
/// (Interface fixed by the foundation; the extraction stage fills in the implementation.)

#include "tmesh/mesh.h"
#include "tmesh/parametrization.h"

#include <vector>

namespace tmesh {

/// A pure quad mesh on the input surface whose quads are the unit cells of the integer grid.
/// Corner convention: corners 0, 1, 2, 3 of quad q are at (i, j), (i+1, j), (i+1, j+1), (i, j+1) of its cell in the
/// chart of quadFace[q], so side k runs from corner k to corner (k+1) % 4: sides 0 and 2 are u-lines (constant v),
/// sides 1 and 3 are v-lines (constant u); the order is counter-clockwise around the outward normal.
struct QuadMesh {
  RowMatrixXd V;                 ///< #QV by 3 positions on the input surface
  RowMatrixXi Q;                 ///< #Q by 4 corner vertex indices (see the convention above)
  Eigen::VectorXi vertexFace;    ///< #QV: input triangle holding the vertex
  RowMatrixXd vertexBary;        ///< #QV by 3: barycentric coordinates in that triangle (corner order of F)
  Eigen::VectorXi quadFace;      ///< #Q: input triangle whose chart holds the quad's cell (the one holding its centre)
  RowMatrixXi quadCell;          ///< #Q by 2: integer (i, j) of the cell in the chart of quadFace
  RowMatrixXi adjacentQuad;      ///< #Q by 4: quad across side k, -1 on the boundary
  RowMatrixXi adjacentSide;      ///< #Q by 4: side index of this side in the adjacent quad, -1 on the boundary
  RowMatrixXi sideIsFeature;     ///< #Q by 4: 1 if side k lies on a feature curve or the boundary
  Eigen::VectorXi vertexValence; ///< #QV: number of quads around each vertex
  std::vector<int> singularVertices;     ///< quad vertices whose valence is not 4 (interior) / 2 or 3 (boundary)
  std::vector<std::vector<int>> triangleQuads; ///< #F: quads overlapping each input triangle
  Eigen::VectorXi triangleQuad;  ///< #F: quad holding the centroid of each input triangle
  RowMatrixXd triangleCornerInQuad; ///< #F*3 by 2: corner k of triangle f (row 3 f + k) in the local frame of
                                    ///<   triangleQuad[f]: corner 0 of the quad at (0, 0), corner 1 at (1, 0),
                                    ///<   corner 3 at (0, 1); values outside [0, 1] where the triangle leaves the quad
};

/// Fills adjacentQuad, adjacentSide, vertexValence and singularVertices from Q alone (sides matched by their shared
/// vertex pair). A vertex is singular when it has other than 4 quads (interior) or other than 2 quads (boundary:
/// 1 is a convex corner, 3 a concave one). Throws AlgorithmFailure if a side is shared by more than two quads or two
/// neighbours disagree on orientation.
void computeQuadTopology(QuadMesh& quads);

QuadMesh extractQuadMesh(const Mesh& mesh, const Parametrization& param, const Features& features,
                         const ProgressCallback& progress = {});

} // namespace tmesh
