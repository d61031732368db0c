#include "detail/mesh_repair.h"

#include "detail/union_find.h"

#include <algorithm>
#include <array>
#include <numeric>
#include <queue>
#include <tuple>
#include <utility>

namespace tmesh::detail {
namespace {

/// One side of a triangle: the edge from corner k to corner k + 1 of face f, keyed by its sorted endpoints.
struct Side {
  int lo, hi, face, corner;
};

/// The unit direction, perpendicular to edge (a, b), from the edge into the triangle whose third corner is c.
Eigen::Vector3d inward(const RowMatrixXd& V, int a, int b, int c) {
  const Eigen::Vector3d pa = V.row(a), e = V.row(b) - V.row(a), w = V.row(c) - V.row(a);
  const double ee = e.squaredNorm();
  Eigen::Vector3d d = ee > 0 ? Eigen::Vector3d(w - (w.dot(e) / ee) * e) : w;
  const double n = d.norm();
  return n > 0 ? Eigen::Vector3d(d / n) : Eigen::Vector3d::Zero();
}

/// Triangles joined with the parity of their relative orientation (0: the same, 1: one of them must be reversed).
class OrientationSets {
public:
  explicit OrientationSets(int n) : parent_(n), parity_(n, 0) { std::iota(parent_.begin(), parent_.end(), 0); }
  /// Joins f and g with relative parity p; false (and nothing joined) if that contradicts what is known.
  bool join(int f, int g, int p) {
    const auto [rf, pf] = find(f);
    const auto [rg, pg] = find(g);
    if (rf == rg) return (pf ^ pg) == p;
    parent_[rg] = rf, parity_[rg] = char(pf ^ pg ^ p);
    return true;
  }

private:
  std::pair<int, int> find(int x) {
    int p = 0, r = x;
    while (parent_[r] != r)
      p ^= parity_[r], r = parent_[r];
    for (int y = x, py = p; parent_[y] != y;) { // compress: point every node on the path at the root
      const int next = parent_[y], pnext = py ^ parity_[y];
      parent_[y] = r, parity_[y] = char(py);
      y = next, py = pnext;
    }
    return {r, p};
  }
  std::vector<int> parent_;
  std::vector<char> parity_;
};

/// The sides of all triangles, grouped by edge (sorted by endpoints, then triangle).
std::vector<Side> sidesByEdge(const RowMatrixXi& F) {
  std::vector<Side> sides;
  sides.reserve(size_t(3) * F.rows());
  for (int f = 0; f < F.rows(); ++f)
    for (int k = 0; k < 3; ++k) {
      const int a = F(f, k), b = F(f, (k + 1) % 3);
      sides.push_back({std::min(a, b), std::max(a, b), f, k});
    }
  std::sort(sides.begin(), sides.end(), [](const Side& x, const Side& y) {
    return std::tie(x.lo, x.hi, x.face, x.corner) < std::tie(y.lo, y.hi, y.face, y.corner);
  });
  return sides;
}

/// Calls visit(first, last) for each edge's range of sides.
template <typename Visit> void forEachEdge(const std::vector<Side>& sides, Visit visit) {
  for (size_t s = 0; s < sides.size();) {
    size_t e = s + 1;
    while (e < sides.size() && sides[e].lo == sides[s].lo && sides[e].hi == sides[s].hi)
      ++e;
    visit(s, e);
    s = e;
  }
}

bool sameDirection(const RowMatrixXi& F, const Side& x, const Side& y) {
  return F(x.face, x.corner) == F(y.face, y.corner);
}

/// glued[3 f + k]: the side (3 g + j) that side k of face f is glued to, or -1 (boundary, or an edge of more than two
/// triangles that this side was not paired across). Edges of two triangles are glued; the triangles of a
/// non-manifold edge are paired greedily, the pair that continues each other best (inward directions most opposite)
/// first, so that a fin on a plate leaves the plate whole, and only where the pair can be oriented alike with what
/// the manifold edges already join.
std::vector<int> glueSides(const RowMatrixXd& V, const RowMatrixXi& F, TopologyRepairReport& report) {
  const int nf = int(F.rows());
  const std::vector<Side> sides = sidesByEdge(F);
  std::vector<int> glued(size_t(3) * nf, -1);
  const auto id = [&](size_t i) { return 3 * sides[i].face + sides[i].corner; };
  OrientationSets orientation(nf);
  forEachEdge(sides, [&](size_t s, size_t e) {
    if (e - s != 2) return;
    glued[id(s)] = id(s + 1), glued[id(s + 1)] = id(s);
    orientation.join(sides[s].face, sides[s + 1].face, sameDirection(F, sides[s], sides[s + 1]));
  });
  forEachEdge(sides, [&](size_t s, size_t e) {
    if (e - s <= 2) return;
    if (report.nonManifoldEdges++ == 0) report.exampleEdgeA = sides[s].lo, report.exampleEdgeB = sides[s].hi;
    std::vector<Eigen::Vector3d> dir;
    for (size_t i = s; i < e; ++i) {
      const Side& x = sides[i];
      dir.push_back(inward(V, x.lo, x.hi, F(x.face, (x.corner + 2) % 3)));
    }
    std::vector<std::tuple<double, size_t, size_t>> pairs;
    for (size_t i = 0; i < dir.size(); ++i)
      for (size_t j = i + 1; j < dir.size(); ++j)
        pairs.emplace_back(dir[i].dot(dir[j]), i, j);
    std::sort(pairs.begin(), pairs.end());
    std::vector<char> used(dir.size(), 0);
    for (const auto& [dot, i, j] : pairs) {
      if (used[i] || used[j] || sides[s + i].face == sides[s + j].face) continue;
      if (!orientation.join(sides[s + i].face, sides[s + j].face, sameDirection(F, sides[s + i], sides[s + j])))
        continue;
      used[i] = used[j] = 1;
      glued[id(s + i)] = id(s + j), glued[id(s + j)] = id(s + i);
    }
  });
  return glued;
}

/// flip[f] = 1 for the triangles whose corner order is reversed so that glued neighbours traverse their shared edge
/// in opposite directions. Each component keeps the orientation of the majority of its triangles (on a tie, that of
/// its first triangle). Throws InvalidInput if a component is not orientable.
std::vector<char> orientComponents(const RowMatrixXi& F, const std::vector<int>& glued,
                                   const std::vector<int>& faceNames) {
  const int nf = int(F.rows());
  std::vector<char> flip(nf, 0), seen(nf, 0);
  std::vector<int> component;
  for (int seed = 0; seed < nf; ++seed) {
    if (seen[seed]) continue;
    component.clear();
    std::queue<int> queue;
    queue.push(seed), seen[seed] = 1;
    while (!queue.empty()) {
      const int f = queue.front();
      queue.pop();
      component.push_back(f);
      for (int k = 0; k < 3; ++k) {
        const int other = glued[3 * f + k];
        if (other < 0) continue;
        const int g = other / 3, j = other % 3;
        // Same direction (a -> b in both) when corner k of f is corner j of g; opposite when it is corner j + 1.
        const bool sameDirection = F(f, k) == F(g, j);
        const char want = char(flip[f] ^ (sameDirection ? 1 : 0));
        if (!seen[g]) {
          seen[g] = 1, flip[g] = want;
          queue.push(g);
        } else if (flip[g] != want) {
          throw InvalidInput("the surface is non-orientable (a Moebius strip or similar): no choice of normals makes "
                             "triangles " +
                             std::to_string(faceNames[f]) + " and " + std::to_string(faceNames[g]) +
                             " and their neighbours agree; such a surface has no quad layout");
        }
      }
    }
    size_t flipped = 0;
    for (int f : component)
      flipped += flip[f];
    if (2 * flipped > component.size())
      for (int f : component)
        flip[f] ^= 1;
  }
  return flip;
}

} // namespace

/// One round: glue, orient, split the fans. `corner` (#F*3) is the caller's vertex of each corner, kept in step with
/// the orientation. Returns the glued sides (after the orientation and the split).
std::vector<int> orientAndSplit(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexSource,
                                std::vector<int>& corner, const std::vector<int>& faceNames,
                                TopologyRepairReport& report) {
  const int nf = int(F.rows());
  std::vector<int> glued = glueSides(V, F, report);
  const std::vector<char> flip = orientComponents(F, glued, faceNames);

  // Reverse the flipped triangles: corners (0, 1, 2) -> (0, 2, 1). Old side 0 (corner 0 -> 1) is then new side 2
  // (new corner 2 -> 0), old side 1 (1 -> 2) stays side 1 (2 -> 1 reversed), old side 2 (2 -> 0) is new side 0.
  constexpr int kNewSide[3] = {2, 1, 0};
  const auto sideAfter = [&](int side) { return flip[side / 3] ? 3 * (side / 3) + kNewSide[side % 3] : side; };
  std::vector<int> gluedAfter(glued.size(), -1);
  for (size_t s = 0; s < glued.size(); ++s)
    if (glued[s] >= 0) gluedAfter[size_t(sideAfter(int(s)))] = sideAfter(glued[s]);
  glued.swap(gluedAfter);
  for (int f = 0; f < nf; ++f) {
    if (!flip[f]) continue;
    if (report.reorientedTriangles++ == 0) report.exampleReoriented = f;
    std::swap(F(f, 1), F(f, 2));
    std::swap(corner[size_t(3 * f + 1)], corner[size_t(3 * f + 2)]);
  }

  // Fans: the corners of a vertex joined across glued sides (side k of f runs from corner k to corner k + 1; after
  // the orientation, the glued side of g runs the other way, from its corner j + 1 to its corner j).
  UnionFind fans(size_t(3) * nf);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k) {
      const int other = glued[3 * f + k];
      if (other < 0) continue;
      const int g = other / 3, j = other % 3;
      fans.unite(3 * f + k, 3 * g + (j + 1) % 3);
      fans.unite(3 * f + (k + 1) % 3, 3 * g + j);
    }
  // One vertex per fan: the first fan of a vertex (in corner order) keeps it, every other gets a copy.
  const int nv = int(V.rows());
  std::vector<int> fanOwner(nv, -1); // the fan root that keeps the vertex
  std::vector<int> vertexOfFan(size_t(3) * nf, -1);
  std::vector<int> fanSource(size_t(3) * nf, -1);
  for (int c = 0; c < 3 * nf; ++c) {
    const int r = fans.find(c);
    fanSource[r] = fanSource[r] < 0 ? corner[c] : std::min(fanSource[r], corner[c]);
  }
  std::vector<std::array<double, 3>> added;
  for (int c = 0; c < 3 * nf; ++c) {
    const int v = F(c / 3, c % 3), r = fans.find(c);
    if (vertexOfFan[r] >= 0) continue;
    if (fanOwner[v] < 0) {
      fanOwner[v] = r, vertexOfFan[r] = v;
      continue;
    }
    vertexOfFan[r] = nv + int(added.size());
    added.push_back({V(v, 0), V(v, 1), V(v, 2)});
    vertexSource.push_back(fanSource[r]);
  }
  {
    std::vector<char> split(nv, 0);
    for (int c = 0; c < 3 * nf; ++c) {
      const int v = F(c / 3, c % 3);
      if (vertexOfFan[fans.find(c)] == v || split[v]) continue;
      split[v] = 1;
      if (report.splitVertices++ == 0) report.exampleSplit = v;
    }
  }
  for (int c = 0; c < 3 * nf; ++c) {
    const int v = F(c / 3, c % 3), r = fans.find(c);
    if (fanOwner[v] == r) vertexSource[v] = fanSource[r];
  }
  report.addedVertices += int(added.size());
  if (!added.empty()) {
    V.conservativeResize(nv + Eigen::Index(added.size()), 3);
    for (size_t i = 0; i < added.size(); ++i)
      V.row(nv + Eigen::Index(i)) << added[i][0], added[i][1], added[i][2];
  }
  for (int c = 0; c < 3 * nf; ++c)
    F(c / 3, c % 3) = vertexOfFan[fans.find(c)];
  return glued;
}

/// Sides that the fans did not separate from another side of their edge although they are not glued to it: an edge
/// still of more than two triangles (a pinched fan: the link of a vertex passes twice through the same neighbour), or
/// of two triangles traversing it in the same direction. Each such side is detached: its two corners get vertices
/// of their own, which the next round's fans settle. Returns the number of sides detached.
int detachUnseparatedSides(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexSource,
                           const std::vector<int>& glued) {
  const std::vector<Side> sides = sidesByEdge(F);
  std::vector<std::pair<int, int>> detach; // (face, corner) of sides to detach
  forEachEdge(sides, [&](size_t s, size_t e) {
    if (e - s == 2 && !sameDirection(F, sides[s], sides[s + 1])) return;
    if (e - s < 2) return;
    // Keep the first glued pair of the edge (or the first side); detach every other side.
    size_t keepA = s, keepB = s;
    for (size_t i = s; i < e && keepA == keepB; ++i)
      for (size_t j = i + 1; j < e; ++j)
        if (glued[size_t(3 * sides[i].face + sides[i].corner)] == 3 * sides[j].face + sides[j].corner) {
          keepA = i, keepB = j;
          break;
        }
    for (size_t i = s; i < e; ++i)
      if (i != keepA && i != keepB) detach.push_back({sides[i].face, sides[i].corner});
  });
  for (const auto& [f, k] : detach)
    for (int c : {k, (k + 1) % 3}) {
      const int v = F(f, c);
      V.conservativeResize(V.rows() + 1, 3);
      V.row(V.rows() - 1) = V.row(v);
      vertexSource.push_back(vertexSource[v]);
      F(f, c) = int(V.rows()) - 1;
    }
  return int(detach.size());
}

TopologyRepairReport repairTopology(RowMatrixXd& V, RowMatrixXi& F, std::vector<int>& vertexSource,
                                    const std::vector<int>& cornerSource, const std::vector<int>& faceNames) {
  constexpr int kMaxRounds = 8; // each round detaches what the one before could not separate
  TopologyRepairReport report;
  std::vector<int> corner = cornerSource;
  const int vertices = int(V.rows());
  for (int round = 0; round < kMaxRounds; ++round) {
    TopologyRepairReport pass;
    const std::vector<int> glued = orientAndSplit(V, F, vertexSource, corner, faceNames, pass);
    if (round == 0) {
      report = pass;
    } else {
      report.reorientedTriangles += pass.reorientedTriangles;
      report.splitVertices += pass.splitVertices;
      if (report.exampleReoriented < 0) report.exampleReoriented = pass.exampleReoriented;
      if (report.exampleSplit < 0) report.exampleSplit = pass.exampleSplit;
    }
    if (detachUnseparatedSides(V, F, vertexSource, glued) == 0) break;
  }
  report.addedVertices = int(V.rows()) - vertices;
  return report;
}

} // namespace tmesh::detail
