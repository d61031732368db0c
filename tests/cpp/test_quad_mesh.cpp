// Exact extraction of the integer-grid quad mesh: hand-made seamless parametrizations (flat grids with aligned and
// non-aligned boundaries, an L-shape with a concave corner, the torus with seams, the cube with 8 cones and rotated
// charts) and the invariants every extraction must satisfy.
#include "test_meshes.h"

#include "tmesh/quad_mesh.h"
#include "tmesh/tmesh.h"

#include <gtest/gtest.h>

#include <algorithm>
#include <chrono>
#include <ctime>
#include <cmath>
#include <map>
#include <random>
#include <set>

using namespace tmesh;

namespace {

Eigen::Vector2d rot90(const Eigen::Vector2d& p, int r) {
  Eigen::Vector2d q = p;
  for (int i = 0; i < ((r % 4) + 4) % 4; ++i) q = Eigen::Vector2d(-q.y(), q.x());
  return q;
}

/// Boundary edges only (what Features::isFeatureEdge holds without interior features), corners where the boundary
/// turns by more than 45 degrees.
Features boundaryFeatures(const Mesh& mesh) {
  Features ft;
  ft.isFeatureEdge.assign(mesh.numEdges(), 0);
  for (int e = 0; e < mesh.numEdges(); ++e) ft.isFeatureEdge[e] = mesh.om.is_boundary(mesh.om.edge_handle(e));
  ft.isFeatureCorner.assign(mesh.numVertices(), 0);
  for (int v = 0; v < mesh.numVertices(); ++v) {
    std::vector<Eigen::Vector3d> d;
    for (auto h : mesh.om.voh_range(mesh.om.vertex_handle(v)))
      if (ft.isFeatureEdge[mesh.om.edge_handle(h).idx()])
        d.push_back((mesh.V.row(mesh.om.to_vertex_handle(h).idx()) - mesh.V.row(v)).normalized().transpose());
    ft.isFeatureCorner[v] = d.size() == 2 && d[0].dot(d[1]) > std::cos(M_PI - M_PI / 4);
  }
  return ft;
}

/// Fills the transitions from per-corner uv: for each interior edge the rotation mapping A's edge vector to B's and
/// the (rounded) translation; cut where not the identity.
void transitionsFromUv(const Mesh& mesh, Parametrization& param) {
  const TriMesh& om = mesh.om;
  const int ne = mesh.numEdges();
  param.isCutEdge.assign(ne, 0);
  param.edgeRotation.assign(ne, 0);
  param.edgeTranslation = RowMatrixXd::Zero(ne, 2);
  auto uvAt = [&](int f, int v) -> Eigen::Vector2d { return param.uv.row(3 * f + cornerOf(mesh, f, v)).transpose(); };
  for (int e = 0; e < ne; ++e) {
    auto eh = om.edge_handle(e);
    if (om.is_boundary(eh)) continue;
    auto h0 = om.halfedge_handle(eh, 0), h1 = om.halfedge_handle(eh, 1);
    int A = om.face_handle(h0).idx(), B = om.face_handle(h1).idx();
    int p = om.from_vertex_handle(h0).idx(), q = om.to_vertex_handle(h0).idx();
    Eigen::Vector2d dA = uvAt(A, q) - uvAt(A, p), dB = uvAt(B, q) - uvAt(B, p);
    int best = 0;
    for (int r = 1; r < 4; ++r)
      if ((rot90(dA, r) - dB).norm() < (rot90(dA, best) - dB).norm()) best = r;
    Eigen::Vector2d t = uvAt(B, p) - rot90(uvAt(A, p), best);
    t = t.array().round().matrix();
    ASSERT_LT((rot90(uvAt(A, q), best) + t - uvAt(B, q)).norm(), 1e-6) << "edge " << e;
    param.edgeRotation[e] = best;
    param.edgeTranslation.row(e) = t.transpose();
    param.isCutEdge[e] = best != 0 || t.norm() > 0;
  }
}

/// Replaces each triangle's chart by R^m uv + t (random m, integer t): every edge becomes a seam, the quad mesh must
/// not change. Returns the per-face changes.
std::vector<std::pair<int, Eigen::Vector2d>> scrambleCharts(const Mesh& mesh, Parametrization& param, unsigned seed) {
  std::mt19937 rng(seed);
  std::vector<std::pair<int, Eigen::Vector2d>> change(mesh.numFaces());
  for (auto& c : change) c = {int(rng() % 4), Eigen::Vector2d(double(int(rng() % 21) - 10), double(int(rng() % 21) - 10))};
  for (int f = 0; f < mesh.numFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector2d p = param.uv.row(3 * f + k).transpose();
      param.uv.row(3 * f + k) = (rot90(p, change[f].first) + change[f].second).transpose();
    }
  transitionsFromUv(mesh, param);
  return change;
}

/// Planar [0, 1]^2 grid mesh of nx x ny squares (diagonals alternating), interior vertices jittered.
Mesh planarGrid(int nx, int ny, double jitter, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> uni(-1, 1);
  RowMatrixXd V((nx + 1) * (ny + 1), 3);
  for (int j = 0; j <= ny; ++j)
    for (int i = 0; i <= nx; ++i) {
      double x = double(i) / nx, y = double(j) / ny;
      if (i > 0 && i < nx && j > 0 && j < ny) x += jitter * uni(rng) / nx, y += jitter * uni(rng) / ny;
      V.row(j * (nx + 1) + i) << x, y, 0;
    }
  RowMatrixXi F(2 * nx * ny, 3);
  for (int j = 0; j < ny; ++j)
    for (int i = 0; i < nx; ++i) {
      int a = j * (nx + 1) + i, b = a + 1, c = a + nx + 2, d = a + nx + 1, t = 2 * (j * nx + i);
      if ((i + j) % 2) F.row(t) << a, b, c, F.row(t + 1) << a, c, d;
      else F.row(t) << a, b, d, F.row(t + 1) << b, c, d;
    }
  return buildMesh(V, F);
}

/// L-shaped planar mesh: [0, 2]^2 minus (1, 2]^2, n x n squares per unit.
Mesh lShape(int n) {
  std::map<std::pair<int, int>, int> index;
  std::vector<Eigen::Vector3d> pts;
  auto vid = [&](int i, int j) {
    auto it = index.find({i, j});
    if (it != index.end()) return it->second;
    pts.emplace_back(double(i) / n, double(j) / n, 0);
    return index[{i, j}] = int(pts.size()) - 1;
  };
  std::vector<Eigen::Vector3i> tris;
  for (int j = 0; j < 2 * n; ++j)
    for (int i = 0; i < 2 * n; ++i) {
      if (i >= n && j >= n) continue;
      int a = vid(i, j), b = vid(i + 1, j), c = vid(i + 1, j + 1), d = vid(i, j + 1);
      tris.emplace_back(a, b, c), tris.emplace_back(a, c, d);
    }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(i) = pts[i].transpose();
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(i) = tris[i].transpose();
  return buildMesh(V, F);
}

/// uv = (x * su + ou, y * sv + ov) on a planar mesh; no seams.
Parametrization planarParam(const Mesh& mesh, double su, double sv, double ou = 0, double ov = 0) {
  Parametrization param;
  param.uv.resize(3 * mesh.numFaces(), 2);
  for (int f = 0; f < mesh.numFaces(); ++f)
    for (int k = 0; k < 3; ++k) {
      const auto p = mesh.V.row(mesh.F(f, k));
      param.uv.row(3 * f + k) << p.x() * su + ou, p.y() * sv + ov;
    }
  transitionsFromUv(mesh, param);
  return param;
}

Mesh torusMeshShared() {
  if (tmesh::testing::sharedMeshesAvailable()) return tmesh::testing::loadShared("torus.obj");
  auto [V, F] = tmesh::testing::torusMesh(50, 40);
  return buildMesh(V, F);
}

/// u = phi n1 / (2 pi), v = theta n2 / (2 pi), unwrapped per triangle; seams where phi or theta wraps.
Parametrization torusParam(const Mesh& mesh, int n1, int n2, double R = 1.0) {
  Parametrization param;
  param.uv.resize(3 * mesh.numFaces(), 2);
  for (int f = 0; f < mesh.numFaces(); ++f) {
    double phi0 = 0, theta0 = 0;
    for (int k = 0; k < 3; ++k) {
      const auto p = mesh.V.row(mesh.F(f, k));
      double phi = std::atan2(p.y(), p.x());
      double theta = std::atan2(p.z(), std::hypot(p.x(), p.y()) - R);
      if (k == 0) phi0 = phi, theta0 = theta;
      while (phi - phi0 > M_PI) phi -= 2 * M_PI;
      while (phi - phi0 < -M_PI) phi += 2 * M_PI;
      while (theta - theta0 > M_PI) theta -= 2 * M_PI;
      while (theta - theta0 < -M_PI) theta += 2 * M_PI;
      param.uv.row(3 * f + k) << phi * n1 / (2 * M_PI), theta * n2 / (2 * M_PI);
    }
  }
  transitionsFromUv(mesh, param);
  return param;
}

Mesh cubeMeshShared() {
  if (tmesh::testing::sharedMeshesAvailable()) return tmesh::testing::loadShared("cube.obj");
  auto [V, F] = tmesh::testing::cubeMesh(13);
  return buildMesh(V, F);
}

/// Each cube side its own chart, s units per side (corners at integers), charts placed apart; seams on all cube
/// edges with rotations; the 8 corners are cones of index 1/4.
Parametrization cubeParam(const Mesh& mesh, int s) {
  Parametrization param;
  param.uv.resize(3 * mesh.numFaces(), 2);
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Eigen::Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    Eigen::Vector3d n = (b - a).cross(c - a).normalized();
    int ax = 0;
    n.cwiseAbs().maxCoeff(&ax);
    Eigen::Vector3d nn = Eigen::Vector3d::Zero();
    nn[ax] = n[ax] > 0 ? 1 : -1;
    Eigen::Vector3d e1 = Eigen::Vector3d::Unit((ax + 1) % 3), e2 = nn.cross(e1);
    int side = 2 * ax + (n[ax] > 0);
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d p = mesh.V.row(mesh.F(f, k));
      param.uv.row(3 * f + k) << (p.dot(e1) + 0.5) * s + side * (s + 7), (p.dot(e2) + 0.5) * s + 3 * side;
    }
  }
  transitionsFromUv(mesh, param);
  for (int v = 0; v < mesh.numVertices(); ++v)
    if ((mesh.V.row(v).cwiseAbs().array() > 0.499).all()) param.singularVertices.push_back(v);
  return param;
}


/// A flat-sector disk: k rhombi around a centre vertex, each an n x n grid with its own chart [0, units]^2; sector s's
/// v-axis is sector s+1's u-axis, so the centre is a cone of valence k (index (4 - k) / 4).
Mesh coneDisk(int k, int n) {
  std::map<std::tuple<int, int, int>, int> index;
  std::vector<Eigen::Vector3d> pts;
  auto dirOf = [&](int s) {
    double a = 2 * M_PI * s / k;
    return Eigen::Vector3d(std::cos(a), std::sin(a), 0.1 * std::sin(3.0 * a));
  };
  auto vid = [&](int s, int i, int j) {
    s %= k;
    if (i == 0 && j == 0) s = 0;
    else if (i == 0) s = (s + 1) % k, i = j, j = 0; // on the shared ray: owned by the next sector
    auto key = std::make_tuple(s, i, j);
    auto it = index.find(key);
    if (it != index.end()) return it->second;
    pts.push_back(double(i) / n * dirOf(s) + double(j) / n * dirOf(s + 1));
    return index[key] = int(pts.size()) - 1;
  };
  std::vector<Eigen::Vector3i> tris;
  for (int s = 0; s < k; ++s)
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i) {
        int a = vid(s, i, j), b = vid(s, i + 1, j), c = vid(s, i + 1, j + 1), d = vid(s, i, j + 1);
        if ((i + j) % 2) tris.emplace_back(a, b, c), tris.emplace_back(a, c, d);
        else tris.emplace_back(a, b, d), tris.emplace_back(b, c, d);
      }
  RowMatrixXd V(pts.size(), 3);
  for (size_t i = 0; i < pts.size(); ++i) V.row(i) = pts[i].transpose();
  RowMatrixXi F(tris.size(), 3);
  for (size_t i = 0; i < tris.size(); ++i) F.row(i) = tris[i].transpose();
  return buildMesh(V, F);
}

/// uv per sector: (i, j) / n * units in the sector's chart (the sector of a triangle from its first corner that is
/// off the shared rays).
Parametrization coneDiskParam(const Mesh& mesh, int k, int units, double offset = 0) {
  Parametrization param;
  param.uv.resize(3 * mesh.numFaces(), 2);
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Eigen::Vector3d c = (mesh.V.row(mesh.F(f, 0)) + mesh.V.row(mesh.F(f, 1)) + mesh.V.row(mesh.F(f, 2))) / 3;
    double a = std::atan2(c.y(), c.x());
    if (a < 0) a += 2 * M_PI;
    int s = int(a / (2 * M_PI / k)) % k;
    double a0 = 2 * M_PI * s / k, a1 = 2 * M_PI * (s + 1) / k;
    Eigen::Matrix2d B;
    B << std::cos(a0), std::cos(a1), std::sin(a0), std::sin(a1);
    for (int q = 0; q < 3; ++q) {
      Eigen::Vector2d xy(mesh.V(mesh.F(f, q), 0), mesh.V(mesh.F(f, q), 1));
      Eigen::Vector2d ij = B.inverse() * xy;
      param.uv.row(3 * f + q) = (ij * units).transpose().array() + offset;
    }
  }
  transitionsFromUv(mesh, param);
  return param;
}

struct Summary {
  int quads = 0, vertices = 0, euler = 0, boundarySides = 0, featureSides = 0;
  double area = 0;
  std::map<int, int> singularValences; // valence -> count
  int singularVertices = 0;
};

/// Checks the invariants every extraction must satisfy and returns counts for the test's own expectations.
Summary checkQuadMesh(const Mesh& mesh, const Parametrization& param, const QuadMesh& qm) {
  Summary sum;
  const int nq = int(qm.Q.rows()), nv = int(qm.V.rows());
  sum.quads = nq, sum.vertices = nv;
  EXPECT_EQ(qm.danglingIsoLines, 0);
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_EQ(qm.defectVertices, 0);
  // Topology: every side matched with at most one opposite side, consistently.
  std::set<std::pair<int, int>> undirected;
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) {
      int a = qm.Q(q, k), b = qm.Q(q, (k + 1) % 4);
      undirected.insert(std::minmax(a, b));
      int o = qm.adjacentQuad(q, k);
      if (o < 0) {
        ++sum.boundarySides;
        continue;
      }
      int os = qm.adjacentSide(q, k);
      EXPECT_EQ(qm.Q(o, os), b);
      EXPECT_EQ(qm.Q(o, (os + 1) % 4), a);
      EXPECT_EQ(qm.adjacentQuad(o, os), q);
      EXPECT_EQ(qm.sideIsFeature(q, k), qm.sideIsFeature(o, os)) << "quad " << q << " side " << k;
    }
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) sum.featureSides += qm.sideIsFeature(q, k);
  sum.euler = nv - int(undirected.size()) + nq;
  // Vertices on the surface.
  for (int v = 0; v < nv; ++v) {
    int f = qm.vertexFace[v];
    EXPECT_TRUE(f >= 0 && f < mesh.numFaces());
    Eigen::RowVector3d b = qm.vertexBary.row(v), x = Eigen::RowVector3d::Zero();
    EXPECT_GE(b.minCoeff(), -1e-12);
    EXPECT_NEAR(b.sum(), 1.0, 1e-12);
    for (int k = 0; k < 3; ++k) x += b[k] * mesh.V.row(mesh.F(f, k));
    EXPECT_LT((x - qm.V.row(v)).norm(), 1e-12);
  }
  // Area and orientation (quad normal agrees with the triangle holding its centre).
  int misoriented = 0;
  for (int q = 0; q < nq; ++q) {
    Eigen::Vector3d p[4];
    for (int k = 0; k < 4; ++k) p[k] = qm.V.row(qm.Q(q, k)).transpose();
    Eigen::Vector3d an = 0.5 * (p[2] - p[0]).cross(p[3] - p[1]);
    sum.area += an.norm();
    int f = qm.quadFace[q];
    Eigen::Vector3d a = mesh.V.row(mesh.F(f, 0)), b = mesh.V.row(mesh.F(f, 1)), c = mesh.V.row(mesh.F(f, 2));
    if (an.dot((b - a).cross(c - a)) <= 0) ++misoriented;
  }
  EXPECT_EQ(misoriented, 0);
  for (int v : qm.singularVertices) ++sum.singularValences[qm.vertexValence[v]];
  sum.singularVertices = int(qm.singularVertices.size());
  // Quad charts: the cell is in the chart of quadFace; every quad is referenced by the triangle holding its corners.
  EXPECT_EQ(int(qm.quadFace.size()), nq);
  for (int q = 0; q < nq; ++q) {
    EXPECT_TRUE(qm.quadFace[q] >= 0 && qm.quadFace[q] < mesh.numFaces());
    const auto& list = qm.triangleQuads[qm.quadFace[q]];
    EXPECT_TRUE(std::binary_search(list.begin(), list.end(), q)) << "quad " << q << " not listed by its quadFace";
    for (int k = 0; k < 4; ++k) {
      int v = qm.Q(q, k);
      if (qm.vertexBary.row(v).minCoeff() <= 1e-9) continue; // on an edge or a vertex: not necessarily overlapping
      const auto& l2 = qm.triangleQuads[qm.vertexFace[v]];
      EXPECT_TRUE(std::binary_search(l2.begin(), l2.end(), q)) << "quad " << q << " corner " << k;
    }
  }
  // Triangles: each has its quad; the corners in the quad frame are the triangle's uv up to a rotation and shift,
  // and the centroid falls in the unit square.
  for (int f = 0; f < mesh.numFaces(); ++f) {
    int q = qm.triangleQuad[f];
    EXPECT_GE(q, 0) << "triangle " << f;
    if (q < 0) continue;
    EXPECT_TRUE(std::binary_search(qm.triangleQuads[f].begin(), qm.triangleQuads[f].end(), q));
    Eigen::Vector2d l[3], u[3], cen = Eigen::Vector2d::Zero();
    for (int k = 0; k < 3; ++k) {
      l[k] = qm.triangleCornerInQuad.row(3 * f + k).transpose(), u[k] = param.uv.row(3 * f + k).transpose();
      cen += l[k] / 3;
    }
    EXPECT_TRUE(cen.x() >= -1e-9 && cen.x() <= 1 + 1e-9 && cen.y() >= -1e-9 && cen.y() <= 1 + 1e-9)
        << "triangle " << f << " centroid " << cen.transpose();
    int found = -1;
    for (int r = 0; r < 4; ++r)
      if ((rot90(u[1] - u[0], r) - (l[1] - l[0])).norm() < 1e-5 && (rot90(u[2] - u[0], r) - (l[2] - l[0])).norm() < 1e-5)
        found = r;
    EXPECT_GE(found, 0) << "triangle " << f << ": corners in the quad frame are not a rotated copy of its uv";
    if (found >= 0) {
      Eigen::Vector2d shift = l[0] - rot90(u[0], found);
      EXPECT_LT((shift - shift.array().round().matrix()).norm(), 1e-5) << "non-integer shift, triangle " << f;
    }
  }
  return sum;
}

/// Bilinear interpolation of the quad's corners at local (s, t): exact for a planar affine parametrization.
Eigen::Vector3d bilinear(const QuadMesh& qm, int q, const Eigen::Vector2d& st) {
  Eigen::Vector3d p[4];
  for (int k = 0; k < 4; ++k) p[k] = qm.V.row(qm.Q(q, k)).transpose();
  double s = st.x(), t = st.y();
  return (1 - s) * (1 - t) * p[0] + s * (1 - t) * p[1] + s * t * p[2] + (1 - s) * t * p[3];
}

/// On a planar mesh with uv = (x su, y sv): corner k of every quad is at (i, j) + offset k of its cell (the header's
/// convention), and the triangle corners in the quad frame map back to their 3D positions.
void checkPlanarConvention(const Mesh& mesh, const QuadMesh& qm, double su, double sv,
                           const std::vector<std::pair<int, Eigen::Vector2d>>* change = nullptr) {
  const int offs[4][2] = {{0, 0}, {1, 0}, {1, 1}, {0, 1}};
  int bad = 0;
  for (int q = 0; q < qm.Q.rows(); ++q) {
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector2d uv(qm.V(qm.Q(q, k), 0) * su, qm.V(qm.Q(q, k), 1) * sv);
      if (change) uv = rot90(uv, (*change)[qm.quadFace[q]].first) + (*change)[qm.quadFace[q]].second;
      Eigen::Vector2d expect(qm.quadCell(q, 0) + offs[k][0], qm.quadCell(q, 1) + offs[k][1]);
      if ((uv - expect).norm() > 1e-6) ++bad;
    }
  }
  EXPECT_EQ(bad, 0) << "quad corners off the header's convention";
  bad = 0;
  for (int f = 0; f < mesh.numFaces(); ++f) {
    int q = qm.triangleQuad[f];
    if (q < 0) continue;
    for (int k = 0; k < 3; ++k) {
      Eigen::Vector3d x = bilinear(qm, q, qm.triangleCornerInQuad.row(3 * f + k).transpose());
      if ((x - mesh.V.row(mesh.F(f, k)).transpose()).norm() > 1e-6) ++bad;
    }
  }
  EXPECT_EQ(bad, 0) << "triangleCornerInQuad does not reproduce the triangle corners";
}

} // namespace

TEST(QuadMesh, PlanarGridCrossingTriangles) {
  Mesh mesh = planarGrid(17, 13, 0.3, 1);
  const int nu = 23, nv = 19;
  Parametrization param = planarParam(mesh, nu, nv);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  Summary s = checkQuadMesh(mesh, param, qm);
  EXPECT_EQ(s.quads, nu * nv);
  EXPECT_EQ(s.vertices, (nu + 1) * (nv + 1));
  EXPECT_EQ(s.euler, 1);
  EXPECT_EQ(s.boundarySides, 2 * (nu + nv));
  EXPECT_EQ(s.featureSides, s.boundarySides); // only the boundary is a feature
  EXPECT_NEAR(s.area, 1.0, 1e-9);
  // Boundary corners have valence 1, nothing else is singular.
  EXPECT_EQ(s.singularValences.size(), 1u);
  EXPECT_EQ(s.singularValences[1], 4);
  checkPlanarConvention(mesh, qm, nu, nv);
}

TEST(QuadMesh, PlanarGridDegenerateAlignments) {
  // Mesh vertices on grid points, iso-lines along mesh edges, grid points and cell centres on diagonals.
  for (int scale : {1, 2, 3}) {
    Mesh mesh = planarGrid(8, 6, 0.0, 2);
    Parametrization param = planarParam(mesh, 8 * scale, 6 * scale);
    QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
    Summary s = checkQuadMesh(mesh, param, qm);
    EXPECT_EQ(s.quads, 48 * scale * scale) << "scale " << scale;
    EXPECT_EQ(s.euler, 1);
    EXPECT_NEAR(s.area, 1.0, 1e-9);
    EXPECT_EQ(s.featureSides, s.boundarySides);
    checkPlanarConvention(mesh, qm, 8 * scale, 6 * scale);
  }
}

TEST(QuadMesh, ScrambledChartsGiveTheSameMesh) {
  // Every triangle in its own rotated, translated chart: all edges are seams.
  Mesh mesh = planarGrid(9, 7, 0.35, 3);
  const int nu = 11, nv = 8;
  Parametrization param = planarParam(mesh, nu, nv);
  auto change = scrambleCharts(mesh, param, 7);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  Summary s = checkQuadMesh(mesh, param, qm);
  EXPECT_EQ(s.quads, nu * nv);
  EXPECT_EQ(s.euler, 1);
  EXPECT_NEAR(s.area, 1.0, 1e-9);
  EXPECT_EQ(s.featureSides, s.boundarySides);
  checkPlanarConvention(mesh, qm, nu, nv, &change);
}

TEST(QuadMesh, LShapeConcaveCorner) {
  Mesh mesh = lShape(5);
  const int n = 7; // units per unit length
  Parametrization param = planarParam(mesh, n, n);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  Summary s = checkQuadMesh(mesh, param, qm);
  EXPECT_EQ(s.quads, 3 * n * n);
  EXPECT_EQ(s.euler, 1);
  EXPECT_NEAR(s.area, 3.0, 1e-9);
  EXPECT_EQ(s.singularValences[1], 5); // convex corners
  EXPECT_EQ(s.singularValences[3], 1); // the concave corner
  checkPlanarConvention(mesh, qm, n, n);
}

/// Euler characteristic of the quad mesh, quads whose normal points down (planar meshes in z = 0), its area, and the
/// open sides that do not lie on the square [0, 1]^2's boundary.
struct PlanarCheck {
  int euler = 0, flipped = 0, openInside = 0;
  double area = 0;
};
PlanarCheck checkPlanarSquare(const QuadMesh& qm) {
  PlanarCheck c;
  std::set<std::pair<int, int>> undirected;
  auto onSquare = [&](int v) {
    const double x = qm.V(v, 0), y = qm.V(v, 1);
    return std::min({std::abs(x), std::abs(y), std::abs(1 - x), std::abs(1 - y)}) < 1e-12;
  };
  for (int q = 0; q < qm.Q.rows(); ++q) {
    for (int k = 0; k < 4; ++k) {
      const int a = qm.Q(q, k), b = qm.Q(q, (k + 1) % 4);
      undirected.insert(std::minmax(a, b));
      if (qm.adjacentQuad(q, k) < 0 && !(onSquare(a) && onSquare(b))) ++c.openInside;
    }
    Eigen::Vector3d p[4];
    for (int k = 0; k < 4; ++k) p[k] = qm.V.row(qm.Q(q, k)).transpose();
    const double z = 0.5 * (p[2] - p[0]).cross(p[3] - p[1]).z();
    c.flipped += z <= 0;
    c.area += z;
  }
  c.euler = int(qm.V.rows()) - int(undirected.size()) + int(qm.Q.rows());
  return c;
}

TEST(QuadMesh, BoundaryOffTheGridIsClosedWithARing) {
  // Every side of the square off the grid (the pipeline's parametrization puts boundaries on iso-lines, but it may
  // release some to stay fold-free): the cut cells around the whole boundary are one hole, a ring of quads between
  // the grid quads and points on the boundary closes it.
  Mesh mesh = planarGrid(10, 10, 0.3, 4);
  const int n = 9;
  Parametrization param = planarParam(mesh, n, n, 0.5, 0.25);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  EXPECT_GT(qm.danglingIsoLines, 0);
  EXPECT_LE(qm.danglingIsoLines, 4 * n + 4);
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_EQ(qm.filledHoles, 1);
  EXPECT_EQ(qm.Q.rows(), (n - 1) * (n - 1) + 4 * (n - 1));
  EXPECT_EQ(std::count(qm.isFilledQuad.begin(), qm.isFilledQuad.end(), 1), 4 * (n - 1));
  const PlanarCheck c = checkPlanarSquare(qm);
  EXPECT_EQ(c.euler, 1);
  EXPECT_EQ(c.flipped, 0);
  EXPECT_EQ(c.openInside, 0);  // the quad mesh reaches the boundary everywhere
  EXPECT_GT(c.area, 0.97);     // the square's corners need not be quad corners
  EXPECT_LT(c.area, 1 + 1e-9);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(qm.triangleQuad[f], 0) << "triangle " << f;
}

TEST(QuadMesh, StripCutByABoundaryOffTheGridIsFilled) {
  // u = 4.5 x: the right side off the grid, the others on it. The four cut cells are a hole from the boundary to the
  // boundary: 4 sides of grid quads and the boundary between their ends, which gets points at the square's two corners
  // and one between: filled with 3 quads, the square covered exactly.
  Mesh mesh = planarGrid(9, 8, 0.3, 5);
  Parametrization param = planarParam(mesh, 4.5, 4);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_EQ(qm.filledHoles, 1);
  EXPECT_EQ(qm.Q.rows(), 16 + 3);
  const PlanarCheck c = checkPlanarSquare(qm);
  EXPECT_EQ(c.euler, 1);
  EXPECT_EQ(c.flipped, 0);
  EXPECT_EQ(c.openInside, 0);
  EXPECT_NEAR(c.area, 1.0, 1e-12);
  // The filled quads' sides on the boundary are feature sides (the boundary), their chords are not.
  int boundarySides = 0, featureSides = 0;
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k)
      if (qm.adjacentQuad(q, k) < 0) ++boundarySides, featureSides += qm.sideIsFeature(q, k);
  EXPECT_EQ(featureSides, boundarySides);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(qm.triangleQuad[f], 0) << "triangle " << f;
  // The T-mesh takes the filled quads, and every triangle gets a patch.
  TMesh tm = buildInitialTMesh(qm);
  for (int q = 0; q < int(qm.Q.rows()); ++q) EXPECT_GE(tm.quadPatch[q].patch, 0) << "quad " << q;
  const TrianglePatchMap tp = mapTrianglesToPatches(qm, tm);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(tp.patch[f], 0) << "triangle " << f;
}

TEST(QuadMesh, TorusWithSeams) {
  Mesh mesh = torusMeshShared();
  for (auto [n1, n2] : {std::pair{37, 23}, std::pair{50, 40}, std::pair{100, 20}}) {
    Parametrization param = torusParam(mesh, n1, n2);
    QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
    Summary s = checkQuadMesh(mesh, param, qm);
    EXPECT_EQ(s.quads, n1 * n2) << n1 << " x " << n2;
    EXPECT_EQ(s.vertices, n1 * n2);
    EXPECT_EQ(s.euler, 0);
    EXPECT_EQ(s.boundarySides, 0);
    EXPECT_EQ(s.featureSides, 0);
    EXPECT_TRUE(qm.singularVertices.empty());
    EXPECT_NEAR(s.area / mesh.stats.area, 1.0, 0.01) << n1 << " x " << n2;
  }
}

TEST(QuadMesh, TorusScrambledCharts) {
  Mesh mesh = torusMeshShared();
  Parametrization param = torusParam(mesh, 31, 17);
  scrambleCharts(mesh, param, 11);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  Summary s = checkQuadMesh(mesh, param, qm);
  EXPECT_EQ(s.quads, 31 * 17);
  EXPECT_EQ(s.euler, 0);
  EXPECT_TRUE(qm.singularVertices.empty());
}

TEST(QuadMesh, CubeWithEightCones) {
  Mesh mesh = cubeMeshShared();
  Features ft = boundaryFeatures(mesh);
  for (int e = 0; e < mesh.numEdges(); ++e) ft.isFeatureEdge[e] = std::abs(dihedralAngle(mesh, e)) > 0.6;
  for (int s : {5, 13, 26}) {
    for (bool scramble : {false, true}) {
      Parametrization param = cubeParam(mesh, s);
      ASSERT_EQ(param.singularVertices.size(), 8u);
      if (scramble) scrambleCharts(mesh, param, 5 + s);
      QuadMesh qm = extractQuadMesh(mesh, param, ft);
      Summary sum = checkQuadMesh(mesh, param, qm);
      EXPECT_EQ(sum.quads, 6 * s * s) << "s = " << s;
      EXPECT_EQ(sum.euler, 2);
      EXPECT_NEAR(sum.area, 6.0, 1e-9);
      EXPECT_EQ(sum.featureSides, 24 * s); // 12 cube edges, s sides each, seen from both quads
      ASSERT_EQ(qm.singularVertices.size(), 8u);
      EXPECT_EQ(sum.singularValences[3], 8);
      for (int v : qm.singularVertices)
        EXPECT_GT(qm.V.row(v).cwiseAbs().minCoeff(), 0.5 - 1e-12) << "cone not at a cube corner";
    }
  }
}

TEST(QuadMesh, InconsistentInputIsRejected) {
  Mesh mesh = planarGrid(4, 4, 0.2, 5);
  {
    Parametrization param = planarParam(mesh, 4, 4);
    int e = 0;
    while (mesh.om.is_boundary(mesh.om.edge_handle(e))) ++e;
    param.edgeTranslation(e, 0) = 0.5;
    tmesh::testing::expectInvalid([&] { extractQuadMesh(mesh, param, boundaryFeatures(mesh)); }, "is not integer");
  }
  {
    Parametrization param = planarParam(mesh, 4, 4);
    param.uv(3 * 5 + 1, 0) += 0.1; // one corner disagrees with the (identity) transitions
    tmesh::testing::expectInvalid([&] { extractQuadMesh(mesh, param, boundaryFeatures(mesh)); }, "does not satisfy");
  }
  {
    Parametrization param = planarParam(mesh, 4, -4); // every triangle flipped: all left out, no quad
    const QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
    EXPECT_EQ(qm.maskedTriangles, mesh.numFaces());
    EXPECT_EQ(qm.Q.rows(), 0);
  }
}

/// The quads make a disk (Euler characteristic 1) whose open sides all lie on the boundary.
void expectDiskOpenOnlyOnTheBoundary(const QuadMesh& qm) {
  std::set<std::pair<int, int>> undirected;
  int open = 0, openOnBoundary = 0;
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) {
      undirected.insert(std::minmax(qm.Q(q, k), qm.Q(q, (k + 1) % 4)));
      if (qm.adjacentQuad(q, k) < 0) ++open, openOnBoundary += qm.sideIsFeature(q, k);
    }
  EXPECT_EQ(int(qm.V.rows()) - int(undirected.size()) + int(qm.Q.rows()), 1);
  EXPECT_EQ(openOnBoundary, open);
}

TEST(QuadMesh, FlippedTrianglesAreLeftOutAndTheirHoleIsClosed) {
  // A fold in an otherwise exact grid: one interior vertex moved 1.3 units across its neighbours flips some of its
  // triangles. They are left out of the grid; the cells around them are a hole, closed with quads (a disk); every
  // triangle gets a quad, and every triangle's corners in its quad are counter-clockwise.
  Mesh mesh = planarGrid(12, 12, 0.2, 7);
  Parametrization param = planarParam(mesh, 6, 6);
  const int v = 6 * 13 + 6;
  for (int f = 0; f < mesh.numFaces(); ++f)
    for (int k = 0; k < 3; ++k)
      if (mesh.F(f, k) == v) param.uv(3 * f + k, 0) += 1.3;
  const int flipped = countFlippedTriangles(mesh, param.uv);
  ASSERT_GT(flipped, 0);
  const QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  EXPECT_EQ(qm.maskedTriangles, flipped);
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_GE(qm.filledHoles, 1);
  EXPECT_GT(qm.Q.rows(), 36 - 9);
  expectDiskOpenOnlyOnTheBoundary(qm);
  double area = 0;
  for (int f = 0; f < mesh.numFaces(); ++f) {
    EXPECT_GE(qm.triangleQuad[f], 0) << "triangle " << f;
    const Eigen::RowVector2d a = qm.triangleCornerInQuad.row(3 * f), b = qm.triangleCornerInQuad.row(3 * f + 1),
                             c = qm.triangleCornerInQuad.row(3 * f + 2);
    EXPECT_GT((b - a).x() * (c - a).y() - (b - a).y() * (c - a).x(), 0) << "triangle " << f;
  }
  for (int q = 0; q < qm.Q.rows(); ++q) {
    const Eigen::RowVector3d p0 = qm.V.row(qm.Q(q, 0)), p1 = qm.V.row(qm.Q(q, 1)), p2 = qm.V.row(qm.Q(q, 2)),
                             p3 = qm.V.row(qm.Q(q, 3));
    area += 0.5 * ((p2 - p0).cross(p3 - p1)).z();
  }
  EXPECT_NEAR(area, 1.0, 1e-9); // the quads cover the unit square once, counter-clockwise
}

TEST(QuadMesh, ConeDiskValences) {
  for (int k : {3, 5, 6}) {
    Mesh mesh = coneDisk(k, 6);
    const int units = 7;
    Parametrization param = coneDiskParam(mesh, k, units);
    QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
    Summary s = checkQuadMesh(mesh, param, qm);
    EXPECT_EQ(s.quads, k * units * units) << "k = " << k;
    EXPECT_EQ(s.euler, 1);
    EXPECT_NEAR(s.area, mesh.stats.area, 1e-9);
    EXPECT_EQ(s.singularValences[1], k);  // the outer corners
    EXPECT_EQ(s.singularValences[k], 1);  // the cone (valence 4 - quarter index)
    EXPECT_EQ(s.singularVertices, k + 1);
  }
}

TEST(QuadMesh, BranchPointDefectIsSurvived) {
  // 8 sectors of 90 degrees: a vertex of 720 degrees with trivial holonomy, at uv (0.5, 0.5) (a defect the
  // parametrization must not produce; here also the boundary is off the grid). Extraction must not fail, must stay
  // manifold, and closes the holes around the defect and along the boundary with quads: a disk.
  Mesh mesh = coneDisk(8, 4);
  Parametrization param = coneDiskParam(mesh, 8, 5, 0.5);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  EXPECT_EQ(qm.defectVertices, 1);
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_GE(qm.filledHoles, 1);
  EXPECT_GT(qm.Q.rows(), 8 * 4 * 4 - 8 * 4); // most interior cells survive
  expectDiskOpenOnlyOnTheBoundary(qm);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(qm.triangleQuad[f], 0) << "triangle " << f;
}

TEST(QuadMesh, BranchPointOnTheGridIsAVertexOfValenceEight) {
  // The same 720-degree vertex at an integer uv (what snapBranchVertices makes of a fold the attempt chain cannot
  // remove): every cell is a quad, the vertex has 8 of them, and offGridBranchVertices reports it only off the grid.
  Mesh mesh = coneDisk(8, 4);
  const Eigen::VectorXi trivial = Eigen::VectorXi::Zero(mesh.numVertices());
  const Parametrization off = coneDiskParam(mesh, 8, 5, 0.5);
  const std::vector<int> reported = offGridBranchVertices(mesh, off.uv, trivial);
  ASSERT_EQ(reported.size(), 1u);
  EXPECT_NEAR(mesh.V.row(reported[0]).norm(), 0, 1e-12); // the centre
  const Parametrization on = coneDiskParam(mesh, 8, 5);
  EXPECT_TRUE(offGridBranchVertices(mesh, on.uv, trivial).empty());
  QuadMesh qm = extractQuadMesh(mesh, on, boundaryFeatures(mesh));
  EXPECT_EQ(qm.defectVertices, 0);
  EXPECT_EQ(qm.droppedCells, 0);
  Summary s = checkQuadMesh(mesh, on, qm);
  EXPECT_EQ(s.quads, 8 * 5 * 5);
  EXPECT_EQ(s.singularValences[8], 1);
  EXPECT_NEAR(s.area, mesh.stats.area, 1e-9);
}

TEST(QuadMesh, BranchPointInACellIsFilledWithQuads) {
  // The 720-degree vertex moved inside a cell, the boundary on the grid: the cell around it is covered twice and its
  // face walk closes after 8 half-edges. It is filled with 3 quads (4 corners of valence 5: the index -1 of the branch
  // point) and nothing is dropped; every triangle is in a quad and the T-mesh takes the quads.
  Mesh mesh = coneDisk(8, 4);
  Parametrization param = coneDiskParam(mesh, 8, 5);
  const Eigen::Vector2d delta(0.3, 0.2); // the centre in sector 0's chart; sector s's chart is turned by -90 s degrees
  for (int f = 0; f < mesh.numFaces(); ++f) {
    Eigen::Vector3d c = (mesh.V.row(mesh.F(f, 0)) + mesh.V.row(mesh.F(f, 1)) + mesh.V.row(mesh.F(f, 2))) / 3;
    double a = std::atan2(c.y(), c.x());
    if (a < 0) a += 2 * M_PI;
    const int s = int(a / (2 * M_PI / 8)) % 8;
    for (int q = 0; q < 3; ++q)
      if (mesh.V.row(mesh.F(f, q)).norm() < 1e-12) param.uv.row(3 * f + q) = rot90(delta, -s).transpose();
  }
  transitionsFromUv(mesh, param);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  EXPECT_EQ(qm.defectVertices, 1);
  EXPECT_EQ(qm.danglingIsoLines, 0);
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_EQ(qm.filledCells, 1);
  const int nq = int(qm.Q.rows());
  EXPECT_EQ(nq, 8 * 5 * 5 - 2 + 3);
  ASSERT_EQ(qm.isFilledQuad.size(), size_t(nq));
  EXPECT_EQ(std::count(qm.isFilledQuad.begin(), qm.isFilledQuad.end(), 1), 3);
  // A disk whose only open sides are the 80 of its boundary.
  std::set<std::pair<int, int>> undirected;
  int open = 0, openOnBoundary = 0, flipped = 0;
  for (int q = 0; q < nq; ++q) {
    for (int k = 0; k < 4; ++k) {
      undirected.insert(std::minmax(qm.Q(q, k), qm.Q(q, (k + 1) % 4)));
      if (qm.adjacentQuad(q, k) < 0) ++open, openOnBoundary += qm.sideIsFeature(q, k);
    }
    Eigen::Vector3d p[4];
    for (int k = 0; k < 4; ++k) p[k] = qm.V.row(qm.Q(q, k)).transpose();
    flipped += (p[2] - p[0]).cross(p[3] - p[1]).z() <= 0;
  }
  EXPECT_EQ(open, 80);
  EXPECT_EQ(openOnBoundary, 80);
  EXPECT_EQ(flipped, 0);
  EXPECT_EQ(int(qm.V.rows()) - int(undirected.size()) + nq, 1);
  int valence5 = 0;
  for (int v : qm.singularVertices) valence5 += qm.vertexValence[v] == 5;
  EXPECT_EQ(valence5, 4);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(qm.triangleQuad[f], 0) << "triangle " << f;
  TMesh tm = buildInitialTMesh(qm);
  ASSERT_EQ(int(tm.quadPatch.size()), nq);
  for (int q = 0; q < nq; ++q) EXPECT_GE(tm.quadPatch[q].patch, 0) << "quad " << q;
  const TrianglePatchMap tp = mapTrianglesToPatches(qm, tm);
  for (int f = 0; f < mesh.numFaces(); ++f) EXPECT_GE(tp.patch[f], 0) << "triangle " << f;
}

TEST(QuadMesh, CoarseGridManyTrianglesPerQuad) {
  Mesh mesh = torusMeshShared();
  Parametrization param = torusParam(mesh, 7, 3);
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  Summary s = checkQuadMesh(mesh, param, qm);
  EXPECT_EQ(s.quads, 21);
  EXPECT_EQ(s.euler, 0);
  size_t listed = 0;
  for (const auto& l : qm.triangleQuads) listed += l.size();
  EXPECT_LT(listed, size_t(2 * mesh.numFaces())); // most triangles inside one quad
}

TEST(QuadMesh, ProgressAndCancel) {
  Mesh mesh = torusMeshShared();
  Parametrization param = torusParam(mesh, 40, 20);
  double last = -1;
  bool monotone = true;
  extractQuadMesh(mesh, param, boundaryFeatures(mesh), [&](std::string_view, double fr) {
    monotone = monotone && fr >= last;
    last = fr;
    return true;
  });
  EXPECT_TRUE(monotone);
  EXPECT_EQ(last, 1.0);
  EXPECT_THROW(extractQuadMesh(mesh, param, boundaryFeatures(mesh), [](std::string_view, double) { return false; }),
               Cancelled);
}

TEST(QuadMesh, Torus40kGivesEveryGridQuad) { // its speed: the benchmark, not a wall-clock limit here
  Mesh mesh = torusMeshShared();
  Parametrization param = torusParam(mesh, 280, 140);
  auto t0 = std::chrono::steady_clock::now();
  std::clock_t c0 = std::clock();
  QuadMesh qm = extractQuadMesh(mesh, param, boundaryFeatures(mesh));
  double cpu = double(std::clock() - c0) / CLOCKS_PER_SEC;
  double sec = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_EQ(qm.Q.rows(), 280 * 140);
  RecordProperty("seconds", std::to_string(sec));
  std::printf("[ timing ] torus 280 x 140 = %d quads extracted in %.3f s wall, %.3f s cpu\n", int(qm.Q.rows()), sec,
              cpu);
}
