// Quad extraction, repairs of step (4): closed face walks that are no grid cell filled with quads, and the walks around
// cones of 90 degrees cut to what is left of them without the cone.
#include "quad_mesh/extractor.h"

#include <unordered_set>

namespace tmesh::qex {

/// The triangle holding quad corner g and g's barycentric coordinates in it (a grid point: from its location; a
/// boundary point of holes.cpp: its own).
std::pair<int, Eigen::Vector3d> Extractor::cornerBarycentric(int g) const {
  if (g >= int(grid_.size())) {
    const BoundaryPoint& b = boundaryPoints_[size_t(g) - grid_.size()];
    return {b.f, b.bary};
  }
  const Loc& L = grid_[g].loc;
  if (L.cls == 2) return {L.f, Eigen::Vector3d::Unit(L.idx)};
  const double area = double(orient(corner(L.f, 0), corner(L.f, 1), corner(L.f, 2)));
  Eigen::Vector3d bary;
  for (int k = 0; k < 3; ++k) bary[k] = double(orient(corner(L.f, k + 1), corner(L.f, k + 2), L.p)) / area;
  return {L.f, bary};
}

/// Position on the surface of quad corner g.
Eigen::Vector3d Extractor::gridPosition(int g) const {
  const auto [f, bary] = cornerBarycentric(g);
  Eigen::Vector3d x = Eigen::Vector3d::Zero();
  for (int k = 0; k < 3; ++k) x += bary[k] * mesh_.V.row(mesh_.F(f, k)).transpose();
  return x;
}

/// A closed walk of 2 m > 4 half-edges, every corner a quad corner, turns by 2 m quarter turns: it bounds a disk around
/// a branch point (a vertex of 720 degrees inside a cell, a fold the parametrization left off the grid, makes the
/// cell's double cover, a walk of 8). It is filled by fillPolygon. False (the walk stays a hole) if it cannot be.
bool Extractor::fillWalk(const std::vector<int>& path) {
  const int n = int(path.size());
  if (n < 4 || n % 2 != 0) return false; // 4: only a walk left by fillTipWalk
  std::vector<int> g(n);
  std::vector<char> feature(n);
  for (int i = 0; i < n; ++i) g[i] = slotOwner_[path[i]], feature[i] = heFeature_[path[i]];
  if (!fillPolygon(g, feature)) return false;
  ++filledWalks_;
  return true;
}

/// Fills the polygon g[0], ..., g[n - 1] (counter-clockwise, n even; side i from g[i] to g[i + 1] on a feature if
/// sideFeature[i]) with n / 2 - 1 quads by a ladder of chords between its corners (the chords' ends get one quad
/// more: for 8 sides 4 corners of valence 5, together the index -1 of a branch point inside), from the start whose
/// chords are shortest on the surface. False if its corners repeat (but for corner `pinch`, which may be corner 0: a
/// polygon pinched there, no quad may hold it twice) or every ladder has a chord between two grid points an iso-line
/// segment joins already.
bool Extractor::fillPolygon(const std::vector<int>& g, const std::vector<char>& sideFeature, int pinch) {
  const int n = int(g.size());
  if (n < 4 || n % 2 != 0) return false;
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j)
      if (g[i] == g[j] && !(i == 0 && j == pinch)) return false;
  const int nGrid = int(grid_.size());
  auto joined = [&](int a, int b) {
    if (a >= nGrid || b >= nGrid) return false;
    const GridVertex& ga = grid_[a];
    for (int s = ga.slotBegin; s < ga.slotBegin + ga.slotCount; ++s)
      if (heDest_[s] == b) return true;
    return false;
  };
  // The ladder from start s, as polygon indices: cut off 4 consecutive corners, keep the chord's ends, turn the
  // polygon so that the next cut takes the chord with its two neighbours.
  auto ladder = [&](int s) {
    std::vector<int> poly(n);
    for (int i = 0; i < n; ++i) poly[i] = (s + i) % n;
    std::vector<std::array<int, 4>> quads;
    while (poly.size() > 4) {
      quads.push_back({poly[0], poly[1], poly[2], poly[3]});
      poly.erase(poly.begin() + 1, poly.begin() + 3);
      std::rotate(poly.rbegin(), poly.rbegin() + 1, poly.rend());
    }
    quads.push_back({poly[0], poly[1], poly[2], poly[3]});
    return quads;
  };
  int best = -1;
  double bestLength = 0;
  for (int s = 0; s < n; ++s) {
    double length = 0;
    bool ok = true;
    for (const auto& q : ladder(s)) {
      ok = ok && !(pinch > 0 && std::count(q.begin(), q.end(), 0) && std::count(q.begin(), q.end(), pinch));
      for (int k = 0; k < 4 && ok; ++k) {
        const int a = q[k], b = q[(k + 1) % 4];
        if ((b - a + n) % n == 1) continue; // a side of the polygon
        ok = !joined(g[a], g[b]);
        length += 0.5 * (gridPosition(g[a]) - gridPosition(g[b])).norm(); // each chord is counted twice
      }
    }
    if (ok && (best < 0 || length < bestLength)) best = s, bestLength = length;
  }
  if (best < 0) return false;
  for (const auto& q : ladder(best)) {
    FilledQuad fq;
    for (int k = 0; k < 4; ++k) {
      fq.g[k] = g[q[k]];
      fq.feature[k] = (q[(k + 1) % 4] - q[k] + n) % n == 1 ? sideFeature[q[k]] : 0;
    }
    filled_.push_back(fq);
  }
  return true;
}

/// A filled quad must not repeat a side of a grid quad or of another filled quad in the same direction (the quad mesh
/// would be non-manifold there): such a filled quad is dropped (a hole, counted in dropped_). Grid quads that share a
/// side are left to computeQuadTopology, which rejects them (the pipeline then solves on a finer grid).
void Extractor::dropConflictingFills() {
  std::unordered_set<std::uint64_t> used;
  auto key = [](int a, int b) { return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b); };
  for (size_t q = 0; q < faces_.size(); ++q)
    if (info_[q].keep)
      for (int m = 0; m < 4; ++m) used.insert(key(slotOwner_[faces_[q][m]], slotOwner_[faces_[q][(m + 1) % 4]]));
  std::vector<FilledQuad> kept;
  for (const FilledQuad& fq : filled_) {
    bool unused = true;
    for (int k = 0; k < 4; ++k) unused = unused && !used.count(key(fq.g[k], fq.g[(k + 1) % 4]));
    if (!unused) {
      ++dropped_;
      continue;
    }
    for (int k = 0; k < 4; ++k) used.insert(key(fq.g[k], fq.g[(k + 1) % 4]));
    kept.push_back(fq);
  }
  filled_ = std::move(kept);
}

/// A cone of 90 degrees (one iso-line leaves it: a quad vertex of valence 1) has no quad corner: the walk of the face
/// around it comes in along its iso-line a -> cone and goes back out (cone -> a). That spike is cut off the closed walk
/// (repeatedly, for a walk that meets several); what is left is judged like any closed walk: 2 half-edges a -> b,
/// b -> a (the cone's cell was folded: cone, a, b, a) have no quad, but the quads across them share the grid points a
/// and b, so the quad topology (sides matched by their ends) closes over them (closeOverTips); 4 or more are filled
/// (fillWalk). False (a hole) otherwise.
bool Extractor::fillTipWalk(std::vector<int> path) {
  for (bool cut = true; cut && path.size() >= 2;) {
    cut = false;
    const size_t n = path.size();
    for (size_t i = 0; i < n && !cut; ++i) {
      const int h = path[i], hn = path[(i + 1) % n];
      if (grid_[heDest_[h]].slotCount != 1 || hn != heTwin_[h]) continue;
      if (i + 1 < n) {
        path.erase(path.begin() + long(i), path.begin() + long(i) + 2);
      } else {
        path.pop_back();
        path.erase(path.begin());
      }
      cut = true;
    }
  }
  if (path.size() == 2) {
    tipWalks_.push_back(path);
    return true;
  }
  return fillWalk(path);
}

/// The walks of 2 half-edges left by fillTipWalk: collapsed (collapsed_) when every half-edge a -> b has a kept quad
/// with the side a -> b (the quads across the two meet); otherwise dropped.
void Extractor::closeOverTips() {
  std::unordered_set<std::uint64_t> sides;
  auto key = [](int a, int b) { return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b); };
  for (size_t q = 0; q < faces_.size(); ++q)
    if (info_[q].keep)
      for (int m = 0; m < 4; ++m) sides.insert(key(slotOwner_[faces_[q][m]], slotOwner_[faces_[q][(m + 1) % 4]]));
  for (const FilledQuad& fq : filled_)
    for (int k = 0; k < 4; ++k) sides.insert(key(fq.g[k], fq.g[(k + 1) % 4]));
  for (const std::vector<int>& path : tipWalks_) {
    bool closedOver = true;
    for (int h : path) {
      const int a = slotOwner_[h], b = heDest_[h];
      closedOver = closedOver && sides.count(key(a, b));
    }
    if (closedOver) ++collapsed_;
    else ++dropped_;
  }
}

} // namespace tmesh::qex
