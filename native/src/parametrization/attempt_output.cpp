// The output of one pass (Myles et al. 2010, Section 4, step 5 of the outline in solve_attempt.cpp): corner (u, v),
// integral translations and residuals, warnings; the release of feature iso-lines near what is still bad for the
// next pass, and the attempt's log entry.
#include "parametrization/solve_attempt.h"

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
    if (cg.isSingular[wedgeVertex[w]])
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
  if (out.integerResidual > 1e-6)
    out.warnings.push_back("integer variables are off the integers by up to " + std::to_string(out.integerResidual));
  if (out.flippedTriangles > 0)
    out.warnings.push_back(std::to_string(out.flippedTriangles) + " triangles remain flipped");
  if (out.degenerateTriangles > 0)
    out.warnings.push_back(std::to_string(out.degenerateTriangles) + " triangles remain nearly degenerate");
  if (out.angleDefectVertices > 0)
    out.warnings.push_back(std::to_string(out.angleDefectVertices) +
                           " vertices have a parametric angle sum other than their cone angle (folds around them)");
  if (out.foldedFeatureEdges > 0)
    out.warnings.push_back(std::to_string(out.foldedFeatureEdges) +
                           " feature edges were released from their iso-lines because the curve folded onto itself");
  out.releasePasses = releasePass;
  out.releasedFeatureEdges = released;
  out.isReleasedFeatureEdge = dropIso;
  if (released > 0)
    out.warnings.push_back(std::to_string(released) +
                           " feature / boundary edges were released from their iso-lines around flipped triangles");
}

bool SolveAttempt::releaseNearBad() {
  const auto& om = mesh.om;
  const int bad = out.flippedTriangles + out.degenerateTriangles + out.angleDefectVertices;
  if (bad < bestOutBad) {
    bestOutBad = bad;
    bestOut = out;
  }
  if (bad > 0 && releasePass < options.maxReleasePasses) {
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
  out.attempts = {attempt};
  if (!out.singularityMerges.empty())
    out.warnings.push_back(std::to_string(out.singularityMerges.size()) +
                           " pairs of field singularities one or two edges apart were merged or cancelled");
  out.totalSeconds = secondsSince(t0);
  reportProgress(progress, kStage, 1.0);
  return std::move(out);
}

} // namespace tmesh::param
