#pragma once
// Local untangling of the parametrization (the flip repair; Garanzha et al. 2021, "Foldover-free maps in 50 lines of
// code"): minimizes the untangling energy over the unknowns near triangles with det J below the bound.
#include "parametrization/weighted_solver.h"

#include <functional>

namespace tmesh::param {

/// Local repair of the triangles with det J < minDet; returns the outer iterations run. The region also holds the
/// triangles around `seedVertices`; `eps0` > 0 replaces the initial epsilon (small: the barrier keeps the topology of
/// the start), and `folds` (if set) counts the fold vertices of a candidate: the repair is done only without them.
/// The triangles the repair's energy has evaluated on the calling thread so far (a deterministic measure of the
/// repair's work: an attempt runs on one thread, and its helper threads add nothing here).
double repairFaceEvaluationsOnThisThread();

int untangle(const Mesh& mesh, const Problem& P, const Assembly& a, const RowSpMat& Brow, Eigen::VectorXd& x,
             double minDet, int rings, int maxOuter, const ProgressCallback& progress,
             const std::vector<int>& seedVertices = {}, double eps0 = 0,
             const std::function<int(const Eigen::VectorXd&)>& folds = {},
             const std::vector<int>* candidates = nullptr);

} // namespace tmesh::param
