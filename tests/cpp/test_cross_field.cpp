// Tests for the vertex-based cross-field and the facet-field singularities (paper Section 4).
#include "test_meshes.h"
#include "tmesh/cross_field.h"

#include <gtest/gtest.h>

#include <chrono>
#include <ctime>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

namespace {

using namespace tmesh;
using Vec3 = Eigen::Vector3d;

std::string sharedMesh(const std::string& name) { return std::string(TMESH_SHARED_MESHES) + "/" + name; }

bool loadShared(const std::string& name, Mesh& mesh) {
  std::string path = sharedMesh(name);
  if (!std::filesystem::exists(path)) return false;
  RowMatrixXd V;
  std::vector<std::vector<int>> polys;
  readMeshFile(path, V, polys);
  mesh = buildMesh(V, trianglesFromPolygons(polys, false));
  return true;
}

#define LOAD_OR_SKIP(name, mesh)                                                                                   \
  Mesh mesh;                                                                                                       \
  if (!loadShared(name, mesh)) GTEST_SKIP() << "shared mesh folder " << TMESH_SHARED_MESHES << " has no " << name

/// Icosphere: icosahedron subdivided `levels` times, projected to the unit sphere.
Mesh makeIcosphere(int levels) {
  const auto arrays = tmesh::testing::icosphere(levels);
  return buildMesh(arrays.first, arrays.second);
}

/// Grid of n x m quads on a (u, v) parameter domain, mapped by `map`; wraps in u and/or v.
template <class Map>
Mesh makeGrid(int n, int m, bool wrapU, bool wrapV, Map map) {
  int nu = wrapU ? n : n + 1, nvv = wrapV ? m : m + 1;
  RowMatrixXd V(nu * nvv, 3);
  for (int j = 0; j < nvv; ++j)
    for (int i = 0; i < nu; ++i) V.row(j * nu + i) = map(double(i) / n, double(j) / m).transpose();
  RowMatrixXi F(2 * n * m, 3);
  int k = 0;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) {
      int a = j * nu + i, b = j * nu + (i + 1) % nu, c = ((j + 1) % nvv) * nu + (i + 1) % nu,
          d = ((j + 1) % nvv) * nu + i;
      F.row(k++) << a, b, c;
      F.row(k++) << a, c, d;
    }
  return buildMesh(V, F);
}

Mesh makeTorus(int n, int m, double R, double r) {
  return makeGrid(n, m, true, true, [&](double u, double v) {
    double a = 2 * M_PI * u, b = 2 * M_PI * v;
    return Vec3((R + r * std::cos(b)) * std::cos(a), (R + r * std::cos(b)) * std::sin(a), r * std::sin(b));
  });
}

Mesh makeOpenCylinder(int n, int m) {
  return makeGrid(n, m, true, false, [&](double u, double v) {
    double a = 2 * M_PI * u;
    return Vec3(0.5 * std::cos(a), 0.5 * std::sin(a), 2 * v - 1);
  });
}

/// Flat square grid (a disk with 4 boundary corners).
Mesh makeSquare(int n) {
  return makeGrid(n, n, false, false, [&](double u, double v) { return Vec3(u, v + 0.1 * u * u, 0.0); });
}

Mesh transformed(const Mesh& mesh, double scale, const Eigen::Matrix3d& R, const Vec3& t) {
  RowMatrixXd V = mesh.V;
  for (int i = 0; i < V.rows(); ++i) V.row(i) = (scale * (R * V.row(i).transpose()) + t).transpose();
  MeshOptions sameIds; // not re-indexed by the moved geometry: element i stays element i
  sameIds.reorderMinTriangles = -1;
  return buildMesh(V, mesh.F, sameIds);
}

struct FieldRun {
  Features features;
  CrossField field;
  double seconds = 0;
};

FieldRun runField(const Mesh& mesh, const FeatureOptions& fo = {}, const CrossFieldOptions& co = {}) {
  FieldRun r;
  // Processor time of this (single-threaded) process, so that other jobs on the machine do not count.
  std::clock_t t0 = std::clock();
  r.features = detectFeatures(mesh, fo);
  r.field = computeCrossField(mesh, r.features, co);
  r.seconds = double(std::clock() - t0) / CLOCKS_PER_SEC;
  return r;
}

std::map<int, int> singularityMap(const CrossField& field) {
  std::map<int, int> m;
  for (auto& s : field.singularities) m[s.vertex] = s.quarterIndex;
  return m;
}

/// Checks Poincare-Hopf and the consistency of the result arrays.
void checkPoincareHopf(const Mesh& mesh, const CrossField& field, const std::string& label) {
  long sum = 0;
  for (auto& s : field.singularities) sum += s.quarterIndex;
  EXPECT_EQ(sum, 4L * mesh.stats.eulerCharacteristic) << label;
  EXPECT_DOUBLE_EQ(field.indexSum, double(mesh.stats.eulerCharacteristic)) << label;
  for (size_t i = 1; i < field.singularities.size(); ++i)
    EXPECT_LT(field.singularities[i - 1].vertex, field.singularities[i].vertex) << label;
  Eigen::VectorXi q = facetFieldQuarterIndices(mesh, field.faceDir);
  EXPECT_EQ(long(q.sum()), 4L * mesh.stats.eulerCharacteristic) << label;
}

/// Every face touching a feature edge has a cross direction along each of its feature edges (within 1e-6 rad),
/// except faces with two feature edges that are not at a multiple of 90 degrees, which must align with one of them.
void checkFeatureAlignment(const Mesh& mesh, const Features& features, const CrossField& field,
                           const std::string& label) {
  const auto& om = mesh.om;
  int checked = 0;
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Vec3 d = field.faceDir.row(f).transpose();
    ASSERT_NEAR(d.norm(), 1.0, 1e-9) << label << " face " << f;
    Vec3 a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    Vec3 n = (b - a).cross(c - a).normalized();
    EXPECT_NEAR(d.dot(n), 0.0, 1e-9) << label << " face " << f << " direction not tangent";
    std::vector<double> errs;
    for (auto h : om.fh_range(om.face_handle(f))) {
      if (!features.isFeatureEdge[om.edge_handle(h).idx()]) continue;
      Vec3 e = (mesh.V.row(om.to_vertex_handle(h).idx()) - mesh.V.row(om.from_vertex_handle(h).idx())).transpose();
      double ang = std::atan2(d.cross(e).norm(), d.dot(e)); // [0, pi]
      double q = std::fmod(ang, 0.5 * M_PI);
      errs.push_back(std::min(q, 0.5 * M_PI - q));
    }
    if (errs.empty()) continue;
    ++checked;
    double best = *std::min_element(errs.begin(), errs.end());
    EXPECT_LT(best, 1e-6) << label << " face " << f << " not along its feature edge";
  }
  EXPECT_GT(checked, 0) << label << ": no face touches a feature edge";
}

} // namespace

TEST(CrossField, PoincareHopfGeneratedMeshes) {
  struct Case {
    std::string name;
    Mesh mesh;
    int chi;
  };
  std::vector<Case> cases;
  cases.push_back({"icosphere", makeIcosphere(3), 2});
  cases.push_back({"torus", makeTorus(40, 16, 1.0, 0.35), 0});
  cases.push_back({"open cylinder", makeOpenCylinder(30, 12), 0});
  cases.push_back({"square", makeSquare(12), 1});
  for (auto& c : cases) {
    ASSERT_EQ(c.mesh.stats.eulerCharacteristic, c.chi) << c.name;
    FieldRun r = runField(c.mesh);
    checkPoincareHopf(c.mesh, r.field, c.name);
    if (c.mesh.stats.boundaryEdges > 0) checkFeatureAlignment(c.mesh, r.features, r.field, c.name);
    std::cout << "[ info ] " << c.name << ": " << r.field.singularities.size() << " singularities\n";
  }
}

TEST(CrossField, CylinderAndTorusHaveNoSingularities) {
  // A boundary-aligned field on an open cylinder and the smoothest field on a torus of revolution are regular.
  Mesh cyl = makeOpenCylinder(30, 12);
  FieldRun r = runField(cyl);
  EXPECT_EQ(r.field.singularities.size(), 0u);
  Mesh torus = makeTorus(40, 16, 1.0, 0.35);
  FieldRun t = runField(torus);
  EXPECT_EQ(t.field.singularities.size(), 0u);
  EXPECT_EQ(t.field.unconstrainedComponents, 0) << "the torus should have salient (anisotropic) vertices";
}

TEST(CrossField, SquareCornersAreQuarterSingularities) {
  Mesh sq = makeSquare(12);
  FieldRun r = runField(sq);
  auto m = singularityMap(r.field);
  ASSERT_EQ(m.size(), 4u);
  const int n = 12;
  std::set<int> corners = {0, n, (n + 1) * n, (n + 1) * (n + 1) - 1};
  for (auto [v, q] : m) {
    EXPECT_EQ(q, 1) << "vertex " << v;
    EXPECT_TRUE(corners.count(sq.vertexOrigin[v])) << "singularity at vertex " << v << " is not a corner of the square";
  }
}

TEST(CrossField, PoincareHopfAndAlignmentOnSharedMeshes) {
  const std::vector<std::string> names = {"fandisk.obj", "rockerarm.obj", "joint.obj", "sculpt.obj", "holes3.obj",
                                          "casting.obj", "cube.obj", "torus.obj", "cylinder_open.obj", "sphere.obj"};
  if (!std::filesystem::exists(sharedMesh("fandisk.obj"))) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  for (const auto& name : names) {
    Mesh mesh;
    ASSERT_TRUE(loadShared(name, mesh)) << name;
    FieldRun r = runField(mesh);
    checkPoincareHopf(mesh, r.field, name);
    if (!r.features.featureEdges.empty() || mesh.stats.boundaryEdges > 0)
      checkFeatureAlignment(mesh, r.features, r.field, name);
    int pos = 0, neg = 0, salient = 0, corners = 0;
    for (auto& s : r.field.singularities) (s.quarterIndex > 0 ? pos : neg)++;
    for (char c : r.features.isSalient) salient += c;
    for (char c : r.features.isFeatureCorner) corners += c;
    std::cout << "[ info ] " << name << ": F=" << mesh.numFaces() << " chi=" << mesh.stats.eulerCharacteristic
              << " featureEdges=" << r.features.featureEdges.size() << " corners=" << corners
              << " salient=" << salient << " singularities=" << r.field.singularities.size() << " (+" << pos << " -"
              << neg << ") cpu=" << r.seconds << " s\n";
  }
}

TEST(CrossField, CubeHasExactlyEightCornerSingularities) {
  LOAD_OR_SKIP("cube.obj", mesh);
  FieldRun r = runField(mesh);
  ASSERT_EQ(r.features.featureEdges.size(), 12u * 13u) << "12 cube edges of 13 mesh edges each";
  auto m = singularityMap(r.field);
  EXPECT_EQ(m.size(), 8u);
  for (auto [v, q] : m) {
    EXPECT_EQ(q, 1) << "vertex " << v;
    Vec3 p = mesh.V.row(v).transpose();
    EXPECT_NEAR(p.cwiseAbs().minCoeff(), 0.5, 1e-12) << "singularity at vertex " << v << " is not a cube corner";
    EXPECT_TRUE(r.features.isFeatureCorner[v]);
  }
  checkFeatureAlignment(mesh, r.features, r.field, "cube");
  // Every side of the cube is flat and bounded by feature edges, so the facet field is along the cube's axes.
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Vec3 d = r.field.faceDir.row(f).transpose().cwiseAbs();
    EXPECT_NEAR(d.maxCoeff(), 1.0, 1e-9) << "face " << f << " direction " << d.transpose();
  }
}

TEST(CrossField, InvariantUnderRigidMotionAndScaling) {
  std::vector<std::string> names = {"fandisk.obj", "cube.obj", "sculpt.obj"};
  Eigen::Matrix3d R = Eigen::AngleAxisd(0.7, Vec3(1, 2, 3).normalized()).toRotationMatrix();
  for (const auto& name : names) {
    Mesh mesh;
    if (!loadShared(name, mesh)) GTEST_SKIP() << "no shared mesh " << name;
    FieldRun base = runField(mesh);
    auto ref = singularityMap(base.field);
    ASSERT_FALSE(ref.empty()) << name;
    for (auto [scale, rot] : std::vector<std::pair<double, bool>>{{1e-3, false}, {1e3, false}, {1.0, true}, {7.3, true}}) {
      Mesh moved = transformed(mesh, scale, rot ? R : Eigen::Matrix3d::Identity(), Vec3(0.3, -2.0, 5.0) * scale);
      FieldRun r = runField(moved);
      EXPECT_EQ(r.features.featureEdges, base.features.featureEdges) << name << " scale " << scale << " rot " << rot;
      EXPECT_EQ(r.features.isSalient, base.features.isSalient) << name << " scale " << scale << " rot " << rot;
      EXPECT_EQ(singularityMap(r.field), ref) << name << " scale " << scale << " rot " << rot;
      // The facet field itself moves with the mesh.
      double worst = 0;
      int off = 0;
      for (int f = 0; f < mesh.numFaces(); ++f) {
        Vec3 d0 = (rot ? R : Eigen::Matrix3d::Identity()) * base.field.faceDir.row(f).transpose();
        Vec3 d1 = r.field.faceDir.row(f).transpose();
        double ang = std::atan2(d0.cross(d1).norm(), d0.dot(d1));
        double q = std::fmod(ang, 0.5 * M_PI);
        double err = std::min(q, 0.5 * M_PI - q);
        worst = std::max(worst, err);
        off += err > 1e-6;
      }
      // Round-off is amplified only where the field nearly cancels (next to singular feature corners).
      EXPECT_LT(worst, 1e-2) << name << " scale " << scale << " rot " << rot;
      EXPECT_LE(off, mesh.numFaces() / 1000) << name << " scale " << scale << " rot " << rot;
      if (off) std::cout << "[ info ] " << name << ": " << off << " faces moved by more than 1e-6 rad (worst " << worst << ")\n";
    }
  }
}

TEST(CrossField, SoftFeatureAlignmentStillSatisfiesPoincareHopf) {
  LOAD_OR_SKIP("fandisk.obj", mesh);
  CrossFieldOptions co;
  co.hardFeatureAlignment = false;
  FieldRun r = runField(mesh, {}, co);
  checkPoincareHopf(mesh, r.field, "fandisk soft");
  for (char c : r.field.vertexFixed) EXPECT_EQ(c, 0);
  for (int e : r.field.faceFeatureEdge) EXPECT_EQ(e, -1);
  // Soft, but still close: most faces along a feature edge are within 5 degrees of it.
  const auto& om = mesh.om;
  int touching = 0, close = 0;
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Vec3 d = r.field.faceDir.row(f).transpose();
    for (auto h : om.fh_range(om.face_handle(f))) {
      if (!r.features.isFeatureEdge[om.edge_handle(h).idx()]) continue;
      Vec3 e = (mesh.V.row(om.to_vertex_handle(h).idx()) - mesh.V.row(om.from_vertex_handle(h).idx())).transpose();
      double q = std::fmod(std::atan2(d.cross(e).norm(), d.dot(e)), 0.5 * M_PI);
      ++touching;
      close += std::min(q, 0.5 * M_PI - q) < 5 * M_PI / 180;
    }
  }
  std::cout << "[ info ] soft alignment: " << close << " of " << touching << " face/feature-edge pairs within 5 deg\n";
  EXPECT_GT(close, 0.9 * touching);
}

TEST(CrossField, FandiskHasAFewDozenSingularities) { // its speed: the benchmark (BENCHMARKS.md, field seconds)
  LOAD_OR_SKIP("fandisk.obj", mesh);
  FieldRun r = runField(mesh);
  std::cout << "[ info ] fandisk: " << r.field.singularities.size() << " singularities in " << r.seconds << " s\n";
  EXPECT_GE(r.field.singularities.size(), 8u);  // the corners of the fan need some
  EXPECT_LE(r.field.singularities.size(), 60u); // the paper's figure shows a few dozen
}

TEST(CrossField, OutputsAreConsistent) {
  LOAD_OR_SKIP("fandisk.obj", mesh);
  FieldRun r = runField(mesh);
  const CrossField& c = r.field;
  ASSERT_EQ(c.vertexAngle.size(), mesh.numVertices());
  ASSERT_EQ(int(c.edgeMatching.size()), mesh.numEdges());
  int nonzero = 0;
  for (int v = 0; v < mesh.numVertices(); ++v) {
    Vec3 n = c.vertexNormal.row(v).transpose(), x = c.vertexFrameX.row(v).transpose(),
         d = c.vertexDir.row(v).transpose();
    EXPECT_NEAR(n.norm(), 1, 1e-9);
    EXPECT_NEAR(x.norm(), 1, 1e-9);
    EXPECT_NEAR(d.norm(), 1, 1e-9);
    EXPECT_NEAR(n.dot(x), 0, 1e-9);
    EXPECT_NEAR(n.dot(d), 0, 1e-9);
  }
  for (int m : c.edgeMatching) {
    EXPECT_GE(m, 0);
    EXPECT_LT(m, 4);
    nonzero += m != 0;
  }
  EXPECT_GT(nonzero, 0);
  // On fixed feature vertices the vertex field is along a feature edge.
  const auto& om = mesh.om;
  for (int v = 0; v < mesh.numVertices(); ++v) {
    if (!c.vertexFixed[v] || r.features.isFeatureCorner[v]) continue;
    Vec3 d = c.vertexDir.row(v).transpose();
    double best = 10;
    for (auto h : om.voh_range(om.vertex_handle(v))) {
      if (!r.features.isFeatureEdge[om.edge_handle(h).idx()]) continue;
      Vec3 e = (mesh.V.row(om.to_vertex_handle(h).idx()) - mesh.V.row(v)).transpose();
      e -= e.dot(Vec3(c.vertexNormal.row(v))) * Vec3(c.vertexNormal.row(v));
      double ang = std::atan2(d.cross(e).norm(), d.dot(e));
      double q = std::fmod(ang, 0.5 * M_PI);
      best = std::min(best, std::min(q, 0.5 * M_PI - q));
    }
    EXPECT_LT(best, 0.2) << "fixed vertex " << v;
  }
}

TEST(CrossField, RejectsMismatchedFeatures) {
  Mesh sphere = makeIcosphere(1);
  Features f;
  EXPECT_THROW(computeCrossField(sphere, f), InvalidInput);
  Features ok = detectFeatures(sphere);
  CrossFieldOptions bad;
  bad.salientWeight = -1;
  EXPECT_THROW(computeCrossField(sphere, ok, bad), InvalidInput);
  RowMatrixXd wrong(3, 3);
  EXPECT_THROW(facetFieldQuarterIndices(sphere, wrong), InvalidInput);
}

TEST(CrossField, SeveralComponents) {
  // A sphere (no constraint: eigenproblem) next to a torus (salient vertices) and a second sphere.
  Mesh a = makeIcosphere(2), b = makeTorus(40, 16, 1.0, 0.35);
  RowMatrixXd V(2 * a.numVertices() + b.numVertices(), 3);
  RowMatrixXi F(2 * a.numFaces() + b.numFaces(), 3);
  V << a.V, b.V.rowwise() + Eigen::RowVector3d(5, 0, 0), a.V.rowwise() + Eigen::RowVector3d(-5, 0, 0);
  F << a.F, b.F.array() + a.numVertices(), a.F.array() + a.numVertices() + b.numVertices();
  Mesh mesh = buildMesh(V, F);
  ASSERT_EQ(mesh.stats.eulerCharacteristic, 4);
  FieldRun r = runField(mesh);
  EXPECT_EQ(r.field.unconstrainedComponents, 2);
  checkPoincareHopf(mesh, r.field, "three components");
  // Each component satisfies Poincare-Hopf on its own, and each sphere has the 8 singularities of the smoothest field.
  long s0 = 0, s1 = 0, s2 = 0;
  int n0 = 0, n2 = 0;
  for (auto& s : r.field.singularities) {
    const int v = mesh.vertexOrigin[s.vertex]; // the components by the caller's vertex ids
    if (v < a.numVertices()) s0 += s.quarterIndex, ++n0;
    else if (v < a.numVertices() + b.numVertices()) s1 += s.quarterIndex;
    else s2 += s.quarterIndex, ++n2;
  }
  EXPECT_EQ(s0, 8);
  EXPECT_EQ(s1, 0);
  EXPECT_EQ(s2, 8);
  EXPECT_EQ(n0, 8);
  EXPECT_EQ(n2, 8);
}
