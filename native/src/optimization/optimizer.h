#pragma once
// T-mesh optimization (Myles et al. 2010, Section 5.3): refinement, extension and relocation on the fine-quad
// layout, chosen greedily from a priority queue of energy decreases. Internal header of the Optimizer: one class,
// its member functions defined by job in the files of this folder (each section below names its file).
#include "tmesh/optimization.h"

#include "detail/quarter_turns.h"

#include <algorithm>
#include <array>
#include <cmath>
#include <cstdint>
#include <limits>
#include <queue>
#include <unordered_set>
#include <utility>
#include <vector>

namespace tmesh::opt {

using detail::mod4;

inline constexpr double kInf = std::numeric_limits<double>::infinity();
/// Grid direction leaving side j of a rectangle: side 0 (t = 0) -> -y, 1 (s = L) -> +x, 2 (t = W) -> +y, 3 -> -x.
inline constexpr int kOutDir[4] = {3, 0, 1, 2};

/// The unit of the geometric error: the quads' bounding diagonal (1 for a degenerate mesh).
double errorUnit(const QuadMesh& qm);
/// Mean edge length of the fine quads (the model length of one parametric unit); 0 without quads.
double meanQuadEdge(const QuadMesh& qm);
/// Surface area of the fine quads (each split into two triangles).
double quadArea(const QuadMesh& qm);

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
    const double area = quadArea(qm);
    if (opt_.maxPatchArea > 0 && area > 0) maxQuads_ = opt_.maxPatchArea * double(qm.Q.rows()) / area;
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

  void run(); // queue.cpp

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

  // ---- trials: a change of the layout with its energy, rolled back or committed (trial.cpp) ----
  Trial begin();
  void end(const Trial& t);
  struct Rect {
    std::array<int, 2> origin{{-1, -1}};
    int length = 0, width = 0;
  };
  struct Grid {
    Rect rect;
    uint64_t build = 0; ///< 0: none yet
    std::vector<std::array<int, 2>> cells;
  };
  void saveRect(int f);
  void setTrialEnergy(int f, double e);
  /// Re-evaluates the given faces of the trial; returns the trial's energy change (+inf if one is invalid).
  double updateTrial(const std::vector<int>& faces, bool validate);
  /// Full validation of every face the trial changed (the trial itself trusts sub-rectangles and the moves' own
  /// checks): true if each is valid with the energy the trial found, which commit() then keeps.
  bool verifyTrial();

  // ---- walks over a face's recorded rectangle (walks.cpp) ----
  /// Frames of the 8 x 8 error samples of a Rect face from its recorded origin (walks rows, not the whole grid).
  void sampleCells(const LayoutFace& F, std::array<std::array<int, 2>, 64>& cells) const;
  /// Frame of cell (x, y) of a committed (valid) Rect face, walked from its origin.
  std::array<int, 2> cellFrame(const LayoutFace& F, int x, int y) const;
  /// Frames of the cells along side j of a committed face, in order along the side.
  std::vector<std::array<int, 2>> sideFrames(int f, int j) const;

  // ---- energy (energy.cpp) ----
  /// The energy terms of an L x W rectangle that depend on its size alone: (1/L + 1/W) times the aspect penalty.
  double sizeEnergy(int Lx, int Wy) const;
  /// Energy of a face (0 if it has no quads). validate: walk and check it (+inf if it is not a valid rectangle with
  /// four distinct corners); otherwise its recorded rectangle is trusted. The geometric error goes to *error.
  double faceEnergy(int f, bool validate, double* error = nullptr);

  // ---- refinement (refine.cpp) ----
  double refine(int f, int axis);
  /// refine()'s energy change without the geometric error, from the halves' sizes (in updateTrial's order), without
  /// walking the face and relabelling a half (O(area) per trial). It leaves what refine's rolled-back trial leaves:
  /// the face's anchor at its rectangle's origin quad, and end() puts back its committed rectangle.
  double refineBySize(int f, int axis);

  // ---- extension (extend.cpp) ----
  /// Rows of quads in front of side j of face f, up to `rows` (fewer where the first layer of faces in front ends,
  /// a feature or the boundary is reached, or a quad repeats). strip[k][i]: row k + 1, column i.
  std::vector<std::vector<std::array<int, 2>>> frontRows(int f, int j, int rows);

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
  const Grid& gridOf(int g);
  /// Face g (committed) as a Front, in the frame of its anchor quad, which is recorded as its rectangle: what
  /// validating it records (the anchor may have moved since the commit), without walking and checking its area.
  bool frontOf(int g, Front& fr);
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
  bool prepareExtension(int f, int j, int maxRows, Extension& x);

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
  static std::array<std::array<int, 4>, 4> piecesOf(const Front& fr, const Box& b);

  /// Grows face x.face across its side by d rows of the prepared strip. Each face g in front loses its part of the
  /// strip; what is left of g is cut into rectangles along the strip's sides (bands across the direction of growth
  /// keep g's full width). build = false (without the geometric error only): the grown face is checked without
  /// relabelling the rows, and the pieces of the faces in front are not made (their area per trial); their energies
  /// follow from their sizes (sub-rectangles of valid rectangles, as when they are made), summed in the order
  /// updateTrial would sum them, so the change is the same number. The caller must then only end() the trial.
  double extend(const Extension& x, int d, bool build = true);

  /// The rows d of x with the lowest energy change and that change (d = 0: none is valid). Without the geometric
  /// error the change of every d follows from rectangle sizes alone (the grown face, and the pieces of every face in
  /// front, as extend() cuts them), so the d are tried in the order of that prediction, each as a real trial, until
  /// the next prediction is above the best valid change found: the same choice as trying every d (the smallest d
  /// among equal changes), at the cost of a few trials instead of one per row (each relabels d rows and rebuilds the
  /// faces in front, so trying every d grew like the strip's area times its length). With the geometric error every
  /// d is tried.
  std::pair<int, double> bestExtension(const Extension& x);

  /// Whether face x.face grown by the first d rows of its strip is a valid rectangle, checked on the strip alone (the
  /// face itself was valid): the strip is a grid, the vertices that become interior are regular, no interior side is
  /// a feature (frontRows never crossed one between rows), the face touches itself only along the grid, and its
  /// corners are distinct; `grown` gets the grown rectangle. The rows need not be relabelled: the checks that do not
  /// depend on labels are made once per strip row (as trials reach it, kept in x), and a quad counts as the grown
  /// face's if it is f's or in one of the rows taken (its row in the strip, stripRow_).
  bool grownFaceValid(const Extension& x, int d, Rect& grown);

  // ---- relocation (relocate.cpp) ----
  /// The regularly attached set through the middle of side j of f, oriented so that moving it forward grows f
  /// (grow) or shrinks it.
  EdgeSet sideSet(int f, int j, bool grow);

  /// Key of an oriented edge set (the same set found from any of its faces gets the same key).
  uint64_t setKey(const EdgeSet& set) const;

  /// Moves the set of side j of f by |steps| (f grows for steps > 0). If best is given, every distance up to |steps|
  /// is tried and the best (signed) distance with its energy change goes to *best; returns the change at the last
  /// distance reached (+inf if a step is invalid and best is not given).
  double relocate(int f, int j, int steps, std::pair<int, double>* best, EdgeSet* prepared = nullptr);

  // ---- queue (queue.cpp) ----
  /// Applies op (with its parameter) to the layout; returns the energy change, +inf if invalid. The caller rolls back
  /// or commits.
  double evaluate(const Op& op);

  void push(int f, OpKind kind, int side, int param, double delta);

  /// Starts a round of generation: edge sets evaluated in it are not evaluated again from another face.
  void newRound() { evaluatedSets_.clear(); }

  /// Finds the best parameter of every operation on face f and queues those that lower the energy.
  void generate(int f);

  /// Faces sharing a side with f (committed state).
  std::vector<int> neighbours(int f);

  void commit();

  const QuadMesh& qm_;
  PatchLayout& L_;
  const OptimizationOptions& opt_;
  const ProgressCallback& progress_;
  const double diagonal_;
  double maxQuads_ = 0; ///< maxPatchArea in fine quads (0: no area bound)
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

} // namespace tmesh::opt
