// Tests of the T-mesh stage (Myles et al. 2010, Sections 5.1, 5.2) on synthetic fine quad meshes.
#include "tmesh/pipeline.h"
#include "test_meshes.h"
#include "tmesh/optimization.h"
#include "tmesh/surface_fit.h"
#include "tmesh/tmesh.h"

#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <limits>
#include <map>
#include <set>

using namespace tmesh;

namespace {

/// Subdivides every quad of a coarse quad mesh (CCW corners) into n x n fine quads; vertices on coarse edges are
/// shared. Positions are bilinear in the coarse quads. Adjacency is filled by computeQuadTopology; sideIsFeature
/// marks the boundary sides; two triangles per fine quad fill the triangle fields.
QuadMesh subdivide(const std::vector<Eigen::Vector3d>& cv, const std::vector<std::array<int, 4>>& cq, int n) {
  std::vector<Eigen::Vector3d> pos = cv;
  std::map<std::pair<int, int>, std::vector<int>> edgeVerts; // (a, b) a < b -> interior vertices from a to b
  auto edgeVertex = [&](int a, int b, int i) {               // i in 0..n along a -> b
    if (i == 0) return a;
    if (i == n) return b;
    const bool flip = a > b;
    auto key = flip ? std::make_pair(b, a) : std::make_pair(a, b);
    auto it = edgeVerts.find(key);
    if (it == edgeVerts.end()) {
      std::vector<int> ids;
      for (int k = 1; k < n; ++k) {
        double t = double(k) / n;
        pos.push_back((1 - t) * cv[key.first] + t * cv[key.second]);
        ids.push_back(int(pos.size()) - 1);
      }
      it = edgeVerts.emplace(key, ids).first;
    }
    return flip ? it->second[n - i - 1] : it->second[i - 1];
  };
  std::vector<std::array<int, 4>> fq;
  for (const auto& c : cq) {
    std::vector<int> grid((n + 1) * (n + 1));
    for (int j = 0; j <= n; ++j)
      for (int i = 0; i <= n; ++i) {
        int id;
        if (j == 0)
          id = edgeVertex(c[0], c[1], i);
        else if (i == n)
          id = edgeVertex(c[1], c[2], j);
        else if (j == n)
          id = edgeVertex(c[3], c[2], i);
        else if (i == 0)
          id = edgeVertex(c[0], c[3], j);
        else {
          double u = double(i) / n, v = double(j) / n;
          pos.push_back((1 - u) * (1 - v) * cv[c[0]] + u * (1 - v) * cv[c[1]] + u * v * cv[c[2]] +
                        (1 - u) * v * cv[c[3]]);
          id = int(pos.size()) - 1;
        }
        grid[j * (n + 1) + i] = id;
      }
    for (int j = 0; j < n; ++j)
      for (int i = 0; i < n; ++i)
        fq.push_back({grid[j * (n + 1) + i], grid[j * (n + 1) + i + 1], grid[(j + 1) * (n + 1) + i + 1],
                      grid[(j + 1) * (n + 1) + i]});
  }
  QuadMesh qm;
  qm.V.resize(pos.size(), 3);
  for (size_t i = 0; i < pos.size(); ++i)
    qm.V.row(i) = pos[i].transpose();
  qm.Q.resize(fq.size(), 4);
  for (size_t i = 0; i < fq.size(); ++i)
    for (int k = 0; k < 4; ++k)
      qm.Q(i, k) = fq[i][k];
  computeQuadTopology(qm);
  qm.sideIsFeature = RowMatrixXi::Zero(qm.Q.rows(), 4);
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k)
      if (qm.adjacentQuad(q, k) < 0) qm.sideIsFeature(q, k) = 1;
  const int nf = 2 * int(qm.Q.rows());
  qm.triangleQuad.resize(nf);
  qm.triangleCornerInQuad.resize(3 * nf, 2);
  const double tri[2][3][2] = {{{0, 0}, {1, 0}, {1, 1}}, {{0, 0}, {1, 1}, {0, 1}}};
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int h = 0; h < 2; ++h) {
      const int f = 2 * q + h;
      qm.triangleQuad[f] = q;
      for (int k = 0; k < 3; ++k)
        qm.triangleCornerInQuad.row(3 * f + k) << tri[h][k][0], tri[h][k][1];
    }
  return qm;
}

QuadMesh cubeMesh(int n) {
  std::vector<Eigen::Vector3d> v;
  for (int i = 0; i < 8; ++i)
    v.emplace_back(i & 1, (i >> 1) & 1, (i >> 2) & 1);
  // Outward CCW faces of the unit cube (vertex i = (x, y, z) bits).
  std::vector<std::array<int, 4>> f = {{0, 2, 3, 1}, {4, 5, 7, 6}, {0, 1, 5, 4},
                                       {2, 6, 7, 3}, {0, 4, 6, 2}, {1, 3, 7, 5}};
  return subdivide(v, f, n);
}

QuadMesh torusMesh(int cu, int cv, int n) {
  std::vector<Eigen::Vector3d> v;
  for (int j = 0; j < cv; ++j)
    for (int i = 0; i < cu; ++i) {
      double a = 2 * M_PI * i / cu, b = 2 * M_PI * j / cv;
      v.emplace_back((2 + std::cos(b)) * std::cos(a), (2 + std::cos(b)) * std::sin(a), std::sin(b));
    }
  std::vector<std::array<int, 4>> f;
  for (int j = 0; j < cv; ++j)
    for (int i = 0; i < cu; ++i)
      f.push_back({j * cu + i, j * cu + (i + 1) % cu, ((j + 1) % cv) * cu + (i + 1) % cu, ((j + 1) % cv) * cu + i});
  return subdivide(v, f, n);
}

/// Planar grid of coarse unit squares; `cells` lists the (i, j) of the coarse squares present.
QuadMesh planarMesh(const std::vector<std::pair<int, int>>& cells, int n) {
  std::map<std::pair<int, int>, int> id;
  std::vector<Eigen::Vector3d> v;
  auto vert = [&](int i, int j) {
    auto it = id.find({i, j});
    if (it != id.end()) return it->second;
    v.emplace_back(i, j, 0);
    return id[{i, j}] = int(v.size()) - 1;
  };
  std::vector<std::array<int, 4>> f;
  for (auto [i, j] : cells)
    f.push_back({vert(i, j), vert(i + 1, j), vert(i + 1, j + 1), vert(i, j + 1)});
  return subdivide(v, f, n);
}

/// Disk made of five n x n grids around a valence-5 centre.
QuadMesh fiveGridsMesh(int n) {
  std::vector<Eigen::Vector3d> v{Eigen::Vector3d(0, 0, 0)};
  for (int i = 0; i < 5; ++i) {
    double a = 2 * M_PI * i / 5, b = 2 * M_PI * (i + 0.5) / 5;
    v.emplace_back(std::cos(a), std::sin(a), 0);
    v.emplace_back(1.6 * std::cos(b), 1.6 * std::sin(b), 0);
  }
  std::vector<std::array<int, 4>> f;
  for (int i = 0; i < 5; ++i)
    f.push_back({0, 1 + 2 * i, 2 + 2 * i, 1 + 2 * ((i + 1) % 5)});
  return subdivide(v, f, n);
}

/// Icosahedron, each triangle split into three quads (valence 5 at the 12 vertices, 3 at the 20 face centres),
/// each quad then into n x n.
QuadMesh icosahedronMesh(int n) {
  const double p = (1 + std::sqrt(5.0)) / 2;
  std::vector<Eigen::Vector3d> v = {{-1, p, 0},  {1, p, 0},  {-1, -p, 0}, {1, -p, 0}, {0, -1, p},  {0, 1, p},
                                    {0, -1, -p}, {0, 1, -p}, {p, 0, -1},  {p, 0, 1},  {-p, 0, -1}, {-p, 0, 1}};
  std::vector<std::array<int, 3>> t = {{0, 11, 5}, {0, 5, 1},  {0, 1, 7},   {0, 7, 10}, {0, 10, 11},
                                       {1, 5, 9},  {5, 11, 4}, {11, 10, 2}, {10, 7, 6}, {7, 1, 8},
                                       {3, 9, 4},  {3, 4, 2},  {3, 2, 6},   {3, 6, 8},  {3, 8, 9},
                                       {4, 9, 5},  {2, 4, 11}, {6, 2, 10},  {8, 6, 7},  {9, 8, 1}};
  std::map<std::pair<int, int>, int> mid;
  auto midpoint = [&](int a, int b) {
    auto key = std::make_pair(std::min(a, b), std::max(a, b));
    auto it = mid.find(key);
    if (it != mid.end()) return it->second;
    v.push_back(0.5 * (v[a] + v[b]));
    return mid[key] = int(v.size()) - 1;
  };
  std::vector<std::array<int, 4>> f;
  for (auto tr : t) {
    v.push_back((v[tr[0]] + v[tr[1]] + v[tr[2]]) / 3.0);
    const int c = int(v.size()) - 1;
    for (int k = 0; k < 3; ++k) {
      int a = tr[k], b = tr[(k + 1) % 3], prev = tr[(k + 2) % 3];
      f.push_back({a, midpoint(a, b), c, midpoint(prev, a)});
    }
  }
  return subdivide(v, f, n);
}

void expectValid(const QuadMesh& qm, const TMesh& tm, bool featureFree = true) {
  if (std::getenv("TMESH_TEST_VERBOSE")) std::cerr << tmeshJson(tm)["stats"].dump() << "\n";
  EXPECT_EQ(validateTMesh(qm, tm), "");
  int area = 0;
  for (const auto& p : tm.patches)
    area += p.length * p.width;
  EXPECT_EQ(area, qm.Q.rows());
  int tj = 0;
  for (const auto& v : tm.vertices)
    tj += v.type == TVertexType::TJoint;
  EXPECT_EQ(tj, tm.stats.tJoints);
  // At most one hole per k-gonal cell corner (Section 5.2); without singularities there is one initial hole per
  // region bounded by features.
  if (featureFree) EXPECT_LE(tm.stats.holes, std::max(tm.stats.expectedSplitCells, 1));
  // Patch-local coordinates are consistent: every fine vertex of a patch gets one (s, t) from all its quads.
  for (size_t p = 0; p < tm.patches.size(); ++p) {
    std::map<int, std::pair<int, int>> st;
    for (int q : tm.patches[p].quads) {
      const auto& a = tm.quadPatch[q];
      const int cs[4] = {0, 1, 1, 0}, ct[4] = {0, 0, 1, 1};
      for (int c = 0; c < 4; ++c) {
        const int k = ((c - a.rotation) % 4 + 4) % 4;
        std::pair<int, int> x{a.s + cs[k], a.t + ct[k]};
        auto [it, inserted] = st.emplace(qm.Q(q, c), x);
        // A vertex may appear twice only if the patch touches itself at a corner; otherwise (s, t) must agree.
        if (!inserted) EXPECT_EQ(it->second, x) << "patch " << p << " vertex " << qm.Q(q, c);
      }
    }
  }
}

/// Cyclically shifts the corners of every quad by a pseudo-random amount (so the charts of neighbouring quads are
/// rotated against each other) and recomputes the adjacency.
QuadMesh rotateCorners(QuadMesh qm, unsigned seed) {
  RowMatrixXi Q = qm.Q;
  RowMatrixXi feat = qm.sideIsFeature;
  for (int q = 0; q < Q.rows(); ++q) {
    seed = seed * 1103515245u + 12345u;
    const int r = int((seed >> 16) % 4);
    for (int k = 0; k < 4; ++k) {
      qm.Q(q, k) = Q(q, (k + r) % 4);
      qm.sideIsFeature(q, k) = feat(q, (k + r) % 4);
    }
  }
  computeQuadTopology(qm);
  return qm;
}

int countSingular(const QuadMesh& qm) {
  return int(qm.singularVertices.size());
}

} // namespace

TEST(TMesh, CubeEvenGivesTwentyFourQuadsWithoutHoles) {
  QuadMesh qm = cubeMesh(4);
  ASSERT_EQ(countSingular(qm), 8);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  EXPECT_EQ(tm.stats.seeds, 8);
  EXPECT_EQ(tm.stats.expectedSplitCells, 24);
  EXPECT_EQ(tm.stats.holes, 0);
  EXPECT_EQ(tm.stats.initialCells, 8);
  // Sum over singularities of (4 - quarter index) = 8 * 3 quads after splitting; all vertices are crosses or
  // valence-3 corners, so no T-joint remains and regularization changes nothing. Merging them into the 6 faces is
  // the job of the optimization (Section 5.3), not of the initial construction.
  EXPECT_EQ(tm.stats.splitCells, 24);
  EXPECT_EQ(tm.stats.patches, 24);
  EXPECT_EQ(tm.stats.tJoints, 0);
  EXPECT_EQ(tm.stats.extraordinary, 8);
  for (const auto& p : tm.patches) {
    EXPECT_EQ(p.length, 2);
    EXPECT_EQ(p.width, 2);
  }
}

TEST(TMesh, CubeOddIsValid) {
  for (int n : {3, 5, 7}) {
    QuadMesh qm = cubeMesh(n);
    TMesh tm = buildInitialTMesh(qm);
    expectValid(qm, tm);
    EXPECT_EQ(tm.stats.extraordinary, 8) << n;
    EXPECT_LE(tm.stats.holes, 24) << n;
    EXPECT_LE(tm.stats.tJoints, tm.stats.tJointsBeforeRegularization) << n;
  }
}

TEST(TMesh, CubeWithFeatureEdges) {
  QuadMesh qm = cubeMesh(6);
  // Mark the cube edges (sides between fine quads of different coarse faces) as features.
  const int per = 36;
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) {
      int n = qm.adjacentQuad(q, k);
      if (n >= 0 && n / per != q / per) qm.sideIsFeature(q, k) = 1;
    }
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm, false);
  EXPECT_EQ(tm.stats.patches, 24);
  EXPECT_EQ(tm.stats.holes, 0);
}

TEST(TMesh, TorusWithoutSingularities) {
  QuadMesh qm = torusMesh(4, 3, 3);
  ASSERT_EQ(countSingular(qm), 0);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  EXPECT_EQ(tm.stats.seeds, 0);
  EXPECT_EQ(tm.stats.extraordinary, 0);
  EXPECT_GE(tm.stats.patches, 4); // a face is never glued to itself
  // Euler characteristic of the T-mesh as a cell complex: V - E + F = 0 on a torus.
  EXPECT_EQ(tm.stats.vertices - tm.stats.edges + tm.stats.patches, 0);
}

TEST(TMesh, RectangleIsOnePatch) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}}, 4);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  ASSERT_EQ(tm.stats.patches, 1);
  const auto& p = tm.patches[0];
  EXPECT_EQ(std::min(p.length, p.width), 8);
  EXPECT_EQ(std::max(p.length, p.width), 12);
  EXPECT_DOUBLE_EQ(p.aspect, 1.5);
  EXPECT_EQ(p.boundaryLoop.size(), 4u);
  EXPECT_EQ(tm.stats.vertices, 4);
  EXPECT_EQ(tm.stats.vertices - tm.stats.edges + tm.stats.patches, 1);
}

TEST(TMesh, LShapeSplitsAtTheConcaveCorner) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {0, 1}}, 5);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  EXPECT_EQ(tm.stats.seeds, 1);
  EXPECT_EQ(tm.stats.expectedSplitCells, 3);
  EXPECT_EQ(tm.stats.patches, 3);
  EXPECT_EQ(tm.stats.tJoints, 0);
}

TEST(TMesh, FeatureLinesAreNeverCrossed) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}}, 4); // 12 x 8 fine quads
  // Feature along x = 5 over the full height and along y = 4 for x in [0, 5]: quads are identified by their centre.
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector3d a = qm.V.row(qm.Q(q, k)), b = qm.V.row(qm.Q(q, (k + 1) % 4));
      Eigen::Vector3d m = 0.5 * (a + b) * 4.0; // fine units
      if (std::abs(a.x() - b.x()) < 1e-9 && std::abs(m.x() - 5) < 1e-9) qm.sideIsFeature(q, k) = 1;
      if (std::abs(a.y() - b.y()) < 1e-9 && std::abs(m.y() - 4) < 1e-9 && m.x() < 5) qm.sideIsFeature(q, k) = 1;
    }
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm, false);   // validateTMesh rejects feature sides inside patches
  EXPECT_EQ(tm.stats.holes, 3); // the three regions cut out by the features
  EXPECT_EQ(tm.stats.patches, 3);
}

TEST(TMesh, ValenceFiveDisk) {
  QuadMesh qm = fiveGridsMesh(4);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  EXPECT_EQ(tm.stats.extraordinary, 1);
  EXPECT_EQ(tm.stats.expectedSplitCells, 5);
  EXPECT_EQ(tm.stats.holes, 0);
  EXPECT_EQ(tm.stats.patches, 5);
}

TEST(TMesh, SingleCellGrowsUntilTheNextSingularity) {
  // Section 6: a cube corner's cell grown alone covers its three faces (it stops where the next strip would take
  // the neighbouring corners inside); the five-grid disk's centre cell stops at the boundary. The layout is unchanged.
  for (int n : {3, 4}) {
    QuadMesh qm = cubeMesh(n);
    PatchLayout layout(qm);
    int corner = -1;
    for (int v : qm.singularVertices)
      if (qm.vertexValence[v] == 3) corner = v;
    ASSERT_GE(corner, 0);
    const LayoutFace cell = expandSingleCell(layout, corner);
    ASSERT_EQ(cell.sectorFrames.size(), 3u);
    EXPECT_EQ(cell.extent, std::vector<int>(3, n));
    for (int l : layout.label()) EXPECT_EQ(l, -1);
    EXPECT_TRUE(layout.faces().empty());
  }
  QuadMesh disk = fiveGridsMesh(4);
  PatchLayout layout(disk);
  int centre = -1;
  for (int v = 0; v < disk.V.rows(); ++v)
    if (!layout.vertexOnBoundary(v) && disk.vertexValence[v] == 5) centre = v;
  ASSERT_GE(centre, 0);
  const LayoutFace cell = expandSingleCell(layout, centre);
  EXPECT_EQ(cell.extent, std::vector<int>(5, 4));
}

TEST(TMesh, IcosahedronQuadSplit) {
  for (int n : {2, 3}) {
    QuadMesh qm = icosahedronMesh(n);
    ASSERT_EQ(countSingular(qm), 32);
    TMesh tm = buildInitialTMesh(qm);
    expectValid(qm, tm);
    EXPECT_EQ(tm.stats.extraordinary, 32);
    EXPECT_EQ(tm.stats.expectedSplitCells, 12 * 5 + 20 * 3);
    EXPECT_LE(tm.stats.holes, 120);
    if (tm.stats.holes == 0) EXPECT_EQ(tm.stats.splitCells, 120) << n;
    EXPECT_EQ(tm.stats.vertices - tm.stats.edges + tm.stats.patches, 2) << n;
  }
}

TEST(TMesh, AttachedSetsAndMoves) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}}, 3); // 6 x 3 fine quads
  PatchLayout L(qm);
  std::vector<int> left, right;
  for (int q = 0; q < qm.Q.rows(); ++q)
    (q < 9 ? left : right).push_back(q); // coarse square 0 is quads 0..8
  LayoutFace r;
  r.kind = FaceKind::Rect;
  const int a = L.addFace(r, left), b = L.addFace(r, right);
  ASSERT_TRUE(L.validateAll());
  // Right side of quad 2 (local (2, 0), side 1 = +u) is on the line between the faces.
  FineEdge e{2, 1};
  ASSERT_TRUE(L.isTBoundary(e.quad, e.side));
  EdgeSet A = L.attachedSet(e, false);
  EXPECT_EQ(A.edges.size(), 3u);
  EXPECT_FALSE(A.closed);
  EXPECT_EQ(L.maxMoveDistance(A, 10), 2); // b keeps one column
  EXPECT_EQ(L.faces()[b].size, 9);        // maxMoveDistance leaves the layout unchanged
  EXPECT_TRUE(L.moveEdgeSet(A, 2));
  EXPECT_EQ(L.faces()[a].size, 15);
  EXPECT_EQ(L.faces()[b].size, 3);
  EXPECT_TRUE(L.validateAll());
  EXPECT_FALSE(L.moveEdgeSet(A, 1)); // would collapse b
  EXPECT_EQ(L.faces()[b].size, 3);
  // A hole in front of the left face, with a feature on the line x = 4 across it: the left face can grow to the
  // feature (one step) but never sweep over it.
  QuadMesh qf = qm;
  for (int j = 0; j < 3; ++j) {
    qf.sideIsFeature(9 + 3 * j, 1) = 1;
    qf.sideIsFeature(10 + 3 * j, 3) = 1;
  }
  PatchLayout L2(qf);
  L2.addFace(r, left);
  EdgeSet B = L2.attachedSet({2, 1}, false);
  ASSERT_EQ(B.edges.size(), 3u);
  EXPECT_EQ(L2.maxMoveDistance(B, 10), 1);
  EXPECT_FALSE(L2.moveEdgeSet(B, 2));
  EXPECT_EQ(L2.faces()[0].size, 9);
  EXPECT_TRUE(L2.moveEdgeSet(B, 1));
  EXPECT_EQ(L2.faces()[0].size, 12);
}

/// Edge moves check only the rows they change for faces whose rectangle is known (PatchLayout::stepRect); the
/// rectangle each move records must be exactly the one a full validation finds (origin frame, length, width), also
/// across the cube's edges, where the fine quads' frames turn.
TEST(TMesh, MovesRecordTheRectanglesAFullValidationFinds) {
  QuadMesh qm = cubeMesh(4);
  PatchLayout L(qm);
  LayoutFace r;
  r.kind = FaceKind::Rect;
  for (int c = 0; c < 6; ++c) {
    std::vector<int> quads;
    for (int k = 0; k < 16; ++k) quads.push_back(16 * c + k);
    L.addFace(r, quads);
  }
  ASSERT_TRUE(L.validateAll());
  auto recordedMatchFull = [&]() {
    for (int g = 0; g < int(L.faces().size()); ++g) {
      if (!L.faces()[g].alive || L.faces()[g].size == 0) continue;
      const LayoutFace before = L.faces()[g];
      if (!L.validateFace(g)) return false;
      const LayoutFace& after = L.faces()[g];
      if (after.origin != before.origin || after.length != before.length || after.width != before.width) return false;
    }
    return true;
  };
  int moves = 0, tJointChanges = 0;
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int side = 0; side < 4; ++side) {
      if (!L.isTBoundary(q, side)) continue;
      const size_t start = L.mark();
      const int tJoints = L.countTJoints();
      EdgeSet set = L.attachedSet({q, side}, true);
      for (int d = 0; d < 3 && L.moveEdgeSet(set, 1); ++d) {
        ++moves;
        EXPECT_TRUE(recordedMatchFull()) << "quad " << q << " side " << side << " after " << d + 1 << " steps";
        // The regularization's local count of the change (the layout must stay as it is).
        const size_t logged = L.mark();
        EXPECT_EQ(L.tJointChangeSince(start), L.countTJoints() - tJoints) << "quad " << q << " side " << side;
        EXPECT_EQ(L.mark(), logged);
        tJointChanges += L.countTJoints() != tJoints;
      }
      L.rollback(start);
      ASSERT_TRUE(L.validateAll());
    }
  EXPECT_GT(moves, 48);
  EXPECT_GT(tJointChanges, 0);
}

TEST(TMesh, GrownCellsValidateAsTheFullCheck) {
  // Grow the cell of one singularity strip by strip (round robin over its edges, as the cell expansion does) and
  // compare every incremental check with a full validation of the same labelling, accepted and rejected strips.
  int rejected = 0;
  for (const QuadMesh& qm : {cubeMesh(5), icosahedronMesh(4)}) {
    ASSERT_FALSE(qm.singularVertices.empty());
    const int v = qm.singularVertices.front();
    PatchLayout L(qm);
    const LayoutFace expanded = expandSingleCell(L, v);
    const int k = int(expanded.sectorFrames.size());
    ASSERT_GE(k, 3);
    LayoutFace seed;
    seed.kind = FaceKind::Cell;
    seed.seedVertex = v;
    seed.sectorFrames = expanded.sectorFrames;
    seed.extent.assign(k, 1);
    std::vector<int> ring;
    for (const auto& fr : seed.sectorFrames) ring.push_back(fr[0]);
    const int id = L.addFace(seed, ring);
    ASSERT_TRUE(L.validateFace(id));
    std::vector<char> active(k, 1);
    int accepted = 0;
    for (bool grew = true; grew;) {
      grew = false;
      for (int j = 0; j < k; ++j) {
        if (!active[j]) continue;
        const std::vector<int> a = L.faces()[id].extent;
        std::vector<int> strip;
        bool ok = true;
        std::array<int, 2> fr = L.faces()[id].sectorFrames[j]; // sector j: column x = a_j
        for (int i = 0; i < a[j] && ok; ++i) ok = L.step(fr, 0);
        for (int y = 0; y < a[(j + 1) % k] && ok; ++y) {
          if (y > 0) ok = L.step(fr, 1);
          if (ok) strip.push_back(fr[0]);
        }
        const int jp = (j + k - 1) % k; // sector j - 1: row y = a_j
        fr = L.faces()[id].sectorFrames[jp];
        for (int i = 0; i < a[j] && ok; ++i) ok = L.step(fr, 1);
        for (int x = 0; x < a[jp] && ok; ++x) {
          if (x > 0) ok = L.step(fr, 0);
          if (ok) strip.push_back(fr[0]);
        }
        std::vector<int> sorted = strip;
        std::sort(sorted.begin(), sorted.end());
        ok = ok && std::adjacent_find(sorted.begin(), sorted.end()) == sorted.end();
        for (int q : strip) ok = ok && L.label()[q] < 0;
        if (!ok) {
          active[j] = 0;
          continue;
        }
        const size_t pos = L.mark();
        for (int q : strip) L.setLabel(q, id);
        PatchLayout full = L, wrongSeparatrix = L;
        const bool expected = full.validateFace(id);
        EXPECT_EQ(wrongSeparatrix.validateGrownCell(id, (j + 1) % k, strip), expected)
            << "a wrong separatrix falls back to the full check";
        const bool got = L.validateGrownCell(id, j, strip);
        ASSERT_EQ(got, expected) << "separatrix " << j << " at extents " << ::testing::PrintToString(a);
        if (got) {
          EXPECT_EQ(L.faces()[id].extent, full.faces()[id].extent);
          ++accepted;
          grew = true;
        } else {
          L.rollback(pos);
          ASSERT_TRUE(L.validateFace(id));
          active[j] = 0;
          ++rejected;
        }
      }
    }
    EXPECT_GT(accepted, k);
    EXPECT_EQ(L.faces()[id].extent, expanded.extent);
  }
  EXPECT_GT(rejected, 0); // strips that stay on hole quads but make the cell invalid (a singularity swept)
}

TEST(TMesh, RegularAttachmentContinuesThroughCrosses) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {0, 1}, {1, 1}}, 2); // four 2 x 2 squares meeting at a cross
  PatchLayout L(qm);
  LayoutFace r;
  r.kind = FaceKind::Rect;
  for (int c = 0; c < 4; ++c) {
    std::vector<int> qs;
    for (int i = 0; i < 4; ++i)
      qs.push_back(4 * c + i);
    L.addFace(r, qs);
  }
  ASSERT_TRUE(L.validateAll());
  FineEdge e{1, 1};                                    // right side of quad 1 of square (0, 0): on the line x = 2
  EXPECT_EQ(L.attachedSet(e, false).edges.size(), 2u); // stops at the cross
  EXPECT_EQ(L.attachedSet(e, true).edges.size(), 4u);  // continues through the regular vertex
  EXPECT_EQ(L.countTJoints(), 0);
  TMesh tm = tmeshFromLayout(L);
  EXPECT_EQ(validateTMesh(qm, tm), "");
  EXPECT_EQ(tm.stats.patches, 4);
  // Union-find version on the T-mesh: the same distinction.
  int p = tm.quadPatch[1].patch;
  int side = -1;
  for (int k = 0; k < 4; ++k)
    for (int eid : tm.patches[p].sides[k])
      for (auto f : tm.edges[eid].fineEdges)
        if ((f.quad == 1 && f.side == 1) || (f.quad == qm.adjacentQuad(1, 1) && f.side == qm.adjacentSide(1, 1)))
          side = k;
  ASSERT_GE(side, 0);
  EXPECT_EQ(attachedTEdges(qm, tm, p, side, false).size(), 2u);
  EXPECT_EQ(attachedTEdges(qm, tm, p, side, true).size(), 4u);
}

TEST(TMesh, RegularizationRemovesOppositeStemTJoints) {
  QuadMesh qm = planarMesh({{0, 0}}, 6); // 6 x 6 fine quads, quad (i, j) = 6 j + i
  PatchLayout L(qm);
  LayoutFace r;
  r.kind = FaceKind::Rect;
  std::vector<int> f[4];
  for (int j = 0; j < 6; ++j)
    for (int i = 0; i < 6; ++i) {
      int id = j < 3 ? (i < 4 ? 0 : 1) : (i < 2 ? 2 : 3); // stems at x = 4 below and x = 2 above
      f[id].push_back(6 * j + i);
    }
  for (auto& qs : f)
    L.addFace(r, qs);
  ASSERT_TRUE(L.validateAll());
  EXPECT_EQ(L.countTJoints(), 2);
  EXPECT_EQ(regularizeLayout(L), 1);
  EXPECT_EQ(L.countTJoints(), 0);
  std::string why;
  EXPECT_TRUE(L.validateAll(&why)) << why;
  TMesh tm = tmeshFromLayout(L);
  EXPECT_EQ(validateTMesh(qm, tm), "");
  for (const auto& p : tm.patches)
    EXPECT_EQ(p.length * p.width, 9);
}

TEST(TMesh, TriangleMapAndWriters) {
  QuadMesh qm = cubeMesh(4);
  TMesh tm = buildInitialTMesh(qm);
  TrianglePatchMap map = mapTrianglesToPatches(qm, tm);
  ASSERT_EQ(map.patch.size(), qm.triangleQuad.size());
  for (int f = 0; f < map.patch.size(); ++f) {
    const int q = qm.triangleQuad[f];
    EXPECT_EQ(map.patch[f], tm.quadPatch[q].patch);
    const auto& P = tm.patches[map.patch[f]];
    for (int k = 0; k < 3; ++k) {
      const double s = map.st(3 * f + k, 0), t = map.st(3 * f + k, 1);
      EXPECT_GE(s, 0);
      EXPECT_LE(s, P.length);
      EXPECT_GE(t, 0);
      EXPECT_LE(t, P.width);
    }
    // Corner 0 of both triangles is quad corner 0: its (s, t) is the patch-local position of that quad corner.
    const auto& a = tm.quadPatch[q];
    const int cs[4] = {0, 1, 1, 0}, ct[4] = {0, 0, 1, 1};
    const int kk = ((0 - a.rotation) % 4 + 4) % 4;
    EXPECT_DOUBLE_EQ(map.st(3 * f, 0), a.s + cs[kk]);
    EXPECT_DOUBLE_EQ(map.st(3 * f, 1), a.t + ct[kk]);
  }
  const auto dir = std::filesystem::temp_directory_path() / "tmesh_test_writers";
  std::filesystem::create_directories(dir);
  writePatchesObj(qm, tm, (dir / "patches.obj").string());
  writeTMeshObj(tm, (dir / "tmesh.obj").string());
  int groups = 0, faces = 0, tfaces = 0, tverts = 0;
  std::string line;
  std::ifstream in((dir / "patches.obj").string());
  while (std::getline(in, line)) {
    groups += line.rfind("g patch_", 0) == 0;
    faces += line.rfind("f ", 0) == 0;
  }
  std::ifstream in2((dir / "tmesh.obj").string());
  while (std::getline(in2, line)) {
    tverts += line.rfind("v ", 0) == 0;
    tfaces += line.rfind("f ", 0) == 0;
  }
  EXPECT_EQ(groups, tm.stats.patches);
  EXPECT_EQ(faces, qm.Q.rows());
  EXPECT_EQ(tverts, tm.stats.vertices);
  EXPECT_EQ(tfaces, tm.stats.patches);
  auto j = tmeshJson(tm);
  EXPECT_EQ(j["patches"].size(), size_t(tm.stats.patches));
  EXPECT_EQ(j["vertices"].size(), size_t(tm.stats.vertices));
  EXPECT_EQ(j["patches"][0]["L"].get<int>() * j["patches"][0]["W"].get<int>(), int(j["patches"][0]["quads"].size()));
  std::filesystem::remove_all(dir);
}

TEST(TMesh, RotatedChartsAndCloseSingularities) {
  {
    QuadMesh qm = rotateCorners(cubeMesh(4), 7);
    TMesh tm = buildInitialTMesh(qm);
    expectValid(qm, tm);
    EXPECT_EQ(tm.stats.patches, 24);
    EXPECT_EQ(tm.stats.tJoints, 0);
  }
  for (unsigned seed : {1u, 2u, 3u}) {
    for (const QuadMesh& base : {cubeMesh(5), icosahedronMesh(3), planarMesh({{0, 0}, {1, 0}, {0, 1}}, 3),
                                 fiveGridsMesh(3), torusMesh(4, 3, 2)}) {
      QuadMesh qm = rotateCorners(base, seed);
      TMesh tm = buildInitialTMesh(qm);
      expectValid(qm, tm);
    }
  }
  // Singularities one fine edge apart: the one-rings overlap, the later seed is left to the hole filling.
  QuadMesh qm = icosahedronMesh(1);
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm);
  EXPECT_GT(tm.stats.seedsSkipped, 0);
  EXPECT_EQ(tm.stats.extraordinary, 32);
}

TEST(TMesh, HolesFromBlockedCellsAreClosedOrFilled) {
  // Cube 6 x 6 x 6 with two short feature segments on face 0 (quads 6 j + i) on the line y = 1: over column 2 and
  // column 3. They stop the cells of the corners (0, 0) and (6, 0) at x = 2 and x = 4, which leaves hole regions
  // between them (on face 0 and across the cube edge), split by the features.
  QuadMesh qm = cubeMesh(6);
  for (int i : {2, 3}) {
    qm.sideIsFeature(i, 2) = 1;     // top of (i, 0)
    qm.sideIsFeature(6 + i, 0) = 1; // bottom of (i, 1)
  }
  TMesh tm = buildInitialTMesh(qm);
  expectValid(qm, tm, false);
  // Two holes (2 x 2 on face 0 and 2 x 4 across the cube edge); both are closed by moving the attached sets of two
  // opposite sides, so the count of quads stays sum (4 - quarter index) = 24.
  EXPECT_EQ(tm.stats.holes, 2);
  EXPECT_EQ(tm.stats.holesClosed, 2);
  EXPECT_EQ(tm.stats.additionalCells, 0);
  EXPECT_EQ(tm.stats.patches, 24);
  EXPECT_EQ(tm.stats.extraordinary, 8);
  // Without hole closing every hole becomes an additional cell.
  TMeshOptions noClose;
  noClose.closeHoles = false;
  TMesh tm2 = buildInitialTMesh(qm, noClose);
  expectValid(qm, tm2, false);
  EXPECT_EQ(tm2.stats.holesClosed, 0);
  EXPECT_EQ(tm2.stats.additionalCells, 2);
  EXPECT_EQ(tm2.stats.patches, 26);
}


// ---- T-mesh optimization (Section 5.3) ----
namespace {

double boundingDiagonalOf(const QuadMesh& qm) {
  return (qm.V.colwise().maxCoeff() - qm.V.colwise().minCoeff()).norm();
}

/// The energy of Section 5.3 recomputed from the patches (L, W, aspect, patchGeometricError), independently of the
/// optimizer's own bookkeeping.
double energyOf(const QuadMesh& qm, const TMesh& tm, const OptimizationOptions& o) {
  auto pen = [&](double ratio) {
    const double t = ratio - 1;
    return t > 0 ? 1 + o.penaltyWeight * t * t * t : 1.0;
  };
  const double diag = boundingDiagonalOf(qm);
  double area = 0; // of the fine quads
  for (int q = 0; q < qm.Q.rows(); ++q) {
    Eigen::Vector3d c[4];
    for (int k = 0; k < 4; ++k) c[k] = qm.V.row(qm.Q(q, k)).transpose();
    area += 0.5 * ((c[1] - c[0]).cross(c[2] - c[0]).norm() + (c[2] - c[0]).cross(c[3] - c[0]).norm());
  }
  const double quadSize = area / double(qm.Q.rows());
  double e = 0;
  for (int p = 0; p < int(tm.patches.size()); ++p) {
    const auto& P = tm.patches[p];
    double x = 1.0 / P.length + 1.0 / P.width;
    if (o.maxAspect > 0) x *= pen(P.aspect / o.maxAspect);
    if (o.maxError > 0) x *= pen(patchGeometricError(qm, tm, p, diag) / o.maxError);
    if (o.maxPatchArea > 0) x *= pen(double(P.quads.size()) * quadSize / o.maxPatchArea);
    e += x;
  }
  return e;
}

OptimizationResult optimizeChecked(const QuadMesh& qm, const TMesh& initial, const OptimizationOptions& o = {},
                                   bool featureFree = true) {
  OptimizationResult r = optimizeTMesh(qm, initial, o);
  expectValid(qm, r.tmesh, featureFree);
  EXPECT_NEAR(r.stats.energyBefore, energyOf(qm, initial, o), 1e-9 * r.stats.energyBefore);
  EXPECT_NEAR(r.stats.energyAfter, energyOf(qm, r.tmesh, o), 1e-9 * r.stats.energyBefore);
  EXPECT_LE(r.stats.energyAfter, r.stats.energyBefore);
  EXPECT_EQ(r.stats.rejected, 0) << "the trials' checks let an invalid operation through";
  EXPECT_EQ(r.stats.patchesBefore, int(initial.patches.size()));
  EXPECT_EQ(r.stats.patchesAfter, int(r.tmesh.patches.size()));
  return r;
}

} // namespace

/// Marks the fine sides on the 12 edges of the unit cube as features.
void markCubeEdges(QuadMesh& qm) {
  auto onEdge = [](const Eigen::Vector3d& p) {
    int n = 0;
    for (int k = 0; k < 3; ++k) n += std::abs(p(k)) < 1e-12 || std::abs(p(k) - 1) < 1e-12;
    return n >= 2;
  };
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k)
      qm.sideIsFeature(q, k) = onEdge(qm.V.row(qm.Q(q, k)).transpose()) && onEdge(qm.V.row(qm.Q(q, (k + 1) % 4)).transpose());
}

TEST(Optimize, CubeWithSharpEdgesBecomesSixFaces) {
  for (bool rotated : {false, true}) {
    QuadMesh qm = cubeMesh(4);
    markCubeEdges(qm);
    if (rotated) qm = rotateCorners(qm, 7); // charts rotated against each other: same result
    TMesh tm = buildInitialTMesh(qm);
    ASSERT_EQ(tm.stats.patches, 24);
    OptimizationResult r = optimizeChecked(qm, tm, {}, false);
    EXPECT_EQ(r.tmesh.stats.patches, 6) << "rotated " << rotated;
    EXPECT_EQ(r.tmesh.stats.tJoints, 0);
    EXPECT_EQ(r.tmesh.stats.extraordinary, 8);
    for (const auto& p : r.tmesh.patches) {
      EXPECT_EQ(p.length, 4);
      EXPECT_EQ(p.width, 4);
    }
    EXPECT_EQ(r.stats.extensions, 12); // per cube face: 2 x 2 -> 2 x 4 (one vanishes), then across both (two vanish)
    EXPECT_EQ(r.stats.refinements, 0);
    EXPECT_NEAR(r.stats.energyAfter, 6 * 0.5, 1e-12);
    EXPECT_EQ(r.tmesh.stats.vertices - r.tmesh.stats.edges + r.tmesh.stats.patches, 2);
  }
}

TEST(Optimize, SmoothCubeWrapsTwoStrips) {
  // Without sharp edges nothing stops patches at the cube's edges: the lowest energy under the aspect bound 4 is the
  // "tennis ball", two 12 x 4 strips around three faces each (energy 2 (1/12 + 1/4) instead of 6 (1/4 + 1/4)).
  QuadMesh qm = cubeMesh(4);
  TMesh tm = buildInitialTMesh(qm);
  OptimizationResult r = optimizeChecked(qm, tm);
  EXPECT_EQ(r.tmesh.stats.patches, 2);
  for (const auto& p : r.tmesh.patches) EXPECT_EQ(std::minmax(p.length, p.width), std::minmax(4, 12));
  EXPECT_NEAR(r.stats.energyAfter, 2 * (1.0 / 12 + 0.25), 1e-12);
  EXPECT_EQ(r.tmesh.stats.vertices - r.tmesh.stats.edges + r.tmesh.stats.patches, 2);
  // With the bound at 2 the strips are not allowed (aspect 3).
  OptimizationOptions o;
  o.maxAspect = 2;
  OptimizationResult r2 = optimizeChecked(qm, tm, o);
  for (const auto& p : r2.tmesh.patches) EXPECT_LE(p.aspect, 2.0);
  EXPECT_GT(r2.tmesh.stats.patches, 2);
}

TEST(Optimize, OddCubesStayValidAndImprove) {
  for (int n : {3, 5}) {
    QuadMesh qm = cubeMesh(n);
    TMesh tm = buildInitialTMesh(qm);
    OptimizationResult r = optimizeChecked(qm, tm);
    EXPECT_LT(r.stats.energyAfter, r.stats.energyBefore) << n;
    EXPECT_LT(r.tmesh.stats.patches, tm.stats.patches) << n;
    EXPECT_EQ(r.tmesh.stats.vertices - r.tmesh.stats.edges + r.tmesh.stats.patches, 2) << n;
  }
}

TEST(Optimize, SinglePatchIsLeftAlone) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}}, 4);
  TMesh tm = buildInitialTMesh(qm);
  OptimizationResult r = optimizeChecked(qm, tm);
  EXPECT_EQ(r.tmesh.stats.patches, 1);
  EXPECT_EQ(r.stats.extensions + r.stats.refinements + r.stats.relocations, 0);
}

TEST(Optimize, AspectBoundSplitsLongPatches) {
  // A 24 x 4 strip: aspect 6. Under a bound of 2 with a strong penalty it is refined until every patch is within it.
  std::vector<std::pair<int, int>> cells;
  for (int i = 0; i < 6; ++i) cells.push_back({i, 0});
  QuadMesh qm = planarMesh(cells, 4);
  TMesh tm = buildInitialTMesh(qm);
  ASSERT_EQ(tm.stats.patches, 1);
  OptimizationOptions o;
  o.maxAspect = 2;
  OptimizationResult r = optimizeChecked(qm, tm, o);
  EXPECT_GT(r.stats.refinements, 0);
  for (const auto& p : r.tmesh.patches) EXPECT_LE(p.aspect, 2.0 + 1e-12);
  // Without the bound the strip stays one patch.
  o.maxAspect = 0;
  EXPECT_EQ(optimizeChecked(qm, tm, o).tmesh.stats.patches, 1);
}

TEST(Optimize, PatchAreaBoundSplitsLargePatches) {
  // A 6 x 1 strip of unit cells, 4 x 4 fine quads each (quads of side 1/4). Without bounds one patch; an area bound
  // of 0.5 keeps every patch within 8 quads, one of 1 within 16 (the longest side the aspect bound's).
  std::vector<std::pair<int, int>> cells;
  for (int i = 0; i < 6; ++i) cells.push_back({i, 0});
  QuadMesh qm = planarMesh(cells, 4);
  TMesh tm = buildInitialTMesh(qm);
  OptimizationOptions o;
  o.maxAspect = 0;
  ASSERT_EQ(optimizeChecked(qm, tm, o).tmesh.stats.patches, 1);
  o.maxPatchArea = 1.0;
  OptimizationResult unit = optimizeChecked(qm, tm, o);
  for (const auto& p : unit.tmesh.patches) EXPECT_LE(p.quads.size(), 16u);
  EXPECT_GE(unit.tmesh.stats.patches, 6);
  o.maxPatchArea = 0.5;
  OptimizationResult byArea = optimizeChecked(qm, tm, o);
  for (const auto& p : byArea.tmesh.patches) EXPECT_LE(p.quads.size(), 8u);
  EXPECT_GE(byArea.tmesh.stats.patches, 12);
  EXPECT_LE(byArea.stats.largestPatch, 0.5 + 1e-12);
  EXPECT_EQ(byArea.stats.maxPatchArea, 0.5);
}

TEST(Optimize, TargetPatchesGivesAtMostTheCountAskedForAndCloseToIt) {
  // The smooth cube's lowest energy is two strips; a target asks for more, as near square as the aspect bound
  // wants: at most the target and within 15% of it (the bound is rescaled, then bisected, from above).
  QuadMesh qm = cubeMesh(8);
  TMesh tm = buildInitialTMesh(qm);
  for (int target : {12, 24, 48}) {
    OptimizationOptions o;
    o.targetPatches = target;
    OptimizationResult r = optimizeTMesh(qm, tm, o);
    expectValid(qm, r.tmesh, true);
    EXPECT_LE(r.tmesh.stats.patches, target);
    EXPECT_GE(double(r.tmesh.stats.patches), 0.85 * target) << target;
    EXPECT_GE(r.stats.targetRounds, 1);
    EXPECT_GT(r.stats.maxPatchArea, 0);
  }
  // A target below what the layout needs leaves the layout of no target.
  OptimizationOptions few;
  few.targetPatches = 1;
  EXPECT_EQ(optimizeTMesh(qm, tm, few).tmesh.stats.patches, optimizeTMesh(qm, tm).tmesh.stats.patches);
  OptimizationOptions bad;
  bad.targetPatches = -1;
  tmesh::testing::expectInvalid([&] { optimizeTMesh(qm, tm, bad); }, "targetPatches");
  bad = {};
  bad.maxPatchArea = -1;
  tmesh::testing::expectInvalid([&] { optimizeTMesh(qm, tm, bad); }, "maxPatchArea");
}

TEST(Optimize, FeatureLinesStayPatchBoundaries) {
  QuadMesh qm = planarMesh({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}}, 4);
  for (int q = 0; q < qm.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) {
      Eigen::Vector3d a = qm.V.row(qm.Q(q, k)), b = qm.V.row(qm.Q(q, (k + 1) % 4));
      Eigen::Vector3d m = 0.5 * (a + b) * 4.0;
      if (std::abs(a.x() - b.x()) < 1e-9 && std::abs(m.x() - 5) < 1e-9) qm.sideIsFeature(q, k) = 1;
      if (std::abs(a.y() - b.y()) < 1e-9 && std::abs(m.y() - 4) < 1e-9 && m.x() < 5) qm.sideIsFeature(q, k) = 1;
    }
  TMesh tm = buildInitialTMesh(qm);
  OptimizationResult r = optimizeChecked(qm, tm, {}, false); // validateTMesh rejects feature sides inside patches
  EXPECT_GE(r.tmesh.stats.patches, 3);
}

TEST(Optimize, GeometricErrorOfFlatAndCurvedPatches) {
  // Flat: bilinear samples of a plane lie on straight Bezier curves.
  QuadMesh flat = planarMesh({{0, 0}, {1, 0}, {0, 1}, {1, 1}}, 4);
  TMesh tf = buildInitialTMesh(flat);
  ASSERT_EQ(tf.stats.patches, 1);
  EXPECT_LT(patchGeometricError(flat, tf, 0, 1.0), 1e-12);
  // Torus (vertices on the smooth torus): long patches around the tube are far from a cubic network; the error
  // bound refines them.
  QuadMesh torus = torusMesh(32, 16, 1);
  TMesh tt = buildInitialTMesh(torus);
  OptimizationOptions off;
  OptimizationResult r0 = optimizeChecked(torus, tt, off);
  const double diag = boundingDiagonalOf(torus);
  double worst = 0;
  for (int p = 0; p < int(r0.tmesh.patches.size()); ++p)
    worst = std::max(worst, patchGeometricError(torus, r0.tmesh, p, diag));
  EXPECT_GT(worst, 0.002);
  OptimizationOptions bounded;
  bounded.maxError = worst / 4;
  OptimizationResult r1 = optimizeChecked(torus, tt, bounded);
  EXPECT_GT(r1.tmesh.stats.patches, r0.tmesh.stats.patches);
  ASSERT_EQ(r1.patchError.size(), r1.tmesh.patches.size());
  EXPECT_LE(r1.stats.maxError, bounded.maxError * 1.1);

  EXPECT_LT(r1.stats.maxError, worst);
}

TEST(Optimize, OperationsCanBeSwitchedOffAndOptionsAreChecked) {
  QuadMesh qm = cubeMesh(4);
  TMesh tm = buildInitialTMesh(qm);
  OptimizationOptions none;
  none.refine = none.extend = none.relocate = false;
  OptimizationResult r = optimizeChecked(qm, tm, none);
  EXPECT_EQ(r.tmesh.stats.patches, 24);
  EXPECT_DOUBLE_EQ(r.stats.energyAfter, r.stats.energyBefore);
  OptimizationOptions bad;
  bad.maxAspect = 0.5;
  tmesh::testing::expectInvalid([&] { optimizeTMesh(qm, tm, bad); }, "maxAspect");
  bad = {};
  bad.penaltyWeight = -1;
  tmesh::testing::expectInvalid([&] { optimizeTMesh(qm, tm, bad); }, "penaltyWeight");
  TMesh other = buildInitialTMesh(cubeMesh(2));
  tmesh::testing::expectInvalid([&] { optimizeTMesh(qm, other); }, "quads");
}


// ---- surface fit ----
namespace {

/// Euler characteristic of a quad mesh given as faces.
long quadEuler(const RowMatrixXd& V, const RowMatrixXi& Q) {
  std::set<std::pair<int, int>> edges;
  for (int f = 0; f < Q.rows(); ++f)
    for (int k = 0; k < 4; ++k) {
      const int a = Q(f, k), b = Q(f, (k + 1) % 4);
      edges.insert({std::min(a, b), std::max(a, b)});
    }
  return long(V.rows()) - long(edges.size()) + long(Q.rows());
}

void expectPreview(const SurfaceFit& fit, const TMesh& tm, int level, long euler) {
  long expected = 0;
  ASSERT_EQ(fit.controlFacePatch.size(), fit.controlFaces.size());
  std::set<int> patches(fit.controlFacePatch.begin(), fit.controlFacePatch.end());
  EXPECT_EQ(patches.size(), tm.patches.size()); // every patch has control polygons
  for (const auto& face : fit.controlFaces) {
    const long n = long(face.size());
    expected += (n == 4 ? 4 : n) * (1L << (2 * (level - 1)));
  }
  EXPECT_EQ(fit.previewQ.rows(), expected);
  EXPECT_EQ(quadEuler(fit.previewV, fit.previewQ), euler);
  ASSERT_EQ(int(fit.previewPatch.size()), fit.previewQ.rows());
  std::vector<int> count(tm.patches.size(), 0);
  for (int p : fit.previewPatch) {
    ASSERT_TRUE(p >= 0 && p < int(tm.patches.size()));
    ++count[p];
  }
  for (size_t p = 0; p < count.size(); ++p) EXPECT_GT(count[p], 0) << "patch " << p;
}

} // namespace

TEST(Fit, SharpCubeIsReproduced) {
  QuadMesh qm = cubeMesh(4);
  markCubeEdges(qm);
  TMesh tm = optimizeTMesh(qm, buildInitialTMesh(qm)).tmesh;
  ASSERT_EQ(tm.stats.patches, 6);
  FitOptions level0;
  level0.controlLevel = 0; // the T-mesh itself is the control mesh
  SurfaceFit fit = fitSurface(qm, tm, level0);
  EXPECT_EQ(fit.creases.size(), 12u);
  EXPECT_EQ(fit.controlPoints.rows(), 8);
  EXPECT_LT(fit.l2, 1e-3);
  EXPECT_LT(fit.linf, 2e-3);
  // Infinitely sharp edges and corners: the control points are the cube's corners (up to the small smoothing).
  for (int v = 0; v < fit.controlPoints.rows(); ++v)
    for (int k = 0; k < 3; ++k)
      EXPECT_NEAR(std::min(std::abs(fit.controlPoints(v, k)), std::abs(fit.controlPoints(v, k) - 1)), 0.0, 2e-3);
  expectPreview(fit, tm, 2, 2);
  // Without the creases the same control mesh is a rounded blob: much worse.
  FitOptions smooth = level0;
  smooth.sharpFeatures = false;
  SurfaceFit blob = fitSurface(qm, tm, smooth);
  EXPECT_TRUE(blob.creases.empty());
  EXPECT_GT(blob.l2, 10 * fit.l2);
}

TEST(Fit, FlatRectangleIsExactAndTorusIsClose) {
  QuadMesh flat = planarMesh({{0, 0}, {1, 0}, {2, 0}, {0, 1}, {1, 1}, {2, 1}}, 4);
  TMesh tf = buildInitialTMesh(flat);
  FitOptions exact;
  exact.smoothing = 0;
  SurfaceFit ff = fitSurface(flat, tf, exact);
  EXPECT_LT(ff.linf, 1e-9); // a bilinear plane is in the space of a corner-interpolating boundary patch
  for (int v = 0; v < ff.previewV.rows(); ++v) EXPECT_NEAR(ff.previewV(v, 2), 0.0, 1e-12);
  expectPreview(ff, tf, 2, 1);

  QuadMesh torus = torusMesh(32, 16, 1);
  TMesh initial = buildInitialTMesh(torus);
  OptimizationOptions bounded;
  bounded.maxError = 0.002;
  TMesh tt = optimizeTMesh(torus, initial, bounded).tmesh;
  SurfaceFit ft = fitSurface(torus, tt);
  // Around a torus some T-mesh edges join the same two vertices: split, or the preview would not be a torus.
  EXPECT_GT(ft.controlPoints.rows(), tt.stats.vertices);
  expectPreview(ft, tt, 2, 0);
  // The surface itself, not only at the samples: every preview vertex (on the limit surface) is close to the torus
  // (tube radius 1 around the circle of radius 2).
  double worstTorus = 0;
  for (int v = 0; v < ft.previewV.rows(); ++v) {
    const Eigen::Vector3d p = ft.previewV.row(v).transpose();
    worstTorus = std::max(worstTorus, std::abs(std::hypot(std::hypot(p.x(), p.y()) - 2.0, p.z()) - 1.0));
  }
  EXPECT_LT(worstTorus, 2 * ft.linf * boundingDiagonalOf(torus) + 1e-3);
  // The layout bounded by the geometric error fits better than the unbounded one (fewer, larger patches).
  SurfaceFit coarse = fitSurface(torus, optimizeTMesh(torus, initial).tmesh);
  std::cerr << "torus fit L2 " << ft.l2 << " (" << tt.stats.patches << " patches), unbounded layout " << coarse.l2
            << "\n";
  EXPECT_LT(ft.l2, coarse.l2);
  EXPECT_LT(ft.l2, 0.04);
  EXPECT_LT(ft.linf, 0.1);
  // Parameter corrections only help (the best round is kept).
  FitOptions none;
  none.parameterCorrections = 0;
  EXPECT_LE(ft.l2, fitSurface(torus, tt, none).l2 + 1e-15);
}

TEST(Fit, ErrorIsTheDistanceToTheSurface) {
  // The errors are distances to the closest points of the surface: on the torus, per sample, no more than the
  // distance to the nearest vertex of a fine preview (vertices on the limit surface), and no less than that minus
  // the preview's edge length.
  QuadMesh torus = torusMesh(32, 16, 1);
  TMesh tt = optimizeTMesh(torus, buildInitialTMesh(torus)).tmesh;
  FitOptions dense;
  dense.previewLevel = 5;
  SurfaceFit fit = fitSurface(torus, tt, dense);
  double edge = 0;
  for (int q = 0; q < fit.previewQ.rows(); ++q)
    for (int k = 0; k < 4; ++k)
      edge = std::max(edge, (fit.previewV.row(fit.previewQ(q, k)) - fit.previewV.row(fit.previewQ(q, (k + 1) % 4))).norm());
  double worst = 0, sum = 0;
  for (int v = 0; v < torus.V.rows(); ++v) {
    double nearest = std::numeric_limits<double>::infinity();
    for (int w = 0; w < fit.previewV.rows(); ++w)
      nearest = std::min(nearest, (fit.previewV.row(w) - torus.V.row(v)).squaredNorm());
    worst = std::max(worst, std::sqrt(nearest));
    sum += nearest;
  }
  const double diag = boundingDiagonalOf(torus);
  ASSERT_EQ(fit.samples, torus.V.rows());
  EXPECT_LE(fit.linf * diag, worst * (1 + 1e-6) + 1e-12);
  EXPECT_GE(fit.linf * diag, worst - edge);
  EXPECT_LE(fit.l2 * diag, std::sqrt(sum / double(torus.V.rows())) * (1 + 1e-6) + 1e-12);
  // Closest points that move across control faces and more corrections fit closer than one correction.
  FitOptions one = dense;
  one.parameterCorrections = 1;
  EXPECT_LT(fit.l2, fitSurface(torus, tt, one).l2);
}

TEST(Fit, RefinedControlMeshFitsCloser) {
  QuadMesh torus = torusMesh(32, 16, 1);
  TMesh tt = optimizeTMesh(torus, buildInitialTMesh(torus)).tmesh;
  FitOptions level0;
  level0.controlLevel = 0;
  SurfaceFit coarse = fitSurface(torus, tt, level0);
  FitOptions refined;
  refined.controlLevel = 1;
  SurfaceFit fine = fitSurface(torus, tt, refined);
  ASSERT_EQ(fine.controlFacePatch.size(), fine.controlFaces.size());
  for (const auto& f : fine.controlFaces) EXPECT_EQ(f.size(), 4u);
  EXPECT_GT(fine.controlPoints.rows(), 2 * coarse.controlPoints.rows());
  std::cerr << "torus fit L2 level 0 " << coarse.l2 << ", level 1 " << fine.l2 << "\n";
  EXPECT_LT(fine.l2, 0.5 * coarse.l2);
  EXPECT_EQ(quadEuler(fine.previewV, fine.previewQ), 0);
  for (int p : fine.previewPatch) EXPECT_TRUE(p >= 0 && p < int(tt.patches.size()));
  // Sharp cube: the creases survive the refinement (4 infinitely sharp level-1 edges per cube edge... 2 halves).
  QuadMesh cube = cubeMesh(4);
  markCubeEdges(cube);
  TMesh tc = optimizeTMesh(cube, buildInitialTMesh(cube)).tmesh;
  SurfaceFit fc = fitSurface(cube, tc, refined);
  EXPECT_EQ(fc.creases.size(), 24u);
  EXPECT_LT(fc.l2, 1e-3);
}

TEST(Fit, RepeatedEdgesOfOneFineSideAreSplitHalfway) {
  // A 3 x 3 torus of single quads: its four patches have sides of one fine quad that join the same two vertices as
  // another side; they are split halfway (there is no fine vertex in their middle) instead of failing the fit.
  QuadMesh torus = torusMesh(3, 3, 1);
  TMesh tm = buildInitialTMesh(torus);
  SurfaceFit fit;
  ASSERT_NO_THROW(fit = fitSurface(torus, tm));
  EXPECT_GT(fit.controlPoints.rows(), tm.stats.vertices);
  expectPreview(fit, tm, 2, 0);
  EXPECT_EQ(fit.samples, torus.V.rows()); // every fine vertex placed in a cell of its patch
  EXPECT_LT(fit.l2, 0.05);
}

TEST(Fit, OptionsAreChecked) {
  QuadMesh qm = cubeMesh(2);
  TMesh tm = buildInitialTMesh(qm);
  FitOptions bad;
  bad.smoothing = -1;
  tmesh::testing::expectInvalid([&] { fitSurface(qm, tm, bad); }, "smoothing");
  bad = {};
  bad.controlLevel = 2;
  tmesh::testing::expectInvalid([&] { fitSurface(qm, tm, bad); }, "controlLevel");
  bad = {};
  bad.previewLevel = 9;
  tmesh::testing::expectInvalid([&] { fitSurface(qm, tm, bad); }, "previewLevel");
  tmesh::testing::expectInvalid([&] { fitSurface(cubeMesh(4), tm); }, "does not match");
}

/// Every shared mesh through the whole pipeline: the fine quad mesh and the initial T-mesh are valid.
class TMeshShared : public ::testing::TestWithParam<std::string> {};

TEST_P(TMeshShared, PipelineGivesValidQuadsAndTMesh) {
  const std::string name = GetParam();
  if (!tmesh::testing::sharedMeshesAvailable()) GTEST_SKIP() << "shared meshes not found at " << TMESH_SHARED_MESHES;
  RowMatrixXd V;
  std::vector<std::vector<int>> polys;
  readMeshFile(tmesh::testing::sharedMeshPath(name), V, polys);
  PipelineOptions opt;
  opt.until = Stage::TMesh;
  LayoutResult r;
  try {
    r = runPipeline(V, trianglesFromPolygons(polys, false), opt);
  } catch (const AlgorithmFailure& e) {
    FAIL() << "pipeline failed on " << name << ": " << e.what();
  }
  ASSERT_TRUE(r.quads.has_value() && r.tmesh.has_value());
  const QuadMesh& qm = *r.quads;
  const Parametrization& param = *r.param;
  EXPECT_EQ(param.flippedTriangles, 0);
  // Fine quads: manifold (computeQuadTopology ran), exact (no fold vertex is left on a shared mesh), valences from the
  // indices.
  EXPECT_EQ(qm.droppedCells, 0);
  EXPECT_LE(qm.defectVertices, param.angleDefectVertices);
  if (qm.droppedCells == 0) {
    int boundarySides = 0;
    for (int q = 0; q < qm.Q.rows(); ++q)
      for (int k = 0; k < 4; ++k) boundarySides += qm.adjacentQuad(q, k) < 0;
    const long edges = (4L * qm.Q.rows() + boundarySides) / 2;
    EXPECT_EQ(qm.V.rows() - edges + qm.Q.rows(), r.mesh.stats.eulerCharacteristic) << "quad mesh Euler characteristic";
    EXPECT_GE(qm.singularVertices.size(), param.singularVertices.size());
    if (r.mesh.stats.boundaryLoops == 0) {
      // Closed surfaces: the irregular quad vertices are exactly the cones, valence 4 - 4 * index.
      // A cell filled around a fold (filledCells) has corners of valence 5 instead, which sum to its index.
      std::multiset<int> valences, expected;
      int quarterSum = 0;
      for (int v : qm.singularVertices) valences.insert(qm.vertexValence[v]), quarterSum += 4 - qm.vertexValence[v];
      for (int v : param.singularVertices) expected.insert(4 - param.vertexQuarterIndex[v]);
      if (qm.filledCells == 0) EXPECT_EQ(valences, expected);
      EXPECT_EQ(quarterSum, 4 * r.mesh.stats.eulerCharacteristic);
    }
  }
  double quadArea = 0;
  for (int q = 0; q < qm.Q.rows(); ++q) {
    Eigen::RowVector3d a = qm.V.row(qm.Q(q, 0)), b = qm.V.row(qm.Q(q, 1)), c = qm.V.row(qm.Q(q, 2)),
                       d = qm.V.row(qm.Q(q, 3));
    quadArea += 0.5 * ((b - a).cross(c - a).norm() + (c - a).cross(d - a).norm());
  }
  const double triArea = r.mesh.stats.area;
  // Flat quads between points on the surface (chords of a curved surface): below its area, by 0.83% at most on
  // these meshes (rockerarm; fandisk 0.06%, torus 0.59%). Issue 4 asks for 1%.
  EXPECT_NEAR(quadArea / triArea, 1.0, 0.01) << "quad area " << quadArea << " vs surface " << triArea;
  const TMesh& tm = *r.tmesh;
  expectValid(qm, tm, r.mesh.stats.sharpEdges == 0);
  // The patches, edges and vertices form a cell complex of the surface.
  if (qm.droppedCells == 0)
    EXPECT_EQ(tm.stats.vertices - tm.stats.edges + tm.stats.patches, r.mesh.stats.eulerCharacteristic);
  TrianglePatchMap map = mapTrianglesToPatches(qm, tm);
  EXPECT_EQ(map.patch.size(), r.mesh.numFaces());

  // The optimization (Section 5.3) on the same quads: a valid T-mesh with fewer patches and lower energy.
  OptimizationResult o = optimizeChecked(qm, tm, {}, r.mesh.stats.sharpEdges == 0);
  EXPECT_LE(o.tmesh.stats.patches, tm.stats.patches);
  if (qm.droppedCells == 0)
    EXPECT_EQ(o.tmesh.stats.vertices - o.tmesh.stats.edges + o.tmesh.stats.patches, r.mesh.stats.eulerCharacteristic);
  // The surface fit over the optimized T-mesh.
  SurfaceFit fit = fitSurface(qm, o.tmesh);
  EXPECT_GE(fit.controlPoints.rows(), o.tmesh.stats.vertices); // plus split points where two edges join two vertices
  EXPECT_LT(fit.l2, 0.05);
  EXPECT_LT(fit.linf, 0.4);
  if (qm.droppedCells == 0) expectPreview(fit, o.tmesh, 2, r.mesh.stats.eulerCharacteristic);
  std::cerr << name << ": fit L2 " << fit.l2 << ", Linf " << fit.linf << "\n";
  std::cerr << name << ": patches " << tm.stats.patches << " -> " << o.tmesh.stats.patches << ", T-joints "
            << tm.stats.tJoints << " -> " << o.tmesh.stats.tJoints << ", max aspect " << o.stats.maxAspect << ", "
            << o.stats.seconds << " s\n";
}

INSTANTIATE_TEST_SUITE_P(TMesh, TMeshShared,
                         ::testing::ValuesIn(tmesh::testing::sharedMeshParams()),
                         tmesh::testing::sharedMeshTestName);

TEST(QuadTopology, AdjacencyIsSymmetricAndBadMeshesAreRejected) {
  QuadMesh cube = cubeMesh(3); // closed: every side has exactly one twin, and twins point back
  for (int q = 0; q < cube.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) {
      const int n = cube.adjacentQuad(q, k), s = cube.adjacentSide(q, k);
      ASSERT_GE(n, 0) << "quad " << q << " side " << k;
      EXPECT_EQ(cube.adjacentQuad(n, s), q);
      EXPECT_EQ(cube.adjacentSide(n, s), k);
      EXPECT_EQ(cube.Q(n, s), cube.Q(q, (k + 1) % 4)); // the twin runs the other way
      EXPECT_EQ(cube.Q(n, (s + 1) % 4), cube.Q(q, k));
    }
  EXPECT_EQ(cube.singularVertices.size(), 8u); // the corners, valence 3
  QuadMesh square = planarMesh({{0, 0}}, 2);   // open: the outer sides have none, boundary valence 2 is regular
  int open = 0;
  for (int q = 0; q < square.Q.rows(); ++q)
    for (int k = 0; k < 4; ++k) open += square.adjacentQuad(q, k) < 0;
  EXPECT_EQ(open, 8);
  EXPECT_EQ(square.singularVertices.size(), 4u); // the square's corners: boundary valence 1
  auto fails = [](QuadMesh qm, const std::string& needle) {
    try {
      computeQuadTopology(qm);
      ADD_FAILURE() << "expected a failure containing '" << needle << "'";
    } catch (const std::exception& e) {
      EXPECT_NE(std::string(e.what()).find(needle), std::string::npos) << e.what();
    }
  };
  QuadMesh twice = square;
  twice.Q.conservativeResize(5, 4);
  twice.Q.row(4) = twice.Q.row(1);
  fails(twice, "used twice in the same direction (quads 1 and 4)");
  QuadMesh flipped = square;
  flipped.Q.row(2) = flipped.Q.row(2).reverse().eval();
  fails(flipped, "used twice in the same direction");
  QuadMesh range = square;
  range.Q(3, 2) = int(range.V.rows());
  fails(range, "quad 3 has a corner out of range");
}

TEST(TMesh, RectanglesClosingOnThemselvesAreSplit) {
  // The corpus's knot (a thin knotted tube, 1600 triangles): its coarse grid has a strip of quads once around the
  // tube whose ends meet at a vertex, a rectangle with two equal corners that the builder must split (in the file's
  // order of its triangles; re-indexed, its grid has no such strip).
  if (!std::filesystem::exists(tmesh::testing::sharedMeshPath("corpus/knot.obj")))
    GTEST_SKIP() << "no corpus mesh " << tmesh::testing::sharedMeshPath("corpus/knot.obj") << " (../shared/meshes/corpus)";
  PipelineOptions o;
  o.mesh.reorderMinTriangles = -1;
  o.until = Stage::TMesh;
  const Mesh mesh = tmesh::testing::loadShared("corpus/knot.obj", o.mesh);
  const LayoutResult r = runPipeline(mesh.V, mesh.F, o);
  ASSERT_TRUE(r.quads && r.tmesh);
  EXPECT_EQ(validateTMesh(*r.quads, *r.tmesh), "");
  bool split = false;
  for (const auto& w : r.warnings) split = split || w.find("closed on themselves") != std::string::npos;
  EXPECT_TRUE(split);
  for (const TMeshPatch& p : r.tmesh->patches)
    for (int i = 0; i < 4; ++i)
      for (int j = i + 1; j < 4; ++j) EXPECT_NE(p.corners[i], p.corners[j]);
}
