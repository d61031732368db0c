// Field, matchings, cut graph (Myles et al. 2010, Section 4, steps 1-2 of the outline in solve_attempt.cpp):
// the index of every interior vertex, singularities one or two edges apart merged, a dual spanning tree by BFS, the
// combing along it, and the primal cut of the edges the tree does not cross, pruned of dangling branches.
#include "parametrization/cut_graph.h"

#include <climits>
#include <cmath>
#include <deque>

namespace tmesh::param {
namespace {

/// Singularities of the facet field one or two edges apart (typically a +-1/4 dipole on scan noise next to a feature,
/// or two -1/4 cones on neighbouring vertices) cannot both sit at distinct integer points of a one-edge grid without a
/// fold. Moves the index of the second onto the first by changing the matchings along the path between them (the
/// intermediate vertex of a two-edge path gets +q and -q and stays regular): a dipole cancels, two -1/4 cones become
/// one -1/2 cone. Paths avoid feature and boundary edges (there the matching also fixes which side of the feature is
/// which iso-line direction). Order: with `onto` < 0 every +-1/4 cone that is one edge from a feature curve is moved
/// onto the curve, with `onto` > 0 every +-1/4 cone that a path of at most `onto` length (through non-feature edges and
/// regular interior vertices) joins to a feature curve ((feature vertex, cone) appended to `featureMoves`); then the
/// requested (cone, neighbour) `moves`; then the merges. Appends (kept, removed) pairs of the last two to `merges`.
void mergeCloseSingularities(const Mesh& mesh, const std::vector<char>& isFeatureEdge, double onto,
                             const std::vector<std::array<int, 2>>& moves, std::vector<int>& matching,
                             Eigen::VectorXi& quarter, std::vector<char>& isSingular,
                             std::vector<std::array<int, 2>>& merges, std::vector<std::array<int, 2>>& featureMoves) {
  const auto& om = mesh.om;
  const int nv = mesh.numVertices();
  auto usable = [&](OpenMesh::SmartHalfedgeHandle h) {
    int e = h.edge().idx();
    return !om.is_boundary(h.edge()) && (isFeatureEdge.empty() || !isFeatureEdge[e]);
  };
  auto interior = [&](int v) { return !om.is_boundary(om.vertex_handle(v)); };
  // Result of moving b's index onto a: allowed for valences 3..6 at a.
  auto acceptable = [&](int a, int b) {
    if (a == b || !isSingular[a] || !isSingular[b] || std::abs(quarter[b]) != 1) return false;
    int q = quarter[a] + quarter[b];
    return q >= -2 && q <= 1;
  };
  // Transfers d = quarter[to] onto `from` across edge (from, to) given by halfedge h (from -> to).
  auto transfer = [&](OpenMesh::SmartHalfedgeHandle h, int d) {
    int e = h.edge().idx();
    bool forward = om.halfedge_handle(h.edge(), 0) == h; // halfedge(e, 0) runs from `from` to `to`
    // matching + 1 on halfedge(e, 0) from P to Q: quarter[P] - 1, quarter[Q] + 1.
    matching[e] = mod4(matching[e] + (forward ? -d : d));
    quarter[h.from().idx()] += d;
    quarter[h.to().idx()] -= d;
  };
  // Moves the whole index of h.to() onto h.from() and records the pair.
  auto moveOnto = [&](OpenMesh::SmartHalfedgeHandle h) {
    const int kept = h.from().idx(), removed = h.to().idx();
    transfer(h, quarter[removed]);
    isSingular[kept] = quarter[kept] != 0;
    isSingular[removed] = quarter[removed] != 0;
    merges.push_back({kept, removed});
  };
  auto onFeature = [&](int v) {
    for (auto h : om.voh_range(om.vertex_handle(v)))
      if (!usable(h)) return true; // a feature or boundary edge
    return false;
  };
  if (onto > 0) {
    // A +-1/4 cone near a feature curve: the curve's iso-line pulls the cone out of its one-ring in the least-squares
    // map (even before rounding) and the ring folds into a 90-degree cone. Move the index onto the curve along the path
    // with the fewest edges (breadth first; its length is bounded by `onto`), one edge at a time.
    std::vector<double> dist(nv, INFINITY);
    std::vector<OpenMesh::SmartHalfedgeHandle> via(nv);
    std::vector<int> touched;
    for (int c = 0; c < nv; ++c) {
      if (!isSingular[c] || !interior(c) || onFeature(c) || std::abs(quarter[c]) != 1) continue;
      for (int v : touched) dist[v] = INFINITY;
      touched.assign(1, c);
      dist[c] = 0;
      // Breadth first (fewest edges; the first feature vertex reached), paths no longer than `onto`.
      std::deque<int> queue{c};
      int target = -1;
      while (!queue.empty() && target < 0) {
        const int v = queue.front();
        queue.pop_front();
        for (auto h : om.voh_range(om.vertex_handle(v))) {
          const int w = h.to().idx();
          if (!usable(h) || !interior(w) || isSingular[w] || !std::isinf(dist[w])) continue;
          const double dw = dist[v] + (pos(mesh, w) - pos(mesh, v)).norm();
          if (dw > onto) continue;
          touched.push_back(w);
          dist[w] = dw;
          via[w] = h;
          if (onFeature(w)) {
            target = w;
            break;
          }
          queue.push_back(w);
        }
      }
      if (target < 0) continue;
      std::vector<OpenMesh::SmartHalfedgeHandle> path;
      for (int v = target; v != c; v = via[v].from().idx()) path.push_back(via[v]);
      const int q = quarter[c];
      for (auto it = path.rbegin(); it != path.rend(); ++it) transfer(it->opp(), q); // q moves from -> to
      for (auto h : path) isSingular[h.from().idx()] = quarter[h.from().idx()] != 0;
      isSingular[target] = quarter[target] != 0;
      featureMoves.push_back({target, c});
    }
  } else if (onto < 0) {
    // A +-1/4 cone one (non-feature) edge from a feature curve: its rounded integer position and the curve's integer
    // iso-value leave no room between them (the ring folds into a 90-degree cone). Move the index onto the curve.
    for (int c = 0; c < nv; ++c) {
      if (!isSingular[c] || !interior(c) || onFeature(c) || std::abs(quarter[c]) != 1) continue;
      for (auto h : om.voh_range(om.vertex_handle(c))) {
        int f = h.to().idx();
        if (!usable(h) || !interior(f) || !onFeature(f) || isSingular[f]) continue;
        transfer(h.opp(), quarter[c]); // c -> f
        isSingular[c] = false;
        isSingular[f] = quarter[f] != 0;
        featureMoves.push_back({f, c});
        break;
      }
    }
  }
  // Requested moves (cone, neighbour): a cone that folded into a 90-degree vertex next to a 720-degree one (found in a
  // result that had the same moves onto features, so they come after those).
  for (auto [c, n] : moves) {
    if (!isSingular[c] || isSingular[n] || std::abs(quarter[c]) != 1 || !interior(c) || !interior(n)) continue;
    auto h = OpenMesh::make_smart(om.find_halfedge(om.vertex_handle(n), om.vertex_handle(c)), om);
    if (h.is_valid() && usable(h)) moveOnto(h); // c -> n
  }
  for (int pass = 1; pass <= 2; ++pass)
    for (int a = 0; a < nv; ++a) {
      if (!isSingular[a] || !interior(a)) continue;
      for (auto h : om.voh_range(om.vertex_handle(a))) {
        if (!isSingular[a]) break;
        if (!usable(h)) continue;
        int c = h.to().idx();
        if (!interior(c)) continue;
        if (pass == 1) {
          if (acceptable(a, c)) moveOnto(h);
          continue;
        }
        // Two edges apart, through the regular vertex c: only dipoles cancel.
        if (isSingular[c]) continue;
        int b = -1;
        OpenMesh::SmartHalfedgeHandle h2;
        for (auto g : om.voh_range(h.to()))
          if (usable(g) && interior(g.to().idx()) && g.to().idx() != a && acceptable(a, g.to().idx()) &&
              quarter[a] * quarter[g.to().idx()] < 0) {
            b = g.to().idx(), h2 = g;
            break;
          }
        if (b < 0) continue;
        const int d = quarter[b];
        transfer(h2, d); // b -> c
        transfer(h, d);  // c -> a
        for (int v : {a, b, c}) isSingular[v] = quarter[v] != 0;
        merges.push_back({a, b});
      }
    }
}

} // namespace

CutGraph buildCutGraph(const Mesh& mesh, const RowMatrixXd& faceDir, const std::vector<char>& isFeatureEdge,
                       bool mergeClose, double onto, const std::vector<std::array<int, 2>>& moves) {
  const auto& om = mesh.om;
  const int nv = mesh.numVertices(), nf = mesh.numFaces(), ne = mesh.numEdges();
  CutGraph g;
  g.normal.resize(nf);
  g.dir.resize(nf);
  for (int f = 0; f < nf; ++f) {
    Vec3 a = pos(mesh, mesh.F(f, 0)), b = pos(mesh, mesh.F(f, 1)), c = pos(mesh, mesh.F(f, 2));
    Vec3 n = (b - a).cross(c - a);
    TMESH_CHECK(n.norm() > 0, "triangle " << f << " has zero area");
    n.normalize();
    Vec3 d = faceDir.row(f).transpose();
    TMESH_REQUIRE(d.allFinite(), "faceDir of triangle " << f << " is not finite");
    d -= d.dot(n) * n;
    if (d.norm() < 1e-12) d = (b - a); // no usable direction: any tangent keeps the algorithm going
    g.normal[f] = n;
    g.dir[f] = d.normalized();
  }
  // Matchings.
  g.matching.assign(ne, 0);
  std::vector<double> edgeDelta(ne, 0.0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) continue;
    auto h0 = om.halfedge_handle(eh, 0);
    int A = om.face_handle(h0).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    Vec3 d = pos(mesh, om.to_vertex_handle(h0).idx()) - pos(mesh, om.from_vertex_handle(h0).idx());
    double ta = angleAround(g.dir[A], d, g.normal[A]), tb = angleAround(g.dir[B], d, g.normal[B]);
    const long m = std::lround((ta - tb) / kHalfPi);
    g.matching[e] = mod4(int(m));
    // The field's rotation across the edge relative to transport, from the same rounding as the matching, so that
    // the vertex indices below agree with the matchings exactly (a field 45 degrees off across an edge, e.g. at a
    // chamfer, is a rounding tie that two separate roundings could resolve differently).
    edgeDelta[e] = (ta - tb) - double(m) * kHalfPi;
  }
  // Index of interior vertices: (angle defect + field rotation relative to transport) / 2 pi.
  g.quarter = Eigen::VectorXi::Zero(nv);
  g.isSingular.assign(nv, 0);
  for (int vi = 0; vi < nv; ++vi) {
    auto vh = om.vertex_handle(vi);
    if (om.is_boundary(vh) || !om.halfedge_handle(vh).is_valid()) continue;
    double sum = 2 * M_PI;
    for (auto h : om.voh_range(vh)) {
      int to = om.face_handle(h).idx(), from = om.face_handle(om.opposite_halfedge_handle(h)).idx();
      Vec3 p = pos(mesh, vi);
      Vec3 d = pos(mesh, om.to_vertex_handle(h).idx()) - p;
      Vec3 d2 = pos(mesh, om.from_vertex_handle(om.prev_halfedge_handle(h)).idx()) - p;
      sum -= std::atan2(d.cross(d2).norm(), d.dot(d2)); // corner angle of face(h) at v
      (void)to, (void)from;
      const auto eh = om.edge_handle(h);
      sum += om.halfedge_handle(eh, 0) == h ? edgeDelta[eh.idx()] : -edgeDelta[eh.idx()];
    }
    double q = 4 * sum / (2 * M_PI);
    int r = int(std::lround(q));
    TMESH_CHECK(std::abs(q - r) < 1e-6, "field index at vertex " << vi << " is not a quarter integer (" << q << ")");
    g.quarter[vi] = r;
    g.isSingular[vi] = r != 0;
  }
  if (mergeClose || onto != 0 || !moves.empty())
    mergeCloseSingularities(mesh, isFeatureEdge, onto, moves, g.matching, g.quarter, g.isSingular, g.merges,
                            g.featureMoves);
  // Dual spanning tree by BFS, combing along it.
  g.comb.assign(nf, INT_MIN);
  g.isTree.assign(ne, 0);
  std::deque<int> queue{0};
  g.comb[0] = 0;
  int visited = 1;
  while (!queue.empty()) {
    int f = queue.front();
    queue.pop_front();
    for (auto h : om.fh_range(om.face_handle(f))) {
      auto oh = om.opposite_halfedge_handle(h);
      if (om.is_boundary(oh)) continue;
      int other = om.face_handle(oh).idx();
      if (g.comb[other] != INT_MIN) continue;
      auto eh = om.edge_handle(h);
      int e = eh.idx();
      g.isTree[e] = 1;
      bool fIsA = om.halfedge_handle(eh, 0) == h;
      g.comb[other] = mod4(fIsA ? g.comb[f] + g.matching[e] : g.comb[f] - g.matching[e]);
      ++visited;
      queue.push_back(other);
    }
  }
  TMESH_REQUIRE(visited == nf, "the parametrization needs an edge-connected mesh (" << visited << " of " << nf
                                                                                    << " triangles reached)");
  g.u.resize(nf);
  g.v.resize(nf);
  for (int f = 0; f < nf; ++f) {
    g.u[f] = rotateQuarter(g.dir[f], g.normal[f], g.comb[f]);
    g.v[f] = g.normal[f].cross(g.u[f]);
  }
  // Primal cut, pruned.
  g.isCut.assign(ne, 0);
  std::vector<int> degree(nv, 0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh) || g.isTree[e]) continue;
    g.isCut[e] = 1;
    ++degree[om.from_vertex_handle(om.halfedge_handle(eh, 0)).idx()];
    ++degree[om.to_vertex_handle(om.halfedge_handle(eh, 0)).idx()];
  }
  auto prunable = [&](int vi) { return degree[vi] == 1 && !g.isSingular[vi] && !om.is_boundary(om.vertex_handle(vi)); };
  std::vector<int> stack;
  for (int vi = 0; vi < nv; ++vi)
    if (prunable(vi)) stack.push_back(vi);
  while (!stack.empty()) {
    int vi = stack.back();
    stack.pop_back();
    if (!prunable(vi)) continue;
    for (auto h : om.voh_range(om.vertex_handle(vi))) {
      int e = om.edge_handle(h).idx();
      if (!g.isCut[e]) continue;
      g.isCut[e] = 0;
      --degree[vi];
      int other = om.to_vertex_handle(h).idx();
      --degree[other];
      if (prunable(other)) stack.push_back(other);
      break;
    }
  }
  g.rotation.assign(ne, 0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) continue;
    int A = om.face_handle(om.halfedge_handle(eh, 0)).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    int m = mod4(g.matching[e] + g.comb[A] - g.comb[B]);
    TMESH_CHECK(!g.isTree[e] || m == 0, "combing left matching " << m << " on dual-tree edge " << e);
    if (g.isCut[e]) g.rotation[e] = m;
    else
      TMESH_CHECK(m == 0, "non-zero matching " << m << " on edge " << e << " off the cut (a singularity was missed)");
  }
  return g;
}

} // namespace tmesh::param
