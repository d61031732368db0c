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
  Eigen::VectorXi quadFace;      ///< #Q: input triangle whose chart holds the quad's cell (the one holding its centre);
                                 ///<   for a filled quad the triangle of its corner 0
  RowMatrixXi quadCell;          ///< #Q by 2: integer (i, j) of the cell in the chart of quadFace ((0, 0) for a
                                 ///<   filled quad)
  std::vector<char> isFilledQuad; ///< #Q: 1 for a quad filled into a closed face walk that is no grid cell (see
                                  ///<   filledCells) or into a hole (filledHoles): it has no cell and no chart
  RowMatrixXi adjacentQuad;      ///< #Q by 4: quad across side k, -1 on the boundary
  RowMatrixXi adjacentSide;      ///< #Q by 4: side index of this side in the adjacent quad, -1 on the boundary
  RowMatrixXi sideIsFeature;     ///< #Q by 4: 1 if side k lies on a feature curve or the boundary
  Eigen::VectorXi vertexValence; ///< #QV: number of quads around each vertex
  std::vector<int> singularVertices;     ///< quad vertices whose valence is not 4 (interior) / not 2 (boundary)
  std::vector<std::vector<int>> triangleQuads; ///< #F: quads overlapping each input triangle
  Eigen::VectorXi triangleQuad;  ///< #F: quad holding the centroid of each input triangle (where the centroid's
                                 ///<   cell is no quad or its centre cannot be reached, the nearest of the 8 cells
                                 ///<   around it that is; -1 if none is)
  RowMatrixXd triangleCornerInQuad; ///< #F*3 by 2: corner k of triangle f (row 3 f + k) in the local frame of
                                    ///<   triangleQuad[f]: corner 0 of the quad at (0, 0), corner 1 at (1, 0),
                                    ///<   corner 3 at (0, 1); values outside [0, 1] where the triangle leaves the quad
                                    ///<   (rows stay 0 where triangleQuad is -1)
  int danglingIsoLines = 0;      ///< unit iso-line segments that run into the boundary; the cells they bound are
                                 ///<   dropped (0 when every boundary curve lies on an integer iso-line, as the
                                 ///<   parametrization guarantees)
  int droppedCells = 0;          ///< closed or open face walks that are not quads (cells cut by a dangling iso-line
                                 ///<   or around a parametrization defect); they are left as holes
  int filledCells = 0;           ///< closed face walks of 2 m > 4 half-edges (the double cover of a cell around a
                                 ///<   720-degree branch point off the grid), or of 2 m >= 4 once the spike into a
                                 ///<   cone of 90 degrees is cut off, filled with m - 1 quads, each chord between
                                 ///<   two of its grid points; their triangles stay in the grid quads next to them
                                 ///<   (triangleQuad)
  int filledHoles = 0;           ///< holes the face walks left (cells cut by a boundary off the grid, cells around
                                 ///<   parametrization defects) closed with quads: a strip along the boundary, a ring
                                 ///<   around a boundary loop no grid quad reaches (corners on the boundary that are
                                 ///<   no grid points), or a disk; filled quads too (isFilledQuad)
  int collapsedCells = 0;        ///< face walks around a cone of 90 degrees (a quad vertex of valence 1) that are
                                 ///<   2 half-edges a -> b, b -> a without the spike into the cone (its folded cell):
                                 ///<   no quad, the quads across them meet (the quad mesh closes over it, no hole);
                                 ///<   their triangles are in those quads
  int defectVertices = 0;        ///< interior vertices off the integer grid whose parametric angle is not 360
                                 ///<   degrees (e.g. 720: a branch point the parametrization should not produce)
  int maskedTriangles = 0;       ///< triangles flipped or degenerate in the (quantized) parametrization: left out
                                 ///<   of the grid (no grid point in them, no iso-line through them), so the cells
                                 ///<   around them are holes, which the hole filling closes like any other
};

/// Fills adjacentQuad, adjacentSide, vertexValence and singularVertices from Q alone (sides matched by their shared
/// vertex pair). A vertex is singular when it has other than 4 quads (interior) or other than 2 quads (boundary:
/// 1 is a convex corner, 3 a concave one). Throws AlgorithmFailure if a side is shared by more than two quads or two
/// neighbours disagree on orientation.
void computeQuadTopology(QuadMesh& quads);

/// Extracts the quad mesh of the integer grid of `param` (exactly: quantized uv, integer predicates).
/// Quad corners are the grid points; sides are the unit iso-line segments between them, traced across triangles and
/// seams; boundaries must lie on integer iso-lines (cells they cut are dropped, see danglingIsoLines).
/// @param[in] features  isFeatureEdge (#E, or empty: boundary edges only) sets sideIsFeature
/// Triangles degenerate or flipped after quantization are left out of the grid (QuadMesh::maskedTriangles).
/// Throws InvalidInput if the parametrization is inconsistent (uv not matching the transitions, non-integer
/// translations, a cone vertex off the integer grid).
QuadMesh extractQuadMesh(const Mesh& mesh, const Parametrization& param, const Features& features,
                         const ProgressCallback& progress = {});

} // namespace tmesh
