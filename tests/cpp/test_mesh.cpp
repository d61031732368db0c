// Validation and repair of input meshes: one test per bad-input class, each asserting the specific error.
#include "test_meshes.h"

#include "tmesh/mesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <limits>
#include <numeric>
#include <random>

using namespace tmesh;
using tmesh::testing::expectInvalid;

namespace {

RowMatrixXd quadV() {
  RowMatrixXd V(4, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  return V;
}
RowMatrixXi quadF() {
  RowMatrixXi F(2, 3);
  F << 0, 1, 2, 0, 2, 3;
  return F;
}

/// Triangle f of `m` has the corners of the caller's triangle faceOrigin[f] of F, in the same cyclic order.
bool sameCycle(const Mesh& m, int f, const RowMatrixXi& F) {
  const int o = m.faceOrigin[f];
  for (int r = 0; r < 3; ++r) {
    bool same = true;
    for (int k = 0; k < 3; ++k) same = same && m.vertexOrigin[m.F(f, k)] == F(o, (k + r) % 3);
    if (same) return true;
  }
  return false;
}

} // namespace

TEST(MeshValidation, EmptyMeshIsRejected) {
  expectInvalid([] { buildMesh(RowMatrixXd(0, 3), RowMatrixXi(0, 3)); }, "no vertices");
  expectInvalid([] { buildMesh(quadV(), RowMatrixXi(0, 3)); }, "no triangles");
}

TEST(MeshValidation, IndexOutOfRangeNamesTriangle) {
  RowMatrixXi F = quadF();
  F(1, 2) = 7;
  expectInvalid([&] { buildMesh(quadV(), F); }, "triangle 1 references vertex 7");
  F(1, 2) = -1;
  expectInvalid([&] { buildMesh(quadV(), F); }, "triangle 1 references vertex -1");
}

TEST(MeshValidation, NonFiniteCoordinatesNameVertex) {
  RowMatrixXd V = quadV();
  V(2, 1) = std::numeric_limits<double>::quiet_NaN();
  expectInvalid([&] { buildMesh(V, quadF()); }, "vertex 2 has a non-finite coordinate");
  V(2, 1) = std::numeric_limits<double>::infinity();
  expectInvalid([&] { buildMesh(V, quadF()); }, "vertex 2 has a non-finite coordinate");
}

// Non-manifold edges and vertices and flipped triangles are repaired by default (test_mesh_repair.cpp); with
// RepairPolicy::Reject each is an error naming the first offending element.
static MeshOptions rejecting() {
  MeshOptions o;
  o.repair = RepairPolicy::Reject;
  return o;
}

TEST(MeshValidation, NonManifoldEdgeIsRejected) {
  // Three triangles around the edge (0, 1).
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1;
  RowMatrixXi F(3, 3);
  F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  expectInvalid([&] { buildMesh(V, F, rejecting()); }, "non-manifold edge between vertices 0 and 1");
}

TEST(MeshValidation, BowtieVertexIsRejected) {
  // Two triangles touching only at vertex 0.
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0;
  RowMatrixXi F(2, 3);
  F << 0, 1, 2, 0, 3, 4;
  expectInvalid([&] { buildMesh(V, F, rejecting()); }, "non-manifold vertex 0");
}

TEST(MeshValidation, InconsistentOrientationIsRejected) {
  RowMatrixXi F = quadF();
  F.row(1) << 0, 3, 2; // the flipped second triangle traverses 2 -> 0 like the first
  expectInvalid([&] { buildMesh(quadV(), F, rejecting()); }, "inconsistent orientation");
}

TEST(MeshValidation, MoebiusStripIsRejectedAsNonOrientable) {
  const auto mesh_VF = tmesh::testing::moebiusStrip(12);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  expectInvalid([&] { buildMesh(V, F, rejecting()); }, "non-orientable");
  expectInvalid([&] { buildMesh(V, F); }, "non-orientable"); // no repair can orient it
}

TEST(MeshValidation, PolygonsAreRejectedUnlessTriangulated) {
  std::vector<std::vector<int>> polys = {{0, 1, 2, 3}};
  expectInvalid([&] { trianglesFromPolygons(polys, false); }, "face 0 has 4 corners");
  RowMatrixXi F = trianglesFromPolygons(polys, true);
  ASSERT_EQ(F.rows(), 2);
  Mesh m = buildMesh(quadV(), F);
  EXPECT_EQ(m.stats.triangles, 2);
  EXPECT_EQ(m.stats.boundaryLoops, 1);
}

TEST(MeshRepair, DuplicateVerticesAreMergedOrRejected) {
  // The quad with vertex 0 duplicated as vertex 4 in the second triangle: an open seam.
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0, 0, 0;
  RowMatrixXi F(2, 3);
  F << 0, 1, 2, 4, 2, 3;
  MeshOptions reject;
  reject.repair = RepairPolicy::Reject;
  expectInvalid([&] { buildMesh(V, F, reject); }, "vertices 0 and 4 are duplicates");
  Mesh m = buildMesh(V, F);
  EXPECT_EQ(m.stats.vertices, 4);
  EXPECT_EQ(m.stats.edges, 5);
  ASSERT_FALSE(m.warnings.empty());
  EXPECT_NE(m.warnings[0].find("merged"), std::string::npos);
}

TEST(MeshRepair, UnreferencedVerticesAreRemovedOrRejected) {
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 5, 5, 5;
  MeshOptions reject;
  reject.repair = RepairPolicy::Reject;
  expectInvalid([&] { buildMesh(V, quadF(), reject); }, "vertex 4 is not referenced");
  Mesh m = buildMesh(V, quadF());
  EXPECT_EQ(m.stats.vertices, 4);
  EXPECT_EQ(m.vertexOrigin, (std::vector<int>{0, 1, 2, 3}));
}

TEST(MeshRepair, DuplicateAndRepeatedCornerTrianglesAreDropped) {
  RowMatrixXi F(4, 3);
  F << 0, 1, 2, 0, 2, 3, 1, 2, 0, 0, 0, 3;
  MeshOptions reject;
  reject.repair = RepairPolicy::Reject;
  expectInvalid([&] { buildMesh(quadV(), F, reject); }, "triangle 3 is degenerate");
  Mesh m = buildMesh(quadV(), F);
  EXPECT_EQ(m.stats.triangles, 2);
  EXPECT_EQ(m.faceOrigin, (std::vector<int>{0, 1}));
  EXPECT_EQ(m.warnings.size(), 2u);
}

TEST(MeshRepair, ZeroAreaTriangleIsFlippedAwayOrRejected) {
  // Vertex 4 lies on the edge (0, 2) of the square: triangle (0, 4, 2) is a zero-area sliver between two triangles.
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0, 0.5, 0.5, 0;
  RowMatrixXi F(4, 3);
  F << 0, 1, 4, 1, 2, 4, 0, 4, 3, 4, 2, 3;
  // That mesh is fine; now make a true sliver: replace (4, 2, 3) and (0, 4, 3) by (0, 2, 3) and a zero-area (0, 4, 2).
  F.resize(4, 3);
  F << 0, 1, 4, 1, 2, 4, 0, 4, 2, 0, 2, 3;
  MeshOptions reject;
  reject.repair = RepairPolicy::Reject;
  expectInvalid([&] { buildMesh(V, F, reject); }, "triangle 2 has zero area");
  Mesh m = buildMesh(V, F);
  EXPECT_EQ(m.stats.triangles, 4);
  for (int f = 0; f < m.numFaces(); ++f) {
    Eigen::Vector3d a = m.V.row(m.F(f, 0)), b = m.V.row(m.F(f, 1)), c = m.V.row(m.F(f, 2));
    EXPECT_GT((b - a).cross(c - a).norm(), 1e-9) << "face " << f;
  }
}

TEST(MeshStats, ClosedAndOpenAndMultiComponent) {
  const auto mesh_VF = tmesh::testing::cubeMesh(3);
  const RowMatrixXd& V = mesh_VF.first;
  const RowMatrixXi& F = mesh_VF.second;
  Mesh cube = buildMesh(V, F);
  EXPECT_EQ(cube.stats.eulerCharacteristic, 2);
  EXPECT_EQ(cube.stats.genus, 0);
  EXPECT_EQ(cube.stats.boundaryLoops, 0);
  EXPECT_EQ(cube.stats.components, 1);
  EXPECT_EQ(cube.stats.sharpEdges, 12 * 3);

  const auto mesh_TVTF = tmesh::testing::torusMesh(20, 12);
  const RowMatrixXd& TV = mesh_TVTF.first;
  const RowMatrixXi& TF = mesh_TVTF.second;
  Mesh torus = buildMesh(TV, TF);
  EXPECT_EQ(torus.stats.eulerCharacteristic, 0);
  EXPECT_EQ(torus.stats.genus, 1);

  Mesh open = buildMesh(quadV(), quadF());
  EXPECT_EQ(open.stats.boundaryLoops, 1);
  EXPECT_EQ(open.stats.eulerCharacteristic, 1);
  EXPECT_EQ(open.stats.genus, 0);

  // Two disjoint cubes: two components.
  RowMatrixXd V2(2 * V.rows(), 3);
  V2 << V, (V.array() + 5.0).matrix();
  RowMatrixXi F2(2 * F.rows(), 3);
  F2 << F, (F.array() + int(V.rows())).matrix();
  Mesh two = buildMesh(V2, F2);
  EXPECT_EQ(two.stats.components, 2);
  EXPECT_EQ(two.stats.eulerCharacteristic, 4);
  EXPECT_EQ(two.stats.genus, 0);
}

TEST(MeshFiles, ReadersAndMalformedFiles) {
  namespace fs = std::filesystem;
  fs::path dir = fs::temp_directory_path() / "tmesh_test_files";
  fs::create_directories(dir);
  {
    std::ofstream(dir / "quad.obj") << "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nf 1 2 3 4\n";
    std::ofstream(dir / "tri.off") << "OFF\n3 1 0\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n";
    std::ofstream(dir / "truncated.off") << "OFF\n3 1 0\n0 0 0\n1 0\n";
    std::ofstream(dir / "garbage.ply") << "this is not a ply file\n";
    std::ofstream(dir / "mesh.xyz") << "1 2 3\n";
  }
  RowMatrixXd V;
  std::vector<std::vector<int>> faces;
  readMeshFile((dir / "quad.obj").string(), V, faces);
  EXPECT_EQ(V.rows(), 4);
  ASSERT_EQ(faces.size(), 1u);
  EXPECT_EQ(faces[0].size(), 4u);
  readMeshFile((dir / "tri.off").string(), V, faces);
  EXPECT_EQ(V.rows(), 3);
  EXPECT_EQ(faces.size(), 1u);
  expectInvalid([&] { readMeshFile((dir / "missing.obj").string(), V, faces); }, "no such file");
  expectInvalid([&] { readMeshFile((dir / "mesh.xyz").string(), V, faces); }, "unsupported format");
  expectInvalid([&] { readMeshFile((dir / "garbage.ply").string(), V, faces); }, "cannot read");
  expectInvalid([&] { readMeshFile((dir / "truncated.off").string(), V, faces); }, "cannot read");
}

TEST(MeshFiles, SharedMeshesLoadWithDocumentedStats) {
  struct Expect {
    const char* name;
    int v, f, chi, loops, genus;
  };
  const Expect expected[] = {{"fandisk.obj", 7229, 14454, 2, 0, 0},      {"rockerarm.obj", 10044, 20088, 0, 0, 1},
                             {"joint.obj", 20902, 41808, -2, 0, 2},      {"sculpt.obj", 3669, 7342, -2, 0, 2},
                             {"holes3.obj", 5884, 11776, -4, 0, 3},      {"casting.obj", 18410, 36852, -16, 0, 9},
                             {"cube.obj", 1016, 2028, 2, 0, 0},          {"torus.obj", 2000, 4000, 0, 0, 1},
                             {"cylinder_open.obj", 1050, 2000, 0, 2, 0}, {"sphere.obj", 2562, 5120, 2, 0, 0}};
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes folder not found: " TMESH_SHARED_MESHES;
  for (const auto& e : expected) {
    Mesh m = tmesh::testing::loadShared(e.name);
    EXPECT_EQ(m.stats.vertices, e.v) << e.name;
    EXPECT_EQ(m.stats.triangles, e.f) << e.name;
    EXPECT_EQ(m.stats.eulerCharacteristic, e.chi) << e.name;
    EXPECT_EQ(m.stats.boundaryLoops, e.loops) << e.name;
    EXPECT_EQ(m.stats.genus, e.genus) << e.name;
    EXPECT_EQ(m.stats.components, 1) << e.name;
    EXPECT_TRUE(m.warnings.empty()) << e.name;
  }
}

// Meshes are re-indexed along the surface (MeshOptions::reorderMinTriangles); the origin maps lead back to every
// input triangle with its corners in their cyclic order, and meshes below a threshold (or with it negative) keep the
// caller's order.
TEST(MeshReorder, SubdividedMeshIsReindexedAlongTheSurface) {
  const auto base = tmesh::testing::torusMesh(24, 12);
  const auto sub = tmesh::testing::subdivideMidpoint(base.first, base.second, 3); // 36864 triangles
  const RowMatrixXd& V = sub.first;
  const RowMatrixXi& F = sub.second;
  // Mean spread of a triangle's corner indices, relative to the vertex count.
  auto spread = [](const RowMatrixXi& T, int nv) {
    double sum = 0;
    for (int f = 0; f < T.rows(); ++f) sum += T.row(f).maxCoeff() - T.row(f).minCoeff();
    return sum / T.rows() / nv;
  };
  MeshOptions keep;
  keep.reorderMinTriangles = int(F.rows()) + 1;
  const Mesh kept = buildMesh(V, F, keep);
  for (int i = 0; i < kept.numVertices(); ++i) ASSERT_EQ(kept.vertexOrigin[i], i);
  for (int f = 0; f < kept.numFaces(); ++f) ASSERT_EQ(kept.faceOrigin[f], f);
  EXPECT_EQ(kept.F, F);

  const MeshOptions always; // the default: every mesh
  EXPECT_EQ(always.reorderMinTriangles, 0);
  const Mesh m = buildMesh(V, F, always);
  ASSERT_EQ(m.numFaces(), F.rows());
  ASSERT_EQ(m.numVertices(), V.rows());
  std::vector<int> seenV(V.rows(), 0), seenF(F.rows(), 0);
  for (int v = 0; v < m.numVertices(); ++v) {
    ++seenV[m.vertexOrigin[v]];
    EXPECT_EQ(m.V.row(v), V.row(m.vertexOrigin[v]));
  }
  bool moved = false;
  for (int f = 0; f < m.numFaces(); ++f) {
    ++seenF[m.faceOrigin[f]];
    moved = moved || m.faceOrigin[f] != f;
    ASSERT_TRUE(sameCycle(m, f, F)) << f;
  }
  EXPECT_TRUE(moved);
  EXPECT_EQ(std::count(seenV.begin(), seenV.end(), 1), V.rows()); // both maps are permutations
  EXPECT_EQ(std::count(seenF.begin(), seenF.end(), 1), F.rows());
  // The subdivision lists every level's midpoints after the older vertices; along the curve a triangle's corners
  // are close in memory.
  const double before = spread(F, int(V.rows())), after = spread(m.F, m.numVertices());
  EXPECT_GT(before, 0.1);
  EXPECT_LT(after, 0.02) << before;
  // The same surface: statistics agree.
  EXPECT_EQ(m.stats.eulerCharacteristic, kept.stats.eulerCharacteristic);
  EXPECT_EQ(m.stats.edges, kept.stats.edges);
  EXPECT_NEAR(m.stats.area, kept.stats.area, 1e-9 * kept.stats.area);
  // Repair and re-indexing together: a duplicated triangle is dropped, the rest still map back.
  RowMatrixXi F2(F.rows() + 1, 3);
  F2 << F, F.row(7);
  const Mesh r = buildMesh(V, F2, always);
  EXPECT_EQ(r.numFaces(), F.rows());
  for (int f = 0; f < r.numFaces(); ++f) {
    ASSERT_LT(r.faceOrigin[f], F.rows());
    ASSERT_TRUE(sameCycle(r, f, F2)) << f;
  }
  MeshOptions never;
  never.reorderMinTriangles = -1;
  EXPECT_EQ(buildMesh(V, F, never).F, F);
}

// The re-indexed mesh depends on the geometry alone: the same surface with its triangles and vertices shuffled and
// each triangle's corners rotated gives the same arrays, so every stage after it gives the same layout.
TEST(MeshReorder, ShuffledInputGivesTheSameMesh) {
  const auto [V, F] = tmesh::testing::icosphere(3);
  MeshOptions always;
  always.reorderMinTriangles = 0;
  const Mesh a = buildMesh(V, F, always);
  std::mt19937 rng(5);
  std::vector<int> vperm(V.rows()), fperm(F.rows());
  std::iota(vperm.begin(), vperm.end(), 0);
  std::iota(fperm.begin(), fperm.end(), 0);
  std::shuffle(vperm.begin(), vperm.end(), rng);
  std::shuffle(fperm.begin(), fperm.end(), rng);
  RowMatrixXd Vs(V.rows(), 3);
  for (int v = 0; v < V.rows(); ++v) Vs.row(vperm[v]) = V.row(v);
  RowMatrixXi Fs(F.rows(), 3);
  for (int f = 0; f < F.rows(); ++f) {
    const int r = int(rng() % 3);
    for (int k = 0; k < 3; ++k) Fs(fperm[f], k) = vperm[F(f, (k + r) % 3)];
  }
  const Mesh b = buildMesh(Vs, Fs, always);
  EXPECT_EQ(a.V, b.V);
  EXPECT_EQ(a.F, b.F);
  for (int f = 0; f < a.numFaces(); ++f) EXPECT_EQ(fperm[a.faceOrigin[f]], b.faceOrigin[f]);
}
