#pragma once
// The mesh the stages run on (internal to runPipeline): the caller's feature edges on the validated mesh, and a copy
// remeshed (a mesh of needles and caps, MeshOptions::remesh) or refined (a coarse one, MeshOptions::minTriangles).
#include "tmesh/pipeline.h"

namespace tmesh::detail {

/// Maps the caller's vertex pairs to mesh vertex pairs (repair may have merged or re-indexed vertices); pairs whose
/// vertex the repair removed are dropped. Throws InvalidInput on a pair out of range.
RowMatrixXi mapUserEdges(const Mesh& mesh, const RowMatrixXi& userEdges, int inputVertices);

/// The edge of the equilateral triangles that cover `mesh` in `triangles` triangles (sqrt(3)/4 L^2 each).
double equilateralEdge(const Mesh& mesh, double triangles);

/// The edge length a remeshed copy of `mesh` gets when MeshOptions::remeshEdgeLength is 0 (before the bound by its
/// feature curves).
double automaticRemeshEdgeLength(const Mesh& mesh, const MeshOptions& options);

/// Replaces result.mesh by a remeshed or refined copy where the options ask for one (result.refinement then holds
/// its arrays and origins, and a warning says why) and maps `userEdges` (mesh vertex pairs) onto it.
/// `features`: a feature chain turning by more than its cornerAngleDegrees at a vertex keeps the vertex in place, and
/// the remeshed copy's pieces of low-contrast creases (measured on the input) are its Mesh::lowContrastCreases.
/// `remeshReason`, when not empty, remeshes whatever the policy says, and the warning gives it as the reason.
void prepareMesh(LayoutResult& result, const MeshOptions& options, const FeatureOptions& features,
                 RowMatrixXi& userEdges, const std::string& remeshReason = {});

} // namespace tmesh::detail
