// WeightedSolver (Myles et al. 2010, Section 4: the weighted least squares of energy (1) that rounding and
// stiffening solve again and again): the pattern of H built once, the numeric refactorization per weight vector, and
// the helpers that read a solution back (Jacobians, corner (u, v), energy, bad triangles).
#include "parametrization/weighted_solver.h"

#include <algorithm>
#include <climits>

namespace tmesh::param {

/// Lower-triangle pattern (row >= col) of H = sum over the rows r of B of b_r^T b_r, column by column: the rows of
/// B that use column c (B column-major, rows ascending), in each the entries from column c on, made unique (marker
/// per row) and sorted; the values zero. Memory is that of H, not of its product terms: a wedge whose definition
/// holds many free variables (an iso-line crossed by many cut branches, as on a scan of genus 73) makes rows of B with
/// k entries and k^2 / 2 terms each. A table of those terms took 12 bytes per term, over 11 GB for the 918M terms of
/// a 50k-triangle mesh whose H has a few million entries, and std::bad_alloc when two such runs shared the memory.
void WeightedSolver::buildPattern(int n) {
  std::vector<int> outer(n + 1, 0), inner, seenIn(n, -1);
  for (int c = 0; c < n; ++c) {
    const size_t first = inner.size();
    for (SpMat::InnerIterator p(a_.B, c); p; ++p)
      forEachFrom(int(p.row()), c, [&](int row, double) {
        if (seenIn[row] != c) seenIn[row] = c, inner.push_back(row);
      });
    std::sort(inner.begin() + first, inner.end());
    // Eigen's int indices: a clear failure instead of an overflowed size.
    TMESH_CHECK(inner.size() <= size_t(INT_MAX), "parametrization: the normal matrix of "
                                                     << n << " unknowns has more than 2^31 entries below the diagonal"
                                                     << " (the seamless constraints couple too many unknowns)");
    outer[c + 1] = int(inner.size());
  }
  H_.resize(n, n);
  H_.resizeNonZeros(int(inner.size()));
  std::copy(outer.begin(), outer.end(), H_.outerIndexPtr());
  std::copy(inner.begin(), inner.end(), H_.innerIndexPtr());
  std::fill(H_.valuePtr(), H_.valuePtr() + inner.size(), 0.0);
}

WeightedSolver::WeightedSolver(const Problem& P, const Assembly& a, const std::vector<int>& freeOrder,
                               double maxFactorEntries, bool denseLast)
    : P_(P), a_(a), residual_(targets(P) - a.c0) {
  // Row-major B: the entries of each gradient row are contiguous; a row never spans two triangles.
  Brow_ = a.B;
  const int n = int(a.B.cols());
  buildPattern(n);
  const int* outer = H_.outerIndexPtr();
  const int* inner = H_.innerIndexPtr();
  std::vector<int> order;
  if (!freeOrder.empty()) {
    order.reserve(n);
    std::vector<char> placed(n, 0), dense(n, 0);
    if (denseLast) { // columns with more than kDenseDegree entries (wedges a whole cut branch refers to): last
      std::vector<int> degree(n, 0);
      for (int c = 0; c < n; ++c)
        for (int k = outer[c]; k < outer[c + 1]; ++k) ++degree[c], ++degree[inner[k]];
      for (int c = 0; c < n; ++c) dense[c] = degree[c] > kDenseDegree;
    }
    for (int j : freeOrder)
      if (a.column[j] >= 0 && !dense[a.column[j]]) order.push_back(a.column[j]), placed[a.column[j]] = 1;
    for (int c = 0; c < n; ++c) // dense columns, and unknowns fixed in the larger system (its gauge): last
      if (!placed[c]) order.push_back(c);
  }
  TMESH_CHECK(llt_.analyzePattern(H_, order.empty() ? nullptr : &order),
              "parametrization: symbolic Cholesky analysis failed");
  // The given order ignores couplings this system has and the larger one had not (the alignment's constraints
  // join distant cones): past maxFactorEntries (> 0) it is dropped for METIS's own order.
  if (!order.empty() && maxFactorEntries > 0 && llt_.factorEntries() > maxFactorEntries)
    TMESH_CHECK(llt_.analyzePattern(H_), "parametrization: symbolic Cholesky analysis failed");
}

Eigen::VectorXd WeightedSolver::solve(const std::vector<double>& weight) {
  Eigen::VectorXd D(4 * P_.nf);
  for (int f = 0; f < P_.nf; ++f) D.segment<4>(4 * f).setConstant(weight[f] * P_.area[f]);
  // Column c of H gathers, in a dense accumulator, the terms of the rows of B that use c in ascending row order:
  // per entry the same products summed in the same order as the sparse product (B^T D) B, so the result does not
  // depend on this assembly (the rounding and repair decisions downstream are sensitive to the last bit).
  double* value = H_.valuePtr();
  const int* outer = H_.outerIndexPtr();
  const int* inner = H_.innerIndexPtr();
  const int n = int(H_.cols());
  Eigen::VectorXd rhs = Eigen::VectorXd::Zero(n);
  std::vector<double> acc(n, 0.0);
  for (int c = 0; c < n; ++c) {
    for (SpMat::InnerIterator p(a_.B, c); p; ++p) {
      const int r = int(p.row());
      const double d = D[r];
      rhs[c] += p.value() * d * residual_[r];
      forEachFrom(r, c, [&](int row, double q) { acc[row] += q * d * p.value(); });
    }
    for (int k = outer[c]; k < outer[c + 1]; ++k) {
      value[k] = acc[inner[k]];
      acc[inner[k]] = 0.0;
    }
  }
  TMESH_CHECK(llt_.factorize(H_),
              "parametrization: Cholesky factorization failed (the reduced system is not positive definite)");
  Eigen::VectorXd x = llt_.solve(rhs);
  TMESH_CHECK(x.allFinite(), "parametrization: sparse solve failed");
  return x;
}

std::vector<int> WeightedSolver::freeOrder() const {
  std::vector<int> order = llt_.order();
  for (int& c : order) c = a_.unknown[c];
  return order;
}

/// Free-variable values from unknown values.
Eigen::VectorXd freeValues(const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value) {
  for (size_t c = 0; c < a.unknown.size(); ++c) value[a.unknown[c]] = x[c];
  return value;
}

/// Jacobians (in units of h, combed frame) of every triangle: row f = (du/dx, du/dy, dv/dx, dv/dy) / h.
RowMatrixXd jacobians(const Problem& P, const Assembly& a, const Eigen::VectorXd& x) {
  Eigen::VectorXd g = (a.B * x + a.c0) / P.h;
  RowMatrixXd J(P.nf, 4);
  for (int f = 0; f < P.nf; ++f) J.row(f) = g.segment<4>(4 * f).transpose();
  return J;
}

/// The Jacobian of one triangle, as the row of jacobians(): (B x + c0) / h on its four rows (B in row-major storage).
Eigen::Vector4d faceJacobian(const Problem& P, const Assembly& a, const RowSpMat& Brow, const Eigen::VectorXd& x,
                             int f) {
  return (Brow.middleRows(4 * f, 4) * x + a.c0.segment<4>(4 * f)) / P.h;
}

double energyOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x) {
  Eigen::VectorXd r = a.B * x + a.c0 - targets(P);
  double e = 0, total = 0;
  for (int f = 0; f < P.nf; ++f) {
    e += P.area[f] * r.segment<4>(4 * f).squaredNorm();
    total += P.area[f];
  }
  return e / (P.h * P.h * total);
}

/// (u, v) of corner `corner` (3 f + k) of the map with unknowns x; `value` holds the fixed free variables.
Vec2 cornerUvAt(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, const Eigen::VectorXd& value,
                int corner) {
  Vec2 uv;
  for (int d = 0; d < 2; ++d) {
    double s = 0;
    for (auto [j, coef] : P.wedgeExpr[2 * P.cornerWedge[corner] + d])
      s += coef * (a.column[j] >= 0 ? x[a.column[j]] : value[j]);
    uv[d] = s;
  }
  return uv;
}

/// Corner (u, v) of the map with unknowns x; `value` holds the fixed free variables.
RowMatrixXd cornerUvOf(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, Eigen::VectorXd value) {
  value = freeValues(a, x, std::move(value));
  RowMatrixXd uv(3 * P.nf, 2);
  for (int c = 0; c < 3 * P.nf; ++c)
    for (int d = 0; d < 2; ++d) {
      double s = 0;
      for (auto [j, coef] : P.wedgeExpr[2 * P.cornerWedge[c] + d]) s += coef * value[j];
      uv(c, d) = s;
    }
  return uv;
}

/// Counts flipped (det J <= 0) and degenerate (0 < det J < minDet) triangles of the map x; returns the Jacobians.
RowMatrixXd countBadTriangles(const Problem& P, const Assembly& a, const Eigen::VectorXd& x, double minDet,
                              int& flipped, int& degenerate) {
  RowMatrixXd J = jacobians(P, a, x);
  flipped = degenerate = 0;
  for (int f = 0; f < P.nf; ++f) {
    const double d = det2(J.row(f));
    if (d <= 0) ++flipped;
    else if (d < minDet) ++degenerate;
  }
  return J;
}

} // namespace tmesh::param
