#pragma once
// Fill-reducing ordering for Eigen's simplicial Cholesky from SuiteSparse's AMD (internal helper).
// Eigen's own AMDOrdering (a port of CSparse's cs_amd) needs minutes for the ~1M-unknown systems of a 925k-triangle
// mesh; SuiteSparse's amd_order (approximate degrees, aggressive absorption, dense-row handling) needs about a second.
#include "tmesh/errors.h"

#include <Eigen/SparseCore>
#include <amd.h>

#include <vector>

namespace tmesh::detail {

/// Drop-in for Eigen::AMDOrdering: `perm.indices()[k]` is the original index of the k-th pivot.
template <typename StorageIndex>
struct SuiteSparseAmdOrdering {
  using PermutationType = Eigen::PermutationMatrix<Eigen::Dynamic, Eigen::Dynamic, StorageIndex>;

  /// `A` holds the symmetric pattern (both triangles, as Eigen's simplicial Cholesky passes it).
  template <typename MatrixType>
  void operator()(const MatrixType& A, PermutationType& perm) {
    Eigen::SparseMatrix<double, Eigen::ColMajor, int> C = A;
    C.makeCompressed();
    const int n = int(C.rows());
    std::vector<int> p(n);
    double control[AMD_CONTROL], info[AMD_INFO];
    amd_defaults(control);
    const int status = amd_order(n, C.outerIndexPtr(), C.innerIndexPtr(), p.data(), control, info);
    TMESH_CHECK(status == AMD_OK || status == AMD_OK_BUT_JUMBLED,
                "sparse ordering: SuiteSparse amd_order failed with status " << status);
    perm.resize(n);
    for (int k = 0; k < n; ++k) perm.indices()[k] = StorageIndex(p[k]);
  }
};

} // namespace tmesh::detail
