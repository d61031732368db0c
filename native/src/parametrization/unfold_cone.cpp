// unfoldCone (step 4d of the outline in solve_attempt.cpp): for a fold cone, the smallest disk around it whose
// boundary winds by the cone angle is cut along a seam, unfolded into one chart, embedded by Tutte's method in the
// plane of w = z^(2 pi / cone angle), mapped back and smoothed by the untangler; kept only if it removes bad elements.
#include "parametrization/unfold_cone.h"

#include "parametrization/untangle.h"

#include <algorithm>
#include <cmath>
#include <complex>
#include <deque>
#include <functional>
#include <iterator>

namespace tmesh::param {
namespace {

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

// Triangles that use the unknowns `cols`, ascending.
std::vector<int> facesOf(const Assembly& a, const std::vector<int>& cols) {
  std::vector<int> faces;
  for (int col : cols)

    for (SpMat::InnerIterator it(a.B, col); it; ++it) faces.push_back(int(it.row() / 4));
  std::sort(faces.begin(), faces.end());
  faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
  return faces;
}

/// The state of one unfoldCone call: its inputs, the disk of the current radius and each step's results. Every step
/// reads the disk of the steps before it; a step that returns false rejects the radius.
struct ConeUnfolding {
  const Mesh& mesh;
  const Problem& P;
  const Assembly& a;
  const RowSpMat& Brow;
  Eigen::VectorXd& x;
  const Eigen::VectorXd& value;
  const Eigen::VectorXi& quarter;
  const std::vector<char>& isFold;
  const int c;
  DiskIndex& index;
  const double coneAngle, kappa;
  const Eigen::VectorXd before;
  // The disk's vertices (local index = position), triangles and edges; reset before each radius and on return.
  std::vector<int> dv, candidates, df, de;
  int diskFaces = 0, nd = 0;
  // Boundary loop: per local vertex its successor on the loop and the boundary halfedge leaving it.
  std::vector<int> nextOf;
  std::vector<HalfedgeHandle> hOf;
  std::vector<char> vSeen;
  int nb = 0;
  // Seam from c to the boundary vertex b0, per local edge.
  int b0 = -1;
  std::vector<char> seam;
  // Unfolding from f0: chart rotation, c's image per local triangle, and the triangles in the order reached.
  int f0 = -1;
  std::vector<int> alpha, order;
  std::vector<Vec2> cAt;
  // The boundary around c: angles and radii per local vertex, the loop from b0 and its total angle.
  std::vector<double> theta, rho;
  std::vector<int> loop;
  double total = 0, theta0 = 0;
  std::vector<char> onBoundary;
  std::vector<int> inner;
  std::vector<Vec2> w; // the layout in the w-plane, per local vertex
  std::vector<std::pair<double, double>> radius;
  std::vector<std::array<double, 3>> lift;
  std::vector<int> written, around;

  ConeUnfolding(const Mesh& mesh_, const Problem& P_, const Assembly& a_, const RowSpMat& Brow_, Eigen::VectorXd& x_,
                const Eigen::VectorXd& value_, const Eigen::VectorXi& quarter_, const std::vector<char>& isFold_,
                int c_, DiskIndex& index_)
      : mesh(mesh_), P(P_), a(a_), Brow(Brow_), x(x_), value(value_), quarter(quarter_), isFold(isFold_), c(c_),
        index(index_), coneAngle((4 - quarter_[c_]) * kHalfPi), kappa(2 * M_PI / coneAngle), before(x_) {}

  int L(int v) const { return index.vertex[v]; }
  int LF(int f) const { return f < 0 ? -1 : index.face[f]; }
  Vec2 corner(int f, int v) const { return cornerUvAt(P, a, before, value, 3 * f + cornerIndex(mesh, f, v)); }
  bool onSeam(HalfedgeHandle h) const { return seam[index.edge[mesh.om.edge_handle(h).idx()]] != 0; }
  Vec2 ref(int f, int v) const { return rotateQuarterTurns(corner(f, v) - cAt[LF(f)], -alpha[LF(f)]); }
  Vec2& W(int v) { return w[L(v)]; }
  double argW(int v) { return std::atan2(W(v).y(), W(v).x()); }

  void clear();
  void collectDisk(int R);
  bool traceBoundary();
  bool findSeam();
  Vec2 coneImageInFirstChart() const;
  bool unfoldCharts();
  bool windBoundary();
  void tutteEmbedding();
  bool moebiusAndRemap();
  void boundaryRadius();
  double radiusAt(double t) const;
  bool liftCorners();
  void writeUnknowns();
  void collectAround();
  int diskFolds(const Eigen::VectorXd& xs) const;
  bool untangleAndKeep(double minDet, const ProgressCallback& progress);
};

void ConeUnfolding::clear() {
  for (int v : dv) index.vertex[v] = -1;
  for (int f : candidates) index.face[f] = -1;
  for (int e : de) index.edge[e] = -1;
  dv.clear(), candidates.clear(), df.clear(), de.clear();
}

void ConeUnfolding::collectDisk(int R) {
  const auto& om = mesh.om;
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
  diskFaces = int(df.size()), nd = int(dv.size());
}

bool ConeUnfolding::traceBoundary() {
  const auto& om = mesh.om;
  // Boundary loop (one, simple) and the Euler characteristic of a disk.
  nextOf.assign(nd, -1);
  hOf.assign(nd, HalfedgeHandle());
  vSeen.assign(nd, 0);
  bool simple = true;
  int nV = 0, nE = 0;
  nb = 0;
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
  return !(!simple || nV - nE + diskFaces != 1 || nextOf[0] >= 0 || !vSeen[0]);
}

bool ConeUnfolding::findSeam() {
  const auto& om = mesh.om;
  // Seam: a shortest path from c to the boundary.
  std::vector<int> parent(nd, -2);
  std::deque<int> vq{c};
  parent[0] = -1;
  b0 = -1;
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
  if (b0 < 0) return false;
  seam.assign(de.size(), 0);
  for (int v = b0; parent[L(v)] >= 0; v = parent[L(v)])
    seam[index.edge[om.edge_handle(om.find_halfedge(om.vertex_handle(v), om.vertex_handle(parent[L(v)]))).idx()]] =
        1;
  return true;
}

Vec2 ConeUnfolding::coneImageInFirstChart() const {
  const auto& om = mesh.om;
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
  return img[LF(f0)];
}

bool ConeUnfolding::unfoldCharts() {
  const auto& om = mesh.om;
  // Unfold the disk cut along the seam from the boundary triangle after b0: chart rotation (uv_f - c_f is the
  // reference vector rotated by alpha_f quarters) and c's image c_f in every triangle's chart (per local triangle).
  f0 = om.face_handle(hOf[L(b0)]).idx();
  alpha.assign(diskFaces, 0);
  order.assign(1, f0);
  cAt = std::vector<Vec2>(diskFaces);
  std::vector<char> reached(diskFaces, 0);
  cAt[LF(f0)] = coneImageInFirstChart();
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
  return int(order.size()) == diskFaces;
}

bool ConeUnfolding::windBoundary() {
  const auto& om = mesh.om;
  // Angles of the boundary around c, lifted along the loop from b0; the loop must wind by the cone angle.
  theta.assign(nd, 0.0);
  rho.assign(nd, 0.0);
  loop.assign(1, b0);
  total = 0;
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
  if (int(loop.size()) != nb || std::abs(total - coneAngle) > 1e-6) return false;
  theta0 = std::atan2(ref(f0, b0).y(), ref(f0, b0).x());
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
  return true;
}

void ConeUnfolding::tutteEmbedding() {
  const auto& om = mesh.om;
  onBoundary.assign(nd, 0);
  for (int v : loop) onBoundary[L(v)] = 1;
  inner.clear();
  for (int lv = 0; lv < nd; ++lv)
    if (vSeen[lv] && !onBoundary[lv]) inner.push_back(dv[lv]);
  std::sort(inner.begin(), inner.end()); // the order of a scan over all vertices (Gauss-Seidel below)
  // Tutte in the w-plane, boundary on the unit circle; then c to 0 by a Moebius map and the boundary back to its
  // angles by a monotone reparametrization of the angle.
  w.assign(nd, Vec2::Zero());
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
}

bool ConeUnfolding::moebiusAndRemap() {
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
  if (!increasing) return false;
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
  return true;
}

void ConeUnfolding::boundaryRadius() {
  // Boundary radius as a function of the (monotone) angle around c.
  radius.clear();
  for (int v : loop) radius.push_back({theta[L(v)], rho[L(v)]});
  radius.push_back({coneAngle, rho[L(b0)]});
}

double ConeUnfolding::radiusAt(double t) const {
  auto it = std::lower_bound(radius.begin(), radius.end(), std::make_pair(t, -HUGE_VAL));
  if (it == radius.begin()) return it->second;
  if (it == radius.end()) return radius.back().second;
  const auto& [t1, r1] = *it;
  const auto& [t0, r0] = *(it - 1);
  return r0 + (r1 - r0) * (t - t0) / std::max(1e-12, t1 - t0);
}

bool ConeUnfolding::liftCorners() {
  const auto& om = mesh.om;
  // Lift arg w per triangle corner along the unfolding (the seam separates the two lifts of its vertices), then
  // z = |w|^(1 / kappa) * radius, at angle lift / kappa around c, in each triangle's chart.
  lift = std::vector<std::array<double, 3>>(diskFaces);
  std::vector<std::array<char, 3>> has(diskFaces, {0, 0, 0});
  has[LF(f0)][cornerIndex(mesh, f0, b0)] = 1;
  lift[LF(f0)][cornerIndex(mesh, f0, b0)] = 0;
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
  return lifted;
}

void ConeUnfolding::writeUnknowns() {
  written.clear(); // the unknowns set below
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
}

void ConeUnfolding::collectAround() {
  const auto& om = mesh.om;
  // Fold vertices of the disk (angle sums over the triangles around its vertices only, in ascending order).
  around.clear();
  for (int lv = 0; lv < nd; ++lv)
    if (vSeen[lv])
      for (auto fh : om.vf_range(om.vertex_handle(dv[lv]))) around.push_back(fh.idx());
  std::sort(around.begin(), around.end());
  around.erase(std::unique(around.begin(), around.end()), around.end());
}

int ConeUnfolding::diskFolds(const Eigen::VectorXd& xs) const {
  const auto& om = mesh.om;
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
}

bool ConeUnfolding::untangleAndKeep(double minDet, const ProgressCallback& progress) {
  // The bad triangles now: the known ones (the map is `before` outside the written unknowns' triangles) and those.
  std::vector<int> mayBeBad = facesOf(a, written);
  mayBeBad.insert(mayBeBad.end(), index.bad.begin(), index.bad.end());
  std::sort(mayBeBad.begin(), mayBeBad.end());
  mayBeBad.erase(std::unique(mayBeBad.begin(), mayBeBad.end()), mayBeBad.end());
  untangle(mesh, P, a, Brow, x, minDet, 0, 60, progress, inner, 0.01,
           [this](const Eigen::VectorXd& xs) { return diskFolds(xs); }, &mayBeBad);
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
  return false;
}

} // namespace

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
  ConeUnfolding u(mesh, P, a, Brow, x, value, quarter, isFold, c, index);
  if (!index.badKnown) {
    const RowMatrixXd J = jacobians(P, a, x);
    for (int f = 0; f < P.nf; ++f)
      if (det2(J.row(f)) < minDet) index.bad.push_back(f);
    index.badKnown = true;
  }
  struct Reset {
    std::function<void()> f;
    ~Reset() { f(); }
  } reset{[&] { u.clear(); }};
  for (int R = 2; R <= maxRings; ++R) {
    u.clear();
    u.collectDisk(R);
    if (!u.traceBoundary() || !u.findSeam() || !u.unfoldCharts() || !u.windBoundary()) continue;
    u.tutteEmbedding();
    if (!u.moebiusAndRemap()) continue;
    u.boundaryRadius();
    if (!u.liftCorners()) continue;
    u.writeUnknowns();
    u.collectAround();
    if (u.untangleAndKeep(minDet, progress)) return true;
    break; // the smallest disk that winds by the cone angle decides
  }
  return false;
}

} // namespace tmesh::param
