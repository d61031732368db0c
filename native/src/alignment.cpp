// Singularity alignment (Myles et al. 2010, Section 6): the singularity adjacency graph from single-cell expansions
// on the fine quads, the alignment constraints through the cut transitions, and their filtering.
#include "tmesh/alignment.h"
#include "tmesh/tmesh.h"

#include "detail/quarter_turns.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <map>

namespace tmesh {
namespace {

using Vec2 = Eigen::Vector2d;

using detail::mod4;
using detail::rotateQuarterTurns;

double orient(const Vec2& a, const Vec2& b, const Vec2& p) {
  return (b.x() - a.x()) * (p.y() - a.y()) - (b.y() - a.y()) * (p.x() - a.x());
}

/// An affine map of the plane whose translation is symbolic: each of its two rows is a list of terms (corner
/// coordinates and edge translations of the parametrization).
struct SymbolicPoint {
  std::array<ParamConstraint, 2> row;
  void rotate(int k) {
    for (int i = 0; i < mod4(k); ++i) {
      ParamConstraint u = row[1], v = row[0];
      for (auto& t : u) t.coefficient = -t.coefficient;
      row = {u, v};
    }
  }
  void addTranslation(int edge, double sign) {
    for (int c = 0; c < 2; ++c) row[c].push_back({-1, edge, c, sign});
  }
};

/// A crossing of a cut edge by a traced path: forward = from the face of halfedge(e, 0) into the face of
/// halfedge(e, 1), where uv_B = R^r uv_A + t.
struct Crossing {
  int edge;
  bool forward;
};

/// Traces straight parametric segments across the triangles, following the transitions at cut edges.
class Tracer {
public:
  Tracer(const Mesh& mesh, const Parametrization& param) : mesh_(mesh), param_(param) {
    const auto& om = mesh.om;
    he_.resize(mesh.numFaces());
    for (int f = 0; f < mesh.numFaces(); ++f)
      for (auto h : om.fh_range(om.face_handle(f)))
        for (int k = 0; k < 3; ++k)
          if (om.from_vertex_handle(h).idx() == mesh.F(f, k) && om.to_vertex_handle(h).idx() == mesh.F(f, (k + 1) % 3))
            he_[f][k] = h.idx();
  }

  /// Starts at point p of face f's chart; the map from that chart to the current one is the identity.
  void start(int f, const Vec2& p) {
    face_ = f;
    p_ = p;
    rot_ = 0;
    tau_ = Vec2::Zero();
    crossings_.clear();
  }
  /// Moves straight to w (given in the start chart); false if the path leaves the mesh or does not end.
  bool moveTo(const Vec2& w) {
    const auto& om = mesh_.om;
    Vec2 target = rotateQuarterTurns(w, rot_) + tau_;
    for (int guard = 0; guard < 100000; ++guard) {
      std::array<Vec2, 3> P;
      for (int k = 0; k < 3; ++k) P[k] = param_.uv.row(3 * face_ + k).transpose();
      int exit = -1;
      double bestT = 2;
      for (int k = 0; k < 3; ++k) {
        const Vec2& a = P[k];
        const Vec2& b = P[(k + 1) % 3];
        const double len = std::max((b - a).norm(), 1e-300);
        const double ot = orient(a, b, target) / len;
        if (ot >= -1e-9) continue;
        const double op = std::max(orient(a, b, p_) / len, 0.0);
        const double t = op / (op - ot);
        if (t < bestT) bestT = t, exit = k;
      }
      if (exit < 0) {
        p_ = target;
        return true;
      }
      const auto h = om.halfedge_handle(he_[face_][exit]);
      const auto opp = om.opposite_halfedge_handle(h);
      if (om.is_boundary(opp)) return false;
      p_ += bestT * (target - p_);
      const int e = om.edge_handle(h).idx();
      if (param_.isCutEdge[e]) {
        const bool forward = om.halfedge_handle(om.edge_handle(h), 0) == h;
        p_ = cross(p_, e, forward);
        target = cross(target, e, forward);
        tau_ = cross(tau_, e, forward);
        rot_ = mod4(rot_ + (forward ? 1 : -1) * param_.edgeRotation[e]);
        crossings_.push_back({e, forward});
      }
      face_ = om.face_handle(opp).idx();
    }
    return false;
  }
  int face() const { return face_; }
  const Vec2& point() const { return p_; }
  int rotation() const { return rot_; } ///< quarter turns from the start chart to the current one
  const std::vector<Crossing>& crossings() const { return crossings_; }

  /// uv_B = R^r uv_A + t (forward) or its inverse.
  Vec2 cross(const Vec2& x, int e, bool forward) const {
    const Vec2 t = param_.edgeTranslation.row(e).transpose();
    const int r = param_.edgeRotation[e];
    return forward ? Vec2(rotateQuarterTurns(x, r) + t) : rotateQuarterTurns(x - t, -r);
  }
  void cross(SymbolicPoint& s, int e, bool forward) const {
    const int r = param_.edgeRotation[e];
    if (forward) {
      s.rotate(r);
      s.addTranslation(e, 1);
    } else {
      s.addTranslation(e, -1);
      s.rotate(-r);
    }
  }

private:
  const Mesh& mesh_;
  const Parametrization& param_;
  std::vector<std::array<int, 3>> he_;
  int face_ = -1;
  Vec2 p_;
  int rot_ = 0;
  Vec2 tau_;
  std::vector<Crossing> crossings_;
};

/// Corner of face f at parametric point p (within tol), or -1.
int cornerAt(const Parametrization& param, int f, const Vec2& p, double tol) {
  for (int k = 0; k < 3; ++k)
    if ((param.uv.row(3 * f + k).transpose() - p).norm() <= tol) return k;
  return -1;
}

/// Direction of "leaving a quad through side s" in the chart of its quadFace (see QuadMesh's corner convention).
Vec2 sideDirection(int s) {
  static const Vec2 d[4] = {Vec2(0, -1), Vec2(1, 0), Vec2(0, 1), Vec2(-1, 0)};
  return d[mod4(s)];
}
/// Corner of quad cell (i, j) at corner c.
Vec2 cornerOffset(int c) {
  static const Vec2 d[4] = {Vec2(0, 0), Vec2(1, 0), Vec2(1, 1), Vec2(0, 1)};
  return d[mod4(c)];
}

/// Mesh vertex at quad vertex v (a cone sits at a mesh vertex), or -1.
int meshVertexOf(const Mesh& mesh, const QuadMesh& quads, int v) {
  const int f = quads.vertexFace[v];
  if (f < 0) return -1;
  for (int k = 0; k < 3; ++k)
    if (quads.vertexBary(v, k) > 1 - 1e-6) return mesh.F(f, k);
  return -1;
}

struct Found {
  SingularPair pair;
  int from = -1; // quad vertex of c1
};

/// The steps of findSingularityAlignment for one cone: its single cell, the singular vertices on the cell's boundary,
/// and per pair the trace of its constraint through the parametrization.
class PairFinder {
public:
  PairFinder(const Mesh& mesh, const Parametrization& param, const QuadMesh& quads, const AlignmentOptions& options,
             SingularityAlignment& out)
      : mesh_(mesh), param_(param), quads_(quads), options_(options), out_(out), layout_(quads), tracer_(mesh, param),
        isCone_(mesh.numVertices(), 0) {
    for (int v : param.singularVertices) isCone_[v] = 1;
  }

  /// Appends the pairs of quad vertex c1 (when it is a cone) to `found`.
  void findPairsOf(int c1, std::vector<Found>& found);

private:
  std::map<int, std::array<int, 3>> singularOnCellBoundary(const LayoutFace& cell, int c1) const;
  void addPair(const LayoutFace& cell, int c1, int m1, int c2, const std::array<int, 3>& where,
               std::vector<Found>& found);
  bool traceConstraint(const LayoutFace& cell, int j, int X, int Y, bool alongX, SingularPair& pair);
  bool onFeature(const LayoutFace& cell, int j, int X, int Y, bool alongX, int separatrix) const;

  const Mesh& mesh_;
  const Parametrization& param_;
  const QuadMesh& quads_;
  const AlignmentOptions& options_;
  SingularityAlignment& out_;
  PatchLayout layout_;
  Tracer tracer_;
  std::vector<char> isCone_;
};

void PairFinder::findPairsOf(int c1, std::vector<Found>& found) {
  if (layout_.vertexOnBoundary(c1) || layout_.vertexQuads(c1).size() == 4) return;
  const int m1 = meshVertexOf(mesh_, quads_, c1);
  if (m1 < 0 || !isCone_[m1]) return;
  const LayoutFace cell = expandSingleCell(layout_, c1);
  const int k = int(cell.sectorFrames.size());
  if (k == 0) return;
  ++out_.stats.cones;
  const std::map<int, std::array<int, 3>> onBoundary = singularOnCellBoundary(cell, c1);
  for (const auto& [c2, where] : onBoundary) addPair(cell, c1, m1, c2, where, found);
}

// Singular vertices on the cell's boundary, in the sector frames: (sector, X, Y).
std::map<int, std::array<int, 3>> PairFinder::singularOnCellBoundary(const LayoutFace& cell, int c1) const {
  const int k = int(cell.sectorFrames.size());
  std::map<int, std::array<int, 3>> onBoundary; // quad vertex -> first occurrence
  for (int j = 0; j < k; ++j) {
    const int ax = cell.extent[j], ay = cell.extent[(j + 1) % k];
    std::array<int, 2> row = cell.sectorFrames[j];
    for (int y = 0; y < ay; ++y) {
      if (y > 0 && !layout_.step(row, 1)) break;
      std::array<int, 2> fr = row;
      for (int x = 0; x < ax; ++x) {
        if (x > 0 && !layout_.step(fr, 0)) break;
        const int e = fr[1];
        const int local[4][3] = {{mod4(e + 3), 0, 0}, {e, 1, 0}, {mod4(e + 1), 1, 1}, {mod4(e + 2), 0, 1}};
        for (const auto& l : local) {
          const int v = quads_.Q(fr[0], l[0]);
          if (v == c1 || layout_.vertexOnBoundary(v) || layout_.vertexQuads(v).size() == 4) continue;
          const int X = x + l[1], Y = y + l[2];
          if (X < ax && Y < ay && X > 0 && Y > 0) continue; // interior: cannot be singular in a valid cell
          onBoundary.emplace(v, std::array<int, 3>{j, X, Y});
        }
      }
    }
  }
  return onBoundary;
}

void PairFinder::addPair(const LayoutFace& cell, int c1, int m1, int c2, const std::array<int, 3>& where,
                         std::vector<Found>& found) {
  const int k = int(cell.sectorFrames.size());
  const int m2 = meshVertexOf(mesh_, quads_, c2);
  if (m2 < 0 || !isCone_[m2]) return;
  int j = where[0], X = where[1], Y = where[2];
  if (X == Y) return; // on the diagonal: no nearer separatrix (aspect 1)
  SingularPair pair;
  pair.from = m1;
  pair.to = m2;
  const bool alongX = Y < X; // nearest separatrix: j (the x axis) or j + 1 (the y axis)
  pair.separatrix = alongX ? j : (j + 1) % k;
  pair.mismatch = std::min(X, Y);
  pair.distance = std::max(X, Y);
  if (!traceConstraint(cell, j, X, Y, alongX, pair)) {
    ++out_.stats.traceFailures;
    return;
  }
  const bool feature = options_.respectFeatures && onFeature(cell, j, X, Y, alongX, pair.separatrix);
  if (feature) pair.dropped = "feature";
  else if (pair.mismatch > 0 && double(pair.distance) < options_.minAspect * pair.mismatch) pair.dropped = "aspect";
  found.push_back({pair, c1});
}

/// Traces the path from pair.from to pair.to and adds its alignment constraint to pair; false if the trace fails.
bool PairFinder::traceConstraint(const LayoutFace& cell, int j, int X, int Y, bool alongX, SingularPair& pair) {
  const int m1 = pair.from, m2 = pair.to;
  // The path: quad centres of the rectangle [0, X] x [0, Y] of sector j, from c1 to c2.
  const std::array<int, 2> f0 = cell.sectorFrames[j];
  // A quad filled into a face walk has no cell to start from.
  if (f0[0] < int(quads_.isFilledQuad.size()) && quads_.isFilledQuad[size_t(f0[0])]) return false;
  const int T = quads_.quadFace[f0[0]];
  const Vec2 cellCorner(quads_.quadCell(f0[0], 0), quads_.quadCell(f0[0], 1));
  const Vec2 origin = cellCorner + cornerOffset(f0[1] + 3);
  const Vec2 ex = sideDirection(f0[1]), ey = sideDirection(f0[1] + 1);
  auto at = [&](double x, double y) { return Vec2(origin + x * ex + y * ey); };
  const double xe = std::max(X, 1) - 0.5, ye = std::max(Y, 1) - 0.5;
  bool ok = true;
  tracer_.start(T, at(0.5, 0.5));
  ok = tracer_.moveTo(at(0, 0));
  const int T1 = tracer_.face();
  const int k1 = ok ? cornerAt(param_, T1, tracer_.point(), 1e-6) : -1;
  const std::vector<Crossing> back = tracer_.crossings();
  tracer_.start(T, at(0.5, 0.5));
  ok = ok && k1 >= 0 && mesh_.F(T1, k1) == m1 && tracer_.moveTo(at(xe, 0.5)) && tracer_.moveTo(at(xe, ye)) &&
       tracer_.moveTo(at(X, Y));
  const int T2 = tracer_.face();
  const int k2 = ok ? cornerAt(param_, T2, tracer_.point(), 1e-6) : -1;
  ok = ok && k2 >= 0 && mesh_.F(T2, k2) == m2;
  if (!ok) return false;
  // The map from T1's chart to T2's: the backward leg reversed, then the forward leg.
  SymbolicPoint g;
  g.row[0] = {{3 * T1 + k1, -1, 0, 1.0}};
  g.row[1] = {{3 * T1 + k1, -1, 1, 1.0}};
  Vec2 gNum = param_.uv.row(3 * T1 + k1).transpose();
  for (auto it = back.rbegin(); it != back.rend(); ++it) {
    tracer_.cross(g, it->edge, !it->forward);
    gNum = tracer_.cross(gNum, it->edge, !it->forward);
  }
  for (const Crossing& c : tracer_.crossings()) {
    tracer_.cross(g, c.edge, c.forward);
    gNum = tracer_.cross(gNum, c.edge, c.forward);
  }
  const Vec2 p2 = param_.uv.row(3 * T2 + k2).transpose();
  const Vec2 ex2 = rotateQuarterTurns(ex, tracer_.rotation()), ey2 = rotateQuarterTurns(ey, tracer_.rotation());
  // Check: the traced path reproduces the quad grid (c2 - c1 = X ex + Y ey in T2's chart).
  if ((p2 - gNum - (X * ex2 + Y * ey2)).norm() > 1e-5) return false;
  const Vec2 across = alongX ? ey2 : ex2; // c2 must move along this axis onto the separatrix
  const int comp = std::abs(across.x()) > 0.5 ? 0 : 1;
  pair.constraint.push_back({3 * T2 + k2, -1, comp, 1.0});
  for (ParamTerm t : g.row[comp]) {
    t.coefficient = -t.coefficient;
    pair.constraint.push_back(t);
  }
  return true;
}

// Feature directions: c1's separatrix, and c2's fine side pointing back along the line. The last quad of the
// path holds c2 at local (X - x0, Y - y0) of the sector frame; its frame seen from c2 is rotated by 180 degrees
// plus the corner offset, found by matching the corner.
bool PairFinder::onFeature(const LayoutFace& cell, int j, int X, int Y, bool alongX, int separatrix) const {
  const std::array<int, 2> f0 = cell.sectorFrames[j];
  const auto& s1 = cell.sectorFrames[separatrix];
  bool feature = quads_.sideIsFeature.size() && quads_.sideIsFeature(s1[0], mod4(s1[1] + 3));
  bool ok = true;
  std::array<int, 2> fr = f0;
  for (int i = 0; i + 1 < std::max(X, 1) && ok; ++i) ok = layout_.step(fr, 0);
  for (int i = 0; i + 1 < std::max(Y, 1) && ok; ++i) ok = layout_.step(fr, 1);
  if (ok && quads_.sideIsFeature.size()) {
    // Fine sides of the last quad at c2 along the line: along x (alongX) they are the sides between local
    // corners with the same y; the one touching c2 is the feature to look at.
    const int e = fr[1];
    const int lx = X - (std::max(X, 1) - 1), ly = Y - (std::max(Y, 1) - 1);
    // Side indices in frame (q, e): bottom (y = 0) is side e + 3, right (x = 1) is e, top (y = 1) is e + 1,
    // left (x = 0) is e + 2.
    int side = -1;
    if (alongX) side = ly == 0 ? mod4(e + 3) : mod4(e + 1);
    else side = lx == 0 ? mod4(e + 2) : e;
    feature = feature || quads_.sideIsFeature(fr[0], side);
  }
  return feature;
}

/// One pair per separatrix: the closest among those not dropped.
void selectClosest(std::vector<Found>& found) {
  std::map<std::pair<int, int>, size_t> bestOf;
  for (size_t i = 0; i < found.size(); ++i) {
    const SingularPair& p = found[i].pair;
    if (!p.dropped.empty()) continue;
    auto key = std::make_pair(found[i].from, p.separatrix);
    auto it = bestOf.find(key);
    if (it == bestOf.end()) {
      bestOf.emplace(key, i);
    } else {
      const SingularPair& q = found[it->second].pair;
      if (std::make_pair(p.distance, p.mismatch) < std::make_pair(q.distance, q.mismatch)) it->second = i;
    }
  }
  for (const auto& [key, i] : bestOf) found[i].pair.selected = true;
}

/// Moves the pairs into out, with their counts.
void collectPairs(std::vector<Found>& found, SingularityAlignment& out) {
  for (auto& f : found) {
    SingularPair& p = f.pair;
    if (p.dropped.empty() && !p.selected) p.dropped = "farther";
    ++out.stats.pairs;
    out.stats.alignedBefore += p.mismatch == 0;
    out.stats.selected += p.selected;
    out.stats.droppedAspect += p.dropped == "aspect";
    out.stats.droppedFeature += p.dropped == "feature";
    out.stats.droppedFarther += p.dropped == "farther";
    out.pairs.push_back(std::move(p));
  }
}

} // namespace

std::vector<ParamConstraint> SingularityAlignment::constraints() const {
  std::vector<ParamConstraint> out;
  for (const auto& p : pairs)
    if (p.selected) out.push_back(p.constraint);
  return out;
}

double evaluateConstraint(const Parametrization& param, const ParamConstraint& constraint) {
  double s = 0;
  for (const ParamTerm& t : constraint) {
    if (t.corner >= 0) {
      TMESH_REQUIRE(t.corner < param.uv.rows(), "constraint corner " << t.corner << " out of range");
      s += t.coefficient * param.uv(t.corner, t.component);
    } else {
      TMESH_REQUIRE(t.edge >= 0 && t.edge < param.edgeTranslation.rows(), "constraint edge " << t.edge
                                                                                          << " out of range");
      s += t.coefficient * param.edgeTranslation(t.edge, t.component);
    }
  }
  return s;
}

SingularityAlignment findSingularityAlignment(const Mesh& mesh, const Parametrization& param, const QuadMesh& quads,
                                              const AlignmentOptions& options) {
  const auto t0 = std::chrono::steady_clock::now();
  validate(options);
  TMESH_REQUIRE(quads.adjacentQuad.rows() == quads.Q.rows() && quads.vertexValence.size() == quads.V.rows(),
                "alignment: the quad mesh has no adjacency (computeQuadTopology)");
  TMESH_REQUIRE(param.uv.rows() == 3 * mesh.numFaces(), "alignment: the parametrization does not match the mesh");
  SingularityAlignment out;
  PairFinder finder(mesh, param, quads, options, out);
  std::vector<Found> found;
  for (int c1 : quads.singularVertices) finder.findPairsOf(c1, found);
  selectClosest(found);
  collectPairs(found, out);
  if (out.stats.traceFailures > 0)
    out.warnings.push_back("alignment: " + std::to_string(out.stats.traceFailures) +
                           " singularity pairs could not be traced through the parametrization and were left out");
  out.stats.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return out;
}

} // namespace tmesh
