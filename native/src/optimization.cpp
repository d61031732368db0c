// T-mesh optimization (Myles et al. 2010, Section 5.3): refinement, extension and relocation on the fine-quad
// layout, chosen greedily from a priority queue of energy decreases.
#include "tmesh/optimization.h"

#include "detail/quarter_turns.h"

#include <algorithm>
#include <chrono>
#include <cmath>
#include <limits>
#include <queue>
#include <unordered_set>

namespace tmesh {
namespace {

using detail::mod4;

constexpr double kInf = std::numeric_limits<double>::infinity();
/// Grid direction leaving side j of a rectangle: side 0 (t = 0) -> -y, 1 (s = L) -> +x, 2 (t = W) -> +y, 3 -> -x.
constexpr int kOutDir[4] = {3, 0, 1, 2};

/// 1 + w(ratio - 1) with w(t) = k t^3 for t > 0 (the multiplicative penalty of Section 5.3).
double penalty(double ratio, double k) {
  const double t = ratio - 1.0;
  return t > 0 ? 1.0 + k * t * t * t : 1.0;
}

/// Point at quad-local (a, b) of quad q whose corner c00 sits at local (0, 0) (corners counter-clockwise).
Eigen::Vector3d quadPoint(const QuadMesh& qm, int q, int c00, double a, double b) {
  const Eigen::Vector3d p00 = qm.V.row(qm.Q(q, c00)).transpose();
  const Eigen::Vector3d p10 = qm.V.row(qm.Q(q, (c00 + 1) % 4)).transpose();
  const Eigen::Vector3d p11 = qm.V.row(qm.Q(q, (c00 + 2) % 4)).transpose();
  const Eigen::Vector3d p01 = qm.V.row(qm.Q(q, (c00 + 3) % 4)).transpose();
  return (1 - a) * (1 - b) * p00 + a * (1 - b) * p10 + a * b * p11 + (1 - a) * b * p01;
}

/// Root mean square residual of cubic Bezier curves (end points interpolated, inner control points by least
/// squares) through the rows and columns of an 8 x 8 sample grid (row-major, s minor).
double bezierNetworkRms(const std::array<Eigen::Vector3d, 64>& P) {
  static const auto basis = [] {
    std::array<std::array<double, 4>, 8> B{};
    for (int k = 0; k < 8; ++k) {
      const double t = k / 7.0, u = 1 - t;
      B[k] = {u * u * u, 3 * u * u * t, 3 * u * t * t, t * t * t};
    }
    return B;
  }();
  static const Eigen::Matrix2d inverse = [] {
    Eigen::Matrix2d M = Eigen::Matrix2d::Zero();
    for (int k = 0; k < 8; ++k) {
      M(0, 0) += basis[k][1] * basis[k][1];
      M(0, 1) += basis[k][1] * basis[k][2];
      M(1, 1) += basis[k][2] * basis[k][2];
    }
    M(1, 0) = M(0, 1);
    return Eigen::Matrix2d(M.inverse());
  }();
  double sum = 0;
  std::array<Eigen::Vector3d, 8> d;
  for (int curve = 0; curve < 16; ++curve) {
    auto sample = [&](int k) -> const Eigen::Vector3d& {
      return curve < 8 ? P[size_t(curve) * 8 + k] : P[size_t(k) * 8 + (curve - 8)];
    };
    const Eigen::Vector3d p0 = sample(0), p3 = sample(7);
    Eigen::Vector3d r1 = Eigen::Vector3d::Zero(), r2 = Eigen::Vector3d::Zero();
    for (int k = 0; k < 8; ++k) {
      d[k] = sample(k) - basis[k][0] * p0 - basis[k][3] * p3;
      r1 += basis[k][1] * d[k];
      r2 += basis[k][2] * d[k];
    }
    const Eigen::Vector3d c1 = inverse(0, 0) * r1 + inverse(0, 1) * r2;
    const Eigen::Vector3d c2 = inverse(1, 0) * r1 + inverse(1, 1) * r2;
    for (int k = 0; k < 8; ++k) sum += (d[k] - basis[k][1] * c1 - basis[k][2] * c2).squaredNorm();
  }
  return std::sqrt(sum / (16.0 * 8.0));
}

/// Geometric error of an L x W patch: cell(i, j, x, y) gives the quad and its (0, 0) corner of the cell (x, y)
/// holding sample (i, j) (row-major samples, i along the length).
template <class CellQuad>
double sampledError(const QuadMesh& qm, int L, int W, const CellQuad& cell, double diagonal) {
  std::array<Eigen::Vector3d, 64> P;
  for (int j = 0; j < 8; ++j) {
    const double t = W * (j / 7.0);
    const int y = std::min(int(std::floor(t)), W - 1);
    for (int i = 0; i < 8; ++i) {
      const double s = L * (i / 7.0);
      const int x = std::min(int(std::floor(s)), L - 1);
      const auto [q, c00] = cell(i, j, x, y);
      P[size_t(j) * 8 + i] = quadPoint(qm, q, c00, s - x, t - y);
    }
  }
  return bezierNetworkRms(P) / diagonal;
}

/// The unit of the geometric error: the quads' bounding diagonal (1 for a degenerate mesh).
double errorUnit(const QuadMesh& qm) {
  const double d = boundingDiagonal(qm.V);
  return d > 0 ? d : 1.0;
}

enum class OpKind { Refine = 0, Extend = 1, Relocate = 2 };

struct Op {
  double delta = 0; ///< energy change (negative)
  OpKind kind = OpKind::Refine;
  int face = -1;
  int side = 0;  ///< Refine: 0 splits the length, 1 the width; Extend / Relocate: side 0..3 of the face
  int param = 0; ///< Extend: rows d; Relocate: steps, > 0 the face grows, < 0 it shrinks
  int version = 0;
};

struct OpOrder {
  bool operator()(const Op& a, const Op& b) const { // "a after b": largest decrease first, then a fixed order
    if (a.delta != b.delta) return a.delta > b.delta;
    if (a.face != b.face) return a.face > b.face;
    if (a.kind != b.kind) return int(a.kind) > int(b.kind);
    if (a.side != b.side) return a.side > b.side;
    return a.param > b.param;
  }
};

class Optimizer {
public:
  Optimizer(const QuadMesh& qm, PatchLayout& layout, const OptimizationOptions& opt, const ProgressCallback& progress)
      : qm_(qm), L_(layout), opt_(opt), progress_(progress), diagonal_(errorUnit(qm)) {
    const int nq = L_.numQuads();
    posX_.assign(nq, 0);
    posY_.assign(nq, 0);
    posC_.assign(nq, 0);
    posBuild_.assign(nq, 0);
    stripStamp_.assign(nq, 0);
    stripRow_.assign(nq, 0);
  }

  OptimizationStats stats;

  double total() const {
    double e = 0;
    for (size_t f = 0; f < energy_.size(); ++f)
      if (live(int(f))) e += energy_[f];
    return e;
  }

  void run() {
    const int nf = int(L_.faces().size());
    energy_.assign(nf, 0);
    version_.assign(nf, 0);
    for (int f = 0; f < nf; ++f) {
      if (!live(f)) continue;
      energy_[f] = faceEnergy(f, true);
      TMESH_REQUIRE(std::isfinite(energy_[f]), "T-mesh optimization: patch " << f << " is not a valid rectangle");
    }
    rects_.resize(nf);
    for (int f = 0; f < nf; ++f) saveRect(f);
    stats.energyBefore = total();
    newRound();
    for (int f = 0; f < nf; ++f) {
      if (live(f)) generate(f);
      if (f % 64 == 0) reportProgress(progress_, "optimize", 0.3 * f / std::max(nf, 1));
    }
    int applied = 0;
    while (!queue_.empty() && applied < opt_.maxOperations) {
      Op op = queue_.top();
      queue_.pop();
      if (op.face >= int(version_.size()) || !live(op.face) || version_[op.face] != op.version) {
        ++stats.stale;
        continue;
      }
      const Trial trial = begin();
      double delta = evaluate(op);
      if (std::isfinite(delta) && !verifyTrial()) { // the full validation disagrees: drop it
        ++stats.rejected;
        delta = kInf;
      }
      if (!(delta < -tolerance())) {
        end(trial);
        continue;
      }
      if (std::abs(delta - op.delta) > 1e-9 * std::max(1.0, std::abs(op.delta))) {
        end(trial); // the neighbourhood changed since the operation was queued: queue it again with its new value
        op.delta = delta;
        queue_.push(op);
        continue;
      }
      commit();
      ++applied;
      if (op.kind == OpKind::Refine) ++stats.refinements;
      if (op.kind == OpKind::Extend) ++stats.extensions;
      if (op.kind == OpKind::Relocate) ++stats.relocations;
      if (applied % 16 == 0)
        reportProgress(progress_, "optimize", 0.3 + 0.7 * applied / double(applied + queue_.size() + 1));
    }
    stats.energyAfter = total();
  }

private:
  struct Trial {
    size_t mark = 0;
    int faces = 0;
  };

  bool live(int f) const {
    const auto& F = L_.faces()[f];
    return F.alive && F.size > 0;
  }
  double tolerance() const { return 1e-12 * std::max(1.0, stats.energyBefore); }
  double committed(int f) const { return f < int(energy_.size()) ? energy_[f] : 0.0; }

  // ---- trials: a change of the layout with its energy, rolled back or committed ----
  Trial begin() {
    trialFaces_.clear();
    ++trialValue_;
    return {L_.mark(), int(L_.faces().size())};
  }
  void end(const Trial& t) {
    L_.rollback(t.mark);
    L_.truncateFaces(t.faces);
    // Validation and setRect record rectangles of the trial's state; put back the committed ones.
    for (int f : trialFaces_) dirty_.push_back(f);
    for (int f : dirty_)
      if (f < t.faces && f < int(rects_.size()) && L_.faces()[f].size > 0) {
        const Rect& r = rects_[f];
        L_.setRect(f, r.origin, r.length, r.width);
      }
    dirty_.clear();
    trialFaces_.clear();
    ++trialValue_;
  }
  struct Rect {
    std::array<int, 2> origin{{-1, -1}};
    int length = 0, width = 0;
  };
  struct Grid {
    Rect rect;
    uint64_t build = 0; ///< 0: none yet
    std::vector<std::array<int, 2>> cells;
  };
  void saveRect(int f) {
    if (int(rects_.size()) <= f) rects_.resize(f + 1);
    const LayoutFace& F = L_.faces()[f];
    rects_[f] = {F.origin, F.length, F.width};
  }
  void setTrialEnergy(int f, double e) {
    if (int(trialStamp_.size()) <= f) {
      trialStamp_.resize(f + 1, 0);
      trialEnergy_.resize(f + 1, 0);
    }
    if (trialStamp_[f] != trialValue_) {
      trialStamp_[f] = trialValue_;
      trialFaces_.push_back(f);
    }
    trialEnergy_[f] = e;
  }
  /// Re-evaluates the given faces of the trial; returns the trial's energy change (+inf if one is invalid).
  double updateTrial(const std::vector<int>& faces, bool validate) {
    for (int f : faces) {
      const double e = faceEnergy(f, validate);
      if (!std::isfinite(e)) return kInf;
      setTrialEnergy(f, e);
    }
    double delta = 0;
    for (int f : trialFaces_) delta += trialEnergy_[f] - committed(f);
    return delta;
  }
  /// Full validation of every face the trial changed (the trial itself trusts sub-rectangles and the moves' own
  /// checks): true if each is valid with the energy the trial found, which commit() then keeps.
  bool verifyTrial() {
    for (int f : trialFaces_) {
      if (L_.faces()[f].size == 0) continue;
      const double e = faceEnergy(f, true);
      if (!std::isfinite(e) || std::abs(e - trialEnergy_[f]) > 1e-9 * std::max(1.0, e)) return false;
    }
    return true;
  }

  /// Frames of the 8 x 8 error samples of a Rect face from its recorded origin (walks rows, not the whole grid).
  void sampleCells(const LayoutFace& F, std::array<std::array<int, 2>, 64>& cells) const {
    std::array<int, 8> xs, ys;
    for (int k = 0; k < 8; ++k) {
      xs[k] = std::min(int(std::floor(F.length * (k / 7.0))), F.length - 1);
      ys[k] = std::min(int(std::floor(F.width * (k / 7.0))), F.width - 1);
    }
    std::array<int, 2> row = F.origin;
    int cy = 0;
    for (int j = 0; j < 8; ++j) {
      for (; cy < ys[j]; ++cy) L_.step(row, 1);
      std::array<int, 2> cur = row;
      int cx = 0;
      for (int i = 0; i < 8; ++i) {
        for (; cx < xs[i]; ++cx) L_.step(cur, 0);
        cells[size_t(j) * 8 + i] = cur;
      }
    }
  }

  /// Corner vertices of a Rect face's recorded rectangle are four distinct fine vertices (walks its sides).
  bool cornersDistinct(const LayoutFace& F) const {
    std::array<int, 2> c10 = F.origin, c01 = F.origin;
    for (int k = 1; k < F.length; ++k) L_.step(c10, 0);
    for (int k = 1; k < F.width; ++k) L_.step(c01, 1);
    std::array<int, 2> c11 = c10;
    for (int k = 1; k < F.width; ++k) L_.step(c11, 1);
    const int c[4] = {L_.frameCorner(F.origin, 2, 3), L_.frameCorner(c10, 0, 3), L_.frameCorner(c11, 0, 1),
                      L_.frameCorner(c01, 2, 1)};
    for (int a = 0; a < 4; ++a)
      for (int b = a + 1; b < 4; ++b)
        if (c[a] == c[b]) return false;
    return true;
  }

  /// The energy terms of an L x W rectangle that depend on its size alone: (1/L + 1/W) times the aspect penalty.
  double sizeEnergy(int Lx, int Wy) const {
    double e = 1.0 / Lx + 1.0 / Wy;
    if (opt_.maxAspect > 0)
      e *= penalty(double(std::max(Lx, Wy)) / std::min(Lx, Wy) / opt_.maxAspect, opt_.penaltyWeight);
    return e;
  }

  /// Energy of a face (0 if it has no quads). validate: walk and check it (+inf if it is not a valid rectangle with
  /// four distinct corners); otherwise its recorded rectangle is trusted. The geometric error goes to *error.
  double faceEnergy(int f, bool validate, double* error = nullptr) {
    ++stats.evaluated;
    if (L_.faces()[f].size == 0) return 0.0;
    if (validate && (L_.faces()[f].kind != FaceKind::Rect || !L_.validateFace(f) || !cornersDistinct(L_.faces()[f])))
      return kInf;
    const LayoutFace& F = L_.faces()[f];
    const int Lx = F.length, Wy = F.width;
    double e = sizeEnergy(Lx, Wy);
    double err = 0;
    if (opt_.maxError > 0) {
      std::array<std::array<int, 2>, 64> cells;
      sampleCells(F, cells);
      err = sampledError(
          qm_, Lx, Wy,
          [&](int i, int j, int, int) {
            const auto& g = cells[size_t(j) * 8 + i];
            return std::pair<int, int>{g[0], mod4(g[1] + 3)};
          },
          diagonal_);
      e *= penalty(err / opt_.maxError, opt_.penaltyWeight);
    }
    if (error) *error = err;
    return e;
  }

  /// Applies op (with its parameter) to the layout; returns the energy change, +inf if invalid. The caller rolls back
  /// or commits.
  double evaluate(const Op& op) {
    switch (op.kind) {
    case OpKind::Refine:
      return refine(op.face, op.side);
    case OpKind::Extend: {
      Extension x;
      if (!prepareExtension(op.face, op.side, op.param, x) || int(x.strip.size()) < op.param) return kInf;
      return extend(x, op.param);
    }
    case OpKind::Relocate:
      return relocate(op.face, op.side, op.param, nullptr);
    }
    return kInf;
  }

  /// Frame of cell (x, y) of a committed (valid) Rect face, walked from its origin.
  std::array<int, 2> cellFrame(const LayoutFace& F, int x, int y) const {
    std::array<int, 2> fr = F.origin;
    for (int k = 0; k < y; ++k) L_.step(fr, 1);
    for (int k = 0; k < x; ++k) L_.step(fr, 0);
    return fr;
  }

  // ---- refinement ----
  double refine(int f, int axis) {
    const LayoutFace F = L_.faces()[f];
    const int n = axis == 0 ? F.length : F.width;
    if (n < 2) return kInf;
    const int m = n / 2;
    std::vector<int> half;
    half.reserve(size_t(F.size));
    std::array<int, 2> row = F.origin;
    std::array<int, 2> halfOrigin{};
    for (int y = 0; y < F.width; ++y) {
      if (y > 0) L_.step(row, 1);
      std::array<int, 2> cur = row;
      for (int x = 0; x < F.length; ++x) {
        if (x > 0) L_.step(cur, 0);
        if ((axis == 0 ? x : y) < m) continue;
        if (half.empty()) halfOrigin = cur;
        half.push_back(cur[0]);
      }
    }
    L_.setAnchor(f, F.origin[0]);
    dirty_.push_back(f);
    const int nf = L_.addFace(LayoutFace{}, half);
    // Both halves are sub-rectangles of a valid rectangle.
    L_.setRect(f, F.origin, axis == 0 ? m : F.length, axis == 0 ? F.width : m);
    L_.setRect(nf, halfOrigin, axis == 0 ? F.length - m : F.length, axis == 0 ? F.width : F.width - m);
    return updateTrial({f, nf}, false);
  }

  /// refine()'s energy change without the geometric error, from the halves' sizes (in updateTrial's order), without
  /// walking the face and relabelling a half (O(area) per trial). It leaves what refine's rolled-back trial leaves:
  /// the face's anchor at its rectangle's origin quad, and end() puts back its committed rectangle.
  double refineBySize(int f, int axis) {
    const LayoutFace F = L_.faces()[f];
    const int n = axis == 0 ? F.length : F.width;
    if (n < 2) return kInf;
    const int m = n / 2;
    L_.setAnchor(f, F.origin[0]);
    dirty_.push_back(f);
    const double first = sizeEnergy(axis == 0 ? m : F.length, axis == 0 ? F.width : m);
    const double second = sizeEnergy(axis == 0 ? F.length - m : F.length, axis == 0 ? F.width : F.width - m);
    double delta = first - committed(f);
    delta += second - 0.0; // the new half has no committed energy
    return delta;
  }

  // ---- extension ----
  /// Frames of the cells along side j of a committed face, in order along the side.
  std::vector<std::array<int, 2>> sideFrames(int f, int j) const {
    std::vector<std::array<int, 2>> out;
    const LayoutFace& F = L_.faces()[f];
    const int Lx = F.length, Wy = F.width;
    std::array<int, 2> fr = j == 1 ? cellFrame(F, Lx - 1, 0) : j == 2 ? cellFrame(F, 0, Wy - 1) : F.origin;
    const int n = (j == 0 || j == 2) ? Lx : Wy;
    const int along = (j == 0 || j == 2) ? 0 : 1;
    for (int i = 0; i < n; ++i) {
      if (i > 0) L_.step(fr, along);
      out.push_back(fr);
    }
    return out;
  }

  /// Rows of quads in front of side j of face f, up to `rows` (fewer where the first layer of faces in front ends,
  /// a feature or the boundary is reached, or a quad repeats). strip[k][i]: row k + 1, column i.
  std::vector<std::vector<std::array<int, 2>>> frontRows(int f, int j, int rows) {
    std::vector<std::vector<std::array<int, 2>>> strip;
    std::vector<std::array<int, 2>> cur = sideFrames(f, j);
    if (cur.empty()) return strip;
    const int dir = kOutDir[j];
    const auto& label = L_.label();
    std::vector<int> first(cur.size(), -1);
    ++stripValue_;
    for (int k = 0; k < rows; ++k) {
      std::vector<std::array<int, 2>> next = cur;
      bool ok = true;
      for (size_t i = 0; i < next.size() && ok; ++i) {
        auto& fr = next[i];
        const int exit = mod4(fr[1] + dir);
        if (qm_.sideIsFeature.size() && qm_.sideIsFeature(fr[0], exit)) ok = false;
        else if (!L_.step(fr, dir)) ok = false;
        else {
          const int q = fr[0], lab = label[q];
          if (lab < 0 || lab == f || stripStamp_[q] == stripValue_) ok = false;
          else if (k == 0) first[i] = lab;
          else if (lab != first[i]) ok = false;
          if (ok) stripStamp_[q] = stripValue_, stripRow_[q] = k;
        }
      }
      if (!ok) break;
      strip.push_back(next);
      cur = std::move(next);
    }
    return strip;
  }

  /// A face in front of a strip, in the frame its validation would give it (from its anchor quad, see
  /// validateRect): cell (x, y) of that L x W grid is cell (cx, cy) of its committed grid turned by `turn` quarters.
  struct Front {
    int face = -1;
    int Lx = 0, Wy = 0;
    const std::array<int, 2>* grid = nullptr; ///< the face's committed grid (gridOf; its buffer)
    int Lc = 0, Wc = 0, turn = 0;            ///< its size and the frame's turn from it
    bool alongY = false; ///< the strip grows along g's y
    /// Position in this frame of committed cell (cx, cy).
    std::array<int, 2> fromCommitted(int cx, int cy) const {
      switch (turn) {
      case 1: return {cy, Lc - 1 - cx};
      case 2: return {Lc - 1 - cx, Wc - 1 - cy};
      case 3: return {Wc - 1 - cy, cx};
      default: return {cx, cy};
      }
    }
    /// Frame of cell (x, y) in this frame.
    std::array<int, 2> cell(int x, int y) const {
      int cx = x, cy = y;
      if (turn == 1) cx = Lc - 1 - y, cy = x;
      if (turn == 2) cx = Lc - 1 - x, cy = Wc - 1 - y;
      if (turn == 3) cx = y, cy = Wc - 1 - x;
      const auto& c = grid[size_t(cy) * Lc + cx];
      return {c[0], mod4(c[1] + turn)};
    }
  };
  /// The grid of a committed face, row by row, walked from its committed rectangle (rects_; every committed face is a
  /// valid rectangle: run() and verifyTrial() checked it). A grid is a function of the rectangle's origin frame,
  /// length and width, so it is kept until the face's committed rectangle changes; the quads' positions in it
  /// (posX_, posY_, posC_) stay tagged with the build that wrote them (posBuild_).
  const Grid& gridOf(int g) {
    if (int(grids_.size()) <= g) grids_.resize(g + 1);
    Grid& c = grids_[g];
    const Rect& r = rects_[g];
    if (c.build != 0 && c.rect.origin == r.origin && c.rect.length == r.length && c.rect.width == r.width) return c;
    c.rect = r;
    c.build = ++gridBuilds_;
    c.cells.resize(size_t(r.length) * r.width);
    std::array<int, 2> rowStart = r.origin;
    for (int y = 0; y < r.width; ++y) {
      if (y > 0) L_.step(rowStart, 1);
      std::array<int, 2> cur = rowStart;
      for (int xx = 0; xx < r.length; ++xx) {
        if (xx > 0) L_.step(cur, 0);
        c.cells[size_t(y) * r.length + xx] = cur;
        posX_[cur[0]] = xx;
        posY_[cur[0]] = y;
        posC_[cur[0]] = cur[1];
        posBuild_[cur[0]] = c.build;
      }
    }
    return c;
  }
  /// Face g (committed) as a Front, in the frame of its anchor quad, which is recorded as its rectangle: what
  /// validating it records (the anchor may have moved since the commit), without walking and checking its area.
  bool frontOf(int g, Front& fr) {
    const LayoutFace& F = L_.faces()[g];
    if (F.kind != FaceKind::Rect || F.anyQuad < 0 || L_.label()[F.anyQuad] != g) return false;
    const Grid& grid = gridOf(g);
    const int a = F.anyQuad;
    if (posBuild_[a] != grid.build) return false;
    fr.face = g;
    fr.grid = grid.cells.data();
    fr.Lc = grid.rect.length;
    fr.Wc = grid.rect.width;
    fr.turn = mod4(-posC_[a]); // the anchor's frame {a, 0} is its committed frame turned by -posC_[a]
    fr.Lx = fr.turn % 2 ? fr.Wc : fr.Lc;
    fr.Wy = fr.turn % 2 ? fr.Lc : fr.Wc;
    L_.setRect(g, fr.cell(0, 0), fr.Lx, fr.Wy);
    return true;
  }
  struct StripCell {
    int front, x, y; ///< index into fronts and the cell's position in that face's grid
  };
  struct Extension {
    int face = -1, side = -1;
    std::vector<std::vector<std::array<int, 2>>> strip;
    std::vector<std::vector<StripCell>> where;
    std::vector<Front> fronts;
    int stamp = 0; ///< stripStamp_ value of the strip's quads (stripRow_ holds their row)
    /// The checks of grownFaceValid that do not depend on the rows taken, per row from row -1 (the face's own side),
    /// filled as trials reach them: rowOk[k + 1] (row k >= 0 is a grid row without feature sides between its
    /// columns) and farRegular[k + 1] (the vertices between its columns on its far side are regular).
    mutable std::vector<std::array<int, 2>> sideRow; ///< sideFrames of the face's side (grownFaceValid)
    mutable std::vector<char> rowOk, farRegular;
  };

  /// The strip in front of side j of f (up to maxRows) and where its quads sit in the faces in front.
  bool prepareExtension(int f, int j, int maxRows, Extension& x) {
    x.face = f;
    x.side = j;
    x.strip = frontRows(f, j, maxRows);
    x.stamp = stripValue_;
    if (x.strip.empty()) return false;
    const int dir = kOutDir[j];
    std::vector<int> G;
    for (const auto& fr : x.strip[0]) G.push_back(L_.label()[fr[0]]);
    std::sort(G.begin(), G.end());
    G.erase(std::unique(G.begin(), G.end()), G.end());
    for (int g : G) {
      Front fr;
      if (!frontOf(g, fr)) return false;
      x.fronts.push_back(fr);
    }
    x.where.resize(x.strip.size());
    for (size_t k = 0; k < x.strip.size(); ++k) {
      for (const auto& c : x.strip[k]) {
        const int q = c[0];
        // frontRows gives every row's quad i the label of row 0's, one of G.
        const int id = int(std::lower_bound(G.begin(), G.end(), L_.label()[q]) - G.begin());
        if (id == int(G.size()) || G[id] != L_.label()[q] || posBuild_[q] != grids_[G[id]].build) return false;
        const Front& fr = x.fronts[id];
        const auto p = fr.fromCommitted(posX_[q], posY_[q]);
        x.where[k].push_back({id, p[0], p[1]});
        if (k == 0) {
          // Direction of growth in g's grid: the side of q the strip continues through, relative to g's +x side.
          const int gdir = mod4(mod4(c[1] + dir) - mod4(posC_[q] + fr.turn));
          x.fronts[id].alongY = gdir == 1 || gdir == 3;
        }
      }
    }
    return true;
  }

  /// Bounding box of the strip's cells in one face in front (its grid coordinates).
  struct Box {
    int x0 = INT32_MAX, x1 = -1, y0 = INT32_MAX, y1 = -1, count = 0;
    void add(const StripCell& c) {
      x0 = std::min(x0, c.x), x1 = std::max(x1, c.x + 1);
      y0 = std::min(y0, c.y), y1 = std::max(y1, c.y + 1);
      ++count;
    }
    bool rectangular() const { return count == (x1 - x0) * (y1 - y0); }
  };
  /// What is left of face fr when the box b leaves it: up to four rectangles {x0, x1, y0, y1} (empty ones have
  /// x1 <= x0 or y1 <= y0); bands across the direction of growth keep fr's full width.
  static std::array<std::array<int, 4>, 4> piecesOf(const Front& fr, const Box& b) {
    if (fr.alongY)
      return {{{0, fr.Lx, 0, b.y0}, {0, fr.Lx, b.y1, fr.Wy}, {0, b.x0, b.y0, b.y1}, {b.x1, fr.Lx, b.y0, b.y1}}};
    return {{{0, b.x0, 0, fr.Wy}, {b.x1, fr.Lx, 0, fr.Wy}, {b.x0, b.x1, 0, b.y0}, {b.x0, b.x1, b.y1, fr.Wy}}};
  }

  /// Grows face x.face across its side by d rows of the prepared strip. Each face g in front loses its part of the
  /// strip; what is left of g is cut into rectangles along the strip's sides (bands across the direction of growth
  /// keep g's full width). build = false (without the geometric error only): the grown face is checked without
  /// relabelling the rows, and the pieces of the faces in front are not made (their area per trial); their energies
  /// follow from their sizes (sub-rectangles of valid rectangles, as when they are made), summed in the order
  /// updateTrial would sum them, so the change is the same number. The caller must then only end() the trial.
  double extend(const Extension& x, int d, bool build = true) {
    if (d < 1 || d > int(x.strip.size())) return kInf;
    const int f = x.face;
    std::vector<Box> box(x.fronts.size());
    for (int k = 0; k < d; ++k)
      for (const StripCell& c : x.where[k]) box[c.front].add(c);
    for (const Box& b : box)
      if (!b.rectangular()) return kInf; // the strip's part is not a rectangle
    if (!build) {
      TMESH_CHECK(opt_.maxError <= 0, "T-mesh optimization: an unbuilt extension trial needs the energy of sizes");
      // end() puts back the committed rectangles of these faces, as after a built trial (frontOf recorded the faces
      // in front in their anchors' frames; later steps read the committed frames).
      dirty_.push_back(f);
      for (const Front& fr : x.fronts) dirty_.push_back(fr.face);
      Rect grown;
      if (!grownFaceValid(x, d, grown)) return kInf;
      const Rect& F = grown;
      double delta = sizeEnergy(F.length, F.width) - committed(f);
      for (size_t id = 0; id < x.fronts.size(); ++id) {
        const Front& fr = x.fronts[id];
        bool kept = false;
        for (const auto& p : piecesOf(fr, box[id])) {
          if (p[1] <= p[0] || p[3] <= p[2]) continue;
          delta += sizeEnergy(p[1] - p[0], p[3] - p[2]) - (kept ? 0.0 : committed(fr.face));
          kept = true;
        }
        if (!kept) delta += 0.0 - committed(fr.face); // g is used up
      }
      return delta;
    }
    for (int k = 0; k < d; ++k)
      for (const auto& c : x.strip[k]) L_.setLabel(c[0], f);
    dirty_.push_back(f);
    for (const Front& fr : x.fronts) dirty_.push_back(fr.face);
    std::vector<int> changed{f};
    std::vector<std::pair<int, Rect>> rects;
    for (size_t id = 0; id < x.fronts.size(); ++id) {
      const Front& fr = x.fronts[id];
      const Box& b = box[id];
      changed.push_back(fr.face);
      bool kept = false;
      for (const auto& p : piecesOf(fr, b)) {
        if (p[1] <= p[0] || p[3] <= p[2]) continue;
        std::vector<int> quads;
        for (int y = p[2]; y < p[3]; ++y)
          for (int xx = p[0]; xx < p[1]; ++xx) quads.push_back(fr.cell(xx, y)[0]);
        const auto origin = fr.cell(p[0], p[2]);
        int face = fr.face;
        if (!kept) {
          L_.setAnchor(fr.face, quads.front()); // the first piece keeps g's label
          kept = true;
        } else {
          face = L_.addFace(LayoutFace{}, quads);
          changed.push_back(face);
        }
        rects.push_back({face, {origin, p[1] - p[0], p[3] - p[2]}});
      }
    }
    for (const auto& [face, r] : rects) L_.setRect(face, r.origin, r.length, r.width); // sub-rectangles of valid ones
    L_.setAnchor(f, x.strip[d - 1].front()[0]);
    Rect grown;
    if (!grownFaceValid(x, d, grown)) return kInf; // singular vertices, features or self-contact in the strip
    L_.setRect(f, grown.origin, grown.length, grown.width); // end() restores the committed one if the trial is dropped
    return updateTrial(changed, false);
  }

  /// The rows d of x with the lowest energy change and that change (d = 0: none is valid). Without the geometric
  /// error the change of every d follows from rectangle sizes alone (the grown face, and the pieces of every face in
  /// front, as extend() cuts them), so the d are tried in the order of that prediction, each as a real trial, until
  /// the next prediction is above the best valid change found: the same choice as trying every d (the smallest d
  /// among equal changes), at the cost of a few trials instead of one per row (each relabels d rows and rebuilds the
  /// faces in front, so trying every d grew like the strip's area times its length). With the geometric error every
  /// d is tried.
  std::pair<int, double> bestExtension(const Extension& x) {
    const int rows = int(x.strip.size());
    int bestD = 0;
    double bestDelta = kInf;
    auto tryRows = [&](int d) {
      const Trial t = begin();
      const double delta = extend(x, d, opt_.maxError > 0);
      end(t);
      if (delta < bestDelta || (delta == bestDelta && d < bestD)) bestDelta = delta, bestD = d;
    };
    if (opt_.maxError > 0) {
      for (int d = 1; d <= rows; ++d) tryRows(d);
      return {bestD, bestDelta};
    }
    std::vector<Box> box(x.fronts.size());
    const LayoutFace F = L_.faces()[x.face];
    const bool alongSide = x.side == 0 || x.side == 2; // the strip adds to the width
    std::vector<std::pair<double, int>> predicted;
    for (int d = 1; d <= rows; ++d) {
      for (const StripCell& c : x.where[d - 1]) box[c.front].add(c);
      double delta = sizeEnergy(F.length + (alongSide ? 0 : d), F.width + (alongSide ? d : 0)) - committed(x.face);
      bool rectangular = true;
      for (size_t id = 0; id < x.fronts.size() && rectangular; ++id) {
        rectangular = box[id].rectangular();
        delta -= committed(x.fronts[id].face);
        for (const auto& p : piecesOf(x.fronts[id], box[id]))
          if (p[1] > p[0] && p[3] > p[2]) delta += sizeEnergy(p[1] - p[0], p[3] - p[2]);
      }
      if (rectangular) predicted.push_back({delta, d});
    }
    std::sort(predicted.begin(), predicted.end());
    for (const auto& [prediction, d] : predicted) {
      if (std::isfinite(bestDelta) && prediction > bestDelta + 1e-9 * std::max(1.0, std::abs(bestDelta))) break;
      tryRows(d);
    }
    return {bestD, bestDelta};
  }

  /// Whether face x.face grown by the first d rows of its strip is a valid rectangle, checked on the strip alone (the
  /// face itself was valid): the strip is a grid, the vertices that become interior are regular, no interior side is
  /// a feature (frontRows never crossed one between rows), the face touches itself only along the grid, and its
  /// corners are distinct; `grown` gets the grown rectangle. The rows need not be relabelled: the checks that do not
  /// depend on labels are made once per strip row (as trials reach it, kept in x), and a quad counts as the grown
  /// face's if it is f's or in one of the rows taken (its row in the strip, stripRow_).
  bool grownFaceValid(const Extension& x, int d, Rect& grown) {
    TMESH_CHECK(x.stamp == stripValue_, "T-mesh optimization: the strip's row marks were overwritten");
    const int f = x.face, j = x.side;
    const LayoutFace& F = L_.faces()[f];
    const int dir = kOutDir[j], along = (j == 0 || j == 2) ? 0 : 1;
    if (x.sideRow.empty()) x.sideRow = sideFrames(f, j);
    const std::vector<std::array<int, 2>>& side = x.sideRow;
    const int n = int(side.size());
    auto cell = [&](int k, int i) -> const std::array<int, 2>& { return k < 0 ? side[i] : x.strip[k][i]; };
    // Row k's label-free checks (k = -1: f's own side row).
    while (int(x.rowOk.size()) < d + 1) {
      const int k = int(x.rowOk.size()) - 1;
      bool ok = true, regular = true;
      for (int i = 0; i + 1 < n; ++i) {
        if (k >= 0 && ok) {
          std::array<int, 2> next = cell(k, i);
          if ((qm_.sideIsFeature.size() && qm_.sideIsFeature(next[0], mod4(next[1] + along)) != 0) ||
              !L_.step(next, along) || next != cell(k, i + 1))
            ok = false;
        }
        if (regular && !L_.vertexRegular(L_.frameCorner(cell(k, i), dir, along))) regular = false;
      }
      x.rowOk.push_back(ok);
      x.farRegular.push_back(regular);
    }
    for (int k = -1; k < d; ++k) {
      if (!x.rowOk[size_t(k + 1)]) return false;
      if (k < d - 1 && !x.farRegular[size_t(k + 1)]) return false;
    }
    // Self-contact across the new boundary, with the labels the grown face would have.
    const auto& label = L_.label();
    auto beyondIsF = [&](const std::array<int, 2>& fr, int g) {
      const int q = qm_.adjacentQuad(fr[0], mod4(fr[1] + g));
      if (q < 0) return false;
      return label[q] == f || (stripStamp_[q] == x.stamp && stripRow_[q] < d);
    };
    for (int i = 0; i < n; ++i)
      if (beyondIsF(x.strip[d - 1][i], dir)) return false;
    for (int k = 0; k < d; ++k)
      if (beyondIsF(x.strip[k][0], mod4(along + 2)) || beyondIsF(x.strip[k][n - 1], along)) return false;
    const bool grows = j == 1 || j == 2; // growing towards +x / +y keeps the origin
    grown = {grows ? F.origin : x.strip[d - 1][0], F.length + (along == 1 ? d : 0), F.width + (along == 0 ? d : 0)};
    LayoutFace G = F;
    G.origin = grown.origin, G.length = grown.length, G.width = grown.width;
    return cornersDistinct(G);
  }

  // ---- relocation ----
  /// The regularly attached set through the middle of side j of f, oriented so that moving it forward grows f
  /// (grow) or shrinks it.
  EdgeSet sideSet(int f, int j, bool grow) {
    const auto frames = sideFrames(f, j);
    if (frames.empty()) return {};
    const auto& m = frames[frames.size() / 2];
    FineEdge e{m[0], mod4(m[1] + kOutDir[j])};
    if (!grow) {
      e = L_.across(e);
      if (e.quad < 0) return {};
    }
    return L_.attachedSet(e, true);
  }

  /// Key of an oriented edge set (the same set found from any of its faces gets the same key).
  uint64_t setKey(const EdgeSet& set) const {
    uint64_t best = UINT64_MAX;
    for (const FineEdge& e : set.edges) {
      const int a = 4 * e.quad + e.side;
      const int n = qm_.adjacentQuad(e.quad, e.side);
      const int b = n < 0 ? a : 4 * n + qm_.adjacentSide(e.quad, e.side);
      const uint64_t key = 2 * uint64_t(std::min(a, b)) + (a <= b ? 0 : 1);
      best = std::min(best, key);
    }
    return best;
  }

  /// Moves the set of side j of f by |steps| (f grows for steps > 0). If best is given, every distance up to |steps|
  /// is tried and the best (signed) distance with its energy change goes to *best; returns the change at the last
  /// distance reached (+inf if a step is invalid and best is not given).
  double relocate(int f, int j, int steps, std::pair<int, double>* best, EdgeSet* prepared = nullptr) {
    if (steps == 0) return kInf;
    EdgeSet set = prepared ? *prepared : sideSet(f, j, steps > 0);
    if (set.edges.empty()) return kInf;
    const int n = std::abs(steps);
    double delta = kInf;
    std::vector<int> faces;
    for (int k = 1; k <= n; ++k) {
      faces.clear();
      for (const FineEdge& e : set.edges) {
        faces.push_back(L_.label()[e.quad]);
        const FineEdge a = L_.across(e);
        if (a.quad >= 0 && L_.label()[a.quad] >= 0) faces.push_back(L_.label()[a.quad]);
      }
      std::sort(faces.begin(), faces.end());
      faces.erase(std::unique(faces.begin(), faces.end()), faces.end());
      dirty_.insert(dirty_.end(), faces.begin(), faces.end());
      if (!L_.moveEdgeSet(set, 1)) return best ? delta : kInf; // moveEdgeSet validated the faces it changed
      delta = updateTrial(faces, false);
      if (!std::isfinite(delta)) return kInf;
      if (best && delta < best->second) *best = {steps > 0 ? k : -k, delta};
      // Search: stop once the energy has not improved for relocationPatience steps (it changes smoothly with the
      // distance; most sets have no better position at all, and every step validates all the faces along the set).
      if (best && k - std::abs(best->first) >= opt_.relocationPatience) break;
    }
    return delta;
  }

  // ---- queue ----
  void push(int f, OpKind kind, int side, int param, double delta) {
    if (!(delta < -tolerance())) return;
    queue_.push(Op{delta, kind, f, side, param, version_[f]});
  }

  /// Starts a round of generation: edge sets evaluated in it are not evaluated again from another face.
  void newRound() { evaluatedSets_.clear(); }

  /// Finds the best parameter of every operation on face f and queues those that lower the energy.
  void generate(int f) {
    const LayoutFace F = L_.faces()[f];
    if (opt_.refine) {
      for (int axis = 0; axis < 2; ++axis) {
        if ((axis == 0 ? F.length : F.width) < 2) continue;
        const Trial t = begin();
        const double d = opt_.maxError > 0 ? refine(f, axis) : refineBySize(f, axis);
        end(t);
        push(f, OpKind::Refine, axis, 0, d);
      }
    }
    if (opt_.extend) {
      for (int j = 0; j < 4; ++j) {
        Extension x;
        if (!prepareExtension(f, j, opt_.maxMoveSteps, x)) continue;
        const auto [bestD, bestDelta] = bestExtension(x);
        if (bestD > 0) push(f, OpKind::Extend, j, bestD, bestDelta);
      }
    }
    if (opt_.relocate) {
      for (int j = 0; j < 4; ++j) {
        for (int sign : {1, -1}) {
          EdgeSet set = sideSet(f, j, sign > 0);
          if (set.edges.empty() || !evaluatedSets_.insert(setKey(set)).second) continue;
          std::pair<int, double> best{0, 0.0}; // only decreases count
          const Trial t = begin();
          relocate(f, j, sign * opt_.maxMoveSteps, &best, &set);
          end(t);
          if (best.first != 0) push(f, OpKind::Relocate, j, best.first, best.second);
        }
      }
    }
  }

  /// Faces sharing a side with f (committed state).
  std::vector<int> neighbours(int f) {
    std::vector<int> out;
    for (int j = 0; j < 4; ++j) {
      for (const auto& fr : sideFrames(f, j)) {
        const int q = L_.quads().adjacentQuad(fr[0], mod4(fr[1] + kOutDir[j]));
        if (q >= 0 && L_.label()[q] >= 0 && L_.label()[q] != f) out.push_back(L_.label()[q]);
      }
    }
    std::sort(out.begin(), out.end());
    out.erase(std::unique(out.begin(), out.end()), out.end());
    return out;
  }

  void commit() {
    std::vector<int> changed = trialFaces_;
    const int nf = int(L_.faces().size());
    energy_.resize(nf, 0);
    version_.resize(nf, 0);
    std::vector<int> regen;
    for (int f : changed) {
      ++version_[f];
      if (L_.faces()[f].size == 0) {
        if (L_.faces()[f].alive) L_.killFace(f);
        energy_[f] = 0;
        continue;
      }
      energy_[f] = trialEnergy_[f]; // verifyTrial validated it in full
      saveRect(f);
      regen.push_back(f);
    }
    dirty_.clear();
    trialFaces_.clear();
    ++trialValue_;
    std::vector<int> around;
    for (int f : regen)
      for (int g : neighbours(f)) around.push_back(g);
    std::sort(around.begin(), around.end());
    around.erase(std::unique(around.begin(), around.end()), around.end());
    for (int g : around)
      if (std::find(regen.begin(), regen.end(), g) == regen.end()) {
        ++version_[g];
        regen.push_back(g);
      }
    newRound();
    for (int f : regen) generate(f);
  }

  const QuadMesh& qm_;
  PatchLayout& L_;
  const OptimizationOptions& opt_;
  const ProgressCallback& progress_;
  const double diagonal_;
  std::vector<double> energy_; ///< committed energy of every face (0 for removed faces)
  std::vector<int> version_;
  std::priority_queue<Op, std::vector<Op>, OpOrder> queue_;
  std::vector<int> trialFaces_, trialStamp_;
  std::vector<double> trialEnergy_;
  int trialValue_ = 1;
  std::unordered_set<uint64_t> evaluatedSets_;
  std::vector<Rect> rects_; ///< committed rectangle of every face
  std::vector<int> dirty_;  ///< faces whose recorded rectangle the current trial may have changed
  std::vector<Grid> grids_; ///< per face: its committed grid (gridOf)
  uint64_t gridBuilds_ = 0;
  std::vector<int> posX_, posY_, posC_, stripStamp_, stripRow_;
  std::vector<uint64_t> posBuild_;
  int stripValue_ = 0;
};

} // namespace

double patchGeometricError(const QuadMesh& quads, const TMesh& tmesh, int patch, double diagonal) {
  TMESH_REQUIRE(patch >= 0 && patch < int(tmesh.patches.size()), "patch " << patch << " out of range");
  TMESH_REQUIRE(diagonal > 0, "diagonal must be > 0");
  const TMeshPatch& P = tmesh.patches[patch];
  TMESH_REQUIRE(int(P.quads.size()) == P.length * P.width, "patch " << patch << " has no quad grid");
  return sampledError(
      quads, P.length, P.width,
      [&](int, int, int x, int y) {
        const int q = P.quads[size_t(y) * P.length + x];
        return std::pair<int, int>{q, tmesh.quadPatch[q].rotation};
      },
      diagonal);
}

OptimizationResult optimizeTMesh(const QuadMesh& quads, const TMesh& initial, const OptimizationOptions& options,
                                 const ProgressCallback& progress) {
  TMESH_REQUIRE(std::isfinite(options.maxAspect) && std::isfinite(options.maxError),
                "T-mesh optimization: maxAspect and maxError must be finite");
  TMESH_REQUIRE(options.maxAspect <= 0 || options.maxAspect >= 1,
                "T-mesh optimization: maxAspect must be >= 1 or <= 0 (off), got " << options.maxAspect);
  TMESH_REQUIRE(std::isfinite(options.penaltyWeight) && options.penaltyWeight >= 0,
                "T-mesh optimization: penaltyWeight must be >= 0, got " << options.penaltyWeight);
  TMESH_REQUIRE(options.maxMoveSteps >= 1, "T-mesh optimization: maxMoveSteps must be >= 1");
  TMESH_REQUIRE(options.relocationPatience >= 1, "T-mesh optimization: relocationPatience must be >= 1");
  TMESH_REQUIRE(options.maxOperations >= 0, "T-mesh optimization: maxOperations must be >= 0");
  TMESH_REQUIRE(int(initial.quadPatch.size()) == quads.Q.rows(),
                "T-mesh optimization: the T-mesh has " << initial.quadPatch.size() << " quads, the quad mesh "
                                                       << quads.Q.rows());
  const auto t0 = std::chrono::steady_clock::now();
  reportProgress(progress, "optimize", 0.0);
  PatchLayout layout(quads);
  for (const TMeshPatch& P : initial.patches) layout.addFace(LayoutFace{}, P.quads);
  std::string why;
  TMESH_REQUIRE(layout.validateAll(&why), "T-mesh optimization: the input T-mesh is not a valid layout: " << why);

  Optimizer opt(quads, layout, options, progress);
  opt.run();
  OptimizationResult result;
  result.tmesh = tmeshFromLayout(layout);
  OptimizationStats& s = opt.stats;
  s.patchesBefore = int(initial.patches.size());
  s.patchesAfter = int(result.tmesh.patches.size());
  s.tJointsBefore = initial.stats.tJoints;
  s.tJointsAfter = result.tmesh.stats.tJoints;
  // Keep the construction numbers of the initial T-mesh; the counts are the optimized mesh's.
  TMeshStats ts = initial.stats;
  ts.patches = result.tmesh.stats.patches;
  ts.vertices = result.tmesh.stats.vertices;
  ts.tJoints = result.tmesh.stats.tJoints;
  ts.extraordinary = result.tmesh.stats.extraordinary;
  ts.edges = result.tmesh.stats.edges;
  result.tmesh.stats = ts;
  result.tmesh.warnings = initial.warnings;
  for (const TMeshPatch& P : result.tmesh.patches) s.maxAspect = std::max(s.maxAspect, P.aspect);
  if (options.maxError > 0) {
    const double diagonal = errorUnit(quads);
    double weighted = 0, area = 0;
    for (int p = 0; p < int(result.tmesh.patches.size()); ++p) {
      const double e = patchGeometricError(quads, result.tmesh, p, diagonal);
      result.patchError.push_back(e);
      s.maxError = std::max(s.maxError, e);
      const double a = double(result.tmesh.patches[p].quads.size());
      weighted += a * e;
      area += a;
    }
    s.meanError = area > 0 ? weighted / area : 0;
  }
  if (options.validate) {
    const std::string bad = validateTMesh(quads, result.tmesh);
    TMESH_CHECK(bad.empty(), "T-mesh optimization produced an invalid T-mesh: " << bad);
  }
  s.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  result.stats = s;
  reportProgress(progress, "optimize", 1.0);
  return result;
}

} // namespace tmesh
