// The mesh the stages run on: the caller's feature edges mapped onto it, a mesh of slivers remeshed, a coarse one
// refined (detail/mesh_prepare.h).
#include "detail/mesh_prepare.h"

#include "detail/mesh_remesh.h"
#include "tmesh/features.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <sstream>
#include <string>

namespace tmesh::detail {
namespace {

/// Makes a refinement's arrays exactly the mesh built from them (buildMesh re-indexes a copy of 100k triangles or
/// more, and may drop a triangle it cannot repair), so that refined.obj, param.obj and every per-triangle output
/// agree: the origins are composed and the mesh's own become the identity.
void adoptMeshArrays(Refinement& r, Mesh& mesh) {
  std::vector<int> faceOrigin(size_t(mesh.numFaces())), vertexOrigin(size_t(mesh.numVertices()));
  for (size_t f = 0; f < faceOrigin.size(); ++f) faceOrigin[f] = r.faceOrigin[size_t(mesh.faceOrigin[f])];
  for (size_t v = 0; v < vertexOrigin.size(); ++v) vertexOrigin[v] = r.vertexOrigin[size_t(mesh.vertexOrigin[v])];
  r.V = mesh.V;
  r.F = mesh.F;
  r.faceOrigin = std::move(faceOrigin);
  r.vertexOrigin = std::move(vertexOrigin);
  std::iota(mesh.faceOrigin.begin(), mesh.faceOrigin.end(), 0);
  std::iota(mesh.vertexOrigin.begin(), mesh.vertexOrigin.end(), 0);
}

/// The edge of `mesh` between the ends of the caller's edge i, or -1 if they are not joined by one.
int userEdgeIndex(const Mesh& mesh, const RowMatrixXi& userEdges, Eigen::Index i) {
  const auto h = mesh.om.find_halfedge(mesh.om.vertex_handle(userEdges(i, 0)), mesh.om.vertex_handle(userEdges(i, 1)));
  return h.is_valid() ? mesh.om.edge_handle(h).idx() : -1;
}

/// Whether each edge of `mesh` lies on a feature curve: the boundary, a sharp edge, a caller's edge.
std::vector<char> featureCurveEdges(const Mesh& mesh, double sharpAngle, const RowMatrixXi& userEdges) {
  std::vector<char> onCurve(size_t(mesh.numEdges()), 0);
  for (auto e : mesh.om.edges())
    onCurve[size_t(e.idx())] = mesh.om.is_boundary(e) || dihedralAngle(mesh, e.idx()) > sharpAngle;
  for (Eigen::Index i = 0; i < userEdges.rows(); ++i)
    if (const int e = userEdgeIndex(mesh, userEdges, i); e >= 0) onCurve[size_t(e)] = 1;
  return onCurve;
}

/// Refines a coarse mesh (fewer than options.minTriangles triangles, or no vertex off the sharp edges and the
/// boundary) by midpoint subdivision until it has enough and a free vertex, rebuilds result.mesh from the refined
/// arrays and splits the user's feature edges with it. minTriangles 0: never.
void refineCoarseMesh(LayoutResult& result, const MeshOptions& options, RowMatrixXi& userEdges) {
  constexpr int kMaxLevels = 8; // 4^8 = 65536 times the triangles: any mesh reaches minTriangles before
  const Mesh& input = result.mesh;
  Refinement r;
  r.V = input.V;
  r.F = input.F;
  r.faceOrigin = input.faceOrigin;
  r.vertexOrigin = input.vertexOrigin;
  if (result.refinement) { // a remeshed copy refined further: map back through the remeshing
    const Refinement& before = *result.refinement;
    for (int& f : r.faceOrigin) f = before.faceOrigin[size_t(f)];
    for (int& v : r.vertexOrigin) v = before.vertexOrigin[size_t(v)];
    r.remeshed = before.remeshed;
    r.edgeLength = before.edgeLength;
  }
  std::vector<std::array<int, 2>> edges, creases; // the user's edges and the low-contrast creases, split along
  for (int i = 0; i < userEdges.rows(); ++i) edges.push_back({userEdges(i, 0), userEdges(i, 1)});
  for (auto e : input.om.edges())
    if (!input.lowContrastCreases.empty() && input.lowContrastCreases[size_t(e.idx())]) {
      const auto h = input.om.halfedge_handle(e, 0);
      creases.push_back({input.om.from_vertex_handle(h).idx(), input.om.to_vertex_handle(h).idx()});
    }
  // A mesh whose every vertex lies on a sharp edge or the boundary (a CAD tessellation: flat faces fanned between
  // their outlines) leaves the parametrization no free vertex: refine it too, until a midpoint is free.
  const double sharpAngle = options.sharpAngleDegrees * M_PI / 180.0;
  auto hasFreeVertex = [&](const Mesh& m) {
    const std::vector<char> onCurve = featureCurveEdges(m, sharpAngle, RowMatrixXi(0, 2));
    std::vector<char> onFeature(size_t(m.numVertices()), 0);
    for (auto e : m.om.edges())
      if (onCurve[size_t(e.idx())]) {
        auto h = m.om.halfedge_handle(e, 0);
        onFeature[m.om.from_vertex_handle(h).idx()] = onFeature[m.om.to_vertex_handle(h).idx()] = 1;
      }
    return std::find(onFeature.begin(), onFeature.end(), 0) != onFeature.end();
  };
  if (options.minTriangles <= 0) return; // never
  const bool lockedInput = !hasFreeVertex(input); // the mesh itself: no copy built for the common case
  if (!lockedInput && input.numFaces() >= options.minTriangles) return;
  bool locked = lockedInput;
  while ((r.F.rows() < options.minTriangles || locked) && r.levels < kMaxLevels) {
    MidpointSubdivision sub = subdivideMidpoint(r.V, r.F);
    std::vector<int> faceOrigin(sub.parent.size());
    for (size_t f = 0; f < faceOrigin.size(); ++f) faceOrigin[f] = r.faceOrigin[sub.parent[f]];
    r.faceOrigin = std::move(faceOrigin);
    r.vertexOrigin.resize(size_t(sub.V.rows()), -1);
    const auto split = [&](const std::vector<std::array<int, 2>>& pairs) {
      std::vector<std::array<int, 2>> halves;
      for (const auto& [a, b] : pairs) {
        const int m = sub.midpoint(a, b);
        if (m < 0) halves.push_back({a, b}); // not an edge: the feature stage reports it
        else halves.push_back({a, m}), halves.push_back({m, b});
      }
      return halves;
    };
    edges = split(edges);
    creases = split(creases);
    r.V = std::move(sub.V);
    r.F = std::move(sub.F);
    ++r.levels;
    if (locked) locked = !hasFreeVertex(meshFromValidArrays(r.V, r.F, {}, {}, options));
  }
  MeshOptions refinedOptions = options;
  refinedOptions.minTriangles = 0;
  refinedOptions.mergeDuplicateVertices = false; // the copies the repair split stay apart
  Mesh refined = buildMesh(r.V, r.F, refinedOptions);
  refined.warnings.insert(refined.warnings.begin(), input.warnings.begin(), input.warnings.end());
  const std::string why = lockedInput && input.numFaces() >= options.minTriangles
                              ? "every vertex lies on a sharp edge or the boundary"
                              : std::to_string(input.numFaces()) + " triangles, fewer than " +
                                    std::to_string(options.minTriangles);
  refined.warnings.push_back("the mesh is coarse (" + why + "): a copy was refined by " + std::to_string(r.levels) +
                             " midpoint subdivisions into " + std::to_string(r.F.rows()) +
                             " triangles, which the results refer to");
  std::vector<int> toRefined(size_t(r.V.rows()), -1);
  for (int v = 0; v < refined.numVertices(); ++v) toRefined[refined.vertexOrigin[v]] = v;
  userEdges.resize(Eigen::Index(edges.size()), 2);
  for (size_t i = 0; i < edges.size(); ++i) userEdges.row(Eigen::Index(i)) << toRefined[edges[i][0]], toRefined[edges[i][1]];
  for (const auto& [a, b] : creases) {
    const auto h =
        refined.om.find_halfedge(refined.om.vertex_handle(toRefined[a]), refined.om.vertex_handle(toRefined[b]));
    if (!h.is_valid()) continue;
    refined.lowContrastCreases.resize(size_t(refined.numEdges()), 0);
    refined.lowContrastCreases[size_t(refined.om.edge_handle(h).idx())] = 1;
  }
  adoptMeshArrays(r, refined);
  result.mesh = std::move(refined);
  result.refinement = std::move(r);
}

/// The vertices the remeshing keeps in place: the ends and junctions of the feature curves, and where one turns by
/// more than `cornerAngle`.
std::vector<int> featureCorners(const Mesh& mesh, const std::vector<char>& onCurve, double cornerAngle) {
  std::vector<int> corners;
  for (auto v : mesh.om.vertices()) {
    std::vector<Eigen::Vector3d> ends;
    for (auto h : mesh.om.voh_range(v))
      if (onCurve[size_t(mesh.om.edge_handle(h).idx())]) ends.push_back(mesh.V.row(mesh.om.to_vertex_handle(h).idx()));
    if (ends.empty()) continue;
    const Eigen::Vector3d p = mesh.V.row(v.idx());
    const Eigen::Vector3d in = p - ends[0];
    const Eigen::Vector3d out = ends.size() == 2 ? Eigen::Vector3d(ends[1] - p) : Eigen::Vector3d::Zero();
    const bool turns = ends.size() == 2 && in.dot(out) < std::cos(cornerAngle) * in.norm() * out.norm();
    if (ends.size() != 2 || turns) corners.push_back(v.idx());
  }
  return corners;
}

/// Per constrained piece (`pieces`, vertex pairs of the remeshed copy's positions V), whether it lies on one of the
/// input's low-contrast creases: the input's constrained edge (of `constrained`) nearest its midpoint is flagged in
/// `lowContrast` (#E of input). The remeshing splits and collapses the edges of a chain between kept corners only, so
/// a piece lies on one chain.
std::vector<char> onLowContrastCreases(const Mesh& input, const std::vector<std::array<int, 2>>& constrained,
                                       const std::vector<char>& lowContrast, const RowMatrixXd& V,
                                       const std::vector<std::array<int, 2>>& pieces) {
  std::vector<char> crease(pieces.size(), 0);
  if (std::find(lowContrast.begin(), lowContrast.end(), 1) == lowContrast.end()) return crease;
  RowMatrixXd midpoints(Eigen::Index(pieces.size()), 3);
  for (size_t i = 0; i < pieces.size(); ++i)
    midpoints.row(Eigen::Index(i)) = 0.5 * (V.row(pieces[i][0]) + V.row(pieces[i][1]));
  const std::vector<int> nearest = nearestSegments(input.V, constrained, midpoints);
  for (size_t i = 0; i < crease.size(); ++i) {
    const auto& [a, b] = constrained[size_t(nearest[i])];
    const auto h = input.om.find_halfedge(input.om.vertex_handle(a), input.om.vertex_handle(b));
    crease[i] = lowContrast[size_t(input.om.edge_handle(h).idx())];
  }
  return crease;
}

/// The triangle count the automatic edge length aims at. A mesh of slivers gets at least kRemeshMinTriangles (the
/// small features of a CAD part); the copy of a mesh whose own layout failed (`keepResolution`) keeps its number of
/// triangles: that remeshing is for their shapes, not their number.
double remeshTriangles(const Mesh& mesh, const MeshOptions& options, bool keepResolution = false) {
  const double floor = keepResolution ? 0.0 : double(MeshOptions::kRemeshMinTriangles);
  return std::max({double(mesh.numFaces()), floor, double(options.minTriangles)});
}

/// Remeshes a mesh of needles and caps (MeshOptions::remesh), or any mesh when `reason` says why; false if the
/// options or the triangles do not ask for it.
bool remeshSlivers(LayoutResult& result, const MeshOptions& options, const FeatureOptions& features,
                   RowMatrixXi& userEdges, const std::string& reason) {
  const Mesh& input = result.mesh;
  if (input.numFaces() == 0) return false;
  std::ostringstream why;
  if (reason.empty()) {
    if (options.remesh == RemeshPolicy::Never) return false;
    const double share = sliverShare(input.V, input.F, MeshOptions::kSliverAngleDegrees);
    if (options.remesh == RemeshPolicy::Auto && share <= MeshOptions::kSliverShare) return false;
    if (options.remesh == RemeshPolicy::Auto)
      why << "the triangles are poorly shaped (" << std::lround(100 * share) << "% have an angle under "
          << MeshOptions::kSliverAngleDegrees << " degrees)";
    else
      why << "remesh is 'always'";
  } else {
    why << reason;
  }
  for (Eigen::Index i = 0; i < userEdges.rows(); ++i) // not an edge: the feature stage names the pair
    if (userEdgeIndex(input, userEdges, i) < 0) return false;
  const double sharpAngle = options.sharpAngleDegrees * M_PI / 180.0;
  const std::vector<char> onCurve = featureCurveEdges(input, sharpAngle, userEdges);
  std::vector<std::array<int, 2>> constrained;
  for (auto e : input.om.edges())
    if (onCurve[size_t(e.idx())]) {
      const auto h = input.om.halfedge_handle(e, 0);
      constrained.push_back({input.om.from_vertex_handle(h).idx(), input.om.to_vertex_handle(h).idx()});
    }
  const std::vector<int> corners = featureCorners(input, onCurve, features.cornerAngleDegrees * M_PI / 180.0);
  std::vector<char> lowContrast = lowContrastSharpEdges(input, features);
  for (Eigen::Index i = 0; i < userEdges.rows(); ++i) // the caller's edges are features whatever their contrast
    lowContrast[size_t(userEdgeIndex(input, userEdges, i))] = 0;
  // The feature curves get at most as many pieces as there are triangles (a strip narrower than the edge, such as a
  // row of needles, has more curve than area).
  double curveLength = 0;
  for (const auto& [a, b] : constrained) curveLength += (input.V.row(a) - input.V.row(b)).norm();
  const double triangles = remeshTriangles(input, options, !reason.empty());
  const double base = options.remeshEdgeLength > 0 ? options.remeshEdgeLength : equilateralEdge(input, triangles);
  const double edgeLength = std::max(base, curveLength / triangles);
  constexpr int kIterations = 5;
  RemeshedMesh out = remeshIsotropic(input.V, input.F, constrained, corners, edgeLength, kIterations);

  Refinement r;
  r.remeshed = true;
  r.edgeLength = edgeLength;
  r.V = std::move(out.V);
  r.F = std::move(out.F);
  r.faceOrigin.resize(out.faceOrigin.size());
  for (size_t f = 0; f < out.faceOrigin.size(); ++f) r.faceOrigin[f] = input.faceOrigin[size_t(out.faceOrigin[f])];
  r.vertexOrigin.resize(out.vertexOrigin.size());
  for (size_t v = 0; v < out.vertexOrigin.size(); ++v)
    r.vertexOrigin[v] = out.vertexOrigin[v] >= 0 ? input.vertexOrigin[size_t(out.vertexOrigin[v])] : -1;
  MeshOptions remeshedOptions = options;
  remeshedOptions.minTriangles = 0;
  remeshedOptions.remesh = RemeshPolicy::Never;
  remeshedOptions.mergeDuplicateVertices = false;
  Mesh remeshed = buildMesh(r.V, r.F, remeshedOptions);
  remeshed.warnings.insert(remeshed.warnings.begin(), input.warnings.begin(), input.warnings.end());
  why << ": a copy was remeshed isotropically into " << r.F.rows()
      << " triangles of edge length " << edgeLength << " (feature curves kept), which the results refer to";
  remeshed.warnings.push_back(why.str());

  // The constrained pieces on the input's low-contrast creases stay creases (Mesh::lowContrastCreases); the others
  // that the sharp-edge test does not find again are the caller's feature edges.
  const std::vector<char> pieceIsCrease = onLowContrastCreases(input, constrained, lowContrast, r.V, out.constrained);
  std::vector<int> toRemeshed(size_t(r.V.rows()), -1);
  for (int v = 0; v < remeshed.numVertices(); ++v) toRemeshed[size_t(remeshed.vertexOrigin[size_t(v)])] = v;
  std::vector<std::array<int, 2>> user;
  for (size_t i = 0; i < out.constrained.size(); ++i) {
    const int ra = toRemeshed[size_t(out.constrained[i][0])], rb = toRemeshed[size_t(out.constrained[i][1])];
    if (ra < 0 || rb < 0) continue;
    const auto h = remeshed.om.find_halfedge(remeshed.om.vertex_handle(ra), remeshed.om.vertex_handle(rb));
    if (!h.is_valid()) continue;
    const auto e = remeshed.om.edge_handle(h);
    if (remeshed.om.is_boundary(e)) continue;
    if (pieceIsCrease[i]) {
      remeshed.lowContrastCreases.resize(size_t(remeshed.numEdges()), 0);
      remeshed.lowContrastCreases[size_t(e.idx())] = 1;
    } else if (dihedralAngle(remeshed, e.idx()) <= sharpAngle) {
      user.push_back({ra, rb});
    }
  }
  userEdges.resize(Eigen::Index(user.size()), 2);
  for (size_t i = 0; i < user.size(); ++i) userEdges.row(Eigen::Index(i)) << user[i][0], user[i][1];
  adoptMeshArrays(r, remeshed);
  result.mesh = std::move(remeshed);
  result.refinement = std::move(r);
  return true;
}

} // namespace

double equilateralEdge(const Mesh& mesh, double triangles) {
  return std::sqrt(4.0 * mesh.stats.area / (std::sqrt(3.0) * triangles));
}

RowMatrixXi mapUserEdges(const Mesh& mesh, const RowMatrixXi& userEdges, int inputVertices) {
  if (userEdges.rows() == 0) return RowMatrixXi(0, 2);
  TMESH_REQUIRE(userEdges.cols() == 2, "feature edges must be a #K by 2 array of vertex pairs, got "
                                           << userEdges.rows() << " by " << userEdges.cols());
  std::vector<int> toMesh(inputVertices, -1);
  for (int i = 0; i < mesh.numVertices(); ++i) toMesh[mesh.vertexOrigin[i]] = i;
  // merged duplicates map to their representative: find it through the representative's position
  RowMatrixXi out(userEdges.rows(), 2);
  int rows = 0;
  for (int r = 0; r < userEdges.rows(); ++r) {
    int a = userEdges(r, 0), b = userEdges(r, 1);
    TMESH_REQUIRE(a >= 0 && a < inputVertices && b >= 0 && b < inputVertices,
                  "feature edge " << r << " (" << a << ", " << b << ") references a vertex out of range (the mesh has "
                                  << inputVertices << " vertices)");
    if (toMesh[a] < 0 || toMesh[b] < 0) continue; // vertex removed by repair (unreferenced or merged)
    out.row(rows++) << toMesh[a], toMesh[b];
  }
  out.conservativeResize(rows, 2);
  return out;
}


double automaticRemeshEdgeLength(const Mesh& mesh, const MeshOptions& options) {
  return equilateralEdge(mesh, remeshTriangles(mesh, options));
}

void prepareMesh(LayoutResult& result, const MeshOptions& options, const FeatureOptions& features,
                 RowMatrixXi& userEdges, const std::string& remeshReason) {
  validate(options); // minTriangles, remeshEdgeLength
  // A remeshed loose part can still be coarse (a stray needle at the whole mesh's edge length): refined after.
  remeshSlivers(result, options, features, userEdges, remeshReason);
  refineCoarseMesh(result, options, userEdges);
}

} // namespace tmesh::detail
