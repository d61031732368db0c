// Cut graph and seamless parametrization: seamlessness, integrality, feature alignment and injectivity.
#include "detail/cores.h"
#include "test_meshes.h"

#include "tmesh/cross_field.h"
#include "tmesh/features.h"
#include "tmesh/parametrization.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <cstdio>
#include <numeric>
#include <set>
#include <stdexcept>
#include <thread>

using namespace tmesh;

namespace {

using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;

Vec3 faceNormal(const Mesh& mesh, int f) {
  Vec3 a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
  return (b - a).cross(c - a).normalized();
}

Vec3 faceCentroid(const Mesh& mesh, int f) {
  return (mesh.V.row(mesh.F(f, 0)) + mesh.V.row(mesh.F(f, 1)) + mesh.V.row(mesh.F(f, 2))).transpose() / 3.0;
}

/// A test field: `dirAt(f)` projected to the plane of face f, normalized.
CrossField testField(const Mesh& mesh, const std::function<Vec3(int)>& dirAt) {
  CrossField field;
  field.faceDir.resize(mesh.numFaces(), 3);
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Vec3 n = faceNormal(mesh, f), d = dirAt(f);
    d -= d.dot(n) * n;
    field.faceDir.row(f) = d.normalized().transpose();
  }
  return field;
}

/// Cube: the axis after the face's normal axis (x -> y -> z -> x), always in the face plane.
CrossField cubeField(const Mesh& mesh) {
  return testField(mesh, [&](int f) {
    Vec3 n = faceNormal(mesh, f);
    int axis;
    n.cwiseAbs().maxCoeff(&axis);
    return Vec3(Vec3::Unit((axis + 1) % 3));
  });
}

/// Torus around z: the tangent of the major circle.
CrossField torusField(const Mesh& mesh) {
  return testField(mesh, [&](int f) {
    Vec3 c = faceCentroid(mesh, f);
    return Vec3(-c.y(), c.x(), 0);
  });
}

CrossField zField(const Mesh& mesh) {
  return testField(mesh, [](int) { return Vec3(Vec3::UnitZ()); });
}

/// Sharp edges (dihedral angle above 35 degrees) and boundary edges, as detectFeatures marks them.
Features sharpFeatures(const Mesh& mesh) {
  Features features;
  features.isFeatureEdge.assign(mesh.numEdges(), 0);
  for (int e = 0; e < mesh.numEdges(); ++e) {
    bool boundary = mesh.om.is_boundary(mesh.om.edge_handle(e));
    bool sharp = !boundary && dihedralAngle(mesh, e) > 35.0 * M_PI / 180.0;
    features.isFeatureEdge[e] = boundary || sharp;
    if (sharp) features.featureEdges.push_back(e);
  }
  return features;
}

bool nearInteger(double x, double tol = 1e-9) { return std::abs(x - std::round(x)) <= tol; }

int cornerIndex(const Mesh& mesh, int f, int v) {
  for (int k = 0; k < 3; ++k)
    if (mesh.F(f, k) == v) return k;
  return -1;
}

/// Largest deviation (radians) of edge e from the nearest field axis over its faces.
double fieldDeviation(const Mesh& mesh, const CrossField& field, int e) {
  const auto& om = mesh.om;
  auto eh = om.edge_handle(e);
  auto h0 = om.halfedge_handle(eh, 0);
  Vec3 d = (mesh.V.row(om.to_vertex_handle(h0).idx()) - mesh.V.row(om.from_vertex_handle(h0).idx())).transpose();
  double worst = 0;
  for (int s = 0; s < 2; ++s) {
    auto h = om.halfedge_handle(eh, s);
    if (om.is_boundary(h)) continue;
    int f = om.face_handle(h).idx();
    Vec3 u = field.faceDir.row(f).transpose(), v = faceNormal(mesh, f).cross(u);
    double a = std::atan2(std::abs(d.dot(v)), std::abs(d.dot(u)));
    worst = std::max(worst, std::min(a, M_PI / 2 - a));
  }
  return worst;
}

/// Checks every invariant the quad extraction relies on; `maxFlipped` is 0 except for documented known failures.
void checkParametrization(const Mesh& mesh, const Features& features, const CrossField& field,
                          const Parametrization& param, const std::string& name, int maxFlipped = 0,
                          int maxFoldVertices = 0) {
  const auto& om = mesh.om;
  const int nf = mesh.numFaces(), ne = mesh.numEdges();
  ASSERT_EQ(param.uv.rows(), 3 * nf) << name;
  ASSERT_EQ(int(param.isCutEdge.size()), ne) << name;
  ASSERT_EQ(param.edgeTranslation.rows(), ne) << name;
  EXPECT_TRUE(param.uv.allFinite()) << name;

  // Seamless across every interior edge (cut or not).
  EXPECT_LT(seamResidual(mesh, param), 1e-9) << name;
  // Injective: no flipped and no degenerate triangle.
  EXPECT_LE(countFlippedTriangles(mesh, param.uv), maxFlipped) << name;
  EXPECT_EQ(param.flippedTriangles, countFlippedTriangles(mesh, param.uv)) << name;
  EXPECT_LE(param.degenerateTriangles, maxFlipped) << name;
  double minRatio = INFINITY;
  for (int f = 0; f < nf; ++f) {
    Vec2 a = param.uv.row(3 * f).transpose(), b = param.uv.row(3 * f + 1).transpose(),
         c = param.uv.row(3 * f + 2).transpose();
    double uvArea = 0.5 * ((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x());
    Vec3 p = mesh.V.row(mesh.F(f, 0)), q = mesh.V.row(mesh.F(f, 1)), r = mesh.V.row(mesh.F(f, 2));
    double area = 0.5 * (q - p).cross(r - p).norm();
    minRatio = std::min(minRatio, uvArea / (param.scale * param.scale * area));
  }
  if (maxFlipped == 0) EXPECT_GT(minRatio, 0.9e-4) << name << ": smallest parametric / target area ratio";

  // Transitions: rotations in range, translations integer, zero off the cut and on the boundary.
  for (int e = 0; e < ne; ++e) {
    EXPECT_TRUE(param.edgeRotation[e] >= 0 && param.edgeRotation[e] < 4) << name << " edge " << e;
    EXPECT_TRUE(nearInteger(param.edgeTranslation(e, 0)) && nearInteger(param.edgeTranslation(e, 1)))
        << name << " edge " << e;
    if (!param.isCutEdge[e]) {
      EXPECT_EQ(param.edgeRotation[e], 0) << name << " edge " << e;
      EXPECT_EQ(param.edgeTranslation.row(e).norm(), 0.0) << name << " edge " << e;
    }
    if (om.is_boundary(om.edge_handle(e))) EXPECT_FALSE(param.isCutEdge[e]) << name;
  }
  EXPECT_LT(param.integerResidual, 1e-9) << name;

  // Singular vertices: at integer (u, v) in every incident triangle; they are the non-zero-index vertices.
  Eigen::VectorXi q = facetFieldQuarterIndices(mesh, field.faceDir);
  // Cones moved onto feature curves, then close pairs merged by mergeCloseSingularities: the removed one's index
  // moved onto the kept one.
  for (const auto& [target, cone] : param.featureConeMoves) {
    ASSERT_NE(q[cone], 0) << name << ": moved vertex " << cone << " was not singular";
    q[target] += q[cone];
    q[cone] = 0;
  }
  for (const auto& m : param.singularityMerges) {
    ASSERT_NE(q[m[1]], 0) << name << ": merged vertex " << m[1] << " was not singular";
    q[m[0]] += q[m[1]];
    q[m[1]] = 0;
  }
  EXPECT_EQ(q, param.vertexQuarterIndex) << name;
  std::vector<int> expected;
  for (int v = 0; v < mesh.numVertices(); ++v)
    if (q[v] != 0 && !om.is_boundary(om.vertex_handle(v))) expected.push_back(v);
  EXPECT_EQ(param.singularVertices, expected) << name;
  for (int v : param.singularVertices)
    for (auto fh : om.vf_range(om.vertex_handle(v))) {
      int f = fh.idx(), k = cornerIndex(mesh, f, v);
      EXPECT_TRUE(nearInteger(param.uv(3 * f + k, 0)) && nearInteger(param.uv(3 * f + k, 1)))
          << name << ": singular vertex " << v << " at (" << param.uv(3 * f + k, 0) << ", " << param.uv(3 * f + k, 1)
          << ")";
    }

  // Feature and boundary edges on integer iso-lines, with the iso-line direction along the edge, except the ones
  // the release passes freed: those are flagged and counted (none on the meshes that are expected to be clean).
  ASSERT_EQ(int(param.isReleasedFeatureEdge.size()), ne) << name;
  int releasedCount = 0;
  for (int e = 0; e < ne; ++e) {
    releasedCount += param.isReleasedFeatureEdge[e];
    if (param.isReleasedFeatureEdge[e]) EXPECT_TRUE(features.isFeatureEdge[e]) << name << " edge " << e;
  }
  EXPECT_EQ(releasedCount, param.releasedFeatureEdges) << name;
  // Releasing is a fallback for the neighbourhoods of folds: it must stay a small part of the feature network.
  int allFeatures = 0;
  for (int e = 0; e < ne; ++e) allFeatures += features.isFeatureEdge[e] ? 1 : 0;
  // Measured: fandisk 76 of 705, sculpt 16 of 384, joint 24 of 840; rockerarm 234 of 411 and casting 463 of 1624
  // (rockerarm's 35-degree "sharp" edges are mostly scan noise).
  const bool noisy = name == "rockerarm.obj" || name == "casting.obj";
  EXPECT_LE(releasedCount, std::max(8, noisy ? allFeatures * 3 / 5 : allFeatures / 6))
      << name << ": released " << releasedCount << " of " << allFeatures << " feature / boundary edges";
  // No branch points: every interior vertex has its cone angle (a fold the flip count does not see).
  EXPECT_LE(param.angleDefectVertices, maxFoldVertices) << name;
  EXPECT_EQ(int(angleDefectVertices(mesh, param.uv, param.vertexQuarterIndex).size()), param.angleDefectVertices)
      << name;
  int featureCount = 0;
  for (int e = 0; e < ne; ++e) {
    if (!features.isFeatureEdge[e]) continue;
    // Edges the field does not follow are left free by design (ParametrizationOptions::maxFeatureDeviationDegrees).
    if (fieldDeviation(mesh, field, e) > ParametrizationOptions{}.maxFeatureDeviationDegrees * M_PI / 180) continue;
    // Edges released around otherwise unresolvable flips (ParametrizationOptions::maxReleasePasses) are reported.
    if (param.isReleasedFeatureEdge[e]) continue;
    ++featureCount;
    auto eh = om.edge_handle(e);
    for (int s = 0; s < 2; ++s) {
      auto h = om.halfedge_handle(eh, s);
      if (om.is_boundary(h)) continue;
      int f = om.face_handle(h).idx();
      Vec2 a = param.uv.row(3 * f + cornerIndex(mesh, f, om.from_vertex_handle(h).idx())).transpose();
      Vec2 b = param.uv.row(3 * f + cornerIndex(mesh, f, om.to_vertex_handle(h).idx())).transpose();
      int c = std::abs(a.x() - b.x()) < std::abs(a.y() - b.y()) ? 0 : 1; // the constant coordinate
      EXPECT_NEAR(a[c], b[c], 1e-9) << name << " feature edge " << e;
      EXPECT_TRUE(nearInteger(a[c]) && nearInteger(b[c])) << name << " feature edge " << e << ": " << a[c];
      if (maxFlipped == 0) EXPECT_GT(std::abs(a[1 - c] - b[1 - c]), 1e-6) << name << " feature edge " << e << " collapsed";
    }
  }
  if (featureCount > 0) EXPECT_LT(param.featureResidual, 1e-9) << name;

  // The cut is connected (one component of cut vertices, or every component touches the boundary).
  std::printf("[param] %-18s F=%6d cut=%5d freeT=%3d sing=%3zu unaligned=%d conflicts=%d stiffen=%2d "
              "flipsBeforeRepair=%d degenerateBeforeRepair=%d repairIter=%d (%.2fs) flips=%d degenerate=%d "
              "E0=%.4f E=%.4f time/iter=%.3fs total=%.3fs\n",
              name.c_str(), nf, param.cutEdges, param.freeTranslations, param.singularVertices.size(),
              param.unalignedFeatureEdges, param.roundingConflicts, param.stiffeningIterations,
              param.flipsBeforeRepair, param.degenerateBeforeRepair, param.repairIterations, param.repairSeconds,
              param.flippedTriangles, param.degenerateTriangles, param.continuousEnergy, param.finalEnergy,
              param.iterationSeconds.empty()
                  ? 0.0
                  : std::accumulate(param.iterationSeconds.begin(), param.iterationSeconds.end(), 0.0) /
                        param.iterationSeconds.size(),
              param.totalSeconds);
  for (const auto& w : param.warnings) std::printf("[param]   warning: %s\n", w.c_str());

  // The attempt log: every solve of the chain, timed within the total, and the result is one of them.
  ASSERT_FALSE(param.attempts.empty()) << name;
  double attemptSeconds = 0;
  bool resultLogged = false;
  for (const auto& a : param.attempts) {
    std::printf("[param]   attempt %-12s passes=%d continuous=%d rounded=%d stiffen=%d beforeRepair=%d -> flips=%d "
                "degenerate=%d folds=%d %.2fs\n",
                a.name.c_str(), a.passes, a.continuousFlips, a.flipsAfterRounding, a.stiffeningIterations,
                a.flipsBeforeRepair, a.flippedTriangles, a.degenerateTriangles, a.angleDefectVertices, a.seconds);
    EXPECT_FALSE(a.name.empty()) << name;
    EXPECT_GE(a.passes, 1) << name << " " << a.name;
    EXPECT_GE(a.continuousFlips, 0) << name << " " << a.name;
    EXPECT_GT(a.seconds, 0) << name << " " << a.name;
    EXPECT_LE(a.seconds, param.totalSeconds + 1e-6) << name << " " << a.name;
    attemptSeconds += a.seconds;
    resultLogged = resultLogged || (a.flippedTriangles == param.flippedTriangles &&
                                    a.degenerateTriangles == param.degenerateTriangles &&
                                    a.angleDefectVertices == param.angleDefectVertices &&
                                    a.stiffeningIterations == param.stiffeningIterations);
  }
  // At most two solves run at once (a speculative one beside the chain's own, attempt_chain.cpp).
  EXPECT_LE(attemptSeconds, 2 * param.totalSeconds + 1e-6) << name;
  // One bad-triangle count per solve of the kept pass: the first rounded solve and each stiffening iteration.
  EXPECT_EQ(param.iterationBadTriangles.size(), size_t(param.stiffeningIterations) + 1) << name;
  EXPECT_EQ(param.flipsBeforeRepair + param.degenerateBeforeRepair,
            *std::min_element(param.iterationBadTriangles.begin(), param.iterationBadTriangles.end()))
      << name << ": the repair starts from the best solve";
  // Each variant is solved once: the one-edge moves ("onto") tried early after failed moves are reused later, not
  // solved again (casting and rockerarm solve "onto" early; none of the shared meshes reaches the reuse yet).
  for (const char* variant : {"plain", "unmerged", "onto"})
    EXPECT_LE(std::count_if(param.attempts.begin(), param.attempts.end(),
                            [&](const tmesh::ParametrizationAttempt& a) { return a.name == variant; }),
              1)
        << name << ": " << variant << " solved more than once";
  EXPECT_TRUE(resultLogged) << name << ": the result is none of the logged attempts";
}

#define REQUIRE_SHARED()                                                                                           \
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes not found at " TMESH_SHARED_MESHES

} // namespace

TEST(Parametrization, CubeWithAxisField) {
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("cube.obj");
  Features features = sharpFeatures(mesh);
  ASSERT_EQ(features.featureEdges.size(), 12u * 13u);
  CrossField field = cubeField(mesh);
  Parametrization param = computeParametrization(mesh, features, field);
  checkParametrization(mesh, features, field, param, "cube.obj");
  ASSERT_EQ(param.singularVertices.size(), 8u);
  for (int v : param.singularVertices) EXPECT_EQ(param.vertexQuarterIndex[v], 1);
  // Each cube side is an integer number of units long: the corners sit at integer points.
  EXPECT_EQ(param.stiffeningIterations, 0);
}

TEST(Parametrization, TorusWithMajorCircleField) {
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("torus.obj");
  Features features = sharpFeatures(mesh);
  ASSERT_TRUE(features.featureEdges.empty());
  CrossField field = torusField(mesh);
  Parametrization param = computeParametrization(mesh, features, field);
  checkParametrization(mesh, features, field, param, "torus.obj");
  EXPECT_TRUE(param.singularVertices.empty());
  // A torus needs two independent loops in its cut graph, each with its own free translation.
  EXPECT_GE(param.cutSegments, 2);
  EXPECT_EQ(param.freeTranslations, 2);
}

TEST(Parametrization, OpenCylinderWithAxisField) {
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("cylinder_open.obj");
  Features features = sharpFeatures(mesh);
  CrossField field = zField(mesh);
  Parametrization param = computeParametrization(mesh, features, field);
  checkParametrization(mesh, features, field, param, "cylinder_open.obj");
  EXPECT_TRUE(param.singularVertices.empty());
  EXPECT_GT(param.cutEdges, 0); // the two boundary loops must be joined by a cut
}

TEST(Parametrization, RejectsBadInput) {
  auto [V, F] = tmesh::testing::cubeMesh(2);
  Mesh mesh = buildMesh(V, F);
  CrossField field = cubeField(mesh);
  Features features = sharpFeatures(mesh);
  ParametrizationOptions bad;
  bad.unitInEdgeLengths = 0;
  tmesh::testing::expectInvalid([&] { computeParametrization(mesh, features, field, bad); }, "unitInEdgeLengths");
  CrossField wrong;
  wrong.faceDir = RowMatrixXd::Zero(3, 3);
  tmesh::testing::expectInvalid([&] { computeParametrization(mesh, features, wrong); }, "faceDir");
}

TEST(Parametrization, StiffeningMinGainRepairsAtThePlateau) {
  // sculpt.obj's first solve: 29 bad triangles after rounding, then 10, 8, 7, 8, 6, 9, 6, 8: past 29 -> 10 most
  // iterations remove a triangle or two. With a minimal gain of one half, the repair is tried after two iterations
  // (plateauRepairPatience) without removing half of the count; it ends clean there, so the solve stops after 29, 10,
  // 8, 7: five solves earlier than without.
  REQUIRE_SHARED();
  MeshOptions fileOrder; // the numbers above are of the file's order (not re-indexed)
  fileOrder.reorderMinTriangles = -1;
  Mesh mesh = tmesh::testing::loadShared("sculpt.obj", fileOrder);
  Features features = detectFeatures(mesh);
  CrossField field = computeCrossField(mesh, features);
  ParametrizationOptions none;
  none.stiffeningMinGain = 0;
  const Parametrization every = computeParametrization(mesh, features, field, none);
  const Parametrization byDefault = computeParametrization(mesh, features, field);
  EXPECT_EQ(byDefault.uv, every.uv); // below plateauRepairMinUnknowns the default changes nothing
  ParametrizationOptions o;
  o.stiffeningMinGain = 0.5;
  o.plateauRepairMinUnknowns = 0; // sculpt's system is small: by default no trial runs on it
  const Parametrization gain = computeParametrization(mesh, features, field, o);
  checkParametrization(mesh, features, field, gain, "sculpt.obj (min gain 0.5)");
  ASSERT_FALSE(gain.attempts.empty());
  ASSERT_FALSE(every.attempts.empty());
  const auto& a = gain.attempts.front().iterationBadTriangles;
  const auto& b = every.attempts.front().iterationBadTriangles;
  ASSERT_GE(b.size(), 6u);
  EXPECT_FALSE(every.attempts.front().repairedAtPlateau);
  EXPECT_TRUE(gain.attempts.front().repairedAtPlateau);
  EXPECT_LT(a.size(), b.size());
  EXPECT_EQ(a.size(), 4u);
  // Same weights, so the same solves as far as the shorter run goes.
  EXPECT_TRUE(std::equal(a.begin(), a.end(), b.begin()));
  // The trial came exactly when `patience` iterations in a row removed less than half of the count at the last one
  // that did.
  const int patience = ParametrizationOptions{}.plateauRepairPatience;
  int progress = a.front(), since = 0;
  for (size_t i = 1; i < a.size(); ++i) {
    EXPECT_LT(since, patience) << "iteration " << i << " ran after the plateau";
    if (a[i] <= progress - std::max(1, int(0.5 * progress))) progress = a[i], since = 0;
    else ++since;
  }
  EXPECT_EQ(since, patience);
  // A trial that does not end clean changes nothing: with the repair's budget at one iteration it cannot.
  o.maxRepairIterations = 1;
  ParametrizationOptions every1 = none;
  every1.maxRepairIterations = 1;
  const Parametrization g1 = computeParametrization(mesh, features, field, o);
  const Parametrization e1 = computeParametrization(mesh, features, field, every1);
  ASSERT_EQ(g1.attempts.size(), e1.attempts.size());
  for (size_t i = 0; i < g1.attempts.size(); ++i) {
    EXPECT_EQ(g1.attempts[i].iterationBadTriangles, e1.attempts[i].iterationBadTriangles) << i;
    EXPECT_FALSE(g1.attempts[i].repairedAtPlateau) << i;
  }
  EXPECT_EQ(g1.uv, e1.uv);
  ParametrizationOptions bad;
  bad.stiffeningMinGain = 1;
  tmesh::testing::expectInvalid([&] { computeParametrization(mesh, features, field, bad); }, "stiffeningMinGain");
}

/// The real pipeline up to here: detected features, computed cross-field, parametrization, on every shared mesh.
class ParametrizationShared : public ::testing::TestWithParam<std::string> {};

TEST_P(ParametrizationShared, ComputedFieldGivesSeamlessInjectiveMap) {
  REQUIRE_SHARED();
  const std::string name = GetParam();
  Mesh mesh = tmesh::testing::loadShared(name);
  Features features = detectFeatures(mesh);
  CrossField field = computeCrossField(mesh, features);
  Parametrization param = computeParametrization(mesh, features, field);
  // Zero flips and zero fold vertices on every shared mesh. (rockerarm's 20 flips went with mergeCloseSingularities and
  // its last 4 fold vertices with maxFoldMovePasses; casting's 4 flips with moveConesOntoFeatures, and its 6 fold
  // vertices, -1/4 cones realized with 90 instead of 450 degrees next to a 720-degree vertex around its small holes,
  // already folded in the continuous solve, with unfoldRings.) Casting is clean only in some orders of its triangles:
  // in its re-indexed order and in 2 of 3 random ones two fold vertices are left (the fine quads fill the cell around
  // them, QuadMesh::filledCells), in the file's order and the third none.
  checkParametrization(mesh, features, field, param, name, 0, name == "casting.obj" ? 2 : 0);
  // Our singularities (recomputed from faceDir) are the field's interior singularities, after the moves of cones onto
  // nearby feature curves and then the merges of close pairs; merges only ever happen one or two edges apart, and
  // nothing loses index.
  Eigen::VectorXi fieldQ = Eigen::VectorXi::Zero(mesh.numVertices());
  for (const auto& s : field.singularities)
    if (!mesh.om.is_boundary(mesh.om.vertex_handle(s.vertex))) fieldQ[s.vertex] = s.quarterIndex;
  const double reach = ParametrizationOptions{}.coneFeatureDistance * mesh.stats.diagonal;
  for (const auto& [target, cone] : param.featureConeMoves) {
    EXPECT_GT(features.featureDegree[target], 0) << name << ": cone " << cone << " moved to " << target;
    EXPECT_EQ(std::abs(fieldQ[cone]), 1) << name << ": moved cone " << cone;
    EXPECT_LE((mesh.V.row(target) - mesh.V.row(cone)).norm(), reach + 1e-12) << name << ": cone " << cone;
    fieldQ[target] += fieldQ[cone];
    fieldQ[cone] = 0;
  }
  for (const auto& m : param.singularityMerges) {
    bool close = false;
    for (auto w : mesh.om.vv_range(mesh.om.vertex_handle(m[0])))
      for (auto x : mesh.om.vv_range(w)) close = close || w.idx() == m[1] || x.idx() == m[1];
    EXPECT_TRUE(close) << name << ": merged singularities " << m[0] << " and " << m[1] << " are not close";
    fieldQ[m[0]] += fieldQ[m[1]];
    fieldQ[m[1]] = 0;
  }
  std::vector<int> fieldSingular;
  for (int v = 0; v < mesh.numVertices(); ++v)
    if (fieldQ[v] != 0) fieldSingular.push_back(v);
  EXPECT_EQ(param.singularVertices, fieldSingular) << name;
  for (int v : fieldSingular) EXPECT_EQ(param.vertexQuarterIndex[v], fieldQ[v]) << name << " vertex " << v;
  EXPECT_EQ(fieldQ.sum(), param.vertexQuarterIndex.sum()) << name;
  // A fold-move solve moved cones (moves the cut graph does not apply are not solved: they repeat the solve before).
  // "plain" after an "onto" that moved no cone would repeat it: then it is not solved.
  for (size_t i = 1; i < param.attempts.size(); ++i)
    if (param.attempts[i].name == "plain" && param.attempts[i - 1].name == "onto")
      EXPECT_NE(param.attempts[i].iterationBadTriangles, param.attempts[i - 1].iterationBadTriangles) << name;
  for (size_t i = 1; i < param.attempts.size(); ++i)
    if (param.attempts[i].name.rfind("fold moves", 0) == 0)
      EXPECT_NE(param.attempts[i].iterationBadTriangles, param.attempts[i - 1].iterationBadTriangles)
          << name << ": " << param.attempts[i].name;
}

INSTANTIATE_TEST_SUITE_P(Parametrization, ParametrizationShared,
                         ::testing::ValuesIn(tmesh::testing::sharedMeshParams()),
                         tmesh::testing::sharedMeshTestName);

/// Resolution: fandisk subdivided 1-to-4 once (58k triangles) and twice (231k), the same surface and features. The
/// feature iso-lines pull nearby cones out of their one-rings at every resolution; with the cones moved onto the curves
/// the map is clean with every feature edge on its iso-line (before, the release passes left 4 fold vertices at 58k,
/// since the edges they must free lie twice as many rings away, and took 16 s). At 231k the local repair needs 59
/// outer iterations (its budget grows with the mesh size); with the old fixed budget of 50 this vertex order kept 7
/// flips and ran 290 s of fallbacks to 6 fold vertices.
class ParametrizationScaling : public ::testing::TestWithParam<int> {};

TEST_P(ParametrizationScaling, SubdividedFandiskIsFoldFreeWithEveryFeatureAligned) {
  REQUIRE_SHARED();
  RowMatrixXd V0;
  std::vector<std::vector<int>> polys;
  readMeshFile(tmesh::testing::sharedMeshPath("fandisk.obj"), V0, polys);
  auto [V, F] = tmesh::testing::subdivideMidpoint(V0, trianglesFromPolygons(polys, false), GetParam());
  Mesh mesh = buildMesh(V, F);
  ASSERT_EQ(mesh.numFaces(), 14454 << (2 * GetParam()));
  Features features = detectFeatures(mesh);
  CrossField field = computeCrossField(mesh, features);
  Parametrization param = computeParametrization(mesh, features, field);
  const std::string name = "fandisk subdivided " + std::to_string(GetParam()) + "x";
  checkParametrization(mesh, features, field, param, name);
  EXPECT_EQ(param.releasedFeatureEdges, 0) << name;
  EXPECT_TRUE(param.conesMovedOntoFeatures) << name;
  EXPECT_FALSE(param.featureConeMoves.empty()) << name;
  EXPECT_EQ(param.vertexQuarterIndex.sum(), 4 * mesh.stats.eulerCharacteristic) << name;
}

INSTANTIATE_TEST_SUITE_P(Parametrization, ParametrizationScaling, ::testing::Values(1, 2),
                         [](const ::testing::TestParamInfo<int>& info) {
                           return "level" + std::to_string(info.param);
                         });

// Large meshes carry one elimination order of their vertices (Mesh::eliminationOrder, METIS on the edge graph), and
// the curvature smoothing, the cross field and the parametrization order their supernodal systems by it instead of
// running METIS on each. A torus subdivided 4x (147k triangles, 74k vertices): the order is a permutation; the field
// and the map come out as with each system's own METIS order (to roundoff); the factor stays within 1.25x of METIS's
// own (the wedges a whole cut branch refers to go last: at their vertices they made the 754k factor 7x larger).
TEST(ParametrizationOrder, LargeMeshesShareOneVertexOrder) {
  const auto base = tmesh::testing::torusMesh(24, 12);
  const auto small = tmesh::testing::subdivideMidpoint(base.first, base.second, 3); // 36864 triangles
  EXPECT_TRUE(buildMesh(small.first, small.second).eliminationOrder.empty());
  const auto sub = tmesh::testing::subdivideMidpoint(base.first, base.second, 4);
  const Mesh mesh = buildMesh(sub.first, sub.second);
  ASSERT_EQ(mesh.numFaces(), 147456);
  ASSERT_EQ(int(mesh.eliminationOrder.size()), mesh.numVertices());
  std::vector<int> seen(mesh.numVertices(), 0);
  for (int v : mesh.eliminationOrder) ++seen[v];
  EXPECT_EQ(std::count(seen.begin(), seen.end(), 1), mesh.numVertices());
  EXPECT_EQ(vertexEliminationOrder(mesh), mesh.eliminationOrder);

  Mesh own = mesh; // each system orders itself
  own.eliminationOrder.clear();
  const Features features = detectFeatures(mesh), featuresOwn = detectFeatures(own);
  ASSERT_EQ(features.curvatureMax.size(), featuresOwn.curvatureMax.size());
  for (int v = 0; v < mesh.numVertices(); ++v)
    ASSERT_NEAR(features.curvatureMax[v], featuresOwn.curvatureMax[v], 1e-8 * (1 + std::abs(features.curvatureMax[v])));
  const CrossField field = computeCrossField(mesh, features), fieldOwn = computeCrossField(own, features);
  EXPECT_EQ(field.vertexQuarterIndex, fieldOwn.vertexQuarterIndex);
  EXPECT_LT((field.faceDir - fieldOwn.faceDir).cwiseAbs().maxCoeff(), 1e-6);
  const Parametrization param = computeParametrization(mesh, features, field);
  const Parametrization paramOwn = computeParametrization(own, features, field);
  EXPECT_EQ(param.flippedTriangles, 0);
  EXPECT_EQ(param.stiffeningIterations, paramOwn.stiffeningIterations);
  EXPECT_LT((param.uv - paramOwn.uv).cwiseAbs().maxCoeff(), 1e-6);
  ASSERT_GT(paramOwn.eliminationFactorEntries, 0); // supernodal size
  EXPECT_LT(param.eliminationFactorEntries, 1.25 * paramOwn.eliminationFactorEntries);
}

TEST(ParametrizationSpeculation, SolvesBesideTheChainChangeNoResult) {
  // rockerarm's chain: "moved 0.2" and "moved 0.1" flip, "onto" is clean. Where a core is free, the half distance runs
  // beside the full one, and "plain" beside "onto" (then abandoned: "onto" is clean). With every core taken (as while
  // loose parts run on all of them) the chain runs one solve at a time; both give the same attempts and the same map
  // to the last bit. (On a machine with one hardware thread both are sequential.)
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("rockerarm.obj");
  const Features features = detectFeatures(mesh);
  const CrossField field = computeCrossField(mesh, features);
  const Parametrization beside = computeParametrization(mesh, features, field);
  std::vector<tmesh::detail::TakenCore> all;
  for (int t = 0; t < tmesh::detail::libraryThreads(); ++t)
    all.push_back(tmesh::detail::TakenCore::take());
  EXPECT_FALSE(tmesh::detail::TakenCore::anyFree());
  const Parametrization alone = computeParametrization(mesh, features, field);
  all.clear();
  EXPECT_EQ(tmesh::detail::TakenCore::anyFree(), tmesh::detail::libraryThreads() > 1);
  ASSERT_EQ(beside.attempts.size(), alone.attempts.size());
  for (size_t i = 0; i < alone.attempts.size(); ++i) {
    EXPECT_EQ(beside.attempts[i].name, alone.attempts[i].name) << i;
    EXPECT_EQ(beside.attempts[i].flippedTriangles, alone.attempts[i].flippedTriangles) << i;
    EXPECT_EQ(beside.attempts[i].iterationBadTriangles, alone.attempts[i].iterationBadTriangles) << i;
  }
  const auto speculative = [](const Parametrization& p) {
    return std::count_if(p.attempts.begin(), p.attempts.end(), [](const auto& a) { return a.speculative; });
  };
  EXPECT_EQ(speculative(alone), 0);
  EXPECT_EQ(speculative(beside), tmesh::detail::libraryThreads() > 1 ? 1 : 0); // "moved 0.1"
  ASSERT_GE(alone.attempts.size(), 3u);
  EXPECT_EQ(alone.attempts.back().name, "onto");
  EXPECT_EQ(beside.uv, alone.uv);
  EXPECT_EQ(beside.flippedTriangles, 0);
}

TEST(ParametrizationSpeculation, TheRepairOnTwoThreadsChangesNoResult) {
  // The flip repair splits its evaluations over a second thread while a core is free (TwoThreads in untangle.cpp):
  // rockerarm's chain repairs flips in its first attempts; with room for the helper beside the chain's own solves
  // (TMESH_THREADS=4) and with every core taken, the attempts and the map are the same to the last bit.
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("rockerarm.obj");
  const Features features = detectFeatures(mesh);
  const CrossField field = computeCrossField(mesh, features);
  const char* before = std::getenv("TMESH_THREADS");
  const std::string saved = before ? before : "";
  setenv("TMESH_THREADS", "4", 1);
  const Parametrization twoThreads = computeParametrization(mesh, features, field);
  std::vector<tmesh::detail::TakenCore> all;
  for (int t = 0; t < tmesh::detail::libraryThreads(); ++t)
    all.push_back(tmesh::detail::TakenCore::take());
  const Parametrization oneThread = computeParametrization(mesh, features, field);
  all.clear();
  if (before) setenv("TMESH_THREADS", saved.c_str(), 1);
  else unsetenv("TMESH_THREADS");
  ASSERT_EQ(twoThreads.attempts.size(), oneThread.attempts.size());
  int repaired = 0;
  for (size_t i = 0; i < oneThread.attempts.size(); ++i) {
    EXPECT_EQ(twoThreads.attempts[i].flipsBeforeRepair, oneThread.attempts[i].flipsBeforeRepair) << i;
    EXPECT_EQ(twoThreads.attempts[i].flippedTriangles, oneThread.attempts[i].flippedTriangles) << i;
    repaired += oneThread.attempts[i].flipsBeforeRepair;
  }
  EXPECT_GT(repaired, 0); // the repair ran (on flips left by stiffening)
  EXPECT_EQ(twoThreads.uv, oneThread.uv);
}

TEST(ParametrizationSpeculation, TwoThreadsRunsTheSecondTaskOnItsOwnThreadWhileACoreIsFree) {
  const char* before = std::getenv("TMESH_THREADS");
  const std::string saved = before ? before : "";
  setenv("TMESH_THREADS", "2", 1);
  for (int withCore = 1; withCore >= 0; --withCore) {
    std::vector<tmesh::detail::TakenCore> taken;
    if (!withCore) taken.push_back(tmesh::detail::TakenCore::take());
    tmesh::detail::TwoThreads two;
    EXPECT_EQ(bool(two), bool(withCore));
    EXPECT_FALSE(tmesh::detail::TakenCore::anyFree()); // the helper holds the free core
    for (int run = 0; run < 100; ++run) {
      std::thread::id mine, theirs;
      std::vector<int> halves(2, 0);
      two.run([&] { mine = std::this_thread::get_id(), halves[0] = run; },
              [&] { theirs = std::this_thread::get_id(), halves[1] = run; });
      EXPECT_EQ(halves, std::vector<int>(2, run));
      EXPECT_EQ(mine, std::this_thread::get_id());
      EXPECT_EQ(theirs != mine, bool(withCore));
    }
    // An exception of either task is rethrown once both are done (the other task still ran to its end).
    std::atomic<int> ran{0};
    EXPECT_THROW(two.run([&] { ++ran; }, [] { throw std::runtime_error("theirs"); }), std::runtime_error);
    EXPECT_THROW(two.run([] { throw std::runtime_error("mine"); }, [&] { ++ran; }), std::runtime_error);
    EXPECT_EQ(ran.load(), 2);
    two.run([&] { ++ran; }, [&] { ++ran; }); // and the helper goes on
    EXPECT_EQ(ran.load(), 4);
  }
  EXPECT_TRUE(tmesh::detail::TakenCore::anyFree()); // given back
  if (before) setenv("TMESH_THREADS", saved.c_str(), 1);
  else unsetenv("TMESH_THREADS");
}

TEST(ParametrizationSpeculation, AnAbandonedSolveStopsAtItsNextProgressCall) {
  // A computation that reports progress until told to stop: abandoned, it ends (the destructor waits for it), and a
  // result taken is the computation's own.
  std::atomic<int> calls{0};
  {
    tmesh::detail::Speculation<int> s(
        [&](const ProgressCallback& progress) {
          while (progress("test", 0.5)) ++calls, std::this_thread::sleep_for(std::chrono::milliseconds(1));
          return -1;
        },
        nullptr);
    if (!s.running()) GTEST_SKIP() << "no free core (one hardware thread)";
    while (calls < 3) std::this_thread::yield();
    s.abandon();
    EXPECT_FALSE(s.running());
  }
  const int after = calls;
  std::this_thread::sleep_for(std::chrono::milliseconds(5));
  EXPECT_EQ(calls, after);
  tmesh::detail::Speculation<int> t([](const ProgressCallback&) { return 42; }, nullptr);
  ASSERT_TRUE(t.running()); // the first one's core was given back
  EXPECT_EQ(t.take(), 42);
}

TEST(ParametrizationSpeculation, ProgressIsSerializedAndCancelStopsBothSolves) {
  // rockerarm again: the caller's callback is never called by two threads at once, a "false" from it stops the chain
  // (Cancelled) with the solve beside it, and no call comes after the throw.
  REQUIRE_SHARED();
  Mesh mesh = tmesh::testing::loadShared("rockerarm.obj");
  const Features features = detectFeatures(mesh);
  const CrossField field = computeCrossField(mesh, features);
  std::atomic<bool> inside{false}, overlapped{false};
  std::atomic<int> calls{0};
  int stopAt = 0;
  const ProgressCallback progress = [&](std::string_view, double) {
    if (inside.exchange(true)) overlapped = true;
    std::this_thread::sleep_for(std::chrono::microseconds(200));
    const bool go = ++calls < stopAt;
    inside = false;
    return go;
  };
  stopAt = 1 << 30;
  const Parametrization all = computeParametrization(mesh, features, field, {}, progress);
  EXPECT_FALSE(overlapped);
  ASSERT_GT(calls.load(), 20);
  stopAt = calls / 2, calls = 0; // in the middle of the chain
  EXPECT_THROW(computeParametrization(mesh, features, field, {}, progress), Cancelled);
  const int atThrow = calls;
  std::this_thread::sleep_for(std::chrono::milliseconds(50));
  EXPECT_EQ(calls.load(), atThrow);
  EXPECT_FALSE(overlapped);
}

TEST(ParametrizationSpeculation, TmeshThreadsBoundsTheLibrarysThreads) {
  // TMESH_THREADS=1: no core is free beside the caller's, so nothing runs beside the chain; unset, the CPUs of the
  // process's affinity mask; not a positive integer, ignored.
  const char* before = std::getenv("TMESH_THREADS");
  const std::string saved = before ? before : "";
  unsetenv("TMESH_THREADS");
  const int all = tmesh::detail::libraryThreads();
  EXPECT_GE(all, 1);
  setenv("TMESH_THREADS", "1", 1);
  EXPECT_EQ(tmesh::detail::libraryThreads(), 1);
  EXPECT_FALSE(tmesh::detail::TakenCore::anyFree());
  tmesh::detail::Speculation<int> none([](const ProgressCallback&) { return 1; }, nullptr);
  EXPECT_FALSE(none.running());
  setenv("TMESH_THREADS", "3", 1);
  EXPECT_EQ(tmesh::detail::libraryThreads(), 3);
  for (const char* bad : {"0", "-2", "two", "2x", ""}) {
    setenv("TMESH_THREADS", bad, 1);
    EXPECT_EQ(tmesh::detail::libraryThreads(), all) << "'" << bad << "'";
  }
  if (before) setenv("TMESH_THREADS", saved.c_str(), 1);
  else unsetenv("TMESH_THREADS");
}
