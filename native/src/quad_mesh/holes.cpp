// Quad extraction, step (4) after the face walks: the holes they left closed with quads. A hole is bounded by the
// sides of quads with no quad across that do not run along the boundary: cells cut by a boundary edge off its
// iso-line (the parametrization released it to stay fold-free) and cells around a parametrization defect.
//  - A chain of such sides from the boundary back to the boundary bounds, with the part of the boundary between its
//    ends, a strip of cut cells: the boundary part gets points of its own (boundaryPoints_) and the polygon of both is
//    filled with quads (fillPolygon).
//  - Chains from one boundary loop to another bound a hole together (a band), with the boundary pieces between them.
//  - A closed chain around a whole boundary loop that no quad reaches bounds an annulus of cut cells: one ring of quads
//    between the chain and as many points on the boundary loop (pillowing, as in hex meshing's boundary layers).
//  - Any other closed chain bounds a disk around defects: filled like the closed walks of fill.cpp.
// Triangles whose own cell is no quad move into the filled quad nearest to them (moveIntoFilledQuads).
// docs/parametrization.md, "Holes closed with quads".
#include "detail/trace.h"
#include "quad_mesh/extractor.h"

#include <cmath>
#include <unordered_map>
#include <unordered_set>

namespace tmesh::qex {
namespace {

std::uint64_t sideKey(int a, int b) { return (std::uint64_t(std::uint32_t(a)) << 32) | std::uint32_t(b); }

/// A side of a hole (the hole on its left): the reverse of a quad side with no quad across.
struct HoleSide {
  int a, b;
  char feature;
  int slotAtA = -1, slotAtB = -1; ///< for the side of a grid quad: its slots at a (towards b) and at b (towards a)
};

/// The boundary loops of the triangle mesh, each in the direction that has the surface on its left, with arc length.
struct BoundaryLoops {
  std::vector<int> next, face, local; // per vertex: the boundary edge leaving it (-1: none), its triangle and edge
  std::vector<int> loopOf, position;  // per vertex: its loop and index in it (-1: none)
  std::vector<std::vector<int>> loops;
  std::vector<std::vector<double>> length; // per loop: arc length at each of its vertices, then the whole loop's
  std::vector<char> usable;               // per loop: every vertex has one boundary edge leaving it
};

BoundaryLoops boundaryLoops(const Mesh& mesh, const std::vector<int>& nbr) {
  const int nv = mesh.numVertices(), nf = mesh.numFaces();
  BoundaryLoops b;
  b.next.assign(nv, -1), b.face.assign(nv, -1), b.local.assign(nv, -1);
  b.loopOf.assign(nv, -1), b.position.assign(nv, -1);
  std::vector<char> pinched(nv, 0);
  for (int f = 0; f < nf; ++f)
    for (int k = 0; k < 3; ++k)
      if (nbr[3 * f + k] < 0) {
        const int v = mesh.F(f, k);
        if (b.next[v] >= 0) pinched[v] = 1;
        b.next[v] = mesh.F(f, (k + 1) % 3), b.face[v] = f, b.local[v] = k;
      }
  for (int v0 = 0; v0 < nv; ++v0) {
    if (b.next[v0] < 0 || b.loopOf[v0] >= 0) continue;
    const int id = int(b.loops.size());
    std::vector<int> loop;
    std::vector<double> s{0.0};
    bool usable = true;
    for (int v = v0; v >= 0 && b.loopOf[v] < 0; v = b.next[v]) {
      b.loopOf[v] = id, b.position[v] = int(loop.size());
      loop.push_back(v);
      usable = usable && !pinched[v] && b.next[v] >= 0;
      if (b.next[v] >= 0) s.push_back(s.back() + (mesh.V.row(b.next[v]) - mesh.V.row(v)).norm());
    }
    usable = usable && b.next[loop.back()] == v0;
    b.loops.push_back(std::move(loop));
    b.length.push_back(std::move(s));
    b.usable.push_back(usable);
  }
  return b;
}

double wrap(double s, double total) {
  s = std::fmod(s, total);
  return s < 0 ? s + total : s;
}

/// A chain of hole sides (indices into HoleFiller::hole), in order.
struct Chain {
  std::vector<int> sides;
  bool closed = false, simple = true;
};

/// Where a chain starts or ends on the boundary: loop and arc length.
struct End {
  int loop = -1;
  double s = 0;
};

} // namespace

/// Extractor::fillHoles, step by step: the hole sides, their chains, then strips, bands, rings and disks.
class HoleFiller {
public:
  explicit HoleFiller(Extractor& x) : x_(x), nGrid_(int(x.grid_.size())) {}
  void run();

private:
  Extractor& x_;
  const int nGrid_;
  std::unordered_set<std::uint64_t> used_; // directed sides of every quad (grid, filled) so far
  std::vector<HoleSide> hole_;
  std::vector<char> filled_;                // per hole side
  std::vector<Chain> chains_;
  BoundaryLoops bl_;
  std::vector<std::vector<double>> cornersOnLoop_; // per boundary loop: arc lengths of the quad corners on it

  bool collectSides();
  int next(int i, bool& known, const std::unordered_map<int, std::vector<int>>& leaving) const;
  void chainSides();
  bool onBoundary(int g, int& loop, double& s) const;
  void noteBoundaryCorners();
  void cutAtBoundary();
  int boundaryPoint(int loop, double s);
  std::vector<double> cornersIn(int loop, double from, double span) const;
  std::vector<double> spread(int loop, double from, double span, int count) const;
  void commit(const Chain& c, size_t quads, size_t points);
  void addChain(const Chain& c, std::vector<int>& g, std::vector<char>& feature) const;
  void fillStrips(std::vector<const Chain*>& rings);
  void fillBands();
  void fillRings(const std::vector<const Chain*>& rings);
  void recountDropped();
};

void HoleFiller::run() {
  if (!collectSides()) return;
  chainSides();
  bl_ = boundaryLoops(x_.mesh_, x_.nbr_);
  noteBoundaryCorners();
  cutAtBoundary();
  std::vector<const Chain*> rings;
  fillStrips(rings);
  fillBands();
  fillRings(rings);
  recountDropped();
  TMESH_TRACE("quad extraction: " << chains_.size() << " holes, " << x_.filledHoles_ << " filled (" << rings.size()
                                  << " closed)");
}

/// The sides of the quads so far (in a fixed order), and the hole sides: the reverse of every side that has no quad
/// across and does not run along the boundary. False if there is none.
bool HoleFiller::collectSides() {
  std::unordered_set<std::uint64_t> alongBoundary;
  std::vector<HoleSide> sides;
  for (size_t fq = 0; fq < x_.faces_.size(); ++fq) {
    if (!x_.info_[fq].keep) continue;
    for (int h : x_.faces_[fq]) {
      const int a = x_.slotOwner_[h], b = x_.heDest_[h];
      used_.insert(sideKey(a, b));
      if (x_.heBoundary_[h]) alongBoundary.insert(sideKey(a, b));
      sides.push_back({a, b, x_.heFeature_[h], h, x_.heTwin_[h]});
    }
  }
  for (const FilledQuad& fq : x_.filled_)
    for (int k = 0; k < 4; ++k) {
      used_.insert(sideKey(fq.g[k], fq.g[(k + 1) % 4]));
      sides.push_back({fq.g[k], fq.g[(k + 1) % 4], fq.feature[k]});
    }
  for (const HoleSide& s : sides)
    if (!used_.count(sideKey(s.b, s.a)) && !alongBoundary.count(sideKey(s.a, s.b)))
      hole_.push_back({s.b, s.a, s.feature, s.slotAtB, s.slotAtA});
  filled_.assign(hole_.size(), 0);
  return !hole_.empty();
}

/// The hole side after side i. Where two holes meet at a corner (two sides leave it), the first one clockwise from
/// where i came in, as a face walk turns; where that is not known (sides of filled quads), known becomes false.
int HoleFiller::next(int i, bool& known, const std::unordered_map<int, std::vector<int>>& leaving) const {
  const auto l = leaving.find(hole_[size_t(i)].b);
  if (l == leaving.end()) return -1;
  if (l->second.size() == 1) return l->second.front();
  const int in = hole_[size_t(i)].slotAtB;
  int best = -1, bestTurn = 0;
  for (int j : l->second) {
    const int out = hole_[size_t(j)].slotAtA;
    if (in < 0 || out < 0 || x_.slotOwner_[in] != x_.slotOwner_[out]) {
      known = false;
      return l->second.front();
    }
    const GridVertex& gv = x_.grid_[x_.slotOwner_[in]];
    const int turn = ((in - out) % gv.slotCount + gv.slotCount) % gv.slotCount; // clockwise steps from in to out
    if (best < 0 || turn < bestTurn) best = j, bestTurn = turn;
  }
  return best;
}

/// Chains of hole sides: from a corner with no hole side arriving, then the closed ones.
void HoleFiller::chainSides() {
  std::unordered_map<int, std::vector<int>> leaving;
  std::unordered_set<int> arriving;
  for (int i = 0; i < int(hole_.size()); ++i) leaving[hole_[size_t(i)].a].push_back(i), arriving.insert(hole_[size_t(i)].b);
  std::vector<char> taken(hole_.size(), 0);
  auto follow = [&](int i0) {
    Chain c;
    for (int i = i0; i >= 0 && !taken[size_t(i)];) {
      taken[size_t(i)] = 1;
      c.sides.push_back(i);
      i = next(i, c.simple, leaving);
      if (i == i0) c.closed = true;
    }
    chains_.push_back(std::move(c));
  };
  for (int i = 0; i < int(hole_.size()); ++i)
    if (!taken[size_t(i)] && !arriving.count(hole_[size_t(i)].a)) follow(i);
  for (int i = 0; i < int(hole_.size()); ++i)
    if (!taken[size_t(i)]) follow(i);
}

/// Whether quad corner g lies on the boundary, and where: its loop and arc length.
bool HoleFiller::onBoundary(int g, int& loop, double& s) const {
  if (g >= nGrid_) return false;
  const Loc& L = x_.grid_[g].loc;
  if (L.cls == 2) {
    const int v = x_.mesh_.F(L.f, L.idx);
    loop = bl_.loopOf[v];
    if (loop < 0) return false;
    s = bl_.length[size_t(loop)][size_t(bl_.position[v])];
    return true;
  }
  if (L.cls != 1 || x_.nbr_[3 * L.f + L.idx] >= 0) return false;
  const int v = x_.mesh_.F(L.f, L.idx);
  loop = bl_.loopOf[v];
  if (loop < 0 || bl_.face[v] != L.f) return false;
  const P2 c0 = x_.corner(L.f, L.idx), c1 = x_.corner(L.f, L.idx + 1);
  const double t = double(dot(L.p - c0, c1 - c0)) / double(dot(c1 - c0, c1 - c0));
  const std::vector<double>& len = bl_.length[size_t(loop)];
  const size_t i = size_t(bl_.position[v]);
  s = len[i] + t * (len[i + 1] - len[i]);
  return true;
}

void HoleFiller::noteBoundaryCorners() {
  cornersOnLoop_.assign(bl_.loops.size(), {});
  std::unordered_set<int> seen;
  auto note = [&](int g) {
    int loop = -1;
    double s = 0;
    if (seen.insert(g).second && onBoundary(g, loop, s)) cornersOnLoop_[size_t(loop)].push_back(s);
  };
  for (size_t fq = 0; fq < x_.faces_.size(); ++fq)
    if (x_.info_[fq].keep)
      for (int h : x_.faces_[fq]) note(x_.slotOwner_[h]);
  for (const FilledQuad& fq : x_.filled_)
    for (int g : fq.g) note(g);
}

/// A chain that touches the boundary between its ends is a chain of holes, one between each two such corners; a
/// closed one is opened at its first corner on the boundary.
void HoleFiller::cutAtBoundary() {
  std::vector<Chain> pieces;
  for (Chain& c : chains_) {
    std::vector<size_t> cuts; // sides starting at a corner on the boundary
    for (size_t j = 0; j < c.sides.size(); ++j) {
      int loop = -1;
      double at = 0;
      if ((c.closed || j > 0) && onBoundary(hole_[size_t(c.sides[j])].a, loop, at)) cuts.push_back(j);
    }
    if (!c.simple || cuts.empty()) {
      pieces.push_back(std::move(c));
      continue;
    }
    if (c.closed) {
      const size_t offset = cuts.front();
      std::rotate(c.sides.begin(), c.sides.begin() + long(offset), c.sides.end());
      for (size_t& j : cuts) j -= offset;
      c.closed = false;
    }
    cuts.push_back(c.sides.size());
    for (size_t k = 0, from = 0; k < cuts.size(); from = cuts[k++])
      if (cuts[k] > from) {
        Chain piece;
        piece.sides.assign(c.sides.begin() + long(from), c.sides.begin() + long(cuts[k]));
        pieces.push_back(std::move(piece));
      }
  }
  chains_ = std::move(pieces);
}

/// A new quad corner at arc length s of a boundary loop.
int HoleFiller::boundaryPoint(int loop, double s) {
  const std::vector<double>& len = bl_.length[size_t(loop)];
  s = wrap(s, len.back());
  const size_t i =
      std::min<size_t>(size_t(std::upper_bound(len.begin(), len.end(), s) - len.begin()), len.size() - 1) - 1;
  const int v = bl_.loops[size_t(loop)][i];
  const double t = std::clamp((s - len[i]) / std::max(len[i + 1] - len[i], 1e-300), 0.0, 1.0);
  BoundaryPoint p;
  p.f = bl_.face[v];
  p.bary = Eigen::Vector3d::Zero();
  p.bary[bl_.local[v]] = 1 - t;
  p.bary[(bl_.local[v] + 1) % 3] = t;
  x_.boundaryPoints_.push_back(p);
  return nGrid_ + int(x_.boundaryPoints_.size()) - 1;
}

/// Arc lengths (from `from`) of the loop's corners (Features::isFeatureCorner) inside (from, from + span), sorted.
std::vector<double> HoleFiller::cornersIn(int loop, double from, double span) const {
  const std::vector<int>& verts = bl_.loops[size_t(loop)];
  const double total = bl_.length[size_t(loop)].back(), eps = 1e-9 * total;
  std::vector<double> corners;
  if (!x_.features_.isFeatureCorner.empty())
    for (size_t i = 0; i < verts.size(); ++i) {
      const double d = wrap(bl_.length[size_t(loop)][i] - from, total);
      if (x_.features_.isFeatureCorner[size_t(verts[i])] && d > eps && d < span - eps) corners.push_back(d);
    }
  std::sort(corners.begin(), corners.end());
  return corners;
}

/// Arc lengths of `count` points in (from, from + span) along a loop: at its corners in the span first, as long as
/// there are no more of them than points, the others spread evenly over the pieces between.
std::vector<double> HoleFiller::spread(int loop, double from, double span, int count) const {
  std::vector<double> corners = cornersIn(loop, from, span);
  if (int(corners.size()) > count) corners.clear();
  std::vector<double> ends{0.0};
  ends.insert(ends.end(), corners.begin(), corners.end());
  ends.push_back(span);
  std::vector<int> inPiece(ends.size() - 1, 0); // points inside each piece between fixed ones
  for (int left = count - int(corners.size()); left > 0; --left) {
    size_t best = 0;
    for (size_t j = 1; j < inPiece.size(); ++j)
      if ((ends[j + 1] - ends[j]) / (inPiece[j] + 1) > (ends[best + 1] - ends[best]) / (inPiece[best] + 1)) best = j;
    ++inPiece[best];
  }
  std::vector<double> at;
  for (size_t j = 0; j < inPiece.size(); ++j) {
    if (j > 0) at.push_back(from + ends[j]);
    for (int i = 1; i <= inPiece[j]; ++i) at.push_back(from + ends[j] + (ends[j + 1] - ends[j]) * i / (inPiece[j] + 1));
  }
  return at;
}

/// The quads filled since (quads, points) make the hole of chain c a quad mesh with the others only if none of their
/// sides is a side of another quad in the same direction (two sides between the same corners are one side of the quad
/// mesh); then c is filled, otherwise they are taken back.
void HoleFiller::commit(const Chain& c, size_t quads, size_t points) {
  std::unordered_set<std::uint64_t> added;
  bool manifold = x_.filled_.size() > quads;
  for (size_t q = quads; q < x_.filled_.size() && manifold; ++q)
    for (int k = 0; k < 4 && manifold; ++k) {
      const std::array<int, 4>& g = x_.filled_[q].g;
      const std::uint64_t key = sideKey(g[size_t(k)], g[size_t(k + 1) % 4]);
      manifold = g[size_t(k)] != g[size_t(k + 2) % 4] && g[size_t(k)] != g[size_t(k + 1) % 4] && !used_.count(key) &&
                 added.insert(key).second;
    }
  if (!manifold) {
    x_.filled_.resize(quads);
    x_.boundaryPoints_.resize(points);
    return;
  }
  used_.insert(added.begin(), added.end());
  for (int i : c.sides) filled_[size_t(i)] = 1;
  ++x_.filledHoles_;
}

/// Appends the corners of chain c but its last (g) and its sides' feature flags.
void HoleFiller::addChain(const Chain& c, std::vector<int>& g, std::vector<char>& feature) const {
  for (int i : c.sides) g.push_back(hole_[size_t(i)].a), feature.push_back(hole_[size_t(i)].feature);
}

/// Strips: a chain from the boundary to the boundary and the boundary piece between its ends (from the last corner to
/// the first, the surface on the left) in n - 2 sides for n >= 3 chain sides (the polygon stays even and the ladder a
/// strip; 2 for 2, 3 for 1). A chain that leaves the boundary and comes back to the same corner goes around a whole
/// boundary loop (pinched there): the strip runs from that corner around the loop back to it. Closed chains are left
/// for fillRings.
void HoleFiller::fillStrips(std::vector<const Chain*>& rings) {
  for (const Chain& c : chains_) {
    if (!c.simple) continue;
    if (c.closed) {
      rings.push_back(&c);
      continue;
    }
    const int first = hole_[size_t(c.sides.front())].a, last = hole_[size_t(c.sides.back())].b;
    int loop0 = -1, loop1 = -1;
    double s0 = 0, s1 = 0;
    const bool pinched = first == last;
    if (!onBoundary(first, loop0, s0) || !onBoundary(last, loop1, s1) || loop0 != loop1 ||
        !bl_.usable[size_t(loop0)] || (pinched && c.sides.size() < 4))
      continue;
    const double total = bl_.length[size_t(loop0)].back(), span = pinched ? total : wrap(s0 - s1, total);
    const double eps = 1e-9 * total;
    bool clear = span > eps; // no other quad corner on the piece
    for (double s : cornersOnLoop_[size_t(loop0)]) {
      const double d = wrap(s - s1, total);
      clear = clear && !(d > eps && d < span - eps);
    }
    if (!clear) continue;
    const int n = int(c.sides.size());
    int m = (n >= 3 ? n - 2 : 4 - n) - 1;
    // No point: the boundary piece is one side from the last corner to the first; two sides between the same corners
    // (another quad's) would be one side of the quad mesh, so it gets two points then.
    if (m == 0 && (used_.count(sideKey(first, last)) || used_.count(sideKey(last, first)))) m = 2;
    const int corners = int(cornersIn(loop0, s1, span).size()); // each a point: as many more as the parity allows
    if (corners > m) m = corners + (corners - m) % 2;
    const size_t quads = x_.filled_.size(), points = x_.boundaryPoints_.size();
    std::vector<int> g;
    std::vector<char> feature;
    addChain(c, g, feature);
    g.push_back(last), feature.push_back(1);
    for (double at : spread(loop0, s1, span, m)) g.push_back(boundaryPoint(loop0, at)), feature.push_back(1);
    x_.fillPolygon(g, feature, pinched ? n : -1);
    commit(c, quads, points);
  }
}

/// Bands: the other open chains with both ends on the boundary bound holes with several of them (a band of cut cells
/// from one boundary loop to another: two chains and a boundary piece at each end). From the last corner of a chain
/// the boundary leads, surface on the left, to the next quad corner on it; where that is the first corner of another
/// chain, the hole goes on along that one. A cycle of chains and the boundary pieces between them is filled like a
/// strip; each piece gets points about a chain side apart (and its corners), one more on the longest for parity.
void HoleFiller::fillBands() {
  const int nc = int(chains_.size());
  std::vector<End> from(static_cast<size_t>(nc)), to(static_cast<size_t>(nc));
  std::vector<char> candidate(static_cast<size_t>(nc), 0);
  for (int k = 0; k < nc; ++k) {
    const Chain& c = chains_[size_t(k)];
    if (c.closed || !c.simple || filled_[size_t(c.sides.front())]) continue;
    End& a = from[size_t(k)];
    End& b = to[size_t(k)];
    candidate[size_t(k)] = onBoundary(hole_[size_t(c.sides.front())].a, a.loop, a.s) &&
                           onBoundary(hole_[size_t(c.sides.back())].b, b.loop, b.s) && bl_.usable[size_t(a.loop)] &&
                           bl_.usable[size_t(b.loop)];
  }
  // The chain the boundary leads to from the end of chain k, and how far (-1: none, another quad corner is first).
  auto successor = [&](int k, double& distance) {
    const End& e = to[size_t(k)];
    const double total = bl_.length[size_t(e.loop)].back(), eps = 1e-9 * total;
    int best = -1;
    distance = INFINITY;
    for (int j = 0; j < nc; ++j) {
      if (!candidate[size_t(j)] || from[size_t(j)].loop != e.loop) continue;
      double d = wrap(from[size_t(j)].s - e.s, total);
      if (d < eps || d > total - eps) d = j == k ? total : 0;
      if (d < distance) distance = d, best = j;
    }
    for (double s : cornersOnLoop_[size_t(e.loop)]) {
      const double d = wrap(s - e.s, total);
      if (d > eps && d < total - eps && d < distance - eps) return -1;
    }
    return best;
  };
  std::vector<char> seen(static_cast<size_t>(nc), 0);
  for (int k0 = 0; k0 < nc; ++k0) {
    if (!candidate[size_t(k0)] || seen[size_t(k0)]) continue;
    std::vector<int> cycle;
    std::vector<double> gap;
    int k = k0;
    while (k >= 0 && !seen[size_t(k)]) {
      seen[size_t(k)] = 1;
      cycle.push_back(k);
      double d = 0;
      k = successor(k, d);
      gap.push_back(d);
    }
    if (k != k0 || cycle.size() < 2) continue;
    double side = 0;
    int sides = 0;
    for (int j : cycle)
      for (int i : chains_[size_t(j)].sides)
        side += (x_.gridPosition(hole_[size_t(i)].b) - x_.gridPosition(hole_[size_t(i)].a)).norm(), ++sides;
    side /= std::max(sides, 1);
    std::vector<int> points(cycle.size(), 0);
    int corners = 0, longest = -1;
    for (size_t j = 0; j < cycle.size(); ++j) {
      if (gap[j] <= 0) continue;
      const End& e = to[size_t(cycle[j])];
      const int atCorners = int(cornersIn(e.loop, e.s, gap[j]).size());
      points[j] = std::max(atCorners, int(std::lround(gap[j] / std::max(side, 1e-300))) - 1);
      if (longest < 0 || gap[j] > gap[size_t(longest)]) longest = int(j);
      corners += points[j] + 1; // its points and the chain's last corner
    }
    if ((sides + corners) % 2 != 0) {
      if (longest < 0) continue;
      ++points[size_t(longest)];
    }
    const size_t quads = x_.filled_.size(), mark = x_.boundaryPoints_.size();
    std::vector<int> g;
    std::vector<char> feature;
    Chain all;
    for (size_t j = 0; j < cycle.size(); ++j) {
      const Chain& c = chains_[size_t(cycle[j])];
      addChain(c, g, feature);
      all.sides.insert(all.sides.end(), c.sides.begin(), c.sides.end());
      if (gap[j] <= 0) continue;
      g.push_back(hole_[size_t(c.sides.back())].b), feature.push_back(1);
      const End& e = to[size_t(cycle[j])];
      for (double at : spread(e.loop, e.s, gap[j], points[j])) g.push_back(boundaryPoint(e.loop, at)), feature.push_back(1);
    }
    x_.fillPolygon(g, feature);
    commit(all, quads, mark);
  }
}

/// Rings: a boundary loop with no quad corner is inside the nearest closed chain (by the mean distance of its corners
/// to the loop's vertices): one ring of quads between them. The other closed chains bound disks (fillPolygon).
void HoleFiller::fillRings(const std::vector<const Chain*>& rings) {
  std::vector<int> ringLoop(rings.size(), -1);
  for (int loop = 0; loop < int(bl_.loops.size()); ++loop) {
    if (!cornersOnLoop_[size_t(loop)].empty() || !bl_.usable[size_t(loop)]) continue;
    int best = -1;
    double bestDistance = 0;
    for (int r = 0; r < int(rings.size()); ++r) {
      if (ringLoop[size_t(r)] >= 0) continue;
      double sum = 0;
      for (int i : rings[size_t(r)]->sides) {
        const Eigen::Vector3d x = x_.gridPosition(hole_[size_t(i)].a);
        double nearest = INFINITY;
        for (int v : bl_.loops[size_t(loop)]) nearest = std::min(nearest, (x_.mesh_.V.row(v).transpose() - x).norm());
        sum += nearest;
      }
      const double mean = sum / double(rings[size_t(r)]->sides.size());
      if (best < 0 || mean < bestDistance) best = r, bestDistance = mean;
    }
    if (best >= 0) ringLoop[size_t(best)] = loop;
  }
  for (size_t r = 0; r < rings.size(); ++r) {
    const Chain& c = *rings[r];
    const int n = int(c.sides.size());
    std::vector<int> g;
    std::vector<char> feature;
    addChain(c, g, feature);
    const size_t quads = x_.filled_.size(), mark = x_.boundaryPoints_.size();
    if (ringLoop[r] < 0) {
      x_.fillPolygon(g, feature);
    } else if (n >= 3) {
      const int loop = ringLoop[r];
      const std::vector<int>& verts = bl_.loops[size_t(loop)];
      const Eigen::Vector3d x0 = x_.gridPosition(g[0]);
      size_t nearest = 0;
      for (size_t i = 1; i < verts.size(); ++i)
        if ((x_.mesh_.V.row(verts[i]).transpose() - x0).norm() <
            (x_.mesh_.V.row(verts[nearest]).transpose() - x0).norm())
          nearest = i;
      const double total = bl_.length[size_t(loop)].back(), s0 = bl_.length[size_t(loop)][nearest];
      std::vector<int> b(static_cast<size_t>(n));
      std::vector<double> at{s0}; // forward from s0; b runs backward: b[0] at s0, b[1] the last of them, ...
      for (double a : spread(loop, s0, total, n - 1)) at.push_back(a);
      for (int i = 0; i < n; ++i) b[size_t(i)] = boundaryPoint(loop, at[size_t((n - i) % n)]);
      for (int i = 0; i < n; ++i) {
        const size_t j = size_t((i + 1) % n);
        x_.filled_.push_back(FilledQuad{{g[size_t(i)], g[j], b[j], b[size_t(i)]}, {feature[size_t(i)], 0, 1, 0}});
      }
    }
    commit(c, quads, mark);
  }
}

/// What is left as holes: every dropped walk while a hole side is left open, else none (a walk whose hole sides are
/// all filled is closed over).
void HoleFiller::recountDropped() {
  std::unordered_set<std::uint64_t> open, closed;
  for (size_t i = 0; i < hole_.size(); ++i) {
    (filled_[i] ? closed : open).insert(sideKey(hole_[i].a, hole_[i].b));
    if (filled_[i]) continue;
    x_.openHolePoints_.push_back(hole_[i].a);
    x_.openHolePoints_.push_back(hole_[i].b);
  }
  if (open.empty()) {
    x_.dropped_ = 0;
    return;
  }
  for (const std::vector<int>& walk : x_.droppedWalks_) {
    bool anyClosed = false, anyOpen = false;
    for (int h : walk) {
      const std::uint64_t k = sideKey(x_.slotOwner_[h], x_.heDest_[h]);
      anyClosed = anyClosed || closed.count(k);
      anyOpen = anyOpen || open.count(k);
    }
    if (anyClosed && !anyOpen) --x_.dropped_;
  }
}

void Extractor::fillHoles() { HoleFiller(*this).run(); }

/// Triangles whose own cell is no quad (in a hole, or a walk fill.cpp filled) take the filled quad nearest to their
/// centroid (corner centroids on the surface, by a uniform grid of their bounding box) when it is nearer than the quad
/// they have and its corners are counter-clockwise there; their corners in its frame are the inverse of its bilinear map (Gauss-Newton, from its centre).
void Extractor::moveIntoFilledQuads(QuadMesh& qm, const std::vector<char>& inOwnCell) const {
  const int nFilled = int(filled_.size());
  if (nFilled == 0) return;
  auto cornerOf = [&](int q, int k) { return gridPosition(qm.Q(q, k)); }; // (Q still holds grid point indices)
  auto centreOf = [&](int q) {
    Eigen::Vector3d c = Eigen::Vector3d::Zero();
    for (int k = 0; k < 4; ++k) c += cornerOf(q, k) / 4;
    return c;
  };
  // Bucket the filled quads' centres; the bucket size is their mean diagonal.
  std::vector<Eigen::Vector3d> centre(static_cast<size_t>(nFilled));
  Eigen::Vector3d lo = Eigen::Vector3d::Constant(INFINITY), hi = -lo;
  double size = 0;
  for (int i = 0; i < nFilled; ++i) {
    centre[size_t(i)] = centreOf(nq_ + i);
    lo = lo.cwiseMin(centre[size_t(i)]), hi = hi.cwiseMax(centre[size_t(i)]);
    size += (cornerOf(nq_ + i, 2) - cornerOf(nq_ + i, 0)).norm() / nFilled;
  }
  size = std::max(size, 1e-12 * std::max(1.0, (hi - lo).norm()));
  auto cellOf = [&](const Eigen::Vector3d& x) {
    return std::array<long, 3>{long(std::floor((x.x() - lo.x()) / size)), long(std::floor((x.y() - lo.y()) / size)),
                               long(std::floor((x.z() - lo.z()) / size))};
  };
  auto hash = [](const std::array<long, 3>& c) {
    return std::uint64_t(c[0]) * 73856093u ^ std::uint64_t(c[1]) * 19349663u ^ std::uint64_t(c[2]) * 83492791u;
  };
  std::unordered_map<std::uint64_t, std::vector<int>> bucket;
  for (int i = 0; i < nFilled; ++i) bucket[hash(cellOf(centre[size_t(i)]))].push_back(i);
  for (int f = 0; f < nF_; ++f) {
    if (inOwnCell[size_t(f)]) continue;
    const Eigen::Vector3d x = (mesh_.V.row(mesh_.F(f, 0)) + mesh_.V.row(mesh_.F(f, 1)) + mesh_.V.row(mesh_.F(f, 2)))
                                  .transpose() / 3;
    const std::array<long, 3> c = cellOf(x);
    int best = -1;
    double bestDistance = qm.triangleQuad[f] >= 0 ? (centreOf(qm.triangleQuad[f]) - x).norm() : INFINITY;
    for (long dx = -1; dx <= 1; ++dx)
      for (long dy = -1; dy <= 1; ++dy)
        for (long dz = -1; dz <= 1; ++dz) {
          const auto it = bucket.find(hash({c[0] + dx, c[1] + dy, c[2] + dz}));
          if (it == bucket.end()) continue;
          for (int i : it->second)
            if ((centre[size_t(i)] - x).norm() < bestDistance) best = i, bestDistance = (centre[size_t(i)] - x).norm();
        }
    if (best < 0) continue;
    const int q = nq_ + best;
    Eigen::Vector3d p[4];
    for (int k = 0; k < 4; ++k) p[k] = cornerOf(q, k);
    Eigen::Matrix<double, 3, 2> corners;
    for (int k = 0; k < 3; ++k) {
      const Eigen::Vector3d y = mesh_.V.row(mesh_.F(f, k)).transpose();
      Eigen::Vector2d st(0.5, 0.5);
      for (int it = 0; it < 8; ++it) {
        const double s = st.x(), t = st.y();
        const Eigen::Vector3d b = (1 - s) * (1 - t) * p[0] + s * (1 - t) * p[1] + s * t * p[2] + (1 - s) * t * p[3];
        Eigen::Matrix<double, 3, 2> J;
        J.col(0) = (1 - t) * (p[1] - p[0]) + t * (p[2] - p[3]);
        J.col(1) = (1 - s) * (p[3] - p[0]) + s * (p[2] - p[1]);
        const Eigen::Matrix2d JtJ = J.transpose() * J;
        if (std::abs(JtJ.determinant()) < 1e-30) break;
        st -= JtJ.ldlt().solve(J.transpose() * (b - y));
      }
      corners.row(k) = st.transpose();
    }
    // Kept only counter-clockwise in the filled quad's (s, t) (a large quad or one bent over a crease can fold the
    // inverse of its bilinear map); otherwise the triangle stays in the quad it has, where it is counter-clockwise.
    const Eigen::RowVector2d d1 = corners.row(1) - corners.row(0), d2 = corners.row(2) - corners.row(0);
    if (qm.triangleQuad[f] >= 0 && !(d1.x() * d2.y() - d1.y() * d2.x() > 0)) continue;
    qm.triangleCornerInQuad.block(3 * f, 0, 3, 2) = corners;
    qm.triangleQuad[f] = q;
    qm.triangleQuads[size_t(f)].push_back(q); // (sorted after)
  }
}

} // namespace tmesh::qex
