#pragma once
// The weighted least-squares solver of the parametrization (Myles et al. 2010, Section 4, energy (1) with the
// stiffening weights): H = B^T D B with a fixed pattern and one symbolic analysis, and the maps it produces read
// back as free values, Jacobians, corner (u, v), energies and counts of flipped / degenerate triangles.
#include "parametrization/seamless_system.h"

#include "detail/sparse_cholesky.h"

#include <Eigen/SparseCholesky>

#include <algorithm>

namespace tmesh::param {

/// Weighted least squares on the unknowns: H = B^T D B with D = weight * area per triangle. The pattern of H is built
/// once, so a stiffening iteration only sums the weighted products into H and refactors numerically (the symbolic
/// analysis is done once per solver). Memory is that of B and H, whatever the number of product terms. `P` and `a`
/// must outlive the solver (solve() reads a.B column by column).
///
/// At supernodal sizes the fill-reducing order (METIS, the costliest part of the analysis there) can be handed over
/// from a solver on a superset of the free variables: `freeOrder` lists free variables in elimination order, and the
/// unknowns of this assembly are eliminated in the order they appear there (an induced order fills no more than the
/// original one did on the larger system).
class WeightedSolver {
public:
  /// Columns with more entries than this count as dense for `denseLast`.
  static constexpr int kDenseDegree = 200;

  WeightedSolver(const Problem& P, const Assembly& a, const std::vector<int>& freeOrder = {},
                 double maxFactorEntries = 0, bool denseLast = false);

  /// Entries of the factor (supernodal sizes only, else 0).
  double factorEntries() const { return llt_.factorEntries(); }

  Eigen::VectorXd solve(const std::vector<double>& weight);

  /// The elimination order of the analysis in free variables (empty below the supernodal size).
  std::vector<int> freeOrder() const;

  /// B in row-major storage (the local repairs read it by triangle).
  const RowSpMat& rowMajorB() const { return Brow_; }

private:
  /// H_'s lower-triangle pattern for n unknowns, values zero.
  void buildPattern(int n);

  /// f(col, value) for the entries of row r of B in columns >= c (ascending): the product terms of that row in
  /// column c of H's lower triangle.
  template <typename F>
  void forEachFrom(int r, int c, F&& f) const {
    const int* col = Brow_.innerIndexPtr();
    const double* val = Brow_.valuePtr();
    const int end = Brow_.outerIndexPtr()[r + 1];
    for (int k = int(std::lower_bound(col + Brow_.outerIndexPtr()[r], col + end, c) - col); k < end; ++k)
      f(col[k], val[k]);
  }

  const Problem& P_;
  const Assembly& a_;
  RowSpMat Brow_;
  Eigen::VectorXd residual_; // 4F: target gradients minus the fixed variables' contribution (constant per system)
  SpMat H_;               // lower triangle
  // Eigen's simplicial LL^T below detail::kSupernodalFromUnknowns, CHOLMOD supernodal (METIS) from there on.
  detail::SparseCholesky<Eigen::SimplicialLLT<SpMat, Eigen::Lower>> llt_;
};

/// Free-variable values from unknown values.
Eigen::VectorXd freeValues(const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value);

/// Jacobians (in units of h, combed frame) of every triangle: row f = (du/dx, du/dy, dv/dx, dv/dy) / h.
RowMatrixXd jacobians(const Problem& P, const Assembly& a, const Eigen::VectorXd& x);

/// The Jacobian of one triangle, as the row of jacobians(): (B x + c0) / h on its four rows (B in row-major storage).
Eigen::Vector4d faceJacobian(const Problem& P, const Assembly& a, const RowSpMat& Brow, const Eigen::VectorXd& x,
                             int f);

inline double det2(const Eigen::Ref<const Eigen::RowVector4d>& j) { return j[0] * j[3] - j[1] * j[2]; }

/// Energy (1) of the map x relative to the surface area, in units of h^2.
double energyOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x);

/// (u, v) of corner `corner` (3 f + k) of the map with unknowns x; `value` holds the fixed free variables.
Vec2 cornerUvAt(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, const Eigen::VectorXd& value,
                int corner);

/// Corner (u, v) of the map with unknowns x; `value` holds the fixed free variables.
RowMatrixXd cornerUvOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value);

/// Counts flipped (det J <= 0) and degenerate (0 < det J < minDet) triangles of the map x; returns the Jacobians.
RowMatrixXd countBadTriangles(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, double minDet,
                              int& flipped, int& degenerate);

} // namespace tmesh::param
