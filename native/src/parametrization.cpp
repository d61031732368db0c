// Cut graph, combing and seamless parametrization (Myles et al. 2010, Section 4).
//
// Outline:
//  1. Matchings of the facet field across every interior edge, index of every interior vertex.
//  2. Dual spanning tree (BFS), combing along it, primal cut = interior edges the tree does not cross, pruned of
//     dangling branches that end at regular interior vertices.
//  3. Unknowns: one (u, v) per wedge (vertex of the cut-open disk) and one translation per cut edge. Linear
//     constraints (transitions across cut edges, feature / boundary edges on iso-lines) are eliminated by sparse
//     Gaussian elimination with unit pivots, so integer free values give integer dependent values, and the reduced
//     quadratic problem stays SPD. Consecutive cut edges of one cut segment end up sharing one translation.
//  4. Continuous solve, rounding of all integer variables at once, re-solve, stiffening, local untangling, and a new
//     layout of the disks around cones that fold into a branch point (unfoldCone).
#include "tmesh/parametrization.h"

#include "detail/quarter_turns.h"
#include "detail/sparse_cholesky.h"
#include "detail/union_find.h"

#include <Eigen/Eigenvalues>
#include <Eigen/SparseCholesky>

#include <algorithm>
#include <array>
#include <chrono>
#include <climits>
#include <cmath>
#include <complex>
#include <deque>
#include <functional>
#include <iterator>
#include <numeric>
#include <optional>
#include <sstream>
#include <tuple>

namespace tmesh {
namespace {

using Vec3 = Eigen::Vector3d;
using Vec2 = Eigen::Vector2d;
using SpMat = Eigen::SparseMatrix<double>;
using RowSpMat = Eigen::SparseMatrix<double, Eigen::RowMajor>;
using SparseVec = std::vector<std::pair<int, double>>;
using Clock = std::chrono::steady_clock;
using HalfedgeHandle = TriMesh::HalfedgeHandle;

constexpr double kHalfPi = 0.5 * M_PI;
constexpr const char* kStage = "parametrization";

double secondsSince(Clock::time_point t0) { return std::chrono::duration<double>(Clock::now() - t0).count(); }
using detail::mod4;
using detail::rotateQuarterTurns;
Vec3 pos(const Mesh& mesh, int v) { return mesh.V.row(v).transpose(); }

/// x rotated by k quarter turns counter-clockwise around the unit normal n (x in the plane of n).
Vec3 rotateQuarter(Vec3 x, const Vec3& n, int k) {
  for (int i = 0; i < mod4(k); ++i) x = n.cross(x);
  return x;
}

/// Angle from d to x, counter-clockwise around n.
double angleAround(const Vec3& x, const Vec3& d, const Vec3& n) { return std::atan2(d.cross(x).dot(n), d.dot(x)); }

int cornerIndex(const Mesh& mesh, int f, int v) {
  for (int k = 0; k < 3; ++k)
    if (mesh.F(f, k) == v) return k;
  TMESH_CHECK(false, "vertex " << v << " is not a corner of triangle " << f);
  return -1;
}

double signedUvArea(const RowMatrixXd& uv, int f) {
  Vec2 a = uv.row(3 * f).transpose(), b = uv.row(3 * f + 1).transpose(), c = uv.row(3 * f + 2).transpose();
  Vec2 e1 = b - a, e2 = c - a;
  return 0.5 * (e1.x() * e2.y() - e1.y() * e2.x());
}

/// The parametric corner angles of a triangle with corners p[0..2] in (u, v).
std::array<double, 3> cornerAngles(const std::array<Vec2, 3>& p) {
  std::array<double, 3> angle;
  for (int k = 0; k < 3; ++k) {
    const Vec2 x = p[(k + 1) % 3] - p[k], y = p[(k + 2) % 3] - p[k];
    angle[k] = std::atan2(x.x() * y.y() - x.y() * y.x(), x.dot(y));
  }
  return angle;
}

/// Adds the parametric corner angles of triangle f, corners p[0..2] in (u, v), to the angle sums of its vertices.
void addCornerAngles(const Mesh& mesh, int f, const std::array<Vec2, 3>& p, std::vector<double>& sum) {
  const std::array<double, 3> angle = cornerAngles(p);
  for (int k = 0; k < 3; ++k) sum[mesh.F(f, k)] += angle[k];
}

/// Whether an interior vertex with parametric angle sum `sum` is a fold for its quarter index: winding errors are
/// whole turns, so half a quarter separates them from rounding noise.
bool isAngleDefect(double sum, int quarterIndex) { return std::abs(sum - (4 - quarterIndex) * kHalfPi) > 0.5 * kHalfPi; }

// ---------------------------------------------------------------------------------------------------------------
// Field, matchings, cut graph.

struct CutGraph {
  std::vector<Vec3> normal;     // #F unit normals
  std::vector<Vec3> dir;        // #F faceDir projected and normalized
  std::vector<int> matching;    // #E: transport of dir_A across the edge ~ R^m dir_B (interior edges)
  std::vector<int> comb;        // #F
  std::vector<Vec3> u, v;       // #F combed frame (u = target of grad u / h, v = n x u)
  std::vector<char> isTree;     // #E dual spanning tree edges
  std::vector<char> isCut;      // #E
  std::vector<int> rotation;    // #E: combed matching (uv_B = R^rotation uv_A + t); 0 off the cut
  Eigen::VectorXi quarter;      // #V index * 4 at interior vertices
  std::vector<char> isSingular; // #V
  std::vector<std::array<int, 2>> merges; // (kept, removed) singular vertex pairs (mergeCloseSingularities)
  std::vector<std::array<int, 2>> featureMoves; // (feature vertex, cone) moved onto feature curves
};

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

// ---------------------------------------------------------------------------------------------------------------
// Sparse Gaussian elimination of homogeneous linear constraints.
//
// Every eliminated variable keeps its definition in terms of free variables only. Pivots are chosen with
// coefficient +-1 where possible (then by variable priority), so with integer constraint coefficients every
// definition has integer coefficients and integer free values give integer dependent values.

class Eliminator {
public:
  explicit Eliminator(std::vector<int> priority)
      : prio_(std::move(priority)), n_(int(prio_.size())), elim_(n_, 0), def_(n_), users_(n_), acc_(n_, 0.0),
        inAcc_(n_, 0) {}

  /// Adds the constraint sum c_j x_j = 0; returns the eliminated variable or -1 if the row was redundant.
  int addRow(const SparseVec& row) {
    for (auto [j, c] : row) {
      if (elim_[j])
        for (auto [k, a] : def_[j]) add(k, c * a);
      else
        add(j, c);
    }
    SparseVec r = take();
    if (r.empty()) {
      ++redundant_;
      return -1;
    }
    int best = -1, bestPrio = INT_MAX;
    bool bestUnit = false;
    double bestAbs = 0, bestC = 0;
    for (auto [j, c] : r) {
      double a = std::abs(c);
      bool unit = std::abs(a - 1) < 1e-9;
      bool better = best < 0 || (unit && !bestUnit) ||
                    (unit == bestUnit && (prio_[j] < bestPrio || (prio_[j] == bestPrio && a > bestAbs)));
      if (better) best = j, bestPrio = prio_[j], bestUnit = unit, bestAbs = a, bestC = c;
    }
    if (!bestUnit) ++nonUnitPivots_;
    SparseVec d;
    d.reserve(r.size() - 1);
    for (auto [j, c] : r)
      if (j != best) d.emplace_back(j, -c / bestC);
    // Substitute the new definition into the definitions that use `best`.
    std::vector<int> users;
    users.swap(users_[best]);
    for (int u : users) {
      auto& du = def_[u];
      auto it = std::find_if(du.begin(), du.end(), [&](const auto& p) { return p.first == best; });
      if (it == du.end()) continue; // stale or duplicate entry
      double a = it->second;
      du.erase(it);
      for (auto [k, c] : du) add(k, c);
      for (auto [k, c] : d) {
        if (!inAcc_[k]) users_[k].push_back(u);
        add(k, a * c);
      }
      du = take();
    }
    for (auto [k, c] : d) users_[k].push_back(best);
    def_[best] = std::move(d);
    elim_[best] = 1;
    return best;
  }

  bool eliminated(int j) const { return elim_[j]; }
  const SparseVec& definition(int j) const { return def_[j]; }
  /// The variable as a combination of free variables.
  SparseVec expression(int j) const { return elim_[j] ? def_[j] : SparseVec{{j, 1.0}}; }
  int numVariables() const { return n_; }
  int redundantRows() const { return redundant_; }
  int nonUnitPivots() const { return nonUnitPivots_; }

private:
  void add(int k, double c) {
    if (!inAcc_[k]) {
      inAcc_[k] = 1;
      touched_.push_back(k);
    }
    acc_[k] += c;
  }
  SparseVec take() {
    std::sort(touched_.begin(), touched_.end());
    SparseVec r;
    r.reserve(touched_.size());
    for (int k : touched_) {
      if (std::abs(acc_[k]) > 1e-12) r.emplace_back(k, acc_[k]);
      acc_[k] = 0;
      inAcc_[k] = 0;
    }
    touched_.clear();
    return r;
  }

  std::vector<int> prio_;
  int n_;
  std::vector<char> elim_;
  std::vector<SparseVec> def_;
  std::vector<std::vector<int>> users_;
  std::vector<double> acc_;
  std::vector<char> inAcc_;
  std::vector<int> touched_;
  int redundant_ = 0, nonUnitPivots_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// Reduced quadratic problem.

struct Problem {
  int nf = 0;
  double h = 1;
  std::vector<double> area;            // #F surface area
  std::vector<std::array<Vec2, 3>> gradPhi; // #F hat-function gradients in the combed frame (u, v)
  std::vector<int> cornerWedge;        // #F*3
  std::vector<SparseVec> wedgeExpr;    // 2 * #W: wedge component in free-variable indices
  int nFree = 0;
};

/// The unweighted gradient operator restricted to the unknowns: row 4 f + 2 c + d is d/dx_d of component c on f.
struct Assembly {
  SpMat B;                  // 4F by #unknowns
  Eigen::VectorXd c0;       // 4F: contribution of fixed variables
  std::vector<int> column;  // free variable -> column or -1 if fixed
  std::vector<int> unknown; // column -> free variable
};

Assembly assemble(const Problem& P, const std::vector<char>& fixed, const Eigen::VectorXd& value) {
  Assembly a;
  a.column.assign(P.nFree, -1);
  for (int j = 0; j < P.nFree; ++j)
    if (!fixed[j]) {
      a.column[j] = int(a.unknown.size());
      a.unknown.push_back(j);
    }
  a.c0 = Eigen::VectorXd::Zero(4 * P.nf);
  std::vector<Eigen::Triplet<double>> T;
  T.reserve(size_t(P.nf) * 4 * 3 * 2);
  for (int f = 0; f < P.nf; ++f)
    for (int k = 0; k < 3; ++k) {
      int w = P.cornerWedge[3 * f + k];
      for (int c = 0; c < 2; ++c)
        for (auto [j, coef] : P.wedgeExpr[2 * w + c])
          for (int d = 0; d < 2; ++d) {
            int row = 4 * f + 2 * c + d;
            double g = P.gradPhi[f][k][d] * coef;
            if (a.column[j] >= 0) T.emplace_back(row, a.column[j], g);
            else a.c0[row] += g * value[j];
          }
    }
  a.B.resize(4 * P.nf, int(a.unknown.size()));
  a.B.setFromTriplets(T.begin(), T.end());
  return a;
}

Eigen::VectorXd targets(const Problem& P) {
  Eigen::VectorXd t = Eigen::VectorXd::Zero(4 * P.nf);
  for (int f = 0; f < P.nf; ++f) t[4 * f] = t[4 * f + 3] = P.h;
  return t;
}

/// Weighted least squares on the unknowns: H = B^T D B with D = weight * area per triangle. The pattern of H and the
/// slot of every product term are built once, so a stiffening iteration only scatters the new weights into H and
/// refactors numerically (the symbolic analysis is done once per solver).
///
/// At supernodal sizes the fill-reducing order (METIS, the costliest part of the analysis there) can be handed over
/// from a solver on a superset of the free variables: `freeOrder` lists free variables in elimination order, and the
/// unknowns of this assembly are eliminated in the order they appear there (an induced order fills no more than the
/// original one did on the larger system).
class WeightedSolver {
public:
  /// Columns with more entries than this count as dense for `denseLast`.
  static constexpr int kDenseDegree = 200;

  WeightedSolver(const Problem& P, const Assembly& a, const std::vector<int>& freeOrder = {},
                 double maxFactorEntries = 0, bool denseLast = false)
      : P_(P), a_(a), residual_(targets(P) - a.c0) {
    // Row-major B: the entries of each gradient row are contiguous; a row never spans two triangles.
    Brow_ = a.B;
    const int n = int(a.B.cols());
    // Lower-triangle pattern (row >= col) of the sum of the per-row outer products, and the slot (index into H's
    // values) of every product term in the order solve() visits them: the terms bucketed by column (counting sort),
    // each column's rows made unique (marker per row) and sorted, then each term pointed at its row's entry.
    std::vector<int> start(n + 1, 0);
    forEachTerm([&](int col, int) { ++start[col + 1]; });
    long long total = 0;
    for (int c = 0; c < n; ++c) {
      total += start[c + 1];
      TMESH_CHECK(total <= INT_MAX, "parametrization: the normal matrix has more than 2^31 product terms");
      start[c + 1] = int(total);
    }
    const int terms = start[n];
    std::vector<int> rowOf(terms), termOf(terms), fill(start.begin(), start.end() - 1);
    int term = 0;
    forEachTerm([&](int col, int row) {
      const int t = fill[col]++;
      rowOf[t] = row;
      termOf[t] = term++;
    });
    std::vector<int>().swap(fill);
    std::vector<int> outer(n + 1, 0), inner, seenIn(n, -1), entryOf(n, 0);
    inner.reserve(size_t(terms) / 2);
    slot_.resize(terms);
    for (int c = 0; c < n; ++c) {
      const size_t first = inner.size();
      for (int t = start[c]; t < start[c + 1]; ++t)
        if (seenIn[rowOf[t]] != c) seenIn[rowOf[t]] = c, inner.push_back(rowOf[t]);
      std::sort(inner.begin() + first, inner.end());
      for (size_t i = first; i < inner.size(); ++i) entryOf[inner[i]] = int(i);
      for (int t = start[c]; t < start[c + 1]; ++t) slot_[termOf[t]] = entryOf[rowOf[t]];
      outer[c + 1] = int(inner.size());
    }
    H_.resize(n, n);
    H_.resizeNonZeros(int(inner.size()));
    std::copy(outer.begin(), outer.end(), H_.outerIndexPtr());
    std::copy(inner.begin(), inner.end(), H_.innerIndexPtr());
    std::fill(H_.valuePtr(), H_.valuePtr() + inner.size(), 0.0);
    std::vector<int> order;
    if (!freeOrder.empty()) {
      order.reserve(n);
      std::vector<char> placed(n, 0), dense(n, 0);
      if (denseLast) { // columns with more than kDenseDegree entries (wedges a whole cut branch refers to): last
        std::vector<int> degree(n, 0);
        for (int c = 0; c < n; ++c)
          for (int k = outer[c]; k < outer[c + 1]; ++k) ++degree[c], ++degree[inner[k]];
        for (int c = 0; c < n; ++c) dense[c] = degree[c] > kDenseDegree;
      }
      for (int j : freeOrder)
        if (a.column[j] >= 0 && !dense[a.column[j]]) order.push_back(a.column[j]), placed[a.column[j]] = 1;
      for (int c = 0; c < n; ++c) // dense columns, and unknowns fixed in the larger system (its gauge): last
        if (!placed[c]) order.push_back(c);
    }
    TMESH_CHECK(llt_.analyzePattern(H_, order.empty() ? nullptr : &order),
                "parametrization: symbolic Cholesky analysis failed");
    // The given order ignores couplings this system has and the larger one had not (the alignment's constraints
    // join distant cones): past maxFactorEntries (> 0) it is dropped for METIS's own order.
    if (!order.empty() && maxFactorEntries > 0 && llt_.factorEntries() > maxFactorEntries)
      TMESH_CHECK(llt_.analyzePattern(H_), "parametrization: symbolic Cholesky analysis failed");
  }

  /// Entries of the factor (supernodal sizes only, else 0).
  double factorEntries() const { return llt_.factorEntries(); }

  Eigen::VectorXd solve(const std::vector<double>& weight) {
    Eigen::VectorXd D(4 * P_.nf);
    for (int f = 0; f < P_.nf; ++f) D.segment<4>(4 * f).setConstant(weight[f] * P_.area[f]);
    double* value = H_.valuePtr();
    std::fill(value, value + H_.nonZeros(), 0.0);
    // Terms are multiplied and summed in the order of the sparse product (B^T D) B, so the result does not depend on
    // this assembly (the rounding and repair decisions downstream are sensitive to the last bit).
    Eigen::VectorXd rhs = Eigen::VectorXd::Zero(H_.cols());
    size_t k = 0;
    for (int r = 0; r < Brow_.rows(); ++r) {
      const double d = D[r];
      for (RowSpMat::InnerIterator p(Brow_, r); p; ++p) {
        rhs[p.col()] += p.value() * d * residual_[r];
        for (RowSpMat::InnerIterator q(Brow_, r); q; ++q)
          if (q.col() >= p.col()) value[slot_[k++]] += q.value() * d * p.value();
      }
    }
    TMESH_CHECK(llt_.factorize(H_),
                "parametrization: Cholesky factorization failed (the reduced system is not positive definite)");
    Eigen::VectorXd x = llt_.solve(rhs);
    TMESH_CHECK(x.allFinite(), "parametrization: sparse solve failed");
    return x;
  }

  /// The elimination order of the analysis in free variables (empty below the supernodal size).
  std::vector<int> freeOrder() const {
    std::vector<int> order = llt_.order();
    for (int& c : order) c = a_.unknown[c];
    return order;
  }

  /// B in row-major storage (the local repairs read it by triangle).
  const RowSpMat& rowMajorB() const { return Brow_; }

private:
  /// f(col, row) for every product term of H's lower triangle (entry pairs of one row of B with row >= col), in the
  /// order solve() scatters them.
  template <typename F>
  void forEachTerm(F&& f) const {
    for (int r = 0; r < Brow_.rows(); ++r)
      for (RowSpMat::InnerIterator p(Brow_, r); p; ++p)
        for (RowSpMat::InnerIterator q(Brow_, r); q; ++q)
          if (q.col() >= p.col()) f(int(p.col()), int(q.col()));
  }

  const Problem& P_;
  const Assembly& a_;
  RowSpMat Brow_;
  Eigen::VectorXd residual_; // 4F: target gradients minus the fixed variables' contribution (constant per system)
  SpMat H_;               // lower triangle
  std::vector<int> slot_; // per product term (row of B, entry pair with col(q) >= col(p)): index into H_'s values
  // Eigen's simplicial LL^T below detail::kSupernodalFromUnknowns, CHOLMOD supernodal (METIS) from there on.
  detail::SparseCholesky<Eigen::SimplicialLLT<SpMat, Eigen::Lower>> llt_;
};

/// Free-variable values from unknown values.
Eigen::VectorXd freeValues(const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value) {
  for (size_t c = 0; c < a.unknown.size(); ++c) value[a.unknown[c]] = x[c];
  return value;
}

/// Jacobians (in units of h, combed frame) of every triangle: row f = (du/dx, du/dy, dv/dx, dv/dy) / h.
RowMatrixXd jacobians(const Problem& P, const Assembly& a, const Eigen::VectorXd& x) {
  Eigen::VectorXd g = (a.B * x + a.c0) / P.h;
  RowMatrixXd J(P.nf, 4);
  for (int f = 0; f < P.nf; ++f) J.row(f) = g.segment<4>(4 * f).transpose();
  return J;
}

/// The Jacobian of one triangle, as the row of jacobians(): (B x + c0) / h on its four rows (B in row-major storage).
Eigen::Vector4d faceJacobian(const Problem& P, const Assembly& a, const RowSpMat& Brow, const Eigen::VectorXd& x,
                             int f) {
  return (Brow.middleRows(4 * f, 4) * x + a.c0.segment<4>(4 * f)) / P.h;
}

double det2(const Eigen::Ref<const Eigen::RowVector4d>& j) { return j[0] * j[3] - j[1] * j[2]; }

double energyOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x) {
  Eigen::VectorXd r = a.B * x + a.c0 - targets(P);
  double e = 0, total = 0;
  for (int f = 0; f < P.nf; ++f) {
    e += P.area[f] * r.segment<4>(4 * f).squaredNorm();
    total += P.area[f];
  }
  return e / (P.h * P.h * total);
}

/// Finds sectors around vertices, bounded by two iso-constrained feature edges, whose parametric angle closes to 0
/// in the solution `wedgeUv`, and marks one bounding edge of each (the one deviating more from the field) in
/// `dropIso`. Returns the number of edges marked.
template <class Iso, class WedgeUv>
int releaseFoldedFeatureEdges(const Mesh& mesh, const std::vector<Iso>& iso, std::vector<char>& dropIso,
                              const WedgeUv& wedgeUv, const std::vector<int>& cornerWedge) {
  const auto& om = mesh.om;
  std::vector<double> deviation(mesh.numEdges(), -1);
  std::vector<int> count(mesh.numVertices(), 0);
  for (const auto& c : iso) {
    deviation[c.edge] = c.deviation;
    ++count[c.p];
    ++count[c.q];
  }
  auto cornerAngle = [&](HalfedgeHandle h) { // parametric angle of face(h) at from(h)
    int f = om.face_handle(h).idx(), k = cornerIndex(mesh, f, om.from_vertex_handle(h).idx());
    Vec2 p = wedgeUv(cornerWedge[3 * f + k]), a = wedgeUv(cornerWedge[3 * f + (k + 1) % 3]),
         b = wedgeUv(cornerWedge[3 * f + (k + 2) % 3]);
    Vec2 da = a - p, db = b - p;
    return std::atan2(da.x() * db.y() - da.y() * db.x(), da.dot(db));
  };
  int released = 0;
  for (int vi = 0; vi < mesh.numVertices(); ++vi) {
    if (count[vi] < 2) continue;
    auto vh = om.vertex_handle(vi);
    // Start at a constrained outgoing halfedge with a face on its left.
    HalfedgeHandle start;
    for (auto h : om.voh_range(vh))
      if (!om.is_boundary(h) && deviation[om.edge_handle(h).idx()] >= 0 && !dropIso[om.edge_handle(h).idx()]) {
        start = h;
        break;
      }
    if (!start.is_valid()) continue;
    HalfedgeHandle h = start;
    double sum = 0;
    int sectorStart = om.edge_handle(start).idx(), guard = 0;
    auto constrained = [&](int e) { return e >= 0 && deviation[e] >= 0 && !dropIso[e]; };
    do {
      sum += cornerAngle(h);
      HalfedgeHandle next = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
      int en = om.edge_handle(next).idx();
      if (om.is_boundary(next)) {
        // The sector ends at the boundary; continue after the boundary gap.
        for (auto hb : om.voh_range(vh))
          if (om.is_boundary(om.opposite_halfedge_handle(hb)) && !om.is_boundary(hb)) next = hb;
        sum = 0;
        sectorStart = om.edge_handle(next).idx();
        if (next == start) break;
      } else if (constrained(en)) {
        if (sum < 0.25 * M_PI && constrained(sectorStart)) {
          int worse = deviation[sectorStart] > deviation[en] ? sectorStart : en;
          dropIso[worse] = 1;
          ++released;
        }
        sum = 0;
        sectorStart = en;
      }
      h = next;
    } while (h != start && ++guard < 1000);
  }
  return released;
}

/// Rounds every roundable free variable to an integer, all at once but in order of confidence (closest to an
/// integer first): the nearest integer unless that makes a triangle whose corners are then fully determined collapse
/// to a line or flip, in which case the other neighbouring integer is tried. Returns the number of variables whose
/// nearest integer was rejected.
int roundWithoutCollapse(const Problem& P, const std::vector<char>& roundable, Eigen::VectorXd& value,
                         std::vector<char>& fixed) {
  const int nwc = int(P.wedgeExpr.size());
  std::vector<std::vector<int>> usedBy(P.nFree);
  for (int wc = 0; wc < nwc; ++wc)
    for (auto [j, c] : P.wedgeExpr[wc])
      if (roundable[j]) usedBy[j].push_back(wc);
  std::vector<std::vector<int>> wedgeFaces(nwc / 2);
  for (int c = 0; c < 3 * P.nf; ++c) wedgeFaces[P.cornerWedge[c]].push_back(c / 3);
  auto determined = [&](int wc, double& v) {
    v = 0;
    for (auto [j, c] : P.wedgeExpr[wc]) {
      if (!fixed[j]) return false;
      v += c * value[j];
    }
    return true;
  };
  auto collapses = [&](int f) {
    double uv[3][2];
    bool all[2] = {true, true};
    for (int k = 0; k < 3; ++k)
      for (int c = 0; c < 2; ++c) all[c] = determined(2 * P.cornerWedge[3 * f + k] + c, uv[k][c]) && all[c];
    for (int c = 0; c < 2; ++c)
      if (all[c] && std::abs(uv[0][c] - uv[1][c]) < 1e-9 && std::abs(uv[0][c] - uv[2][c]) < 1e-9) return true;
    // Two corners fully determined at the same point: the edge between them collapses.
    bool point[3];
    for (int k = 0; k < 3; ++k)
      point[k] = determined(2 * P.cornerWedge[3 * f + k], uv[k][0]) && determined(2 * P.cornerWedge[3 * f + k] + 1, uv[k][1]);
    for (int k = 0; k < 3; ++k) {
      int l = (k + 1) % 3;
      if (point[k] && point[l] && std::abs(uv[k][0] - uv[l][0]) < 1e-9 && std::abs(uv[k][1] - uv[l][1]) < 1e-9)
        return true;
    }
    if (all[0] && all[1]) {
      double area = (uv[1][0] - uv[0][0]) * (uv[2][1] - uv[0][1]) - (uv[1][1] - uv[0][1]) * (uv[2][0] - uv[0][0]);
      if (area <= 0) return true;
    }
    return false;
  };
  std::vector<int> order;
  for (int i = 0; i < P.nFree; ++i)
    if (roundable[i]) order.push_back(i);
  auto gap = [&](int i) { return std::abs(value[i] - std::round(value[i])); };
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return gap(a) < gap(b); });
  std::vector<int> faces;
  int conflicts = 0;
  for (int i : order) {
    double x = value[i], nearest = std::round(x);
    double other = x < nearest ? nearest - 1 : nearest + 1;
    faces.clear();
    for (int wc : usedBy[i])
      for (int f : wedgeFaces[wc / 2]) faces.push_back(f);
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    fixed[i] = 1;
    bool done = false;
    for (double candidate : {nearest, other, 2 * nearest - other, 2 * other - nearest}) {
      value[i] = candidate;
      if (std::none_of(faces.begin(), faces.end(), collapses)) {
        done = true;
        if (candidate != nearest) ++conflicts;
        break;
      }
    }
    if (!done) value[i] = nearest; // no better choice: stiffening and the repair deal with it
  }
  return conflicts;
}

// ---------------------------------------------------------------------------------------------------------------
// Local untangling (Garanzha et al. 2021): minimize sum area * f_eps(J) over the unknowns near bad triangles.

struct Untangler {
  const Problem& P;
  const Assembly& a;
  const SpMat& Bcol;                   // = a.B (column access)
  const RowSpMat& Brow;                // a.B in row-major storage
  std::vector<int> opt;                // optimized columns
  std::vector<int> faces;              // energy faces
  double eps = 1;
  static constexpr double lambda = 0.5;

  Untangler(const Problem& P_, const Assembly& a_, const RowSpMat& Brow_) : P(P_), a(a_), Bcol(a_.B), Brow(Brow_) {}

  static double chi(double D, double e) { return 0.5 * (D + std::sqrt(e * e + D * D)); }
  static double chiPrime(double D, double e) { return 0.5 * (1 + D / std::sqrt(e * e + D * D)); }

  /// Energy and gradient (w.r.t. the optimized columns) at the full unknown vector x.
  double evaluate(const Eigen::VectorXd& x, Eigen::VectorXd* grad, double* minDet) const {
    double E = 0, md = INFINITY;
    if (grad) grad->setZero(opt.size());
    for (int f : faces) {
      Eigen::Vector4d J;
      for (int r = 0; r < 4; ++r) {
        double s = a.c0[4 * f + r];
        for (RowSpMat::InnerIterator it(Brow, 4 * f + r); it; ++it)
          s += it.value() * x[it.col()];
        J[r] = s / P.h;
      }
      double D = J[0] * J[3] - J[1] * J[2];
      md = std::min(md, D);
      double tr = J.squaredNorm(), c = chi(D, eps), cp = chiPrime(D, eps);
      double f1 = tr / c, f2 = (D * D + 1) / c;
      const double wf = P.area[f] * P.h * P.h; // target parametric area: O(1) per triangle at any mesh scale
      E += wf * ((1 - lambda) * f1 + lambda * f2);
      if (grad) {
        Eigen::Vector4d cof(J[3], -J[2], -J[1], J[0]);
        double dD = (1 - lambda) * (-tr * cp / (c * c)) + lambda * (2 * D / c - (D * D + 1) * cp / (c * c));
        Eigen::Vector4d dJ = (1 - lambda) * 2 * J / c + dD * cof;
        dJ *= wf / P.h;
        for (int r = 0; r < 4; ++r)
          for (RowSpMat::InnerIterator it(Brow, 4 * f + r); it; ++it) {
            int li = localIndex[it.col()];
            if (li >= 0) (*grad)[li] += dJ[r] * it.value();
          }
      }
    }
    if (minDet) *minDet = md;
    return E;
  }

  std::vector<int> localIndex; // column -> index in opt or -1

  /// L-BFGS on the optimized columns at fixed eps.
  void minimize(Eigen::VectorXd& x, int maxIter) const {
    const int m = 7;
    const int n = int(opt.size());
    std::vector<Eigen::VectorXd> S, Y;
    Eigen::VectorXd g, gNew;
    double E = evaluate(x, &g, nullptr);
    // The trial point: equal to x outside the region's unknowns throughout (only those are written, here and in x),
    // so it is copied whole once instead of twice per iteration (the whole map's unknowns, for a region of a few).
    Eigen::VectorXd xNew = x;
    for (int it = 0; it < maxIter; ++it) {
      Eigen::VectorXd q = -g;
      std::vector<double> alpha(S.size());
      for (int i = int(S.size()) - 1; i >= 0; --i) {
        alpha[i] = S[i].dot(q) / Y[i].dot(S[i]);
        q -= alpha[i] * Y[i];
      }
      if (!S.empty()) q *= S.back().dot(Y.back()) / Y.back().squaredNorm();
      for (size_t i = 0; i < S.size(); ++i) {
        double beta = Y[i].dot(q) / Y[i].dot(S[i]);
        q += (alpha[i] - beta) * S[i];
      }
      if (q.dot(g) >= 0) q = -g; // not a descent direction: fall back to steepest descent
      double step = S.empty() ? std::min(1.0, 0.1 / std::max(1e-30, q.cwiseAbs().maxCoeff())) : 1.0;
      double ENew = E;
      bool accepted = false, haveGradient = false;
      for (int ls = 0; ls < 40; ++ls) {
        for (int i = 0; i < n; ++i) xNew[opt[i]] = x[opt[i]] + step * q[i];
        // The first trial (usually accepted) computes the gradient with the energy; later ones the energy only.
        haveGradient = ls == 0;
        ENew = evaluate(xNew, haveGradient ? &gNew : nullptr, nullptr);
        if (std::isfinite(ENew) && ENew <= E + 1e-4 * step * q.dot(g)) {
          accepted = true;
          break;
        }
        step *= 0.5;
      }
      if (!accepted) break;
      if (!haveGradient) evaluate(xNew, &gNew, nullptr);
      Eigen::VectorXd s(n), y = gNew - g;
      for (int i = 0; i < n; ++i) s[i] = xNew[opt[i]] - x[opt[i]];
      for (int i = 0; i < n; ++i) x[opt[i]] = xNew[opt[i]];
      double dE = E - ENew;
      E = ENew;
      g = gNew;
      if (s.dot(y) > 1e-14) {
        S.push_back(s);
        Y.push_back(y);
        if (int(S.size()) > m) S.erase(S.begin()), Y.erase(Y.begin());
      }
      if (dE < 1e-10 * std::abs(E) || g.norm() < 1e-12 * std::abs(E)) break;
    }
  }
};

/// Local repair of the triangles with det J < minDet; returns the outer iterations run. The region also holds the
/// triangles around `seedVertices`; `eps0` > 0 replaces the initial epsilon (small: the barrier keeps the topology of
/// the start), and `folds` (if set) counts the fold vertices of a candidate: the repair is done only without them.
int untangle(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow, Eigen::VectorXd& x,
             double minDet, int rings, int maxOuter, const ProgressCallback& progress,
             const std::vector<int>& seedVertices = {}, double eps0 = 0,
             const std::function<int(const Eigen::VectorXd&)>& folds = {},
             const std::vector<int>* candidates = nullptr) {
  std::vector<char> inRegion(P.nf, 0);
  std::vector<int> front;
  const auto& om = mesh.om;
  if (candidates) { // ascending, and every triangle with det J < minDet is among them: no pass over the mesh
    for (int f : *candidates)
      if (det2(faceJacobian(P, a, Brow, x, f).transpose()) < minDet) inRegion[f] = 1, front.push_back(f);
  } else {
    const RowMatrixXd J = jacobians(P, a, x);
    for (int f = 0; f < P.nf; ++f)
      if (det2(J.row(f)) < minDet) inRegion[f] = 1, front.push_back(f);
  }
  for (int v : seedVertices)
    for (auto fh : om.vf_range(om.vertex_handle(v)))
      if (!inRegion[fh.idx()]) inRegion[fh.idx()] = 1, front.push_back(fh.idx());
  if (front.empty()) return 0;
  for (int r = 0; r < rings; ++r) {
    std::vector<int> next;
    for (int f : front)
      for (int k = 0; k < 3; ++k)
        for (auto fh : om.vf_range(om.vertex_handle(mesh.F(f, k)))) {
          int g = fh.idx();
          if (!inRegion[g]) inRegion[g] = 1, next.push_back(g);
        }
    front.swap(next);
  }
  Untangler U(P, a, Brow);
  U.localIndex.assign(a.unknown.size(), -1);
  for (int f = 0; f < P.nf; ++f) {
    if (!inRegion[f]) continue;
    for (int r = 0; r < 4; ++r)
      for (RowSpMat::InnerIterator it(U.Brow, 4 * f + r); it; ++it)
        if (U.localIndex[it.col()] < 0) {
          U.localIndex[it.col()] = int(U.opt.size());
          U.opt.push_back(int(it.col()));
        }
  }
  if (U.opt.empty()) return 0;
  std::vector<char> isEnergyFace(P.nf, 0);
  for (int c : U.opt)
    for (SpMat::InnerIterator it(U.Bcol, c); it; ++it) isEnergyFace[it.row() / 4] = 1;
  for (int f = 0; f < P.nf; ++f)
    if (isEnergyFace[f]) U.faces.push_back(f);

  double md;
  U.eps = 1.0;
  U.evaluate(x, nullptr, &md);
  if (md < 0) U.eps = std::max(1e-3, 2 * std::abs(md));
  if (eps0 > 0) U.eps = eps0;
  int outer = 0, bestBad = INT_MAX, sinceBest = 0;
  for (; outer < maxOuter; ++outer) {
    reportProgress(progress, kStage, 0.9 + 0.1 * outer / maxOuter);
    double Eprev = U.evaluate(x, nullptr, nullptr);
    U.minimize(x, 100);
    double E = U.evaluate(x, nullptr, &md);
    const int nFolds = folds ? folds(x) : 0;
    if (md >= minDet && nFolds == 0) {
      ++outer;
      break;
    }
    int bad = nFolds;
    for (int f : U.faces) {
      bad += det2(faceJacobian(P, a, U.Brow, x, f).transpose()) < minDet;
    }
    if (bad < bestBad) bestBad = bad, sinceBest = 0;
    else if (++sinceBest >= 10) { // no progress: the configuration is locked by the integer constraints
      ++outer;
      break;
    }
    double sigma = std::max(1 - E / Eprev, 0.1);
    double mu = (1 - sigma) * Untangler::chi(md, U.eps);
    U.eps = md < mu ? 2 * std::sqrt(mu * (mu - md)) : 1e-10;
    U.eps = std::max(U.eps, 1e-12);
  }
  return outer;
}

/// (u, v) of corner `corner` (3 f + k) of the map with unknowns x; `value` holds the fixed free variables.
Vec2 cornerUvAt(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, const Eigen::VectorXd& value,
                int corner) {
  Vec2 uv;
  for (int d = 0; d < 2; ++d) {
    double s = 0;
    for (auto [j, coef] : P.wedgeExpr[2 * P.cornerWedge[corner] + d])
      s += coef * (a.column[j] >= 0 ? x[a.column[j]] : value[j]);
    uv[d] = s;
  }
  return uv;
}

/// Corner (u, v) of the map with unknowns x; `value` holds the fixed free variables.
RowMatrixXd cornerUvOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value) {
  value = freeValues(a, x, std::move(value));
  RowMatrixXd uv(3 * P.nf, 2);
  for (int c = 0; c < 3 * P.nf; ++c)
    for (int d = 0; d < 2; ++d) {
      double s = 0;
      for (auto [j, coef] : P.wedgeExpr[2 * P.cornerWedge[c] + d]) s += coef * value[j];
      uv(c, d) = s;
    }
  return uv;
}

/// Marks the vertices within `rings` rings of the marked set; `front` lists the marked vertices to grow from.
void growVertexRings(const Mesh& mesh, std::vector<char>& marked, std::vector<int> front, int rings) {
  for (int r = 0; r < rings && !front.empty(); ++r) {
    std::vector<int> next;
    for (int v : front)
      for (auto w : mesh.om.vv_range(mesh.om.vertex_handle(v)))
        if (!marked[w.idx()]) marked[w.idx()] = 1, next.push_back(w.idx());
    front.swap(next);
  }
}

/// Counts flipped (det J <= 0) and degenerate (0 < det J < minDet) triangles of the map x; returns the Jacobians.
RowMatrixXd countBadTriangles(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, double minDet,
                              int& flipped, int& degenerate) {
  RowMatrixXd J = jacobians(P, a, x);
  flipped = degenerate = 0;
  for (int f = 0; f < P.nf; ++f) {
    const double d = det2(J.row(f));
    if (d <= 0) ++flipped;
    else if (d < minDet) ++degenerate;
  }
  return J;
}

/// The quarter turn k for which rotateQuarterTurns(from, k) is closest to `to` (charts of neighbouring triangles
/// differ by one).
int quarterBetween(const Vec2& from, const Vec2& to) {
  int best = 0;
  double bestErr = INFINITY;
  for (int k = 0; k < 4; ++k) {
    double err = (rotateQuarterTurns(from, k) - to).norm();
    if (err < bestErr) bestErr = err, best = k;
  }
  return best;
}

/// Global -> local index maps over the vertices, triangles and edges of the mesh for the disks of unfoldCone: -1
/// outside the disk; every entry set is reset before the next disk, so one allocation serves all cones.
struct DiskIndex {
  std::vector<int> vertex, face, edge;
  /// The triangles with det J < minDet of the current map, ascending (after the first unfoldCone; kept up to date by
  /// it), so that the untangler's region needs no pass over the mesh.
  bool badKnown = false;
  std::vector<int> bad;
  explicit DiskIndex(const Mesh& mesh)
      : vertex(mesh.numVertices(), -1), face(mesh.numFaces(), -1), edge(mesh.numEdges(), -1) {}
};

/// Bad triangles (det J < minDet) and fold vertices (angleDefectVertices) among those the change from `x0` to `x1`
/// touches, after minus before: the change of badTriangles and of the fold count, without a pass over the mesh.
/// `touched` (if given) gets those triangles, ascending.
std::pair<int, int> localBadChange(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow,
                                   const Eigen::VectorXd& value, const Eigen::VectorXi& quarter,
                                   const Eigen::VectorXd& x0, const Eigen::VectorXd& x1, double minDet,
                                   std::vector<int>* touched = nullptr) {
  const auto& om = mesh.om;
  std::vector<int> faces, vertices;
  for (Eigen::Index col = 0; col < x0.size(); ++col)
    if (x0[col] != x1[col])
      for (SpMat::InnerIterator it(a.B, col); it; ++it) faces.push_back(int(it.row() / 4));
  std::sort(faces.begin(), faces.end());
  faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
  auto det = [&](const Eigen::VectorXd& x, int f) { return det2(faceJacobian(P, a, Brow, x, f).transpose()); };
  int bad = 0;
  for (int f : faces) {
    bad += det(x1, f) < minDet;
    bad -= det(x0, f) < minDet;
    for (int k = 0; k < 3; ++k) vertices.push_back(mesh.F(f, k));
  }
  std::sort(vertices.begin(), vertices.end());
  vertices.erase(std::unique(vertices.begin(), vertices.end()), vertices.end());
  auto cornerUv = [&](const Eigen::VectorXd& x, int corner) { return cornerUvAt(P, a, x, value, corner); };
  int folds = 0;
  std::vector<int> around;
  for (int v : vertices) {
    if (om.is_boundary(om.vertex_handle(v))) continue;
    around.clear();
    for (auto fh : om.vf_range(om.vertex_handle(v))) around.push_back(fh.idx());
    std::sort(around.begin(), around.end()); // the summation order of angleDefectVertices
    for (const Eigen::VectorXd* x : {&x0, &x1}) {
      double sum = 0;
      for (int f : around) {
        const int k = cornerIndex(mesh, f, v);
        sum += cornerAngles({cornerUv(*x, 3 * f), cornerUv(*x, 3 * f + 1), cornerUv(*x, 3 * f + 2)})[k];
      }
      folds += (x == &x1 ? 1 : -1) * isAngleDefect(sum, quarter[v]);
    }
  }
  if (touched) *touched = std::move(faces);
  return {bad, folds};
}

/// Lays out again the disk around the fold cone c (a cone whose triangles are all positive but whose angle sum is off
/// by whole turns, next to a regular vertex `isFold` marks with the opposite error). A branch point cannot be removed
/// by a deformation that keeps the triangles positive, so the interior is re-initialized: in the smallest disk of
/// 2..maxRings vertex rings around c (and its folded neighbours) whose boundary winds around c by the cone angle,
/// the interior is embedded by Tutte's method in the plane of w = z^(2 pi / cone angle) (z around c, the boundary on
/// the unit circle at its angles around c, made monotone), a Moebius map of the disk takes c to w = 0, and the radii
/// are stretched to the boundary's; then the untangler smooths the result with a small epsilon, so that the barrier
/// keeps this unbranched start. Triangles touching another cone stay out of the disk (the transitions around that cone
/// would move c's image). Kept only with fewer bad triangles, or as many and fewer fold vertices. Returns whether kept.
/// Works on the disk only (`index` maps it, and keeps the map's bad triangles for the untangler's region): beyond the
/// disk it copies and compares the unknowns (no Jacobians of the whole map after the first call).
bool unfoldCone(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow, Eigen::VectorXd& x,
                const Eigen::VectorXd& value, const Eigen::VectorXi& quarter, const std::vector<char>& isFold, int c,
                int maxRings, double minDet, DiskIndex& index, const ProgressCallback& progress) {
  const auto& om = mesh.om;
  const double coneAngle = (4 - quarter[c]) * kHalfPi, kappa = 2 * M_PI / coneAngle;
  const Eigen::VectorXd before = x;
  if (!index.badKnown) {
    const RowMatrixXd J = jacobians(P, a, x);
    for (int f = 0; f < P.nf; ++f)
      if (det2(J.row(f)) < minDet) index.bad.push_back(f);
    index.badKnown = true;
  }
  // Triangles that use the unknowns `cols`, ascending.
  auto facesOf = [&](const std::vector<int>& cols) {
    std::vector<int> faces;
    for (int col : cols)
      for (SpMat::InnerIterator it(a.B, col); it; ++it) faces.push_back(int(it.row() / 4));
    std::sort(faces.begin(), faces.end());
    faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
    return faces;
  };
  auto corner = [&](int f, int v) { return cornerUvAt(P, a, before, value, 3 * f + cornerIndex(mesh, f, v)); };
  // The disk's vertices (local index = position), triangles and edges; reset before each radius and on return.
  std::vector<int> dv, candidates, df, de;
  auto clear = [&] {
    for (int v : dv) index.vertex[v] = -1;
    for (int f : candidates) index.face[f] = -1;
    for (int e : de) index.edge[e] = -1;
    dv.clear(), candidates.clear(), df.clear(), de.clear();
  };
  struct Reset {
    std::function<void()> f;
    ~Reset() { f(); }
  } reset{clear};
  auto L = [&](int v) { return index.vertex[v]; };
  auto LF = [&](int f) { return f < 0 ? -1 : index.face[f]; };
  for (int R = 2; R <= maxRings; ++R) {
    clear();
    // Disk: vertices within R rings of c and its folded regular neighbours; triangles with all corners in it.
    std::vector<int> ring, front{c};
    auto addVertex = [&](int v, int r) {
      index.vertex[v] = int(dv.size());
      dv.push_back(v);
      ring.push_back(r);
    };
    addVertex(c, 0);
    for (auto vh : om.vv_range(om.vertex_handle(c)))
      if (isFold[vh.idx()] && quarter[vh.idx()] == 0) addVertex(vh.idx(), 0), front.push_back(vh.idx());
    for (int r = 0; r < R; ++r) {
      std::vector<int> next;
      for (int vi : front)
        for (auto vh : om.vv_range(om.vertex_handle(vi)))
          if (L(vh.idx()) < 0) addVertex(vh.idx(), r + 1), next.push_back(vh.idx());
      front.swap(next);
    }
    for (int v : dv)
      for (auto fh : om.vf_range(om.vertex_handle(v)))
        if (index.face[fh.idx()] == -1) index.face[fh.idx()] = -2, candidates.push_back(fh.idx());
    for (int f : candidates) {
      bool all = true, atC = false, otherCone = false;
      for (int k = 0; k < 3; ++k) {
        const int v = mesh.F(f, k);
        all = all && L(v) >= 0;
        atC = atC || v == c;
        otherCone = otherCone || (v != c && quarter[v] != 0);
      }
      if (all && (atC || !otherCone)) df.push_back(f);
      index.face[f] = -1;
    }
    std::sort(df.begin(), df.end()); // the order of a scan over all triangles
    for (size_t i = 0; i < df.size(); ++i) index.face[df[i]] = int(i);
    const int diskFaces = int(df.size()), nd = int(dv.size());
    // Boundary loop (one, simple) and the Euler characteristic of a disk.
    std::vector<int> nextOf(nd, -1);
    std::vector<HalfedgeHandle> hOf(nd);
    std::vector<char> vSeen(nd, 0);
    bool simple = true;
    int nV = 0, nE = 0, nb = 0;
    for (int f : df) {
      for (auto h : om.fh_range(om.face_handle(f))) {
        const int v = om.from_vertex_handle(h).idx(), e = om.edge_handle(h).idx(), lv = L(v);
        if (!vSeen[lv]) vSeen[lv] = 1, ++nV;
        if (index.edge[e] < 0) index.edge[e] = int(de.size()), de.push_back(e), ++nE;
        auto oh = om.opposite_halfedge_handle(h);
        if (!om.is_boundary(oh) && LF(om.face_handle(oh).idx()) >= 0) continue;
        if (nextOf[lv] >= 0) simple = false;
        nextOf[lv] = om.to_vertex_handle(h).idx();
        hOf[lv] = h;
        ++nb;
      }
    }
    if (!simple || nV - nE + diskFaces != 1 || nextOf[0] >= 0 || !vSeen[0]) continue;
    // Seam: a shortest path from c to the boundary.
    std::vector<int> parent(nd, -2);
    std::deque<int> vq{c};
    parent[0] = -1;
    int b0 = -1;
    while (!vq.empty() && b0 < 0) {
      const int v = vq.front();
      vq.pop_front();
      for (auto vh : om.voh_range(om.vertex_handle(v))) {
        const int u = vh.to().idx(), lu = L(u);
        if (lu < 0 || !vSeen[lu] || parent[lu] != -2 || om.is_boundary(vh) || LF(vh.face().idx()) < 0) continue;
        parent[lu] = v;
        if (nextOf[lu] >= 0) {
          b0 = u;
          break;
        }
        vq.push_back(u);
      }
    }
    if (b0 < 0) continue;
    std::vector<char> seam(de.size(), 0);
    for (int v = b0; parent[L(v)] >= 0; v = parent[L(v)])
      seam[index.edge[om.edge_handle(om.find_halfedge(om.vertex_handle(v), om.vertex_handle(parent[L(v)]))).idx()]] =
          1;
    auto onSeam = [&](HalfedgeHandle h) { return seam[index.edge[om.edge_handle(h).idx()]] != 0; };
    // Unfold the disk cut along the seam from the boundary triangle after b0: chart rotation (uv_f - c_f is the
    // reference vector rotated by alpha_f quarters) and c's image c_f in every triangle's chart (per local triangle).
    const int f0 = om.face_handle(hOf[L(b0)]).idx();
    std::vector<int> alpha(diskFaces, 0), order{f0};
    std::vector<Vec2> cAt(diskFaces);
    std::vector<char> reached(diskFaces, 0);
    {
      // c's image in f0's chart: walk from a triangle at c to f0 across shared edges (no other cone in the disk).
      std::vector<Vec2> img(diskFaces);
      std::vector<char> done(diskFaces, 0);
      int start = -1;
      for (auto fh : om.vf_range(om.vertex_handle(c)))
        if (LF(fh.idx()) >= 0) start = fh.idx();
      img[LF(start)] = corner(start, c);
      done[LF(start)] = 1;
      std::deque<int> fq{start};
      while (!fq.empty() && !done[LF(f0)]) {
        const int f = fq.front();
        fq.pop_front();
        for (auto h : om.fh_range(om.face_handle(f))) {
          auto oh = om.opposite_halfedge_handle(h);
          if (om.is_boundary(oh)) continue;
          const int g = om.face_handle(oh).idx();
          if (LF(g) < 0 || done[LF(g)]) continue;
          const int p0 = om.from_vertex_handle(h).idx(), p1 = om.to_vertex_handle(h).idx();
          const int k = quarterBetween(corner(f, p1) - corner(f, p0), corner(g, p1) - corner(g, p0));
          img[LF(g)] = corner(g, p0) + rotateQuarterTurns(img[LF(f)] - corner(f, p0), k);
          done[LF(g)] = 1;
          fq.push_back(g);
        }
      }
      cAt[LF(f0)] = img[LF(f0)];
    }
    reached[LF(f0)] = 1;
    for (size_t i = 0; i < order.size(); ++i) {
      const int f = order[i];
      for (auto h : om.fh_range(om.face_handle(f))) {
        auto oh = om.opposite_halfedge_handle(h);
        if (om.is_boundary(oh) || onSeam(h)) continue;
        const int g = om.face_handle(oh).idx();
        if (LF(g) < 0 || reached[LF(g)]) continue;
        const int p0 = om.from_vertex_handle(h).idx(), p1 = om.to_vertex_handle(h).idx();
        const int k = quarterBetween(corner(f, p1) - corner(f, p0), corner(g, p1) - corner(g, p0));
        alpha[LF(g)] = mod4(alpha[LF(f)] + k);
        cAt[LF(g)] = corner(g, p0) + rotateQuarterTurns(cAt[LF(f)] - corner(f, p0), k);
        reached[LF(g)] = 1;
        order.push_back(g);
      }
    }
    if (int(order.size()) != diskFaces) continue;
    auto ref = [&](int f, int v) { return rotateQuarterTurns(corner(f, v) - cAt[LF(f)], -alpha[LF(f)]); };
    // Angles of the boundary around c, lifted along the loop from b0; the loop must wind by the cone angle.
    std::vector<double> theta(nd, 0), rho(nd, 0);
    std::vector<int> loop{b0};
    double total = 0;
    {
      const Vec2 z0 = ref(f0, b0);
      theta[L(b0)] = 0;
      rho[L(b0)] = z0.norm();
      for (int v = b0; int(loop.size()) <= nb;) {
        const int f = om.face_handle(hOf[L(v)]).idx(), u = nextOf[L(v)];
        const Vec2 za = ref(f, v), zb = ref(f, u);
        const double step = std::atan2(za.x() * zb.y() - za.y() * zb.x(), za.dot(zb));
        if (u == b0) {
          total = theta[L(v)] + step;
          break;
        }
        theta[L(u)] = theta[L(v)] + step;
        rho[L(u)] = zb.norm();
        loop.push_back(u);
        v = u;
      }
    }
    if (int(loop.size()) != nb || std::abs(total - coneAngle) > 1e-6) continue;
    const double theta0 = std::atan2(ref(f0, b0).y(), ref(f0, b0).x());
    {
      // Monotone angles for the layout (a boundary that turns back is laid out as if it did not).
      std::vector<double> inc(loop.size());
      double sum = 0;
      for (size_t i = 0; i < loop.size(); ++i) {
        const double next = i + 1 < loop.size() ? theta[L(loop[i + 1])] : total;
        inc[i] = std::max(next - theta[L(loop[i])], 0.02);
        sum += inc[i];
      }
      double t = 0;
      for (size_t i = 0; i < loop.size(); ++i) theta[L(loop[i])] = t, t += inc[i] * total / sum;
    }
    std::vector<char> onBoundary(nd, 0);
    for (int v : loop) onBoundary[L(v)] = 1;
    std::vector<int> inner;
    for (int lv = 0; lv < nd; ++lv)
      if (vSeen[lv] && !onBoundary[lv]) inner.push_back(dv[lv]);
    std::sort(inner.begin(), inner.end()); // the order of a scan over all vertices (Gauss-Seidel below)
    // Tutte in the w-plane, boundary on the unit circle; then c to 0 by a Moebius map and the boundary back to its
    // angles by a monotone reparametrization of the angle.
    std::vector<Vec2> w(nd, Vec2::Zero());
    auto W = [&](int v) -> Vec2& { return w[L(v)]; };
    for (int v : loop) W(v) = Vec2(std::cos(kappa * theta[L(v)]), std::sin(kappa * theta[L(v)]));
    for (int it = 0; it < 3000; ++it)
      for (int v : inner) {
        Vec2 s = Vec2::Zero();
        int n = 0;
        for (auto vh : om.vv_range(om.vertex_handle(v))) { // an inner vertex's neighbours are all in the disk
          if (L(vh.idx()) >= 0) s += W(vh.idx());
          ++n;
        }
        W(v) = s / n;
      }
    const std::complex<double> A(W(c).x(), W(c).y());
    std::vector<std::pair<double, double>> angleMap; // Moebius angle -> target angle, both from b0
    for (int lv = 0; lv < nd; ++lv)
      if (vSeen[lv]) {
        const std::complex<double> z(w[lv].x(), w[lv].y()), m = (z - A) / (1.0 - std::conj(A) * z);
        w[lv] = Vec2(m.real(), m.imag());
      }
    const double a0 = std::atan2(W(b0).y(), W(b0).x());
    auto fromB0 = [&](const Vec2& p) {
      double t = std::atan2(p.y(), p.x()) - a0;
      return t - 2 * M_PI * std::floor(t / (2 * M_PI));
    };
    for (int v : loop) angleMap.push_back({fromB0(W(v)), kappa * theta[L(v)]});
    std::sort(angleMap.begin(), angleMap.end());
    angleMap.push_back({2 * M_PI, 2 * M_PI});
    bool increasing = angleMap[0].second == 0;
    for (size_t i = 1; i < angleMap.size(); ++i) increasing = increasing && angleMap[i].second > angleMap[i - 1].second;
    if (!increasing) continue;
    auto remap = [&](double t) {
      auto it = std::lower_bound(angleMap.begin(), angleMap.end(), std::make_pair(t, -HUGE_VAL));
      if (it == angleMap.begin()) return it->second;
      const auto& [t1, s1] = *it;
      const auto& [t0, s0] = *(it - 1);
      return s0 + (s1 - s0) * (t - t0) / std::max(1e-12, t1 - t0);
    };
    for (int v : inner)
      if (v != c) {
        const double r = W(v).norm(), t = remap(fromB0(W(v)));
        W(v) = r * Vec2(std::cos(t), std::sin(t));
      }
    W(c) = Vec2::Zero();
    for (int v : loop) W(v) = Vec2(std::cos(kappa * theta[L(v)]), std::sin(kappa * theta[L(v)]));
    // Boundary radius as a function of the (monotone) angle around c.
    std::vector<std::pair<double, double>> radius;
    for (int v : loop) radius.push_back({theta[L(v)], rho[L(v)]});
    radius.push_back({coneAngle, rho[L(b0)]});
    auto radiusAt = [&](double t) {
      auto it = std::lower_bound(radius.begin(), radius.end(), std::make_pair(t, -HUGE_VAL));
      if (it == radius.begin()) return it->second;
      if (it == radius.end()) return radius.back().second;
      const auto& [t1, r1] = *it;
      const auto& [t0, r0] = *(it - 1);
      return r0 + (r1 - r0) * (t - t0) / std::max(1e-12, t1 - t0);
    };
    // Lift arg w per triangle corner along the unfolding (the seam separates the two lifts of its vertices), then
    // z = |w|^(1 / kappa) * radius, at angle lift / kappa around c, in each triangle's chart.
    std::vector<std::array<double, 3>> lift(diskFaces);
    std::vector<std::array<char, 3>> has(diskFaces, {0, 0, 0});
    has[LF(f0)][cornerIndex(mesh, f0, b0)] = 1;
    lift[LF(f0)][cornerIndex(mesh, f0, b0)] = 0;
    auto argW = [&](int v) { return std::atan2(W(v).y(), W(v).x()); };
    bool lifted = true;
    for (int f : order) {
      const int lf = LF(f);
      for (auto h : om.fh_range(om.face_handle(f))) {
        auto oh = om.opposite_halfedge_handle(h);
        if (om.is_boundary(oh) || onSeam(h)) continue;
        const int g = om.face_handle(oh).idx(), lg = LF(g);
        if (lg < 0) continue;
        for (int k = 0; k < 3; ++k)
          for (int j = 0; j < 3; ++j)
            if (!has[lf][k] && mesh.F(g, j) == mesh.F(f, k) && has[lg][j]) lift[lf][k] = lift[lg][j], has[lf][k] = 1;
      }
      for (int rep = 0; rep < 2; ++rep)
        for (int k = 0; k < 3; ++k) {
          const int v = mesh.F(f, k);
          if (has[lf][k] || v == c) continue;
          for (int j = 0; j < 3; ++j) {
            const int u = mesh.F(f, j);
            if (j == k || u == c || !has[lf][j]) continue;
            lift[lf][k] = lift[lf][j] + std::remainder(argW(v) - argW(u), 2 * M_PI);
            has[lf][k] = 1;
            break;
          }
        }
      for (int k = 0; k < 3; ++k) lifted = lifted && (has[lf][k] || mesh.F(f, k) == c);
    }
    if (!lifted) continue;
    std::vector<int> written; // the unknowns set below
    for (int f : order)
      for (int k = 0; k < 3; ++k) {
        const int v = mesh.F(f, k);
        if (v == c || onBoundary[L(v)]) continue;
        const double t = lift[LF(f)][k] / kappa;
        const double r = std::pow(W(v).norm(), 1 / kappa) * radiusAt(std::clamp(t, 0.0, coneAngle));
        const Vec2 p =
            cAt[LF(f)] + rotateQuarterTurns(r * Vec2(std::cos(t + theta0), std::sin(t + theta0)), alpha[LF(f)]);
        const int wedge = P.cornerWedge[3 * f + k];
        for (int d = 0; d < 2; ++d) {
          const auto& expr = P.wedgeExpr[2 * wedge + d];
          if (expr.size() == 1 && expr[0].second == 1.0 && a.column[expr[0].first] >= 0) {
            x[a.column[expr[0].first]] = p[d];
            written.push_back(a.column[expr[0].first]);
          }
        }
      }
    // Fold vertices of the disk (angle sums over the triangles around its vertices only, in ascending order).
    std::vector<int> around;
    for (int lv = 0; lv < nd; ++lv)
      if (vSeen[lv])
        for (auto fh : om.vf_range(om.vertex_handle(dv[lv]))) around.push_back(fh.idx());
    std::sort(around.begin(), around.end());
    around.erase(std::unique(around.begin(), around.end()), around.end());
    auto diskFolds = [&](const Eigen::VectorXd& xs) {
      std::vector<double> sum(nd, 0.0);
      for (int f : around) {
        const std::array<double, 3> angle = cornerAngles(
            {cornerUvAt(P, a, xs, value, 3 * f), cornerUvAt(P, a, xs, value, 3 * f + 1),
             cornerUvAt(P, a, xs, value, 3 * f + 2)});
        for (int k = 0; k < 3; ++k) {
          const int lv = L(mesh.F(f, k));
          if (lv >= 0 && vSeen[lv]) sum[lv] += angle[k];
        }
      }
      int n = 0;
      for (int lv = 0; lv < nd; ++lv)
        n += vSeen[lv] && !om.is_boundary(om.vertex_handle(dv[lv])) && isAngleDefect(sum[lv], quarter[dv[lv]]);
      return n;
    };
    // The bad triangles now: the known ones (the map is `before` outside the written unknowns' triangles) and those.
    std::vector<int> mayBeBad = facesOf(written);
    mayBeBad.insert(mayBeBad.end(), index.bad.begin(), index.bad.end());
    std::sort(mayBeBad.begin(), mayBeBad.end());
    mayBeBad.erase(std::unique(mayBeBad.begin(), mayBeBad.end()), mayBeBad.end());
    untangle(mesh, P, a, Brow, x, minDet, 0, 60, progress, inner, 0.01, diskFolds, &mayBeBad);
    std::vector<int> touched; // the triangles the unfolding changed
    if (localBadChange(mesh, P, a, Brow, value, quarter, before, x, minDet, &touched) < std::make_pair(0, 0)) {
      std::vector<int> bad;
      std::set_difference(index.bad.begin(), index.bad.end(), touched.begin(), touched.end(), std::back_inserter(bad));
      for (int f : touched)
        if (det2(faceJacobian(P, a, Brow, x, f).transpose()) < minDet) bad.push_back(f);
      std::sort(bad.begin(), bad.end());
      index.bad = std::move(bad);
      return true;
    }
    x = before;
    break; // the smallest disk that winds by the cone angle decides
  }
  return false;
}

} // namespace

// ---------------------------------------------------------------------------------------------------------------

std::vector<int> flippedTriangles(const Mesh& mesh, const RowMatrixXd& uv) {
  TMESH_REQUIRE(uv.rows() == 3 * mesh.numFaces() && uv.cols() == 2,
                "uv must be #F*3 by 2 (" << 3 * mesh.numFaces() << " by 2), got " << uv.rows() << " by " << uv.cols());
  std::vector<int> out;
  for (int f = 0; f < mesh.numFaces(); ++f)
    if (!(signedUvArea(uv, f) > 0)) out.push_back(f);
  return out;
}

int countFlippedTriangles(const Mesh& mesh, const RowMatrixXd& uv) { return int(flippedTriangles(mesh, uv).size()); }

std::vector<int> angleDefectVertices(const Mesh& mesh, const RowMatrixXd& uv, const Eigen::VectorXi& quarterIndex) {
  const int nv = mesh.numVertices(), nf = mesh.numFaces();
  TMESH_REQUIRE(uv.rows() == 3 * nf && uv.cols() == 2,
                "uv must be #F*3 by 2 (" << 3 * nf << " by 2), got " << uv.rows() << " by " << uv.cols());
  TMESH_REQUIRE(quarterIndex.size() == nv, "quarterIndex must have one entry per vertex (" << nv << "), got "
                                                                                           << quarterIndex.size());
  std::vector<double> sum(nv, 0.0);
  for (int f = 0; f < nf; ++f)
    addCornerAngles(mesh, f, {uv.row(3 * f).transpose(), uv.row(3 * f + 1).transpose(), uv.row(3 * f + 2).transpose()},
                    sum);
  std::vector<int> out;
  for (int v = 0; v < nv; ++v)
    if (!mesh.om.is_boundary(mesh.om.vertex_handle(v)) && isAngleDefect(sum[v], quarterIndex[v])) out.push_back(v);
  return out;
}

double seamResidual(const Mesh& mesh, const Parametrization& param) {
  const auto& om = mesh.om;
  const auto& uv = param.uv;
  TMESH_REQUIRE(uv.rows() == 3 * mesh.numFaces() && uv.cols() == 2, "uv must be #F*3 by 2");
  TMESH_REQUIRE(int(param.edgeRotation.size()) == mesh.numEdges() && param.edgeTranslation.rows() == mesh.numEdges(),
                "edgeRotation / edgeTranslation must have one entry per edge");
  if (uv.rows() == 0) return 0;
  double extent = (uv.colwise().maxCoeff() - uv.colwise().minCoeff()).maxCoeff();
  double worst = 0;
  for (int e = 0; e < mesh.numEdges(); ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) continue;
    auto h0 = om.halfedge_handle(eh, 0);
    int A = om.face_handle(h0).idx(), B = om.face_handle(om.halfedge_handle(eh, 1)).idx();
    Vec2 t = param.edgeTranslation.row(e).transpose();
    for (int p : {om.from_vertex_handle(h0).idx(), om.to_vertex_handle(h0).idx()}) {
      Vec2 a = uv.row(3 * A + cornerIndex(mesh, A, p)).transpose();
      Vec2 b = uv.row(3 * B + cornerIndex(mesh, B, p)).transpose();
      worst = std::max(worst, (b - rotateQuarterTurns(a, param.edgeRotation[e]) - t).norm());
    }
  }
  return worst / std::max(extent, 1e-300);
}

namespace {

Parametrization computeParametrizationOnce(const Mesh& mesh, const Features& features, const CrossField& field,
                                           const ParametrizationOptions& options, const ProgressCallback& progress,
                                           double onto, const std::vector<std::array<int, 2>>& moves,
                                           const std::vector<ParamConstraint>& extra = {},
                                           const std::vector<char>& initialRelease = {},
                                           const std::vector<int>& givenOrder = {},
                                           double givenOrderFactorEntries = 0) {
  const auto t0 = Clock::now();
  const auto& om = mesh.om;
  const int nv = mesh.numVertices(), nf = mesh.numFaces(), ne = mesh.numEdges();
  TMESH_REQUIRE(options.unitInEdgeLengths > 0 && std::isfinite(options.unitInEdgeLengths),
                "unitInEdgeLengths must be positive, got " << options.unitInEdgeLengths);
  TMESH_REQUIRE(options.maxStiffeningIterations >= 0,
                "maxStiffeningIterations must be >= 0, got " << options.maxStiffeningIterations);
  TMESH_REQUIRE(options.stiffeningPatience >= 1, "stiffeningPatience must be >= 1, got " << options.stiffeningPatience);
  TMESH_REQUIRE(options.plateauRepairPatience >= 1,
                "plateauRepairPatience must be >= 1, got " << options.plateauRepairPatience);
  TMESH_REQUIRE(options.stiffeningMinGain >= 0 && options.stiffeningMinGain < 1,
                "stiffeningMinGain must be in [0, 1), got " << options.stiffeningMinGain);
  TMESH_REQUIRE(options.plateauRepairMaxBad >= 0 && options.plateauRepairMinUnknowns >= 0,
                "plateauRepairMaxBad and plateauRepairMinUnknowns must be >= 0, got "
                    << options.plateauRepairMaxBad << " and " << options.plateauRepairMinUnknowns);
  TMESH_REQUIRE(options.stiffeningRate >= 0, "stiffeningRate must be >= 0, got " << options.stiffeningRate);
  TMESH_REQUIRE(options.minAreaRatio > 0 && options.minAreaRatio < 1,
                "minAreaRatio must be in (0, 1), got " << options.minAreaRatio);
  TMESH_REQUIRE(options.repairRings >= 1, "repairRings must be >= 1, got " << options.repairRings);
  TMESH_REQUIRE(options.maxRepairIterations >= 1, "maxRepairIterations must be >= 1");
  TMESH_REQUIRE(options.maxFoldMovePasses >= 0 && options.maxFoldMovePasses <= 5,
                "maxFoldMovePasses must be in [0, 5], got " << options.maxFoldMovePasses);
  TMESH_REQUIRE(options.maxReleasePasses >= 0 && options.maxReleasePasses <= 5,
                "maxReleasePasses must be in [0, 5], got " << options.maxReleasePasses);
  TMESH_REQUIRE(options.releaseRings >= 0, "releaseRings must be >= 0, got " << options.releaseRings);
  TMESH_REQUIRE(options.unfoldRings >= 0 && options.unfoldRings <= 12,
                "unfoldRings must be in [0, 12], got " << options.unfoldRings);
  TMESH_REQUIRE(field.faceDir.rows() == nf && field.faceDir.cols() == 3,
                "CrossField::faceDir must be #F by 3 (" << nf << " by 3), got " << field.faceDir.rows() << " by "
                                                        << field.faceDir.cols());
  TMESH_REQUIRE(features.isFeatureEdge.empty() || int(features.isFeatureEdge.size()) == ne,
                "Features::isFeatureEdge must have one entry per edge (" << ne << "), got "
                                                                         << features.isFeatureEdge.size());
  TMESH_REQUIRE(nf > 0, "the mesh has no triangles");
  reportProgress(progress, kStage, 0.0);

  Parametrization out;
  out.scale = 1.0 / (options.unitInEdgeLengths * mesh.stats.meanEdgeLength);
  TMESH_REQUIRE(std::isfinite(out.scale) && out.scale > 0, "mean edge length must be positive");

  // 1-2. Cut graph and combing.
  CutGraph cg =
      buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, options.mergeCloseSingularities, onto, moves);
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
  std::vector<int> cornerWedge(3 * size_t(nf), -1), rootWedge(3 * size_t(nf), -1), wedgeVertex;
  for (int c = 0; c < 3 * nf; ++c) {
    int r = uf.find(c);
    if (rootWedge[r] < 0) {
      rootWedge[r] = int(wedgeVertex.size());
      wedgeVertex.push_back(mesh.F(c / 3, c % 3));
    }
    cornerWedge[c] = rootWedge[r];
  }
  const int nw = int(wedgeVertex.size());
  {
    int eulerCut = nw - (ne + out.cutEdges) + nf;
    TMESH_CHECK(eulerCut == 1, "the cut mesh is not a disk (Euler characteristic " << eulerCut << ")");
  }
  auto wedgeOf = [&](int f, int vi) { return cornerWedge[3 * f + cornerIndex(mesh, f, vi)]; };

  // Variables: 2 per wedge, then 2 per cut edge (translation).
  std::vector<int> cutIndex(ne, -1), cutEdgeList;
  for (int e = 0; e < ne; ++e)
    if (cg.isCut[e]) {
      cutIndex[e] = int(cutEdgeList.size());
      cutEdgeList.push_back(e);
    }
  const int nVar = 2 * nw + 2 * int(cutEdgeList.size());
  auto wedgeVar = [&](int w, int c) { return 2 * w + c; };
  auto transVar = [&](int e, int c) { return 2 * nw + 2 * cutIndex[e] + c; };
  std::vector<int> priority(nVar, 1);
  std::vector<char> isInteger(nVar, 1);
  for (int w = 0; w < nw; ++w) {
    bool sing = cg.isSingular[wedgeVertex[w]];
    for (int c = 0; c < 2; ++c) {
      priority[wedgeVar(w, c)] = sing ? 2 : 0;
      isInteger[wedgeVar(w, c)] = sing;
    }
  }
  // Pass 0 solves once with every aligned feature edge on an iso-line; if that folds a feature curve back onto itself
  // (a sector between two constrained edges at a vertex closes to angle 0, e.g. an acute feature corner that the
  // field does not resolve with a singularity), pass 1 releases one edge of each folded sector.
  std::vector<char> dropIso(ne, 0);
  if (int(initialRelease.size()) == ne) dropIso = initialRelease; // released by an earlier solve
  // Release passes (maxReleasePasses): the best result so far, and its number of bad triangles.
  Parametrization bestOut;
  int bestOutBad = INT_MAX, releasePass = 0, released = 0;
  int continuousBad = 0, roundedBad = -1; // of the first pass / first rounded solve, for the attempt log
  for (int pass = 0;; ++pass) {
  out.warnings.clear();
  out.unalignedFeatureEdges = 0;
  out.stiffeningIterations = 0;
  out.repairIterations = 0;
  out.repairSeconds = 0;
  out.repairedAtPlateau = false;
  out.integerResidual = out.featureResidual = 0;
  out.iterationSeconds.clear();
  out.iterationBadTriangles.clear();
  Eliminator elim(priority);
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
  // Feature and boundary edges on iso-lines.
  struct IsoConstraint {
    int face, p, q, comp, edge;
    double deviation;
  };
  std::vector<IsoConstraint> iso;
  if (!features.isFeatureEdge.empty())
    for (int e = 0; e < ne; ++e) {
      if (!features.isFeatureEdge[e]) continue;
      auto eh = om.edge_handle(e);
      auto h = om.halfedge_handle(eh, 0);
      if (om.is_boundary(h)) h = om.halfedge_handle(eh, 1);
      int f = om.face_handle(h).idx();
      int p = om.from_vertex_handle(h).idx(), q = om.to_vertex_handle(h).idx();
      Vec3 d = pos(mesh, q) - pos(mesh, p);
      int comp = std::abs(d.dot(cg.u[f])) >= std::abs(d.dot(cg.v[f])) ? 1 : 0; // along u: v is constant
      // Deviation of the edge from the field axis it follows, on both sides.
      double deviation = 0;
      for (int s = 0; s < 2; ++s) {
        auto hs = om.halfedge_handle(eh, s);
        if (om.is_boundary(hs)) continue;
        int g = om.face_handle(hs).idx();
        double a = std::atan2(std::abs(d.dot(cg.v[g])), std::abs(d.dot(cg.u[g])));
        deviation = std::max(deviation, std::min(a, kHalfPi - a));
      }
      if (deviation > options.maxFeatureDeviationDegrees * M_PI / 180) {
        ++out.unalignedFeatureEdges;
        continue;
      }
      if (dropIso[e]) continue;
      iso.push_back({f, p, q, comp, e, deviation});
      elim.addRow({{wedgeVar(wedgeOf(f, p), comp), 1.0}, {wedgeVar(wedgeOf(f, q), comp), -1.0}});
    }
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

  // Free variables.
  std::vector<int> freeIndex(nVar, -1), freeVar;
  for (int j = 0; j < nVar; ++j)
    if (!elim.eliminated(j)) {
      freeIndex[j] = int(freeVar.size());
      freeVar.push_back(j);
    }
  const int nFree = int(freeVar.size());
  auto toFree = [&](const SparseVec& expr) {
    SparseVec r;
    r.reserve(expr.size());
    for (auto [j, c] : expr) r.emplace_back(freeIndex[j], c);
    return r;
  };
  Problem P;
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
  std::vector<char> roundable(nFree, 0);
  for (int i = 0; i < nFree; ++i) roundable[i] = isInteger[freeVar[i]];
  for (const auto& c : iso)
    for (auto [j, coef] : elim.expression(wedgeVar(wedgeOf(c.face, c.p), c.comp))) roundable[freeIndex[j]] = 1;
  for (int i = 0; i < nFree; ++i)
    if (freeVar[i] >= 2 * nw) ++out.freeTranslations;
  out.freeTranslations /= 2;

  // Null space of the energy: global translations. Component of free variable i for translations (1,0), (0,1).
  auto nullComponent = [&](int i) -> Vec2 {
    int j = freeVar[i];
    if (j < 2 * nw) return j % 2 == 0 ? Vec2(1, 0) : Vec2(0, 1);
    int e = cutEdgeList[(j - 2 * nw) / 2], c = (j - 2 * nw) % 2;
    Vec2 a = Vec2(1, 0) - rotateQuarterTurns(Vec2(1, 0), cg.rotation[e]);
    Vec2 b = Vec2(0, 1) - rotateQuarterTurns(Vec2(0, 1), cg.rotation[e]);
    return Vec2(a[c], b[c]);
  };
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
  const int gaugeU = freeIndex[wedgeVar(gauge, 0)], gaugeV = freeIndex[wedgeVar(gauge, 1)];

  // 4a. Continuous solve (gauge vertex at the origin).
  std::vector<double> weight(nf, 1.0);
  Eigen::VectorXd value = Eigen::VectorXd::Zero(nFree);
  std::vector<char> fixed(nFree, 0);
  fixed[gaugeU] = fixed[gaugeV] = 1;
  std::vector<int> continuousOrder; // the continuous system's order (postordered), reused for the rounded one
  {
    auto ts = Clock::now();
    Assembly a = assemble(P, fixed, value);
    std::vector<int> freeOrder; // the given order of the variables, in this problem's free variables
    for (int j : givenOrder)
      if (j < nVar && freeIndex[j] >= 0) freeOrder.push_back(freeIndex[j]);
    if (givenOrder.empty() && iso.empty() && mesh.eliminationOrder.size() == size_t(nv) &&
        nFree >= detail::kSupernodalFromUnknowns) {
      // The mesh's vertex order (Mesh::eliminationOrder): at each vertex, u and v of its wedges and the translations
      // of the cut edges leaving it; WeightedSolver moves the dense columns last. Saves a METIS run on the system.
      // Not with feature iso-lines: they merge the u (or v) of whole curves, which METIS orders the u and v graphs
      // around separately (fandisk subdivided twice: the vertex order's factor was 30 % larger, u and v paired 21 %).
      auto byVertex = [&](const std::vector<int>& items, auto vertexOf, std::vector<int>& start) {
        start.assign(nv + 1, 0);
        for (int i : items) ++start[vertexOf(i) + 1];
        for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
        std::vector<int> fill(start.begin(), start.end() - 1), sorted(items.size());
        for (int i : items) sorted[fill[vertexOf(i)]++] = i;
        return sorted;
      };
      std::vector<int> wedges(nw), wedgeStart, cutStart;
      std::iota(wedges.begin(), wedges.end(), 0);
      const std::vector<int> wedgesOf = byVertex(wedges, [&](int w) { return wedgeVertex[w]; }, wedgeStart);
      const std::vector<int> cutsOf = byVertex(
          cutEdgeList, [&](int e) { return om.from_vertex_handle(om.halfedge_handle(om.edge_handle(e), 0)).idx(); },
          cutStart);
      freeOrder.reserve(nFree);
      auto place = [&](int j) {
        if (freeIndex[j] >= 0) freeOrder.push_back(freeIndex[j]);
      };
      for (int v : mesh.eliminationOrder) {
        for (int k = wedgeStart[v]; k < wedgeStart[v + 1]; ++k)
          place(wedgeVar(wedgesOf[k], 0)), place(wedgeVar(wedgesOf[k], 1));
        for (int k = cutStart[v]; k < cutStart[v + 1]; ++k)
          place(transVar(cutsOf[k], 0)), place(transVar(cutsOf[k], 1));
      }
    }
    // Given an order (the alignment's solve, from the first one): kept while its factor is at most kGivenOrderSlack
    // times the size that order had on the first system.
    constexpr double kGivenOrderSlack = 1.25;
    WeightedSolver solver(P, a, freeOrder, kGivenOrderSlack * givenOrderFactorEntries, givenOrder.empty());
    Eigen::VectorXd x = solver.solve(weight);
    continuousOrder = solver.freeOrder();
    out.eliminationFactorEntries = solver.factorEntries();
    out.eliminationOrder.clear();
    for (int i : continuousOrder) out.eliminationOrder.push_back(freeVar[i]);
    value = freeValues(a, x, value);
    out.continuousEnergy = energyOf(P, a, x);
    out.iterationSeconds.push_back(secondsSince(ts));
    if (pass == 0) {
      int fl = 0, dg = 0;
      countBadTriangles(P, a, x, options.minAreaRatio, fl, dg);
      continuousBad = fl + dg;
    }
  }
  reportProgress(progress, kStage, 0.4);
  if (pass == 0 && !iso.empty() && options.releaseFoldedFeatures) {
    out.foldedFeatureEdges = releaseFoldedFeatureEdges(mesh, iso, dropIso, [&](int w) {
      Vec2 r;
      for (int c = 0; c < 2; ++c) {
        r[c] = 0;
        for (auto [k, coef] : elim.expression(wedgeVar(w, c))) r[c] += coef * value[freeIndex[k]];
      }
      return r;
    }, cornerWedge);
    if (out.foldedFeatureEdges > 0) continue;
  }

  // 4b. Modest rounding, all at once; the gauge keeps only the translations the integers leave free.
  std::fill(fixed.begin(), fixed.end(), 0);
  out.roundingConflicts = roundWithoutCollapse(P, roundable, value, fixed);
  Eigen::Matrix2d gram = Eigen::Matrix2d::Zero();
  for (int i = 0; i < nFree; ++i)
    if (roundable[i]) {
      Vec2 n = nullComponent(i);
      gram += n * n.transpose();
    }
  {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(gram);
    Eigen::Vector2d lam = es.eigenvalues();
    double tr = std::max(lam[1], 0.0);
    if (tr < 1e-9) {
      fixed[gaugeU] = fixed[gaugeV] = 1;
    } else if (lam[0] < 1e-9 * tr) {
      Vec2 alpha = es.eigenvectors().col(0);
      fixed[std::abs(alpha[0]) >= std::abs(alpha[1]) ? gaugeU : gaugeV] = 1;
    }
  }
  Assembly a = assemble(P, fixed, value);
  WeightedSolver solver(P, a, continuousOrder);
  Eigen::VectorXd x;
  const double minDet = options.minAreaRatio;
  auto countBad = [&](const Eigen::VectorXd& xs, int& flipped, int& degenerate) {
    return countBadTriangles(P, a, xs, minDet, flipped, degenerate);
  };
  // The local repair (step 1 of the list in docs/parametrization.md) of x: rings grow when the flips cannot be
  // resolved inside them; an unfinished repair can make things worse, then the better map is kept.
  const int repairCap = int(std::max(1.0, nf / 50000.0) * options.maxRepairIterations); // budget per 50k triangles
  auto repair = [&](Eigen::VectorXd& xr, int& flips, int& degen) {
    auto tr = Clock::now();
    const Eigen::VectorXd beforeRepair = xr;
    const int badBefore = flips + degen;
    int iterations = 0;
    for (int attempt = 0, rings = options.repairRings; attempt < 3 && flips + degen > 0; ++attempt, rings *= 2) {
      const int budget = repairCap - iterations;
      if (budget <= 0) break;
      iterations += untangle(mesh, P, a, solver.rowMajorB(), xr, minDet, rings, budget, progress);
      countBad(xr, flips, degen);
    }
    if (flips + degen > badBefore) {
      xr = beforeRepair;
      countBad(xr, flips, degen);
    }
    out.repairIterations += iterations;
    out.repairSeconds += secondsSince(tr);
  };
  int flipped = 0, degenerate = 0, bestBad = INT_MAX, sinceBest = 0, progressBad = INT_MAX, sinceProgress = 0;
  bool repaired = false, triedEarly = false;
  Eigen::VectorXd bestX;
  for (int iter = 0;; ++iter) {
    auto ts = Clock::now();
    x = solver.solve(weight);
    out.iterationSeconds.push_back(secondsSince(ts));
    RowMatrixXd J = countBad(x, flipped, degenerate);
    const int bad = flipped + degenerate;
    out.iterationBadTriangles.push_back(bad);
    if (iter == 0 && roundedBad < 0) roundedBad = bad;
    if (bad < bestBad) {
      bestBad = bad;
      bestX = x;
      sinceBest = 0;
    } else {
      ++sinceBest;
    }
    const int gain = progressBad == INT_MAX ? 1 : std::max(1, int(options.stiffeningMinGain * progressBad));
    if (progressBad == INT_MAX || bad <= progressBad - gain) {
      progressBad = bad;
      sinceProgress = 0;
    } else {
      ++sinceProgress;
    }
    // Stop when clean, at the cap, or when stiffening stopped helping (the repair takes over from the best).
    if (bestBad == 0 || iter >= options.maxStiffeningIterations || sinceBest >= options.stiffeningPatience) {
      x = bestX;
      countBad(x, flipped, degenerate);
      break;
    }
    // The counts fell by less than stiffeningMinGain for plateauRepairPatience iterations: try the repair on the best
    // map so far once; if it ends clean, that is the result, otherwise stiffening goes on as without the trial (the
    // same solves and the same repair).
    if (!triedEarly && options.stiffeningMinGain > 0 && options.localRepair &&
        sinceProgress >= options.plateauRepairPatience && bestBad <= options.plateauRepairMaxBad &&
        a.B.cols() >= options.plateauRepairMinUnknowns) {
      triedEarly = true;
      Eigen::VectorXd trial = bestX;
      int tf = 0, td = 0;
      countBad(trial, tf, td);
      const int startFlips = tf, startDegenerate = td;
      repair(trial, tf, td);
      if (tf + td == 0) {
        out.flipsBeforeRepair = startFlips;
        out.degenerateBeforeRepair = startDegenerate;
        x = std::move(trial);
        flipped = degenerate = 0;
        repaired = out.repairedAtPlateau = true;
        break;
      }
    }
    reportProgress(progress, kStage, 0.4 + 0.5 * (iter + 1) / (options.maxStiffeningIterations + 1));
    // 4c. Stiffening: weights grow with the distortion |J - I|.
    ++out.stiffeningIterations;
    for (int f = 0; f < nf; ++f) {
      double d = det2(J.row(f));
      Eigen::RowVector4d dev = J.row(f) - Eigen::RowVector4d(1, 0, 0, 1);
      double distortion = d < minDet ? 5.0 : std::min(5.0, dev.norm());
      weight[f] += options.stiffeningRate * distortion;
    }
  }
  if (!repaired) {
    out.flipsBeforeRepair = flipped;
    out.degenerateBeforeRepair = degenerate;
    if ((flipped > 0 || degenerate > 0) && options.localRepair) repair(x, flipped, degenerate);
  }
  // 4d. Cones folded into a branch point (see angleDefectVertices): lay their disks out again. On an otherwise clean
  // map; or when every triangle still flipped or degenerate has a corner within unfoldRings of a fold cone (a -1/4
  // cone moved onto a straight feature curve folds to a 90-degree angle sum, and the repair leaves a flip next to it:
  // fandisk subdivided twice, 3 such cones), then kept only if the map is clean afterwards.
  // Elsewhere the release passes below change the constraints first.
  out.unfoldedCones = 0;
  if (options.unfoldRings >= 2) {
    const std::vector<int> folds = angleDefectVertices(mesh, cornerUvOf(P, a, x, value), cg.quarter);
    std::vector<char> isFold(nv, 0);
    for (int v : folds) isFold[v] = 1;
    bool flipsAtFolds = flipped + degenerate == 0;
    if (!flipsAtFolds && !folds.empty()) {
      std::vector<char> near(nv, 0);
      std::vector<int> front;
      for (int c : folds)
        if (cg.quarter[c] != 0) near[c] = 1, front.push_back(c);
      growVertexRings(mesh, near, std::move(front), options.unfoldRings);
      const RowMatrixXd J = jacobians(P, a, x);
      flipsAtFolds = true;
      for (int f = 0; f < nf && flipsAtFolds; ++f)
        if (det2(J.row(f)) < minDet) flipsAtFolds = near[mesh.F(f, 0)] || near[mesh.F(f, 1)] || near[mesh.F(f, 2)];
    }
    if (flipsAtFolds && !folds.empty()) {
      const Eigen::VectorXd before = x;
      const int badBeforeUnfold = flipped + degenerate;
      DiskIndex index(mesh);
      for (int c : folds)
        if (cg.quarter[c] != 0 && unfoldCone(mesh, P, a, solver.rowMajorB(), x, value, cg.quarter, isFold, c,
                                             options.unfoldRings, minDet, index, progress))
          ++out.unfoldedCones;
      if (out.unfoldedCones > 0) countBad(x, flipped, degenerate);
      if (out.unfoldedCones > 0 && badBeforeUnfold > 0 &&
          (flipped + degenerate > 0 || !angleDefectVertices(mesh, cornerUvOf(P, a, x, value), cg.quarter).empty())) {
        x = before; // not clean: keep the repaired map (casting's fallbacks end worse from partly unfolded maps)
        countBad(x, flipped, degenerate);
        out.unfoldedCones = 0;
      }
    }
  }
  out.finalEnergy = energyOf(P, a, x);
  value = freeValues(a, x, value);

  // 5. Output.
  auto evalVar = [&](int j) {
    double s = 0;
    for (auto [k, c] : elim.expression(j)) s += c * value[freeIndex[k]];
    return s;
  };
  std::vector<Vec2> wedgeUv(nw);
  for (int w = 0; w < nw; ++w) wedgeUv[w] = Vec2(evalVar(wedgeVar(w, 0)), evalVar(wedgeVar(w, 1)));
  out.uv.resize(3 * nf, 2);
  for (int c = 0; c < 3 * nf; ++c) out.uv.row(c) = wedgeUv[cornerWedge[c]].transpose();
  out.edgeTranslation = RowMatrixXd::Zero(ne, 2);
  auto fracDist = [](double s) { return std::abs(s - std::round(s)); };
  for (int e : cutEdgeList) {
    for (int c = 0; c < 2; ++c) {
      double t = evalVar(transVar(e, c));
      out.integerResidual = std::max(out.integerResidual, fracDist(t));
      out.edgeTranslation(e, c) = std::round(t); // exact integers; the residual above says how far they were
    }
  }
  for (int w = 0; w < nw; ++w)
    if (cg.isSingular[wedgeVertex[w]])
      out.integerResidual = std::max({out.integerResidual, fracDist(wedgeUv[w].x()), fracDist(wedgeUv[w].y())});
  for (const auto& c : iso) {
    double a0 = wedgeUv[wedgeOf(c.face, c.p)][c.comp], a1 = wedgeUv[wedgeOf(c.face, c.q)][c.comp];
    out.integerResidual = std::max(out.integerResidual, fracDist(a0));
    out.featureResidual = std::max(out.featureResidual, std::abs(a0 - a1));
  }
  out.flippedTriangles = countFlippedTriangles(mesh, out.uv);
  out.degenerateTriangles = degenerate;
  const std::vector<int> defects = angleDefectVertices(mesh, out.uv, out.vertexQuarterIndex);
  out.angleDefectVertices = int(defects.size());
  if (out.integerResidual > 1e-6)
    out.warnings.push_back("integer variables are off the integers by up to " + std::to_string(out.integerResidual));
  if (out.flippedTriangles > 0)
    out.warnings.push_back(std::to_string(out.flippedTriangles) + " triangles remain flipped");
  if (out.degenerateTriangles > 0)
    out.warnings.push_back(std::to_string(out.degenerateTriangles) + " triangles remain nearly degenerate");
  if (out.angleDefectVertices > 0)
    out.warnings.push_back(std::to_string(out.angleDefectVertices) +
                           " vertices have a parametric angle sum other than their cone angle (folds around them)");
  if (out.foldedFeatureEdges > 0)
    out.warnings.push_back(std::to_string(out.foldedFeatureEdges) +
                           " feature edges were released from their iso-lines because the curve folded onto itself");
  out.releasePasses = releasePass;
  out.releasedFeatureEdges = released;
  out.isReleasedFeatureEdge = dropIso;
  if (released > 0)
    out.warnings.push_back(std::to_string(released) +
                           " feature / boundary edges were released from their iso-lines around flipped triangles");
  const int bad = out.flippedTriangles + out.degenerateTriangles + out.angleDefectVertices;
  if (bad < bestOutBad) {
    bestOutBad = bad;
    bestOut = out;
  }
  if (bad > 0 && releasePass < options.maxReleasePasses) {
    // Release the iso-lines of feature edges near the surviving bad triangles and solve again.
    RowMatrixXd J = jacobians(P, a, x);
    std::vector<char> near(nv, 0);
    std::vector<int> frontV;
    for (int f = 0; f < nf; ++f)
      if (det2(J.row(f)) < minDet)
        for (int k = 0; k < 3; ++k)
          if (!near[mesh.F(f, k)]) near[mesh.F(f, k)] = 1, frontV.push_back(mesh.F(f, k));
    for (int vi : defects)
      for (auto vh : om.vv_range(om.vertex_handle(vi)))
        if (!near[vh.idx()]) near[vh.idx()] = 1, frontV.push_back(vh.idx());
    // The constraints that force a fold can sit several rings away (a feature curve bounding the region around a
    // cone), so the neighbourhood doubles with every pass.
    growVertexRings(mesh, near, std::move(frontV), options.releaseRings << releasePass);
    int newly = 0;
    for (const auto& c : iso)
      if ((near[c.p] || near[c.q]) && !dropIso[c.edge]) dropIso[c.edge] = 1, ++newly;
    ++releasePass;
    if (newly > 0) {
      released += newly;
      continue;
    }
  }
  out = std::move(bestOut);
  ParametrizationAttempt attempt;
  attempt.passes = pass + 1;
  attempt.continuousFlips = continuousBad;
  attempt.flipsAfterRounding = std::max(roundedBad, 0);
  attempt.flipsBeforeRepair = out.flipsBeforeRepair;
  attempt.stiffeningIterations = out.stiffeningIterations;
  attempt.iterationBadTriangles = out.iterationBadTriangles;
  attempt.repairedAtPlateau = out.repairedAtPlateau;
  attempt.flippedTriangles = out.flippedTriangles;
  attempt.degenerateTriangles = out.degenerateTriangles;
  attempt.angleDefectVertices = out.angleDefectVertices;
  attempt.seconds = secondsSince(t0);
  out.attempts = {attempt};
  if (!out.singularityMerges.empty())
    out.warnings.push_back(std::to_string(out.singularityMerges.size()) +
                           " pairs of field singularities one or two edges apart were merged or cancelled");
  out.totalSeconds = secondsSince(t0);
  reportProgress(progress, kStage, 1.0);
  return out;
  } // pass
}

} // namespace

Parametrization computeParametrization(const Mesh& mesh, const Features& features, const CrossField& field,
                                       const ParametrizationOptions& options, const ProgressCallback& progress) {
  const auto t0 = Clock::now();
  const auto& om = mesh.om;
  // Order of results: integral first, then fewer flipped / degenerate triangles, then fewer fold vertices.
  auto key = [](const Parametrization& p) {
    return std::make_tuple(p.integerResidual > 1e-6 ? 1 : 0, p.flippedTriangles + p.degenerateTriangles,
                           p.angleDefectVertices);
  };
  const auto clean = std::make_tuple(0, 0, 0);
  std::vector<ParametrizationAttempt> attempts;
  auto solveOnce = [&](const std::string& name, const ParametrizationOptions& o, double ontoDistance,
                       const std::vector<std::array<int, 2>>& moves) {
    Parametrization p = computeParametrizationOnce(mesh, features, field, o, progress, ontoDistance, moves);
    p.attempts.front().name = name;
    p.setup = {ontoDistance, moves, o.mergeCloseSingularities, o.maxReleasePasses};
    attempts.push_back(p.attempts.front());
    return p;
  };
  auto finish = [&](Parametrization& p) {
    p.attempts = attempts;
    p.totalSeconds = secondsSince(t0);
  };
  ParametrizationOptions opt = options;
  TMESH_REQUIRE(opt.coneFeatureDistance >= 0 && std::isfinite(opt.coneFeatureDistance),
                "coneFeatureDistance must be >= 0, got " << opt.coneFeatureDistance);
  const bool haveFeatures = std::any_of(features.isFeatureEdge.begin(), features.isFeatureEdge.end(),
                                        [](char c) { return c != 0; });
  // First: every +-1/4 cone within coneFeatureDistance of a feature curve moved onto it, then within half that
  // distance; each a single solve (no release passes: the point is a clean map with every feature on its iso-line).
  // The first clean result ends here. (Which cones must move is not monotone in the distance: fandisk subdivided
  // once is clean at 0.2 but not at 0.1, twice at 0.1 but not at 0.15 or 0.2.)
  std::optional<Parametrization> moved;
  if (opt.moveConesOntoFeatures && haveFeatures && opt.coneFeatureDistance > 0) {
    ParametrizationOptions single = opt;
    single.maxReleasePasses = 0;
    std::vector<std::array<int, 2>> previousMoves;
    for (double fraction : {1.0, 0.5}) {
      const double onto = fraction * opt.coneFeatureDistance * mesh.stats.diagonal;
      // The same cones moved at the half distance (casting: all 69 paths are shorter) would repeat the same solve.
      if (fraction < 1 && buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, opt.mergeCloseSingularities, onto,
                                        {}).featureMoves == previousMoves)
        break;
      std::ostringstream name;
      name << "moved " << fraction * opt.coneFeatureDistance;
      Parametrization p = solveOnce(name.str(), single, onto, {});
      p.conesMovedOntoFeatures = !p.featureConeMoves.empty();
      if (key(p) == clean) {
        finish(p);
        return p;
      }
      previousMoves = p.featureConeMoves;
      if (!moved || key(p) < key(*moved)) moved = std::move(p);
    }
  }
  // Otherwise the cones stay where the field put them, and the fallbacks below run. The nearest variant of the failed
  // moves comes first: only the cones one edge from a feature curve moved onto it (with release passes). Casting ends
  // here, clean (the plain solve before it took 5 release passes, 35 s of 57, and left 19 fold vertices); where it
  // is not clean (rockerarm) its result waits for tryOnto below instead of being solved again.
  const auto markOnto = [](Parametrization& p) {
    p.conesMovedOntoFeatures = true;
    p.warnings.push_back("cones next to feature curves were moved onto them (a second solve; the first left folds)");
  };
  std::optional<Parametrization> earlyOnto;
  if (moved) {
    earlyOnto = solveOnce("onto", opt, -1.0, {});
    if (key(*earlyOnto) == clean) {
      markOnto(*earlyOnto);
      finish(*earlyOnto);
      return *earlyOnto;
    }
  }
  // An "onto" that moved no cone (none is one edge from a feature curve) was the plain solve: it is not solved again
  // (fandisk subdivided twice: the same four solves twice, ~10 s); tryOnto below then finds it no better, as before.
  Parametrization best = [&] {
    if (!earlyOnto || !earlyOnto->featureConeMoves.empty()) return solveOnce("plain", opt, 0.0, {});
    Parametrization plain = *earlyOnto;
    plain.setup.onto = 0.0;
    return plain;
  }();
  if (best.integerResidual > 1e-6 && opt.mergeCloseSingularities) {
    // KNOWN: on some meshes (a small sample part) the merges leave cone coordinates that no rounded variable fixes
    // (half-integers after the solve); solve without merging then.
    opt.mergeCloseSingularities = false;
    Parametrization plain = solveOnce("unmerged", opt, 0.0, {});
    if (key(plain) < key(best)) {
      best = std::move(plain);
      earlyOnto.reset(); // solved with the merges: tryOnto solves again without them
    } else {
      opt.mergeCloseSingularities = true;
    }
  }
  bool onto = false, triedOnto = false;
  // A second solve with cones one edge from feature curves moved onto them; kept if better.
  auto tryOnto = [&]() {
    triedOnto = true;
    if (!opt.moveConesOntoFeatures || !haveFeatures) return false;
    Parametrization second = earlyOnto ? std::move(*earlyOnto) : solveOnce("onto", opt, -1.0, {});
    earlyOnto.reset();
    if (!(key(second) < key(best))) return false;
    onto = true;
    markOnto(second);
    best = std::move(second);
    return true;
  };
  // Cones folded into a 90-degree vertex next to a 720-degree one: move each onto that neighbour and solve again.
  auto tryFoldMoves = [&]() {
    std::vector<std::array<int, 2>> moves;
    Parametrization current = best; // the moves accumulate from the latest result, the best one is kept
    // Cone indices and matchings the cut graph makes of a list of moves: moves it does not apply (across a feature
    // edge, or undone by a merge) leave them as they were and would repeat the last solve (casting subdivided once:
    // two such solves of 80-100 s each).
    const double ontoDistance = onto ? -1.0 : 0.0;
    const auto cones = [&](const std::vector<std::array<int, 2>>& m) {
      CutGraph g = buildCutGraph(mesh, field.faceDir, features.isFeatureEdge, opt.mergeCloseSingularities,
                                 ontoDistance, m);
      return std::make_pair(std::move(g.quarter), std::move(g.matching));
    };
    std::optional<decltype(cones(moves))> solvedCones; // of current's moves, built when first needed
    for (int pass = 0; pass < opt.maxFoldMovePasses && current.angleDefectVertices > 0; ++pass) {
      const std::vector<int> folds = angleDefectVertices(mesh, current.uv, current.vertexQuarterIndex);
      std::vector<char> isFold(mesh.numVertices(), 0);
      for (int v : folds) isFold[v] = 1;
      const size_t before = moves.size();
      for (int c : folds) {
        if (current.vertexQuarterIndex[c] == 0) continue;
        for (auto n : om.vv_range(om.vertex_handle(c)))
          if (isFold[n.idx()] && current.vertexQuarterIndex[n.idx()] == 0) {
            moves.push_back({c, n.idx()});
            break;
          }
      }
      if (moves.size() == before) break;
      if (!solvedCones) solvedCones = cones(current.setup.moves);
      auto next = cones(moves);
      if (next == *solvedCones) break;
      solvedCones = std::move(next);
      current = solveOnce("fold moves " + std::to_string(moves.size()), opt, ontoDistance, moves);
      current.conesMovedOntoFeatures = onto;
      current.foldMoves = int(moves.size());
      if (key(current) < key(best)) {
        best = current;
        best.warnings.push_back(std::to_string(moves.size()) +
                                " folded cones were moved onto their 720-degree neighbour and solved again");
      }
      if (key(current) > key(best)) break; // worse than the best: stop
    }
  };
  // Flips: cones next to features first. Fold vertices alone: the cheaper targeted moves first.
  if (std::get<1>(key(best)) > 0) tryOnto();
  if (key(best) != clean) tryFoldMoves();
  if (key(best) != clean && !triedOnto && tryOnto()) tryFoldMoves();
  if (moved && key(*moved) < key(best)) best = std::move(*moved);
  finish(best);
  return best;
}

Parametrization solveWithConstraints(const Mesh& mesh, const Features& features, const CrossField& field,
                                     const ParametrizationOptions& options, const Parametrization& previous,
                                     const std::vector<ParamConstraint>& constraints,
                                     const ProgressCallback& progress) {
  const auto t0 = Clock::now();
  ParametrizationOptions o = options;
  o.mergeCloseSingularities = previous.setup.mergeCloseSingularities;
  // The feature edges the earlier solve released stay released; no further release passes.
  o.maxReleasePasses = 0; // (one more pass did not clean casting's constrained solves, at twice the time)
  Parametrization p = computeParametrizationOnce(mesh, features, field, o, progress, previous.setup.onto,
                                                 previous.setup.moves, constraints, previous.isReleasedFeatureEdge,
                                                 previous.eliminationOrder, previous.eliminationFactorEntries);
  p.releasedFeatureEdges = previous.releasedFeatureEdges;
  p.releasePasses = previous.releasePasses;
  TMESH_CHECK(p.isCutEdge == previous.isCutEdge && p.edgeRotation == previous.edgeRotation &&
                  p.faceCombing == previous.faceCombing,
              "the constrained parametrization did not rebuild the earlier cut graph");
  p.setup = previous.setup;
  p.attempts.front().name = "constrained";
  p.conesMovedOntoFeatures = previous.conesMovedOntoFeatures;
  p.foldMoves = previous.foldMoves;
  p.totalSeconds = secondsSince(t0);
  return p;
}

} // namespace tmesh
