#pragma once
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
/// walking the traced edges with a consistent turn, a closed walk of 2 m > 4 half-edges (the cell around a branch
/// point of 720 degrees off the grid is one of 8) filled with m - 1 quads; (5) per quad a trace from a corner to the
/// cell centre fixes its chart (quadFace, quadCell) and the corner numbering; (6) per triangle a trace from its
/// centroid to the centre of the cell holding it gives triangleQuad and triangleCornerInQuad.
///
/// Internal header of the Extractor: one class, its member functions defined by job in the files of this folder
/// (charts.cpp: step 1; trace.cpp: the predicates and traces; grid.cpp: step 2 and the slots of step 3; extract.cpp:
/// the traces of step 3, steps 4 to 6 and run(), which calls every step in order; fill.cpp: quads filled into closed
/// face walks that are no grid cell, and the walks at cones of 90 degrees that the quads around close over).

#include "tmesh/quad_mesh.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <string>
#include <utility>
#include <vector>

namespace tmesh::qex {

using i64 = std::int64_t;
using i128 = __int128;

constexpr int kDyadicBits = 20;
constexpr i64 kUnit = i64(3) << kDyadicBits; // one parametric unit
constexpr i64 kHalf = kUnit / 2;
constexpr char kSectorExterior = 0;  // outside the surface (at the boundary)
constexpr char kSectorQuad = 1;      // a 90-degree quad corner
constexpr char kSectorDegenerate = 2; // anything else (next to a parametrization defect)
constexpr int kMaxHoleGrowth = 12;             // rings of cells a hole next to flipped triangles may grow by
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
  bool boundary = false; ///< the whole segment runs along boundary edges
};

struct Key {
  int type, id;
  i64 x, y;
  bool operator==(const Key& o) const { return type == o.type && id == o.id && x == o.x && y == o.y; }
  bool operator<(const Key& o) const {
    return type != o.type ? type < o.type : id != o.id ? id < o.id : x != o.x ? x < o.x : y < o.y;
  }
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

// Quads: corner numbering and chart from a trace to the cell centre.
struct QuadInfo {
  int face = -1, cellI = 0, cellJ = 0, r = 0;
  bool keep = false;
};

/// A quad filled into a closed face walk that is no grid cell (fill.cpp) or into a hole (holes.cpp): its corners (grid
/// points, or boundary points numbered from grid_.size() on, counter-clockwise) and whether each side (corner k -> k + 1)
/// lies on a feature; chords across the walk are no feature.
struct FilledQuad {
  std::array<int, 4> g;
  std::array<char, 4> feature;
};

/// A quad corner that is no grid point: a point on a boundary edge (holes.cpp), barycentric in its triangle.
struct BoundaryPoint {
  int f = -1;
  Eigen::Vector3d bary;
};

// Cell centres by owner (ownerOf), grouped as a CSR array after the traces: centre key, cell, and the chart change
// key chart -> cell.
struct Centre {
  Key key;
  int q;
  Xf xf;
};

class HoleFiller;

class Extractor {
  friend class HoleFiller; // holes.cpp: fillHoles' steps

public:
  /// `excluded`: grid points left out (sorted keys; see growHoles), so that the cells around them are holes.
  Extractor(const Mesh& mesh, const Parametrization& param, const Features& features,
            const ProgressCallback& progress, const std::vector<Key>& excluded = {})
      : mesh_(mesh), param_(param), features_(features), progress_(progress), excluded_(excluded) {}

  QuadMesh run();
  /// After run() on a map with flipped triangles: where holes stayed open, adds the grid points of their open sides
  /// to `excluded` (the next run's holes are a ring of cells larger there, and holes that touch at a corner become
  /// one). False if there is nothing to add.
  bool growHoles(std::vector<Key>& excluded) const;
  int flippedTriangles() const { return maskedTriangles_; }
  /// After run() on a map with flipped triangles: quad sides used twice in the same direction (two iso-lines joining
  /// the same grid points beside the left-out triangles); their grid points are among the open sides growHoles adds,
  /// and the quads have no topology (computeQuadTopology names the first such side).
  int doubledSides() const { return doubledSides_; }

private:
  const Mesh& mesh_;
  const Parametrization& param_;
  const Features& features_;
  const ProgressCallback& progress_;
  const std::vector<Key>& excluded_;
  bool isExcluded(const Key& k) const { return std::binary_search(excluded_.begin(), excluded_.end(), k); }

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
  std::vector<char> masked_;      // per triangle: flipped or degenerate after quantization, left out of the grid
  std::vector<char> maskedVertex_; // per vertex: a corner of a masked triangle
  int maskedTriangles_ = 0;
  std::vector<int> openHolePoints_; // the grid points of the sides of holes left open (holes.cpp)
  int doubledSides_ = 0;            // quad sides used twice in the same direction (a map with flipped triangles)
  void findDoubledSides(const QuadMesh& qm);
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
  void markDefects();
  bool touchesMask(const Loc& L) const;
  bool edgeTouchesMask(int f, int k) const {
    const int g = nbr_[3 * f + k];
    return masked_[size_t(f)] || (g >= 0 && masked_[size_t(g)]);
  }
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

  // ---- run()'s steps after the grid points (extract.cpp) ----
  // Per half-edge (slot): the grid point its trace ends at (-1: dangling), its twin, whether it runs along feature
  // edges, and the triangles it crosses (crossed_[crossedBegin_[h]] .. crossed_[crossedBegin_[h + 1] - 1]).
  std::vector<int> heDest_, heTwin_;
  std::vector<char> heFeature_, heBoundary_;
  std::vector<int> crossedBegin_, crossed_;
  int dangling_ = 0;
  std::vector<int> heFace_; // -2 unvisited, -3 on the current walk, -1 no face
  std::vector<std::array<int, 4>> faces_;
  int dropped_ = 0;
  std::vector<FilledQuad> filled_; // quads filled into closed walks of 6, 8, ... half-edges (after the grid quads)
  int filledWalks_ = 0;
  std::vector<std::vector<int>> tipWalks_; // closed walks of 2 left at cones of 90 degrees (judged in closeOverTips)
  int collapsed_ = 0;
  std::vector<std::vector<int>> droppedWalks_; // the half-edges of each walk counted in dropped_ by walkFaces
  std::vector<BoundaryPoint> boundaryPoints_;  // quad corners grid_.size() + i (holes.cpp)
  int filledHoles_ = 0;                        // holes closed by fillHoles
  std::vector<QuadInfo> info_; // per face
  std::vector<Centre> centres_;
  std::vector<int> centreBegin_, centreAt_; // centres_[centreAt_[centreBegin_[o]]] .. by owner o (ownerOf)
  std::vector<int> quadIndex_;              // per face: its quad (-1: dropped)
  int nq_ = 0;

  void findSlots();
  void traceHalfEdges();
  void checkTwins() const;
  int nextInFace(int h, int& why) const;
  void walkFaces();
  bool distinctCorners(const std::vector<int>& path) const;
  bool fillWalk(const std::vector<int>& path);
  bool fillPolygon(const std::vector<int>& g, const std::vector<char>& sideFeature, int pinch = -1);
  std::pair<int, Eigen::Vector3d> cornerBarycentric(int g) const;
  void fillHoles();
  bool fillTipWalk(std::vector<int> path);
  Eigen::Vector3d gridPosition(int g) const;
  void dropConflictingFills();
  void closeOverTips();
  void findCellCentres();
  void groupCentres();
  const Centre* centreOf(const Key& k) const;
  void numberQuads();
  void fillQuads(QuadMesh& qm) const;
  void coverTriangles(QuadMesh& qm) const;
  void unfoldCorners(QuadMesh& qm, int f, int k) const;
  void moveIntoFilledQuads(QuadMesh& qm, const std::vector<char>& inOwnCell) const;
  void fillVertices(QuadMesh& qm) const;
};

} // namespace tmesh::qex
