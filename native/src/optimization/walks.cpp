// T-mesh optimization (Myles et al. 2010, Section 5.3): walks over a face's recorded rectangle on the fine-quad
// grid, step by step from its origin frame: the cells of the error samples, the corners, one cell, the cells along
// a side. The energy, the extension and relocation moves and the queue's neighbours are built on them.
#include "optimization/optimizer.h"

namespace tmesh::opt {

void Optimizer::sampleCells(const LayoutFace& F, std::array<std::array<int, 2>, 64>& cells) const {
  std::array<int, 8> xs, ys;
  for (int k = 0; k < 8; ++k) {
    xs[k] = std::min(int(std::floor(F.length * (k / 7.0))), F.length - 1);
    ys[k] = std::min(int(std::floor(F.width * (k / 7.0))), F.width - 1);
  }
  std::array<int, 2> row = F.origin;
  int cy = 0;
  for (int j = 0; j < 8; ++j) {
    for (; cy < ys[j]; ++cy) L_.step(row, 1);
    std::array<int, 2> cur = row;
    int cx = 0;
    for (int i = 0; i < 8; ++i) {
      for (; cx < xs[i]; ++cx) L_.step(cur, 0);
      cells[size_t(j) * 8 + i] = cur;
    }
  }
}

std::array<int, 2> Optimizer::cellFrame(const LayoutFace& F, int x, int y) const {
  std::array<int, 2> fr = F.origin;
  for (int k = 0; k < y; ++k) L_.step(fr, 1);
  for (int k = 0; k < x; ++k) L_.step(fr, 0);
  return fr;
}

std::vector<std::array<int, 2>> Optimizer::sideFrames(int f, int j) const {
  std::vector<std::array<int, 2>> out;
  const LayoutFace& F = L_.faces()[f];
  const int Lx = F.length, Wy = F.width;
  std::array<int, 2> fr = j == 1 ? cellFrame(F, Lx - 1, 0) : j == 2 ? cellFrame(F, 0, Wy - 1) : F.origin;
  const int n = (j == 0 || j == 2) ? Lx : Wy;
  const int along = (j == 0 || j == 2) ? 0 : 1;
  for (int i = 0; i < n; ++i) {
    if (i > 0) L_.step(fr, along);
    out.push_back(fr);
  }
  return out;
}

} // namespace tmesh::opt
