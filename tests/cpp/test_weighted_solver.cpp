// The parametrization's weighted least squares (parametrization/weighted_solver.h) on systems whose wedges are
// defined by long sums of free variables, as the seamless elimination leaves them when an iso-line is crossed by many
// cut branches (pizza.obj, genus 73: wedge definitions of up to 1565 variables, 918M product terms in H = B^T D B):
// the solver matches the sparse product, and its memory follows H, not the number of product terms.
#include "parametrization/weighted_solver.h"

#include <Eigen/SparseCholesky>
#include <gtest/gtest.h>

#include <array>
#include <climits>
#include <vector>

namespace {

using tmesh::param::Assembly;
using tmesh::param::Problem;
using tmesh::param::SpMat;
using tmesh::param::Vec2;
using tmesh::param::WeightedSolver;

/// A triangle strip of `chain` + 2 vertices (vertex i at (i / 2, i % 2)), every triangle `copies` times. Vertices 0
/// and 1 have their own (u, v); vertex 2 + j is the prefix sum t_0 + ... + t_j of free variables t (per component),
/// the shape of a wedge down an iso-line that crossed j + 1 cut branches. Every map of the variables is a map of the
/// vertices and back, so with vertex 0 fixed H is positive definite; its rows hold up to chain + 1 entries.
Problem prefixSumStrip(int chain, int copies) {
  const int nv = chain + 2;
  Problem P;
  P.h = 1;
  P.nFree = 4 + 2 * chain; // (u, v) of vertices 0 and 1, then t per component
  auto t = [&](int j, int c) { return 4 + 2 * j + c; };
  P.wedgeExpr.resize(2 * nv);
  for (int c = 0; c < 2; ++c) {
    P.wedgeExpr[c] = {{c, 1.0}};
    P.wedgeExpr[2 + c] = {{2 + c, 1.0}};
    for (int w = 2; w < nv; ++w) {
      P.wedgeExpr[2 * w + c] = P.wedgeExpr[2 * (w - 1) + c];
      if (w == 2) P.wedgeExpr[2 * w + c].clear();
      P.wedgeExpr[2 * w + c].push_back({t(w - 2, c), 1.0});
    }
  }
  auto pos = [](int i) { return Vec2(0.5 * i + 0.25 * (i % 2), double(i % 2)); };
  for (int copy = 0; copy < copies; ++copy)
    for (int i = 0; i + 2 < nv; ++i) {
      std::array<int, 3> v = {i, i + 1, i + 2};
      auto twiceArea = [&] {
        const Vec2 e1 = pos(v[1]) - pos(v[0]), e2 = pos(v[2]) - pos(v[0]);
        return e1.x() * e2.y() - e1.y() * e2.x();
      };
      if (twiceArea() < 0) std::swap(v[0], v[1]); // counter-clockwise
      const std::array<Vec2, 3> p = {pos(v[0]), pos(v[1]), pos(v[2])};
      const double A2 = twiceArea();
      auto perp = [](const Vec2& a) { return Vec2(-a.y(), a.x()); };
      P.gradPhi.push_back({perp(p[2] - p[1]) / A2, perp(p[0] - p[2]) / A2, perp(p[1] - p[0]) / A2});
      P.area.push_back(0.5 * A2);
      for (int k : v) P.cornerWedge.push_back(k);
    }
  P.nf = int(P.area.size());
  return P;
}

/// The assembly with vertex 0 fixed at the origin (the gauge).
Assembly withVertex0Fixed(const Problem& P) {
  std::vector<char> fixed(P.nFree, 0);
  fixed[0] = fixed[1] = 1;
  return tmesh::param::assemble(P, fixed, Eigen::VectorXd::Zero(P.nFree));
}

/// Product terms of H's lower triangle: sum over the rows of B of k (k + 1) / 2 for k entries.
double productTerms(const Assembly& a) {
  const tmesh::param::RowSpMat Brow = a.B;
  double terms = 0;
  for (int r = 0; r < Brow.rows(); ++r) {
    const double k = Brow.outerIndexPtr()[r + 1] - Brow.outerIndexPtr()[r];
    terms += k * (k + 1) / 2;
  }
  return terms;
}

/// Weights that differ per triangle (as stiffening makes them).
std::vector<double> unevenWeights(int nf) {
  std::vector<double> weight(nf);
  for (int f = 0; f < nf; ++f) weight[f] = 1.0 + (f % 7) * 0.5;
  return weight;
}

TEST(WeightedSolver, MatchesTheSparseProduct) {
  const Problem P = prefixSumStrip(60, 2);
  const Assembly a = withVertex0Fixed(P);
  const std::vector<double> weight = unevenWeights(P.nf);
  WeightedSolver solver(P, a);
  const Eigen::VectorXd x = solver.solve(weight);

  Eigen::VectorXd D(4 * P.nf);
  for (int f = 0; f < P.nf; ++f) D.segment<4>(4 * f).setConstant(weight[f] * P.area[f]);
  const SpMat H = SpMat(a.B.transpose() * D.asDiagonal()) * a.B;
  const Eigen::VectorXd rhs = a.B.transpose() * (D.asDiagonal() * (tmesh::param::targets(P) - a.c0));
  Eigen::SimplicialLLT<SpMat> reference(H);
  ASSERT_EQ(reference.info(), Eigen::Success);
  const Eigen::VectorXd expected = reference.solve(rhs);
  EXPECT_LE((x - expected).norm(), 1e-9 * expected.norm());
}

// Before: a table of every product term (12 bytes each), past 2^31 terms an internal failure, and before that
// std::bad_alloc (11 GB on pizza.obj). This system has 2.3e9 terms and an H of 250k entries. Every triangle is there
// kCopies times, which scales H and the right-hand side alike: the solution is that of the strip without copies.
TEST(WeightedSolver, DenseRowsNeedNoTablePerProductTerm) {
  constexpr int kChain = 500, kCopies = 28;
  const Problem P = prefixSumStrip(kChain, kCopies);
  const Assembly a = withVertex0Fixed(P);
  ASSERT_GT(productTerms(a), double(INT_MAX));
  WeightedSolver solver(P, a);
  const Eigen::VectorXd x = solver.solve(std::vector<double>(P.nf, 1.0));

  const Problem once = prefixSumStrip(kChain, 1);
  const Assembly a1 = withVertex0Fixed(once);
  WeightedSolver single(once, a1);
  const Eigen::VectorXd expected = single.solve(std::vector<double>(once.nf, 1.0));
  EXPECT_LE((x - expected).norm(), 1e-8 * expected.norm());
}

} // namespace
