#pragma once
/// Include Eigen through this header only: it makes eigen_assert throw (in every build type) instead of aborting,
/// so a violated Eigen precondition becomes an AlgorithmFailure rather than a crash of Blender.
#if defined(EIGEN_CORE_H) || defined(EIGEN_CORE_MODULE_H)
#error "tmesh/eigen.h must be included before any Eigen header"
#endif
#include "tmesh/errors.h"
#ifndef eigen_assert
#define eigen_assert(x)                                                                                            \
  do {                                                                                                             \
    if (!(x)) ::tmesh::detail::throwCheckFailure(#x, __FILE__, __LINE__, "Eigen assertion");                     \
  } while (0)
#endif
#include <Eigen/Dense>
#include <Eigen/Sparse>

namespace tmesh {
using RowMatrixXd = Eigen::Matrix<double, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using RowMatrixXi = Eigen::Matrix<int, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
} // namespace tmesh
