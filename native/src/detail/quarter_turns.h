#pragma once
// Quarter turns of the integer grid (internal helper): directions and transitions of the parametrization, the fine
// quads and the patch layouts rotate by multiples of 90 degrees.
#include <Eigen/Core>

namespace tmesh::detail {

/// k modulo 4 in [0, 4), also for negative k.
inline int mod4(int k) { return ((k % 4) + 4) % 4; }

/// (u, v) as a complex number multiplied by i^k: rotated counter-clockwise by k quarter turns.
inline Eigen::Vector2d rotateQuarterTurns(const Eigen::Vector2d& p, int k) {
  switch (mod4(k)) {
  case 0: return p;
  case 1: return {-p.y(), p.x()};
  case 2: return -p;
  default: return {p.y(), -p.x()};
  }
}

} // namespace tmesh::detail
