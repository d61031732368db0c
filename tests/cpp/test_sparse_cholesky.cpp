// The size-adaptive sparse Cholesky (detail/sparse_cholesky.h): both paths (Eigen simplicial, CHOLMOD supernodal)
// solve a shifted grid Laplacian to round-off, refactor on the same pattern, choose by size, and report an
// indefinite matrix instead of returning garbage.
#include "detail/sparse_cholesky.h"

#include <Eigen/SparseCholesky>
#include <gtest/gtest.h>

#include <cmath>
#include <numeric>
#include <vector>

namespace {

using SpMat = Eigen::SparseMatrix<double>;
using Solver = tmesh::detail::SparseCholesky<Eigen::SimplicialLLT<SpMat, Eigen::Lower>>;

/// Lower triangle of the 5-point Laplacian of an m by m grid plus `shift` on the diagonal.
SpMat gridLaplacian(int m, double shift) {
  std::vector<Eigen::Triplet<double>> T;
  auto id = [m](int i, int j) { return i * m + j; };
  for (int i = 0; i < m; ++i)
    for (int j = 0; j < m; ++j) {
      T.emplace_back(id(i, j), id(i, j), 4.0 + shift);
      if (i + 1 < m) T.emplace_back(id(i + 1, j), id(i, j), -1.0);
      if (j + 1 < m) T.emplace_back(id(i, j + 1), id(i, j), -1.0);
    }
  SpMat A(m * m, m * m);
  A.setFromTriplets(T.begin(), T.end());
  return A;
}

void expectSolves(int m, bool supernodal) {
  const SpMat A = gridLaplacian(m, 1e-3);
  Eigen::VectorXd xTrue(A.rows());
  for (Eigen::Index i = 0; i < xTrue.size(); ++i) xTrue[i] = std::sin(0.37 * double(i)) + 0.1 * double(i % 7);
  const Eigen::VectorXd b = A.selfadjointView<Eigen::Lower>() * xTrue;
  Solver s;
  ASSERT_TRUE(s.compute(A));
  EXPECT_EQ(s.supernodal(), supernodal) << A.rows() << " unknowns";
  const Eigen::VectorXd x = s.solve(b);
  ASSERT_TRUE(x.allFinite());
  EXPECT_LT((x - xTrue).norm() / xTrue.norm(), 1e-8);
  // A refactorization with other values on the same pattern (what a stiffening iteration does).
  SpMat A2 = A;
  for (int k = 0; k < A2.outerSize(); ++k)
    for (SpMat::InnerIterator it(A2, k); it; ++it)
      if (it.row() == it.col()) it.valueRef() += 1.0;
  ASSERT_TRUE(s.factorize(A2));
  const Eigen::VectorXd b2 = A2.selfadjointView<Eigen::Lower>() * xTrue;
  EXPECT_LT((s.solve(b2) - xTrue).norm() / xTrue.norm(), 1e-8);
}

TEST(SparseCholesky, SimplicialBelowTheThreshold) { expectSolves(100, false); }

TEST(SparseCholesky, SupernodalFromTheThreshold) {
  int m = 1;
  while (m * m < tmesh::detail::kSupernodalFromUnknowns) ++m;
  expectSolves(m, true);
}

TEST(SparseCholesky, AGivenOrderIsUsedAndReadBack) {
  // METIS's order of a grid Laplacian, restricted to the unknowns left after fixing every 7th one (what the rounded
  // parametrization system does with the continuous one's order): same solution as with METIS on the smaller system.
  int m = 1;
  while (m * m < tmesh::detail::kSupernodalFromUnknowns + 20000) ++m;
  const SpMat A = gridLaplacian(m, 1e-3);
  Solver big;
  ASSERT_TRUE(big.compute(A));
  const std::vector<int> order = big.order();
  ASSERT_EQ(int(order.size()), int(A.rows()));
  std::vector<char> seen(order.size(), 0);
  for (int c : order) {
    ASSERT_TRUE(c >= 0 && c < int(order.size()) && !seen[c]);
    seen[c] = 1;
  }
  std::vector<int> column(A.rows(), -1), kept;
  for (int i = 0; i < int(A.rows()); ++i)
    if (i % 7 != 3) column[i] = int(kept.size()), kept.push_back(i);
  std::vector<Eigen::Triplet<double>> T;
  for (int k = 0; k < A.outerSize(); ++k)
    for (SpMat::InnerIterator it(A, k); it; ++it)
      if (column[it.row()] >= 0 && column[it.col()] >= 0)
        T.emplace_back(column[it.row()], column[it.col()], it.value());
  SpMat B(int(kept.size()), int(kept.size()));
  B.setFromTriplets(T.begin(), T.end());
  std::vector<int> restricted;
  for (int c : order)
    if (column[c] >= 0) restricted.push_back(column[c]);
  Eigen::VectorXd b(B.rows());
  for (Eigen::Index i = 0; i < b.size(); ++i) b[i] = std::cos(0.11 * double(i));
  Solver given, own;
  ASSERT_TRUE(given.analyzePattern(B, &restricted) && given.factorize(B));
  ASSERT_TRUE(own.compute(B));
  ASSERT_TRUE(given.supernodal());
  const Eigen::VectorXd x = given.solve(b);
  EXPECT_LT((B.selfadjointView<Eigen::Lower>() * x - b).norm() / b.norm(), 1e-10);
  EXPECT_LT((x - own.solve(b)).norm() / x.norm(), 1e-9);
  // The analysis used the given order (postordered: a permutation that eliminates the same fill).
  EXPECT_EQ(given.order().size(), restricted.size());
  EXPECT_NE(given.order(), own.order());
  // The predicted factor size, which the parametrization's constrained solve checks a handed-over order by: the
  // induced order fills about as much as METIS's own (no more than on the larger system), the natural row-by-row
  // order of the grid (a band of width m) several times as much.
  EXPECT_GT(own.factorEntries(), double(B.nonZeros()));
  EXPECT_LE(given.factorEntries(), big.factorEntries());
  EXPECT_LT(given.factorEntries(), 1.25 * own.factorEntries());
  std::vector<int> natural(B.rows());
  std::iota(natural.begin(), natural.end(), 0);
  Solver banded;
  ASSERT_TRUE(banded.analyzePattern(B, &natural));
  EXPECT_GT(banded.factorEntries(), 3 * own.factorEntries());
  Solver simplicial;
  ASSERT_TRUE(simplicial.compute(gridLaplacian(30, 1e-3)));
  EXPECT_EQ(simplicial.factorEntries(), 0); // below the supernodal threshold: not predicted
  const std::vector<int> wrongSize(3, 0);
  Solver bad;
  EXPECT_THROW(bad.analyzePattern(B, &wrongSize), std::exception);
}

TEST(SparseCholesky, IndefiniteMatrixIsReported) {
  SpMat A = gridLaplacian(30, 0.0);
  A.coeffRef(17, 17) = -5.0;
  Solver s;
  EXPECT_FALSE(s.compute(A));
  SpMat big = gridLaplacian(510, 0.0);
  big.coeffRef(3, 3) = -5.0;
  Solver t;
  EXPECT_FALSE(t.compute(big));
}

} // namespace
