#pragma once
// One solve attempt of the parametrization (Myles et al. 2010, Section 4; the outline is in solve_attempt.cpp): the
// state the named steps of computeParametrizationOnce share, and the attempt itself for the attempt chain.
#include "parametrization/cut_graph.h"
#include "parametrization/rounding.h"
#include "parametrization/seamless_system.h"
#include "parametrization/weighted_solver.h"

#include <climits>

namespace tmesh::param {

/// Throws InvalidInput when the field or the features do not have one entry per face / edge of the mesh, or the mesh
/// has no triangles.
void checkInputSizes(const Mesh& mesh, const Features& features, const CrossField& field);

/// One solve with a given cone placement (`onto` and `moves` as in buildCutGraph), the release passes included;
/// `extra`, `initialRelease`, `givenOrder` and `givenOrderFactorEntries` are solveWithConstraints' repetition of an
/// earlier solve. The result's `attempts` holds this one solve (unnamed).
Parametrization computeParametrizationOnce(const Mesh& mesh, const Features& features, const CrossField& field,
                                           const ParametrizationOptions& options, const ProgressCallback& progress,
                                           double onto, const std::vector<std::array<int, 2>>& moves,
                                           const std::vector<ParamConstraint>& extra = {},
                                           const std::vector<char>& initialRelease = {},
                                           const std::vector<int>& givenOrder = {},
                                           double givenOrderFactorEntries = 0);

/// What one pass of an attempt builds and solves: made anew at every pass (SolveAttempt::beginPass).
struct AttemptPass {
  explicit AttemptPass(const std::vector<int>& priority) : elim(priority) {}

  Eliminator elim;                      // this pass's constraints, eliminated
  std::vector<IsoConstraint> iso;       // feature and boundary edges on iso-lines
  std::vector<int> freeIndex, freeVar;  // variable -> free variable or -1, free variable -> variable
  int nFree = 0;
  Problem P;
  std::vector<char> roundable;          // per free variable
  int gaugeU = -1, gaugeV = -1;         // free variables of the gauge vertex
  std::vector<double> weight;           // #F stiffening weights
  Eigen::VectorXd value;                // per free variable: the fixed values, then the solution
  std::vector<char> fixed;              // per free variable
  std::vector<int> continuousOrder;     // the continuous system's order (postordered), reused for the rounded one
  Assembly a;                           // the rounded system
  Eigen::VectorXd x;                    // its unknowns
  int flipped = 0, degenerate = 0;      // bad triangles of x
  std::vector<int> defects;             // fold vertices of the output (angleDefectVertices)
  std::vector<int> offGrid;             // of the output: offGridBranchVertices
};

/// The inputs of one attempt, what all its passes share (cut graph, wedges, variables) and the release passes' state;
/// every step of computeParametrizationOnce is a member. The current pass is the AttemptPass base.
struct SolveAttempt : AttemptPass {
  SolveAttempt(const Mesh& mesh, const Features& features, const CrossField& field,
               const ParametrizationOptions& options, const ProgressCallback& progress, double onto,
               const std::vector<std::array<int, 2>>& moves, const std::vector<ParamConstraint>& extra,
               const std::vector<char>& initialRelease, const std::vector<int>& givenOrder,
               double givenOrderFactorEntries);

  const Clock::time_point t0;
  const double repairEvaluations0; // repairFaceEvaluationsOnThisThread() at the start
  const Mesh& mesh;
  const Features& features;
  const CrossField& field;
  const ParametrizationOptions& options;
  const ProgressCallback& progress;
  const double onto;
  const std::vector<std::array<int, 2>>& moves;
  const std::vector<ParamConstraint>& extra;
  const std::vector<char>& initialRelease;
  const std::vector<int>& givenOrder;
  const double givenOrderFactorEntries;
  const int nv, nf, ne;
  const double minDet; // options.minAreaRatio

  Parametrization out;
  CutGraph cg;
  std::vector<int> cornerWedge, wedgeVertex; // corner -> wedge, wedge -> vertex
  int nw = 0;
  std::vector<int> cutIndex, cutEdgeList;    // edge -> index among the cut edges or -1, and back
  int nVar = 0;                              // 2 per wedge, then 2 per cut edge (translation)
  std::vector<int> priority;                 // per variable (pivot order of the elimination)
  std::vector<char> isInteger;               // per variable
  std::vector<char> dropIso;                 // #E: feature edges released from their iso-lines
  std::vector<char> snapped;                 // #V: vertices made integer by snapBranchVertices (as cones are)
  std::vector<double> snapTarget;            // per variable: the integer a snapped vertex is rounded to (else NaN)
  int snapPasses = 0;
  // Release passes (maxReleasePasses): the best result so far, and its number of bad triangles.
  Parametrization bestOut;
  std::pair<int, int> bestOutBad{INT_MAX, INT_MAX}; // (flipped + degenerate + folds, off-grid + released boundary)
  int releasePass = 0, released = 0;
  int continuousBad = 0, roundedBad = -1; // of the first pass / first rounded solve, for the attempt log

  int wedgeOf(int f, int vi) const { return cornerWedge[3 * f + cornerIndex(mesh, f, vi)]; }
  int wedgeVar(int w, int c) const { return 2 * w + c; }
  int transVar(int e, int c) const { return 2 * nw + 2 * cutIndex[e] + c; }

  // Set-up, once per attempt (attempt_setup.cpp).
  void validateInput();
  void buildCut();
  void buildWedges();
  void buildVariables();
  void initReleasedEdges();
  // The constraints and the reduced problem of a pass (attempt_setup.cpp).
  void beginPass();
  void addTransitions();
  void addIsoConstraints();
  void addExtraConstraints();
  void buildProblem();
  Vec2 nullComponent(int i) const;
  void chooseGauge();
  // Solves of a pass (attempt_solve.cpp).
  void appendVertexOrder(std::vector<int>& freeOrder) const;
  void solveContinuous(int pass);
  bool releaseFoldedFeatures(int pass);
  void roundAndFixGauge();
  void solveRounded();
  RowMatrixXd countBad(const Eigen::VectorXd& xs, int& flipped, int& degenerate) const;
  void repair(const WeightedSolver& solver, Eigen::VectorXd& xr, int& flips, int& degen);
  bool stiffen(WeightedSolver& solver);
  void unfoldFoldCones(const WeightedSolver& solver);
  // Output, release passes and the attempt log (attempt_output.cpp).
  void writeOutput();
  void keepIfBest();
  bool snapBranchVertices();
  bool releaseNearBad();
  Parametrization finish(int pass);
};

} // namespace tmesh::param
