#include "detail/components.h"

#include "detail/union_find.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <numeric>
#include <tuple>

namespace tmesh::detail {

std::vector<std::vector<int>> meshComponents(const Mesh& mesh) {
  const auto& om = mesh.om;
  UnionFind uf(size_t(mesh.numFaces()));
  for (auto e : om.edges()) {
    if (om.is_boundary(e)) continue;
    uf.unite(om.face_handle(om.halfedge_handle(e, 0)).idx(), om.face_handle(om.halfedge_handle(e, 1)).idx());
  }
  std::vector<int> slot(size_t(mesh.numFaces()), -1);
  std::vector<std::vector<int>> components;
  for (int f = 0; f < mesh.numFaces(); ++f) {
    const int r = uf.find(f);
    if (slot[r] < 0) slot[r] = int(components.size()), components.emplace_back();
    components[slot[r]].push_back(f);
  }
  // Largest first; equal sizes by their lowest corner position, so that the order is the geometry's.
  using Key = std::tuple<int, double, double, double>;
  std::vector<Key> key;
  for (const auto& c : components) {
    std::array<double, 3> low{{INFINITY, INFINITY, INFINITY}};
    for (int f : c)
      for (int k = 0; k < 3; ++k) {
        const auto p = mesh.V.row(mesh.F(f, k));
        low = std::min(low, std::array<double, 3>{{p(0), p(1), p(2)}});
      }
    key.emplace_back(-int(c.size()), low[0], low[1], low[2]);
  }
  std::vector<size_t> order(components.size());
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](size_t a, size_t b) { return key[a] < key[b]; });
  std::vector<std::vector<int>> sorted;
  for (size_t i : order)
    sorted.push_back(std::move(components[i]));
  return sorted;
}

void componentArrays(const Mesh& mesh, const std::vector<int>& faces, const RowMatrixXi& userEdges, ComponentPart& part,
                     RowMatrixXd& V, RowMatrixXi& F, RowMatrixXi& partEdges) {
  std::vector<int> local(size_t(mesh.numVertices()), -1);
  std::vector<int> vertices;
  F.resize(Eigen::Index(faces.size()), 3);
  for (size_t i = 0; i < faces.size(); ++i)
    for (int k = 0; k < 3; ++k) {
      const int v = mesh.F(faces[i], k);
      if (local[v] < 0) local[v] = int(vertices.size()), vertices.push_back(v);
      F(Eigen::Index(i), k) = local[v];
    }
  V.resize(Eigen::Index(vertices.size()), 3);
  part.callerVertices.clear();
  for (size_t i = 0; i < vertices.size(); ++i) {
    V.row(Eigen::Index(i)) = mesh.V.row(vertices[i]);
    part.callerVertices.push_back(mesh.vertexOrigin[vertices[i]]);
  }
  part.callerTriangles.clear();
  for (int f : faces)
    part.callerTriangles.push_back(mesh.faceOrigin[f]);
  std::vector<std::array<int, 2>> inside;
  for (int r = 0; r < userEdges.rows(); ++r) {
    const int a = local[userEdges(r, 0)], b = local[userEdges(r, 1)];
    if (a >= 0 && b >= 0) inside.push_back({a, b});
  }
  partEdges.resize(Eigen::Index(inside.size()), 2);
  for (size_t i = 0; i < inside.size(); ++i)
    partEdges.row(Eigen::Index(i)) << inside[i][0], inside[i][1];
  part.V = V;
  part.F = F;
}

namespace {

/// Where one part's elements start in the merged arrays.
struct Offsets {
  int vertex = 0, face = 0, quad = 0, quadVertex = 0, tvertex = 0, tedge = 0, patch = 0, controlPoint = 0,
      previewVertex = 0;
  std::vector<int> edge; ///< part mesh edge -> merged mesh edge
};

/// The rows of `src` (or `rows` rows of zeros where the part has no such output) appended to `dst`.
template <typename M> void appendRows(M& dst, const M* src, Eigen::Index rows, Eigen::Index cols) {
  const Eigen::Index r = dst.rows();
  dst.conservativeResize(r + rows, cols);
  if (src && src->rows() == rows)
    dst.bottomRows(rows) = *src;
  else
    dst.bottomRows(rows).setZero();
}

template <typename T>
void appendVector(std::vector<T>& dst, const std::vector<T>* src, size_t count, T filler, T offset = T()) {
  for (size_t i = 0; i < count; ++i) {
    if (!src || src->size() != count)
      dst.push_back(filler);
    else
      dst.push_back((*src)[i] + offset);
  }
}

/// Per-edge values of a part moved to the merged edges.
template <typename T> void scatterEdges(std::vector<T>& dst, const std::vector<T>* src, const Offsets& o) {
  if (!src) return;
  for (size_t e = 0; e < src->size() && e < o.edge.size(); ++e)
    dst[size_t(o.edge[e])] = (*src)[e];
}

int shift(int id, int offset) {
  return id >= 0 ? id + offset : id;
}

void mergeFeatures(Features& out, const Features* p, const Mesh& pm, const Offsets& o) {
  const size_t nv = size_t(pm.numVertices());
  scatterEdges(out.isFeatureEdge, p ? &p->isFeatureEdge : nullptr, o);
  if (p)
    for (int e : p->featureEdges)
      out.featureEdges.push_back(o.edge[size_t(e)]);
  appendVector(out.isFeatureCorner, p ? &p->isFeatureCorner : nullptr, nv, char(0));
  appendVector(out.featureDegree, p ? &p->featureDegree : nullptr, nv, 0);
  appendRows(out.principalMin, p ? &p->principalMin : nullptr, Eigen::Index(nv), 3);
  appendRows(out.principalMax, p ? &p->principalMax : nullptr, Eigen::Index(nv), 3);
  appendRows(out.curvatureMin, p ? &p->curvatureMin : nullptr, Eigen::Index(nv), 1);
  appendRows(out.curvatureMax, p ? &p->curvatureMax : nullptr, Eigen::Index(nv), 1);
  appendRows(out.vertexNormal, p ? &p->vertexNormal : nullptr, Eigen::Index(nv), 3);
  appendVector(out.isSalient, p ? &p->isSalient : nullptr, nv, char(0));
  appendVector(out.ridgeType, p ? &p->ridgeType : nullptr, nv, char(0));
  appendRows(out.ridgeStrength, p ? &p->ridgeStrength : nullptr, Eigen::Index(nv), 1);
  appendRows(out.salientDirection, p ? &p->salientDirection : nullptr, Eigen::Index(nv), 3);
  if (!p) return;
  out.curvatureSmoothingLength = std::max(out.curvatureSmoothingLength, p->curvatureSmoothingLength);
  out.sharpEdgeCount += p->sharpEdgeCount;
  out.droppedSharpEdges += p->droppedSharpEdges;
  out.lowContrastSharpEdges += p->lowContrastSharpEdges;
  out.userEdgeCount += p->userEdgeCount;
}

void mergeField(CrossField& out, const CrossField* p, const Mesh& pm, const Offsets& o) {
  const Eigen::Index nv = pm.numVertices(), nf = pm.numFaces();
  appendRows(out.vertexFrameX, p ? &p->vertexFrameX : nullptr, nv, 3);
  appendRows(out.vertexNormal, p ? &p->vertexNormal : nullptr, nv, 3);
  appendRows(out.vertexAngle, p ? &p->vertexAngle : nullptr, nv, 1);
  appendRows(out.vertexDir, p ? &p->vertexDir : nullptr, nv, 3);
  scatterEdges(out.edgeMatching, p ? &p->edgeMatching : nullptr, o);
  appendRows(out.faceDir, p ? &p->faceDir : nullptr, nf, 3);
  appendVector(out.vertexFixed, p ? &p->vertexFixed : nullptr, size_t(nv), char(0));
  for (Eigen::Index f = 0; f < nf; ++f) {
    const int e = p && size_t(f) < p->faceFeatureEdge.size() ? p->faceFeatureEdge[size_t(f)] : -1;
    out.faceFeatureEdge.push_back(e >= 0 ? o.edge[size_t(e)] : -1);
  }
  appendRows(out.vertexQuarterIndex, p ? &p->vertexQuarterIndex : nullptr, nv, 1);
  if (!p) return;
  for (Singularity s : p->singularities)
    s.vertex += o.vertex, out.singularities.push_back(s);
  out.indexSum += p->indexSum;
  out.unconstrainedComponents += p->unconstrainedComponents;
  out.smoothnessEnergy += p->smoothnessEnergy;
}

void mergeParam(Parametrization& out, const Parametrization* p, const Mesh& pm, const Offsets& o, bool first) {
  const Eigen::Index nv = pm.numVertices(), nf = pm.numFaces();
  appendRows(out.uv, p ? &p->uv : nullptr, 3 * nf, 2);
  appendVector(out.faceCombing, p ? &p->faceCombing : nullptr, size_t(nf), 0);
  appendRows(out.vertexQuarterIndex, p ? &p->vertexQuarterIndex : nullptr, nv, 1);
  if (!p) return;
  scatterEdges(out.isCutEdge, &p->isCutEdge, o);
  scatterEdges(out.edgeRotation, &p->edgeRotation, o);
  scatterEdges(out.isReleasedFeatureEdge, &p->isReleasedFeatureEdge, o);
  for (size_t e = 0; e < o.edge.size() && Eigen::Index(e) < p->edgeTranslation.rows(); ++e)
    out.edgeTranslation.row(o.edge[e]) = p->edgeTranslation.row(Eigen::Index(e));
  for (auto m : p->singularityMerges)
    out.singularityMerges.push_back({m[0] + o.vertex, m[1] + o.vertex});
  for (int v : p->singularVertices)
    out.singularVertices.push_back(v + o.vertex);
  for (auto m : p->featureConeMoves)
    out.featureConeMoves.push_back({m[0] + o.vertex, m[1] + o.vertex});
  if (first) out.scale = p->scale, out.setup = p->setup;
  out.stiffeningIterations = std::max(out.stiffeningIterations, p->stiffeningIterations);
  out.iterationSeconds.insert(out.iterationSeconds.end(), p->iterationSeconds.begin(), p->iterationSeconds.end());
  out.iterationBadTriangles.insert(out.iterationBadTriangles.end(), p->iterationBadTriangles.begin(),
                                   p->iterationBadTriangles.end());
  out.flippedTriangles += p->flippedTriangles;
  out.cutEdges += p->cutEdges;
  out.cutSegments += p->cutSegments;
  out.freeTranslations += p->freeTranslations;
  out.unalignedFeatureEdges += p->unalignedFeatureEdges;
  out.foldedFeatureEdges += p->foldedFeatureEdges;
  out.releasedFeatureEdges += p->releasedFeatureEdges;
  out.releasePasses += p->releasePasses;
  out.foldMoves += p->foldMoves;
  out.roundingConflicts += p->roundingConflicts;
  out.flipsBeforeRepair += p->flipsBeforeRepair;
  out.degenerateBeforeRepair += p->degenerateBeforeRepair;
  out.degenerateTriangles += p->degenerateTriangles;
  out.angleDefectVertices += p->angleDefectVertices;
  out.repairIterations += p->repairIterations;
  out.unfoldedCones += p->unfoldedCones;
  out.extraConstraints += p->extraConstraints;
  out.redundantConstraints += p->redundantConstraints;
  out.conesMovedOntoFeatures = out.conesMovedOntoFeatures || p->conesMovedOntoFeatures;
  out.repairedAtPlateau = out.repairedAtPlateau || p->repairedAtPlateau;
  out.repairSeconds += p->repairSeconds;
  out.totalSeconds += p->totalSeconds;
  out.integerResidual = std::max(out.integerResidual, p->integerResidual);
  out.featureResidual = std::max(out.featureResidual, p->featureResidual);
  out.continuousEnergy = std::max(out.continuousEnergy, p->continuousEnergy);
  out.finalEnergy = std::max(out.finalEnergy, p->finalEnergy);
  out.warnings.insert(out.warnings.end(), p->warnings.begin(), p->warnings.end());
  out.attempts.insert(out.attempts.end(), p->attempts.begin(), p->attempts.end());
}

/// Quads of a part appended (a part without quads adds nothing but its triangles' empty entries).
void mergeQuads(QuadMesh& out, const QuadMesh* q, const Mesh& pm, const Offsets& o) {
  const Eigen::Index nf = pm.numFaces();
  if (q) {
    const Eigen::Index nq = q->Q.rows(), nqv = q->V.rows();
    appendRows(out.V, &q->V, nqv, 3);
    RowMatrixXi Q = q->Q.array() + o.quadVertex;
    appendRows(out.Q, &Q, nq, 4);
    Eigen::VectorXi vf = q->vertexFace.array() + o.face, qf = q->quadFace.array() + o.face;
    appendRows(out.vertexFace, &vf, nqv, 1);
    appendRows(out.vertexBary, &q->vertexBary, nqv, 3);
    appendRows(out.quadFace, &qf, nq, 1);
    appendRows(out.quadCell, &q->quadCell, nq, 2);
    out.isFilledQuad.resize(out.quadCell.rows() - nq, 0); // a part before this one may lack the flags
    out.isFilledQuad.insert(out.isFilledQuad.end(), q->isFilledQuad.begin(), q->isFilledQuad.end());
    out.isFilledQuad.resize(size_t(out.quadCell.rows()), 0);
    RowMatrixXi adj = q->adjacentQuad.unaryExpr([&](int x) { return shift(x, o.quad); });
    appendRows(out.adjacentQuad, &adj, nq, 4);
    appendRows(out.adjacentSide, &q->adjacentSide, nq, 4);
    appendRows(out.sideIsFeature, &q->sideIsFeature, nq, 4);
    appendRows(out.vertexValence, &q->vertexValence, nqv, 1);
    for (int v : q->singularVertices)
      out.singularVertices.push_back(v + o.quadVertex);
    out.danglingIsoLines += q->danglingIsoLines;
    out.droppedCells += q->droppedCells;
    out.filledCells += q->filledCells;
    out.filledHoles += q->filledHoles;
    out.collapsedCells += q->collapsedCells;
    out.defectVertices += q->defectVertices;
    out.maskedTriangles += q->maskedTriangles;
  }
  for (Eigen::Index f = 0; f < nf; ++f) {
    std::vector<int> quads;
    if (q && size_t(f) < q->triangleQuads.size())
      for (int x : q->triangleQuads[size_t(f)])
        quads.push_back(x + o.quad);
    out.triangleQuads.push_back(std::move(quads));
  }
  Eigen::VectorXi tq = q ? Eigen::VectorXi(q->triangleQuad.unaryExpr([&](int x) { return shift(x, o.quad); }))
                         : Eigen::VectorXi::Constant(nf, -1);
  appendRows(out.triangleQuad, &tq, nf, 1);
  appendRows(out.triangleCornerInQuad, q ? &q->triangleCornerInQuad : nullptr, 3 * nf, 2);
}

void mergeTMesh(TMesh& out, const TMesh& t, const Offsets& o) {
  for (TMeshVertex v : t.vertices)
    v.quadVertex += o.quadVertex, out.vertices.push_back(v);
  for (TMeshEdge e : t.edges) {
    e.v0 += o.tvertex, e.v1 += o.tvertex;
    for (int& p : e.patches)
      p = shift(p, o.patch);
    for (FineEdge& f : e.fineEdges)
      f.quad = shift(f.quad, o.quad);
    out.edges.push_back(std::move(e));
  }
  for (TMeshPatch p : t.patches) {
    for (int& c : p.corners)
      c += o.tvertex;
    for (int& v : p.boundaryLoop)
      v += o.tvertex;
    for (auto& side : p.sides)
      for (int& e : side)
        e += o.tedge;
    for (int& q : p.quads)
      q += o.quad;
    out.patches.push_back(std::move(p));
  }
  for (QuadInPatch q : t.quadPatch)
    q.patch = shift(q.patch, o.patch), out.quadPatch.push_back(q);
  for (int v : t.quadVertexToTVertex)
    out.quadVertexToTVertex.push_back(shift(v, o.tvertex));
  TMeshStats& s = out.stats;
  const TMeshStats& a = t.stats;
  s.seeds += a.seeds, s.seedsSkipped += a.seedsSkipped, s.expectedSplitCells += a.expectedSplitCells;
  s.initialCells += a.initialCells, s.holes += a.holes, s.holesClosed += a.holesClosed;
  s.additionalCells += a.additionalCells, s.nonRectangularHoles += a.nonRectangularHoles;
  s.splitCells += a.splitCells, s.tJointsBeforeRegularization += a.tJointsBeforeRegularization;
  s.regularizationMoves += a.regularizationMoves, s.patches += a.patches, s.vertices += a.vertices;
  s.tJoints += a.tJoints, s.extraordinary += a.extraordinary, s.edges += a.edges, s.seconds += a.seconds;
  out.warnings.insert(out.warnings.end(), t.warnings.begin(), t.warnings.end());
}

void mergeFit(SurfaceFit& out, const SurfaceFit& f, const Offsets& o, double partDiagonal, double diagonal,
              double& sumSquares) {
  appendRows(out.controlPoints, &f.controlPoints, f.controlPoints.rows(), 3);
  for (auto face : f.controlFaces) {
    for (int& v : face)
      v += o.controlPoint;
    out.controlFaces.push_back(std::move(face));
  }
  for (int p : f.controlFacePatch)
    out.controlFacePatch.push_back(shift(p, o.patch));
  for (auto c : f.creases)
    out.creases.push_back({c[0] + o.controlPoint, c[1] + o.controlPoint});
  appendRows(out.previewV, &f.previewV, f.previewV.rows(), 3);
  RowMatrixXi pq = f.previewQ.array() + o.previewVertex;
  appendRows(out.previewQ, &pq, pq.rows(), 4);
  for (int p : f.previewPatch)
    out.previewPatch.push_back(shift(p, o.patch));
  // Errors are relative to each part's diagonal: back to lengths, then relative to the whole mesh's.
  const double l2 = f.l2 * partDiagonal, linf = f.linf * partDiagonal;
  sumSquares += l2 * l2 * f.samples;
  out.samples += f.samples;
  out.l2 = out.samples > 0 ? std::sqrt(sumSquares / out.samples) / diagonal : 0.0;
  out.linf = std::max(out.linf, linf / diagonal);
  out.seconds += f.seconds;
}

void mergeAlignment(SingularityAlignment& out, const SingularityAlignment& a, const Offsets& o) {
  for (SingularPair p : a.pairs)
    p.from += o.vertex, p.to += o.vertex, out.pairs.push_back(std::move(p));
  AlignmentStats& s = out.stats;
  const AlignmentStats& b = a.stats;
  s.cones += b.cones, s.pairs += b.pairs, s.alignedBefore += b.alignedBefore, s.selected += b.selected;
  s.droppedAspect += b.droppedAspect, s.droppedFeature += b.droppedFeature, s.droppedFarther += b.droppedFarther;
  s.traceFailures += b.traceFailures, s.droppedConflict += b.droppedConflict, s.solves += b.solves;
  s.redundant += b.redundant, s.alignedAfter += b.alignedAfter, s.applied = s.applied || b.applied;
  s.seconds += b.seconds;
  out.warnings.insert(out.warnings.end(), a.warnings.begin(), a.warnings.end());
}

void mergeOptimization(OptimizationStats& s, const OptimizationStats& b) {
  s.energyBefore += b.energyBefore, s.energyAfter += b.energyAfter;
  s.patchesBefore += b.patchesBefore, s.patchesAfter += b.patchesAfter;
  s.tJointsBefore += b.tJointsBefore, s.tJointsAfter += b.tJointsAfter;
  s.refinements += b.refinements, s.extensions += b.extensions, s.relocations += b.relocations;
  s.evaluated += b.evaluated, s.stale += b.stale, s.rejected += b.rejected;
  s.maxAspect = std::max(s.maxAspect, b.maxAspect), s.maxError = std::max(s.maxError, b.maxError);
  s.meanError = std::max(s.meanError, b.meanError), s.seconds += b.seconds;
  s.maxPatchArea = std::max(s.maxPatchArea, b.maxPatchArea);
  s.longestPatch = std::max(s.longestPatch, b.longestPatch);
  s.largestPatch = std::max(s.largestPatch, b.largestPatch);
  s.targetRounds = std::max(s.targetRounds, b.targetRounds);
}

/// Counts summed over the parts' stats into the whole's (keys the parts have).
const char* const kSummedStats[] = {"feature_edges",
                                    "low_contrast_sharp_edges",
                                    "salient_vertices",
                                    "singularities",
                                    "index_sum",
                                    "flipped_triangles",
                                    "fine_quads",
                                    "quad_singularities",
                                    "quad_dropped_cells",
                                    "quad_filled_cells",
                                    "quad_filled_holes",
                                    "quad_collapsed_cells",
                                    "quad_defect_vertices",
                                    "quad_masked_triangles",
                                    "param_fold_vertices",
                                    "param_snapped_vertices",
                                    "param_singularities",
                                    "align_pairs",
                                    "align_constraints",
                                    "align_redundant",
                                    "aligned_pairs",
                                    "align_solves",
                                    "patches",
                                    "tmesh_vertices",
                                    "t_joints",
                                    "initial_cells",
                                    "holes",
                                    "initial_patches",
                                    "initial_t_joints",
                                    "fit_control_points",
                                    "fit_samples",
                                    "fit_creases",
                                    "stiffening_iterations"};

/// The merged mesh's arrays and each vertex's and triangle's caller id.
struct MergedArrays {
  RowMatrixXd V;
  RowMatrixXi F;
  std::vector<int> callerVertex, callerTriangle;
  int levels = 0;
  bool remeshed = false;
  double edgeLength = 0; // the largest remeshing target among the parts
  bool refined() const { return levels > 0 || remeshed; }
};

MergedArrays mergedArrays(const std::vector<ComponentPart>& parts) {
  MergedArrays m;
  m.V.resize(0, 3);
  m.F.resize(0, 3);
  for (const ComponentPart& part : parts) {
    const LayoutResult* r = part.result.get();
    const RowMatrixXd& V = r ? r->mesh.V : part.V;
    RowMatrixXi F = (r ? r->mesh.F : part.F).array() + int(m.V.rows());
    appendRows(m.V, &V, V.rows(), 3);
    appendRows(m.F, &F, F.rows(), 3);
    const Refinement* ref = r && r->refinement ? &*r->refinement : nullptr;
    if (ref) {
      m.levels = std::max(m.levels, ref->levels);
      m.remeshed = m.remeshed || ref->remeshed;
      m.edgeLength = std::max(m.edgeLength, ref->edgeLength);
    }
    for (Eigen::Index v = 0; v < V.rows(); ++v) {
      int row = r ? r->mesh.vertexOrigin[size_t(v)] : int(v);
      if (ref) row = ref->vertexOrigin[size_t(row)];
      m.callerVertex.push_back(row >= 0 ? part.callerVertices[size_t(row)] : -1);
    }
    for (Eigen::Index f = 0; f < F.rows(); ++f) {
      int row = r ? r->mesh.faceOrigin[size_t(f)] : int(f);
      if (ref) row = ref->faceOrigin[size_t(row)];
      m.callerTriangle.push_back(part.callerTriangles[size_t(row)]);
    }
  }
  return m;
}

/// whole.mesh made the merged mesh (its validation warnings kept), and whole.refinement set when a part was refined.
void setMergedMesh(LayoutResult& whole, const MergedArrays& arrays, const MeshOptions& meshOptions) {
  std::vector<int> vertexOrigin = arrays.callerVertex, faceOrigin = arrays.callerTriangle;
  if (arrays.refined()) {
    Refinement ref;
    ref.levels = arrays.levels;
    ref.remeshed = arrays.remeshed;
    ref.edgeLength = arrays.edgeLength;
    ref.V = arrays.V;
    ref.F = arrays.F;
    ref.faceOrigin = arrays.callerTriangle;
    ref.vertexOrigin = arrays.callerVertex;
    whole.refinement = std::move(ref);
    std::iota(vertexOrigin.begin(), vertexOrigin.end(), 0);
    std::iota(faceOrigin.begin(), faceOrigin.end(), 0);
  }
  std::vector<std::string> validation = whole.mesh.warnings;
  whole.mesh = meshFromValidArrays(arrays.V, arrays.F, std::move(vertexOrigin), std::move(faceOrigin), meshOptions);
  whole.mesh.warnings = std::move(validation);
}

/// Empty outputs in `whole` for the stages that `model` (the first part laid out) ran; per-edge arrays of the merged
/// mesh's `ne` edges.
void emptyOutputsLike(LayoutResult& whole, const LayoutResult& model, size_t ne) {
  whole.stagesRun = model.stagesRun;
  if (model.features) {
    whole.features.emplace();
    whole.features->isFeatureEdge.assign(ne, 0);
  }
  if (model.field) {
    whole.field.emplace();
    whole.field->edgeMatching.assign(ne, 0);
  }
  if (model.param) {
    whole.param.emplace();
    whole.param->isCutEdge.assign(ne, 0);
    whole.param->edgeRotation.assign(ne, 0);
    whole.param->isReleasedFeatureEdge.assign(ne, 0);
    whole.param->edgeTranslation = RowMatrixXd::Zero(Eigen::Index(ne), 2);
  }
  if (model.quads) whole.quads.emplace();
  if (model.alignment) whole.alignment.emplace();
  if (model.tmesh) whole.tmesh.emplace();
  if (model.initialTMesh) whole.initialTMesh.emplace();
  if (model.optimization) whole.optimization.emplace();
  if (model.fit) whole.fit.emplace();
  if (model.trianglePatches) {
    whole.trianglePatches.emplace();
    whole.trianglePatches->st.resize(0, 2);
  }
  whole.unitInEdgeLengths = 0;
}

/// o.edge: the edge of the merged `mesh` of each edge of a laid-out part's mesh `m`, whose vertices start at
/// o.vertex (empty for a part without a result).
void mapPartEdges(const Mesh& mesh, const Mesh& m, bool laidOut, Offsets& o) {
  o.edge.clear();
  if (laidOut)
    for (auto e : m.om.edges()) {
      auto h = m.om.halfedge_handle(e, 0);
      auto a = mesh.om.vertex_handle(m.om.from_vertex_handle(h).idx() + o.vertex);
      auto b = mesh.om.vertex_handle(m.om.to_vertex_handle(h).idx() + o.vertex);
      o.edge.push_back(mesh.om.edge_handle(mesh.om.find_halfedge(a, b)).idx());
    }
}

/// The outputs of a part (r: its result, nullptr if it failed; m: its mesh, or the filler) appended to whole's.
/// `first`: r is the first part laid out; `diagonal`: the whole mesh's; `fitSquares`: the fit's running sum.
void appendPartOutputs(LayoutResult& whole, const LayoutResult* r, const Mesh& m, const Offsets& o, bool first,
                       double diagonal, double& fitSquares) {
  if (whole.features) mergeFeatures(*whole.features, r && r->features ? &*r->features : nullptr, m, o);
  if (whole.field) mergeField(*whole.field, r && r->field ? &*r->field : nullptr, m, o);
  if (whole.param) mergeParam(*whole.param, r && r->param ? &*r->param : nullptr, m, o, first);
  if (whole.quads) mergeQuads(*whole.quads, r && r->quads ? &*r->quads : nullptr, m, o);
  if (r && r->alignment && whole.alignment) mergeAlignment(*whole.alignment, *r->alignment, o);
  if (r && r->tmesh && whole.tmesh) mergeTMesh(*whole.tmesh, *r->tmesh, o);
  if (r && r->initialTMesh && whole.initialTMesh) mergeTMesh(*whole.initialTMesh, *r->initialTMesh, o);
  if (r && r->optimization && whole.optimization) mergeOptimization(*whole.optimization, *r->optimization);
  if (r && r->fit && whole.fit) mergeFit(*whole.fit, *r->fit, o, r->mesh.stats.diagonal, diagonal, fitSquares);
  if (r) whole.patchError.insert(whole.patchError.end(), r->patchError.begin(), r->patchError.end());
  if (whole.trianglePatches) {
    const TrianglePatchMap* t = r && r->trianglePatches ? &*r->trianglePatches : nullptr;
    Eigen::VectorXi patch = t ? Eigen::VectorXi(t->patch.unaryExpr([&](int x) { return shift(x, o.patch); }))
                              : Eigen::VectorXi::Constant(m.numFaces(), -1);
    appendRows(whole.trianglePatches->patch, &patch, m.numFaces(), 1);
    appendRows(whole.trianglePatches->st, t ? &t->st : nullptr, 3 * Eigen::Index(m.numFaces()), 2);
  }
  if (r && r->unitInEdgeLengths > 0)
    whole.unitInEdgeLengths =
        whole.unitInEdgeLengths > 0 ? std::min(whole.unitInEdgeLengths, r->unitInEdgeLengths) : r->unitInEdgeLengths;
}

/// Part i of n's warnings added to whole's, and its entry of stats["parts"].
nlohmann::ordered_json partEntry(LayoutResult& whole, const ComponentPart& part, size_t i, size_t n) {
  const LayoutResult* r = part.result.get();
  const std::string name = "component " + std::to_string(i + 1) + " of " + std::to_string(n) + " (" +
                           std::to_string(part.F.rows()) + " triangles, first: triangle " +
                           std::to_string(part.callerTriangles.front()) + ")";
  nlohmann::ordered_json js = {{"triangles", part.F.rows()}, {"first_triangle", part.callerTriangles.front()}};
  if (r) {
    for (const std::string& w : r->warnings)
      whole.warnings.push_back(name + ": " + w);
    // A part that its own repair split again is itself of parts: some of those may have failed.
    const bool partly =
        std::any_of(r->parts.begin(), r->parts.end(), [](const ComponentPart& p) { return !p.result; });
    js["status"] = partly ? "partly laid out" : "laid out";
    js["stats"] = r->stats;
  } else {
    whole.warnings.push_back(name + " has no layout, its triangles keep patch -1: " + part.error);
    js["status"] = "failed";
    js["error"] = part.error;
  }
  return js;
}

/// The offsets past a part's elements (r: its result or nullptr, m: its mesh).
void advanceOffsets(Offsets& o, const LayoutResult* r, const Mesh& m) {
  o.vertex += m.numVertices();
  o.face += m.numFaces();
  if (r && r->quads) o.quad += int(r->quads->Q.rows()), o.quadVertex += int(r->quads->V.rows());
  if (r && r->tmesh) {
    o.tvertex += int(r->tmesh->vertices.size());
    o.tedge += int(r->tmesh->edges.size());
    o.patch += int(r->tmesh->patches.size());
  }
  if (r && r->fit)
    o.controlPoint += int(r->fit->controlPoints.rows()), o.previewVertex += int(r->fit->previewV.rows());
}

/// stats[key] for each of kSummedStats that some laid-out part has as a number: the parts' sum (an integer if every
/// one is).
void sumPartStats(nlohmann::ordered_json& stats, const std::vector<ComponentPart>& parts) {
  for (const char* key : kSummedStats) {
    double sum = 0;
    bool any = false, integral = true;
    for (const auto& part : parts) {
      if (!part.result || !part.result->stats.contains(key)) continue;
      const auto& v = part.result->stats[key];
      if (!v.is_number()) continue;
      any = true;
      integral = integral && v.is_number_integer();
      sum += v.get<double>();
    }
    if (!any) continue;
    if (integral)
      stats[key] = (long long)std::llround(sum);
    else
      stats[key] = sum;
  }
}

/// whole.stats: the whole mesh's, the parts' counts summed, and each part's own (`partStats`).
void setMergedStats(LayoutResult& whole, const MergedArrays& arrays, nlohmann::ordered_json partStats) {
  const std::vector<ComponentPart>& parts = whole.parts;
  const Mesh& mesh = whole.mesh;
  auto& stats = whole.stats;
  stats["refinement_levels"] = arrays.levels;
  if (arrays.remeshed) stats["remeshed"] = true;
  if (arrays.refined()) stats["refined_vertices"] = mesh.numVertices(), stats["refined_triangles"] = mesh.numFaces();
  int laidOut = 0;
  for (const auto& part : parts)
    laidOut += part.result != nullptr;
  stats["parts_laid_out"] = laidOut;
  sumPartStats(stats, parts);
  if (whole.unitInEdgeLengths > 0) stats["unit_in_edge_lengths"] = whole.unitInEdgeLengths;
  if (whole.param) stats["seam_residual"] = seamResidual(mesh, *whole.param);
  if (whole.alignment) stats["align_applied"] = whole.alignment->stats.applied;
  if (whole.fit) {
    stats["fit_l2"] = whole.fit->l2;
    stats["fit_linf"] = whole.fit->linf;
  }
  stats["parts"] = partStats;
}

} // namespace

void mergeParts(LayoutResult& whole, const MeshOptions& meshOptions) {
  const std::vector<ComponentPart>& parts = whole.parts;
  const LayoutResult* model = nullptr; // the first part laid out
  for (const auto& p : parts)
    if (p.result && !model) model = p.result.get();
  if (!model) throw AlgorithmFailure(parts.empty() ? "no component" : parts.front().error);

  // The merged mesh: the parts' meshes one after the other (refined ones as refined).
  MergedArrays arrays = mergedArrays(parts);
  const double diagonal = whole.mesh.stats.diagonal;
  setMergedMesh(whole, arrays, meshOptions);
  const Mesh& mesh = whole.mesh;
  const size_t ne = size_t(mesh.numEdges());
  emptyOutputsLike(whole, *model, ne);

  Offsets o;
  double fitSquares = 0;
  bool first = true;
  nlohmann::ordered_json partStats = nlohmann::ordered_json::array();
  for (size_t i = 0; i < parts.size(); ++i) {
    const ComponentPart& part = parts[i];
    const LayoutResult* r = part.result.get();
    // A part without a result stands in the merged mesh with its own input arrays (fillers in every output).
    Mesh filler;
    if (!r) filler.V = part.V, filler.F = part.F;
    const Mesh& m = r ? r->mesh : filler;
    mapPartEdges(mesh, m, r != nullptr, o);
    appendPartOutputs(whole, r, m, o, first && r, diagonal, fitSquares);

    // Warnings and stats, each naming the part by its size and first triangle (the caller's id).
    partStats.push_back(partEntry(whole, part, i, parts.size()));

    advanceOffsets(o, r, m);
    if (r) first = false;
  }
  if (whole.features) std::sort(whole.features->featureEdges.begin(), whole.features->featureEdges.end());
  if (whole.field)
    std::sort(whole.field->singularities.begin(), whole.field->singularities.end(),
              [](const Singularity& a, const Singularity& b) { return a.vertex < b.vertex; });

  // Stats: the whole mesh's, the parts' counts summed, and each part's own.
  setMergedStats(whole, arrays, std::move(partStats));
}

} // namespace tmesh::detail
