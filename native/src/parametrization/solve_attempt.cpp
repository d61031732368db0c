// One solve attempt of the parametrization, as the list of its named steps (members of SolveAttempt, in
// attempt_setup.cpp, attempt_solve.cpp and attempt_output.cpp). The attempt chain that runs attempts with different
// cone placements is in attempt_chain.cpp.
//

// Cut graph, combing and seamless parametrization (Myles et al. 2010, Section 4).
//
// Outline:
//  1. Matchings of the facet field across every interior edge, index of every interior vertex.
//  2. Dual spanning tree (BFS), combing along it, primal cut = interior edges the tree does not cross, pruned of
//     dangling branches that end at regular interior vertices.
//  3. Unknowns: one (u, v) per wedge (vertex of the cut-open disk) and one translation per cut edge. Linear
//     constraints (transitions across cut edges, feature / boundary edges on iso-lines) are eliminated by sparse
//     Gaussian elimination with unit pivots, so integer free values give integer dependent values, and the reduced
//     quadratic problem stays SPD. Consecutive cut edges of one cut segment end up sharing one translation.
//  4. Continuous solve, rounding of all integer variables at once, re-solve, stiffening, local untangling, and a new
//     layout of the disks around cones that fold into a branch point (unfoldCone).
#include "parametrization/solve_attempt.h"

namespace tmesh::param {

Parametrization computeParametrizationOnce(const Mesh& mesh, const Features& features, const CrossField& field,
                                           const ParametrizationOptions& options, const ProgressCallback& progress,
                                           double onto, const std::vector<std::array<int, 2>>& moves,
                                           const std::vector<ParamConstraint>& extra,
                                           const std::vector<char>& initialRelease, const std::vector<int>& givenOrder,
                                           double givenOrderFactorEntries) {
  SolveAttempt s(mesh, features, field, options, progress, onto, moves, extra, initialRelease, givenOrder,
                 givenOrderFactorEntries);
  s.validateInput();
  s.buildCut();       // 1-2. cut graph and combing
  s.buildWedges();    // 3. wedges of the cut-open disk
  s.buildVariables(); // (u, v) per wedge, a translation per cut edge
  s.initReleasedEdges();
  for (int pass = 0;; ++pass) {
    s.beginPass();
    s.addTransitions();
    s.addIsoConstraints();
    s.addExtraConstraints();
    s.buildProblem();
    s.chooseGauge();
    s.solveContinuous(pass); // 4a
    if (s.releaseFoldedFeatures(pass)) continue;
    s.roundAndFixGauge();    // 4b
    s.solveRounded();        // 4c stiffening, the repair, 4d unfolding
    s.writeOutput();         // 5
    s.keepIfBest();
    if (s.snapBranchVertices()) continue;
    if (s.releaseNearBad()) continue;
    return s.finish(pass);
  }
}

} // namespace tmesh::param
