// The set-up of one solve attempt (Myles et al. 2010, Section 4, steps 1-3 of the outline in solve_attempt.cpp):
// option checks, cut graph, wedges and variables once per attempt; per pass the transitions, feature iso-lines and
// extra constraints, their elimination into the reduced problem, and the gauge vertex.
#include "parametrization/solve_attempt.h"
#include "parametrization/untangle.h"

#include "detail/union_find.h"

#include <algorithm>
#include <cmath>

namespace tmesh::param {

SolveAttempt::SolveAttempt(const Mesh& mesh_, const Features& features_, const CrossField& field_,
                           const ParametrizationOptions& options_, const ProgressCallback& progress_, double onto_,
                           const std::vector<std::array<int, 2>>& moves_, const std::vector<ParamConstraint>& extra_,
                           const std::vector<char>& initialRelease_, const std::vector<int>& givenOrder_,
                           double givenOrderFactorEntries_)
    : AttemptPass(std::vector<int>{}), t0(Clock::now()), repairEvaluations0(repairFaceEvaluationsOnThisThread()),
      mesh(mesh_), features(features_), field(field_),
      options(options_), progress(progress_), onto(onto_), moves(moves_), extra(extra_),
      initialRelease(initialRelease_), givenOrder(givenOrder_), givenOrderFactorEntries(givenOrderFactorEntries_),
      nv(mesh_.numVertices()), nf(mesh_.numFaces()), ne(mesh_.numEdges()), minDet(options_.minAreaRatio) {}

void checkInputSizes(const Mesh& mesh, const Features& features, const CrossField& field) {
  const int nf = mesh.numFaces(), ne = mesh.numEdges();
  TMESH_REQUIRE(field.faceDir.rows() == nf && field.faceDir.cols() == 3,
                "CrossField::faceDir must be #F by 3 (" << nf << " by 3), got " << field.faceDir.rows() << " by "
                                                        << field.faceDir.cols());
  TMESH_REQUIRE(features.isFeatureEdge.empty() || int(features.isFeatureEdge.size()) == ne,
                "Features::isFeatureEdge must have one entry per edge (" << ne << "), got "
                                                                         << features.isFeatureEdge.size());
  TMESH_REQUIRE(nf > 0, "the mesh has no triangles");
}

void SolveAttempt::validateInput() {
  validate(options);
  checkInputSizes(mesh, features, field);
  reportProgress(progress, kStage, 0.0);
  out.scale = 1.0 / (options.unitInEdgeLengths * mesh.stats.meanEdgeLength);
  TMESH_REQUIRE(std::isfinite(out.scale) && out.scale > 0, "mean edge length must be positive");
}

void SolveAttempt::buildCut() {
  const auto& om = mesh.om;
  // 1-2. Cut graph and combing.
  cg = buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, options.mergeCloseSingularities, onto, moves);
  out.singularityMerges = cg.merges;
  out.featureConeMoves = cg.featureMoves;
  out.faceCombing = cg.comb;
  out.vertexQuarterIndex = cg.quarter;
  out.isCutEdge = cg.isCut;
  out.edgeRotation = cg.rotation;
  for (int vi = 0; vi < nv; ++vi)
    if (cg.isSingular[vi]) out.singularVertices.push_back(vi);
  for (int e = 0; e < ne; ++e) out.cutEdges += cg.isCut[e];
  {
    // Segments = cut edges - interior chain vertices (cut degree 2, regular, interior).
    std::vector<int> cutDegree(nv, 0);
    for (int e = 0; e < ne; ++e)
      if (cg.isCut[e]) {
        auto h = om.halfedge_handle(om.edge_handle(e), 0);
        ++cutDegree[om.from_vertex_handle(h).idx()];
        ++cutDegree[om.to_vertex_handle(h).idx()];
      }
    int chain = 0;
    for (int vi = 0; vi < nv; ++vi)
      chain += cutDegree[vi] == 2 && !cg.isSingular[vi] && !om.is_boundary(om.vertex_handle(vi));
    out.cutSegments = out.cutEdges - chain;
  }
  reportProgress(progress, kStage, 0.1);
}

void SolveAttempt::buildWedges() {
  const auto& om = mesh.om;
  // 3. Wedges: corners joined across edges that are neither cut nor boundary.
  detail::UnionFind uf(3 * size_t(nf));
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh) || cg.isCut[e]) continue;
    auto h0 = om.halfedge_handle(eh, 0);
    int A = om.face_handle(h0).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    for (int p : {om.from_vertex_handle(h0).idx(), om.to_vertex_handle(h0).idx()})
      uf.unite(3 * A + cornerIndex(mesh, A, p), 3 * B + cornerIndex(mesh, B, p));
  }
  cornerWedge.assign(3 * size_t(nf), -1);
  std::vector<int> rootWedge(3 * size_t(nf), -1);
  for (int c = 0; c < 3 * nf; ++c) {
    int r = uf.find(c);
    if (rootWedge[r] < 0) {
      rootWedge[r] = int(wedgeVertex.size());
      wedgeVertex.push_back(mesh.F(c / 3, c % 3));
    }
    cornerWedge[c] = rootWedge[r];
  }
  nw = int(wedgeVertex.size());
  {
    int eulerCut = nw - (ne + out.cutEdges) + nf;
    TMESH_CHECK(eulerCut == 1, "the cut mesh is not a disk (Euler characteristic " << eulerCut << ")");
  }
}

void SolveAttempt::buildVariables() {
  // Variables: 2 per wedge, then 2 per cut edge (translation).
  cutIndex.assign(ne, -1);
  for (int e = 0; e < ne; ++e)
    if (cg.isCut[e]) {
      cutIndex[e] = int(cutEdgeList.size());
      cutEdgeList.push_back(e);
    }
  nVar = 2 * nw + 2 * int(cutEdgeList.size());
  snapped.assign(nv, 0);
  snapTarget.assign(nVar, std::nan(""));
  priority.assign(nVar, 1);
  isInteger.assign(nVar, 1);
  for (int w = 0; w < nw; ++w) {
    bool sing = cg.isSingular[wedgeVertex[w]];
    for (int c = 0; c < 2; ++c) {
      priority[wedgeVar(w, c)] = sing ? 2 : 0;
      isInteger[wedgeVar(w, c)] = sing;
    }
  }
}

void SolveAttempt::initReleasedEdges() {
  // Pass 0 solves once with every aligned feature edge on an iso-line; if that folds a feature curve back onto itself
  // (a sector between two constrained edges at a vertex closes to angle 0, e.g. an acute feature corner that the
  // field does not resolve with a singularity), pass 1 releases one edge of each folded sector.
  dropIso.assign(ne, 0);
  if (int(initialRelease.size()) == ne) dropIso = initialRelease; // released by an earlier solve
}

void SolveAttempt::beginPass() {
  static_cast<AttemptPass&>(*this) = AttemptPass(priority);
  out.warnings.clear();
  out.unalignedFeatureEdges = 0;
  out.stiffeningIterations = 0;
  out.repairIterations = 0;
  out.repairSeconds = 0;
  out.repairedAtPlateau = false;
  out.integerResidual = out.featureResidual = 0;
  out.iterationSeconds.clear();
  out.iterationBadTriangles.clear();
}

void SolveAttempt::addTransitions() {
  const auto& om = mesh.om;
  // Transitions: w_B - i^r w_A - t_e = 0 at both endpoints.
  for (int e : cutEdgeList) {
    auto eh = om.edge_handle(e);
    auto h0 = om.halfedge_handle(eh, 0);
    int A = om.face_handle(h0).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    int r = cg.rotation[e];
    for (int p : {om.from_vertex_handle(h0).idx(), om.to_vertex_handle(h0).idx()}) {
      int wa = wedgeOf(A, p), wb = wedgeOf(B, p);
      // Re(i^r (x + i y)) and Im(...) as (component, sign).
      static const int reComp[4] = {0, 1, 0, 1}, imComp[4] = {1, 0, 1, 0};
      static const double reSign[4] = {1, -1, -1, 1}, imSign[4] = {1, 1, -1, -1};
      elim.addRow({{wedgeVar(wb, 0), 1.0}, {wedgeVar(wa, reComp[r]), -reSign[r]}, {transVar(e, 0), -1.0}});
      elim.addRow({{wedgeVar(wb, 1), 1.0}, {wedgeVar(wa, imComp[r]), -imSign[r]}, {transVar(e, 1), -1.0}});
    }
  }
}

void SolveAttempt::addIsoConstraints() {
  const auto& om = mesh.om;
  // Feature and boundary edges on iso-lines: the component an edge keeps constant (along u: v is constant) and how far
  // it deviates from the field axis it follows, on both sides.
  struct Candidate {
    int f, p, q, comp;
    double deviation;
  };
  std::vector<Candidate> candidate(size_t(ne), {-1, -1, -1, -1, 0.0});
  if (!features.isFeatureEdge.empty())
    for (int e = 0; e < ne; ++e) {
      if (!features.isFeatureEdge[e]) continue;
      auto eh = om.edge_handle(e);
      auto h = om.halfedge_handle(eh, 0);
      if (om.is_boundary(h)) h = om.halfedge_handle(eh, 1);
      Candidate& c = candidate[size_t(e)];
      c.f = om.face_handle(h).idx();
      c.p = om.from_vertex_handle(h).idx(), c.q = om.to_vertex_handle(h).idx();
      const Vec3 d = pos(mesh, c.q) - pos(mesh, c.p);
      c.comp = std::abs(d.dot(cg.u[c.f])) >= std::abs(d.dot(cg.v[c.f])) ? 1 : 0;
      for (int s = 0; s < 2; ++s) {
        auto hs = om.halfedge_handle(eh, s);
        if (om.is_boundary(hs)) continue;
        int g = om.face_handle(hs).idx();
        double a = std::atan2(std::abs(d.dot(cg.v[g])), std::abs(d.dot(cg.u[g])));
        c.deviation = std::max(c.deviation, std::min(a, kHalfPi - a));
      }
    }
  // An interior feature edge that deviates from the field by more than maxFeatureDeviationDegrees is left free (the
  // field did not align to it): it only loses its alignment. A boundary edge off its iso-line leaves the grid cells it
  // cuts as holes in the fine quads, so it is always constrained, unless its triangle has another boundary edge that
  // keeps the same component constant (a boundary turning by less than 45 degrees within one triangle): then the
  // triangle would collapse, and the edge of the two that deviates more is left free. Where the field cannot follow
  // both edges of a triangle (the 60-degree corner of a refined triangle: one edge 30 degrees off the field), the
  // corner used to be left free, off the grid, and its cell a hole.
  const double maxDeviation = options.maxFeatureDeviationDegrees * M_PI / 180;
  auto collapsesWith = [&](int e) {
    const Candidate& c = candidate[size_t(e)];
    for (auto fe : om.fe_range(om.face_handle(c.f))) {
      const int o = fe.idx();
      if (o == e || !om.is_boundary(fe) || candidate[size_t(o)].f < 0 || dropIso[o]) continue;
      const Candidate& other = candidate[size_t(o)];
      if (other.comp == c.comp &&
          (other.deviation < c.deviation || (other.deviation == c.deviation && o < e)))
        return true;
    }
    return false;
  };
  for (int e = 0; e < ne; ++e) {
    const Candidate& c = candidate[size_t(e)];
    if (c.f < 0) continue;
    const bool boundary = om.is_boundary(om.edge_handle(e));
    if (boundary ? collapsesWith(e) : c.deviation > maxDeviation) {
      ++out.unalignedFeatureEdges;
      continue;
    }
    if (dropIso[e]) continue;
    iso.push_back({c.f, c.p, c.q, c.comp, e, c.deviation});
    elim.addRow({{wedgeVar(wedgeOf(c.f, c.p), c.comp), 1.0}, {wedgeVar(wedgeOf(c.f, c.q), c.comp), -1.0}});
  }
}

void SolveAttempt::addExtraConstraints() {
  // Extra constraints (singularity alignment).
  out.extraConstraints = int(extra.size());
  out.redundantConstraints = 0;
  for (const ParamConstraint& row : extra) {
    SparseVec r;
    for (const ParamTerm& t : row) {
      TMESH_REQUIRE(t.component == 0 || t.component == 1, "constraint component must be 0 or 1, got " << t.component);
      if (t.corner >= 0) {
        TMESH_REQUIRE(t.corner < 3 * nf, "constraint corner " << t.corner << " out of range");
        r.emplace_back(wedgeVar(cornerWedge[t.corner], t.component), t.coefficient);
      } else {
        TMESH_REQUIRE(t.edge >= 0 && t.edge < ne && cutIndex[t.edge] >= 0,
                      "constraint edge " << t.edge << " is not an edge of the cut graph");
        r.emplace_back(transVar(t.edge, t.component), t.coefficient);
      }
    }
    std::sort(r.begin(), r.end());
    SparseVec merged;
    for (auto [j, c] : r)
      if (!merged.empty() && merged.back().first == j) merged.back().second += c;
      else merged.emplace_back(j, c);
    if (elim.addRow(merged) < 0) ++out.redundantConstraints;
  }
  if (out.unalignedFeatureEdges > 0)
    out.warnings.push_back(std::to_string(out.unalignedFeatureEdges) +
                           " feature / boundary edges deviate from the field by more than maxFeatureDeviationDegrees "
                           "and are not constrained to iso-lines");
  reportProgress(progress, kStage, 0.2);
}

void SolveAttempt::buildProblem() {
  // Free variables.
  freeIndex.assign(nVar, -1);
  for (int j = 0; j < nVar; ++j)
    if (!elim.eliminated(j)) {
      freeIndex[j] = int(freeVar.size());
      freeVar.push_back(j);
    }
  nFree = int(freeVar.size());
  auto toFree = [&](const SparseVec& expr) {
    SparseVec r;
    r.reserve(expr.size());
    for (auto [j, c] : expr) r.emplace_back(freeIndex[j], c);
    return r;
  };
  P.nf = nf;
  P.h = out.scale;
  P.nFree = nFree;
  P.cornerWedge = cornerWedge;
  P.wedgeExpr.resize(2 * nw);
  for (int w = 0; w < nw; ++w)
    for (int c = 0; c < 2; ++c) P.wedgeExpr[2 * w + c] = toFree(elim.expression(wedgeVar(w, c)));
  P.area.resize(nf);
  P.gradPhi.resize(nf);
  for (int f = 0; f < nf; ++f) {
    Vec3 x0 = pos(mesh, mesh.F(f, 0));
    std::array<Vec2, 3> p;
    for (int k = 0; k < 3; ++k) {
      Vec3 d = pos(mesh, mesh.F(f, k)) - x0;
      p[k] = Vec2(d.dot(cg.u[f]), d.dot(cg.v[f]));
    }
    double A2 = (p[1] - p[0]).x() * (p[2] - p[0]).y() - (p[1] - p[0]).y() * (p[2] - p[0]).x();
    TMESH_CHECK(A2 > 0, "triangle " << f << " has no positive area in its tangent frame");
    auto perp = [](const Vec2& a) { return Vec2(-a.y(), a.x()); };
    P.gradPhi[f][0] = perp(p[2] - p[1]) / A2;
    P.gradPhi[f][1] = perp(p[0] - p[2]) / A2;
    P.gradPhi[f][2] = perp(p[1] - p[0]) / A2;
    P.area[f] = 0.5 * A2;
  }
  // Roundable: free integer variables and the free variables that set feature / boundary iso-values.
  roundable.assign(nFree, 0);
  for (int i = 0; i < nFree; ++i) roundable[i] = isInteger[freeVar[i]];
  for (const auto& c : iso)
    for (auto [j, coef] : elim.expression(wedgeVar(wedgeOf(c.face, c.p), c.comp))) roundable[freeIndex[j]] = 1;
  for (int w = 0; w < nw; ++w)
    if (snapped[wedgeVertex[w]])
      for (int c = 0; c < 2; ++c)
        for (auto [j, coef] : elim.expression(wedgeVar(w, c))) roundable[freeIndex[j]] = 1;
  for (int i = 0; i < nFree; ++i)
    if (freeVar[i] >= 2 * nw) ++out.freeTranslations;
  out.freeTranslations /= 2;
}

/// Null space of the energy: global translations. Component of free variable i for translations (1,0), (0,1).
Vec2 SolveAttempt::nullComponent(int i) const {
  int j = freeVar[i];
  if (j < 2 * nw) return j % 2 == 0 ? Vec2(1, 0) : Vec2(0, 1);
  int e = cutEdgeList[(j - 2 * nw) / 2], c = (j - 2 * nw) % 2;
  Vec2 a = Vec2(1, 0) - rotateQuarterTurns(Vec2(1, 0), cg.rotation[e]);
  Vec2 b = Vec2(0, 1) - rotateQuarterTurns(Vec2(0, 1), cg.rotation[e]);
  return Vec2(a[c], b[c]);
}

void SolveAttempt::chooseGauge() {
  // Gauge vertex: a wedge with both components free, continuous and not roundable.
  int gauge = -1;
  for (int w = 0; w < nw && gauge < 0; ++w) {
    int a = wedgeVar(w, 0), b = wedgeVar(w, 1);
    if (!elim.eliminated(a) && !elim.eliminated(b) && !isInteger[a] && !roundable[freeIndex[a]] &&
        !roundable[freeIndex[b]])
      gauge = w;
  }
  if (gauge < 0)
    throw AlgorithmFailure("parametrization: no vertex is free of the feature curves and boundaries (every vertex "
                           "fixes an iso-value), so the map has nothing to solve for; a finer mesh would have");
  gaugeU = freeIndex[wedgeVar(gauge, 0)], gaugeV = freeIndex[wedgeVar(gauge, 1)];
}

} // namespace tmesh::param
