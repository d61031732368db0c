/// Exact extraction of the fine integer-grid quad mesh from a seamless parametrization.
/// Paper: Myles et al. 2010, Section 5.1 ("Implementation"); algorithm after Ebke, Bommes, Campen, Kobbelt 2013,
/// "QEx: Robust quad mesh extraction".
///
/// Robustness comes from exact arithmetic instead of QEx's sanitization: every corner (u, v) is quantized to a dyadic
/// grid and the transitions are re-imposed exactly on the quantized values, so every predicate below (point in
/// triangle, on edge, at vertex, side of an iso-line, direction in a corner's cone) is an exact integer test.
///
/// Coordinates are int64 in units of 1 / kUnit of a parametric unit with kUnit = 3 * 2^20. Corners are multiples of
/// 3 (the dyadic grid 2^-20), so triangle centroids are exact integers too; integer translations, rotations by 90
/// degrees and cell centres (half-integers) stay exact. Products use __int128.
///
/// Steps: (1) quantize and make the charts exactly consistent around every vertex (a cone vertex gets the exact fixed
/// point of its holonomy); (2) grid points, each found once in the chart of its owner (triangle, edge, vertex);
/// (3) from each grid point, the iso-line directions that leave it ("slots", ordered counter-clockwise) and a trace of
/// each to the next grid point across triangles, through vertices, along edges and through seams; (4) faces by
/// walking the traced edges with a consistent turn; (5) per quad a trace from a corner to the cell centre fixes its
/// chart (quadFace, quadCell) and the corner numbering; (6) per triangle a trace from its centroid to the centre of
/// the cell holding it gives triangleQuad and triangleCornerInQuad.

#include "tmesh/quad_mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <sstream>

namespace tmesh {
namespace {

using i64 = std::int64_t;
using i128 = __int128;

constexpr int kDyadicBits = 20;
constexpr i64 kUnit = i64(3) << kDyadicBits; // one parametric unit
constexpr i64 kHalf = kUnit / 2;
constexpr char kSectorExterior = 0;  // outside the surface (at the boundary)
constexpr char kSectorQuad = 1;      // a 90-degree quad corner
constexpr char kSectorDegenerate = 2; // anything else (next to a parametrization defect)
constexpr double kMaxCoordinate = 1e7;         // |uv| bound (parametric units) keeping int64 far from overflow

struct P2 {
  i64 x = 0, y = 0;
};
inline P2 operator+(P2 a, P2 b) { return {a.x + b.x, a.y + b.y}; }
inline P2 operator-(P2 a, P2 b) { return {a.x - b.x, a.y - b.y}; }
inline P2 operator-(P2 a) { return {-a.x, -a.y}; }
inline bool operator==(P2 a, P2 b) { return a.x == b.x && a.y == b.y; }
inline bool operator!=(P2 a, P2 b) { return !(a == b); }
/// R^r p with R the counter-clockwise rotation by 90 degrees.
inline P2 rot(P2 p, int r) {
  switch (r & 3) {
  case 0: return p;
  case 1: return {-p.y, p.x};
  case 2: return {-p.x, -p.y};
  default: return {p.y, -p.x};
  }
}
inline i128 cross(P2 a, P2 b) { return i128(a.x) * b.y - i128(a.y) * b.x; }
inline i128 dot(P2 a, P2 b) { return i128(a.x) * b.x + i128(a.y) * b.y; }
inline i128 orient(P2 a, P2 b, P2 c) { return cross(b - a, c - a); }
inline int sgn(i128 v) { return (v > 0) - (v < 0); }
inline i64 floorDiv(i64 a, i64 b) { // b > 0
  i64 q = a / b;
  return (a % b != 0 && a < 0) ? q - 1 : q;
}
inline bool isGridPoint(P2 p) { return p.x % kUnit == 0 && p.y % kUnit == 0; }
inline P2 axis(int j) { return rot(P2{kUnit, 0}, j); }
/// Index j of an axis direction (kUnit * R^j (1, 0)), -1 if none.
inline int axisIndex(P2 d) {
  for (int j = 0; j < 4; ++j)
    if (d == axis(j)) return j;
  return -1;
}

/// Chart change p -> R^r p + t.
struct Xf {
  int r = 0;
  P2 t;
  P2 operator()(P2 p) const { return rot(p, r) + t; }
  P2 dir(P2 d) const { return rot(d, r); }
  bool isIdentity() const { return (r & 3) == 0 && t.x == 0 && t.y == 0; }
};
/// second o first.
inline Xf compose(const Xf& second, const Xf& first) { return {(first.r + second.r) & 3, second(first.t)}; }
inline Xf inverse(const Xf& a) {
  int ri = (4 - (a.r & 3)) & 3;
  return {ri, -rot(a.t, ri)};
}

/// A point of a triangle's closure: cls 0 interior, 1 on local edge idx (corner idx -> idx+1), 2 at corner idx.
struct Loc {
  int f = -1;
  int cls = -1;
  int idx = -1;
  P2 p;
};

/// State of a trace: a segment X -> Y in the chart of triangle f; mode 0 crosses f's interior, mode 1 runs along
/// local edge `edge` towards corner `target`. acc maps the chart where the trace started to f's chart.
struct Walk {
  int f = -1;
  int mode = 0;
  int edge = -1;
  int target = -1;
  P2 X, Y;
  Xf acc;
};

struct TraceOut {
  Loc end;       ///< where Y lies, in the chart of end.f
  P2 dir;        ///< Y - X in the chart of end.f
  Xf acc;        ///< start chart -> chart of end.f
  bool feature = false; ///< the whole segment runs along feature (or boundary) edges
};

struct Key {
  int type, id;
  i64 x, y;
  bool operator==(const Key& o) const { return type == o.type && id == o.id && x == o.x && y == o.y; }
};

struct Slot {
  Loc at;      ///< the grid point in the chart of the triangle the iso-line starts into
  P2 dir;      ///< axis direction (length kUnit) in that chart
  Walk start;  ///< trace start state
};

struct GridVertex {
  Loc loc;            ///< position in the owner's chart (owner triangle / canonical triangle of edge or vertex)
  int slotBegin = 0;  ///< slots (= outgoing half-edges) slotBegin .. slotBegin + slotCount - 1, counter-clockwise
  int slotCount = 0;
};

class Extractor {
public:
  Extractor(const Mesh& mesh, const Parametrization& param, const Features& features,
            const ProgressCallback& progress)
      : mesh_(mesh), param_(param), features_(features), progress_(progress) {}

  QuadMesh run();

private:
  const Mesh& mesh_;
  const Parametrization& param_;
  const Features& features_;
  const ProgressCallback& progress_;

  int nF_ = 0, nV_ = 0, nE_ = 0;
  std::vector<int> nbr_, nbrLocal_, edgeOf_; // per local edge 3 f + k (corner k -> k + 1)
  std::vector<Xf> xf_;                       // chart f -> chart nbr across local edge k
  std::vector<P2> c_;                        // quantized corners, 3 f + k
  std::vector<int> canonEdgeFace_, canonEdgeLocal_; // per edge: the triangle whose chart owns its grid points
  std::vector<int> canonCorner_;             // per vertex: 3 f + k; on the boundary, the clockwise-most corner
  std::vector<char> trivialHolonomy_;        // per vertex: charts around it fit together without rotation
  std::vector<char> isFeature_;              // per edge

  std::vector<GridVertex> grid_;
  std::vector<Slot> slots_;
  std::vector<char> sectorValid_; // per slot: kind of the sector from this slot to the next (ccw)
  std::vector<char> regular_;     // per vertex: interior with 360 degrees of parametric angle and trivial holonomy
  std::vector<int> slotOwner_;    // per slot: grid vertex
  // Grid points by owner: a vertex's (-1: none), and the range of those added while scanning triangle f (its interior
  // points and the points on the edges whose canonical triangle it is), with their keys.
  std::vector<int> vertexGrid_, faceGridBegin_;
  std::vector<Key> gridKey_;
  int gridPointAt(const Loc& L) const;
  /// Owner of a key: the triangle whose scan finds its point (for an edge, the edge's canonical triangle), or nF_ +
  /// the vertex.
  int ownerOf(const Key& k) const { return k.type == 2 ? nF_ + k.id : k.type == 0 ? k.id : canonEdgeFace_[k.id]; }

  P2 corner(int f, int k) const { return c_[3 * f + (k % 3)]; }

  void buildTopology();
  void quantize();
  Loc classify(int f, P2 p) const;
  int inCone(int f, int k, P2 d) const;
  bool fanSearch(int f, int k, P2 d, bool ccwOnly, int& fo, int& ko, Xf& xo, int& res) const;
  void setFromCone(Walk& w, int f, int k, int res) const;
  bool canonicalStart(const Loc& at, P2 d, bool ccwOnly, Walk& w) const;
  bool passVertex(Walk& w, int k) const;
  bool trace(Walk w, TraceOut& out, std::vector<int>* crossed) const;
  Key keyOf(const Loc& L) const;
  Xf toKeyChart(const Loc& L) const;
  Xf fanTransform(int f, int k, int target) const;
  void findGridPoints();
  void addSlots(int g);
  std::string describeWalk(const std::vector<int>& path) const;
};

/// Diagnostic text for a face walk: grid points (owner, 3D position) and the slots taken.
std::string Extractor::describeWalk(const std::vector<int>& path) const {
  std::ostringstream os;
  const char* kinds[] = {"triangle", "edge", "vertex"};
  for (int h : path) {
    const GridVertex& g = grid_[slotOwner_[h]];
    const Loc& L = g.loc;
    int owner = L.cls == 0 ? L.f : L.cls == 1 ? edgeOf_[3 * L.f + L.idx] : mesh_.F(L.f, L.idx);
    Eigen::RowVector3d x = Eigen::RowVector3d::Zero();
    double area = double(orient(corner(L.f, 0), corner(L.f, 1), corner(L.f, 2)));
    for (int k = 0; k < 3; ++k)
      x += double(orient(corner(L.f, k + 1), corner(L.f, k + 2), L.p)) / area * mesh_.V.row(mesh_.F(L.f, k));
    os << "[grid point " << slotOwner_[h] << " on " << kinds[L.cls] << " " << owner << " at (" << x << "), uv ("
       << double(L.p.x) / kUnit << ", " << double(L.p.y) / kUnit << ") of triangle " << L.f << ", slot "
       << h - g.slotBegin << "/" << g.slotCount << " towards " << axisIndex(slots_[h].dir) << " in triangle "
       << slots_[h].start.f << "] ";
  }
  return os.str();
}

void Extractor::buildTopology() {
  const TriMesh& om = mesh_.om;
  nF_ = mesh_.numFaces();
  nV_ = mesh_.numVertices();
  nE_ = mesh_.numEdges();
  nbr_.assign(3 * nF_, -1);
  nbrLocal_.assign(3 * nF_, -1);
  edgeOf_.assign(3 * nF_, -1);
  xf_.assign(3 * nF_, Xf{});
  std::vector<int> heOf(3 * nF_, -1);
  auto localOf = [&](int f, int v) {
    for (int k = 0; k < 3; ++k)
      if (mesh_.F(f, k) == v) return k;
    TMESH_CHECK(false, "vertex " << v << " is not a corner of triangle " << f);
    return -1;
  };
  for (int f = 0; f < nF_; ++f) {
    for (auto h : om.fh_range(om.face_handle(f))) {
      int k = localOf(f, om.from_vertex_handle(h).idx());
      TMESH_CHECK(mesh_.F(f, (k + 1) % 3) == om.to_vertex_handle(h).idx(), "face " << f << " corner order mismatch");
      heOf[3 * f + k] = h.idx();
      edgeOf_[3 * f + k] = om.edge_handle(h).idx();
      auto oh = om.opposite_halfedge_handle(h);
      if (!om.is_boundary(oh)) {
        int g = om.face_handle(oh).idx();
        nbr_[3 * f + k] = g;
        nbrLocal_[3 * f + k] = localOf(g, om.from_vertex_handle(oh).idx());
      }
    }
  }
  // Transitions.
  TMESH_REQUIRE(int(param_.edgeRotation.size()) == nE_ && param_.edgeTranslation.rows() == nE_ &&
                    param_.edgeTranslation.cols() == 2,
                "quad extraction: the parametrization has " << param_.edgeRotation.size() << " edge rotations and "
                                                            << param_.edgeTranslation.rows() << " translations for "
                                                            << nE_ << " edges");
  std::vector<Xf> edgeXf(nE_);
  for (int e = 0; e < nE_; ++e) {
    double tx = param_.edgeTranslation(e, 0), ty = param_.edgeTranslation(e, 1);
    TMESH_REQUIRE(std::isfinite(tx) && std::isfinite(ty) && std::abs(tx) < kMaxCoordinate &&
                      std::abs(ty) < kMaxCoordinate && std::abs(tx - std::round(tx)) < 1e-6 &&
                      std::abs(ty - std::round(ty)) < 1e-6,
                  "quad extraction: the translation of edge " << e << " (" << tx << ", " << ty
                                                              << ") is not integer");
    edgeXf[e] = Xf{((param_.edgeRotation[e] % 4) + 4) % 4, P2{i64(std::llround(tx)) * kUnit, i64(std::llround(ty)) * kUnit}};
  }
  for (int f = 0; f < nF_; ++f)
    for (int k = 0; k < 3; ++k) {
      if (nbr_[3 * f + k] < 0) continue;
      int e = edgeOf_[3 * f + k];
      bool isH0 = om.halfedge_handle(om.edge_handle(e), 0).idx() == heOf[3 * f + k];
      xf_[3 * f + k] = isH0 ? edgeXf[e] : inverse(edgeXf[e]);
    }
  canonEdgeFace_.assign(nE_, -1);
  canonEdgeLocal_.assign(nE_, -1);
  for (int f = nF_ - 1; f >= 0; --f)
    for (int k = 0; k < 3; ++k) {
      int e = edgeOf_[3 * f + k];
      bool isH0 = om.halfedge_handle(om.edge_handle(e), 0).idx() == heOf[3 * f + k];
      if (canonEdgeFace_[e] < 0 || isH0) canonEdgeFace_[e] = f, canonEdgeLocal_[e] = k;
    }
  canonCorner_.assign(nV_, -1);
  for (int f = 0; f < nF_; ++f)
    for (int k = 0; k < 3; ++k) {
      int v = mesh_.F(f, k);
      if (canonCorner_[v] < 0 || nbr_[3 * f + k] < 0) canonCorner_[v] = 3 * f + k;
    }
  isFeature_.assign(nE_, 0);
  TMESH_REQUIRE(features_.isFeatureEdge.empty() || int(features_.isFeatureEdge.size()) == nE_,
                "quad extraction: features have " << features_.isFeatureEdge.size() << " edge flags for " << nE_
                                                  << " edges");
  for (int e = 0; e < nE_; ++e)
    isFeature_[e] = (!features_.isFeatureEdge.empty() && features_.isFeatureEdge[e]) ||
                    om.is_boundary(om.edge_handle(e));
}

void Extractor::quantize() {
  TMESH_REQUIRE(param_.uv.rows() == 3 * nF_ && param_.uv.cols() == 2,
                "quad extraction: uv must be #F*3 by 2, got " << param_.uv.rows() << " by " << param_.uv.cols());
  std::vector<P2> raw(3 * nF_);
  for (int i = 0; i < 3 * nF_; ++i) {
    double u = param_.uv(i, 0), v = param_.uv(i, 1);
    TMESH_REQUIRE(std::isfinite(u) && std::isfinite(v) && std::abs(u) < kMaxCoordinate &&
                      std::abs(v) < kMaxCoordinate,
                  "quad extraction: uv of corner " << i % 3 << " of triangle " << i / 3 << " is not finite or too large");
    raw[i] = P2{3 * i64(std::llround(std::ldexp(u, kDyadicBits))), 3 * i64(std::llround(std::ldexp(v, kDyadicBits)))};
  }
  c_.assign(3 * nF_, P2{});
  trivialHolonomy_.assign(nV_, 1);
  const i64 tolerance = kUnit / 1000; // 1e-3 parametric units between the input's uv and the exact transitions
  std::vector<std::pair<int, Xf>> fan;
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0) continue;
    int f = c0 / 3, k = c0 % 3;
    fan.clear();
    Xf acc;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "vertex " << v << ": fan walk does not end");
      fan.push_back({3 * f + k, acc});
      int e = 3 * f + (k + 2) % 3, g = nbr_[e];
      if (g < 0) break;
      acc = compose(xf_[e], acc);
      k = nbrLocal_[e];
      f = g;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    P2 p0 = raw[c0];
    if (closed) {
      const Xf& h = acc; // holonomy: start chart -> start chart after one turn
      if (h.r == 0) {
        TMESH_REQUIRE(h.t.x == 0 && h.t.y == 0, "quad extraction: the transitions around vertex "
                                                    << v << " do not close (translation without rotation)");
      } else {
        trivialHolonomy_[v] = 0;
        // Exact fixed point of p -> R^r p + t.
        i64 tx = h.t.x, ty = h.t.y;
        P2 fix2 = h.r == 2 ? P2{tx, ty} : h.r == 1 ? P2{tx - ty, tx + ty} : P2{tx + ty, ty - tx}; // 2 * fixed point
        TMESH_CHECK(fix2.x % 2 == 0 && fix2.y % 2 == 0, "vertex " << v << ": odd fixed point");
        P2 fix{fix2.x / 2, fix2.y / 2};
        TMESH_REQUIRE(std::abs(fix.x - p0.x) <= tolerance && std::abs(fix.y - p0.y) <= tolerance,
                      "quad extraction: cone vertex " << v << " is at uv (" << param_.uv(c0, 0) << ", "
                                                      << param_.uv(c0, 1) << ") but its transitions fix ("
                                                      << double(fix.x) / kUnit << ", " << double(fix.y) / kUnit
                                                      << ")");
        TMESH_REQUIRE(isGridPoint(fix), "quad extraction: cone vertex " << v << " is not at an integer uv ("
                                                                        << double(fix.x) / kUnit << ", "
                                                                        << double(fix.y) / kUnit << ")");
        p0 = fix;
      }
    }
    for (const auto& [ci, x] : fan) {
      P2 p = x(p0);
      TMESH_REQUIRE(std::abs(p.x - raw[ci].x) <= tolerance && std::abs(p.y - raw[ci].y) <= tolerance,
                    "quad extraction: corner " << ci % 3 << " of triangle " << ci / 3
                                               << " does not satisfy the edge transitions around vertex " << v);
      c_[ci] = p;
    }
  }
  int bad = 0, firstBad = -1;
  for (int f = 0; f < nF_; ++f)
    if (orient(corner(f, 0), corner(f, 1), corner(f, 2)) <= 0) {
      if (bad++ == 0) firstBad = f;
    }
  TMESH_CHECK(bad == 0, "quad extraction: " << bad << " triangles are degenerate or flipped in the (quantized) "
                                            << "parametrization (first: triangle " << firstBad
                                            << "); the extraction needs a fold-free parametrization");
  // Regular vertices: exactly 4 axis directions around an interior vertex (360 degrees) with trivial holonomy; on
  // the boundary, at most 4 (less than a full turn), so that "straight on" through them is unique.
  regular_.assign(nV_, 0);
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0) continue;
    int f = c0 / 3, k = c0 % 3, hits = 0;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "vertex " << v << ": fan walk does not end");
      for (int j = 0; j < 4; ++j) hits += inCone(f, k, axis(j)) != 0;
      int e = 3 * f + (k + 2) % 3, g = nbr_[e];
      if (g < 0) break;
      k = nbrLocal_[e];
      f = g;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    regular_[v] = closed ? (trivialHolonomy_[v] && hits == 4) : hits <= 4;
  }
}

Loc Extractor::classify(int f, P2 p) const {
  int s[3], zeros = 0;
  for (int k = 0; k < 3; ++k) {
    s[k] = sgn(orient(corner(f, k), corner(f, k + 1), p));
    if (s[k] < 0) return Loc{f, -1, -1, p};
    zeros += s[k] == 0;
  }
  if (zeros == 0) return Loc{f, 0, -1, p};
  if (zeros == 1) {
    for (int k = 0; k < 3; ++k)
      if (s[k] == 0) return Loc{f, 1, k, p};
  }
  for (int k = 0; k < 3; ++k)
    if (s[k] == 0 && s[(k + 2) % 3] == 0) return Loc{f, 2, k, p};
  TMESH_CHECK(false, "degenerate triangle " << f);
  return Loc{};
}

/// Is direction d in the half-open cone of corner k of f, [edge to corner k+1, edge to corner k+2)?
/// 0 no, 1 strictly inside, 2 along the first edge, 3 along the last edge (only where that edge is a boundary).
int Extractor::inCone(int f, int k, P2 d) const {
  P2 o = corner(f, k), a = corner(f, k + 1) - o, b = corner(f, k + 2) - o;
  i128 ca = cross(a, d), cb = cross(d, b);
  if (ca > 0 && cb > 0) return 1;
  if (ca == 0 && dot(a, d) > 0) return 2;
  if (cb == 0 && dot(d, b) > 0) return nbr_[3 * f + (k + 2) % 3] < 0 ? 3 : 0;
  return 0;
}

/// Finds the triangle around the vertex at corner k of f whose cone holds d (given in f's chart), first
/// counter-clockwise from f (f included), then (unless ccwOnly) clockwise.
bool Extractor::fanSearch(int f0, int k0, P2 d, bool ccwOnly, int& fo, int& ko, Xf& xo, int& res) const {
  int f = f0, k = k0;
  Xf acc;
  bool hitBoundary = false;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan search does not end");
    int r = inCone(f, k, acc.dir(d));
    if (r) {
      fo = f, ko = k, xo = acc, res = r;
      return true;
    }
    int e = 3 * f + (k + 2) % 3, g = nbr_[e];
    if (g < 0) {
      hitBoundary = true;
      break;
    }
    acc = compose(xf_[e], acc);
    k = nbrLocal_[e];
    f = g;
    if (f == f0 && k == k0) break;
  }
  if (ccwOnly || !hitBoundary) return false;
  f = f0, k = k0, acc = Xf{};
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan search does not end");
    int e = 3 * f + k, g = nbr_[e];
    if (g < 0) return false;
    acc = compose(xf_[e], acc);
    k = (nbrLocal_[e] + 1) % 3;
    f = g;
    int r = inCone(f, k, acc.dir(d));
    if (r) {
      fo = f, ko = k, xo = acc, res = r;
      return true;
    }
  }
}

void Extractor::setFromCone(Walk& w, int f, int k, int res) const {
  w.f = f;
  if (res == 1) {
    w.mode = 0;
  } else if (res == 2) {
    w.mode = 1, w.edge = k, w.target = (k + 1) % 3;
  } else {
    w.mode = 1, w.edge = (k + 2) % 3, w.target = (k + 2) % 3;
  }
}

/// The trace state for a segment leaving point `at` in direction d (chart of at.f): the triangle it starts into,
/// with the half-open conventions that give every direction exactly one triangle. False if d leaves the surface.
bool Extractor::canonicalStart(const Loc& at, P2 d, bool ccwOnly, Walk& w) const {
  w = Walk{};
  w.X = at.p;
  w.Y = at.p + d;
  const int f = at.f;
  auto moveTo = [&](int e) {
    const Xf& x = xf_[e];
    w.X = x(w.X), w.Y = x(w.Y), w.acc = compose(x, w.acc);
    w.f = nbr_[e];
  };
  if (at.cls == 0) {
    w.f = f, w.mode = 0;
    return true;
  }
  if (at.cls == 1) {
    int k = at.idx, e = 3 * f + k;
    P2 ed = corner(f, k + 1) - corner(f, k);
    i128 cr = cross(ed, d);
    if (cr > 0) {
      w.f = f, w.mode = 0;
    } else if (cr == 0) {
      if (dot(ed, d) > 0) {
        w.f = f, w.mode = 1, w.edge = k, w.target = (k + 1) % 3;
      } else if (nbr_[e] >= 0) {
        int j = nbrLocal_[e];
        moveTo(e);
        w.mode = 1, w.edge = j, w.target = (j + 1) % 3;
      } else {
        w.f = f, w.mode = 1, w.edge = k, w.target = k;
      }
    } else {
      if (nbr_[e] < 0) return false;
      moveTo(e);
      w.mode = 0;
    }
    return true;
  }
  TMESH_CHECK(at.cls == 2, "bad location");
  int fo, ko, res;
  Xf xo;
  if (!fanSearch(f, at.idx, d, ccwOnly, fo, ko, xo, res)) return false;
  w.X = xo(w.X), w.Y = xo(w.Y), w.acc = xo;
  setFromCone(w, fo, ko, res);
  return true;
}

/// Continues a trace straight through the vertex at corner k of w.f (a regular vertex: trivial holonomy).
bool Extractor::passVertex(Walk& w, int k) const {
  // Through a cone or a vertex of 720 degrees "straight on" is ambiguous: only next to parametrization defects
  // (cones are at grid points, where traces end); the trace then counts as dangling.
  if (!regular_[mesh_.F(w.f, k)]) return false;
  int fo, ko, res;
  Xf xo;
  if (!fanSearch(w.f, k, w.Y - w.X, false, fo, ko, xo, res)) return false;
  w.X = xo(w.X), w.Y = xo(w.Y), w.acc = compose(xo, w.acc);
  setFromCone(w, fo, ko, res);
  return true;
}

/// Traces the segment of w to its end; false if it leaves the surface. Appends the triangles whose interior it
/// crosses to `crossed`.
bool Extractor::trace(Walk w, TraceOut& out, std::vector<int>* crossed) const {
  bool allFeature = true;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 4 * nF_ + 16, "iso-line trace does not end");
    if (w.mode == 0) {
      allFeature = false;
      if (crossed) crossed->push_back(w.f);
      Loc ly = classify(w.f, w.Y);
      if (ly.cls >= 0) {
        out.end = ly, out.dir = w.Y - w.X, out.acc = w.acc, out.feature = false;
        return true;
      }
      int s[3];
      for (int i = 0; i < 3; ++i) s[i] = sgn(orient(w.X, w.Y, corner(w.f, i)));
      int exitEdge = -1, exitVertex = -1;
      for (int i = 0; i < 3; ++i) {
        int i1 = (i + 1) % 3, i2 = (i + 2) % 3;
        if (s[i] < 0 && s[i1] > 0) exitEdge = i;
        if (s[i2] < 0 && s[i] == 0 && s[i1] > 0) exitVertex = i;
      }
      if (exitEdge >= 0) {
        int e = 3 * w.f + exitEdge;
        if (nbr_[e] < 0) return false;
        const Xf& x = xf_[e];
        w.X = x(w.X), w.Y = x(w.Y), w.acc = compose(x, w.acc);
        w.f = nbr_[e];
      } else {
        TMESH_CHECK(exitVertex >= 0, "iso-line trace: no exit from triangle " << w.f);
        if (!passVertex(w, exitVertex)) return false;
      }
    } else {
      int k = w.edge, m = w.target, o = (m == (k + 1) % 3) ? k : (k + 1) % 3;
      allFeature = allFeature && isFeature_[edgeOf_[3 * w.f + k]];
      P2 cm = corner(w.f, m), ed = cm - corner(w.f, o);
      i128 dy = dot(w.Y - cm, ed);
      if (dy <= 0) {
        out.end = dy < 0 ? Loc{w.f, 1, k, w.Y} : Loc{w.f, 2, m, w.Y};
        out.dir = w.Y - w.X, out.acc = w.acc, out.feature = allFeature;
        return true;
      }
      if (!passVertex(w, m)) return false;
    }
  }
}

Key Extractor::keyOf(const Loc& L) const {
  if (L.cls == 0) return Key{0, L.f, L.p.x, L.p.y};
  if (L.cls == 1) {
    int e = edgeOf_[3 * L.f + L.idx];
    P2 p = L.f == canonEdgeFace_[e] ? L.p : xf_[3 * L.f + L.idx](L.p);
    return Key{1, e, p.x, p.y};
  }
  return Key{2, mesh_.F(L.f, L.idx), 0, 0};
}

/// Chart change from L.f to the chart of L's key owner (for vertices: through the fan, regular vertices only).
Xf Extractor::toKeyChart(const Loc& L) const {
  if (L.cls == 0) return Xf{};
  if (L.cls == 1) {
    int e = edgeOf_[3 * L.f + L.idx];
    return L.f == canonEdgeFace_[e] ? Xf{} : xf_[3 * L.f + L.idx];
  }
  int v = mesh_.F(L.f, L.idx);
  TMESH_CHECK(trivialHolonomy_[v], "chart change around cone vertex " << v);
  // (fanTransform is well defined wherever the holonomy is trivial, whatever the angle.)
  return fanTransform(L.f, L.idx, canonCorner_[v]);
}

Xf Extractor::fanTransform(int f0, int k0, int target) const {
  int f = f0, k = k0;
  Xf acc;
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
    if (3 * f + k == target) return acc;
    int e = 3 * f + (k + 2) % 3, g = nbr_[e];
    if (g < 0) break;
    acc = compose(xf_[e], acc);
    k = nbrLocal_[e];
    f = g;
    if (f == f0 && k == k0) break;
  }
  f = f0, k = k0, acc = Xf{};
  for (int guard = 0;; ++guard) {
    TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
    int e = 3 * f + k, g = nbr_[e];
    TMESH_CHECK(g >= 0, "fan walk: corner not found");
    acc = compose(xf_[e], acc);
    k = (nbrLocal_[e] + 1) % 3;
    f = g;
    if (3 * f + k == target) return acc;
  }
}

void Extractor::findGridPoints() {
  auto add = [&](const Key& key, const Loc& loc) {
    GridVertex g;
    g.loc = loc;
    grid_.push_back(g);
    gridKey_.push_back(key);
  };
  // Vertices at integer points.
  vertexGrid_.assign(nV_, -1);
  for (int v = 0; v < nV_; ++v) {
    int c0 = canonCorner_[v];
    if (c0 < 0 || !isGridPoint(c_[c0])) continue;
    vertexGrid_[v] = int(grid_.size());
    add(Key{2, v, 0, 0}, Loc{c0 / 3, 2, c0 % 3, c_[c0]});
  }
  // Points inside triangles and on edges (each edge's points in the chart of its canonical triangle). Each (i, j) is
  // classified once per triangle, so no key repeats.
  faceGridBegin_.assign(size_t(nF_) + 1, int(grid_.size()));
  for (int f = 0; f < nF_; ++f) {
    faceGridBegin_[f] = int(grid_.size());
    if (f % 4096 == 0) reportProgress(progress_, "quad extraction", 0.02 + 0.08 * f / nF_);
    P2 a = corner(f, 0), b = corner(f, 1), c = corner(f, 2);
    i64 i0 = -floorDiv(-std::min({a.x, b.x, c.x}), kUnit), i1 = floorDiv(std::max({a.x, b.x, c.x}), kUnit);
    i64 j0 = -floorDiv(-std::min({a.y, b.y, c.y}), kUnit), j1 = floorDiv(std::max({a.y, b.y, c.y}), kUnit);
    for (i64 i = i0; i <= i1; ++i)
      for (i64 j = j0; j <= j1; ++j) {
        P2 p{i * kUnit, j * kUnit};
        Loc L = classify(f, p);
        if (L.cls == 0) add(Key{0, f, p.x, p.y}, L);
        else if (L.cls == 1 && canonEdgeFace_[edgeOf_[3 * f + L.idx]] == f)
          add(Key{1, edgeOf_[3 * f + L.idx], p.x, p.y}, L);
      }
  }
  faceGridBegin_[nF_] = int(grid_.size());
}

/// The grid point at L (-1 if none): the vertex's, or one of those found in the triangle owning L's key.
int Extractor::gridPointAt(const Loc& L) const {
  const Key key = keyOf(L);
  if (key.type == 2) return vertexGrid_[key.id];
  const int f = ownerOf(key);
  for (int g = faceGridBegin_[f]; g < faceGridBegin_[f + 1]; ++g)
    if (gridKey_[g] == key) return g;
  return -1;
}

/// Outgoing iso-line directions of grid vertex g, counter-clockwise, and which sectors between them are quad corners.
void Extractor::addSlots(int g) {
  GridVertex& gv = grid_[g];
  gv.slotBegin = int(slots_.size());
  const Loc& L = gv.loc;
  if (L.cls == 0 || L.cls == 1) {
    int dirs[4], n = 0;
    for (int j = 0; j < 4; ++j) {
      Slot s;
      if (!canonicalStart(L, axis(j), true, s.start)) continue;
      s.at = classify(s.start.f, s.start.X);
      s.dir = s.start.Y - s.start.X;
      slots_.push_back(s);
      dirs[n++] = j;
    }
    for (int i = 0; i < n; ++i)
      sectorValid_.push_back(n > 1 && ((dirs[(i + 1) % n] - dirs[i] + 4) % 4) == 1 ? kSectorQuad : kSectorExterior);
  } else {
    // Fan of the vertex counter-clockwise from its canonical corner (clockwise-most on the boundary).
    struct Item {
      int fanIndex, dirIndex;
    };
    std::vector<Item> items;
    std::vector<int> fanRot;
    int c0 = canonCorner_[mesh_.F(L.f, L.idx)];
    int f = c0 / 3, k = c0 % 3;
    Xf acc;
    bool closed = false;
    for (int guard = 0;; ++guard) {
      TMESH_CHECK(guard <= 3 * nF_, "fan walk does not end");
      int m = int(fanRot.size());
      fanRot.push_back(acc.r);
      int nf = 0;
      P2 p = corner(f, k);
      for (int j = 0; j < 4; ++j) {
        int res = inCone(f, k, axis(j));
        if (!res) continue;
        ++nf;
        Slot s;
        s.at = Loc{f, 2, k, p};
        s.dir = axis(j);
        s.start.X = p, s.start.Y = p + s.dir;
        setFromCone(s.start, f, k, res);
        slots_.push_back(s);
      }
      // Order within the cone (< 180 degrees) counter-clockwise.
      int base = int(slots_.size()) - nf;
      std::sort(slots_.begin() + base, slots_.end(),
                [](const Slot& s1, const Slot& s2) { return cross(s1.dir, s2.dir) > 0; });
      for (int i = 0; i < nf; ++i) items.push_back(Item{m, axisIndex(slots_[base + i].dir)});
      int e = 3 * f + (k + 2) % 3, gn = nbr_[e];
      if (gn < 0) break;
      acc = compose(xf_[e], acc);
      k = nbrLocal_[e];
      f = gn;
      if (3 * f + k == c0) {
        closed = true;
        break;
      }
    }
    int holonomy = acc.r; // after a full turn (only used when closed)
    int n = int(items.size());
    for (int i = 0; i < n; ++i) {
      const Item& a = items[i];
      const Item& b = items[(i + 1) % n];
      bool wrap = i + 1 == n;
      if (wrap && !closed) {
        sectorValid_.push_back(kSectorExterior);
        continue;
      }
      int rotAB = fanRot[b.fanIndex] - fanRot[a.fanIndex] + (wrap ? holonomy : 0);
      bool quad = n > 1 && (((b.dirIndex - a.dirIndex - rotAB) % 4) + 4) % 4 == 1;
      sectorValid_.push_back(quad ? kSectorQuad : kSectorDegenerate);
    }
  }
  gv.slotCount = int(slots_.size()) - gv.slotBegin;
  slotOwner_.resize(slots_.size(), g);
}

QuadMesh Extractor::run() {
  buildTopology();
  quantize();
  reportProgress(progress_, "quad extraction", 0.02);
  findGridPoints();
  slots_.reserve(4 * grid_.size() + 16);
  sectorValid_.reserve(4 * grid_.size() + 16);
  slotOwner_.reserve(4 * grid_.size() + 16);
  for (int g = 0; g < int(grid_.size()); ++g) addSlots(g);
  const int nh = int(slots_.size());

  // Trace every half-edge (each edge twice: the two traces must agree).
  std::vector<int> heDest(nh, -1), heTwin(nh, -1);
  std::vector<char> heFeature(nh, 0);
  std::vector<int> crossedBegin(nh + 1, 0);
  std::vector<int> crossed;
  crossed.reserve(size_t(nh) * 3);
  int dangling = 0;
  for (int h = 0; h < nh; ++h) {
    if (h % 4096 == 0) reportProgress(progress_, "quad extraction", 0.1 + 0.5 * h / std::max(nh, 1));
    TraceOut out;
    size_t before = crossed.size();
    if (trace(slots_[h].start, out, &crossed)) {
      const int b = gridPointAt(out.end);
      TMESH_CHECK(b >= 0, "iso-line from grid point " << slotOwner_[h] << " ends at a point that is not a grid point");
      Walk back;
      TMESH_CHECK(canonicalStart(out.end, -out.dir, true, back), "iso-line cannot be reversed");
      P2 backDir = back.Y - back.X;
      const GridVertex& gb = grid_[b];
      for (int s = gb.slotBegin; s < gb.slotBegin + gb.slotCount; ++s)
        if (slots_[s].start.f == back.f && slots_[s].dir == backDir) heTwin[h] = s;
      TMESH_CHECK(heTwin[h] >= 0, "iso-line arrives at grid point " << b << " in no outgoing direction");
      heDest[h] = b;
      heFeature[h] = out.feature;
    } else {
      crossed.resize(before);
      ++dangling;
    }
    crossedBegin[h + 1] = int(crossed.size());
  }
  for (int h = 0; h < nh; ++h) {
    if (heDest[h] < 0) continue;
    int t = heTwin[h];
    TMESH_CHECK(heTwin[t] == h && heDest[t] == slotOwner_[h],
                "iso-line traces disagree between grid points " << slotOwner_[h] << " and " << heDest[h]);
  }
  reportProgress(progress_, "quad extraction", 0.6);

  // Faces: the face left of h continues at the twin's clockwise neighbour. A walk stops at an exterior sector (the
  // face left of it is outside the surface), at a dangling iso-line or a degenerate sector (a cell cut by the
  // boundary or touching a parametrization defect), or closes; only 4-cycles are quads.
  auto next = [&](int h, int& why) {
    int t = heTwin[h];
    const GridVertex& gb = grid_[heDest[h]];
    int local = t - gb.slotBegin;
    int sn = gb.slotBegin + (local + gb.slotCount - 1) % gb.slotCount;
    why = sectorValid_[sn];
    return why == kSectorQuad ? sn : -1;
  };
  std::vector<int> heFace(nh, -2); // -2 unvisited, -3 on the current walk, -1 no face
  std::vector<std::array<int, 4>> faces;
  std::vector<int> path;
  int dropped = 0;
  constexpr size_t kMaxWalk = 64;
  for (int h0 = 0; h0 < nh; ++h0) {
    if (heFace[h0] != -2 || heDest[h0] < 0) continue;
    path.assign(1, h0);
    heFace[h0] = -3;
    bool closed = false, counted = true;
    for (int h = h0;;) {
      int why = 0;
      int hn = next(h, why);
      if (hn < 0) {
        counted = why != kSectorExterior;
        break;
      }
      if (heDest[hn] < 0) break;
      if (heFace[hn] == -1) { // joins a walk that was counted already
        counted = false;
        break;
      }
      if (hn == h0) {
        closed = true;
        break;
      }
      TMESH_CHECK(heFace[hn] == -2, "face walk from grid point " << slotOwner_[h0] << " runs into another face: "
                                                                  << describeWalk(path));
      if (path.size() >= kMaxWalk) break;
      path.push_back(hn);
      heFace[hn] = -3;
      h = hn;
    }
    if (closed && path.size() == 4) {
      for (int i = 0; i < 4; ++i) heFace[path[i]] = int(faces.size());
      faces.push_back({path[0], path[1], path[2], path[3]});
    } else {
      if (counted) ++dropped;
      for (int h : path) heFace[h] = -1;
    }
  }
  for (int h = 0; h < nh; ++h) TMESH_CHECK(heFace[h] != -3, "face walk left a half-edge marked");

  // Quads: corner numbering and chart from a trace to the cell centre.
  struct QuadInfo {
    int face = -1, cellI = 0, cellJ = 0, r = 0;
    bool keep = false;
  };
  std::vector<QuadInfo> info(faces.size());
  // Cell centres by owner (ownerOf), grouped as a CSR array after the traces: centre key, cell, and the chart change
  // key chart -> cell.
  struct Centre {
    Key key;
    int q;
    Xf xf;
  };
  std::vector<Centre> centres;
  centres.reserve(faces.size());
  for (size_t q = 0; q < faces.size(); ++q) {
    if (q % 4096 == 0) reportProgress(progress_, "quad extraction", 0.6 + 0.25 * double(q) / double(faces.size()));
    const Slot& s0 = slots_[faces[q][0]];
    P2 diag{(s0.dir.x + rot(s0.dir, 1).x) / 2, (s0.dir.y + rot(s0.dir, 1).y) / 2};
    Walk w;
    TraceOut out;
    // Fails only next to parametrization defects (the diagonal meets a vertex of non-360-degree angle).
    if (!canonicalStart(s0.at, diag, true, w) || !trace(w, out, nullptr)) continue;
    P2 C = out.end.p;
    TMESH_CHECK((C.x - kHalf) % kUnit == 0 && (C.y - kHalf) % kUnit == 0, "quad " << q << ": centre off the grid");
    int r = axisIndex(out.acc.dir(s0.dir));
    TMESH_CHECK(r >= 0, "quad " << q << ": side direction not on an axis");
    if (out.end.cls == 2 && !regular_[mesh_.F(out.end.f, out.end.idx)]) continue;
    centres.push_back({keyOf(out.end), int(q), inverse(toKeyChart(out.end))});
    info[q] = QuadInfo{out.end.f, int(floorDiv(C.x, kUnit)), int(floorDiv(C.y, kUnit)), r, true};
  }
  std::vector<int> centreBegin(size_t(nF_ + nV_) + 1, 0), centreAt(centres.size());
  for (const Centre& c : centres) ++centreBegin[ownerOf(c.key) + 1];
  for (int o = 0; o < nF_ + nV_; ++o) centreBegin[o + 1] += centreBegin[o];
  {
    std::vector<int> fill(centreBegin.begin(), centreBegin.end() - 1);
    for (size_t i = 0; i < centres.size(); ++i) centreAt[fill[ownerOf(centres[i].key)]++] = int(i);
  }
  // The first centre with key k (each bucket is in cell order).
  auto centreOf = [&](const Key& k) -> const Centre* {
    const int o = ownerOf(k);
    for (int j = centreBegin[o]; j < centreBegin[o + 1]; ++j)
      if (centres[centreAt[j]].key == k) return &centres[centreAt[j]];
    return nullptr;
  };
  // Two cells with one centre (only around a defect): the first keeps it, the later one is dropped.
  for (const Centre& c : centres)
    if (centreOf(c.key) != &c) info[c.q].keep = false;
  std::vector<int> quadIndex(faces.size(), -1);
  int nq = 0;
  for (size_t q = 0; q < faces.size(); ++q) {
    if (info[q].keep) quadIndex[q] = nq++;
    else ++dropped;
  }
  for (int h = 0; h < nh; ++h)
    if (heFace[h] >= 0) heFace[h] = quadIndex[heFace[h]];
  for (Centre& c : centres) c.q = quadIndex[c.q];
  QuadMesh qm;
  qm.Q.resize(nq, 4);
  qm.quadFace.resize(nq);
  qm.quadCell.resize(nq, 2);
  qm.sideIsFeature.resize(nq, 4);
  for (size_t fq = 0; fq < faces.size(); ++fq) {
    int q = quadIndex[fq];
    if (q < 0) continue;
    const QuadInfo& qi = info[fq];
    qm.quadFace[q] = qi.face;
    qm.quadCell(q, 0) = qi.cellI;
    qm.quadCell(q, 1) = qi.cellJ;
    for (int m = 0; m < 4; ++m) {
      int h = faces[fq][m];
      qm.Q(q, (qi.r + m) % 4) = slotOwner_[h];
      qm.sideIsFeature(q, (qi.r + m) % 4) = heFeature[h];
    }
  }

  // Triangles: the quad holding the centroid, the triangle's corners in its frame, the quads overlapping it.
  qm.triangleQuads.assign(nF_, {});
  qm.triangleQuad = Eigen::VectorXi::Constant(nF_, -1);
  qm.triangleCornerInQuad = RowMatrixXd::Zero(3 * nF_, 2);
  for (int f = 0; f < nF_; ++f) {
    if (f % 4096 == 0) reportProgress(progress_, "quad extraction", 0.85 + 0.1 * f / nF_);
    P2 sum = corner(f, 0) + corner(f, 1) + corner(f, 2);
    TMESH_CHECK(sum.x % 3 == 0 && sum.y % 3 == 0, "centroid not exact");
    P2 cen{sum.x / 3, sum.y / 3};
    P2 cell{floorDiv(cen.x, kUnit), floorDiv(cen.y, kUnit)};
    P2 target{cell.x * kUnit + kHalf, cell.y * kUnit + kHalf};
    TraceOut out;
    if (cen == target) {
      out.end = classify(f, cen);
    } else {
      Walk w;
      w.f = f, w.mode = 0, w.X = cen, w.Y = target;
      if (!trace(w, out, nullptr)) continue;
    }
    const Centre* centre = centreOf(keyOf(out.end));
    if (!centre) continue;
    int q = centre->q;
    if (q < 0) continue;
    Xf total = compose(centre->xf, compose(toKeyChart(out.end), out.acc));
    qm.triangleQuad[f] = q;
    for (int k = 0; k < 3; ++k) {
      P2 p = total(corner(f, k));
      qm.triangleCornerInQuad(3 * f + k, 0) = double(p.x - i64(qm.quadCell(q, 0)) * kUnit) / double(kUnit);
      qm.triangleCornerInQuad(3 * f + k, 1) = double(p.y - i64(qm.quadCell(q, 1)) * kUnit) / double(kUnit);
    }
    qm.triangleQuads[f].push_back(q);
  }
  for (int h = 0; h < nh; ++h) {
    if (heFace[h] < 0) continue;
    for (int i = crossedBegin[h]; i < crossedBegin[h + 1]; ++i) qm.triangleQuads[crossed[i]].push_back(heFace[h]);
  }
  for (auto& list : qm.triangleQuads) {
    std::sort(list.begin(), list.end());
    list.erase(std::unique(list.begin(), list.end()), list.end());
  }

  // Vertices: only grid points that are quad corners, positions by barycentric interpolation.
  std::vector<int> newIndex(grid_.size(), -1);
  int nv = 0;
  for (int q = 0; q < nq; ++q)
    for (int k = 0; k < 4; ++k) {
      int& ni = newIndex[qm.Q(q, k)];
      if (ni < 0) ni = nv++;
      qm.Q(q, k) = ni;
    }
  qm.V.resize(nv, 3);
  qm.vertexFace.resize(nv);
  qm.vertexBary.resize(nv, 3);
  for (int g = 0; g < int(grid_.size()); ++g) {
    int ni = newIndex[g];
    if (ni < 0) continue;
    const Loc& L = grid_[g].loc;
    int f = L.f;
    double area = double(orient(corner(f, 0), corner(f, 1), corner(f, 2)));
    Eigen::Vector3d bary;
    for (int k = 0; k < 3; ++k) bary[k] = double(orient(corner(f, k + 1), corner(f, k + 2), L.p)) / area;
    if (L.cls == 2) bary = Eigen::Vector3d::Unit(L.idx);
    qm.vertexFace[ni] = f;
    qm.vertexBary.row(ni) = bary.transpose();
    Eigen::RowVector3d x = Eigen::RowVector3d::Zero();
    for (int k = 0; k < 3; ++k) x += bary[k] * mesh_.V.row(mesh_.F(f, k));
    qm.V.row(ni) = x;
  }
  qm.danglingIsoLines = dangling;
  qm.droppedCells = dropped;
  qm.defectVertices = 0;
  for (int v = 0; v < nV_; ++v)
    if (!regular_[v] && canonCorner_[v] >= 0 && !isGridPoint(c_[canonCorner_[v]])) ++qm.defectVertices;
  computeQuadTopology(qm);
  reportProgress(progress_, "quad extraction", 1.0);
  return qm;
}

} // namespace

QuadMesh extractQuadMesh(const Mesh& mesh, const Parametrization& param, const Features& features,
                         const ProgressCallback& progress) {
  Extractor extractor(mesh, param, features, progress);
  return extractor.run();
}

} // namespace tmesh
