// Tests for feature detection: sharp/boundary/user edges, feature corners, curvature and salient ridges.
#include "tmesh/features.h"

#include "test_meshes.h"

#include <Eigen/Geometry>
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

namespace {

using namespace tmesh;
using Vec3 = Eigen::Vector3d;

/// Options that keep the caller's ids (no re-indexing by geometry): the tests below address the vertices and edges
/// of their synthetic meshes by construction, and compare moved copies element by element.
MeshOptions keepIds() {
  MeshOptions o;
  o.reorderMinTriangles = -1;
  return o;
}

std::string featureMeshPath(const std::string& name) { return std::string(TMESH_SHARED_MESHES) + "/" + name; }

bool loadFeatureMesh(const std::string& name, Mesh& mesh) {
  if (!std::filesystem::exists(featureMeshPath(name))) return false;
  RowMatrixXd V;
  std::vector<std::vector<int>> polys;
  readMeshFile(featureMeshPath(name), V, polys);
  mesh = buildMesh(V, trianglesFromPolygons(polys, false));
  return true;
}

/// (n+1) x (m+1) grid over [x0, x1] x [y0, y1] with heights z(x, y), counter-clockwise seen from +z.
template <class Height>
Mesh heightField(int n, double x0, double x1, Height z) {
  RowMatrixXd V((n + 1) * (n + 1), 3);
  for (int j = 0; j <= n; ++j)
    for (int i = 0; i <= n; ++i) {
      double x = x0 + (x1 - x0) * i / n, y = x0 + (x1 - x0) * j / n;
      V.row(j * (n + 1) + i) << x, y, z(x, y);
    }
  RowMatrixXi F(2 * n * n, 3);
  int k = 0;
  for (int j = 0; j < n; ++j)
    for (int i = 0; i < n; ++i) {
      int a = j * (n + 1) + i, b = a + 1, c = a + n + 2, d = a + n + 1;
      if ((i + j) % 2) {
        F.row(k++) << a, b, c;
        F.row(k++) << a, c, d;
      } else {
        F.row(k++) << a, b, d;
        F.row(k++) << b, c, d;
      }
    }
  return buildMesh(V, F, keepIds());
}

/// Closed UV sphere-like surface of revolution: a torus with radii R, r, n x m quads.
Mesh torusMesh(int n, int m, double R, double r) {
  RowMatrixXd V(n * m, 3);
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) {
      double a = 2 * M_PI * i / n, b = 2 * M_PI * j / m;
      V.row(j * n + i) << (R + r * std::cos(b)) * std::cos(a), (R + r * std::cos(b)) * std::sin(a), r * std::sin(b);
    }
  RowMatrixXi F(2 * n * m, 3);
  int k = 0;
  for (int j = 0; j < m; ++j)
    for (int i = 0; i < n; ++i) {
      int a = j * n + i, b = j * n + (i + 1) % n, c = ((j + 1) % m) * n + (i + 1) % n, d = ((j + 1) % m) * n + i;
      F.row(k++) << a, b, c;
      F.row(k++) << a, c, d;
    }
  return buildMesh(V, F, keepIds());
}

bool noSharpEdge(const Mesh& mesh) {
  for (int e = 0; e < mesh.numEdges(); ++e)
    if (dihedralAngle(mesh, e) > 35.0 * M_PI / 180) return false;
  return true;
}

int countOf(const std::vector<char>& v) {
  int n = 0;
  for (char c : v) n += c != 0;
  return n;
}

} // namespace

TEST(Features, CubeSharpEdgesAndCorners) {
  Mesh mesh;
  if (!loadFeatureMesh("cube.obj", mesh)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  Features f = detectFeatures(mesh);
  EXPECT_EQ(f.featureEdges.size(), 12u * 13u);
  EXPECT_EQ(f.sharpEdgeCount, 12 * 13);
  EXPECT_EQ(countOf(f.isFeatureEdge), 12 * 13);
  const auto& om = mesh.om;
  for (int e : f.featureEdges) {
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    Vec3 a = mesh.V.row(om.from_vertex_handle(h).idx()), b = mesh.V.row(om.to_vertex_handle(h).idx());
    // Both endpoints lie on two faces of the cube: two coordinates are +-0.5.
    for (const Vec3& p : {a, b}) EXPECT_GE((p.cwiseAbs().array() > 0.5 - 1e-12).count(), 2);
  }
  EXPECT_EQ(countOf(f.isFeatureCorner), 8);
  for (int v = 0; v < mesh.numVertices(); ++v) {
    Vec3 p = mesh.V.row(v);
    int onFaces = int((p.cwiseAbs().array() > 0.5 - 1e-12).count());
    EXPECT_EQ(bool(f.isFeatureCorner[v]), onFaces == 3) << "vertex " << v;
    EXPECT_EQ(f.featureDegree[v], onFaces == 3 ? 3 : onFaces == 2 ? 2 : 0) << "vertex " << v;
  }
  // The cube's sides are flat: no curvature, nothing salient.
  EXPECT_EQ(countOf(f.isSalient), 0);
  FeatureOptions blunt;
  blunt.sharpAngleDegrees = 95; // the cube's edges bend by 90 degrees
  EXPECT_TRUE(detectFeatures(mesh, blunt).featureEdges.empty());
}

TEST(Features, BoundaryEdgesAreFeatures) {
  Mesh mesh;
  if (!loadFeatureMesh("cylinder_open.obj", mesh)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  Features f = detectFeatures(mesh);
  EXPECT_TRUE(f.featureEdges.empty());
  int boundary = 0;
  for (int e = 0; e < mesh.numEdges(); ++e) {
    bool b = mesh.om.is_boundary(mesh.om.edge_handle(e));
    boundary += b;
    EXPECT_EQ(bool(f.isFeatureEdge[e]), b) << "edge " << e;
  }
  EXPECT_EQ(boundary, 100);
  // A circle of 50 segments turns by 7.2 degrees per vertex: no corners.
  EXPECT_EQ(countOf(f.isFeatureCorner), 0);
  for (int v = 0; v < mesh.numVertices(); ++v)
    EXPECT_EQ(f.featureDegree[v], mesh.om.is_boundary(mesh.om.vertex_handle(v)) ? 2 : 0);
}

TEST(Features, UserEdgesAreValidated) {
  // 16 segments around the tube turn by 22.5 degrees per vertex (below the 30-degree corner angle).
  Mesh mesh = torusMesh(20, 16, 1.0, 0.3);
  // A closed loop of edges around the tube (vertices j * n, j = 0..m-1) and an open chain along the ring.
  RowMatrixXi user(16 + 3, 2);
  for (int j = 0; j < 16; ++j) user.row(j) << j * 20, ((j + 1) % 16) * 20;
  user.row(16) << 5, 6;
  user.row(17) << 6, 7;
  user.row(18) << 7, 6; // duplicate, reversed
  FeatureOptions noSharp;
  noSharp.sharpAngleDegrees = 179;
  Features f = detectFeatures(mesh, noSharp, user);
  EXPECT_EQ(f.featureEdges.size(), 18u);
  EXPECT_EQ(f.userEdgeCount, 18);
  EXPECT_EQ(f.featureDegree[0], 2);
  EXPECT_EQ(f.featureDegree[6], 2);
  EXPECT_TRUE(f.isFeatureCorner[5]); // chain ends
  EXPECT_TRUE(f.isFeatureCorner[7]);
  EXPECT_FALSE(f.isFeatureCorner[6]);
  EXPECT_FALSE(f.isFeatureCorner[20]);
  RowMatrixXi bad(2, 2);
  bad << 0, 20, 0, 2; // (0, 2) is not an edge
  try {
    detectFeatures(mesh, noSharp, bad);
    ADD_FAILURE() << "a non-edge pair was accepted";
  } catch (const InvalidInput& e) {
    EXPECT_NE(std::string(e.what()).find("(0, 2)"), std::string::npos) << e.what();
  }
  RowMatrixXi outOfRange(1, 2);
  outOfRange << 0, 100000;
  EXPECT_THROW(detectFeatures(mesh, noSharp, outOfRange), InvalidInput);
  RowMatrixXi loop(1, 2);
  loop << 3, 3;
  EXPECT_THROW(detectFeatures(mesh, noSharp, loop), InvalidInput);
  RowMatrixXi wrongShape(1, 3);
  wrongShape << 0, 1, 2;
  EXPECT_THROW(detectFeatures(mesh, noSharp, wrongShape), InvalidInput);
}

TEST(Features, OptionsAreValidated) {
  Mesh mesh = torusMesh(12, 6, 1.0, 0.3);
  FeatureOptions o;
  o.sharpAngleDegrees = 0;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
  o = {};
  o.curvatureSmoothingRings = -1;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
  o = {};
  o.salientAnisotropy = 0.5;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
  o = {};
  o.minSharpComponentEdges = 0;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
  o = {};
  o.curvatureRadius = -0.1;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
  o.curvatureRadius = NAN;
  EXPECT_THROW(detectFeatures(mesh, o), InvalidInput);
}

/// fandisk subdivided 1-to-4 (midpoint: the same faceted surface, finer triangles): the sharp edges double with every
/// level, and with curvatureRadius 0.025 salient ridge vertices grow like points on fixed curves (about 2x per level),
/// because the curvature is measured at a fixed fraction of the diagonal. With the ring smoothing alone (curvatureRadius 0) the creases between
/// the coarse facets become ridges as the triangles shrink (their discrete curvature grows like 1 / edge length):
/// 94 / 536 / 2524 salient vertices at 14k / 58k / 231k triangles, and the cross field followed them into 42
/// singularities at 231k instead of 32.
TEST(Features, RidgesDoNotGrowWithTheResolution) {
  if (!std::filesystem::exists(featureMeshPath("fandisk.obj"))) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  RowMatrixXd V0;
  std::vector<std::vector<int>> polys;
  readMeshFile(featureMeshPath("fandisk.obj"), V0, polys);
  const RowMatrixXi F0 = trianglesFromPolygons(polys, false);
  std::vector<int> salient, sharp;
  int salientRingsOnly = 0;
  FeatureOptions fixedScale;
  fixedScale.curvatureRadius = 0.025;
  for (int level = 0; level <= 2; ++level) {
    auto [V, F] = tmesh::testing::subdivideMidpoint(V0, F0, level);
    Mesh mesh = buildMesh(V, F);
    Features f = detectFeatures(mesh, fixedScale);
    salient.push_back(countOf(f.isSalient));
    sharp.push_back(f.sharpEdgeCount);
    if (level == 0) EXPECT_EQ(f.curvatureSmoothingLength, 0.0) << "the rings reach far enough on the original";
    else EXPECT_GT(f.curvatureSmoothingLength, 0.0) << "level " << level;
    if (level == 2) {
      FeatureOptions ringsOnly;
      ringsOnly.curvatureRadius = 0;
      salientRingsOnly = countOf(detectFeatures(mesh, ringsOnly).isSalient);
    }
  }
  std::printf("[features] fandisk salient vertices per level: %d %d %d (rings only at level 2: %d)\n", salient[0],
              salient[1], salient[2], salientRingsOnly);
  ASSERT_GT(salient[0], 0);
  for (int level = 1; level <= 2; ++level) {
    EXPECT_EQ(sharp[level], 2 * sharp[level - 1]) << "level " << level;
    EXPECT_LE(salient[level], 5 * salient[level - 1] / 2) << "level " << level;
    EXPECT_GE(salient[level], salient[level - 1]) << "level " << level;
  }
  EXPECT_GT(salientRingsOnly, 4 * salient[1]) << "the failure this guards against did not show without the radius";
}

TEST(Features, CurvatureOfTorusAndSphere) {
  // Torus R = 1, r = 0.3: the tube curvature is 1/r everywhere; the other one is cos(b) / (R + r cos(b)).
  const double R = 1.0, r = 0.3;
  Mesh mesh = torusMesh(120, 40, R, r);
  Features f = detectFeatures(mesh);
  for (int v = 0; v < mesh.numVertices(); ++v) {
    Vec3 p = mesh.V.row(v);
    double rho = std::hypot(p.x(), p.y());
    double cosb = (rho - R) / r;
    double k2 = cosb / (R + r * cosb);
    EXPECT_NEAR(f.curvatureMax[v], 1 / r, 0.05 / r) << "vertex " << v;
    EXPECT_NEAR(f.curvatureMin[v], k2, 0.1) << "vertex " << v;
    // The maximal curvature direction goes around the tube: perpendicular to the ring direction (-y, x, 0).
    Vec3 ring(-p.y(), p.x(), 0);
    EXPECT_LT(std::abs(ring.normalized().dot(Vec3(f.principalMax.row(v)))), 0.1) << "vertex " << v;
    EXPECT_NEAR(Vec3(f.principalMax.row(v)).dot(Vec3(f.principalMin.row(v))), 0, 1e-9);
  }
  // Scaling by s divides curvatures by s.
  RowMatrixXd V = mesh.V * 1e3;
  Mesh big = buildMesh(V, mesh.F, keepIds());
  Features g = detectFeatures(big);
  EXPECT_LT((g.curvatureMax * 1e3 - f.curvatureMax).cwiseAbs().maxCoeff(), 1e-9 * f.curvatureMax.cwiseAbs().maxCoeff());
  EXPECT_LT((g.curvatureMin * 1e3 - f.curvatureMin).cwiseAbs().maxCoeff(), 1e-9 * f.curvatureMax.cwiseAbs().maxCoeff());

  Mesh sphere;
  if (!loadFeatureMesh("sphere.obj", sphere)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  Features s = detectFeatures(sphere);
  for (int v = 0; v < sphere.numVertices(); ++v) {
    EXPECT_NEAR(s.curvatureMin[v], 1.0, 0.05);
    EXPECT_NEAR(s.curvatureMax[v], 1.0, 0.05);
  }
  EXPECT_EQ(countOf(s.isSalient), 0) << "a sphere is umbilic everywhere";
}

TEST(Features, RidgeAndValleyOfAHeightField) {
  for (double sign : {1.0, -1.0}) {
    Mesh mesh = heightField(40, -1, 1, [&](double x, double y) { return sign * 0.5 * std::exp(-x * x / 0.16); });
    // Gentle enough that no edge is sharp (about 18 degrees at the crest).
    ASSERT_TRUE(noSharpEdge(mesh));
    Features f = detectFeatures(mesh);
    // The crest (x = 0) is a ridge (a valley for the negative bump); the bump's feet are lines of the other kind.
    int crest = 0;
    for (int v = 0; v < mesh.numVertices(); ++v) {
      if (!f.isSalient[v]) continue;
      Vec3 p = mesh.V.row(v);
      EXPECT_GE(f.ridgeStrength[v], 1.0);
      // The field follows the direction across the line (x).
      EXPECT_GT(std::abs(Vec3(f.salientDirection.row(v)).x()), 0.9);
      if (f.ridgeType[v] == (sign > 0 ? 1 : -1)) {
        ++crest;
        EXPECT_LT(std::abs(p.x()), 0.06) << "salient vertex " << v << " off the crest";
      } else {
        EXPECT_GT(std::abs(p.x()), 0.3) << "salient vertex " << v << " of the other kind on the crest";
      }
    }
    EXPECT_GE(crest, 30) << "the crest line (41 vertices, 39 interior) should be salient; sign " << sign;
    FeatureOptions high;
    high.ridgeThreshold = 1e6;
    EXPECT_EQ(countOf(detectFeatures(mesh, high).isSalient), 0);
  }
}

TEST(Features, SalientDetectionIsScaleAndMotionIndependent) {
  std::vector<std::string> names = {"fandisk.obj", "rockerarm.obj", "holes3.obj"};
  Eigen::Matrix3d R = Eigen::AngleAxisd(1.1, Vec3(-1, 0.5, 2).normalized()).toRotationMatrix();
  for (const auto& name : names) {
    Mesh mesh;
    if (!loadFeatureMesh(name, mesh)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
    Features base = detectFeatures(mesh);
    ASSERT_GT(countOf(base.isSalient), 0) << name;
    for (double scale : {1e-3, 1e3, 1.0}) {
      RowMatrixXd V = mesh.V;
      for (int i = 0; i < V.rows(); ++i)
        V.row(i) = (scale * (scale == 1.0 ? R : Eigen::Matrix3d::Identity()) * V.row(i).transpose()).transpose();
      Features f = detectFeatures(buildMesh(V, mesh.F, keepIds())); // element i stays element i
      EXPECT_EQ(f.isSalient, base.isSalient) << name << " scale " << scale;
      EXPECT_EQ(f.ridgeType, base.ridgeType) << name << " scale " << scale;
      EXPECT_EQ(f.isFeatureEdge, base.isFeatureEdge) << name << " scale " << scale;
      EXPECT_EQ(f.isFeatureCorner, base.isFeatureCorner) << name << " scale " << scale;
    }
  }
}

TEST(Features, SmallSharpSetsAreDropped) {
  Mesh mesh;
  if (!loadFeatureMesh("rockerarm.obj", mesh)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
  FeatureOptions all, four;
  all.minSharpComponentEdges = 1;
  all.minSharpContrast = four.minSharpContrast = 0; // the size filter alone
  Features f1 = detectFeatures(mesh, all), f4 = detectFeatures(mesh, four);
  EXPECT_EQ(f1.droppedSharpEdges, 0);
  EXPECT_GT(f4.droppedSharpEdges, 0);
  EXPECT_EQ(f4.sharpEdgeCount + f4.droppedSharpEdges, f1.sharpEdgeCount);
  EXPECT_EQ(int(f4.featureEdges.size()), f4.sharpEdgeCount);
  // Fandisk's sharp edges form one connected set: nothing is dropped there.
  Mesh fandisk;
  ASSERT_TRUE(loadFeatureMesh("fandisk.obj", fandisk));
  EXPECT_EQ(detectFeatures(fandisk).droppedSharpEdges, 0);
}

/// A scanned cube: a cube of 20 x 20 quads per face whose vertices are moved along the normal by up to 0.4 of an edge
/// (a fixed pseudo-random pattern). The noise bends many edges beyond the 35-degree sharp angle, but the surface
/// around them bends as much (contrast 2-4), so they are curvature for the field, not feature curves; the cube's own
/// edges bend 90 degrees in that noise (contrast above 5) and stay features. Edges the user marks stay features
/// whatever their contrast. On the shared meshes every CAD edge (contrast 13-120) is kept and rockerarm's scan noise
/// (contrast 3-5) goes.
TEST(Features, LowContrastCreasesAreCurvatureNotFeatures) {
  const int n = 20;
  auto [V, F] = tmesh::testing::cubeMesh(n);
  const double h = 1.0 / n;
  for (int v = 0; v < V.rows(); ++v) {
    const Vec3 p = V.row(v).transpose();
    const double noise = 0.2 * h * std::sin(12.9898 * v + 78.233 * std::sin(v * 0.37)); // in [-0.2 h, 0.2 h]
    Vec3 normal = Vec3::Zero();
    int faces = 0;
    for (int k = 0; k < 3; ++k)
      if (std::abs(std::abs(p[k]) - 0.5) < 1e-9) normal[k] = p[k] > 0 ? 1 : -1, ++faces; // the faces it lies on
    if (faces == 1) V.row(v) += noise * normal.transpose(); // the cube's edges stay straight

  }
  const Mesh scanned = buildMesh(V, F);
  FeatureOptions keepAll;
  keepAll.minSharpContrast = 0;
  const Features all = detectFeatures(scanned, keepAll), f = detectFeatures(scanned);
  const auto cubeEdge = [&](int e) {
    auto hh = scanned.om.halfedge_handle(scanned.om.edge_handle(e), 0);
    const Vec3 a = scanned.V.row(scanned.om.from_vertex_handle(hh).idx()).transpose(),
               b = scanned.V.row(scanned.om.to_vertex_handle(hh).idx()).transpose();
    int onEdge = 0; // coordinates at +-0.5 (up to the noise) shared by both ends: two on a cube edge
    for (int k = 0; k < 3; ++k) onEdge += std::abs(std::abs(a[k]) - 0.5) < 0.5 * h && std::abs(a[k] - b[k]) < 0.5 * h;
    return onEdge >= 2;
  };
  int cubeEdges = 0, noiseEdges = 0;
  for (int e : all.featureEdges) cubeEdge(e) ? ++cubeEdges : ++noiseEdges;
  EXPECT_EQ(cubeEdges, 12 * n);
  EXPECT_GE(noiseEdges, 20) << "the noise should make sharp edges";
  for (int e : f.featureEdges) {
    EXPECT_TRUE(cubeEdge(e)) << "edge " << e << " of the noise is a feature";
  }
  EXPECT_EQ(int(f.featureEdges.size()), 12 * n);
  EXPECT_EQ(f.lowContrastSharpEdges, noiseEdges);
  // Marked by the user, a noise edge stays a feature.
  RowMatrixXi user(1, 2);
  for (int e : all.featureEdges)
    if (!cubeEdge(e)) {
      auto hh = scanned.om.halfedge_handle(scanned.om.edge_handle(e), 0);
      user << scanned.om.from_vertex_handle(hh).idx(), scanned.om.to_vertex_handle(hh).idx();
      break;
    }
  EXPECT_EQ(detectFeatures(scanned, {}, user).featureEdges.size(), size_t(12 * n + 1));

  for (const char* name : {"cube.obj", "fandisk.obj", "casting.obj", "joint.obj", "sculpt.obj", "rockerarm.obj"}) {
    Mesh mesh;
    if (!loadFeatureMesh(name, mesh)) GTEST_SKIP() << "no shared meshes in " TMESH_SHARED_MESHES;
    const Features kept = detectFeatures(mesh), every = detectFeatures(mesh, keepAll);
    if (std::string(name) == "rockerarm.obj") {
      EXPECT_LT(kept.featureEdges.size() * 10, every.featureEdges.size()) << name;
      EXPECT_EQ(int(kept.featureEdges.size()) + kept.lowContrastSharpEdges, int(every.featureEdges.size())) << name;
    } else {
      EXPECT_EQ(kept.lowContrastSharpEdges, 0) << name;
      EXPECT_EQ(kept.isFeatureEdge, every.isFeatureEdge) << name;
    }
  }
}
