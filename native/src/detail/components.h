#pragma once
// Loose parts (internal to the pipeline): a mesh of several edge-connected components is laid out one component at a
// time, and the parts' results are merged into one LayoutResult whose ids run part after part.
#include "tmesh/pipeline.h"

#include <vector>

namespace tmesh::detail {

/// The triangles of each edge-connected component of `mesh` (ascending), largest first; components of equal size in
/// the order of their lowest vertex position (x, then y, then z), so that the order does not depend on the indexing.
std::vector<std::vector<int>> meshComponents(const Mesh& mesh);

/// The part's input arrays: the component's vertices in the order its triangles first use them, and its triangles.
/// `userEdges` (mesh vertex pairs) is narrowed to the edges inside the component. Fills the caller ids of `part`.
void componentArrays(const Mesh& mesh, const std::vector<int>& faces, const RowMatrixXi& userEdges, ComponentPart& part,
                     RowMatrixXd& V, RowMatrixXi& F, RowMatrixXi& partEdges);

/// Merges whole.parts into the outputs of `whole` (mesh, refinement, every stage output, stats and warnings).
/// Throws the first part's error when no part was laid out.
void mergeParts(LayoutResult& whole, const MeshOptions& meshOptions);

} // namespace tmesh::detail
