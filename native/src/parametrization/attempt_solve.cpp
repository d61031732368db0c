// The solves of one pass (Myles et al. 2010, Section 4, step 4 of the outline in solve_attempt.cpp): the continuous
// solve, the modest rounding with the gauge the integers leave, the rounded solve with stiffening, the local repair
// (untangle) and the new layout of the disks around fold cones (unfoldCone).
#include "parametrization/solve_attempt.h"

#include "parametrization/unfold_cone.h"
#include "parametrization/untangle.h"

#include <Eigen/Eigenvalues>

#include <algorithm>
#include <cmath>
#include <numeric>

namespace tmesh::param {

void SolveAttempt::appendVertexOrder(std::vector<int>& freeOrder) const {
  const auto& om = mesh.om;
  // The mesh's vertex order (Mesh::eliminationOrder): at each vertex, u and v of its wedges and the translations
  // of the cut edges leaving it; WeightedSolver moves the dense columns last. Saves a METIS run on the system.
  // Not with feature iso-lines: they merge the u (or v) of whole curves, which METIS orders the u and v graphs
  // around separately (fandisk subdivided twice: the vertex order's factor was 30 % larger, u and v paired 21 %).
  auto byVertex = [&](const std::vector<int>& items, auto vertexOf, std::vector<int>& start) {
    start.assign(nv + 1, 0);
    for (int i : items) ++start[vertexOf(i) + 1];
    for (int v = 0; v < nv; ++v) start[v + 1] += start[v];
    std::vector<int> fill(start.begin(), start.end() - 1), sorted(items.size());
    for (int i : items) sorted[fill[vertexOf(i)]++] = i;
    return sorted;
  };
  std::vector<int> wedges(nw), wedgeStart, cutStart;
  std::iota(wedges.begin(), wedges.end(), 0);
  const std::vector<int> wedgesOf = byVertex(wedges, [&](int w) { return wedgeVertex[w]; }, wedgeStart);
  const std::vector<int> cutsOf = byVertex(
      cutEdgeList, [&](int e) { return om.from_vertex_handle(om.halfedge_handle(om.edge_handle(e), 0)).idx(); },
      cutStart);
  freeOrder.reserve(nFree);
  auto place = [&](int j) {
    if (freeIndex[j] >= 0) freeOrder.push_back(freeIndex[j]);
  };
  for (int v : mesh.eliminationOrder) {
    for (int k = wedgeStart[v]; k < wedgeStart[v + 1]; ++k)
      place(wedgeVar(wedgesOf[k], 0)), place(wedgeVar(wedgesOf[k], 1));
    for (int k = cutStart[v]; k < cutStart[v + 1]; ++k)
      place(transVar(cutsOf[k], 0)), place(transVar(cutsOf[k], 1));
  }
}

void SolveAttempt::solveContinuous(int pass) {
  // 4a. Continuous solve (gauge vertex at the origin).
  weight.assign(nf, 1.0);
  value = Eigen::VectorXd::Zero(nFree);
  fixed.assign(nFree, 0);
  fixed[gaugeU] = fixed[gaugeV] = 1;
  auto ts = Clock::now();
  Assembly a = assemble(P, fixed, value);
  std::vector<int> freeOrder; // the given order of the variables, in this problem's free variables
  for (int j : givenOrder)
    if (j < nVar && freeIndex[j] >= 0) freeOrder.push_back(freeIndex[j]);
  if (givenOrder.empty() && iso.empty() && mesh.eliminationOrder.size() == size_t(nv) &&
      nFree >= detail::kSupernodalFromUnknowns) {
    appendVertexOrder(freeOrder);
  }
  // Given an order (the alignment's solve, from the first one): kept while its factor is at most kGivenOrderSlack
  // times the size that order had on the first system.
  constexpr double kGivenOrderSlack = 1.25;
  WeightedSolver solver(P, a, freeOrder, kGivenOrderSlack * givenOrderFactorEntries, givenOrder.empty());
  Eigen::VectorXd x = solver.solve(weight);
  continuousOrder = solver.freeOrder();
  out.eliminationFactorEntries = solver.factorEntries();
  out.eliminationOrder.clear();
  for (int i : continuousOrder) out.eliminationOrder.push_back(freeVar[i]);
  value = freeValues(a, x, value);
  out.continuousEnergy = energyOf(P, a, x);
  out.iterationSeconds.push_back(secondsSince(ts));
  if (pass == 0) {
    int fl = 0, dg = 0;
    countBadTriangles(P, a, x, options.minAreaRatio, fl, dg);
    continuousBad = fl + dg;
  }
  reportProgress(progress, kStage, 0.4);
}

bool SolveAttempt::releaseFoldedFeatures(int pass) {
  if (pass == 0 && !iso.empty() && options.releaseFoldedFeatures) {
    out.foldedFeatureEdges = releaseFoldedFeatureEdges(mesh, iso, dropIso, [&](int w) {
      Vec2 r;
      for (int c = 0; c < 2; ++c) {
        r[c] = 0;
        for (auto [k, coef] : elim.expression(wedgeVar(w, c))) r[c] += coef * value[freeIndex[k]];
      }
      return r;
    }, cornerWedge);
    if (out.foldedFeatureEdges > 0) return true;
  }
  return false;
}

void SolveAttempt::roundAndFixGauge() {
  // 4b. Modest rounding, all at once; the gauge keeps only the translations the integers leave free.
  std::fill(fixed.begin(), fixed.end(), 0);
  // The integers chosen for snapped vertices (snapBranchVertices), on the free variables that set them; none before
  // the first snap pass.
  std::vector<double> preferred;
  if (snapPasses > 0) preferred.assign(nFree, std::nan(""));
  for (int j = 0; j < nVar && snapPasses > 0; ++j)
    if (!std::isnan(snapTarget[j])) {
      const SparseVec e = elim.expression(j);
      if (e.size() == 1) preferred[freeIndex[e[0].first]] = snapTarget[j] / e[0].second;
    }
  out.roundingConflicts = roundWithoutCollapse(P, roundable, value, fixed, preferred);
  Eigen::Matrix2d gram = Eigen::Matrix2d::Zero();
  for (int i = 0; i < nFree; ++i)
    if (roundable[i]) {
      Vec2 n = nullComponent(i);
      gram += n * n.transpose();
    }
  {
    Eigen::SelfAdjointEigenSolver<Eigen::Matrix2d> es(gram);
    Eigen::Vector2d lam = es.eigenvalues();
    double tr = std::max(lam[1], 0.0);
    if (tr < 1e-9) {
      fixed[gaugeU] = fixed[gaugeV] = 1;
    } else if (lam[0] < 1e-9 * tr) {
      Vec2 alpha = es.eigenvectors().col(0);
      fixed[std::abs(alpha[0]) >= std::abs(alpha[1]) ? gaugeU : gaugeV] = 1;
    }
  }
}

void SolveAttempt::solveRounded() {
  a = assemble(P, fixed, value);
  WeightedSolver solver(P, a, continuousOrder);
  const bool repaired = stiffen(solver);
  if (!repaired) {
    out.flipsBeforeRepair = flipped;
    out.degenerateBeforeRepair = degenerate;
    if ((flipped > 0 || degenerate > 0) && options.localRepair) repair(solver, x, flipped, degenerate);
  }
  unfoldFoldCones(solver);
  out.finalEnergy = energyOf(P, a, x);
  value = freeValues(a, x, value);
}

RowMatrixXd SolveAttempt::countBad(const Eigen::VectorXd& xs, int& flipped, int& degenerate) const {
  return countBadTriangles(P, a, xs, minDet, flipped, degenerate);
}

// The local repair (step 1 of the list in docs/parametrization.md) of x: rings grow when the flips cannot be
// resolved inside them; an unfinished repair can make things worse, then the better map is kept.
void SolveAttempt::repair(const WeightedSolver& solver, Eigen::VectorXd& xr, int& flips, int& degen) {
  const int repairCap = int(std::max(1.0, double(nf) / kRepairWorkTriangles) * options.maxRepairIterations); // per 50k
  auto tr = Clock::now();
  const Eigen::VectorXd beforeRepair = xr;
  const int badBefore = flips + degen;
  int iterations = 0;
  for (int attempt = 0, rings = options.repairRings; attempt < 3 && flips + degen > 0; ++attempt, rings *= 2) {
    const int budget = repairCap - iterations;
    if (budget <= 0) break;
    iterations += untangle(mesh, P, a, solver.rowMajorB(), xr, minDet, rings, budget, progress);
    countBad(xr, flips, degen);
  }
  if (flips + degen > badBefore) {
    xr = beforeRepair;
    countBad(xr, flips, degen);
  }
  out.repairIterations += iterations;
  out.repairSeconds += secondsSince(tr);
}

bool SolveAttempt::stiffen(WeightedSolver& solver) {
  int bestBad = INT_MAX, sinceBest = 0, progressBad = INT_MAX, sinceProgress = 0;
  bool repaired = false, triedEarly = false;
  Eigen::VectorXd bestX;
  for (int iter = 0;; ++iter) {
    auto ts = Clock::now();
    x = solver.solve(weight);
    out.iterationSeconds.push_back(secondsSince(ts));
    RowMatrixXd J = countBad(x, flipped, degenerate);
    const int bad = flipped + degenerate;
    out.iterationBadTriangles.push_back(bad);
    if (iter == 0 && roundedBad < 0) roundedBad = bad;
    if (bad < bestBad) {
      bestBad = bad;
      bestX = x;
      sinceBest = 0;
    } else {
      ++sinceBest;
    }
    const int gain = progressBad == INT_MAX ? 1 : std::max(1, int(options.stiffeningMinGain * progressBad));
    if (progressBad == INT_MAX || bad <= progressBad - gain) {
      progressBad = bad;
      sinceProgress = 0;
    } else {
      ++sinceProgress;
    }
    // Stop when clean, at the cap, or when stiffening stopped helping (the repair takes over from the best).
    if (bestBad == 0 || iter >= options.maxStiffeningIterations || sinceBest >= options.stiffeningPatience) {
      x = bestX;
      countBad(x, flipped, degenerate);
      break;
    }
    // The counts fell by less than stiffeningMinGain for plateauRepairPatience iterations: try the repair on the best
    // map so far once; if it ends clean, that is the result, otherwise stiffening goes on as without the trial (the
    // same solves and the same repair).
    if (!triedEarly && options.stiffeningMinGain > 0 && options.localRepair &&
        sinceProgress >= options.plateauRepairPatience && bestBad <= options.plateauRepairMaxBad &&
        a.B.cols() >= options.plateauRepairMinUnknowns) {
      triedEarly = true;
      Eigen::VectorXd trial = bestX;
      int tf = 0, td = 0;
      countBad(trial, tf, td);
      const int startFlips = tf, startDegenerate = td;
      repair(solver, trial, tf, td);
      if (tf + td == 0) {
        out.flipsBeforeRepair = startFlips;
        out.degenerateBeforeRepair = startDegenerate;
        x = std::move(trial);
        flipped = degenerate = 0;
        repaired = out.repairedAtPlateau = true;
        break;
      }
    }
    reportProgress(progress, kStage, 0.4 + 0.5 * (iter + 1) / (options.maxStiffeningIterations + 1));
    // 4c. Stiffening: weights grow with the distortion |J - I|.
    ++out.stiffeningIterations;
    for (int f = 0; f < nf; ++f) {
      double d = det2(J.row(f));
      Eigen::RowVector4d dev = J.row(f) - Eigen::RowVector4d(1, 0, 0, 1);
      double distortion = d < minDet ? 5.0 : std::min(5.0, dev.norm());
      weight[f] += options.stiffeningRate * distortion;
    }
  }
  return repaired;
}

void SolveAttempt::unfoldFoldCones(const WeightedSolver& solver) {
  // 4d. Cones folded into a branch point (see angleDefectVertices): lay their disks out again. On an otherwise clean
  // map; or when every triangle still flipped or degenerate has a corner within unfoldRings of a fold cone (a -1/4
  // cone moved onto a straight feature curve folds to a 90-degree angle sum, and the repair leaves a flip next to it:
  // fandisk subdivided twice, 3 such cones), then kept only if the map is clean afterwards.
  // Elsewhere the release passes below change the constraints first.
  out.unfoldedCones = 0;
  if (options.unfoldRings >= 2) {
    const std::vector<int> folds = angleDefectVertices(mesh, cornerUvOf(P, a, x, value), cg.quarter);
    std::vector<char> isFold(nv, 0);
    for (int v : folds) isFold[v] = 1;
    bool flipsAtFolds = flipped + degenerate == 0;
    if (!flipsAtFolds && !folds.empty()) {
      std::vector<char> near(nv, 0);
      std::vector<int> front;
      for (int c : folds)
        if (cg.quarter[c] != 0) near[c] = 1, front.push_back(c);
      growVertexRings(mesh, near, std::move(front), options.unfoldRings);
      const RowMatrixXd J = jacobians(P, a, x);
      flipsAtFolds = true;
      for (int f = 0; f < nf && flipsAtFolds; ++f)
        if (det2(J.row(f)) < minDet) flipsAtFolds = near[mesh.F(f, 0)] || near[mesh.F(f, 1)] || near[mesh.F(f, 2)];
    }
    if (flipsAtFolds && !folds.empty()) {
      const Eigen::VectorXd before = x;
      const int badBeforeUnfold = flipped + degenerate;
      DiskIndex index(mesh);
      for (int c : folds)
        if (cg.quarter[c] != 0 && unfoldCone(mesh, P, a, solver.rowMajorB(), x, value, cg.quarter, isFold, c,
                                             options.unfoldRings, minDet, index, progress))
          ++out.unfoldedCones;
      if (out.unfoldedCones > 0) countBad(x, flipped, degenerate);
      if (out.unfoldedCones > 0 && badBeforeUnfold > 0 &&
          (flipped + degenerate > 0 || !angleDefectVertices(mesh, cornerUvOf(P, a, x, value), cg.quarter).empty())) {
        x = before; // not clean: keep the repaired map (casting's fallbacks end worse from partly unfolded maps)
        countBad(x, flipped, degenerate);
        out.unfoldedCones = 0;
      }
    }
  }
}

} // namespace tmesh::param
