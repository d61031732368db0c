#include "tmesh/cross_field.h"

#include "detail/sparse_cholesky.h"
#include "detail/union_find.h"

#include <Eigen/SparseCholesky>

#include <algorithm>
#include <cmath>
#include <complex>

namespace tmesh {
namespace {

using Vec3 = Eigen::Vector3d;
using Complex = std::complex<double>;
using HalfedgeHandle = TriMesh::HalfedgeHandle;

constexpr double kTwoPi = 2.0 * M_PI;
/// Feature tangents at a vertex are consistent (the vertex gets a Dirichlet value) when the mean of their 4th powers
/// has modulus above this: pairs of edges within about 13 degrees of a multiple of 90 (intrinsic). Far from the
/// natural corner angles (120 degrees gives exactly 0.5), so the decision is stable under rigid motions.
constexpr double kConsistentFeatures = 0.9;

Vec3 pos(const Mesh& mesh, int v) { return mesh.V.row(v).transpose(); }

/// x reduced modulo pi/2 into (-pi/4, pi/4].
double reduceQuarter(double x) {
  const double q = 0.5 * M_PI;
  double y = x - q * std::round(x / q);
  if (y <= -0.25 * M_PI) y += q;
  if (y > 0.25 * M_PI) y -= q;
  return y;
}

/// x reduced modulo 2 pi into [0, 2 pi).
double wrapTwoPi(double x) {
  double y = std::fmod(x, kTwoPi);
  if (y < 0) y += kTwoPi;
  if (y >= kTwoPi) y = 0;
  return y;
}

double angleBetween(const Vec3& a, const Vec3& b) { return std::atan2(a.cross(b).norm(), a.dot(b)); }

/// Angle of face(h) at from(h), per halfedge (0 on boundary halfedges).
std::vector<double> cornerAngles(const Mesh& mesh) {
  const auto& om = mesh.om;
  std::vector<double> angle(om.n_halfedges(), 0.0);
  for (auto h : om.halfedges()) {
    if (om.is_boundary(h)) continue;
    Vec3 v = pos(mesh, om.from_vertex_handle(h).idx());
    Vec3 a = pos(mesh, om.to_vertex_handle(h).idx());
    Vec3 b = pos(mesh, om.from_vertex_handle(om.prev_halfedge_handle(h)).idx());
    angle[h.idx()] = angleBetween(a - v, b - v);
  }
  return angle;
}

/// Outgoing halfedge of v that starts the counter-clockwise order: the first outgoing halfedge (interior) or the
/// boundary edge with a face on its left (boundary). Invalid for an isolated vertex.
HalfedgeHandle startHalfedge(const TriMesh& om, TriMesh::VertexHandle vh) {
  HalfedgeHandle h0 = om.halfedge_handle(vh);
  if (!h0.is_valid() || !om.is_boundary(vh)) return h0;
  for (auto h : om.voh_range(vh))
    if (om.is_boundary(h)) return om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
  return h0;
}

/// Unit face normal and in-plane frame x along F(f,0) -> F(f,1).
struct FaceFrame {
  Vec3 n, x, y;
};

FaceFrame faceFrame(const Mesh& mesh, int f) {
  Vec3 a = pos(mesh, mesh.F(f, 0)), b = pos(mesh, mesh.F(f, 1)), c = pos(mesh, mesh.F(f, 2));
  FaceFrame fr;
  fr.n = (b - a).cross(c - a);
  double l = fr.n.norm();
  fr.n = l > 0 ? Vec3(fr.n / l) : Vec3::UnitZ();
  fr.x = (b - a);
  double lx = fr.x.norm();
  fr.x = lx > 0 ? Vec3(fr.x / lx) : Vec3::UnitX();
  fr.y = fr.n.cross(fr.x);
  return fr;
}

double angleInFrame(const FaceFrame& fr, const Vec3& d) { return std::atan2(d.dot(fr.y), d.dot(fr.x)); }

/// Intrinsic polar angles of the outgoing halfedges of every vertex.
struct VertexPolar {
  std::vector<double> phi;          ///< per halfedge: intrinsic angle at its from-vertex (unused on boundary ones
                                    ///<   except the closing boundary halfedge, at pi)
  std::vector<double> scale;        ///< per vertex: 2 pi / angle sum (interior), pi / angle sum (boundary)
  std::vector<double> angleSum;     ///< per vertex
  std::vector<HalfedgeHandle> start; ///< per vertex
  std::vector<double> corner;       ///< per halfedge: corner angle of face(h) at from(h)
};

VertexPolar vertexPolar(const Mesh& mesh) {
  const auto& om = mesh.om;
  const int nv = mesh.numVertices();
  VertexPolar P;
  P.corner = cornerAngles(mesh);
  P.phi.assign(om.n_halfedges(), 0.0);
  P.scale.assign(nv, 1.0);
  P.angleSum.assign(nv, 0.0);
  P.start.assign(nv, HalfedgeHandle());
  for (int v = 0; v < nv; ++v) {
    auto vh = om.vertex_handle(v);
    HalfedgeHandle s = startHalfedge(om, vh);
    P.start[v] = s;
    if (!s.is_valid()) continue;
    double acc = 0;
    HalfedgeHandle h = s;
    do {
      P.phi[h.idx()] = acc;
      if (om.is_boundary(h)) break;
      acc += P.corner[h.idx()];
      h = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
    } while (h != s);
    P.angleSum[v] = acc;
    bool boundary = om.is_boundary(vh);
    P.scale[v] = acc > 0 ? (boundary ? M_PI : kTwoPi) / acc : 1.0;
    // Scale the angles of this vertex's halfedges.
    h = s;
    do {
      P.phi[h.idx()] *= P.scale[v];
      if (om.is_boundary(h)) break;
      h = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
    } while (h != s);
  }
  return P;
}

/// Intrinsic angle at v of a tangent direction d (3D), by linear interpolation inside the corner that contains the
/// projection of d (corners projected to the tangent plane).
double intrinsicAngleOf(const Mesh& mesh, const VertexPolar& P, int v, const Vec3& n, const Vec3& X,
                        const Vec3& d) {
  const auto& om = mesh.om;
  Vec3 Y = n.cross(X);
  auto proj = [&](HalfedgeHandle h) {
    Vec3 e = pos(mesh, om.to_vertex_handle(h).idx()) - pos(mesh, v);
    return std::atan2(e.dot(Y), e.dot(X));
  };
  double bd = std::atan2(d.dot(Y), d.dot(X));
  HalfedgeHandle s = P.start[v];
  HalfedgeHandle h = s;
  double best = 0, bestGap = 1e300;
  do {
    if (om.is_boundary(h)) break;
    HalfedgeHandle hn = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
    double b0 = proj(h), b1 = proj(hn);
    double width = wrapTwoPi(b1 - b0), t = wrapTwoPi(bd - b0);
    double phi0 = P.phi[h.idx()], phi1 = phi0 + P.scale[v] * P.corner[h.idx()];
    if (width > 0 && t <= width) return phi0 + (t / width) * (phi1 - phi0);
    // Outside every projected corner (possible on folded or boundary vertices): nearest corner side.
    double gap0 = std::min(t, kTwoPi - t), gap1 = std::min(wrapTwoPi(bd - b1), kTwoPi - wrapTwoPi(bd - b1));
    if (gap0 < bestGap) bestGap = gap0, best = phi0;
    if (gap1 < bestGap) bestGap = gap1, best = phi1;
    h = hn;
  } while (h != s);
  return best;
}

/// 3D unit tangent at v of intrinsic angle theta (inverse of intrinsicAngleOf, exact inside the corner's face).
Vec3 directionOfIntrinsic(const Mesh& mesh, const VertexPolar& P, int v, const Vec3& n, double theta) {
  const auto& om = mesh.om;
  HalfedgeHandle s = P.start[v];
  if (!s.is_valid()) return Vec3::UnitX();
  bool boundary = om.is_boundary(om.vertex_handle(v));
  double t = boundary ? theta - kTwoPi * std::floor(theta / kTwoPi) : wrapTwoPi(theta);
  HalfedgeHandle h = s, chosen = s;
  double frac = 0;
  do {
    if (om.is_boundary(h)) break;
    double phi0 = P.phi[h.idx()], width = P.scale[v] * P.corner[h.idx()];
    chosen = h;
    frac = width > 0 ? (t - phi0) / width : 0;
    if (t <= phi0 + width) break;
    h = om.opposite_halfedge_handle(om.prev_halfedge_handle(h));
  } while (h != s);
  frac = std::clamp(frac, boundary ? -1.0 : 0.0, boundary ? 2.0 : 1.0);
  int f = om.face_handle(chosen).idx();
  FaceFrame fr = faceFrame(mesh, f);
  Vec3 e = (pos(mesh, om.to_vertex_handle(chosen).idx()) - pos(mesh, v)).normalized();
  Vec3 m = fr.n.cross(e);
  double a = frac * P.corner[chosen.idx()];
  Vec3 d = std::cos(a) * e + std::sin(a) * m;
  d -= d.dot(n) * n;
  double l = d.norm();
  return l > 0 ? Vec3(d / l) : e;
}

void addComplex(std::vector<Eigen::Triplet<double>>& T, int a, int b, Complex c) {
  T.emplace_back(2 * a, 2 * b, c.real());
  T.emplace_back(2 * a, 2 * b + 1, -c.imag());
  T.emplace_back(2 * a + 1, 2 * b, c.imag());
  T.emplace_back(2 * a + 1, 2 * b + 1, c.real());
}

// Simplicial LDL^T for small meshes, CHOLMOD supernodal from detail::kSupernodalFromUnknowns on.
using FieldSolver = detail::SparseCholesky<Eigen::SimplicialLDLT<Eigen::SparseMatrix<double>>>;

void checkCrossFieldInputs(const Features& features, const CrossFieldOptions& options, int ne) {
  validate(options);
  TMESH_REQUIRE(int(features.isFeatureEdge.size()) == ne,
                "features do not match the mesh: " << features.isFeatureEdge.size() << " edge flags for " << ne
                                                   << " edges");
}

/// The steps of computeCrossField and the state they hand on, in the order computeCrossField calls them.
struct FieldBuilder {
  FieldBuilder(const Mesh& mesh, const Features& features, const CrossFieldOptions& options,
               const ProgressCallback& progress, const std::string& stage)
      : mesh(mesh), om(mesh.om), features(features), options(options), progress(progress), stage(stage),
        nv(mesh.numVertices()), nf(mesh.numFaces()), ne(mesh.numEdges()),
        haveSalient(int(features.isSalient.size()) == nv && features.salientDirection.rows() == nv),
        P(vertexPolar(mesh)), uf(nv) {}

  const Mesh& mesh;
  const TriMesh& om;
  const Features& features;
  const CrossFieldOptions& options;
  const ProgressCallback& progress;
  const std::string& stage;
  const int nv, nf, ne;
  const bool haveSalient;
  CrossField out;
  VertexPolar P;

  std::vector<FaceFrame> frames; // per face
  std::vector<Vec3> N, X;        // per vertex: unit normal and frame x axis
  std::vector<double> weight;    // per edge
  std::vector<double> mass;      // per vertex
  std::vector<Complex> fixedValue, target; // per vertex
  std::vector<double> softWeight;          // per vertex
  detail::UnionFind uf;
  std::vector<char> constrainedComp; // per component root
  std::vector<int> freeIndex;        // per vertex: its unknown (-1: fixed)
  int nFree = 0;
  std::vector<int> compRoots;
  std::vector<Complex> z; // per vertex: the field's 4th power

  // Transport per halfedge and weights per edge (edgeWeightsAndMasses).
  double transport(HalfedgeHandle h) const {
    return P.phi[om.opposite_halfedge_handle(h).idx()] + M_PI - P.phi[h.idx()];
  }
  void vertexFrames();
  void edgeWeightsAndMasses();
  void constraints();
  void components();
  void solveField();
  Eigen::SparseMatrix<double> connectionLaplacian(Eigen::VectorXd& rhs);
  void factorize(const Eigen::SparseMatrix<double>& K, FieldSolver& solver) const;
  void inverseIteration(const FieldSolver& solver, Eigen::VectorXd& x);
  void vertexDirections();
  void facetField();
  void singularities();
};

// Vertex normals (angle-weighted) and frames.
void FieldBuilder::vertexFrames() {
  frames.resize(nf);
  for (int f = 0; f < nf; ++f) frames[f] = faceFrame(mesh, f);
  out.vertexNormal = RowMatrixXd::Zero(nv, 3);
  for (auto h : om.halfedges()) {
    if (om.is_boundary(h)) continue;
    int v = om.from_vertex_handle(h).idx();
    out.vertexNormal.row(v) += P.corner[h.idx()] * frames[om.face_handle(h).idx()].n.transpose();
  }
  out.vertexFrameX = RowMatrixXd::Zero(nv, 3);
  N.resize(nv);
  X.resize(nv);
  for (int v = 0; v < nv; ++v) {
    Vec3 n = out.vertexNormal.row(v).transpose();
    n = n.norm() > 0 ? Vec3(n.normalized()) : Vec3::UnitZ();
    Vec3 x = Vec3::UnitX();
    if (P.start[v].is_valid()) x = pos(mesh, om.to_vertex_handle(P.start[v]).idx()) - pos(mesh, v);
    x -= x.dot(n) * n;
    if (x.norm() == 0) x = (std::abs(n.x()) < 0.9 ? Vec3::UnitX() : Vec3::UnitY()).cross(n);
    x.normalize();
    N[v] = n;
    X[v] = x;
    out.vertexNormal.row(v) = n.transpose();
    out.vertexFrameX.row(v) = x.transpose();
  }
}

// Weights per edge (transport per halfedge: transport) and masses per vertex.
void FieldBuilder::edgeWeightsAndMasses() {
  weight.assign(ne, 0.0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    double w = 0;
    for (int s = 0; s < 2; ++s) {
      auto h = om.halfedge_handle(eh, s);
      if (om.is_boundary(h)) continue;
      double a = P.corner[om.prev_halfedge_handle(h).idx()]; // angle opposite to the edge in face(h)
      w += 0.5 * std::cos(a) / std::max(std::sin(a), 1e-12);
    }
    weight[e] = std::clamp(w, 1e-3, 1e3);
  }
  mass.assign(nv, 0.0);
  for (int f = 0; f < nf; ++f) {
    Vec3 a = pos(mesh, mesh.F(f, 0)), b = pos(mesh, mesh.F(f, 1)), c = pos(mesh, mesh.F(f, 2));
    double a3 = 0.5 * (b - a).cross(c - a).norm() / 3.0;
    for (int k = 0; k < 3; ++k) mass[mesh.F(f, k)] += a3;
  }
}

// Constraints: Dirichlet values on feature vertices, soft targets on salient vertices.
void FieldBuilder::constraints() {
  fixedValue.assign(nv, Complex(0, 0));
  target.assign(nv, Complex(0, 0));
  softWeight.assign(nv, 0.0);
  out.vertexFixed.assign(nv, 0);
  for (int v = 0; v < nv; ++v) {
    auto vh = om.vertex_handle(v);
    Complex s(0, 0);
    int count = 0;
    for (auto h : om.voh_range(vh)) {
      if (!features.isFeatureEdge[om.edge_handle(h).idx()]) continue;
      s += std::polar(1.0, 4.0 * P.phi[h.idx()]);
      ++count;
    }
    if (count > 0 && std::abs(s) > kConsistentFeatures * count) {
      // Consistent feature tangents (a chain, a boundary, or edges meeting at multiples of 90 degrees).
      Complex zs = s / std::abs(s);
      if (options.hardFeatureAlignment) {
        out.vertexFixed[v] = 1;
        fixedValue[v] = zs;
      } else {
        softWeight[v] = options.softFeatureWeight;
        target[v] = zs;
      }
    } else if (count == 0 && haveSalient && features.isSalient[v] && options.salientWeight > 0) {
      Vec3 d = features.salientDirection.row(v).transpose();
      if (d.norm() > 0) {
        // The four directions of the cross, mapped one by one: the mapping is not exactly equivariant under
        // rotations by 90 degrees (intrinsic scaling), and the sign of a principal direction is arbitrary.
        Vec3 dp = N[v].cross(d);
        Complex t(0, 0);
        for (const Vec3& dk : {Vec3(d), Vec3(dp), Vec3(-d), Vec3(-dp)})
          t += std::polar(1.0, 4.0 * intrinsicAngleOf(mesh, P, v, N[v], X[v], dk));
        softWeight[v] = options.salientWeight;
        target[v] = std::abs(t) > 0 ? t / std::abs(t) : Complex(1, 0);
      }
    }
  }
}

// Connected components; those without any constraint are solved as an eigenproblem.
void FieldBuilder::components() {
  for (int e = 0; e < ne; ++e) {
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    uf.unite(om.from_vertex_handle(h).idx(), om.to_vertex_handle(h).idx());
  }
  constrainedComp.assign(nv, 0);
  for (int v = 0; v < nv; ++v)
    if (out.vertexFixed[v] || softWeight[v] > 0) constrainedComp[uf.find(v)] = 1;
  freeIndex.assign(nv, -1);
  for (int v = 0; v < nv; ++v)
    if (!out.vertexFixed[v]) freeIndex[v] = nFree++;
  for (int v = 0; v < nv; ++v)
    if (uf.find(v) == v && !constrainedComp[v] && freeIndex[v] >= 0) compRoots.push_back(v);
  out.unconstrainedComponents = int(compRoots.size());
}

void FieldBuilder::solveField() {
  z.assign(nv, Complex(0, 0));
  for (int v = 0; v < nv; ++v)
    if (out.vertexFixed[v]) z[v] = fixedValue[v];
  if (nFree == 0) return;
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(2 * nFree);
  const Eigen::SparseMatrix<double> K = connectionLaplacian(rhs);
  FieldSolver solver;
  factorize(K, solver);
  reportProgress(progress, stage, 0.5);
  Eigen::VectorXd x = solver.solve(rhs);
  TMESH_CHECK(x.allFinite(), "cross field: solve failed");
  if (!compRoots.empty()) inverseIteration(solver, x);
  for (int v = 0; v < nv; ++v)
    if (freeIndex[v] >= 0) z[v] = Complex(x[2 * freeIndex[v]], x[2 * freeIndex[v] + 1]);
}

/// The system of the free unknowns (two per vertex) and its right-hand side from the fixed values and soft targets.
Eigen::SparseMatrix<double> FieldBuilder::connectionLaplacian(Eigen::VectorXd& rhs) {
  std::vector<Eigen::Triplet<double>> trip;
  trip.reserve(size_t(16) * ne + 4 * nv);
  auto addRhs = [&](int i, Complex c) {
    rhs[2 * i] += c.real();
    rhs[2 * i + 1] += c.imag();
  };
  double traceA = 0, traceM = 0;
  for (int e = 0; e < ne; ++e) {
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    int i = om.from_vertex_handle(h).idx(), j = om.to_vertex_handle(h).idx();
    double w = weight[e];
    Complex rho = std::polar(1.0, 4.0 * transport(h));
    int fi = freeIndex[i], fj = freeIndex[j];
    traceA += 2 * w;
    if (fi >= 0) addComplex(trip, fi, fi, w);
    if (fj >= 0) addComplex(trip, fj, fj, w);
    if (fi >= 0 && fj >= 0) {
      addComplex(trip, fj, fi, -w * rho);
      addComplex(trip, fi, fj, -w * std::conj(rho));
    } else if (fi >= 0) {
      addRhs(fi, w * std::conj(rho) * z[j]);
    } else if (fj >= 0) {
      addRhs(fj, w * rho * z[i]);
    }
  }
  for (int v = 0; v < nv; ++v) traceM += mass[v];
  const double shift = traceM > 0 ? 1e-8 * traceA / traceM : 1e-8;
  for (int v = 0; v < nv; ++v) {
    int fv = freeIndex[v];
    if (fv < 0) continue;
    if (softWeight[v] > 0) {
      addComplex(trip, fv, fv, softWeight[v]);
      addRhs(fv, softWeight[v] * target[v]);
    }
    if (!constrainedComp[uf.find(v)]) addComplex(trip, fv, fv, shift * mass[v]);
  }
  Eigen::SparseMatrix<double> K(2 * nFree, 2 * nFree);
  K.setFromTriplets(trip.begin(), trip.end());
  return K;
}

void FieldBuilder::factorize(const Eigen::SparseMatrix<double>& K, FieldSolver& solver) const {
  // Both components of a vertex one after the other, in the mesh's vertex order (Mesh::eliminationOrder), when no
  // vertex is fixed: fixed feature vertices cut the graph along the feature curves, which METIS uses as separators
  // (fandisk subdivided twice: a 29 % larger factor in the vertex order).
  std::vector<int> order;
  if (mesh.eliminationOrder.size() == size_t(nv) && nFree == nv && K.rows() >= detail::kSupernodalFromUnknowns) {
    order.reserve(K.rows());
    for (int v : mesh.eliminationOrder)
      if (freeIndex[v] >= 0) order.push_back(2 * freeIndex[v]), order.push_back(2 * freeIndex[v] + 1);
  }
  TMESH_CHECK(solver.analyzePattern(K, order.empty() ? nullptr : &order) && solver.factorize(K),
              "cross field: factorization of the connection Laplacian failed");
}

// Inverse power iteration on the unconstrained components (block diagonal, so they do not mix).
void FieldBuilder::inverseIteration(const FieldSolver& solver, Eigen::VectorXd& x) {
  Eigen::VectorXd y = Eigen::VectorXd::Zero(2 * nFree);
  for (int v = 0; v < nv; ++v) {
    int fv = freeIndex[v];
    if (fv < 0 || constrainedComp[uf.find(v)]) continue;
    double a = std::fmod(v * 2.399963229728653, kTwoPi); // deterministic, well spread start
    y[2 * fv] = std::cos(a);
    y[2 * fv + 1] = std::sin(a);
  }
  std::vector<double> norm2(nv, 0.0);
  for (int it = 0; it < options.eigenIterations; ++it) {
    Eigen::VectorXd b = Eigen::VectorXd::Zero(2 * nFree);
    for (int v = 0; v < nv; ++v) {
      int fv = freeIndex[v];
      if (fv < 0 || constrainedComp[uf.find(v)]) continue;
      b[2 * fv] = mass[v] * y[2 * fv];
      b[2 * fv + 1] = mass[v] * y[2 * fv + 1];
    }
    y = solver.solve(b);
    TMESH_CHECK(y.allFinite(), "cross field: eigen iteration failed");
    std::fill(norm2.begin(), norm2.end(), 0.0);
    for (int v = 0; v < nv; ++v) {
      int fv = freeIndex[v];
      if (fv < 0 || constrainedComp[uf.find(v)]) continue;
      norm2[uf.find(v)] += mass[v] * (y[2 * fv] * y[2 * fv] + y[2 * fv + 1] * y[2 * fv + 1]);
    }
    for (int v = 0; v < nv; ++v) {
      int fv = freeIndex[v];
      if (fv < 0 || constrainedComp[uf.find(v)]) continue;
      double s = norm2[uf.find(v)];
      TMESH_CHECK(s > 0, "cross field: eigen iteration collapsed on the component of vertex " << v);
      y[2 * fv] /= std::sqrt(s);
      y[2 * fv + 1] /= std::sqrt(s);
    }
    reportProgress(progress, stage, 0.5 + 0.2 * (it + 1) / options.eigenIterations);
  }
  for (int v = 0; v < nv; ++v) {
    int fv = freeIndex[v];
    if (fv >= 0 && !constrainedComp[uf.find(v)]) x[2 * fv] = y[2 * fv], x[2 * fv + 1] = y[2 * fv + 1];
  }
}

// Vertex angles, directions, matchings, energy.
void FieldBuilder::vertexDirections() {
  out.vertexAngle.resize(nv);
  out.vertexDir.resize(nv, 3);
  std::vector<Complex> unit(nv);
  for (int v = 0; v < nv; ++v) {
    double th = std::abs(z[v]) > 0 ? std::arg(z[v]) / 4.0 : 0.0;
    // On a boundary vertex, use the representative of the cross that points into the surface (angles in [0, pi]).
    if (th < 0 && om.is_boundary(om.vertex_handle(v))) th += 0.5 * M_PI;
    out.vertexAngle[v] = th;
    unit[v] = std::polar(1.0, 4.0 * th);
    out.vertexDir.row(v) = directionOfIntrinsic(mesh, P, v, N[v], th).transpose();
  }
  out.edgeMatching.assign(ne, 0);
  out.smoothnessEnergy = 0;
  for (int e = 0; e < ne; ++e) {
    auto h = om.halfedge_handle(om.edge_handle(e), 0);
    int i = om.from_vertex_handle(h).idx(), j = om.to_vertex_handle(h).idx();
    double r = transport(h);
    long m = std::lround((out.vertexAngle[i] + r - out.vertexAngle[j]) / (0.5 * M_PI));
    out.edgeMatching[e] = int(((m % 4) + 4) % 4);
    out.smoothnessEnergy += weight[e] * std::norm(unit[j] - std::polar(1.0, 4.0 * r) * unit[i]);
  }
}

// Facet field.
void FieldBuilder::facetField() {
  out.faceDir.resize(nf, 3);
  out.faceFeatureEdge.assign(nf, -1);
  for (int f = 0; f < nf; ++f) {
    const FaceFrame& fr = frames[f];
    Complex c(0, 0), first(0, 0);
    for (auto h : om.fh_range(om.face_handle(f))) {
      int v = om.from_vertex_handle(h).idx();
      double alpha = P.corner[h.idx()];
      double phiA = P.phi[h.idx()], phiB = phiA + P.scale[v] * alpha;
      double psiA = angleInFrame(fr, pos(mesh, om.to_vertex_handle(h).idx()) - pos(mesh, v)), psiB = psiA + alpha;
      double inFace = out.vertexAngle[v] + 0.5 * (psiA + psiB) - 0.5 * (phiA + phiB);
      Complex zc = std::polar(1.0, 4.0 * inFace);
      if (first == Complex(0, 0)) first = zc;
      c += zc;
    }
    if (std::abs(c) < 1e-9) c = first;
    double th = std::arg(c) / 4.0;
    // Snap to the feature edge closest (modulo 90 degrees) to the averaged direction (hard alignment only).
    double bestDist = 1e300;
    for (auto h : om.fh_range(om.face_handle(f))) {
      int e = om.edge_handle(h).idx();
      if (!options.hardFeatureAlignment || !features.isFeatureEdge[e]) continue;
      Vec3 d = pos(mesh, om.to_vertex_handle(h).idx()) - pos(mesh, om.from_vertex_handle(h).idx());
      double dist = std::abs(reduceQuarter(angleInFrame(fr, d) - th));
      if (dist < bestDist) {
        bestDist = dist;
        out.faceFeatureEdge[f] = e;
        out.faceDir.row(f) = d.normalized().transpose();
      }
    }
    if (out.faceFeatureEdge[f] < 0) out.faceDir.row(f) = (std::cos(th) * fr.x + std::sin(th) * fr.y).transpose();
  }
}

void FieldBuilder::singularities() {
  out.vertexQuarterIndex = facetFieldQuarterIndices(mesh, out.faceDir);
  long total = 0;
  for (int v = 0; v < nv; ++v) {
    if (out.vertexQuarterIndex[v] != 0) out.singularities.push_back({v, out.vertexQuarterIndex[v]});
    total += out.vertexQuarterIndex[v];
  }
  out.indexSum = total / 4.0;
}

} // namespace

Eigen::VectorXi facetFieldQuarterIndices(const Mesh& mesh, const RowMatrixXd& faceDir) {
  const auto& om = mesh.om;
  const int nv = mesh.numVertices(), nf = mesh.numFaces(), ne = mesh.numEdges();
  TMESH_REQUIRE(faceDir.rows() == nf && faceDir.cols() == 3,
                "faceDir must be #F by 3 (" << nf << " by 3), got " << faceDir.rows() << " by " << faceDir.cols());
  std::vector<FaceFrame> frames(nf);
  std::vector<double> theta(nf);
  for (int f = 0; f < nf; ++f) {
    frames[f] = faceFrame(mesh, f);
    theta[f] = angleInFrame(frames[f], faceDir.row(f).transpose());
  }
  auto edgeAngle = [&](HalfedgeHandle h) {
    int f = om.face_handle(h).idx();
    Vec3 e = pos(mesh, om.to_vertex_handle(h).idx()) - pos(mesh, om.from_vertex_handle(h).idx());
    return angleInFrame(frames[f], e);
  };
  // delta per interior edge (from face(h0) to face(h1)); boundary offset per boundary edge.
  std::vector<double> delta(ne, 0.0), boundaryOffset(ne, 0.0);
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    auto h0 = om.halfedge_handle(eh, 0), h1 = om.halfedge_handle(eh, 1);
    if (om.is_boundary(eh)) {
      auto hb = om.is_boundary(h0) ? h1 : h0;
      boundaryOffset[e] = reduceQuarter(theta[om.face_handle(hb).idx()] - edgeAngle(hb));
      continue;
    }
    int f = om.face_handle(h0).idx(), g = om.face_handle(h1).idx();
    double carried = theta[f] - edgeAngle(h0) + edgeAngle(h1) + M_PI;
    delta[e] = reduceQuarter(theta[g] - carried);
  }
  std::vector<double> corner = cornerAngles(mesh);
  Eigen::VectorXi q = Eigen::VectorXi::Zero(nv);
  for (int v = 0; v < nv; ++v) {
    auto vh = om.vertex_handle(v);
    HalfedgeHandle s = startHalfedge(om, vh);
    if (!s.is_valid()) continue;
    bool boundary = om.is_boundary(vh);
    double sum = boundary ? M_PI : kTwoPi;
    HalfedgeHandle h = s;
    do {
      if (om.is_boundary(h)) break;
      sum -= corner[h.idx()];
      HalfedgeHandle p = om.prev_halfedge_handle(h); // crossing edge(p) from face(h) to face(opposite(p))
      HalfedgeHandle hn = om.opposite_halfedge_handle(p);
      int e = om.edge_handle(p).idx();
      if (!om.is_boundary(hn)) {
        sum += (om.halfedge_handle(om.edge_handle(e), 0) == p) ? delta[e] : -delta[e];
      } else {
        sum -= boundaryOffset[e]; // a_out
      }
      h = hn;
    } while (h != s);
    if (boundary) sum += boundaryOffset[om.edge_handle(s).idx()]; // a_in
    double quarter = 4.0 * sum / kTwoPi;
    int r = int(std::lround(quarter));
    TMESH_CHECK(std::abs(quarter - r) < 1e-6, "facet field index at vertex " << v << " is not a quarter-integer ("
                                                                              << quarter << " / 4)");
    q[v] = r;
  }
  return q;
}

CrossField computeCrossField(const Mesh& mesh, const Features& features, const CrossFieldOptions& options,
                             const ProgressCallback& progress) {
  checkCrossFieldInputs(features, options, mesh.numEdges());
  const std::string stage = "cross field";
  reportProgress(progress, stage, 0.0);
  FieldBuilder b(mesh, features, options, progress, stage);
  b.vertexFrames();
  b.edgeWeightsAndMasses();
  reportProgress(progress, stage, 0.1);
  b.constraints();
  b.components();
  b.solveField();
  reportProgress(progress, stage, 0.75);
  b.vertexDirections();
  b.facetField();
  reportProgress(progress, stage, 0.9);
  b.singularities();
  reportProgress(progress, stage, 1.0);
  return std::move(b.out);
}

} // namespace tmesh
