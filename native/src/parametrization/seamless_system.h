#pragma once
// Step 3 of the parametrization (Myles et al. 2010, Section 4): the seamless system. Sparse Gaussian elimination of
// the linear constraints (transitions, feature iso-lines, alignment rows) with unit pivots, the reduced quadratic
// problem in the free variables, and its gradient operator restricted to the unknowns.
#include "parametrization/common.h"

#include <Eigen/Core>

namespace tmesh::param {

// ---------------------------------------------------------------------------------------------------------------
// Sparse Gaussian elimination of homogeneous linear constraints.
//
// Every eliminated variable keeps its definition in terms of free variables only. Pivots are chosen with
// coefficient +-1 where possible (then by variable priority), so with integer constraint coefficients every
// definition has integer coefficients and integer free values give integer dependent values.

class Eliminator {
public:
  explicit Eliminator(std::vector<int> priority)
      : prio_(std::move(priority)), n_(int(prio_.size())), elim_(n_, 0), def_(n_), users_(n_), acc_(n_, 0.0),
        inAcc_(n_, 0) {}

  /// Adds the constraint sum c_j x_j = 0; returns the eliminated variable or -1 if the row was redundant.
  int addRow(const SparseVec& row);

  bool eliminated(int j) const { return elim_[j]; }
  const SparseVec& definition(int j) const { return def_[j]; }
  /// The variable as a combination of free variables.
  SparseVec expression(int j) const { return elim_[j] ? def_[j] : SparseVec{{j, 1.0}}; }
  int numVariables() const { return n_; }
  int redundantRows() const { return redundant_; }
  int nonUnitPivots() const { return nonUnitPivots_; }

private:
  void add(int k, double c);
  SparseVec take();

  std::vector<int> prio_;
  int n_;
  std::vector<char> elim_;
  std::vector<SparseVec> def_;
  std::vector<std::vector<int>> users_;
  std::vector<double> acc_;
  std::vector<char> inAcc_;
  std::vector<int> touched_;
  int redundant_ = 0, nonUnitPivots_ = 0;
};

// ---------------------------------------------------------------------------------------------------------------
// Reduced quadratic problem.

struct Problem {
  int nf = 0;
  double h = 1;
  std::vector<double> area;            // #F surface area
  std::vector<std::array<Vec2, 3>> gradPhi; // #F hat-function gradients in the combed frame (u, v)
  std::vector<int> cornerWedge;        // #F*3
  std::vector<SparseVec> wedgeExpr;    // 2 * #W: wedge component in free-variable indices
  int nFree = 0;
};

/// The unweighted gradient operator restricted to the unknowns: row 4 f + 2 c + d is d/dx_d of component c on f.
struct Assembly {
  SpMat B;                  // 4F by #unknowns
  Eigen::VectorXd c0;       // 4F: contribution of fixed variables
  std::vector<int> column;  // free variable -> column or -1 if fixed
  std::vector<int> unknown; // column -> free variable
};

Assembly assemble(const Problem& P, const std::vector<char>& fixed, const Eigen::VectorXd& value);

/// The target gradients: (h, 0, 0, h) per triangle.
Eigen::VectorXd targets(const Problem& P);

} // namespace tmesh::param
