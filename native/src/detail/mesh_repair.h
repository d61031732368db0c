#pragma once
// Topological repair of a triangle soup into an oriented 2-manifold (internal to buildMesh), the repairs a Blender
// user expects from "Merge by Distance" + "Recalculate Normals" and that CGAL's Polygon Mesh Processing names
// orient_polygon_soup and duplicate_non_manifold_vertices:
//  1. every edge shared by more than two triangles is split into sheets: the triangles are paired greedily by how
//     well they continue each other across the edge (the flattest pairs first), the rest keep the edge as boundary;
//  2. one orientation is propagated over each connected sheet (breadth first across the glued edges), and a component
//     keeps the orientation most of its triangles had; a component on which no orientation exists (a Moebius strip)
//     is an InvalidInput naming two of its triangles;
//  3. every vertex whose corners form several fans across the glued edges (a bowtie, or the end of a split edge) gets
//     one copy per fan.
#include "tmesh/eigen.h"

#include <string>
#include <vector>

namespace tmesh::detail {

/// What repairTopology changed, with the first example of each (indices as passed in).
struct TopologyRepairReport {
  int nonManifoldEdges = 0;                 ///< edges of more than two triangles, split into sheets
  int exampleEdgeA = -1, exampleEdgeB = -1; ///< the first one's vertices
  int reorientedTriangles = 0;              ///< triangles whose corner order was reversed
  int exampleReoriented = -1;               ///< the first one (a row of F)
  int splitVertices = 0;                    ///< vertices with more than one fan
  int addedVertices = 0;                    ///< copies made for the extra fans
  int exampleSplit = -1;                    ///< the first split vertex (an index into V)
  bool changed() const { return nonManifoldEdges || reorientedTriangles || splitVertices; }
};

/// Repairs F (#F by 3 rows of distinct corners, no duplicate triangles) over V in place. New vertices are appended to
/// V; `vertexSource` (#V in, grown) tells for each vertex the caller's vertex it stands for: a copy made for a fan
/// takes the smallest of `cornerSource` (#F*3: the caller's vertex of each corner, before any merge of duplicates) over
/// the fan's corners, so a merge of coincident vertices that made a bowtie is undone with the caller's own ids.
/// `faceName(f)` / `vertexName(v)` give the ids that messages use. Throws InvalidInput on a non-orientable component.
TopologyRepairReport repairTopology(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexSource,
                                    const std::vector<int>& cornerSource, const std::vector<int>& faceNames);

} // namespace tmesh::detail
