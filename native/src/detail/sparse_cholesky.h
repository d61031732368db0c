#pragma once
// Sparse symmetric positive definite solver that picks its factorization by size (internal helper).
//
// Measured on the parametrization systems of fandisk subdivided (per numerical refactorization, reference BLAS):
//   unknowns   Eigen simplicial (AMD)                  CHOLMOD supernodal (METIS)
//   58k        0.09 s                                  0.22 s
//   228k       1.02 s                                  0.99 s
//   919k       18-32 s (nnz(L) 63M with SuiteSparse's   6-9 s (nnz(L) 43M)
//              AMD; Eigen's own AMD ordering did not
//              finish in minutes)
// and per stiffening iteration (2026-12-14, midpoint subdivisions of other shared meshes; same results either way):
//   triangles                    simplicial   supernodal
//   47k  (holes3 once)           0.15 s       0.16 s
//   58k  (fandisk once)          0.10 s       0.14 s
//   80k  (rockerarm once)        0.30 s       0.24 s
//   117k (sculpt twice)          0.79 s       0.37 s
//   188k (holes3 twice)          3.4 s        0.60 s   (AMD's fill on this genus-3 surface is far worse than METIS's)
// Small systems stay with the simplicial factorization (also keeps their results bit for bit: every shared mesh is
// below the threshold); from kSupernodalFromUnknowns on, CHOLMOD's supernodal LL^T with a METIS nested-dissection
// ordering is used. CHOLMOD uses whatever BLAS the system provides (libblas3 by default; OpenBLAS if it is installed
// is faster still).
#include "tmesh/errors.h"

#include <Eigen/CholmodSupport>
#include <Eigen/SparseCore>

#include <vector>

namespace tmesh::detail {

inline constexpr Eigen::Index kSupernodalFromUnknowns = 100000;

/// CHOLMOD's supernodal LL^T with two additions: the analysis can take a given fill-reducing order instead of
/// running METIS, and the order it used can be read back.
class SupernodalLLT : public Eigen::CholmodSupernodalLLT<Eigen::SparseMatrix<double>, Eigen::Lower> {
public:
  /// Symbolic analysis with METIS, or with `order` (a permutation of 0..n-1, elimination order) if it is non-null.
  void analyzeWithOrder(const Eigen::SparseMatrix<double>& A, const std::vector<int>* order) {
    if (m_cholmodFactor) cholmod_free_factor(&m_cholmodFactor, &cholmod());
    cholmod_sparse S = Eigen::viewAsCholmod(A.selfadjointView<Eigen::Lower>());
    if (order) {
      cholmod().method[0].ordering = CHOLMOD_GIVEN;
      m_cholmodFactor = cholmod_analyze_p(&S, const_cast<int*>(order->data()), nullptr, 0, &cholmod());
      cholmod().method[0].ordering = CHOLMOD_METIS;
    } else {
      m_cholmodFactor = cholmod_analyze(&S, &cholmod());
    }
    m_isInitialized = true;
    m_analysisIsOk = m_cholmodFactor != nullptr;
    m_factorizationIsOk = false;
    m_info = m_analysisIsOk ? Eigen::Success : Eigen::NumericalIssue;
  }

  /// Entries the numerical factor will hold (the supernodes' dense blocks), from the last analysis.
  double factorEntries() const {
    return m_cholmodFactor ? double(m_cholmodFactor->is_super ? m_cholmodFactor->xsize : m_cholmodFactor->nzmax) : 0;
  }

  /// The elimination order of the last analysis (METIS's or the given one, postordered).
  std::vector<int> order() const {
    if (!m_cholmodFactor || !m_cholmodFactor->Perm) return {};
    const int* perm = static_cast<const int*>(m_cholmodFactor->Perm);
    return std::vector<int>(perm, perm + m_cholmodFactor->n);
  }
};

/// METIS's nested-dissection order of the graph whose edges are the off-diagonal entries of the lower triangle of
/// `pattern` (values ignored): the fill-reducing elimination order CHOLMOD's analysis would compute for it.
inline std::vector<int> nestedDissectionOrder(const Eigen::SparseMatrix<double>& pattern) {
  TMESH_CHECK(pattern.rows() == pattern.cols(), "nestedDissectionOrder: the pattern must be square");
  cholmod_common common;
  cholmod_start(&common);
  common.print = 0;
  cholmod_sparse S = Eigen::viewAsCholmod(pattern.selfadjointView<Eigen::Lower>());
  std::vector<int> perm(pattern.rows());
  const int ok = cholmod_metis(&S, nullptr, 0, 0, perm.data(), &common);
  cholmod_finish(&common);
  TMESH_CHECK(ok, "nestedDissectionOrder: METIS failed (out of memory?)");
  return perm;
}

/// `Simplicial` is the Eigen simplicial solver used below the threshold (it reads the lower triangle).
template <typename Simplicial>
class SparseCholesky {
public:
  using Matrix = Eigen::SparseMatrix<double>;

  /// `supernodalFrom`: the size from which the supernodal factorization is used (kSupernodalFromUnknowns unless a
  /// system's own measurements say otherwise).
  explicit SparseCholesky(Eigen::Index supernodalFrom = kSupernodalFromUnknowns) : supernodalFrom_(supernodalFrom) {}

  /// Symbolic analysis of the (lower triangle of the) symmetric matrix A; false if it failed (out of memory).
  /// `order` (supernodal sizes only, ignored below the threshold): a fill-reducing elimination order to use instead of
  /// computing one, e.g. order() of a larger system with the same structure, restricted to this one's unknowns.
  bool analyzePattern(const Matrix& A, const std::vector<int>* order = nullptr) {
    supernodal_ = A.rows() >= supernodalFrom_;
    if (supernodal_) {
      TMESH_CHECK(!order || Eigen::Index(order->size()) == A.rows(), "SparseCholesky: the given order has "
                                                                          << order->size() << " entries for "
                                                                          << A.rows() << " unknowns");
      cholmod_common& c = large_.cholmod();
      c.nmethods = 1;
      c.method[0].ordering = CHOLMOD_METIS;
      c.postorder = 1;
      c.print = 0; // failures are reported through factorize()'s result, not on stderr
      large_.analyzeWithOrder(A, order);
      analyzed_ = large_.info() == Eigen::Success;
    } else {
      small_.analyzePattern(A);
      analyzed_ = small_.info() == Eigen::Success;
    }
    return analyzed_;
  }

  /// Numerical factorization; false if A is not (numerically) positive definite.
  bool factorize(const Matrix& A) {
    TMESH_CHECK(analyzed_, "SparseCholesky::factorize before analyzePattern");
    if (supernodal_) {
      large_.factorize(A);
      return large_.info() == Eigen::Success;
    }
    small_.factorize(A);
    return small_.info() == Eigen::Success;
  }

  /// analyzePattern + factorize.
  bool compute(const Matrix& A) { return analyzePattern(A) && factorize(A); }

  /// Solution of A x = b with the last factorization (check allFinite() on the result).
  Eigen::VectorXd solve(const Eigen::VectorXd& b) const {
    return supernodal_ ? Eigen::VectorXd(large_.solve(b)) : Eigen::VectorXd(small_.solve(b));
  }

  bool supernodal() const { return supernodal_; }

  /// Entries of the supernodal factor the last analysis predicts (0 below the threshold).
  double factorEntries() const { return supernodal_ ? large_.factorEntries() : 0; }

  /// The supernodal analysis's elimination order (empty below the threshold).
  std::vector<int> order() const { return supernodal_ ? large_.order() : std::vector<int>{}; }

private:
  Eigen::Index supernodalFrom_;
  Simplicial small_;
  SupernodalLLT large_;
  bool supernodal_ = false;
  bool analyzed_ = false;
};

} // namespace tmesh::detail
