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

namespace tmesh::detail {

inline constexpr Eigen::Index kSupernodalFromUnknowns = 100000;

/// `Simplicial` is the Eigen simplicial solver used below the threshold (it reads the lower triangle).
template <typename Simplicial>
class SparseCholesky {
public:
  using Matrix = Eigen::SparseMatrix<double>;

  /// Symbolic analysis of the (lower triangle of the) symmetric matrix A; false if it failed (out of memory).
  bool analyzePattern(const Matrix& A) {
    supernodal_ = A.rows() >= kSupernodalFromUnknowns;
    if (supernodal_) {
      cholmod_common& c = large_.cholmod();
      c.nmethods = 1;
      c.method[0].ordering = CHOLMOD_METIS;
      c.postorder = 1;
      c.print = 0; // failures are reported through factorize()'s result, not on stderr
      large_.analyzePattern(A);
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

private:
  Simplicial small_;
  Eigen::CholmodSupernodalLLT<Matrix, Eigen::Lower> large_;
  bool supernodal_ = false;
  bool analyzed_ = false;
};

} // namespace tmesh::detail
