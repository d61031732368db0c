// The output of one pass (Myles et al. 2010, Section 4, step 5 of the outline in solve_attempt.cpp): corner (u, v),
// integral translations and residuals, warnings; the release of feature iso-lines near what is still bad for the
// next pass, and the attempt's log entry.
#include "parametrization/solve_attempt.h"
#include "parametrization/untangle.h"

#include <algorithm>
#include <cmath>
#include <string>

namespace tmesh::param {

void SolveAttempt::writeOutput() {
  // 5. Output.
  auto evalVar = [&](int j) {
    double s = 0;
    for (auto [k, c] : elim.expression(j)) s += c * value[freeIndex[k]];
    return s;
  };
  std::vector<Vec2> wedgeUv(nw);
  for (int w = 0; w < nw; ++w) wedgeUv[w] = Vec2(evalVar(wedgeVar(w, 0)), evalVar(wedgeVar(w, 1)));
  out.uv.resize(3 * nf, 2);
  for (int c = 0; c < 3 * nf; ++c) out.uv.row(c) = wedgeUv[cornerWedge[c]].transpose();
  out.edgeTranslation = RowMatrixXd::Zero(ne, 2);
  auto fracDist = [](double s) { return std::abs(s - std::round(s)); };
  for (int e : cutEdgeList) {
    for (int c = 0; c < 2; ++c) {
      double t = evalVar(transVar(e, c));
      out.integerResidual = std::max(out.integerResidual, fracDist(t));
      out.edgeTranslation(e, c) = std::round(t); // exact integers; the residual above says how far they were
    }
  }
  for (int w = 0; w < nw; ++w)
    if (cg.isSingular[wedgeVertex[w]] || snapped[wedgeVertex[w]])
      out.integerResidual = std::max({out.integerResidual, fracDist(wedgeUv[w].x()), fracDist(wedgeUv[w].y())});
  for (const auto& c : iso) {
    double a0 = wedgeUv[wedgeOf(c.face, c.p)][c.comp], a1 = wedgeUv[wedgeOf(c.face, c.q)][c.comp];
    out.integerResidual = std::max(out.integerResidual, fracDist(a0));
    out.featureResidual = std::max(out.featureResidual, std::abs(a0 - a1));
  }
  out.flippedTriangles = countFlippedTriangles(mesh, out.uv);
  out.degenerateTriangles = degenerate;
  defects = angleDefectVertices(mesh, out.uv, out.vertexQuarterIndex);
  out.angleDefectVertices = int(defects.size());
  offGrid = offGridBranchVertices(mesh, out.uv, out.vertexQuarterIndex);
  out.offGridBranchVertices = int(offGrid.size());
  out.snappedBranchVertices = int(std::count(snapped.begin(), snapped.end(), 1));
  if (out.integerResidual > 1e-6)
    out.warnings.push_back("integer variables are off the integers by up to " + std::to_string(out.integerResidual));
  if (out.flippedTriangles > 0)
    out.warnings.push_back(std::to_string(out.flippedTriangles) + " triangles remain flipped");
  if (out.degenerateTriangles > 0)
    out.warnings.push_back(std::to_string(out.degenerateTriangles) + " triangles remain nearly degenerate");
  if (out.angleDefectVertices > 0)
    out.warnings.push_back(std::to_string(out.angleDefectVertices) +
                           " vertices have a parametric angle sum other than their cone angle (folds around them)");
  if (out.offGridBranchVertices > 0)
    out.warnings.push_back(std::to_string(out.offGridBranchVertices) +
                           " vertices of 720 degrees (folds) or boundary vertices of 360 degrees or more are not at "
                           "integer (u, v)");
  if (out.foldedFeatureEdges > 0)
    out.warnings.push_back(std::to_string(out.foldedFeatureEdges) +
                           " feature edges were released from their iso-lines because the curve folded onto itself");
  out.releasePasses = releasePass;
  out.releasedFeatureEdges = released;
  out.isReleasedFeatureEdge = dropIso;
  out.releasedBoundaryEdges = 0;
  for (int e = 0; e < ne; ++e)
    out.releasedBoundaryEdges += dropIso[e] && mesh.om.is_boundary(mesh.om.edge_handle(e));
  if (released > 0)
    out.warnings.push_back(std::to_string(released) +
                           " feature / boundary edges were released from their iso-lines around flipped triangles");
}

// The best pass so far: fewest flipped, degenerate and fold vertices, then fewest of what leaves holes in the fine
// quads (off-grid branch vertices, released boundary edges).
void SolveAttempt::keepIfBest() {
  const std::pair<int, int> bad{out.flippedTriangles + out.degenerateTriangles + out.angleDefectVertices,
                                holeCauses(out)};
  if (bad < bestOutBad) {
    bestOutBad = bad;
    bestOut = out;
  }
}

// Branch vertices off the grid (offGridBranchVertices) leave holes in the fine quads; made integer variables like the
// cones, they become grid points (a boundary vertex where the boundary turns back) and the pass is solved again. At
// most kMaxSnapPasses times per attempt (the new integers can leave another vertex off the grid), and only on a map
// without flipped or degenerate triangles and without folds: on a map with them the release passes and the chain's
// fold moves come first (snapping the 720-degree folds themselves flipped 22 triangles on the corpus finger_base,
// and on the corpus knot it changed the folds the fold moves start from and left a hole).
bool SolveAttempt::snapBranchVertices() {
  constexpr int kMaxSnapPasses = 2;
  if (snapPasses >= kMaxSnapPasses || offGrid.empty() ||
      out.flippedTriangles + out.degenerateTriangles + out.angleDefectVertices > 0)
    return false;
  ++snapPasses;
  const auto& om = mesh.om;
  for (int v : offGrid) {
    snapped[v] = 1;
    // A boundary that runs out along an iso-line and back: its tip is rounded away from the boundary edges, from where
    // it is in this pass's map (towards them it would pass its neighbours on the boundary and flip their triangles).
    for (auto h : om.voh_range(om.vertex_handle(v))) {
      if (!om.is_boundary(om.edge_handle(h))) continue;
      const auto inner = om.is_boundary(h) ? om.opposite_halfedge_handle(h) : h;
      const int f = om.face_handle(inner).idx(), w = om.to_vertex_handle(h).idx();
      const Vec2 e =
          (out.uv.row(3 * f + cornerIndex(mesh, f, w)) - out.uv.row(3 * f + cornerIndex(mesh, f, v))).transpose();
      const int c = std::abs(e.x()) >= std::abs(e.y()) ? 0 : 1;
      const double x = out.uv(3 * f + cornerIndex(mesh, f, v), c);
      snapTarget[wedgeVar(wedgeOf(f, v), c)] = e[c] > 0 ? std::floor(x) : std::ceil(x);
    }
    // Elsewhere the nearest integer to where the vertex is in this pass's map (not in the next continuous solve).
    for (auto fh : om.vf_range(om.vertex_handle(v))) {
      const int f = fh.idx(), k = cornerIndex(mesh, f, v);
      for (int c = 0; c < 2; ++c) {
        double& target = snapTarget[wedgeVar(wedgeOf(f, v), c)];
        if (std::isnan(target)) target = std::round(out.uv(3 * f + k, c));
      }
    }
  }
  for (int w = 0; w < nw; ++w)
    if (snapped[wedgeVertex[w]])
      for (int c = 0; c < 2; ++c) {
        isInteger[wedgeVar(w, c)] = 1;
        priority[wedgeVar(w, c)] = 2;
      }
  return true;
}

bool SolveAttempt::releaseNearBad() {
  const auto& om = mesh.om;
  const int bad = out.flippedTriangles + out.degenerateTriangles + out.angleDefectVertices;
  // After a snap pass (on a map without flips), flips are the snap's: releasing feature and boundary edges around
  // them would trade the holes of a few branch vertices for those of a boundary off the grid.
  if (bad > 0 && releasePass < options.maxReleasePasses && snapPasses == 0) {
    // Release the iso-lines of feature edges near the surviving bad triangles and solve again.
    RowMatrixXd J = jacobians(P, a, x);
    std::vector<char> near(nv, 0);
    std::vector<int> frontV;
    for (int f = 0; f < nf; ++f)
      if (det2(J.row(f)) < minDet)
        for (int k = 0; k < 3; ++k)
          if (!near[mesh.F(f, k)]) near[mesh.F(f, k)] = 1, frontV.push_back(mesh.F(f, k));
    for (int vi : defects)
      for (auto vh : om.vv_range(om.vertex_handle(vi)))
        if (!near[vh.idx()]) near[vh.idx()] = 1, frontV.push_back(vh.idx());
    // The constraints that force a fold can sit several rings away (a feature curve bounding the region around a
    // cone), so the neighbourhood doubles with every pass.
    growVertexRings(mesh, near, std::move(frontV), options.releaseRings << releasePass);
    int newly = 0;
    // Interior feature edges first: a boundary off the grid leaves its cells as holes in the fine quads, an interior
    // curve off it only loses its alignment. Boundary edges go only when no interior one near the bad triangles is
    // left.
    for (const bool boundary : {false, true}) {
      for (const auto& c : iso)
        if ((near[c.p] || near[c.q]) && !dropIso[c.edge] && om.is_boundary(om.edge_handle(c.edge)) == boundary)
          dropIso[c.edge] = 1, ++newly;
      if (newly > 0) break;
    }
    ++releasePass;
    if (newly > 0) {
      released += newly;
      return true;
    }
  }
  return false;
}

Parametrization SolveAttempt::finish(int pass) {
  out = std::move(bestOut);
  ParametrizationAttempt attempt;
  attempt.passes = pass + 1;
  attempt.continuousFlips = continuousBad;
  attempt.flipsAfterRounding = std::max(roundedBad, 0);
  attempt.flipsBeforeRepair = out.flipsBeforeRepair;
  attempt.stiffeningIterations = out.stiffeningIterations;
  attempt.iterationBadTriangles = out.iterationBadTriangles;
  attempt.repairedAtPlateau = out.repairedAtPlateau;
  attempt.flippedTriangles = out.flippedTriangles;
  attempt.degenerateTriangles = out.degenerateTriangles;
  attempt.angleDefectVertices = out.angleDefectVertices;
  attempt.seconds = secondsSince(t0);
  attempt.repairWork = (repairFaceEvaluationsOnThisThread() - repairEvaluations0) / std::max(kRepairWorkTriangles, nf);
  out.attempts = {attempt};
  if (!out.singularityMerges.empty())
    out.warnings.push_back(std::to_string(out.singularityMerges.size()) +
                           " pairs of field singularities one or two edges apart were merged or cancelled");
  out.totalSeconds = secondsSince(t0);
  out.repairWork = attempt.repairWork;
  reportProgress(progress, kStage, 1.0);
  return std::move(out);
}

} // namespace tmesh::param
