// What a Blender user brings: non-manifold edges and vertices, flipped triangles, coarse meshes and loose parts.
// buildMesh repairs the first three on a copy (with warnings); runPipeline refines coarse meshes and lays out each
// component on its own. Checked on real geometry: the repaired mesh is a manifold whose triangles are all the
// input's, every result triangle is in a patch, and the merged T-mesh of several parts validates.
#include "test_meshes.h"

#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <numeric>
#include <set>

using namespace tmesh;
namespace fs = std::filesystem;

namespace {

bool hasWarning(const std::vector<std::string>& warnings, const std::string& needle) {
  return std::any_of(warnings.begin(), warnings.end(),
                     [&](const std::string& w) { return w.find(needle) != std::string::npos; });
}

/// The surface area of the triangles (V, F).
double surfaceArea(const RowMatrixXd& V, const RowMatrixXi& F) {
  double area = 0;
  for (int f = 0; f < F.rows(); ++f) {
    const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
    area += 0.5 * (b - a).cross(c - a).norm();
  }
  return area;
}

/// Every input triangle is in the repaired mesh exactly once (repairs of topology never drop a triangle).
void expectAllTrianglesKept(const Mesh& m, int inputTriangles) {
  std::vector<int> origin = m.faceOrigin;
  std::sort(origin.begin(), origin.end());
  std::vector<int> all(inputTriangles);
  std::iota(all.begin(), all.end(), 0);
  EXPECT_EQ(origin, all);
}

/// The 12-triangle cube of Blender's default scene (every vertex a corner, no vertex free).
tmesh::testing::MeshArrays blenderCube(double shift = 0) {
  RowMatrixXd V(8, 3);
  V << -1, -1, -1, 1, -1, -1, 1, 1, -1, -1, 1, -1, -1, -1, 1, 1, -1, 1, 1, 1, 1, -1, 1, 1;
  V.col(0).array() += shift;
  RowMatrixXi F(12, 3);
  F << 0, 2, 1, 0, 3, 2, 4, 5, 6, 4, 6, 7, 0, 1, 5, 0, 5, 4, 1, 2, 6, 1, 6, 5, 2, 3, 7, 2, 7, 6, 3, 0, 4, 3, 4, 7;
  return {V, F};
}

/// Every triangle of the result (refined or not) has a patch, and the patches tile the fine quads.
void expectEveryTriangleInAPatch(const LayoutResult& r) {
  ASSERT_TRUE(r.trianglePatches && r.tmesh && r.quads);
  for (int f = 0; f < r.trianglePatches->patch.size(); ++f)
    ASSERT_GE(r.trianglePatches->patch[f], 0) << f;
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
}

} // namespace

TEST(MeshRepair, NonManifoldEdgeIsSplitIntoSheets) {
  // A plate of two triangles across the edge (0, 1) and a fin standing on that edge: the plate stays whole (its
  // triangles continue each other), the fin gets its own copies of 0 and 1.
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 0.5, 1, 0, 0.5, -1, 0, 0.5, 0, 1;
  RowMatrixXi F(3, 3);
  F << 0, 1, 2, 1, 0, 3, 0, 1, 4;
  const Mesh m = buildMesh(V, F);
  expectAllTrianglesKept(m, 3);
  EXPECT_TRUE(hasWarning(m.warnings, "split 1 non-manifold edges")) << m.warnings.front();
  EXPECT_EQ(m.stats.components, 2);
  EXPECT_EQ(m.numVertices(), 7);
  // The plate's triangles share an edge in the result; the fin shares none with them.
  int plateA = -1, plateB = -1, fin = -1;
  for (int f = 0; f < m.numFaces(); ++f)
    (m.faceOrigin[f] == 0 ? plateA : m.faceOrigin[f] == 1 ? plateB : fin) = f;
  auto shared = [&](int f, int g) {
    int n = 0;
    for (int i = 0; i < 3; ++i)
      for (int j = 0; j < 3; ++j)
        n += m.F(f, i) == m.F(g, j);
    return n;
  };
  EXPECT_EQ(shared(plateA, plateB), 2);
  EXPECT_EQ(shared(plateA, fin), 0);
  EXPECT_EQ(shared(plateB, fin), 0);
  for (int v = 0; v < m.numVertices(); ++v)
    EXPECT_TRUE(m.V.row(v) == V.row(m.vertexOrigin[v])) << v;
}

TEST(MeshRepair, BowtieVertexIsSplitPerFan) {
  RowMatrixXd V(5, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0;
  RowMatrixXi F(2, 3);
  F << 0, 1, 2, 0, 3, 4;
  const Mesh m = buildMesh(V, F);
  expectAllTrianglesKept(m, 2);
  EXPECT_TRUE(hasWarning(m.warnings, "split 1 non-manifold vertices")) << m.warnings.front();
  EXPECT_EQ(m.numVertices(), 6);
  EXPECT_EQ(m.stats.components, 2);
  EXPECT_EQ(std::count(m.vertexOrigin.begin(), m.vertexOrigin.end(), 0), 2);
}

TEST(MeshRepair, MergingCoincidentVerticesNeverMakesABowtie) {
  // Two triangles touching at a point that the input lists twice (vertices 0 and 5, as Suzanne's eyes do): the merge
  // of duplicates is undone where it would make a bowtie, each copy keeping the caller's own id.
  RowMatrixXd V(6, 3);
  V << 0, 0, 0, 1, 0, 0, 1, 1, 0, -1, 0, 0, -1, -1, 0, 0, 0, 0;
  RowMatrixXi F(2, 3);
  F << 0, 1, 2, 5, 3, 4;
  const Mesh m = buildMesh(V, F);
  EXPECT_EQ(m.numVertices(), 6);
  std::vector<int> origin = m.vertexOrigin;
  std::sort(origin.begin(), origin.end());
  EXPECT_EQ(origin, (std::vector<int>{0, 1, 2, 3, 4, 5}));
}

TEST(MeshRepair, FlippedTrianglesAreReorientedToTheMajority) {
  // Blender's cube with two of its twelve triangles reversed: the ten keep their orientation, the two are turned.
  auto [V, F] = blenderCube();
  std::swap(F(3, 1), F(3, 2));
  std::swap(F(8, 1), F(8, 2));
  const Mesh m = buildMesh(V, F);
  EXPECT_TRUE(hasWarning(m.warnings, "re-oriented 2 triangles")) << m.warnings.front();
  const auto [V0, F0] = blenderCube();
  for (int f = 0; f < m.numFaces(); ++f) {
    const int o = m.faceOrigin[f];
    // Same cyclic order as the unflipped cube's triangle (in the caller's vertex ids).
    const auto caller = [&](int k) { return m.vertexOrigin[m.F(f, k)]; };
    bool same = false;
    for (int r = 0; r < 3; ++r)
      same = same || (caller(0) == F0(o, r) && caller(1) == F0(o, (r + 1) % 3) && caller(2) == F0(o, (r + 2) % 3));
    EXPECT_TRUE(same) << o;
  }
  EXPECT_EQ(m.stats.eulerCharacteristic, 2);
}

TEST(MeshRepair, CorpusMeshesAreRepairedExceptTheMoebiusStrip) {
  const fs::path corpus = fs::path(TMESH_SHARED_MESHES) / "corpus";
  if (!fs::is_directory(corpus)) GTEST_SKIP() << "no corpus at " << corpus << " (../shared/meshes/corpus)";
  int checked = 0;
  for (const auto& entry : fs::directory_iterator(corpus)) {
    if (entry.path().extension() != ".obj") continue;
    const tmesh::testing::MeshArrays arrays = tmesh::testing::readShared("corpus/" + entry.path().filename().string());
    const RowMatrixXd& V = arrays.first;
    const RowMatrixXi& F = arrays.second; // named (not a structured binding): the lambda below captures them
    const std::string name = entry.path().stem().string();
    ++checked;
    if (name == "moebius") {
      tmesh::testing::expectInvalid([&] { buildMesh(V, F); }, "non-orientable");
      continue;
    }
    Mesh m;
    ASSERT_NO_THROW(m = buildMesh(V, F)) << name;
    // A manifold: OpenMesh took every triangle; chi and genus are consistent.
    EXPECT_EQ(int(m.om.n_faces()), m.numFaces()) << name;
    EXPECT_EQ(m.stats.eulerCharacteristic, 2 * m.stats.components - 2 * m.stats.genus - m.stats.boundaryLoops) << name;
  }
  EXPECT_GT(checked, 50);
}

TEST(CoarseMesh, BlenderCubeIsRefinedAndLaidOut) {
  const auto [V, F] = blenderCube();
  const LayoutResult r = runPipeline(V, F);
  ASSERT_TRUE(r.refinement);
  EXPECT_EQ(r.refinement->levels, 4); // 12 -> 3072 triangles, the first count of at least 1000
  EXPECT_EQ(r.refinement->F.rows(), 12 * 256);
  EXPECT_EQ(r.mesh.numFaces(), 12 * 256);
  EXPECT_EQ(r.stats["refinement_levels"], 4);
  EXPECT_TRUE(hasWarning(r.warnings, "refined by 4 midpoint subdivisions"));
  // The refined mesh lies on the input: every refined triangle inside its input triangle (same plane, centroid
  // inside), and the input's vertices are kept.
  for (int f = 0; f < r.refinement->F.rows(); ++f) {
    const int o = r.refinement->faceOrigin[f];
    ASSERT_GE(o, 0);
    ASSERT_LT(o, 12);
    const Eigen::RowVector3d a = V.row(F(o, 0)), b = V.row(F(o, 1)), c = V.row(F(o, 2));
    const Eigen::RowVector3d n = (b - a).cross(c - a);
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR((r.refinement->V.row(r.refinement->F(f, k)) - a).dot(n), 0.0, 1e-12);
  }
  for (int v = 0; v < 8; ++v) { // each input vertex is a refined vertex at the same place
    const auto& origin = r.refinement->vertexOrigin;
    const auto it = std::find(origin.begin(), origin.end(), v);
    ASSERT_NE(it, origin.end()) << v;
    EXPECT_EQ(r.refinement->V.row(it - origin.begin()), V.row(v));
  }
  expectEveryTriangleInAPatch(r);
  EXPECT_EQ(r.tmesh->patches.size(), 6u); // one patch per side
  EXPECT_EQ(r.param->flippedTriangles, 0);
  // layout.json's triangles are the refined ones, with the map back to the input.
  const auto j = layoutJson(r);
  EXPECT_EQ(j["triangles"].size(), size_t(12 * 256));
  EXPECT_EQ(j["refinement"]["triangle_origin"].size(), size_t(12 * 256));
}

TEST(CoarseMesh, RefinementCanBeTurnedOffAndLeavesFineMeshesAlone) {
  const auto [V, F] = tmesh::testing::cubeMesh(10); // 1200 triangles
  PipelineOptions o;
  o.until = Stage::Field;
  EXPECT_FALSE(runPipeline(V, F, o).refinement);
  o.mesh.minTriangles = 4000;
  const LayoutResult r = runPipeline(V, F, o);
  ASSERT_TRUE(r.refinement);
  EXPECT_EQ(r.refinement->levels, 1);
  EXPECT_EQ(r.field->indexSum, 2.0);
}

TEST(LoosePartsTest, EachComponentIsLaidOutAndMerged) {
  // Two Blender cubes side by side and a lone triangle, in one mesh.
  const auto [V1, F1] = blenderCube();
  const auto [V2, F2] = blenderCube(3.0);
  RowMatrixXd V(19, 3);
  V << V1, V2, Eigen::RowVector3d(10, 0, 0), Eigen::RowVector3d(11, 0, 0), Eigen::RowVector3d(10, 1, 0);
  RowMatrixXi F(25, 3);
  F << F1, (F2.array() + 8).matrix(), Eigen::RowVector3i(16, 17, 18);
  const LayoutResult r = runPipeline(V, F);
  ASSERT_EQ(r.parts.size(), 3u);
  for (const auto& part : r.parts)
    EXPECT_TRUE(part.result) << part.error;
  EXPECT_EQ(r.parts[0].F.rows(), 12);
  EXPECT_EQ(r.parts[2].F.rows(), 1);
  ASSERT_TRUE(r.tmesh && r.quads && r.trianglePatches);
  // The merged T-mesh is valid on the merged fine quads, and the patches are the parts' together.
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  size_t patches = 0, quads = 0;
  for (const auto& part : r.parts)
    patches += part.result->tmesh->patches.size(), quads += part.result->quads->Q.rows();
  EXPECT_EQ(r.tmesh->patches.size(), patches);
  EXPECT_EQ(size_t(r.quads->Q.rows()), quads);
  EXPECT_EQ(r.stats["patches"], patches);
  EXPECT_EQ(r.stats["parts"].size(), 3u);
  // Each cube is six patches, with ids unique across the parts; the parts' triangles map to their own patches.
  std::set<int> first, second;
  ASSERT_TRUE(r.refinement);
  for (int f = 0; f < r.mesh.numFaces(); ++f) {
    const int origin = r.refinement->faceOrigin[f], patch = r.trianglePatches->patch[f];
    if (origin < 12)
      first.insert(patch);
    else if (origin < 24)
      second.insert(patch);
  }
  EXPECT_EQ(first.size(), 6u);
  EXPECT_EQ(second.size(), 6u);
  for (int p : first)
    EXPECT_EQ(second.count(p), 0u);
  // The fitted surfaces of the parts, together.
  ASSERT_TRUE(r.fit);
  EXPECT_EQ(r.fit->controlFacePatch.size(), r.fit->controlFaces.size());
  EXPECT_LT(r.fit->l2, 1e-2);
  // A rerun from the optimization reruns every part.
  PipelineOptions o;
  o.optimize.maxAspect = 2;
  const LayoutResult again = rerunPipeline(r, o, Stage::Optimize);
  ASSERT_EQ(again.parts.size(), 3u);
  EXPECT_EQ(validateTMesh(*again.quads, *again.tmesh), "");
  EXPECT_EQ(again.stats["rerun_from"], "optimize");
}

TEST(LoosePartsTest, TheOrderOfComponentsDoesNotChangeTheLayout) {
  const auto [V1, F1] = blenderCube();
  const auto [V2, F2] = blenderCube(3.0);
  RowMatrixXd V(16, 3);
  V << V1, V2;
  RowMatrixXi A(24, 3), B(24, 3);
  A << F1, (F2.array() + 8).matrix();
  B << (F2.array() + 8).matrix(), F1; // the second cube's triangles first
  PipelineOptions o;
  o.until = Stage::TMesh;
  const LayoutResult ra = runPipeline(V, A, o), rb = runPipeline(V, B, o);
  ASSERT_EQ(ra.parts.size(), 2u);
  // Parts are ordered by size, then by position: the cube at the origin first either way.
  const auto sorted = [](std::vector<int> t) { return std::sort(t.begin(), t.end()), t; };
  std::vector<int> first(12);
  std::iota(first.begin(), first.end(), 0);
  EXPECT_EQ(sorted(ra.parts[0].callerTriangles), first);
  for (int& t : first) t += 12;
  EXPECT_EQ(sorted(rb.parts[0].callerTriangles), first);
  EXPECT_EQ(ra.tmesh->patches.size(), rb.tmesh->patches.size());
}

TEST(LoosePartsTest, ANeedleTooNarrowForAnyGridFailsAloneAndSaysSo) {
  // A cube and a loose needle triangle (corners of 0.2, 11.6 and 168 degrees: a CAD sliver cut loose by the
  // non-manifold repair, as on the corpus's office chair). The needle's fold-free map has no whole grid cell at any
  // unit; that is its own failure with a message that says so, not a failed check of a later stage.
  const auto [V1, F1] = blenderCube();
  RowMatrixXd V(11, 3);
  V << V1, Eigen::RowVector3d(-19.6277, 16.207, 44.1432), Eigen::RowVector3d(-19.6277, 16.2052, 45.4356),
      Eigen::RowVector3d(-19.6277, 16.201, 45.415);
  RowMatrixXi F(13, 3);
  F << F1, Eigen::RowVector3i(8, 9, 10);
  const LayoutResult r = runPipeline(V, F);
  ASSERT_EQ(r.parts.size(), 2u);
  ASSERT_TRUE(r.parts[0].result) << r.parts[0].error;
  EXPECT_EQ(r.parts[0].result->stats["patches"], 6);
  if (!r.parts[1].result) {
    EXPECT_NE(r.parts[1].error.find("fine quad mesh: the fold-free parametrization holds no whole grid cell"),
              std::string::npos)
        << r.parts[1].error;
    const auto warned = std::find_if(r.warnings.begin(), r.warnings.end(), [](const std::string& w) {
      return w.find("component 2 of 2 (1 triangles") != std::string::npos && w.find("has no layout") != std::string::npos;
    });
    EXPECT_NE(warned, r.warnings.end());
  } else {
    EXPECT_GT(r.parts[1].result->quads->Q.rows(), 0);
  }
  ASSERT_TRUE(r.tmesh && r.quads);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
}

namespace {

/// A CAD-style tessellation: an n-sided prism whose sides are split into two triangles each and whose caps are fans
/// from one rim vertex, so every vertex lies on a rim (a sharp edge) and none is free.
tmesh::testing::MeshArrays fannedPrism(int n) {
  RowMatrixXd V(2 * n, 3);
  for (int i = 0; i < n; ++i) {
    const double a = 2 * M_PI * i / n;
    V.row(i) << std::cos(a), std::sin(a), 0;
    V.row(n + i) << std::cos(a), std::sin(a), 1;
  }
  std::vector<Eigen::RowVector3i> tris;
  for (int i = 0; i < n; ++i) {
    const int j = (i + 1) % n;
    tris.emplace_back(i, j, n + j);
    tris.emplace_back(i, n + j, n + i);
  }
  for (int i = 1; i + 1 < n; ++i) {
    tris.emplace_back(0, i + 1, i);         // bottom, facing -z
    tris.emplace_back(n, n + i, n + i + 1); // top, facing +z
  }
  RowMatrixXi F(Eigen::Index(tris.size()), 3);
  for (size_t f = 0; f < tris.size(); ++f)
    F.row(Eigen::Index(f)) = tris[f];
  return {V, F};
}

} // namespace

TEST(CoarseMesh, AMeshWithoutAFreeVertexIsRefined) {
  const auto [V, F] = fannedPrism(260); // 1036 triangles, every vertex on a rim
  ASSERT_GE(F.rows(), 1000);
  PipelineOptions o;
  o.until = Stage::Param;
  o.mesh.remesh = RemeshPolicy::Never; // its fans are needles: Auto remeshes it (test_mesh_remesh.cpp)
  const LayoutResult r = runPipeline(V, F, o);
  ASSERT_TRUE(r.refinement);
  EXPECT_EQ(r.refinement->levels, 1);
  EXPECT_TRUE(hasWarning(r.warnings, "every vertex lies on a sharp edge or the boundary"));
  EXPECT_EQ(r.field->indexSum, 2.0);
  ASSERT_TRUE(r.param);
  EXPECT_EQ(r.param->flippedTriangles, 0);
}

TEST(HardShapes, BoundaryCornersSharperThanTheFieldStayOnTheGrid) {
  // A single triangle, refined: at a corner of 60 or 30 degrees the field follows one of the two boundary edges of
  // the corner triangle and the other deviates from it by 30 or 60 degrees. Left off its iso-line, the corner was off
  // the grid and its cells holes (1 and 4 before); constrained, every cell is a quad (and the corners of about 60
  // degrees are quad vertices).
  for (const double height : {0.8, 0.57735}) {
    RowMatrixXd V(3, 3);
    V << 0, 0, 0, 1, 0, 0, (height > 0.6 ? 0.5 : 0.0), height, 0;
    RowMatrixXi F(1, 3);
    F << 0, 1, 2;
    LayoutResult r;
    ASSERT_NO_THROW(r = runPipeline(V, F, PipelineOptions{})) << height;
    ASSERT_TRUE(r.quads && r.tmesh && r.refinement);
    EXPECT_EQ(r.quads->droppedCells, 0) << height;
    EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
    for (int c = 0; c < 3 && height > 0.6; ++c) { // (a corner of 30 degrees turns by 180 in the map, on no vertex)
      double nearest = INFINITY;
      for (int v = 0; v < r.quads->V.rows(); ++v)
        nearest = std::min(nearest, (r.quads->V.row(v) - V.row(c)).norm());
      EXPECT_LT(nearest, 1e-9) << "corner " << c << " of the triangle of height " << height;
    }
  }
}

TEST(HardShapes, BranchVerticesOffTheGridAreSnappedInsteadOfLeftAsHoles) {
  // A CAD part (corpus angle_block, remeshed): its map has boundary vertices of 360 degrees of parametric angle at
  // non-integer (u, v) (the boundary runs out along an iso-line and back), whose cells the quad extraction left as 8
  // holes. They are put on grid points by a further pass (param_snapped_vertices), or the cells around those left
  // off the grid are closed with quads (the alignment's solve is kept when it needs no more such repairs than the
  // first): no grid cell is left as a hole.
  const std::string name = "corpus/angle_block.obj";
  if (!fs::exists(tmesh::testing::sharedMeshPath(name)))
    GTEST_SKIP() << "no corpus mesh " << tmesh::testing::sharedMeshPath(name) << " (../shared/meshes/corpus)";
  const auto [V, F] = tmesh::testing::readShared(name);
  const LayoutResult r = runPipeline(V, F);
  ASSERT_TRUE(r.param && r.quads && r.tmesh && r.trianglePatches);
  const bool offGrid = !offGridBranchVertices(r.mesh, r.param->uv, r.param->vertexQuarterIndex).empty();
  EXPECT_TRUE(int(r.stats["param_snapped_vertices"]) > 0 || (offGrid && r.quads->filledHoles > 0));
  EXPECT_EQ(r.param->flippedTriangles, 0);
  EXPECT_EQ(r.quads->droppedCells, 0);
  if (!offGrid) EXPECT_EQ(r.quads->defectVertices, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  // Every triangle in a patch: one of 22567, next to a snapped tip, has its centroid where no trace reaches its
  // cell's centre; it takes the quad of the nearest cell around it that has one.
  int uncovered = 0;
  for (int f = 0; f < r.mesh.numFaces(); ++f)
    uncovered += r.trianglePatches->patch[f] < 0;
  EXPECT_EQ(uncovered, 0);
}

TEST(HardShapes, FlippedTrianglesAreLeftOutWhereNoFallbackIsFoldFree) {
  // Corpus tray_bottom (a thin CAD part of genus 23, remeshed into 23 226 triangles): every attempt of the chain and
  // of its finer grid ends with flipped triangles. The first chain's best map, 51 of them (0.22%), is kept: its fine
  // quads leave them out and close the holes around them. Every triangle is in a patch, counter-clockwise in its
  // (s, t), and the T-mesh is valid.
  const std::string name = "corpus/tray_bottom.obj";
  if (!fs::exists(tmesh::testing::sharedMeshPath(name)))
    GTEST_SKIP() << "no corpus mesh " << tmesh::testing::sharedMeshPath(name) << " (../shared/meshes/corpus)";
  const auto [V, F] = tmesh::testing::readShared(name);
  LayoutResult r;
  ASSERT_NO_THROW(r = runPipeline(V, F));
  ASSERT_TRUE(r.param && r.quads && r.tmesh && r.trianglePatches);
  EXPECT_GT(r.param->flippedTriangles, 0);
  EXPECT_EQ(r.quads->maskedTriangles, r.param->flippedTriangles);
  EXPECT_EQ(int(r.stats["quad_masked_triangles"]), r.quads->maskedTriangles);
  EXPECT_LE(r.quads->maskedTriangles, 0.01 * r.mesh.numFaces());
  EXPECT_TRUE(hasWarning(r.warnings, "they are left out of the fine quad mesh"));
  EXPECT_EQ(r.quads->droppedCells, 0);
  EXPECT_GT(r.quads->filledHoles, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  for (int f = 0; f < r.mesh.numFaces(); ++f) {
    ASSERT_GE(r.trianglePatches->patch[f], 0) << "triangle " << f;
    const Eigen::RowVector2d a = r.trianglePatches->st.row(3 * f), b = r.trianglePatches->st.row(3 * f + 1),
                             c = r.trianglePatches->st.row(3 * f + 2);
    EXPECT_GT((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x(), 0) << "triangle " << f;
  }
}

TEST(HardShapes, FacettedCoarseMeshKeepsItsShapeOnAFinerGrid) {
  // Corpus fox (622 triangles of a low-poly model, refined once into 2488): every attempt at unit 1 ends with a few
  // flipped triangles. Its remeshed copy cuts the creases between the facets (1.4% of the area lost); the chain's
  // best attempt on one finer grid is clean, so the layout keeps the refined triangles, whose surface is the input's.
  const std::string name = "corpus/fox.obj";
  if (!fs::exists(tmesh::testing::sharedMeshPath(name)))
    GTEST_SKIP() << "no corpus mesh " << tmesh::testing::sharedMeshPath(name) << " (../shared/meshes/corpus)";
  const auto [V, F] = tmesh::testing::readShared(name);
  LayoutResult r;
  ASSERT_NO_THROW(r = runPipeline(V, F));
  ASSERT_TRUE(r.refinement && r.param && r.quads && r.tmesh && r.trianglePatches);
  EXPECT_FALSE(r.refinement->remeshed);
  EXPECT_EQ(r.refinement->levels, 1);
  EXPECT_LT(r.unitInEdgeLengths, 1.0);
  EXPECT_TRUE(hasWarning(r.warnings, "the refined triangles were solved again on a finer grid"));
  const double area = surfaceArea(V, F);
  EXPECT_NEAR(r.mesh.stats.area, area, 1e-9 * area);
  EXPECT_EQ(r.param->flippedTriangles, 0);
  EXPECT_EQ(r.quads->droppedCells, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  for (int f = 0; f < r.mesh.numFaces(); ++f) ASSERT_GE(r.trianglePatches->patch[f], 0) << "triangle " << f;
}

TEST(HardShapes, RemeshedRetryOfARefinedCoarseMeshIsClean) {
  // Corpus non_manif_hole (755 triangles, refined once into 3020): the first layout goes without finer grids
  // (midpoints keep its needles) and folds or leaves holes (closed with quads); its remeshed copy is clean as fine as
  // the refined mesh (the default); as coarse as the input (an edge length given: about 1000 triangles) it is kept
  // where it is better. (The coarse copy used to fold
  // at unit 1 and get a layout from the finer grids the first layout did not have; its boundary corners now stay on
  // the grid. In the file's order of its triangles.)
  const std::string name = "corpus/non_manif_hole.obj";
  if (!fs::exists(tmesh::testing::sharedMeshPath(name)))
    GTEST_SKIP() << "no corpus mesh " << tmesh::testing::sharedMeshPath(name) << " (../shared/meshes/corpus)";
  const auto [V, F] = tmesh::testing::readShared(name);
  PipelineOptions o;
  o.mesh.reorderMinTriangles = -1;
  const double area = surfaceArea(V, F);
  PipelineOptions coarse = o;
  coarse.mesh.remeshEdgeLength = std::sqrt(4.0 * area / (std::sqrt(3.0) * 1000));
  for (const PipelineOptions& options : {o, coarse}) {
    LayoutResult r;
    ASSERT_NO_THROW(r = runPipeline(V, F, options));
    ASSERT_TRUE(r.refinement && r.quads && r.tmesh);
    if (options.mesh.remeshEdgeLength == 0) { // remeshed as fine as the refined mesh
      EXPECT_TRUE(r.refinement->remeshed);
      EXPECT_GE(r.mesh.numFaces(), 0.8 * 4 * 755);
    } else if (r.refinement->remeshed) { // the coarse copy is kept only where it is better than the refined layout
      EXPECT_LT(r.mesh.numFaces(), 2000);
    }
    EXPECT_EQ(r.param->flippedTriangles, 0);
    EXPECT_EQ(r.quads->droppedCells, 0);
    EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  }
}
