// Isotropic remeshing of meshes of slivers (MeshOptions::remesh): the copy lies on the input surface, keeps its
// feature curves and corners, maps back to the caller's triangles, and gets a layout.
#include "detail/mesh_remesh.h"
#include "test_meshes.h"
#include "tmesh/pipeline.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <map>
#include <tuple>

using namespace tmesh;
using namespace tmesh::testing;

namespace {

/// Unit cube centred at the origin, each side a fan of 4 n needles from its centre to its outline of n segments per
/// edge: a CAD-like tessellation (every triangle has an angle of 90 / n degrees at the centre).
MeshArrays fanCube(int n) {
  std::vector<Eigen::Vector3d> pts;
  std::map<std::tuple<long, long, long>, int> index;
  auto vertex = [&](const Eigen::Vector3d& p) {
    const auto key = std::make_tuple(std::lround(p.x() * 4 * n), std::lround(p.y() * 4 * n), std::lround(p.z() * 4 * n));
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    pts.push_back(p);
    return index[key] = int(pts.size()) - 1;
  };
  std::vector<Eigen::Vector3i> tris;
  for (int axis = 0; axis < 3; ++axis)
    for (int sign = -1; sign <= 1; sign += 2) {
      Eigen::Vector3d normal = Eigen::Vector3d::Zero(), u = Eigen::Vector3d::Zero();
      normal[axis] = sign;
      u[(axis + 1) % 3] = 1;
      const Eigen::Vector3d v = normal.cross(u);
      // The outline counter-clockwise about the normal: corners (-,-), (+,-), (+,+), (-,+), n segments per side.
      const double corner[5][2] = {{-0.5, -0.5}, {0.5, -0.5}, {0.5, 0.5}, {-0.5, 0.5}, {-0.5, -0.5}};
      std::vector<int> outline;
      for (int side = 0; side < 4; ++side)
        for (int k = 0; k < n; ++k) {
          const double t = k / double(n);
          const double a = (1 - t) * corner[side][0] + t * corner[side + 1][0];
          const double b = (1 - t) * corner[side][1] + t * corner[side + 1][1];
          outline.push_back(vertex(0.5 * normal + a * u + b * v));
        }
      const int centre = vertex(0.5 * normal);
      for (size_t k = 0; k < outline.size(); ++k)
        tris.emplace_back(centre, outline[k], outline[(k + 1) % outline.size()]);
    }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(Eigen::Index(i)) = pts[i].transpose();
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(Eigen::Index(i)) = tris[i].transpose();
  return {V, F};
}

/// A regular n-gon of radius 1 in the plane z = 0 filled by a fan from its first vertex (an n-gon fill: needles of
/// 180 / n degrees there); with `height` > 0 the cone over it, its side a fan from the apex (Blender's Add > Cone).
MeshArrays fanDiskOrCone(int n, double height) {
  RowMatrixXd V(n + (height > 0 ? 1 : 0), 3);
  for (int k = 0; k < n; ++k) V.row(k) << std::cos(2 * M_PI * k / n), std::sin(2 * M_PI * k / n), 0.0;
  std::vector<Eigen::Vector3i> tris;
  for (int k = 1; k + 1 < n; ++k) // the base faces down under a cone, up alone
    tris.push_back(height > 0 ? Eigen::Vector3i(0, k + 1, k) : Eigen::Vector3i(0, k, k + 1));
  if (height > 0) {
    V.row(n) << 0.0, 0.0, height;
    for (int k = 0; k < n; ++k) tris.emplace_back(k, (k + 1) % n, n);
  }
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(Eigen::Index(i)) = tris[i].transpose();
  return {V, F};
}

/// Every triangle of a full layout is in a patch, no fine quad cell is a hole, nothing is flipped.
void expectCovered(const LayoutResult& r) {
  ASSERT_TRUE(r.quads && r.trianglePatches);
  EXPECT_EQ(r.quads->droppedCells, 0);
  EXPECT_EQ(r.stats["flipped_triangles"].get<int>(), 0);
  const Eigen::VectorXi& patch = r.trianglePatches->patch;
  ASSERT_EQ(patch.size(), Eigen::Index(r.mesh.numFaces()));
  for (Eigen::Index f = 0; f < patch.size(); ++f) EXPECT_GE(patch[f], 0) << "triangle " << f;
}

bool hasWarning(const LayoutResult& r, const std::string& needle) {
  return std::any_of(r.warnings.begin(), r.warnings.end(),
                     [&](const std::string& w) { return w.find(needle) != std::string::npos; });
}

Eigen::Vector3d unitNormal(const RowMatrixXd& V, const RowMatrixXi& F, Eigen::Index f) {
  const Eigen::Vector3d a = V.row(F(f, 0)), b = V.row(F(f, 1)), c = V.row(F(f, 2));
  return (b - a).cross(c - a).normalized();
}

PipelineOptions upTo(Stage stage) {
  PipelineOptions o;
  o.until = stage;
  return o;
}

} // namespace

TEST(Remesh, SliverShareCountsTrianglesWithASmallAngle) {
  const auto [V, F] = fanCube(40); // every triangle has an angle of 90 / 40 = 2.25 degrees
  EXPECT_DOUBLE_EQ(detail::sliverShare(V, F, 5.0), 1.0);
  EXPECT_DOUBLE_EQ(detail::sliverShare(V, F, 1.0), 0.0); // the smallest is 1.4 degrees, near a corner
  const auto [S, G] = icosphere(2); // angles near 60 degrees
  EXPECT_DOUBLE_EQ(detail::sliverShare(S, G, 5.0), 0.0);
}

TEST(Remesh, SliverBoxIsRemeshedOnItsSurfaceWithEdgesAndCornersKept) {
  const auto [V, F] = fanCube(40);
  const LayoutResult r = runPipeline(V, F, upTo(Stage::Field));
  ASSERT_TRUE(r.refinement.has_value());
  const Refinement& ref = *r.refinement;
  EXPECT_TRUE(ref.remeshed);
  EXPECT_EQ(ref.levels, 0);
  EXPECT_GT(ref.edgeLength, 0.0);
  EXPECT_NEAR(double(ref.F.rows()), double(MeshOptions::kRemeshMinTriangles), 0.3 * MeshOptions::kRemeshMinTriangles);
  EXPECT_LT(detail::sliverShare(ref.V, ref.F, MeshOptions::kSliverAngleDegrees), 0.01);
  EXPECT_EQ(r.mesh.numFaces(), ref.F.rows());

  // Every vertex on the cube's surface; the 8 corners kept and mapped to the caller's corner vertices.
  int corners = 0;
  for (Eigen::Index v = 0; v < ref.V.rows(); ++v) {
    EXPECT_NEAR(ref.V.row(v).cwiseAbs().maxCoeff(), 0.5, 1e-9) << "vertex " << v;
    if ((ref.V.row(v).cwiseAbs().array() == 0.5).all()) {
      ++corners;
      ASSERT_GE(ref.vertexOrigin[size_t(v)], 0);
      EXPECT_EQ(V.row(ref.vertexOrigin[size_t(v)]), ref.V.row(v));
    }
  }
  EXPECT_EQ(corners, 8);

  // The 12 cube edges are still edges of the mesh: the sharp edges add up to their length.
  double sharpLength = 0;
  for (int e : r.features->featureEdges) {
    const auto h = r.mesh.om.halfedge_handle(r.mesh.om.edge_handle(e), 0);
    sharpLength += (r.mesh.V.row(r.mesh.om.to_vertex_handle(h).idx()) -
                    r.mesh.V.row(r.mesh.om.from_vertex_handle(h).idx())).norm();
  }
  EXPECT_NEAR(sharpLength, 12.0, 1e-9);

  // Each triangle's origin is a caller's triangle on the same side of the cube.
  for (Eigen::Index f = 0; f < ref.F.rows(); ++f)
    EXPECT_GT(unitNormal(ref.V, ref.F, f).dot(unitNormal(V, F, ref.faceOrigin[size_t(f)])), 0.999) << "triangle " << f;
  bool warned = false;
  for (const auto& w : r.warnings) warned = warned || w.find("remeshed isotropically") != std::string::npos;
  EXPECT_TRUE(warned);
}

TEST(Remesh, NearCoincidentCornersAreMergedByTheRemeshing) {
  // A unit square fanned from its centre, its outline and a diagonal constrained and every outline vertex a corner,
  // with the diagonal's corner repeated 1e-9 away along the bottom edge (an STL export's near-coincident vertices: the
  // corpus gear_small). The remeshing may not move or merge corners where curves meet, so the 1e-9 edge stayed and its
  // triangles could only map flipped or degenerate; it is collapsed, and the curves stay constrained.
  RowMatrixXd V(6, 3);
  V << 0.5, 0.5, 0, 0, 0, 0, 1e-9, 0, 0, 1, 0, 0, 1, 1, 0, 0, 1, 0;
  RowMatrixXi F(5, 3);
  F << 0, 1, 2, 0, 2, 3, 0, 3, 4, 0, 4, 5, 0, 5, 1;
  const std::vector<std::array<int, 2>> outline = {{1, 2}, {2, 3}, {3, 4}, {4, 5}, {5, 1}, {0, 2}};
  const double length = 0.1;
  const detail::RemeshedMesh out = detail::remeshIsotropic(V, F, outline, {1, 2, 3, 4, 5}, length, 5);
  double shortest = INFINITY, constrainedLength = 0;
  for (Eigen::Index f = 0; f < out.F.rows(); ++f)
    for (int k = 0; k < 3; ++k)
      shortest = std::min(shortest, (out.V.row(out.F(f, k)) - out.V.row(out.F(f, (k + 1) % 3))).norm());
  for (const auto& [a, b] : out.constrained) constrainedLength += (out.V.row(a) - out.V.row(b)).norm();
  EXPECT_GT(shortest, 1e-3 * length);
  EXPECT_NEAR(constrainedLength, 4.0 + std::sqrt(0.5), 1e-6); // the outline and the diagonal to the corner
  double area = 0;
  for (Eigen::Index f = 0; f < out.F.rows(); ++f) {
    const Eigen::Vector3d a = out.V.row(out.F(f, 0)), b = out.V.row(out.F(f, 1)), c = out.V.row(out.F(f, 2));
    area += 0.5 * (b - a).cross(c - a).z();
    EXPECT_GT((b - a).cross(c - a).z(), 0.0) << "triangle " << f;
  }
  EXPECT_NEAR(area, 1.0, 1e-9);
}

TEST(Remesh, SliverBoxGetsAFlipFreeLayoutCoveringEveryTriangle) {
  const auto [V, F] = fanCube(40);
  const LayoutResult r = runPipeline(V, F, PipelineOptions{});
  ASSERT_TRUE(r.refinement && r.refinement->remeshed);
  ASSERT_TRUE(r.tmesh.has_value());
  EXPECT_EQ(r.stats["flipped_triangles"].get<int>(), 0);
  ASSERT_TRUE(r.trianglePatches.has_value());
  const Eigen::VectorXi& patch = r.trianglePatches->patch;
  ASSERT_EQ(patch.size(), Eigen::Index(r.mesh.numFaces()));
  for (Eigen::Index f = 0; f < patch.size(); ++f) EXPECT_GE(patch[f], 0) << "triangle " << f;
}

TEST(Remesh, PoliciesDecideWhoIsRemeshed) {
  const auto [V, F] = fanCube(40);
  PipelineOptions never = upTo(Stage::Field);
  never.mesh.remesh = RemeshPolicy::Never;
  const LayoutResult kept = runPipeline(V, F, never);
  ASSERT_TRUE(kept.refinement.has_value()); // 960 < minTriangles: refined by midpoints instead
  EXPECT_FALSE(kept.refinement->remeshed);
  EXPECT_GT(kept.refinement->levels, 0);

  const auto [S, G] = icosphere(3); // 1280 well-shaped triangles
  EXPECT_FALSE(runPipeline(S, G, upTo(Stage::Field)).refinement.has_value());
  PipelineOptions always = upTo(Stage::Field);
  always.mesh.remesh = RemeshPolicy::Always;
  const LayoutResult remeshed = runPipeline(S, G, always);
  ASSERT_TRUE(remeshed.refinement.has_value());
  EXPECT_TRUE(remeshed.refinement->remeshed);
  for (Eigen::Index v = 0; v < remeshed.mesh.V.rows(); ++v) // on the polyhedron: inside the unit sphere, near it
    EXPECT_NEAR(remeshed.mesh.V.row(v).norm(), 1.0, 0.02);
}

TEST(Remesh, CallerFeatureEdgesStayOnTheirCurve) {
  // Mark the two needles from the centre of the +z side to the middle of its -y and +y edges (the line x = 0).
  const auto [V, F] = fanCube(40);
  int centre = -1, a = -1, b = -1;
  for (Eigen::Index v = 0; v < V.rows(); ++v)
    if (V(v, 0) == 0.0 && V(v, 2) == 0.5) (V(v, 1) < 0 ? a : V(v, 1) > 0 ? b : centre) = int(v);
  ASSERT_TRUE(a >= 0 && b >= 0 && centre >= 0);
  RowMatrixXi user(2, 2);
  user << a, centre, centre, b;
  const LayoutResult r = runPipeline(V, F, upTo(Stage::Field), user);
  ASSERT_TRUE(r.refinement && r.refinement->remeshed);
  double userLength = 0;
  for (int e : r.features->featureEdges) {
    const auto h = r.mesh.om.halfedge_handle(r.mesh.om.edge_handle(e), 0);
    const Eigen::Vector3d p = r.mesh.V.row(r.mesh.om.from_vertex_handle(h).idx());
    const Eigen::Vector3d q = r.mesh.V.row(r.mesh.om.to_vertex_handle(h).idx());
    if (std::abs(p.z() - 0.5) < 1e-12 && std::abs(q.z() - 0.5) < 1e-12 && std::abs(p.x()) < 1e-12 &&
        std::abs(q.x()) < 1e-12)
      userLength += (q - p).norm();
  }
  EXPECT_NEAR(userLength, 1.0, 1e-9);
  EXPECT_GT(r.features->userEdgeCount, 0);
}

TEST(Remesh, LoosePartsAreRemeshedAtTheWholeMeshScale) {
  // The needle cube and, far from it, one stray needle triangle: a part of its own, remeshed at the cube's edge length
  // (a handful of triangles), not into thousands of its own.
  auto [V, F] = fanCube(40);
  const Eigen::Index n = V.rows();
  V.conservativeResize(n + 3, 3);
  V.row(n) << 5, 0, 0;
  V.row(n + 1) << 5.5, 0, 0;
  V.row(n + 2) << 5.25, 0.01, 0;
  F.conservativeResize(F.rows() + 1, 3);
  F.row(F.rows() - 1) << int(n), int(n) + 1, int(n) + 2;
  const LayoutResult r = runPipeline(V, F, upTo(Stage::Field));
  ASSERT_EQ(r.parts.size(), 2u);
  ASSERT_TRUE(r.parts[0].result && r.parts[1].result);
  const LayoutResult& cube = *r.parts[0].result;
  const LayoutResult& needle = *r.parts[1].result;
  ASSERT_TRUE(cube.refinement && cube.refinement->remeshed);
  ASSERT_TRUE(needle.refinement.has_value());
  // The needle's part: remeshed at the cube's length (not its own area's), then refined by midpoints up to
  // minTriangles as any coarse part, its triangles still naming the caller's needle.
  EXPECT_TRUE(needle.refinement->remeshed);
  EXPECT_DOUBLE_EQ(needle.refinement->edgeLength, cube.refinement->edgeLength);
  EXPECT_GE(needle.refinement->levels, 1);
  EXPECT_GE(needle.mesh.numFaces(), MeshOptions{}.minTriangles);
  EXPECT_LE(needle.mesh.numFaces(), 4 * MeshOptions{}.minTriangles);
  for (int origin : needle.refinement->faceOrigin) EXPECT_EQ(origin, 0); // the part's only triangle
  PipelineOptions bad = upTo(Stage::Field);
  bad.mesh.remeshEdgeLength = -1;
  expectInvalid([&] { runPipeline(V, F, bad); }, "remeshEdgeLength");
}

TEST(Remesh, ASliverPartThatFailsAtTheWholeMeshScaleIsLaidOutAtItsOwn) {
  // The needle cube and a stray sliver triangle (angles 180, 0.008 and 0.001 degrees: the corpus office_chair has
  // four such parts). At the cube's edge length its copy is a strip narrower than the grid and folds at every unit;
  // at its own scale it gets a layout, with a warning, and every triangle is in a patch.
  auto [V, F] = fanCube(40);
  const LayoutResult cube = runPipeline(V, F, upTo(Stage::Field));
  ASSERT_TRUE(cube.refinement && cube.refinement->remeshed);
  const double L = cube.refinement->edgeLength; // the sliver as long as office_chair's against its whole mesh
  const Eigen::Index n = V.rows();
  V.conservativeResize(n + 3, 3);
  V.row(n) << 5, 0, 0;
  V.row(n + 1) << 5 + 2.1095 * L, 0, 0;
  V.row(n + 2) << 5 + 1.8857 * L, 0.0000318 * L, 0;
  F.conservativeResize(F.rows() + 1, 3);
  F.row(F.rows() - 1) << int(n), int(n) + 1, int(n) + 2;
  const LayoutResult r = runPipeline(V, F, PipelineOptions{});
  ASSERT_EQ(r.parts.size(), 2u);
  ASSERT_TRUE(r.parts[0].result && r.parts[1].result) << r.parts[1].error;
  EXPECT_TRUE(hasWarning(*r.parts[1].result, "it was laid out at its own scale"));
  ASSERT_TRUE(r.trianglePatches.has_value());
  for (Eigen::Index f = 0; f < r.trianglePatches->patch.size(); ++f) EXPECT_GE(r.trianglePatches->patch[f], 0);
}

TEST(Remesh, PolicyNamesRoundTrip) {
  for (RemeshPolicy p : {RemeshPolicy::Auto, RemeshPolicy::Always, RemeshPolicy::Never})
    EXPECT_EQ(parseRemeshPolicy(remeshPolicyName(p)), p);
  expectInvalid([] { parseRemeshPolicy("sometimes"); }, "'auto', 'always' or 'never'");
}

TEST(Remesh, FanDiskWhoseHolesWereClosedIsLaidOutAgainRemeshed) {
  // Blender's filled circle: refined by midpoints its needles stay needles, and its fine quads have holes, which
  // the extraction closes with quads; the remeshed copy needs no such repair and is kept.
  const auto [V, F] = fanDiskOrCone(32, 0.0);
  PipelineOptions never;
  never.mesh.remesh = RemeshPolicy::Never;
  const LayoutResult given = runPipeline(V, F, never);
  ASSERT_TRUE(given.quads.has_value());
  ASSERT_GT(given.quads->filledHoles, 0) << "the fixture no longer needs the fallback: find another";
  ASSERT_TRUE(given.refinement.has_value());
  EXPECT_FALSE(given.refinement->remeshed); // 'never' is never remeshed, holes or not
  expectCovered(given);

  const LayoutResult r = runPipeline(V, F, PipelineOptions{});
  ASSERT_TRUE(r.refinement.has_value());
  EXPECT_TRUE(r.refinement->remeshed);
  EXPECT_TRUE(hasWarning(r, "holes in the fine quad mesh, closed with quads: a copy was remeshed"))
      << r.warnings.front();
  EXPECT_EQ(r.quads->filledHoles, 0);
  EXPECT_LT(r.stats["patches"].get<int>(), given.stats["patches"].get<int>());
  expectCovered(r);
  for (int origin : r.refinement->faceOrigin) { // every remeshed triangle names one of the caller's
    EXPECT_GE(origin, 0);
    EXPECT_LT(origin, F.rows());
  }
}

TEST(Remesh, ConeWithAnApexFanIsLaidOutAgainRemeshed) {
  const auto [V, F] = fanDiskOrCone(12, 2.0);
  const LayoutResult r = runPipeline(V, F, PipelineOptions{});
  ASSERT_TRUE(r.refinement.has_value());
  EXPECT_TRUE(r.refinement->remeshed);
  EXPECT_TRUE(hasWarning(r, "gave no fold-free parametrization: a copy was remeshed"));
  expectCovered(r);
  EXPECT_GT(r.stats["patches"].get<int>(), 1);
}

TEST(Remesh, FeatureCurvesOffAreNoConstraintsButStayInTheRemeshedShape) {
  // FeatureOptions::featureCurves false (CLI --no-feature-curves): no sharp edge constrains the field; a remeshed
  // copy still keeps them as polylines, so that it has the shape of the caller's surface. (A cone with a flat base:
  // its rim is a sharp edge between flat fans, a feature of the copy too.)
  const auto [V, F] = fanDiskOrCone(12, 2.0);
  PipelineOptions o;
  o.until = Stage::Field;
  o.mesh.remesh = RemeshPolicy::Always;
  const LayoutResult with = runPipeline(V, F, o);
  ASSERT_TRUE(with.features);
  EXPECT_GT(with.features->featureEdges.size(), 0u);
  o.features.featureCurves = false;
  const LayoutResult without = runPipeline(V, F, o);
  ASSERT_TRUE(without.features);
  EXPECT_EQ(without.features->featureEdges.size(), 0u);
  EXPECT_EQ(without.features->sharpEdgeCount, 0);
  EXPECT_EQ(without.mesh.V, with.mesh.V); // the same remeshed copy
  EXPECT_EQ(without.mesh.F, with.mesh.F);
}

TEST(Remesh, LowContrastCreasesOfTheInputAreNoFeaturesOfTheRemeshedCopy) {
  // Blender's cone with 12 segments under Subdivision Surface 2: its facets bend by more than 35 degrees between
  // facets that bend as much around them (low contrast), so they are no features of the mesh itself. Its remeshed
  // copy keeps those creases in place as polylines between flat new triangles, where they would have a high contrast
  // (the copy had 6438 feature edges): there they are Mesh::lowContrastCreases, and no features either.
  const auto [V, F] = subdividedCone(12, 2);
  PipelineOptions o;
  o.until = Stage::Field;
  o.mesh.remesh = RemeshPolicy::Always;
  const LayoutResult r = runPipeline(V, F, o);
  ASSERT_TRUE(r.refinement.has_value() && r.features.has_value());
  EXPECT_TRUE(r.refinement->remeshed);
  ASSERT_EQ(r.mesh.lowContrastCreases.size(), size_t(r.mesh.numEdges()));
  const auto creases = std::count(r.mesh.lowContrastCreases.begin(), r.mesh.lowContrastCreases.end(), 1);
  EXPECT_GT(creases, 100);
  EXPECT_EQ(r.features->featureEdges.size(), 0u);
  EXPECT_GT(r.features->lowContrastSharpEdges, 0);
  EXPECT_LE(r.features->lowContrastSharpEdges, creases);
}

TEST(Remesh, ACallerEdgeOnALowContrastCreaseStaysAFeatureOfTheRemeshedCopy) {
  // The same cone with one of its low-contrast creases marked by the caller (Blender's Mark Sharp): marked edges are
  // features whatever their contrast, on the copy too.
  const auto [V, F] = subdividedCone(12, 2);
  PipelineOptions o;
  o.until = Stage::Info;
  const LayoutResult given = runPipeline(V, F, o);
  const std::vector<char> low = tmesh::lowContrastSharpEdges(given.mesh);
  const auto found = std::find(low.begin(), low.end(), 1);
  ASSERT_NE(found, low.end()) << "the fixture has no low-contrast crease: find another";
  const auto h = given.mesh.om.halfedge_handle(given.mesh.om.edge_handle(int(found - low.begin())), 0);
  RowMatrixXi marked(1, 2);
  marked << given.mesh.vertexOrigin[size_t(given.mesh.om.from_vertex_handle(h).idx())],
      given.mesh.vertexOrigin[size_t(given.mesh.om.to_vertex_handle(h).idx())];
  o.until = Stage::Field;
  o.mesh.remesh = RemeshPolicy::Always;
  const LayoutResult r = runPipeline(V, F, o, marked);
  ASSERT_TRUE(r.refinement && r.refinement->remeshed && r.features);
  EXPECT_GT(r.features->featureEdges.size(), 0u); // the marked crease's pieces (none without the mark)
  for (int e : r.features->featureEdges) EXPECT_FALSE(r.mesh.lowContrastCreases[size_t(e)]) << "edge " << e;
}

TEST(Remesh, SubdividedConeIsLaidOutWithoutFeaturesAsTheLastResort) {
  // The same cone, not remeshed: the salient ridges of its facets leave every attempt folded on its triangles as
  // given; the last resort gives them up and lays the triangles out without.
  const auto [V, F] = subdividedCone(12, 2);
  PipelineOptions never;
  never.mesh.remesh = RemeshPolicy::Never;
  LayoutResult r;
  ASSERT_NO_THROW(r = runPipeline(V, F, never));
  EXPECT_TRUE(hasWarning(r, "solved again without features"));
  ASSERT_TRUE(r.stats.contains("dropped_salient_vertices"));
  EXPECT_GT(r.stats["dropped_salient_vertices"].get<int>(), 0);
  ASSERT_TRUE(r.features && r.param && r.quads && r.tmesh);
  EXPECT_TRUE(r.features->featureEdges.empty());
  EXPECT_EQ(r.param->flippedTriangles, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  expectCovered(r);
}

TEST(Remesh, ARepairBudgetSpentKeepsTheFoldedMapInsteadOfTheSolveWithoutFeatures) {
  // The same cone as given, with the repair's budget (maxRepairWork) below what its first chain spends: the folded
  // map whose fine quads close over its flips is kept, with a warning that names the budget, and nothing is solved
  // without features or on a finer grid's whole chain. The default budget lets the fallbacks run (test above).
  const auto [V0, F0] = subdividedCone(12, 2);
  // The caller's triangles are what the pipeline would refine them to (a mesh it refines by midpoints itself has its
  // remeshed copy as the remedy instead).
  const MidpointSubdivision refined = subdivideMidpoint(V0, F0);
  const RowMatrixXd& V = refined.V;
  const RowMatrixXi& F = refined.F;
  PipelineOptions small;
  small.mesh.remesh = RemeshPolicy::Never;
  small.param.maxRepairWork = 1;
  LayoutResult r;
  ASSERT_NO_THROW(r = runPipeline(V, F, small));
  EXPECT_TRUE(hasWarning(r, "spent its budget"));
  EXPECT_FALSE(hasWarning(r, "solved again without features"));
  EXPECT_GT(r.stats["param_repair_work"].get<double>(), 1.0);
  ASSERT_TRUE(r.features && r.param && r.quads && r.tmesh);
  EXPECT_GT(std::count(r.features->isSalient.begin(), r.features->isSalient.end(), 1), 0); // its ridges kept
  EXPECT_GT(r.param->flippedTriangles, 0);
  EXPECT_GE(r.quads->maskedTriangles, r.param->flippedTriangles); // every flipped triangle left out
  EXPECT_EQ(r.quads->droppedCells, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  ASSERT_TRUE(r.trianglePatches);
  EXPECT_GE(r.trianglePatches->patch.minCoeff(), 0); // every triangle in a patch
  PipelineOptions unbounded = small;
  unbounded.param.maxRepairWork = 0; // no bound: as with the default
  ASSERT_NO_THROW(r = runPipeline(V, F, unbounded));
  EXPECT_FALSE(hasWarning(r, "spent its budget"));
  EXPECT_TRUE(hasWarning(r, "solved again without features"));
}

TEST(Remesh, SubdividedConeIsLaidOutOnItsRemeshedCopyWithoutItsCreases) {
  // The same cone with the default options: its triangles as given fold, and its remeshed copy, whose creases are no
  // features, is laid out as it is (6 patches; when the creases were features of the copy, every attempt folded and
  // only the last resort without features gave a layout, of 11 patches).
  const auto [V, F] = subdividedCone(12, 2);
  LayoutResult r;
  ASSERT_NO_THROW(r = runPipeline(V, F, PipelineOptions{}));
  ASSERT_TRUE(r.refinement.has_value());
  EXPECT_TRUE(r.refinement->remeshed);
  EXPECT_FALSE(hasWarning(r, "solved again without features"));
  EXPECT_GT(r.stats["low_contrast_sharp_edges"].get<int>(), 0);
  ASSERT_TRUE(r.features && r.param && r.quads && r.tmesh);
  EXPECT_TRUE(r.features->featureEdges.empty());
  EXPECT_EQ(r.param->flippedTriangles, 0);
  EXPECT_EQ(r.quads->maskedTriangles, 0);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  expectCovered(r);
  EXPECT_LE(r.stats["patches"].get<int>(), 11);
}
