// T-mesh optimization (Myles et al. 2010, Section 5.3): refinement, splitting a patch into two halves by a
// parametric line across its length or width; refineBySize gives the same energy change from the halves' sizes.
#include "optimization/optimizer.h"

namespace tmesh::opt {

double Optimizer::refine(int f, int axis) {
  const LayoutFace F = L_.faces()[f];
  const int n = axis == 0 ? F.length : F.width;
  if (n < 2) return kInf;
  const int m = n / 2;
  std::vector<int> half;
  half.reserve(size_t(F.size));
  std::array<int, 2> row = F.origin;
  std::array<int, 2> halfOrigin{};
  for (int y = 0; y < F.width; ++y) {
    if (y > 0) L_.step(row, 1);
    std::array<int, 2> cur = row;
    for (int x = 0; x < F.length; ++x) {
      if (x > 0) L_.step(cur, 0);
      if ((axis == 0 ? x : y) < m) continue;
      if (half.empty()) halfOrigin = cur;
      half.push_back(cur[0]);
    }
  }
  L_.setAnchor(f, F.origin[0]);
  dirty_.push_back(f);
  const int nf = L_.addFace(LayoutFace{}, half);
  // Both halves are sub-rectangles of a valid rectangle.
  L_.setRect(f, F.origin, axis == 0 ? m : F.length, axis == 0 ? F.width : m);
  L_.setRect(nf, halfOrigin, axis == 0 ? F.length - m : F.length, axis == 0 ? F.width : F.width - m);
  return updateTrial({f, nf}, false);
}

double Optimizer::refineBySize(int f, int axis) {
  const LayoutFace F = L_.faces()[f];
  const int n = axis == 0 ? F.length : F.width;
  if (n < 2) return kInf;
  const int m = n / 2;
  L_.setAnchor(f, F.origin[0]);
  dirty_.push_back(f);
  const double first = sizeEnergy(axis == 0 ? m : F.length, axis == 0 ? F.width : m);
  const double second = sizeEnergy(axis == 0 ? F.length - m : F.length, axis == 0 ? F.width : F.width - m);
  double delta = first - committed(f);
  delta += second - 0.0; // the new half has no committed energy
  return delta;
}

} // namespace tmesh::opt
