// Feature-preserving isotropic remeshing through CGAL's Polygon Mesh Processing (see detail/mesh_remesh.h).
#include "detail/mesh_remesh.h"

#include "tmesh/errors.h"

#include <CGAL/AABB_face_graph_triangle_primitive.h>
#include <CGAL/AABB_segment_primitive.h>
#include <CGAL/AABB_traits.h>
#include <CGAL/AABB_tree.h>
#include <CGAL/Exact_predicates_inexact_constructions_kernel.h>
#include <CGAL/Polygon_mesh_processing/remesh.h>
#include <CGAL/Surface_mesh.h>
#include <CGAL/boost/graph/Euler_operations.h>

#include <algorithm>
#include <cmath>
#include <map>

namespace tmesh::detail {
namespace {

namespace PMP = CGAL::Polygon_mesh_processing;
using Kernel = CGAL::Exact_predicates_inexact_constructions_kernel;
using Point = Kernel::Point_3;
using SurfaceMesh = CGAL::Surface_mesh<Point>;
using VertexIndex = SurfaceMesh::Vertex_index;
using FaceIndex = SurfaceMesh::Face_index;

SurfaceMesh toSurfaceMesh(const RowMatrixXd& V, const RowMatrixXi& F) {
  SurfaceMesh sm;
  sm.reserve(SurfaceMesh::size_type(V.rows()), SurfaceMesh::size_type(3 * F.rows()),
             SurfaceMesh::size_type(F.rows()));
  for (Eigen::Index v = 0; v < V.rows(); ++v) sm.add_vertex(Point(V(v, 0), V(v, 1), V(v, 2)));
  for (Eigen::Index f = 0; f < F.rows(); ++f) {
    const FaceIndex face = sm.add_face(VertexIndex(F(f, 0)), VertexIndex(F(f, 1)), VertexIndex(F(f, 2)));
    TMESH_CHECK(face != SurfaceMesh::null_face(), "triangle " << f << " does not fit an oriented 2-manifold");
  }
  return sm;
}

/// Per output triangle, the input triangle nearest its centroid (the input is the AABB tree's face graph).
std::vector<int> nearestInputFaces(const SurfaceMesh& input, const SurfaceMesh& output) {
  using Primitive = CGAL::AABB_face_graph_triangle_primitive<SurfaceMesh>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
  Tree tree(faces(input).first, faces(input).second, input);
  tree.accelerate_distance_queries();
  std::vector<int> origin;
  origin.reserve(output.number_of_faces());
  for (FaceIndex f : output.faces()) {
    const auto h = output.halfedge(f);
    const Point c = CGAL::centroid(output.point(output.source(h)), output.point(output.target(h)),
                                   output.point(output.target(output.next(h))));
    origin.push_back(int(tree.closest_point_and_primitive(c).second));
  }
  return origin;
}

/// Collapses the edges shorter than `minLength` that the remeshing kept: the ones between two protected corners (the
/// corpus gear_small has near-coincident corners 1e-8 apart, the remeshed copy edges of 6e-10 where the target is
/// 5e-4), which no map can follow (their triangles end flipped or degenerate). A collapse keeps the constrained flag of
/// the edge it merges away and the corner flag of either end. Returns the number of edges collapsed.
template <typename ConstrainedMap, typename CornerMap>
int collapseTinyEdges(SurfaceMesh& sm, ConstrainedMap& isConstrained, CornerMap& isCorner, double minLength) {
  const double min2 = minLength * minLength;
  const auto length2 = [&](SurfaceMesh::Edge_index e) {
    return CGAL::squared_distance(sm.point(sm.vertex(e, 0)), sm.point(sm.vertex(e, 1)));
  };
  int collapsed = 0;
  for (bool again = true; again;) {
    again = false;
    std::vector<std::pair<double, SurfaceMesh::Edge_index>> tiny;
    for (auto e : sm.edges())
      if (length2(e) < min2) tiny.emplace_back(length2(e), e);
    std::sort(tiny.begin(), tiny.end());
    for (const auto& [l2, e] : tiny) {
      if (sm.is_removed(e) || length2(e) >= min2 || !CGAL::Euler::does_satisfy_link_condition(e, sm)) continue;
      const auto h = sm.halfedge(e);
      for (const auto g : {h, sm.opposite(h)}) // prev(g)'s edge is merged into next(g)'s
        if (!sm.is_border(g) && isConstrained[sm.edge(sm.prev(g))]) isConstrained[sm.edge(sm.next(g))] = true;
      const bool corner = isCorner[sm.source(h)] || isCorner[sm.target(h)];
      isCorner[CGAL::Euler::collapse_edge(e, sm)] = corner;
      ++collapsed;
      again = true;
    }
  }
  return collapsed;
}

} // namespace

double sliverShare(const RowMatrixXd& V, const RowMatrixXi& F, double angleDegrees) {
  if (F.rows() == 0) return 0.0;
  const double cosLimit = std::cos(angleDegrees * M_PI / 180.0);
  Eigen::Index slivers = 0;
  for (Eigen::Index f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const Eigen::RowVector3d a = V.row(F(f, (k + 1) % 3)) - V.row(F(f, k));
      const Eigen::RowVector3d b = V.row(F(f, (k + 2) % 3)) - V.row(F(f, k));
      const double norms = a.norm() * b.norm();
      if (norms > 0 && a.dot(b) > cosLimit * norms) {
        ++slivers;
        break;
      }
    }
  return double(slivers) / double(F.rows());
}

std::vector<int> nearestSegments(const RowMatrixXd& V, const std::vector<std::array<int, 2>>& segments,
                                 const RowMatrixXd& queries) {
  std::vector<int> nearest(size_t(queries.rows()), -1);
  if (segments.empty()) return nearest;
  using Segment = Kernel::Segment_3;
  using Primitive = CGAL::AABB_segment_primitive<Kernel, std::vector<Segment>::const_iterator>;
  using Tree = CGAL::AABB_tree<CGAL::AABB_traits<Kernel, Primitive>>;
  std::vector<Segment> pieces;
  pieces.reserve(segments.size());
  const auto point = [&](int v) { return Point(V(v, 0), V(v, 1), V(v, 2)); };
  for (const auto& [a, b] : segments) pieces.emplace_back(point(a), point(b));
  Tree tree(pieces.cbegin(), pieces.cend());
  tree.accelerate_distance_queries();
  for (Eigen::Index q = 0; q < queries.rows(); ++q) {
    const auto hit = tree.closest_point_and_primitive(Point(queries(q, 0), queries(q, 1), queries(q, 2)));
    nearest[size_t(q)] = int(hit.second - pieces.cbegin());
  }
  return nearest;
}

RemeshedMesh remeshIsotropic(const RowMatrixXd& V, const RowMatrixXi& F,
                             const std::vector<std::array<int, 2>>& constrained, const std::vector<int>& corners,
                             double edgeLength, int iterations) {
  TMESH_REQUIRE(edgeLength > 0 && std::isfinite(edgeLength), "remeshing needs a positive edge length");
  const SurfaceMesh input = toSurfaceMesh(V, F);
  SurfaceMesh sm = input;
  auto isConstrained = sm.add_property_map<SurfaceMesh::Edge_index, bool>("e:constrained", false).first;
  for (const auto& [a, b] : constrained) {
    const auto h = sm.halfedge(VertexIndex(a), VertexIndex(b));
    TMESH_CHECK(h != SurfaceMesh::null_halfedge(), "constrained pair (" << a << ", " << b << ") is not an edge");
    isConstrained[sm.edge(h)] = true;
  }
  auto isCorner = sm.add_property_map<VertexIndex, bool>("v:corner", false).first;
  for (int v : corners) isCorner[VertexIndex(v)] = true;
  PMP::isotropic_remeshing(faces(sm), edgeLength, sm,
                           PMP::parameters::number_of_iterations(iterations)
                               .edge_is_constrained_map(isConstrained)
                               .vertex_is_constrained_map(isCorner)
                               .protect_constraints(false)
                               .relax_constraints(true));
  // A thousandth of the target length is a point at the layout's scale.
  collapseTinyEdges(sm, isConstrained, isCorner, 1e-3 * edgeLength);
  sm.collect_garbage();

  RemeshedMesh out;
  out.V.resize(Eigen::Index(sm.number_of_vertices()), 3);
  std::map<std::array<double, 3>, int> inputAt;
  for (Eigen::Index v = 0; v < V.rows(); ++v) inputAt.emplace(std::array<double, 3>{V(v, 0), V(v, 1), V(v, 2)}, int(v));
  out.vertexOrigin.assign(sm.number_of_vertices(), -1);
  for (VertexIndex v : sm.vertices()) {
    const Point& p = sm.point(v);
    out.V.row(Eigen::Index(v)) << p.x(), p.y(), p.z();
    auto it = inputAt.find({p.x(), p.y(), p.z()});
    if (it != inputAt.end()) out.vertexOrigin[size_t(v)] = it->second;
  }
  out.F.resize(Eigen::Index(sm.number_of_faces()), 3);
  for (FaceIndex f : sm.faces()) {
    int k = 0;
    for (VertexIndex v : CGAL::vertices_around_face(sm.halfedge(f), sm)) out.F(Eigen::Index(f), k++) = int(v);
  }
  for (auto e : sm.edges())
    if (isConstrained[e]) out.constrained.push_back({int(sm.vertex(e, 0)), int(sm.vertex(e, 1))});
  out.faceOrigin = nearestInputFaces(input, sm);
  return out;
}

} // namespace tmesh::detail
