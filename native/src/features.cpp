#include "tmesh/features.h"

#include "detail/sparse_cholesky.h"
#include "detail/union_find.h"

#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>

namespace tmesh {
namespace {

using Vec3 = Eigen::Vector3d;
using Mat3 = Eigen::Matrix3d;

Vec3 pos(const Mesh& mesh, int v) { return mesh.V.row(v).transpose(); }

/// Unit normal of face f (zero for a degenerate face).
Vec3 faceNormal(const Mesh& mesh, int f) {
  Vec3 a = pos(mesh, mesh.F(f, 0)), b = pos(mesh, mesh.F(f, 1)), c = pos(mesh, mesh.F(f, 2));
  Vec3 n = (b - a).cross(c - a);
  double l = n.norm();
  return l > 0 ? Vec3(n / l) : Vec3::Zero();
}

double angleBetween(const Vec3& a, const Vec3& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

/// Signed dihedral angle of an interior edge: > 0 where the surface is convex (outward normals), 0 on boundary.
double signedDihedral(const Mesh& mesh, int e) {
  const auto& om = mesh.om;
  auto eh = om.edge_handle(e);
  if (om.is_boundary(eh)) return 0.0;
  auto h0 = om.halfedge_handle(eh, 0), h1 = om.halfedge_handle(eh, 1);
  Vec3 n0 = faceNormal(mesh, om.face_handle(h0).idx()), n1 = faceNormal(mesh, om.face_handle(h1).idx());
  double a = std::atan2(n0.cross(n1).norm(), n0.dot(n1));
  int apex1 = om.to_vertex_handle(om.next_halfedge_handle(h1)).idx();
  int from = om.from_vertex_handle(h0).idx();
  return (pos(mesh, apex1) - pos(mesh, from)).dot(n0) > 0 ? -a : a;
}

void checkFeatureInputs(const FeatureOptions& options, const RowMatrixXi& userFeatureEdges) {
  validate(options);
  TMESH_REQUIRE(userFeatureEdges.rows() == 0 || userFeatureEdges.cols() == 2,
                "user feature edges must be a #K by 2 array, got " << userFeatureEdges.rows() << " by "
                                                                   << userFeatureEdges.cols());
}

/// The steps of detectFeatures and the state they hand on, in the order detectFeatures calls them.
struct FeatureDetector {
  FeatureDetector(const Mesh& mesh, const FeatureOptions& options, const ProgressCallback& progress,
                  const std::string& stage)
      : mesh(mesh), om(mesh.om), options(options), progress(progress), stage(stage), nv(mesh.numVertices()),
        ne(mesh.numEdges()), nf(mesh.numFaces()) {}

  const Mesh& mesh;
  const TriMesh& om;
  const FeatureOptions& options;
  const ProgressCallback& progress;
  const std::string& stage;
  const int nv, ne, nf;
  Features out;
  std::vector<double> beta;   // per edge: signed dihedral angle (0 on the boundary)
  std::vector<double> bend;   // per edge: unsigned dihedral angle (dihedralAngle; 0 on the boundary)
  std::vector<Vec3> normal;   // per vertex
  std::vector<double> area;   // per vertex
  std::vector<Mat3> T;        // per vertex: curvature tensor

  void sharpEdges();
  void dropSmallSharpComponents();
  void dropLowContrastSharpComponents();
  void countSharpEdges();
  void addUserEdges(const RowMatrixXi& userFeatureEdges);
  void listFeatureEdges();
  void featureCorners();
  void normalsAndAreas();
  void normalCycleTensors();
  void smoothTensorsOverRings();
  void smoothTensorsOverRadius();
  void principalCurvatures();
  void ridges();
  void ridgeStrengths(const std::vector<double>& dominant);
};

void FeatureDetector::sharpEdges() {
  out.isFeatureEdge.assign(ne, 0);
  const double sharp = options.sharpAngleDegrees * M_PI / 180.0;
  beta.assign(ne, 0.0);
  bend.assign(ne, 0.0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) {
      out.isFeatureEdge[e] = 1;
      continue;
    }
    beta[e] = signedDihedral(mesh, e);
    bend[e] = std::abs(dihedralAngle(mesh, e));
    if (!options.featureCurves || bend[e] <= sharp) continue;
    if (!mesh.lowContrastCreases.empty() && mesh.lowContrastCreases[e]) ++out.lowContrastSharpEdges;
    else out.isFeatureEdge[e] = 1;
  }
}

// Drop small connected sets of sharp edges (noise on scanned or smooth meshes).
void FeatureDetector::dropSmallSharpComponents() {
  detail::UnionFind uf(nv);
  auto ends = [&](int e) {
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    return std::make_pair(om.from_vertex_handle(h).idx(), om.to_vertex_handle(h).idx());
  };
  for (int e = 0; e < ne; ++e)
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e))) uf.unite(ends(e).first, ends(e).second);
  std::vector<int> count(nv, 0);
  for (int e = 0; e < ne; ++e)
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e))) ++count[uf.find(ends(e).first)];
  for (int e = 0; e < ne; ++e)
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e)) &&
        count[uf.find(ends(e).first)] < options.minSharpComponentEdges) {
      out.isFeatureEdge[e] = 0;
      ++out.droppedSharpEdges;
    }
}

// Drop connected sets of sharp edges that bend little more than the surface around them (the creases of organic and
// scanned meshes): contrast = mean dihedral angle of the set's edges / mean dihedral angle of the other interior edges
// at its vertices, below options.minSharpContrast. (Judging each chain between junctions alone as well would also
// drop spurs of noise attached to a real edge, but it dropped 2 edges of casting's CAD chains and a fifth of a
// remeshed CAD part's: not done.)
void FeatureDetector::dropLowContrastSharpComponents() {
  const double sharp = options.sharpAngleDegrees * M_PI / 180.0; // bend[e] > sharp: dihedral-detected, kept or not
  const auto inSet = [&](int e) { return out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e)); };
  detail::UnionFind component(ne); // over edges
  for (int v = 0; v < nv; ++v) {
    int first = -1;
    for (auto h : om.voh_range(om.vertex_handle(v)))
      if (inSet(om.edge_handle(h).idx())) {
        if (first < 0) first = om.edge_handle(h).idx();
        else component.unite(first, om.edge_handle(h).idx());
      }
  }
  // Per set (at its root edge): the dihedral angles along it, and those of the other interior edges at its vertices.
  std::vector<double> along(ne, 0.0), around(ne, 0.0);
  std::vector<int> alongCount(ne, 0), aroundCount(ne, 0);
  for (int e = 0; e < ne; ++e)
    if (inSet(e)) along[component.find(e)] += bend[e], ++alongCount[component.find(e)];
  for (int v = 0; v < nv; ++v) {
    int root = -1, count = 0;
    double sum = 0;
    for (auto h : om.voh_range(om.vertex_handle(v))) {
      const int e = om.edge_handle(h).idx();
      if (inSet(e)) root = component.find(e); // one set per vertex: its edges are connected through it
      else if (bend[e] <= sharp && !om.is_boundary(om.edge_handle(e))) sum += bend[e], ++count;
    }
    if (root >= 0) around[root] += sum, aroundCount[root] += count;
  }
  for (int e = 0; e < ne; ++e) {
    if (!inSet(e)) continue;
    const int r = component.find(e);
    const double meanAround = aroundCount[r] > 0 ? around[r] / aroundCount[r] : 0.0;
    if (along[r] / alongCount[r] < options.minSharpContrast * meanAround) { // flat around: kept
      out.isFeatureEdge[e] = 0;
      ++out.lowContrastSharpEdges;
    }
  }
}

void FeatureDetector::countSharpEdges() {
  for (int e = 0; e < ne; ++e)
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e))) ++out.sharpEdgeCount;
}

void FeatureDetector::addUserEdges(const RowMatrixXi& userFeatureEdges) {
  for (int k = 0; k < int(userFeatureEdges.rows()); ++k) {
    int a = userFeatureEdges(k, 0), b = userFeatureEdges(k, 1);
    TMESH_REQUIRE(a >= 0 && a < nv && b >= 0 && b < nv && a != b,
                  "user feature edge " << k << " (" << a << ", " << b << ") is not an edge of the mesh (" << nv
                                       << " vertices)");
    auto h = om.find_halfedge(om.vertex_handle(a), om.vertex_handle(b));
    TMESH_REQUIRE(h.is_valid(), "user feature edge " << k << " (" << a << ", " << b
                                                     << ") is not an edge of the mesh");
    int e = om.edge_handle(h).idx();
    if (!out.isFeatureEdge[e]) {
      out.isFeatureEdge[e] = 1;
      ++out.userEdgeCount;
    }
  }
}

void FeatureDetector::listFeatureEdges() {
  for (int e = 0; e < ne; ++e)
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e))) out.featureEdges.push_back(e);
}

// Feature degree and corners.
void FeatureDetector::featureCorners() {
  out.featureDegree.assign(nv, 0);
  out.isFeatureCorner.assign(nv, 0);
  const double cornerTurn = options.cornerAngleDegrees * M_PI / 180.0;
  for (int v = 0; v < nv; ++v) {
    auto vh = om.vertex_handle(v);
    std::vector<int> others;
    for (auto h : om.voh_range(vh))
      if (out.isFeatureEdge[om.edge_handle(h).idx()]) others.push_back(om.to_vertex_handle(h).idx());
    out.featureDegree[v] = int(others.size());
    if (others.size() == 1 || others.size() >= 3) {
      out.isFeatureCorner[v] = 1;
    } else if (others.size() == 2) {
      Vec3 d1 = pos(mesh, others[0]) - pos(mesh, v), d2 = pos(mesh, others[1]) - pos(mesh, v);
      double turning = M_PI - angleBetween(d1, d2);
      if (turning > cornerTurn) out.isFeatureCorner[v] = 1;
    }
  }
}

// Vertex normals (angle-weighted) and barycentric areas.
void FeatureDetector::normalsAndAreas() {
  std::vector<Vec3> fn(nf);
  for (int f = 0; f < nf; ++f) fn[f] = faceNormal(mesh, f);
  normal.assign(nv, Vec3::Zero());
  area.assign(nv, 0.0);
  for (int f = 0; f < nf; ++f) {
    Vec3 p[3] = {pos(mesh, mesh.F(f, 0)), pos(mesh, mesh.F(f, 1)), pos(mesh, mesh.F(f, 2))};
    double a3 = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).norm() / 3.0;
    for (int k = 0; k < 3; ++k) {
      double ang = angleBetween(p[(k + 1) % 3] - p[k], p[(k + 2) % 3] - p[k]);
      normal[mesh.F(f, k)] += ang * fn[f];
      area[mesh.F(f, k)] += a3;
    }
  }
  out.vertexNormal.resize(nv, 3);
  for (int v = 0; v < nv; ++v) {
    double l = normal[v].norm();
    normal[v] = l > 0 ? Vec3(normal[v] / l) : Vec3(0, 0, 1);
    out.vertexNormal.row(v) = normal[v].transpose();
  }
}

// Normal-cycle tensor per vertex, feature edges left out.
void FeatureDetector::normalCycleTensors() {
  T.assign(nv, Mat3::Zero());
  for (int e = 0; e < ne; ++e) {
    if (out.isFeatureEdge[e] || beta[e] == 0) continue;
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    int a = om.from_vertex_handle(h).idx(), b = om.to_vertex_handle(h).idx();
    Vec3 d = pos(mesh, b) - pos(mesh, a);
    double len = d.norm();
    if (len == 0) continue;
    Mat3 c = (0.5 * beta[e] / len) * d * d.transpose(); // = 0.5 * beta * |e| * dhat dhat^T
    T[a] += c;
    T[b] += c;
  }
  for (int v = 0; v < nv; ++v)
    if (area[v] > 0) T[v] /= area[v];
}

// Smoothing: area-weighted averages over neighbours not separated by a feature edge.
void FeatureDetector::smoothTensorsOverRings() {
  for (int it = 0; it < options.curvatureSmoothingRings; ++it) {
    std::vector<Mat3> S(nv);
    for (int v = 0; v < nv; ++v) {
      Mat3 sum = area[v] * T[v];
      double w = area[v];
      for (auto h : om.voh_range(om.vertex_handle(v))) {
        if (out.isFeatureEdge[om.edge_handle(h).idx()]) continue;
        int u = om.to_vertex_handle(h).idx();
        sum += area[u] * T[u];
        w += area[u];
      }
      S[v] = w > 0 ? Mat3(sum / w) : T[v];
    }
    T.swap(S);
    reportProgress(progress, stage, 0.2 + 0.4 * (it + 1) / options.curvatureSmoothingRings);
  }
}

// Fixed geometric scale: where the rings reach less far than curvatureRadius, minimize
//   sum_v area_v |T'_v - T_v|^2 + t sum_e w_e |T'_a - T'_b|^2   (e not a feature edge, w_e = cotan weight >= 0)
// per tensor entry, i.e. (A + t L) T' = A T: a screened Poisson smoothing of length sqrt(t).
void FeatureDetector::smoothTensorsOverRadius() {
  const double radius = options.curvatureRadius * mesh.stats.diagonal;
  const double reach = (options.curvatureSmoothingRings + 1) * mesh.stats.meanEdgeLength;
  if (!(radius > reach)) return;
  const double t = radius * radius - reach * reach;
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(size_t(nv) + 3 * size_t(ne));
  for (int v = 0; v < nv; ++v) trip.emplace_back(v, v, area[v]);
  for (int e = 0; e < ne; ++e) {
    if (out.isFeatureEdge[e] && !om.is_boundary(om.edge_handle(e))) continue;
    double w = 0;
    for (int k = 0; k < 2; ++k) {
      auto h = om.halfedge_handle(om.edge_handle(e), k);
      if (om.is_boundary(h)) continue;
      Vec3 apex = pos(mesh, om.to_vertex_handle(om.next_halfedge_handle(h)).idx());
      Vec3 x = pos(mesh, om.from_vertex_handle(h).idx()) - apex, y = pos(mesh, om.to_vertex_handle(h).idx()) - apex;
      double s = x.cross(y).norm();
      if (s > 0) w += 0.5 * x.dot(y) / s;
    }
    if (w <= 0) continue;
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    const int a = om.from_vertex_handle(h).idx(), b = om.to_vertex_handle(h).idx();
    trip.emplace_back(a, a, t * w);
    trip.emplace_back(b, b, t * w);
    trip.emplace_back(std::max(a, b), std::min(a, b), -t * w);
  }
  Eigen::SparseMatrix<double> M(nv, nv);
  M.setFromTriplets(trip.begin(), trip.end());
  // Supernodal from 50k unknowns (vertices) on, where the two-unknown systems switch at the same vertex count:
  // Eigen's simplicial factorization with AMD fills badly there (holes3 subdivided twice, 94k vertices: this stage
  // 2.7-3.2 -> 1.9-2.4 s; joint subdivided once 4.7 -> 3.0 s).
  detail::SparseCholesky<Eigen::SimplicialLLT<Eigen::SparseMatrix<double>, Eigen::Lower>> solver(
      detail::kSupernodalFromUnknowns / 2);
  // The mesh's vertex order is this graph's own unless feature edges are missing from it; then METIS orders it, as
  // the cross field and the parametrization do with feature curves (there the vertex order's factors were 29-30 %
  // larger on fandisk subdivided twice; this system's was not measured).
  const std::vector<int>* order =
      mesh.eliminationOrder.size() == size_t(nv) && out.featureEdges.empty() ? &mesh.eliminationOrder : nullptr;
  TMESH_CHECK(solver.analyzePattern(M, order) && solver.factorize(M),
              "features: the curvature smoothing system could not be factored");
  Eigen::VectorXd rhs(nv);
  for (int i = 0; i < 3; ++i)
    for (int j = i; j < 3; ++j) {
      for (int v = 0; v < nv; ++v) rhs[v] = area[v] * T[v](i, j);
      const Eigen::VectorXd sol = solver.solve(rhs);
      for (int v = 0; v < nv; ++v) T[v](i, j) = T[v](j, i) = sol[v];
    }
  out.curvatureSmoothingLength = std::sqrt(t);
}

// Principal curvatures and directions. The tensor's eigenvector of curvature k is perpendicular to the direction
// of curvature k (edges along a ridge carry its bending), hence the swap below.
void FeatureDetector::principalCurvatures() {
  out.principalMin.resize(nv, 3);
  out.principalMax.resize(nv, 3);
  out.curvatureMin.resize(nv);
  out.curvatureMax.resize(nv);
  for (int v = 0; v < nv; ++v) {
    const Vec3& n = normal[v];
    Vec3 t1 = (std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY()).cross(n).normalized();
    Vec3 t2 = n.cross(t1);
    double a = t1.dot(T[v] * t1), b = t1.dot(T[v] * t2), c = t2.dot(T[v] * t2);
    double m = 0.5 * (a + c), r = std::hypot(0.5 * (a - c), b);
    double psi = 0.5 * std::atan2(2 * b, a - c);
    Vec3 v1 = std::cos(psi) * t1 + std::sin(psi) * t2; // eigenvector of the larger eigenvalue m + r
    out.curvatureMax[v] = m + r;
    out.curvatureMin[v] = m - r;
    out.principalMin.row(v) = v1.transpose();
    out.principalMax.row(v) = n.cross(v1).transpose();
  }
}

// Ridge / valley vertices.
void FeatureDetector::ridges() {
  out.ridgeType.assign(nv, 0);
  out.ridgeStrength = Eigen::VectorXd::Zero(nv);
  out.isSalient.assign(nv, 0);
  out.salientDirection = RowMatrixXd::Zero(nv, 3);
  if (!(options.ridgeThreshold > 0)) return;
  const double h = mesh.stats.meanEdgeLength > 0 ? mesh.stats.meanEdgeLength : 1.0;
  std::vector<double> dominant(nv, 0.0);
  auto dominantOf = [&](int u, int type) { return type > 0 ? out.curvatureMax[u] : -out.curvatureMin[u]; };
  for (int v = 0; v < nv; ++v) {
    if (out.featureDegree[v] > 0 || om.is_boundary(om.vertex_handle(v))) continue;
    double kmax = out.curvatureMax[v], kmin = out.curvatureMin[v];
    int type = 0;
    if (kmax > 0 && kmax >= options.salientAnisotropy * std::abs(kmin) && kmax * h >= options.salientMinBending)
      type = 1;
    else if (kmin < 0 && -kmin >= options.salientAnisotropy * std::abs(kmax) &&
             -kmin * h >= options.salientMinBending)
      type = -1;
    if (!type) continue;
    Vec3 d = type > 0 ? Vec3(out.principalMax.row(v).transpose()) : Vec3(out.principalMin.row(v).transpose());
    double k = dominantOf(v, type);
    bool isMax = true;
    const Vec3& n = normal[v];
    for (auto hh : om.voh_range(om.vertex_handle(v))) {
      int u = om.to_vertex_handle(hh).idx();
      Vec3 w = pos(mesh, u) - pos(mesh, v);
      w -= w.dot(n) * n;
      double l = w.norm();
      if (l == 0 || std::abs(w.dot(d)) < 0.5 * l) continue; // not across the ridge
      if (dominantOf(u, type) > k * (1 + 1e-7)) {
        isMax = false;
        break;
      }
    }
    if (isMax) {
      out.ridgeType[v] = char(type);
      dominant[v] = k;
    }
  }
  ridgeStrengths(dominant);
}

/// Strength of each ridge (the bending summed along its edges) and the salient vertices.
void FeatureDetector::ridgeStrengths(const std::vector<double>& dominant) {
  detail::UnionFind uf(nv);
  for (int e = 0; e < ne; ++e) {
    if (out.isFeatureEdge[e]) continue;
    auto hh = om.halfedge_handle(om.edge_handle(e), 0);
    int a = om.from_vertex_handle(hh).idx(), b = om.to_vertex_handle(hh).idx();
    if (out.ridgeType[a] != 0 && out.ridgeType[a] == out.ridgeType[b]) uf.unite(a, b);
  }
  std::vector<double> strength(nv, 0.0);
  for (int e = 0; e < ne; ++e) {
    if (out.isFeatureEdge[e]) continue;
    auto hh = om.halfedge_handle(om.edge_handle(e), 0);
    int a = om.from_vertex_handle(hh).idx(), b = om.to_vertex_handle(hh).idx();
    if (out.ridgeType[a] != 0 && out.ridgeType[a] == out.ridgeType[b])
      strength[uf.find(a)] += 0.5 * (dominant[a] + dominant[b]) * (pos(mesh, a) - pos(mesh, b)).norm();
  }
  for (int v = 0; v < nv; ++v) {
    if (!out.ridgeType[v]) continue;
    out.ridgeStrength[v] = strength[uf.find(v)];
    if (out.ridgeStrength[v] >= options.ridgeThreshold) {
      out.isSalient[v] = 1;
      out.salientDirection.row(v) = out.ridgeType[v] > 0 ? out.principalMax.row(v) : out.principalMin.row(v);
    }
  }
}

} // namespace

std::vector<char> lowContrastSharpEdges(const Mesh& mesh, const FeatureOptions& options) {
  validate(options);
  FeatureDetector d(mesh, options, {}, "features");
  d.sharpEdges();
  std::vector<char> low(size_t(mesh.numEdges()), 0);
  if (!options.featureCurves) return low;
  const std::vector<char> sharp = d.out.isFeatureEdge;
  if (options.minSharpComponentEdges > 1) d.dropSmallSharpComponents();
  if (options.minSharpContrast > 0) d.dropLowContrastSharpComponents();
  for (int e = 0; e < mesh.numEdges(); ++e) low[size_t(e)] = sharp[size_t(e)] && !d.out.isFeatureEdge[size_t(e)];
  return low;
}

Features detectFeatures(const Mesh& mesh, const FeatureOptions& options, const RowMatrixXi& userFeatureEdges,
                        const ProgressCallback& progress) {
  checkFeatureInputs(options, userFeatureEdges);
  const std::string stage = "features";
  reportProgress(progress, stage, 0.0);
  FeatureDetector d(mesh, options, progress, stage);
  d.sharpEdges();
  if (options.minSharpComponentEdges > 1) d.dropSmallSharpComponents();
  if (options.minSharpContrast > 0 && options.featureCurves) d.dropLowContrastSharpComponents();
  d.countSharpEdges();
  if (options.featureCurves) d.addUserEdges(userFeatureEdges);
  d.listFeatureEdges();
  d.featureCorners();
  reportProgress(progress, stage, 0.2);
  d.normalsAndAreas();
  d.normalCycleTensors();
  d.smoothTensorsOverRings();
  d.smoothTensorsOverRadius();
  d.principalCurvatures();
  reportProgress(progress, stage, 0.7);
  d.ridges();
  reportProgress(progress, stage, 1.0);
  return std::move(d.out);
}

} // namespace tmesh
